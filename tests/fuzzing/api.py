"""Hostile calls into the whole public API, and the contract every call must keep (issue 12).

A call is drawn by the hypothesis strategy :data:`calls` as Python source text (for example
``g.simulate(P, [0.0, 0.3, 0.0], [1e155, 0.0, 0.0], (0.0, 0.0))``), so that every case prints as
its own reproducer. :func:`run` evaluates it and sorts the outcome into one of :data:`OUTCOMES`:

- ``ok``: it returned, and what it returned is finite (a successful run, status 0 or a
  terminal event's 1, holds no NaN or inf);
- ``failed_run``: a run with ``status = -1`` and a message (or Monte Carlo rows with a failure
  status and a message);
- ``typed``: it raised a ``GimbalError`` subclass (``InvalidParameterError``, ...);
- ``memory``: it raised ``MemoryError`` (a result too large for this process);
- ``untyped``: it raised anything else (a broken contract);
- ``nonfinite``: it returned NaN or inf as a success (a broken contract);
- ``accepted_bad``: a call holding an array or number of a kind that must be refused
  (:data:`BAD_LAYOUTS`, :data:`BAD_NUMBERS`) returned: broken unless that argument is one the
  call does not read (a campaign lists them for review; the pytest suite does not fail on them).

Hangs and crashes are caught by the watchdog of ``campaign.py`` (a subprocess per batch of
cases) and, in the pytest suite, by the per-call alarm of ``test_fuzz.py``.

Budgets are kept small (short spans, few samples, capped step counts) so that one call takes
milliseconds; hostile values sit in every argument position, including the budget ones.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tempfile
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import strategies as st

import gimbal_rs as g
from gimbal_rs import montecarlo as mc
from gimbal_rs import scenario
from gimbal_rs._validate import short

OUTCOMES = ("ok", "failed_run", "typed", "memory", "untyped", "nonfinite", "accepted_bad")
BROKEN = ("untyped", "nonfinite")

# -- literals -----------------------------------------------------------------------------------


def lit(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(float(x))


EDGE_FLOATS = [0.0, -0.0, 1.0, -1.0, 0.3, 1e-300, 5e-324, 1e-9, 1e155, -1e155, 1e300, -1e300,
               1.7976931348623157e308, 2.0**53, 1e12, 40.0]  # fmt: skip
JUNK = ['"a"', "None", "True", "[]", "{}", "object()", "[1.0, 2.0]", "(1, 2, 3, 4)", "2**64",
        "-1", "10**400", "(lambda t: t)", "np.zeros((2, 3, 1))"]  # fmt: skip

any_float = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(lit),
    st.sampled_from(EDGE_FLOATS).map(lit),
    st.floats(-3.0, 3.0).map(lit),
)
tame_float = st.floats(-3.0, 3.0).map(lit)
#: Finite but extreme: where overflow lives.
wide_float = st.one_of(st.floats(-1e6, 1e6).map(lit),
                       st.sampled_from([x for x in EDGE_FLOATS if math.isfinite(x)]).map(lit))
small_pos = st.floats(1e-3, 2.0).map(lit)
junk = st.sampled_from(JUNK)
number = st.one_of(any_float, any_float, st.integers(-(2**70), 2**70).map(str), junk)
#: Mostly valid, often extreme, sometimes hostile: most calls get past the argument checks
#: into the core, and one bad argument at a time is the common case.
#: Numbers as a NumPy user has them (``N(kind, x)``, :func:`number_as`): 0-d arrays and numpy
#: scalars; then the forms that must be refused.
GOOD_NUMBERS = ("zero_d", "float32", "float16", "longdouble", "int64", "zero_d_int")
BAD_NUMBERS = ("complex", "bool", "zero_d_bool", "one_element", "string", "datetime64",
               "timedelta64")  # fmt: skip
numpy_number = st.builds("N({!r}, {})".format, st.one_of(
    st.sampled_from(GOOD_NUMBERS), st.sampled_from(GOOD_NUMBERS), st.sampled_from(BAD_NUMBERS)),
    st.one_of(tame_float, wide_float))  # fmt: skip
maybe_number = st.one_of(tame_float, tame_float, tame_float, tame_float, tame_float, wide_float,
                         wide_float, number, numpy_number)  # fmt: skip


# -- array layouts and dtypes (issue 22) ---------------------------------------------------------

#: What a NumPy user passes for an array, made by :func:`layout` from a list literal (``L(kind,
#: [...])`` in a call's source): accepted kinds first, then the kinds that must be refused.
GOOD_LAYOUTS = ("column", "negative", "every_other", "fortran", "readonly", "float32", "float16",
                "int64", "uint8", "zero_d", "pandas", "numpy_scalars", "float32_scalars",
                "tuple", "nested")  # fmt: skip
BAD_LAYOUTS = ("strings", "one_string", "complex", "one_complex", "bools", "one_bool", "ragged",
               "objects", "datetime64", "timedelta64", "none_in_list")  # fmt: skip


def _plain(v: Any) -> bool:
    """True for a real number (not a bool), or a list, tuple or array of them."""
    if isinstance(v, (list, tuple)):
        return all(map(_plain, v))
    if isinstance(v, np.ndarray):
        return v.dtype.kind in "iuf"
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def layout(kind: str, v: Any) -> Any:
    """``v`` (a list literal, maybe junk) in the layout or dtype ``kind``; junk that is not an
    array of numbers comes back as it was."""
    import warnings

    if not _plain(v):  # junk, or a refused kind of number inside: as it was (not converted)
        return v
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            a = np.array(v, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            return v
        flat = a.reshape(-1)
        finite = bool(np.all(np.isfinite(a))) and bool(np.all(np.abs(a) < 2.0**62))
        if kind == "column":
            return np.stack([a, np.zeros_like(a)], axis=-1)[..., 0]
        if kind == "negative":
            return np.flip(np.flip(a).copy())
        if kind == "every_other":
            return np.repeat(a, 2, axis=-1)[..., ::2] if a.ndim else a
        if kind == "fortran":
            return np.asfortranarray(a)
        if kind == "readonly":
            a.setflags(write=False)
            return a
        if kind in ("float32", "float16"):
            return a.astype(kind)
        if kind in ("int64", "uint8"):
            return np.round(np.abs(a) if kind == "uint8" else a).astype(kind) if finite else a
        if kind == "zero_d":
            return a.reshape(()) if a.size == 1 else a[..., ::-1][..., ::-1]
        if kind == "pandas":
            try:
                import pandas as pd
            except ImportError:
                return a
            return pd.Series(a) if a.ndim == 1 else pd.DataFrame(a) if a.ndim == 2 else a
        if kind in ("numpy_scalars", "float32_scalars"):
            b = a.astype(np.float32) if kind == "float32_scalars" else a
            return list(b) if b.ndim == 1 else [list(r) for r in b] if b.ndim == 2 else b
        if kind == "tuple":
            return tuple(a.tolist()) if a.ndim == 1 else a
        if kind == "nested":
            return a.tolist()
        if kind == "strings":
            return [str(x) for x in flat.tolist()]
        if kind == "one_string":
            return [str(flat[0]), *flat[1:].tolist()] if flat.size else ["0"]
        if kind == "complex":
            return a + 1j
        if kind == "one_complex":
            return [complex(flat[0], 1.0), *flat[1:].tolist()] if flat.size else [1j]
        if kind == "bools":
            return a != 0
        if kind == "one_bool":
            return [True, *flat[1:].tolist()]
        if kind == "ragged":
            return [flat[:1].tolist(), flat.tolist()]
        if kind == "objects":
            return np.array([object()] * max(flat.size, 1), dtype=object)
        if kind in ("datetime64", "timedelta64"):
            return np.zeros(a.shape, dtype=f"{kind}[s]")
        if kind == "none_in_list":
            return [None, *flat[1:].tolist()]
    raise ValueError(f"no layout {kind!r}")


def number_as(kind: str, x: Any) -> Any:
    """The number ``x`` in the form ``kind`` (junk comes back as it was)."""
    import warnings

    if not isinstance(x, (int, float)) or isinstance(x, bool):
        return x
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            f = float(x)
        except OverflowError:
            return x
        whole = math.isfinite(f) and abs(f) < 2.0**62
        forms = {
            "zero_d": lambda: np.array(f), "float32": lambda: np.float32(f),
            "float16": lambda: np.float16(f), "longdouble": lambda: np.longdouble(f),
            "int64": lambda: np.int64(round(f)) if whole else f,
            "zero_d_int": lambda: np.array(round(f)) if whole else f,
            "complex": lambda: np.complex128(f), "bool": lambda: np.bool_(f != 0),
            "zero_d_bool": lambda: np.array(f != 0), "one_element": lambda: np.array([f]),
            "string": lambda: np.str_(repr(f)), "datetime64": lambda: np.datetime64(0, "s"),
            "timedelta64": lambda: np.timedelta64(1, "s"),
        }  # fmt: skip
        return forms[kind]()


_layouts = st.one_of(st.sampled_from(GOOD_LAYOUTS), st.sampled_from(GOOD_LAYOUTS),
                     st.sampled_from(BAD_LAYOUTS))  # fmt: skip
#: No layout (the plain literal) about half the time.
_maybe_layout = st.one_of(st.just(None), st.just(None), _layouts)


def _lay(kind_literal: tuple[str | None, str]) -> str:
    kind, literal = kind_literal
    return literal if kind is None else f"L({kind!r}, {literal})"


def laid_out(literal: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    """The literal, or the literal in a layout or dtype of :func:`layout` (about half)."""
    # (tuples, not one_of: the strategy's repr, which hypothesis builds, names literal once)
    return st.tuples(_maybe_layout, literal).map(_lay)


def vec(n: int, elem: st.SearchStrategy[str] = maybe_number) -> st.SearchStrategy[str]:
    """A list literal of about n numbers (sometimes of another length, sometimes junk), often
    in another array layout or dtype."""
    right = st.lists(elem, min_size=n, max_size=n).map(lambda v: "[" + ", ".join(v) + "]")
    wrong = st.lists(elem, min_size=0, max_size=n + 2).map(lambda v: "[" + ", ".join(v) + "]")
    # (flatmap: one branch drawn, and a short repr)
    return laid_out(st.integers(0, 7).flatmap(
        lambda i: wrong if i == 6 else junk if i == 7 else right))  # fmt: skip


def nested(n: int, k: int, elem: st.SearchStrategy[str] = maybe_number) -> st.SearchStrategy[str]:
    """An (n, k) nested list literal, often in another layout or dtype."""
    row = st.lists(elem, min_size=k, max_size=k).map(lambda v: "[" + ", ".join(v) + "]")
    return laid_out(st.lists(row, min_size=n, max_size=n).map(lambda v: "[" + ", ".join(v) + "]"))


# -- profiles -----------------------------------------------------------------------------------

leaf_profile = st.one_of(
    st.builds("profiles.constant({})".format, maybe_number),
    st.builds("profiles.sine({}, {}, {}, {})".format, maybe_number, maybe_number, maybe_number,
              maybe_number),  # fmt: skip
    st.builds("profiles.sum_of_sines({}, {})".format, vec(2), vec(2)),
    st.builds("profiles.smooth_step({}, {}, {}, {})".format, maybe_number, maybe_number,
              maybe_number, maybe_number),  # fmt: skip
    st.builds("profiles.step({}, {})".format, maybe_number, maybe_number),
    st.builds("profiles.pulse({}, {}, {})".format, maybe_number, maybe_number, maybe_number),
    st.builds("profiles.polynomial({})".format,
              st.lists(maybe_number, max_size=4).map(", ".join)),  # fmt: skip
    st.builds("profiles.spline({}, {})".format, vec(3), vec(3)),
    st.builds("profiles.from_function({}, {})".format,
              st.sampled_from(["np.sin", "lambda t: t * t", "lambda t: 'x'", "lambda t: [object()]",
                               "lambda t: t[:1]", "lambda t: np.full_like(t, np.inf)", "5"]),
              vec(3, tame_float)),  # fmt: skip
)
profile = st.recursive(
    leaf_profile,
    lambda inner: st.one_of(
        st.builds("({} + {})".format, inner, inner),
        st.builds("({} * {})".format, maybe_number, inner),
        st.builds("(-{})".format, inner),
        st.builds("({} - {})".format, inner, maybe_number),
    ),
    max_leaves=4,
)
profile_or_number = st.one_of(profile, maybe_number)

# -- parameters and bases -----------------------------------------------------------------------

PARAM_SCALARS = ["m1", "m2", "m3", "mc", "L1a", "L1b", "L2a", "L2b", "Lcam", "Hcam", "g", "h0"]
param_value = st.one_of(small_pos, small_pos, small_pos, small_pos, wide_float, number)
tensor = st.one_of(
    st.sampled_from(["np.zeros((3, 3))", "np.eye(3) * 1e-3", "np.full((3, 3), 1e308)",
                     "np.diag([1.0, 1.0, 3.0])", "np.eye(3) * 1e300", "np.eye(2)",
                     "g.box_inertia(0.8, 0.12, 0.07, 0.08)", "[[1, 2], [3, 4]]"]),
    st.builds("g.box_inertia({}, {}, {}, {})".format, param_value, param_value, param_value,
              param_value),  # fmt: skip
    st.builds("g.cylinder_inertia({}, {}, {}, {})".format, param_value, param_value, param_value,
              st.sampled_from(['"x"', '"y"', '"z"', '"w"', "0"])),  # fmt: skip
)


@st.composite
def params(draw: st.DrawFn) -> str:
    kind = draw(st.sampled_from(["P", "B", "g.GimbalParams", "g.GimbalParams.balanced"]))
    if kind in ("P", "B"):
        return kind
    kw = []
    for name in draw(st.lists(st.sampled_from(PARAM_SCALARS), max_size=3, unique=True)):
        kw.append(f"{name}={draw(param_value)}")
    extra = draw(st.sampled_from(["", "camera_offset", "Ic", "I2", "damping"]))
    if extra == "camera_offset":
        kw.append(f"camera_offset={draw(vec(3, st.one_of(tame_float, any_float)))}")
    elif extra in ("Ic", "I2"):
        kw.append(f"{extra}={draw(tensor)}")
    elif extra == "damping":
        kw.append(f"damping={draw(vec(3))}")
    return f"{kind}({', '.join(kw)})"


base = st.one_of(
    st.just("None"),
    st.builds("g.FixedBase({})".format, maybe_number),
    st.builds("g.ForceDrivenBase(force={}, theta={})".format, profile_or_number,
              profile_or_number),  # fmt: skip
    st.builds("g.PrescribedBase(px={}, pitch={}, yaw={})".format, profile_or_number,
              profile_or_number, profile_or_number),  # fmt: skip
    st.sampled_from(['"fixed"', "5", "g.FixedBase"]),
)


#: A count as a NumPy user has it (accepted), or as it must be refused.
COUNT_FORMS = ["np.int64({})", "np.uint32({})", "np.array({})", "{}.0", "np.float64({})",
               "True", "np.True_", "{}.5", "2**70", "np.array([{}])", "-{}", "{}j"]  # fmt: skip


def _state(k: int) -> st.SearchStrategy[str]:
    return vec(k, st.one_of(tame_float, tame_float, any_float))


# -- calls --------------------------------------------------------------------------------------


def _opt(name: str, values: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    return st.one_of(st.just(""), values.map(lambda v: f", {name}={v}"))


@st.composite
def simulate_call(draw: st.DrawFn) -> str:
    b = draw(base)
    k = 4 if "ForceDriven" in b else 3
    span = draw(st.one_of(
        st.builds("(0.0, {})".format, st.floats(0.0, 0.05).map(lit)),
        st.builds("({}, {})".format, maybe_number, maybe_number),
        junk,
    ))  # fmt: skip
    opts = "".join([
        draw(_opt("t_eval", st.one_of(st.just("np.linspace(0, 0.01, 5)"), vec(3), junk))),
        draw(_opt("rtol", maybe_number)),
        draw(_opt("atol", st.one_of(maybe_number, vec(2 * k), vec(6), vec(8)))),
        draw(_opt("first_step", maybe_number)),
        draw(_opt("max_step", maybe_number)),
        draw(_opt("torques", st.one_of(st.lists(profile_or_number, min_size=3, max_size=3).map(
            lambda v: "[" + ", ".join(v) + "]"), maybe_number, junk, vec(3)))),
    ])  # fmt: skip
    steps = draw(st.one_of(st.just("2000"), st.sampled_from(["0", "2**64", "-1", '"a"', "1.5"]),
                           st.sampled_from(COUNT_FORMS).map(lambda f: f.format(2000))))
    return (f"g.simulate({draw(params())}, {draw(_state(k))}, {draw(_state(k))}, {span}, "
            f"base={b}, max_steps={steps}{opts})")  # fmt: skip


#: Motors for a model, hostile ones among them.
_MODEL_MOTORS = st.sampled_from([
    "control.Motor(armature=1e-5)", "control.Motor(torque_limit=0.05, viscous=1e-3)",
    "[None, control.Motor(coulomb=2e-3), None]", "control.Motor(torque_limit=inf)",
    "'strong'", "[control.Motor()] * 2", "control.Motor(armature=1e300)",
    "control.Motor(armature=1e-5, stiffness=20.0, stiffness_damping=1e-3, encoder='rotor')",
    "[None, control.Motor(armature=1e-5, stiffness=1e-300), None]",
])  # fmt: skip


@st.composite
def model_call(draw: st.DrawFn) -> str:
    """``gimbal_rs.Model`` built once (hostile parameters, bases, torques and motors refused
    where it is made), then one of its methods with hostile states, spans and options: the
    plain functions' contract."""
    b = draw(base)
    k = 4 if "ForceDriven" in b else 3
    made = "".join([
        draw(_opt("torques", st.one_of(st.lists(profile_or_number, min_size=3, max_size=3).map(
            lambda v: "[" + ", ".join(v) + "]"), maybe_number, junk))),
        draw(_opt("motors", _MODEL_MOTORS)),
    ])  # fmt: skip
    model = f"g.Model({draw(params())}, base={b}{made})"
    method = draw(st.sampled_from(["simulate", "mass_and_forcing", "mass_matrix", "forcing"]))
    if method == "simulate":
        span = draw(st.one_of(
            st.builds("(0.0, {})".format, st.floats(0.0, 0.05).map(lit)),
            st.builds("({}, {})".format, maybe_number, maybe_number),
            junk,
        ))  # fmt: skip
        opts = "".join([
            draw(_opt("t_eval", st.one_of(st.just("np.linspace(0, 0.01, 5)"), vec(3), junk))),
            draw(_opt("rtol", maybe_number)),
            draw(_opt("atol", st.one_of(maybe_number, vec(2 * k)))),
            draw(_opt("dense_output", st.sampled_from(["True", "False", "1", "'yes'"]))),
            draw(_opt("method", st.sampled_from(["'RK45'", "'DOP853'", "'RK23'", "None"]))),
        ])  # fmt: skip
        return (f"{model}.simulate({draw(_state(k))}, {draw(_state(k))}, {span}, "
                f"max_steps=2000{opts})")  # fmt: skip
    qd = "" if method == "mass_matrix" else f", {draw(_state(k))}"
    return f"{model}.{method}({draw(_state(k))}{qd}, t={draw(maybe_number)})"


