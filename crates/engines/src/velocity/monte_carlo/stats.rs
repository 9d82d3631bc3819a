//! What a Monte Carlo run reports: per-cell summaries, per-muscle peak
//! histograms and the convergence of the running mean.

use super::config::{ConvergenceQuantity, McConfig};

/// A histogram over [lo, hi] in equal bins.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    pub lo: f64,
    pub hi: f64,
    pub counts: Vec<u64>,
}

impl Histogram {
    /// Bin edges lo + b (hi - lo) / B, b = 0..=B.
    pub fn edges(&self) -> Vec<f64> {
        let b = self.counts.len();
        (0..=b)
            .map(|i| self.lo + (self.hi - self.lo) * i as f64 / b as f64)
            .collect()
    }
}

/// Distribution over iterations of one muscle's per-iteration peak.
#[derive(Debug, Clone, PartialEq)]
pub struct PeakStats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub histogram: Histogram,
}

/// The paper's convergence test on one muscle.
#[derive(Debug, Clone, PartialEq)]
pub struct Convergence {
    pub muscle: usize,
    pub quantity: ConvergenceQuantity,
    pub tolerance: f64,
    /// M(N): mean over all iterations of the muscle's per-iteration quantity.
    pub final_mean: f64,
    /// t*: the running mean stays within tolerance of M(N) from this iteration
    /// count on (1-based); None if only the last iteration qualifies trivially.
    pub iterations_to_converge: Option<u64>,
    /// (t, M(t)) at t = 1..=100 and then every max(1, N/400) iterations, and N.
    pub running_mean: Vec<(u64, f64)>,
}

/// Monte Carlo statistics; per-cell vectors are muscle-major (index j K + k).
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarloStats {
    pub config: McConfig,
    pub n_muscles: usize,
    pub n_intervals: usize,
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub mean: Vec<f64>,
    pub p05: Vec<f64>,
    pub p95: Vec<f64>,
    /// (hi - lo) / B per cell: bound on |p05 error| and |p95 error|.
    pub percentile_error_bound: Vec<f64>,
    /// Analytic extremes lo_jk, hi_jk (every factor at 1 +- spread).
    pub analytic_min: Vec<f64>,
    pub analytic_max: Vec<f64>,
    pub percentile_bins: usize,
    pub peak_lengthening: Vec<PeakStats>,
    pub peak_shortening: Vec<PeakStats>,
    /// Iterations with max_k |vbar_jk| > threshold, per muscle.
    pub exceed_count: Vec<u64>,
    /// Iterations with max_k vbar_jk > threshold.
    pub exceed_lengthening_count: Vec<u64>,
    /// Iterations with min_k vbar_jk < -threshold.
    pub exceed_shortening_count: Vec<u64>,
    pub convergence: Convergence,
}
