//! Motions with per-frame muscle data (lengths, force scales, passive forces)
//! and endpoint Jacobians, and models with a `conversion` report: fibre
//! velocities from the motion's own length changes (against hand values), and
//! the formats kept and refused over HTTP on both backends.

use crate::common;
use common::{Backend, Server, client, post_job, post_model, wait_job};
use musclefeas::control::Control;
use musclefeas::model::{LimbModel, Motion};
use musclefeas::velocity::{self, PATH_SWITCH_TOLERANCE, VelocityParams};
use serde_json::{Value, json};

/// Two muscles about one dof q (l_o 0.1 and 0.05 m).
fn model() -> Value {
    json!({"name": "one-dof", "dofs": ["q"],
           "muscles": [{"name": "a", "max_isometric_force": 100.0, "optimal_fiber_length": 0.1},
                       {"name": "b", "max_isometric_force": 50.0, "optimal_fiber_length": 0.05}],
           "moment_arms": [[0.02, -0.01]]})
}

/// q moves 0 -> 10 -> 20 -> 30 deg at dt 0.1 s; a's length follows -r dq with
/// r = 0.02 except for a 2 mm jump in interval 1 (a path point switching on);
/// b has moment arms but no lengths; muscle zz is not in the model.
fn motion() -> Value {
    let d = 10f64.to_radians();
    let l: Vec<f64> = vec![
        0.2,
        0.2 - 0.02 * d,
        0.2 - 0.04 * d - 0.002,
        0.2 - 0.06 * d - 0.002,
    ];
    let lengths: Vec<[f64; 3]> = l.iter().map(|&x| [x, 0.3, 0.1]).collect();
    json!({"name": "switch", "dofs": ["q"], "dt": 0.1, "angles_deg": [[0], [10], [20], [30]],
           "muscles": ["a", "b", "zz"],
           "moment_arms": [[[0.02, -0.01, 0.0]], [[0.02, -0.01, 0.0]], [[0.02, -0.01, 0.0]],
                           [[0.02, -0.01, 0.0]]],
           "lengths": lengths})
}

fn without_b_lengths(mut v: Value) -> Value {
    // b's lengths are constant 0.3: keep them out so b uses its moment arms.
    v["muscles"] = json!(["a", "zz"]);
    v["moment_arms"] = json!([[[0.02, 0.0]], [[0.02, 0.0]], [[0.02, 0.0]], [[0.02, 0.0]]]);
    let rows: Vec<Value> = (v["lengths"].as_array().unwrap().iter())
        .map(|r| json!([r[0], r[2]]))
        .collect();
    v["lengths"] = json!(rows);
    v
}

#[test]
fn lengths_give_the_nominal_velocity_and_name_the_switch() {
    let model = LimbModel::from_value(&model()).unwrap();
    let raw = without_b_lengths(motion());
    let motion = Motion::from_value(&raw).unwrap();
    let res =
        velocity::analyse(&model, &motion, &VelocityParams::default(), &Control::new()).unwrap();
    let l: Vec<f64> = (raw["lengths"].as_array().unwrap().iter())
        .map(|r| r[0].as_f64().unwrap())
        .collect();
    let d = 10f64.to_radians();
    for k in 0..3 {
        // a: the change of its lengths, jump included; b: -r dq / (dt l_o).
        let want_a = (l[k + 1] - l[k]) / (0.1 * 0.1);
        let want_b = 0.01 * d / (0.1 * 0.05);
        assert!(
            (res.nominal[0][k] - want_a).abs() < 1e-12,
            "{:?}",
            res.nominal
        );
        assert!(
            (res.nominal[1][k] - want_b).abs() < 1e-12,
            "{:?}",
            res.nominal
        );
    }
    assert!((res.nominal[0][1] - (-0.02 * d - 0.002) / 0.01).abs() < 1e-12);
    let j = res.to_json(None).unwrap();
    let lc = &j["length_changes"];
    assert_eq!(lc["muscles"], json!(["a"]));
    assert_eq!(lc["path_switches"], json!({"a": [1]}));
    assert_eq!(lc["tolerance_m"], json!(PATH_SWITCH_TOLERANCE));
    assert!(lc["method"].as_str().unwrap().contains("(L_{k+1} - L_k)"));
    assert_eq!(
        j["motion_columns"]["lengths"],
        json!({"given": ["a"], "absent": ["b"], "ignored": ["zz"]})
    );
    // Narrowed to b, the length report keeps only b (none).
    let nb = res.to_json(Some(&["b".to_string()])).unwrap();
    assert_eq!(nb["length_changes"]["muscles"], json!([]));
    assert_eq!(nb["length_changes"]["path_switches"], json!({}));
    // Without lengths: no report, and a's interval 1 misses the jump.
    let mut plain = raw.clone();
    plain.as_object_mut().unwrap().remove("lengths");
    let p = Motion::from_value(&plain).unwrap();
    let res = velocity::analyse(&model, &p, &VelocityParams::default(), &Control::new()).unwrap();
    assert!(res.to_json(None).unwrap()["length_changes"].is_null());
    assert!((res.nominal[0][1] - (-0.02 * d) / 0.01).abs() < 1e-12);
}

