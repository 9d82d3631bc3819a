"""musclefeas: a client of the musclefeas feasibility service
(:class:`Client`) and, with the ``opensim`` extra, a converter of OpenSim
models and motions (:mod:`musclefeas.convert`, ``musclefeas-opensim``)."""

__version__ = "0.1.0"

from .client import Client, JobFailed, ProblemError  # noqa: E402

__all__ = ["Client", "JobFailed", "ProblemError", "__version__"]
