//! Force vectormaps: per direction d the maximal force c(d) and, for each alpha
//! and muscle, the range of that muscle's activation over every activation that
//! produces alpha c(d) d.
//!
//! Max force:   c(d) = max c  s.t.  A a - c tau_d = 0,  lo <= a <= hi,  c >= 0.
//! Min force:   c_min(d), the same LP minimised: 0 unless activation floors make
//!              zero force impossible; the forces along d are then [c_min(d), c(d)].
//! Bounds:      min / max a_j  s.t.  A a = alpha (1 - ALPHA_BACKOFF) c(d) tau_d,  lo <= a <= hi,
//!              for each alpha with alpha c(d) >= c_min(d) (else that task is infeasible).
//! (A = R diag(F), tau_d = J_v^T d.)

use std::sync::{Arc, Mutex};

use nalgebra::{DMatrix, DVector, Vector3};
use rayon::prelude::*;

use super::face::OptimalFace;
use super::problem::ForceProblem;
use crate::control::{Cancelled, Control};
use crate::lp::at_bounds::WORD;
use crate::lp::{AtBounds, BoxLp, LpError, LpSolver, LpStatus};
use crate::sphere::Directions;

/// At alpha = 1 the bound LPs' feasible set is the optimal face of the max-force
/// LP and has no interior; solving at (1 - 1e-9) alpha c keeps a rounding error
/// in c from emptying it. The effect on any bound is below 1e-7 for slopes < 100.
pub const ALPHA_BACKOFF: f64 = 1e-9;

/// The outcome of a direction, or of one alpha in a direction.
///
/// Per direction: `Ok` when c_min(d), c(d) and every bound LP solved (bounds of
/// infeasible alphas are absent by definition, not by failure); `Infeasible` when
/// no activation within the limits produces any force c d with c >= 0, not even
/// zero; `Unbounded` when J_v^T d = 0; `Failed` when some LP did not converge even
/// after its fallback (its numbers are NaN, never guessed).
/// Per alpha: `Infeasible` when alpha c(d) < c_min(d) (floors force more than
/// alpha c(d) along d); `Failed` when a bound LP of that alpha did not converge;
/// else the direction's status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DirectionStatus {
    Ok,
    /// No force along d within the limits (per alpha: not alpha c(d)).
    Infeasible,
    /// J_v^T d = 0: the structure, not the muscles, carries forces along d.
    Unbounded,
    /// A solver did not converge even after its fallback.
    Failed,
}

impl DirectionStatus {
    /// As a number in stored results: 0 ok, 1 infeasible, 2 unbounded, 3 failed.
    pub fn code(self) -> f64 {
        match self {
            DirectionStatus::Ok => 0.0,
            DirectionStatus::Infeasible => 1.0,
            DirectionStatus::Unbounded => 2.0,
            DirectionStatus::Failed => 3.0,
        }
    }

    /// The inverse of `code` (None for any other number).
    pub fn from_code(code: f64) -> Option<Self> {
        [
            DirectionStatus::Ok,
            DirectionStatus::Infeasible,
            DirectionStatus::Unbounded,
            DirectionStatus::Failed,
        ]
        .into_iter()
        .find(|s| s.code() == code)
    }
}

/// Parameters of a sweep: which alphas and which muscles get bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSpec {
    pub alphas: Vec<f64>,
    /// Indices of the muscles whose bounds are computed.
    pub muscles: Vec<usize>,
}

