//! The long-step (bound-flipping) dual ratio test, after Fourer (1994) and
//! Kostina (2002): in a dual simplex iteration with leaving row r, the dual step may
//! pass breakpoints t_q = toward_q d_q / |alpha_rq| of boxed columns, flipping each
//! passed column to its other bound, as long as the leaving variable stays on the
//! wrong side of its bound. The slope of the dual objective along the step starts
//! at the leaving variable's violation delta and drops by |alpha_rq| (u_q - l_q) at
//! each breakpoint passed; the column whose breakpoint makes it non-positive enters.
//!
//! One iteration thus does the work that the textbook ratio test spreads over many
//! (each flip there is a pivot in and, later, out), so a cold start from the
//! all-at-bound basis of a bound LP needs about m iterations whatever n is.
//! Finding the breakpoint is a weighted selection, expected O(k) in the k
//! eligible columns (no sort of all of them); the entering column is then chosen
//! Harris-style among the breakpoints within tolerance of it, the largest
//! |alpha_rq| first.

use super::bound_state::BoundState::{AtLower, AtUpper};
use super::breakpoints::{Breakpoint, HISTOGRAM_COLUMNS, Histogram, select_breakpoint};
use super::core::{Core, End};
use super::settings::LONG_STEP_COLUMNS;
use super::work::Work;
use crate::lp::LpError;

/// The outcome of the long-step ratio test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum LongStep {
    /// q enters with dual step `step`; `w.cand[..flips]` are the columns to flip.
    Enter { q: usize, step: f64, flips: usize },
    /// Every eligible column flips and the leaving variable still violates its
    /// bound by `left` (in its own units): the LP is infeasible.
    Infeasible { left: f64 },
}

impl Work {
    /// The long-step ratio test for the leaving row in `alpha_row` (see
    /// `dual_ratio` for `below`, the eligibility rule and the keys), whose basic
    /// variable violates its bound by `delta` > 0. Leaves the columns it kept
    /// first in `cand` (which stays at least nt long), those to flip first.
    pub(super) fn long_step_ratio(
        &mut self,
        nt: usize,
        below: bool,
        dtol: f64,
        delta: f64,
    ) -> LongStep {
        let s_dir = if below { -1.0 } else { 1.0 };
        let (alpha, toward, free) = (&self.alpha_row[..nt], &self.toward[..nt], &self.free[..nt]);
        let (d, lo, up) = (&self.d[..nt], &self.lo[..nt], &self.up[..nt]);
        // Branch-free compaction (eligibility is data, and mispredicts): every
        // column is written at `len`, which only the kept advance. A column whose
        // weight alone exceeds delta ends the step at or before its breakpoint, so
        // the smallest such t, `cap`, bounds every breakpoint that can matter:
        // columns past the running cap are not kept (the passed set and the
        // entering column are unchanged; Harris' bound is capped at `cap` below).
        // On wide rows the kept weights are binned by t as they are written
        // (`Histogram`).
        let binned = nt >= HISTOGRAM_COLUMNS;
        let cand = &mut self.cand;
        if cand.len() < nt {
            cand.resize(nt, Breakpoint::default());
        }
        let mut bins = binned.then(|| self.hist.cleared());
        let (mut len, mut cap) = (0, f64::INFINITY);
        for (j, (((&a, &t), &f), ((&dj, &l), &u))) in alpha
            .iter()
            .zip(toward)
            .zip(free)
            .zip(d.iter().zip(lo).zip(up))
            .enumerate()
        {
            let (k1, k2) = (t * s_dir * a, f * a.abs());
            let key = if k1 > k2 { k1 } else { k2 };
            let eligible = key > super::settings::PIVOT_TOL;
            let num = (t * dj).max(0.0);
            let range = if f > 0.0 { f64::INFINITY } else { u - l };
            let (bp, weight) = (num / key, key * range);
            let heavy = eligible & (weight >= delta);
            cap = if heavy & (bp < cap) { bp } else { cap };
            let keep = eligible & (bp <= cap);
            let c = Breakpoint {
                t: bp,
                weight: if keep { weight } else { 0.0 },
                num,
                key,
                j,
            };
            if let Some(bins) = bins.as_deref_mut() {
                // Four partial sums per bin: runs of one bin do not chain.
                bins[Histogram::bin(c.t)][j % 4] += c.weight;
            }
            cand[len] = c;
            len += usize::from(keep);
        }
        let kept = &mut self.cand[..len];
        let (flips, left) = if binned {
            self.hist.select(kept, delta)
        } else {
            select_breakpoint(kept, delta)
        };
        if flips == len {
            return LongStep::Infeasible { left };
        }
        // Harris among the breakpoints not flipped: the largest key whose breakpoint
        // is within the tolerance-relaxed bound tmax = min (num + dtol) / key, and
        // within `cap` (the columns not kept lie past it).
        let rest = &self.cand[flips..len];
        let tmax = rest
            .iter()
            .map(|c| (c.num + dtol) / c.key)
            .fold(cap, f64::min);
        let mut best = rest[0];
        for c in rest {
            if c.num <= tmax * c.key && (c.key > best.key || (c.key == best.key && c.j < best.j)) {
                best = *c;
            }
        }
        LongStep::Enter {
            q: best.j,
            step: best.t,
            flips,
        }
    }
}

