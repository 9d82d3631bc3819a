//! The `fiber_velocity` result and its JSON form (docs/api.md).

use serde_json::{Map, Value, json};

use super::monte_carlo::ConvergenceQuantity;
use super::monte_carlo::{MonteCarloStats, PeakStats};
use super::params::{PATH_SWITCH_TOLERANCE, VelocityParams};
use crate::model::motion::bind::ColumnUse;

/// The note every result carries about the sign.
pub const SIGN_CONVENTION: &str = "Physical sign: positive = lengthening (eccentric), negative = shortening (concentric); vbar = -R^T dtheta / (dt l_o). Valero-Cuevas et al. 2015 write the same equation but label negative values 'eccentric'; under their own moment-arm convention (positive when pulling the tendon rotates the joint counter-clockwise) that label is reversed, so this service reports the physical sign.";

/// A muscle whose nominal |vbar| exceeds the threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct Exceedance {
    pub muscle: usize,
    /// Signed vbar with the largest magnitude, and where.
    pub peak: f64,
    pub interval: usize,
    pub time_s: f64,
    /// Largest lengthening (max_k vbar) and its interval.
    pub peak_lengthening: (f64, usize),
    /// Largest shortening (min_k vbar) and its interval.
    pub peak_shortening: (f64, usize),
    /// Every interval with |vbar| > threshold.
    pub intervals: Vec<usize>,
}

/// Result of [`super::analyse`].
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityResult {
    pub model: String,
    pub motion: String,
    pub muscles: Vec<String>,
    /// Interval midpoints (s).
    pub time_s: Vec<f64>,
    /// vbar_jk, one row per muscle, fibre lengths per second.
    pub nominal: Vec<Vec<f64>>,
    pub threshold: f64,
    /// Sorted by |peak|, largest first.
    pub exceeding: Vec<Exceedance>,
    pub monte_carlo: Option<MonteCarloStats>,
    pub params: VelocityParams,
    /// Motion columns used, ignored, and model dofs held still.
    pub columns: ColumnUse,
    /// With musculotendon lengths in the motion: which muscles use them.
    pub length_changes: Option<LengthChanges>,
}

/// The muscles whose nominal velocity is the change of the motion's lengths,
/// and where those changes are not explained by the moment arms.
#[derive(Debug, Clone, PartialEq)]
pub struct LengthChanges {
    /// Model muscle indices, ascending.
    pub muscles: Vec<usize>,
    /// (muscle, intervals) with |dL - (-R^T dtheta)| > `PATH_SWITCH_TOLERANCE`.
    pub switches: Vec<(usize, Vec<usize>)>,
}

/// What `length_changes.method` says.
pub const LENGTH_METHOD: &str = "for these muscles nominal vbar = (L_{k+1} - L_k) / (dt_k l_o), the change of the motion's musculotendon lengths (OpenSim's own path lengths), instead of -R^T dtheta / (dt_k l_o); a Monte Carlo perturbs the part -R^T dtheta the moment arms account for, around that nominal";

/// What `length_changes.path_switches` says.
pub const PATH_SWITCH_NOTE: &str = "intervals where the length change differs from -R^T dtheta (interval-mean moment arms) by more than tolerance_m: a path point switching on or off, a wrapping surface engaging, a coordinate that is not a dof moving, or moment arms that are not the path length's derivative (see the motion's conversion.moment_arm_disagreements); the velocity there is the path's, not a smooth fibre velocity: distrust it";

/// Some requested muscles are not in the result.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown muscle(s): {}", .0.join(", "))]
pub struct UnknownMuscles(pub Vec<String>);

/// Muscles with max_k |vbar_jk| > threshold, largest |peak| first.
pub fn exceedances(nominal: &[Vec<f64>], time_s: &[f64], threshold: f64) -> Vec<Exceedance> {
    let mut out = Vec::new();
    for (j, row) in nominal.iter().enumerate() {
        let intervals: Vec<usize> = (0..row.len())
            .filter(|&k| row[k].abs() > threshold)
            .collect();
        if intervals.is_empty() {
            continue;
        }
        let arg = |better: fn(f64, f64) -> bool| {
            let mut best = 0;
            for k in 1..row.len() {
                if better(row[k], row[best]) {
                    best = k;
                }
            }
            (row[best], best)
        };
        let peak_lengthening = arg(|a, b| a > b);
        let peak_shortening = arg(|a, b| a < b);
        let (peak, interval) = if peak_lengthening.0.abs() >= peak_shortening.0.abs() {
            peak_lengthening
        } else {
            peak_shortening
        };
        out.push(Exceedance {
            muscle: j,
            peak,
            interval,
            time_s: time_s[interval],
            peak_lengthening,
            peak_shortening,
            intervals,
        });
    }
    out.sort_by(|a, b| {
        b.peak
            .abs()
            .total_cmp(&a.peak.abs())
            .then(a.muscle.cmp(&b.muscle))
    });
    out
}

