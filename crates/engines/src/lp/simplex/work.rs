//! Work arrays shared by all slots of one solver.

use super::breakpoints::{Breakpoint, Histogram};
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
    /// The long-step ratio test's breakpoints per column (NaN where not
    /// eligible; `heavy`: +inf where the column's weight is below the slope),
    /// its kept columns' indices and their candidates (`long_step`), and the
    /// change of N x_N its flips make (m).
    pub(super) bp: Vec<f64>,
    pub(super) heavy: Vec<f64>,
    pub(super) kept: Vec<usize>,
    pub(super) cand: Vec<Breakpoint>,
    /// The candidates' weights binned by breakpoint (wide rows only).
    pub(super) hist: Histogram,
    pub(super) dx: Vec<f64>,
    /// The entries of the last certified x at their bounds (`LpSolver::at_bounds`;
    /// n <= `at_bounds::WORD` only).
    pub(super) at: AtBounds,
}

impl Work {
    /// Every array sized for m rows and n structural columns (zeroed).
    pub(super) fn shape(&mut self, m: usize, n: usize) {
        let nt = n + m;
        for v in [
            &mut self.x,
            &mut self.d,
            &mut self.lo,
            &mut self.up,
            &mut self.cost,
            &mut self.alpha_row,
            &mut self.toward,
            &mut self.free,
        ] {
            v.clear();
            v.resize(nt, 0.0);
        }
        self.xn.clear();
        self.xn.resize(n, 0.0);
        for v in [
            &mut self.y,
            &mut self.col,
            &mut self.rhs,
            &mut self.nx,
            &mut self.nabs,
            &mut self.dx,
        ] {
            v.clear();
            v.resize(m, 0.0);
        }
        self.bmat.clear();
        self.bmat.resize(m * m, 0.0);
        self.cand.clear();
        self.cand.reserve(nt);
    }
}
