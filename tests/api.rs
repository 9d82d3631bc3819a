//! The service over real HTTP on loopback, real processes, on both backends: a
//! real SQLite file and a fresh PostgreSQL database (`on_both_backends!`).

use crate::common;

use common::*;
use serde_json::{Value, json};

async fn health_and_models_are_content_addressed(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let h: Value = get_json(&c, s.url("/healthz")).await;
    assert_eq!(h, json!({"status": "ok"}));

    let r = send_model(&c, &s, demo_model()).await;
    assert_eq!(r.status(), 201);
    let first: Value = r.json().await.unwrap();
    assert_eq!(first["n_muscles"], 8);
    assert_eq!(first["muscles"][0], "flexor");
    // The same model with other key order and whitespace: same id, 200.
    let v: Value = serde_json::from_slice(&demo_model()).unwrap();
    let reordered = serde_json::to_vec(&v).unwrap();
    let r = send_model(&c, &s, reordered).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.json::<Value>().await.unwrap()["id"], first["id"]);

    let list: Value = get_json(&c, s.url("/v1/models")).await;
    assert_eq!(list["models"].as_array().unwrap().len(), 1);
    assert_eq!(list["models"][0]["n_dofs"], 4);
    let id = first["id"].as_str().unwrap();
    let got: Value = get_json(&c, s.url(&format!("/v1/models/{id}"))).await;
    assert_eq!(got["name"], "demo-leg-synthetic");
    assert_eq!(got["moment_arms"][0][1], -0.035);
    problem(c.get(s.url("/v1/models/m_nope")).send().await.unwrap(), 404).await;
}

/// The server's vectormap (default fast path) against an in-process computation
/// with clarabel for every LP: max force to 1e-7 relative, bounds to 1e-6.
async fn vectormap_job_end_to_end_matches_reference(backend: Backend) {
    use musclefeas::control::Control;
    use musclefeas::feasibility::{ActivationLimits, ForceProblem, SweepSpec, vectormap};
    use musclefeas::lp::clarabel::Clarabel;
    use musclefeas::sphere::Directions;

    let s = Server::on(backend, &[]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let req = json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 60}, "alphas": [0.5, 0.9, 1.0]});
    let job = post_job(&c, &s, &req).await;
    assert_eq!(job["kind"], "vectormap");
    let done = wait_job(&c, &s, job["id"].as_str().unwrap(), 120).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["progress"]["done"], done["progress"]["total"]);
    let r: Value = c
        .get(s.url(&format!("/v1/jobs/{}/result", job["id"].as_str().unwrap())))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(r["directions"].as_array().unwrap().len(), 60);
    assert_eq!(r["lat_deg"].as_array().unwrap().len(), 60);
    assert_eq!(r["alphas"], json!([0.5, 0.9, 1.0]));
    assert_eq!(r["bounds"].as_object().unwrap().len(), 31);
    assert!(
        r["provenance"]["params"].is_object() && r["provenance"]["service_version"].is_string()
    );

    let m = load_model("cat-birdy.json");
    let p = ForceProblem::new(&m, &ActivationLimits::default()).unwrap();
    let spec = SweepSpec {
        alphas: vec![0.5, 0.9, 1.0],
        muscles: (0..31).collect(),
    };
    let reference = vectormap(
        &p,
        &Directions::fibonacci(60),
        &spec,
        &|| Box::new(Clarabel::new()),
        &Control::new(),
    )
    .unwrap();
    let mut worst = (0.0f64, 0.0f64);
    for k in 0..60 {
        let f = r["max_force"][k].as_f64().unwrap();
        worst.0 = worst
            .0
            .max((f - reference.max_force[k]).abs() / reference.max_force[k]);
        for (mi, name) in reference.muscles.iter().enumerate() {
            for ai in 0..3 {
                for (upper, key) in [(false, "lower"), (true, "upper")] {
                    let got = r["bounds"][name][key][ai][k].as_f64().unwrap();
                    worst.1 = worst.1.max((got - reference.bound(upper, mi, ai)[k]).abs());
                }
            }
        }
    }
    println!(
        "service vs clarabel reference: max force rel err {:.2e}, bounds abs err {:.2e}",
        worst.0, worst.1
    );
    assert!(worst.0 < 1e-7 && worst.1 < 1e-6, "{worst:?}");
}

