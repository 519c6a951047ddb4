"""The typed exceptions of gimbal_rs (the Rust core's errors are converted into these) and its
typed warnings."""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = [
    "GimbalError",
    "InvalidParameterError",
    "SingularMassMatrixError",
    "IntegrationError",
    "UnknownNameError",
    "OutputFileError",
    "ClusterError",
    "MissingDependencyError",
    "ResourceError",
    "NoSuccessError",
    "optional",
    "EXTRAS",
    "GimbalWarning",
    "DestabilisingGainWarning",
    "ControlRateWarning",
    "SaturationWarning",
    "GimbalLockWarning",
    "ToleranceWarning",
]


class GimbalError(Exception):
    """Base class of every error gimbal_rs raises on purpose."""


class InvalidParameterError(GimbalError, ValueError):
    """A parameter, initial state, profile or solver option is invalid.

    The message names the offending value, what was expected and how to fix it.
    """


class SingularMassMatrixError(GimbalError):
    """The mass matrix is singular or numerically singular: some coordinate has no inertia.

    This is the report's balanced point-mass camera: its centre of mass sits on the psi axis and,
    with no rotational inertia, nothing resists psi''. Attributes ``coordinate`` and ``t`` name
    the coordinate and the time.
    """

    def __init__(self, message: str, coordinate: str | None = None, t: float | None = None):
        super().__init__(message)
        self.coordinate = coordinate
        self.t = t


class UnknownNameError(GimbalError, KeyError):
    """A name the object does not have: a coordinate, an output or a table column. It is a
    KeyError too, as dict-style access raises; the message lists the names there are."""

    def __str__(self) -> str:
        # KeyError's own str() quotes the message as it would a key.
        return str(self.args[0]) if self.args else ""


class OutputFileError(GimbalError, OSError):
    """A result could not be written to the file asked for (a folder in the way, a missing
    parent folder, no permission); the message names the path and the reason."""


class IntegrationError(GimbalError):
    """The integrator could not finish (step size too small, too many steps, non-finite state)."""

    def __init__(self, message: str, t: float | None = None):
        super().__init__(message)
        self.t = t


class ResourceError(GimbalError, MemoryError):
    """A result would not fit in the memory this process can allocate (a Monte Carlo batch of
    too many samples, too many output times): raised before the work starts, with the size
    and the fix (fewer samples per call, ``chunk_size``, fewer output times). It is a
    MemoryError too, so ``except MemoryError`` still catches it."""


class NoSuccessError(GimbalError, ValueError):
    """A statistic was asked of a Monte Carlo result none of whose samples succeeded: there
    is no value to give (never NaN). The message says how many failed and why the first did;
    ``MonteCarloResult.failed`` has every message, ``ok.any()`` tells beforehand."""


#: The pip extra that brings each optional package (pyproject.toml's optional-dependencies).
EXTRAS = {
    "pandas": "mc",
    "pyarrow": "mc",
    "distributed": "mc",
    "dask": "mc",
    "tqdm": "mc",
    "control": "control",
    "cma": "tune",
    "scipy": "reference",
    "sympy": "reference",
}


class MissingDependencyError(GimbalError, ImportError):
    """An optional package a function needs is not installed; the message names the function,
    the package and the ``pip install "gimbal_rs[EXTRA]"`` that brings it (and a way without it,
    where there is one). It is an ImportError too, as a missing import is."""


def optional(module: str, what: str, instead: str | None = None) -> ModuleType:
    """``import module``, or a :class:`MissingDependencyError` saying that ``what`` needs it
    and how to install it (``instead``: what works without it)."""
    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        extra = EXTRAS.get(top)
        fix = f'pip install "gimbal_rs[{extra}]"' if extra else f"pip install {top}"
        alt = f" (or {instead})" if instead else ""
        raise MissingDependencyError(
            f"{what} needs {top}, which is not installed: {fix}{alt}", name=top
        ) from None


class ClusterError(GimbalError):
    """A Dask cluster could not run a Monte Carlo study's samples: a worker died (Dask's
    ``KilledWorker``), the client lost the cluster, or a worker could not run the core. The
    message says which samples and what to do; ``result`` is a
    :class:`~gimbal_rs.MonteCarloResult` of every sample that finished (the others have status
    ``not_run``), so finished work is never lost."""

    def __init__(self, message: str, result: object = None):
        super().__init__(message)
        self.result = result


# -- warnings: the result is valid, but almost certainly not what was meant --------------------
class GimbalWarning(UserWarning):
    """Base class of the warnings gimbal_rs issues (Python ``warnings``): the call succeeded
    and its result is valid, but it is almost certainly not what was meant. Each says why and
    how to fix it; a run's warnings are also in its ``warnings`` (``SimulationResult``) or its
    ``meta["warnings"]`` (``MonteCarloResult``). Silence one class with
    ``warnings.simplefilter("ignore", gimbal_rs.errors.SaturationWarning)``."""


class DestabilisingGainWarning(GimbalWarning):
    """A controller gain is negative: it pushes the camera away from its target instead of
    towards it (positive feedback)."""


class ControlRateWarning(GimbalWarning):
    """A sampled controller's rate is too low for its gains: the loop, sampled with zero-order
    hold (and its one-sample delay, if set), is unstable although the same law run continuously
    holds. The message gives the rate from which it is stable."""


class SaturationWarning(GimbalWarning):
    """A motor's command exceeded its torque limit for the whole run: the controller never had
    authority, and the result shows the motor at its limit, not the control law."""


class GimbalLockWarning(GimbalWarning):
    """Motors-on samples start at gimbal lock (phi = 0, motor 1's and motor 3's axes aligned),
    where the joints cannot turn the camera about one axis: the balanced preset's static
    equilibrium, the Monte Carlo default start."""


class ToleranceWarning(GimbalWarning):
    """A solver tolerance was raised to the floor the integrator can honour: an ``rtol`` below
    100 machine epsilons (``gimbal_rs.simulate.MIN_RTOL``, the core's) is run at that floor, as
    scipy does. The message gives the value given and the value used."""
