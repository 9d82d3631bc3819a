//! `motion_feasibility` with `samples` over real HTTP: uniform samples of
//! each feasible frame's activation set {a in [lo, hi] : A_k a = tau_k},
//! summarised per frame and muscle. Checked against a closed form (a frame
//! whose set is a rectangle, uniform marginals), against each frame's
//! equations (A_k mean = tau_k, the mean of points that all satisfy them)
//! and ranges, and for reproducibility (same seed, same bytes; a frame's
//! numbers do not depend on which other frames were asked).

use crate::common;
use crate::motion_feasibility::{POSTURES, leg, post_doc, posture, synthetic_motion};

use common::*;
use nalgebra::{DMatrix, DVector};
use serde_json::{Value, json};

/// One dof, three muscles of 1,000 N with moment arms 0.01, -0.01 and 0 m:
/// A = [10, -10, 0] N m. For tau = 10 c (0 <= c <= 1) the set is the
/// rectangle a1 - a2 = c, a1 in [c, 1], a3 in [0, 1], whose uniform law has
/// uniform marginals: a1 on [c, 1], a2 on [0, 1 - c], a3 on [0, 1].
fn rectangle_model() -> Vec<u8> {
    let muscle = |name: &str| json!({"name": name, "max_isometric_force": 1000.0, "optimal_fiber_length": 0.02});
    serde_json::to_vec(&json!({
        "name": "rectangle",
        "dofs": ["knee"],
        "muscles": [muscle("flexor"), muscle("extensor"), muscle("idle")],
        "moment_arms": [[0.01, -0.01, 0.0]],
        "posture_deg": [0.0],
        "endpoint_jacobian": [[0.1], [0.0], [0.0], [0.0], [0.0], [0.0]],
    }))
    .unwrap()
}

/// The rectangle's tau per frame (t = 0, 0.05, ..., 0.2 s): 2, 3, 4, 8, 12
/// N m; the last is beyond 10 N m (infeasible).
const RECTANGLE_TAU: [f64; 5] = [2.0, 3.0, 4.0, 8.0, 12.0];

/// The closed form: uniform marginals on [lo, hi] have mean (lo + hi) / 2
/// and quantile lo + q (hi - lo). With 8,000 samples of independent-looking
/// chains (the reported ESS is checked to be >= 2,000) the Monte Carlo
/// standard error of a mean or 5-95 % quantile is below 0.6 / sqrt(12 x
/// 2,000) = 0.004 and 0.6 sqrt(0.05 x 0.95 / 2,000) = 0.003: the tolerance
/// 0.02 is 5 of them.
#[tokio::test]
async fn a_rectangle_frame_has_uniform_marginals() {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, rectangle_model()).await;
    let angles: Vec<Vec<f64>> = (0..RECTANGLE_TAU.len()).map(|_| vec![0.0]).collect();
    let motion = post_doc(
        &c,
        &s,
        "/v1/motions",
        &json!({"name": "still", "dofs": ["knee"], "dt": 0.05, "angles_deg": angles}),
    )
    .await;
    let times: Vec<f64> = (0..RECTANGLE_TAU.len()).map(|k| 0.05 * k as f64).collect();
    let rows: Vec<Vec<f64>> = RECTANGLE_TAU.iter().map(|&t| vec![t]).collect();
    let task = post_doc(
        &c,
        &s,
        "/v1/tasks",
        &json!({"name": "steps", "times": times, "dofs": ["knee"], "generalized_forces": rows}),
    )
    .await;
    let id = submit(
        &c,
        &s,
        &json!({"kind": "motion_feasibility", "model": model, "motion": motion, "task": task,
                "samples": {"samples": 8000, "chains": 4, "thinning": 10, "burn_in": 200, "seed": 7}}),
    )
    .await;
    let job = wait_job(&c, &s, &id, 120).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let res = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    let sm = &res["samples"];
    for (k, &tau) in RECTANGLE_TAU.iter().enumerate() {
        let cap = tau / 10.0;
        if cap > 1.0 {
            assert!(
                sm["status"][k].is_null() && sm["mean"][0][k].is_null(),
                "{sm}"
            );
            assert_eq!(sm["n_samples"][k], 0);
            continue;
        }
        assert_eq!(sm["status"][k], "ok", "frame {k}");
        assert_eq!(sm["dimension"][k], 2, "frame {k}");
        assert_eq!(sm["n_samples"][k], 8000);
        assert!(num(&sm["max_residual"][k]) < 1e-8);
        let ranges = [(cap, 1.0), (0.0, 1.0 - cap), (0.0, 1.0)];
        for (j, (lo, hi)) in ranges.into_iter().enumerate() {
            let at = format!("frame {k}, muscle {j}");
            assert!(num(&sm["ess"][j][k]) >= 2000.0, "{at}: {sm}");
            assert!((num(&sm["rhat"][j][k]) - 1.0).abs() < 0.01, "{at}");
            let want = [("mean", 0.5), ("p05", 0.05), ("p50", 0.5), ("p95", 0.95)];
            for (key, q) in want {
                let (got, expect) = (num(&sm[key][j][k]), lo + q * (hi - lo));
                assert!((got - expect).abs() < 0.02, "{at}: {key} {got} vs {expect}");
            }
        }
    }
}

