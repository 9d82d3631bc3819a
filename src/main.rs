//! `musclefeas`: the service (`serve`), workers for a shared PostgreSQL database
//! (`worker`), and the same analyses from the command line.

use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use clap::Parser;
use serde_json::{Value, json};

use musclefeas::access::Role;
use musclefeas::api::{self, ApiConfig, App, AppState};
use musclefeas::config::{
    Cli, Command, DEFAULT_FIBONACCI, DirectionArgs, LogFormat, ServeArgs, TokenAction, TokenArgs,
    WorkArgs,
};
use musclefeas::connections;
use musclefeas::control::Control;
use musclefeas::jobs::inputs::MemoryInputs;
use musclefeas::jobs::kinds;
use musclefeas::jobs::run::run;
use musclefeas::jobs::runner::{Runner, RunnerConfig, Splitting};
use musclefeas::jobs::spec::prepare;
use musclefeas::jobs::split::{ChunkSize, DEFAULT_CHUNK_ITERATIONS, DEFAULT_CHUNK_LPS};
use musclefeas::model::{LimbModel, Motion, content_id};
use musclefeas::result::codec::StoredResult;
use musclefeas::result::narrowing::Narrowing;
use musclefeas::store::{self, Store};

fn main() -> ExitCode {
    let cli = Cli::parse();
    let logs = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,sqlx=warn,tower_http=info".into()),
        )
        .with_writer(std::io::stderr);
    match cli.log_format {
        LogFormat::Text => logs
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .init(),
        LogFormat::Json => logs.json().with_current_span(true).init(),
    }
    let runtime = tokio::runtime::Runtime::new().expect("tokio runtime");
    let outcome = runtime.block_on(async {
        match cli.command {
            Command::Serve(args) => serve(args).await,
            Command::Worker(args) => worker(args).await,
            Command::Token(args) => token(args).await,
            Command::Backup(a) => {
                let t = std::time::Instant::now();
                let bytes = store::backup::backup(&a.database, &a.to).await?;
                eprintln!(
                    "backed up {} to {} ({bytes} bytes) in {:.2} s",
                    store::redacted(&a.database),
                    a.to.display(),
                    t.elapsed().as_secs_f64()
                );
                Ok(())
            }
            Command::Restore(a) => {
                let t = std::time::Instant::now();
                let bytes = store::backup::restore(&a.from, &a.database).await?;
                eprintln!(
                    "restored {} ({bytes} bytes) into {} in {:.2} s",
                    a.from.display(),
                    store::redacted(&a.database),
                    t.elapsed().as_secs_f64()
                );
                Ok(())
            }
            Command::Vectormap(a) => {
                let (inputs, id) = load_inputs(std::slice::from_ref(&a.model))?;
                let mut req = json!({"kind": "vectormap", "model": id[0], "directions": directions(&a.directions)?,
                                     "solver": a.solver});
                if let Some(al) = a.alphas {
                    req["alphas"] = json!(al);
                }
                if let Some(m) = a.muscles {
                    req["muscles"] = json!(m);
                }
                compute(&req, &inputs).await
            }
            Command::Velocity(a) => {
                let (mut inputs, ids) = load_inputs(std::slice::from_ref(&a.model))?;
                let bytes = read_file(&a.motion)?;
                let motion = Motion::from_bytes(&bytes).map_err(|e| format!("{}: {}", a.motion.display(), problems(&e)))?;
                let canonical = motion.to_canonical_json();
                let motion_id = content_id("mo_", &canonical);
                inputs.0.insert(motion_id.clone(), serde_json::to_vec(&canonical).expect("serialises"));
                let mut req = json!({"kind": "fiber_velocity", "model": ids[0], "motion": motion_id,
                                     "threshold": a.threshold});
                if a.iterations > 0 {
                    req["monte_carlo"] = json!({"iterations": a.iterations, "moment_arm_spread": a.spread, "seed": a.seed});
                }
                compute(&req, &inputs).await
            }
            Command::Polytope(a) => {
                let (inputs, ids) = load_inputs(std::slice::from_ref(&a.model))?;
                let mut req = json!({"kind": "polytope", "model": ids[0]});
                if let Some(n) = a.slice_normal {
                    req["slice_normal"] = json!(n);
                }
                if let Some(t) = a.tolerance {
                    req["tolerance"] = json!(t);
                }
                compute(&req, &inputs).await
            }
            Command::Stats(a) => {
                if a.models.len() < 2 {
                    return Err("--models: expected two or more model files".into());
                }
                let (inputs, ids) = load_inputs(&a.models)?;
                let mut req = json!({"kind": "vectormap_stats", "models": ids, "directions": directions(&a.directions)?});
                if let Some(al) = a.alphas {
                    req["alphas"] = json!(al);
                }
                compute(&req, &inputs).await
            }
        }
    });
    // A computation still running after the drain's limit must not hold the
    // exit (dropping the runtime would wait for its blocking thread).
    runtime.shutdown_timeout(Duration::from_secs(1));
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("musclefeas: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The lock on `<database>.lock` of the SQLite file this process serves, held
/// until it exits (the OS releases it then, even after kill -9).
static SQLITE_LOCK: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();

/// Refuses to serve a SQLite file another process serves: its start-up would
/// re-queue that process's running work as stale. PostgreSQL is shared by
/// design (leases tell live workers from dead ones).
fn lock_sqlite(database: &str) -> Result<(), String> {
    if database.starts_with("postgres://") || database.starts_with("postgresql://") {
        return Ok(());
    }
    let path = format!("{database}.lock");
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| format!("opening the lock file {path}: {e}"))?;
    match file.try_lock() {
        Ok(()) => {
            let _ = SQLITE_LOCK.set(file);
            Ok(())
        }
        Err(std::fs::TryLockError::WouldBlock) => Err(format!(
            "{database} is served by another musclefeas process (it holds {path}); \
             stop it first, or use PostgreSQL to share a database"
        )),
        Err(std::fs::TryLockError::Error(e)) => Err(format!("locking {path}: {e}")),
    }
}

