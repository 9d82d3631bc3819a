//! Split jobs: planning a job into chunks, a chunk's finish (and who merges),
//! giving a chunk back, the chunks' partial results and the job's progress as
//! the sum of its chunks'.

use std::collections::BTreeSet;
use std::time::Duration;

use sqlx::Executor;

use super::driver::{Affected, Arg, Conn, Get, SqlDb};
use super::{Backend, Dialect, REQUEUE_IDLE_SPLIT_JOB, lease_ms, rows};
use crate::store::{ChunkFinished, ChunkPlan, ChunkRecord, SplitState, StoreError};

/// `Queue::plan_chunks`.
pub(super) async fn plan<S: Backend>(
    store: &S,
    job_id: &str,
    worker: &str,
    chunks: &[ChunkPlan],
) -> Result<bool, StoreError> {
    let mut tx = store.pool().begin_with(S::DIALECT.begin).await?;
    // Chunks finished before the job was re-queued (a stopped process) are
    // kept when the plan has them unchanged; the others are planned afresh.
    // At least one chunk is computed, so that its finish merges.
    let finished = sqlx::query(
        "SELECT idx, start_dir, end_dir FROM job_chunks \
         WHERE job_id = $1 AND status = 'done' AND result IS NOT NULL ORDER BY idx",
    )
    .arg(job_id)
    .fetch_all(tx.ex())
    .await?;
    let mut kept = BTreeSet::new();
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
    .arg(chunks.len() as i64)
    .arg(total as i64)
    .arg(done as i64)
    .arg(job_id)
    .arg(worker)
    .execute(tx.ex())
    .await?;
    if r.rows_affected() != 1 {
        return Ok(false);
    }
    let planned = sqlx::query("SELECT idx FROM job_chunks WHERE job_id = $1")
        .arg(job_id)
        .fetch_all(tx.ex())
        .await?;
    for r in &planned {
        let idx: i64 = r.try_get(0)?;
        if !kept.contains(&(idx as usize)) {
            sqlx::query("DELETE FROM job_chunks WHERE job_id = $1 AND idx = $2")
                .arg(job_id)
                .arg(idx)
                .execute(tx.ex())
                .await?;
        }
    }
    for (i, c) in chunks.iter().enumerate().filter(|(i, _)| !kept.contains(i)) {
        sqlx::query(
            "INSERT INTO job_chunks (job_id, idx, start_dir, end_dir, units, status) \
             VALUES ($1, $2, $3, $4, $5, 'queued')",
        )
        .arg(job_id)
        .arg(i as i64)
        .arg(c.start as i64)
        .arg(c.end as i64)
        .arg(c.units as i64)
        .execute(tx.ex())
        .await?;
    }
    tx.commit().await?;
    Ok(true)
}

/// `Queue::split_state`.
pub(super) async fn split_state<S: Backend>(
    store: &S,
    job_id: &str,
    worker: &str,
    within: Duration,
) -> Result<SplitState, StoreError> {
    let row = sqlx::query(S::DIALECT.sql(
        "SELECT EXISTS (SELECT 1 FROM workers WHERE id <> $1 AND last_heartbeat > {now} - $2) \
         AS others_live, EXISTS (SELECT 1 FROM job_chunks WHERE job_id = $3) AS has_chunks",
    ))
    .arg(worker)
    .arg(lease_ms(within))
    .arg(job_id)
    .fetch_one(store.db())
    .await?;
    Ok(SplitState {
        others_live: row.try_get("others_live")?,
        has_chunks: row.try_get("has_chunks")?,
    })
}

/// `Queue::unsplit`.
pub(super) async fn unsplit<S: Backend>(
    store: &S,
    job_id: &str,
    worker: &str,
) -> Result<bool, StoreError> {
    let mut tx = store.pool().begin_with(S::DIALECT.begin).await?;
    let r = sqlx::query(
        "UPDATE jobs SET n_chunks = 0 WHERE id = $1 AND worker_id = $2 AND status = 'running'",
    )
    .arg(job_id)
    .arg(worker)
    .execute(tx.ex())
    .await?;
    if r.rows_affected() != 1 {
        return Ok(false);
    }
    drop_all(tx.ex(), job_id).await?;
    tx.commit().await?;
    Ok(true)
}

/// `Queue::finish_chunk`.
pub(super) async fn finish<S: Backend>(
    store: &S,
    chunk: &ChunkRecord,
    worker: &str,
    lease: Duration,
    result: &[u8],
) -> Result<ChunkFinished, StoreError> {
    let d = &S::DIALECT;
    let mut tx = store.pool().begin_with(d.begin).await?;
    let r = sqlx::query(
        "UPDATE job_chunks SET status = 'done', result = $1, done = units, worker_id = NULL, \
         lease_until = NULL WHERE job_id = $2 AND idx = $3 AND worker_id = $4 AND status = 'running'",
    )
    .arg(result)
    .arg(&chunk.job_id)
    .arg(chunk.index as i64)
    .arg(worker)
    .execute(tx.ex())
    .await?;
    if r.rows_affected() != 1 {
        return Ok(ChunkFinished::Lost);
    }
    // Then the job row, in the order claims lock them (chunk, job), so the two
    // never deadlock. Of two workers finishing the last chunks at once, the one
    // that locks the job second sees the other's committed chunk and no chunk
    // left: exactly one merges.
    let status: Option<String> =
        sqlx::query(d.sql("SELECT status FROM jobs WHERE id = $1{for_update}"))
            .arg(&chunk.job_id)
            .fetch_optional(tx.ex())
            .await?
            .map(|r| r.try_get(0))
            .transpose()?;
    if status.as_deref() != Some("running") {
        // Cancelled meanwhile: the transaction is rolled back.
        return Ok(ChunkFinished::Lost);
    }
    sum_progress(d, tx.ex(), &chunk.job_id).await?;
    let left: i64 =
        sqlx::query("SELECT COUNT(*) FROM job_chunks WHERE job_id = $1 AND status <> 'done'")
            .arg(&chunk.job_id)
            .fetch_one(tx.ex())
            .await?
            .try_get(0)?;
    let outcome = if left == 0 {
        sqlx::query(
            d.sql("UPDATE jobs SET worker_id = $1, lease_until = {now} + $2 WHERE id = $3"),
        )
        .arg(worker)
        .arg(lease_ms(lease))
        .arg(&chunk.job_id)
        .execute(tx.ex())
        .await?;
        ChunkFinished::Merge
    } else {
        ChunkFinished::Stored
    };
    tx.commit().await?;
    Ok(outcome)
}

