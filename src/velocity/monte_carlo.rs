//! Monte Carlo over uncertain moment arms (and optionally resting fibre lengths).
//!
//! Iteration t draws, for every non-zero moment arm r_ij, a factor
//! f_ij ~ U[1 - s_r, 1 + s_r) and, when the fibre-length spread s_l > 0, for every
//! muscle a factor g_j ~ U[1 - s_l, 1 + s_l) on l_o,j. Then
//!
//! vbar_jk = (1 / g_j) sum_i f_ij base_ijk,   base_ijk = -r_ijk dtheta_ik / (dt_k l_o,j)
//!
//! where a muscle's length-residual entry (dof [`LENGTH_RESIDUAL`], when the
//! motion carries its lengths: see [`Kinematics`]) takes no moment-arm factor
//! (f = 1): the uncertainty is in the moment arms, not in the path's length.
//!
//! (the same factor over the whole motion: a subject's moment arm is uncertain,
//! not noisy). Random numbers come from [`crate::numerics::splitmix`]: draw `j m + i` of the
//! iteration's stream is f_ij, draw `m n + j` is g_j.
//!
//! # Statistics and their memory
//! Per muscle j and interval k (a "cell"):
//! - `min`, `max`: exact.
//! - `mean`: exact up to rounding: mean_jk = sum_i mean(f_ij / g_j) base_ijk (v is
//!   linear in the weights), the weights' sums kept per block in f64 and across
//!   blocks in 2^-48 fixed point (i128), so the sum is independent of the order in
//!   which blocks are combined.
//! - `p05`, `p95`: from a histogram per cell over the analytic range
//!   [lo_jk, hi_jk] (every factor at an end of its interval; v is monotone in each
//!   factor so no sample falls outside), with B = [`PERCENTILE_BINS`] equal bins
//!   (bin floor((v - lo) / w); a value on an edge may go to either neighbour, and
//!   the binning is monotone in v). The estimate is the
//!   nearest-rank order statistic x_(ceil(p N)) located to its bin and
//!   interpolated linearly inside it, then clamped to [min, max]; the true order
//!   statistic lies in the same bin, so |error| <= (hi_jk - lo_jk) / B. The bound
//!   is reported per cell (`percentile_error_bound`). Memory: cells x B u32
//!   counters (1 KiB per cell) per accumulator, about 8 accumulators per worker
//!   thread at most, independent of the number of iterations; [`MAX_CELLS`] caps
//!   the cells.
//! - Per muscle: histograms ([`PEAK_BINS`] bins over the analytic range) of the
//!   per-iteration peak lengthening max_k vbar_jk and peak shortening
//!   min_k vbar_jk, their exact min/max and mean, and how many iterations exceed
//!   the threshold (either way, lengthening, shortening).
//! - Convergence (the paper's test): the running mean M(t) of one muscle's
//!   per-iteration peak lengthening (or peak shortening, or peak |vbar|: see
//!   [`ConvergenceQuantity`]), and the smallest t* such that
//!   |M(t) - M(N)| <= 0.02 |M(N)| for every t >= t*. A second pass recomputes
//!   that muscle's peaks from the same streams, so nothing per iteration is stored.
//!
//! # Determinism
//! Iterations are cut into blocks whose length depends only on the problem size.
//! Integer counts, min/max and fixed-point sums combine exactly in any order, so
//! the results are bit-identical for any number of threads. Within a block, f64
//! sums run in a fixed order (`sum_lanes`).
//!
//! # Kernels
//! Per tile of iterations, the weights are drawn entry by entry over the tile and
//! each cell's velocities, extremes, peaks and bins are computed in one fused pass
//! (`cell_tile`), then counted. The passes are written once over a lane type
//! (`Lanes`) and compiled for scalar, AVX2 and AVX-512 code; `Isa::detect`
//! picks one at run time (no `-C target-cpu` needed). All do the same IEEE
//! operations per value in the same order, so every path gives the same bits.

use rayon::prelude::*;

use super::nominal::{Kinematics, LENGTH_RESIDUAL};
use crate::control::{Cancelled, Control};
use crate::numerics::isa::Isa;
use crate::numerics::splitmix::{iteration_key, uniform};

mod partial;

/// Histogram bins per cell for the percentiles (a u8 bin index).
pub const PERCENTILE_BINS: usize = 256;
/// Most percentile counters (cells x bins) per accumulator: 2^24 (64 MiB of u32).
/// A run holds a few accumulators per worker thread at most.
pub const HISTOGRAM_BUDGET: usize = 1 << 24;
/// Most cells (muscles x intervals) the Monte Carlo accepts (65,536).
pub const MAX_CELLS: usize = HISTOGRAM_BUDGET / PERCENTILE_BINS;
/// Bins of the per-muscle peak-velocity histograms.
pub const PEAK_BINS: usize = 64;
/// Relative tolerance of the convergence test (the paper's 2%).
pub const CONVERGENCE_TOLERANCE: f64 = 0.02;
/// Fractional bits of the fixed-point sums.
const FIXED_BITS: i32 = 48;
/// Target work (multiply-adds plus cell updates) per block: ~ a few ms, so
/// cancellation is seen quickly.
const BLOCK_WORK: usize = 4_000_000;
/// Iterations per tile (a cell's tile of velocities stays in L1).
const TILE: usize = 256;
/// Most weights held per tile (entries x tile), 2 MiB of f64.
const TILE_VALUES: usize = 1 << 18;

/// The Monte Carlo's inputs besides the kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct McConfig {
    pub iterations: u64,
    /// s_r in [0, 1).
    pub moment_arm_spread: f64,
    /// s_l in [0, 1).
    pub fiber_length_spread: f64,
    pub seed: u64,
    /// Threshold on |vbar| (fibre lengths / s).
    pub threshold: f64,
    /// Muscle index whose running mean is tested for convergence.
    pub convergence_muscle: usize,
    /// Which per-iteration peak of that muscle is averaged.
    pub convergence_quantity: ConvergenceQuantity,
}

/// The per-iteration quantity of the convergence test.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ConvergenceQuantity {
    /// max_k vbar_jk (physical lengthening; the default).
    #[default]
    PeakLengthening,
    /// min_k vbar_jk (physical shortening, the paper's "lengthening" label).
    PeakShortening,
    /// max_k |vbar_jk|.
    PeakMagnitude,
}

impl ConvergenceQuantity {
    pub const NAMES: [&'static str; 3] = ["peak_lengthening", "peak_shortening", "peak_magnitude"];

    pub fn name(self) -> &'static str {
        match self {
            Self::PeakLengthening => Self::NAMES[0],
            Self::PeakShortening => Self::NAMES[1],
            Self::PeakMagnitude => Self::NAMES[2],
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "peak_lengthening" => Some(Self::PeakLengthening),
            "peak_shortening" => Some(Self::PeakShortening),
            "peak_magnitude" => Some(Self::PeakMagnitude),
            _ => None,
        }
    }

    /// The quantity from an iteration's peak lengthening and peak shortening.
    #[inline(always)]
    pub fn of(self, pmax: f64, pmin: f64) -> f64 {
        match self {
            Self::PeakLengthening => pmax,
            Self::PeakShortening => pmin,
            Self::PeakMagnitude => fmax(pmax, -pmin),
        }
    }
}

/// A histogram over [lo, hi] in equal bins.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    pub lo: f64,
    pub hi: f64,
    pub counts: Vec<u64>,
}

impl Histogram {
    /// Bin edges lo + b (hi - lo) / B, b = 0..=B.
    pub fn edges(&self) -> Vec<f64> {
        let b = self.counts.len();
        (0..=b)
            .map(|i| self.lo + (self.hi - self.lo) * i as f64 / b as f64)
            .collect()
    }
}

/// Distribution over iterations of one muscle's per-iteration peak.
#[derive(Debug, Clone, PartialEq)]
pub struct PeakStats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub histogram: Histogram,
}