@st.composite
def matrix_call(draw: st.DrawFn) -> str:
    b = draw(base)
    k = 4 if "ForceDriven" in b else 3
    fn = draw(st.sampled_from(["mass_matrix", "forcing"]))
    qd = f", {draw(_state(k))}" if fn == "forcing" else ""
    return f"g.{fn}({draw(params())}, {draw(_state(k))}{qd}, t={draw(maybe_number)}, base={b})"


@st.composite
def profile_call(draw: st.DrawFn) -> str:
    t = draw(st.one_of(maybe_number, vec(3), st.just("np.linspace(-1, 1, 7)")))
    how = draw(st.sampled_from(["({p})({t})", "({p}).derivatives({t})", "({p}).spec()"]))
    return how.format(p=draw(profile), t=t)


inertia_call = st.one_of(
    st.builds("g.box_inertia({}, {}, {}, {})".format, param_value, param_value, param_value,
              param_value),  # fmt: skip
    st.builds("g.cylinder_inertia({}, {}, {}, axis={})".format, param_value, param_value,
              param_value, st.sampled_from(['"x"', '"z"', '"q"', "1", "None"])),  # fmt: skip
)


@st.composite
def params_call(draw: st.DrawFn) -> str:
    p = draw(params())
    how = draw(st.sampled_from(["{p}", "{p}.replace({k}={v})", "{p}.to_array()",
                                "g.GimbalParams.balanced({k}={v})"]))  # fmt: skip
    return how.format(p=p, k=draw(st.sampled_from([*PARAM_SCALARS, "bogus"])), v=draw(param_value))


