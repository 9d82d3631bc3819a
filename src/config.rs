//! Command-line and environment configuration (API.md: listen, database, workers).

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
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the HTTP service.
    Serve(ServeArgs),
    /// Compute a vectormap and print the result JSON of the API's `vectormap` kind.
    Vectormap(VectormapArgs),
    /// Compute cross-model statistics and print the `vectormap_stats` result JSON.
    Stats(StatsArgs),
    /// Compute fibre velocities over a motion and print the `fiber_velocity` result JSON.
    Velocity(VelocityArgs),
}

#[derive(Debug, Args)]
pub struct VelocityArgs {
    /// Model file (FORMAT.md) with optimal fibre lengths.
    #[arg(long)]
    pub model: std::path::PathBuf,
    /// Motion file: FORMAT.md JSON or OpenSim .mot/.sto.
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
    /// SQLite database file (created and migrated on start).
    #[arg(long, env = "MUSCLEFEAS_DATABASE", default_value = "./musclefeas.db")]
    pub database: String,
    /// Jobs run at once (default: the number of CPUs).
    #[arg(long, env = "MUSCLEFEAS_WORKERS")]
    pub workers: Option<usize>,
    /// Computing threads shared by all jobs (default: the number of CPUs less one,
    /// at least one, so HTTP stays responsive while sweeps run).
    #[arg(long, env = "MUSCLEFEAS_THREADS")]
    pub threads: Option<usize>,
    /// Largest request body in bytes.
    #[arg(long, env = "MUSCLEFEAS_MAX_BODY_BYTES", default_value_t = 16 * 1024 * 1024)]
    pub max_body_bytes: usize,
    /// Most queued jobs; further submissions get 429 with Retry-After.
    #[arg(long, env = "MUSCLEFEAS_MAX_QUEUED_JOBS", default_value_t = 1000)]
    pub max_queued_jobs: u64,
    /// Seconds before a request is answered 408.
    #[arg(long, env = "MUSCLEFEAS_REQUEST_TIMEOUT_S", default_value_t = 60)]
    pub request_timeout_s: u64,
    /// Comma-separated origins allowed by CORS (e.g. the dashboard's).
    #[arg(long, env = "MUSCLEFEAS_CORS_ORIGINS", value_delimiter = ',')]
    pub cors_origins: Vec<String>,
}

#[derive(Debug, Args)]
pub struct DirectionArgs {
    /// A spherical Fibonacci lattice of N directions.
    #[arg(long, conflicts_with = "points")]
    pub fibonacci: Option<usize>,
    /// A JSON file with [[x,y,z], ...].
    #[arg(long)]
    pub points: Option<std::path::PathBuf>,
}

#[derive(Debug, Args)]
pub struct VectormapArgs {
    /// Model file (FORMAT.md).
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
    /// Two or more model files.
    #[arg(long, num_args = 2.., required = true)]
    pub models: Vec<std::path::PathBuf>,
    #[command(flatten)]
    pub directions: DirectionArgs,
    /// Comma-separated alphas for bound statistics (default: max force only).
    #[arg(long, value_delimiter = ',')]
    pub alphas: Option<Vec<f64>>,
}
