//! The dashboard end to end in a real headless browser (Debian's chromium,
//! driven by tests/browser/dashboard.mjs through playwright-core): upload the
//! demo model, submit a vectormap job, watch progress reach done, see the maps
//! drawn, switch muscle and alpha, pick a direction and see its exact bound
//! curves, submit the optimum form (a server validation message next to its
//! field, then a valid job) and the polytope form (figure through a blob: URL),
//! the bearer-token prompt and header, no console errors. The screenshot is
//! saved as target/dashboard-screenshot.png.

mod common;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use common::*;

/// Installs the script's npm dependencies from the lock file when missing.
fn npm_ci(dir: &Path) {
    if dir.join("node_modules/playwright-core").is_dir() {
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
fn dashboard_runs_a_vectormap_job_in_headless_chromium() {
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(
        Path::new(&chromium).exists(),
        "{chromium} not found: apt-get install -y chromium (.ci/run does)"
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join("tests/browser");
    npm_ci(&dir);
    let s = Server::start(&[]);
    let shot = root.join("target/dashboard-screenshot.png");
    let _ = std::fs::remove_file(&shot);
    let mut child = Command::new("node")
        .arg(dir.join("dashboard.mjs"))
        .arg(&s.base)
        .arg(root.join("examples/demo-leg.json"))
        .arg(&shot)
        .env("CHROMIUM", &chromium)
        .spawn()
        .expect("node");
    // A guard against a hung browser, not a timing: the script takes about 15 s.
    let deadline = Instant::now() + Duration::from_secs(120);
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait node") {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the browser test did not finish within 120 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(
        status.success(),
        "the dashboard check failed (see its output above)"
    );
    let png = std::fs::read(&shot).expect("screenshot saved");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}
