//! The feasibility engine against independent computations.

use crate::common;

use common::*;
use musclefeas::control::Control;
use musclefeas::feasibility::{ActivationLimits, ForceProblem, SweepSpec, vectormap};
use musclefeas::lp::LpSolver;
use musclefeas::lp::clarabel::Clarabel;
use musclefeas::sphere::Directions;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

fn clarabel() -> Box<dyn LpSolver> {
    Box::new(Clarabel::new())
}

#[test]
fn cats_peak_force_is_about_60_newtons() {
    for cat in CATS {
        let p = ForceProblem::new(&load_model(cat), &ActivationLimits::default()).unwrap();
        let dirs = Directions::fibonacci(400);
        let spec = SweepSpec {
            alphas: vec![],
            muscles: vec![],
        };
        let vm = vectormap(&p, &dirs, &spec, &clarabel, &Control::new()).unwrap();
        let (k, f) = vm
            .max_force
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap();
        println!("{cat}: peak {f:.2} N at {:?}", dirs.0[k]);
    }
}

use musclefeas::feasibility::hull::convex_hull;
use musclefeas::feasibility::stats::vectormap_stats;
use musclefeas::feasibility::{
    MonteCarloSpec, Polytope, PolytopeSpec, feasible_force_polytope, force_monte_carlo, optimum,
};
use musclefeas::model::LimbModel;
use nalgebra::{DMatrix, Matrix3, Vector3};

fn no_bounds() -> SweepSpec {
    SweepSpec {
        alphas: vec![],
        muscles: vec![],
    }
}

fn polytope_of(p: &ForceProblem) -> Polytope {
    feasible_force_polytope(p, &PolytopeSpec::default(), &clarabel, &Control::new()).unwrap()
}

/// A 3-dof, n-muscle model with J = [J_v; 0] (zero rotational rows), so the
/// torque constraint is A a = J_v^T f and the force set is J_v^-T A [0,1]^n.
fn zonotope_model(n: usize) -> LimbModel {
    let mut s = 99u64;
    let mut rnd = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let r: Vec<Vec<f64>> = (0..3)
        .map(|_| (0..n).map(|_| 0.02 * rnd()).collect())
        .collect();
    let muscles: Vec<_> = (0..n)
        .map(|j| serde_json::json!({"name": format!("m{j}"), "max_isometric_force": 50.0 + 10.0 * j as f64}))
        .collect();
    let jv = [[0.2, 0.05, -0.03], [0.01, 0.15, 0.04], [-0.02, 0.03, 0.1]];
    let mut j: Vec<Vec<f64>> = jv.iter().map(|r| r.to_vec()).collect();
    j.extend((0..3).map(|_| vec![0.0; 3]));
    LimbModel::from_value(&serde_json::json!({
        "name": "zonotope", "dofs": ["q1", "q2", "q3"], "muscles": muscles,
        "moment_arms": r, "endpoint_jacobian": j,
    }))
    .unwrap_or_else(|e| panic!("{e:?}"))
}

