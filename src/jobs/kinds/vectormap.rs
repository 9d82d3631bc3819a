//! The `vectormap` kind: the maximum force of a model in each direction, the
//! activation bounds of its muscles at levels alpha of that force and,
//! with `"alphas": "exact"`, their exact curves over [alpha_min, 1].

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};
use utoipa::ToSchema;

use super::fields::{DirectionsRequest, LimitsRequest, SolverChoice, limits, load_model};
use super::{Definition, Job, JobKind, read_request};
use crate::control::Control;
use crate::feasibility::curves::bound_curves;
use crate::feasibility::{ForceProblem, SweepSpec, params, vectormap};
use crate::jobs::chunks::{Chunked, Merged, Sweep};
use crate::jobs::run::{RunError, make_solver, push_curves, vectormap_doc};
use crate::jobs::spec::{Inputs, JobSize};
use crate::model::fields::{Invalid, Reader, child};
use crate::sphere::Directions;
use crate::store::codec::ResultDoc;

pub struct Kind;

/// Alphas used when a request names none (the paper's 10% steps from 50%).
pub const DEFAULT_ALPHAS: [f64; 6] = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
/// Lower end of exact bound curves unless `alpha_min` says otherwise.
pub const DEFAULT_ALPHA_MIN: f64 = 0.5;
/// Most alphas in one request.
pub const MAX_ALPHAS: usize = 101;
/// Most LPs one job may need (directions x (1 + 2 x alphas x muscles)); 100,000
/// directions with all 31 cat muscles at 6 alphas is 37.3 million.
pub const MAX_LPS_PER_JOB: u64 = 50_000_000;
/// Most directions of a job with exact bound curves.
pub const MAX_EXACT_DIRECTIONS: usize = 20_000;

/// A `vectormap` job: per direction the maximum force, and the activation
/// bounds of the listed muscles at each alpha (fractions of that force).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = VectormapRequest)]
pub struct Request {
    /// Model id.
    pub model: String,
    pub directions: DirectionsRequest,
    /// Alphas in (0, 1], at most 101 (default 0.5, 0.6, ..., 1.0; `[]`: maximum
    /// force only), or `"exact"` for exact bound curves on [alpha_min, 1].
    pub alphas: Option<Alphas>,
    /// With `"alphas": "exact"`: the curves' lower end, in (0, 1) (default 0.5).
    #[schema(exclusive_minimum = 0, exclusive_maximum = 1, default = 0.5)]
    pub alpha_min: Option<f64>,
    /// Muscles whose bounds are computed (default: all; `[]`: maximum force only).
    pub muscles: Option<Vec<String>>,
    pub activation_limits: Option<LimitsRequest>,
    /// LP solver (default `fast`).
    pub solver: Option<SolverChoice>,
}

/// A list of alphas, or exact curves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum Alphas {
    Exact(Exact),
    Listed(Vec<f64>),
}

/// Exact bound curves (piecewise-linear in alpha) instead of listed alphas.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Exact {
    Exact,
}

/// Checks `alphas` when it is a list: each in (0, 1], at most `MAX_ALPHAS`.
pub(super) fn check_alphas(r: &mut Reader, obj: &Map<String, Value>) {
    let Some(v) = obj.get("alphas").filter(|v| !v.is_null()) else {
        return;
    };
    let Some(items) = r.array(v, "/alphas") else {
        return;
    };
    if items.len() > MAX_ALPHAS {
        r.error(
            "/alphas",
            format!("at most {MAX_ALPHAS} alphas are accepted"),
        );
        return;
    }
    for (i, a) in items.iter().enumerate() {
        r.number_where(a, &child("/alphas", i), "in (0, 1]", |x| {
            x > 0.0 && x <= 1.0
        });
    }
}

/// Listed alphas sorted ascending without repeats.
pub(super) fn sorted(mut alphas: Vec<f64>) -> Vec<f64> {
    alphas.sort_by(f64::total_cmp);
    alphas.dedup();
    alphas
}

