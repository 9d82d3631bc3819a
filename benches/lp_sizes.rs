//! The LP solvers at model sizes beyond the measured limbs (issue #41; run briefly:
//! `cargo bench --bench lp_sizes`): synthetic 7-dof limbs with 100, 300, 1,000 and
//! 2,000 muscles and a 3-dof one with 2,000 (`model::synthetic`), 4 random
//! directions, the bounds of 4 muscles at alpha 0.9, through the service's own
//! `vectormap()` with the default solver (simplex, clarabel fallback) and with
//! clarabel alone, and the same LPs one `linprog` call each through scipy's HiGHS
//! (benches/highs_sizes.py, one BLAS thread) in the same run. Per LP: process CPU
//! time over the LPs solved, the fastest of 5 rounds (HiGHS: of 3), and for the
//! default solver the fastest of 3 such passes over the run. Also: each
//! solver's pivots per LP on the same LPs solved cold, the time per pivot, the
//! growth exponent of the time per LP in n (least squares of log t on
//! log n over the 7-dof sizes), and (`sweep300`) the paper-style sweep (10,000
//! directions, all muscles, 6 alphas) on the 300-muscle limb, extrapolated from its
//! first coherent chunks.

use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use musclefeas::control::Control;
use musclefeas::feasibility::vectormap::vectormap_in_order;
use musclefeas::feasibility::{ActivationLimits, ForceProblem, SweepSpec, Vectormap, vectormap};
use musclefeas::lp::clarabel::Clarabel;
use musclefeas::lp::fallback::Fallback;
use musclefeas::lp::simplex::{Simplex, SimplexStats};
use musclefeas::lp::{AtBounds, BoxLp, LpError, LpSolver, LpStatus};
use musclefeas::model::synthetic::synthetic_limb;
use musclefeas::numerics::splitmix::SplitMix64;
use musclefeas::sphere::{Directions, coherent_order, normalised};
use nalgebra::{DMatrix, Vector3};

/// The seed of the benchmark's limbs (tests use others).
const SEED: u64 = 41;

/// CPU seconds of this process, all threads (ended ones too).
fn cpu_seconds() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// A default solver that adds its simplex counters to `sink` when dropped.
struct Counted {
    inner: Fallback<Simplex>,
    sink: Arc<Mutex<SimplexStats>>,
}

impl LpSolver for Counted {
    fn solve(&mut self, slot: usize, lp: &BoxLp<'_>, x: &mut [f64]) -> Result<LpStatus, LpError> {
        self.inner.solve(slot, lp, x)
    }
    fn resolve_b(
        &mut self,
        slot: usize,
        seeds: &[usize],
        sibling: Option<usize>,
        lp: &BoxLp<'_>,
        x: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        self.inner.resolve_b(slot, seeds, sibling, lp, x)
    }
    fn describe(&self) -> serde_json::Value {
        self.inner.describe()
    }
    fn at_bounds(&self) -> Option<AtBounds> {
        self.inner.at_bounds()
    }
    fn vertex(&self) -> bool {
        self.inner.vertex()
    }
    fn fallbacks(&self) -> u64 {
        self.inner.fallbacks()
    }
}

impl Drop for Counted {
    fn drop(&mut self) {
        let s = self.inner.primary().stats();
        let mut t = self.sink.lock().unwrap_or_else(|e| e.into_inner());
        t.solves += s.solves;
        t.pivots += s.pivots;
        t.cleanup_pivots += s.cleanup_pivots;
        t.no_pivot += s.no_pivot;
        t.cold_starts += s.cold_starts;
        t.refactors += s.refactors;
        t.failures += s.failures;
    }
}