fn peak_json(p: &PeakStats) -> Value {
    json!({
        "min": p.min, "max": p.max, "mean": p.mean,
        "bin_edges": p.histogram.edges(), "counts": p.histogram.counts,
    })
}

impl VelocityResult {
    /// docs/api.md's `fiber_velocity` result: `muscles`, `time_s`, `nominal`,
    /// `monte_carlo` (per muscle min/max/mean/p05/p95 per interval, plus
    /// percentile_error_bound, analytic_min/max, peak histograms, exceed
    /// fractions; `{}` without a Monte Carlo), `exceeding`, plus `sign_convention`,
    /// `units`, `threshold`, `monte_carlo_info` (parameters, method, convergence),
    /// `motion_columns` ([`ColumnUse::to_json`]), `length_changes` (null, or
    /// `{muscles, method, tolerance_m, path_switches: {muscle: [interval]},
    /// path_switches_note}`).
    /// `muscles = Some(names)` narrows every per-muscle part to those names (in the
    /// model's order); an unknown name is an error.
    pub fn to_json(&self, muscles: Option<&[String]>) -> Result<Value, UnknownMuscles> {
        let full = self.to_json_all();
        match muscles {
            None => Ok(full),
            Some(names) => narrow_json(&full, names),
        }
    }

    fn to_json_all(&self) -> Value {
        let mut nominal = Map::new();
        for (name, row) in self.muscles.iter().zip(&self.nominal) {
            nominal.insert(name.clone(), json!(row));
        }
        let exceeding: Vec<Value> = self
            .exceeding
            .iter()
            .map(|e| {
                json!({
                    "muscle": self.muscles[e.muscle],
                    "peak": e.peak,
                    "interval": e.interval,
                    "time_s": e.time_s,
                    "direction": if e.peak > 0.0 { "lengthening" } else { "shortening" },
                    "peak_lengthening": {"value": e.peak_lengthening.0, "interval": e.peak_lengthening.1,
                                          "time_s": self.time_s[e.peak_lengthening.1]},
                    "peak_shortening": {"value": e.peak_shortening.0, "interval": e.peak_shortening.1,
                                         "time_s": self.time_s[e.peak_shortening.1]},
                    "intervals": e.intervals,
                })
            })
            .collect();
        let mut mc_json = Map::new();
        let mut info = Value::Null;
        if let Some(mc) = &self.monte_carlo {
            let kk = mc.n_intervals;
            let n_it = mc.config.iterations as f64;
            for (j, name) in self.muscles.iter().enumerate() {
                let s = |v: &Vec<f64>| json!(v[j * kk..(j + 1) * kk]);
                mc_json.insert(
                    name.clone(),
                    json!({
                        "min": s(&mc.min), "max": s(&mc.max), "mean": s(&mc.mean),
                        "p05": s(&mc.p05), "p95": s(&mc.p95),
                        "percentile_error_bound": s(&mc.percentile_error_bound),
                        "analytic_min": s(&mc.analytic_min), "analytic_max": s(&mc.analytic_max),
                        "peak_lengthening": peak_json(&mc.peak_lengthening[j]),
                        "peak_shortening": peak_json(&mc.peak_shortening[j]),
                        "exceed_fraction": mc.exceed_count[j] as f64 / n_it,
                        "exceed_fraction_lengthening": mc.exceed_lengthening_count[j] as f64 / n_it,
                        "exceed_fraction_shortening": mc.exceed_shortening_count[j] as f64 / n_it,
                    }),
                );
            }
            let c = &mc.convergence;
            info = json!({
                "iterations": mc.config.iterations,
                "moment_arm_spread": mc.config.moment_arm_spread,
                "fiber_length_spread": mc.config.fiber_length_spread,
                "seed": mc.config.seed,
                "sampling": "each non-zero moment arm r_ij scaled by an independent U[1-s, 1+s) factor per iteration (constant over the motion); with fiber_length_spread, each l_o likewise; random streams: SplitMix64 keyed by (seed, iteration)",
                "percentiles": "nearest-rank p05/p95 from a per-cell histogram over [analytic_min, analytic_max]; |error| <= percentile_error_bound = (analytic_max - analytic_min) / percentile_bins",
                "percentile_bins": mc.percentile_bins,
                "exceed_fraction": "fraction of iterations with max over intervals of |vbar| > threshold",
                "convergence": {
                    "muscle": self.muscles[c.muscle],
                    "quantity": c.quantity.name(),
                    "quantity_description": match c.quantity {
                        ConvergenceQuantity::PeakLengthening => "running mean of the per-iteration peak lengthening velocity (max over intervals of vbar)",
                        ConvergenceQuantity::PeakShortening => "running mean of the per-iteration peak shortening velocity (min over intervals of vbar)",
                        ConvergenceQuantity::PeakMagnitude => "running mean of the per-iteration peak |vbar| (max over intervals)",
                    },
                    "tolerance": c.tolerance,
                    "final_mean": c.final_mean,
                    "iterations_to_converge": c.iterations_to_converge,
                    "criterion": "smallest t with |M(t') - M(N)| <= tolerance |M(N)| for every t' >= t",
                    "running_mean": {
                        "iterations": c.running_mean.iter().map(|p| p.0).collect::<Vec<_>>(),
                        "mean": c.running_mean.iter().map(|p| p.1).collect::<Vec<_>>(),
                    },
                },
            });
        }
        json!({
            "model": self.model,
            "motion": self.motion,
            "muscles": self.muscles,
            "time_s": self.time_s,
            "nominal": nominal,
            "monte_carlo": mc_json,
            "exceeding": exceeding,
            "threshold": self.threshold,
            "units": "fibre lengths per second (v / l_o); time_s = interval midpoints, s",
            "sign_convention": SIGN_CONVENTION,
            "monte_carlo_info": info,
            "params": self.params.canonical(),
            "motion_columns": self.columns.to_json(),
            "length_changes": self.length_changes.as_ref().map(|l| json!({
                "muscles": l.muscles.iter().map(|&j| &self.muscles[j]).collect::<Vec<_>>(),
                "method": LENGTH_METHOD,
                "tolerance_m": PATH_SWITCH_TOLERANCE,
                "path_switches": l.switches.iter()
                    .map(|(j, ks)| (self.muscles[*j].clone(), json!(ks)))
                    .collect::<Map<String, Value>>(),
                "path_switches_note": PATH_SWITCH_NOTE,
            })),
        })
    }
}

