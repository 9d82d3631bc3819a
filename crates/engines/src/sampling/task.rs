//! Sampling the feasible activation set of one task (direction d, level alpha):
//! the LP answer first (max force c(d), each muscle's bounds, the
//! min-sum-of-squares optimum, all from `feasibility::optimum`), then the set
//! {a in [lo, hi] : R F a = b} walked by [`super::set::walk_set`].

use nalgebra::Vector3;

use super::set::{Set, SetSamples, walk_set};
use super::spec::{SampleError, SamplerSpec, Status};
use crate::control::Control;
use crate::feasibility::ForceProblem;
use crate::feasibility::optimum::{Optimum, OptimumError, optimum};
use crate::lp::clarabel::Clarabel;

/// One task's samples with the LP answers they are judged against.
#[derive(Debug, Clone)]
pub struct TaskSamples {
    pub direction: Vector3<f64>,
    pub alpha: f64,
    pub muscles: Vec<String>,
    /// The LP answer: optimum, max force and bounds (None when empty or unbounded).
    pub lp: Option<Optimum>,
    /// The walk of the task's set: status, fixed muscles, rounding, samples.
    pub walk: SetSamples,
}

impl TaskSamples {
    pub fn n_samples(&self) -> usize {
        self.walk.chain_lengths.iter().sum()
    }

    /// Each chain's rows.
    pub fn chains(&self) -> Vec<&[f64]> {
        self.walk.chains()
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
        muscles: p.muscles.clone(),
        lp: None,
        walk: SetSamples::not_walked(n, Status::Ok, None),
    };
    let skip = |out: &mut TaskSamples, status: Status, reason: String| {
        out.walk = SetSamples::not_walked(n, status, Some(reason));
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
    let walk = walk_set(&set, t, spec, chains, &mut solver, control)?;
    out.walk = walk;
    Ok(out)
}
