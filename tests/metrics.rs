//! `/metrics` over real HTTP: the exposition parses as Prometheus text (a small
//! parser below checks every line), its counters move after a job by the
//! amounts computed independently (LPs of a sweep: 1 + 2 x alphas x muscles
//! per direction), routes are labelled by their matched path, it is for
//! administrators once tokens exist, a worker process serves its own with
//! `--metrics-listen`, and `--log-format json` writes one JSON object per line.

use crate::common;

use std::collections::HashMap;
use std::time::{Duration, Instant};

use common::*;

/// One sample: its name, labels and value.
#[derive(Debug, Clone, PartialEq)]
struct Sample {
    name: String,
    labels: Vec<(String, String)>,
    value: f64,
}

/// The samples of a Prometheus text exposition (format 0.0.4), checking every
/// line: `# HELP name text`, `# TYPE name kind` (before the family's samples,
/// once), or `name{label="value",...} value` with a declared family.
fn parse(text: &str) -> Vec<Sample> {
    let mut types: HashMap<String, String> = HashMap::new();
    let mut samples = vec![];
    for line in text.lines().filter(|l| !l.is_empty()) {
        if let Some(rest) = line.strip_prefix("# ") {
            let mut parts = rest.splitn(3, ' ');
            let (what, name) = (parts.next().unwrap(), parts.next().expect("a metric name"));
            assert!(valid_name(name), "bad metric name in {line:?}");
            if what == "TYPE" {
                let kind = parts.next().expect("a type");
                assert!(
                    ["counter", "gauge", "histogram", "summary", "untyped"].contains(&kind),
                    "{line:?}"
                );
                assert!(
                    types.insert(name.into(), kind.into()).is_none(),
                    "TYPE twice: {line:?}"
                );
            } else {
                assert_eq!(what, "HELP", "{line:?}");
            }
            continue;
        }
        let (series, value) = line
            .rsplit_once(' ')
            .unwrap_or_else(|| panic!("no value: {line:?}"));
        let value: f64 = match value {
            "+Inf" => f64::INFINITY,
            "-Inf" => f64::NEG_INFINITY,
            v => v
                .parse()
                .unwrap_or_else(|_| panic!("bad value in {line:?}")),
        };
        let (name, labels) = match series.split_once('{') {
            None => (series, vec![]),
            Some((name, rest)) => (
                name,
                labels(rest.strip_suffix('}').expect("closing brace"), line),
            ),
        };
        assert!(valid_name(name), "bad metric name in {line:?}");
        let family = ["_bucket", "_sum", "_count"]
            .iter()
            .find_map(|s| {
                name.strip_suffix(s)
                    .filter(|f| types.get(*f).is_some_and(|t| t == "histogram"))
            })
            .unwrap_or(name);
        assert!(types.contains_key(family), "no TYPE before {line:?}");
        samples.push(Sample {
            name: name.into(),
            labels,
            value,
        });
    }
    samples
}

fn valid_name(name: &str) -> bool {
    let mut chars = name.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_' || c == ':')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':')
}

/// `a="x",b="y\"z"` into pairs, unescaping `\\`, `\"` and `\n`.
fn labels(text: &str, line: &str) -> Vec<(String, String)> {
    let mut out = vec![];
    let mut rest = text;
    while !rest.is_empty() {
        let (key, after) = rest
            .split_once("=\"")
            .unwrap_or_else(|| panic!("bad labels in {line:?}"));
        assert!(valid_name(key), "bad label name in {line:?}");
        let (mut value, mut chars) = (String::new(), after.char_indices());
        let end = loop {
            match chars.next() {
                Some((_, '\\')) => match chars.next() {
                    Some((_, 'n')) => value.push('\n'),
                    Some((_, c @ ('\\' | '"'))) => value.push(c),
                    other => panic!("bad escape {other:?} in {line:?}"),
                },
                Some((i, '"')) => break i,
                Some((_, c)) => value.push(c),
                None => panic!("unterminated label value in {line:?}"),
            }
        };
        out.push((key.to_string(), value));
        rest = after[end + 1..]
            .strip_prefix(',')
            .unwrap_or(&after[end + 1..]);
    }
    out
}

