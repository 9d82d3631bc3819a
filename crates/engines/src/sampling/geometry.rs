//! The feasible activation set of one task in walking coordinates.
//!
//! FAS = {a : A a = b, lo <= a <= hi}, A = R F (m x n), b = J_v^T alpha c(d) d.
//! Its only inequalities are the activation limits, so its affine hull is
//! {A a = b} with the muscles whose feasible range [min a_j, max a_j] is a single
//! value held there (an inequality tight everywhere on the set is exactly a limit
//! that a bound LP returns as both min and max). In the remaining ("free") muscles
//! the set is {x0 + N z : lo <= x0 + N z <= hi} with N an orthonormal basis of
//! the null space of A restricted to them, and it has an interior in z.

use nalgebra::{DMatrix, DVector};

/// Singular values below this fraction of the largest count as zero (rank).
pub const RANK_TOLERANCE: f64 = 1e-10;

/// The set in the free muscles' null-space coordinates: a_free = x0 + N z.
#[derive(Debug, Clone)]
pub struct Geometry {
    /// Number of muscles.
    pub n: usize,
    /// Indices of the free muscles (those the walk moves).
    pub free: Vec<usize>,
    /// Every muscle's activation at z = 0 (fixed muscles at their value).
    pub x0: Vec<f64>,
    /// N, free.len() x k, orthonormal columns spanning {dx : A_free dx = 0}.
    pub basis: DMatrix<f64>,
    /// Limits of the free muscles, in `free` order.
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// Rank of A_free.
    pub rank: usize,
}

impl Geometry {
    /// The affine hull of {A a = b, lo <= a <= hi} when muscle j is held at
    /// `fixed[j]` (Some) and the others move. x0 is the least-norm solution of
    /// A_free x = b - A_fixed a_fixed (a least-squares fit when the fixed values
    /// make the system inconsistent by round-off).
    pub fn new(
        a: &DMatrix<f64>,
        b: &[f64],
        lo: &[f64],
        hi: &[f64],
        fixed: &[Option<f64>],
    ) -> Geometry {
        let (m, n) = a.shape();
        let free: Vec<usize> = (0..n).filter(|&j| fixed[j].is_none()).collect();
        let nf = free.len();
        let mut rhs = DVector::from_column_slice(b);
        let mut x0 = vec![0.0; n];
        for (j, v) in fixed.iter().enumerate() {
            if let Some(v) = *v {
                x0[j] = v;
                rhs.axpy(-v, &a.column(j), 1.0);
            }
        }
        if nf == 0 {
            return Geometry {
                n,
                free,
                x0,
                basis: DMatrix::zeros(0, 0),
                lo: vec![],
                hi: vec![],
                rank: 0,
            };
        }
        // A_free padded with zero rows to at least nf x nf, so the SVD's V^T is
        // square and its rows for zero singular values span the null space.
        let rows = m.max(nf);
        let mut af = DMatrix::zeros(rows, nf);
        for (c, &j) in free.iter().enumerate() {
            af.view_mut((0, c), (m, 1)).copy_from(&a.column(j));
        }
        let mut rhs_padded = DVector::zeros(rows);
        rhs_padded.rows_mut(0, m).copy_from(&rhs);
        let svd = af.svd(true, true);
        let smax = svd.singular_values.max();
        let tol = RANK_TOLERANCE * smax.max(f64::MIN_POSITIVE);
        let v_t = svd.v_t.as_ref().expect("computed");
        let null: Vec<usize> = (0..svd.singular_values.len())
            .filter(|&i| svd.singular_values[i] <= tol)
            .collect();
        let rank = svd.singular_values.len() - null.len();
        let mut basis = DMatrix::zeros(nf, null.len());
        for (c, &i) in null.iter().enumerate() {
            basis.set_column(c, &v_t.row(i).transpose());
        }
        let xf = svd
            .solve(&rhs_padded, tol)
            .expect("U and V^T were computed");
        for (c, &j) in free.iter().enumerate() {
            x0[j] = xf[c];
        }
        Geometry {
            n,
            lo: free.iter().map(|&j| lo[j]).collect(),
            hi: free.iter().map(|&j| hi[j]).collect(),
            free,
            x0,
            basis,
            rank,
        }
    }

    /// Dimension of the set (k, the null space's).
    pub fn dim(&self) -> usize {
        self.basis.ncols()
    }

    /// The free muscles' activations at z = 0.
    pub fn x0_free(&self) -> Vec<f64> {
        self.free.iter().map(|&j| self.x0[j]).collect()
    }

    /// Every muscle's activation at walking coordinates z.
    pub fn point(&self, z: &[f64]) -> Vec<f64> {
        let mut a = self.x0.clone();
        let dx = &self.basis * DVector::from_column_slice(z);
        for (c, &j) in self.free.iter().enumerate() {
            a[j] += dx[c];
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_is_an_orthonormal_null_space_and_x0_solves() {
        // 2 x 5 with a fixed third muscle.
        let a =
            DMatrix::from_row_slice(2, 5, &[1.0, -2.0, 0.5, 3.0, 0.0, 0.0, 1.0, 1.0, -1.0, 2.0]);
        let b = [0.7, 0.4];
        let fixed = [None, None, Some(0.3), None, None];
        let g = Geometry::new(&a, &b, &[0.0; 5], &[1.0; 5], &fixed);
        assert_eq!((g.free.len(), g.rank, g.dim()), (4, 2, 2));
        let ntn = g.basis.transpose() * &g.basis;
        assert!((ntn - DMatrix::identity(2, 2)).amax() < 1e-14);
        let af = a.select_columns(&g.free);
        assert!((&af * &g.basis).amax() < 1e-14);
        let p = g.point(&[0.2, -0.1]);
        assert_eq!(p[2], 0.3);
        let r = &a * DVector::from_column_slice(&p) - DVector::from_column_slice(&b);
        assert!(r.amax() < 1e-14, "{r}");
    }

    #[test]
    fn dependent_rows_lower_the_rank() {
        let a = DMatrix::from_row_slice(2, 3, &[1.0, 1.0, 0.0, 2.0, 2.0, 0.0]);
        let g = Geometry::new(&a, &[1.0, 2.0], &[0.0; 3], &[1.0; 3], &[None; 3]);
        assert_eq!((g.rank, g.dim()), (1, 2));
    }
}
