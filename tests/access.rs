//! A shared server: tokens and roles, ownership (404 for others' data, the cache
//! still shared underneath), safe defaults, per-user limits and fair scheduling.
//! Real `musclefeas serve` processes over loopback HTTP, tokens made with the
//! real `musclefeas token` command line.

use crate::common;

use common::*;
use serde_json::{Value, json};

fn vectormap(model: &str, n: usize) -> Value {
    json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": n}, "alphas": [0.5, 1.0]})
}

async fn status(c: &reqwest::Client, url: String) -> u16 {
    c.get(url).send().await.expect("GET").status().as_u16()
}

async fn tokens_roles_and_ownership(backend: Backend) {
    let s = Server::on(backend, &[]);
    let ann = client_with_token(&create_token(&s, "ann", "submit"));
    let carl = client_with_token(&create_token(&s, "carl", "submit"));
    let bob_secret = create_token(&s, "bob", "read");
    let bob = client_with_token(&bob_secret);
    let admin_secret = create_token(&s, "it", "admin");
    let admin = client_with_token(&admin_secret);

    // Without a token, or with a wrong one: 401 problem+json with a challenge.
    for c in [client(), client_with_token("mf_not-a-token")] {
        let r = c.get(s.url("/v1/models")).send().await.unwrap();
        assert_eq!(
            r.headers()["www-authenticate"],
            "Bearer realm=\"musclefeas\""
        );
        problem(r, 401).await;
    }
    let me = get_json(&bob, s.url("/v1/me")).await;
    assert_eq!(
        (me["user"].as_str(), me["role"].as_str()),
        (Some("bob"), Some("read"))
    );
    assert_eq!(me["limits"]["active_jobs"], 20, "{me}");
    assert!(get_json(&admin, s.url("/v1/me")).await["limits"].is_null());
    // Health and the spec stay public.
    assert_eq!(status(&client(), s.url("/healthz")).await, 200);
    assert_eq!(status(&client(), s.url("/openapi.json")).await, 200);

    // ann owns her model; bob (read) may not post; others do not see it.
    let model = post_model(&ann, &s, demo_model()).await;
    let r = send_model(&bob, &s, demo_model()).await;
    problem(r, 403).await;
    for c in [&bob, &carl] {
        assert_eq!(status(c, s.url(&format!("/v1/models/{model}"))).await, 404);
        assert_eq!(get_json(c, s.url("/v1/models")).await["models"], json!([]));
    }
    // Computing on another user's model by its id: as if it did not exist.
    let r = send_job(&carl, &s, &vectormap(&model, 300)).await;
    assert_eq!(paths(&problem(r, 422).await), ["/model"]);

    // ann's job; carl posts the identical model (201: new to him, same content
    // id) and the identical job: he joins the computation without seeing ann.
    let job = post_job(&ann, &s, &vectormap(&model, 300)).await;
    let id = job["id"].as_str().unwrap().to_string();
    let r = send_model(&carl, &s, demo_model()).await;
    assert_eq!(r.status(), 201);
    assert_eq!(r.json::<Value>().await.unwrap()["id"], model);
    assert_eq!(post_job(&carl, &s, &vectormap(&model, 300)).await["id"], id);
    let done = wait_job(&ann, &s, &id, 60).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(wait_job(&carl, &s, &id, 10).await["status"], "succeeded");
    let mine = get_json(&ann, s.url(&format!("/v1/jobs/{id}/result"))).await;
    let his = get_json(&carl, s.url(&format!("/v1/jobs/{id}/result"))).await;
    assert_eq!(mine, his);
    assert_eq!(mine["max_force"].as_array().unwrap().len(), 300);
    // bob sees none of it: job, result, figures, lists.
    for path in [
        format!("/v1/jobs/{id}"),
        format!("/v1/jobs/{id}/result"),
        format!("/v1/jobs/{id}/figures/max_force.svg"),
    ] {
        problem(bob.get(s.url(&path)).send().await.unwrap(), 404).await;
    }
    assert_eq!(get_json(&bob, s.url("/v1/jobs")).await["jobs"], json!([]));
    let listed = get_json(&carl, s.url("/v1/jobs")).await;
    assert_eq!(listed["jobs"].as_array().unwrap().len(), 1, "{listed}");
    // The administrator sees everyone's.
    let all = get_json(&admin, s.url("/v1/jobs")).await;
    assert_eq!(all["jobs"][0]["id"], id);
    assert_eq!(
        get_json(&admin, s.url(&format!("/v1/models/{model}"))).await["id"],
        model
    );

    // A cancel withdraws only the caller's interest in a shared computation.
    let cat = post_model(&ann, &s, model_bytes("cat-birdy.json")).await;
    post_model(&carl, &s, model_bytes("cat-birdy.json")).await;
    let long = vectormap(&cat, 60_000);
    let long_id = submit(&ann, &s, &long).await;
    post_job(&carl, &s, &long).await;
    let r = carl
        .delete(s.url(&format!("/v1/jobs/{long_id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.json::<Value>().await.unwrap()["status"], "cancelled");
    let anns = get_json(&ann, s.url(&format!("/v1/jobs/{long_id}"))).await;
    assert!(
        ["queued", "running"].contains(&anns["status"].as_str().unwrap()),
        "{anns}"
    );
    assert_eq!(
        get_json(&carl, s.url("/v1/jobs?status=cancelled")).await["jobs"][0]["id"],
        long_id
    );
    // bob (read) cannot cancel; when the last owner cancels, the job stops.
    let r = bob
        .delete(s.url(&format!("/v1/jobs/{long_id}")))
        .send()
        .await
        .unwrap();
    problem(r, 404).await;
    ann.delete(s.url(&format!("/v1/jobs/{long_id}")))
        .send()
        .await
        .unwrap();
    let stopped = wait_job(&admin, &s, &long_id, 30).await;
    assert_eq!(stopped["status"], "cancelled", "{stopped}");

    // Token management: administrators only, secrets never listed.
    problem(bob.get(s.url("/v1/tokens")).send().await.unwrap(), 403).await;
    let r = admin
        .post(s.url("/v1/tokens"))
        .json(&json!({"name": "erin", "role": "submit"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let erin_token = r.json::<Value>().await.unwrap();
    let erin = client_with_token(erin_token["token"].as_str().unwrap());
    assert_eq!(status(&erin, s.url("/v1/models")).await, 200);
    let listed = admin
        .get(s.url("/v1/tokens"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    for secret in [
        &bob_secret,
        &admin_secret,
        erin_token["token"].as_str().unwrap(),
    ] {
        assert!(!listed.contains(&secret[3..]), "a secret is listed");
    }
    let tokens: Value = serde_json::from_str(&listed).unwrap();
    assert_eq!(tokens["tokens"].as_array().unwrap().len(), 5);
    let r = admin
        .post(s.url("/v1/tokens"))
        .json(&json!({"name": "x y", "role": "owner"}))
        .send()
        .await
        .unwrap();
    assert_eq!(paths(&problem(r, 422).await), ["/name", "/role"]);
    // Revoked: refused at once.
    let r = admin
        .delete(s.url(&format!(
            "/v1/tokens/{}",
            erin_token["id"].as_str().unwrap()
        )))
        .send()
        .await
        .unwrap();
    assert!(r.json::<Value>().await.unwrap()["revoked_at"].is_string());
    problem(erin.get(s.url("/v1/models")).send().await.unwrap(), 401).await;

    // Only hashes are stored: no secret in the SQLite file or its journal.
    if backend == Backend::Sqlite {
        let mut bytes = std::fs::read(&s.database).unwrap();
        bytes.extend(std::fs::read(format!("{}-wal", s.database)).unwrap_or_default());
        let text = String::from_utf8_lossy(&bytes);
        assert!(!text.contains(&bob_secret[3..]) && !text.contains(&admin_secret[3..]));
    }
}

on_both_backends!(tokens_roles_and_ownership);

/// Spawns `musclefeas serve` and returns whether it became ready, with its stderr.
fn serve_outcome(args: &[&str]) -> (bool, String) {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .arg("serve")
        .args(args)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    let stderr = child.stderr.take().unwrap();
    let lines = std::thread::spawn(move || {
        use std::io::BufRead;
        let mut seen = String::new();
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            seen.push_str(&line);
            seen.push('\n');
            if line.contains("musclefeas ready") {
                break;
            }
        }
        seen
    });
    let seen = lines.join().unwrap();
    let ready = seen.contains("musclefeas ready");
    let _ = child.kill();
    let _ = child.wait();
    (ready, seen)
}

#[test]
fn a_non_loopback_address_needs_tokens_or_allow_anonymous() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("t.db").to_string_lossy().into_owned();
    let base = ["--database", db.as_str(), "--workers", "0"];
    let (ready, stderr) = serve_outcome(&[&base[..], &["--listen", "0.0.0.0:0"]].concat());
    assert!(!ready, "{stderr}");
    assert!(
        stderr.contains("refusing to listen on 0.0.0.0") && stderr.contains("--allow-anonymous"),
        "{stderr}"
    );
    let (ready, stderr) =
        serve_outcome(&[&base[..], &["--listen", "0.0.0.0:0", "--allow-anonymous"]].concat());
    assert!(ready, "{stderr}");
    // Loopback without tokens is fine (the quick start).
    assert!(serve_outcome(&[&base[..], &["--listen", "127.0.0.1:0"]].concat()).0);
    // With a token, any address.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .args([
            "token",
            "create",
            "--name",
            "it",
            "--role",
            "admin",
            "--database",
            &db,
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(serve_outcome(&[&base[..], &["--listen", "0.0.0.0:0"]].concat()).0);
}

async fn retry_after(r: reqwest::Response) -> (u64, Value) {
    let secs = r.headers()["retry-after"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    (secs, problem(r, 429).await)
}

#[tokio::test]
async fn per_user_limits_answer_429_with_retry_after() {
    // No workers: jobs stay queued, so "active" is exact.
    let s = Server::start(&[
        "--workers",
        "0",
        "--user-max-active-jobs",
        "2",
        "--user-max-directions",
        "1000",
        "--user-max-iterations",
        "500",
        "--user-requests-per-second",
        "2",
        "--user-burst",
        "12",
    ]);
    let ann = client_with_token(&create_token(&s, "ann", "submit"));
    let admin = client_with_token(&create_token(&s, "it", "admin"));
    let model = post_model(&ann, &s, demo_model()).await;
    post_job(&ann, &s, &vectormap(&model, 100)).await;
    post_job(&ann, &s, &vectormap(&model, 101)).await;
    // The third active job.
    let r = send_job(&ann, &s, &vectormap(&model, 102)).await;
    let (secs, p) = retry_after(r).await;
    assert!(
        secs >= 1
            && p["detail"]
                .as_str()
                .unwrap()
                .contains("2 queued or running"),
        "{p}"
    );
    // Joining an identical job is not new work: allowed.
    post_job(&ann, &s, &vectormap(&model, 100)).await;
    // Too many directions, or iterations, for one job: the field is named.
    let r = send_job(&ann, &s, &vectormap(&model, 1001)).await;
    assert_eq!(paths(&retry_after(r).await.1), ["/directions"]);
    let mc = json!({"kind": "force_monte_carlo", "model": model, "directions": {"fibonacci": 10},
                    "iterations": 501, "moment_arm_spread": 0.1});
    let r = send_job(&ann, &s, &mc).await;
    assert_eq!(paths(&retry_after(r).await.1), ["/iterations"]);
    // Administrators are exempt.
    post_job(&admin, &s, &vectormap(&model, 5000)).await;
    // Requests per second: the burst passes, then 429 with the wait.
    let rita = client_with_token(&create_token(&s, "rita", "read"));
    let mut codes = vec![];
    for _ in 0..20 {
        let r = rita.get(s.url("/v1/jobs")).send().await.unwrap();
        if r.status() == 429 {
            let (secs, _) = retry_after(r).await;
            assert!((1..=2).contains(&secs), "{secs}");
            codes.push(429);
        } else {
            codes.push(r.status().as_u16());
        }
    }
    assert!(codes[..12].iter().all(|&c| c == 200), "{codes:?}");
    assert!(codes[12..].contains(&429), "{codes:?}");
    // Another user's bucket is untouched.
    assert_eq!(status(&ann, s.url("/v1/jobs")).await, 200);
}

#[tokio::test]
async fn a_flood_of_one_users_jobs_delays_anothers_by_one_slot() {
    // One job at a time; each of ann's takes about a second, unsplit (8,000
    // directions x 373 LPs is less than a chunk).
    let s = Server::start(&["--workers", "1", "--chunk-lps", "4000000"]);
    let ann = client_with_token(&create_token(&s, "ann", "submit"));
    let bob = client_with_token(&create_token(&s, "bob", "submit"));
    let cat = post_model(&ann, &s, model_bytes("cat-birdy.json")).await;
    let own = post_model(&bob, &s, demo_model()).await;
    let mut flood = vec![];
    for n in 0..5 {
        let job = json!({"kind": "vectormap", "model": cat, "directions": {"fibonacci": 8000 + n}});
        flood.push(submit(&ann, &s, &job).await);
    }
    // bob's small job arrives while ann's first runs and four wait.
    wait_started(&ann, &s, &flood[0]).await;
    let small = submit(&bob, &s, &vectormap(&own, 50)).await;
    let small = wait_job(&bob, &s, &small, 120).await;
    let mut started = vec![];
    for id in &flood {
        let j = wait_job(&ann, &s, id, 120).await;
        assert_eq!(j["status"], "succeeded", "{j}");
        started.push(j["started_at"].as_str().unwrap().to_string());
    }
    let bob_started = small["started_at"].as_str().unwrap().to_string();
    // First-come-first-served would run all five of ann's first.
    assert!(
        started[0] < bob_started && bob_started < started[1],
        "bob's job started at {bob_started}; ann's at {started:?}"
    );
}

/// Waits until a job left the queue (60 s at most).
async fn wait_started(c: &reqwest::Client, s: &Server, id: &str) {
    let started = |v: &serde_json::Value| v["status"] != "queued";
    if poll_job(c, s, id, 60, started).await.is_none() {
        panic!("job {id} did not start");
    }
}

#[tokio::test]
async fn logs_hold_no_tokens_and_no_model_contents_even_at_trace_level() {
    let s = Server::start_traced(&[]);
    let secret = create_token(&s, "ann", "submit");
    let ann = client_with_token(&secret);
    let model = post_model(&ann, &s, demo_model()).await;
    let job = post_job(&ann, &s, &vectormap(&model, 20)).await;
    wait_job(&ann, &s, job["id"].as_str().unwrap(), 30).await;
    get_json(&ann, s.url(&format!("/v1/models/{model}"))).await;
    // A rejected token is not logged either.
    let wrong = "mf_wrong-secret-that-must-not-be-logged";
    client_with_token(wrong)
        .get(s.url("/v1/jobs"))
        .send()
        .await
        .unwrap();
    let log = s.log.lock().unwrap().clone();
    assert!(
        log.contains("uri=/v1/models"),
        "the request log is on: {log}"
    );
    for needle in [&secret[3..], &wrong[3..], "knee_flexor", "plantarflexor"] {
        assert!(!log.contains(needle), "{needle:?} is in the log");
    }
}
