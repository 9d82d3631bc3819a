//! The no-pivot re-solve: a slot whose last LP had the same A, cost and bounds keeps
//! a dual feasible basis, so x_B = B^-1 (b - N x_N) within its bounds is optimal.

use super::Simplex;
use super::kernels::{residual_within, same_bits};
use super::settings::{REFACTOR_EVERY, ptol};
use super::slots::{LANES, Packed, SlotState};
use super::work::Work;
use crate::lp::at_bounds::WORD;
use crate::lp::avx2::{self, Kernel};
use crate::lp::dense::with_const_m;
use crate::lp::{BoxLp, LpStatus};

impl Simplex {
    /// A re-solve in `slot` with the same A (generation), cost and bounds as the
    /// slot's last certified optimum (checked bitwise here); see `rhs_only_path`.
    pub(super) fn fast_path(
        &mut self,
        slot: usize,
        generation: u64,
        lp: &BoxLp<'_>,
        x_out: &mut [f64],
    ) -> Option<LpStatus> {
        let s = &self.slots[slot];
        if s.generation != generation
            || !same_bits(&s.c_cost, lp.cost)
            || !same_bits(&s.c_lo, lp.lower)
            || !same_bits(&s.c_up, lp.upper)
        {
            return None;
        }
        self.rhs_only_path(slot, lp, x_out).ok()
    }

    /// Whether `slot` holds a certified optimum whose basis the fast path may reuse.
    pub(super) fn reusable(&self, slot: usize) -> bool {
        self.slots.get(slot).is_some_and(|s| {
            s.cache_ok && s.valid && s.updates < REFACTOR_EVERY && s.basis.len() == self.m
        })
    }

    /// The no-pivot re-solve, for a slot whose last LP (a certified optimum) had the
    /// same A, cost and bounds as `lp` (the caller has made sure): that basis is still
    /// dual feasible, so if x_B = B^-1 (b - nx) is within its bounds it is optimal. It
    /// is certified like every result (|A x - b| with A x = B x_B + nx, and the bounds
    /// of x_B) and written to x_out, its entries at their bounds to `w.at`.
    /// Otherwise nothing is modified and the error is how many basic variables left
    /// their bounds (u32::MAX when that is not known: the slot is not reusable, or
    /// the check failed), a measure of how far the dual simplex has to go from this
    /// basis.
    pub(super) fn rhs_only_path(
        &mut self,
        slot: usize,
        lp: &BoxLp<'_>,
        x_out: &mut [f64],
    ) -> Result<LpStatus, u32> {
        if !self.reusable(slot) {
            return Err(u32::MAX);
        }
        let (m, n) = (self.m, self.n);
        let s = &self.slots[slot];
        let w = &mut self.w;
        if m <= LANES {
            let xb = avx2::run(Numeric(m, &s.packed, lp.b))?;
            w.at = s.nb_at.or(s.packed.basic_at_bounds(&xb));
            x_out.copy_from_slice(&s.x_nb);
            let objective = with_const_m!(m, place_basic(&s.basis, &xb, lp.cost, s.obj_nb, x_out));
            return Ok(LpStatus::Optimal { objective });
        }
        if lp.b.iter().any(|v| !v.is_finite()) {
            return Err(u32::MAX);
        }
        if fast_numeric_dyn(s, w, lp, m, n) {
            w.at = s.nb_at;
            for (&j, &v) in s.basis.iter().zip(&w.col[..m]) {
                if j < n.min(WORD) {
                    w.at.insert(j, v == lp.lower[j], v == lp.upper[j]);
                }
            }
        } else {
            return Err(u32::MAX);
        }
        x_out.copy_from_slice(&s.x_nb);
        let mut objective = s.obj_nb;
        for (&j, &v) in s.basis.iter().zip(&w.col[..m]) {
            if j < n {
                x_out[j] = v;
                objective += lp.cost[j] * v;
            }
        }
        Ok(LpStatus::Optimal { objective })
    }
}

/// Writes the basic values x_B into x (a basic artificial, j >= n, has no entry)
/// and returns `objective` + c_B^T x_B, for m a literal at the call
/// (`with_const_m`), so the loop unrolls.
#[inline(always)]
fn place_basic(
    m: usize,
    basis: &[usize],
    xb: &[f64; LANES],
    cost: &[f64],
    mut objective: f64,
    x: &mut [f64],
) -> f64 {
    for (&j, &v) in basis[..m].iter().zip(&xb[..m]) {
        if let (Some(xj), Some(&c)) = (x.get_mut(j), cost.get(j)) {
            *xj = v;
            objective += c * v;
        }
    }
    objective
}

