//! `fiber_velocity` jobs with a Monte Carlo split into chunks of iterations that
//! any worker computes: each chunk is pass 1 of the Monte Carlo over whole blocks
//! ([`block_iterations`]), stored as its exact accumulator; the merge combines
//! them (integer counts, min/max and fixed-point sums: exact in any order) and
//! runs pass 2 and the summaries, so the result is the unsplit run's, bit for bit.

use std::time::Instant;

use serde_json::{Value, json};

use super::chunks::{ChunkError, ChunkSize, encode_part, iteration_ranges, open_parts};
use super::run::{RunError, whole, with_provenance};
use super::spec::JobSpec;
use crate::control::Control;
use crate::model::LimbModel;
use crate::model::motion::Motion;
use crate::store::codec::ResultDoc;
use crate::store::{ChunkPlan, ChunkRecord};
use crate::velocity::monte_carlo::{self, Partial, block_iterations};
use crate::velocity::{McConfig, Setup, VelocityError, VelocityParams};

/// The job's inputs, and its checked setup with a Monte Carlo.
struct Split<'a> {
    model: &'a LimbModel,
    motion: &'a Motion,
    params: &'a VelocityParams,
    setup: Setup,
    cfg: McConfig,
}

fn split_of(spec: &JobSpec) -> Result<Split<'_>, RunError> {
    let JobSpec::FiberVelocity {
        model,
        motion,
        params,
    } = spec
    else {
        return Err(ChunkError::NotSplit(super::run::kind_name(spec)).into());
    };
    let setup = Setup::new(model, motion, params).map_err(failed)?;
    let cfg = setup
        .monte_carlo
        .clone()
        .ok_or(ChunkError::NotSplit("fiber_velocity without monte_carlo"))?;
    Ok(Split {
        model,
        motion,
        params,
        setup,
        cfg,
    })
}

fn failed(e: VelocityError) -> RunError {
    match e {
        VelocityError::Cancelled(c) => RunError::Cancelled(c),
        VelocityError::Invalid(i) => RunError::Failed(i.to_string()),
    }
}

/// Chunks of `size.iterations()` iterations (rounded up to whole blocks);
/// None without a Monte Carlo or when it fits one chunk. Units: iterations.
pub fn chunks(spec: &JobSpec, size: ChunkSize) -> Option<Vec<ChunkPlan>> {
    let s = split_of(spec).ok()?;
    let step = block_iterations(&s.setup.kin, &s.cfg);
    iteration_ranges(s.cfg.iterations, size.iterations(), step, |a, b| b - a)
}

/// Pass 1 over the chunk's iterations, encoded: the accumulator's columns
/// ([`Partial::columns`]) and meta `compute_s`.
pub fn run_chunk(
    spec: &JobSpec,
    chunk: &ChunkRecord,
    control: &Control,
) -> Result<Vec<u8>, RunError> {
    let t0 = Instant::now();
    let s = split_of(spec)?;
    let step = block_iterations(&s.setup.kin, &s.cfg);
    if chunk.start >= chunk.end
        || chunk.end > s.cfg.iterations
        || !chunk.start.is_multiple_of(step)
        || !(chunk.end.is_multiple_of(step) || chunk.end == s.cfg.iterations)
    {
        return Err(ChunkError::Gap(format!(
            "chunk {}..{} of {} iterations in blocks of {step}",
            chunk.start, chunk.end, s.cfg.iterations
        ))
        .into());
    }
    control.set_total(chunk.end - chunk.start);
    let part = monte_carlo::partial(&s.setup.kin, &s.cfg, chunk.start..chunk.end, control)?;
    let mut doc = ResultDoc::new(json!({}));
    for (name, values) in part.columns() {
        doc.push(name, vec![values.len()], values);
    }
    Ok(encode_part(doc, t0))
}

/// Combines the chunks' accumulators (in chunk order, one at a time), then pass
/// 2 and the summaries: the stored result of the job run whole.
pub fn merge(
    spec: &JobSpec,
    id: &str,
    params: &Value,
    chunks: Vec<(ChunkRecord, Option<Vec<u8>>)>,
) -> Result<ResultDoc, RunError> {
    let s = split_of(spec)?;
    let parts = open_parts(chunks, s.cfg.iterations)?;
    let compute_s = parts.iter().map(|p| p.compute_s).sum();
    let mut acc: Option<Partial> = None;
    for part in parts {
        let p = Partial::from_columns(&s.setup.kin, &s.cfg, |name| part.array(name).ok())
            .map_err(|e| part.corrupt(e))?;
        acc = Some(match acc {
            None => p,
            Some(a) => a.combine(p),
        });
    }
    let acc = acc.ok_or_else(|| ChunkError::Gap("no chunks".into()))?;
    let stats = monte_carlo::finish(&s.setup.kin, &s.cfg, acc, &Control::new())?;
    let result = s.setup.result(s.model, s.motion, s.params, Some(stats));
    let mut doc = whole(
        result
            .to_json(None)
            .map_err(|e| RunError::Failed(e.to_string()))?,
        Value::Null,
    );
    with_provenance(&mut doc, spec, id, params, compute_s);
    Ok(doc)
}
