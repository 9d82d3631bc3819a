//! What happens to work when processes misbehave, on real processes and
//! databases: a PostgreSQL worker paused by SIGSTOP inside a transaction, a
//! SQLite server stopped with SIGTERM mid-sweep, a cancelled split job, workers
//! killed -9 again and again. Each time the job must finish (or stop) with the
//! numbers of an undisturbed run, and the stored state must say what happened.

use crate::common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::json;
use sqlx::Connection;

/// The process (among `pids`) owning the local TCP port `port`: the socket
/// inode from /proc/net/tcp{,6}, then the process whose fds include it.
fn owner_of_port(port: u16, pids: &[u32]) -> Option<u32> {
    let mut inodes = vec![];
    for table in ["/proc/net/tcp", "/proc/net/tcp6"] {
        let text = std::fs::read_to_string(table).unwrap_or_default();
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            let local_port = f
                .get(1)
                .and_then(|a| a.rsplit(':').next())
                .and_then(|p| u16::from_str_radix(p, 16).ok());
            if local_port == Some(port)
                && let Some(inode) = f.get(9)
            {
                inodes.push(format!("socket:[{inode}]"));
            }
        }
    }
    pids.iter().copied().find(|pid| {
        std::fs::read_dir(format!("/proc/{pid}/fd"))
            .into_iter()
            .flatten()
            .flatten()
            .any(|fd| {
                std::fs::read_link(fd.path())
                    .is_ok_and(|l| inodes.iter().any(|i| l.to_string_lossy() == *i))
            })
    })
}

/// Sessions of the database that are idle inside a transaction: (client port, query).
async fn idle_in_transaction(c: &mut sqlx::PgConnection) -> Vec<(u16, String)> {
    sqlx::query_as::<_, (i32, Option<String>)>(
        "SELECT client_port, query FROM pg_stat_activity WHERE datname = current_database() \
         AND state = 'idle in transaction' AND pid <> pg_backend_pid() AND client_port IS NOT NULL",
    )
    .fetch_all(c)
    .await
    .expect("pg_stat_activity")
    .into_iter()
    .map(|(p, q)| (p as u16, q.unwrap_or_default()))
    .collect()
}

