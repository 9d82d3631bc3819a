//! The state every handler shares: the edge's configuration, the store, the
//! job runner, authentication (the token latch and per-user request rates) and
//! the submission and read slots.

use std::sync::Arc;
use std::time::Duration;

use super::auth::Access;
use super::guard::HostPolicy;
use super::reads::Reads;
use super::submissions::Submissions;
use crate::jobs::runner::Runner;
use crate::store::Store;

/// Limits and options of the HTTP edge.
#[derive(Debug, Clone)]
pub struct ApiConfig {
    /// Largest accepted request body (bytes).
    pub max_body_bytes: usize,
    /// Requests slower than this are answered 408.
    pub request_timeout: Duration,
    /// Most queued jobs before submissions get 429.
    pub max_queued_jobs: u64,
    /// Origins allowed by CORS (the dashboard's); empty: no CORS headers.
    pub cors_origins: Vec<String>,
    /// The `Host` names requests may carry (`guard`).
    pub allowed_hosts: HostPolicy,
    /// A worker whose last heartbeat is older than this is reported dead (the
    /// deployment's lease: after it, its work goes to others).
    pub worker_lease: Duration,
    /// Bytes a limited user may hold (`store::Usage`); 0: no quota.
    pub max_user_bytes: u64,
}

impl Default for ApiConfig {
    fn default() -> Self {
        ApiConfig {
            max_body_bytes: 16 * 1024 * 1024,
            request_timeout: Duration::from_secs(60),
            max_queued_jobs: 1000,
            cors_origins: vec![],
            allowed_hosts: HostPolicy::Any,
            worker_lease: Duration::from_secs(10),
            max_user_bytes: 0,
        }
    }
}

/// Shared state of every handler.
#[derive(Clone)]
pub struct AppState(pub Arc<App>);

pub struct App {
    pub store: Arc<dyn Store>,
    pub runner: Arc<Runner>,
    pub config: ApiConfig,
    pub access: Arc<Access>,
    pub submissions: Submissions,
    pub reads: Reads,
}

impl std::ops::Deref for AppState {
    type Target = App;
    fn deref(&self) -> &App {
        &self.0
    }
}
