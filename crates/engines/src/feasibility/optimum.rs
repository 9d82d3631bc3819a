//! The classical optimum for comparison: the activation minimising the sum of
//! squared activations for a force alpha c(d) along d,
//!
//!   min sum_j a_j^2  s.t.  A a = alpha c(d) J_v^T d,  lo <= a <= hi,
//!
//! (a diagonal QP, solved by clarabel), reported with the feasible bounds
//! [min a_j, max a_j] over the same constraint set (LPs), so a user sees where the
//! "optimal" pattern sits inside what is feasible. At alpha = 1 the set is the
//! max-force LP's optimal face and has no interior; should round-off in c(d) empty
//! it, the target is backed off to alpha (1 - ALPHA_BACKOFF) c(d), and the result
//! says so: `alpha_used` and `force` are always the target actually solved for.

use nalgebra::{DVector, Vector3};
use rayon::prelude::*;

use super::problem::{ActivationLimits, ForceProblem};
use super::vectormap::{ALPHA_BACKOFF, MaxForce, Workspace, bound_at, max_force};
use crate::lp::clarabel::Clarabel;
use crate::lp::{BoxLp, LpError, LpStatus};

/// Why no optimum was produced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptimumError {
    #[error("alpha must be in [0, 1], found {0}")]
    Alpha(f64),
    #[error("no activation within the limits holds zero force")]
    Infeasible,
    #[error("J_v^T d = 0: forces along this direction are carried by the structure")]
    Unbounded,
    #[error("the bound LPs found an empty set (solver round-off)")]
    EmptyBounds,
    #[error(transparent)]
    Solver(#[from] LpError),
}

/// The minimum sum-of-squares activation for a force of `alpha_used` c(d) along
/// d, and each muscle's feasible range at that force; m muscles (the model's,
/// in its order). Served, with its provenance, as the `optimum` job's result.
#[derive(Debug, Clone, PartialEq, serde::Serialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Optimum {
    /// The unit direction d.
    #[serde(serialize_with = "xyz")]
    #[schema(value_type = Vec<f64>, min_items = 3, max_items = 3)]
    pub direction: Vector3<f64>,
    /// The requested fraction of c(d).
    pub alpha: f64,
    /// The fraction solved for: `alpha`, or alpha (1 - 1e-9) where round-off
    /// leaves no activation at alpha = 1 exactly.
    pub alpha_used: f64,
    /// c(d), N.
    pub max_force: f64,
    /// alpha_used c(d), N: the force the activation produces.
    pub force: f64,
    /// Muscle names, (m).
    pub muscles: Vec<String>,
    /// argmin sum a_j^2 over the feasible set, (m).
    pub activation: Vec<f64>,
    /// sum a_j^2 at the optimum.
    pub sum_squares: f64,
    /// Least feasible activation per muscle at the same force, (m).
    pub lower: Vec<f64>,
    /// Greatest feasible activation per muscle, (m).
    pub upper: Vec<f64>,
    /// (a_j - lower_j) / (upper_j - lower_j), 0 where the range is below 1e-9
    /// wide, (m).
    pub position: Vec<f64>,
    /// max |R F a - J^T w|, N m.
    pub residual: f64,
}

/// `[x, y, z]`.
fn xyz<S: serde::Serializer>(v: &Vector3<f64>, s: S) -> Result<S::Ok, S::Error> {
    serde::Serialize::serialize(&[v.x, v.y, v.z], s)
}

