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
use std::time::{Duration, Instant};

use tokio::sync::Notify;
use tokio_util::sync::CancellationToken;

use super::error::{PrepareError, RunError};
use super::part_cache::PartCache;
use super::run::{self, run};
use super::spec::{Prepared, prepare_stored};
use super::split::ChunkSize;
use crate::control::{Control, Phase};
use crate::store::{
    ChunkFinished, ChunkPlan, ChunkRecord, Held, JobRecord, Scope, SplitState, Store, StoreError,
    Work, WorkerInfo,
};

/// Longest gap between heartbeats (bounds how long a cancel takes to arrive).
const MAX_HEARTBEAT: Duration = Duration::from_secs(1);
/// Claims of a job after which a result that cannot be stored fails it.
pub const MAX_STORE_ATTEMPTS: u32 = 3;
/// Default lease on claimed work.
pub const DEFAULT_LEASE: Duration = Duration::from_secs(10);
/// How long a store failure that passes (`StoreError::is_transient`) is retried
/// before the piece is given up to its lease (docs/operations.md, "Database outages").
pub const OUTAGE_RETRY: Duration = Duration::from_secs(60);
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
    /// the job has chunks already ([`SplitState`]). The workers of one process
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

/// What a computed piece counts as (`telemetry::computed`): its job's kind
/// and the worth of its units.
#[derive(Debug, Clone, Copy)]
struct Meter {
    kind: &'static str,
    per: crate::telemetry::PerUnit,
}