/// `Queue::chunk_results`.
pub(super) async fn results<S: Backend>(
    store: &S,
    job_id: &str,
    have: &[(u32, u64, u64)],
) -> Result<Vec<(ChunkRecord, Option<Vec<u8>>)>, StoreError> {
    let rows = sqlx::query(
        "SELECT job_id, idx, start_dir, end_dir, result IS NOT NULL AS stored \
         FROM job_chunks WHERE job_id = $1 ORDER BY idx",
    )
    .arg(job_id)
    .fetch_all(store.db())
    .await?;
    let mut out = Vec::with_capacity(rows.len());
    for r in &rows {
        let chunk = rows::chunk(r)?;
        let held = have.contains(&(chunk.index, chunk.start, chunk.end));
        let result = if r.try_get::<bool, _>("stored")? && !held {
            sqlx::query("SELECT result FROM job_chunks WHERE job_id = $1 AND idx = $2")
                .arg(job_id)
                .arg(chunk.index as i64)
                .fetch_one(store.db())
                .await?
                .try_get(0)?
        } else {
            None
        };
        out.push((chunk, result));
    }
    Ok(out)
}

/// Gives back chunk `idx` of `job_id` that `worker` holds (`Queue::release`).
pub(super) async fn release<S: Backend>(
    store: &S,
    worker: &str,
    job_id: &str,
    idx: u32,
) -> Result<(), StoreError> {
    let mut tx = store.pool().begin_with(S::DIALECT.begin).await?;
    sqlx::query(
        "UPDATE job_chunks SET status = 'queued', worker_id = NULL, lease_until = NULL, done = 0 \
         WHERE job_id = $1 AND idx = $2 AND worker_id = $3 AND status = 'running'",
    )
    .arg(job_id)
    .arg(idx as i64)
    .arg(worker)
    .execute(tx.ex())
    .await?;
    // The last piece of a split job given back: nobody runs the job now, so it
    // is queued again (its finished chunks kept).
    let requeued = sqlx::query(REQUEUE_IDLE_SPLIT_JOB)
        .arg(job_id)
        .execute(tx.ex())
        .await?;
    if requeued.rows_affected() == 0 {
        sum_progress(&S::DIALECT, tx.ex(), job_id).await?;
    }
    tx.commit().await?;
    Ok(())
}

/// A split job's progress: the sum of its chunks'. Skipped while another
/// session holds the job row (the next heartbeat writes it): progress never
/// waits on a row lock.
pub(super) async fn sum_progress<'c, D: SqlDb>(
    d: &Dialect,
    ex: impl Executor<'c, Database = D>,
    job_id: &str,
) -> Result<(), StoreError> {
    sqlx::query(d.sql(
        "UPDATE jobs SET done = (SELECT CAST(COALESCE(SUM(done), 0) AS BIGINT) \
         FROM job_chunks WHERE job_id = $1) \
         WHERE id = (SELECT id FROM jobs WHERE id = $1 AND status = 'running'{skip_locked})",
    ))
    .arg(job_id.to_string())
    .execute(ex)
    .await?;
    Ok(())
}

/// Removes the chunks of a job that ended without a result (failed,
/// cancelled): none stays `running` under a worker that no longer computes it.
/// Their workers learn it at their next heartbeat, and a job submitted again is
/// planned afresh anyway.
pub(super) async fn drop_all<'c, D: SqlDb>(
    ex: impl Executor<'c, Database = D>,
    job_id: &str,
) -> Result<(), StoreError> {
    sqlx::query("DELETE FROM job_chunks WHERE job_id = $1")
        .arg(job_id)
        .execute(ex)
        .await?;
    Ok(())
}

/// Frees the partial results of chunks whose job has its result (of job `id`,
/// or of every job), which nothing reads again.
pub(super) async fn free_results<'c, D: SqlDb>(
    ex: impl Executor<'c, Database = D>,
    id: Option<&str>,
) -> Result<u64, StoreError> {
    let r = sqlx::query(
        "UPDATE job_chunks SET result = NULL WHERE result IS NOT NULL \
         AND (CAST($1 AS TEXT) IS NULL OR job_id = $1) AND job_id IN (SELECT job_id FROM results)",
    )
    .arg(id)
    .execute(ex)
    .await?;
    Ok(r.rows_affected())
}
