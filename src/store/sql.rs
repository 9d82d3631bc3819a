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
    /// Run first in a submit's transaction so that no two submits, in any
    /// process, count the queue and insert interleaved: on PostgreSQL a
    /// transaction-level advisory lock (`BEGIN` alone lets two processes both
    /// count below a limit and both insert); on SQLite nothing (`BEGIN
    /// IMMEDIATE` already holds the one write lock).
    pub submit_lock: Option<&'static str>,
    /// An empty byte string literal.
    pub empty_blob: &'static str,
    /// The next FIFO position of a job.
    pub next_seq: &'static str,
    /// One process owns the database (SQLite): leases left at start are stale.
    pub single_process: bool,
}

/// The job columns, in `JobRecord` order.
pub(super) const JOB_COLUMNS: &str = "id, kind, params, status, done, total, error, attempts, created_at, started_at, finished_at, n_chunks";

/// Visibility of a document row (`documents`) to the owner bound at `{owner}`
/// (NULL: everyone's).
const DOC_VISIBLE: &str = "({owner} IS NULL OR EXISTS (SELECT 1 FROM document_owners o \
    WHERE o.doc_id = documents.id AND o.owner = {owner}))";
/// A document's creation time as its owner sees it: when they posted it.
const DOC_CREATED: &str = "COALESCE((SELECT o.posted_at FROM document_owners o \
    WHERE o.doc_id = documents.id AND o.owner = {owner}), documents.created_at)";
/// Visibility of a job row (`jobs`) to the owner bound at `{owner}`.
const JOB_VISIBLE: &str = "({owner} IS NULL OR EXISTS (SELECT 1 FROM job_owners o \
    WHERE o.job_id = jobs.id AND o.owner = {owner}))";
/// When the owner bound at `{owner}` cancelled their interest in a job.
const OWNER_CANCELLED: &str = "(SELECT o.cancelled_at FROM job_owners o \
    WHERE o.job_id = jobs.id AND o.owner = {owner}) AS owner_cancelled";
/// Queues the split job bound at `$1` again when it runs but no chunk of it
/// does (nobody computes it); its progress is that of its finished chunks.
pub(super) const REQUEUE_IDLE_SPLIT_JOB: &str = "UPDATE jobs SET status = 'queued', started_at = NULL, \
    done = (SELECT CAST(COALESCE(SUM(done), 0) AS BIGINT) FROM job_chunks WHERE job_id = $1) \
    WHERE id = $1 AND status = 'running' AND n_chunks > 0 AND worker_id IS NULL \
    AND NOT EXISTS (SELECT 1 FROM job_chunks WHERE job_id = $1 AND status = 'running')";

impl Dialect {
    /// A statement from a literal template with `{now}`, `{skip_locked}`,
    /// `{for_update}`, `{empty_blob}`, `{next_seq}` and `{jobs}` (the job
    /// columns) filled in. Templates are literals, so the result is SQL-safe.
    pub fn sql(&self, template: &'static str) -> sqlx::AssertSqlSafe<String> {
        sqlx::AssertSqlSafe(self.expand(template))
    }

    /// `sql` with the ownership clauses `{doc_visible}`, `{doc_created}`,
    /// `{job_visible}` and `{owner_cancelled}` too, their owner being the bind
    /// parameter `owner` (e.g. `"$3"`).
    pub fn owned_sql(
        &self,
        template: &'static str,
        owner: &'static str,
    ) -> sqlx::AssertSqlSafe<String> {
        sqlx::AssertSqlSafe(
            self.expand(template)
                .replace("{doc_visible}", DOC_VISIBLE)
                .replace("{doc_created}", DOC_CREATED)
                .replace("{job_visible}", JOB_VISIBLE)
                .replace("{owner_cancelled}", OWNER_CANCELLED)
                .replace("{owner}", owner),
        )
    }

    fn expand(&self, template: &str) -> String {
        template
            .replace("{now}", self.now)
            .replace("{skip_locked}", self.skip_locked)
            .replace("{for_update}", self.for_update)
            .replace("{empty_blob}", self.empty_blob)
            .replace("{next_seq}", self.next_seq)
            .replace("{jobs}", JOB_COLUMNS)
    }
}

/// Milliseconds of a lease, as bound to SQL.
pub(super) fn lease_ms(lease: std::time::Duration) -> i64 {
    lease.as_millis().min(i64::MAX as u128) as i64
}

