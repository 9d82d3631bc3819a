"""musclefeas-opensim as a user runs it: JSON on stdout (OpenSim's log kept
off it), and for each bad input exit status 2, a message naming the problem
(with the nearest existing names) and nothing written."""

import json
import os
import subprocess
import sys

import edits
import numpy as np
import pytest
from conftest import ARM26, GAIT, LEG6, RIGHT_LEG, WALK

CLI = os.path.join(os.path.dirname(sys.executable), "musclefeas-opensim")


def run(*args):
    return subprocess.run([CLI, *args], capture_output=True, text=True, timeout=600)


def test_model_json_on_stdout_is_a_valid_model():
    p = run(
        "model",
        ARM26,
        "--dofs",
        "r_shoulder_elev,r_elbow_flex",
        "--endpoint",
        "r_ulna_radius_hand",
        "--posture",
        "r_elbow_flex=90",
        "--muscles",
        "BIClong,TRIlong",
        "--name",
        "arm",
    )
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)  # nothing but the JSON
    assert doc["name"] == "arm" and [m["name"] for m in doc["muscles"]] == ["BIClong", "TRIlong"]
    assert doc["posture_deg"] == [0.0, pytest.approx(90.0)]


def test_output_file_is_written_whole(tmp_path):
    out = tmp_path / "arm.json"
    p = run("model", ARM26, "--dofs", "r_elbow_flex", "--endpoint", "r_ulna_radius_hand", "-o", str(out))
    assert p.returncode == 0, p.stderr
    assert p.stdout == ""
    assert json.loads(out.read_text())["dofs"] == ["r_elbow_flex"]
    assert [f.name for f in tmp_path.iterdir()] == ["arm.json"]


def locked_copy(tmp_path):
    """gait2392 with mtp_angle_r locked (the .osim text changed in a temporary copy)."""
    text = open(GAIT).read()
    start = text.index('<Coordinate name="mtp_angle_r">')
    end = text.index("</Coordinate>", start)
    block = text[start:end].replace("<locked>false</locked>", "<locked>true</locked>")
    assert "<locked>true</locked>" in block
    path = tmp_path / "gait-locked.osim"
    path.write_text(text[:start] + block + text[end:])
    return str(path)


def trimmed_motion(tmp_path):
    """The walk without its knee_angle_r column."""
    lines = open(WALK).read().splitlines()
    head = lines.index("endheader") + 1
    labels = lines[head].split("\t")
    k = labels.index("knee_angle_r")
    rows = [lines[head]] + lines[head + 1 :]
    out = lines[:head] + ["\t".join(x for i, x in enumerate(r.split("\t")) if i != k) for r in rows]
    out = [ln.replace("nColumns=24", "nColumns=23") for ln in out]
    path = tmp_path / "walk-no-knee.mot"
    path.write_text("\n".join(out) + "\n")
    return str(path)


LEG = ",".join(RIGHT_LEG)


def switched_off_copy(tmp_path):
    """leg6dof9musc with soleus_r switched off and a CoordinateActuator."""
    text = edits.add_forces(
        edits.disable(open(LEG6).read(), "soleus_r"), edits.coordinate_actuator("reserve_knee", "knee_angle_r")
    )
    return edits.write(tmp_path, text, "leg6-off.osim")


def test_warnings_go_to_stderr_and_the_report_into_the_file():
    p = run(
        "model",
        ARM26,
        "--dofs",
        "r_shoulder_elev,r_elbow_flex",
        "--endpoint",
        "r_ulna_radius_hand",
        "--posture",
        "r_shoulder_elev=30,r_elbow_flex=90",
        "--muscles",
        "all",
        "--moment-arms",
        "path",
    )
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["conversion"]["moment_arms"] == "path"
    assert any(e["muscle"] == "BIClong" for e in doc["conversion"]["moment_arm_disagreements"])
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("musclefeas-opensim: warning: ")]
    assert len(lines) == len(doc["conversion"]["warnings"]) >= 2
    assert any("BIClong about r_shoulder_elev" in ln for ln in lines)


def test_motion_writes_the_frames(tmp_path):
    mot = edits.mot(tmp_path, "two", ["r_shoulder_elev", "r_elbow_flex"], [[0, 10, 40], [0.1, 12, 45]])
    p = run(
        "motion",
        ARM26,
        mot,
        "--dofs",
        "r_shoulder_elev,r_elbow_flex",
        "--endpoint",
        "r_ulna_radius_hand",
        "--station",
        "0,-0.2,0",
        "--strengths",
        "physiology",
        "--muscles",
        "BRA",
    )
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    for key in ("lengths", "force_scales", "passive_forces"):
        assert len(doc[key]) == 2 and len(doc[key][0]) == 1, key
    assert np.shape(doc["endpoint_jacobians"]) == (2, 6, 2)


