//! Writes this release's upgrade fixtures (tests/fixtures/README.md): a real
//! server on a fresh SQLite file and one on a fresh PostgreSQL database, each
//! given the same work over HTTP (inputs, tokens of every role, one finished
//! job of every kind, a failed, a cancelled and a queued job), then a SQLite
//! backup (`musclefeas backup`) and a plain SQL `pg_dump` of what they stored,
//! with `manifest.json` naming all of it and the hashes of the stored results.
//!
//! `cargo test --release --test integration upgrade::write::fixtures -- --ignored`

use super::*;

/// An input of the fixtures: its name, upload route and content type, and its
/// bytes as uploaded (kept in the fixture's `inputs/`).
struct Input {
    name: &'static str,
    route: &'static str,
    content_type: &'static str,
    file: &'static str,
    bytes: Vec<u8>,
}

/// A one-dof, one-muscle model whose endpoint moves along x only: a force
/// along y needs no torque (J^T d = 0), so an `optimum` along y fails in the
/// engine, the fixtures' failed job.
const LINE_MODEL: &str = r#"{"name": "upgrade-fixture-line",
 "description": "SYNTHETIC one-dof, one-muscle model of the upgrade fixtures: the endpoint moves along x only.",
 "source": "tests/upgrade/write.rs", "dofs": ["slide"],
 "muscles": [{"name": "pusher", "max_isometric_force": 100.0, "force_scale": 1.0, "optimal_fiber_length": 0.02}],
 "moment_arms": [[0.02]], "posture_deg": [0],
 "endpoint_jacobian": [[1.0], [0.0], [0.0], [0.0], [0.0], [0.0]]}
"#;

fn inputs() -> Vec<Input> {
    let example = |f: &str| std::fs::read(repo().join("examples").join(f)).expect("example");
    let json = "application/json";
    vec![
        Input {
            name: "leg",
            route: "/v1/models",
            content_type: json,
            file: "demo-leg.json",
            bytes: example("demo-leg.json"),
        },
        Input {
            name: "cat1",
            route: "/v1/models",
            content_type: json,
            file: "cat-birdy.json",
            bytes: model_bytes(CATS[0]),
        },
        Input {
            name: "cat2",
            route: "/v1/models",
            content_type: json,
            file: "cat-nikey.json",
            bytes: model_bytes(CATS[1]),
        },
        Input {
            name: "line",
            route: "/v1/models",
            content_type: json,
            file: "line.json",
            bytes: LINE_MODEL.as_bytes().to_vec(),
        },
        Input {
            name: "kick",
            route: "/v1/motions",
            content_type: "text/plain",
            file: "demo-kick.mot",
            bytes: example("demo-kick.mot"),
        },
        Input {
            name: "task",
            route: "/v1/tasks",
            content_type: json,
            file: "demo-task.json",
            bytes: example("demo-task.json"),
        },
    ]
}

/// One small finished job of every kind, on the inputs' ids.
fn finished(id: &BTreeMap<&str, String>) -> Vec<(&'static str, Value)> {
    let (leg, kick, task) = (&id["leg"], &id["kick"], &id["task"]);
    let few = json!({"fibonacci": 6});
    let sampled = |mut v: Value| {
        for (k, x) in [
            ("samples", 40),
            ("chains", 2),
            ("burn_in", 50),
            ("thinning", 2),
        ] {
            v[k] = json!(x);
        }
        v
    };
    vec![
        (
            "vectormap",
            json!({"kind": "vectormap", "model": leg, "directions": few, "alphas": [0.5, 1]}),
        ),
        (
            "vectormap_stats",
            json!({"kind": "vectormap_stats", "models": [id["cat1"], id["cat2"]], "directions": few, "alphas": [0.9]}),
        ),
        (
            "fiber_velocity",
            json!({"kind": "fiber_velocity", "model": leg, "motion": kick,
                   "monte_carlo": {"iterations": 30, "moment_arm_spread": 0.25}}),
        ),
        (
            "polytope",
            json!({"kind": "polytope", "model": leg, "slice_normal": [0, 0, 1]}),
        ),
        (
            "force_monte_carlo",
            json!({"kind": "force_monte_carlo", "model": leg, "directions": few, "iterations": 12,
                   "moment_arm_spread": 0.25}),
        ),
        (
            "optimum",
            json!({"kind": "optimum", "model": leg, "direction": [-1, 0, 0], "alpha": 0.9}),
        ),
        (
            "activation_samples",
            sampled(
                json!({"kind": "activation_samples", "model": leg, "direction": [-1, 0, 0], "alpha": 0.7}),
            ),
        ),
        (
            "motion_feasibility",
            json!({"kind": "motion_feasibility", "model": leg, "motion": kick, "task": task,
                   "frames": {"every": 5}}),
        ),
        (
            "motion_vectormap",
            json!({"kind": "motion_vectormap", "model": leg, "motion": kick, "directions": few,
                   "frames": {"every": 5}, "muscles": ["flexor"], "alphas": [0.5, 1], "volume": true}),
        ),
    ]
}

