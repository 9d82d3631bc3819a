//! Tasks (`/v1/tasks`) and the `motion_feasibility` kind over real HTTP, on
//! the demo leg with a synthetic motion that carries per-frame moment arms,
//! force scales and passive forces. Each frame's capacity and ranges are
//! recomputed here with clarabel LPs formulated independently (the service
//! solves them with the fast simplex), and the static optimum with clarabel's
//! QP (the service uses Newton's method on the QP's dual).

use crate::common;

use common::*;
use musclefeas::lp::clarabel::Clarabel;
use musclefeas::lp::{BoxLp, LpSolver, LpStatus};
use nalgebra::{DMatrix, DVector};
use serde_json::{Value, json};

const DT: f64 = 0.05;
pub(crate) const POSTURES: usize = 11;

/// The demo leg's moment arms, strengths and dofs.
pub(crate) fn leg() -> (DMatrix<f64>, Vec<f64>, Vec<String>, Vec<String>) {
    let m: Value = serde_json::from_slice(&demo_model()).unwrap();
    let rows: Vec<Vec<f64>> = serde_json::from_value(m["moment_arms"].clone()).unwrap();
    let r = DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j]);
    let f = (m["muscles"].as_array().unwrap().iter())
        .map(|x| {
            x["max_isometric_force"].as_f64().unwrap() * x["force_scale"].as_f64().unwrap_or(1.0)
        })
        .collect();
    let names = (m["muscles"].as_array().unwrap().iter())
        .map(|x| x["name"].as_str().unwrap().to_string())
        .collect();
    (
        r,
        f,
        serde_json::from_value(m["dofs"].clone()).unwrap(),
        names,
    )
}

/// Per-frame R_k, force scale s_k and passive force f_k (N) of the synthetic motion.
pub(crate) fn posture(k: usize, r0: &DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>, Vec<f64>) {
    let r = DMatrix::from_fn(r0.nrows(), r0.ncols(), |i, j| {
        r0[(i, j)] * (1.0 + 0.2 * ((k + 2 * i + 3 * j) as f64).sin())
    });
    let n = r0.ncols();
    let scale = (0..n).map(|j| 0.8 + 0.2 * ((k + j) as f64).cos()).collect();
    let passive = (0..n).map(|j| 0.5 * j as f64 + 0.1 * k as f64).collect();
    (r, scale, passive)
}

pub(crate) fn synthetic_motion() -> Value {
    let (r0, _, dofs, muscles) = leg();
    let (mut arms, mut scales, mut passive, mut angles) = (vec![], vec![], vec![], vec![]);
    for k in 0..POSTURES {
        let (r, s, p) = posture(k, &r0);
        arms.push(
            (0..r.nrows())
                .map(|i| r.row(i).iter().copied().collect::<Vec<_>>())
                .collect::<Vec<_>>(),
        );
        scales.push(s);
        passive.push(p);
        angles.push(vec![k as f64; dofs.len()]);
    }
    json!({"name": "synthetic-frames", "dofs": dofs, "dt": DT, "angles_deg": angles,
           "muscles": muscles, "moment_arms": arms, "force_scales": scales, "passive_forces": passive})
}

/// Task rows at 0, 0.1, ..., 0.5 s: the nominal A times activations growing
/// from 0.1 to 1.1 (the last frames beyond what the muscles can do).
pub(crate) fn task() -> Value {
    let (r0, f, dofs, _) = leg();
    let a0 = r0 * DMatrix::from_diagonal(&DVector::from_vec(f));
    let rows: Vec<Vec<f64>> = (0..6)
        .map(|k| {
            let a = DVector::from_fn(a0.ncols(), |j, _| {
                (0.1 + 0.2 * k as f64) * (1.0 + 0.1 * j as f64)
            });
            (a0.clone() * a).iter().copied().collect()
        })
        .collect();
    json!({"name": "growing", "times": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5], "dofs": dofs,
           "generalized_forces": rows})
}

/// The task at time t, linearly interpolated.
fn task_at(task: &Value, t: f64) -> DVector<f64> {
    let times: Vec<f64> = serde_json::from_value(task["times"].clone()).unwrap();
    let rows: Vec<Vec<f64>> = serde_json::from_value(task["generalized_forces"].clone()).unwrap();
    let k = times
        .iter()
        .rposition(|&x| x <= t + 1e-12)
        .unwrap()
        .min(times.len() - 2);
    let w = (t - times[k]) / (times[k + 1] - times[k]);
    DVector::from_fn(rows[0].len(), |i, _| {
        rows[k][i] + w * (rows[k + 1][i] - rows[k][i])
    })
}

