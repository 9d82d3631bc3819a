//! Command-line and environment configuration (docs/api.md: listen, database, workers).
//! Every flag has an environment variable, for containers.

use clap::{Args, Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "musclefeas",
    version,
    about = "Feasibility analysis of tendon-driven limbs"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Log lines as `text` (human-readable) or `json` (one object per line:
    /// timestamp, level, fields, target and span, for log collectors).
    #[arg(long, env = "MUSCLEFEAS_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text, global = true)]
    pub log_format: LogFormat,
}

/// How log lines are written (`--log-format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the HTTP service (and, unless `--workers 0`, workers).
    Serve(ServeArgs),
    /// Run workers only, no HTTP, on a shared PostgreSQL database.
    #[command(mut_arg("database", |a| a
        .help("The shared database: a `postgres://user:password@host:5432/db` URL (a SQLite file belongs to one `serve` process)")
        .default_value(None::<&str>)
        .required(true)))]
    Worker(WorkArgs),
    /// Compute a vectormap and print the result JSON of the API's `vectormap` kind.
    Vectormap(VectormapArgs),
    /// Compute cross-model statistics and print the `vectormap_stats` result JSON.
    Stats(StatsArgs),
    /// Compute fibre velocities over a motion and print the `fiber_velocity` result JSON.
    Velocity(VelocityArgs),
    /// Compute the feasible force polytope and print the `polytope` result JSON.
    Polytope(PolytopeArgs),
    /// Manage bearer tokens: once one exists, every API request needs one.
    Token(TokenArgs),
    /// Back the database up while the server runs (SQLite: VACUUM INTO; PostgreSQL: pg_dump).
    Backup(BackupArgs),
    /// Restore a backup into a new SQLite path or an empty PostgreSQL database.
    Restore(RestoreArgs),
}

#[derive(Debug, Args)]
pub struct BackupArgs {
    /// The database to back up (as for `serve`).
    #[arg(long, env = "MUSCLEFEAS_DATABASE", default_value = "./musclefeas.db")]
    pub database: String,
    /// The backup file to write (must not exist): a SQLite database, or a
    /// `pg_dump --format=custom` archive.
    #[arg(long)]
    pub to: std::path::PathBuf,
}

#[derive(Debug, Args)]
pub struct RestoreArgs {
    /// The backup file (from `musclefeas backup`).
    #[arg(long)]
    pub from: std::path::PathBuf,
    /// Where to restore: a SQLite path that does not exist yet, or an empty
    /// PostgreSQL database.
    #[arg(long)]
    pub database: String,
}

#[derive(Debug, Args)]
pub struct TokenArgs {
    /// The database holding the tokens (as for `serve`).
    #[arg(
        long,
        env = "MUSCLEFEAS_DATABASE",
        default_value = "./musclefeas.db",
        global = true
    )]
    pub database: String,
    #[command(subcommand)]
    pub action: TokenAction,
}

#[derive(Debug, Subcommand)]
pub enum TokenAction {
    /// Create a token and print its secret on stdout (it is shown only once).
    Create {
        /// The user the token acts for; their models, motions and jobs are theirs.
        #[arg(long)]
        name: String,
        /// read (own data), submit (own data, run jobs) or admin (everything).
        #[arg(long, value_parser = ["read", "submit", "admin"])]
        role: String,
    },
    /// List tokens (never their secrets).
    List,
    /// Revoke a token by its id (tok_...); it stops working at once.
    Revoke { id: String },
}

#[derive(Debug, Args)]
pub struct PolytopeArgs {
    /// Model file (docs/FORMAT.md) with an endpoint Jacobian.
    #[arg(long)]
    pub model: std::path::PathBuf,
    /// Normal of a plane through the origin to slice the polytope with, e.g. 0,0,1.
    #[arg(long, value_name = "X,Y,Z", value_parser = vector3, allow_hyphen_values = true)]
    pub slice_normal: Option<[f64; 3]>,
    /// Relative refinement tolerance.
    #[arg(long)]
    pub tolerance: Option<f64>,
}

