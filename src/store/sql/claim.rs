//! Claiming work under a lease, in the order `Queue::claim` promises: a job
//! whose holder's lease expired, else the fairest user's next piece (a chunk
//! of their running split job, else their oldest queued job), else anyone's.
//! Every step runs in the claim's one transaction.

use std::time::Duration;

use sqlx::Transaction;

use super::driver::{Arg, Conn, Get, SqlDb};
use super::{Backend, Dialect, lease_ms, rows};
use crate::store::{StoreError, Work, now_rfc3339};

/// The claim's transaction.
type Tx<D> = Transaction<'static, D>;

pub(super) async fn claim<S: Backend>(
    store: &S,
    worker: &str,
    lease: Duration,
) -> Result<Option<Work>, StoreError> {
    let d = &S::DIALECT;
    let lease = lease_ms(lease);
    let mut tx = store.pool().begin_with(d.begin).await?;
    let work = match take_expired(&mut tx, d, worker, lease).await? {
        Some(work) => Some(work),
        None => match fairest_owner(&mut tx, d).await? {
            Some(owner) => next_piece(&mut tx, d, worker, lease, &owner).await?,
            None => None,
        },
    };
    tx.commit().await?;
    Ok(work)
}

/// Step 1: a job whose holder's lease expired: run it again, or merge its chunks.
/// Either way its work was interrupted: one more attempt.
async fn take_expired<D: SqlDb>(
    tx: &mut Tx<D>,
    d: &Dialect,
    worker: &str,
    lease: i64,
) -> Result<Option<Work>, StoreError> {
    let taken = sqlx::query(d.sql(
        "UPDATE jobs SET worker_id = $1, lease_until = {now} + $2, attempts = attempts + 1 \
         WHERE seq = (SELECT seq FROM jobs WHERE status = 'running' AND lease_until < {now} \
           ORDER BY seq LIMIT 1{skip_locked}) \
         RETURNING {jobs}, n_chunks",
    ))
    .arg(worker)
    .arg(lease)
    .fetch_optional(tx.ex())
    .await?;
    let Some(row) = taken else {
        return Ok(None);
    };
    let job = rows::job(&row)?;
    let split = row.try_get::<i64, _>("n_chunks")? > 0;
    Ok(Some(if split {
        Work::Merge(job)
    } else {
        Work::Job(job)
    }))
}

/// Step 2, fair share: of the users with work waiting (queued jobs, or chunks of
/// their running split jobs), the one with the fewest pieces running now;
/// among equals, the one whose last job started longest ago (never: first),
/// then the oldest waiting work. Users take turns, so a flood of one user's
/// jobs delays another user's job by at most one piece per worker.
async fn fairest_owner<D: SqlDb>(
    tx: &mut Tx<D>,
    d: &Dialect,
) -> Result<Option<String>, StoreError> {
    let row = sqlx::query(d.sql(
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
    .fetch_optional(tx.ex())
    .await?;
    Ok(row.map(|r| r.try_get(0)).transpose()?)
}

/// Step 3, that user's work: a chunk of a running split job (started jobs finish
/// first), else their oldest queued job. Another claimer may have taken those
/// rows a moment ago (PostgreSQL skips locked rows): then anyone's.
async fn next_piece<D: SqlDb>(
    tx: &mut Tx<D>,
    d: &Dialect,
    worker: &str,
    lease: i64,
    owner: &str,
) -> Result<Option<Work>, StoreError> {
    for owner in [Some(owner), None] {
        if let Some(work) = chunk(tx, d, worker, lease, owner).await? {
            return Ok(Some(work));
        }
        if let Some(work) = queued_job(tx, d, worker, lease, owner).await? {
            return Ok(Some(work));
        }
    }
    Ok(None)
}

/// The first waiting chunk (queued, or with an expired lease) of `owner`'s
/// (None: anyone's) running split jobs, in job then chunk order; not while a
/// worker holds the job whole (e.g. re-planning it after a stop).
async fn chunk<D: SqlDb>(
    tx: &mut Tx<D>,
    d: &Dialect,
    worker: &str,
    lease: i64,
    owner: Option<&str>,
) -> Result<Option<Work>, StoreError> {
    let row = sqlx::query(d.sql(
        "UPDATE job_chunks SET status = 'running', worker_id = $1, lease_until = {now} + $2, \
         attempts = attempts + 1, done = 0 \
         WHERE (job_id, idx) = (SELECT c.job_id, c.idx FROM job_chunks c \
           WHERE (c.status = 'queued' OR (c.status = 'running' AND c.lease_until < {now})) \
           AND EXISTS (SELECT 1 FROM jobs j WHERE j.id = c.job_id AND j.status = 'running' \
             AND j.worker_id IS NULL AND ($3 IS NULL OR j.owner = $3)) \
           ORDER BY (SELECT j.seq FROM jobs j WHERE j.id = c.job_id), c.idx LIMIT 1{skip_locked}) \
         RETURNING job_id, idx, start_dir, end_dir, attempts",
    ))
    .arg(worker)
    .arg(lease)
    .arg(owner)
    .fetch_optional(tx.ex())
    .await?;
    let Some(row) = row else {
        return Ok(None);
    };
    let chunk = rows::chunk(&row)?;
    // A chunk started again was interrupted (its worker lost or stopped): one
    // more attempt of the job. Only then is the job row touched, so claims do
    // not queue behind its lock.
    if row.try_get::<i64, _>("attempts")? > 1 {
        sqlx::query("UPDATE jobs SET attempts = attempts + 1 WHERE id = $1")
            .arg(&chunk.job_id)
            .execute(tx.ex())
            .await?;
    }
    let job = sqlx::query(d.sql("SELECT {jobs} FROM jobs WHERE id = $1"))
        .arg(&chunk.job_id)
        .fetch_one(tx.ex())
        .await?;
    Ok(Some(Work::Chunk(rows::job(&job)?, chunk)))
}

/// The oldest queued job of `owner` (None: anyone's), started.
async fn queued_job<D: SqlDb>(
    tx: &mut Tx<D>,
    d: &Dialect,
    worker: &str,
    lease: i64,
    owner: Option<&str>,
) -> Result<Option<Work>, StoreError> {
    let row = sqlx::query(d.sql(
        "UPDATE jobs SET status = 'running', started_at = $3, attempts = attempts + 1, \
         worker_id = $1, lease_until = {now} + $2 \
         WHERE seq = (SELECT seq FROM jobs WHERE status = 'queued' AND ($4 IS NULL OR owner = $4) \
           ORDER BY seq LIMIT 1{skip_locked}) \
         RETURNING {jobs}",
    ))
    .arg(worker)
    .arg(lease)
    .arg(now_rfc3339())
    .arg(owner)
    .fetch_optional(tx.ex())
    .await?;
    row.map(|r| Ok(Work::Job(rows::job(&r)?))).transpose()
}
