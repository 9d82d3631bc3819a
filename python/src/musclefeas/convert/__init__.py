"""OpenSim models and motions converted into the service's formats by OpenSim
itself (needs the ``opensim`` extra), with a report of what a careful user
checks before trusting them (checks.py). Command line: ``musclefeas-opensim``."""

from .checks import MOMENT_ARM_TOLERANCE, PATH_SWITCH_TOLERANCE
from .dynamics import inverse_dynamics
from .errors import ConversionError
from .model import AUTO_THRESHOLD, FORCE_SCALES, convert_model, load
from .motion import STRENGTHS, MotionTable, convert_motion

__all__ = [
    "AUTO_THRESHOLD",
    "FORCE_SCALES",
    "MOMENT_ARM_TOLERANCE",
    "PATH_SWITCH_TOLERANCE",
    "STRENGTHS",
    "ConversionError",
    "MotionTable",
    "convert_model",
    "convert_motion",
    "inverse_dynamics",
    "load",
]
