//! LP benchmarks on cat birdy by default (run briefly: `cargo bench --bench lp`):
//! (a) per-LP time of clarabel, simplex cold and simplex warm (coherent and
//!     golden-angle order; `solve`, and `resolve_b` seeded by an adjacent alpha) on the
//!     activation-bound LPs, every one of them solved;
//! (b) the full sweep, 10,000 Fibonacci directions x 6 alphas x 31 muscles x {min, max}
//!     plus the max-force LP per direction, parallel over coherent chunks;
//! (c) a 100,000-direction max-force map;
//! (d) exact bound curves;
//! (e) where the sweep's time goes: the sweep of (b) on one thread, every LP timed
//!     and sorted by kind (max force, bounds per alpha) and by how it was solved
//!     (no pivot on its own slot's basis, no pivot on the seed's, warm dual simplex,
//!     full solve), with pivots per LP.
//!
//! `LP_BENCH_MODEL=leg.json` runs them on another model, and
//! `LP_BENCH_DIRECTIONS=2000` sets (e)'s direction count (e.g. one frame of a
//! `motion_vectormap` job: `cargo bench --bench lp -- breakdown`).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use musclefeas::control::Control;
use musclefeas::feasibility::vectormap::SweepLp;
use musclefeas::feasibility::{
    ActivationLimits, DirectionStatus, ForceProblem, SweepSpec, vectormap,
};
use musclefeas::lp::clarabel::Clarabel;
use musclefeas::lp::fallback::Fallback;
use musclefeas::lp::simplex::{Simplex, SimplexStats};
use musclefeas::lp::{AtBounds, BoxLp, LpError, LpSolver, LpStatus};
use musclefeas::model::LimbModel;
use musclefeas::sphere::{Directions, coherent_order};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

const ALPHAS: [f64; 6] = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0];

/// Wall time and the CPU time of all this process's threads (Linux schedstat; 0 where
/// unavailable). The machine is shared, so wall time alone overstates solve time.
struct Timer(Instant, f64);

impl Timer {
    fn start() -> Self {
        Timer(Instant::now(), cpu_seconds())
    }
    /// (wall seconds, CPU seconds) since start.
    fn read(&self) -> (f64, f64) {
        (self.0.elapsed().as_secs_f64(), cpu_seconds() - self.1)
    }
}

fn cpu_seconds() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return 0.0;
    };
    tasks
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .sum::<f64>()
        * 1e-9
}

fn model() -> LimbModel {
    let dir = std::env::var_os("MUSCLEFEAS_MODELS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/models"));
    let path = std::env::var_os("LP_BENCH_MODEL")
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.join("cat-birdy.json"));
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    LimbModel::from_json_bytes(&bytes).expect("valid model")
}

/// Everything one worker needs, allocated once.
struct Worker {
    a: DMatrix<f64>,
    mf: DMatrix<f64>,
    mf_cost: Vec<f64>,
    mf_lower: Vec<f64>,
    mf_upper: Vec<f64>,
    zero: Vec<f64>,
    /// costs[2 j + sense]: +e_j (min) or -e_j (max).
    costs: Vec<Vec<f64>>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    b: Vec<f64>,
    x: Vec<f64>,
    tau: Vec<DVector<f64>>,
    solver: Simplex,
}

impl Worker {
    fn new(model: &LimbModel, dirs: &Directions) -> Self {
        let a = model.torque_matrix();
        let (m, n) = a.shape();
        let mut mf = DMatrix::zeros(m, n + 1);
        mf.columns_mut(0, n).copy_from(&a);
        let mut mf_cost = vec![0.0; n + 1];
        mf_cost[n] = -1.0;
        let mut mf_upper = vec![1.0; n + 1];
        mf_upper[n] = f64::INFINITY;
        let costs = (0..2 * n)
            .map(|k| {
                let mut c = vec![0.0; n];
                c[k / 2] = if k % 2 == 0 { 1.0 } else { -1.0 };
                c
            })
            .collect();
        Worker {
            a,
            mf,
            mf_cost,
            mf_lower: vec![0.0; n + 1],
            mf_upper,
            zero: vec![0.0; m],
            costs,
            lower: vec![0.0; n],
            upper: vec![1.0; n],
            b: vec![0.0; m],
            x: vec![0.0; n + 1],
            tau: dirs
                .0
                .iter()
                .map(|d| model.torque_for_force(d).expect("jacobian"))
                .collect(),
            solver: Simplex::new(),
        }
    }

