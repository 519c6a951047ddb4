"""One rule for array-likes and numbers at every public function (issue 22).

Each array argument of each public function is passed in every layout and dtype a NumPy user
passes (a column view, negative and non-unit strides, Fortran order, read-only, float32, float16,
integers, nested lists, lists of numpy scalars, a pandas Series or DataFrame); the result must
equal the call with the same numbers as a plain float64 list. Each kind that is not an array of
real numbers (strings, also inside lists; complex numbers; bools; None; objects; ragged nested
lists; dates and time spans) must be refused with an InvalidParameterError naming the argument.
Numbers and counts likewise (0-d arrays, numpy scalars; bools, huge ints, complex, dates refused).
"""

from __future__ import annotations

import datetime
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control, events, profiles, reference
from gimbal_rs import montecarlo as mc

P = g.GimbalParams()
Q = [0.0, 0.3, 0.0]
QD = [0.0, 0.0, 0.0]
ROT = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # exact in every dtype
HAND = g.PrescribedBase(pitch=profiles.sine(0.01, 2.0))


def _out(x: Any) -> list[np.ndarray]:
    """Every array (and number and text) of a result, for comparison."""
    if isinstance(x, np.ndarray):
        return [x]
    if x is None:
        return []
    if isinstance(x, (str, bytes)):
        return [np.frombuffer(x.encode() if isinstance(x, str) else x, dtype=np.uint8)]
    if isinstance(x, (profiles.Profile, control.Controller, control.SensorNoise,
                      mc.Distribution, mc.Initial, mc.Component, events.Event)):  # fmt: skip
        return _out(repr(x))  # frozen dataclasses of numbers: their repr says all
    if isinstance(x, g.SimulationResult):
        return [x.t, x.y]
    if isinstance(x, mc.MonteCarloResult):
        return [np.asarray(v) for k, v in sorted(x.table.items()) if k != "message"]
    if isinstance(x, (tuple, list)):
        return [a for v in x for a in _out(v)]
    if isinstance(x, dict):
        return [a for k in sorted(x) for a in _out(x[k])]
    if hasattr(x, "__dataclass_fields__"):
        return [a for k in x.__dataclass_fields__ for a in _out(getattr(x, k))]
    return [np.asarray(x, dtype=np.float64)]


@dataclass(frozen=True)
class Case:
    """``call(x)`` with the array argument ``name`` = x, and x's plain value."""

    name: str
    call: Callable[[Any], Any]
    value: Any
    ints: bool = True  # the values rounded to integers are still a valid input
    low_precision: bool = True  # float16 / float32 values are still a valid input
    optional: bool = False  # None is the argument's default