async fn identical_requests_share_one_job_and_the_cache(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let a = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 50}}),
    )
    .await;
    // Same computation spelled differently: explicit defaults, other key order, repeated alphas.
    let b = post_job(&c, &s, &json!({"directions": {"fibonacci": 50}, "alphas": [1.0, 0.5, 0.6, 0.7, 0.8, 0.9, 0.9],
        "model": model, "kind": "vectormap", "muscles": ["dorsiflexor", "flexor", "extensor", "adductor", "abductor", "knee_flexor", "knee_extensor", "plantarflexor"]})).await;
    assert_eq!(a["id"], b["id"]);
    let id = a["id"].as_str().unwrap();
    assert_eq!(wait_job(&c, &s, id, 60).await["status"], "succeeded");
    let again = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 50}}),
    )
    .await;
    assert_eq!(again["id"], a["id"]);
    assert_eq!(again["status"], "succeeded");
    assert_eq!(again["cached"], true);
    let jobs: Value = get_json(&c, s.url("/v1/jobs?status=succeeded")).await;
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 1);
    // A different computation is a different job.
    let other = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 51}}),
    )
    .await;
    assert_ne!(other["id"], a["id"]);
}

async fn results_narrow_and_download_as_csv_and_npy(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 40}}),
    )
    .await;
    let id = job["id"].as_str().unwrap();
    wait_job(&c, &s, id, 60).await;
    let full: Value = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    let narrow: Value = get_json(
        &c,
        s.url(&format!(
            "/v1/jobs/{id}/result?muscles=flexor,plantarflexor&alphas=0.9,1"
        )),
    )
    .await;
    let keys: Vec<&String> = narrow["bounds"].as_object().unwrap().keys().collect();
    assert_eq!(keys, ["flexor", "plantarflexor"]);
    assert_eq!(narrow["alphas"], json!([0.9, 1.0]));
    assert_eq!(
        narrow["bounds"]["flexor"]["lower"]
            .as_array()
            .unwrap()
            .len(),
        2
    );
    // The narrowed numbers are the full result's numbers.
    assert_eq!(
        narrow["bounds"]["flexor"]["upper"][1],
        full["bounds"]["flexor"]["upper"][5]
    );
    assert_eq!(
        narrow["activation_muscles"],
        json!(["flexor", "plantarflexor"])
    );
    assert_eq!(narrow["max_force"], full["max_force"]);

    let p = problem(
        c.get(s.url(&format!("/v1/jobs/{id}/result?muscles=sol")))
            .send()
            .await
            .unwrap(),
        422,
    )
    .await;
    assert_eq!(paths(&p), ["?muscles"]);
    let p = problem(
        c.get(s.url(&format!("/v1/jobs/{id}/result?alphas=0.55")))
            .send()
            .await
            .unwrap(),
        422,
    )
    .await;
    assert_eq!(paths(&p), ["?alphas"]);

    let csv = get_text(
        &c,
        s.url(&format!("/v1/jobs/{id}/result?format=csv&muscles=flexor")),
    )
    .await;
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 41);
    assert!(
        lines[0].starts_with("x,y,z,lat_deg,lon_deg,max_force,lower_flexor_0.5,upper_flexor_0.5"),
        "{}",
        lines[0]
    );
    let f0: f64 = lines[1].split(',').nth(5).unwrap().parse().unwrap();
    assert_eq!(f0, full["max_force"][0].as_f64().unwrap());

    let r = c
        .get(s.url(&format!("/v1/jobs/{id}/result?format=npy&muscles=flexor")))
        .send()
        .await
        .unwrap();
    // The names are the CSV's header (or the NPZ's `columns`), not a header line.
    assert!(r.headers().get("x-columns").is_none());
    let cols = lines[0].split(',').count();
    let npy = r.bytes().await.unwrap();
    assert_eq!(&npy[..6], b"\x93NUMPY");
    let hlen = u16::from_le_bytes([npy[8], npy[9]]) as usize;
    assert_eq!((10 + hlen) % 64, 0);
    assert_eq!(npy.len(), 10 + hlen + 40 * cols * 8);
    let x0 = f64::from_le_bytes(
        npy[10 + hlen + 5 * 8..10 + hlen + 6 * 8]
            .try_into()
            .unwrap(),
    );
    assert_eq!(x0, f0);
}

