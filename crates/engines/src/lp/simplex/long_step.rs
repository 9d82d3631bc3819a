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
use super::breakpoints::{Breakpoint, HISTOGRAM_ABOVE, Histogram, select_breakpoint};
use super::core::{Core, End};
use super::settings::LONG_STEP_COLUMNS;
use super::settings::PIVOT_TOL;
use super::work::Work;
use crate::lp::LpError;
use crate::lp::avx2::{self, Kernel};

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
        // A column whose weight alone exceeds delta ends the step at or before
        // its breakpoint, so the smallest such t, `cap`, bounds every breakpoint
        // that can matter: eligible columns past it are not kept (the passed set
        // and the entering column are those of all eligible columns; Harris'
        // bound is capped at `cap` below). Three passes: the breakpoints of all
        // columns and the cap (`Breakpoints`: a map and a minimum, so they
        // vectorise), the kept columns' indices (branch-free: eligibility is
        // data, and mispredicts), the kept columns' candidates.
        self.bp.resize(nt, 0.0);
        self.heavy.resize(nt, 0.0);
        self.kept.resize(nt, 0);
        if self.cand.len() < nt {
            self.cand.resize(nt, Breakpoint::default());
        }
        let cap = avx2::run(Breakpoints {
            alpha: &self.alpha_row[..nt],
            toward: &self.toward[..nt],
            free: &self.free[..nt],
            d: &self.d[..nt],
            lo: &self.lo[..nt],
            up: &self.up[..nt],
            s_dir,
            delta,
            t: &mut self.bp[..nt],
            heavy: &mut self.heavy[..nt],
        });
        let mut len = 0;
        for (j, &t) in self.bp.iter().enumerate() {
            self.kept[len] = j;
            len += usize::from(t <= cap);
        }
        for (c, &j) in self.cand.iter_mut().zip(&self.kept[..len]) {
            let (key, num, range) = column_keys(
                self.alpha_row[j],
                self.toward[j],
                self.free[j],
                self.d[j],
                self.lo[j],
                self.up[j],
                s_dir,
            );
            *c = Breakpoint {
                t: self.bp[j],
                weight: key * range,
                num,
                key,
                j,
            };
        }
        // Many kept candidates: their weights binned by t (`Histogram`), so only
        // the crossing bin's are selected among.
        let kept = &mut self.cand[..len];
        let (flips, left) = if len > HISTOGRAM_ABOVE {
            let bins = self.hist.cleared();
            for c in kept.iter() {
                // Four partial sums per bin: runs of one bin do not chain.
                bins[Histogram::bin(c.t)][c.j % 4] += c.weight;
            }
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

/// Column j's ratio-test key (eligible when > `PIVOT_TOL`), numerator and
/// range (see `Work::dual_ratio`): key = max(toward_j s_dir alpha_rj,
/// free_j |alpha_rj|), num = max(toward_j d_j, 0), range = u_j - l_j (+inf for a
/// free column).
#[inline(always)]
fn column_keys(a: f64, t: f64, f: f64, dj: f64, l: f64, u: f64, s_dir: f64) -> (f64, f64, f64) {
    let (k1, k2) = (t * s_dir * a, f * a.abs());
    let key = if k1 > k2 { k1 } else { k2 };
    let num = (t * dj).max(0.0);
    let range = if f > 0.0 { f64::INFINITY } else { u - l };
    (key, num, range)
}

/// The long-step ratio test's first pass, a map over the columns and a minimum
/// (so both vectorise, `avx2::run`): each column's breakpoint num / key into
/// `t` (NaN where not eligible) and into `heavy` where its weight key (u - l)
/// alone is at least `delta` (+inf elsewhere); returns the cap, the smallest
/// of `heavy` (in four lanes: a minimum is exact, so their order does not
/// matter).
struct Breakpoints<'a> {
    alpha: &'a [f64],
    toward: &'a [f64],
    free: &'a [f64],
    d: &'a [f64],
    lo: &'a [f64],
    up: &'a [f64],
    s_dir: f64,
    delta: f64,
    t: &'a mut [f64],
    heavy: &'a mut [f64],
}

impl Kernel for Breakpoints<'_> {
    type Out = f64;

    #[inline(always)]
    fn run(self) -> f64 {
        let n = self.t.len();
        let (alpha, toward, free) = (&self.alpha[..n], &self.toward[..n], &self.free[..n]);
        let (d, lo, up, heavy) = (
            &self.d[..n],
            &self.lo[..n],
            &self.up[..n],
            &mut self.heavy[..n],
        );
        for j in 0..n {
            let (key, num, range) =
                column_keys(alpha[j], toward[j], free[j], d[j], lo[j], up[j], self.s_dir);
            let eligible = key > PIVOT_TOL;
            let t = num / key;
            let weighty = eligible & (key * range >= self.delta);
            self.t[j] = if eligible { t } else { f64::NAN };
            heavy[j] = if weighty { t } else { f64::INFINITY };
        }
        let mut caps = [f64::INFINITY; 4];
        let mut rows = heavy.chunks_exact(4);
        for row in &mut rows {
            for (c, &h) in caps.iter_mut().zip(row) {
                *c = if h < *c { h } else { *c };
            }
        }
        for (c, &h) in caps.iter_mut().zip(rows.remainder()) {
            *c = if h < *c { h } else { *c };
        }
        caps.iter()
            .fold(f64::INFINITY, |a, &c| if c < a { c } else { a })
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
