//! `fiber_velocity` jobs with a Monte Carlo split into chunks of iterations that
//! any worker computes: each chunk is pass 1 of the Monte Carlo over whole blocks
//! ([`block_iterations`]), stored as its exact accumulator; the merge combines
//! them (integer counts, min/max and fixed-point sums: exact in any order) and
//! runs pass 2 and the summaries, so the result is the unsplit run's, bit for bit.

use std::time::Instant;

use serde_json::{Value, json};

use super::{FiberVelocity, failed};
use crate::control::Control;
use crate::jobs::error::RunError;
use crate::jobs::split::{ChunkError, ChunkSize, Part, Split, encode_part, iteration_ranges};
use crate::result::codec::ResultDoc;
use crate::result::layout::{Field, McPart};
use crate::store::{ChunkPlan, ChunkRecord};
use crate::velocity::monte_carlo::{self, Partial, block_iterations};
use crate::velocity::{McConfig, Setup};

fn accumulator(column: &'static str) -> Field {
    Field::McPart(McPart::Accumulator(column))
}

impl FiberVelocity {
    /// The job's checked setup and its Monte Carlo.
    fn setup(&self) -> Result<(Setup, McConfig), RunError> {
        let setup = Setup::new(&self.model, &self.motion, &self.params).map_err(failed)?;
        let cfg = setup
            .monte_carlo
            .clone()
            .ok_or(ChunkError::NotSplit("fiber_velocity without monte_carlo"))?;
        Ok((setup, cfg))
    }
}

impl Split for FiberVelocity {
    /// Chunks of `size.iterations()` iterations (rounded up to whole blocks);
    /// None when it fits one chunk. Units: iterations.
    fn plan(&self, size: ChunkSize) -> Option<Vec<ChunkPlan>> {
        let (setup, cfg) = self.setup().ok()?;
        let step = block_iterations(&setup.kin, &cfg);
        iteration_ranges(cfg.iterations, size.iterations(), step, |a, b| b - a)
    }

    /// Iterations.
    fn extent(&self) -> u64 {
        self.params.monte_carlo.as_ref().map_or(0, |m| m.iterations)
    }

    /// Pass 1 over the chunk's iterations, encoded: the accumulator's columns
    /// ([`Partial::columns`]) and meta `compute_s`.
    fn run_chunk(&self, chunk: &ChunkRecord, control: &Control) -> Result<Vec<u8>, RunError> {
        let t0 = Instant::now();
        let (setup, cfg) = self.setup()?;
        let step = block_iterations(&setup.kin, &cfg);
        if chunk.start >= chunk.end
            || chunk.end > cfg.iterations
            || !chunk.start.is_multiple_of(step)
            || !(chunk.end.is_multiple_of(step) || chunk.end == cfg.iterations)
        {
            return Err(ChunkError::Gap(format!(
                "chunk {}..{} of {} iterations in blocks of {step}",
                chunk.start, chunk.end, cfg.iterations
            ))
            .into());
        }
        control.set_total(chunk.end - chunk.start);
        let part = monte_carlo::partial(&setup.kin, &cfg, chunk.start..chunk.end, control)?;
        let mut doc = ResultDoc::new(json!({}));
        for (name, values) in part.columns() {
            doc.push(accumulator(name), vec![values.len()], values);
        }
        Ok(encode_part(doc, t0))
    }

    /// Combines the chunks' accumulators (in chunk order, one at a time), then
    /// pass 2 and the summaries: the stored result of the job run whole.
    fn merge(&self, parts: Vec<Part>) -> Result<ResultDoc, RunError> {
        let (setup, cfg) = self.setup()?;
        let mut acc: Option<Partial> = None;
        for part in parts {
            let p =
                Partial::from_columns(&setup.kin, &cfg, |name| part.array(&accumulator(name)).ok())
                    .map_err(|e| part.corrupt(e))?;
            acc = Some(match acc {
                None => p,
                Some(a) => a.combine(p),
            });
        }
        let acc = acc.ok_or_else(|| ChunkError::Gap("no chunks".into()))?;
        let stats = monte_carlo::finish(&setup.kin, &cfg, acc, &Control::new())?;
        let result = setup.result(&self.model, &self.motion, &self.params, Some(stats));
        Ok(ResultDoc::whole(
            result
                .to_json(None)
                .map_err(|e| RunError::Failed(e.to_string()))?,
            Value::Null,
        ))
    }
}
