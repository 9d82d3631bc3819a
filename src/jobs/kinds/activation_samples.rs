//! The `activation_samples` job kind: uniform samples of the feasible activation
//! set of one task (`direction`, `alpha`) or a short list (`tasks`), with their
//! summaries. Everything the kind needs is here: its parameters (validation with
//! JSON paths, canonical form, size), its run, its rendering (JSON, and the
//! samples as CSV/NPY) and the data of its figures; the numerical core is
//! `crate::sampling`.

mod result;

pub use result::ActivationSamplesResult;

use std::io::Write;

use nalgebra::Vector3;

use super::fields::{LimitsRequest, Vec3, array, check_direction, check_name, limits, unit};
use super::prelude::*;
use super::request::Validate;
use crate::feasibility::{ActivationLimits, ForceProblem};
use crate::jobs::split::encode_part;
use crate::lp::LpSolver;
use crate::lp::clarabel::Clarabel;
use crate::sampling::report::task_json;
use crate::sampling::task::sample_chains;
use crate::sampling::{SampleError, SamplerSpec, TaskSamples};

pub(crate) use super::sampler::DEFAULT_SEED;
pub use super::sampler::{DEFAULT_BURN_IN, DEFAULT_CHAINS, DEFAULT_THINNING, DEFAULT_WALK};
pub use super::sampler::{MAX_BURN_IN, MAX_CHAINS, MAX_THINNING, SamplesRequest, WalkName};

pub(crate) const KIND: &str = "activation_samples";

pub(crate) struct Kind;

/// Default samples per task (over all chains).
pub const DEFAULT_SAMPLES: usize = 10_000;
/// Most samples per task.
pub const MAX_SAMPLES: usize = 100_000;
/// Most samples per job, over its tasks (the stored samples: 200,000 x 31 muscles
/// x 8 bytes is 50 MB).
pub(crate) const MAX_TOTAL_SAMPLES: usize = 200_000;
/// Most tasks in one job.
pub const MAX_TASKS: usize = 10;
/// Most walk steps in one job (burn-in and kept, all chains and tasks): about
/// two minutes of one core.
pub(crate) const MAX_STEPS: u64 = 200_000_000;
pub(crate) const DEFAULT_BINS: usize = 40;
pub const MAX_BINS: usize = 200;

/// One task: a unit direction and a level.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    pub direction: Vector3<f64>,
    pub alpha: f64,
}

/// Parameters of an `activation_samples` job.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplesParams {
    pub model: String,
    pub tasks: Vec<Task>,
    /// True when the request listed `tasks` (the result is then a list).
    pub listed: bool,
    pub activation_limits: ActivationLimits,
    pub sampler: SamplerSpec,
    pub bins: usize,
}

/// A task of a listed request: a direction (normalised) and a level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskRequest {
    pub direction: Vec3,
    /// Fraction of the maximum force in `direction`, in (0, 1].
    #[schema(exclusive_minimum = 0, maximum = 1)]
    pub alpha: f64,
}

/// An `activation_samples` job: uniform samples of the activations producing
/// `alpha` times the maximum force in `direction` (or of each of `tasks`).
/// Give either `direction` and `alpha`, or `tasks`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = ActivationSamplesRequest)]
pub struct Request {
    /// Model id.
    pub model: String,
    /// The one task's force direction (normalised).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<Vec3>,
    /// The one task's level, in (0, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0, maximum = 1)]
    pub alpha: Option<f64>,
    /// 1 to 10 tasks (the result is then a list).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(min_items = 1, max_items = 10)]
    pub tasks: Option<Vec<TaskRequest>>,
    pub activation_limits: Option<LimitsRequest>,
    /// Samples per task over all chains, 1 to 100,000 and at least 2 per chain
    /// (default 10,000; samples x tasks at most 200,000).
    #[schema(minimum = 1, maximum = 100_000, default = 10_000)]
    pub samples: Option<usize>,
    /// Independent chains, 1 to 16 (default 4).
    #[schema(minimum = 1, maximum = 16, default = 4)]
    pub chains: Option<usize>,
    /// Steps between kept samples, 1 to 10,000 (default 200).
    #[schema(minimum = 1, maximum = 10_000, default = 200)]
    pub thinning: Option<u64>,
    /// Steps per chain before it keeps samples, 0 to 10,000,000 (default
    /// 5,000). All steps of a job: at most 200,000,000.
    #[schema(minimum = 0, maximum = 10_000_000, default = 5_000)]
    pub burn_in: Option<u64>,
    /// Seed of the chains' random streams, an unsigned 64-bit integer (default 1).
    #[schema(minimum = 0, default = 1)]
    pub seed: Option<u64>,
    /// The walk (default `coordinate_hit_and_run`).
    pub walk: Option<WalkName>,
    /// Histogram bins of the marginals, 2 to 200 (default 40).
    #[schema(minimum = 2, maximum = 200, default = 40)]
    pub bins: Option<usize>,
}

