//! Storage: inputs (models, motions, tasks), the durable job queue and results, behind one
//! interface (`Store`, the sum of the capabilities `Documents`, `Queue`,
//! `Workers` and `Tokens`) with two backends: embedded SQLite (one machine) and
//! PostgreSQL (many API and worker processes on many hosts). Both run the same
//! SQL (`sql`, over each backend's `sql::Backend`), so the same job code and
//! leases work on both.
//!
//! Work is claimed under a lease: the claimer's `worker_id` and a `lease_until`
//! that its heartbeat extends. A worker that stops heartbeating (kill -9, host
//! lost) loses the lease and any other worker takes the work over; only the
//! lease holder's finish counts, so a result is stored once.

pub mod backup;
pub mod error;
pub mod health;
mod keep;
pub mod postgres;
mod sql;
pub mod sqlite;

use std::sync::Arc;
use std::time::Duration;

use async_trait::async_trait;
use serde::Serialize;
use serde_json::Value;

use crate::access::Role;
pub use crate::access::Scope;
pub use error::StoreError;
pub use health::Health;
pub use health::{PoolUse, Readiness};

/// Kind of stored input document.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DocKind {
    Model,
    Motion,
    Task,
}

impl DocKind {
    pub fn as_str(self) -> &'static str {
        match self {
            DocKind::Model => "model",
            DocKind::Motion => "motion",
            DocKind::Task => "task",
        }
    }
}

/// A stored model, motion or task.
#[derive(Debug, Clone)]
pub struct Document {
    pub id: String,
    pub kind: DocKind,
    pub name: String,
    /// Small JSON summary shown in lists (n_dofs, n_muscles, ...).
    pub summary: Value,
    /// Canonical JSON of the document.
    pub body: Vec<u8>,
    pub created_at: String,
}

/// Job states (docs/api.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
    /// Succeeded, and its result was deleted by the result TTL (`--result-ttl`):
    /// submitting the same request again recomputes it.
    Expired,
}

impl JobStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
            JobStatus::Expired => "expired",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "queued" => JobStatus::Queued,
            "running" => JobStatus::Running,
            "succeeded" => JobStatus::Succeeded,
            "failed" => JobStatus::Failed,
            "cancelled" => JobStatus::Cancelled,
            "expired" => JobStatus::Expired,
            _ => return None,
        })
    }

    pub(crate) fn is_finished(self) -> bool {
        matches!(
            self,
            JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled | JobStatus::Expired
        )
    }
}

/// A job as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRecord {
    pub id: String,
    pub kind: String,
    /// Canonical parameters.
    pub params: Value,
    pub status: JobStatus,
    pub done: u64,
    pub total: u64,
    pub error: Option<String>,
    /// Times the job was started: claims of a whole job; for a split job, the
    /// claims of its most retried chunk.
    pub attempts: u32,
    pub created_at: String,
    pub started_at: Option<String>,
    pub(crate) finished_at: Option<String>,
    /// Split into chunks (computed by several workers, then merged).
    pub split: bool,
}

/// What a process sees when it decides whether to split a job.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SplitState {
    /// A worker process other than the asking one heartbeated within the window.
    pub(crate) others_live: bool,
    /// The job has chunks: it was split before it was queued again (splitting it
    /// again keeps their finished parts, `plan_chunks`).
    pub(crate) has_chunks: bool,
}

/// What `submit_job` did.
#[derive(Debug, Clone, PartialEq)]
pub enum Submitted {
    /// A new job was queued.
    Queued(JobRecord),
    /// An identical job exists (queued, running or succeeded) and is returned;
    /// the submitter now owns it too.
    Existing(JobRecord),
    /// Refused: the whole queue holds `max_queued` jobs.
    QueueFull,
    /// Refused: the submitter already has this many queued or running jobs.
    OwnerBusy(u64),
    /// Refused: the submitter holds this many bytes, at or over
    /// `SubmitLimits::max_owner_bytes`.
    OverQuota(u64),
}

