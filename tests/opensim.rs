//! OpenSim models and motions: the Python package's test suite (converter,
//! client) against a real server, and the service's handling of real OpenSim
//! motion files (columns beyond the model's dofs, translational coordinates)
//! over HTTP on both backends.

use crate::common;
#[path = "common/python.rs"]
pub(crate) mod python;

use common::{Backend, Server, client, post_job, post_model, wait_job};
use python::{opensim_dir, repo, run_python};
use serde_json::{Value, json};

/// `pytest python/tests` in the package's virtual environment (set up on first
/// use, see tests/common/python.rs) against a server on SQLite.
#[test]
fn python_suite() {
    let server = Server::start(&[]);
    let (ok, out) = run_python(
        &repo().join("python"),
        &["-m", "pytest", "-q", "-p", "no:cacheprovider", "tests"],
        &[
            ("MUSCLEFEAS_URL", server.url("")),
            ("MUSCLEFEAS_OPENSIM", opensim_dir().display().to_string()),
        ],
    );
    println!("{out}");
    assert!(ok, "pytest failed:\n{out}");
}

/// The columns of an OpenSim .mot file: labels (time first) and rows.
fn read_mot(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = text.lines().skip_while(|l| l.trim() != "endheader").skip(1);
    let labels = lines
        .next()
        .unwrap()
        .split('\t')
        .map(|s| s.trim().to_string())
        .collect();
    let rows = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect())
        .collect();
    (labels, rows)
}

/// The raw inverse-kinematics walk (23 coordinates, rotations in degrees,
/// pelvis translations in metres) with a hand-made model of four dofs, one
/// translational (pelvis_tx) and one the file lacks: the other 21 columns are
/// ignored and reported, the missing dof is held still, and the velocities
/// equal -sum_i r_ij dq_i / (dt l_o) computed here from the file's numbers,
/// with dq in rad for the rotational dofs and in m for pelvis_tx (1e-9 relative).
async fn raw_walk_with_a_partial_model(backend: Backend) {
    let server = Server::on(backend, &[]);
    let c = client();
    let r = [[0.03, -0.02], [0.5, -0.25], [0.0, 0.04], [0.01, 0.02]];
    let model = json!({
        "name": "walk-partial", "dofs": ["hip_flexion_r", "pelvis_tx", "knee_angle_r", "not_in_file"],
        "dof_kinds": ["rotational", "translational", "rotational", "rotational"],
        "muscles": [{"name": "a", "max_isometric_force": 100.0, "optimal_fiber_length": 0.1},
                    {"name": "b", "max_isometric_force": 100.0, "optimal_fiber_length": 0.05}],
        "moment_arms": r,
    });
    let model_id = post_model(&c, &server, serde_json::to_vec(&model).unwrap()).await;
    let text = std::fs::read_to_string(opensim_dir().join("subject01_walk1_ik.mot")).unwrap();
    let resp = c
        .post(server.url("/v1/motions"))
        .header("content-type", "text/plain")
        .body(text.clone())
        .send()
        .await
        .unwrap();
    assert!(resp.status().is_success(), "{}", resp.text().await.unwrap());
    let motion: Value = resp.json().await.unwrap();
    let job = post_job(
        &c,
        &server,
        &json!({"kind": "fiber_velocity", "model": model_id,
        "motion": motion["id"]}),
    )
    .await;
    let done = wait_job(&c, &server, job["id"].as_str().unwrap(), 120).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let res = common::get_json(
        &c,
        server.url(&format!("/v1/jobs/{}/result", job["id"].as_str().unwrap())),
    )
    .await;

    let (labels, rows) = read_mot(&text);
    let cols = &res["motion_columns"];
    assert_eq!(
        cols["used"],
        json!(["pelvis_tx", "hip_flexion_r", "knee_angle_r"])
    );
    assert_eq!(cols["missing"], json!(["not_in_file"]));
    let ignored: Vec<&str> = labels[1..]
        .iter()
        .map(String::as_str)
        .filter(|l| !["pelvis_tx", "hip_flexion_r", "knee_angle_r"].contains(l))
        .collect();
    assert_eq!(cols["ignored"], json!(ignored));
    assert_eq!(ignored.len(), 20);

    let col = |name: &str| labels.iter().position(|l| l == name).unwrap();
    let (hip, tx, knee) = (col("hip_flexion_r"), col("pelvis_tx"), col("knee_angle_r"));
    let lo = [0.1, 0.05];
    for (j, name) in ["a", "b"].iter().enumerate() {
        let got = res["nominal"][name].as_array().unwrap();
        assert_eq!(got.len(), rows.len() - 1);
        for k in 0..rows.len() - 1 {
            let d = |c: usize| rows[k + 1][c] - rows[k][c];
            let dt = rows[k + 1][0] - rows[k][0];
            let want =
                -(r[0][j] * d(hip).to_radians() + r[1][j] * d(tx) + r[2][j] * d(knee).to_radians())
                    / (dt * lo[j]);
            let g = got[k].as_f64().unwrap();
            assert!(
                (g - want).abs() <= 1e-9 * want.abs().max(1e-6),
                "{name} interval {k}: {g} vs {want}"
            );
        }
    }
}

