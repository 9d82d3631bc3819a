//! The sweep over directions: their coherent visiting order, its chunks of
//! `SWEEP_CHUNK` (each solved in order by one solver, so warm starts see
//! neighbouring directions), the chunks solved in parallel and their results
//! merged into the caller's direction order.

use std::sync::{Arc, Mutex};

use nalgebra::{DMatrix, DVector, Vector3};
use rayon::prelude::*;

use super::cover::hull_vertices;
use super::direction::{Rows, Solved, Sweep, solve_direction};
use super::lps::{Peak, Workspace, peak_force};
use super::map::{DirectionStatus, Vectormap};
use super::plan::BoundPlan;
use super::ranges::{RANGES_CHUNK, RangeSweep, Ranges};
use super::spec::SweepSpec;
use crate::control::{Cancelled, Control};
use crate::feasibility::problem::ForceProblem;
use crate::lp::LpSolver;
use crate::sphere::{Directions, coherent_order};

/// Directions solved in sequence by one solver. Fixed (not derived from the thread
/// count), so a warm-starting solver sees the same history on any machine and the
/// numbers do not depend on threads or on how a job is split across workers.
pub const SWEEP_CHUNK: usize = 256;

/// Visiting order of a sweep and its split into chunks of `SWEEP_CHUNK`, each
/// solved by one solver in order (so warm starts see neighbouring directions).
pub fn sweep_chunks(dirs: &Directions) -> Vec<Vec<usize>> {
    order_chunks(&coherent_order(dirs), SWEEP_CHUNK)
}

/// Whether `order` holds each of 0..n exactly once.
pub fn is_permutation(order: &[usize], n: usize) -> bool {
    let mut seen = vec![false; n];
    order.len() == n
        && order
            .iter()
            .all(|&k| k < n && !std::mem::replace(&mut seen[k], true))
}

/// `order` split into chunks of `size`.
fn order_chunks(order: &[usize], size: usize) -> Vec<Vec<usize>> {
    order.chunks(size).map(<[usize]>::to_vec).collect()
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
    let order = coherent_order(dirs);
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
    vectormap_in_order(p, dirs, &coherent_order(dirs), spec, make_solver, control)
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
    let (chunks, outputs) = run(p, dirs, order, spec, false, make_solver, control)?;
    let mut vm = merge(p, dirs, spec, &chunks, &outputs);
    scatter_bounds(&mut vm, &chunks, &outputs);
    Ok(vm)
}

