"""Single runs: ``simulate``, ``mass_matrix``, ``forcing`` and the result they return."""

from __future__ import annotations

import math
import os
import sys
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._files import output_path, writing
from ._validate import array, callable_as, count, real, short
from .base import Base, FixedBase, coordinate_names
from .control import Controller, ControlResult, Motor, control_spec, run_warnings
from .errors import (
    InvalidParameterError,
    ResourceError,
    ToleranceWarning,
    UnknownNameError,
    optional,
)
from .events import Event, JointStop, terminal_count
from .params import GimbalParams
from .profiles import Profile, Spec, as_profile

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "Model",
    "simulate",
    "mass_matrix",
    "forcing",
    "mass_and_forcing",
    "SimulationResult",
    "Impact",
    "METHODS",
    "DERIVED",
]

#: The integration methods (scipy's names).
METHODS = ("RK45", "DOP853")

#: The integrator's defaults (the core's ``SolverOptions::default``), in every entry point's
#: signature and the study files.
DEFAULT_RTOL: float = _core.SOLVER_DEFAULTS["rtol"]
DEFAULT_ATOL: float = _core.SOLVER_DEFAULTS["atol"]
DEFAULT_MAX_STEPS: int = _core.SOLVER_DEFAULTS["max_steps"]
DEFAULT_METHOD: str = _core.SOLVER_DEFAULTS["method"]

FloatArray = NDArray[np.float64]
_DEFAULT_BASE = FixedBase()
_DEFAULT_SPEC = _DEFAULT_BASE.spec()


def _spec(base: Base) -> tuple[str, list[Spec]]:
    """The core's spec of ``base`` (the default base's built once)."""
    return _DEFAULT_SPEC if base is _DEFAULT_BASE else base.spec()

TorqueSpec = Sequence["Profile | float"] | None


class _Derived:
    """A derived output of docs/MODEL.md: computed in Rust, together with every other derived
    output and in one call, the first time any of them is read."""

    def __init__(self, unit: str, doc: str) -> None:
        self.__doc__ = doc
        self.unit = unit  # of the table's columns (SI; "1": dimensionless)
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> _Derived: ...
    @overload
    def __get__(self, obj: SimulationResult, owner: type | None = None) -> FloatArray: ...
    def __get__(
        self, obj: SimulationResult | None, owner: type | None = None
    ) -> FloatArray | _Derived:
        if obj is None:
            return self
        return obj._derived()[self.name]


class Impact(NamedTuple):
    """One joint-stop impact: joint ``joint`` (0 rho, 1 phi, 2 psi) reached ``limit`` at ``t``
    with rate ``rate_before`` and left with ``rate_after`` (= -e rate_before), dissipating
    ``energy_lost`` = (1 - e^2) rate_before^2 / (2 (M^-1)_jj) (J, >= 0): the fall of the kinetic
    energy on a still handle (on a moving one the handle also exchanges work with the gimbal
    through the contact, which is not the impact's loss)."""

    t: float
    joint: int
    limit: float
    rate_before: float
    rate_after: float
    energy_lost: float


