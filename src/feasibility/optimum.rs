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
use serde_json::{Value, json};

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

/// The minimum-norm activation and the feasible bounds at the same force.
#[derive(Debug, Clone, PartialEq)]
pub struct Optimum {
    pub direction: Vector3<f64>,
    pub alpha: f64,
    /// The fraction of c(d) solved for: `alpha`, or alpha (1 - ALPHA_BACKOFF) where
    /// round-off emptied the set at alpha.
    pub alpha_used: f64,
    /// c(d) (N).
    pub max_force: f64,
    /// alpha_used c(d) (N), the force the activation and bounds produce.
    pub force: f64,
    pub muscles: Vec<String>,
    /// argmin sum a_j^2.
    pub activation: Vec<f64>,
    /// sum a_j^2 at the optimum.
    pub sum_squares: f64,
    /// Per muscle min and max of a_j over the same constraint set.
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// (a_j - lower_j) / (upper_j - lower_j), 0 where the range is below 1e-9 wide.
    pub position: Vec<f64>,
    /// max |A a - target| (N m).
    pub residual: f64,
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
    let (alpha_used, AtTarget { a, lower, upper }) =
        match solve_at(p, &tau, alpha * c, solver, &mut ws)? {
            Some(at) => (alpha, at),
            None => {
                let backed_off = alpha * (1.0 - ALPHA_BACKOFF);
                let at = solve_at(p, &tau, backed_off * c, solver, &mut ws)?
                    .ok_or(OptimumError::EmptyBounds)?;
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
    ws: &mut Workspace,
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
    let (mut lower, mut upper) = (vec![0.0; n], vec![0.0; n]);
    for j in 0..n {
        for (up, out) in [(false, &mut lower), (true, &mut upper)] {
            match bound_at(p, tau, target, j, up, 1, solver, ws) {
                Ok(Some(v)) => out[j] = v,
                Ok(None) | Err(LpError::NotConverged(_)) => return Ok(None),
                Err(e) => return Err(e.into()),
            }
        }
    }
    Ok(Some(AtTarget { a, lower, upper }))
}

impl Optimum {
    pub fn to_json(&self) -> Value {
        let d = self.direction;
        json!({
            "direction": [d.x, d.y, d.z],
            "alpha": self.alpha,
            "alpha_used": self.alpha_used,
            "max_force": self.max_force,
            "force": self.force,
            "muscles": self.muscles,
            "activation": self.activation,
            "sum_squares": self.sum_squares,
            "lower": self.lower,
            "upper": self.upper,
            "position": self.position,
            "residual": self.residual,
        })
    }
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
