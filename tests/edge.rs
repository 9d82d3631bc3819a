//! The HTTP edge of a real server: every extractor rejection as problem+json
//! naming the parameter, empty bodies, cache headers of user data, one log line
//! per request, and browsers on loopback (foreign Host, foreign Origin).

use crate::common;

use common::*;
use serde_json::{Value, json};

/// A finished 8-direction vectormap of the demo model; returns its id.
async fn small_job(c: &reqwest::Client, s: &Server) -> String {
    let model = post_model(c, s, demo_model()).await;
    let job = post_job(
        c,
        s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 8}, "alphas": [1.0]}),
    )
    .await;
    let id = job["id"].as_str().unwrap().to_string();
    assert_eq!(wait_job(c, s, &id, 60).await["status"], "succeeded");
    id
}

#[tokio::test]
async fn every_extractor_rejection_is_problem_json_naming_the_parameter() {
    let s = Server::start(&[]);
    let c = client();
    let id = small_job(&c, &s).await;

    // Query strings: a duplicate parameter, a negative count, a duplicate format.
    for (path, named) in [
        (
            format!("/v1/jobs/{id}/figures/max_force.png?width=200&width=300"),
            "?width",
        ),
        ("/v1/jobs?limit=-1".to_string(), "?limit"),
        (
            format!("/v1/jobs/{id}/result?format=csv&format=npy"),
            "?format",
        ),
    ] {
        let p = problem(c.get(s.url(&path)).send().await.unwrap(), 422).await;
        assert_eq!(paths(&p), vec![named.to_string()], "{path}: {p}");
        assert!(
            p["detail"].as_str().unwrap().starts_with(named),
            "{path}: {p}"
        );
    }

    // Path segments that do not decode to UTF-8.
    for path in [
        "/v1/jobs/%FF",
        "/v1/models/%C3%28",
        "/v1/jobs/%FF/figures/max_force.png",
        "/assets/%FF",
    ] {
        let p = problem(c.get(s.url(path)).send().await.unwrap(), 422).await;
        let named = paths(&p);
        assert!(
            named.len() == 1 && named[0].starts_with('{') && named[0].ends_with('}'),
            "{path}: {p}"
        );
    }

    // Empty bodies: said so, not "malformed JSON at line 1 column 0".
    for (path, ct) in [
        ("/v1/models", "application/json"),
        ("/v1/jobs", "application/json"),
        ("/v1/motions", "application/json"),
        ("/v1/motions", "text/plain"),
        ("/v1/tokens", "application/json"),
    ] {
        let r = c
            .post(s.url(path))
            .header("content-type", ct)
            .send()
            .await
            .unwrap();
        let p = problem(r, 400).await;
        assert_eq!(p["detail"], "the request body is empty", "{path} {ct}");
    }
}

#[tokio::test]
async fn results_and_figures_are_kept_by_no_cache() {
    let s = Server::start(&[]);
    let c = client();
    let id = small_job(&c, &s).await;
    for path in [
        format!("/v1/jobs/{id}/figures/max_force.png?width=200"),
        format!("/v1/jobs/{id}/figures/max_force.svg"),
        format!("/v1/jobs/{id}/result"),
        format!("/v1/jobs/{id}/result?format=npy"),
    ] {
        let r = c.get(s.url(&path)).send().await.unwrap();
        assert_eq!(r.status(), 200, "{path}");
        assert_eq!(r.headers()["cache-control"], "no-store", "{path}");
    }
    // The dashboard's own files are revalidated, not forbidden to caches.
    let r = c.get(s.url("/")).send().await.unwrap();
    assert_eq!(r.headers()["cache-control"], "no-cache");
}

/// The log lines of a server that carry `request_id=<id>`.
fn lines_of(log: &Log, id: &str) -> Vec<String> {
    let want = format!("request_id={id}");
    log.lock()
        .unwrap()
        .lines()
        .filter(|l| l.contains(&want))
        .map(String::from)
        .collect()
}

