//! Operations: the worker processes serving this database and what they hold.

use axum::Json;
use axum::extract::State;
use serde_json::{Value, json};

use super::auth::Caller;
use super::{ApiError, AppState};
use crate::access::Scope;
use crate::store::rfc3339_from_ms;

/// Worker processes that heartbeated in the last hour: id, host, pid, start,
/// last heartbeat, whether alive (heartbeat younger than the lease, `--lease-s`:
/// a worker silent longer has lost its work to others), and the jobs and chunks they hold (of those,
/// only the caller's own unless they are an administrator).
#[utoipa::path(get, path = "/v1/workers", tag = "operations",
    responses((status = 200, description = "{\"workers\": [{\"id\", \"host\", \"pid\", \"started_at\", \"last_heartbeat\", \"heartbeat_age_s\", \"alive\", \"current\": [{\"job\", \"chunk\"}]}]}", body = Value)))]
pub async fn list_workers(
    State(state): State<AppState>,
    caller: Caller,
) -> Result<Json<Value>, ApiError> {
    let alive_within_ms = state.config.worker_lease.as_millis() as i64;
    let mut workers = state.store.list_workers().await?;
    if let Scope::Owner(_) = caller.scope() {
        for w in &mut workers {
            let mut mine = vec![];
            for held in w.current.as_array().into_iter().flatten() {
                let job = held["job"].as_str().unwrap_or_default();
                if state.store.get_job(job, caller.scope()).await?.is_some() {
                    mine.push(held.clone());
                }
            }
            w.current = Value::Array(mine);
        }
    }
    Ok(Json(json!({"workers": workers.iter().map(|w| json!({
        "id": w.info.id,
        "host": w.info.host,
        "pid": w.info.pid,
        "started_at": rfc3339_from_ms(w.info.started_at_ms),
        "last_heartbeat": rfc3339_from_ms(w.last_heartbeat_ms),
        "heartbeat_age_s": w.heartbeat_age_ms as f64 / 1000.0,
        "alive": w.heartbeat_age_ms < alive_within_ms,
        "current": w.current,
    })).collect::<Vec<_>>()})))
}
