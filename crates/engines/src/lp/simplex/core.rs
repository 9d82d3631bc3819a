//! One solve's state (`Core`) and its top-level flow: warm start or cold start, then
//! certification.

use super::bound_state::BoundState::{self, AtLower, AtUpper, AtZero, Basic};
use super::settings::LONG_STEP_COLUMNS;
use super::settings::{REFACTOR_EVERY, not_converged};
use super::slots::SlotState;
use super::work::Work;
use crate::lp::{BoxLp, LpError, LpStatus};

/// "No index" in pricing and ratio tests.
pub(super) const NONE: usize = usize::MAX;

/// How the simplex loops ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum End {
    Optimal,
    Infeasible,
    Unbounded,
    /// Warm basis is neither primal nor dual feasible (only from `run`).
    NeedCold,
}

/// One solve's view of the data, the slot state and the work arrays.
pub(super) struct Core<'a> {
    pub(super) m: usize,
    pub(super) n: usize,
    pub(super) a: &'a [f64],
    /// A row-major.
    pub(super) at: &'a [f64],
    pub(super) b: &'a [f64],
    pub(super) cost_lp: &'a [f64],
    pub(super) s: &'a mut SlotState,
    pub(super) w: &'a mut Work,
    pub(super) dtol: f64,
    pub(super) iters: usize,
    pub(super) max_iters: usize,
    pub(super) pivots: u64,
    /// Of `pivots`, those of the primal simplex finishing a perturbed dual optimum.
    pub(super) cleanup_pivots: u64,
    pub(super) refactors: u64,
    /// `w.rhs` = b - N x_N for the current non-basic values (set by `evaluate` and
    /// `compute_xb`, cleared when a simplex loop moves a non-basic variable).
    pub(super) rhs_fresh: bool,
}

impl<'a> Core<'a> {
    /// A solve of `lp` with A by columns (`a`) and by rows (`at`), the slot state
    /// `s` and the work arrays `w`: counters at 0, at most 50 (n + m) + 500
    /// iterations. `rhs_fresh`: whether `w` already holds the products of `s`'s
    /// basis (a warm start from the slot's cache).
    pub(super) fn new(
        lp: &BoxLp<'a>,
        (a, at): (&'a [f64], &'a [f64]),
        s: &'a mut SlotState,
        w: &'a mut Work,
        dtol: f64,
        rhs_fresh: bool,
    ) -> Self {
        let (m, n) = lp.a.shape();
        Core {
            m,
            n,
            a,
            at,
            b: lp.b,
            cost_lp: lp.cost,
            s,
            w,
            dtol,
            iters: 0,
            max_iters: 50 * (n + m) + 500,
            pivots: 0,
            cleanup_pivots: 0,
            refactors: 0,
            rhs_fresh,
        }
    }
}

impl Core<'_> {
    /// Warm start if possible, else cold; then certify. Returns (status, was_cold).
    /// `base`: the generation of the matrix `generation`'s differs from in a few
    /// columns, and those columns (see `CachedA`).
    pub(super) fn run_all(
        &mut self,
        generation: u64,
        base: (u64, &[usize]),
        x_out: &mut [f64],
    ) -> Result<(LpStatus, bool), LpError> {
        let mut cold = !self.s.valid;
        let adopted = !cold
            && self.s.generation != generation
            && self.s.generation == base.0
            && self.adopt_columns(base.1);
        if !cold
            && !adopted
            && (self.s.generation != generation || self.s.updates >= REFACTOR_EVERY)
            && !self.refactor()
        {
            cold = true;
        }
        self.s.generation = generation;
        let mut end = End::NeedCold;
        if !cold {
            self.s.valid = true;
            end = self.run(false)?;
        }
        if end == End::NeedCold {
            cold = true;
            self.cold_init();
            self.s.valid = true;
            end = self.run(true)?;
        }
        match end {
            End::Optimal => {
                let objective = self.certify(x_out)?;
                Ok((LpStatus::Optimal { objective }, cold))
            }
            End::Infeasible => Ok((LpStatus::Infeasible, cold)),
            End::Unbounded => Ok((LpStatus::Unbounded, cold)),
            End::NeedCold => Err(not_converged("no starting basis")),
        }
    }

    pub(super) fn tick(&mut self) -> Result<(), LpError> {
        self.iters += 1;
        if self.iters > self.max_iters {
            Err(not_converged("iteration limit"))
        } else {
            Ok(())
        }
    }

    /// The bound state a non-basic variable takes by default.
    pub(super) fn default_status(lo: f64, up: f64) -> BoundState {
        if lo.is_finite() {
            AtLower
        } else if up.is_finite() {
            AtUpper
        } else {
            AtZero
        }
    }

    /// Basis = the artificials (fixed to [0, 0]), B^-1 = diag(s).
    pub(super) fn cold_init(&mut self) {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&mut *self.s, &mut *self.w);
        for j in 0..n {
            s.status[j] = Self::default_status(w.lo[j], w.up[j]);
        }
        s.binv.fill(0.0);
        for i in 0..m {
            s.basis[i] = n + i;
            s.status[n + i] = Basic;
            s.art_sign[i] = 1.0;
            s.binv[i * m + i] = 1.0;
        }
        s.updates = 0;
    }

    /// From the current basis: optimal, dual simplex, primal simplex, or (cold) two
    /// phases.
    pub(super) fn run(&mut self, cold: bool) -> Result<End, LpError> {
        let (pinf, dinf) = self.evaluate();
        match (pinf, dinf) {
            (false, false) => Ok(End::Optimal),
            (true, false) => self.dual(),
            // Wide LPs: the long-step dual simplex from the bounds the reduced
            // costs prefer takes far fewer iterations than the primal's pivots.
            (false, true) if self.n >= LONG_STEP_COLUMNS => {
                if self.make_dual_feasible() {
                    self.set_nonbasic_values();
                    self.compute_xb();
                    self.dual()
                } else if cold {
                    self.two_phase()
                } else {
                    Ok(End::NeedCold)
                }
            }
            (false, true) => self.primal(),
            (true, true) => {
                if self.make_dual_feasible() {
                    self.set_nonbasic_values();
                    self.compute_xb();
                    self.dual()
                } else if cold {
                    self.two_phase()
                } else {
                    Ok(End::NeedCold)
                }
            }
        }
    }
}
