//! Fibre velocities and their Monte Carlo, each checked against an independent
//! computation (plain loops over the raw JSON, hand values, brute force over the
//! documented random streams). Models are read from `../shared/models` relative
//! to the crate root, or from `$MUSCLEFEAS_MODELS`.

#![allow(clippy::needless_range_loop)] // index loops mirror the hand computations

use std::path::PathBuf;

use crate::common;

use musclefeas::control::Control;
use musclefeas::model::{LimbModel, Motion};
use musclefeas::numerics::splitmix as rng;
use musclefeas::velocity::{self, VelocityParams, VelocityResult};
use serde_json::{Value, json};

fn models_dir() -> PathBuf {
    match std::env::var_os("MUSCLEFEAS_MODELS") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/models"),
    }
}

fn raw(name: &str) -> Value {
    let p = models_dir().join(name);
    let text = std::fs::read(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()));
    serde_json::from_slice(&text).unwrap()
}

fn arm() -> (Value, Value, LimbModel, Motion) {
    let (m, t) = (raw("human-arm-17.json"), raw("disc-throw.json"));
    let model = LimbModel::from_value(&m).unwrap();
    let motion = Motion::from_value(&t).unwrap();
    (m, t, model, motion)
}

fn params(v: Value) -> VelocityParams {
    common::velocity_params(v).unwrap()
}

fn run(model: &LimbModel, motion: &Motion, p: &VelocityParams) -> VelocityResult {
    velocity::analyse(model, motion, p, &Control::new()).unwrap()
}

/// Reference vbar[j][k] from the raw JSON with plain loops:
/// -sum_i R[i][j] (deg[k+1][i] - deg[k][i]) pi/180 / (dt l_o[j]).
fn reference_nominal(m: &Value, t: &Value) -> Vec<Vec<f64>> {
    let r = m["moment_arms"].as_array().unwrap();
    let mus = m["muscles"].as_array().unwrap();
    let ang = t["angles_deg"].as_array().unwrap();
    let dt = t["dt"].as_f64().unwrap();
    let f = |v: &Value| v.as_f64().unwrap();
    let mut out = vec![];
    for (j, mu) in mus.iter().enumerate() {
        let lo = f(&mu["optimal_fiber_length"]);
        let mut row = vec![];
        for k in 0..ang.len() - 1 {
            let mut s = 0.0;
            for i in 0..r.len() {
                let d = f(&ang[k + 1][i]) - f(&ang[k][i]);
                s -= f(&r[i][j]) * d * std::f64::consts::PI / 180.0;
            }
            row.push(s / (dt * lo));
        }
        out.push(row);
    }
    out
}

fn toy_model() -> LimbModel {
    LimbModel::from_value(&json!({
        "name": "toy", "dofs": ["q1", "q2"],
        "muscles": [
            {"name": "a", "max_isometric_force": 1.0, "optimal_fiber_length": 0.1},
            {"name": "b", "max_isometric_force": 1.0, "optimal_fiber_length": 0.05}],
        "moment_arms": [[0.02, -0.01], [0.0, 0.03]]
    }))
    .unwrap()
}

#[test]
fn nominal_two_dof_toy_by_hand() {
    // Postures (deg): (0,0) -> (10,0) -> (10,-20), dt = 0.1 s.
    let motion = Motion::from_value(&json!({"name": "toy", "dofs": ["q1", "q2"], "dt": 0.1,
        "angles_deg": [[0, 0], [10, 0], [10, -20]]}))
    .unwrap();
    let res = run(&toy_model(), &motion, &VelocityParams::default());
    let d10 = 10f64.to_radians();
    let d20 = 20f64.to_radians();
    // Interval 0: dtheta = (d10, 0): a: -0.02 d10 / (0.1 * 0.1); b: +0.01 d10 / (0.1 * 0.05).
    // Interval 1: dtheta = (0, -d20): a: 0; b: -0.03 * (-d20) / (0.1 * 0.05).
    let hand = [[-2.0 * d10, 0.0], [2.0 * d10, 6.0 * d20]];
    for j in 0..2 {
        for k in 0..2 {
            assert!(
                (res.nominal[j][k] - hand[j][k]).abs() < 1e-12,
                "{j} {k}: {:?}",
                res.nominal
            );
        }
    }
    assert_eq!(res.time_s, vec![0.05, 0.15000000000000002]);
    // b exceeds 5 L/s lengthening in interval 1 (6 * 0.349 = 2.09? no: check below).
    let peak_b = 6.0 * d20;
    assert_eq!(res.exceeding.is_empty(), peak_b <= 5.0);
}

