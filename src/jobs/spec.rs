//! Job requests: validation of `POST /v1/jobs` bodies into typed specs, their
//! canonical parameters, and content-derived job ids.
//!
//! Canonical parameters fill in every default and order every list, so two
//! requests for the same computation have equal canonical JSON and hence the same
//! id. Model and motion ids are themselves content hashes, so the id covers the
//! inputs' content. Canonical parameters are valid requests: the worker rebuilds
//! the spec from them with the same code.

use serde_json::{Map, Value, json};

use crate::feasibility::params;
use crate::feasibility::{
    ActivationLimits, ForceMonteCarloParams, ForceProblem, OptimumParams, PolytopeParams, SweepSpec,
};
use crate::model::fields::{Invalid, Reader, child};
use crate::model::{LimbModel, Motion, content_id};
use crate::sphere::Directions;
use crate::store::{DocKind, Scope, Store, StoreError};
use crate::velocity::VelocityParams;

/// Where job specs find their input documents (the store, or files on the command line).
#[async_trait::async_trait]
pub trait Inputs: Send + Sync {
    /// Canonical JSON of the document, if it exists.
    async fn document(&self, kind: DocKind, id: &str) -> Result<Option<Vec<u8>>, StoreError>;
}

/// The store as a source of inputs: the documents within a scope (a user's own,
/// so nobody computes on another's unpublished model by guessing its id).
pub struct StoreInputs<'a>(pub &'a dyn Store, pub Scope<'a>);

#[async_trait::async_trait]
impl Inputs for StoreInputs<'_> {
    async fn document(&self, kind: DocKind, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(self.0.get_document(kind, id, self.1).await?.map(|d| d.body))
    }
}

/// Documents held in memory, keyed by id (the command line's inputs).
#[derive(Default)]
pub struct MemoryInputs(pub std::collections::HashMap<String, Vec<u8>>);

#[async_trait::async_trait]
impl Inputs for MemoryInputs {
    async fn document(&self, _kind: DocKind, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(self.0.get(id).cloned())
    }
}

/// Bumped when an engine change alters numbers, so cached results are not reused.
pub const ENGINE_REVISION: u32 = 2;

/// Alphas used when a request names none (the paper's 10% steps from 50%).
pub const DEFAULT_ALPHAS: [f64; 6] = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
/// Most alphas in one request.
pub const MAX_ALPHAS: usize = 101;
/// Most LPs one job may need (directions x (1 + 2 x alphas x muscles)); 100,000
/// directions with all 31 cat muscles at 6 alphas is 37.3 million.
pub const MAX_LPS_PER_JOB: u64 = 50_000_000;
/// Most directions of a job with exact bound curves.
pub const MAX_EXACT_DIRECTIONS: usize = 20_000;
/// Most models in one `vectormap_stats` job.
pub const MAX_MODELS_PER_STATS: usize = 20;

/// The job kinds this service runs.
pub const KINDS: [&str; 7] = [
    "vectormap",
    "vectormap_stats",
    "fiber_velocity",
    "polytope",
    "force_monte_carlo",
    "optimum",
    super::activation_samples::KIND,
];

/// Which LP solver a force job uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverChoice {
    /// The warm-started simplex with clarabel as fallback.
    Fast,
    /// clarabel for every LP (slower; for cross-checks).
    Reference,
}

/// A validated job, ready to run.
#[derive(Debug, Clone)]
pub enum JobSpec {
    Vectormap {
        model_id: String,
        problem: ForceProblem,
        directions: Directions,
        sweep: SweepSpec,
        solver: SolverChoice,
        /// `"alphas": "exact"`: also the exact bound curves on [alpha_min, 1].
        exact: Option<f64>,
    },
    VectormapStats {
        model_ids: Vec<String>,
        problems: Vec<ForceProblem>,
        directions: Directions,
        alphas: Vec<f64>,
        solver: SolverChoice,
    },
    Polytope {
        problem: ForceProblem,
        params: PolytopeParams,
    },
    ForceMonteCarlo {
        model: LimbModel,
        params: ForceMonteCarloParams,
    },
    Optimum {
        problem: ForceProblem,
        params: OptimumParams,
    },
    FiberVelocity {
        model: LimbModel,
        motion: Motion,
        params: VelocityParams,
    },
    ActivationSamples {
        problem: ForceProblem,
        params: super::activation_samples::SamplesParams,
    },
}

/// A request after validation.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub id: String,
    pub kind: &'static str,
    pub params: Value,
    pub spec: JobSpec,
}

