//! Operations: the worker processes serving this database and what they hold.

use super::auth::Caller;
use super::bodies::{HeldPiece, Worker, WorkerList};
use super::error::ApiError;
use super::state::AppState;
use crate::access::Scope;
use crate::store::rfc3339_from_ms;
use axum::Json;
use axum::extract::State;

/// Worker processes that heartbeated in the last hour: id, host, pid, start,
/// last heartbeat, whether alive (heartbeat younger than the lease, `--lease-s`:
/// a worker silent longer has lost its work to others), and the jobs and chunks they hold (of those,
/// only the caller's own unless they are an administrator).
#[utoipa::path(get, path = "/v1/workers", tag = "operations",
    responses((status = 200, description = "The workers", body = WorkerList)))]
pub(crate) async fn list_workers(
    State(state): State<AppState>,
    caller: Caller,
) -> Result<Json<WorkerList>, ApiError> {
    let alive_within_ms = state.config.worker_lease.as_millis() as i64;
    let mut workers = vec![];
    for w in state.store.list_workers().await? {
        let held: Vec<HeldPiece> = serde_json::from_value(w.current)
            .map_err(|e| ApiError::Internal(format!("stored work of worker {}: {e}", w.info.id)))?;
        let mut current = vec![];
        for piece in held {
            let visible = matches!(caller.scope(), Scope::All)
                || state
                    .store
                    .get_job(&piece.job, caller.scope())
                    .await?
                    .is_some();
            if visible {
                current.push(piece);
            }
        }
        workers.push(Worker {
            id: w.info.id,
            host: w.info.host,
            pid: w.info.pid,
            started_at: rfc3339_from_ms(w.info.started_at_ms),
            last_heartbeat: rfc3339_from_ms(w.last_heartbeat_ms),
            heartbeat_age_s: w.heartbeat_age_ms as f64 / 1000.0,
            alive: w.heartbeat_age_ms < alive_within_ms,
            current,
        });
    }
    Ok(Json(WorkerList { workers }))
}
