//! What an operator asks of the database besides storage: whether it can serve
//! now (`/readyz`), how busy the connection pool is (`/metrics`), and which of
//! its errors are passing (retry) rather than the request's or the data's fault.

use async_trait::async_trait;

use super::error::StoreError;

/// Whether the database can serve this build.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Readiness {
    /// It answers, and every migration this build knows is applied.
    Ready,
    /// It answers, but migrations of this build are missing (another process
    /// is migrating it, or it was restored from an older dump).
    Migrating { applied: u64, expected: u64 },
}

/// Connections of this process's pool.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PoolUse {
    /// Open connections (idle or in use).
    pub open: u32,
    /// Of those, idle.
    pub idle: u32,
    /// The pool's bound (`--db-max-connections`).
    pub max: u32,
}

/// The database's health, as seen by this process.
#[async_trait]
pub trait Health: Send + Sync + 'static {
    /// On a connection of its own, opened for the check (so a database that is
    /// restarting fails it at once rather than after the pool's retries): the
    /// applied migrations against this build's.
    async fn readiness(&self) -> Result<Readiness, StoreError>;
    /// The connection pool right now (no I/O).
    fn pool_use(&self) -> PoolUse;
    /// Jobs by kind and status: (kind, status, count).
    async fn job_counts(&self) -> Result<Vec<(String, String, u64)>, StoreError>;
    /// When the job queued longest ago was created (RFC 3339), if any is queued.
    async fn oldest_queued(&self) -> Result<Option<String>, StoreError>;
}

/// SQLSTATE classes and codes of PostgreSQL errors that pass: the connection
/// was lost (class 08), the server is shutting down or starting (57P01 admin
/// shutdown, 57P02 crash shutdown, 57P03 cannot connect now), too many
/// connections or out of memory (53300, 53200), a transaction that lost a race
/// (40001 serialization failure, 40P01 deadlock), a row lock held too long
/// (55P03, our `lock_timeout`).
const TRANSIENT_SQLSTATES: [&str; 7] = [
    "57P01", "57P02", "57P03", "53300", "53200", "40001", "40P01",
];

impl StoreError {
    /// True for failures that a retry after a pause can cure: the database
    /// unreachable, restarting or busy. False for everything else (a constraint,
    /// corrupt data, a value the database refuses), which retrying would repeat.
    pub(crate) fn is_transient(&self) -> bool {
        match self {
            StoreError::Database(e) => transient_sqlx(e),
            StoreError::Migration(sqlx::migrate::MigrateError::Execute(e)) => transient_sqlx(e),
            _ => false,
        }
    }
}

fn transient_sqlx(e: &sqlx::Error) -> bool {
    use sqlx::Error::*;
    match e {
        Io(_) | Tls(_) | Protocol(_) | PoolTimedOut | WorkerCrashed | BeginFailed => true,
        Database(db) => db.code().is_some_and(|code| transient_code(&code)),
        _ => false,
    }
}

/// A PostgreSQL SQLSTATE (five characters, often all digits: 08006, 40001) or
/// an SQLite result code (a number of at most four digits: SQLITE_BUSY 5 and
/// SQLITE_LOCKED 6, with their extended codes) that passes.
fn transient_code(code: &str) -> bool {
    if code.len() < 5
        && let Ok(n) = code.parse::<u32>()
    {
        return matches!(n & 0xff, 5 | 6);
    }
    code.starts_with("08") || code == "55P03" || TRANSIENT_SQLSTATES.contains(&code)
}

#[cfg(test)]
mod tests {
    use super::transient_code;

    #[test]
    fn outages_and_races_pass_constraints_do_not() {
        for code in [
            "57P01", "57P02", "57P03", "08006", "08001", "40001", "40P01", "55P03", "53300", "5",
            "517", "6",
        ] {
            assert!(transient_code(code), "{code}");
        }
        // unique violation, undefined table, value too long, disk full, SQLITE_CONSTRAINT, SQLITE_CORRUPT.
        for code in ["23505", "42P01", "22001", "53100", "19", "2067", "11"] {
            assert!(!transient_code(code), "{code}");
        }
    }

    #[test]
    fn connection_failures_pass() {
        let reset = std::io::Error::from(std::io::ErrorKind::ConnectionReset);
        assert!(super::StoreError::Database(sqlx::Error::Io(reset)).is_transient());
        assert!(super::StoreError::Database(sqlx::Error::PoolTimedOut).is_transient());
        assert!(!super::StoreError::Database(sqlx::Error::RowNotFound).is_transient());
        assert!(!super::StoreError::Corrupt("status x".into()).is_transient());
    }
}