impl Meter {
    fn of(prepared: &Prepared) -> Self {
        Meter {
            kind: prepared.kind,
            per: prepared.spec.per_unit(),
        }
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
    pub fn notify(&self) {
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

    async fn heartbeat_loop(self: Arc<Self>) {
        let every = self.config.heartbeat();
        loop {
            let snapshot: Vec<(Key, Arc<Control>, bool)> = self
                .held()
                .iter()
                .map(|(k, e)| (k.clone(), e.control.clone(), e.reports_progress))
                .collect();
            let held: Vec<Held> = snapshot
                .iter()
                .map(|(k, c, progress)| Held {
                    job_id: k.0.clone(),
                    chunk: k.1,
                    progress: progress.then(|| c.progress()),
                })
                .collect();
            match self
                .store
                .heartbeat(&self.info, self.config.lease, &held)
                .await
            {
                Ok(alive) => {
                    for ((key, control, _), ok) in snapshot.iter().zip(alive) {
                        let computing = self.held().get(key).is_some_and(|e| e.computing);
                        if !ok && computing {
                            let why = self.why_stopped(&key.0).await;
                            tracing::info!(job = %key.0, chunk = ?key.1, "{why}: stopping");
                            control.cancel();
                        }
                    }
                }
                Err(e) => tracing::warn!(error = %e, "heartbeat failed"),
            }
            tokio::select! {
                _ = tokio::time::sleep(every) => {}
                _ = self.beat.notified() => {}
                _ = self.shutdown.cancelled() => return,
            }
        }
    }

    /// `free_ended_parts` once per heartbeat period, in a task of its own so a
    /// slow job lookup never delays a heartbeat (and with it the leases).
    async fn parts_loop(self: Arc<Self>) {
        let every = self.config.heartbeat();
        loop {
            self.free_ended_parts().await;
            tokio::select! {
                _ = tokio::time::sleep(every) => {}
                _ = self.shutdown.cancelled() => return,
            }
        }
    }

    /// Frees the kept parts of jobs that have ended: merged by another process,
    /// failed or cancelled (this process's own merge takes its parts while the
    /// job still runs), and any older than `PART_CACHE_AGE`. Without this a
    /// worker would hold them until its next insert. One job lookup per job with
    /// kept parts; none when there are none.
    async fn free_ended_parts(&self) {
        use crate::store::JobStatus::{Cancelled, Failed, Succeeded};
        self.parts.drop_expired();
        for id in self.parts.jobs() {
            let ended = match self.store.get_job(&id, Scope::All).await {
                Ok(Some(j)) => matches!(j.status, Succeeded | Failed | Cancelled),
                Ok(None) => true,
                Err(_) => false,
            };
            if ended {
                let bytes = self.parts.forget(&id);
                tracing::info!(job = %id, bytes, "kept parts of an ended job freed");
            }
        }
    }

    /// Why the store no longer leases a piece of job `id` that is computing
    /// here: the job was cancelled, or else the lease was lost.
    async fn why_stopped(&self, id: &str) -> &'static str {
        match self.store.get_job(id, Scope::All).await {
            Ok(Some(j)) if j.status == crate::store::JobStatus::Cancelled => "job cancelled",
            Ok(_) => "lease lost",
            Err(_) => "job cancelled or lease lost",
        }
    }

    /// Claims and runs work until shutdown. While claims fail (the database
    /// is down), the next try waits twice as long each time, from the poll
    /// interval up to [`CLAIM_BACKOFF_MAX`], and the failure is logged once
    /// and then once per [`OUTAGE_LOG_EVERY`], not at every try.
    async fn work_loop(self: Arc<Self>) {
        let mut outage: Option<(Instant, u32, Instant)> = None;
        while !self.shutdown.is_cancelled() {
            let claimed = self.store.claim(&self.info.id, self.config.lease).await;
            if claimed.is_ok()
                && let Some((since, tries, _)) = outage.take()
            {
                tracing::info!(
                    tries,
                    seconds = since.elapsed().as_secs_f64(),
                    "claiming work again"
                );
            }
            match claimed {
                Ok(Some(work)) => self.handle(work).await,
                Ok(None) => {
                    tokio::select! {
                        _ = self.wake.notified() => {}
                        _ = tokio::time::sleep(self.config.poll) => {}
                        _ = self.shutdown.cancelled() => {}
                    }
                }
                Err(e) => {
                    let now = Instant::now();
                    let (since, tries, logged) = outage.get_or_insert((now, 0, now));
                    if *tries == 0 {
                        tracing::error!(error = %e, "claiming work failed");
                    } else if now.duration_since(*logged) >= OUTAGE_LOG_EVERY {
                        *logged = now;
                        tracing::error!(error = %e, tries = *tries + 1,
                            seconds = since.elapsed().as_secs_f64(), "claiming work still fails");
                    }
                    let wait = self
                        .config
                        .poll
                        .saturating_mul(1 << (*tries).min(16))
                        .min(CLAIM_BACKOFF_MAX);
                    *tries += 1;
                    tokio::select! {
                        _ = tokio::time::sleep(wait) => {}
                        _ = self.shutdown.cancelled() => {}
                    }
                }
            }
        }
    }

    async fn handle(&self, work: Work) {
        match work {
            Work::Job(job) => self.run_job(job).await,
            Work::Chunk(job, chunk) => self.run_chunk(job, chunk).await,
            Work::Merge(job) => self.merge(job).await,
        }
    }

    /// The job's spec from its stored parameters. Parameters that no longer
    /// validate (e.g. a model was removed) and a store failure that does not
    /// pass fail the job with their reason; one that passes (the database
    /// restarting) is retried for up to [`OUTAGE_RETRY`], then the piece is left
    /// to its lease, to be claimed again (here or elsewhere) once the database is back.
    async fn prepare(&self, job: &JobRecord) -> Option<Prepared> {
        let outcome = self
            .retrying(
                "reading the job's inputs",
                OUTAGE_RETRY,
                |e| matches!(e, PrepareError::Store(f) if f.transient),
                || prepare_stored(&job.params, self.store.as_ref(), Scope::All),
            )
            .await;
        match outcome {
            Ok(p) => Some(p),
            Err(PrepareError::Store(f)) if f.transient => {
                tracing::error!(job = %job.id, error = %f, "the database stayed unreachable; the job is left to its lease");
                None
            }
            Err(e) => {
                self.fail(&job.id, &e.to_string()).await;
                None
            }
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

    /// Runs `f` on the compute pool while holding `key` (heartbeat, cancel). The
    /// piece stays held, its lease extended, until the returned [`Holding`] is
    /// dropped: after its result is stored.
    /// The piece reports its progress, and is counted when computed (`meter`).
    async fn compute<T: Send + 'static>(
        &self,
        key: Key,
        meter: Meter,
        f: impl FnOnce(&Control) -> Result<T, RunError> + Send + 'static,
    ) -> (Result<T, RunError>, Holding<'_>) {
        let (control, holding) = self.hold(key, true);
        let outcome = self.compute_held(&holding, control, Some(meter), f).await;
        (outcome, holding)
    }

    /// Runs `f` on the compute pool with the control of a piece already held;
    /// with a `meter`, the piece reports its progress and is counted when computed.
    async fn compute_held<T: Send + 'static>(
        &self,
        holding: &Holding<'_>,
        control: Arc<Control>,
        meter: Option<Meter>,
        f: impl FnOnce(&Control) -> Result<T, RunError> + Send + 'static,
    ) -> Result<T, RunError> {
        let key = &holding.key;
        let pool = self.pool.clone();
        let ctl = control.clone();
        let outcome = tokio::task::spawn_blocking(move || pool.install(|| f(&ctl))).await;
        if let Some(e) = self.held().get_mut(key) {
            e.computing = false;
        }
        if let Some(meter) = meter
            && matches!(outcome, Ok(Ok(_)))
        {
            // A piece faster than the heartbeat never wrote its progress; record the
            // final count (engines with an unknown total count up to it).
            let (done, total) = control.progress();
            let end = done.max(total);
            crate::telemetry::computed(meter.kind, end, meter.per);
            let last = Held {
                job_id: key.0.clone(),
                chunk: key.1,
                progress: Some((end, end)),
            };
            if let Err(e) = self
                .store
                .heartbeat(&self.info, self.config.lease, &[last])
                .await
            {
                tracing::warn!(error = %e, "recording final progress failed");
            }
        }
        outcome.unwrap_or_else(|panic| {
            Err(RunError::Failed(format!(
                "internal error while computing: {panic}"
            )))
        })
    }

    /// Retries a store write while its failure passes ([`StoreError::is_transient`]:
    /// a row another session holds (`lock_timeout`), a connection the server
    /// ended, a database restarting), for up to [`OUTAGE_RETRY`]. The piece's
    /// lease is extended meanwhile whenever the database answers.
    async fn persist<T, Fut>(&self, what: &str, write: impl FnMut() -> Fut) -> Result<T, StoreError>
    where
        Fut: std::future::Future<Output = Result<T, StoreError>>,
    {
        self.retrying(what, OUTAGE_RETRY, StoreError::is_transient, write)
            .await
    }

    /// Runs `attempt` until it succeeds, fails in a way `passes` rejects, or
    /// `limit` has passed (a drain cuts it at its own limit); waits 50 ms after the first failure,
    /// doubling up to [`MAX_HEARTBEAT`] (so a database back from a restart is
    /// used within about a second).
    async fn retrying<T, E: std::fmt::Display, Fut>(
        &self,
        what: &str,
        limit: Duration,
        passes: impl Fn(&E) -> bool,
        mut attempt: impl FnMut() -> Fut,
    ) -> Result<T, E>
    where
        Fut: std::future::Future<Output = Result<T, E>>,
    {
        let start = std::time::Instant::now();
        let mut wait = Duration::from_millis(50);
        loop {
            match attempt().await {
                Ok(v) => return Ok(v),
                Err(e) if passes(&e) && start.elapsed() + wait < limit => {
                    tracing::warn!(error = %e, what, "store failure; retrying");
                    tokio::time::sleep(wait).await;
                    wait = (wait * 2).min(MAX_HEARTBEAT);
                }
                Err(e) => return Err(e),
            }
        }
    }

    async fn run_job(&self, job: JobRecord) {
        let id = job.id.clone();
        tracing::info!(job = %id, kind = %job.kind, attempt = job.attempts, "job started");
        let Some(prepared) = self.prepare(&job).await else {
            return;
        };
        if let Some(plan) = self.split_plan(&job, &prepared).await {
            match self.store.plan_chunks(&id, &self.info.id, &plan).await {
                Ok(true) => {
                    tracing::info!(job = %id, chunks = plan.len(), "job split into chunks");
                    // Idle workers of this process join in; others find the chunks by polling.
                    self.wake.notify_waiters();
                }
                Ok(false) => tracing::info!(job = %id, "lease lost before splitting"),
                Err(e) => tracing::error!(job = %id, error = %e, "splitting the job failed"),
            }
            return;
        }
        let meter = Meter::of(&prepared);
        let Prepared { spec, params, .. } = prepared;
        let jid = id.clone();
        let (outcome, _holding) = self
            .compute((id.clone(), None), meter, move |ctl| {
                let t = std::time::Instant::now();
                let doc = run(&spec, &jid, &params, ctl)?;
                ctl.set_phase(Phase::Storing);
                let t_encode = std::time::Instant::now();
                let bytes = doc.encode();
                tracing::info!(job = %jid, compute_s = t_encode.duration_since(t).as_secs_f64(),
                    encode_s = t_encode.elapsed().as_secs_f64(), bytes = bytes.len(), "job computed");
                Ok(bytes)
            })
            .await;
        self.settle(&id, None, job.attempts, outcome).await;
    }

    /// The chunks `job` is split into, or None to run it whole ([`Splitting`]).
    /// A job run whole that holds chunks of an earlier split (under other chunk
    /// sizes) drops them first (`Queue::unsplit`). Only a job larger than a chunk,
    /// or one claimed before (a split job queued again), asks the store; when the
    /// store cannot tell, a job larger than a chunk is split (a lone process's
    /// split only costs time).
    async fn split_plan(&self, job: &JobRecord, prepared: &Prepared) -> Option<Vec<ChunkPlan>> {
        let plan = run::plan(&prepared.spec, self.config.chunk);
        let state = if plan.is_some() || job.attempts > 1 {
            let lease = self.config.lease;
            match self.store.split_state(&job.id, &self.info.id, lease).await {
                Ok(state) => state,
                Err(e) => {
                    tracing::warn!(job = %job.id, error = %e, "reading the job's split state failed");
                    SplitState {
                        others_live: true,
                        has_chunks: false,
                    }
                }
            }
        } else {
            SplitState::default()
        };
        let shared = state.others_live || state.has_chunks;
        let plan = plan.filter(|_| self.config.splitting == Splitting::Always || shared);
        if plan.is_none() && state.has_chunks {
            match self.store.unsplit(&job.id, &self.info.id).await {
                Ok(true) => tracing::info!(job = %job.id, "chunks of an earlier split dropped"),
                Ok(false) => tracing::info!(job = %job.id, "lease lost before unsplitting"),
                Err(e) => {
                    tracing::error!(job = %job.id, error = %e, "dropping the job's chunks failed")
                }
            }
        }
        plan
    }

    async fn run_chunk(&self, job: JobRecord, chunk: ChunkRecord) {
        let id = job.id.clone();
        tracing::info!(job = %id, chunk = chunk.index, start = chunk.start, end = chunk.end, "chunk started");
        let Some(prepared) = self.prepare(&job).await else {
            return;
        };
        let c = chunk.clone();
        let meter = Meter::of(&prepared);
        let (outcome, holding) = self
            .compute((id.clone(), Some(chunk.index)), meter, move |ctl| {
                run::run_chunk(&prepared.spec, &c, ctl)
            })
            .await;
        let bytes = match outcome {
            Ok(bytes) => bytes,
            Err(e) => {
                return self
                    .settle(&id, Some(chunk.index), job.attempts, Err(e))
                    .await;
            }
        };
        let finished = self
            .persist("storing a chunk", || {
                self.store
                    .finish_chunk(&chunk, &self.info.id, self.config.lease, &bytes)
            })
            .await;
        drop(holding);
        if matches!(finished, Ok(ChunkFinished::Merge | ChunkFinished::Stored)) {
            self.parts.insert(&chunk, bytes);
        }
        match finished {
            Ok(ChunkFinished::Merge) => self.merge(job).await,
            Ok(ChunkFinished::Stored) => {
                tracing::info!(job = %id, chunk = chunk.index, "chunk stored");
                lock(&self.chunked).insert(id);
            }
            Ok(ChunkFinished::Lost) => {
                tracing::info!(job = %id, chunk = chunk.index, "chunk discarded: cancelled or lease lost")
            }
            Err(e) => {
                tracing::error!(job = %id, chunk = chunk.index, error = %e, "storing a chunk failed")
            }
        }
    }

    /// Merges a split job's chunks into its result (this process holds its lease).
    async fn merge(&self, job: JobRecord) {
        let id = job.id.clone();
        // Held, and merging, from the read of the chunks' results on.
        let (control, holding) = self.hold((id.clone(), None), false);
        control.set_phase(Phase::Merging);
        let Some(prepared) = self.prepare(&job).await else {
            return;
        };
        let t = std::time::Instant::now();
        let mut mine = self.parts.take_job(&id);
        let held: Vec<_> = mine.iter().map(|(k, _)| *k).collect();
        let read_parts = self.persist("reading chunk results", || {
            self.store.chunk_results(&id, &held)
        });
        let mut parts = match read_parts.await {
            Ok(p) => p,
            Err(e) => {
                tracing::error!(job = %id, error = %e, "reading chunk results failed");
                return;
            }
        };
        let read = parts.iter().filter(|(_, bytes)| bytes.is_some()).count();
        for (chunk, bytes) in &mut parts {
            let k = (chunk.index, chunk.start, chunk.end);
            if bytes.is_none()
                && let Some(at) = mine.iter().position(|(held, _)| *held == k)
            {
                *bytes = Some(mine.swap_remove(at).1);
            }
        }
        let read_s = t.elapsed().as_secs_f64();
        let jid = id.clone();
        let outcome = self
            .compute_held(&holding, control, None, move |ctl| {
                let Prepared { spec, params, .. } = prepared;
                let t = std::time::Instant::now();
                let doc = run::merge(&spec, &jid, &params, parts)?;
                ctl.set_phase(Phase::Storing);
                let t_encode = std::time::Instant::now();
                let bytes = doc.encode();
                tracing::info!(job = %jid, parts_read = read, read_s, merge_s = t_encode.duration_since(t).as_secs_f64(),
                    encode_s = t_encode.elapsed().as_secs_f64(), bytes = bytes.len(), "job merged");
                Ok(bytes)
            })
            .await;
        self.settle(&id, None, job.attempts, outcome).await;
    }

    /// Records how a job (chunk None) or chunk computation ended; a job's result
    /// is stored only if this process still holds the job. A result that cannot
    /// be stored (`persist`) runs again on the next claim, unless this was
    /// attempt [`MAX_STORE_ATTEMPTS`] and the failure does not pass: then the job
    /// fails with the store's error, rather than being recomputed forever (a
    /// result the database refuses, such as one over its value size limit). A
    /// database outage never fails a job.
    async fn settle(
        &self,
        id: &str,
        chunk: Option<u32>,
        attempts: u32,
        outcome: Result<Vec<u8>, RunError>,
    ) {
        match outcome {
            Ok(bytes) => match self
                .persist("storing a result", || {
                    self.store.finish_job(id, &self.info.id, "mfr1", &bytes)
                })
                .await
            {
                Ok(true) => {
                    tracing::info!(job = %id, "job succeeded");
                    self.finished.notify_waiters();
                    if let Err(e) = self.store.free_merged_chunks(id).await {
                        tracing::warn!(job = %id, error = %e, "freeing merged chunk results failed");
                    }
                }
                Ok(false) => tracing::info!(job = %id, "result discarded: cancelled or lease lost"),
                Err(e) if attempts >= MAX_STORE_ATTEMPTS && !e.is_transient() => {
                    tracing::error!(job = %id, error = %e, attempts, "storing a result failed: the job fails");
                    self.fail(
                        id,
                        &format!(
                            "its result ({} bytes) could not be stored on attempt {attempts}, the last allowed (the database's error is in the server log)",
                            bytes.len()
                        ),
                    )
                    .await
                }
                Err(e) => {
                    tracing::error!(job = %id, error = %e, attempts, "storing a result failed; it runs again")
                }
            },
            Err(RunError::Failed(e)) => self.fail(id, &e).await,
            Err(RunError::Cancelled(_)) if self.shutdown.is_cancelled() => {
                // Not the user's cancel: give the work back for another worker.
                match self
                    .persist("releasing work", || {
                        self.store.release(&self.info.id, id, chunk)
                    })
                    .await
                {
                    Ok(()) => {
                        tracing::info!(job = %id, chunk = ?chunk, "work released at shutdown")
                    }
                    Err(e) => tracing::error!(job = %id, error = %e, "releasing work failed"),
                }
            }
            Err(RunError::Cancelled(_)) => {
                tracing::info!(job = %id, chunk = ?chunk, "stopped: cancelled or lease lost")
            }
        }
    }

    async fn fail(&self, id: &str, error: &str) {
        tracing::warn!(job = %id, error, "job failed");
        self.parts.forget(id);
        if let Err(e) = self
            .persist("recording a failure", || self.store.fail_job(id, error))
            .await
        {
            tracing::error!(job = %id, error = %e, "recording a failure failed");
        }
        self.finished.notify_waiters();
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
