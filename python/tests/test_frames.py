"""The motion command's per-frame output for the motion analyses, against
OpenSim on a separate model instance: endpoint Jacobians (central
differences of the station's position and the body's orientation), lengths
(getLength), force scales and passive forces (the muscle's own multipliers
at fibre-tendon equilibrium, activation 1, speeds zero); and the torques
command (OpenSim's InverseDynamicsTool) against a pendulum's closed form."""

import math
import os
import subprocess
import sys

import edits
import numpy as np
import opensim
import pytest
from conftest import GAIT, WALK
from reference import Reference

from musclefeas.convert import convert_motion

DOFS = ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"]
MUSCLES = ["soleus_r", "med_gas_r", "tib_ant_r", "vas_int_r", "semimem_r"]
#: Three postures (deg): standing, a stretched calf (knee straight, ankle
#: dorsiflexed: passive forces), a deep flexion.
ROWS = [[0.0, 0, 0, 0], [0.05, 10, -2, 25], [0.1, 60, -100, -30]]


@pytest.fixture(scope="module")
def frames(tmp_path_factory, gait):
    path = edits.mot(tmp_path_factory.mktemp("frames"), "three", DOFS, ROWS)
    return convert_motion(
        gait, path, DOFS, muscles=MUSCLES, endpoint="calcn_r", station=(0.05, 0.0, 0.01), strengths="physiology"
    )


def posture(row):
    return {d: math.radians(v) for d, v in zip(DOFS, row[1:])}


def test_jacobians_are_central_differences_of_the_station(frames):
    ref = Reference(GAIT)
    station, h = (0.05, 0.0, 0.01), 1e-5
    assert len(frames["endpoint_jacobians"]) == len(ROWS)
    for row, jac in zip(ROWS, frames["endpoint_jacobians"]):
        jac = np.array(jac)
        assert jac.shape == (6, len(DOFS))
        base = posture(row)
        ref.pose(base)
        rot0 = ref.rotation("calcn_r")
        for i, d in enumerate(DOFS):
            pos, rot = [], []
            for sgn in (1, -1):
                ref.pose({**base, d: base[d] + sgn * h})
                pos.append(ref.station("calcn_r", station))
                rot.append(ref.rotation("calcn_r"))
            w = (rot[0] - rot[1]) / (2 * h) @ rot0.T
            np.testing.assert_allclose(jac[:3, i], (pos[0] - pos[1]) / (2 * h), rtol=0, atol=1e-6)
            np.testing.assert_allclose(jac[3:, i], [w[2, 1], w[0, 2], w[1, 0]], rtol=0, atol=1e-6)


def test_lengths_and_strengths_are_opensims_at_equilibrium(frames):
    """Lengths equal getLength; at equilibrium with activation 1 and every
    speed zero, force scales equal getActiveFiberForceAlongTendon / F0, which is
    getActiveForceLengthMultiplier x getCosPennationAngle where the fibre is
    not held at its shortest length, and passive forces equal
    getPassiveFiberForceAlongTendon; there F0 x scale + passive is the tendon
    force at full activation (getTendonForce). med_gas_r in the deep flexion
    is shorter than its shortest fibre-tendon length: OpenSim gives it no
    active force, and the converter says so."""
    ref = Reference(GAIT)
    ms = ref.model.getMuscles()
    assert frames["muscles"] == MUSCLES
    passive_seen, at_min = 0.0, []
    for k, row in enumerate(ROWS):
        ref.pose(posture(row))
        s = ref.state
        for c in range(ref.cs.getSize()):
            ref.cs.get(c).setSpeedValue(s, 0.0)
        for m in MUSCLES:
            ms.get(m).setActivation(s, 1.0)
        ref.model.equilibrateMuscles(s)
        ref.model.realizeDynamics(s)
        for j, m in enumerate(MUSCLES):
            mus = ms.get(m)
            f0 = mus.getMaxIsometricForce()
            scale, passive = frames["force_scales"][k][j], frames["passive_forces"][k][j]
            assert frames["lengths"][k][j] == pytest.approx(mus.getLength(s), abs=1e-12)
            assert scale == pytest.approx(mus.getActiveFiberForceAlongTendon(s) / f0, rel=1e-9, abs=1e-12)
            assert passive == pytest.approx(mus.getPassiveFiberForceAlongTendon(s), rel=1e-9, abs=1e-9)
            curve = mus.getActiveForceLengthMultiplier(s) * mus.getCosPennationAngle(s)
            if abs(scale - curve) > 1e-6:
                at_min.append((m, k))
                continue
            # The force-velocity multiplier is 1 to the equilibrium's tolerance (4e-9 measured).
            assert scale == pytest.approx(curve, rel=1e-8)
            assert f0 * scale + passive == pytest.approx(mus.getTendonForce(s), rel=1e-6)
            passive_seen = max(passive_seen, passive)
    assert passive_seen > 10.0  # the stretched calf is not slack
    assert at_min == [("med_gas_r", 2)] and frames["force_scales"][2][1] == 0.0
    assert any(w.startswith("med_gas_r's fibre is at its shortest length") for w in frames["conversion"]["warnings"])
    assert "activation 1" in frames["source"]


