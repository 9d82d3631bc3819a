//! `motion_vectormap` end to end (a real server process, real HTTP, SQLite):
//! gait2392's right leg (7 dofs, 43 muscles) along the 211-frame walk, both
//! converted by `musclefeas-opensim` (the walk with per-frame endpoint
//! Jacobians of calcn_r) in the package's virtual environment. Times `POST
//! /v1/jobs` -> `succeeded` for 211 frames x 2,000 directions of maximum force
//! (issue #36's goal: <= 1 s) and the same with the bounds of all 43 muscles
//! at 6 alphas (about 218 M LPs; goal: <= 8 s on 2 cores).
//!
//! Beside each wall time, the server process's CPU seconds over the job
//! (user + system, from /proc: the figure to compare on a loaded machine,
//! where the compute threads at nice 10 wait for others) and the load
//! average before and after. The peer, run in the same process run: scipy's
//! HiGHS on the leg's LPs at its converted posture (`../shared/bench/
//! scipy_baseline.py` in the virtual environment), per LP times the job's
//! LPs, every one solved as a Python user would (no LP implied or skipped),
//! shared out over 2 cores without loss (the peer's best case).
//!
//!     cargo bench --bench motion_vectormap
//!     MUSCLEFEAS_BENCH_SERVER_ARGS="--threads 1" cargo bench --bench motion_vectormap

#[path = "../tests/common/mod.rs"]
mod common;
#[path = "../tests/common/python.rs"]
#[allow(dead_code)]
mod python;

use std::path::Path;
use std::process::Command;

use common::*;
use serde_json::json;

const LEG: &str = "hip_flexion_r,hip_adduction_r,hip_rotation_r,knee_angle_r,ankle_angle_r,subtalar_angle_r,mtp_angle_r";

/// Runs `musclefeas-opensim args...` from the virtual environment.
fn convert(args: &[&str]) {
    let bin = python::python().with_file_name("musclefeas-opensim");
    let out = Command::new(&bin)
        .args(args)
        .output()
        .expect("musclefeas-opensim");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[tokio::main]
async fn main() {
    let dir = tempfile_dir();
    let s_dir = python::opensim_dir();
    let osim = s_dir.join("gait2392_thelen2003muscle.osim");
    let (osim, ik) = (osim.to_str().unwrap(), s_dir.join("subject01_walk1_ik.mot"));
    let (leg, walk) = (dir.join("leg.json"), dir.join("walk.json"));
    let t = std::time::Instant::now();
    convert(&[
        "model",
        osim,
        "--dofs",
        LEG,
        "--endpoint",
        "calcn_r",
        "--posture",
        "hip_flexion_r=20,knee_angle_r=-30,ankle_angle_r=10",
        "-o",
        leg.to_str().unwrap(),
    ]);
    convert(&[
        "motion",
        osim,
        ik.to_str().unwrap(),
        "--dofs",
        LEG,
        "--endpoint",
        "calcn_r",
        "-o",
        walk.to_str().unwrap(),
    ]);
    println!(
        "converted the leg and the walk in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let scipy = scipy_baseline(&python::python(), &leg, 2000);
    let extra = std::env::var("MUSCLEFEAS_BENCH_SERVER_ARGS").unwrap_or_default();
    let s = Server::start(&extra.split_whitespace().collect::<Vec<_>>());
    let c = client();
    let model = post_model(&c, &s, std::fs::read(&leg).unwrap()).await;
    let motion = post_motion(&c, &s, &walk).await;
    println!("load average before: {}", load_average());
    let (mut maps, mut cpu) = (vec![], vec![]);
    for i in 0..3 {
        let cpu0 = cpu_s(s.pid());
        // A distinct direction count each time, so the cache does not answer.
        let (_, t) = time_job(
            &c,
            &s,
            json!({"kind": "motion_vectormap", "model": model,
            "motion": motion, "directions": {"fibonacci": 2000 + i}}),
        )
        .await;
        maps.push(t);
        cpu.push(cpu_s(s.pid()) - cpu0);
    }
    println!(
        "211 frames x 2,000 directions of max force, POST -> succeeded: median {:.3} s of {}; \
         server CPU {} s",
        median(maps.clone()),
        list(&maps),
        list(&cpu)
    );
    let (mut bounds, mut cpu) = (vec![], vec![]);
    let mut last = String::new();
    // One run: about 218 M LPs (most bounds implied without an LP).
    for i in 0..1 {
        let cpu0 = cpu_s(s.pid());
        let (id, t) = time_job(
            &c,
            &s,
            json!({"kind": "motion_vectormap", "model": model,
            "motion": motion, "directions": {"fibonacci": 2000 + i},
            "muscles": all_muscles(&leg), "alphas": [0.5, 0.6, 0.7, 0.8, 0.9, 1.0]}),
        )
        .await;
        bounds.push(t);
        cpu.push(cpu_s(s.pid()) - cpu0);
        last = id;
    }
    let r = get_json(&c, s.url(&format!("/v1/jobs/{last}/result"))).await;
    println!(
        "211 frames x 2,000 directions with 43 muscles' bounds at 6 alphas ({} LPs solved, {} bounds implied), \
         POST -> succeeded: median {:.3} s of {}; server CPU {} s",
        r["lp_count"],
        r["implied_bounds"],
        median(bounds.clone()),
        list(&bounds),
        list(&cpu)
    );
    println!("load average after: {}", load_average());
    let Some(b) = scipy else { return };
    let frames = r["time_s"].as_array().map_or(0, Vec::len) as f64;
    let (n_dirs, bound_lps) = (2000.0, 6.0 * 2.0 * all_muscles(&leg).len() as f64);
    let peer_max = frames * n_dirs * b.max_lp_s / 2.0;
    let peer_bounds = peer_max + frames * n_dirs * bound_lps * b.bound_lp_s / 2.0;
    println!(
        "scipy-HiGHS peer on 2 cores ({frames} frames x 2,000 directions): max force {peer_max:.0} s, \
         {:.0}x this run's median; with the bounds ({:.1} M LPs) {peer_bounds:.0} s, {:.0}x",
        peer_max / median(maps),
        frames * n_dirs * (1.0 + bound_lps) / 1e6,
        peer_bounds / median(bounds),
    );
}

/// User + system CPU seconds of process `pid` so far (/proc/PID/stat, in
/// clock ticks of 1/100 s).
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let after = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = after.split_whitespace().collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}

/// The 1, 5 and 15 minute load averages.
fn load_average() -> String {
    let s = std::fs::read_to_string("/proc/loadavg").unwrap();
    s.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
}

/// The model file's muscle names.
fn all_muscles(leg: &Path) -> Vec<String> {
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(leg).unwrap()).unwrap();
    (m["muscles"].as_array().unwrap().iter())
        .map(|x| x["name"].as_str().unwrap().to_string())
        .collect()
}

async fn post_motion(c: &reqwest::Client, s: &Server, path: &Path) -> String {
    let r = c
        .post(s.url("/v1/motions"))
        .header("content-type", "application/json")
        .body(std::fs::read(path).unwrap())
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success(), "{}", r.text().await.unwrap());
    let v: serde_json::Value = r.json().await.unwrap();
    v["id"].as_str().unwrap().to_string()
}

/// A fresh directory under the system's temporary directory.
fn tempfile_dir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("musclefeas-bench-mvm-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Seconds as "[0.652, 0.621]": three decimals, not the float's shortest form.
fn list(seconds: &[f64]) -> String {
    let each: Vec<String> = seconds.iter().map(|t| format!("{t:.3}")).collect();
    format!("[{}]", each.join(", "))
}
