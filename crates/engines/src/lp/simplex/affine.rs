//! A slot's basis as an affine function of a right-hand-side scale, for the
//! parametric bound curves.

use super::Simplex;
use super::bound_state::BoundState::{AtLower, AtUpper, Basic};
use super::settings::MAX_SLOTS;
use crate::lp::BoxLp;

impl Simplex {
    /// The slot's current basis as an affine function of a right-hand-side scale:
    /// with b = alpha b1 (b1 = `lp.b`) and the non-basic x_N at their bounds,
    /// x_B(alpha) = p + alpha u, u = B^-1 b1, p = -B^-1 N x_N, and the objective is
    /// v(alpha) = v0 + alpha v1. Fills `rows` with (p_i, u_i, lower_i, upper_i) per basic
    /// row and returns (v0, v1); None if the slot holds no valid basis for `lp`'s shape.
    /// Used by the parametric bound curves (`super::parametric`).
    pub fn affine_basis(
        &self,
        slot: usize,
        lp: &BoxLp<'_>,
        rows: &mut Vec<[f64; 4]>,
    ) -> Option<(f64, f64)> {
        let (m, n) = lp.a.shape();
        let s = if slot < MAX_SLOTS {
            self.slots.get(slot)?
        } else {
            &self.scratch
        };
        if !s.valid || s.basis.len() != m || s.status.len() != n + m || lp.check().is_err() {
            return None;
        }
        let a = lp.a.as_slice();
        // nb = N x_N (structural non-basic columns; artificials are fixed at 0).
        let mut nb = [0.0f64; 128];
        let mut nb_vec;
        let nb: &mut [f64] = if m <= nb.len() {
            &mut nb[..m]
        } else {
            nb_vec = vec![0.0; m];
            &mut nb_vec
        };
        let mut v0 = 0.0;
        for j in 0..n {
            let v = match s.status[j] {
                Basic => continue,
                AtLower => lp.lower[j],
                AtUpper => lp.upper[j],
                _ => 0.0,
            };
            v0 += lp.cost[j] * v;
            if v != 0.0 {
                for (acc, aij) in nb.iter_mut().zip(&a[j * m..(j + 1) * m]) {
                    *acc += aij * v;
                }
            }
        }
        rows.clear();
        let mut v1 = 0.0;
        for i in 0..m {
            let row = &s.binv[i * m..(i + 1) * m];
            let u: f64 = row.iter().zip(lp.b).map(|(p, b)| p * b).sum();
            let p: f64 = -row.iter().zip(nb.iter()).map(|(p, x)| p * x).sum::<f64>();
            let j = s.basis[i];
            let (lo, up, c) = if j < n {
                (lp.lower[j], lp.upper[j], lp.cost[j])
            } else {
                (0.0, 0.0, 0.0)
            };
            v0 += c * p;
            v1 += c * u;
            rows.push([p, u, lo, up]);
        }
        Some((v0, v1))
    }
}
