//! Result bodies streamed over real HTTP: equal to the in-memory rendering of
//! the command line, CSV equal to the NPY table's numbers printed, each
//! content encoding decoding to the same JSON, bounded server memory under 16
//! concurrent full reads, and 429 with Retry-After beyond the read limit.

use crate::common;

use std::io::Read;
use std::time::{Duration, Instant};

use common::*;
use serde_json::{Value, json};

/// A plain client: no automatic decompression, so encodings are seen as sent.
fn raw_client() -> reqwest::Client {
    reqwest::Client::builder()
        .timeout(Duration::from_secs(300))
        .build()
        .unwrap()
}

async fn succeeded(c: &reqwest::Client, s: &Server, body: Value) -> String {
    let job = post_job(c, s, &body).await;
    let id = job["id"].as_str().unwrap().to_string();
    let done = wait_job(c, s, &id, 300).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    id
}

async fn get_bytes(c: &reqwest::Client, url: String) -> Vec<u8> {
    let r = c.get(url).send().await.unwrap();
    assert_eq!(r.status(), 200);
    r.bytes().await.unwrap().to_vec()
}

/// A sweep of cat-birdy over `dirs` directions: its job id.
async fn sweep(
    c: &reqwest::Client,
    s: &Server,
    dirs: usize,
    alphas: Value,
    muscles: Value,
) -> String {
    let cat = post_model(c, s, model_bytes("cat-birdy.json")).await;
    let body = json!({"kind": "vectormap", "model": cat, "directions": {"fibonacci": dirs},
                      "alphas": alphas, "muscles": muscles});
    succeeded(c, s, body).await
}

/// A max-force map (no bounds): its job id.
async fn max_force_map(c: &reqwest::Client, s: &Server, dirs: usize) -> String {
    sweep(c, s, dirs, json!([]), json!([])).await
}

