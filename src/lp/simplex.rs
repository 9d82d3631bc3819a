//! Fast LP backend: a dense bounded-variable revised simplex with an explicit basis
//! inverse and per-slot warm starts, for the sweeps' LPs
//!
//!   minimise cost^T x  subject to  A x = b,  lower <= x <= upper,
//!
//! with few rows m (the dofs, 7 for the cats), a few dozen columns n and only b (bound
//! LPs) or one column of A (max-force LPs) changing from one LP to the next.
//!
//! # Algorithm
//! Every row i has an artificial column s_i e_i (index n + i, s_i = +-1). A basis is m
//! column indices; B^-1 (m x m, row-major) is kept explicitly and updated by the product
//! form (eta) after each pivot, and recomputed from scratch by Gauss-Jordan elimination
//! with partial pivoting every [`REFACTOR_EVERY`] updates, whenever A changed since the
//! slot's inverse was built, and before the final check fails a result. Non-basic
//! variables sit at their lower bound, their upper bound, or (free variables) at zero.
//! With y^T = c_B^T B^-1 the reduced costs are d_j = c_j - y^T A_j and the basic values
//! x_B = B^-1 (b - N x_N).
//!
//! * **Warm start** (a slot seen before): the slot's basis and bound states are reused.
//!   If the basis is dual feasible (d_j >= 0 at lower, <= 0 at upper) but x_B violates a
//!   bound, as when only b changed, the **dual simplex** runs (leaving row: largest
//!   bound violation; entering column: Harris two-pass ratio test on d_j / alpha_rj).
//!   If x_B is feasible but some d_j has the wrong sign, the **primal simplex** runs
//!   (Dantzig pricing, Harris ratio test, bound flips). If neither holds, boxed
//!   variables are moved to the bound their reduced cost prefers (which makes them dual
//!   feasible) and the dual simplex runs; failing that, the LP is cold started.
//! * **Cold start**: basis = the artificials, fixed to [0, 0]; the same dual route is
//!   tried first (it applies whenever every variable a reduced cost pushes to infinity
//!   has a finite bound that way). Otherwise **two phases**: artificials get bounds
//!   [0, inf) and signs s_i = sign(b - N x_N)_i, phase 1 minimises their sum with the
//!   primal simplex (a positive optimum means infeasible), phase 2 fixes them to [0, 0]
//!   and minimises cost^T x. Artificials that stay basic at zero are harmless and are
//!   pivoted out by later dual iterations if b moves them.
//! * **Anti-cycling**: after [`DEGENERATE_LIMIT`] consecutive degenerate pivots both
//!   methods switch to Bland's rule (smallest eligible index) for the rest of the call.
//! * **Certification**: after an optimum, A x = b is checked in the original data:
//!   |A x - b|_inf <= [`CHECK_TOL`] (1 + |b|_inf + max_i sum_j |A_ij x_j|), and every
//!   bound to [`CHECK_TOL`] (1 + |bound|). A result that fails (or an iteration limit,
//!   a singular basis, or an infeasibility verdict within a hair of feasibility) is
//!   `Err(LpError::NotConverged)`, so callers can fall back to clarabel.
//!
//! * **Fast path**: a slot whose last LP ended optimal remembers that LP's cost and
//!   bounds and, for its final basis, N x_N and the reduced costs. The next LP in the
//!   slot with bitwise the same A, cost and bounds (the bound LPs of a sweep, where only
//!   b moves) keeps a dual feasible basis, so it only needs x_B = B^-1 (b - N x_N): if
//!   that is within its bounds, the result is certified (the same residual and bound
//!   checks) and returned without any pivot. Otherwise, in `resolve_b` (whose caller
//!   promises the same data), the dual simplex starts at once from that x_B and the
//!   cached reduced costs (they do not depend on b); elsewhere the full warm start
//!   above runs.
//!
//! The solver keeps copies of the last two distinct A matrices (column- and row-major;
//! a sweep alternates the max-force matrix and the bound LPs' one) and recognises a
//! matrix by bitwise comparison, so slots are warm across that alternation. All work
//! arrays are owned by the solver and sized once per problem shape (and per slot on its
//! first use), so a solve allocates nothing (errors excepted: their messages allocate).

use serde_json::json;

use super::{BoxLp, LpError, LpSolver, LpStatus};

/// Bound violation tolerated on a basic variable, relative: PRIMAL_TOL (1 + |bound|).
pub const PRIMAL_TOL: f64 = 1e-10;
/// Reduced-cost sign tolerance, relative to the cost scale: DUAL_TOL (1 + max |c_j|).
pub const DUAL_TOL: f64 = 1e-10;
/// Smallest |alpha| accepted as a pivot element in the ratio tests.
pub const PIVOT_TOL: f64 = 1e-9;
/// Final certification tolerance on A x = b (scaled, see module docs) and the bounds.
pub const CHECK_TOL: f64 = 1e-9;
/// An infeasibility verdict closer than this (scaled like `CHECK_TOL`) to feasibility
/// is not certified: the solve returns `NotConverged` instead.
pub const AMBIGUOUS_TOL: f64 = 1e-7;
/// Eta updates of B^-1 before it is recomputed from scratch.
pub const REFACTOR_EVERY: u32 = 32;
/// Consecutive degenerate pivots before switching to Bland's rule.
pub const DEGENERATE_LIMIT: usize = 25;
/// Slots 0..MAX_SLOTS keep warm-start state (a slot costs ~200 bytes until used, then
/// O(m^2 + n)); larger slot numbers always start cold.
pub const MAX_SLOTS: usize = 1 << 16;
/// Relative pivot size below which a basis is treated as singular.
const SINGULAR_TOL: f64 = 1e-11;

const BASIC: u8 = 0;
const AT_LOWER: u8 = 1;
const AT_UPPER: u8 = 2;
const AT_ZERO: u8 = 3;
const NONE: usize = usize::MAX;
/// Per bound state (indexed by it): the sign of the move that takes a non-basic
/// variable into the interior (+1 up from its lower bound, -1 down from its upper).
const TOWARD: [f64; 4] = [0.0, 1.0, -1.0, 0.0];

/// Counters for provenance and benchmarks.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct SimplexStats {
    pub solves: u64,
    /// Basis changes (bound flips not included).
    pub pivots: u64,
    /// Solves that needed no pivot at all.
    pub no_pivot: u64,
    /// Solves that started from the artificial basis.
    pub cold_starts: u64,
    /// From-scratch computations of B^-1.
    pub refactors: u64,
    /// Solves that returned an error.
    pub failures: u64,
}

/// Per-slot warm-start state: the basis, every variable's bound state and B^-1.
#[derive(Debug, Default)]
struct SlotState {
    valid: bool,
    /// The A generation `binv` was computed for.
    generation: u64,
    updates: u32,
    basis: Vec<usize>,
    status: Vec<u8>,
    art_sign: Vec<f64>,
    binv: Vec<f64>,
    /// Set after a certified optimum: the LP data (cost, bounds) it was solved with
    /// and, for its final basis, nx = N x_N and nabs_i = sum_j |A_ij x_j| over the
    /// non-basic columns. A later LP in this slot with the same A, cost and bounds
    /// needs only x_B = B^-1 (b - nx) (see `Simplex::fast_path`).
    cache_ok: bool,
    c_cost: Vec<f64>,
    c_lo: Vec<f64>,
    c_up: Vec<f64>,
    nx: Vec<f64>,
    nabs: Vec<f64>,
    /// x with basic entries 0 (non-basic ones at their bounds), and c_N^T x_N.
    x_nb: Vec<f64>,
    obj_nb: f64,
    /// The reduced costs d_j = c_j - c_B^T B^-1 A_j of the final basis (n + m; 0 on
    /// the basis). They do not depend on b, so a b-only re-solve whose x_B leaves its
    /// bounds starts the dual simplex from them (`Simplex::warm_dual`).
    d: Vec<f64>,
    /// DUAL_TOL (1 + max |c_j|) of the cached LP.
    dtol: f64,
    /// The fast path's data in fixed-width form (m <= LANES), set with the cache.
    packed: Packed,
}

/// Rows of the fixed-width fast path: models with up to this many dofs take it.
const LANES: usize = 8;

/// What the no-pivot re-solve reads for a basis, each array padded with zeros to
/// LANES rows so its loops have a fixed width (they vectorise, and the padding rows
/// stay exactly 0): B^-1 by columns, the basic columns B of A (0 for a basic
/// artificial, whose value then shows up as residual), nx = N x_N, nabs_i = sum over
/// non-basic j of |A_ij x_j|, and each basic variable's bounds widened by `ptol`.
#[derive(Debug, Clone, Default)]
struct Packed {
    binv_cols: [[f64; LANES]; LANES],
    b_cols: [[f64; LANES]; LANES],
    nx: [f64; LANES],
    nabs: [f64; LANES],
    lo: [f64; LANES],
    up: [f64; LANES],
}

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
fn eta_update(m: usize, binv: &mut [f64], col: &[f64], r: usize) {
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
fn mat_vec(m: usize, mat: &[f64], v: &[f64], out: &mut [f64]) {
    for i in 0..m {
        let row = &mat[i * m..(i + 1) * m];
        let mut acc = 0.0;
        for k in 0..m {
            acc += row[k] * v[k];
        }
        out[i] = acc;
    }
}

/// Bitwise equality of two slices (no early exit, so it vectorises).
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .fold(0u64, |acc, (x, y)| acc | (x.to_bits() ^ y.to_bits()))
            == 0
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
        } = src;
        (self.valid, self.generation, self.updates) = (*valid, *generation, *updates);
        (self.cache_ok, self.obj_nb, self.dtol) = (*cache_ok, *obj_nb, *dtol);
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
    fn shape(&mut self, m: usize, n: usize) {
        if self.basis.len() != m || self.status.len() != n + m {
            self.basis.resize(m, 0);
            self.status.resize(n + m, AT_LOWER);
            self.art_sign.resize(m, 1.0);
            self.binv.resize(m * m, 0.0);
            self.nx.resize(m, 0.0);
            self.nabs.resize(m, 0.0);
            self.valid = false;
            self.cache_ok = false;
        }
    }
}

