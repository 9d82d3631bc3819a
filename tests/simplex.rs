//! The simplex backend against clarabel (an interior-point method: an independent
//! computation) on random, degenerate, infeasible and unbounded LPs and on the three
//! cat hindlimbs' max-force and activation-bound LPs; and warm-started sweeps against
//! cold solves.

use std::path::PathBuf;

use musclefeas::lp::clarabel::Clarabel;
use musclefeas::lp::fallback::Fallback;
use musclefeas::lp::simplex::Simplex;
use musclefeas::lp::{BoxLp, LpError, LpSolver, LpStatus};
use musclefeas::model::LimbModel;
use musclefeas::sphere::{Directions, coherent_order};
use nalgebra::{DMatrix, DVector};

/// splitmix64: a tiny deterministic PRNG for the tests.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unif(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unif()
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// An owned LP.
struct Lp {
    a: DMatrix<f64>,
    b: Vec<f64>,
    cost: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl Lp {
    fn view(&self) -> BoxLp<'_> {
        BoxLp {
            a: &self.a,
            b: &self.b,
            cost: &self.cost,
            lower: &self.lower,
            upper: &self.upper,
        }
    }
}

/// Random LP. `degenerate`: the point generating b sits at bounds for most variables,
/// columns and costs are duplicated. `shift`: b is moved off A x0 (often infeasible).
fn random_lp(rng: &mut Rng, degenerate: bool, shift: bool) -> Lp {
    // One LP in four has more rows than the fixed-width kernels (LANES = 8) hold.
    let m = if rng.below(4) == 0 {
        9 + rng.below(4)
    } else {
        1 + rng.below(6)
    };
    let n = m + rng.below(12);
    let mut a = DMatrix::from_fn(m, n, |_, _| rng.range(-1.0, 1.0));
    let (mut lower, mut upper, mut x0) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for j in 0..n {
        let (lo, up) = match rng.below(10) {
            0 => (0.0, f64::INFINITY),
            1 => {
                let v = rng.range(-0.5, 0.5);
                (v, v)
            }
            2 => (rng.range(0.1, 0.6), 1.0),
            3 => (f64::NEG_INFINITY, f64::INFINITY),
            4 => (-1.0, rng.range(0.0, 2.0)),
            _ => (0.0, 1.0),
        };
        lower[j] = lo;
        upper[j] = up;
        let (l, u) = (lo.max(-2.0), up.min(lo.max(-2.0) + 2.0));
        x0[j] = if degenerate && rng.unif() < 0.8 {
            if rng.unif() < 0.5 { l } else { u }
        } else {
            rng.range(l, u)
        };
    }
    let mut cost: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
    if degenerate && n >= 2 {
        for _ in 0..2 {
            let (j, k) = (rng.below(n), rng.below(n));
            let col = a.column(j).into_owned();
            a.set_column(k, &col);
            cost[k] = cost[j];
            lower[k] = lower[j];
            upper[k] = upper[j];
            x0[k] = x0[j];
        }
        for c in cost.iter_mut() {
            if rng.unif() < 0.3 {
                *c = 0.0;
            }
        }
    }
    let mut b: Vec<f64> = (&a * DVector::from_vec(x0)).iter().copied().collect();
    if shift {
        for v in &mut b {
            *v += rng.range(-3.0, 3.0);
        }
    }
    Lp {
        a,
        b,
        cost,
        lower,
        upper,
    }
}

fn relative_gap(a: f64, b: f64) -> f64 {
    (a - b).abs() / (1.0 + b.abs())
}

