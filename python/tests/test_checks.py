"""The converter's checks of a lab's model (issue #35), each on a model edited
for the test and against OpenSim's own numbers on a separate model instance
(reference.py): the two moment arms, muscles switched off and actuators that
are not muscles, the pennation scale and the order of the dofs, joints a
muscle crosses that are not dofs, variants of one muscle, path switches in a
motion, and coordinates beyond their range."""

import math
import xml.etree.ElementTree as ET

import edits
import numpy as np
import pytest
from conftest import ARM26, GAIT, LEG6
from reference import Reference

from musclefeas.convert import (
    MOMENT_ARM_TOLERANCE,
    PATH_SWITCH_TOLERANCE,
    ConversionError,
    convert_model,
    convert_motion,
    load,
)

ARM = ["r_shoulder_elev", "r_elbow_flex"]
LEG6_DOFS = ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"]


def central_differences(ref, dofs, names, base, h=1e-6):
    """-dL/dq (dofs x muscles) of OpenSim's path lengths about ``base``."""
    out = []
    for d in dofs:
        lens = []
        for sgn in (1, -1):
            ref.pose({**base, d: base[d] + sgn * h})
            lens.append(np.array([ref.length(m) for m in names]))
        out.append(-(lens[0] - lens[1]) / (2 * h))
    ref.pose(base)
    return np.array(out)


def test_moment_arm_disagreements_are_reported_and_path_gives_the_path_rate():
    """arm26 wraps its biceps and triceps over surfaces where OpenSim's wrapping
    is not length-minimising: computeMomentArm and -dL/dq differ by up to
    0.5 mm. Every pair beyond the tolerance is reported with both values, and
    --moment-arms path writes -dL/dq."""
    om, ref = load(ARM26), Reference(ARM26)
    posture = {"r_shoulder_elev": 30, "r_elbow_flex": 90}
    base = {d: math.radians(posture[d]) for d in ARM}
    names = [m.getName() for m in om.muscles]
    ref.pose(base)
    cma = np.array([[ref.moment_arm(m, d) for m in names] for d in ARM])
    fd = central_differences(ref, ARM, names, base)
    want = {(names[j], ARM[i]) for i, j in zip(*np.nonzero(np.abs(cma - fd) > MOMENT_ARM_TOLERANCE))}
    assert ("BIClong", "r_shoulder_elev") in want
    for source, expect, tol in (("opensim", cma, 1e-9), ("path", fd, 1e-7)):
        out = convert_model(om, ARM, "r_ulna_radius_hand", posture=posture, muscles="all", moment_arms=source)
        c = out["conversion"]
        assert c["moment_arms"] == source
        np.testing.assert_allclose(out["moment_arms"], expect, rtol=0, atol=tol)
        got = {(e["muscle"], e["dof"]): e for e in c["moment_arm_disagreements"]}
        assert set(got) == want
        for (m, d), e in got.items():
            i, j = ARM.index(d), names.index(m)
            assert e["compute_moment_arm"] == pytest.approx(cma[i, j], abs=1e-9)
            assert e["path_derivative"] == pytest.approx(fd[i, j], abs=1e-7)
        assert any("BIClong about r_shoulder_elev" in w for w in c["warnings"])


def test_motion_disagreements_name_the_frames(tmp_path):
    om, ref = load(ARM26), Reference(ARM26)
    rows = [[0.0, 30, 90], [0.01, 31, 85], [0.02, 32, 80]]
    path = edits.mot(tmp_path, "arm3", ARM, rows)
    out = convert_motion(om, path, ARM, muscles=["BIClong", "BRA"])
    e = {(x["muscle"], x["dof"]): x for x in out["conversion"]["moment_arm_disagreements"]}
    for k, (_, s, el) in enumerate(rows):
        base = {"r_shoulder_elev": math.radians(s), "r_elbow_flex": math.radians(el)}
        fd = central_differences(ref, ARM, ["BIClong", "BRA"], base)
        np.testing.assert_allclose(out["lengths"][k], [ref.length("BIClong"), ref.length("BRA")], rtol=0, atol=1e-12)
        cma = np.array([[ref.moment_arm(m, d) for m in ["BIClong", "BRA"]] for d in ARM])
        for i, d in enumerate(ARM):
            for j, m in enumerate(["BIClong", "BRA"]):
                listed = (m, d) in e and k in e[(m, d)]["frames"]
                assert listed == (abs(cma[i, j] - fd[i, j]) > MOMENT_ARM_TOLERANCE), (m, d, k)
                if listed:
                    n = e[(m, d)]["frames"].index(k)
                    assert e[(m, d)]["path_derivative"][n] == pytest.approx(fd[i, j], abs=1e-7)
    assert ("BIClong", "r_shoulder_elev") in e


