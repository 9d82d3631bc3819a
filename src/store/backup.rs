//! `musclefeas backup` and `musclefeas restore` (docs/operations.md).
//!
//! SQLite: `VACUUM INTO` writes a consistent snapshot of the database while the
//! server runs (it reads in one transaction; in WAL mode writers go on), compact
//! (free pages are not copied). It is written beside the target and renamed
//! into place once synced, so a file at the target is always a whole backup.
//! Restore checks the file (`PRAGMA quick_check`, a musclefeas schema) and
//! copies it to a database path that does not exist yet; the next `serve`
//! migrates it forward.
//!
//! PostgreSQL: `pg_dump --format=custom --compress=0` (a consistent snapshot,
//! online) and `pg_restore` into an empty database, the client tools' own.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use sqlx::Connection;
use sqlx::sqlite::{SqliteConnectOptions, SqliteConnection};

/// Whether a database URL names PostgreSQL (else: a SQLite file path).
pub(crate) fn is_postgres(database: &str) -> bool {
    database.starts_with("postgres://") || database.starts_with("postgresql://")
}

/// Writes a backup of `database` to `to` (which must not exist); returns its size in bytes.
pub async fn backup(database: &str, to: &Path) -> Result<u64, String> {
    if to.exists() {
        return Err(format!("--to: {} exists; choose a new file", to.display()));
    }
    let partial = sibling(to, "partial");
    let _ = std::fs::remove_file(&partial);
    if is_postgres(database) {
        run_tool(
            "pg_dump",
            &[
                "--format=custom",
                // Results are zstd frames already: zlib (the default, level 6)
                // only wins back bytea's hex text, at 5x the time (a 100,000-
                // direction sweep: 21 s for 97 MB against 4.0 s for 173 MB).
                "--compress=0",
                "--no-owner",
                &format!("--file={}", partial.display()),
                &format!("--dbname={database}"),
            ],
        )?;
    } else {
        if !Path::new(database).exists() {
            return Err(format!("--database: no SQLite file at {database}"));
        }
        let mut c = connect(database, false).await?;
        sqlx::query("VACUUM INTO $1")
            .bind(partial.to_string_lossy().into_owned())
            .execute(&mut c)
            .await
            .map_err(|e| format!("VACUUM INTO {}: {e}", partial.display()))?;
        c.close().await.map_err(|e| e.to_string())?;
    }
    publish(&partial, to)
}

/// Restores the backup `from` into `database`: a SQLite path that must not
/// exist yet, or an empty PostgreSQL database. Returns the bytes restored.
pub async fn restore(from: &Path, database: &str) -> Result<u64, String> {
    if !from.is_file() {
        return Err(format!("--from: no backup file at {}", from.display()));
    }
    let size = std::fs::metadata(from).map_err(|e| e.to_string())?.len();
    if is_postgres(database) {
        run_tool(
            "pg_restore",
            &[
                "--no-owner",
                "--exit-on-error",
                "--single-transaction",
                &format!("--dbname={database}"),
                &from.to_string_lossy(),
            ],
        )?;
        return Ok(size);
    }
    let target = Path::new(database);
    for p in [target.to_path_buf(), sibling(target, "wal")] {
        if p.exists() {
            return Err(format!(
                "--database: {} exists; restore into a new path (stop the server and move the old file away first)",
                p.display()
            ));
        }
    }
    check_sqlite_backup(from).await?;
    let partial = sibling(target, "partial");
    std::fs::copy(from, &partial)
        .map_err(|e| format!("copying {} to {}: {e}", from.display(), partial.display()))?;
    publish(&partial, target)
}

/// The backup opens, passes `PRAGMA quick_check` and holds musclefeas tables.
async fn check_sqlite_backup(path: &Path) -> Result<(), String> {
    let bad = |why: String| {
        format!(
            "--from: {} is not a musclefeas backup: {why}",
            path.display()
        )
    };
    let mut c = connect(&path.to_string_lossy(), true).await.map_err(bad)?;
    let check: String = sqlx::query_scalar("PRAGMA quick_check")
        .fetch_one(&mut c)
        .await
        .map_err(|e| bad(e.to_string()))?;
    if check != "ok" {
        return Err(bad(format!("quick_check: {check}")));
    }
    let tables: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' \
         AND name IN ('_sqlx_migrations', 'jobs', 'results', 'documents')",
    )
    .fetch_one(&mut c)
    .await
    .map_err(|e| bad(e.to_string()))?;
    c.close().await.map_err(|e| e.to_string())?;
    if tables != 4 {
        return Err(bad("it lacks the jobs, results or documents tables".into()));
    }
    Ok(())
}

async fn connect(path: &str, read_only: bool) -> Result<SqliteConnection, String> {
    let opts = SqliteConnectOptions::from_str(&format!("sqlite://{path}"))
        .map_err(|e| e.to_string())?
        .read_only(read_only)
        .busy_timeout(std::time::Duration::from_secs(10));
    SqliteConnection::connect_with(&opts)
        .await
        .map_err(|e| format!("opening {path}: {e}"))
}

/// `path` with `.suffix` appended.
fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(format!(".{suffix}"));
    PathBuf::from(s)
}

/// Syncs `partial` and renames it to `to` (then syncs the directory): a
/// crash leaves either no file at `to` or the whole one. Returns its size.
fn publish(partial: &Path, to: &Path) -> Result<u64, String> {
    let io = |e: std::io::Error| format!("writing {}: {e}", to.display());
    let f = std::fs::File::open(partial).map_err(io)?;
    f.sync_all().map_err(io)?;
    let size = f.metadata().map_err(io)?.len();
    std::fs::rename(partial, to).map_err(io)?;
    if let Some(dir) = to.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(io)?;
    }
    Ok(size)
}

/// Runs a PostgreSQL client tool; its stderr is the error when it fails.
fn run_tool(tool: &str, args: &[&str]) -> Result<(), String> {
    let out = std::process::Command::new(tool)
        .args(args)
        .output()
        .map_err(|e| {
            format!("running {tool}: {e} (install the PostgreSQL client tools of the server's major version)")
        })?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{tool} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}
