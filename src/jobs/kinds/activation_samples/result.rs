//! The `activation_samples` result: its JSON (not narrowed), the samples as
//! a table, the task a figure shows, its figures (marginals, correlations,
//! costs), its caption and its schema.

use std::io::Write;

use serde_json::Value;
use utoipa::ToSchema;

use crate::figures::caption::{list, num};
use crate::figures::samples::{self, SampleData};
use crate::figures::svg::{Rect, Svg};
use crate::jobs::kinds::figure::{Figure, FigureContext, FigureQuery};
use crate::model::fields::{FieldError, Invalid};
use crate::result::codec::StoredResult;
use crate::result::error::RenderError;
use crate::result::json::write_whole;
use crate::result::layout::Field;
use crate::result::narrowing::Narrowing;
use crate::result::table::Table;

/// The result as JSON: the task object (or `{"tasks": [...]}`) with provenance.
pub(super) fn write_json(
    kind: &str,
    r: &StoredResult,
    n: &Narrowing,
    w: &mut dyn Write,
) -> Result<(), RenderError> {
    if n.alphas.is_some() || n.muscles.is_some() {
        let key = if n.alphas.is_some() {
            "?alphas"
        } else {
            "?muscles"
        };
        return Err(Invalid::one(key, format!("{kind} JSON results are not narrowed; ?muscles= selects columns of format=csv or npy")).into());
    }
    write_whole(kind, r, n, None, w)
}

/// The samples as a table: one column per (selected) muscle, one row per sample,
/// chains concatenated in order, tasks concatenated in order.
pub(super) fn table(r: &StoredResult, n: &Narrowing) -> Result<Table, RenderError> {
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
        return Err(Invalid::one("?alphas", "sampled activations have no alphas").into());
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
    Ok(Table::from_columns(cols))
}

/// The stored task object `?task=` (index, default 0) of a result, for figures.
pub(crate) fn task_result<'a>(
    r: &'a StoredResult,
    task: Option<&str>,
) -> Result<&'a Value, Invalid> {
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

/// A sampler figure's drawing of one task's data.
type DrawTask = fn(&mut Svg, Rect, &SampleData);

/// Figure `draw` of task `?task`, titled `title` (its alpha appended).
fn task_figure(
    ctx: &FigureContext,
    r: &StoredResult,
    q: &FigureQuery,
    size: (u32, u32),
    title: &str,
    draw: DrawTask,
) -> Result<String, RenderError> {
    let t = task_result(r, q.task.as_deref())?;
    let d = SampleData::from_json(t);
    let alpha = t["alpha"].as_f64().unwrap_or(f64::NAN);
    let heading = ctx.heading(format!("{title}, α = {alpha}"), None);
    Ok(crate::figures::sample_figure(&heading, &d, draw, size))
}

/// Muscles of task `?task` (0 when it cannot be read: the drawing says why).
fn muscle_count(r: &StoredResult, q: &FigureQuery) -> u32 {
    task_result(r, q.task.as_deref()).map_or(0, |t| SampleData::from_json(t).muscles.len() as u32)
}

pub(super) static FIGURES: [Figure; 3] = [
    Figure {
        name: "sample_marginals",
        default_size: |r, q| (1000, (90 + 22 * muscle_count(r, q)).clamp(300, 2000)),
        draw: |ctx, r, q, size| {
            let title = "Sampled activations within their feasible ranges";
            task_figure(ctx, r, q, size, title, samples::marginals)
        },
    },
    Figure {
        name: "sample_correlation",
        default_size: |r, q| {
            let n = muscle_count(r, q);
            (
                (260 + 20 * n).clamp(400, 2000),
                (200 + 20 * n).clamp(340, 2000),
            )
        },
        draw: |ctx, r, q, size| {
            let title = "Correlations of sampled activations";
            task_figure(ctx, r, q, size, title, samples::correlation)
        },
    },
    Figure {
        name: "sample_costs",
        default_size: |_, _| (1000, 700),
        draw: |ctx, r, q, size| {
            let title = "Costs of the sampled activations";
            task_figure(ctx, r, q, size, title, samples::costs)
        },
    },
];

/// The caption parts: the samples, chains, walk and seed, and the task (or
/// the number of tasks).
pub(super) fn caption(params: &Value) -> Vec<String> {
    let samples = format!(
        "N = {} samples ({} chains, {}, seed {})",
        num(&params["samples"]),
        num(&params["chains"]),
        params["walk"].as_str().unwrap_or("?"),
        num(&params["seed"])
    );
    let task = match params["tasks"].as_array() {
        Some(t) => format!("{} tasks", t.len()),
        None => format!(
            "d = ({}), α = {}",
            params["direction"]
                .as_array()
                .map(|a| list(a))
                .unwrap_or_default(),
            num(&params["alpha"])
        ),
    };
    vec![samples, task]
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
    pub provenance: crate::jobs::kinds::results::Provenance,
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
    #[schema(value_type = crate::jobs::kinds::fields::Vec3)]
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
    pub provenance: Option<crate::jobs::kinds::results::Provenance>,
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
    pub histogram: crate::jobs::kinds::results::Histogram,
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