async fn bad_input_gets_problem_json_naming_the_field(backend: Backend) {
    let s = Server::on(backend, &["--max-body-bytes", "200000"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let post = |path: &str, ct: &str, body: Vec<u8>| {
        c.post(s.url(path))
            .header("content-type", ct.to_string())
            .body(body)
            .send()
    };

    let p = problem(
        post("/v1/models", "application/json", b"{\"name\": ".to_vec())
            .await
            .unwrap(),
        400,
    )
    .await;
    assert!(
        p["detail"].as_str().unwrap().contains("malformed JSON"),
        "{p}"
    );
    problem(
        post("/v1/models", "text/plain", demo_model())
            .await
            .unwrap(),
        415,
    )
    .await;
    let mut v: Value = serde_json::from_slice(&demo_model()).unwrap();
    v["moment_arms"][1] = json!([0.1, 0.2]);
    v["muscles"][2]["max_isometric_force"] = json!("strong");
    v["endpoint_jacobian"][0][0] = json!(null);
    let p = problem(
        post(
            "/v1/models",
            "application/json",
            serde_json::to_vec(&v).unwrap(),
        )
        .await
        .unwrap(),
        422,
    )
    .await;
    let ps = paths(&p);
    for want in [
        "/moment_arms/1",
        "/muscles/2/max_isometric_force",
        "/endpoint_jacobian/0/0",
    ] {
        assert!(ps.iter().any(|x| x == want), "{want} not in {ps:?}");
    }
    problem(
        post("/v1/models", "application/json", b"{\"a\": NaN}".to_vec())
            .await
            .unwrap(),
        400,
    )
    .await;
    // The server closes a connection whose body it refused unread: use a client of
    // its own, so the pooled connection of `c` is not the one closed.
    let big = vec![b' '; 300_000];
    let p = problem(
        client()
            .post(s.url("/v1/models"))
            .header("content-type", "application/json")
            .body(big)
            .send()
            .await
            .unwrap(),
        413,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("200000"), "{p}");

    let job = |body: Value| c.post(s.url("/v1/jobs")).json(&body).send();
    let cases = [
        (
            json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": -5}}),
            "/directions/fibonacci",
        ),
        (
            json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 1_000_000_000u64}}),
            "/directions/fibonacci",
        ),
        (
            json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": "many"}}),
            "/directions/fibonacci",
        ),
        (
            json!({"kind": "vectormap", "model": model, "directions": {"points": [[1, 0]]}}),
            "/directions/points/0",
        ),
        (
            json!({"kind": "vectormap", "model": model, "directions": {"points": [[0, 0, 0]]}}),
            "/directions/points/0",
        ),
        (
            json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 10}, "alphas": [0, 0.5]}),
            "/alphas/0",
        ),
        (
            json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 10}, "alphas": [1.5]}),
            "/alphas/0",
        ),
        (
            json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 10}, "muscles": ["sol"]}),
            "/muscles/0",
        ),
        (
            json!({"kind": "vectormap", "model": "m_missing", "directions": {"fibonacci": 10}}),
            "/model",
        ),
        (json!({"kind": "vectormap", "model": model}), "/directions"),
        (json!({"kind": "teleport", "model": model}), "/kind"),
        (json!({"model": model}), "/kind"),
        (
            json!({"kind": "vectormap_stats", "models": [model], "directions": {"fibonacci": 10}}),
            "/models",
        ),
        (
            json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 10}, "activation_limits": {"flexor": [0.5, 0.2]}}),
            "/activation_limits/flexor",
        ),
        // Job size: 200,000 x (1 + 2 x 100 x 8) LPs is over the limit.
        (
            json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 200000},
                "alphas": (1..=100).map(|i| i as f64 / 100.0).collect::<Vec<_>>()}),
            "/directions",
        ),
    ];
    for (body, path) in cases {
        let p = problem(job(body.clone()).await.unwrap(), 422).await;
        assert!(
            paths(&p).iter().any(|x| x == path),
            "{body}: wanted {path}, got {p}"
        );
    }
    problem(
        c.get(s.url("/v1/jobs/j_unknown")).send().await.unwrap(),
        404,
    )
    .await;
    problem(
        c.get(s.url("/v1/jobs/j_unknown/result"))
            .send()
            .await
            .unwrap(),
        404,
    )
    .await;
    problem(
        c.delete(s.url("/v1/jobs/j_unknown")).send().await.unwrap(),
        404,
    )
    .await;
    problem(c.put(s.url("/v1/models")).send().await.unwrap(), 405).await;
    problem(c.get(s.url("/v2/nothing")).send().await.unwrap(), 404).await;
    let p = problem(
        c.get(s.url("/v1/jobs?status=sleeping"))
            .send()
            .await
            .unwrap(),
        422,
    )
    .await;
    assert_eq!(paths(&p), ["?status"]);

    // Still healthy, earlier data intact.
    assert_eq!(c.get(s.url("/healthz")).send().await.unwrap().status(), 200);
    let list: Value = get_json(&c, s.url("/v1/models")).await;
    assert_eq!(list["models"][0]["id"], model);
}