    fn max_force(&mut self, s: &mut impl LpSolver, slot: usize, k: usize) -> f64 {
        let n = self.a.ncols();
        for i in 0..self.a.nrows() {
            self.mf[(i, n)] = -self.tau[k][i];
        }
        let lp = BoxLp {
            a: &self.mf,
            b: &self.zero,
            cost: &self.mf_cost,
            lower: &self.mf_lower,
            upper: &self.mf_upper,
        };
        match s.solve(slot, &lp, &mut self.x) {
            Ok(LpStatus::Optimal { objective }) => -objective,
            other => panic!("max force: {other:?}"),
        }
    }

    /// Bound LP `kind` = 2 j + sense at right-hand side rhs tau_k; returns a_j. With
    /// `seed`, through `resolve_b` as the sweep does (the seed: the same bound at the
    /// previous alpha), else through `solve`.
    #[allow(clippy::too_many_arguments)]
    fn bound(
        &mut self,
        s: &mut impl LpSolver,
        slot: usize,
        seed: Option<Option<usize>>,
        kind: usize,
        rhs: f64,
        k: usize,
    ) -> f64 {
        let n = self.a.ncols();
        for (b, t) in self.b.iter_mut().zip(self.tau[k].iter()) {
            *b = rhs * t;
        }
        let lp = BoxLp {
            a: &self.a,
            b: &self.b,
            cost: &self.costs[kind],
            lower: &self.lower,
            upper: &self.upper,
        };
        let result = match seed {
            Some(seed) => s.resolve_b(slot, seed.as_slice(), None, &lp, &mut self.x[..n]),
            None => s.solve(slot, &lp, &mut self.x[..n]),
        };
        match result {
            Ok(LpStatus::Optimal { .. }) => self.x[kind / 2],
            // Not certified (clarabel: AlmostSolved): counted by the solver, NaN here.
            _ => f64::NAN,
        }
    }
}

fn per_lp(model: &LimbModel) {
    let dirs = Directions::fibonacci(10_000);
    let order = coherent_order(&dirs);
    let mut w = Worker::new(model, &dirs);
    let kinds = w.costs.len();
    let c: Vec<f64> = (0..dirs.len())
        .map(|k| {
            let mut s = std::mem::take(&mut w.solver);
            let c = w.max_force(&mut s, 0, k);
            w.solver = s;
            c
        })
        .collect();

    // Clarabel on the bound LPs of 20 directions (all alphas, all muscles).
    let mut cl = Clarabel::new();
    let t = Timer::start();
    let mut count = 0;
    for &k in order.iter().step_by(500) {
        for (ai, &alpha) in ALPHAS.iter().enumerate() {
            let rhs = if alpha >= 1.0 { 1.0 - 1e-9 } else { alpha } * c[k];
            for kind in 0..kinds {
                let _ = w.bound(&mut cl, 1 + ai * kinds + kind, None, kind, rhs, k);
                count += 1;
            }
        }
    }
    let clarabel_us = t.read().1 * 1e6 / count as f64;

    // Simplex cold (slot usize::MAX never keeps state) on 200 directions.
    let mut sx = Simplex::new();
    let t = Timer::start();
    let mut count = 0;
    for &k in order.iter().step_by(50) {
        for &alpha in &ALPHAS {
            let rhs = if alpha >= 1.0 { 1.0 - 1e-9 } else { alpha } * c[k];
            for kind in 0..kinds {
                let _ = w.bound(&mut sx, usize::MAX, None, kind, rhs, k);
                count += 1;
            }
        }
    }
    let cold_us = t.read().1 * 1e6 / count as f64;

    // Simplex warm, every slot kept, in coherent and in golden-angle order, through
    // `solve` or through `resolve_b` seeded by the previous alpha's slot. Every LP is
    // solved here: the sweep itself also skips bounds known at their limit (see (b)).
    let mut warm = |visit: &[usize], sweep_path: bool| {
        let mut sx = Simplex::new();
        let t = Timer::start();
        let mut count = 0;
        for &k in visit {
            for (ai, &alpha) in ALPHAS.iter().enumerate() {
                let rhs = if alpha >= 1.0 { 1.0 - 1e-9 } else { alpha } * c[k];
                for kind in 0..kinds {
                    let slot = 1 + ai * kinds + kind;
                    let seed = sweep_path.then(|| (ai > 0).then(|| slot - kinds));
                    let _ = w.bound(&mut sx, slot, seed, kind, rhs, k);
                    count += 1;
                }
            }
        }
        let us = t.read().1 * 1e6 / count as f64;
        let st = sx.stats();
        (
            us,
            st.pivots as f64 / st.solves as f64,
            st.no_pivot as f64 / st.solves as f64,
        )
    };
    let (coherent_us, coherent_piv, coherent_none) = warm(&order, false);
    let (sweep_us, sweep_piv, sweep_none) = warm(&order, true);
    let golden: Vec<usize> = (0..2000).collect();
    let (golden_us, golden_piv, golden_none) = warm(&golden, false);
    println!("(a) per bound LP on cat birdy, one thread, CPU time per LP:");
    println!("    clarabel                 {clarabel_us:9.3} us");
    println!("    simplex cold             {cold_us:9.3} us");
    println!(
        "    simplex warm, coherent   {coherent_us:9.3} us  ({coherent_piv:.3} pivots/LP, \
         {:.1}% no pivot; 10,000 directions)",
        100.0 * coherent_none
    );
    println!(
        "    simplex warm, resolve_b  {sweep_us:9.3} us  ({sweep_piv:.3} pivots/LP, \
         {:.1}% no pivot; resolve_b seeded by the previous alpha)",
        100.0 * sweep_none
    );
    println!(
        "    simplex warm, golden     {golden_us:9.3} us  ({golden_piv:.3} pivots/LP, \
         {:.1}% no pivot; first 2,000 lattice points)",
        100.0 * golden_none
    );
    println!(
        "    speed-up warm coherent vs clarabel: {:.0}x",
        clarabel_us / coherent_us
    );
}

