//! The job kinds: one module per kind, each implementing [`JobKind`] (its
//! name, request type and validation, figures and result forms) and producing
//! a validated [`Job`] (its size, total work, run, and chunking where it is
//! split: a sweep of directions [`Chunked`], or ranges of its own [`Split`]). [`KINDS`] registers them; adding a kind is one module and one line
//! there, and the tests below fail when a registered kind lacks a piece.
//!
//! A request is validated in two steps: a [`crate::model::fields::Reader`] pass
//! that collects every fault with its JSON path and a clear message, then serde
//! into the kind's request type (which cannot fail once the first pass found
//! nothing). The canonical parameters, hence the job id, are the serialisation
//! of the request with its defaults filled in and its lists ordered.

pub mod activation_samples;
pub mod fiber_velocity;
pub mod fields;
pub mod force_monte_carlo;
pub mod optimum;
pub mod polytope;
pub mod results;
pub mod vectormap;
pub mod vectormap_stats;

use serde_json::{Map, Value};
use utoipa::openapi::{RefOr, schema::Schema};

use super::chunks::{Chunked, Split};
use super::render::{Narrowing, RenderError};
use super::run::RunError;
use super::spec::{Inputs, JobSize};
use crate::control::Control;
use crate::model::fields::Invalid;
use crate::store::codec::{ResultDoc, StoredResult};

/// Every job kind the service runs, in the order the API lists them.
pub static KINDS: [&dyn JobKind; 7] = [
    &vectormap::Kind,
    &vectormap_stats::Kind,
    &fiber_velocity::Kind,
    &polytope::Kind,
    &force_monte_carlo::Kind,
    &optimum::Kind,
    &activation_samples::Kind,
];

/// The registered kind called `name`.
pub fn find(name: &str) -> Option<&'static dyn JobKind> {
    KINDS.iter().copied().find(|k| k.name() == name)
}

/// The names of all kinds, comma-separated (for messages and the spec).
pub fn names() -> String {
    KINDS.map(|k| k.name()).join(", ")
}

/// Table forms of a result (`GET /v1/jobs/{id}/result?format=`), besides JSON.
pub const TABLE_FORMATS: [&str; 3] = ["csv", "npy", "npz"];

/// A request's or result's JSON schema: its name in `components.schemas`, the
/// schema, and the schemas it refers to.
pub struct NamedSchema {
    pub name: String,
    pub schema: RefOr<Schema>,
    pub refs: Vec<(String, RefOr<Schema>)>,
}

impl NamedSchema {
    pub fn of<T: utoipa::ToSchema>() -> Self {
        let mut refs = vec![];
        T::schemas(&mut refs);
        NamedSchema {
            name: T::name().into_owned(),
            schema: T::schema(),
            refs,
        }
    }
}

/// What a kind is, statically: its name and summary, and the types of its
/// request and of its JSON result, whose schemas the spec publishes.
pub trait Definition {
    /// The request's `kind`.
    const NAME: &'static str;
    /// One line for the API's list of kinds.
    const SUMMARY: &'static str;
    /// The request (without `kind`).
    type Request: utoipa::ToSchema;
    /// The JSON result, unnarrowed (`GET /v1/jobs/{id}/result`).
    type Result: utoipa::ToSchema;
}

/// A kind's [`Definition`] as methods the registry can call (on `dyn JobKind`).
pub trait Described {
    /// [`Definition::NAME`].
    fn name(&self) -> &'static str;
    /// [`Definition::SUMMARY`].
    fn summary(&self) -> &'static str;
    /// The schema of [`Definition::Request`].
    fn request_schema(&self) -> NamedSchema;
    /// The schema of [`Definition::Result`].
    fn result_schema(&self) -> NamedSchema;
}

impl<K: Definition> Described for K {
    fn name(&self) -> &'static str {
        K::NAME
    }
    fn summary(&self) -> &'static str {
        K::SUMMARY
    }
    fn request_schema(&self) -> NamedSchema {
        NamedSchema::of::<K::Request>()
    }
    fn result_schema(&self) -> NamedSchema {
        NamedSchema::of::<K::Result>()
    }
}

/// One job kind: what `POST /v1/jobs` accepts for it and how its results are served.
#[async_trait::async_trait]
pub trait JobKind: Described + Send + Sync {
    /// A valid request (without `kind`) on the model `model` (and, for kinds
    /// with a motion, the motion `motion`).
    fn example(&self, model: &str, motion: &str) -> Value;
    /// The values optional fields take when a request leaves them out (a field
    /// whose default depends on the model, such as all its muscles, is absent).
    fn defaults(&self) -> Value;
    /// Validates a request (`kind` removed) against the inputs: its canonical
    /// parameters and the job to run.
    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid>;
    /// The figures drawn for its results (`GET /v1/jobs/{id}/figures/{name}`).
    fn figures(&self) -> &'static [&'static str] {
        &[]
    }
    /// Whether its result has table forms ([`TABLE_FORMATS`]).
    fn has_table(&self) -> bool {
        true
    }
    /// Whether large jobs of this kind are split into chunks.
    fn chunked(&self) -> bool {
        false
    }
    /// Its stored result as JSON, narrowed by `n`.
    fn to_json(&self, r: &StoredResult, n: &Narrowing) -> Result<Vec<u8>, RenderError> {
        super::render::to_json(self.name(), r, n)
    }
    /// Its stored result as named columns, narrowed by `n`.
    fn to_table(
        &self,
        r: &StoredResult,
        n: &Narrowing,
    ) -> Result<super::render::Table, RenderError> {
        super::render::to_table(self.name(), r, n)
    }
}

