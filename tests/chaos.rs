//! Chaos soak: three users submit small jobs of every kind, poll them, read
//! their results (whole, narrowed, CSV/NPY/NPZ) and cancel some, while faults
//! land at random (seeded) moments ([`rig::Rig::chaos`]): on PostgreSQL, two
//! API and four worker processes, kill -9 of a worker or an API process
//! (restarted), SIGSTOP of a worker (resumed later, or never) and one
//! `pg_ctl -m fast restart`; on SQLite, kill -9 of the one server while job
//! submissions are in flight. Then:
//!
//! - every job is finished, none failed;
//! - no job is seen running longer than lease + 30 s after the last fault
//!   before that look;
//! - each succeeded result equals the same request run undisturbed on a
//!   SQLite server: the JSON member for member without its `provenance`
//!   (timings, threads), each table form (CSV, NPY, NPZ) byte for byte;
//! - no response is a 5xx but a 503 with Retry-After while PostgreSQL is
//!   down; no transport error but from a process killed while asked;
//! - no request takes longer than [`BOUND`];
//! - no process logged a panic.
//!
//! `MUSCLEFEAS_CHAOS_SECONDS` sets the PostgreSQL soak's length (default 100;
//! the SQLite one runs a third of it), `MUSCLEFEAS_CHAOS_SEED` replays a
//! schedule. The counts are printed (run with `--nocapture`).

mod rig;
mod users;

use crate::common;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use common::*;
use rig::{FaultKind, LEASE_S, Rig, Rng, Shared};
use serde_json::Value;
use users::{Inputs, finished, monitor, narrowed, post_inputs, user};

/// Longest any request may take: the pool's acquire timeout (5 s) while the
/// database is down, plus margin for a loaded machine. Clients give up after 30 s.
const BOUND: Duration = Duration::from_secs(10);

/// Seconds from the end of the load within which every job must be finished.
const DRAIN_S: u64 = 120;

fn seconds() -> u64 {
    std::env::var("MUSCLEFEAS_CHAOS_SECONDS")
        .ok()
        .map(|s| s.parse().expect("MUSCLEFEAS_CHAOS_SECONDS: whole seconds"))
        .unwrap_or(100)
}