@st.composite
def equilibrium_call(draw: st.DrawFn) -> str:
    return (f"g.equilibrium({draw(params())}, {draw(base)}, guess={draw(vec(3))}, "
            f"t={draw(maybe_number)})")  # fmt: skip


distribution = st.one_of(
    st.builds("mc.normal({}, {})".format, maybe_number, maybe_number),
    st.builds("mc.uniform({}, {})".format, maybe_number, maybe_number),
    st.builds("mc.truncnormal({}, {}, {}, {})".format, maybe_number, maybe_number, maybe_number,
              maybe_number),  # fmt: skip
    st.builds("mc.truncnormal(0, 1, {}, {})".format, any_float, any_float),
    st.builds("mc.lognormal({}, {})".format, maybe_number, maybe_number),
    st.builds("mc.triangular({}, {}, {})".format, maybe_number, maybe_number, maybe_number),
    st.builds("mc.choice({})".format, vec(2)),
    maybe_number,
)
VARY_KEYS = ['"mc"', '"h0"', '"L1a"', '"camera_offset[2]"', '"Ic[0]"', '"bogus"', "5", "None"]


@st.composite
def monte_carlo_call(draw: st.DrawFn) -> str:
    vary = draw(st.one_of(
        st.just(""),
        st.builds(", vary={{{}: {}}}".format, st.sampled_from(VARY_KEYS), distribution),
        st.builds(", vary={}".format, junk),
    ))  # fmt: skip
    n = draw(st.one_of(st.integers(0, 16).map(str), st.sampled_from(["-1", '"a"', "1.5"]),
                       st.sampled_from(COUNT_FORMS).map(lambda f: f.format(2))))
    t_end = draw(st.one_of(st.floats(1e-3, 0.02).map(lit), maybe_number))
    opts = "".join([
        vary,
        draw(_opt("threads", st.one_of(st.integers(1, 2).map(str),
                                       st.sampled_from(["-1", "0", "100000", "2**64", '"a"'])))),
        draw(_opt("seed", st.one_of(st.integers(0, 9).map(str), st.sampled_from(["-1", "2**64"]),
                                    st.sampled_from(COUNT_FORMS).map(lambda f: f.format(7))))),
        draw(_opt("engine", st.sampled_from(['"lanes"', '"scalar"', '"gpu"']))),
        draw(_opt("chunk_size", st.one_of(
            st.sampled_from(["1", "3", "0", "-2"]),
            st.sampled_from(COUNT_FORMS).map(lambda f: f.format(2))))),
        draw(_opt("initial", st.one_of(
            st.builds("mc.Initial(mode={}, q=({}, 0.0, 0.0))".format,
                      st.sampled_from(['"equilibrium"', '"given"', '"x"']), distribution),
            st.builds("mc.Initial(mode={}, q={}, guess={})".format,
                      st.sampled_from(['"equilibrium"', '"given"']), vec(3, tame_float),
                      vec(3, tame_float))))),
        draw(_opt("damping", st.one_of(vec(3, small_pos), st.sampled_from(['"unpowered"']),
                                       numpy_number))),
        draw(_opt("rtol", maybe_number)),
        # Always a step budget: a huge t_end must not make one call run for seconds.
        ", max_steps=" + draw(st.sampled_from(["3000", "3000", "3000", "0", "2**64"])),
    ])  # fmt: skip
    return f"g.monte_carlo({draw(params())}, {n}, t_end={t_end}{opts})"