/// Parses stored JSON text.
pub(super) fn json(text: &str) -> Result<serde_json::Value, StoreError> {
    serde_json::from_str(text).map_err(StoreError::CorruptJson)
}

/// Implements the `Store` capabilities for `$store` (a struct with a `pool` field) whose rows are
/// `$row` of database `$db`, with the SQL of `$d` (a `Dialect`).
macro_rules! sql_store {
    ($store:ident, $db:ty, $row:ty, $d:expr) => {
        use sqlx::Row as _;
        use $crate::store::sql::{json, lease_ms};
        use $crate::store::{
            ChunkFinished, ChunkPlan, ChunkRecord, DocKind, Document, Documents, Held, JobRecord,
            JobStatus, Put, Queue, Scope, SplitState, StoreError, SubmitLimits, Submitted, TokenRecord,
            Tokens, Work, WorkerInfo, WorkerRecord, Workers, now_rfc3339,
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
                    split: row.try_get::<i64, _>("n_chunks")? > 0,
                })
            }

            /// A job as one owner sees it (`owner_cancelled` column): cancelled
            /// once they withdrew, whatever it does for its other owners.
            fn owned_job_from_row(row: &$row) -> Result<JobRecord, StoreError> {
                let mut job = Self::job_from_row(row)?;
                if let Some(at) = row.try_get::<Option<String>, _>("owner_cancelled")? {
                    job.status = JobStatus::Cancelled;
                    job.finished_at = Some(at);
                    job.error = None;
                }
                Ok(job)
            }

            /// The bytes `owner` holds: documents they posted and results of jobs
            /// they own (`Usage::bytes`).
            async fn held_bytes<'c, E: sqlx::Executor<'c, Database = $db>>(
                ex: E,
                owner: &str,
            ) -> Result<u64, StoreError> {
                let held: i64 = sqlx::query_scalar($crate::store::keep::HELD_BYTES_SQL)
                    .bind(owner)
                    .fetch_one(ex)
                    .await?;
                Ok(held as u64)
            }

            /// Records that `owner` wants job `id` (again, if they had cancelled).
            async fn own_job<'c, E: sqlx::Executor<'c, Database = $db>>(
                ex: E,
                id: &str,
                owner: &str,
            ) -> Result<(), StoreError> {
                sqlx::query(
                    "INSERT INTO job_owners (owner, job_id, submitted_at) VALUES ($1, $2, $3) \
                     ON CONFLICT (owner, job_id) DO UPDATE SET cancelled_at = NULL",
                )
                .bind(owner)
                .bind(id)
                .bind(now_rfc3339())
                .execute(ex)
                .await?;
                Ok(())
            }

            /// Removes the chunks of a job that ended without a result (failed,
            /// cancelled): none stays `running` under a worker that no longer
            /// computes it. Their workers learn it at their next heartbeat, and
            /// a job submitted again is planned afresh anyway.
            async fn drop_chunks<'c, E: sqlx::Executor<'c, Database = $db>>(
                ex: E,
                job_id: &str,
            ) -> Result<(), StoreError> {
                sqlx::query("DELETE FROM job_chunks WHERE job_id = $1")
                    .bind(job_id)
                    .execute(ex)
                    .await?;
                Ok(())
            }

            /// Frees the partial results of chunks whose job has its result (of
            /// job `id`, or of every job), which nothing reads again.
            async fn free_chunk_results<'c, E: sqlx::Executor<'c, Database = $db>>(
                ex: E,
                id: Option<&str>,
            ) -> Result<u64, StoreError> {
                let r = sqlx::query(
                    "UPDATE job_chunks SET result = NULL WHERE result IS NOT NULL \
                     AND (CAST($1 AS TEXT) IS NULL OR job_id = $1) AND job_id IN (SELECT job_id FROM results)",
                )
                .bind(id)
                .execute(ex)
                .await?;
                Ok(r.rows_affected())
            }

            fn token_from_row(row: &$row) -> Result<TokenRecord, StoreError> {
                let role: String = row.try_get("role")?;
                Ok(TokenRecord {
                    id: row.try_get("id")?,
                    name: row.try_get("name")?,
                    role: $crate::access::Role::parse(&role)
                        .ok_or_else(|| StoreError::Corrupt(format!("role {role}")))?,
                    created_at: row.try_get("created_at")?,
                    revoked_at: row.try_get("revoked_at")?,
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

            /// A split job's progress: the sum of its chunks'. Skipped while
            /// another session holds the job row (the next heartbeat writes it):
            /// progress never waits on a row lock.
            async fn sum_chunk_progress<'c, E: sqlx::Executor<'c, Database = $db>>(
                &self,
                ex: E,
                job_id: &str,
            ) -> Result<(), StoreError> {
                sqlx::query($d.sql(
                    "UPDATE jobs SET done = (SELECT CAST(COALESCE(SUM(done), 0) AS BIGINT) \
                     FROM job_chunks WHERE job_id = $1) \
                     WHERE id = (SELECT id FROM jobs WHERE id = $1 AND status = 'running'{skip_locked})",
                ))
                .bind(job_id.to_string())
                .execute(ex)
                .await?;
                Ok(())
            }
        }

        #[async_trait::async_trait]
        impl Documents for $store {
            async fn put_document(
                &self,
                doc: &Document,
                owner: &str,
                max_owner_bytes: Option<u64>,
            ) -> Result<Put, StoreError> {
                let mut tx = self.pool.begin_with($d.begin).await?;
                if let Some(max) = max_owner_bytes {
                    if let Some(lock) = $d.submit_lock {
                        sqlx::query(lock).execute(&mut *tx).await?;
                    }
                    let posted: bool = sqlx::query_scalar(
                        "SELECT COUNT(*) > 0 FROM document_owners WHERE owner = $1 AND doc_id = $2",
                    )
                    .bind(owner)
                    .bind(&doc.id)
                    .fetch_one(&mut *tx)
                    .await?;
                    if posted {
                        return Ok(Put::Held);
                    }
                    let held = Self::held_bytes(&mut *tx, owner).await?;
                    if held.saturating_add(doc.body.len() as u64) > max {
                        return Ok(Put::OverQuota(held));
                    }
                }
                sqlx::query(
                    "INSERT INTO documents (id, kind, name, summary, body, created_at) \
                     VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (id) DO NOTHING",
                )
                .bind(&doc.id)
                .bind(doc.kind.as_str())
                .bind(&doc.name)
                .bind(doc.summary.to_string())
                .bind(&doc.body)
                .bind(&doc.created_at)
                .execute(&mut *tx)
                .await?;
                let r = sqlx::query(
                    "INSERT INTO document_owners (owner, doc_id, posted_at) VALUES ($1, $2, $3) \
                     ON CONFLICT (owner, doc_id) DO NOTHING",
                )
                .bind(owner)
                .bind(&doc.id)
                .bind(&doc.created_at)
                .execute(&mut *tx)
                .await?;
                tx.commit().await?;
                Ok(if r.rows_affected() == 1 { Put::Added } else { Put::Held })
            }

            async fn get_document(
                &self,
                kind: DocKind,
                id: &str,
                scope: Scope<'_>,
            ) -> Result<Option<Document>, StoreError> {
                let row = sqlx::query($d.owned_sql(
                    "SELECT id, name, summary, body, {doc_created} AS created_at FROM documents \
                     WHERE kind = $1 AND id = $2 AND {doc_visible}",
                    "$3",
                ))
                .bind(kind.as_str())
                .bind(id)
                .bind(scope.owner())
                .fetch_optional(&self.pool)
                .await?;
                row.map(|r| Self::doc_from_row(kind, &r)).transpose()
            }

            async fn list_documents(
                &self,
                kind: DocKind,
                scope: Scope<'_>,
            ) -> Result<Vec<Document>, StoreError> {
                let rows = sqlx::query($d.owned_sql(
                    "SELECT * FROM (SELECT id, name, summary, {empty_blob} AS body, \
                     {doc_created} AS created_at FROM documents WHERE kind = $1 AND {doc_visible}) d \
                     ORDER BY created_at, id",
                    "$2",
                ))
                .bind(kind.as_str())
                .bind(scope.owner())
                .fetch_all(&self.pool)
                .await?;
                rows.iter().map(|r| Self::doc_from_row(kind, r)).collect()
            }

        }

        #[async_trait::async_trait]
        impl Queue for $store {
            async fn submit_job(
                &self,
                id: &str,
                kind: &str,
                params: &serde_json::Value,
                owner: &str,
                limits: SubmitLimits,
            ) -> Result<Submitted, StoreError> {
                // The check-then-insert must not interleave with another submit
                // (BEGIN IMMEDIATE on SQLite; the advisory lock on PostgreSQL).
                let mut tx = self.pool.begin_with($d.begin).await?;
                if let Some(lock) = $d.submit_lock {
                    sqlx::query(lock).execute(&mut *tx).await?;
                }
                if let Some(max) = limits.max_owner_bytes {
                    let held = Self::held_bytes(&mut *tx, owner).await?;
                    if held >= max {
                        return Ok(Submitted::OverQuota(held));
                    }
                }
                let existing = sqlx::query($d.sql("SELECT {jobs} FROM jobs WHERE id = $1{for_update}"))
                    .bind(id)
                    .fetch_optional(&mut *tx)
                    .await?
                    .map(|r| Self::job_from_row(&r))
                    .transpose()?;
                if let Some(job) = &existing
                    && !matches!(
                        job.status,
                        JobStatus::Failed | JobStatus::Cancelled | JobStatus::Expired
                    )
                {
                    Self::own_job(&mut *tx, id, owner).await?;
                    tx.commit().await?;
                    return Ok(Submitted::Existing(job.clone()));
                }
                let queued: i64 =
                    sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE status = 'queued'")
                        .fetch_one(&mut *tx)
                        .await?;
                if queued as u64 >= limits.max_queued {
                    return Ok(Submitted::QueueFull);
                }
                if let Some(max) = limits.max_active_per_owner {
                    let active: i64 = sqlx::query_scalar(
                        "SELECT COUNT(*) FROM job_owners o JOIN jobs j ON j.id = o.job_id \
                         WHERE o.owner = $1 AND o.cancelled_at IS NULL AND j.status IN ('queued', 'running')",
                    )
                    .bind(owner)
                    .fetch_one(&mut *tx)
                    .await?;
                    if active as u64 >= max {
                        return Ok(Submitted::OwnerBusy(active as u64));
                    }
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
                         worker_id = NULL, lease_until = NULL, n_chunks = 0, owner = $3 WHERE id = $2",
                    ))
                    .bind(&now)
                    .bind(id)
                    .bind(owner)
                    .execute(&mut *tx)
                    .await?;
                } else {
                    let r = sqlx::query(
                        "INSERT INTO jobs (id, kind, params, status, created_at, owner) \
                         VALUES ($1, $2, $3, 'queued', $4, $5) ON CONFLICT (id) DO NOTHING",
                    )
                    .bind(id)
                    .bind(kind)
                    .bind(params.to_string())
                    .bind(&now)
                    .bind(owner)
                    .execute(&mut *tx)
                    .await?;
                    if r.rows_affected() == 0 {
                        // Another API process inserted it a moment ago: join it.
                        Self::own_job(&mut *tx, id, owner).await?;
                        tx.commit().await?;
                        return Ok(match self.get_job(id, Scope::All).await? {
                            Some(job) => Submitted::Existing(job),
                            None => Submitted::QueueFull,
                        });
                    }
                }
                Self::own_job(&mut *tx, id, owner).await?;
                let job = sqlx::query($d.sql("SELECT {jobs} FROM jobs WHERE id = $1"))
                    .bind(id)
                    .fetch_one(&mut *tx)
                    .await?;
                let job = Self::job_from_row(&job)?;
                tx.commit().await?;
                Ok(Submitted::Queued(job))
            }

            async fn get_job(
                &self,
                id: &str,
                scope: Scope<'_>,
            ) -> Result<Option<JobRecord>, StoreError> {
                sqlx::query($d.owned_sql(
                    "SELECT {jobs}, {owner_cancelled} FROM jobs WHERE id = $1 AND {job_visible}",
                    "$2",
                ))
                .bind(id)
                .bind(scope.owner())
                .fetch_optional(&self.pool)
                .await?
                .map(|r| Self::owned_job_from_row(&r))
                .transpose()
            }

            async fn list_jobs(
                &self,
                status: Option<JobStatus>,
                limit: u32,
                scope: Scope<'_>,
            ) -> Result<Vec<JobRecord>, StoreError> {
                let rows = sqlx::query($d.owned_sql(
                    "SELECT * FROM (SELECT {jobs}, seq, {owner_cancelled} FROM jobs WHERE {job_visible}) t \
                     WHERE ($2 IS NULL OR (CASE WHEN owner_cancelled IS NULL THEN status ELSE 'cancelled' END) = $2) \
                     ORDER BY seq DESC LIMIT $3",
                    "$1",
                ))
                .bind(scope.owner())
                .bind(status.map(JobStatus::as_str))
                .bind(limit as i64)
                .fetch_all(&self.pool)
                .await?;
                rows.iter().map(Self::owned_job_from_row).collect()
            }

            async fn claim(
                &self,
                worker: &str,
                lease: std::time::Duration,
            ) -> Result<Option<Work>, StoreError> {
                let lease = lease_ms(lease);
                let mut tx = self.pool.begin_with($d.begin).await?;
                // 1. A job whose holder's lease expired: run it again, or merge its
                // chunks. Either way its work was interrupted: one more attempt.
                let taken = sqlx::query($d.sql(
                    "UPDATE jobs SET worker_id = $1, lease_until = {now} + $2, attempts = attempts + 1 \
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
                // 2. Fair share: of the users with work waiting (queued jobs, or
                // chunks of their running split jobs), the one with the fewest
                // pieces running now; among equals, the one whose last job
                // started longest ago (never: first), then the oldest waiting
                // work. Users take turns, so a flood of one user's jobs delays
                // another user's job by at most one piece per worker.
                let owner: Option<String> = sqlx::query_scalar($d.sql(
                    "SELECT w.owner FROM (\
                       SELECT owner, seq FROM jobs WHERE status = 'queued' \
                       UNION ALL \
                       SELECT j.owner, j.seq FROM job_chunks c JOIN jobs j ON j.id = c.job_id \
                       WHERE j.status = 'running' \
                       AND (c.status = 'queued' OR (c.status = 'running' AND c.lease_until < {now}))\
                     ) w GROUP BY w.owner \
                     ORDER BY (SELECT COUNT(*) FROM jobs r WHERE r.owner = w.owner \
                         AND r.status = 'running' AND r.n_chunks = 0) \
                       + (SELECT COUNT(*) FROM job_chunks rc JOIN jobs rj ON rj.id = rc.job_id \
                         WHERE rj.owner = w.owner AND rc.status = 'running' AND rc.lease_until >= {now}), \
                       (SELECT COALESCE(MAX(s.started_at), '') FROM jobs s WHERE s.owner = w.owner), \
                       MIN(w.seq) \
                     LIMIT 1",
                ))
                .fetch_optional(&mut *tx)
                .await?;
                let Some(owner) = owner else {
                    tx.commit().await?;
                    return Ok(None);
                };
                // 3. That user's work: a chunk of a running split job (started
                // jobs finish first; not while a worker holds the job whole, e.g.
                // re-planning it after a stop), else their oldest queued job. Another
                // claimer may have taken those rows a moment ago (PostgreSQL skips
                // locked rows): then anyone's.
                for owner in [Some(owner.as_str()), None] {
                    let chunk = sqlx::query($d.sql(
                        "UPDATE job_chunks SET status = 'running', worker_id = $1, lease_until = {now} + $2, \
                         attempts = attempts + 1, done = 0 \
                         WHERE (job_id, idx) = (SELECT c.job_id, c.idx FROM job_chunks c \
                           WHERE (c.status = 'queued' OR (c.status = 'running' AND c.lease_until < {now})) \
                           AND EXISTS (SELECT 1 FROM jobs j WHERE j.id = c.job_id AND j.status = 'running' \
                             AND j.worker_id IS NULL AND ($3 IS NULL OR j.owner = $3)) \
                           ORDER BY (SELECT j.seq FROM jobs j WHERE j.id = c.job_id), c.idx LIMIT 1{skip_locked}) \
                         RETURNING job_id, idx, start_dir, end_dir, attempts",
                    ))
                    .bind(worker)
                    .bind(lease)
                    .bind(owner)
                    .fetch_optional(&mut *tx)
                    .await?;
                    if let Some(row) = chunk {
                        let chunk = Self::chunk_from_row(&row)?;
                        // A chunk started again was interrupted (its worker lost or
                        // stopped): one more attempt of the job. Only then is the job
                        // row touched, so claims do not queue behind its lock.
                        if row.try_get::<i64, _>("attempts")? > 1 {
                            sqlx::query("UPDATE jobs SET attempts = attempts + 1 WHERE id = $1")
                                .bind(&chunk.job_id)
                                .execute(&mut *tx)
                                .await?;
                        }
                        let job = sqlx::query($d.sql("SELECT {jobs} FROM jobs WHERE id = $1"))
                            .bind(&chunk.job_id)
                            .fetch_one(&mut *tx)
                            .await?;
                        let job = Self::job_from_row(&job)?;
                        tx.commit().await?;
                        return Ok(Some(Work::Chunk(job, chunk)));
                    }
                    let queued = sqlx::query($d.sql(
                        "UPDATE jobs SET status = 'running', started_at = $3, attempts = attempts + 1, \
                         worker_id = $1, lease_until = {now} + $2 \
                         WHERE seq = (SELECT seq FROM jobs WHERE status = 'queued' AND ($4 IS NULL OR owner = $4) \
                           ORDER BY seq LIMIT 1{skip_locked}) \
                         RETURNING {jobs}",
                    ))
                    .bind(worker)
                    .bind(lease)
                    .bind(now_rfc3339())
                    .bind(owner)
                    .fetch_optional(&mut *tx)
                    .await?;
                    if let Some(row) = queued {
                        let job = Self::job_from_row(&row)?;
                        tx.commit().await?;
                        return Ok(Some(Work::Job(job)));
                    }
                }
                tx.commit().await?;
                Ok(None)
            }

            async fn plan_chunks(
                &self,
                job_id: &str,
                worker: &str,
                chunks: &[ChunkPlan],
            ) -> Result<bool, StoreError> {
                let mut tx = self.pool.begin_with($d.begin).await?;
                // Chunks finished before the job was re-queued (a stopped process)
                // are kept when the plan has them unchanged; the others are planned
                // afresh. At least one chunk is computed, so that its finish merges.
                let finished = sqlx::query(
                    "SELECT idx, start_dir, end_dir FROM job_chunks \
                     WHERE job_id = $1 AND status = 'done' AND result IS NOT NULL ORDER BY idx",
                )
                .bind(job_id)
                .fetch_all(&mut *tx)
                .await?;
                let mut kept = std::collections::BTreeSet::new();
                for r in &finished {
                    let idx = r.try_get::<i64, _>("idx")? as usize;
                    let same = chunks.get(idx).is_some_and(|c| {
                        r.try_get::<i64, _>("start_dir").ok() == Some(c.start as i64)
                            && r.try_get::<i64, _>("end_dir").ok() == Some(c.end as i64)
                    });
                    if same {
                        kept.insert(idx);
                    }
                }
                if kept.len() == chunks.len() {
                    kept.pop_last();
                }
                let total: u64 = chunks.iter().map(|c| c.units).sum();
                let done: u64 = kept.iter().map(|&i| chunks[i].units).sum();
                let r = sqlx::query(
                    "UPDATE jobs SET n_chunks = $1, total = $2, done = $3, worker_id = NULL, lease_until = NULL \
                     WHERE id = $4 AND worker_id = $5 AND status = 'running'",
                )
                .bind(chunks.len() as i64)
                .bind(total as i64)
                .bind(done as i64)
                .bind(job_id)
                .bind(worker)
                .execute(&mut *tx)
                .await?;
                if r.rows_affected() != 1 {
                    return Ok(false);
                }
                let rows: Vec<i64> =
                    sqlx::query_scalar("SELECT idx FROM job_chunks WHERE job_id = $1")
                        .bind(job_id)
                        .fetch_all(&mut *tx)
                        .await?;
                for idx in rows {
                    if !kept.contains(&(idx as usize)) {
                        sqlx::query("DELETE FROM job_chunks WHERE job_id = $1 AND idx = $2")
                            .bind(job_id)
                            .bind(idx)
                            .execute(&mut *tx)
                            .await?;
                    }
                }
                for (i, c) in chunks.iter().enumerate().filter(|(i, _)| !kept.contains(i)) {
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

            async fn split_state(
                &self,
                job_id: &str,
                worker: &str,
                within: std::time::Duration,
            ) -> Result<SplitState, StoreError> {
                let row = sqlx::query($d.sql(
                    "SELECT EXISTS (SELECT 1 FROM workers WHERE id <> $1 AND last_heartbeat > {now} - $2) \
                     AS others_live, EXISTS (SELECT 1 FROM job_chunks WHERE job_id = $3) AS has_chunks",
                ))
                .bind(worker)
                .bind(lease_ms(within))
                .bind(job_id)
                .fetch_one(&self.pool)
                .await?;
                Ok(SplitState {
                    others_live: row.try_get("others_live")?,
                    has_chunks: row.try_get("has_chunks")?,
                })
            }

            async fn unsplit(&self, job_id: &str, worker: &str) -> Result<bool, StoreError> {
                let mut tx = self.pool.begin_with($d.begin).await?;
                let r = sqlx::query(
                    "UPDATE jobs SET n_chunks = 0 WHERE id = $1 AND worker_id = $2 AND status = 'running'",
                )
                .bind(job_id)
                .bind(worker)
                .execute(&mut *tx)
                .await?;
                if r.rows_affected() != 1 {
                    return Ok(false);
                }
                Self::drop_chunks(&mut *tx, job_id).await?;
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
                have: &[(u32, u64, u64)],
            ) -> Result<Vec<(ChunkRecord, Option<Vec<u8>>)>, StoreError> {
                let rows = sqlx::query(
                    "SELECT job_id, idx, start_dir, end_dir, result IS NOT NULL AS stored \
                     FROM job_chunks WHERE job_id = $1 ORDER BY idx",
                )
                .bind(job_id)
                .fetch_all(&self.pool)
                .await?;
                let mut out = Vec::with_capacity(rows.len());
                for r in &rows {
                    let chunk = Self::chunk_from_row(r)?;
                    let held = have.contains(&(chunk.index, chunk.start, chunk.end));
                    let result = if r.try_get::<bool, _>("stored")? && !held {
                        sqlx::query_scalar(
                            "SELECT result FROM job_chunks WHERE job_id = $1 AND idx = $2",
                        )
                        .bind(job_id)
                        .bind(chunk.index as i64)
                        .fetch_one(&self.pool)
                        .await?
                    } else {
                        None
                    };
                    out.push((chunk, result));
                }
                Ok(out)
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
                }
                tx.commit().await?;
                Ok(stored)
            }

            async fn free_merged_chunks(&self, id: &str) -> Result<u64, StoreError> {
                Self::free_chunk_results(&self.pool, Some(id)).await
            }

            async fn fail_job(&self, id: &str, error: &str) -> Result<(), StoreError> {
                let mut tx = self.pool.begin_with($d.begin).await?;
                let r = sqlx::query(
                    "UPDATE jobs SET status = 'failed', error = $1, finished_at = $2, worker_id = NULL, \
                     lease_until = NULL WHERE id = $3 AND status = 'running'",
                )
                .bind(error)
                .bind(now_rfc3339())
                .bind(id)
                .execute(&mut *tx)
                .await?;
                if r.rows_affected() == 1 {
                    Self::drop_chunks(&mut *tx, id).await?;
                }
                tx.commit().await?;
                Ok(())
            }

            async fn cancel_job(
                &self,
                id: &str,
                scope: Scope<'_>,
            ) -> Result<Option<JobRecord>, StoreError> {
                let mut tx = self.pool.begin_with($d.begin).await?;
                let now = now_rfc3339();
                let wanted: i64 = match scope.owner() {
                    // An administrator cancels the job for everyone.
                    None => 0,
                    Some(owner) => {
                        sqlx::query(
                            "UPDATE job_owners SET cancelled_at = $1 WHERE job_id = $2 AND owner = $3 \
                             AND cancelled_at IS NULL \
                             AND EXISTS (SELECT 1 FROM jobs WHERE id = $2 AND status IN ('queued', 'running'))",
                        )
                        .bind(&now)
                        .bind(id)
                        .bind(owner)
                        .execute(&mut *tx)
                        .await?;
                        sqlx::query_scalar(
                            "SELECT COUNT(*) FROM job_owners WHERE job_id = $1 AND cancelled_at IS NULL",
                        )
                        .bind(id)
                        .fetch_one(&mut *tx)
                        .await?
                    }
                };
                if wanted == 0 {
                    let r = sqlx::query(
                        "UPDATE jobs SET status = 'cancelled', finished_at = $1, worker_id = NULL, lease_until = NULL \
                         WHERE id = $2 AND status IN ('queued', 'running')",
                    )
                    .bind(&now)
                    .bind(id)
                    .execute(&mut *tx)
                    .await?;
                    if r.rows_affected() == 1 {
                        Self::drop_chunks(&mut *tx, id).await?;
                    }
                }
                tx.commit().await?;
                self.get_job(id, scope).await
            }

            async fn release(
                &self,
                worker: &str,
                job_id: &str,
                chunk: Option<u32>,
            ) -> Result<(), StoreError> {
                match chunk {
                    Some(idx) => {
                        let mut tx = self.pool.begin_with($d.begin).await?;
                        sqlx::query(
                            "UPDATE job_chunks SET status = 'queued', worker_id = NULL, lease_until = NULL, done = 0 \
                             WHERE job_id = $1 AND idx = $2 AND worker_id = $3 AND status = 'running'",
                        )
                        .bind(job_id)
                        .bind(idx as i64)
                        .bind(worker)
                        .execute(&mut *tx)
                        .await?;
                        // The last piece of a split job given back: nobody runs the
                        // job now, so it is queued again (its finished chunks kept).
                        let requeued = sqlx::query($crate::store::sql::REQUEUE_IDLE_SPLIT_JOB)
                            .bind(job_id)
                            .execute(&mut *tx)
                            .await?;
                        if requeued.rows_affected() == 0 {
                            self.sum_chunk_progress(&mut *tx, job_id).await?;
                        }
                        tx.commit().await?;
                    }
                    None => {
                        // A whole job goes back to the queue; a merge is left with
                        // an expired lease, for any worker to take over.
                        sqlx::query(
                            "UPDATE jobs SET \
                             status = CASE WHEN n_chunks = 0 THEN 'queued' ELSE status END, \
                             started_at = CASE WHEN n_chunks = 0 THEN NULL ELSE started_at END, \
                             done = CASE WHEN n_chunks = 0 THEN 0 ELSE done END, \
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

            async fn requeue_if_idle(&self, job_id: &str) -> Result<(), StoreError> {
                sqlx::query($crate::store::sql::REQUEUE_IDLE_SPLIT_JOB)
                    .bind(job_id)
                    .execute(&self.pool)
                    .await?;
                Ok(())
            }

            async fn recover_running(&self) -> Result<u64, StoreError> {
                // Left by a process that stopped between storing a result and
                // freeing its chunks' (`free_merged_chunks`).
                Self::free_chunk_results(&self.pool, None).await?;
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
                // Whole jobs, and split jobs not being merged, are queued again
                // (a split job keeps its finished chunks: `plan_chunks`).
                let whole = sqlx::query(
                    "UPDATE jobs SET status = 'queued', started_at = NULL, worker_id = NULL, lease_until = NULL, \
                     done = CASE WHEN n_chunks = 0 THEN 0 ELSE done END \
                     WHERE status = 'running' AND (n_chunks = 0 OR lease_until IS NULL)",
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

        #[async_trait::async_trait]
        impl Workers for $store {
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

        }

        #[async_trait::async_trait]
        impl Tokens for $store {
            async fn create_token(&self, token: &TokenRecord, hash: &str) -> Result<(), StoreError> {
                sqlx::query(
                    "INSERT INTO tokens (id, name, role, hash, created_at) VALUES ($1, $2, $3, $4, $5)",
                )
                .bind(&token.id)
                .bind(&token.name)
                .bind(token.role.as_str())
                .bind(hash)
                .bind(&token.created_at)
                .execute(&self.pool)
                .await?;
                Ok(())
            }

            async fn list_tokens(&self) -> Result<Vec<TokenRecord>, StoreError> {
                let rows = sqlx::query(
                    "SELECT id, name, role, created_at, revoked_at FROM tokens ORDER BY created_at, id",
                )
                .fetch_all(&self.pool)
                .await?;
                rows.iter().map(Self::token_from_row).collect()
            }

            async fn revoke_token(&self, id: &str) -> Result<Option<TokenRecord>, StoreError> {
                sqlx::query("UPDATE tokens SET revoked_at = $1 WHERE id = $2 AND revoked_at IS NULL")
                    .bind(now_rfc3339())
                    .bind(id)
                    .execute(&self.pool)
                    .await?;
                sqlx::query("SELECT id, name, role, created_at, revoked_at FROM tokens WHERE id = $1")
                    .bind(id)
                    .fetch_optional(&self.pool)
                    .await?
                    .map(|r| Self::token_from_row(&r))
                    .transpose()
            }

            async fn find_token(&self, hash: &str) -> Result<Option<TokenRecord>, StoreError> {
                sqlx::query(
                    "SELECT id, name, role, created_at, revoked_at FROM tokens \
                     WHERE hash = $1 AND revoked_at IS NULL",
                )
                .bind(hash)
                .fetch_optional(&self.pool)
                .await?
                .map(|r| Self::token_from_row(&r))
                .transpose()
            }

            async fn has_tokens(&self) -> Result<bool, StoreError> {
                let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM (SELECT 1 FROM tokens LIMIT 1) t")
                    .fetch_one(&self.pool)
                    .await?;
                Ok(n > 0)
            }
        }
    };
}

pub(super) use sql_store;