#[derive(Debug, Args)]
pub struct VelocityArgs {
    /// Model file (docs/FORMAT.md) with optimal fibre lengths.
    #[arg(long)]
    pub model: std::path::PathBuf,
    /// Motion file: JSON (docs/FORMAT.md) or OpenSim .mot/.sto.
    #[arg(long)]
    pub motion: std::path::PathBuf,
    /// Monte Carlo iterations (0: nominal only).
    #[arg(long, default_value_t = 0)]
    pub iterations: u64,
    /// Moment-arm spread of the Monte Carlo (uniform factor in [1 - s, 1 + s]).
    #[arg(long, default_value_t = 0.25)]
    pub spread: f64,
    /// Monte Carlo seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Threshold in fibre lengths per second.
    #[arg(long, default_value_t = 5.0)]
    pub threshold: f64,
}

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "MUSCLEFEAS_LISTEN", default_value = "127.0.0.1:8080")]
    pub listen: String,
    #[command(flatten)]
    pub work: WorkArgs,
    /// Largest request body in bytes.
    #[arg(long, env = "MUSCLEFEAS_MAX_BODY_BYTES", default_value_t = 16 * 1024 * 1024)]
    pub max_body_bytes: usize,
    /// Most queued jobs; further submissions get 429 with Retry-After.
    #[arg(long, env = "MUSCLEFEAS_MAX_QUEUED_JOBS", default_value_t = 1000)]
    pub max_queued_jobs: u64,
    /// Most result and figure reads served at once (each holds at most ~14 MiB
    /// while it streams); further reads get 429 with Retry-After.
    #[arg(long, env = "MUSCLEFEAS_MAX_RESULT_READS", default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_result_reads: u32,
    /// Seconds before a request is answered 408.
    #[arg(long, env = "MUSCLEFEAS_REQUEST_TIMEOUT_S", default_value_t = 60)]
    pub request_timeout_s: u64,
    /// Seconds a connection has to send a request's head, from connecting or
    /// from its previous response (bounds trickled headers and idle keep-alives).
    #[arg(long, env = "MUSCLEFEAS_HEADER_READ_TIMEOUT_S", default_value_t = 10.0)]
    pub header_read_timeout_s: f64,
    /// Most open connections (default: the descriptor limit less 128, at most
    /// 16,384). At the limit the longest-idle connection is closed for a new one.
    #[arg(long, env = "MUSCLEFEAS_MAX_CONNECTIONS")]
    pub max_connections: Option<usize>,
    /// Comma-separated origins allowed by CORS (e.g. the dashboard's).
    #[arg(long, env = "MUSCLEFEAS_CORS_ORIGINS", value_delimiter = ',')]
    pub cors_origins: Vec<String>,
    /// Comma-separated names the `Host` header may carry (`*`: any). Default: on a
    /// loopback address, only localhost, 127.0.0.1, ::1 and the listen address
    /// (no DNS rebinding); elsewhere any name.
    #[arg(long, env = "MUSCLEFEAS_ALLOWED_HOSTS", value_delimiter = ',')]
    pub allowed_hosts: Vec<String>,
    /// Listen on a non-loopback address although the database has no tokens
    /// (anyone who can reach the port can then read and submit everything).
    #[arg(long, env = "MUSCLEFEAS_ALLOW_ANONYMOUS")]
    pub allow_anonymous: bool,
    #[command(flatten)]
    pub limits: UserLimitArgs,
    #[command(flatten)]
    pub retention: RetentionArgs,
}

/// How much the database keeps (docs/operations.md, retention and quotas).
#[derive(Debug, Args)]
pub struct RetentionArgs {
    /// Bytes of models, motions, tasks and results each user may hold (read and
    /// submit tokens; administrators are exempt); uploads and submissions of a
    /// user at or over it are refused with 413. 0: no quota.
    #[arg(long, env = "MUSCLEFEAS_MAX_USER_BYTES", default_value_t = 0)]
    pub max_user_bytes: u64,
    /// Results older than this (e.g. `30d`, `12h`, `90m`, `45s`) are deleted by a
    /// periodic sweep; their jobs become `expired` and are recomputed when
    /// submitted again. Default: kept for ever.
    #[arg(long, env = "MUSCLEFEAS_RESULT_TTL", value_parser = duration)]
    pub result_ttl: Option<std::time::Duration>,
}