/// The value of the sample `name` whose labels include `want` (0 when absent).
fn value(samples: &[Sample], name: &str, want: &[(&str, &str)]) -> f64 {
    samples
        .iter()
        .filter(|s| s.name == name)
        .filter(|s| {
            want.iter()
                .all(|(k, v)| s.labels.iter().any(|(sk, sv)| sk == k && sv == v))
        })
        .map(|s| s.value)
        .sum()
}

async fn scrape(c: &reqwest::Client, url: String) -> Vec<Sample> {
    let r = c.get(url).send().await.expect("GET /metrics");
    assert_eq!(r.status(), 200);
    let ct = r.headers()["content-type"].to_str().unwrap().to_string();
    assert_eq!(ct, "text/plain; version=0.0.4; charset=utf-8");
    parse(&r.text().await.unwrap())
}

/// After one sweep of 300 directions at one alpha and one muscle, the counters
/// moved by 300 directions and 300 x 3 LPs; the job, queue, pool and request
/// metrics are there; routes are matched paths, not URLs with ids.
#[tokio::test]
async fn metrics_parse_and_count_a_job() {
    const DIRS: usize = 300;
    let s = Server::start(&[]);
    let c = client();
    let before = scrape(&c, s.url("/metrics")).await;
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let id = submit(&c, &s, &sweep(&model, DIRS, "fast")).await;
    assert_eq!(wait_job(&c, &s, &id, 120).await["status"], "succeeded");
    let after = scrape(&c, s.url("/metrics")).await;
    let moved = |name: &str| {
        value(&after, name, &[("kind", "vectormap")])
            - value(&before, name, &[("kind", "vectormap")])
    };
    assert_eq!(moved("musclefeas_work_units_total"), DIRS as f64);
    // The max-force LP and the two bounds of one muscle at one alpha per direction.
    assert_eq!(moved("musclefeas_lps_total"), (DIRS * 3) as f64);
    assert_eq!(moved("musclefeas_pieces_computed_total"), 1.0);
    assert_eq!(
        value(
            &after,
            "musclefeas_jobs",
            &[("kind", "vectormap"), ("state", "succeeded")]
        ),
        1.0
    );
    assert_eq!(value(&after, "musclefeas_queue_depth", &[]), 0.0);
    assert_eq!(
        value(&after, "musclefeas_oldest_queued_job_age_seconds", &[]),
        0.0
    );
    assert_eq!(value(&after, "musclefeas_database_up", &[]), 1.0);
    assert!(value(&after, "musclefeas_db_pool_max_connections", &[]) >= 1.0);
    assert_eq!(
        value(&after, "musclefeas_workers", &[("state", "alive")]),
        1.0
    );
    let submitted = [("method", "POST"), ("route", "/v1/jobs"), ("status", "202")];
    assert_eq!(
        value(&after, "musclefeas_http_requests_total", &submitted),
        1.0
    );
    let polls = [
        ("method", "GET"),
        ("route", "/v1/jobs/{id}"),
        ("status", "200"),
    ];
    assert!(value(&after, "musclefeas_http_requests_total", &polls) >= 1.0);
    for sample in &after {
        assert!(
            sample.labels.iter().all(|(_, v)| !v.contains(&id)),
            "a raw URL as a label: {sample:?}"
        );
    }
    // A histogram's buckets are cumulative and end at its count.
    let route = [("method", "GET"), ("route", "/v1/jobs/{id}")];
    let buckets: Vec<f64> = after
        .iter()
        .filter(|x| x.name == "musclefeas_http_request_duration_seconds_bucket")
        .filter(|x| {
            route
                .iter()
                .all(|(k, v)| x.labels.iter().any(|(a, b)| a == k && b == v))
        })
        .map(|x| x.value)
        .collect();
    assert!(
        buckets.len() > 5 && buckets.windows(2).all(|w| w[0] <= w[1]),
        "{buckets:?}"
    );
    let count = value(
        &after,
        "musclefeas_http_request_duration_seconds_count",
        &route,
    );
    assert_eq!(*buckets.last().unwrap(), count);
}

