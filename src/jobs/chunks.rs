//! Large sweeps split into chunks that different workers compute in parallel,
//! and the merge of their partial results into the job's one result.
//!
//! A chunk is a range of directions made of whole sweep chunks
//! (`SWEEP_CHUNK`), starting at a multiple of it. Each sweep chunk is solved by
//! a fresh solver in direction order, wherever it runs, so the merged result of a
//! split job equals the result of the same job run whole, bit for bit.
//! `vectormap` jobs split into one vectormap per chunk; `vectormap_stats` jobs
//! into one per model per chunk, whose statistics are taken after the merge.
//!
//! Jobs of other kinds split into ranges of their own instead, through
//! [`Split`]: Monte Carlo jobs into ranges of iterations, activation samples
//! into ranges of chains; each kind's module plans, computes and merges them,
//! and `plan`, `run_chunk` and `merge` here dispatch through the trait.

use std::time::Instant;

use nalgebra::DMatrix;
use serde_json::{Value, json};

use super::layout::{Bound, Field, PartArray};
use super::run::SolverChoice;
use super::run::{RunError, make_solver, status_codes, with_provenance};
use super::spec::JobSpec;
use crate::control::Control;
use crate::feasibility::vectormap::{
    SWEEP_CHUNK, alpha_one, spread, vectormap_in_order, visiting_order, widen,
};
use crate::feasibility::{DirectionStatus, ForceProblem, SweepSpec, Vectormap};
use crate::sphere::Directions;
use crate::store::codec::{FRAME_VALUES, FrameCoder, Frames, ResultDoc, StoredResult};
use crate::store::{ChunkPlan, ChunkRecord};

/// LP solves per direction of the paper's sweep: the max-force LP and the
/// lower and upper bounds of 31 muscles at 6 alphas, 1 + 2 * 31 * 6.
pub const PAPER_LPS_PER_DIRECTION: u64 = 373;

/// LP solves per chunk of a sweep unless configured: 32,768 directions of the
/// paper's sweep, about a second on 2 cores, so a lost worker costs little
/// while a job's chunks stay few enough that storing and merging them does not
/// outweigh the solving (the paper's 10,000-direction sweep runs whole).
pub const DEFAULT_CHUNK_LPS: u64 = 32_768 * PAPER_LPS_PER_DIRECTION;

/// Monte Carlo iterations per chunk unless configured.
pub const DEFAULT_CHUNK_ITERATIONS: u64 = 1000;
/// Most chunks of one Monte Carlo job (chunks grow to fit): bounds the partial
/// results stored at once (a fibre-velocity chunk keeps its histograms).
pub const MAX_MC_CHUNKS: u64 = 32;

/// Why chunks could not be planned or merged.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChunkError {
    #[error("a chunk must have at least one LP solve")]
    BadSize,
    #[error("chunks do not cover the job's directions: {0}")]
    Gap(String),
    #[error("partial results do not fit together: {0}")]
    Mismatch(String),
    #[error("partial result is corrupt: {0}")]
    Corrupt(String),
    #[error("a chunk must have at least one Monte Carlo iteration")]
    BadIterations,
    #[error("job kind {0} is not split into chunks")]
    NotSplit(&'static str),
}

impl From<ChunkError> for RunError {
    fn from(e: ChunkError) -> Self {
        RunError::Failed(e.to_string())
    }
}

/// How much work a chunk holds: LP solves of a sweep (positive), iterations of
/// a Monte Carlo job (positive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkSize {
    lps: u64,
    iterations: u64,
}

impl ChunkSize {
    pub fn new(lps: u64) -> Result<Self, ChunkError> {
        if lps == 0 {
            return Err(ChunkError::BadSize);
        }
        Ok(ChunkSize {
            lps,
            iterations: DEFAULT_CHUNK_ITERATIONS,
        })
    }

    /// The same with `iterations` Monte Carlo iterations per chunk.
    pub fn with_iterations(self, iterations: u64) -> Result<Self, ChunkError> {
        if iterations == 0 {
            return Err(ChunkError::BadIterations);
        }
        Ok(ChunkSize { iterations, ..self })
    }

    pub fn lps(self) -> u64 {
        self.lps
    }

    /// Directions per chunk of a sweep of `lps_per_direction` LP solves per
    /// direction: as many whole sweep chunks as fit in `lps`, at least one,
    /// floor(lps / (lps_per_direction * SWEEP_CHUNK)) * SWEEP_CHUNK.
    pub fn directions(self, lps_per_direction: u64) -> usize {
        let per_sweep_chunk = lps_per_direction.max(1) * SWEEP_CHUNK as u64;
        (self.lps / per_sweep_chunk).max(1) as usize * SWEEP_CHUNK
    }

    pub fn iterations(self) -> u64 {
        self.iterations
    }
}

impl Default for ChunkSize {
    fn default() -> Self {
        ChunkSize {
            lps: DEFAULT_CHUNK_LPS,
            iterations: DEFAULT_CHUNK_ITERATIONS,
        }
    }
}

