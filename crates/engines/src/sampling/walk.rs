//! The Markov chains: hit-and-run (Smith 1984) in the null-space coordinates of
//! the set. From a point a, pick a direction v = M g, find the chord
//! {a + t v : lo <= a + t v <= hi} exactly,
//!
//!   t_min = max_i min(t1_i, t2_i),  t_max = min_i max(t1_i, t2_i),
//!   t1_i = (lo_i - a_i) / v_i,      t2_i = (hi_i - a_i) / v_i,
//!
//! and move to a uniform point on it. Every move keeps A a = b (M = N L, N
//! spanning the null space) and the box. A move along a given line is
//! reversible with respect to the uniform law on the set (its kernel on the
//! chord is the uniform law of the chord), so every step keeps that law:
//! `Coordinate` takes the columns of M in turn, step s along column s mod k
//! (systematic-scan coordinate hit-and-run of the rounded set, CHRR,
//! Haraldsdottir et al. 2017, as HOPS runs it; a sweep of k steps mixes faster
//! than k columns drawn at random, and needs no random index), `HitAndRun`
//! draws g ~ N(0, I_k) (a uniform direction in the rounded coordinates).
//!
//! Rounding: a cat's set is long and thin (inscribed radius ~0.01 against ranges
//! ~1), where hit-and-run in the orthonormal basis N mixes slowly; L is the
//! factor of the set's maximum-volume inscribed ellipsoid (`ellipsoid`), in
//! whose coordinates the set is round. M is fixed for the whole chain, so the
//! chain is a time-homogeneous reversible Markov chain from its first step.
//!
//! The step's vectors are padded to a multiple of LANES with neutral entries
//! (v = 0, a = 0 inside [-1, 1]: an infinite chord) so the compiler vectorises
//! the chord and the move; the steps run in the AVX2 copy of the kernel where
//! the CPU has it, with the same IEEE operations in the same order (no fused
//! multiply-add), hence the same bits.

use super::geometry::Geometry;
use super::normal::Stream;
use crate::control::{Cancelled, Control};
use crate::lp::avx2::{self, Kernel};

/// Steps between re-projections of the point onto the affine hull, which removes
/// the round-off that accumulates in a += t v (about 1e-16 per step).
pub const REPROJECT_EVERY: u64 = 256;
/// Steps between progress reports and cancellation checks.
const REPORT_EVERY: u64 = 4096;
/// Vector width the step's arrays are padded to.
const LANES: usize = 4;

/// Which walk a chain takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Walk {
    HitAndRun,
    Coordinate,
}

impl Walk {
    pub const NAMES: [&'static str; 2] = ["hit_and_run", "coordinate_hit_and_run"];

    pub fn name(self) -> &'static str {
        match self {
            Walk::HitAndRun => Self::NAMES[0],
            Walk::Coordinate => Self::NAMES[1],
        }
    }

    pub fn parse(s: &str) -> Option<Walk> {
        match s {
            "hit_and_run" => Some(Walk::HitAndRun),
            "coordinate_hit_and_run" => Some(Walk::Coordinate),
            _ => None,
        }
    }
}

/// One chain: its point, its random stream and the scratch of a step.
pub struct Chain<'g> {
    g: &'g Geometry,
    walk: Walk,
    /// Free muscles, and that count padded to a multiple of LANES.
    nf: usize,
    np: usize,
    /// N column-major (column c at c * nf): the orthonormal basis.
    basis: Vec<f64>,
    /// M = N L column-major, padded (column c at c * np): the walk's directions.
    dirs: Vec<f64>,
    /// 1 / M elementwise (the coordinate walk's chord without a division).
    inv: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    x0: Vec<f64>,
    /// The free muscles' current activations (padded).
    a: Vec<f64>,
    v: Vec<f64>,
    inv_v: Vec<f64>,
    normals: Vec<f64>,
    stream: Stream,
    steps: u64,
    /// The coordinate walk's next column (steps mod k).
    column: usize,
}

