//! A shared server one user cannot take down (issue #38): narrowing that
//! cannot multiply a result, names and magnitudes refused at upload, one
//! `serve` per SQLite file, request ids that cannot forge log lines.

use crate::common;

use common::*;
use serde_json::{Value, json};
use sqlx::Connection;

/// A finished vectormap of the demo model with bounds of two muscles at two alphas.
async fn bounded_job(c: &reqwest::Client, s: &Server) -> String {
    let model = post_model(c, s, demo_model()).await;
    let job = post_job(
        c,
        s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 8},
                "alphas": [0.5, 1.0], "muscles": ["flexor", "extensor"]}),
    )
    .await;
    let id = job["id"].as_str().unwrap().to_string();
    assert_eq!(wait_job(c, s, &id, 60).await["status"], "succeeded");
    id
}

#[tokio::test]
async fn repeated_narrowing_values_are_refused_naming_the_parameter() {
    let s = Server::start(&[]);
    let c = client();
    let id = bounded_job(&c, &s).await;
    for (query, named) in [
        ("muscles=flexor,extensor,flexor", "?muscles"),
        ("alphas=0.5,1,0.5", "?alphas"),
        ("format=csv&muscles=flexor,flexor", "?muscles"),
    ] {
        let r = c
            .get(s.url(&format!("/v1/jobs/{id}/result?{query}")))
            .send()
            .await
            .unwrap();
        let p = problem(r, 422).await;
        assert_eq!(paths(&p), [named], "{query}: {p}");
    }
    // Each value once is served, narrowed.
    let r: Value = get_json(
        &c,
        s.url(&format!("/v1/jobs/{id}/result?muscles=extensor&alphas=1")),
    )
    .await;
    let bounds = r["bounds"].as_object().expect("bounds");
    assert_eq!(bounds.keys().collect::<Vec<_>>(), ["extensor"], "{r}");
}

#[tokio::test]
async fn names_with_commas_or_edge_spaces_and_huge_forces_are_refused_at_upload() {
    let s = Server::start(&[]);
    let c = client();
    let demo: Value = serde_json::from_slice(&demo_model()).unwrap();
    type Edit = fn(&mut Value);
    let cases: [(&str, Edit); 5] = [
        ("/muscles/0/name", |m| {
            m["muscles"][0]["name"] = json!("sol,vl")
        }),
        ("/muscles/1/name", |m| {
            m["muscles"][1]["name"] = json!("extensor ")
        }),
        ("/dofs/2", |m| m["dofs"][2] = json!(" knee_ext")),
        ("/muscles/0/max_isometric_force", |m| {
            m["muscles"][0]["max_isometric_force"] = json!(1e308)
        }),
        ("/muscles/3/force_scale", |m| {
            m["muscles"][3]["force_scale"] = json!(1e9)
        }),
    ];
    for (path, edit) in cases {
        let mut m = demo.clone();
        edit(&mut m);
        let r = send_model(&c, &s, serde_json::to_vec(&m).unwrap()).await;
        let p = problem(r, 422).await;
        assert_eq!(paths(&p), [path], "{p}");
    }
}

#[tokio::test]
async fn a_second_serve_on_the_same_sqlite_file_is_refused() {
    let s = Server::start(&[]);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--database",
            &s.database,
        ])
        .output()
        .expect("run a second serve");
    assert!(!out.status.success(), "the second serve started");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("served by another musclefeas process"),
        "{err}"
    );
    // The first still answers.
    assert_eq!(get_json(&client(), s.url("/healthz")).await["status"], "ok");
}