/// The minimum sum-of-squares activation for alpha c(d) along `d` (unit), with
/// the feasible bounds of every muscle at that force.
pub fn optimum(
    p: &ForceProblem,
    d: &Vector3<f64>,
    alpha: f64,
    solver: &mut Clarabel,
) -> Result<Optimum, OptimumError> {
    if !(0.0..=1.0).contains(&alpha) {
        return Err(OptimumError::Alpha(alpha));
    }
    let n = p.n_muscles();
    let tau = p.tau(d);
    let mut ws = Workspace::new(p);
    let c = match max_force(p, &tau, solver, &mut ws)? {
        MaxForce::Ok { force, .. } => force,
        MaxForce::Infeasible => return Err(OptimumError::Infeasible),
        MaxForce::Unbounded => return Err(OptimumError::Unbounded),
    };
    let (alpha_used, AtTarget { a, lower, upper }) = match solve_at(p, &tau, alpha * c, solver)? {
        Some(at) => (alpha, at),
        None => {
            let backed_off = alpha * (1.0 - ALPHA_BACKOFF);
            let at = solve_at(p, &tau, backed_off * c, solver)?.ok_or(OptimumError::EmptyBounds)?;
            (backed_off, at)
        }
    };
    let target: Vec<f64> = tau.iter().map(|t| alpha_used * c * t).collect();
    let r = &p.a * DVector::from_column_slice(&a) - DVector::from_column_slice(&target);
    let position = (0..n)
        .map(|j| {
            let w = upper[j] - lower[j];
            if w > 1e-9 { (a[j] - lower[j]) / w } else { 0.0 }
        })
        .collect();
    Ok(Optimum {
        direction: *d,
        alpha,
        alpha_used,
        max_force: c,
        force: alpha_used * c,
        muscles: p.muscles.clone(),
        sum_squares: a.iter().map(|x| x * x).sum(),
        activation: a,
        lower,
        upper,
        position,
        residual: r.amax(),
    })
}

/// The minimum-norm activation `a` and every muscle's bounds at one target force.
struct AtTarget {
    a: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

/// The minimum-norm activation and every muscle's [lower, upper] bound for the
/// force `target` (N) along d (tau = J_v^T d); None when a solver finds that set
/// empty.
fn solve_at(
    p: &ForceProblem,
    tau: &DVector<f64>,
    target: f64,
    solver: &mut Clarabel,
) -> Result<Option<AtTarget>, OptimumError> {
    let n = p.n_muscles();
    let b: Vec<f64> = tau.iter().map(|t| target * t).collect();
    let zero = vec![0.0; n];
    let lp = BoxLp {
        a: &p.a,
        b: &b,
        cost: &zero,
        lower: &p.lower,
        upper: &p.upper,
    };
    // min 1/2 a^T (2 I) a = sum a_j^2.
    let mut a = vec![0.0; n];
    match solver.solve_qp(Some(&vec![2.0; n]), &lp, &mut a) {
        Ok(LpStatus::Optimal { .. }) => {}
        Ok(_) | Err(LpError::NotConverged(_)) => return Ok(None),
        Err(e) => return Err(e.into()),
    }
    for (x, (lo, hi)) in a.iter_mut().zip(p.lower.iter().zip(&p.upper)) {
        *x = x.clamp(*lo, *hi);
    }
    // Each muscle's two bound LPs on a backend of its own, in parallel: the
    // answers do not depend on the threads (a backend's cached solver keeps the
    // scaling of the first problem it saw).
    let sibling = solver.sibling();
    let ranges: Vec<Result<Option<(f64, f64)>, LpError>> = (0..n)
        .into_par_iter()
        .map(|j| {
            let (mut s, mut ws) = (sibling.make(), Workspace::new(p));
            let lo = bound_at(p, tau, target, j, false, 1, &mut s, &mut ws)?;
            let hi = bound_at(p, tau, target, j, true, 1, &mut s, &mut ws)?;
            Ok(lo.zip(hi))
        })
        .collect();
    let (mut lower, mut upper) = (vec![0.0; n], vec![0.0; n]);
    for (j, r) in ranges.into_iter().enumerate() {
        match r {
            Ok(Some((lo, hi))) => (lower[j], upper[j]) = (lo, hi),
            Ok(None) | Err(LpError::NotConverged(_)) => return Ok(None),
            Err(e) => return Err(e.into()),
        }
    }
    Ok(Some(AtTarget { a, lower, upper }))
}

/// Parameters of the `optimum` job kind.
#[derive(Debug, Clone, PartialEq)]
pub struct OptimumParams {
    /// Model id.
    pub model: String,
    /// Unit direction (normalised from the request).
    pub direction: Vector3<f64>,
    pub alpha: f64,
    pub activation_limits: ActivationLimits,
}
