//! The PostgreSQL store: any number of API and worker processes on any number of
//! hosts share one database.
//!
//! Connection pool: each process opens at most `--db-max-connections`
//! (`MUSCLEFEAS_DB_MAX_CONNECTIONS`, default 8) connections, lazily. Size
//! PostgreSQL's `max_connections` (default 100) above the sum over all API and
//! worker processes. A worker needs about two (its claim loop and its heartbeat);
//! an API process about one per concurrent request.

use std::time::Duration;

use sqlx::postgres::{PgConnectOptions, PgConnection, PgPoolOptions};
use sqlx::{Connection, PgPool};

use super::sql::{Backend, Dialect};

/// This build's migrations (applied at open, checked by `/readyz`).
static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations/postgres");

pub(crate) struct PgStore {
    pool: PgPool,
}

impl Backend for PgStore {
    type Db = sqlx::Postgres;
    /// PostgreSQL's spelling: claims lock their row with SKIP LOCKED (see `sql`),
    /// leases run on the database's clock (`mf_now_ms`, migrations/postgres).
    const DIALECT: Dialect = Dialect {
        now: "mf_now_ms()",
        skip_locked: " FOR UPDATE SKIP LOCKED",
        for_update: " FOR UPDATE",
        begin: "BEGIN",
        // The key is "mfsubmit" in ASCII; held until the submit commits.
        submit_lock: Some("SELECT pg_advisory_xact_lock(7883115145758337396)"),
        empty_blob: "''::bytea",
        next_seq: "nextval(pg_get_serial_sequence('jobs', 'seq'))",
        single_process: false,
        // Autovacuum makes deleted rows' space reusable (docs/operations.md).
        reclaim: None,
    };
    fn pool(&self) -> &PgPool {
        &self.pool
    }
    fn migrator() -> &'static sqlx::migrate::Migrator {
        &MIGRATOR
    }
}

/// Bounds on every session of this process, so that no process can hold rows
/// for long, whatever happens to it (SIGSTOP, a VM pause, a swap storm, a
/// half-open TCP connection):
///
/// - `idle_in_transaction_session_timeout`: a session idle inside a transaction
///   (its process stopped between two statements) is ended by the server, which
///   rolls back and releases its row locks. Our transactions run a few
///   statements back to back, in milliseconds.
/// - `lock_timeout`: no statement waits longer than this for a row another
///   session holds; the caller retries later (claims, heartbeats, finishes).
/// - `statement_timeout`: no statement runs longer (the largest is a result
///   insert of a few tens of MB).
/// - `tcp_keepalives_*`: the server notices a vanished client within about 25 s.
///
/// With the default 10 s lease, a job whose worker hangs inside a transaction
/// continues on another worker within about max(lease, 5 s) + one poll.
pub(crate) const SESSION_BOUNDS: [(&str, &str); 6] = [
    ("idle_in_transaction_session_timeout", "5s"),
    ("lock_timeout", "2s"),
    ("statement_timeout", "60s"),
    ("tcp_keepalives_idle", "10"),
    ("tcp_keepalives_interval", "5"),
    ("tcp_keepalives_count", "3"),
];

/// Longest wait for a pooled connection: a request that needs the database
/// while it is unreachable answers 503 after this (`StoreError::is_transient`).
pub(crate) const ACQUIRE_TIMEOUT: Duration = Duration::from_secs(5);

impl PgStore {
    /// Connects to `url` with at most `max_connections` pooled connections (each
    /// under [`SESSION_BOUNDS`]) and migrates the database first, on a connection
    /// of its own without those bounds (sqlx holds an advisory lock while
    /// migrating, so processes starting together wait for each other).
    pub async fn open(url: &str, max_connections: u32) -> Result<Self, super::StoreError> {
        let options: PgConnectOptions = url.parse()?;
        let mut migrating = PgConnection::connect_with(&options).await?;
        MIGRATOR.run(&mut migrating).await?;
        migrating.close().await?;
        // A pooled connection is pinged before use (test_before_acquire), so
        // one the server closed (a restart, an idle timeout) is replaced by a
        // fresh connection instead of failing its first statement.
        let pool = PgPoolOptions::new()
            .max_connections(max_connections.max(1))
            .acquire_timeout(ACQUIRE_TIMEOUT)
            .test_before_acquire(true)
            .connect_with(options.options(SESSION_BOUNDS))
            .await?;
        Ok(PgStore { pool })
    }
}
