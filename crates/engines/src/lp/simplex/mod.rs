//! Fast LP backend: a dense bounded-variable revised simplex with an explicit basis
//! inverse and per-slot warm starts, for the sweeps' LPs
//!
//!   minimise cost^T x  subject to  A x = b,  lower <= x <= upper,
//!
//! with few rows m (the dofs, 7 for the cats), a few dozen columns n and only b (bound
//! LPs) or one column of A (max-force LPs) changing from one LP to the next.
//!
//! # Algorithm
//! Every row i has an artificial column s_i e_i (index n + i, s_i = +-1). A basis is m
//! column indices; B^-1 (m x m, row-major) is kept explicitly and updated by the product
//! form (eta) after each pivot, and recomputed from scratch by Gauss-Jordan elimination
//! with partial pivoting every [`REFACTOR_EVERY`] updates, whenever A changed since the
//! slot's inverse was built, and before the final check fails a result. Non-basic
//! variables sit at their lower bound, their upper bound, or (free variables) at zero.
//! With y^T = c_B^T B^-1 the reduced costs are d_j = c_j - y^T A_j and the basic values
//! x_B = B^-1 (b - N x_N).
//!
//! * **Warm start** (a slot seen before): the slot's basis and bound states are reused.
//!   If the basis is dual feasible (d_j >= 0 at lower, <= 0 at upper) but x_B violates a
//!   bound, as when only b changed, the **dual simplex** runs (leaving row by dual
//!   steepest edge, the largest viol_i^2 / ||e_i^T B^-1||^2; entering column:
//!   Harris two-pass ratio test on d_j / alpha_rj, or on LPs of at least
//!   [`LONG_STEP_COLUMNS`] columns the long-step ratio test,
//!   which flips boxed columns to their other bound past their breakpoints while the
//!   leaving variable stays infeasible, so an LP needs about m iterations, not about
//!   n, on costs perturbed by [`PERTURBATION`] against dual degeneracy and restored
//!   at the end; see `long_step`).
//!   If x_B is feasible but some d_j has the wrong sign, the **primal simplex** runs
//!   (Dantzig pricing, Harris ratio test, bound flips). If neither holds, boxed
//!   variables are moved to the bound their reduced cost prefers (which makes them dual
//!   feasible) and the dual simplex runs; failing that, the LP is cold started.
//! * **Cold start**: basis = the artificials, fixed to [0, 0]; the same dual route is
//!   tried first (it applies whenever every variable a reduced cost pushes to infinity
//!   has a finite bound that way, or one implied by a row and the other variables'
//!   bounds, such as a max-force LP's multiplier c). Otherwise **two phases**: artificials get bounds
//!   [0, inf) and signs s_i = sign(b - N x_N)_i, phase 1 minimises their sum with the
//!   primal simplex (a positive optimum means infeasible), phase 2 fixes them to [0, 0]
//!   and minimises cost^T x. Artificials that stay basic at zero are harmless and are
//!   pivoted out by later dual iterations if b moves them.
//! * **Anti-cycling**: after [`DEGENERATE_LIMIT`] consecutive degenerate pivots both
//!   methods switch to Bland's rule (smallest eligible index) for the rest of the call.
//! * **Certification**: after an optimum, A x = b is checked in the original data:
//!   |A x - b|_inf <= [`CHECK_TOL`] (1 + |b|_inf + max_i sum_j |A_ij x_j|), and every
//!   bound to [`CHECK_TOL`] (1 + |bound|). A result that fails (or an iteration limit,
//!   a singular basis, or an infeasibility verdict within a hair of feasibility) is
//!   `Err(LpError::NotConverged)`, so callers can fall back to clarabel.
//!
//! * **Fast path**: a slot whose last LP ended optimal remembers that LP's cost and
//!   bounds and, for its final basis, N x_N and the reduced costs. The next LP in the
//!   slot with bitwise the same A, cost and bounds (the bound LPs of a sweep, where only
//!   b moves) keeps a dual feasible basis, so it only needs x_B = B^-1 (b - N x_N): if
//!   that is within its bounds, the result is certified (the same residual and bound
//!   checks) and returned without any pivot. Otherwise, in `resolve_b` (whose caller
//!   promises the same data), the dual simplex starts at once from that x_B and the
//!   cached reduced costs (they do not depend on b); elsewhere the full warm start
//!   above runs.
//!
//! The solver keeps copies of the last two distinct A matrices (column- and row-major;
//! a sweep alternates the max-force matrix and the bound LPs' one) and recognises a
//! matrix by bitwise comparison, so slots are warm across that alternation. All work
//! arrays are owned by the solver and sized once per problem shape (and per slot on its
//! first use), so a solve allocates nothing (errors excepted: their messages allocate).