@dataclass(eq=False)
class SimulationResult:
    """One run. Fields that scipy's ``OdeResult`` also has mean the same (``t``, ``y``, ``sol``,
    ``t_events``, ``y_events``, ``nfev``, ``status``, ``message``, ``success``); the rest are
    docs/MODEL.md's outputs at each time ``t``.

    The run keeps ``t``, ``q``, ``qd`` and ``qdd``; the derived outputs (positions, rotation
    matrices, forces, energies, ...) are computed in Rust, all in one call, the first time one
    of them is read (``IntegrationError`` then if one is not finite).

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
    T, V, E : (n,) kinetic, potential and total energy (with motors, T has their rotors'
        J q'^2 / 2, and compliant joints add their rotors and springs).
    F_cam : (n, 3) force the gimbal exerts on the camera, in frame C (equal to F_C).
    F_C, F_A2, F_A1 : (n, 3) joint reaction forces on the camera (in C), on arm 2 and motor 3
        (in B) and on arm 1 and motor 2 (in A).
    lock_index : (n,) ``|sin phi|``, zero at gimbal lock.
    sol : DenseSolution or None; with ``dense_output=True``, the steps' interpolants:
        ``sol(t)`` is the state (2k,) at a time (a number or a 0-d array) or (2k, m) at m times
        (a list or a 1-D array), like scipy's OdeSolution: a time outside the run extrapolates
        its first or last step, a non-finite time gives NaN; past the end of a failed run
        (status -1), or where the extrapolation overflows, a time is refused
        (InvalidParameterError), never answered with inf. Times are numbers by the package's
        one rule (strings, bools, complex, None, dates refused). It pickles and deep-copies
        to the same numbers (and so does the whole result).
    t_events, y_events : per event, the times (m,) it occurred and the states (m, 2k) there
        (None without events).
    impacts : tuple of Impact, every joint-stop impact in order.
    control : gimbal_rs.control.ControlResult or None; with ``motors=`` or ``controller=``, the
        commanded and delivered torques, saturation, friction, current, power, the attitude
        error from the controller's target and its state at each output time.
    warnings : the messages of the gimbal_rs.errors.GimbalWarning the run issued (a valid
        result that is almost certainly not what was meant: a control rate too low for the
        gains, a motor saturated for the whole run), also shown in its repr.
    method : "RK45" or "DOP853".
    nfev, n_accepted, n_rejected : integrator statistics (output evaluations not counted;
        DOP853's 3 dense-output evaluations per step are, as in scipy).
    status : 0 when the end of t_span was reached, 1 when a terminal event stopped the run, -1
        when the integration failed.
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    nfev: int
    n_accepted: int
    n_rejected: int
    status: int
    message: str
    t_failed: float | None
    params: GimbalParams
    base: Base
    coordinates: tuple[str, ...] = field(default=("rho", "phi", "psi"))
    sol: _core.DenseSolution | None = None
    t_events: list[FloatArray] | None = None
    y_events: list[FloatArray] | None = None
    impacts: tuple[Impact, ...] = ()
    method: str = "RK45"
    control: ControlResult | None = None
    warnings: tuple[str, ...] = ()
    _torques: list[Spec] | None = field(default=None, repr=False)
    # The model that ran (its motors' rotors are part of the energy).
    _model: Model | None = field(default=None, repr=False)
    _cache: dict[str, FloatArray] | None = field(default=None, repr=False)
    _y: FloatArray | None = field(default=None, repr=False)

    p1 = _Derived("m", "(n, 3) inertial position of motor 1.")
    p2 = _Derived("m", "(n, 3) inertial position of motor 2.")
    p3 = _Derived("m", "(n, 3) inertial position of motor 3.")
    pc = _Derived("m", "(n, 3) inertial position of the camera.")
    v1 = _Derived("m/s", "(n, 3) inertial velocity of motor 1.")
    v2 = _Derived("m/s", "(n, 3) inertial velocity of motor 2.")
    v3 = _Derived("m/s", "(n, 3) inertial velocity of motor 3.")
    vc = _Derived("m/s", "(n, 3) inertial velocity of the camera.")
    a1 = _Derived("m/s^2", "(n, 3) inertial acceleration of motor 1.")
    a2 = _Derived("m/s^2", "(n, 3) inertial acceleration of motor 2.")
    a3 = _Derived("m/s^2", "(n, 3) inertial acceleration of motor 3.")
    ac = _Derived("m/s^2", "(n, 3) inertial acceleration of the camera.")
    w_A = _Derived("rad/s", "(n, 3) inertial angular velocity of arm 1 (with motor 2).")
    w_B = _Derived("rad/s", "(n, 3) inertial angular velocity of arm 2 (with motor 3).")
    w_C = _Derived("rad/s", "(n, 3) inertial angular velocity of the camera.")
    R_H = _Derived("1", "(n, 3, 3) orientation of the base.")
    R_C = _Derived("1", "(n, 3, 3) orientation of the camera.")
    d = _Derived("1", "(n, 3) the camera's pointing direction x_C.")
    T = _Derived("J", "(n,) kinetic energy (J): the bodies' and the motors' rotors'.")
    V = _Derived("J", "(n,) potential energy (J).")
    E = _Derived("J", "(n,) total energy T + V (J).")
    F_cam = _Derived("N", "(n, 3) force the gimbal exerts on the camera, in frame C.")
    F_C = _Derived("N", "(n, 3) joint reaction force on the camera, in C (equal to F_cam).")
    F_A2 = _Derived("N", "(n, 3) joint reaction force on arm 2 and motor 3, in B.")
    F_A1 = _Derived("N", "(n, 3) joint reaction force on arm 1 and motor 2, in A.")
    lock_index = _Derived("1", "(n,) |sin phi|, zero at gimbal lock.")

    @property
    def y(self) -> FloatArray:
        """(2k, n) the state [q, qd] in scipy's layout (built on first read)."""
        if self._y is None:
            n, k = self.q.shape
            try:
                y = np.empty((2 * k, n))
            except MemoryError:
                raise ResourceError(
                    f"the state y (2k, n) at {n} output times needs {16 * k * n / 1e9:.2f} GB "
                    "more; pass fewer output times (t_eval), or a shorter t_span"
                ) from None
            y[:k] = self.q.T
            y[k:] = self.qd.T
            self._y = y
        return self._y

    def _derived(self) -> dict[str, FloatArray]:
        if self._cache is None:
            if self._model is not None:
                # The run's own model: with its motors, whose rigid rotors' kinetic energy
                # J q'^2 / 2 is part of T (docs/MODEL.md, "Motors").
                flat = [np.ascontiguousarray(x).reshape(-1) for x in (self.q, self.qd, self.qdd)]
                out = _unpack_derived(self._model._h.outputs(self.t, *flat), False)
            else:
                out = _derived_outputs(
                    self.params, self.base, self._torques, self.t, self.q, self.qd, self.qdd
                )
            c = self.control
            if c is not None and c.rotor_kinetic is not None and c.spring_potential is not None:
                # Compliant joints: their rotors' kinetic energy and their springs' potential.
                out["T"] = out["T"] + c.rotor_kinetic
                out["V"] = out["V"] + c.spring_potential
                out["E"] = out["T"] + out["V"]
            self._cache = out
        return self._cache

    @property
    def rotor_angle(self) -> FloatArray | None:
        """(n, 3) the rotors' angles theta (rad; a rigid joint's is its link's), with some
        compliant joint (else None): :attr:`control`'s."""
        return None if self.control is None else self.control.rotor_angle

    @property
    def rotor_rate(self) -> FloatArray | None:
        """(n, 3) the rotors' rates theta' (rad/s), with some compliant joint (else None)."""
        return None if self.control is None else self.control.rotor_rate

    @property
    def spring_torque(self) -> FloatArray | None:
        """(n, 3) the torque each joint transmits to its link (N m; a compliant joint's spring
        torque), with some compliant joint (else None)."""
        return None if self.control is None else self.control.spring_torque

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
        """Dict-style access, as on scipy's OdeResult; an unknown name raises
        :class:`~gimbal_rs.errors.UnknownNameError` (a KeyError)."""
        if isinstance(name, str) and not name.startswith("_"):
            try:
                return getattr(self, name)
            except AttributeError:
                pass
        raise UnknownNameError(f"SimulationResult has no {name!r}; see help(SimulationResult)")

    def coordinate(self, name: str) -> FloatArray:
        """The time series of one coordinate ('rho', 'phi', 'psi' or 'x')."""
        try:
            i = self.coordinates.index(name)
        except ValueError:
            raise UnknownNameError(
                f"no coordinate {name!r}; this run has {self.coordinates}"
            ) from None
        return self.q[:, i]

    @property
    def energy_drift(self) -> float:
        """Largest |E(t) - E(t0)| over the run (J)."""
        return float(np.max(np.abs(self.E - self.E[0]))) if self.t.size else 0.0

    @property
    def energy_lost(self) -> float:
        """Kinetic energy removed by all joint-stop impacts (J); 0 with e = 1 or no impact."""
        return float(sum(i.energy_lost for i in self.impacts))

    def outputs_at(self, t: ArrayLike) -> dict[str, FloatArray]:
        """Every output at arbitrary times in the run, from the dense solution.

        Parameters
        ----------
        t : float or (m,) times (the run must have been made with ``dense_output=True``).

        Returns
        -------
        dict
            ``"t"`` (m,), ``"q"``, ``"qd"``, ``"qdd"`` (m, k) and every derived output under its
            attribute name (``"p1"``, ..., ``"R_C"``, ``"E"``, ``"lock_index"``), shaped as the
            attributes with m rows.
        """
        if self.sol is None:
            raise InvalidParameterError(
                "outputs_at needs the dense solution: run simulate(..., dense_output=True)"
            )
        if self.control is not None:
            raise InvalidParameterError(
                "outputs_at recomputes q'' from the model without the run's motors and "
                "controller; for a run with motors=/controller= read the outputs at the run's "
                "output times (pass them as t_eval)"
            )
        ts = _floats("t", t, "a time or an array of times")
        y = np.asarray(self.sol(ts)).reshape(2 * len(self.coordinates), ts.size)
        k = len(self.coordinates)
        q = np.ascontiguousarray(y[:k].T)
        qd = np.ascontiguousarray(y[k:].T)
        out = _derived_outputs(self.params, self.base, self._torques, ts, q, qd, None)
        return {"t": ts, "q": q, "qd": qd, **out}

    def _columns(self) -> list[tuple[str, str, NDArray[Any]]]:
        """The table's columns as ``(name, unit, values)``: the one list that :meth:`table`,
        :meth:`to_csv` and the studies' data files write."""
        cols: list[tuple[str, str, NDArray[Any]]] = [("t", "s", self.t)]
        for suffix, s, per in (("", self.q, ""), ("_dot", self.qd, "/s"),
                               ("_ddot", self.qdd, "/s^2")):  # fmt: skip
            for i, c in enumerate(self.coordinates):
                cols.append((c + suffix, ("m" if c == "x" else "rad") + per, s[:, i]))
        for name in DERIVED:
            cols += _split(name, _UNITS[name], getattr(self, name), "xyz")
        if self.control is not None:
            for name in ControlResult.SERIES:
                if getattr(self.control, name) is None:
                    continue  # the rotors of a run without a compliant joint
                cols += _split(name, ControlResult.UNITS[name], getattr(self.control, name),
                               ("rho", "phi", "psi"))  # fmt: skip
        return cols

    def table(self) -> dict[str, NDArray[Any]]:
        """Every output of the run as named columns (1-D, n each): ``t``, the coordinates
        (``rho``, ``phi``, ``psi``[, ``x``]), their rates (``rho_dot``, ...) and accelerations
        (``rho_ddot``, ...), every derived output (:data:`DERIVED`; vectors as ``p1_x``,
        ``p1_y``, ``p1_z``, matrices as ``R_C_00`` .. ``R_C_22``) and, for a run with motors
        or a controller, every time series of :attr:`control`
        (:data:`~gimbal_rs.control.ControlResult.SERIES`; per joint as ``tau_rho``, ``tau_phi``,
        ``tau_psi``; ``saturated_*`` is bool). Units are SI (:meth:`to_csv` with ``units=True``
        writes them in the header)."""
        return {name: a for name, _, a in self._columns()}

    def to_pandas(self) -> pd.DataFrame:
        """A tidy DataFrame, one row per output time, the columns of :meth:`table`.

        Raises :class:`~gimbal_rs.errors.MissingDependencyError` (an ImportError) with the fix
        when pandas is not installed (it is optional: the ``mc`` extra)."""
        pd = optional("pandas", "SimulationResult.to_pandas",
                      "use table() or to_csv(), which need only numpy")
        return pd.DataFrame(self.table())

    def to_csv(self, path: str | os.PathLike[str], *, units: bool = False,
               digits: int = 17) -> None:  # fmt: skip
        """Write the columns of :meth:`table` as CSV (a header row, then one row per output
        time, ``digits`` significant digits: 17, the default, is full double precision;
        ``saturated_*`` as 0 or 1); with ``units`` each header is ``name [unit]``. Needs only
        numpy."""
        if isinstance(digits, bool) or not isinstance(digits, (int, np.integer)) \
                or not 1 <= digits <= 17:  # fmt: skip
            raise InvalidParameterError(f"digits = {short(digits)}: expected an integer 1 .. 17")
        p = output_path(path, "to_csv")
        cols = self._columns()
        head = [f"{n} [{u}]" if units else n for n, u, _ in cols]
        data = (np.column_stack([a for _, _, a in cols]) if self.t.size
                else np.empty((0, len(cols))))  # fmt: skip
        with writing(p, "to_csv"):
            np.savetxt(p, data, delimiter=",", header=",".join(head), comments="",
                       fmt=f"%.{int(digits)}g")  # fmt: skip

    def __repr__(self) -> str:
        span = f"[{self.t[0]}..{self.t[-1]}]" if len(self.t) else "[]"
        return (
            f"SimulationResult({len(self.t)} points, t={span}, status={self.status}, "
            f"nfev={self.nfev}, accepted={self.n_accepted}, rejected={self.n_rejected}"
            + "".join(f"; warning: {w}" for w in self.warnings) + ")"
        )


