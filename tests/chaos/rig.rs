//! The processes of a soak and the faults done to them: API processes, worker
//! processes and the database server, started with the helpers of
//! tests/common, killed -9 and restarted, paused with SIGSTOP (resumed later,
//! or never), and PostgreSQL restarted with `pg_ctl -m fast restart`. Every
//! fault is logged with its time in [`Shared`], which the users' requests and
//! the final checks read.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::common::postgres::OwnCluster;
use crate::common::*;
use musclefeas::numerics::splitmix::SplitMix64;
use serde_json::Value;

/// Seconds claimed work stays leased without a heartbeat (`--lease-s`).
pub const LEASE_S: u64 = 3;

/// The service's SplitMix64, seeded, so a soak's schedule can be replayed.
pub struct Rng(SplitMix64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(SplitMix64::new(seed))
    }

    pub fn next(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in `0..n` (n > 0).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }

    /// Uniform in `[lo, hi)`.
    pub fn between(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.0.next_f64()
    }

    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len() as u64) as usize]
    }
}

/// Where clients reach one API process: `up` is false from just before it is
/// killed until its successor is ready; `generation` counts its kills.
#[derive(Clone)]
pub struct ApiSlot {
    pub base: String,
    pub up: bool,
    pub generation: u64,
}

/// What was done to which process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum FaultKind {
    KillWorker,
    KillApi,
    PauseWorker,
    PauseWorkerForever,
    RestartPostgres,
}

#[derive(Debug, Clone)]
pub struct Fault {
    pub at: Duration,
    pub kind: FaultKind,
    /// Until the service answered again (API kill: its successor ready; the
    /// PostgreSQL restart: every `/readyz` 200 again); worker faults are
    /// measured by their jobs ([`Watch`]).
    pub recovered: Option<Duration>,
}

/// A job a faulted worker held at the fault, and when it then finished.
pub struct Watch {
    pub fault: Duration,
    pub job: String,
    pub finished: Option<Duration>,
}

/// One HTTP exchange of the soak.
pub struct Call {
    pub at: Duration,
    pub took: Duration,
    pub route: &'static str,
    /// The status and whether it carried Retry-After, or the transport error.
    pub outcome: Result<(u16, bool), String>,
    /// A transport error of a process killed while it was asked.
    pub killed: bool,
}

/// The state every task of a soak shares.
pub struct Shared {
    pub t0: Instant,
    pub apis: Mutex<Vec<ApiSlot>>,
    pub faults: Mutex<Vec<Fault>>,
    /// While PostgreSQL was unavailable: from the restart to every `/readyz` 200.
    pub db_down: Mutex<Vec<(Duration, Duration)>>,
    pub calls: Mutex<Vec<Call>>,
    /// Every job id a user was given, with its request.
    pub jobs: Mutex<BTreeMap<String, Value>>,
    pub watches: Mutex<Vec<Watch>>,
    /// Job submissions in flight (an API is killed while one is).
    pub posting: AtomicUsize,
    pub stop: AtomicBool,
    next: AtomicUsize,
}

/// A reply read to its end.
pub struct Reply {
    pub status: u16,
    pub body: Vec<u8>,
}

impl Shared {
    pub fn new() -> Arc<Shared> {
        Arc::new(Shared {
            t0: Instant::now(),
            apis: Mutex::default(),
            faults: Mutex::default(),
            db_down: Mutex::default(),
            calls: Mutex::default(),
            jobs: Mutex::default(),
            watches: Mutex::default(),
            posting: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
            next: AtomicUsize::new(0),
        })
    }

    pub fn now(&self) -> Duration {
        self.t0.elapsed()
    }

