//! The `vectormap` kind: the maximum force of a model in each direction, the
//! activation bounds of its muscles at levels alpha of that force and,
//! with `"alphas": "exact"`, their exact curves over [alpha_min, 1].

mod figures;
mod result;

pub use result::VectormapResult;
pub use result::curves;

use std::io::Write;

use super::fields::{DirectionsRequest, LimitsRequest, check_name, limits};
use super::prelude::*;
use super::request::Validate;
use super::sweep::Sweep;
use super::sweep::doc::{push_curves, vectormap_doc};
use super::sweep::merge::Merged;
use super::sweep::request::{AlphaList, check_size};
use super::sweep::result::{Sweeps, table};
use crate::feasibility::curves::bound_curves;
use crate::feasibility::{ForceProblem, SweepSpec, vectormap};
use crate::lp::choice::{SolverChoice, make_solver};
use crate::sphere::Directions;

pub(crate) struct Kind;

/// Alphas used when a request names none (the paper's 10% steps from 50%).
pub(crate) const DEFAULT_ALPHAS: [f64; 6] = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
/// Lower end of exact bound curves unless `alpha_min` says otherwise.
pub(crate) const DEFAULT_ALPHA_MIN: f64 = 0.5;
/// Most directions of a job with exact bound curves.
pub(crate) const MAX_EXACT_DIRECTIONS: usize = 20_000;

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
    Listed(AlphaList),
}

/// Exact bound curves (piecewise-linear in alpha) instead of listed alphas.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Exact {
    Exact,
}

/// What the schema cannot say: names without control characters, non-zero
/// directions, ordered limits, and `alpha_min` only with exact curves.
impl Validate for Request {
    fn validate(&self, r: &mut Reader) {
        check_name(r, &self.model, "/model");
        self.directions.check(r, "/directions");
        if self.alpha_min.is_some() && !matches!(self.alphas, Some(Alphas::Exact(_))) {
            r.error(
                "/alpha_min",
                "alpha_min applies only with \"alphas\": \"exact\"",
            );
        }
        for (i, m) in self.muscles.iter().flatten().enumerate() {
            check_name(r, m, &child("/muscles", i));
        }
        if let Some(l) = &self.activation_limits {
            l.check(r, "/activation_limits");
        }
    }
}

/// The indices of the named muscles in model order, each once (default all).
pub(super) fn muscle_indices(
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
pub(crate) struct VectormapJob {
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

    fn write_json(
        &self,
        r: &StoredResult,
        n: &Narrowing,
        w: &mut dyn Write,
    ) -> Result<(), RenderError> {
        result::write_json(r, n, w)
    }

    fn table(&self) -> Option<TableForm> {
        Some(|r, n| table(r, n, Sweeps::One))
    }

    fn figures(&self) -> &'static [Figure] {
        &figures::FIGURES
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
            (Some(Alphas::Listed(a)), None) => a.sorted(),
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
                None => Alphas::Listed(AlphaList(alphas.clone())),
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

    fn cost(&self) -> crate::jobs::cost::Cost {
        let p = &self.problem;
        let (work, values) = crate::jobs::cost::sweep(
            self.directions.len(),
            self.sweep.alphas.len(),
            self.sweep.muscles.len(),
            p.n_muscles(),
            p.n_dofs(),
            self.exact.is_some(),
        );
        crate::jobs::cost::Cost {
            lp_work: (work, "/directions"),
            result_values: (values, "/directions"),
            ..Default::default()
        }
    }

    /// Directions, twice with exact curves.
    fn total_work(&self) -> u64 {
        self.directions.len() as u64 * if self.exact.is_some() { 2 } else { 1 }
    }

    /// The sweep's LPs per direction (spread over both passes with exact curves).
    fn per_unit(&self) -> crate::telemetry::PerUnit {
        let passes = if self.exact.is_some() { 2.0 } else { 1.0 };
        crate::telemetry::PerUnit {
            lps: self.sweep().lps_per_direction() as f64 / passes,
            samples: 0.0,
        }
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
    fn split(&self) -> Option<&dyn Split> {
        self.exact.is_none().then_some(self as &dyn Split)
    }
}

impl VectormapJob {
    fn sweep(&self) -> Sweep<'_> {
        Sweep {
            problems: vec![&self.problem],
            specs: vec![self.sweep.clone()],
            directions: &self.directions,
            solver: self.solver,
        }
    }
}

/// Split over its directions ([`Sweep`]).
impl Split for VectormapJob {
    fn plan(&self, size: ChunkSize) -> Option<Vec<ChunkPlan>> {
        self.sweep().plan(size)
    }

    fn extent(&self) -> u64 {
        self.directions.len() as u64
    }

    fn run_chunk(&self, chunk: &ChunkRecord, control: &Control) -> Result<Vec<u8>, RunError> {
        self.sweep().run_chunk(chunk, control)
    }

    /// The bounds are stored as they are: the merge compresses them.
    fn merge(&self, parts: Vec<Part>) -> Result<ResultDoc, RunError> {
        let Merged { map, encoded } = self.sweep().merge(&parts, true)?.swap_remove(0);
        drop(parts);
        Ok(vectormap_doc(
            &self.model_id,
            &self.problem,
            self.solver,
            map,
            encoded,
        ))
    }
}
