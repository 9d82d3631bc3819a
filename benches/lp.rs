//! LP benchmarks on cat birdy (run briefly: `cargo bench --bench lp`):
//! (a) per-LP time of clarabel, simplex cold and simplex warm (coherent and
//!     golden-angle order; `solve`, and `resolve_b` seeded by an adjacent alpha) on the
//!     activation-bound LPs, every one of them solved;
//! (b) the full sweep, 10,000 Fibonacci directions x 6 alphas x 31 muscles x {min, max}
//!     plus the max-force LP per direction, parallel over coherent chunks;
//! (c) a 100,000-direction max-force map.

use std::path::PathBuf;
use std::time::Instant;

use musclefeas::control::Control;
use musclefeas::feasibility::{
    ActivationLimits, DirectionStatus, ForceProblem, SweepSpec, vectormap,
};
use musclefeas::lp::clarabel::Clarabel;
use musclefeas::lp::fallback::Fallback;
use musclefeas::lp::simplex::Simplex;
use musclefeas::lp::{BoxLp, LpSolver, LpStatus};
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
    let bytes = std::fs::read(dir.join("cat-birdy.json")).expect("cat-birdy.json");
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
            Some(seed) => s.resolve_b(slot, seed, &lp, &mut self.x[..n]),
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
         on {threads} free cores; {} fallbacks, {not_ok} directions not ok",
        dirs.len(),
        cpu * 1e6 / results as f64,
        cpu * 1e6 / lps as f64,
        cpu / threads as f64,
        vm.fallbacks
    );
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
}