/// Work arrays shared by all slots (sized n + m or m).
#[derive(Debug, Default)]
struct Work {
    x: Vec<f64>,
    d: Vec<f64>,
    lo: Vec<f64>,
    up: Vec<f64>,
    cost: Vec<f64>,
    alpha_row: Vec<f64>,
    /// Dual ratio test keys per column (kept by `Core::dual`): `toward` is TOWARD of
    /// the status for a movable non-basic column and 0 for basic or fixed ones;
    /// `free` is 1 for a movable non-basic column at zero (free variable), else 0.
    toward: Vec<f64>,
    free: Vec<f64>,
    y: Vec<f64>,
    col: Vec<f64>,
    rhs: Vec<f64>,
    /// x with the basic entries 0 (n), and N x_N and sum_j |A_ij x_j| over the
    /// non-basic structural columns (m): see `Core::nonbasic_products`.
    xn: Vec<f64>,
    nx: Vec<f64>,
    nabs: Vec<f64>,
    bmat: Vec<f64>,
}

/// Lanes of the dual ratio test's reductions.
const RATIO_LANES: usize = 4;

impl Work {
    /// Dual simplex ratio test (Harris, two passes) for the leaving row whose
    /// `alpha_row` holds row r of B^-1 [A I], its basic variable `below` its lower bound
    /// (else above its upper). Eligible q: key_q = max(toward_q s alpha_q, free_q
    /// |alpha_q|) > PIVOT_TOL, with s = -1 below and +1 above (the sign that moves x_p
    /// towards its bound; key_q is then |alpha_q|), and num_q = toward_q d_q. Pass 1:
    /// tmax = min (num_q + dtol) / key_q; pass 2: among eligible q with num_q / key_q
    /// <= tmax the largest key_q, ties to the smallest q (Bland: the smallest such q).
    /// The reductions run in RATIO_LANES independent lanes, so
    /// they vectorise; their combination is fixed, so the choice is deterministic.
    // Fixed-width index loops over lanes are the clearest form here.
    #[allow(clippy::needless_range_loop)]
    fn dual_ratio(&self, nt: usize, below: bool, dtol: f64, bland: bool) -> DualRatio {
        const L: usize = RATIO_LANES;
        let s_dir = if below { -1.0 } else { 1.0 };
        let (alpha, d) = (&self.alpha_row[..nt], &self.d[..nt]);
        let (toward, free) = (&self.toward[..nt], &self.free[..nt]);
        // (eligible, num, key) of one column; plain compares (no f64::max) so the
        // lanes compile to packed instructions. NaN in alpha is never eligible.
        #[inline(always)]
        fn key(a: f64, d: f64, t: f64, f: f64, s_dir: f64) -> (bool, f64, f64) {
            let (k1, k2) = (t * s_dir * a, f * a.abs());
            let k = if k1 > k2 { k1 } else { k2 };
            (k > PIVOT_TOL, t * d, k)
        }
        let full = nt / L * L;
        let lanes = || {
            alpha[..full]
                .chunks_exact(L)
                .zip(d[..full].chunks_exact(L))
                .zip(
                    toward[..full]
                        .chunks_exact(L)
                        .zip(free[..full].chunks_exact(L)),
                )
        };
        // Pass 1: per lane the smallest (num + dtol) / key, kept as a fraction.
        let (mut tn, mut td) = ([f64::INFINITY; L], [1.0f64; L]);
        let mut p1 = |l: usize, (ok, num, k): (bool, f64, f64)| {
            let relaxed = num + dtol;
            let better = ok & (relaxed * td[l] < tn[l] * k);
            tn[l] = if better { relaxed } else { tn[l] };
            td[l] = if better { k } else { td[l] };
        };
        for ((a, dj), (t, f)) in lanes() {
            for l in 0..L {
                p1(l, key(a[l], dj[l], t[l], f[l], s_dir));
            }
        }
        for j in full..nt {
            p1(j - full, key(alpha[j], d[j], toward[j], free[j], s_dir));
        }
        let (mut t_num, mut t_den) = (f64::INFINITY, 1.0);
        for l in 0..L {
            if tn[l] * t_den < t_num * td[l] {
                (t_num, t_den) = (tn[l], td[l]);
            }
        }
        if !t_num.is_finite() {
            return DualRatio::NoneEligible;
        }
        // Reduced costs that drifted past -dtol would make tmax negative.
        let tmax = (t_num / t_den).max(0.0);
        // Pass 2: per lane the largest key (Bland: the first) within tmax.
        let (mut bk, mut bq) = ([0.0f64; L], [usize::MAX; L]);
        let mut p2 = |l: usize, j: usize, (ok, num, k): (bool, f64, f64)| {
            let num = if num > 0.0 { num } else { 0.0 };
            let within = ok & (num <= tmax * k);
            let take = within
                & if bland {
                    bq[l] == usize::MAX
                } else {
                    k > bk[l]
                };
            bk[l] = if take { k } else { bk[l] };
            bq[l] = if take { j } else { bq[l] };
        };
        for (c, ((a, dj), (t, f))) in lanes().enumerate() {
            for l in 0..L {
                p2(l, c * L + l, key(a[l], dj[l], t[l], f[l], s_dir));
            }
        }
        for j in full..nt {
            p2(j - full, j, key(alpha[j], d[j], toward[j], free[j], s_dir));
        }
        let (mut q, mut piv) = (usize::MAX, 0.0);
        for l in 0..L {
            let take = if bland {
                bq[l] < q
            } else {
                bk[l] > piv || (bk[l] == piv && bq[l] < q)
            };
            if bq[l] != usize::MAX && take {
                (q, piv) = (bq[l], bk[l]);
            }
        }
        if q == usize::MAX {
            return DualRatio::NoPivot;
        }
        let (_, num, _) = key(alpha[q], d[q], toward[q], free[q], s_dir);
        DualRatio::Enter {
            q,
            step: num.max(0.0) / piv,
        }
    }
}

/// What the dual ratio test found.
enum DualRatio {
    /// q enters; the dual step is `step`.
    Enter { q: usize, step: f64 },
    /// No column can enter: the LP is infeasible.
    NoneEligible,
    /// Pass 2 found nothing within pass 1's bound (only through round-off).
    NoPivot,
}

/// A copy of a constraint matrix (column-major) and its generation number.
#[derive(Debug, Default)]
struct CachedA {
    a: Vec<f64>,
    /// A row-major (at[i n + j] = A_ij), for the vectorised row products
    /// y^T A and rho^T A.
    at: Vec<f64>,
    m: usize,
    n: usize,
    generation: u64,
    /// The generation of the cached matrix of the same shape seen just before this
    /// one (else 0), and the columns in which the two differ: a basis built for `base`
    /// is brought to this matrix by column updates instead of a refactorisation
    /// (`Core::adopt_columns`).
    base: u64,
    changed: Vec<usize>,
}

/// The dense bounded-variable revised simplex (see the module docs).
#[derive(Debug, Default)]
pub struct Simplex {
    m: usize,
    n: usize,
    /// The last two distinct A matrices seen (a sweep alternates between the
    /// max-force matrix and the bound LPs' fixed one), each with a generation number;
    /// a slot's B^-1 is reused only if it was built for the same generation.
    a_cache: [CachedA; 2],
    /// Index into `a_cache` of the most recently used entry.
    a_recent: usize,
    a_generation: u64,
    slots: Vec<SlotState>,
    scratch: SlotState,
    w: Work,
    stats: SimplexStats,
}

impl Simplex {
    pub fn new() -> Self {
        Self::default()
    }

    /// Counters since creation (or the last `reset_stats`).
    pub fn stats(&self) -> SimplexStats {
        self.stats
    }

    pub fn reset_stats(&mut self) {
        self.stats = SimplexStats::default();
    }

    /// Forgets every slot's basis, so the next solves start cold.
    pub fn reset_slots(&mut self) {
        for s in &mut self.slots {
            s.valid = false;
        }
    }

    fn set_shape(&mut self, m: usize, n: usize) {
        if self.m == m && self.n == n && self.w.x.len() == n + m {
            return;
        }
        self.m = m;
        self.n = n;
        let nt = n + m;
        let w = &mut self.w;
        for v in [
            &mut w.x,
            &mut w.d,
            &mut w.lo,
            &mut w.up,
            &mut w.cost,
            &mut w.alpha_row,
            &mut w.toward,
            &mut w.free,
        ] {
            v.clear();
            v.resize(nt, 0.0);
        }
        w.xn.clear();
        w.xn.resize(n, 0.0);
        for v in [&mut w.y, &mut w.col, &mut w.rhs, &mut w.nx, &mut w.nabs] {
            v.clear();
            v.resize(m, 0.0);
        }
        w.bmat.clear();
        w.bmat.resize(m * m, 0.0);
    }

    /// The generation of `a` (m x n, column-major), caching a copy if it is new.
    fn generation_of(&mut self, a: &[f64], m: usize, n: usize) -> Result<u64, LpError> {
        for k in [self.a_recent, 1 - self.a_recent] {
            let e = &self.a_cache[k];
            if e.generation != 0 && e.m == m && e.n == n && same_bits(&e.a, a) {
                self.a_recent = k;
                return Ok(e.generation);
            }
        }
        if a.iter().any(|v| !v.is_finite()) {
            return Err(LpError::NotConverged(
                "A contains a non-finite value".into(),
            ));
        }
        // The base for column updates: the cached matrix of the same shape, the most
        // recent first (a sweep's max-force matrices differ from one direction to the
        // next in their last column only).
        let k = 1 - self.a_recent;
        let (mut changed, mut base) = (std::mem::take(&mut self.a_cache[k].changed), 0);
        changed.clear();
        let same_shape = [self.a_recent, k].into_iter().find(|&c| {
            let e = &self.a_cache[c];
            e.generation != 0 && (e.m, e.n) == (m, n)
        });
        if let Some(b) = same_shape {
            let old = &self.a_cache[b].a;
            for j in 0..n {
                if !same_bits(&old[j * m..(j + 1) * m], &a[j * m..(j + 1) * m]) {
                    changed.push(j);
                }
            }
            base = self.a_cache[b].generation;
        }
        self.a_generation += 1;
        let e = &mut self.a_cache[k];
        (e.changed, e.base) = (changed, base);
        e.a.clear();
        e.a.extend_from_slice(a);
        e.at.clear();
        e.at.resize(m * n, 0.0);
        for j in 0..n {
            for i in 0..m {
                e.at[i * n + j] = a[j * m + i];
            }
        }
        (e.m, e.n, e.generation) = (m, n, self.a_generation);
        self.a_recent = k;
        Ok(self.a_generation)
    }

