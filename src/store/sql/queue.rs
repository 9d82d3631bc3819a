//! The job queue: submissions, the job-level lifecycle (finish, fail, cancel,
//! give back, recover) and results. Claims, chunks and heartbeats are in
//! `claim`, `chunks` and `workers`.

use std::time::Duration;

use async_trait::async_trait;
use serde_json::Value;

use super::documents::held_bytes;
use super::driver::{Affected, Arg, Conn, Get, SqlDb};
use super::{Backend, REQUEUE_IDLE_SPLIT_JOB, chunks, claim, rows, workers};
use crate::store::{
    ChunkFinished, ChunkPlan, ChunkRecord, Held, JobRecord, JobStatus, Queue, Scope, SplitState,
    StoreError, SubmitLimits, Submitted, Work, WorkerInfo, now_rfc3339,
};

#[async_trait]
impl<S: Backend> Queue for S {
    async fn submit_job(
        &self,
        id: &str,
        kind: &str,
        params: &Value,
        owner: &str,
        limits: SubmitLimits,
    ) -> Result<Submitted, StoreError> {
        // The check-then-insert must not interleave with another submit
        // (BEGIN IMMEDIATE on SQLite; the advisory lock on PostgreSQL).
        let mut tx = self.pool().begin_with(S::DIALECT.begin).await?;
        if let Some(lock) = S::DIALECT.submit_lock {
            sqlx::query(lock).execute(tx.ex()).await?;
        }
        if let Some(max) = limits.max_owner_bytes {
            let held = held_bytes(tx.ex(), owner).await?;
            if held >= max {
                return Ok(Submitted::OverQuota(held));
            }
        }
        let existing =
            sqlx::query(S::DIALECT.sql("SELECT {jobs} FROM jobs WHERE id = $1{for_update}"))
                .arg(id)
                .fetch_optional(tx.ex())
                .await?
                .map(|r| rows::job(&r))
                .transpose()?;
        if let Some(job) = &existing
            && !matches!(
                job.status,
                JobStatus::Failed | JobStatus::Cancelled | JobStatus::Expired
            )
        {
            own_job(tx.ex(), id, owner).await?;
            tx.commit().await?;
            return Ok(Submitted::Existing(job.clone()));
        }
        let queued: i64 = sqlx::query("SELECT COUNT(*) FROM jobs WHERE status = 'queued'")
            .fetch_one(tx.ex())
            .await?
            .try_get(0)?;
        if queued as u64 >= limits.max_queued {
            return Ok(Submitted::QueueFull);
        }
        if let Some(max) = limits.max_active_per_owner {
            let active: i64 = sqlx::query(
                "SELECT COUNT(*) FROM job_owners o JOIN jobs j ON j.id = o.job_id \
                 WHERE o.owner = $1 AND o.cancelled_at IS NULL AND j.status IN ('queued', 'running')",
            )
            .arg(owner)
            .fetch_one(tx.ex())
            .await?
            .try_get(0)?;
            if active as u64 >= max {
                return Ok(Submitted::OwnerBusy(active as u64));
            }
        }
        let now = now_rfc3339();
        if existing.is_some() {
            // Retry a failed or cancelled job; it goes to the back of the queue.
            sqlx::query("DELETE FROM job_chunks WHERE job_id = $1")
                .arg(id)
                .execute(tx.ex())
                .await?;
            sqlx::query(S::DIALECT.sql(
                "UPDATE jobs SET status = 'queued', done = 0, total = 0, error = NULL, \
                 started_at = NULL, finished_at = NULL, created_at = $1, seq = {next_seq}, \
                 worker_id = NULL, lease_until = NULL, n_chunks = 0, owner = $3 WHERE id = $2",
            ))
            .arg(&now)
            .arg(id)
            .arg(owner)
            .execute(tx.ex())
            .await?;
        } else {
            let r = sqlx::query(
                "INSERT INTO jobs (id, kind, params, status, created_at, owner) \
                 VALUES ($1, $2, $3, 'queued', $4, $5) ON CONFLICT (id) DO NOTHING",
            )
            .arg(id)
            .arg(kind)
            .arg(params.to_string())
            .arg(&now)
            .arg(owner)
            .execute(tx.ex())
            .await?;
            if r.rows_affected() == 0 {
                // Another API process inserted it a moment ago: join it.
                own_job(tx.ex(), id, owner).await?;
                tx.commit().await?;
                return Ok(match self.get_job(id, Scope::All).await? {
                    Some(job) => Submitted::Existing(job),
                    None => Submitted::QueueFull,
                });
            }
        }
        own_job(tx.ex(), id, owner).await?;
        let job = sqlx::query(S::DIALECT.sql("SELECT {jobs} FROM jobs WHERE id = $1"))
            .arg(id)
            .fetch_one(tx.ex())
            .await?;
        let job = rows::job(&job)?;
        tx.commit().await?;
        Ok(Submitted::Queued(job))
    }

