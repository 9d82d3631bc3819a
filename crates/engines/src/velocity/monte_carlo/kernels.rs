//! The fused per-tile kernels of the Monte Carlo, written once over a lane type
//! ([`Lanes`]) and compiled for scalar, AVX2 and AVX-512 code; every path does the
//! same IEEE operations per value in the same order, so all give the same bits.

use crate::numerics::isa::Isa;

/// Histogram bins per cell for the percentiles (a u8 bin index).
pub const PERCENTILE_BINS: usize = 256;

/// A computation generic over the lane type, run by [`in_isa`].
pub(super) trait LaneJob {
    type Out;
    fn run<V: Lanes>(self) -> Self::Out;
}

/// `job.run::<V>()` with the lanes of `isa`, compiled for that instruction set.
pub(super) fn in_isa<J: LaneJob>(isa: Isa, job: J) -> J::Out {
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
pub(super) const ROUND_MAGIC: f64 = 4_503_599_627_370_496.0;

#[inline(always)]
pub(super) fn fmin(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

#[inline(always)]
pub(super) fn fmax(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// Histogram bin of y = (x - lo) / width, as the f64 2^52 + b (b = bits & 255):
/// b = round(y - 1/2) clamped to 0..=255, i.e. floor(y) except that an exact bin
/// edge may go to either neighbouring bin (which the error bound allows). It is
/// monotone in y; NaN goes to bin 0.
#[inline(always)]
pub(super) fn bin_of<V: Lanes>(y: V, top: V) -> V {
    let z = y.add(V::splat(ROUND_MAGIC - 0.5));
    z.max(V::splat(ROUND_MAGIC)).min(top)
}

/// Sum of `x` in eight interleaved partial sums (a fixed order, so the same
/// bits in every code path; independent chains, so it pipelines).
#[inline(always)]
pub(super) fn sum_lanes(x: &[f64]) -> f64 {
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
pub(super) fn bins_tile<V: Lanes>(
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
pub(super) trait Lanes: Copy {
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
pub(super) mod x86 {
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
            pub(in crate::velocity::monte_carlo) struct $name([$reg; 2]);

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
pub(super) fn cell_tile<V: Lanes>(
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

pub(super) fn max_of(x: &[f64]) -> f64 {
    x.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

pub(super) fn min_of(x: &[f64]) -> f64 {
    x.iter().copied().fold(f64::INFINITY, f64::min)
}
