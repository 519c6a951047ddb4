"""Single runs: ``simulate``, ``mass_matrix``, ``forcing`` and the result they return."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from .base import Base, FixedBase, coordinate_names
from .errors import InvalidParameterError
from .params import GimbalParams
from .profiles import Profile, as_profile

__all__ = ["simulate", "mass_matrix", "forcing", "SimulationResult"]

FloatArray = NDArray[np.float64]
_DEFAULT_BASE = FixedBase()
TorqueSpec = Sequence["Profile | float"] | None


@dataclass(eq=False)
class SimulationResult:
    """One run. Fields that scipy's ``OdeResult`` also has mean the same (``t``, ``y``, ``nfev``,
    ``status``, ``message``, ``success``); the rest are docs/MODEL.md's outputs at each time ``t``.

    Shapes: n output times, k coordinates (3, or 4 with x in the force-driven mode).

    Attributes
    ----------
    t : (n,) output times.
    y : (2k, n) the state [q, qd] in scipy's layout.
    q, qd, qdd : (n, k) coordinates (rho, phi, psi[, x]), their rates and accelerations.
    p1, p2, p3, pc : (n, 3) inertial positions of motor 1, motor 2, motor 3 and the camera.
    v1, v2, v3, vc, a1, a2, a3, ac : (n, 3) their inertial velocities and accelerations.
    w_A, w_B, w_C : (n, 3) inertial angular velocities of arm 1 (with motor 2), arm 2 (with
        motor 3) and the camera.
    R_H, R_C : (n, 3, 3) orientations of the base and the camera.
    d : (n, 3) the camera's pointing direction x_C.
    T, V, E : (n,) kinetic, potential and total energy.
    F_cam : (n, 3) force the gimbal exerts on the camera, in frame C (equal to F_C).
    F_C, F_A2, F_A1 : (n, 3) joint reaction forces on the camera (in C), on arm 2 and motor 3
        (in B) and on arm 1 and motor 2 (in A).
    lock_index : (n,) ``|sin phi|``, zero at gimbal lock.
    nfev, n_accepted, n_rejected : integrator statistics (output evaluations not counted).
    status : 0 when the end of t_span was reached, -1 when the integration failed.
    """

    t: FloatArray
    y: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    p1: FloatArray
    p2: FloatArray
    p3: FloatArray
    pc: FloatArray
    v1: FloatArray
    v2: FloatArray
    v3: FloatArray
    vc: FloatArray
    a1: FloatArray
    a2: FloatArray
    a3: FloatArray
    ac: FloatArray
    w_A: FloatArray
    w_B: FloatArray
    w_C: FloatArray
    R_H: FloatArray
    R_C: FloatArray
    d: FloatArray
    T: FloatArray
    V: FloatArray
    E: FloatArray
    F_cam: FloatArray
    F_C: FloatArray
    F_A2: FloatArray
    F_A1: FloatArray
    lock_index: FloatArray
    nfev: int
    n_accepted: int
    n_rejected: int
    status: int
    message: str
    t_failed: float | None
    params: GimbalParams
    base: Base
    coordinates: tuple[str, ...] = field(default=("rho", "phi", "psi"))

    @property
    def success(self) -> bool:
        return self.status >= 0

    @property
    def njev(self) -> int:
        return 0

    @property
    def nlu(self) -> int:
        return 0

    def __getitem__(self, name: str) -> object:
        """Dict-style access, as on scipy's OdeResult; an unknown name raises KeyError."""
        if not isinstance(name, str) or name.startswith("_"):
            raise KeyError(name)
        try:
            return getattr(self, name)
        except AttributeError:
            raise KeyError(name) from None

    def coordinate(self, name: str) -> FloatArray:
        """The time series of one coordinate ('rho', 'phi', 'psi' or 'x')."""
        try:
            i = self.coordinates.index(name)
        except ValueError:
            raise KeyError(f"no coordinate {name!r}; this run has {self.coordinates}") from None
        return self.q[:, i]

    @property
    def energy_drift(self) -> float:
        """Largest |E(t) - E(t0)| over the run (J)."""
        return float(np.max(np.abs(self.E - self.E[0]))) if self.E.size else 0.0

    def __repr__(self) -> str:
        span = f"[{self.t[0]}..{self.t[-1]}]" if len(self.t) else "[]"
        return (
            f"SimulationResult({len(self.t)} points, t={span}, status={self.status}, "
            f"nfev={self.nfev}, accepted={self.n_accepted}, rejected={self.n_rejected})"
        )


def _check_params(params: object) -> GimbalParams:
    if not isinstance(params, GimbalParams):
        raise InvalidParameterError(
            f"params must be a gimbal_rs.GimbalParams, got {type(params).__name__}"
        )
    return params


def _check_base(base: object) -> Base:
    if not isinstance(base, Base):
        raise InvalidParameterError(
            "base must be FixedBase(...), ForceDrivenBase(...) or PrescribedBase(...), "
            f"got {base!r}"
        )
    return base


