//! The JSON bodies the service answers with (other than a kind's result, see
//! `results`), as types: each handler returns one, and the OpenAPI spec
//! describes the same type, so the two cannot drift apart.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::ToSchema;

use crate::access::Role;
use crate::store::{JobRecord, JobStatus, TokenRecord, Usage};

/// `GET /healthz` and `GET /readyz`.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// `ok` (`/healthz`: the process serves) or `ready` (`/readyz`: and the
    /// database answers with every migration applied).
    #[schema(example = "ok")]
    pub status: String,
}

/// Progress of a job in work units (directions, iterations, ...).
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct Progress {
    pub done: u64,
    pub total: u64,
}

/// Where to read a job and its outputs.
#[derive(Debug, Serialize, ToSchema)]
pub(crate) struct JobLinks {
    /// `/v1/jobs/{id}`.
    #[serde(rename = "self")]
    pub this: String,
    /// `/v1/jobs/{id}/result`.
    pub result: String,
}

/// A job as clients see it (docs/api.md).
#[derive(Debug, Serialize, ToSchema)]
pub struct Job {
    /// Derived from the kind and the canonical parameters.
    pub id: String,
    pub kind: String,
    pub status: JobStatus,
    /// Live while it runs in this process.
    pub progress: Progress,
    /// Where it is: `queued`, `solving`, `merging` (split jobs), `storing`
    /// or `done`; progress counts the solving only.
    #[schema(example = "solving")]
    pub phase: &'static str,
    /// RFC 3339, UTC.
    pub created_at: String,
    pub started_at: Option<String>,
    pub(crate) finished_at: Option<String>,
    /// Why it failed (`failed`), or why its result is gone (`expired`).
    pub error: Option<String>,
    /// Times it was started (takeovers after a lost lease count).
    pub attempts: u32,
    /// The canonical parameters (defaults filled in).
    #[schema(value_type = Object)]
    pub params: Value,
    pub(crate) links: JobLinks,
    /// Figure files drawn for this kind: `GET /v1/jobs/{id}/figures/{file}`.
    pub figures: Vec<String>,
    /// `POST /v1/jobs` only: true when the job had already succeeded (cache hit).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cached: Option<bool>,
}

impl Job {
    /// The view of `job`, with `progress` (live progress when it runs here).
    pub fn new(job: &JobRecord, progress: Progress, phase: &'static str) -> Job {
        Job {
            id: job.id.clone(),
            kind: job.kind.clone(),
            status: job.status,
            progress,
            phase,
            created_at: job.created_at.clone(),
            started_at: job.started_at.clone(),
            finished_at: job.finished_at.clone(),
            error: job.error.clone(),
            attempts: job.attempts,
            params: job.params.clone(),
            links: JobLinks {
                this: format!("/v1/jobs/{}", job.id),
                result: format!("/v1/jobs/{}/result", job.id),
            },
            figures: crate::jobs::kinds::find(&job.kind)
                .map_or(&[][..], |k| k.figures())
                .iter()
                .map(|f| format!("{}.svg", f.name))
                .collect(),
            cached: None,
        }
    }
}

/// `GET /v1/jobs`.
#[derive(Debug, Serialize, ToSchema)]
pub(crate) struct JobList {
    /// Newest first.
    pub jobs: Vec<Job>,
}

/// A muscle of a stored model (FORMAT.md).
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct Muscle {
    pub name: String,
    /// Newtons.
    pub max_isometric_force: f64,
    pub force_scale: f64,
    /// Metres; needed by velocity analyses only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimal_fiber_length: Option<f64>,
}

/// A stored model in canonical form, with its id (FORMAT.md).
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct Model {
    #[serde(default)]
    pub id: String,
    pub name: String,
    pub dofs: Vec<String>,
    pub muscles: Vec<Muscle>,
    /// R, one row per dof, one column per muscle (metres).
    pub moment_arms: Vec<Vec<f64>>,
    /// `rotational` or `translational` per dof (absent: all rotational).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dof_kinds: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// Degrees, one per dof.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub posture_deg: Option<Vec<f64>>,
    /// J, 6 rows (vx vy vz wx wy wz), one column per dof.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub endpoint_jacobian: Option<Vec<Vec<f64>>>,
    /// What the converter found and did (FORMAT.md, `conversion`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub conversion: Option<serde_json::Value>,
}

