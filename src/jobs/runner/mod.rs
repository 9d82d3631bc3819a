//! The worker pool of one process: `workers` tasks claim work from the store
//! (whole jobs, chunks of split sweeps and Monte Carlo jobs, merges) and run it off the async runtime,
//! on one rayon pool sized to the cores (so the total number of computing threads
//! never exceeds the cores, however many pieces run at once, and status requests
//! stay fast).
//!
//! Leases: everything this process claims is held under its worker id with a
//! lease of `lease` (default 10 s). One heartbeat task extends the leases of all
//! held work every `lease / 10` (at most 1 s), writes their progress and learns
//! which pieces to stop: a job cancelled from any API process, or a lease that
//! was lost (e.g. the process stalled longer than the lease). So cancellation
//! reaches a computation within about a second wherever it runs, and a process
//! that dies (kill -9, host lost) loses its work to another worker after at most
//! one lease. Ten heartbeats per lease ride out database hiccups of several
//! seconds without losing work.
//!
//! Shutdown (SIGTERM) drains: no new claims, running computations are cancelled
//! and their pieces released (a job or chunk back to the queue, a merge to any
//! worker), then the worker deregisters.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::Notify;
use tokio_util::sync::CancellationToken;

mod compute;
mod heartbeat;
mod settle;
mod work;

use super::part_cache::PartCache;
use super::split::ChunkSize;
use crate::control::{Control, Phase};
use crate::store::{Store, WorkerInfo};

/// Longest gap between heartbeats (bounds how long a cancel takes to arrive).
const MAX_HEARTBEAT: Duration = Duration::from_secs(1);
/// Claims of a job after which a result that cannot be stored fails it.
pub(crate) const MAX_STORE_ATTEMPTS: u32 = 3;
/// How long a store failure that passes (`StoreError::is_transient`) is retried
/// before the piece is given up to its lease (docs/operations.md, "Database outages").
pub(crate) const OUTAGE_RETRY: Duration = Duration::from_secs(60);
/// The longest wait between two claims while claiming fails (so a worker
/// finds work within this of the database coming back).
const CLAIM_BACKOFF_MAX: Duration = Duration::from_secs(2);
/// While claiming fails, the failure is logged once per this.
const OUTAGE_LOG_EVERY: Duration = Duration::from_secs(30);

/// How a process's workers run.
#[derive(Debug, Clone)]
pub struct RunnerConfig {
    /// Computing threads shared by all pieces of work.
    pub threads: usize,
    /// LP solves per chunk of a split sweep, iterations per chunk of a split
    /// Monte Carlo.
    pub chunk: ChunkSize,
    /// When jobs larger than a chunk are split.
    pub splitting: Splitting,
    /// Lease on claimed work; heartbeats come every lease / 10 (at most 1 s).
    pub lease: Duration,
    /// How often an idle worker looks for work it was not notified of (work
    /// queued by another process, chunks freed by a lost worker).
    pub poll: Duration,
}

/// When a process splits a job larger than a chunk into chunks; decided once,
/// when a worker starts the job.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Splitting {
    /// Always (chunk sizes set explicitly).
    Always,
    /// Only when the chunks would be shared: another worker process is live, or
    /// the job has chunks already ([`SplitState`](crate::store::SplitState)). The workers of one process
    /// share its thread pool, which a job run whole already fills, so a split
    /// within one process only adds encoding, storing and merging the parts
    /// (docs/performance.md has the cost of a 100,000-direction sweep).
    Shared,
}

impl RunnerConfig {
    fn heartbeat(&self) -> Duration {
        (self.lease / 10).clamp(Duration::from_millis(50), MAX_HEARTBEAT)
    }
}

/// A piece of work held by this process: (job id, chunk index; None for the job).
type Key = (String, Option<u32>);

struct HeldEntry {
    control: Arc<Control>,
    /// Whether its control's progress is the piece's (not for merges).
    reports_progress: bool,
    /// Still computing; false once its outcome is being stored, when a lease
    /// the store no longer reports is the store's own doing (the piece
    /// finished) and the storing step reports what became of it.
    computing: bool,
}

/// Shared state of the pool.
pub struct Runner {
    store: Arc<dyn Store>,
    pool: Arc<rayon::ThreadPool>,
    info: WorkerInfo,
    config: RunnerConfig,
    held: Mutex<HashMap<Key, HeldEntry>>,
    /// Split jobs this process stored a chunk of (requeued at a drain if idle).
    chunked: Mutex<HashSet<String>>,
    /// The partial results it stored, for their job's merge.
    parts: PartCache,
    wake: Notify,
    /// Heartbeat now (what this process holds changed).
    beat: Notify,
    /// A job this process worked on has just succeeded or failed, or was
    /// cancelled here (`finished` waits on it).
    finished: Notify,
    shutdown: CancellationToken,
}

/// This process as a worker: host, pid and a unique id.
fn worker_info() -> WorkerInfo {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into());
    let pid = std::process::id();
    let started_at_ms = crate::store::now_ms();
    // Unique even for a reused pid on the same host: the start time and a random hash seed.
    let salt = {
        use std::hash::{BuildHasher, Hasher};
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_i64(started_at_ms);
        h.finish() & 0xffff_ffff
    };
    WorkerInfo {
        id: format!("{host}-{pid}-{salt:08x}"),
        host,
        pid,
        started_at_ms,
    }
}