/// A vector padded with `fill` to `np` entries.
fn padded(x: &[f64], np: usize, fill: f64) -> Vec<f64> {
    let mut out = x.to_vec();
    out.resize(np, fill);
    out
}

impl<'g> Chain<'g> {
    /// A chain at walking coordinates `start` (an interior point) walking along
    /// the orthonormal basis, drawing from the stream `key`.
    pub fn new(g: &'g Geometry, start: &[f64], walk: Walk, key: u64) -> Self {
        let nf = g.free.len();
        let np = nf.div_ceil(LANES) * LANES;
        let p = g.point(start);
        let a: Vec<f64> = g.free.iter().map(|&j| p[j]).collect();
        let mut chain = Chain {
            g,
            walk,
            nf,
            np,
            basis: g.basis.as_slice().to_vec(),
            dirs: vec![],
            inv: vec![],
            lo: padded(&g.lo, np, -1.0),
            hi: padded(&g.hi, np, 1.0),
            x0: g.x0_free(),
            a: padded(&a, np, 0.0),
            v: vec![0.0; np],
            inv_v: vec![0.0; np],
            normals: vec![0.0; g.dim()],
            stream: Stream::new(key),
            steps: 0,
            column: 0,
        };
        chain.set_dirs(&g.basis);
        chain
    }

    fn set_dirs(&mut self, m: &nalgebra::DMatrix<f64>) {
        let np = self.np;
        self.dirs = m
            .column_iter()
            .flat_map(|c| padded(c.as_slice(), np, 0.0))
            .collect();
        self.inv = self.dirs.iter().map(|v| 1.0 / v).collect();
    }

    /// Walks along M = N L from now on (L k x k: the rounding, L L^T the
    /// directions' covariance in walking coordinates).
    pub fn round_with(&mut self, l: &nalgebra::DMatrix<f64>) {
        let n = nalgebra::DMatrix::from_column_slice(self.nf, self.normals.len(), &self.basis);
        self.set_dirs(&(n * l));
    }

    /// One step of the walk.
    #[inline(always)]
    fn step(&mut self) {
        let (np, k) = (self.np, self.normals.len());
        if k == 0 {
            return;
        }
        let (v, inv): (&[f64], &[f64]) = match self.walk {
            Walk::HitAndRun => {
                for g in self.normals.iter_mut() {
                    *g = self.stream.normal();
                }
                self.v.fill(0.0);
                for (col, &g) in self.dirs.chunks_exact(np).zip(&self.normals) {
                    for (v, &n) in self.v.iter_mut().zip(col) {
                        *v += n * g;
                    }
                }
                for (i, v) in self.inv_v.iter_mut().zip(&self.v) {
                    *i = 1.0 / v;
                }
                (&self.v, &self.inv_v)
            }
            Walk::Coordinate => {
                let c = self.column;
                self.column = if c + 1 == k { 0 } else { c + 1 };
                (
                    &self.dirs[c * np..(c + 1) * np],
                    &self.inv[c * np..(c + 1) * np],
                )
            }
        };
        let (t_min, t_max) = chord(&self.a, &self.lo, &self.hi, inv);
        let t = t_min + (t_max - t_min) * self.stream.uniform();
        for (a, &v) in self.a.iter_mut().zip(v) {
            *a += t * v;
        }
        self.steps += 1;
        if self.steps.is_multiple_of(REPROJECT_EVERY) {
            self.reproject();
        }
    }

    /// `n` steps, in the widest instruction set the CPU has.
    fn steps_of(&mut self, n: u64) {
        struct Steps<'c, 'g>(&'c mut Chain<'g>, u64);
        impl Kernel for Steps<'_, '_> {
            type Out = ();
            #[inline(always)]
            fn run(self) {
                for _ in 0..self.1 {
                    self.0.step();
                }
            }
        }
        avx2::run(Steps(self, n));
    }

