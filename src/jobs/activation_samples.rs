//! The `activation_samples` job kind: uniform samples of the feasible activation
//! set of one task (`direction`, `alpha`) or a short list (`tasks`), with their
//! summaries. Everything the kind needs is here: its parameters (validation with
//! JSON paths, canonical form, size), its run, its rendering (JSON, and the
//! samples as CSV/NPY) and the data of its figures; the numerical core is
//! `crate::sampling`.

use nalgebra::Vector3;
use serde_json::{Map, Value, json};

use super::layout::Field;
use super::render::{Narrowing, RenderError};
use super::run::RunError;
use crate::control::Control;
use crate::feasibility::{ActivationLimits, ForceProblem, params};
use crate::lp::LpSolver;
use crate::lp::clarabel::Clarabel;
use crate::model::fields::{FieldError, Invalid, Reader, child};
use crate::sampling::report::task_json;
use crate::sampling::{SampleError, SamplerSpec, Walk, sample_task};
use crate::store::codec::{ResultDoc, StoredResult};

pub const KIND: &str = "activation_samples";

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
/// Default steps between kept samples: on the cats (24-D) the rounded
/// hit-and-run needs about 1,000 steps per effective sample for its slowest
/// muscle, so 10,000 samples 200 steps apart give an ESS near 2,000 and
/// split-R-hat below 1.01 (`benches/sampler.rs`, `tests/sampling.rs`).
pub const DEFAULT_THINNING: u64 = 200;
pub const MAX_THINNING: u64 = 10_000;
/// Default burn-in per chain, in steps.
pub const DEFAULT_BURN_IN: u64 = 100_000;
pub const MAX_BURN_IN: u64 = 10_000_000;
/// Most walk steps in one job (burn-in and kept, all chains and tasks): about
/// two minutes of one core.
pub const MAX_STEPS: u64 = 200_000_000;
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

