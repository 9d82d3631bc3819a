//! The `vectormap_stats` kind: vectormaps of several models (individuals) on
//! the same directions, with the mean and standard deviation across them of the
//! maximum force and, when alphas are given, of the shared muscles' bounds.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};
use utoipa::ToSchema;

use super::fields::{DirectionsRequest, SolverChoice, load_model};
use super::vectormap::{check_alphas, check_size, check_solver, sorted};
use super::{Definition, Job, JobKind, read_request};
use crate::control::Control;
use crate::feasibility::stats::{combine, shared_muscles, sweep_specs, vectormap_stats};
use crate::feasibility::{ActivationLimits, ForceProblem, params};
use crate::jobs::chunks::{Chunked, Merged, Sweep};
use crate::jobs::run::{RunError, make_solver, stats_doc};
use crate::jobs::spec::{Inputs, JobSize};
use crate::model::fields::{Invalid, Reader, child};
use crate::sphere::Directions;
use crate::store::codec::ResultDoc;

pub struct Kind;

/// Most models in one `vectormap_stats` job.
pub const MAX_MODELS_PER_STATS: usize = 20;

/// A `vectormap_stats` job: statistics across individuals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = VectormapStatsRequest)]
pub struct Request {
    /// Model ids, 2 to 20, each once.
    #[schema(min_items = 2, max_items = 20)]
    pub models: Vec<String>,
    pub directions: DirectionsRequest,
    /// Alphas in (0, 1] for bound statistics, at most 101 (default `[]`:
    /// maximum force only, as the paper's Figure 3).
    pub alphas: Option<Vec<f64>>,
    /// LP solver (default `fast`).
    pub solver: Option<SolverChoice>,
}

fn check(r: &mut Reader, obj: &Map<String, Value>) {
    match obj.get("models") {
        Some(Value::Array(a)) if a.len() >= 2 && a.len() <= MAX_MODELS_PER_STATS => {
            for (i, v) in a.iter().enumerate() {
                let path = child("/models", i);
                let Some(id) = v.as_str() else {
                    r.error(&path, "expected a model id (string)");
                    continue;
                };
                // Statistics across individuals count each individual once.
                if let Some(first) = a[..i].iter().position(|m| m.as_str() == Some(id)) {
                    r.error(
                        &path,
                        format!(
                            "model {id:?} is already listed at /models/{first}; list each individual once"
                        ),
                    );
                }
            }
        }
        Some(_) => r.error(
            "/models",
            format!("expected an array of 2 to {MAX_MODELS_PER_STATS} model ids"),
        ),
        None => r.error("/models", "required field is missing"),
    }
    params::reject_unknown(r, obj, "", &["models", "directions", "alphas", "solver"]);
    params::directions(r, obj, "");
    check_alphas(r, obj);
    check_solver(r, obj);
}

/// A validated `vectormap_stats` job.
#[derive(Debug)]
pub struct StatsJob {
    model_ids: Vec<String>,
    problems: Vec<ForceProblem>,
    directions: Directions,
    alphas: Vec<f64>,
    solver: SolverChoice,
}

impl Definition for Kind {
    const NAME: &'static str = "vectormap_stats";
    const SUMMARY: &'static str = "Mean and standard deviation across individuals of the maximum force (and shared muscles' bounds)";
    type Request = Request;
    type Result = VectormapStatsResult;
}

#[async_trait::async_trait]
impl JobKind for Kind {
    fn example(&self, model: &str, _motion: &str) -> Value {
        json!({"models": [model, format!("{model}_2")], "directions": {"fibonacci": 1000}})
    }

    fn defaults(&self) -> Value {
        json!({"alphas": [], "solver": SolverChoice::default()})
    }

