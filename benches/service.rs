//! End-to-end service benchmark: a real server process, real HTTP, a real
//! SQLite file. Times `POST /v1/jobs` -> `succeeded` for the full paper sweep (one
//! cat, 10,000 directions, 6 alphas, 31 muscles x lower/upper: 3.73 million LPs),
//! a 100,000-direction max-force map, and result retrieval (`?muscles=sol`, whole).
//!
//!     cargo bench --bench service
//!     MUSCLEFEAS_BENCH_SERVER_ARGS="--threads 1" cargo bench --bench service

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use common::*;
use serde_json::json;

#[tokio::main]
async fn main() {
    let extra = std::env::var("MUSCLEFEAS_BENCH_SERVER_ARGS").unwrap_or_default();
    let s = Server::start(&extra.split_whitespace().collect::<Vec<_>>());
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let mut sweep = vec![];
    let mut last = String::new();
    for i in 0..3 {
        // A distinct direction count each time, so the cache does not answer.
        let (id, t) = time_job(
            &c,
            &s,
            json!({"kind": "vectormap", "model": model,
            "directions": {"fibonacci": 10_000 + i}}),
        )
        .await;
        sweep.push(t);
        last = id;
    }
    println!(
        "full sweep (10,000 directions x 373 LPs), POST -> succeeded: median {:.3} s of {:?}",
        median(sweep.clone()),
        sweep
    );
    let mut maps = vec![];
    for i in 0..3 {
        let (_, t) = time_job(
            &c,
            &s,
            json!({"kind": "vectormap", "model": model,
            "directions": {"fibonacci": 100_000 + i}, "alphas": [], "muscles": []}),
        )
        .await;
        maps.push(t);
    }
    println!(
        "100,000-direction max-force map, POST -> succeeded: median {:.3} s of {:?}",
        median(maps.clone()),
        maps
    );
    for (label, query) in [
        ("?muscles=sol", "?muscles=sol"),
        ("?muscles=sol&alphas=0.9", "?muscles=sol&alphas=0.9"),
        ("whole result", ""),
    ] {
        let mut ts = vec![];
        let mut bytes = 0;
        for _ in 0..7 {
            let t = Instant::now();
            let body = c
                .get(s.url(&format!("/v1/jobs/{last}/result{query}")))
                .send()
                .await
                .unwrap()
                .bytes()
                .await
                .unwrap();
            ts.push(t.elapsed().as_secs_f64());
            bytes = body.len();
        }
        println!(
            "GET result {label}: median {:.1} ms ({} bytes)",
            median(ts) * 1e3,
            bytes
        );
    }
}