#[test]
fn nominal_arm_disc_throw_matches_raw_json_loops() {
    let (m, t, model, motion) = arm();
    let res = run(&model, &motion, &VelocityParams::default());
    let reference = reference_nominal(&m, &t);
    assert_eq!(res.nominal.len(), 17);
    assert_eq!(res.time_s.len(), 44);
    for (j, (a, b)) in res.nominal.iter().zip(&reference).enumerate() {
        for k in 0..44 {
            assert!(
                (a[k] - b[k]).abs() <= 1e-12,
                "muscle {j} interval {k}: {} vs {}",
                a[k],
                b[k]
            );
        }
    }
    for k in 0..44 {
        assert!((res.time_s[k] - (k as f64 + 0.5) * 0.01).abs() < 1e-15);
    }
}

#[test]
fn dofs_match_by_name_in_any_order_and_extra_model_dofs_are_held() {
    let (m, t, model, _) = arm();
    // Reverse the motion's columns and drop the wrist: wrist muscles then do not move.
    let dofs: Vec<Value> = t["dofs"].as_array().unwrap()[..4]
        .iter()
        .rev()
        .cloned()
        .collect();
    let angles: Vec<Value> = (t["angles_deg"].as_array().unwrap().iter())
        .map(|r| Value::Array(r.as_array().unwrap()[..4].iter().rev().cloned().collect()))
        .collect();
    let motion =
        Motion::from_value(&json!({"name": "x", "dofs": dofs, "dt": 0.01, "angles_deg": angles}))
            .unwrap();
    let res = run(&model, &motion, &VelocityParams::default());
    let mut t2 = t.clone();
    for row in t2["angles_deg"].as_array_mut().unwrap() {
        row[4] = json!(0.0);
    }
    let reference = reference_nominal(&m, &t2);
    for j in 0..17 {
        for k in 0..44 {
            assert!((res.nominal[j][k] - reference[j][k]).abs() <= 1e-12);
        }
    }
}

#[test]
fn analytic_extremes_bound_monte_carlo() {
    let (m, t, model, motion) = arm();
    let (s, sl) = (0.25, 0.1);
    let p = params(
        json!({"monte_carlo": {"iterations": 20000, "moment_arm_spread": s,
                                          "fiber_length_spread": sl, "seed": 3}}),
    );
    let res = run(&model, &motion, &p);
    let mc = res.monte_carlo.as_ref().unwrap();
    // Independent extremes: every factor at 1 +- spread, from the raw JSON.
    let r = m["moment_arms"].as_array().unwrap();
    let ang = t["angles_deg"].as_array().unwrap();
    let f = |v: &Value| v.as_f64().unwrap();
    for j in 0..17 {
        let lo_j = f(&m["muscles"][j]["optimal_fiber_length"]);
        for k in 0..44 {
            let (mut smin, mut smax) = (0.0, 0.0);
            for i in 0..5 {
                let b =
                    -f(&r[i][j]) * (f(&ang[k + 1][i]) - f(&ang[k][i])).to_radians() / (0.01 * lo_j);
                smin += (b * (1.0 - s)).min(b * (1.0 + s));
                smax += (b * (1.0 - s)).max(b * (1.0 + s));
            }
            let lo = (smin / (1.0 - sl)).min(smin / (1.0 + sl));
            let hi = (smax / (1.0 - sl)).max(smax / (1.0 + sl));
            let c = j * 44 + k;
            let tol = 1e-12 * (1.0 + hi.abs().max(lo.abs()));
            assert!(
                mc.min[c] >= lo - tol && mc.max[c] <= hi + tol,
                "cell {j},{k}"
            );
            for x in [mc.mean[c], mc.p05[c], mc.p95[c]] {
                assert!(x >= mc.min[c] && x <= mc.max[c], "cell {j},{k}");
            }
            assert!(mc.p05[c] <= mc.p95[c]);
        }
    }
}

