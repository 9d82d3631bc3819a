//! Unit tests of the simplex internals.

use super::*;
use nalgebra::DMatrix;

fn solve(s: &mut Simplex, lp: &BoxLp<'_>) -> (LpStatus, Vec<f64>) {
    let mut x = vec![0.0; lp.cost.len()];
    let st = s.solve(0, lp, &mut x).unwrap();
    (st, x)
}

fn objective(st: LpStatus) -> f64 {
    match st {
        LpStatus::Optimal { objective } => objective,
        other => panic!("{other:?}"),
    }
}

/// min -x0 - x1 s.t. x0 + 2 x1 = b, 0 <= x <= 1: objective -1.5, -1, -2 (b = 2, 1, 3),
/// infeasible at b = 4; warm starts across b.
#[test]
fn small_lp_warm_over_b() {
    let a = DMatrix::from_row_slice(1, 2, &[1.0, 2.0]);
    let mut s = Simplex::new();
    for (b, want) in [(2.0, -1.5), (1.0, -1.0), (3.0, -2.0), (0.0, 0.0)] {
        let lp = BoxLp {
            a: &a,
            b: &[b],
            cost: &[-1.0, -1.0],
            lower: &[0.0; 2],
            upper: &[1.0; 2],
        };
        let (st, x) = solve(&mut s, &lp);
        assert!((objective(st) - want).abs() < 1e-12, "b={b}: {st:?}");
        assert!(lp.violation(&x) < 1e-12);
    }
    let lp = BoxLp {
        a: &a,
        b: &[4.0],
        cost: &[-1.0, -1.0],
        lower: &[0.0; 2],
        upper: &[1.0; 2],
    };
    assert_eq!(solve(&mut s, &lp).0, LpStatus::Infeasible);
}

/// `resolve_b` tries its seeds' bases in order and adopts the first that fits
/// without a pivot; a slot with no basis starts the dual simplex from the first
/// usable seed's. min -x0 - x1 s.t. x0 + 2 x1 = b, 0 <= x <= 1: for b <= 1 the
/// optimal basis is {x0} (x1 = 0), for 1 < b <= 3 it is {x1} (x0 = 1).
#[test]
fn resolve_b_adopts_the_first_seed_that_fits() {
    fn lp<'a>(a: &'a DMatrix<f64>, b: &'a [f64; 1]) -> BoxLp<'a> {
        BoxLp {
            a,
            b,
            cost: &[-1.0, -1.0],
            lower: &[0.0; 2],
            upper: &[1.0; 2],
        }
    }
    let a = DMatrix::from_row_slice(1, 2, &[1.0, 2.0]);
    let mut s = Simplex::new();
    let mut x = [0.0; 2];
    // Slot 1 ends on {x0}, slot 2 on {x1}.
    s.solve(1, &lp(&a, &[0.5]), &mut x).unwrap();
    s.solve(2, &lp(&a, &[2.0]), &mut x).unwrap();
    for (slot, seeds, b, want) in [(3, [1, 2], 2.5, 0.75), (4, [2, 1], 0.7, 0.0)] {
        let before = s.stats();
        let st = s
            .resolve_b(slot, &seeds, None, &lp(&a, &[b]), &mut x)
            .unwrap();
        let after = s.stats();
        assert!(matches!(st, LpStatus::Optimal { .. }), "{st:?}");
        assert!((x[1] - want).abs() < 1e-12, "b = {b}: {x:?}");
        assert_eq!(
            after.seeded,
            before.seeded + 1,
            "b = {b}: adopted the fitting seed"
        );
        assert_eq!(after.pivots, before.pivots, "b = {b}: no pivot");
        // The slot now holds that basis: a nearby b needs no pivot and no seed.
        let st = s
            .resolve_b(slot, &[], None, &lp(&a, &[b + 0.1]), &mut x)
            .unwrap();
        assert!(matches!(st, LpStatus::Optimal { .. }), "{st:?}");
        assert_eq!(s.stats().pivots, before.pivots);
        assert_eq!(s.stats().no_pivot, before.no_pivot + 2);
    }
    // The seed does not fit: an empty slot starts the dual simplex from its basis.
    let before = s.stats();
    s.resolve_b(5, &[1], None, &lp(&a, &[1.8]), &mut x).unwrap();
    let after = s.stats();
    assert!(
        (x[0] - 1.0).abs() < 1e-12 && (x[1] - 0.4).abs() < 1e-12,
        "{x:?}"
    );
    assert_eq!(after.warm_dual, before.warm_dual + 1);
    assert_eq!(after.cold_starts, before.cold_starts);
    assert!(after.pivots > before.pivots);
}