def _vector(name: str, value: ArrayLike, n: int) -> FloatArray:
    """A float64 vector; its length and finiteness are checked by the core (one place)."""
    try:
        a = np.array(value, dtype=np.float64).reshape(-1) if np.ndim(value) else None
    except (TypeError, ValueError, OverflowError):
        a = None
    if a is None:
        raise InvalidParameterError(
            f"{name}: expected {n} numbers ({', '.join(coordinate_names(n))}), got {value!r}"
        )
    return a


def _torque_specs(torques: TorqueSpec) -> list[object] | None:
    if torques is None:
        return None
    if isinstance(torques, (str, bytes)) or not isinstance(torques, Iterable):
        raise InvalidParameterError(
            f"torques = {torques!r}: give three profiles or numbers (rho, phi, psi), e.g. "
            "torques=[0.0, profiles.step(0.5, 0.1), 0.0]"
        )
    ts = list(torques)
    if len(ts) != 3:
        raise InvalidParameterError(
            f"torques: give three profiles or numbers (rho, phi, psi), got {len(ts)}"
        )
    return [as_profile(v, f"torques[{i}]").spec() for i, v in enumerate(ts)]


def _real(name: str, v: object) -> float:
    """``v`` as a float (inf allowed), or an InvalidParameterError naming ``name``."""
    if isinstance(v, (bool, str, bytes)):
        raise InvalidParameterError(f"{name} = {v!r}: expected a real number")
    try:
        return float(v)  # type: ignore[arg-type]
    except OverflowError:
        return math.inf if v > 0 else -math.inf  # type: ignore[operator]
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} = {v!r}: expected a real number") from None


def _time(name: str, v: object) -> float:
    f = _real(name, v)
    if not math.isfinite(f):
        raise InvalidParameterError(f"{name} = {f!r} must be finite")
    return f


def _floats(name: str, v: object, what: str) -> FloatArray:
    """A contiguous 1-D float64 array, or an InvalidParameterError naming ``name``."""
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise InvalidParameterError(f"{name} = {_short(v)}: expected {what}") from None
    return np.ascontiguousarray(np.atleast_1d(a).reshape(-1))


def _short(v: object, n: int = 80) -> str:
    r = repr(v)
    return r if len(r) <= n else r[: n - 3] + "..."


#: Largest max_steps accepted (a run never needs more; larger integers do not fit the core).
MAX_STEPS_LIMIT = 2**53


def solver_options(
    rtol: object, atol: object, first_step: object, max_step: object, max_steps: object
) -> tuple[float, FloatArray, float | None, float, int]:
    """The integrator options of every entry point (simulate, monte_carlo, run_batch), checked
    for type here and for range by the core: ``(rtol, atol array, first_step, max_step,
    max_steps)``."""
    rtol_f = _time("rtol", rtol)
    atol_a = _floats("atol", atol, "one tolerance or one per state component")
    fs = None if first_step is None else _real("first_step", first_step)
    ms = _real("max_step", max_step)
    if (isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer))
            or not 1 <= max_steps <= MAX_STEPS_LIMIT):  # fmt: skip
        raise InvalidParameterError(
            f"max_steps = {max_steps!r}: expected an integer from 1 to 2**53"
        )
    return rtol_f, atol_a, fs, ms, int(max_steps)


def simulate(
    params: GimbalParams,
    q0: ArrayLike,
    qd0: ArrayLike,
    t_span: tuple[float, float],
    *,
    base: Base | None = None,
    t_eval: ArrayLike | None = None,
    rtol: float = 1e-6,
    atol: float | ArrayLike = 1e-9,
    first_step: float | None = None,
    max_step: float = math.inf,
    max_steps: int = 1_000_000,
    torques: TorqueSpec = None,
) -> SimulationResult:
    """Integrate the gimbal from ``(q0, qd0)`` over ``t_span`` (adaptive Dormand-Prince 5(4)).

    Parameters
    ----------
    params : GimbalParams
    q0, qd0 : (k,) initial coordinates and rates, order (rho, phi, psi[, x]); rates are relative
        to the parent body, so ``qd0 = 0`` is "at rest on the handle".
    t_span : (t0, t1); t1 < t0 integrates backward.
    base : FixedBase (default), ForceDrivenBase or PrescribedBase.
    t_eval : (m,) output times within t_span, sorted in the direction of integration; by
        default every accepted step. Output times never shorten steps (dense output).
    rtol, atol : tolerances as in scipy (atol scalar or one per state component, 2k).
    first_step, max_step, max_steps : step control: first_step > 0 (ignored for a zero-length
        span), max_step > 0 (may be inf), max_steps an integer 1 .. 2**53 capping step attempts.
    torques : optional joint torques (rho, phi, psi), each a profile or a number (N m).

    A state or an input too large for double precision (M, f or q'' not finite) is never a
    result: at the start it raises IntegrationError; during the run the trial step is rejected,
    and a run that cannot continue ends with status -1 ("the motion blew up").

    Returns
    -------
    SimulationResult
        ``status`` is -1 with a ``message`` when the integration failed (as in scipy).

    Raises
    ------
    InvalidParameterError
        Bad parameters, state, tolerances, t_span or t_eval.
    SingularMassMatrixError
        A coordinate without inertia (e.g. the balanced point-mass camera about psi).
    IntegrationError
        M, f or q'' are not finite at the initial state (it overflows), or an output is.
    MemoryError
        The outputs asked for (t_eval, or every step) cannot be allocated.
    """
    params = _check_params(params)
    base = _check_base(_DEFAULT_BASE if base is None else base)
    n = base.n_coords
    q0a = _vector("q0", q0, n)
    qd0a = _vector("qd0", qd0, n)
    try:
        t0, t1 = t_span
    except (TypeError, ValueError):
        raise InvalidParameterError(f"t_span = {t_span!r}: expected (t0, t1)") from None
    t0, t1 = _time("t_span[0]", t0), _time("t_span[1]", t1)
    te = None if t_eval is None else _floats("t_eval", t_eval, "an array of output times")
    rtol_f, atol_a, fs, ms, steps = solver_options(rtol, atol, first_step, max_step, max_steps)
    out = _core.simulate(
        params.to_array(), base.spec(), q0a, qd0a, t0, t1,
        t_eval=te, rtol=rtol_f, atol=atol_a, first_step=fs,
        max_step=ms, max_steps=steps, torques=_torque_specs(torques),
    )  # fmt: skip
    return _result(out, params, base)