@pytest.fixture(scope="module")
def leg6_edited(tmp_path_factory):
    """leg6dof9musc with soleus_r switched off, a CoordinateActuator and a
    PathActuator added, and a variant of med_gas_r (its origin moved 5 mm)."""
    text = open(LEG6).read()
    text = edits.disable(text, "soleus_r")
    text = edits.add_forces(
        text,
        edits.coordinate_actuator("reserve_knee", "knee_angle_r")
        + edits.path_actuator("cable", ("femur_r", "0 -0.2 0.02"), ("tibia_r", "0 -0.1 0.02")),
    )
    text = edits.variant(text, "med_gas_r", "med_gas_r_post-surgery", "P1", "-0.024 -0.3929 -0.0235")
    return edits.write(tmp_path_factory.mktemp("leg6"), text, "leg6-edited.osim")


@pytest.mark.parametrize("spec", ["auto", "all"])
def test_switched_off_muscles_and_other_actuators_are_left_out(leg6_edited, spec):
    om = load(leg6_edited)
    ref = Reference(leg6_edited)
    assert not ref.model.getForceSet().get("soleus_r").get_appliesForce()
    out = convert_model(om, LEG6_DOFS, "calcn_r", muscles=spec)
    names = [m["name"] for m in out["muscles"]]
    assert "soleus_r" not in names and "reserve_knee" not in names and "cable" not in names
    excluded = out["conversion"]["excluded"]
    assert excluded["soleus_r"] == "disabled in the model (appliesForce is false)"
    assert excluded["reserve_knee"] == "a CoordinateActuator, not a muscle"
    assert excluded["cable"] == "a PathActuator, not a muscle"
    # The variant of med_gas_r: same end bodies and stem, 2 of 3 points shared.
    assert "med_gas_r" in names and "med_gas_r_post-surgery" not in names
    assert excluded["med_gas_r_post-surgery"].startswith("a variant of med_gas_r")
    assert out["conversion"]["variants"] == [
        {"muscles": ["med_gas_r", "med_gas_r_post-surgery"], "kept": ["med_gas_r"]}
    ]
    # Every other enabled muscle is kept (auto: all of them act on these dofs).
    enabled = [m for m in om.muscle if ref.model.getForceSet().get(m).get_appliesForce()]
    assert names == [m for m in enabled if m != "med_gas_r_post-surgery"]


@pytest.mark.parametrize(
    "name,message",
    [
        ("soleus_r", "muscle 'soleus_r' is disabled in the model (appliesForce is false)"),
        ("reserve_knee", "'reserve_knee' is a CoordinateActuator, not a muscle"),
        ("cable", "'cable' is a PathActuator, not a muscle"),
    ],
)
def test_naming_a_switched_off_muscle_or_an_actuator_is_an_error(leg6_edited, name, message):
    om = load(leg6_edited)
    with pytest.raises(ConversionError) as e:
        convert_model(om, LEG6_DOFS, "calcn_r", muscles=["tib_ant_r", name])
    assert message in str(e.value)


def test_named_variants_are_both_kept_with_a_warning(leg6_edited):
    om = load(leg6_edited)
    out = convert_model(om, LEG6_DOFS, "calcn_r", muscles=["med_gas_r", "med_gas_r_post-surgery"])
    assert [m["name"] for m in out["muscles"]] == ["med_gas_r", "med_gas_r_post-surgery"]
    c = out["conversion"]
    assert c["variants"][0]["kept"] == ["med_gas_r", "med_gas_r_post-surgery"]
    assert any("may count twice" in w for w in c["warnings"])


def test_alike_paths_of_different_muscles_are_only_warned_about():
    """arm26's TRIlat and TRImed share 3 of their 5 path points and both end
    bodies, but not a name stem: both are kept, with a warning."""
    out = convert_model(load(ARM26), ARM, "r_ulna_radius_hand", muscles="all")
    assert {"TRIlat", "TRImed"} <= {m["name"] for m in out["muscles"]}
    assert out["conversion"]["variants"] == [{"muscles": ["TRIlat", "TRImed"], "kept": ["TRIlat", "TRImed"]}]
    assert out["conversion"]["excluded"] == {}