/// (b) the full sweep through the service's own path: `vectormap()` with the fast
/// solver (simplex, clarabel fallback), all 31 muscles at the six alphas.
fn full_sweep(model: &LimbModel) {
    let dirs = Directions::fibonacci(10_000);
    let p = ForceProblem::new(model, &ActivationLimits::default()).expect("problem");
    let n = p.n_muscles();
    let spec = SweepSpec {
        alphas: ALPHAS.to_vec(),
        muscles: (0..n).collect(),
    };
    let threads = rayon::current_num_threads();
    let make = || -> Box<dyn LpSolver> { Box::new(Fallback::new(Simplex::new())) };
    // Best of three (LP_BENCH_REPEAT; 1 for profilers): the machine is shared.
    let repeat = std::env::var("LP_BENCH_REPEAT")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let mut best = (f64::INFINITY, f64::INFINITY);
    let mut vm = None;
    for _ in 0..repeat {
        let t = Timer::start();
        let v = vectormap(&p, &dirs, &spec, &make, &Control::new()).expect("not cancelled");
        let (secs, cpu) = t.read();
        best = (best.0.min(secs), best.1.min(cpu));
        vm = Some(v);
    }
    let vm = vm.expect("ran");
    let (secs, cpu) = best;
    let (lps, implied) = (vm.lp_count, vm.implied_bounds);
    let results = lps + implied;
    let not_ok = vm
        .status
        .iter()
        .filter(|s| **s != DirectionStatus::Ok)
        .count();
    println!(
        "(b) full sweep (vectormap, best of 3): {} directions, {results} LP results ({lps} \
         solved, {implied} bounds implied at their limit) in {secs:.3} s wall on {threads} \
         threads; CPU {cpu:.3} s = {:.3} us per result ({:.3} us per LP solved), so {:.3} s \
         on {threads} free cores; {} fallbacks, {not_ok} directions not ok; results digest \
         {:016x}",
        dirs.len(),
        cpu * 1e6 / results as f64,
        cpu * 1e6 / lps as f64,
        cpu / threads as f64,
        vm.fallbacks,
        digest(&vm)
    );
}

