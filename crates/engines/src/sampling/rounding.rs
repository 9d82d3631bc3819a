//! The chains' rounding: an ellipsoid inside the set whose factor L makes the
//! set look round to the walk (directions N L). First choice, the set's
//! maximum-volume inscribed ellipsoid (`ellipsoid`, within a factor k of the
//! set); where that solve fails, the Dikin ellipsoid at the analytic centre.
//! With slacks of the free muscles' limits
//!
//!   s_i(z) = x0_i + N_i z - lo_i,   t_i(z) = hi_i - x0_i - N_i z,
//!
//! the analytic centre minimises the log barrier phi(z) = -sum_i (ln s_i + ln t_i)
//! (damped Newton from an interior point), and its Hessian there,
//!
//!   H = sum_i N_i^T N_i (1 / s_i^2 + 1 / t_i^2),
//!
//! defines the Dikin ellipsoid {z : (z - z*)^T H (z - z*) <= 1}, which lies inside
//! the set while the set lies inside its 2 n_free-fold enlargement (Nesterov &
//! Nemirovskii 1994). Walking along N L with L L^T = H^{-1} makes a thin set look
//! round, where the orthonormal N would mix as slowly as the set's aspect ratio
//! squared.

use nalgebra::{DMatrix, DVector};

use super::ellipsoid::max_volume_ellipsoid;
use super::geometry::Geometry;
use crate::control::{Cancelled, Control};

/// Newton stops when half the squared Newton decrement falls below this.
pub const NEWTON_TOLERANCE: f64 = 1e-12;
pub const NEWTON_ITERATIONS: usize = 100;

/// The analytic centre z* and the Cholesky factor L of H^{-1} (L L^T = H^{-1}).
#[derive(Debug, Clone)]
pub struct Dikin {
    pub centre: Vec<f64>,
    pub factor: DMatrix<f64>,
}

/// The barrier's value, gradient and Hessian at z; None outside the set's interior.
fn barrier(
    g: &Geometry,
    x0: &[f64],
    z: &DVector<f64>,
) -> Option<(f64, DVector<f64>, DMatrix<f64>)> {
    let k = g.dim();
    let a = DVector::from_column_slice(x0) + &g.basis * z;
    let (mut phi, mut grad, mut hess) = (0.0, DVector::zeros(k), DMatrix::zeros(k, k));
    for i in 0..g.free.len() {
        let (s, t) = (a[i] - g.lo[i], g.hi[i] - a[i]);
        if s <= 0.0 || t <= 0.0 {
            return None;
        }
        phi -= s.ln() + t.ln();
        let row = g.basis.row(i).transpose();
        grad.axpy(1.0 / t - 1.0 / s, &row, 1.0);
        hess.ger(1.0 / (s * s) + 1.0 / (t * t), &row, &row, 1.0);
    }
    Some((phi, grad, hess))
}

/// The analytic centre and Dikin factor of `g`, by damped Newton from the
/// interior point `start` (walking coordinates); None if `start` is not interior
/// or the Hessian is singular, or when `control` is cancelled (checked every
/// Newton step: one costs O(n_free k^2)).
pub fn dikin(g: &Geometry, start: &[f64], control: &Control) -> Option<Dikin> {
    let x0 = g.x0_free();
    let mut z = DVector::from_column_slice(start);
    let (mut phi, mut grad, mut hess) = barrier(g, &x0, &z)?;
    for _ in 0..NEWTON_ITERATIONS {
        control.check().ok()?;
        let chol = hess.clone().cholesky()?;
        let step = -chol.solve(&grad);
        let decrement = -grad.dot(&step);
        if decrement / 2.0 < NEWTON_TOLERANCE {
            break;
        }
        // Backtracking (Armijo 1/4, halving) keeps z strictly inside.
        let mut size = 1.0;
        let next = loop {
            let trial = &z + size * &step;
            if let Some(b) = barrier(g, &x0, &trial)
                && b.0 <= phi - 0.25 * size * decrement
            {
                break Some((trial, b));
            }
            size /= 2.0;
            if size < 1e-12 {
                break None;
            }
        };
        let Some((trial, b)) = next else { break };
        z = trial;
        (phi, grad, hess) = b;
    }
    let chol = hess.cholesky()?;
    // H = C C^T, so H^{-1} = C^{-T} C^{-1}: L = C^{-T} (upper triangular; any L
    // with L L^T = H^{-1} gives the same direction law).
    let c_inv = chol.l().try_inverse()?;
    Some(Dikin {
        centre: z.as_slice().to_vec(),
        factor: c_inv.transpose(),
    })
}