/// A long reference-solver sweep on a cat.
fn long_job(model: &str, dirs: usize) -> Value {
    json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": dirs}, "solver": "reference"})
}

/// Waits until the job runs and has progress (60 s at most: generous for a loaded
/// 2-core CI machine that runs the other tests' servers at the same time).
async fn wait_running(c: &reqwest::Client, s: &Server, id: &str) -> Value {
    let running =
        |v: &Value| v["status"] == "running" && v["progress"]["done"].as_u64().unwrap() > 0;
    poll_job(c, s, id, 60, running)
        .await
        .unwrap_or_else(|| panic!("job {id} never ran"))
}

async fn cancel_stops_a_running_sweep_promptly(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let job = post_job(&c, &s, &long_job(&model, 5000)).await;
    let id = job["id"].as_str().unwrap();
    wait_running(&c, &s, id).await;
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
    // The computation stops: a fresh job gets the workers within about a second.
    let demo = post_model(&c, &s, demo_model()).await;
    let quick = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": demo, "directions": {"fibonacci": 5}, "alphas": [1]}),
    )
    .await;
    let done = wait_job(&c, &s, quick["id"].as_str().unwrap(), 30).await;
    assert_eq!(done["status"], "succeeded");
    println!(
        "cancel to next job done: {:.2} s",
        t.elapsed().as_secs_f64()
    );
    assert!(t.elapsed().as_secs_f64() < 5.0);
    problem(
        c.get(s.url(&format!("/v1/jobs/{id}/result")))
            .send()
            .await
            .unwrap(),
        409,
    )
    .await;
    // Re-submitting a cancelled job runs it again.
    let again = post_job(&c, &s, &long_job(&model, 5000)).await;
    assert_eq!(again["id"], job["id"]);
    assert!(
        again["status"] == "queued" || again["status"] == "running",
        "{again}"
    );
}

fn numbers(r: &Value) -> Value {
    json!({"max_force": r["max_force"], "bounds": r["bounds"], "activation_at_max": r["activation_at_max"]})
}