@st.composite
def run_batch_call(draw: st.DrawFn) -> str:
    b = draw(base)
    k = 4 if "ForceDriven" in b else 3
    rows = draw(st.integers(0, 4))
    q = draw(st.one_of(
        st.builds("np.full(({}, {}), {})".format, st.just(rows), st.just(k), tame_float),
        st.builds("[{}]".format, _state(k)),
        nested(max(rows, 1), k, tame_float),
        st.sampled_from(["np.zeros((2, 3, 1))", "np.zeros((2, 5))", "5", '"a"']),
    ))  # fmt: skip
    opts = "".join([
        draw(_opt("atol", st.one_of(maybe_number, vec(6), vec(8)))),
        draw(_opt("threads", st.sampled_from(["1", "-1", "100000"]))),
    ])
    t_end = draw(st.floats(1e-3, 0.02).map(lit))
    return f"g.run_batch({draw(params())}, {q}, base={b}, t_end={t_end}{opts})"


# -- valid calls with extreme values: the paths past the argument checks ----------------------

extreme = st.one_of(tame_float, wide_float, wide_float, st.sampled_from(["1e100", "-1e100", "1e150",
                                                                         "1e200", "1e-200"]))
valid_profile = st.one_of(
    st.builds("profiles.sine({}, {})".format, extreme, st.floats(0.0, 1e3).map(lit)),
    st.builds("profiles.polynomial(0.0, {}, {})".format, extreme, extreme),
    st.builds("profiles.smooth_step(0.0, {}, 0.0, {})".format, st.floats(1e-6, 1.0).map(lit),
              extreme),  # fmt: skip
    st.builds("profiles.spline([0.0, 0.005, 0.01], [0.0, {}, {}])".format, extreme, extreme),
    st.builds("profiles.constant({})".format, extreme),
)
valid_params = st.one_of(
    st.sampled_from(["P", "B", "g.GimbalParams.balanced(damping=(1.0, 1.0, 1.0))"]),
    st.builds("g.GimbalParams({}={})".format, st.sampled_from(PARAM_SCALARS),
              st.one_of(small_pos, st.sampled_from(["1e-300", "1e-9", "1e6", "1e3", "5e-324"]))),
    st.builds("g.GimbalParams.balanced(camera_offset=[{}, 0.0, {}])".format,
              st.sampled_from(["0.0", "1e-300", "0.015", "-0.02", "999.0", "1e-9"]), tame_float),
)  # fmt: skip
valid_base = st.one_of(
    st.just("None"),
    st.builds("g.FixedBase({})".format, extreme),
    st.builds("g.PrescribedBase(px={}, roll={}, yaw={})".format, valid_profile, valid_profile,
              valid_profile),  # fmt: skip
    st.builds("g.ForceDrivenBase(force={})".format, valid_profile),
)


@st.composite
def simulate_extreme(draw: st.DrawFn) -> str:
    b = draw(valid_base)
    k = 4 if "ForceDriven" in b else 3
    state = st.lists(extreme, min_size=k, max_size=k).map(lambda v: "[" + ", ".join(v) + "]")
    torques = draw(st.one_of(st.just("None"), st.lists(st.one_of(extreme, valid_profile),
                                                       min_size=3, max_size=3).map(
        lambda v: "[" + ", ".join(v) + "]")))  # fmt: skip
    return (f"g.simulate({draw(valid_params)}, {draw(state)}, {draw(state)}, (0.0, "
            f"{draw(st.floats(0.0, 0.02).map(lit))}), base={b}, torques={torques}, "
            f"max_steps=3000)")  # fmt: skip


@st.composite
def matrix_extreme(draw: st.DrawFn) -> str:
    b = draw(valid_base)
    k = 4 if "ForceDriven" in b else 3
    state = st.lists(extreme, min_size=k, max_size=k).map(lambda v: "[" + ", ".join(v) + "]")
    return (f"g.forcing({draw(valid_params)}, {draw(state)}, {draw(state)}, t={draw(extreme)}, "
            f"base={b})")  # fmt: skip


valid_distribution = st.one_of(
    st.builds("mc.normal({}, {})".format, extreme, st.floats(0.0, 1e3).map(lit)),
    st.builds("mc.truncnormal({}, {}, {}, {})".format, extreme, st.sampled_from(
        ["1.0", "1e-300", "1e-9", "1e6"]), extreme, st.sampled_from(["inf", "1e12", "1e300"])),
    st.builds("mc.uniform({}, {})".format, st.just("0.0"), extreme),
    st.builds("mc.choice([{}, {}])".format, extreme, extreme),
)  # fmt: skip


@st.composite
def monte_carlo_extreme(draw: st.DrawFn) -> str:
    key = draw(st.sampled_from(['"mc"', '"h0"', '"L1a"', '"camera_offset[2]"', '"damping[1]"']))
    comp = draw(st.one_of(st.just(""), st.builds(
        ", disturbance=mc.DisturbanceModel(components=(mc.Component('c', ('{}',), {}),))".format,
        st.sampled_from(["px", "pitch", "yaw"]), valid_distribution)))  # fmt: skip
    ini = draw(st.one_of(st.just(""), st.builds(", initial=mc.Initial(qd=({}, 0.0, 0.0))".format,
                                                 valid_distribution)))  # fmt: skip
    return (f"g.monte_carlo({draw(valid_params)}, {draw(st.integers(1, 9))}, t_end=0.01, "
            f"max_steps=3000, vary={{{key}: {draw(valid_distribution)}}}{comp}{ini})")  # fmt: skip


# -- motors and controllers (issue 13) -----------------------------------------------------------

#: Mostly a valid gain or limit, sometimes extreme or hostile (one bad field at a time is common).
gain = st.one_of(small_pos, small_pos, small_pos, small_pos, small_pos, st.just("0.0"),
                 wide_float, number)  # fmt: skip