CASES = [
    Case("simulate q0", lambda x: g.simulate(P, x, QD, (0, 0.05)), [0.25, 0.5, -0.125]),
    Case("simulate qd0", lambda x: g.simulate(P, Q, x, (0, 0.05)), [0.5, -1.0, 0.25]),
    Case("simulate t_eval", lambda x: g.simulate(P, Q, QD, (0, 2.0), t_eval=x),
         [0.0, 0.5, 1.0, 2.0], optional=True),
    Case("simulate atol", lambda x: g.simulate(P, Q, QD, (0, 0.05), atol=x), [1e-9] * 6,
         ints=False, low_precision=False),
    Case("mass_matrix q", lambda x: g.mass_matrix(P, x), [0.25, 0.5, -0.125]),
    Case("forcing qd", lambda x: g.forcing(P, Q, x), [0.5, -1.0, 0.25], optional=True),
    Case("mass_and_forcing q", lambda x: g.mass_and_forcing(P, x, QD), [0.25, 0.5, -0.125]),
    Case("inverse_dynamics q", lambda x: g.inverse_dynamics(P, x, np.zeros((2, 3)),
                                                          np.zeros((2, 3))),
         [[0.25, 0.5, -0.125], [1.0, 2.0, 0.5]]),
    Case("inverse_dynamics t", lambda x: g.inverse_dynamics(P, [Q, Q], [QD, QD], [QD, QD], t=x,
                                                          base=HAND), [0.0, 1.0]),
    Case("holding t", lambda x: g.holding(P, HAND, ROT, x), [0.0, 1.0, 2.0, 3.0]),
    Case("holding target", lambda x: g.holding(P, HAND, x, [0.0, 0.5, 1.0]), ROT),
    Case("camera_angles R_C", lambda x: g.camera_angles(x), ROT),
    Case("camera_angles t", lambda x: g.camera_angles(ROT, HAND, t=x), [0.0, 1.0, 2.0]),
    Case("pointing_angles d", lambda x: g.pointing_angles(x), [[1.0, 0.5, 0.25], [1.0, 0, 0]]),
    Case("pointing_angles near", lambda x: g.pointing_angles([1.0, 0.5, 0.25], near=x),
         [0.25, 0.5, 1.0], optional=True),
    Case("pointing_index q", lambda x: g.pointing_index(x), [[0.25, 0.5, -0.125]] * 2),
    Case("camera_orientation heading", lambda x: g.camera_orientation(x, 0.25),
         [0.0, 1.0, -0.5]),
    Case("linearize q", lambda x: g.linearize(P, x), [0.25, 0.5, -0.125]),
    Case("linearize tau", lambda x: g.linearize(P, Q, tau=x), [0.25, 0.5, -0.125]),
    Case("natural_frequencies q", lambda x: g.natural_frequencies(P, q=x), [0.0, -0.5, 1.5],
         optional=True),
    Case("holding_torque_map elevation", lambda x: g.holding_torque_map(P, x, [0.0]),
         [0.0, 0.5, 1.0]),
    Case("equilibrium guess", lambda x: g.equilibrium(P, guess=x), [0.0, 0.25, -1.5]),
    Case("GimbalParams camera_offset", lambda x: g.GimbalParams(camera_offset=x),
         [0.04, 0.0, 0.04], ints=False, optional=True),
    Case("GimbalParams Ic", lambda x: g.GimbalParams(Ic=x), np.diag([2e-3, 2e-3, 1e-3]).tolist(),
         ints=False),
    Case("GimbalParams damping", lambda x: g.GimbalParams(damping=x), [0.0, 1.0, 2.0]),
    Case("spline t", lambda x: profiles.spline(x, [0.0, 1.0, 0.5])(0.75), [0.0, 1.0, 2.0]),
    Case("spline values", lambda x: profiles.spline([0.0, 1.0, 2.0], x)(0.75), [0.0, 1.0, 0.5]),
    Case("profile times", lambda x: profiles.sine(1.0, 0.25)(x), [0.0, 1.0, 3.0]),
    Case("sum_of_sines amplitudes", lambda x: profiles.sum_of_sines(x, [1.0, 2.0]),
         [0.5, 0.25]),
    Case("polynomial", lambda x: profiles.Polynomial(x), [0.5, 0.25, 1.0]),
    Case("torques", lambda x: g.forcing(P, Q, QD, torques=x), [0.5, 0.25, -1.0], optional=True),
    Case("JointPID kp", lambda x: control.JointPID(kp=x), [1.0, 2.0, 0.5]),
    Case("JointPID reference", lambda x: control.JointPID(kp=1.0, reference=x), [0.0, 0.5, 0.0]),
    Case("AttitudeController orientation",
         lambda x: control.AttitudeController(kp=1.0, orientation=x), ROT, optional=True),
    Case("AttitudeController direction",
         lambda x: control.AttitudeController(kp=1.0, target="point", direction=x),
         [1.0, 0.0, 0.5]),
    Case("choice values", lambda x: mc.choice(x), [0.5, 1.0, 2.0]),
    Case("Initial q", lambda x: mc.Initial(mode="given", q=x), [0.25, 0.5, -0.125]),
    Case("Initial guess", lambda x: mc.Initial(guess=x), [0.25, 0.5, -0.125]),
    Case("Component band", lambda x: mc.Component("c", ("pitch",), mc.fixed(0.01), band=x),
         [1.0, 2.0]),
    Case("recorded_motion", lambda x: mc.recorded_motion(x)[4](0.5),
         [[0, 0, 0, 0, 0, 0.0, 0], [1, 0, 0, 0, 0, 0.5, 0], [2, 0, 0, 0, 0, 1.0, 0]]),
    Case("run_batch q0", lambda x: g.run_batch(P, x, t_end=0.01, threads=1),
         [[0.25, 0.5, -0.125], [0.0, 1.0, 0.0]]),
    Case("monte_carlo damping", lambda x: g.monte_carlo(P, 1, t_end=0.01, damping=x, threads=1),
         [0.0, 1.0, 2.0], ints=False, optional=True),
    Case("reference forcing q", lambda x: reference.forcing(P, x, QD), [0.25, 0.5, -0.125]),
    Case("percentiles q", lambda x: _batch().percentiles("camera_jitter_rms", x),
         [5.0, 50.0, 95.0]),
    Case("summary q", lambda x: _batch().summary(q=x), [5.0, 50.0, 95.0]),
    Case("natural_frequencies guess (with q)",
         lambda x: g.natural_frequencies(P, q=[0.0, -0.5, 1.5], guess=x), [0.0, 0.25, -1.5]),
]


