//! The SQL both backends run: every `Store` capability is implemented once for
//! any [`Backend`] (a pool of a [`driver::SqlDb`] and its [`Dialect`]), with the
//! few dialect differences (clock, row locks, transaction start) filled in from
//! the dialect. sqlx binds `$1, $2, ...` by number on SQLite as on PostgreSQL,
//! so the statements are the same text.
//!
//! Claiming: the claim statements pick the oldest candidate row in a subquery
//! with `FOR UPDATE SKIP LOCKED` on PostgreSQL, so concurrent claimers never
//! wait on, nor take, a row another claimer is taking: each gets a different row
//! or none (a plain `FOR UPDATE` would serialise every claimer on the head of the
//! queue; no lock at all would hand one row to two workers). SQLite has one
//! writer at a time; its write transactions start with `BEGIN IMMEDIATE`, which
//! gives the same guarantee.

mod chunks;
mod claim;
mod documents;
pub(crate) mod driver;
mod health;
mod keep;
mod queue;
mod rows;
mod tokens;
mod workers;

use sqlx::Pool;
use sqlx::migrate::Migrator;

use super::StoreError;
use driver::SqlDb;

/// A store on one sqlx driver: its pool and how it spells what differs. Every
/// capability (`Documents`, `Queue`, `Workers`, `Tokens`, `Keeping`, `Health`)
/// is implemented for every `Backend`.
pub(crate) trait Backend: Send + Sync + 'static {
    type Db: SqlDb;
    const DIALECT: Dialect;
    fn pool(&self) -> &Pool<Self::Db>;
    /// The pool as an executor: each statement on a pooled connection.
    fn db(&self) -> impl sqlx::Executor<'_, Database = Self::Db> {
        <Self::Db as SqlDb>::pooled(self.pool())
    }
    /// This build's migrations (applied at open, checked by `/readyz`).
    fn migrator() -> &'static Migrator;
}

/// How a backend spells what differs.
pub struct Dialect {
    /// The current Unix time in milliseconds, as an SQL expression. On
    /// PostgreSQL the database's clock, so hosts with skewed clocks agree on
    /// whose lease expired.
    pub now: &'static str,
    /// Appended to claim subqueries: PostgreSQL ` FOR UPDATE SKIP LOCKED`.
    pub(crate) skip_locked: &'static str,
    /// Appended to a read that must lock its row until commit: ` FOR UPDATE`.
    pub(crate) for_update: &'static str,
    /// Starts a transaction that writes after reading.
    pub(crate) begin: &'static str,
    /// Run first in a submit's transaction so that no two submits, in any
    /// process, count the queue and insert interleaved: on PostgreSQL a
    /// transaction-level advisory lock (`BEGIN` alone lets two processes both
    /// count below a limit and both insert); on SQLite nothing (`BEGIN
    /// IMMEDIATE` already holds the one write lock).
    pub(crate) submit_lock: Option<&'static str>,
    /// An empty byte string literal.
    pub(crate) empty_blob: &'static str,
    /// The next FIFO position of a job.
    pub(crate) next_seq: &'static str,
    /// One process owns the database (SQLite): leases left at start are stale.
    pub(crate) single_process: bool,
    /// The statement that hands the space of deleted rows back, if the backend
    /// has one (SQLite's `PRAGMA incremental_vacuum`; PostgreSQL: autovacuum).
    pub(crate) reclaim: Option<&'static str>,
}

/// The job columns, in `JobRecord` order.
const JOB_COLUMNS: &str = "id, kind, params, status, done, total, error, attempts, created_at, started_at, finished_at, n_chunks";

/// Visibility of a document row (`documents`) to the owner bound at `{owner}`
/// (NULL: everyone's).
const DOC_VISIBLE: &str = "({owner} IS NULL OR EXISTS (SELECT 1 FROM document_owners o \
    WHERE o.doc_id = documents.id AND o.owner = {owner}))";
/// A document's creation time as its owner sees it: when they posted it.
const DOC_CREATED: &str = "COALESCE((SELECT o.posted_at FROM document_owners o \
    WHERE o.doc_id = documents.id AND o.owner = {owner}), documents.created_at)";
/// Visibility of a job row (`jobs`) to the owner bound at `{owner}`.
const JOB_VISIBLE: &str = "({owner} IS NULL OR EXISTS (SELECT 1 FROM job_owners o \
    WHERE o.job_id = jobs.id AND o.owner = {owner}))";
/// When the owner bound at `{owner}` cancelled their interest in a job.
const OWNER_CANCELLED: &str = "(SELECT o.cancelled_at FROM job_owners o \
    WHERE o.job_id = jobs.id AND o.owner = {owner}) AS owner_cancelled";
/// Queues the split job bound at `$1` again when it runs but no chunk of it
/// does (nobody computes it); its progress is that of its finished chunks.
const REQUEUE_IDLE_SPLIT_JOB: &str = "UPDATE jobs SET status = 'queued', started_at = NULL, \
    done = (SELECT CAST(COALESCE(SUM(done), 0) AS BIGINT) FROM job_chunks WHERE job_id = $1) \
    WHERE id = $1 AND status = 'running' AND n_chunks > 0 AND worker_id IS NULL \
    AND NOT EXISTS (SELECT 1 FROM job_chunks WHERE job_id = $1 AND status = 'running')";

impl Dialect {
    /// A statement from a literal template with `{now}`, `{skip_locked}`,
    /// `{for_update}`, `{empty_blob}`, `{next_seq}` and `{jobs}` (the job
    /// columns) filled in. Templates are literals, so the result is SQL-safe.
    fn sql(&self, template: &'static str) -> sqlx::AssertSqlSafe<String> {
        sqlx::AssertSqlSafe(self.expand(template))
    }

    /// `sql` with the ownership clauses `{doc_visible}`, `{doc_created}`,
    /// `{job_visible}` and `{owner_cancelled}` too, their owner being the bind
    /// parameter `owner` (e.g. `"$3"`).
    fn owned_sql(
        &self,
        template: &'static str,
        owner: &'static str,
    ) -> sqlx::AssertSqlSafe<String> {
        sqlx::AssertSqlSafe(
            self.expand(template)
                .replace("{doc_visible}", DOC_VISIBLE)
                .replace("{doc_created}", DOC_CREATED)
                .replace("{job_visible}", JOB_VISIBLE)
                .replace("{owner_cancelled}", OWNER_CANCELLED)
                .replace("{owner}", owner),
        )
    }

    fn expand(&self, template: &str) -> String {
        template
            .replace("{now}", self.now)
            .replace("{skip_locked}", self.skip_locked)
            .replace("{for_update}", self.for_update)
            .replace("{empty_blob}", self.empty_blob)
            .replace("{next_seq}", self.next_seq)
            .replace("{jobs}", JOB_COLUMNS)
    }
}

/// Milliseconds of a lease, as bound to SQL.
fn lease_ms(lease: std::time::Duration) -> i64 {
    lease.as_millis().min(i64::MAX as u128) as i64
}

/// Parses stored JSON text.
fn json(text: &str) -> Result<serde_json::Value, StoreError> {
    serde_json::from_str(text).map_err(StoreError::CorruptJson)
}