/// Like `vectormap_in_order`, but each bound is reported as its range over the
/// directions (see `ranges`), and only the LPs that could move a range are
/// solved: the map's `lower` and `upper` are empty.
pub fn ranges_in_order(
    p: &ForceProblem,
    dirs: &Directions,
    order: &[usize],
    spec: &SweepSpec,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<RangeSweep, Cancelled> {
    let (chunks, outputs) = run(p, dirs, order, spec, true, make_solver, control)?;
    let mut all = Ranges::new(p, spec);
    for r in outputs.iter().filter_map(|o| o.ranges.as_ref()) {
        all.merge(r);
    }
    let peaks_resolved = outputs.iter().map(|o| o.peaks_resolved).sum();
    Ok(RangeSweep::new(
        merge(p, dirs, spec, &chunks, &outputs),
        all,
        peaks_resolved,
    ))
}

/// The chunks of `order` solved in parallel, with or without `ranges`.
fn run(
    p: &ForceProblem,
    dirs: &Directions,
    order: &[usize],
    spec: &SweepSpec,
    ranges: bool,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<(Vec<Vec<usize>>, Vec<ChunkOut>), Cancelled> {
    assert!(
        is_permutation(order, dirs.len()),
        "visiting order is not a permutation of the directions"
    );
    let chunks = order_chunks(order, if ranges { RANGES_CHUNK } else { SWEEP_CHUNK });
    let plan = BoundPlan::new(p, spec, make_solver().as_mut(), control)?;
    let sweep = Sweep {
        control,
        p,
        spec,
        plan: &plan,
    };
    let outputs: Vec<ChunkOut> = chunks
        .par_iter()
        .map(|chunk| solve_chunk(&sweep, dirs, chunk, ranges, make_solver().as_mut()))
        .collect::<Result<_, Cancelled>>()?;
    Ok((chunks, outputs))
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
    /// In a ranges sweep, the chunk's ranges.
    ranges: Option<Ranges>,
    /// Of `lps`, the max-force LPs solved again to walk a direction's bounds
    /// after the hull's first pass (`cover`).
    peaks_resolved: u64,
}

impl ChunkOut {
    /// Room for `len` directions of a sweep over `n` muscles (without the
    /// bounds of each, and with the chunk's ranges, when `ranges`).
    fn new(len: usize, p: &ForceProblem, spec: &SweepSpec, ranges: bool) -> Self {
        let n = p.n_muscles();
        let (n_a, n_b) = (
            spec.alphas.len(),
            2 * spec.alphas.len() * spec.muscles.len(),
        );
        ChunkOut {
            force: vec![f64::NAN; len],
            min_force: vec![f64::NAN; len],
            status: vec![DirectionStatus::Failed; len],
            alpha_status: vec![DirectionStatus::Failed; len * n_a],
            activation: vec![f64::NAN; len * n],
            bounds: vec![f64::NAN; if ranges { 0 } else { len * n_b }],
            lps: 0,
            implied: 0,
            fallbacks: 0,
            ranges: ranges.then(|| Ranges::new(p, spec)),
            peaks_resolved: 0,
        }
    }

    /// The chunk's direction `pos` solved.
    fn record(&mut self, pos: usize, solved: &Solved) {
        self.status[pos] = solved.status;
        self.force[pos] = solved.force;
        self.min_force[pos] = solved.least;
        self.lps += solved.lps;
        self.implied += solved.implied;
    }
}

/// Solves the directions `chunk` (indices into `dirs`) in order with one solver,
/// keeping the chunk's `ranges` when asked. A ranges sweep where zero force is
/// feasible first finds every direction's max force and walks its hull's
/// vertices before the others, skipping those with no range end left to move
/// (`cover`).
fn solve_chunk(
    sweep: &Sweep,
    dirs: &Directions,
    chunk: &[usize],
    ranges: bool,
    solver: &mut dyn LpSolver,
) -> Result<ChunkOut, Cancelled> {
    let (p, spec) = (sweep.p, sweep.spec);
    let (n, n_a) = (p.n_muscles(), spec.alphas.len());
    let len = chunk.len();
    let mut ws = Workspace::new(p);
    let mut tau = DVector::zeros(p.n_dofs());
    let mut out = ChunkOut::new(len, p, spec, ranges);
    // A ranges sweep keeps one direction's bounds at a time.
    let n_bounds = 2 * n_a * spec.muscles.len();
    let mut one = vec![f64::NAN; if ranges { n_bounds } else { 0 }];
    let inside = if ranges && sweep.plan.zero_feasible && n_bounds > 0 {
        let inside = inside_hull(sweep, dirs, chunk, solver, &mut ws, &mut tau, &mut out)?;
        out.peaks_resolved = inside.iter().filter(|&&i| !i).count() as u64;
        inside
    } else {
        vec![false; len]
    };
    let vertices = (0..len).filter(|&pos| !inside[pos]);
    for pos in vertices.chain((0..len).filter(|&pos| inside[pos])) {
        sweep.control.check()?;
        if let Some(r) = out.ranges.as_mut().filter(|_| inside[pos]) {
            r.enter_hull(&spec.muscles, &p.lower, &p.upper);
            if r.settled(&spec.muscles, &p.lower, &p.upper) {
                // The first pass's max force stands; no bound can move a range.
                out.min_force[pos] = 0.0;
                for ai in 0..n_a {
                    out.alpha_status[ai * len + pos] = DirectionStatus::Ok;
                }
                r.pruned += n_bounds as u64;
                sweep.control.advance(1);
                continue;
            }
        }
        let (bounds, bound_stride) = match ranges {
            true => (&mut one[..], 1),
            // Empty when no bounds are asked for.
            false => (out.bounds.get_mut(pos..).unwrap_or_default(), len),
        };
        let rows = Rows {
            activation: &mut out.activation[pos * n..(pos + 1) * n],
            bounds,
            alpha_status: out.alpha_status.get_mut(pos..).unwrap_or_default(),
            stride: len,
            bound_stride,
        };
        // Inside the hull, the first pass's max force serves the bounds.
        let known = inside[pos].then_some(out.force[pos]);
        let r = out.ranges.as_mut();
        let solved = solve_direction(
            sweep,
            &dirs.0[chunk[pos]],
            known,
            solver,
            &mut ws,
            &mut tau,
            rows,
            r,
        )?;
        if let Some(r) = out.ranges.as_mut().filter(|_| !inside[pos]) {
            for ai in 0..n_a {
                r.vertex_walked(ai, out.alpha_status[ai * len + pos]);
            }
        }
        out.record(pos, &solved);
        sweep.control.advance(1);
    }
    out.fallbacks = solver.fallbacks();
    Ok(out)
}

/// A ranges sweep's first pass over `chunk`: every direction's max force,
/// recorded in `out` where it is `Ok` (its force point c(d) d), and per
/// direction whether that point is inside the hull of the others rather than
/// a vertex (`cover`).
fn inside_hull(
    sweep: &Sweep,
    dirs: &Directions,
    chunk: &[usize],
    solver: &mut dyn LpSolver,
    ws: &mut Workspace,
    tau: &mut DVector<f64>,
    out: &mut ChunkOut,
) -> Result<Vec<bool>, Cancelled> {
    let p = sweep.p;
    let n = p.n_muscles();
    let mut points: Vec<Option<Vector3<f64>>> = vec![None; chunk.len()];
    for (pos, &k) in chunk.iter().enumerate() {
        sweep.control.check()?;
        let d = &dirs.0[k];
        p.jv_t.mul_to(d, tau);
        out.lps += 1;
        if let Ok(Peak::Ok { force, .. }) = peak_force(p, tau, solver, ws, true) {
            out.force[pos] = force;
            out.status[pos] = DirectionStatus::Ok;
            out.activation[pos * n..(pos + 1) * n].copy_from_slice(&ws.x_aug[..n]);
            points[pos] = Some(d * force);
        }
    }
    Ok(hull_vertices(&points).into_iter().map(|v| !v).collect())
}

/// The vectormap of the chunks' results, in the caller's direction order, its
/// bounds not yet in place (`scatter_bounds`).
fn merge(
    p: &ForceProblem,
    dirs: &Directions,
    spec: &SweepSpec,
    chunks: &[Vec<usize>],
    outputs: &[ChunkOut],
) -> Vectormap {
    let n_dirs = dirs.len();
    let (n, n_a) = (p.n_muscles(), spec.alphas.len());
    // Every value is written below (the chunks cover a permutation of
    // 0..n_dirs), so the large array starts as zeroed pages.
    let mut vm = Vectormap {
        directions: dirs.clone(),
        max_force: vec![f64::NAN; n_dirs],
        min_force: vec![f64::NAN; n_dirs],
        activation_at_max: DMatrix::from_vec(n_dirs, n, vec![0.0; n_dirs * n]),
        status: vec![DirectionStatus::Failed; n_dirs],
        alphas: spec.alphas.clone(),
        alpha_status: vec![DirectionStatus::Failed; n_a * n_dirs],
        muscles: spec.muscles.iter().map(|&j| p.muscles[j].clone()).collect(),
        lower: Vec::new(),
        upper: Vec::new(),
        lp_count: outputs.iter().map(|o| o.lps).sum(),
        implied_bounds: outputs.iter().map(|o| o.implied).sum(),
        fallbacks: outputs.iter().map(|o| o.fallbacks).sum(),
    };
    scatter_directions(&mut vm, chunks, outputs);
    vm
}

/// Each direction's force, least force, statuses and activation at its place.
fn scatter_directions(vm: &mut Vectormap, chunks: &[Vec<usize>], outputs: &[ChunkOut]) {
    let (n_dirs, n_a, n) = (vm.n_dirs(), vm.alphas.len(), vm.activation_at_max.ncols());
    for (chunk, o) in chunks.iter().zip(outputs) {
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
}

/// Muscle-major bound series, one (muscle, alpha) row of n_dirs values per task:
/// each row is written in place from the chunks' direction-major buffers.
fn scatter_bounds(vm: &mut Vectormap, chunks: &[Vec<usize>], outputs: &[ChunkOut]) {
    let (n_dirs, n_a, n_m) = (vm.n_dirs(), vm.alphas.len(), vm.muscles.len());
    // Every value is written below, so these start as zeroed pages.
    vm.lower = vec![0.0; n_m * n_a * n_dirs];
    vm.upper = vec![0.0; n_m * n_a * n_dirs];
    if n_dirs == 0 {
        return;
    }
    let rows = vm
        .lower
        .par_chunks_mut(n_dirs)
        .zip(vm.upper.par_chunks_mut(n_dirs))
        .enumerate();
    rows.for_each(|(row, (lower, upper))| {
        let (mi, ai) = (row / n_a, row % n_a);
        let at = 2 * (ai * n_m + mi);
        for (chunk, o) in chunks.iter().zip(outputs) {
            let len = chunk.len();
            let (lo, up) = (&o.bounds[at * len..], &o.bounds[(at + 1) * len..]);
            for ((&k, &l), &u) in chunk.iter().zip(lo).zip(up) {
                lower[k] = l;
                upper[k] = u;
            }
        }
    });
}