@functools.cache
def _batch() -> mc.MonteCarloResult:
    # (on a moving handle: every statistic is defined, rotation_transmission included)
    return g.run_batch(P, [Q, [0.0, 0.5, 0.0], [0.0, 0.7, 0.0]], base=HAND, t_end=0.01,
                       threads=1)  # fmt: skip


def _column(a: np.ndarray) -> np.ndarray:
    return np.stack([a, np.zeros_like(a)], axis=-1)[..., 0]


def _negative(a: np.ndarray) -> np.ndarray:
    return np.flip(np.flip(a).copy())


def _every_other(a: np.ndarray) -> np.ndarray:
    return np.repeat(a, 2, axis=-1)[..., ::2]


def _readonly(a: np.ndarray) -> np.ndarray:
    b = a.copy()
    b.setflags(write=False)
    return b


def _numpy_scalars(a: np.ndarray) -> list[Any]:
    return list(a) if a.ndim == 1 else [_numpy_scalars(r) for r in a]


def _pandas(a: np.ndarray) -> Any:
    pd = pytest.importorskip("pandas")
    return pd.Series(a) if a.ndim == 1 else pd.DataFrame(a)


# name -> (make the variant from a float64 array, the dtype its values are rounded through)
LAYOUTS: dict[str, tuple[Callable[[np.ndarray], Any], Any]] = {
    "column view": (_column, np.float64),
    "negative strides": (_negative, np.float64),
    "every other": (_every_other, np.float64),
    "Fortran order": (np.asfortranarray, np.float64),
    "read-only": (_readonly, np.float64),
    "float32": (lambda a: a, np.float32),
    "float16": (lambda a: a, np.float16),
    "int64": (lambda a: a, np.int64),
    "int32 Fortran": (np.asfortranarray, np.int32),
    "uint8": (lambda a: a, np.uint8),
    "nested list": (lambda a: a.tolist(), np.float64),
    "tuple": (lambda a: tuple(map(tuple, a)) if a.ndim == 2 else tuple(a), np.float64),
    "list of numpy scalars": (_numpy_scalars, np.float64),
    "list of float32 scalars": (_numpy_scalars, np.float32),
    "pandas": (_pandas, np.float64),
}


def _same(a: Any, b: Any) -> None:
    xa, xb = _out(a), _out(b)
    assert len(xa) == len(xb)
    for u, v in zip(xa, xb, strict=True):
        np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_every_layout_and_dtype_is_the_plain_call(case: Case, layout: str) -> None:
    make, dtype = LAYOUTS[layout]
    base = np.asarray(case.value, dtype=np.float64)
    if np.dtype(dtype).kind in "iu":
        if not case.ints:
            pytest.skip("the values rounded to integers are not a valid input")
        base = np.abs(base) if np.dtype(dtype).kind == "u" else base
        if case.value is ROT or (base.ndim == 2 and base.shape[1] == 7):
            base = np.abs(base)  # a permutation stays a rotation; times stay increasing
        vals = np.round(base).astype(dtype)
        if np.dtype(dtype).kind == "u" and case.value is ROT:
            pytest.skip("a rotation has negative entries")
    elif dtype is not np.float64:
        if not case.low_precision:
            pytest.skip("the values rounded to low precision are not a valid input")
        vals = base.astype(dtype)
    else:
        vals = base
    plain = vals.astype(np.float64).tolist()
    try:
        expected = case.call(plain)
    except g.InvalidParameterError:
        pytest.skip("the rounded values are refused as values (not as a layout)")
    _same(case.call(make(np.asarray(vals))), expected)