mod affine;
mod basis;
mod bound_state;
mod breakpoints;
mod certify;
mod core;
mod dual;
mod evaluate;
mod fast_path;
mod kernels;
mod long_step;
mod matrices;
mod primal;
mod settings;
mod slots;
#[cfg(test)]
mod tests;
mod warm;
#[cfg(test)]
mod wide_tests;
mod work;

use serde_json::json;

use super::at_bounds::WORD;
use super::{AtBounds, BoxLp, LpError, LpSolver, LpStatus};
use core::Core;
pub use long_step::PERTURBATION;
use matrices::Matrices;
pub use settings::LONG_STEP_COLUMNS;
use settings::SINGULAR_TOL;
pub use settings::{
    AMBIGUOUS_TOL, CHECK_TOL, DEGENERATE_LIMIT, DUAL_TOL, MAX_SLOTS, PIVOT_TOL, PRIMAL_TOL,
    REFACTOR_EVERY,
};
use slots::{SlotState, store_cache};
use work::Work;

/// Counters for provenance and benchmarks.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct SimplexStats {
    pub solves: u64,
    /// Basis changes (bound flips not included).
    pub pivots: u64,
    /// Solves that needed no pivot at all.
    pub no_pivot: u64,
    /// Of those, solves on a seed slot's basis (one of `resolve_b`'s seeds, adopted).
    pub seeded: u64,
    /// Solves that ran the dual simplex from a slot's cached reduced costs
    /// (`resolve_b` after the no-pivot path failed).
    pub warm_dual: u64,
    /// Solves that started from the artificial basis.
    pub cold_starts: u64,
    /// Of `pivots`, those of the primal simplex that finishes a wide LP's dual
    /// optimum once its perturbed costs are restored (`long_step`).
    pub cleanup_pivots: u64,
    /// From-scratch computations of B^-1.
    pub refactors: u64,
    /// Solves that returned an error.
    pub failures: u64,
}

/// The dense bounded-variable revised simplex (see the module docs).
#[derive(Debug, Default)]
pub struct Simplex {
    m: usize,
    n: usize,
    /// The last two distinct A matrices seen.
    a_cache: Matrices,
    slots: Vec<SlotState>,
    scratch: SlotState,
    w: Work,
    /// Whether the last `LpSolver` call ended `Optimal` (`w.at` is then its x's).
    at_ok: bool,
    stats: SimplexStats,
}

impl Simplex {
    pub fn new() -> Self {
        Self::default()
    }

    /// Counters since creation (or the last `reset_stats`).
    pub fn stats(&self) -> SimplexStats {
        self.stats
    }

    pub fn reset_stats(&mut self) {
        self.stats = SimplexStats::default();
    }

    /// Forgets every slot's basis, so the next solves start cold.
    pub fn reset_slots(&mut self) {
        for s in &mut self.slots {
            s.valid = false;
        }
    }

    fn set_shape(&mut self, m: usize, n: usize) {
        if self.m == m && self.n == n && self.w.x.len() == n + m {
            return;
        }
        self.m = m;
        self.n = n;
        self.w.shape(m, n);
    }

    /// The full solve; `try_fast` = false when the caller has just tried (and
    /// failed) the no-pivot path for this LP.
    fn solve_inner(
        &mut self,
        slot: usize,
        try_fast: bool,
        lp: &BoxLp<'_>,
        x_out: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        lp.check()?;
        let (m, n) = lp.a.shape();
        if x_out.len() != n {
            return Err(LpError::Dimensions(format!(
                "x has length {}, A has {n} columns",
                x_out.len()
            )));
        }
        self.set_shape(m, n);
        let a = lp.a.as_slice();
        let generation = self.a_cache.generation_of(a, m, n)?;
        if try_fast
            && slot < MAX_SLOTS
            && slot < self.slots.len()
            && self.slots[slot].cache_ok
            && let Some(st) = self.fast_path(slot, generation, lp, x_out)
        {
            self.stats.solves += 1;
            self.stats.no_pivot += 1;
            return Ok(st);
        }
        // One pass: copy bounds and costs, check them (NaN, infinite cost, empty box).
        let w = &mut self.w;
        let (mut bad, mut empty, mut cmax) = (false, false, 0.0f64);
        for j in 0..n {
            let (lo, up, c) = (lp.lower[j], lp.upper[j], lp.cost[j]);
            bad |= lo.is_nan() || up.is_nan() || !c.is_finite();
            empty |= lo > up || lo == f64::INFINITY || up == -f64::INFINITY;
            cmax = cmax.max(c.abs());
            w.lo[j] = lo;
            w.up[j] = up;
            w.cost[j] = c;
        }
        bad |= lp.b.iter().any(|v| !v.is_finite());
        if bad {
            return Err(LpError::NotConverged(
                "b, cost or bounds contain NaN or an infinite value".into(),
            ));
        }
        if empty {
            return Ok(LpStatus::Infeasible);
        }
        for i in n..n + m {
            w.lo[i] = 0.0;
            w.up[i] = 0.0;
            w.cost[i] = 0.0;
        }
        let w = &mut self.w;
        let s = if slot < MAX_SLOTS {
            if self.slots.len() <= slot {
                self.slots.resize_with(slot + 1, SlotState::default);
            }
            &mut self.slots[slot]
        } else {
            self.scratch.valid = false;
            &mut self.scratch
        };
        s.shape(m, n);
        let dtol = DUAL_TOL * (1.0 + cmax);
        let mut core = Core::new(lp, (a, &self.a_cache.recent().at), s, w, dtol, false);
        let e = self.a_cache.recent();
        let result = core.run_all(generation, (e.base, &e.changed), x_out);
        let (pivots, cleanup, refactors, dtol) =
            (core.pivots, core.cleanup_pivots, core.refactors, core.dtol);
        self.count(pivots, cleanup, refactors);
        let optimal = matches!(result, Ok((LpStatus::Optimal { .. }, _)));
        if slot < MAX_SLOTS {
            let s = &mut self.slots[slot];
            s.cache_ok = optimal;
            if optimal {
                store_cache(s, lp, &mut self.w, dtol);
            }
        }
        match &result {
            Ok((_, was_cold)) => {
                if *was_cold {
                    self.stats.cold_starts += 1;
                }
            }
            Err(_) => {
                self.stats.failures += 1;
                if slot < MAX_SLOTS {
                    self.slots[slot].valid = false;
                }
            }
        }
        result.map(|(st, _)| st)
    }

