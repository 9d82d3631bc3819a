//! The LPs of one direction d, each on its own: the max force c(d) (with its
//! shortcut on the last direction's optimal vertex), the least force c_min(d),
//! and one activation bound at a force along d; and `Workspace`, a worker's
//! scratch space for them.

use nalgebra::{DMatrix, DVector};

use super::slots::MAX_FORCE_SLOT;
use super::spec::ALPHA_BACKOFF;
use crate::feasibility::face::OptimalFace;
use crate::feasibility::problem::ForceProblem;
use crate::lp::at_bounds::WORD;
use crate::lp::{AtBounds, BoxLp, LpError, LpSolver, LpStatus};

/// Scratch space of one worker, so the per-direction loop does not allocate.
pub struct Workspace {
    /// [A | -tau_d], m x (n + 1).
    aug: DMatrix<f64>,
    lower_aug: Vec<f64>,
    upper_aug: Vec<f64>,
    cost_max: Vec<f64>,
    cost_min: Vec<f64>,
    pub(super) x_aug: Vec<f64>,
    pub(super) x: Vec<f64>,
    pub(super) b: Vec<f64>,
    zeros: Vec<f64>,
    pub(super) cost: Vec<f64>,
    /// For the sweep: the muscles whose min (`lower`) or max (`upper`) at this alpha
    /// is known to be at its limit, muscle j in bit j % 64 of word j / 64.
    pub(super) known: Vec<AtBounds>,
    /// The max-force optimum's tangent cone, for bounds near maximal force.
    pub(super) face: OptimalFace,
}

impl Workspace {
    pub fn new(p: &ForceProblem) -> Self {
        let (m, n) = p.a.shape();
        let mut aug = DMatrix::zeros(m, n + 1);
        aug.columns_mut(0, n).copy_from(&p.a);
        let mut lower_aug = p.lower.clone();
        lower_aug.push(0.0);
        let mut upper_aug = p.upper.clone();
        upper_aug.push(f64::INFINITY);
        let mut cost_max = vec![0.0; n + 1];
        cost_max[n] = -1.0;
        let mut cost_min = vec![0.0; n + 1];
        cost_min[n] = 1.0;
        Workspace {
            aug,
            lower_aug,
            upper_aug,
            cost_max,
            cost_min,
            x_aug: vec![0.0; n + 1],
            x: vec![0.0; n],
            b: vec![0.0; m],
            zeros: vec![0.0; m],
            cost: vec![0.0; n],
            known: vec![AtBounds::default(); n.div_ceil(WORD)],
            face: OptimalFace::new(p),
        }
    }
}

/// Outcome of the max-force LP in one direction.
#[derive(Debug, Clone, PartialEq)]
pub enum MaxForce {
    /// c(d) and one maximising activation.
    Ok {
        force: f64,
        activation: Vec<f64>,
    },
    Infeasible,
    Unbounded,
}

/// Whether zero force is feasible, {a : A a = 0, lo <= a <= hi} non-empty: always
/// without floors (a = 0); with floors, one LP. Then c_min(d) = 0 in every direction.
pub fn zero_force_feasible(p: &ForceProblem, solver: &mut dyn LpSolver) -> Result<bool, LpError> {
    if p.lower.iter().all(|&lo| lo == 0.0) {
        return Ok(true);
    }
    let mut ws = Workspace::new(p);
    let zero = DVector::zeros(p.n_dofs());
    Ok(activation_bound(p, &zero, 0.0, 0.0, 0, false, usize::MAX, solver, &mut ws)?.is_some())
}

/// c_min(d) = min c s.t. A a = c tau_d, lo <= a <= hi, c >= 0, for the tau_d of the
/// last `peak_force` call (which left it in `ws.aug`, and found the set non-empty).
pub(super) fn least_force(
    solver: &mut dyn LpSolver,
    slot: usize,
    ws: &mut Workspace,
) -> Result<f64, LpError> {
    let n = ws.x.len();
    let lp = BoxLp {
        a: &ws.aug,
        b: &ws.zeros,
        cost: &ws.cost_min,
        lower: &ws.lower_aug,
        upper: &ws.upper_aug,
    };
    match solver.solve(slot, &lp, &mut ws.x_aug)? {
        LpStatus::Optimal { .. } => Ok(ws.x_aug[n].max(0.0)),
        other => Err(LpError::NotConverged(format!(
            "min-force LP {other:?} where the max-force LP was feasible"
        ))),
    }
}

/// The range [c_min(d), c(d)] of forces along d (c_min = 0 when `zero_feasible`);
/// None when no force along d is feasible or J_v^T d = 0. `slot` is the min-force LP's.
pub fn force_range(
    p: &ForceProblem,
    tau: &DVector<f64>,
    zero_feasible: bool,
    solver: &mut dyn LpSolver,
    slot: usize,
    ws: &mut Workspace,
) -> Result<Option<(f64, f64)>, LpError> {
    let Peak::Ok { force: c_max, .. } = peak_force(p, tau, solver, ws, false)? else {
        return Ok(None);
    };
    if zero_feasible {
        return Ok(Some((0.0, c_max)));
    }
    Ok(Some((least_force(solver, slot, ws)?.min(c_max), c_max)))
}

