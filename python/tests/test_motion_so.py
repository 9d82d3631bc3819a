"""``motion_feasibility`` in the real service on the gait2392 right leg (7
dofs, 43 muscles) over the swing phase of the walk, against OpenSim's own
StaticOptimization (AnalyzeTool) on the same frames, and against scipy's
HiGHS LPs and cvxopt's QP on matrices computed here with OpenSim on a model
instance of their own.

What OpenSim's static optimization solves, and so what each check can ask:
it constrains the accelerations, M qdd = R F a + reserves + (gravity,
Coriolis), the accelerations from its own spline of the spline-derived
speeds; its muscles' forces are a * F exactly (it overrides the actuation:
no passive fibre force), F the maximal isometric force, or with
use_muscle_physiology calcInextensibleTendonActiveFiberForce(a = 1) (a rigid
tendon and the force-velocity multiplier at the motion's speeds); IPOPT
stops at its convergence criterion eps, an objective within about eps of the
optimum, which leaves activations within about sqrt(eps) (measured on these
frames: eps 1e-4 -> 4e-3, 1e-6 -> 5e-4, 1e-8 -> 4e-5; below 1e-9 IPOPT's
restoration fails at some frames). Hence, at eps = 1e-8:

- given the generalized forces its muscles produced (R_k F_k a_SO,k), with
  the strengths it used, the service's optimum equals its activations to
  sqrt(eps) = 1e-4 and its sum of squares is no larger than SO's;
- given OpenSim's inverse dynamics of the same coordinates (`musclefeas-opensim
  torques`), the two tasks differ by the two tools' accelerations (up to 3e-3
  N m measured), and the optimum differs from SO's activations by up to 2e-4;
- every SO activation lies in the service's [lower, upper] (1e-6).
"""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import GAIT, RIGHT_LEG, WALK
from cvxopt import matrix, solvers
from reference import Reference
from scipy.optimize import linprog
from static_optimization import SO_LIMITS, StaticOptimization, lowpass, read_sto, swing, trim

from musclefeas.convert import convert_model, convert_motion

#: Frames analysed: this many from the start of the right leg's swing.
FRAMES = 12
#: OpenSim SO's convergence criterion here (its default is 1e-4).
SO_TOLERANCE = 1e-8
#: |optimum - SO| allowed given SO's own torques, and given OpenSim's ID.
SAME_TASK, ID_TASK = math.sqrt(SO_TOLERANCE), 2 * math.sqrt(SO_TOLERANCE)
#: |tau_ID - tau_SO|, N m: the two tools' accelerations differ.
TASK_GAP = 1e-2
#: The service against HiGHS and cvxopt on OpenSim's matrices.
TOL = 1e-6

solvers.options.update(show_progress=False, abstol=1e-13, reltol=1e-13, feastol=1e-13, maxiters=200)


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    """The filtered walk, the swing's first frames (t0, t1), the motion
    (isometric and physiology) and model documents over them, ID torques."""
    d = tmp_path_factory.mktemp("so")
    mot = lowpass(WALK, str(d / "walk_6hz.mot"))
    start, end = swing(GAIT, mot)
    _, times, _ = read_sto(mot)
    k0 = int(np.argmin(abs(times - start)))
    t0, t1 = float(times[k0]), float(times[min(k0 + FRAMES - 1, len(times) - 1)])
    assert t1 <= end
    short = trim(mot, str(d / "swing.mot"), t0, t1)
    from musclefeas.convert import load

    om = load(GAIT)
    motions = {s: convert_motion(om, short, RIGHT_LEG, strengths=s) for s in ("isometric", "physiology")}
    muscles = motions["isometric"]["muscles"]
    assert motions["physiology"]["muscles"] == muscles and len(muscles) == 43
    model = convert_model(om, RIGHT_LEG, "calcn_r", muscles=muscles, name="gait2392-right-leg")
    id_sto = str(d / "id.sto")
    subprocess.run(
        [os.path.join(os.path.dirname(sys.executable), "musclefeas-opensim"), "torques", GAIT, mot, "-o", id_sto],
        check=True,
        capture_output=True,
    )
    return {"mot": mot, "t0": t0, "t1": t1, "motions": motions, "model": model, "id": id_sto, "om": om}


