//! Jobs: submit, poll, cancel, list, fetch results.

use std::time::Duration;

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use super::auth::Caller;
use super::bodies::{Job, JobList, Progress};
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery, Body};
use super::lookup::{find_job, find_succeeded};
use super::state::AppState;
use crate::access::{Role, UserLimits};
use crate::control::Phase;
use crate::jobs::kinds::kind::JobSize;
use crate::jobs::{kinds, spec};
use crate::model::FieldError;
use crate::result::narrowing::Narrowing;
use crate::result::npz::write_npz;
use crate::result::table::{write_csv, write_npy};
use crate::store::{JobRecord, JobStatus, Scope, SubmitLimits, Submitted};

/// Seconds a client is asked to wait when the queue is full.
const RETRY_AFTER_S: u64 = 5;

/// The job as clients see it (docs/api.md), with live progress when it runs here.
fn job_view(state: &AppState, job: &JobRecord) -> Job {
    let (done, total) = match job.status {
        JobStatus::Running => state
            .runner
            .progress(&job.id)
            .unwrap_or((job.done, job.total)),
        _ => (job.done, job.total),
    };
    // Progress counts the solving; a running job then merges (split jobs) and
    // stores its result before it succeeds. Computed by another process, the
    // phase follows from the progress: solved, a split job is merging.
    let phase = match job.status {
        JobStatus::Queued => "queued",
        JobStatus::Running => state
            .runner
            .phase(&job.id)
            .unwrap_or_else(|| remote_phase(done, total, job.split))
            .name(),
        _ => "done",
    };
    Job::new(job, Progress { done, total }, phase)
}