#[test]
fn monte_carlo_mean_converges_to_nominal() {
    let (_, _, model, motion) = arm();
    let nominal = run(&model, &motion, &VelocityParams::default()).nominal;
    let s: f64 = 0.25;
    let mut worst = vec![];
    for n in [100u64, 10_000, 1_000_000] {
        let p =
            params(json!({"monte_carlo": {"iterations": n, "moment_arm_spread": s, "seed": 11}}));
        let res = run(&model, &motion, &p);
        let mc = res.monte_carlo.unwrap();
        // sd of vbar_jk = s / sqrt(3) * sqrt(sum_i base_ijk^2); with base >= |nominal|
        // parts we bound it by s / sqrt(3) * sum_i |base| <= the analytic half-range / sqrt(3).
        let mut z_max: f64 = 0.0;
        for c in 0..17 * 44 {
            let half = 0.5 * (mc.analytic_max[c] - mc.analytic_min[c]);
            if half > 0.0 {
                let sd_bound = half / 3f64.sqrt();
                let z =
                    (mc.mean[c] - nominal[c / 44][c % 44]).abs() / (sd_bound / (n as f64).sqrt());
                z_max = z_max.max(z);
            }
        }
        // 748 cells: a 5-sigma bound holds with overwhelming probability.
        assert!(z_max < 5.0, "N = {n}: z = {z_max}");
        let err = (0..17 * 44)
            .map(|c| (mc.mean[c] - nominal[c / 44][c % 44]).abs())
            .fold(0.0, f64::max);
        worst.push(err);
    }
    println!("max |mean - nominal| at N = 1e2, 1e4, 1e6: {worst:?}");
    assert!(worst[2] < worst[1] && worst[1] < worst[0], "{worst:?}");
}

#[test]
fn identical_bits_for_one_and_two_threads() {
    let (_, _, model, motion) = arm();
    let p = params(
        json!({"monte_carlo": {"iterations": 50_000, "moment_arm_spread": 0.25,
                                          "fiber_length_spread": 0.2, "seed": 99}}),
    );
    let go = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| run(&model, &motion, &p))
    };
    let (a, b) = (go(1), go(2));
    assert_eq!(a, b);
    // serde_json prints the shortest round-trip decimal: equal text = equal bits.
    assert_eq!(
        serde_json::to_string(&a.to_json(None).unwrap()).unwrap(),
        serde_json::to_string(&b.to_json(None).unwrap()).unwrap()
    );
    let mc = a.monte_carlo.unwrap();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let mc2 = b.monte_carlo.unwrap();
    assert_eq!(bits(&mc.mean), bits(&mc2.mean));
    assert_eq!(bits(&mc.p05), bits(&mc2.p05));
}

#[test]
fn zero_spread_gives_exactly_the_nominal_series() {
    let (_, _, model, motion) = arm();
    let p =
        params(json!({"monte_carlo": {"iterations": 500, "moment_arm_spread": 0.0, "seed": 5}}));
    let res = run(&model, &motion, &p);
    let mc = res.monte_carlo.as_ref().unwrap();
    for j in 0..17 {
        for k in 0..44 {
            let c = j * 44 + k;
            let v = res.nominal[j][k].to_bits();
            for (what, x) in [
                ("min", mc.min[c]),
                ("max", mc.max[c]),
                ("mean", mc.mean[c]),
                ("p05", mc.p05[c]),
                ("p95", mc.p95[c]),
            ] {
                assert_eq!(x.to_bits(), v, "{what} of muscle {j} interval {k}");
            }
        }
    }
}

/// Brute force over the documented streams: draw j m + i is f_ij, draw m n + j is g_j.
fn brute_force_samples(
    res: &VelocityResult,
    model: &LimbModel,
    motion: &Motion,
    n: u64,
    s: f64,
    sl: f64,
    seed: u64,
) -> Vec<Vec<Vec<f64>>> {
    let (m, nm) = (model.n_dofs() as u64, model.n_muscles() as u64);
    let _ = res;
    let mut out = vec![]; // [iteration][muscle][interval]
    for it in 0..n {
        let key = rng::iteration_key(seed, it);
        let mut per = vec![];
        for j in 0..model.n_muscles() {
            let g = if sl > 0.0 {
                1.0 - sl + 2.0 * sl * rng::uniform(key, m * nm + j as u64)
            } else {
                1.0
            };
            let l = model.muscles[j].optimal_fiber_length.unwrap() * g;
            let mut row = vec![];
            for k in 0..motion.n_intervals() {
                let mut v = 0.0;
                for i in 0..model.n_dofs() {
                    let r = model.moment_arms[(i, j)];
                    if r != 0.0 {
                        let f = 1.0 - s + 2.0 * s * rng::uniform(key, j as u64 * m + i as u64);
                        v -= r * f * (motion.angles[k + 1][i] - motion.angles[k][i]).to_radians();
                    }
                }
                row.push(v / (motion.interval_dt(k) * l));
            }
            per.push(row);
        }
        out.push(per);
    }
    out
}