#: Every derived output (the ``_Derived`` attributes of :class:`SimulationResult`), in the
#: order of the table's columns, and their units.
DERIVED: tuple[str, ...] = tuple(
    k for k, v in vars(SimulationResult).items() if isinstance(v, _Derived)
)
_UNITS: dict[str, str] = {k: vars(SimulationResult)[k].unit for k in DERIVED}


def _split(name: str, unit: str, a: NDArray[Any], axes: Sequence[str]) -> list[
        tuple[str, str, NDArray[Any]]]:  # fmt: skip
    """An output's table columns: itself (n,), ``name_<axis>`` per column of (n, 3), or
    ``name_<row><col>`` of (n, 3, 3)."""
    if a.ndim == 1:
        return [(name, unit, a)]
    if a.ndim == 2:
        return [(f"{name}_{ax}", unit, a[:, i]) for i, ax in enumerate(axes)]
    return [(f"{name}_{r}{c}", unit, a[:, r, c]) for r in range(3) for c in range(3)]


def _derived_outputs(params: GimbalParams, base: Base, torques: list[Spec] | None,
                     t: FloatArray, q: FloatArray, qd: FloatArray,
                     qdd: FloatArray | None) -> dict[str, FloatArray]:  # fmt: skip
    """Every derived output at the states, from one core call."""
    return _unpack_derived(_core.outputs(
        params.to_array(), _spec(base), np.ascontiguousarray(t, dtype=np.float64),
        np.ascontiguousarray(q).reshape(-1), np.ascontiguousarray(qd).reshape(-1),
        None if qdd is None else np.ascontiguousarray(qdd).reshape(-1), torques=torques,
    ), qdd is None)  # fmt: skip