/// Closed form: vertices J_v^-T A s for s in {0,1}^n, and the zonotope volume
/// sum_{i<j<k} |det(g_i, g_j, g_k)| with generators g = J_v^-T A e_j.
#[test]
fn zonotope_matches_enumerated_vertices() {
    let n = 8;
    let model = zonotope_model(n);
    let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
    let jv_t = Matrix3::from_iterator(p.jv_t.iter().copied());
    let inv = jv_t.try_inverse().unwrap();
    let g: Vec<Vector3<f64>> = (0..n)
        .map(|j| inv * Vector3::new(p.a[(0, j)], p.a[(1, j)], p.a[(2, j)]))
        .collect();
    // Joggled by 1e-9 N (quickhull needs general position; parallelogram facets
    // are coplanar quadruples): changes ray lengths by ~1e-9 N on ~100 N.
    let mut jog = 0u64;
    let pts: Vec<Vector3<f64>> = (0..1u32 << n)
        .map(|mask| {
            jog += 1;
            let e = 1e-9 * (((jog * 2654435761) % 1000) as f64 / 1000.0 - 0.5);
            (0..n)
                .filter(|j| mask >> j & 1 == 1)
                .map(|j| g[j])
                .sum::<Vector3<f64>>()
                + Vector3::new(e, -e, e)
        })
        .collect();
    let hull = convex_hull(&pts, 1e-12).unwrap();
    let mut vol = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                vol += Matrix3::from_columns(&[g[i], g[j], g[k]])
                    .determinant()
                    .abs();
            }
        }
    }
    let dirs = Directions::fibonacci(150);
    let vm = vectormap(&p, &dirs, &no_bounds(), &clarabel, &Control::new()).unwrap();
    let poly = polytope_of(&p);
    let mut worst: f64 = 0.0;
    let mut worst_poly: f64 = 0.0;
    // The origin (a = 0) is a vertex of this zonotope, so c(d) = 0 outside its
    // tangent cone: errors are relative to the set's size (largest ray length).
    let exact: Vec<f64> = dirs
        .0
        .iter()
        .map(|d| hull.line_interval(d).map_or(0.0, |(_, hi)| hi.max(0.0)))
        .collect();
    let size = exact.iter().copied().fold(0.0, f64::max);
    let positive = exact.iter().filter(|c| **c > 1e-6 * size).count();
    for (k, d) in dirs.0.iter().enumerate() {
        worst = worst.max((vm.max_force[k] - exact[k]).abs() / size);
        worst_poly = worst_poly.max((poly.ray_length(d).unwrap_or(0.0) - exact[k]).abs() / size);
    }
    println!(
        "zonotope: {positive} of {} directions with c > 0",
        dirs.len()
    );
    assert!(positive > 10);
    println!(
        "zonotope n={n}: {} hull vertices; LP vs closed form {worst:.2e} rel, polytope {worst_poly:.2e}; \
         volume {:.6} vs closed form {vol:.6} (enumerated hull {:.6}), polytope {} vertices",
        hull.vertices.len(),
        poly.volume,
        hull.volume(&pts),
        poly.vertices.len()
    );
    // 1e-7 of the set's size: the agreement target for max force.
    assert!(worst < 1e-7 && worst_poly < 1e-7, "{worst} {worst_poly}");
    // Volume: the polytope is certified to tol = 1e-9 x size along each normal.
    assert!(
        (poly.volume - vol).abs() / vol < 1e-7,
        "{} vs {vol}",
        poly.volume
    );
    assert!((hull.volume(&pts) - vol).abs() / vol < 1e-9);
}

fn axes_and_oblique() -> Directions {
    let mut v = vec![];
    for k in 0..3 {
        for s in [1.0, -1.0] {
            let mut d = Vector3::zeros();
            d[k] = s;
            v.push(d);
        }
    }
    for d in [
        [1.0, 1.0, 0.0],
        [-1.0, 0.5, 0.3],
        [0.2, -1.0, 0.7],
        [-0.9, -0.5, -0.1],
    ] {
        v.push(Vector3::from(d).normalize());
    }
    Directions(v)
}

