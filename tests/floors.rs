//! Activation floors and alpha = 1, against independent computations: the force
//! range [c_min(d), c(d)] and per-alpha statuses of the fast sweep against LPs that
//! the test builds itself and clarabel solves; exact bound curves and the optimum at
//! alpha = 1 against clarabel on the max-force LP's optimal face.

use crate::common;

use common::*;
use musclefeas::control::Control;
use musclefeas::feasibility::curves::bound_curves;
use musclefeas::feasibility::vectormap::{DirectionStatus, Workspace, bound_at};
use musclefeas::feasibility::{ActivationLimits, ForceProblem, SweepSpec, optimum, vectormap};
use musclefeas::lp::clarabel::Clarabel;
use musclefeas::lp::fallback::Fallback;
use musclefeas::lp::parametric::interpolate;
use musclefeas::lp::simplex::Simplex;
use musclefeas::lp::{BoxLp, LpSolver, LpStatus};
use musclefeas::sphere::Directions;
use nalgebra::{DMatrix, DVector};

fn fast() -> Box<dyn LpSolver> {
    Box::new(Fallback::new(Simplex::new()))
}

/// cat-nikey with vl, vm, vi and rf fixed at full activation: the knee extensors'
/// torque must be balanced, so zero force is impossible (the reproduction).
fn floored_nikey() -> ForceProblem {
    let mut limits = ActivationLimits::default();
    for m in ["vl", "vm", "vi", "rf"] {
        limits.0.insert(m.into(), (1.0, 1.0));
    }
    ForceProblem::new(&load_model("cat-nikey.json"), &limits).unwrap()
}

/// min (sign = 1) or max (sign = -1) of c over {(a, c): A a - c tau = 0, lo <= a <= hi,
/// c >= 0}, written out here and solved by clarabel; None when the set is empty.
fn reference_force(p: &ForceProblem, tau: &DVector<f64>, sign: f64) -> Option<f64> {
    let (m, n) = p.a.shape();
    let mut a = DMatrix::zeros(m, n + 1);
    a.columns_mut(0, n).copy_from(&p.a);
    a.set_column(n, &(-tau));
    let mut cost = vec![0.0; n + 1];
    cost[n] = sign;
    let (mut lower, mut upper) = (p.lower.clone(), p.upper.clone());
    lower.push(0.0);
    upper.push(f64::INFINITY);
    let lp = BoxLp {
        a: &a,
        b: &vec![0.0; m],
        cost: &cost,
        lower: &lower,
        upper: &upper,
    };
    let mut x = vec![0.0; n + 1];
    match Clarabel::new().solve(0, &lp, &mut x).unwrap() {
        LpStatus::Optimal { .. } => Some(x[n]),
        _ => None,
    }
}

