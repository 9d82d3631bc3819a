//! Work arrays shared by all slots of one solver.

use crate::lp::AtBounds;

/// Work arrays shared by all slots (sized n + m or m).
#[derive(Debug, Default)]
pub(super) struct Work {
    pub(super) x: Vec<f64>,
    pub(super) d: Vec<f64>,
    pub(super) lo: Vec<f64>,
    pub(super) up: Vec<f64>,
    pub(super) cost: Vec<f64>,
    pub(super) alpha_row: Vec<f64>,
    /// Dual ratio test keys per column (kept by `Core::dual`): `toward` is TOWARD of
    /// the status for a movable non-basic column and 0 for basic or fixed ones;
    /// `free` is 1 for a movable non-basic column at zero (free variable), else 0.
    pub(super) toward: Vec<f64>,
    pub(super) free: Vec<f64>,
    pub(super) y: Vec<f64>,
    pub(super) col: Vec<f64>,
    pub(super) rhs: Vec<f64>,
    /// x with the basic entries 0 (n), and N x_N and sum_j |A_ij x_j| over the
    /// non-basic structural columns (m): see `Core::nonbasic_products`.
    pub(super) xn: Vec<f64>,
    pub(super) nx: Vec<f64>,
    pub(super) nabs: Vec<f64>,
    pub(super) bmat: Vec<f64>,
    /// The long-step ratio test's eligible columns (`long_step`), and the
    /// change of N x_N its flips make (m).
    pub(super) cand: Vec<Breakpoint>,
    pub(super) dx: Vec<f64>,
    /// The entries of the last certified x at their bounds (`LpSolver::at_bounds`;
    /// n <= `at_bounds::WORD` only).
    pub(super) at: AtBounds,
}

/// One eligible column of the ratio test: its breakpoint t = num / key, the slope
/// it takes away when flipped (`weight` = key (u - l), infinite when it cannot
/// flip), its index and `num`, `key` as in `Work::dual_ratio`
/// (the long-step ratio test, `long_step`).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Breakpoint {
    pub(super) t: f64,
    pub(super) weight: f64,
    pub(super) num: f64,
    pub(super) key: f64,
    pub(super) j: usize,
}
