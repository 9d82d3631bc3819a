//! What the sampler is asked (chains, their lengths, thinning, seeds and the
//! walk) and what it answers about a set (its status, its errors), shared by
//! every set it walks (`set`) and the force tasks (`task`).

use serde_json::{Value, json};

use super::walk::{self, Walk};
use super::{ellipsoid, rounding};
use crate::control::Cancelled;
use crate::lp::LpError;
use crate::numerics::splitmix::iteration_key;

/// A muscle whose feasible range is narrower than this is held fixed: the set
/// lies in that muscle's limit face (alpha = 1 typically), and the walk moves the
/// others.
pub const FIXED_WIDTH: f64 = 1e-6;
/// A set whose largest inscribed ball (in the free muscles' hull) is smaller
/// than this is reported as a point.
pub const MIN_RADIUS: f64 = 1e-9;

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

/// Why a task could not be answered.
#[derive(Debug, thiserror::Error)]
pub enum SampleError {
    #[error(transparent)]
    Cancelled(#[from] Cancelled),
    #[error(transparent)]
    Solver(#[from] LpError),
}
