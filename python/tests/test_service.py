"""Converted OpenSim models and motions in the real service (a server started
by ``cargo test --release --test integration opensim::``), each result checked against an
independent computation."""

import numpy as np
import opensim
import pytest
from conftest import GAIT, RIGHT_LEG, WALK
from reference import Reference
from scipy.optimize import linprog

from musclefeas.convert import convert_motion


@pytest.fixture(scope="module")
def walk_json(gait):
    return convert_motion(gait, WALK, RIGHT_LEG)


def reference_lengths(muscles):
    """Path lengths L_j at every frame of the walk, the frames set by OpenSim's
    own reading of the file (Storage, degrees converted by its SimbodyEngine),
    and the names of each path's active points (conditional points switch)."""
    ref = Reference(GAIT)
    sto = opensim.Storage(WALK)
    ref.model.getSimbodyEngine().convertDegreesToRadians(sto)
    labels = [sto.getColumnLabels().get(i) for i in range(sto.getColumnLabels().getSize())][1:]
    times, lengths, active = [], [], []
    ms = ref.model.getMuscles()
    for k in range(sto.getSize()):
        sv = sto.getStateVector(k)
        data = sv.getData()
        ref.pose({lab: data.get(i) for i, lab in enumerate(labels)})
        times.append(sv.getTime())
        lengths.append([ref.length(m) for m in muscles])
        paths = [ms.get(m).getGeometryPath().getCurrentPath(ref.state) for m in muscles]
        active.append([tuple(p.get(i).getName() for i in range(p.getSize())) for p in paths])
    return np.array(times), np.array(lengths), active


def walk_velocities(client, gait, gait_leg_model, motion_json):
    """(result, service's vbar, OpenSim path-length rate, switching cells):
    vbar and (L_{k+1} - L_k) / (dt l_o) from OpenSim's own reading of the walk,
    intervals x muscles, and the cells where a path's active points change."""
    assert motion_json["muscles"] == [m["name"] for m in gait_leg_model["muscles"]]
    model = client.post_model(gait_leg_model)
    motion = client.post_motion(motion_json)
    res = client.run("fiber_velocity", model=model["id"], motion=motion["id"], progress=False)
    cols = res["motion_columns"]
    assert cols["used"] == RIGHT_LEG and cols["ignored"] == [] and cols["missing"] == []
    assert cols["moment_arms"]["posture_dependent"] == motion_json["muscles"]
    names = list(res["muscles"])
    times, lengths, active = reference_lengths(names)
    np.testing.assert_allclose(res["time_s"], (times[1:] + times[:-1]) / 2, rtol=0, atol=1e-12)
    lo = np.array([gait.muscle[m].getOptimalFiberLength() for m in names])
    want = np.diff(lengths, axis=0) / np.diff(times)[:, None] / lo  # intervals x muscles
    got = np.array([res["nominal"][m] for m in names]).T
    switch = np.array([[active[k][j] != active[k + 1][j] for j in range(len(names))] for k in range(len(times) - 1)])
    assert np.abs(want).max() > 1.0  # the comparison is not of near-zero series
    return res, got, want, switch


def test_walk_velocities_are_opensims_path_length_rates(client, gait, gait_leg_model, walk_json):
    """The converted walk carries OpenSim's musculotendon lengths, so the
    service's nominal vbar is the rate of OpenSim's own path lengths in every
    interval, switches of conditional path points included (1e-9 fibre
    lengths/s), and the intervals it names as path switches are the
    converter's."""
    res, got, want, switch = walk_velocities(client, gait, gait_leg_model, walk_json)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert res["length_changes"]["muscles"] == walk_json["muscles"]
    named = {}
    for e in walk_json["conversion"]["path_switches"]:
        named.setdefault(e["muscle"], []).append(e["interval"])
    assert {m: list(ks) for m, ks in res["length_changes"]["path_switches"].items()} == named
    # med_gas_r's conditional point at knee -45 deg (0.38 mm) in the push-off.
    assert 53 in named["med_gas_r"] and all(
        switch[k, walk_json["muscles"].index(m)] for m, ks in named.items() for k in ks
    )