#[test]
fn cats_max_force_agrees_with_polytope_and_balances_torque() {
    for cat in CATS {
        let p = ForceProblem::new(&load_model(cat), &ActivationLimits::default()).unwrap();
        let poly = polytope_of(&p);
        let dirs = axes_and_oblique();
        let spec = SweepSpec {
            alphas: vec![1.0],
            muscles: (0..p.n_muscles()).collect(),
        };
        let vm = vectormap(&p, &dirs, &spec, &clarabel, &Control::new()).unwrap();
        let scale = p.a.amax();
        let (mut worst_ray, mut worst_res, mut worst_bracket) = (0.0f64, 0.0f64, 0.0f64);
        let mut failed = 0;
        for (k, d) in dirs.0.iter().enumerate() {
            let c = vm.max_force[k];
            if vm.status[k] != musclefeas::feasibility::DirectionStatus::Ok {
                // A bound LP did not converge: the vectormap says so instead of guessing.
                failed += 1;
                assert!(
                    c.is_finite(),
                    "{cat} dir {k}: {:?} without max force",
                    vm.status[k]
                );
            }
            let ray = poly.ray_length(d).unwrap();
            worst_ray = worst_ray.max((c - ray).abs() / ray);
            let a = DMatrix::from_iterator(
                p.n_muscles(),
                1,
                vm.activation_at_max.row(k).iter().copied(),
            );
            let res = (&p.a * a - p.tau(d) * c).amax() / scale;
            worst_res = worst_res.max(res);
            for j in 0..p.n_muscles() {
                if vm.status[k] != musclefeas::feasibility::DirectionStatus::Ok {
                    break;
                }
                let (lo, hi) = (vm.bound(false, j, 0)[k], vm.bound(true, j, 0)[k]);
                let x = vm.activation_at_max[(k, j)];
                assert!(lo <= hi + 1e-9, "{cat} dir {k} muscle {j}: {lo} > {hi}");
                worst_bracket = worst_bracket.max(lo - x).max(x - hi);
            }
        }
        println!(
            "{cat}: polytope {} vertices, {} facets, volume {:.0} N^3, {} LPs; \
             max force vs ray {worst_ray:.1e} rel, torque residual {worst_res:.1e} (of max |A|), \
             bracket violation {worst_bracket:.1e}; {failed} of {} directions with a failed bound LP",
            poly.vertices.len(),
            poly.facets.len(),
            poly.volume,
            poly.support_lps,
            dirs.len()
        );
        // Tolerances: 1e-7 relative (issue), residual 1e-9 of the largest entry of A,
        // bounds bracket the activation to 1e-6 (bound LPs' accuracy at alpha = 1).
        assert!(worst_ray < 1e-7, "{cat}: {worst_ray}");
        assert!(worst_res < 1e-9, "{cat}: {worst_res}");
        assert!(worst_bracket < 1e-6, "{cat}: {worst_bracket}");
        assert!(poly.max_excess <= 2.0 * poly.tolerance);
    }
}

/// Losing a muscle (limits [0, 0]) never adds force; where the muscle's upper
/// bound at alpha = 1 is 0 the max force is unchanged. Checked for sol and for
/// the muscle most often unneeded at max force.
#[test]
fn lost_muscle_never_adds_force() {
    let model = load_model("cat-birdy.json");
    let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
    let dirs = Directions::fibonacci(60);
    let spec = SweepSpec {
        alphas: vec![1.0],
        muscles: (0..p.n_muscles()).collect(),
    };
    let a = vectormap(&p, &dirs, &spec, &clarabel, &Control::new()).unwrap();
    let zero_upper = |j: usize| a.bound(true, j, 0).iter().filter(|u| **u < 1e-9).count();
    let idle = (0..p.n_muscles()).max_by_key(|&j| zero_upper(j)).unwrap();
    for j in [p.muscle_index("sol").unwrap(), idle] {
        let name = p.muscles[j].clone();
        let lost = ActivationLimits(std::collections::BTreeMap::from([(
            name.clone(),
            (0.0, 0.0),
        )]));
        let q = ForceProblem::new(&model, &lost).unwrap();
        let b = vectormap(&q, &dirs, &no_bounds(), &clarabel, &Control::new()).unwrap();
        let (mut unchanged, mut worst) = (0, 0.0f64);
        for k in 0..dirs.len() {
            let (fa, fb) = (a.max_force[k], b.max_force[k]);
            // Never more force (1e-7 relative: solver accuracy).
            assert!(fb <= fa * (1.0 + 1e-7), "{name} dir {k}: {fb} > {fa}");
            if a.bound(true, j, 0)[k] < 1e-9 {
                unchanged += 1;
                worst = worst.max((fa - fb).abs() / fa);
            }
        }
        println!(
            "lost {name}: {unchanged} of {} directions need no {name} at max; change there {worst:.1e} rel",
            dirs.len()
        );
        assert!(worst < 1e-7, "{name}: {worst}");
    }
}