def _flat_strings(a: np.ndarray) -> Any:
    return np.vectorize(str)(a).tolist()


# name -> make a refused value from the valid float64 array
REFUSED: dict[str, Callable[[np.ndarray], Any]] = {
    "strings in a list": _flat_strings,
    "a string array": lambda a: np.vectorize(str)(a),
    "one string in a list": lambda a: ["0", *a.reshape(-1)[1:].tolist()],
    "a string": lambda a: " ".join(map(str, a.reshape(-1))),
    "bytes": lambda a: b"0 0 0",
    "complex array": lambda a: a + 1j,
    "complex in a list": lambda a: [complex(a.reshape(-1)[0], 1), *a.reshape(-1)[1:].tolist()],
    "bool array": lambda a: a != 0,
    "a bool in a list": lambda a: [True, *a.reshape(-1)[1:].tolist()],
    "None": lambda a: None,
    "None in a list": lambda a: [None, *a.reshape(-1)[1:].tolist()],
    "object array": lambda a: np.array([object()] * a.size, dtype=object).reshape(a.shape),
    "ragged": lambda a: [a.reshape(-1)[:1].tolist(), a.reshape(-1).tolist()],
    "datetime64": lambda a: np.zeros(a.shape, dtype="datetime64[s]"),
    "timedelta64": lambda a: np.zeros(a.shape, dtype="timedelta64[s]"),
    "datetimes": lambda a: [datetime.datetime(2026, 1, 1)] * a.size,
}


@pytest.mark.parametrize("kind", list(REFUSED))
@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_every_refused_kind_is_a_typed_error(case: Case, kind: str) -> None:
    if case.optional and kind == "None":
        pytest.skip("None is the argument's default")
    bad = REFUSED[kind](np.asarray(case.value, dtype=np.float64))
    with pytest.raises(g.InvalidParameterError):
        case.call(bad)


# ------------------------------------------------------------------------------------------
# Numbers and counts
# ------------------------------------------------------------------------------------------
NUMBERS = [
    ("simulate t_span", lambda x: g.simulate(P, Q, QD, (0, x)), 0.5),
    ("simulate rtol", lambda x: g.simulate(P, Q, QD, (0, 0.05), rtol=x), 0.5),
    ("mass_matrix t", lambda x: g.mass_matrix(P, Q, t=x, base=HAND), 0.5),
    ("GimbalParams mc", lambda x: g.GimbalParams(mc=x), 0.5),
    ("box_inertia", lambda x: g.box_inertia(x, 0.1, 0.1, 0.1), 0.5),
    ("FixedBase theta", lambda x: g.FixedBase(theta=x), 0.5),
    ("sine", lambda x: profiles.sine(x, 1.0), 0.5),
    ("as_profile (torques)", lambda x: g.forcing(P, Q, QD, torques=[x, 0.0, 0.0]), 0.5),
    ("Motor torque_limit", lambda x: control.Motor(torque_limit=x), 0.5),
    ("JointPID kp", lambda x: control.JointPID(kp=x), 0.5),
    ("AttitudeController kd", lambda x: control.AttitudeController(kd=x), 0.5),
    ("controller rate", lambda x: control.JointPID(kp=1.0, rate=x), 0.5),
    ("event value", lambda x: events.coordinate("phi", x), 0.5),
    ("pointing_angles rho", lambda x: g.pointing_angles([1.0, 0.0, 0.25], rho=x), 0.5),
    ("camera_angles branch", lambda x: g.camera_angles(ROT, branch=x), 1.0),
    ("normal mean", lambda x: mc.normal(x, 1.0), 0.5),
    ("fixed", lambda x: mc.fixed(x), 0.5),
    ("monte_carlo t_end", lambda x: g.monte_carlo(P, 1, t_end=x, threads=1), 0.01),
    ("monte_carlo vary", lambda x: g.monte_carlo(P, 1, t_end=0.01, vary={"mc": x}, threads=1),
     0.5),
]