/// Submit a job. The id derives from the kind and canonical parameters, so an
/// identical request joins the queued or running job, or is served from the cache.
#[utoipa::path(post, path = "/v1/jobs", tag = "jobs",
    request_body(content = Value, content_type = "application/json",
        description = "A job request (its schema is set from the kinds' registry, api::kinds)"),
    responses(
        (status = 202, description = "Queued, or an identical job (field `cached` true when already succeeded)", body = Job, links(
            ("job" = (operation_id = "get_job", parameters(("id" = "$response.body#/id")))),
            ("result" = (operation_id = "get_result", parameters(("id" = "$response.body#/id")))),
            ("figure" = (operation_id = "get_figure", parameters(("id" = "$response.body#/id"), ("file" = "$response.body#/figures/0")))),
            ("cancel" = (operation_id = "delete_job", parameters(("id" = "$response.body#/id")))))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters, each field named", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "Queue full; see Retry-After", body = Problem, content_type = "application/problem+json")))]
pub async fn post_job(
    State(state): State<AppState>,
    caller: Caller,
    body: Body,
) -> Result<(StatusCode, Json<Job>), ApiError> {
    caller.require(Role::Submit)?;
    body.require_json()?;
    // Validation off the runtime, once per identical request (api::submissions).
    let _turn = state.submissions.turn().await;
    let prepared = state
        .submissions
        .prepare(state.store.clone(), &caller, body.bytes)
        .await?;
    let limits = &state.access.limits;
    if caller.is_limited() {
        check_size(prepared.size, limits)?;
    }
    let quota = super::keep::quota(&state, &caller);
    let submitted = state
        .store
        .submit_job(
            &prepared.id,
            prepared.kind,
            &prepared.params,
            &caller.user,
            SubmitLimits {
                max_queued: state.config.max_queued_jobs,
                max_active_per_owner: (caller.is_limited() && limits.active_jobs > 0)
                    .then_some(limits.active_jobs),
                max_owner_bytes: quota,
            },
        )
        .await?;
    let job = match submitted {
        Submitted::Queued(job) => {
            state.runner.notify();
            job
        }
        Submitted::Existing(job) => job,
        Submitted::QueueFull => {
            return Err(ApiError::TooManyRequests(
                format!(
                    "the queue holds {} jobs; try again later",
                    state.config.max_queued_jobs
                ),
                RETRY_AFTER_S,
                vec![],
            ));
        }
        Submitted::OverQuota(held) => {
            return Err(super::keep::over_quota(
                &caller,
                held,
                quota.unwrap_or_default(),
                0,
            ));
        }
        Submitted::OwnerBusy(n) => {
            return Err(ApiError::TooManyRequests(
                format!(
                    "user {:?} has {n} queued or running jobs, the most allowed; submit more when some finish",
                    caller.user
                ),
                RETRY_AFTER_S,
                vec![],
            ));
        }
    };
    let mut out = job_view(&state, &job);
    out.cached = Some(job.status == JobStatus::Succeeded);
    Ok((StatusCode::ACCEPTED, Json(out)))
}

/// The phase of a job another process runs, from its stored progress: solved,
/// a split job is merging its chunks and a whole one storing its result.
fn remote_phase(done: u64, total: u64, split: bool) -> Phase {
    match (total > 0 && done >= total, split) {
        (false, _) => Phase::Solving,
        (true, true) => Phase::Merging,
        (true, false) => Phase::Storing,
    }
}

/// 429 naming the field when a job is larger than one user may submit.
fn check_size(size: JobSize, limits: &UserLimits) -> Result<(), ApiError> {
    for ((n, field), max, what) in [
        (size.directions, limits.directions_per_job, "directions"),
        (
            size.iterations,
            limits.iterations_per_job,
            "Monte Carlo iterations",
        ),
    ] {
        if max > 0 && n > max {
            return Err(ApiError::TooManyRequests(
                format!("{n} {what} exceed the per-user limit of {max} per job"),
                RETRY_AFTER_S,
                vec![FieldError::new(
                    field,
                    format!("at most {max} {what} per job"),
                )],
            ));
        }
    }
    Ok(())
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub(crate) struct ListQuery {
    /// Only jobs in this state.
    #[param(value_type = Option<JobStatus>)]
    status: Option<String>,
    /// Most jobs returned, newest first (default 100; larger values are read as 1000).
    #[param(value_type = Option<i64>, minimum = 0, maximum = 4294967295_i64)]
    limit: Option<u32>,
}

/// List jobs, newest first.
#[utoipa::path(get, path = "/v1/jobs", tag = "jobs", params(ListQuery),
    responses((status = 200, description = "The jobs", body = JobList),
              (status = 422, description = "Unknown status, or a malformed query string", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn list_jobs(
    State(state): State<AppState>,
    caller: Caller,
    ApiQuery(q): ApiQuery<ListQuery>,
) -> Result<Json<JobList>, ApiError> {
    let status = match q.status.as_deref() {
        None | Some("") => None,
        Some(s) => Some(JobStatus::parse(s).ok_or_else(|| {
            ApiError::Invalid(vec![crate::model::FieldError::new(
                "?status",
                format!("expected queued, running, succeeded, failed or cancelled, found {s:?}"),
            )])
        })?),
    };
    let jobs = state
        .store
        .list_jobs(
            status,
            q.limit.unwrap_or(100).clamp(1, 1000),
            caller.scope(),
        )
        .await?;
    Ok(Json(JobList {
        jobs: jobs.iter().map(|j| job_view(&state, j)).collect(),
    }))
}

/// Longest `?wait` of `GET /v1/jobs/{id}`, seconds.
pub(crate) const MAX_WAIT_S: f64 = 30.0;

/// How often a waiting `GET /v1/jobs/{id}` rereads a job that another process
/// may finish (this process's own finishes end the wait at once).
const WAIT_RECHECK: Duration = Duration::from_millis(250);

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub(crate) struct JobQuery {
    /// Seconds to wait for the job to finish (succeeded, failed or cancelled),
    /// 0 to 30 (default 0: answer at once). The answer comes as soon as it
    /// finishes, else with its state when the wait ends (and at the latest a
    /// second before the request timeout).
    #[param(minimum = 0, maximum = 30)]
    wait: Option<f64>,
}

/// A job's status and progress; with `?wait=S`, once it finishes or S seconds
/// have passed (a long poll: no polling loop needed to learn of the end).
#[utoipa::path(get, path = "/v1/jobs/{id}", tag = "jobs", params(("id" = String, Path, description = "Job id"), JobQuery),
    responses((status = 200, description = "The job", body = Job),
              (status = 404, description = "Unknown id", body = Problem, content_type = "application/problem+json"),
              (status = 422, description = "A wait outside [0, 30] s, or a malformed query string", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn get_job(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<JobQuery>,
) -> Result<Json<Job>, ApiError> {
    let wait = match q.wait {
        None => 0.0,
        Some(w) if (0.0..=MAX_WAIT_S).contains(&w) => w,
        Some(w) => {
            return Err(ApiError::Invalid(vec![FieldError::new(
                "?wait",
                format!("expected seconds in [0, {MAX_WAIT_S}], found {w}"),
            )]));
        }
    };
    let longest = state
        .config
        .request_timeout
        .saturating_sub(Duration::from_secs(1));
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(wait).min(longest);
    loop {
        let finished = state.runner.finished();
        tokio::pin!(finished);
        finished.as_mut().enable();
        let job = find_job(&state, &id, caller.scope()).await?;
        let now = tokio::time::Instant::now();
        if job.status.is_finished() || now >= deadline {
            return Ok(Json(job_view(&state, &job)));
        }
        tokio::select! {
            _ = finished => {}
            _ = tokio::time::sleep(WAIT_RECHECK.min(deadline - now)) => {}
        }
    }
}

/// Cancel a queued or running job (a running sweep stops within about a second).
#[utoipa::path(delete, path = "/v1/jobs/{id}", tag = "jobs", params(("id" = String, Path, description = "Job id")),
    responses((status = 200, description = "The job after cancelling (finished jobs are returned unchanged)", body = Job),
              (status = 404, description = "Unknown id", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn delete_job(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Job>, ApiError> {
    find_job(&state, &id, caller.scope()).await?;
    caller.require(Role::Submit)?;
    let job = state
        .store
        .cancel_job(&id, caller.scope())
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no job with id {id:?}")))?;
    // Other owners may still want it: stop the computation only if it stopped.
    if state
        .store
        .get_job(&id, Scope::All)
        .await?
        .is_some_and(|j| j.status == JobStatus::Cancelled)
    {
        state.runner.cancel(&id);
    }
    Ok(Json(job_view(&state, &job)))
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub(crate) struct ResultQuery {
    /// Comma-separated muscle names: bounds (and activation columns) of these only.
    muscles: Option<String>,
    /// Comma-separated alphas: bounds at these only.
    alphas: Option<String>,
    /// `json` (default), `csv` (header row of column names), `npy` (the float64
    /// table alone) or `npz` (`data`: that table, `columns`: its names).
    format: Option<String>,
}

/// A job's result once it succeeded, narrowed by `muscles` and `alphas`.
#[utoipa::path(get, path = "/v1/jobs/{id}/result", tag = "jobs",
    params(("id" = String, Path, description = "Job id"), ResultQuery),
    responses(
        (status = 200, description = "The result (JSON, CSV, NPY or NPZ)", headers(
            ("Engine-Revision" = u32, description = "The engine revision that computed this result (its `provenance.engine_revision`); served as stored, also when older than this server's"),
            ("Engine-Revision-Current" = u32, description = "This server's engine revision: submitting the same request again computes it anew when it is greater than `Engine-Revision`")),
         content(
            (super::results::JobResult = "application/json"),
            (String = "text/csv"),
            (Vec<u8> = "application/octet-stream"),
            (Vec<u8> = "application/zip"))),
        (status = 404, description = "Unknown id", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Not finished, failed or cancelled", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Unknown muscle or alpha, or a malformed query string", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "As many result and figure reads as the server serves at once (`--max-result-reads`) are in flight; see Retry-After", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn get_result(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<ResultQuery>,
) -> Result<Response, ApiError> {
    let slot = state.reads.slot(&caller)?;
    let (job, stored) = find_succeeded(&state, &id, caller.scope()).await?;
    let narrowing = Narrowing::parse(q.muscles.as_deref(), q.alphas.as_deref())?;
    let format = q.format.unwrap_or_else(|| "json".into());
    let content_type = match format.as_str() {
        "json" => "application/json",
        "csv" => "text/csv",
        "npy" => "application/octet-stream",
        "npz" => "application/zip",
        other => {
            return Err(ApiError::Invalid(vec![crate::model::FieldError::new(
                "?format",
                format!("expected json, csv, npy or npz, found {other:?}"),
            )]));
        }
    };
    let kind = kinds::find(&job.kind).ok_or_else(|| {
        ApiError::Internal(format!("job {id} is of no known kind {:?}", job.kind))
    })?;
    let computed_by = engine_revision_of(&stored.meta);
    // Decoding and rendering are CPU work, streamed from a blocking thread.
    let body = super::reads::stream(slot, move |w| {
        let r = stored.as_ref();
        let table = || match kind.table() {
            Some(table) => table(r, &narrowing),
            None => Err(crate::model::fields::Invalid::one(
                "?format",
                format!("kind {} has no table form; use JSON", kind.name()),
            )
            .into()),
        };
        match format.as_str() {
            "json" => kind.write_json(r, &narrowing, w),
            "csv" => write_csv(&table()?, r, w),
            "npy" => write_npy(&table()?, r, w),
            _ => write_npz(&table()?, r, w),
        }
    })
    .await?;
    let mut resp = (StatusCode::OK, body).into_response();
    let headers = resp.headers_mut();
    headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    if let Some(revision) = computed_by {
        headers.insert(ENGINE_REVISION, HeaderValue::from(revision));
    }
    headers.insert(
        ENGINE_REVISION_CURRENT,
        HeaderValue::from(spec::ENGINE_REVISION),
    );
    Ok(resp)
}

/// The label of a result's engine (docs/operations.md, "Upgrades"): results
/// are kept and served as they were computed, by whichever revision did so.
const ENGINE_REVISION: header::HeaderName = header::HeaderName::from_static("engine-revision");
/// This server's engine revision, beside the result's own.
const ENGINE_REVISION_CURRENT: header::HeaderName =
    header::HeaderName::from_static("engine-revision-current");

/// The engine revision recorded in a stored result's provenance (every
/// result has one, `jobs::run::with_provenance`).
fn engine_revision_of(meta: &serde_json::Value) -> Option<u32> {
    meta["provenance"]["engine_revision"]
        .as_u64()
        .and_then(|r| u32::try_from(r).ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_solved_remote_job_is_merging_when_split_and_storing_when_whole() {
        assert_eq!(remote_phase(3, 8, true), Phase::Solving);
        assert_eq!(remote_phase(0, 0, true), Phase::Solving);
        assert_eq!(remote_phase(8, 8, true), Phase::Merging);
        assert_eq!(remote_phase(8, 8, false), Phase::Storing);
    }
}