/// Cuts iterations 0..n into chunks of `per` (a multiple of `step`) or more,
/// at most [`MAX_MC_CHUNKS`] of them; None when one chunk holds them all.
/// Chunk units are `units(range)`.
pub(super) fn iteration_ranges(
    n: u64,
    per: u64,
    step: u64,
    units: impl Fn(u64, u64) -> u64,
) -> Option<Vec<ChunkPlan>> {
    let step = step.max(1);
    let per = per.max(n.div_ceil(MAX_MC_CHUNKS)).div_ceil(step) * step;
    if n <= per {
        return None;
    }
    Some(
        (0..n)
            .step_by(per as usize)
            .map(|start| {
                let end = (start + per).min(n);
                ChunkPlan {
                    start,
                    end,
                    units: units(start, end),
                }
            })
            .collect(),
    )
}

/// What a sweep job computes: one vectormap per problem on the directions.
pub struct Sweep<'a> {
    pub problems: Vec<&'a ForceProblem>,
    pub specs: Vec<SweepSpec>,
    pub directions: &'a Directions,
    pub solver: SolverChoice,
}

/// A job split into chunks: its sweep, and its result from the merged
/// vectormaps (one per problem, in the caller's direction order).
pub trait Chunked {
    fn sweep(&self) -> Sweep<'_>;
    /// Whether `merged` reads the maps' bound series; if not, they come to it
    /// compressed ([`EncodedBounds`]).
    fn reads_bounds(&self) -> bool;
    fn merged(&self, merged: Vec<Merged>) -> ResultDoc;
}

/// A job split into chunks of a range of its own, `0..extent()` (Monte Carlo
/// iterations, sampler chains): its kind plans the chunks, computes one, and
/// merges all their partial results into the result of the job run whole.
pub trait Split {
    /// The chunks, in order over `0..extent()`; None when the job runs whole.
    /// Their units sum to `Job::total_work` (or the engine's own total).
    fn plan(&self, size: ChunkSize) -> Option<Vec<ChunkPlan>>;
    /// The end of the range the chunks cover.
    fn extent(&self) -> u64;
    /// One chunk's partial result, encoded ([`encode_part`]).
    fn run_chunk(&self, chunk: &ChunkRecord, control: &Control) -> Result<Vec<u8>, RunError>;
    /// The job's result, without provenance, from the parts of all chunks in
    /// order (checked to cover `0..extent()`).
    fn merge(&self, parts: Vec<Part>) -> Result<ResultDoc, RunError>;
}

fn sweep_of(spec: &JobSpec) -> Option<Sweep<'_>> {
    spec.chunked().map(Chunked::sweep)
}

impl Sweep<'_> {
    /// LP solves per direction, over all problems: the max-force LP and two
    /// per muscle and alpha, sum of 1 + 2 * alphas * muscles (an estimate:
    /// bounds implied at the optimum are not solved).
    pub fn lps_per_direction(&self) -> u64 {
        self.specs
            .iter()
            .map(|s| 1 + 2 * (s.alphas.len() * s.muscles.len()) as u64)
            .sum()
    }
}

/// The chunks of a job, in direction order; None when it runs whole (not a
/// sweep, or no more directions than one chunk). A sweep's chunks hold about
/// `size.lps()` LP solves each ([`ChunkSize::directions`]), so a light sweep
/// is cut into fewer, longer chunks than a heavy one. Units are the job's
/// progress units (directions times models), so they sum to `Job::total_work`.
pub fn plan(spec: &JobSpec, size: ChunkSize) -> Option<Vec<ChunkPlan>> {
    if let Some(split) = spec.split() {
        return split.plan(size);
    }
    let sweep = sweep_of(spec)?;
    let n = sweep.directions.len();
    let per = size.directions(sweep.lps_per_direction());
    if n <= per {
        return None;
    }
    let models = sweep.problems.len() as u64;
    Some(
        (0..n)
            .step_by(per)
            .map(|start| {
                let end = (start + per).min(n);
                ChunkPlan {
                    start: start as u64,
                    end: end as u64,
                    units: (end - start) as u64 * models,
                }
            })
            .collect(),
    )
}

/// The directions of a chunk, checked against the job.
fn chunk_directions(sweep: &Sweep, start: u64, end: u64) -> Result<Directions, ChunkError> {
    let (s, e) = (start as usize, end as usize);
    if s >= e || e > sweep.directions.len() || !s.is_multiple_of(SWEEP_CHUNK) {
        return Err(ChunkError::Gap(format!(
            "chunk {s}..{e} of {} directions",
            sweep.directions.len()
        )));
    }
    // Positions s..e of the whole job's visiting order, so the chunk repeats the
    // whole sweep's solves (see `visiting_order`).
    Ok(Directions(
        visiting_order(sweep.directions).1.0[s..e].to_vec(),
    ))
}