/// The paper's convergence test on one muscle.
#[derive(Debug, Clone, PartialEq)]
pub struct Convergence {
    pub muscle: usize,
    pub quantity: ConvergenceQuantity,
    pub tolerance: f64,
    /// M(N): mean over all iterations of the muscle's per-iteration quantity.
    pub final_mean: f64,
    /// t*: the running mean stays within tolerance of M(N) from this iteration
    /// count on (1-based); None if only the last iteration qualifies trivially.
    pub iterations_to_converge: Option<u64>,
    /// (t, M(t)) at t = 1..=100 and then every max(1, N/400) iterations, and N.
    pub running_mean: Vec<(u64, f64)>,
}

/// Monte Carlo statistics; per-cell vectors are muscle-major (index j K + k).
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarloStats {
    pub config: McConfig,
    pub n_muscles: usize,
    pub n_intervals: usize,
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub mean: Vec<f64>,
    pub p05: Vec<f64>,
    pub p95: Vec<f64>,
    /// (hi - lo) / B per cell: bound on |p05 error| and |p95 error|.
    pub percentile_error_bound: Vec<f64>,
    /// Analytic extremes lo_jk, hi_jk (every factor at 1 +- spread).
    pub analytic_min: Vec<f64>,
    pub analytic_max: Vec<f64>,
    pub percentile_bins: usize,
    pub peak_lengthening: Vec<PeakStats>,
    pub peak_shortening: Vec<PeakStats>,
    /// Iterations with max_k |vbar_jk| > threshold, per muscle.
    pub exceed_count: Vec<u64>,
    /// Iterations with max_k vbar_jk > threshold.
    pub exceed_lengthening_count: Vec<u64>,
    /// Iterations with min_k vbar_jk < -threshold.
    pub exceed_shortening_count: Vec<u64>,
    pub convergence: Convergence,
}

fn to_fixed(x: f64) -> i128 {
    (x * (2f64).powi(FIXED_BITS)) as i128
}

fn from_fixed(x: i128) -> f64 {
    x as f64 * (2f64).powi(-FIXED_BITS)
}

/// Analytic extremes of each cell (every factor at an end of its interval):
/// S_max = sum_i max(base (1 - s_r), base (1 + s_r)) (s_r = 0 for a length
/// residual), hi = max(S_max / (1 - s_l),
/// S_max / (1 + s_l)); likewise lo from S_min.
pub fn analytic_range(kin: &Kinematics, s_r: f64, s_l: f64) -> (Vec<f64>, Vec<f64>) {
    let kk = kin.n_intervals;
    let mut lo = vec![0.0; kin.n_muscles * kk];
    let mut hi = vec![0.0; kin.n_muscles * kk];
    for j in 0..kin.n_muscles {
        for k in 0..kk {
            let (mut smin, mut smax) = (0.0f64, 0.0f64);
            for e in kin.entries_of(j) {
                let b = kin.base[e * kk + k];
                let s_r = if kin.entries[e].0 == LENGTH_RESIDUAL {
                    0.0
                } else {
                    s_r
                };
                let (a, c) = (b * (1.0 - s_r), b * (1.0 + s_r));
                smin += a.min(c);
                smax += a.max(c);
            }
            lo[j * kk + k] = (smin / (1.0 - s_l)).min(smin / (1.0 + s_l));
            hi[j * kk + k] = (smax / (1.0 - s_l)).max(smax / (1.0 + s_l));
        }
    }
    (lo, hi)
}

/// Everything the hot loop reads, precomputed.
struct Plan<'a> {
    kin: &'a Kinematics,
    cfg: &'a McConfig,
    bins: usize,
    /// Per cell: histogram origin and 1 / bin width (0 for an empty range).
    cell_lo: Vec<f64>,
    cell_inv_w: Vec<f64>,
    /// Per muscle: peak histogram origin / inverse width (lengthening, shortening).
    pl_lo: Vec<f64>,
    pl_inv_w: Vec<f64>,
    pl_hi: Vec<f64>,
    ps_lo: Vec<f64>,
    ps_inv_w: Vec<f64>,
    ps_hi: Vec<f64>,
    /// Muscles with at least one entry (the rest are identically zero).
    active: Vec<usize>,
    block_len: u64,
    n_blocks: u64,
    /// Iterations per tile inside a block.
    tile: usize,
    /// The instruction set the kernels run in.
    isa: Isa,
}

/// Worker-owned accumulator; combining two is exact and order-independent.
struct Acc {
    min: Vec<f64>,
    max: Vec<f64>,
    hist: Vec<u32>,
    wsum: Vec<i128>,
    pl_hist: Vec<u64>,
    ps_hist: Vec<u64>,
    pl_min: Vec<f64>,
    pl_max: Vec<f64>,
    ps_min: Vec<f64>,
    ps_max: Vec<f64>,
    pl_sum: Vec<i128>,
    ps_sum: Vec<i128>,
    exceed: Vec<u64>,
    exceed_l: Vec<u64>,
    exceed_s: Vec<u64>,
    /// (block, fixed-point sum of the convergence muscle's peaks in the block).
    conv_blocks: Vec<(u64, i128)>,
}

impl Acc {
    fn new(p: &Plan) -> Self {
        let (n, kk, nnz) = (p.kin.n_muscles, p.kin.n_intervals, p.kin.entries.len());
        let cells = n * kk;
        Acc {
            min: vec![f64::INFINITY; cells],
            max: vec![f64::NEG_INFINITY; cells],
            hist: vec![0; cells * p.bins],
            wsum: vec![0; nnz],
            pl_hist: vec![0; n * PEAK_BINS],
            ps_hist: vec![0; n * PEAK_BINS],
            pl_min: vec![f64::INFINITY; n],
            pl_max: vec![f64::NEG_INFINITY; n],
            ps_min: vec![f64::INFINITY; n],
            ps_max: vec![f64::NEG_INFINITY; n],
            pl_sum: vec![0; n],
            ps_sum: vec![0; n],
            exceed: vec![0; n],
            exceed_l: vec![0; n],
            exceed_s: vec![0; n],
            conv_blocks: Vec::new(),
        }
    }

    fn merge(mut self, o: Acc) -> Acc {
        fn mins(a: &mut [f64], b: &[f64]) {
            a.iter_mut().zip(b).for_each(|(x, y)| *x = x.min(*y));
        }
        fn maxs(a: &mut [f64], b: &[f64]) {
            a.iter_mut().zip(b).for_each(|(x, y)| *x = x.max(*y));
        }
        fn adds<T: Copy + std::ops::AddAssign>(a: &mut [T], b: &[T]) {
            a.iter_mut().zip(b).for_each(|(x, y)| *x += *y);
        }
        mins(&mut self.min, &o.min);
        maxs(&mut self.max, &o.max);
        adds(&mut self.hist, &o.hist);
        adds(&mut self.wsum, &o.wsum);
        adds(&mut self.pl_hist, &o.pl_hist);
        adds(&mut self.ps_hist, &o.ps_hist);
        mins(&mut self.pl_min, &o.pl_min);
        maxs(&mut self.pl_max, &o.pl_max);
        mins(&mut self.ps_min, &o.ps_min);
        maxs(&mut self.ps_max, &o.ps_max);
        adds(&mut self.pl_sum, &o.pl_sum);
        adds(&mut self.ps_sum, &o.ps_sum);
        adds(&mut self.exceed, &o.exceed);
        adds(&mut self.exceed_l, &o.exceed_l);
        adds(&mut self.exceed_s, &o.exceed_s);
        self.conv_blocks.extend(o.conv_blocks);
        self
    }
}

/// Pass 2's result for one block: last out-of-tolerance count, checkpoints.
type BlockConvergence = (Option<u64>, Vec<(u64, f64)>);