#[test]
fn statistics_match_brute_force_within_stated_bounds() {
    let (_, _, model, motion) = arm();
    let (n, s, sl, seed) = (3001u64, 0.25, 0.15, 42);
    let p = params(
        json!({"monte_carlo": {"iterations": n, "moment_arm_spread": s,
                                          "fiber_length_spread": sl, "seed": seed},
                          "convergence_muscle": "INFRA"}),
    );
    let res = run(&model, &motion, &p);
    let mc = res.monte_carlo.as_ref().unwrap();
    let samples = brute_force_samples(&res, &model, &motion, n, s, sl, seed);
    let rank = |pct: u64| ((pct * n).div_ceil(100) - 1) as usize;
    for j in 0..17 {
        for k in 0..44 {
            let c = j * 44 + k;
            let mut xs: Vec<f64> = samples.iter().map(|it| it[j][k]).collect();
            let mean = xs.iter().sum::<f64>() / n as f64;
            xs.sort_by(f64::total_cmp);
            let tol = 1e-12 * (1.0 + xs[0].abs().max(xs[xs.len() - 1].abs()));
            assert!(
                (mc.min[c] - xs[0]).abs() <= tol && (mc.max[c] - xs[xs.len() - 1]).abs() <= tol
            );
            assert!((mc.mean[c] - mean).abs() <= tol, "mean {j},{k}");
            let b = mc.percentile_error_bound[c] + tol;
            assert!((mc.p05[c] - xs[rank(5)]).abs() <= b, "p05 {j},{k}");
            assert!((mc.p95[c] - xs[rank(95)]).abs() <= b, "p95 {j},{k}");
        }
        // Peaks and exceedance counts.
        let peaks: Vec<f64> = samples
            .iter()
            .map(|it| it[j].iter().copied().fold(f64::NEG_INFINITY, f64::max))
            .collect();
        let lows: Vec<f64> = samples
            .iter()
            .map(|it| it[j].iter().copied().fold(f64::INFINITY, f64::min))
            .collect();
        let pl = &mc.peak_lengthening[j];
        let mean_peak = peaks.iter().sum::<f64>() / n as f64;
        assert!((pl.mean - mean_peak).abs() < 1e-9 * (1.0 + mean_peak.abs()));
        assert_eq!(pl.histogram.counts.iter().sum::<u64>(), n);
        let exceed = (0..n as usize)
            .filter(|&t| peaks[t] > 5.0 || lows[t] < -5.0)
            .count() as u64;
        assert_eq!(mc.exceed_count[j], exceed, "muscle {j}");
    }
    // Convergence on INFRA (index 8): brute-force running mean, for the peak
    // lengthening (here) and the peak shortening (below, INFRA's sign).
    let j = 8;
    let peaks: Vec<f64> = samples
        .iter()
        .map(|it| it[j].iter().copied().fold(f64::NEG_INFINITY, f64::max))
        .collect();
    let lows: Vec<f64> = samples
        .iter()
        .map(|it| it[j].iter().copied().fold(f64::INFINITY, f64::min))
        .collect();
    let p2 = params(
        json!({"monte_carlo": {"iterations": n, "moment_arm_spread": s,
                                          "fiber_length_spread": sl, "seed": seed},
                          "convergence_quantity": "peak_shortening"}),
    );
    let res2 = run(&model, &motion, &p2);
    let c2 = &res2.monte_carlo.as_ref().unwrap().convergence;
    assert_eq!(c2.muscle, 8, "INFRA has the largest nominal shortening");
    assert_eq!(
        c2.iterations_to_converge,
        Some(brute_convergence(&lows) as u64)
    );
    let total_low = lows.iter().sum::<f64>() / n as f64;
    assert!((c2.final_mean - total_low).abs() < 1e-9);
    let total: f64 = peaks.iter().sum::<f64>() / n as f64;
    let mut sum = 0.0;
    let mut last_bad = 0;
    for (t, x) in peaks.iter().enumerate() {
        sum += x;
        if (sum / (t + 1) as f64 - total).abs() > 0.02 * total.abs() {
            last_bad = t + 1;
        }
    }
    let c = &mc.convergence;
    assert_eq!(c.muscle, 8);
    assert_eq!(c.iterations_to_converge, Some(last_bad as u64 + 1));
    println!(
        "INFRA running mean within 2% after {} iterations (final mean {:.3} L/s)",
        last_bad + 1,
        total
    );
}

/// Smallest t with |M(t') - M(N)| <= 2% |M(N)| for all t' >= t (1-based).
fn brute_convergence(x: &[f64]) -> usize {
    let total = x.iter().sum::<f64>() / x.len() as f64;
    let mut sum = 0.0;
    let mut last_bad = 0;
    for (t, v) in x.iter().enumerate() {
        sum += v;
        if (sum / (t + 1) as f64 - total).abs() > 0.02 * total.abs() {
            last_bad = t + 1;
        }
    }
    last_bad + 1
}

