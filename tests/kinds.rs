//! The job kinds as the service describes them (`GET /v1/kinds`) and as the
//! documentation shows them: every job example of README.md and docs/guide.md
//! is accepted by a real server
//! (202), each kind's served defaults are what the server fills into the
//! canonical parameters, and the spec's POST body names every served kind.

use crate::common;

use common::*;
use serde_json::{Value, json};

/// The documents whose job examples must be accepted (docs/api.md shows
/// refused ones on purpose).
const JOB_EXAMPLES: [&str; 2] = ["README.md", "docs/guide.md"];

/// The JSON job bodies of [`JOB_EXAMPLES`]: the shell examples' `-d '{...}'` bodies
/// (with `'"$VAR"'` splices replaced by `vars`) and the inline `{"kind": ...}`
/// examples (with `"m_…"` replaced by the model id and `{...}` by a direction
/// set).
fn readme_jobs(vars: &[(&str, String)], model: &str) -> Vec<Value> {
    let text: String = JOB_EXAMPLES
        .iter()
        .map(|doc| {
            std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(doc))
                .unwrap_or_else(|e| panic!("{doc}: {e}"))
        })
        .collect::<Vec<_>>()
        .join("\n");
    let fill = |s: &str| {
        let mut s = s.replace("\"m_…\"", &format!("{model:?}"));
        for (name, value) in vars {
            s = s.replace(&format!("'\"${name}\"'"), value);
        }
        s.replace("{...}", r#"{"fibonacci": 100}"#)
    };
    let mut out = vec![];
    // Shell bodies: from `-d '{` to the first `}'` after it.
    let mut rest = text.as_str();
    while let Some(i) = rest.find("-d '{") {
        let body = &rest[i + 4..];
        let end = body.find("}'").expect("a closing }' after -d '{");
        out.push(fill(&body[..=end]));
        rest = &body[end..];
    }
    // Inline examples: `{"kind": ...}` between backticks (possibly over lines).
    let mut rest = text.as_str();
    while let Some(i) = rest.find("`{\"kind\"") {
        let body = &rest[i + 1..];
        let end = body.find('`').expect("a closing backtick");
        out.push(fill(&body[..end].replace('\n', " ")));
        rest = &body[end..];
    }
    out.into_iter()
        .map(|s| serde_json::from_str(&s).unwrap_or_else(|e| panic!("documented job {s}: {e}")))
        .collect()
}

async fn post_motion(c: &reqwest::Client, s: &Server) -> String {
    let mot = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/demo-kick.mot"
    ))
    .expect("demo motion");
    let r = c
        .post(s.url("/v1/motions"))
        .header("content-type", "text/plain")
        .body(mot)
        .send()
        .await
        .expect("post motion");
    assert!(r.status().is_success());
    r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string()
}

async fn post_task(c: &reqwest::Client, s: &Server) -> String {
    let task = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/demo-task.json"
    ))
    .expect("demo task");
    let r = c
        .post(s.url("/v1/tasks"))
        .header("content-type", "application/json")
        .body(task)
        .send()
        .await
        .expect("post task");
    assert!(r.status().is_success());
    r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string()
}