#[tokio::test]
async fn request_ids_outside_the_safe_alphabet_are_replaced() {
    let s = Server::start(&[]);
    let c = client();
    let id_of = |r: &reqwest::Response| r.headers()["x-request-id"].to_str().unwrap().to_string();
    let kept = c
        .get(s.url("/healthz"))
        .header("x-request-id", "trace-1.A_b")
        .send()
        .await
        .unwrap();
    assert_eq!(id_of(&kept), "trace-1.A_b");
    let long = "a".repeat(65);
    for bad in ["forged\" status=200", "a b", long.as_str(), "é"] {
        let r = c
            .get(s.url("/healthz"))
            .header(
                "x-request-id",
                reqwest::header::HeaderValue::from_bytes(bad.as_bytes()).unwrap(),
            )
            .send()
            .await
            .unwrap();
        let id = id_of(&r);
        assert!(
            id.len() == 9 && id.starts_with('r') && id[1..].chars().all(|c| c.is_ascii_hexdigit()),
            "{bad:?} answered with request id {id:?}"
        );
    }
    let log = s.log.lock().unwrap().clone();
    assert!(
        !log.contains("forged"),
        "a foreign request id reached the log"
    );
}

/// The synthetic model: `n` muscles with forces uniform in [50, 1000] N,
/// moment arms uniform in [-0.05, 0.05] m over 3 dofs, a 6 x 3 Jacobian uniform
/// in [-0.5, 0.5] (a fixed linear congruential sequence, so every run is alike).
fn synthetic_model(n: usize) -> Vec<u8> {
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    let mut uniform = |lo: f64, hi: f64| {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        lo + (hi - lo) * ((state >> 11) as f64 / (1u64 << 53) as f64)
    };
    let muscles: Vec<Value> = (0..n)
        .map(|j| json!({"name": format!("m{j}"), "max_isometric_force": uniform(50.0, 1000.0)}))
        .collect();
    let arms: Vec<Vec<f64>> = (0..3)
        .map(|_| (0..n).map(|_| uniform(-0.05, 0.05)).collect())
        .collect();
    let jac: Vec<Vec<f64>> = (0..6)
        .map(|_| (0..3).map(|_| uniform(-0.5, 0.5)).collect())
        .collect();
    serde_json::to_vec(&json!({
        "name": format!("synthetic-{n}"), "dofs": ["q1", "q2", "q3"], "muscles": muscles,
        "moment_arms": arms, "endpoint_jacobian": jac,
    }))
    .unwrap()
}

/// Waits until job `id` runs (progress not required: a sampler's set-up reports none).
async fn wait_started(c: &reqwest::Client, s: &Server, id: &str) {
    poll_job(c, s, id, 60, |v| v["status"] == "running")
        .await
        .unwrap_or_else(|| panic!("job {id} never ran"));
}

/// Cancels `id` and returns the seconds until a quick job submitted then has
/// finished: the cancelled computation has given the workers back.
async fn cancel_then_quick_job(c: &reqwest::Client, s: &Server, id: &str) -> f64 {
    let demo = post_model(c, s, demo_model()).await;
    let t = std::time::Instant::now();
    let r: Value = c
        .delete(s.url(&format!("/v1/jobs/{id}")))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(r["status"], "cancelled");
    let quick = post_job(
        c,
        s,
        &json!({"kind": "vectormap", "model": demo, "directions": {"fibonacci": 5}, "alphas": [1]}),
    )
    .await;
    let done = wait_job(c, s, quick["id"].as_str().unwrap(), 120).await;
    assert_eq!(done["status"], "succeeded");
    t.elapsed().as_secs_f64()
}

/// One worker; a sampler on 300 muscles (the most admitted) is cancelled during
/// its set-up (the Chebyshev centre and the rounding ellipsoid, many seconds), and
/// a fresh job gets the worker within a few seconds (the cancel reaches the
/// solver through its per-iteration callback).
#[tokio::test]
async fn a_cancelled_samplers_set_up_frees_the_worker_at_once() {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, synthetic_model(300)).await;
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "activation_samples", "model": model, "direction": [1, 0, 0],
                "alpha": 0.5, "samples": 2, "chains": 1}),
    )
    .await;
    let id = job["id"].as_str().unwrap();
    wait_started(&c, &s, id).await;
    tokio::time::sleep(std::time::Duration::from_millis(1500)).await;
    assert_eq!(
        get_json(&c, s.url(&format!("/v1/jobs/{id}"))).await["status"],
        "running"
    );
    let secs = cancel_then_quick_job(&c, &s, id).await;
    println!("sampler set-up: cancel to next job done {secs:.2} s");
    assert!(
        secs < 5.0,
        "the worker was busy {secs:.1} s after the cancel"
    );
}