/// `packed_numeric` of (m, the packed basis data, b) as an AVX2 kernel.
pub(super) struct Numeric<'a>(
    pub(super) usize,
    pub(super) &'a Packed,
    pub(super) &'a [f64],
);

impl Kernel for Numeric<'_> {
    type Out = Result<[f64; LANES], u32>;
    #[inline(always)]
    fn run(self) -> Self::Out {
        with_const_m!(self.0, packed_numeric(self.1, self.2))
    }
}

/// The fast path's arithmetic for m = b.len() <= LANES (a literal at the call, so the
/// copies inline) on the packed basis data: x_B = B^-1 (b - nx), its bounds, and the
/// residual check |B x_B + nx - b| <= CHECK_TOL (1 + |b| + max_i sum_j |A_ij x_j|).
/// Err(k) if k basic variables leave their bounds, Err(u32::MAX) if b is not finite
/// or the check fails.
// Fixed-width index loops are the clearest form here, and they vectorise.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
pub(super) fn packed_numeric(m: usize, p: &Packed, b: &[f64]) -> Result<[f64; LANES], u32> {
    let mut bv = [0.0f64; LANES];
    bv[..m].copy_from_slice(&b[..m]);
    if !bv.iter().fold(true, |ok, v| ok & v.is_finite()) {
        return Err(u32::MAX);
    }
    let mut rhs = [0.0f64; LANES];
    for i in 0..LANES {
        rhs[i] = bv[i] - p.nx[i];
    }
    let mut xb = [0.0f64; LANES];
    for (col, &r) in p.binv_cols[..m].iter().zip(&rhs) {
        for i in 0..LANES {
            xb[i] += col[i] * r;
        }
    }
    // Bounds first: when x_B leaves them (the usual failure) the residual is not needed.
    let mut out = 0u32;
    for i in 0..LANES {
        out += u32::from(!((xb[i] >= p.lo[i]) & (xb[i] <= p.up[i])));
    }
    if out > 0 {
        return Err(out);
    }
    let (mut res, mut sc) = ([0.0f64; LANES], p.nabs);
    for i in 0..LANES {
        res[i] = -rhs[i];
    }
    for (col, &v) in p.b_cols[..m].iter().zip(&xb) {
        for i in 0..LANES {
            let t = col[i] * v;
            res[i] += t;
            sc[i] += t.abs();
        }
    }
    if residual_within(&res, &bv, &sc) {
        Ok(xb)
    } else {
        Err(u32::MAX)
    }
}

/// `packed_numeric` for any m, with x_B left in `w.col`; false if the fast path fails.
pub(super) fn fast_numeric_dyn(
    s: &SlotState,
    w: &mut Work,
    lp: &BoxLp<'_>,
    m: usize,
    n: usize,
) -> bool {
    for i in 0..m {
        w.rhs[i] = lp.b[i] - s.nx[i];
    }
    // x_B = B^-1 rhs into w.col (column sweep: m independent sums), then its bounds;
    // later the residual into w.y (start: nx - b = -rhs) and the scale into w.rhs.
    w.col.fill(0.0);
    for k in 0..m {
        let r = w.rhs[k];
        for i in 0..m {
            w.col[i] += s.binv[i * m + k] * r;
        }
    }
    let mut ok = true;
    for i in 0..m {
        let v = w.col[i];
        let j = s.basis[i];
        let (lo, up) = if j < n {
            (lp.lower[j], lp.upper[j])
        } else {
            (0.0, 0.0)
        };
        ok &= v >= lo - ptol(lo) && v <= up + ptol(up);
    }
    if !ok {
        return false;
    }
    for i in 0..m {
        w.y[i] = -w.rhs[i];
        w.rhs[i] = s.nabs[i];
    }
    for k in 0..m {
        let j = s.basis[k];
        let v = w.col[k];
        if j < n && v != 0.0 {
            let col = &lp.a.as_slice()[j * m..(j + 1) * m];
            for ((r, sc), aij) in w.y.iter_mut().zip(w.rhs.iter_mut()).zip(col) {
                let t = aij * v;
                *r += t;
                *sc += t.abs();
            }
        }
    }
    residual_within(&w.y, lp.b, &w.rhs)
}