/// Parses a duration: a positive whole number with a unit, `s`, `m`, `h` or `d`.
pub fn duration(s: &str) -> Result<std::time::Duration, String> {
    let expected = || format!("expected a number with a unit s, m, h or d (e.g. 30d), found {s:?}");
    let unit = s.chars().last().ok_or_else(expected)?;
    let factor = match unit {
        's' => 1,
        'm' => 60,
        'h' => 3600,
        'd' => 86_400,
        _ => return Err(expected()),
    };
    let n: u64 = s[..s.len() - 1].parse().map_err(|_| expected())?;
    match n.checked_mul(factor) {
        Some(secs) if secs > 0 => Ok(std::time::Duration::from_secs(secs)),
        _ => Err(expected()),
    }
}

/// Per-user limits (read and submit tokens; administrators are exempt). Each
/// refusal is a 429 with Retry-After. 0 disables a limit.
#[derive(Debug, Args)]
pub struct UserLimitArgs {
    /// Queued plus running jobs per user.
    #[arg(long, env = "MUSCLEFEAS_USER_MAX_ACTIVE_JOBS", default_value_t = 20)]
    pub user_max_active_jobs: u64,
    /// Directions per job (summed over models).
    #[arg(
        long,
        env = "MUSCLEFEAS_USER_MAX_DIRECTIONS",
        default_value_t = 100_000
    )]
    pub user_max_directions: u64,
    /// Monte Carlo iterations per job.
    #[arg(
        long,
        env = "MUSCLEFEAS_USER_MAX_ITERATIONS",
        default_value_t = 10_000_000
    )]
    pub user_max_iterations: u64,
    /// Sustained requests per second per user.
    #[arg(
        long,
        env = "MUSCLEFEAS_USER_REQUESTS_PER_SECOND",
        default_value_t = 50.0
    )]
    pub user_requests_per_second: f64,
    /// Requests a user may make in a burst above that rate.
    #[arg(long, env = "MUSCLEFEAS_USER_BURST", default_value_t = 100.0)]
    pub user_burst: f64,
}

impl UserLimitArgs {
    pub fn limits(&self) -> crate::access::UserLimits {
        crate::access::UserLimits {
            active_jobs: self.user_max_active_jobs,
            directions_per_job: self.user_max_directions,
            iterations_per_job: self.user_max_iterations,
            requests_per_second: self.user_requests_per_second,
            burst: self.user_burst,
        }
    }
}

/// The database and the workers of a process (`serve` and `worker`).
#[derive(Debug, Args)]
pub struct WorkArgs {
    /// Where models, jobs and results live: a `postgres://user@host/db` URL
    /// (shared by many API and worker processes), or a SQLite file path (one
    /// process; created and migrated on start).
    #[arg(long, env = "MUSCLEFEAS_DATABASE", default_value = "./musclefeas.db")]
    pub database: String,
    /// Most database connections this process opens. PostgreSQL's own
    /// `max_connections` (default 100) must exceed the sum over all processes.
    #[arg(long, env = "MUSCLEFEAS_DB_MAX_CONNECTIONS", default_value_t = 8)]
    pub db_max_connections: u32,
    /// Jobs or chunks run at once (default: the number of CPUs); `serve --workers 0`
    /// serves the API only.
    #[arg(long, env = "MUSCLEFEAS_WORKERS")]
    pub workers: Option<usize>,
    /// Computing threads shared by all work of this process (default: the number of
    /// CPUs; they run at nice 10, so HTTP stays responsive while sweeps run).
    #[arg(long, env = "MUSCLEFEAS_THREADS")]
    pub threads: Option<usize>,
    /// LP solves per chunk: vectormap and vectormap_stats jobs with more are split
    /// into chunks of whole 256-direction sweep chunks that any worker computes,
    /// as many as this many LPs hold (at least one) at 1 + 2 x alphas x muscles LPs
    /// per direction and model (default: 12222464, 32,768 directions of the paper's
    /// sweep). Unless this or `--chunk-iterations` is given, a job is split only
    /// when another worker process is live as it starts, or it has chunks from an
    /// earlier split (the workers of one process share its threads, which a job
    /// run whole already keeps busy).
    #[arg(long, env = "MUSCLEFEAS_CHUNK_LPS")]
    pub chunk_lps: Option<u64>,
    /// Replaced by `--chunk-lps` (a chunk's work, not its directions): refused
    /// with a message, so a deployment that still sets it is told, not ignored.
    #[arg(long, env = "MUSCLEFEAS_CHUNK_DIRECTIONS", hide = true)]
    pub chunk_directions: Option<String>,
    /// Monte Carlo iterations per chunk: larger force_monte_carlo and fiber_velocity
    /// Monte Carlo jobs are split into chunks that any worker computes (at most 32
    /// chunks per job; fibre-velocity chunks are whole blocks of iterations;
    /// default 1000; see `--chunk-lps` for when jobs are split).
    #[arg(long, env = "MUSCLEFEAS_CHUNK_ITERATIONS")]
    pub chunk_iterations: Option<u64>,
    /// Seconds claimed work stays leased without a heartbeat (heartbeats come every
    /// tenth of it, at most every second); a worker silent that long loses its
    /// work to another.
    #[arg(long, env = "MUSCLEFEAS_LEASE_S", default_value_t = 10.0)]
    pub lease_s: f64,
    /// Seconds between an idle worker's looks for work queued by another process
    /// (work queued by this process wakes it at once): latency of a scaled-out
    /// pool against one claim query per interval per worker.
    #[arg(long, env = "MUSCLEFEAS_POLL_S", default_value_t = 1.0)]
    pub poll_s: f64,
    /// Also serve `GET /metrics` (Prometheus text) on this address, without
    /// tokens: bind it where only the monitoring system reaches (a worker
    /// process's only way to show its counters).
    #[arg(long, env = "MUSCLEFEAS_METRICS_LISTEN")]
    pub metrics_listen: Option<String>,
}

