//! The `fiber_velocity` kind: normalised fibre velocities of a model's muscles
//! along a motion, their exceedances of a threshold and, optionally, a Monte
//! Carlo over moment arms and fibre lengths.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};
use utoipa::ToSchema;

use super::fields::{load_model, load_motion};
use super::{Definition, Job, JobKind, read_request};
use crate::control::Control;
use crate::feasibility::params;
use crate::jobs::chunks::Split;
use crate::jobs::run::{RunError, whole};
use crate::jobs::spec::{Inputs, JobSize};
use crate::model::fields::{FieldError, Invalid, Reader};
use crate::model::{LimbModel, Motion};
use crate::store::codec::ResultDoc;
use crate::velocity::{
    ConvergenceQuantity, DEFAULT_ITERATIONS, DEFAULT_MOMENT_ARM_SPREAD, DEFAULT_THRESHOLD,
    MonteCarloParams, VelocityError, VelocityParams,
};

mod chunks;

pub struct Kind;

/// A `fiber_velocity` job: the model's fibre velocities along the motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = FiberVelocityRequest)]
pub struct Request {
    /// Model id (its muscles need optimal fibre lengths).
    pub model: String,
    /// Motion id (its degrees of freedom are the model's).
    pub motion: String,
    /// The Monte Carlo over moment arms and fibre lengths; absent or null:
    /// nominal velocities only.
    pub monte_carlo: Option<MonteCarloRequest>,
    /// Threshold on |normalised velocity|, fibre lengths per second, > 0 (default 5).
    #[schema(exclusive_minimum = 0, default = 5.0)]
    pub threshold: Option<f64>,
    /// Muscle of the convergence test (default: the muscle with the largest
    /// nominal value of `convergence_quantity`).
    pub convergence_muscle: Option<String>,
    /// Per-iteration quantity of the convergence test (default `peak_lengthening`).
    pub convergence_quantity: Option<ConvergenceQuantity>,
}

/// Monte Carlo parameters: each non-zero moment arm and each optimal fibre
/// length scaled by independent U[1 - s, 1 + s) factors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MonteCarloRequest {
    /// Iterations, 1 to 10,000,000 (default 1000).
    #[schema(minimum = 1, maximum = 10_000_000, default = 1000)]
    pub iterations: Option<u64>,
    /// Moment-arm spread in [0, 1) (default 0.25).
    #[schema(minimum = 0, exclusive_maximum = 1, default = 0.25)]
    pub moment_arm_spread: Option<f64>,
    /// Fibre-length spread in [0, 0.9] (default 0: off).
    #[schema(minimum = 0, maximum = 0.9, default = 0.0)]
    pub fiber_length_spread: Option<f64>,
    /// Seed, 0 to 2^53 - 1 (default 0).
    #[schema(minimum = 0, maximum = 9_007_199_254_740_991_u64, default = 0)]
    pub seed: Option<u64>,
}