#[test]
fn disc_throw_exceedances_and_monte_carlo_band() {
    let (_, _, model, motion) = arm();
    let p = params(
        json!({"monte_carlo": {"iterations": 100_000, "moment_arm_spread": 0.25, "seed": 1}}),
    );
    let res = run(&model, &motion, &p);
    let mc = res.monte_carlo.as_ref().unwrap();
    println!("muscles exceeding 5 fibre lengths/s nominally (ILLUSTRATIVE motion), largest first:");
    for e in &res.exceeding {
        let j = e.muscle;
        let c = j * 44 + e.interval;
        println!(
            "  {:8} peak {:+7.2} L/s at t = {:.3} s (interval {:2}); MC at that interval: min {:+7.2} p05 {:+7.2} mean {:+7.2} p95 {:+7.2} max {:+7.2}; exceeds in {:5.1}% of iterations",
            model.muscles[j].name,
            e.peak,
            e.time_s,
            e.interval,
            mc.min[c],
            mc.p05[c],
            mc.mean[c],
            mc.p95[c],
            mc.max[c],
            100.0 * mc.exceed_count[j] as f64 / 100_000.0
        );
    }
    assert!(res.exceeding.len() >= 2, "several muscles exceed");
    assert_eq!(model.muscles[res.exceeding[0].muscle].name, "INFRA");
    // With the physical sign INFRA's peak is shortening (the paper's "lengthening",
    // its label being reversed); the default convergence muscle is the one with the
    // largest physical lengthening, computed here from the raw JSON.
    assert!(res.exceeding[0].peak < 0.0);
    let (m, t) = (raw("human-arm-17.json"), raw("disc-throw.json"));
    let reference = reference_nominal(&m, &t);
    let longest = (0..17)
        .max_by(|&a, &b| {
            let pa = reference[a].iter().copied().fold(f64::MIN, f64::max);
            let pb = reference[b].iter().copied().fold(f64::MIN, f64::max);
            pa.total_cmp(&pb)
        })
        .unwrap();
    assert_eq!(mc.convergence.muscle, longest);
    println!(
        "convergence: {} (largest lengthening) within 2% after {:?} iterations",
        model.muscles[longest].name, mc.convergence.iterations_to_converge
    );
    // The paper's test, in its labelling: INFRA's peak (physical) shortening.
    let p = params(
        json!({"monte_carlo": {"iterations": 10_000, "moment_arm_spread": 0.25, "seed": 1},
                          "convergence_quantity": "peak_shortening"}),
    );
    let c = run(&model, &motion, &p).monte_carlo.unwrap().convergence;
    assert_eq!(model.muscles[c.muscle].name, "INFRA");
    println!(
        "paper's test: INFRA running mean of peak shortening within 2% after {:?} iterations (paper: 12), final mean {:.3} L/s",
        c.iterations_to_converge, c.final_mean
    );
}

#[test]
fn narrowing_to_muscles() {
    let (_, _, model, motion) = arm();
    let p = params(json!({"monte_carlo": {"iterations": 100}}));
    let res = run(&model, &motion, &p);
    let names = vec!["INFRA".to_string(), "BIC".to_string()];
    let v = res.to_json(Some(&names)).unwrap();
    assert_eq!(v["muscles"], json!(["INFRA", "BIC"]));
    assert_eq!(v["nominal"].as_object().unwrap().len(), 2);
    assert_eq!(v["monte_carlo"].as_object().unwrap().len(), 2);
    assert!(
        v["exceeding"]
            .as_array()
            .unwrap()
            .iter()
            .all(|e| e["muscle"] == "INFRA" || e["muscle"] == "BIC")
    );
    for key in ["min", "max", "mean", "p05", "p95"] {
        assert_eq!(v["monte_carlo"]["INFRA"][key].as_array().unwrap().len(), 44);
    }
    let err = res.to_json(Some(&["NOPE".to_string()])).unwrap_err();
    assert_eq!(err.0, vec!["NOPE".to_string()]);
    let full = res.to_json(None).unwrap();
    assert!(
        full["sign_convention"]
            .as_str()
            .unwrap()
            .contains("reversed")
    );
    assert_eq!(full["exceeding"][0]["muscle"], "INFRA");
}

const MOT_DEG: &str = "toy-motion\nversion=1\nnRows=3\nnColumns=3\ninDegrees=yes\nendheader\ntime\tq2\tq1\n0.0\t0\t0\n0.1\t0\t10\n0.3\t-20\t10\n";

