//! The plan of a Monte Carlo run (everything its hot loop reads, precomputed),
//! its per-worker accumulator and scratch, and the block and tile loops.

use super::config::*;
use super::kernels::*;
use crate::numerics::isa::Isa;
use crate::numerics::splitmix::{iteration_key, uniform};
use crate::velocity::nominal::{Kinematics, LENGTH_RESIDUAL};

/// Everything the hot loop reads, precomputed.
pub(super) struct Plan<'a> {
    pub(super) kin: &'a Kinematics,
    pub(super) cfg: &'a McConfig,
    pub(super) bins: usize,
    /// Per cell: histogram origin and 1 / bin width (0 for an empty range).
    pub(super) cell_lo: Vec<f64>,
    pub(super) cell_inv_w: Vec<f64>,
    /// Per muscle: peak histogram origin / inverse width (lengthening, shortening).
    pub(super) pl_lo: Vec<f64>,
    pub(super) pl_inv_w: Vec<f64>,
    pub(super) pl_hi: Vec<f64>,
    pub(super) ps_lo: Vec<f64>,
    pub(super) ps_inv_w: Vec<f64>,
    pub(super) ps_hi: Vec<f64>,
    /// Muscles with at least one entry (the rest are identically zero).
    pub(super) active: Vec<usize>,
    pub(super) block_len: u64,
    pub(super) n_blocks: u64,
    /// Iterations per tile inside a block.
    pub(super) tile: usize,
    /// The instruction set the kernels run in.
    pub(super) isa: Isa,
}

/// Worker-owned accumulator; combining two is exact and order-independent.
pub(super) struct Acc {
    pub(super) min: Vec<f64>,
    pub(super) max: Vec<f64>,
    pub(super) hist: Vec<u32>,
    pub(super) wsum: Vec<i128>,
    pub(super) pl_hist: Vec<u64>,
    pub(super) ps_hist: Vec<u64>,
    pub(super) pl_min: Vec<f64>,
    pub(super) pl_max: Vec<f64>,
    pub(super) ps_min: Vec<f64>,
    pub(super) ps_max: Vec<f64>,
    pub(super) pl_sum: Vec<i128>,
    pub(super) ps_sum: Vec<i128>,
    pub(super) exceed: Vec<u64>,
    pub(super) exceed_l: Vec<u64>,
    pub(super) exceed_s: Vec<u64>,
    /// (block, fixed-point sum of the convergence muscle's peaks in the block).
    pub(super) conv_blocks: Vec<(u64, i128)>,
}

impl Acc {
    pub(super) fn new(p: &Plan) -> Self {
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

    pub(super) fn merge(mut self, o: Acc) -> Acc {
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
pub(super) type BlockConvergence = (Option<u64>, Vec<(u64, f64)>);

/// Per-block scratch (allocated once per block, never per iteration).
pub(super) struct Scratch {
    /// w_e[t] = f_ij / g_j at `e * tile + t`.
    pub(super) w: Vec<f64>,
    /// Per-iteration values over a tile (the convergence quantity).
    pub(super) v: Vec<f64>,
    pub(super) pmax: Vec<f64>,
    pub(super) pmin: Vec<f64>,
    /// Block sums of the weights and of the peaks (f64 within a block).
    pub(super) bw: Vec<f64>,
    pub(super) bpl: Vec<f64>,
    pub(super) bps: Vec<f64>,
    /// Histogram bins ([`bin_of`]) of a cell's velocities over a tile; of the
    /// per-iteration peak lengthening and shortening.
    pub(super) bins: Vec<f64>,
    pub(super) bins2: Vec<f64>,
    /// Iteration keys of a tile, and 1 / g_j of one muscle over the tile.
    pub(super) keys: Vec<u64>,
    pub(super) inv_g_t: Vec<f64>,
}

impl<'a> Plan<'a> {
    pub(super) fn new(
        kin: &'a Kinematics,
        cfg: &'a McConfig,
        lo: &[f64],
        hi: &[f64],
        isa: Isa,
    ) -> Self {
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

    pub(super) fn scratch(&self) -> Scratch {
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

    pub(super) fn block_range(&self, b: u64) -> std::ops::Range<u64> {
        let start = b * self.block_len;
        start..(start + self.block_len).min(self.cfg.iterations)
    }

    /// Keys of iterations t0..t0 + tl into `s.keys`.
    #[inline(always)]
    pub(super) fn tile_keys(&self, t0: u64, tl: usize, s: &mut Scratch) {
        for (t, key) in s.keys[..tl].iter_mut().enumerate() {
            *key = iteration_key(self.cfg.seed, t0 + t as u64);
        }
    }

    /// Muscle j's weights w_e[t] = f_ij / g_j over a tile (keys in `s.keys`),
    /// at `s.w[e * tile + t]`.
    #[inline(always)]
    pub(super) fn draw_tile(&self, j: usize, tl: usize, s: &mut Scratch) {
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
    pub(super) fn run_block(&self, b: u64, acc: &mut Acc, s: &mut Scratch) {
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
    pub(super) fn run_block_with<V: Lanes>(&self, b: u64, acc: &mut Acc, s: &mut Scratch) {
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
    pub(super) fn convergence_block(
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
    pub(super) fn convergence_block_with<V: Lanes>(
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