/// `count` directions uniform on the sphere, from `seed`.
fn random_directions(seed: u64, count: usize) -> Directions {
    let mut rng = SplitMix64::new(seed);
    let mut next = move || rng.next_f64();
    Directions(
        (0..count)
            .map(|_| {
                let z: f64 = 2.0 * next() - 1.0;
                let phi = 2.0 * std::f64::consts::PI * next();
                let r = (1.0 - z * z).sqrt();
                normalised(Vector3::new(r * phi.cos(), r * phi.sin(), z))
            })
            .collect(),
    )
}

/// Runs `vectormap` with `make` on one thread in 5 rounds, each until at least
/// 0.1 s of CPU have passed (at least once); returns the last map and the CPU
/// seconds per run of the fastest round (other work on the machine only adds).
fn timed_map(
    p: &ForceProblem,
    dirs: &Directions,
    spec: &SweepSpec,
    make: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
) -> (Vectormap, f64) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..5 {
        let (t0, mut runs) = (cpu_seconds(), 0);
        loop {
            let vm = pool
                .install(|| vectormap(p, dirs, spec, make, &Control::new()))
                .expect("not cancelled");
            runs += 1;
            last = Some(vm);
            let spent = cpu_seconds() - t0;
            if spent >= 0.1 || runs >= 50 {
                best = best.min(spent / runs as f64);
                break;
            }
        }
    }
    (last.expect("five rounds"), best)
}

/// The LPs of the map, each solved cold by `s` (slot usize::MAX keeps no
/// state): max force per direction, then the bounds. Returns CPU s per LP and
/// the pivots per max-force LP, and counts the LPs not solved in `failed`.
fn cold_lps(
    p: &ForceProblem,
    dirs: &Directions,
    spec: &SweepSpec,
    s: &mut Simplex,
    failed: &mut u64,
) -> (f64, f64) {
    let (m, n) = p.a.shape();
    let mut mf = DMatrix::zeros(m, n + 1);
    mf.columns_mut(0, n).copy_from(&p.a);
    let mut cost = vec![0.0; n + 1];
    cost[n] = -1.0;
    let (lo, mut up) = (vec![0.0; n + 1], vec![1.0; n + 1]);
    up[n] = f64::INFINITY;
    let (zero, mut x) = (vec![0.0; m], vec![0.0; n + 1]);
    let t0 = cpu_seconds();
    let (mut lps, mut max_force_pivots) = (0, 0);
    for d in &dirs.0 {
        let tau = &p.jv_t * d;
        for i in 0..m {
            mf[(i, n)] = -tau[i];
        }
        let lp = BoxLp {
            a: &mf,
            b: &zero,
            cost: &cost,
            lower: &lo,
            upper: &up,
        };
        let before = s.stats().pivots;
        let c = match s.solve(usize::MAX, &lp, &mut x) {
            Ok(LpStatus::Optimal { objective }) => -objective,
            _ => {
                *failed += 1;
                0.0
            }
        };
        max_force_pivots += s.stats().pivots - before;
        lps += 1;
        let b: Vec<f64> = tau.iter().map(|t| spec.alphas[0] * c * t).collect();
        for &j in &spec.muscles {
            for sign in [1.0, -1.0] {
                let mut cj = vec![0.0; n];
                cj[j] = sign;
                let lp = BoxLp {
                    a: &p.a,
                    b: &b,
                    cost: &cj,
                    lower: &lo[..n],
                    upper: &up[..n],
                };
                if s.solve(usize::MAX, &lp, &mut x[..n]).is_err() {
                    *failed += 1;
                }
                lps += 1;
            }
        }
    }
    let spent = cpu_seconds() - t0;
    (
        spent / lps as f64,
        max_force_pivots as f64 / dirs.0.len() as f64,
    )
}

