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
- ``nonfinite``: it returned NaN or inf as a success (a broken contract).

Hangs and crashes are caught by the watchdog of ``campaign.py`` (a subprocess per batch of
cases) and, in the pytest suite, by the per-call alarm of ``test_fuzz.py``.

Budgets are kept small (short spans, few samples, capped step counts) so that one call takes
milliseconds; hostile values sit in every argument position, including the budget ones.
"""

from __future__ import annotations

import math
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
              st.sampled_from(["None", "np.eye(3)", "np.zeros((3, 3))", "np.full((3, 3), nan)",
                               "np.eye(2)", "[[0, -1, 0], [1, 0, 0], [0, 0, 1]]", "2 * np.eye(3)"]),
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
_rot = st.sampled_from(["np.eye(3)", "np.zeros((3, 3))", "np.full((3, 3), nan)", "np.eye(2)",
                        "g.camera_orientation(0.3, 0.2, 0.1)", "np.stack([np.eye(3)] * 2)",
                        "2 * np.eye(3)", "[[0, -1, 0], [1, 0, 0], [0, 0, 1]]", '"R"'])  # fmt: skip
_dir = st.one_of(vec(3), st.sampled_from(["[0, 0, 0]", "[[1, 0, 0], [0, 0, 1]]",
                                           "[0, 0, 1]", "[nan, 0, 1]"]))  # fmt: skip


@st.composite
def designer_call(draw: st.DrawFn) -> str:
    b = draw(base)
    k = 4 if "ForceDriven" in b else 3
    t = draw(st.one_of(maybe_number, st.just("np.linspace(0, 1, 3)"), junk))
    fn = draw(st.sampled_from(["camera_orientation", "inverse_dynamics", "camera_angles",
                               "pointing_angles", "pointing_index", "holding", "linearize",
                               "natural_frequencies", "holding_torque_map"]))  # fmt: skip
    p = draw(params())
    if fn == "camera_orientation":
        return f"g.camera_orientation({draw(_angles)}, {draw(_angles)}, {draw(_angles)})"
    if fn == "inverse_dynamics":
        st3 = _state(k)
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
        return f"g.pointing_index({draw(_state(3))}, {b}, t={t}, joints={joints})"
    if fn == "holding":
        strategy = draw(st.sampled_from(['"level"', '"hold-rho"', '"track-aligned"', '"no"']))
        target = draw(st.one_of(_rot, _dir))
        ts = draw(st.sampled_from(["[0.0]", "np.linspace(0, 0.1, 4)", "[]", "[nan]", "0.0"]))
        return f"g.holding({p}, {b}, {target}, {ts}, strategy={strategy})"
    if fn == "linearize":
        return (f"g.linearize({p}, {draw(_state(k))}, {draw(_state(k))}, base={b}, "
                f"t={draw(maybe_number)}, tau={draw(vec(3))})")  # fmt: skip
    if fn == "natural_frequencies":
        q = draw(st.one_of(st.just("None"), _state(k)))
        return f"g.natural_frequencies({p}, {b}, q={q}, guess={draw(vec(k))})"
    n = draw(st.sampled_from(["2", "3", "0", "1", "60"]))
    return (f"g.holding_torque_map({p}, np.linspace(-0.5, 0.5, {n}), np.linspace(-1, 1, 2), "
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
    simulate_call(), simulate_call(), matrix_call(), profile_call(), inertia_call, params_call(),
    equilibrium_call(), monte_carlo_call(), run_batch_call(), control_call(), control_call(),
    control_batch_call(), designer_call(), dense_call(), scenario_call(), plot_call(),
    results_call(),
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
                 "control": g.control, "scenario": scenario, "B_HAND": _HAND}  # fmt: skip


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
        # Status 1 (a terminal event) is a success, as in scipy: its outputs must be finite.
        if value.status not in (0, 1):
            ok = value.status == -1 and bool(value.message)
            return Outcome("failed_run" if ok else "nonfinite", value.message)
        for name in ("t", "y", "qdd", "pc", "ac", "w_C", "R_C", "E", "F_cam", "F_A1"):
            if not _all_finite(getattr(value, name)):
                return Outcome(
                    "nonfinite", f"SimulationResult.{name} holds NaN/inf at status {value.status}"
                )
        c = value.control
        if c is not None:
            # Every output of the motors and the controller (the limits may be inf: none).
            for name in ("tau_cmd", "tau", "friction", "current", "power", "attitude_error",
                         "integral", "target_yaw"):  # fmt: skip
                if not _all_finite(getattr(c, name)):
                    return Outcome(
                        "nonfinite", f"ControlResult.{name} holds NaN/inf at status {value.status}"
                    )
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
    except g.GimbalWarning as e:  # a typed warning, raised as the filter "error" makes it
        return Outcome("typed", f"{type(e).__name__}: {str(e)[:300]}")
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