/// Computes one chunk and encodes its partial result (per model `i`: arrays
/// `i/max_force`, `i/min_force`, `i/status`, `i/alpha_status`, `i/activation`,
/// `i/lower`, `i/upper` in
/// `Vectormap` layout; meta `lp_count`, `implied_bounds`, `fallbacks`, `compute_s`).
pub fn run_chunk(
    spec: &JobSpec,
    chunk: &ChunkRecord,
    control: &Control,
) -> Result<Vec<u8>, RunError> {
    if let Some(split) = spec.split() {
        return split.run_chunk(chunk, control);
    }
    let t0 = Instant::now();
    let sweep = sweep_of(spec).ok_or(ChunkError::NotSplit(spec.kind()))?;
    let dirs = chunk_directions(&sweep, chunk.start, chunk.end)?;
    control.set_total((dirs.len() * sweep.problems.len()) as u64);
    let choice = sweep.solver;
    let mut doc = ResultDoc::new(json!({}));
    let (mut lps, mut implied, mut fallbacks) = (vec![], vec![], vec![]);
    for (i, (p, s)) in sweep.problems.iter().zip(&sweep.specs).enumerate() {
        let identity: Vec<usize> = (0..dirs.len()).collect();
        let vm = vectormap_in_order(p, &dirs, &identity, s, &|| make_solver(choice), control)?;
        let (n, cols) = vm.activation_at_max.shape();
        let act: Vec<f64> = (0..n)
            .flat_map(|k| (0..cols).map(move |j| (k, j)))
            .map(|(k, j)| vm.activation_at_max[(k, j)])
            .collect();
        let part = |array| Field::Part { model: i, array };
        doc.push(part(PartArray::MaxForce), vec![n], vm.max_force.clone());
        doc.push(part(PartArray::MinForce), vec![n], vm.min_force.clone());
        doc.push(part(PartArray::Status), vec![n], status_codes(&vm.status));
        let alpha_codes = status_codes(&vm.alpha_status);
        let n_codes = alpha_codes.len();
        doc.push(part(PartArray::AlphaStatus), vec![n_codes], alpha_codes);
        doc.push(part(PartArray::Activation), vec![n, cols], act);
        for (bound, data) in [(Bound::Lower, vm.lower), (Bound::Upper, vm.upper)] {
            doc.push(part(PartArray::Bound(bound)), vec![data.len()], data);
        }
        lps.push(vm.lp_count);
        implied.push(vm.implied_bounds);
        fallbacks.push(vm.fallbacks);
    }
    doc.meta = json!({
        "lp_count": lps,
        "implied_bounds": implied,
        "fallbacks": fallbacks,
        "compute_s": t0.elapsed().as_secs_f64(),
    });
    Ok(doc.encode())
}

/// A chunk's partial result, opened: per model the vectormap of its chunk,
/// whose bound series are decoded only when a series is shorter than a frame
/// (else `lower` and `upper` are empty and the merge decodes them a series at
/// a time from `stored`, see [`PartBounds`]), and its compute time.
struct OpenedPart {
    heads: Vec<Vectormap>,
    stored: StoredResult,
    compute_s: f64,
}

/// Opens a chunk's partial result and decodes it (its bound series only if
/// shorter than a frame), checking that every array has its length.
fn open_part(sweep: &Sweep, chunk: &ChunkRecord, bytes: Vec<u8>) -> Result<OpenedPart, ChunkError> {
    let corrupt = |e: crate::store::codec::CodecError| ChunkError::Corrupt(e.to_string());
    let dirs = chunk_directions(sweep, chunk.start, chunk.end)?;
    let n = dirs.len();
    let part = StoredResult::open(bytes).map_err(corrupt)?;
    let count = |key: &str, i: usize| part.meta[key][i].as_u64();
    let mut heads = vec![];
    for (i, (p, s)) in sweep.problems.iter().zip(&sweep.specs).enumerate() {
        let field = |array| Field::Part { model: i, array };
        let array = |array| part.array(&field(array)).map_err(corrupt);
        let max_force = array(PartArray::MaxForce)?;
        let (codes, act) = (array(PartArray::Status)?, array(PartArray::Activation)?);
        let min_force = array(PartArray::MinForce)?;
        let alpha_codes = array(PartArray::AlphaStatus)?;
        let cols = p.n_muscles();
        let bounds = s.alphas.len() * s.muscles.len() * n;
        let bound_len = |b| part.len(&field(PartArray::Bound(b)));
        // A series shorter than a frame shares its frames with others: each
        // would be decoded again for every series it holds.
        let (lower, upper) = if n < FRAME_VALUES {
            let lower = array(PartArray::Bound(Bound::Lower))?;
            (lower, array(PartArray::Bound(Bound::Upper))?)
        } else {
            (vec![], vec![])
        };
        if max_force.len() != n
            || min_force.len() != n
            || alpha_codes.len() != s.alphas.len() * n
            || codes.len() != n
            || act.len() != n * cols
            || bound_len(Bound::Lower) != Some(bounds)
            || bound_len(Bound::Upper) != Some(bounds)
        {
            return Err(ChunkError::Corrupt(format!(
                "chunk {} has arrays of the wrong length",
                chunk.index
            )));
        }
        let statuses = |codes: &[f64]| {
            codes
                .iter()
                .map(|&c| DirectionStatus::from_code(c))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| ChunkError::Corrupt("unknown direction status".into()))
        };
        let (status, alpha_status) = (statuses(&codes)?, statuses(&alpha_codes)?);
        heads.push(Vectormap {
            directions: dirs.clone(),
            max_force,
            min_force,
            activation_at_max: DMatrix::from_row_slice(n, cols, &act),
            status,
            alphas: s.alphas.clone(),
            alpha_status,
            muscles: s.muscles.iter().map(|&j| p.muscles[j].clone()).collect(),
            lower,
            upper,
            lp_count: count("lp_count", i).ok_or_else(|| ChunkError::Corrupt("lp_count".into()))?,
            // Absent in chunks stored before bounds were implied: none were.
            implied_bounds: count("implied_bounds", i).unwrap_or(0),
            fallbacks: count("fallbacks", i)
                .ok_or_else(|| ChunkError::Corrupt("fallbacks".into()))?,
        });
    }
    let compute_s = part.meta["compute_s"].as_f64().unwrap_or(0.0);
    Ok(OpenedPart {
        heads,
        stored: part,
        compute_s,
    })
}

