//! Deleting inputs, storage quotas and the storage each user holds
//! (docs/api.md "Storage"; docs/operations.md "Retention and quotas").

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::Serialize;

use super::auth::Caller;
use super::bodies::Storage;
use super::error::{ApiError, Problem};
use super::extract::ApiPath;
use super::state::AppState;
use crate::access::Role;
use crate::store::{DocDeleted, DocKind, Usage};

/// Every user's storage (administrators).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub(crate) struct UsageList {
    pub users: Vec<Storage>,
}

/// The quota that applies to `caller`, if any.
pub fn quota(state: &AppState, caller: &Caller) -> Option<u64> {
    let max = state.config.max_user_bytes;
    (caller.is_limited() && max > 0).then_some(max)
}

fn storage(state: &AppState, caller: Option<&Caller>, usage: Usage) -> Storage {
    let max_bytes = match caller {
        Some(c) => quota(state, c),
        None => (state.config.max_user_bytes > 0).then_some(state.config.max_user_bytes),
    };
    Storage {
        bytes: usage.bytes(),
        usage,
        max_bytes,
    }
}

/// The caller's storage (for `/v1/me`).
pub(crate) async fn my_storage(state: &AppState, caller: &Caller) -> Result<Storage, ApiError> {
    let usage = state.store.usage(Some(&caller.user)).await?;
    let usage = usage.into_iter().next().unwrap_or_default();
    Ok(storage(state, Some(caller), usage))
}

/// The 413 for a caller who holds `held` bytes of their `max`-byte quota,
/// refused an upload of `adding` bytes (or, with 0, a job: a result's size is
/// not known before it runs, so a job is refused once they are at or over
/// their quota, and results count once stored).
pub(crate) fn over_quota(caller: &Caller, held: u64, max: u64, adding: u64) -> ApiError {
    ApiError::OverQuota(format!(
        "user {:?} holds {held} bytes of their {max}-byte storage quota{}; delete models, \
         motions or tasks they no longer need (DELETE /v1/models/{{id}}, ...) and see GET /v1/me",
        caller.user,
        if adding == 0 {
            String::new()
        } else {
            format!(" and this would add {adding}")
        }
    ))
}

/// Every user's storage (administrators): models, motions, tasks and results,
/// by user name.
#[utoipa::path(get, path = "/v1/usage", tag = "tokens",
    responses((status = 200, description = "Each user holding anything", body = UsageList)))]
pub(crate) async fn list_usage(
    State(state): State<AppState>,
    caller: Caller,
) -> Result<Json<UsageList>, ApiError> {
    caller.require(Role::Admin)?;
    let users = state.store.usage(None).await?;
    Ok(Json(UsageList {
        users: users
            .into_iter()
            .map(|u| storage(&state, None, u))
            .collect(),
    }))
}

/// Deletes a document for the caller: 204, 404 (not theirs), 409 naming the
/// queued or running jobs that use it.
async fn delete_document(
    state: &AppState,
    caller: &Caller,
    kind: DocKind,
    id: &str,
) -> Result<StatusCode, ApiError> {
    let what = kind.as_str();
    let unknown = || ApiError::NotFound(format!("no {what} with id {id:?}"));
    // No id holds a control character: such text is not sent to the database.
    if crate::model::fields::name_problem(id).is_some() {
        return Err(unknown());
    }
    let scope = caller.scope();
    if state.store.get_document(kind, id, scope).await?.is_none() {
        return Err(unknown());
    }
    caller.require(Role::Submit)?;
    match state.store.delete_document(kind, id, scope).await? {
        DocDeleted::Missing => Err(unknown()),
        DocDeleted::InUse(jobs, others) => {
            let mut users: Vec<String> = jobs;
            if others > 0 {
                users.push(format!("{others} job(s) of other users"));
            }
            Err(ApiError::Conflict(format!(
                "{what} {id} is used by queued or running jobs: {}; cancel them \
                 (DELETE /v1/jobs/{{id}}) or wait until they finish",
                users.join(", ")
            )))
        }
        DocDeleted::Deleted { row } => {
            tracing::info!(kind = what, id, user = %caller.user, row, "document deleted");
            Ok(StatusCode::NO_CONTENT)
        }
    }
}

/// Delete a model: the caller's copy (their other users' stay), refused while
/// a queued or running job uses it. Results of finished jobs that used it are kept.
#[utoipa::path(delete, path = "/v1/models/{id}", tag = "models",
    params(("id" = String, Path, description = "Model id")),
    responses((status = 204, description = "Deleted"),
              (status = 404, description = "Unknown id", body = Problem, content_type = "application/problem+json"),
              (status = 409, description = "Queued or running jobs use it (named)", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn delete_model(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    delete_document(&state, &caller, DocKind::Model, &id).await
}

/// Delete a motion (as a model: refused while a queued or running job uses it).
#[utoipa::path(delete, path = "/v1/motions/{id}", tag = "motions",
    params(("id" = String, Path, description = "Motion id")),
    responses((status = 204, description = "Deleted"),
              (status = 404, description = "Unknown id", body = Problem, content_type = "application/problem+json"),
              (status = 409, description = "Queued or running jobs use it (named)", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn delete_motion(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    delete_document(&state, &caller, DocKind::Motion, &id).await
}

/// Delete a task (as a model: refused while a queued or running job uses it).
#[utoipa::path(delete, path = "/v1/tasks/{id}", tag = "tasks",
    params(("id" = String, Path, description = "Task id")),
    responses((status = 204, description = "Deleted"),
              (status = 404, description = "Unknown id", body = Problem, content_type = "application/problem+json"),
              (status = 409, description = "Queued or running jobs use it (named)", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn delete_task(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    delete_document(&state, &caller, DocKind::Task, &id).await
}