/// One worker; a vectormap bounding every muscle of a large model (3,001 LPs
/// per direction, 128 directions in one chunk: tens of seconds) is cancelled
/// mid-chunk.
#[tokio::test]
async fn a_cancelled_sweep_stops_inside_a_direction() {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, synthetic_model(1500)).await;
    let muscles: Vec<String> = (0..1500).map(|j| format!("m{j}")).collect();
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 128},
                "alphas": [0.5], "muscles": muscles}),
    )
    .await;
    let id = job["id"].as_str().unwrap();
    wait_started(&c, &s, id).await;
    tokio::time::sleep(std::time::Duration::from_secs(3)).await;
    let v = get_json(&c, s.url(&format!("/v1/jobs/{id}"))).await;
    assert_eq!(v["status"], "running", "{v}");
    let secs = cancel_then_quick_job(&c, &s, id).await;
    println!("sweep: cancel to next job done {secs:.2} s");
    assert!(
        secs < 5.0,
        "the worker was busy {secs:.1} s after the cancel"
    );
}

/// SIGTERM during a long set-up: the server drains (the computation stops and
/// its job goes back to the queue) before it stops listening, and exits within
/// a few seconds.
#[tokio::test]
async fn sigterm_drains_a_long_computation_promptly() {
    let mut s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, synthetic_model(300)).await;
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "activation_samples", "model": model, "direction": [0, 1, 0],
                "alpha": 0.5, "samples": 2, "chains": 1}),
    )
    .await;
    let id = job["id"].as_str().unwrap().to_string();
    wait_started(&c, &s, &id).await;
    tokio::time::sleep(std::time::Duration::from_secs(2)).await;
    let t = std::time::Instant::now();
    s.process.sigterm();
    let status = s.process.wait();
    let secs = t.elapsed().as_secs_f64();
    println!("SIGTERM to exit: {secs:.2} s");
    assert!(status.success(), "{status:?}");
    assert!(secs < 5.0, "the drain took {secs:.1} s");
    let log = s.log.lock().unwrap().clone();
    assert!(log.contains("work released at shutdown"), "{log}");
    // The listener closed only after the drain (too short to catch a request in).
    let (drain, drained) = (log.find("draining:"), log.find("drained"));
    assert!(drain.is_some() && drained > drain, "{log}");
}

/// Flips one bit in the middle of the frames of every stored result found in
/// the SQLite database file under `dir`, offline; returns how many. (Not in the
/// WAL: SQLite's own frame checksums would drop the damaged frame and every
/// later one, rolling the job back rather than damaging its result; the test
/// checkpoints the WAL into the file first.)
/// A result is found by its layout: b"MFR" and a version digit, the header
/// length, the checksum, a JSON header whose arrays give the frames' length.
fn flip_a_bit_in_stored_results(dir: &std::path::Path) -> usize {
    let mut flipped = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if name != "test.db" {
            continue;
        }
        let mut raw = std::fs::read(&path).unwrap();
        let mut at = 0;
        while let Some(i) = raw[at..].windows(4).position(|w| w == b"MFR2") {
            let start = at + i;
            at = start + 4;
            let Some(h) = raw.get(start + 4..start + 8) else {
                break;
            };
            let hlen = u32::from_le_bytes(h.try_into().unwrap()) as usize;
            let Some(header) = raw.get(start + 12..start + 12 + hlen) else {
                continue;
            };
            let Ok(header) = serde_json::from_slice::<Value>(header) else {
                continue;
            };
            let frames: u64 = header["arrays"]
                .as_array()
                .map(|a| a.iter().map(|e| e["len"].as_u64().unwrap_or(0)).sum())
                .unwrap_or(0);
            if frames == 0 {
                continue;
            }
            raw[start + 12 + hlen + frames as usize / 2] ^= 0x10;
            flipped += 1;
        }
        std::fs::write(&path, raw).unwrap();
    }
    flipped
}

