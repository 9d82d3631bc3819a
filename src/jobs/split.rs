//! Jobs split into chunks that different workers compute in parallel: a
//! kind splits a job over a range of its own, `0..extent()` (the directions
//! of a sweep, Monte Carlo iterations, sampler chains), plans the chunks,
//! computes one, and merges all their partial results into the result of the
//! job run whole ([`Split`]). `jobs::run` dispatches through the trait; a
//! chunk's partial result is a stored result of its own (`encode_part`).

use std::time::Instant;

use serde_json::json;

use super::error::RunError;
use crate::control::Control;
use crate::feasibility::vectormap::SWEEP_CHUNK;
use crate::result::codec::{ResultDoc, StoredResult};
use crate::result::layout::Field;
use crate::store::{ChunkPlan, ChunkRecord};

/// LP solves per direction of the paper's sweep: the max-force LP and the
/// lower and upper bounds of 31 muscles at 6 alphas, 1 + 2 * 31 * 6.
pub(crate) const PAPER_LPS_PER_DIRECTION: u64 = 373;

/// LP solves per chunk of a sweep unless configured: 32,768 directions of the
/// paper's sweep, about a second on 2 cores, so a lost worker costs little
/// while a job's chunks stay few enough that storing and merging them does not
/// outweigh the solving (the paper's 10,000-direction sweep runs whole).
pub const DEFAULT_CHUNK_LPS: u64 = 32_768 * PAPER_LPS_PER_DIRECTION;

/// Monte Carlo iterations per chunk unless configured.
pub const DEFAULT_CHUNK_ITERATIONS: u64 = 1000;

/// Most chunks of one Monte Carlo job (chunks grow to fit): bounds the partial
/// results stored at once (a fibre-velocity chunk keeps its histograms).
pub(crate) const MAX_MC_CHUNKS: u64 = 32;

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
pub(crate) fn iteration_ranges(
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

/// A job split into chunks of a range of its own, `0..extent()` (a sweep's
/// directions, Monte Carlo iterations, sampler chains): its kind plans the
/// chunks, computes one, and merges all their partial results into the
/// result of the job run whole.
pub trait Split {
    /// The chunks, in order over `0..extent()`; None when the job runs whole.
    /// Their units sum to `Job::total_work` (or the engine's own total).
    fn plan(&self, size: ChunkSize) -> Option<Vec<ChunkPlan>>;
    /// The end of the range the chunks cover.
    fn extent(&self) -> u64;
    /// One chunk's partial result, encoded (`encode_part`).
    fn run_chunk(&self, chunk: &ChunkRecord, control: &Control) -> Result<Vec<u8>, RunError>;
    /// The job's result, without provenance, from the parts of all chunks in
    /// order (checked to cover `0..extent()`).
    fn merge(&self, parts: Vec<Part>) -> Result<ResultDoc, RunError>;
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

/// A chunk's opened partial result.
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

/// The chunks covering `0..n` (in order), opened (in parallel: a
/// sweep's parts are large).
pub(crate) fn open_parts(
    chunks: Vec<(ChunkRecord, Option<Vec<u8>>)>,
    n: u64,
) -> Result<Vec<Part>, ChunkError> {
    use rayon::prelude::*;
    in_order(chunks, n)?
        .into_par_iter()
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
pub(crate) fn encode_part(mut doc: ResultDoc, t0: Instant) -> Vec<u8> {
    doc.meta = json!({"compute_s": t0.elapsed().as_secs_f64()});
    doc.encode()
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
