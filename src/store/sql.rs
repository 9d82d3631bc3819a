//! The SQL both backends run: `sql_store!` implements `Store` for a backend from
//! one body, with the few dialect differences (clock, row locks, transaction
//! start) filled in from its `Dialect`. sqlx binds `$1, $2, ...` by number on
//! SQLite as on PostgreSQL, so the statements are the same text.
//!
//! Claiming: the claim statements pick the oldest candidate row in a subquery
//! with `FOR UPDATE SKIP LOCKED` on PostgreSQL, so concurrent claimers never
//! wait on, nor take, a row another claimer is taking: each gets a different row
//! or none (a plain `FOR UPDATE` would serialise every claimer on the head of the
//! queue; no lock at all would hand one row to two workers). SQLite has one
//! writer at a time; its write transactions start with `BEGIN IMMEDIATE`, which
//! gives the same guarantee.

use super::StoreError;

/// How a backend spells what differs.
pub(super) struct Dialect {
    /// The current Unix time in milliseconds, as an SQL expression. On
    /// PostgreSQL the database's clock, so hosts with skewed clocks agree on
    /// whose lease expired.
    pub now: &'static str,
    /// Appended to claim subqueries: PostgreSQL ` FOR UPDATE SKIP LOCKED`.
    pub skip_locked: &'static str,
    /// Appended to a read that must lock its row until commit: ` FOR UPDATE`.
    pub for_update: &'static str,
    /// Starts a transaction that writes after reading.
    pub begin: &'static str,
    /// An empty byte string literal.
    pub empty_blob: &'static str,
    /// The next FIFO position of a job.
    pub next_seq: &'static str,
    /// One process owns the database (SQLite): leases left at start are stale.
    pub single_process: bool,
}

/// The job columns, in `JobRecord` order.
pub(super) const JOB_COLUMNS: &str =
    "id, kind, params, status, done, total, error, attempts, created_at, started_at, finished_at";