/// A stored model as listed.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct ModelSummary {
    pub id: String,
    pub name: String,
    pub n_dofs: usize,
    pub n_muscles: usize,
}

/// `POST /v1/models`: the stored model's summary and what it can be used for.
#[derive(Debug, Serialize, ToSchema)]
pub struct ModelStored {
    #[serde(flatten)]
    pub summary: ModelSummary,
    pub dofs: Vec<String>,
    /// Muscle names, in column order.
    pub muscles: Vec<String>,
    /// Force analyses need it.
    pub(crate) has_endpoint_jacobian: bool,
    /// Velocity analyses need every muscle's.
    pub(crate) has_fiber_lengths: bool,
}

/// `GET /v1/models`.
#[derive(Debug, Serialize, ToSchema)]
pub(crate) struct ModelList {
    /// Oldest first.
    pub models: Vec<ModelSummary>,
}

/// A stored motion in canonical JSON form, with its id (FORMAT.md).
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct Motion {
    #[serde(default)]
    pub id: String,
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    pub dofs: Vec<String>,
    /// Seconds between postures (uniform timing), or `times`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Seconds, one per posture (non-uniform timing).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub times: Option<Vec<f64>>,
    /// One row per posture, one column per dof; or `angles_rad`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angles_deg: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) angles_rad: Option<Vec<Vec<f64>>>,
    /// Muscles of the per-posture moment arms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub muscles: Option<Vec<String>>,
    /// Per posture, R (one row per dof, one column per muscle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub moment_arms: Option<Vec<Vec<Vec<f64>>>>,
    /// Per posture, one value per muscle of `muscles`: musculotendon lengths
    /// (m), force scales, passive fibre forces along the tendon (N).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lengths: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_scales: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub passive_forces: Option<Vec<Vec<f64>>>,
    /// Per posture, J (6 rows vx vy vz wx wy wz, one column per dof).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub endpoint_jacobians: Option<Vec<Vec<Vec<f64>>>>,
    /// What the converter found and did (FORMAT.md, `conversion`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub conversion: Option<serde_json::Value>,
}

/// A stored motion as listed.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct MotionSummary {
    pub id: String,
    pub name: String,
    pub n_dofs: usize,
    pub(crate) n_postures: usize,
    pub n_intervals: usize,
}

/// `POST /v1/motions`.
#[derive(Debug, Serialize, ToSchema)]
pub struct MotionStored {
    #[serde(flatten)]
    pub summary: MotionSummary,
    pub dofs: Vec<String>,
    pub(crate) posture_dependent_moment_arms: bool,
}

/// `GET /v1/motions`.
#[derive(Debug, Serialize, ToSchema)]
pub(crate) struct MotionList {
    /// Oldest first.
    pub motions: Vec<MotionSummary>,
}

/// A stored task in canonical JSON form, with its id: the generalized forces
/// (or endpoint force) to be produced at each time (`model::task`).
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct Task {
    #[serde(default)]
    pub id: String,
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// Strictly increasing times, s.
    pub times: Vec<f64>,
    /// The dofs of `generalized_forces`' columns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dofs: Option<Vec<String>>,
    /// `rotational` or `translational`, one per dof, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dof_kinds: Option<Vec<String>>,
    /// One row per time, one value per dof: N m (rotational), N (translational).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generalized_forces: Option<Vec<Vec<f64>>>,
    /// One `[fx, fy, fz]` or `[fx, fy, fz, mx, my, mz]` per time, in ground.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub endpoint_force: Option<Vec<Vec<f64>>>,
    /// Columns of an OpenSim file that are not generalized forces.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ignored_columns: Option<Vec<String>>,
}

