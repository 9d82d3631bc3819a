//! The feasible force set along a motion (the `motion_vectormap` kind's
//! engine). Frame k is a force problem of its own: A_k = R_k diag(F_k) and
//! the endpoint Jacobian J_k, so the max force along a unit direction d is
//!
//!   c_k(d) = max c  s.t.  A_k a = c J_k,v^T d,  lo <= a <= hi,  c >= 0,
//!
//! solved by the one-posture vectormap engine on the same directions at every
//! frame. Each frame's vectormap is reduced to what a time series holds: c_k(d)
//! per direction, the peak max_d c_k(d) and its direction, and, per selected
//! muscle and alpha, the range over directions of each activation bound (the
//! lower bound's least and greatest value, the upper bound's likewise: the
//! sweep reports these itself, [`ranges_in_order`], solving only the bound LPs
//! that could move them); optionally the volume of the frame's feasible force
//! polytope. A frame's numbers depend on that frame alone (its vectormap starts
//! from fresh solvers), so frames computed in any grouping or order are the
//! same bits.

use rayon::prelude::*;

use super::polytope::{PolytopeError, PolytopeSpec, feasible_force_polytope};
pub use super::vectormap::RANGE_VALUES;
use super::vectormap::{DirectionStatus, RangeSweep, ranges_in_order, visiting_order};
use super::{ForceProblem, SweepSpec};
use crate::control::{Cancelled, Control};
use crate::lp::LpSolver;
use crate::sphere::Directions;

/// One frame's force set, reduced.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMap {
    /// c_k(d) per direction, N; NaN where the direction's status is not `ok`.
    pub max_force: Vec<f64>,
    /// max_d c_k(d) and the index of its direction (the first of equals);
    /// None when no direction is `ok`.
    pub peak: Option<(f64, usize)>,
    /// Directions whose status is not `ok` (infeasible, unbounded, failed).
    pub not_ok: u64,
    /// Per `(mi * alphas + ai) * RANGE_VALUES`: min_d and max_d of the lower
    /// bound, then of the upper bound, over the directions where alpha ai is
    /// `ok`; NaN where none is.
    pub bound_ranges: Vec<f64>,
    /// The feasible force polytope's volume, N^3, when asked for; None
    /// when the set is empty, unbounded or flat.
    pub volume: Option<f64>,
    pub lp_count: u64,
    pub implied_bounds: u64,
    /// Bound LPs not solved because their value could not move a range
    /// (`vectormap::ranges_in_order`).
    pub pruned_bounds: u64,
    pub fallbacks: u64,
}

/// The frames' force sets on `dirs`, with the bounds `spec` asks for (the
/// same at every frame) and, with `volume`, each polytope's volume. Frames
/// run in parallel; `control` advances by one per frame and direction.
pub fn motion_map(
    frames: &[ForceProblem],
    dirs: &Directions,
    spec: &SweepSpec,
    volume: bool,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<Vec<FrameMap>, Cancelled> {
    let order = visiting_order(dirs);
    frames
        .par_iter()
        .map(|p| frame_map(p, dirs, &order.0, spec, volume, make_solver, control))
        .collect()
}

/// One frame's force set, its directions visited in `order`.
fn frame_map(
    p: &ForceProblem,
    dirs: &Directions,
    order: &[usize],
    spec: &SweepSpec,
    volume: bool,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<FrameMap, Cancelled> {
    let RangeSweep {
        map: vm,
        ranges: bound_ranges,
        pruned,
        // Counted in the map's lp_count.
        peaks_resolved: _,
    } = ranges_in_order(p, dirs, order, spec, make_solver, control)?;
    let n = vm.n_dirs();
    let ok = |k: usize| vm.status[k] == DirectionStatus::Ok;
    let max_force: Vec<f64> = (0..n)
        .map(|k| if ok(k) { vm.max_force[k] } else { f64::NAN })
        .collect();
    let peak = (0..n)
        .filter(|&k| ok(k))
        .fold(None, |best: Option<(f64, usize)>, k| match best {
            Some((c, _)) if c >= max_force[k] => best,
            _ => Some((max_force[k], k)),
        });
    let volume = if volume {
        polytope_volume(p, make_solver, control)?
    } else {
        None
    };
    Ok(FrameMap {
        not_ok: (0..n).filter(|&k| !ok(k)).count() as u64,
        max_force,
        peak,
        bound_ranges,
        volume,
        lp_count: vm.lp_count,
        implied_bounds: vm.implied_bounds,
        pruned_bounds: pruned,
        fallbacks: vm.fallbacks,
    })
}

/// The volume of `p`'s feasible force polytope (certified to the polytope
/// kind's default tolerance); None when it has none (empty, unbounded,
/// degenerate, or a support LP failed). Its support LPs do not advance
/// `control` (the frame's progress counts directions), but a cancel stops it.
fn polytope_volume(
    p: &ForceProblem,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<Option<f64>, Cancelled> {
    control.check()?;
    match feasible_force_polytope(p, &PolytopeSpec::default(), make_solver, &Control::new()) {
        Ok(poly) => Ok(Some(poly.volume)),
        Err(PolytopeError::Cancelled(c)) => Err(c),
        Err(_) => Ok(None),
    }
}
