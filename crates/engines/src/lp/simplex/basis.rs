//! Basis changes: B^-1 from scratch (Gauss-Jordan), FTRAN, eta updates for a pivot
//! or changed columns, and the products kept across a pivot.

use super::bound_state::BoundState::Basic;
use super::core::Core;
use super::kernels::eta_update;
use super::settings::{REFACTOR_EVERY, SINGULAR_TOL, not_converged};
use crate::lp::LpError;
use crate::lp::dense::{mat_vec, with_const_m};

impl Core<'_> {
    /// B^-1 from scratch (Gauss-Jordan, partial pivoting); false if B is singular.
    pub(super) fn refactor(&mut self) -> bool {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&mut *self.s, &mut *self.w);
        let bmat = &mut w.bmat;
        for k in 0..m {
            let j = s.basis[k];
            for i in 0..m {
                bmat[i * m + k] = if j < n {
                    self.a[j * m + i]
                } else if i == j - n {
                    s.art_sign[i]
                } else {
                    0.0
                };
            }
        }
        if !crate::lp::dense::invert(m, bmat, &mut s.binv, SINGULAR_TOL) {
            return false;
        }
        s.updates = 0;
        self.refactors += 1;
        true
    }

    /// col = B^-1 A_q.
    pub(super) fn ftran(&mut self, q: usize) {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&*self.s, &mut *self.w);
        if q < n {
            let aq = &self.a[q * m..(q + 1) * m];
            with_const_m!(m, mat_vec(&s.binv, aq, &mut w.col));
        } else {
            let k = q - n;
            for i in 0..m {
                w.col[i] = s.binv[i * m + k] * s.art_sign[k];
            }
        }
    }

    /// Brings B^-1 from the previous matrix to the current one (`self.a`), which
    /// differs in the columns `changed`: a changed non-basic column needs nothing, and
    /// a changed basic column k in row r is a basis change from the old column to the
    /// new one, B_new^-1 = E B_old^-1 with col = B_old^-1 A_k (new) and pivot row r, an
    /// eta update like a pivot's (col_r is 1 when the column did not change). False,
    /// with B^-1 left for a refactorisation, when a pivot element is small (|col_r| <
    /// 1e-3) or the updates would pass REFACTOR_EVERY.
    pub(super) fn adopt_columns(&mut self, changed: &[usize]) -> bool {
        let (m, n) = (self.m, self.n);
        for &k in changed {
            if k >= n || self.s.status[k] != Basic {
                continue;
            }
            let Some(r) = self.s.basis.iter().position(|&j| j == k) else {
                return false;
            };
            if self.s.updates + 1 >= REFACTOR_EVERY {
                return false;
            }
            self.ftran(k);
            let (s, w) = (&mut *self.s, &*self.w);
            if w.col[r].abs() < 1e-3 || !w.col[..m].iter().all(|v| v.is_finite()) {
                return false;
            }
            with_const_m!(m, eta_update(&mut s.binv, &w.col, r));
            s.updates += 1;
        }
        true
    }

    /// Replaces basis[r] by q using col = B^-1 A_q (eta update of B^-1).
    pub(super) fn pivot(&mut self, r: usize, q: usize) -> Result<(), LpError> {
        {
            let (s, w) = (&mut *self.s, &*self.w);
            with_const_m!(self.m, eta_update(&mut s.binv, &w.col, r));
            s.basis[r] = q;
            s.status[q] = Basic;
            s.updates += 1;
        }
        self.pivots += 1;
        // The non-basic set changed: rhs and the products are stale until the caller
        // updates them or, every REFACTOR_EVERY updates, they are recomputed here.
        self.rhs_fresh = false;
        if self.s.updates >= REFACTOR_EVERY {
            if !self.refactor() {
                return Err(not_converged("basis became singular"));
            }
            self.compute_xb();
        }
        Ok(())
    }

    /// After a pivot in which `entered` left the non-basic set (at the value kept in
    /// xn) and `left` joined it (at its value in x), updates xn, nx = N x_N, nabs and
    /// rhs = b - N x_N by those two columns instead of a pass over all of them.
    /// Artificials are fixed at 0 and change nothing. nabs, a scale for the residual
    /// check, is kept non-negative. Every REFACTOR_EVERY updates `pivot` recomputes
    /// all of them from scratch, so the round-off of these updates stays within a few
    /// dozen ulps of the products.
    pub(super) fn exchange_products(&mut self, entered: usize, left: usize) {
        let (m, n) = (self.m, self.n);
        let w = &mut *self.w;
        for (j, sign) in [(entered, -1.0), (left, 1.0)] {
            if j >= n {
                continue;
            }
            let v = if sign > 0.0 { w.x[j] } else { w.xn[j] };
            w.xn[j] = if sign > 0.0 { v } else { 0.0 };
            if v != 0.0 {
                let col = &self.a[j * m..(j + 1) * m];
                for (i, &aij) in col.iter().enumerate() {
                    let t = sign * aij * v;
                    w.nx[i] += t;
                    w.nabs[i] = (w.nabs[i] + sign * t.abs()).max(0.0);
                    w.rhs[i] -= t;
                }
            }
        }
        self.rhs_fresh = true;
    }
}