    fn figures(&self) -> &'static [&'static str] {
        &["bounds", "mean_max_force", "sd_max_force"]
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
        let mut problems = Vec::new();
        for (i, id) in req.models.iter().enumerate() {
            let path = child("/models", i);
            let model = load_model(id, &path, inputs).await?;
            problems.push(
                ForceProblem::new(&model, &ActivationLimits::default())
                    .map_err(|e| Invalid::one(&path, e.to_string()))?,
            );
        }
        let directions = req.directions.directions();
        let alphas = sorted(req.alphas.unwrap_or_default());
        let solver = req.solver.unwrap_or_default();
        let n_shared = shared_muscles(&problems).len();
        check_size(directions.len(), alphas.len(), n_shared, problems.len())?;
        let canonical = Request {
            models: req.models.clone(),
            directions: DirectionsRequest::canonical(&directions),
            alphas: Some(alphas.clone()),
            solver: Some(solver),
        };
        let job = StatsJob {
            model_ids: req.models,
            problems,
            directions,
            alphas,
            solver,
        };
        Ok((json!(canonical), Box::new(job)))
    }
}

impl Job for StatsJob {
    fn kind(&self) -> &'static str {
        Kind::NAME
    }

    fn size(&self) -> JobSize {
        JobSize {
            directions: (self.total_work(), "/directions"),
            ..JobSize::default()
        }
    }

    /// Directions summed over models.
    fn total_work(&self) -> u64 {
        (self.directions.len() * self.problems.len()) as u64
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        let choice = self.solver;
        let st = vectormap_stats(
            &self.problems,
            &self.directions,
            &self.alphas,
            &|| make_solver(choice),
            control,
        )?;
        Ok(stats_doc(&self.model_ids, choice, &st))
    }

    fn chunked(&self) -> Option<&dyn Chunked> {
        Some(self)
    }
}

impl Chunked for StatsJob {
    fn sweep(&self) -> Sweep<'_> {
        Sweep {
            problems: self.problems.iter().collect(),
            specs: sweep_specs(&self.problems, &self.alphas).1,
            directions: &self.directions,
            solver: self.solver,
        }
    }

    fn reads_bounds(&self) -> bool {
        true
    }

    fn merged(&self, merged: Vec<Merged>) -> ResultDoc {
        let shared = sweep_specs(&self.problems, &self.alphas).0;
        let maps = merged.into_iter().map(|m| m.map).collect();
        let st = combine(maps, &self.alphas, shared);
        stats_doc(&self.model_ids, self.solver, &st)
    }
}

/// A `vectormap_stats` result. Shapes: n directions, k models, a alphas and
/// the shared muscles' bounds; `?alphas=` narrows a, `?muscles=` narrows
/// `bounds` (an empty `?muscles=` leaves them out).
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VectormapStatsResult {
    /// Model ids, each once, (k).
    pub models: Vec<String>,
    /// Unit directions d, (n, 3).
    #[schema(value_type = Vec<super::fields::Vec3>)]
    pub directions: Vec<[f64; 3]>,
    /// Latitude of each direction, degrees, (n).
    pub lat_deg: Vec<f64>,
    /// Longitude of each direction, degrees, (n).
    pub lon_deg: Vec<f64>,
    /// Mean over the models of c(d), N, (n).
    pub mean_max_force: Vec<Option<f64>>,
    /// Sample standard deviation (n - 1) over the models of c(d), N, (n).
    pub sd_max_force: Vec<Option<f64>>,
    /// Each model's c(d) and statuses, (k).
    pub per_model: Vec<ModelMaxForce>,
    /// Muscles every model has (by name), whose bound statistics are computed;
    /// all of them even when `?muscles=` narrows `bounds`.
    pub shared_muscles: Vec<String>,
    /// The alphas of `bounds`, ascending, (a); empty: max force only.
    pub alphas: Vec<f64>,
    /// Per shared muscle, mean and SD over the models of its bounds.
    pub bounds: std::collections::BTreeMap<String, StatBounds>,
    pub provenance: super::results::Provenance,
}

/// One model's maximum force per direction.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelMaxForce {
    /// Model id.
    pub model: String,
    /// c(d), N, (n).
    pub max_force: Vec<Option<f64>>,
    /// Each direction's status, (n).
    pub status: Vec<crate::feasibility::vectormap::DirectionStatus>,
}

/// Mean and SD over the models of one muscle's bounds, each (a, n); null where
/// a model has no bound there.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StatBounds {
    pub mean_lower: Vec<Vec<Option<f64>>>,
    pub sd_lower: Vec<Vec<Option<f64>>>,
    pub mean_upper: Vec<Vec<Option<f64>>>,
    pub sd_upper: Vec<Vec<Option<f64>>>,
}