/// A whole vectormap, laid out for cheap narrowing by muscle and alpha.
#[derive(Debug, Clone, PartialEq)]
pub struct Vectormap {
    pub directions: Directions,
    /// c(d_k) in newtons (NaN where the status is not Ok).
    pub max_force: Vec<f64>,
    /// c_min(d_k) in newtons: the least force along d_k (0 without activation
    /// floors; NaN where c(d_k) is NaN or its LP failed).
    pub min_force: Vec<f64>,
    /// One maximising activation per direction, row k = direction k (n columns).
    pub activation_at_max: DMatrix<f64>,
    pub status: Vec<DirectionStatus>,
    pub alphas: Vec<f64>,
    /// alpha_status[ai * n_dirs + k]: the outcome of alpha ai in direction k.
    pub alpha_status: Vec<DirectionStatus>,
    /// Names of the muscles in `lower`/`upper`, in order.
    pub muscles: Vec<String>,
    /// lower[(mi * n_alphas + ai) * n_dirs + k]: min activation of muscle mi at alpha ai, direction k.
    pub lower: Vec<f64>,
    /// Same layout as `lower`, the maximum.
    pub upper: Vec<f64>,
    /// Number of LPs solved (the max-force LP once per direction, whether the
    /// solver or `OptimalFace::advance` solved it).
    pub lp_count: u64,
    /// Bounds known exactly without an LP (see `BoundPlan` and `face`).
    pub implied_bounds: u64,
    /// LPs the fast solver handed to its fallback.
    pub fallbacks: u64,
}

impl Vectormap {
    pub fn n_dirs(&self) -> usize {
        self.max_force.len()
    }

    /// The bound series of muscle `mi` at alpha `ai` (one value per direction).
    pub fn bound(&self, upper: bool, mi: usize, ai: usize) -> &[f64] {
        let n = self.n_dirs();
        let start = (mi * self.alphas.len() + ai) * n;
        let v = if upper { &self.upper } else { &self.lower };
        &v[start..start + n]
    }

    /// Widest alpha = 1 range over the bounded muscles per direction, i.e. how far
    /// the activation at maximal force is from unique (NaN if alpha 1 is absent).
    pub fn width_at_max(&self) -> Vec<f64> {
        let n = self.n_dirs();
        let Some(ai) = alpha_one(&self.alphas) else {
            return vec![f64::NAN; n];
        };
        let mut width = vec![0.0; n];
        for mi in 0..self.muscles.len() {
            let ranges = spread(self.bound(false, mi, ai), self.bound(true, mi, ai));
            widen(&mut width, ranges);
        }
        width
    }
}

/// The position of alpha = 1 among `alphas`, if it is one of them.
pub fn alpha_one(alphas: &[f64]) -> Option<usize> {
    alphas.iter().position(|&a| a == 1.0)
}

/// One muscle's ranges `upper[k] - lower[k]`, per direction k.
pub fn spread<'a>(lower: &'a [f64], upper: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
    lower.iter().zip(upper).map(|(l, u)| u - l)
}

/// One muscle's step of `width_at_max`: `width[k] = max(width[k], spread[k])`,
/// a NaN range leaving `width[k]` as it was. Taken over the muscles in order
/// from 0, so a merge that widens muscle by muscle gives the same bits.
pub fn widen(width: &mut [f64], spread: impl IntoIterator<Item = f64>) {
    for (w, d) in width.iter_mut().zip(spread) {
        *w = f64::max(*w, d);
    }
}

/// Scratch space of one worker, so the per-direction loop does not allocate.
pub struct Workspace {
    /// [A | -tau_d], m x (n + 1).
    aug: DMatrix<f64>,
    lower_aug: Vec<f64>,
    upper_aug: Vec<f64>,
    cost_max: Vec<f64>,
    cost_min: Vec<f64>,
    x_aug: Vec<f64>,
    x: Vec<f64>,
    b: Vec<f64>,
    zeros: Vec<f64>,
    cost: Vec<f64>,
    /// For the sweep: the muscles whose min (`lower`) or max (`upper`) at this alpha
    /// is known to be at its limit, muscle j in bit j % 64 of word j / 64.
    known: Vec<AtBounds>,
    /// The max-force optimum's tangent cone, for bounds near maximal force.
    face: OptimalFace,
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

/// Slot numbers of the LPs of one direction (for warm-starting solvers): 0 the
/// max-force LP, then the bound LPs, then the min-force LP.
fn bound_slot(ai: usize, mi: usize, n_sel: usize, upper: bool) -> usize {
    1 + 2 * (ai * n_sel + mi) + usize::from(upper)
}

fn min_force_slot(n_alphas: usize, n_sel: usize) -> usize {
    bound_slot(n_alphas, 0, n_sel, false)
}

/// Which LP of a direction a sweep solves in a slot (the inverse of the slot
/// numbering above), for accounting per kind of LP (`benches/lp.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SweepLp {
    MaxForce,
    /// The min (`upper` false) or max of selected muscle `muscle` at alpha index `alpha`.
    Bound {
        alpha: usize,
        muscle: usize,
        upper: bool,
    },
    MinForce,
    /// A slot the sweep does not use (the zero-force LPs of its set-up: no warm start).
    Other,
}

