//! The `activation_samples` job kind: uniform samples of the feasible activation
//! set of one task (`direction`, `alpha`) or a short list (`tasks`), with their
//! summaries. Everything the kind needs is here: its parameters (validation with
//! JSON paths, canonical form, size), its run, its rendering (JSON, and the
//! samples as CSV/NPY) and the data of its figures; the numerical core is
//! `crate::sampling`.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};
use utoipa::ToSchema;

use super::fields::{LimitsRequest, Vec3, array, limits, load_model, unit};
use super::{Definition, Job, JobKind, read_request};
use crate::control::Control;
use crate::feasibility::{ActivationLimits, ForceProblem, params};
use crate::jobs::chunks::{ChunkSize, Part, Split, encode_part};
use crate::jobs::layout::Field;
use crate::jobs::render::{Narrowing, RenderError};
use crate::jobs::run::RunError;
use crate::jobs::spec::{Inputs, JobSize};
use crate::lp::LpSolver;
use crate::lp::clarabel::Clarabel;
use crate::model::fields::{FieldError, Invalid, Reader, child};
use crate::sampling::report::task_json;
use crate::sampling::task::sample_chains;
use crate::sampling::{SampleError, SamplerSpec, TaskSamples, Walk};
use crate::store::codec::{ResultDoc, StoredResult};
use crate::store::{ChunkPlan, ChunkRecord};

pub const KIND: &str = "activation_samples";

pub struct Kind;

/// Default samples per task (over all chains).
pub const DEFAULT_SAMPLES: usize = 10_000;
/// Most samples per task.
pub const MAX_SAMPLES: usize = 100_000;
/// Most samples per job, over its tasks (the stored samples: 200,000 x 31 muscles
/// x 8 bytes is 50 MB).
pub const MAX_TOTAL_SAMPLES: usize = 200_000;
/// Most tasks in one job.
pub const MAX_TASKS: usize = 10;
pub const DEFAULT_CHAINS: usize = 4;
pub const MAX_CHAINS: usize = 16;
/// Default steps between kept samples: the default walk needs 300-700 steps
/// per effective sample of its slowest muscle on the benchmark's tasks (cats
/// 24-D, the gait2392 leg 36-D), so 10,000 samples 200 steps apart give a
/// min-muscle ESS of 2,800-6,300 there (`benches/sampler.rs`, README).
pub const DEFAULT_THINNING: u64 = 200;
pub const MAX_THINNING: u64 = 10_000;
/// Default burn-in per chain, in steps: the chains start at the centre of the
/// set's maximum-volume inscribed ellipsoid, and this is 7 or more of the
/// slowest muscle's autocorrelation times on the benchmark's tasks.
pub const DEFAULT_BURN_IN: u64 = 5_000;
pub const MAX_BURN_IN: u64 = 10_000_000;
/// Most walk steps in one job (burn-in and kept, all chains and tasks): about
/// two minutes of one core.
pub const MAX_STEPS: u64 = 200_000_000;
/// Default walk: coordinate hit-and-run gave 1.3-2.5x the min-muscle ESS per
/// CPU-second of hit-and-run over the benchmark's tasks (README).
pub const DEFAULT_WALK: Walk = Walk::Coordinate;
pub const DEFAULT_BINS: usize = 40;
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

/// The random walk.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum WalkName {
    HitAndRun,
    CoordinateHitAndRun,
}

impl From<WalkName> for Walk {
    fn from(w: WalkName) -> Walk {
        match w {
            WalkName::HitAndRun => Walk::HitAndRun,
            WalkName::CoordinateHitAndRun => Walk::Coordinate,
        }
    }
}

