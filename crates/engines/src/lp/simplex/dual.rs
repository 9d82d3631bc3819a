//! The dual simplex: leaving row by dual steepest edge, Harris two-pass ratio test on
//! the reduced costs (the long-step test on wide LPs), and the move to dual
//! feasibility it starts from.

use super::bound_state::BoundState::{AtLower, AtUpper, AtZero, Basic};
use super::core::{Core, End, NONE};
use super::long_step::LongStep;
use super::settings::{
    AMBIGUOUS_TOL, DEGENERATE_LIMIT, LONG_STEP_COLUMNS, PIVOT_TOL, not_converged, ptol,
};
use super::work::Work;
use crate::lp::LpError;
use crate::lp::avx2::{self, Kernel};

/// Lanes of the dual ratio test's reductions.
pub(super) const RATIO_LANES: usize = 4;

impl Work {
    /// Dual simplex ratio test (Harris, two passes) for the leaving row whose
    /// `alpha_row` holds row r of B^-1 [A I], its basic variable `below` its lower bound
    /// (else above its upper). Eligible q: key_q = max(toward_q s alpha_q, free_q
    /// |alpha_q|) > PIVOT_TOL, with s = -1 below and +1 above (the sign that moves x_p
    /// towards its bound; key_q is then |alpha_q|), and num_q = toward_q d_q. Pass 1:
    /// tmax = min (num_q + dtol) / key_q; pass 2: among eligible q with num_q / key_q
    /// <= tmax the largest key_q, ties to the smallest q (Bland: the smallest such q).
    /// The reductions run in RATIO_LANES independent lanes, so
    /// they vectorise (AVX2 when the CPU has it); their combination is fixed, so
    /// the choice is deterministic.
    pub(super) fn dual_ratio(&self, nt: usize, below: bool, dtol: f64, bland: bool) -> DualRatio {
        struct Ratio<'a>(&'a Work, usize, bool, f64, bool);
        impl Kernel for Ratio<'_> {
            type Out = DualRatio;
            #[inline(always)]
            fn run(self) -> DualRatio {
                self.0.dual_ratio_lanes(self.1, self.2, self.3, self.4)
            }
        }
        avx2::run(Ratio(self, nt, below, dtol, bland))
    }

    /// `dual_ratio`'s body.
    // Fixed-width index loops over lanes are the clearest form here.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    pub(super) fn dual_ratio_lanes(
        &self,
        nt: usize,
        below: bool,
        dtol: f64,
        bland: bool,
    ) -> DualRatio {
        const L: usize = RATIO_LANES;
        let s_dir = if below { -1.0 } else { 1.0 };
        let (alpha, d) = (&self.alpha_row[..nt], &self.d[..nt]);
        let (toward, free) = (&self.toward[..nt], &self.free[..nt]);
        // (eligible, num, key) of one column; plain compares (no f64::max) so the
        // lanes compile to packed instructions. NaN in alpha is never eligible.
        #[inline(always)]
        fn key(a: f64, d: f64, t: f64, f: f64, s_dir: f64) -> (bool, f64, f64) {
            let (k1, k2) = (t * s_dir * a, f * a.abs());
            let k = if k1 > k2 { k1 } else { k2 };
            (k > PIVOT_TOL, t * d, k)
        }
        let full = nt / L * L;
        let lanes = || {
            alpha[..full]
                .chunks_exact(L)
                .zip(d[..full].chunks_exact(L))
                .zip(
                    toward[..full]
                        .chunks_exact(L)
                        .zip(free[..full].chunks_exact(L)),
                )
        };
        // Pass 1: per lane the smallest (num + dtol) / key, kept as a fraction.
        let (mut tn, mut td) = ([f64::INFINITY; L], [1.0f64; L]);
        let mut p1 = |l: usize, (ok, num, k): (bool, f64, f64)| {
            let relaxed = num + dtol;
            let better = ok & (relaxed * td[l] < tn[l] * k);
            tn[l] = if better { relaxed } else { tn[l] };
            td[l] = if better { k } else { td[l] };
        };
        for ((a, dj), (t, f)) in lanes() {
            for l in 0..L {
                p1(l, key(a[l], dj[l], t[l], f[l], s_dir));
            }
        }
        for j in full..nt {
            p1(j - full, key(alpha[j], d[j], toward[j], free[j], s_dir));
        }
        let (mut t_num, mut t_den) = (f64::INFINITY, 1.0);
        for l in 0..L {
            if tn[l] * t_den < t_num * td[l] {
                (t_num, t_den) = (tn[l], td[l]);
            }
        }
        if !t_num.is_finite() {
            return DualRatio::NoneEligible;
        }
        // Reduced costs that drifted past -dtol would make tmax negative.
        let tmax = (t_num / t_den).max(0.0);
        // Pass 2: per lane the largest key (Bland: the first) within tmax.
        let (mut bk, mut bq) = ([0.0f64; L], [usize::MAX; L]);
        let mut p2 = |l: usize, j: usize, (ok, num, k): (bool, f64, f64)| {
            let num = if num > 0.0 { num } else { 0.0 };
            let within = ok & (num <= tmax * k);
            let take = within
                & if bland {
                    bq[l] == usize::MAX
                } else {
                    k > bk[l]
                };
            bk[l] = if take { k } else { bk[l] };
            bq[l] = if take { j } else { bq[l] };
        };
        for (c, ((a, dj), (t, f))) in lanes().enumerate() {
            for l in 0..L {
                p2(l, c * L + l, key(a[l], dj[l], t[l], f[l], s_dir));
            }
        }
        for j in full..nt {
            p2(j - full, j, key(alpha[j], d[j], toward[j], free[j], s_dir));
        }
        let (mut q, mut piv) = (usize::MAX, 0.0);
        for l in 0..L {
            let take = if bland {
                bq[l] < q
            } else {
                bk[l] > piv || (bk[l] == piv && bq[l] < q)
            };
            if bq[l] != usize::MAX && take {
                (q, piv) = (bq[l], bk[l]);
            }
        }
        if q == usize::MAX {
            return DualRatio::NoPivot;
        }
        let (_, num, _) = key(alpha[q], d[q], toward[q], free[q], s_dir);
        DualRatio::Enter {
            q,
            step: num.max(0.0) / piv,
        }
    }
}

