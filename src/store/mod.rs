//! Storage: inputs (models, motions), the durable job queue and results, behind one
//! interface (`Store`) so another backend (PostgreSQL) can be added without
//! touching handlers or engines.

pub mod codec;
pub mod sqlite;

use async_trait::async_trait;
use serde::Serialize;
use serde_json::Value;

/// Kind of stored input document.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DocKind {
    Model,
    Motion,
}

impl DocKind {
    pub fn as_str(self) -> &'static str {
        match self {
            DocKind::Model => "model",
            DocKind::Motion => "motion",
        }
    }
}

/// A stored model or motion.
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

/// Job states (API.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "queued" => JobStatus::Queued,
            "running" => JobStatus::Running,
            "succeeded" => JobStatus::Succeeded,
            "failed" => JobStatus::Failed,
            "cancelled" => JobStatus::Cancelled,
            _ => return None,
        })
    }

    pub fn is_finished(self) -> bool {
        matches!(
            self,
            JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled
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
    pub attempts: u32,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
}

/// What `submit_job` did.
#[derive(Debug, Clone, PartialEq)]
pub enum Submitted {
    /// A new job was queued.
    Queued(JobRecord),
    /// An identical job exists (queued, running or succeeded) and is returned.
    Existing(JobRecord),
}

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database error: {0}")]
    Database(String),
    #[error("stored data is corrupt: {0}")]
    Corrupt(String),
}

/// The storage interface.
#[async_trait]
pub trait Store: Send + Sync + 'static {
    /// Inserts a document unless one with its id exists; true when newly inserted.
    async fn put_document(&self, doc: &Document) -> Result<bool, StoreError>;
    async fn get_document(&self, kind: DocKind, id: &str) -> Result<Option<Document>, StoreError>;
    async fn list_documents(&self, kind: DocKind) -> Result<Vec<Document>, StoreError>;

    /// Queues a job unless an identical one is queued, running or succeeded;
    /// a failed or cancelled one is queued again. Refuses (None) when `max_queued`
    /// jobs are already queued.
    async fn submit_job(
        &self,
        id: &str,
        kind: &str,
        params: &Value,
        max_queued: u64,
    ) -> Result<Option<Submitted>, StoreError>;
    async fn get_job(&self, id: &str) -> Result<Option<JobRecord>, StoreError>;
    async fn list_jobs(
        &self,
        status: Option<JobStatus>,
        limit: u32,
    ) -> Result<Vec<JobRecord>, StoreError>;
    /// Claims the oldest queued job: marks it running and returns it.
    async fn claim_job(&self) -> Result<Option<JobRecord>, StoreError>;
    async fn set_progress(&self, id: &str, done: u64, total: u64) -> Result<(), StoreError>;
    /// Marks a running job succeeded and stores its result, atomically.
    async fn finish_job(&self, id: &str, encoding: &str, result: &[u8]) -> Result<(), StoreError>;
    /// Marks a running job failed with a readable error.
    async fn fail_job(&self, id: &str, error: &str) -> Result<(), StoreError>;
    /// Cancels a queued or running job; returns the job as it is afterwards.
    async fn cancel_job(&self, id: &str) -> Result<Option<JobRecord>, StoreError>;
    /// Puts a running job back in the queue (shutdown, crash recovery).
    async fn requeue_job(&self, id: &str) -> Result<(), StoreError>;
    /// Re-queues every job left `running` by a process that died; returns how many.
    async fn recover_running(&self) -> Result<u64, StoreError>;
    async fn get_result(&self, job_id: &str) -> Result<Option<(String, Vec<u8>)>, StoreError>;
    /// Counts jobs per status.
    async fn count_jobs(&self, status: JobStatus) -> Result<u64, StoreError>;
}

/// Current UTC time in RFC 3339 with milliseconds.
pub fn now_rfc3339() -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let secs = now.as_secs() as i64;
    let ms = now.subsec_millis();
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

#[cfg(test)]
mod tests {
    #[test]
    fn civil_dates() {
        assert_eq!(super::civil_from_days(0), (1970, 1, 1));
        assert_eq!(super::civil_from_days(20_800), (2026, 12, 13));
        assert_eq!(super::civil_from_days(11_016), (2000, 2, 29));
    }
}