impl From<Walk> for WalkName {
    fn from(w: Walk) -> WalkName {
        match w {
            Walk::HitAndRun => WalkName::HitAndRun,
            Walk::Coordinate => WalkName::CoordinateHitAndRun,
        }
    }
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

fn check_task(r: &mut Reader, obj: &Map<String, Value>, path: &str) {
    if let Some(v) = r.required(obj, "direction", path) {
        crate::sphere::unit_vector(r, v, &child(path, "direction"));
    }
    if let Some(v) = r.required(obj, "alpha", path) {
        r.number_where(v, &child(path, "alpha"), "in (0, 1]", |a| {
            a > 0.0 && a <= 1.0
        });
    }
}

fn optional_count(
    r: &mut Reader,
    obj: &Map<String, Value>,
    key: &str,
    min: u64,
    max: u64,
    default: u64,
) -> Option<u64> {
    match obj.get(key) {
        None | Some(Value::Null) => Some(default),
        Some(v) => r.count(v, &child("", key), min, max).map(|n| n as u64),
    }
}

/// The field checks of a request, each fault with its path.
fn check(r: &mut Reader, obj: &Map<String, Value>) {
    params::reject_unknown(
        r,
        obj,
        "",
        &[
            "model",
            "direction",
            "alpha",
            "tasks",
            "activation_limits",
            "samples",
            "chains",
            "thinning",
            "burn_in",
            "seed",
            "walk",
            "bins",
        ],
    );
    params::model_id(r, obj, "");
    if let Some(tasks) = obj.get("tasks").filter(|t| !t.is_null()) {
        for key in ["direction", "alpha"] {
            if obj.get(key).is_some_and(|v| !v.is_null()) {
                r.error(
                    child("", key),
                    "give either direction and alpha, or tasks, not both",
                );
            }
        }
        match r.array(tasks, "/tasks") {
            Some(items) if items.is_empty() || items.len() > MAX_TASKS => {
                r.error(
                    "/tasks",
                    format!("expected 1 to {MAX_TASKS} tasks, found {}", items.len()),
                );
            }
            Some(items) => {
                for (i, t) in items.iter().enumerate() {
                    let p = child("/tasks", i);
                    if let Some(o) = r.object(t, &p) {
                        params::reject_unknown(r, o, &p, &["direction", "alpha"]);
                        check_task(r, o, &p);
                    }
                }
            }
            None => {}
        }
    } else {
        check_task(r, obj, "");
    }
    params::limits(r, obj, "");
    let samples = optional_count(
        r,
        obj,
        "samples",
        1,
        MAX_SAMPLES as u64,
        DEFAULT_SAMPLES as u64,
    );
    let chains = optional_count(
        r,
        obj,
        "chains",
        1,
        MAX_CHAINS as u64,
        DEFAULT_CHAINS as u64,
    );
    optional_count(r, obj, "thinning", 1, MAX_THINNING, DEFAULT_THINNING);
    optional_count(r, obj, "burn_in", 0, MAX_BURN_IN, DEFAULT_BURN_IN);
    optional_count(r, obj, "bins", 2, MAX_BINS as u64, DEFAULT_BINS as u64);
    params::seed(r, obj, "");
    if let Some(v) = obj.get("walk").filter(|v| !v.is_null())
        && let Some(s) = r.string(v, "/walk")
        && Walk::parse(&s).is_none()
    {
        r.error(
            "/walk",
            format!("expected one of {}, found {s:?}", Walk::NAMES.join(", ")),
        );
    }
    if let (Some(s), Some(c)) = (samples, chains)
        && s < 2 * c
    {
        r.error(
            "/samples",
            format!(
                "expected at least 2 samples per chain ({} for {c} chains), found {s}",
                2 * c
            ),
        );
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
            sampler: SamplerSpec {
                samples: req.samples.unwrap_or(DEFAULT_SAMPLES),
                chains: req.chains.unwrap_or(DEFAULT_CHAINS),
                thinning: req.thinning.unwrap_or(DEFAULT_THINNING),
                burn_in: req.burn_in.unwrap_or(DEFAULT_BURN_IN),
                seed: req.seed.unwrap_or(1),
                walk: req.walk.map_or(DEFAULT_WALK, Walk::from),
            },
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
    pub fn total_samples(&self) -> u64 {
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
            "seed": 1,
            "walk": WalkName::from(DEFAULT_WALK),
            "bins": DEFAULT_BINS,
        })
    }

