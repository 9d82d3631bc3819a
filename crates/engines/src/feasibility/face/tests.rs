use super::*;
use crate::feasibility::vectormap::{MaxForce, Workspace, bound_at, max_force};
use crate::lp::clarabel::Clarabel;
use crate::lp::simplex::Simplex;
use nalgebra::DMatrix;

/// A random limb-like problem: m dofs, n muscles, entries in [-1, 1], a few
/// activation floors and ceilings; xorshift so the test needs no crate.
fn random_problem(seed: &mut u64, m: usize, n: usize) -> (ForceProblem, DVector<f64>) {
    let mut next = || uniform(seed);
    let a = DMatrix::from_fn(m, n, |_, _| next());
    let tau = DVector::from_fn(m, |_, _| next());
    let (mut lower, mut upper) = (vec![0.0; n], vec![1.0; n]);
    for k in 0..n {
        match next() {
            x if x > 0.8 => lower[k] = 0.2,
            x if x < -0.8 => upper[k] = 0.5,
            _ => {}
        }
    }
    let p = ForceProblem {
        a,
        jv_t: DMatrix::zeros(m, 3),
        lower,
        upper,
        muscles: (0..n).map(|k| format!("m{k}")).collect(),
    };
    (p, tau)
}

/// Every bound `bounds_at` gives at s equals the bound LP's at the same force:
/// clarabel (interior point, ~1e-8 residuals) within 1e-7 and a cold two-phase
/// simplex within 1e-9. Returns how many bounds it gave and how many it left.
fn check_against_lps(
    p: &ForceProblem,
    tau: &DVector<f64>,
    face: &mut OptimalFace,
    s: f64,
) -> (usize, usize) {
    let mut ws = Workspace::new(p);
    let (mut given, mut left) = (0, 0);
    if !face.bounds_at(p, s) {
        assert!(face.lower.iter().chain(&face.upper).all(|v| v.is_nan()));
        return (0, 2 * p.n_muscles());
    }
    for j in 0..p.n_muscles() {
        for upper in [false, true] {
            let got = if upper { face.upper[j] } else { face.lower[j] };
            if got.is_nan() {
                left += 1;
                continue;
            }
            given += 1;
            let lp = |solver: &mut dyn crate::lp::LpSolver, ws: &mut Workspace| {
                bound_at(p, tau, s, j, upper, usize::MAX, solver, ws)
            };
            // Clarabel may stop short (AlmostSolved) on a thin slab; the cold
            // simplex must always agree.
            let clarabel = lp(&mut Clarabel::new(), &mut ws).ok().flatten();
            let cold = lp(&mut Simplex::new(), &mut ws).unwrap().unwrap();
            assert!(
                clarabel.is_none_or(|c| (got - c).abs() <= 1e-7) && (got - cold).abs() <= 1e-9,
                "s = {s}, muscle {j} upper {upper}: closed form {got}, clarabel \
                 {clarabel:?}, simplex {cold}"
            );
        }
    }
    (given, left)
}