/// What the schema cannot say: the id without control characters, either
/// one task (`direction` and `alpha`) or `tasks`, non-zero directions,
/// ordered limits, and at least 2 samples per chain.
impl Validate for Request {
    fn validate(&self, r: &mut Reader) {
        check_name(r, &self.model, "/model");
        match &self.tasks {
            Some(tasks) => {
                for (key, given) in [
                    ("/direction", self.direction.is_some()),
                    ("/alpha", self.alpha.is_some()),
                ] {
                    if given {
                        r.error(key, "give either direction and alpha, or tasks, not both");
                    }
                }
                for (i, t) in tasks.iter().enumerate() {
                    check_direction(r, &t.direction, &child(&child("/tasks", i), "direction"));
                }
            }
            None => {
                match &self.direction {
                    Some(d) => check_direction(r, d, "/direction"),
                    None => r.error("/direction", "required field is missing"),
                }
                if self.alpha.is_none() {
                    r.error("/alpha", "required field is missing");
                }
            }
        }
        if let Some(l) = &self.activation_limits {
            l.check(r, "/activation_limits");
        }
        self.sampler().check(r, "/samples", DEFAULT_SAMPLES);
    }
}

impl Request {
    /// The sampler's options of the request.
    fn sampler(&self) -> SamplesRequest {
        SamplesRequest {
            samples: self.samples,
            chains: self.chains,
            thinning: self.thinning,
            burn_in: self.burn_in,
            seed: self.seed,
            walk: self.walk,
        }
    }
}

impl SamplesParams {
    /// The parameters of a checked request, defaults filled in, within the
    /// job's limits on samples and walk steps.
    pub fn new(req: &Request) -> Result<Self, Invalid> {
        let task = |d: Vec3, alpha: f64| Task {
            direction: unit(d),
            alpha,
        };
        let (listed, tasks) = match (&req.tasks, req.direction, req.alpha) {
            (Some(t), _, _) => (true, t.iter().map(|t| task(t.direction, t.alpha)).collect()),
            (None, Some(d), Some(a)) => (false, vec![task(d, a)]),
            _ => return Err(Invalid::one("/direction", "required field is missing")),
        };
        let out = SamplesParams {
            model: req.model.clone(),
            tasks,
            listed,
            activation_limits: limits(&req.activation_limits),
            sampler: req.sampler().spec(DEFAULT_SAMPLES),
            bins: req.bins.unwrap_or(DEFAULT_BINS),
        };
        let total = out.tasks.len() * out.sampler.samples;
        if total > MAX_TOTAL_SAMPLES {
            return Err(Invalid::one(
                "/samples",
                format!("samples x tasks = {total} exceeds {MAX_TOTAL_SAMPLES}"),
            ));
        }
        if out.steps() > MAX_STEPS {
            return Err(Invalid::one(
                "/thinning",
                format!(
                    "the walk would take {} steps (tasks x (chains x burn_in + samples x thinning)); at most {MAX_STEPS}",
                    out.steps()
                ),
            ));
        }
        Ok(out)
    }

    /// Walk steps of the whole job (the unit of progress).
    pub fn steps(&self) -> u64 {
        self.tasks.len() as u64 * self.sampler.steps()
    }

    /// Samples of the whole job (its Monte Carlo iterations, for per-user limits).
    pub(crate) fn total_samples(&self) -> u64 {
        (self.tasks.len() * self.sampler.samples) as u64
    }

    /// The canonical request: defaults filled in; a single task stays
    /// `direction` + `alpha`.
    pub fn canonical(&self, activation_limits: LimitsRequest) -> Request {
        let s = &self.sampler;
        let (direction, alpha, tasks) = if self.listed {
            let tasks = self.tasks.iter().map(|t| TaskRequest {
                direction: array(&t.direction),
                alpha: t.alpha,
            });
            (None, None, Some(tasks.collect()))
        } else {
            let t = &self.tasks[0];
            (Some(array(&t.direction)), Some(t.alpha), None)
        };
        Request {
            model: self.model.clone(),
            direction,
            alpha,
            tasks,
            activation_limits: Some(activation_limits),
            samples: Some(s.samples),
            chains: Some(s.chains),
            thinning: Some(s.thinning),
            burn_in: Some(s.burn_in),
            seed: Some(s.seed),
            walk: Some(s.walk.into()),
            bins: Some(self.bins),
        }
    }
}

