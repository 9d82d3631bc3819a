//! Input validation over real HTTP on both backends: control characters in names
//! and identifiers, unknown fields with suggestions, and the job parameters that
//! used to be accepted without meaning (a model twice, empty lists).

use crate::common;

use common::*;
use serde_json::{Value, json};

fn demo() -> Value {
    serde_json::from_slice(&demo_model()).unwrap()
}

async fn post_json(c: &reqwest::Client, s: &Server, path: &str, body: &Value) -> reqwest::Response {
    c.post(s.url(path)).json(body).send().await.unwrap()
}

/// NUL and other control characters in names are a 422 naming the field on both
/// backends (PostgreSQL text cannot hold U+0000: it used to be a 500 there and a
/// 201 on SQLite), and ids with them name nothing (404, never a 500).
async fn control_characters_are_refused_alike(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    type Edit = fn(&mut Value);
    let cases: [(&str, Edit); 5] = [
        ("/name", |m| m["name"] = json!("a\u{0}b")),
        ("/dofs/1", |m| m["dofs"][1] = json!("knee\u{0}")),
        ("/muscles/0/name", |m| {
            m["muscles"][0]["name"] = json!("flex\u{7}or")
        }),
        ("/description", |m| m["description"] = json!("x\u{0}")),
        ("/source", |m| m["source"] = json!("\u{1b}[31mred")),
    ];
    for (path, edit) in cases {
        let mut m = demo();
        edit(&mut m);
        let p = problem(post_json(&c, &s, "/v1/models", &m).await, 422).await;
        assert_eq!(paths(&p), [path], "{p}");
        assert!(
            p["errors"][0]["message"]
                .as_str()
                .unwrap()
                .contains("control character"),
            "{p}"
        );
    }
    // Line breaks stay allowed in free text.
    let mut m = demo();
    m["description"] = json!("line one\nline two\ttabbed");
    assert_eq!(post_json(&c, &s, "/v1/models", &m).await.status(), 201);

    let motion = json!({"name": "m\u{0}", "dofs": ["hip"], "dt": 0.01, "angles_deg": [[0], [1]]});
    let p = problem(post_json(&c, &s, "/v1/motions", &motion).await, 422).await;
    assert_eq!(paths(&p), ["/name"]);
    let mot = "throw\u{0}\ninDegrees=yes\nendheader\ntime\thip\n0\t1\n0.1\t2\n";
    let r = c
        .post(s.url("/v1/motions"))
        .header("content-type", "text/plain")
        .body(mot)
        .send()
        .await
        .unwrap();
    assert_eq!(paths(&problem(r, 422).await), ["line 1"]);

    // Identifiers in job parameters, paths and token names.
    let job = json!({"kind": "vectormap", "model": "m_\u{0}", "directions": {"fibonacci": 10}});
    assert_eq!(
        paths(&problem(send_job(&c, &s, &job).await, 422).await),
        ["/model"]
    );
    for path in [
        "/v1/models/m_%00",
        "/v1/motions/mo_%00",
        "/v1/jobs/j_%00",
        "/v1/jobs/j_%00/result",
    ] {
        problem(c.get(s.url(path)).send().await.unwrap(), 404).await;
    }
    problem(c.delete(s.url("/v1/jobs/j_%00")).send().await.unwrap(), 404).await;
    let p = problem(
        post_json(
            &c,
            &s,
            "/v1/tokens",
            &json!({"name": "ann\u{0}", "role": "read"}),
        )
        .await,
        422,
    )
    .await;
    assert_eq!(paths(&p), ["/name"], "{p}");
    problem(
        c.delete(s.url("/v1/tokens/tok_%00")).send().await.unwrap(),
        404,
    )
    .await;
    // Nothing with a control character was stored.
    let models: Value = get_json(&c, s.url("/v1/models")).await;
    assert_eq!(models["models"].as_array().unwrap().len(), 1);
}

