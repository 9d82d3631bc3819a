//! Small dense kernels on m x m row-major matrices, for the simplex's basis and the
//! max-force vertex's (`feasibility::face`).

/// inv = mat^-1 by Gauss-Jordan elimination with partial pivoting; `mat` is
/// destroyed. False (inv unusable) when a pivot is NaN or at most
/// `singular_tol` times the largest |entry|: mat is singular for the purpose.
pub fn invert(m: usize, mat: &mut [f64], inv: &mut [f64], singular_tol: f64) -> bool {
    // m as a literal for the small sizes, so the loops unroll.
    match m {
        1 => invert_m(1, mat, inv, singular_tol),
        2 => invert_m(2, mat, inv, singular_tol),
        3 => invert_m(3, mat, inv, singular_tol),
        4 => invert_m(4, mat, inv, singular_tol),
        5 => invert_m(5, mat, inv, singular_tol),
        6 => invert_m(6, mat, inv, singular_tol),
        7 => invert_m(7, mat, inv, singular_tol),
        8 => invert_m(8, mat, inv, singular_tol),
        m => invert_m(m, mat, inv, singular_tol),
    }
}

#[inline(always)]
fn invert_m(m: usize, mat: &mut [f64], inv: &mut [f64], singular_tol: f64) -> bool {
    let (mat, inv) = (&mut mat[..m * m], &mut inv[..m * m]);
    inv.fill(0.0);
    for i in 0..m {
        inv[i * m + i] = 1.0;
    }
    let largest = mat.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
    for k in 0..m {
        let mut p = k;
        let mut best = mat[k * m + k].abs();
        for i in k + 1..m {
            let v = mat[i * m + k].abs();
            if v > best {
                best = v;
                p = i;
            }
        }
        if best.is_nan() || best <= singular_tol * largest {
            return false;
        }
        if p != k {
            for c in 0..m {
                mat.swap(p * m + c, k * m + c);
                inv.swap(p * m + c, k * m + c);
            }
        }
        let pivot = 1.0 / mat[k * m + k];
        for c in 0..m {
            mat[k * m + c] *= pivot;
            inv[k * m + c] *= pivot;
        }
        for i in 0..m {
            if i == k {
                continue;
            }
            let f = mat[i * m + k];
            if f != 0.0 {
                for c in 0..m {
                    mat[i * m + c] -= f * mat[k * m + c];
                    inv[i * m + c] -= f * inv[k * m + c];
                }
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3 x 3 matrix times its computed inverse is the identity to 1e-14, and a
    /// matrix with two equal rows is reported singular.
    #[test]
    fn inverts_and_detects_singular() {
        let a = [2.0, 1.0, 0.0, 1.0, 3.0, 1.0, 0.0, 1.0, 4.0];
        let (mut work, mut inv) = (a, [0.0; 9]);
        assert!(invert(3, &mut work, &mut inv, 1e-11));
        for i in 0..3 {
            for j in 0..3 {
                let p: f64 = (0..3).map(|k| a[i * 3 + k] * inv[k * 3 + j]).sum();
                assert!(
                    (p - f64::from(u8::from(i == j))).abs() < 1e-14,
                    "{i} {j} {p}"
                );
            }
        }
        let mut twin = [1.0, 2.0, 3.0, 1.0, 2.0, 3.0, 0.0, 1.0, 1.0];
        assert!(!invert(3, &mut twin, &mut inv, 1e-11));
    }
}