impl Dialect {
    /// A statement from a literal template with `{now}`, `{skip_locked}`,
    /// `{for_update}`, `{empty_blob}`, `{next_seq}` and `{jobs}` (the job
    /// columns) filled in. Templates are literals, so the result is SQL-safe.
    pub fn sql(&self, template: &'static str) -> sqlx::AssertSqlSafe<String> {
        sqlx::AssertSqlSafe(
            template
                .replace("{now}", self.now)
                .replace("{skip_locked}", self.skip_locked)
                .replace("{for_update}", self.for_update)
                .replace("{empty_blob}", self.empty_blob)
                .replace("{next_seq}", self.next_seq)
                .replace("{jobs}", JOB_COLUMNS),
        )
    }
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

/// Milliseconds of a lease, as bound to SQL.
pub(super) fn lease_ms(lease: std::time::Duration) -> i64 {
    lease.as_millis().min(i64::MAX as u128) as i64
}

/// Parses stored JSON text.
pub(super) fn json(text: &str) -> Result<serde_json::Value, StoreError> {
    serde_json::from_str(text).map_err(|e| StoreError::Corrupt(e.to_string()))
}

/// Implements `Store` for `$store` (a struct with a `pool` field) whose rows are
/// `$row` of database `$db`, with the SQL of `$d` (a `Dialect`).
macro_rules! sql_store {
    ($store:ident, $db:ty, $row:ty, $d:expr) => {
        use sqlx::Row as _;
        use $crate::store::sql::{json, lease_ms};
        use $crate::store::{
            ChunkFinished, ChunkPlan, ChunkRecord, DocKind, Document, Held, JobRecord, JobStatus,
            Store, StoreError, Submitted, Work, WorkerInfo, WorkerRecord, now_rfc3339,
        };

        impl $store {
            fn job_from_row(row: &$row) -> Result<JobRecord, StoreError> {
                let status: String = row.try_get("status")?;
                let params: String = row.try_get("params")?;
                Ok(JobRecord {
                    id: row.try_get("id")?,
                    kind: row.try_get("kind")?,
                    params: json(&params)?,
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

            fn doc_from_row(kind: DocKind, row: &$row) -> Result<Document, StoreError> {
                let summary: String = row.try_get("summary")?;
                Ok(Document {
                    id: row.try_get("id")?,
                    kind,
                    name: row.try_get("name")?,
                    summary: json(&summary)?,
                    body: row.try_get("body")?,
                    created_at: row.try_get("created_at")?,
                })
            }

            fn chunk_from_row(row: &$row) -> Result<ChunkRecord, StoreError> {
                Ok(ChunkRecord {
                    job_id: row.try_get("job_id")?,
                    index: row.try_get::<i64, _>("idx")? as u32,
                    start: row.try_get::<i64, _>("start_dir")? as u64,
                    end: row.try_get::<i64, _>("end_dir")? as u64,
                })
            }

            /// A split job's progress: the sum of its chunks'.
            async fn sum_chunk_progress<'c, E: sqlx::Executor<'c, Database = $db>>(
                &self,
                ex: E,
                job_id: &str,
            ) -> Result<(), StoreError> {
                sqlx::query(
                    "UPDATE jobs SET done = (SELECT CAST(COALESCE(SUM(done), 0) AS BIGINT) \
                     FROM job_chunks WHERE job_id = $1) WHERE id = $1 AND status = 'running'",
                )
                .bind(job_id.to_string())
                .execute(ex)
                .await?;
                Ok(())
            }
        }

        #[async_trait::async_trait]
        impl Store for $store {
            async fn put_document(&self, doc: &Document) -> Result<bool, StoreError> {
                let r = sqlx::query(
                    "INSERT INTO documents (id, kind, name, summary, body, created_at) \
                     VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (id) DO NOTHING",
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

            async fn get_document(
                &self,
                kind: DocKind,
                id: &str,
            ) -> Result<Option<Document>, StoreError> {
                let row = sqlx::query(
                    "SELECT id, name, summary, body, created_at FROM documents WHERE kind = $1 AND id = $2",
                )
                .bind(kind.as_str())
                .bind(id)
                .fetch_optional(&self.pool)
                .await?;
                row.map(|r| Self::doc_from_row(kind, &r)).transpose()
            }

            async fn list_documents(&self, kind: DocKind) -> Result<Vec<Document>, StoreError> {
                let rows = sqlx::query($d.sql(
                    "SELECT id, name, summary, {empty_blob} AS body, created_at FROM documents \
                     WHERE kind = $1 ORDER BY created_at, id",
                ))
                .bind(kind.as_str())
                .fetch_all(&self.pool)
                .await?;
                rows.iter().map(|r| Self::doc_from_row(kind, r)).collect()
            }

            async fn submit_job(
                &self,
                id: &str,
                kind: &str,
                params: &serde_json::Value,
                max_queued: u64,
            ) -> Result<Option<Submitted>, StoreError> {
                // The check-then-insert must not interleave with another submit
                // (BEGIN IMMEDIATE on SQLite; the row lock and the unique id on
                // PostgreSQL).
                let mut tx = self.pool.begin_with($d.begin).await?;
                let existing = sqlx::query($d.sql("SELECT {jobs} FROM jobs WHERE id = $1{for_update}"))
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
                let queued: i64 =
                    sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE status = 'queued'")
                        .fetch_one(&mut *tx)
                        .await?;
                if queued as u64 >= max_queued {
                    return Ok(None);
                }
                let now = now_rfc3339();
                if existing.is_some() {
                    // Retry a failed or cancelled job; it goes to the back of the queue.
                    sqlx::query("DELETE FROM job_chunks WHERE job_id = $1")
                        .bind(id)
                        .execute(&mut *tx)
                        .await?;
                    sqlx::query($d.sql(
                        "UPDATE jobs SET status = 'queued', done = 0, total = 0, error = NULL, \
                         started_at = NULL, finished_at = NULL, created_at = $1, seq = {next_seq}, \
                         worker_id = NULL, lease_until = NULL, n_chunks = 0 WHERE id = $2",
                    ))
                    .bind(&now)
                    .bind(id)
                    .execute(&mut *tx)
                    .await?;
                } else {
                    let r = sqlx::query(
                        "INSERT INTO jobs (id, kind, params, status, created_at) \
                         VALUES ($1, $2, $3, 'queued', $4) ON CONFLICT (id) DO NOTHING",
                    )
                    .bind(id)
                    .bind(kind)
                    .bind(params.to_string())
                    .bind(&now)
                    .execute(&mut *tx)
                    .await?;
                    if r.rows_affected() == 0 {
                        // Another API process inserted it a moment ago: join it.
                        tx.commit().await?;
                        return Ok(self.get_job(id).await?.map(Submitted::Existing));
                    }
                }
                let job = sqlx::query($d.sql("SELECT {jobs} FROM jobs WHERE id = $1"))
                    .bind(id)
                    .fetch_one(&mut *tx)
                    .await?;
                let job = Self::job_from_row(&job)?;
                tx.commit().await?;
                Ok(Some(Submitted::Queued(job)))
            }

            async fn get_job(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
                sqlx::query($d.sql("SELECT {jobs} FROM jobs WHERE id = $1"))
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
                let rows = sqlx::query($d.sql(
                    "SELECT {jobs} FROM jobs WHERE ($1 IS NULL OR status = $1) ORDER BY seq DESC LIMIT $2",
                ))
                .bind(status.map(JobStatus::as_str))
                .bind(limit as i64)
                .fetch_all(&self.pool)
                .await?;
                rows.iter().map(Self::job_from_row).collect()
            }

            async fn claim(
                &self,
                worker: &str,
                lease: std::time::Duration,
            ) -> Result<Option<Work>, StoreError> {
                let lease = lease_ms(lease);
                let mut tx = self.pool.begin_with($d.begin).await?;
                // 1. A chunk of a running split job: started jobs finish first.
                let chunk = sqlx::query($d.sql(
                    "UPDATE job_chunks SET status = 'running', worker_id = $1, lease_until = {now} + $2, \
                     attempts = attempts + 1, done = 0 \
                     WHERE (job_id, idx) = (SELECT c.job_id, c.idx FROM job_chunks c \
                       WHERE (c.status = 'queued' OR (c.status = 'running' AND c.lease_until < {now})) \
                       AND EXISTS (SELECT 1 FROM jobs j WHERE j.id = c.job_id AND j.status = 'running') \
                       ORDER BY (SELECT j.seq FROM jobs j WHERE j.id = c.job_id), c.idx LIMIT 1{skip_locked}) \
                     RETURNING job_id, idx, start_dir, end_dir, attempts",
                ))
                .bind(worker)
                .bind(lease)
                .fetch_optional(&mut *tx)
                .await?;
                if let Some(row) = chunk {
                    let chunk = Self::chunk_from_row(&row)?;
                    // A split job's attempts: those of its most retried chunk.
                    sqlx::query(
                        "UPDATE jobs SET attempts = CASE WHEN attempts < $1 THEN $1 ELSE attempts END WHERE id = $2",
                    )
                    .bind(row.try_get::<i64, _>("attempts")?)
                    .bind(&chunk.job_id)
                    .execute(&mut *tx)
                    .await?;
                    let job = sqlx::query($d.sql("SELECT {jobs} FROM jobs WHERE id = $1"))
                        .bind(&chunk.job_id)
                        .fetch_one(&mut *tx)
                        .await?;
                    let job = Self::job_from_row(&job)?;
                    tx.commit().await?;
                    return Ok(Some(Work::Chunk(job, chunk)));
                }
                // 2. A job whose holder's lease expired: run it again, or merge its chunks.
                let taken = sqlx::query($d.sql(
                    "UPDATE jobs SET worker_id = $1, lease_until = {now} + $2, \
                     attempts = attempts + CASE WHEN n_chunks = 0 THEN 1 ELSE 0 END \
                     WHERE seq = (SELECT seq FROM jobs WHERE status = 'running' AND lease_until < {now} \
                       ORDER BY seq LIMIT 1{skip_locked}) \
                     RETURNING {jobs}, n_chunks",
                ))
                .bind(worker)
                .bind(lease)
                .fetch_optional(&mut *tx)
                .await?;
                if let Some(row) = taken {
                    let job = Self::job_from_row(&row)?;
                    let split = row.try_get::<i64, _>("n_chunks")? > 0;
                    tx.commit().await?;
                    return Ok(Some(if split { Work::Merge(job) } else { Work::Job(job) }));
                }
                // 3. The oldest queued job.
                let queued = sqlx::query($d.sql(
                    "UPDATE jobs SET status = 'running', started_at = $3, attempts = attempts + 1, \
                     worker_id = $1, lease_until = {now} + $2 \
                     WHERE seq = (SELECT seq FROM jobs WHERE status = 'queued' ORDER BY seq LIMIT 1{skip_locked}) \
                     RETURNING {jobs}",
                ))
                .bind(worker)
                .bind(lease)
                .bind(now_rfc3339())
                .fetch_optional(&mut *tx)
                .await?;
                let work = queued.map(|r| Self::job_from_row(&r)).transpose()?.map(Work::Job);
                tx.commit().await?;
                Ok(work)
            }

            async fn plan_chunks(
                &self,
                job_id: &str,
                worker: &str,
                chunks: &[ChunkPlan],
            ) -> Result<bool, StoreError> {
                let mut tx = self.pool.begin_with($d.begin).await?;
                let total: u64 = chunks.iter().map(|c| c.units).sum();
                let r = sqlx::query(
                    "UPDATE jobs SET n_chunks = $1, total = $2, done = 0, worker_id = NULL, lease_until = NULL \
                     WHERE id = $3 AND worker_id = $4 AND status = 'running'",
                )
                .bind(chunks.len() as i64)
                .bind(total as i64)
                .bind(job_id)
                .bind(worker)
                .execute(&mut *tx)
                .await?;
                if r.rows_affected() != 1 {
                    return Ok(false);
                }
                sqlx::query("DELETE FROM job_chunks WHERE job_id = $1")
                    .bind(job_id)
                    .execute(&mut *tx)
                    .await?;
                for (i, c) in chunks.iter().enumerate() {
                    sqlx::query(
                        "INSERT INTO job_chunks (job_id, idx, start_dir, end_dir, units, status) \
                         VALUES ($1, $2, $3, $4, $5, 'queued')",
                    )
                    .bind(job_id)
                    .bind(i as i64)
                    .bind(c.start as i64)
                    .bind(c.end as i64)
                    .bind(c.units as i64)
                    .execute(&mut *tx)
                    .await?;
                }
                tx.commit().await?;
                Ok(true)
            }

            async fn heartbeat(
                &self,
                worker: &WorkerInfo,
                lease: std::time::Duration,
                held: &[Held],
            ) -> Result<Vec<bool>, StoreError> {
                let lease = lease_ms(lease);
                let mut alive = Vec::with_capacity(held.len());
                for h in held {
                    let (done, total) = match h.progress {
                        Some((d, t)) => (Some(d as i64), Some(t as i64)),
                        None => (None, None),
                    };
                    let r = match h.chunk {
                        Some(idx) => {
                            sqlx::query($d.sql(
                                "UPDATE job_chunks SET lease_until = {now} + $1, done = COALESCE($2, done) \
                                 WHERE job_id = $3 AND idx = $4 AND worker_id = $5 AND status = 'running' \
                                 AND EXISTS (SELECT 1 FROM jobs WHERE id = $3 AND status = 'running')",
                            ))
                            .bind(lease)
                            .bind(done)
                            .bind(&h.job_id)
                            .bind(idx as i64)
                            .bind(&worker.id)
                            .execute(&self.pool)
                            .await?
                        }
                        None => {
                            sqlx::query($d.sql(
                                "UPDATE jobs SET lease_until = {now} + $1, done = COALESCE($2, done), \
                                 total = COALESCE($3, total) \
                                 WHERE id = $4 AND worker_id = $5 AND status = 'running'",
                            ))
                            .bind(lease)
                            .bind(done)
                            .bind(total)
                            .bind(&h.job_id)
                            .bind(&worker.id)
                            .execute(&self.pool)
                            .await?
                        }
                    };
                    let ok = r.rows_affected() == 1;
                    if ok && h.chunk.is_some() {
                        self.sum_chunk_progress(&self.pool, &h.job_id).await?;
                    }
                    alive.push(ok);
                }
                let current: Vec<serde_json::Value> = held
                    .iter()
                    .map(|h| serde_json::json!({"job": h.job_id, "chunk": h.chunk}))
                    .collect();
                sqlx::query($d.sql(
                    "INSERT INTO workers (id, host, pid, started_at, last_heartbeat, current) \
                     VALUES ($1, $2, $3, $4, {now}, $5) ON CONFLICT (id) DO UPDATE \
                     SET last_heartbeat = excluded.last_heartbeat, current = excluded.current",
                ))
                .bind(&worker.id)
                .bind(&worker.host)
                .bind(i64::from(worker.pid))
                .bind(worker.started_at_ms)
                .bind(serde_json::Value::from(current).to_string())
                .execute(&self.pool)
                .await?;
                // Workers silent for a day are gone for good (killed, host lost).
                sqlx::query($d.sql("DELETE FROM workers WHERE last_heartbeat < {now} - 86400000"))
                    .execute(&self.pool)
                    .await?;
                Ok(alive)
            }

            async fn finish_chunk(
                &self,
                chunk: &ChunkRecord,
                worker: &str,
                lease: std::time::Duration,
                result: &[u8],
            ) -> Result<ChunkFinished, StoreError> {
                let mut tx = self.pool.begin_with($d.begin).await?;
                let r = sqlx::query(
                    "UPDATE job_chunks SET status = 'done', result = $1, done = units, worker_id = NULL, \
                     lease_until = NULL WHERE job_id = $2 AND idx = $3 AND worker_id = $4 AND status = 'running'",
                )
                .bind(result)
                .bind(&chunk.job_id)
                .bind(chunk.index as i64)
                .bind(worker)
                .execute(&mut *tx)
                .await?;
                if r.rows_affected() != 1 {
                    return Ok(ChunkFinished::Lost);
                }
                // Then the job row, in the order claims lock them (chunk, job),
                // so the two never deadlock. Of two workers finishing the last
                // chunks at once, the one that locks the job second sees the
                // other's committed chunk and no chunk left: exactly one merges.
                let status: Option<String> =
                    sqlx::query_scalar($d.sql("SELECT status FROM jobs WHERE id = $1{for_update}"))
                        .bind(&chunk.job_id)
                        .fetch_optional(&mut *tx)
                        .await?;
                if status.as_deref() != Some("running") {
                    // Cancelled meanwhile: the transaction is rolled back.
                    return Ok(ChunkFinished::Lost);
                }
                self.sum_chunk_progress(&mut *tx, &chunk.job_id).await?;
                let left: i64 = sqlx::query_scalar(
                    "SELECT COUNT(*) FROM job_chunks WHERE job_id = $1 AND status <> 'done'",
                )
                .bind(&chunk.job_id)
                .fetch_one(&mut *tx)
                .await?;
                let outcome = if left == 0 {
                    sqlx::query($d.sql(
                        "UPDATE jobs SET worker_id = $1, lease_until = {now} + $2 WHERE id = $3",
                    ))
                    .bind(worker)
                    .bind(lease_ms(lease))
                    .bind(&chunk.job_id)
                    .execute(&mut *tx)
                    .await?;
                    ChunkFinished::Merge
                } else {
                    ChunkFinished::Stored
                };
                tx.commit().await?;
                Ok(outcome)
            }

            async fn chunk_results(
                &self,
                job_id: &str,
            ) -> Result<Vec<(ChunkRecord, Option<Vec<u8>>)>, StoreError> {
                let rows = sqlx::query(
                    "SELECT job_id, idx, start_dir, end_dir, result FROM job_chunks WHERE job_id = $1 ORDER BY idx",
                )
                .bind(job_id)
                .fetch_all(&self.pool)
                .await?;
                rows.iter()
                    .map(|r| Ok((Self::chunk_from_row(r)?, r.try_get("result")?)))
                    .collect()
            }

            async fn finish_job(
                &self,
                id: &str,
                worker: &str,
                encoding: &str,
                result: &[u8],
            ) -> Result<bool, StoreError> {
                let mut tx = self.pool.begin_with($d.begin).await?;
                let now = now_rfc3339();
                let r = sqlx::query(
                    "UPDATE jobs SET status = 'succeeded', done = total, finished_at = $1, worker_id = NULL, \
                     lease_until = NULL WHERE id = $2 AND status = 'running' AND worker_id = $3",
                )
                .bind(&now)
                .bind(id)
                .bind(worker)
                .execute(&mut *tx)
                .await?;
                let stored = r.rows_affected() == 1;
                if stored {
                    sqlx::query(
                        "INSERT INTO results (job_id, encoding, body, created_at) VALUES ($1, $2, $3, $4) \
                         ON CONFLICT (job_id) DO NOTHING",
                    )
                    .bind(id)
                    .bind(encoding)
                    .bind(result)
                    .bind(&now)
                    .execute(&mut *tx)
                    .await?;
                    // The partial results are merged into the result now.
                    sqlx::query("UPDATE job_chunks SET result = NULL WHERE job_id = $1")
                        .bind(id)
                        .execute(&mut *tx)
                        .await?;
                }
                tx.commit().await?;
                Ok(stored)
            }

            async fn fail_job(&self, id: &str, error: &str) -> Result<(), StoreError> {
                sqlx::query(
                    "UPDATE jobs SET status = 'failed', error = $1, finished_at = $2, worker_id = NULL, \
                     lease_until = NULL WHERE id = $3 AND status = 'running'",
                )
                .bind(error)
                .bind(now_rfc3339())
                .bind(id)
                .execute(&self.pool)
                .await?;
                Ok(())
            }

            async fn cancel_job(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
                sqlx::query(
                    "UPDATE jobs SET status = 'cancelled', finished_at = $1, worker_id = NULL, lease_until = NULL \
                     WHERE id = $2 AND status IN ('queued', 'running')",
                )
                .bind(now_rfc3339())
                .bind(id)
                .execute(&self.pool)
                .await?;
                self.get_job(id).await
            }

            async fn release(
                &self,
                worker: &str,
                job_id: &str,
                chunk: Option<u32>,
            ) -> Result<(), StoreError> {
                match chunk {
                    Some(idx) => {
                        sqlx::query(
                            "UPDATE job_chunks SET status = 'queued', worker_id = NULL, lease_until = NULL, done = 0 \
                             WHERE job_id = $1 AND idx = $2 AND worker_id = $3 AND status = 'running'",
                        )
                        .bind(job_id)
                        .bind(idx as i64)
                        .bind(worker)
                        .execute(&self.pool)
                        .await?;
                        self.sum_chunk_progress(&self.pool, job_id).await?;
                    }
                    None => {
                        // A whole job goes back to the queue; a merge is left with
                        // an expired lease, for any worker to take over.
                        sqlx::query(
                            "UPDATE jobs SET \
                             status = CASE WHEN n_chunks = 0 THEN 'queued' ELSE status END, \
                             started_at = CASE WHEN n_chunks = 0 THEN NULL ELSE started_at END, \
                             lease_until = CASE WHEN n_chunks = 0 THEN NULL ELSE 0 END, worker_id = NULL \
                             WHERE id = $1 AND worker_id = $2 AND status = 'running'",
                        )
                        .bind(job_id)
                        .bind(worker)
                        .execute(&self.pool)
                        .await?;
                    }
                }
                Ok(())
            }

            async fn recover_running(&self) -> Result<u64, StoreError> {
                if !$d.single_process {
                    return Ok(0);
                }
                let mut tx = self.pool.begin_with($d.begin).await?;
                let chunks = sqlx::query(
                    "UPDATE job_chunks SET status = 'queued', worker_id = NULL, lease_until = NULL, done = 0 \
                     WHERE status = 'running'",
                )
                .execute(&mut *tx)
                .await?;
                let whole = sqlx::query(
                    "UPDATE jobs SET status = 'queued', started_at = NULL, worker_id = NULL, lease_until = NULL \
                     WHERE status = 'running' AND n_chunks = 0",
                )
                .execute(&mut *tx)
                .await?;
                let merges = sqlx::query(
                    "UPDATE jobs SET worker_id = NULL, lease_until = 0 \
                     WHERE status = 'running' AND n_chunks > 0 AND lease_until IS NOT NULL",
                )
                .execute(&mut *tx)
                .await?;
                sqlx::query("DELETE FROM workers").execute(&mut *tx).await?;
                tx.commit().await?;
                Ok(chunks.rows_affected() + whole.rows_affected() + merges.rows_affected())
            }

            async fn deregister_worker(&self, id: &str) -> Result<(), StoreError> {
                sqlx::query("DELETE FROM workers WHERE id = $1")
                    .bind(id)
                    .execute(&self.pool)
                    .await?;
                Ok(())
            }

            async fn list_workers(&self) -> Result<Vec<WorkerRecord>, StoreError> {
                let rows = sqlx::query($d.sql(
                    "SELECT id, host, pid, started_at, last_heartbeat, current, {now} - last_heartbeat AS age \
                     FROM workers WHERE last_heartbeat > {now} - 3600000 ORDER BY started_at, id",
                ))
                .fetch_all(&self.pool)
                .await?;
                rows.iter()
                    .map(|r| {
                        let current: String = r.try_get("current")?;
                        Ok(WorkerRecord {
                            info: WorkerInfo {
                                id: r.try_get("id")?,
                                host: r.try_get("host")?,
                                pid: r.try_get::<i64, _>("pid")? as u32,
                                started_at_ms: r.try_get("started_at")?,
                            },
                            last_heartbeat_ms: r.try_get("last_heartbeat")?,
                            heartbeat_age_ms: r.try_get("age")?,
                            current: json(&current)?,
                        })
                    })
                    .collect()
            }

            async fn get_result(
                &self,
                job_id: &str,
            ) -> Result<Option<(String, Vec<u8>)>, StoreError> {
                let row = sqlx::query("SELECT encoding, body FROM results WHERE job_id = $1")
                    .bind(job_id)
                    .fetch_optional(&self.pool)
                    .await?;
                Ok(match row {
                    Some(r) => Some((r.try_get("encoding")?, r.try_get("body")?)),
                    None => None,
                })
            }

            async fn count_jobs(&self, status: JobStatus) -> Result<u64, StoreError> {
                let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE status = $1")
                    .bind(status.as_str())
                    .fetch_one(&self.pool)
                    .await?;
                Ok(n as u64)
            }
        }
    };
}

pub(super) use sql_store;
