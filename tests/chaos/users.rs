//! The load of a soak: users who post inputs, submit small jobs of every kind,
//! poll them, read their results (whole, narrowed, as tables) and cancel some;
//! and a monitor that records how long each job is seen running and when the
//! jobs a faulted worker held finish.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use serde_json::{Value, json};

use super::rig::{Rng, Shared};
use crate::common::*;

/// Jobs a user keeps unfinished at once (so the queue drains soon after the load).
const ACTIVE_PER_USER: usize = 4;

/// The ids of the inputs every user posts (content-addressed: the same for all).
#[derive(Clone)]
pub struct Inputs {
    pub leg: String,
    pub cats: Vec<String>,
    pub motion: String,
    pub task: String,
}

fn example(file: &str) -> Vec<u8> {
    std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples")
            .join(file),
    )
    .expect("example file")
}

/// Posts `bytes` to `route` until it is stored; returns its id.
async fn post_input(
    shared: &Shared,
    c: &reqwest::Client,
    route: &'static str,
    content_type: &'static str,
    bytes: Vec<u8>,
) -> String {
    let r = shared
        .call_until(c, route, 120, |c, b| {
            c.post(format!("{b}{route}"))
                .header("content-type", content_type)
                .body(bytes.clone())
        })
        .await
        .unwrap_or_else(|| panic!("{route}: not stored within 120 s"));
    assert!((200..300).contains(&r.status), "{route}: {}", r.status);
    let v: Value = serde_json::from_slice(&r.body).expect("JSON");
    v["id"].as_str().expect("id").to_string()
}

/// The demo leg, the three cats, the demo kick and the demo task.
pub async fn post_inputs(shared: &Shared, c: &reqwest::Client) -> Inputs {
    let json = "application/json";
    let mut cats = vec![];
    for cat in CATS {
        cats.push(post_input(shared, c, "/v1/models", json, model_bytes(cat)).await);
    }
    Inputs {
        leg: post_input(shared, c, "/v1/models", json, demo_model()).await,
        cats,
        motion: post_input(
            shared,
            c,
            "/v1/motions",
            "text/plain",
            example("demo-kick.mot"),
        )
        .await,
        task: post_input(shared, c, "/v1/tasks", json, example("demo-task.json")).await,
    }
}

/// A small request of a random kind (each of the nine equally often), with
/// sizes drawn so that many distinct jobs run, most within a second.
pub fn request(rng: &mut Rng, i: &Inputs) -> Value {
    let dirs = [[-1, 0, 0], [0, 0, 1], [0, -1, 0], [1, 1, 0], [-1, 0, 1]];
    let fib = |rng: &mut Rng, lo: u64, hi: u64| json!({"fibonacci": lo + rng.below(hi - lo)});
    let (leg, motion, task) = (&i.leg, &i.motion, &i.task);
    match rng.below(9) {
        0 => {
            let model = if rng.below(2) == 0 { leg } else { &i.cats[0] };
            json!({"kind": "vectormap", "model": model, "directions": fib(rng, 20, 300),
                   "alphas": [0.5, 1.0]})
        }
        1 => {
            let n = 2 + rng.below(2) as usize;
            let mut r = json!({"kind": "vectormap_stats", "models": i.cats[..n],
                               "directions": fib(rng, 10, 100)});
            if rng.below(2) == 0 {
                r["alphas"] = json!([0.9]);
            }
            r
        }
        2 if rng.below(3) == 0 => json!({"kind": "fiber_velocity", "model": leg, "motion": motion}),
        2 => json!({"kind": "fiber_velocity", "model": leg, "motion": motion,
                    "monte_carlo": {"iterations": 20 + rng.below(300), "moment_arm_spread": 0.25}}),
        3 if rng.below(3) == 0 => json!({"kind": "polytope", "model": leg}),
        3 => json!({"kind": "polytope", "model": leg, "slice_normal": rng.pick(&dirs)}),
        4 => json!({"kind": "force_monte_carlo", "model": leg, "directions": fib(rng, 6, 30),
                    "iterations": 10 + rng.below(300), "moment_arm_spread": 0.25}),
        5 => {
            let model = if rng.below(2) == 0 { leg } else { &i.cats[1] };
            json!({"kind": "optimum", "model": model, "direction": rng.pick(&dirs),
                   "alpha": rng.pick(&[0.5, 0.7, 0.9, 1.0])})
        }
        6 => json!({"kind": "activation_samples", "model": leg, "direction": rng.pick(&dirs),
                    "alpha": rng.pick(&[0.5, 0.7]), "samples": 20 + rng.below(40), "chains": 2,
                    "burn_in": 50, "thinning": 2}),
        7 => json!({"kind": "motion_feasibility", "model": leg, "motion": motion, "task": task,
                    "frames": {"every": 3 + rng.below(8)}}),
        _ => json!({"kind": "motion_vectormap", "model": leg, "motion": motion,
                    "directions": fib(rng, 6, 12), "frames": {"every": 5 + rng.below(5)},
                    "muscles": ["flexor"], "alphas": [0.5, 1.0]}),
    }
}

/// A narrowed read of a result of `body`, where its kind narrows by muscle.
pub fn narrowed(body: &Value, i: &Inputs) -> Option<&'static str> {
    match body["kind"].as_str()? {
        "vectormap" if body["model"] == i.leg.as_str() => Some("?muscles=flexor&alphas=1"),
        "vectormap" => Some("?muscles=adf&alphas=0.5"),
        "fiber_velocity" => Some("?muscles=flexor"),
        _ => None,
    }
}