/// Narrows a `fiber_velocity` result JSON (as produced by
/// [`VelocityResult::to_json`], e.g. read back from storage) to `names`: the
/// `muscles` list, `nominal`, `monte_carlo`, `exceeding` and the muscles of
/// `length_changes`. Works on the stored
/// form so a server need not keep the typed result.
pub fn narrow_json(result: &Value, names: &[String]) -> Result<Value, UnknownMuscles> {
    if !result.is_object() {
        return Err(UnknownMuscles(names.to_vec()));
    }
    let all: Vec<&str> = result["muscles"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    let unknown: Vec<String> = names
        .iter()
        .filter(|n| !all.contains(&n.as_str()))
        .cloned()
        .collect();
    if !unknown.is_empty() {
        return Err(UnknownMuscles(unknown));
    }
    let keep = |n: &str| names.iter().any(|x| x == n);
    let mut out = result.clone();
    out["muscles"] = json!(all.iter().filter(|n| keep(n)).collect::<Vec<_>>());
    for key in ["nominal", "monte_carlo"] {
        if let Some(m) = out.get_mut(key).and_then(Value::as_object_mut) {
            m.retain(|k, _| keep(k));
        }
    }
    if let Some(a) = out.get_mut("exceeding").and_then(Value::as_array_mut) {
        a.retain(|e| e["muscle"].as_str().is_some_and(keep));
    }
    if let Some(l) = out.get_mut("length_changes").and_then(Value::as_object_mut) {
        if let Some(a) = l.get_mut("muscles").and_then(Value::as_array_mut) {
            a.retain(|m| m.as_str().is_some_and(keep));
        }
        if let Some(m) = l.get_mut("path_switches").and_then(Value::as_object_mut) {
            m.retain(|k, _| keep(k));
        }
    }
    Ok(out)
}
