//! Sampling the feasible activation set of one task (direction d, level alpha):
//! the LP answer first (max force c(d), each muscle's bounds, the
//! min-sum-of-squares optimum, all from `feasibility::optimum`), then the set
//! {a in [lo, hi] : R F a = b} walked by [`super::set::walk_set`].

use nalgebra::Vector3;
use serde_json::{Value, json};

use super::ellipsoid;
use super::rounding::{self, Method};
use super::set::{FIXED_WIDTH, Set, SetSamples, chain_rows, walk_set};
use super::walk::{self, Walk};
use crate::control::{Cancelled, Control};
use crate::feasibility::ForceProblem;
use crate::feasibility::optimum::{Optimum, OptimumError, optimum};
use crate::lp::LpError;
use crate::lp::clarabel::Clarabel;
use crate::numerics::splitmix::iteration_key;

/// How a chain walks and how much it keeps.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplerSpec {
    /// Samples per task, over all chains (chain c keeps samples / chains, the
    /// first samples % chains chains one more).
    pub samples: usize,
    pub chains: usize,
    /// Steps between kept samples.
    pub thinning: u64,
    /// Steps each chain takes from the centre before it keeps any.
    pub burn_in: u64,
    pub seed: u64,
    pub walk: Walk,
}

impl SamplerSpec {
    /// The samples chain `c` keeps.
    pub fn chain_len(&self, c: usize) -> usize {
        self.samples / self.chains + usize::from(c < self.samples % self.chains)
    }

    /// Steps of all chains of one task.
    pub fn steps(&self) -> u64 {
        self.chains as u64 * self.burn_in + self.samples as u64 * self.thinning
    }

    /// Steps of the chains `chains` of one task.
    pub fn chain_steps(&self, chains: std::ops::Range<usize>) -> u64 {
        chains
            .map(|c| self.burn_in + self.chain_len(c) as u64 * self.thinning)
            .sum()
    }

    /// The sampler's provenance: the walk, its start, burn-in and thinning, the
    /// random streams, the fixed-muscle width and the roundings with their
    /// settings (each task's result says which applied).
    pub fn describe(&self) -> Value {
        json!({
            "walk": self.walk.name(),
            "start": "the rounding ellipsoid's centre (from the Chebyshev centre, an LP)",
            "burn_in": self.burn_in,
            "thinning": self.thinning,
            "chains": self.chains,
            "rng": "SplitMix64 streams per (seed, task, chain); ziggurat normals",
            "fixed_width": FIXED_WIDTH,
            "rounding": [
                {
                    "method": "maximum-volume inscribed ellipsoid (Zhang & Gao 2003 interior point, from the Chebyshev centre): directions N L, L L^T = E2 of the ellipsoid {c + L s : |s| <= 1}",
                    "tolerance": ellipsoid::TOLERANCE,
                    "iterations": ellipsoid::ITERATIONS,
                    "passes": ellipsoid::PASSES,
                    "pass_stop": "when a pass's ellipsoid has axes within this ratio",
                    "round_ratio": ellipsoid::ROUND_RATIO,
                },
                {
                    "method": "Dikin ellipsoid at the analytic centre, where the first fails: directions N L, L L^T = H^-1 of the log barrier's Hessian",
                    "newton_tolerance": rounding::NEWTON_TOLERANCE,
                    "newton_iterations": rounding::NEWTON_ITERATIONS,
                    "line_search": "backtracking, Armijo 1/4, halving",
                    "start": "the Chebyshev centre",
                    "skipped": "when the barrier's Hessian is singular (the task's rounding is then none: the orthonormal basis)",
                },
            ],
            "reproject_every": walk::REPROJECT_EVERY,
        })
    }

    /// The random stream of chain `c` of task `t`: independent of every other
    /// chain and task, and of how chains are spread over threads.
    pub fn key(&self, t: usize, c: usize) -> u64 {
        iteration_key(iteration_key(self.seed, t as u64), c as u64)
    }
}

/// What the sampler found for a task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Sampled.
    Ok,
    /// No activation holds the force (limits exclude even zero force).
    Empty,
    /// The set is one activation (every muscle's range narrower than FIXED_WIDTH,
    /// or no inscribed ball of MIN_RADIUS): reported, not sampled.
    Point,
    /// J_v^T d = 0: the structure carries forces along d, c(d) is unbounded.
    Unbounded,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Empty => "empty",
            Status::Point => "point",
            Status::Unbounded => "unbounded",
        }
    }
}

/// One task's samples with the LP answers they are judged against.
#[derive(Debug, Clone)]
pub struct TaskSamples {
    pub direction: Vector3<f64>,
    pub alpha: f64,
    pub status: Status,
    /// Why the task was not sampled (empty, point, unbounded).
    pub reason: Option<String>,
    pub muscles: Vec<String>,
    /// The LP answer: optimum, max force and bounds (None when empty or unbounded).
    pub lp: Option<Optimum>,
    /// Muscles held fixed (range narrower than FIXED_WIDTH).
    pub fixed: Vec<bool>,
    /// Dimension of the set (null space of A over the free muscles).
    pub dimension: usize,
    /// Radius of the Chebyshev ball the chains start from.
    pub radius: f64,
    /// The chains' start (the rounding ellipsoid's centre).
    pub start: Vec<f64>,
    /// The ellipsoid whose factor the chains walk along.
    pub rounding: Method,
    /// Samples, row-major (rows x n), chain 0's rows first.
    pub samples: Vec<f64>,
    pub chain_lengths: Vec<usize>,
}