pub(crate) async fn post_doc(c: &reqwest::Client, s: &Server, path: &str, body: &Value) -> String {
    let r = c.post(s.url(path)).json(body).send().await.unwrap();
    let status = r.status();
    let v: Value = r.json().await.unwrap();
    assert!(status.is_success(), "{path}: {v}");
    v["id"].as_str().unwrap().to_string()
}

/// min / max of `cost` . x over A x = b, lo <= x <= hi, with clarabel.
pub(crate) fn lp(
    a: &DMatrix<f64>,
    b: &[f64],
    cost: &[f64],
    lo: &[f64],
    hi: &[f64],
) -> Option<Vec<f64>> {
    let mut x = vec![0.0; a.ncols()];
    let lp = BoxLp {
        a,
        b,
        cost,
        lower: lo,
        upper: hi,
    };
    match Clarabel::new().solve(0, &lp, &mut x).unwrap() {
        LpStatus::Optimal { .. } => Some(x),
        _ => None,
    }
}

/// argmin |a|^2 s.t. A a = tau, 0 <= a <= 1, by clarabel's interior-point
/// QP (the service solves it by Newton's method on the dual).
fn min_squares(a: &DMatrix<f64>, tau: &DVector<f64>) -> DVector<f64> {
    let n = a.ncols();
    let lp = BoxLp {
        a,
        b: tau.as_slice(),
        cost: &vec![0.0; n],
        lower: &vec![0.0; n],
        upper: &vec![1.0; n],
    };
    let mut x = vec![0.0; n];
    let status = Clarabel::new().solve_qp(Some(&vec![2.0; n]), &lp, &mut x);
    assert!(matches!(status, Ok(LpStatus::Optimal { .. })), "{status:?}");
    DVector::from_vec(x)
}

#[tokio::test]
async fn tasks_are_stored_listed_and_read_back_in_both_forms() {
    let s = Server::start(&["--workers", "0"]);
    let c = client();
    let t = task();
    let r = c.post(s.url("/v1/tasks")).json(&t).send().await.unwrap();
    assert_eq!(r.status(), 201);
    let stored: Value = r.json().await.unwrap();
    assert_eq!(stored["n_frames"], 6);
    assert_eq!(stored["n_dofs"], 4);
    assert_eq!(stored["time_range"], json!([0.0, 0.5]));
    let id = stored["id"].as_str().unwrap();
    assert!(id.starts_with("t_"));
    let again = c.post(s.url("/v1/tasks")).json(&t).send().await.unwrap();
    assert_eq!(again.status(), 200);
    let back = get_json(&c, s.url(&format!("/v1/tasks/{id}"))).await;
    assert_eq!(back["generalized_forces"], t["generalized_forces"]);
    let sto = "id\nversion=1\nnRows=2\nnColumns=4\ninDegrees=no\nendheader\n\
               time\thip_flex_moment\tpelvis_tx_force\tjunk\n0\t1.5\t2\t9\n0.1\t2.5\t3\t9\n";
    let r = c
        .post(s.url("/v1/tasks"))
        .header("content-type", "text/plain")
        .body(sto)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["dofs"], json!(["hip_flex", "pelvis_tx"]));
    assert_eq!(v["ignored_columns"], json!(["junk"]));
    let list = get_json(&c, s.url("/v1/tasks")).await;
    assert_eq!(list["tasks"].as_array().unwrap().len(), 2);
    // Bad input: 4xx naming the field, nothing stored.
    let bad = [
        (
            json!({"name": "x", "times": [], "dofs": ["a"], "generalized_forces": []}),
            "/times",
        ),
        (
            json!({"name": "x", "times": [0, 1], "dofs": ["a", "a"], "generalized_forces": [[1, 1], [1, 1]]}),
            "/dofs/1",
        ),
        (
            json!({"name": "x", "times": [0, 1], "dofs": ["a"], "generalized_forces": [[1], ["nan"]]}),
            "/generalized_forces/1",
        ),
        (
            json!({"name": "x", "times": [1, 0], "dofs": ["a"], "generalized_forces": [[1], [1]]}),
            "/times/1",
        ),
    ];
    for (body, path) in bad {
        let r = c.post(s.url("/v1/tasks")).json(&body).send().await.unwrap();
        let p = problem(r, 422).await;
        assert!(paths(&p).iter().any(|x| x.starts_with(path)), "{body}: {p}");
    }
    let inf = sto.replace("2.5", "inf");
    let r = c
        .post(s.url("/v1/tasks"))
        .header("content-type", "text/plain")
        .body(inf)
        .send()
        .await
        .unwrap();
    let p = problem(r, 422).await;
    assert!(p.to_string().contains("line"), "{p}");
    let list = get_json(&c, s.url("/v1/tasks")).await;
    assert_eq!(list["tasks"].as_array().unwrap().len(), 2);
    let r = c.get(s.url("/v1/tasks/t_nope")).send().await.unwrap();
    problem(r, 404).await;
}

