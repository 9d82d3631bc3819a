//! The embedded SQLite store.
//!
//! WAL journal with `synchronous = FULL`: every commit is fsynced before the
//! client hears "202 accepted", so an accepted job survives power loss, not only a
//! process crash (NORMAL would be safe against crashes but may lose the last
//! commits on power loss). Our write rate (submissions, one progress write per
//! running job per second, results) is far below what FULL costs.

use std::str::FromStr;
use std::time::Duration;

use async_trait::async_trait;
use serde_json::Value;
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteRow, SqliteSynchronous,
};
use sqlx::{AssertSqlSafe, Row, SqlitePool};

use super::{DocKind, Document, JobRecord, JobStatus, Store, StoreError, Submitted, now_rfc3339};

pub struct SqliteStore {
    pool: SqlitePool,
}

impl From<sqlx::Error> for StoreError {
    fn from(e: sqlx::Error) -> Self {
        StoreError::Database(e.to_string())
    }
}

impl From<sqlx::migrate::MigrateError> for StoreError {
    fn from(e: sqlx::migrate::MigrateError) -> Self {
        StoreError::Database(format!("migration failed: {e}"))
    }
}

/// `SELECT <job columns> FROM jobs <tail>`; `tail` is always a literal.
fn job_sql(tail: &'static str) -> AssertSqlSafe<String> {
    AssertSqlSafe(format!("SELECT {JOB_COLUMNS} FROM jobs {tail}"))
}

const JOB_COLUMNS: &str =
    "id, kind, params, status, done, total, error, attempts, created_at, started_at, finished_at";

impl SqliteStore {
    /// Opens (creating if needed) the database file at `path` and migrates it.
    pub async fn open(path: &str) -> Result<Self, StoreError> {
        let opts = SqliteConnectOptions::from_str(&format!("sqlite://{path}"))?
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .busy_timeout(Duration::from_secs(10))
            .foreign_keys(true);
        let pool = SqlitePoolOptions::new()
            .max_connections(8)
            .connect_with(opts)
            .await?;
        sqlx::migrate!("./migrations/sqlite").run(&pool).await?;
        Ok(SqliteStore { pool })
    }

    fn job_from_row(row: &SqliteRow) -> Result<JobRecord, StoreError> {
        let status: String = row.try_get("status")?;
        let params: String = row.try_get("params")?;
        Ok(JobRecord {
            id: row.try_get("id")?,
            kind: row.try_get("kind")?,
            params: serde_json::from_str(&params)
                .map_err(|e| StoreError::Corrupt(e.to_string()))?,
            status: JobStatus::parse(&status)
                .ok_or_else(|| StoreError::Corrupt(format!("status {status}")))?,
            done: row.try_get::<i64, _>("done")? as u64,
            total: row.try_get::<i64, _>("total")? as u64,
            error: row.try_get("error")?,
            attempts: row.try_get::<i64, _>("attempts")? as u32,
            created_at: row.try_get("created_at")?,
            started_at: row.try_get("started_at")?,
            finished_at: row.try_get("finished_at")?,
        })
    }

    fn doc_from_row(kind: DocKind, row: &SqliteRow) -> Result<Document, StoreError> {
        let summary: String = row.try_get("summary")?;
        Ok(Document {
            id: row.try_get("id")?,
            kind,
            name: row.try_get("name")?,
            summary: serde_json::from_str(&summary)
                .map_err(|e| StoreError::Corrupt(e.to_string()))?,
            body: row.try_get("body")?,
            created_at: row.try_get("created_at")?,
        })
    }
}

#[async_trait]
impl Store for SqliteStore {
    async fn put_document(&self, doc: &Document) -> Result<bool, StoreError> {
        let r = sqlx::query(
            "INSERT OR IGNORE INTO documents (id, kind, name, summary, body, created_at) VALUES (?, ?, ?, ?, ?, ?)",
        )
        .bind(&doc.id)
        .bind(doc.kind.as_str())
        .bind(&doc.name)
        .bind(doc.summary.to_string())
        .bind(&doc.body)
        .bind(&doc.created_at)
        .execute(&self.pool)
        .await?;
        Ok(r.rows_affected() == 1)
    }