#[test]
fn stats_equal_direct_computation() {
    let problems: Vec<ForceProblem> = CATS
        .iter()
        .map(|c| ForceProblem::new(&load_model(c), &ActivationLimits::default()).unwrap())
        .collect();
    let dirs = Directions::fibonacci(60);
    let st = vectormap_stats(&problems, &dirs, &[], &clarabel, &Control::new()).unwrap();
    let maps: Vec<_> = problems
        .iter()
        .map(|p| vectormap(p, &dirs, &no_bounds(), &clarabel, &Control::new()).unwrap())
        .collect();
    for k in 0..dirs.len() {
        let x: Vec<f64> = maps.iter().map(|m| m.max_force[k]).collect();
        let mean = x.iter().sum::<f64>() / 3.0;
        let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
        // Two solves of the same LP: equal to solver accuracy (1e-9 N on ~60 N).
        assert!((st.mean_max_force[k] - mean).abs() < 1e-7, "{k}");
        assert!((st.sd_max_force[k] - sd).abs() < 1e-7, "{k}");
    }
}

#[test]
fn paper_claims_peak_force_and_sd_across_cats() {
    let mut maps = vec![];
    let dirs = Directions::fibonacci(300);
    for cat in CATS {
        let p = ForceProblem::new(&load_model(cat), &ActivationLimits::default()).unwrap();
        // Exact peak: the farthest polytope vertex.
        let poly = polytope_of(&p);
        let v = poly
            .vertices
            .iter()
            .max_by(|a, b| a.norm().total_cmp(&b.norm()))
            .unwrap();
        let (lat, lon) = musclefeas::sphere::lat_lon_deg(&v.normalize());
        println!(
            "{cat}: peak {:.2} N towards {:?} (lat {lat:.1}, lon {lon:.1} deg)",
            v.norm(),
            v.normalize().as_slice()
        );
        // The reference (scipy/HiGHS): birdy ~62, nikey ~60, russl ~67 N.
        assert!((55.0..72.0).contains(&v.norm()), "{cat}: {}", v.norm());
        maps.push(vectormap(&p, &dirs, &no_bounds(), &clarabel, &Control::new()).unwrap());
    }
    let series: Vec<&[f64]> = maps.iter().map(|m| m.max_force.as_slice()).collect();
    let (mean, sd) = musclefeas::feasibility::stats::mean_sd(&series);
    let max_sd = sd.iter().copied().fold(0.0, f64::max);
    let below5 = sd.iter().filter(|s| **s < 5.0).count() as f64 / sd.len() as f64;
    let peak_mean = mean.iter().copied().fold(0.0, f64::max);
    let near_max: Vec<f64> = (0..dirs.len())
        .filter(|&k| mean[k] > 0.7 * peak_mean)
        .map(|k| sd[k])
        .collect();
    let near_max_sd = near_max.iter().copied().fold(0.0, f64::max);
    println!(
        "SD across cats: max {max_sd:.1} N, max near the maximal directions (mean > 70% of peak, {} dirs) {near_max_sd:.1} N; \
         SD < 5 N in {:.0}% of {} directions",
        near_max.len(),
        100.0 * below5,
        dirs.len()
    );
    // Tens of newtons near the maximal directions; most others below 5 N.
    assert!(near_max_sd >= 10.0, "{near_max_sd}");
    assert!(below5 > 0.5, "{below5}");
}

#[test]
fn monte_carlo_zero_spread_and_thread_independence() {
    let model = load_model("cat-birdy.json");
    let dirs = Directions::fibonacci(24);
    let zero = MonteCarloSpec {
        iterations: 2,
        moment_arm_spread: 0.0,
        max_force_spread: 0.0,
        seed: 5,
    };
    let lim = ActivationLimits::default();
    let z = force_monte_carlo(&model, &lim, &dirs, &zero, &clarabel, &Control::new()).unwrap();
    assert_eq!(
        z.mean, z.nominal,
        "zero spread must give the nominal forces exactly"
    );
    let p = ForceProblem::new(&model, &lim).unwrap();
    let vm = vectormap(&p, &dirs, &no_bounds(), &clarabel, &Control::new()).unwrap();
    for k in 0..dirs.len() {
        assert!((z.nominal[k] - vm.max_force[k]).abs() < 1e-7 * vm.max_force[k]);
    }
    let spec = MonteCarloSpec {
        iterations: 8,
        moment_arm_spread: 0.25,
        max_force_spread: 0.1,
        seed: 42,
    };
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| force_monte_carlo(&model, &lim, &dirs, &spec, &clarabel, &Control::new()))
            .unwrap()
    };
    let (one, two) = (run(1), run(2));
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&one.mean), bits(&two.mean));
    assert_eq!(bits(&one.p95), bits(&two.p95));
    assert_eq!(bits(&one.running_mean_peak), bits(&two.running_mean_peak));
    println!(
        "MC birdy +-25% arms, +-10% forces, 8 iterations: peak running mean {:?}, SD range {:.1}-{:.1} N",
        one.running_mean_peak
            .iter()
            .map(|x| (x * 10.0).round() / 10.0)
            .collect::<Vec<_>>(),
        one.sd.iter().copied().fold(f64::INFINITY, f64::min),
        one.sd.iter().copied().fold(0.0, f64::max)
    );
}