    /// Counts one solve with its pivots (`cleanup` of them finishing a perturbed
    /// optimum) and refactorisations.
    fn count(&mut self, pivots: u64, cleanup: u64, refactors: u64) {
        self.stats.solves += 1;
        self.stats.pivots += pivots;
        self.stats.cleanup_pivots += cleanup;
        self.stats.refactors += refactors;
        if pivots == 0 {
            self.stats.no_pivot += 1;
        }
    }
}

impl LpSolver for Simplex {
    fn solve(&mut self, slot: usize, lp: &BoxLp<'_>, x: &mut [f64]) -> Result<LpStatus, LpError> {
        let result = self.solve_inner(slot, true, lp, x);
        self.at_ok = matches!(result, Ok(LpStatus::Optimal { .. }));
        result
    }

    fn resolve_b(
        &mut self,
        slot: usize,
        seeds: &[usize],
        sibling: Option<usize>,
        lp: &BoxLp<'_>,
        x: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        let result = Simplex::resolve_b(self, slot, seeds, sibling, lp, x);
        self.at_ok = matches!(result, Ok(LpStatus::Optimal { .. }));
        result
    }

    fn at_bounds(&self) -> Option<AtBounds> {
        (self.at_ok && self.n <= WORD).then_some(self.w.at)
    }

    fn vertex(&self) -> bool {
        self.at_ok
    }

    fn duals(&self, slot: usize, cost: &[f64], y: &mut [f64]) -> bool {
        let (m, n) = (self.m, self.n);
        let Some(s) = self.slots.get(slot).filter(|s| s.valid) else {
            return false;
        };
        if !self.at_ok || y.len() != m || cost.len() != n || s.binv.len() < m * m {
            return false;
        }
        // y_i = sum_k c_B[k] (B^-1)_ki; artificial columns cost nothing.
        y.fill(0.0);
        for (k, &jb) in s.basis.iter().enumerate() {
            let c = if jb < n { cost[jb] } else { 0.0 };
            if c != 0.0 {
                for (yi, &b) in y.iter_mut().zip(&s.binv[k * m..(k + 1) * m]) {
                    *yi += c * b;
                }
            }
        }
        true
    }

    fn describe(&self) -> serde_json::Value {
        json!({
            "name": "simplex",
            "method": "dense bounded-variable revised simplex, explicit basis inverse, \
                       per-slot warm start (no-pivot fast path when only b changed, dual \
                       simplex when the basis stays dual feasible, primal otherwise), \
                       dual steepest-edge leaving rows, long-step (bound-flipping) \
                       dual ratio test on wide LPs, \
                       two-phase cold start, Bland's rule after degenerate stalls",
            "long_step_columns": LONG_STEP_COLUMNS,
            "cost_perturbation": PERTURBATION,
            "primal_tol": PRIMAL_TOL,
            "dual_tol": DUAL_TOL,
            "pivot_tol": PIVOT_TOL,
            "check_tol": CHECK_TOL,
            "ambiguous_tol": AMBIGUOUS_TOL,
            "singular_tol": SINGULAR_TOL,
            "refactor_every": REFACTOR_EVERY,
            "degenerate_limit": DEGENERATE_LIMIT,
            "max_slots": MAX_SLOTS,
        })
    }
}
