//! Small dense kernels on m x m row-major matrices, for the simplex's basis and the
//! max-force vertex's (`feasibility::face`).

/// Calls the small-matrix kernel `$f(m, args..)` with m as a literal for m <= 8, so
/// that its `#[inline(always)]` loops unroll for every model with few dofs.
macro_rules! with_const_m {
    ($m:expr, $f:ident($($arg:expr),*)) => {
        match $m {
            1 => $f(1, $($arg),*),
            2 => $f(2, $($arg),*),
            3 => $f(3, $($arg),*),
            4 => $f(4, $($arg),*),
            5 => $f(5, $($arg),*),
            6 => $f(6, $($arg),*),
            7 => $f(7, $($arg),*),
            8 => $f(8, $($arg),*),
            m => $f(m, $($arg),*),
        }
    };
}
pub(crate) use with_const_m;

/// out = M v for a row-major m x m matrix.
#[inline(always)]
pub(crate) fn mat_vec(m: usize, mat: &[f64], v: &[f64], out: &mut [f64]) {
    for i in 0..m {
        let row = &mat[i * m..(i + 1) * m];
        let mut acc = 0.0;
        for k in 0..m {
            acc += row[k] * v[k];
        }
        out[i] = acc;
    }
}

/// inv = mat^-1 by Gauss-Jordan elimination with partial pivoting; `mat` is
/// destroyed. False (inv unusable) when a pivot is NaN or at most
/// `singular_tol` times the largest |entry|: mat is singular for the purpose.
pub fn invert(m: usize, mat: &mut [f64], inv: &mut [f64], singular_tol: f64) -> bool {
    // m as a literal for the small sizes, so the loops unroll.
    with_const_m!(m, invert_m(mat, inv, singular_tol))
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