/// How big a job is, for per-user limits: its directions (summed over models)
/// and its Monte Carlo iterations, each with the request field that sets it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JobSize {
    pub directions: (u64, &'static str),
    pub iterations: (u64, &'static str),
}

impl JobSpec {
    pub fn size(&self) -> JobSize {
        let none = (0, "");
        let (directions, iterations) = match self {
            JobSpec::Vectormap { directions, .. } => {
                ((directions.len() as u64, "/directions"), none)
            }
            JobSpec::VectormapStats {
                directions,
                problems,
                ..
            } => (
                ((directions.len() * problems.len()) as u64, "/directions"),
                none,
            ),
            JobSpec::ForceMonteCarlo { params, .. } => (
                (params.directions.len() as u64, "/directions"),
                (params.spec.iterations as u64, "/iterations"),
            ),
            JobSpec::FiberVelocity { params, .. } => (
                none,
                (
                    params.monte_carlo.as_ref().map_or(0, |m| m.iterations),
                    "/monte_carlo/iterations",
                ),
            ),
            JobSpec::ActivationSamples { params, .. } => {
                (none, (params.total_samples(), "/samples"))
            }
            JobSpec::Polytope { .. } | JobSpec::Optimum { .. } => (none, none),
        };
        JobSize {
            directions,
            iterations,
        }
    }

    /// Units of progress (directions, summed over models).
    pub fn total_work(&self) -> u64 {
        match self {
            JobSpec::Vectormap {
                directions, exact, ..
            } => directions.len() as u64 * if exact.is_some() { 2 } else { 1 },
            JobSpec::VectormapStats {
                directions,
                problems,
                ..
            } => (directions.len() * problems.len()) as u64,
            // The number of support LPs is known only at the end.
            JobSpec::Polytope { .. } => 0,
            JobSpec::ForceMonteCarlo { params, .. } => {
                (params.spec.iterations as u64 + 1) * params.directions.len() as u64
            }
            JobSpec::Optimum { .. } => 1,
            JobSpec::ActivationSamples { params, .. } => params.steps(),
            // The engine sets its own total (its Monte Carlo iterations).
            JobSpec::FiberVelocity { .. } => 0,
        }
    }
}

/// Validates a job request (or stored canonical parameters) against the store's
/// models, returning its spec, canonical parameters and id.
pub async fn prepare(body: &Value, store: &dyn Inputs) -> Result<Prepared, Invalid> {
    let Some(obj) = body.as_object() else {
        return Err(Invalid::one("", "expected a JSON object"));
    };
    let mut r = Reader::new();
    let kind = r
        .required(obj, "kind", "")
        .and_then(|v| r.string(v, "/kind"));
    r.finish(())?;
    let kind = kind.expect("checked");
    let (kind, params, spec): (&'static str, Value, JobSpec) = match kind.as_str() {
        "vectormap" => {
            let (p, s) = vectormap(obj, store).await?;
            ("vectormap", p, s)
        }
        "vectormap_stats" => {
            let (p, s) = vectormap_stats(obj, store).await?;
            ("vectormap_stats", p, s)
        }
        "fiber_velocity" => {
            let (p, s) = fiber_velocity(obj, store).await?;
            ("fiber_velocity", p, s)
        }
        "polytope" => {
            let params = PolytopeParams::from_value(body, "")?;
            let (_, model) = load_model(&params.model, "/model", store).await?;
            let problem = ForceProblem::new(&model, &params.activation_limits)?;
            (
                "polytope",
                params.canonical(),
                JobSpec::Polytope { problem, params },
            )
        }
        "force_monte_carlo" => {
            let params = ForceMonteCarloParams::from_value(body, "")?;
            let (_, model) = load_model(&params.model, "/model", store).await?;
            // Validates the limits' muscle names and the Jacobian.
            ForceProblem::new(&model, &params.activation_limits)?;
            let canonical = params.canonical();
            (
                "force_monte_carlo",
                canonical,
                JobSpec::ForceMonteCarlo { model, params },
            )
        }
        "optimum" => {
            let params = OptimumParams::from_value(body, "")?;
            let (_, model) = load_model(&params.model, "/model", store).await?;
            let problem = ForceProblem::new(&model, &params.activation_limits)?;
            (
                "optimum",
                params.canonical(),
                JobSpec::Optimum { problem, params },
            )
        }
        super::activation_samples::KIND => {
            let params = super::activation_samples::SamplesParams::from_value(body)?;
            let (_, model) = load_model(&params.model, "/model", store).await?;
            let problem = ForceProblem::new(&model, &params.activation_limits)?;
            (
                super::activation_samples::KIND,
                params.canonical(),
                JobSpec::ActivationSamples { problem, params },
            )
        }
        other => {
            return Err(Invalid::one(
                "/kind",
                format!(
                    "unknown kind {other:?}; expected one of {}",
                    KINDS.join(", ")
                ),
            ));
        }
    };
    // The kind is part of the stored parameters, so they are a complete request.
    let mut params = params;
    params["kind"] = json!(kind);
    let id = content_id("j_", &json!({"params": params, "engine": ENGINE_REVISION}));
    Ok(Prepared {
        id,
        kind,
        params,
        spec,
    })
}

/// Loads a stored document's canonical JSON by id (the field at `path`).
async fn load_document(
    kind: DocKind,
    id: &str,
    path: &str,
    store: &dyn Inputs,
) -> Result<Vec<u8>, Invalid> {
    let what = kind.as_str();
    store
        .document(kind, id)
        .await
        .map_err(|e| Invalid::one(path, format!("could not read {what}: {e}")))?
        .ok_or_else(|| {
            Invalid::one(
                path,
                format!("no {what} with id {id:?}; POST it to /v1/{what}s first"),
            )
        })
}

/// Loads a stored model by id (the field at `path`).
async fn load_model(
    id: &str,
    path: &str,
    store: &dyn Inputs,
) -> Result<(String, LimbModel), Invalid> {
    let body = load_document(DocKind::Model, id, path, store).await?;
    let model = LimbModel::from_json_bytes(&body)
        .map_err(|e| Invalid::one(path, format!("stored model is invalid: {e}")))?;
    Ok((id.to_string(), model))
}

/// Moves the paths of errors found while fitting a motion to a model to the
/// request field they come from (`/model` or `/motion`), keeping the document
/// path in the message.
fn label_fit_errors(e: Invalid) -> Invalid {
    Invalid(
        e.0.into_iter()
            .map(|f| {
                let field = if f.path.starts_with("/muscles") {
                    "/model"
                } else if ["/dofs", "/angles", "/times", "/dt", "/moment_arms"]
                    .iter()
                    .any(|p| f.path.starts_with(p))
                {
                    "/motion"
                } else {
                    return f;
                };
                crate::model::FieldError::new(
                    field,
                    format!("{} at {}: {}", &field[1..], f.path, f.message),
                )
            })
            .collect(),
    )
}

async fn fiber_velocity(
    obj: &Map<String, Value>,
    store: &dyn Inputs,
) -> Result<(Value, JobSpec), Invalid> {
    let mut r = Reader::new();
    params::reject_unknown(
        &mut r,
        obj,
        "",
        &[
            "model",
            "motion",
            "monte_carlo",
            "threshold",
            "convergence_muscle",
            "convergence_quantity",
        ],
    );
    let model_id = params::model_id(&mut r, obj, "");
    let motion_id = r
        .required(obj, "motion", "")
        .and_then(|v| r.name(v, "/motion"));
    r.finish(())?;
    let params = VelocityParams::from_value(&Value::Object(obj.clone()), "")?;
    let (model_id, model) = load_model(&model_id.expect("checked"), "/model", store).await?;
    let motion_id = motion_id.expect("checked");
    let body = load_document(DocKind::Motion, &motion_id, "/motion", store).await?;
    let motion = Motion::from_json_bytes(&body)
        .map_err(|e| Invalid::one("/motion", format!("stored motion is invalid: {e}")))?;
    // Fit check now, so a mismatch is a 422 and not a failed job: the nominal
    // analysis (and a one-iteration Monte Carlo) is microseconds.
    let mut probe = params.clone();
    if let Some(mc) = &mut probe.monte_carlo {
        mc.iterations = 1;
    }
    match crate::velocity::analyse(&model, &motion, &probe, &crate::control::Control::new()) {
        Ok(_) => {}
        Err(crate::velocity::VelocityError::Invalid(e)) => return Err(label_fit_errors(e)),
        Err(crate::velocity::VelocityError::Cancelled(_)) => unreachable!("never cancelled"),
    }
    let mut canonical = params.canonical();
    canonical["model"] = json!(model_id);
    canonical["motion"] = json!(motion_id);
    Ok((
        canonical,
        JobSpec::FiberVelocity {
            model,
            motion,
            params,
        },
    ))
}

/// `"alphas": "exact"` with optional `alpha_min` in (0, 1) (default 0.5): the
/// lower end of the exact curves. None when alphas are listed.
fn read_exact(r: &mut Reader, obj: &Map<String, Value>) -> Option<f64> {
    match obj.get("alphas") {
        Some(Value::String(s)) if s == "exact" => {
            match obj.get("alpha_min").filter(|v| !v.is_null()) {
                None => Some(0.5),
                Some(v) => r.number_where(v, "/alpha_min", "in (0, 1)", |x| x > 0.0 && x < 1.0),
            }
        }
        Some(Value::String(s)) => {
            r.error(
                "/alphas",
                format!("expected an array of alphas or \"exact\", found {s:?}"),
            );
            None
        }
        _ => {
            if obj.get("alpha_min").is_some_and(|v| !v.is_null()) {
                r.error(
                    "/alpha_min",
                    "alpha_min applies only with \"alphas\": \"exact\"",
                );
            }
            None
        }
    }
}

/// `alphas`: each in (0, 1], sorted ascending without repeats (default: DEFAULT_ALPHAS).
fn read_alphas(r: &mut Reader, obj: &Map<String, Value>) -> Vec<f64> {
    let Some(v) = obj.get("alphas").filter(|v| !v.is_null()) else {
        return DEFAULT_ALPHAS.to_vec();
    };
    let Some(items) = r.array(v, "/alphas") else {
        return vec![];
    };
    if items.len() > MAX_ALPHAS {
        r.error(
            "/alphas",
            format!("at most {MAX_ALPHAS} alphas are accepted"),
        );
        return vec![];
    }
    let mut out: Vec<f64> = items
        .iter()
        .enumerate()
        .filter_map(|(i, a)| {
            r.number_where(a, &child("/alphas", i), "in (0, 1]", |x| {
                x > 0.0 && x <= 1.0
            })
        })
        .collect();
    out.sort_by(f64::total_cmp);
    out.dedup();
    out
}

fn read_solver(r: &mut Reader, obj: &Map<String, Value>) -> SolverChoice {
    match obj.get("solver").and_then(Value::as_str) {
        None | Some("fast") => SolverChoice::Fast,
        Some("reference") => SolverChoice::Reference,
        Some(other) => {
            r.error(
                "/solver",
                format!("expected \"fast\" or \"reference\", found {other:?}"),
            );
            SolverChoice::Fast
        }
    }
}

fn solver_name(s: SolverChoice) -> &'static str {
    match s {
        SolverChoice::Fast => "fast",
        SolverChoice::Reference => "reference",
    }
}