def _unpack_derived(
    out: _core._Outputs | _core._SimResult, with_qdd: bool
) -> dict[str, FloatArray]:
    """The core's derived-output arrays under the attribute names (``qdd`` too if asked)."""
    p, v, a, w = out["p"], out["v"], out["a"], out["w"]
    T, V = out["T"], out["V"]
    d: dict[str, FloatArray] = {
        "qdd": out["qdd"],
        "p1": p[:, 0], "p2": p[:, 1], "p3": p[:, 2], "pc": p[:, 3],
        "v1": v[:, 0], "v2": v[:, 1], "v3": v[:, 2], "vc": v[:, 3],
        "a1": a[:, 0], "a2": a[:, 1], "a3": a[:, 2], "ac": a[:, 3],
        "w_A": w[:, 0], "w_B": w[:, 1], "w_C": w[:, 2],
        "R_H": out["R_H"], "R_C": out["R_C"], "d": out["d"],
        "T": T, "V": V, "E": T + V,
        "F_cam": out["F_cam"], "F_C": out["F_cam"], "F_A2": out["F_A2"], "F_A1": out["F_A1"],
        "lock_index": out["lock_index"],
    }  # fmt: skip
    if not with_qdd:
        del d["qdd"]
    return d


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
    """A state vector under the one rule for arrays (``_validate.array``), flattened; its
    length and finiteness are checked by the core (one place)."""
    if type(value) is np.ndarray and value.ndim == 1 and value.dtype == np.float64:
        return value  # already what the core takes (any strides): nothing to convert
    a = array(name, value, expected=f"{n} numbers ({', '.join(coordinate_names(n))})")
    if a.ndim == 0:
        raise InvalidParameterError(
            f"{name} = {short(value)}: expected {n} numbers ({', '.join(coordinate_names(n))}), "
            "not one"
        )
    return a.reshape(-1)


