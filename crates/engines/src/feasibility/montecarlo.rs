//! Monte Carlo of the feasible force set under uncertain moment arms (and
//! optionally muscle strengths), as the authors' code did for one cat.
//!
//! Iteration i draws, for every non-zero moment arm r_kj, a factor
//! u_kj ~ U[1 - s_R, 1 + s_R] and, if s_F > 0, for every muscle a factor
//! v_j ~ U[1 - s_F, 1 + s_F]; then A_i = (R o U) diag(F o v) and
//!   c_i(d) = max c  s.t.  A_i a = c J_v^T d,  lo <= a <= hi
//! for every direction d. Per direction: mean, sample SD (n - 1), 5th and 95th
//! percentiles (linear interpolation between order statistics, numpy's default),
//! min and max over iterations; and the running mean of the peak force
//! m_i = max_d c_i(d), M_k = (1/k) sum_{i<k} m_i, for convergence.
//!
//! Reproducibility: iteration i uses its own SplitMix64 stream seeded from
//! (seed, i) and a fresh solver, and solves its directions in order, so results
//! are bit-identical whatever the thread count. Moment-arm factors are drawn
//! first (column by column, dof within muscle), then strength factors, so the
//! moment-arm draws do not depend on s_F.
//!
//! Memory: all iterations x directions forces are kept (8 bytes each) for exact
//! percentiles; `MAX_CELLS` caps that product (160 MB).

use nalgebra::DMatrix;
use rayon::prelude::*;

use super::problem::{ActivationLimits, ForceProblem};
use super::vectormap::{MaxForce, Workspace, max_force};
use crate::control::{Cancelled, Control};
use crate::lp::LpSolver;
use crate::model::LimbModel;
use crate::model::fields::Invalid;
use crate::numerics::splitmix::SplitMix64;
use crate::sphere::Directions;

/// Largest iterations x directions kept in memory.
pub const MAX_CELLS: usize = 20_000_000;
/// Largest number of iterations.
pub const MAX_ITERATIONS: usize = 100_000;

/// What to sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonteCarloSpec {
    pub iterations: usize,
    /// s_R in [0, 1): moment-arm factor spread.
    pub moment_arm_spread: f64,
    /// s_F in [0, 1): max-force factor spread (0: strengths fixed).
    pub max_force_spread: f64,
    pub seed: u64,
}

/// Why a Monte Carlo did not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MonteCarloError {
    #[error(transparent)]
    Invalid(#[from] Invalid),
    #[error(
        "{iterations} iterations x {directions} directions = {cells} values exceeds the limit of {max}"
    )]
    TooLarge {
        iterations: usize,
        directions: usize,
        cells: usize,
        max: usize,
    },
    #[error(transparent)]
    Cancelled(#[from] Cancelled),
}

/// Per-direction statistics over the iterations (newtons). Directions whose LP
/// failed in an iteration are left out of that direction's statistics and counted
/// in `failures`.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceMonteCarlo {
    pub directions: Directions,
    pub spec: MonteCarloSpec,
    /// c(d) of the unperturbed model, computed exactly as an iteration is.
    pub nominal: Vec<f64>,
    pub mean: Vec<f64>,
    pub sd: Vec<f64>,
    pub p05: Vec<f64>,
    pub p95: Vec<f64>,
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    /// Iterations in which the direction had no number.
    pub failures: Vec<usize>,
    /// m_i = max over directions of c_i(d), per iteration.
    pub peak: Vec<f64>,
    /// Running mean of m_i: M_k = mean(m_0..m_k).
    pub running_mean_peak: Vec<f64>,
}

/// The perturbed problem of iteration `i` (i = None: nominal).
fn perturbed(
    model: &LimbModel,
    base: &ForceProblem,
    spec: &MonteCarloSpec,
    i: Option<u64>,
) -> ForceProblem {
    let mut p = base.clone();
    let Some(i) = i else {
        return p;
    };
    let mut rng = SplitMix64::stream(spec.seed, i);
    let r = &model.moment_arms;
    let mut rr = DMatrix::zeros(r.nrows(), r.ncols());
    for j in 0..r.ncols() {
        for k in 0..r.nrows() {
            if r[(k, j)] != 0.0 {
                rr[(k, j)] = r[(k, j)] * rng.factor(spec.moment_arm_spread);
            }
        }
    }
    for (j, m) in model.muscles.iter().enumerate() {
        let f = if spec.max_force_spread > 0.0 {
            m.strength() * rng.factor(spec.max_force_spread)
        } else {
            m.strength()
        };
        p.a.column_mut(j).copy_from(&(rr.column(j) * f));
    }
    p
}

