"""An OpenSim model at one posture as a model of the service's format
(FORMAT.md plus the ``dof_kinds`` and ``conversion`` extensions)."""

import math
import os

import opensim

from .. import __version__
from . import checks
from .checks import MOMENT_ARM_TOLERANCE, Report
from .errors import ConversionError, unknown
from .osim import ROTATIONAL, OsimModel

#: |r| (m, or dimensionless for a translational dof) above which ``auto``
#: counts a muscle as acting on a dof.
AUTO_THRESHOLD = 1e-5

#: ``--force-scale`` choices: ``one`` (force_scale 1) or ``pennation`` (cos of
#: the pennation angle at the posture, fibre-tendon equilibrium at the model's
#: default activations).
FORCE_SCALES = ("one", "pennation")


def check_dofs(om, dofs):
    """Raises ConversionError unless ``dofs`` is a non-empty list of distinct
    coordinates that can be dofs (see OsimModel.check_dof)."""
    if not dofs:
        raise ConversionError("--dofs names no coordinate")
    seen = set()
    for d in dofs:
        if d in seen:
            raise ConversionError(f"coordinate {d!r} is named twice in --dofs")
        seen.add(d)
        om.check_dof(d)


def screen(om, dofs, names):
    """Those of ``names`` that may have |r| > AUTO_THRESHOLD about a dof at the
    current posture, by OpenSim's path lengthening speeds (a cheap superset:
    the final choice uses computeMomentArm)."""
    rates = om.lengthening_rates(dofs, names)
    return {n for j, n in enumerate(names) if any(abs(r[j]) > AUTO_THRESHOLD / 2 for r in rates)}


def user_posture(om, posture):
    """{coordinate: value} in OpenSim units (rad or m) from user units (degrees
    for rotational coordinates, metres for translational ones)."""
    out = {}
    for name, v in (posture or {}).items():
        if name not in om.coordinate:
            raise unknown("coordinate", name, om.coordinate)
        if not om.free(name):
            raise ConversionError(
                f"coordinate {name!r} in --posture is locked or dependent: its value follows the model"
            )
        if not math.isfinite(v):
            raise ConversionError(f"--posture {name}={v} is not a finite number")
        out[name] = math.radians(v) if om.kind(name) == ROTATIONAL else v
    return out


def user_value(om, name, v):
    """A coordinate value in user units: degrees (rotational) or metres."""
    return math.degrees(v) if om.kind(name) == ROTATIONAL else v


def credits_text(om):
    """The model's credits and publications, whitespace collapsed."""

    def clean(s):
        return " ".join(s.split())

    return f"Credits: {clean(om.model.getCredits())} Publications: {clean(om.model.getPublications())}"


def moment_arm_pair(om, dofs, muscles, q):
    """(computeMomentArm, -dL/dq) at posture ``q`` (both len(dofs) x len(muscles))."""
    cma = om.moment_arms(dofs, muscles)
    return cma, om.path_derivatives(dofs, muscles, q)


def convert_model(
    om,
    dofs,
    endpoint,
    station=(0.0, 0.0, 0.0),
    posture=None,
    muscles="auto",
    name=None,
    force_scale="one",
    moment_arms="opensim",
    moment_arm_tolerance=MOMENT_ARM_TOLERANCE,
):
    """The model-format JSON (a dict) of ``om`` at ``posture``, with its
    ``conversion`` report (checks.py).

    dofs: coordinate names (rows of R, columns of J); endpoint: a body, with
    ``station`` (m, in the body's frame) the point whose velocity J gives;
    posture: {coordinate: degrees or metres}, other coordinates at the model's
    default values; muscles: ``auto`` (every muscle that applies force with
    |r| > 1e-5 about a dof at the posture, one of each group of variants),
    ``all`` (every such muscle) or a list of names; force_scale: one of
    FORCE_SCALES; moment_arms: ``opensim`` (R = computeMomentArm, the
    generalised force of a unit tension) or ``path`` (R = -dL/dq of the path
    length); pairs where the two differ by more than moment_arm_tolerance (m)
    are reported.
    """
    report = Report(moment_arms, moment_arm_tolerance)
    check_dofs(om, dofs)
    om.check_body(endpoint)
    if force_scale not in FORCE_SCALES:
        raise ConversionError(f"--force-scale must be one of {', '.join(FORCE_SCALES)}, not {force_scale!r}")
    if len(station) != 3 or not all(math.isfinite(x) for x in station):
        raise ConversionError("--station must be three finite numbers x,y,z (m)")
    pool = checks.select(om, muscles, report)
    q = user_posture(om, posture)
    checks.check_ranges(om, q, report)
    om.set_posture(q)
    if muscles == "auto":
        moving = screen(om, dofs, pool)
        cand = [m for m in pool if m in moving]
        cma, path = moment_arm_pair(om, dofs, cand, q)
        keep = [j for j in range(len(cand)) if any(abs(row[j]) > AUTO_THRESHOLD for row in cma)]
        if not keep:
            raise ConversionError(
                f"no muscle has a moment arm above {AUTO_THRESHOLD} m about {', '.join(dofs)} at this posture"
            )
        chosen = [cand[j] for j in keep]
        cma = [[row[j] for j in keep] for row in cma]
        path = [[row[j] for j in keep] for row in path]
    else:
        chosen = pool
        cma, path = moment_arm_pair(om, dofs, chosen, q)
    checks.record_model_disagreements(dofs, chosen, cma, path, report)
    checks.record_paths(om, chosen, report)
    checks.record_uncovered(om, chosen, checks.crossings(om, chosen, dofs), report)
    r = cma if moment_arms == "opensim" else path
    jac = om.jacobian(dofs, endpoint, station)
    scales = om.cos_pennation(chosen) if force_scale == "pennation" else [1.0] * len(chosen)
    mus = []
    for m, fs in zip(chosen, scales):
        osm = om.muscle[m]
        mus.append(
            {
                "name": m,
                "max_isometric_force": osm.getMaxIsometricForce(),
                "force_scale": fs,
                "optimal_fiber_length": osm.getOptimalFiberLength(),
            }
        )
    named = ", ".join(f"{k}={v:g}" for k, v in (posture or {}).items()) or "none"
    file = os.path.basename(om.path)
    arms_text = (
        "OpenSim Muscle.computeMomentArm"
        if moment_arms == "opensim"
        else "-dL/dq of OpenSim's path length (central differences)"
    )
    return {
        "name": name or om.model.getName(),
        "description": (
            f"{om.model.getName()} ({file}) converted by musclefeas-opensim: dofs {', '.join(dofs)}; "
            f"endpoint: station [{', '.join(f'{x:g}' for x in station)}] m of body {endpoint}; "
            f"force_scale: {force_scale}"
        ),
        "source": (
            f"{file}, converted by musclefeas-opensim {__version__} with OpenSim {opensim.__version__}. "
            f"Posture (degrees or metres): {named}; other coordinates at the model's defaults. "
            f"Moment arms: {arms_text}; strengths and optimal fibre lengths: "
            f"the model's; endpoint_jacobian: OpenSim station and angular velocities in ground. "
            f"{credits_text(om)}"
        ),
        "dofs": list(dofs),
        "dof_kinds": [om.kind(d) for d in dofs],
        "muscles": mus,
        "moment_arms": r,
        "posture_deg": [user_value(om, d, om.value(d)) for d in dofs],
        "endpoint_jacobian": jac,
        "conversion": report.as_dict(),
    }


def load(path):
    """An OsimModel of the ``.osim`` file at ``path`` (ConversionError if
    OpenSim cannot load it)."""
    return OsimModel(path)
