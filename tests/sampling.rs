//! The activation sampler against independent computations: exact-reference
//! rejection sampling on a small 3-D set, the LP bounds and the torque equality on
//! the cats, chain diagnostics, reproducibility across thread counts, and the
//! `activation_samples` job over real HTTP on both backends.

use crate::common;

// The same helpers as tests/opensim.rs's (a second copy of its setup lock: the
// environment it guards is made once, before the tests in CI, and
// python/test-venv.sh returns at once when it is ready).
#[allow(clippy::duplicate_mod)]
#[path = "common/python.rs"]
mod python;

use common::*;
use musclefeas::control::Control;
use musclefeas::feasibility::{ActivationLimits, ForceProblem};
use musclefeas::jobs::kinds::activation_samples::DEFAULT_WALK;
use musclefeas::sampling::report::max_residual;
use musclefeas::sampling::{SamplerSpec, Status, Walk, sample_task};
use nalgebra::{DMatrix, Vector3};
use serde_json::{Value, json};

/// A 2-dof, 5-muscle limb: A = R F (N m per unit activation), tau = (f_x, f_y).
/// Its feasible activation sets are 3-D.
fn small_problem() -> ForceProblem {
    ForceProblem {
        a: DMatrix::from_row_slice(
            2,
            5,
            &[1.0, -1.0, 0.5, -0.5, 0.8, 0.5, 0.6, -1.0, -0.7, 0.3],
        ),
        jv_t: DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
        lower: vec![0.0; 5],
        upper: vec![1.0; 5],
        muscles: (1..=5).map(|j| format!("m{j}")).collect(),
    }
}

/// The same limb as a model document (F = 100 N, R = A / F).
fn small_model_json() -> Vec<u8> {
    let p = small_problem();
    let r: Vec<Vec<f64>> = (0..2)
        .map(|i| (0..5).map(|j| p.a[(i, j)] / 100.0).collect())
        .collect();
    let mut jac = vec![vec![0.0; 2]; 6];
    jac[0][0] = 1.0;
    jac[1][1] = 1.0;
    serde_json::to_vec(&json!({
        "name": "small-5-muscle-test",
        "dofs": ["q1", "q2"],
        "muscles": (1..=5).map(|j| json!({"name": format!("m{j}"), "max_isometric_force": 100.0})).collect::<Vec<_>>(),
        "moment_arms": r,
        "endpoint_jacobian": jac,
    }))
    .unwrap()
}

fn spec(samples: usize, thinning: u64) -> SamplerSpec {
    SamplerSpec {
        samples,
        chains: 4,
        thinning,
        burn_in: 5_000,
        seed: 1,
        walk: DEFAULT_WALK,
    }
}

/// Uniform samples of {A a = b, 0 <= a <= 1} by rejection, parametrised by
/// (a3, a4, a5) in [0, 1]^3 with (a1, a2) solved from the two equations: a linear
/// chart with a constant Jacobian, so uniform in the chart is uniform on the set.
/// Shares nothing with the sampler (no null space, no walk, its own generator).
fn rejection_reference(p: &ForceProblem, b: &[f64], count: usize) -> Vec<[f64; 5]> {
    let a12 = p.a.columns(0, 2).clone_owned();
    let inv = a12.try_inverse().expect("A_12 invertible");
    let mut state: u64 = 0x1234_5678;
    let mut next = || {
        // xorshift64*: a generator unrelated to the sampler's SplitMix64.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut out = Vec::with_capacity(count);
    while out.len() < count {
        let t = [next(), next(), next()];
        let rest = nalgebra::Vector2::new(
            b[0] - p.a[(0, 2)] * t[0] - p.a[(0, 3)] * t[1] - p.a[(0, 4)] * t[2],
            b[1] - p.a[(1, 2)] * t[0] - p.a[(1, 3)] * t[1] - p.a[(1, 4)] * t[2],
        );
        let a12 = &inv * rest;
        if (0.0..=1.0).contains(&a12[0]) && (0.0..=1.0).contains(&a12[1]) {
            out.push([a12[0], a12[1], t[0], t[1], t[2]]);
        }
    }
    out
}

/// Two-sample Kolmogorov-Smirnov statistic sup |F1 - F2|.
fn ks(mut x: Vec<f64>, mut y: Vec<f64>) -> f64 {
    x.sort_by(f64::total_cmp);
    y.sort_by(f64::total_cmp);
    let (mut i, mut j, mut d) = (0, 0, 0.0f64);
    while i < x.len() && j < y.len() {
        let v = x[i].min(y[j]);
        while i < x.len() && x[i] <= v {
            i += 1;
        }
        while j < y.len() && y[j] <= v {
            j += 1;
        }
        d = d.max((i as f64 / x.len() as f64 - j as f64 / y.len() as f64).abs());
    }
    d
}

/// ln Gamma(x), Lanczos (g = 7, 9 terms; relative error ~1e-15 for x > 0).
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    let x = x - 1.0;
    let t = x + 7.5;
    let a = C[0] + (1..9).map(|i| C[i] / (x + i as f64)).sum::<f64>();
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularised lower incomplete gamma function P(a, x): its series below
/// x = a + 1, Lentz's continued fraction for 1 - P above (Numerical Recipes 6.2).
fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let lead = (a * x.ln() - x - ln_gamma(a)).exp();
    if x < a + 1.0 {
        let (mut ap, mut term) = (a, 1.0 / a);
        let mut sum = term;
        while term > sum * 1e-17 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
        }
        return sum * lead;
    }
    let tiny = 1e-300;
    let (mut b, mut c) = (x + 1.0 - a, 1.0 / tiny);
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..10_000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        d = if d.abs() < tiny { tiny } else { d };
        c = b + an / c;
        c = if c.abs() < tiny { tiny } else { c };
        d = 1.0 / d;
        h *= d * c;
        if (d * c - 1.0).abs() < 1e-16 {
            break;
        }
    }
    1.0 - lead * h
}

/// Chi-square CDF with `df` degrees of freedom.
fn chi2_cdf(x: f64, df: f64) -> f64 {
    gamma_p(df / 2.0, x / 2.0)
}

/// Noncentral chi-square CDF: the Poisson(lambda / 2) mixture of central ones
/// with df + 2i degrees of freedom.
fn ncx2_cdf(x: f64, df: f64, lambda: f64) -> f64 {
    let h = lambda / 2.0;
    let last = (h + 20.0 * h.sqrt() + 50.0) as usize;
    (0..=last)
        .map(|i| {
            let w = if h > 0.0 {
                (-h + i as f64 * h.ln() - ln_gamma(i as f64 + 1.0)).exp()
            } else {
                f64::from(i == 0)
            };
            w * chi2_cdf(x, df + 2.0 * i as f64)
        })
        .sum()
}