/// Compares the simplex with clarabel on one LP; returns false if clarabel itself
/// could not decide it (then there is nothing to compare against).
fn compare(sx: &mut impl LpSolver, reference: &mut Clarabel, lp: &Lp, what: &str) -> bool {
    let n = lp.cost.len();
    let (mut xs, mut xr) = (vec![0.0; n], vec![0.0; n]);
    let Ok(want) = reference.solve(0, &lp.view(), &mut xr) else {
        return false;
    };
    let got = sx
        .solve(0, &lp.view(), &mut xs)
        .unwrap_or_else(|e| panic!("{what}: simplex error {e}"));
    match (got, want) {
        (LpStatus::Optimal { objective: o }, LpStatus::Optimal { objective: w }) => {
            assert!(relative_gap(o, w) < 1e-7, "{what}: objective {o} vs {w}");
            let v = lp.view().violation(&xs);
            assert!(v < 1e-9, "{what}: violation {v}");
            let recomputed: f64 = lp.cost.iter().zip(&xs).map(|(c, x)| c * x).sum();
            assert!((recomputed - o).abs() < 1e-12 * (1.0 + o.abs()));
        }
        // Infeasible and dual infeasible at once: either verdict is right.
        (LpStatus::Infeasible, LpStatus::Unbounded) => {
            let zero = vec![0.0; n];
            let feasibility = BoxLp {
                cost: &zero,
                ..lp.view()
            };
            let st = reference.solve(0, &feasibility, &mut xr);
            assert_eq!(st, Ok(LpStatus::Infeasible), "{what}");
        }
        // Clarabel diverging on an unbounded LP reports a huge "optimum".
        (LpStatus::Unbounded, LpStatus::Optimal { objective }) if objective.abs() > 1e6 => {}
        (g, w) => assert_eq!(g, w, "{what}"),
    }
    true
}

#[test]
fn random_lps_match_clarabel() {
    let mut rng = Rng(20240611);
    let mut reference = Clarabel::new();
    let mut counts = [0usize; 3];
    let mut compared = 0;
    let total = 1500;
    for k in 0..total {
        let lp = random_lp(&mut rng, k % 3 == 1, k % 3 == 2);
        let mut sx = Simplex::new();
        if compare(&mut sx, &mut reference, &lp, &format!("random LP {k}")) {
            compared += 1;
            let mut x = vec![0.0; lp.cost.len()];
            match sx.solve(0, &lp.view(), &mut x).unwrap() {
                LpStatus::Optimal { .. } => counts[0] += 1,
                LpStatus::Infeasible => counts[1] += 1,
                LpStatus::Unbounded => counts[2] += 1,
            }
        }
    }
    println!("compared {compared}/{total}: optimal/infeasible/unbounded {counts:?}");
    assert!(compared >= total * 95 / 100);
    assert!(counts.iter().all(|&c| c >= 50), "{counts:?}");
}

/// The same random LPs re-solved in one slot while b drifts: warm starts (dual
/// simplex) must give what cold solves give.
#[test]
fn warm_restarts_over_b_match_cold() {
    let mut rng = Rng(77);
    let mut reference = Clarabel::new();
    for k in 0..200 {
        let mut lp = random_lp(&mut rng, k % 2 == 1, false);
        let mut warm = Simplex::new();
        let b0 = lp.b.clone();
        for step in 0..10 {
            for (b, b0) in lp.b.iter_mut().zip(&b0) {
                *b = b0 * (1.0 + 0.05 * step as f64) + 0.01 * rng.range(-1.0, 1.0);
            }
            compare(
                &mut warm,
                &mut reference,
                &lp,
                &format!("LP {k} step {step}"),
            );
        }
    }
}

