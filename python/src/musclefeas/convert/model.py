"""An OpenSim model at one posture as a model of the service's format
(FORMAT.md plus the ``dof_kinds`` extension)."""

import math
import os

import opensim

from .. import __version__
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


def explicit_muscles(om, spec):
    """The muscle list of ``spec``: all muscles for ``all``, the named ones (in
    the given order) for a list, None for ``auto``."""
    if spec == "auto":
        return None
    if spec == "all":
        return [m.getName() for m in om.muscles]
    names = list(spec)
    if not names:
        raise ConversionError("--muscles names no muscle")
    for n in names:
        om.check_muscle(n)
    if len(set(names)) != len(names):
        raise ConversionError("a muscle is named twice in --muscles")
    return names


def screen(om, dofs):
    """Muscles that may have |r| > AUTO_THRESHOLD about a dof at the current
    posture, by OpenSim's path lengthening speeds (a cheap superset: the final
    choice uses computeMomentArm)."""
    names = [m.getName() for m in om.muscles]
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


def convert_model(om, dofs, endpoint, station=(0.0, 0.0, 0.0), posture=None,
                  muscles="auto", name=None, force_scale="one"):
    """The model-format JSON (a dict) of ``om`` at ``posture``.

    dofs: coordinate names (rows of R, columns of J); endpoint: a body, with
    ``station`` (m, in the body's frame) the point whose velocity J gives;
    posture: {coordinate: degrees or metres}, other coordinates at the model's
    default values; muscles: ``auto`` (every muscle with |r| > 1e-5 about a dof
    at the posture), ``all`` or a list of names; force_scale: one of
    FORCE_SCALES.
    """
    check_dofs(om, dofs)
    om.check_body(endpoint)
    if force_scale not in FORCE_SCALES:
        raise ConversionError(f"--force-scale must be one of {', '.join(FORCE_SCALES)}, not {force_scale!r}")
    if len(station) != 3 or not all(math.isfinite(x) for x in station):
        raise ConversionError("--station must be three finite numbers x,y,z (m)")
    chosen = explicit_muscles(om, muscles)
    q = user_posture(om, posture)
    om.set_posture(q)
    if chosen is None:
        candidates = screen(om, dofs)
        cand = [m.getName() for m in om.muscles if m.getName() in candidates]
        r_all = om.moment_arms(dofs, cand)
        keep = [j for j in range(len(cand)) if any(abs(row[j]) > AUTO_THRESHOLD for row in r_all)]
        if not keep:
            raise ConversionError(
                f"no muscle has a moment arm above {AUTO_THRESHOLD} m about {', '.join(dofs)} at this posture"
            )
        chosen = [cand[j] for j in keep]
        r = [[row[j] for j in keep] for row in r_all]
    else:
        r = om.moment_arms(dofs, chosen)
    jac = om.jacobian(dofs, endpoint, station)
    scales = om.cos_pennation(chosen) if force_scale == "pennation" else [1.0] * len(chosen)
    mus = []
    for m, fs in zip(chosen, scales):
        osm = om.muscle[m]
        mus.append({
            "name": m,
            "max_isometric_force": osm.getMaxIsometricForce(),
            "force_scale": fs,
            "optimal_fiber_length": osm.getOptimalFiberLength(),
        })
    named = ", ".join(f"{k}={v:g}" for k, v in (posture or {}).items()) or "none"
    file = os.path.basename(om.path)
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
            f"Moment arms: OpenSim Muscle.computeMomentArm; strengths and optimal fibre lengths: "
            f"the model's; endpoint_jacobian: OpenSim station and angular velocities in ground. "
            f"{credits_text(om)}"
        ),
        "dofs": list(dofs),
        "dof_kinds": [om.kind(d) for d in dofs],
        "muscles": mus,
        "moment_arms": r,
        "posture_deg": [user_value(om, d, om.value(d)) for d in dofs],
        "endpoint_jacobian": jac,
    }


def load(path):
    """An OsimModel of the ``.osim`` file at ``path`` (ConversionError if
    OpenSim cannot load it)."""
    return OsimModel(path)
