//! Monte Carlo throughput on the paper's arm (17 muscles, 5 dofs) over the
//! 44-interval disc throw: iterations per second per core.
//!
//! `cargo bench --bench velocity [-- ITERATIONS]` (default 2,000,000). Models
//! come from `../shared/models` or `$MUSCLEFEAS_MODELS`.

use std::path::PathBuf;
use std::time::Instant;

use musclefeas::control::Control;
use musclefeas::model::{LimbModel, Motion};
use musclefeas::velocity::{self, MonteCarloParams, VelocityParams};

/// User + system CPU time of this process (Linux `/proc/self/stat`, 100 ticks/s):
/// on a shared machine it measures our work where wall time does not.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn main() {
    let dir = std::env::var_os("MUSCLEFEAS_MODELS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/models"));
    let model =
        LimbModel::from_json_bytes(&std::fs::read(dir.join("human-arm-17.json")).unwrap()).unwrap();
    let motion = Motion::from_bytes(&std::fs::read(dir.join("disc-throw.json")).unwrap()).unwrap();
    let iterations: u64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(2_000_000);
    // `MUSCLEFEAS_BENCH_THREADS=1,2` (default) picks the pool sizes.
    let thread_counts: Vec<usize> = std::env::var("MUSCLEFEAS_BENCH_THREADS")
        .unwrap_or_else(|_| "1,2".into())
        .split(',')
        .filter_map(|t| t.trim().parse().ok())
        .collect();
    for (label, fiber) in [("moment arms", 0.0), ("moment arms + fibre lengths", 0.25)] {
        let params = VelocityParams {
            monte_carlo: Some(MonteCarloParams {
                iterations,
                moment_arm_spread: 0.25,
                fiber_length_spread: fiber,
                seed: 1,
            }),
            ..VelocityParams::default()
        };
        for &threads in &thread_counts {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let (t, cpu0) = (Instant::now(), cpu_seconds());
            let res = pool
                .install(|| velocity::analyse(&model, &motion, &params, &Control::new()))
                .unwrap();
            let s = t.elapsed().as_secs_f64();
            let cpu = cpu_seconds().zip(cpu0).map(|(a, b)| a - b);
            let mc = res.monte_carlo.unwrap();
            println!(
                "{label}: {iterations} iterations, {threads} thread(s): {s:.3} s wall, {:.0} iterations/s/core by wall time{} (INFRA p95 at interval 26: {:.4})",
                iterations as f64 / s / threads as f64,
                cpu.map(|c| format!(", {:.0} iterations per CPU-second", iterations as f64 / c))
                    .unwrap_or_default(),
                mc.p95[8 * 44 + 26]
            );
        }
    }
}
