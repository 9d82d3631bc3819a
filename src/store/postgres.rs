//! The PostgreSQL store: any number of API and worker processes on any number of
//! hosts share one database.
//!
//! Connection pool: each process opens at most `--db-max-connections`
//! (`MUSCLEFEAS_DB_MAX_CONNECTIONS`, default 8) connections, lazily. Size
//! PostgreSQL's `max_connections` (default 100) above the sum over all API and
//! worker processes. A worker needs about two (its claim loop and its heartbeat);
//! an API process about one per concurrent request.

use std::time::Duration;

use sqlx::PgPool;
use sqlx::postgres::PgPoolOptions;

use super::sql::{Dialect, sql_store};

pub struct PgStore {
    pool: PgPool,
}

/// PostgreSQL's spelling: claims lock their row with SKIP LOCKED (see `sql`),
/// leases run on the database's clock (`mf_now_ms`, migrations/postgres).
const DIALECT: Dialect = Dialect {
    now: "mf_now_ms()",
    skip_locked: " FOR UPDATE SKIP LOCKED",
    for_update: " FOR UPDATE",
    begin: "BEGIN",
    empty_blob: "''::bytea",
    next_seq: "nextval(pg_get_serial_sequence('jobs', 'seq'))",
    single_process: false,
};

impl PgStore {
    /// Connects to `url` with at most `max_connections` pooled connections and
    /// migrates the database (sqlx holds an advisory lock while migrating, so
    /// processes starting together do not race).
    pub async fn open(url: &str, max_connections: u32) -> Result<Self, super::StoreError> {
        let pool = PgPoolOptions::new()
            .max_connections(max_connections.max(1))
            .acquire_timeout(Duration::from_secs(30))
            .connect(url)
            .await?;
        sqlx::migrate!("./migrations/postgres").run(&pool).await?;
        Ok(PgStore { pool })
    }
}

sql_store!(PgStore, sqlx::Postgres, sqlx::postgres::PgRow, DIALECT);