/// The next xorshift number, uniform in [-1, 1).
fn uniform(seed: &mut u64) -> f64 {
    *seed ^= *seed << 13;
    *seed ^= *seed >> 7;
    *seed ^= *seed << 17;
    (*seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

/// The max-force vertex of a problem, if it is simple.
fn vertex(p: &ForceProblem, tau: &DVector<f64>) -> Option<(OptimalFace, f64)> {
    let mut ws = Workspace::new(p);
    let Ok(MaxForce::Ok { force, activation }) = max_force(p, tau, &mut Simplex::new(), &mut ws)
    else {
        return None;
    };
    let mut face = OptimalFace::new(p);
    face.set_vertex(p, tau, &activation, force)
        .then_some((face, force))
}

const FRACTIONS: [f64; 4] = [1.0 - 1e-9, 1.0 - 1e-5, 0.99, 0.8];

/// `advance` re-solves the max-force LP on the vertex held, along a path of taus
/// moved from the first by growing steps, each from the last: wherever it gives
/// a force, that force is a cold simplex's within 1e-9 and clarabel's within 1e-7
/// (relative), its activation produces it within the limits, and the face it
/// leaves gives the bound LPs' values (`check_against_lps`); the next step
/// advances from that face. Where it declines it holds no vertex, and the path
/// goes on from the simplex's optimum (`set_vertex`). Along -tau the basis gives
/// c < 0 and it declines.
#[test]
fn advanced_vertices_are_the_max_force_optima() {
    let mut seed = 0x5851_f42d_4c95_7f2du64;
    let (mut advanced, mut chained, mut declined, mut resumed) = (0, 0, 0, 0);
    for trial in 0..60 {
        let (m, n) = (2 + trial % 4, 8 + trial % 9);
        let (p, tau) = random_problem(&mut seed, m, n);
        let Some((mut face, _)) = vertex(&p, &tau) else {
            continue;
        };
        let mut back = face.clone();
        assert_eq!(back.advance(&p, &-&tau), None, "trial {trial}: along -tau");
        assert_eq!(back.advance(&p, &tau), None, "trial {trial}: a vertex held");
        let (mut current, mut from_advance) = (tau.clone(), false);
        for step in [1e-6, 1e-4, 1e-3, 1e-2, 3e-2, 0.1, 0.3] {
            let moved = DVector::from_fn(m, |i, _| current[i] + step * uniform(&mut seed));
            let mut ws = Workspace::new(&p);
            let mut lp =
                |solver: &mut dyn crate::lp::LpSolver| match max_force(&p, &moved, solver, &mut ws)
                {
                    Ok(MaxForce::Ok { force, activation }) => (force, activation),
                    other => panic!("trial {trial}: max force {other:?}"),
                };
            let ((cold, at_cold), (clarabel, _)) =
                (lp(&mut Simplex::new()), lp(&mut Clarabel::new()));
            current = moved.clone();
            let Some(force) = face.advance(&p, &moved) else {
                declined += 1;
                assert_eq!(face.advance(&p, &moved), None, "trial {trial}: held");
                from_advance = false;
                if face.set_vertex(&p, &moved, &at_cold, cold) {
                    resumed += 1;
                    continue;
                }
                break;
            };
            advanced += 1;
            chained += usize::from(from_advance);
            from_advance = true;
            assert!(
                (force - cold).abs() <= 1e-9 * cold && (force - clarabel).abs() <= 1e-7 * cold,
                "trial {trial}, step {step}: advanced {force}, simplex {cold}, clarabel \
                 {clarabel}"
            );
            let a = face.activation();
            let residual = &p.a * DVector::from_column_slice(a) - &moved * force;
            assert!(
                residual.amax() <= 1e-9 * (1.0 + force),
                "trial {trial}: {residual}"
            );
            for (k, &x) in a.iter().enumerate() {
                assert!(
                    p.lower[k] <= x && x <= p.upper[k],
                    "trial {trial}: a_{k} = {x}"
                );
            }
            for fraction in FRACTIONS {
                check_against_lps(&p, &moved, &mut face, fraction * force);
            }
        }
    }
    println!(
        "advance: {advanced} vertices re-solved ({chained} from an advanced face), \
         {declined} declined ({resumed} resumed from the simplex's optimum)"
    );
    assert!(
        advanced >= 100 && chained >= 50 && declined >= 10 && resumed >= 5,
        "{advanced} re-solved ({chained} chained), {declined} declined ({resumed} resumed)"
    );
}

/// Random problems, whose optima are unique: wherever the closed form applies
/// its bounds are the LPs'. Just below c it must give every bound of every
/// simple vertex, and further down decline somewhere.
#[test]
fn closed_form_bounds_equal_the_bound_lps() {
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let (mut vertices, mut whole, mut declined) = (0, [0usize; 4], [0usize; 4]);
    for trial in 0..60 {
        let (m, n) = (2 + trial % 4, 8 + trial % 9);
        let (p, tau) = random_problem(&mut seed, m, n);
        let Some((mut face, force)) = vertex(&p, &tau) else {
            continue;
        };
        vertices += 1;
        for (f, &fraction) in FRACTIONS.iter().enumerate() {
            let (given, left) = check_against_lps(&p, &tau, &mut face, fraction * force);
            whole[f] += usize::from(left == 0);
            declined[f] += usize::from(given == 0);
        }
    }
    println!(
        "{vertices} simple optima of 60; at {FRACTIONS:?} c: every bound given \
         {whole:?}, none {declined:?}"
    );
    assert!(
        vertices >= 45,
        "only {vertices} of 60 optima were simple vertices"
    );
    assert!(whole[0] == vertices, "whole {whole:?} of {vertices}");
    assert!(declined[3] > 0, "never declined: {declined:?}");
}

/// Joint m - 1 alone limits the force when the muscles that do not cross it
/// (`free` of them, strong) can balance any torque at the other joints: the
/// optimum is then a whole face, along which those muscles move freely (flat
/// edges). The far bounds of the muscles crossing that joint are still in closed
/// form, and so is a free muscle's range when the face reaches both its limits;
/// every bound given equals the LPs', and the rest are left to them.
#[test]
fn along_flat_edges_the_limits_the_face_reaches_are_given() {
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let (mut faces, mut given, mut left, mut far) = (0, 0, 0, 0);
    let (mut free_given, mut free_left) = (0, 0);
    for trial in 0..40 {
        let (m, n, free) = (3 + trial % 3, 12 + trial % 5, 6);
        let (mut p, mut tau) = random_problem(&mut seed, m, n);
        for k in 0..free {
            p.a[(m - 1, k)] = 0.0;
            for i in 0..m - 1 {
                p.a[(i, k)] *= 20.0;
            }
        }
        tau[m - 1] = tau[m - 1].abs().max(0.2);
        let Some((mut face, force)) = vertex(&p, &tau) else {
            continue;
        };
        if face.flats == 0 {
            continue;
        }
        faces += 1;
        for fraction in FRACTIONS {
            let (g, l) = check_against_lps(&p, &tau, &mut face, fraction * force);
            given += g;
            left += l;
        }
        face.bounds_at(&p, FRACTIONS[0] * force);
        for k in 0..free {
            for v in [face.lower[k], face.upper[k]] {
                assert!(
                    v.is_nan() || v == p.lower[k] || v == p.upper[k],
                    "trial {trial}: free muscle {k}'s bound {v} is not at a limit"
                );
            }
            let both = !face.lower[k].is_nan() && !face.upper[k].is_nan();
            free_given += usize::from(both);
            free_left += usize::from(!both);
        }
        far += (free..n)
            .filter(|&k| {
                let inside = |v: f64| p.lower[k] < v && v < p.upper[k];
                inside(face.lower[k]) || inside(face.upper[k])
            })
            .count();
    }
    println!(
        "{faces} optima with flat edges: {given} bounds given ({far} just off a limit \
         at 1 - 1e-9), {left} left; free muscles with their whole range given at \
         1 - 1e-9: {free_given}, not: {free_left}"
    );
    assert!(faces >= 12, "only {faces} of 40 optima had flat edges");
    assert!(
        given > 0 && left > 0 && far > 0 && free_given > 0 && free_left > 0,
        "given {given} ({far}), left {left}, free {free_given} / {free_left}"
    );
}

/// A muscle that produces no torque can take any activation at maximal force:
/// the optimum is not unique (a flat edge the basics need not follow), and
/// that muscle's whole range [0, 1] is given, as are the others, equal to the
/// LPs'.
#[test]
fn a_muscle_free_on_the_optimal_face_gets_its_whole_range() {
    let mut seed = 7u64;
    let (mut p, tau) = random_problem(&mut seed, 3, 8);
    p.a.column_mut(5).fill(0.0);
    p.lower[5] = 0.0;
    p.upper[5] = 1.0;
    let (mut face, force) = vertex(&p, &tau).expect("a simple vertex");
    let (given, _) = check_against_lps(&p, &tau, &mut face, force * (1.0 - 1e-9));
    assert!(given > 0);
    assert_eq!((face.lower[5], face.upper[5]), (0.0, 1.0));
}