/// FNV-1a's step over the 64-bit patterns of every number of a vectormap (one
/// word at a time, so it adds little to an instruction count): equal digests
/// mean a change left the results bit for bit as they were.
fn digest(vm: &musclefeas::feasibility::Vectormap) -> u64 {
    let series = [
        &vm.max_force[..],
        &vm.min_force[..],
        vm.activation_at_max.as_slice(),
        &vm.lower[..],
        &vm.upper[..],
    ];
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for v in series.into_iter().flatten() {
        h = (h ^ v.to_bits()).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// How an LP of the sweep was solved, from the simplex's counters around the call.
#[derive(Clone, Copy)]
enum Route {
    /// No pivot, on the slot's own basis (the previous direction's).
    Own,
    /// No pivot, on a seed's basis (the same bound at the next larger or smaller alpha).
    Seed,
    /// The dual simplex from the slot's cached reduced costs.
    WarmDual,
    /// `solve`'s full path (warm start with a fresh evaluation, or cold).
    Full,
}

const ROUTES: [(&str, Route); 4] = [
    ("no pivot, own", Route::Own),
    ("no pivot, seed", Route::Seed),
    ("warm dual", Route::WarmDual),
    ("full solve", Route::Full),
];

/// LPs, time (in `ticks`) and pivots of one kind of LP and one route.
#[derive(Default, Clone, Copy)]
struct Tally {
    lps: u64,
    ticks: u64,
    pivots: u64,
}

/// The CPU's time-stamp counter: a clock read in a few dozen cycles, where
/// `Instant::now` costs ~100 ns on this machine (more than most LPs here).
#[cfg(target_arch = "x86_64")]
fn ticks() -> u64 {
    // SAFETY: RDTSC has no preconditions on x86_64 (it only reads a counter).
    unsafe { core::arch::x86_64::_rdtsc() }
}

/// Elsewhere a monotonic clock in nanoseconds (dearer: the breakdown overstates).
#[cfg(not(target_arch = "x86_64"))]
fn ticks() -> u64 {
    use std::sync::OnceLock;
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_nanos() as u64
}

impl Tally {
    fn add(&mut self, o: &Tally) {
        self.lps += o.lps;
        self.ticks += o.ticks;
        self.pivots += o.pivots;
    }
}

/// A sweep solver (simplex with the clarabel fallback, as the service's) that times
/// every LP and files it under its kind (`SweepLp`: row 0 max force, rows 1..=n_alphas
/// the bounds of each alpha, the last the rest) and its route. On drop it adds its
/// tallies to `sink`.
struct Probe {
    inner: Fallback<Simplex>,
    n_alphas: usize,
    n_sel: usize,
    tallies: Vec<[Tally; 4]>,
    sink: Arc<Mutex<Vec<[Tally; 4]>>>,
}

impl Probe {
    fn row(&self, slot: usize) -> usize {
        match SweepLp::of_slot(slot, self.n_alphas, self.n_sel) {
            SweepLp::MaxForce => 0,
            SweepLp::Bound { alpha, .. } => 1 + alpha,
            SweepLp::MinForce | SweepLp::Other => 1 + self.n_alphas,
        }
    }

    fn timed(
        &mut self,
        slot: usize,
        call: impl FnOnce(&mut Fallback<Simplex>) -> Result<LpStatus, LpError>,
    ) -> Result<LpStatus, LpError> {
        let before = self.inner.primary().stats();
        let t = ticks();
        let result = call(&mut self.inner);
        let spent = ticks() - t;
        let after = self.inner.primary().stats();
        let diff = |f: fn(&SimplexStats) -> u64| f(&after) - f(&before);
        let route = if diff(|s| s.seeded) > 0 {
            Route::Seed
        } else if diff(|s| s.warm_dual) > 0 {
            Route::WarmDual
        } else if diff(|s| s.no_pivot) > 0 && diff(|s| s.refactors) == 0 {
            Route::Own
        } else {
            Route::Full
        };
        let row = self.row(slot);
        let t = &mut self.tallies[row][route as usize];
        t.lps += 1;
        t.ticks += spent;
        t.pivots += diff(|s| s.pivots);
        result
    }
}

impl LpSolver for Probe {
    fn solve(&mut self, slot: usize, lp: &BoxLp<'_>, x: &mut [f64]) -> Result<LpStatus, LpError> {
        self.timed(slot, |s| s.solve(slot, lp, x))
    }

    fn resolve_b(
        &mut self,
        slot: usize,
        seeds: &[usize],
        sibling: Option<usize>,
        lp: &BoxLp<'_>,
        x: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        self.timed(slot, |s| s.resolve_b(slot, seeds, sibling, lp, x))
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

impl Drop for Probe {
    fn drop(&mut self) {
        let mut sink = self.sink.lock().unwrap_or_else(|e| e.into_inner());
        for (dst, src) in sink.iter_mut().zip(&self.tallies) {
            for (d, s) in dst.iter_mut().zip(src) {
                d.add(s);
            }
        }
    }
}

/// (e) The sweep of (b) on one thread with every LP timed (`Probe`). The timer's own
/// cost (two `ticks` per LP, measured here) is subtracted from each row, and ticks are
/// converted to CPU seconds by the run's CPU time over its ticks.
fn breakdown(model: &LimbModel) {
    let count = std::env::var("LP_BENCH_DIRECTIONS").map_or(10_000, |v| {
        v.parse()
            .expect("LP_BENCH_DIRECTIONS: a number of directions")
    });
    let dirs = Directions::fibonacci(count);
    let p = ForceProblem::new(model, &ActivationLimits::default()).expect("problem");
    let n = p.n_muscles();
    let spec = SweepSpec {
        alphas: ALPHAS.to_vec(),
        muscles: (0..n).collect(),
    };
    let rows = ALPHAS.len() + 2;
    let sink = Arc::new(Mutex::new(vec![[Tally::default(); 4]; rows]));
    let make = || -> Box<dyn LpSolver> {
        Box::new(Probe {
            inner: Fallback::new(Simplex::new()),
            n_alphas: ALPHAS.len(),
            n_sel: n,
            tallies: vec![[Tally::default(); 4]; rows],
            sink: sink.clone(),
        })
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let t = Timer::start();
    let t0 = ticks();
    let vm = pool
        .install(|| vectormap(&p, &dirs, &spec, &make, &Control::new()))
        .expect("not cancelled");
    let (secs, cpu) = t.read();
    // Seconds of CPU per tick: on a loaded machine the thread runs part of the time.
    let tick_s = cpu / (ticks() - t0) as f64;
    // The timer's cost per LP: a pair of reads around nothing (best of 5).
    let reps = 100_000u64;
    let overhead = (0..5)
        .map(|_| {
            let start = ticks();
            let mut sum = 0u64;
            for _ in 0..reps {
                let t = ticks();
                sum = sum.wrapping_add(ticks() - t);
            }
            std::hint::black_box(sum);
            (ticks() - start) as f64 / reps as f64
        })
        .fold(f64::INFINITY, f64::min);
    let tallies = sink.lock().expect("tallies").clone();
    let net = |t: &Tally| (t.ticks as f64 - overhead * t.lps as f64).max(0.0) * tick_s;
    let all_lps: u64 = tallies.iter().flatten().map(|t| t.lps).sum();
    let lp_secs: f64 = tallies.iter().flatten().map(net).sum();
    println!(
        "(e) where the sweep's time goes: the sweep of (b) on 1 thread, every LP timed: \
         {secs:.3} s wall, CPU {cpu:.3} s (LP times below are CPU: counter ticks scaled by \
         CPU / wall); {all_lps} LPs take {lp_secs:.3} s (the timer's {:.0} ns per LP \
         subtracted), the rest of the sweep {:.3} s ({} bounds implied at a limit)",
        overhead * tick_s * 1e9,
        cpu - lp_secs - overhead * tick_s * all_lps as f64,
        vm.implied_bounds
    );
    println!(
        "    {:<14} {:>9} {:>7} {:>8} {:>8} | share of LPs by route: {}",
        "LPs",
        "count",
        "s",
        "ns/LP",
        "piv/LP",
        ROUTES.map(|(name, _)| name).join(" / ")
    );
    let mut by_route = [Tally::default(); 4];
    for (row, t) in tallies.iter().enumerate() {
        let name = match row {
            0 => "max force".to_string(),
            r if r <= ALPHAS.len() => format!("bounds a={:.1}", ALPHAS[r - 1]),
            _ => "other".to_string(),
        };
        let mut total = Tally::default();
        for (r, route) in t.iter().enumerate() {
            total.add(route);
            by_route[r].add(route);
        }
        if total.lps == 0 {
            continue;
        }
        let s: f64 = t.iter().map(net).sum();
        let shares: Vec<String> = t
            .iter()
            .map(|r| format!("{:.1}%", 100.0 * r.lps as f64 / total.lps as f64))
            .collect();
        println!(
            "    {name:<14} {:>9} {s:>7.3} {:>8.0} {:>8.3} | {}",
            total.lps,
            s * 1e9 / total.lps as f64,
            total.pivots as f64 / total.lps as f64,
            shares.join(" / ")
        );
    }
    let max_force_lps: u64 = tallies[0].iter().map(|t| t.lps).sum();
    println!(
        "    max force re-solved on the last direction's vertex, no LP \
         (`OptimalFace::advance`, in the rest): {}",
        (dirs.len() as u64).saturating_sub(max_force_lps)
    );
    for ((name, _), t) in ROUTES.iter().zip(&by_route) {
        if t.lps > 0 {
            println!(
                "    route {name:<15} {:>9} LPs, {:>7.3} s, {:>6.0} ns/LP, {:.3} pivots/LP",
                t.lps,
                net(t),
                net(t) * 1e9 / t.lps as f64,
                t.pivots as f64 / t.lps as f64
            );
        }
    }
}

/// (c) max force only, 100,000 directions.
fn max_force_map(model: &LimbModel) {
    let dirs = Directions::fibonacci(100_000);
    let order = coherent_order(&dirs);
    let threads = rayon::current_num_threads();
    let chunks: Vec<&[usize]> = order.chunks(order.len().div_ceil(threads)).collect();
    let mut workers: Vec<Worker> = chunks.iter().map(|_| Worker::new(model, &dirs)).collect();
    let t = Timer::start();
    let sums: Vec<f64> = workers
        .par_iter_mut()
        .zip(chunks.par_iter())
        .map(|(w, ch)| {
            let mut s = std::mem::take(&mut w.solver);
            let total = ch.iter().map(|&k| w.max_force(&mut s, 0, k)).sum::<f64>();
            w.solver = s;
            total
        })
        .collect();
    let (secs, cpu) = t.read();
    let st: Vec<_> = workers.iter().map(|w| w.solver.stats()).collect();
    let cold: u64 = st.iter().map(|s| s.cold_starts).sum();
    let pivots: u64 = st.iter().map(|s| s.pivots).sum();
    println!(
        "(c) max-force map: {} directions in {secs:.3} s on {threads} threads \
         wall; CPU {cpu:.3} s = {:.2} us/LP, so {:.3} s on {threads} free cores; \
         {:.2} pivots/LP, {cold} cold starts; mean force {:.2} N)",
        dirs.len(),
        cpu * 1e6 / dirs.len() as f64,
        cpu / threads as f64,
        pivots as f64 / dirs.len() as f64,
        sums.iter().sum::<f64>() / dirs.len() as f64
    );
}

/// (d) exact bound curves over alpha in [0.5, 1 - 1e-9] for every muscle, min and max,
/// on 100 directions.
fn exact_curves(model: &LimbModel) {
    use musclefeas::lp::parametric::value_curve;
    let dirs = Directions::fibonacci(100);
    let order = coherent_order(&dirs);
    let mut w = Worker::new(model, &dirs);
    let n = model.n_muscles();
    let mut curve_solver = Simplex::new();
    let (mut curves, mut pieces) = (0, 0);
    let t = Timer::start();
    for &k in &order {
        let mut s = std::mem::take(&mut w.solver);
        let c = w.max_force(&mut s, 0, k);
        w.solver = s;
        let b1: Vec<f64> = w.tau[k].iter().map(|t| c * t).collect();
        for kind in 0..2 * n {
            let lp = BoxLp {
                a: &w.a,
                b: &b1,
                cost: &w.costs[kind],
                lower: &w.lower,
                upper: &w.upper,
            };
            if let Ok(curve) = value_curve(&mut curve_solver, kind, &lp, 0.5, 1.0 - 1e-9) {
                curves += 1;
                pieces += curve.len().saturating_sub(1);
            }
        }
    }
    let (secs, cpu) = t.read();
    println!(
        "(d) exact bound curves: {curves} curves ({} directions x {} muscles x 2) in {secs:.3} s \
         wall, CPU {:.1} us/curve; {:.1} linear pieces per curve",
        dirs.len(),
        n,
        cpu * 1e6 / curves as f64,
        pieces as f64 / curves as f64
    );
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    // `cargo bench --bench lp -- sweep` runs only the named sections.
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let run = |name: &str| only.is_empty() || only.iter().any(|o| o == name);
    let model = model();
    if run("per_lp") {
        per_lp(&model);
    }
    if run("sweep") {
        full_sweep(&model);
    }
    if run("maxforce") {
        max_force_map(&model);
    }
    if run("curves") {
        exact_curves(&model);
    }
    if run("breakdown") {
        breakdown(&model);
    }
}
