//! The motion formats and binding.

use super::*;
use crate::model::LimbModel;
use serde_json::json;

fn paths(e: Invalid) -> Vec<String> {
    e.0.into_iter().map(|e| e.path).collect()
}

#[test]
fn parses_json_and_round_trips() {
    let v = json!({"name": "m", "dofs": ["a", "b"], "dt": 0.01,
                   "angles_deg": [[0, 0], [1, 2], [3, 4]]});
    let m = Motion::from_value(&v).unwrap();
    assert_eq!(m.n_intervals(), 2);
    assert_eq!(m.interval_dt(1), 0.01);
    assert!((m.dtheta_rad(1, 0) - 2f64.to_radians()).abs() < 1e-15);
    assert_eq!(Motion::from_value(&m.to_canonical_json()).unwrap(), m);
}

#[test]
fn errors_name_fields() {
    let v = json!({"name": "m", "dofs": ["a", "a"], "times": [0, 0.1, 0.1],
                   "angles_deg": [[0, 0], [1, "x"], [3, 4]]});
    let p = paths(Motion::from_value(&v).unwrap_err());
    assert!(p.contains(&"/dofs/1".to_string()), "{p:?}");
    assert!(p.contains(&"/times/2".to_string()), "{p:?}");
    assert!(p.contains(&"/angles_deg/1/1".to_string()), "{p:?}");
    let v = json!({"name": "m", "dofs": ["a"], "dt": 0.01, "angles_deg": [[0]]});
    assert_eq!(paths(Motion::from_value(&v).unwrap_err()), ["/angles_deg"]);
    let v = json!({"name": "m", "dofs": ["a"], "dt": 0, "angles_deg": [[0], [1]]});
    assert_eq!(paths(Motion::from_value(&v).unwrap_err()), ["/dt"]);
}

#[test]
fn posture_moment_arms_shape_is_checked() {
    let v = json!({"name": "m", "dofs": ["a"], "dt": 0.1, "angles_deg": [[0], [1]],
                   "muscles": ["x", "y"], "moment_arms": [[[0.01, 0.02]], [[0.01]]]});
    assert_eq!(
        paths(Motion::from_value(&v).unwrap_err()),
        ["/moment_arms/1/0"]
    );
}

#[test]
fn unknown_fields_and_control_characters_are_named() {
    let v = json!({"name": "m\u{0}", "dofs": ["a", "b\u{7f}"], "dt": 0.01, "angle_deg": [],
                   "angles_deg": [[0, 0], [1, 2]], "source": "s\u{0}"});
    let e = Motion::from_value(&v).unwrap_err();
    assert!(
        e.0[0].message.contains("did you mean \"angles_deg\""),
        "{e:?}"
    );
    assert_eq!(paths(e), ["/angle_deg", "/name", "/source", "/dofs/1"]);
    let t = "name\u{0}\ninDegrees=yes\nendheader\ntime\ta\u{1}\tb\n0\t1\t1\n0.1\t2\t2\n";
    assert_eq!(
        paths(Motion::from_opensim(t).unwrap_err()),
        ["line 1", "line 4, column 2"]
    );
}

#[test]
fn opensim_errors_name_line_and_column() {
    let t = "x\ninDegrees=yes\nendheader\ntime\ta\n0\t1\n0.1\tz\n";
    let e = Motion::from_opensim(t).unwrap_err();
    assert_eq!(paths(e), ["line 6, column a"]);
    let t = "x\nendheader\ntime\ta\n0\t1\n0.1\t2\n";
    assert_eq!(paths(Motion::from_opensim(t).unwrap_err()), ["line 2"]);
}

/// A motion with every per-posture extension: 3 postures, dofs q1 (rotational)
/// and q2, muscles a and zz (zz not in the model of `model()`).
fn full() -> Value {
    json!({"name": "m", "dofs": ["q2", "q1"], "times": [0, 0.1, 0.3],
           "angles_deg": [[0, 0], [0, 10], [-20, 10]],
           "muscles": ["zz", "a"],
           "moment_arms": [[[0.0, 0.03], [0.1, 0.02]], [[0.0, 0.05], [0.1, 0.04]], [[0.0, 0.01], [0.1, 0.0]]],
           "lengths": [[0.3, 0.20], [0.3, 0.195], [0.3, 0.19]],
           "force_scales": [[1, 0.9], [1, 0.8], [1, 0.7]],
           "passive_forces": [[0, 10], [0, 20], [0, 0]],
           "endpoint_jacobians": [[[1, 2], [3, 4], [0, 0], [0, 0], [0, 0], [1, 1]],
                                  [[1, 2], [3, 5], [0, 0], [0, 0], [0, 0], [1, 1]],
                                  [[1, 2], [3, 6], [0, 0], [0, 0], [0, 0], [1, 1]]],
           "conversion": {"moment_arms": "opensim",
                          "path_switches": [{"muscle": "a", "interval": 1, "length_change": -0.005,
                                             "moment_arm_estimate": -0.0001}]}})
}

fn model() -> LimbModel {
    LimbModel::from_value(&json!({"name": "t", "dofs": ["q1", "q2", "q3"],
        "muscles": [{"name": "a", "max_isometric_force": 100.0, "optimal_fiber_length": 0.1},
                    {"name": "b", "max_isometric_force": 50.0, "force_scale": 0.5,
                     "optimal_fiber_length": 0.05}],
        "moment_arms": [[0.01, -0.01], [0.0, 0.03], [0.02, 0.0]],
        "endpoint_jacobian": [[9, 9, 9], [9, 9, 9], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]]}))
    .unwrap()
}

