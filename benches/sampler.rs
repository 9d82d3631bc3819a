//! Hit-and-run on a cat's feasible activation set (cat-birdy, 31 muscles, 7 dofs:
//! a 24-dimensional polytope), beside a straightforward numpy hit-and-run on the
//! same polytope (`benches/sampler_numpy.py`) in the same run.
//!
//! `cargo bench --bench sampler` prints JSON lines: walk steps per second of one
//! chain on one thread; a default job's task (10,000 samples, 4 chains) on 1 and
//! 2 threads with its effective samples per second per muscle; and the numpy
//! walk's steps and effective samples per second with the ratios. Effective
//! sample sizes of both come from the same estimator (`sampling::diagnostics::ess`).
//! Environment: `MUSCLEFEAS_MODELS` (models folder), `SAMPLER_BENCH_PYTHON`
//! (default `python3`, needs numpy), `SAMPLER_BENCH_NUMPY_STEPS` (default 200,000),
//! `SAMPLER_BENCH_THINNING` and `SAMPLER_BENCH_BURN_IN` (default: the job defaults).

use std::path::PathBuf;
use std::time::Instant;

use musclefeas::control::Control;
use musclefeas::feasibility::{ActivationLimits, ForceProblem};
use musclefeas::jobs::kinds::activation_samples::{DEFAULT_BURN_IN, DEFAULT_THINNING};
use musclefeas::lp::clarabel::Clarabel;
use musclefeas::model::LimbModel;
use musclefeas::sampling::centre::chebyshev_centre;
use musclefeas::sampling::diagnostics::ess;
use musclefeas::sampling::geometry::Geometry;
use musclefeas::sampling::rounding::dikin;
use musclefeas::sampling::walk::Chain;
use musclefeas::sampling::{SamplerSpec, Walk, sample_task};
use nalgebra::Vector3;
use serde_json::json;

/// User + system CPU seconds of this process (Linux `/proc/self/stat`).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = &stat[stat.rfind(')').map_or(0, |i| i + 2)..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// ESS of each column of row-major single-chain samples.
fn column_ess(rows: &[f64], n: usize, cols: &[usize]) -> Vec<f64> {
    cols.iter()
        .map(|&j| {
            let c: Vec<f64> = rows.iter().skip(j).step_by(n).copied().collect();
            ess(&[&c])
        })
        .collect()
}