/// A redundant equality row (row 2 = row 0 + row 1): rank-deficient A, compared with
/// clarabel on the problem without that row.
#[test]
fn redundant_rows() {
    let mut rng = Rng(5);
    let mut reference = Clarabel::new();
    for k in 0..200 {
        let mut lp = random_lp(&mut rng, k % 2 == 0, false);
        let (m, n) = lp.a.shape();
        if m < 2 {
            continue;
        }
        let row = lp.a.row(0) + lp.a.row(1);
        let a = lp.a.clone().insert_row(m, 0.0);
        let mut a = a;
        a.set_row(m, &row);
        let mut b = lp.b.clone();
        b.push(lp.b[0] + lp.b[1]);
        let (mut xs, mut xr) = (vec![0.0; n], vec![0.0; n]);
        let Ok(want) = reference.solve(0, &lp.view(), &mut xr) else {
            continue;
        };
        std::mem::swap(&mut lp.a, &mut a);
        std::mem::swap(&mut lp.b, &mut b);
        let got = Simplex::new().solve(0, &lp.view(), &mut xs).unwrap();
        match (got, want) {
            (LpStatus::Optimal { objective: o }, LpStatus::Optimal { objective: w }) => {
                assert!(relative_gap(o, w) < 1e-7, "LP {k}: {o} vs {w}");
                assert!(lp.view().violation(&xs) < 1e-9);
            }
            (g, w) => assert_eq!(g, w, "LP {k}"),
        }
    }
}

/// A highly degenerate LP family: many identical columns, b at a vertex, zero costs.
#[test]
fn degenerate_identical_columns() {
    let mut reference = Clarabel::new();
    let m = 4;
    let n = 24;
    let a = DMatrix::from_fn(m, n, |i, j| ((i + 1) * (j % 3 + 1)) as f64 + (j % 2) as f64);
    for k in 0..12 {
        let cost: Vec<f64> = (0..n).map(|j| ((j + k) % 4) as f64 - 1.5).collect();
        let x0: Vec<f64> = (0..n)
            .map(|j| f64::from(u8::from((j + k) % 5 == 0)))
            .collect();
        let b: Vec<f64> = (&a * DVector::from_vec(x0)).iter().copied().collect();
        let lp = Lp {
            a: a.clone(),
            b,
            cost,
            lower: vec![0.0; n],
            upper: vec![1.0; n],
        };
        assert!(compare(
            &mut Simplex::new(),
            &mut reference,
            &lp,
            &format!("degenerate {k}")
        ));
    }
}

// ---- the cats ----

fn models_dir() -> PathBuf {
    std::env::var_os("MUSCLEFEAS_MODELS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/models"))
}

fn cat(name: &str) -> LimbModel {
    let path = models_dir().join(format!("cat-{name}.json"));
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    LimbModel::from_json_bytes(&bytes).expect("valid model")
}

const ALPHAS: [f64; 6] = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0];

/// The engine's right-hand-side factor: alpha, except 1 - 1e-9 at alpha = 1.
fn rhs_factor(alpha: f64) -> f64 {
    if alpha >= 1.0 { 1.0 - 1e-9 } else { alpha }
}

/// The sweep's LPs for one model: max c s.t. [A | -tau] [a; c] = 0, and the bound LPs
/// min/max a_j s.t. A a = f(alpha) c tau.
struct CatLps {
    a: DMatrix<f64>,
    mf: DMatrix<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    mf_cost: Vec<f64>,
    mf_lower: Vec<f64>,
    mf_upper: Vec<f64>,
    cost: Vec<f64>,
    b: Vec<f64>,
    x: Vec<f64>,
}

impl CatLps {
    fn new(model: &LimbModel, lower: Vec<f64>, upper: Vec<f64>) -> Self {
        let a = model.torque_matrix();
        let (m, n) = a.shape();
        let mut mf = DMatrix::zeros(m, n + 1);
        mf.columns_mut(0, n).copy_from(&a);
        let mut mf_cost = vec![0.0; n + 1];
        mf_cost[n] = -1.0;
        let mut mf_lower = lower.clone();
        mf_lower.push(0.0);
        let mut mf_upper = upper.clone();
        mf_upper.push(f64::INFINITY);
        CatLps {
            a,
            mf,
            lower,
            upper,
            mf_cost,
            mf_lower,
            mf_upper,
            cost: vec![0.0; n],
            b: vec![0.0; m],
            x: vec![0.0; n + 1],
        }
    }