#[test]
fn opensim_mot_in_degrees_and_radians() {
    let model = toy_model();
    let d10 = 10f64.to_radians();
    let d20 = 20f64.to_radians();
    let rad = format!(
        "toy-motion\nnRows=3\ninDegrees=no\nendheader\ntime q1 q2\n0.0 0 0\n0.1 {d10} 0\n0.3 {d10} {}\n",
        -d20
    );
    for text in [MOT_DEG.to_string(), rad] {
        let motion = Motion::from_opensim(&text).unwrap();
        assert_eq!(motion.name, "toy-motion");
        let res = run(&model, &motion, &VelocityParams::default());
        // Non-uniform times: dt = 0.1 then 0.2 s.
        let hand = [[-2.0 * d10, 0.0], [2.0 * d10, 3.0 * d20]];
        for j in 0..2 {
            for k in 0..2 {
                assert!(
                    (res.nominal[j][k] - hand[j][k]).abs() < 1e-12,
                    "{text}: {:?}",
                    res.nominal
                );
            }
        }
        assert!((res.time_s[1] - 0.2).abs() < 1e-15);
        // from_bytes detects the format too.
        assert_eq!(Motion::from_bytes(text.as_bytes()).unwrap(), motion);
    }
}

#[test]
fn clear_errors() {
    let model = toy_model();
    let paths = |e: musclefeas::model::Invalid| {
        e.0.into_iter()
            .map(|e| (e.path, e.message))
            .collect::<Vec<_>>()
    };
    // No column of the motion is a model dof.
    let motion = Motion::from_value(&json!({"name": "x", "dofs": ["wrist", "elbow"], "dt": 0.1,
        "angles_deg": [[0, 0], [1, 1]]}))
    .unwrap();
    let Err(velocity::VelocityError::Invalid(e)) =
        velocity::analyse(&model, &motion, &VelocityParams::default(), &Control::new())
    else {
        panic!()
    };
    let p = paths(e);
    assert_eq!(p[0].0, "/dofs");
    assert!(
        p[0].1.contains("wrist, elbow") && p[0].1.contains("q1, q2"),
        "{p:?}"
    );
    // One posture.
    let e =
        Motion::from_value(&json!({"name": "x", "dofs": ["q1"], "dt": 0.1, "angles_deg": [[0]]}))
            .unwrap_err();
    let p = paths(e);
    assert_eq!(p[0].0, "/angles_deg");
    assert!(p[0].1.contains("at least 2 postures"));
    let e = Motion::from_opensim("x\ninDegrees=yes\nendheader\ntime\tq1\n0\t1\n").unwrap_err();
    assert!(paths(e)[0].1.contains("at least 2 postures"));
    // Non-increasing times.
    let e = Motion::from_value(
        &json!({"name": "x", "dofs": ["q1"], "times": [0, 0.1, 0.05],
        "angles_deg": [[0], [1], [2]]}),
    )
    .unwrap_err();
    let p = paths(e);
    assert_eq!(p[0].0, "/times/2");
    assert!(p[0].1.contains("strictly increasing"));
    let e = Motion::from_opensim("x\ninDegrees=yes\nendheader\ntime\tq1\n0\t1\n0.1\t2\n0.1\t3\n")
        .unwrap_err();
    assert_eq!(paths(e)[0].0, "line 7, column time");
    // Missing fibre length.
    let no_lo = LimbModel::from_value(&json!({"name": "t", "dofs": ["q1"],
        "muscles": [{"name": "a", "max_isometric_force": 1.0, "optimal_fiber_length": 0.1},
                    {"name": "b", "max_isometric_force": 1.0}],
        "moment_arms": [[0.01, 0.02]]}))
    .unwrap();
    let motion = Motion::from_value(
        &json!({"name": "x", "dofs": ["q1"], "dt": 0.1, "angles_deg": [[0], [1]]}),
    )
    .unwrap();
    let Err(velocity::VelocityError::Invalid(e)) =
        velocity::analyse(&no_lo, &motion, &VelocityParams::default(), &Control::new())
    else {
        panic!()
    };
    assert_eq!(paths(e)[0].0, "/muscles/1/optimal_fiber_length");
    // Bad parameters: every fault, each at its path.
    let e = common::velocity_params(json!({"threshold": -1, "monte_carlo": {"iterations": 0,
        "moment_arm_spread": 1.0, "seed": -3, "spread": 2}}))
    .unwrap_err();
    let p: Vec<String> = paths(e).into_iter().map(|x| x.0).collect();
    for want in [
        "/threshold",
        "/monte_carlo/iterations",
        "/monte_carlo/moment_arm_spread",
        "/monte_carlo/seed",
        "/monte_carlo/spread",
    ] {
        assert!(p.contains(&want.to_string()), "{want} not in {p:?}");
    }
    // Unknown convergence muscle.
    let p = params(json!({"monte_carlo": {"iterations": 10}, "convergence_muscle": "zz"}));
    let Err(velocity::VelocityError::Invalid(e)) =
        velocity::analyse(&model, &motion_toy(), &p, &Control::new())
    else {
        panic!()
    };
    assert_eq!(paths(e)[0].0, "/convergence_muscle");
}