/// A stored result damaged on disk is refused with a 500 problem naming the
/// request id, and the damage is logged; the same job's status still answers.
#[tokio::test]
async fn a_result_corrupted_on_disk_is_refused_and_logged_never_served() {
    let mut s = Server::start(&[]);
    let c = client();
    let id = bounded_job(&c, &s).await;
    let good: Value = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    assert!(good["max_force"].is_array(), "{good}");
    assert!(s.terminate().success());
    let mut db = sqlx::SqliteConnection::connect(&format!("sqlite://{}", s.database))
        .await
        .unwrap();
    sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
        .execute(&mut db)
        .await
        .unwrap();
    db.close().await.unwrap();
    let flipped = flip_a_bit_in_stored_results(s.dir.path());
    assert!(flipped >= 1, "no stored result found in the database files");
    let s = s.restart();
    for format in ["", "?format=csv", "?muscles=flexor"] {
        let r = c
            .get(s.url(&format!("/v1/jobs/{id}/result{format}")))
            .send()
            .await
            .unwrap();
        let p = problem(r, 500).await;
        assert!(p["request_id"].is_string(), "{p}");
    }
    let figure = c
        .get(s.url(&format!("/v1/jobs/{id}/figures/max_force.png")))
        .send()
        .await
        .unwrap();
    assert_eq!(figure.status(), 500);
    // The server's stderr is read by another thread: the line may follow
    // the response by a moment.
    let logged = wait_log(&s.log, 10, |l| {
        l.contains("stored result is corrupt: checksum mismatch")
    })
    .await;
    assert!(logged.is_some(), "{}", s.log.lock().unwrap());
    assert_eq!(
        get_json(&c, s.url(&format!("/v1/jobs/{id}"))).await["status"],
        "succeeded"
    );
}

/// A result the database refuses every time (a trigger stands in for SQLite's
/// "string or blob too big") fails its job on the third attempt with a clear
/// reason, instead of being recomputed forever.
#[tokio::test]
async fn a_result_that_cannot_be_stored_fails_its_job_after_three_attempts() {
    let s = Server::start(&["--lease-s", "1", "--poll-s", "0.2"]);
    let c = client();
    let db = sqlx::sqlite::SqlitePoolOptions::new()
        .max_connections(1)
        .connect(&format!("sqlite://{}", s.database))
        .await
        .unwrap();
    sqlx::query(
        "CREATE TRIGGER refuse_results BEFORE INSERT ON results \
         BEGIN SELECT RAISE(ABORT, 'string or blob too big'); END",
    )
    .execute(&db)
    .await
    .unwrap();
    db.close().await;
    let model = post_model(&c, &s, demo_model()).await;
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 4}, "alphas": [1]}),
    )
    .await;
    let id = job["id"].as_str().unwrap();
    let v = wait_job(&c, &s, id, 90).await;
    assert_eq!(v["status"], "failed", "{v}");
    let error = v["error"].as_str().unwrap_or_default();
    assert!(error.contains("could not be stored on attempt 3"), "{v}");
    assert!(
        !error.contains("blob"),
        "database text reached the client: {error}"
    );
    let log = s.log.lock().unwrap().clone();
    assert_eq!(
        log.matches("storing a result failed; it runs again")
            .count(),
        2,
        "{log}"
    );
}