fn seed() -> u64 {
    std::env::var("MUSCLEFEAS_CHAOS_SEED")
        .ok()
        .map(|s| s.parse().expect("MUSCLEFEAS_CHAOS_SEED: an integer"))
        .unwrap_or_else(|| {
            let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH);
            t.expect("clock").as_nanos() as u64
        })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn on_postgres() {
    soak(Backend::Postgres, seconds()).await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn on_sqlite() {
    soak(Backend::Sqlite, seconds().div_ceil(3)).await
}

async fn soak(backend: Backend, secs: u64) {
    let seed = seed();
    eprintln!("chaos soak on {backend:?} for {secs} s, seed {seed} (MUSCLEFEAS_CHAOS_SEED)");
    let mut rng = Rng::new(seed);
    let mut tokens = vec![];
    let create = |s: &Server| {
        for (name, role) in [
            ("ann", "submit"),
            ("bob", "submit"),
            ("cy", "submit"),
            ("ops", "admin"),
        ] {
            tokens.push(create_token(s, name, role));
        }
    };
    let mut rig = match backend {
        Backend::Postgres => Rig::postgres(create),
        Backend::Sqlite => Rig::sqlite(create),
    };
    let clients: Vec<reqwest::Client> = tokens
        .iter()
        .map(|t| client_with_token_timeout(t, Duration::from_secs(30)))
        .collect();
    let admin = clients[3].clone();
    rig.admin = Some(admin.clone());
    let shared = rig.shared.clone();
    let inputs = post_inputs(&shared, &clients[0]).await;
    let tables = tables(&shared, &admin).await;
    let mut load = vec![];
    for c in &clients[..3] {
        let (shared, c, rng) = (shared.clone(), c.clone(), Rng::new(rng.next()));
        let (inputs, tables) = (inputs.clone(), tables.clone());
        load.push(tokio::spawn(async move {
            let own = post_inputs(&shared, &c).await;
            assert_eq!(own.leg, inputs.leg, "inputs are content-addressed");
            user(shared, c, rng, inputs, tables).await
        }));
    }
    let looked = Arc::new(AtomicBool::new(false));
    let looks = tokio::spawn(monitor(shared.clone(), admin.clone(), looked.clone()));
    rig.chaos(Duration::from_secs(secs), &mut rng).await;
    shared.stop.store(true, Ordering::Relaxed);
    for u in load {
        u.await.expect("a user's task");
    }
    rig.resume();
    let load_end = shared.now();
    let states = drain(&shared, &admin).await;
    let drained = shared.now() - load_end;
    looked.store(true, Ordering::Relaxed);
    let spans = looks.await.expect("the monitor");

    let mut wrong = vec![];
    let succeeded: Vec<(String, Value)> = {
        let jobs = shared.jobs.lock().unwrap();
        states
            .iter()
            .filter(|(_, s)| s.0 == "succeeded")
            .map(|(id, _)| (id.clone(), jobs[id].clone()))
            .collect()
    };
    for (id, (status, error)) in &states {
        if !finished(status) || status == "failed" {
            wrong.push(format!("job {id} ended {status}: {error}"));
        }
    }
    let worst_stuck = check_running(&shared, &spans, &mut wrong);
    check_calls(&shared, &mut wrong);
    for log in &rig.logs {
        let log = log.lock().unwrap();
        if let Some(line) = log.lines().find(|l| l.contains("panicked")) {
            wrong.push(format!("a process panicked: {line}"));
        }
    }
    let compared =
        same_as_undisturbed(&shared, &admin, &inputs, &tables, &succeeded, &mut wrong).await;
    report(&shared, &states, worst_stuck, drained, compared);
    drop(rig);
    assert!(
        wrong.is_empty(),
        "{} problems:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}

/// The table forms (`?format=`) of each kind, from `/v1/kinds`.
async fn tables(shared: &Shared, c: &reqwest::Client) -> BTreeMap<String, Vec<String>> {
    let r = shared
        .call_until(c, "GET /v1/kinds", 60, |c, b| {
            c.get(format!("{b}/v1/kinds"))
        })
        .await
        .expect("GET /v1/kinds");
    let v: Value = serde_json::from_slice(&r.body).unwrap();
    let mut out = BTreeMap::new();
    for k in v["kinds"].as_array().unwrap() {
        let forms = k["tables"].as_array().unwrap();
        out.insert(
            k["name"].as_str().unwrap().to_string(),
            forms
                .iter()
                .map(|f| f.as_str().unwrap().to_string())
                .collect(),
        );
    }
    out
}

/// Each job's final status and error, polled until all are finished or
/// [`DRAIN_S`] pass (then the unfinished ones' last status).
async fn drain(shared: &Shared, admin: &reqwest::Client) -> BTreeMap<String, (String, String)> {
    let ids: Vec<String> = shared.jobs.lock().unwrap().keys().cloned().collect();
    let mut states = BTreeMap::new();
    let deadline = shared.now() + Duration::from_secs(DRAIN_S);
    for id in ids {
        loop {
            let url = |b: &str| format!("{b}/v1/jobs/{id}");
            let got = shared
                .call_until(admin, "GET /v1/jobs/{id}", 30, |c, b| c.get(url(b)))
                .await;
            let v: Value = got.map_or(Value::Null, |r| {
                serde_json::from_slice(&r.body).unwrap_or_default()
            });
            let status = v["status"].as_str().unwrap_or("unknown").to_string();
            let error = v["error"].as_str().unwrap_or_default().to_string();
            let done = finished(&status) || shared.now() > deadline;
            if done {
                states.insert(id.clone(), (status, error));
                break;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }
    states
}

/// The end of the latest fault at or before `t` (a restart's outage ends when
/// the service answers again).
fn last_fault_before(shared: &Shared, t: Duration) -> Duration {
    let faults = shared.faults.lock().unwrap();
    faults
        .iter()
        .filter(|f| f.at <= t)
        .map(|f| f.recovered.unwrap_or(f.at).min(t))
        .max()
        .unwrap_or_default()
}

/// Each span a job was seen running lasted at most lease + 30 s beyond the
/// later of its start and the last fault; returns the longest such time.
fn check_running(shared: &Shared, spans: &users::Spans, wrong: &mut Vec<String>) -> Duration {
    let limit = Duration::from_secs(LEASE_S + 30);
    let mut worst = Duration::ZERO;
    for (id, from, last) in spans {
        let since = (*from).max(last_fault_before(shared, *last));
        let stuck = *last - since;
        worst = worst.max(stuck);
        if stuck > limit {
            wrong.push(format!(
                "job {id} was running from {:.1} s to {:.1} s, {:.1} s after the last fault",
                from.as_secs_f64(),
                last.as_secs_f64(),
                stuck.as_secs_f64()
            ));
        }
    }
    worst
}

/// Every exchange within [`BOUND`]; 5xx only as 503 with Retry-After while
/// PostgreSQL was down (2 s of slack either side); transport errors only from
/// processes killed meanwhile.
fn check_calls(shared: &Shared, wrong: &mut Vec<String>) {
    let down = shared.db_down.lock().unwrap().clone();
    let slack = Duration::from_secs(2);
    let in_outage = |at: Duration, took: Duration| {
        down.iter()
            .any(|(from, to)| at + took + slack >= *from && at <= *to + slack)
    };
    let paused: Vec<Duration> = (shared.faults.lock().unwrap().iter())
        .filter(|f| {
            matches!(
                f.kind,
                FaultKind::PauseWorker | FaultKind::PauseWorkerForever
            )
        })
        .map(|f| f.at)
        .collect();
    // A paused worker's session may hold row locks until PostgreSQL ends it
    // (idle_in_transaction_session_timeout 5 s); a request waiting for them
    // answers 503 with Retry-After after lock_timeout (2 s).
    let behind_pause = |at: Duration| {
        paused
            .iter()
            .any(|&p| at + slack >= p && at <= p + Duration::from_secs(7))
    };
    for c in shared.calls.lock().unwrap().iter() {
        let when = format!("{} at {:.2} s", c.route, c.at.as_secs_f64());
        if c.took > BOUND {
            wrong.push(format!("{when} took {:.2} s", c.took.as_secs_f64()));
        }
        match &c.outcome {
            Ok((503, true)) if in_outage(c.at, c.took) => {}
            Ok((503, true)) if behind_pause(c.at) => eprintln!(
                "{when}: 503 with Retry-After after {:.2} s, within 7 s of a worker's pause",
                c.took.as_secs_f64()
            ),
            Ok((status, retry)) if *status >= 500 => {
                wrong.push(format!("{when}: {status} (Retry-After: {retry})"))
            }
            Err(e) if !c.killed => wrong.push(format!("{when}: {e}")),
            _ => {}
        }
    }
}

/// Runs every succeeded request again on a fresh SQLite server, undisturbed,
/// and compares each form of its result; returns the number of forms compared.
async fn same_as_undisturbed(
    soak: &Shared,
    admin: &reqwest::Client,
    inputs: &Inputs,
    tables: &BTreeMap<String, Vec<String>>,
    succeeded: &[(String, Value)],
    wrong: &mut Vec<String>,
) -> usize {
    let mut opts = vec!["--workers", "2", "--threads", "2"];
    opts.extend(rig::API_OPTS);
    let s = Server::start(&opts);
    let quiet = Shared::new();
    *quiet.apis.lock().unwrap() = vec![rig::ApiSlot {
        base: s.base.clone(),
        up: true,
        generation: 0,
    }];
    let c = client();
    let same = post_inputs(&quiet, &c).await;
    assert_eq!(
        (&same.leg, &same.cats, &same.motion, &same.task),
        (&inputs.leg, &inputs.cats, &inputs.motion, &inputs.task)
    );
    let mut compared = 0;
    for batch in succeeded.chunks(40) {
        for (id, body) in batch {
            let r = quiet
                .call_until(&c, "POST /v1/jobs", 60, |c, b| {
                    c.post(format!("{b}/v1/jobs")).json(body)
                })
                .await
                .expect("submitted undisturbed");
            let v: Value = serde_json::from_slice(&r.body).unwrap();
            assert_eq!(
                v["id"],
                id.as_str(),
                "the same request has the same id: {body}"
            );
        }
        for (id, body) in batch {
            let v = wait_job(&c, &s, id, 300).await;
            assert_eq!(v["status"], "succeeded", "undisturbed {body}: {v}");
            let mut forms = vec![String::new()];
            forms.extend(narrowed(body, inputs).map(str::to_string));
            forms.extend(
                tables[body["kind"].as_str().unwrap()]
                    .iter()
                    .map(|f| format!("?format={f}")),
            );
            for q in forms {
                let url = |b: &str| format!("{b}/v1/jobs/{id}/result{q}");
                let got = soak
                    .call_until(admin, "GET /v1/jobs/{id}/result", 60, |c, b| c.get(url(b)))
                    .await;
                let want = quiet
                    .call_until(&c, "GET /v1/jobs/{id}/result", 60, |c, b| c.get(url(b)))
                    .await;
                let (Some(got), Some(want)) = (got, want) else {
                    wrong.push(format!("result{q} of {id} not read"));
                    continue;
                };
                compared += 1;
                let equal = if q.starts_with("?format=") {
                    got.body == want.body
                } else {
                    without_provenance(&got.body) == without_provenance(&want.body)
                };
                if got.status != 200 || want.status != 200 || !equal {
                    wrong.push(format!(
                        "result{q} of {body} ({id}): {} bytes ({}) after the soak, {} bytes ({}) undisturbed",
                        got.body.len(),
                        got.status,
                        want.body.len(),
                        want.status
                    ));
                }
            }
        }
    }
    compared
}

fn without_provenance(body: &[u8]) -> Value {
    let mut v: Value = serde_json::from_slice(body).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.remove("provenance");
    }
    v
}

/// Prints the soak's counts: jobs by kind and final state, faults of each
/// kind, requests by outcome, the slowest request, the worst recovery.
fn report(
    shared: &Shared,
    states: &BTreeMap<String, (String, String)>,
    worst_stuck: Duration,
    drained: Duration,
    compared: usize,
) {
    let jobs = shared.jobs.lock().unwrap();
    let mut by_kind: BTreeMap<(String, String), usize> = BTreeMap::new();
    for (id, (status, _)) in states {
        let kind = jobs[id]["kind"].as_str().unwrap().to_string();
        *by_kind.entry((kind, status.clone())).or_default() += 1;
    }
    let mut out = format!("chaos soak: {} jobs\n", states.len());
    for ((kind, status), n) in &by_kind {
        out += &format!("  {kind:<20} {status:<10} {n}\n");
    }
    let faults = shared.faults.lock().unwrap();
    let mut by_fault: BTreeMap<FaultKind, (usize, Duration)> = BTreeMap::new();
    for f in faults.iter() {
        let e = by_fault.entry(f.kind).or_default();
        e.0 += 1;
        if let Some(back) = f.recovered {
            e.1 = e.1.max(back - f.at);
        }
    }
    for w in shared.watches.lock().unwrap().iter() {
        let kind = faults.iter().find(|f| f.at == w.fault).map(|f| f.kind);
        if let (Some(kind), Some(done)) = (kind, w.finished) {
            let e = by_fault.entry(kind).or_default();
            e.1 = e.1.max(done - w.fault);
        }
    }
    out += "faults (count, worst recovery: the service answering again, or a held job finished):\n";
    for (kind, (n, worst)) in &by_fault {
        let kind = format!("{kind:?}");
        out += &format!("  {kind:<20} {n:>4}  {:.2} s\n", worst.as_secs_f64());
    }
    let watched = shared.watches.lock().unwrap().len();
    let times: Vec<String> = (faults.iter())
        .map(|f| format!("{:?}@{:.1}", f.kind, f.at.as_secs_f64()))
        .collect();
    out += &format!(
        "  ({watched} jobs held by faulted workers; at: {})\n",
        times.join(" ")
    );
    let calls = shared.calls.lock().unwrap();
    let mut by_status: BTreeMap<String, usize> = BTreeMap::new();
    for c in calls.iter() {
        let key = match &c.outcome {
            Ok((s, _)) => s.to_string(),
            Err(_) if c.killed => "lost to a kill".into(),
            Err(_) => "transport error".into(),
        };
        *by_status.entry(key).or_default() += 1;
    }
    let mut took: Vec<f64> = calls.iter().map(|c| c.took.as_secs_f64()).collect();
    took.sort_by(f64::total_cmp);
    let pct = |p: f64| {
        took.get(((took.len() as f64 - 1.0) * p) as usize)
            .copied()
            .unwrap_or(0.0)
    };
    out += &format!("requests: {} ({by_status:?})\n", calls.len());
    out += &format!(
        "  latency: median {:.3} s, p99 {:.3} s, max {:.3} s (bound {} s)\n",
        pct(0.5),
        pct(0.99),
        pct(1.0),
        BOUND.as_secs()
    );
    out += &format!(
        "longest running after a fault: {:.1} s (limit {} s); drained {:.1} s after the load; {compared} result forms compared with an undisturbed run\n",
        worst_stuck.as_secs_f64(),
        LEASE_S + 30,
        drained.as_secs_f64()
    );
    eprint!("{out}");
}