    /// Max force in the direction whose torque is `tau` (None if infeasible).
    fn max_force(&mut self, s: &mut impl LpSolver, slot: usize, tau: &DVector<f64>) -> Option<f64> {
        let n = self.a.ncols();
        self.mf.column_mut(n).copy_from(&(-tau));
        let zero = vec![0.0; self.a.nrows()];
        let lp = BoxLp {
            a: &self.mf,
            b: &zero,
            cost: &self.mf_cost,
            lower: &self.mf_lower,
            upper: &self.mf_upper,
        };
        match s
            .solve(slot, &lp, &mut self.x)
            .expect("max-force LP solved")
        {
            LpStatus::Optimal { objective } => Some(-objective),
            LpStatus::Infeasible => None,
            LpStatus::Unbounded => panic!("max force unbounded"),
        }
    }

    /// min (sense 0) or max (sense 1) of a_j with A a = factor c tau.
    fn bound(
        &mut self,
        s: &mut impl LpSolver,
        slot: usize,
        j: usize,
        sense: usize,
        rhs: f64,
        tau: &DVector<f64>,
    ) -> Option<f64> {
        self.try_bound(s, slot, j, sense, rhs, tau)
            .expect("bound LP solved")
    }

    /// As `bound`, passing the solver's error on.
    fn try_bound(
        &mut self,
        s: &mut impl LpSolver,
        slot: usize,
        j: usize,
        sense: usize,
        rhs: f64,
        tau: &DVector<f64>,
    ) -> Result<Option<f64>, LpError> {
        for (b, t) in self.b.iter_mut().zip(tau.iter()) {
            *b = rhs * t;
        }
        self.solve_bound(s, slot, j, sense)
    }

    /// min/max a_j with A a = self.b.
    fn solve_bound(
        &mut self,
        s: &mut impl LpSolver,
        slot: usize,
        j: usize,
        sense: usize,
    ) -> Result<Option<f64>, LpError> {
        let n = self.a.ncols();
        self.cost.fill(0.0);
        self.cost[j] = if sense == 0 { 1.0 } else { -1.0 };
        let lp = BoxLp {
            a: &self.a,
            b: &self.b,
            cost: &self.cost,
            lower: &self.lower,
            upper: &self.upper,
        };
        let st = s.solve(slot, &lp, &mut self.x[..n])?;
        Ok(match st {
            LpStatus::Optimal { objective } => {
                assert!(lp.violation(&self.x[..n]) < 1e-8);
                Some(if sense == 0 { objective } else { -objective })
            }
            LpStatus::Infeasible => None,
            LpStatus::Unbounded => panic!("bound LP unbounded"),
        })
    }
}

