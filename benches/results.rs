//! Result path benchmark: a real server process, real HTTP on loopback, a real
//! SQLite file. Prints, next to the scipy-HiGHS baseline run in the same
//! process run (`../shared/bench/scipy_baseline.py`, when numpy and scipy are
//! installed):
//! - POST -> succeeded of the full paper sweep (cat-birdy, 10,000 directions,
//!   6 alphas, 31 muscles: 3.73 M LPs) and of the 100,000-direction sweep of all
//!   muscles (37.3 M LPs), run whole (the default for a lone worker process)
//!   and split into chunks on a second server with `--chunk-lps` given;
//! - the paper sweep's full JSON per content encoding (the levels are the
//!   `CompressionLayer`'s fastest: gzip 1, brotli 0, zstd 1): first byte, total
//!   time and bytes on the wire, and the browser's `gzip, deflate, br, zstd`;
//! - narrowed reads: `?muscles=sol`, `?muscles=sol&alphas=0.9`, and a stats
//!   job's means without bounds (`?muscles=`).
//!
//! With the scipy baseline's ratio: put numpy and scipy on `python3`'s path
//! (e.g. a venv's `bin` first on `PATH`). Run:
//!
//!     cargo bench --bench results
//!     MUSCLEFEAS_BENCH_SKIP_100K=1 cargo bench --bench results   # about 1 min less

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::json;

/// (first body byte, whole body, bytes) of one GET.
async fn fetch(c: &reqwest::Client, url: &str, accept: &str) -> (f64, f64, usize) {
    let t = Instant::now();
    let mut r = c
        .get(url)
        .header("accept-encoding", accept)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let mut first = None;
    let mut bytes = 0;
    while let Some(chunk) = r.chunk().await.unwrap() {
        first.get_or_insert(t.elapsed().as_secs_f64());
        bytes += chunk.len();
    }
    (first.unwrap_or(0.0), t.elapsed().as_secs_f64(), bytes)
}

#[tokio::main]
async fn main() {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average: {}", load.trim());
    let model = models_dir().join("cat-birdy.json");
    let scipy_s =
        scipy_baseline(std::path::Path::new("python3"), &model, 10_000).map(|b| b.extrapolated_s);
    let s = Server::start(&[]);
    let c = reqwest::Client::builder()
        .timeout(Duration::from_secs(600))
        .build()
        .unwrap();
    let cat = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let nikey = post_model(&c, &s, model_bytes("cat-nikey.json")).await;
    let mut sweeps = vec![];
    let mut paper = String::new();
    for i in 0..3 {
        // A distinct direction count each time, so the cache does not answer.
        let (id, t) = time_job(
            &c,
            &s,
            json!({"kind": "vectormap", "model": cat, "directions": {"fibonacci": 10_000 + i}}),
        )
        .await;
        sweeps.push(t);
        paper = id;
    }
    let paper_s = median(sweeps.clone());
    println!(
        "paper sweep (10,000 directions, 3.73 M LPs), POST -> succeeded: median {paper_s:.3} s of {sweeps:.3?}"
    );
    if let Some(scipy_s) = scipy_s {
        println!(
            "paper sweep end to end: {:.0}x the scipy-HiGHS extrapolation of this run ({scipy_s:.0} s)",
            scipy_s / paper_s
        );
    }
    if std::env::var_os("MUSCLEFEAS_BENCH_SKIP_100K").is_none() {
        let chunk_lps = musclefeas::jobs::split::DEFAULT_CHUNK_LPS.to_string();
        let split = Server::start(&["--chunk-lps", &chunk_lps]);
        let split_cat = post_model(&c, &split, model_bytes("cat-birdy.json")).await;
        for (server, model, how) in [
            (&s, &cat, "run whole (one worker process)"),
            (
                &split,
                &split_cat,
                "split into 4 chunks (--chunk-lps given)",
            ),
        ] {
            let mut runs = vec![];
            for i in 0..3 {
                let body = json!({"kind": "vectormap", "model": model,
                                  "directions": {"fibonacci": 100_000 - i}});
                runs.push(time_job(&c, server, body).await.1);
            }
            println!(
                "100,000-direction all-muscle sweep (37.3 M LPs), {how}, POST -> succeeded: median {:.3} s of {runs:.3?}",
                median(runs.clone())
            );
        }
    }
    let url = s.url(&format!("/v1/jobs/{paper}/result"));
    for accept in ["identity", "gzip", "br", "zstd", "gzip, deflate, br, zstd"] {
        let mut runs = vec![];
        for _ in 0..3 {
            runs.push(fetch(&c, &url, accept).await);
        }
        println!(
            "full result, Accept-Encoding {accept:?}: first byte median {:.1} ms, total median {:.3} s, {} bytes",
            median(runs.iter().map(|r| r.0).collect()) * 1e3,
            median(runs.iter().map(|r| r.1).collect()),
            runs[0].2
        );
    }
    let (stats, t) = time_job(
        &c,
        &s,
        json!({"kind": "vectormap_stats", "models": [cat, nikey], "directions": {"fibonacci": 10_000}}),
    )
    .await;
    println!("stats job (2 models x 10,000 directions), POST -> succeeded: {t:.3} s");
    for (label, job, query) in [
        ("?muscles=sol", &paper, "?muscles=sol"),
        ("?muscles=sol&alphas=0.9", &paper, "?muscles=sol&alphas=0.9"),
        (
            "stats means without bounds (?muscles=)",
            &stats,
            "?muscles=",
        ),
    ] {
        let url = s.url(&format!("/v1/jobs/{job}/result{query}"));
        let mut runs = vec![];
        for _ in 0..15 {
            runs.push(fetch(&c, &url, "identity").await);
        }
        println!(
            "GET {label}: median {:.1} ms, min {:.1} ms ({} bytes)",
            median(runs.iter().map(|r| r.1).collect()) * 1e3,
            runs.iter().map(|r| r.1).fold(f64::INFINITY, f64::min) * 1e3,
            runs[0].2
        );
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average: {}", load.trim());
}