/// Opens the store, releases stale work (SQLite), and starts this process's workers.
async fn start_work(
    args: &WorkArgs,
) -> Result<
    (
        Arc<dyn Store>,
        Arc<Runner>,
        Vec<tokio::task::JoinHandle<()>>,
        usize,
    ),
    String,
> {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    if args.chunk_directions.is_some() {
        return Err(
            "--chunk-directions (MUSCLEFEAS_CHUNK_DIRECTIONS) was replaced by \
                    --chunk-lps (MUSCLEFEAS_CHUNK_LPS): LP solves per chunk, see --help"
                .into(),
        );
    }
    let chunk = ChunkSize::new(args.chunk_lps.unwrap_or(DEFAULT_CHUNK_LPS))
        .map_err(|e| format!("--chunk-lps: {e}"))?
        .with_iterations(args.chunk_iterations.unwrap_or(DEFAULT_CHUNK_ITERATIONS))
        .map_err(|e| format!("--chunk-iterations: {e}"))?;
    let splitting = if args.chunk_lps.is_some() || args.chunk_iterations.is_some() {
        Splitting::Always
    } else {
        Splitting::Shared
    };
    if !(args.lease_s.is_finite() && args.lease_s >= 0.5) {
        return Err(format!(
            "--lease-s: expected at least 0.5 seconds, found {}",
            args.lease_s
        ));
    }
    if !(args.poll_s.is_finite() && (0.01..=60.0).contains(&args.poll_s)) {
        return Err(format!(
            "--poll-s: expected 0.01 to 60 seconds, found {}",
            args.poll_s
        ));
    }
    lock_sqlite(&args.database)?;
    // Counting starts before any work does.
    musclefeas::telemetry::handle();
    let store = store::open(&args.database, args.db_max_connections)
        .await
        .map_err(|e| format!("opening {}: {e}", store::redacted(&args.database)))?;
    if let Some(addr) = &args.metrics_listen {
        let lease = Duration::from_secs_f64(args.lease_s);
        serve_metrics(addr, api::metrics::listener_router(store.clone(), lease)).await?;
    }
    let recovered = store.recover_running().await.map_err(|e| e.to_string())?;
    if recovered > 0 {
        tracing::info!(
            recovered,
            "released work left running by a previous process"
        );
    }
    let runner = Runner::new(
        store.clone(),
        RunnerConfig {
            threads: args
                .threads
                .unwrap_or_else(|| default_compute_threads(cpus)),
            chunk,
            splitting,
            lease: Duration::from_secs_f64(args.lease_s),
            poll: Duration::from_secs_f64(args.poll_s),
        },
    )?;
    let n = args.workers.unwrap_or(cpus);
    let tasks = runner.start(n);
    Ok((store, runner, tasks, n))
}

