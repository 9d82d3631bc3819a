//! The warm-start slot cache: per-slot basis, bound states and B^-1, and the data a
//! certified optimum leaves for the no-pivot re-solve of the next LP in the slot.

use super::bound_state::BoundState::{self, AtLower};
use super::settings::ptol;
use super::work::Work;
use crate::lp::at_bounds::WORD;
use crate::lp::dense::with_const_m;
use crate::lp::{AtBounds, BoxLp};

/// Per-slot warm-start state: the basis, every variable's bound state and B^-1.
#[derive(Debug, Default)]
pub(super) struct SlotState {
    pub(super) valid: bool,
    /// The A generation `binv` was computed for.
    pub(super) generation: u64,
    pub(super) updates: u32,
    pub(super) basis: Vec<usize>,
    pub(super) status: Vec<BoundState>,
    pub(super) art_sign: Vec<f64>,
    pub(super) binv: Vec<f64>,
    /// Set after a certified optimum: the LP data (cost, bounds) it was solved with
    /// and, for its final basis, nx = N x_N and nabs_i = sum_j |A_ij x_j| over the
    /// non-basic columns. A later LP in this slot with the same A, cost and bounds
    /// needs only x_B = B^-1 (b - nx) (see `Simplex::fast_path`).
    pub(super) cache_ok: bool,
    pub(super) c_cost: Vec<f64>,
    pub(super) c_lo: Vec<f64>,
    pub(super) c_up: Vec<f64>,
    pub(super) nx: Vec<f64>,
    pub(super) nabs: Vec<f64>,
    /// x with basic entries 0 (non-basic ones at their bounds), and c_N^T x_N.
    pub(super) x_nb: Vec<f64>,
    pub(super) obj_nb: f64,
    /// The reduced costs d_j = c_j - c_B^T B^-1 A_j of the final basis (n + m; 0 on
    /// the basis). They do not depend on b, so a b-only re-solve whose x_B leaves its
    /// bounds starts the dual simplex from them (`Simplex::warm_dual`).
    pub(super) d: Vec<f64>,
    /// DUAL_TOL (1 + max |c_j|) of the cached LP.
    pub(super) dtol: f64,
    /// The fast path's data in fixed-width form (m <= LANES), set with the cache.
    pub(super) packed: Packed,
    /// The non-basic entries of `x_nb` at their bounds (n <= `at_bounds::WORD`), set
    /// with the cache: with the basic ones' values, those of x at its bounds
    /// (`LpSolver::at_bounds`).
    pub(super) nb_at: AtBounds,
}

/// Rows of the fixed-width fast path: models with up to this many dofs take it.
pub(super) const LANES: usize = 8;

/// What the no-pivot re-solve reads for a basis, each array padded with zeros to
/// LANES rows so its loops have a fixed width (they vectorise, and the padding rows
/// stay exactly 0): B^-1 by columns, the basic columns B of A (0 for a basic
/// artificial, whose value then shows up as residual), nx = N x_N, nabs_i = sum over
/// non-basic j of |A_ij x_j|, each basic variable's bounds widened by `ptol`, and,
/// for `at_bounds`, its exact bounds and its bit 1 << j (0 for an artificial, for
/// padding, and for j >= `at_bounds::WORD`).
#[derive(Debug, Clone, Default)]
pub(super) struct Packed {
    pub(super) binv_cols: [[f64; LANES]; LANES],
    pub(super) b_cols: [[f64; LANES]; LANES],
    pub(super) nx: [f64; LANES],
    pub(super) nabs: [f64; LANES],
    pub(super) lo: [f64; LANES],
    pub(super) up: [f64; LANES],
    pub(super) bound_lo: [f64; LANES],
    pub(super) bound_up: [f64; LANES],
    pub(super) bit: [u64; LANES],
}

impl Packed {
    /// The basic variables exactly at a bound for basic values `xb`.
    // Fixed-width index loops vectorise.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    pub(super) fn basic_at_bounds(&self, xb: &[f64; LANES]) -> AtBounds {
        let (mut lower, mut upper) = (0u64, 0u64);
        for i in 0..LANES {
            lower |= if xb[i] == self.bound_lo[i] {
                self.bit[i]
            } else {
                0
            };
            upper |= if xb[i] == self.bound_up[i] {
                self.bit[i]
            } else {
                0
            };
        }
        AtBounds { lower, upper }
    }
}

impl Clone for SlotState {
    fn clone(&self) -> Self {
        let mut s = SlotState::default();
        s.clone_from(self);
        s
    }