maybe_none = st.one_of(st.just("None"), gain)
motor = st.one_of(
    st.builds(("control.Motor(torque_limit={}, armature={}, viscous={}, coulomb={}, "
               "coulomb_width={}, kt={}, resistance={})").format, gain, gain, gain, gain, gain,
              maybe_none, maybe_none),
    st.builds("control.Motor(torque_limit={})".format, gain),
    st.just("control.Motor()"),
    # Compliant joints (issue 25): a spring and damper between rotor and link.
    st.builds("control.Motor(armature={}, stiffness={}, stiffness_damping={}, encoder={})".format,
              gain, maybe_none, gain, st.sampled_from(["'link'", "'rotor'", "'hall'", "None"])),
)
motors = st.one_of(
    st.just("None"), motor,
    st.lists(st.one_of(motor, st.just("None")), min_size=3, max_size=3).map(
        lambda v: "[" + ", ".join(v) + "]"),
    st.lists(motor, min_size=0, max_size=4).map(lambda v: "[" + ", ".join(v) + "]"),
)  # fmt: skip
noise = st.one_of(
    st.just("control.SensorNoise()"), st.just("control.SensorNoise()"),
    st.builds("control.SensorNoise(encoder={}, encoder_rate={}, attitude={}, gyro={}, seed={})"
              .format, gain, gain, gain, gain, st.one_of(st.integers(-5, 2**70).map(str), junk)),
)  # fmt: skip
_common = st.builds(
    ", rate={}, delay={}, noise={}, feedforward={}".format,
    st.one_of(st.sampled_from(["None", "1000.0", "1000.0", "250.0", "2e5", "1e9"]), gain),
    st.sampled_from(["False", "False", "True", "1"]),
    noise,
    st.sampled_from(['"none"', '"none"', '"gravity"', '"computed_torque"', '"magic"']),
)
_custom = st.sampled_from([
    "lambda t, y: [0.0, 0.01, 0.0]", "lambda t, y: -0.5 * y[3:6]", "lambda t, y: [nan, 0, 0]",
    "lambda t, y: [inf, 0, 0]", "lambda t, y: 'abc'", "lambda t, y: [1.0, 2.0]",
    "lambda t, y: None", "lambda t, y: 1 / 0", "lambda t, y: [object(), 0, 0]",
    "lambda t, y: np.zeros((3, 3))", "lambda t, y: [1e308, -1e308, 0.0]", "5",
])  # fmt: skip
controller = st.one_of(
    st.just("None"),
    st.builds("control.JointPID(kp={}, ki={}, kd={}, reference={}{})".format,
              st.one_of(gain, vec(3, gain)), st.one_of(gain, vec(3, gain)),
              st.one_of(gain, vec(3, gain)),
              st.one_of(st.just("(0.0, 1.0, 0.0)"), st.lists(profile_or_number, min_size=3,
                        max_size=3).map(lambda v: "[" + ", ".join(v) + "]"), vec(3), junk),
              _common),
    st.builds(("control.AttitudeController(kp={}, ki={}, kd={}, target={}, orientation={}, "
               "follow_tau={}, direction={}{})").format, gain, gain, gain,
              st.sampled_from(['"hold"', '"follow"', '"point"', '"point"', '"up"']),
              st.one_of(st.sampled_from(["None", "np.eye(3)", "np.zeros((3, 3))",
                                         "np.full((3, 3), nan)", "np.eye(2)",
                                         "[[0, -1, 0], [1, 0, 0], [0, 0, 1]]", "2 * np.eye(3)"]),
                        st.builds("L({!r}, [[0, -1, 0], [1, 0, 0], [0, 0, 1]])".format,
                                  _layouts)),
              gain,
              st.one_of(st.just("[1.0, 0.0, 0.5]"), st.lists(valid_profile, min_size=3,
                        max_size=3).map(lambda v: "[" + ", ".join(v) + "]"), vec(3), junk),
              _common),
    st.builds("control.CustomController(func={}{})".format, _custom, _common),
)  # fmt: skip


#: Often a plain valid setup, so that most calls reach the core's control loop.
some_motors = st.one_of(st.just("control.Motor(torque_limit=1.2)"),
                        st.just("control.Motor(torque_limit=0.3, viscous=1e-3, coulomb=5e-3)"),
                        motors)  # fmt: skip
some_controller = st.one_of(
    st.builds('control.AttitudeController(kp={}, kd={}, target="follow", rate={})'.format,
              gain, gain, st.sampled_from(["1000.0", "None", "333.3"])),
    st.builds("control.JointPID(kp={}, kd=0.05, reference=[0.0, 1.2, 0.0], rate={})".format,
              gain, st.sampled_from(["1000.0", "None"])),
    controller,
)  # fmt: skip


@st.composite
def control_call(draw: st.DrawFn) -> str:
    """simulate with motors and a controller (sampled, continuous, custom), hostile values in
    every field; short spans, so that a 1 kHz (or faster) controller runs a few samples."""
    b = draw(st.one_of(valid_base, st.just("B_HAND"), base))
    k = 4 if "ForceDriven" in b else 3
    span = draw(st.builds("(0.0, {})".format, st.floats(0.0, 0.02).map(lit)))
    opts = "".join([
        draw(_opt("t_eval", st.one_of(st.just("np.linspace(0, 0.005, 4)"), vec(2)))),
        draw(_opt("torques", st.lists(profile_or_number, min_size=3, max_size=3).map(
            lambda v: "[" + ", ".join(v) + "]"))),
        draw(_opt("method", st.sampled_from(['"RK45"', '"DOP853"']))),
        draw(_opt("dense_output", st.sampled_from(["True", "False"]))),
    ])  # fmt: skip
    state = st.lists(extreme, min_size=k, max_size=k).map(lambda v: "[" + ", ".join(v) + "]")
    q0 = draw(st.one_of(st.just(f"[0.0, 1.2, 0.0{', 0.0' if k == 4 else ''}]"), state))
    qd0 = draw(st.one_of(st.just(f"[0.0] * {k}"), state))
    return (f"g.simulate({draw(st.one_of(valid_params, params()))}, {q0}, {qd0}, {span}, "
            f"base={b}, motors={draw(some_motors)}, controller={draw(some_controller)}, "
            f"max_steps=3000{opts})")  # fmt: skip


@st.composite
def control_batch_call(draw: st.DrawFn) -> str:
    """Monte Carlo with motors and controllers: run_batch on the lanes or the scalar engine, and
    monte_carlo with the controller's gains varied."""
    engine = draw(st.sampled_from(['"lanes"', '"scalar"']))
    t_end = draw(st.floats(1e-3, 0.01).map(lit))
    if draw(st.booleans()):
        n = draw(st.integers(1, 5))
        q = f"[[0.0, 1.2, 0.0]] * {n}"
        return (f"g.run_batch({draw(valid_params)}, {q}, base={draw(valid_base)}, "
                f"motors={draw(some_motors)}, "
                f"controller={draw(some_controller)}, t_end={t_end}, engine={engine}, "
                f"max_steps=3000)")  # fmt: skip
    key = draw(st.sampled_from(['"controller.kp"', '"controller.kd"', '"motors.torque_limit"',
                                '"motors.armature"', '"controller.follow_tau"', '"mc"',
                                '"controller.nope"', '"motors[1].viscous"']))  # fmt: skip
    dist = draw(st.one_of(
        st.builds("mc.uniform({}, {})".format, gain, gain),
        st.builds("mc.normal({}, {})".format, gain, gain), valid_distribution, junk,
    ))  # fmt: skip
    return (f"g.monte_carlo({draw(valid_params)}, {draw(st.integers(1, 4))}, t_end={t_end}, "
            f"motors={draw(some_motors)}, controller={draw(some_controller)}, "
            f"vary={{{key}: {dist}}}, "
            f"engine={engine}, max_steps=3000)")  # fmt: skip


# -- the designer's functions (issue 11) ---------------------------------------------------------

_angles = st.one_of(maybe_number, vec(3), st.just("np.linspace(-1, 1, 4)"), junk)
_rot = st.one_of(
    st.sampled_from(["np.eye(3)", "np.zeros((3, 3))", "np.full((3, 3), nan)", "np.eye(2)",
                     "g.camera_orientation(0.3, 0.2, 0.1)", "np.stack([np.eye(3)] * 2)",
                     "2 * np.eye(3)", "[[0, -1, 0], [1, 0, 0], [0, 0, 1]]", '"R"']),
    st.builds("L({!r}, [[0, -1, 0], [1, 0, 0], [0, 0, 1]])".format, _layouts),
    st.builds("L({!r}, g.camera_orientation([0.3, 0.1], 0.2, 0.1).tolist())".format, _layouts),
)  # fmt: skip
_times = st.one_of(st.sampled_from(["[0.0]", "np.linspace(0, 0.1, 4)", "[]", "[nan]", "0.0"]),
                   st.builds("L({!r}, [0.0, 0.03, 0.06, 0.1])".format, _layouts))  # fmt: skip
_dir = st.one_of(vec(3), st.sampled_from(["[0, 0, 0]", "[[1, 0, 0], [0, 0, 1]]",
                                           "[0, 0, 1]", "[nan, 0, 1]"]))  # fmt: skip


