//! The activation sampler beside hopsy (HOPS's Python interface: PolyRound
//! rounding, then uniform coordinate hit-and-run, several chains) on a fixed set
//! of tasks, both single-process and in the same run, each on one core (where
//! hopsy's own elimination of the torque equation fails, it is given the set
//! as {z : G z <= h} in the service's null-space coordinates, see
//! `python/benchmarks/sampler_hopsy.py`):
//! effective samples per CPU-second of the slowest muscle, rounding and burn-in
//! included on both sides, ESS from the same estimator
//! (`sampling::diagnostics::ess`, over the chains) for both.
//!
//! `cargo bench --bench sampler` prints one JSON line per task (the service at
//! its defaults and hopsy), then the ratios, then the default task's wall time
//! on 1 and 2 threads.
//! Environment: `MUSCLEFEAS_MODELS` (models folder), `SAMPLER_BENCH_LEG` (the
//! converted gait2392 right leg; default `target/gait2392-right-leg.json`, made
//! with the project's Python environment when missing), `SAMPLER_BENCH_HOPSY`
//! (hopsy's python, default `target/hopsy-venv/bin/python`, made with
//! `pip install hopsy` when missing; `none` skips hopsy), `SAMPLER_BENCH_HOPSY_SAMPLES`
//! (default 100,000), `SAMPLER_BENCH_HOPSY_THINNING` (thinnings to run hopsy at,
//! as multiples of the set's dimension, default `2,8`: it is compared at the
//! best of them), `SAMPLER_BENCH_HOPSY_TIMEOUT` (seconds, default 300: past it
//! the run is reported unfinished and hopsy runs again unrounded),
//! `SAMPLER_BENCH_TASKS` (names to run, comma-separated), `SAMPLER_BENCH_SEEDS`
//! (service seeds per task, default one) and, to explore other settings than
//! the defaults, `SAMPLER_BENCH_WALK`, `SAMPLER_BENCH_SAMPLES`,
//! `SAMPLER_BENCH_THINNING`, `SAMPLER_BENCH_BURN_IN`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use musclefeas::control::Control;
use musclefeas::feasibility::{ActivationLimits, ForceProblem};
use musclefeas::jobs::kinds::activation_samples as defaults;
use musclefeas::model::LimbModel;
use musclefeas::sampling::diagnostics::ess;
use musclefeas::sampling::geometry::Geometry;
use musclefeas::sampling::report::task_json;
use musclefeas::sampling::rounding::inequalities;
use musclefeas::sampling::set::fixed_values;
use musclefeas::sampling::{SamplerSpec, Status, TaskSamples, Walk, sample_task};
use nalgebra::Vector3;
use serde_json::{Value, json};

/// The benchmark's tasks: (name, model file, direction, alpha).
const TASKS: [(&str, &str, [f64; 3], f64); 10] = [
    ("birdy-y-0.3", "cat-birdy.json", [0.0, 1.0, 0.0], 0.3),
    ("birdy-y-0.5", "cat-birdy.json", [0.0, 1.0, 0.0], 0.5),
    ("birdy-y-0.95", "cat-birdy.json", [0.0, 1.0, 0.0], 0.95),
    ("birdy-xz-0.8", "cat-birdy.json", [0.3, -0.2, -1.0], 0.8),
    ("nikey-xz-0.95", "cat-nikey.json", [1.0, 0.0, -0.5], 0.95),
    ("russl-x-0.999", "cat-russl.json", [-1.0, 0.0, 0.0], 0.999),
    ("birdy-y-0.999", "cat-birdy.json", [0.0, 1.0, 0.0], 0.999),
    ("arm-0.8", "ARM", [0.0, 0.5, 1.0], 0.8),
    ("leg-0.5", "LEG", [0.0, 1.0, 0.3], 0.5),
    ("leg-0.95", "LEG", [0.3, 0.0, -1.0], 0.95),
];

/// The human arm (human-arm-17, 5 dofs, 17 muscles, no endpoint Jacobian) as a
/// torque task: "force" (x, y, z) is the torque about shoulder_add, elbow_flex
/// and wrist_flex, with zero torque about the other two dofs (J_v^T selects
/// those three), so its sets are 12-D slices of the 17 muscles' box.
fn arm_model(models: &Path) -> LimbModel {
    let mut m: Value =
        serde_json::from_slice(&std::fs::read(models.join("human-arm-17.json")).unwrap()).unwrap();
    let dofs: Vec<String> = serde_json::from_value(m["dofs"].clone()).unwrap();
    let mut jac = vec![vec![0.0; dofs.len()]; 6];
    for (row, dof) in ["shoulder_add", "elbow_flex", "wrist_flex"]
        .iter()
        .enumerate()
    {
        jac[row][dofs.iter().position(|d| d == dof).unwrap()] = 1.0;
    }
    m["endpoint_jacobian"] = json!(jac);
    LimbModel::from_json_bytes(m.to_string().as_bytes()).unwrap()
}

