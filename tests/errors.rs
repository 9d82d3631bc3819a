//! Error hygiene over HTTP: a database failure is answered with a generic
//! problem naming the request id (no database text), and its detail is in the
//! server's log under that id; malformed JSON is a 400, invalid fields a 422.
//! (A panicking handler is tested at unit level, `api::error::tests`: the
//! release server has no route that panics.)

use crate::common;

use common::*;
use serde_json::Value;
use sqlx::Connection;

/// The jobs table renamed under a running server (a broken database): every
/// route that reads it answers 500 with only the request id.
#[tokio::test]
async fn a_database_error_reaches_the_log_not_the_client() {
    let s = Server::start(&[]);
    let c = client();
    post_model(&c, &s, demo_model()).await;
    let mut db = sqlx::SqliteConnection::connect(&format!("sqlite://{}", s.database))
        .await
        .unwrap();
    sqlx::query("ALTER TABLE jobs RENAME TO jobs_elsewhere")
        .execute(&mut db)
        .await
        .unwrap();
    for path in ["/v1/jobs", "/v1/jobs/j_nope"] {
        let r = c.get(s.url(path)).send().await.unwrap();
        let id = r.headers()["x-request-id"].to_str().unwrap().to_string();
        let p = problem(r, 500).await;
        assert_eq!(p["request_id"], Value::String(id.clone()), "{path}: {p}");
        assert_eq!(p["type"], "/problems/internal");
        let text = p.to_string();
        assert!(
            !text.contains("jobs") && !text.contains("table") && !text.contains("database"),
            "{path}: database text reached the client: {text}"
        );
        let logged = wait_log(&s.log, 10, |log| {
            log.lines()
                .any(|l| l.contains(&id) && l.contains("no such table: jobs"))
        })
        .await;
        assert!(
            logged.is_some(),
            "{path}: no log line with the request id {id} and the database's error in 10 s:\n{}",
            s.log.lock().unwrap()
        );
    }
    // Liveness does not read the database.
    let health = c.get(s.url("/healthz")).send().await.unwrap();
    assert_eq!(health.status(), 200);
}

/// 400 for text that is not JSON, 422 for JSON with a wrong field, even when
/// that field's value reads like a syntax error.
#[tokio::test]
async fn malformed_json_is_400_invalid_fields_422() {
    let s = Server::start(&[]);
    let c = client();
    let send = |body: &'static str| {
        c.post(s.url("/v1/jobs"))
            .header("content-type", "application/json")
            .body(body)
            .send()
    };
    let p = problem(send("{\"kind\": ").await.unwrap(), 400).await;
    assert!(
        p["detail"].as_str().unwrap().starts_with("malformed JSON"),
        "{p}"
    );
    let p = problem(
        send("{\"kind\": \"malformed JSON at line 1\"}")
            .await
            .unwrap(),
        422,
    )
    .await;
    assert_eq!(p["errors"][0]["path"], "/kind", "{p}");
}