@st.composite
def designer_call(draw: st.DrawFn) -> str:
    b = draw(base)
    k = 4 if "ForceDriven" in b else 3
    t = draw(st.one_of(maybe_number, st.just("np.linspace(0, 1, 3)"), junk,
                       st.builds("L({!r}, [0.0, 0.5, 1.0])".format, _layouts)))  # fmt: skip
    fn = draw(st.sampled_from(["camera_orientation", "inverse_dynamics", "camera_angles",
                               "pointing_angles", "pointing_index", "holding", "linearize",
                               "natural_frequencies", "holding_torque_map"]))  # fmt: skip
    p = draw(params())
    if fn == "camera_orientation":
        return f"g.camera_orientation({draw(_angles)}, {draw(_angles)}, {draw(_angles)})"
    if fn == "inverse_dynamics":
        st3 = st.one_of(_state(k), nested(3, k, tame_float))
        return (f"g.inverse_dynamics({p}, {draw(st3)}, {draw(st3)}, {draw(st3)}, t={t}, "
                f"base={b})")  # fmt: skip
    if fn == "camera_angles":
        near = draw(st.one_of(st.just("None"), vec(3)))
        at_lock = draw(st.sampled_from(['"flag"', '"raise"', '"zero"', "1"]))
        return (f"g.camera_angles({draw(_rot)}, {b}, t={t}, branch={draw(maybe_number)}, "
                f"near={near}, at_lock={at_lock}, lock_tol={draw(maybe_number)})")
    if fn == "pointing_angles":
        strategy = draw(st.sampled_from(['"hold-rho"', '"level"', '"track-aligned"', '"x"']))
        return (f"g.pointing_angles({draw(_dir)}, {b}, strategy={strategy}, "
                f"rho={draw(maybe_number)}, azimuth={draw(maybe_number)}, t={t})")  # fmt: skip
    if fn == "pointing_index":
        joints = draw(st.sampled_from(["(True, True, True)", "(True, False, True)", "(1, 2)",
                                       "None"]))  # fmt: skip
        q = draw(st.one_of(_state(3), nested(3, 3, tame_float)))
        return f"g.pointing_index({q}, {b}, t={t}, joints={joints})"
    if fn == "holding":
        strategy = draw(st.sampled_from(['"level"', '"hold-rho"', '"track-aligned"', '"no"']))
        target = draw(st.one_of(_rot, _dir))
        ts = draw(_times)
        return f"g.holding({p}, {b}, {target}, {ts}, strategy={strategy})"
    if fn == "linearize":
        return (f"g.linearize({p}, {draw(_state(k))}, {draw(_state(k))}, base={b}, "
                f"t={draw(maybe_number)}, tau={draw(vec(3))})")  # fmt: skip
    if fn == "natural_frequencies":
        q = draw(st.one_of(st.just("None"), _state(k)))
        return f"g.natural_frequencies({p}, {b}, q={q}, guess={draw(vec(k))})"
    n = draw(st.sampled_from(["2", "3", "0", "1", "60"]))
    el = draw(st.one_of(st.just(f"np.linspace(-0.5, 0.5, {n})"), vec(2, tame_float)))
    return (f"g.holding_torque_map({p}, {el}, np.linspace(-1, 1, 2), "
            f"heading={draw(maybe_number)}, base={b})")  # fmt: skip


# -- events and the dense output (issue 10) -------------------------------------------------------

_event = st.one_of(
    st.builds("g.events.coordinate({}, {}, terminal={}, direction={})".format,
              st.sampled_from(['"phi"', '"rho"', '"x"', "2", "7", '"q"']), maybe_number,
              st.sampled_from(["False", "True", "2", "-1", "0.5"]), maybe_number),
    st.builds("g.events.rate({}, {})".format, st.sampled_from(['"psi"', "0", "-3"]),
              maybe_number),
    st.builds("g.events.lock_index({})".format, maybe_number),
    st.builds("g.events.camera_deviation({}, terminal=True)".format, maybe_number),
    st.builds("g.events.joint_stop({})".format, st.sampled_from(["0", "1", "-1", "True"])),
    st.sampled_from(["lambda t, y: y[1] - 0.3", "lambda t, y: nan", "lambda t, y: 'x'",
                     "lambda t, y: 1 / 0", "lambda t, y: [1.0, 2.0]", "lambda t, y: inf"]),
)  # fmt: skip
_stop = st.builds("g.JointStop({}, {}, {}, {})".format,
                  st.sampled_from(['"phi"', '"psi"', "0", '"x"', "5"]), maybe_number,
                  maybe_number, maybe_number)  # fmt: skip


@st.composite
def dense_call(draw: st.DrawFn) -> str:
    """simulate with events, joint stops and the dense output, then the interpolant (and
    outputs_at) at hostile times."""
    evs = draw(st.lists(_event, max_size=3).map(lambda v: "[" + ", ".join(v) + "]"))
    stops = draw(st.one_of(st.just("None"), st.lists(_stop, max_size=2).map(
        lambda v: "[" + ", ".join(v) + "]")))  # fmt: skip
    method = draw(st.sampled_from(['"RK45"', '"DOP853"']))
    run = (f"g.simulate({draw(params())}, [0.0, 0.3, 0.0], {draw(_state(3))}, (0.0, "
           f"{draw(st.floats(0.0, 0.05).map(lit))}), events={evs}, joint_stops={stops}, "
           f"dense_output=True, method={method}, max_steps=3000)")  # fmt: skip
    # Times within the run (scipy's semantics outside it: the end steps extrapolated, NaN for a
    # non-finite time), or junk that must be refused.
    frac = draw(st.floats(0.0, 1.0).map(lit))
    t = draw(st.one_of(
        st.sampled_from([f"{frac} * r.t[-1]", f"[0.0, {frac} * r.t[-1]]",
                         "np.linspace(0.0, r.t[-1], 5)", f"np.float64({frac} * r.t[-1])",
                         f"np.array({frac} * r.t[-1])"]),
        st.sampled_from(["np.zeros((2, 2))", "[]", "None", '"a"', "[object()]", "[[0.0]]"]),
    ))  # fmt: skip
    use = draw(st.sampled_from(["r.sol({t})", "r.outputs_at({t})", "r"]))
    return f"(lambda r: ({use.format(t=t)}) if r.success else r)({run})"


# -- scenario files ------------------------------------------------------------------------------

_toml_value = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "0", "-1", "true", '"a"', "[]", "{}",
                     "[1, 2]", "[1, 2, 3]", '"deg"', '"balanced"', '"prescribed"', '"force"',
                     '{ kind = "sine", amplitude = 1, frequency = 2 }', '{ kind = "x" }',
                     "9223372036854775807", '{ box = [0.1, 0.2, 0.3] }', "[[1, 0], [0, 1]]",
                     '"equilibrium"', '"follow"', '"attitude"', '{ torque_limit = 0.5 }']),
)  # fmt: skip
_sections = {
    "params": ["preset", "mc", "m2", "L1a", "camera_offset", "damping", "Ic", "I2", "g"],
    "base": ["mode", "theta", "force", "pz", "pitch", "yaw"],
    "torques": ["rho", "phi", "psi"],
    "initial": ["rho", "phi", "phi_dot", "x", "mode", "guess"],
    "time": ["t_start", "t_end", "n_out", "dt"],
    "solver": ["rtol", "atol", "first_step", "max_step", "max_steps", "method"],
    "output": ["plots", "animate", "stills", "frames", "csv", "view", "follow"],
    "motors": ["torque_limit", "armature", "viscous", "coulomb", "kt", "resistance"],
    "controller": ["kind", "kp", "ki", "kd", "target", "rate", "follow_tau", "feedforward"],
    "designer": ["modes", "n_out", "holding_map"],
}


