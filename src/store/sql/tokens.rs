//! Bearer tokens, stored under the hash of their secret.

use async_trait::async_trait;

use super::driver::{Arg, Get};
use super::{Backend, rows};
use crate::store::{StoreError, TokenRecord, Tokens, now_rfc3339};

#[async_trait]
impl<S: Backend> Tokens for S {
    async fn create_token(&self, token: &TokenRecord, hash: &str) -> Result<(), StoreError> {
        sqlx::query(
            "INSERT INTO tokens (id, name, role, hash, created_at) VALUES ($1, $2, $3, $4, $5)",
        )
        .arg(&token.id)
        .arg(&token.name)
        .arg(token.role.as_str())
        .arg(hash)
        .arg(&token.created_at)
        .execute(self.db())
        .await?;
        Ok(())
    }

    async fn list_tokens(&self) -> Result<Vec<TokenRecord>, StoreError> {
        let rows = sqlx::query(
            "SELECT id, name, role, created_at, revoked_at FROM tokens ORDER BY created_at, id",
        )
        .fetch_all(self.db())
        .await?;
        rows.iter().map(rows::token).collect()
    }

    async fn revoke_token(&self, id: &str) -> Result<Option<TokenRecord>, StoreError> {
        sqlx::query("UPDATE tokens SET revoked_at = $1 WHERE id = $2 AND revoked_at IS NULL")
            .arg(now_rfc3339())
            .arg(id)
            .execute(self.db())
            .await?;
        sqlx::query("SELECT id, name, role, created_at, revoked_at FROM tokens WHERE id = $1")
            .arg(id)
            .fetch_optional(self.db())
            .await?
            .map(|r| rows::token(&r))
            .transpose()
    }

    async fn find_token(&self, hash: &str) -> Result<Option<TokenRecord>, StoreError> {
        sqlx::query(
            "SELECT id, name, role, created_at, revoked_at FROM tokens \
             WHERE hash = $1 AND revoked_at IS NULL",
        )
        .arg(hash)
        .fetch_optional(self.db())
        .await?
        .map(|r| rows::token(&r))
        .transpose()
    }

    async fn has_tokens(&self) -> Result<bool, StoreError> {
        let n: i64 = sqlx::query("SELECT COUNT(*) FROM (SELECT 1 FROM tokens LIMIT 1) t")
            .fetch_one(self.db())
            .await?
            .try_get(0)?;
        Ok(n > 0)
    }
}
