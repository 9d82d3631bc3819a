"""An OpenSim motion (``.mot``/``.sto``, e.g. an inverse-kinematics result) as
a motion of the service's format, with OpenSim's numbers at every frame (the
format's per-frame extensions): moment arms, musculotendon lengths, and on
request the endpoint Jacobian and each muscle's force scale and passive
force; and the ``conversion`` report (checks.py)."""

import math
import os

import numpy as np
import opensim

from .. import __version__
from . import checks
from .checks import MOMENT_ARM_TOLERANCE, Report
from .errors import ConversionError
from .model import AUTO_THRESHOLD, check_dofs, credits_text, screen
from .osim import ROTATIONAL

#: ``--strengths`` choices: ``isometric`` (the model's constant strengths) or
#: ``physiology`` (per frame: force scale and passive force, OsimModel.physiology).
STRENGTHS = ("isometric", "physiology")

#: Frames (evenly spaced, first and last included) at which the coordinates
#: each muscle crosses besides the dofs are looked for: a muscle spanning a
#: joint has a moment arm about it at nearly every posture, so a sample finds
#: them all at a fraction of the cost of every frame.
CROSSING_FRAMES = 25


class MotionTable:
    """The columns of a motion file: times (s), labels and values, with
    OpenSim's unit rule: with ``inDegrees=yes`` only rotational coordinates
    are in degrees, translational ones are metres."""

    def __init__(self, path):
        if not os.path.isfile(path):
            raise ConversionError(f"{path}: no such file")
        try:
            t = opensim.TimeSeriesTable(path)
        except Exception as e:
            raise ConversionError(f"OpenSim cannot read the motion {path}: {e}") from None
        keys = list(t.getTableMetaDataKeys())
        if "inDegrees" not in keys:
            raise ConversionError(f"{path}: the header has no inDegrees=yes|no line")
        flag = t.getTableMetaDataAsString("inDegrees").strip().lower()
        if flag not in ("yes", "no"):
            raise ConversionError(f"{path}: inDegrees={flag!r}, expected yes or no")
        self.path = path
        self.in_degrees = flag == "yes"
        self.labels = list(t.getColumnLabels())
        self.times = np.asarray(t.getIndependentColumn(), dtype=float)
        self.values = t.getMatrix().to_numpy().reshape(len(self.times), len(self.labels))
        if len(self.times) < 2:
            raise ConversionError(f"{path}: {len(self.times)} frame(s); velocities need at least 2")
        if not np.all(np.diff(self.times) > 0):
            raise ConversionError(f"{path}: times are not strictly increasing")
        if not np.all(np.isfinite(self.values)):
            raise ConversionError(f"{path}: a value is not a finite number")

    def column(self, label):
        return self.values[:, self.labels.index(label)]

    def postures(self, om):
        """One {coordinate: value in rad or m} per frame, for the columns that
        are free coordinates of ``om`` (others are not set: dependent
        coordinates follow their couplers, other columns are not coordinates)."""
        cols = []
        for c, label in enumerate(self.labels):
            if label in om.coordinate and om.free(label):
                deg = self.in_degrees and om.kind(label) == ROTATIONAL
                cols.append((label, c, deg))
        return [{label: (math.radians(row[c]) if deg else row[c]) for label, c, deg in cols} for row in self.values]