    pub fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Sends `make(client, base)` to an API process that is up (in turn),
    /// reads the reply whole and logs the exchange; None when none is up or
    /// the request failed in transport.
    pub async fn call(
        &self,
        c: &reqwest::Client,
        route: &'static str,
        make: impl Fn(&reqwest::Client, &str) -> reqwest::RequestBuilder,
    ) -> Option<Reply> {
        let slots = self.apis.lock().unwrap().clone();
        let start = self.next.fetch_add(1, Ordering::Relaxed);
        let Some(i) = (0..slots.len())
            .map(|k| (start + k) % slots.len())
            .find(|&i| slots[i].up)
        else {
            tokio::time::sleep(Duration::from_millis(100)).await;
            return None;
        };
        let at = self.now();
        let sent = make(c, &slots[i].base).send().await;
        let read = match sent {
            Ok(r) => {
                let (status, retry) =
                    (r.status().as_u16(), r.headers().contains_key("retry-after"));
                r.bytes().await.map(|b| (status, retry, b.to_vec()))
            }
            Err(e) => Err(e),
        };
        let took = self.now() - at;
        let (outcome, reply) = match read {
            Ok((status, retry, body)) => (Ok((status, retry)), Some(Reply { status, body })),
            Err(e) => (Err(format!("{e:?}")), None),
        };
        let now = self.apis.lock().unwrap()[i].clone();
        let killed = outcome.is_err() && (!now.up || now.generation != slots[i].generation);
        self.calls.lock().unwrap().push(Call {
            at,
            took,
            route,
            outcome,
            killed,
        });
        if reply.is_none() {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        reply
    }

    /// [`Shared::call`] until it is answered with a status other than 503 and
    /// 429, or `secs` pass.
    pub async fn call_until(
        &self,
        c: &reqwest::Client,
        route: &'static str,
        secs: u64,
        make: impl Fn(&reqwest::Client, &str) -> reqwest::RequestBuilder,
    ) -> Option<Reply> {
        let deadline = self.now() + Duration::from_secs(secs);
        while self.now() < deadline {
            match self.call(c, route, &make).await {
                Some(r) if r.status != 503 && r.status != 429 => return Some(r),
                Some(_) => tokio::time::sleep(Duration::from_millis(200)).await,
                None => {}
            }
        }
        None
    }

    fn fault(&self, kind: FaultKind, at: Duration, recovered: Option<Duration>) {
        self.faults.lock().unwrap().push(Fault {
            at,
            kind,
            recovered,
        });
    }
}

/// A worker process's slot: running (maybe paused), or killed.
struct WorkerSlot {
    worker: Option<Worker>,
    /// Paused until this time (`Duration::MAX`: for good).
    paused: Option<Duration>,
}

/// The processes of one soak: one SQLite server (API and workers), or API and
/// worker processes on a PostgreSQL cluster of the soak's own.
pub struct Rig {
    pub shared: Arc<Shared>,
    apis: Vec<Option<Server>>,
    workers: Vec<WorkerSlot>,
    cluster: Option<OwnCluster>,
    db: Option<Arc<PgDb>>,
    worker_opts: Vec<String>,
    /// The logs of every process started, to search for panics.
    pub logs: Vec<Log>,
    /// Reads `/v1/workers` (which worker holds which job).
    pub admin: Option<reqwest::Client>,
}

/// Options of every process: a short lease, fast polls, small chunks so
/// small jobs are split too.
const WORK_OPTS: [&str; 8] = [
    "--lease-s",
    "3",
    "--poll-s",
    "0.2",
    "--chunk-lps",
    "3000",
    "--chunk-iterations",
    "100",
];

/// Options of API processes: three users' polls and submissions within limits.
pub const API_OPTS: [&str; 6] = [
    "--user-requests-per-second",
    "1000",
    "--user-burst",
    "1000",
    "--user-max-active-jobs",
    "0",
];

impl Rig {
    /// Two API processes (no workers of their own) and four single-thread
    /// worker processes on a fresh database of a cluster of the soak's own.
    /// `tokens` are created before the second API starts.
    pub fn postgres(tokens: impl FnOnce(&Server)) -> Rig {
        let cluster = OwnCluster::start();
        let db = PgDb::create_on(&cluster);
        let mut api_opts: Vec<&str> = vec!["--workers", "0"];
        api_opts.extend(API_OPTS.iter().chain(&WORK_OPTS));
        let first = Server::start_pg(&db, &api_opts);
        tokens(&first);
        let second = Server::start_pg(&db, &api_opts);
        let mut rig = Rig::new(vec![first, second]);
        rig.worker_opts = WORK_OPTS.iter().map(|s| s.to_string()).collect();
        for _ in 0..4 {
            let w = rig.start_worker(&db);
            rig.workers.push(WorkerSlot {
                worker: Some(w),
                paused: None,
            });
        }
        rig.cluster = Some(cluster);
        rig.db = Some(db);
        rig
    }

