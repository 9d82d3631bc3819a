//! Deleting inputs, the bytes each user holds, expiring old results and
//! handing freed space back (`Keeping`).

use std::collections::BTreeMap;

use async_trait::async_trait;

use super::Backend;
use super::driver::{Affected, Arg, Conn, Get};
use crate::store::{DocDeleted, DocKind, Keeping, Scope, StoreError, Usage};

/// The bytes one user (`$1`) holds: the bodies of the documents they posted
/// and of the results of the jobs they own (what `usage` sums per kind).
pub(super) const HELD_BYTES_SQL: &str = "SELECT CAST(\
     (SELECT COALESCE(SUM(LENGTH(d.body)), 0) FROM document_owners o \
      JOIN documents d ON d.id = o.doc_id WHERE o.owner = $1) + \
     (SELECT COALESCE(SUM(LENGTH(r.body)), 0) FROM job_owners o \
      JOIN results r ON r.job_id = o.job_id WHERE o.cancelled_at IS NULL AND o.owner = $1) \
     AS BIGINT)";

#[async_trait]
impl<S: Backend> Keeping for S {
    async fn delete_document(
        &self,
        kind: DocKind,
        id: &str,
        scope: Scope<'_>,
    ) -> Result<DocDeleted, StoreError> {
        let owner = scope.owner();
        // Under the submit lock: no job that uses it is queued meanwhile.
        let mut tx = self.pool().begin_with(S::DIALECT.begin).await?;
        if let Some(lock) = S::DIALECT.submit_lock {
            sqlx::query(lock).execute(tx.ex()).await?;
        }
        let holders = sqlx::query(
            "SELECT o.owner FROM document_owners o JOIN documents d ON d.id = o.doc_id \
             WHERE d.id = $1 AND d.kind = $2",
        )
        .arg(id)
        .arg(kind.as_str())
        .fetch_all(tx.ex())
        .await?
        .iter()
        .map(|r| r.try_get(0))
        .collect::<Result<Vec<String>, _>>()?;
        let exists: bool =
            sqlx::query("SELECT COUNT(*) > 0 FROM documents WHERE id = $1 AND kind = $2")
                .arg(id)
                .arg(kind.as_str())
                .fetch_one(tx.ex())
                .await?
                .try_get(0)?;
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
        .arg(format!("%\"{id}\"%"))
        .arg(owner)
        .fetch_all(tx.ex())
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
                .arg(id)
                .arg(owner)
                .execute(tx.ex())
                .await?;
        } else {
            sqlx::query("DELETE FROM document_owners WHERE doc_id = $1")
                .arg(id)
                .execute(tx.ex())
                .await?;
            sqlx::query("DELETE FROM documents WHERE id = $1")
                .arg(id)
                .execute(tx.ex())
                .await?;
        }
        tx.commit().await?;
        if !others {
            self.reclaim().await?;
        }
        Ok(DocDeleted::Deleted { row: !others })
    }

    async fn usage(&self, user: Option<&str>) -> Result<Vec<Usage>, StoreError> {
        // LENGTH of a blob reads its size, not its pages (SQLite's record
        // header; PostgreSQL's TOAST header).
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
        .arg(user)
        .fetch_all(self.db())
        .await?;
        let mut by_user = BTreeMap::<String, Usage>::new();
        if let Some(u) = user {
            by_user.entry(u.to_string()).or_default();
        }
        for r in &rows {
            let name: String = r.try_get("owner")?;
            let kind: String = r.try_get("kind")?;
            let usage = by_user.entry(name.clone()).or_default();
            usage.user = name;
            let h = usage
                .holding(&kind)
                .ok_or_else(|| StoreError::Corrupt(format!("document kind {kind}")))?;
            h.count = r.try_get::<i64, _>("n")? as u64;
            h.bytes = r.try_get::<i64, _>("bytes")? as u64;
        }
        Ok(by_user
            .into_iter()
            .map(|(user, u)| Usage { user, ..u })
            .collect())
    }

    async fn expire_results(&self, before: &str, reason: &str) -> Result<u64, StoreError> {
        let mut tx = self.pool().begin_with(S::DIALECT.begin).await?;
        let expired = sqlx::query(
            "UPDATE jobs SET status = 'expired', error = $2 WHERE status = 'succeeded' \
             AND id IN (SELECT job_id FROM results WHERE created_at < $1)",
        )
        .arg(before)
        .arg(reason)
        .execute(tx.ex())
        .await?
        .rows_affected();
        sqlx::query(
            "DELETE FROM results WHERE created_at < $1 \
             AND job_id IN (SELECT id FROM jobs WHERE status = 'expired')",
        )
        .arg(before)
        .execute(tx.ex())
        .await?;
        tx.commit().await?;
        if expired > 0 {
            self.reclaim().await?;
        }
        Ok(expired)
    }

    async fn reclaim(&self) -> Result<(), StoreError> {
        if let Some(statement) = S::DIALECT.reclaim {
            sqlx::query(statement).execute(self.db()).await?;
        }
        Ok(())
    }
}