def _torque_specs(torques: TorqueSpec) -> list[Spec] | None:
    if torques is None:
        return None
    if isinstance(torques, (str, bytes)) or not isinstance(torques, Iterable) \
            or (isinstance(torques, np.ndarray) and torques.ndim == 0):  # fmt: skip
        raise InvalidParameterError(
            f"torques = {short(torques)}: give three profiles or numbers (rho, phi, psi), e.g. "
            "torques=[0.0, profiles.step(0.5, 0.1), 0.0]"
        )
    ts = list(torques)
    if len(ts) != 3:
        raise InvalidParameterError(
            f"torques: give three profiles or numbers (rho, phi, psi), got {len(ts)}"
        )
    return [as_profile(v, f"torques[{i}]").spec() for i, v in enumerate(ts)]


def _floats(name: str, v: object, what: str) -> FloatArray:
    """A 1-D float64 array under the one rule for arrays (``_validate.array``), flattened."""
    if type(v) is float:  # the common scalar (a default tolerance): no numpy round trip
        return np.array([v])
    return array(name, v, expected=what).reshape(-1)


#: Largest max_steps accepted (the core's rule: a run never needs more).
MAX_STEPS_LIMIT: int = _core.SOLVER_MAX_STEPS
#: The smallest rtol the integrator honours (the core's: 100 machine epsilons); a smaller one
#: is raised to it, with a :class:`~gimbal_rs.errors.ToleranceWarning`.
MIN_RTOL: float = _core.MIN_RTOL

_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__)) + os.sep


def _caller_stacklevel() -> int:
    """The ``stacklevel`` that makes a warning issued by the function calling this name the
    first frame outside the package (the user's call, however deep the package's own calls)."""
    f = sys._getframe(1)
    level = 1
    while f.f_back is not None and f.f_code.co_filename.startswith(_PACKAGE_DIR):
        f, level = f.f_back, level + 1
    return level


def solver_options(
    rtol: object,
    atol: object,
    first_step: object,
    max_step: object,
    max_steps: object,
    *,
    warned: set[float] | None = None,
) -> tuple[float, FloatArray, float | None, float, int]:
    """The integrator options of every entry point (simulate, monte_carlo, run_batch), checked
    for type here and for range by the core's one rule (``_core.check_solver_options``, which
    the study files' [solver] tables go through too): ``(rtol, atol array, first_step,
    max_step, max_steps)``. An rtol below :data:`MIN_RTOL` is raised to it by the core, and
    warned about here (:class:`~gimbal_rs.errors.ToleranceWarning`, once per call of the entry
    point: simulate, monte_carlo, run_batch, a study file when it is loaded: ``warned`` holds
    the rtols already warned about in the call, e.g. a file's [solver] tables).

    Options given as plain floats and ints (the defaults, a loop's fixed tolerances) are
    checked once and kept: a repeated call (a :class:`Model` run in a loop) finds them."""
    key = None
    if type(rtol) is float and type(atol) is float and type(max_step) is float \
            and type(max_steps) is int and (first_step is None or type(first_step) is float):
        key = (rtol, atol, first_step, max_step, max_steps)
        known = _CHECKED_OPTIONS.get(key)
        if known is not None:
            return known
    rtol_f = real("rtol", rtol)
    atol_a = _floats("atol", atol, "one tolerance or one per state component")
    fs = None if first_step is None else real("first_step", first_step, finite=False)
    ms = real("max_step", max_step, finite=False)
    steps = count("max_steps", max_steps, lo=-(2**63), hi=2**63 - 1)
    _core.check_solver_options(rtol_f, atol_a.tolist(), fs, ms, steps)
    if rtol_f < MIN_RTOL and (warned is None or rtol_f not in warned):
        if warned is not None:
            warned.add(rtol_f)
        warnings.warn(ToleranceWarning(
            f"rtol = {short(rtol)} is below {MIN_RTOL!r} (100 machine epsilons), the smallest "
            f"relative tolerance the integrator can honour: it runs with rtol = {MIN_RTOL!r} "
            f"(as scipy does); give rtol >= {MIN_RTOL!r}, or a smaller atol for more accuracy "
            "near zero"), stacklevel=_caller_stacklevel())  # fmt: skip
    out = rtol_f, atol_a, fs, ms, steps
    if key is not None and rtol_f >= MIN_RTOL and len(_CHECKED_OPTIONS) < 256:
        atol_a.flags.writeable = False  # shared by every call that finds it
        _CHECKED_OPTIONS[key] = out
    return out