/// Per-block scratch (allocated once per block, never per iteration).
struct Scratch {
    /// w_e[t] = f_ij / g_j at `e * tile + t`.
    w: Vec<f64>,
    /// Per-iteration values over a tile (the convergence quantity).
    v: Vec<f64>,
    pmax: Vec<f64>,
    pmin: Vec<f64>,
    /// Block sums of the weights and of the peaks (f64 within a block).
    bw: Vec<f64>,
    bpl: Vec<f64>,
    bps: Vec<f64>,
    /// Histogram bins ([`bin_of`]) of a cell's velocities over a tile; of the
    /// per-iteration peak lengthening and shortening.
    bins: Vec<f64>,
    bins2: Vec<f64>,
    /// Iteration keys of a tile, and 1 / g_j of one muscle over the tile.
    keys: Vec<u64>,
    inv_g_t: Vec<f64>,
}

impl<'a> Plan<'a> {
    fn new(kin: &'a Kinematics, cfg: &'a McConfig, lo: &[f64], hi: &[f64], isa: Isa) -> Self {
        let (n, kk) = (kin.n_muscles, kin.n_intervals);
        let bins = PERCENTILE_BINS;
        let inv = |lo: f64, hi: f64, b: usize| {
            let w = (hi - lo) / b as f64;
            if w > 0.0 && w.is_finite() {
                1.0 / w
            } else {
                0.0
            }
        };
        let cell_inv_w = lo.iter().zip(hi).map(|(&l, &h)| inv(l, h, bins)).collect();
        let (mut pl_lo, mut pl_inv_w, mut ps_lo, mut ps_inv_w) = (vec![], vec![], vec![], vec![]);
        let (mut pl_hi, mut ps_hi) = (vec![], vec![]);
        for j in 0..n {
            let (l, h) = (&lo[j * kk..(j + 1) * kk], &hi[j * kk..(j + 1) * kk]);
            let (pll, plh) = (max_of(l), max_of(h));
            let (psl, psh) = (min_of(l), min_of(h));
            pl_lo.push(pll);
            pl_hi.push(plh);
            ps_hi.push(psh);
            pl_inv_w.push(inv(pll, plh, PEAK_BINS));
            ps_lo.push(psl);
            ps_inv_w.push(inv(psl, psh, PEAK_BINS));
        }
        let nnz = kin.entries.len();
        let work = (nnz * kk + n * kk + nnz + n).max(1);
        let tile = (TILE_VALUES / nnz.max(1)).clamp(1, TILE);
        let block_len = (BLOCK_WORK / work).clamp(1, 65_535) as u64;
        Plan {
            kin,
            cfg,
            bins,
            cell_lo: lo.to_vec(),
            cell_inv_w,
            pl_lo,
            pl_inv_w,
            pl_hi,
            ps_lo,
            ps_inv_w,
            ps_hi,
            active: (0..n).filter(|&j| !kin.entries_of(j).is_empty()).collect(),
            block_len,
            n_blocks: cfg.iterations.div_ceil(block_len),
            tile,
            isa,
        }
    }

    fn scratch(&self) -> Scratch {
        let (nnz, n) = (self.kin.entries.len(), self.kin.n_muscles);
        Scratch {
            w: vec![0.0; nnz * self.tile],
            v: vec![0.0; self.tile],
            pmax: vec![0.0; self.tile],
            pmin: vec![0.0; self.tile],
            bw: vec![0.0; nnz],
            bpl: vec![0.0; n],
            bps: vec![0.0; n],
            bins: vec![0.0; self.tile],
            bins2: vec![0.0; self.tile],
            keys: vec![0; self.tile],
            inv_g_t: vec![0.0; self.tile],
        }
    }

    fn block_range(&self, b: u64) -> std::ops::Range<u64> {
        let start = b * self.block_len;
        start..(start + self.block_len).min(self.cfg.iterations)
    }

    /// Keys of iterations t0..t0 + tl into `s.keys`.
    #[inline(always)]
    fn tile_keys(&self, t0: u64, tl: usize, s: &mut Scratch) {
        for (t, key) in s.keys[..tl].iter_mut().enumerate() {
            *key = iteration_key(self.cfg.seed, t0 + t as u64);
        }
    }

    /// Muscle j's weights w_e[t] = f_ij / g_j over a tile (keys in `s.keys`),
    /// at `s.w[e * tile + t]`.
    #[inline(always)]
    fn draw_tile(&self, j: usize, tl: usize, s: &mut Scratch) {
        let (m, n) = (self.kin.n_dofs as u64, self.kin.n_muscles as u64);
        let (sr, sl) = (self.cfg.moment_arm_spread, self.cfg.fiber_length_spread);
        let keys = &s.keys[..tl];
        let ig = &mut s.inv_g_t[..tl];
        if sl > 0.0 {
            let d = m * n + j as u64;
            for (g, &key) in ig.iter_mut().zip(keys) {
                *g = 1.0 / ((1.0 - sl) + 2.0 * sl * uniform(key, d));
            }
        } else {
            ig.fill(1.0);
        }
        for e in self.kin.entries_of(j) {
            let (i, _) = self.kin.entries[e];
            let w = &mut s.w[e * self.tile..e * self.tile + tl];
            if i == LENGTH_RESIDUAL {
                w.copy_from_slice(ig);
                continue;
            }
            let d = j as u64 * m + i as u64;
            for ((w, &key), &g) in w.iter_mut().zip(keys).zip(ig.iter()) {
                *w = ((1.0 - sr) + 2.0 * sr * uniform(key, d)) * g;
            }
        }
    }

