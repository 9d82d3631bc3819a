//! The `motion_vectormap` kind over real HTTP, on the demo leg with the
//! synthetic motion of tests/motion_feasibility.rs (per-frame moment arms
//! and force scales) given per-frame endpoint Jacobians too. Each frame's
//! maximum force is recomputed here with clarabel LPs formulated
//! independently (the service solves them with its fast simplex) and with
//! the one-posture `vectormap` job on a model holding that frame's matrices;
//! the bounds' ranges over directions with clarabel too. The job split over
//! two worker processes on PostgreSQL gives the numbers of one process.

use crate::common;
use crate::motion_feasibility::{POSTURES, leg, lp, post_doc, posture, synthetic_motion};

use common::*;
use nalgebra::{DMatrix, DVector, Vector3};
use serde_json::{Value, json};

const DIRECTIONS: usize = 40;
const MUSCLES: [&str; 2] = ["flexor", "knee_extensor"];
const ALPHAS: [f64; 2] = [0.5, 0.9];

/// J_k: the demo leg's Jacobian, each entry scaled by 1 + 0.15 sin(k + r + 2i).
fn jacobian(k: usize) -> DMatrix<f64> {
    let m: Value = serde_json::from_slice(&demo_model()).unwrap();
    let j: Vec<Vec<f64>> = serde_json::from_value(m["endpoint_jacobian"].clone()).unwrap();
    DMatrix::from_fn(6, j[0].len(), |r, i| {
        j[r][i] * (1.0 + 0.15 * ((k + r + 2 * i) as f64).sin())
    })
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

/// The synthetic motion with per-frame endpoint Jacobians.
fn motion() -> Value {
    let mut m = synthetic_motion();
    m["name"] = json!("synthetic-frames-with-jacobians");
    m["endpoint_jacobians"] = (0..POSTURES).map(|k| rows(&jacobian(k))).collect();
    m
}

/// Frame k's A_k = R_k diag(F_k s_k) and J_k.
fn frame(k: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let (r0, f, _, _) = leg();
    let (r, scale, _) = posture(k, &r0);
    let strengths: Vec<f64> = f.iter().zip(&scale).map(|(f, s)| f * s).collect();
    (
        r * DMatrix::from_diagonal(&DVector::from_vec(strengths)),
        jacobian(k),
    )
}

/// c(d) = max c s.t. A a - c J_v^T d = 0, 0 <= a <= 1, c >= 0 (clarabel).
fn max_force(a: &DMatrix<f64>, j: &DMatrix<f64>, d: &Vector3<f64>) -> Option<f64> {
    let n = a.ncols();
    let tau = j.rows(0, 3).transpose() * d;
    let mut aug = a.clone().insert_column(n, 0.0);
    aug.column_mut(n).copy_from(&(-tau));
    let mut cost = vec![0.0; n + 1];
    cost[n] = -1.0;
    let (mut lo, mut hi) = (vec![0.0; n + 1], vec![1.0; n + 1]);
    (lo[n], hi[n]) = (0.0, 1e9);
    lp(&aug, &vec![0.0; a.nrows()], &cost, &lo, &hi).map(|x| x[n])
}

/// min (upper false) or max of a_j s.t. A a = b, 0 <= a <= 1 (clarabel).
fn bound(a: &DMatrix<f64>, b: &DVector<f64>, j: usize, upper: bool) -> Option<f64> {
    let n = a.ncols();
    let mut cost = vec![0.0; n];
    cost[j] = if upper { -1.0 } else { 1.0 };
    lp(a, b.as_slice(), &cost, &vec![0.0; n], &vec![1.0; n]).map(|x| x[j])
}

fn dirs(r: &Value) -> Vec<Vector3<f64>> {
    (r["directions"].as_array().unwrap().iter())
        .map(|d| Vector3::new(num(&d[0]), num(&d[1]), num(&d[2])))
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1.0)
}

/// The result without its provenance (job id, timings, threads differ).
fn request(model: &str, motion: &str) -> Value {
    json!({"kind": "motion_vectormap", "model": model, "motion": motion,
           "directions": {"fibonacci": DIRECTIONS}, "muscles": MUSCLES, "alphas": ALPHAS})
}

async fn result(c: &reqwest::Client, s: &Server, body: &Value) -> Value {
    let id = submit(c, s, body).await;
    let job = wait_job(c, s, &id, 300).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    get_json(c, s.url(&format!("/v1/jobs/{id}/result"))).await
}