    async fn get_document(&self, kind: DocKind, id: &str) -> Result<Option<Document>, StoreError> {
        let row = sqlx::query("SELECT * FROM documents WHERE kind = ? AND id = ?")
            .bind(kind.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        row.map(|r| Self::doc_from_row(kind, &r)).transpose()
    }

    async fn list_documents(&self, kind: DocKind) -> Result<Vec<Document>, StoreError> {
        let rows = sqlx::query(
            "SELECT id, name, summary, X'' AS body, created_at FROM documents WHERE kind = ? ORDER BY created_at, id",
        )
        .bind(kind.as_str())
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(|r| Self::doc_from_row(kind, r)).collect()
    }

    async fn submit_job(
        &self,
        id: &str,
        kind: &str,
        params: &Value,
        max_queued: u64,
    ) -> Result<Option<Submitted>, StoreError> {
        // BEGIN IMMEDIATE: the check-then-insert must not interleave with another submit.
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let existing = sqlx::query(job_sql("WHERE id = ?"))
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?
            .map(|r| Self::job_from_row(&r))
            .transpose()?;
        if let Some(job) = &existing
            && !matches!(job.status, JobStatus::Failed | JobStatus::Cancelled)
        {
            tx.commit().await?;
            return Ok(Some(Submitted::Existing(job.clone())));
        }
        let queued: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE status = 'queued'")
            .fetch_one(&mut *tx)
            .await?;
        if queued as u64 >= max_queued {
            return Ok(None);
        }
        let now = now_rfc3339();
        if existing.is_some() {
            // Retry a failed or cancelled job; it goes to the back of the queue.
            sqlx::query(
                "UPDATE jobs SET status = 'queued', done = 0, total = 0, error = NULL, started_at = NULL, \
                 finished_at = NULL, created_at = ?, seq = (SELECT MAX(seq) + 1 FROM jobs) WHERE id = ?",
            )
            .bind(&now)
            .bind(id)
            .execute(&mut *tx)
            .await?;
        } else {
            sqlx::query("INSERT INTO jobs (id, kind, params, status, created_at) VALUES (?, ?, ?, 'queued', ?)")
                .bind(id)
                .bind(kind)
                .bind(params.to_string())
                .bind(&now)
                .execute(&mut *tx)
                .await?;
        }
        let job = sqlx::query(job_sql("WHERE id = ?"))
            .bind(id)
            .fetch_one(&mut *tx)
            .await?;
        let job = Self::job_from_row(&job)?;
        tx.commit().await?;
        Ok(Some(Submitted::Queued(job)))
    }

    async fn get_job(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        sqlx::query(job_sql("WHERE id = ?"))
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .map(|r| Self::job_from_row(&r))
            .transpose()
    }

    async fn list_jobs(
        &self,
        status: Option<JobStatus>,
        limit: u32,
    ) -> Result<Vec<JobRecord>, StoreError> {
        let rows = match status {
            Some(s) => {
                sqlx::query(job_sql("WHERE status = ? ORDER BY seq DESC LIMIT ?"))
                    .bind(s.as_str())
                    .bind(limit as i64)
                    .fetch_all(&self.pool)
                    .await?
            }
            None => {
                sqlx::query(job_sql("ORDER BY seq DESC LIMIT ?"))
                    .bind(limit as i64)
                    .fetch_all(&self.pool)
                    .await?
            }
        };
        rows.iter().map(Self::job_from_row).collect()
    }

    async fn claim_job(&self) -> Result<Option<JobRecord>, StoreError> {
        let row = sqlx::query(AssertSqlSafe(format!(
            "UPDATE jobs SET status = 'running', started_at = ?, attempts = attempts + 1 \
             WHERE seq = (SELECT seq FROM jobs WHERE status = 'queued' ORDER BY seq LIMIT 1) \
             RETURNING {JOB_COLUMNS}"
        )))
        .bind(now_rfc3339())
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| Self::job_from_row(&r)).transpose()
    }

    async fn set_progress(&self, id: &str, done: u64, total: u64) -> Result<(), StoreError> {
        sqlx::query("UPDATE jobs SET done = ?, total = ? WHERE id = ? AND status = 'running'")
            .bind(done as i64)
            .bind(total as i64)
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn finish_job(&self, id: &str, encoding: &str, result: &[u8]) -> Result<(), StoreError> {
        let mut tx = self.pool.begin().await?;
        let now = now_rfc3339();
        let r = sqlx::query(
            "UPDATE jobs SET status = 'succeeded', done = total, finished_at = ? WHERE id = ? AND status = 'running'",
        )
        .bind(&now)
        .bind(id)
        .execute(&mut *tx)
        .await?;
        if r.rows_affected() == 1 {
            sqlx::query("INSERT OR REPLACE INTO results (job_id, encoding, body, created_at) VALUES (?, ?, ?, ?)")
                .bind(id)
                .bind(encoding)
                .bind(result)
                .bind(&now)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(())
    }

    async fn fail_job(&self, id: &str, error: &str) -> Result<(), StoreError> {
        sqlx::query("UPDATE jobs SET status = 'failed', error = ?, finished_at = ? WHERE id = ? AND status = 'running'")
            .bind(error)
            .bind(now_rfc3339())
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn cancel_job(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        sqlx::query(
            "UPDATE jobs SET status = 'cancelled', finished_at = ? WHERE id = ? AND status IN ('queued', 'running')",
        )
        .bind(now_rfc3339())
        .bind(id)
        .execute(&self.pool)
        .await?;
        self.get_job(id).await
    }

    async fn requeue_job(&self, id: &str) -> Result<(), StoreError> {
        sqlx::query("UPDATE jobs SET status = 'queued', started_at = NULL WHERE id = ? AND status = 'running'")
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn recover_running(&self) -> Result<u64, StoreError> {
        let r = sqlx::query(
            "UPDATE jobs SET status = 'queued', started_at = NULL WHERE status = 'running'",
        )
        .execute(&self.pool)
        .await?;
        Ok(r.rows_affected())
    }

    async fn get_result(&self, job_id: &str) -> Result<Option<(String, Vec<u8>)>, StoreError> {
        let row = sqlx::query("SELECT encoding, body FROM results WHERE job_id = ?")
            .bind(job_id)
            .fetch_optional(&self.pool)
            .await?;
        Ok(match row {
            Some(r) => Some((r.try_get("encoding")?, r.try_get("body")?)),
            None => None,
        })
    }

    async fn count_jobs(&self, status: JobStatus) -> Result<u64, StoreError> {
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE status = ?")
            .bind(status.as_str())
            .fetch_one(&self.pool)
            .await?;
        Ok(n as u64)
    }
}