def convert_motion(
    om,
    mot_path,
    dofs,
    muscles="auto",
    name=None,
    endpoint=None,
    station=(0.0, 0.0, 0.0),
    strengths="isometric",
    moment_arms="opensim",
    moment_arm_tolerance=MOMENT_ARM_TOLERANCE,
):
    """The motion-format JSON (a dict) of the motion file at ``mot_path`` for
    model ``om``: the frames' times, the dofs' values (degrees for rotational
    dofs, metres for translational ones) and, at every frame, the muscles'
    moment arms about the dofs (``moment_arms``: ``opensim`` for
    computeMomentArm, ``path`` for -dL/dq) and musculotendon lengths; with
    ``endpoint`` (a body, ``station`` m in its frame) the endpoint Jacobian
    (as in a model); with ``strengths="physiology"`` each muscle's force scale
    and passive force along the tendon. Every coordinate column of the file
    is set at each frame; coordinates without one keep the model's default
    values. muscles: ``auto`` (every muscle that applies force with |r| >
    1e-5 about a dof at some frame, one of each group of variants), ``all`` or
    a list."""
    report = Report(moment_arms, moment_arm_tolerance)
    check_dofs(om, dofs)
    if endpoint is not None:
        om.check_body(endpoint)
        if len(station) != 3 or not all(math.isfinite(x) for x in station):
            raise ConversionError("--station must be three finite numbers x,y,z (m)")
    if strengths not in STRENGTHS:
        raise ConversionError(f"--strengths must be one of {', '.join(STRENGTHS)}, not {strengths!r}")
    table = MotionTable(mot_path)
    for d in dofs:
        if d not in table.labels:
            near = [x for x in table.labels if x in om.coordinate][:30]
            raise ConversionError(
                f"the motion {os.path.basename(mot_path)} has no column for dof {d!r} "
                f"(its coordinate columns: {', '.join(near) or 'none'})"
            )
    postures = table.postures(om)
    checks.check_ranges(om, postures, report, frames=True)
    chosen = checks.select(om, muscles, report)
    if muscles == "auto":
        candidates = set()
        for q in postures:
            om.set_posture(q)
            candidates |= screen(om, dofs, chosen)
        chosen = [m for m in chosen if m in candidates]
    sampled = set(np.linspace(0, len(postures) - 1, min(len(postures), CROSSING_FRAMES)).round().astype(int))
    frames = [frame(om, q, dofs, chosen, endpoint, station, strengths, k in sampled) for k, q in enumerate(postures)]
    if muscles == "auto":
        a = np.abs(np.asarray([f["cma"] for f in frames]))  # frames x dofs x muscles
        keep = [j for j in range(len(chosen)) if a[:, :, j].max(initial=0.0) > AUTO_THRESHOLD]
        if not keep:
            raise ConversionError(
                f"no muscle has a moment arm above {AUTO_THRESHOLD} m about {', '.join(dofs)} in this motion"
            )
        chosen = [chosen[j] for j in keep]
        for f in frames:
            f.update(pick(f, keep))
    values = []
    for d in dofs:
        v = table.column(d)
        if om.kind(d) == ROTATIONAL and not table.in_degrees:
            v = np.degrees(v)
        values.append(v)
    angles = np.column_stack(values)
    internal = np.column_stack([np.radians(v) if om.kind(d) == ROTATIONAL else v for d, v in zip(dofs, values)])
    cma, path = [f["cma"] for f in frames], [f["path"] for f in frames]
    lengths = [f["lengths"] for f in frames]
    checks.record_motion_disagreements(dofs, chosen, cma, path, report)
    checks.record_paths(om, chosen, report)
    crossed = {}
    for f in frames:
        for m, cs in f["crossings"].items():
            crossed.setdefault(m, set()).update(cs)
    checks.record_uncovered(om, chosen, crossed, report)
    checks.path_switches(chosen, table.times.tolist(), np.diff(internal, axis=0).tolist(), lengths, path, report)
    file, model_file = os.path.basename(mot_path), os.path.basename(om.path)
    arms_text = (
        "OpenSim Muscle.computeMomentArm"
        if moment_arms == "opensim"
        else "-dL/dq of OpenSim's path length (central differences)"
    )
    extra = ""
    doc = {
        "name": name or os.path.splitext(file)[0],
        "dofs": list(dofs),
        "times": table.times.tolist(),
        "angles_deg": angles.tolist(),
        "muscles": chosen,
        "moment_arms": cma if moment_arms == "opensim" else path,
        "lengths": lengths,
    }
    if endpoint is not None:
        doc["endpoint_jacobians"] = [f["jacobian"] for f in frames]
        extra += (
            f" endpoint_jacobians: station [{', '.join(f'{x:g}' for x in station)}] m of body "
            f"{endpoint}, OpenSim station and angular velocities in ground."
        )
    if strengths == "physiology":
        doc["force_scales"] = [[s for s, _, _ in f["physiology"]] for f in frames]
        doc["passive_forces"] = [[p for _, p, _ in f["physiology"]] for f in frames]
        extra += (
            " force_scales: OpenSim's active fibre force along the tendon per unit maximal isometric "
            "force (active force-length multiplier times cos(pennation)), passive_forces: the passive "
            "fibre force along the tendon (N), both at fibre-tendon equilibrium with activation 1 and "
            "all speeds zero."
        )
        shortest = {}
        for k, f in enumerate(frames):
            for m, (_, _, at_min) in zip(chosen, f["physiology"]):
                if at_min:
                    shortest.setdefault(m, []).append(k)
        for m, ks in shortest.items():
            report.warn(
                f"{m}'s fibre is at its shortest length (its path too short for an equilibrium) at "
                f"{len(ks)} frame(s) from {ks[0]} ({table.times[ks[0]]:g} s): OpenSim gives it no active "
                f"force there, so its force scale is 0"
            )
    doc["source"] = (
        f"{file} with model {model_file}, converted by musclefeas-opensim {__version__} with "
        f"OpenSim {opensim.__version__}: {len(table.times)} frames; values in degrees "
        f"(rotational dofs) or metres (translational); per frame, with every coordinate column of the "
        f"file set: moment arms: {arms_text}; lengths: OpenSim's musculotendon path lengths (m).{extra} "
        f"{credits_text(om)}"
    )
    doc["conversion"] = report.as_dict()
    return doc


def frame(om, q, dofs, muscles, endpoint, station, strengths, crossings):
    """One frame's numbers at posture ``q``: computeMomentArm and -dL/dq (dofs x
    muscles), lengths, with ``crossings`` the non-dof coordinates each muscle
    crosses, and on request the Jacobian and the (force scale, passive force)
    pairs."""
    om.set_posture(q)
    out = {
        "cma": om.moment_arms(dofs, muscles),
        "lengths": om.lengths(muscles),
        "crossings": checks.crossings(om, muscles, dofs) if crossings else {},
    }
    if endpoint is not None:
        out["jacobian"] = om.jacobian(dofs, endpoint, station)
    if strengths == "physiology":
        out["physiology"] = om.physiology(muscles)
    out["path"] = om.path_derivatives(dofs, muscles, q)
    return out


def pick(f, keep):
    """A frame's per-muscle numbers for the muscles at indices ``keep``."""
    out = {
        "cma": [[row[j] for j in keep] for row in f["cma"]],
        "path": [[row[j] for j in keep] for row in f["path"]],
        "lengths": [f["lengths"][j] for j in keep],
    }
    if "physiology" in f:
        out["physiology"] = [f["physiology"][j] for j in keep]
    return out