/// `"alphas": []` or `"muscles": []` asks for no bounds: a max-force map. Either
/// spelling gives the same canonical parameters (both lists empty), so the same
/// computation has one job id.
fn max_force_only(alphas: Vec<f64>, muscles: Vec<usize>) -> (Vec<f64>, Vec<usize>) {
    if alphas.is_empty() || muscles.is_empty() {
        (vec![], vec![])
    } else {
        (alphas, muscles)
    }
}

fn check_size(dirs: usize, alphas: usize, muscles: usize, models: usize) -> Result<(), Invalid> {
    let lps = (dirs as u64) * (1 + 2 * alphas as u64 * muscles as u64) * models as u64;
    if lps > MAX_LPS_PER_JOB {
        return Err(Invalid::one(
            "/directions",
            format!(
                "job too large: {lps} LPs (directions x (1 + 2 x alphas x muscles) x models); the limit is {MAX_LPS_PER_JOB}"
            ),
        ));
    }
    Ok(())
}

async fn vectormap(
    obj: &Map<String, Value>,
    store: &dyn Inputs,
) -> Result<(Value, JobSpec), Invalid> {
    let mut r = Reader::new();
    params::reject_unknown(
        &mut r,
        obj,
        "",
        &[
            "model",
            "directions",
            "alphas",
            "muscles",
            "activation_limits",
            "solver",
            "alpha_min",
        ],
    );
    let model_id = params::model_id(&mut r, obj, "");
    let directions = params::directions(&mut r, obj, "");
    let exact = read_exact(&mut r, obj);
    let alphas = match exact {
        // Exact curves also give the bounds at the paper's alphas (from the curves' LPs).
        Some(alpha_min) => {
            let mut a: Vec<f64> = DEFAULT_ALPHAS
                .into_iter()
                .filter(|&a| a >= alpha_min)
                .collect();
            if a.first() != Some(&alpha_min) {
                a.insert(0, alpha_min);
            }
            a
        }
        None if obj.get("alphas").is_some_and(Value::is_string) => vec![],
        None => read_alphas(&mut r, obj),
    };
    let solver = read_solver(&mut r, obj);
    let limits = params::limits(&mut r, obj, "");
    r.finish(())?;
    let (model_id, model) = load_model(&model_id.expect("checked"), "/model", store).await?;
    let (directions, limits) = (directions.expect("checked"), limits.expect("checked"));
    let mut r = Reader::new();
    let muscles: Vec<usize> = match obj.get("muscles").filter(|v| !v.is_null()) {
        None => (0..model.n_muscles()).collect(),
        Some(v) => {
            let items = r.array(v, "/muscles").cloned().unwrap_or_default();
            let mut idx: Vec<usize> = (items.iter().enumerate())
                .filter_map(|(i, m)| {
                    let p = child("/muscles", i);
                    let name = r.string(m, &p)?;
                    let j = model.muscle_index(&name);
                    if j.is_none() {
                        r.error(
                            &p,
                            format!("unknown muscle {name:?} in model {:?}", model.name),
                        );
                    }
                    j
                })
                .collect();
            idx.sort_unstable();
            idx.dedup();
            idx
        }
    };
    r.finish(())?;
    let (alphas, muscles) = max_force_only(alphas, muscles);
    if exact.is_some() && muscles.is_empty() {
        return Err(Invalid::one(
            "/muscles",
            "exact bound curves need at least one muscle",
        ));
    }
    let problem = ForceProblem::new(&model, &limits)?;
    check_size(directions.len(), alphas.len(), muscles.len(), 1)?;
    if exact.is_some() && directions.len() > MAX_EXACT_DIRECTIONS {
        return Err(Invalid::one(
            "/directions",
            format!("exact bound curves are limited to {MAX_EXACT_DIRECTIONS} directions"),
        ));
    }
    let params = json!({
        "model": model_id,
        "directions": directions.canonical(),
        "alphas": if exact.is_some() { json!("exact") } else { json!(alphas) },
        "alpha_min": exact,
        "muscles": muscles.iter().map(|&j| &model.muscles[j].name).collect::<Vec<_>>(),
        "activation_limits": limits.canonical(),
        "solver": solver_name(solver),
    });
    let spec = JobSpec::Vectormap {
        model_id,
        problem,
        directions,
        sweep: SweepSpec { alphas, muscles },
        solver,
        exact,
    };
    Ok((params, spec))
}