/// Per frame and direction, the service's c_k(d) equals clarabel's LP to
/// 1e-6 relative and the one-posture `vectormap` job's on a model holding
/// frame k's A_k and J_k to 1e-9; the peak is the largest of them; each
/// bound's range over directions equals clarabel's bound LPs' to 1e-6.
/// The table and the figure render.
#[tokio::test]
async fn per_frame_max_force_equals_independent_lps_and_the_one_posture_vectormap() {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let motion = post_doc(&c, &s, "/v1/motions", &motion()).await;
    let r = result(&c, &s, &request(&model, &motion)).await;
    let d = dirs(&r);
    assert_eq!(d.len(), DIRECTIONS);
    assert_eq!(r["time_s"].as_array().unwrap().len(), POSTURES);
    assert_eq!(r["muscles"], json!(MUSCLES));
    let names: Vec<String> = leg().3;
    // Frames 0, 5 and 10 again, with their force polytopes' volumes.
    let mut with_volume = request(&model, &motion);
    with_volume["frames"] = json!({"every": 5});
    with_volume["volume"] = json!(true);
    let vol = result(&c, &s, &with_volume).await;
    assert_eq!(vol["frames"], json!([0, 5, 10]));
    assert!(
        r.get("volume").is_none_or(Value::is_null),
        "no volume unless asked"
    );
    let mut worst = (0.0f64, 0.0f64);
    for k in 0..POSTURES {
        let (a, j) = frame(k);
        let service: Vec<f64> = (r["max_force"][k].as_array().unwrap().iter())
            .map(num)
            .collect();
        let ours: Vec<f64> = d.iter().map(|u| max_force(&a, &j, u).unwrap()).collect();
        for (x, y) in service.iter().zip(&ours) {
            worst.0 = worst.0.max(rel(*x, *y));
            assert!(rel(*x, *y) <= 1e-6, "frame {k}: {x} vs clarabel {y}");
        }
        let peak = ours.iter().copied().fold(f64::MIN, f64::max);
        assert!(rel(num(&r["peak_force"][k]), peak) <= 1e-6);
        let at = r["peak_index"][k].as_u64().unwrap() as usize;
        assert_eq!(num(&r["peak_force"][k]), service[at]);
        assert_eq!(r["peak_direction"][k], r["directions"][at]);
        // The bounds' ranges over directions, at each alpha.
        for (mi, m) in MUSCLES.iter().enumerate() {
            let jm = names.iter().position(|x| x == m).unwrap();
            for (ai, alpha) in ALPHAS.iter().enumerate() {
                let mut range = [
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                ];
                for (u, c_d) in d.iter().zip(&ours) {
                    let b = j.rows(0, 3).transpose() * u * (alpha * c_d);
                    let (lo, hi) = (
                        bound(&a, &b, jm, false).unwrap(),
                        bound(&a, &b, jm, true).unwrap(),
                    );
                    range = [
                        range[0].min(lo),
                        range[1].max(lo),
                        range[2].min(hi),
                        range[3].max(hi),
                    ];
                }
                let got = &r["bounds"][m];
                for (v, key) in ["lower_min", "lower_max", "upper_min", "upper_max"]
                    .iter()
                    .enumerate()
                {
                    let x = num(&got[key][ai][k]);
                    worst.1 = worst.1.max((x - range[v]).abs());
                    assert!(
                        (x - range[v]).abs() <= 1e-6,
                        "frame {k} {m} alpha {alpha} {key}: {x} vs {}",
                        range[v]
                    );
                }
                let _ = mi;
            }
        }
        // The one-posture vectormap job on frame k's matrices.
        if k % 5 == 0 {
            let mut one: Value = serde_json::from_slice(&demo_model()).unwrap();
            one["name"] = json!(format!("demo-leg-frame-{k}"));
            let (r0, f, _, _) = leg();
            one["moment_arms"] = json!(rows(&posture(k, &r0).0));
            for (jm, mus) in one["muscles"]
                .as_array_mut()
                .unwrap()
                .iter_mut()
                .enumerate()
            {
                mus["max_isometric_force"] = json!(f[jm] * posture(k, &r0).1[jm]);
                mus.as_object_mut().unwrap().remove("force_scale");
            }
            one["endpoint_jacobian"] = json!(rows(&j));
            let id = post_model(&c, &s, serde_json::to_vec(&one).unwrap()).await;
            let vm = result(
                &c,
                &s,
                &json!({"kind": "vectormap", "model": id,
                "directions": {"fibonacci": DIRECTIONS}, "alphas": []}),
            )
            .await;
            for (x, y) in service.iter().zip(vm["max_force"].as_array().unwrap()) {
                assert!(rel(*x, num(y)) <= 1e-9, "frame {k}: {x} vs vectormap {y}");
            }
            // The frame picked among others has the same numbers, and the
            // volume of the `polytope` job on the frame's matrices.
            assert_eq!(vol["max_force"][k / 5], r["max_force"][k]);
            let poly = result(&c, &s, &json!({"kind": "polytope", "model": id})).await;
            let (v, want) = (num(&vol["volume"][k / 5]), num(&poly["volume"]));
            assert!(
                v > 0.0 && rel(v, want) <= 1e-9,
                "frame {k}: volume {v} vs polytope {want}"
            );
        }
    }
    eprintln!(
        "worst relative max-force difference {:.2e}, worst bound-range difference {:.2e}",
        worst.0, worst.1
    );
    // The table: one row per frame and direction.
    let id = submit(&c, &s, &request(&model, &motion)).await;
    let text = get_text(&c, s.url(&format!("/v1/jobs/{id}/result?format=csv"))).await;
    assert!(
        text.starts_with("frame,time_s,direction,x,y,z,max_force"),
        "{}",
        &text[..80]
    );
    assert_eq!(text.lines().count(), 1 + POSTURES * DIRECTIONS);
    let fig = c
        .get(s.url(&format!(
            "/v1/jobs/{id}/figures/max_force_over_time.svg?direction=0,7"
        )))
        .send()
        .await
        .unwrap();
    assert_eq!(fig.status(), 200);
    assert!(fig.text().await.unwrap().contains("#7 d ="));
    let bad = c
        .get(s.url(&format!(
            "/v1/jobs/{id}/figures/max_force_over_time.svg?direction=99"
        )))
        .send()
        .await
        .unwrap();
    assert_eq!(problem(bad, 422).await["errors"][0]["path"], "?direction");
}