/// Nice value of the compute threads: they yield the CPU to the HTTP runtime
/// when both want it, so status polls and small requests stay fast while sweeps
/// saturate every core (CFS weight 110 against 1024 for the runtime's threads);
/// on an otherwise idle machine they still get all of it.
const COMPUTE_NICE: i32 = 10;

/// Lowers the calling thread's scheduling priority to [`COMPUTE_NICE`] (Linux:
/// the nice value is per thread). Best effort: elsewhere, or when refused, a no-op.
fn lower_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: setpriority only reads its integer arguments; `who = 0` is the
    // calling thread. Failure (e.g. forbidden by a sandbox) changes nothing.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, 0, COMPUTE_NICE);
    }
}

impl Runner {
    pub fn new(store: Arc<dyn Store>, config: RunnerConfig) -> Result<Arc<Self>, String> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(config.threads.max(1))
            .thread_name(|i| format!("musclefeas-compute-{i}"))
            .start_handler(|_| lower_priority())
            .build()
            .map_err(|e| format!("starting the compute threads: {e}"))?;
        Ok(Arc::new(Runner {
            store,
            pool: Arc::new(pool),
            info: worker_info(),
            config,
            held: Mutex::new(HashMap::new()),
            chunked: Mutex::new(HashSet::new()),
            parts: PartCache::default(),
            wake: Notify::new(),
            beat: Notify::new(),
            finished: Notify::new(),
            shutdown: CancellationToken::new(),
        }))
    }

    /// This process's worker id.
    pub fn worker_id(&self) -> &str {
        &self.info.id
    }

    /// Starts `workers` worker tasks, the heartbeat and the freeing of kept
    /// parts (none for 0: API only); they stop after `shutdown`.
    pub fn start(self: &Arc<Self>, workers: usize) -> Vec<tokio::task::JoinHandle<()>> {
        if workers == 0 {
            return vec![];
        }
        let (me, parts) = (self.clone(), self.clone());
        let mut tasks = vec![
            tokio::spawn(async move { me.heartbeat_loop().await }),
            tokio::spawn(async move { parts.parts_loop().await }),
        ];
        tasks.extend((0..workers).map(|_| {
            let me = self.clone();
            tokio::spawn(async move { me.work_loop().await })
        }));
        tasks
    }

    /// Wakes an idle worker (after a submission).
    pub(crate) fn notify(&self) {
        self.wake.notify_one();
    }

    fn held(&self) -> std::sync::MutexGuard<'_, HashMap<Key, HeldEntry>> {
        lock(&self.held)
    }

    /// Live progress of a job running whole in this process.
    pub fn progress(&self, id: &str) -> Option<(u64, u64)> {
        self.held()
            .get(&(id.to_string(), None))
            .filter(|e| e.reports_progress)
            .map(|e| e.control.progress())
    }

    /// What a job held whole by this process does (its merge included).
    pub fn phase(&self, id: &str) -> Option<Phase> {
        self.held()
            .get(&(id.to_string(), None))
            .map(|e| e.control.phase())
    }

    /// Stops this process's computations of a job (the store already says
    /// `cancelled`; other processes learn it from their heartbeat).
    pub fn cancel(&self, id: &str) {
        for (key, entry) in self.held().iter() {
            if key.0 == id {
                entry.control.cancel();
            }
        }
        self.finished.notify_waiters();
    }

    /// Completes when a job this process worked on next finishes (succeeds,
    /// fails or is cancelled here), for waits on a job's end. Enable it before
    /// reading the job's status, so a finish in between is not missed.
    pub fn finished(&self) -> tokio::sync::futures::Notified<'_> {
        self.finished.notified()
    }

    /// Drains: stops claiming, cancels running computations so their work is
    /// released, waits for the tasks, and deregisters the worker.
    pub async fn stop(&self, tasks: Vec<tokio::task::JoinHandle<()>>) {
        self.shutdown.cancel();
        for entry in self.held().values() {
            entry.control.cancel();
        }
        let had_workers = !tasks.is_empty();
        for t in tasks {
            let _ = t.await;
        }
        // A chunk stored just as the drain began leaves its job running with no
        // chunk running and no worker here to claim the next: queue it again.
        let chunked: Vec<String> = lock(&self.chunked).drain().collect();
        for id in chunked {
            if let Err(e) = self.store.requeue_if_idle(&id).await {
                tracing::warn!(job = %id, error = %e, "requeueing a split job failed");
            }
        }
        if had_workers && let Err(e) = self.store.deregister_worker(&self.info.id).await {
            tracing::warn!(error = %e, "deregistering the worker failed");
        }
    }

    /// Holds `key` (heartbeat, cancel) until the returned [`Holding`] is dropped,
    /// with a fresh control for its computation.
    fn hold(&self, key: Key, reports_progress: bool) -> (Arc<Control>, Holding<'_>) {
        let control = Arc::new(Control::new());
        self.held().insert(
            key.clone(),
            HeldEntry {
                control: control.clone(),
                reports_progress,
                computing: true,
            },
        );
        (control, Holding { runner: self, key })
    }
}

/// A piece of work this process holds (heartbeat, cancel) until dropped.
struct Holding<'a> {
    runner: &'a Runner,
    key: Key,
}

impl Drop for Holding<'_> {
    fn drop(&mut self) {
        self.runner.held().remove(&self.key);
        // `GET /v1/workers` shows at once that this piece is no longer held.
        self.runner.beat.notify_one();
    }
}

/// Locks `m`; a panic while holding one of the runner's locks cannot leave its
/// map or set inconsistent, so a poisoned lock is taken as it is.
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}