#[tokio::test]
#[ignore = "writes tests/fixtures/upgrade/<version>/, once per release"]
async fn fixtures() {
    let dir = fixtures_root().join(env!("CARGO_PKG_VERSION"));
    assert!(
        !dir.exists(),
        "{} exists: a release's fixtures are written once (delete it to write them again)",
        dir.display()
    );
    let partial = fixtures_root().join(concat!(env!("CARGO_PKG_VERSION"), ".partial"));
    let _ = std::fs::remove_dir_all(&partial);
    std::fs::create_dir_all(partial.join("inputs")).expect("fixture directory");
    let inputs = inputs();
    for i in &inputs {
        std::fs::write(partial.join("inputs").join(i.file), &i.bytes).expect("input file");
    }
    let sqlite = write_backend(Backend::Sqlite, &inputs, &partial).await;
    let postgres = write_backend(Backend::Postgres, &inputs, &partial).await;
    let manifest = json!({
        "release": env!("CARGO_PKG_VERSION"),
        "engine_revision": ENGINE_REVISION,
        "written_by": "cargo test --release --test integration upgrade::write::fixtures -- --ignored",
        "inputs": inputs.iter().map(|i| json!({
            "name": i.name, "route": i.route, "content_type": i.content_type,
            "file": format!("inputs/{}", i.file)})).collect::<Vec<_>>(),
        "backends": {"sqlite": sqlite, "postgres": postgres},
    });
    let text = serde_json::to_string_pretty(&manifest).expect("manifest") + "\n";
    std::fs::write(partial.join("manifest.json"), text).expect("manifest.json");
    std::fs::rename(&partial, &dir).expect("publishing the fixtures");
}

/// A client for a token created over HTTP by `admin`; returns (token JSON, client).
async fn user(c: &reqwest::Client, s: &Server, name: &str, role: &str) -> (Value, String) {
    let r = c
        .post(s.url("/v1/tokens"))
        .json(&json!({"name": name, "role": role}))
        .send()
        .await
        .expect("POST token");
    assert_eq!(r.status(), 201);
    let v: Value = r.json().await.expect("token JSON");
    let secret = v["token"].as_str().expect("secret").to_string();
    (v, secret)
}