/// Model `model`'s bound series, one per part: those of its `heads` where
/// decoded, else from the stored `parts`, one series (the frames that hold it)
/// at a time, so the merge does not hold the parts' bounds whole (~320 MB at
/// 100,000 directions of the paper's sweep).
struct PartBounds<'a> {
    heads: &'a [Vectormap],
    parts: &'a [StoredResult],
    model: usize,
}

impl PartBounds<'_> {
    /// Part `p`'s series of muscle `mi` (the upper bounds or the lower), all
    /// alphas: [alphas x m] values for the part's m directions in its order.
    /// They are decoded into `buf` unless the part's head holds them.
    fn block<'a>(
        &'a self,
        p: usize,
        upper: bool,
        mi: usize,
        buf: &'a mut Vec<f64>,
    ) -> Result<&'a [f64], ChunkError> {
        let head = &self.heads[p];
        let len = head.n_dirs() * head.alphas.len();
        let range = mi * len..(mi + 1) * len;
        if head.lower.len() == len * head.muscles.len() {
            let v = if upper { &head.upper } else { &head.lower };
            return Ok(&v[range]);
        }
        let bound = if upper { Bound::Upper } else { Bound::Lower };
        let field = Field::Part {
            model: self.model,
            array: PartArray::Bound(bound),
        };
        self.parts[p]
            .range_into(&field, range, buf)
            .map_err(|e| ChunkError::Corrupt(e.to_string()))
    }

    /// Muscle `mi`'s series of all parts (its upper bounds or its lower),
    /// gathered into `out`, [alphas x n] in the caller's order: the value at
    /// position i of part p goes to direction `spans[p][i]`.
    fn gather(
        &self,
        spans: &[&[usize]],
        upper: bool,
        mi: usize,
        out: &mut [f64],
        buf: &mut Vec<f64>,
    ) -> Result<(), ChunkError> {
        let n: usize = spans.iter().map(|to| to.len()).sum();
        for (p, to) in spans.iter().enumerate() {
            if to.is_empty() {
                continue;
            }
            let block = self.block(p, upper, mi, buf)?;
            for (series, out) in block.chunks_exact(to.len()).zip(out.chunks_exact_mut(n)) {
                for (&k, &x) in to.iter().zip(series) {
                    out[k] = x;
                }
            }
        }
        Ok(())
    }
}

/// Joins vectormaps of consecutive ranges of a sweep's visiting `order`
/// (same alphas and muscles) into the vectormap of their union, in the
/// caller's order: the value at visiting position i goes to direction
/// `order[i]`. One pass over the values, written in place (the bound series
/// and activation columns in parallel). Pure: the merged map equals the map
/// computed over the union at once when every part starts at a multiple of
/// `SWEEP_CHUNK`.
pub fn merge_vectormaps(parts: &[Vectormap], order: &[usize]) -> Result<Vectormap, ChunkError> {
    let bounds = PartBounds {
        heads: parts,
        parts: &[],
        model: 0,
    };
    Ok(merge_parts(parts, &bounds, order, false)?.map)
}

/// A merged vectormap, its bound series either in the map or compressed.
pub struct Merged {
    /// With `encoded`, its `lower` and `upper` are empty.
    pub map: Vectormap,
    pub encoded: Option<EncodedBounds>,
}

/// A merged vectormap's bound series compressed as the merge gathers them
/// from the parts, a muscle at a time: the merge then skips writing the
/// whole map's (~300 MB at 100,000 directions of the paper's sweep) for
/// encoding to read again.
pub struct EncodedBounds {
    /// Per muscle, its lower and upper bounds, [alphas x n] each (the rows
    /// `Vectormap::lower` and `upper` would hold).
    pub arrays: Vec<[Frames; 2]>,
    /// `Vectormap::width_at_max` of the merged map.
    pub width_at_max: Vec<f64>,
}

