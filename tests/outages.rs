//! PostgreSQL restarts and outages while two worker processes run a split sweep,
//! on a cluster of the test's own (`OwnCluster`, stopped and started with
//! `pg_ctl`): the job succeeds with the numbers of an undisturbed run, nothing
//! fails, `/healthz` stays 200, `/readyz` and requests that need the database
//! answer 503 with Retry-After while it is down, and all reconnect by themselves.

use crate::common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::postgres::OwnCluster;
use common::*;

/// Directions of the sweep: 256 chunks of 256 directions (768 LPs each), so a
/// restart lands while chunks run and some are still queued.
const DIRS: usize = 256 * 256;

/// What `/readyz` answered, and when (since `t0`).
type Probes = Arc<Mutex<Vec<(Duration, u16)>>>;

/// Polls `/readyz` every 20 ms until `stop`; asserts that every 503 carries
/// Retry-After and problem+json.
fn probe_readiness(
    c: &reqwest::Client,
    s: &Server,
    t0: Instant,
    stop: Arc<std::sync::atomic::AtomicBool>,
) -> (Probes, tokio::task::JoinHandle<()>) {
    let (c, url, probes) = (c.clone(), s.url("/readyz"), Probes::default());
    let seen = probes.clone();
    let task = tokio::spawn(async move {
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            let r = c.get(&url).send().await.expect("GET /readyz");
            let status = r.status().as_u16();
            if status == 503 {
                assert!(
                    r.headers().contains_key("retry-after"),
                    "503 without Retry-After"
                );
                let ct = r.headers()["content-type"].to_str().unwrap().to_string();
                assert_eq!(ct, "application/problem+json");
            } else {
                assert_eq!(status, 200, "/readyz: {}", r.text().await.unwrap());
            }
            seen.lock().unwrap().push((t0.elapsed(), status));
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    });
    (probes, task)
}

/// An API process without workers and two single-thread workers on `db`, the
/// cat-birdy model posted and the sweep submitted; returns once chunks have
/// been stored (the job is running and split).
async fn running_sweep(db: &Arc<PgDb>) -> (Server, Vec<Worker>, reqwest::Client, String) {
    let api = Server::start_pg(db, &["--workers", "0"]);
    let opts = ["--chunk-lps", "768", "--poll-s", "0.05"];
    let workers: Vec<Worker> = (0..2).map(|_| Worker::single(db, &opts)).collect();
    let c = client();
    let model = post_model(&c, &api, model_bytes("cat-birdy.json")).await;
    let id = submit(&c, &api, &sweep(&model, DIRS, "fast")).await;
    let started = poll_job(&c, &api, &id, 120, |v| {
        v["progress"]["done"].as_u64().unwrap_or(0) > 0
            || v["status"] != "queued" && v["status"] != "running"
    })
    .await;
    assert_eq!(started.expect("the sweep started")["status"], "running");
    (api, workers, c, id)
}

/// The job succeeded with the undisturbed numbers, and no process logged a
/// job failure or an invalid-parameters report.
async fn succeeded_undisturbed(c: &reqwest::Client, api: &Server, workers: &[Worker], id: &str) {
    let job = wait_job(c, api, id, 300).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let r = get_json(c, api.url(&format!("/v1/jobs/{id}/result"))).await;
    assert_eq!(numbers(&r), numbers(&undisturbed(DIRS, "fast")));
    for w in workers {
        let log = w.log.lock().unwrap();
        assert!(
            !log.contains("job failed") && !log.contains("invalid parameters"),
            "{log}"
        );
    }
}

/// The first probe at or after `from` that answered `status`.
fn first(probes: &Probes, from: Duration, status: u16) -> Option<Duration> {
    let p = probes.lock().unwrap();
    p.iter()
        .find(|(t, s)| *t >= from && *s == status)
        .map(|(t, _)| *t)
}

