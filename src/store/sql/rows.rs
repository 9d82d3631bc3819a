//! Records from rows: the columns each statement selects, decoded and checked.

use super::driver::Get;
use super::json;
use crate::access::Role;
use crate::store::{ChunkRecord, DocKind, Document, JobRecord, JobStatus, StoreError, TokenRecord};

/// A job from its `JOB_COLUMNS`.
pub(super) fn job(row: &impl Get) -> Result<JobRecord, StoreError> {
    let status: String = row.try_get("status")?;
    let params: String = row.try_get("params")?;
    Ok(JobRecord {
        id: row.try_get("id")?,
        kind: row.try_get("kind")?,
        params: json(&params)?,
        status: JobStatus::parse(&status)
            .ok_or_else(|| StoreError::Corrupt(format!("status {status}")))?,
        done: row.try_get::<i64, _>("done")? as u64,
        total: row.try_get::<i64, _>("total")? as u64,
        error: row.try_get("error")?,
        attempts: row.try_get::<i64, _>("attempts")? as u32,
        created_at: row.try_get("created_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
        split: row.try_get::<i64, _>("n_chunks")? > 0,
    })
}

/// A job as one owner sees it (`owner_cancelled` column): cancelled once they
/// withdrew, whatever it does for its other owners.
pub(super) fn owned_job(row: &impl Get) -> Result<JobRecord, StoreError> {
    let mut job = job(row)?;
    if let Some(at) = row.try_get::<Option<String>, _>("owner_cancelled")? {
        job.status = JobStatus::Cancelled;
        job.finished_at = Some(at);
        job.error = None;
    }
    Ok(job)
}

pub(super) fn token(row: &impl Get) -> Result<TokenRecord, StoreError> {
    let role: String = row.try_get("role")?;
    Ok(TokenRecord {
        id: row.try_get("id")?,
        name: row.try_get("name")?,
        role: Role::parse(&role).ok_or_else(|| StoreError::Corrupt(format!("role {role}")))?,
        created_at: row.try_get("created_at")?,
        revoked_at: row.try_get("revoked_at")?,
    })
}

pub(super) fn document(kind: DocKind, row: &impl Get) -> Result<Document, StoreError> {
    let summary: String = row.try_get("summary")?;
    Ok(Document {
        id: row.try_get("id")?,
        kind,
        name: row.try_get("name")?,
        summary: json(&summary)?,
        body: row.try_get("body")?,
        created_at: row.try_get("created_at")?,
    })
}

pub(super) fn chunk(row: &impl Get) -> Result<ChunkRecord, StoreError> {
    Ok(ChunkRecord {
        job_id: row.try_get("job_id")?,
        index: row.try_get::<i64, _>("idx")? as u32,
        start: row.try_get::<i64, _>("start_dir")? as u64,
        end: row.try_get::<i64, _>("end_dir")? as u64,
    })
}
