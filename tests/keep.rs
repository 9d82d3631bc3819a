//! Keeping a database for years, on real servers and databases: backups taken
//! while jobs run and restored into fresh databases, deleting inputs, storage
//! quotas, and the result TTL with the space it frees.

use crate::common;

use std::path::Path;
use std::time::{Duration, Instant};

use common::*;
use serde_json::{Value, json};

/// A vectormap sweep of `model` over `dirs` directions (every muscle, the
/// default alphas: the paper's sweep at 10,000).
fn sweep(model: &str, dirs: usize) -> Value {
    json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": dirs}})
}

/// The ids of what `stored_inputs` posts.
struct Inputs {
    leg: String,
    cat: String,
    motion: String,
    task: String,
}

fn example(file: &str) -> Vec<u8> {
    std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples")
            .join(file),
    )
    .expect("example file")
}

/// The demo leg, cat-birdy, the demo kick and the demo task.
async fn stored_inputs(c: &reqwest::Client, s: &Server) -> Inputs {
    Inputs {
        leg: post_model(c, s, demo_model()).await,
        cat: post_model(c, s, model_bytes("cat-birdy.json")).await,
        motion: post_input(c, s, "/v1/motions", "text/plain", example("demo-kick.mot")).await,
        task: post_input(
            c,
            s,
            "/v1/tasks",
            "application/json",
            example("demo-task.json"),
        )
        .await,
    }
}

/// One job of each input kind on `inputs`, small.
fn finished_jobs(i: &Inputs) -> Vec<Value> {
    vec![
        sweep(&i.cat, 500),
        json!({"kind": "fiber_velocity", "model": i.leg, "motion": i.motion, "threshold": 5}),
        json!({"kind": "motion_feasibility", "model": i.leg, "motion": i.motion, "task": i.task,
               "frames": {"from": 0, "to": 0.5, "every": 1}}),
    ]
}

/// Submits every request and waits until each succeeded; returns their ids.
async fn run_all(c: &reqwest::Client, s: &Server, requests: &[Value]) -> Vec<String> {
    let mut ids = vec![];
    for r in requests {
        let id = submit(c, s, r).await;
        let v = wait_job(c, s, &id, 300).await;
        assert_eq!(v["status"], "succeeded", "{v}");
        ids.push(id);
    }
    ids
}

/// Every job's result on `a` and `b` is the same bytes, read with `query`:
/// none for a stored result; `?format=csv` (its numbers, without the
/// provenance's compute time) for one each server computed.
async fn same_results(c: &reqwest::Client, a: &Server, b: &Server, ids: &[String], query: &str) {
    for id in ids {
        let (sa, ra) = get_bytes(c, a.url(&format!("/v1/jobs/{id}/result{query}"))).await;
        let (sb, rb) = get_bytes(c, b.url(&format!("/v1/jobs/{id}/result{query}"))).await;
        assert_eq!((sa, sb), (200, 200), "{id}");
        assert!(ra == rb, "result of {id} differs on the restored database");
    }
}

