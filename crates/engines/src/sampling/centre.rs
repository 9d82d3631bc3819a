//! A strictly interior start: the Chebyshev centre of the set in walking
//! coordinates, the centre of the largest ball inside it,
//!
//!   max r  s.t.  lo_i + r |N_i| <= x0_i + N_i z <= hi_i - r |N_i|   (each free muscle i),
//!
//! (N_i the i-th row of N; N has orthonormal columns, so |N_i| scales the distance
//! in z to the face a_i = lo_i). Written with slacks s, t >= 0 in the LP form of
//! `crate::lp` (A y = b, box bounds) and solved by clarabel.

use nalgebra::DMatrix;

use super::geometry::Geometry;
use crate::lp::clarabel::Clarabel;
use crate::lp::{BoxLp, LpError, LpSolver, LpStatus};

/// The Chebyshev centre z* and its radius r* (in activation units).
#[derive(Debug, Clone, PartialEq)]
pub struct Centre {
    pub z: Vec<f64>,
    pub radius: f64,
}

/// The Chebyshev centre of `g`, or None when the set is empty.
pub fn chebyshev_centre(g: &Geometry, solver: &mut Clarabel) -> Result<Option<Centre>, LpError> {
    let (nf, k) = (g.free.len(), g.dim());
    let x0 = g.x0_free();
    // Variables y = [z (k), r, s (nf), t (nf)]; rows: nf lower faces, then nf upper faces.
    let cols = k + 1 + 2 * nf;
    let mut a = DMatrix::zeros(2 * nf, cols);
    let mut b = vec![0.0; 2 * nf];
    for i in 0..nf {
        let norm = g.basis.row(i).norm();
        for c in 0..k {
            a[(i, c)] = g.basis[(i, c)];
            a[(nf + i, c)] = g.basis[(i, c)];
        }
        // N_i z - |N_i| r - s_i = lo_i - x0_i
        a[(i, k)] = -norm;
        a[(i, k + 1 + i)] = -1.0;
        b[i] = g.lo[i] - x0[i];
        // N_i z + |N_i| r + t_i = hi_i - x0_i
        a[(nf + i, k)] = norm;
        a[(nf + i, k + 1 + nf + i)] = 1.0;
        b[nf + i] = g.hi[i] - x0[i];
    }
    let mut lower = vec![0.0; cols];
    lower[..k].fill(f64::NEG_INFINITY);
    let upper = vec![f64::INFINITY; cols];
    let mut cost = vec![0.0; cols];
    cost[k] = -1.0;
    let lp = BoxLp {
        a: &a,
        b: &b,
        cost: &cost,
        lower: &lower,
        upper: &upper,
    };
    let mut y = vec![0.0; cols];
    match solver.solve(0, &lp, &mut y)? {
        LpStatus::Optimal { .. } => Ok(Some(Centre {
            z: y[..k].to_vec(),
            radius: y[k].max(0.0),
        })),
        LpStatus::Infeasible => Ok(None),
        LpStatus::Unbounded => Err(LpError::NotConverged(
            "the Chebyshev centre LP is unbounded although the set is in a box".into(),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_of_a_triangle_slice() {
        // a1 + a2 + a3 = 1 in [0, 1]^3: an equilateral triangle with vertices e_i,
        // whose incentre is (1/3, 1/3, 1/3) at distance 1/sqrt(6) from each side.
        let a = DMatrix::from_row_slice(1, 3, &[1.0, 1.0, 1.0]);
        let g = Geometry::new(&a, &[1.0], &[0.0; 3], &[1.0; 3], &[None; 3]);
        let c = chebyshev_centre(&g, &mut Clarabel::new()).unwrap().unwrap();
        let p = g.point(&c.z);
        for x in &p {
            assert!((x - 1.0 / 3.0).abs() < 1e-7, "{p:?}");
        }
        assert!((c.radius - 1.0 / 6f64.sqrt()).abs() < 1e-7, "{}", c.radius);
    }

    #[test]
    fn empty_set_has_no_centre() {
        let a = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        let g = Geometry::new(&a, &[3.0], &[0.0; 2], &[1.0; 2], &[None; 2]);
        assert_eq!(chebyshev_centre(&g, &mut Clarabel::new()).unwrap(), None);
    }
}
