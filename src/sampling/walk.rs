//! The Markov chains: hit-and-run (Smith 1984) in the null-space coordinates of
//! the set. From a point a, pick a direction v = N g, find the chord
//! {a + t v : lo <= a + t v <= hi} exactly,
//!
//!   t_min = max_i min(t1_i, t2_i),  t_max = min_i max(t1_i, t2_i),
//!   t1_i = (lo_i - a_i) / v_i,      t2_i = (hi_i - a_i) / v_i,
//!
//! and move to a uniform point on it. Every move keeps A a = b (N spans the null
//! space) and the box. The kernel is symmetric whenever the direction law is
//! (g and -g equally likely), so the uniform law on the set is stationary:
//! `HitAndRun` draws g ~ N(0, I_k) (a uniform direction on the sphere; the length
//! of v does not matter, t is uniform on the chord either way), `Coordinate`
//! draws one column of M at random (coordinate hit-and-run, no normals needed).
//!
//! Rounding: a cat's set is long and thin (inscribed radius ~0.01 against ranges
//! ~1), where hit-and-run in the orthonormal basis N mixes slowly. A chain starts
//! walking along M = N L with L L^T = H^{-1} of the Dikin ellipsoid
//! (`rounding`); during burn-in it estimates the covariance S of its own points
//! in z = N^T (a - x0) and walks along M = N L (L L^T = S) from then on: directions g ~ N(0, I) give
//! v = M g ~ N(0, N S N^T), still symmetric, so the uniform law stays stationary
//! once M is fixed, and the set looks round to the walk (the coordinate
//! hit-and-run of rounded polytopes, CHRR, Haraldsdottir et al. 2017). Samples
//! are kept only after the last adaptation.

use super::geometry::Geometry;
use super::normal::Stream;
use crate::control::{Cancelled, Control};

/// Steps between re-projections of the point onto the affine hull, which removes
/// the round-off that accumulates in a += t v (about 1e-16 per step).
pub const REPROJECT_EVERY: u64 = 256;
/// Steps between progress reports and cancellation checks.
const REPORT_EVERY: u64 = 4096;
/// Rounding rounds in the first half of the burn-in (each from the last's M).
pub const ROUNDING_ROUNDS: u64 = 4;
/// Steps between the points a rounding round collects.
pub const ROUNDING_STRIDE: u64 = 4;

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
    /// N column-major (column c at c * nf): the orthonormal basis.
    basis: Vec<f64>,
    /// M = N L column-major: the walk's directions (N until rounded).
    dirs: Vec<f64>,
    x0: Vec<f64>,
    /// The free muscles' current activations.
    a: Vec<f64>,
    v: Vec<f64>,
    normals: Vec<f64>,
    stream: Stream,
    steps: u64,
}

impl<'g> Chain<'g> {
    /// A chain at walking coordinates `start` (an interior point), drawing from
    /// the stream `key`.
    pub fn new(g: &'g Geometry, start: &[f64], walk: Walk, key: u64) -> Self {
        let nf = g.free.len();
        let p = g.point(start);
        let a: Vec<f64> = g.free.iter().map(|&j| p[j]).collect();
        Chain {
            g,
            walk,
            basis: g.basis.as_slice().to_vec(),
            dirs: g.basis.as_slice().to_vec(),
            x0: g.x0_free(),
            a,
            v: vec![0.0; nf],
            normals: vec![0.0; g.dim()],
            stream: Stream::new(key),
            steps: 0,
        }
    }

    /// Walks along M = N L from now on (L k x k; L L^T the directions' covariance
    /// in walking coordinates).
    pub fn round_with(&mut self, l: &nalgebra::DMatrix<f64>) {
        let n = nalgebra::DMatrix::from_column_slice(self.a.len(), self.normals.len(), &self.basis);
        self.dirs.copy_from_slice((n * l).as_slice());
    }

    /// One step of the walk.
    #[inline]
    pub fn step(&mut self) {
        let nf = self.a.len();
        let k = self.normals.len();
        if k == 0 {
            return;
        }
        match self.walk {
            Walk::HitAndRun => {
                for g in self.normals.iter_mut() {
                    *g = self.stream.normal();
                }
                self.v.fill(0.0);
                for (col, &g) in self.dirs.chunks_exact(nf).zip(&self.normals) {
                    for (v, &n) in self.v.iter_mut().zip(col) {
                        *v += n * g;
                    }
                }
            }
            Walk::Coordinate => {
                let c = self.stream.index(k);
                self.v.copy_from_slice(&self.dirs[c * nf..(c + 1) * nf]);
            }
        }
        let (mut t_min, mut t_max) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..nf {
            let inv = 1.0 / self.v[i];
            let t1 = (self.g.lo[i] - self.a[i]) * inv;
            let t2 = (self.g.hi[i] - self.a[i]) * inv;
            let (near, far) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
            t_min = if near > t_min { near } else { t_min };
            t_max = if far < t_max { far } else { t_max };
        }
        let t = t_min + (t_max - t_min) * self.stream.uniform();
        for (a, &v) in self.a.iter_mut().zip(&self.v) {
            *a += t * v;
        }
        self.steps += 1;
        if self.steps.is_multiple_of(REPROJECT_EVERY) {
            self.reproject();
        }
    }

