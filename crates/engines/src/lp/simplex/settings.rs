//! The simplex's tolerances and limits, in one place (reported in provenance by
//! `Simplex::describe`).

use crate::lp::LpError;

/// Bound violation tolerated on a basic variable, relative: PRIMAL_TOL (1 + |bound|).
pub const PRIMAL_TOL: f64 = 1e-10;
/// Reduced-cost sign tolerance, relative to the cost scale: DUAL_TOL (1 + max |c_j|).
pub const DUAL_TOL: f64 = 1e-10;
/// Smallest |alpha| accepted as a pivot element in the ratio tests.
pub const PIVOT_TOL: f64 = 1e-9;
/// Final certification tolerance on A x = b (scaled, see module docs) and the bounds.
pub const CHECK_TOL: f64 = 1e-9;
/// An infeasibility verdict closer than this (scaled like `CHECK_TOL`) to feasibility
/// is not certified: the solve returns `NotConverged` instead.
pub const AMBIGUOUS_TOL: f64 = 1e-7;
/// Eta updates of B^-1 before it is recomputed from scratch.
pub const REFACTOR_EVERY: u32 = 32;
/// Consecutive degenerate pivots before switching to Bland's rule.
pub const DEGENERATE_LIMIT: usize = 25;
/// Slots 0..MAX_SLOTS keep warm-start state (a slot costs ~200 bytes until used, then
/// O(m^2 + n)); larger slot numbers always start cold.
pub const MAX_SLOTS: usize = 1 << 16;
/// Relative pivot size below which a basis is treated as singular.
pub(super) const SINGULAR_TOL: f64 = 1e-11;

#[inline]
pub(super) fn ptol(bound: f64) -> f64 {
    PRIMAL_TOL * (1.0 + bound.abs())
}

pub(super) fn not_converged(msg: &str) -> LpError {
    LpError::NotConverged(format!("simplex: {msg}"))
}

/// LPs with at least this many columns take the long-step ratio test
/// (`long_step`); on narrower ones the textbook test's vectorised passes are
/// cheaper than its selection and few flips are to be had.
pub const LONG_STEP_COLUMNS: usize = 64;