/// kill -9 during a running job; a new process on the same database finishes it
/// with the numbers of an uninterrupted run (the command line, same code path):
/// on SQLite at once (the new process owns the file), on PostgreSQL when the dead
/// process's lease (3 s here) has expired.
async fn a_job_survives_kill_9_and_completes_with_the_same_numbers(backend: Backend) {
    let s = Server::on(backend, &["--lease-s", "3"]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let job = post_job(&c, &s, &long_job(&model, 120)).await;
    let id = job["id"].as_str().unwrap().to_string();
    wait_running(&c, &s, &id).await;
    let s = s.restart(); // kill -9, then start again on the same database
    let done = wait_job(&c, &s, &id, 300).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempts"], 2);
    let r: Value = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;

    let cli = cli_vectormap(
        "cat-birdy.json",
        &["--fibonacci", "120", "--solver", "reference"],
    );
    assert_eq!(numbers(&r), numbers(&cli));
    // Finished results survive a restart too.
    let s = s.restart();
    let again: Value = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    assert_eq!(numbers(&again), numbers(&r));
}

async fn sigterm_requeues_the_running_job(backend: Backend) {
    let mut s = Server::on(backend, &[]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-nikey.json")).await;
    let job = post_job(&c, &s, &long_job(&model, 3000)).await;
    let id = job["id"].as_str().unwrap().to_string();
    wait_running(&c, &s, &id).await;
    let t = std::time::Instant::now();
    assert!(s.terminate().success());
    assert!(
        t.elapsed().as_secs_f64() < 10.0,
        "graceful shutdown took {:?}",
        t.elapsed()
    );
    let s = s.restart();
    let v = wait_running(&c, &s, &id).await;
    assert_eq!(v["attempts"], 2);
}

async fn a_full_queue_answers_429_with_retry_after(backend: Backend) {
    let s = Server::on(backend, &["--workers", "1", "--max-queued-jobs", "1"]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-russl.json")).await;
    let running = post_job(&c, &s, &long_job(&model, 3000)).await;
    wait_running(&c, &s, running["id"].as_str().unwrap()).await;
    post_job(&c, &s, &long_job(&model, 3001)).await;
    let r = send_job(&c, &s, &long_job(&model, 3002)).await;
    assert_eq!(r.headers()["retry-after"], "5");
    problem(r, 429).await;
    // Joining an existing job is not refused.
    post_job(&c, &s, &long_job(&model, 3001)).await;
}

async fn many_clients_submit_and_poll_concurrently(backend: Backend) {
    let s = std::sync::Arc::new(Server::on(backend, &[]));
    let c = client();
    let mut tasks = vec![];
    for i in 0..24 {
        let (s, c) = (s.clone(), c.clone());
        tasks.push(tokio::spawn(async move {
            let model = post_model(&c, &s, demo_model()).await;
            let job = post_job(&c, &s, &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 30 + i % 3}})).await;
            let id = job["id"].as_str().unwrap().to_string();
            let done = wait_job(&c, &s, &id, 120).await;
            assert_eq!(done["status"], "succeeded");
            // All 24 read at once while the server serves 16 (--max-result-reads):
            // a refused read is a 429 with Retry-After, which a client honours.
            let url = s.url(&format!("/v1/jobs/{id}/result"));
            let mut r = c.get(url.clone()).send().await.unwrap();
            for _ in 0..30 {
                if r.status() != 429 {
                    break;
                }
                let wait: u64 = r.headers()["retry-after"].to_str().unwrap().parse().unwrap();
                tokio::time::sleep(std::time::Duration::from_secs(wait)).await;
                r = c.get(url.clone()).send().await.unwrap();
            }
            assert_eq!(r.status(), 200);
            id
        }));
    }
    let mut ids = vec![];
    for t in tasks {
        ids.push(t.await.unwrap());
    }
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 3);
    let jobs: Value = get_json(&c, s.url("/v1/jobs")).await;
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 3);
}