    /// The full solve; `try_fast` = false when the caller has just tried (and
    /// failed) the no-pivot path for this LP.
    fn solve_inner(
        &mut self,
        slot: usize,
        try_fast: bool,
        lp: &BoxLp<'_>,
        x_out: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        lp.check()?;
        let (m, n) = lp.a.shape();
        if x_out.len() != n {
            return Err(LpError::Dimensions(format!(
                "x has length {}, A has {n} columns",
                x_out.len()
            )));
        }
        self.set_shape(m, n);
        let a = lp.a.as_slice();
        let generation = self.generation_of(a, m, n)?;
        if try_fast
            && slot < MAX_SLOTS
            && slot < self.slots.len()
            && self.slots[slot].cache_ok
            && let Some(st) = self.fast_path(slot, generation, lp, x_out)
        {
            self.stats.solves += 1;
            self.stats.no_pivot += 1;
            return Ok(st);
        }
        // One pass: copy bounds and costs, check them (NaN, infinite cost, empty box).
        let w = &mut self.w;
        let (mut bad, mut empty, mut cmax) = (false, false, 0.0f64);
        for j in 0..n {
            let (lo, up, c) = (lp.lower[j], lp.upper[j], lp.cost[j]);
            bad |= lo.is_nan() || up.is_nan() || !c.is_finite();
            empty |= lo > up || lo == f64::INFINITY || up == -f64::INFINITY;
            cmax = cmax.max(c.abs());
            w.lo[j] = lo;
            w.up[j] = up;
            w.cost[j] = c;
        }
        bad |= lp.b.iter().any(|v| !v.is_finite());
        if bad {
            return Err(LpError::NotConverged(
                "b, cost or bounds contain NaN or an infinite value".into(),
            ));
        }
        if empty {
            return Ok(LpStatus::Infeasible);
        }
        for i in n..n + m {
            w.lo[i] = 0.0;
            w.up[i] = 0.0;
            w.cost[i] = 0.0;
        }
        let w = &mut self.w;
        let s = if slot < MAX_SLOTS {
            if self.slots.len() <= slot {
                self.slots.resize_with(slot + 1, SlotState::default);
            }
            &mut self.slots[slot]
        } else {
            self.scratch.valid = false;
            &mut self.scratch
        };
        s.shape(m, n);
        let mut core = Core {
            m,
            n,
            a,
            at: &self.a_cache[self.a_recent].at,
            b: lp.b,
            cost_lp: lp.cost,
            s,
            w,
            dtol: DUAL_TOL * (1.0 + cmax),
            iters: 0,
            max_iters: 50 * (n + m) + 500,
            pivots: 0,
            refactors: 0,
            rhs_fresh: false,
        };
        let e = &self.a_cache[self.a_recent];
        let result = core.run_all(generation, (e.base, &e.changed), x_out);
        let (pivots, refactors, dtol) = (core.pivots, core.refactors, core.dtol);
        self.count(pivots, refactors);
        let optimal = matches!(result, Ok((LpStatus::Optimal { .. }, _)));
        if slot < MAX_SLOTS {
            let s = &mut self.slots[slot];
            s.cache_ok = optimal;
            if optimal {
                store_cache(s, lp, &self.w, dtol);
            }
        }
        match &result {
            Ok((_, was_cold)) => {
                if *was_cold {
                    self.stats.cold_starts += 1;
                }
            }
            Err(_) => {
                self.stats.failures += 1;
                if slot < MAX_SLOTS {
                    self.slots[slot].valid = false;
                }
            }
        }
        result.map(|(st, _)| st)
    }
}

impl Simplex {
    /// Counts one solve with its pivots and refactorisations.
    fn count(&mut self, pivots: u64, refactors: u64) {
        self.stats.solves += 1;
        self.stats.pivots += pivots;
        self.stats.refactors += refactors;
        if pivots == 0 {
            self.stats.no_pivot += 1;
        }
    }

    /// A re-solve in `slot` with the same A (generation), cost and bounds as the
    /// slot's last certified optimum (checked bitwise here); see `rhs_only_path`.
    fn fast_path(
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
        self.rhs_only_path(slot, lp, x_out)
    }

    /// Whether `slot` holds a certified optimum whose basis the fast path may reuse.
    fn reusable(&self, slot: usize) -> bool {
        self.slots.get(slot).is_some_and(|s| {
            s.cache_ok && s.valid && s.updates < REFACTOR_EVERY && s.basis.len() == self.m
        })
    }

    /// The no-pivot re-solve, for a slot whose last LP (a certified optimum) had the
    /// same A, cost and bounds as `lp` (the caller has made sure): that basis is still
    /// dual feasible, so if x_B = B^-1 (b - nx) is within its bounds it is optimal. It
    /// is certified like every result (|A x - b| with A x = B x_B + nx, and the bounds
    /// of x_B) and written to x_out. None means the full path must run (x_B
    /// infeasible, check failed); nothing is modified then.
    fn rhs_only_path(
        &mut self,
        slot: usize,
        lp: &BoxLp<'_>,
        x_out: &mut [f64],
    ) -> Option<LpStatus> {
        if !self.reusable(slot) || lp.b.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let (m, n) = (self.m, self.n);
        let s = &self.slots[slot];
        let w = &mut self.w;
        if m <= LANES {
            let xb = packed_numeric(&s.packed, lp.b)?;
            w.col[..m].copy_from_slice(&xb[..m]);
        } else if !fast_numeric_dyn(s, w, lp, m, n) {
            return None;
        }
        x_out.copy_from_slice(&s.x_nb);
        let mut objective = s.obj_nb;
        for (&j, &v) in s.basis.iter().zip(&w.col[..m]) {
            if j < n {
                x_out[j] = v;
                objective += lp.cost[j] * v;
            }
        }
        Some(LpStatus::Optimal { objective })
    }

    /// `LpSolver::resolve_b` (see there for the caller's promise). Tries, without
    /// comparing the LP data, the no-pivot path on `slot`'s own basis, then on `seed`'s
    /// (adopting it on success); otherwise the warm dual simplex from `slot`'s basis or,
    /// if it has none, from `seed`'s (copied); the full `solve` if that fails too.
    pub fn resolve_b(
        &mut self,
        slot: usize,
        seed: Option<usize>,
        lp: &BoxLp<'_>,
        x_out: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        let (m, n) = lp.a.shape();
        let mut try_fast = true;
        if m == self.m && n == self.n && x_out.len() == n && lp.check().is_ok() {
            debug_assert!(
                !self.reusable(slot) || self.same_data(slot, lp),
                "resolve_b: slot {slot} was last solved with other A, cost or bounds"
            );
            if let Some(st) = self.rhs_only_path(slot, lp, x_out) {
                self.stats.solves += 1;
                self.stats.no_pivot += 1;
                return Ok(st);
            }
            if let Some(from) = seed.filter(|&k| k != slot && k < MAX_SLOTS && slot < MAX_SLOTS)
                && self.reusable(from)
            {
                debug_assert!(self.same_data(from, lp), "resolve_b: seed {from} differs");
                let own = self.slots.get(slot).is_some_and(|s| s.valid);
                let adopted = self.rhs_only_path(from, lp, x_out);
                if adopted.is_some() || !own {
                    if self.slots.len() <= slot {
                        self.slots.resize_with(slot + 1, SlotState::default);
                    }
                    let (src, dst) = if from < slot {
                        let (a, b) = self.slots.split_at_mut(slot);
                        (&a[from], &mut b[0])
                    } else {
                        let (a, b) = self.slots.split_at_mut(from);
                        (&b[0], &mut a[slot])
                    };
                    dst.clone_from(src);
                }
                if let Some(st) = adopted {
                    self.stats.solves += 1;
                    self.stats.no_pivot += 1;
                    return Ok(st);
                }
            }
            // The no-pivot path has failed on `slot`'s basis (its own, or the seed's
            // just copied), if it holds one: the dual simplex starts from there.
            if let Some(result) = self.warm_dual(slot, lp, x_out) {
                return Ok(result);
            }
            try_fast = !self.reusable(slot);
        }
        self.solve_inner(slot, try_fast, lp, x_out)
    }