/// Every frame's capacity, ranges and optimum against the independent
/// computations: capacity 1e-6 relative, ranges and optimum 1e-6; every
/// optimum inside its range; infeasible frames have no range and name the
/// dofs that fall short.
#[tokio::test]
async fn frames_match_independent_lps_and_qp() {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let motion = post_doc(&c, &s, "/v1/motions", &synthetic_motion()).await;
    let t = task();
    let task_id = post_doc(&c, &s, "/v1/tasks", &t).await;
    let id = submit(
        &c,
        &s,
        &json!({"kind": "motion_feasibility", "model": model,
        "motion": motion, "task": task_id, "frames": {"every": 1}}),
    )
    .await;
    let job = wait_job(&c, &s, &id, 120).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let res = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    let (r0, f0, _, muscles) = leg();
    let n = muscles.len();
    assert_eq!(res["muscles"], json!(muscles));
    assert_eq!(res["frames"].as_array().unwrap().len(), POSTURES);
    let (mut feasible, mut infeasible) = (0, 0);
    for k in 0..POSTURES {
        let (r, scale, passive) = posture(k, &r0);
        let strengths: Vec<f64> = (0..n).map(|j| f0[j] * scale[j]).collect();
        let a = &r * DMatrix::from_diagonal(&DVector::from_vec(strengths.clone()));
        let tau = task_at(&t, k as f64 * DT) - &r * DVector::from_vec(passive.clone());
        for (i, x) in tau.iter().enumerate() {
            assert!((num(&res["tau"][i][k]) - x).abs() < 1e-9 * (1.0 + x.abs()));
        }
        // Capacity: max s over [A, -tau] [a; s] = 0.
        let m = a.nrows();
        let mut aug = DMatrix::zeros(m, n + 1);
        aug.columns_mut(0, n).copy_from(&a);
        aug.column_mut(n).copy_from(&(-&tau));
        let mut cost = vec![0.0; n + 1];
        cost[n] = -1.0;
        let (mut lo, mut hi) = (vec![0.0; n + 1], vec![1.0; n + 1]);
        lo[n] = 0.0;
        hi[n] = 1e6;
        let cap = lp(&aug, &vec![0.0; m], &cost, &lo, &hi).unwrap()[n];
        let got = num(&res["capacity"][k]);
        assert!(
            (got - cap).abs() <= 1e-6 * cap.max(1.0),
            "frame {k}: capacity {got} vs {cap}"
        );
        let ok = cap >= 1.0;
        assert_eq!(res["feasible"][k], json!(ok), "frame {k}");
        if !ok {
            infeasible += 1;
            assert_eq!(res["status"][k], "infeasible");
            assert!(res["lower"][0][k].is_null() && res["optimum"][0][k].is_null());
            assert!(
                !res["short_dofs"][k].as_array().unwrap().is_empty(),
                "frame {k}"
            );
            continue;
        }
        feasible += 1;
        assert_eq!(res["status"][k], "feasible");
        let (lo, hi) = (vec![0.0; n], vec![1.0; n]);
        let opt = min_squares(&a, &tau);
        assert!(
            (&a * &opt - &tau).amax() < 1e-8,
            "clarabel's optimum misses the task at frame {k}"
        );
        for j in 0..n {
            let mut cost = vec![0.0; n];
            cost[j] = 1.0;
            let min = lp(&a, tau.as_slice(), &cost, &lo, &hi).unwrap()[j];
            cost[j] = -1.0;
            let max = lp(&a, tau.as_slice(), &cost, &lo, &hi).unwrap()[j];
            let (l, u, o) = (
                num(&res["lower"][j][k]),
                num(&res["upper"][j][k]),
                num(&res["optimum"][j][k]),
            );
            assert!(
                (l - min).abs() < 1e-6,
                "frame {k} muscle {j}: lower {l} vs {min}"
            );
            assert!(
                (u - max).abs() < 1e-6,
                "frame {k} muscle {j}: upper {u} vs {max}"
            );
            assert!(
                (o - opt[j]).abs() < 1e-6,
                "frame {k} muscle {j}: optimum {o} vs {}",
                opt[j]
            );
            assert!(
                l - 1e-9 <= o && o <= u + 1e-9,
                "frame {k} muscle {j}: {o} outside [{l}, {u}]"
            );
            let force = num(&res["optimum_force"][j][k]);
            assert!((force - (strengths[j] * o + passive[j])).abs() < 1e-6 * (1.0 + force.abs()));
        }
    }
    assert!(
        feasible >= 3 && infeasible >= 2,
        "feasible {feasible}, infeasible {infeasible}"
    );
    // The table form has one row per frame.
    let text = get_text(&c, s.url(&format!("/v1/jobs/{id}/result?format=csv"))).await;
    assert_eq!(text.lines().count(), POSTURES + 1);
    assert!(text.lines().next().unwrap().contains("optimum_flexor"));
    // The figures: bands with the optimum, and the capacity with its line at 1.
    for fig in [
        "activation_ranges.svg?muscles=flexor",
        "activation_ranges.png",
        "capacity.svg",
        "needed.svg?muscles=flexor,extensor",
        "needed.png",
    ] {
        let r = c
            .get(s.url(&format!("/v1/jobs/{id}/figures/{fig}")))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{fig}");
        let body = r.bytes().await.unwrap();
        assert!(body.len() > 1000, "{fig}");
    }
    // `needed` has one dark cell per (muscle, frame) whose lower bound is
    // above the muscle's floor (0 here).
    let want = (0..n)
        .flat_map(|j| (0..POSTURES).map(move |k| (j, k)))
        .filter(|&(j, k)| res["lower"][j][k].as_f64().is_some_and(|l| l > 1e-6))
        .count();
    assert!(
        want > 0,
        "no muscle is needed anywhere: the map is not tested"
    );
    let svg = get_text(&c, s.url(&format!("/v1/jobs/{id}/figures/needed.svg"))).await;
    let dark = format!("fill=\"{}\"", musclefeas::figures::motion::NEEDED_FILL);
    assert_eq!(svg.matches(&dark).count(), want);
    assert_eq!(res["activation_floor"], json!(vec![0.0; n]));
    assert_eq!(res["exponent"], json!(2.0));
    let r = c
        .get(s.url(&format!(
            "/v1/jobs/{id}/figures/activation_ranges.svg?muscles=nope"
        )))
        .send()
        .await
        .unwrap();
    problem(r, 422).await;
}