/// The committed spec (openapi/openapi.json) is what the server serves.
/// Regenerate with `UPDATE_OPENAPI=1 cargo test --release --test integration api::openapi`.
#[tokio::test]
async fn openapi_spec_matches_the_committed_one() {
    let s = Server::start(&[]);
    let served: Value = client()
        .get(s.url("/openapi.json"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert!(served["openapi"].as_str().unwrap().starts_with("3.1"));
    for route in [
        "/healthz",
        "/v1/models",
        "/v1/models/{id}",
        "/v1/jobs",
        "/v1/jobs/{id}",
        "/v1/jobs/{id}/result",
        "/v1/workers",
    ] {
        assert!(
            served["paths"][route].is_object(),
            "{route} missing from the spec"
        );
    }
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("openapi/openapi.json");
    if std::env::var_os("UPDATE_OPENAPI").is_some() {
        std::fs::write(&path, serde_json::to_string_pretty(&served).unwrap() + "\n").unwrap();
    }
    let committed: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(
        served, committed,
        "the API changed: regenerate openapi/openapi.json (see the doc comment) and review the diff"
    );
}

/// Every schema of the committed spec says something: no `{}` (any value) for
/// a request body, a response, a property, an item or a component.
#[test]
fn openapi_spec_has_no_empty_schema() {
    fn walk(v: &Value, at: &str, is_schema: bool, empty: &mut Vec<String>) {
        match v {
            Value::Object(o) => {
                if is_schema && o.is_empty() {
                    empty.push(at.to_string());
                }
                for (k, x) in o {
                    let here = format!("{at}/{k}");
                    match k.as_str() {
                        "schema" | "items" | "additionalProperties" | "not" => {
                            walk(x, &here, true, empty)
                        }
                        "properties" | "schemas" => {
                            for (name, s) in x.as_object().into_iter().flatten() {
                                walk(s, &format!("{here}/{name}"), true, empty);
                            }
                        }
                        "oneOf" | "anyOf" | "allOf" | "prefixItems" => {
                            for (i, s) in x.as_array().into_iter().flatten().enumerate() {
                                walk(s, &format!("{here}/{i}"), true, empty);
                            }
                        }
                        _ => walk(x, &here, false, empty),
                    }
                }
            }
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    walk(x, &format!("{at}/{i}"), false, empty);
                }
            }
            _ => {}
        }
    }
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("openapi/openapi.json");
    let spec: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let mut empty = vec![];
    walk(&spec, "", false, &mut empty);
    assert!(
        empty.is_empty(),
        "empty schemas in openapi/openapi.json: {empty:#?}"
    );
    // The walk finds them: the same spec with one response's schema emptied fails.
    let mut broken = spec.clone();
    broken["paths"]["/healthz"]["get"]["responses"]["200"]["content"]["application/json"]["schema"] =
        json!({});
    let mut found = vec![];
    walk(&broken, "", false, &mut found);
    assert_eq!(
        found,
        [
            "/paths/~1healthz/get/responses/200/content/application~1json/schema"
                .replace("~1", "/")
        ]
    );
}

