//! Certification of an optimum in the original data (see the module docs).

use super::core::Core;
use super::kernels::residual_within;
use super::settings::{CHECK_TOL, not_converged};
use super::slots::LANES;
use crate::lp::dense::with_const_m;
use crate::lp::{AtBounds, LpError};

impl Core<'_> {
    /// Certifies the optimum in the original data and writes x (its entries at their
    /// bounds to `w.at`); returns cost^T x.
    /// With rhs = b - N x_N (non-basic x_j exactly at bounds), the residual is
    /// A x - b = sum over structural basic k of A_k x_k - rhs (a basic artificial
    /// shows up as residual). Checked: |A x - b|_inf <= CHECK_TOL (1 + |b|_inf +
    /// max_i sum_j |A_ij x_j|) and each basic x_k within CHECK_TOL (1 + |bound|) of its
    /// bounds. rhs and x_B are used as the simplex left them when still fresh (the dual
    /// simplex updates them pivot by pivot, and `pivot` recomputes them from scratch
    /// every REFACTOR_EVERY updates); otherwise they are recomputed first. On failure
    /// B^-1 is recomputed, x_B with it, and the check repeated once.
    pub(super) fn certify(&mut self, x_out: &mut [f64]) -> Result<f64, LpError> {
        for attempt in 0..2 {
            if !self.rhs_fresh {
                self.compute_xb();
            }
            if self.certified() {
                let n = self.n;
                x_out.copy_from_slice(&self.w.x[..n]);
                let w = &mut *self.w;
                w.at = AtBounds::of(x_out, &w.lo[..n], &w.up[..n]).unwrap_or_default();
                return Ok(self
                    .cost_lp
                    .iter()
                    .zip(x_out.iter())
                    .map(|(c, x)| c * x)
                    .sum());
            }
            if attempt == 0 && !self.refactor() {
                break;
            }
            self.rhs_fresh = false;
        }
        Err(not_converged("solution failed the residual check"))
    }

    pub(super) fn certified(&mut self) -> bool {
        with_const_m!(self.m, certified_m(self))
    }
}

/// `Core::certified` with m a literal (`with_const_m`). For m <= LANES the rows
/// live in fixed-width arrays padded with zeros, so the loops over rows unroll and
/// vectorise; each row adds the same terms in the same order either way.
#[inline(always)]
fn certified_m(m: usize, core: &mut Core<'_>) -> bool {
    if m > LANES {
        return certified_rows(m, core);
    }
    let n = core.n;
    let (s, w) = (&*core.s, &*core.w);
    // res = residual, sc = sum_j |A_ij x_j|, from the non-basic sums of the pass
    // that formed rhs.
    let (mut res, mut sc, mut b) = ([0.0f64; LANES], [0.0f64; LANES], [0.0f64; LANES]);
    for i in 0..m {
        res[i] = -w.rhs[i];
        sc[i] = w.nabs[i];
        b[i] = core.b[i];
    }
    let mut ok = true;
    for &j in &s.basis[..m] {
        let v = w.x[j];
        let (lo, up) = (w.lo[j], w.up[j]);
        ok &= v.is_finite();
        ok &= v >= lo - CHECK_TOL * (1.0 + lo.abs()) && v <= up + CHECK_TOL * (1.0 + up.abs());
        if j < n && v != 0.0 {
            let mut col = [0.0f64; LANES];
            col[..m].copy_from_slice(&core.a[j * m..(j + 1) * m]);
            for i in 0..LANES {
                let t = col[i] * v;
                res[i] += t;
                sc[i] += t.abs();
            }
        }
    }
    ok && residual_within(&res, &b, &sc)
}

/// `certified_m` for models with more than LANES dofs, on the work arrays.
fn certified_rows(m: usize, core: &mut Core<'_>) -> bool {
    let n = core.n;
    let (s, w) = (&*core.s, &mut *core.w);
    // col (scratch) = residual, y (scratch) = sum_j |A_ij x_j|.
    for i in 0..m {
        w.col[i] = -w.rhs[i];
        w.y[i] = w.nabs[i];
    }
    let mut ok = true;
    for k in 0..m {
        let j = s.basis[k];
        let v = w.x[j];
        ok &= v.is_finite();
        let (lo, up) = (w.lo[j], w.up[j]);
        ok &= v >= lo - CHECK_TOL * (1.0 + lo.abs()) && v <= up + CHECK_TOL * (1.0 + up.abs());
        if j < n && v != 0.0 {
            let col = &core.a[j * m..(j + 1) * m];
            for ((r, sc), aij) in w.col.iter_mut().zip(w.y.iter_mut()).zip(col) {
                let t = aij * v;
                *r += t;
                *sc += t.abs();
            }
        }
    }
    ok && residual_within(&w.col[..m], &core.b[..m], &w.y[..m])
}