    async fn get_job(&self, id: &str, scope: Scope<'_>) -> Result<Option<JobRecord>, StoreError> {
        sqlx::query(S::DIALECT.owned_sql(
            "SELECT {jobs}, {owner_cancelled} FROM jobs WHERE id = $1 AND {job_visible}",
            "$2",
        ))
        .arg(id)
        .arg(scope.owner())
        .fetch_optional(self.db())
        .await?
        .map(|r| rows::owned_job(&r))
        .transpose()
    }

    async fn list_jobs(
        &self,
        status: Option<JobStatus>,
        limit: u32,
        scope: Scope<'_>,
    ) -> Result<Vec<JobRecord>, StoreError> {
        let rows = sqlx::query(S::DIALECT.owned_sql(
            "SELECT * FROM (SELECT {jobs}, seq, {owner_cancelled} FROM jobs WHERE {job_visible}) t \
             WHERE ($2 IS NULL OR (CASE WHEN owner_cancelled IS NULL THEN status ELSE 'cancelled' END) = $2) \
             ORDER BY seq DESC LIMIT $3",
            "$1",
        ))
        .arg(scope.owner())
        .arg(status.map(JobStatus::as_str))
        .arg(limit as i64)
        .fetch_all(self.db())
        .await?;
        rows.iter().map(rows::owned_job).collect()
    }

    async fn claim(&self, worker: &str, lease: Duration) -> Result<Option<Work>, StoreError> {
        claim::claim(self, worker, lease).await
    }

    async fn plan_chunks(
        &self,
        job_id: &str,
        worker: &str,
        chunks: &[ChunkPlan],
    ) -> Result<bool, StoreError> {
        chunks::plan(self, job_id, worker, chunks).await
    }

    async fn split_state(
        &self,
        job_id: &str,
        worker: &str,
        within: Duration,
    ) -> Result<SplitState, StoreError> {
        chunks::split_state(self, job_id, worker, within).await
    }

    async fn unsplit(&self, job_id: &str, worker: &str) -> Result<bool, StoreError> {
        chunks::unsplit(self, job_id, worker).await
    }

    async fn heartbeat(
        &self,
        worker: &WorkerInfo,
        lease: Duration,
        held: &[Held],
    ) -> Result<Vec<bool>, StoreError> {
        workers::heartbeat(self, worker, lease, held).await
    }

    async fn finish_chunk(
        &self,
        chunk: &ChunkRecord,
        worker: &str,
        lease: Duration,
        result: &[u8],
    ) -> Result<ChunkFinished, StoreError> {
        chunks::finish(self, chunk, worker, lease, result).await
    }

    async fn chunk_results(
        &self,
        job_id: &str,
        have: &[(u32, u64, u64)],
    ) -> Result<Vec<(ChunkRecord, Option<Vec<u8>>)>, StoreError> {
        chunks::results(self, job_id, have).await
    }

    async fn finish_job(
        &self,
        id: &str,
        worker: &str,
        encoding: &str,
        result: &[u8],
    ) -> Result<bool, StoreError> {
        let mut tx = self.pool().begin_with(S::DIALECT.begin).await?;
        let now = now_rfc3339();
        let r = sqlx::query(
            "UPDATE jobs SET status = 'succeeded', done = total, finished_at = $1, worker_id = NULL, \
             lease_until = NULL WHERE id = $2 AND status = 'running' AND worker_id = $3",
        )
        .arg(&now)
        .arg(id)
        .arg(worker)
        .execute(tx.ex())
        .await?;
        let stored = r.rows_affected() == 1;
        if stored {
            sqlx::query(
                "INSERT INTO results (job_id, encoding, body, created_at) VALUES ($1, $2, $3, $4) \
                 ON CONFLICT (job_id) DO NOTHING",
            )
            .arg(id)
            .arg(encoding)
            .arg(result)
            .arg(&now)
            .execute(tx.ex())
            .await?;
        }
        tx.commit().await?;
        Ok(stored)
    }

    async fn free_merged_chunks(&self, id: &str) -> Result<u64, StoreError> {
        chunks::free_results(self.db(), Some(id)).await
    }

    async fn fail_job(&self, id: &str, error: &str) -> Result<(), StoreError> {
        let mut tx = self.pool().begin_with(S::DIALECT.begin).await?;
        let r = sqlx::query(
            "UPDATE jobs SET status = 'failed', error = $1, finished_at = $2, worker_id = NULL, \
             lease_until = NULL WHERE id = $3 AND status = 'running'",
        )
        .arg(error)
        .arg(now_rfc3339())
        .arg(id)
        .execute(tx.ex())
        .await?;
        if r.rows_affected() == 1 {
            chunks::drop_all(tx.ex(), id).await?;
        }
        tx.commit().await?;
        Ok(())
    }