/// SQLite: a backup taken while one job runs and another waits holds every
/// input and result; restored into a fresh path, a server on it serves each
/// result byte for byte, and runs the job that was running and the one queued.
#[tokio::test]
async fn sqlite_backup_while_a_job_runs_restores_every_result() {
    let s = Server::start(&["--workers", "1", "--threads", "1"]);
    let c = client();
    let inputs = stored_inputs(&c, &s).await;
    let done = run_all(&c, &s, &finished_jobs(&inputs)).await;
    let long = submit(&c, &s, &sweep(&inputs.cat, 40_000)).await;
    let queued = submit(&c, &s, &sweep(&inputs.cat, 3000)).await;
    poll_job(&c, &s, &long, 60, |v| v["status"] == "running")
        .await
        .expect("the long sweep runs");
    let backup = s.dir.path().join("backup.db");
    let backup_s = backup.to_string_lossy().into_owned();
    let t = Instant::now();
    let (ok, log) = musclefeas(&["backup", "--database", &s.database, "--to", &backup_s]);
    assert!(ok, "{log}");
    let took = t.elapsed();
    let during = get_json(&c, s.url(&format!("/v1/jobs/{long}"))).await;
    eprintln!(
        "backup of a running server: {:.3} s, the sweep {} afterwards: {log}",
        took.as_secs_f64(),
        during["status"]
    );
    // Never over an existing file.
    let (ok, log) = musclefeas(&["backup", "--database", &s.database, "--to", &backup_s]);
    assert!(!ok && log.contains("--to"), "{log}");

    let dir = std::sync::Arc::new(tempfile::tempdir().expect("tempdir"));
    let fresh = dir
        .path()
        .join("restored.db")
        .to_string_lossy()
        .into_owned();
    let (ok, log) = musclefeas(&["restore", "--from", &backup_s, "--database", &fresh]);
    assert!(ok, "{log}");
    let (ok, log) = musclefeas(&["restore", "--from", &backup_s, "--database", &fresh]);
    assert!(
        !ok && log.contains("--database"),
        "restored over a database: {log}"
    );
    let not_a_backup = dir.path().join("model.json");
    std::fs::write(&not_a_backup, demo_model()).unwrap();
    let other = dir.path().join("other.db").to_string_lossy().into_owned();
    let (ok, log) = musclefeas(&[
        "restore",
        "--from",
        &not_a_backup.to_string_lossy(),
        "--database",
        &other,
    ]);
    assert!(!ok && log.contains("not a musclefeas backup"), "{log}");
    assert!(!Path::new(&other).exists());

    // The same threads as `s`: a sweep's provenance (LPs solved, bounds found
    // without one) depends on how its directions are shared among threads.
    let r = Server::on_sqlite_file(dir.clone(), fresh, &["--workers", "1", "--threads", "1"]);
    same_results(&c, &s, &r, &done, "").await;
    for (kind, route) in [
        ("models", "/v1/models"),
        ("motions", "/v1/motions"),
        ("tasks", "/v1/tasks"),
    ] {
        let a = get_json(&c, s.url(route)).await;
        let b = get_json(&c, r.url(route)).await;
        assert_eq!(a[kind], b[kind], "{kind}");
    }
    for id in [&long, &queued] {
        let v = wait_job(&c, &r, id, 300).await;
        assert_eq!(v["status"], "succeeded", "{v}");
        let v = wait_job(&c, &s, id, 300).await;
        assert_eq!(v["status"], "succeeded", "{v}");
    }
    same_results(&c, &s, &r, &[long, queued], "?format=csv").await;
}

/// PostgreSQL: `musclefeas backup` runs pg_dump and `restore` pg_restore into
/// an empty database; a server on it serves every result byte for byte and
/// runs the job that was queued.
#[tokio::test]
async fn postgres_backup_restores_every_result() {
    let db = PgDb::create();
    let s = Server::start_pg(&db, &[]);
    let c = client();
    let inputs = stored_inputs(&c, &s).await;
    let done = run_all(&c, &s, &finished_jobs(&inputs)).await;
    let s = s.restart_with(&["--workers", "0"]);
    let queued = submit(&c, &s, &sweep(&inputs.cat, 2000)).await;
    let file = s.dir.path().join("backup.pgdump");
    let file_s = file.to_string_lossy().into_owned();
    let (ok, log) = musclefeas(&["backup", "--database", &db.url, "--to", &file_s]);
    assert!(ok, "{log}");
    let fresh = PgDb::create();
    let (ok, log) = musclefeas(&["restore", "--from", &file_s, "--database", &fresh.url]);
    assert!(ok, "{log}");
    let r = Server::start_pg(&fresh, &[]);
    same_results(&c, &s, &r, &done, "").await;
    let v = wait_job(&c, &r, &queued, 300).await;
    assert_eq!(v["status"], "succeeded", "{v}");
    let cli = cli_vectormap("cat-birdy.json", &["--fibonacci", "2000"]);
    let got = get_json(&c, r.url(&format!("/v1/jobs/{queued}/result"))).await;
    assert_eq!(got["max_force"], cli["max_force"]);
}