#[test]
fn monte_carlo_perturbs_the_moment_arm_part_only() {
    let model = LimbModel::from_value(&model()).unwrap();
    let raw = without_b_lengths(motion());
    let motion = Motion::from_value(&raw).unwrap();
    let s = 0.25;
    let p = common::velocity_params(
        json!({"monte_carlo": {"iterations": 2000, "moment_arm_spread": s, "seed": 3}}),
    )
    .unwrap();
    let res = velocity::analyse(&model, &motion, &p, &Control::new()).unwrap();
    let mc = res.monte_carlo.as_ref().unwrap();
    let kk = 3;
    let d = 10f64.to_radians();
    // a: vbar = f (-r dq) / (dt l_o) + residual, the residual (the jump) fixed.
    let part = -0.02 * d / (0.1 * 0.1);
    for k in 0..kk {
        let resid = res.nominal[0][k] - part;
        let (lo, hi) = (part * (1.0 + s) + resid, part * (1.0 - s) + resid);
        assert!(
            (mc.analytic_min[k] - lo).abs() < 1e-12,
            "{k}: {} vs {lo}",
            mc.analytic_min[k]
        );
        assert!(
            (mc.analytic_max[k] - hi).abs() < 1e-12,
            "{k}: {} vs {hi}",
            mc.analytic_max[k]
        );
        assert!(mc.min[k] >= lo - 1e-12 && mc.max[k] <= hi + 1e-12);
        // E f = 1: the mean is the nominal to the sampling error of 2000 draws.
        let sd = part.abs() * s / 3f64.sqrt() / 2000f64.sqrt();
        assert!((mc.mean[k] - res.nominal[0][k]).abs() < 5.0 * sd, "{k}");
    }
    // No spread: every iteration is the nominal.
    let p0 =
        common::velocity_params(json!({"monte_carlo": {"iterations": 10, "moment_arm_spread": 0}}))
            .unwrap();
    let res0 = velocity::analyse(&model, &motion, &p0, &Control::new()).unwrap();
    let mc0 = res0.monte_carlo.as_ref().unwrap();
    for k in 0..kk {
        assert!((mc0.min[k] - res0.nominal[0][k]).abs() < 1e-12);
        assert!((mc0.max[k] - res0.nominal[0][k]).abs() < 1e-12);
    }
}

/// A motion with every per-frame extension, for one dof and muscles a, b.
fn full_motion() -> Value {
    let mut v = motion();
    v["force_scales"] = json!([[1, 0.9, 1], [0.95, 0.9, 1], [0.9, 0.8, 1], [0.85, 0.8, 1]]);
    v["passive_forces"] = json!([[0, 1.5, 0], [0, 2.5, 0], [0.5, 3, 0], [1, 3, 0]]);
    v["endpoint_jacobians"] = json!(vec![json!([[0.1], [0.2], [0], [0], [0], [1]]); 4]);
    v["conversion"] = json!({"moment_arms": "opensim", "moment_arm_tolerance": 1e-4,
        "path_switches": [{"muscle": "a", "interval": 1, "length_change": -0.0055,
                           "moment_arm_estimate": -0.0035}],
        "variable_path_points": {"a": [{"point": "a-P2", "kind": "conditional"}]}});
    v
}