/// The costly requests on a 2,000-muscle, 3-dof model and a 700-muscle
/// one, each within the older limits (LPs, walk steps, samples): refused at
/// submission with 422 naming the field that scales the cost and the limit.
#[tokio::test]
async fn costly_jobs_are_refused_naming_the_field_and_the_limit() {
    let s = Server::start(&[]);
    let c = client();
    let big = post_model(&c, &s, synthetic_model(2000)).await;
    let mid = post_model(&c, &s, synthetic_model(700)).await;
    let cases = [
        // A max-force map: 100,000 activations of 2,000 muscles (3.1 GB RSS).
        (
            json!({"kind": "vectormap", "model": big, "directions": {"fibonacci": 100000}, "alphas": []}),
            "/directions",
            "6.711e7",
        ),
        // Exact bound curves of every muscle in 2,000 directions.
        (
            json!({"kind": "vectormap", "model": big, "directions": {"fibonacci": 2000}, "alphas": "exact"}),
            "/directions",
            "2.000e10",
        ),
        // The Chebyshev centre of 2,000 muscles (27 minutes).
        (
            json!({"kind": "activation_samples", "model": big, "direction": [1, 0, 0], "alpha": 0.5, "samples": 2, "chains": 1}),
            "/model",
            "2.700e7",
        ),
        // 2 x 100,000 samples of 700 muscles: a 1.07 GB result.
        (
            json!({"kind": "activation_samples", "model": mid, "samples": 100000, "thinning": 1,
                   "tasks": [{"direction": [1, 0, 0], "alpha": 0.5}, {"direction": [0, 1, 0], "alpha": 0.5}]}),
            "/samples",
            "6.711e7",
        ),
    ];
    assert_rejected(&c, &s, &cases).await;
    // A job within every limit on the large model is accepted.
    let ok = send_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": big, "directions": {"fibonacci": 100}, "alphas": []}),
    )
    .await;
    assert_eq!(ok.status(), 202);
}

/// Opens a connection with a 4 kB receive buffer, asks for `path` with `token`
/// and never reads: the server's buffers fill and the read stalls.
async fn stalled_read(s: &Server, path: &str, token: &str) -> tokio::net::TcpStream {
    use tokio::io::AsyncWriteExt;
    let addr: std::net::SocketAddr = s.base.trim_start_matches("http://").parse().unwrap();
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let mut stream = socket.connect(addr).await.unwrap();
    let request =
        format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\n\r\n");
    stream.write_all(request.as_bytes()).await.unwrap();
    stream
}

/// `--max-result-reads 4`: one user (not an administrator) gets a quarter of
/// the slots. ann's stalled download holds her one slot (her next read: 429)
/// but not carl's; after the send deadline (30 s without the socket taking a
/// chunk) her slot is free again.
#[tokio::test]
async fn a_stalled_download_holds_only_its_users_slot_and_only_until_the_deadline() {
    let s = Server::start(&["--max-result-reads", "4"]);
    let ann_secret = create_token(&s, "ann", "submit");
    let ann = client_with_token(&ann_secret);
    let carl = client_with_token(&create_token(&s, "carl", "submit"));
    // 20,000 directions, 8 muscles at 6 alphas: a JSON result of tens of MB.
    let mut ids = vec![];
    for c in [&ann, &carl] {
        let model = post_model(c, &s, demo_model()).await;
        let job = post_job(
            c,
            &s,
            &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 20000}}),
        )
        .await;
        let id = job["id"].as_str().unwrap().to_string();
        assert_eq!(wait_job(c, &s, &id, 300).await["status"], "succeeded");
        ids.push(id);
    }
    let path = format!("/v1/jobs/{}/result", ids[0]);
    let _stalled = stalled_read(&s, &path, &ann_secret).await;
    tokio::time::sleep(std::time::Duration::from_secs(2)).await;
    let t = std::time::Instant::now();
    let r = ann.get(s.url(&path)).send().await.unwrap();
    let p = problem(r, 429).await;
    assert!(p["detail"].as_str().unwrap().contains("\"ann\""), "{p}");
    let r = carl
        .get(s.url(&format!("/v1/jobs/{}/result?muscles=flexor", ids[1])))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    r.bytes().await.unwrap();
    // The stalled read ends at its deadline and frees ann's slot.
    let freed = loop {
        let r = ann
            .get(s.url(&format!("{path}?muscles=flexor")))
            .send()
            .await
            .unwrap();
        if r.status() == 200 {
            break t.elapsed().as_secs_f64();
        }
        assert_eq!(r.status(), 429);
        assert!(t.elapsed().as_secs() < 60, "ann's slot is still held");
        tokio::time::sleep(std::time::Duration::from_secs(1)).await;
    };
    println!("stalled read's slot freed after {freed:.1} s");
}