/// When no basis fits, the dual simplex starts from the one (the slot's own or a
/// seed's) that leaves the fewest basic variables out of bounds. With rows
/// x0 + x2 = b0 and x1 + x3 = b1 in [0, 1]^4 and x0, x1 preferred, b = (0.5, 0.5)
/// ends on {x0, x1} and b = (1.5, 0.5) on {x2, x1}; at b = (1.6, 1.6) the first
/// has both basics above 1 (two pivots from it), the second only x1 (one pivot).
#[test]
fn resolve_b_starts_the_dual_simplex_from_the_closest_basis() {
    let a = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0]);
    let lp = |b: &'static [f64; 2]| BoxLp {
        a: &a,
        b,
        cost: &[-2.0, -2.0, -1.0, -1.0],
        lower: &[0.0; 4],
        upper: &[1.0; 4],
    };
    let mut s = Simplex::new();
    let mut x = [0.0; 4];
    for slot in [1, 2] {
        s.solve(slot, &lp(&[0.5, 0.5]), &mut x).unwrap();
    }
    s.solve(3, &lp(&[1.5, 0.5]), &mut x).unwrap();
    for (slot, seeds, pivots) in [(1, &[][..], 2), (2, &[3][..], 1)] {
        let before = s.stats();
        let st = s
            .resolve_b(slot, seeds, None, &lp(&[1.6, 1.6]), &mut x)
            .unwrap();
        let after = s.stats();
        assert!(matches!(st, LpStatus::Optimal { .. }), "{st:?}");
        for (v, want) in x.iter().zip([1.0, 1.0, 0.6, 0.6]) {
            assert!((v - want).abs() < 1e-12, "seeds {seeds:?}: {x:?}");
        }
        assert_eq!(after.warm_dual, before.warm_dual + 1);
        assert_eq!(after.pivots - before.pivots, pivots, "seeds {seeds:?}");
    }
}

/// A slot with no basis and no usable seed starts from its sibling's basis (same
/// A, b and bounds, another cost): a warm solve, not a cold start, with the cold
/// solve's optimum. Without a sibling the same LP starts cold. The slot then holds
/// its own LP's cache: a re-solve at a nearby b is warm and right. 3 rows, 8
/// columns in [0, 1], b = A x0 for an interior x0; the sibling minimises x0, the
/// slot each other x_j in turn, down and up.
#[test]
fn resolve_b_starts_a_slot_without_a_basis_from_its_sibling() {
    let (m, n) = (3, 8);
    let a = DMatrix::from_fn(m, n, |i, j| {
        ((i * 5 + j * 3) % 7) as f64 - 2.6 + 0.1 * j as f64
    });
    let b: Vec<f64> = (0..m)
        .map(|i| (0..n).map(|j| a[(i, j)] * (0.3 + 0.05 * j as f64)).sum())
        .collect();
    let (lower, upper) = (vec![0.0; n], vec![1.0; n]);
    let lp = |cost: &'static [f64]| BoxLp {
        a: &a,
        b: &b,
        cost,
        lower: &lower,
        upper: &upper,
    };
    let costs: Vec<&'static [f64]> = (0..n)
        .flat_map(|j| {
            [1.0, -1.0].map(|sign| -> &'static [f64] {
                let mut c = vec![0.0; n];
                c[j] = sign;
                c.leak()
            })
        })
        .collect();
    let nearby: Vec<f64> = b.iter().map(|v| v * 1.01).collect();
    let moved = |cost: &'static [f64]| BoxLp {
        b: &nearby,
        ..lp(cost)
    };
    let mut s = Simplex::new();
    let mut x = vec![0.0; n];
    s.resolve_b(1, &[], None, &lp(costs[0]), &mut x).unwrap();
    for (k, &cost) in costs.iter().enumerate().skip(2) {
        for (slot, sibling, cold) in [(10 + k, Some(1), 0), (100 + k, None, 1)] {
            for (case, cold) in [(lp(cost), cold), (moved(cost), 0)] {
                let want = objective(Simplex::new().solve(0, &case, &mut x).unwrap());
                let before = s.stats();
                let st = s.resolve_b(slot, &[], sibling, &case, &mut x).unwrap();
                let after = s.stats();
                assert!(
                    (objective(st) - want).abs() < 1e-12,
                    "cost {k}: {st:?} against {want}"
                );
                assert!(case.violation(&x) < 1e-9);
                assert_eq!(
                    after.cold_starts - before.cold_starts,
                    cold,
                    "cost {k}, {sibling:?}"
                );
            }
        }
    }
}