    /// Field by field, reusing this slot's allocations (a seed's basis is copied
    /// into a slot often; the derived `clone_from` would reallocate every array).
    fn clone_from(&mut self, src: &Self) {
        let SlotState {
            valid,
            generation,
            updates,
            basis,
            status,
            art_sign,
            binv,
            cache_ok,
            c_cost,
            c_lo,
            c_up,
            nx,
            nabs,
            x_nb,
            obj_nb,
            d,
            dtol,
            packed,
            nb_at,
        } = src;
        (self.valid, self.generation, self.updates) = (*valid, *generation, *updates);
        (self.cache_ok, self.obj_nb, self.dtol) = (*cache_ok, *obj_nb, *dtol);
        self.nb_at = *nb_at;
        self.packed.clone_from(packed);
        self.basis.clone_from(basis);
        self.status.clone_from(status);
        for (dst, src) in [
            (&mut self.art_sign, art_sign),
            (&mut self.binv, binv),
            (&mut self.c_cost, c_cost),
            (&mut self.c_lo, c_lo),
            (&mut self.c_up, c_up),
            (&mut self.nx, nx),
            (&mut self.nabs, nabs),
            (&mut self.x_nb, x_nb),
            (&mut self.d, d),
        ] {
            dst.clone_from(src);
        }
    }
}

impl SlotState {
    pub(super) fn shape(&mut self, m: usize, n: usize) {
        if self.basis.len() != m || self.status.len() != n + m {
            self.basis.resize(m, 0);
            self.status.resize(n + m, AtLower);
            self.art_sign.resize(m, 1.0);
            self.binv.resize(m * m, 0.0);
            self.nx.resize(m, 0.0);
            self.nabs.resize(m, 0.0);
            self.valid = false;
            self.cache_ok = false;
        }
    }
}

/// Records the LP data (cost, bounds) of a certified optimum and, for its final
/// basis, the fast path's cache (`store_basis_cache`).
pub(super) fn store_cache(s: &mut SlotState, lp: &BoxLp<'_>, w: &mut Work, dtol: f64) {
    for (dst, src) in [
        (&mut s.c_cost, lp.cost),
        (&mut s.c_lo, lp.lower),
        (&mut s.c_up, lp.upper),
    ] {
        dst.clear();
        dst.extend_from_slice(src);
    }
    store_basis_cache(s, lp, w, dtol);
}

/// For the slot's final basis: nx = N x_N and nabs = sum |A_ij x_j| (non-basic
/// structural columns), x with basic entries 0, c_N^T x_N, the reduced costs and
/// the dual tolerance, moved from the work arrays of the solve that ended there (its
/// certification formed them: `Core::nonbasic_products`), which are scratch after.
pub(super) fn store_basis_cache(s: &mut SlotState, lp: &BoxLp<'_>, w: &mut Work, dtol: f64) {
    let m = s.basis.len();
    let n = lp.cost.len();
    debug_assert_eq!((w.nx.len(), w.xn.len(), w.d.len()), (m, n, n + m));
    swap_cached(&mut s.nx, &mut w.nx);
    swap_cached(&mut s.nabs, &mut w.nabs);
    swap_cached(&mut s.x_nb, &mut w.xn);
    swap_cached(&mut s.d, &mut w.d);
    s.dtol = dtol;
    s.obj_nb = lp.cost.iter().zip(&s.x_nb).map(|(c, x)| c * x).sum();
    s.nb_at = AtBounds::of(&s.x_nb, lp.lower, lp.upper).unwrap_or_default();
    if n <= WORD {
        for &j in s.basis.iter().filter(|&&j| j < n) {
            s.nb_at.remove(j);
        }
    }
    if m <= LANES {
        with_const_m!(m, pack(s, lp));
    }
}

/// Moves `src`'s values into `dst`: swaps the two when they are as long (`src`
/// then holds `dst`'s old values, scratch to the caller), else copies them (a
/// `dst` not sized yet).
pub(super) fn swap_cached(dst: &mut Vec<f64>, src: &mut Vec<f64>) {
    if dst.len() == src.len() {
        std::mem::swap(dst, src);
    } else {
        dst.clear();
        dst.extend_from_slice(src);
    }
}

/// Fills `s.packed` from the slot's basis, B^-1 and fast-path cache (m <= LANES rows,
/// a literal at the call so the row copies inline).
#[inline(always)]
pub(super) fn pack(m: usize, s: &mut SlotState, lp: &BoxLp<'_>) {
    let n = lp.a.ncols();
    let a = lp.a.as_slice();
    let p = &mut s.packed;
    *p = Packed::default();
    for k in 0..m {
        for i in 0..m {
            p.binv_cols[k][i] = s.binv[i * m + k];
        }
        let j = s.basis[k];
        if j < n {
            p.b_cols[k][..m].copy_from_slice(&a[j * m..(j + 1) * m]);
            let (lo, up) = (lp.lower[j], lp.upper[j]);
            p.lo[k] = lo - ptol(lo);
            p.up[k] = up + ptol(up);
            (p.bound_lo[k], p.bound_up[k]) = (lo, up);
            p.bit[k] = if j < WORD { 1 << j } else { 0 };
        } else {
            p.lo[k] = -ptol(0.0);
            p.up[k] = ptol(0.0);
        }
    }
    p.nx[..m].copy_from_slice(&s.nx[..m]);
    p.nabs[..m].copy_from_slice(&s.nabs[..m]);
}