/// Split a frame or two at a time over two workers on PostgreSQL, the job
/// stores the numbers of the job run whole by one process (JSON numbers
/// print the shortest text that round-trips: equal text is equal bits).
#[tokio::test]
async fn split_over_two_workers_gives_the_numbers_of_one_process() {
    let whole = {
        let s = Server::start(&["--workers", "1"]);
        let c = client();
        let model = post_model(&c, &s, demo_model()).await;
        let motion = post_doc(&c, &s, "/v1/motions", &motion()).await;
        without_provenance(result(&c, &s, &request(&model, &motion)).await)
    };
    // 40 directions x (1 + 2 x 2 alphas x 2 muscles) = 360 LPs a frame: 2 frames a chunk.
    let db = PgDb::create();
    let api = Server::start_pg(&db, &["--workers", "0"]);
    let opts = ["--chunk-lps", "720", "--poll-s", "0.05"];
    let workers: Vec<Worker> = (0..2).map(|_| Worker::single(&db, &opts)).collect();
    let c = client();
    let model = post_model(&c, &api, demo_model()).await;
    let motion = post_doc(&c, &api, "/v1/motions", &motion()).await;
    let id = submit(&c, &api, &request(&model, &motion)).await;
    assert_eq!(wait_job(&c, &api, &id, 300).await["status"], "succeeded");
    let split = without_provenance(get_json(&c, api.url(&format!("/v1/jobs/{id}/result"))).await);
    assert_eq!(split.to_string(), whole.to_string());
    let stored = format!("chunk stored job={id}");
    let storing = (workers.iter())
        .filter(|w| w.log.lock().unwrap().contains(&stored))
        .count();
    assert!(storing >= 1, "no worker stored a chunk");
}

/// Bad input: 4xx naming the field, nothing stored.
#[tokio::test]
async fn bad_requests_name_the_field() {
    let s = Server::start(&["--workers", "0"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let motion = post_doc(&c, &s, "/v1/motions", &motion()).await;
    let plain = post_doc(&c, &s, "/v1/motions", &synthetic_motion()).await;
    let mut no_j: Value = serde_json::from_slice(&demo_model()).unwrap();
    no_j.as_object_mut().unwrap().remove("endpoint_jacobian");
    no_j["name"] = json!("demo-leg-without-jacobian");
    let no_j = post_model(&c, &s, serde_json::to_vec(&no_j).unwrap()).await;
    let base = request(&model, &motion);
    let with = |k: &str, v: Value| {
        let mut b = base.clone();
        b[k] = v;
        b
    };
    let cases = [
        (
            request(&no_j, &plain),
            "/motion",
            "no per-frame endpoint Jacobians",
        ),
        (
            with("muscles", json!(["flexor", "nope"])),
            "/muscles/1",
            "nope",
        ),
        (
            with("muscles", json!(["flexor", "flexor"])),
            "/muscles/1",
            "twice",
        ),
        (
            with("directions", json!({"points": [[0, 0, 0]]})),
            "/directions/points/0",
            "non-zero",
        ),
        (
            with("directions", json!({"fibonacci": 0})),
            "/directions/fibonacci",
            "",
        ),
        (with("directions", json!("up")), "/directions", ""),
        (with("alphas", json!([0.5, 1.5])), "/alphas/1", ""),
        (
            with("frames", json!({"from": 0.4, "to": 0.1})),
            "/frames/to",
            "from",
        ),
        (
            with("frames", json!({"from": 9, "to": 10})),
            "/frames",
            "no frame",
        ),
        (with("motion", json!("mo_missing")), "/motion", ""),
        // 11 frames x 200,000 directions x (2 + 2 x 101 alphas x 8 muscles) LPs of
        // 8 muscles x 4 dofs: 1.1e11, over the motion kind's LP-work limit.
        (
            {
                let mut b = with("directions", json!({"fibonacci": 200_000}));
                b["muscles"] = json!(leg().3);
                b["alphas"] = (1..=101).map(|i| i as f64 / 101.0).collect();
                b
            },
            "/directions",
            "8.000e10",
        ),
    ];
    assert_rejected(&c, &s, &cases).await;
    let jobs = get_json(&c, s.url("/v1/jobs")).await;
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 0);
}