/// What the dual ratio test found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum DualRatio {
    /// q enters; the dual step is `step`.
    Enter { q: usize, step: f64 },
    /// No column can enter: the LP is infeasible.
    NoneEligible,
    /// Pass 2 found nothing within pass 1's bound (only through round-off).
    NoPivot,
}

impl Core<'_> {
    /// Amount by which basic variable j violates a bound (> 0), and whether it is below.
    #[inline]
    pub(super) fn violation(&self, j: usize) -> (f64, bool) {
        let (v, lo, up) = (self.w.x[j], self.w.lo[j], self.w.up[j]);
        if v < lo - ptol(lo) {
            (lo - v, true)
        } else if v > up + ptol(up) {
            (v - up, false)
        } else {
            (0.0, false)
        }
    }

    /// Whether non-basic, movable x_j's reduced cost has the wrong sign for its
    /// bound (toward_j d_j < -dtol at a bound, |d_j| > dtol at zero). Without
    /// branches: which bound a column is at is data, and mispredicts.
    #[inline]
    pub(super) fn dual_infeasible_at(&self, j: usize) -> bool {
        let (s, w) = (&*self.s, &*self.w);
        let (d, st) = (w.d[j], s.status[j]);
        let at_bound = (st == AtLower) | (st == AtUpper);
        let wrong =
            (at_bound & (st.toward() * d < -self.dtol)) | ((st == AtZero) & (d.abs() > self.dtol));
        wrong & (w.lo[j] != w.up[j])
    }

    /// Moves dual-infeasible non-basic variables to the bound their reduced cost
    /// prefers, where that bound is infinite first giving it the bound its rows
    /// imply (`implied_bound`, e.g. the force multiplier c of a max-force LP);
    /// false if some variable has no such bound.
    pub(super) fn make_dual_feasible(&mut self) -> bool {
        let mut all = true;
        for j in 0..self.n + self.m {
            if !self.dual_infeasible_at(j) {
                continue;
            }
            let (d, lo, up) = (self.w.d[j], self.w.lo[j], self.w.up[j]);
            let want = if d > 0.0 { AtLower } else { AtUpper };
            let mut exists = if want == AtLower {
                lo.is_finite()
            } else {
                up.is_finite()
            };
            if !exists && let Some(v) = self.implied_bound(j, want == AtUpper) {
                if want == AtLower {
                    self.w.lo[j] = v;
                } else {
                    self.w.up[j] = v;
                }
                exists = true;
            }
            if exists {
                self.s.status[j] = want;
            } else {
                all = false;
            }
        }
        all
    }

    /// A finite bound on structural x_k (its upper if `upper`, else its lower)
    /// implied by one row and the other variables' finite bounds:
    /// A_ik x_k = b_i - sum_{j != k} A_ij x_j, whose right side lies in
    /// [b_i - smax, b_i - smin] with smin, smax the sum's extremes over the box;
    /// the tightest over the rows, widened by 1e-9 of the row's scale for
    /// round-off. The bound is redundant (every feasible x satisfies it), so the
    /// LP and its optimum are unchanged; it only gives the dual simplex a
    /// dual-feasible place for x_k. None if no row bounds x_k.
    pub(super) fn implied_bound(&self, k: usize, upper: bool) -> Option<f64> {
        let (m, n, w) = (self.m, self.n, &*self.w);
        if k >= n {
            return None;
        }
        let mut best: Option<f64> = None;
        for i in 0..m {
            let aik = self.a[k * m + i];
            if aik == 0.0 || !aik.is_finite() {
                continue;
            }
            let row = &self.at[i * n..(i + 1) * n];
            let (mut smin, mut smax, mut scale) = (0.0f64, 0.0f64, self.b[i].abs());
            for (j, &aij) in row.iter().enumerate() {
                if j == k || aij == 0.0 {
                    continue;
                }
                let (lo, up) = (w.lo[j], w.up[j]);
                let (at_min, at_max) = if aij > 0.0 { (lo, up) } else { (up, lo) };
                smin += aij * at_min;
                smax += aij * at_max;
                scale += aij.abs() * lo.abs().max(up.abs());
            }
            if !smin.is_finite() || !smax.is_finite() {
                continue;
            }
            let (r_lo, r_hi) = (self.b[i] - smax, self.b[i] - smin);
            let (x_lo, x_hi) = if aik > 0.0 {
                (r_lo / aik, r_hi / aik)
            } else {
                (r_hi / aik, r_lo / aik)
            };
            let slack = 1e-9 * (1.0 + scale / aik.abs());
            let v = if upper { x_hi + slack } else { x_lo - slack };
            if !v.is_finite() {
                continue;
            }
            best = Some(match best {
                Some(b) if upper => b.min(v),
                Some(b) => b.max(v),
                None => v,
            });
        }
        best
    }

    /// Dual simplex iterations from a dual feasible basis (steepest-edge row
    /// leaves; Harris or long-step ratio test on the reduced costs); see `dual`.
    pub(super) fn dual_iterations(&mut self) -> Result<End, LpError> {
        let (m, n) = (self.m, self.n);
        let nt = n + m;
        let mut degenerate = 0usize;
        let mut bland = false;
        let mut retries = 0;
        {
            // One pass, slices of one length (no bounds checks, no branches).
            let w = &mut *self.w;
            let keys = w.toward[..nt].iter_mut().zip(&mut w.free[..nt]);
            let columns = self.s.status[..nt].iter().zip(&w.lo[..nt]).zip(&w.up[..nt]);
            for ((toward, free), ((&st, lo), up)) in keys.zip(columns) {
                let movable = lo != up && st != Basic;
                *toward = if movable { st.toward() } else { 0.0 };
                *free = if movable && st == AtZero { 1.0 } else { 0.0 };
            }
        }
        loop {
            self.tick()?;
            // Pricing: leaving row r, by dual steepest edge: the largest
            // viol_i^2 / ||e_i^T B^-1||^2 (the weights exact, O(m^2)).
            let (mut r, mut best) = (NONE, 0.0);
            for i in 0..m {
                let jb = self.s.basis[i];
                let (viol, _) = self.violation(jb);
                if viol > 0.0 {
                    let row = &self.s.binv[i * m..(i + 1) * m];
                    let weight: f64 = row.iter().map(|v| v * v).sum();
                    let score = viol * viol / weight.max(f64::MIN_POSITIVE);
                    let better = if bland {
                        r == NONE || jb < self.s.basis[r]
                    } else {
                        score > best
                    };
                    if better {
                        r = i;
                        best = score;
                    }
                }
            }
            if r == NONE {
                return Ok(End::Optimal);
            }
            let jp = self.s.basis[r];
            let (viol, below) = self.violation(jp);
            // Row r of B^-1 N.
            {
                let (s, w) = (&*self.s, &mut *self.w);
                let rho = &s.binv[r * m..(r + 1) * m];
                Self::row_combination(self.at, n, rho, &mut w.alpha_row);
                for (k, (r, sign)) in rho.iter().zip(&s.art_sign).enumerate() {
                    w.alpha_row[n + k] = r * sign;
                }
            }
            // The long step for wide LPs (Bland's rule keeps the textbook test).
            let long = !bland && n >= LONG_STEP_COLUMNS;
            let ratio = if long {
                match self.w.long_step_ratio(nt, below, self.dtol, viol) {
                    LongStep::Enter { q, step, flips } => Ok((q, step, flips)),
                    LongStep::Infeasible { left } => Err(left),
                }
            } else {
                match self.w.dual_ratio(nt, below, self.dtol, bland) {
                    DualRatio::Enter { q, step } => Ok((q, step, 0)),
                    DualRatio::NoneEligible => Err(viol),
                    DualRatio::NoPivot => {
                        return Err(not_converged("dual ratio test found no pivot"));
                    }
                }
            };
            let (q, theta, flips) = match ratio {
                Ok(found) => found,
                Err(left) => {
                    let bound = if below { self.w.lo[jp] } else { self.w.up[jp] };
                    if left <= AMBIGUOUS_TOL * (1.0 + bound.abs()) {
                        return Err(not_converged("infeasibility within a hair of feasibility"));
                    }
                    return Ok(End::Infeasible);
                }
            };
            let alpha_q = self.w.alpha_row[q];
            self.ftran(q);
            let c_r = self.w.col[r];
            if (c_r - alpha_q).abs() > 1e-7 * (1.0 + c_r.abs()) || c_r.abs() <= PIVOT_TOL {
                retries += 1;
                if retries > 3 || !self.refactor() {
                    return Err(not_converged("unstable pivot in the dual simplex"));
                }
                self.compute_xb();
                self.compute_duals();
                continue;
            }
            if flips > 0 {
                self.flip_bounds(flips);
            }
            {
                let (s, w) = (&mut *self.s, &mut *self.w);
                let target = if below { w.lo[jp] } else { w.up[jp] };
                let t = (w.x[jp] - target) / c_r;
                for i in 0..m {
                    w.x[s.basis[i]] -= w.col[i] * t;
                }
                w.x[q] += t;
                w.x[jp] = target;
                s.status[jp] = if below || w.lo[jp] == w.up[jp] {
                    AtLower
                } else {
                    AtUpper
                };
                w.toward[jp] = if w.lo[jp] == w.up[jp] {
                    0.0
                } else {
                    s.status[jp].toward()
                };
                (w.toward[q], w.free[q]) = (0.0, 0.0);
            }
            let (d_q, fresh) = (self.w.d[q], self.rhs_fresh);
            self.pivot(r, q)?;
            if fresh && !self.rhs_fresh {
                self.exchange_products(q, jp);
            }
            if self.s.updates == 0 {
                // Just refactored: recompute the duals from scratch too.
                self.compute_duals();
            } else {
                // d_j -= (d_q / alpha_rq) alpha_rj; the leaving variable gets -d_q / alpha_rq.
                let ratio = d_q / alpha_q;
                // Branch-free over all columns (alpha_rj is ~0 on the rest of the
                // basis), then the new basis' entries set to exactly 0.
                let (s, w) = (&*self.s, &mut *self.w);
                for (d, a) in w.d[..nt].iter_mut().zip(&w.alpha_row[..nt]) {
                    *d -= ratio * a;
                }
                for &j in &s.basis {
                    w.d[j] = 0.0;
                }
                w.d[jp] = -ratio;
            }
            if theta <= 1e-14 {
                degenerate += 1;
                if degenerate > DEGENERATE_LIMIT {
                    bland = true;
                }
            } else {
                degenerate = 0;
            }
        }
    }
}
