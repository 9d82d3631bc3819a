//! The `vectormap_stats` kind: vectormaps of several models (individuals) on
//! the same directions, with the mean and standard deviation across them of the
//! maximum force and, when alphas are given, of the shared muscles' bounds.

mod result;

pub use result::VectormapStatsResult;

use std::io::Write;

use super::fields::{DirectionsRequest, check_name};
use super::prelude::*;
use super::request::Validate;
use super::sweep::Sweep;
use super::sweep::doc::stats_doc;
use super::sweep::figures::{MAP_SIZE, bounds, bounds_size, force_map};
use super::sweep::request::{AlphaList, check_size};
use super::sweep::result::{Sweeps, table};
use crate::feasibility::stats::{combine, shared_muscles, sweep_specs, vectormap_stats};
use crate::feasibility::{ActivationLimits, ForceProblem};
use crate::lp::choice::{SolverChoice, make_solver};
use crate::result::layout::Stat;
use crate::sphere::Directions;

pub(crate) struct Kind;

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
    pub alphas: Option<AlphaList>,
    /// LP solver (default `fast`).
    pub solver: Option<SolverChoice>,
}

/// What the schema cannot say: each model listed once (statistics across
/// individuals count each individual once), ids without control characters,
/// non-zero directions.
impl Validate for Request {
    fn validate(&self, r: &mut Reader) {
        for (i, id) in self.models.iter().enumerate() {
            let path = child("/models", i);
            check_name(r, id, &path);
            if let Some(first) = self.models[..i].iter().position(|m| m == id) {
                r.error(
                    &path,
                    format!(
                        "model {id:?} is already listed at /models/{first}; list each individual once"
                    ),
                );
            }
        }
        self.directions.check(r, "/directions");
    }
}

/// A validated `vectormap_stats` job.
#[derive(Debug)]
pub(crate) struct StatsJob {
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

    fn write_json(
        &self,
        r: &StoredResult,
        n: &Narrowing,
        w: &mut dyn Write,
    ) -> Result<(), RenderError> {
        result::write_json(r, n, w)
    }

    fn table(&self) -> Option<TableForm> {
        Some(|r, n| table(r, n, Sweeps::Stats))
    }

    fn figures(&self) -> &'static [Figure] {
        &FIGURES
    }

    fn caption(&self, params: &Value) -> Vec<String> {
        super::sweep::result::caption(params)
    }

    fn chunked(&self) -> bool {
        true
    }

    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid> {
        let req: Request = read_request(body)?;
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
        let alphas = req.alphas.unwrap_or_default().sorted();
        let solver = req.solver.unwrap_or_default();
        let n_shared = shared_muscles(&problems).len();
        check_size(directions.len(), alphas.len(), n_shared, problems.len())?;
        let canonical = Request {
            models: req.models.clone(),
            directions: DirectionsRequest::canonical(&directions),
            alphas: Some(AlphaList(alphas.clone())),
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

    /// Every model's sweep, held together until they are combined, and the
    /// statistics taken over them: the stored result holds each model's bounds
    /// (`model_bounds`) beside their means and SDs.
    fn cost(&self) -> crate::jobs::cost::Cost {
        let sweep = self.sweep();
        let shared = sweep.specs.first().map_or(0, |s| s.muscles.len());
        let stats = crate::jobs::cost::mul(&[
            self.directions.len() as u64,
            crate::jobs::cost::mul(&[4, self.alphas.len() as u64, shared as u64]).saturating_add(2),
        ]);
        let (work, values) = (sweep.problems.iter().zip(&sweep.specs))
            .map(|(p, s)| {
                crate::jobs::cost::sweep(
                    self.directions.len(),
                    s.alphas.len(),
                    s.muscles.len(),
                    p.n_muscles(),
                    p.n_dofs(),
                    false,
                )
            })
            .fold((0u64, 0u64), |(w, v), (a, b)| {
                (w.saturating_add(a), v.saturating_add(b))
            });
        crate::jobs::cost::Cost {
            lp_work: (work, "/directions"),
            result_values: (values.saturating_add(stats), "/directions"),
            ..Default::default()
        }
    }

    /// Directions summed over models.
    fn total_work(&self) -> u64 {
        (self.directions.len() * self.problems.len()) as u64
    }

    /// A unit is one direction of one model: its sweep's LPs.
    fn per_unit(&self) -> crate::telemetry::PerUnit {
        crate::telemetry::PerUnit {
            lps: self.sweep().lps_per_direction() as f64 / self.problems.len().max(1) as f64,
            samples: 0.0,
        }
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

    fn split(&self) -> Option<&dyn Split> {
        Some(self)
    }
}

impl StatsJob {
    fn sweep(&self) -> Sweep<'_> {
        Sweep {
            problems: self.problems.iter().collect(),
            specs: sweep_specs(&self.problems, &self.alphas).1,
            directions: &self.directions,
            solver: self.solver,
        }
    }
}

/// Split over its directions ([`Sweep`]), one vectormap per model per chunk;
/// the statistics are taken after the merge.
impl Split for StatsJob {
    fn plan(&self, size: ChunkSize) -> Option<Vec<ChunkPlan>> {
        self.sweep().plan(size)
    }

    fn extent(&self) -> u64 {
        self.directions.len() as u64
    }

    fn run_chunk(&self, chunk: &ChunkRecord, control: &Control) -> Result<Vec<u8>, RunError> {
        self.sweep().run_chunk(chunk, control)
    }

    /// The statistics read every model's bound series: they are merged whole.
    fn merge(&self, parts: Vec<Part>) -> Result<ResultDoc, RunError> {
        let merged = self.sweep().merge(&parts, false)?;
        drop(parts);
        let shared = sweep_specs(&self.problems, &self.alphas).0;
        let maps = merged.into_iter().map(|m| m.map).collect();
        let st = combine(maps, &self.alphas, shared);
        Ok(stats_doc(&self.model_ids, self.solver, &st))
    }
}

static FIGURES: [Figure; 3] = [
    Figure {
        name: "bounds",
        default_size: |r, q| bounds_size(r, q, Sweeps::Stats),
        draw: |ctx, r, q, size| bounds(ctx, r, q, size, Sweeps::Stats),
    },
    Figure {
        name: "mean_max_force",
        default_size: |_, _| MAP_SIZE,
        draw: |ctx, r, q, size| {
            force_map(
                ctx,
                r,
                q,
                size,
                Field::StatMaxForce(Stat::Mean),
                "Mean maximal force across models",
                "mean max force (N)",
            )
        },
    },
    Figure {
        name: "sd_max_force",
        default_size: |_, _| MAP_SIZE,
        draw: |ctx, r, q, size| {
            force_map(
                ctx,
                r,
                q,
                size,
                Field::StatMaxForce(Stat::Sd),
                "SD of maximal force across models",
                "SD of max force (N)",
            )
        },
    },
];