/// This process's CPU seconds (all threads).
fn cpu_seconds() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid clock id and a pointer to a live timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

fn env<T: std::str::FromStr>(key: &str) -> Option<T> {
    std::env::var(key).ok().and_then(|s| s.parse().ok())
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The converted gait2392 right leg: `SAMPLER_BENCH_LEG`, else made once into target/.
fn leg_model() -> PathBuf {
    if let Ok(p) = std::env::var("SAMPLER_BENCH_LEG") {
        return p.into();
    }
    let out = root().join("target/gait2392-right-leg.json");
    if !out.exists() {
        let venv = Command::new("bash")
            .arg(root().join("python/test-venv.sh"))
            .output()
            .expect("python/test-venv.sh");
        let python = String::from_utf8(venv.stdout).unwrap().trim().to_string();
        let opensim = std::env::var("MUSCLEFEAS_OPENSIM")
            .map(PathBuf::from)
            .unwrap_or_else(|_| root().join("../shared/opensim"));
        let status = Command::new(Path::new(&python).with_file_name("musclefeas-opensim"))
            .arg("model")
            .arg(opensim.join("gait2392_thelen2003muscle.osim"))
            .args(["--dofs", "hip_flexion_r,hip_adduction_r,hip_rotation_r,knee_angle_r,ankle_angle_r,subtalar_angle_r,mtp_angle_r"])
            .args(["--endpoint", "calcn_r", "-o"])
            .arg(&out)
            .status()
            .expect("musclefeas-opensim");
        assert!(status.success(), "converting gait2392 failed");
    }
    out
}

/// hopsy's python: `SAMPLER_BENCH_HOPSY`, else a venv in target/ (made once).
fn hopsy_python() -> Option<PathBuf> {
    match std::env::var("SAMPLER_BENCH_HOPSY") {
        Ok(s) if s == "none" => return None,
        Ok(s) => return Some(s.into()),
        Err(_) => {}
    }
    let venv = root().join("target/hopsy-venv");
    let python = venv.join("bin/python");
    if !python.exists() {
        let ok = Command::new("python3.11")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .is_ok_and(|s| s.success())
            && Command::new(&python)
                .args(["-m", "pip", "install", "--quiet", "hopsy==1.7.0"])
                .status()
                .is_ok_and(|s| s.success());
        assert!(ok, "making {venv:?} with hopsy failed");
    }
    Some(python)
}

fn min(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter().fold(f64::INFINITY, f64::min)
}

/// Per muscle ESS of chain-by-chain row-major samples (rows x n in `chains`
/// equal chains); NaN for a muscle that does not move.
fn muscle_ess(rows: &[f64], n: usize, chains: usize) -> Vec<f64> {
    let per = rows.len() / n / chains;
    (0..n)
        .map(|j| {
            let cols: Vec<Vec<f64>> = (0..chains)
                .map(|c| {
                    rows[c * per * n..(c + 1) * per * n]
                        .iter()
                        .skip(j)
                        .step_by(n)
                        .copied()
                        .collect()
                })
                .collect();
            let first = cols[0][0];
            if cols.iter().flatten().all(|&x| (x - first).abs() < 1e-9) {
                return f64::NAN;
            }
            let refs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
            ess(&refs)
        })
        .collect()
}

/// The service on one thread: the task's samples, its CPU and wall seconds.
fn service(
    p: &ForceProblem,
    d: &Vector3<f64>,
    alpha: f64,
    spec: &SamplerSpec,
    threads: usize,
) -> (TaskSamples, f64, f64) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let (t0, c0) = (Instant::now(), cpu_seconds());
    let s = pool
        .install(|| sample_task(p, 0, d, alpha, spec, &Control::new()))
        .unwrap();
    (s, cpu_seconds() - c0, t0.elapsed().as_secs_f64())
}

