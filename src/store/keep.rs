//! Keeping the database bounded: deleting inputs, the bytes each user holds
//! (for quotas), expiring old results, and handing freed space back.
//!
//! Both backends run the same SQL (`keep_store!`); only giving space back
//! differs: SQLite's `PRAGMA incremental_vacuum` (the file is in incremental
//! auto-vacuum mode since migration 0005) returns the free pages to the file
//! system; PostgreSQL's autovacuum makes the space of deleted rows reusable
//! (docs/operations.md).

use async_trait::async_trait;
use serde::Serialize;

use super::{DocKind, Scope, StoreError};

/// What `delete_document` did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DocDeleted {
    /// No such document within the caller's scope.
    Missing,
    /// Refused: queued or running jobs use it: the ids the caller may see, and
    /// how many others (other users' jobs, not named).
    InUse(Vec<String>, usize),
    /// Deleted for the caller; `row` is true when the stored document itself
    /// went (no other user had posted it).
    Deleted { row: bool },
}

/// Stored items of one kind a user holds, and their bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, utoipa::ToSchema)]
pub struct Holding {
    pub count: u64,
    pub bytes: u64,
}

/// The storage a user holds: each input they posted and each stored result of a
/// job they own, at its full size (an input or result shared by two users
/// counts for both: either may keep it alone).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, utoipa::ToSchema)]
pub struct Usage {
    pub user: String,
    pub models: Holding,
    pub motions: Holding,
    pub tasks: Holding,
    pub results: Holding,
}

impl Usage {
    /// Bytes in all: models + motions + tasks + results.
    pub fn bytes(&self) -> u64 {
        [self.models, self.motions, self.tasks, self.results]
            .iter()
            .map(|h| h.bytes)
            .sum()
    }

    pub(super) fn holding(&mut self, kind: &str) -> Option<&mut Holding> {
        Some(match kind {
            "model" => &mut self.models,
            "motion" => &mut self.motions,
            "task" => &mut self.tasks,
            "result" => &mut self.results,
            _ => return None,
        })
    }
}

/// Deleting, accounting and expiring stored data.
#[async_trait]
pub trait Keeping: Send + Sync + 'static {
    /// Deletes a document within `scope`, unless a queued or running job uses
    /// it: for one owner their claim on it goes (refused while one of *their*
    /// jobs uses it), and the document itself once nobody else posted it
    /// (refused while *any* job uses it); an administrator deletes it for
    /// everyone. Results of finished jobs that used it are kept.
    async fn delete_document(
        &self,
        kind: DocKind,
        id: &str,
        scope: Scope<'_>,
    ) -> Result<DocDeleted, StoreError>;
    /// The storage of `user`, or of every user holding anything (by name).
    async fn usage(&self, user: Option<&str>) -> Result<Vec<Usage>, StoreError>;
    /// Deletes the results stored before `before` (RFC 3339) and marks their
    /// jobs `expired` with `reason` as their error; returns how many.
    async fn expire_results(&self, before: &str, reason: &str) -> Result<u64, StoreError>;
    /// Hands the space of deleted rows back (SQLite; PostgreSQL: autovacuum).
    async fn reclaim(&self) -> Result<(), StoreError>;
}

