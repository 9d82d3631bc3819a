//! The `fiber_velocity` result: its narrowing by muscle, its table (one row
//! per interval), its figures (heatmap and traces), its caption and its
//! schema.

use serde_json::Value;
use utoipa::ToSchema;

use crate::figures::caption::num;
use crate::figures::velocity::Velocities;
use crate::figures::{velocity_heatmap, velocity_traces};
use crate::jobs::kinds::figure::{Figure, FigureQuery};
use crate::model::fields::Invalid;
use crate::result::codec::StoredResult;
use crate::result::error::RenderError;
use crate::result::json::{floats, strings, whole};
use crate::result::narrowing::Narrowing;
use crate::result::table::Table;

/// The result restricted to the muscles `m` (`?muscles=`).
pub(super) fn narrow(result: &Value, m: &[String]) -> Result<Value, Invalid> {
    crate::velocity::narrow_json(result, m).map_err(|e| Invalid::one("?muscles", e.to_string()))
}

/// Per-interval statistics of a fibre-velocity Monte Carlo, as table columns.
const VELOCITY_MC_STATS: [&str; 8] = [
    "min",
    "max",
    "mean",
    "p05",
    "p95",
    "percentile_error_bound",
    "analytic_min",
    "analytic_max",
];

/// A (narrowed) `fiber_velocity` result JSON as a table, one row per interval:
/// `interval`, `time_s` (its midpoint), then per muscle `nominal_<muscle>` and,
/// with a Monte Carlo, `mc_<stat>_<muscle>` for each of [`VELOCITY_MC_STATS`]
/// (fibre lengths per second).
fn fiber_velocity_table(result: &Value) -> Vec<(String, Vec<f64>)> {
    let time = floats(&result["time_s"]);
    let mut cols = vec![
        (
            "interval".to_string(),
            (0..time.len()).map(|k| k as f64).collect(),
        ),
        ("time_s".to_string(), time),
    ];
    let muscles = strings(&result["muscles"]);
    for m in &muscles {
        cols.push((format!("nominal_{m}"), floats(&result["nominal"][m])));
    }
    for m in &muscles {
        let Some(mc) = result["monte_carlo"].get(m) else {
            continue;
        };
        for stat in VELOCITY_MC_STATS {
            cols.push((format!("mc_{stat}_{m}"), floats(&mc[stat])));
        }
    }
    cols
}

/// The (narrowed) result as a table ([`fiber_velocity_table`]).
pub(super) fn table(r: &StoredResult, n: &Narrowing) -> Result<Table, RenderError> {
    let result = whole("fiber_velocity", r, n, Some(narrow))?;
    Ok(Table::from_columns(fiber_velocity_table(&result)))
}

/// `?muscles=`, comma-separated (default all).
fn muscles(q: &FigureQuery) -> Option<Vec<String>> {
    q.muscles.as_deref().map(|s| {
        s.split(',')
            .map(str::trim)
            .filter(|t| !t.is_empty())
            .map(String::from)
            .collect()
    })
}

/// The velocities of the selected muscles.
fn velocities(r: &StoredResult, q: &FigureQuery) -> Result<Velocities, Invalid> {
    Velocities::from_json(&r.meta["result"], muscles(q).as_deref())
}

pub(super) static FIGURES: [Figure; 2] = [
    Figure {
        name: "velocity_heatmap",
        // One row per muscle.
        default_size: |r, q| {
            let rows = velocities(r, q).map_or(0, |v| v.series.len());
            (1000, (80 + 22 * rows).clamp(300, 2000) as u32)
        },
        draw: |ctx, r, q, size| {
            let v = velocities(r, q)?;
            let heading = ctx.heading("Normalised fibre velocity (nominal model)", None);
            Ok(velocity_heatmap(&heading, &v, size))
        },
    },
    Figure {
        name: "velocity_traces",
        default_size: |_, _| (1000, 700),
        draw: |ctx, r, q, size| {
            let v = velocities(r, q)?;
            let heading = ctx.heading("Fibre velocity with Monte Carlo 5–95 % band", None);
            Ok(velocity_traces(&heading, &v, size))
        },
    },
];

