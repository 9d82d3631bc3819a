//! Monte Carlo jobs over workers on PostgreSQL: fibre-velocity and force Monte
//! Carlo jobs split into chunks of iterations that three worker processes
//! claim, and activation-sampler jobs into chunks of chains; one worker is
//! killed -9 while it computes a chunk. The job still succeeds (the chunk runs
//! again elsewhere after the 3 s lease) and its result equals the one-process
//! result (the CLI, or the job run whole in the test's process) bit for bit
//! (JSON numbers print the shortest text that round-trips, so equal text is
//! equal bits). The 1-vs-3-worker scaling figure is `--ignored`.

use crate::common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::{Value, json};

fn examples(file: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("examples")
        .join(file)
}

/// The result without its provenance (job id, timings, threads differ).
/// The CLI's `musclefeas velocity` result on the demo leg and kick (one process).
fn cli_velocity(iterations: u64, seed: u64) -> Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .args(["velocity", "--iterations", &iterations.to_string()])
        .args(["--seed", &seed.to_string(), "--spread", "0.25"])
        .arg("--model")
        .arg(examples("demo-leg.json"))
        .arg("--motion")
        .arg(examples("demo-kick.mot"))
        .output()
        .expect("run musclefeas velocity");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("CLI JSON")
}

/// The job on the demo leg run whole in this process, rendered as the API and
/// the CLI render it (`jobs::run` and the kind's `write_json`, no chunks, no store).
async fn unsplit(request: &impl Fn(&str, &str) -> Value) -> Value {
    use musclefeas::control::Control;
    use musclefeas::jobs::inputs::MemoryInputs;
    use musclefeas::jobs::kinds;
    use musclefeas::jobs::spec::prepare;
    use musclefeas::model::{LimbModel, content_id};
    use musclefeas::result::narrowing::Narrowing;
    let bytes = std::fs::read(examples("demo-leg.json")).unwrap();
    let canonical = LimbModel::from_json_bytes(&bytes)
        .unwrap()
        .to_canonical_json();
    let id = content_id("m_", &canonical);
    let mut inputs = MemoryInputs::default();
    inputs
        .0
        .insert(id.clone(), serde_json::to_vec(&canonical).unwrap());
    let p = prepare(&request(&id, ""), &inputs).await.unwrap();
    let doc = musclefeas::jobs::run::run(&p.spec, &p.id, &p.params, &Control::new()).unwrap();
    let stored = musclefeas::result::codec::StoredResult::open(doc.encode()).unwrap();
    let mut json = vec![];
    kinds::find(p.kind)
        .unwrap()
        .write_json(&stored, &Narrowing::default(), &mut json)
        .unwrap();
    serde_json::from_slice(&json).unwrap()
}

/// Posts the demo kick (.mot text) and returns the motion's JSON.
async fn post_demo_kick(c: &reqwest::Client, api: &Server) -> Value {
    c.post(api.url("/v1/motions"))
        .header("content-type", "text/plain")
        .body(std::fs::read(examples("demo-kick.mot")).unwrap())
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap()
}

