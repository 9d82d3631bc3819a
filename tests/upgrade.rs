//! Upgrades (docs/operations.md, "Upgrades"): every release directory of
//! tests/fixtures/upgrade/ holds a SQLite file and a PostgreSQL dump that the
//! release wrote (`write`), with a manifest of what is inside. This build opens
//! each: the SQLite file copied to a temporary directory, the dump restored
//! into a fresh database with psql; a server on it migrates forward (the
//! release's migration records untouched, this build's added), and serves
//! every stored input and result as the release stored it (SHA-256 of the
//! served bytes and of the stored blob), the tokens still work, the queued job
//! runs to the numbers a fresh server computes, and the old inputs take new jobs.

use crate::common;

mod write;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use common::*;
use musclefeas::jobs::spec::ENGINE_REVISION;
use serde_json::{Value, json};
use sha2::Digest;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn fixtures_root() -> PathBuf {
    repo().join("tests/fixtures/upgrade")
}

fn sha256(bytes: &[u8]) -> String {
    hex::encode(sha2::Sha256::digest(bytes))
}

/// Every fixture release: its directory and manifest, oldest version first.
fn releases() -> Vec<(PathBuf, Value)> {
    let mut out: Vec<(PathBuf, Value)> = std::fs::read_dir(fixtures_root())
        .expect("tests/fixtures/upgrade")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.join("manifest.json").is_file())
        .map(|p| {
            let text = std::fs::read_to_string(p.join("manifest.json")).expect("manifest");
            let m = serde_json::from_str(&text).expect("manifest JSON");
            (p, m)
        })
        .collect();
    let version = |m: &Value| -> Vec<u64> {
        let v = m["release"].as_str().expect("release");
        v.split('.')
            .map(|n| n.parse().expect("numeric version"))
            .collect()
    };
    out.sort_by_key(|(_, m)| version(m));
    assert!(
        !out.is_empty(),
        "no fixture release in tests/fixtures/upgrade"
    );
    out
}

/// A header's value as a number.
fn header_u32(r: &reqwest::Response, name: &str) -> u32 {
    r.headers()
        .get(name)
        .unwrap_or_else(|| panic!("no {name} header"))
        .to_str()
        .expect("ASCII")
        .parse()
        .expect("a number")
}

/// The database a fixture was written into or restored to.
enum Db {
    Sqlite(String),
    Postgres(std::sync::Arc<PgDb>),
}

/// (key, bytes) rows of `sql` on `db` (keys: text or integer, as text).
async fn rows(db: &Db, sql: &'static str) -> Vec<(String, Vec<u8>)> {
    use sqlx::Connection;
    match db {
        Db::Sqlite(path) => {
            let mut c = sqlx::SqliteConnection::connect(&format!("sqlite://{path}"))
                .await
                .expect("open SQLite");
            sqlx::query_as(sql).fetch_all(&mut c).await.expect("query")
        }
        Db::Postgres(pg) => {
            let mut c = sqlx::PgConnection::connect(&pg.url).await.expect("connect");
            sqlx::query_as(sql).fetch_all(&mut c).await.expect("query")
        }
    }
}

/// The migrations recorded as applied: [[version, hex checksum]], in order.
async fn migrations(db: &Db) -> Value {
    let sql = "SELECT CAST(version AS TEXT), checksum FROM _sqlx_migrations \
               WHERE success ORDER BY version";
    let applied = rows(db, sql).await;
    json!(
        applied
            .iter()
            .map(|(v, sum)| json!([v.parse::<i64>().expect("version"), hex::encode(sum)]))
            .collect::<Vec<_>>()
    )
}

/// SHA-256 of every stored result blob, by job id.
async fn stored_results(db: &Db) -> BTreeMap<String, String> {
    let stored = rows(db, "SELECT job_id, body FROM results").await;
    stored.into_iter().map(|(id, b)| (id, sha256(&b))).collect()
}

/// This build's migrations of `backend`: (version, file name), in order.
fn migration_files(backend: &str) -> Vec<(i64, String)> {
    let mut v: Vec<(i64, String)> = std::fs::read_dir(repo().join("migrations").join(backend))
        .expect("migrations")
        .map(|e| e.expect("entry").file_name().into_string().expect("UTF-8"))
        .map(|f| {
            assert!(
                !f.contains(".down.") && !f.contains(".up."),
                "{backend}/{f}: migrations are forward-only (no down migrations)"
            );
            let n = f.split('_').next().expect("number");
            (n.parse().expect("numbered"), f)
        })
        .collect();
    v.sort();
    v
}

