//! The database's health as this process sees it (`Health`).

use async_trait::async_trait;
use sqlx::{ConnectOptions, Connection};

use super::Backend;
use super::driver::{Conn, Get};
use crate::store::{Health, PoolUse, Readiness, StoreError};

#[async_trait]
impl<S: Backend> Health for S {
    async fn readiness(&self) -> Result<Readiness, StoreError> {
        let mut conn = self.pool().connect_options().connect().await?;
        let applied = sqlx::query("SELECT version FROM _sqlx_migrations WHERE success")
            .fetch_all(conn.ex())
            .await?
            .iter()
            .map(|r| r.try_get(0))
            .collect::<Result<Vec<i64>, _>>()?;
        conn.close().await?;
        let expected: Vec<i64> = S::migrator()
            .iter()
            .filter(|m| m.migration_type.is_up_migration())
            .map(|m| m.version)
            .collect();
        let present = expected.iter().filter(|v| applied.contains(v)).count();
        Ok(if present == expected.len() {
            Readiness::Ready
        } else {
            Readiness::Migrating {
                applied: present as u64,
                expected: expected.len() as u64,
            }
        })
    }

    async fn job_counts(&self) -> Result<Vec<(String, String, u64)>, StoreError> {
        let rows = sqlx::query(
            "SELECT kind, status, COUNT(*) FROM jobs GROUP BY kind, status ORDER BY kind, status",
        )
        .fetch_all(self.db())
        .await?;
        rows.iter()
            .map(|r| {
                let n: i64 = r.try_get(2)?;
                Ok((r.try_get(0)?, r.try_get(1)?, n.max(0) as u64))
            })
            .collect()
    }

    async fn oldest_queued(&self) -> Result<Option<String>, StoreError> {
        // First in queue order (the index on status, seq).
        let row =
            sqlx::query("SELECT created_at FROM jobs WHERE status = 'queued' ORDER BY seq LIMIT 1")
                .fetch_optional(self.db())
                .await?;
        Ok(row.map(|r| r.try_get(0)).transpose()?)
    }

    fn pool_use(&self) -> PoolUse {
        let pool = self.pool();
        PoolUse {
            open: pool.size(),
            idle: pool.num_idle() as u32,
            max: pool.options().get_max_connections(),
        }
    }
}