/// Directions when neither `--fibonacci` nor `--points` is given.
pub const DEFAULT_FIBONACCI: usize = 1000;

#[derive(Debug, Args)]
pub struct DirectionArgs {
    /// A spherical Fibonacci lattice of N directions (default: 1000 directions when --points is not given).
    #[arg(long, value_name = "N", conflicts_with = "points")]
    pub fibonacci: Option<usize>,
    /// A JSON file with the directions, `[[x,y,z], ...]` (normalised).
    #[arg(long, value_name = "FILE")]
    pub points: Option<std::path::PathBuf>,
}

/// Parses a 3-vector given as `x,y,z`.
pub fn vector3(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let numbers: Vec<f64> = parts
        .iter()
        .map(|p| p.parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(|| format!("expected three comma-separated numbers x,y,z, found {s:?}"))?;
    <[f64; 3]>::try_from(numbers).map_err(|v| {
        format!(
            "expected three comma-separated numbers x,y,z, found {} in {s:?}",
            v.len()
        )
    })
}

#[derive(Debug, Args)]
pub struct VectormapArgs {
    /// Model file (docs/FORMAT.md).
    #[arg(long)]
    pub model: std::path::PathBuf,
    #[command(flatten)]
    pub directions: DirectionArgs,
    /// Comma-separated alphas (default 0.5,0.6,...,1.0).
    #[arg(long, value_delimiter = ',')]
    pub alphas: Option<Vec<f64>>,
    /// Comma-separated muscle names (default all).
    #[arg(long, value_delimiter = ',')]
    pub muscles: Option<Vec<String>>,
    /// `fast` (default) or `reference` (clarabel for every LP).
    #[arg(long, default_value = "fast")]
    pub solver: String,
}

#[derive(Debug, Args)]
pub struct StatsArgs {
    /// Two or more model files (docs/FORMAT.md), e.g. ../shared/models/cat-*.json.
    #[arg(long, value_name = "MODEL", num_args = 1.., required = true)]
    pub models: Vec<std::path::PathBuf>,
    #[command(flatten)]
    pub directions: DirectionArgs,
    /// Comma-separated alphas for bound statistics (default: max force only).
    #[arg(long, value_delimiter = ',')]
    pub alphas: Option<Vec<f64>>,
}

#[cfg(test)]
mod tests {
    #[test]
    fn durations_with_units() {
        use std::time::Duration;
        assert_eq!(super::duration("30d"), Ok(Duration::from_secs(30 * 86_400)));
        assert_eq!(super::duration("12h"), Ok(Duration::from_secs(43_200)));
        assert_eq!(super::duration("90m"), Ok(Duration::from_secs(5400)));
        assert_eq!(super::duration("45s"), Ok(Duration::from_secs(45)));
        for bad in [
            "",
            "d",
            "0d",
            "30",
            "1.5h",
            "-1d",
            "30 d",
            "99999999999999999d",
        ] {
            assert!(super::duration(bad).is_err(), "{bad}");
        }
    }
}
