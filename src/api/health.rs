//! Probes: liveness (`/healthz`, the process answers; no database round trip,
//! so a database outage does not get the service restarted) and readiness
//! (`/readyz`, the database answers and is migrated: send it traffic).

use std::time::Duration;

use axum::Json;
use axum::extract::State;

use super::bodies::Health;
use super::error::{ApiError, Problem, UNAVAILABLE_RETRY_S};
use super::state::AppState;
use crate::store::Readiness;

/// Longest wait for the database's answer to a readiness probe: short, so a
/// restarting database is reported as such (probes usually time out after 1
/// to 5 s) rather than waited out like a request waits for a connection.
pub(crate) const READY_TIMEOUT: Duration = Duration::from_secs(1);

/// Liveness: the process serves requests (it opened its database at start).
#[utoipa::path(get, path = "/healthz", tag = "health",
    responses((status = 200, description = "The process serves requests", body = Health)))]
pub async fn healthz() -> Json<Health> {
    Json(Health {
        status: "ok".into(),
    })
}

/// Readiness: the database answers within 1 s and has every migration of this
/// build applied.
#[utoipa::path(get, path = "/readyz", tag = "health",
    responses((status = 200, description = "Ready for traffic", body = Health),
        (status = 503, description = "The database is unreachable, slow or not migrated; see Retry-After",
            body = Problem, content_type = "application/problem+json")))]
pub async fn readyz(State(state): State<AppState>) -> Result<Json<Health>, ApiError> {
    let not_ready = |why: String| ApiError::Unavailable(why, UNAVAILABLE_RETRY_S);
    match tokio::time::timeout(READY_TIMEOUT, state.store.readiness()).await {
        Ok(Ok(Readiness::Ready)) => Ok(Json(Health {
            status: "ready".into(),
        })),
        Ok(Ok(Readiness::Migrating { applied, expected })) => Err(not_ready(format!(
            "{applied} of {expected} migrations applied"
        ))),
        Ok(Err(e)) => Err(not_ready(e.to_string())),
        Err(_) => Err(not_ready(format!(
            "no answer from the database within {} s",
            READY_TIMEOUT.as_secs()
        ))),
    }
}
