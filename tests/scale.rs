//! Scale-out on PostgreSQL: several API and worker processes on loopback share
//! one fresh database; a worker killed -9 mid-sweep; cancellation and
//! submissions across API processes; the 1-vs-3-worker benchmark (`--ignored`).

use crate::common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::{Value, json};

async fn get(c: &reqwest::Client, s: &Server, path: &str) -> Value {
    c.get(s.url(path))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap()
}

/// A reference-solver sweep on cat-birdy, cheap per direction (one muscle's
/// bounds at alpha 1) so that many chunks take a few seconds.
fn sweep(model: &str, dirs: usize) -> Value {
    json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": dirs},
           "alphas": [1.0], "muscles": ["adf"], "solver": "reference"})
}

fn numbers(r: &Value) -> Value {
    json!({"max_force": r["max_force"], "bounds": r["bounds"],
           "activation_at_max": r["activation_at_max"], "status": r["status"], "lp_count": r["lp_count"]})
}

/// One API process (no workers) and three worker processes; one worker is
/// killed -9 while it computes a chunk. Another worker takes the chunk over when
/// the lease (3 s here) expires, and the job completes with the numbers of a
/// single-machine run, bit for bit.
#[tokio::test]
async fn a_worker_killed_mid_sweep_loses_its_chunk_and_the_job_still_matches() {
    // Six chunks of 1,024 directions, about a second each with clarabel: long
    // enough that all three workers' heartbeats (every 0.3 s) show them holding
    // one at once, on a quiet machine too, before the job is done.
    const DIRS: usize = 6 * 1024;
    let db = PgDb::create();
    let api = Server::start_pg(&db, &["--workers", "0"]);
    let opts = [
        // 1,024 directions of `sweep` (one muscle, one alpha: 3 LPs each).
        "--chunk-lps",
        "3072",
        "--lease-s",
        "3",
    ];
    let mut workers: Vec<Worker> = (0..3).map(|_| Worker::single(&db, &opts)).collect();
    let c = client();
    let model = post_model(&c, &api, model_bytes("cat-birdy.json")).await;
    let t = Instant::now();
    let job = post_job(&c, &api, &sweep(&model, DIRS)).await;
    let id = job["id"].as_str().unwrap().to_string();

    // Wait until every worker holds a chunk and some progress is recorded, then kill one.
    let victim = loop {
        let h = chunk_holders(&c, &api, &id).await;
        let v = get(&c, &api, &format!("/v1/jobs/{id}")).await;
        if h.len() == 3 && v["progress"]["done"].as_u64().unwrap() > 0 {
            break h[0];
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "chunks never ran: {v}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    let w = workers
        .iter_mut()
        .find(|w| u64::from(w.pid) == victim.0)
        .unwrap();
    w.process.kill();
    let killed = Instant::now();
    println!(
        "killed worker {} holding chunk {} after {:.1} s",
        victim.0,
        victim.1,
        t.elapsed().as_secs_f64()
    );

    let done = wait_job(&c, &api, &id, 300).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["progress"]["done"], DIRS);
    assert_eq!(done["progress"]["total"], DIRS);
    // The killed worker's chunk ran twice.
    assert_eq!(done["attempts"], 2, "{done}");
    println!(
        "distributed sweep done in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let r = get(&c, &api, &format!("/v1/jobs/{id}/result")).await;
    assert_eq!(r["directions"].as_array().unwrap().len(), DIRS);
    assert_eq!(numbers(&r), numbers(&undisturbed(DIRS, "reference")));
    assert_eq!(
        db.scalar("SELECT COUNT(*) FROM results").await,
        1,
        "one result stored"
    );
    // The killed worker stops being reported alive (10 s without a heartbeat).
    tokio::time::sleep(Duration::from_secs(11).saturating_sub(killed.elapsed())).await;
    let ws = get(&c, &api, "/v1/workers").await;
    let dead = ws["workers"]
        .as_array()
        .unwrap()
        .iter()
        .find(|w| w["pid"] == victim.0)
        .unwrap();
    assert_eq!(dead["alive"], false, "{dead}");
}

/// Two API processes on one database: each sees the other's models and jobs;
/// concurrent identical submissions to both make one job and one result; a
/// cancel sent to one API stops the computation on another process's workers
/// within about a second; SIGTERM drains a worker.
#[tokio::test]
async fn api_processes_share_jobs_cancels_and_deduplicate_submissions() {
    let db = PgDb::create();
    let a = Server::start_pg(&db, &["--workers", "0"]);
    let b = Server::start_pg(&db, &["--workers", "0"]);
    let mut worker = Worker::start(&db, &["--workers", "2", "--chunk-lps", "768"]);
    let c = client();
    let model = post_model(&c, &a, model_bytes("cat-birdy.json")).await;
    assert_eq!(
        get(&c, &b, &format!("/v1/models/{model}")).await["name"],
        get(&c, &a, &format!("/v1/models/{model}")).await["name"]
    );

    let req = sweep(&model, 600);
    let mut tasks = vec![];
    for i in 0..8 {
        let (c, s, req) = (
            c.clone(),
            if i % 2 == 0 {
                a.base.clone()
            } else {
                b.base.clone()
            },
            req.clone(),
        );
        tasks.push(tokio::spawn(async move {
            let r = c
                .post(format!("{s}/v1/jobs"))
                .json(&req)
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 202);
            r.json::<Value>().await.unwrap()["id"]
                .as_str()
                .unwrap()
                .to_string()
        }));
    }
    let mut ids = vec![];
    for t in tasks {
        ids.push(t.await.unwrap());
    }
    ids.dedup();
    assert_eq!(ids.len(), 1, "{ids:?}");
    let id = ids.remove(0);
    let done = wait_job(&c, &b, &id, 120).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempts"], 1);
    let (ja, jb) = (get(&c, &a, "/v1/jobs").await, get(&c, &b, "/v1/jobs").await);
    assert_eq!(ja["jobs"].as_array().unwrap().len(), 1);
    assert_eq!(ja["jobs"][0]["id"], jb["jobs"][0]["id"]);
    let (ra, rb) = (
        get(&c, &a, &format!("/v1/jobs/{id}/result")).await,
        get(&c, &b, &format!("/v1/jobs/{id}/result")).await,
    );
    assert_eq!(numbers(&ra), numbers(&rb));
    assert_eq!(db.scalar("SELECT COUNT(*) FROM results").await, 1);

    // Cancel through B while the worker computes A's submission.
    let long = post_job(&c, &a, &sweep(&model, 40 * 256)).await;
    let lid = long["id"].as_str().unwrap().to_string();
    let t = Instant::now();
    while chunk_holders(&c, &a, &lid).await.is_empty() {
        assert!(t.elapsed() < Duration::from_secs(60), "never ran");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let t = Instant::now();
    let r = c
        .delete(b.url(&format!("/v1/jobs/{lid}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.json::<Value>().await.unwrap()["status"], "cancelled");
    while !chunk_holders(&c, &a, &lid).await.is_empty() {
        assert!(t.elapsed() < Duration::from_secs(5), "chunks still running");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    println!(
        "cancel via another API: worker stopped in {:.2} s",
        t.elapsed().as_secs_f64()
    );
    assert_eq!(
        get(&c, &a, &format!("/v1/jobs/{lid}")).await["status"],
        "cancelled"
    );

    // Graceful drain: a resubmitted sweep is running; SIGTERM releases its chunks.
    post_job(&c, &b, &sweep(&model, 40 * 256)).await;
    while chunk_holders(&c, &a, &lid).await.is_empty() {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let t = Instant::now();
    assert!(worker.process.terminate().success());
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "drain took {:?}",
        t.elapsed()
    );
    let queued = db
        .scalar("SELECT COUNT(*) FROM job_chunks WHERE status = 'running'")
        .await;
    assert_eq!(queued, 0, "chunks released");
    assert!(
        get(&c, &a, "/v1/workers").await["workers"]
            .as_array()
            .unwrap()
            .is_empty()
    );
}

/// The scaling of a 100,000-direction sweep (max force and all 31 muscles'
/// bounds at three alphas: 18.7 million LPs) on 1 vs 3 worker processes (one
/// compute thread each; on 2 cores the ideal is 2x). Run once, by hand:
/// `cargo test --release --test integration scale:: -- --ignored --nocapture`.
#[tokio::test]
#[ignore]
async fn scaling_of_a_100k_direction_sweep_on_1_and_3_workers() {
    let mut times = vec![];
    for n in [1, 3] {
        let db = PgDb::create();
        let api = Server::start_pg(&db, &["--workers", "0"]);
        let workers: Vec<Worker> = (0..n).map(|_| Worker::single(&db, &[])).collect();
        let c = client();
        let model = post_model(&c, &api, model_bytes("cat-birdy.json")).await;
        let t = Instant::now();
        let job = post_job(
            &c,
            &api,
            &json!({"kind": "vectormap", "model": model,
            "directions": {"fibonacci": 100_000}, "alphas": [0.5, 0.75, 1.0]}),
        )
        .await;
        let done = wait_job(&c, &api, job["id"].as_str().unwrap(), 3600).await;
        assert_eq!(done["status"], "succeeded");
        let s = t.elapsed().as_secs_f64();
        // CPU seconds each worker got (utime + stime): on a shared machine the
        // wall time depends on what else runs; this shows who did the work.
        let cpu: Vec<String> = workers
            .iter()
            .map(|w| format!("{:.1}", cpu_seconds(w.pid)))
            .collect();
        println!(
            "100,000 directions on {n} worker process(es): {s:.1} s wall, CPU s per worker {cpu:?}"
        );
        times.push(s);
    }
    println!(
        "speed-up 3 vs 1: {:.2}x on {} cores",
        times[0] / times[1],
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
}