/// The table carries the summaries per muscle (NaN where the frame is not
/// sampled); the band figure draws them; with the same seed another server
/// gives the same bytes, and a job over a subset of the frames gives those
/// frames' numbers bit for bit; another seed gives other numbers.
#[tokio::test]
async fn leg_frames_satisfy_their_equations_and_ranges_and_reproduce() {
    let (s, s2) = (
        Server::start(&["--workers", "1"]),
        Server::start(&["--workers", "1"]),
    );
    let c = client();
    let mut ids = vec![];
    for server in [&s, &s2] {
        ids.push((
            post_model(&c, server, demo_model()).await,
            post_doc(&c, server, "/v1/motions", &synthetic_motion()).await,
            post_doc(&c, server, "/v1/tasks", &growing()).await,
        ));
    }
    let job = |(model, motion, task): &(String, String, String), frames: Value, seed: u64| {
        json!({"kind": "motion_feasibility", "model": model, "motion": motion, "task": task,
               "frames": frames, "samples": {"samples": 2000, "seed": seed, "thinning": 50}})
    };
    let (id, res) = run(&c, &s, job(&ids[0], json!({"every": 1}), 3)).await;
    let sm = &res["samples"];
    let (r0, f0, _, muscles) = leg();
    let n = muscles.len();
    let (mut sampled, mut skipped) = (0, 0);
    for k in 0..POSTURES {
        if res["status"][k] != "feasible" {
            assert!(sm["status"][k].is_null() && sm["mean"][0][k].is_null());
            skipped += 1;
            continue;
        }
        assert_eq!(sm["status"][k], "ok", "frame {k}");
        sampled += 1;
        let (r, scale, _) = posture(k, &r0);
        let strengths: Vec<f64> = (0..n).map(|j| f0[j] * scale[j]).collect();
        let a = &r * DMatrix::from_diagonal(&DVector::from_vec(strengths));
        let tau = DVector::from_fn(a.nrows(), |i, _| num(&res["tau"][i][k]));
        // Every sample satisfies A_k a = tau_k, so their mean does.
        let mean = DVector::from_fn(n, |j, _| num(&sm["mean"][j][k]));
        let miss = (&a * &mean - &tau).amax();
        assert!(miss < 1e-8 * (1.0 + tau.amax()), "frame {k}: {miss}");
        assert!(num(&sm["max_residual"][k]) < 1e-8 * (1.0 + tau.amax()));
        for j in 0..n {
            let (l, u) = (num(&res["lower"][j][k]), num(&res["upper"][j][k]));
            let q: Vec<f64> = ["p05", "p50", "p95"]
                .iter()
                .map(|key| num(&sm[key][j][k]))
                .collect();
            let m = num(&sm["mean"][j][k]);
            for v in q.iter().chain([&m]) {
                assert!(
                    l - 1e-9 <= *v && *v <= u + 1e-9,
                    "frame {k} muscle {j}: {v} outside [{l}, {u}]"
                );
            }
            assert!(q[0] <= q[1] && q[1] <= q[2], "frame {k} muscle {j}: {q:?}");
        }
    }
    assert!(
        sampled >= 3 && skipped >= 2,
        "{sampled} sampled, {skipped} not"
    );
    // Same request on another server: the same bytes.
    let (_, again) = run(&c, &s2, job(&ids[1], json!({"every": 1}), 3)).await;
    assert_eq!(
        serde_json::to_string(&again["samples"]).unwrap(),
        serde_json::to_string(sm).unwrap()
    );
    // A subset of the frames: those frames' numbers, bit for bit.
    let (_, part) = run(&c, &s, job(&ids[0], json!({"from": 0.1, "to": 0.3}), 3)).await;
    let postures: Vec<usize> = serde_json::from_value(part["frames"].clone()).unwrap();
    assert!(postures.len() >= 3 && postures[0] > 0, "{postures:?}");
    for key in ["mean", "p05", "p50", "p95", "rhat", "ess"] {
        for j in 0..n {
            for (i, &k) in postures.iter().enumerate() {
                assert_eq!(part["samples"][key][j][i], sm[key][j][k], "{key} {j} {k}");
            }
        }
    }
    // Another seed: other samples.
    let (_, other) = run(&c, &s, job(&ids[0], json!({"every": 1}), 4)).await;
    assert_ne!(other["samples"]["mean"], sm["mean"]);
    // The table: the summaries per muscle, NaN where not sampled.
    let text = get_text(&c, s.url(&format!("/v1/jobs/{id}/result?format=csv"))).await;
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "samples_p50_flexor")
        .unwrap_or_else(|| panic!("{header:?}"));
    for (k, line) in text.lines().skip(1).enumerate() {
        let v: f64 = line
            .split(',')
            .nth(col)
            .unwrap()
            .parse()
            .unwrap_or(f64::NAN);
        match sm["p50"][0][k].as_f64() {
            Some(want) => assert!((v - want).abs() <= 1e-12 * want.abs().max(1.0)),
            None => assert!(v.is_nan(), "{line}"),
        }
    }
    // The band figure draws the samples' band and median.
    let svg = get_text(
        &c,
        s.url(&format!(
            "/v1/jobs/{id}/figures/activation_ranges.svg?muscles=flexor"
        )),
    )
    .await;
    assert!(svg.contains("#6baed6") && svg.contains("median"), "{svg}");
}

