//! The result object of one sampled task: per muscle its marginal inside its LP
//! bounds, the correlations, chain diagnostics, and the classical costs
//! (sum a, sum a^2, sum a^3, max a) over the samples with the min-sum-of-squares
//! optimum placed among them.

use nalgebra::DVector;
use rayon::prelude::*;
use serde_json::{Map, Value, json};

use super::diagnostics::{ess, split_rhat};
use super::spec::Status;
use super::summary::{Marginal, QUANTILES, correlation, histogram, percentile_of};
use super::task::TaskSamples;
use crate::feasibility::ForceProblem;

/// Split-R-hat above this marks a muscle's chains as disagreeing (the threshold
/// of Vehtari et al. 2021).
pub const RHAT_MAX: f64 = 1.01;
/// Effective samples below this mark a muscle's summaries as imprecise: at 400
/// the Monte Carlo SE of its mean is sd / 20 (100 per chain for 4 chains, Vehtari
/// et al. 2021).
pub const ESS_MIN: f64 = 400.0;

/// Whether every free muscle has split-R-hat <= RHAT_MAX and ESS >= ESS_MIN, and
/// a warning naming the muscles that fail each (`names` per muscle, NaN for a
/// fixed one; a NaN of a free muscle means too few samples per chain to judge).
pub fn convergence(
    names: &[String],
    fixed: &[bool],
    ess: &[f64],
    rhat: &[f64],
) -> (bool, Vec<String>) {
    let list = |bad: &dyn Fn(usize) -> bool, value: &[f64]| -> Vec<String> {
        (0..names.len())
            .filter(|&j| !fixed[j] && bad(j))
            .map(|j| format!("{} ({:.4})", names[j], value[j]))
            .collect()
    };
    let high_rhat = list(&|j| rhat[j].is_nan() || rhat[j] > RHAT_MAX, rhat);
    let low_ess = list(&|j| ess[j].is_nan() || ess[j] < ESS_MIN, ess);
    let mut warnings = vec![];
    if !high_rhat.is_empty() {
        warnings.push(format!(
            "split-R-hat above {RHAT_MAX} (chains disagree; raise thinning or burn_in): {}",
            high_rhat.join(", ")
        ));
    }
    if !low_ess.is_empty() {
        warnings.push(format!(
            "effective sample size below {ESS_MIN} (imprecise summaries; raise samples or thinning): {}",
            low_ess.join(", ")
        ));
    }
    (warnings.is_empty(), warnings)
}

/// A cost function of an activation pattern.
pub type Cost = fn(&[f64]) -> f64;

/// The classical costs of an activation pattern, with their result keys.
pub const COSTS: [(&str, Cost); 4] = [
    ("sum", |a| a.iter().sum()),
    ("sum_sq", |a| a.iter().map(|x| x * x).sum()),
    ("sum_cube", |a| a.iter().map(|x| x * x * x).sum()),
    ("max", |a| {
        a.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }),
];

fn quantiles_json(q: &[[f64; 5]]) -> Value {
    let mut o = Map::new();
    for (k, (key, _)) in QUANTILES.iter().enumerate() {
        o.insert(
            (*key).into(),
            json!(q.iter().map(|v| v[k]).collect::<Vec<_>>()),
        );
    }
    Value::Object(o)
}

/// The summary of one series of a cost over the samples, with the optimum's value.
fn cost_json(values: &[f64], at_optimum: f64, bins: usize) -> Value {
    let m = Marginal::of(values);
    let (lo, hi) = (m.min.min(at_optimum), m.max.max(at_optimum));
    let (edges, counts) = histogram(values.iter().copied(), lo, hi, bins);
    let q: Map<String, Value> = QUANTILES
        .iter()
        .zip(m.quantiles)
        .map(|((k, _), v)| ((*k).to_string(), json!(v)))
        .collect();
    json!({
        "mean": m.mean, "sd": m.sd, "min": m.min, "max": m.max,
        "quantiles": q,
        "histogram": {"edges": edges, "counts": counts},
        "at_optimum": at_optimum,
        "optimum_percentile": percentile_of(values, at_optimum),
    })
}

/// One muscle's marginal over all chains and its chain diagnostics.
#[derive(Debug, Clone)]
pub struct MuscleChains {
    pub marginal: Marginal,
    /// Effective sample size and split-R-hat (NaN for a fixed muscle).
    pub ess: f64,
    pub rhat: f64,
}

/// Each muscle's [`MuscleChains`] from the chains' rows (n columns each).
pub fn muscle_chains(chains: &[&[f64]], fixed: &[bool]) -> Vec<MuscleChains> {
    let n = fixed.len();
    (0..n)
        .into_par_iter()
        .map(|j| {
            let per_chain: Vec<Vec<f64>> = chains
                .iter()
                .map(|c| c.iter().skip(j).step_by(n).copied().collect())
                .collect();
            let refs: Vec<&[f64]> = per_chain.iter().map(Vec::as_slice).collect();
            let (ess, rhat) = if fixed[j] {
                (f64::NAN, f64::NAN)
            } else {
                (ess(&refs), split_rhat(&refs))
            };
            MuscleChains {
                marginal: Marginal::of(&per_chain.concat()),
                ess,
                rhat,
            }
        })
        .collect()
}

/// One muscle's summaries.
struct MuscleSummary {
    marginal: Marginal,
    edges: Vec<f64>,
    counts: Vec<u64>,
    ess: f64,
    rhat: f64,
    /// Where the optimum's activation falls in the marginal (percent).
    optimum_percentile: f64,
}

