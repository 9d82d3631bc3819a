"""OpenSim models and motions converted into the service's formats by OpenSim
itself (needs the ``opensim`` extra). Command line: ``musclefeas-opensim``."""

from .errors import ConversionError
from .model import AUTO_THRESHOLD, FORCE_SCALES, convert_model, load
from .motion import MotionTable, convert_motion

__all__ = [
    "AUTO_THRESHOLD",
    "FORCE_SCALES",
    "ConversionError",
    "MotionTable",
    "convert_model",
    "convert_motion",
    "load",
]
