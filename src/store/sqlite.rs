//! The embedded SQLite store (one machine, one process).
//!
//! WAL journal with `synchronous = FULL`: every commit is fsynced before the
//! client hears "202 accepted", so an accepted job survives power loss, not only a
//! process crash (NORMAL would be safe against crashes but may lose the last
//! commits on power loss). Our write rate (submissions, one heartbeat per worker
//! process per second, results) is far below what FULL costs.

use std::str::FromStr;
use std::time::Duration;

use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};

use super::sql::{Dialect, sql_store};

/// Page size of a new database file (an existing one keeps its own). Results
/// are blobs of up to ~100 MB, stored as chains of overflow pages: writing an
/// 85 MB blob with its commit took 0.45 s at SQLite's default of 4 KiB and
/// 0.32 s at 16 KiB (one WAL frame per page); the small rows of jobs and
/// heartbeats cost a 16 KiB frame each instead of 4 KiB.
const PAGE_SIZE: u32 = 16384;

pub struct SqliteStore {
    pool: SqlitePool,
}

/// SQLite's spelling. One writer at a time (`BEGIN IMMEDIATE`), so claims need no
/// row locks; one process owns the file, so leases left at start are stale.
const DIALECT: Dialect = Dialect {
    now: "CAST(unixepoch('subsec') * 1000 AS INTEGER)",
    skip_locked: "",
    for_update: "",
    begin: "BEGIN IMMEDIATE",
    empty_blob: "X''",
    next_seq: "(SELECT MAX(seq) + 1 FROM jobs)",
    single_process: true,
};

impl SqliteStore {
    /// Opens (creating if needed) the database file at `path` and migrates it;
    /// at most `max_connections` pooled connections (readers; one writes at a time).
    pub async fn open(path: &str, max_connections: u32) -> Result<Self, super::StoreError> {
        let opts = SqliteConnectOptions::from_str(&format!("sqlite://{path}"))?
            .create_if_missing(true)
            .page_size(PAGE_SIZE)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .busy_timeout(Duration::from_secs(10))
            .foreign_keys(true);
        let pool = SqlitePoolOptions::new()
            .max_connections(max_connections.max(1))
            .connect_with(opts)
            .await?;
        sqlx::migrate!("./migrations/sqlite").run(&pool).await?;
        Ok(SqliteStore { pool })
    }
}

sql_store!(SqliteStore, sqlx::Sqlite, sqlx::sqlite::SqliteRow, DIALECT);