#[test]
fn per_posture_extensions_round_trip() {
    let m = Motion::from_value(&full()).unwrap();
    let c = m.muscles.as_ref().unwrap();
    assert_eq!(c.lengths.as_ref().unwrap()[1], [0.3, 0.195]);
    assert_eq!(m.endpoint_jacobians.as_ref().unwrap()[2][(1, 1)], 6.0);
    let canonical = m.to_canonical_json();
    assert_eq!(
        crate::model::canonical_bytes(&canonical),
        crate::model::canonical_bytes(&full())
    );
    assert_eq!(Motion::from_value(&canonical).unwrap(), m);
    m.validate().unwrap();
}

#[test]
fn per_posture_extensions_name_their_faults() {
    let mut v = full();
    v["lengths"][1][0] = json!(0);
    v["force_scales"][2] = json!([1]);
    v["passive_forces"][0][1] = json!(-1);
    v["endpoint_jacobians"][1] = json!([[1, 2]]);
    v["conversion"]["path_switches"][0]["interval"] = json!("one");
    assert_eq!(
        paths(Motion::from_value(&v).unwrap_err()),
        [
            "/lengths/1/0",
            "/force_scales/2",
            "/passive_forces/0/1",
            "/endpoint_jacobians/1",
            "/conversion/path_switches/0/interval"
        ]
    );
    let mut v = full();
    v["lengths"] = json!([[0.3, 0.2]]);
    assert_eq!(paths(Motion::from_value(&v).unwrap_err()), ["/lengths"]);
    // A series without muscles, and muscles without any series, are named.
    let v = json!({"name": "m", "dofs": ["a"], "dt": 0.1, "angles_deg": [[0], [1]],
                   "lengths": [[0.1], [0.1]]});
    let e = Motion::from_value(&v).unwrap_err();
    assert_eq!(e.0[0].path, "/muscles");
    assert!(e.0[0].message.contains("lengths is given"), "{e:?}");
    let v = json!({"name": "m", "dofs": ["a"], "dt": 0.1, "angles_deg": [[0], [1]],
                   "muscles": ["x"]});
    assert_eq!(paths(Motion::from_value(&v).unwrap_err()), ["/muscles"]);
    // validate() sees what a motion built in code breaks.
    let mut m = Motion::from_value(&full()).unwrap();
    m.muscles.as_mut().unwrap().passive_forces.as_mut().unwrap()[1][0] = f64::NAN;
    m.endpoint_jacobians.as_mut().unwrap().pop();
    assert_eq!(
        paths(m.validate().unwrap_err()),
        ["/passive_forces", "/endpoint_jacobians"]
    );
}

#[test]
fn bound_motion_gives_each_frame_in_model_order() {
    let model = model();
    let motion = Motion::from_value(&full()).unwrap();
    let b = motion.bind(&model).unwrap();
    assert_eq!(b.columns.used, ["q2", "q1"]);
    assert_eq!(b.columns.missing, ["q3"]);
    let lengths = b.columns.series_use(Series::Lengths).unwrap();
    assert_eq!(
        (lengths.given.as_slice(), lengths.absent.as_slice()),
        (&["a".to_string()][..], &["b".to_string()][..])
    );
    assert_eq!(lengths.ignored, ["zz"]);
    let j = b.columns.to_json();
    assert_eq!(
        j["force_scales"],
        json!({"given": ["a"], "absent": ["b"], "ignored": ["zz"]})
    );
    assert_eq!(j["moment_arms"]["posture_dependent"], json!(["a"]));
    // R_1: muscle a from the motion (q1 row 0.04, q2 row 0.05), q3 and muscle b
    // from the model.
    let r = b.moment_arms_at(1);
    assert_eq!(
        r,
        DMatrix::from_row_slice(3, 2, &[0.04, -0.01, 0.05, 0.03, 0.02, 0.0])
    );
    // F_1 = F0 * scale for a, the model's strength for b; A_1 = R_1 diag(F_1).
    assert_eq!(b.strengths_at(1).as_slice(), [80.0, 25.0]);
    assert_eq!(b.torque_matrix_at(1)[(1, 0)], 0.05 * 80.0);
    assert_eq!(b.passive_forces_at(0).as_slice(), [10.0, 0.0]);
    // R_0's column a: q1 0.02 and q2 0.03 (the motion's), q3 0.02 (the model's).
    assert_eq!(b.passive_torques_at(0).as_slice(), [0.2, 0.3, 0.2]);
    assert_eq!(b.length_change(0, 0), Some(0.195 - 0.20));
    assert_eq!(b.length_change(1, 0), None);
    assert!(b.has_lengths(0) && !b.has_lengths(1));
    // -R dq over interval 0: q1 moves 10 deg with mean r = 0.03.
    let want = -0.03 * 10f64.to_radians();
    assert!((b.length_change_from_moment_arms(0, 0) - want).abs() < 1e-15);
    // q3 has no column, so J_k is not known in the model's dofs.
    assert_eq!(b.jacobian_at(0), None);
    let model2 = LimbModel::from_value(&json!({"name": "t", "dofs": ["q1", "q2"],
        "muscles": [{"name": "a", "max_isometric_force": 1.0}], "moment_arms": [[0.01], [0.02]]}))
    .unwrap();
    let b2 = motion.bind(&model2).unwrap();
    assert_eq!(
        b2.jacobian_at(2).unwrap(),
        DMatrix::from_row_slice(6, 2, &[2., 1., 6., 3., 0., 0., 0., 0., 0., 0., 1., 1.])
    );
}