    /// a <- x0 + N N^T (a - x0): the nearest point of the affine hull.
    #[cold]
    fn reproject(&mut self) {
        let nf = self.nf;
        let d: Vec<f64> = self.a[..nf]
            .iter()
            .zip(&self.x0)
            .map(|(a, x)| a - x)
            .collect();
        self.a[..nf].copy_from_slice(&self.x0);
        for col in self.basis.chunks_exact(nf) {
            let z: f64 = col.iter().zip(&d).map(|(n, d)| n * d).sum();
            for (a, &n) in self.a.iter_mut().zip(col) {
                *a += z * n;
            }
        }
    }

    /// Every muscle's activation at the current point into `out` (length n), the
    /// free ones clamped to their limits (a round-off of at most 1e-16 per step).
    pub fn record(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.g.x0);
        for (c, &j) in self.g.free.iter().enumerate() {
            out[j] = self.a[c].clamp(self.g.lo[c], self.g.hi[c]);
        }
    }

    /// `burn_in` steps, then `out.len() / n` samples `thinning` steps apart,
    /// written row by row; reports its steps to `control`.
    pub fn run(
        &mut self,
        burn_in: u64,
        thinning: u64,
        out: &mut [f64],
        control: &Control,
    ) -> Result<(), Cancelled> {
        let mut left = burn_in;
        while left > 0 {
            let n = left.min(REPORT_EVERY);
            self.steps_of(n);
            left -= n;
            control.advance(n);
            control.check()?;
        }
        let mut pending = 0;
        for row in out.chunks_exact_mut(self.g.n) {
            self.steps_of(thinning);
            self.record(row);
            pending += thinning;
            if pending >= REPORT_EVERY {
                control.advance(pending);
                pending = 0;
                control.check()?;
            }
        }
        control.advance(pending);
        Ok(())
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }
}

/// The chord (t_min, t_max) of {a + t v : lo <= a + t v <= hi} given 1 / v,
/// lane-wise over LANES-wide blocks (vectorised), then across lanes.
#[inline(always)]
fn chord(a: &[f64], lo: &[f64], hi: &[f64], inv: &[f64]) -> (f64, f64) {
    let mut t_min = [f64::NEG_INFINITY; LANES];
    let mut t_max = [f64::INFINITY; LANES];
    let blocks = a
        .chunks_exact(LANES)
        .zip(lo.chunks_exact(LANES))
        .zip(hi.chunks_exact(LANES).zip(inv.chunks_exact(LANES)));
    for ((a, lo), (hi, inv)) in blocks {
        for l in 0..LANES {
            let t1 = (lo[l] - a[l]) * inv[l];
            let t2 = (hi[l] - a[l]) * inv[l];
            // Each select is one vector min or max (x86's minpd is a < b ? a : b).
            let near = if t1 < t2 { t1 } else { t2 };
            let far = if t2 > t1 { t2 } else { t1 };
            t_min[l] = if near > t_min[l] { near } else { t_min[l] };
            t_max[l] = if far < t_max[l] { far } else { t_max[l] };
        }
    }
    let lo = t_min
        .iter()
        .fold(f64::NEG_INFINITY, |m, &t| if t > m { t } else { m });
    let hi = t_max
        .iter()
        .fold(f64::INFINITY, |m, &t| if t < m { t } else { m });
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chord_of_a_box_along_a_direction() {
        // a = (0.5, 0.2) in [0, 1]^2 along v = (1, -2): t in [-0.4, 0.1]; padded
        // lanes (v = 0) leave the chord alone.
        let a = padded(&[0.5, 0.2], LANES, 0.0);
        let lo = padded(&[0.0, 0.0], LANES, -1.0);
        let hi = padded(&[1.0, 1.0], LANES, 1.0);
        let inv = padded(&[1.0, -0.5], LANES, f64::INFINITY);
        let (t0, t1) = chord(&a, &lo, &hi, &inv);
        assert!(
            (t0 + 0.4).abs() < 1e-15 && (t1 - 0.1).abs() < 1e-15,
            "{t0} {t1}"
        );
    }
}