fn read_task(r: &mut Reader, obj: &Map<String, Value>, path: &str) -> Option<Task> {
    let direction = r
        .required(obj, "direction", path)
        .and_then(|v| crate::sphere::unit_vector(r, v, &child(path, "direction")));
    let alpha = r.required(obj, "alpha", path).and_then(|v| {
        r.number_where(v, &child(path, "alpha"), "in (0, 1]", |a| {
            a > 0.0 && a <= 1.0
        })
    });
    Some(Task {
        direction: direction?,
        alpha: alpha?,
    })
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

impl SamplesParams {
    /// Reads `{"model", "direction" + "alpha" | "tasks": [{"direction", "alpha"}],
    /// "activation_limits"?, "samples"?, "chains"?, "thinning"?, "burn_in"?, "seed"?,
    /// "walk"?, "bins"?}`.
    pub fn from_value(v: &Value) -> Result<Self, Invalid> {
        let mut r = Reader::new();
        let Some(obj) = r.object(v, "") else {
            return Err(r.finish(()).unwrap_err());
        };
        params::reject_unknown(
            &mut r,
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
        let model = params::model_id(&mut r, obj, "");
        let listed = obj.get("tasks").is_some_and(|t| !t.is_null());
        let tasks: Vec<Task> = if listed {
            for key in ["direction", "alpha"] {
                if obj.get(key).is_some_and(|v| !v.is_null()) {
                    r.error(
                        child("", key),
                        "give either direction and alpha, or tasks, not both",
                    );
                }
            }
            match r.array(&obj["tasks"], "/tasks") {
                Some(items) if items.is_empty() || items.len() > MAX_TASKS => {
                    r.error(
                        "/tasks",
                        format!("expected 1 to {MAX_TASKS} tasks, found {}", items.len()),
                    );
                    vec![]
                }
                Some(items) => items
                    .iter()
                    .enumerate()
                    .filter_map(|(i, t)| {
                        let p = child("/tasks", i);
                        let o = r.object(t, &p)?;
                        params::reject_unknown(&mut r, o, &p, &["direction", "alpha"]);
                        read_task(&mut r, o, &p)
                    })
                    .collect(),
                None => vec![],
            }
        } else {
            read_task(&mut r, obj, "").into_iter().collect()
        };
        let activation_limits = params::limits(&mut r, obj, "");
        let samples = optional_count(
            &mut r,
            obj,
            "samples",
            1,
            MAX_SAMPLES as u64,
            DEFAULT_SAMPLES as u64,
        );
        let chains = optional_count(
            &mut r,
            obj,
            "chains",
            1,
            MAX_CHAINS as u64,
            DEFAULT_CHAINS as u64,
        );
        let thinning = optional_count(&mut r, obj, "thinning", 1, MAX_THINNING, DEFAULT_THINNING);
        let burn_in = optional_count(&mut r, obj, "burn_in", 0, MAX_BURN_IN, DEFAULT_BURN_IN);
        let bins = optional_count(&mut r, obj, "bins", 2, MAX_BINS as u64, DEFAULT_BINS as u64);
        let seed = params::seed(&mut r, obj, "");
        let walk = match obj.get("walk") {
            None | Some(Value::Null) => Some(Walk::HitAndRun),
            Some(v) => r.string(v, "/walk").and_then(|s| {
                let w = Walk::parse(&s);
                if w.is_none() {
                    r.error(
                        "/walk",
                        format!("expected one of {}, found {s:?}", Walk::NAMES.join(", ")),
                    );
                }
                w
            }),
        };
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
        r.finish(())?;
        let sampler = SamplerSpec {
            samples: samples.expect("checked") as usize,
            chains: chains.expect("checked") as usize,
            thinning: thinning.expect("checked"),
            burn_in: burn_in.expect("checked"),
            seed: seed.expect("checked"),
            walk: walk.expect("checked"),
        };
        let out = SamplesParams {
            model: model.expect("checked"),
            listed,
            tasks,
            activation_limits: activation_limits.expect("checked"),
            sampler,
            bins: bins.expect("checked") as usize,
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

    /// Defaults filled in; a single task stays `direction` + `alpha`.
    pub fn canonical(&self) -> Value {
        let task = |t: &Task| {
            let d = t.direction;
            json!({"direction": [d.x, d.y, d.z], "alpha": t.alpha})
        };
        let s = &self.sampler;
        let mut o = json!({
            "model": self.model,
            "activation_limits": self.activation_limits.canonical(),
            "samples": s.samples,
            "chains": s.chains,
            "thinning": s.thinning,
            "burn_in": s.burn_in,
            "seed": s.seed,
            "walk": s.walk.name(),
            "bins": self.bins,
        });
        if self.listed {
            o["tasks"] = json!(self.tasks.iter().map(task).collect::<Vec<_>>());
        } else {
            let t = task(&self.tasks[0]);
            o["direction"] = t["direction"].clone();
            o["alpha"] = t["alpha"].clone();
        }
        o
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
    let mut tasks = vec![];
    let mut arrays = vec![];
    for (t, task) in params.tasks.iter().enumerate() {
        let s = sample_task(
            problem,
            t,
            &task.direction,
            task.alpha,
            &params.sampler,
            control,
        )
        .map_err(|e| match e {
            SampleError::Cancelled(c) => RunError::Cancelled(c),
            SampleError::Solver(e) => RunError::Failed(format!("task {t}: {e}")),
        })?;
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
        "sampler": {
            "walk": params.sampler.walk.name(),
            "start": "Chebyshev centre (LP)",
            "burn_in": params.sampler.burn_in,
            "thinning": params.sampler.thinning,
            "chains": params.sampler.chains,
            "rng": "SplitMix64 streams per (seed, task, chain); ziggurat normals",
            "fixed_width": crate::sampling::task::FIXED_WIDTH,
        },
        "solver": Clarabel::new().describe(),
    }));
    let n = problem.n_muscles();
    for (t, (rows, data)) in arrays.into_iter().enumerate() {
        doc.push(Field::Samples(t), vec![rows, n], data);
    }
    Ok(doc)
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