def test_walk_velocities_from_moment_arms_match_opensim_path_lengths(client, gait, gait_leg_model, walk_json):
    """Without the lengths, vbar from dl = -R(q)^T dq (trapezoidal in R over
    each interval) against (L_{k+1} - L_k) / (dt l_o) from OpenSim's path
    lengths. Both are the musculotendon rate taken as the fibre's (rigid
    tendon); they differ by the quadrature error of the trapezoid rule:
    tolerance 0.05 fibre lengths/s, 1 % of the paper's 5 fibre lengths/s
    threshold (measured: max 0.021, 99th percentile 0.0044). In the few
    intervals where a ConditionalPathPoint switches on or off (e.g. med_gas_r's
    at knee -45 deg), L has a kink that R at the two ends does not see: there
    the error is larger (measured up to 0.39) and is bounded by 0.5."""
    plain = {k: v for k, v in walk_json.items() if k != "lengths"}
    res, got, want, switch = walk_velocities(client, gait, gait_leg_model, plain)
    assert res["length_changes"] is None
    err = np.abs(got - want)
    smooth = err[~switch]
    print(
        f"max |vbar - OpenSim path-length rate| = {smooth.max():.3g} fibre lengths/s "
        f"({err[switch].max(initial=0):.3g} in {switch.sum()} switching cells), max |vbar| = {np.abs(want).max():.3g}"
    )
    assert smooth.max() <= 0.05, f"max |error| {smooth.max()} fibre lengths/s"
    assert err[switch].max(initial=0) <= 0.5 and switch.sum() < 0.01 * switch.size


def test_raw_full_body_mot_is_used_with_a_leg_model(client, gait_leg_model):
    """The raw inverse-kinematics file (23 coordinates) with the 7-dof leg:
    the 16 other columns are ignored and reported; velocities equal
    -R^T dq / (dt l_o) with the model's constant R, computed here with numpy
    from the file's numbers (1e-9 relative)."""
    model = client.post_model(gait_leg_model)
    motion = client.post_motion(WALK)  # sent as text/plain
    res = client.run("fiber_velocity", model=model["id"], motion=motion["id"], progress=False)
    cols = res["motion_columns"]
    lines = open(WALK).read().splitlines()
    head = lines.index("endheader") + 1
    labels = lines[head].split("\t")
    data = np.array([[float(x) for x in ln.split()] for ln in lines[head + 1 :] if ln.strip()])
    assert cols["used"] == RIGHT_LEG
    assert cols["ignored"] == [x for x in labels[1:] if x not in RIGHT_LEG]
    assert len(cols["ignored"]) == 16 and cols["missing"] == []
    q = np.radians(data[:, [labels.index(d) for d in RIGHT_LEG]])
    r = np.array(gait_leg_model["moment_arms"])
    lo = np.array([m["optimal_fiber_length"] for m in gait_leg_model["muscles"]])
    want = -(np.diff(q, axis=0) @ r) / np.diff(data[:, 0])[:, None] / lo
    got = np.array([res["nominal"][m["name"]] for m in gait_leg_model["muscles"]]).T
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_leg_vectormap_matches_highs(client, gait_leg_model):
    """Max force per direction and alpha = 0.9 bounds of two muscles against
    scipy's HiGHS on the LP written out here: max c s.t. R diag(F) a = J_v^T c d,
    0 <= a <= 1 (zero endpoint moments). 1e-6 relative (force), 1e-6 (activation)."""
    model = client.post_model(gait_leg_model)
    job = client.wait(
        client.submit(
            "vectormap",
            model=model["id"],
            directions={"fibonacci": 24},
            alphas=[0.9],
            muscles=["soleus_r", "vas_int_r"],
        ),
        progress=False,
    )
    res = client.result(job)
    r = np.array(gait_leg_model["moment_arms"])
    f = np.array([m["max_isometric_force"] * m["force_scale"] for m in gait_leg_model["muscles"]])
    jv = np.array(gait_leg_model["endpoint_jacobian"])[:3]
    names = [m["name"] for m in gait_leg_model["muscles"]]
    a_mat = r * f
    n = len(f)
    for k, d in enumerate(res["directions"]):
        aeq = np.hstack([a_mat, -(jv.T @ d)[:, None]])
        lp = linprog(
            np.r_[np.zeros(n), -1.0], A_eq=aeq, b_eq=np.zeros(len(r)), bounds=[(0, 1)] * n + [(0, None)], method="highs"
        )
        assert lp.status == 0
        cmax = -lp.fun
        assert res["max_force"][k] == pytest.approx(cmax, rel=1e-6, abs=1e-6)
        for m in ["soleus_r", "vas_int_r"]:
            j = names.index(m)
            b = jv.T @ d * 0.9 * cmax
            for sense, key in ((1, "lower"), (-1, "upper")):
                c = np.zeros(n)
                c[j] = sense
                lpb = linprog(c, A_eq=a_mat, b_eq=b, bounds=[(0, 1)] * n, method="highs")
                assert lpb.status == 0
                assert res["bounds"][m][key][0][k] == pytest.approx(sense * lpb.fun, abs=1e-6)