def postures(mot, t0, t1):
    """{coordinate: rad or m} per frame in [t0, t1], every column of the file."""
    labels, times, values = read_sto(mot)
    ref = Reference(GAIT)
    rot = {c.getName(): c.getMotionType() == 1 for c in (ref.cs.get(i) for i in range(ref.cs.getSize()))}
    rows = values[(times >= t0 - 1e-9) & (times <= t1 + 1e-9)]
    return [{lab: math.radians(v) if rot.get(lab) else v for lab, v in zip(labels, row) if lab in rot} for row in rows]


def opensim_arms(mot, t0, t1, muscles):
    """R_k (dofs x muscles) by computeMomentArm on a model of its own."""
    ref = Reference(GAIT)
    out = []
    for q in postures(mot, t0, t1):
        ref.pose(q)
        out.append(np.array([[ref.moment_arm(m, d) for m in muscles] for d in RIGHT_LEG]))
    return np.array(out)


def id_torques(walk, times):
    labels, t, v = read_sto(walk["id"])
    return np.array([[np.interp(x, t, v[:, labels.index(f"{d}_moment")]) for d in RIGHT_LEG] for x in times])


def run(client, walk, motion, task, exponent=2.0):
    """The service's result for ``motion`` (a document) and ``task`` (a dict or
    .sto path), with SO's activation limits for every muscle and the
    optimum's ``exponent``."""
    model = client.post_model(walk["model"])
    mo = client.post_motion(motion)
    t = client.post_task(task)
    limits = {m: list(SO_LIMITS) for m in motion["muscles"]}
    res = client.run(
        "motion_feasibility",
        progress=False,
        model=model["id"],
        motion=mo["id"],
        task=t["id"],
        activation_limits=limits,
        frames={"from": walk["t0"], "to": walk["t1"]},
        exponent=exponent,
    )
    assert res["muscles"] == motion["muscles"] and len(res["time_s"]) == FRAMES
    assert res["status"] == ["feasible"] * FRAMES, res["status"]
    return res


def by_frame(res, key):
    """A muscles x frames table as frames x muscles."""
    return np.array(res[key], dtype=float).T


def task_doc(name, times, tau):
    return {"name": name, "times": list(times), "dofs": RIGHT_LEG, "generalized_forces": tau.tolist()}


def check_against_so(res, so, tol):
    """The optimum equals SO's activations, which lie in [lower, upper]; the worst gaps."""
    opt, lo, hi = (by_frame(res, k) for k in ("optimum", "lower", "upper"))
    gap = np.abs(opt - so.activations)
    worst = np.unravel_index(gap.argmax(), gap.shape)
    print(f"worst |optimum - SO| {gap.max():.2e} ({so.muscles[worst[1]]} at {so.times[worst[0]]:.4f} s)")
    assert gap.max() <= tol
    assert (so.activations >= lo - TOL).all() and (so.activations <= hi + TOL).all()
    return gap.max()


def check_optimal(res, so):
    """The service's sum of squares is no larger than SO's, whose activations
    produce the same task: SO's is the suboptimal one."""
    got, so_cost = np.array(res["sum_squares"]), (so.activations**2).sum(axis=1)
    print(f"SO's sum of squares above the service's by at most {np.max(so_cost - got):.1e}")
    assert (got <= so_cost + 1e-9).all()


def so_task_motion(walk, so, name):
    """The isometric motion with SO's strengths and no passive force, and the
    torques SO's muscles produced (R_k F_k a_SO,k), as a task."""
    muscles = walk["motions"]["isometric"]["muscles"]
    f0 = np.array([walk["om"].muscle[m].getMaxIsometricForce() for m in muscles])
    strengths = so.strengths()
    arms = opensim_arms(walk["mot"], walk["t0"], walk["t1"], muscles)
    tau_so = np.einsum("kdm,km->kd", arms, so.forces)
    motion = json.loads(json.dumps(walk["motions"]["isometric"]))
    motion["name"] = name
    motion["force_scales"] = (strengths / f0).tolist()
    motion["passive_forces"] = np.zeros_like(strengths).tolist()
    return motion, task_doc(f"{name}-torques", so.times, tau_so), arms * strengths[:, None, :], tau_so