/// Implements [`Keeping`] for `$store` (a struct with a `pool` field) on
/// dialect `$d`; `$reclaim` is the statement that hands
/// free space back, if the backend has one.
macro_rules! keep_store {
    ($store:ident, $d:expr, $reclaim:expr) => {
        #[async_trait::async_trait]
        impl $crate::store::Keeping for $store {
            async fn delete_document(
                &self,
                kind: $crate::store::DocKind,
                id: &str,
                scope: $crate::store::Scope<'_>,
            ) -> Result<$crate::store::DocDeleted, $crate::store::StoreError> {
                use sqlx::Row as _;
                use $crate::store::DocDeleted;
                let owner = scope.owner();
                // Under the submit lock: no job that uses it is queued meanwhile.
                let mut tx = self.pool.begin_with($d.begin).await?;
                if let Some(lock) = $d.submit_lock {
                    sqlx::query(lock).execute(&mut *tx).await?;
                }
                let holders: Vec<String> = sqlx::query_scalar(
                    "SELECT o.owner FROM document_owners o JOIN documents d ON d.id = o.doc_id \
                     WHERE d.id = $1 AND d.kind = $2",
                )
                .bind(id)
                .bind(kind.as_str())
                .fetch_all(&mut *tx)
                .await?;
                let exists: bool = sqlx::query_scalar(
                    "SELECT COUNT(*) > 0 FROM documents WHERE id = $1 AND kind = $2",
                )
                .bind(id)
                .bind(kind.as_str())
                .fetch_one(&mut *tx)
                .await?;
                if !exists || owner.is_some_and(|o| !holders.iter().any(|h| h == o)) {
                    return Ok(DocDeleted::Missing);
                }
                let others = owner.is_some_and(|o| holders.iter().any(|h| h != o));
                // Jobs name their inputs by id in their canonical parameters
                // ("model": "m_...", "models": [...], "motion", "task").
                let users = sqlx::query(
                    "SELECT id, CAST(CASE WHEN CAST($2 AS TEXT) IS NULL OR EXISTS (SELECT 1 FROM job_owners o \
                       WHERE o.job_id = jobs.id AND o.owner = $2 AND o.cancelled_at IS NULL) \
                       THEN 1 ELSE 0 END AS BIGINT) AS mine \
                     FROM jobs WHERE status IN ('queued', 'running') AND params LIKE $1 ORDER BY seq",
                )
                .bind(format!("%\"{id}\"%"))
                .bind(owner)
                .fetch_all(&mut *tx)
                .await?;
                let mut named = vec![];
                let mut hidden = 0;
                for r in &users {
                    if r.try_get::<i64, _>("mine")? == 1 {
                        named.push(r.try_get::<String, _>("id")?);
                    } else if !others {
                        hidden += 1;
                    }
                }
                if !named.is_empty() || hidden > 0 {
                    return Ok(DocDeleted::InUse(named, hidden));
                }
                if others {
                    sqlx::query("DELETE FROM document_owners WHERE doc_id = $1 AND owner = $2")
                        .bind(id)
                        .bind(owner)
                        .execute(&mut *tx)
                        .await?;
                } else {
                    sqlx::query("DELETE FROM document_owners WHERE doc_id = $1")
                        .bind(id)
                        .execute(&mut *tx)
                        .await?;
                    sqlx::query("DELETE FROM documents WHERE id = $1")
                        .bind(id)
                        .execute(&mut *tx)
                        .await?;
                }
                tx.commit().await?;
                if !others {
                    $crate::store::Keeping::reclaim(self).await?;
                }
                Ok(DocDeleted::Deleted { row: !others })
            }

            async fn usage(
                &self,
                user: Option<&str>,
            ) -> Result<Vec<$crate::store::Usage>, $crate::store::StoreError> {
                use sqlx::Row as _;
                // LENGTH of a blob reads its size, not its pages (SQLite's
                // record header; PostgreSQL's TOAST header).
                let rows = sqlx::query(
                    "SELECT o.owner AS owner, d.kind AS kind, CAST(COUNT(*) AS BIGINT) AS n, \
                       CAST(COALESCE(SUM(LENGTH(d.body)), 0) AS BIGINT) AS bytes \
                     FROM document_owners o JOIN documents d ON d.id = o.doc_id \
                     WHERE CAST($1 AS TEXT) IS NULL OR o.owner = $1 GROUP BY o.owner, d.kind \
                     UNION ALL \
                     SELECT o.owner AS owner, 'result' AS kind, CAST(COUNT(*) AS BIGINT) AS n, \
                       CAST(COALESCE(SUM(LENGTH(r.body)), 0) AS BIGINT) AS bytes \
                     FROM job_owners o JOIN results r ON r.job_id = o.job_id \
                     WHERE o.cancelled_at IS NULL AND (CAST($1 AS TEXT) IS NULL OR o.owner = $1) \
                     GROUP BY o.owner",
                )
                .bind(user)
                .fetch_all(&self.pool)
                .await?;
                let mut by_user = std::collections::BTreeMap::<String, $crate::store::Usage>::new();
                if let Some(u) = user {
                    by_user.entry(u.to_string()).or_default();
                }
                for r in &rows {
                    let name: String = r.try_get("owner")?;
                    let kind: String = r.try_get("kind")?;
                    let usage = by_user.entry(name.clone()).or_default();
                    usage.user = name;
                    let h = usage.holding(&kind).ok_or_else(|| {
                        $crate::store::StoreError::Corrupt(format!("document kind {kind}"))
                    })?;
                    h.count = r.try_get::<i64, _>("n")? as u64;
                    h.bytes = r.try_get::<i64, _>("bytes")? as u64;
                }
                Ok(by_user
                    .into_iter()
                    .map(|(user, u)| $crate::store::Usage { user, ..u })
                    .collect())
            }

            async fn expire_results(
                &self,
                before: &str,
                reason: &str,
            ) -> Result<u64, $crate::store::StoreError> {
                let mut tx = self.pool.begin_with($d.begin).await?;
                let expired = sqlx::query(
                    "UPDATE jobs SET status = 'expired', error = $2 WHERE status = 'succeeded' \
                     AND id IN (SELECT job_id FROM results WHERE created_at < $1)",
                )
                .bind(before)
                .bind(reason)
                .execute(&mut *tx)
                .await?
                .rows_affected();
                sqlx::query(
                    "DELETE FROM results WHERE created_at < $1 \
                     AND job_id IN (SELECT id FROM jobs WHERE status = 'expired')",
                )
                .bind(before)
                .execute(&mut *tx)
                .await?;
                tx.commit().await?;
                if expired > 0 {
                    $crate::store::Keeping::reclaim(self).await?;
                }
                Ok(expired)
            }

            async fn reclaim(&self) -> Result<(), $crate::store::StoreError> {
                let reclaim: Option<&'static str> = $reclaim;
                if let Some(statement) = reclaim {
                    sqlx::query(statement).execute(&self.pool).await?;
                }
                Ok(())
            }
        }
    };
}

