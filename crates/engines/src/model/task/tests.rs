//! Tasks: both forms, interpolation, and their faults.

use super::*;

fn paths(e: Invalid) -> Vec<String> {
    e.0.into_iter().map(|e| e.path).collect()
}

fn leg() -> LimbModel {
    LimbModel::from_value(&json!({"name": "leg", "dofs": ["knee", "pelvis_tx"],
        "dof_kinds": ["rotational", "translational"],
        "muscles": [{"name": "a", "max_isometric_force": 1.0}], "moment_arms": [[0.01], [0.5]]}))
    .unwrap()
}

/// An inverse-dynamics output as OpenSim writes it (header, `_moment` and
/// `_force` columns), plus a column that is not a generalized force.
const ID_STO: &str = "Inverse Dynamics Generalized Forces\nversion=1\nnRows=3\nnColumns=5\ninDegrees=no\nendheader\n\
time\tpelvis_tx_force\tknee_moment\thip_moment\tnote\n\
0.5\t10\t-20\t1\t0\n0.6\t12\t-10\t2\t0\n0.8\t0\t30\t3\t0\n";

#[test]
fn json_round_trips_and_interpolates_linearly() {
    let v = json!({"name": "t", "source": "hand", "times": [0, 0.1, 0.3], "dofs": ["knee", "pelvis_tx"],
                   "generalized_forces": [[0, 1], [10, 3], [-10, 3]]});
    let t = Task::from_value(&v).unwrap();
    assert_eq!(Task::from_value(&t.to_canonical_json()).unwrap(), t);
    assert_eq!(t.at(0.0).unwrap(), [0.0, 1.0]);
    assert_eq!(t.at(0.3).unwrap(), [-10.0, 3.0]);
    // 0.05: halfway between rows 0 and 1; 0.25: three quarters from row 1 to 2.
    let mid = t.at(0.05).unwrap();
    assert!((mid[0] - 5.0).abs() < 1e-12 && (mid[1] - 2.0).abs() < 1e-12);
    let late = t.at(0.25).unwrap();
    assert!((late[0] + 5.0).abs() < 1e-12, "{late:?}");
    // Outside the range: refused naming the time and the range.
    let e = t.at(0.31).unwrap_err();
    assert_eq!(e.0[0].path, "/times");
    assert!(
        e.0[0].message.contains("0.31") && e.0[0].message.contains("[0, 0.3]"),
        "{e:?}"
    );
    assert!(t.at(-1e-3).is_err() && t.at(f64::NAN).is_err());
    // Within the slack of an end: the end's value.
    assert_eq!(t.at(0.3 + 1e-12).unwrap(), [-10.0, 3.0]);
    // In model order, with the model's dofs.
    let tau = t.generalized_forces_at(&leg(), 0.05).unwrap().unwrap();
    assert!((tau[0] - 5.0).abs() < 1e-12 && (tau[1] - 2.0).abs() < 1e-12);
    assert!(t.wrench_at(0.0).is_none());
}

