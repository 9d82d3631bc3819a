//! Uniform samples of a polytope given by equalities and limits,
//!
//!   P = {a in [lo, hi]^n : A a = b},
//!
//! with what LPs already found about it: each muscle's range
//! [min a_j, max a_j] over P and one point of P. The force task
//! (`task`: A = R F, b = alpha c(d) J_v^T d) and the joint moments of a motion
//! frame (A_k a = tau_k less the passive moments) both sample through
//! [`walk_set`]: the muscles whose range is narrower than [`FIXED_WIDTH`] held
//! at their value, the affine hull of the others (`geometry`), its Chebyshev
//! centre, the rounding ellipsoid, then independent chains.

use nalgebra::DMatrix;
use rayon::prelude::*;

use super::centre::chebyshev_centre;
use super::rounding::{Method, round};
use super::spec::{FIXED_WIDTH, MIN_RADIUS, SampleError, SamplerSpec, Status};
use super::walk::Chain;
use crate::control::{Cancelled, Control};
use crate::lp::clarabel::Clarabel;

use super::geometry::Geometry;

/// P = {a in [lo, hi] : A a = b} with every muscle's range over it and a
/// point of it (all of length n, A m x n).
#[derive(Debug, Clone, Copy)]
pub struct Set<'a> {
    pub a: &'a DMatrix<f64>,
    pub b: &'a [f64],
    pub lo: &'a [f64],
    pub hi: &'a [f64],
    /// min a_j over P.
    pub lower: &'a [f64],
    /// max a_j over P.
    pub upper: &'a [f64],
    /// A point of P (the min-sum-of-squares optimum, say).
    pub point: &'a [f64],
}

/// The chains' samples of a set and how they were drawn.
#[derive(Debug, Clone)]
pub struct SetSamples {
    /// Ok, Point (not sampled), or Empty (the centre LP found no interior).
    pub status: Status,
    /// Why the set was not sampled.
    pub reason: Option<String>,
    /// Muscles held fixed (range narrower than FIXED_WIDTH).
    pub fixed: Vec<bool>,
    /// Dimension of the set (null space of A over the free muscles).
    pub dimension: usize,
    /// Radius of the Chebyshev ball the chains start from.
    pub radius: f64,
    /// The chains' start (the rounding ellipsoid's centre); the point itself
    /// for a Point.
    pub start: Vec<f64>,
    /// The ellipsoid whose factor the chains walk along.
    pub rounding: Method,
    /// Samples, row-major (rows x n), the first chain's rows first.
    pub samples: Vec<f64>,
    pub chain_lengths: Vec<usize>,
}

impl SetSamples {
    /// A set of `n` muscles not (yet) walked: no fixed muscle, no samples.
    pub fn not_walked(n: usize, status: Status, reason: Option<String>) -> SetSamples {
        SetSamples {
            status,
            reason,
            fixed: vec![false; n],
            dimension: 0,
            radius: 0.0,
            start: vec![],
            rounding: Method::None,
            samples: vec![],
            chain_lengths: vec![],
        }
    }

    /// Each chain's rows.
    pub fn chains(&self) -> Vec<&[f64]> {
        chain_rows(&self.samples, &self.chain_lengths, self.fixed.len())
    }
}

/// The rows of each chain in row-major `samples` (n columns), chains of
/// `lengths` rows one after another.
pub fn chain_rows<'s>(samples: &'s [f64], lengths: &[usize], n: usize) -> Vec<&'s [f64]> {
    let mut at = 0;
    (lengths.iter())
        .map(|&len| {
            let rows = &samples[at * n..(at + len) * n];
            at += len;
            rows
        })
        .collect()
}

/// The value each muscle narrower than FIXED_WIDTH is held at, None for the
/// others. Such a muscle lies in a limit face on the whole set (an inequality
/// tight on a face of {A a = b, box} is a limit), so it is held exactly at the
/// limit its range touches; the rare one touching neither takes the set's
/// point's value (which holds A a = b). Mid-range values would leave
/// A_free a_free = b - A_fixed a_fixed inconsistent by the range's width
/// (5.8e-9 N m on the cats at alpha = 1).
pub fn fixed_values(s: &Set) -> Vec<Option<f64>> {
    (0..s.lo.len())
        .map(|j| {
            // The LPs may cross their bounds by round-off (hi < lo by ~1e-12).
            let (lo, hi) = (s.lower[j].min(s.upper[j]), s.upper[j].max(s.lower[j]));
            (hi - lo < FIXED_WIDTH).then(|| {
                if lo - s.lo[j] < FIXED_WIDTH {
                    s.lo[j]
                } else if s.hi[j] - hi < FIXED_WIDTH {
                    s.hi[j]
                } else {
                    s.point[j].clamp(lo, hi)
                }
            })
        })
        .collect()
}

/// Samples set `s` as set `t` of the job (chain c draws from `spec.key(t, c)`),
/// walking only the chains `chains`: ranges of chains sampled apart and
/// concatenated in order are the whole set's samples, bit for bit, and do not
/// depend on the thread count. A Point or Empty set advances `control` by the
/// chains' steps without walking.
pub fn walk_set(
    s: &Set,
    t: usize,
    spec: &SamplerSpec,
    chains: std::ops::Range<usize>,
    solver: &mut Clarabel,
    control: &Control,
) -> Result<SetSamples, SampleError> {
    let n = s.lo.len();
    let fixed = fixed_values(s);
    let mut out = SetSamples {
        fixed: fixed.iter().map(Option::is_some).collect(),
        ..SetSamples::not_walked(n, Status::Ok, None)
    };
    let skip = |mut out: SetSamples, status: Status, reason: String| {
        out.status = status;
        out.reason = Some(reason);
        control.advance(spec.chain_steps(chains.clone()));
        Ok(out)
    };
    let g = Geometry::new(s.a, s.b, s.lo, s.hi, &fixed);
    out.dimension = g.dim();
    if g.dim() == 0 {
        let held = out.fixed.iter().filter(|&&f| f).count();
        out.start = s.point.to_vec();
        return skip(
            out,
            Status::Point,
            format!(
                "{held} of {n} muscles have a feasible range narrower than {FIXED_WIDTH} and the equations fix the others: the set is one activation"
            ),
        );
    }
    let centre = chebyshev_centre(&g, solver);
    control.check()?;
    let Some(centre) = centre? else {
        return skip(
            out,
            Status::Empty,
            "the Chebyshev centre LP found the set empty (the bound LPs did not: solver round-off)"
                .into(),
        );
    };
    out.radius = centre.radius;
    if centre.radius < MIN_RADIUS {
        out.start = s.point.to_vec();
        let why = format!(
            "the largest ball inside the set has radius {:.3e} < {MIN_RADIUS}",
            centre.radius
        );
        return skip(out, Status::Point, why);
    }
    let rounding = round(&g, &centre.z, control)?;
    out.rounding = rounding.method;
    out.start = g.point(&rounding.centre);
    let rows: Vec<Vec<f64>> = chains
        .clone()
        .into_par_iter()
        .map(|c| {
            let mut chain = Chain::new(&g, &rounding.centre, spec.walk, spec.key(t, c));
            if let Some(l) = &rounding.factor {
                chain.round_with(l);
            }
            let mut rows = vec![0.0; spec.chain_len(c) * n];
            chain.run(spec.burn_in, spec.thinning, &mut rows, control)?;
            Ok(rows)
        })
        .collect::<Result<_, Cancelled>>()?;
    out.chain_lengths = chains.map(|c| spec.chain_len(c)).collect();
    out.samples = rows.concat();
    Ok(out)
}