/// c(d) over `dirs` for one problem, with a fresh solver, in order (NaN: no number).
fn forces(
    p: &ForceProblem,
    dirs: &Directions,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<Vec<f64>, Cancelled> {
    let mut solver = make_solver();
    let mut ws = Workspace::new(p);
    let mut out = Vec::with_capacity(dirs.len());
    for d in &dirs.0 {
        control.check()?;
        let c = match max_force(p, &p.tau(d), solver.as_mut(), &mut ws) {
            Ok(MaxForce::Ok { force, .. }) => force,
            _ => f64::NAN,
        };
        out.push(c);
        control.advance(1);
    }
    Ok(out)
}

/// Linear-interpolation quantile of sorted data (numpy "linear"): x[(n-1) q].
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = (sorted.len() - 1) as f64 * q;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Runs the Monte Carlo (see the module doc). Progress: one unit per direction
/// solved; the total is (iterations + 1) x directions (the +1 is the nominal run).
pub fn force_monte_carlo(
    model: &LimbModel,
    limits: &ActivationLimits,
    dirs: &Directions,
    spec: &MonteCarloSpec,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<ForceMonteCarlo, MonteCarloError> {
    check_size(dirs, spec)?;
    let nominal = nominal_forces(model, limits, dirs, make_solver, control)?;
    let iterations = 0..spec.iterations as u64;
    let runs = iteration_forces(model, limits, dirs, spec, iterations, make_solver, control)?;
    Ok(summarise(dirs, spec, nominal, &runs))
}

/// Refuses more iterations, or iterations x directions, than the limits.
pub fn check_size(dirs: &Directions, spec: &MonteCarloSpec) -> Result<(), MonteCarloError> {
    let cells = spec.iterations.saturating_mul(dirs.len());
    if cells > MAX_CELLS || spec.iterations > MAX_ITERATIONS {
        return Err(MonteCarloError::TooLarge {
            iterations: spec.iterations,
            directions: dirs.len(),
            cells,
            max: MAX_CELLS,
        });
    }
    Ok(())
}

/// c(d) of the unperturbed model over `dirs` (one progress unit per direction).
pub fn nominal_forces(
    model: &LimbModel,
    limits: &ActivationLimits,
    dirs: &Directions,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<Vec<f64>, MonteCarloError> {
    let base = ForceProblem::new(model, limits)?;
    Ok(forces(&base, dirs, make_solver, control)?)
}

/// c_i(d) over `dirs` for the iterations `iterations`, one row per iteration in
/// order; each iteration has its own stream and solver, so any range gives the
/// rows of the whole run.
pub fn iteration_forces(
    model: &LimbModel,
    limits: &ActivationLimits,
    dirs: &Directions,
    spec: &MonteCarloSpec,
    iterations: std::ops::Range<u64>,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<Vec<Vec<f64>>, MonteCarloError> {
    let base = ForceProblem::new(model, limits)?;
    Ok(iterations
        .into_par_iter()
        .map(|i| {
            forces(
                &perturbed(model, &base, spec, Some(i)),
                dirs,
                make_solver,
                control,
            )
        })
        .collect::<Result<_, _>>()?)
}

/// The statistics of the iterations' rows `runs` (all of them, in order).
pub fn summarise(
    dirs: &Directions,
    spec: &MonteCarloSpec,
    nominal: Vec<f64>,
    runs: &[Vec<f64>],
) -> ForceMonteCarlo {
    let n_dirs = dirs.len();
    let mut out = ForceMonteCarlo {
        directions: dirs.clone(),
        spec: *spec,
        nominal,
        mean: Vec::with_capacity(n_dirs),
        sd: Vec::with_capacity(n_dirs),
        p05: Vec::with_capacity(n_dirs),
        p95: Vec::with_capacity(n_dirs),
        min: Vec::with_capacity(n_dirs),
        max: Vec::with_capacity(n_dirs),
        failures: Vec::with_capacity(n_dirs),
        peak: Vec::with_capacity(spec.iterations),
        running_mean_peak: Vec::with_capacity(spec.iterations),
    };
    let mut column = Vec::with_capacity(spec.iterations);
    for k in 0..n_dirs {
        column.clear();
        column.extend(runs.iter().map(|r| r[k]).filter(|c| !c.is_nan()));
        column.sort_by(f64::total_cmp);
        let n = column.len() as f64;
        let mean = column.iter().sum::<f64>() / n;
        let ss = column.iter().map(|c| (c - mean).powi(2)).sum::<f64>();
        out.mean.push(mean);
        out.sd.push(if column.len() > 1 {
            (ss / (n - 1.0)).sqrt()
        } else {
            f64::NAN
        });
        out.p05.push(quantile(&column, 0.05));
        out.p95.push(quantile(&column, 0.95));
        out.min.push(column.first().copied().unwrap_or(f64::NAN));
        out.max.push(column.last().copied().unwrap_or(f64::NAN));
        out.failures.push(spec.iterations - column.len());
    }
    let mut sum = 0.0;
    for (i, r) in runs.iter().enumerate() {
        let m = r
            .iter()
            .copied()
            .filter(|c| !c.is_nan())
            .fold(f64::NEG_INFINITY, f64::max);
        sum += m;
        out.peak.push(m);
        out.running_mean_peak.push(sum / (i + 1) as f64);
    }
    out
}

impl ForceMonteCarlo {
    /// Relative change of the running mean of the peak over the last `window`
    /// iterations: max |M_k - M_last| / M_last for k in the window (the paper's
    /// convergence criterion, e.g. < 2%). NaN with fewer than window + 1 iterations.
    pub fn convergence(&self, window: usize) -> f64 {
        let m = &self.running_mean_peak;
        if m.len() <= window {
            return f64::NAN;
        }
        let last = m[m.len() - 1];
        m[m.len() - 1 - window..]
            .iter()
            .map(|x| (x - last).abs() / last.abs())
            .fold(0.0, f64::max)
    }
}

/// Parameters of the `force_monte_carlo` job kind.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceMonteCarloParams {
    /// Model id.
    pub model: String,
    pub directions: Directions,
    pub spec: MonteCarloSpec,
    pub activation_limits: ActivationLimits,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantile_interpolates() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&x, 0.5), 3.0);
        assert!((quantile(&x, 0.05) - 1.2).abs() < 1e-15);
    }
}
