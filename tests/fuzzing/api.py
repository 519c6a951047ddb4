"""Hostile calls into the whole public API, and the contract every call must keep (issue 12).

A call is drawn by the hypothesis strategy :data:`calls` as Python source text (for example
``g.simulate(P, [0.0, 0.3, 0.0], [1e155, 0.0, 0.0], (0.0, 0.0))``), so that every case prints as
its own reproducer. :func:`run` evaluates it and sorts the outcome into one of :data:`OUTCOMES`:

- ``ok``: it returned, and what it returned is finite (a successful run holds no NaN or inf);
- ``failed_run``: a run with ``status = -1`` and a message (or Monte Carlo rows with a failure
  status and a message);
- ``typed``: it raised a ``GimbalError`` subclass (``InvalidParameterError``, ...);
- ``memory``: it raised ``MemoryError`` (a result too large for this process);
- ``untyped``: it raised anything else (a broken contract);
- ``nonfinite``: it returned NaN or inf as a success (a broken contract).

Hangs and crashes are caught by the watchdog of ``campaign.py`` (a subprocess per batch of
cases) and, in the pytest suite, by the per-call alarm of ``test_fuzz.py``.

Budgets are kept small (short spans, few samples, capped step counts) so that one call takes
milliseconds; hostile values sit in every argument position, including the budget ones.
"""

from __future__ import annotations

import math
import traceback
from dataclasses import dataclass
from typing import Any

import numpy as np
from hypothesis import strategies as st

import gimbal_rs as g
from gimbal_rs import montecarlo as mc

OUTCOMES = ("ok", "failed_run", "typed", "memory", "untyped", "nonfinite")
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
maybe_number = st.one_of(tame_float, tame_float, tame_float, tame_float, tame_float, wide_float,
                         wide_float, number)  # fmt: skip


