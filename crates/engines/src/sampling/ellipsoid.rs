//! The maximum-volume inscribed ellipsoid (John ellipsoid) of a polytope
//! {x : A x <= b}, the rounding that PolyRound gives HOPS and that CHRR was
//! published with (Haraldsdottir et al. 2017):
//!
//!   max log det E  s.t.  |E a_i| <= b_i - a_i^T c  (each row a_i),
//!
//! the ellipsoid {c + E s : |s| <= 1} with E E^T = E2. It lies in the polytope
//! and the polytope lies in its k-fold enlargement (John 1948; k the dimension),
//! against 2 n_free for the Dikin ellipsoid. Solved by the primal-dual
//! interior-point method of Zhang & Gao (2003, SIAM J Optim 14:53) on its
//! optimality conditions with duals y, slacks z and h_i = sqrt(a_i^T E2 a_i),
//!
//!   E2 = (A^T Y A)^-1,  A^T (y h) = 0,  b - A c - h - z = 0,  y z = mu,
//!
//! Newton steps on the last three with mu driven to zero. Iterated in the
//! rounded coordinates (as PolyRound does) until the ellipsoid found there is
//! a near-ball, which removes the ill-conditioning of a thin set.

use nalgebra::{DMatrix, DVector};

use crate::control::Control;

/// Interior-point iterations per solve.
pub const ITERATIONS: usize = 100;
/// Converged when every residual is below this (rows scaled to b = 1).
pub const TOLERANCE: f64 = 1e-8;
/// Rounding passes at most; one stops once its ellipsoid's axes (in the
/// previous passes' coordinates) are within ROUND_RATIO of each other.
pub const PASSES: usize = 4;
pub const ROUND_RATIO: f64 = 2.0;
/// The smallest mu of the central path followed.
const MIN_MU: f64 = 1e-10;

/// An ellipsoid {centre + factor s : |s| <= 1}.
#[derive(Debug, Clone)]
pub struct Ellipsoid {
    pub centre: DVector<f64>,
    pub factor: DMatrix<f64>,
}

/// One interior-point solve from the interior point `x0` (A x0 < b); None if
/// x0 is not interior, a system is singular, it does not converge, or `control`
/// is cancelled (checked every iteration: one costs O(m k^2)).
fn solve(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    x0: &DVector<f64>,
    control: &Control,
) -> Option<Ellipsoid> {
    let (m, k) = a.shape();
    let slack0 = b - a * x0;
    if slack0.iter().any(|&s| s.is_nan() || s <= 0.0) {
        return None;
    }
    // Rows scaled so that b - A x0 = 1, x measured from x0.
    let mut a = a.clone();
    for i in 0..m {
        a.row_mut(i).scale_mut(1.0 / slack0[i]);
    }
    let mut x = DVector::<f64>::zeros(k);
    let mut y = DVector::<f64>::from_element(m, 1.0);
    let mut slack = DVector::<f64>::from_element(m, 1.0);
    let mut z = DVector::<f64>::zeros(m);
    for iter in 0..ITERATIONS {
        control.check().ok()?;
        let mut aya = DMatrix::<f64>::zeros(k, k);
        for i in 0..m {
            let row = a.row(i).transpose();
            aya.ger(y[i], &row, &row, 1.0);
        }
        let mut e2 = aya.cholesky()?.inverse();
        let mut q = &a * &e2 * a.transpose();
        let mut h = q.diagonal().map(f64::sqrt);
        if iter == 0 {
            // Scale the start so that the ellipsoid fits: h_i <= slack_i.
            let t = slack.zip_map(&h, |s, h| s / h).min();
            y /= t * t;
            h *= t;
            z = slack.zip_map(&h, |s, h| (s - h).max(0.1));
            q *= t * t;
            e2 *= t * t;
        }
        let yz = y.component_mul(&z);
        let yh = y.component_mul(&h);
        let gap = yz.sum() / m as f64;
        let mu = (gap.min(0.5) * gap).max(MIN_MU);
        let r1 = -(a.transpose() * &yh);
        let r2 = &slack - &h - &z;
        let r3 = yz.map(|v| mu - v);
        let res = r1.amax().max(r2.amax()).max(r3.amax());
        if res < TOLERANCE && mu <= MIN_MU {
            return Some(Ellipsoid {
                centre: x + x0,
                factor: e2.cholesky()?.l(),
            });
        }
        // G = (Y Q) o (Y Q)^T + diag(2 y h z): the Newton system's Schur complement.
        let mut g = DMatrix::<f64>::from_fn(m, m, |i, j| y[i] * q[(i, j)] * y[j] * q[(j, i)]);
        let y2h = 2.0 * &yh;
        for i in 0..m {
            g[(i, i)] += (y2h[i] * z[i]).max(1e-14);
        }
        let g = g.cholesky()?;
        let ya = DMatrix::from_fn(m, k, |i, j| y[i] * a[(i, j)]);
        let hz_ya = DMatrix::from_fn(m, k, |i, j| (h[i] + z[i]) * ya[(i, j)]);
        let t = g.solve(&hz_ya);
        let atp = DMatrix::from_fn(m, k, |i, j| y2h[i] * t[(i, j)] - ya[(i, j)]).transpose();
        let r3_y = r3.component_div(&y);
        let r23 = &r2 - &r3_y;
        let dx = (&atp * &a).lu().solve(&(&r1 + &atp * &r23))?;
        let adx = &a * &dx;
        let dy_y = g.solve(&y2h.component_mul(&(&adx - &r23)));
        let dy = y.component_mul(&dy_y);
        let dz = &r3_y - z.component_mul(&dy_y);
        // The longest step keeping slack, y and z positive, shortened by tau.
        let limit = |num: &DVector<f64>, den: &DVector<f64>| {
            let worst = num
                .iter()
                .zip(den.iter())
                .map(|(n, d)| n / d)
                .fold(-0.5, f64::min);
            -1.0 / worst
        };
        let ones = DVector::from_element(m, 1.0);
        let ax = limit(&(-&adx), &slack);
        let ay = limit(&dy_y, &ones);
        let az = limit(&dz, &z);
        let tau = (1.0 - res).max(0.75);
        let step = tau * ax.min(ay).min(az).min(1.0);
        x += step * &dx;
        y += step * dy;
        z += step * dz;
        slack -= step * adx;
        if !x.iter().all(|v| v.is_finite()) {
            return None;
        }
    }
    None
}