async fn vectormap_stats(
    obj: &Map<String, Value>,
    store: &dyn Inputs,
) -> Result<(Value, JobSpec), Invalid> {
    let items = match obj.get("models") {
        Some(Value::Array(a)) if a.len() >= 2 && a.len() <= MAX_MODELS_PER_STATS => a,
        Some(_) => {
            return Err(Invalid::one(
                "/models",
                format!("expected an array of 2 to {MAX_MODELS_PER_STATS} model ids"),
            ));
        }
        None => return Err(Invalid::one("/models", "required field is missing")),
    };
    let mut model_ids: Vec<String> = Vec::new();
    let mut problems = Vec::new();
    for (i, v) in items.iter().enumerate() {
        let path = child("/models", i);
        let id = v
            .as_str()
            .ok_or_else(|| Invalid::one(&path, "expected a model id (string)"))?;
        // Statistics across individuals count each individual once.
        if let Some(first) = model_ids.iter().position(|m| m == id) {
            return Err(Invalid::one(
                &path,
                format!(
                    "model {id:?} is already listed at /models/{first}; list each individual once"
                ),
            ));
        }
        let (id, model) = load_model(id, &path, store).await?;
        problems.push(
            ForceProblem::new(&model, &ActivationLimits::default())
                .map_err(|e| Invalid::one(child("/models", i), e.to_string()))?,
        );
        model_ids.push(id);
    }
    let mut r = Reader::new();
    params::reject_unknown(
        &mut r,
        obj,
        "",
        &["models", "directions", "alphas", "solver"],
    );
    let directions = params::directions(&mut r, obj, "");
    // Bounds statistics only when asked for: the paper's Figure 3 is max force only.
    let alphas = if obj.get("alphas").is_some_and(|v| !v.is_null()) {
        read_alphas(&mut r, obj)
    } else {
        vec![]
    };
    let solver = read_solver(&mut r, obj);
    r.finish(())?;
    let directions = directions.expect("checked");
    let n_shared = crate::feasibility::stats::shared_muscles(&problems).len();
    check_size(directions.len(), alphas.len(), n_shared, problems.len())?;
    let params = json!({
        "models": model_ids,
        "directions": directions.canonical(),
        "alphas": alphas,
        "solver": solver_name(solver),
    });
    Ok((
        params,
        JobSpec::VectormapStats {
            model_ids,
            problems,
            directions,
            alphas,
            solver,
        },
    ))
}
