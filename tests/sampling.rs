//! The activation sampler against independent computations: exact-reference
//! rejection sampling on a small 3-D set, the LP bounds and the torque equality on
//! the cats, chain diagnostics, reproducibility across thread counts, and the
//! `activation_samples` job over real HTTP on both backends.

#[macro_use]
mod common;

use common::*;
use musclefeas::control::Control;
use musclefeas::feasibility::{ActivationLimits, ForceProblem};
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
        walk: Walk::HitAndRun,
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

fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let syy: f64 = y.iter().map(|b| (b - my).powi(2)).sum();
    sxy / (sxx * syy).sqrt()
}

#[test]
fn small_set_marginals_and_correlations_match_rejection_sampling() {
    let p = small_problem();
    let d = Vector3::new(1.0, 0.5, 0.0).normalize();
    for walk in [Walk::HitAndRun, Walk::Coordinate] {
        let s = sample_task(
            &p,
            0,
            &d,
            0.6,
            &SamplerSpec {
                walk,
                ..spec(20_000, 10)
            },
            &Control::new(),
        )
        .unwrap();
        assert_eq!((s.status, s.dimension), (Status::Ok, 3));
        let b = s.target(&p).unwrap();
        let reference = rejection_reference(&p, &b, 200_000);
        let summary = musclefeas::sampling::report::task_json(&p, &s, 40);
        for j in 0..5 {
            let mine: Vec<f64> = s.samples.iter().skip(j).step_by(5).copied().collect();
            let theirs: Vec<f64> = reference.iter().map(|r| r[j]).collect();
            // KS at level 0.001 with the chain's effective size: c(0.001) = 1.949, so
            // D_crit = 1.949 sqrt(1/ESS + 1/200,000), about 0.02 at ESS 10,000; a
            // CDF error of 0.04 exceeds it with power above 0.99.
            let n_eff = summary["ess"][j].as_f64().unwrap();
            assert!(n_eff > 2_000.0, "{walk:?} m{}: ESS {n_eff}", j + 1);
            let m = theirs.len() as f64;
            let crit = 1.949 * (1.0 / n_eff + 1.0 / m).sqrt();
            let dks = ks(mine.clone(), theirs);
            assert!(dks < crit, "{walk:?} m{}: KS {dks} >= {crit}", j + 1);
            // Correlations within 5 Monte Carlo SEs, (1 - r^2) / sqrt(ESS).
            for k in 0..j {
                let other: Vec<f64> = s.samples.iter().skip(k).step_by(5).copied().collect();
                let r_ref = pearson(
                    &reference.iter().map(|r| r[j]).collect::<Vec<_>>(),
                    &reference.iter().map(|r| r[k]).collect::<Vec<_>>(),
                );
                let r_mine = summary["correlation"][j][k].as_f64().unwrap();
                assert!((pearson(&mine, &other) - r_mine).abs() < 1e-9);
                let se = (1.0 - r_ref * r_ref) / n_eff.sqrt() + (1.0 - r_ref * r_ref) / m.sqrt();
                assert!(
                    (r_mine - r_ref).abs() < 5.0 * se,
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
    assert_eq!(s.status, Status::Point, "{:?}", s.reason);
    assert_eq!(s.n_samples(), 0);
    let lp = s.lp.as_ref().unwrap();
    for j in 0..5 {
        assert!((s.start[j] - lp.lower[j]).abs() < 1e-6 && (s.start[j] - lp.upper[j]).abs() < 1e-6);
    }
    // J_v^T d = 0.
    let s = sample_task(&p, 0, &Vector3::z(), 0.5, &spec(100, 1), &Control::new()).unwrap();
    assert_eq!(s.status, Status::Unbounded);
    // Floors of 0.9 make even zero force impossible (row 1 of A a is at least 0.57).
    p.lower = vec![0.9; 5];
    let s = sample_task(&p, 0, &d, 0.5, &spec(100, 1), &Control::new()).unwrap();
    assert_eq!(s.status, Status::Empty);
    assert!(s.reason.unwrap().contains("zero force"));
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
            walk: Walk::HitAndRun,
        };
        let s = sample_task(&p, 0, &d, 0.7, &spec, &Control::new()).unwrap();
        assert_eq!((s.status, s.dimension), (Status::Ok, 24), "{file}");
        let residual = max_residual(&p, &s);
        assert!(residual <= 1e-9, "{file}: torque residual {residual:e}");
        let lp = s.lp.as_ref().unwrap();
        for row in s.samples.chunks_exact(31) {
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
    // min 0.36, median 0.54 of the LP range; 1.0 for muscles reaching both limits).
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
    assert_eq!(one.samples.len(), 2_000 * 31);
    assert!(
        one.samples
            .iter()
            .zip(&two.samples)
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
    assert_ne!(one.samples[..31], other.samples[..31]);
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
    assert_eq!(r["provenance"]["params"]["walk"], "hit_and_run");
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
    let csv = c
        .get(s.url(&format!("/v1/jobs/{id}/result?format=csv&muscles=m2")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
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
    let id = post_job(&c, &s, &body).await["id"]
        .as_str()
        .unwrap()
        .to_string();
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