NUMBER_FORMS: dict[str, Callable[[float], Any]] = {
    "0-d array": np.array,
    "0-d float32 array": lambda v: np.array(v, dtype=np.float32),
    "float32": np.float32,
    "float16": np.float16,
    "longdouble": np.longdouble,
}

NOT_NUMBERS: dict[str, Callable[[float], Any]] = {
    "a string": str,
    "a bool": lambda v: True,
    "a numpy bool": lambda v: np.True_,
    "complex": lambda v: complex(v, 1.0),
    "numpy complex": lambda v: np.complex128(v),
    "a 1-element array": lambda v: np.array([v]),
    "a 0-d bool array": lambda v: np.array(True),
    "a 0-d string array": lambda v: np.array(str(v)),
    "None": lambda v: None,
    "a list": lambda v: [v],
    "timedelta64": lambda v: np.timedelta64(1, "s"),
    "datetime64": lambda v: np.datetime64("2026-01-01"),
    "a timedelta": lambda v: datetime.timedelta(seconds=1),
    "NaN": lambda v: float("nan"),
}


@pytest.mark.parametrize("form", list(NUMBER_FORMS))
@pytest.mark.parametrize("name, call, value", NUMBERS, ids=[n for n, _, _ in NUMBERS])
def test_every_number_form_is_the_plain_number(name: str, call: Any, value: float,
                                               form: str) -> None:  # fmt: skip
    x = NUMBER_FORMS[form](value)
    _same(call(x), call(float(x)))


def test_pandas_single_value_series_is_not_a_number() -> None:
    pd = pytest.importorskip("pandas")
    with pytest.raises(g.InvalidParameterError, match="Motor: viscous"):
        control.Motor(viscous=pd.Series([0.5]))


@pytest.mark.parametrize("form", list(NOT_NUMBERS))
@pytest.mark.parametrize("name, call, value", NUMBERS, ids=[n for n, _, _ in NUMBERS])
def test_every_non_number_is_a_typed_error(name: str, call: Any, value: float, form: str) -> None:
    if name == "controller rate" and form == "None":
        pytest.skip("rate=None is a continuous controller")
    with pytest.raises(g.InvalidParameterError):
        call(NOT_NUMBERS[form](value))


COUNTS = [
    ("max_steps", lambda x: g.simulate(P, Q, QD, (0, 0.05), max_steps=x), 200),
    ("monte_carlo n", lambda x: g.monte_carlo(P, x, t_end=0.01, threads=1), 2),
    ("monte_carlo seed", lambda x: g.monte_carlo(P, 1, seed=x, t_end=0.01, threads=1), 7),
    ("monte_carlo start", lambda x: g.monte_carlo(P, 1, start=x, t_end=0.01, threads=1), 3),
    ("monte_carlo chunk_size", lambda x: g.monte_carlo(P, 2, chunk_size=x, t_end=0.01,
                                                       threads=1), 1),
    ("SensorNoise seed", lambda x: control.SensorNoise(seed=x), 5),
    ("Component terms", lambda x: mc.Component("c", ("pitch",), mc.fixed(0.01), terms=x), 3),
    ("event terminal", lambda x: events.coordinate("phi", 0.0, terminal=x), 2),
    ("joint_stop", lambda x: events.joint_stop(x), 1),
    ("event coordinate index", lambda x: events.rate(x, 0.0), 1),
]

COUNT_FORMS: dict[str, Callable[[int], Any]] = {
    "numpy int64": np.int64,
    "numpy uint8": np.uint8,
    "numpy int32": np.int32,
    "0-d array": np.array,
    "integral float": float,
    "integral numpy float": np.float64,
}