@pytest.mark.parametrize(
    "case",
    [
        "unknown_coordinate",
        "unknown_body",
        "unknown_muscle",
        "locked",
        "dependent",
        "missing_column",
        "unloadable",
        "missing_file",
        "posture_unknown",
        "disabled",
        "not_a_muscle",
        "clamped",
        "tolerance",
        "motion_endpoint",
        "torques_missing",
    ],
)
def test_bad_inputs_exit_2_with_a_clear_message(case, tmp_path):
    out = tmp_path / "out.json"
    args, expect = {
        "unknown_coordinate": (
            ["model", GAIT, "--dofs", "hip_flexion_r,knee_angel_r", "--endpoint", "calcn_r"],
            ["unknown coordinate 'knee_angel_r'", "knee_angle_r"],
        ),
        "unknown_body": (
            ["model", GAIT, "--dofs", LEG, "--endpoint", "calcaneus_r"],
            ["unknown body 'calcaneus_r'", "calcn_r"],
        ),
        "unknown_muscle": (
            ["model", GAIT, "--dofs", LEG, "--endpoint", "calcn_r", "--muscles", "soleus_r,solues_r"],
            ["unknown muscle 'solues_r'", "soleus_r"],
        ),
        "locked": (
            ["model", locked_copy(tmp_path), "--dofs", LEG, "--endpoint", "calcn_r"],
            ["'mtp_angle_r' is locked"],
        ),
        "dependent": (
            ["model", LEG6, "--dofs", "knee_angle_pat_r", "--endpoint", "patella_r"],
            ["'knee_angle_pat_r' is dependent", "knee_angle_r"],
        ),
        "missing_column": (
            ["motion", GAIT, trimmed_motion(tmp_path), "--dofs", LEG],
            ["no column for dof 'knee_angle_r'"],
        ),
        "unloadable": (
            ["model", str(tmp_path / "broken.osim"), "--dofs", "a", "--endpoint", "b"],
            ["OpenSim cannot load"],
        ),
        "missing_file": (
            ["model", str(tmp_path / "none.osim"), "--dofs", "a", "--endpoint", "b"],
            ["none.osim: no such file"],
        ),
        "posture_unknown": (
            ["model", GAIT, "--dofs", LEG, "--endpoint", "calcn_r", "--posture", "knee=10"],
            ["unknown coordinate 'knee'"],
        ),
        "disabled": (
            [
                "model",
                switched_off_copy(tmp_path),
                "--dofs",
                "knee_angle_r",
                "--endpoint",
                "tibia_r",
                "--muscles",
                "soleus_r",
            ],
            ["muscle 'soleus_r' is disabled in the model"],
        ),
        "not_a_muscle": (
            [
                "model",
                switched_off_copy(tmp_path),
                "--dofs",
                "knee_angle_r",
                "--endpoint",
                "tibia_r",
                "--muscles",
                "reserve_knee",
            ],
            ["'reserve_knee' is a CoordinateActuator, not a muscle"],
        ),
        "clamped": (
            ["model", LEG6, "--dofs", "knee_angle_r", "--endpoint", "tibia_r", "--posture", "knee_angle_r=30"],
            ["'knee_angle_r' is 30, beyond its range", "clamped"],
        ),
        "tolerance": (
            ["model", LEG6, "--dofs", "knee_angle_r", "--endpoint", "tibia_r", "--moment-arm-tolerance", "-1"],
            ["expected a number > 0"],
        ),
        "motion_endpoint": (
            ["motion", GAIT, WALK, "--dofs", LEG, "--endpoint", "calcaneus_r"],
            ["unknown body 'calcaneus_r'"],
        ),
        "torques_missing": (["torques", LEG6, str(tmp_path / "none.mot")], ["none.mot: no such file"]),
    }[case]
    (tmp_path / "broken.osim").write_text('<OpenSimDocument Version="40000"><Model name="x"><BodySet>')
    p = run(*args, "-o", str(out))
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    for e in expect:
        assert e in p.stderr, p.stderr[-2000:]
    assert p.stdout == ""
    assert not out.exists()
    assert "Traceback" not in p.stderr


def test_unwritable_output_exits_2(tmp_path):
    p = run(
        "model",
        ARM26,
        "--dofs",
        "r_elbow_flex",
        "--endpoint",
        "r_ulna_radius_hand",
        "-o",
        str(tmp_path / "no" / "such" / "dir.json"),
    )
    assert p.returncode == 2 and "cannot write" in p.stderr and "Traceback" not in p.stderr


def test_argument_errors_exit_2():
    p = run("model", GAIT, "--dofs", LEG, "--endpoint", "calcn_r", "--station", "1,2")
    assert p.returncode == 2 and "three numbers" in p.stderr
    p = run("model", GAIT, "--dofs", LEG)
    assert p.returncode == 2 and "--endpoint" in p.stderr