@pytest.mark.parametrize("physiology", [False, True])
def test_optimum_is_opensims_static_optimization(client, walk, physiology):
    """SO (use_muscle_physiology as given) against the service given the
    torques SO's muscles produced, with the strengths SO used (force /
    activation: F0 without physiology, OpenSim's rigid-tendon active force at
    the motion's speeds with it, no passive force); then, without physiology,
    given OpenSim's inverse dynamics."""
    muscles = walk["motions"]["isometric"]["muscles"]
    so = StaticOptimization(GAIT, walk["mot"], walk["t0"], walk["t1"], RIGHT_LEG, muscles, physiology, SO_TOLERANCE)
    assert len(so.times) == FRAMES
    f0 = np.array([walk["om"].muscle[m].getMaxIsometricForce() for m in muscles])
    strengths = so.strengths()
    if not physiology:
        np.testing.assert_allclose(strengths, np.broadcast_to(f0, strengths.shape), rtol=1e-6)
    motion, task, _, tau_so = so_task_motion(walk, so, f"swing-so-strengths-{physiology}")
    res = run(client, walk, motion, task)
    np.testing.assert_allclose(res["time_s"], so.times, rtol=0, atol=1e-9)
    check_against_so(res, so, SAME_TASK)
    check_optimal(res, so)
    if physiology:
        conv = np.array(walk["motions"]["physiology"]["force_scales"])
        print(
            f"SO's strengths / F0 against the converter's (equilibrium, speeds zero): "
            f"worst {np.abs(strengths / f0 - conv).max():.3f}"
        )
        return
    tau_id = id_torques(walk, so.times)
    print(f"|tau_ID - tau_SO| worst {np.abs(tau_id - tau_so).max():.2e} N m")
    assert np.abs(tau_id - tau_so).max() <= TASK_GAP
    res = run(client, walk, walk["motions"]["isometric"], walk["id"])
    check_against_so(res, so, ID_TASK)


def cvxopt_power(a, tau, lo, hi, p):
    """argmin sum |a_j|^p s.t. A a = tau, lo <= a <= hi by cvxopt's convex
    solver (smooth on all of R for p > 1), from the box's middle."""
    n = a.shape[1]

    def f(x=None, z=None):
        if x is None:
            return 0, matrix((lo + hi) / 2)
        v = np.array(x).ravel()
        val = matrix(np.sum(np.abs(v) ** p))
        grad = matrix(p * np.sign(v) * np.abs(v) ** (p - 1), (1, n))
        if z is None:
            return val, grad
        return val, grad, matrix(np.diag(z[0] * p * (p - 1) * np.abs(v) ** (p - 2)))

    g = np.vstack([np.eye(n), -np.eye(n)])
    r = solvers.cp(f, G=matrix(g), h=matrix(np.r_[hi, -lo]), A=matrix(a), b=matrix(tau))
    assert r["status"] == "optimal"
    return np.array(r["x"]).ravel()


def test_exponent_three_is_opensims_and_cvxopts(client, walk):
    """With ``exponent`` 3 (OpenSim SO's activation_exponent 3, isometric
    strengths), given the torques SO's muscles produced: the optimum equals
    SO's activations to 3 sqrt(eps) (IPOPT's cost within eps of the optimum
    leaves an activation within about sqrt(eps / (3 a)) for a sum of cubes,
    whose curvature 6 a is below the squares' 2 at a < 1/3: measured
    1.4e-4 at eps 1e-8), its sum of cubes is no larger than SO's,
    and at every frame it equals cvxopt's convex solver on the same matrices
    to 1e-6; exponent 2 gives a different pattern (the check is not
    vacuous)."""
    muscles = walk["motions"]["isometric"]["muscles"]
    so = StaticOptimization(
        GAIT, walk["mot"], walk["t0"], walk["t1"], RIGHT_LEG, muscles, False, SO_TOLERANCE, exponent=3.0
    )
    motion, task, a_k, tau = so_task_motion(walk, so, "swing-so-cubes")
    res = run(client, walk, motion, task, exponent=3.0)
    check_against_so(res, so, 3 * SAME_TASK)
    opt = by_frame(res, "optimum")
    print(f"SO's sum of cubes above the service's by at most {np.max((so.activations**3 - opt**3).sum(axis=1)):.1e}")
    assert ((opt**3).sum(axis=1) <= (so.activations**3).sum(axis=1) + 1e-9).all()
    n = len(muscles)
    lo, hi = np.full(n, SO_LIMITS[0]), np.full(n, SO_LIMITS[1])
    gap = max(np.abs(opt[k] - cvxopt_power(a_k[k], tau[k], lo, hi, 3.0)).max() for k in range(FRAMES))
    print(f"exponent 3: worst |optimum - cvxopt| {gap:.1e}")
    assert gap <= TOL
    squares = by_frame(run(client, walk, motion, task), "optimum")
    assert np.abs(squares - opt).max() > 1e-2


