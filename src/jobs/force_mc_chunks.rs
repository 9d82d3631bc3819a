//! `force_monte_carlo` jobs split into chunks of iterations that any worker
//! computes. Iteration i has its own random stream (seed, i) and solver, so a
//! chunk's rows c_i(d) are those of the whole run; the chunk starting at
//! iteration 0 also solves the nominal model. The merge puts the rows back in
//! iteration order and takes the statistics as the whole run does, so the result
//! is the unsplit run's, bit for bit.

use std::time::Instant;

use serde_json::{Value, json};

use super::chunks::{ChunkError, ChunkSize, encode_part, iteration_ranges, open_parts};
use super::run::{RunError, make_solver, whole, with_provenance};
use super::spec::{JobSpec, SolverChoice};
use crate::control::Control;
use crate::feasibility::montecarlo::{
    MonteCarloError, check_size, iteration_forces, nominal_forces, summarise,
};
use crate::feasibility::{ForceMonteCarloParams, MonteCarloSpec};
use crate::model::LimbModel;
use crate::store::codec::ResultDoc;
use crate::store::{ChunkPlan, ChunkRecord};

fn parts_of(spec: &JobSpec) -> Result<(&LimbModel, &ForceMonteCarloParams), ChunkError> {
    match spec {
        JobSpec::ForceMonteCarlo { model, params } => Ok((model, params)),
        _ => Err(ChunkError::NotSplit(super::run::kind_name(spec))),
    }
}

fn failed(e: MonteCarloError) -> RunError {
    match e {
        MonteCarloError::Cancelled(c) => RunError::Cancelled(c),
        e => RunError::Failed(e.to_string()),
    }
}

/// Chunks of `size.iterations()` iterations; None when one chunk holds them
/// all. Units: LPs, (end - start) x directions, plus the directions for the
/// nominal run in the first chunk (so they sum to the job's total work).
pub fn chunks(spec: &JobSpec, size: ChunkSize) -> Option<Vec<ChunkPlan>> {
    let (_, p) = parts_of(spec).ok()?;
    let d = p.directions.len() as u64;
    let units = |a: u64, b: u64| (b - a) * d + if a == 0 { d } else { 0 };
    iteration_ranges(p.spec.iterations as u64, size.iterations(), 1, units)
}

/// The chunk's rows c_i(d) (array `forces`, iterations x directions, NaN where an
/// LP had no number) and, in the first chunk, `nominal`; meta `compute_s`.
pub fn run_chunk(
    spec: &JobSpec,
    chunk: &ChunkRecord,
    control: &Control,
) -> Result<Vec<u8>, RunError> {
    let t0 = Instant::now();
    let (model, p) = parts_of(spec)?;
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
        doc.push("nominal", vec![d], nominal);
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
    doc.push("forces", vec![rows.len(), d], rows.concat());
    Ok(encode_part(doc, t0))
}

/// The rows of all chunks in iteration order, summarised as the whole run is.
pub fn merge(
    spec: &JobSpec,
    id: &str,
    params: &Value,
    chunks: Vec<(ChunkRecord, Option<Vec<u8>>)>,
) -> Result<ResultDoc, RunError> {
    let (_, p) = parts_of(spec)?;
    let MonteCarloSpec { iterations, .. } = p.spec;
    let d = p.directions.len();
    let mut nominal = None;
    let mut runs: Vec<Vec<f64>> = Vec::with_capacity(iterations);
    let parts = open_parts(chunks, iterations as u64)?;
    let compute_s = parts.iter().map(|p| p.compute_s).sum();
    for part in parts {
        if part.chunk.start == 0 {
            nominal = Some(part.array("nominal")?);
        }
        let forces = part.array("forces")?;
        if forces.len() != (part.chunk.end - part.chunk.start) as usize * d {
            return Err(part.corrupt(format!("{} forces", forces.len())).into());
        }
        runs.extend(forces.chunks_exact(d.max(1)).map(<[f64]>::to_vec));
    }
    let nominal = nominal
        .filter(|n| n.len() == d)
        .ok_or_else(|| ChunkError::Corrupt("no nominal forces".into()))?;
    let mc = summarise(&p.directions, &p.spec, nominal, &runs);
    let mut doc = whole(mc.to_json(), make_solver(SolverChoice::Fast).describe());
    with_provenance(&mut doc, spec, id, params, compute_s);
    Ok(doc)
}
