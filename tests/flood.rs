//! A flood of big submissions against a real server: `/healthz` latency while
//! 100 identical 200,000-direction jobs are POSTed at once. A measurement, not a
//! check of speed: run it with
//! `cargo test --release --test integration flood:: -- --ignored --nocapture`.

use crate::common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::json;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[tokio::test]
#[ignore = "a measurement: run with --ignored --nocapture"]
async fn healthz_during_a_flood_of_big_submissions() {
    for backend in [Backend::Sqlite, Backend::Postgres] {
        let s = Server::on(backend, &[]);
        let c = client();
        let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
        let job = json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 200_000},
                         "alphas": [1.0], "muscles": ["adf"]});
        let body = serde_json::to_vec(&job).unwrap();

        let flood_start = Instant::now();
        let posts: Vec<_> = (0..100)
            .map(|_| {
                let (c, url, body) = (c.clone(), s.url("/v1/jobs"), body.clone());
                tokio::spawn(async move {
                    let t = Instant::now();
                    let r = c
                        .post(url)
                        .header("content-type", "application/json")
                        .body(body)
                        .send()
                        .await
                        .unwrap();
                    assert_eq!(r.status(), 202);
                    t.elapsed().as_secs_f64() * 1e3
                })
            })
            .collect();
        let flooding = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
        let poller = {
            let (c, url, flooding) = (client(), s.url("/healthz"), flooding.clone());
            tokio::spawn(async move {
                let mut ms = vec![];
                while flooding.load(std::sync::atomic::Ordering::Relaxed) {
                    let during = flooding.load(std::sync::atomic::Ordering::Relaxed);
                    let t = Instant::now();
                    let r = c.get(&url).send().await.unwrap();
                    assert_eq!(r.status(), 200);
                    if during {
                        ms.push(t.elapsed().as_secs_f64() * 1e3);
                    }
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
                ms
            })
        };
        let mut post_ms = vec![];
        for p in posts {
            post_ms.push(p.await.unwrap());
        }
        let flood_s = flood_start.elapsed().as_secs_f64();
        flooding.store(false, std::sync::atomic::Ordering::Relaxed);
        let mut health = poller.await.unwrap();
        health.sort_by(f64::total_cmp);
        post_ms.sort_by(f64::total_cmp);
        println!(
            "{backend:?}: 100 POSTs answered in {flood_s:.2} s (POST p50 {:.1} ms, p99 {:.1} ms); \
             /healthz polls sent during the flood: {}, p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
            percentile(&post_ms, 0.5),
            percentile(&post_ms, 0.99),
            health.len(),
            percentile(&health, 0.5),
            percentile(&health, 0.99),
            health.last().unwrap()
        );
    }
}
