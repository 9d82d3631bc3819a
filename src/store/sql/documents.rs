//! Input documents, content-addressed, and who posted them.

use async_trait::async_trait;

use super::driver::{Affected, Arg, Conn, Get, SqlDb};
use super::keep::HELD_BYTES_SQL;
use super::{Backend, rows};
use crate::store::{DocKind, Document, Documents, Put, Scope, StoreError};

#[async_trait]
impl<S: Backend> Documents for S {
    async fn put_document(
        &self,
        doc: &Document,
        owner: &str,
        max_owner_bytes: Option<u64>,
    ) -> Result<Put, StoreError> {
        let mut tx = self.pool().begin_with(S::DIALECT.begin).await?;
        if let Some(max) = max_owner_bytes {
            if let Some(lock) = S::DIALECT.submit_lock {
                sqlx::query(lock).execute(tx.ex()).await?;
            }
            let posted: bool = sqlx::query(
                "SELECT COUNT(*) > 0 FROM document_owners WHERE owner = $1 AND doc_id = $2",
            )
            .arg(owner)
            .arg(&doc.id)
            .fetch_one(tx.ex())
            .await?
            .try_get(0)?;
            if posted {
                return Ok(Put::Held);
            }
            let held = held_bytes(tx.ex(), owner).await?;
            if held.saturating_add(doc.body.len() as u64) > max {
                return Ok(Put::OverQuota(held));
            }
        }
        sqlx::query(
            "INSERT INTO documents (id, kind, name, summary, body, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (id) DO NOTHING",
        )
        .arg(&doc.id)
        .arg(doc.kind.as_str())
        .arg(&doc.name)
        .arg(doc.summary.to_string())
        .arg(&doc.body)
        .arg(&doc.created_at)
        .execute(tx.ex())
        .await?;
        let r = sqlx::query(
            "INSERT INTO document_owners (owner, doc_id, posted_at) VALUES ($1, $2, $3) \
             ON CONFLICT (owner, doc_id) DO NOTHING",
        )
        .arg(owner)
        .arg(&doc.id)
        .arg(&doc.created_at)
        .execute(tx.ex())
        .await?;
        tx.commit().await?;
        Ok(if r.rows_affected() == 1 {
            Put::Added
        } else {
            Put::Held
        })
    }

    async fn get_document(
        &self,
        kind: DocKind,
        id: &str,
        scope: Scope<'_>,
    ) -> Result<Option<Document>, StoreError> {
        let row = sqlx::query(S::DIALECT.owned_sql(
            "SELECT id, name, summary, body, {doc_created} AS created_at FROM documents \
             WHERE kind = $1 AND id = $2 AND {doc_visible}",
            "$3",
        ))
        .arg(kind.as_str())
        .arg(id)
        .arg(scope.owner())
        .fetch_optional(self.db())
        .await?;
        row.map(|r| rows::document(kind, &r)).transpose()
    }

    async fn list_documents(
        &self,
        kind: DocKind,
        scope: Scope<'_>,
    ) -> Result<Vec<Document>, StoreError> {
        let rows = sqlx::query(S::DIALECT.owned_sql(
            "SELECT * FROM (SELECT id, name, summary, {empty_blob} AS body, \
             {doc_created} AS created_at FROM documents WHERE kind = $1 AND {doc_visible}) d \
             ORDER BY created_at, id",
            "$2",
        ))
        .arg(kind.as_str())
        .arg(scope.owner())
        .fetch_all(self.db())
        .await?;
        rows.iter().map(|r| rows::document(kind, r)).collect()
    }
}

/// The bytes `owner` holds: documents they posted and results of jobs they own
/// (`Usage::bytes`).
pub(super) async fn held_bytes<'c, D: SqlDb>(
    ex: impl sqlx::Executor<'c, Database = D>,
    owner: &str,
) -> Result<u64, StoreError> {
    let held: i64 = sqlx::query(HELD_BYTES_SQL)
        .arg(owner)
        .fetch_one(ex)
        .await?
        .try_get(0)?;
    Ok(held as u64)
}