NOT_COUNTS: dict[str, Callable[[int], Any]] = {
    "a bool": lambda v: True,
    "a numpy bool": lambda v: np.True_,
    "a fraction": lambda v: v + 0.5,
    "a string": str,
    "None": lambda v: None,
    "a huge int": lambda v: 2**200,
    "a negative int": lambda v: -v,
    "a 1-element array": lambda v: np.array([v]),
    "complex": lambda v: complex(v, 0),
    "inf": lambda v: float("inf"),
    "NaN": lambda v: float("nan"),
}


@pytest.mark.parametrize("form", list(COUNT_FORMS))
@pytest.mark.parametrize("name, call, value", COUNTS, ids=[n for n, _, _ in COUNTS])
def test_every_integer_form_is_the_plain_int(name: str, call: Any, value: int, form: str) -> None:
    _same(call(COUNT_FORMS[form](value)), call(value))


@pytest.mark.parametrize("form", list(NOT_COUNTS))
@pytest.mark.parametrize("name, call, value", COUNTS, ids=[n for n, _, _ in COUNTS])
def test_every_non_integer_is_a_typed_error(name: str, call: Any, value: int, form: str) -> None:
    if (name == "event terminal" and form in ("a bool", "a numpy bool", "None")) or (
        name == "monte_carlo chunk_size" and form == "None"
    ):
        pytest.skip("a documented value of the argument (scipy's terminal; the default)")
    with pytest.raises(g.InvalidParameterError):
        call(NOT_COUNTS[form](value))


def test_the_issue_examples() -> None:
    """The issue's reproducers, by name."""
    a = np.array([[0.0, 0.0], [0.3, 0.0], [0.0, 0.0]])
    _same(g.simulate(P, a[:, 0], a[:, 1], (0, 0.05)), g.simulate(P, Q, QD, (0, 0.05)))
    _same(g.mass_matrix(P, a[::-1, 0][::-1]), g.mass_matrix(P, Q))
    with pytest.raises(g.InvalidParameterError, match="q0.*strings"):
        g.simulate(P, ["0", "0.2", "0"], QD, (0, 0.05))
    with pytest.raises(g.InvalidParameterError, match="q0.*complex"):
        g.simulate(P, np.array([0, 0.2, 0]) + 0j, QD, (0, 0.05))
    with pytest.raises(g.InvalidParameterError, match="torques"):
        g.simulate(P, Q, QD, (0, 0.05), torques=np.array(0.01))
    with pytest.raises(g.InvalidParameterError, match="choice"):
        mc.choice(np.array(0.8))
    _same(g.monte_carlo(P, np.int64(2), t_end=0.01, threads=1),
          g.monte_carlo(P, 2, t_end=0.01, threads=1))  # fmt: skip
    with pytest.raises(g.InvalidParameterError, match="n = "):
        g.monte_carlo(P, 2**70, t_end=0.01)
    pid = control.JointPID(kp=1.0, reference=np.array([0, 0.5, 0]))
    assert pid.reference == control.JointPID(kp=1.0, reference=[0.0, 0.5, 0.0]).reference


@pytest.mark.parametrize("kind", ["strings in a list", "complex array", "bool array", "ragged",
                                  "datetime64", "None in a list"])  # fmt: skip
def test_the_figures_times_and_view_take_the_one_rule(kind: str) -> None:
    """plot.stills' times, animate's t_range and the view: float() took strings and complex
    numbers (a ComplexWarning, untyped under warnings-as-errors)."""
    from gimbal_rs import plot

    run = g.simulate(P, Q, QD, (0, 0.05))
    bad = REFUSED[kind](np.array([0.0, 0.02]))
    with pytest.raises(g.InvalidParameterError, match="times"):
        plot.stills(run, bad)
    with pytest.raises(g.InvalidParameterError, match="times"):
        plot.animate(run, "never-written.gif", t_range=bad)
    with pytest.raises(g.InvalidParameterError, match="view"):
        plot.stills(run, [0.01], view=REFUSED[kind](np.array([30.0, -60.0])))


def test_a_numpy_bool_is_a_bool_where_one_is_meant() -> None:
    assert control.JointPID(kp=1.0, delay=np.True_).delay is True
    with pytest.raises(g.InvalidParameterError, match="delay"):
        control.JointPID(kp=1.0, delay=1)