    fn figures(&self) -> &'static [&'static str] {
        &["sample_marginals", "sample_correlation", "sample_costs"]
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

    fn total_work(&self) -> u64 {
        self.params.steps()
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
        arrays.push((s.n_samples(), s.samples));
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
pub const SPLIT_STEPS: u64 = 2_000_000;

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
            doc.push(Field::Samples(t), vec![s.n_samples(), n], s.samples);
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
                task.samples.extend(part.array(&Field::Samples(t))?);
            }
        }
        for task in &mut tasks {
            if task.status == crate::sampling::Status::Ok {
                task.chain_lengths = (0..spec.chains).map(|c| spec.chain_len(c)).collect();
            }
            if task.samples.len() != task.chain_lengths.iter().sum::<usize>() * problem.n_muscles()
            {
                return Err(RunError::Failed(
                    "chunks' samples do not fit the chains".into(),
                ));
            }
        }
        Ok(result_doc(problem, params, tasks))
    }
}

fn provenance(r: &StoredResult) -> Value {
    let mut p = r.meta.get("provenance").cloned().unwrap_or(json!({}));
    for key in ["solver", "sampler"] {
        if let Some(v) = r.meta.get(key) {
            p[key] = v.clone();
        }
    }
    p
}

/// The result as JSON: the task object (or `{"tasks": [...]}`) with provenance.
pub fn to_json(r: &StoredResult, n: &Narrowing) -> Result<Vec<u8>, RenderError> {
    if n.alphas.is_some() || n.muscles.is_some() {
        let key = if n.alphas.is_some() {
            "?alphas"
        } else {
            "?muscles"
        };
        return Err(Invalid::one(key, format!("{KIND} JSON results are not narrowed; ?muscles= selects columns of format=csv or npy")).into());
    }
    let mut result = r.meta["result"].clone();
    result["provenance"] = provenance(r);
    Ok(serde_json::to_vec(&result).expect("value serialises"))
}

/// The samples as a table: one column per (selected) muscle, one row per sample,
/// chains concatenated in order, tasks concatenated in order.
pub fn to_table(r: &StoredResult, n: &Narrowing) -> Result<Vec<(String, Vec<f64>)>, RenderError> {
    let muscles: Vec<String> =
        serde_json::from_value(r.meta["muscles"].clone()).unwrap_or_default();
    let selected: Vec<usize> = match &n.muscles {
        None => (0..muscles.len()).collect(),
        Some(want) => {
            let mut errors = vec![];
            let idx = want
                .iter()
                .filter_map(|m| {
                    let i = muscles.iter().position(|a| a == m);
                    if i.is_none() {
                        errors.push(FieldError::new(
                            "?muscles",
                            format!("no muscle {m:?}; the model has {}", muscles.join(",")),
                        ));
                    }
                    i
                })
                .collect();
            if !errors.is_empty() {
                return Err(Invalid(errors).into());
            }
            idx
        }
    };
    if n.alphas.is_some() {
        return Err(Invalid::one("?alphas", format!("{KIND} results have no alphas")).into());
    }
    let mut cols: Vec<(String, Vec<f64>)> = selected
        .iter()
        .map(|&j| (muscles[j].clone(), vec![]))
        .collect();
    let mut t = 0;
    while r.has(&Field::Samples(t)) {
        let data = r.array(&Field::Samples(t))?;
        for (c, &j) in selected.iter().enumerate() {
            cols[c]
                .1
                .extend(data.iter().skip(j).step_by(muscles.len().max(1)));
        }
        t += 1;
    }
    Ok(cols)
}