#[tokio::test]
async fn every_documented_job_example_is_accepted() {
    // No workers: the jobs are validated and queued, not run.
    let s = Server::start(&["--workers", "0"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let motion = post_motion(&c, &s).await;
    let mut cats = vec![];
    for cat in CATS {
        cats.push(post_model(&c, &s, model_bytes(cat)).await);
    }
    let task = post_task(&c, &s).await;
    let vars = [
        ("MODEL", model.clone()),
        ("MOTION", motion),
        ("TASK", task),
        ("CATS", json!(cats).to_string()),
    ];
    let jobs = readme_jobs(&vars, &model);
    let kinds: std::collections::BTreeSet<&str> =
        jobs.iter().filter_map(|j| j["kind"].as_str()).collect();
    let served = get_json(&c, s.url("/v1/kinds")).await;
    let all: std::collections::BTreeSet<&str> = served["kinds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k["name"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, all, "the documentation shows every kind");
    for body in &jobs {
        let r = send_job(&c, &s, body).await;
        let status = r.status();
        let v: Value = r.json().await.unwrap();
        assert_eq!(status, 202, "documented job {body}: {v}");
        assert_eq!(v["kind"], body["kind"]);
    }
}

/// For each kind: a request giving only the required fields gets canonical
/// parameters holding exactly the served defaults, and the served request
/// schema lists every field the canonical parameters hold.
#[tokio::test]
async fn served_defaults_are_the_canonical_parameters_defaults() {
    let s = Server::start(&["--workers", "0"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let motion = post_motion(&c, &s).await;
    let other = post_model(&c, &s, model_bytes(CATS[0])).await;
    let task = post_task(&c, &s).await;
    let minimal = |kind: &str| -> Value {
        match kind {
            "vectormap" => json!({"model": model, "directions": {"fibonacci": 10}}),
            "vectormap_stats" => {
                json!({"models": [model, other], "directions": {"fibonacci": 10}})
            }
            "fiber_velocity" => json!({"model": model, "motion": motion}),
            "polytope" => json!({"model": model}),
            "force_monte_carlo" => json!({"model": model, "directions": {"fibonacci": 10},
                                          "iterations": 5, "moment_arm_spread": 0.25}),
            "optimum" => json!({"model": model, "direction": [-1, 0, 0]}),
            "activation_samples" => json!({"model": model, "direction": [-1, 0, 0], "alpha": 0.5}),
            "motion_feasibility" => json!({"model": model, "motion": motion, "task": task}),
            "motion_vectormap" => {
                json!({"model": model, "motion": motion, "directions": {"fibonacci": 10}})
            }
            other => panic!("no minimal request for the new kind {other}: add one here"),
        }
    };
    let served = get_json(&c, s.url("/v1/kinds")).await;
    let spec = get_json(&c, s.url("/openapi.json")).await;
    let mapping = &spec["paths"]["/v1/jobs"]["post"]["requestBody"]["content"]["application/json"]
        ["schema"]["discriminator"]["mapping"];
    let kinds = served["kinds"].as_array().unwrap();
    assert_eq!(mapping.as_object().unwrap().len(), kinds.len());
    for k in kinds {
        let name = k["name"].as_str().unwrap();
        let schema_name = k["request_schema"].as_str().unwrap();
        assert_eq!(
            mapping[name],
            json!(format!("#/components/schemas/{schema_name}"))
        );
        assert_eq!(spec["components"]["schemas"][schema_name], k["request"]);
        let mut body = minimal(name);
        body["kind"] = json!(name);
        let job = post_job(&c, &s, &body).await;
        let params = job["params"].as_object().unwrap();
        let fields = k["request"]["properties"].as_object().unwrap();
        for key in params.keys() {
            assert!(fields.contains_key(key), "{name}: {key} not in its schema");
        }
        for (key, value) in k["defaults"].as_object().unwrap() {
            assert_eq!(&params[key], value, "{name}: default of {key}");
            // The schema's documented default, where it has one, is the same.
            if let Some(d) = fields[key].get("default") {
                assert_eq!(d, value, "{name}: schema default of {key}");
            }
        }
        assert!(
            k["figures"]
                .as_array()
                .unwrap()
                .iter()
                .all(Value::is_string),
            "{name}"
        );
    }
}

/// The Monte Carlo of `fiber_velocity`, given empty, gets the defaults its
/// schema documents; `alphas: "exact"` gets the documented `alpha_min`.
#[tokio::test]
async fn nested_schema_defaults_are_the_canonical_parameters_defaults() {
    let s = Server::start(&["--workers", "0"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let motion = post_motion(&c, &s).await;
    let spec = get_json(&c, s.url("/openapi.json")).await;
    let schemas = &spec["components"]["schemas"];
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "fiber_velocity", "model": model, "motion": motion, "monte_carlo": {}}),
    )
    .await;
    let mc = schemas["MonteCarloRequest"]["properties"]
        .as_object()
        .unwrap();
    assert_eq!(mc.len(), 4);
    for (key, field) in mc {
        assert_eq!(
            job["params"]["monte_carlo"][key], field["default"],
            "monte_carlo.{key}"
        );
    }
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 10}, "alphas": "exact"}),
    )
    .await;
    assert_eq!(
        job["params"]["alpha_min"],
        schemas["VectormapRequest"]["properties"]["alpha_min"]["default"]
    );
}