/// What `put_document` did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Put {
    /// The document is new to its poster (and maybe to the database).
    Added,
    /// The poster had posted it before: nothing changed.
    Held,
    /// Refused: the poster holds this many bytes, and the document would take
    /// them over their quota.
    OverQuota(u64),
}

/// Limits `submit_job` enforces atomically with the insert.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SubmitLimits {
    /// Most queued jobs in all.
    pub(crate) max_queued: u64,
    /// Most queued plus running jobs of the submitter (None: no limit).
    pub(crate) max_active_per_owner: Option<u64>,
    /// The submitter's storage quota: no new job (nor a share of an existing
    /// one) once they hold this many bytes (None: no quota).
    pub(crate) max_owner_bytes: Option<u64>,
}

/// A bearer token as stored (never its secret).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TokenRecord {
    pub id: String,
    /// The user the token acts for.
    pub name: String,
    pub role: Role,
    pub created_at: String,
    pub revoked_at: Option<String>,
}

/// One chunk of a split job: directions `start..end` (whole sweep chunks).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChunkRecord {
    pub job_id: String,
    pub index: u32,
    pub start: u64,
    pub end: u64,
}

/// A planned chunk: directions `start..end`, worth `units` of job progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkPlan {
    pub start: u64,
    pub end: u64,
    pub units: u64,
}

/// What a worker claimed, under its lease.
#[derive(Debug, Clone, PartialEq)]
pub enum Work {
    /// A queued job (or one whose holder lost its lease): run it whole or split it.
    Job(JobRecord),
    /// One chunk of a running split job.
    Chunk(JobRecord, ChunkRecord),
    /// A split job whose chunks are all done: merge them into its result.
    Merge(JobRecord),
}

/// Work a worker holds, reported by its heartbeat.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Held {
    pub job_id: String,
    /// None: the job itself (run whole, or merging).
    pub chunk: Option<u32>,
    /// (done, total) of this piece, when it reports progress.
    pub progress: Option<(u64, u64)>,
}

/// What `finish_chunk` did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChunkFinished {
    /// The lease was lost (taken over, or the job was cancelled): nothing stored.
    Lost,
    /// Stored; other chunks are still to be done.
    Stored,
    /// Stored, and it was the last one: the caller now holds the job's lease and merges.
    Merge,
}

/// A worker process as it registers itself.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorkerInfo {
    pub id: String,
    pub host: String,
    pub pid: u32,
    /// Unix milliseconds.
    pub(crate) started_at_ms: i64,
}

/// A worker as stored, for `GET /v1/workers`.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerRecord {
    pub info: WorkerInfo,
    /// Unix milliseconds of the last heartbeat.
    pub(crate) last_heartbeat_ms: i64,
    /// Milliseconds since the last heartbeat, by the database's clock.
    pub(crate) heartbeat_age_ms: i64,
    /// What it holds: [{"job": id, "chunk": index or null}].
    pub current: Value,
}

/// Opens the store named by `url`: a `postgres://` (or `postgresql://`) URL is
/// PostgreSQL with at most `max_connections` pooled connections; anything else is
/// a SQLite file path. Both are migrated on open.
pub async fn open(url: &str, max_connections: u32) -> Result<Arc<dyn Store>, StoreError> {
    if url.starts_with("postgres://") || url.starts_with("postgresql://") {
        Ok(Arc::new(
            postgres::PgStore::open(url, max_connections).await?,
        ))
    } else {
        Ok(Arc::new(
            sqlite::SqliteStore::open(url, max_connections).await?,
        ))
    }
}

/// The database URL for logs: the user-info part (`user:password@`) and the
/// value of every query parameter whose name ends in `password`
/// (`?password=`, `sslpassword=`) replaced by `***`.
pub fn redacted(url: &str) -> String {
    let (base, query) = match url.split_once('?') {
        Some((b, q)) => (b, Some(q)),
        None => (url, None),
    };
    let mut out = match (base.find("://"), base.rfind('@')) {
        (Some(s), Some(at)) if at > s => format!("{}://***{}", &base[..s], &base[at..]),
        _ => base.to_string(),
    };
    if let Some(q) = query {
        let params: Vec<String> = q
            .split('&')
            .map(|p| match p.split_once('=') {
                Some((k, _)) if k.to_ascii_lowercase().ends_with("password") => format!("{k}=***"),
                _ => p.to_string(),
            })
            .collect();
        out.push('?');
        out.push_str(&params.join("&"));
    }
    out
}

