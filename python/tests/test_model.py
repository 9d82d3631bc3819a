"""The model command's numbers against OpenSim's own computations on a separate
model instance: moment arms (computeMomentArm, and -dL/dq by central
differences of path lengths), the endpoint Jacobian (central differences of the
station's position and the body's orientation), strengths and fibre lengths
(the .osim XML itself)."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import ARM26, GAIT, LEG6, RIGHT_LEG
from reference import Reference

from musclefeas.convert import AUTO_THRESHOLD, convert_model, load

# (file, dofs, endpoint, station, postures in degrees / metres)
CASES = [
    (
        ARM26,
        ["r_shoulder_elev", "r_elbow_flex"],
        "r_ulna_radius_hand",
        (0.0, -0.2, 0.0),
        [{}, {"r_shoulder_elev": 30, "r_elbow_flex": 90}, {"r_shoulder_elev": -10, "r_elbow_flex": 140}],
    ),
    # pelvis_tx is translational; knee_angle_r drives the coupled knee_angle_pat_r.
    (
        LEG6,
        ["pelvis_tx", "hip_flexion_r", "knee_angle_r", "ankle_angle_r"],
        "calcn_r",
        (0.1, 0.0, 0.0),
        [
            {},
            {"pelvis_tx": 0.3, "hip_flexion_r": 40, "knee_angle_r": -60, "ankle_angle_r": -10},
            {"hip_flexion_r": -10, "knee_angle_r": -100, "ankle_angle_r": 20},
        ],
    ),
    (
        GAIT,
        RIGHT_LEG,
        "calcn_r",
        (0.0, 0.0, 0.0),
        [
            {},
            {"hip_flexion_r": 20, "knee_angle_r": -30, "ankle_angle_r": 10},
            {
                "hip_flexion_r": 50,
                "hip_adduction_r": -10,
                "hip_rotation_r": 15,
                "knee_angle_r": -90,
                "ankle_angle_r": -20,
                "subtalar_angle_r": 10,
                "mtp_angle_r": 20,
                "pelvis_tilt": 10,
            },
        ],
    ),
]
# Muscles whose paths wrap over a surface at these postures.
WRAPPED = {ARM26: {"BIClong", "BRA", "TRIlong", "TRIlat", "TRImed"}}
PARAMS = [(f, d, e, s, p) for f, d, e, s, ps in CASES for p in ps]
IDS = [f"{f.rsplit('/', 1)[-1].split('.')[0]}-{i % 3}" for i, (f, *_) in enumerate(PARAMS)]

_loaded = {}


def loaded(path):
    if path not in _loaded:
        _loaded[path] = (load(path), Reference(path))
    return _loaded[path]


def to_internal(om, posture):
    return {k: math.radians(v) if om.kind(k) == "rotational" else v for k, v in posture.items()}


@pytest.mark.parametrize("path,dofs,endpoint,station,posture", PARAMS, ids=IDS)
def test_moment_arms_and_jacobian(path, dofs, endpoint, station, posture):
    om, ref = loaded(path)
    out = convert_model(om, dofs, endpoint, station, posture, muscles="all")
    q = to_internal(om, posture)
    ref.pose(q)
    names = [m["name"] for m in out["muscles"]]
    r = np.array(out["moment_arms"])
    assert r.shape == (len(dofs), len(names))
    # 1. OpenSim's computeMomentArm on its own instance: equal to 1e-9 m.
    want = np.array([[ref.moment_arm(m, d) for m in names] for d in dofs])
    np.testing.assert_allclose(r, want, rtol=0, atol=1e-9)
    # 2. Sign and coupling: r = -dL/dq by central differences (h = 1e-6), 1e-6 m.
    # computeMomentArm is the generalised force of a unit tension; where OpenSim
    # wraps a path over a surface its wrapping is not exactly length-minimising,
    # and the two differ: arm26's wrapping muscles by up to 2.9 % at these
    # postures (measured), so those get 5 % (same sign) instead.
    wrapped = WRAPPED.get(path, set())
    tol = np.array([0.05 if m in wrapped else 0.0 for m in names])
    h = 1e-6
    base = {**{d: ref.cs.get(d).getDefaultValue() for d in dofs}, **q}
    for i, d in enumerate(dofs):
        lens = []
        for sgn in (1, -1):
            ref.pose({**base, d: base[d] + sgn * h})
            lens.append(np.array([ref.length(m) for m in names]))
        fd = -(lens[0] - lens[1]) / (2 * h)
        bad = np.abs(r[i] - fd) > 1e-6 + tol * np.abs(fd)
        assert not bad.any(), f"-dL/d{d}: {[(names[j], r[i, j], fd[j]) for j in np.flatnonzero(bad)]}"
        assert np.all(np.sign(r[i][np.abs(fd) > 1e-4]) == np.sign(fd[np.abs(fd) > 1e-4]))
    # 3. Jacobian: central differences (h = 1e-5) of the station's position and
    # the body's orientation in ground, W = dR/dq R^T = [w]x; 1e-6.
    jac = np.array(out["endpoint_jacobian"])
    assert jac.shape == (6, len(dofs))
    h = 1e-5
    ref.pose(base)
    rot0 = ref.rotation(endpoint)
    for i, d in enumerate(dofs):
        pos, rot = [], []
        for sgn in (1, -1):
            ref.pose({**base, d: base[d] + sgn * h})
            pos.append(ref.station(endpoint, station))
            rot.append(ref.rotation(endpoint))
        v = (pos[0] - pos[1]) / (2 * h)
        w_skew = (rot[0] - rot[1]) / (2 * h) @ rot0.T
        w = np.array([w_skew[2, 1] - w_skew[1, 2], w_skew[0, 2] - w_skew[2, 0], w_skew[1, 0] - w_skew[0, 1]]) / 2
        np.testing.assert_allclose(jac[:3, i], v, rtol=0, atol=1e-6, err_msg=f"v per {d}")
        np.testing.assert_allclose(jac[3:, i], w, rtol=0, atol=1e-6, err_msg=f"w per {d}")
    # 4. Posture and kinds as the user gave them.
    for i, d in enumerate(dofs):
        expect = posture.get(d, math.degrees(base[d]) if om.kind(d) == "rotational" else base[d])
        assert out["posture_deg"][i] == pytest.approx(expect, abs=1e-9)
        assert out["dof_kinds"][i] == om.kind(d)


@pytest.mark.parametrize("path", [ARM26, LEG6, GAIT])
def test_strengths_and_fibre_lengths_equal_the_osim_file(path):
    om, _ = loaded(path)
    dofs = {ARM26: ["r_elbow_flex"], LEG6: ["knee_angle_r"], GAIT: ["knee_angle_r"]}[path]
    out = convert_model(om, dofs, om.model.getBodySet().get(0).getName(), muscles="all")
    xml = {}
    for el in ET.parse(path).getroot().iter():
        mif, lo = el.find("max_isometric_force"), el.find("optimal_fiber_length")
        if mif is not None and lo is not None:
            xml[el.get("name")] = (float(mif.text), float(lo.text))
    assert [m["name"] for m in out["muscles"]] == list(xml)
    for m in out["muscles"]:
        assert (m["max_isometric_force"], m["optimal_fiber_length"]) == xml[m["name"]]
        assert m["force_scale"] == 1.0


def test_auto_keeps_exactly_the_muscles_acting_on_a_dof(gait):
    posture = {"hip_flexion_r": 20, "knee_angle_r": -30}
    auto = convert_model(gait, RIGHT_LEG, "calcn_r", posture=posture)
    every = convert_model(gait, RIGHT_LEG, "calcn_r", posture=posture, muscles="all")
    r = np.array(every["moment_arms"])
    want = [m["name"] for j, m in enumerate(every["muscles"]) if np.abs(r[:, j]).max() > AUTO_THRESHOLD]
    assert [m["name"] for m in auto["muscles"]] == want
    assert len(want) == 43  # the right leg's muscles (SOURCES.md)
    assert all(m["name"].endswith("_r") for m in auto["muscles"])


def test_pennation_force_scale_is_the_fibre_geometry(gait):
    """cos(alpha) with the constant-thickness pennation model of Thelen 2003:
    sin(alpha) = l_o sin(alpha_o) / l_f, l_f the equilibrium fibre length."""
    out = convert_model(
        gait,
        ["ankle_angle_r"],
        "calcn_r",
        posture={"ankle_angle_r": 10},
        muscles=["soleus_r", "med_gas_r", "tib_ant_r"],
        force_scale="pennation",
    )
    for m in out["muscles"]:
        mus = gait.muscle[m["name"]]
        lf = mus.getFiberLength(gait.state)
        sin_a = mus.getOptimalFiberLength() * math.sin(mus.getPennationAngleAtOptimalFiberLength()) / lf
        assert m["force_scale"] == pytest.approx(math.sqrt(1 - sin_a**2), abs=1e-12)
        assert 0 < m["force_scale"] <= 1


def test_source_names_file_credits_version_and_posture(gait):
    import opensim

    out = convert_model(gait, ["knee_angle_r"], "tibia_r", posture={"knee_angle_r": -45})
    src = out["source"]
    assert "gait2392_thelen2003muscle.osim" in src
    assert "Delp" in src and "Publications:" in src
    assert f"OpenSim {opensim.__version__}" in src
    assert "knee_angle_r=-45" in src
    assert out["posture_deg"] == [pytest.approx(-45)]
