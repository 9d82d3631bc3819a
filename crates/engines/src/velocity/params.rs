//! The analysis's parameters and limits: the Monte Carlo's (iterations,
//! spreads, seed) and the threshold and convergence test of [`super::analyse`].
//! The `fiber_velocity` kind's typed request is their one declaration; this is
//! what the engine takes.

use serde_json::{Value, json};

use super::monte_carlo::ConvergenceQuantity;

/// Most Monte Carlo iterations accepted.
pub const MAX_ITERATIONS: u64 = 10_000_000;
/// Iterations when `monte_carlo` is given without `iterations`.
pub const DEFAULT_ITERATIONS: u64 = 1000;
/// Moment-arm spread when not given (the paper's +-25%).
pub const DEFAULT_MOMENT_ARM_SPREAD: f64 = 0.25;
/// Largest accepted fibre-length spread (l_o scaled by down to 0.1).
pub const MAX_FIBER_LENGTH_SPREAD: f64 = 0.9;
/// Default threshold on |vbar|, fibre lengths per second (the paper's 5).
pub const DEFAULT_THRESHOLD: f64 = 5.0;
/// Largest accepted seed: 2^53 - 1, so that every seed is exact as a JSON
/// number in any client and in content-derived ids.
pub const MAX_SEED: u64 = (1 << 53) - 1;
/// Most Monte Carlo work accepted: iterations x (non-zero moment-arm series x
/// intervals + muscles x intervals), about a few minutes of one core.
pub const MAX_WORK: u64 = 200_000_000_000;

/// Most muscles x intervals of one analysis (the nominal series and result
/// size): 5,000,000.
pub const MAX_RESULT_CELLS: usize = 5_000_000;
/// Most (moving dof, muscle, interval) terms of one analysis (the memory of
/// base_ijk, 8 bytes each): 20,000,000.
pub const MAX_TERMS: usize = 20_000_000;
/// |L_j,k+1 - L_jk - (-sum_i r_ij dtheta_ik)| (m) above which an interval of a
/// muscle whose motion carries lengths and per-posture moment arms is named
/// as a path switch: a jump in length the moment arms do not explain (a
/// conditional path point switching, a wrapping surface engaging). 0.1 mm: the
/// trapezoid rule's own error stays below 0.03 mm on a 60 Hz walk.
pub const PATH_SWITCH_TOLERANCE: f64 = 1e-4;

/// `monte_carlo` parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarloParams {
    pub iterations: u64,
    /// Each non-zero moment arm is scaled by an independent U[1 - s, 1 + s) factor.
    pub moment_arm_spread: f64,
    /// Each l_o is scaled by an independent U[1 - s, 1 + s) factor (0: off).
    pub fiber_length_spread: f64,
    pub seed: u64,
}

/// Parameters of a fibre-velocity analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityParams {
    /// None: nominal velocities only.
    pub monte_carlo: Option<MonteCarloParams>,
    /// Threshold on |vbar| (fibre lengths / s), > 0.
    pub threshold: f64,
    /// Muscle for the convergence test (default: the muscle with the largest
    /// nominal value of `convergence_quantity`).
    pub convergence_muscle: Option<String>,
    /// Per-iteration quantity averaged by the convergence test (default: peak
    /// lengthening). `peak_shortening` reproduces the paper's choice under its
    /// reversed label (its "lengthening" infraspinatus is physically shortening).
    pub convergence_quantity: ConvergenceQuantity,
}

impl Default for VelocityParams {
    fn default() -> Self {
        VelocityParams {
            monte_carlo: None,
            threshold: DEFAULT_THRESHOLD,
            convergence_muscle: None,
            convergence_quantity: ConvergenceQuantity::PeakLengthening,
        }
    }
}

impl VelocityParams {
    /// All parameters with defaults filled in, as the result's provenance records them.
    pub fn canonical(&self) -> Value {
        json!({
            "threshold": self.threshold,
            "convergence_muscle": self.convergence_muscle,
            "convergence_quantity": self.convergence_quantity.name(),
            "monte_carlo": self.monte_carlo.as_ref().map(|m| json!({
                "iterations": m.iterations,
                "moment_arm_spread": m.moment_arm_spread,
                "fiber_length_spread": m.fiber_length_spread,
                "seed": m.seed,
            })),
        })
    }
}