/// The stored task object `?task=` (index, default 0) of a result, for figures.
pub fn task_result<'a>(r: &'a StoredResult, task: Option<&str>) -> Result<&'a Value, Invalid> {
    let result = &r.meta["result"];
    let list = result["tasks"].as_array();
    let count = list.map_or(1, Vec::len);
    let k = match task {
        None => 0,
        Some(s) => s
            .trim()
            .parse::<usize>()
            .ok()
            .filter(|&k| k < count)
            .ok_or_else(|| {
                Invalid::one(
                    "?task",
                    format!("expected a task index from 0 to {}, found {s:?}", count - 1),
                )
            })?,
    };
    let t = list.map_or(result, |l| &l[k]);
    if t["status"] != "ok" {
        return Err(Invalid::one(
            "?task",
            format!(
                "task {k} was not sampled (status {}): {}",
                t["status"],
                t["reason"].as_str().unwrap_or("")
            ),
        ));
    }
    Ok(t)
}

/// An `activation_samples` result: one task's object for a request with
/// `direction` and `alpha`, `{"tasks": [...]}` for one with `tasks`.
#[derive(ToSchema)]
#[serde(untagged)]
pub enum ActivationSamplesResult {
    One(Box<SampledTask>),
    Listed(Box<SampledTasks>),
}

/// The tasks of a request with `tasks`, in its order.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SampledTasks {
    pub tasks: Vec<SampledTask>,
    pub provenance: super::results::Provenance,
}

/// One task: the LP answer at alpha c(d) along d, and with `"status": "ok"`
/// the summaries of the samples of FAS(d, alpha) = {a in limits : R F a =
/// J^T alpha c(d) d}. m muscles (the model's, in its order); per-muscle
/// numbers are null for a muscle held fixed where they are undefined.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SampledTask {
    /// Muscle names, (m).
    pub muscles: Vec<String>,
    /// The unit direction d.
    #[schema(value_type = super::fields::Vec3)]
    pub direction: [f64; 3],
    pub alpha: f64,
    pub status: SampleStatus,
    /// Samples kept (0 unless `ok`).
    pub n_samples: u64,
    /// Why the task was not sampled (`empty`, `unbounded`).
    pub reason: Option<String>,
    /// c(d), N (with the LP answer: not `empty` nor `unbounded`).
    pub max_force: Option<f64>,
    /// The target force alpha c(d) (or alpha (1 - 1e-9) c(d)), N.
    pub force: Option<f64>,
    /// Least feasible activation per muscle, (m).
    pub lower: Option<Vec<f64>>,
    /// Greatest feasible activation per muscle, (m).
    pub upper: Option<Vec<f64>>,
    /// Muscles whose range is narrower than 1e-6, held at their limit.
    pub fixed_muscles: Option<Vec<String>>,
    /// Dimension of the set (free muscles minus the rank of R F over them).
    pub dimension: Option<u64>,
    /// Radius of the largest ball inside the set (the chains' start).
    pub chebyshev_radius: Option<f64>,
    /// The chains' start: the centre of the rounding ellipsoid, (m).
    pub start: Option<Vec<f64>>,
    /// The ellipsoid the chains' directions are rounded by: the set's
    /// maximum-volume inscribed ellipsoid, the Dikin ellipsoid where that
    /// solve fails, or none (the orthonormal null-space basis).
    pub rounding: Option<RoundingName>,
    /// With `"status": "point"`: the set's only activation, (m).
    pub point: Option<Vec<f64>>,
    /// Per muscle, over all samples, (m).
    pub mean: Option<Vec<Option<f64>>>,
    pub sd: Option<Vec<Option<f64>>>,
    /// Quantiles per muscle, interpolated linearly.
    pub quantiles: Option<MuscleQuantiles>,
    /// Per muscle, `bins` equal bins from `lower` to `upper`: edges (m, bins +
    /// 1) and counts (m, bins).
    pub histogram: Option<MuscleHistograms>,
    /// Least and greatest sampled activation per muscle, (m).
    pub sampled_min: Option<Vec<Option<f64>>>,
    pub sampled_max: Option<Vec<Option<f64>>>,
    /// (sampled_max - sampled_min) / (upper - lower), (m).
    pub coverage: Option<Vec<Option<f64>>>,
    /// Pearson correlations, (m, m).
    pub correlation: Option<Vec<Vec<Option<f64>>>>,
    /// Effective sample size per muscle (Geyer's initial monotone sequence
    /// over split chains), (m).
    pub ess: Option<Vec<Option<f64>>>,
    /// Split-R-hat per muscle, (m).
    pub rhat: Option<Vec<Option<f64>>>,
    /// Whether every free muscle has split-R-hat <= 1.01 and ESS >= 400.
    pub converged: Option<bool>,
    /// One line per failed criterion, naming the muscles.
    pub warnings: Option<Vec<String>>,
    /// The classical costs over the samples.
    pub costs: Option<Costs>,
    /// The min-sum-of-squares optimum and where it falls among the samples.
    pub optimum: Option<SampledOptimum>,
    /// Number of chains.
    pub chains: Option<u64>,
    /// Samples per chain.
    pub chain_lengths: Option<Vec<u64>>,
    /// Largest |R F a - J^T w| over the samples, N m.
    pub max_residual: Option<f64>,
    /// On a one-task result only (not inside `tasks`).
    pub provenance: Option<super::results::Provenance>,
}