#[tokio::test]
async fn every_request_is_logged_once_with_its_request_id_and_never_its_token() {
    let s = Server::start(&[]);
    let secret = create_token(&s, "ann", "submit");
    let c = client_with_token(&secret);
    // Let the server notice the token (it asks the database at most every second).
    tokio::time::sleep(std::time::Duration::from_millis(1100)).await;
    let anonymous = client();
    let mut seen = vec![];
    for (r, status) in [
        (c.get(s.url("/v1/models/m_nope")).send().await.unwrap(), 404),
        (
            c.post(s.url("/v1/jobs"))
                .json(&json!({"kind": "nope"}))
                .send()
                .await
                .unwrap(),
            422,
        ),
        (c.get(s.url("/v1/jobs?limit=-1")).send().await.unwrap(), 422),
        (anonymous.get(s.url("/v1/jobs")).send().await.unwrap(), 401),
        (c.get(s.url("/healthz")).send().await.unwrap(), 200),
        (c.get(s.url("/v1/me")).send().await.unwrap(), 200),
    ] {
        assert_eq!(r.status().as_u16(), status);
        let id = r.headers()["x-request-id"].to_str().unwrap().to_string();
        seen.push((id, status));
    }
    tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    for (id, status) in &seen {
        let lines = lines_of(&s.log, id);
        let finished: Vec<&String> = lines
            .iter()
            .filter(|l| l.contains(&format!("status={status}")))
            .collect();
        assert_eq!(finished.len(), 1, "request {id}: {lines:?}");
        assert!(
            finished[0].contains("method=")
                && finished[0].contains("uri=/")
                && finished[0].contains("ms="),
            "{}",
            finished[0]
        );
    }
    let log = s.log.lock().unwrap().clone();
    assert!(!log.contains(&secret), "the log holds the token");
    assert!(
        !log.contains("Bearer"),
        "the log holds an Authorization header"
    );
    assert!(!log.contains("limit=-1"), "the log holds a query string");
}

async fn motions(c: &reqwest::Client, s: &Server) -> usize {
    get_json(c, s.url("/v1/motions")).await["motions"]
        .as_array()
        .unwrap()
        .len()
}

#[tokio::test]
async fn a_loopback_service_refuses_foreign_hosts_and_foreign_origins() {
    let s = Server::start(&["--cors-origins", "http://dash.example"]);
    let c = client();
    let port = s.base.rsplit(':').next().unwrap().to_string();
    let motion = std::fs::read(
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples/demo-motion.json"),
    )
    .unwrap();
    let post_motion = |extra: &[(&'static str, String)]| {
        let mut r = c
            .post(s.url("/v1/motions"))
            .header("content-type", "application/json")
            .body(motion.clone());
        for (k, v) in extra {
            r = r.header(*k, v.clone());
        }
        r.send()
    };

    // DNS rebinding: a hostile name resolving to 127.0.0.1 reads nothing.
    for host in [
        format!("evil.example:{port}"),
        "127.0.0.1.evil.example".into(),
    ] {
        for path in ["/v1/jobs", "/", "/healthz"] {
            let r = c
                .get(s.url(path))
                .header("host", host.clone())
                .send()
                .await
                .unwrap();
            let p = problem(r, 403).await;
            assert!(p["detail"].as_str().unwrap().contains("Host"), "{p}");
        }
    }
    for host in [format!("localhost:{port}"), format!("127.0.0.1:{port}")] {
        let r = c
            .get(s.url("/v1/jobs"))
            .header("host", host.clone())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{host}");
    }

    // A page elsewhere posting text/plain (no preflight) stores nothing.
    let foreign = [
        vec![("origin", "http://evil.example".to_string())],
        vec![("origin", "null".to_string())],
        vec![("origin", "http://127.0.0.1:1".to_string())],
        vec![("sec-fetch-site", "cross-site".to_string())],
    ];
    for headers in &foreign {
        let r = c
            .post(s.url("/v1/motions"))
            .header("content-type", "text/plain")
            .headers(
                headers
                    .iter()
                    .map(|(k, v)| (k.parse().unwrap(), v.parse().unwrap()))
                    .collect(),
            )
            .body("name x\nendheader\ntime\tq\n0\t1\n1\t2\n")
            .send()
            .await
            .unwrap();
        problem(r, 403).await;
        let r = post_motion(headers).await.unwrap();
        problem(r, 403).await;
    }
    assert_eq!(motions(&c, &s).await, 0);
    // Reading with a foreign Origin is harmless (CORS decides what the page sees).
    let r = c
        .get(s.url("/v1/motions"))
        .header("origin", "http://evil.example")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);

    // The service's own pages, the CORS-allowed dashboard and non-browser clients write.
    let r = post_motion(&[
        ("origin", s.base.clone()),
        ("sec-fetch-site", "same-origin".into()),
    ])
    .await
    .unwrap();
    assert_eq!(r.status(), 201);
    let r = post_motion(&[
        ("origin", "http://dash.example".into()),
        ("sec-fetch-site", "cross-site".into()),
    ])
    .await
    .unwrap();
    assert_eq!(r.status(), 200);
    let r = post_motion(&[]).await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(motions(&c, &s).await, 1);
}

#[tokio::test]
async fn allowed_hosts_are_configurable() {
    let s = Server::start(&["--allowed-hosts", "lab.example"]);
    let c = client();
    let ok = c
        .get(s.url("/healthz"))
        .header("host", "lab.example")
        .send()
        .await
        .unwrap();
    assert_eq!(ok.status(), 200);
    let r = c.get(s.url("/healthz")).send().await.unwrap();
    problem(r, 403).await;

    let any = Server::start(&["--allowed-hosts", "*"]);
    let r = c
        .get(any.url("/healthz"))
        .header("host", "whatever.example")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["status"], "ok");
}