@st.composite
def scenario_call(draw: st.DrawFn) -> str:
    """scenario.loads on a small scenario with hostile values in random keys (loading validates
    every variant, as `gimbal-rs check` does)."""
    lines = ['name = "fuzz"', "[time]", "t_end = 0.01", "n_out = 3"]
    for sec in draw(st.lists(st.sampled_from(sorted(_sections)), max_size=3, unique=True)):
        keys = draw(st.lists(st.sampled_from(_sections[sec]), min_size=1, max_size=3,
                             unique=True))  # fmt: skip
        if sec == "time":
            keys = [k for k in keys if k not in ("t_end", "n_out")]
        lines.append(f"[{sec}]" if sec != "time" else "")
        for k in keys:
            lines.append(f"{k} = {draw(_toml_value)}")
    text = "\n".join(lines)
    return f"scenario.loads({text!r}, source='fuzz.toml')"


# -- figures and animations ------------------------------------------------------------------------

#: Small runs to draw: unpowered, with motors and a controller, a zero-length one, a failed one.
_RUNS = {
    "R_FREE": "g.simulate(B, [0.0, 0.5, 0.0], [0.0, 0.0, 0.0], (0.0, 0.05))",
    "R_MOTOR": ("g.simulate(B, [0.0, 1.2, 0.0], [0.0, 0.0, 0.0], (0.0, 0.02), base=B_HAND, "
                "motors=control.Motor(torque_limit=0.5), "
                "controller=control.AttitudeController(kp=5.0, kd=0.1, target='follow'))"),
    "R_ZERO": "g.simulate(P, [0.0, 0.5, 0.0], [0.0, 0.0, 0.0], (0.0, 0.0))",
    "R_FAILED": "g.simulate(P, [0.0, 0.5, 0.0], [0.0, 0.0, 0.0], (0.0, 5.0), max_steps=3)",
}
_run_name = st.sampled_from(sorted(_RUNS))
_runs_arg = st.one_of(
    _run_name, st.builds("[('a', {}), ('b', {})]".format, _run_name, _run_name),
    st.builds("{{'x': {}}}".format, _run_name), st.sampled_from(["[]", "None", "5", '"R"']),
)  # fmt: skip


@st.composite
def plot_call(draw: st.DrawFn) -> str:
    """The figures, stills and an animation (2 frames into a temporary folder) of small runs,
    with hostile options."""
    kind = draw(st.sampled_from(["figure", "stills", "animate", "fn"]))
    title = draw(st.sampled_from(["None", '"t"', "5", "'x' * 300"]))
    if kind == "figure":
        name = draw(st.sampled_from(["angles", "rates", "direction", "camera_force", "forces",
                                     "energy", "lock", "base", "attitude_error", "motor_torque",
                                     "spaghetti"]))  # fmt: skip
        return f"plot.figure({name!r}, {draw(_runs_arg)}, title={title})"
    if kind == "fn":
        fn = draw(st.sampled_from(["angles", "rates", "direction", "camera_force", "energy",
                                   "lock", "base_motion", "joint_forces"]))  # fmt: skip
        return f"plot.{fn}({draw(_runs_arg)}, title={title})"
    view = draw(st.one_of(st.just("plot.VIEW"), vec(2), st.sampled_from(["(90, 0)", "None"])))
    follow = draw(st.sampled_from(["None", "True", "False", '"yes"']))
    run = draw(_run_name)
    if kind == "stills":
        times = draw(st.one_of(vec(2), st.sampled_from(["[0.01]", "[]", "np.linspace(0, 1, 9)"])))
        return f"plot.stills({run}, {times}, title={title}, view={view}, follow={follow})"
    frames = draw(st.one_of(st.sampled_from(["2", "3"]), st.sampled_from(["0", "1", "-5", '"a"',
                                                                          "2.5", "10**9"])))
    fps = draw(st.one_of(st.just("None"), maybe_number))
    t_range = draw(st.one_of(st.just("None"), vec(2)))
    return (f"plot.animate({run}, TMP / 'a.gif', frames={frames}, fps={fps}, t_range={t_range}, "
            f"title={title}, dpi=20, mp4=False, view={view}, follow={follow})")  # fmt: skip


# -- results: their methods, tables and files ----------------------------------------------------

_RUNS["MC"] = "g.monte_carlo(B, 3, t_end=0.01)"
_RUNS["MC_FAILED"] = "g.monte_carlo(B, 2, t_end=0.5, max_steps=3)"
_name = st.sampled_from(["'rho'", "'phi'", "'x'", "'nope'", "0", "None", "'pitch_rms'",
                         "'camera_deviation_max'", "'nfev'", "'status'", "'message'"])  # fmt: skip
_q = st.one_of(vec(2, st.floats(-10, 110).map(lit)), st.sampled_from(["(5, 50, 95)", "[]",
                                                                       "50", "[nan]", '"a"']))
_path = st.sampled_from(["TMP / 'r.csv'", "TMP / 'r.parquet'", "TMP / 'no' / 'dir' / 'r.csv'",
                         "TMP", "5", "None", "''"])  # fmt: skip


@st.composite
def results_call(draw: st.DrawFn) -> str:
    """Methods of simulate's and monte_carlo's results, and the Monte Carlo figures."""
    r = draw(st.sampled_from(["R_FREE", "R_MOTOR", "R_ZERO", "R_FAILED"]))
    m = draw(st.sampled_from(["MC", "MC_FAILED"]))
    cols = draw(st.sampled_from(["None", "[]", "[5]", "'rho'", "['nope']",
                                 "['camera_deviation_max']"]))  # fmt: skip
    return draw(st.sampled_from([
        f"{r}.coordinate({draw(_name)})",
        f"{r}[{draw(_name)}]",
        f"{r}.table()",
        f"{r}.to_csv({draw(_path)})",
        f"MC.percentiles({draw(_name)}, {draw(_q)})",
        f"{m}.summary({cols}, {draw(_q)})",
        f"{m}.summary(shown=True)",
        f"{m}.failed",
        f"{m}.to_structured()",
        f"{m}.save_parquet({draw(_path)})",
        f"mcplot.plot_distributions({m}, bins={draw(maybe_number)})",
        f"mcplot.plot_comparison({{'a': {m}, 'b': MC}}, columns={cols})",
    ]))  # fmt: skip


calls = st.one_of(
    simulate_extreme(), matrix_extreme(), monte_carlo_extreme(), simulate_extreme(),
    simulate_call(), simulate_call(), matrix_call(), model_call(), profile_call(), inertia_call,
    params_call(),
    equilibrium_call(), monte_carlo_call(), run_batch_call(), control_call(), control_call(),
    control_batch_call(), designer_call(), dense_call(), scenario_call(), plot_call(),
    results_call(),
)
#: Strategies by name, for focused tests.
CALLS = {
    "simulate": simulate_call(),
    "matrix": matrix_call(),
    "model": model_call(),
    "profile": profile_call(),
    "inertia": inertia_call,
    "params": params_call(),
    "equilibrium": equilibrium_call(),
    "monte_carlo": monte_carlo_call(),
    "run_batch": run_batch_call(),
    "simulate_extreme": simulate_extreme(),
    "forcing_extreme": matrix_extreme(),
    "monte_carlo_extreme": monte_carlo_extreme(),
    "control": control_call(),
    "control_batch": control_batch_call(),
    "designer": designer_call(),
    "dense": dense_call(),
    "scenario": scenario_call(),
    "plot": plot_call(),
    "results": results_call(),
}

# -- the contract -------------------------------------------------------------------------------


#: The stabilised study's hand shake (a prescribed 6-DOF base of sums of sines).
_HAND = g.PrescribedBase(pz=g.profiles.sine(0.01, 2.0),
                         pitch=g.profiles.sum_of_sines([0.03, 0.01], [1.1, 3.2]),
                         yaw=g.profiles.sine(0.05, 0.7))  # fmt: skip