/// Unknown fields of models, their muscles and motions are refused with the
/// nearest valid name, as job parameters are.
async fn unknown_fields_are_refused_with_a_suggestion(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let mut m = demo();
    m["endpoint_jacobain"] = m["endpoint_jacobian"].take();
    m.as_object_mut().unwrap().remove("endpoint_jacobian");
    m["muscles"][2]["max_isometric_forse"] = json!(1);
    let p = problem(post_json(&c, &s, "/v1/models", &m).await, 422).await;
    assert_eq!(
        paths(&p),
        ["/endpoint_jacobain", "/muscles/2/max_isometric_forse"],
        "{p}"
    );
    let msg = p["errors"][0]["message"].as_str().unwrap();
    assert!(msg.contains("did you mean \"endpoint_jacobian\""), "{msg}");

    let motion =
        json!({"name": "m", "dofs": ["hip"], "dt": 0.01, "angles_deg": [[0], [1]], "time": [0, 1]});
    let p = problem(post_json(&c, &s, "/v1/motions", &motion).await, 422).await;
    assert_eq!(paths(&p), ["/time"]);
    assert!(
        p["errors"][0]["message"]
            .as_str()
            .unwrap()
            .contains("did you mean \"times\""),
        "{p}"
    );

    // A model as GET returns it (with its id) posts again as the same model.
    let id = post_model(&c, &s, demo_model()).await;
    let got: Value = get_json(&c, s.url(&format!("/v1/models/{id}"))).await;
    let r = post_json(&c, &s, "/v1/models", &got).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.json::<Value>().await.unwrap()["id"], json!(id));

    let job =
        json!({"kind": "vectormap", "model": id, "directions": {"fibonacci": 10}, "alpha": [1]});
    let p = problem(send_job(&c, &s, &job).await, 422).await;
    assert_eq!(paths(&p), ["/alpha"]);
    assert!(
        p["errors"][0]["message"]
            .as_str()
            .unwrap()
            .contains("did you mean \"alphas\""),
        "{p}"
    );
}

/// `vectormap_stats` counts each individual once; `"alphas": []` and
/// `"muscles": []` both mean a max-force map and give one job id.
async fn job_lists_mean_one_thing(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let a = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let b = post_model(&c, &s, model_bytes("cat-nikey.json")).await;
    let stats =
        json!({"kind": "vectormap_stats", "models": [a, b, a], "directions": {"fibonacci": 10}});
    let p = problem(send_job(&c, &s, &stats).await, 422).await;
    assert_eq!(paths(&p), ["/models/2"]);
    assert!(
        p["errors"][0]["message"]
            .as_str()
            .unwrap()
            .contains("/models/0"),
        "{p}"
    );

    let base = json!({"kind": "vectormap", "model": a, "directions": {"fibonacci": 10}});
    let mut no_alphas = base.clone();
    no_alphas["alphas"] = json!([]);
    let mut no_muscles = base.clone();
    no_muscles["muscles"] = json!([]);
    let j1 = post_job(&c, &s, &no_alphas).await;
    let j2 = post_job(&c, &s, &no_muscles).await;
    assert_eq!(j1["id"], j2["id"]);
    let done = wait_job(&c, &s, j1["id"].as_str().unwrap(), 60).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r: Value = get_json(
        &c,
        s.url(&format!("/v1/jobs/{}/result", j1["id"].as_str().unwrap())),
    )
    .await;
    assert_eq!(r["alphas"], json!([]));
    assert_eq!(r["bounds"], json!({}));
    assert_eq!(r["max_force"].as_array().unwrap().len(), 10);

    let mut exact = no_muscles.clone();
    exact["alphas"] = json!("exact");
    let p = problem(send_job(&c, &s, &exact).await, 422).await;
    assert_eq!(paths(&p), ["/muscles"]);
}

on_both_backends!(
    control_characters_are_refused_alike,
    unknown_fields_are_refused_with_a_suggestion,
    job_lists_mean_one_thing,
);