/// A validator for the schema `name` of the served spec (its references
/// resolve into the spec's `components.schemas`).
fn validator(spec: &Value, name: &str) -> jsonschema::Validator {
    let mut root = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "components": spec["components"],
    });
    root["$ref"] = json!(format!("#/components/schemas/{name}"));
    jsonschema::draft202012::new(&root).unwrap_or_else(|e| panic!("schema {name}: {e}"))
}

/// Fails with every error of `value` against `v`.
fn check_valid(v: &jsonschema::Validator, value: &Value, what: &str) {
    let errors: Vec<String> = v
        .iter_errors(value)
        .take(10)
        .map(|e| format!("{} at {}", e, e.instance_path()))
        .collect();
    assert!(errors.is_empty(), "{what}: {}", errors.join("\n"));
}

/// The served results of every kind (whole and narrowed, with and without
/// their optional parts) validate against their kind's published result
/// schema and against the result response's `oneOf`, so the schemas cannot
/// drift from the writers; a result of one kind fails another kind's schema.
#[tokio::test]
async fn served_results_of_every_kind_match_their_schema() {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let motion = post_motion(&c, &s).await;
    let cat1 = post_model(&c, &s, model_bytes(CATS[0])).await;
    let cat2 = post_model(&c, &s, model_bytes(CATS[1])).await;
    let task = post_task(&c, &s).await;
    let few = json!({"fibonacci": 6});
    let sampled = json!({"samples": 40, "chains": 2, "burn_in": 50, "thinning": 2});
    let mut jobs = vec![
        (
            json!({"kind": "vectormap", "model": model, "directions": few, "alphas": [0.5, 1]}),
            vec!["", "?muscles=flexor&alphas=1", "?muscles="],
        ),
        (
            json!({"kind": "vectormap", "model": model, "directions": few, "alphas": "exact"}),
            vec![""],
        ),
        (
            json!({"kind": "vectormap", "model": model, "directions": few, "alphas": []}),
            vec![""],
        ),
        (
            json!({"kind": "vectormap_stats", "models": [cat1, cat2], "directions": few, "alphas": [0.9]}),
            vec!["", "?muscles=sol&alphas=0.9"],
        ),
        (
            json!({"kind": "vectormap_stats", "models": [cat1, cat2], "directions": few}),
            vec![""],
        ),
        (
            json!({"kind": "fiber_velocity", "model": model, "motion": motion,
                "monte_carlo": {"iterations": 30, "moment_arm_spread": 0.25}}),
            vec!["", "?muscles=flexor"],
        ),
        (
            json!({"kind": "fiber_velocity", "model": model, "motion": motion}),
            vec![""],
        ),
        (
            json!({"kind": "polytope", "model": model, "slice_normal": [0, 0, 1]}),
            vec![""],
        ),
        (json!({"kind": "polytope", "model": model}), vec![""]),
        (
            json!({"kind": "force_monte_carlo", "model": model, "directions": few, "iterations": 12,
                "moment_arm_spread": 0.25}),
            vec![""],
        ),
        (
            json!({"kind": "optimum", "model": model, "direction": [-1, 0, 0], "alpha": 0.9}),
            vec![""],
        ),
        (
            json!({"kind": "activation_samples", "model": model, "direction": [-1, 0, 0], "alpha": 0.7}),
            vec![""],
        ),
        (
            json!({"kind": "motion_feasibility", "model": model, "motion": motion, "task": task,
                "frames": {"every": 5}}),
            vec![""],
        ),
        (
            json!({"kind": "activation_samples", "model": model,
                "tasks": [{"direction": [-1, 0, 0], "alpha": 0.7}, {"direction": [0, 0, 1], "alpha": 1}]}),
            vec![""],
        ),
        (
            json!({"kind": "motion_vectormap", "model": model, "motion": motion, "directions": few,
                "frames": {"every": 5}, "muscles": ["flexor"], "alphas": [0.5, 1], "volume": true}),
            vec![""],
        ),
    ];
    for (body, _) in &mut jobs {
        if body["kind"] == "activation_samples" {
            for (k, v) in sampled.as_object().unwrap() {
                body[k] = v.clone();
            }
        }
    }
    let spec = get_json(&c, s.url("/openapi.json")).await;
    let served = get_json(&c, s.url("/v1/kinds")).await;
    let kinds = served["kinds"].as_array().unwrap();
    let schema_of = |kind: &str| -> String {
        let k = kinds.iter().find(|k| k["name"] == kind).unwrap();
        k["result_schema"].as_str().unwrap().to_string()
    };
    let response = &spec["paths"]["/v1/jobs/{id}/result"]["get"]["responses"]["200"]["content"]["application/json"]
        ["schema"];
    assert_eq!(response["$ref"], "#/components/schemas/JobResult");
    let any = validator(&spec, "JobResult");
    let tested: std::collections::BTreeSet<&str> = jobs
        .iter()
        .map(|(b, _)| b["kind"].as_str().unwrap())
        .collect();
    assert_eq!(
        tested.len(),
        kinds.len(),
        "every kind has a result tested here"
    );
    for (body, queries) in &jobs {
        let kind = body["kind"].as_str().unwrap();
        let own = validator(&spec, &schema_of(kind));
        let id = submit(&c, &s, body).await;
        let job = wait_job(&c, &s, &id, 120).await;
        assert_eq!(job["status"], "succeeded", "{body}: {job}");
        for q in queries {
            let result = get_json(&c, s.url(&format!("/v1/jobs/{id}/result{q}"))).await;
            let what = format!("{kind} result{q} of {body}");
            check_valid(&own, &result, &what);
            check_valid(&any, &result, &what);
            assert_eq!(result["provenance"]["kind"], kind);
            for other in kinds.iter().filter(|k| k["name"] != kind) {
                let name = other["result_schema"].as_str().unwrap();
                assert!(
                    !validator(&spec, name).is_valid(&result),
                    "{what} also matches {name}"
                );
            }
        }
    }
}

/// The served `optimum` result is the serialisation of the engine's
/// [`musclefeas::feasibility::Optimum`] (the one type behind its writer and its
/// schema) plus provenance: equal, number for number, to the optimum this test
/// computes in process for the same model, direction and alpha.
#[tokio::test]
async fn served_optimum_is_the_serialised_engine_optimum() {
    use musclefeas::feasibility::{ActivationLimits, ForceProblem, optimum};
    use musclefeas::lp::clarabel::Clarabel;
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, model_bytes(CATS[0])).await;
    let body = json!({"kind": "optimum", "model": model, "direction": [-1, 0.2, 0], "alpha": 0.9});
    let id = submit(&c, &s, &body).await;
    let job = wait_job(&c, &s, &id, 120).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let mut served = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    assert!(
        served
            .as_object_mut()
            .unwrap()
            .remove("provenance")
            .is_some()
    );
    let p = ForceProblem::new(&load_model(CATS[0]), &ActivationLimits::default()).unwrap();
    let d = musclefeas::sphere::normalised(nalgebra::Vector3::new(-1.0, 0.2, 0.0));
    let o = optimum(&p, &d, 0.9, &mut Clarabel::new()).unwrap();
    assert_eq!(served, serde_json::to_value(&o).unwrap());
}
