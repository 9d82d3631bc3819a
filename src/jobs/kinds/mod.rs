//! The job kinds: one module per kind, each implementing [`kind::JobKind`]
//! (its name, request type and validation, result forms, figures and
//! caption) and producing a validated [`kind::Job`] (its size, total work,
//! run, and its split into chunks where it has one, [`crate::jobs::split`]).
//! `KINDS` registers them; adding a kind is one module and one line there,
//! and the tests below fail when a registered kind lacks a piece. The
//! framework (routes, command line, workers) calls kinds only through the
//! trait: it never matches on a kind's name.
//!
//! A request's fields are declared once, in the kind's typed request and its
//! schema attributes: [`request::read_request`] checks a body against that
//! published schema (every fault with its JSON path), reads it, and runs the
//! type's own [`request::Validate`]. The canonical parameters, hence the job
//! id, are the serialisation of the request with its defaults filled in and
//! its lists ordered.

pub mod activation_samples;
pub mod fiber_velocity;
pub mod fields;
pub mod figure;
pub mod force_monte_carlo;
pub mod kind;
pub mod motion_feasibility;
pub(crate) mod motion_frames;
pub mod motion_vectormap;
pub mod optimum;
pub mod polytope;
pub mod prelude;
pub mod request;
pub mod results;
pub mod sampler;
pub mod sweep;
#[cfg(test)]
pub(crate) mod throwaway;
pub mod vectormap;
pub mod vectormap_stats;
pub(crate) mod whole_table;

use kind::JobKind;

/// Every job kind the service runs, in the order the API lists them.
pub(crate) static KINDS: &[&dyn JobKind] = &[
    &vectormap::Kind,
    &vectormap_stats::Kind,
    &fiber_velocity::Kind,
    &polytope::Kind,
    &force_monte_carlo::Kind,
    &optimum::Kind,
    &activation_samples::Kind,
    &motion_feasibility::Kind,
    &motion_vectormap::Kind,
    #[cfg(test)]
    &throwaway::Kind,
];

/// The registered kind called `name`.
pub fn find(name: &str) -> Option<&'static dyn JobKind> {
    KINDS.iter().copied().find(|k| k.name() == name)
}