/// Max force and every bound LP on 50 directions, warm-started in coherent order,
/// against clarabel (max force relative 1e-7, bounds absolute 1e-7).
fn cat_against_clarabel(name: &str, lower: Vec<f64>, upper: Vec<f64>, dirs: usize) {
    let model = cat(name);
    let n = model.n_muscles();
    let directions = Directions::fibonacci(dirs);
    let mut lps = CatLps::new(&model, lower, upper);
    let (mut sx, mut cl) = (Simplex::new(), Clarabel::new());
    let (mut worst_mf, mut worst_bound, mut infeasible) = (0.0f64, 0.0f64, 0);
    let (mut skipped, mut compared, mut explained) = (0, 0, 0);
    for &k in &coherent_order(&directions) {
        let tau = model.torque_for_force(&directions.0[k]).expect("jacobian");
        let c_ref = lps.max_force(&mut cl, 0, &tau);
        let c_sx = lps.max_force(&mut sx, 0, &tau);
        let Some(c_ref) = c_ref else {
            assert_eq!(c_sx, None, "{name} dir {k}: feasibility");
            infeasible += 1;
            continue;
        };
        let c_sx = c_sx.unwrap_or_else(|| panic!("{name} dir {k}: simplex says infeasible"));
        let gap = relative_gap(c_sx, c_ref);
        worst_mf = worst_mf.max(gap);
        assert!(gap < 1e-7, "{name} dir {k}: max force {c_sx} vs {c_ref}");
        for (ai, &alpha) in ALPHAS.iter().enumerate() {
            let rhs = rhs_factor(alpha) * c_ref;
            for j in 0..n {
                for sense in 0..2 {
                    let slot = 1 + (ai * n + j) * 2 + sense;
                    let got = lps.bound(&mut sx, slot, j, sense, rhs, &tau);
                    let Ok(want) = lps.try_bound(&mut cl, 0, j, sense, rhs, &tau) else {
                        skipped += 1;
                        continue;
                    };
                    compared += 1;
                    let (Some(g), Some(w)) = (got, want) else {
                        panic!("{name} dir {k} alpha {alpha} muscle {j}: {got:?} vs {want:?}");
                    };
                    if (g - w).abs() >= 1e-7 && clarabel_point_explains(&mut lps, j, sense, w) {
                        // Ill-conditioned (alpha = 1): see `clarabel_point_explains`.
                        explained += 1;
                        continue;
                    }
                    worst_bound = worst_bound.max((g - w).abs());
                    assert!(
                        (g - w).abs() < 1e-7,
                        "{name} dir {k} alpha {alpha} muscle {j} sense {sense}: {g} vs {w}"
                    );
                }
            }
        }
    }
    let st = sx.stats();
    println!(
        "{name}: worst max-force gap {worst_mf:.2e} (relative), worst bound gap \
         {worst_bound:.2e} over {compared} bound LPs ({skipped} where clarabel did not \
         converge); {explained} gaps >= 1e-7 explained by clarabel's own residual; \
         {infeasible} infeasible directions; simplex {st:?}"
    );
    assert!(
        explained * 200 <= compared,
        "{explained} unexplained-looking gaps"
    );
    assert!(
        skipped * 100 <= compared,
        "clarabel failed on {skipped} LPs"
    );
}

/// Where the optimum is very sensitive to b (at alpha = 1 the feasible set is a sliver
/// of the max-force LP's optimal face), clarabel's point x_c (in `lps.x`), feasible only
/// to ~1e-11, can beat the exact optimum by more than 1e-7. This checks that x_c
/// (clipped to the bounds) satisfies A x = b to 1e-10 and that the simplex on
/// b' = A x_c finds an optimum at least as good as x_c's value w: then clarabel's answer
/// is the exact optimum of a problem within its residual of ours, and the gap is the
/// LP's sensitivity, not a simplex error.
fn clarabel_point_explains(lps: &mut CatLps, j: usize, sense: usize, w: f64) -> bool {
    let n = lps.a.ncols();
    let xc: Vec<f64> = (0..n)
        .map(|i| lps.x[i].clamp(lps.lower[i], lps.upper[i]))
        .collect();
    let bp = &lps.a * DVector::from_column_slice(&xc);
    let residual = (0..lps.b.len())
        .map(|i| (bp[i] - lps.b[i]).abs())
        .fold(0.0, f64::max);
    let bscale = lps.b.iter().fold(1.0f64, |acc, v| acc.max(v.abs()));
    let saved = std::mem::replace(&mut lps.b, bp.iter().copied().collect());
    let at_bp = lps.solve_bound(&mut Simplex::new(), 0, j, sense);
    lps.b = saved;
    let Ok(Some(v)) = at_bp else {
        return false;
    };
    let no_worse = if sense == 0 {
        v <= w + 1e-9
    } else {
        v >= w - 1e-9
    };
    residual <= 1e-10 * bscale && no_worse
}

#[test]
fn cats_match_clarabel() {
    for name in ["birdy", "nikey", "russl"] {
        cat_against_clarabel(name, vec![0.0; 31], vec![1.0; 31], 50);
    }
}