/// `merge_vectormaps` of `parts` whose bound series come from `bounds`; with
/// `encode`, those series are compressed ([`EncodedBounds`]) rather than kept.
fn merge_parts(
    parts: &[Vectormap],
    bounds: &PartBounds<'_>,
    order: &[usize],
    encode: bool,
) -> Result<Merged, ChunkError> {
    use rayon::prelude::*;
    let first = parts
        .first()
        .ok_or_else(|| ChunkError::Gap("no parts".into()))?;
    let cols = first.activation_at_max.ncols();
    if let Some(bad) = parts.iter().find(|p| {
        p.alphas != first.alphas
            || p.muscles != first.muscles
            || p.activation_at_max.ncols() != cols
    }) {
        return Err(ChunkError::Mismatch(format!(
            "alphas {:?} / muscles {:?} vs {:?} / {:?}",
            bad.alphas, bad.muscles, first.alphas, first.muscles
        )));
    }
    let n: usize = parts.iter().map(Vectormap::n_dirs).sum();
    if !crate::feasibility::vectormap::is_permutation(order, n) {
        return Err(ChunkError::Mismatch(format!(
            "{n} directions in the parts, {} in the order (a permutation of them)",
            order.len()
        )));
    }
    let (n_a, n_m) = (first.alphas.len(), first.muscles.len());
    // Each part with the slice of `order` its positions map through.
    let mut spans = Vec::with_capacity(parts.len());
    let mut off = 0;
    for p in parts {
        spans.push((p, &order[off..off + p.n_dirs()]));
        off += p.n_dirs();
    }
    let to: Vec<&[usize]> = spans.iter().map(|(_, to)| *to).collect();
    // Row `row` of n values of every part (`series(p, row)`) scattered to the caller's positions.
    let scatter = |out: &mut [f64], series: &dyn Fn(&Vectormap) -> &[f64]| {
        for (p, to) in &spans {
            for (&k, &x) in to.iter().zip(series(p)) {
                out[k] = x;
            }
        }
    };
    // Every value is written below (`order` is a permutation of 0..n and the
    // parts cover it), so the large arrays start as zeroed pages rather than
    // being filled first (~300 MB at 100,000 directions).
    let series = if encode { 0 } else { n_m * n_a * n };
    let mut vm = Vectormap {
        directions: Directions(vec![nalgebra::Vector3::zeros(); n]),
        max_force: vec![f64::NAN; n],
        min_force: vec![f64::NAN; n],
        activation_at_max: DMatrix::from_vec(n, cols, vec![0.0; n * cols]),
        status: vec![DirectionStatus::Failed; n],
        alphas: first.alphas.clone(),
        alpha_status: vec![DirectionStatus::Failed; n_a * n],
        muscles: first.muscles.clone(),
        lower: vec![0.0; series],
        upper: vec![0.0; series],
        lp_count: parts.iter().map(|p| p.lp_count).sum(),
        implied_bounds: parts.iter().map(|p| p.implied_bounds).sum(),
        fallbacks: parts.iter().map(|p| p.fallbacks).sum(),
    };
    for (p, to) in &spans {
        for (pos, &k) in to.iter().enumerate() {
            vm.directions.0[k] = p.directions.0[pos];
            vm.status[k] = p.status[pos];
        }
        let m = p.n_dirs();
        for ai in 0..n_a {
            let (src, dst) = (&p.alpha_status[ai * m..], &mut vm.alpha_status[ai * n..]);
            for (&k, &st) in to.iter().zip(src) {
                dst[k] = st;
            }
        }
    }
    scatter(&mut vm.max_force, &|p| &p.max_force);
    scatter(&mut vm.min_force, &|p| &p.min_force);
    if n > 0 {
        // Column-major: column j of every part is contiguous.
        let act = vm.activation_at_max.as_mut_slice();
        act.par_chunks_mut(n).enumerate().for_each(|(j, out)| {
            scatter(out, &|p| {
                let m = p.n_dirs();
                &p.activation_at_max.as_slice()[j * m..(j + 1) * m]
            })
        });
        if !encode {
            // [(mi * n_a + ai) * n + k]: one muscle's series per block of n_a rows.
            let blocks = vm
                .lower
                .par_chunks_mut(n_a * n)
                .zip(vm.upper.par_chunks_mut(n_a * n));
            blocks
                .enumerate()
                .try_for_each_init(Vec::new, |buf, (mi, (lower, upper))| {
                    bounds.gather(&to, false, mi, lower, buf)?;
                    bounds.gather(&to, true, mi, upper, buf)
                })?;
        }
    }
    let encoded = encode
        .then(|| encode_bounds(bounds, &to, n_m, &vm.alphas))
        .transpose()?;
    Ok(Merged { map: vm, encoded })
}

/// The bound series of `n_m` muscles gathered from the parts
/// ([`PartBounds::gather`]) and compressed, in parallel over the muscles;
/// each thread holds one muscle's [alphas x n] lower and upper bounds, and
/// each muscle's alpha = 1 ranges are kept to fold `width_at_max` in muscle
/// order.
fn encode_bounds(
    bounds: &PartBounds<'_>,
    to: &[&[usize]],
    n_m: usize,
    alphas: &[f64],
) -> Result<EncodedBounds, ChunkError> {
    use rayon::prelude::*;
    let n: usize = to.iter().map(|t| t.len()).sum();
    let len = alphas.len() * n;
    let one = alpha_one(alphas).map(|ai| ai * n..(ai + 1) * n);
    let per_muscle = (0..n_m)
        .into_par_iter()
        .map_init(
            || {
                (
                    FrameCoder::new(),
                    vec![0.0; len],
                    vec![0.0; len],
                    Vec::new(),
                )
            },
            |(coder, lower, upper, buf), mi| {
                bounds.gather(to, false, mi, lower, buf)?;
                bounds.gather(to, true, mi, upper, buf)?;
                let at_max = one
                    .clone()
                    .map(|r| spread(&lower[r.clone()], &upper[r]).collect::<Vec<_>>());
                Ok(([coder.frames(lower), coder.frames(upper)], at_max))
            },
        )
        .collect::<Result<Vec<_>, ChunkError>>()?;
    let mut width_at_max = vec![if one.is_some() { 0.0 } else { f64::NAN }; n];
    let mut arrays = Vec::with_capacity(n_m);
    for (frames, at_max) in per_muscle {
        if let Some(ranges) = at_max {
            widen(&mut width_at_max, ranges);
        }
        arrays.push(frames);
    }
    Ok(EncodedBounds {
        arrays,
        width_at_max,
    })
}