fn motion_toy() -> Motion {
    Motion::from_opensim(MOT_DEG).unwrap()
}

#[test]
fn canonical_params_fill_defaults() {
    let a = params(json!({"monte_carlo": {}}));
    let b = params(
        json!({"threshold": 5, "monte_carlo": {"iterations": 1000, "moment_arm_spread": 0.25,
                                                         "fiber_length_spread": 0, "seed": 0}}),
    );
    assert_eq!(a.canonical(), b.canonical());
    assert_ne!(params(json!({})).canonical(), a.canonical());
}

#[test]
fn posture_dependent_moment_arms_use_interval_means() {
    let model = toy_model();
    // One dof q1 driven; per-posture arms for muscle a only: 0.02, 0.04, 0.00.
    let motion = Motion::from_value(&json!({"name": "x", "dofs": ["q1"], "dt": 0.1,
        "angles_deg": [[0], [10], [30]], "muscles": ["a"],
        "moment_arms": [[[0.02]], [[0.04]], [[0.0]]]}))
    .unwrap();
    let res = run(&model, &motion, &VelocityParams::default());
    let (d10, d20) = (10f64.to_radians(), 20f64.to_radians());
    let hand_a = [-0.03 * d10 / (0.1 * 0.1), -0.02 * d20 / (0.1 * 0.1)];
    let hand_b = [0.01 * d10 / (0.1 * 0.05), 0.01 * d20 / (0.1 * 0.05)]; // model's constant -0.01
    for k in 0..2 {
        assert!((res.nominal[0][k] - hand_a[k]).abs() < 1e-12);
        assert!((res.nominal[1][k] - hand_b[k]).abs() < 1e-12);
    }
    // A muscle of the motion's moment arms that the model lacks is ignored and
    // reported; the model's muscles keep their constant moment arms.
    let extra = Motion::from_value(&json!({"name": "x", "dofs": ["q1"], "dt": 0.1,
        "angles_deg": [[0], [10]], "muscles": ["zz", "a"], "moment_arms": [[[0.02, 0.01]], [[0.04, 0.03]]]}))
    .unwrap();
    let bound = extra.bind(&model).unwrap();
    let arms = bound.columns.moment_arms.as_ref().unwrap();
    assert_eq!(arms.ignored, ["zz"]);
    assert_eq!(arms.posture_dependent(), ["a"]);
    assert_eq!(arms.constant(), ["b"]);
    assert!(bound.posture_dependent(0) && !bound.posture_dependent(1));
    assert_eq!(bound.moment_arm(0, 0, 0), 0.02);
}

#[test]
fn cancellation_stops_the_monte_carlo() {
    let (_, _, model, motion) = arm();
    let p = params(json!({"monte_carlo": {"iterations": 10_000_000}}));
    let control = Control::new();
    control.cancel();
    let r = velocity::analyse(&model, &motion, &p, &control);
    assert!(matches!(r, Err(velocity::VelocityError::Cancelled(_))));
}

#[test]
fn parsers_and_analysis_never_panic_on_damaged_input() {
    let model = toy_model();
    let json_motion = serde_json::to_vec(
        &json!({"name": "x", "dofs": ["q1", "q2"], "times": [0, 0.1, 0.3],
        "angles_deg": [[0, 0], [10, 0], [10, -20]], "muscles": ["a"],
        "moment_arms": [[[0.02], [0.0]], [[0.04], [0.01]], [[0.0], [0.0]]]}),
    )
    .unwrap();
    let inputs = [MOT_DEG.as_bytes().to_vec(), json_motion];
    let p = params(json!({"monte_carlo": {"iterations": 20, "fiber_length_spread": 0.5}}));
    let mut state: u64 = 12345;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 33) as usize
    };
    for input in &inputs {
        let mut cases: Vec<Vec<u8>> = (0..input.len()).map(|n| input[..n].to_vec()).collect();
        for _ in 0..400 {
            let mut m = input.clone();
            let at = next() % m.len();
            let alphabet = b"0123456789.-e\t\n ,[]{}\"xyz=nan";
            m[at] = alphabet[next() % alphabet.len()];
            cases.push(m);
        }
        for case in cases {
            if let Ok(motion) = Motion::from_bytes(&case) {
                // Any outcome but a panic is fine.
                let _ = velocity::analyse(&model, &motion, &p, &Control::new());
            }
        }
    }
    assert!(velocity::narrow_json(&json!(3), &["a".to_string()]).is_err());
}