/// scipy HiGHS on the same LPs (benches/highs_sizes.py); (us per LP, values in the
/// order max force, then min and max per muscle, per direction), None without
/// python3 and scipy.
fn highs(p: &ForceProblem, dirs: &Directions, spec: &SweepSpec) -> Option<(f64, Vec<f64>)> {
    let (m, n) = p.a.shape();
    let a: Vec<Vec<f64>> = (0..m)
        .map(|i| (0..n).map(|j| p.a[(i, j)]).collect())
        .collect();
    let taus: Vec<Vec<f64>> = dirs
        .0
        .iter()
        .map(|d| (&p.jv_t * d).iter().copied().collect())
        .collect();
    let spec_json = serde_json::json!({
        "a": a, "taus": taus, "muscles": spec.muscles, "alpha": spec.alphas[0],
    });
    let path = std::env::temp_dir().join(format!("lp_sizes_{}_{m}x{n}.json", std::process::id()));
    std::fs::write(&path, spec_json.to_string()).ok()?;
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/highs_sizes.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(&path)
        .env("OPENBLAS_NUM_THREADS", "1")
        .env("OMP_NUM_THREADS", "1")
        .output()
        .ok();
    let _ = std::fs::remove_file(&path);
    let out = out?;
    if !out.status.success() {
        eprintln!("highs_sizes.py: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    let values = v["values"]
        .as_array()?
        .iter()
        .filter_map(|x| x.as_f64())
        .collect();
    Some((v["us_per_lp"].as_f64()?, values))
}

/// The map's values in highs_sizes.py's order.
fn map_values(vm: &Vectormap, n_muscles: usize) -> Vec<f64> {
    let mut out = Vec::new();
    for k in 0..vm.n_dirs() {
        out.push(vm.max_force[k]);
        for mi in 0..n_muscles {
            out.push(vm.bound(false, mi, 0)[k]);
            out.push(vm.bound(true, mi, 0)[k]);
        }
    }
    out
}

fn max_diff(a: &[f64], b: &[f64], scale: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .zip(scale)
        .map(|((x, y), s)| (x - y).abs() / s)
        .fold(0.0, f64::max)
}

/// The benchmark's LPs at one size: the synthetic limb, 4 random directions,
/// the bounds of 4 muscles at alpha 0.9.
fn bench_problem(dofs: usize, n: usize) -> (ForceProblem, Directions, SweepSpec) {
    let model = synthetic_limb(SEED + n as u64, dofs, n);
    let p = ForceProblem::new(&model, &ActivationLimits::default()).expect("problem");
    let dirs = random_directions(SEED, 4);
    let spec = SweepSpec {
        alphas: vec![0.9],
        muscles: (0..4).map(|k| k * n / 4).collect(),
    };
    (p, dirs, spec)
}

/// One size's per-LP figures (us): the default solver, clarabel, HiGHS.
struct Measured {
    dofs: usize,
    n: usize,
    fast_us: f64,
    ref_us: f64,
    highs_us: Option<f64>,
}

/// The default solver's us per LP at one size (`timed_map`).
fn fast_us(dofs: usize, n: usize) -> f64 {
    let (p, dirs, spec) = bench_problem(dofs, n);
    let make = || -> Box<dyn LpSolver> { Box::new(Fallback::new(Simplex::new())) };
    let (vm, s) = timed_map(&p, &dirs, &spec, &make);
    s * 1e6 / vm.lp_count as f64
}

/// One size, every solver, printed.
fn size(dofs: usize, n: usize) -> Measured {
    let (p, dirs, spec) = bench_problem(dofs, n);
    let sink = Arc::new(Mutex::new(SimplexStats::default()));
    let make_fast = || -> Box<dyn LpSolver> {
        Box::new(Counted {
            inner: Fallback::new(Simplex::new()),
            sink: sink.clone(),
        })
    };
    let (fast, fast_s) = timed_map(&p, &dirs, &spec, &make_fast);
    let st = *sink.lock().expect("stats");
    let make_ref = || -> Box<dyn LpSolver> { Box::new(Clarabel::new()) };
    let (reference, ref_s) = timed_map(&p, &dirs, &spec, &make_ref);
    let lps = fast.lp_count as f64;
    let fast_us = fast_s * 1e6 / lps;
    let ref_us = ref_s * 1e6 / reference.lp_count as f64;
    let mut cold = Simplex::new();
    let mut cold_failed = 0;
    let (cold_s, max_force_piv) = cold_lps(&p, &dirs, &spec, &mut cold, &mut cold_failed);
    let cold_us = cold_s * 1e6;
    let cs = cold.stats();
    let cold_piv = cs.pivots as f64 / cs.solves as f64;
    let cold_cleanup = cs.cleanup_pivots as f64 / cs.solves as f64;
    let vf = map_values(&fast, spec.muscles.len());
    let vr = map_values(&reference, spec.muscles.len());
    // Max forces relative to their size, activations absolute.
    let scale: Vec<f64> = vf
        .iter()
        .enumerate()
        .map(|(i, v)| {
            if i % (1 + 2 * spec.muscles.len()) == 0 {
                v.abs().max(1.0)
            } else {
                1.0
            }
        })
        .collect();
    let highs = highs(&p, &dirs, &spec);
    println!(
        "{dofs} dofs x {n:>4} muscles: fast {fast_us:9.2} us/LP ({:.2} pivots/LP, {} fallbacks) | \
         clarabel {ref_us:8.1} us/LP | simplex cold {cold_us:9.2} us/LP, {cold_piv:.1} \
         pivots/LP ({max_force_piv:.1} per max-force LP, {cold_cleanup:.1} cleaning up), \
         {:.3} us/pivot, {cold_failed} not solved | {} | |fast - clarabel| {:.1e}{}",
        st.pivots as f64 / st.solves.max(1) as f64,
        fast.fallbacks,
        cold_us / cold_piv.max(1.0),
        match &highs {
            Some((us, _)) => format!(
                "HiGHS {us:8.1} us/LP: {:.0}x HiGHS, {:.1}x clarabel",
                us / fast_us,
                ref_us / fast_us
            ),
            None => "HiGHS not run (python3 with scipy needed)".into(),
        },
        max_diff(&vf, &vr, &scale),
        match &highs {
            Some((_, vh)) if vh.len() == vf.len() =>
                format!(", |fast - HiGHS| {:.1e}", max_diff(&vf, vh, &scale)),
            _ => String::new(),
        }
    );
    Measured {
        dofs,
        n,
        fast_us,
        ref_us,
        highs_us: highs.map(|(us, _)| us),
    }
}

/// The paper-style sweep on the 300-muscle limb: 10,000 Fibonacci directions, all
/// muscles, 6 alphas, timed on its first `count` directions in the coherent order
/// (the sweep's own order and neighbours) and extrapolated.
fn sweep300(count: usize) {
    let n = 300;
    let model = synthetic_limb(SEED + n as u64, 7, n);
    let p = ForceProblem::new(&model, &ActivationLimits::default()).expect("problem");
    let all = Directions::fibonacci(10_000);
    let order = coherent_order(&all);
    let dirs = Directions(order[..count].iter().map(|&k| all.0[k]).collect());
    let spec = SweepSpec {
        alphas: vec![0.5, 0.6, 0.7, 0.8, 0.9, 1.0],
        muscles: (0..n).collect(),
    };
    let sink = Arc::new(Mutex::new(SimplexStats::default()));
    let make = || -> Box<dyn LpSolver> {
        Box::new(Counted {
            inner: Fallback::new(Simplex::new()),
            sink: sink.clone(),
        })
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let visit: Vec<usize> = (0..count).collect();
    let (t0, w0) = (cpu_seconds(), Instant::now());
    let vm = pool
        .install(|| vectormap_in_order(&p, &dirs, &visit, &spec, &make, &Control::new()))
        .expect("not cancelled");
    let (cpu, wall) = (cpu_seconds() - t0, w0.elapsed().as_secs_f64());
    let st = *sink.lock().expect("stats");
    let per_dir = cpu / count as f64;
    println!(
        "sweep300: first {count} of 10,000 coherent directions, 300 muscles x 6 alphas x 2: \
         {} LPs solved ({} implied) in {cpu:.2} s CPU ({wall:.2} s wall, 1 thread), {:.2} us \
         per LP, {:.2} pivots/LP, {} fallbacks: the 10,000-direction sweep extrapolates to \
         {:.0} s on one core, {:.0} s on 2",
        vm.lp_count,
        vm.implied_bounds,
        cpu * 1e6 / vm.lp_count as f64,
        st.pivots as f64 / st.solves.max(1) as f64,
        vm.fallbacks,
        per_dir * 10_000.0,
        per_dir * 5_000.0
    );
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let run = |name: &str| only.is_empty() || only.iter().any(|o| o == name);
    println!(
        "CPU: {}",
        std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|c| c
                .lines()
                .find(|l| l.starts_with("model name"))
                .map(String::from))
            .unwrap_or_default()
    );
    if run("sizes") {
        let mut all: Vec<Measured> = [(7, 100), (7, 300), (7, 1000), (7, 2000), (3, 2000)]
            .into_iter()
            .map(|(dofs, n)| size(dofs, n))
            .collect();
        // Two more passes of the default solver alone, spread over the run: the
        // fastest of the three stands (a slow phase of the machine only adds).
        for _ in 0..2 {
            for m in &mut all {
                m.fast_us = m.fast_us.min(fast_us(m.dofs, m.n));
            }
        }
        println!("the default solver per LP, the fastest of 3 passes over the run:");
        for m in &all {
            println!(
                "  {} dofs x {:>4} muscles: {:9.2} us/LP, {:.1}x clarabel{}",
                m.dofs,
                m.n,
                m.fast_us,
                m.ref_us / m.fast_us,
                match m.highs_us {
                    Some(h) => format!(", {:.0}x HiGHS ({h:.1} us/LP)", h / m.fast_us),
                    None => String::new(),
                }
            );
        }
        // Least squares slope of log t on log n over the 7-dof sizes.
        let points: Vec<(f64, f64)> = all
            .iter()
            .filter(|m| m.dofs == 7)
            .map(|m| ((m.n as f64).ln(), m.fast_us.ln()))
            .collect();
        let k = points.len() as f64;
        let mx = points.iter().map(|p| p.0).sum::<f64>() / k;
        let my = points.iter().map(|p| p.1).sum::<f64>() / k;
        let sxy: f64 = points.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
        let sxx: f64 = points.iter().map(|(x, _)| (x - mx) * (x - mx)).sum();
        println!(
            "growth of the fast solver's time per LP, 7 dofs, 100..2,000 muscles: n^{:.2}",
            sxy / sxx
        );
    }
    // `fast:N`: only the default solver's map at N muscles (7 dofs), 20 times
    // (or $LP_SIZES_RUNS),
    // for a profiler (`perf stat -e instructions`): prints the LPs solved.
    for arg in &only {
        if let Some(n) = arg.strip_prefix("fast:").and_then(|n| n.parse().ok()) {
            let (p, dirs, spec) = bench_problem(7, n);
            let make = || -> Box<dyn LpSolver> { Box::new(Fallback::new(Simplex::new())) };
            let runs = std::env::var("LP_SIZES_RUNS")
                .ok()
                .and_then(|r| r.parse().ok())
                .unwrap_or(20);
            let lps: u64 = (0..runs)
                .map(|_| {
                    vectormap(&p, &dirs, &spec, &make, &Control::new())
                        .expect("not cancelled")
                        .lp_count
                })
                .sum();
            println!("fast:{n}: {lps} LPs solved");
        }
    }
    if run("sweep300") {
        sweep300(
            std::env::var("SWEEP300_DIRECTIONS")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(100),
        );
    }
}