/// Which ellipsoid rounds a task's set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    MaxVolumeEllipsoid,
    Dikin,
    /// Neither could be found: the chains walk the orthonormal basis.
    None,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::MaxVolumeEllipsoid => "max_volume_ellipsoid",
            Method::Dikin => "dikin",
            Method::None => "none",
        }
    }
}

/// A task's rounding: its method, the ellipsoid's centre (the chains' start,
/// walking coordinates) and its factor L (k x k).
#[derive(Debug, Clone)]
pub struct Rounding {
    pub method: Method,
    pub centre: Vec<f64>,
    pub factor: Option<DMatrix<f64>>,
}

/// The set {z : lo <= x0 + N z <= hi} as G z <= h (rows N_i and -N_i), without
/// the rows of muscles that no direction moves.
pub fn inequalities(g: &Geometry) -> (DMatrix<f64>, DVector<f64>) {
    let x0 = g.x0_free();
    let rows: Vec<usize> = (0..g.free.len())
        .filter(|&i| g.basis.row(i).norm() > 1e-12)
        .collect();
    let k = g.dim();
    let mut a = DMatrix::zeros(2 * rows.len(), k);
    let mut b = DVector::zeros(2 * rows.len());
    for (r, &i) in rows.iter().enumerate() {
        let row = g.basis.row(i);
        a.row_mut(2 * r).copy_from(&row);
        a.row_mut(2 * r + 1).copy_from(&(-row));
        b[2 * r] = g.hi[i] - x0[i];
        b[2 * r + 1] = x0[i] - g.lo[i];
    }
    (a, b)
}

/// The rounding of `g` from the interior point `start` (walking coordinates):
/// the maximum-volume ellipsoid, else the Dikin ellipsoid, else none (the
/// chains then start at `start`). Stops when `control` is cancelled.
pub fn round(g: &Geometry, start: &[f64], control: &Control) -> Result<Rounding, Cancelled> {
    let (a, b) = inequalities(g);
    let e = max_volume_ellipsoid(&a, &b, &DVector::from_column_slice(start), control);
    control.check()?;
    if let Some(e) = e {
        return Ok(Rounding {
            method: Method::MaxVolumeEllipsoid,
            centre: e.centre.as_slice().to_vec(),
            factor: Some(e.factor),
        });
    }
    let d = dikin(g, start, control);
    control.check()?;
    Ok(match d {
        Some(d) => Rounding {
            method: Method::Dikin,
            centre: d.centre,
            factor: Some(d.factor),
        },
        None => Rounding {
            method: Method::None,
            centre: start.to_vec(),
            factor: None,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_and_ellipsoid_of_a_thin_rectangle() {
        // 0 <= a1 <= 1, 0 <= a2 <= 0.01 with no equation: z = a - x0 over an axis
        // box, whose analytic centre is its middle and whose Hessian there is
        // diag(8 / 1^2, 8 / 0.01^2), so H^{-1} = diag(1/8, 1.25e-5).
        let a = DMatrix::zeros(0, 2);
        let g = Geometry::new(&a, &[], &[0.0; 2], &[1.0, 0.01], &[None; 2]);
        let start = vec![0.1 - g.x0[0], 0.001 - g.x0[1]];
        let d = dikin(&g, &start, &Control::new()).unwrap();
        let p = g.point(&d.centre);
        assert!(
            (p[0] - 0.5).abs() < 1e-9 && (p[1] - 0.005).abs() < 1e-9,
            "{p:?}"
        );
        let cov = &d.factor * d.factor.transpose();
        let expect = g.basis.transpose()
            * DMatrix::from_diagonal(&DVector::from_column_slice(&[0.125, 1.25e-5]))
            * &g.basis;
        assert!((cov - &expect).amax() < 1e-9 * expect.amax(), "{expect}");
    }
}