def highs(c, a_eq, b_eq, lo, hi):
    r = linprog(c, A_eq=a_eq, b_eq=b_eq, bounds=list(zip(lo, hi)), method="highs")
    assert r.status == 0, r.message
    return r.x


def cvxopt_qp(a, tau, lo, hi):
    """argmin sum a_j^2 s.t. A a = tau, lo <= a <= hi by cvxopt."""
    n = a.shape[1]
    g = np.vstack([np.eye(n), -np.eye(n)])
    h = np.r_[hi, -lo]
    r = solvers.qp(matrix(2.0 * np.eye(n)), matrix(np.zeros(n)), matrix(g), matrix(h), matrix(a), matrix(tau))
    assert r["status"] == "optimal"
    return np.array(r["x"]).ravel()


@pytest.mark.parametrize("strengths", ["isometric", "physiology"])
def test_capacity_ranges_and_optimum_equal_highs_and_cvxopt(client, walk, strengths):
    """Per frame, A_k = R_k diag(F_k) with R_k from OpenSim's computeMomentArm
    here and F_k the maximal isometric force times the motion's force scale
    (test_frames.py checks those against OpenSim's multipliers); tau_k the ID
    torques less R_k f_k (passive forces): capacity max s s.t. A a = s tau, the
    ranges (2 LPs per muscle) by HiGHS, the optimum by cvxopt, 1e-6 (capacity
    1e-6 relative)."""
    motion = walk["motions"][strengths]
    muscles = motion["muscles"]
    res = run(client, walk, motion, walk["id"])
    arms = opensim_arms(walk["mot"], walk["t0"], walk["t1"], muscles)
    f0 = np.array([walk["om"].muscle[m].getMaxIsometricForce() for m in muscles])
    scales = np.array(motion.get("force_scales", np.ones((FRAMES, len(muscles)))))
    passive = np.array(motion.get("passive_forces", np.zeros((FRAMES, len(muscles)))))
    if strengths == "physiology":
        assert passive.max() > 1.0  # the passive moments are not a zero check
    tau = id_torques(walk, res["time_s"]) - np.einsum("kdm,km->kd", arms, passive)
    np.testing.assert_allclose(np.array(res["tau"]).T, tau, rtol=0, atol=TOL * (1 + np.abs(tau).max()))
    n = len(muscles)
    lo, hi = np.full(n, SO_LIMITS[0]), np.full(n, SO_LIMITS[1])
    got_lo, got_hi, got_opt = (by_frame(res, k) for k in ("lower", "upper", "optimum"))
    worst = {"capacity": 0.0, "range": 0.0, "optimum": 0.0}
    for k in range(FRAMES):
        a = arms[k] * (f0 * scales[k])
        t = tau[k]
        x = highs(np.r_[np.zeros(n), -1.0], np.c_[a, -t], np.zeros(len(t)), [*lo, 0.0], [*hi, None])
        worst["capacity"] = max(worst["capacity"], abs(res["capacity"][k] - x[-1]) / x[-1])
        for j in range(n):
            e = np.eye(n)[j]
            for sign, got in ((1.0, got_lo), (-1.0, got_hi)):
                want = highs(sign * e, a, t, lo, hi)[j]
                worst["range"] = max(worst["range"], abs(got[k, j] - want))
        worst["optimum"] = max(worst["optimum"], np.abs(got_opt[k] - cvxopt_qp(a, t, lo, hi)).max())
    print(f"{strengths}: worst differences {worst}")
    assert max(worst.values()) <= TOL
