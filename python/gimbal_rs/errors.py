"""The typed exceptions of gimbal_rs; the Rust core's errors are converted into these."""

from __future__ import annotations

__all__ = [
    "GimbalError",
    "InvalidParameterError",
    "SingularMassMatrixError",
    "IntegrationError",
    "UnknownNameError",
    "OutputFileError",
    "ClusterError",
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


class ClusterError(GimbalError):
    """A Dask cluster could not run a Monte Carlo study's samples: a worker died (Dask's
    ``KilledWorker``), the client lost the cluster, or a worker could not run the core. The
    message says which samples and what to do; ``result`` is a
    :class:`~gimbal_rs.MonteCarloResult` of every sample that finished (the others have status
    ``not_run``), so finished work is never lost."""

    def __init__(self, message: str, result: object = None):
        super().__init__(message)
        self.result = result