/// The caption parts: the Monte Carlo (or none) and the threshold.
pub(super) fn caption(params: &Value) -> Vec<String> {
    let mc = &params["monte_carlo"];
    let first = if mc.is_object() {
        format!(
            "N = {} Monte Carlo iterations (moment-arm spread {}, fibre-length spread {}, seed {})",
            num(&mc["iterations"]),
            num(&mc["moment_arm_spread"]),
            num(&mc["fiber_length_spread"]),
            num(&mc["seed"])
        )
    } else {
        "nominal only (no Monte Carlo)".into()
    };
    vec![
        first,
        format!("threshold {} fibre lengths/s", num(&params["threshold"])),
    ]
}

/// A `fiber_velocity` result: normalised fibre velocities vbar = -R^T dtheta /
/// (dt l_o) (fibre lengths per second, positive = lengthening) per muscle and
/// motion interval. k intervals, m muscles; `?muscles=` narrows `muscles`,
/// `nominal`, `monte_carlo` and `exceeding` to those listed.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FiberVelocityResult {
    /// Model id.
    pub model: String,
    /// Motion id.
    pub motion: String,
    /// Muscle names, (m).
    pub muscles: Vec<String>,
    /// Interval midpoints, s, (k).
    pub time_s: Vec<f64>,
    /// Per muscle (by name), vbar of the unperturbed model, (k).
    pub nominal: std::collections::BTreeMap<String, Vec<Option<f64>>>,
    /// Per muscle (by name), the Monte Carlo's statistics; `{}` without a
    /// Monte Carlo.
    pub monte_carlo: std::collections::BTreeMap<String, MuscleMonteCarlo>,
    /// Muscles whose nominal |vbar| exceeds `threshold`, largest |peak| first.
    pub exceeding: Vec<Exceedance>,
    /// The |vbar| threshold, fibre lengths/s.
    pub threshold: f64,
    /// The units of vbar and `time_s`.
    pub units: String,
    /// The sign of vbar, and how it relates to the paper's labels.
    pub sign_convention: String,
    /// The Monte Carlo's parameters, method and convergence; null without one.
    #[schema(required = true)]
    pub monte_carlo_info: Option<MonteCarloInfo>,
    pub params: AnalysisParams,
    pub motion_columns: MotionColumns,
    /// With musculotendon lengths in the motion: the muscles whose nominal
    /// velocity is their change, and the intervals to distrust; else null.
    #[schema(required = true)]
    pub length_changes: Option<LengthChanges>,
    pub provenance: crate::jobs::kinds::results::Provenance,
}

/// The muscles whose nominal vbar is (L_{k+1} - L_k) / (dt_k l_o) from the
/// motion's lengths, and their path switches.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LengthChanges {
    pub muscles: Vec<String>,
    /// How their velocities are computed (text).
    pub method: String,
    /// m: the largest length change the moment arms may leave unexplained.
    pub tolerance_m: f64,
    /// Per muscle (with per-posture moment arms too), the intervals where
    /// |L_{k+1} - L_k + R^T dtheta| > tolerance_m.
    pub path_switches: std::collections::BTreeMap<String, Vec<u64>>,
    /// What a path switch means (text).
    pub path_switches_note: String,
}

/// The analysis parameters the engine ran with, defaults filled in.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AnalysisParams {
    /// The |vbar| threshold, fibre lengths/s.
    pub threshold: f64,
    /// The muscle whose convergence is reported; null: the engine's choice.
    #[schema(required = true)]
    pub convergence_muscle: Option<String>,
    /// `peak_lengthening`, `peak_shortening` or `peak_magnitude`.
    pub convergence_quantity: String,
    /// The Monte Carlo's settings; null without one.
    #[schema(required = true)]
    pub monte_carlo: Option<super::request::MonteCarloRequest>,
}

/// One muscle's nominal |vbar| above the threshold.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Exceedance {
    pub muscle: String,
    /// Signed vbar of largest magnitude.
    pub peak: f64,
    /// Its interval and time (s).
    pub interval: u64,
    pub time_s: f64,
    /// `lengthening` (peak > 0) or `shortening`.
    pub direction: String,
    /// Largest lengthening vbar and where.
    pub peak_lengthening: Peak,
    /// Largest shortening (most negative) vbar and where.
    pub peak_shortening: Peak,
    /// Every interval with |vbar| > threshold.
    pub intervals: Vec<u64>,
}

