//! One direction of a sweep: its max-force LP (on the last direction's optimal
//! vertex when that basis is still optimal: `OptimalFace::advance`), its least
//! force, then its bound LPs alpha by alpha from the largest down, muscle by
//! muscle.
//!
//! Near maximal force some or all bounds are known in closed form from the
//! max-force optimum's vertex (`face::OptimalFace`) and are not solved; nor is a
//! bound known to be at its limit: some LP of this alpha and direction ended at
//! a point with the muscle at that limit (such a point attains it, and no point
//! passes it), or it was at the limit at a larger alpha and is at zero force too
//! (`BoundPlan`). A ranges sweep also skips a bound that cannot move its range
//! over directions (`ranges`); inside the hull of its force points (`cover`)
//! it walks, on the first pass's max force, only the bounds still open there.
//!
//! b = alpha (1 - ALPHA_BACKOFF) c(d) tau_d; each slot's A, cost and bounds never
//! change, so the LPs go through `LpSolver::resolve_b`, seeded with the same bound
//! at the next larger alpha (its basis often still fits, and it gives cold slots a
//! dual feasible start) and then at the next smaller alpha (the previous
//! direction's basis, which fits often enough to spare a fifth of the dual simplex
//! runs); a slot with no basis yet starts from the last bound LP solved at this
//! alpha (its sibling: the same b, so its point is feasible), the alpha's first
//! from the max-force LP's basis narrowed to the muscles' columns (its point,
//! scaled by alpha, is feasible). On wide models these are also the start of a
//! slot whose own basis is far from the new b.

use nalgebra::{DVector, Vector3};

use super::lps::{Peak, Workspace, least_force, peak_force};
use super::map::DirectionStatus;
use super::plan::BoundPlan;
use super::ranges::Ranges;
use super::slots::{MAX_FORCE_SLOT, bound_slot, min_force_slot};
use super::spec::{ALPHA_BACKOFF, SweepSpec};
use crate::control::{Cancelled, Control};
use crate::feasibility::problem::ForceProblem;
use crate::lp::at_bounds::WORD;
use crate::lp::{AtBounds, BoxLp, LpSolver, LpStatus};

/// What every direction of a sweep shares.
pub(super) struct Sweep<'a> {
    pub(super) control: &'a Control,
    pub(super) p: &'a ForceProblem,
    pub(super) spec: &'a SweepSpec,
    pub(super) plan: &'a BoundPlan,
}

/// Where one direction's numbers go in its chunk's buffers: the activation at
/// maximal force (n), bound i at `bounds[i * bound_stride]` and alpha ai's
/// status at `alpha_status[ai * stride]` (bounds not computed are left as they
/// are). A ranges sweep's `bounds` hold its current direction's alone
/// (`bound_stride` 1).
pub(super) struct Rows<'a> {
    pub(super) activation: &'a mut [f64],
    pub(super) bounds: &'a mut [f64],
    pub(super) alpha_status: &'a mut [DirectionStatus],
    pub(super) stride: usize,
    pub(super) bound_stride: usize,
}

impl Rows<'_> {
    /// Where the bound of selected muscle `mi` (of `n_sel`) at alpha index
    /// `ai` goes in `bounds`.
    fn bound_at(&self, ai: usize, mi: usize, n_sel: usize, upper: bool) -> usize {
        (2 * (ai * n_sel + mi) + usize::from(upper)) * self.bound_stride
    }

    fn mark_alphas(&mut self, n_alphas: usize, status: DirectionStatus) {
        for ai in 0..n_alphas {
            self.alpha_status[ai * self.stride] = status;
        }
    }
}

/// A direction's outcome: its status, c(d), c_min(d), the LPs solved and the
/// bounds known without an LP.
pub(super) struct Solved {
    pub(super) status: DirectionStatus,
    pub(super) force: f64,
    pub(super) least: f64,
    pub(super) lps: u64,
    pub(super) implied: u64,
}

impl Solved {
    /// A direction that stopped before its bounds, with c(d) `force` (or NaN).
    fn stopped(status: DirectionStatus, force: f64, lps: u64) -> Self {
        Solved {
            status,
            force,
            least: f64::NAN,
            lps,
            implied: 0,
        }
    }
}