/// The x with `cdf(x) = p` (cdf increasing), by bisection on [0, hi].
fn invert(cdf: impl Fn(f64) -> f64, p: f64, mut hi: f64) -> f64 {
    let mut lo = 0.0;
    while cdf(hi) < p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < p { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// A chi-square test of a sampler's histogram against a reference sample.
#[derive(Debug)]
struct ChiSquare {
    statistic: f64,
    df: usize,
    critical: f64,
    /// The smallest shift of the marginal (activation units) the test detects
    /// with probability 0.9 at its level.
    shift_90: f64,
    /// The groups of bins [first, end) the statistic sums over.
    groups: Vec<(usize, usize)>,
    /// The reference's share of each group.
    q: Vec<f64>,
}

/// Chi-square of `counts` (n draws worth `n_eff` independent ones, in the bins
/// `edges`, values beyond them in the end bins) against the sorted `reference`
/// (m independent draws of the exact law), at `level`. Bins are merged left to
/// right until each expects at least 10 of the n_eff draws; with q_g the
/// reference's and p_g the sampler's share of group g,
///
///   X^2 = sum_g (p_g - q_g)^2 / (q_g (1 / n_eff + 1 / m))  ~  chi^2(G - 1)
///
/// under the null. The power against the reference law shifted by delta is that
/// of the noncentral chi^2(G - 1, lambda(delta)) with lambda(delta) the same sum
/// with the shifted law's shares (from the reference's empirical CDF) for p_g;
/// `shift_90` is the smallest |delta| on a grid of sd / 2,000 whose power reaches
/// 0.9 for both signs.
fn chi_square(
    counts: &[f64],
    edges: &[f64],
    n_eff: f64,
    reference: &[f64],
    level: f64,
) -> ChiSquare {
    let (n, m) = (counts.iter().sum::<f64>(), reference.len() as f64);
    let cdf = |x: f64| reference.partition_point(|&r| r < x) as f64 / m;
    // Group g covers bins [starts[g], starts[g + 1]).
    let share = |b0: usize, b1: usize, shift: f64| {
        let lo = if b0 == 0 { 0.0 } else { cdf(edges[b0] - shift) };
        let hi = if b1 == counts.len() {
            1.0
        } else {
            cdf(edges[b1] - shift)
        };
        hi - lo
    };
    let mut starts = vec![0];
    let mut acc = 0.0;
    for b in 0..counts.len() {
        acc += share(b, b + 1, 0.0);
        if acc * n_eff >= 10.0 && b + 1 < counts.len() {
            starts.push(b + 1);
            acc = 0.0;
        }
    }
    if acc * n_eff < 10.0 && starts.len() > 1 {
        starts.pop();
    }
    starts.push(counts.len());
    let groups: Vec<(usize, usize)> = starts.windows(2).map(|w| (w[0], w[1])).collect();
    let q: Vec<f64> = groups.iter().map(|&(a, b)| share(a, b, 0.0)).collect();
    let scale = 1.0 / n_eff + 1.0 / m;
    let stat = |p: &dyn Fn(usize) -> f64| -> f64 {
        (0..groups.len())
            .map(|g| (p(g) - q[g]).powi(2) / (q[g] * scale))
            .sum()
    };
    let statistic = stat(&|g| counts[groups[g].0..groups[g].1].iter().sum::<f64>() / n);
    let df = groups.len() - 1;
    let critical = invert(|x| chi2_cdf(x, df as f64), 1.0 - level, 10.0);
    let lambda_90 = invert(|l| 1.0 - ncx2_cdf(critical, df as f64, l), 0.9, 10.0);
    let mean = reference.iter().sum::<f64>() / m;
    let sd = (reference.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / m).sqrt();
    let shift_90 = (1..=2_000)
        .map(|i| sd * i as f64 / 2_000.0)
        .find(|&d| {
            [d, -d]
                .iter()
                .all(|&s| stat(&|g| share(groups[g].0, groups[g].1, s)) >= lambda_90)
        })
        .unwrap_or(f64::INFINITY);
    ChiSquare {
        statistic,
        df,
        critical,
        shift_90,
        groups,
        q,
    }
}

/// The draws a chain's histogram is worth, by batch means: n / max(1, lambda),
/// with lambda the largest eigenvalue of M^{-1} S. S is the long-run covariance
/// of the group-indicator vector (first G - 1 groups), from `batch`-sample
/// batches within each chain, S = L / (B - 1) sum_b (p_b - p)(p_b - p)^T, and
/// M = diag(q) - q q^T the covariance of one independent draw of the law.
///
/// Why this makes the chi-square sound: the CLT for the chains gives
/// sqrt(n) (p - q) ~ N(0, S), and S <= lambda M in the Loewner order, so by
/// Anderson's inequality (a centred Gaussian with the smaller covariance is the
/// likelier to fall in a symmetric convex set, here the ellipsoid X^2 <= c) the
/// statistic computed as if from n / lambda independent draws exceeds the
/// chi^2(G - 1) critical value with probability at most the level. The same
/// holds for coarser groups (a Rayleigh quotient over a subspace). With
/// estimated S the eigenvalue is biased upwards (for independent draws,
/// (1 + sqrt((G - 1) / B))^2, Marchenko-Pastur): conservative, at some power.
fn batch_means_draws(
    chains: &[Vec<f64>],
    edges: &[f64],
    groups: &[(usize, usize)],
    q: &[f64],
    batch: usize,
) -> f64 {
    let k = groups.len() - 1;
    let bins = edges.len() - 1;
    let group_of: Vec<usize> = (0..bins)
        .map(|b| {
            groups
                .iter()
                .position(|&(lo, hi)| b >= lo && b < hi)
                .unwrap()
        })
        .collect();
    let group = |v: f64| group_of[edges.partition_point(|&e| e <= v).clamp(1, bins) - 1];
    let mut shares: Vec<nalgebra::DVector<f64>> = vec![];
    for chain in chains {
        for b in chain.chunks_exact(batch) {
            let mut p = nalgebra::DVector::zeros(k);
            for &v in b {
                let g = group(v);
                if g < k {
                    p[g] += 1.0 / batch as f64;
                }
            }
            shares.push(p);
        }
    }
    let nb = shares.len() as f64;
    let n: f64 = chains.iter().map(|c| c.len() as f64).sum();
    let mean = shares.iter().sum::<nalgebra::DVector<f64>>() / nb;
    let mut s = DMatrix::zeros(k, k);
    for p in &shares {
        let d = p - &mean;
        s.ger(batch as f64 / (nb - 1.0), &d, &d, 1.0);
    }
    let qv = nalgebra::DVector::from_column_slice(&q[..k]);
    let m = DMatrix::from_diagonal(&qv) - &qv * qv.transpose();
    let c_inv = m.cholesky().expect("M > 0").l().try_inverse().unwrap();
    let w = &c_inv * s * c_inv.transpose();
    let lambda = w.symmetric_eigen().eigenvalues.max();
    n / lambda.max(1.0)
}

/// Chi-square of a histogram of chained samples against the reference: the
/// groups from the bins at n draws, then the statistic at the batch-means
/// draws of those groups (`batch_means_draws`, 50-sample batches).
fn chained_chi_square(
    counts: &[f64],
    edges: &[f64],
    chains: &[Vec<f64>],
    reference: &[f64],
    level: f64,
) -> (ChiSquare, f64) {
    let n = counts.iter().sum::<f64>();
    let fine = chi_square(counts, edges, n, reference, level);
    let draws = batch_means_draws(chains, edges, &fine.groups, &fine.q, 50);
    (chi_square(counts, edges, draws, reference, level), draws)
}

fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let syy: f64 = y.iter().map(|b| (b - my).powi(2)).sum();
    sxy / (sxx * syy).sqrt()
}

#[test]
fn chi_square_tools_match_published_values() {
    // Tables: chi^2(1) 0.95-quantile 3.841459, chi^2(10) 18.307038. Noncentral
    // chi^2(4, lambda = 10) at 9.487729 (the 0.95 critical value): 0.284014 from
    // the closed form for even df, sum_i Pois(i; 5) (1 - e^{-x/2} sum_{l<2+i}
    // (x/2)^l / l!), and 0.2832 +- 0.0005 by simulating (Z1 + sqrt 10)^2 + Z2^2 +
    // Z3^2 + Z4^2 (10^6 draws).
    assert!((chi2_cdf(3.841_459, 1.0) - 0.95).abs() < 1e-6);
    assert!((chi2_cdf(18.307_038, 10.0) - 0.95).abs() < 1e-6);
    assert!((invert(|x| chi2_cdf(x, 4.0), 0.95, 1.0) - 9.487_729).abs() < 1e-5);
    assert!((ncx2_cdf(9.487_729, 4.0, 10.0) - 0.284_014).abs() < 1e-5);
    assert!((ncx2_cdf(9.487_729, 4.0, 0.0) - 0.95).abs() < 1e-6);
}

#[test]
fn small_set_marginals_and_correlations_match_rejection_sampling() {
    let p = small_problem();
    let d = Vector3::new(1.0, 0.5, 0.0).normalize();
    for walk in [Walk::HitAndRun, Walk::Coordinate] {
        // 20,000 samples 50 steps apart: nearly independent in 3-D (ESS >= 0.8 n
        // is asserted below); the tests count them as the draws they are worth
        // by batch means (`batch_means_draws`).
        let s = sample_task(
            &p,
            0,
            &d,
            0.6,
            &SamplerSpec {
                walk,
                ..spec(20_000, 50)
            },
            &Control::new(),
        )
        .unwrap();
        assert_eq!((s.walk.status, s.walk.dimension), (Status::Ok, 3));
        let b = s.target(&p).unwrap();
        let reference = rejection_reference(&p, &b, 1_000_000);
        let m = reference.len() as f64;
        let summary = musclefeas::sampling::report::task_json(&p, &s, 40);
        for j in 0..5 {
            let mine: Vec<f64> = s.walk.samples.iter().skip(j).step_by(5).copied().collect();
            let mut theirs: Vec<f64> = reference.iter().map(|r| r[j]).collect();
            theirs.sort_by(f64::total_cmp);
            let ess = summary["ess"][j].as_f64().unwrap();
            assert!(ess > 16_000.0, "{walk:?} m{}: ESS {ess}", j + 1);
            // The draws the samples are worth, measured by batch means on the
            // result's 40-bin histogram (conservative; see batch_means_draws),
            // for every test below.
            let by_chain: Vec<Vec<f64>> = s
                .chains()
                .iter()
                .map(|c| c.iter().skip(j).step_by(5).copied().collect())
                .collect();
            let counts = floats(&summary["histogram"]["counts"][j]);
            let edges = floats(&summary["histogram"]["edges"][j]);
            let (chi, n_eff) = chained_chi_square(&counts, &edges, &by_chain, &theirs, 1e-3);
            // KS at level 0.001: c(0.001) = 1.949, D_crit = 1.949 sqrt(1/n_eff + 1/m).
            let crit = 1.949 * (1.0 / n_eff + 1.0 / m).sqrt();
            let dks = ks(mine.clone(), theirs.clone());
            assert!(dks < crit, "{walk:?} m{}: KS {dks} >= {crit}", j + 1);
            // Chi-square on the result's own 40-bin histogram at level 0.001 (10
            // tests: family-wise 0.01). Its power, computed by `chi_square` from
            // the noncentral chi-square at the batch-means draws: printed per
            // muscle, asserted below 0.06 sd.
            let mean_ref = theirs.iter().sum::<f64>() / m;
            let sd_ref = (theirs.iter().map(|x| (x - mean_ref).powi(2)).sum::<f64>() / m).sqrt();
            eprintln!(
                "{walk:?} m{}: worth {n_eff:.0} of {} draws (ESS {ess:.0}); chi^2 {:.1} on {} df (critical {:.1}), detects a shift of {:.4} ({:.3} sd) with power 0.9",
                j + 1,
                mine.len(),
                chi.statistic,
                chi.df,
                chi.critical,
                chi.shift_90,
                chi.shift_90 / sd_ref
            );
            assert!(chi.statistic < chi.critical, "{walk:?} m{}: {chi:?}", j + 1);
            assert!(chi.df >= 20 && chi.shift_90 < 0.06 * sd_ref, "{chi:?}");
            let mean = summary["mean"][j].as_f64().unwrap();
            assert!((mean - mean_ref).abs() < 4.0 * sd_ref * (1.0 / n_eff + 1.0 / m).sqrt());
            // Correlations: the SE of a Pearson r over n independent draws is
            // (1 - r^2) / sqrt(n); the difference of the two estimates stays
            // within 4 combined SEs, (1 - r^2) sqrt(1/n_eff + 1/m) (about 0.03
            // at r = 0).
            for k in 0..j {
                let other: Vec<f64> = s.walk.samples.iter().skip(k).step_by(5).copied().collect();
                let r_ref = pearson(
                    &reference.iter().map(|r| r[j]).collect::<Vec<_>>(),
                    &reference.iter().map(|r| r[k]).collect::<Vec<_>>(),
                );
                let r_mine = summary["correlation"][j][k].as_f64().unwrap();
                assert!((pearson(&mine, &other) - r_mine).abs() < 1e-9);
                let se = (1.0 - r_ref * r_ref) * (1.0 / n_eff + 1.0 / m).sqrt();
                assert!(
                    (r_mine - r_ref).abs() < 4.0 * se,
                    "{walk:?} r(m{}, m{}) = {r_mine} vs {r_ref}",
                    j + 1,
                    k + 1
                );
            }
        }
    }
}

#[test]
fn empty_point_and_unbounded_tasks_are_reported_not_sampled() {
    let mut p = small_problem();
    let d = Vector3::new(1.0, 0.5, 0.0).normalize();
    // alpha = 1: the max-force face of this generic model is one vertex.
    let s = sample_task(&p, 0, &d, 1.0, &spec(100, 1), &Control::new()).unwrap();
    assert_eq!(s.walk.status, Status::Point, "{:?}", s.walk.reason);
    assert_eq!(s.n_samples(), 0);
    let lp = s.lp.as_ref().unwrap();
    for j in 0..5 {
        assert!(
            (s.walk.start[j] - lp.lower[j]).abs() < 1e-6
                && (s.walk.start[j] - lp.upper[j]).abs() < 1e-6
        );
    }
    // J_v^T d = 0.
    let s = sample_task(&p, 0, &Vector3::z(), 0.5, &spec(100, 1), &Control::new()).unwrap();
    assert_eq!(s.walk.status, Status::Unbounded);
    // Floors of 0.9 make even zero force impossible (row 1 of A a is at least 0.57).
    p.lower = vec![0.9; 5];
    let s = sample_task(&p, 0, &d, 0.5, &spec(100, 1), &Control::new()).unwrap();
    assert_eq!(s.walk.status, Status::Empty);
    assert!(s.walk.reason.unwrap().contains("zero force"));
}

/// The small limb with a sixth muscle that alone crosses a third dof
/// (A_36 = 1; it also pulls on dof 1), and J_v^T = I_3: the third torque
/// equation fixes a6 = b_3 inside (0, 1), a fixed muscle touching neither limit.
fn small_problem_with_a_held_muscle() -> ForceProblem {
    let five = small_problem();
    let mut a = DMatrix::zeros(3, 6);
    a.view_mut((0, 0), (2, 5)).copy_from(&five.a);
    a[(0, 5)] = 0.3;
    a[(2, 5)] = 1.0;
    ForceProblem {
        a,
        jv_t: DMatrix::identity(3, 3),
        lower: vec![0.0; 6],
        upper: vec![1.0; 6],
        muscles: (1..=6).map(|j| format!("m{j}")).collect(),
    }
}

#[test]
fn a_muscle_fixed_inside_its_limits_is_held_at_the_optimum_and_the_rest_sampled() {
    let p = small_problem_with_a_held_muscle();
    let d = Vector3::new(1.0, 0.5, 0.1).normalize();
    let s = sample_task(&p, 0, &d, 0.6, &spec(8_000, 20), &Control::new()).unwrap();
    assert_eq!(
        (s.walk.status, s.walk.dimension),
        (Status::Ok, 3),
        "{:?}",
        s.walk.reason
    );
    assert_eq!(s.walk.fixed, [false, false, false, false, false, true]);
    let lp = s.lp.as_ref().unwrap();
    let b = s.target(&p).unwrap();
    // Independently of the LPs: the third equation alone gives a6 = b_3 / A_36.
    let held = b[2] / p.a[(2, 5)];
    assert!(lp.upper[5] - lp.lower[5] < 1e-6, "{lp:?}");
    assert!(
        held > 1e-3 && held < 1.0 - 1e-3,
        "a6 = {held} must touch neither limit"
    );
    assert!(
        (lp.activation[5] - held).abs() < 1e-9,
        "{} vs {held}",
        lp.activation[5]
    );
    // Held at the optimum's value (brought into the LP range, which it may
    // cross by round-off), the same in every sample.
    let a6 = s.walk.samples[5];
    assert!(
        (a6 - lp.activation[5]).abs() <= lp.upper[5] - lp.lower[5] + 1e-12,
        "a6 = {a6}, optimum {}",
        lp.activation[5]
    );
    assert!((a6 - held).abs() < 1e-9, "a6 = {a6} vs {held}");
    for row in s.walk.samples.chunks_exact(6) {
        assert_eq!(row[5].to_bits(), a6.to_bits(), "a6 is held");
        for (j, &x) in row.iter().enumerate() {
            assert!((0.0..=1.0).contains(&x));
            assert!(x >= lp.lower[j] - 1e-7 && x <= lp.upper[j] + 1e-7);
        }
    }
    let residual = max_residual(&p, &s);
    assert!(residual <= 1e-9, "torque residual {residual:e}");
    // The free muscles are uniform on the rest of the set: the five-muscle set
    // with a6's pull taken off dof 1, by rejection (KS and chi-square at level
    // 0.001 each).
    let rest = [b[0] - p.a[(0, 5)] * a6, b[1]];
    let reference = rejection_reference(&small_problem(), &rest, 400_000);
    let summary = musclefeas::sampling::report::task_json(&p, &s, 40);
    assert_eq!(summary["fixed_muscles"], json!(["m6"]));
    assert!(summary["max_residual"].as_f64().unwrap() <= 1e-9);
    for j in 0..5 {
        let mine: Vec<f64> = s.walk.samples.iter().skip(j).step_by(6).copied().collect();
        let mut theirs: Vec<f64> = reference.iter().map(|r| r[j]).collect();
        theirs.sort_by(f64::total_cmp);
        let by_chain: Vec<Vec<f64>> = s
            .chains()
            .iter()
            .map(|c| c.iter().skip(j).step_by(6).copied().collect())
            .collect();
        let (chi, n_eff) = chained_chi_square(
            &floats(&summary["histogram"]["counts"][j]),
            &floats(&summary["histogram"]["edges"][j]),
            &by_chain,
            &theirs,
            1e-3,
        );
        let crit = 1.949 * (1.0 / n_eff + 1.0 / theirs.len() as f64).sqrt();
        let d = ks(mine, theirs);
        eprintln!(
            "m{}: worth {n_eff:.0} draws; KS {d:.4} (critical {crit:.4}), chi^2 {:.1} (critical {:.1})",
            j + 1,
            chi.statistic,
            chi.critical
        );
        assert!(d < crit, "m{}: KS {d} >= {crit}", j + 1);
        assert!(chi.statistic < chi.critical, "m{}: {chi:?}", j + 1);
    }
}

#[test]
fn cat_samples_hold_the_task_stay_within_the_lp_bounds_and_converge() {
    for file in CATS {
        let model = load_model(file);
        let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
        let d = Vector3::new(0.3, -0.2, -1.0).normalize();
        let spec = SamplerSpec {
            samples: 10_000,
            chains: 4,
            thinning: musclefeas::jobs::kinds::activation_samples::DEFAULT_THINNING,
            burn_in: musclefeas::jobs::kinds::activation_samples::DEFAULT_BURN_IN,
            seed: 1,
            walk: DEFAULT_WALK,
        };
        let s = sample_task(&p, 0, &d, 0.7, &spec, &Control::new()).unwrap();
        assert_eq!(
            (s.walk.status, s.walk.dimension),
            (Status::Ok, 24),
            "{file}"
        );
        let residual = max_residual(&p, &s);
        assert!(residual <= 1e-9, "{file}: torque residual {residual:e}");
        let lp = s.lp.as_ref().unwrap();
        for row in s.walk.samples.chunks_exact(31) {
            for (j, &x) in row.iter().enumerate() {
                assert!(x >= p.lower[j] && x <= p.upper[j]);
                // The LP bounds (clarabel, 1e-10) hold every sample, to the LPs' accuracy.
                assert!(
                    x >= lp.lower[j] - 1e-7 && x <= lp.upper[j] + 1e-7,
                    "{file} muscle {j}"
                );
            }
        }
        let summary = musclefeas::sampling::report::task_json(&p, &s, 40);
        let rhat: Vec<f64> = summary["rhat"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let worst = rhat.iter().copied().fold(0.0, f64::max);
        let ess_min = summary["ess"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .fold(f64::INFINITY, f64::min);
        eprintln!(
            "{file}: max split-R-hat {worst:.4}, min ESS {ess_min:.0} of 10,000, residual {residual:.1e}"
        );
        assert!(worst <= 1.01, "{file}: split-R-hat {worst}");
    }
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

/// Rank of the centred samples (rows x n): singular values above 1e-7 of the
/// largest. The set's dimension seen from the samples alone.
fn sample_rank(rows: &[f64], n: usize) -> usize {
    let m = rows.len() / n;
    let x = DMatrix::from_row_slice(m, n, rows);
    let mean = x.row_mean();
    let centred = DMatrix::from_fn(m, n, |i, j| x[(i, j)] - mean[j]);
    let sv = centred.singular_values();
    sv.iter().filter(|&&s| s > 1e-7 * sv.max()).count()
}

#[test]
fn cats_at_alpha_one_and_near_it_hold_the_task_on_their_face() {
    let directions = [
        Vector3::new(0.3, -0.2, -1.0),
        Vector3::new(1.0, 0.0, -0.5),
        Vector3::new(0.0, 1.0, 0.2),
    ];
    let spec = SamplerSpec {
        samples: 2_000,
        chains: 4,
        thinning: 20,
        burn_in: 20_000,
        seed: 1,
        walk: DEFAULT_WALK,
    };
    for file in CATS {
        let model = load_model(file);
        let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
        for d in &directions {
            let d = d.normalize();
            for alpha in [1.0, 0.999] {
                let s = sample_task(&p, 0, &d, alpha, &spec, &Control::new()).unwrap();
                let lp = s.lp.as_ref().unwrap();
                let b = s.target(&p).unwrap();
                let fixed = s.walk.fixed.iter().filter(|&&f| f).count();
                let at = |a: &[f64]| {
                    (&p.a * nalgebra::DVector::from_column_slice(a)
                        - nalgebra::DVector::from_column_slice(&b))
                    .amax()
                };
                eprintln!(
                    "{file} d {:.2?} alpha {alpha}: {:?}, {fixed} muscles fixed, dimension {}, radius {:.2e}",
                    d.as_slice(),
                    s.walk.status,
                    s.walk.dimension,
                    s.walk.radius
                );
                let rows: Vec<&[f64]> = match s.walk.status {
                    Status::Ok => s.walk.samples.chunks_exact(31).collect(),
                    Status::Point => vec![&s.walk.start[..]],
                    other => panic!("{file} alpha {alpha}: {other:?} {:?}", s.walk.reason),
                };
                for a in &rows {
                    let r = at(a);
                    assert!(r <= 1e-9, "{file} {d:?} alpha {alpha}: residual {r:e}");
                    for j in 0..31 {
                        assert!(a[j] >= p.lower[j] && a[j] <= p.upper[j]);
                        assert!(
                            a[j] >= lp.lower[j] - 1e-7 && a[j] <= lp.upper[j] + 1e-7,
                            "{file} alpha {alpha} muscle {j}: {} not in [{}, {}]",
                            a[j],
                            lp.lower[j],
                            lp.upper[j]
                        );
                    }
                }
                if s.walk.status == Status::Ok {
                    // The walk moves exactly the free muscles, in a set of the stated
                    // dimension: the samples' own spread has that rank.
                    assert_eq!(
                        sample_rank(&s.walk.samples, 31),
                        s.walk.dimension,
                        "{file} {alpha}"
                    );
                    for (j, _) in s.walk.fixed.iter().enumerate().filter(|(_, f)| **f) {
                        let first = s.walk.samples[j];
                        assert!(
                            s.walk
                                .samples
                                .iter()
                                .skip(j)
                                .step_by(31)
                                .all(|&x| x == first)
                        );
                    }
                }
                if alpha < 1.0 {
                    assert_eq!(s.walk.status, Status::Ok, "{file} {alpha}");
                }
            }
        }
    }
}

/// What a cat's alpha = 1 set is: the face of the activation box where c(d) is
/// attained, whose dimension (free muscles minus the rank of R F over them)
/// depends on the direction. Over 60 Fibonacci directions per cat and the
/// axes, each set's samples span exactly the stated dimension; printed: the
/// (dimension, fixed muscles) pairs met (measured: cat-birdy 0-D with 31
/// fixed, 6-D with 23, 14-D with 12, the last at d = (-1, 0, 0); cat-nikey
/// also 3-D with 26).
#[test]
fn alpha_one_faces_have_the_dimension_their_samples_span() {
    let spec = SamplerSpec {
        samples: 400,
        chains: 2,
        thinning: 10,
        burn_in: 1_000,
        seed: 1,
        walk: DEFAULT_WALK,
    };
    let mut directions = musclefeas::sphere::Directions::fibonacci(60).0;
    directions.extend([-Vector3::x(), Vector3::x(), Vector3::y(), -Vector3::y()]);
    for file in CATS {
        let p = ForceProblem::new(&load_model(file), &ActivationLimits::default()).unwrap();
        let mut met = std::collections::BTreeMap::new();
        let mut worst = (0.0, Vector3::zeros());
        let mut empty = 0;
        for d in &directions {
            let s = sample_task(&p, 0, d, 1.0, &spec, &Control::new()).unwrap();
            let fixed = s.walk.fixed.iter().filter(|&&f| f).count();
            match s.walk.status {
                Status::Ok => {
                    assert_eq!(
                        sample_rank(&s.walk.samples, 31),
                        s.walk.dimension,
                        "{file} {d:?}"
                    );
                    let r = max_residual(&p, &s);
                    if r > worst.0 {
                        worst = (r, *d);
                    }
                }
                Status::Point => {
                    assert_eq!(s.walk.dimension, 0, "{file} {d:?}: {:?}", s.walk.reason)
                }
                // A face so thin that round-off in c(d) leaves no activation at
                // alpha = 1 for the LPs: reported with the reason, not sampled.
                Status::Empty => {
                    let why = s.walk.reason.clone().unwrap_or_default();
                    eprintln!("{file} {d:?}: empty at alpha = 1: {why}");
                    assert!(!why.is_empty() && s.n_samples() == 0);
                    empty += 1;
                    continue;
                }
                Status::Unbounded => panic!("{file} {d:?}: unbounded"),
            }
            *met.entry((s.walk.dimension, fixed)).or_insert(0) += 1;
            if *d == -Vector3::x() {
                eprintln!(
                    "{file} d = (-1, 0, 0): dimension {}, {fixed} fixed",
                    s.walk.dimension
                );
            }
        }
        eprintln!(
            "{file} at alpha = 1, (dimension, fixed muscles): count {met:?}; largest torque residual {:.2e} N m at d {:?}",
            worst.0,
            worst.1.as_slice()
        );
        assert!(met.len() > 1, "{file}: one kind of face only: {met:?}");
        assert!(
            empty <= 3,
            "{file}: {empty} of {} directions empty",
            directions.len()
        );
        // Muscles held at a limit their range is within FIXED_WIDTH (1e-6) of
        // leave the others' equation inconsistent by up to that width times
        // their moment (|R F| < 50 N m here): far below it.
        assert!(
            worst.0 <= 1e-6,
            "{file}: residual {:.2e} at {:?}",
            worst.0,
            worst.1
        );
    }
}

#[test]
fn convergence_at_the_defaults_is_reached_or_flagged_over_a_grid_of_tasks() {
    use musclefeas::jobs::kinds::activation_samples::{DEFAULT_BURN_IN, DEFAULT_THINNING};
    use musclefeas::sampling::report::{ESS_MIN, RHAT_MAX};
    let spec = SamplerSpec {
        samples: musclefeas::jobs::kinds::activation_samples::DEFAULT_SAMPLES,
        chains: musclefeas::jobs::kinds::activation_samples::DEFAULT_CHAINS,
        thinning: DEFAULT_THINNING,
        burn_in: DEFAULT_BURN_IN,
        seed: 1,
        walk: DEFAULT_WALK,
    };
    let directions = [
        Vector3::new(0.3, -0.2, -1.0),
        Vector3::new(1.0, 0.0, -0.5),
        Vector3::new(-0.4, 1.0, 0.2),
    ];
    let (mut flagged, mut low, mut total) = (vec![], vec![], 0);
    for file in CATS {
        let model = load_model(file);
        let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
        for d in &directions {
            for alpha in [0.3, 0.5, 0.9, 0.99, 0.999] {
                let s = sample_task(&p, 0, &d.normalize(), alpha, &spec, &Control::new()).unwrap();
                assert_eq!(s.walk.status, Status::Ok, "{file} {alpha}");
                let r = musclefeas::sampling::report::task_json(&p, &s, 40);
                let (rhat, ess) = (floats(&r["rhat"]), floats(&r["ess"]));
                // Recomputed here: which free muscles fail either criterion.
                let bad: Vec<&str> = (0..31)
                    .filter(|&j| !(s.walk.fixed[j] || (rhat[j] <= RHAT_MAX && ess[j] >= ESS_MIN)))
                    .map(|j| s.muscles[j].as_str())
                    .collect();
                let worst = rhat
                    .iter()
                    .copied()
                    .filter(|x| !x.is_nan())
                    .fold(0.0, f64::max);
                let min_ess = ess
                    .iter()
                    .copied()
                    .filter(|x| !x.is_nan())
                    .fold(f64::INFINITY, f64::min);
                eprintln!(
                    "{file} d {:?} alpha {alpha}: max split-R-hat {worst:.4}, min ESS {min_ess:.0}, converged {}",
                    d.as_slice(),
                    r["converged"]
                );
                total += 1;
                assert_eq!(r["converged"], bad.is_empty(), "{file} {alpha}: {bad:?}");
                let warnings = r["warnings"].as_array().unwrap();
                assert_eq!(warnings.is_empty(), bad.is_empty());
                let text = warnings
                    .iter()
                    .map(|w| w.as_str().unwrap())
                    .collect::<Vec<_>>()
                    .join("; ");
                for m in &bad {
                    assert!(text.contains(&format!("{m} (")), "{m} not named in {text}");
                }
                if !bad.is_empty() {
                    flagged.push(format!("{file} {:?} {alpha}: {text}", d.as_slice()));
                }
                if min_ess < 2_000.0 {
                    low.push(format!("{file} {:?} {alpha}: {min_ess:.0}", d.as_slice()));
                }
            }
        }
    }
    eprintln!("{} of {total} tasks flagged: {flagged:#?}", flagged.len());
    // The defaults are chosen so that every task converges with ESS >= 2,000
    // per free muscle (issue #37's goal; the old defaults gave 889 on
    // cat-birdy at d = (0, 1, 0), alpha 0.95).
    assert!(flagged.is_empty(), "{flagged:#?}");
    assert!(low.is_empty(), "min ESS below 2,000: {low:#?}");
}

#[test]
fn too_short_chains_are_flagged_not_silently_reported() {
    let model = load_model("cat-birdy.json");
    let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
    let d = Vector3::new(0.3, -0.2, -1.0).normalize();
    let short = SamplerSpec {
        samples: 400,
        chains: 4,
        thinning: 1,
        burn_in: 0,
        seed: 1,
        walk: DEFAULT_WALK,
    };
    let s = sample_task(&p, 0, &d, 0.9, &short, &Control::new()).unwrap();
    let r = musclefeas::sampling::report::task_json(&p, &s, 40);
    assert_eq!(r["converged"], false);
    let w = r["warnings"].as_array().unwrap();
    assert!(
        w.iter()
            .any(|w| w.as_str().unwrap().contains("effective sample size below")),
        "{w:?}"
    );
}

#[test]
fn hundred_thousand_samples_reach_toward_the_lp_bounds() {
    let model = load_model("cat-birdy.json");
    let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
    let d = Vector3::new(0.3, -0.2, -1.0).normalize();
    let spec = SamplerSpec {
        samples: 100_000,
        ..spec(
            0,
            musclefeas::jobs::kinds::activation_samples::DEFAULT_THINNING,
        )
    };
    let s = sample_task(&p, 0, &d, 0.7, &spec, &Control::new()).unwrap();
    let summary = musclefeas::sampling::report::task_json(&p, &s, 40);
    let mut coverage: Vec<f64> = summary["coverage"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    coverage.sort_by(f64::total_cmp);
    let (min, median) = (coverage[0], coverage[coverage.len() / 2]);
    eprintln!(
        "cat-birdy, 100,000 samples: sampled range / LP range per muscle: min {min:.3}, median {median:.3}, all {coverage:.3?}"
    );
    // A muscle's extremes are attained at vertices of the 24-D polytope, near which
    // the marginal density vanishes like a high power of the distance, so uniform
    // samples cover the middle of each range and rarely its ends (measured at seed 1:
    // min 0.41, median 0.60 of the LP range; 1.0 for muscles reaching both limits).
    assert!(median > 0.45 && min > 0.25, "min {min}, median {median}");
    for j in 0..31 {
        let (lo, hi) = (
            summary["sampled_min"][j].as_f64().unwrap(),
            summary["sampled_max"][j].as_f64().unwrap(),
        );
        assert!(
            lo >= summary["lower"][j].as_f64().unwrap() - 1e-7
                && hi <= summary["upper"][j].as_f64().unwrap() + 1e-7
        );
    }
}

#[test]
fn same_seed_gives_the_same_bits_on_one_or_two_threads() {
    let model = load_model("cat-nikey.json");
    let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
    let d = Vector3::new(1.0, 0.0, -0.5).normalize();
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| sample_task(&p, 0, &d, 0.8, &spec(2_000, 5), &Control::new()).unwrap())
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.walk.samples.len(), 2_000 * 31);
    assert!(
        one.walk
            .samples
            .iter()
            .zip(&two.walk.samples)
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
    // Another seed gives other samples.
    let other = sample_task(
        &p,
        0,
        &d,
        0.8,
        &SamplerSpec {
            seed: 2,
            ..spec(2_000, 5)
        },
        &Control::new(),
    )
    .unwrap();
    assert_ne!(one.walk.samples[..31], other.walk.samples[..31]);
}

/// gait2392's right leg (7 dofs, 43 muscles, endpoint calcn_r) converted by
/// `musclefeas-opensim model` from the shared OpenSim file, once per test run.
fn gait2392_leg() -> ForceProblem {
    static LEG: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    let bytes = LEG.get_or_init(|| {
        let out = std::env::temp_dir().join(format!("musclefeas-leg-{}.json", std::process::id()));
        let (ok, log) = python::run_python(
            &python::repo(),
            &[
                "-m",
                "musclefeas.convert.cli",
                "model",
                python::opensim_dir()
                    .join("gait2392_thelen2003muscle.osim")
                    .to_str()
                    .unwrap(),
                "--dofs",
                "hip_flexion_r,hip_adduction_r,hip_rotation_r,knee_angle_r,ankle_angle_r,subtalar_angle_r,mtp_angle_r",
                "--endpoint",
                "calcn_r",
                "-o",
                out.to_str().unwrap(),
            ],
            &[],
        );
        assert!(ok, "{log}");
        let bytes = std::fs::read(&out).unwrap();
        std::fs::remove_file(&out).ok();
        bytes
    });
    let model = musclefeas::model::LimbModel::from_json_bytes(bytes).unwrap();
    ForceProblem::new(&model, &ActivationLimits::default()).unwrap()
}

fn default_spec(seed: u64) -> SamplerSpec {
    use musclefeas::jobs::kinds::activation_samples as k;
    SamplerSpec {
        samples: k::DEFAULT_SAMPLES,
        chains: k::DEFAULT_CHAINS,
        thinning: k::DEFAULT_THINNING,
        burn_in: k::DEFAULT_BURN_IN,
        seed,
        walk: DEFAULT_WALK,
    }
}

/// The smallest ESS over the free muscles, and whether the task converged.
fn min_ess(p: &ForceProblem, s: &musclefeas::sampling::TaskSamples) -> (f64, bool) {
    let r = musclefeas::sampling::report::task_json(p, s, 40);
    let e = floats(&r["ess"]).into_iter().filter(|x| !x.is_nan());
    (e.fold(f64::INFINITY, f64::min), r["converged"] == true)
}

#[test]
fn defaults_converge_on_the_converted_gait2392_leg() {
    // The issue's 43-muscle leg, which the old defaults left at min ESS 326
    // (`converged: false`): a 36-D set.
    let p = gait2392_leg();
    for (d, alpha) in [
        (Vector3::new(0.0, 1.0, 0.3), 0.5),
        (Vector3::new(0.3, 0.0, -1.0), 0.95),
    ] {
        let s = sample_task(
            &p,
            0,
            &d.normalize(),
            alpha,
            &default_spec(1),
            &Control::new(),
        )
        .unwrap();
        assert_eq!((s.walk.status, s.walk.dimension), (Status::Ok, 36));
        let residual = max_residual(&p, &s);
        assert!(residual <= 1e-9, "residual {residual:e}");
        let (ess, converged) = min_ess(&p, &s);
        eprintln!("gait2392 leg d {d:?} alpha {alpha}: min ESS {ess:.0}, converged {converged}");
        assert!(converged && ess >= 2_000.0, "min ESS {ess}");
    }
}

/// The reported ESS is honest: over 20 seeds, each muscle's spread of the mean,
/// Var(mean), is sd^2 / ESS. Averaged over the free muscles (31 or 43 noisy
/// ratios: one seed-variance on 19 degrees of freedom has a relative SE of 32 %)
/// the ratio Var(mean) / mean(sd^2 / ESS) is within 20 % of 1. About 20 s.
#[test]
#[ignore]
fn spread_of_means_over_twenty_seeds_matches_the_reported_ess() {
    let cat =
        ForceProblem::new(&load_model("cat-birdy.json"), &ActivationLimits::default()).unwrap();
    let leg = gait2392_leg();
    let tasks = [
        (&cat, Vector3::new(0.0, 1.0, 0.0), 0.95),
        (&cat, Vector3::new(0.3, -0.2, -1.0), 0.8),
        (&cat, Vector3::new(-1.0, 0.0, 0.0), 0.999),
        (&leg, Vector3::new(0.3, 0.0, -1.0), 0.95),
    ];
    for (p, d, alpha) in tasks {
        let n = p.n_muscles();
        let (mut means, mut predicted) = (vec![vec![]; n], vec![0.0; n]);
        let mut fixed = vec![];
        for seed in 1..=20 {
            let s = sample_task(
                p,
                0,
                &d.normalize(),
                alpha,
                &default_spec(seed),
                &Control::new(),
            )
            .unwrap();
            let r = musclefeas::sampling::report::task_json(p, &s, 40);
            let (mean, sd, ess) = (floats(&r["mean"]), floats(&r["sd"]), floats(&r["ess"]));
            for j in 0..n {
                means[j].push(mean[j]);
                predicted[j] += sd[j] * sd[j] / ess[j] / 20.0;
            }
            fixed = s.walk.fixed.clone();
        }
        let ratios: Vec<f64> = (0..n)
            .filter(|&j| !fixed[j])
            .map(|j| {
                let m = means[j].iter().sum::<f64>() / 20.0;
                let var = means[j].iter().map(|x| (x - m).powi(2)).sum::<f64>() / 19.0;
                var / predicted[j]
            })
            .collect();
        let mean_ratio = ratios.iter().sum::<f64>() / ratios.len() as f64;
        eprintln!(
            "d {d:?} alpha {alpha}: Var(mean) / (sd^2 / ESS) over 20 seeds, mean over {} muscles {mean_ratio:.3}; per muscle {ratios:.2?}",
            ratios.len()
        );
        assert!((mean_ratio - 1.0).abs() <= 0.2, "{mean_ratio}");
    }
}

/// min sum a_j^2 s.t. A a = b, 0 <= a <= 1 for the small limb, by clarabel set
/// up here (A as a zero cone, both limits as one nonnegative cone), not through
/// the service's LP layer.
fn min_sum_squares(p: &ForceProblem, b: &[f64]) -> Vec<f64> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    };
    let mut rows: Vec<Vec<f64>> = (0..2)
        .map(|i| (0..5).map(|j| p.a[(i, j)]).collect())
        .collect();
    for sign in [-1.0, 1.0] {
        for j in 0..5 {
            let mut r = vec![0.0; 5];
            r[j] = sign;
            rows.push(r);
        }
    }
    let mut rhs = b.to_vec();
    rhs.extend([0.0; 5]);
    rhs.extend([1.0; 5]);
    let identity: Vec<Vec<f64>> = (0..5)
        .map(|i| (0..5).map(|j| if i == j { 2.0 } else { 0.0 }).collect())
        .collect();
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-11)
        .tol_gap_rel(1e-11)
        .tol_feas(1e-11)
        .build()
        .unwrap();
    let cones = [
        SupportedConeT::ZeroConeT(2),
        SupportedConeT::NonnegativeConeT(10),
    ];
    let mut solver = DefaultSolver::new(
        &CscMatrix::from(&identity),
        &[0.0; 5],
        &CscMatrix::from(&rows),
        &rhs,
        &cones,
        settings,
    )
    .unwrap();
    solver.solve();
    assert!(matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ));
    solver.solution.x.clone()
}