    /// One SQLite server running two jobs at a time.
    pub fn sqlite(tokens: impl FnOnce(&Server)) -> Rig {
        let mut opts: Vec<&str> = vec!["--workers", "2", "--threads", "2"];
        opts.extend(API_OPTS.iter().chain(&WORK_OPTS));
        let server = Server::start(&opts);
        tokens(&server);
        Rig::new(vec![server])
    }

    fn new(apis: Vec<Server>) -> Rig {
        let shared = Shared::new();
        *shared.apis.lock().unwrap() = apis
            .iter()
            .map(|s| ApiSlot {
                base: s.base.clone(),
                up: true,
                generation: 0,
            })
            .collect();
        Rig {
            shared,
            logs: apis.iter().map(|s| s.log.clone()).collect(),
            apis: apis.into_iter().map(Some).collect(),
            workers: vec![],
            cluster: None,
            db: None,
            worker_opts: vec![],
            admin: None,
        }
    }

    fn start_worker(&mut self, db: &Arc<PgDb>) -> Worker {
        let opts: Vec<&str> = self.worker_opts.iter().map(String::as_str).collect();
        let w = Worker::single(db, &opts);
        self.logs.push(w.log.clone());
        w
    }

    /// [`Rig::start_worker`] off the runtime's threads (it waits for the ready line).
    async fn restart_worker(&mut self, db: Arc<PgDb>) -> Worker {
        let opts = self.worker_opts.clone();
        let w = tokio::task::spawn_blocking(move || {
            let opts: Vec<&str> = opts.iter().map(String::as_str).collect();
            Worker::single(&db, &opts)
        })
        .await
        .unwrap();
        self.logs.push(w.log.clone());
        w
    }

    /// Faults at random moments (gaps of 1.5 to 5 s) until `until`: kill -9
    /// of a worker or an API process, each restarted after 0.2 to 2 s;
    /// SIGSTOP of a worker, resumed after 1 s to three leases, the first
    /// pause of the second half never; PostgreSQL restarted once, at a random
    /// moment of the middle third. At least two workers stay unpaused and
    /// running, and on PostgreSQL one API process up.
    pub async fn chaos(&mut self, until: Duration, rng: &mut Rng) {
        let mut restart_pg =
            (self.cluster.is_some()).then(|| until.mul_f64(rng.between(1.0 / 3.0, 2.0 / 3.0)));
        let mut forever_done = false;
        while self.shared.now() < until {
            tokio::time::sleep(Duration::from_secs_f64(rng.between(1.5, 5.0))).await;
            let now = self.shared.now();
            for slot in &mut self.workers {
                if slot.paused.is_some_and(|t| t <= now) {
                    signal(slot.worker.as_ref().unwrap().pid, "-CONT");
                    slot.paused = None;
                }
            }
            if restart_pg.is_some_and(|t| t <= now) {
                restart_pg = None;
                self.restart_postgres().await;
                continue;
            }
            let healthy: Vec<usize> = (0..self.workers.len())
                .filter(|&i| self.workers[i].paused.is_none())
                .collect();
            let any_paused = self
                .workers
                .iter()
                .any(|w| w.paused.is_some_and(|t| t != Duration::MAX));
            match rng.below(10) {
                0..=3 if healthy.len() > 2 => {
                    let i = *rng.pick(&healthy);
                    let pause = rng.between(0.2, 2.0);
                    self.kill_worker(i, pause).await;
                }
                7..=9 if healthy.len() > 2 && !any_paused => {
                    let i = *rng.pick(&healthy);
                    let forever = !forever_done && now > until / 2;
                    forever_done |= forever;
                    self.pause_worker(i, forever, rng.between(1.0, 3.0 * LEASE_S as f64))
                        .await;
                }
                _ => {
                    let i = rng.below(self.apis.len() as u64) as usize;
                    self.kill_api(i, rng.between(0.2, 2.0)).await;
                }
            }
        }
    }