def test_pennation_force_scale_does_not_depend_on_the_order_of_dofs(gait):
    """cos(pennation) at fibre-tendon equilibrium with every speed zero, as a
    fresh OpenSim instance gives it, whichever dof comes last (the Jacobian
    used to leave the last one moving at 1 rad/s)."""
    mus = ["soleus_r", "med_gas_r", "tib_ant_r"]
    posture = {"knee_angle_r": -20, "ankle_angle_r": 10}
    a = convert_model(
        gait, ["knee_angle_r", "ankle_angle_r"], "calcn_r", posture=posture, muscles=mus, force_scale="pennation"
    )
    b = convert_model(
        gait, ["ankle_angle_r", "knee_angle_r"], "calcn_r", posture=posture, muscles=mus, force_scale="pennation"
    )
    ref = Reference(GAIT)
    ref.pose({k: math.radians(v) for k, v in posture.items()})
    ref.model.equilibrateMuscles(ref.state)
    ref.model.realizeVelocity(ref.state)
    for x, y in zip(a["muscles"], b["muscles"]):
        want = ref.model.getMuscles().get(x["name"]).getCosPennationAngle(ref.state)
        assert x["force_scale"] == pytest.approx(want, abs=1e-12)
        assert y["force_scale"] == pytest.approx(want, abs=1e-12)


def test_coordinates_crossed_but_not_dofs_are_listed(gait):
    """With the knee and ankle as the only dofs, the muscles that also cross
    the hip or the toes say so: exactly the free coordinates about which
    OpenSim gives them |computeMomentArm| > 1e-5 m."""
    dofs = ["knee_angle_r", "ankle_angle_r"]
    out = convert_model(gait, dofs, "calcn_r")
    ref = Reference(GAIT)
    ref.pose({})
    cs = ref.model.getCoordinateSet()
    free = [
        cs.get(i).getName()
        for i in range(cs.getSize())
        if not cs.get(i).getLocked(ref.state) and cs.get(i).getName() not in dofs
    ]
    want = {}
    for m in (x["name"] for x in out["muscles"]):
        crossed = [c for c in free if abs(ref.moment_arm(m, c)) > 1e-5]
        if crossed:
            want[m] = crossed
    assert out["conversion"]["uncovered"] == want
    assert "hip_flexion_r" in want["rect_fem_r"] and "mtp_angle_r" in want["flex_dig_r"]
    assert any("does not see the moments" in w for w in out["conversion"]["warnings"])


def test_variable_path_points_are_those_of_the_model_file(gait):
    out = convert_model(gait, ["knee_angle_r", "ankle_angle_r"], "calcn_r", muscles="all")
    want = {}
    for el in ET.parse(GAIT).getroot().iter("Thelen2003Muscle"):
        pts = [
            {"point": p.get("name"), "kind": p.tag.replace("PathPoint", "").lower()}
            for p in el.iter()
            if p.tag in ("ConditionalPathPoint", "MovingPathPoint")
        ]
        if pts:
            want[el.get("name")] = pts
    assert out["conversion"]["variable_path_points"] == want and len(want) == 22


def hip_sweep(tmp_path):
    """leg6dof9musc's hip from 40 to 50 deg in 1 deg steps, 0.01 s apart:
    psoas_r's conditional point (active for hip flexion up to 0.785398 rad)
    switches off once, near 45 deg."""
    rows = [[0.01 * k, 40 + k, -30, 5] for k in range(11)]
    return edits.mot(tmp_path, "hip-sweep", LEG6_DOFS, rows), rows


def test_path_switches_are_the_length_jumps(tmp_path):
    path, rows = hip_sweep(tmp_path)
    om, ref = load(LEG6), Reference(LEG6)
    out = convert_motion(om, path, LEG6_DOFS, muscles=["psoas_r", "glut_max2_r", "rect_fem_r"])
    lengths, active = [], []
    for _, h, k, a in rows:
        ref.pose({"hip_flexion_r": math.radians(h), "knee_angle_r": math.radians(k), "ankle_angle_r": math.radians(a)})
        lengths.append(ref.length("psoas_r"))
        p = ref.model.getMuscles().get("psoas_r").getGeometryPath().getCurrentPath(ref.state)
        active.append(p.getSize())
    switched = [k for k in range(len(rows) - 1) if active[k] != active[k + 1]]
    assert len(switched) == 1
    k = switched[0]
    sw = out["conversion"]["path_switches"]
    assert [(e["muscle"], e["interval"]) for e in sw] == [("psoas_r", k)]
    assert sw[0]["length_change"] == pytest.approx(lengths[k + 1] - lengths[k], abs=1e-12)
    assert abs(sw[0]["length_change"] - sw[0]["moment_arm_estimate"]) > PATH_SWITCH_TOLERANCE
    np.testing.assert_allclose([r[0] for r in out["lengths"]], lengths, rtol=0, atol=1e-12)
    assert "psoas_r" in out["conversion"]["variable_path_points"]


