//! The Monte Carlo's configuration, its fixed sizes, and the exact fixed-point
//! sums and analytic ranges that make its statistics order-independent.

use crate::velocity::nominal::{Kinematics, LENGTH_RESIDUAL};

pub use super::kernels::PERCENTILE_BINS;
use super::kernels::fmax;
/// Most percentile counters (cells x bins) per accumulator: 2^24 (64 MiB of u32).
/// A run holds a few accumulators per worker thread at most.
pub const HISTOGRAM_BUDGET: usize = 1 << 24;
/// Most cells (muscles x intervals) the Monte Carlo accepts (65,536).
pub const MAX_CELLS: usize = HISTOGRAM_BUDGET / PERCENTILE_BINS;
/// Bins of the per-muscle peak-velocity histograms.
pub const PEAK_BINS: usize = 64;
/// Relative tolerance of the convergence test (the paper's 2%).
pub const CONVERGENCE_TOLERANCE: f64 = 0.02;
/// Fractional bits of the fixed-point sums.
pub(super) const FIXED_BITS: i32 = 48;
/// Target work (multiply-adds plus cell updates) per block: ~ a few ms, so
/// cancellation is seen quickly.
pub(super) const BLOCK_WORK: usize = 4_000_000;
/// Iterations per tile (a cell's tile of velocities stays in L1).
pub(super) const TILE: usize = 256;
/// Most weights held per tile (entries x tile), 2 MiB of f64.
pub(super) const TILE_VALUES: usize = 1 << 18;

/// The Monte Carlo's inputs besides the kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct McConfig {
    pub iterations: u64,
    /// s_r in [0, 1).
    pub moment_arm_spread: f64,
    /// s_l in [0, 1).
    pub fiber_length_spread: f64,
    pub seed: u64,
    /// Threshold on |vbar| (fibre lengths / s).
    pub threshold: f64,
    /// Muscle index whose running mean is tested for convergence.
    pub convergence_muscle: usize,
    /// Which per-iteration peak of that muscle is averaged.
    pub convergence_quantity: ConvergenceQuantity,
}

/// The per-iteration quantity of the convergence test.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ConvergenceQuantity {
    /// max_k vbar_jk (physical lengthening; the default).
    #[default]
    PeakLengthening,
    /// min_k vbar_jk (physical shortening, the paper's "lengthening" label).
    PeakShortening,
    /// max_k |vbar_jk|.
    PeakMagnitude,
}

impl ConvergenceQuantity {
    pub const NAMES: [&'static str; 3] = ["peak_lengthening", "peak_shortening", "peak_magnitude"];

    pub fn name(self) -> &'static str {
        match self {
            Self::PeakLengthening => Self::NAMES[0],
            Self::PeakShortening => Self::NAMES[1],
            Self::PeakMagnitude => Self::NAMES[2],
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "peak_lengthening" => Some(Self::PeakLengthening),
            "peak_shortening" => Some(Self::PeakShortening),
            "peak_magnitude" => Some(Self::PeakMagnitude),
            _ => None,
        }
    }

    /// The quantity from an iteration's peak lengthening and peak shortening.
    #[inline(always)]
    pub fn of(self, pmax: f64, pmin: f64) -> f64 {
        match self {
            Self::PeakLengthening => pmax,
            Self::PeakShortening => pmin,
            Self::PeakMagnitude => fmax(pmax, -pmin),
        }
    }
}

pub(super) fn to_fixed(x: f64) -> i128 {
    (x * (2f64).powi(FIXED_BITS)) as i128
}

pub(super) fn from_fixed(x: i128) -> f64 {
    x as f64 * (2f64).powi(-FIXED_BITS)
}

/// Analytic extremes of each cell (every factor at an end of its interval):
/// S_max = sum_i max(base (1 - s_r), base (1 + s_r)) (s_r = 0 for a length
/// residual), hi = max(S_max / (1 - s_l),
/// S_max / (1 + s_l)); likewise lo from S_min.
pub fn analytic_range(kin: &Kinematics, s_r: f64, s_l: f64) -> (Vec<f64>, Vec<f64>) {
    let kk = kin.n_intervals;
    let mut lo = vec![0.0; kin.n_muscles * kk];
    let mut hi = vec![0.0; kin.n_muscles * kk];
    for j in 0..kin.n_muscles {
        for k in 0..kk {
            let (mut smin, mut smax) = (0.0f64, 0.0f64);
            for e in kin.entries_of(j) {
                let b = kin.base[e * kk + k];
                let s_r = if kin.entries[e].0 == LENGTH_RESIDUAL {
                    0.0
                } else {
                    s_r
                };
                let (a, c) = (b * (1.0 - s_r), b * (1.0 + s_r));
                smin += a.min(c);
                smax += a.max(c);
            }
            lo[j * kk + k] = (smin / (1.0 - s_l)).min(smin / (1.0 + s_l));
            hi[j * kk + k] = (smax / (1.0 - s_l)).max(smax / (1.0 + s_l));
        }
    }
    (lo, hi)
}