#: Scalar solver options already checked (:func:`solver_options`), by their values.
_CHECKED_OPTIONS: dict[tuple[float, float, float | None, float, int],
                       tuple[float, FloatArray, float | None, float, int]] = {}  # fmt: skip


EventLike = Event | Callable[[float, FloatArray], float]


def _event_specs(events: object) -> list[_core._EventSpec] | None:
    """Events as the core takes them: built-in Event specs, or Python callables with scipy's
    ``terminal`` and ``direction`` attributes."""
    if events is None:
        return None
    if isinstance(events, Event) or callable(events):
        events = [events]
    if isinstance(events, (str, bytes)) or not isinstance(events, Iterable):
        raise InvalidParameterError(
            f"events = {short(events)}: give a function g(t, y), a gimbal_rs.events.Event, "
            "or a list of them"
        )
    specs: list[_core._EventSpec] = []
    for i, e in enumerate(events):
        if isinstance(e, Event):
            specs.append(e.spec())
        elif callable(e):
            callable_as(f"events[{i}]", e, 2, "g(t, y)")
            direction = real(f"events[{i}].direction", getattr(e, "direction", 0.0))
            count = terminal_count(getattr(e, "terminal", None), f"events[{i}].terminal")
            specs.append(("callable", e, 0, 0.0, count, direction))
        else:
            raise InvalidParameterError(
                f"events[{i}] = {short(e)}: expected a function g(t, y) or a "
                "gimbal_rs.events.Event"
            )
    return specs


def _stop_specs(stops: object) -> list[_core._StopSpec] | None:
    if stops is None:
        return None
    if isinstance(stops, JointStop):
        stops = [stops]
    if isinstance(stops, (str, bytes)) or not isinstance(stops, Iterable):
        raise InvalidParameterError(
            f"joint_stops = {short(stops)}: give a list of gimbal_rs.events.JointStop"
        )
    out: list[_core._StopSpec] = []
    for i, s in enumerate(stops):
        if not isinstance(s, JointStop):
            raise InvalidParameterError(
                f"joint_stops[{i}] = {short(s)}: expected a gimbal_rs.events.JointStop"
            )
        out.append(s.spec())
    return out


def _method(method: object) -> str:
    if not isinstance(method, str) or method not in METHODS:
        raise InvalidParameterError(
            f"method = {short(method)}: expected 'RK45' (the default) or 'DOP853' (fewer "
            "evaluations at tight tolerances)"
        )
    return str(method)


def simulate(
    params: GimbalParams,
    q0: ArrayLike,
    qd0: ArrayLike,
    t_span: tuple[float, float],
    *,
    base: Base | None = None,
    t_eval: ArrayLike | None = None,
    rtol: float = DEFAULT_RTOL,
    atol: float | ArrayLike = DEFAULT_ATOL,
    first_step: float | None = None,
    max_step: float = math.inf,
    max_steps: int = DEFAULT_MAX_STEPS,
    torques: TorqueSpec = None,
    method: str = DEFAULT_METHOD,
    dense_output: bool = False,
    events: EventLike | Sequence[EventLike] | None = None,
    joint_stops: JointStop | Sequence[JointStop] | None = None,
    motors: Motor | Sequence[Motor | None] | None = None,
    controller: Controller | Callable[[float, FloatArray], ArrayLike] | None = None,
) -> SimulationResult:
    """Integrate the gimbal from ``(q0, qd0)`` over ``t_span`` (adaptive Dormand-Prince).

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
        On a joint with a motor they are the motor's open-loop command (added to the
        controller's and clipped at its limit with it).
    motors : a ``gimbal_rs.control.Motor`` on every joint, or three (Motor or None per joint):
        torque limit, rotor inertia, friction, torque constant and resistance.
    controller : a ``gimbal_rs.control`` controller (JointPID, AttitudeController,
        CustomController) or a callable ``(t, y) -> 3 torques`` (a CustomController at 1 kHz),
        evaluated in the core at its rate (zero-order hold; the integrator restarts at every
        sample) or continuously.
    method : "RK45" (Dormand-Prince 5(4), scipy's steps exactly) or "DOP853" (Dormand-Prince
        8(5,3), scipy's DOP853: far fewer evaluations at tight tolerances).
    dense_output : keep every step's interpolant as ``result.sol`` (like scipy's OdeSolution,
        evaluated in Rust), and allow ``result.outputs_at(t)``.
    events : a function ``g(t, y)`` or a ``gimbal_rs.events.Event``, or a list of them, with
        scipy's semantics (``terminal``: bool or a count; ``direction``); zeros are located on
        the interpolant by Brent's method to 4 machine epsilons. Python functions are called
        once per accepted step (plus ~10 times per zero located), with the GIL taken: about
        1 us each; the built-in events of ``gimbal_rs.events`` are evaluated in Rust.
    joint_stops : ``gimbal_rs.events.JointStop`` angle limits (with a coefficient of
        restitution); each impact is in ``result.impacts``.

    A state or an input too large for double precision (M, f or q'' not finite) is never a
    result: at the start it raises IntegrationError; during the run the trial step is rejected,
    and a run that cannot continue ends with status -1 ("the motion blew up").

    Returns
    -------
    SimulationResult
        ``status`` is 1 when a terminal event stopped the run, -1 with a ``message`` when the
        integration failed (as in scipy). Derived outputs are computed on first read.

    Raises
    ------
    InvalidParameterError
        Bad parameters, state, tolerances, t_span, t_eval, method, events or joint stops.
    SingularMassMatrixError
        A coordinate without inertia (e.g. the balanced point-mass camera about psi).
    IntegrationError
        M, f or q'' are not finite at the initial state (it overflows), or an output is.
    ResourceError
        The outputs asked for (t_eval, or every step) cannot be allocated (a MemoryError
        too), with the size and the fix.
    """
    model = Model(params, base=base, torques=torques, motors=motors, controller=controller)
    return model.simulate(
        q0, qd0, t_span, t_eval=t_eval, rtol=rtol, atol=atol, first_step=first_step,
        max_step=max_step, max_steps=max_steps, method=method, dense_output=dense_output,
        events=events, joint_stops=joint_stops,
    )  # fmt: skip


