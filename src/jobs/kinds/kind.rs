//! What a job kind is: its `Definition` (name, summary, request and result
//! types), the [`JobKind`] the registry calls (validation, result forms,
//! figures, caption), and the validated [`Job`] it prepares (its size, work,
//! run, and split into chunks where it has one).

use std::io::Write;

use serde_json::{Map, Value};
use utoipa::openapi::{RefOr, schema::Schema};

use super::figure::Figure;
use crate::control::Control;
use crate::jobs::error::RunError;
use crate::jobs::inputs::Inputs;
use crate::jobs::split::Split;
use crate::model::fields::Invalid;
use crate::result::codec::{ResultDoc, StoredResult};
use crate::result::error::RenderError;
use crate::result::json::write_whole;
use crate::result::narrowing::Narrowing;
use crate::result::table::Table;

/// Table forms of a result (`GET /v1/jobs/{id}/result?format=`), besides JSON.
pub(crate) const TABLE_FORMATS: [&str; 3] = ["csv", "npy", "npz"];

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
pub(crate) trait Definition {
    /// The request's `kind`.
    const NAME: &'static str;
    /// One line for the API's list of kinds.
    const SUMMARY: &'static str;
    /// The request (without `kind`).
    type Request: utoipa::ToSchema;
    /// The JSON result, unnarrowed (`GET /v1/jobs/{id}/result`).
    type Result: utoipa::ToSchema;
}

/// A kind's `Definition` as methods the registry can call (on `dyn JobKind`).
pub trait Described {
    /// `Definition::NAME`.
    fn name(&self) -> &'static str;
    /// `Definition::SUMMARY`.
    fn summary(&self) -> &'static str;
    /// The schema of `Definition::Request`.
    fn request_schema(&self) -> NamedSchema;
    /// The schema of `Definition::Result`.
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

/// A kind's result as a table ([`TABLE_FORMATS`]), narrowed.
pub(crate) type TableForm = fn(&StoredResult, &Narrowing) -> Result<Table, RenderError>;

/// One job kind: what `POST /v1/jobs` accepts for it and how its results are
/// served. The framework (routes, command line, workers) only calls these; it
/// never matches on a kind's name.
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
    /// Writes its stored result as JSON, narrowed by `n`. By default the
    /// result stored whole in the header, which is not narrowed.
    fn write_json(
        &self,
        r: &StoredResult,
        n: &Narrowing,
        w: &mut dyn Write,
    ) -> Result<(), RenderError> {
        write_whole(self.name(), r, n, None, w)
    }
    /// Its result as a table, when it has a table form.
    fn table(&self) -> Option<TableForm> {
        None
    }
    /// The figures drawn for its results (`GET /v1/jobs/{id}/figures/{name}`).
    fn figures(&self) -> &'static [Figure] {
        &[]
    }
    /// The parts of a figure's caption that tell two jobs of this kind apart,
    /// from the job's canonical parameters.
    fn caption(&self, _params: &Value) -> Vec<String> {
        vec![]
    }
    /// Whether large jobs of this kind are split into chunks.
    fn chunked(&self) -> bool {
        false
    }
}

/// How big a job is, for per-user limits: its directions (summed over models)
/// and its Monte Carlo iterations, each with the request field that sets it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct JobSize {
    pub directions: (u64, &'static str),
    pub iterations: (u64, &'static str),
}

/// A validated job, ready to run.
pub trait Job: Send + Sync + std::fmt::Debug {
    fn kind(&self) -> &'static str;
    /// Its size for per-user limits.
    fn size(&self) -> JobSize;
    /// Its estimated cost, refused at admission over the limits
    /// ([`crate::jobs::cost`]); nothing for kinds whose cost the other limits
    /// already bound.
    fn cost(&self) -> crate::jobs::cost::Cost {
        crate::jobs::cost::Cost::default()
    }
    /// Units of progress of a whole run (0 when only the engine knows).
    fn total_work(&self) -> u64;
    /// What one unit of progress is worth in LP solves and samples, for the
    /// throughput counters of `/metrics` (none by default).
    fn per_unit(&self) -> crate::telemetry::PerUnit {
        crate::telemetry::PerUnit::default()
    }
    /// Computes the result, without provenance (`jobs::run` adds it).
    fn run(&self, control: &Control) -> Result<ResultDoc, RunError>;
    /// The job as ranges of its own (directions, iterations, chains) to split
    /// into chunks, when it splits.
    fn split(&self) -> Option<&dyn Split> {
        None
    }
}