#[test]
fn endpoint_forces_give_wrenches() {
    let t = Task::from_value(&json!({"name": "push", "times": [0, 1],
                                     "endpoint_force": [[0, -50, 0], [0, -70, 10]]}))
    .unwrap();
    assert_eq!(
        t.wrench_at(0.5).unwrap().unwrap(),
        [0.0, -60.0, 5.0, 0.0, 0.0, 0.0]
    );
    assert!(t.generalized_forces_at(&leg(), 0.5).is_none());
    assert_eq!(Task::from_value(&t.to_canonical_json()).unwrap(), t);
    let w = Task::from_value(&json!({"name": "w", "times": [2],
                                     "endpoint_force": [[1, 2, 3, 4, 5, 6]]}))
    .unwrap();
    assert_eq!(
        w.wrench_at(2.0).unwrap().unwrap(),
        [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    );
    assert!(w.at(2.5).is_err());
}

#[test]
fn faults_are_named_by_their_field() {
    let v = json!({"name": "t", "times": [0, 0.1, 0.1], "dofs": ["a", "a"],
                   "generalized_forces": [[0, 1], [1, "x"], [2, 3]], "extra": 1});
    assert_eq!(
        paths(Task::from_value(&v).unwrap_err()),
        ["/extra", "/times/2", "/dofs/1", "/generalized_forces/1/1"]
    );
    let v = json!({"name": "t", "times": [0, 1], "generalized_forces": [[0], [1]]});
    assert_eq!(paths(Task::from_value(&v).unwrap_err()), ["/dofs"]);
    let v = json!({"name": "t", "times": [0, 1], "endpoint_force": [[0, 1, 2], [0, 1]],
                   "dofs": ["a"]});
    assert_eq!(
        paths(Task::from_value(&v).unwrap_err()),
        ["/dofs", "/endpoint_force/1"]
    );
    let v = json!({"name": "t", "times": [0], "endpoint_force": [[0, 1]]});
    assert_eq!(
        paths(Task::from_value(&v).unwrap_err()),
        ["/endpoint_force/0"]
    );
    let v = json!({"name": "t", "times": [0], "endpoint_force": [[0, 1, 2]],
                   "generalized_forces": [[1]]});
    assert_eq!(
        paths(Task::from_value(&v).unwrap_err()),
        ["/endpoint_force"]
    );
    let v = json!({"name": "t", "times": [], "dofs": ["a"], "generalized_forces": []});
    assert_eq!(paths(Task::from_value(&v).unwrap_err()), ["/times"]);
    let v = json!({"name": "t", "times": [0], "dofs": ["a"], "dof_kinds": ["sliding"],
                   "generalized_forces": [[1]]});
    assert_eq!(paths(Task::from_value(&v).unwrap_err()), ["/dof_kinds/0"]);
    // JSON has no NaN, and a number beyond f64 is malformed JSON (an HTTP 400).
    assert!(Task::from_bytes(b"{\"name\": \"t\", \"times\": [1e999]}").is_err());
}

#[test]
fn opensim_inverse_dynamics_output_is_read_as_it_comes() {
    let t = Task::from_opensim(ID_STO).unwrap();
    assert_eq!(t.name, "Inverse Dynamics Generalized Forces");
    let Load::GeneralizedForces {
        dofs,
        dof_kinds,
        values,
    } = &t.load
    else {
        panic!("{t:?}")
    };
    assert_eq!(dofs, &["pelvis_tx", "knee", "hip"]);
    let kinds = dof_kinds.as_ref().unwrap();
    assert_eq!(
        kinds,
        &[
            DofKind::Translational,
            DofKind::Rotational,
            DofKind::Rotational
        ]
    );
    assert_eq!(values[2], [0.0, 30.0, 3.0]);
    assert_eq!(t.ignored_columns, ["note"]);
    assert_eq!(Task::from_value(&t.to_canonical_json()).unwrap(), t);
    assert_eq!(Task::from_bytes(ID_STO.as_bytes()).unwrap(), t);
    // tau in the model's order (knee, pelvis_tx); hip is ignored.
    let tau = t.generalized_forces_at(&leg(), 0.7).unwrap().unwrap();
    assert!(
        (tau[0] - 10.0).abs() < 1e-12 && (tau[1] - 6.0).abs() < 1e-12,
        "{tau}"
    );
    assert_eq!(t.columns_for(&leg()).unwrap().1, ["hip"]);
    // A model dof without a column, and a kind that differs, are named.
    let mut other = leg();
    other.dofs[0] = "ankle".into();
    let e = t.columns_for(&other).unwrap_err();
    assert_eq!(paths(e.clone()), ["/dofs"]);
    assert!(e.0[0].message.contains("\"ankle\""), "{e:?}");
    let mut rot = leg();
    rot.dof_kinds[1] = DofKind::Rotational;
    assert_eq!(paths(t.columns_for(&rot).unwrap_err()), ["/dof_kinds/0"]);
}

#[test]
fn opensim_faults_name_line_and_column() {
    let nan = ID_STO.replace("0.6\t12", "0.6\tnan");
    assert_eq!(
        paths(Task::from_opensim(&nan).unwrap_err()),
        ["line 9, column pelvis_tx_force"]
    );
    let none = "id\nendheader\ntime\ta\tb\n0\t1\t2\n";
    let e = Task::from_opensim(none).unwrap_err();
    assert!(
        e.0[0].message.contains("no generalized-force columns"),
        "{e:?}"
    );
    let twice = "id\nendheader\ntime\tq_moment\tq_force\n0\t1\t2\n";
    assert_eq!(
        paths(Task::from_opensim(twice).unwrap_err()),
        ["line 3, column q_force"]
    );
    let backwards = "id\nendheader\ntime\tq_moment\n0.2\t1\n0.1\t2\n";
    assert_eq!(
        paths(Task::from_opensim(backwards).unwrap_err()),
        ["line 5, column time"]
    );
}