/// The names of all kinds, comma-separated (for messages and the spec).
pub fn names() -> String {
    KINDS
        .iter()
        .map(|k| k.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Every figure name some kind draws, each once, in registry order.
pub(crate) fn figure_names() -> Vec<&'static str> {
    let mut all: Vec<&'static str> = vec![];
    for f in KINDS.iter().flat_map(|k| k.figures()) {
        if !all.contains(&f.name) {
            all.push(f.name);
        }
    }
    all
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{Value, json};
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

    /// Within a kind, figures have distinct names.
    #[test]
    fn figure_names_are_unique_within_a_kind() {
        for k in KINDS {
            let names: BTreeSet<_> = k.figures().iter().map(|f| f.name).collect();
            assert_eq!(names.len(), k.figures().len(), "{}", k.name());
        }
    }

    /// A caption names the inputs, the job, N and the parameters that tell
    /// two jobs of a kind apart (its kind's part), and the limits.
    #[test]
    fn captions_name_inputs_job_n_and_key_parameters() {
        use crate::figures::caption::caption;
        let names = |id: &str| (id == "m_cat").then(|| "cat-birdy".to_string());
        // Each caption is also drawn in PNG figures: every character needs a
        // glyph in the embedded font (no missing-glyph box).
        let of = |id: &str, p: &Value, count: Option<String>| {
            let kind = find(p["kind"].as_str().unwrap()).unwrap();
            let c = caption(id, p, &names, &kind.caption(p), count);
            let missing = crate::figures::svg::missing_glyphs(&c);
            assert!(missing.is_empty(), "{c:?}: no glyph for {missing:?}");
            c
        };
        let p = json!({"kind": "vectormap", "model": "m_cat", "directions": {"fibonacci": 3000},
            "alphas": [0.5, 1.0], "solver": "fast", "activation_limits": {"sol": [0, 0.5]}});
        assert_eq!(
            of("j_0123456789abcdef", &p, None),
            "cat-birdy · job j_0123456789 · N = 3000 directions · α 0.5, 1 · solver fast · limits sol [0, 0.5]"
        );
        let p = json!({"kind": "vectormap_stats", "models": ["m_cat", "m_unknown_model"],
            "directions": {"points": [[1, 0, 0], [0, 1, 0]]}, "alphas": [], "solver": "fast"});
        assert_eq!(
            of("j_1", &p, None),
            "cat-birdy + m_unknown_mo · job j_1 · N = 2 directions · solver fast"
        );
        let p = json!({"kind": "fiber_velocity", "model": "m_cat", "motion": "mo_x", "threshold": 5,
            "monte_carlo": {"iterations": 1000, "moment_arm_spread": 0.25, "fiber_length_spread": 0, "seed": 3}});
        assert!(of("j_2", &p, None).contains(
            "motion mo_x · job j_2 · N = 1000 Monte Carlo iterations (moment-arm spread 0.25"
        ));
        let p = json!({"kind": "polytope", "model": "m_cat", "tolerance": 1e-9, "slice_normal": [0, 0, 1]});
        assert!(
            of("j_3", &p, Some("N = 561 vertices".into()))
                .ends_with("slice ⊥ (0, 0, 1) · tolerance 1e-9 · N = 561 vertices")
        );
    }

    /// The limits the engines enforce are the ones the request schemas
    /// publish (utoipa's attributes take literals, so they are stated twice
    /// and checked equal here): the schema is what requests are checked
    /// against (`request::read_request`).
    #[test]
    fn schema_limits_are_the_engines_limits() {
        let spec: Value = {
            let mut all = serde_json::Map::new();
            for k in KINDS {
                let s = k.request_schema();
                all.insert(s.name, serde_json::to_value(&s.schema).unwrap());
                for (n, r) in s.refs {
                    all.insert(n, serde_json::to_value(&r).unwrap());
                }
            }
            Value::Object(all)
        };
        let at = |schema: &str, member: &str, key: &str| -> f64 {
            spec[schema]["properties"][member][key]
                .as_f64()
                .unwrap_or_else(|| panic!("{schema}.{member}.{key} in {}", spec[schema]))
        };
        use crate::feasibility::{montecarlo, polytope};
        let samples = activation_samples::MAX_SAMPLES as f64;
        for (got, want) in [
            (
                at("FibonacciDirections", "fibonacci", "maximum"),
                crate::sphere::MAX_DIRECTIONS as f64,
            ),
            (
                at("PointDirections", "points", "maxItems"),
                crate::sphere::MAX_DIRECTIONS as f64,
            ),
            (
                at("Circle", "count", "maximum"),
                crate::sphere::MAX_DIRECTIONS as f64,
            ),
            (
                at("VectormapStatsRequest", "models", "maxItems"),
                vectormap_stats::MAX_MODELS_PER_STATS as f64,
            ),
            (
                at("MonteCarloRequest", "iterations", "maximum"),
                crate::velocity::MAX_ITERATIONS as f64,
            ),
            (
                at("MonteCarloRequest", "fiber_length_spread", "maximum"),
                crate::velocity::MAX_FIBER_LENGTH_SPREAD,
            ),
            (
                at("MonteCarloRequest", "seed", "maximum"),
                crate::velocity::MAX_SEED as f64,
            ),
            (
                at("ForceMonteCarloRequest", "iterations", "maximum"),
                montecarlo::MAX_ITERATIONS as f64,
            ),
            (
                at("PolytopeRequest", "tolerance", "minimum"),
                polytope::TOLERANCE_RANGE.0,
            ),
            (
                at("PolytopeRequest", "tolerance", "maximum"),
                polytope::TOLERANCE_RANGE.1,
            ),
            (
                at("PolytopeRequest", "tolerance", "default"),
                polytope::DEFAULT_TOLERANCE,
            ),
            (
                at("ActivationSamplesRequest", "samples", "maximum"),
                samples,
            ),
            (
                at("ActivationSamplesRequest", "samples", "default"),
                activation_samples::DEFAULT_SAMPLES as f64,
            ),
            (
                at("ActivationSamplesRequest", "tasks", "maxItems"),
                activation_samples::MAX_TASKS as f64,
            ),
            (
                at("ActivationSamplesRequest", "chains", "maximum"),
                activation_samples::MAX_CHAINS as f64,
            ),
            (
                at("ActivationSamplesRequest", "chains", "default"),
                activation_samples::DEFAULT_CHAINS as f64,
            ),
            (
                at("ActivationSamplesRequest", "thinning", "maximum"),
                activation_samples::MAX_THINNING as f64,
            ),
            (
                at("ActivationSamplesRequest", "thinning", "default"),
                activation_samples::DEFAULT_THINNING as f64,
            ),
            (
                at("ActivationSamplesRequest", "burn_in", "maximum"),
                activation_samples::MAX_BURN_IN as f64,
            ),
            (
                at("ActivationSamplesRequest", "burn_in", "default"),
                activation_samples::DEFAULT_BURN_IN as f64,
            ),
            (
                at("ActivationSamplesRequest", "bins", "maximum"),
                activation_samples::MAX_BINS as f64,
            ),
            (
                at("ActivationSamplesRequest", "bins", "default"),
                activation_samples::DEFAULT_BINS as f64,
            ),
            (at("FrameSamplesRequest", "samples", "maximum"), samples),
            (
                at("FrameSamplesRequest", "samples", "default"),
                motion_feasibility::DEFAULT_SAMPLES as f64,
            ),
            (
                at("FrameSamplesRequest", "chains", "maximum"),
                sampler::MAX_CHAINS as f64,
            ),
            (
                at("FrameSamplesRequest", "thinning", "default"),
                sampler::DEFAULT_THINNING as f64,
            ),
            (
                at("FrameSamplesRequest", "burn_in", "default"),
                sampler::DEFAULT_BURN_IN as f64,
            ),
        ] {
            assert_eq!(got, want);
        }
    }
}
