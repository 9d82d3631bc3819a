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
use super::core::{Core, End};
use super::settings::LONG_STEP_COLUMNS;
use super::work::{Breakpoint, Work};
use crate::lp::LpError;

/// Below this many candidates in the active range the selection sorts them.
const SORT_BELOW: usize = 24;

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
    /// variable violates its bound by `delta` > 0. Leaves the eligible columns in
    /// `cand`, those to flip first.
    pub(super) fn long_step_ratio(
        &mut self,
        nt: usize,
        below: bool,
        dtol: f64,
        delta: f64,
    ) -> LongStep {
        let s_dir = if below { -1.0 } else { 1.0 };
        self.cand.clear();
        for j in 0..nt {
            let (a, t, f) = (self.alpha_row[j], self.toward[j], self.free[j]);
            let (k1, k2) = (t * s_dir * a, f * a.abs());
            let key = if k1 > k2 { k1 } else { k2 };
            if key > super::settings::PIVOT_TOL {
                let num = (t * self.d[j]).max(0.0);
                let range = if f > 0.0 {
                    f64::INFINITY
                } else {
                    self.up[j] - self.lo[j]
                };
                self.cand.push(Breakpoint {
                    t: num / key,
                    weight: key * range,
                    num,
                    key,
                    j,
                });
            }
        }
        let (flips, left) = select_breakpoint(&mut self.cand, delta);
        if flips == self.cand.len() {
            return LongStep::Infeasible { left };
        }
        // Harris among the breakpoints not flipped: the largest key whose breakpoint
        // is within the tolerance-relaxed bound tmax = min (num + dtol) / key.
        let rest = &self.cand[flips..];
        let tmax = rest
            .iter()
            .map(|c| (c.num + dtol) / c.key)
            .fold(f64::INFINITY, f64::min);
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
            self.primal()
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

/// Reorders `cand` so that its first `f` entries are the breakpoints a long step
/// passes (all with t no larger than any other entry's, and delta minus their
/// weights > 0) and entry f, if any, is the breakpoint where the slope would turn
/// non-positive; returns (f, delta minus the passed weights). Expected O(len):
/// quickselect on t with the weights summed per side.
fn select_breakpoint(cand: &mut [Breakpoint], mut slope: f64) -> (usize, f64) {
    let (mut lo, mut hi) = (0, cand.len());
    while hi - lo > SORT_BELOW {
        let mid = lo + (hi - lo) / 2;
        let (a, b, c) = (cand[lo].t, cand[mid].t, cand[hi - 1].t);
        let pivot = a.max(b.min(c)).min(b.max(c));
        // Three-way partition of [lo, hi): t < pivot, t == pivot, t > pivot.
        let (mut lt, mut i, mut gt) = (lo, lo, hi);
        while i < gt {
            if cand[i].t < pivot {
                cand.swap(lt, i);
                lt += 1;
                i += 1;
            } else if cand[i].t > pivot {
                gt -= 1;
                cand.swap(i, gt);
            } else {
                i += 1;
            }
        }
        let below: f64 = cand[lo..lt].iter().map(|c| c.weight).sum();
        if slope - below <= 0.0 {
            hi = lt;
            continue;
        }
        let equal: f64 = cand[lt..gt].iter().map(|c| c.weight).sum();
        if slope - below - equal <= 0.0 {
            // The breakpoint is among the ties at `pivot`: pass those below.
            slope -= below;
            lo = lt;
            hi = gt;
            break;
        }
        slope -= below + equal;
        lo = gt;
    }
    cand[lo..hi].sort_unstable_by(|x, y| x.t.total_cmp(&y.t));
    while lo < hi && slope - cand[lo].weight > 0.0 {
        slope -= cand[lo].weight;
        lo += 1;
    }
    if lo == hi && hi < cand.len() {
        // Only after the tie case: every tie passed (round-off in the sums).
        let rest = &mut cand[hi..];
        let k = (0..rest.len())
            .min_by(|&x, &y| rest[x].t.total_cmp(&rest[y].t))
            .unwrap_or(0);
        rest.swap(0, k);
    }
    (lo, slope)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The selection against a sort of all breakpoints, on random instances with
    /// ties (t from a few values) and infinite weights.
    #[test]
    fn selection_matches_a_full_sort() {
        let mut state = 12345u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for trial in 0..2000 {
            let len = 1 + (next() * 300.0) as usize;
            let ties = trial % 3 == 0;
            let mut cand: Vec<Breakpoint> = (0..len)
                .map(|j| Breakpoint {
                    t: if ties { (next() * 5.0).floor() } else { next() },
                    weight: if next() < 0.02 { f64::INFINITY } else { next() },
                    num: 0.0,
                    key: 1.0,
                    j,
                })
                .collect();
            let slope = next() * len as f64 * 0.6;
            let mut sorted = cand.clone();
            sorted.sort_by(|x, y| x.t.total_cmp(&y.t));
            let (f, left) = select_breakpoint(&mut cand, slope);
            // The passed prefix: t no larger than the rest, weights within slope.
            let passed: f64 = cand[..f].iter().map(|c| c.weight).sum();
            assert!(
                (slope - passed - left).abs() <= 1e-9 * (1.0 + slope),
                "trial {trial}"
            );
            assert!(left > 0.0 || f == 0 && left == slope, "trial {trial}");
            let tmax = cand[..f]
                .iter()
                .map(|c| c.t)
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(cand[f..].iter().all(|c| c.t >= tmax), "trial {trial}");
            if f < len {
                assert!(left - cand[f].weight <= 0.0, "trial {trial}");
                assert!(cand[f..].iter().all(|c| c.t >= cand[f].t), "trial {trial}");
                // The sorted walk passes as many breakpoints' worth of t.
                let mut s = slope;
                let mut k = 0;
                while k < len && s - sorted[k].weight > 0.0 {
                    s -= sorted[k].weight;
                    k += 1;
                }
                assert_eq!(sorted[k].t, cand[f].t, "trial {trial}");
            } else {
                assert!(passed < slope, "trial {trial}");
            }
        }
    }
}