    /// The walking coordinates z = N^T (a - x0) of the current point.
    fn coordinates(&mut self, z: &mut [f64]) {
        let nf = self.a.len();
        for (d, (&a, &x)) in self.v.iter_mut().zip(self.a.iter().zip(&self.x0)) {
            *d = a - x;
        }
        for (z, col) in z.iter_mut().zip(self.basis.chunks_exact(nf)) {
            *z = col.iter().zip(&self.v).map(|(n, d)| n * d).sum();
        }
    }

    /// a <- x0 + N N^T (a - x0): the nearest point of the affine hull.
    fn reproject(&mut self) {
        let nf = self.a.len();
        let mut z = vec![0.0; self.normals.len()];
        self.coordinates(&mut z);
        self.a.copy_from_slice(&self.x0);
        for (col, &z) in self.basis.chunks_exact(nf).zip(&z) {
            for (a, &n) in self.a.iter_mut().zip(col) {
                *a += z * n;
            }
        }
    }

    /// One rounding round: `steps` steps collecting z every ROUNDING_STRIDE, then
    /// M = N L with L L^T their covariance (unchanged if it is singular).
    fn round(
        &mut self,
        steps: u64,
        tick: &mut dyn FnMut(u64) -> Result<(), Cancelled>,
    ) -> Result<(), Cancelled> {
        let k = self.normals.len();
        let mut z = vec![0.0; k];
        let mut sum = nalgebra::DVector::<f64>::zeros(k);
        let mut scatter = nalgebra::DMatrix::<f64>::zeros(k, k);
        let mut count = 0.0;
        for s in 1..=steps {
            self.step();
            tick(1)?;
            if s % ROUNDING_STRIDE == 0 {
                self.coordinates(&mut z);
                let zv = nalgebra::DVector::from_column_slice(&z);
                sum += &zv;
                scatter.ger(1.0, &zv, &zv, 1.0);
                count += 1.0;
            }
        }
        if count < 2.0 * k as f64 {
            return Ok(());
        }
        let mean = sum / count;
        let cov = scatter / count - &mean * mean.transpose();
        if let Some(ch) = nalgebra::Cholesky::new(cov) {
            self.round_with(&ch.l());
        }
        Ok(())
    }

    /// Every muscle's activation at the current point into `out` (length n), the
    /// free ones clamped to their limits (a round-off of at most 1e-16 per step).
    pub fn record(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.g.x0);
        for (c, &j) in self.g.free.iter().enumerate() {
            out[j] = self.a[c].clamp(self.g.lo[c], self.g.hi[c]);
        }
    }

    /// `burn_in` steps (the first half in ROUNDING_ROUNDS rounding rounds), then
    /// `out.len() / n` samples `thinning` steps apart, written row by row; reports
    /// its steps to `control`.
    pub fn run(
        &mut self,
        burn_in: u64,
        thinning: u64,
        out: &mut [f64],
        control: &Control,
    ) -> Result<(), Cancelled> {
        let n = self.g.n;
        let mut pending = 0;
        let mut tick = |steps: u64| -> Result<(), Cancelled> {
            pending += steps;
            if pending >= REPORT_EVERY {
                control.advance(pending);
                pending = 0;
                control.check()?;
            }
            Ok(())
        };
        let per_round = burn_in / 2 / ROUNDING_ROUNDS;
        if self.normals.len() > 1 {
            for _ in 0..ROUNDING_ROUNDS {
                self.round(per_round, &mut tick)?;
            }
        }
        let adapted = if self.normals.len() > 1 {
            per_round * ROUNDING_ROUNDS
        } else {
            0
        };
        for _ in adapted..burn_in {
            self.step();
            tick(1)?;
        }
        for row in out.chunks_exact_mut(n) {
            for _ in 0..thinning {
                self.step();
            }
            tick(thinning)?;
            self.record(row);
        }
        control.advance(pending);
        Ok(())
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }
}
