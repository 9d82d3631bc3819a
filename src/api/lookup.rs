//! Finding what a caller asks for by id: a job within their scope, and a
//! succeeded job with its stored result (through the read cache of `reads`).

use std::sync::Arc;

use super::error::ApiError;
use super::state::AppState;
use crate::result::codec::StoredResult;
use crate::store::{JobRecord, JobStatus, Scope};

/// The job `id` within `scope`: 404 when unknown (or another user's).
pub(crate) async fn find_job(
    state: &AppState,
    id: &str,
    scope: Scope<'_>,
) -> Result<JobRecord, ApiError> {
    // No id holds a control character: such text is not sent to the database.
    if crate::model::fields::name_problem(id).is_some() {
        return Err(ApiError::NotFound(format!("no job with id {id:?}")));
    }
    state
        .store
        .get_job(id, scope)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no job with id {id:?}")))
}

/// A succeeded job and its stored result, opened (or shared with its readers in
/// flight): 404 for an unknown id, 409 while it is not finished or when it
/// failed or was cancelled.
pub(crate) async fn find_succeeded(
    state: &AppState,
    id: &str,
    scope: Scope<'_>,
) -> Result<(JobRecord, Arc<StoredResult>), ApiError> {
    let job = find_job(state, id, scope).await?;
    if job.status != JobStatus::Succeeded {
        return Err(ApiError::Conflict(format!(
            "job {id} is {}{}",
            job.status.as_str(),
            job.error
                .as_deref()
                .map(|e| format!(": {e}"))
                .unwrap_or_default()
        )));
    }
    let fetch = async {
        let (_, bytes) = state.store.get_result(id).await?.ok_or_else(|| {
            ApiError::Internal(format!("job {id} succeeded but has no stored result"))
        })?;
        Ok(bytes)
    };
    // Keyed by when it finished too: a result recomputed after it expired
    // (`--result-ttl`) is a new one, not the copy read before.
    let key = format!("{id}@{}", job.finished_at.as_deref().unwrap_or_default());
    Ok((job, state.reads.get(&key, fetch).await?))
}