/// Every migration a fixture release recorded as applied is one of this
/// build's files, unchanged (sqlx records the SHA-384 of the file and refuses
/// to start when they differ): names a released migration edited in place or
/// deleted without starting a server.
#[test]
fn released_migrations_are_unchanged() {
    for (_, m) in releases() {
        for backend in ["sqlite", "postgres"] {
            let files = migration_files(backend);
            for applied in m["backends"][backend]["migrations"].as_array().unwrap() {
                let version = applied[0].as_i64().unwrap();
                let (_, file) = files
                    .iter()
                    .find(|(v, _)| *v == version)
                    .unwrap_or_else(|| {
                        panic!(
                            "{backend} migration {version} of release {} was deleted",
                            m["release"]
                        )
                    });
                let text =
                    std::fs::read(repo().join("migrations").join(backend).join(file)).unwrap();
                assert_eq!(
                    hex::encode(sha2::Sha384::digest(&text)),
                    applied[1].as_str().unwrap(),
                    "migrations/{backend}/{file} was applied by release {} and edited since: \
                     put the change in a new migration",
                    m["release"]
                );
            }
        }
    }
}

/// The client of a job's or input's first owner.
fn owner<'a>(users: &'a BTreeMap<String, reqwest::Client>, item: &Value) -> &'a reqwest::Client {
    &users[item["owners"][0].as_str().expect("owner")]
}

/// A result's JSON without what differs between two runs of the same job
/// (its compute time).
fn numbers_of(mut r: Value) -> Value {
    r["provenance"]
        .as_object_mut()
        .expect("provenance")
        .remove("timings");
    r
}