fn check(r: &mut Reader, obj: &Map<String, Value>) {
    params::reject_unknown(
        r,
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
    params::model_id(r, obj, "");
    if let Some(v) = r.required(obj, "motion", "") {
        r.name(v, "/motion");
    }
    if let Err(e) = VelocityParams::from_value(&Value::Object(obj.clone()), "") {
        for f in e.0 {
            r.error(f.path, f.message);
        }
    }
}

/// The engine's parameters of a checked request, defaults filled in.
fn velocity_params(req: &Request) -> VelocityParams {
    VelocityParams {
        monte_carlo: req.monte_carlo.as_ref().map(|m| MonteCarloParams {
            iterations: m.iterations.unwrap_or(DEFAULT_ITERATIONS),
            moment_arm_spread: m.moment_arm_spread.unwrap_or(DEFAULT_MOMENT_ARM_SPREAD),
            fiber_length_spread: m.fiber_length_spread.unwrap_or(0.0),
            seed: m.seed.unwrap_or(0),
        }),
        threshold: req.threshold.unwrap_or(DEFAULT_THRESHOLD),
        convergence_muscle: req.convergence_muscle.clone(),
        convergence_quantity: req.convergence_quantity.unwrap_or_default(),
    }
}

/// Motion members an error found while fitting may point into.
const MOTION_PATHS: [&str; 9] = [
    "/dofs",
    "/angles",
    "/times",
    "/dt",
    "/moment_arms",
    "/lengths",
    "/force_scales",
    "/passive_forces",
    "/endpoint_jacobians",
];

/// Moves the paths of errors found while fitting a motion to a model to the
/// request field they come from (`/model` or `/motion`), keeping the document
/// path in the message.
fn label_fit_errors(e: Invalid) -> Invalid {
    Invalid(
        e.0.into_iter()
            .map(|f| {
                let field = if f.path.starts_with("/muscles") {
                    "/model"
                } else if MOTION_PATHS.iter().any(|p| f.path.starts_with(p)) {
                    "/motion"
                } else {
                    return f;
                };
                FieldError::new(
                    field,
                    format!("{} at {}: {}", &field[1..], f.path, f.message),
                )
            })
            .collect(),
    )
}

#[derive(Debug)]
struct FiberVelocity {
    model: LimbModel,
    motion: Motion,
    params: VelocityParams,
}

impl Definition for Kind {
    const NAME: &'static str = "fiber_velocity";
    const SUMMARY: &'static str = "Normalised muscle fibre velocities along a motion, their threshold exceedances and a Monte Carlo";
    type Request = Request;
    type Result = FiberVelocityResult;
}

#[async_trait::async_trait]
impl JobKind for Kind {
    fn example(&self, model: &str, motion: &str) -> Value {
        json!({"model": model, "motion": motion, "threshold": 5,
               "monte_carlo": {"iterations": 1000, "moment_arm_spread": 0.25}})
    }

    fn defaults(&self) -> Value {
        json!({
            "threshold": DEFAULT_THRESHOLD,
            "convergence_quantity": ConvergenceQuantity::default(),
            "monte_carlo": null,
        })
    }

    fn figures(&self) -> &'static [&'static str] {
        &["velocity_heatmap", "velocity_traces"]
    }

    /// Its Monte Carlo, in chunks of iterations (`chunks.rs` next to this file).
    fn chunked(&self) -> bool {
        true
    }

    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid> {
        let req: Request = read_request(body, check)?;
        let params = velocity_params(&req);
        let model = load_model(&req.model, "/model", inputs).await?;
        let motion = load_motion(&req.motion, "/motion", inputs).await?;
        // Fit check now, so a mismatch is a 422 and not a failed job: the nominal
        // analysis (and a one-iteration Monte Carlo) is microseconds.
        let mut probe = params.clone();
        if let Some(mc) = &mut probe.monte_carlo {
            mc.iterations = 1;
        }
        match crate::velocity::analyse(&model, &motion, &probe, &Control::new()) {
            Ok(_) => {}
            Err(VelocityError::Invalid(e)) => return Err(label_fit_errors(e)),
            Err(VelocityError::Cancelled(_)) => unreachable!("never cancelled"),
        }
        let canonical = Request {
            model: req.model,
            motion: req.motion,
            monte_carlo: params.monte_carlo.as_ref().map(|m| MonteCarloRequest {
                iterations: Some(m.iterations),
                moment_arm_spread: Some(m.moment_arm_spread),
                fiber_length_spread: Some(m.fiber_length_spread),
                seed: Some(m.seed),
            }),
            threshold: Some(params.threshold),
            convergence_muscle: params.convergence_muscle.clone(),
            convergence_quantity: Some(params.convergence_quantity),
        };
        let job = FiberVelocity {
            model,
            motion,
            params,
        };
        Ok((json!(canonical), Box::new(job)))
    }
}

impl Job for FiberVelocity {
    fn kind(&self) -> &'static str {
        Kind::NAME
    }

    fn size(&self) -> JobSize {
        let iterations = self.params.monte_carlo.as_ref().map_or(0, |m| m.iterations);
        JobSize {
            iterations: (iterations, "/monte_carlo/iterations"),
            ..JobSize::default()
        }
    }

    /// The engine sets its own total (its Monte Carlo iterations).
    fn total_work(&self) -> u64 {
        0
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        let result = crate::velocity::analyse(&self.model, &self.motion, &self.params, control)
            .map_err(failed)?;
        let json = result
            .to_json(None)
            .map_err(|e| RunError::Failed(e.to_string()))?;
        Ok(whole(json, Value::Null))
    }

    fn split(&self) -> Option<&dyn Split> {
        self.params
            .monte_carlo
            .is_some()
            .then_some(self as &dyn Split)
    }
}

fn failed(e: VelocityError) -> RunError {
    match e {
        VelocityError::Cancelled(c) => RunError::Cancelled(c),
        VelocityError::Invalid(i) => RunError::Failed(i.to_string()),
    }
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
    pub provenance: super::results::Provenance,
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
    pub monte_carlo: Option<MonteCarloRequest>,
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
