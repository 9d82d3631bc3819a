//! Keeping the database bounded: deleting inputs, the bytes each user holds
//! (for quotas), expiring old results, and handing freed space back.
//!
//! Both backends run the same SQL (`sql::keep`); only giving space back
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

/// How often the result TTL's sweep runs: a quarter of the TTL, between one
/// second and one hour (a result outlives its TTL by at most that).
pub(crate) fn sweep_interval(ttl: std::time::Duration) -> std::time::Duration {
    (ttl / 4).clamp(
        std::time::Duration::from_secs(1),
        std::time::Duration::from_secs(3600),
    )
}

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