/// The warm dual simplex updates N x_N, its absolute sums and b - N x_N by the two
/// columns a pivot exchanges (`Core::exchange_products`). Along a path of b that
/// makes many of those re-solves pivot, the slot's cached products equal a direct
/// computation from its non-basic values (1e-12 relative), and certification never
/// needed the recomputation it falls back to: refactorisations stay at the
/// REFACTOR_EVERY cadence (a wrong update fails the residual check, which refactors).
#[test]
fn warm_dual_keeps_products_exact() {
    let (m, n) = (3, 8);
    let a = DMatrix::from_fn(m, n, |i, j| {
        ((i * 7 + j * 3) % 5) as f64 - 1.7 + 0.1 * j as f64
    });
    let cost: Vec<f64> = (0..n).map(|j| if j == 2 { 1.0 } else { 0.0 }).collect();
    let (lower, upper) = (vec![0.0; n], vec![1.0; n]);
    let mut s = Simplex::new();
    let mut x = vec![0.0; n];
    let mut warm = 0;
    for step in 0..400 {
        let t = step as f64 * 0.2;
        // b = A x0 for an interior x0 that moves, so every LP is feasible.
        let x0: Vec<f64> = (0..n).map(|j| 0.5 + 0.4 * (t + j as f64).sin()).collect();
        let b: Vec<f64> = (0..m)
            .map(|i| (0..n).map(|j| a[(i, j)] * x0[j]).sum())
            .collect();
        let lp = BoxLp {
            a: &a,
            b: &b,
            cost: &cost,
            lower: &lower,
            upper: &upper,
        };
        let before = s.stats();
        let st = s.resolve_b(1, &[], None, &lp, &mut x).unwrap();
        assert!(matches!(st, LpStatus::Optimal { .. }), "{st:?}");
        assert!(lp.violation(&x) < 1e-9);
        let after = s.stats();
        warm +=
            usize::from(after.pivots > before.pivots && after.cold_starts == before.cold_starts);
        let slot = &s.slots[1];
        for i in 0..m {
            let (nx, nabs): (f64, f64) = (0..n)
                .map(|j| a[(i, j)] * slot.x_nb[j])
                .fold((0.0, 0.0), |(p, q), t| (p + t, q + t.abs()));
            let scale = 1.0 + nabs;
            assert!(
                (slot.nx[i] - nx).abs() <= 1e-12 * scale,
                "step {step} row {i}"
            );
            assert!(
                (slot.nabs[i] - nabs).abs() <= 1e-12 * scale,
                "step {step} row {i}"
            );
        }
    }
    let st = s.stats();
    assert!(warm >= 40, "only {warm} warm re-solves pivoted");
    assert!(
        st.refactors <= st.pivots / u64::from(REFACTOR_EVERY) + 2 + st.cold_starts,
        "{st:?}"
    );
}