/// With `"exponent": 3` each feasible frame's optimum is certified by the
/// KKT conditions of min (1/3) sum a_j^3 s.t. A a = tau, 0 <= a <= 1,
/// checked here: A a = tau (1e-8); multipliers lambda fitted by least
/// squares to a_j^2 = (A^T lambda)_j on the muscles strictly inside their
/// limits (A over them of full row rank) leave a residual <= 1e-7, and
/// a_j^2 - (A^T lambda)_j >= 0 where a_j = 0, <= 0 where a_j = 1 (1e-7).
/// Its sum of cubes is no larger than that of the exponent-2 optimum of the
/// same frame (on this leg the two coincide where the optimum uses as many
/// muscles as there are dofs: the pattern is then fixed by A a = tau; the
/// unit tests and python/tests/test_motion_so.py compare p = 3 with
/// independent solvers where they differ).
#[tokio::test]
async fn exponent_three_optimum_satisfies_its_optimality_conditions() {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let motion = post_doc(&c, &s, "/v1/motions", &synthetic_motion()).await;
    let t = task();
    let task_id = post_doc(&c, &s, "/v1/tasks", &t).await;
    let mut results = vec![];
    for exponent in [3.0, 2.0] {
        let body = json!({"kind": "motion_feasibility", "model": model, "motion": motion,
                          "task": task_id, "exponent": exponent});
        let id = submit(&c, &s, &body).await;
        let job = wait_job(&c, &s, &id, 120).await;
        assert_eq!(job["status"], "succeeded", "{job}");
        assert_eq!(job["params"]["exponent"], json!(exponent), "{job}");
        results.push(get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await);
    }
    let (cubes, squares) = (&results[0], &results[1]);
    let (r0, f0, _, muscles) = leg();
    let n = muscles.len();
    let (mut certified, mut at_limit) = (0, 0);
    for k in 0..POSTURES {
        if cubes["status"][k] != "feasible" {
            continue;
        }
        let (r, scale, passive) = posture(k, &r0);
        let a = &r * DMatrix::from_fn(n, n, |i, j| if i == j { f0[j] * scale[j] } else { 0.0 });
        let tau = task_at(&t, k as f64 * DT) - &r * DVector::from_vec(passive);
        let x = DVector::from_fn(n, |j, _| num(&cubes["optimum"][j][k]));
        let x2 = DVector::from_fn(n, |j, _| num(&squares["optimum"][j][k]));
        assert!(
            (&a * &x - &tau).amax() <= 1e-8 * (1.0 + tau.amax()),
            "frame {k}"
        );
        let cost = |v: &DVector<f64>| v.iter().map(|a| a.powi(3)).sum::<f64>();
        assert!(cost(&x) <= cost(&x2) + 1e-9, "frame {k}");
        let free: Vec<usize> = (0..n).filter(|&j| 0.0 < x[j] && x[j] < 1.0).collect();
        let af = DMatrix::from_fn(a.nrows(), free.len(), |i, c| a[(i, free[c])]);
        if af.rank(1e-9 * af.amax()) < a.nrows() {
            continue;
        }
        let target = DVector::from_fn(free.len(), |c, _| x[free[c]].powi(2));
        let lambda = af
            .transpose()
            .svd(true, true)
            .solve(&target, 1e-12)
            .unwrap();
        let z = a.transpose() * &lambda;
        let scale = 1.0 + target.amax();
        for j in 0..n {
            let g = x[j].powi(2) - z[j];
            if free.contains(&j) {
                assert!(
                    g.abs() <= 1e-7 * scale,
                    "frame {k} muscle {j}: residual {g}"
                );
            } else {
                at_limit += 1;
                let sign = if x[j] == 0.0 { 1.0 } else { -1.0 };
                assert!(
                    sign * g >= -1e-7 * scale,
                    "frame {k} muscle {j}: {g} at {}",
                    x[j]
                );
            }
        }
        certified += 1;
    }
    assert!(certified >= 3, "{certified} frames certified");
    assert!(
        at_limit > 0,
        "no muscle at a limit: the sign conditions were not tested"
    );
}