/// A lost muscle (fixed [0, 0]) and a floor (hypertonia, [0.6, 1]) on birdy.
#[test]
fn cat_with_lost_muscle_and_floor() {
    let model = cat("birdy");
    let n = model.n_muscles();
    let sol = model.muscle_index("sol").unwrap_or(0);
    let mut upper = vec![1.0; n];
    upper[sol] = 0.0;
    cat_against_clarabel("birdy", vec![0.0; n], upper, 12);
    // A floor can make the max-force LP infeasible; statuses must then agree too.
    let mut lower = vec![0.0; n];
    lower[sol] = 0.6;
    let directions = Directions::fibonacci(40);
    let mut lps = CatLps::new(&model, lower, vec![1.0; n]);
    let (mut sx, mut cl) = (Simplex::new(), Clarabel::new());
    let mut feasible = 0;
    for &k in &coherent_order(&directions) {
        let tau = model.torque_for_force(&directions.0[k]).expect("jacobian");
        let (want, got) = (
            lps.max_force(&mut cl, 0, &tau),
            lps.max_force(&mut sx, 0, &tau),
        );
        match (got, want) {
            (Some(g), Some(w)) => {
                feasible += 1;
                assert!(relative_gap(g, w) < 1e-7, "dir {k}: {g} vs {w}")
            }
            (g, w) => assert_eq!(g, w, "dir {k}"),
        }
    }
    println!("floor on sol: {feasible}/40 directions feasible");
}

/// A sweep warm-started in coherent order equals cold solves (1e-9).
#[test]
fn warm_sweep_equals_cold() {
    let model = cat("nikey");
    let n = model.n_muscles();
    let directions = Directions::fibonacci(300);
    let mut lps = CatLps::new(&model, vec![0.0; n], vec![1.0; n]);
    let mut warm = Fallback::new(Simplex::new());
    let mut cold_pivots = 0;
    for &k in &coherent_order(&directions) {
        let tau = model.torque_for_force(&directions.0[k]).expect("jacobian");
        let c_warm = lps.max_force(&mut warm, 0, &tau).expect("feasible");
        let mut cold = Simplex::new();
        let c_cold = lps.max_force(&mut cold, 0, &tau).expect("feasible");
        assert!(relative_gap(c_warm, c_cold) < 1e-9);
        for (ai, &alpha) in ALPHAS.iter().enumerate() {
            let rhs = rhs_factor(alpha) * c_warm;
            for j in 0..n {
                for sense in 0..2 {
                    let slot = 1 + (ai * n + j) * 2 + sense;
                    let w = lps
                        .bound(&mut warm, slot, j, sense, rhs, &tau)
                        .expect("feasible");
                    let mut cold = Simplex::new();
                    let c = lps
                        .bound(&mut cold, 0, j, sense, rhs, &tau)
                        .expect("feasible");
                    cold_pivots += cold.stats().pivots;
                    assert!(
                        (w - c).abs() < 1e-9,
                        "dir {k} alpha {alpha} muscle {j}: {w} vs {c}"
                    );
                }
            }
        }
    }
    let st = warm.primary().stats();
    println!(
        "warm: {st:?}, fallbacks {}; cold pivots on the bound LPs {cold_pivots}",
        warm.fallbacks()
    );
    assert_eq!(warm.fallbacks(), 0);
    assert!(
        st.no_pivot * 2 > st.solves,
        "most warm solves need no pivot"
    );
}

#[test]
fn errors_are_not_panics() {
    let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
    let lp = BoxLp {
        a: &a,
        b: &[1.0, f64::INFINITY],
        cost: &[1.0, 1.0],
        lower: &[0.0; 2],
        upper: &[1.0; 2],
    };
    let r = Simplex::new().solve(0, &lp, &mut [0.0; 2]);
    assert!(matches!(r, Err(LpError::NotConverged(_))), "{r:?}");
    let lp = BoxLp {
        a: &a,
        b: &[1.0],
        cost: &[1.0, 1.0],
        lower: &[0.0; 2],
        upper: &[1.0; 2],
    };
    let r = Simplex::new().solve(usize::MAX, &lp, &mut [0.0; 2]);
    assert!(matches!(r, Err(LpError::Dimensions(_))), "{r:?}");
}