/// Serves `/metrics` alone on `addr` (`--metrics-listen`) until the process exits.
async fn serve_metrics(addr: &str, router: axum::Router) -> Result<(), String> {
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| format!("--metrics-listen: binding {addr}: {e}"))?;
    let bound = listener.local_addr().map_err(|e| e.to_string())?;
    tracing::info!(addr = %bound, "metrics listening");
    tokio::spawn(async move {
        if let Err(e) = axum::serve(listener, router).await {
            tracing::error!(error = %e, "the metrics listener stopped");
        }
    });
    Ok(())
}

/// Submissions validated and stored at once by one API process: enough to keep
/// a core busy with validation and the database with writes, few enough that
/// status requests still find a core and a connection (see api::submissions).
const SUBMISSIONS_AT_ONCE: usize = 2;

async fn serve(args: ServeArgs) -> Result<(), String> {
    if !(args.header_read_timeout_s.is_finite()
        && (0.1..=3600.0).contains(&args.header_read_timeout_s))
    {
        return Err(format!(
            "--header-read-timeout-s: expected 0.1 to 3600 seconds, found {}",
            args.header_read_timeout_s
        ));
    }
    let descriptors = connections::raise_descriptor_limit()
        .map_err(|e| format!("reading the descriptor limit: {e}"))?;
    let limits = connections::Limits {
        header_read: Duration::from_secs_f64(args.header_read_timeout_s),
        max_connections: connections::connection_limit(descriptors, args.max_connections)?,
    };
    let (store, runner, tasks, workers) = start_work(&args.work).await?;
    let listener = tokio::net::TcpListener::bind(&args.listen)
        .await
        .map_err(|e| format!("binding {}: {e}", args.listen))?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    let config = ApiConfig {
        max_body_bytes: args.max_body_bytes,
        request_timeout: Duration::from_secs(args.request_timeout_s),
        max_queued_jobs: args.max_queued_jobs,
        cors_origins: args.cors_origins,
        allowed_hosts: api::HostPolicy::new(&args.allowed_hosts, addr),
        worker_lease: Duration::from_secs_f64(args.work.lease_s),
        max_user_bytes: args.retention.max_user_bytes,
    };
    let has_tokens = store.has_tokens().await.map_err(|e| e.to_string())?;
    if !addr.ip().is_loopback() && !has_tokens && !args.allow_anonymous {
        runner.stop(tasks).await;
        return Err(format!(
            "refusing to listen on {addr} without tokens: anyone reaching it could read and submit \
             everything. Create one with `musclefeas token create --name NAME --role admin`, listen on \
             127.0.0.1, or pass --allow-anonymous"
        ));
    }
    if !has_tokens {
        tracing::warn!(
            "no tokens in the database: anonymous mode, every caller is an administrator"
        );
    }
    let sweep = args
        .retention
        .result_ttl
        .map(|ttl| tokio::spawn(store::expire_loop(store.clone(), ttl)));
    let app = api::router(AppState(Arc::new(App {
        store,
        runner: runner.clone(),
        config,
        access: Arc::new(api::auth::Access::new(args.limits.limits())),
        submissions: api::submissions::Submissions::new(SUBMISSIONS_AT_ONCE),
        reads: api::reads::Reads::new(args.max_result_reads as usize),
    })));
    tracing::info!(%addr, database = %store::redacted(&args.work.database), workers, worker_id = runner.worker_id(), max_connections = limits.max_connections, "musclefeas ready");
    // SIGTERM drains while requests are still answered (/healthz, status):
    // running work is cancelled and released, not lost; then the listener
    // closes and open connections get CLOSE_LIMIT to finish.
    let drained = Arc::new(tokio::sync::Notify::new());
    let drain = {
        let (runner, drained) = (runner.clone(), drained.clone());
        async move {
            shutdown_signal().await;
            drain(&runner, tasks).await;
            drained.notify_one();
        }
    };
    let served = connections::serve(listener, app, limits, drain);
    tokio::select! {
        () = served => {}
        _ = async { drained.notified().await; tokio::time::sleep(CLOSE_LIMIT).await } => {
            tracing::warn!("connections still open {} s after the drain: closed", CLOSE_LIMIT.as_secs());
        }
    }
    if let Some(sweep) = sweep {
        sweep.abort();
    }
    tracing::info!("musclefeas stopped");
    Ok(())
}