    /// The b-only re-solve when `slot`'s own basis (a certified optimum for the same
    /// A, cost and bounds, as `resolve_b`'s caller promises) put x_B = B^-1 (b - nx)
    /// out of bounds: the basis is still dual feasible with the cached reduced costs
    /// (d = c - A^T B^-T c_B does not involve b), so the dual simplex starts at once,
    /// without `solve_inner`'s data checks and from-scratch evaluation. The result is
    /// certified like every other. None (the full solve must run) if the slot's
    /// matrix is no longer cached, or if the dual simplex fails or finds the LP
    /// infeasible: the full solve then rechecks from a fresh evaluation.
    fn warm_dual(&mut self, slot: usize, lp: &BoxLp<'_>, x_out: &mut [f64]) -> Option<LpStatus> {
        let (m, n) = (self.m, self.n);
        if !self.reusable(slot) {
            return None;
        }
        let s = &mut self.slots[slot];
        let e = self
            .a_cache
            .iter()
            .find(|e| e.generation == s.generation && e.m == m && e.n == n)?;
        let w = &mut self.w;
        w.lo[..n].copy_from_slice(lp.lower);
        w.up[..n].copy_from_slice(lp.upper);
        w.cost[..n].copy_from_slice(lp.cost);
        for v in [&mut w.lo, &mut w.up, &mut w.cost] {
            v[n..].fill(0.0);
        }
        // Non-basic x at their bounds (artificials at 0) with the slot's products
        // (N x_N and its absolute sums), then x_B = B^-1 (b - nx).
        w.x[..n].copy_from_slice(&s.x_nb);
        w.x[n..].fill(0.0);
        w.xn[..n].copy_from_slice(&s.x_nb);
        w.nx[..m].copy_from_slice(&s.nx);
        w.nabs[..m].copy_from_slice(&s.nabs);
        for ((r, b), nx) in w.rhs.iter_mut().zip(lp.b).zip(&s.nx) {
            *r = b - nx;
        }
        for i in 0..m {
            let row = &s.binv[i * m..(i + 1) * m];
            w.x[s.basis[i]] = row.iter().zip(&w.rhs).map(|(p, r)| p * r).sum();
        }
        w.d.copy_from_slice(&s.d);
        let mut core = Core {
            m,
            n,
            a: &e.a,
            at: &e.at,
            b: lp.b,
            cost_lp: lp.cost,
            dtol: s.dtol,
            s,
            w,
            iters: 0,
            max_iters: 50 * (n + m) + 500,
            pivots: 0,
            refactors: 0,
            // rhs, the products and x_B are those of the slot's basis (the dual
            // simplex keeps them up to date: `Core::exchange_products`).
            rhs_fresh: true,
        };
        let end = core.dual();
        let result = match end {
            Ok(End::Optimal) => core.certify(x_out).ok(),
            _ => None,
        };
        let (pivots, refactors, dtol) = (core.pivots, core.refactors, core.dtol);
        let s = &mut self.slots[slot];
        s.cache_ok = result.is_some();
        // After an error or a failed check B^-1 may be unusable (a failed
        // refactorisation): the full solve then starts cold.
        s.valid &= result.is_some() || matches!(end, Ok(End::Infeasible));
        let objective = result?;
        store_basis_cache(s, lp, &self.w, dtol);
        self.count(pivots, refactors);
        Some(LpStatus::Optimal { objective })
    }

    /// Whether `slot`'s cached LP data (A generation, cost, bounds) is bitwise `lp`'s.
    fn same_data(&self, slot: usize, lp: &BoxLp<'_>) -> bool {
        let s = &self.slots[slot];
        self.a_cache
            .iter()
            .any(|e| e.generation == s.generation && same_bits(&e.a, lp.a.as_slice()))
            && same_bits(&s.c_cost, lp.cost)
            && same_bits(&s.c_lo, lp.lower)
            && same_bits(&s.c_up, lp.upper)
    }
}

/// The fast path's arithmetic for m <= LANES on the packed basis data: x_B = B^-1
/// (b - nx), its bounds, and the residual check |B x_B + nx - b| <= CHECK_TOL (1 + |b|
/// + max_i sum_j |A_ij x_j|). None if x_B leaves its bounds or the check fails.
// Fixed-width index loops are the clearest form here, and they vectorise.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn packed_numeric(p: &Packed, b: &[f64]) -> Option<[f64; LANES]> {
    let m = b.len();
    let mut bv = [0.0f64; LANES];
    bv[..m].copy_from_slice(b);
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
    let mut ok = true;
    for i in 0..LANES {
        ok &= xb[i] >= p.lo[i] && xb[i] <= p.up[i];
    }
    if !ok {
        return None;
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
    let (mut bmax, mut smax, mut rmax) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..LANES {
        bmax = bmax.max(bv[i].abs());
        smax = smax.max(sc[i]);
        rmax = rmax.max(res[i].abs());
    }
    (rmax <= CHECK_TOL * (1.0 + bmax + smax)).then_some(xb)
}

/// `packed_numeric` for any m, with x_B left in `w.col`; false if the fast path fails.
fn fast_numeric_dyn(s: &SlotState, w: &mut Work, lp: &BoxLp<'_>, m: usize, n: usize) -> bool {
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
    let bmax = lp.b.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
    let smax = w.rhs.iter().fold(0.0f64, |acc, v| acc.max(*v));
    let rmax = w.y.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
    !(rmax.is_nan() || rmax > CHECK_TOL * (1.0 + bmax + smax))
}

impl Simplex {
    /// The slot's current basis as an affine function of a right-hand-side scale:
    /// with b = alpha b1 (b1 = `lp.b`) and the non-basic x_N at their bounds,
    /// x_B(alpha) = p + alpha u, u = B^-1 b1, p = -B^-1 N x_N, and the objective is
    /// v(alpha) = v0 + alpha v1. Fills `rows` with (p_i, u_i, lower_i, upper_i) per basic
    /// row and returns (v0, v1); None if the slot holds no valid basis for `lp`'s shape.
    /// Used by the parametric bound curves (`super::parametric`).
    pub fn affine_basis(
        &self,
        slot: usize,
        lp: &BoxLp<'_>,
        rows: &mut Vec<[f64; 4]>,
    ) -> Option<(f64, f64)> {
        let (m, n) = lp.a.shape();
        let s = if slot < MAX_SLOTS {
            self.slots.get(slot)?
        } else {
            &self.scratch
        };
        if !s.valid || s.basis.len() != m || s.status.len() != n + m || lp.check().is_err() {
            return None;
        }
        let a = lp.a.as_slice();
        // nb = N x_N (structural non-basic columns; artificials are fixed at 0).
        let mut nb = [0.0f64; 128];
        let mut nb_vec;
        let nb: &mut [f64] = if m <= nb.len() {
            &mut nb[..m]
        } else {
            nb_vec = vec![0.0; m];
            &mut nb_vec
        };
        let mut v0 = 0.0;
        for j in 0..n {
            let v = match s.status[j] {
                BASIC => continue,
                AT_LOWER => lp.lower[j],
                AT_UPPER => lp.upper[j],
                _ => 0.0,
            };
            v0 += lp.cost[j] * v;
            if v != 0.0 {
                for (acc, aij) in nb.iter_mut().zip(&a[j * m..(j + 1) * m]) {
                    *acc += aij * v;
                }
            }
        }
        rows.clear();
        let mut v1 = 0.0;
        for i in 0..m {
            let row = &s.binv[i * m..(i + 1) * m];
            let u: f64 = row.iter().zip(lp.b).map(|(p, b)| p * b).sum();
            let p: f64 = -row.iter().zip(nb.iter()).map(|(p, x)| p * x).sum::<f64>();
            let j = s.basis[i];
            let (lo, up, c) = if j < n {
                (lp.lower[j], lp.upper[j], lp.cost[j])
            } else {
                (0.0, 0.0, 0.0)
            };
            v0 += c * p;
            v1 += c * u;
            rows.push([p, u, lo, up]);
        }
        Some((v0, v1))
    }
}

/// Records the LP data (cost, bounds) of a certified optimum and, for its final
/// basis, the fast path's cache (`store_basis_cache`).
fn store_cache(s: &mut SlotState, lp: &BoxLp<'_>, w: &Work, dtol: f64) {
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
/// the dual tolerance, from the work arrays of the solve that ended there (its
/// certification formed them: `Core::nonbasic_products`).
fn store_basis_cache(s: &mut SlotState, lp: &BoxLp<'_>, w: &Work, dtol: f64) {
    let m = s.basis.len();
    let n = lp.cost.len();
    s.nx.clear();
    s.nx.extend_from_slice(&w.nx[..m]);
    s.nabs.clear();
    s.nabs.extend_from_slice(&w.nabs[..m]);
    s.x_nb.clear();
    s.x_nb.extend_from_slice(&w.xn[..n]);
    s.d.clear();
    s.d.extend_from_slice(&w.d[..n + m]);
    s.dtol = dtol;
    s.obj_nb = lp.cost.iter().zip(&s.x_nb).map(|(c, x)| c * x).sum();
    if m <= LANES {
        pack(s, lp);
    }
}

/// Fills `s.packed` from the slot's basis, B^-1 and fast-path cache (m <= LANES).
fn pack(s: &mut SlotState, lp: &BoxLp<'_>) {
    let (m, n) = lp.a.shape();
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
        } else {
            p.lo[k] = -ptol(0.0);
            p.up[k] = ptol(0.0);
        }
    }
    p.nx[..m].copy_from_slice(&s.nx);
    p.nabs[..m].copy_from_slice(&s.nabs);
}

impl LpSolver for Simplex {
    fn solve(&mut self, slot: usize, lp: &BoxLp<'_>, x: &mut [f64]) -> Result<LpStatus, LpError> {
        self.solve_inner(slot, true, lp, x)
    }

    fn resolve_b(
        &mut self,
        slot: usize,
        seed: Option<usize>,
        lp: &BoxLp<'_>,
        x: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        Simplex::resolve_b(self, slot, seed, lp, x)
    }

    fn describe(&self) -> serde_json::Value {
        json!({
            "name": "simplex",
            "method": "dense bounded-variable revised simplex, explicit basis inverse, \
                       per-slot warm start (no-pivot fast path when only b changed, dual \
                       simplex when the basis stays dual feasible, primal otherwise), \
                       two-phase cold start, Bland's rule after degenerate stalls",
            "primal_tol": PRIMAL_TOL,
            "dual_tol": DUAL_TOL,
            "pivot_tol": PIVOT_TOL,
            "check_tol": CHECK_TOL,
            "refactor_every": REFACTOR_EVERY,
        })
    }
}

/// How the simplex loops ended.
#[derive(Debug, Clone, Copy, PartialEq)]
enum End {
    Optimal,
    Infeasible,
    Unbounded,
    /// Warm basis is neither primal nor dual feasible (only from `run`).
    NeedCold,
}

fn not_converged(msg: &str) -> LpError {
    LpError::NotConverged(format!("simplex: {msg}"))
}

#[inline]
fn ptol(bound: f64) -> f64 {
    PRIMAL_TOL * (1.0 + bound.abs())
}

/// One solve's view of the data, the slot state and the work arrays.
struct Core<'a> {
    m: usize,
    n: usize,
    a: &'a [f64],
    /// A row-major.
    at: &'a [f64],
    b: &'a [f64],
    cost_lp: &'a [f64],
    s: &'a mut SlotState,
    w: &'a mut Work,
    dtol: f64,
    iters: usize,
    max_iters: usize,
    pivots: u64,
    refactors: u64,
    /// `w.rhs` = b - N x_N for the current non-basic values (set by `evaluate` and
    /// `compute_xb`, cleared when a simplex loop moves a non-basic variable).
    rhs_fresh: bool,
}

