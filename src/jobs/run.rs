//! Running a validated job: whole, or split into chunks (its plan, one
//! chunk, and the merge of all chunks' partial results, through the kind's
//! [`crate::jobs::split::Split`]), each result with the provenance every
//! result carries.

use std::time::Instant;

use serde_json::{Value, json};

use super::error::RunError;
use super::spec::{ENGINE_REVISION, JobSpec};
use super::split::{ChunkError, ChunkSize, open_parts};
use crate::control::Control;
use crate::result::codec::ResultDoc;
use crate::store::{ChunkPlan, ChunkRecord};

/// Computes `spec` whole, returning the encodable result with provenance.
pub fn run(
    spec: &JobSpec,
    id: &str,
    params: &Value,
    control: &Control,
) -> Result<ResultDoc, RunError> {
    let t0 = Instant::now();
    control.set_total(spec.total_work());
    let mut doc = spec.run(control)?;
    with_provenance(&mut doc, spec, id, params, t0.elapsed().as_secs_f64());
    Ok(doc)
}

/// Adds the provenance (job, parameters, versions, timings) to a result's metadata.
pub(crate) fn with_provenance(
    doc: &mut ResultDoc,
    spec: &JobSpec,
    id: &str,
    params: &Value,
    compute_s: f64,
) {
    let meta = doc.meta.as_object_mut().expect("meta is an object");
    meta.insert(
        "provenance".into(),
        json!({
            "job": id,
            "kind": spec.kind(),
            "params": params,
            "service_version": env!("CARGO_PKG_VERSION"),
            "engine_revision": ENGINE_REVISION,
            "timings": {"compute_s": compute_s},
            "threads": rayon::current_num_threads(),
        }),
    );
}

/// The chunks of a job, in order; None when it runs whole (its kind does
/// not split, or it fits one chunk).
pub(crate) fn plan(spec: &JobSpec, size: ChunkSize) -> Option<Vec<ChunkPlan>> {
    spec.split()?.plan(size)
}

/// Computes one chunk of a split job: its partial result, encoded.
pub(crate) fn run_chunk(
    spec: &JobSpec,
    chunk: &ChunkRecord,
    control: &Control,
) -> Result<Vec<u8>, RunError> {
    let split = spec.split().ok_or(ChunkError::NotSplit(spec.kind()))?;
    split.run_chunk(chunk, control)
}

/// The job's result from all its chunks' partial results (in chunk order), as
/// `run` would have produced it whole; `compute_s` is the chunks' total.
pub fn merge(
    spec: &JobSpec,
    id: &str,
    params: &Value,
    chunks: Vec<(ChunkRecord, Option<Vec<u8>>)>,
) -> Result<ResultDoc, RunError> {
    let split = spec.split().ok_or(ChunkError::NotSplit(spec.kind()))?;
    let parts = open_parts(chunks, split.extent())?;
    let compute_s = parts.iter().map(|p| p.compute_s).sum();
    let mut doc = split.merge(parts)?;
    with_provenance(&mut doc, spec, id, params, compute_s);
    Ok(doc)
}