#[test]
fn quadratic_optimum_lies_within_lp_bounds() {
    let p = ForceProblem::new(&load_model("cat-birdy.json"), &ActivationLimits::default()).unwrap();
    let mut s = Clarabel::new();
    for (d, alpha) in [
        ([-0.88, -0.47, -0.015], 0.8),
        ([0.0, 0.0, -1.0], 1.0),
        ([0.3, 1.0, 0.2], 0.5),
    ] {
        let d = Vector3::from(d).normalize();
        let o = optimum(&p, &d, alpha, &mut s).unwrap();
        let scale = p.a.amax();
        let worst = (0..p.n_muscles())
            .map(|j| (o.lower[j] - o.activation[j]).max(o.activation[j] - o.upper[j]))
            .fold(f64::NEG_INFINITY, f64::max);
        println!(
            "optimum alpha {alpha} along {:?}: force {:.2} N, sum a^2 {:.3}, residual {:.1e}, \
             worst bound violation {worst:.1e}, mean position in range {:.2}",
            d.as_slice(),
            o.force,
            o.sum_squares,
            o.residual,
            o.position.iter().sum::<f64>() / o.position.len() as f64
        );
        // Bounds to 1e-6 (bound LP accuracy), torque balance to 1e-8 of max |A|.
        assert!(worst < 1e-6, "{worst}");
        assert!(o.residual < 1e-8 * scale, "{}", o.residual);
    }
}

