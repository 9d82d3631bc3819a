//! The registry of worker processes, and their heartbeats, which extend the
//! leases on what they hold and register them.

use std::time::Duration;

use async_trait::async_trait;
use serde_json::Value;

use super::driver::{Affected, Arg, Get};
use super::{Backend, chunks, json, lease_ms};
use crate::store::{Held, StoreError, WorkerInfo, WorkerRecord, Workers};

/// `Queue::heartbeat`.
pub(super) async fn heartbeat<S: Backend>(
    store: &S,
    worker: &WorkerInfo,
    lease: Duration,
    held: &[Held],
) -> Result<Vec<bool>, StoreError> {
    let d = &S::DIALECT;
    let lease = lease_ms(lease);
    let mut alive = Vec::with_capacity(held.len());
    for h in held {
        let (done, total) = match h.progress {
            Some((d, t)) => (Some(d as i64), Some(t as i64)),
            None => (None, None),
        };
        let r = match h.chunk {
            Some(idx) => {
                sqlx::query(d.sql(
                    "UPDATE job_chunks SET lease_until = {now} + $1, done = COALESCE($2, done) \
                     WHERE job_id = $3 AND idx = $4 AND worker_id = $5 AND status = 'running' \
                     AND EXISTS (SELECT 1 FROM jobs WHERE id = $3 AND status = 'running')",
                ))
                .arg(lease)
                .arg(done)
                .arg(&h.job_id)
                .arg(idx as i64)
                .arg(&worker.id)
                .execute(store.db())
                .await?
            }
            None => {
                sqlx::query(d.sql(
                    "UPDATE jobs SET lease_until = {now} + $1, done = COALESCE($2, done), \
                     total = COALESCE($3, total) \
                     WHERE id = $4 AND worker_id = $5 AND status = 'running'",
                ))
                .arg(lease)
                .arg(done)
                .arg(total)
                .arg(&h.job_id)
                .arg(&worker.id)
                .execute(store.db())
                .await?
            }
        };
        let ok = r.rows_affected() == 1;
        if ok && h.chunk.is_some() {
            chunks::sum_progress(d, store.db(), &h.job_id).await?;
        }
        alive.push(ok);
    }
    let current: Vec<Value> = held
        .iter()
        .map(|h| serde_json::json!({"job": h.job_id, "chunk": h.chunk}))
        .collect();
    sqlx::query(d.sql(
        "INSERT INTO workers (id, host, pid, started_at, last_heartbeat, current) \
         VALUES ($1, $2, $3, $4, {now}, $5) ON CONFLICT (id) DO UPDATE \
         SET last_heartbeat = excluded.last_heartbeat, current = excluded.current",
    ))
    .arg(&worker.id)
    .arg(&worker.host)
    .arg(i64::from(worker.pid))
    .arg(worker.started_at_ms)
    .arg(Value::from(current).to_string())
    .execute(store.db())
    .await?;
    // Workers silent for a day are gone for good (killed, host lost).
    sqlx::query(d.sql("DELETE FROM workers WHERE last_heartbeat < {now} - 86400000"))
        .execute(store.db())
        .await?;
    Ok(alive)
}

#[async_trait]
impl<S: Backend> Workers for S {
    async fn deregister_worker(&self, id: &str) -> Result<(), StoreError> {
        sqlx::query("DELETE FROM workers WHERE id = $1")
            .arg(id)
            .execute(self.db())
            .await?;
        Ok(())
    }

    async fn list_workers(&self) -> Result<Vec<WorkerRecord>, StoreError> {
        let rows = sqlx::query(S::DIALECT.sql(
            "SELECT id, host, pid, started_at, last_heartbeat, current, {now} - last_heartbeat AS age \
             FROM workers WHERE last_heartbeat > {now} - 3600000 ORDER BY started_at, id",
        ))
        .fetch_all(self.db())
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