pub(super) use keep_store;

/// How often the result TTL's sweep runs: a quarter of the TTL, between one
/// second and one hour (a result outlives its TTL by at most that).
pub fn sweep_interval(ttl: std::time::Duration) -> std::time::Duration {
    (ttl / 4).clamp(
        std::time::Duration::from_secs(1),
        std::time::Duration::from_secs(3600),
    )
}

/// The bytes one user (`$1`) holds: the bodies of the documents they posted
/// and of the results of the jobs they own (what `usage` sums per kind).
pub(super) const HELD_BYTES_SQL: &str = "SELECT CAST(\
     (SELECT COALESCE(SUM(LENGTH(d.body)), 0) FROM document_owners o \
      JOIN documents d ON d.id = o.doc_id WHERE o.owner = $1) + \
     (SELECT COALESCE(SUM(LENGTH(r.body)), 0) FROM job_owners o \
      JOIN results r ON r.job_id = o.job_id WHERE o.cancelled_at IS NULL AND o.owner = $1) \
     AS BIGINT)";

/// Expires the results older than `ttl` every ttl / 4 (1 s to 1 h), for ever.
pub async fn expire_loop(store: std::sync::Arc<dyn super::Store>, ttl: std::time::Duration) {
    let ttl_ms = i64::try_from(ttl.as_millis()).unwrap_or(i64::MAX);
    let reason = format!(
        "its result was deleted {} s after it was stored (--result-ttl); submit the same \
         request again to recompute it",
        ttl.as_secs()
    );
    let mut tick = tokio::time::interval(sweep_interval(ttl));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let before = super::rfc3339_from_ms(super::now_ms().saturating_sub(ttl_ms));
        match store.expire_results(&before, &reason).await {
            Ok(0) => {}
            Ok(n) => tracing::info!(expired = n, %before, "results past the result TTL deleted"),
            Err(e) => {
                tracing::warn!(error = %e, "result TTL sweep failed; retried at the next turn")
            }
        }
    }
}
