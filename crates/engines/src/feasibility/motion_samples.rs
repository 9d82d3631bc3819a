//! Uniform samples of each feasible motion frame's activation set
//!
//!   P_k = {a in [lo, hi] : A_k a = tau_k}
//!
//! (tau_k the task less the passive moments), through the sampler of
//! [`crate::sampling::set`], started from the frame's ranges and static
//! optimum ([`super::motion::analyse`] with every muscle's range), and
//! summarised per muscle: the marginal's mean and quantiles, split-R-hat and
//! ESS. Frame k's chains draw from the streams of (seed, `keys[k]`), so a
//! frame's samples depend on its posture, not on which other frames are
//! asked. Pure computation: no I/O.

use nalgebra::DVector;
use rayon::prelude::*;

use super::motion::{Frame, FrameResult, FrameStatus};
use crate::control::{Cancelled, Control};
use crate::lp::clarabel::Clarabel;
use crate::sampling::report::{MuscleChains, muscle_chains};
use crate::sampling::set::{Set, walk_set};
use crate::sampling::summary::{Marginal, QUANTILES};
use crate::sampling::{SampleError, SamplerSpec, Status};

/// One frame's samples, summarised (the samples themselves are dropped).
#[derive(Debug, Clone)]
pub struct FrameSamples {
    /// Ok, Point (the set is one activation: its summaries are that point),
    /// or Empty (the centre LP found no interior: no summaries).
    pub status: Status,
    /// Dimension of the set walked.
    pub dimension: usize,
    /// Samples kept (0 when not walked).
    pub n_samples: usize,
    /// Per muscle (every muscle of the model), None for Empty.
    pub muscles: Option<Vec<MuscleChains>>,
    /// Which muscles were held fixed (range narrower than the fixed width).
    pub fixed: Vec<bool>,
    /// max over the samples of |A_k a - tau_k|_inf (N m or N); 0 for a point.
    pub max_residual: f64,
}

/// Why the frames could not be sampled.
#[derive(Debug, thiserror::Error)]
pub enum MotionSampleError {
    #[error(transparent)]
    Cancelled(#[from] Cancelled),
    #[error("frame {frame}: {error}")]
    Solver {
        frame: usize,
        error: crate::lp::LpError,
    },
}

/// Samples every frame whose `results` entry is feasible with every
/// muscle's range (None for the others, which advance `control` by the
/// steps they would have walked). Frames in parallel, each frame's chains in
/// parallel; the numbers do not depend on the thread count.
pub fn sample_frames(
    frames: &[Frame],
    results: &[FrameResult],
    keys: &[usize],
    spec: &SamplerSpec,
    control: &Control,
) -> Result<Vec<Option<FrameSamples>>, MotionSampleError> {
    (frames.par_iter().zip(results).zip(keys).enumerate())
        .map(|(k, ((f, r), &key))| {
            let (Some(lower), Some(upper), Some(point)) = (&r.lower, &r.upper, &r.optimum) else {
                control.advance(spec.steps());
                return Ok(None);
            };
            debug_assert_eq!(r.status, FrameStatus::Feasible);
            let p = &f.problem;
            let set = Set {
                a: &p.a,
                b: f.tau.as_slice(),
                lo: &p.lower,
                hi: &p.upper,
                lower,
                upper,
                point,
            };
            let mut solver = Clarabel::stopping_on(control.flag());
            let walked = walk_set(&set, key, spec, 0..spec.chains, &mut solver, control).map_err(
                |e| match e {
                    SampleError::Cancelled(c) => MotionSampleError::Cancelled(c),
                    SampleError::Solver(error) => MotionSampleError::Solver { frame: k, error },
                },
            )?;
            let n = p.n_muscles();
            let muscles = match walked.status {
                Status::Ok => Some(muscle_chains(&walked.chains(), &walked.fixed)),
                Status::Point => Some(walked.start.iter().map(|&x| at_point(x)).collect()),
                _ => None,
            };
            let max_residual = (walked.samples.par_chunks_exact(n))
                .map(|a| (&p.a * DVector::from_column_slice(a) - &f.tau).amax())
                .reduce(|| 0.0, f64::max);
            Ok(Some(FrameSamples {
                status: walked.status,
                dimension: walked.dimension,
                n_samples: walked.chain_lengths.iter().sum(),
                muscles,
                fixed: walked.fixed,
                max_residual,
            }))
        })
        .collect()
}

/// The summaries of a set that is the one activation x: every quantile x,
/// no chain diagnostics.
fn at_point(x: f64) -> MuscleChains {
    MuscleChains {
        marginal: Marginal {
            mean: x,
            sd: 0.0,
            min: x,
            max: x,
            quantiles: [x; QUANTILES.len()],
        },
        ess: f64::NAN,
        rhat: f64::NAN,
    }
}