pub(super) fn check_solver(r: &mut Reader, obj: &Map<String, Value>) {
    match obj.get("solver").filter(|v| !v.is_null()) {
        None => {}
        Some(Value::String(s)) if s == "fast" || s == "reference" => {}
        Some(other) => r.error(
            "/solver",
            format!("expected \"fast\" or \"reference\", found {other}"),
        ),
    }
}

/// The LPs of a sweep within `MAX_LPS_PER_JOB`.
pub(super) fn check_size(
    dirs: usize,
    alphas: usize,
    muscles: usize,
    models: usize,
) -> Result<(), Invalid> {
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

/// `"alphas": "exact"` with optional `alpha_min` in (0, 1); `alpha_min` only then.
fn check_exact(r: &mut Reader, obj: &Map<String, Value>) {
    let alpha_min = obj.get("alpha_min").filter(|v| !v.is_null());
    match obj.get("alphas") {
        Some(Value::String(s)) if s == "exact" => {
            if let Some(v) = alpha_min {
                r.number_where(v, "/alpha_min", "in (0, 1)", |x| x > 0.0 && x < 1.0);
            }
        }
        Some(Value::String(s)) => r.error(
            "/alphas",
            format!("expected an array of alphas or \"exact\", found {s:?}"),
        ),
        _ if alpha_min.is_some() => r.error(
            "/alpha_min",
            "alpha_min applies only with \"alphas\": \"exact\"",
        ),
        _ => {}
    }
}

fn check(r: &mut Reader, obj: &Map<String, Value>) {
    params::reject_unknown(
        r,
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
    params::model_id(r, obj, "");
    params::directions(r, obj, "");
    check_exact(r, obj);
    if !obj.get("alphas").is_some_and(Value::is_string) {
        check_alphas(r, obj);
    }
    check_solver(r, obj);
    params::limits(r, obj, "");
    if let Some(v) = obj.get("muscles").filter(|v| !v.is_null())
        && let Some(items) = r.array(v, "/muscles")
    {
        for (i, m) in items.iter().enumerate() {
            r.string(m, &child("/muscles", i));
        }
    }
}

/// The indices of the named muscles in model order, each once (default all).
fn muscle_indices(
    names: Option<&[String]>,
    problem_model: &crate::model::LimbModel,
) -> Result<Vec<usize>, Invalid> {
    let Some(names) = names else {
        return Ok((0..problem_model.n_muscles()).collect());
    };
    let mut r = Reader::new();
    let mut idx: Vec<usize> = (names.iter().enumerate())
        .filter_map(|(i, name)| {
            let j = problem_model.muscle_index(name);
            if j.is_none() {
                r.error(
                    child("/muscles", i),
                    format!("unknown muscle {name:?} in model {:?}", problem_model.name),
                );
            }
            j
        })
        .collect();
    r.finish(())?;
    idx.sort_unstable();
    idx.dedup();
    Ok(idx)
}

/// A validated `vectormap` job.
#[derive(Debug)]
pub struct VectormapJob {
    model_id: String,
    problem: ForceProblem,
    directions: Directions,
    sweep: SweepSpec,
    solver: SolverChoice,
    /// `"alphas": "exact"`: also the exact bound curves on [alpha_min, 1].
    exact: Option<f64>,
}

impl Definition for Kind {
    const NAME: &'static str = "vectormap";
    const SUMMARY: &'static str = "Maximum force per direction and the muscles' activation bounds at fractions alpha of it (or their exact curves)";
    type Request = Request;
    type Result = VectormapResult;
}

#[async_trait::async_trait]
impl JobKind for Kind {
    fn example(&self, model: &str, _motion: &str) -> Value {
        json!({"model": model, "directions": {"fibonacci": 2000}, "alphas": [0.5, 0.7, 0.9, 1.0]})
    }

    fn defaults(&self) -> Value {
        json!({"alphas": DEFAULT_ALPHAS, "activation_limits": {}, "solver": SolverChoice::default()})
    }

    fn figures(&self) -> &'static [&'static str] {
        &[
            "max_force",
            "activation_at_max",
            "width_at_max",
            "bounds",
            "bound_curves",
        ]
    }

    fn chunked(&self) -> bool {
        true
    }

    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid> {
        let req: Request = read_request(body, check)?;
        let model = load_model(&req.model, "/model", inputs).await?;
        let directions = req.directions.directions();
        let exact = match req.alphas {
            Some(Alphas::Exact(_)) => Some(req.alpha_min.unwrap_or(DEFAULT_ALPHA_MIN)),
            _ => None,
        };
        let alphas = match (&req.alphas, exact) {
            // Exact curves also give the bounds at the paper's alphas (from the curves' LPs).
            (_, Some(alpha_min)) => {
                let mut a: Vec<f64> = DEFAULT_ALPHAS
                    .into_iter()
                    .filter(|&a| a >= alpha_min)
                    .collect();
                if a.first() != Some(&alpha_min) {
                    a.insert(0, alpha_min);
                }
                a
            }
            (Some(Alphas::Listed(a)), None) => sorted(a.clone()),
            _ => DEFAULT_ALPHAS.to_vec(),
        };
        let mut muscles = muscle_indices(req.muscles.as_deref(), &model)?;
        // `"alphas": []` or `"muscles": []` asks for no bounds: a max-force map.
        // Either spelling gives the same canonical parameters (both lists
        // empty), so the same computation has one job id.
        let alphas = if alphas.is_empty() || muscles.is_empty() {
            muscles.clear();
            vec![]
        } else {
            alphas
        };
        if exact.is_some() && muscles.is_empty() {
            return Err(Invalid::one(
                "/muscles",
                "exact bound curves need at least one muscle",
            ));
        }
        let limits_req = req.activation_limits.unwrap_or_default();
        let problem = ForceProblem::new(&model, &limits(&Some(limits_req.clone())))?;
        check_size(directions.len(), alphas.len(), muscles.len(), 1)?;
        if exact.is_some() && directions.len() > MAX_EXACT_DIRECTIONS {
            return Err(Invalid::one(
                "/directions",
                format!("exact bound curves are limited to {MAX_EXACT_DIRECTIONS} directions"),
            ));
        }
        let solver = req.solver.unwrap_or_default();
        let canonical = Request {
            model: req.model.clone(),
            directions: DirectionsRequest::canonical(&directions),
            alphas: Some(match exact {
                Some(_) => Alphas::Exact(Exact::Exact),
                None => Alphas::Listed(alphas.clone()),
            }),
            alpha_min: exact,
            muscles: Some(
                muscles
                    .iter()
                    .map(|&j| model.muscles[j].name.clone())
                    .collect(),
            ),
            activation_limits: Some(limits_req),
            solver: Some(solver),
        };
        let job = VectormapJob {
            model_id: req.model,
            problem,
            directions,
            sweep: SweepSpec { alphas, muscles },
            solver,
            exact,
        };
        Ok((json!(canonical), Box::new(job)))
    }
}

impl Job for VectormapJob {
    fn kind(&self) -> &'static str {
        Kind::NAME
    }

    fn size(&self) -> JobSize {
        JobSize {
            directions: (self.directions.len() as u64, "/directions"),
            ..JobSize::default()
        }
    }

    /// Directions, twice with exact curves.
    fn total_work(&self) -> u64 {
        self.directions.len() as u64 * if self.exact.is_some() { 2 } else { 1 }
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        let choice = self.solver;
        let (p, dirs, sweep) = (&self.problem, &self.directions, &self.sweep);
        let vm = vectormap(p, dirs, sweep, &|| make_solver(choice), control)?;
        let muscles = vm.muscles.clone();
        let mut doc = vectormap_doc(&self.model_id, p, choice, vm, None);
        if let Some(alpha_min) = self.exact {
            let c = bound_curves(p, dirs, &sweep.muscles, alpha_min, control)?;
            push_curves(&mut doc, &muscles, &c);
        }
        Ok(doc)
    }

    /// Exact bound curves are computed whole (their jobs are limited in size).
    fn chunked(&self) -> Option<&dyn Chunked> {
        self.exact.is_none().then_some(self as &dyn Chunked)
    }
}

