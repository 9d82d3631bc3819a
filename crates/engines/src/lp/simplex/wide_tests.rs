//! The simplex on wide LPs (hundreds to thousands of columns, the long-step dual
//! ratio test's domain) against clarabel, on synthetic limbs whose seeds differ
//! from the benchmark's (benches/lp_sizes.rs uses 41 + n).

use nalgebra::{DMatrix, DVector, Vector3};

use super::*;
use crate::lp::clarabel::Clarabel;
use crate::model::synthetic::synthetic_limb;

/// Agreement demanded of max forces (relative) and activation bounds (absolute).
const AGREE: f64 = 1e-7;

fn optimum(r: Result<LpStatus, LpError>, what: &str) -> f64 {
    match r {
        Ok(LpStatus::Optimal { objective }) => objective,
        other => panic!("{what}: {other:?}"),
    }
}

/// For `dirs` directions of a `dofs` x `n` synthetic limb: the max-force LP
/// (max c s.t. A x - c tau = 0, 0 <= x <= 1, c >= 0) and, at alpha 0.9 and 0.5,
/// the min and max of x_j for `muscles` muscles s.t. A x = alpha c tau,
/// 0 <= x <= 1; each solved by the simplex cold (a slot without state), warm in
/// its slot as directions change (`solve`, `resolve_b` for the bounds), warm with
/// the last bound solved at this direction and alpha as `resolve_b`'s sibling, or
/// for the first the max-force LP's slot (a wider LP: its basis narrowed to A's
/// columns), as the sweep calls it (taken when the slot has no basis or its own
/// is far), and by clarabel.
/// Returns the cold solves' pivots per LP.
fn agree_with_clarabel(seed: u64, dofs: usize, n: usize, dirs: usize, muscles: usize) -> f64 {
    let model = synthetic_limb(seed, dofs, n);
    let a = model.torque_matrix();
    let jv_t = model
        .endpoint_jacobian
        .as_ref()
        .expect("jacobian")
        .rows(0, 3)
        .transpose();
    let (mut cold, mut warm, mut reference) = (Simplex::new(), Simplex::new(), Clarabel::new());
    let mut sib = Simplex::new();
    let mut mf = DMatrix::zeros(dofs, n + 1);
    mf.columns_mut(0, n).copy_from(&a);
    let mut mf_cost = vec![0.0; n + 1];
    mf_cost[n] = -1.0;
    let (lower, mut upper) = (vec![0.0; n + 1], vec![1.0; n + 1]);
    upper[n] = f64::INFINITY;
    let zero = vec![0.0; dofs];
    let mut x = vec![0.0; n + 1];
    let mut cold_lps = 0u64;
    for k in 0..dirs {
        let t = k as f64 + 0.5;
        let d = Vector3::new((2.1 * t).cos(), (2.1 * t).sin(), 0.7 * (1.3 * t).cos()).normalize();
        let tau: DVector<f64> = &jv_t * d;
        mf.column_mut(n).copy_from(&(-&tau));
        let lp = BoxLp {
            a: &mf,
            b: &zero,
            cost: &mf_cost,
            lower: &lower,
            upper: &upper,
        };
        let c_ref = -optimum(reference.solve(0, &lp, &mut x), "clarabel max force");
        for (name, s, slot) in [
            ("cold", &mut cold, usize::MAX),
            ("warm", &mut warm, 0),
            ("sibling", &mut sib, 0),
        ] {
            let c = -optimum(s.solve(slot, &lp, &mut x), name);
            assert!(
                (c - c_ref).abs() <= AGREE * c_ref.abs().max(1.0),
                "{n} muscles, direction {k}, {name} max force {c} vs clarabel {c_ref}"
            );
            assert!(lp.violation(&x) <= 1e-8 * (1.0 + c_ref), "{name}: residual");
        }
        cold_lps += 1;
        for (ai, alpha) in [0.9, 0.5].into_iter().enumerate() {
            let b: Vec<f64> = tau.iter().map(|t| alpha * c_ref * t).collect();
            let mut sibling = None;
            for mi in 0..muscles {
                let j = mi * n / muscles;
                for sense in [1.0, -1.0] {
                    let mut cost = vec![0.0; n];
                    cost[j] = sense;
                    let lp = BoxLp {
                        a: &a,
                        b: &b,
                        cost: &cost,
                        lower: &lower[..n],
                        upper: &upper[..n],
                    };
                    let want = optimum(reference.solve(1, &lp, &mut x[..n]), "clarabel bound");
                    let slot = 1 + (ai * muscles + mi) * 2 + usize::from(sense < 0.0);
                    let got_cold = optimum(cold.solve(usize::MAX, &lp, &mut x[..n]), "cold");
                    let got_warm =
                        optimum(warm.resolve_b(slot, &[], None, &lp, &mut x[..n]), "warm");
                    assert!(lp.violation(&x[..n]) <= 1e-9 * (1.0 + c_ref), "residual");
                    let got_sib = optimum(
                        sib.resolve_b(slot, &[], Some(sibling.unwrap_or(0)), &lp, &mut x[..n]),
                        "sibling",
                    );
                    assert!(lp.violation(&x[..n]) <= 1e-9 * (1.0 + c_ref), "residual");
                    sibling = Some(slot);
                    for (route, got) in
                        [("cold", got_cold), ("warm", got_warm), ("sibling", got_sib)]
                    {
                        assert!(
                            (got - want).abs() <= AGREE,
                            "{n} muscles, direction {k}, alpha {alpha}, muscle {j}, sense \
                             {sense}: {route} {got} vs clarabel {want}"
                        );
                    }
                    cold_lps += 1;
                }
            }
        }
    }
    let st = cold.stats();
    assert_eq!(st.failures, 0, "no cold solve failed");
    assert_eq!(warm.stats().failures, 0, "no warm solve failed");
    assert_eq!(sib.stats().failures, 0, "no sibling-started solve failed");
    st.pivots as f64 / cold_lps as f64
}

/// 100 muscles: every LP agrees with clarabel to 1e-7, cold and warm.
#[test]
fn hundred_muscles_agree_with_clarabel() {
    let piv = agree_with_clarabel(1001, 7, 100, 4, 6);
    assert!(piv <= 8.0 * 7.0, "{piv} pivots per cold LP");
}

/// 1,000 muscles: the same, and a cold LP needs a few pivots per row, not a few
/// per column (the long step flips the rest): at most 8 m.
#[test]
fn thousand_muscles_agree_with_clarabel() {
    let piv = agree_with_clarabel(2002, 7, 1000, 3, 4);
    assert!(piv <= 8.0 * 7.0, "{piv} pivots per cold LP");
}

/// 3 dofs and 1,500 muscles (wide and short).
#[test]
fn three_dofs_agree_with_clarabel() {
    let piv = agree_with_clarabel(3003, 3, 1500, 3, 4);
    assert!(piv <= 8.0 * 3.0, "{piv} pivots per cold LP");
}