/// DELETE of a model, motion or task: 409 naming the jobs while a queued job
/// uses it, 204 after; gone from its routes; finished results that used it
/// stay readable; one user's delete leaves another user's copy alone.
#[tokio::test]
async fn deleting_inputs() {
    let s = Server::start(&[]);
    let c = client();
    let inputs = stored_inputs(&c, &s).await;
    let done = run_all(&c, &s, &finished_jobs(&inputs)).await;
    let before: Vec<_> = {
        let mut v = vec![];
        for id in &done {
            v.push(get_bytes(&c, s.url(&format!("/v1/jobs/{id}/result"))).await);
        }
        v
    };
    let s = s.restart_with(&["--workers", "0"]);
    let waiting = submit(
        &c,
        &s,
        &json!({"kind": "motion_feasibility", "model": inputs.leg, "motion": inputs.motion,
                "task": inputs.task, "frames": {"from": 0, "to": 0.25, "every": 1}}),
    )
    .await;
    for (route, id) in [
        ("models", &inputs.leg),
        ("motions", &inputs.motion),
        ("tasks", &inputs.task),
    ] {
        let r = c
            .delete(s.url(&format!("/v1/{route}/{id}")))
            .send()
            .await
            .unwrap();
        let p = problem(r, 409).await;
        let detail = p["detail"].as_str().unwrap();
        assert!(detail.contains(&waiting), "{detail}");
    }
    let r = c
        .delete(s.url(&format!("/v1/jobs/{waiting}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    for (route, id) in [
        ("models", &inputs.leg),
        ("motions", &inputs.motion),
        ("tasks", &inputs.task),
        ("models", &inputs.cat),
    ] {
        let url = s.url(&format!("/v1/{route}/{id}"));
        let r = c.delete(&url).send().await.unwrap();
        assert_eq!(r.status(), 204, "{route}/{id}");
        problem(c.get(&url).send().await.unwrap(), 404).await;
        problem(c.delete(&url).send().await.unwrap(), 404).await;
        let list = get_json(&c, s.url(&format!("/v1/{route}"))).await;
        assert!(!list.to_string().contains(id.as_str()), "{list}");
    }
    // Kept: results of finished jobs that used them, byte for byte.
    for (id, old) in done.iter().zip(&before) {
        assert_eq!(
            &get_bytes(&c, s.url(&format!("/v1/jobs/{id}/result"))).await,
            old
        );
    }
    // A new job on a deleted model is refused, naming the field.
    let p = problem(send_job(&c, &s, &sweep(&inputs.cat, 100)).await, 422).await;
    assert!(paths(&p).contains(&"/model".to_string()), "{p}");

    // Two users post the same model: one's delete leaves the other's.
    let alice = client_with_token(&create_token(&s, "alice", "submit"));
    let bob = client_with_token(&create_token(&s, "bob", "submit"));
    let reader = client_with_token(&create_token(&s, "rita", "read"));
    let a = post_model(&alice, &s, demo_model()).await;
    assert_eq!(post_model(&bob, &s, demo_model()).await, a);
    let url = s.url(&format!("/v1/models/{a}"));
    problem(reader.delete(&url).send().await.unwrap(), 404).await;
    assert_eq!(alice.delete(&url).send().await.unwrap().status(), 204);
    problem(alice.get(&url).send().await.unwrap(), 404).await;
    assert_eq!(bob.get(&url).send().await.unwrap().status(), 200);
    let job = submit(&bob, &s, &json!({"kind": "polytope", "model": a})).await;
    // Alice's job-free delete above did not touch Bob's; his own job holds it.
    let p = problem(bob.delete(&url).send().await.unwrap(), 409).await;
    assert!(p["detail"].as_str().unwrap().contains(&job), "{p}");
}

/// Quotas: /v1/me and /v1/usage count each user's inputs (their canonical
/// bytes) and results; an upload that would pass the quota and a submit at
/// or over it are refused with 413 problem+json.
#[tokio::test]
async fn storage_quotas() {
    let leg = musclefeas::model::LimbModel::from_json_bytes(&demo_model()).unwrap();
    let leg_bytes = serde_json::to_vec(&leg.to_canonical_json()).unwrap().len() as u64;
    let cat = load_model("cat-birdy.json");
    let cat_bytes = serde_json::to_vec(&cat.to_canonical_json()).unwrap().len() as u64;
    let quota = leg_bytes + cat_bytes + 1000;
    let s = Server::start(&["--max-user-bytes", &quota.to_string()]);
    let admin = client_with_token(&create_token(&s, "root", "admin"));
    let alice = client_with_token(&create_token(&s, "alice", "submit"));
    let me = get_json(&alice, s.url("/v1/me")).await;
    assert_eq!(me["storage"]["bytes"], 0, "{me}");
    assert_eq!(me["storage"]["max_bytes"], quota, "{me}");
    let leg_id = post_model(&alice, &s, demo_model()).await;
    let cat_id = post_model(&alice, &s, model_bytes("cat-birdy.json")).await;
    let me = get_json(&alice, s.url("/v1/me")).await;
    assert_eq!(
        me["storage"]["models"],
        json!({"count": 2, "bytes": leg_bytes + cat_bytes})
    );
    // Posting what she holds again adds nothing and is not refused.
    assert_eq!(send_model(&alice, &s, demo_model()).await.status(), 200);
    // A third model passes the quota.
    let r = send_model(&alice, &s, model_bytes("cat-nikey.json")).await;
    let p = problem(r, 413).await;
    assert!(p["detail"].as_str().unwrap().contains("quota"), "{p}");
    assert_eq!(p["type"], "/problems/storage-quota");
    // Results count once stored: a job takes her over, then submits are refused.
    let id = submit(&alice, &s, &sweep(&cat_id, 300)).await;
    assert_eq!(wait_job(&alice, &s, &id, 120).await["status"], "succeeded");
    let me = get_json(&alice, s.url("/v1/me")).await;
    let results = me["storage"]["results"]["bytes"].as_u64().unwrap();
    assert!(results > 1000, "{me}");
    assert_eq!(me["storage"]["results"]["count"], 1);
    assert_eq!(me["storage"]["bytes"], leg_bytes + cat_bytes + results);
    let p = problem(send_job(&alice, &s, &sweep(&cat_id, 301)).await, 413).await;
    assert_eq!(p["type"], "/problems/storage-quota");
    // Administrators see every user's; they are exempt.
    let usage = get_json(&admin, s.url("/v1/usage")).await;
    let users = usage["users"].as_array().unwrap();
    let a = users
        .iter()
        .find(|u| u["user"] == "alice")
        .expect("alice listed");
    assert_eq!(a["bytes"], me["storage"]["bytes"]);
    assert_eq!(a["results"], me["storage"]["results"]);
    problem(alice.get(s.url("/v1/usage")).send().await.unwrap(), 403).await;
    assert_eq!(
        get_json(&admin, s.url("/v1/me")).await["storage"]["max_bytes"],
        Value::Null
    );
    post_model(&admin, &s, model_bytes("cat-nikey.json")).await;
    // Deleting frees her quota.
    let r = alice
        .delete(s.url(&format!("/v1/models/{leg_id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let me = get_json(&alice, s.url("/v1/me")).await;
    assert_eq!(me["storage"]["models"]["bytes"], cat_bytes);
}

/// Size of the SQLite file (its main file; the WAL is checkpointed into it).
fn file_size(path: &str) -> u64 {
    std::fs::metadata(path).map_or(0, |m| m.len())
}

/// The result TTL: a result older than it is deleted, its job `expired` (the
/// result route says so), the file shrinks by the result's size, and a
/// submit of the same request recomputes the same result.
#[tokio::test]
async fn results_expire_after_the_ttl_and_are_recomputed() {
    let s = Server::start(&["--result-ttl", "3s"]);
    let c = client();
    let cat = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let id = submit(&c, &s, &sweep(&cat, 10_000)).await;
    assert_eq!(wait_job(&c, &s, &id, 120).await["status"], "succeeded");
    let csv = s.url(&format!("/v1/jobs/{id}/result?format=csv"));
    let (status, first) = get_bytes(&c, csv.clone()).await;
    assert_eq!(status, 200);
    let computed = get_json(&c, s.url(&format!("/v1/jobs/{id}/result?muscles=adf"))).await;
    let stored = get_json(&c, s.url("/v1/me")).await["storage"]["results"]["bytes"]
        .as_u64()
        .unwrap();
    tokio::time::sleep(Duration::from_millis(700)).await; // a checkpoint
    let full = file_size(&s.database);
    let v = poll_job(&c, &s, &id, 20, |v| v["status"] == "expired")
        .await
        .expect("expired within the TTL and a sweep");
    assert!(v["error"].as_str().unwrap().contains("result-ttl"), "{v}");
    let p = problem(
        c.get(s.url(&format!("/v1/jobs/{id}/result")))
            .send()
            .await
            .unwrap(),
        409,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("expired"), "{p}");
    assert_eq!(
        get_json(&c, s.url("/v1/me")).await["storage"]["results"]["bytes"],
        0
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    while file_size(&s.database) + stored * 9 / 10 > full && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let after = file_size(&s.database);
    eprintln!("file {full} -> {after} bytes after expiring a {stored}-byte result");
    assert!(
        after + stored * 9 / 10 <= full,
        "{full} -> {after} ({stored})"
    );
    // Submitted again: recomputed, the same bytes.
    let again = post_job(&c, &s, &sweep(&cat, 10_000)).await;
    assert_eq!(again["id"], id.as_str());
    assert_eq!(again["status"], "queued");
    assert_eq!(wait_job(&c, &s, &id, 120).await["status"], "succeeded");
    let (status, second) = get_bytes(&c, csv).await;
    assert_eq!(status, 200);
    assert!(first == second, "recomputed result differs");
    // A new computation, not a copy of the first kept by the server.
    let again = get_json(&c, s.url(&format!("/v1/jobs/{id}/result?muscles=adf"))).await;
    assert_ne!(
        computed["provenance"]["timings"], again["provenance"]["timings"],
        "the expired result was served again"
    );
}

/// Backup and restore times of a database holding the paper's sweep
/// (cat-birdy, 10,000 directions, every muscle, six alphas), then also a
/// 100,000-direction sweep, on SQLite and on PostgreSQL (docs/operations.md
/// "Backups"). A measurement: `cargo test --release --test integration
/// keep::backup_and_restore_times -- --ignored --nocapture --test-threads 1`.
async fn backup_and_restore_times(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let cat = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    for dirs in [10_000, 100_000] {
        run_all(&c, &s, &[sweep(&cat, dirs)]).await;
        tokio::time::sleep(Duration::from_secs(1)).await; // checkpointed
        let (mut backups, mut restores) = (vec![], vec![]);
        let mut sizes = (0, 0);
        for k in 0..3 {
            let to = s.dir.path().join(format!("b{dirs}-{k}.backup"));
            let to = to.to_string_lossy().into_owned();
            let t = Instant::now();
            let (ok, log) = musclefeas(&["backup", "--database", &s.database, "--to", &to]);
            assert!(ok, "{log}");
            backups.push(t.elapsed().as_secs_f64());
            let fresh = (backend == Backend::Postgres).then(PgDb::create);
            let back = match &fresh {
                Some(db) => db.url.clone(),
                None => format!("{to}.restored"),
            };
            let t = Instant::now();
            let (ok, log) = musclefeas(&["restore", "--from", &to, "--database", &back]);
            assert!(ok, "{log}");
            restores.push(t.elapsed().as_secs_f64());
            sizes = (
                match &s.pg {
                    Some(db) => {
                        db.scalar("SELECT pg_database_size(current_database())")
                            .await as u64
                    }
                    None => file_size(&s.database),
                },
                file_size(&to),
            );
        }
        eprintln!(
            "{backend:?}: database {} bytes, backup {} bytes after the {dirs}-direction sweep: \
             backup {backups:?} s (median {:.3}), restore {restores:?} s (median {:.3})",
            sizes.0,
            sizes.1,
            median(backups.clone()),
            median(restores.clone())
        );
    }
}

mod backup_and_restore_times {
    #[tokio::test]
    #[ignore = "a measurement; run by hand"]
    async fn sqlite() {
        super::backup_and_restore_times(crate::common::Backend::Sqlite).await
    }
    #[tokio::test]
    #[ignore = "a measurement; run by hand"]
    async fn postgres() {
        super::backup_and_restore_times(crate::common::Backend::Postgres).await
    }
}

/// The demo leg under `n` names of one length: distinct documents of one
/// stored size.
fn equal_models(n: usize) -> (Vec<Vec<u8>>, u64) {
    let docs: Vec<Vec<u8>> = (0..n)
        .map(|k| {
            let mut v: Value = serde_json::from_slice(&demo_model()).unwrap();
            v["name"] = json!(format!("quota-{k:03}"));
            serde_json::to_vec(&v).unwrap()
        })
        .collect();
    let stored = |d: &[u8]| {
        let m = musclefeas::model::LimbModel::from_json_bytes(d).unwrap();
        serde_json::to_vec(&m.to_canonical_json()).unwrap().len() as u64
    };
    let size = stored(&docs[0]);
    assert!(docs.iter().all(|d| stored(d) == size));
    (docs, size)
}

/// Posts every model of `docs` at once, spread over `servers`, as `c`; the
/// statuses.
async fn upload_at_once(c: &reqwest::Client, servers: &[&Server], docs: Vec<Vec<u8>>) -> Vec<u16> {
    let mut sends = tokio::task::JoinSet::new();
    for (k, doc) in docs.into_iter().enumerate() {
        let url = servers[k % servers.len()].url("/v1/models");
        let c = c.clone();
        sends.spawn(async move {
            let r = c
                .post(url)
                .header("content-type", "application/json")
                .body(doc);
            r.send().await.expect("post model").status().as_u16()
        });
    }
    sends.join_all().await
}

/// The storage quota holds under concurrent uploads, in one SQLite process and
/// over two API processes on one PostgreSQL database: 24 distinct models of
/// one size posted at once by a user whose quota fits 3 admit exactly 3 (201;
/// the others 413), and she then holds exactly those 3 (the check and the
/// insert of one upload are not interleaved with another's in any process).
#[tokio::test]
async fn the_storage_quota_holds_under_concurrent_uploads() {
    let (docs, size) = equal_models(24);
    let quota = (3 * size + size / 2).to_string();
    let check = |statuses: &[u16]| {
        assert_eq!(
            statuses.iter().filter(|&&s| s == 201).count(),
            3,
            "{statuses:?}"
        );
        assert!(
            statuses.iter().all(|&s| s == 201 || s == 413),
            "{statuses:?}"
        );
    };
    let s = Server::start(&["--workers", "0", "--max-user-bytes", &quota]);
    let ann = client_with_token(&create_token(&s, "ann", "submit"));
    check(&upload_at_once(&ann, &[&s], docs.clone()).await);
    let me = get_json(&ann, s.url("/v1/me")).await;
    assert_eq!(
        me["storage"]["models"],
        json!({"count": 3, "bytes": 3 * size}),
        "{me}"
    );

    let db = PgDb::create();
    let opts = ["--workers", "0", "--max-user-bytes", &quota];
    let (a, b) = (Server::start_pg(&db, &opts), Server::start_pg(&db, &opts));
    let bob = client_with_token(&create_token(&a, "bob", "submit"));
    check(&upload_at_once(&bob, &[&a, &b], docs).await);
    let me = get_json(&bob, b.url("/v1/me")).await;
    assert_eq!(
        me["storage"]["models"],
        json!({"count": 3, "bytes": 3 * size}),
        "{me}"
    );
}
