//! `GET /metrics`: Prometheus text exposition (format 0.0.4). This process's
//! counters and histograms (`telemetry`: requests, computed work) followed by
//! figures read from the database at each scrape: jobs by kind and state, the
//! queue, worker heartbeats, and this process's connection pool. On the
//! service's port for administrators (everyone in anonymous mode); with
//! `--metrics-listen`, also open on an address of its own (a worker process's
//! only way to show its counters).

use std::fmt::Write;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};

use super::auth::Caller;
use super::error::ApiError;
use super::health::READY_TIMEOUT;
use super::state::AppState;
use crate::access::Role;
use crate::store::{Store, StoreError, ms_from_rfc3339, now_ms};

/// The exposition's media type.
pub(crate) const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

/// Prometheus metrics of this process and of the database's jobs and workers.
#[utoipa::path(get, path = "/metrics", tag = "operations",
    responses((status = 200, description = "Prometheus text exposition (docs/operations.md lists the metrics)",
            body = String, content_type = "text/plain"),
        (status = 401, description = "No, an unknown or a revoked bearer token (the service has tokens)",
            body = super::error::Problem, content_type = "application/problem+json"),
        (status = 403, description = "Not an administrator's token",
            body = super::error::Problem, content_type = "application/problem+json")))]
pub async fn metrics(State(state): State<AppState>, caller: Caller) -> Result<Response, ApiError> {
    caller.require(Role::Admin)?;
    Ok(exposition(state.store.as_ref(), state.config.worker_lease).await)
}

/// The router of `--metrics-listen`: `/metrics` alone, without tokens (bind it
/// to an address only the monitoring system reaches).
pub fn listener_router(store: Arc<dyn Store>, lease: Duration) -> axum::Router {
    axum::Router::new().route(
        "/metrics",
        axum::routing::get(move || {
            let store = store.clone();
            async move { exposition(store.as_ref(), lease).await }
        }),
    )
}

/// The whole exposition as a response.
async fn exposition(store: &dyn Store, lease: Duration) -> Response {
    let mut text = crate::telemetry::handle().render();
    let figures = tokio::time::timeout(READY_TIMEOUT, database_figures(store, lease)).await;
    let up = match figures {
        Ok(Ok(figures)) => {
            text.push_str(&figures);
            1.0
        }
        Ok(Err(e)) => {
            tracing::warn!(error = %e, "metrics: reading the database failed");
            0.0
        }
        Err(_) => {
            tracing::warn!(
                "metrics: no answer from the database within {} s",
                READY_TIMEOUT.as_secs()
            );
            0.0
        }
    };
    let mut out = Exposition(text);
    out.family(
        "musclefeas_database_up",
        "gauge",
        "1 when the database answered this scrape, else 0.",
    );
    out.sample("musclefeas_database_up", &[], up);
    let pool = store.pool_use();
    out.family(
        "musclefeas_db_pool_connections",
        "gauge",
        "This process's pooled database connections, by state.",
    );
    out.sample(
        "musclefeas_db_pool_connections",
        &[("state", "idle")],
        pool.idle.into(),
    );
    let busy = pool.open.saturating_sub(pool.idle);
    out.sample(
        "musclefeas_db_pool_connections",
        &[("state", "in_use")],
        busy.into(),
    );
    out.family(
        "musclefeas_db_pool_max_connections",
        "gauge",
        "This process's bound on pooled connections.",
    );
    out.sample("musclefeas_db_pool_max_connections", &[], pool.max.into());
    ([(header::CONTENT_TYPE, CONTENT_TYPE)], out.0).into_response()
}

/// Jobs, queue and workers, as the database has them now.
async fn database_figures(store: &dyn Store, lease: Duration) -> Result<String, StoreError> {
    let counts = store.job_counts().await?;
    let oldest = store.oldest_queued().await?;
    let workers = store.list_workers().await?;
    let mut out = Exposition(String::new());
    out.family(
        "musclefeas_jobs",
        "gauge",
        "Jobs in the database, by kind and state.",
    );
    for (kind, state, n) in &counts {
        out.sample(
            "musclefeas_jobs",
            &[("kind", kind), ("state", state)],
            *n as f64,
        );
    }
    let queued: u64 = counts
        .iter()
        .filter(|(_, s, _)| s == "queued")
        .map(|c| c.2)
        .sum();
    out.family("musclefeas_queue_depth", "gauge", "Queued jobs.");
    out.sample("musclefeas_queue_depth", &[], queued as f64);
    let age = oldest
        .as_deref()
        .and_then(ms_from_rfc3339)
        .map_or(0.0, |t| (now_ms() - t).max(0) as f64 / 1e3);
    out.family(
        "musclefeas_oldest_queued_job_age_seconds",
        "gauge",
        "Seconds since the job first in the queue was submitted (0: none queued).",
    );
    out.sample("musclefeas_oldest_queued_job_age_seconds", &[], age);
    let alive_ms = lease.as_millis() as i64;
    let alive = workers
        .iter()
        .filter(|w| w.heartbeat_age_ms <= alive_ms)
        .count();
    out.family(
        "musclefeas_workers",
        "gauge",
        "Worker processes that heartbeated in the last hour, by whether alive (within the lease).",
    );
    out.sample("musclefeas_workers", &[("state", "alive")], alive as f64);
    out.sample(
        "musclefeas_workers",
        &[("state", "dead")],
        (workers.len() - alive) as f64,
    );
    out.family(
        "musclefeas_worker_heartbeat_age_seconds",
        "gauge",
        "Seconds since each worker process's last heartbeat, by the database's clock.",
    );
    for w in &workers {
        let labels = [
            ("worker", w.info.id.as_str()),
            ("host", w.info.host.as_str()),
        ];
        out.sample(
            "musclefeas_worker_heartbeat_age_seconds",
            &labels,
            w.heartbeat_age_ms as f64 / 1e3,
        );
    }
    out.family(
        "musclefeas_worker_pieces",
        "gauge",
        "Jobs and chunks each worker process holds.",
    );
    for w in &workers {
        let held = w.current.as_array().map_or(0, Vec::len);
        out.sample(
            "musclefeas_worker_pieces",
            &[("worker", w.info.id.as_str())],
            held as f64,
        );
    }
    Ok(out.0)
}

/// Text exposition being written.
struct Exposition(String);

impl Exposition {
    /// The `# HELP` and `# TYPE` lines of a metric family.
    fn family(&mut self, name: &str, kind: &str, help: &str) {
        let _ = writeln!(self.0, "# HELP {name} {help}\n# TYPE {name} {kind}");
    }

    /// One sample; label values escaped (backslash, quote, line feed).
    fn sample(&mut self, name: &str, labels: &[(&str, &str)], value: f64) {
        self.0.push_str(name);
        if !labels.is_empty() {
            let escaped: Vec<String> = labels
                .iter()
                .map(|(k, v)| {
                    let v = v
                        .replace('\\', "\\\\")
                        .replace('"', "\\\"")
                        .replace('\n', "\\n");
                    format!("{k}=\"{v}\"")
                })
                .collect();
            let _ = write!(self.0, "{{{}}}", escaped.join(","));
        }
        let _ = writeln!(self.0, " {value}");
    }
}
