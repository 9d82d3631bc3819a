"""Joint moments of a motion by OpenSim's InverseDynamicsTool: the
generalized forces (``<coordinate>_moment`` in N m, ``<coordinate>_force`` in
N) that produce the motion's accelerations, as OpenSim writes them (a
``.sto``; the service reads it as a task, FORMAT.md)."""

import os
import tempfile

import opensim

from .errors import ConversionError
from .motion import MotionTable


def inverse_dynamics(om, mot_path, external_loads=None, lowpass_hz=None):
    """The text of the InverseDynamicsTool's output for model ``om`` (an
    OsimModel) along the motion at ``mot_path`` over its whole time range,
    muscles excluded from the model's forces (the moments are the muscles'
    task). external_loads: an ExternalLoads XML file (e.g. ground reaction
    forces); lowpass_hz: the tool's low-pass filter of the coordinates (None:
    not filtered; OpenSim's GUI suggests 6 Hz for marker-based motions)."""
    table = MotionTable(mot_path)
    if external_loads is not None and not os.path.isfile(external_loads):
        raise ConversionError(f"{external_loads}: no such file")
    if lowpass_hz is not None and not lowpass_hz > 0:
        raise ConversionError(f"--lowpass-hz must be > 0, not {lowpass_hz}")
    with tempfile.TemporaryDirectory(prefix="musclefeas-id-") as tmp:
        tool = opensim.InverseDynamicsTool()
        # A copy (kept alive while the tool runs): the tool switches the
        # muscles off in the model it is given, and om stays as it was.
        model = opensim.Model(om.model)
        model.initSystem()
        tool.setModel(model)
        tool.setCoordinatesFileName(os.path.abspath(mot_path))
        tool.setStartTime(float(table.times[0]))
        tool.setEndTime(float(table.times[-1]))
        excluded = opensim.ArrayStr()
        excluded.append("Muscles")
        tool.setExcludedForces(excluded)
        tool.setLowpassCutoffFrequency(-1.0 if lowpass_hz is None else float(lowpass_hz))
        if external_loads is not None:
            tool.setExternalLoadsFileName(os.path.abspath(external_loads))
        tool.setResultsDir(tmp)
        tool.setOutputGenForceFileName("inverse_dynamics.sto")
        try:
            ok = tool.run()
        except RuntimeError as e:
            raise ConversionError(f"OpenSim's InverseDynamicsTool failed: {e}") from None
        out = os.path.join(tmp, "inverse_dynamics.sto")
        if not ok or not os.path.isfile(out):
            raise ConversionError("OpenSim's InverseDynamicsTool wrote no result")
        with open(out) as f:
            return f.read()
