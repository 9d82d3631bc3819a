//! The simplex's own small kernels: eta updates of B^-1 (m a literal for m <= 8, see
//! `dense::with_const_m`), the residual check and bitwise comparison.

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