async fn post_motion(c: &reqwest::Client, s: &Server, body: &Value) -> reqwest::Response {
    c.post(s.url("/v1/motions"))
        .json(body)
        .send()
        .await
        .unwrap()
}

/// The per-frame extensions and `conversion` are stored in canonical form
/// (GET returns them, posting that again gives the same id), every faulty
/// field is a 422 naming it, and a fibre-velocity job reports its lengths.
async fn extensions_over_http(backend: Backend) {
    let server = Server::on(backend, &[]);
    let c = client();
    let body = full_motion();
    let r = post_motion(&c, &server, &body).await;
    assert_eq!(r.status(), 201, "{}", r.text().await.unwrap());
    let stored: Value = r.json().await.unwrap();
    let id = stored["id"].as_str().unwrap();
    let got = common::get_json(&c, server.url(&format!("/v1/motions/{id}"))).await;
    for key in [
        "lengths",
        "force_scales",
        "passive_forces",
        "endpoint_jacobians",
        "conversion",
    ] {
        let want = Motion::from_value(&body).unwrap().to_canonical_json();
        assert_eq!(got[key], want[key], "{key}");
    }
    let again = post_motion(&c, &server, &got).await;
    assert_eq!(again.status(), 200);
    assert_eq!(again.json::<Value>().await.unwrap()["id"], stored["id"]);

    for (field, bad, path) in [
        ("lengths", json!(-0.1), "/lengths/2/0"),
        ("passive_forces", json!("x"), "/passive_forces/2/0"),
        ("force_scales", json!(-1), "/force_scales/2/0"),
    ] {
        let mut b = full_motion();
        b[field][2][0] = bad;
        let p = common::problem(post_motion(&c, &server, &b).await, 422).await;
        assert_eq!(common::paths(&p), [path], "{p}");
    }
    let mut b = full_motion();
    b["endpoint_jacobians"][3] = json!([[1], [2]]);
    b["conversion"]["moment_arms"] = json!("both");
    let p = common::problem(post_motion(&c, &server, &b).await, 422).await;
    assert_eq!(
        common::paths(&p),
        ["/endpoint_jacobians/3", "/conversion/moment_arms"],
        "{p}"
    );

    // A model's conversion is kept by GET; a faulty one is named.
    let mut m = model();
    m["conversion"] = json!({"excluded": {"c": "appliesForce is false"},
                             "moment_arm_disagreements": [{"muscle": "a", "dof": "q",
                                 "compute_moment_arm": 0.02, "path_derivative": 0.015}]});
    let model_id = post_model(&c, &server, serde_json::to_vec(&m).unwrap()).await;
    let gm = common::get_json(&c, server.url(&format!("/v1/models/{model_id}"))).await;
    assert_eq!(gm["conversion"], m["conversion"]);
    let mut bad = m.clone();
    bad["conversion"]["excluded"]["c"] = json!(3);
    let r = common::send_model(&c, &server, serde_json::to_vec(&bad).unwrap()).await;
    let p = common::problem(r, 422).await;
    assert_eq!(common::paths(&p), ["/conversion/excluded/c"], "{p}");

    // fiber_velocity over the stored motion: a's and b's velocities from
    // their lengths (b's constant: 0), a's jump named.
    let job = post_job(
        &c,
        &server,
        &json!({"kind": "fiber_velocity", "model": model_id,
                                            "motion": id}),
    )
    .await;
    let done = wait_job(&c, &server, job["id"].as_str().unwrap(), 60).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let res = common::get_json(
        &c,
        server.url(&format!("/v1/jobs/{}/result", job["id"].as_str().unwrap())),
    )
    .await;
    assert_eq!(res["length_changes"]["muscles"], json!(["a", "b"]));
    // b: lengths constant, moment arms -0.01 x 10 deg = 1.7 mm each interval.
    assert_eq!(
        res["length_changes"]["path_switches"],
        json!({"a": [1], "b": [0, 1, 2]})
    );
    assert_eq!(res["nominal"]["b"], json!([0.0, 0.0, 0.0]));
}

on_both_backends!(extensions_over_http);