/// The chunks with their partial results, checked to cover `0..n` in order
/// without gaps (each starts where the previous ended, all have a result).
fn in_order(
    chunks: Vec<(ChunkRecord, Option<Vec<u8>>)>,
    n: u64,
) -> Result<Vec<(ChunkRecord, Vec<u8>)>, ChunkError> {
    let mut next = 0;
    let mut out = Vec::with_capacity(chunks.len());
    for (chunk, bytes) in chunks {
        let bytes =
            bytes.ok_or_else(|| ChunkError::Gap(format!("chunk {} has no result", chunk.index)))?;
        if chunk.start != next {
            return Err(ChunkError::Gap(format!(
                "chunk {} starts at {}, not {next}",
                chunk.index, chunk.start
            )));
        }
        next = chunk.end;
        out.push((chunk, bytes));
    }
    if next != n {
        return Err(ChunkError::Gap(format!("chunks end at {next} of {n}")));
    }
    Ok(out)
}

/// A chunk's opened partial result (of a Monte Carlo or sampler job).
pub struct Part {
    pub chunk: ChunkRecord,
    pub stored: StoredResult,
    /// Seconds the chunk computed.
    pub compute_s: f64,
}

impl Part {
    /// The array `name`; a missing or corrupt one is an error naming the chunk.
    pub fn array(&self, field: &Field) -> Result<Vec<f64>, ChunkError> {
        self.stored
            .array(field)
            .map_err(|e| self.corrupt(e.to_string()))
    }

    pub fn corrupt(&self, what: String) -> ChunkError {
        ChunkError::Corrupt(format!("chunk {}: {what}", self.chunk.index))
    }
}

/// The chunks covering `0..n` ([`in_order`]), opened.
fn open_parts(
    chunks: Vec<(ChunkRecord, Option<Vec<u8>>)>,
    n: u64,
) -> Result<Vec<Part>, ChunkError> {
    in_order(chunks, n)?
        .into_iter()
        .map(|(chunk, bytes)| {
            let stored = StoredResult::open(bytes)
                .map_err(|e| ChunkError::Corrupt(format!("chunk {}: {e}", chunk.index)))?;
            let compute_s = stored.meta["compute_s"].as_f64().unwrap_or(0.0);
            Ok(Part {
                chunk,
                stored,
                compute_s,
            })
        })
        .collect()
}

/// Encodes a chunk's partial result with its compute time since `t0`.
pub fn encode_part(mut doc: ResultDoc, t0: Instant) -> Vec<u8> {
    doc.meta = json!({"compute_s": t0.elapsed().as_secs_f64()});
    doc.encode()
}