/// Exact bound curves over alpha (parametric right-hand side) on birdy: the
/// piecewise-linear curve, interpolated, equals clarabel at sampled alphas (1e-7) and a
/// cold simplex at those alphas and at every mid-point between breakpoints (1e-9).
#[test]
fn parametric_bound_curves_match_sampling() {
    use musclefeas::lp::parametric::{interpolate, value_curve};
    let model = cat("birdy");
    let n = model.n_muscles();
    let directions = Directions::fibonacci(12);
    let mut lps = CatLps::new(&model, vec![0.0; n], vec![1.0; n]);
    let (mut sx, mut cl, mut curve_solver) = (Simplex::new(), Clarabel::new(), Simplex::new());
    let alpha1 = 1.0 - 1e-9;
    let (mut pieces, mut curves, mut worst_cl, mut worst_sx) = (0, 0, 0.0f64, 0.0f64);
    for k in (0..12).step_by(3) {
        let tau = model.torque_for_force(&directions.0[k]).expect("jacobian");
        let c = lps.max_force(&mut sx, 0, &tau).expect("feasible");
        let b1: Vec<f64> = tau.iter().map(|t| c * t).collect();
        for j in (0..n).step_by(4) {
            for sense in 0..2 {
                let mut cost = vec![0.0; n];
                cost[j] = if sense == 0 { 1.0 } else { -1.0 };
                let lp = BoxLp {
                    a: &lps.a,
                    b: &b1,
                    cost: &cost,
                    lower: &lps.lower,
                    upper: &lps.upper,
                };
                let curve = value_curve(&mut curve_solver, 1 + 2 * j + sense, &lp, 0.5, alpha1)
                    .expect("curve");
                assert!(curve.len() >= 2, "dir {k} muscle {j}: {curve:?}");
                assert!((curve.last().unwrap().0 - alpha1).abs() < 1e-12);
                curves += 1;
                pieces += curve.len() - 1;
                // Sample alphas and the mid-points of every piece.
                let mut alphas: Vec<f64> = (0..=20).map(|i| 0.5 + 0.49 * i as f64 / 20.0).collect();
                alphas.extend(curve.windows(2).map(|w| 0.5 * (w[0].0 + w[1].0)));
                alphas.push(alpha1);
                for &alpha in &alphas {
                    let v = interpolate(&curve, alpha).expect("inside");
                    let bound = if sense == 0 { v } else { -v };
                    for (bi, t) in lps.b.iter_mut().zip(tau.iter()) {
                        *bi = alpha * c * t;
                    }
                    let exact = lps.solve_bound(&mut Simplex::new(), 0, j, sense);
                    let exact = exact.unwrap().expect("feasible");
                    worst_sx = worst_sx.max((exact - bound).abs());
                    assert!(
                        (exact - bound).abs() < 1e-9,
                        "dir {k} muscle {j} sense {sense} alpha {alpha}: curve {bound} vs {exact}"
                    );
                    if alpha <= 0.99
                        && let Ok(Some(w)) = lps.solve_bound(&mut cl, 0, j, sense)
                    {
                        worst_cl = worst_cl.max((w - bound).abs());
                        assert!(
                            (w - bound).abs() < 1e-7,
                            "alpha {alpha}: {bound} vs clarabel {w}"
                        );
                    }
                }
            }
        }
    }
    println!(
        "{curves} curves, {pieces} linear pieces; worst gap to cold simplex {worst_sx:.1e}, \
         to clarabel {worst_cl:.1e}"
    );
}