impl Chunked for VectormapJob {
    fn sweep(&self) -> Sweep<'_> {
        Sweep {
            problems: vec![&self.problem],
            specs: vec![self.sweep.clone()],
            directions: &self.directions,
            solver: self.solver,
        }
    }

    /// The bounds are stored as they are: the merge compresses them.
    fn reads_bounds(&self) -> bool {
        false
    }

    fn merged(&self, mut merged: Vec<Merged>) -> ResultDoc {
        let Merged { map, encoded } = merged.swap_remove(0);
        vectormap_doc(&self.model_id, &self.problem, self.solver, map, encoded)
    }
}

/// A `vectormap` result (`GET /v1/jobs/{id}/result`). Shapes: n directions,
/// a alphas and m muscles with bounds; `?alphas=` narrows a to those listed,
/// `?muscles=` narrows `bounds` and `activation_muscles` to those listed.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VectormapResult {
    /// Model id.
    pub model: String,
    /// Unit directions d, (n, 3).
    #[schema(value_type = Vec<super::fields::Vec3>)]
    pub directions: Vec<[f64; 3]>,
    /// Latitude of each direction, degrees, (n).
    pub lat_deg: Vec<f64>,
    /// Longitude of each direction, degrees, (n).
    pub lon_deg: Vec<f64>,
    /// c(d), the largest static endpoint force along d, N, (n); null where the
    /// direction's status is not `ok`.
    pub max_force: Vec<Option<f64>>,
    /// c_min(d), the least force along d the activation floors impose, N (0
    /// without floors), (n).
    pub min_force: Vec<Option<f64>>,
    /// The muscles of `activation_at_max`'s columns: all of the model's, or
    /// those of `?muscles=`.
    pub activation_muscles: Vec<String>,
    /// One activation pattern achieving c(d), (n, activation_muscles), in [0, 1].
    pub activation_at_max: Vec<Vec<Option<f64>>>,
    /// Widest alpha = 1 range (upper - lower) over the muscles with bounds, (n):
    /// how far the activation at maximal force is from unique; null without
    /// alpha 1 among the job's alphas.
    pub width_at_max: Vec<Option<f64>>,
    /// Each direction's status, (n).
    pub status: Vec<crate::feasibility::vectormap::DirectionStatus>,
    /// The alphas of `bounds` (fractions of c(d)), ascending, (a).
    pub alphas: Vec<f64>,
    /// Status per alpha and direction, (a, n).
    pub alpha_status: Vec<Vec<crate::feasibility::vectormap::DirectionStatus>>,
    /// Per muscle (by name), its feasible activation bounds.
    pub bounds: std::collections::BTreeMap<String, MuscleBounds>,
    /// With `"alphas": "exact"`: the curves' lower end.
    pub alpha_min: Option<f64>,
    /// With `"alphas": "exact"`: directions whose curves failed (left empty).
    pub curve_failures: Option<u64>,
    pub provenance: super::results::Provenance,
}

/// One muscle's feasible activation range at each alpha: the least and greatest
/// activation a_j over {a in limits : R F a = J^T alpha c(d) d}.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MuscleBounds {
    /// Least activation, (a, n); null where the alpha is infeasible or failed.
    pub lower: Vec<Vec<Option<f64>>>,
    /// Greatest activation, (a, n).
    pub upper: Vec<Vec<Option<f64>>>,
    /// With `"alphas": "exact"`: per direction, the breakpoints
    /// `[alpha, activation]` of the least activation over [alpha_min, 1]
    /// (linear between them), (n, points, 2).
    #[schema(value_type = Option<Vec<Vec<super::results::Vec2>>>)]
    pub lower_curve: Option<Vec<Vec<[f64; 2]>>>,
    /// As `lower_curve`, for the greatest activation.
    #[schema(value_type = Option<Vec<Vec<super::results::Vec2>>>)]
    pub upper_curve: Option<Vec<Vec<[f64; 2]>>>,
}