    async fn cancel_job(
        &self,
        id: &str,
        scope: Scope<'_>,
    ) -> Result<Option<JobRecord>, StoreError> {
        let mut tx = self.pool().begin_with(S::DIALECT.begin).await?;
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
                .arg(&now)
                .arg(id)
                .arg(owner)
                .execute(tx.ex())
                .await?;
                sqlx::query(
                    "SELECT COUNT(*) FROM job_owners WHERE job_id = $1 AND cancelled_at IS NULL",
                )
                .arg(id)
                .fetch_one(tx.ex())
                .await?
                .try_get(0)?
            }
        };
        if wanted == 0 {
            let r = sqlx::query(
                "UPDATE jobs SET status = 'cancelled', finished_at = $1, worker_id = NULL, lease_until = NULL \
                 WHERE id = $2 AND status IN ('queued', 'running')",
            )
            .arg(&now)
            .arg(id)
            .execute(tx.ex())
            .await?;
            if r.rows_affected() == 1 {
                chunks::drop_all(tx.ex(), id).await?;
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
            Some(idx) => chunks::release(self, worker, job_id, idx).await,
            None => {
                // A whole job goes back to the queue; a merge is left with an
                // expired lease, for any worker to take over.
                sqlx::query(
                    "UPDATE jobs SET \
                     status = CASE WHEN n_chunks = 0 THEN 'queued' ELSE status END, \
                     started_at = CASE WHEN n_chunks = 0 THEN NULL ELSE started_at END, \
                     done = CASE WHEN n_chunks = 0 THEN 0 ELSE done END, \
                     lease_until = CASE WHEN n_chunks = 0 THEN NULL ELSE 0 END, worker_id = NULL \
                     WHERE id = $1 AND worker_id = $2 AND status = 'running'",
                )
                .arg(job_id)
                .arg(worker)
                .execute(self.db())
                .await?;
                Ok(())
            }
        }
    }

    async fn requeue_if_idle(&self, job_id: &str) -> Result<(), StoreError> {
        sqlx::query(REQUEUE_IDLE_SPLIT_JOB)
            .arg(job_id)
            .execute(self.db())
            .await?;
        Ok(())
    }

    async fn recover_running(&self) -> Result<u64, StoreError> {
        // Left by a process that stopped between storing a result and freeing
        // its chunks' (`free_merged_chunks`).
        chunks::free_results(self.db(), None).await?;
        if !S::DIALECT.single_process {
            return Ok(0);
        }
        let mut tx = self.pool().begin_with(S::DIALECT.begin).await?;
        let chunks = sqlx::query(
            "UPDATE job_chunks SET status = 'queued', worker_id = NULL, lease_until = NULL, done = 0 \
             WHERE status = 'running'",
        )
        .execute(tx.ex())
        .await?;
        // Whole jobs, and split jobs not being merged, are queued again (a
        // split job keeps its finished chunks: `plan_chunks`).
        let whole = sqlx::query(
            "UPDATE jobs SET status = 'queued', started_at = NULL, worker_id = NULL, lease_until = NULL, \
             done = CASE WHEN n_chunks = 0 THEN 0 ELSE done END \
             WHERE status = 'running' AND (n_chunks = 0 OR lease_until IS NULL)",
        )
        .execute(tx.ex())
        .await?;
        let merges = sqlx::query(
            "UPDATE jobs SET worker_id = NULL, lease_until = 0 \
             WHERE status = 'running' AND n_chunks > 0 AND lease_until IS NOT NULL",
        )
        .execute(tx.ex())
        .await?;
        sqlx::query("DELETE FROM workers").execute(tx.ex()).await?;
        tx.commit().await?;
        Ok(chunks.rows_affected() + whole.rows_affected() + merges.rows_affected())
    }

    async fn get_result(&self, job_id: &str) -> Result<Option<(String, Vec<u8>)>, StoreError> {
        let row = sqlx::query("SELECT encoding, body FROM results WHERE job_id = $1")
            .arg(job_id)
            .fetch_optional(self.db())
            .await?;
        Ok(match row {
            Some(r) => Some((r.try_get("encoding")?, r.try_get("body")?)),
            None => None,
        })
    }

    async fn count_jobs(&self, status: JobStatus) -> Result<u64, StoreError> {
        let n: i64 = sqlx::query("SELECT COUNT(*) FROM jobs WHERE status = $1")
            .arg(status.as_str())
            .fetch_one(self.db())
            .await?
            .try_get(0)?;
        Ok(n as u64)
    }
}

/// Records that `owner` wants job `id` (again, if they had cancelled).
async fn own_job<'c, D: SqlDb>(
    ex: impl sqlx::Executor<'c, Database = D>,
    id: &str,
    owner: &str,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO job_owners (owner, job_id, submitted_at) VALUES ($1, $2, $3) \
         ON CONFLICT (owner, job_id) DO UPDATE SET cancelled_at = NULL",
    )
    .arg(owner)
    .arg(id)
    .arg(now_rfc3339())
    .execute(ex)
    .await?;
    Ok(())
}