/// A job queued behind a running one shows in the queue depth and the oldest
/// queued job's age; scrapes stay fast while a sweep saturates the cores.
/// Prints the scrape time (median and worst of 20).
#[tokio::test]
async fn metrics_show_the_queue_and_scrape_fast_under_load() {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    // By clarabel: about half a minute of both cores, so it still runs when
    // the scrapes are done (then it is cancelled).
    let running = submit(&c, &s, &sweep(&model, 200_000, "reference")).await;
    poll_job(&c, &s, &running, 60, |v| v["status"] == "running")
        .await
        .expect("running");
    let queued = submit(&c, &s, &sweep(&model, 1000, "fast")).await;
    tokio::time::sleep(Duration::from_millis(1100)).await;
    let mut times = vec![];
    let mut last = vec![];
    for _ in 0..20 {
        let t = Instant::now();
        last = scrape(&c, s.url("/metrics")).await;
        times.push(t.elapsed().as_secs_f64());
    }
    assert_eq!(value(&last, "musclefeas_queue_depth", &[]), 1.0);
    assert!(value(&last, "musclefeas_oldest_queued_job_age_seconds", &[]) >= 1.0);
    assert_eq!(
        value(&last, "musclefeas_jobs", &[("state", "running")]),
        1.0
    );
    let worst = times.iter().cloned().fold(0.0, f64::max);
    let median = median(times);
    eprintln!(
        "/metrics scrape during a sweep: median {:.1} ms, worst {:.1} ms (20 scrapes)",
        median * 1e3,
        worst * 1e3
    );
    assert!(median < 0.5, "median scrape {median} s");
    for id in [&running, &queued] {
        c.delete(s.url(&format!("/v1/jobs/{id}")))
            .send()
            .await
            .unwrap();
    }
}

/// Once tokens exist, `/metrics` needs an administrator's.
#[tokio::test]
async fn metrics_are_for_administrators_once_tokens_exist() {
    let s = Server::start(&[]);
    let admin = create_token(&s, "ops", "admin");
    let reader = create_token(&s, "alice", "read");
    let r = client().get(s.url("/metrics")).send().await.unwrap();
    problem(r, 401).await;
    let r = client_with_token(&reader)
        .get(s.url("/metrics"))
        .send()
        .await
        .unwrap();
    problem(r, 403).await;
    let samples = scrape(&client_with_token(&admin), s.url("/metrics")).await;
    assert_eq!(value(&samples, "musclefeas_database_up", &[]), 1.0);
}

/// A worker process (no HTTP API) serves its own counters on `--metrics-listen`.
#[tokio::test]
async fn a_worker_serves_its_counters_on_metrics_listen() {
    let db = PgDb::create();
    let api = Server::start_pg(&db, &["--workers", "0"]);
    let w = Worker::single(
        &db,
        &["--metrics-listen", "127.0.0.1:0", "--poll-s", "0.05"],
    );
    let line = wait_log(&w.log, 10, |l| l.contains("metrics listening"))
        .await
        .expect("metrics listening");
    let addr: String = line
        .lines()
        .find(|l| l.contains("metrics listening"))
        .and_then(|l| l.split_whitespace().find_map(|w| w.strip_prefix("addr=")))
        .expect("addr=")
        .to_string();
    let c = client();
    let model = post_model(&c, &api, model_bytes("cat-birdy.json")).await;
    let id = submit(&c, &api, &sweep(&model, 256, "fast")).await;
    assert_eq!(wait_job(&c, &api, &id, 120).await["status"], "succeeded");
    let samples = scrape(&c, format!("http://{addr}/metrics")).await;
    assert_eq!(
        value(
            &samples,
            "musclefeas_work_units_total",
            &[("kind", "vectormap")]
        ),
        256.0
    );
    assert_eq!(
        value(&samples, "musclefeas_jobs", &[("state", "succeeded")]),
        1.0
    );
}

/// `--log-format json`: every line the server writes is a JSON object with a
/// level and its fields (the ready line carries the address).
#[tokio::test]
async fn json_logs_are_one_object_per_line() {
    use std::io::BufRead;
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("t.db");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--log-format",
            "json",
            "--database",
        ])
        .arg(&db)
        .env("RUST_LOG", "info")
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let mut seen = 0;
    let ready = loop {
        let line = lines.next().expect("a ready line").unwrap();
        let v: serde_json::Value =
            serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"));
        assert!(
            v["level"].is_string() && v["fields"].is_object() && v["timestamp"].is_string(),
            "{line}"
        );
        seen += 1;
        if v["fields"]["message"] == "musclefeas ready" {
            break v;
        }
    };
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(ready["level"], "INFO");
    assert!(
        ready["fields"]["addr"]
            .as_str()
            .unwrap()
            .starts_with("127.0.0.1:"),
        "{ready}"
    );
    assert!(seen >= 1);
}