/// Solves direction d (see the module's doc), writing tau_d to `tau` and its
/// numbers to `rows`; with `ranges`, only the bounds that could move the
/// chunk's ranges are solved (the others are NaN in `rows`). With `known`, the
/// max force c(d) is known (a first pass's, its activation in `rows`) and only
/// the bounds are walked, without the face's closed forms. Checks `control`
/// before every bound LP: on a large model one direction's 2 x alphas x muscles
/// LPs take minutes, and a cancel must not wait for them.
#[allow(clippy::too_many_arguments)]
pub(super) fn solve_direction(
    sweep: &Sweep,
    d: &Vector3<f64>,
    known: Option<f64>,
    solver: &mut dyn LpSolver,
    ws: &mut Workspace,
    tau: &mut DVector<f64>,
    mut rows: Rows,
    mut ranges: Option<&mut Ranges>,
) -> Result<Solved, Cancelled> {
    let (p, spec) = (sweep.p, sweep.spec);
    let (n_alphas, n_sel) = (spec.alphas.len(), spec.muscles.len());
    p.jv_t.mul_to(d, tau);
    let peak = match known {
        Some(force) => {
            ws.x_aug[..p.n_muscles()].copy_from_slice(rows.activation);
            Ok(Peak::Ok {
                force,
                face_set: false,
            })
        }
        None => {
            rows.activation.fill(f64::NAN);
            peak_force(p, tau, solver, ws, n_sel > 0)
        }
    };
    let (force, face_set) = match peak {
        Ok(Peak::Ok { force, face_set }) => (force, face_set),
        stop => {
            let status = match stop {
                Ok(Peak::Infeasible) => DirectionStatus::Infeasible,
                Ok(Peak::Unbounded) => DirectionStatus::Unbounded,
                _ => DirectionStatus::Failed,
            };
            rows.mark_alphas(n_alphas, status);
            return Ok(Solved::stopped(status, f64::NAN, 1));
        }
    };
    rows.activation.copy_from_slice(&ws.x_aug[..p.n_muscles()]);
    // The max-force LP, when solved here; then the least-force LP.
    let peak_lp = u64::from(known.is_none());
    let (least, lps) = if sweep.plan.zero_feasible {
        (Ok(0.0), peak_lp)
    } else {
        let slot = min_force_slot(n_alphas, n_sel);
        (
            least_force(solver, slot, ws).map(|c| c.min(force)),
            peak_lp + 1,
        )
    };
    let Ok(least) = least else {
        rows.mark_alphas(n_alphas, DirectionStatus::Failed);
        return Ok(Solved::stopped(DirectionStatus::Failed, force, lps));
    };
    rows.mark_alphas(n_alphas, DirectionStatus::Ok);
    if let Some(r) = ranges.as_deref_mut() {
        r.start_direction(&ws.x_aug[..p.n_muscles()], force);
    }
    let walk = BoundWalk {
        sweep,
        solver,
        ws,
        tau,
        rows,
        force,
        least,
        on_face: n_sel > 0 && face_set,
        neighbours: [None, None],
        sibling: None,
        status: DirectionStatus::Ok,
        lps,
        implied: 0,
        ranges,
    };
    walk.run()
}

/// The walk over a direction's bound LPs, after its max-force LP found c(d).
struct BoundWalk<'a> {
    sweep: &'a Sweep<'a>,
    solver: &'a mut dyn LpSolver,
    ws: &'a mut Workspace,
    tau: &'a DVector<f64>,
    rows: Rows<'a>,
    /// c(d) and c_min(d), N.
    force: f64,
    least: f64,
    /// Whether this alpha's bounds come from the max-force optimum's vertex
    /// (`face`): from alpha = 1 down, for as long as any does.
    on_face: bool,
    /// The alphas whose LPs of the same bound seed this alpha's: the next larger
    /// (walked just before: this direction's basis), then the next smaller (the
    /// previous direction's).
    neighbours: [Option<usize>; 2],
    /// The slot of the last bound LP solved at this alpha.
    sibling: Option<usize>,
    status: DirectionStatus,
    lps: u64,
    implied: u64,
    /// A ranges sweep's chunk ranges (`ranges`).
    ranges: Option<&'a mut Ranges>,
}