impl SweepLp {
    /// The LP in `slot` of a sweep with `n_alphas` alphas and `n_sel` selected muscles.
    pub fn of_slot(slot: usize, n_alphas: usize, n_sel: usize) -> Self {
        let bounds = 2 * n_alphas * n_sel;
        match slot {
            0 => SweepLp::MaxForce,
            s if s <= bounds => SweepLp::Bound {
                alpha: (s - 1) / 2 / n_sel,
                muscle: (s - 1) / 2 % n_sel,
                upper: (s - 1) % 2 == 1,
            },
            s if s == min_force_slot(n_alphas, n_sel) => SweepLp::MinForce,
            _ => SweepLp::Other,
        }
    }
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
fn least_force(solver: &mut dyn LpSolver, slot: usize, ws: &mut Workspace) -> Result<f64, LpError> {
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
enum Peak {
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
fn peak_force(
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
    Ok(match solver.solve(0, &lp, &mut ws.x_aug)? {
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

/// The results of one chunk of directions, row p for the chunk's p-th direction
/// (one allocation per array and chunk, none per direction).
struct ChunkOut {
    force: Vec<f64>,
    min_force: Vec<f64>,
    status: Vec<DirectionStatus>,
    /// n_alphas rows of one status per direction.
    alpha_status: Vec<DirectionStatus>,
    /// n per direction: the activation at maximal force.
    activation: Vec<f64>,
    /// 2 n_alphas n_sel rows of one value per direction: row 2 (ai n_sel + mi) +
    /// upper, so the merge into `Vectormap`'s muscle-major series reads rows.
    bounds: Vec<f64>,
    lps: u64,
    implied: u64,
    fallbacks: u64,
}

/// How the bound LPs of a direction are walked: alphas from the largest down, and,
/// per selected muscle, whether its min (max) over the activations that produce
/// zero force reaches its lower (upper) limit.
///
/// With F(s) = {a : A a = s b1, lo <= a <= hi}, convexity gives, for 0 <= s <= t,
///   F(s) ⊇ (s/t) F(t) + (1 - s/t) F(0),
/// so the bound v(s) = min over F(s) of a_j is at most (s/t) v(t) + (1 - s/t) v(0).
/// When v(t) = lo_j and v(0) = lo_j, then v(s) = lo_j exactly (likewise the max at
/// hi_j): once a bound reaches its limit at some alpha, it is at that limit for every
/// smaller alpha, and those LPs need not be solved (most minima are 0 well below
/// alpha = 1; many maxima are 1).
struct BoundPlan {
    /// Alpha indices by decreasing alpha.
    descending: Vec<usize>,
    /// Whether zero force is feasible (then c_min = 0 everywhere, no LP needed).
    zero_feasible: bool,
    /// Per muscle j (bit j % 64 of word j / 64): whether its min (`lower`) or max
    /// (`upper`) at zero force is at lo_j (hi_j); not for muscles without bounds in
    /// the sweep.
    at_rest: Vec<AtBounds>,
}

impl BoundPlan {
    /// Solves the 2 n_sel LPs at zero force (b = 0) with `solver`, without warm
    /// starts. A failed or infeasible LP only disables the shortcut for its bound.
    /// Checks `control` before each.
    fn new(
        p: &ForceProblem,
        spec: &SweepSpec,
        solver: &mut dyn LpSolver,
        control: &Control,
    ) -> Result<Self, Cancelled> {
        let mut descending: Vec<usize> = (0..spec.alphas.len()).collect();
        descending.sort_by(|&a, &b| spec.alphas[b].total_cmp(&spec.alphas[a]));
        let mut ws = Workspace::new(p);
        let zero = DVector::zeros(p.n_dofs());
        let mut at_rest = vec![AtBounds::default(); p.n_muscles().div_ceil(WORD)];
        // A failed check solves c_min LPs that were not needed: numbers stay right.
        let zero_feasible = zero_force_feasible(p, solver).unwrap_or(false);
        for &j in &spec.muscles {
            for upper in [false, true] {
                control.check()?;
                let limit = if upper { p.upper[j] } else { p.lower[j] };
                let bound =
                    activation_bound(p, &zero, 0.0, 0.0, j, upper, usize::MAX, solver, &mut ws);
                let at = matches!(bound, Ok(Some(v)) if v == limit);
                at_rest[j / WORD].insert(j % WORD, at && !upper, at && upper);
            }
        }
        Ok(BoundPlan {
            descending,
            zero_feasible,
            at_rest,
        })
    }
}

/// Solves direction d: the max-force LP (on the last direction's optimal vertex
/// when that basis is still optimal: `OptimalFace::advance`), then the bound LPs
/// alpha by alpha from the largest down, muscle by muscle. Near maximal force some
/// or all bounds are known in closed form from the max-force optimum's vertex
/// (`face::OptimalFace`) and are not solved; nor is a bound known to be at its
/// limit: some LP of this alpha and direction ended at a point with the muscle at
/// that limit (such a point attains it, and no point passes it), or it was at the
/// limit at a larger alpha and is at zero force too (`BoundPlan`).
/// b = alpha (1 - ALPHA_BACKOFF) c(d) tau_d; each slot's A, cost and bounds never
/// change, so the LPs go through `LpSolver::resolve_b`, seeded with the same bound at
/// the next larger alpha (its basis often still fits, and it gives cold slots a dual
/// feasible start) and then at the next smaller alpha (the previous direction's
/// basis, which fits often enough to spare a fifth of the dual simplex runs); a slot
/// with no basis yet starts from the last bound LP solved at this alpha (its
/// sibling: the same b, so its point is feasible).
/// Writes tau_d to `tau`, the activation (n) to its slice and bound i to
/// `bounds[i * stride]` (left as they are where not computed) and alpha ai's status
/// to `alpha_status[ai * stride]`; returns (status, c(d), c_min(d), LPs solved,
/// bounds implied). Checks `control` before every bound LP: on a large model one
/// direction's 2 x alphas x muscles LPs take minutes, and a cancel must not wait
/// for them.
#[allow(clippy::too_many_arguments)]
fn solve_direction(
    control: &Control,
    p: &ForceProblem,
    d: &Vector3<f64>,
    spec: &SweepSpec,
    plan: &BoundPlan,
    solver: &mut dyn LpSolver,
    ws: &mut Workspace,
    tau: &mut DVector<f64>,
    activation: &mut [f64],
    bounds: &mut [f64],
    alpha_status: &mut [DirectionStatus],
    stride: usize,
) -> Result<(DirectionStatus, f64, f64, u64, u64), Cancelled> {
    let n = p.n_muscles();
    let n_sel = spec.muscles.len();
    activation.fill(f64::NAN);
    p.jv_t.mul_to(d, tau);
    let mut mark_alphas = |st: DirectionStatus| {
        for ai in 0..spec.alphas.len() {
            alpha_status[ai * stride] = st;
        }
    };
    let (force, face_set) = match peak_force(p, tau, solver, ws, n_sel > 0) {
        Ok(Peak::Ok { force, face_set }) => (force, face_set),
        Ok(Peak::Infeasible) => {
            mark_alphas(DirectionStatus::Infeasible);
            return Ok((DirectionStatus::Infeasible, f64::NAN, f64::NAN, 1, 0));
        }
        Ok(Peak::Unbounded) => {
            mark_alphas(DirectionStatus::Unbounded);
            return Ok((DirectionStatus::Unbounded, f64::NAN, f64::NAN, 1, 0));
        }
        Err(_) => {
            mark_alphas(DirectionStatus::Failed);
            return Ok((DirectionStatus::Failed, f64::NAN, f64::NAN, 1, 0));
        }
    };
    activation.copy_from_slice(&ws.x_aug[..n]);
    let (mut lps, mut implied) = (1, 0);
    let least = if plan.zero_feasible {
        Ok(0.0)
    } else {
        lps += 1;
        least_force(solver, min_force_slot(spec.alphas.len(), n_sel), ws).map(|c| c.min(force))
    };
    let Ok(least) = least else {
        mark_alphas(DirectionStatus::Failed);
        return Ok((DirectionStatus::Failed, force, f64::NAN, lps, 0));
    };
    mark_alphas(DirectionStatus::Ok);
    let mut status = DirectionStatus::Ok;
    // known: whether muscle k's min (max) at this alpha is known to be at its lower
    // (upper) limit, from a solved LP's point x with x_k at that limit (a feasible
    // point attains the limit, and no point passes it) or carried from the larger
    // alphas (`BoundPlan`).
    ws.known.fill(AtBounds::default());
    ws.cost.fill(0.0);
    let mut larger = None;
    // Near maximal force (alpha = 1) some or all bounds come in closed form from the
    // optimum's vertex (`face`), for as long as any does.
    let mut on_face = n_sel > 0 && face_set;
    for (rank, &ai) in plan.descending.iter().enumerate() {
        let smaller = plan.descending.get(rank + 1).copied();
        let alpha = spec.alphas[ai];
        // Floors force at least c_min along d: below it the task has no activation.
        if alpha * force < least {
            alpha_status[ai * stride] = DirectionStatus::Infeasible;
            continue;
        }
        for (known, &rest) in ws.known.iter_mut().zip(&plan.at_rest) {
            *known = if alpha >= 0.0 {
                known.and(rest)
            } else {
                AtBounds::default()
            };
        }
        let scale = (alpha * (1.0 - ALPHA_BACKOFF) * force).max(least);
        on_face = on_face && ws.face.bounds_at(p, scale);
        if on_face {
            let face = &ws.face;
            for k in 0..n {
                let (lo, hi) = (face.lower[k] == p.lower[k], face.upper[k] == p.upper[k]);
                ws.known[k / WORD].insert(k % WORD, lo, hi);
            }
        }
        for (b, t) in ws.b.iter_mut().zip(tau.iter()) {
            *b = scale * t;
        }
        let mut sibling = None;
        for (mi, &j) in spec.muscles.iter().enumerate() {
            for upper in [false, true] {
                let u = usize::from(upper);
                let value = &mut bounds[(2 * (ai * n_sel + mi) + u) * stride];
                // In closed form, or known at its limit: one branch on both, the
                // value selected (which holds is data, and mispredicts).
                let (closed, limit) = if upper {
                    (ws.face.upper[j], p.upper[j])
                } else {
                    (ws.face.lower[j], p.lower[j])
                };
                let in_closed_form = on_face & !closed.is_nan();
                if in_closed_form | ws.known[j / WORD].has(j % WORD, upper) {
                    *value = if in_closed_form { closed } else { limit };
                    implied += 1;
                    continue;
                }
                control.check()?;
                ws.cost[j] = if upper { -1.0 } else { 1.0 };
                let lp = BoxLp {
                    a: &p.a,
                    b: &ws.b,
                    cost: &ws.cost,
                    lower: &p.lower,
                    upper: &p.upper,
                };
                lps += 1;
                let slot = bound_slot(ai, mi, n_sel, upper);
                // Seeds: the same bound at the next larger alpha (this direction's
                // basis), then at the next smaller one (the previous direction's).
                let (mut seeds, mut n_seeds) = ([0; 2], 0);
                for k in [larger, smaller].into_iter().flatten() {
                    seeds[n_seeds] = bound_slot(k, mi, n_sel, upper);
                    n_seeds += 1;
                }
                match solver.resolve_b(slot, &seeds[..n_seeds], sibling, &lp, &mut ws.x) {
                    Ok(LpStatus::Optimal { .. }) => {
                        sibling = Some(slot);
                        *value = ws.x[j].clamp(p.lower[j], p.upper[j]);
                        mark_at_bounds(&mut ws.known, solver.at_bounds(), &ws.x, p);
                    }
                    // An empty set here can only be round-off in c: report, don't guess.
                    _ => {
                        status = DirectionStatus::Failed;
                        alpha_status[ai * stride] = DirectionStatus::Failed;
                    }
                }
                ws.cost[j] = 0.0;
            }
        }
        larger = Some(ai);
    }
    Ok((status, force, least, lps, implied))
}

/// Adds to `known` the muscles at a limit in a solved bound LP's point x: as the
/// solver reports them (`LpSolver::at_bounds`), else compared here.
fn mark_at_bounds(known: &mut [AtBounds], reported: Option<AtBounds>, x: &[f64], p: &ForceProblem) {
    if let (Some(at), [only]) = (reported, &mut *known) {
        *only = only.or(at);
        return;
    }
    let chunks = x
        .chunks(WORD)
        .zip(p.lower.chunks(WORD))
        .zip(p.upper.chunks(WORD));
    for (k, ((x, lo), hi)) in known.iter_mut().zip(chunks) {
        *k = k.or(AtBounds::of(x, lo, hi).unwrap_or_default());
    }
}

/// Directions solved in sequence by one solver. Fixed (not derived from the thread
/// count), so a warm-starting solver sees the same history on any machine and the
/// numbers do not depend on threads or on how a job is split across workers.
pub const SWEEP_CHUNK: usize = 256;

/// Visiting order of a sweep and its split into chunks of `SWEEP_CHUNK`, each
/// solved by one solver in order (so warm starts see neighbouring directions).
pub fn sweep_chunks(dirs: &Directions) -> Vec<Vec<usize>> {
    order_chunks(&crate::sphere::coherent_order(dirs))
}

/// Whether `order` holds each of 0..n exactly once.
pub fn is_permutation(order: &[usize], n: usize) -> bool {
    let mut seen = vec![false; n];
    order.len() == n
        && order
            .iter()
            .all(|&k| k < n && !std::mem::replace(&mut seen[k], true))
}

/// `order` split into chunks of `SWEEP_CHUNK`.
fn order_chunks(order: &[usize]) -> Vec<Vec<usize>> {
    order.chunks(SWEEP_CHUNK).map(<[usize]>::to_vec).collect()
}

/// The coherent visiting order of `dirs` and the directions in that order. A sweep
/// over a contiguous run of these starting at a multiple of `SWEEP_CHUNK`, visited as
/// given (`vectormap_in_order` with the identity order), repeats exactly the solves
/// of the whole sweep: that is how split jobs get the whole job's numbers.
///
/// Every chunk of a split job and its merge need the whole job's order, a sort of
/// all its directions (~10 ms for 100,000, against ~5 ms to solve a chunk's max-force
/// LPs), so the orders of the last few direction sets are kept and shared.
pub fn visiting_order(dirs: &Directions) -> Arc<(Vec<usize>, Directions)> {
    type Recent = Vec<(Directions, Arc<(Vec<usize>, Directions)>)>;
    static RECENT: Mutex<Recent> = Mutex::new(Vec::new());
    const KEEP: usize = 4;
    let lock = || {
        RECENT
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    };
    if let Some((_, hit)) = lock().iter().find(|(d, _)| d == dirs) {
        return hit.clone();
    }
    let order = crate::sphere::coherent_order(dirs);
    let visited = Directions(order.iter().map(|&k| dirs.0[k]).collect());
    let computed = Arc::new((order, visited));
    let mut recent = lock();
    recent.insert(0, (dirs.clone(), computed.clone()));
    recent.truncate(KEEP);
    computed
}

/// Computes a vectormap over `dirs` visited along the coherent order (see
/// `vectormap_in_order`).
pub fn vectormap(
    p: &ForceProblem,
    dirs: &Directions,
    spec: &SweepSpec,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<Vectormap, Cancelled> {
    vectormap_in_order(
        p,
        dirs,
        &crate::sphere::coherent_order(dirs),
        spec,
        make_solver,
        control,
    )
}

/// Computes a vectormap over `dirs`, visiting them in `order` (a permutation of
/// 0..n) in chunks of `SWEEP_CHUNK`, in parallel, each chunk with its own solver
/// from `make_solver`. Results are in the caller's direction order and do not
/// depend on the thread count. Advances `control` by one per direction (the
/// caller sets the total).
pub fn vectormap_in_order(
    p: &ForceProblem,
    dirs: &Directions,
    order: &[usize],
    spec: &SweepSpec,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<Vectormap, Cancelled> {
    let n_dirs = dirs.len();
    let (n, n_a, n_m) = (p.n_muscles(), spec.alphas.len(), spec.muscles.len());
    let n_b = 2 * n_a * n_m;
    assert!(
        is_permutation(order, n_dirs),
        "visiting order is not a permutation of the directions"
    );
    let chunks = order_chunks(order);
    let plan = BoundPlan::new(p, spec, make_solver().as_mut(), control)?;
    let outputs: Vec<ChunkOut> = chunks
        .par_iter()
        .map(|chunk| {
            let mut solver = make_solver();
            let mut ws = Workspace::new(p);
            let mut tau = DVector::zeros(p.n_dofs());
            let len = chunk.len();
            let mut out = ChunkOut {
                force: vec![f64::NAN; len],
                min_force: vec![f64::NAN; len],
                status: vec![DirectionStatus::Failed; len],
                alpha_status: vec![DirectionStatus::Failed; len * n_a],
                activation: vec![f64::NAN; len * n],
                bounds: vec![f64::NAN; len * n_b],
                lps: 0,
                implied: 0,
                fallbacks: 0,
            };
            for (pos, &k) in chunk.iter().enumerate() {
                control.check()?;
                let (st, force, least, lps, implied) = solve_direction(
                    control,
                    p,
                    &dirs.0[k],
                    spec,
                    &plan,
                    solver.as_mut(),
                    &mut ws,
                    &mut tau,
                    &mut out.activation[pos * n..(pos + 1) * n],
                    // Empty when no bounds are asked for.
                    out.bounds.get_mut(pos..).unwrap_or_default(),
                    out.alpha_status.get_mut(pos..).unwrap_or_default(),
                    len,
                )?;
                (out.status[pos], out.force[pos], out.min_force[pos]) = (st, force, least);
                (out.lps, out.implied) = (out.lps + lps, out.implied + implied);
                control.advance(1);
            }
            out.fallbacks = solver.fallbacks();
            Ok(out)
        })
        .collect::<Result<_, Cancelled>>()?;

    // Every value is written below (`order` is a permutation of 0..n_dirs and
    // the chunks cover it), so the large arrays start as zeroed pages.
    let mut vm = Vectormap {
        directions: dirs.clone(),
        max_force: vec![f64::NAN; n_dirs],
        min_force: vec![f64::NAN; n_dirs],
        activation_at_max: DMatrix::from_vec(n_dirs, n, vec![0.0; n_dirs * n]),
        status: vec![DirectionStatus::Failed; n_dirs],
        alphas: spec.alphas.clone(),
        alpha_status: vec![DirectionStatus::Failed; n_a * n_dirs],
        muscles: spec.muscles.iter().map(|&j| p.muscles[j].clone()).collect(),
        lower: vec![0.0; n_m * n_a * n_dirs],
        upper: vec![0.0; n_m * n_a * n_dirs],
        lp_count: outputs.iter().map(|o| o.lps).sum(),
        implied_bounds: outputs.iter().map(|o| o.implied).sum(),
        fallbacks: outputs.iter().map(|o| o.fallbacks).sum(),
    };
    for (chunk, o) in chunks.iter().zip(&outputs) {
        for (pos, &k) in chunk.iter().enumerate() {
            vm.max_force[k] = o.force[pos];
            vm.min_force[k] = o.min_force[pos];
            vm.status[k] = o.status[pos];
            for ai in 0..n_a {
                vm.alpha_status[ai * n_dirs + k] = o.alpha_status[ai * chunk.len() + pos];
            }
            for j in 0..n {
                vm.activation_at_max[(k, j)] = o.activation[pos * n + j];
            }
        }
    }
    // Muscle-major bound series, one (muscle, alpha) row of n_dirs values per task:
    // each row is written in place from the chunks' direction-major buffers.
    if n_dirs > 0 {
        let rows = vm
            .lower
            .par_chunks_mut(n_dirs)
            .zip(vm.upper.par_chunks_mut(n_dirs))
            .enumerate();
        rows.for_each(|(row, (lower, upper))| {
            let (mi, ai) = (row / n_a, row % n_a);
            let at = 2 * (ai * n_m + mi);
            for (chunk, o) in chunks.iter().zip(&outputs) {
                let len = chunk.len();
                let (lo, up) = (&o.bounds[at * len..], &o.bounds[(at + 1) * len..]);
                for ((&k, &l), &u) in chunk.iter().zip(lo).zip(up) {
                    lower[k] = l;
                    upper[k] = u;
                }
            }
        });
    }
    Ok(vm)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `mark_at_bounds` adds a point's muscles at a limit to the known ones: the
    /// solver's report for one word, a comparison of x otherwise (here 93 muscles
    /// in two words, the second partial), leaving earlier marks set.
    #[test]
    fn marks_are_the_point_at_its_limits_added_to_the_known() {
        let n = 93;
        let model = serde_json::json!({
            "name": "wide", "source": "test", "dofs": ["q"],
            "muscles": (0..n).map(|j| serde_json::json!({
                "name": format!("m{j}"), "max_isometric_force": 1.0
            })).collect::<Vec<_>>(),
            "moment_arms": [vec![0.01; n]],
            "posture_deg": [0.0],
            "endpoint_jacobian": [[1.0], [0.0], [0.0], [0.0], [0.0], [0.0]],
        });
        let model = crate::model::LimbModel::from_json_bytes(model.to_string().as_bytes()).unwrap();
        let p =
            ForceProblem::new(&model, &crate::feasibility::ActivationLimits::default()).unwrap();
        let x: Vec<f64> = (0..n).map(|j| [0.0, 1.0, 0.5][j % 3]).collect();
        let mut known = vec![AtBounds::default(); 2];
        known[1].insert(90 - WORD, false, true);
        mark_at_bounds(&mut known, None, &x, &p);
        for j in 0..n {
            let (lo, hi) = (
                known[j / WORD].has(j % WORD, false),
                known[j / WORD].has(j % WORD, true),
            );
            assert_eq!((lo, hi), (j % 3 == 0, j % 3 == 1 || j == 90), "muscle {j}");
        }
        // One word and a report: the report, added.
        let mut one = vec![AtBounds { lower: 1, upper: 0 }];
        let reported = AtBounds { lower: 4, upper: 2 };
        mark_at_bounds(&mut one, Some(reported), &x[..3], &p);
        assert_eq!(one[0], AtBounds { lower: 5, upper: 2 });
    }

    /// `SweepLp::of_slot` inverts the slot numbering of a direction's LPs.
    #[test]
    fn slot_roles_invert_the_numbering() {
        let (n_alphas, n_sel) = (3, 5);
        assert_eq!(SweepLp::of_slot(0, n_alphas, n_sel), SweepLp::MaxForce);
        let mut seen = std::collections::BTreeSet::new();
        for alpha in 0..n_alphas {
            for muscle in 0..n_sel {
                for upper in [false, true] {
                    let slot = bound_slot(alpha, muscle, n_sel, upper);
                    assert!(seen.insert(slot), "slot {slot} used twice");
                    let role = SweepLp::Bound {
                        alpha,
                        muscle,
                        upper,
                    };
                    assert_eq!(SweepLp::of_slot(slot, n_alphas, n_sel), role);
                }
            }
        }
        let min = min_force_slot(n_alphas, n_sel);
        assert_eq!(SweepLp::of_slot(min, n_alphas, n_sel), SweepLp::MinForce);
        assert_eq!(SweepLp::of_slot(min + 1, n_alphas, n_sel), SweepLp::Other);
        assert_eq!(
            SweepLp::of_slot(usize::MAX, n_alphas, n_sel),
            SweepLp::Other
        );
    }
}