/// `pg_ctl -m fast restart` while two workers run a split sweep: the job
/// succeeds with the undisturbed numbers, `/readyz` goes 503 and back to 200.
/// Prints the reconnect time (server accepting again to `/readyz` 200, and to
/// the job's progress moving on).
#[tokio::test]
async fn a_postgres_restart_during_a_split_sweep_loses_nothing() {
    let cluster = OwnCluster::start();
    let db = PgDb::create_on(&cluster);
    let (api, workers, c, id) = running_sweep(&db).await;
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let t0 = Instant::now();
    let (probes, prober) = probe_readiness(&c, &api, t0, stop.clone());
    tokio::time::sleep(Duration::from_millis(200)).await;
    let restart = t0.elapsed();
    let cluster = tokio::task::spawn_blocking(move || {
        cluster.restart_server();
        cluster
    })
    .await
    .unwrap();
    let back = t0.elapsed();
    // The job's progress once the API reads it again, then its next step: a
    // chunk stored by a worker after the restart.
    let job_url = api.url(&format!("/v1/jobs/{id}"));
    let progress = |v: &serde_json::Value| v["progress"]["done"].as_u64();
    let mut at_back = None;
    while at_back.is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the API did not reconnect"
        );
        at_back = progress(&get_json(&c, job_url.clone()).await);
    }
    let moved = poll_job(&c, &api, &id, 60, |v| {
        progress(v) > at_back || v["status"] == "succeeded"
    })
    .await;
    assert!(moved.is_some(), "no progress after the restart");
    let progressed = t0.elapsed();
    while first(&probes, back, 200).is_none() && t0.elapsed() < back + Duration::from_secs(30) {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    prober.await.unwrap();
    let down = first(&probes, restart, 503);
    let ready = down.and_then(|down| first(&probes, down, 200));
    let s = |t: Option<Duration>| t.map_or(f64::NAN, |t| (t - restart).as_secs_f64());
    eprintln!(
        "postgres restart: pg_ctl restart returned after {:.2} s; /readyz 503 from {:.2} s, 200 again at {:.2} s; \
         the job's progress moved on at {:.2} s (from the restart's start)",
        s(Some(back)),
        s(down),
        s(ready),
        s(Some(progressed))
    );
    assert!(
        down.is_some(),
        "/readyz never answered 503 during the restart"
    );
    assert!(
        ready.is_some(),
        "/readyz never answered 200 after the restart"
    );
    succeeded_undisturbed(&c, &api, &workers, &id).await;
    drop((api, workers));
    drop(cluster);
}

/// PostgreSQL stopped for about 5 s while the sweep runs: `/healthz` stays 200,
/// `/readyz`, a job's status and a model's upload answer 503 with Retry-After
/// (not 500), and once it is started again the job succeeds with the undisturbed
/// numbers; nothing failed.
#[tokio::test]
async fn a_postgres_stop_of_seconds_fails_nothing() {
    let cluster = OwnCluster::start();
    let db = PgDb::create_on(&cluster);
    let (api, workers, c, id) = running_sweep(&db).await;
    let cluster = tokio::task::spawn_blocking(move || {
        cluster.stop_server();
        cluster
    })
    .await
    .unwrap();
    let t0 = Instant::now();
    let health = c.get(api.url("/healthz")).send().await.unwrap();
    assert_eq!(health.status(), 200, "/healthz is liveness: no database");
    // Each waits for a connection up to the pool's acquire timeout (5 s).
    let (job, upload, ready) = tokio::join!(
        c.get(api.url(&format!("/v1/jobs/{id}"))).send(),
        send_model(&c, &api, demo_model()),
        c.get(api.url("/readyz")).send()
    );
    for r in [job.unwrap(), upload, ready.unwrap()] {
        let url = r.url().path().to_string();
        assert!(
            r.headers().contains_key("retry-after"),
            "{url}: no Retry-After"
        );
        let p = problem(r, 503).await;
        assert_eq!(p["type"], "/problems/unavailable", "{url}: {p}");
    }
    tokio::time::sleep(Duration::from_secs(3).saturating_sub(t0.elapsed())).await;
    let outage = t0.elapsed();
    let cluster = tokio::task::spawn_blocking(move || {
        cluster.start_server();
        cluster
    })
    .await
    .unwrap();
    let t1 = Instant::now();
    while c.get(api.url("/readyz")).send().await.unwrap().status() != 200 {
        assert!(t1.elapsed() < Duration::from_secs(30), "/readyz stayed 503");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    eprintln!(
        "postgres stopped {:.2} s: /readyz 200 {:.2} s after it accepted connections again",
        outage.as_secs_f64(),
        t1.elapsed().as_secs_f64()
    );
    succeeded_undisturbed(&c, &api, &workers, &id).await;
    drop((api, workers));
    drop(cluster);
}

/// An idle worker polling every 0.05 s while PostgreSQL is stopped: once its
/// first claim has failed (each waits up to the pool's 5 s acquire timeout),
/// 11 s more of outage log nothing more (claims back off, doubling up to 2 s,
/// and the failure is logged once per 30 s), and claiming works again within
/// seconds of the restart, logged once.
#[tokio::test]
async fn an_idle_worker_logs_an_outage_once() {
    let cluster = Arc::new(OwnCluster::start());
    let db = PgDb::create_on(&cluster);
    let worker = Worker::single(&db, &["--poll-s", "0.05"]);
    let wait_for = async |text: &str| {
        let t = Instant::now();
        while !worker.log.lock().unwrap().contains(text) {
            assert!(
                t.elapsed() < Duration::from_secs(30),
                "no {text:?}: {}",
                worker.log.lock().unwrap()
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    };
    wait_for("worker ready").await;
    let c = cluster.clone();
    tokio::task::spawn_blocking(move || c.stop_server())
        .await
        .unwrap();
    wait_for("claiming work failed").await;
    tokio::time::sleep(Duration::from_secs(11)).await;
    let c = cluster.clone();
    tokio::task::spawn_blocking(move || c.start_server())
        .await
        .unwrap();
    wait_for("claiming work again").await;
    let log = worker.log.lock().unwrap().clone();
    assert_eq!(log.matches("claiming work failed").count(), 1, "{log}");
    assert!(!log.contains("claiming work still fails"), "{log}");
}
