"""An OpenSim motion (``.mot``/``.sto``, e.g. an inverse-kinematics result) as
a motion of the service's format, with OpenSim's moment arms at every frame
(the format's ``muscles`` + ``moment_arms`` extension)."""

import math
import os

import numpy as np
import opensim

from .. import __version__
from .errors import ConversionError
from .model import AUTO_THRESHOLD, check_dofs, credits_text, explicit_muscles, screen
from .osim import ROTATIONAL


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
        return [
            {label: (math.radians(row[c]) if deg else row[c]) for label, c, deg in cols}
            for row in self.values
        ]


def convert_motion(om, mot_path, dofs, muscles="auto", name=None):
    """The motion-format JSON (a dict) of the motion file at ``mot_path`` for
    model ``om``: the frames' times, the dofs' values (degrees for rotational
    dofs, metres for translational ones) and, at every frame, OpenSim's moment
    arms (Muscle.computeMomentArm) of the muscles about the dofs. Coordinates
    without a column keep the model's default values; muscles: ``auto`` (every
    muscle with |r| > 1e-5 about a dof at some frame), ``all`` or a list."""
    check_dofs(om, dofs)
    table = MotionTable(mot_path)
    for d in dofs:
        if d not in table.labels:
            near = [x for x in table.labels if x in om.coordinate][:30]
            raise ConversionError(
                f"the motion {os.path.basename(mot_path)} has no column for dof {d!r} "
                f"(its coordinate columns: {', '.join(near) or 'none'})"
            )
    postures = table.postures(om)
    chosen = explicit_muscles(om, muscles)
    if chosen is None:
        candidates = set()
        for q in postures:
            om.set_posture(q)
            candidates |= screen(om, dofs)
        chosen = [m.getName() for m in om.muscles if m.getName() in candidates]
    arms = []
    for q in postures:
        om.set_posture(q)
        arms.append(om.moment_arms(dofs, chosen))
    if muscles == "auto":
        a = np.abs(np.asarray(arms))  # frames x dofs x muscles
        keep = [j for j in range(len(chosen)) if a[:, :, j].max(initial=0.0) > AUTO_THRESHOLD]
        if not keep:
            raise ConversionError(
                f"no muscle has a moment arm above {AUTO_THRESHOLD} m about {', '.join(dofs)} in this motion"
            )
        chosen = [chosen[j] for j in keep]
        arms = [[[row[j] for j in keep] for row in r] for r in arms]
    values = []
    for d in dofs:
        v = table.column(d)
        if om.kind(d) == ROTATIONAL and not table.in_degrees:
            v = np.degrees(v)
        values.append(v)
    angles = np.column_stack(values).tolist()
    file, model_file = os.path.basename(mot_path), os.path.basename(om.path)
    return {
        "name": name or os.path.splitext(file)[0],
        "source": (
            f"{file} with model {model_file}, converted by musclefeas-opensim {__version__} with "
            f"OpenSim {opensim.__version__}: {len(table.times)} frames; values in degrees "
            f"(rotational dofs) or metres (translational); moment arms per frame: OpenSim "
            f"Muscle.computeMomentArm with every coordinate column of the file set. "
            f"{credits_text(om)}"
        ),
        "dofs": list(dofs),
        "times": table.times.tolist(),
        "angles_deg": angles,
        "muscles": chosen,
        "moment_arms": arms,
    }