/// Gives a fresh database of `backend` this release's work and stores what it
/// holds in `dir`; returns the manifest's section for it.
async fn write_backend(backend: Backend, inputs: &[Input], dir: &Path) -> Value {
    let s = Server::on(backend, &["--workers", "1"]);
    let admin_secret = create_token(&s, "admin", "admin");
    let admin = client_with_token(&admin_secret);
    let mut tokens =
        vec![json!({"name": "admin", "role": "admin", "secret": admin_secret, "revoked": false})];
    let mut clients = BTreeMap::new();
    for (name, role) in [
        ("alice", "submit"),
        ("bob", "submit"),
        ("reader", "read"),
        ("carol", "submit"),
    ] {
        let (t, secret) = user(&admin, &s, name, role).await;
        let revoked = name == "carol";
        tokens.push(
            json!({"id": t["id"], "name": name, "role": role, "secret": secret,
                           "revoked": revoked}),
        );
        clients.insert(name, client_with_token(&secret));
    }
    let carol = tokens.last().expect("carol")["id"]
        .as_str()
        .expect("id")
        .to_string();
    let r = admin
        .delete(s.url(&format!("/v1/tokens/{carol}")))
        .send()
        .await
        .expect("revoke");
    assert_eq!(r.status(), 200);
    let (alice, bob) = (&clients["alice"], &clients["bob"]);
    let mut ids = BTreeMap::new();
    let mut stored_inputs = vec![];
    for i in inputs {
        let id = post_input(alice, &s, i.route, i.content_type, i.bytes.clone()).await;
        let mut owners = vec!["alice"];
        if i.name == "leg" {
            post_input(bob, &s, i.route, i.content_type, i.bytes.clone()).await;
            owners.push("bob");
        }
        let (status, body) = get_bytes(alice, s.url(&format!("{}/{id}", i.route))).await;
        assert_eq!(status, 200);
        stored_inputs
            .push(json!({"name": i.name, "id": id, "owners": owners, "sha256": sha256(&body)}));
        ids.insert(i.name, id);
    }
    let mut jobs = vec![];
    for (name, request) in finished(&ids) {
        let id = submit(alice, &s, &request).await;
        let v = wait_job(alice, &s, &id, 300).await;
        assert_eq!(v["status"], "succeeded", "{request}: {v}");
        let mut owners = vec!["alice"];
        if name == "optimum" {
            submit(bob, &s, &request).await;
            owners.push("bob");
        }
        jobs.push(json!({"name": name, "id": id, "request": request, "owners": owners}));
    }
    let failing =
        json!({"kind": "optimum", "model": ids["line"], "direction": [0, 1, 0], "alpha": 0.5});
    let id = submit(alice, &s, &failing).await;
    let v = wait_job(alice, &s, &id, 60).await;
    assert_eq!(v["status"], "failed", "{v}");
    jobs.push(json!({"name": "failed", "id": id, "request": failing, "owners": ["alice"]}));
    // No worker from here on: the cancelled job never starts, the queued one waits.
    let mut s = s.restart_with(&["--workers", "0"]);
    let leg = &ids["leg"];
    let cancelled =
        json!({"kind": "vectormap", "model": leg, "directions": {"fibonacci": 7}, "alphas": [1]});
    let id = submit(alice, &s, &cancelled).await;
    let r = alice
        .delete(s.url(&format!("/v1/jobs/{id}")))
        .send()
        .await
        .expect("cancel");
    assert_eq!(r.status(), 200);
    jobs.push(json!({"name": "cancelled", "id": id, "request": cancelled, "owners": ["alice"]}));
    let queued = json!({"kind": "vectormap", "model": leg, "directions": {"fibonacci": 8}, "alphas": [0.5, 1]});
    let id = submit(bob, &s, &queued).await;
    jobs.push(json!({"name": "queued", "id": id, "request": queued, "owners": ["bob"]}));
    for job in &mut jobs {
        let id = job["id"].as_str().expect("id").to_string();
        let v = get_json(
            alice_or_owner(&clients, job),
            s.url(&format!("/v1/jobs/{id}")),
        )
        .await;
        job["status"] = v["status"].clone();
        job["error"] = v["error"].clone();
        if v["status"] == "succeeded" {
            let r = admin
                .get(s.url(&format!("/v1/jobs/{id}/result")))
                .send()
                .await
                .expect("GET");
            assert_eq!(r.status(), 200);
            job["engine_revision"] = json!(header_u32(&r, "engine-revision"));
            job["result_sha256"] = json!(sha256(&r.bytes().await.expect("body")));
        }
    }
    let file = s.dir.path().join("written.db");
    let db = match backend {
        Backend::Sqlite => Db::Sqlite(s.database.clone()),
        Backend::Postgres => Db::Postgres(s.pg.clone().expect("database")),
    };
    let stored = stored_results(&db).await;
    for job in &mut jobs {
        if let Some(h) = stored.get(job["id"].as_str().expect("id")) {
            job["stored_sha256"] = json!(h);
        }
    }
    let migrations = migrations(&db).await;
    s.terminate();
    let name = match backend {
        Backend::Sqlite => {
            let (ok, log) = musclefeas(&[
                "backup",
                "--database",
                &s.database,
                "--to",
                &file.to_string_lossy(),
            ]);
            assert!(ok, "{log}");
            std::fs::copy(&file, dir.join("sqlite.db")).expect("copying the backup");
            "sqlite.db"
        }
        Backend::Postgres => {
            let url = &s.pg.as_ref().expect("database").url;
            let out = std::process::Command::new("pg_dump")
                .args([
                    "--format=plain",
                    "--no-owner",
                    "--no-privileges",
                    "--dbname",
                    url.as_str(),
                ])
                .output()
                .expect("run pg_dump");
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            std::fs::write(dir.join("postgres.sql"), portable_dump(&out.stdout)).expect("dump");
            "postgres.sql"
        }
    };
    json!({"file": name, "migrations": migrations, "tokens": tokens, "inputs": stored_inputs,
           "jobs": jobs})
}

/// The client of a job's first owner.
fn alice_or_owner<'a>(
    clients: &'a BTreeMap<&str, reqwest::Client>,
    job: &Value,
) -> &'a reqwest::Client {
    &clients[job["owners"][0].as_str().expect("owner")]
}

/// A dump without psql's `\restrict` guard lines (psql 15.14 and later write
/// them with a random key; older psql refuses them), so it restores with any
/// psql and two dumps of the same data differ only where the data does.
fn portable_dump(sql: &[u8]) -> String {
    String::from_utf8_lossy(sql)
        .lines()
        .filter(|l| !l.starts_with("\\restrict ") && !l.starts_with("\\unrestrict "))
        .map(|l| format!("{l}\n"))
        .collect()
}