/// `request` of a fixture computed by a fresh server (SQLite, anonymous) on
/// the fixture's input files: its result JSON.
async fn fresh_result(dir: &Path, m: &Value, section: &Value, request: &Value) -> Value {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    for (input, stored) in m["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .zip(section["inputs"].as_array().unwrap())
    {
        let bytes = std::fs::read(dir.join(input["file"].as_str().unwrap())).expect("input file");
        let (route, ct) = (
            input["route"].as_str().unwrap(),
            input["content_type"].as_str().unwrap(),
        );
        let id = post_input(&c, &s, route, ct, bytes).await;
        assert_eq!(id, stored["id"], "{input}: the same content, the same id");
    }
    let id = submit(&c, &s, request).await;
    let v = wait_job(&c, &s, &id, 120).await;
    assert_eq!(v["status"], "succeeded", "{v}");
    get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await
}

/// Everything a release stored, read through `s` (started on `db`, which held
/// the migrations `before` when the fixture was opened).
async fn check(dir: &Path, m: &Value, backend: &str, s: &Server, db: &Db, before: &Value) {
    let section = &m["backends"][backend];
    let what = format!("release {} on {backend}", m["release"]);
    // Forward-only: the release's records stay as they were, this build's follow.
    let after = migrations(db).await;
    let after = after.as_array().unwrap();
    let before = before.as_array().unwrap();
    assert_eq!(
        &after[..before.len()],
        &before[..],
        "{what}: applied migrations changed"
    );
    let versions: Vec<i64> = after.iter().map(|v| v[0].as_i64().unwrap()).collect();
    let files: Vec<i64> = migration_files(backend).iter().map(|(v, _)| *v).collect();
    assert_eq!(versions, files, "{what}");
    let c = client();
    assert_eq!(
        c.get(s.url("/readyz")).send().await.unwrap().status(),
        200,
        "{what}"
    );

    // Tokens: every user as the release left them; the revoked one refused.
    let mut users = BTreeMap::new();
    for t in section["tokens"].as_array().unwrap() {
        let user = client_with_token(t["secret"].as_str().unwrap());
        let r = user.get(s.url("/v1/me")).send().await.unwrap();
        if t["revoked"] == true {
            assert_eq!(r.status(), 401, "{what}: {t}");
            continue;
        }
        let me: Value = r.json().await.unwrap();
        assert_eq!(
            (&me["user"], &me["role"]),
            (&t["name"], &t["role"]),
            "{what}"
        );
        users.insert(t["name"].as_str().unwrap().to_string(), user);
    }
    let listed = get_json(&users["admin"], s.url("/v1/tokens")).await;
    let listed = listed["tokens"].as_array().unwrap();
    assert_eq!(
        listed.len(),
        section["tokens"].as_array().unwrap().len(),
        "{what}"
    );
    for t in listed {
        let written = section["tokens"]
            .as_array()
            .unwrap()
            .iter()
            .find(|w| w["name"] == t["name"]);
        let written = written.unwrap_or_else(|| panic!("{what}: token {t} was not written"));
        assert_eq!(t["role"], written["role"], "{what}");
        assert_eq!(
            t["revoked_at"].is_string(),
            written["revoked"] == true,
            "{what}: {t}"
        );
    }

    // Inputs: each owner reads the same bytes.
    for (input, stored) in m["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .zip(section["inputs"].as_array().unwrap())
    {
        for o in stored["owners"].as_array().unwrap() {
            let url = s.url(&format!(
                "{}/{}",
                input["route"].as_str().unwrap(),
                stored["id"].as_str().unwrap()
            ));
            let (status, body) = get_bytes(&users[o.as_str().unwrap()], url).await;
            assert_eq!(
                (status, sha256(&body)),
                (200, stored["sha256"].as_str().unwrap().into()),
                "{what}: {stored}"
            );
        }
    }

    // Jobs: stored results byte for byte, labelled with their engine revision.
    let stored = stored_results(db).await;
    let jobs = section["jobs"].as_array().unwrap();
    for job in jobs {
        let id = job["id"].as_str().unwrap();
        let v = get_json(owner(&users, job), s.url(&format!("/v1/jobs/{id}"))).await;
        if job["name"] != "queued" {
            assert_eq!(v["status"], job["status"], "{what}: {job}");
        }
        assert_eq!(v["error"], job["error"], "{what}: {job}");
        if job["status"] != "succeeded" {
            continue;
        }
        assert_eq!(
            stored.get(id),
            job["stored_sha256"].as_str().map(str::to_string).as_ref(),
            "{what}: {id}"
        );
        let r = owner(&users, job)
            .get(s.url(&format!("/v1/jobs/{id}/result")))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{what}: {id}");
        assert_eq!(
            header_u32(&r, "engine-revision") as u64,
            job["engine_revision"].as_u64().unwrap()
        );
        assert_eq!(header_u32(&r, "engine-revision-current"), ENGINE_REVISION);
        let body = r.bytes().await.unwrap();
        assert_eq!(
            sha256(&body),
            job["result_sha256"].as_str().unwrap(),
            "{what}: result of {job}"
        );
    }

    // The queued job runs, to the numbers of a fresh run.
    let queued = jobs
        .iter()
        .find(|j| j["name"] == "queued")
        .expect("a queued job");
    let id = queued["id"].as_str().unwrap();
    let v = wait_job(owner(&users, queued), s, id, 120).await;
    assert_eq!(v["status"], "succeeded", "{what}: {v}");
    let got = get_json(
        owner(&users, queued),
        s.url(&format!("/v1/jobs/{id}/result")),
    )
    .await;
    let fresh = fresh_result(dir, m, section, &queued["request"]).await;
    if m["engine_revision"].as_u64() == Some(ENGINE_REVISION.into()) {
        assert_eq!(numbers_of(got), numbers_of(fresh), "{what}");
    } else {
        // Computed by this engine under the id its release gave it.
        assert_eq!(got["provenance"]["engine_revision"], ENGINE_REVISION);
        assert_eq!(
            numbers_of(got)["max_force"],
            numbers_of(fresh)["max_force"],
            "{what}"
        );
    }

    // Submitting a stored request again: the stored result (same revision),
    // or a new job computed by this engine (an older one).
    for job in jobs.iter().filter(|j| j["status"] == "succeeded") {
        let o = owner(&users, job);
        let r = o
            .post(s.url("/v1/jobs"))
            .json(&job["request"])
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 202, "{what}");
        let v: Value = r.json().await.unwrap();
        if job["engine_revision"].as_u64() == Some(ENGINE_REVISION.into()) {
            assert_eq!(
                (&v["id"], &v["cached"]),
                (&job["id"], &json!(true)),
                "{what}: {job}"
            );
        } else {
            assert_ne!(v["id"], job["id"], "{what}: {job}");
            let v = wait_job(o, s, v["id"].as_str().unwrap(), 120).await;
            assert_eq!(v["status"], "succeeded", "{what}: {v}");
        }
    }

    // The stored inputs take new work.
    let input_id = |name: &str| {
        section["inputs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|i| i["name"] == name)
            .unwrap()["id"]
            .clone()
    };
    let alice = &users["alice"];
    let new = json!({"kind": "motion_feasibility", "model": input_id("leg"), "motion": input_id("kick"),
                     "task": input_id("task"), "frames": {"every": 3}});
    let id = submit(alice, s, &new).await;
    let v = wait_job(alice, s, &id, 120).await;
    assert_eq!(v["status"], "succeeded", "{what}: {v}");
}

#[tokio::test]
async fn every_release_opens_on_sqlite() {
    for (dir, m) in releases() {
        let section = &m["backends"]["sqlite"];
        let tmp = std::sync::Arc::new(tempfile::tempdir().expect("tempdir"));
        let path = tmp.path().join("upgraded.db");
        std::fs::copy(dir.join(section["file"].as_str().unwrap()), &path).expect("copy fixture");
        let path = path.to_string_lossy().into_owned();
        let db = Db::Sqlite(path.clone());
        let before = migrations(&db).await;
        assert_eq!(before, section["migrations"], "the fixture's own records");
        let s = Server::on_sqlite_file(tmp, path, &["--workers", "1"]);
        check(&dir, &m, "sqlite", &s, &db, &before).await;
    }
}

/// psql restores a plain dump into `pg` (all of it, or nothing).
fn psql_restore(dump: &Path, pg: &PgDb) {
    let out = std::process::Command::new("psql")
        .args([
            "--quiet",
            "--no-psqlrc",
            "--single-transaction",
            "-v",
            "ON_ERROR_STOP=1",
        ])
        .arg("--dbname")
        .arg(&pg.url)
        .arg("--file")
        .arg(dump)
        .output()
        .expect("run psql (the PostgreSQL client tools)");
    assert!(
        out.status.success(),
        "psql: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[tokio::test]
async fn every_release_opens_on_postgres() {
    for (dir, m) in releases() {
        let section = &m["backends"]["postgres"];
        let pg = PgDb::create();
        psql_restore(&dir.join(section["file"].as_str().unwrap()), &pg);
        let db = Db::Postgres(pg.clone());
        let before = migrations(&db).await;
        assert_eq!(before, section["migrations"], "the fixture's own records");
        let s = Server::start_pg(&pg, &["--workers", "1"]);
        check(&dir, &m, "postgres", &s, &db, &before).await;
    }
}

/// A stored result as an earlier engine revision would have stored it: the
/// provenance of its header names `revision` and `job` (the layout of
/// result::codec: b"MFR2", header length, CRC-32 of the rest, header, frames).
fn relabelled(blob: &[u8], job: &str, revision: u32) -> Vec<u8> {
    assert_eq!(&blob[..4], b"MFR2");
    let hlen = u32::from_le_bytes(blob[4..8].try_into().unwrap()) as usize;
    let mut header: Value = serde_json::from_slice(&blob[12..12 + hlen]).expect("header");
    header["meta"]["provenance"]["engine_revision"] = json!(revision);
    header["meta"]["provenance"]["job"] = json!(job);
    let header = serde_json::to_vec(&header).unwrap();
    let len = (header.len() as u32).to_le_bytes();
    let mut crc = crc32fast::Hasher::new();
    crc.update(&len);
    crc.update(&header);
    crc.update(&blob[12 + hlen..]);
    let mut out = b"MFR2".to_vec();
    out.extend_from_slice(&len);
    out.extend_from_slice(&crc.finalize().to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(&blob[12 + hlen..]);
    out
}

/// Results of an older engine revision (stand-ins: the newest fixture's
/// optimum and queued jobs moved to the ids revision `ENGINE_REVISION - 1`
/// gives them, the result relabelled) are served as they were stored and
/// labelled with their revision; submitting the same request again queues a
/// new job (the id covers the revision) that this engine computes, and the old
/// result stays. A job queued under the older revision runs on this engine,
/// and its result says so.
#[tokio::test]
async fn older_engine_results_are_kept_labelled_and_recomputed_on_resubmit() {
    use sqlx::Connection;
    let old = ENGINE_REVISION - 1;
    let (dir, m) = releases().pop().unwrap();
    let section = &m["backends"]["sqlite"];
    let tmp = std::sync::Arc::new(tempfile::tempdir().expect("tempdir"));
    let path = tmp.path().join("older.db");
    std::fs::copy(dir.join(section["file"].as_str().unwrap()), &path).expect("copy fixture");
    let path = path.to_string_lossy().into_owned();
    let job = |name: &str| {
        section["jobs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|j| j["name"] == name)
            .unwrap()
            .clone()
    };
    let (optimum, queued) = (job("optimum"), job("queued"));
    let (mut moved, mut current_ids) = (BTreeMap::new(), BTreeMap::new());
    // Foreign keys off: a job's id is changed in every table that names it.
    let options = sqlx::sqlite::SqliteConnectOptions::new()
        .filename(&path)
        .foreign_keys(false);
    let mut c = sqlx::SqliteConnection::connect_with(&options)
        .await
        .unwrap();
    for j in [&optimum, &queued] {
        let id = j["id"].as_str().unwrap();
        let params: String = sqlx::query_scalar("SELECT params FROM jobs WHERE id = $1")
            .bind(id)
            .fetch_one(&mut c)
            .await
            .unwrap();
        let params: Value = serde_json::from_str(&params).unwrap();
        let id_at = |revision: u32| {
            musclefeas::model::content_id("j_", &json!({"params": params, "engine": revision}))
        };
        let older = id_at(old);
        current_ids.insert(
            j["name"].as_str().unwrap().to_string(),
            id_at(ENGINE_REVISION),
        );
        for sql in [
            "UPDATE jobs SET id = $1 WHERE id = $2",
            "UPDATE job_owners SET job_id = $1 WHERE job_id = $2",
            "UPDATE results SET job_id = $1 WHERE job_id = $2",
        ] {
            sqlx::query(sql)
                .bind(&older)
                .bind(id)
                .execute(&mut c)
                .await
                .unwrap();
        }
        let blob: Option<Vec<u8>> =
            sqlx::query_scalar("SELECT body FROM results WHERE job_id = $1")
                .bind(&older)
                .fetch_optional(&mut c)
                .await
                .unwrap();
        if let Some(blob) = blob {
            sqlx::query("UPDATE results SET body = $1 WHERE job_id = $2")
                .bind(relabelled(&blob, &older, old))
                .bind(&older)
                .execute(&mut c)
                .await
                .unwrap();
        }
        moved.insert(j["name"].as_str().unwrap().to_string(), older);
    }
    c.close().await.unwrap();
    let s = Server::on_sqlite_file(tmp, path, &["--workers", "1"]);
    let token = |name: &str| {
        let t = section["tokens"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["name"] == name)
            .unwrap();
        client_with_token(t["secret"].as_str().unwrap())
    };
    let (alice, bob) = (token("alice"), token("bob"));
    let read = |who: reqwest::Client, id: String| {
        let url = s.url(&format!("/v1/jobs/{id}/result"));
        async move {
            let r = who.get(url).send().await.unwrap();
            assert_eq!(r.status(), 200);
            let labels = (
                header_u32(&r, "engine-revision"),
                header_u32(&r, "engine-revision-current"),
            );
            (labels, r.json::<Value>().await.unwrap())
        }
    };
    let older = moved["optimum"].clone();
    let (labels, kept) = read(alice.clone(), older.clone()).await;
    assert_eq!(labels, (old, ENGINE_REVISION));
    assert_eq!(kept["provenance"]["engine_revision"], old);
    let again = post_job(&alice, &s, &optimum["request"]).await;
    let current = current_ids["optimum"].clone();
    assert_eq!(
        (&again["id"], &again["cached"]),
        (&json!(current), &json!(false)),
        "{again}"
    );
    let v = wait_job(&alice, &s, &current, 60).await;
    assert_eq!(v["status"], "succeeded", "{v}");
    let (labels, new) = read(alice.clone(), current).await;
    assert_eq!(labels, (ENGINE_REVISION, ENGINE_REVISION));
    let without = |mut r: Value| {
        r.as_object_mut().unwrap().remove("provenance");
        r
    };
    assert_eq!(
        without(kept.clone()),
        without(new),
        "the engine did not change in fact"
    );
    let (labels, still) = read(alice.clone(), older).await;
    assert_eq!(
        (labels, still),
        ((old, ENGINE_REVISION), kept),
        "the older result stays"
    );
    let waiting = moved["queued"].clone();
    let v = wait_job(&bob, &s, &waiting, 60).await;
    assert_eq!(v["status"], "succeeded", "{v}");
    let (labels, ran) = read(bob.clone(), waiting.clone()).await;
    assert_eq!(labels, (ENGINE_REVISION, ENGINE_REVISION));
    assert_eq!(ran["provenance"]["job"], json!(waiting));
}
