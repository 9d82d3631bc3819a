//! The worker pool: `workers` tasks claim queued jobs from the store in FIFO order
//! and run them off the async runtime, on one rayon pool sized to the cores (so
//! the total number of computing threads never exceeds the cores, however many
//! jobs run at once, and status requests stay fast).
//!
//! Durability: a job is claimed by marking it `running` in the store; a process
//! that dies leaves it `running`, and the next start re-queues it
//! (`Store::recover_running`). Shutdown cancels running computations and
//! re-queues their jobs.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::Notify;
use tokio_util::sync::CancellationToken;

use super::run::{RunError, run};
use super::spec::{StoreInputs, prepare};
use crate::control::Control;
use crate::store::{JobRecord, Store};

/// How often a running job's progress is written to the store.
const PROGRESS_INTERVAL: Duration = Duration::from_millis(500);
/// How often idle workers look for work without being notified (jobs queued by
/// another process, or after a restart).
const POLL_INTERVAL: Duration = Duration::from_secs(1);

/// Shared state of the pool.
pub struct Runner {
    store: Arc<dyn Store>,
    pool: Arc<rayon::ThreadPool>,
    running: Mutex<HashMap<String, Arc<Control>>>,
    wake: Notify,
    shutdown: CancellationToken,
}

impl Runner {
    pub fn new(store: Arc<dyn Store>, threads: usize) -> Arc<Self> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .thread_name(|i| format!("musclefeas-compute-{i}"))
            .build()
            .expect("rayon pool");
        Arc::new(Runner {
            store,
            pool: Arc::new(pool),
            running: Mutex::new(HashMap::new()),
            wake: Notify::new(),
            shutdown: CancellationToken::new(),
        })
    }

    /// Starts `workers` worker tasks; they stop after `shutdown`.
    pub fn start(self: &Arc<Self>, workers: usize) -> Vec<tokio::task::JoinHandle<()>> {
        (0..workers.max(1))
            .map(|_| {
                let me = self.clone();
                tokio::spawn(async move { me.work_loop().await })
            })
            .collect()
    }

    /// Wakes an idle worker (after a submission).
    pub fn notify(&self) {
        self.wake.notify_one();
    }

    /// Live progress of a job running in this process.
    pub fn progress(&self, id: &str) -> Option<(u64, u64)> {
        self.running
            .lock()
            .expect("lock")
            .get(id)
            .map(|c| c.progress())
    }

    /// Stops a running computation (the store already says `cancelled`).
    pub fn cancel(&self, id: &str) {
        if let Some(c) = self.running.lock().expect("lock").get(id) {
            c.cancel();
        }
    }

    /// Cancels running computations so their jobs are re-queued, and stops the workers.
    pub fn shutdown(&self) {
        self.shutdown.cancel();
        for c in self.running.lock().expect("lock").values() {
            c.cancel();
        }
    }

    async fn work_loop(self: Arc<Self>) {
        while !self.shutdown.is_cancelled() {
            match self.store.claim_job().await {
                Ok(Some(job)) => self.run_job(job).await,
                Ok(None) => {
                    tokio::select! {
                        _ = self.wake.notified() => {}
                        _ = tokio::time::sleep(POLL_INTERVAL) => {}
                        _ = self.shutdown.cancelled() => {}
                    }
                }
                Err(e) => {
                    tracing::error!(error = %e, "claiming a job failed");
                    tokio::time::sleep(POLL_INTERVAL).await;
                }
            }
        }
    }

    async fn run_job(&self, job: JobRecord) {
        let id = job.id.clone();
        tracing::info!(job = %id, kind = %job.kind, attempt = job.attempts, "job started");
        let prepared = match prepare(&job.params, &StoreInputs(self.store.as_ref())).await {
            Ok(p) => p,
            Err(e) => {
                self.fail(&id, &format!("invalid parameters: {e}")).await;
                return;
            }
        };
        let control = Arc::new(Control::new());
        self.running
            .lock()
            .expect("lock")
            .insert(id.clone(), control.clone());
        let ticker = {
            let (store, control, id) = (self.store.clone(), control.clone(), id.clone());
            tokio::spawn(async move {
                loop {
                    tokio::time::sleep(PROGRESS_INTERVAL).await;
                    let (done, total) = control.progress();
                    let _ = store.set_progress(&id, done, total).await;
                }
            })
        };
        let pool = self.pool.clone();
        let (params, ctl) = (job.params.clone(), control.clone());
        let spec = prepared.spec;
        let jid = id.clone();
        let outcome = tokio::task::spawn_blocking(move || {
            pool.install(|| {
                let t = std::time::Instant::now();
                let doc = run(&spec, &jid, &params, &ctl)?;
                let t_encode = std::time::Instant::now();
                let bytes = doc.encode();
                tracing::info!(job = %jid, compute_s = t_encode.duration_since(t).as_secs_f64(),
                    encode_s = t_encode.elapsed().as_secs_f64(), bytes = bytes.len(), "job computed");
                Ok::<_, RunError>(bytes)
            })
        })
        .await;
        ticker.abort();
        self.running.lock().expect("lock").remove(&id);
        match outcome {
            Ok(Ok(bytes)) => {
                // A job faster than the ticker never wrote its progress; record the
                // final count (engines with an unknown total count up to it).
                let (done, total) = control.progress();
                let total = total.max(done);
                let stored = self.store.set_progress(&id, total, total).await;
                match stored.and(self.store.finish_job(&id, "mfr1", &bytes).await) {
                    Ok(()) => tracing::info!(job = %id, "job succeeded"),
                    Err(e) => tracing::error!(job = %id, error = %e, "storing a result failed"),
                }
            }
            Ok(Err(RunError::Failed(e))) => self.fail(&id, &e).await,
            Ok(Err(RunError::Cancelled(_))) if self.shutdown.is_cancelled() => {
                // Not the user's cancel: run it again on the next start.
                let _ = self.store.requeue_job(&id).await;
                tracing::info!(job = %id, "job re-queued at shutdown");
            }
            Ok(Err(RunError::Cancelled(_))) => tracing::info!(job = %id, "job cancelled"),
            Err(panic) => {
                self.fail(&id, &format!("internal error while computing: {panic}"))
                    .await;
            }
        }
    }

    async fn fail(&self, id: &str, error: &str) {
        tracing::warn!(job = %id, error, "job failed");
        if let Err(e) = self.store.fail_job(id, error).await {
            tracing::error!(job = %id, error = %e, "recording a failure failed");
        }
    }
}