impl BoundWalk<'_> {
    fn run(mut self) -> Result<Solved, Cancelled> {
        // known: whether muscle k's min (max) at this alpha is known to be at its
        // lower (upper) limit, from a solved LP's point x with x_k at that limit
        // or carried from the larger alphas (`BoundPlan`).
        self.ws.known.fill(AtBounds::default());
        self.ws.cost.fill(0.0);
        let sweep = self.sweep;
        let descending = &sweep.plan.descending;
        for (rank, &ai) in descending.iter().enumerate() {
            self.neighbours[1] = descending.get(rank + 1).copied();
            self.alpha(ai)?;
        }
        Ok(Solved {
            status: self.status,
            force: self.force,
            least: self.least,
            lps: self.lps,
            implied: self.implied,
        })
    }

    /// The bounds of alpha index `ai`, or its status `Infeasible` when floors
    /// force more than alpha c(d) along d.
    fn alpha(&mut self, ai: usize) -> Result<(), Cancelled> {
        let alpha = self.sweep.spec.alphas[ai];
        if alpha * self.force < self.least {
            self.rows.alpha_status[ai * self.rows.stride] = DirectionStatus::Infeasible;
            return Ok(());
        }
        let (p, muscles) = (self.sweep.p, &self.sweep.spec.muscles);
        if let Some(r) = self.ranges.as_deref_mut()
            && r.alpha_settled(ai, muscles, &p.lower, &p.upper)
        {
            r.pruned += 2 * muscles.len() as u64;
            return Ok(());
        }
        self.carry_known(alpha);
        let scale = (alpha * (1.0 - ALPHA_BACKOFF) * self.force).max(self.least);
        if let Some(r) = self.ranges.as_deref_mut() {
            r.start_alpha(scale, self.sweep.plan.zero_activation);
        }
        self.on_face = self.on_face && self.ws.face.bounds_at(self.sweep.p, scale);
        if self.on_face {
            self.mark_face_limits();
        }
        for (b, t) in self.ws.b.iter_mut().zip(self.tau.iter()) {
            *b = scale * t;
        }
        self.sibling = None;
        let sweep = self.sweep;
        let n_sel = sweep.spec.muscles.len();
        match self
            .ranges
            .as_deref()
            .and_then(|r| r.open_bounds(ai))
            .map(<[_]>::len)
        {
            // Inside the hull only the open bounds are walked; the rest are
            // pruned (NaN).
            Some(n_open) => {
                let at = self.rows.bound_at(ai, 0, n_sel, false);
                self.rows.bounds[at..at + 2 * n_sel].fill(f64::NAN);
                for i in 0..n_open {
                    let open = self.ranges.as_deref().and_then(|r| r.open_bounds(ai));
                    let (mi, upper) = open.expect("open bounds")[i];
                    self.bound(ai, mi, sweep.spec.muscles[mi], upper)?;
                }
                if let Some(r) = self.ranges.as_deref_mut() {
                    r.pruned += (2 * n_sel - n_open) as u64;
                }
            }
            None => {
                for (mi, &j) in sweep.spec.muscles.iter().enumerate() {
                    for upper in [false, true] {
                        self.bound(ai, mi, j, upper)?;
                    }
                }
            }
        }
        if let Some(r) = self.ranges.as_deref_mut() {
            let rows = &self.rows;
            debug_assert_eq!(
                rows.bound_stride, 1,
                "a ranges sweep's bounds are one direction's"
            );
            let at = rows.bound_at(ai, 0, n_sel, false);
            r.commit(
                ai,
                rows.alpha_status[ai * rows.stride],
                &rows.bounds[at..at + 2 * n_sel],
            );
        }
        self.neighbours[0] = Some(ai);
        Ok(())
    }

    /// At a new alpha, the known limits are those of the larger alphas that are
    /// at their limit at zero force too (`BoundPlan`; none when alpha < 0).
    fn carry_known(&mut self, alpha: f64) {
        let at_rest = &self.sweep.plan.at_rest;
        for (known, &rest) in self.ws.known.iter_mut().zip(at_rest) {
            *known = if alpha >= 0.0 {
                known.and(rest)
            } else {
                AtBounds::default()
            };
        }
    }

    /// Adds to the known limits the muscles the face's closed forms put at a limit.
    fn mark_face_limits(&mut self) {
        let (p, ws) = (self.sweep.p, &mut *self.ws);
        for k in 0..p.n_muscles() {
            let (lo, hi) = (
                ws.face.lower[k] == p.lower[k],
                ws.face.upper[k] == p.upper[k],
            );
            ws.known[k / WORD].insert(k % WORD, lo, hi);
        }
    }

    /// Selected muscle `mi` (the model's muscle `j`) at alpha index `ai`: its min
    /// or (`upper`) max, implied when it can be, else solved.
    fn bound(&mut self, ai: usize, mi: usize, j: usize, upper: bool) -> Result<(), Cancelled> {
        let n_sel = self.sweep.spec.muscles.len();
        let at = self.rows.bound_at(ai, mi, n_sel, upper);
        if let Some(value) = self.implied_bound(j, upper) {
            self.rows.bounds[at] = value;
            self.implied += 1;
            return Ok(());
        }
        let p = self.sweep.p;
        let limit = if upper { p.upper[j] } else { p.lower[j] };
        if let Some(r) = self.ranges.as_deref_mut()
            && r.cannot_move(ai, mi, j, upper, limit, &self.ws.b)
        {
            self.rows.bounds[at] = f64::NAN;
            r.pruned += 1;
            return Ok(());
        }
        self.sweep.control.check()?;
        match self.solve_bound(ai, mi, j, upper, bound_slot(ai, mi, n_sel, upper)) {
            Some(value) => self.rows.bounds[at] = value,
            // An empty set here can only be round-off in c: report, don't guess.
            None => {
                self.status = DirectionStatus::Failed;
                self.rows.alpha_status[ai * self.rows.stride] = DirectionStatus::Failed;
            }
        }
        Ok(())
    }

    /// The bound without an LP: in closed form on the face, or known at its
    /// limit. One branch on both, the value selected (which holds is data, and
    /// mispredicts).
    fn implied_bound(&self, j: usize, upper: bool) -> Option<f64> {
        let (p, face) = (self.sweep.p, &self.ws.face);
        let (closed, limit) = if upper {
            (face.upper[j], p.upper[j])
        } else {
            (face.lower[j], p.lower[j])
        };
        let in_closed_form = self.on_face & !closed.is_nan();
        let known = self.ws.known[j / WORD].has(j % WORD, upper);
        (in_closed_form | known).then_some(if in_closed_form { closed } else { limit })
    }

    /// Solves the bound LP in `slot` (alpha index `ai`) from its seeds; None
    /// when it does not end optimal. Its point's muscles at a limit become
    /// known; in a ranges sweep it adds its point and certificate.
    fn solve_bound(
        &mut self,
        ai: usize,
        mi: usize,
        j: usize,
        upper: bool,
        slot: usize,
    ) -> Option<f64> {
        let p = self.sweep.p;
        let ws = &mut *self.ws;
        ws.cost[j] = if upper { -1.0 } else { 1.0 };
        let lp = BoxLp {
            a: &p.a,
            b: &ws.b,
            cost: &ws.cost,
            lower: &p.lower,
            upper: &p.upper,
        };
        self.lps += 1;
        let n_sel = self.sweep.spec.muscles.len();
        let (mut seeds, mut n_seeds) = ([0; 2], 0);
        for k in self.neighbours.into_iter().flatten() {
            seeds[n_seeds] = bound_slot(k, mi, n_sel, upper);
            n_seeds += 1;
        }
        // The first bound LP of an alpha has no sibling yet: the max-force LP's
        // basis on the muscles' columns is one (its point, scaled, is feasible).
        let sibling = self.sibling.unwrap_or(MAX_FORCE_SLOT);
        let solved = self
            .solver
            .resolve_b(slot, &seeds[..n_seeds], Some(sibling), &lp, &mut ws.x);
        let value = match solved {
            Ok(LpStatus::Optimal { .. }) => {
                self.sibling = Some(slot);
                mark_at_bounds(&mut ws.known, self.solver.at_bounds(), &ws.x, p);
                if let Some(r) = self.ranges.as_deref_mut() {
                    r.add_point(&ws.x);
                    r.keep_certificate(ai, mi, j, upper, p, &*self.solver, slot, &ws.cost);
                }
                Some(ws.x[j].clamp(p.lower[j], p.upper[j]))
            }
            _ => None,
        };
        ws.cost[j] = 0.0;
        value
    }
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
}
