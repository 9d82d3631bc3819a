//! Operations: the worker processes serving this database and what they hold.

use axum::Json;
use axum::extract::State;
use serde_json::{Value, json};

use super::{ApiError, AppState};
use crate::store::rfc3339_from_ms;

/// A worker is reported alive while its last heartbeat is younger than this (the
/// default lease: a worker silent longer has lost its work to others).
const ALIVE_WITHIN_MS: i64 = 10_000;

/// Worker processes that heartbeated in the last hour: id, host, pid, start,
/// last heartbeat, whether alive, and the jobs and chunks they hold.
#[utoipa::path(get, path = "/v1/workers", tag = "operations",
    responses((status = 200, description = "{\"workers\": [{\"id\", \"host\", \"pid\", \"started_at\", \"last_heartbeat\", \"heartbeat_age_s\", \"alive\", \"current\": [{\"job\", \"chunk\"}]}]}", body = Value)))]
pub async fn list_workers(State(state): State<AppState>) -> Result<Json<Value>, ApiError> {
    let workers = state.store.list_workers().await?;
    Ok(Json(json!({"workers": workers.iter().map(|w| json!({
        "id": w.info.id,
        "host": w.info.host,
        "pid": w.info.pid,
        "started_at": rfc3339_from_ms(w.info.started_at_ms),
        "last_heartbeat": rfc3339_from_ms(w.last_heartbeat_ms),
        "heartbeat_age_s": w.heartbeat_age_ms as f64 / 1000.0,
        "alive": w.heartbeat_age_ms < ALIVE_WITHIN_MS,
        "current": w.current,
    })).collect::<Vec<_>>()})))
}
