//! The embedded SQLite store (one machine, one process).
//!
//! WAL journal with `synchronous = FULL`: every commit is fsynced before the
//! client hears "202 accepted", so an accepted job survives power loss, not only a
//! process crash (NORMAL would be safe against crashes but may lose the last
//! commits on power loss). Our write rate (submissions, one heartbeat per worker
//! process per second, results) is far below what FULL costs.
//!
//! Checkpoints (copying the WAL into the database file) run in a background task
//! rather than in the commit that fills the WAL past its threshold: that commit
//! is usually a result's, and copying its ~85 MB took 0.19 s before the job
//! could read `succeeded`.

use std::str::FromStr;
use std::time::Duration;

use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};

use super::sql::{Backend, Dialect};

/// This build's migrations (applied at open, checked by `/readyz`).
static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations/sqlite");

/// Page size of a new database file (an existing one keeps its own). Results
/// are blobs of up to ~100 MB, stored as chains of overflow pages: writing an
/// 85 MB blob with its commit took 0.45 s at SQLite's default of 4 KiB and
/// 0.32 s at 16 KiB (one WAL frame per page); the small rows of jobs and
/// heartbeats cost a 16 KiB frame each instead of 4 KiB.
const PAGE_SIZE: u32 = 16384;

/// How often the background task checkpoints the WAL.
const CHECKPOINT_EVERY: Duration = Duration::from_millis(500);
/// The WAL file is truncated to at most this size after a checkpoint resets it.
const WAL_KEEP_BYTES: u64 = 64 << 20;

pub(crate) struct SqliteStore {
    pool: SqlitePool,
    checkpointer: tokio::task::JoinHandle<()>,
}

impl Drop for SqliteStore {
    fn drop(&mut self) {
        self.checkpointer.abort();
    }
}

impl Backend for SqliteStore {
    type Db = sqlx::Sqlite;
    /// SQLite's spelling. One writer at a time (`BEGIN IMMEDIATE`), so claims need no
    /// row locks; one process owns the file, so leases left at start are stale.
    const DIALECT: Dialect = Dialect {
        now: "CAST(unixepoch('subsec') * 1000 AS INTEGER)",
        skip_locked: "",
        for_update: "",
        begin: "BEGIN IMMEDIATE",
        submit_lock: None,
        empty_blob: "X''",
        next_seq: "(SELECT MAX(seq) + 1 FROM jobs)",
        single_process: true,
        reclaim: Some("PRAGMA incremental_vacuum"),
    };
    fn pool(&self) -> &SqlitePool {
        &self.pool
    }
    fn migrator() -> &'static sqlx::migrate::Migrator {
        &MIGRATOR
    }
}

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
            .foreign_keys(true)
            .pragma("wal_autocheckpoint", "0")
            .pragma("journal_size_limit", WAL_KEEP_BYTES.to_string());
        let pool = SqlitePoolOptions::new()
            .max_connections(max_connections.max(1))
            .connect_with(opts)
            .await?;
        MIGRATOR.run(&pool).await?;
        let checkpointer = tokio::spawn(checkpoint_loop(pool.clone()));
        Ok(SqliteStore { pool, checkpointer })
    }
}

/// Checkpoints the WAL every [`CHECKPOINT_EVERY`]: PASSIVE, so it waits for no
/// reader or writer (frames a reader still needs are copied at a later turn),
/// and is a no-op when the WAL holds nothing new.
async fn checkpoint_loop(pool: SqlitePool) {
    let mut tick = tokio::time::interval(CHECKPOINT_EVERY);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        if let Err(e) = sqlx::query("PRAGMA wal_checkpoint(PASSIVE)")
            .execute(&pool)
            .await
        {
            tracing::warn!(error = %e, "WAL checkpoint failed");
        }
    }
}