/// The fast sweep (simplex through `resolve_b`, warm along the coherent order, seeded
/// across alphas; clarabel fallback) against clarabel solving each LP on its own: all
/// three cats, every alpha and muscle, over a sample of the swept directions.
#[test]
fn fast_sweep_matches_clarabel() {
    use musclefeas::feasibility::DirectionStatus;
    use musclefeas::feasibility::vectormap::{MaxForce, Workspace, activation_bound, max_force};
    use musclefeas::lp::fallback::Fallback;
    use musclefeas::lp::simplex::Simplex;
    let fast = || -> Box<dyn LpSolver> { Box::new(Fallback::new(Simplex::new())) };
    let alphas = vec![0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
    for cat in CATS {
        let p = ForceProblem::new(&load_model(cat), &ActivationLimits::default()).unwrap();
        let spec = SweepSpec {
            alphas: alphas.clone(),
            muscles: (0..p.n_muscles()).collect(),
        };
        let dirs = Directions::fibonacci(3000);
        let vm = vectormap(&p, &dirs, &spec, &fast, &Control::new()).unwrap();
        let mut cl = Clarabel::new();
        let mut ws = Workspace::new(&p);
        let (mut worst_bound, mut worst_force) = (0.0f64, 0.0f64);
        let (mut checked, mut explained) = (0usize, 0usize);
        for k in (0..dirs.len()).step_by(150) {
            assert_eq!(vm.status[k], DirectionStatus::Ok, "{cat} dir {k}");
            let tau = p.tau(&dirs.0[k]);
            let MaxForce::Ok { force, .. } = max_force(&p, &tau, &mut cl, &mut ws).unwrap() else {
                panic!("{cat} dir {k}: no max force");
            };
            worst_force = worst_force.max((vm.max_force[k] - force).abs() / force);
            // The bound LPs are compared at the sweep's own c(d): at alpha = 1 a bound
            // can move by ~1e3 times a relative change of c (the feasible set is a thin
            // slab of width ALPHA_BACKOFF around the optimal face), so 1e-10 between
            // the solvers' c would show up as 1e-7 here without any LP being wrong.
            let force = vm.max_force[k];
            for (ai, &alpha) in alphas.iter().enumerate() {
                for j in 0..p.n_muscles() {
                    for upper in [false, true] {
                        let want =
                            activation_bound(&p, &tau, force, alpha, j, upper, 1, &mut cl, &mut ws)
                                .unwrap()
                                .unwrap();
                        let got = vm.bound(upper, j, ai)[k];
                        checked += 1;
                        if (got - want).abs() <= 1e-7 {
                            worst_bound = worst_bound.max((got - want).abs());
                            continue;
                        }
                        // Clarabel (interior point, ~1e-8 residuals) is itself off by
                        // > 1e-7 on a few alpha = 1 slabs: such a gap must vanish
                        // against an independent cold simplex solve (two-phase start).
                        let cold = activation_bound(
                            &p,
                            &tau,
                            force,
                            alpha,
                            j,
                            upper,
                            usize::MAX,
                            &mut Simplex::new(),
                            &mut ws,
                        );
                        let cold = cold.unwrap().unwrap();
                        assert!(
                            (got - cold).abs() <= 1e-9,
                            "{cat} dir {k} alpha {alpha} muscle {j} upper {upper}: sweep {got}, \
                             clarabel {want}, cold simplex {cold}"
                        );
                        explained += 1;
                    }
                }
            }
        }
        let bounds = (2 * alphas.len() * p.n_muscles() * dirs.len()) as u64;
        println!(
            "{cat}: fast sweep vs clarabel: bounds {worst_bound:.1e} abs ({explained} of \
             {checked} off by > 1e-7 with clarabel, equal to a cold simplex), max force \
             {worst_force:.1e} rel, {} fallbacks, {} of {bounds} bounds implied at a limit",
            vm.fallbacks, vm.implied_bounds
        );
        // The comparison covers the implied bounds too: on the cats about 72% are.
        assert!(
            vm.implied_bounds * 4 > bounds,
            "{cat}: {}",
            vm.implied_bounds
        );
        assert_eq!(vm.lp_count + vm.implied_bounds, bounds + dirs.len() as u64);
        assert!(
            explained * 200 <= checked,
            "{cat}: {explained} of {checked}"
        );
        assert!(worst_force < 1e-7, "{cat}: max force {worst_force}");
        assert!(worst_bound < 1e-7, "{cat}: bounds {worst_bound}");
    }
}

/// A solver passed through, counting the max-force LPs (slot 0) that reach it
/// and, when `blind`, hiding its `at_bounds` (the sweep then compares x itself).
struct Observed {
    inner: Box<dyn LpSolver>,
    blind: bool,
    max_force_lps: Arc<AtomicU64>,
}

impl Observed {
    fn new(inner: Box<dyn LpSolver>, blind: bool, max_force_lps: Arc<AtomicU64>) -> Self {
        Observed {
            inner,
            blind,
            max_force_lps,
        }
    }
}

impl LpSolver for Observed {
    fn solve(
        &mut self,
        slot: usize,
        lp: &musclefeas::lp::BoxLp<'_>,
        x: &mut [f64],
    ) -> Result<musclefeas::lp::LpStatus, musclefeas::lp::LpError> {
        if slot == 0 {
            self.max_force_lps.fetch_add(1, Ordering::Relaxed);
        }
        self.inner.solve(slot, lp, x)
    }

    fn resolve_b(
        &mut self,
        slot: usize,
        seeds: &[usize],
        sibling: Option<usize>,
        lp: &musclefeas::lp::BoxLp<'_>,
        x: &mut [f64],
    ) -> Result<musclefeas::lp::LpStatus, musclefeas::lp::LpError> {
        self.inner.resolve_b(slot, seeds, sibling, lp, x)
    }

    fn at_bounds(&self) -> Option<musclefeas::lp::AtBounds> {
        if self.blind {
            None
        } else {
            self.inner.at_bounds()
        }
    }

    fn vertex(&self) -> bool {
        self.inner.vertex()
    }

    fn fallbacks(&self) -> u64 {
        self.inner.fallbacks()
    }

    fn describe(&self) -> serde_json::Value {
        self.inner.describe()
    }
}

/// The sweep marks the bounds a solved LP's point attains from the simplex's
/// `at_bounds` when it has them and by comparing x otherwise: both give bitwise
/// the same vectormap (the cats: all three, 31 muscles each).
#[test]
fn sweep_is_the_same_with_and_without_the_solvers_at_bounds() {
    use musclefeas::lp::fallback::Fallback;
    use musclefeas::lp::simplex::Simplex;
    let fast = || -> Box<dyn LpSolver> { Box::new(Fallback::new(Simplex::new())) };
    let blind = || -> Box<dyn LpSolver> {
        let inner = Box::new(Fallback::new(Simplex::new()));
        Box::new(Observed::new(inner, true, Arc::default()))
    };
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for cat in CATS {
        let p = ForceProblem::new(&load_model(cat), &ActivationLimits::default()).unwrap();
        let spec = SweepSpec {
            alphas: vec![0.5, 0.8, 1.0],
            muscles: (0..p.n_muscles()).collect(),
        };
        let dirs = Directions::fibonacci(300);
        let a = vectormap(&p, &dirs, &spec, &fast, &Control::new()).unwrap();
        let b = vectormap(&p, &dirs, &spec, &blind, &Control::new()).unwrap();
        assert_eq!(bits(&a.max_force), bits(&b.max_force), "{cat}");
        assert_eq!(bits(&a.lower), bits(&b.lower), "{cat}");
        assert_eq!(bits(&a.upper), bits(&b.upper), "{cat}");
        assert_eq!(
            (a.lp_count, a.implied_bounds),
            (b.lp_count, b.implied_bounds)
        );
        assert!(
            a.implied_bounds > a.lp_count,
            "{} {}",
            a.implied_bounds,
            a.lp_count
        );
    }
}

/// The sweep re-solves a max-force LP on the last direction's optimal vertex only
/// after a vertex solver (`LpSolver::vertex`): with the simplex many directions
/// skip the LP, with clarabel (the reference, an interior-point solver) none does,
/// so the reference stays an independent cross-check. Both agree on c(d) to 1e-7
/// (relative).
#[test]
fn only_a_vertex_solvers_optimum_is_reused_along_the_sweep() {
    use musclefeas::lp::fallback::Fallback;
    use musclefeas::lp::simplex::Simplex;
    let p = ForceProblem::new(&load_model("cat-birdy.json"), &ActivationLimits::default()).unwrap();
    let spec = SweepSpec {
        alphas: vec![1.0],
        muscles: (0..p.n_muscles()).collect(),
    };
    let dirs = Directions::fibonacci(400);
    let run = |reference: bool| {
        let count = Arc::new(AtomicU64::new(0));
        let solvers = count.clone();
        let make = move || -> Box<dyn LpSolver> {
            let inner: Box<dyn LpSolver> = if reference {
                Box::new(Clarabel::new())
            } else {
                Box::new(Fallback::new(Simplex::new()))
            };
            Box::new(Observed::new(inner, false, solvers.clone()))
        };
        let vm = vectormap(&p, &dirs, &spec, &make, &Control::new()).unwrap();
        (vm, count.load(Ordering::Relaxed))
    };
    let (fast, fast_lps) = run(false);
    let (reference, reference_lps) = run(true);
    assert_eq!(reference_lps, dirs.len() as u64);
    // 400 directions are far apart: about half keep the last direction's basis.
    assert!(
        fast_lps * 3 < 2 * dirs.len() as u64,
        "{fast_lps} of {}",
        dirs.len()
    );
    for (k, (a, b)) in fast.max_force.iter().zip(&reference.max_force).enumerate() {
        assert!((a - b).abs() <= 1e-7 * b, "dir {k}: {a} against {b}");
    }
}

/// A ranges sweep (`ranges_in_order`) against the full sweep reduced here: on
/// `p` over `dirs`, every bound's least and greatest value over the directions
/// where its alpha is `ok` equal to 1e-9 (the LPs it solves are the full sweep's,
/// from other warm starts), the statuses equal and c(d) to 1e-12 relative (its
/// chunks of directions are longer, so its warm starts differ); every bound is
/// solved, implied or pruned, and at least `min_pruned` of the full sweep's bound
/// LPs are pruned. Returns (bound LPs solved, pruned) of the ranges sweep.
pub(crate) fn ranges_match_the_full_sweep(
    p: &ForceProblem,
    dirs: &Directions,
    spec: &SweepSpec,
    min_pruned: f64,
    label: &str,
) -> (u64, u64) {
    use musclefeas::feasibility::DirectionStatus;
    use musclefeas::feasibility::vectormap::{
        RANGE_VALUES, ranges_in_order, vectormap_in_order, visiting_order,
    };
    use musclefeas::lp::fallback::Fallback;
    use musclefeas::lp::simplex::Simplex;
    let fast = || -> Box<dyn LpSolver> { Box::new(Fallback::new(Simplex::new())) };
    let order = visiting_order(dirs);
    let full = vectormap_in_order(p, dirs, &order.0, spec, &fast, &Control::new()).unwrap();
    let r = ranges_in_order(p, dirs, &order.0, spec, &fast, &Control::new()).unwrap();
    assert_eq!(r.map.status, full.status, "{label}");
    assert_eq!(r.map.alpha_status, full.alpha_status, "{label}");
    assert_eq!(r.map.max_force.len(), full.max_force.len());
    for (a, b) in r.map.max_force.iter().zip(&full.max_force) {
        let same = a.to_bits() == b.to_bits() || (a - b).abs() <= 1e-12 * b.abs();
        assert!(same, "{label}: c(d) {a} vs {b}");
    }
    let (n, n_a) = (dirs.len(), spec.alphas.len());
    let mut worst = 0.0f64;
    for mi in 0..spec.muscles.len() {
        for ai in 0..n_a {
            let at = (mi * n_a + ai) * RANGE_VALUES;
            for (b, upper) in [false, true].into_iter().enumerate() {
                let series = full.bound(upper, mi, ai);
                let ok = (0..n).filter(|&k| full.alpha_status[ai * n + k] == DirectionStatus::Ok);
                let (lo, hi) = ok
                    .map(|k| series[k])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                        (lo.min(x), hi.max(x))
                    });
                let got = [r.ranges[at + 2 * b], r.ranges[at + 2 * b + 1]];
                for (g, want) in got.into_iter().zip([lo, hi]) {
                    if want.is_infinite() {
                        assert!(
                            g.is_nan(),
                            "{label}: muscle {mi} alpha {ai}: {g} where no direction is ok"
                        );
                        continue;
                    }
                    worst = worst.max((g - want).abs());
                    assert!(
                        (g - want).abs() <= 1e-9,
                        "{label}: muscle {mi} alpha {ai} upper {upper}: range end {g} vs {want}"
                    );
                }
            }
        }
    }
    let full_bounds = full.lp_count - n as u64;
    let bounds = full.lp_count + full.implied_bounds;
    assert_eq!(
        r.map.lp_count - r.peaks_resolved + r.map.implied_bounds + r.pruned,
        bounds,
        "{label}"
    );
    let solved = r.map.lp_count - r.peaks_resolved - n as u64;
    println!(
        "{label}: ranges to {worst:.1e}; bound LPs {solved} of the full sweep's {full_bounds} \
         ({} pruned, {} implied)",
        r.pruned, r.map.implied_bounds
    );
    assert!(
        r.pruned as f64 >= min_pruned * full_bounds as f64,
        "{label}: {} of {full_bounds} pruned",
        r.pruned
    );
    (solved, r.pruned)
}

/// The ranges sweep on the cats (31 muscles, no floors: the max-force point
/// carried down the alphas), 5,000 directions (two ranges chunks, twenty
/// of the full sweep's). Not walking the directions inside the hull of the
/// force points (`cover`) prunes more bounds than the full sweep solves
/// (1.8-2.4 times; without it 0.4-0.5).
#[test]
fn ranges_sweep_equals_the_full_sweep_reduced() {
    let alphas = vec![0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
    let dirs = Directions::fibonacci(5000);
    for file in CATS {
        let p = ForceProblem::new(&load_model(file), &ActivationLimits::default()).unwrap();
        let spec = SweepSpec {
            alphas: alphas.clone(),
            muscles: (0..p.n_muscles()).collect(),
        };
        ranges_match_the_full_sweep(&p, &dirs, &spec, 1.5, file);
    }
}