def vec(n: int, elem: st.SearchStrategy[str] = maybe_number) -> st.SearchStrategy[str]:
    """A list literal of about n numbers (sometimes of another length, sometimes junk)."""
    right = st.lists(elem, min_size=n, max_size=n).map(lambda v: "[" + ", ".join(v) + "]")
    wrong = st.lists(elem, min_size=0, max_size=n + 2).map(lambda v: "[" + ", ".join(v) + "]")
    return st.one_of(right, right, right, right, right, right, wrong, junk)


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
            lambda v: "[" + ", ".join(v) + "]"), maybe_number, junk))),
    ])  # fmt: skip
    steps = draw(st.one_of(st.just("2000"), st.sampled_from(["0", "2**64", "-1", '"a"', "1.5"])))
    return (f"g.simulate({draw(params())}, {draw(_state(k))}, {draw(_state(k))}, {span}, "
            f"base={b}, max_steps={steps}{opts})")  # fmt: skip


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
    n = draw(st.one_of(st.integers(0, 16).map(str), st.sampled_from(["-1", '"a"', "1.5"])))
    t_end = draw(st.one_of(st.floats(1e-3, 0.02).map(lit), maybe_number))
    opts = "".join([
        vary,
        draw(_opt("threads", st.one_of(st.integers(1, 2).map(str),
                                       st.sampled_from(["-1", "0", "100000", "2**64", '"a"'])))),
        draw(_opt("seed", st.one_of(st.integers(0, 9).map(str), st.sampled_from(["-1", "2**64"])))),
        draw(_opt("engine", st.sampled_from(['"lanes"', '"scalar"', '"gpu"']))),
        draw(_opt("chunk_size", st.sampled_from(["1", "3", "0", "-2"]))),
        draw(_opt("initial", st.builds("mc.Initial(mode={}, q=({}, 0.0, 0.0))".format,
                                       st.sampled_from(['"equilibrium"', '"given"', '"x"']),
                                       distribution))),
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


calls = st.one_of(
    simulate_extreme(), matrix_extreme(), monte_carlo_extreme(), simulate_extreme(),
    simulate_call(), simulate_call(), matrix_call(), profile_call(), inertia_call, params_call(),
    equilibrium_call(), monte_carlo_call(), run_batch_call(),
)
#: Strategies by name, for focused tests.
CALLS = {
    "simulate": simulate_call(),
    "matrix": matrix_call(),
    "profile": profile_call(),
    "inertia": inertia_call,
    "params": params_call(),
    "equilibrium": equilibrium_call(),
    "monte_carlo": monte_carlo_call(),
    "run_batch": run_batch_call(),
    "simulate_extreme": simulate_extreme(),
    "forcing_extreme": matrix_extreme(),
    "monte_carlo_extreme": monte_carlo_extreme(),
}

# -- the contract -------------------------------------------------------------------------------


def namespace() -> dict[str, Any]:
    return {"g": g, "mc": mc, "np": np, "profiles": g.profiles, "nan": math.nan, "inf": math.inf,
            "P": g.GimbalParams(), "B": g.GimbalParams.balanced()}  # fmt: skip


_NS = namespace()


class Hang(Exception):  # noqa: N818 - an outcome, not an error of the library
    """Raised by a watchdog alarm inside a call that took too long."""


@dataclass
class Outcome:
    kind: str
    detail: str = ""

    @property
    def broken(self) -> bool:
        return self.kind in BROKEN


def _all_finite(x: object) -> bool:
    """False only for numbers or numeric arrays holding NaN or inf."""
    try:
        a = np.asarray(x)
    except ValueError:  # ragged (a profile spec): look inside
        return all(_all_finite(v) for v in x) if isinstance(x, (list, tuple)) else True
    if a.dtype == object:
        return all(_all_finite(v) for v in x) if isinstance(x, (list, tuple)) else True
    return a.dtype.kind not in "fc" or bool(np.all(np.isfinite(a)))


def check_value(value: object) -> Outcome:
    """Sort a returned value: finite success, failed run with a message, or a broken contract."""
    if isinstance(value, g.SimulationResult):
        if value.status != 0:
            ok = value.status == -1 and bool(value.message)
            return Outcome("failed_run" if ok else "nonfinite", value.message)
        for name in ("t", "y", "qdd", "pc", "ac", "w_C", "R_C", "E", "F_cam", "F_A1"):
            if not _all_finite(getattr(value, name)):
                return Outcome("nonfinite", f"SimulationResult.{name} holds NaN/inf at status 0")
        return Outcome("ok")
    if isinstance(value, g.MonteCarloResult):
        t = value.table
        status = np.asarray(t["status"])
        good = status == 0
        for name in g._core.MC_STAT_NAMES:
            col = np.asarray(t[name], dtype=float)
            if not np.all(np.isfinite(col[good])):
                return Outcome("nonfinite", f"MonteCarloResult {name} NaN/inf in a status-0 row")
        msgs = [m for m, s in zip(t["message"], status, strict=True) if s != 0]
        if any(not m for m in msgs):
            return Outcome("nonfinite", "a failed Monte Carlo row without a message")
        return Outcome("ok" if good.all() else "failed_run")
    if isinstance(value, (tuple, list)):
        outs = [check_value(v) for v in value]
        bad = [o for o in outs if o.broken]
        return bad[0] if bad else Outcome("ok")
    if isinstance(value, (np.ndarray, float, np.floating)) and not _all_finite(value):
        return Outcome("nonfinite", f"returned {np.asarray(value)!r:.200}")
    return Outcome("ok")


def run(src: str) -> Outcome:
    """Evaluate one call and sort what happened."""
    try:
        value = eval(src, dict(_NS))  # noqa: S307 - the fuzzer's own generated source
    except g.GimbalError as e:
        if not str(e):
            return Outcome("untyped", f"{type(e).__name__} without a message")
        return Outcome("typed", f"{type(e).__name__}: {str(e)[:300]}")
    except MemoryError as e:
        return Outcome("memory", str(e)[:300])
    except (KeyboardInterrupt, Hang):
        raise
    except BaseException as e:  # noqa: BLE001 - the contract forbids every other exception
        if _is_junk_at_call_site(e):
            return Outcome("typed", f"TypeError at the call site: {e}")
        tb = traceback.format_exception(type(e), e, e.__traceback__)
        return Outcome("untyped", f"{type(e).__name__}: {e}\n{''.join(tb[-3:])}"[:1500])
    return check_value(value)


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
