//! Monte Carlo over uncertain moment arms (and optionally resting fibre lengths).
//!
//! Iteration t draws, for every non-zero moment arm r_ij, a factor
//! f_ij ~ U[1 - s_r, 1 + s_r) and, when the fibre-length spread s_l > 0, for every
//! muscle a factor g_j ~ U[1 - s_l, 1 + s_l) on l_o,j. Then
//!
//! vbar_jk = (1 / g_j) sum_i f_ij base_ijk,   base_ijk = -r_ijk dtheta_ik / (dt_k l_o,j)
//!
//! where a muscle's length-residual entry (dof
//! [`LENGTH_RESIDUAL`](super::nominal::LENGTH_RESIDUAL), when the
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

use super::nominal::Kinematics;
use crate::control::{Cancelled, Control};
use crate::numerics::isa::Isa;

mod config;
mod kernels;
mod partial;
mod plan;
mod stats;

pub use config::{
    CONVERGENCE_TOLERANCE, ConvergenceQuantity, HISTOGRAM_BUDGET, MAX_CELLS, McConfig, PEAK_BINS,
    PERCENTILE_BINS, analytic_range,
};
pub use stats::{Convergence, Histogram, MonteCarloStats, PeakStats};

use config::*;
use plan::{Acc, BlockConvergence, Plan};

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
pub fn run(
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
pub fn partial(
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
pub fn finish(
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
mod tests;