/// (x, label value) of the numeric tick labels of an SVG.
fn svg_ticks(svg: &str) -> Vec<(f64, f64, f64)> {
    svg.split("<text ")
        .skip(1)
        .filter_map(|t| {
            let attr = |name: &str| -> Option<f64> {
                let at = t
                    .find(&format!(" {name}=\""))
                    .or_else(|| t.starts_with(&format!("{name}=\"")).then_some(0))?;
                let rest = &t[at..];
                let start = rest.find('"')? + 1;
                let end = start + rest[start..].find('"')?;
                rest[start..end].parse().ok()
            };
            let label: f64 = t[t.find('>')? + 1..t.find("</text>")?].parse().ok()?;
            Some((attr("x")?, attr("y")?, label))
        })
        .collect()
}

/// The x of each vertical dashed red line (the optimum markers) of an SVG, with its top y.
fn svg_optimum_markers(svg: &str) -> Vec<(f64, f64)> {
    svg.split("<path ")
        .skip(1)
        .filter(|p| p.contains(r##"stroke="#b2182b""##) && p.contains("stroke-dasharray"))
        .filter_map(|p| {
            let d = &p[p.find("d=\"M")? + 4..];
            let d = &d[..d.find('"')?];
            let mut it = d.split([' ', 'L']).filter_map(|v| v.parse::<f64>().ok());
            let (x, y) = (it.next()?, it.next()?);
            Some((x, y))
        })
        .collect()
}

async fn get_text(c: &reqwest::Client, url: String) -> String {
    c.get(url).send().await.unwrap().text().await.unwrap()
}

async fn samples_job_over_http(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let model = post_model(&c, &s, small_model_json()).await;
    let body = json!({"kind": "activation_samples", "model": model, "direction": [2, 1, 0], "alpha": 0.6,
                      "samples": 4000, "chains": 2, "seed": 3});
    let job = post_job(&c, &s, &body).await;
    let id = job["id"].as_str().unwrap().to_string();
    let done = wait_job(&c, &s, &id, 120).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    assert_eq!(r["status"], "ok");
    assert_eq!(r["n_samples"], 4000);
    assert_eq!(r["muscles"].as_array().unwrap().len(), 5);
    for key in [
        "mean",
        "sd",
        "lower",
        "upper",
        "sampled_min",
        "sampled_max",
        "ess",
        "rhat",
    ] {
        assert_eq!(r[key].as_array().map(Vec::len), Some(5), "{key}");
    }
    for q in ["p05", "p25", "p50", "p75", "p95"] {
        assert_eq!(r["quantiles"][q].as_array().unwrap().len(), 5);
    }
    assert_eq!(r["histogram"]["edges"][0].as_array().unwrap().len(), 41);
    assert_eq!(
        r["histogram"]["counts"][0]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_u64().unwrap())
            .sum::<u64>(),
        4000
    );
    assert_eq!(r["correlation"].as_array().unwrap().len(), 5);
    for cost in ["sum", "sum_sq", "sum_cube", "max"] {
        assert!(
            r["costs"][cost]["mean"].is_number()
                && r["costs"][cost]["histogram"]["counts"].is_array(),
            "{cost}"
        );
    }
    // The optimum minimises the sum of squares: no sample is below it.
    assert!(r["costs"]["optimum_percentile"].as_f64().unwrap() < 0.1);
    assert!(
        r["costs"]["sum_sq"]["min"].as_f64().unwrap()
            >= r["costs"]["optimum_sum_sq"].as_f64().unwrap() - 1e-9
    );
    assert_eq!(r["provenance"]["params"]["walk"], "coordinate_hit_and_run");
    assert_eq!(r["provenance"]["params"]["burn_in"], 5000);
    // The provenance names both roundings with their settings; this task used the first.
    let rounding = &r["provenance"]["sampler"]["rounding"];
    assert!(
        rounding[0]["method"]
            .as_str()
            .unwrap()
            .starts_with("maximum-volume inscribed ellipsoid")
    );
    assert_eq!(rounding[0]["tolerance"], 1e-8);
    assert!(
        rounding[1]["method"]
            .as_str()
            .unwrap()
            .starts_with("Dikin ellipsoid")
    );
    assert_eq!(rounding[1]["newton_tolerance"], 1e-12);
    assert_eq!(r["rounding"], "max_volume_ellipsoid");
    // The samples as NPY: 4000 x 5 float64, chains in order; their means are the result's.
    let resp = c
        .get(s.url(&format!("/v1/jobs/{id}/result?format=npy")))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 200);
    // Column names travel in the body (NPZ, CSV), not in a header.
    assert!(resp.headers().get("x-columns").is_none());
    let npy = resp.bytes().await.unwrap();
    let hlen = u16::from_le_bytes([npy[8], npy[9]]) as usize;
    let header = std::str::from_utf8(&npy[10..10 + hlen]).unwrap();
    assert!(header.contains("'shape': (4000, 5)"), "{header}");
    let data: Vec<f64> = npy[10 + hlen..]
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
        .collect();
    assert_eq!(data.len(), 20_000);
    for j in 0..5 {
        let mean = data.iter().skip(j).step_by(5).sum::<f64>() / 4000.0;
        assert!((mean - r["mean"][j].as_f64().unwrap()).abs() < 1e-12);
    }
    // The histograms served over HTTP against rejection samples of the same set:
    // the target the result states, b = force J_v^T d with J_v^T d = (d_x, d_y).
    let small = small_problem();
    let dir = floats(&r["direction"]);
    let force = r["force"].as_f64().unwrap();
    let b = [force * dir[0], force * dir[1]];
    let reference = rejection_reference(&small, &b, 400_000);
    let lengths: Vec<usize> = r["chain_lengths"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(lengths.iter().sum::<usize>(), 4000);
    for j in 0..5 {
        let mut col: Vec<f64> = reference.iter().map(|x| x[j]).collect();
        col.sort_by(f64::total_cmp);
        let column: Vec<f64> = data.iter().skip(j).step_by(5).copied().collect();
        let mut by_chain = vec![];
        let mut at = 0;
        for &len in &lengths {
            by_chain.push(column[at..at + len].to_vec());
            at += len;
        }
        let counts = floats(&r["histogram"]["counts"][j]);
        let (chi, _) = chained_chi_square(
            &counts,
            &floats(&r["histogram"]["edges"][j]),
            &by_chain,
            &col,
            1e-3,
        );
        assert!(
            chi.statistic < chi.critical,
            "m{} over HTTP: {chi:?}",
            j + 1
        );
    }
    // Costs against an independent computation: the optimum from clarabel set up
    // in this test, and each cost's summaries recomputed from the NPY samples.
    let qp = min_sum_squares(&small, &b);
    let optimum_sq: f64 = qp.iter().map(|x| x * x).sum();
    let stated = r["costs"]["optimum_sum_sq"].as_f64().unwrap();
    assert!(
        (stated - optimum_sq).abs() < 1e-7,
        "{stated} vs {optimum_sq}"
    );
    assert_eq!(
        r["costs"]["optimum_percentile"],
        r["costs"]["sum_sq"]["optimum_percentile"]
    );
    let rows: Vec<&[f64]> = data.chunks_exact(5).collect();
    type CostFn = fn(&[f64]) -> f64;
    let costs: [(&str, CostFn); 4] = [
        ("sum", |a| a.iter().sum()),
        ("sum_sq", |a| a.iter().map(|x| x.powi(2)).sum()),
        ("sum_cube", |a| a.iter().map(|x| x.powi(3)).sum()),
        ("max", |a| a.iter().copied().fold(0.0, f64::max)),
    ];
    for (key, f) in costs {
        let cost = &r["costs"][key];
        let mut values: Vec<f64> = rows.iter().map(|a| f(a)).collect();
        let mean = values.iter().sum::<f64>() / 4000.0;
        assert!(
            (cost["mean"].as_f64().unwrap() - mean).abs() < 1e-12,
            "{key}"
        );
        values.sort_by(f64::total_cmp);
        // numpy's default quantile: linear between order statistics at (n - 1) p.
        for (q, p) in [
            ("p05", 0.05),
            ("p25", 0.25),
            ("p50", 0.5),
            ("p75", 0.75),
            ("p95", 0.95),
        ] {
            let h = 3999.0 * p;
            let (lo, frac) = (h as usize, h - (h as usize) as f64);
            let expect = values[lo] + frac * (values[(lo + 1).min(3999)] - values[lo]);
            assert!(
                (cost["quantiles"][q].as_f64().unwrap() - expect).abs() < 1e-12,
                "{key} {q}"
            );
        }
        let at = f(&qp);
        assert!(
            (cost["at_optimum"].as_f64().unwrap() - at).abs() < 1e-6,
            "{key}"
        );
        // Percentile of the optimum among the samples (ties half), with the
        // tolerance of the samples lying within 1e-6 of it.
        let below = values.iter().filter(|&&v| v < at).count() as f64;
        let near = values.iter().filter(|&&v| (v - at).abs() <= 1e-6).count() as f64;
        let pct = cost["optimum_percentile"].as_f64().unwrap();
        assert!(
            (pct - 100.0 * below / 4000.0).abs() <= 100.0 * (near + 0.5) / 4000.0,
            "{key}: {pct} vs {below}"
        );
        let edges = floats(&cost["histogram"]["edges"]);
        let served = floats(&cost["histogram"]["counts"]);
        assert_eq!(served.iter().sum::<f64>(), 4000.0);
        let width = edges[1] - edges[0];
        for (k, count) in served.iter().enumerate() {
            let mine = values
                .iter()
                .filter(|&&v| {
                    (((v - edges[0]) / width).floor().max(0.0) as usize).min(served.len() - 1) == k
                })
                .count() as f64;
            assert_eq!(*count, mine, "{key} bin {k}");
        }
    }
    let csv = get_text(
        &c,
        s.url(&format!("/v1/jobs/{id}/result?format=csv&muscles=m2")),
    )
    .await;
    assert_eq!(csv.lines().count(), 4001);
    assert_eq!(csv.lines().next(), Some("m2"));
    // Figures.
    for fig in ["sample_marginals", "sample_correlation", "sample_costs"] {
        for ext in ["svg", "png"] {
            let resp = c
                .get(s.url(&format!("/v1/jobs/{id}/figures/{fig}.{ext}?width=600")))
                .send()
                .await
                .unwrap();
            assert_eq!(resp.status(), 200, "{fig}.{ext}");
        }
    }
    // The drawn optimum marker of the Σ a² panel (top right of four) sits at
    // optimum_sum_sq on that panel's axis, read from its own tick labels.
    let svg = get_text(
        &c,
        s.url(&format!("/v1/jobs/{id}/figures/sample_costs.svg?width=800")),
    )
    .await;
    let markers = svg_optimum_markers(&svg);
    assert_eq!(markers.len(), 4, "{markers:?}");
    let marker_x = markers[1].0;
    let top_right: Vec<(f64, f64, f64)> = svg_ticks(&svg)
        .into_iter()
        .filter(|t| t.0 > 400.0)
        .collect();
    let row_y = top_right.iter().map(|t| t.1).fold(f64::INFINITY, f64::min);
    let ticks: Vec<(f64, f64)> = top_right
        .iter()
        .filter(|t| t.1 == row_y)
        .map(|t| (t.0, t.2))
        .collect();
    assert!(ticks.len() >= 3, "{ticks:?}");
    let (first, last) = (ticks[0], ticks[ticks.len() - 1]);
    let px_per_unit = (last.0 - first.0) / (last.1 - first.1);
    let expect = first.0 + (stated - first.1) * px_per_unit;
    // SVG coordinates carry two decimals.
    assert!(
        (marker_x - expect).abs() < 0.05,
        "marker at {marker_x}, optimum {stated} maps to {expect}"
    );
    let bad = c
        .get(s.url(&format!(
            "/v1/jobs/{id}/figures/sample_marginals.svg?task=3"
        )))
        .send()
        .await
        .unwrap();
    assert_eq!(paths(&problem(bad, 422).await), ["?task"]);
    // The same request joins the same job.
    assert_eq!(post_job(&c, &s, &body).await["id"], id.as_str());

    // A list of tasks, one of them unsampled.
    let body = json!({"kind": "activation_samples", "model": model, "samples": 400, "chains": 2,
        "tasks": [{"direction": [1, 0.5, 0], "alpha": 0.5}, {"direction": [0, 0, 1], "alpha": 0.5}]});
    let id = submit(&c, &s, &body).await;
    assert_eq!(wait_job(&c, &s, &id, 120).await["status"], "succeeded");
    let r = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    let tasks = r["tasks"].as_array().unwrap();
    assert_eq!(
        (tasks[0]["status"].as_str(), tasks[1]["status"].as_str()),
        (Some("ok"), Some("unbounded"))
    );
    let npy = c
        .get(s.url(&format!("/v1/jobs/{id}/result?format=npy")))
        .send()
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    assert!(
        std::str::from_utf8(&npy[10..80])
            .unwrap()
            .contains("'shape': (400, 5)")
    );
    let not_sampled = c
        .get(s.url(&format!("/v1/jobs/{id}/figures/sample_costs.png?task=1")))
        .send()
        .await
        .unwrap();
    assert_eq!(paths(&problem(not_sampled, 422).await), ["?task"]);
}

async fn bad_sampler_requests_name_their_field(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let model = post_model(&c, &s, small_model_json()).await;
    let cases = [
        (json!({"direction": [1, 0, 0], "alpha": 0}), vec!["/alpha"]),
        (
            json!({"direction": [0, 0, 0], "alpha": 0.5}),
            vec!["/direction"],
        ),
        (json!({"alpha": 0.5}), vec!["/direction"]),
        (
            json!({"direction": [1, 0, 0], "alpha": 0.5, "tasks": [{"direction": [1, 0, 0], "alpha": 0.5}]}),
            vec!["/direction", "/alpha"],
        ),
        (
            json!({"tasks": [{"direction": [1, 0, 0], "alpha": 0.5}, {"direction": [1, 0, 0], "alpha": 2}]}),
            vec!["/tasks/1/alpha"],
        ),
        (json!({"tasks": []}), vec!["/tasks"]),
        (
            json!({"direction": [1, 0, 0], "alpha": 0.5, "samples": 100_001}),
            vec!["/samples"],
        ),
        (
            json!({"direction": [1, 0, 0], "alpha": 0.5, "chains": 0}),
            vec!["/chains"],
        ),
        (
            json!({"direction": [1, 0, 0], "alpha": 0.5, "walk": "billiards"}),
            vec!["/walk"],
        ),
        (
            json!({"direction": [1, 0, 0], "alpha": 0.5, "thinning": 10_000, "samples": 100_000}),
            vec!["/thinning"],
        ),
        (
            json!({"direction": [1, 0, 0], "alpha": 0.5, "seed": -1}),
            vec!["/seed"],
        ),
        (
            json!({"direction": [1, 0, 0], "alpha": 0.5, "activation_limits": {"nope": [0, 1]}}),
            vec!["/activation_limits/nope"],
        ),
        (
            json!({"direction": [1, 0, 0], "alpha": 0.5, "colour": "red"}),
            vec!["/colour"],
        ),
    ];
    for (extra, expect) in cases {
        let mut body = json!({"kind": "activation_samples", "model": model});
        for (k, v) in extra.as_object().unwrap() {
            body[k] = v.clone();
        }
        let p = problem(send_job(&c, &s, &body).await, 422).await;
        assert_eq!(paths(&p), expect, "{body}: {p}");
    }
}

on_both_backends!(samples_job_over_http, bad_sampler_requests_name_their_field);