def test_the_service_names_the_switch_and_uses_the_lengths(tmp_path, client):
    """The same sweep in a fibre-velocity job: psoas_r's nominal velocity is
    the rate of OpenSim's path length (the jump included) and the interval
    of the switch is named."""
    path, rows = hip_sweep(tmp_path)
    om, ref = load(LEG6), Reference(LEG6)
    muscles = ["psoas_r", "glut_max2_r"]
    model = convert_model(om, LEG6_DOFS, "calcn_r", posture={"hip_flexion_r": 45, "knee_angle_r": -30}, muscles=muscles)
    motion = convert_motion(om, path, LEG6_DOFS, muscles=muscles)
    res = client.run(
        "fiber_velocity", model=client.post_model(model)["id"], motion=client.post_motion(motion)["id"], progress=False
    )
    lc = res["length_changes"]
    switched = [e["interval"] for e in motion["conversion"]["path_switches"]]
    assert list(lc["muscles"]) == muscles and len(switched) == 1
    assert {m: list(ks) for m, ks in lc["path_switches"].items()} == {"psoas_r": switched}
    assert list(res["motion_columns"]["lengths"]["given"]) == muscles
    for m in muscles:
        lo = om.muscle[m].getOptimalFiberLength()
        want = []
        for k in range(len(rows) - 1):
            ls = []
            for r in (rows[k], rows[k + 1]):
                ref.pose({d: math.radians(v) for d, v in zip(LEG6_DOFS, r[1:])})
                ls.append(ref.length(m))
            want.append((ls[1] - ls[0]) / (0.01 * lo))
        np.testing.assert_allclose(res["nominal"][m], want, rtol=1e-9, atol=1e-9)


def test_clamped_coordinates_beyond_their_range_are_refused(tmp_path):
    """leg6dof9musc clamps knee_angle_r to [-120, 10] deg: OpenSim would set
    20 deg to 10. Unclamped coordinates beyond their range are used and
    reported."""
    om = load(LEG6)
    assert om.coordinate["knee_angle_r"].getClamped(om.state)
    with pytest.raises(ConversionError) as e:
        convert_model(om, LEG6_DOFS, "calcn_r", posture={"knee_angle_r": 20})
    assert "'knee_angle_r' is 20, beyond its range [-120, 10], and clamped" in str(e.value)
    rows = [[0, 0, -30, 0], [0.01, 0, 15, 0], [0.02, 0, 20, 0]]
    with pytest.raises(ConversionError) as e:
        convert_motion(om, edits.mot(tmp_path, "over", LEG6_DOFS, rows), LEG6_DOFS)
    assert "at 2 frame(s) from 1" in str(e.value)
    unclamped = edits.write(tmp_path, edits.set_clamped(open(LEG6).read(), "knee_angle_r", False), "free.osim")
    ref = Reference(unclamped)
    ref.pose({"knee_angle_r": math.radians(20)})
    assert ref.cs.get("knee_angle_r").getValue(ref.state) == pytest.approx(math.radians(20))
    out = convert_model(load(unclamped), LEG6_DOFS, "calcn_r", posture={"knee_angle_r": 20, "pelvis_tilt": 100})
    ranges = {e["coordinate"]: e for e in out["conversion"]["out_of_range"]}
    assert ranges["knee_angle_r"]["value"] == pytest.approx(20)
    assert ranges["knee_angle_r"]["range"] == pytest.approx([-120, 10], abs=1e-6)
    assert ranges["pelvis_tilt"]["range"] == pytest.approx([-90, 90], abs=1e-6)
    assert out["posture_deg"][1] == pytest.approx(20)
    motion = convert_motion(load(unclamped), edits.mot(tmp_path, "over2", LEG6_DOFS, rows), LEG6_DOFS)
    assert motion["conversion"]["out_of_range"] == [
        {
            "coordinate": "knee_angle_r",
            "range": pytest.approx([-120, 10], abs=1e-6),
            "frames": [1, 2],
            "value": pytest.approx([15, 20]),
        }
    ]