/// The maximum-volume ellipsoid inside {x : A x <= b}, from the interior point
/// `x0`, in up to PASSES rounds: each solves in the coordinates w of the last
/// ellipsoid (x = c + L w) and composes, until that round's ellipsoid is within
/// ROUND_RATIO of a ball. None if the first solve fails or `control` is cancelled.
pub fn max_volume_ellipsoid(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    x0: &DVector<f64>,
    control: &Control,
) -> Option<Ellipsoid> {
    let mut e = solve(a, b, x0, control)?;
    for _ in 1..PASSES {
        let aw = a * &e.factor;
        let bw = b - a * &e.centre;
        let Some(next) = solve(&aw, &bw, &DVector::zeros(e.centre.len()), control) else {
            break;
        };
        let sv = next.factor.clone().svd(false, false).singular_values;
        e = Ellipsoid {
            centre: &e.centre + &e.factor * &next.centre,
            factor: &e.factor * &next.factor,
        };
        if sv.max() <= ROUND_RATIO * sv.min() {
            break;
        }
    }
    Some(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Largest |E^T a_i| / (b_i - a_i^T c): at most 1 inside, 1 where it touches.
    fn fill(a: &DMatrix<f64>, b: &DVector<f64>, e: &Ellipsoid) -> f64 {
        (0..a.nrows())
            .map(|i| {
                let row = a.row(i);
                (row * &e.factor).norm() / (b[i] - (row * &e.centre)[0])
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn ellipse_of_a_thin_rectangle_is_the_axis_aligned_one() {
        // 0 <= x <= 1, 0 <= y <= 0.01: centre (0.5, 0.005), semi-axes 0.5 and 0.005.
        let a = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, -1.0]);
        let b = DVector::from_column_slice(&[1.0, 0.0, 0.01, 0.0]);
        let e = max_volume_ellipsoid(
            &a,
            &b,
            &DVector::from_column_slice(&[0.1, 0.001]),
            &Control::new(),
        )
        .unwrap();
        assert!((e.centre[0] - 0.5).abs() < 1e-6 && (e.centre[1] - 0.005).abs() < 1e-8);
        let e2 = &e.factor * e.factor.transpose();
        let expect = DMatrix::from_row_slice(2, 2, &[0.25, 0.0, 0.0, 2.5e-5]);
        assert!((e2 - &expect).amax() < 1e-6 * 0.25, "{expect}");
        assert!((fill(&a, &b, &e) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn ellipse_of_a_triangle_is_its_steiner_inellipse() {
        // Triangle (0,0), (1,0), (0,1): the maximum-area inscribed ellipse is the
        // Steiner inellipse, centred at the centroid, with area pi / (3 sqrt 3)
        // times the triangle's (an affine image of an equilateral's incircle):
        // det E = 1 / (6 sqrt 3).
        let a = DMatrix::from_row_slice(3, 2, &[-1.0, 0.0, 0.0, -1.0, 1.0, 1.0]);
        let b = DVector::from_column_slice(&[0.0, 0.0, 1.0]);
        let e = max_volume_ellipsoid(
            &a,
            &b,
            &DVector::from_column_slice(&[0.1, 0.2]),
            &Control::new(),
        )
        .unwrap();
        assert!((e.centre[0] - 1.0 / 3.0).abs() < 1e-6, "{}", e.centre);
        assert!((e.centre[1] - 1.0 / 3.0).abs() < 1e-6, "{}", e.centre);
        let det = e.factor.determinant().abs();
        assert!((det - 1.0 / (6.0 * 3f64.sqrt())).abs() < 1e-6, "{det}");
        // It touches every side (at the midpoints) and crosses none.
        assert!((fill(&a, &b, &e) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn a_start_outside_is_refused() {
        let a = DMatrix::from_row_slice(2, 1, &[1.0, -1.0]);
        let b = DVector::from_column_slice(&[1.0, 0.0]);
        assert!(
            max_volume_ellipsoid(&a, &b, &DVector::from_column_slice(&[2.0]), &Control::new())
                .is_none()
        );
    }
}