/// 24 distinct submissions at once by `c`, alternating between two API
/// processes: the statuses.
async fn submit_24_over_two(c: &reqwest::Client, a: &Server, b: &Server) -> Vec<u16> {
    let model = post_model(c, a, demo_model()).await;
    let mut sends = tokio::task::JoinSet::new();
    for k in 0..24 {
        let url = if k % 2 == 0 { a } else { b }.url("/v1/jobs");
        let body = json!({"kind": "vectormap", "model": model,
                          "directions": {"fibonacci": 10 + k}, "alphas": []});
        let c = c.clone();
        sends.spawn(async move {
            c.post(url)
                .json(&body)
                .send()
                .await
                .expect("post job")
                .status()
                .as_u16()
        });
    }
    sends.join_all().await
}

fn exactly_3_accepted(statuses: &[u16]) {
    let accepted = statuses.iter().filter(|&&s| s == 202).count();
    assert_eq!(accepted, 3, "{statuses:?}");
    assert!(
        statuses.iter().all(|&s| s == 202 || s == 429),
        "{statuses:?}"
    );
}

/// Two API processes on one PostgreSQL database, no workers, at most 3 queued
/// jobs (then: at most 3 active jobs per user): 24 distinct submissions at
/// once, spread over both, admit exactly 3 (the count and the insert of one
/// submit are not interleaved with another's, in either process).
#[tokio::test]
async fn the_queue_and_per_user_limits_hold_across_two_api_processes_on_postgres() {
    let db = PgDb::create();
    let opts = ["--workers", "0", "--max-queued-jobs", "3"];
    let (a, b) = (Server::start_pg(&db, &opts), Server::start_pg(&db, &opts));
    exactly_3_accepted(&submit_24_over_two(&client(), &a, &b).await);

    let db = PgDb::create();
    let opts = ["--workers", "0", "--user-max-active-jobs", "3"];
    let (a, b) = (Server::start_pg(&db, &opts), Server::start_pg(&db, &opts));
    let ann = client_with_token(&create_token(&a, "ann", "submit"));
    exactly_3_accepted(&submit_24_over_two(&ann, &a, &b).await);
}

/// A job's memory is bounded by its result (docs/operations.md, "Limits"): the
/// paper's sweep at 100,000 directions (all 31 muscles' bounds at 6 alphas:
/// 40.3 million values, 322 MB as f64, about 60 % of the 64 Mi-value cap) on
/// one worker raises the server's peak resident memory by at most
/// `JOB_MEMORY_PER_RESULT_BYTE` times the result's f64 bytes.
#[tokio::test]
async fn a_jobs_peak_memory_is_bounded_by_its_result_size() {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let before = rss(s.pid());
    let id = submit(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 100_000},
                "alphas": [0.1, 0.25, 0.5, 0.75, 0.9, 1.0]}),
    )
    .await;
    let job = wait_job(&c, &s, &id, 600).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let peak = memory(s.pid(), "VmHWM");
    let values = 100_000u64 * (31 + 2 * 6 * 31);
    let f64_bytes = values * 8;
    let growth = peak.saturating_sub(before);
    eprintln!(
        "100,000-direction sweep: {values} values ({} MB as f64); RSS {} MB before, peak {} MB (+{} MB, {:.2}x the f64 bytes)",
        f64_bytes >> 20,
        before >> 20,
        peak >> 20,
        growth >> 20,
        growth as f64 / f64_bytes as f64
    );
    assert!(
        (growth as f64) <= JOB_MEMORY_PER_RESULT_BYTE * f64_bytes as f64,
        "peak grew by {} MB for a {} MB result",
        growth >> 20,
        f64_bytes >> 20
    );
}

/// The bound stated in docs/operations.md: a job's peak memory is at most this
/// many times its result's size as f64 (measured: 2.35, on this sweep: the
/// chunks' outputs, the merged columns and their compressed encoding).
const JOB_MEMORY_PER_RESULT_BYTE: f64 = 3.0;