fn main() {
    let dir = std::env::var_os("MUSCLEFEAS_MODELS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/models"));
    let model =
        LimbModel::from_json_bytes(&std::fs::read(dir.join("cat-birdy.json")).unwrap()).unwrap();
    let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
    let direction = Vector3::new(0.3, -0.2, -1.0).normalize();
    let alpha = 0.7;
    let thinning: u64 = std::env::var("SAMPLER_BENCH_THINNING")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(DEFAULT_THINNING);
    let spec = SamplerSpec {
        samples: 10_000,
        chains: 4,
        thinning,
        burn_in: std::env::var("SAMPLER_BENCH_BURN_IN")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(DEFAULT_BURN_IN),
        seed: 1,
        walk: Walk::HitAndRun,
    };
    // The polytope itself, from a one-sample run's LP answer.
    let probe = sample_task(
        &p,
        0,
        &direction,
        alpha,
        &SamplerSpec {
            samples: 4,
            chains: 1,
            ..spec.clone()
        },
        &Control::new(),
    )
    .unwrap();
    let b = probe.target(&p).unwrap();
    let fixed: Vec<Option<f64>> = probe.fixed.iter().map(|_| None).collect();
    let g = Geometry::new(&p.a, &b, &p.lower, &p.upper, &fixed);
    let centre = chebyshev_centre(&g, &mut Clarabel::new()).unwrap().unwrap();
    println!(
        "{}",
        json!({"polytope": "cat-birdy", "direction": [direction.x, direction.y, direction.z], "alpha": alpha,
        "dimension": g.dim(), "free_muscles": g.free.len(), "chebyshev_radius": centre.radius})
    );

    // Raw steps per second of one chain on this thread.
    let n = p.n_muscles();
    let free: Vec<usize> = (0..n).collect();
    let rounding = dikin(&g, &centre.z);
    let mut rust_single = None;
    for walk in [Walk::HitAndRun, Walk::Coordinate] {
        let steps = 4_000_000u64;
        let mut chain = Chain::new(&g, &centre.z, walk, 7);
        if let Some(r) = &rounding {
            chain.round_with(&r.factor);
        }
        let rows = steps / thinning;
        let mut out = vec![0.0; rows as usize * n];
        // Rounding (Dikin, then the burn-in's) first, then the timed steps.
        chain
            .run(spec.burn_in, 1, &mut vec![0.0; n], &Control::new())
            .unwrap();
        let (t0, c0) = (Instant::now(), cpu_seconds());
        chain.run(0, thinning, &mut out, &Control::new()).unwrap();
        let (wall, cpu) = (t0.elapsed().as_secs_f64(), cpu_seconds() - c0);
        let e = column_ess(&out, n, &free);
        let ess_per_s: Vec<f64> = e.iter().map(|x| x / wall).collect();
        println!(
            "{}",
            json!({"bench": "one chain, one thread (after its burn-in)", "walk": walk.name(), "steps": steps, "thinning": thinning,
            "wall_s": wall, "cpu_s": cpu, "steps_per_s": steps as f64 / wall, "steps_per_cpu_s": steps as f64 / cpu,
            "ess_per_s_per_muscle": {"min": ess_per_s.iter().copied().fold(f64::INFINITY, f64::min), "median": median(ess_per_s.clone())}})
        );
        if walk == Walk::HitAndRun {
            rust_single = Some((
                steps as f64 / wall,
                median(ess_per_s.clone()),
                ess_per_s.iter().copied().fold(f64::INFINITY, f64::min),
            ));
        }
    }

    // A default task, chains in parallel.
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (t0, c0) = (Instant::now(), cpu_seconds());
        let s = pool
            .install(|| sample_task(&p, 0, &direction, alpha, &spec, &Control::new()))
            .unwrap();
        let (wall, cpu) = (t0.elapsed().as_secs_f64(), cpu_seconds() - c0);
        // The job's own diagnostics.
        let summary = musclefeas::sampling::report::task_json(&p, &s, 40);
        let floats = |key: &str| -> Vec<f64> {
            summary[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        };
        let (e, rhat) = (floats("ess"), floats("rhat"));
        println!(
            "{}",
            json!({"bench": "default task (LPs + 4 chains)", "threads": threads, "samples": spec.samples, "thinning": thinning,
            "burn_in": spec.burn_in, "wall_s": wall, "cpu_s": cpu, "steps": spec.steps(),
            "ess": {"min": e.iter().copied().fold(f64::INFINITY, f64::min), "median": median(e.clone())},
            "ess_per_s_per_muscle": {"min": e.iter().copied().fold(f64::INFINITY, f64::min) / wall, "median": median(e.clone()) / wall},
            "rhat_max": rhat.iter().copied().fold(0.0, f64::max)})
        );
    }

    // numpy on the same polytope: the basis, offset, limits and start.
    let target = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target");
    let poly = target.join("sampler-polytope.json");
    let samples = target.join("sampler-numpy-samples.f64");
    let nf = g.free.len();
    let basis: Vec<Vec<f64>> = (0..nf)
        .map(|i| g.basis.row(i).iter().copied().collect())
        .collect();
    std::fs::write(
        &poly,
        json!({"basis": basis, "x0": g.x0_free(), "lo": g.lo, "hi": g.hi, "start": centre.z})
            .to_string(),
    )
    .unwrap();
    let python = std::env::var("SAMPLER_BENCH_PYTHON").unwrap_or_else(|_| "python3".into());
    let steps: u64 = std::env::var("SAMPLER_BENCH_NUMPY_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200_000);
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("benches/sampler_numpy.py");
    let out = std::process::Command::new(&python)
        .arg(&script)
        .args([
            poly.to_str().unwrap(),
            samples.to_str().unwrap(),
            &steps.to_string(),
            &thinning.to_string(),
        ])
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
            let wall = report["wall_s"].as_f64().unwrap();
            let bytes = std::fs::read(&samples).unwrap();
            let rows: Vec<f64> = bytes
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                .collect();
            let e = column_ess(&rows, nf, &(0..nf).collect::<Vec<_>>());
            let ess_per_s: Vec<f64> = e.iter().map(|x| x / wall).collect();
            let (np_med, np_min) = (
                median(ess_per_s.clone()),
                ess_per_s.iter().copied().fold(f64::INFINITY, f64::min),
            );
            let (rs_steps, rs_med, rs_min) = rust_single.unwrap();
            println!(
                "{}",
                json!({"bench": "numpy hit-and-run, one chain", "python": python, "steps": steps, "thinning": thinning,
                "wall_s": wall, "steps_per_s": steps as f64 / wall,
                "ess_per_s_per_muscle": {"min": np_min, "median": np_med},
                "rust_over_numpy": {"steps_per_s": rs_steps / (steps as f64 / wall), "ess_per_s_median": rs_med / np_med, "ess_per_s_min": rs_min / np_min}})
            );
        }
        Ok(o) => println!(
            "{}",
            json!({"bench": "numpy hit-and-run", "skipped": String::from_utf8_lossy(&o.stderr)})
        ),
        Err(e) => println!(
            "{}",
            json!({"bench": "numpy hit-and-run", "skipped": format!("{python}: {e}")})
        ),
    }
}