    /// Pass 1 over one block, in tiles of `tile` iterations: draw every weight of
    /// the tile, then for each cell run over the tile's iterations (cell-major), so
    /// the cell's histogram stays in L1 and the inner loops are dense over t.
    fn run_block(&self, b: u64, acc: &mut Acc, s: &mut Scratch) {
        struct Pass1<'p, 'a, 's> {
            plan: &'p Plan<'a>,
            b: u64,
            acc: &'s mut Acc,
            s: &'s mut Scratch,
        }
        impl LaneJob for Pass1<'_, '_, '_> {
            type Out = ();
            #[inline(always)]
            fn run<V: Lanes>(self) {
                self.plan.run_block_with::<V>(self.b, self.acc, self.s)
            }
        }
        in_isa(
            self.isa,
            Pass1 {
                plan: self,
                b,
                acc,
                s,
            },
        )
    }

    #[inline(always)]
    fn run_block_with<V: Lanes>(&self, b: u64, acc: &mut Acc, s: &mut Scratch) {
        let kk = self.kin.n_intervals;
        let thr = self.cfg.threshold;
        let conv = self.cfg.convergence_muscle;
        let tile = self.tile;
        s.bw.fill(0.0);
        s.bpl.fill(0.0);
        s.bps.fill(0.0);
        let mut conv_sum = 0.0;
        let range = self.block_range(b);
        let mut t0 = range.start;
        while t0 < range.end {
            let tl = (range.end - t0).min(tile as u64) as usize;
            self.tile_keys(t0, tl, s);
            for &j in &self.active {
                self.draw_tile(j, tl, s);
            }
            for (e, bw) in s.bw.iter_mut().enumerate() {
                *bw += sum_lanes(&s.w[e * tile..e * tile + tl]);
            }
            for &j in &self.active {
                let pmax = &mut s.pmax[..tl];
                let pmin = &mut s.pmin[..tl];
                pmax.fill(f64::NEG_INFINITY);
                pmin.fill(f64::INFINITY);
                let es = self.kin.entries_of(j);
                for k in 0..kk {
                    let c = j * kk + k;
                    let (mn, mx) = cell_tile::<V>(
                        &s.w,
                        tile,
                        es.clone(),
                        &self.kin.base,
                        kk,
                        k,
                        pmax,
                        pmin,
                        &mut s.bins[..tl],
                        (self.cell_lo[c], self.cell_inv_w[c]),
                        (acc.min[c], acc.max[c]),
                    );
                    acc.min[c] = mn;
                    acc.max[c] = mx;
                    let hist: &mut [u32; PERCENTILE_BINS] = (&mut acc.hist
                        [c * PERCENTILE_BINS..(c + 1) * PERCENTILE_BINS])
                        .try_into()
                        .expect("PERCENTILE_BINS counters per cell");
                    for &ix in &s.bins[..tl] {
                        hist[(ix.to_bits() & 255) as usize] += 1;
                    }
                }
                let top = (PEAK_BINS - 1) as f64;
                let (bl, bs) = (&mut s.bins[..tl], &mut s.bins2[..tl]);
                let pl = (self.pl_lo[j], self.pl_inv_w[j]);
                let (a, z) = bins_tile::<V>(pmax, pl, top, bl, (acc.pl_min[j], acc.pl_max[j]));
                (acc.pl_min[j], acc.pl_max[j]) = (a, z);
                let ps = (self.ps_lo[j], self.ps_inv_w[j]);
                let (a, z) = bins_tile::<V>(pmin, ps, top, bs, (acc.ps_min[j], acc.ps_max[j]));
                (acc.ps_min[j], acc.ps_max[j]) = (a, z);
                let plh = &mut acc.pl_hist[j * PEAK_BINS..(j + 1) * PEAK_BINS];
                let psh = &mut acc.ps_hist[j * PEAK_BINS..(j + 1) * PEAK_BINS];
                for (&l, &h) in bl.iter().zip(bs.iter()) {
                    plh[(l.to_bits() % PEAK_BINS as u64) as usize] += 1;
                    psh[(h.to_bits() % PEAK_BINS as u64) as usize] += 1;
                }
                s.bpl[j] += sum_lanes(pmax);
                s.bps[j] += sum_lanes(pmin);
                let (mut el, mut es, mut ea) = (0u64, 0u64, 0u64);
                for (&p, &q) in pmax.iter().zip(pmin.iter()) {
                    let (l, h) = (p > thr, q < -thr);
                    el += l as u64;
                    es += h as u64;
                    ea += (l | h) as u64;
                }
                acc.exceed_l[j] += el;
                acc.exceed_s[j] += es;
                acc.exceed[j] += ea;
                if j == conv {
                    let q = self.cfg.convergence_quantity;
                    for (x, (&p, &m)) in s.v.iter_mut().zip(pmax.iter().zip(pmin.iter())) {
                        *x = q.of(p, m);
                    }
                    conv_sum += sum_lanes(&s.v[..tl]);
                }
            }
            t0 += tl as u64;
        }
        acc.wsum
            .iter_mut()
            .zip(&s.bw)
            .for_each(|(a, x)| *a += to_fixed(*x));
        acc.pl_sum
            .iter_mut()
            .zip(&s.bpl)
            .for_each(|(a, x)| *a += to_fixed(*x));
        acc.ps_sum
            .iter_mut()
            .zip(&s.bps)
            .for_each(|(a, x)| *a += to_fixed(*x));
        acc.conv_blocks.push((b, to_fixed(conv_sum)));
    }

    /// Pass 2 over one block: the convergence muscle's running mean starting from
    /// `prefix` (sum of its peaks before the block). Returns the last iteration
    /// count in the block whose running mean is out of tolerance, and checkpoints.
    /// The peaks come from the same kernel as pass 1's, so they are the same bits.
    fn convergence_block(
        &self,
        b: u64,
        prefix: f64,
        target: f64,
        s: &mut Scratch,
    ) -> BlockConvergence {
        struct Pass2<'p, 'a, 's> {
            plan: &'p Plan<'a>,
            b: u64,
            prefix: f64,
            target: f64,
            s: &'s mut Scratch,
        }
        impl LaneJob for Pass2<'_, '_, '_> {
            type Out = BlockConvergence;
            #[inline(always)]
            fn run<V: Lanes>(self) -> BlockConvergence {
                self.plan
                    .convergence_block_with::<V>(self.b, self.prefix, self.target, self.s)
            }
        }
        let job = Pass2 {
            plan: self,
            b,
            prefix,
            target,
            s,
        };
        in_isa(self.isa, job)
    }

    #[inline(always)]
    fn convergence_block_with<V: Lanes>(
        &self,
        b: u64,
        prefix: f64,
        target: f64,
        s: &mut Scratch,
    ) -> BlockConvergence {
        let j = self.cfg.convergence_muscle;
        let (kk, n) = (self.kin.n_intervals, self.cfg.iterations);
        let step = (n / 400).max(1);
        let tol = CONVERGENCE_TOLERANCE * target.abs();
        let es = self.kin.entries_of(j);
        let mut sum = prefix;
        let mut last_bad = None;
        let mut points = Vec::new();
        let range = self.block_range(b);
        let mut t0 = range.start;
        while t0 < range.end {
            let tl = (range.end - t0).min(self.tile as u64) as usize;
            let x = &mut s.v[..tl];
            if es.is_empty() {
                x.fill(0.0);
            } else {
                self.tile_keys(t0, tl, s);
                self.draw_tile(j, tl, s);
                let (pmax, pmin) = (&mut s.pmax[..tl], &mut s.pmin[..tl]);
                pmax.fill(f64::NEG_INFINITY);
                pmin.fill(f64::INFINITY);
                for k in 0..kk {
                    cell_tile::<V>(
                        &s.w,
                        self.tile,
                        es.clone(),
                        &self.kin.base,
                        kk,
                        k,
                        pmax,
                        pmin,
                        &mut s.bins[..tl],
                        (0.0, 0.0),
                        (0.0, 0.0),
                    );
                }
                let q = self.cfg.convergence_quantity;
                for (x, (&p, &m)) in s.v[..tl].iter_mut().zip(pmax.iter().zip(pmin.iter())) {
                    *x = q.of(p, m);
                }
            }
            for (dt, &x) in s.v[..tl].iter().enumerate() {
                sum += x;
                let t = t0 + dt as u64 + 1;
                let mean = sum / t as f64;
                if (mean - target).abs() > tol {
                    last_bad = Some(t);
                }
                if t <= 100 || t.is_multiple_of(step) || t == n {
                    points.push((t, mean));
                }
            }
            t0 += tl as u64;
        }
        (last_bad, points)
    }
}

/// A computation generic over the lane type, run by [`in_isa`].
trait LaneJob {
    type Out;
    fn run<V: Lanes>(self) -> Self::Out;
}

/// `job.run::<V>()` with the lanes of `isa`, compiled for that instruction set.
fn in_isa<J: LaneJob>(isa: Isa, job: J) -> J::Out {
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => {
            #[target_feature(enable = "avx512f,avx512dq")]
            fn avx512<J: LaneJob>(job: J) -> J::Out {
                job.run::<x86::Avx512>()
            }
            // SAFETY: `Isa::Avx512` is only chosen when the CPU has it.
            unsafe { avx512(job) }
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => {
            #[target_feature(enable = "avx2")]
            fn avx2<J: LaneJob>(job: J) -> J::Out {
                job.run::<x86::Avx>()
            }
            // SAFETY: `Isa::Avx2` is only chosen when the CPU has it.
            unsafe { avx2(job) }
        }
        _ => job.run::<f64>(),
    }
}

/// 2^52: at this magnitude f64 spacing is 1, so adding 2^52 - 1/2 to y >= 0 rounds
/// y - 1/2 to an integer in the low mantissa bits.
const ROUND_MAGIC: f64 = 4_503_599_627_370_496.0;