/// Runs a job to success; its id and result.
async fn run(c: &reqwest::Client, server: &Server, body: Value) -> (String, Value) {
    let id = submit(c, server, &body).await;
    let job = wait_job(c, server, &id, 300).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let bytes = (c
        .get(server.url(&format!("/v1/jobs/{id}/result")))
        .send()
        .await)
        .unwrap()
        .bytes()
        .await
        .unwrap();
    (id, serde_json::from_slice::<Value>(&bytes).unwrap())
}

/// The task of tests/motion_feasibility.rs ("growing": the last frames
/// beyond what the muscles can do).
fn growing() -> Value {
    crate::motion_feasibility::task()
}

#[tokio::test]
async fn bad_samples_name_the_field() {
    let s = Server::start(&["--workers", "0"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let motion = post_doc(&c, &s, "/v1/motions", &synthetic_motion()).await;
    let task = post_doc(&c, &s, "/v1/tasks", &growing()).await;
    let with = |samples: Value| {
        json!({"kind": "motion_feasibility", "model": model, "motion": motion, "task": task,
               "samples": samples})
    };
    let cases = [
        (with(json!({"samples": 0})), "/samples/samples", ""),
        (
            with(json!({"samples": 5, "chains": 4})),
            "/samples/samples",
            "2 samples per chain",
        ),
        (with(json!({"chains": 17})), "/samples/chains", ""),
        (with(json!({"thinning": 0})), "/samples/thinning", ""),
        (with(json!({"seed": -1})), "/samples/seed", ""),
        (with(json!({"walk": "teleport"})), "/samples/walk", ""),
        (with(json!({"sample": 10})), "/samples/sample", "samples"),
        (with(json!(100)), "/samples", ""),
        (
            with(json!({"samples": 100_000, "thinning": 10_000})),
            "/samples",
            "steps",
        ),
    ];
    assert_rejected(&c, &s, &cases).await;
    let jobs = get_json(&c, s.url("/v1/jobs")).await;
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 0);
}