def _result(out: dict[str, object], params: GimbalParams, base: Base) -> SimulationResult:
    q = out["q"]
    qd = out["qd"]
    assert isinstance(q, np.ndarray) and isinstance(qd, np.ndarray)
    p, v, a, w = out["p"], out["v"], out["a"], out["w"]
    assert isinstance(p, np.ndarray) and isinstance(v, np.ndarray)
    assert isinstance(a, np.ndarray) and isinstance(w, np.ndarray)
    T, V = out["T"], out["V"]
    assert isinstance(T, np.ndarray) and isinstance(V, np.ndarray)
    return SimulationResult(
        t=out["t"],  # type: ignore[arg-type]
        y=np.concatenate([q, qd], axis=1).T.copy(),
        q=q, qd=qd, qdd=out["qdd"],  # type: ignore[arg-type]
        p1=p[:, 0], p2=p[:, 1], p3=p[:, 2], pc=p[:, 3],
        v1=v[:, 0], v2=v[:, 1], v3=v[:, 2], vc=v[:, 3],
        a1=a[:, 0], a2=a[:, 1], a3=a[:, 2], ac=a[:, 3],
        w_A=w[:, 0], w_B=w[:, 1], w_C=w[:, 2],
        R_H=out["R_H"], R_C=out["R_C"], d=out["d"],  # type: ignore[arg-type]
        T=T, V=V, E=T + V,
        F_cam=out["F_cam"], F_C=out["F_cam"],  # type: ignore[arg-type]
        F_A2=out["F_A2"], F_A1=out["F_A1"], lock_index=out["lock_index"],  # type: ignore[arg-type]
        nfev=int(out["nfev"]), n_accepted=int(out["n_accepted"]),  # type: ignore[call-overload]
        n_rejected=int(out["n_rejected"]), status=int(out["status"]),  # type: ignore[call-overload]
        message=str(out["message"]), t_failed=out["t_failed"],  # type: ignore[arg-type]
        params=params, base=base, coordinates=base.coordinates,
    )  # fmt: skip


def _mf(params: GimbalParams, q: ArrayLike, qd: ArrayLike | None, t: float, base: Base | None,
        torques: TorqueSpec) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    params = _check_params(params)
    base = _check_base(_DEFAULT_BASE if base is None else base)
    n = base.n_coords
    qa = _vector("q", q, n)
    qda = np.zeros(n) if qd is None else _vector("qd", qd, n)
    m, f = _core.mass_and_forcing(params.to_array(), base.spec(), qa, qda, _time("t", t),
                                  torques=_torque_specs(torques))  # fmt: skip
    return m, f


def mass_matrix(
    params: GimbalParams, q: ArrayLike, *, t: float = 0.0, base: Base | None = None
) -> FloatArray:
    """The mass matrix M(q, t), shape (k, k), symmetric positive (semi-)definite.

    Raises IntegrationError when M overflows (is not finite) at this state."""
    return _mf(params, q, None, t, base, None)[0]


def forcing(
    params: GimbalParams,
    q: ArrayLike,
    qd: ArrayLike,
    *,
    t: float = 0.0,
    base: Base | None = None,
    torques: TorqueSpec = None,
) -> FloatArray:
    """The forcing vector f(q, qd, t), shape (k,), so that ``M q'' = f``.

    Raises IntegrationError when M or f overflow (are not finite) at this state, e.g. for
    rates far beyond physical ones."""
    return _mf(params, q, qd, t, base, torques)[1]