/// Longest drain: cancelled computations stop within about a second (they check
/// their job's control inside every long loop and solve); one that does not is
/// left behind, its work recovered at the next start or when its lease ends.
const DRAIN_LIMIT: Duration = Duration::from_secs(8);
/// How long open connections (a download) may run on after the drain.
const CLOSE_LIMIT: Duration = Duration::from_secs(2);

/// Stops the runner's workers within [`DRAIN_LIMIT`].
async fn drain(runner: &Runner, tasks: Vec<tokio::task::JoinHandle<()>>) {
    tracing::info!("draining: no new work is claimed, running work is cancelled and released");
    let t = std::time::Instant::now();
    match tokio::time::timeout(DRAIN_LIMIT, runner.stop(tasks)).await {
        Ok(()) => tracing::info!(drain_s = t.elapsed().as_secs_f64(), "drained"),
        Err(_) => tracing::warn!(
            limit_s = DRAIN_LIMIT.as_secs(),
            "drain unfinished at its limit; the rest is recovered later"
        ),
    }
}

/// Workers only: claims work from a shared PostgreSQL database until SIGTERM.
async fn worker(args: WorkArgs) -> Result<(), String> {
    if !args.database.starts_with("postgres://") && !args.database.starts_with("postgresql://") {
        return Err("`musclefeas worker` needs a postgres:// database; a SQLite file belongs to one `serve` process".into());
    }
    if args.workers == Some(0) {
        return Err("--workers: a worker process needs at least 1".into());
    }
    let (_store, runner, tasks, workers) = start_work(&args).await?;
    tracing::info!(database = %store::redacted(&args.database), workers, worker_id = runner.worker_id(), "musclefeas worker ready");
    shutdown_signal().await;
    drain(&runner, tasks).await;
    tracing::info!("musclefeas worker stopped");
    Ok(())
}

/// `musclefeas token create|list|revoke` on the database of `serve`.
async fn token(args: TokenArgs) -> Result<(), String> {
    let store = store::open(&args.database, 1)
        .await
        .map_err(|e| format!("opening {}: {e}", store::redacted(&args.database)))?;
    let api_error = |e: api::ApiError| match e {
        api::ApiError::Invalid(f) => f
            .iter()
            .map(|f| format!("--{}: {}", f.path.trim_start_matches('/'), f.message))
            .collect::<Vec<_>>()
            .join("; "),
        other => other.to_string(),
    };
    match args.action {
        TokenAction::Create { name, role } => {
            let role = Role::parse(&role).ok_or("--role: expected read, submit or admin")?;
            let (t, secret) = api::tokens::create_token(store.as_ref(), &name, role)
                .await
                .map_err(api_error)?;
            println!("{secret}");
            eprintln!(
                "created token {} for user {} with role {}; the secret above is shown only once",
                t.id,
                t.name,
                role.as_str()
            );
        }
        TokenAction::List => {
            println!(
                "{:<18} {:<24} {:<7} {:<25} revoked",
                "id", "user", "role", "created"
            );
            for t in store.list_tokens().await.map_err(|e| e.to_string())? {
                println!(
                    "{:<18} {:<24} {:<7} {:<25} {}",
                    t.id,
                    t.name,
                    t.role.as_str(),
                    t.created_at,
                    t.revoked_at.as_deref().unwrap_or("-")
                );
            }
        }
        TokenAction::Revoke { id } => {
            let t = store
                .revoke_token(&id)
                .await
                .map_err(|e| e.to_string())?
                .ok_or_else(|| format!("no token with id {id:?}"))?;
            eprintln!("revoked token {} of user {}", t.id, t.name);
        }
    }
    Ok(())
}