/// How the max-force LP ended; on `Ok`, the maximiser is in `Workspace::x_aug[..n]`
/// (and, when `face_set`, `Workspace::face` holds it as a simple vertex).
pub(super) enum Peak {
    Ok { force: f64, face_set: bool },
    Infeasible,
    Unbounded,
}

/// c(d) = max c s.t. A a = c tau_d, lo <= a <= hi, c >= 0, with tau_d = J_v^T d.
pub fn max_force(
    p: &ForceProblem,
    tau: &DVector<f64>,
    solver: &mut dyn LpSolver,
    ws: &mut Workspace,
) -> Result<MaxForce, LpError> {
    Ok(match peak_force(p, tau, solver, ws, false)? {
        Peak::Ok { force, .. } => MaxForce::Ok {
            force,
            activation: ws.x_aug[..p.n_muscles()].to_vec(),
        },
        Peak::Infeasible => MaxForce::Infeasible,
        Peak::Unbounded => MaxForce::Unbounded,
    })
}

/// `max_force` without allocating: the activation stays in `ws.x_aug`. With
/// `on_vertex`, first on the optimal vertex `ws.face` holds from the last direction
/// (`OptimalFace::advance`), which spares the LP wherever that basis stays optimal;
/// else the LP, whose optimum the face then reads if the solver gives vertices
/// (`LpSolver::vertex`). `Peak::Ok`'s `face_set` says whether the face holds this
/// direction's optimum; an interior-point solver's never is, so a sweep with the
/// reference solver never takes either shortcut.
pub(super) fn peak_force(
    p: &ForceProblem,
    tau: &DVector<f64>,
    solver: &mut dyn LpSolver,
    ws: &mut Workspace,
    on_vertex: bool,
) -> Result<Peak, LpError> {
    let n = p.n_muscles();
    if tau.amax() <= 1e-12 * p.jv_t.amax().max(f64::MIN_POSITIVE) {
        return Ok(Peak::Unbounded);
    }
    for (dst, t) in ws.aug.column_mut(n).iter_mut().zip(tau.iter()) {
        *dst = -t;
    }
    if on_vertex && let Some(force) = ws.face.advance(p, tau) {
        ws.x_aug[..n].copy_from_slice(ws.face.activation());
        ws.x_aug[n] = force;
        return Ok(Peak::Ok {
            force,
            face_set: true,
        });
    }
    let lp = BoxLp {
        a: &ws.aug,
        b: &ws.zeros,
        cost: &ws.cost_max,
        lower: &ws.lower_aug,
        upper: &ws.upper_aug,
    };
    Ok(match solver.solve(MAX_FORCE_SLOT, &lp, &mut ws.x_aug)? {
        LpStatus::Optimal { .. } => {
            let force = ws.x_aug[n].max(0.0);
            let face_set =
                on_vertex && solver.vertex() && ws.face.set_vertex(p, tau, &ws.x_aug[..n], force);
            Peak::Ok { force, face_set }
        }
        LpStatus::Infeasible => Peak::Infeasible,
        LpStatus::Unbounded => Peak::Unbounded,
    })
}

/// min (upper = false) or max (upper = true) of a_j over A a = alpha (1 - ALPHA_BACKOFF) c tau_d.
/// None when that set is empty (possible only through solver round-off).
#[allow(clippy::too_many_arguments)]
pub fn activation_bound(
    p: &ForceProblem,
    tau: &DVector<f64>,
    force: f64,
    alpha: f64,
    j: usize,
    upper: bool,
    slot: usize,
    solver: &mut dyn LpSolver,
    ws: &mut Workspace,
) -> Result<Option<f64>, LpError> {
    let target = alpha * (1.0 - ALPHA_BACKOFF) * force;
    bound_at(p, tau, target, j, upper, slot, solver, ws)
}

/// min (upper = false) or max (upper = true) of a_j over A a = target tau_d, for a
/// force `target` (N) along d. None when that set is empty.
#[allow(clippy::too_many_arguments)]
pub fn bound_at(
    p: &ForceProblem,
    tau: &DVector<f64>,
    target: f64,
    j: usize,
    upper: bool,
    slot: usize,
    solver: &mut dyn LpSolver,
    ws: &mut Workspace,
) -> Result<Option<f64>, LpError> {
    for (b, t) in ws.b.iter_mut().zip(tau.iter()) {
        *b = target * t;
    }
    ws.cost.fill(0.0);
    ws.cost[j] = if upper { -1.0 } else { 1.0 };
    let lp = BoxLp {
        a: &p.a,
        b: &ws.b,
        cost: &ws.cost,
        lower: &p.lower,
        upper: &p.upper,
    };
    match solver.solve(slot, &lp, &mut ws.x)? {
        LpStatus::Optimal { .. } => Ok(Some(ws.x[j].clamp(p.lower[j], p.upper[j]))),
        LpStatus::Infeasible | LpStatus::Unbounded => Ok(None),
    }
}