/// Refusals name the field: model dofs the task lacks, frames outside the
/// task's times, a posture-dependent model with a motion without per-frame
/// moment arms, an unknown muscle; nothing is queued.
#[tokio::test]
async fn bad_requests_name_the_field() {
    let s = Server::start(&["--workers", "0"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let motion = post_doc(&c, &s, "/v1/motions", &synthetic_motion()).await;
    let task_id = post_doc(&c, &s, "/v1/tasks", &task()).await;
    let mut short = task();
    short["times"] = json!([0.0, 0.1, 0.2, 0.3, 0.4, 0.45]);
    let short = post_doc(&c, &s, "/v1/tasks", &short).await;
    let mut few = task();
    few["dofs"] = json!(["hip_flex", "hip_add", "knee_ext", "toe"]);
    let few = post_doc(&c, &s, "/v1/tasks", &few).await;
    let mut osim: Value = serde_json::from_slice(&demo_model()).unwrap();
    osim["conversion"] = json!({"moment_arms": "opensim"});
    let osim = post_model(&c, &s, serde_json::to_vec(&osim).unwrap()).await;
    let mut still = synthetic_motion();
    for k in ["muscles", "moment_arms", "force_scales", "passive_forces"] {
        still.as_object_mut().unwrap().remove(k);
    }
    let still = post_doc(&c, &s, "/v1/motions", &still).await;
    let base =
        json!({"kind": "motion_feasibility", "model": model, "motion": motion, "task": task_id});
    let with = |k: &str, v: Value| {
        let mut b = base.clone();
        b[k] = v;
        b
    };
    let cases = [
        (with("task", json!(few)), "/task", "ankle_ext"),
        (with("task", json!(short)), "/task", "0.5"),
        (
            json!({"kind": "motion_feasibility", "model": model, "motion": motion, "task": short,
            "frames": {"from": 0.3}}),
            "/frames",
            "0.5",
        ),
        (
            with("frames", json!({"from": 0.3, "to": 0.1})),
            "/frames/to",
            "from",
        ),
        (with("frames", json!({"from": 2})), "/frames", "no frame"),
        (
            with("muscles", json!(["flexor", "nope"])),
            "/muscles/1",
            "nope",
        ),
        (with("task", json!("t_missing")), "/task", "POST"),
        (with("exponent", json!(1.0)), "/exponent", "1.5"),
        (with("exponent", json!(5)), "/exponent", "3"),
        (
            with("activation_limits", json!({"nope": [0, 1]})),
            "/activation_limits/nope",
            "nope",
        ),
        (
            json!({"kind": "motion_feasibility", "model": osim, "motion": still, "task": task_id}),
            "/motion",
            "per-frame moment arms",
        ),
    ];
    assert_rejected(&c, &s, &cases).await;
    // The same model with a motion that carries the moment arms is accepted.
    post_job(
        &c,
        &s,
        &json!({"kind": "motion_feasibility", "model": osim, "motion": motion, "task": task_id}),
    )
    .await;
    let jobs = get_json(&c, s.url("/v1/jobs")).await;
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 1);
}

/// An endpoint-force task is the generalized-force task J^T [f; 0] (the
/// model's own J, its moment arms not depending on posture): the two give
/// the same tau, capacity and ranges at every frame (1e-9).
#[tokio::test]
async fn endpoint_force_tasks_are_mapped_with_the_jacobian() {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let motion = post_doc(&c, &s, "/v1/motions", &synthetic_motion()).await;
    let m: Value = serde_json::from_slice(&demo_model()).unwrap();
    let j: Vec<Vec<f64>> = serde_json::from_value(m["endpoint_jacobian"].clone()).unwrap();
    let (_, _, dofs, _) = leg();
    let f = [[-4.0, 1.0, 2.0], [3.0, -2.0, 1.0]];
    let tau: Vec<Vec<f64>> = f
        .iter()
        .map(|w| {
            (0..dofs.len())
                .map(|i| (0..3).map(|r| j[r][i] * w[r]).sum())
                .collect()
        })
        .collect();
    let push = post_doc(
        &c,
        &s,
        "/v1/tasks",
        &json!({"name": "push", "times": [0, 0.5], "endpoint_force": f}),
    )
    .await;
    let same = post_doc(
        &c,
        &s,
        "/v1/tasks",
        &json!({"name": "push-tau", "times": [0, 0.5], "dofs": dofs,
        "generalized_forces": tau}),
    )
    .await;
    let mut results = vec![];
    for task in [push, same] {
        let id = submit(
            &c,
            &s,
            &json!({"kind": "motion_feasibility", "model": model, "motion": motion,
            "task": task}),
        )
        .await;
        let job = wait_job(&c, &s, &id, 120).await;
        assert_eq!(job["status"], "succeeded", "{job}");
        results.push(get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await);
    }
    assert_eq!(results[0]["task_columns"]["load"], "endpoint_force");
    let close = |a: &Value, b: &Value| match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => (x - y).abs() <= 1e-9 * (1.0 + x.abs()),
        _ => a == b,
    };
    for key in ["tau", "lower", "upper"] {
        for (ra, rb) in results[0][key]
            .as_array()
            .unwrap()
            .iter()
            .zip(results[1][key].as_array().unwrap())
        {
            for (a, b) in ra.as_array().unwrap().iter().zip(rb.as_array().unwrap()) {
                assert!(close(a, b), "{key}: {a} vs {b}");
            }
        }
    }
    for (a, b) in results[0]["capacity"]
        .as_array()
        .unwrap()
        .iter()
        .zip(results[1]["capacity"].as_array().unwrap())
    {
        assert!(close(a, b), "capacity {a} vs {b}");
    }
}