#[derive(Debug)]
struct Samples {
    problem: ForceProblem,
    params: SamplesParams,
}

impl Definition for Kind {
    const NAME: &'static str = KIND;
    const SUMMARY: &'static str = "Uniform samples of the feasible activation set of one task (or a few), with their summaries";
    type Request = Request;
    type Result = ActivationSamplesResult;
}

#[async_trait::async_trait]
impl JobKind for Kind {
    fn example(&self, model: &str, _motion: &str) -> Value {
        json!({"model": model, "direction": [-1, 0, 0], "alpha": 0.7, "samples": 2000})
    }

    fn defaults(&self) -> Value {
        json!({
            "activation_limits": {},
            "samples": DEFAULT_SAMPLES,
            "chains": DEFAULT_CHAINS,
            "thinning": DEFAULT_THINNING,
            "burn_in": DEFAULT_BURN_IN,
            "seed": DEFAULT_SEED,
            "walk": WalkName::from(DEFAULT_WALK),
            "bins": DEFAULT_BINS,
        })
    }

    fn write_json(
        &self,
        r: &StoredResult,
        n: &Narrowing,
        w: &mut dyn Write,
    ) -> Result<(), RenderError> {
        result::write_json(KIND, r, n, w)
    }

    fn table(&self) -> Option<TableForm> {
        Some(result::table)
    }

    fn figures(&self) -> &'static [Figure] {
        &result::FIGURES
    }

    fn caption(&self, params: &Value) -> Vec<String> {
        result::caption(params)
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
        let params = SamplesParams::new(&req)?;
        let model = load_model(&req.model, "/model", inputs).await?;
        let problem = ForceProblem::new(&model, &params.activation_limits)?;
        let canonical = params.canonical(req.activation_limits.unwrap_or_default());
        Ok((json!(canonical), Box::new(Samples { problem, params })))
    }
}

impl Job for Samples {
    fn kind(&self) -> &'static str {
        KIND
    }

    /// Its samples count as Monte Carlo iterations for per-user limits.
    fn size(&self) -> JobSize {
        JobSize {
            iterations: (self.params.total_samples(), "/samples"),
            ..JobSize::default()
        }
    }

    /// Each task's set-up on its muscles, its walk, and the samples stored
    /// (samples x muscles).
    fn cost(&self) -> crate::jobs::cost::Cost {
        use crate::jobs::cost::mul;
        let n = self.problem.n_muscles() as u64;
        let tasks = self.params.tasks.len() as u64;
        crate::jobs::cost::Cost {
            setup_work: (mul(&[tasks, n, n, n]), "/model"),
            walk_work: (mul(&[self.params.steps(), n]), "/samples"),
            result_values: (mul(&[self.params.total_samples(), n]), "/samples"),
            ..Default::default()
        }
    }

    fn total_work(&self) -> u64 {
        self.params.steps()
    }

    /// A unit is a walk step; the samples are a fixed share of them.
    fn per_unit(&self) -> crate::telemetry::PerUnit {
        crate::telemetry::PerUnit {
            lps: 0.0,
            samples: self.params.total_samples() as f64 / self.params.steps().max(1) as f64,
        }
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        run(&self.problem, &self.params, control)
    }

    fn split(&self) -> Option<&dyn Split> {
        Some(self)
    }
}

/// Runs the job: each task's chains in parallel, tasks in order. Stores the
/// summaries whole in the header and each task's samples as `samples/{t}`
/// (rows x muscles).
pub fn run(
    problem: &ForceProblem,
    params: &SamplesParams,
    control: &Control,
) -> Result<ResultDoc, RunError> {
    let chains = 0..params.sampler.chains;
    let tasks = (0..params.tasks.len())
        .map(|t| sample(problem, params, t, chains.clone(), control))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(result_doc(problem, params, tasks))
}