/// Input documents (models, motions, tasks), content-addressed, and who posted them.
#[async_trait]
pub trait Documents: Send + Sync + 'static {
    /// Inserts a document unless one with its id exists, and records that
    /// `owner` posted it. With `max_owner_bytes`, a document new to `owner`
    /// that would take what they hold (`Usage::bytes`) over it is refused,
    /// checked and inserted in one transaction that no other upload or submit,
    /// in any process, interleaves with.
    async fn put_document(
        &self,
        doc: &Document,
        owner: &str,
        max_owner_bytes: Option<u64>,
    ) -> Result<Put, StoreError>;
    /// A document, if it exists within `scope`.
    async fn get_document(
        &self,
        kind: DocKind,
        id: &str,
        scope: Scope<'_>,
    ) -> Result<Option<Document>, StoreError>;
    /// The documents of `kind` within `scope`, oldest first (bodies left empty).
    async fn list_documents(
        &self,
        kind: DocKind,
        scope: Scope<'_>,
    ) -> Result<Vec<Document>, StoreError>;
}

/// The durable job queue: submissions, leases on jobs and chunks, results.
#[async_trait]
pub trait Queue: Send + Sync + 'static {
    /// Queues a job unless an identical one is queued, running or succeeded;
    /// a failed, cancelled or expired one is queued again. Either way `owner` owns it
    /// afterwards (and a cancel of theirs is undone). New work is refused when
    /// `limits` are reached; joining existing work never is.
    async fn submit_job(
        &self,
        id: &str,
        kind: &str,
        params: &Value,
        owner: &str,
        limits: SubmitLimits,
    ) -> Result<Submitted, StoreError>;
    /// A job, if it exists within `scope`. An owner who cancelled their interest
    /// in a job that others still want sees it `cancelled`.
    async fn get_job(&self, id: &str, scope: Scope<'_>) -> Result<Option<JobRecord>, StoreError>;
    /// Jobs within `scope` (by the status their owner sees), newest first.
    async fn list_jobs(
        &self,
        status: Option<JobStatus>,
        limit: u32,
        scope: Scope<'_>,
    ) -> Result<Vec<JobRecord>, StoreError>;
    /// Claims work for `worker` under a lease of `lease`: first a job whose
    /// holder's lease expired (taken over, `attempts` + 1); then, for the user
    /// with waiting work and the fewest pieces running (fair share across users),
    /// a chunk of their running split job (queued, or with an expired lease), else
    /// their oldest queued job. Never hands the same unexpired piece to two workers.
    async fn claim(&self, worker: &str, lease: Duration) -> Result<Option<Work>, StoreError>;
    /// Splits a job `worker` holds into `chunks` (in direction order); its
    /// progress total becomes the chunks' units. False when the lease was lost.
    async fn plan_chunks(
        &self,
        job_id: &str,
        worker: &str,
        chunks: &[ChunkPlan],
    ) -> Result<bool, StoreError>;
    /// What decides whether job `job_id` is split ([`SplitState`]), as seen by
    /// `worker` with a liveness window of `within`.
    async fn split_state(
        &self,
        job_id: &str,
        worker: &str,
        within: Duration,
    ) -> Result<SplitState, StoreError>;
    /// Makes a job `worker` holds whole again before it runs whole: drops the
    /// chunks of an earlier split (planned under other chunk sizes), so that an
    /// interruption brings it back as a job to run, not as a merge of parts that
    /// do not exist. False when the lease was lost.
    async fn unsplit(&self, job_id: &str, worker: &str) -> Result<bool, StoreError>;
    /// Extends the leases on what `worker` holds, records their progress and
    /// registers the worker (for `list_workers`). Per held piece: true to go on,
    /// false when the lease is lost or the job is no longer running (cancelled).
    async fn heartbeat(
        &self,
        worker: &WorkerInfo,
        lease: Duration,
        held: &[Held],
    ) -> Result<Vec<bool>, StoreError>;
    /// Stores a chunk's partial result if `worker` still holds it.
    async fn finish_chunk(
        &self,
        chunk: &ChunkRecord,
        worker: &str,
        lease: Duration,
        result: &[u8],
    ) -> Result<ChunkFinished, StoreError>;
    /// Every chunk of a job with its partial result, in order (only done chunks
    /// have one); not read for the chunks in `have` (index, start, end), which
    /// the caller holds.
    async fn chunk_results(
        &self,
        job_id: &str,
        have: &[(u32, u64, u64)],
    ) -> Result<Vec<(ChunkRecord, Option<Vec<u8>>)>, StoreError>;
    /// Marks a running job that `worker` holds succeeded and stores its result,
    /// atomically; false (nothing stored) when `worker` is not the holder. Its
    /// chunks' partial results are kept until `free_merged_chunks`.
    async fn finish_job(
        &self,
        id: &str,
        worker: &str,
        encoding: &str,
        result: &[u8],
    ) -> Result<bool, StoreError>;
    /// Frees the chunks' partial results of job `id` if its result is stored;
    /// returns how many. Separate from `finish_job`, so that waiters hear of
    /// the result first (freeing ~85 MB of blobs takes ~0.08 s); any that a
    /// stop leaves behind are freed by `recover_running`.
    async fn free_merged_chunks(&self, id: &str) -> Result<u64, StoreError>;
    /// Marks a running job failed with a readable error.
    async fn fail_job(&self, id: &str, error: &str) -> Result<(), StoreError>;
    /// Cancels a queued or running job within `scope`; returns the job as the
    /// caller sees it afterwards. For one owner this withdraws only their
    /// interest: the job is cancelled when no owner wants it any more.
    async fn cancel_job(&self, id: &str, scope: Scope<'_>)
    -> Result<Option<JobRecord>, StoreError>;
    /// Gives back what `worker` holds (graceful drain): a chunk or a whole job is
    /// queued again, a merge is left for any worker to take over.
    async fn release(
        &self,
        worker: &str,
        job_id: &str,
        chunk: Option<u32>,
    ) -> Result<(), StoreError>;
    /// Queues a split job again when no chunk of it runs while chunks remain
    /// (its last running chunk was stored or given back, and no worker went on
    /// to claim the next, as at a drain); its finished chunks are kept.
    async fn requeue_if_idle(&self, job_id: &str) -> Result<(), StoreError>;
    /// At the start of a single-process store (SQLite): releases every lease left
    /// by a process that died; returns how many jobs and chunks. PostgreSQL: 0, as
    /// other processes may be alive; expired leases are taken over instead.
    async fn recover_running(&self) -> Result<u64, StoreError>;
    async fn get_result(&self, job_id: &str) -> Result<Option<(String, Vec<u8>)>, StoreError>;
    /// Counts jobs per status.
    async fn count_jobs(&self, status: JobStatus) -> Result<u64, StoreError>;
}

/// The registry of worker processes (they register through `Queue::heartbeat`).
#[async_trait]
pub trait Workers: Send + Sync + 'static {
    /// Removes a worker that stopped gracefully from the workers table.
    async fn deregister_worker(&self, id: &str) -> Result<(), StoreError>;
    /// Workers that heartbeated in the last hour, oldest first.
    async fn list_workers(&self) -> Result<Vec<WorkerRecord>, StoreError>;
}