/// A max-force-like LP whose last column changes at every solve: max c s.t.
/// A a - c tau = 0, 0 <= a <= 1, c >= 0, tau turning. The slot's B^-1 follows the
/// changed column by an eta update (`Core::adopt_columns`) instead of a
/// refactorisation: refactorisations stay at the REFACTOR_EVERY cadence (a wrong
/// update fails certification, which refactors), and every optimum equals a cold
/// solve's to 1e-12 (relative).
#[test]
fn changed_column_is_adopted_without_refactoring() {
    let (m, n) = (3, 7);
    let mut a = DMatrix::from_fn(m, n, |i, j| {
        ((i * 5 + j * 3) % 7) as f64 - 3.1 + 0.2 * i as f64
    });
    let mut cost = vec![0.0; n];
    cost[n - 1] = -1.0;
    let mut lower = vec![0.0; n];
    let mut upper = vec![1.0; n];
    (lower[n - 1], upper[n - 1]) = (0.0, f64::INFINITY);
    let (mut warm, mut x, mut xc) = (Simplex::new(), vec![0.0; n], vec![0.0; n]);
    let steps = 300;
    for step in 0..steps {
        let t = step as f64 * 0.02;
        let tau = [t.cos(), t.sin(), 0.3 * (2.0 * t).cos()];
        for i in 0..m {
            a[(i, n - 1)] = -tau[i];
        }
        let lp = BoxLp {
            a: &a,
            b: &[0.0; 3],
            cost: &cost,
            lower: &lower,
            upper: &upper,
        };
        let got = warm.solve(0, &lp, &mut x).unwrap();
        let want = Simplex::new().solve(0, &lp, &mut xc).unwrap();
        let (LpStatus::Optimal { objective: g }, LpStatus::Optimal { objective: w }) = (got, want)
        else {
            panic!("step {step}: {got:?} vs {want:?}");
        };
        assert!(
            (g - w).abs() <= 1e-12 * (1.0 + w.abs()),
            "step {step}: {g} vs {w}"
        );
    }
    let st = warm.stats();
    assert!(
        st.refactors
            <= steps / u64::from(REFACTOR_EVERY) + 2 + st.pivots / u64::from(REFACTOR_EVERY),
        "{st:?}"
    );
}

/// min -x1 s.t. x0 - x1 = 0, x0 >= 0 free above: unbounded.
#[test]
fn unbounded_ray() {
    let a = DMatrix::from_row_slice(1, 2, &[1.0, -1.0]);
    let lp = BoxLp {
        a: &a,
        b: &[0.0],
        cost: &[0.0, -1.0],
        lower: &[0.0; 2],
        upper: &[f64::INFINITY; 2],
    };
    assert_eq!(solve(&mut Simplex::new(), &lp).0, LpStatus::Unbounded);
}

/// Fixed variables, floors and free variables:
/// min x0 + x1 + x2 s.t. x0 + x1 - x2 = 1, x0 = 0.25 fixed, x1 in [0.5, 2], x2 free
/// (costed, so bounded by x2 = x0 + x1 - 1 >= -0.25): optimum x = (0.25, 0.5, -0.25).
#[test]
fn fixed_floor_and_free() {
    let a = DMatrix::from_row_slice(1, 3, &[1.0, 1.0, -1.0]);
    let lp = BoxLp {
        a: &a,
        b: &[1.0],
        cost: &[1.0, 1.0, 1.0],
        lower: &[0.25, 0.5, f64::NEG_INFINITY],
        upper: &[0.25, 2.0, f64::INFINITY],
    };
    let (st, x) = solve(&mut Simplex::new(), &lp);
    assert!((objective(st) - 0.5).abs() < 1e-12, "{st:?} {x:?}");
    assert!((x[2] + 0.25).abs() < 1e-12);
}

#[test]
fn bad_input_is_an_error_or_infeasible() {
    let a = DMatrix::from_row_slice(1, 2, &[1.0, f64::NAN]);
    let lp = BoxLp {
        a: &a,
        b: &[1.0],
        cost: &[1.0, 1.0],
        lower: &[0.0; 2],
        upper: &[1.0; 2],
    };
    let mut x = [0.0; 2];
    assert!(Simplex::new().solve(0, &lp, &mut x).is_err());
    let a = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
    let lp = BoxLp {
        a: &a,
        b: &[1.0],
        cost: &[1.0, 1.0],
        lower: &[0.0, 2.0],
        upper: &[1.0, 1.0],
    };
    assert_eq!(
        Simplex::new().solve(0, &lp, &mut x),
        Ok(LpStatus::Infeasible)
    );
    assert!(Simplex::new().solve(0, &lp, &mut [0.0; 3]).is_err());
    // A warm slot re-solved at a b that is not finite: an error, on every path.
    let lp = |b: &'static [f64]| BoxLp {
        a: &a,
        b,
        cost: &[1.0, 2.0],
        lower: &[0.0; 2],
        upper: &[1.0; 2],
    };
    let mut s = Simplex::new();
    assert!(matches!(
        s.solve(1, &lp(&[1.5]), &mut x),
        Ok(LpStatus::Optimal { .. })
    ));
    for bad in [&[f64::NAN][..], &[f64::INFINITY][..]] {
        assert!(
            s.resolve_b(1, &[], None, &lp(bad), &mut x).is_err(),
            "{bad:?}"
        );
        assert!(s.solve(1, &lp(bad), &mut x).is_err(), "{bad:?}");
    }
}