    /// The jobs worker `i` holds now (`GET /v1/workers`), watched from `at`.
    async fn watch_held(&self, i: usize, at: Duration) {
        let (Some(admin), Some(w)) = (&self.admin, &self.workers[i].worker) else {
            return;
        };
        let Some(r) = self
            .shared
            .call(admin, "/v1/workers", |c, b| {
                c.get(format!("{b}/v1/workers"))
            })
            .await
        else {
            return;
        };
        let v: Value = serde_json::from_slice(&r.body).unwrap_or_default();
        let mut watches = self.shared.watches.lock().unwrap();
        for worker in v["workers"].as_array().into_iter().flatten() {
            if worker["pid"].as_u64() != Some(u64::from(w.pid)) {
                continue;
            }
            for cur in worker["current"].as_array().into_iter().flatten() {
                if let Some(job) = cur["job"].as_str() {
                    watches.push(Watch {
                        fault: at,
                        job: job.to_string(),
                        finished: None,
                    });
                }
            }
        }
    }

    async fn kill_worker(&mut self, i: usize, pause_s: f64) {
        let at = self.shared.now();
        self.watch_held(i, at).await;
        self.workers[i].worker.take().unwrap().process.kill();
        self.shared.fault(FaultKind::KillWorker, at, None);
        tokio::time::sleep(Duration::from_secs_f64(pause_s)).await;
        let w = self.restart_worker(self.db.clone().unwrap()).await;
        self.workers[i].worker = Some(w);
    }

    async fn pause_worker(&mut self, i: usize, forever: bool, resume_after_s: f64) {
        let at = self.shared.now();
        self.watch_held(i, at).await;
        signal(self.workers[i].worker.as_ref().unwrap().pid, "-STOP");
        self.workers[i].paused = Some(if forever {
            Duration::MAX
        } else {
            at + Duration::from_secs_f64(resume_after_s)
        });
        let kind = if forever {
            FaultKind::PauseWorkerForever
        } else {
            FaultKind::PauseWorker
        };
        self.shared.fault(kind, at, None);
    }

    /// kill -9 of API process `i` (waiting up to a second for a job
    /// submission in flight, so the kill lands during writes), its successor
    /// started on the same database after `pause_s`. On PostgreSQL the other
    /// one must be up.
    async fn kill_api(&mut self, i: usize, pause_s: f64) {
        for _ in 0..50 {
            if self.shared.posting.load(Ordering::Relaxed) > 0 {
                break;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let at = self.shared.now();
        {
            let mut slots = self.shared.apis.lock().unwrap();
            slots[i].up = false;
            slots[i].generation += 1;
        }
        let mut server = self.apis[i].take().unwrap();
        server.kill();
        tokio::time::sleep(Duration::from_secs_f64(pause_s)).await;
        let server = tokio::task::spawn_blocking(move || server.restart())
            .await
            .unwrap();
        self.logs.push(server.log.clone());
        {
            let mut slots = self.shared.apis.lock().unwrap();
            slots[i].base = server.base.clone();
            slots[i].up = true;
        }
        self.apis[i] = Some(server);
        let back = self.shared.now();
        self.shared.fault(FaultKind::KillApi, at, Some(back));
    }

    /// `pg_ctl -m fast restart`; the outage lasts until every API process's
    /// `/readyz` answers 200 again.
    async fn restart_postgres(&mut self) {
        let at = self.shared.now();
        let cluster = self.cluster.take().unwrap();
        let cluster = tokio::task::spawn_blocking(move || {
            cluster.restart_server();
            cluster
        })
        .await
        .unwrap();
        self.cluster = Some(cluster);
        let c = client();
        for base in self.apis.iter().flatten().map(|s| s.base.clone()) {
            let deadline = self.shared.now() + Duration::from_secs(60);
            while self.shared.now() < deadline {
                match c.get(format!("{base}/readyz")).send().await {
                    Ok(r) if r.status() == 200 => break,
                    _ => tokio::time::sleep(Duration::from_millis(20)).await,
                }
            }
        }
        let back = self.shared.now();
        self.shared.db_down.lock().unwrap().push((at, back));
        self.shared
            .fault(FaultKind::RestartPostgres, at, Some(back));
    }

    /// Every paused worker but the one paused for good resumed.
    pub fn resume(&mut self) {
        for slot in &mut self.workers {
            if slot.paused.is_some_and(|t| t != Duration::MAX) {
                signal(slot.worker.as_ref().unwrap().pid, "-CONT");
                slot.paused = None;
            }
        }
    }
}