def test_isometric_strengths_leave_the_frames_out(gait, tmp_path):
    out = convert_motion(gait, edits.mot(tmp_path, "two", DOFS, ROWS[:2]), DOFS, muscles=MUSCLES)
    assert "force_scales" not in out and "passive_forces" not in out and "endpoint_jacobians" not in out
    assert len(out["lengths"]) == 2


def test_torques_are_opensims_inverse_dynamics(tmp_path):
    """q(t) = 0.6 sin(2 pi t) rad at 200 Hz over 1 s: the tool's swing_moment
    equals the closed form within 0.5 % of its peak away from the ends (the
    tool differentiates a spline of q)."""
    path, (m, length, inertia) = edits.pendulum(tmp_path)
    t = np.arange(0, 1.0 + 1e-9, 0.005)
    q = 0.6 * np.sin(2 * np.pi * t)
    mot = edits.mot(tmp_path, "swing", ["swing"], np.column_stack([t, q]).tolist(), in_degrees=False)
    cli = os.path.join(os.path.dirname(sys.executable), "musclefeas-opensim")
    out = tmp_path / "id.sto"
    p = subprocess.run([cli, "torques", path, mot, "-o", str(out)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    table = opensim.TimeSeriesTable(str(out))
    assert list(table.getColumnLabels()) == ["swing_moment"]
    got_t = np.asarray(table.getIndependentColumn())
    got = table.getMatrix().to_numpy().ravel()
    qq = 0.6 * np.sin(2 * np.pi * got_t)
    qdd = -0.6 * (2 * np.pi) ** 2 * np.sin(2 * np.pi * got_t)
    want = (inertia + m * length**2) * qdd + m * 9.80665 * length * np.sin(qq)
    inner = (got_t > 0.05) & (got_t < 0.95)
    err = np.abs(got - want)[inner]
    assert err.max() <= 0.005 * np.abs(want).max(), err.max()
    np.testing.assert_allclose(got_t, t, atol=1e-9)


def test_inverse_dynamics_leaves_the_model_as_it_was(tmp_path):
    """OpenSim's InverseDynamicsTool switches the muscles off in the model it
    runs on: the converter gives it a copy, so the same loaded model still
    converts motions with its muscles afterwards."""
    from musclefeas.convert import load
    from musclefeas.convert.dynamics import inverse_dynamics

    om = load(GAIT)
    assert "knee_angle_r_moment" in inverse_dynamics(om, WALK)
    assert all(om.applies_force(m) for m in MUSCLES)
    mot = edits.mot(tmp_path, "three", DOFS, ROWS)
    assert convert_motion(om, mot, DOFS)["muscles"][:1] != []