impl TaskSamples {
    pub fn n_samples(&self) -> usize {
        self.chain_lengths.iter().sum()
    }

    /// Each chain's rows.
    pub fn chains(&self) -> Vec<&[f64]> {
        chain_rows(&self.samples, &self.chain_lengths, self.muscles.len())
    }

    /// The torque target b = alpha_used c(d) J_v^T d of the set: the force the LP
    /// bounds and the optimum were solved for (alpha, or alpha (1 - ALPHA_BACKOFF)
    /// where round-off emptied the set at alpha).
    pub fn target(&self, p: &ForceProblem) -> Option<Vec<f64>> {
        Some(target(p, &self.direction, self.lp.as_ref()?))
    }

    /// The set the chains walk, {a in [lo, hi] : A a = b} with the LP
    /// answer's ranges and optimum, for b = [`Self::target`].
    pub fn set<'a>(&'a self, p: &'a ForceProblem, b: &'a [f64]) -> Option<Set<'a>> {
        let lp = self.lp.as_ref()?;
        Some(Set {
            a: &p.a,
            b,
            lo: &p.lower,
            hi: &p.upper,
            lower: &lp.lower,
            upper: &lp.upper,
            point: &lp.activation,
        })
    }
}

/// b = force J_v^T d for the LP answer's force along `direction`.
fn target(p: &ForceProblem, direction: &Vector3<f64>, lp: &Optimum) -> Vec<f64> {
    p.tau(direction).iter().map(|t| lp.force * t).collect()
}

/// Why a task could not be answered.
#[derive(Debug, thiserror::Error)]
pub enum SampleError {
    #[error(transparent)]
    Cancelled(#[from] Cancelled),
    #[error(transparent)]
    Solver(#[from] LpError),
}

/// Samples task `t` (unit `direction`, `alpha` in (0, 1]) of problem `p`. Chains
/// run in parallel; the samples do not depend on the thread count.
pub fn sample_task(
    p: &ForceProblem,
    t: usize,
    direction: &Vector3<f64>,
    alpha: f64,
    spec: &SamplerSpec,
    control: &Control,
) -> Result<TaskSamples, SampleError> {
    sample_chains(p, t, direction, alpha, spec, 0..spec.chains, control)
}

/// [`sample_task`] walking only the chains `chains` (the LP answer, hull and
/// centre are the whole task's): ranges of chains sampled apart and concatenated
/// in order are the whole task's samples, bit for bit.
pub fn sample_chains(
    p: &ForceProblem,
    t: usize,
    direction: &Vector3<f64>,
    alpha: f64,
    spec: &SamplerSpec,
    chains: std::ops::Range<usize>,
    control: &Control,
) -> Result<TaskSamples, SampleError> {
    let n = p.n_muscles();
    let mut out = TaskSamples {
        direction: *direction,
        alpha,
        status: Status::Ok,
        reason: None,
        muscles: p.muscles.clone(),
        lp: None,
        fixed: vec![false; n],
        dimension: 0,
        radius: 0.0,
        start: vec![],
        rounding: Method::None,
        samples: vec![],
        chain_lengths: vec![],
    };
    let skip = |out: &mut TaskSamples, status: Status, reason: String| {
        out.status = status;
        out.reason = Some(reason);
        control.advance(spec.chain_steps(chains.clone()));
    };
    // Stops inside its solves on a cancel: on a large model one Chebyshev-centre
    // solve takes many minutes.
    let mut solver = Clarabel::stopping_on(control.flag());
    let lp = optimum(p, direction, alpha, &mut solver);
    control.check()?;
    let lp = match lp {
        Ok(o) => o,
        Err(OptimumError::Solver(e)) => return Err(e.into()),
        Err(e @ OptimumError::Unbounded) => {
            skip(&mut out, Status::Unbounded, e.to_string());
            return Ok(out);
        }
        Err(e) => {
            skip(&mut out, Status::Empty, e.to_string());
            return Ok(out);
        }
    };
    let b = target(p, direction, &lp);
    out.lp = Some(lp);
    let set = out.set(p, &b).expect("lp is set");
    let SetSamples {
        status,
        reason,
        fixed,
        dimension,
        radius,
        start,
        rounding,
        samples,
        chain_lengths,
    } = walk_set(&set, t, spec, chains, &mut solver, control)?;
    Ok(TaskSamples {
        status,
        reason,
        fixed,
        dimension,
        radius,
        start,
        rounding,
        samples,
        chain_lengths,
        ..out
    })
}