/// The fast sweep under floors: c(d) to 1e-7 relative and c_min(d) to 1e-6 N of
/// clarabel; a direction is `infeasible` exactly where clarabel finds no c >= 0;
/// alpha is `infeasible` exactly where alpha c(d) < c_min(d) (ties within 1e-6
/// relative are skipped) and its bounds are NaN; every other bound matches
/// clarabel at the same force to 1e-6; nothing is `failed`.
#[test]
fn floors_give_force_ranges_and_per_alpha_statuses() {
    let p = floored_nikey();
    let alphas = vec![0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
    let spec = SweepSpec {
        alphas: alphas.clone(),
        muscles: (0..p.n_muscles()).collect(),
    };
    let dirs = Directions::fibonacci(400);
    let vm = vectormap(&p, &dirs, &spec, &fast, &Control::new()).unwrap();
    let n = dirs.len();
    let (mut ok, mut infeasible, mut alpha_infeasible, mut bounds_checked) = (0, 0, 0, 0);
    let (mut worst_min, mut worst_bound) = (0.0f64, 0.0f64);
    let mut cl = Clarabel::new();
    let mut ws = Workspace::new(&p);
    for k in 0..n {
        let tau = p.tau(&dirs.0[k]);
        assert_ne!(vm.status[k], DirectionStatus::Failed, "dir {k}");
        let Some(c_max) = reference_force(&p, &tau, -1.0) else {
            assert_eq!(vm.status[k], DirectionStatus::Infeasible, "dir {k}");
            assert!(vm.max_force[k].is_nan() && vm.min_force[k].is_nan());
            infeasible += 1;
            continue;
        };
        assert_eq!(
            vm.status[k],
            DirectionStatus::Ok,
            "dir {k}: clarabel c = {c_max}"
        );
        ok += 1;
        let c_min = reference_force(&p, &tau, 1.0).unwrap();
        assert!(
            (vm.max_force[k] - c_max).abs() <= 1e-7 * c_max.max(1.0),
            "dir {k}: c {} vs {c_max}",
            vm.max_force[k]
        );
        worst_min = worst_min.max((vm.min_force[k] - c_min).abs());
        if k % 8 != 0 {
            continue;
        }
        for (ai, &alpha) in alphas.iter().enumerate() {
            let st = vm.alpha_status[ai * n + k];
            let gap = alpha * c_max - c_min;
            if gap.abs() <= 1e-6 * c_max {
                continue;
            }
            if gap < 0.0 {
                assert_eq!(st, DirectionStatus::Infeasible, "dir {k} alpha {alpha}");
                alpha_infeasible += 1;
                for j in 0..p.n_muscles() {
                    assert!(
                        vm.bound(false, j, ai)[k].is_nan() && vm.bound(true, j, ai)[k].is_nan()
                    );
                }
                continue;
            }
            assert_eq!(st, DirectionStatus::Ok, "dir {k} alpha {alpha}");
            let target = alpha * (1.0 - 1e-9) * vm.max_force[k];
            for j in 0..p.n_muscles() {
                for upper in [false, true] {
                    let want = bound_at(&p, &tau, target, j, upper, 1, &mut cl, &mut ws)
                        .unwrap()
                        .unwrap();
                    let got = vm.bound(upper, j, ai)[k];
                    worst_bound = worst_bound.max((got - want).abs());
                    bounds_checked += 1;
                }
            }
        }
    }
    println!(
        "floored cat-nikey: {ok} ok, {infeasible} infeasible of {n}; {alpha_infeasible} \
         infeasible alphas; c_min {worst_min:.1e} N, bounds {worst_bound:.1e} ({bounds_checked})"
    );
    // The reproduction has all three kinds: feasible ranges, infeasible directions
    // and infeasible alphas within feasible directions.
    assert!(ok > 0 && infeasible > 0 && alpha_infeasible > 0);
    assert!(
        vm.min_force.iter().any(|&c| c > 1.0),
        "floors must force c_min > 0"
    );
    assert!(worst_min <= 1e-6, "c_min off by {worst_min}");
    assert!(worst_bound <= 1e-6, "bounds off by {worst_bound}");
}

/// Without floors c_min(d) = 0 everywhere and no LP is spent on it.
#[test]
fn without_floors_least_force_is_zero_for_free() {
    let p = ForceProblem::new(&load_model("cat-birdy.json"), &ActivationLimits::default()).unwrap();
    let spec = SweepSpec {
        alphas: vec![1.0],
        muscles: vec![0],
    };
    let dirs = Directions::fibonacci(64);
    let vm = vectormap(&p, &dirs, &spec, &fast, &Control::new()).unwrap();
    assert!(vm.min_force.iter().all(|&c| c == 0.0));
    assert_eq!(vm.lp_count + vm.implied_bounds, 3 * 64);
    assert!(vm.alpha_status.iter().all(|&s| s == DirectionStatus::Ok));
}

/// The exact curves' last point is labelled alpha = 1 and holds the bound on the
/// optimal face: against clarabel's bound at exactly c(d) (no backoff) to 1e-6,
/// where the value at alpha = 1 - 1e-9 can differ by the slope times 1e-9. Under
/// floors the curves start at c_min(d) / c(d) (to 1e-6), not at an infeasible alpha.
#[test]
fn exact_curves_end_at_alpha_one_and_start_at_the_floor() {
    let p = ForceProblem::new(&load_model("cat-birdy.json"), &ActivationLimits::default()).unwrap();
    let dirs = Directions::fibonacci(40);
    let muscles: Vec<usize> = (0..p.n_muscles()).collect();
    let bc = bound_curves(&p, &dirs, &muscles, 0.5, &Control::new()).unwrap();
    assert_eq!(bc.failures, 0);
    let mut ws = Workspace::new(&p);
    let mut worst = 0.0f64;
    for k in 0..dirs.len() {
        let tau = p.tau(&dirs.0[k]);
        for (mi, &j) in muscles.iter().enumerate() {
            for (upper, curve) in [(false, &bc.lower[mi][k]), (true, &bc.upper[mi][k])] {
                let &(a_end, v_end) = curve.last().unwrap();
                assert_eq!(a_end, 1.0, "dir {k} muscle {j}");
                let want = bound_at(
                    &p,
                    &tau,
                    bc.max_force[k],
                    j,
                    upper,
                    1,
                    &mut Clarabel::new(),
                    &mut ws,
                )
                .unwrap()
                .unwrap();
                worst = worst.max((v_end - want).abs());
            }
        }
    }
    println!("curve ends at alpha = 1 vs clarabel on the optimal face: {worst:.1e}");
    assert!(worst <= 1e-6, "{worst}");

    // Under floors: a fine lattice (the floored cat has a force along few directions),
    // each direction whose curves start above alpha_min checked against clarabel, and
    // a sample of the others.
    let p = floored_nikey();
    let dirs = Directions::fibonacci(4000);
    let bc = bound_curves(&p, &dirs, &[0, 5], 0.5, &Control::new()).unwrap();
    let mut floored = 0;
    for k in 0..dirs.len() {
        let starts_late = bc.lower[0][k].first().is_some_and(|s| s.0 > 0.5);
        if !starts_late && k % 40 != 0 {
            continue;
        }
        let tau = p.tau(&dirs.0[k]);
        let (Some(c_max), Some(c_min)) = (
            reference_force(&p, &tau, -1.0),
            reference_force(&p, &tau, 1.0),
        ) else {
            assert!(bc.lower[0][k].is_empty() && bc.max_force[k].is_nan());
            continue;
        };
        let start = (c_min / c_max).max(0.5);
        if start >= 1.0 - 1e-6 {
            continue;
        }
        for curve in [&bc.lower[0][k], &bc.upper[1][k]] {
            assert!(
                (curve[0].0 - start).abs() <= 1e-6,
                "dir {k}: starts at {} not {start}",
                curve[0].0
            );
            assert_eq!(curve.last().unwrap().0, 1.0);
        }
        floored += usize::from(c_min / c_max > 0.5);
    }
    assert!(
        floored > 0,
        "no direction had its curves start above alpha_min"
    );
}

/// The optimum at alpha = 1 targets c(d) itself where the solvers find that face
/// non-empty, else alpha_used = 1 - 1e-9, and says which: `force` = alpha_used c(d),
/// A a = force tau_d to 1e-6 N m, and its bounds equal the exact curves (simplex,
/// parametric) at alpha_used to 1e-6.
#[test]
fn optimum_at_alpha_one_labels_its_target() {
    let p = ForceProblem::new(&load_model("cat-birdy.json"), &ActivationLimits::default()).unwrap();
    let dirs = Directions::fibonacci(12);
    let muscles: Vec<usize> = (0..p.n_muscles()).collect();
    let bc = bound_curves(&p, &dirs, &muscles, 0.5, &Control::new()).unwrap();
    let mut exact = 0;
    for k in 0..dirs.len() {
        let o = optimum(&p, &dirs.0[k], 1.0, &mut Clarabel::new()).unwrap();
        assert!(
            o.alpha_used == 1.0 || o.alpha_used == 1.0 - 1e-9,
            "dir {k}: {}",
            o.alpha_used
        );
        exact += usize::from(o.alpha_used == 1.0);
        assert_eq!(o.force, o.alpha_used * o.max_force);
        assert!(o.residual <= 1e-6, "dir {k}: residual {}", o.residual);
        assert!((o.max_force - bc.max_force[k]).abs() <= 1e-7 * o.max_force);
        for j in 0..p.n_muscles() {
            let lo = interpolate(&bc.lower[j][k], o.alpha_used).unwrap();
            let hi = interpolate(&bc.upper[j][k], o.alpha_used).unwrap();
            assert!(
                (o.lower[j] - lo).abs() <= 1e-6,
                "dir {k} muscle {j}: {} vs {lo}",
                o.lower[j]
            );
            assert!(
                (o.upper[j] - hi).abs() <= 1e-6,
                "dir {k} muscle {j}: {} vs {hi}",
                o.upper[j]
            );
            assert!(o.activation[j] >= o.lower[j] - 1e-6 && o.activation[j] <= o.upper[j] + 1e-6);
        }
    }
    println!(
        "optimum at alpha = 1: {exact} of {} exactly on the face",
        dirs.len()
    );
}

/// A steep closed form: one dof, A = [1, 1000], J_v^T = [1 0 0], d = +x, so
/// c(d) = 1001 and muscle 0's lower bound is max(0, 1001 alpha - 1000), slope 1001:
/// exactly 1 at alpha = 1, where a backed-off alpha (1 - 1e-9) would give
/// 1 - 1.001e-6. The curve's alpha = 1 point holds 1 to 1e-9, its kink sits at
/// alpha = 1000/1001, and the optimum at alpha = 1 is a = (1, 1).
#[test]
fn steep_closed_form_is_exact_at_alpha_one() {
    let p = ForceProblem {
        a: DMatrix::from_row_slice(1, 2, &[1.0, 1000.0]),
        jv_t: DMatrix::from_row_slice(1, 3, &[1.0, 0.0, 0.0]),
        lower: vec![0.0; 2],
        upper: vec![1.0; 2],
        muscles: vec!["weak".into(), "strong".into()],
    };
    let dirs = Directions(vec![nalgebra::Vector3::x()]);
    let bc = bound_curves(&p, &dirs, &[0], 0.5, &Control::new()).unwrap();
    assert!((bc.max_force[0] - 1001.0).abs() <= 1e-9);
    let lower = &bc.lower[0][0];
    let &(a_end, v_end) = lower.last().unwrap();
    assert_eq!(a_end, 1.0, "{lower:?}");
    assert!((v_end - 1.0).abs() <= 1e-9, "{lower:?}");
    let kink = 1000.0 / 1001.0;
    assert!(
        lower
            .iter()
            .any(|&(a, v)| (a - kink).abs() <= 1e-9 && v.abs() <= 1e-9),
        "{lower:?}"
    );
    let upper = &bc.upper[0][0];
    assert_eq!(*upper.last().unwrap(), (1.0, 1.0));

    let o = optimum(&p, &nalgebra::Vector3::x(), 1.0, &mut Clarabel::new()).unwrap();
    println!(
        "steep optimum: alpha_used {}, activation {:?}",
        o.alpha_used, o.activation
    );
    assert_eq!(o.force, o.alpha_used * o.max_force);
    let want = 1001.0 * o.alpha_used - 1000.0;
    assert!(
        (o.activation[0] - want).abs() <= 1e-6,
        "{:?} vs {want}",
        o.activation
    );
    assert!((o.lower[0] - want).abs() <= 1e-6 && (o.upper[1] - 1.0).abs() <= 1e-6);
}

/// Under floors (zero force infeasible: no activation of zero force to carry
/// points down the alphas, alphas infeasible in some directions) the ranges
/// sweep still equals the full sweep reduced (`ranges_match_the_full_sweep`).
#[test]
fn ranges_sweep_under_floors_equals_the_full_sweep_reduced() {
    let p = floored_nikey();
    let spec = SweepSpec {
        alphas: vec![0.5, 0.6, 0.7, 0.8, 0.9, 1.0],
        muscles: (0..p.n_muscles()).collect(),
    };
    let dirs = Directions::fibonacci(1000);
    crate::feasibility::ranges_match_the_full_sweep(&p, &dirs, &spec, 0.1, "floored nikey");
}
