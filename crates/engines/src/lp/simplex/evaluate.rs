//! Forming x_B, the duals and reduced costs, and the products N x_N from the
//! current basis.

use super::bound_state::BoundState::{AtLower, AtUpper, AtZero, Basic};
use super::core::Core;
use super::settings::ptol;
use crate::lp::avx2::{self, Kernel};

impl Core<'_> {
    /// The warm-start hot path in two passes over the columns: puts non-basic x_j at
    /// existing bounds (repairing states whose bound became infinite), forms
    /// rhs = b - N x_N, x_B = B^-1 rhs, y^T = c_B^T B^-1 and d, and returns
    /// (x_B violates a bound, some d_j has the wrong sign).
    pub(super) fn evaluate(&mut self) -> (bool, bool) {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&mut *self.s, &mut *self.w);
        for j in 0..n + m {
            let mut st = s.status[j];
            if st == Basic {
                continue;
            }
            let (lo, up) = (w.lo[j], w.up[j]);
            let ok = match st {
                AtLower => lo.is_finite(),
                AtUpper => up.is_finite(),
                _ => !lo.is_finite() && !up.is_finite(),
            };
            if !ok {
                st = Self::default_status(lo, up);
                s.status[j] = st;
            }
            let v = match st {
                AtLower => lo,
                AtUpper => up,
                _ => 0.0,
            };
            w.x[j] = v;
        }
        self.nonbasic_products();
        let (s, w) = (&mut *self.s, &mut *self.w);
        let mut pinf = false;
        w.y.fill(0.0);
        for i in 0..m {
            let row = &s.binv[i * m..(i + 1) * m];
            let v: f64 = row.iter().zip(&w.rhs).map(|(p, r)| p * r).sum();
            let jb = s.basis[i];
            w.x[jb] = v;
            let (lo, up) = (w.lo[jb], w.up[jb]);
            pinf |= v < lo - ptol(lo) || v > up + ptol(up);
            let cb = w.cost[jb];
            if cb != 0.0 {
                for (yk, p) in w.y.iter_mut().zip(row) {
                    *yk += cb * p;
                }
            }
        }
        let mut dinf = false;
        let dtol = self.dtol;
        Self::row_combination(self.at, n, &w.y, &mut w.d);
        for j in 0..n + m {
            let st = s.status[j];
            if st == Basic {
                w.d[j] = 0.0;
                continue;
            }
            let d = if j < n {
                w.cost[j] - w.d[j]
            } else {
                w.cost[j] - s.art_sign[j - n] * w.y[j - n]
            };
            w.d[j] = d;
            if w.lo[j] != w.up[j] {
                dinf |= match st {
                    AtLower => d < -dtol,
                    AtUpper => d > dtol,
                    _ => d.abs() > dtol,
                };
            }
        }
        self.rhs_fresh = true;
        (pinf, dinf)
    }

    /// Non-basic x_j at their bounds.
    pub(super) fn set_nonbasic_values(&mut self) {
        let (s, w) = (&*self.s, &mut *self.w);
        for j in 0..self.n + self.m {
            match s.status[j] {
                AtLower => w.x[j] = w.lo[j],
                AtUpper => w.x[j] = w.up[j],
                AtZero => w.x[j] = 0.0,
                _ => {}
            }
        }
    }

    /// x_B = B^-1 (b - N x_N).
    pub(super) fn compute_xb(&mut self) {
        self.nonbasic_products();
        let m = self.m;
        let (s, w) = (&*self.s, &mut *self.w);
        for i in 0..m {
            let row = &s.binv[i * m..(i + 1) * m];
            let v: f64 = row.iter().zip(&w.rhs).map(|(p, r)| p * r).sum();
            w.x[s.basis[i]] = v;
        }
        self.rhs_fresh = true;
    }

    /// From the non-basic values in x: xn = x with the basic entries 0, nx = A xn,
    /// nabs_i = sum_j |A_ij xn_j| (structural columns) and rhs = b - N x_N (the
    /// artificials included). One dense pass over A by rows, four columns at a
    /// time, so it vectorises and needs no branch per column.
    pub(super) fn nonbasic_products(&mut self) {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&*self.s, &mut *self.w);
        let xn = &mut w.xn[..n];
        xn.copy_from_slice(&w.x[..n]);
        for &j in &s.basis {
            if j < n {
                xn[j] = 0.0;
            }
        }
        for i in 0..m {
            let row = &self.at[i * n..(i + 1) * n];
            let (mut acc, mut abs) = ([0.0f64; 4], [0.0f64; 4]);
            let (rows4, xs4) = (row.chunks_exact(4), xn.chunks_exact(4));
            let (row_rest, x_rest) = (rows4.remainder(), xs4.remainder());
            for (r, x) in rows4.zip(xs4) {
                for k in 0..4 {
                    let t = r[k] * x[k];
                    acc[k] += t;
                    abs[k] += t.abs();
                }
            }
            for (a, x) in row_rest.iter().zip(x_rest) {
                let t = a * x;
                acc[0] += t;
                abs[0] += t.abs();
            }
            let nx = (acc[0] + acc[1]) + (acc[2] + acc[3]);
            w.nx[i] = nx;
            w.nabs[i] = (abs[0] + abs[1]) + (abs[2] + abs[3]);
            w.rhs[i] = self.b[i] - nx;
        }
        for i in 0..m {
            let v = w.x[n + i];
            if s.status[n + i] != Basic && v != 0.0 {
                w.rhs[i] -= s.art_sign[i] * v;
            }
        }
    }

    /// y^T = c_B^T B^-1 and d_j = c_j - y^T A_j (d = 0 on the basis).
    pub(super) fn compute_duals(&mut self) {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&*self.s, &mut *self.w);
        w.y.fill(0.0);
        for i in 0..m {
            let cb = w.cost[s.basis[i]];
            if cb != 0.0 {
                let row = &s.binv[i * m..(i + 1) * m];
                for (yk, p) in w.y.iter_mut().zip(row) {
                    *yk += cb * p;
                }
            }
        }
        Self::row_combination(self.at, n, &w.y, &mut w.d);
        for j in 0..n {
            w.d[j] = if s.status[j] == Basic {
                0.0
            } else {
                w.cost[j] - w.d[j]
            };
        }
        for i in 0..m {
            let j = n + i;
            w.d[j] = if s.status[j] == Basic {
                0.0
            } else {
                w.cost[j] - s.art_sign[i] * w.y[i]
            };
        }
    }

    /// out[j] = sum_i v_i A_ij for the structural columns (row-major sweep over A,
    /// vectorised across j; AVX2 when the CPU has it).
    pub(super) fn row_combination(at: &[f64], n: usize, v: &[f64], out: &mut [f64]) {
        struct Rows<'a>(&'a [f64], usize, &'a [f64], &'a mut [f64]);
        impl Kernel for Rows<'_> {
            type Out = ();
            #[inline(always)]
            fn run(self) {
                Core::row_combination_lanes(self.0, self.1, self.2, self.3);
            }
        }
        avx2::run(Rows(at, n, v, out));
    }

    /// `row_combination`'s body.
    #[inline(always)]
    pub(super) fn row_combination_lanes(at: &[f64], n: usize, v: &[f64], out: &mut [f64]) {
        out[..n].fill(0.0);
        for (i, &vi) in v.iter().enumerate() {
            if vi != 0.0 {
                let row = &at[i * n..(i + 1) * n];
                for (o, a) in out[..n].iter_mut().zip(row) {
                    *o += vi * a;
                }
            }
        }
    }

    /// Scale for residuals: 1 + |b|_inf + max_i sum_j |A_ij x_j|.
    pub(super) fn residual_scale(&self) -> f64 {
        let (m, n) = (self.m, self.n);
        let mut worst = 0.0f64;
        for i in 0..m {
            let mut s = 0.0;
            for j in 0..n {
                s += (self.a[j * m + i] * self.w.x[j]).abs();
            }
            worst = worst.max(s);
        }
        let bmax = self.b.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
        1.0 + bmax + worst
    }
}