/// The cost perturbation on wide LPs, relative to 1 + |c_j| (times 1 to 2).
pub const PERTURBATION: f64 = 1e-7;

impl Core<'_> {
    /// The dual simplex from a dual feasible basis. On wide LPs (n >=
    /// `LONG_STEP_COLUMNS`) the costs are perturbed first: a bound LP's costs are
    /// one unit vector, so all other reduced costs are 0, every breakpoint ties at
    /// t = 0 and the dual steps are all degenerate (the flips then undo each
    /// other from row to row). Each non-basic boxed c_j moves by
    /// PERTURBATION (1 + |c_j|) (1 + u_j), u_j in [0, 1) hashed from j, towards
    /// dual feasibility (up at a lower bound, down at an upper), so d stays dual
    /// feasible and the breakpoints are distinct. At the end the LP's costs are
    /// restored and, if the optimal basis is then dual infeasible, the primal
    /// simplex finishes from it (primal feasible, usually in a few pivots).
    pub(super) fn dual(&mut self) -> Result<End, LpError> {
        let (m, n) = (self.m, self.n);
        if n < LONG_STEP_COLUMNS {
            return self.dual_iterations();
        }
        {
            let (s, w) = (&*self.s, &mut *self.w);
            for j in 0..n {
                let dir = match s.status[j] {
                    AtLower => 1.0,
                    AtUpper => -1.0,
                    _ => continue,
                };
                if w.lo[j] == w.up[j] {
                    continue;
                }
                let u = (j as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 11;
                let u = u as f64 / (1u64 << 53) as f64;
                let e = dir * PERTURBATION * (1.0 + w.cost[j].abs()) * (1.0 + u);
                w.cost[j] += e;
                w.d[j] += e;
            }
        }
        let end = self.dual_iterations();
        self.w.cost[..n].copy_from_slice(self.cost_lp);
        let end = end?;
        if end != End::Optimal {
            return Ok(end);
        }
        self.compute_duals();
        if (0..n + m).any(|j| self.dual_infeasible_at(j)) {
            let before = self.pivots;
            let end = self.primal();
            self.cleanup_pivots += self.pivots - before;
            end
        } else {
            Ok(End::Optimal)
        }
    }

    /// Flips the columns `w.cand[..flips]` (structural, boxed, non-basic) to their
    /// other bounds and moves x_B with them: with dx = sum_j A_j (x_j' - x_j),
    /// x_B -= B^-1 dx; while the products are fresh, nx, nabs, xn and
    /// rhs = b - N x_N follow too (O(m) per flip, O(m^2) in all).
    pub(super) fn flip_bounds(&mut self, flips: usize) {
        let (m, n, fresh) = (self.m, self.n, self.rhs_fresh);
        let (s, w) = (&mut *self.s, &mut *self.w);
        w.dx.fill(0.0);
        for c in &w.cand[..flips] {
            let j = c.j;
            debug_assert!(j < n, "artificials never flip (fixed or unbounded)");
            let (old, new, st) = match s.status[j] {
                AtLower => (w.lo[j], w.up[j], AtUpper),
                _ => (w.up[j], w.lo[j], AtLower),
            };
            s.status[j] = st;
            w.toward[j] = st.toward();
            w.x[j] = new;
            let col = &self.a[j * m..(j + 1) * m];
            let delta = new - old;
            for (dx, aij) in w.dx.iter_mut().zip(col) {
                *dx += aij * delta;
            }
            if fresh {
                w.xn[j] = new;
                let grow = new.abs() - old.abs();
                for (nabs, aij) in w.nabs.iter_mut().zip(col) {
                    *nabs = (*nabs + aij.abs() * grow).max(0.0);
                }
            }
        }
        if fresh {
            for i in 0..m {
                w.nx[i] += w.dx[i];
                w.rhs[i] -= w.dx[i];
            }
        }
        for i in 0..m {
            let row = &s.binv[i * m..(i + 1) * m];
            let v: f64 = row.iter().zip(&w.dx).map(|(p, d)| p * d).sum();
            w.x[s.basis[i]] -= v;
        }
    }
}