on_both_backends!(raw_walk_with_a_partial_model);

/// A motion none of whose columns is a model dof is refused at submission,
/// naming the motion's /dofs; an unknown dof kind is refused naming /dof_kinds/i.
async fn unusable_motion_and_bad_kind(backend: Backend) {
    let server = Server::on(backend, &[]);
    let c = client();
    let model = json!({"name": "m", "dofs": ["q"], "muscles": [{"name": "a",
        "max_isometric_force": 1.0, "optimal_fiber_length": 0.1}], "moment_arms": [[0.01]]});
    let model_id = post_model(&c, &server, serde_json::to_vec(&model).unwrap()).await;
    let resp = c
        .post(server.url("/v1/motions"))
        .header("content-type", "text/plain")
        .body("x\ninDegrees=yes\nendheader\ntime\tother\n0\t1\n0.1\t2\n")
        .send()
        .await
        .unwrap();
    let motion: Value = resp.json().await.unwrap();
    let r = common::send_job(
        &c,
        &server,
        &json!({"kind": "fiber_velocity", "model": model_id,
        "motion": motion["id"]}),
    )
    .await;
    let p = common::problem(r, 422).await;
    assert_eq!(common::paths(&p), ["/motion"], "{p}");
    let message = p["errors"][0]["message"].as_str().unwrap();
    assert!(
        message.contains("/dofs") && message.contains("none of the motion's columns (other)"),
        "{p}"
    );
    let mut bad = model.clone();
    bad["dof_kinds"] = json!(["prismatic"]);
    let r = common::send_model(&c, &server, serde_json::to_vec(&bad).unwrap()).await;
    let p = common::problem(r, 422).await;
    assert_eq!(common::paths(&p), ["/dof_kinds/0"], "{p}");
}

on_both_backends!(unusable_motion_and_bad_kind);

/// A pendulum's joint moments by OpenSim's InverseDynamicsTool, written by
/// `musclefeas-opensim torques` (python/tests/edits.py builds the model: mass
/// m 2 kg, centre of mass l 0.5 m below the pin, inertia I 0.01 kg m^2 about
/// it), read back as a task: tau at times between the file's rows (linear
/// interpolation) equals the closed form tau = (I + m l^2) q'' + m g l sin q
/// for q = 0.6 sin(2 pi t), within 0.5 % of the peak moment away from the ends
/// (the tool differentiates a spline of q; the 5 ms rows add O(dt^2)).
#[test]
fn inverse_dynamics_output_is_read_as_a_task() {
    let dir = tempfile::tempdir().unwrap();
    let script = r#"
import pathlib, sys
import numpy as np
sys.path.insert(0, "tests")
import edits
from musclefeas.convert.cli import main
out = pathlib.Path(sys.argv[1])
model, _ = edits.pendulum(out)
t = np.arange(0, 1.0 + 1e-9, 0.005)
rows = np.column_stack([t, 0.6 * np.sin(2 * np.pi * t)]).tolist()
mot = edits.mot(out, "swing", ["swing"], rows, in_degrees=False)
sys.exit(main(["torques", model, mot, "-o", str(out / "id.sto")]))
"#;
    let (ok, out) = run_python(
        &repo().join("python"),
        &["-c", script, &dir.path().display().to_string()],
        &[],
    );
    assert!(ok, "torques failed:\n{out}");
    let text = std::fs::read_to_string(dir.path().join("id.sto")).unwrap();
    let task = musclefeas::model::Task::from_opensim(&text).unwrap();
    let musclefeas::model::task::Load::GeneralizedForces {
        dofs, dof_kinds, ..
    } = &task.load
    else {
        panic!("{task:?}")
    };
    assert_eq!(dofs, &["swing"]);
    assert_eq!(
        dof_kinds.as_deref(),
        Some(&[musclefeas::model::DofKind::Rotational][..])
    );
    assert_eq!(task.n_frames(), 201);
    let (m, l, i, g) = (2.0, 0.5, 0.01, 9.80665);
    let w = 2.0 * std::f64::consts::PI;
    let closed = |t: f64| {
        let q = 0.6 * (w * t).sin();
        (i + m * l * l) * (-0.6 * w * w * (w * t).sin()) + m * g * l * q.sin()
    };
    let peak = (0..=1000)
        .map(|k| closed(k as f64 / 1000.0).abs())
        .fold(0.0, f64::max);
    let mut t = 0.05;
    while t < 0.95 {
        let tau = task.at(t).unwrap()[0];
        assert!(
            (tau - closed(t)).abs() <= 0.005 * peak,
            "t {t}: {tau} vs {}",
            closed(t)
        );
        t += 0.0123;
    }
    assert!(task.at(1.2).is_err());
}