class Model:
    """A gimbal model built once: the parameters, base, joint torques, motors and controller,
    validated and assembled in the core when it is made, so that repeated calls on it
    (:meth:`simulate` in a loop over initial states, :meth:`mass_and_forcing` over a grid of
    states) do not check and rebuild them each time. The plain functions (:func:`simulate`,
    :func:`mass_and_forcing`, :func:`mass_matrix`, :func:`forcing`) make one and call it: the
    numbers are the same.

    >>> import gimbal_rs as g
    >>> m = g.Model(g.GimbalParams())
    >>> m.simulate([0.3, 0.5, 0.2], [0, 0, 0], (0.0, 1.0)).success
    True

    The arguments are :func:`simulate`'s: ``params``, and keyword-only ``base`` (default
    FixedBase()), ``torques``, ``motors`` and ``controller``, checked here (the same
    exceptions). ``params`` and ``base`` are read-only attributes. A model pickles and copies
    as its arguments (built again when loaded; a Python controller must itself pickle).
    """

    __slots__ = ("_params", "_base", "_torques", "_cspec", "_h", "_n", "_args")

    def __init__(
        self,
        params: GimbalParams,
        *,
        base: Base | None = None,
        torques: TorqueSpec = None,
        motors: Motor | Sequence[Motor | None] | None = None,
        controller: Controller | Callable[[float, FloatArray], ArrayLike] | None = None,
    ) -> None:
        self._params = _check_params(params)
        self._base = _check_base(_DEFAULT_BASE if base is None else base)
        self._torques = _torque_specs(torques)
        self._cspec = control_spec(motors, controller)
        self._h = _core.CompiledModel(self._params.to_array(), _spec(self._base),
                                      self._torques, self._cspec)  # fmt: skip
        self._n = self._base.n_coords
        self._args = (torques, motors, controller)

    @property
    def params(self) -> GimbalParams:
        return self._params

    @property
    def base(self) -> Base:
        return self._base

    @property
    def n_coords(self) -> int:
        """The number of coordinates k: 3, or 4 with the force-driven base's slide x."""
        return self._n

    def __repr__(self) -> str:
        powered = "" if self._cspec is None else ", powered"
        return f"Model({self._base!r}, k={self._n}{powered})"

    def __reduce__(self) -> str | tuple[Any, ...]:
        return _rebuild_model, (self._params, self._base, *self._args)

    def simulate(
        self,
        q0: ArrayLike,
        qd0: ArrayLike,
        t_span: tuple[float, float],
        *,
        t_eval: ArrayLike | None = None,
        rtol: float = DEFAULT_RTOL,
        atol: float | ArrayLike = DEFAULT_ATOL,
        first_step: float | None = None,
        max_step: float = math.inf,
        max_steps: int = DEFAULT_MAX_STEPS,
        method: str = DEFAULT_METHOD,
        dense_output: bool = False,
        events: EventLike | Sequence[EventLike] | None = None,
        joint_stops: JointStop | Sequence[JointStop] | None = None,
    ) -> SimulationResult:
        """One run of this model: :func:`simulate`'s arguments after ``params`` (without
        ``base``, ``torques``, ``motors`` and ``controller``, which the model holds); the same
        result and exceptions."""
        n = self._n
        q0a = _vector("q0", q0, n)
        qd0a = _vector("qd0", qd0, n)
        try:
            t0, t1 = t_span
        except (TypeError, ValueError):
            raise InvalidParameterError(f"t_span = {t_span!r}: expected (t0, t1)") from None
        t0, t1 = real("t_span[0]", t0), real("t_span[1]", t1)
        te = None if t_eval is None else _floats("t_eval", t_eval, "an array of output times")
        rtol_f, atol_a, fs, ms, steps = solver_options(rtol, atol, first_step, max_step,
                                                       max_steps)  # fmt: skip
        meth = _method(method)
        if not isinstance(dense_output, (bool, np.bool_)):
            raise InvalidParameterError(f"dense_output = {dense_output!r}: expected True or False")
        ev = _event_specs(events)
        out = self._h.simulate(
            q0a, qd0a, t0, t1, t_eval=te, rtol=rtol_f, atol=atol_a, first_step=fs,
            max_step=ms, max_steps=steps, method=meth, dense_output=bool(dense_output),
            events=ev, stops=_stop_specs(joint_stops),
        )  # fmt: skip
        res = _result(out, self, meth, ev is not None)
        cspec = self._cspec
        if cspec is not None:
            res.control = ControlResult.from_core(out["control"], cspec)
            m0 = self._h.mass_and_forcing(q0a, qd0a, t0)[0]
            found = run_warnings(cspec, res.control, m0, float(q0a[1]))
            for w in found:
                warnings.warn(w, stacklevel=_caller_stacklevel())
            res.warnings = tuple(str(w) for w in found)
        return res

    def mass_and_forcing(
        self, q: ArrayLike, qd: ArrayLike, *, t: float = 0.0
    ) -> tuple[FloatArray, FloatArray]:
        """``(M, f)`` at one state, as :func:`mass_and_forcing` (with the model's torques, and
        its motors' rotor inertia and friction when it has motors)."""
        n = self._n
        return self._h.mass_and_forcing(_vector("q", q, n), _vector("qd", qd, n), real("t", t))

    def mass_matrix(self, q: ArrayLike, *, t: float = 0.0) -> FloatArray:
        """The mass matrix M(q, t), shape (k, k), as :func:`mass_matrix`."""
        n = self._n
        return self._h.mass_and_forcing(_vector("q", q, n), np.zeros(n), real("t", t))[0]

    def forcing(self, q: ArrayLike, qd: ArrayLike, *, t: float = 0.0) -> FloatArray:
        """The forcing vector f(q, qd, t), shape (k,), as :func:`forcing`."""
        return self.mass_and_forcing(q, qd, t=t)[1]