/// The rounding of a task's set.
#[derive(ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RoundingName {
    MaxVolumeEllipsoid,
    Dikin,
    None,
}

/// What the sampler found for a task.
#[derive(ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SampleStatus {
    /// Sampled.
    Ok,
    /// No activation holds the force.
    Empty,
    /// The set is one activation: reported, not sampled.
    Point,
    /// J_v^T d = 0: c(d) is unbounded.
    Unbounded,
}

/// Per-muscle histograms.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MuscleHistograms {
    /// (m, bins + 1).
    pub edges: Vec<Vec<f64>>,
    /// (m, bins).
    pub counts: Vec<Vec<u64>>,
}

/// The min-sum-of-squares optimum of a task.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SampledOptimum {
    /// Its activation, (m).
    pub activation: Vec<f64>,
    /// sum a_j^2.
    pub sum_sq: f64,
    /// Per muscle, where its activation falls in the sampled marginal, percent, (m).
    pub marginal_percentile: Vec<Option<f64>>,
}

/// Quantiles of each muscle's samples, each (m).
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MuscleQuantiles {
    pub p05: Vec<Option<f64>>,
    pub p25: Vec<Option<f64>>,
    pub p50: Vec<Option<f64>>,
    pub p75: Vec<Option<f64>>,
    pub p95: Vec<Option<f64>>,
}

/// The costs sum a, sum a^2, sum a^3 and max a over the samples, with the
/// optimum's.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Costs {
    pub sum: CostSummary,
    pub sum_sq: CostSummary,
    pub sum_cube: CostSummary,
    pub max: CostSummary,
    /// sum a^2 of the min-sum-of-squares optimum.
    pub optimum_sum_sq: f64,
    /// Its percentile among the samples' sum a^2 (near 0: the set's extreme
    /// point for that cost).
    pub optimum_percentile: f64,
}

/// One cost over the samples.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CostSummary {
    pub mean: f64,
    pub sd: f64,
    pub min: f64,
    pub max: f64,
    pub quantiles: CostQuantiles,
    /// `bins` equal bins over [min, max] of the samples and the optimum.
    pub histogram: super::results::Histogram,
    /// The optimum's value.
    pub at_optimum: f64,
    /// Its percentile among the samples.
    pub optimum_percentile: f64,
}

/// Quantiles of a cost, interpolated linearly.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CostQuantiles {
    pub p05: f64,
    pub p25: f64,
    pub p50: f64,
    pub p75: f64,
    pub p95: f64,
}