/// Largest |A a - b| over the samples (N m).
pub fn max_residual(p: &ForceProblem, t: &TaskSamples) -> f64 {
    let Some(b) = t.target(p) else {
        return f64::NAN;
    };
    let b = DVector::from_column_slice(&b);
    t.walk
        .samples
        .par_chunks_exact(t.muscles.len())
        .map(|a| (&p.a * DVector::from_column_slice(a) - &b).amax())
        .reduce(|| 0.0, f64::max)
}

/// The task's result object; `bins` histogram bins per muscle and cost.
pub fn task_json(p: &ForceProblem, t: &TaskSamples, bins: usize) -> Value {
    let d = t.direction;
    let mut o = json!({
        "muscles": t.muscles,
        "direction": [d.x, d.y, d.z],
        "alpha": t.alpha,
        "status": t.walk.status.name(),
        "n_samples": t.n_samples(),
    });
    if let Some(reason) = &t.walk.reason {
        o["reason"] = json!(reason);
    }
    let Some(lp) = &t.lp else { return o };
    o["max_force"] = json!(lp.max_force);
    o["force"] = json!(lp.force);
    o["lower"] = json!(lp.lower);
    o["upper"] = json!(lp.upper);
    o["fixed_muscles"] = json!(
        (0..t.muscles.len())
            .filter(|&j| t.walk.fixed[j])
            .map(|j| &t.muscles[j])
            .collect::<Vec<_>>()
    );
    o["dimension"] = json!(t.walk.dimension);
    o["chebyshev_radius"] = json!(t.walk.radius);
    o["start"] = json!(t.walk.start);
    o["rounding"] = json!(t.walk.rounding.name());
    if t.walk.status == Status::Point {
        o["point"] = json!(t.walk.start);
    }
    if t.walk.status != Status::Ok {
        return o;
    }
    let n = t.muscles.len();
    let columns: Vec<Vec<f64>> = (0..n)
        .into_par_iter()
        .map(|j| t.walk.samples.iter().skip(j).step_by(n).copied().collect())
        .collect();
    let per_muscle: Vec<MuscleSummary> = (muscle_chains(&t.chains(), &t.walk.fixed).into_iter())
        .zip(&columns)
        .enumerate()
        .map(|(j, (c, col))| {
            let (edges, counts) = histogram(col.iter().copied(), lp.lower[j], lp.upper[j], bins);
            MuscleSummary {
                marginal: c.marginal,
                edges,
                counts,
                ess: c.ess,
                rhat: c.rhat,
                optimum_percentile: percentile_of(col, lp.activation[j]),
            }
        })
        .collect();
    let pick =
        |f: &dyn Fn(&MuscleSummary) -> Value| -> Vec<Value> { per_muscle.iter().map(f).collect() };
    o["mean"] = json!(pick(&|x| json!(x.marginal.mean)));
    o["sd"] = json!(pick(&|x| json!(x.marginal.sd)));
    o["quantiles"] = quantiles_json(
        &per_muscle
            .iter()
            .map(|x| x.marginal.quantiles)
            .collect::<Vec<_>>(),
    );
    o["histogram"] =
        json!({"edges": pick(&|x| json!(x.edges)), "counts": pick(&|x| json!(x.counts))});
    o["sampled_min"] = json!(pick(&|x| json!(x.marginal.min)));
    o["sampled_max"] = json!(pick(&|x| json!(x.marginal.max)));
    // How much of each muscle's LP range the samples reach (1 = all of it).
    o["coverage"] = json!(
        (0..n)
            .map(|j| {
                let w = lp.upper[j] - lp.lower[j];
                if t.walk.fixed[j] || w <= 0.0 {
                    f64::NAN
                } else {
                    (per_muscle[j].marginal.max - per_muscle[j].marginal.min) / w
                }
            })
            .collect::<Vec<_>>()
    );
    o["correlation"] = json!(correlation(&t.walk.samples, n));
    o["ess"] = json!(pick(&|x| json!(x.ess)));
    o["rhat"] = json!(pick(&|x| json!(x.rhat)));
    let ess: Vec<f64> = per_muscle.iter().map(|x| x.ess).collect();
    let rhat: Vec<f64> = per_muscle.iter().map(|x| x.rhat).collect();
    let (converged, warnings) = convergence(&t.muscles, &t.walk.fixed, &ess, &rhat);
    o["converged"] = json!(converged);
    o["warnings"] = json!(warnings);
    let mut costs = Map::new();
    for (key, cost) in COSTS {
        let values: Vec<f64> = t.walk.samples.par_chunks_exact(n).map(cost).collect();
        costs.insert(key.into(), cost_json(&values, cost(&lp.activation), bins));
    }
    costs.insert("optimum_sum_sq".into(), json!(lp.sum_squares));
    costs.insert(
        "optimum_percentile".into(),
        costs["sum_sq"]["optimum_percentile"].clone(),
    );
    o["costs"] = Value::Object(costs);
    o["optimum"] = json!({
        "activation": lp.activation,
        "sum_sq": lp.sum_squares,
        // Per muscle: where the optimum's activation falls in the sampled marginal (percent).
        "marginal_percentile": pick(&|x| json!(x.optimum_percentile)),
    });
    o["chains"] = json!(t.walk.chain_lengths.len());
    o["chain_lengths"] = json!(t.walk.chain_lengths);
    o["max_residual"] = json!(max_residual(p, t));
    o
}