/// The status of a job's JSON, if it is one.
fn status(body: &[u8]) -> Option<String> {
    let v: Value = serde_json::from_slice(body).ok()?;
    v["status"].as_str().map(str::to_string)
}

pub fn finished(status: &str) -> bool {
    ["succeeded", "failed", "cancelled"].contains(&status)
}

/// One user until the soak stops: each step (20 to 150 ms apart) submits a
/// job (while fewer than [`ACTIVE_PER_USER`] are unfinished), polls one,
/// reads a succeeded one's result in one of its forms, lists jobs, or
/// cancels one (one step in twenty).
pub async fn user(
    shared: Arc<Shared>,
    c: reqwest::Client,
    mut rng: Rng,
    inputs: Inputs,
    tables: BTreeMap<String, Vec<String>>,
) {
    let mut active: Vec<String> = vec![];
    let mut done: Vec<(String, Value)> = vec![];
    while !shared.stopped() {
        let step = rng.below(20);
        if step < 7 && active.len() < ACTIVE_PER_USER {
            let body = request(&mut rng, &inputs);
            shared.posting.fetch_add(1, Ordering::Relaxed);
            let r = shared
                .call(&c, "POST /v1/jobs", |c, b| {
                    c.post(format!("{b}/v1/jobs")).json(&body)
                })
                .await;
            shared.posting.fetch_sub(1, Ordering::Relaxed);
            if let Some(r) = r.filter(|r| r.status == 202) {
                let v: Value = serde_json::from_slice(&r.body).expect("job JSON");
                let id = v["id"].as_str().expect("id").to_string();
                shared.jobs.lock().unwrap().insert(id.clone(), body);
                if !active.contains(&id) {
                    active.push(id);
                }
            }
        } else if step < 13 && !active.is_empty() {
            let k = rng.below(active.len() as u64) as usize;
            let id = active[k].clone();
            let url = |b: &str| format!("{b}/v1/jobs/{id}");
            if let Some(r) = shared
                .call(&c, "GET /v1/jobs/{id}", |c, b| c.get(url(b)))
                .await
                && let Some(s) = status(&r.body).filter(|s| finished(s))
            {
                active.swap_remove(k);
                if s == "succeeded" {
                    let body = shared.jobs.lock().unwrap()[&id].clone();
                    done.push((id, body));
                }
            }
        } else if step < 18 && !done.is_empty() {
            let (id, body) = rng.pick(&done).clone();
            let kind = body["kind"].as_str().unwrap();
            let mut forms = vec![String::new()];
            forms.extend(narrowed(&body, &inputs).map(str::to_string));
            forms.extend(tables[kind].iter().map(|f| format!("?format={f}")));
            let q = rng.pick(&forms).clone();
            let url = |b: &str| format!("{b}/v1/jobs/{id}/result{q}");
            shared
                .call(&c, "GET /v1/jobs/{id}/result", |c, b| c.get(url(b)))
                .await;
        } else if step == 19 && !active.is_empty() {
            let id = rng.pick(&active).clone();
            let url = |b: &str| format!("{b}/v1/jobs/{id}");
            shared
                .call(&c, "DELETE /v1/jobs/{id}", |c, b| c.delete(url(b)))
                .await;
        } else {
            shared
                .call(&c, "GET /v1/jobs", |c, b| {
                    c.get(format!("{b}/v1/jobs?limit=20"))
                })
                .await;
        }
        tokio::time::sleep(Duration::from_millis(20 + rng.below(130))).await;
    }
}

/// Spans in which a job was seen running at every look (by the monitor, every
/// 0.5 s): job, first and last look.
pub type Spans = Vec<(String, Duration, Duration)>;

/// Looks (as an administrator) every 0.5 s until `shared.stop` and `until`
/// both hold: the running jobs, and the state of each job a faulted worker
/// held until it is finished. Returns the running spans.
pub async fn monitor(
    shared: Arc<Shared>,
    admin: reqwest::Client,
    until: Arc<std::sync::atomic::AtomicBool>,
) -> Spans {
    let mut open: BTreeMap<String, (Duration, Duration)> = BTreeMap::new();
    let mut spans = vec![];
    while !until.load(Ordering::Relaxed) {
        let running = shared
            .call(&admin, "GET /v1/jobs?status=running", |c, b| {
                c.get(format!("{b}/v1/jobs?status=running&limit=1000"))
            })
            .await
            .filter(|r| r.status == 200);
        let now = shared.now();
        if let Some(r) = running {
            let v: Value = serde_json::from_slice(&r.body).expect("job list");
            let ids: Vec<String> = v["jobs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|j| j["id"].as_str().unwrap().to_string())
                .collect();
            open.retain(|id, (from, last)| {
                let still = ids.contains(id);
                if !still {
                    spans.push((id.clone(), *from, *last));
                }
                still
            });
            for id in ids {
                open.entry(id).or_insert((now, now)).1 = now;
            }
        }
        let pending: Vec<(usize, String)> = {
            let w = shared.watches.lock().unwrap();
            w.iter()
                .enumerate()
                .filter(|(_, w)| w.finished.is_none())
                .map(|(k, w)| (k, w.job.clone()))
                .collect()
        };
        for (k, id) in pending {
            let url = |b: &str| format!("{b}/v1/jobs/{id}");
            if let Some(r) = shared
                .call(&admin, "GET /v1/jobs/{id}", |c, b| c.get(url(b)))
                .await
                && status(&r.body).is_some_and(|s| finished(&s))
            {
                shared.watches.lock().unwrap()[k].finished = Some(shared.now());
            }
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    spans.extend(open.into_iter().map(|(id, (f, l))| (id, f, l)));
    spans
}
