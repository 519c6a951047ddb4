"""Every reproducer of issue 12 (hostile and extreme input), and the issue-11 API items.

Each case is a call as source text, evaluated by ``fuzzing.api.run`` and checked to end in the
outcome class it must (``typed``: a GimbalError; ``ok``; ``failed_run``: status -1 or failed
Monte Carlo rows, each with a message; ``memory``: MemoryError), with a message naming what to
fix where the issue called the old one misleading.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fuzzing import api

import gimbal_rs as g
from gimbal_rs import _core, profiles

BIG_HAND = ("mc.DisturbanceModel(components=(mc.Component('hand', ('pitch',), "
            "mc.fixed(1e155), band=(1.0, 2.0)),))")  # fmt: skip

# (call, outcome, text the message must hold)
REPRODUCERS = [
    # Hangs: truncated normals far in a tail, directly and through Initial.
    ('g.monte_carlo(B, 1, vary={"h0": mc.truncnormal(0, 1, 40, 1e12)}, t_end=0.01)', "ok", ""),
    ('g.monte_carlo(B, 2, vary={"h0": mc.truncnormal(0, 1, 1e300)}, t_end=0.01)', "failed_run",
     ""),
    ('g.monte_carlo(B, 1, vary={"h0": mc.truncnormal(0, 1e-300, 1, 2)}, t_end=0.01)', "ok", ""),
    ("g.monte_carlo(B, 1, t_end=0.01, initial=mc.Initial(q=(mc.truncnormal(0, 1, 40, 1e12), 0, "
     "0)))", "ok", ""),
    ("mc.truncnormal(0, 1, 1, 1)", "typed", "low < high"),
    ("mc.truncnormal(0, 0, 0, 1)", "typed", "sd > 0"),
    ("mc.truncnormal(0, 1e-300, 1e10, 2e10)", "typed", "too far"),
    # Threads.
    ("g.monte_carlo(B, 4, t_end=0.01, threads=100000)", "typed", "threads"),
    ("g.monte_carlo(B, 4, t_end=0.01, threads=-1)", "typed", "threads"),
    ("g.monte_carlo(B, 4, t_end=0.01, threads=2**64)", "typed", "threads"),
    ("g.run_batch(P, np.zeros((2, 3)), t_end=0.01, threads=0)", "typed", "threads"),
    # Profile trees: a depth limit, in Python and in the core's extraction.
    ("build_deep(8000)", "typed", "deep"),
    ("_core.profile_eval(deep_spec(8000), np.zeros(1))", "typed", "levels deep"),
    # NaN or inf reported as success.
    ("g.forcing(g.GimbalParams(), [0, .3, 0], [1e155, 0, 0])", "typed", "not finite"),
    ("g.mass_matrix(g.GimbalParams(camera_offset=[0, 0, 1e300]), [0, .3, 0])", "typed",
     "camera_offset"),
    ("g.simulate(P, [0, .3, 0], [1e155, 0, 0], (0, 0))", "typed", "overflowed"),
    ("g.simulate(P, [0, .3, 0], [1e155, 0, 0], (0, 1))", "typed", "overflowed"),
    ("g.GimbalParams(h0=1e308)", "typed", "h0"),
    ("g.GimbalParams(Ic=np.full((3, 3), 1e308))", "typed", "Ic"),
    ("g.GimbalParams(Ic=np.full((3, 3), 1e12))", "typed", "triangle"),
    ("g.GimbalParams(mc=1e300)", "typed", "mc"),
    (f"g.monte_carlo(B, 2, t_end=0.05, disturbance={BIG_HAND})", "failed_run", ""),
    ("g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 1), torques=[1e300, 0, 0])", "failed_run", ""),
    # Untyped or wrong exceptions.
    ('g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 1), first_step="a")', "typed", "first_step"),
    ("g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 1), max_steps=2**64)", "typed", "max_steps"),
    ("g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 1), torques=5)", "typed", "torques"),
    ('g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 1), atol="a")', "typed", "atol"),
    ('g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 1), t_eval=["x"])', "typed", "t_eval"),
    ('profiles.sine("a", 1)', "typed", "amplitude"),
    ("profiles.sine(10**400, 1)", "typed", "amplitude"),
    ("g.box_inertia(1e300, 1e300, 1e300, 1e300)", "typed", "overflow"),
    ('g.box_inertia("a", 1, 1, 1)', "typed", "box_inertia"),
    ("g.monte_carlo(B, 1, t_end=0.01, vary={5: 1})", "typed", "parameter name"),
    ('g.monte_carlo(B, 1, t_end=0.01, vary="mc")', "typed", "vary"),
    ('g.run_batch(P, np.zeros((2, 3)), base="fixed", t_end=0.01)', "typed", "base"),
    ("g.run_batch(P, np.zeros((2, 3, 1)), t_end=0.01)", "typed", "q0"),
    ("profiles.from_function(lambda t: ['a'] * len(t), [0, 1, 2])", "typed", "real numbers"),
    ("profiles.from_function(lambda t: [object()] * len(t), [0, 1, 2])", "typed",
     "real numbers"),
    ('g.GimbalParams().replace(bogus=1)', "typed", "bogus"),
    # Misleading messages.
    ("g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 0), first_step=1.0)", "ok", ""),
    ("g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 1), atol=0)", "typed", "atol"),
    ("g.equilibrium(P, t=float('inf'))", "typed", "t = inf"),
    ("g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 1), first_step=1e300)", "typed", "1e300"),
    ("g.run_batch(P, np.zeros((2, 4)), base=g.ForceDrivenBase(1.0), t_end=0.01, atol=[1e-9] * 8)",
     "ok", ""),
    ("g.run_batch(P, np.zeros((2, 4)), base=g.ForceDrivenBase(1.0), t_end=0.01, atol=[1e-9] * 6)",
     "typed", "8 for the force base"),
    # A Python function where a profile belongs.
    ("g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 1), torques=[lambda t: t, 0, 0])", "typed",
     "from_function"),
    # Found by the control and designer fuzz families (issue 13's API).
    ("control.Motor(coulomb_width=10**400)", "typed", "coulomb_width"),
    ("g.simulate(P, [0, 1.2, 0], [0, 0, 0], (0, 0.01), motors=control.Motor(torque_limit=10**400))",
     "ok", ""),
    ('control.AttitudeController(kp=1.0, target="hold", direction=[1.0, 0.0, 0.0])', "typed",
     "target='point'"),
    ("g.pointing_index([0.0, 1.2, 0.0], joints=None)", "typed", "3 booleans"),
    ("g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 0.01), events=[g.events.lock_index(10**400)])",
     "typed", "value"),
    ('g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 0.01), '
     'joint_stops=[g.JointStop("psi", 10**400, 1)])', "typed", "lower"),
    # Found by the campaign of 2026-12-22 (seed 20261224): an array as the branch.
    ("g.camera_angles(np.eye(3), g.FixedBase(0.9), branch=np.zeros((2, 3, 1)))", "typed",
     "branch"),
    ("g.camera_angles(np.eye(3), g.FixedBase(0.9), branch=np.array([1]))", "typed", "branch"),
    # A continuous follow and integral loop (its states the ODE's) under absurd gains: a run
    # that stops with a message, never NaN reported as a success.
    ("g.simulate(B, [0, 1.57, 0], [0, 0, 0], (0, 0.05), motors=control.Motor(), "
     "controller=control.AttitudeController(kp=20.0, ki=1e308, target='follow', rate=None))",
     "failed_run", ""),
]


def build_deep(n: int) -> object:
    p: profiles.Profile = profiles.constant(1.0)
    for _ in range(n):
        p = -p
    return p


def deep_spec(n: int) -> tuple[str, list[float], list[object]]:
    spec: tuple[str, list[float], list[object]] = ("constant", [1.0], [])
    for _ in range(n):
        spec = ("scale", [-1.0], [spec])
    return spec


@pytest.mark.parametrize(("src", "kind", "text"), REPRODUCERS, ids=[r[0][:60] for r in REPRODUCERS])
def test_issue_12_reproducers(src: str, kind: str, text: str, monkeypatch) -> None:
    monkeypatch.setitem(api._NS, "build_deep", build_deep)
    monkeypatch.setitem(api._NS, "deep_spec", deep_spec)
    monkeypatch.setitem(api._NS, "_core", _core)
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 20_000))
    out = api.run(src)
    assert out.kind == kind, f"{src}: {out.kind}: {out.detail}"
    assert text in out.detail, f"{src}: {out.detail}"
    assert len(out.detail) < 600, out.detail


def test_failed_rows_say_why() -> None:
    r = g.monte_carlo(g.GimbalParams.balanced(), 2, t_end=0.01,
                      vary={"h0": g.montecarlo.truncnormal(0, 1, 1e300)})  # fmt: skip
    assert (r.table["status"] != 0).all()
    assert all("h0" in m for m in r.table["message"])


def test_a_deep_profile_tree_stops_at_the_limit() -> None:
    p = build_deep(profiles.MAX_DEPTH - 1)
    assert p.depth == profiles.MAX_DEPTH and float(p(0.0)) == -1.0
    with pytest.raises(g.InvalidParameterError, match="MAX_DEPTH"):
        -p  # noqa: B018
    # A Sum of many terms is one level, however many terms.
    s = sum((profiles.sine(0.1, k) for k in range(1, 200)), profiles.constant(0.0))
    assert s.depth == 2


MEMORY_CASES = [
    "g.simulate(P, [0, .3, 0], [0, 0, 0], (0, 1), t_eval=np.linspace(0, 1, 3 * 10**7))",
    "g.monte_carlo(B, 10**9, t_end=1e-9)",
    "g.run_batch(P, np.zeros((10**7, 3)), t_end=1e-9)",
]


@pytest.mark.parametrize("src", MEMORY_CASES)
def test_allocation_failure_is_a_memory_error_not_an_abort(src: str) -> None:
    """Under a 4 GiB address-space limit (in a subprocess), too large a call raises
    MemoryError with the size and the fix, and the process lives on."""
    code = textwrap.dedent(f"""
        import resource, sys
        lim = 4 * 2**30
        resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
        sys.path.insert(0, {str(api.__file__.rsplit('/', 2)[0])!r})
        from fuzzing import api
        out = api.run({src!r})
        print(out.kind, out.detail)
    """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.startswith("memory"), p.stdout
    assert "GB" in p.stdout and ("fewer" in p.stdout or "shorter" in p.stdout), p.stdout


def test_spline_profiles_need_no_scipy() -> None:
    code = textwrap.dedent("""
        import sys
        sys.modules["scipy"] = None  # any import of scipy now fails
        from gimbal_rs import profiles
        s = profiles.spline([0, 1], [0, 1])
        print(float(s(0.5)), [float(x) for x in s.derivatives(2.0)])
    """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split()[0] == "0.5"
    # Beyond the table: linear continuation (value 2, slope 1, no curvature).
    assert p.stdout.strip().endswith("[2.0, 1.0, 0.0]")


def test_balanced_keeps_its_balance_conditions() -> None:
    p = g.GimbalParams.balanced(L2a=0.10)
    assert p.L1a == p.L2a == 0.10 and p.is_balanced
    q = g.GimbalParams.balanced(L1a=0.14)
    assert q.L2a == 0.14 and q.is_balanced
    with pytest.raises(g.InvalidParameterError, match="differ"):
        g.GimbalParams.balanced(L1a=0.12, L2a=0.10)
    off = g.GimbalParams.balanced(camera_offset=[0.015, 0.0, 0.10])
    assert not off.is_balanced and off.axes_intersect
    assert not g.GimbalParams.balanced().replace(L2a=0.10).is_balanced


def test_result_item_access_raises_key_error() -> None:
    r = g.simulate(g.GimbalParams(), [0, 0.3, 0], [0, 0, 0], (0.0, 0.01))
    assert r["status"] == 0 and r["q"] is r.q
    with pytest.raises(KeyError, match="missing"):
        r["missing"]
    with pytest.raises(KeyError):
        r["_result"]


def test_result_lookups_and_files_fail_typed_and_as_python_expects(tmp_path) -> None:
    # An unknown name is a GimbalError and still a KeyError (dict-style access); a file that
    # cannot be written is a GimbalError and still an OSError, naming the path.
    r = g.simulate(g.GimbalParams(), [0, 0.3, 0], [0, 0, 0], (0.0, 0.01))
    m = g.monte_carlo(g.GimbalParams.balanced(), 2, t_end=0.01)
    for call, names in [(lambda: r.coordinate("x"), "'rho', 'phi', 'psi'"),
                        (lambda: m["nope"], "camera_deviation_max"),
                        (lambda: m.percentiles("nope"), "sample")]:  # fmt: skip
        with pytest.raises(g.UnknownNameError, match=names) as info:
            call()
        assert isinstance(info.value, KeyError)
    for call in (lambda: r.to_csv(tmp_path), lambda: m.save_parquet(tmp_path / "no" / "m.pq")):
        with pytest.raises(g.OutputFileError, match=str(tmp_path)) as err:
            call()
        assert isinstance(err.value, OSError)
    with pytest.raises(g.InvalidParameterError, match=r"percentiles in \[0, 100\]"):
        m.percentiles("nfev", (50, 101))


def test_float_formatting_in_messages_is_short() -> None:
    with pytest.raises(g.InvalidParameterError) as e:
        g.simulate(g.GimbalParams(), [0, 0.3, 0], [0, 0, 0], (0.0, 1e300), first_step=1e301)
    assert len(str(e.value)) < 200, str(e.value)


def test_mass_matrix_rejects_a_non_finite_state_with_an_integration_error() -> None:
    with pytest.raises(g.IntegrationError, match="overflowed"):
        g.forcing(g.GimbalParams(), [0, 0.3, 0], [1e155, 0, 0])
    assert np.all(np.isfinite(g.forcing(g.GimbalParams(), [0, 0.3, 0], [1e6, 0, 0])))


@pytest.mark.parametrize("call", ["monte_carlo", "run_batch"])
def test_a_bad_thread_count_is_refused_before_the_progress_bar(call: str, capfd) -> None:
    """threads is checked with the rest of the input: no progress bar starts (and is left on
    the terminal) for a batch that cannot run."""
    P = g.GimbalParams.balanced()
    with pytest.raises(g.InvalidParameterError, match="threads"):
        if call == "monte_carlo":
            g.monte_carlo(P, 4, t_end=0.01, threads=0, progress=True)
        else:
            g.run_batch(P, np.zeros((2, 3)), t_end=0.01, threads=0, progress=True)
    assert capfd.readouterr().err == ""
