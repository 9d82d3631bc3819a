"""musclefeas: a client of the musclefeas feasibility service
(:class:`Client`) and, with the ``opensim`` extra, a converter of OpenSim
models and motions (:mod:`musclefeas.convert`, ``musclefeas-opensim``)."""

from .client import Client, JobFailed, ProblemError

#: The version of the service this package belongs to (Cargo.toml's).
__version__ = "0.1.0"

__all__ = ["Client", "JobFailed", "ProblemError", "__version__"]
