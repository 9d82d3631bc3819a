//! The dashboard end to end in a real headless browser (Debian's chromium,
//! driven by tests/browser/dashboard.mjs through playwright-core, with
//! axe-core): the published cats (31 muscles, 3000 directions), the arm and the
//! throw through every view at a desktop and a phone viewport (see the script's
//! header for the checks: colours against served values, readouts, overflow at
//! 360 px, accessibility, the URL state, narrowed fetches, exact curves, forms,
//! tokens). Screenshots go to target/dashboard/. And the small server addition
//! the stats view relies on: `?muscles=` (none) returns the maps, the alphas and
//! `shared_muscles` without any bounds, on both backends, and each
//! individual's bounds (`model_bounds`), narrowed alike.

use crate::common;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use common::*;
use serde_json::{Value, json};

/// Installs the script's npm dependencies from the lock file when missing.
fn npm_ci(dir: &Path) {
    if dir.join("node_modules/playwright-core").is_dir()
        && dir.join("node_modules/axe-core").is_dir()
    {
        return;
    }
    let ok = Command::new("npm")
        .args(["ci", "--no-audit", "--no-fund"])
        .current_dir(dir)
        .status()
        .expect("npm is needed for the dashboard test")
        .success();
    assert!(ok, "npm ci failed in {}", dir.display());
}

#[test]
fn dashboard_drives_every_view_in_headless_chromium() {
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(
        Path::new(&chromium).exists(),
        "{chromium} not found: apt-get install -y chromium (.ci/run does)"
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join("tests/browser");
    npm_ci(&dir);
    let s = Server::start(&[]);
    let shots = root.join("target/dashboard");
    let _ = std::fs::remove_dir_all(&shots);
    std::fs::create_dir_all(&shots).expect("screenshot folder");
    let mut child = Command::new("node")
        .arg(dir.join("dashboard.mjs"))
        .arg(&s.base)
        .arg(models_dir())
        .arg(&shots)
        .env("CHROMIUM", &chromium)
        .spawn()
        .expect("node");
    // A guard against a hung browser, not a timing: the script takes about 170 s
    // on two shared cores at load 11 (its jobs included).
    let deadline = Instant::now() + Duration::from_secs(600);
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait node") {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the browser test did not finish within 600 s");
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(
        status.success(),
        "the dashboard check failed (see its output above)"
    );
    for name in [
        "desktop-vectormap",
        "desktop-stats",
        "desktop-activation-samples",
        "phone-vectormap",
    ] {
        let png = std::fs::read(shots.join(format!("{name}.png"))).expect("screenshot saved");
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{name}");
    }
}

/// `?muscles=` with no muscle narrows a stats result to its maps: no bounds,
/// but every alpha and the names of the muscles that have bounds; one muscle
/// and alpha then returns exactly that muscle's series from the whole result.
async fn stats_result_narrows_to_no_bounds(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let mut models = vec![];
    for f in ["cat-birdy.json", "cat-nikey.json"] {
        models.push(post_model(&c, &s, model_bytes(f)).await);
    }
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap_stats", "models": models, "directions": {"fibonacci": 64}, "alphas": [0.9, 1.0]}),
    )
    .await;
    let id = job["id"].as_str().unwrap();
    assert_eq!(wait_job(&c, &s, id, 120).await["status"], "succeeded");
    let whole: Value = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    let none: Value = get_json(&c, s.url(&format!("/v1/jobs/{id}/result?muscles="))).await;
    let names: Vec<&str> = whole["bounds"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    assert!(names.len() > 20, "{names:?}");
    assert_eq!(none["bounds"], json!({}));
    assert_eq!(none["alphas"], json!([0.9, 1.0]));
    assert_eq!(none["mean_max_force"], whole["mean_max_force"]);
    assert_eq!(none["per_model"], whole["per_model"]);
    let mut shared: Vec<&str> = none["shared_muscles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    shared.sort();
    let mut sorted = names.clone();
    sorted.sort();
    assert_eq!(
        shared, sorted,
        "shared_muscles lists exactly the muscles with bounds"
    );
    let m = names[3];
    let one: Value = get_json(
        &c,
        s.url(&format!("/v1/jobs/{id}/result?muscles={m}&alphas=1")),
    )
    .await;
    assert_eq!(one["bounds"].as_object().unwrap().len(), 1);
    assert_eq!(
        one["bounds"][m]["mean_upper"][0],
        whole["bounds"][m]["mean_upper"][1]
    );
    assert_eq!(
        one["bounds"][m]["sd_lower"][0],
        whole["bounds"][m]["sd_lower"][1]
    );
    // Each individual's bounds, narrowed alike: the means and sample SDs
    // (n - 1) of the served per-model values, taken here, are the served
    // statistics (1e-12).
    assert_eq!(none["model_bounds"], json!({}));
    for (k, name) in names.iter().enumerate() {
        for bound in ["lower", "upper"] {
            let each = whole["model_bounds"][name][bound].as_array().unwrap();
            assert_eq!(each.len(), 2, "{name} {bound}: one series per model");
            for a in 0..2 {
                let mean = &whole["bounds"][name][format!("mean_{bound}")][a];
                let sd = &whole["bounds"][name][format!("sd_{bound}")][a];
                for d in 0..64 {
                    let v: Vec<Option<f64>> = each.iter().map(|s| s[a][d].as_f64()).collect();
                    let (Some(x), Some(y)) = (v[0], v[1]) else {
                        assert!(mean[d].is_null(), "{name} {bound} α{a} d{d}: {v:?}");
                        continue;
                    };
                    let (m0, s0) = ((x + y) / 2.0, (x - y).abs() / 2f64.sqrt());
                    assert!(
                        (mean[d].as_f64().unwrap() - m0).abs() < 1e-12,
                        "{name} mean"
                    );
                    assert!((sd[d].as_f64().unwrap() - s0).abs() < 1e-12, "{name} sd");
                }
            }
            if k == 3 {
                let narrowed = one["model_bounds"][name][bound].as_array().unwrap();
                for i in 0..2 {
                    assert_eq!(narrowed[i][0], each[i][1], "{name} {bound} model {i}");
                }
            }
        }
    }
}

on_both_backends!(stats_result_narrows_to_no_bounds);

/// The stored result holds each model's bounds beside their means and SDs, so
/// admission counts both: two cats (31 shared muscles) at 101 alphas and 3,000
/// directions are 3.8e7 values of sweeps (under the 6.7e7 limit, so admitted
/// before each model's bounds were stored) and 3.8e7 of statistics and stored
/// bounds, 7.5e7 in all: refused at `/directions`, before any LP runs.
#[tokio::test]
async fn stats_admission_counts_the_stored_bounds_of_each_model() {
    let s = Server::start(&[]);
    let c = client();
    let mut models = vec![];
    for f in ["cat-birdy.json", "cat-nikey.json"] {
        models.push(post_model(&c, &s, model_bytes(f)).await);
    }
    let alphas: Vec<f64> = (1..=101).map(|i| i as f64 / 101.0).collect();
    let body = json!({"kind": "vectormap_stats", "models": models,
        "directions": {"fibonacci": 3000}, "alphas": alphas});
    assert_rejected(&c, &s, &[(body, "/directions", "result size in values")]).await;
}
