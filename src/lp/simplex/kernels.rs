//! Small dense kernels on m x m row-major matrices, with m a literal for m <= 8 so
//! their loops unroll.

/// Calls the small-matrix kernel `$f(m, args..)` with m as a literal for m <= LANES,
/// so that its `#[inline(always)]` loops unroll for every model with few dofs.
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

/// B^-1 <- E B^-1 for the pivot column col = B^-1 A_q at row r: row r divided by
/// col_r, then col_i times it subtracted from every other row i.
#[inline(always)]
pub(super) fn eta_update(m: usize, binv: &mut [f64], col: &[f64], r: usize) {
    let inv = 1.0 / col[r];
    let (above, rest) = binv[..m * m].split_at_mut(r * m);
    let (pivot_row, below) = rest.split_at_mut(m);
    for v in pivot_row.iter_mut() {
        *v *= inv;
    }
    let rows = above.chunks_exact_mut(m).chain(below.chunks_exact_mut(m));
    let factors = col[..r].iter().chain(&col[r + 1..m]);
    for (row, &f) in rows.zip(factors) {
        if f != 0.0 {
            for (v, p) in row.iter_mut().zip(pivot_row.iter()) {
                *v -= f * p;
            }
        }
    }
}

/// out = M v for a row-major m x m matrix.
#[inline(always)]
pub(super) fn mat_vec(m: usize, mat: &[f64], v: &[f64], out: &mut [f64]) {
    for i in 0..m {
        let row = &mat[i * m..(i + 1) * m];
        let mut acc = 0.0;
        for k in 0..m {
            acc += row[k] * v[k];
        }
        out[i] = acc;
    }
}

/// The certification of A x = b: every |res_i| <= CHECK_TOL (1 + |b|_inf + max_i
/// scale_i), with scale_i = sum_j |A_ij x_j|. The maxima are plain compares
/// (f64::max's NaN rule keeps them scalar), and each residual is compared by itself,
/// so a NaN in any row fails (a max over the rows would drop it).
#[inline(always)]
pub(super) fn residual_within(res: &[f64], b: &[f64], scale: &[f64]) -> bool {
    #[inline(always)]
    fn larger(a: f64, b: f64) -> f64 {
        if a > b { a } else { b }
    }
    let bmax = b.iter().fold(0.0, |acc, v| larger(acc, v.abs()));
    let smax = scale.iter().fold(0.0, |acc, &v| larger(acc, v));
    let tol = super::settings::CHECK_TOL * (1.0 + bmax + smax);
    let mut within = true;
    for r in res {
        within &= r.abs() <= tol;
    }
    within
}

/// Bitwise equality of two slices (no early exit, so it vectorises).
pub(super) fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .fold(0u64, |acc, (x, y)| acc | (x.to_bits() ^ y.to_bits()))
            == 0
}