/// Task `t` walked by the chains `chains` ([`sample_chains`]).
fn sample(
    problem: &ForceProblem,
    params: &SamplesParams,
    t: usize,
    chains: std::ops::Range<usize>,
    control: &Control,
) -> Result<TaskSamples, RunError> {
    let task = &params.tasks[t];
    sample_chains(
        problem,
        t,
        &task.direction,
        task.alpha,
        &params.sampler,
        chains,
        control,
    )
    .map_err(|e| match e {
        SampleError::Cancelled(c) => RunError::Cancelled(c),
        SampleError::Solver(e) => RunError::Failed(format!("task {t}: {e}")),
    })
}

/// The stored result of the sampled tasks (all their chains).
fn result_doc(
    problem: &ForceProblem,
    params: &SamplesParams,
    samples: Vec<TaskSamples>,
) -> ResultDoc {
    let mut tasks = vec![];
    let mut arrays = vec![];
    for s in samples {
        tasks.push(task_json(problem, &s, params.bins));
        arrays.push((s.n_samples(), s.walk.samples));
    }
    let result = if params.listed {
        json!({"tasks": tasks})
    } else {
        tasks.pop().expect("one task")
    };
    let mut doc = ResultDoc::new(json!({
        "result": result,
        "muscles": problem.muscles,
        "sampler": params.sampler.describe(),
        "solver": Clarabel::new().describe(),
    }));
    let n = problem.n_muscles();
    for (t, (rows, data)) in arrays.into_iter().enumerate() {
        doc.push(Field::Samples(t), vec![rows, n], data);
    }
    doc
}

/// Walk steps below which a job runs whole (about a second of one core).
pub(crate) const SPLIT_STEPS: u64 = 2_000_000;

/// Split into one chunk per chain (each over every task), for jobs of two or
/// more chains and at least [`SPLIT_STEPS`] steps; units are walk steps.
impl Split for Samples {
    fn plan(&self, _size: ChunkSize) -> Option<Vec<ChunkPlan>> {
        let params = &self.params;
        let chains = params.sampler.chains as u64;
        if chains < 2 || params.steps() < SPLIT_STEPS {
            return None;
        }
        let tasks = params.tasks.len() as u64;
        Some(
            (0..chains)
                .map(|c| ChunkPlan {
                    start: c,
                    end: c + 1,
                    units: tasks * params.sampler.chain_steps(c as usize..c as usize + 1),
                })
                .collect(),
        )
    }

    /// Chains.
    fn extent(&self) -> u64 {
        self.params.sampler.chains as u64
    }

    /// The chunk's chains of every task: arrays `samples/{t}`.
    fn run_chunk(&self, chunk: &ChunkRecord, control: &Control) -> Result<Vec<u8>, RunError> {
        let (problem, params) = (&self.problem, &self.params);
        let chains = chunk.start as usize..chunk.end as usize;
        if chains.is_empty() || chains.end > params.sampler.chains {
            return Err(RunError::Failed(format!(
                "chunk {}: chains {chains:?} of {}",
                chunk.index, params.sampler.chains
            )));
        }
        let t0 = std::time::Instant::now();
        control.set_total(params.tasks.len() as u64 * params.sampler.chain_steps(chains.clone()));
        let mut doc = ResultDoc::new(json!({}));
        let n = problem.n_muscles();
        for t in 0..params.tasks.len() {
            let s = sample(problem, params, t, chains.clone(), control)?;
            doc.push(Field::Samples(t), vec![s.n_samples(), n], s.walk.samples);
        }
        Ok(encode_part(doc, t0))
    }

    /// Each task's LP answer and centre again (no chains), with the chunks'
    /// samples appended in chain order: the result of the job run whole.
    fn merge(&self, parts: Vec<Part>) -> Result<ResultDoc, RunError> {
        let (problem, params) = (&self.problem, &self.params);
        let spec = &params.sampler;
        let mut tasks = (0..params.tasks.len())
            .map(|t| sample(problem, params, t, 0..0, &Control::new()))
            .collect::<Result<Vec<_>, _>>()?;
        for part in parts {
            for (t, task) in tasks.iter_mut().enumerate() {
                task.walk.samples.extend(part.array(&Field::Samples(t))?);
            }
        }
        for task in &mut tasks {
            if task.walk.status == crate::sampling::Status::Ok {
                task.walk.chain_lengths = (0..spec.chains).map(|c| spec.chain_len(c)).collect();
            }
            if task.walk.samples.len()
                != task.walk.chain_lengths.iter().sum::<usize>() * problem.n_muscles()
            {
                return Err(RunError::Failed(
                    "chunks' samples do not fit the chains".into(),
                ));
            }
        }
        Ok(result_doc(problem, params, tasks))
    }
}