/// hopsy on the task's set: its report (CPU seconds) and per-muscle ESS, or why not.
fn hopsy(
    python: &Path,
    name: &str,
    p: &ForceProblem,
    s: &TaskSamples,
    rounding: &str,
    thinning: u64,
) -> Value {
    let dir = root().join("target/sampler-bench");
    std::fs::create_dir_all(&dir).unwrap();
    let (task, out) = (
        dir.join(format!("{name}.json")),
        dir.join(format!("{name}.f64")),
    );
    // The set as G z <= h in the null-space coordinates the service walks.
    let b = s.target(p).unwrap();
    let fixed = fixed_values(&s.set(p, &b).unwrap());
    let geometry = Geometry::new(&p.a, &b, &p.lower, &p.upper, &fixed);
    let (g, h) = inequalities(&geometry);
    let rows: Vec<Vec<f64>> = (0..g.nrows())
        .map(|i| g.row(i).iter().copied().collect())
        .collect();
    let a: Vec<Vec<f64>> = (0..p.a.nrows())
        .map(|i| p.a.row(i).iter().copied().collect())
        .collect();
    let doc = json!({"A": a, "b": b, "lo": p.lower, "hi": p.upper, "G": rows, "h": h.as_slice()});
    std::fs::write(&task, doc.to_string()).unwrap();
    let samples: usize = env("SAMPLER_BENCH_HOPSY_SAMPLES").unwrap_or(100_000);
    let timeout = Duration::from_secs(env("SAMPLER_BENCH_HOPSY_TIMEOUT").unwrap_or(300));
    let chains = 4;
    let mut child = Command::new(python)
        .arg(root().join("python/benchmarks/sampler_hopsy.py"))
        .arg(&task)
        .arg(&out)
        .args([samples, thinning as usize, chains].map(|x| x.to_string()))
        .args([rounding, "1"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("hopsy's python");
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > timeout {
            child.kill().unwrap();
            child.wait().unwrap();
            return json!({"rounding": rounding, "unfinished_after_s": timeout.as_secs()});
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = child.wait_with_output().unwrap();
    let Ok(mut report) = serde_json::from_slice::<Value>(&o.stdout) else {
        return json!({"rounding": rounding, "failed": o.status.to_string()});
    };
    let bytes = std::fs::read(&out).unwrap();
    let z: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let rows: Vec<f64> = if report["form"] == "z" {
        z.chunks_exact(geometry.dim())
            .flat_map(|z| geometry.point(z))
            .collect()
    } else {
        z
    };
    let e = muscle_ess(&rows, p.n_muscles(), chains);
    let cpu = report["round_cpu_s"].as_f64().unwrap() + report["sample_cpu_s"].as_f64().unwrap();
    let min_ess = min(e.iter().copied().filter(|x| !x.is_nan()));
    report["thinning"] = json!(thinning);
    report["samples"] = json!(samples);
    report["cpu_s"] = json!(cpu);
    report["min_ess"] = json!(min_ess);
    report["min_ess_per_cpu_s"] = json!(min_ess / cpu);
    report
}

fn main() {
    let models = std::env::var_os("MUSCLEFEAS_MODELS")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("../shared/models"));
    let only: Option<Vec<String>> = std::env::var("SAMPLER_BENCH_TASKS")
        .ok()
        .map(|s| s.split(',').map(str::to_string).collect());
    let spec = SamplerSpec {
        samples: env("SAMPLER_BENCH_SAMPLES").unwrap_or(defaults::DEFAULT_SAMPLES),
        chains: defaults::DEFAULT_CHAINS,
        thinning: env("SAMPLER_BENCH_THINNING").unwrap_or(defaults::DEFAULT_THINNING),
        burn_in: env("SAMPLER_BENCH_BURN_IN").unwrap_or(defaults::DEFAULT_BURN_IN),
        seed: 1,
        walk: std::env::var("SAMPLER_BENCH_WALK")
            .ok()
            .and_then(|w| Walk::parse(&w))
            .unwrap_or(defaults::DEFAULT_WALK),
    };
    let seeds: u64 = env("SAMPLER_BENCH_SEEDS").unwrap_or(1);
    let python = hopsy_python();
    println!(
        "{}",
        json!({"service": {"walk": spec.walk.name(), "samples": spec.samples, "chains": spec.chains,
            "thinning": spec.thinning, "burn_in": spec.burn_in, "threads": 1},
            "hopsy": python.as_ref().map(|p| p.display().to_string())})
    );
    let mut ratios = vec![];
    for (name, file, d, alpha) in TASKS {
        if only.as_ref().is_some_and(|o| !o.iter().any(|x| x == name)) {
            continue;
        }
        let model = match file {
            "ARM" => arm_model(&models),
            "LEG" => LimbModel::from_json_bytes(&std::fs::read(leg_model()).unwrap()).unwrap(),
            _ => LimbModel::from_json_bytes(&std::fs::read(models.join(file)).unwrap()).unwrap(),
        };
        let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
        let d = Vector3::from(d).normalize();
        let mut runs = vec![];
        let mut last = None;
        for seed in 1..=seeds {
            let spec = SamplerSpec {
                seed,
                ..spec.clone()
            };
            let (s, cpu, wall) = service(&p, &d, alpha, &spec, 1);
            assert_eq!(s.walk.status, Status::Ok, "{name}: {:?}", s.walk.reason);
            let r = task_json(&p, &s, 40);
            let e: Vec<f64> = r["ess"]
                .as_array()
                .unwrap()
                .iter()
                .filter_map(Value::as_f64)
                .collect();
            let rhat = r["rhat"]
                .as_array()
                .unwrap()
                .iter()
                .filter_map(Value::as_f64);
            runs.push(
                json!({"seed": seed, "cpu_s": cpu, "wall_s": wall, "min_ess": min(e.clone()),
                "min_ess_per_cpu_s": min(e) / cpu, "rhat_max": -min(rhat.map(|x| -x)),
                "converged": r["converged"], "rounding": r["rounding"]}),
            );
            last = Some(s);
        }
        let s = last.unwrap();
        let per_cpu = min(runs
            .iter()
            .map(|r| r["min_ess_per_cpu_s"].as_f64().unwrap()));
        let mut line = json!({"task": name, "model": model.name, "direction": [d.x, d.y, d.z], "alpha": alpha,
            "dimension": s.walk.dimension, "fixed": s.walk.fixed.iter().filter(|&&f| f).count(),
            "chebyshev_radius": s.walk.radius, "service": runs});
        if let Some(python) = &python {
            // hopsy at each thinning (multiples of the dimension), compared at its best.
            let multiples = std::env::var("SAMPLER_BENCH_HOPSY_THINNING").unwrap_or("2,8".into());
            let hopsy_runs: Vec<Value> = multiples
                .split(',')
                .map(|m| {
                    let thinning = m.trim().parse::<u64>().unwrap() * s.walk.dimension as u64;
                    let h = hopsy(python, name, &p, &s, "round", thinning);
                    if h.get("unfinished_after_s").is_none() {
                        return h;
                    }
                    json!({"round": h, "unrounded": hopsy(python, name, &p, &s, "none", thinning)})
                })
                .collect();
            let best = |r: &Value| {
                r["min_ess_per_cpu_s"]
                    .as_f64()
                    .or(r["unrounded"]["min_ess_per_cpu_s"].as_f64())
            };
            if let Some(hp) = hopsy_runs.iter().filter_map(best).reduce(f64::max) {
                line["service_over_hopsy"] = json!(per_cpu / hp);
                ratios.push((name, per_cpu / hp));
            }
            line["hopsy"] = json!(hopsy_runs);
        }
        println!("{line}");
    }
    if !ratios.is_empty() {
        println!(
            "{}",
            json!({"min_ess_per_cpu_s_service_over_hopsy": ratios.iter().map(|(n, r)| json!({"task": n, "ratio": r})).collect::<Vec<_>>(),
                "smallest": min(ratios.iter().map(|r| r.1))})
        );
    }
    // Chains in parallel: the default task on 1 and 2 threads, alternating.
    if only.is_none() || std::env::var("SAMPLER_BENCH_THREADS").is_ok() {
        let model =
            LimbModel::from_json_bytes(&std::fs::read(models.join("cat-birdy.json")).unwrap())
                .unwrap();
        let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
        let d = Vector3::new(0.3, -0.2, -1.0).normalize();
        let (mut one, mut two) = (vec![], vec![]);
        for _ in 0..5 {
            one.push(service(&p, &d, 0.8, &spec, 1).2);
            two.push(service(&p, &d, 0.8, &spec, 2).2);
        }
        one.sort_by(f64::total_cmp);
        two.sort_by(f64::total_cmp);
        println!(
            "{}",
            json!({"bench": "birdy-xz-0.8 at the defaults, wall seconds (5 runs each, alternating)",
                "one_thread": one, "two_threads": two, "speedup_of_medians": one[2] / two[2]})
        );
    }
}