#[test]
fn opensim_muscle_analysis_moment_arms() {
    let model = toy_model();
    // MOT_DEG: columns q2, q1; times 0, 0.1, 0.3; q1: 0 -> 10 -> 10, q2: 0 -> 0 -> -20 (deg).
    let mut motion = Motion::from_opensim(MOT_DEG).unwrap();
    let q1 = "ma\nversion=1\nnRows=3\nnColumns=3\ninDegrees=no\nendheader\ntime\tb\ta\n0\t-0.01\t0.02\n0.1\t-0.03\t0.04\n0.3\t0\t0\n";
    let q2 = "ma\ninDegrees=no\nendheader\ntime\ta\tb\n0\t0\t0.03\n0.1\t0\t0.05\n0.3\t0\t0.01\n";
    motion
        .attach_opensim_moment_arms(&[("q1".into(), q1.into()), ("q2".into(), q2.into())])
        .unwrap();
    let res = run(&model, &motion, &VelocityParams::default());
    let (d10, d20) = (10f64.to_radians(), 20f64.to_radians());
    // Interval 0 (dt 0.1): a: -mean(0.02, 0.04) d10 / (0.1 0.1); b: -mean(-0.01, -0.03) d10 / (0.1 0.05).
    // Interval 1 (dt 0.2): q2 moves -d20: a: 0; b: -mean(0.05, 0.01) (-d20) / (0.2 0.05).
    let hand = [
        [-0.03 * d10 / 0.01, 0.0],
        [0.02 * d10 / 0.005, 0.03 * d20 / 0.01],
    ];
    for j in 0..2 {
        for k in 0..2 {
            assert!(
                (res.nominal[j][k] - hand[j][k]).abs() < 1e-12,
                "{:?}",
                res.nominal
            );
        }
    }
    // A missing coordinate and a time mismatch are named.
    let mut m2 = Motion::from_opensim(MOT_DEG).unwrap();
    let e = m2
        .attach_opensim_moment_arms(&[("q1".into(), q1.into())])
        .unwrap_err();
    assert_eq!(e.0[0].path, "moment_arm_files/q2");
    let bad = q2.replace("0.3\t", "0.31\t");
    let e = m2
        .attach_opensim_moment_arms(&[("q1".into(), q1.into()), ("q2".into(), bad)])
        .unwrap_err();
    assert_eq!(e.0[0].path, "moment_arm_files/q2");
    assert!(e.0[0].message.contains("time"), "{:?}", e.0);
}

/// A motion with more columns than the model has dofs: the extra columns are
/// ignored, the missing dof is held still, both are reported, and a
/// translational dof's values are metres although the file says inDegrees=yes.
/// Reference: the hand formula vbar = -sum_i r_i dq_i / (dt l_o).
#[test]
fn superset_columns_and_translational_dofs() {
    let model = LimbModel::from_value(&json!({
        "name": "slide", "dofs": ["knee", "pelvis_tx", "ankle"],
        "dof_kinds": ["rotational", "translational", "rotational"],
        "muscles": [{"name": "a", "max_isometric_force": 1.0, "optimal_fiber_length": 0.1}],
        "moment_arms": [[0.02], [0.5], [0.01]]
    }))
    .unwrap();
    let text = "walk\ninDegrees=yes\nendheader\ntime\tpelvis_tilt\tpelvis_tx\tknee\n0\t5\t0.5\t10\n0.1\t7\t0.6\t16\n";
    let motion = Motion::from_opensim(text).unwrap();
    let res = run(&model, &motion, &VelocityParams::default());
    let want = -(0.02 * 6f64.to_radians() + 0.5 * 0.1) / (0.1 * 0.1);
    assert!(
        (res.nominal[0][0] - want).abs() < 1e-12 * want.abs(),
        "{:?} vs {want}",
        res.nominal
    );
    assert_eq!(res.columns.used, ["pelvis_tx", "knee"]);
    assert_eq!(res.columns.ignored, ["pelvis_tilt"]);
    assert_eq!(res.columns.missing, ["ankle"]);
    let j = res.to_json(None).unwrap();
    assert_eq!(j["motion_columns"]["ignored"], json!(["pelvis_tilt"]));
}