/// A vbar and the interval (and its time, s) where it occurs.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Peak {
    pub value: f64,
    pub interval: u64,
    pub time_s: f64,
}

/// One muscle's Monte Carlo statistics of vbar per interval, each (k).
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MuscleMonteCarlo {
    pub min: Vec<Option<f64>>,
    pub max: Vec<Option<f64>>,
    pub mean: Vec<Option<f64>>,
    /// Nearest-rank 5th percentile from a histogram (error below
    /// `percentile_error_bound`).
    pub p05: Vec<Option<f64>>,
    pub p95: Vec<Option<f64>>,
    /// (analytic_max - analytic_min) / percentile_bins.
    pub percentile_error_bound: Vec<Option<f64>>,
    /// Least and greatest vbar any scaling within the spreads can give.
    pub analytic_min: Vec<Option<f64>>,
    pub analytic_max: Vec<Option<f64>>,
    /// Per iteration, max over intervals of vbar: its range, mean and histogram.
    pub peak_lengthening: PeakStats,
    /// Per iteration, min over intervals of vbar.
    pub peak_shortening: PeakStats,
    /// Fraction of iterations with max over intervals of |vbar| > threshold.
    pub exceed_fraction: f64,
    /// The same for lengthening (vbar > threshold) only.
    pub exceed_fraction_lengthening: f64,
    /// The same for shortening (vbar < -threshold) only.
    pub exceed_fraction_shortening: f64,
}

/// The distribution over the iterations of a per-iteration peak.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PeakStats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    /// Histogram bin edges, (bins + 1).
    pub bin_edges: Vec<f64>,
    /// Iterations per bin, (bins).
    pub counts: Vec<u64>,
}

/// The Monte Carlo's parameters, method and convergence.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MonteCarloInfo {
    pub iterations: u64,
    pub moment_arm_spread: f64,
    pub fiber_length_spread: f64,
    pub seed: u64,
    /// How the models are drawn (text).
    pub sampling: String,
    /// How percentiles are computed (text).
    pub percentiles: String,
    /// Histogram bins of the percentiles.
    pub percentile_bins: u64,
    /// What `exceed_fraction` counts (text).
    pub exceed_fraction: String,
    pub convergence: Convergence,
}

/// Convergence of the running mean M(t) of a per-iteration quantity of one
/// muscle: the smallest t with |M(t') - M(N)| <= tolerance |M(N)| for every
/// t' >= t.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Convergence {
    pub muscle: String,
    /// `peak_lengthening`, `peak_shortening` or `peak_magnitude`.
    pub quantity: String,
    pub quantity_description: String,
    pub tolerance: f64,
    /// M(N).
    pub final_mean: f64,
    /// t; null if never within tolerance before the end.
    #[schema(required = true)]
    pub iterations_to_converge: Option<u64>,
    /// The criterion (text).
    pub criterion: String,
    /// M(t) at t = 1..=100, then every max(1, N/400) iterations, and N.
    pub running_mean: RunningMean,
}

/// A running mean M(t) at some iteration counts t.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RunningMean {
    /// t, ascending, (p).
    pub iterations: Vec<u64>,
    /// M(t), (p).
    pub mean: Vec<f64>,
}

/// How the motion's columns were matched to the model's dofs.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MotionColumns {
    /// Motion columns that are model dofs.
    pub used: Vec<String>,
    /// Motion columns that are not model dofs.
    pub ignored: Vec<String>,
    /// Model dofs the motion lacks (held still).
    pub missing: Vec<String>,
    /// With per-posture moment arms in the motion: which muscles use them.
    #[schema(value_type = Option<Object>)]
    pub moment_arms: Option<serde_json::Value>,
    /// With per-posture lengths: `{given, absent, ignored}` muscles.
    #[schema(value_type = Option<Object>)]
    pub lengths: Option<serde_json::Value>,
    /// With per-posture force scales: the same (unused by this analysis).
    #[schema(value_type = Option<Object>)]
    pub force_scales: Option<serde_json::Value>,
    /// With per-posture passive forces: the same (unused by this analysis).
    #[schema(value_type = Option<Object>)]
    pub passive_forces: Option<serde_json::Value>,
}