def _rebuild_model(
    params: GimbalParams,
    base: Base,
    torques: TorqueSpec,
    motors: Motor | Sequence[Motor | None] | None,
    controller: Controller | Callable[[float, FloatArray], ArrayLike] | None,
) -> Model:
    """A pickled :class:`Model`, built again from its arguments."""
    return Model(params, base=base, torques=torques, motors=motors, controller=controller)


def _result(
    out: _core._SimResult,
    model: Model,
    method: str,
    events: bool,
) -> SimulationResult:
    q, qd = out["q"], out["qd"]
    params, base = model._params, model._base
    return SimulationResult(
        t=out["t"],
        q=q, qd=qd, qdd=out["qdd"],
        nfev=out["nfev"], n_accepted=out["n_accepted"],
        n_rejected=out["n_rejected"], status=out["status"],
        message=out["message"], t_failed=out["t_failed"],
        params=params, base=base, coordinates=base.coordinates,
        sol=out["sol"],
        t_events=out["t_events"] if events else None,
        y_events=out["y_events"] if events else None,
        impacts=tuple(Impact(*i) for i in out["impacts"]) if out["impacts"] else (),
        method=method, _torques=model._torques, _model=model,
        # Computed by the run already when its states were too large to be sure of them.
        _cache=_unpack_derived(out, False) if "p" in out else None,
    )  # fmt: skip


def mass_and_forcing(
    params: GimbalParams,
    q: ArrayLike,
    qd: ArrayLike,
    *,
    t: float = 0.0,
    base: Base | None = None,
    torques: TorqueSpec = None,
) -> tuple[FloatArray, FloatArray]:
    """``(M, f)`` at one state in one call: M (k, k) and f (k,), so that ``M q'' = f``; what a
    ``solve_ivp`` right-hand side needs, at half the cost of :func:`mass_matrix` and
    :func:`forcing` called one after the other.

    Raises IntegrationError when M or f overflow (are not finite) at this state."""
    return Model(params, base=base, torques=torques).mass_and_forcing(q, qd, t=t)


def mass_matrix(
    params: GimbalParams, q: ArrayLike, *, t: float = 0.0, base: Base | None = None
) -> FloatArray:
    """The mass matrix M(q, t), shape (k, k), symmetric positive (semi-)definite.

    Raises IntegrationError when M overflows (is not finite) at this state."""
    return Model(params, base=base).mass_matrix(q, t=t)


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
    return Model(params, base=base, torques=torques).forcing(q, qd, t=t)