/// Two workers (lease 4 s) share a sweep of 120 chunks; one is stopped with
/// SIGSTOP at a moment when one of its connections is idle inside a transaction
/// (holding row locks: a claim, a chunk's finish). The server ends that session
/// (idle_in_transaction_session_timeout), the other worker takes the stopped
/// worker's chunk over after its lease, and the job finishes within lease + 30 s
/// of the stop, with the numbers of an undisturbed run. The stopped process is
/// never resumed until the end.
#[tokio::test]
async fn a_worker_paused_inside_a_transaction_delays_its_job_by_at_most_a_lease() {
    const DIRS: usize = 120 * 256;
    const LEASE_S: u64 = 4;
    let db = PgDb::create();
    let api = Server::start_pg(&db, &["--workers", "0"]);
    let lease = LEASE_S.to_string();
    let opts = [
        // 256 directions of `sweep` (one muscle, one alpha: 3 LPs each).
        "--chunk-lps",
        "768",
        "--lease-s",
        &lease,
    ];
    let workers = [Worker::single(&db, &opts), Worker::single(&db, &opts)];
    let pids: Vec<u32> = workers.iter().map(|w| w.pid).collect();
    let c = client();
    let model = post_model(&c, &api, model_bytes("cat-birdy.json")).await;
    let job = post_job(&c, &api, &sweep(&model, DIRS, "fast")).await;
    let id = job["id"].as_str().unwrap().to_string();

    // Stop a worker at random moments until one is caught inside a transaction.
    let mut pg = sqlx::PgConnection::connect(&db.url).await.unwrap();
    let mut caught = None;
    for attempt in 0..2000 {
        let pid = pids[attempt % 2];
        signal(pid, "-STOP");
        tokio::time::sleep(Duration::from_millis(20)).await;
        let held = idle_in_transaction(&mut pg).await;
        if let Some((port, query)) = held
            .iter()
            .find(|(port, _)| owner_of_port(*port, &pids) == Some(pid))
        {
            caught = Some((pid, *port, query.clone(), Instant::now()));
            break;
        }
        signal(pid, "-CONT");
        let v = get_json(&c, api.url(&format!("/v1/jobs/{id}"))).await;
        assert!(
            v["status"] == "running" || v["status"] == "queued",
            "the job ended before a worker was caught in a transaction: {v}"
        );
        tokio::time::sleep(Duration::from_millis(3 + (attempt as u64 * 7) % 23)).await;
    }
    let (pid, port, query, stopped) = caught.expect("no worker caught inside a transaction");
    println!(
        "stopped worker {pid} with its connection (port {port}) idle in transaction after: {query}"
    );

    let deadline = LEASE_S + 30;
    let done = poll_job(&c, &api, &id, deadline, |v| {
        v["status"] != "running" && v["status"] != "queued"
    })
    .await
    .unwrap_or_else(|| panic!("job {id} not finished {deadline} s after its worker was paused"));
    println!(
        "job finished {:.1} s after the stop",
        stopped.elapsed().as_secs_f64()
    );
    assert_eq!(done["status"], "succeeded", "{done}");
    assert!(done["attempts"].as_u64().unwrap() >= 1, "{done}");
    // The server ends the stopped worker's transaction (after 5 s idle).
    let t = Instant::now();
    while idle_in_transaction(&mut pg)
        .await
        .iter()
        .any(|(p, _)| *p == port)
    {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "the paused session still holds its transaction"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let r = get_json(&c, api.url(&format!("/v1/jobs/{id}/result"))).await;
    assert_eq!(numbers(&r), numbers(&undisturbed(DIRS, "fast")));
    signal(pid, "-CONT");
    drop(workers);
}

/// Directions of the split sweep that SIGTERM interrupts: 12 chunks.
const STOPPED_DIRS: usize = 12 * 256;
/// One worker of one compute thread.
const ONE_WORKER: [&str; 4] = ["--workers", "1", "--threads", "1"];

/// A SQLite server of `ONE_WORKER` splitting the reference-solver `sweep` of
/// `STOPPED_DIRS` directions into chunks of 256 (one muscle, one alpha: 3 LPs each),
/// stopped by SIGTERM once two chunks are done (one chunk runs at a time, so
/// progress counts at most one partial chunk); the server, a client, the job id.
async fn split_sweep_stopped_after_two_chunks() -> (Server, reqwest::Client, String) {
    let mut opts = ONE_WORKER.to_vec();
    opts.extend(["--chunk-lps", "768"]);
    let mut s = Server::start(&opts);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let id = submit(&c, &s, &sweep(&model, STOPPED_DIRS, "reference")).await;
    poll_job(&c, &s, &id, 120, |v| {
        v["progress"]["done"].as_u64().unwrap() >= 512
    })
    .await
    .expect("two chunks done");
    assert!(s.terminate().success());
    (s, c, id)
}

/// SIGTERM to a SQLite server in the middle of a split sweep: the job row says
/// `queued` (nobody runs it), no chunk stays `running`, finished chunks are
/// kept; the next start resumes it, computes only the unfinished chunks, and
/// counts the interruption in `attempts`.
#[tokio::test]
async fn sigterm_on_sqlite_requeues_a_split_job_and_keeps_its_finished_chunks() {
    let (s, c, id) = split_sweep_stopped_after_two_chunks().await;

    let mut db = sqlx::SqliteConnection::connect(&format!("sqlite://{}", s.database))
        .await
        .unwrap();
    let (status, worker, done): (String, Option<String>, i64) =
        sqlx::query_as("SELECT status, worker_id, done FROM jobs WHERE id = $1")
            .bind(&id)
            .fetch_one(&mut db)
            .await
            .unwrap();
    assert_eq!((status.as_str(), worker), ("queued", None));
    let chunks: Vec<(String, Option<String>, i64)> = sqlx::query_as(
        "SELECT status, worker_id, done FROM job_chunks WHERE job_id = $1 ORDER BY idx",
    )
    .bind(&id)
    .fetch_all(&mut db)
    .await
    .unwrap();
    assert!(
        chunks
            .iter()
            .all(|(st, w, _)| st != "running" && w.is_none()),
        "{chunks:?}"
    );
    let finished = chunks.iter().filter(|(st, _, _)| st == "done").count();
    assert!(finished >= 2, "{chunks:?}");
    assert_eq!(done, chunks.iter().map(|c| c.2).sum::<i64>());
    db.close().await.unwrap();

    let s = s.restart();
    let v = wait_job(&c, &s, &id, 120).await;
    assert_eq!(v["status"], "succeeded", "{v}");
    assert_eq!(v["attempts"], 2, "one interruption: {v}");
    // The chunks finished before the restart are read back from the database.
    let merged = wait_log(&s.log, 30, |l| l.contains("parts_read=")).await;
    let read = parts_read(&merged.expect("a merge logged"));
    assert!(
        read >= finished,
        "{read} parts read, {finished} finished before the restart"
    );
    let started = s.log.lock().unwrap().matches("chunk started").count();
    assert!(
        started <= 12 - finished + 1,
        "finished chunks were recomputed: {started} started after the restart, {finished} were done"
    );
    let r = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    let want = numbers(&undisturbed(STOPPED_DIRS, "reference"));
    assert_eq!(numbers(&r), want);

    // The chunks' partial results are freed once the result is stored; some
    // left behind (a stop between the two) are freed at the next start.
    let mut s = s;
    assert!(s.terminate().success());
    let mut db = sqlx::SqliteConnection::connect(&format!("sqlite://{}", s.database))
        .await
        .unwrap();
    let kept = "SELECT COUNT(*) FROM job_chunks WHERE result IS NOT NULL";
    let n: i64 = sqlx::query_scalar(kept).fetch_one(&mut db).await.unwrap();
    assert_eq!(n, 0, "partial results kept after the merge");
    sqlx::query("UPDATE job_chunks SET result = X'00' WHERE job_id = $1")
        .bind(&id)
        .execute(&mut db)
        .await
        .unwrap();
    db.close().await.unwrap();
    let s = s.restart();
    let r = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    assert_eq!(numbers(&r), want);
    let mut db = sqlx::SqliteConnection::connect(&format!("sqlite://{}", s.database))
        .await
        .unwrap();
    let n: i64 = sqlx::query_scalar(kept).fetch_one(&mut db).await.unwrap();
    assert_eq!(n, 0, "left-over partial results not freed at start");
}

/// A job split under explicit chunk sizes and stopped part-way, resumed by a
/// process with the default sizes (under which it is one chunk), runs whole: it
/// drops the earlier split's chunks first (so that a later interruption brings
/// it back as a job, not as a merge of missing parts) and ends with the numbers
/// of an undisturbed run.
#[tokio::test]
async fn a_split_job_resumed_under_sizes_that_run_it_whole_drops_its_chunks() {
    let (s, c, id) = split_sweep_stopped_after_two_chunks().await;
    let s = s.restart_with(&ONE_WORKER);
    let v = wait_job(&c, &s, &id, 120).await;
    assert_eq!(v["status"], "succeeded", "{v}");
    let log = s.log.lock().unwrap().clone();
    assert!(
        log.contains("chunks of an earlier split dropped") && log.contains("job computed"),
        "{log}"
    );
    let r = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    assert_eq!(
        numbers(&r),
        numbers(&undisturbed(STOPPED_DIRS, "reference"))
    );
    let mut db = sqlx::SqliteConnection::connect(&format!("sqlite://{}", s.database))
        .await
        .unwrap();
    let (n_chunks, rows): (i64, i64) = sqlx::query_as(
        "SELECT n_chunks, (SELECT COUNT(*) FROM job_chunks WHERE job_id = $1) FROM jobs WHERE id = $1",
    )
    .bind(&id)
    .fetch_one(&mut db)
    .await
    .unwrap();
    assert_eq!((n_chunks, rows), (0, 0));
    db.close().await.unwrap();
}

/// The `parts_read` of the log's first merge.
fn parts_read(log: &str) -> usize {
    let at = log.find("parts_read=").expect("a merge logged") + "parts_read=".len();
    let digits: String = log[at..].chars().take_while(char::is_ascii_digit).collect();
    digits.parse().unwrap()
}

/// A split job whose chunks one process computed merges from the parts it
/// kept (none read back from the database) to the numbers of a whole run.
#[tokio::test]
async fn a_split_job_on_one_process_merges_the_parts_it_kept() {
    const DIRS: usize = 4 * 256;
    // 256 directions of `sweep` (one muscle, one alpha: 3 LPs each) per chunk.
    let s = Server::start(&["--chunk-lps", "768"]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let id = submit(&c, &s, &sweep(&model, DIRS, "fast")).await;
    assert_eq!(wait_job(&c, &s, &id, 120).await["status"], "succeeded");
    let merged = wait_log(&s.log, 30, |l| l.contains("parts_read=")).await;
    assert_eq!(parts_read(&merged.expect("a merge logged")), 0);
    let r = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    assert_eq!(numbers(&r), numbers(&undisturbed(DIRS, "fast")));
}

/// On PostgreSQL, a worker that stored parts of a job that another process
/// merged frees them once the job has ended (it looks the job up every heartbeat period),
/// rather than at its next insert or after `PART_CACHE_AGE`.
#[tokio::test]
async fn a_worker_frees_kept_parts_of_a_job_another_process_merged() {
    // 64 chunks of 256 directions (373 LPs each, about 10 ms on one thread), so
    // both workers compute some.
    const DIRS: usize = 64 * 256;
    let chunk_lps = (256 * 373).to_string();
    let db = PgDb::create();
    let api = Server::start_pg(&db, &["--workers", "0"]);
    let opts = ["--chunk-lps", &chunk_lps, "--poll-s", "0.05"];
    let workers: Vec<Worker> = (0..2).map(|_| Worker::single(&db, &opts)).collect();
    let c = client();
    let model = post_model(&c, &api, model_bytes("cat-birdy.json")).await;
    let body = json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": DIRS}});
    let id = submit(&c, &api, &body).await;
    assert_eq!(wait_job(&c, &api, &id, 120).await["status"], "succeeded");
    let (stored, merged) = (
        format!("chunk stored job={id}"),
        format!("job merged job={id}"),
    );
    let others: Vec<&Worker> = workers
        .iter()
        .filter(|w| {
            let log = w.log.lock().unwrap();
            log.contains(&stored) && !log.contains(&merged)
        })
        .collect();
    assert_eq!(
        others.len(),
        1,
        "one worker stored chunks and left the merge to the other"
    );
    let freed = format!("kept parts of an ended job freed job={id}");
    let line = wait_log(&others[0].log, 10, |l| l.contains(&freed)).await;
    let line = line.expect("the parts of the merged job were not freed");
    let at = line.find(&freed).unwrap() + freed.len();
    let bytes: usize = line[at..]
        .split_whitespace()
        .find_map(|w| w.strip_prefix("bytes="))
        .and_then(|b| b.parse().ok())
        .expect("bytes= in the line");
    assert!(bytes > 0, "{line}");
}

/// SQLite checkpoints its WAL in the background (not in the commit that stores
/// a result): the result's pages reach the database file while the server runs.
#[tokio::test]
async fn sqlite_checkpoints_results_into_the_database_file_while_running() {
    let s = Server::start(&[]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let before = std::fs::metadata(&s.database).unwrap().len();
    let body = json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 3000}});
    let id = submit(&c, &s, &body).await;
    assert_eq!(wait_job(&c, &s, &id, 120).await["status"], "succeeded");
    // The stored result is ~2.5 MB of zstd frames.
    let grew = || std::fs::metadata(&s.database).unwrap().len() > before + (1 << 20);
    let t = Instant::now();
    while !grew() && t.elapsed() < Duration::from_secs(10) {
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(
        grew(),
        "the database file stayed at {before} bytes: no checkpoint"
    );
}

/// Live workers holding a chunk of `job`: (worker pid, chunk).
async fn holders(c: &reqwest::Client, s: &Server, job: &str) -> Vec<(u32, u64)> {
    let w = get_json(c, s.url("/v1/workers")).await;
    let mut out = vec![];
    for worker in w["workers"].as_array().unwrap() {
        if worker["alive"] != true {
            continue;
        }
        for cur in worker["current"].as_array().unwrap() {
            if cur["job"] == job && cur["chunk"].is_u64() {
                out.push((
                    worker["pid"].as_u64().unwrap() as u32,
                    cur["chunk"].as_u64().unwrap(),
                ));
            }
        }
    }
    out
}

/// Three workers killed -9 one after another, each while computing a chunk:
/// `attempts` is 1 + 3. A cancel afterwards leaves no chunk `running`. The
/// chunks are long enough (about 0.3 s of clarabel LPs on a fast core) that a
/// kill lands while one is computed, and many enough that the two last workers
/// are still busy when the killed ones' leases (2 s) run out.
#[tokio::test]
async fn attempts_count_every_interruption_and_a_cancel_leaves_no_chunk_running() {
    const DIRS: usize = 40 * 1024;
    let db = PgDb::create();
    let api = Server::start_pg(&db, &["--workers", "0", "--lease-s", "2"]);
    let opts = [
        // 1,024 directions of `sweep` (one muscle, one alpha: 3 LPs each).
        "--chunk-lps",
        "3072",
        "--lease-s",
        "2",
    ];
    let c = client();
    let model = post_model(&c, &api, model_bytes("cat-birdy.json")).await;
    let id = submit(&c, &api, &sweep(&model, DIRS, "reference")).await;
    for kill in 0..3 {
        let mut w = Worker::single(&db, &opts);
        let t = Instant::now();
        while !holders(&c, &api, &id).await.iter().any(|h| h.0 == w.pid) {
            assert!(
                t.elapsed() < Duration::from_secs(60),
                "worker {kill} never held a chunk"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        w.process.kill();
    }
    let _last = [Worker::single(&db, &opts), Worker::single(&db, &opts)];
    // The three interrupted chunks are taken over after their leases.
    let v = poll_job(&c, &api, &id, 120, |v| v["attempts"] == 4).await;
    assert!(v.is_some(), "attempts never reached 4");
    let t = Instant::now();
    while holders(&c, &api, &id).await.len() < 2 {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "two workers never held chunks"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let r = c
        .delete(api.url(&format!("/v1/jobs/{id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let v = get_json(&c, api.url(&format!("/v1/jobs/{id}"))).await;
    assert_eq!(v["status"], "cancelled");
    assert_eq!(v["attempts"], 4, "{v}");
    assert_eq!(
        db.scalar(
            "SELECT COUNT(*) FROM job_chunks WHERE status = 'running' OR worker_id IS NOT NULL"
        )
        .await,
        0
    );
    // The workers stop computing within about a second.
    let t = Instant::now();
    while !holders(&c, &api, &id).await.is_empty() {
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "workers still compute the cancelled job"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Jobs that complete undisturbed, whole and split, with heartbeats every
/// 50 ms (lease 0.5 s) racing the stores of their results: the log names no
/// piece as cancelled or as having lost its lease. The check waits until
/// `/v1/workers` shows the worker holding nothing, so a heartbeat after the
/// last piece was let go has run and every earlier one has been handled.
#[tokio::test]
async fn a_completed_job_is_logged_neither_cancelled_nor_lease_lost() {
    let s = Server::start(&[
        "--workers",
        "2",
        "--lease-s",
        "0.5",
        // 8,192 directions of a 31-muscle, one-alpha sweep (63 LPs each).
        "--chunk-lps",
        "516096",
    ]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let mut ids = vec![];
    for dirs in [30000, 29000, 12288] {
        let body = json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": dirs},
                          "alphas": [1.0]});
        ids.push(submit(&c, &s, &body).await);
    }
    for id in &ids {
        let v = wait_job(&c, &s, id, 300).await;
        assert_eq!(v["status"], "succeeded", "{v}");
    }
    let t = Instant::now();
    loop {
        let w = get_json(&c, s.url("/v1/workers")).await;
        let idle =
            w["workers"].as_array().unwrap().iter().all(|w| {
                w["alive"] != true || w["current"].as_array().is_some_and(|c| c.is_empty())
            });
        if idle {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(30), "still held: {w}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // The "job succeeded" line can reach the log after the client sees the status.
    let log = wait_log(&s.log, 30, |l| {
        l.matches("job succeeded").count() >= ids.len()
    })
    .await
    .unwrap_or_else(|| s.log.lock().unwrap().clone());
    assert_eq!(log.matches("job succeeded").count(), ids.len(), "{log}");
    let stopped: Vec<&str> = log.lines().filter(|l| l.contains("stopping")).collect();
    assert!(
        stopped.is_empty(),
        "completed jobs logged as stopped: {stopped:#?}"
    );
}