/// The no-pivot path's check (`fast_path::packed_numeric`) on a 2-row basis B = I:
/// x_B = b - nx is returned while |B x_B + nx - b| stays within CHECK_TOL (1 + |b| +
/// sum |A x|), and refused when a residual lane passes it or is NaN (a NaN in one
/// lane must not be hidden by a max over the others); out of bounds, it counts the
/// basic variables outside them.
#[test]
fn fast_path_check_refuses_large_and_nan_residuals() {
    use super::fast_path::packed_numeric;
    use super::slots::Packed;
    let mut p = Packed::default();
    for k in 0..2 {
        p.binv_cols[k][k] = 1.0;
        p.b_cols[k][k] = 1.0;
        p.lo[k] = 0.0;
        p.up[k] = 1.0;
    }
    let b = [0.5, 0.25];
    assert_eq!(
        packed_numeric(2, &p, &b),
        Ok([0.5, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    );
    // A b that is not finite is refused as such, not counted as out of bounds.
    for bad in [f64::NAN, f64::INFINITY] {
        assert_eq!(packed_numeric(2, &p, &[0.5, bad]), Err(u32::MAX));
    }
    // B as stored differs from the B^-1 used: residual 0.5 x 1e-3 in row 0.
    let mut off = p.clone();
    off.b_cols[0][0] = 1.0 + 1e-3;
    assert_eq!(packed_numeric(2, &off, &b), Err(u32::MAX));
    // Within the tolerance (1e-9 (1 + 0.5 + 0.5) = 2e-9 here) it passes.
    let mut near = p.clone();
    near.b_cols[0][0] = 1.0 + 1e-12;
    assert!(packed_numeric(2, &near, &b).is_ok());
    let mut nan = p.clone();
    nan.b_cols[1][1] = f64::NAN;
    assert_eq!(packed_numeric(2, &nan, &b), Err(u32::MAX));
    // Out of bounds: the count of basic variables outside them.
    assert_eq!(packed_numeric(2, &p, &[1.5, 0.5]), Err(1));
    assert_eq!(packed_numeric(2, &p, &[1.5, -0.5]), Err(2));
}

/// `at_bounds` reports exactly the entries of the written x at a bound, whichever
/// route the solve took (no pivot on the slot's basis or a seed's, warm dual,
/// full solve), and nothing after an LP without an optimum. Bound LPs of a small
/// sweep: min or max of x_j over A x = b(t), 0 <= x <= 1 (x3 fixed at 0.5), for t
/// falling from 1 past the feasible range.
#[test]
fn at_bounds_match_the_written_x_on_every_route() {
    let a = DMatrix::from_row_slice(
        2,
        6,
        &[1.0, 0.5, -0.3, 0.2, 0.8, 0.0, 0.1, 1.0, 0.4, -0.2, 0.3, 0.9],
    );
    let (lower, upper) = (
        [0.0, 0.0, 0.0, 0.5, 0.0, 0.0],
        [1.0, 1.0, 1.0, 0.5, 1.0, 1.0],
    );
    let mut s = Simplex::new();
    let mut x = [0.0; 6];
    let (mut checked, mut infeasible) = (0, 0);
    for step in 0..=24 {
        let t = 1.0 - step as f64 / 16.0;
        let b = [1.2 * t + 0.1, 1.1 * t + 0.05];
        for j in 0..6 {
            for (u, sign) in [1.0, -1.0].into_iter().enumerate() {
                let mut cost = [0.0; 6];
                cost[j] = sign;
                let lp = BoxLp {
                    a: &a,
                    b: &b,
                    cost: &cost,
                    lower: &lower,
                    upper: &upper,
                };
                // Two slots per LP, taken in turn, each the other's seed.
                let slot = 2 * j + u + 12 * (step % 2);
                let seeds = [2 * j + u + 12 * (1 - step % 2)];
                let seeds = if step % 3 == 0 { &[][..] } else { &seeds[..] };
                match LpSolver::resolve_b(&mut s, slot, seeds, None, &lp, &mut x) {
                    Ok(LpStatus::Optimal { .. }) => {
                        let want = AtBounds::of(&x, &lower, &upper);
                        assert_eq!(s.at_bounds(), want, "t {t}, slot {slot}: x {x:?}");
                        checked += 1;
                    }
                    _ => {
                        assert_eq!(s.at_bounds(), None);
                        infeasible += 1;
                    }
                }
            }
        }
    }
    // A basic variable exactly at its bound on the no-pivot path: min x0 over
    // x0 + x1 = b in [0, 1]^2 ends with x1 = 1 and x0 = b - 1 basic, 0 at b = 1.
    let a1 = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
    let mut x1 = [0.0; 2];
    for b in [1.5, 1.0] {
        let lp = BoxLp {
            a: &a1,
            b: &[b],
            cost: &[1.0, 0.0],
            lower: &[0.0; 2],
            upper: &[1.0; 2],
        };
        LpSolver::resolve_b(&mut s, 30, &[], None, &lp, &mut x1).unwrap();
    }
    assert_eq!(x1, [0.0, 1.0]);
    assert_eq!(s.at_bounds(), Some(AtBounds { lower: 1, upper: 2 }));
    let st = s.stats();
    assert!(checked > 150 && infeasible > 0, "{checked} {infeasible}");
    assert!(
        st.no_pivot > 0 && st.seeded > 0 && st.warm_dual > 0 && st.cold_starts > 0,
        "{st:?}"
    );
}

/// The kernels run through `avx2::run` (AVX2 on this CPU if it has it) give the
/// same bits as their bodies compiled for baseline x86-64, on data whose sums
/// round (a mix of magnitudes and signs).
#[test]
fn avx2_kernels_match_the_baseline_bits() {
    use super::fast_path::{Numeric, packed_numeric};
    use super::slots::Packed;
    use super::work::Work;
    use crate::lp::avx2;
    use crate::lp::dense::with_const_m;
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let (m, n) = (7, 37);
    for _ in 0..200 {
        let at: Vec<f64> = (0..m * n)
            .map(|k| next() * 10f64.powi(k as i32 % 5 - 2))
            .collect();
        let v: Vec<f64> = (0..m).map(|_| next()).collect();
        let (mut wide, mut base) = (vec![0.0; n], vec![0.0; n]);
        Core::row_combination(&at, n, &v, &mut wide);
        Core::row_combination_lanes(&at, n, &v, &mut base);
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&wide), bits(&base));

        let nt = n + m;
        let w = Work {
            alpha_row: (0..nt).map(|_| next()).collect(),
            d: (0..nt).map(|_| next().abs() * 1e-3).collect(),
            toward: (0..nt).map(|k| [1.0, -1.0, 0.0][k % 3]).collect(),
            free: (0..nt)
                .map(|k| if k % 11 == 0 { 1.0 } else { 0.0 })
                .collect(),
            ..Work::default()
        };
        for (below, bland) in [(true, false), (false, false), (true, true)] {
            let wide = w.dual_ratio(nt, below, 1e-9, bland);
            assert_eq!(wide, w.dual_ratio_lanes(nt, below, 1e-9, bland));
        }

        let mut p = Packed::default();
        for k in 0..m {
            for i in 0..m {
                p.binv_cols[k][i] = next();
                p.b_cols[k][i] = next();
            }
            (p.nx[k], p.nabs[k]) = (next(), next().abs());
            (p.lo[k], p.up[k]) = (-2.0, 2.0);
        }
        let b: Vec<f64> = (0..m).map(|_| next()).collect();
        let wide = avx2::run(Numeric(m, &p, &b));
        let base = with_const_m!(m, packed_numeric(&p, &b));
        assert_eq!(
            wide.map(|x| x.map(f64::to_bits)),
            base.map(|x| x.map(f64::to_bits))
        );
    }
}