/// The job's result from all its chunks' partial results (in chunk order), as
/// `run` would have produced it whole; `compute_s` is the chunks' total.
pub fn merge(
    spec: &JobSpec,
    id: &str,
    params: &Value,
    chunks: Vec<(ChunkRecord, Option<Vec<u8>>)>,
) -> Result<ResultDoc, RunError> {
    if let Some(split) = spec.split() {
        let parts = open_parts(chunks, split.extent())?;
        let compute_s = parts.iter().map(|p| p.compute_s).sum();
        let mut doc = split.merge(parts)?;
        with_provenance(&mut doc, spec, id, params, compute_s);
        return Ok(doc);
    }
    let chunked = spec.chunked().ok_or(ChunkError::NotSplit(spec.kind()))?;
    let sweep = chunked.sweep();
    // Opened in parallel (each part is its own frames).
    let opened = {
        use rayon::prelude::*;
        in_order(chunks, sweep.directions.len() as u64)?
            .into_par_iter()
            .map(|(chunk, bytes)| open_part(&sweep, &chunk, bytes))
            .collect::<Result<Vec<_>, _>>()?
    };
    let mut per_model: Vec<Vec<Vectormap>> = vec![vec![]; sweep.problems.len()];
    let (mut stored, mut compute_s) = (vec![], 0.0);
    for o in opened {
        compute_s += o.compute_s;
        stored.push(o.stored);
        for (all, vm) in per_model.iter_mut().zip(o.heads) {
            all.push(vm);
        }
    }
    // The parts follow the visiting order; the result follows the caller's.
    let order = &visiting_order(sweep.directions).0;
    let merged = per_model
        .iter()
        .enumerate()
        .map(|(model, heads)| {
            let bounds = PartBounds {
                heads,
                parts: &stored,
                model,
            };
            merge_parts(heads, &bounds, order, !chunked.reads_bounds())
        })
        .collect::<Result<Vec<_>, _>>()?;
    drop((per_model, stored));
    let mut doc = chunked.merged(merged);
    with_provenance(&mut doc, spec, id, params, compute_s);
    Ok(doc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feasibility::ActivationLimits;
    use crate::jobs::run::run;
    use crate::jobs::spec::{MemoryInputs, Prepared, prepare};
    use crate::lp::clarabel::Clarabel;
    use crate::model::{LimbModel, content_id};

    fn demo_json() -> Value {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/demo-leg.json");
        serde_json::from_slice(&std::fs::read(path).expect("demo model")).expect("json")
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// Field by field, comparing floats by their bits (NaN included).
    fn assert_same(a: &Vectormap, b: &Vectormap) {
        assert_eq!(a.directions, b.directions);
        assert_eq!(bits(&a.max_force), bits(&b.max_force));
        assert_eq!(bits(&a.min_force), bits(&b.min_force));
        assert_eq!(a.alpha_status, b.alpha_status);
        assert_eq!(
            bits(a.activation_at_max.as_slice()),
            bits(b.activation_at_max.as_slice())
        );
        assert_eq!(a.status, b.status);
        assert_eq!((&a.alphas, &a.muscles), (&b.alphas, &b.muscles));
        assert_eq!(bits(&a.lower), bits(&b.lower));
        assert_eq!(bits(&a.upper), bits(&b.upper));
        assert_eq!(
            (a.lp_count, a.implied_bounds, a.fallbacks),
            (b.lp_count, b.implied_bounds, b.fallbacks)
        );
    }

    #[test]
    fn merge_of_chunked_vectormaps_equals_the_unchunked_vectormap() {
        let model = LimbModel::from_json_bytes(&serde_json::to_vec(&demo_json()).unwrap()).unwrap();
        let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
        let spec = SweepSpec {
            alphas: vec![0.5, 1.0],
            muscles: vec![0, 3, 5],
        };
        let dirs = Directions::fibonacci(3 * SWEEP_CHUNK + 40);
        let make = || -> Box<dyn crate::lp::LpSolver> { Box::new(Clarabel::new()) };
        let whole =
            crate::feasibility::vectormap(&p, &dirs, &spec, &make, &Control::new()).unwrap();
        // Uneven parts of whole sweep chunks of the visiting order: 2 + 1 + the remainder.
        let shared = visiting_order(&dirs);
        let (order, visited) = (&shared.0, &shared.1);
        let cuts = [0, 2 * SWEEP_CHUNK, 3 * SWEEP_CHUNK, dirs.len()];
        let parts: Vec<Vectormap> = cuts
            .windows(2)
            .map(|w| {
                let sub = Directions(visited.0[w[0]..w[1]].to_vec());
                let identity: Vec<usize> = (0..sub.len()).collect();
                vectormap_in_order(&p, &sub, &identity, &spec, &make, &Control::new()).unwrap()
            })
            .collect();
        assert_same(&merge_vectormaps(&parts, order).unwrap(), &whole);
        // Compressed as gathered, with an empty part among them: the frames
        // hold the whole map's rows, and its width at maximal force.
        let empty = Directions(vec![]);
        let none = vectormap_in_order(&p, &empty, &[], &spec, &make, &Control::new()).unwrap();
        let with_empty = [&parts[..1], &[none], &parts[1..]].concat();
        let bounds = PartBounds {
            heads: &with_empty,
            parts: &[],
            model: 0,
        };
        let merged = merge_parts(&with_empty, &bounds, order, true).unwrap();
        let encoded = merged.encoded.expect("encoded");
        assert!(merged.map.lower.is_empty() && merged.map.upper.is_empty());
        assert_eq!(bits(&encoded.width_at_max), bits(&whole.width_at_max()));
        let row = spec.alphas.len() * dirs.len();
        for (mi, [lower, upper]) in encoded.arrays.iter().enumerate() {
            let mut doc = ResultDoc::new(json!({}));
            doc.push_frames(Field::LatDeg, vec![row], lower.clone());
            doc.push_frames(Field::LonDeg, vec![row], upper.clone());
            let rows = mi * row..(mi + 1) * row;
            assert_eq!(
                bits(&doc.arrays[0].values()),
                bits(&whole.lower[rows.clone()])
            );
            assert_eq!(bits(&doc.arrays[1].values()), bits(&whole.upper[rows]));
        }
        assert!(matches!(
            merge_vectormaps(&[], order),
            Err(ChunkError::Gap(_))
        ));
        assert!(matches!(
            merge_vectormaps(&parts, &order[1..]),
            Err(ChunkError::Mismatch(_))
        ));
    }

    /// Chunks hold whole sweep chunks, as many as the LP budget fits.
    #[test]
    fn chunk_sizes_are_whole_sweep_chunks_by_work() {
        assert!(ChunkSize::new(0).is_err());
        let paper = PAPER_LPS_PER_DIRECTION;
        let size = ChunkSize::new(3 * 256 * paper + 1).unwrap();
        assert_eq!(SWEEP_CHUNK, 256);
        // The paper's sweep: 3 sweep chunks; a one-muscle, one-alpha sweep
        // (3 LPs a direction): floor(3 * 373 / 3) = 373 of them.
        assert_eq!(size.directions(paper), 3 * 256);
        assert_eq!(size.directions(3), 373 * 256);
        // Heavier than the budget: still one sweep chunk.
        assert_eq!(size.directions(4 * 256 * paper), 256);
        assert_eq!(ChunkSize::default().directions(paper), 32_768);
    }

    /// The demo model and a stronger copy, as stored inputs, and their ids.
    fn demo_inputs() -> (MemoryInputs, Vec<String>) {
        let demo = demo_json();
        let mut other = demo.clone();
        other["name"] = json!("demo-leg-stronger");
        other["muscles"][0]["max_isometric_force"] =
            json!(other["muscles"][0]["max_isometric_force"].as_f64().unwrap() * 1.5);
        let mut inputs = MemoryInputs::default();
        let mut ids = vec![];
        for m in [&demo, &other] {
            let canonical = LimbModel::from_json_bytes(&serde_json::to_vec(m).unwrap())
                .unwrap()
                .to_canonical_json();
            let id = content_id("m_", &canonical);
            inputs
                .0
                .insert(id.clone(), serde_json::to_vec(&canonical).unwrap());
            ids.push(id);
        }
        (inputs, ids)
    }

    /// The partial results of `planned`'s chunks, each computed and encoded.
    fn run_chunks(
        prepared: &Prepared,
        planned: &[ChunkPlan],
    ) -> Vec<(ChunkRecord, Option<Vec<u8>>)> {
        planned
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let chunk = ChunkRecord {
                    job_id: prepared.id.clone(),
                    index: i as u32,
                    start: c.start,
                    end: c.end,
                };
                let bytes = run_chunk(&prepared.spec, &chunk, &Control::new()).unwrap();
                (chunk, Some(bytes))
            })
            .collect()
    }

    /// Every array of `merged` equals `whole`'s, bit for bit, and so do they
    /// stored and opened again.
    fn assert_same_doc(merged: &ResultDoc, whole: &ResultDoc) {
        assert_eq!(merged.arrays.len(), whole.arrays.len());
        let stored = [merged, whole].map(|d| StoredResult::open(d.encode()).unwrap());
        for (a, b) in merged.arrays.iter().zip(&whole.arrays) {
            assert_eq!((&a.field, &a.shape), (&b.field, &b.shape));
            assert_eq!(bits(&a.values()), bits(&b.values()), "{}", a.field);
            let [from_merged, from_whole] = stored.each_ref().map(|s| s.array(&a.field).unwrap());
            assert_eq!(bits(&from_merged), bits(&from_whole), "{} stored", a.field);
        }
        assert_eq!(merged.meta["lp_count"], whole.meta["lp_count"]);
        assert_eq!(merged.meta["implied_bounds"], whole.meta["implied_bounds"]);
    }

    /// Parts whose series span several frames, starting mid-frame (8,448
    /// directions: 1 + 1/32 frames), with a short last part: the merge decodes
    /// the long parts' bounds a series at a time and the short one's whole,
    /// and stores the numbers of the job run whole.
    #[tokio::test]
    async fn merges_of_parts_longer_than_a_frame_store_the_numbers_of_whole_runs() {
        let (inputs, ids) = demo_inputs();
        let part = 33 * SWEEP_CHUNK;
        assert!(part > FRAME_VALUES && !part.is_multiple_of(FRAME_VALUES));
        let n = 2 * part + 700;
        let request = json!({"kind": "vectormap", "model": ids[0], "directions": {"fibonacci": n},
                             "alphas": [0.6, 1.0], "muscles": ["flexor", "knee_extensor", "dorsiflexor"]});
        let prepared = prepare(&request, &inputs).await.unwrap();
        let whole = run(
            &prepared.spec,
            &prepared.id,
            &prepared.params,
            &Control::new(),
        )
        .unwrap();
        let w = prepared.spec.chunked().unwrap().sweep().lps_per_direction();
        let planned = plan(
            &prepared.spec,
            ChunkSize::new(33 * w * SWEEP_CHUNK as u64).unwrap(),
        )
        .unwrap();
        let lens: Vec<u64> = planned.iter().map(|c| c.end - c.start).collect();
        assert_eq!(lens, [part as u64, part as u64, 700]);
        let parts = run_chunks(&prepared, &planned);
        let merged = merge(&prepared.spec, &prepared.id, &prepared.params, parts).unwrap();
        assert_same_doc(&merged, &whole);
    }

    /// Planned, computed chunk by chunk, encoded, decoded and merged: the stored
    /// result's arrays equal those of the job run whole, for both sweep kinds.
    #[tokio::test]
    async fn split_jobs_store_the_numbers_of_whole_runs() {
        let (inputs, ids) = demo_inputs();
        let n = 2 * SWEEP_CHUNK + 7;
        for request in [
            json!({"kind": "vectormap", "model": ids[0], "directions": {"fibonacci": n}, "alphas": [0.7, 1.0]}),
            json!({"kind": "vectormap_stats", "models": ids, "directions": {"fibonacci": n}, "alphas": [1.0]}),
        ] {
            let prepared = prepare(&request, &inputs).await.unwrap();
            let whole = run(
                &prepared.spec,
                &prepared.id,
                &prepared.params,
                &Control::new(),
            )
            .unwrap();
            // One sweep chunk of the heavier request's work (2 models x (1 + 2 x 8
            // muscles)) per chunk: 3 chunks of 256, 256 and 7 directions for both.
            let size = ChunkSize::new(34 * SWEEP_CHUNK as u64).unwrap();
            let planned = plan(&prepared.spec, size).unwrap();
            assert_eq!(planned.len(), 3);
            // Two sweep chunks of its own work: 2 chunks.
            let w = prepared.spec.chunked().unwrap().sweep().lps_per_direction();
            let size = ChunkSize::new(2 * w * SWEEP_CHUNK as u64).unwrap();
            assert_eq!(plan(&prepared.spec, size).unwrap().len(), 2);
            assert_eq!(
                planned.iter().map(|c| c.units).sum::<u64>(),
                prepared.spec.total_work()
            );
            let parts = run_chunks(&prepared, &planned);
            let merged = merge(
                &prepared.spec,
                &prepared.id,
                &prepared.params,
                parts.clone(),
            )
            .unwrap();
            assert_same_doc(&merged, &whole);
            // A missing chunk is an error, not a short result.
            let mut gappy = parts;
            gappy.remove(1);
            assert!(merge(&prepared.spec, &prepared.id, &prepared.params, gappy).is_err());
        }
        assert!(
            plan(
                &prepare(
                    &json!({"kind": "vectormap", "model": ids[0], "directions": {"fibonacci": 10}}),
                    &inputs
                )
                .await
                .unwrap()
                .spec,
                ChunkSize::default()
            )
            .is_none()
        );
    }
}