/// The polytope, force Monte Carlo and optimum kinds over HTTP, checked against
/// the vectormap of the same model (a different LP formulation).
async fn polytope_monte_carlo_and_optimum_jobs_agree_with_the_vectormap(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let run = |body: Value| {
        let (c, s) = (&c, &s);
        async move {
            let job = post_job(c, s, &body).await;
            let id = job["id"].as_str().unwrap().to_string();
            let done = wait_job(c, s, &id, 120).await;
            assert_eq!(done["status"], "succeeded", "{done}");
            c.get(s.url(&format!("/v1/jobs/{id}/result")))
                .send()
                .await
                .unwrap()
                .json::<Value>()
                .await
                .unwrap()
        }
    };
    let vm = run(json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 64}, "alphas": [0.5]})).await;
    let poly = run(json!({"kind": "polytope", "model": model})).await;
    assert!(poly["volume"].as_f64().unwrap() > 0.0);
    // The command line gives the same polytope (same validation, engine and rendering).
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .args([
            "polytope",
            "--model",
            concat!(env!("CARGO_MANIFEST_DIR"), "/examples/demo-leg.json"),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cli: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(cli["volume"], poly["volume"]);
    assert_eq!(cli["vertices"], poly["vertices"]);
    // Every vectormap force c(d) d lies in the polytope, so its farthest vertex is
    // at least as far as the largest max force found.
    let far = poly["vertices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            (0..3)
                .map(|i| v[i].as_f64().unwrap().powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.0, f64::max);
    let best = vm["max_force"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .fold(0.0, f64::max);
    assert!(
        far >= best * (1.0 - 1e-7),
        "polytope reach {far} < vectormap max {best}"
    );

    let mc = run(
        json!({"kind": "force_monte_carlo", "model": model, "directions": {"fibonacci": 64},
                        "iterations": 5, "moment_arm_spread": 0.25, "seed": 7}),
    )
    .await;
    for k in 0..64 {
        let (a, b) = (
            mc["nominal"][k].as_f64().unwrap(),
            vm["max_force"][k].as_f64().unwrap(),
        );
        assert!(
            (a - b).abs() <= 1e-7 * b.max(1.0),
            "direction {k}: MC nominal {a} vs vectormap {b}"
        );
    }

    let d = &vm["directions"][3];
    let opt = run(json!({"kind": "optimum", "model": model, "direction": d, "alpha": 0.5})).await;
    for (j, name) in vm["activation_muscles"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        let a = opt["activation"][j].as_f64().unwrap();
        let lo = vm["bounds"][name.as_str().unwrap()]["lower"][0][3]
            .as_f64()
            .unwrap();
        let hi = vm["bounds"][name.as_str().unwrap()]["upper"][0][3]
            .as_f64()
            .unwrap();
        assert!(
            lo - 1e-6 <= a && a <= hi + 1e-6,
            "{name}: optimum {a} outside [{lo}, {hi}]"
        );
    }
}

/// `"alphas": "exact"`: each muscle's bounds as piecewise-linear curves over alpha.
/// Checked against the sampled bounds of the same job (separate LPs at each alpha),
/// and for the convexity of min a_j (concavity of max a_j) in alpha.
#[tokio::test]
async fn exact_bound_curves_agree_with_sampled_bounds() {
    let s = Server::start(&[]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 40},
        "alphas": "exact", "alpha_min": 0.5}),
    )
    .await;
    let id = job["id"].as_str().unwrap();
    assert_eq!(wait_job(&c, &s, id, 120).await["status"], "succeeded");
    let r: Value = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    assert_eq!(r["alphas"], json!([0.5, 0.6, 0.7, 0.8, 0.9, 1.0]));
    assert_eq!(r["curve_failures"], 0);
    let lerp = |curve: &Vec<Value>, a: f64| -> f64 {
        let pts: Vec<(f64, f64)> = curve
            .iter()
            .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
            .collect();
        let k = pts.iter().position(|p| p.0 >= a - 1e-12).unwrap();
        if k == 0 || (pts[k].0 - a).abs() < 1e-12 {
            return pts[k].1;
        }
        let ((a0, v0), (a1, v1)) = (pts[k - 1], pts[k]);
        v0 + (v1 - v0) * (a - a0) / (a1 - a0)
    };
    let (mut worst, mut pieces, mut curves) = (0.0f64, 0usize, 0usize);
    for (name, b) in r["bounds"].as_object().unwrap() {
        for (key, sign) in [("lower", 1.0), ("upper", -1.0)] {
            for k in 0..40 {
                let curve = b[format!("{key}_curve")][k].as_array().unwrap();
                assert!(!curve.is_empty(), "{name} {key} {k}");
                assert!((curve[0][0].as_f64().unwrap() - 0.5).abs() < 1e-12);
                assert!((curve.last().unwrap()[0].as_f64().unwrap() - 1.0).abs() < 1e-9);
                pieces += curve.len() - 1;
                curves += 1;
                // The sampled bounds are solved at alpha (1 - 1e-9); the curves are
                // exact up to alpha = 1, so compare them where the LPs were solved.
                for (ai, a) in [0.5, 0.6, 0.7, 0.8, 0.9, 1.0].iter().enumerate() {
                    let sampled = b[key][ai][k].as_f64().unwrap();
                    worst = worst.max((lerp(curve, a * (1.0 - 1e-9)) - sampled).abs());
                }
                // Slopes of sign * curve are non-decreasing (convex min, concave max).
                let slopes: Vec<f64> = curve
                    .windows(2)
                    .map(|w| {
                        let (a0, v0, a1, v1) = (
                            w[0][0].as_f64().unwrap(),
                            w[0][1].as_f64().unwrap(),
                            w[1][0].as_f64().unwrap(),
                            w[1][1].as_f64().unwrap(),
                        );
                        sign * (v1 - v0) / (a1 - a0)
                    })
                    .collect();
                for w in slopes.windows(2) {
                    assert!(
                        w[1] >= w[0] - 1e-5 * (1.0 + w[0].abs()),
                        "{name} {key} {k}: slopes {slopes:?}"
                    );
                }
            }
        }
    }
    println!(
        "exact curves: {curves} curves, {:.2} pieces each; worst gap to sampled LP bounds {worst:.2e}",
        pieces as f64 / curves as f64
    );
    assert!(worst < 1e-7, "{worst}");
}