/// Bearer tokens, stored under the hash of their secret.
#[async_trait]
pub trait Tokens: Send + Sync + 'static {
    /// Stores a new token under the hash of its secret.
    async fn create_token(&self, token: &TokenRecord, hash: &str) -> Result<(), StoreError>;
    /// Every token, revoked ones too, oldest first.
    async fn list_tokens(&self) -> Result<Vec<TokenRecord>, StoreError>;
    /// Revokes a token; returns it afterwards (None: no such id).
    async fn revoke_token(&self, id: &str) -> Result<Option<TokenRecord>, StoreError>;
    /// The unrevoked token whose secret hashes to `hash`.
    async fn find_token(&self, hash: &str) -> Result<Option<TokenRecord>, StoreError>;
    /// True once any token was ever created: from then on every request needs one.
    async fn has_tokens(&self) -> Result<bool, StoreError>;
}

/// The whole storage interface: every capability. Callers that need only some
/// take `&dyn Documents`, `&dyn Queue`, `&dyn Workers`, `&dyn Tokens`,
/// `&dyn Keeping` or `&dyn Health`.
pub trait Store: Documents + Queue + Workers + Tokens + Keeping + Health {}

impl<T: Documents + Queue + Workers + Tokens + Keeping + Health + ?Sized> Store for T {}

