//! `force_monte_carlo` jobs split into chunks of iterations that any worker
//! computes. Iteration i has its own random stream (seed, i) and solver, so a
//! chunk's rows c_i(d) are those of the whole run; the chunk starting at
//! iteration 0 also solves the nominal model. The merge puts the rows back in
//! iteration order and takes the statistics as the whole run does, so the result
//! is the unsplit run's, bit for bit.

use std::time::Instant;

use serde_json::json;

use super::ForceMonteCarlo;
use crate::control::Control;
use crate::feasibility::MonteCarloSpec;
use crate::feasibility::montecarlo::{
    MonteCarloError, check_size, iteration_forces, nominal_forces, summarise,
};
use crate::jobs::error::RunError;
use crate::jobs::split::{ChunkError, ChunkSize, Part, Split, encode_part, iteration_ranges};
use crate::lp::choice::{SolverChoice, make_solver};
use crate::result::codec::ResultDoc;
use crate::result::layout::{Field, McPart};
use crate::store::{ChunkPlan, ChunkRecord};

fn failed(e: MonteCarloError) -> RunError {
    match e {
        MonteCarloError::Cancelled(c) => RunError::Cancelled(c),
        e => RunError::Failed(e.to_string()),
    }
}

impl Split for ForceMonteCarlo {
    /// Chunks of `size.iterations()` iterations; None when one chunk holds them
    /// all. Units: LPs, (end - start) x directions, plus the directions for the
    /// nominal run in the first chunk (so they sum to the job's total work).
    fn plan(&self, size: ChunkSize) -> Option<Vec<ChunkPlan>> {
        let p = &self.params;
        let d = p.directions.len() as u64;
        let units = |a: u64, b: u64| (b - a) * d + if a == 0 { d } else { 0 };
        iteration_ranges(p.spec.iterations as u64, size.iterations(), 1, units)
    }

    /// Iterations.
    fn extent(&self) -> u64 {
        self.params.spec.iterations as u64
    }

    /// The chunk's rows c_i(d) (array `forces`, iterations x directions, NaN where
    /// an LP had no number) and, in the first chunk, `nominal`; meta `compute_s`.
    fn run_chunk(&self, chunk: &ChunkRecord, control: &Control) -> Result<Vec<u8>, RunError> {
        let t0 = Instant::now();
        let (model, p) = (&self.model, &self.params);
        let n = p.spec.iterations as u64;
        if chunk.start >= chunk.end || chunk.end > n {
            return Err(ChunkError::Gap(format!(
                "chunk {}..{} of {n} iterations",
                chunk.start, chunk.end
            ))
            .into());
        }
        check_size(&p.directions, &p.spec).map_err(failed)?;
        let d = p.directions.len();
        let first = chunk.start == 0;
        control.set_total((chunk.end - chunk.start + first as u64) * d as u64);
        let make = || make_solver(SolverChoice::Fast);
        let limits = &p.activation_limits;
        let mut doc = ResultDoc::new(json!({}));
        if first {
            let nominal =
                nominal_forces(model, limits, &p.directions, &make, control).map_err(failed)?;
            doc.push(Field::McPart(McPart::Nominal), vec![d], nominal);
        }
        let rows = iteration_forces(
            model,
            limits,
            &p.directions,
            &p.spec,
            chunk.start..chunk.end,
            &make,
            control,
        )
        .map_err(failed)?;
        doc.push(
            Field::McPart(McPart::Forces),
            vec![rows.len(), d],
            rows.concat(),
        );
        Ok(encode_part(doc, t0))
    }

    /// The rows of all chunks in iteration order, summarised as the whole run is.
    fn merge(&self, parts: Vec<Part>) -> Result<ResultDoc, RunError> {
        let p = &self.params;
        let MonteCarloSpec { iterations, .. } = p.spec;
        let d = p.directions.len();
        let mut nominal = None;
        let mut runs: Vec<Vec<f64>> = Vec::with_capacity(iterations);
        for part in parts {
            if part.chunk.start == 0 {
                nominal = Some(part.array(&Field::McPart(McPart::Nominal))?);
            }
            let forces = part.array(&Field::McPart(McPart::Forces))?;
            if forces.len() != (part.chunk.end - part.chunk.start) as usize * d {
                return Err(part.corrupt(format!("{} forces", forces.len())).into());
            }
            runs.extend(forces.chunks_exact(d.max(1)).map(<[f64]>::to_vec));
        }
        let nominal = nominal
            .filter(|n| n.len() == d)
            .ok_or_else(|| ChunkError::Corrupt("no nominal forces".into()))?;
        let mc = summarise(&p.directions, &p.spec, nominal, &runs);
        Ok(super::result_doc(&mc))
    }
}