/// Posts `job` to an API process with three one-thread workers splitting Monte
/// Carlo jobs every `chunk` iterations, kills one while all three compute, and
/// returns the result and the job's final JSON.
async fn split_with_a_kill(request: impl Fn(&str, &str) -> Value, chunk: u64) -> (Value, Value) {
    let db = PgDb::create();
    let api = Server::start_pg(&db, &["--workers", "0"]);
    let chunk = chunk.to_string();
    let opts = [
        "--chunk-iterations",
        &chunk,
        "--lease-s",
        "3",
        // Idle workers look for work every 50 ms, so all three join a job of a
        // few seconds (at the default 1 s the first could finish it alone).
        "--poll-s",
        "0.05",
    ];
    let mut workers: Vec<Worker> = (0..3).map(|_| Worker::single(&db, &opts)).collect();
    let c = client();
    let model = post_model(&c, &api, std::fs::read(examples("demo-leg.json")).unwrap()).await;
    let motion = post_demo_kick(&c, &api).await;
    let job = post_job(&c, &api, &request(&model, motion["id"].as_str().unwrap())).await;
    let id = job["id"].as_str().unwrap().to_string();
    let t = Instant::now();
    let victim = loop {
        let h = chunk_holders(&c, &api, &id).await;
        if h.len() == 3 {
            break h[0];
        }
        let v = get_json(&c, api.url(&format!("/v1/jobs/{id}"))).await;
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "chunks never ran on 3 workers: {v}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let w = workers
        .iter_mut()
        .find(|w| u64::from(w.pid) == victim.0)
        .unwrap();
    w.process.kill();
    println!(
        "killed worker {} holding chunk {} after {:.1} s",
        victim.0,
        victim.1,
        t.elapsed().as_secs_f64()
    );
    let done = wait_job(&c, &api, &id, 300).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(
        done["attempts"], 2,
        "the killed worker's chunk ran again: {done}"
    );
    assert_eq!(
        done["progress"]["done"], done["progress"]["total"],
        "{done}"
    );
    assert!(
        db.scalar("SELECT MAX(n_chunks) FROM jobs").await >= 4,
        "the job was split"
    );
    println!("split job done in {:.1} s", t.elapsed().as_secs_f64());
    (
        get_json(&c, api.url(&format!("/v1/jobs/{id}/result"))).await,
        done,
    )
}

#[tokio::test]
async fn a_fibre_velocity_monte_carlo_over_three_workers_with_one_killed_matches_the_cli() {
    // 4 chunks of 2.4 M iterations (0.8-1 s each on a quiet 2-core machine:
    // with 8 the whole job took 1.4 s and three holders were not always seen
    // at once), so a chunk outlasts several heartbeats and `/v1/workers` shows
    // all three holders at once.
    const ITERATIONS: u64 = 9_600_000;
    let (split, _) = split_with_a_kill(
        |model, motion| {
            json!({"kind": "fiber_velocity", "model": model, "motion": motion, "threshold": 5.0,
                   "monte_carlo": {"iterations": ITERATIONS, "moment_arm_spread": 0.25, "seed": 11}})
        },
        ITERATIONS / 4,
    )
    .await;
    let cli = cli_velocity(ITERATIONS, 11);
    assert_eq!(
        cli["monte_carlo"]["flexor"]["mean"]
            .as_array()
            .unwrap()
            .len(),
        50,
        "{}",
        cli["monte_carlo_info"]
    );
    assert_eq!(without_provenance(split), without_provenance(cli));
}

#[tokio::test]
async fn a_force_monte_carlo_over_three_workers_with_one_killed_matches_one_process() {
    // 12 chunks of 150 iterations x 2,000 directions (300k LPs, about a second
    // each): a chunk must outlast several heartbeats (every 0.3 s at a 3 s
    // lease) for `/v1/workers` to show all three holders at once.
    let request = |model: &str, _: &str| {
        json!({"kind": "force_monte_carlo", "model": model, "directions": {"fibonacci": 2000},
               "iterations": 1800, "moment_arm_spread": 0.25, "max_force_spread": 0.1, "seed": 5})
    };
    let (split, done) = split_with_a_kill(request, 150).await;
    assert_eq!(done["progress"]["total"], 1801 * 2000);
    let whole = unsplit(&request).await;
    assert_eq!(whole["mean"].as_array().unwrap().len(), 2000);
    assert_eq!(without_provenance(split), without_provenance(whole));
}

/// The scaling of a force Monte Carlo (cat-birdy, 2,000 directions x 600
/// iterations: 1.2 M LPs) and a fibre-velocity Monte Carlo (demo leg, 10 M
/// iterations) on 1 vs 3 worker processes of one compute thread each (on 2
/// cores the ideal is 2x). Run by hand:
/// `cargo test --release --test integration mc_workers:: -- --ignored --nocapture`.
#[tokio::test]
#[ignore]
async fn scaling_of_monte_carlo_jobs_on_1_and_3_workers() {
    for kind in ["force_monte_carlo", "fiber_velocity"] {
        let mut times = vec![];
        for n in [1, 3] {
            let db = PgDb::create();
            let api = Server::start_pg(&db, &["--workers", "0"]);
            let opts = ["--chunk-iterations", "25"];
            let workers: Vec<Worker> = (0..n).map(|_| Worker::single(&db, &opts)).collect();
            let c = client();
            let request = if kind == "force_monte_carlo" {
                let model = post_model(&c, &api, model_bytes("cat-birdy.json")).await;
                json!({"kind": kind, "model": model, "directions": {"fibonacci": 2000},
                       "iterations": 600, "moment_arm_spread": 0.25, "seed": 1})
            } else {
                let model =
                    post_model(&c, &api, std::fs::read(examples("demo-leg.json")).unwrap()).await;
                let motion = post_demo_kick(&c, &api).await;
                json!({"kind": kind, "model": model, "motion": motion["id"],
                       "monte_carlo": {"iterations": 10_000_000, "seed": 1}})
            };
            let t = Instant::now();
            let job = post_job(&c, &api, &request).await;
            let done = wait_job(&c, &api, job["id"].as_str().unwrap(), 3600).await;
            assert_eq!(done["status"], "succeeded", "{done}");
            let s = t.elapsed().as_secs_f64();
            let cpu: Vec<String> = workers
                .iter()
                .map(|w| format!("{:.1}", cpu_seconds(w.pid)))
                .collect();
            println!("{kind} on {n} worker process(es): {s:.1} s wall, CPU s per worker {cpu:?}");
            times.push(s);
        }
        println!("{kind}: speed-up 3 vs 1: {:.2}x", times[0] / times[1]);
    }
}

#[tokio::test]
async fn activation_sample_chains_over_three_workers_with_one_killed_match_one_process() {
    let request = |model: &str, _: &str| {
        json!({"kind": "activation_samples", "model": model,
               "tasks": [{"direction": [1.0, 0.0, 0.0], "alpha": 0.5},
                         {"direction": [0.0, 0.6, 0.8], "alpha": 0.3}],
               "samples": 12000, "chains": 4, "thinning": 8000, "burn_in": 10000, "seed": 9})
    };
    // About 3 s of walking on one core (the coordinate walk does some 60 M
    // steps/s here), so all three workers hold chunks before the kill.
    let (split, done) = split_with_a_kill(request, 1000).await;
    assert_eq!(done["progress"]["total"], 2 * (4 * 10_000 + 12000 * 8000));
    let whole = unsplit(&request).await;
    for t in 0..2 {
        assert_eq!(whole["tasks"][t]["status"], "ok", "{}", whole["tasks"][t]);
    }
    assert_eq!(without_provenance(split), without_provenance(whole));
}

/// With the default chunk sizes a job is split only when another worker
/// process could take chunks: on SQLite (one process) and on PostgreSQL with a
/// lone worker process a 2,000-iteration force Monte Carlo (two chunks of the
/// default 1,000) runs whole; once a second worker process heartbeats, the same
/// kind of job is split, and once that worker has been dead for a lease the
/// next job runs whole again. Every result equals the job run whole in the
/// test's process, bit for bit.
#[tokio::test]
async fn jobs_are_split_by_default_only_when_another_worker_process_is_live() {
    let request = |seed: u64| {
        move |model: &str, _: &str| {
            json!({"kind": "force_monte_carlo", "model": model, "directions": {"fibonacci": 200},
                   "iterations": 2000, "moment_arm_spread": 0.25, "seed": seed})
        }
    };
    let c = client();
    let demo = || std::fs::read(examples("demo-leg.json")).unwrap();
    let run = |s: &Server, model: &str, seed: u64| {
        let (c, job) = (c.clone(), request(seed)(model, ""));
        let base = s.url("");
        async move {
            let api = |p: &str| format!("{base}{p}");
            let job = c.post(api("/v1/jobs")).json(&job).send().await.unwrap();
            let id = job.json::<Value>().await.unwrap()["id"]
                .as_str()
                .unwrap()
                .to_string();
            for _ in 0..600 {
                let v = get_json(&c, api(&format!("/v1/jobs/{id}?wait=30"))).await;
                if v["status"] != "queued" && v["status"] != "running" {
                    assert_eq!(v["status"], "succeeded", "{v}");
                    return get_json(&c, api(&format!("/v1/jobs/{id}/result"))).await;
                }
            }
            panic!("job {id} did not end");
        }
    };

    let sqlite = Server::start(&[]);
    let model = post_model(&c, &sqlite, demo()).await;
    let alone = run(&sqlite, &model, 5).await;
    let log = sqlite.log.lock().unwrap().clone();
    assert!(
        log.contains("job computed") && !log.contains("split into chunks"),
        "{log}"
    );
    assert_eq!(
        without_provenance(alone.clone()),
        without_provenance(unsplit(&request(5)).await)
    );

    let db = PgDb::create();
    let api = Server::start_pg(&db, &["--workers", "0"]);
    // A 1 s lease: a worker silent for longer is not counted as live.
    let lease = ["--lease-s", "1"];
    let first = Worker::single(&db, &lease);
    let model = post_model(&c, &api, demo()).await;
    let on_pg = run(&api, &model, 5).await;
    assert_eq!(
        db.scalar("SELECT MAX(n_chunks) FROM jobs").await,
        0,
        "{}",
        first.log.lock().unwrap()
    );
    assert_eq!(without_provenance(on_pg), without_provenance(alone));

    let mut second = Worker::single(&db, &lease);
    let t = Instant::now();
    loop {
        let w = get_json(&c, api.url("/v1/workers")).await;
        let live = w["workers"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|w| w["alive"] == true)
            .count();
        if live == 2 {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "the second worker never heartbeated: {w}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let split = run(&api, &model, 6).await;
    assert_eq!(
        db.scalar("SELECT MAX(n_chunks) FROM jobs").await,
        2,
        "the job was split in two"
    );
    assert_eq!(
        without_provenance(split),
        without_provenance(unsplit(&request(6)).await)
    );

    // Killed -9, the second worker leaves its row; after a lease it no longer counts.
    second.process.kill();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    run(&api, &model, 8).await;
    let latest = "SELECT n_chunks FROM jobs ORDER BY seq DESC LIMIT 1";
    assert_eq!(
        db.scalar(latest).await,
        0,
        "a job after the second worker died was split"
    );
}

/// A job split while two default worker processes were live, both stopped
/// (SIGTERM) after some of its chunks finished, is resumed by a lone worker
/// process still split: the finished chunks are kept (only the others run) and
/// the result equals the job run whole.
#[tokio::test]
async fn a_split_job_resumed_by_a_lone_worker_keeps_its_finished_chunks() {
    // 12 chunks of the default 1,000 iterations x 200 directions (200k LPs,
    // about 0.3 s on one thread).
    const CHUNKS: u64 = 12;
    let request = |model: &str, _: &str| {
        json!({"kind": "force_monte_carlo", "model": model, "directions": {"fibonacci": 200},
               "iterations": CHUNKS * 1000, "moment_arm_spread": 0.25, "seed": 7})
    };
    let db = PgDb::create();
    let api = Server::start_pg(&db, &["--workers", "0"]);
    let mut workers: Vec<Worker> = (0..2)
        .map(|_| Worker::single(&db, &["--poll-s", "0.05"]))
        .collect();
    let c = client();
    let t = Instant::now();
    while get_json(&c, api.url("/v1/workers")).await["workers"]
        .as_array()
        .unwrap()
        .len()
        < 2
    {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "the workers never heartbeated"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let model = post_model(&c, &api, std::fs::read(examples("demo-leg.json")).unwrap()).await;
    let id = submit(&c, &api, &request(&model, "")).await;
    // Chunks finished (progress also counts the running chunks' partial work).
    let finished = || db.scalar("SELECT COUNT(*) FROM job_chunks WHERE status = 'done'");
    while finished().await < 2 {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "two chunks never finished"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    // Both drain at once, so neither takes a chunk the other released.
    for w in &workers {
        w.process.sigterm();
    }
    for w in &mut workers {
        assert!(w.process.wait().success());
    }
    let finished = finished().await;
    assert!(
        (2..CHUNKS as i64).contains(&finished),
        "{finished} chunks finished"
    );

    let lone = Worker::single(&db, &[]);
    let v = wait_job(&c, &api, &id, 120).await;
    assert_eq!(v["status"], "succeeded", "{v}");
    let log = lone.log.lock().unwrap().clone();
    assert!(log.contains("job split into chunks"), "{log}");
    let started = log.matches("chunk started").count() as i64;
    assert!(
        started <= CHUNKS as i64 - finished,
        "finished chunks were recomputed: {started} started, {finished} were done"
    );
    let r = get_json(&c, api.url(&format!("/v1/jobs/{id}/result"))).await;
    assert_eq!(
        without_provenance(r),
        without_provenance(unsplit(&request).await)
    );
}