/// Computing threads when `--threads` is not given: one per CPU. The compute
/// threads run at a lower priority (`jobs::runner`, nice 10), so the async
/// runtime (HTTP, SQLite) still wins a core the moment it has work. Measured on
/// 2 cores (benches/load.sh, 200 connections polling a job's status while a sweep
/// runs on each worker): with 2 niced compute threads, status p99 28.6 ms at
/// 9,830 req/s (1 thread: 30.3 ms at 9,540 req/s), and the full paper sweep
/// POST -> succeeded in 0.88 s (1 thread: 1.50 s). Un-niced, 2 compute threads
/// starve the runtime (p99 136 ms).
fn default_compute_threads(cpus: usize) -> usize {
    cpus.max(1)
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        {
            s.recv().await;
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
    tracing::info!("shutting down");
}

/// A file's bytes; the error names the file (and says so when it is empty).
fn read_file(path: &std::path::Path) -> Result<Vec<u8>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("reading {}: {e}", path.display()))?;
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(format!("{}: the file is empty", path.display()));
    }
    Ok(bytes)
}

/// Reads model files into memory under their content ids (as the service would store them).
fn load_inputs(paths: &[std::path::PathBuf]) -> Result<(MemoryInputs, Vec<String>), String> {
    let mut inputs = MemoryInputs::default();
    let mut ids = vec![];
    for p in paths {
        let bytes = read_file(p)?;
        let model = LimbModel::from_json_bytes(&bytes)
            .map_err(|e| format!("{}: {}", p.display(), problems(&e)))?;
        let canonical = model.to_canonical_json();
        let id = content_id("m_", &canonical);
        inputs.0.insert(
            id.clone(),
            serde_json::to_vec(&canonical).expect("serialises"),
        );
        ids.push(id);
    }
    Ok((inputs, ids))
}

/// Field errors of a file as `path: message` (the JSON pointer into the file;
/// just the message for the file as a whole).
fn problems(e: &musclefeas::model::Invalid) -> String {
    e.0.iter()
        .map(|f| match f.path.as_str() {
            "" => f.message.clone(),
            path => format!("{path}: {}", f.message),
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// The command-line flag a job-parameter path comes from.
fn flag_for(path: &str) -> String {
    const FLAGS: [(&str, &str); 14] = [
        ("/model", "--model"),
        ("/models", "--models"),
        ("/directions/fibonacci", "--fibonacci"),
        ("/directions/points", "--points"),
        ("/directions", "--fibonacci/--points"),
        ("/alphas", "--alphas"),
        ("/muscles", "--muscles"),
        ("/solver", "--solver"),
        ("/slice_normal", "--slice-normal"),
        ("/tolerance", "--tolerance"),
        ("/threshold", "--threshold"),
        ("/monte_carlo/iterations", "--iterations"),
        ("/monte_carlo/moment_arm_spread", "--spread"),
        ("/monte_carlo/seed", "--seed"),
    ];
    FLAGS
        .iter()
        .find(|(prefix, _)| path == *prefix || path.starts_with(&format!("{prefix}/")))
        .map_or_else(|| format!("parameter {path}"), |(_, flag)| flag.to_string())
}

/// Job-parameter errors named by the flags they come from.
fn flag_problems(e: &musclefeas::model::Invalid) -> String {
    e.0.iter()
        .map(|f| format!("{}: {}", flag_for(&f.path), f.message))
        .collect::<Vec<_>>()
        .join("; ")
}

fn directions(d: &DirectionArgs) -> Result<Value, String> {
    match (&d.fibonacci, &d.points) {
        (Some(n), None) => Ok(json!({"fibonacci": n})),
        (None, Some(p)) => {
            let text = read_file(p)?;
            let pts: Value = serde_json::from_slice(&text)
                .map_err(|e| format!("{}: not JSON: {e}", p.display()))?;
            Ok(json!({"points": pts}))
        }
        _ => Ok(json!({"fibonacci": DEFAULT_FIBONACCI})),
    }
}

/// Validates, computes and renders exactly as a service job would, printing the JSON.
async fn compute(request: &Value, inputs: &MemoryInputs) -> Result<(), String> {
    let prepared = prepare(request, inputs)
        .await
        .map_err(|e| flag_problems(&e))?;
    let control = Control::new();
    let doc =
        run(&prepared.spec, &prepared.id, &prepared.params, &control).map_err(|e| e.to_string())?;
    let stored = StoredResult::open(doc.encode()).map_err(|e| e.to_string())?;
    let kind = kinds::find(prepared.kind).expect("a prepared job's kind is registered");
    let mut json = vec![];
    kind.write_json(&stored, &Narrowing::default(), &mut json)
        .map_err(|e| e.to_string())?;
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(&json)
        .and_then(|_| out.write_all(b"\n"))
        .map_err(|e| e.to_string())
}