/// A stored task as listed.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct TaskSummary {
    pub id: String,
    pub name: String,
    pub n_frames: usize,
    /// Generalized-force columns (0 for an endpoint-force task).
    pub n_dofs: usize,
    /// First and last time, s.
    pub time_range: [f64; 2],
    /// `generalized_forces` or `endpoint_force`.
    pub load: String,
}

/// `POST /v1/tasks`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TaskStored {
    #[serde(flatten)]
    pub summary: TaskSummary,
    pub dofs: Vec<String>,
    /// Columns of an OpenSim file that were not generalized forces (ignored).
    pub ignored_columns: Vec<String>,
}

/// `GET /v1/tasks`.
#[derive(Debug, Serialize, ToSchema)]
pub(crate) struct TaskList {
    /// Oldest first.
    pub tasks: Vec<TaskSummary>,
}

/// The body of `POST /v1/tokens` (read field by field, so that every wrong
/// field is named).
#[derive(Debug, ToSchema)]
pub struct NewToken {
    /// The user the token acts for: 1 to 64 letters, digits, `.`, `_`, `-`, `@`.
    #[schema(example = "ana", pattern = "^[A-Za-z0-9._@-]{1,64}$")]
    pub name: String,
    pub role: Role,
}

/// A bearer token (never its secret).
#[derive(Debug, Serialize, ToSchema)]
pub struct Token {
    /// `tok_...`.
    pub id: String,
    /// The user it acts for.
    pub name: String,
    pub role: Role,
    pub created_at: String,
    pub revoked_at: Option<String>,
}

impl From<&TokenRecord> for Token {
    fn from(t: &TokenRecord) -> Token {
        Token {
            id: t.id.clone(),
            name: t.name.clone(),
            role: t.role,
            created_at: t.created_at.clone(),
            revoked_at: t.revoked_at.clone(),
        }
    }
}

/// A token just created, with its secret (shown once).
#[derive(Debug, Serialize, ToSchema)]
pub(crate) struct TokenCreated {
    #[serde(flatten)]
    pub record: Token,
    /// The secret to send as `Authorization: Bearer <token>`.
    pub token: String,
}

/// `GET /v1/tokens`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TokenList {
    /// Oldest first, revoked ones too.
    pub tokens: Vec<Token>,
}

/// Per-user limits (0: none).
#[derive(Debug, Serialize, ToSchema)]
pub struct Limits {
    pub active_jobs: u64,
    pub(crate) directions_per_job: u64,
    pub(crate) iterations_per_job: u64,
    pub(crate) requests_per_second: f64,
    pub burst: f64,
}

/// `GET /v1/me`.
#[derive(Debug, Serialize, ToSchema)]
pub struct Me {
    pub user: String,
    pub role: Role,
    /// Token id (none in anonymous mode).
    pub token: Option<String>,
    pub anonymous: bool,
    /// The limits that apply (none for administrators).
    pub limits: Option<Limits>,
    /// The bytes of models, motions, tasks and results they hold, and their quota.
    pub storage: Storage,
}

/// A piece of work a worker holds.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct HeldPiece {
    pub job: String,
    /// None: the whole job (run whole, or merging).
    pub chunk: Option<u32>,
}

/// A worker process.
#[derive(Debug, Serialize, ToSchema)]
pub struct Worker {
    pub id: String,
    pub host: String,
    pub pid: u32,
    pub started_at: String,
    pub(crate) last_heartbeat: String,
    pub(crate) heartbeat_age_s: f64,
    /// Heartbeat younger than the lease.
    pub alive: bool,
    pub current: Vec<HeldPiece>,
}

/// `GET /v1/workers`.
#[derive(Debug, Serialize, ToSchema)]
pub(crate) struct WorkerList {
    pub workers: Vec<Worker>,
}

/// The storage a user holds and their quota.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Storage {
    #[serde(flatten)]
    pub usage: Usage,
    /// Bytes in all: models + motions + tasks + results.
    pub bytes: u64,
    /// Their quota (`--max-user-bytes`); none for administrators or without one.
    pub max_bytes: Option<u64>,
}