on_both_backends!(
    health_and_models_are_content_addressed,
    vectormap_job_end_to_end_matches_reference,
    identical_requests_share_one_job_and_the_cache,
    results_narrow_and_download_as_csv_and_npy,
    bad_input_gets_problem_json_naming_the_field,
    cancel_stops_a_running_sweep_promptly,
    a_job_survives_kill_9_and_completes_with_the_same_numbers,
    sigterm_requeues_the_running_job,
    a_full_queue_answers_429_with_retry_after,
    many_clients_submit_and_poll_concurrently,
    polytope_monte_carlo_and_optimum_jobs_agree_with_the_vectormap,
    waiting_answers_when_the_job_ends,
);

/// `GET /v1/jobs/{id}?wait=S` is a long poll: it answers with the finished job
/// (not a running one) when the job ends within S seconds, at once for a job
/// already finished, and refuses waits outside [0, 30] s naming `?wait`.
async fn waiting_answers_when_the_job_ends(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let body = json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 20000}});
    let id = submit(&c, &s, &body).await;
    let v = get_json(&c, s.url(&format!("/v1/jobs/{id}?wait=30"))).await;
    assert_eq!(v["status"], "succeeded", "{v}");
    let t = std::time::Instant::now();
    let v = get_json(&c, s.url(&format!("/v1/jobs/{id}?wait=30"))).await;
    assert_eq!(v["status"], "succeeded", "{v}");
    assert!(
        t.elapsed().as_secs_f64() < 10.0,
        "a finished job waited {:?}",
        t.elapsed()
    );
    for bad in ["-1", "30.5", "NaN", "inf", "soon"] {
        let r = c
            .get(s.url(&format!("/v1/jobs/{id}?wait={bad}")))
            .send()
            .await
            .unwrap();
        let p = problem(r, 422).await;
        assert_eq!(paths(&p), ["?wait"], "wait={bad}: {p}");
    }
}

/// With the job run by another process (an API process without workers and a
/// `musclefeas worker` on the same PostgreSQL database), a wait ends when the
/// wait is over while nothing runs the job, and when the other process
/// finishes it.
#[tokio::test]
async fn waiting_sees_a_job_finished_by_another_process() {
    let db = PgDb::create();
    let api = Server::start_pg(&db, &["--workers", "0"]);
    let c = client();
    let model = post_model(&c, &api, model_bytes("cat-birdy.json")).await;
    let body = json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 2000}});
    let id = submit(&c, &api, &body).await;
    let t = std::time::Instant::now();
    let v = get_json(&c, api.url(&format!("/v1/jobs/{id}?wait=0.5"))).await;
    assert_eq!(v["status"], "queued", "{v}");
    assert!(
        t.elapsed().as_secs_f64() >= 0.5,
        "answered after {:?}",
        t.elapsed()
    );
    let _worker = Worker::start(&db, &[]);
    let v = get_json(&c, api.url(&format!("/v1/jobs/{id}?wait=30"))).await;
    assert_eq!(v["status"], "succeeded", "{v}");
}
