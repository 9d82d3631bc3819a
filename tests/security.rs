//! Security headers on every response of a real server: successes, problem+json
//! errors, unknown routes, wrong methods, CSV downloads and CORS preflights.

use crate::common;

use common::*;
use serde_json::json;

/// Asserts the headers every response carries; `no_store`: API data, not an asset.
fn assert_secure(r: &reqwest::Response, what: &str) {
    let h = r.headers();
    let get = |name: &str| {
        h.get(name)
            .unwrap_or_else(|| panic!("{what}: no {name} header"))
            .to_str()
            .unwrap()
            .to_string()
    };
    assert_eq!(get("x-content-type-options"), "nosniff", "{what}");
    assert_eq!(get("referrer-policy"), "no-referrer", "{what}");
    assert_eq!(get("x-frame-options"), "DENY", "{what}");
    let csp = get("content-security-policy");
    for directive in [
        "default-src 'none'",
        "script-src 'self'",
        "frame-ancestors 'none'",
        "object-src 'none'",
        "base-uri 'none'",
    ] {
        assert!(
            csp.contains(directive),
            "{what}: CSP {csp:?} lacks {directive}"
        );
    }
    // Scripts: same origin only (inline style attributes are allowed; they cannot run code).
    let script = csp
        .split(';')
        .map(str::trim)
        .find(|d| d.starts_with("script-src"))
        .unwrap();
    assert!(
        !script.contains("unsafe") && !csp.contains("unsafe-eval") && !csp.contains('*'),
        "{csp}"
    );
    assert_eq!(get("cache-control"), "no-store", "{what}");
}

#[tokio::test]
async fn every_response_carries_the_security_headers() {
    let s = Server::start(&["--cors-origins", "http://127.0.0.1:9999"]);
    let c = client();

    let r = c.get(s.url("/healthz")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_secure(&r, "GET /healthz");

    let r = c.get(s.url("/openapi.json")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_secure(&r, "GET /openapi.json");

    let r = send_model(&c, &s, demo_model()).await;
    assert_eq!(r.status(), 201);
    assert_secure(&r, "POST /v1/models");
    let model = r.json::<serde_json::Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();

    // Errors: problem+json from a handler, the router's fallbacks, bad media types.
    let r = c.get(s.url("/v1/models/m_nope")).send().await.unwrap();
    assert_eq!(r.status(), 404);
    assert_secure(&r, "GET unknown model");
    let r = c.get(s.url("/no/such/route")).send().await.unwrap();
    assert_eq!(r.status(), 404);
    assert_secure(&r, "unknown route");
    let r = c.put(s.url("/v1/models")).send().await.unwrap();
    assert_eq!(r.status(), 405);
    assert_secure(&r, "wrong method");
    let r = c
        .post(s.url("/v1/jobs"))
        .header("content-type", "text/plain")
        .body("x")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 415);
    assert_secure(&r, "not JSON");

    // A finished job's result as JSON and as a CSV download.
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 8}, "alphas": [1.0]}),
    )
    .await;
    let id = job["id"].as_str().unwrap();
    wait_job(&c, &s, id, 60).await;
    let r = c
        .get(s.url(&format!("/v1/jobs/{id}")))
        .send()
        .await
        .unwrap();
    assert_secure(&r, "GET job");
    let r = c
        .get(s.url(&format!("/v1/jobs/{id}/result?format=csv")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_secure(&r, "GET result as CSV");

    // A CORS preflight, answered by the CORS layer before any handler.
    let r = c
        .request(reqwest::Method::OPTIONS, s.url("/v1/jobs"))
        .header("origin", "http://127.0.0.1:9999")
        .header("access-control-request-method", "POST")
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success(), "{}", r.status());
    assert_secure(&r, "CORS preflight");
}
