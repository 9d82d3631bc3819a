//! Cross-individual vectormap statistics (the paper's Figure 3): on one direction
//! set, the mean and sample SD (n - 1) of max force across models, and of each
//! shared muscle's activation bounds.

use super::problem::ForceProblem;
use super::vectormap::{SweepSpec, Vectormap, vectormap};
use crate::control::{Cancelled, Control};
use crate::lp::LpSolver;
use crate::sphere::Directions;

/// Mean and sample standard deviation (divisor n - 1) across `series`, index by index.
/// NaN where any series is NaN.
pub fn mean_sd(series: &[&[f64]]) -> (Vec<f64>, Vec<f64>) {
    let len = series.first().map_or(0, |s| s.len());
    let n = series.len() as f64;
    (0..len)
        .map(|k| {
            let mean = series.iter().map(|s| s[k]).sum::<f64>() / n;
            let ss = series.iter().map(|s| (s[k] - mean).powi(2)).sum::<f64>();
            (mean, (ss / (n - 1.0)).sqrt())
        })
        .unzip()
}

/// Statistics over two or more models on the same directions.
#[derive(Debug, Clone, PartialEq)]
pub struct VectormapStats {
    pub directions: Directions,
    /// One vectormap per model, in input order.
    pub per_model: Vec<Vectormap>,
    pub mean_max_force: Vec<f64>,
    pub sd_max_force: Vec<f64>,
    pub alphas: Vec<f64>,
    /// Muscles present in every model (in the first model's order).
    pub shared_muscles: Vec<String>,
    /// Same layout as `Vectormap::lower`: [(mi * n_alphas + ai) * n_dirs + k].
    pub mean_lower: Vec<f64>,
    pub sd_lower: Vec<f64>,
    pub mean_upper: Vec<f64>,
    pub sd_upper: Vec<f64>,
}

/// Muscle names present in every problem, in the first problem's order.
pub fn shared_muscles(problems: &[ForceProblem]) -> Vec<String> {
    let Some(first) = problems.first() else {
        return vec![];
    };
    first
        .muscles
        .iter()
        .filter(|m| problems.iter().all(|p| p.muscle_index(m).is_some()))
        .cloned()
        .collect()
}

/// The shared muscles whose bounds are computed (none without alphas) and each
/// model's sweep over them.
pub fn sweep_specs(problems: &[ForceProblem], alphas: &[f64]) -> (Vec<String>, Vec<SweepSpec>) {
    let shared = if alphas.is_empty() {
        vec![]
    } else {
        shared_muscles(problems)
    };
    let specs = problems
        .iter()
        .map(|p| SweepSpec {
            alphas: alphas.to_vec(),
            muscles: shared.iter().filter_map(|m| p.muscle_index(m)).collect(),
        })
        .collect();
    (shared, specs)
}

/// Vectormaps of every model on `dirs` (bounds of the shared muscles at `alphas`),
/// then their mean and SD. Advances `control` by one per model and direction.
pub fn vectormap_stats(
    problems: &[ForceProblem],
    dirs: &Directions,
    alphas: &[f64],
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<VectormapStats, Cancelled> {
    let (shared, specs) = sweep_specs(problems, alphas);
    let per_model = problems
        .iter()
        .zip(&specs)
        .map(|(p, spec)| vectormap(p, dirs, spec, make_solver, control))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(combine(per_model, alphas, shared))
}

/// The statistics of per-model vectormaps on the same directions (computed
/// whole, or merged from chunks).
pub fn combine(per_model: Vec<Vectormap>, alphas: &[f64], shared: Vec<String>) -> VectormapStats {
    let forces: Vec<&[f64]> = per_model.iter().map(|v| v.max_force.as_slice()).collect();
    let (mean_max_force, sd_max_force) = mean_sd(&forces);
    let lowers: Vec<&[f64]> = per_model.iter().map(|v| v.lower.as_slice()).collect();
    let uppers: Vec<&[f64]> = per_model.iter().map(|v| v.upper.as_slice()).collect();
    let (mean_lower, sd_lower) = mean_sd(&lowers);
    let (mean_upper, sd_upper) = mean_sd(&uppers);
    VectormapStats {
        directions: per_model
            .first()
            .map(|v| v.directions.clone())
            .unwrap_or_else(|| Directions(vec![])),
        per_model,
        mean_max_force,
        sd_max_force,
        alphas: alphas.to_vec(),
        shared_muscles: shared,
        mean_lower,
        sd_lower,
        mean_upper,
        sd_upper,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_sd_uses_n_minus_one() {
        let (m, s) = mean_sd(&[&[1.0, 0.0], &[3.0, 0.0]]);
        assert_eq!(m, vec![2.0, 0.0]);
        assert!((s[0] - 2f64.sqrt()).abs() < 1e-15 && s[1] == 0.0);
    }
}