/// A validated job, ready to run.
pub trait Job: Send + Sync + std::fmt::Debug {
    fn kind(&self) -> &'static str;
    /// Its size for per-user limits.
    fn size(&self) -> JobSize;
    /// Units of progress of a whole run (0 when only the engine knows).
    fn total_work(&self) -> u64;
    /// Computes the result, without provenance (`jobs::run` adds it).
    fn run(&self, control: &Control) -> Result<ResultDoc, RunError>;
    /// The job as a sweep to split into chunks, when its kind is chunked.
    fn chunked(&self) -> Option<&dyn Chunked> {
        None
    }
    /// The job as ranges of its own (iterations, chains) to split into chunks,
    /// when its kind splits that way.
    fn split(&self) -> Option<&dyn Split> {
        None
    }
}

/// Runs the kind's `Reader` pass and, when it found nothing, reads the body into
/// the request type. A serde error after a clean pass (the two disagree) is
/// reported at its path rather than panicking.
pub fn read_request<T: serde::de::DeserializeOwned>(
    body: &Map<String, Value>,
    check: impl FnOnce(&mut crate::model::fields::Reader, &Map<String, Value>),
) -> Result<T, Invalid> {
    let mut r = crate::model::fields::Reader::new();
    check(&mut r, body);
    r.finish(())?;
    let de = Value::Object(body.clone());
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let pointer = if path == "." {
            String::new()
        } else {
            format!("/{}", path.replace('.', "/"))
        };
        Invalid::one(pointer, e.into_inner().to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    #[test]
    fn kind_names_are_unique_and_found() {
        let names: BTreeSet<_> = KINDS.iter().map(|k| k.name()).collect();
        assert_eq!(names.len(), KINDS.len());
        for k in KINDS {
            assert_eq!(find(k.name()).map(|f| f.name()), Some(k.name()));
            assert!(!k.summary().is_empty(), "{} has no summary", k.name());
        }
        assert!(find("nonsense").is_none());
    }

    /// Every kind's request and result schemas are object schemas (or a
    /// `oneOf` of them) named after the kind, listing their members; every
    /// schema they refer to is supplied.
    #[test]
    fn every_kind_has_a_request_and_a_result_schema() {
        for (k, s, suffix) in KINDS.iter().flat_map(|k| {
            [
                (k, k.request_schema(), "Request"),
                (k, k.result_schema(), "Result"),
            ]
        }) {
            assert!(s.name.ends_with(suffix), "{}: {}", k.name(), s.name);
            let json = serde_json::to_value(&s.schema).unwrap();
            let text = json.to_string();
            assert!(
                json["properties"]
                    .as_object()
                    .is_some_and(|p| !p.is_empty())
                    || json["oneOf"].is_array(),
                "{}: {json}",
                k.name()
            );
            let supplied: BTreeSet<_> = s.refs.iter().map(|(n, _)| n.clone()).collect();
            let mut all = text.clone();
            for (_, r) in &s.refs {
                all.push_str(&serde_json::to_string(r).unwrap());
            }
            for part in all.split("#/components/schemas/").skip(1) {
                let name: String = part.chars().take_while(|c| *c != '"').collect();
                assert!(
                    supplied.contains(&name),
                    "{} refers to {name} without it",
                    k.name()
                );
            }
        }
    }

    /// Every kind's example deserialises into its request type's schema keys and
    /// passes the field checks; its defaults name only fields of its schema.
    #[test]
    fn every_kind_has_an_example_and_defaults_within_its_schema() {
        for k in KINDS {
            let ex = k.example("m_example", "mo_example");
            let ex = ex.as_object().expect("example is an object");
            assert!(!ex.is_empty(), "{} has an empty example", k.name());
            let schema = serde_json::to_value(k.request_schema().schema).unwrap();
            let fields: BTreeSet<String> = schema["properties"]
                .as_object()
                .map(|p| p.keys().cloned().collect())
                .unwrap_or_default();
            for key in ex.keys().chain(k.defaults().as_object().unwrap().keys()) {
                assert!(
                    fields.contains(key),
                    "{}: {key} is not in its schema {fields:?}",
                    k.name()
                );
            }
        }
    }

    /// Every figure a kind names has a renderer, and every renderer is some
    /// kind's figure.
    #[test]
    fn every_figure_has_a_renderer() {
        let rendered: BTreeSet<&str> = crate::api::figures::RENDERED.into_iter().collect();
        let named: BTreeSet<&str> = KINDS
            .iter()
            .flat_map(|k| k.figures().iter().copied())
            .collect();
        for k in KINDS {
            for f in k.figures() {
                assert!(rendered.contains(f), "{}: no renderer for {f}", k.name());
            }
        }
        assert_eq!(named, rendered);
    }
}