impl Core<'_> {
    /// Warm start if possible, else cold; then certify. Returns (status, was_cold).
    /// `base`: the generation of the matrix `generation`'s differs from in a few
    /// columns, and those columns (see `CachedA`).
    fn run_all(
        &mut self,
        generation: u64,
        base: (u64, &[usize]),
        x_out: &mut [f64],
    ) -> Result<(LpStatus, bool), LpError> {
        let mut cold = !self.s.valid;
        let adopted = !cold
            && self.s.generation != generation
            && self.s.generation == base.0
            && self.adopt_columns(base.1);
        if !cold
            && !adopted
            && (self.s.generation != generation || self.s.updates >= REFACTOR_EVERY)
            && !self.refactor()
        {
            cold = true;
        }
        self.s.generation = generation;
        let mut end = End::NeedCold;
        if !cold {
            self.s.valid = true;
            end = self.run(false)?;
        }
        if end == End::NeedCold {
            cold = true;
            self.cold_init();
            self.s.valid = true;
            end = self.run(true)?;
        }
        match end {
            End::Optimal => {
                let objective = self.certify(x_out)?;
                Ok((LpStatus::Optimal { objective }, cold))
            }
            End::Infeasible => Ok((LpStatus::Infeasible, cold)),
            End::Unbounded => Ok((LpStatus::Unbounded, cold)),
            End::NeedCold => Err(not_converged("no starting basis")),
        }
    }

    fn tick(&mut self) -> Result<(), LpError> {
        self.iters += 1;
        if self.iters > self.max_iters {
            Err(not_converged("iteration limit"))
        } else {
            Ok(())
        }
    }

    /// The bound state a non-basic variable takes by default.
    fn default_status(lo: f64, up: f64) -> u8 {
        if lo.is_finite() {
            AT_LOWER
        } else if up.is_finite() {
            AT_UPPER
        } else {
            AT_ZERO
        }
    }

    /// Basis = the artificials (fixed to [0, 0]), B^-1 = diag(s).
    fn cold_init(&mut self) {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&mut *self.s, &mut *self.w);
        for j in 0..n {
            s.status[j] = Self::default_status(w.lo[j], w.up[j]);
        }
        s.binv.fill(0.0);
        for i in 0..m {
            s.basis[i] = n + i;
            s.status[n + i] = BASIC;
            s.art_sign[i] = 1.0;
            s.binv[i * m + i] = 1.0;
        }
        s.updates = 0;
    }

    /// B^-1 from scratch (Gauss-Jordan, partial pivoting); false if B is singular.
    fn refactor(&mut self) -> bool {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&mut *self.s, &mut *self.w);
        let bmat = &mut w.bmat;
        for k in 0..m {
            let j = s.basis[k];
            for i in 0..m {
                bmat[i * m + k] = if j < n {
                    self.a[j * m + i]
                } else if i == j - n {
                    s.art_sign[i]
                } else {
                    0.0
                };
            }
        }
        let binv = &mut s.binv;
        binv.fill(0.0);
        for i in 0..m {
            binv[i * m + i] = 1.0;
        }
        let bmax = bmat.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
        for k in 0..m {
            let mut p = k;
            let mut best = bmat[k * m + k].abs();
            for i in k + 1..m {
                let v = bmat[i * m + k].abs();
                if v > best {
                    best = v;
                    p = i;
                }
            }
            if best.is_nan() || best <= SINGULAR_TOL * bmax {
                return false;
            }
            if p != k {
                for c in 0..m {
                    bmat.swap(p * m + c, k * m + c);
                    binv.swap(p * m + c, k * m + c);
                }
            }
            let inv = 1.0 / bmat[k * m + k];
            for c in 0..m {
                bmat[k * m + c] *= inv;
                binv[k * m + c] *= inv;
            }
            for i in 0..m {
                if i == k {
                    continue;
                }
                let f = bmat[i * m + k];
                if f != 0.0 {
                    for c in 0..m {
                        bmat[i * m + c] -= f * bmat[k * m + c];
                        binv[i * m + c] -= f * binv[k * m + c];
                    }
                }
            }
        }
        s.updates = 0;
        self.refactors += 1;
        true
    }

    /// The warm-start hot path in two passes over the columns: puts non-basic x_j at
    /// existing bounds (repairing states whose bound became infinite), forms
    /// rhs = b - N x_N, x_B = B^-1 rhs, y^T = c_B^T B^-1 and d, and returns
    /// (x_B violates a bound, some d_j has the wrong sign).
    fn evaluate(&mut self) -> (bool, bool) {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&mut *self.s, &mut *self.w);
        for j in 0..n + m {
            let mut st = s.status[j];
            if st == BASIC {
                continue;
            }
            let (lo, up) = (w.lo[j], w.up[j]);
            let ok = match st {
                AT_LOWER => lo.is_finite(),
                AT_UPPER => up.is_finite(),
                _ => !lo.is_finite() && !up.is_finite(),
            };
            if !ok {
                st = Self::default_status(lo, up);
                s.status[j] = st;
            }
            let v = match st {
                AT_LOWER => lo,
                AT_UPPER => up,
                _ => 0.0,
            };
            w.x[j] = v;
        }
        self.nonbasic_products();
        let (s, w) = (&mut *self.s, &mut *self.w);
        let mut pinf = false;
        w.y.fill(0.0);
        for i in 0..m {
            let row = &s.binv[i * m..(i + 1) * m];
            let v: f64 = row.iter().zip(&w.rhs).map(|(p, r)| p * r).sum();
            let jb = s.basis[i];
            w.x[jb] = v;
            let (lo, up) = (w.lo[jb], w.up[jb]);
            pinf |= v < lo - ptol(lo) || v > up + ptol(up);
            let cb = w.cost[jb];
            if cb != 0.0 {
                for (yk, p) in w.y.iter_mut().zip(row) {
                    *yk += cb * p;
                }
            }
        }
        let mut dinf = false;
        let dtol = self.dtol;
        Self::row_combination(self.at, n, &w.y, &mut w.d);
        for j in 0..n + m {
            let st = s.status[j];
            if st == BASIC {
                w.d[j] = 0.0;
                continue;
            }
            let d = if j < n {
                w.cost[j] - w.d[j]
            } else {
                w.cost[j] - s.art_sign[j - n] * w.y[j - n]
            };
            w.d[j] = d;
            if w.lo[j] != w.up[j] {
                dinf |= match st {
                    AT_LOWER => d < -dtol,
                    AT_UPPER => d > dtol,
                    _ => d.abs() > dtol,
                };
            }
        }
        self.rhs_fresh = true;
        (pinf, dinf)
    }

    /// Non-basic x_j at their bounds.
    fn set_nonbasic_values(&mut self) {
        let (s, w) = (&*self.s, &mut *self.w);
        for j in 0..self.n + self.m {
            match s.status[j] {
                AT_LOWER => w.x[j] = w.lo[j],
                AT_UPPER => w.x[j] = w.up[j],
                AT_ZERO => w.x[j] = 0.0,
                _ => {}
            }
        }
    }

    /// x_B = B^-1 (b - N x_N).
    fn compute_xb(&mut self) {
        self.nonbasic_products();
        let m = self.m;
        let (s, w) = (&*self.s, &mut *self.w);
        for i in 0..m {
            let row = &s.binv[i * m..(i + 1) * m];
            let v: f64 = row.iter().zip(&w.rhs).map(|(p, r)| p * r).sum();
            w.x[s.basis[i]] = v;
        }
        self.rhs_fresh = true;
    }

    /// From the non-basic values in x: xn = x with the basic entries 0, nx = A xn,
    /// nabs_i = sum_j |A_ij xn_j| (structural columns) and rhs = b - N x_N (the
    /// artificials included). One dense pass over A by rows, four columns at a
    /// time, so it vectorises and needs no branch per column.
    fn nonbasic_products(&mut self) {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&*self.s, &mut *self.w);
        let xn = &mut w.xn[..n];
        xn.copy_from_slice(&w.x[..n]);
        for &j in &s.basis {
            if j < n {
                xn[j] = 0.0;
            }
        }
        for i in 0..m {
            let row = &self.at[i * n..(i + 1) * n];
            let (mut acc, mut abs) = ([0.0f64; 4], [0.0f64; 4]);
            let (rows4, xs4) = (row.chunks_exact(4), xn.chunks_exact(4));
            let (row_rest, x_rest) = (rows4.remainder(), xs4.remainder());
            for (r, x) in rows4.zip(xs4) {
                for k in 0..4 {
                    let t = r[k] * x[k];
                    acc[k] += t;
                    abs[k] += t.abs();
                }
            }
            for (a, x) in row_rest.iter().zip(x_rest) {
                let t = a * x;
                acc[0] += t;
                abs[0] += t.abs();
            }
            let nx = (acc[0] + acc[1]) + (acc[2] + acc[3]);
            w.nx[i] = nx;
            w.nabs[i] = (abs[0] + abs[1]) + (abs[2] + abs[3]);
            w.rhs[i] = self.b[i] - nx;
        }
        for i in 0..m {
            let v = w.x[n + i];
            if s.status[n + i] != BASIC && v != 0.0 {
                w.rhs[i] -= s.art_sign[i] * v;
            }
        }
    }

    /// y^T = c_B^T B^-1 and d_j = c_j - y^T A_j (d = 0 on the basis).
    fn compute_duals(&mut self) {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&*self.s, &mut *self.w);
        w.y.fill(0.0);
        for i in 0..m {
            let cb = w.cost[s.basis[i]];
            if cb != 0.0 {
                let row = &s.binv[i * m..(i + 1) * m];
                for (yk, p) in w.y.iter_mut().zip(row) {
                    *yk += cb * p;
                }
            }
        }
        Self::row_combination(self.at, n, &w.y, &mut w.d);
        for j in 0..n {
            w.d[j] = if s.status[j] == BASIC {
                0.0
            } else {
                w.cost[j] - w.d[j]
            };
        }
        for i in 0..m {
            let j = n + i;
            w.d[j] = if s.status[j] == BASIC {
                0.0
            } else {
                w.cost[j] - s.art_sign[i] * w.y[i]
            };
        }
    }

    /// out[j] = sum_i v_i A_ij for the structural columns (row-major sweep over A,
    /// vectorised across j).
    #[inline]
    fn row_combination(at: &[f64], n: usize, v: &[f64], out: &mut [f64]) {
        out[..n].fill(0.0);
        for (i, &vi) in v.iter().enumerate() {
            if vi != 0.0 {
                let row = &at[i * n..(i + 1) * n];
                for (o, a) in out[..n].iter_mut().zip(row) {
                    *o += vi * a;
                }
            }
        }
    }

    /// col = B^-1 A_q.
    fn ftran(&mut self, q: usize) {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&*self.s, &mut *self.w);
        if q < n {
            let aq = &self.a[q * m..(q + 1) * m];
            with_const_m!(m, mat_vec(&s.binv, aq, &mut w.col));
        } else {
            let k = q - n;
            for i in 0..m {
                w.col[i] = s.binv[i * m + k] * s.art_sign[k];
            }
        }
    }

    /// Brings B^-1 from the previous matrix to the current one (`self.a`), which
    /// differs in the columns `changed`: a changed non-basic column needs nothing, and
    /// a changed basic column k in row r is a basis change from the old column to the
    /// new one, B_new^-1 = E B_old^-1 with col = B_old^-1 A_k (new) and pivot row r, an
    /// eta update like a pivot's (col_r is 1 when the column did not change). False,
    /// with B^-1 left for a refactorisation, when a pivot element is small (|col_r| <
    /// 1e-3) or the updates would pass REFACTOR_EVERY.
    fn adopt_columns(&mut self, changed: &[usize]) -> bool {
        let (m, n) = (self.m, self.n);
        for &k in changed {
            if k >= n || self.s.status[k] != BASIC {
                continue;
            }
            let Some(r) = self.s.basis.iter().position(|&j| j == k) else {
                return false;
            };
            if self.s.updates + 1 >= REFACTOR_EVERY {
                return false;
            }
            self.ftran(k);
            let (s, w) = (&mut *self.s, &*self.w);
            if w.col[r].abs() < 1e-3 || !w.col[..m].iter().all(|v| v.is_finite()) {
                return false;
            }
            with_const_m!(m, eta_update(&mut s.binv, &w.col, r));
            s.updates += 1;
        }
        true
    }

    /// Replaces basis[r] by q using col = B^-1 A_q (eta update of B^-1).
    fn pivot(&mut self, r: usize, q: usize) -> Result<(), LpError> {
        {
            let (s, w) = (&mut *self.s, &*self.w);
            with_const_m!(self.m, eta_update(&mut s.binv, &w.col, r));
            s.basis[r] = q;
            s.status[q] = BASIC;
            s.updates += 1;
        }
        self.pivots += 1;
        // The non-basic set changed: rhs and the products are stale until the caller
        // updates them or, every REFACTOR_EVERY updates, they are recomputed here.
        self.rhs_fresh = false;
        if self.s.updates >= REFACTOR_EVERY {
            if !self.refactor() {
                return Err(not_converged("basis became singular"));
            }
            self.compute_xb();
        }
        Ok(())
    }

    /// After a pivot in which `entered` left the non-basic set (at the value kept in
    /// xn) and `left` joined it (at its value in x), updates xn, nx = N x_N, nabs and
    /// rhs = b - N x_N by those two columns instead of a pass over all of them.
    /// Artificials are fixed at 0 and change nothing. nabs, a scale for the residual
    /// check, is kept non-negative. Every REFACTOR_EVERY updates `pivot` recomputes
    /// all of them from scratch, so the round-off of these updates stays within a few
    /// dozen ulps of the products.
    fn exchange_products(&mut self, entered: usize, left: usize) {
        let (m, n) = (self.m, self.n);
        let w = &mut *self.w;
        for (j, sign) in [(entered, -1.0), (left, 1.0)] {
            if j >= n {
                continue;
            }
            let v = if sign > 0.0 { w.x[j] } else { w.xn[j] };
            w.xn[j] = if sign > 0.0 { v } else { 0.0 };
            if v != 0.0 {
                let col = &self.a[j * m..(j + 1) * m];
                for (i, &aij) in col.iter().enumerate() {
                    let t = sign * aij * v;
                    w.nx[i] += t;
                    w.nabs[i] = (w.nabs[i] + sign * t.abs()).max(0.0);
                    w.rhs[i] -= t;
                }
            }
        }
        self.rhs_fresh = true;
    }

    /// Amount by which basic variable j violates a bound (> 0), and whether it is below.
    #[inline]
    fn violation(&self, j: usize) -> (f64, bool) {
        let (v, lo, up) = (self.w.x[j], self.w.lo[j], self.w.up[j]);
        if v < lo - ptol(lo) {
            (lo - v, true)
        } else if v > up + ptol(up) {
            (v - up, false)
        } else {
            (0.0, false)
        }
    }

    #[inline]
    fn dual_infeasible_at(&self, j: usize) -> bool {
        let (s, w) = (&*self.s, &*self.w);
        let d = w.d[j];
        match s.status[j] {
            BASIC => false,
            _ if w.lo[j] == w.up[j] => false,
            AT_LOWER => d < -self.dtol,
            AT_UPPER => d > self.dtol,
            _ => d.abs() > self.dtol,
        }
    }

    /// Moves dual-infeasible non-basic variables to the bound their reduced cost
    /// prefers; false if some variable has no such bound.
    fn make_dual_feasible(&mut self) -> bool {
        let mut all = true;
        for j in 0..self.n + self.m {
            if !self.dual_infeasible_at(j) {
                continue;
            }
            let (d, lo, up) = (self.w.d[j], self.w.lo[j], self.w.up[j]);
            let want = if d > 0.0 { AT_LOWER } else { AT_UPPER };
            let exists = if want == AT_LOWER {
                lo.is_finite()
            } else {
                up.is_finite()
            };
            if exists {
                self.s.status[j] = want;
            } else {
                all = false;
            }
        }
        all
    }

    /// From the current basis: optimal, dual simplex, primal simplex, or (cold) two phases.
    fn run(&mut self, cold: bool) -> Result<End, LpError> {
        let (pinf, dinf) = self.evaluate();
        match (pinf, dinf) {
            (false, false) => Ok(End::Optimal),
            (true, false) => self.dual(),
            (false, true) => self.primal(),
            (true, true) => {
                if self.make_dual_feasible() {
                    self.set_nonbasic_values();
                    self.compute_xb();
                    self.dual()
                } else if cold {
                    self.two_phase()
                } else {
                    Ok(End::NeedCold)
                }
            }
        }
    }

    /// Scale for residuals: 1 + |b|_inf + max_i sum_j |A_ij x_j|.
    fn residual_scale(&self) -> f64 {
        let (m, n) = (self.m, self.n);
        let mut worst = 0.0f64;
        for i in 0..m {
            let mut s = 0.0;
            for j in 0..n {
                s += (self.a[j * m + i] * self.w.x[j]).abs();
            }
            worst = worst.max(s);
        }
        let bmax = self.b.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
        1.0 + bmax + worst
    }

    /// Phase 1 (minimise the sum of artificials from the artificial basis), phase 2.
    fn two_phase(&mut self) -> Result<End, LpError> {
        let (m, n) = (self.m, self.n);
        {
            let (s, w) = (&mut *self.s, &mut *self.w);
            for j in 0..n {
                if s.status[j] == BASIC {
                    s.status[j] = Self::default_status(w.lo[j], w.up[j]);
                }
            }
            for i in 0..m {
                s.basis[i] = n + i;
                s.status[n + i] = BASIC;
            }
        }
        self.set_nonbasic_values();
        // rhs = b - N x_N decides the artificials' signs so they start >= 0.
        {
            let (s, w) = (&mut *self.s, &mut *self.w);
            w.rhs.copy_from_slice(self.b);
            for j in 0..n {
                let v = w.x[j];
                if v != 0.0 {
                    for i in 0..m {
                        w.rhs[i] -= self.a[j * m + i] * v;
                    }
                }
            }
            s.binv.fill(0.0);
            for i in 0..m {
                let sign = if w.rhs[i] >= 0.0 { 1.0 } else { -1.0 };
                s.art_sign[i] = sign;
                s.binv[i * m + i] = sign;
                w.up[n + i] = f64::INFINITY;
                w.cost[n + i] = 1.0;
            }
            for j in 0..n {
                w.cost[j] = 0.0;
            }
            s.updates = 0;
        }
        let dtol = self.dtol;
        self.dtol = DUAL_TOL * 2.0;
        self.compute_xb();
        let phase1 = self.primal();
        self.dtol = dtol;
        let phase1 = phase1?;
        // Restore phase-2 data before deciding anything.
        let infeasibility: f64 = (0..m).map(|i| self.w.x[n + i].max(0.0)).sum();
        {
            let w = &mut *self.w;
            w.cost[..n].copy_from_slice(self.cost_lp);
            for i in 0..m {
                w.up[n + i] = 0.0;
                w.cost[n + i] = 0.0;
            }
        }
        if phase1 != End::Optimal {
            return Err(not_converged("phase 1 did not finish"));
        }
        let scale = self.residual_scale();
        if infeasibility > CHECK_TOL * scale {
            if infeasibility <= AMBIGUOUS_TOL * scale {
                return Err(not_converged("phase 1 ended within a hair of feasibility"));
            }
            return Ok(End::Infeasible);
        }
        // Artificials left the basis at 0 or stay basic at ~0; now fixed to [0, 0].
        self.set_nonbasic_values();
        self.compute_xb();
        self.primal()
    }

    /// Primal simplex from a primal feasible basis (Dantzig pricing, Harris ratio test).
    fn primal(&mut self) -> Result<End, LpError> {
        let (m, n) = (self.m, self.n);
        let nt = n + m;
        let mut degenerate = 0usize;
        let mut bland = false;
        self.rhs_fresh = false;
        loop {
            self.tick()?;
            self.compute_duals();
            // Pricing: entering q and its direction (+1 increase, -1 decrease).
            let (mut q, mut best, mut dir) = (NONE, 0.0, 0.0);
            {
                let (s, w) = (&*self.s, &*self.w);
                for j in 0..nt {
                    let st = s.status[j];
                    if st == BASIC || w.lo[j] == w.up[j] {
                        continue;
                    }
                    let dj = w.d[j];
                    let (inf, dj_dir) = match st {
                        AT_LOWER => (-dj, 1.0),
                        AT_UPPER => (dj, -1.0),
                        _ => (dj.abs(), if dj > 0.0 { -1.0 } else { 1.0 }),
                    };
                    if inf > self.dtol && (q == NONE || inf > best) {
                        q = j;
                        best = inf;
                        dir = dj_dir;
                        if bland {
                            break;
                        }
                    }
                }
            }
            if q == NONE {
                return Ok(End::Optimal);
            }
            self.ftran(q);
            // Harris pass 1: largest step with bounds relaxed by their tolerance.
            let (s, w) = (&*self.s, &*self.w);
            let mut tmax = f64::INFINITY;
            for i in 0..m {
                let c = w.col[i];
                if c.abs() <= PIVOT_TOL {
                    continue;
                }
                let g = -dir * c;
                let jb = s.basis[i];
                let t = if g < 0.0 {
                    let l = w.lo[jb];
                    (w.x[jb] - l + ptol(l)) / -g
                } else {
                    let u = w.up[jb];
                    (u - w.x[jb] + ptol(u)) / g
                };
                if t < tmax {
                    tmax = t;
                }
            }
            // Pass 2: among steps within tmax the largest pivot (Bland: smallest index).
            let (mut r, mut t_r, mut piv) = (NONE, f64::INFINITY, 0.0);
            if tmax.is_finite() {
                for i in 0..m {
                    let c = w.col[i];
                    if c.abs() <= PIVOT_TOL {
                        continue;
                    }
                    let g = -dir * c;
                    let jb = s.basis[i];
                    let t = if g < 0.0 {
                        (w.x[jb] - w.lo[jb]) / -g
                    } else {
                        (w.up[jb] - w.x[jb]) / g
                    };
                    if t <= tmax {
                        let better = if bland {
                            r == NONE || jb < s.basis[r]
                        } else {
                            c.abs() > piv
                        };
                        if better {
                            r = i;
                            t_r = t.max(0.0);
                            piv = c.abs();
                        }
                    }
                }
            }
            let range = w.up[q] - w.lo[q];
            if r == NONE && !range.is_finite() {
                return Ok(End::Unbounded);
            }
            if r == NONE || range <= t_r {
                // Bound flip: q moves to its other bound, the basis stays.
                let (s, w) = (&mut *self.s, &mut *self.w);
                let step = dir * range;
                for i in 0..m {
                    w.x[s.basis[i]] -= step * w.col[i];
                }
                if dir > 0.0 {
                    s.status[q] = AT_UPPER;
                    w.x[q] = w.up[q];
                } else {
                    s.status[q] = AT_LOWER;
                    w.x[q] = w.lo[q];
                }
                degenerate = 0;
                continue;
            }
            let t = t_r;
            {
                let (s, w) = (&mut *self.s, &mut *self.w);
                for i in 0..m {
                    w.x[s.basis[i]] -= dir * t * w.col[i];
                }
                w.x[q] += dir * t;
                let leaving = s.basis[r];
                if -dir * w.col[r] < 0.0 || w.lo[leaving] == w.up[leaving] {
                    s.status[leaving] = AT_LOWER;
                    w.x[leaving] = w.lo[leaving];
                } else {
                    s.status[leaving] = AT_UPPER;
                    w.x[leaving] = w.up[leaving];
                }
            }
            self.pivot(r, q)?;
            if t * best <= 1e-14 {
                degenerate += 1;
                if degenerate > DEGENERATE_LIMIT {
                    bland = true;
                }
            } else {
                degenerate = 0;
            }
        }
    }

    /// Dual simplex from a dual feasible basis (largest violation leaves, Harris
    /// ratio test on the reduced costs).
    fn dual(&mut self) -> Result<End, LpError> {
        let (m, n) = (self.m, self.n);
        let nt = n + m;
        let mut degenerate = 0usize;
        let mut bland = false;
        let mut retries = 0;
        {
            let (s, w) = (&*self.s, &mut *self.w);
            for j in 0..nt {
                let (st, movable) = (s.status[j], w.lo[j] != w.up[j]);
                let movable = movable && st != BASIC;
                w.toward[j] = if movable {
                    TOWARD[usize::from(st)]
                } else {
                    0.0
                };
                w.free[j] = if movable && st == AT_ZERO { 1.0 } else { 0.0 };
            }
        }
        loop {
            self.tick()?;
            // Pricing: leaving row r.
            let (mut r, mut best) = (NONE, 0.0);
            for i in 0..m {
                let jb = self.s.basis[i];
                let (viol, _) = self.violation(jb);
                if viol > 0.0 {
                    let better = if bland {
                        r == NONE || jb < self.s.basis[r]
                    } else {
                        viol > best
                    };
                    if better {
                        r = i;
                        best = viol;
                    }
                }
            }
            if r == NONE {
                return Ok(End::Optimal);
            }
            let jp = self.s.basis[r];
            let (viol, below) = self.violation(jp);
            // Row r of B^-1 N.
            {
                let (s, w) = (&*self.s, &mut *self.w);
                let rho = &s.binv[r * m..(r + 1) * m];
                Self::row_combination(self.at, n, rho, &mut w.alpha_row);
                for (k, (r, sign)) in rho.iter().zip(&s.art_sign).enumerate() {
                    w.alpha_row[n + k] = r * sign;
                }
            }
            let (q, theta) = match self.w.dual_ratio(nt, below, self.dtol, bland) {
                DualRatio::Enter { q, step } => (q, step),
                DualRatio::NoneEligible => {
                    let bound = if below { self.w.lo[jp] } else { self.w.up[jp] };
                    if viol <= AMBIGUOUS_TOL * (1.0 + bound.abs()) {
                        return Err(not_converged("infeasibility within a hair of feasibility"));
                    }
                    return Ok(End::Infeasible);
                }
                DualRatio::NoPivot => return Err(not_converged("dual ratio test found no pivot")),
            };
            let alpha_q = self.w.alpha_row[q];
            self.ftran(q);
            let c_r = self.w.col[r];
            if (c_r - alpha_q).abs() > 1e-7 * (1.0 + c_r.abs()) || c_r.abs() <= PIVOT_TOL {
                retries += 1;
                if retries > 3 || !self.refactor() {
                    return Err(not_converged("unstable pivot in the dual simplex"));
                }
                self.compute_xb();
                self.compute_duals();
                continue;
            }
            {
                let (s, w) = (&mut *self.s, &mut *self.w);
                let target = if below { w.lo[jp] } else { w.up[jp] };
                let t = (w.x[jp] - target) / c_r;
                for i in 0..m {
                    w.x[s.basis[i]] -= w.col[i] * t;
                }
                w.x[q] += t;
                w.x[jp] = target;
                s.status[jp] = if below || w.lo[jp] == w.up[jp] {
                    AT_LOWER
                } else {
                    AT_UPPER
                };
                w.toward[jp] = if w.lo[jp] == w.up[jp] {
                    0.0
                } else {
                    TOWARD[usize::from(s.status[jp])]
                };
                (w.toward[q], w.free[q]) = (0.0, 0.0);
            }
            let (d_q, fresh) = (self.w.d[q], self.rhs_fresh);
            self.pivot(r, q)?;
            if fresh && !self.rhs_fresh {
                self.exchange_products(q, jp);
            }
            if self.s.updates == 0 {
                // Just refactored: recompute the duals from scratch too.
                self.compute_duals();
            } else {
                // d_j -= (d_q / alpha_rq) alpha_rj; the leaving variable gets -d_q / alpha_rq.
                let ratio = d_q / alpha_q;
                // Branch-free over all columns (alpha_rj is ~0 on the rest of the
                // basis), then the new basis' entries set to exactly 0.
                let (s, w) = (&*self.s, &mut *self.w);
                for (d, a) in w.d[..nt].iter_mut().zip(&w.alpha_row[..nt]) {
                    *d -= ratio * a;
                }
                for &j in &s.basis {
                    w.d[j] = 0.0;
                }
                w.d[jp] = -ratio;
            }
            if theta <= 1e-14 {
                degenerate += 1;
                if degenerate > DEGENERATE_LIMIT {
                    bland = true;
                }
            } else {
                degenerate = 0;
            }
        }
    }

    /// Certifies the optimum in the original data and writes x; returns cost^T x.
    /// With rhs = b - N x_N (non-basic x_j exactly at bounds), the residual is
    /// A x - b = sum over structural basic k of A_k x_k - rhs (a basic artificial
    /// shows up as residual). Checked: |A x - b|_inf <= CHECK_TOL (1 + |b|_inf +
    /// max_i sum_j |A_ij x_j|) and each basic x_k within CHECK_TOL (1 + |bound|) of its
    /// bounds. rhs and x_B are used as the simplex left them when still fresh (the dual
    /// simplex updates them pivot by pivot, and `pivot` recomputes them from scratch
    /// every REFACTOR_EVERY updates); otherwise they are recomputed first. On failure
    /// B^-1 is recomputed, x_B with it, and the check repeated once.
    fn certify(&mut self, x_out: &mut [f64]) -> Result<f64, LpError> {
        for attempt in 0..2 {
            if !self.rhs_fresh {
                self.compute_xb();
            }
            if self.certified() {
                let n = self.n;
                x_out.copy_from_slice(&self.w.x[..n]);
                return Ok(self
                    .cost_lp
                    .iter()
                    .zip(x_out.iter())
                    .map(|(c, x)| c * x)
                    .sum());
            }
            if attempt == 0 && !self.refactor() {
                break;
            }
            self.rhs_fresh = false;
        }
        Err(not_converged("solution failed the residual check"))
    }

    fn certified(&mut self) -> bool {
        let (m, n) = (self.m, self.n);
        let (s, w) = (&*self.s, &mut *self.w);
        // col (scratch) = residual, y (scratch) = sum_j |A_ij x_j|, from the
        // non-basic sums of the pass that formed rhs.
        for i in 0..m {
            w.col[i] = -w.rhs[i];
            w.y[i] = w.nabs[i];
        }
        let mut ok = true;
        for k in 0..m {
            let j = s.basis[k];
            let v = w.x[j];
            ok &= v.is_finite();
            let (lo, up) = (w.lo[j], w.up[j]);
            ok &= v >= lo - CHECK_TOL * (1.0 + lo.abs()) && v <= up + CHECK_TOL * (1.0 + up.abs());
            if j < n && v != 0.0 {
                let col = &self.a[j * m..(j + 1) * m];
                for ((r, sc), aij) in w.col.iter_mut().zip(w.y.iter_mut()).zip(col) {
                    let t = aij * v;
                    *r += t;
                    *sc += t.abs();
                }
            }
        }
        let bmax = self.b.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
        let smax = w.y.iter().fold(0.0f64, |acc, v| acc.max(*v));
        let rmax = w.col.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
        ok && rmax <= CHECK_TOL * (1.0 + bmax + smax)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn solve(s: &mut Simplex, lp: &BoxLp<'_>) -> (LpStatus, Vec<f64>) {
        let mut x = vec![0.0; lp.cost.len()];
        let st = s.solve(0, lp, &mut x).unwrap();
        (st, x)
    }

    fn objective(st: LpStatus) -> f64 {
        match st {
            LpStatus::Optimal { objective } => objective,
            other => panic!("{other:?}"),
        }
    }

    /// min -x0 - x1 s.t. x0 + 2 x1 = b, 0 <= x <= 1: objective -1.5, -1, -2 (b = 2, 1, 3),
    /// infeasible at b = 4; warm starts across b.
    #[test]
    fn small_lp_warm_over_b() {
        let a = DMatrix::from_row_slice(1, 2, &[1.0, 2.0]);
        let mut s = Simplex::new();
        for (b, want) in [(2.0, -1.5), (1.0, -1.0), (3.0, -2.0), (0.0, 0.0)] {
            let lp = BoxLp {
                a: &a,
                b: &[b],
                cost: &[-1.0, -1.0],
                lower: &[0.0; 2],
                upper: &[1.0; 2],
            };
            let (st, x) = solve(&mut s, &lp);
            assert!((objective(st) - want).abs() < 1e-12, "b={b}: {st:?}");
            assert!(lp.violation(&x) < 1e-12);
        }
        let lp = BoxLp {
            a: &a,
            b: &[4.0],
            cost: &[-1.0, -1.0],
            lower: &[0.0; 2],
            upper: &[1.0; 2],
        };
        assert_eq!(solve(&mut s, &lp).0, LpStatus::Infeasible);
    }

    /// The warm dual simplex updates N x_N, its absolute sums and b - N x_N by the two
    /// columns a pivot exchanges (`Core::exchange_products`). Along a path of b that
    /// makes many of those re-solves pivot, the slot's cached products equal a direct
    /// computation from its non-basic values (1e-12 relative), and certification never
    /// needed the recomputation it falls back to: refactorisations stay at the
    /// REFACTOR_EVERY cadence (a wrong update fails the residual check, which refactors).
    #[test]
    fn warm_dual_keeps_products_exact() {
        let (m, n) = (3, 8);
        let a = DMatrix::from_fn(m, n, |i, j| {
            ((i * 7 + j * 3) % 5) as f64 - 1.7 + 0.1 * j as f64
        });
        let cost: Vec<f64> = (0..n).map(|j| if j == 2 { 1.0 } else { 0.0 }).collect();
        let (lower, upper) = (vec![0.0; n], vec![1.0; n]);
        let mut s = Simplex::new();
        let mut x = vec![0.0; n];
        let mut warm = 0;
        for step in 0..400 {
            let t = step as f64 * 0.2;
            // b = A x0 for an interior x0 that moves, so every LP is feasible.
            let x0: Vec<f64> = (0..n).map(|j| 0.5 + 0.4 * (t + j as f64).sin()).collect();
            let b: Vec<f64> = (0..m)
                .map(|i| (0..n).map(|j| a[(i, j)] * x0[j]).sum())
                .collect();
            let lp = BoxLp {
                a: &a,
                b: &b,
                cost: &cost,
                lower: &lower,
                upper: &upper,
            };
            let before = s.stats();
            let st = s.resolve_b(1, None, &lp, &mut x).unwrap();
            assert!(matches!(st, LpStatus::Optimal { .. }), "{st:?}");
            assert!(lp.violation(&x) < 1e-9);
            let after = s.stats();
            warm += usize::from(
                after.pivots > before.pivots && after.cold_starts == before.cold_starts,
            );
            let slot = &s.slots[1];
            for i in 0..m {
                let (nx, nabs): (f64, f64) = (0..n)
                    .map(|j| a[(i, j)] * slot.x_nb[j])
                    .fold((0.0, 0.0), |(p, q), t| (p + t, q + t.abs()));
                let scale = 1.0 + nabs;
                assert!(
                    (slot.nx[i] - nx).abs() <= 1e-12 * scale,
                    "step {step} row {i}"
                );
                assert!(
                    (slot.nabs[i] - nabs).abs() <= 1e-12 * scale,
                    "step {step} row {i}"
                );
            }
        }
        let st = s.stats();
        assert!(warm >= 40, "only {warm} warm re-solves pivoted");
        assert!(
            st.refactors <= st.pivots / u64::from(REFACTOR_EVERY) + 2 + st.cold_starts,
            "{st:?}"
        );
    }

    /// A max-force-like LP whose last column changes at every solve: max c s.t.
    /// A a - c tau = 0, 0 <= a <= 1, c >= 0, tau turning. The slot's B^-1 follows the
    /// changed column by an eta update (`Core::adopt_columns`) instead of a
    /// refactorisation: refactorisations stay at the REFACTOR_EVERY cadence (a wrong
    /// update fails certification, which refactors), and every optimum equals a cold
    /// solve's to 1e-12 (relative).
    #[test]
    fn changed_column_is_adopted_without_refactoring() {
        let (m, n) = (3, 7);
        let mut a = DMatrix::from_fn(m, n, |i, j| {
            ((i * 5 + j * 3) % 7) as f64 - 3.1 + 0.2 * i as f64
        });
        let mut cost = vec![0.0; n];
        cost[n - 1] = -1.0;
        let mut lower = vec![0.0; n];
        let mut upper = vec![1.0; n];
        (lower[n - 1], upper[n - 1]) = (0.0, f64::INFINITY);
        let (mut warm, mut x, mut xc) = (Simplex::new(), vec![0.0; n], vec![0.0; n]);
        let steps = 300;
        for step in 0..steps {
            let t = step as f64 * 0.02;
            let tau = [t.cos(), t.sin(), 0.3 * (2.0 * t).cos()];
            for i in 0..m {
                a[(i, n - 1)] = -tau[i];
            }
            let lp = BoxLp {
                a: &a,
                b: &[0.0; 3],
                cost: &cost,
                lower: &lower,
                upper: &upper,
            };
            let got = warm.solve(0, &lp, &mut x).unwrap();
            let want = Simplex::new().solve(0, &lp, &mut xc).unwrap();
            let (LpStatus::Optimal { objective: g }, LpStatus::Optimal { objective: w }) =
                (got, want)
            else {
                panic!("step {step}: {got:?} vs {want:?}");
            };
            assert!(
                (g - w).abs() <= 1e-12 * (1.0 + w.abs()),
                "step {step}: {g} vs {w}"
            );
        }
        let st = warm.stats();
        assert!(
            st.refactors
                <= steps / u64::from(REFACTOR_EVERY) + 2 + st.pivots / u64::from(REFACTOR_EVERY),
            "{st:?}"
        );
    }

    /// min -x1 s.t. x0 - x1 = 0, x0 >= 0 free above: unbounded.
    #[test]
    fn unbounded_ray() {
        let a = DMatrix::from_row_slice(1, 2, &[1.0, -1.0]);
        let lp = BoxLp {
            a: &a,
            b: &[0.0],
            cost: &[0.0, -1.0],
            lower: &[0.0; 2],
            upper: &[f64::INFINITY; 2],
        };
        assert_eq!(solve(&mut Simplex::new(), &lp).0, LpStatus::Unbounded);
    }

    /// Fixed variables, floors and free variables:
    /// min x0 + x1 + x2 s.t. x0 + x1 - x2 = 1, x0 = 0.25 fixed, x1 in [0.5, 2], x2 free
    /// (costed, so bounded by x2 = x0 + x1 - 1 >= -0.25): optimum x = (0.25, 0.5, -0.25).
    #[test]
    fn fixed_floor_and_free() {
        let a = DMatrix::from_row_slice(1, 3, &[1.0, 1.0, -1.0]);
        let lp = BoxLp {
            a: &a,
            b: &[1.0],
            cost: &[1.0, 1.0, 1.0],
            lower: &[0.25, 0.5, f64::NEG_INFINITY],
            upper: &[0.25, 2.0, f64::INFINITY],
        };
        let (st, x) = solve(&mut Simplex::new(), &lp);
        assert!((objective(st) - 0.5).abs() < 1e-12, "{st:?} {x:?}");
        assert!((x[2] + 0.25).abs() < 1e-12);
    }

    #[test]
    fn bad_input_is_an_error_or_infeasible() {
        let a = DMatrix::from_row_slice(1, 2, &[1.0, f64::NAN]);
        let lp = BoxLp {
            a: &a,
            b: &[1.0],
            cost: &[1.0, 1.0],
            lower: &[0.0; 2],
            upper: &[1.0; 2],
        };
        let mut x = [0.0; 2];
        assert!(Simplex::new().solve(0, &lp, &mut x).is_err());
        let a = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        let lp = BoxLp {
            a: &a,
            b: &[1.0],
            cost: &[1.0, 1.0],
            lower: &[0.0, 2.0],
            upper: &[1.0, 1.0],
        };
        assert_eq!(
            Simplex::new().solve(0, &lp, &mut x),
            Ok(LpStatus::Infeasible)
        );
        assert!(Simplex::new().solve(0, &lp, &mut [0.0; 3]).is_err());
    }
}