def namespace() -> dict[str, Any]:
    from gimbal_rs import mcplot, plot

    ns: dict[str, Any] = {"plot": plot, "mcplot": mcplot,
                          "TMP": Path(tempfile.mkdtemp(prefix="gimbal-fuzz-"))}  # fmt: skip
    return ns | {"g": g, "mc": mc, "np": np, "profiles": g.profiles, "nan": math.nan,
                 "inf": math.inf, "P": g.GimbalParams(), "B": g.GimbalParams.balanced(),
                 "control": g.control, "scenario": scenario, "B_HAND": _HAND,
                 "L": layout, "N": number_as}  # fmt: skip


def _with_runs(ns: dict[str, Any]) -> dict[str, Any]:
    """The namespace with the plot family's small runs (made once, on first use)."""
    for name, src in _RUNS.items():
        ns[name] = eval(src, dict(ns))  # noqa: S307 - the fuzzer's own source
    return ns


_NS = _with_runs(namespace())


class Hang(Exception):  # noqa: N818 - an outcome, not an error of the library
    """Raised by a watchdog alarm inside a call that took too long."""


@dataclass
class Outcome:
    kind: str
    detail: str = ""

    @property
    def broken(self) -> bool:
        return self.kind in BROKEN


#: Result dataclasses whose every field is an output (walked by :func:`_nonfinite`).
_RESULT_MODULES = ("gimbal_rs.designer", "gimbal_rs.equilibrium")
#: Fields that may be inf in a success: a motor's torque limit (inf: none).
_MAY_BE_INF = {"torque_limit"}


def _nonfinite(x: object, where: str, depth: int = 0) -> str | None:
    """The path of the first NaN or inf among the numbers reachable from ``x`` (arrays, numbers,
    lists, tuples, dicts, the designer's and the equilibrium's result dataclasses), or None."""
    if depth > 6:
        return None
    if isinstance(x, (np.ndarray, np.generic, float)):
        a = np.asarray(x)
        if a.dtype.kind in "fc" and not bool(np.all(np.isfinite(a))):
            return where
        if a.dtype == object:
            return next((w for i, v in enumerate(a.reshape(-1)[:64])
                         if (w := _nonfinite(v, f"{where}[{i}]", depth + 1))), None)  # fmt: skip
        return None
    if isinstance(x, (list, tuple)):
        return next((w for i, v in enumerate(x)
                     if (w := _nonfinite(v, f"{where}[{i}]", depth + 1))), None)  # fmt: skip
    if isinstance(x, dict):
        return next((w for k, v in x.items()
                     if (w := _nonfinite(v, f"{where}[{k!r}]", depth + 1))), None)  # fmt: skip
    if dataclasses.is_dataclass(x) and type(x).__module__ in _RESULT_MODULES:
        found = next((w for f in dataclasses.fields(x)
                      if (w := _nonfinite(getattr(x, f.name), f"{where}.{f.name}", depth + 1))),
                     None)  # fmt: skip
        summary = getattr(x, "summary", None)
        return found or (_nonfinite(summary(), f"{where}.summary()", depth + 1)
                         if callable(summary) else None)  # fmt: skip
    return None


def _simulation_nonfinite(r: g.SimulationResult) -> str | None:
    """Every output of a successful run: every column of its table (the states, every derived
    output, every control series), y, the control arrays, the impacts, the events' times and
    states, and the dense output at the run's times."""
    where = _nonfinite(r.y, "y") or _nonfinite(r.table(), "table()")
    if where:
        return where
    if r.control is not None:
        where = next((w for f in dataclasses.fields(r.control) if f.name not in _MAY_BE_INF
                      and (w := _nonfinite(getattr(r.control, f.name), f"control.{f.name}"))),
                     None)  # fmt: skip
    where = where or _nonfinite([tuple(i) for i in r.impacts], "impacts")
    where = where or _nonfinite(r.t_events, "t_events") or _nonfinite(r.y_events, "y_events")
    if not where and r.sol is not None and r.t.size:
        where = _nonfinite(r.sol(r.t), "sol(t)")
    return where


def _monte_carlo_nonfinite(r: g.MonteCarloResult) -> str | None:
    """Every numeric column of the status-0 rows, their trajectories and every summary()
    statistic (when a sample succeeded)."""
    good = np.asarray(r.table["status"]) == 0
    for name, col in r.table.items():
        a = np.asarray(col)
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a[good])):
            return f"table[{name!r}] in a status-0 row"
    if r.trajectories is not None and good.any():
        where = _nonfinite(np.asarray(r.trajectories)[good], "trajectories of status-0 rows")
        if where:
            return where
    return _nonfinite(r.summary(), "summary()") if good.any() else None


def check_value(value: object) -> Outcome:
    """Sort a returned value: finite success, failed run with a message, or a broken contract."""
    if isinstance(value, g.SimulationResult):
        # Status 1 (a terminal event) is a success, as in scipy: its outputs must be finite.
        if value.status not in (0, 1):
            ok = value.status == -1 and bool(value.message)
            return Outcome("failed_run" if ok else "nonfinite", value.message)
        where = _simulation_nonfinite(value)
        if where:
            return Outcome("nonfinite", f"SimulationResult.{where} holds NaN/inf at status "
                                        f"{value.status}")  # fmt: skip
        return Outcome("ok")
    if isinstance(value, g.MonteCarloResult):
        t = value.table
        status = np.asarray(t["status"])
        where = _monte_carlo_nonfinite(value)
        if where:
            return Outcome("nonfinite", f"MonteCarloResult.{where} holds NaN/inf")
        msgs = [m for m, s in zip(t["message"], status, strict=True) if s != 0]
        if any(not m for m in msgs):
            return Outcome("nonfinite", "a failed Monte Carlo row without a message")
        return Outcome("ok" if (status == 0).all() else "failed_run")
    if isinstance(value, (tuple, list)):
        outs = [check_value(v) for v in value]
        bad = [o for o in outs if o.broken]
        return bad[0] if bad else Outcome("ok")
    where = _nonfinite(value, type(value).__name__)
    if where:
        return Outcome("nonfinite", f"returned NaN/inf at {where}: {short(value, 200)}")
    return Outcome("ok")


def run(src: str) -> Outcome:
    """Evaluate one call and sort what happened."""
    try:
        value = eval(src, dict(_NS))  # noqa: S307 - the fuzzer's own generated source
    except MemoryError as e:  # (gimbal_rs's ResourceError is one, and a GimbalError)
        return Outcome("memory", str(e)[:300])
    except g.GimbalError as e:
        if not str(e):
            return Outcome("untyped", f"{type(e).__name__} without a message")
        return Outcome("typed", f"{type(e).__name__}: {str(e)[:300]}")
    except g.GimbalWarning as e:  # a typed warning, raised as the filter "error" makes it
        return Outcome("typed", f"{type(e).__name__}: {str(e)[:300]}")
    except (KeyboardInterrupt, Hang):
        raise
    except BaseException as e:  # noqa: BLE001 - the contract forbids every other exception
        if _is_junk_at_call_site(e):
            return Outcome("typed", f"TypeError at the call site: {e}")
        tb = traceback.format_exception(type(e), e, e.__traceback__)
        return Outcome("untyped", f"{type(e).__name__}: {e}\n{''.join(tb[-3:])}"[:1500])
    out = check_value(value)
    if not out.broken and _BAD_INPUT.search(src):
        return Outcome("accepted_bad", f"{out.kind}: a refused kind of array or number passed")
    return out


#: A refused kind of array or number in a call's source.
_BAD_INPUT = re.compile(
    r"\b(?:L\('(?:" + "|".join(BAD_LAYOUTS) + r")'|N\('(?:" + "|".join(BAD_NUMBERS) + r")')"
)


def _is_junk_at_call_site(e: BaseException) -> bool:
    """An exception raised by the generated source itself, not by the library: Python's own
    TypeError before the library ran (a wrong argument count or keyword, calling a
    non-callable), or the user's function given to ``from_function`` failing. It is recognised
    by its traceback: the innermost frame is the generated source."""
    if not isinstance(e, Exception):
        return False
    tb = e.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb is not None and tb.tb_frame.f_code.co_filename == "<string>"