#[inline(always)]
fn fmin(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

#[inline(always)]
fn fmax(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// Histogram bin of y = (x - lo) / width, as the f64 2^52 + b (b = bits & 255):
/// b = round(y - 1/2) clamped to 0..=255, i.e. floor(y) except that an exact bin
/// edge may go to either neighbouring bin (which the error bound allows). It is
/// monotone in y; NaN goes to bin 0.
#[inline(always)]
fn bin_of<V: Lanes>(y: V, top: V) -> V {
    let z = y.add(V::splat(ROUND_MAGIC - 0.5));
    z.max(V::splat(ROUND_MAGIC)).min(top)
}

/// Sum of `x` in eight interleaved partial sums (a fixed order, so the same
/// bits in every code path; independent chains, so it pipelines).
#[inline(always)]
fn sum_lanes(x: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let chunks = x.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..8 {
            acc[l] += c[l];
        }
    }
    for (a, &r) in acc.iter_mut().zip(rest) {
        *a += r;
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
}

/// Histogram bins ([`bin_of`], over [lo, lo + (top + 1) / inv)) of `x` into
/// `bins`, and the running (min, max) of `x`.
#[inline(always)]
fn bins_tile<V: Lanes>(
    x: &[f64],
    (lo, inv): (f64, f64),
    top: f64,
    bins: &mut [f64],
    (mn, mx): (f64, f64),
) -> (f64, f64) {
    let n = x.len();
    assert!(bins.len() == n);
    let full = n / V::N * V::N;
    let (vlo, vinv, vtop) = (V::splat(lo), V::splat(inv), V::splat(ROUND_MAGIC + top));
    let (mut amin, mut amax) = (V::splat(mn), V::splat(mx));
    let (mut smin, mut smax) = (mn, mx);
    let mut t = 0;
    // SAFETY: t + N <= n = bins.len().
    unsafe {
        while t < full {
            let v = V::load(x.as_ptr().add(t));
            amin = v.min(amin);
            amax = v.max(amax);
            bin_of(v.sub(vlo).mul(vinv), vtop).store(bins.as_mut_ptr().add(t));
            t += V::N;
        }
    }
    for t in full..n {
        let v = x[t];
        smin = fmin(v, smin);
        smax = fmax(v, smax);
        bins[t] = bin_of((v - lo) * inv, ROUND_MAGIC + top);
    }
    (fmin(amin.hmin(), smin), fmax(amax.hmax(), smax))
}

/// f64 lanes for the cell kernel. Every implementation performs the same IEEE
/// operations per lane (no fused multiply-add), so results are bit-identical
/// whichever is used. `min(a, b)` is `if a < b { a } else { b }` and `max` the
/// same with `>` (the x86 MINPD/MAXPD semantics).
trait Lanes: Copy {
    const N: usize;
    /// # Safety
    /// `p` is valid for reading `N` f64 and the CPU has the type's features.
    unsafe fn load(p: *const f64) -> Self;
    /// # Safety
    /// `p` is valid for writing `N` f64 and the CPU has the type's features.
    unsafe fn store(self, p: *mut f64);
    fn splat(x: f64) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn min(self, o: Self) -> Self;
    fn max(self, o: Self) -> Self;
    /// Smallest / largest lane.
    fn hmin(self) -> f64;
    fn hmax(self) -> f64;
}

impl Lanes for f64 {
    const N: usize = 1;
    #[inline(always)]
    unsafe fn load(p: *const f64) -> Self {
        unsafe { *p }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f64) {
        unsafe { *p = self }
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self + o
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self - o
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self * o
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        fmin(self, o)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        fmax(self, o)
    }
    #[inline(always)]
    fn hmin(self) -> f64 {
        self
    }
    #[inline(always)]
    fn hmax(self) -> f64 {
        self
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Lanes, fmax, fmin};
    use std::arch::x86_64::*;

    /// Implements [`Lanes`] for a pair of registers of `$w` f64 each.
    ///
    /// SAFETY of the safe methods: values of these types are only created in
    /// code compiled for, and entered after run-time detection of, their
    /// instruction set (`Plan::run_block`; the tests check `Isa::available`).
    macro_rules! register_pair {
        ($name:ident, $reg:ty, $w:literal, $load:ident, $store:ident, $set1:ident,
         $($op:ident = $intr:ident),*) => {
            #[derive(Clone, Copy)]
            pub(super) struct $name([$reg; 2]);

            impl Lanes for $name {
                const N: usize = 2 * $w;
                #[inline(always)]
                unsafe fn load(p: *const f64) -> Self {
                    unsafe { $name([$load(p), $load(p.add($w))]) }
                }
                #[inline(always)]
                unsafe fn store(self, p: *mut f64) {
                    unsafe {
                        $store(p, self.0[0]);
                        $store(p.add($w), self.0[1]);
                    }
                }
                #[inline(always)]
                fn splat(x: f64) -> Self {
                    unsafe { $name([$set1(x); 2]) }
                }
                $(
                    #[inline(always)]
                    fn $op(self, o: Self) -> Self {
                        unsafe { $name([$intr(self.0[0], o.0[0]), $intr(self.0[1], o.0[1])]) }
                    }
                )*
                #[inline(always)]
                fn hmin(self) -> f64 {
                    let mut a = [0.0; 2 * $w];
                    // SAFETY: `a` holds N f64.
                    unsafe { self.store(a.as_mut_ptr()) };
                    a.into_iter().fold(f64::INFINITY, fmin)
                }
                #[inline(always)]
                fn hmax(self) -> f64 {
                    let mut a = [0.0; 2 * $w];
                    // SAFETY: `a` holds N f64.
                    unsafe { self.store(a.as_mut_ptr()) };
                    a.into_iter().fold(f64::NEG_INFINITY, fmax)
                }
            }
        };
    }

    register_pair!(
        Avx,
        __m256d,
        4,
        _mm256_loadu_pd,
        _mm256_storeu_pd,
        _mm256_set1_pd,
        add = _mm256_add_pd,
        sub = _mm256_sub_pd,
        mul = _mm256_mul_pd,
        min = _mm256_min_pd,
        max = _mm256_max_pd
    );
    register_pair!(
        Avx512,
        __m512d,
        8,
        _mm512_loadu_pd,
        _mm512_storeu_pd,
        _mm512_set1_pd,
        add = _mm512_add_pd,
        sub = _mm512_sub_pd,
        mul = _mm512_mul_pd,
        min = _mm512_min_pd,
        max = _mm512_max_pd
    );
}

/// One cell (j, k) over a tile of `tl = pmax.len()` iterations:
/// v_t = sum_e w_e[t] base_ek (the nominal's summation order), the cell's running
/// (min, max), the per-iteration peaks `pmax`/`pmin` (elementwise), and each
/// velocity's histogram bin ([`bin_of`], over [lo, lo + 256 / inv)) in `bins`.
/// Weights of entry e are at `w[e * stride..][..tl]`, coefficients at
/// `base[e * kk + k]`. Velocities are finite (checked bounds), so the
/// comparisons are exact min/max.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn cell_tile<V: Lanes>(
    w: &[f64],
    stride: usize,
    es: std::ops::Range<usize>,
    base: &[f64],
    kk: usize,
    k: usize,
    pmax: &mut [f64],
    pmin: &mut [f64],
    bins: &mut [f64],
    (lo, inv): (f64, f64),
    (mn, mx): (f64, f64),
) -> (f64, f64) {
    let tl = pmax.len();
    assert!(bins.len() == tl && pmin.len() == tl && !es.is_empty());
    assert!(es.end * kk <= base.len() && (es.end - 1) * stride + tl <= w.len());
    let full = tl / V::N * V::N;
    let (vlo, vinv) = (V::splat(lo), V::splat(inv));
    let top = ROUND_MAGIC + (PERCENTILE_BINS - 1) as f64;
    let vtop = V::splat(top);
    let (mut amin, mut amax) = (V::splat(mn), V::splat(mx));
    let (mut smin, mut smax) = (mn, mx);
    let b0 = base[es.start * kk + k];
    let wp = w.as_ptr();
    let mut t = 0;
    // SAFETY: t + N <= tl and the asserts bound every pointer offset.
    unsafe {
        while t < full {
            let mut v = V::load(wp.add(es.start * stride + t)).mul(V::splat(b0));
            for e in es.start + 1..es.end {
                let be = V::splat(*base.get_unchecked(e * kk + k));
                v = v.add(V::load(wp.add(e * stride + t)).mul(be));
            }
            amin = v.min(amin);
            amax = v.max(amax);
            let pm = pmax.as_mut_ptr().add(t);
            v.max(V::load(pm)).store(pm);
            let pn = pmin.as_mut_ptr().add(t);
            v.min(V::load(pn)).store(pn);
            bin_of(v.sub(vlo).mul(vinv), vtop).store(bins.as_mut_ptr().add(t));
            t += V::N;
        }
        while t < tl {
            let mut v = *wp.add(es.start * stride + t) * b0;
            for e in es.start + 1..es.end {
                v += *wp.add(e * stride + t) * *base.get_unchecked(e * kk + k);
            }
            smin = fmin(v, smin);
            smax = fmax(v, smax);
            pmax[t] = fmax(v, pmax[t]);
            pmin[t] = fmin(v, pmin[t]);
            bins[t] = bin_of((v - lo) * inv, top);
            t += 1;
        }
    }
    (fmin(amin.hmin(), smin), fmax(amax.hmax(), smax))
}

fn max_of(x: &[f64]) -> f64 {
    x.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

fn min_of(x: &[f64]) -> f64 {
    x.iter().copied().fold(f64::INFINITY, f64::min)
}

/// Nearest-rank percentile (rank ceil(pct N / 100)) estimated from a histogram over
/// [lo, lo + B w], interpolated within its bin and clamped to [min, max].
pub fn percentile_from_histogram(
    counts: &[u32],
    lo: f64,
    width: f64,
    pct: u64,
    min: f64,
    max: f64,
) -> f64 {
    let n: u64 = counts.iter().map(|&c| c as u64).sum();
    if n == 0 {
        return f64::NAN;
    }
    let rank = (pct * n).div_ceil(100).max(1);
    let mut before = 0u64;
    for (b, &c) in counts.iter().enumerate() {
        let c = c as u64;
        if c > 0 && before + c >= rank {
            let frac = (rank - before) as f64 - 0.5;
            let x = lo + width * (b as f64 + frac / c as f64);
            return x.clamp(min, max);
        }
        before += c;
    }
    max
}

/// Runs the Monte Carlo (callers validate `cfg`: spreads in [0, 1), a muscle
/// index in range; [`super::analyse`] does). Progress: N units, one per iteration
/// of the statistics pass (the convergence pass after it reruns one muscle and
/// is not counted); cancellation is checked before every block. The kernels use the widest
/// instruction set the CPU has ([`Isa::detect`]); the results do not depend on it.
pub(crate) fn run(
    kin: &Kinematics,
    cfg: &McConfig,
    control: &Control,
) -> Result<MonteCarloStats, Cancelled> {
    run_with(kin, cfg, control, Isa::detect())
}

/// [`run`] with the kernels in `isa` (which the CPU must have: see [`Isa::available`]).
fn run_with(
    kin: &Kinematics,
    cfg: &McConfig,
    control: &Control,
    isa: Isa,
) -> Result<MonteCarloStats, Cancelled> {
    let range = Ranges::new(kin, cfg);
    let plan = Plan::new(kin, cfg, &range.lo, &range.hi, isa);
    control.set_total(cfg.iterations);
    let acc = statistics_pass(&plan, 0..plan.n_blocks, control)?;
    finish_with(&plan, &range, acc, control)
}

/// The statistics of the iterations of some whole blocks (pass 1), to be combined
/// with the other blocks' by `finish`. Combining is exact, so a run split into
/// block ranges computed anywhere gives the bits of the run done at once.
pub struct Partial(Acc);

/// Iterations per block of the Monte Carlo of `cfg` on `kin` (it depends only on
/// the problem's size); a split run cuts its iterations at multiples of it.
pub fn block_iterations(kin: &Kinematics, cfg: &McConfig) -> u64 {
    plan_of(kin, cfg).block_len
}

/// Pass 1 over the iterations `iterations` (from and to multiples of
/// [`block_iterations`], or to N), one progress unit per iteration.
pub(crate) fn partial(
    kin: &Kinematics,
    cfg: &McConfig,
    iterations: std::ops::Range<u64>,
    control: &Control,
) -> Result<Partial, Cancelled> {
    let plan = plan_of(kin, cfg);
    let first = iterations.start / plan.block_len;
    let end = iterations.end.div_ceil(plan.block_len).min(plan.n_blocks);
    Ok(Partial(statistics_pass(&plan, first..end, control)?))
}

impl Partial {
    /// The statistics of both partials' blocks (exact, in any order).
    pub fn combine(self, other: Partial) -> Partial {
        Partial(self.0.merge(other.0))
    }
}

/// The statistics from the combined partial of every block: pass 2 (the
/// convergence muscle's running mean) and the summaries.
pub(crate) fn finish(
    kin: &Kinematics,
    cfg: &McConfig,
    all: Partial,
    control: &Control,
) -> Result<MonteCarloStats, Cancelled> {
    let range = Ranges::new(kin, cfg);
    let plan = Plan::new(kin, cfg, &range.lo, &range.hi, Isa::detect());
    finish_with(&plan, &range, all.0, control)
}

/// The analytic range of every cell ([`analytic_range`]).
struct Ranges {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Ranges {
    fn new(kin: &Kinematics, cfg: &McConfig) -> Self {
        let (lo, hi) = analytic_range(kin, cfg.moment_arm_spread, cfg.fiber_length_spread);
        Ranges { lo, hi }
    }
}

/// The plan of `cfg` on `kin` in the widest instruction set.
fn plan_of<'a>(kin: &'a Kinematics, cfg: &'a McConfig) -> Plan<'a> {
    let range = Ranges::new(kin, cfg);
    Plan::new(kin, cfg, &range.lo, &range.hi, Isa::detect())
}

/// Pass 1 over `blocks`: every statistic but the running mean.
fn statistics_pass(
    plan: &Plan,
    blocks: std::ops::Range<u64>,
    control: &Control,
) -> Result<Acc, Cancelled> {
    // Few enough pieces that accumulators (cells x bins counters each) stay few.
    let n = blocks.end.saturating_sub(blocks.start);
    let min_len = (n / (8 * rayon::current_num_threads() as u64)).max(1) as usize;
    (blocks.start as usize..blocks.end as usize)
        .into_par_iter()
        .with_min_len(min_len)
        .try_fold(
            || (Acc::new(plan), plan.scratch()),
            |(mut acc, mut s), b| {
                let b = b as u64;
                control.check()?;
                plan.run_block(b, &mut acc, &mut s);
                control.advance(plan.block_range(b).end - plan.block_range(b).start);
                Ok::<_, Cancelled>((acc, s))
            },
        )
        .map(|r| r.map(|(acc, _)| acc))
        .try_reduce_with(|a, b| Ok(a.merge(b)))
        .unwrap_or_else(|| Ok(Acc::new(plan)))
}

/// Pass 2 and the summaries from the combined pass-1 statistics of all blocks.
fn finish_with(
    plan: &Plan,
    range: &Ranges,
    acc: Acc,
    control: &Control,
) -> Result<MonteCarloStats, Cancelled> {
    let (kin, cfg) = (plan.kin, plan.cfg);
    let convergence = convergence_pass(plan, &acc.conv_blocks, control)?;
    let cells = cell_stats(plan, range, &acc);
    let n = kin.n_muscles;
    let nf = cfg.iterations.max(1) as f64;
    let peaks = |lo: &[f64], hi: &[f64], hist: &[u64], mn: &[f64], mx: &[f64], sum: &[i128]| {
        (0..n)
            .map(|j| {
                if kin.entries_of(j).is_empty() || cfg.iterations == 0 {
                    return PeakStats::idle(cfg.iterations);
                }
                PeakStats {
                    min: mn[j],
                    max: mx[j],
                    mean: from_fixed(sum[j]) / nf,
                    histogram: Histogram {
                        lo: lo[j],
                        hi: hi[j],
                        counts: hist[j * PEAK_BINS..(j + 1) * PEAK_BINS].to_vec(),
                    },
                }
            })
            .collect()
    };
    let (p, a) = (plan, &acc);
    let peak_lengthening = peaks(
        &p.pl_lo, &p.pl_hi, &a.pl_hist, &a.pl_min, &a.pl_max, &a.pl_sum,
    );
    let peak_shortening = peaks(
        &p.ps_lo, &p.ps_hi, &a.ps_hist, &a.ps_min, &a.ps_max, &a.ps_sum,
    );
    Ok(MonteCarloStats {
        config: cfg.clone(),
        n_muscles: n,
        n_intervals: kin.n_intervals,
        min: cells.min,
        max: cells.max,
        mean: cells.mean,
        p05: cells.p05,
        p95: cells.p95,
        percentile_error_bound: cells.bound,
        analytic_min: range.lo.clone(),
        analytic_max: range.hi.clone(),
        percentile_bins: plan.bins,
        peak_lengthening,
        peak_shortening,
        exceed_count: acc.exceed,
        exceed_lengthening_count: acc.exceed_l,
        exceed_shortening_count: acc.exceed_s,
        convergence,
    })
}

impl PeakStats {
    /// A muscle that does not move (or no iterations): every peak is 0.
    fn idle(iterations: u64) -> PeakStats {
        let mut counts = vec![0; PEAK_BINS];
        counts[0] = iterations;
        PeakStats {
            min: 0.0,
            max: 0.0,
            mean: 0.0,
            histogram: Histogram {
                lo: 0.0,
                hi: 0.0,
                counts,
            },
        }
    }
}

/// Pass 2: the convergence muscle's running mean M(t), block by block from the
/// fixed-point prefix sums of pass 1's block sums, and t*.
fn convergence_pass(
    plan: &Plan,
    block_sums: &[(u64, i128)],
    control: &Control,
) -> Result<Convergence, Cancelled> {
    let cfg = plan.cfg;
    let mut blocks = block_sums.to_vec();
    blocks.sort_unstable_by_key(|&(b, _)| b);
    let mut prefix = Vec::with_capacity(blocks.len());
    let mut total: i128 = 0;
    for &(_, s) in &blocks {
        prefix.push(from_fixed(total));
        total += s;
    }
    let target = from_fixed(total) / cfg.iterations.max(1) as f64;
    let per_block: Vec<BlockConvergence> = (0..plan.n_blocks)
        .into_par_iter()
        .map_init(
            || plan.scratch(),
            |s, b| {
                control.check()?;
                Ok(plan.convergence_block(b, prefix[b as usize], target, s))
            },
        )
        .collect::<Result<_, Cancelled>>()?;
    let last_bad = per_block.iter().filter_map(|(l, _)| *l).max();
    let iterations_to_converge = match last_bad {
        None => Some(1),
        Some(t) if t < cfg.iterations => Some(t + 1),
        Some(_) => None,
    };
    Ok(Convergence {
        muscle: cfg.convergence_muscle,
        quantity: cfg.convergence_quantity,
        tolerance: CONVERGENCE_TOLERANCE,
        final_mean: target,
        iterations_to_converge,
        running_mean: per_block.into_iter().flat_map(|(_, p)| p).collect(),
    })
}

/// Per-cell summaries (muscle-major).
struct CellStats {
    min: Vec<f64>,
    max: Vec<f64>,
    mean: Vec<f64>,
    p05: Vec<f64>,
    p95: Vec<f64>,
    bound: Vec<f64>,
}

/// mean_jk = sum_i wbar_ij base_ijk from the exact weight sums; min, max and the
/// percentiles of each cell's histogram (0 for muscles that do not move).
fn cell_stats(plan: &Plan, range: &Ranges, acc: &Acc) -> CellStats {
    let (kin, cfg) = (plan.kin, plan.cfg);
    let (n, kk) = (kin.n_muscles, kin.n_intervals);
    let cells = n * kk;
    let nf = cfg.iterations.max(1) as f64;
    let wbar: Vec<f64> = acc.wsum.iter().map(|&s| from_fixed(s) / nf).collect();
    let mut mean = vec![0.0; cells];
    for j in 0..n {
        for e in kin.entries_of(j) {
            let b = kin.series(e);
            for k in 0..kk {
                mean[j * kk + k] += wbar[e] * b[k];
            }
        }
    }
    let (mut min, mut max) = (acc.min.clone(), acc.max.clone());
    let (mut p05, mut p95, mut bound) = (vec![0.0; cells], vec![0.0; cells], vec![0.0; cells]);
    for c in 0..cells {
        if kin.entries_of(c / kk.max(1)).is_empty() || cfg.iterations == 0 {
            min[c] = 0.0;
            max[c] = 0.0;
            continue;
        }
        let width = (range.hi[c] - range.lo[c]) / plan.bins as f64;
        let counts = &acc.hist[c * plan.bins..(c + 1) * plan.bins];
        let w = if plan.cell_inv_w[c] > 0.0 { width } else { 0.0 };
        p05[c] = percentile_from_histogram(counts, range.lo[c], w, 5, min[c], max[c]);
        p95[c] = percentile_from_histogram(counts, range.lo[c], w, 95, min[c], max[c]);
        bound[c] = w;
    }
    CellStats {
        min,
        max,
        mean,
        p05,
        p95,
        bound,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random f64 in [0, 1) (test data only).
    fn rand01(i: u64) -> f64 {
        uniform(0x5EED, i)
    }

    /// `kernel::<V>(args)` with the lane type V of `isa`.
    macro_rules! in_lanes {
        ($isa:expr, $kernel:ident($($arg:expr),* $(,)?)) => {
            match $isa {
                Isa::Scalar => $kernel::<f64>($($arg),*),
                #[cfg(target_arch = "x86_64")]
                Isa::Avx2 => $kernel::<x86::Avx>($($arg),*),
                #[cfg(target_arch = "x86_64")]
                Isa::Avx512 => $kernel::<x86::Avx512>($($arg),*),
            }
        };
    }

    /// `f` run with every instruction set this CPU has.
    fn for_each_isa(mut f: impl FnMut(Isa)) {
        for isa in Isa::available() {
            f(isa)
        }
    }

    fn bins_in(isa: Isa, x: &[f64], lo_inv: (f64, f64), top: f64) -> (Vec<f64>, (f64, f64)) {
        let mut bins = vec![0.0; x.len()];
        let inf = (f64::INFINITY, f64::NEG_INFINITY);
        let r = in_lanes!(isa, bins_tile(x, lo_inv, top, &mut bins, inf));
        (bins, r)
    }

    #[test]
    fn bins_are_floor_clamped_in_every_instruction_set() {
        // y = x exactly (lo = 0, 1 / width = 1): floor(y) clamped to 0..=255; an
        // exact edge (integer y) may go to the bin below. NaN goes to bin 0.
        let mut y = vec![
            0.0, 1e-300, 1e-17, 0.3, 0.5, 0.99, 1.0, 1.5, 2.0, 127.5, 254.2, 254.99, 255.0, 255.5,
            255.999, 256.0, 300.0, 1e300, -0.0, -1e-17, -1.0, -1e300,
        ];
        y.extend((0..100).map(|i| 258.0 * rand01(i) - 1.0));
        for_each_isa(|isa| {
            let (bins, _) = bins_in(isa, &y, (0.0, 1.0), 255.0);
            for (&y, &b) in y.iter().zip(&bins) {
                let got = (b.to_bits() & 255) as f64;
                let want = y.floor().clamp(0.0, 255.0);
                let edge = y == y.floor() && (1.0..=255.0).contains(&y);
                assert!(
                    got == want || (edge && got == want - 1.0),
                    "{isa:?}: y = {y}: bin {got}, want {want}"
                );
            }
            let special = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
            let (bins, _) = bins_in(isa, &special, (0.0, 1.0), 63.0);
            let got: Vec<u64> = bins.iter().map(|b| b.to_bits() & 255).collect();
            assert_eq!(got, [0, 63, 0], "{isa:?}");
        });
    }

    #[test]
    fn bins_and_extremes_agree_across_instruction_sets() {
        // 263 values: full lanes and a scalar remainder in every instruction set.
        let x: Vec<f64> = (0..263).map(|i| 10.0 * rand01(i) - 4.0).collect();
        let (lo, w) = (-4.5, 11.0 / 64.0);
        let reference = bins_in(Isa::Scalar, &x, (lo, 1.0 / w), 63.0);
        let mn = x.iter().copied().fold(f64::INFINITY, f64::min);
        let mx = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(reference.1, (mn, mx));
        for (&v, &b) in x.iter().zip(&reference.0) {
            let b = (b.to_bits() & 255) as f64;
            // Bin b covers [lo + b w, lo + (b + 1) w] up to rounding.
            assert!(
                lo + b * w <= v + 1e-12 && v <= lo + (b + 1.0) * w + 1e-12,
                "{v} {b}"
            );
        }
        for_each_isa(|isa| {
            let r = bins_in(isa, &x, (lo, 1.0 / w), 63.0);
            assert_eq!(r.1, reference.1, "{isa:?}");
            let bits = |b: &[f64]| b.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&r.0), bits(&reference.0), "{isa:?}");
        });
    }

    #[test]
    fn cell_kernel_matches_the_plain_sum_in_every_instruction_set() {
        // Three entries, 44 intervals, a tile of 261 iterations (not a multiple
        // of any lane count).
        let (ne, kk, tl, stride) = (3, 44, 261, 264);
        let w: Vec<f64> = (0..ne * stride).map(|i| 0.5 + rand01(i as u64)).collect();
        let base: Vec<f64> = (0..ne * kk)
            .map(|i| 4.0 * rand01(10_000 + i as u64) - 2.0)
            .collect();
        let k = 17;
        let (lo, inv) = (-6.0, 256.0 / 12.0);
        let pm0: Vec<f64> = (0..tl).map(|t| rand01(20_000 + t as u64) - 0.5).collect();
        // Reference: the nominal's summation order, one value at a time.
        let v: Vec<f64> = (0..tl)
            .map(|t| {
                let mut v = w[t] * base[k];
                for e in 1..ne {
                    v += w[e * stride + t] * base[e * kk + k];
                }
                v
            })
            .collect();
        let want_max: Vec<f64> = v.iter().zip(&pm0).map(|(&v, &p)| v.max(p)).collect();
        let want_min: Vec<f64> = v.iter().zip(&pm0).map(|(&v, &p)| v.min(p)).collect();
        let want_bins: Vec<u64> = v
            .iter()
            .map(|&v| (((v - lo) * inv).floor().clamp(0.0, 255.0)) as u64)
            .collect();
        let mn = v.iter().copied().fold(0.25, f64::min);
        let mx = v.iter().copied().fold(-0.25, f64::max);
        for_each_isa(|isa| {
            let (mut pmax, mut pmin, mut bins) = (pm0.clone(), pm0.clone(), vec![0.0; tl]);
            let r = in_lanes!(
                isa,
                cell_tile(
                    &w,
                    stride,
                    0..ne,
                    &base,
                    kk,
                    k,
                    &mut pmax,
                    &mut pmin,
                    &mut bins,
                    (lo, inv),
                    (0.25, -0.25),
                )
            );
            assert_eq!(r, (mn, mx), "{isa:?}");
            assert_eq!(pmax, want_max, "{isa:?}");
            assert_eq!(pmin, want_min, "{isa:?}");
            // Random data: no value sits exactly on a bin edge.
            let got: Vec<u64> = bins.iter().map(|b| b.to_bits() & 255).collect();
            assert_eq!(got, want_bins, "{isa:?}");
        });
    }

    #[test]
    fn lane_sums_add_every_value() {
        for n in [0u64, 1, 7, 8, 9, 263] {
            let x: Vec<f64> = (0..n).map(|i| i as f64).collect();
            assert_eq!(sum_lanes(&x), (n * n.saturating_sub(1) / 2) as f64, "{n}");
        }
    }

    /// A toy problem: 3 dofs, 4 muscles (one with no entry), `kk` intervals.
    fn toy_kinematics(kk: usize) -> Kinematics {
        let (m, n) = (3, 4);
        let entries = vec![(0, 0), (1, 0), (2, 0), (1, 1), (0, 3), (2, 3)];
        let base = (0..entries.len() * kk)
            .map(|i| 6.0 * rand01(30_000 + i as u64) - 3.0)
            .collect();
        Kinematics {
            n_dofs: m,
            n_muscles: n,
            n_intervals: kk,
            entries,
            base,
            muscle_start: vec![0, 3, 4, 4, 6],
            time_s: (0..kk).map(|k| k as f64).collect(),
            optimal_fiber_length: vec![0.1; n],
        }
    }

    /// Pass 1 over block ranges (uneven, out of order, each through its stored
    /// columns), combined, then finished: the statistics of the run done at once,
    /// bit for bit.
    #[test]
    fn a_run_split_into_block_ranges_gives_the_bits_of_the_whole_run() {
        // Many intervals make blocks short, so 5,000 iterations are many blocks.
        let kin = toy_kinematics(4000);
        let cfg = McConfig {
            iterations: 5_000,
            moment_arm_spread: 0.25,
            fiber_length_spread: 0.2,
            seed: 3,
            threshold: 2.0,
            convergence_muscle: 0,
            convergence_quantity: ConvergenceQuantity::PeakShortening,
        };
        let block = block_iterations(&kin, &cfg);
        assert!(block < 500, "blocks of {block} iterations");
        let whole = run(&kin, &cfg, &Control::new()).unwrap();
        let n = cfg.iterations;
        for cuts in [
            vec![0, n],
            vec![0, block, 7 * block, n],
            vec![0, n - n % block, n],
        ] {
            let mut parts: Vec<Partial> = cuts
                .windows(2)
                .map(|w| {
                    let p = partial(&kin, &cfg, w[0]..w[1], &Control::new()).unwrap();
                    let cols: std::collections::HashMap<_, _> = p.columns().into_iter().collect();
                    Partial::from_columns(&kin, &cfg, |name| cols.get(name).cloned()).unwrap()
                })
                .collect();
            parts.reverse();
            let all = parts.into_iter().reduce(Partial::combine).unwrap();
            let got = finish(&kin, &cfg, all, &Control::new()).unwrap();
            assert_eq!(format!("{got:?}"), format!("{whole:?}"), "cuts {cuts:?}");
        }
        // Columns of the wrong length are refused.
        assert!(Partial::from_columns(&kin, &cfg, |_| Some(vec![0.0])).is_err());
    }

    #[test]
    fn statistics_are_identical_in_every_instruction_set() {
        let kin = toy_kinematics(9);
        for (fiber, quantity) in [
            (0.0, ConvergenceQuantity::PeakLengthening),
            (0.3, ConvergenceQuantity::PeakMagnitude),
        ] {
            let cfg = McConfig {
                iterations: 3001,
                moment_arm_spread: 0.25,
                fiber_length_spread: fiber,
                seed: 9,
                threshold: 2.0,
                convergence_muscle: 3,
                convergence_quantity: quantity,
            };
            let reference = run_with(&kin, &cfg, &Control::new(), Isa::Scalar).unwrap();
            for_each_isa(|isa| {
                let got = run_with(&kin, &cfg, &Control::new(), isa).unwrap();
                // Debug text compares f64 bit patterns (NaN included) exactly.
                assert_eq!(format!("{got:?}"), format!("{reference:?}"), "{isa:?}");
            });
        }
    }
}