/// Without the provenance (job id and timings differ between runs).
/// An NPY v1.0 float64 table: its shape and values (row-major).
fn read_npy(b: &[u8]) -> ((usize, usize), Vec<f64>) {
    assert_eq!(&b[..8], b"\x93NUMPY\x01\x00");
    let n = u16::from_le_bytes([b[8], b[9]]) as usize;
    let header = std::str::from_utf8(&b[10..10 + n]).unwrap();
    assert!(header.contains("'descr': '<f8'"), "{header}");
    let shape = header.split("'shape': (").nth(1).unwrap();
    let dims: Vec<usize> = shape
        .split(')')
        .next()
        .unwrap()
        .split(',')
        .map(|d| d.trim().parse().unwrap())
        .collect();
    let data: Vec<f64> = b[10 + n..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(data.len(), dims[0] * dims[1]);
    ((dims[0], dims[1]), data)
}

/// More directions than one stored frame holds (8192), so every array spans
/// several frames and the body many chunks.
const DIRS: usize = 20_000;

#[tokio::test]
async fn streamed_results_equal_the_in_memory_rendering_and_tables_their_numbers() {
    let s = Server::start(&[]);
    let c = client();
    let id = sweep(&c, &s, DIRS, json!([0.5, 0.9]), json!(["sol", "adf"])).await;
    let url = |q: &str| s.url(&format!("/v1/jobs/{id}/result{q}"));
    // The first read renders every member; later reads serve the members that
    // do not depend on the narrowing from the opened result's memo.
    let first_narrow = get_bytes(&c, url("?muscles=sol&alphas=0.9")).await;
    let streamed: Value = serde_json::from_slice(&get_bytes(&c, url("")).await).unwrap();
    let cli = cli_vectormap(
        "cat-birdy.json",
        &[
            "--fibonacci",
            &DIRS.to_string(),
            "--alphas",
            "0.5,0.9",
            "--muscles",
            "sol,adf",
        ],
    );
    assert_eq!(
        without_provenance(streamed.clone()),
        without_provenance(cli)
    );

    // Narrowed: the same numbers as the matching parts of the whole.
    let narrow_bytes = get_bytes(&c, url("?muscles=sol&alphas=0.9")).await;
    assert!(narrow_bytes == first_narrow, "a repeated read differs");
    let narrow: Value = serde_json::from_slice(&narrow_bytes).unwrap();
    for key in [
        "directions",
        "lat_deg",
        "lon_deg",
        "min_force",
        "width_at_max",
        "status",
    ] {
        assert_eq!(narrow[key], streamed[key], "{key}");
    }
    assert_eq!(narrow["alpha_status"][0], streamed["alpha_status"][1]);
    assert_eq!(
        narrow["bounds"]["sol"]["lower"][0],
        streamed["bounds"]["sol"]["lower"][1]
    );
    assert_eq!(
        narrow["bounds"]["sol"]["upper"][0],
        streamed["bounds"]["sol"]["upper"][1]
    );
    assert_eq!(narrow["max_force"], streamed["max_force"]);
    assert!(narrow["bounds"].get("adf").is_none());

    // The NPY table holds the JSON's numbers, column by column, in the order
    // the CSV header names them.
    let csv = String::from_utf8(get_bytes(&c, url("?format=csv")).await).unwrap();
    let names: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let ((rows, cols), npy) = read_npy(&get_bytes(&c, url("?format=npy")).await);
    assert_eq!((rows, cols), (DIRS, names.len()));
    assert_eq!(cols, 6 + 2 * 2 * 2);
    let json_col = |v: &Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap_or(f64::NAN))
            .collect()
    };
    let dirs = streamed["directions"].as_array().unwrap();
    for (j, name) in names.iter().enumerate() {
        let want = match *name {
            "x" | "y" | "z" => {
                let i = ["x", "y", "z"].iter().position(|a| a == name).unwrap();
                dirs.iter().map(|d| d[i].as_f64().unwrap()).collect()
            }
            "lat_deg" | "lon_deg" | "max_force" => json_col(&streamed[*name]),
            bound => {
                // {lower|upper}_{muscle}_{alpha}
                let mut parts = bound.splitn(3, '_');
                let (b, m, a) = (
                    parts.next().unwrap(),
                    parts.next().unwrap(),
                    parts.next().unwrap(),
                );
                let a = [0.5, 0.9].iter().position(|x| x.to_string() == a).unwrap();
                json_col(&streamed["bounds"][m][b][a])
            }
        };
        assert_eq!(want.len(), rows, "{name}");
        for (k, want) in want.iter().enumerate() {
            let got = npy[k * cols + j];
            let close = (got - want).abs() <= 1e-12 * want.abs().max(1.0);
            assert!(
                close || (got.is_nan() && want.is_nan()),
                "{name} row {k}: {got} vs {want}"
            );
        }
    }
    // CSV: the header, then the NPY table's values printed (shortest round trip).
    let mut want = format!("{}\n", names.join(","));
    for row in npy.chunks(cols) {
        let cells: Vec<String> = row
            .iter()
            .map(|x| {
                if x.is_finite() {
                    x.to_string()
                } else {
                    String::new()
                }
            })
            .collect();
        want.push_str(&cells.join(","));
        want.push('\n');
    }
    assert!(csv == want, "CSV differs from the NPY table printed");
}

#[tokio::test]
async fn each_content_encoding_decodes_to_the_same_json() {
    let s = Server::start(&[]);
    let c = client();
    let id = sweep(&c, &s, DIRS, json!([0.5, 1]), json!(["sol"])).await;
    let raw = raw_client();
    let fetch = |accept: &'static str| {
        raw.get(s.url(&format!("/v1/jobs/{id}/result")))
            .header("accept-encoding", accept)
            .send()
    };
    let plain = fetch("identity").await.unwrap();
    assert!(plain.headers().get("content-encoding").is_none());
    let plain: Value = serde_json::from_slice(&plain.bytes().await.unwrap()).unwrap();
    for (accept, encoding) in [
        ("gzip", "gzip"),
        ("br", "br"),
        ("zstd", "zstd"),
        // A browser's header: zstd is preferred among equals.
        ("gzip, deflate, br, zstd", "zstd"),
    ] {
        let r = fetch(accept).await.unwrap();
        assert_eq!(r.status(), 200);
        assert_eq!(r.headers()["content-encoding"], encoding, "{accept}");
        let body = r.bytes().await.unwrap();
        let mut out = vec![];
        match encoding {
            "gzip" => flate2::read::GzDecoder::new(&body[..]).read_to_end(&mut out),
            "br" => brotli::Decompressor::new(&body[..], 1 << 16).read_to_end(&mut out),
            _ => zstd::stream::read::Decoder::new(&body[..])
                .unwrap()
                .read_to_end(&mut out),
        }
        .unwrap();
        assert!(
            body.len() < out.len() / 2,
            "{encoding}: {} of {}",
            body.len(),
            out.len()
        );
        let decoded: Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(decoded, plain, "{encoding}");
    }
}