pub use keep::{DocDeleted, Usage};
pub use keep::{Keeping, expire_loop};

/// Current Unix time in milliseconds.
pub(crate) fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// Current UTC time in RFC 3339 with milliseconds.
pub(crate) fn now_rfc3339() -> String {
    rfc3339_from_ms(now_ms())
}

/// Unix milliseconds as UTC RFC 3339 with milliseconds.
pub(crate) fn rfc3339_from_ms(unix_ms: i64) -> String {
    let secs = unix_ms.div_euclid(1000);
    let ms = unix_ms.rem_euclid(1000);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{ms:03}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Days since 1970-01-01 to (year, month, day) in the proleptic Gregorian calendar
/// (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// Unix milliseconds of a UTC RFC 3339 time as [`rfc3339_from_ms`] writes it
/// (`YYYY-MM-DDTHH:MM:SS.mmmZ`); None for any other text.
pub(crate) fn ms_from_rfc3339(t: &str) -> Option<i64> {
    let b = t.as_bytes();
    if b.len() != 24
        || b[4] != b'-'
        || b[7] != b'-'
        || b[10] != b'T'
        || b[19] != b'.'
        || b[23] != b'Z'
    {
        return None;
    }
    let num = |r: std::ops::Range<usize>| t.get(r)?.parse::<i64>().ok();
    let (y, m, d) = (num(0..4)?, num(5..7)?, num(8..10)?);
    let (h, mi, s, ms) = (num(11..13)?, num(14..16)?, num(17..19)?, num(20..23)?);
    // Days from civil (H. Hinnant), the inverse of `civil_from_days`.
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y.rem_euclid(400);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    Some(((days * 24 + h) * 60 + mi) * 60_000 + s * 1000 + ms)
}

#[cfg(test)]
mod tests {
    #[test]
    fn rfc3339_times_read_back_to_their_milliseconds() {
        for ms in [0, 951_782_400_123, 1_798_934_400_999, 1_703_462_399_000] {
            let t = super::rfc3339_from_ms(ms);
            assert_eq!(super::ms_from_rfc3339(&t), Some(ms), "{t}");
        }
        assert_eq!(super::ms_from_rfc3339("2026-12-24"), None);
    }

    #[test]
    fn passwords_in_database_urls_are_redacted() {
        use super::redacted;
        assert_eq!(
            redacted(
                "postgres://u:secret@db:5432/mf?sslmode=require&password=hunter2&SSLPassword=x"
            ),
            "postgres://***@db:5432/mf?sslmode=require&password=***&SSLPassword=***"
        );
        assert_eq!(redacted("/var/lib/mf.sqlite"), "/var/lib/mf.sqlite");
        assert_eq!(
            redacted("postgres://db/mf?user=u&password=p@ss"),
            "postgres://db/mf?user=u&password=***"
        );
    }

    #[test]
    fn civil_dates() {
        assert_eq!(super::civil_from_days(0), (1970, 1, 1));
        assert_eq!(super::civil_from_days(20_800), (2026, 12, 13));
        assert_eq!(super::civil_from_days(11_016), (2000, 2, 29));
    }
}