#[tokio::test]
async fn sixteen_concurrent_full_reads_of_a_100k_direction_map_stay_under_300_mb() {
    let s = Server::start(&[]);
    let pid = s.pid();
    let c = client();
    let id = max_force_map(&c, &s, 100_000).await;
    let url = s.url(&format!("/v1/jobs/{id}/result"));
    let base = rss(pid);
    let sampling = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let sampler = {
        let sampling = sampling.clone();
        tokio::spawn(async move {
            let mut peak = 0;
            while sampling.load(std::sync::atomic::Ordering::Relaxed) {
                peak = peak.max(rss(pid));
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            peak
        })
    };
    let t = Instant::now();
    let readers: Vec<_> = (0..16)
        .map(|_| {
            let (c, url) = (c.clone(), url.clone());
            tokio::spawn(async move {
                let mut r = c.get(url).send().await.unwrap();
                assert_eq!(r.status(), 200);
                let (mut len, mut crc) = (0, crc32fast::Hasher::new());
                while let Some(chunk) = r.chunk().await.unwrap() {
                    len += chunk.len();
                    crc.update(&chunk);
                }
                (len, crc.finalize())
            })
        })
        .collect();
    let mut bodies = vec![];
    for r in readers {
        bodies.push(r.await.unwrap());
    }
    sampling.store(false, std::sync::atomic::Ordering::Relaxed);
    let peak = sampler.await.unwrap();
    let growth = peak.saturating_sub(base);
    eprintln!(
        "16 reads of {} bytes in {:.2} s; RSS {} MB -> peak {} MB (+{} MB)",
        bodies[0].0,
        t.elapsed().as_secs_f64(),
        base >> 20,
        peak >> 20,
        growth >> 20
    );
    assert!(
        bodies[0].0 > 20 << 20,
        "the result is large: {} bytes",
        bodies[0].0
    );
    assert!(
        bodies.iter().all(|b| *b == bodies[0]),
        "the 16 bodies differ"
    );
    let whole = get_bytes(&c, url).await;
    assert_eq!((whole.len(), crc32fast::hash(&whole)), bodies[0]);
    assert!(growth < 300 << 20, "RSS grew by {} MB", growth >> 20);
}

#[tokio::test]
async fn reads_beyond_the_limit_get_429_with_retry_after() {
    let s = Server::start(&["--max-result-reads", "1"]);
    let c = client();
    // About 10 MB of JSON: more than the socket and the stream's buffers hold,
    // so an unread response keeps its read slot.
    let id = max_force_map(&c, &s, 30_000).await;
    let url = s.url(&format!("/v1/jobs/{id}/result"));
    let held = c.get(&url).send().await.unwrap();
    assert_eq!(held.status(), 200);
    let busy = c.get(&url).send().await.unwrap();
    assert!(busy.headers().get("retry-after").is_some());
    let p = problem(busy, 429).await;
    assert!(
        p["detail"].as_str().unwrap().contains("1 result reads"),
        "{p}"
    );
    let figure = c
        .get(s.url(&format!("/v1/jobs/{id}/figures/max_force.svg")))
        .send()
        .await
        .unwrap();
    assert_eq!(figure.status(), 429);
    // The client going away frees the slot.
    drop(held);
    let t = Instant::now();
    loop {
        let r = c.get(&url).send().await.unwrap();
        if r.status() == 200 {
            let v: Value = serde_json::from_slice(&r.bytes().await.unwrap()).unwrap();
            assert_eq!(v["max_force"].as_array().unwrap().len(), 30_000);
            break;
        }
        assert_eq!(r.status(), 429);
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "the slot was never freed"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
