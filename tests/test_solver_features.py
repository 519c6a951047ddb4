"""What solve_ivp users expect of simulate (issue 10): DOP853, dense output, events, joint stops,
tables, derived outputs on demand; checked against scipy on the sympy reference."""

from __future__ import annotations

import sys

import numpy as np
import pytest

pytest.importorskip("sympy")
pytest.importorskip("scipy")

from scipy.integrate import solve_ivp  # noqa: E402

import gimbal_rs as g  # noqa: E402
from gimbal_rs import events as ev  # noqa: E402
from gimbal_rs import reference as ref  # noqa: E402

P = g.GimbalParams()
Q0, QD0 = [0.3, 0.5, 0.2], [0.0, 0.0, 0.0]
Y0 = np.r_[Q0, QD0]


@pytest.fixture(scope="module")
def fun():
    return ref.rhs(P)


@pytest.fixture(scope="module")
def truth(fun):
    """The 2 s release at rtol 1e-13 (scipy DOP853 on the sympy reference)."""
    s = solve_ivp(fun, (0, 2), Y0, method="DOP853", rtol=1e-13, atol=1e-14, dense_output=True)
    assert s.success
    return s


@pytest.mark.parametrize("params", [g.GimbalParams(), g.GimbalParams.balanced()])
@pytest.mark.parametrize("rtol", [1e-6, 1e-9, 1e-12])
def test_dop853_takes_scipys_steps_on_the_reference(params, rtol):
    """Released with rates, the error estimates are far above rounding and the steps are
    scipy's (on this machine: the same counts exactly)."""
    q0, qd0 = [0.3, 0.5, 0.2], [1.0, 0.5, -0.8]
    atol = rtol * 1e-3
    r = g.simulate(params, q0, qd0, (0, 2), method="DOP853", rtol=rtol, atol=atol)
    s = solve_ivp(ref.rhs(params), (0, 2), np.r_[q0, qd0], method="DOP853", rtol=rtol,
                  atol=atol)  # fmt: skip
    n_scipy = s.t.size - 1
    rejected_scipy = (s.nfev - 2) // 12 - n_scipy  # nfev = 2 + 12 per attempt in both
    assert r.method == "DOP853" and r.success
    assert r.nfev == 2 + 12 * (r.n_accepted + r.n_rejected)
    assert abs(r.n_accepted - n_scipy) <= max(1, 0.02 * n_scipy), (r.n_accepted, n_scipy)
    assert abs(r.n_rejected - rejected_scipy) <= max(2, 0.05 * rejected_scipy)


def test_dop853_from_rest_differs_from_scipy_by_rounding_only(fun):
    """Released from rest, the first steps' 5th-order error estimate of the rates is at
    rounding level (a sum of O(10) stage values cancelling to ~1e-14), so the order of the sums
    alone moves it by ~10%: the step sequences part after the first step. The accepted steps
    still agree within a few percent; the rejections within the spread that scipy's own
    counts show under 1e-15 relative perturbations of the right-hand side."""
    for rtol in (1e-6, 1e-9, 1e-11):
        r = g.simulate(P, Q0, QD0, (0, 2), method="DOP853", rtol=rtol, atol=rtol * 1e-3)
        s = solve_ivp(fun, (0, 2), Y0, method="DOP853", rtol=rtol, atol=rtol * 1e-3)
        n_scipy = s.t.size - 1
        attempts = (s.nfev - 2) // 12
        assert abs(r.n_accepted - n_scipy) <= max(2, 0.03 * n_scipy), (rtol, r.n_accepted)
        assert abs(r.n_accepted + r.n_rejected - attempts) <= 0.1 * attempts, rtol


@pytest.mark.parametrize("rtol", [1e-7, 1e-10])
def test_dop853_is_no_less_accurate_than_rk45_and_cheaper_when_tight(truth, rtol):
    errs, nfev = {}, {}
    for m in ("RK45", "DOP853"):
        r = g.simulate(P, Q0, QD0, (0, 2), method=m, rtol=rtol, atol=rtol * 1e-3, t_eval=[2.0])
        errs[m] = np.max(np.abs(r.y[:3, -1] - truth.sol(2.0)[:3]))
        nfev[m] = r.nfev
    assert errs["DOP853"] <= 2 * errs["RK45"] + 1e-11, errs
    assert errs["DOP853"] < 1e3 * rtol, errs
    if rtol <= 1e-10:
        assert nfev["DOP853"] < 0.6 * nfev["RK45"], nfev


@pytest.mark.parametrize("method", ["RK45", "DOP853"])
def test_sol_reproduces_t_eval_and_matches_the_truth(truth, method):
    te = np.linspace(0, 2, 401)
    r = g.simulate(P, Q0, QD0, (0, 2), method=method, rtol=1e-9, atol=1e-12, t_eval=te,
                   dense_output=True)  # fmt: skip
    assert r.sol is not None and r.sol.method == method
    assert r.sol(te).shape == (6, te.size) and r.sol(1.0).shape == (6,)
    np.testing.assert_array_equal(r.sol([0.5, 1]), r.sol(np.array([0.5, 1.0])))
    with pytest.raises(g.InvalidParameterError, match="1-D array"):
        r.sol(np.zeros((2, 2)))
    np.testing.assert_allclose(r.sol(te), r.y, rtol=0, atol=1e-12)
    assert np.max(np.abs(r.sol(te)[:3] - truth.sol(te)[:3])) < 1e-6
    # The boundaries are scipy's: t0, each step end.
    assert r.sol.ts[0] == 0.0 and r.sol.ts[-1] == 2.0 and r.sol.n_segments == r.n_accepted
    # A scalar time is one column of the array call, at a step boundary too.
    t_mid = float(r.sol.ts[5])
    np.testing.assert_array_equal(r.sol(t_mid), r.sol(np.array([t_mid]))[:, 0])


@pytest.mark.parametrize("method", ["RK45", "DOP853"])
def test_sol_is_called_like_scipys_odesolution(method):
    """Shapes and values at the edges as scipy's OdeSolution gives them on the same problem
    (the same steps): a number or a 0-d array gives (2k,), a list or a 1-D array (2k, m); a
    time outside the run extrapolates its first or last step; a non-finite time gives NaN
    (scipy's polynomials give inf or NaN)."""
    q0, qd0 = [0.3, 0.5, 0.2], [1.0, 0.5, -0.8]
    kw = {"method": method, "rtol": 1e-8, "atol": 1e-11}
    r = g.simulate(P, q0, qd0, (0, 2), dense_output=True, **kw)
    s = solve_ivp(ref.rhs(P), (0, 2), np.r_[q0, qd0], dense_output=True, **kw)
    assert r.sol is not None and r.sol.n_segments == s.sol.n_segments
    np.testing.assert_allclose(r.sol.ts, s.sol.ts, rtol=0, atol=1e-7)
    for t in [1.0, np.float64(1.0), np.array(1.0), 1, np.float32(1.0)]:
        assert r.sol(t).shape == s.sol(t).shape == (6,)
        np.testing.assert_array_equal(r.sol(t), r.sol(1.0))
    for t in [[1.0], np.array([1.0]), [0.5, 1.0, 1.5], (0.5, 1.0), np.arange(3)]:
        assert r.sol(t).shape == s.sol(t).shape == (6, np.size(t))
    # Unsorted times, and a strided view, are each evaluated where they are.
    t = np.array([1.7, 0.2, 1.1, 0.2])
    np.testing.assert_array_equal(r.sol(t), np.stack([r.sol(x) for x in t], axis=1))
    np.testing.assert_array_equal(r.sol(np.linspace(0, 2, 9)[::2]), r.sol([0, 0.5, 1, 1.5, 2]))
    assert r.sol([]).shape == (6, 0)  # (scipy raises on an empty array)
    # Extrapolation: the end steps' polynomials, as scipy's (whose steps match to 1e-7 s).
    for t in [-0.05, 2.0, 2.05, [-0.02, 0.3, 2.01]]:
        np.testing.assert_allclose(r.sol(t), s.sol(t), rtol=0, atol=1e-5)
    with np.errstate(invalid="ignore"):
        for t in [np.nan, np.inf, -np.inf]:
            # scipy's polynomials give inf or NaN there; gimbal_rs says NaN: no value.
            assert not np.isfinite(s.sol(t)).any() and np.isnan(r.sol(t)).all()
        mixed = r.sol([np.nan, 1.0])
    assert np.isnan(mixed[:, 0]).all() and np.array_equal(mixed[:, 1], r.sol(1.0))
    for bad in [np.zeros((2, 2)), "soon", 1j, [[1.0]], None]:
        with pytest.raises(g.InvalidParameterError, match="1-D array"):
            r.sol(bad)


@pytest.mark.parametrize("method", ["RK45", "DOP853"])
def test_sol_and_the_result_pickle_and_copy_to_the_same_numbers(method):
    import copy
    import pickle

    r = g.simulate(P, Q0, [1.0, 0.5, -0.8], (0, 1), method=method, dense_output=True,
                   t_eval=np.linspace(0, 1, 11))  # fmt: skip
    force = g.ForceDrivenBase(force=g.profiles.sine(0.5, 2.0))
    r8 = g.simulate(P, [0.3, 0.5, 0.2, 0.0], [0, 0, 0, 0.1], (0, 1), base=force,
                    method=method, dense_output=True)  # fmt: skip
    ts = np.linspace(-0.1, 1.1, 97)
    for res in (r, r8):
        assert res.sol is not None
        for other in (pickle.loads(pickle.dumps(res.sol)), copy.deepcopy(res.sol),
                      copy.copy(res.sol)):  # fmt: skip
            assert type(other) is type(res.sol) and other.method == method
            np.testing.assert_array_equal(other.ts, res.sol.ts)
            np.testing.assert_array_equal(other(ts), res.sol(ts))
            np.testing.assert_array_equal(other(0.37), res.sol(0.37))
        back = pickle.loads(pickle.dumps(res))
        assert type(back) is g.SimulationResult and back.method == method
        for name in ("t", "q", "qd", "qdd", "E", "F_cam", "R_C"):
            np.testing.assert_array_equal(getattr(back, name), getattr(res, name), err_msg=name)
        assert back.sol is not None
        np.testing.assert_array_equal(back.sol(ts), res.sol(ts))
        inside = ts[1:-1]
        np.testing.assert_array_equal(back.outputs_at(inside)["pc"], res.outputs_at(inside)["pc"])
    # Parts that do not make a solution are refused with a typed error.
    method_, dim, t, h, data = r.sol.__reduce__()[1][:5]
    Dense = type(r.sol)
    for args, match in [
        (("RK23", dim, t, h, data), "method"),
        ((method_, 5, t, h, data), "dim"),
        ((method_, dim, t[:-1], h, data), "boundaries"),
        ((method_, dim, t, h, data[:-1]), "coefficients"),
        ((method_, dim, t[[0, 2, 1, *range(3, t.size)]], h, data), "one direction"),
        ((method_, dim, t, h, np.where(np.arange(data.size) == 3, np.nan, data)), "finite"),
    ]:
        with pytest.raises(g.InvalidParameterError, match=match):
            Dense(*args)


def test_dense_output_without_t_eval_passes_through_every_step():
    r = g.simulate(P, Q0, QD0, (0, 1), method="DOP853", dense_output=True)
    np.testing.assert_allclose(r.sol(r.t), r.y, rtol=0, atol=1e-13)


def test_backward_dense_solution_picks_scipys_segments():
    r = g.simulate(P, Q0, QD0, (1.0, 0.0), dense_output=True, rtol=1e-9, atol=1e-12)
    assert r.sol.ts[0] == 1.0 and r.sol.ts[-1] == 0.0
    np.testing.assert_allclose(r.sol(r.t), r.y, rtol=0, atol=1e-13)


def test_outputs_at_equals_the_recorded_outputs():
    te = np.linspace(0, 1, 11)
    r = g.simulate(P, Q0, QD0, (0, 1), t_eval=te, dense_output=True, rtol=1e-10, atol=1e-12)
    o = r.outputs_at(te)
    for name in ("pc", "R_C", "F_cam", "E", "lock_index", "qdd", "w_C"):
        np.testing.assert_allclose(o[name], getattr(r, name), rtol=1e-9, atol=1e-9)
    one = r.outputs_at(0.55)
    assert one["pc"].shape == (1, 3)
    with pytest.raises(g.InvalidParameterError, match="dense_output=True"):
        g.simulate(P, Q0, QD0, (0, 1)).outputs_at(0.5)


def test_derived_outputs_are_computed_on_first_read_and_keep_their_values():
    r = g.simulate(P, Q0, QD0, (0, 1))
    assert r._cache is None
    _ = r.q, r.qd, r.qdd, r.y, r.t
    assert r._cache is None  # states do not compute the rest
    e = r.E
    assert r._cache is not None and r.E is e
    np.testing.assert_array_equal(r.E, r.T + r.V)
    np.testing.assert_array_equal(r.F_C, r.F_cam)
    assert r["pc"].shape == (r.t.size, 3)


def _phi_zero(t, y):
    return y[1]


def test_python_events_match_scipys_times(fun):
    tight = dict(rtol=1e-10, atol=1e-12)
    s = solve_ivp(fun, (0, 2), Y0, method="RK45", events=[_phi_zero], **tight)
    r = g.simulate(P, Q0, QD0, (0, 2), events=[_phi_zero], **tight)
    assert len(s.t_events[0]) >= 2
    np.testing.assert_allclose(r.t_events[0], s.t_events[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.y_events[0], s.y_events[0], rtol=0, atol=1e-8)
    assert np.max(np.abs(r.y_events[0][:, 1])) < 1e-12  # located to near machine precision


def test_built_in_events_equal_python_ones_and_terminal_counts():
    kw = dict(rtol=1e-10, atol=1e-12)
    py = g.simulate(P, Q0, QD0, (0, 2), events=_phi_zero, **kw)
    rs = g.simulate(P, Q0, QD0, (0, 2), events=ev.coordinate("phi", 0.0), **kw)
    np.testing.assert_array_equal(rs.t_events[0], py.t_events[0])

    def down(t, y):
        return y[1]

    down.terminal = 2  # type: ignore[attr-defined]
    down.direction = -1  # type: ignore[attr-defined]
    r = g.simulate(P, Q0, QD0, (0, 2), events=[down, ev.rate("phi", 0.0)], **kw)
    assert r.status == 1 and r.success and "termination event" in r.message
    assert len(r.t_events[0]) == 2 and r.t[-1] == r.t_events[0][-1]
    assert np.all(r.y_events[0][:, 4] < 0)  # falling through phi = 0
    assert np.all(r.t_events[1] <= r.t[-1])
    e_drop = g.simulate(P, Q0, QD0, (0, 2), events=[ev.lock_index(0.2, terminal=True)], **kw)
    assert e_drop.status == 1
    assert abs(abs(np.sin(e_drop.q[-1, 1])) - 0.2) < 1e-12


def test_camera_deviation_event_fires_at_the_angle():
    r = g.simulate(P, Q0, QD0, (0, 2), dense_output=True, rtol=1e-10, atol=1e-12,
                   events=ev.camera_deviation(0.3, terminal=True))  # fmt: skip
    assert r.status == 1
    d0, d1 = r.d[0], r.d[-1]
    assert abs(np.arccos(np.clip(d0 @ d1, -1, 1)) - 0.3) < 1e-9


def test_event_errors_are_typed_and_python_exceptions_pass_through():
    with pytest.raises(g.InvalidParameterError, match="terminal"):
        f = _phi_zero.__class__(_phi_zero.__code__, globals())
        f.terminal = -1  # type: ignore[attr-defined]
        g.simulate(P, Q0, QD0, (0, 1), events=f)

    def boom(t, y):
        raise RuntimeError("from the event")

    with pytest.raises(RuntimeError, match="from the event"):
        g.simulate(P, Q0, QD0, (0, 1), events=boom)
    with pytest.raises(g.InvalidParameterError, match="real number"):
        g.simulate(P, Q0, QD0, (0, 1), events=lambda t, y: "x")
    with pytest.raises(g.InvalidParameterError, match="coordinate"):
        g.simulate(P, Q0, QD0, (0, 1), events=ev.coordinate("x", 0.0))
    with pytest.raises(g.InvalidParameterError, match="method"):
        g.simulate(P, Q0, QD0, (0, 1), method="LSODA")


STOP = ev.JointStop("phi", lower=0.0, upper=0.8)


def test_elastic_joint_stop_conserves_energy_across_impacts():
    r = g.simulate(P, [0.3, 0.5, 0.2], [0, 3.0, 0], (0, 2), rtol=1e-10, atol=1e-12,
                   joint_stops=[STOP])  # fmt: skip
    assert r.success and len(r.impacts) >= 2
    assert np.all(r.q[:, 1] >= -1e-12) and np.all(r.q[:, 1] <= 0.8 + 1e-12)
    for i in r.impacts:
        assert i.joint == 1 and i.limit in (0.0, 0.8)
        assert i.rate_after == pytest.approx(-i.rate_before, rel=1e-12)
        assert abs(i.energy_lost) < 1e-12
    assert r.energy_drift < 1e-7


def test_inelastic_joint_stop_loses_the_reported_energy():
    stop = ev.JointStop("phi", lower=0.0, upper=0.8, restitution=0.5)
    r = g.simulate(P, [0.3, 0.5, 0.2], [0, 3.0, 0], (0, 1), rtol=1e-10, atol=1e-12,
                   dense_output=True, joint_stops=stop,
                   events=ev.joint_stop(0))  # fmt: skip
    assert r.success and r.impacts
    assert r.energy_lost > 0
    for i in r.impacts:
        assert i.rate_after == pytest.approx(-0.5 * i.rate_before, rel=1e-12)
    # Between impacts E is conserved; its total drop is the energy the impacts took.
    assert r.E[0] - r.E[-1] == pytest.approx(r.energy_lost, rel=1e-6)
    # The joint-stop event fires at each impact.
    np.testing.assert_allclose(r.t_events[0], [i.t for i in r.impacts], atol=1e-12)


@pytest.mark.parametrize("e", [0.3, 0.5, 1.0])
def test_an_impact_on_a_moving_handle_reports_the_energy_it_dissipates(e: float) -> None:
    """On a shaking handle the kinetic energy also changes by the work the handle's prescribed
    motion does through the contact; what the impact takes is its dissipation,
    (1 - e^2) rate^2 / (2 (M^-1)_jj) >= 0, the fall of T on a still handle."""
    from gimbal_rs import profiles

    base = g.PrescribedBase(px=profiles.sine(0.05, 3.0), pz=profiles.sine(0.04, 2.0),
                            pitch=profiles.sine(0.4, 1.3), yaw=profiles.sine(0.5, 0.9))  # fmt: skip
    stop = ev.JointStop("phi", lower=0.0, upper=0.8, restitution=e)
    r = g.simulate(P, [0.3, 0.5, 0.2], [1.0, 3.0, -1.0], (0, 0.5), base=base, rtol=1e-10,
                   atol=1e-12, joint_stops=stop)  # fmt: skip
    assert r.success and len(r.impacts) >= 2
    for i in r.impacts:
        k = int(np.searchsorted(r.t, i.t))
        assert r.t[k] == i.t  # the run reports the impact's state
        q = r.q[k].copy()
        q[1] = i.limit
        inv = np.linalg.inv(g.mass_matrix(P, q, t=i.t, base=base))
        want = 0.5 * (1 - e * e) * i.rate_before**2 / inv[1, 1]
        assert i.energy_lost >= 0.0
        assert i.energy_lost == pytest.approx(want, rel=1e-9, abs=1e-300)


def test_joint_stops_are_checked():
    # Its own numbers where the stop is made; the start state against it when a run starts.
    with pytest.raises(g.InvalidParameterError, match="lower < upper"):
        ev.JointStop("phi", 1.0, 0.0)
    with pytest.raises(g.InvalidParameterError, match="restitution"):
        ev.JointStop("phi", 0.0, 1.0, restitution=0.0)
    with pytest.raises(g.InvalidParameterError, match="outside"):
        g.simulate(P, Q0, QD0, (0, 1), joint_stops=[ev.JointStop("phi", 0.6, 1.0)])


def test_tables(tmp_path):
    r = g.simulate(P, Q0, QD0, (0, 1), t_eval=np.linspace(0, 1, 5))
    df = r.to_pandas()
    assert list(df.columns[:10]) == ["t", "rho", "phi", "psi", "rho_dot", "phi_dot", "psi_dot",
                                     "rho_ddot", "phi_ddot", "psi_ddot"]  # fmt: skip
    assert len(df) == 5 and "R_C_21" in df and "pc_z" in df and "E" in df
    np.testing.assert_array_equal(df["pc_z"], r.pc[:, 2])
    np.testing.assert_array_equal(df["R_C_21"], r.R_C[:, 2, 1])
    path = tmp_path / "run.csv"
    r.to_csv(path)
    back = np.genfromtxt(path, delimiter=",", names=True)
    assert back.dtype.names == tuple(df.columns)
    np.testing.assert_array_equal(back["phi"], r.q[:, 1])


def test_to_pandas_without_pandas_says_how_to_fix(monkeypatch):
    r = g.simulate(P, Q0, QD0, (0, 0.1))
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r'pip install "gimbal_rs\[mc\]"'):
        r.to_pandas()


def test_mass_and_forcing_is_both_in_one_call():
    m, f = g.mass_and_forcing(P, Q0, [0.1, -0.2, 0.3], t=0.5)
    np.testing.assert_array_equal(m, g.mass_matrix(P, Q0, t=0.5))
    np.testing.assert_array_equal(f, g.forcing(P, Q0, [0.1, -0.2, 0.3], t=0.5))


def test_scenario_files_take_the_method():
    from gimbal_rs import scenario

    text = 'name = "m"\n[time]\nt_end = 0.2\nn_out = 5\n[solver]\nmethod = "DOP853"\nrtol = 1e-9\n'
    sc = scenario.loads(text, source="m.toml")
    (v,) = sc.variants
    assert v.solver["method"] == "DOP853"
    (run,) = scenario.run_scenario(sc).runs
    assert run.result.method == "DOP853"
    with pytest.raises(scenario.ScenarioError, match="method"):
        scenario.loads(text.replace("DOP853", "LSODA"), source="m.toml")


def test_max_steps_caps_a_runs_attempts_over_its_segments_and_names_the_runs_limit():
    # A 1 kHz controller restarts the solver at every sample (5,000 one-step segments in 5 s):
    # max_steps=100 stops the run after 100 attempts in all, and says max_steps = 100.
    from gimbal_rs import control
    from gimbal_rs.studies import loader

    v = loader.load("stabilised").variants[0]
    kw = dict(base=v.base, motors=control.Motor(torque_limit=1.2), rtol=1e-6, atol=1e-9,
              controller=control.AttitudeController(kp=20.0, kd=0.5, target="follow",
                                                    rate=1000.0), max_steps=100)  # fmt: skip
    r = g.simulate(v.params, v.q0, [0, 0, 0], (0.0, 5.0), **kw)
    assert r.status == -1 and not r.success
    assert r.n_accepted + r.n_rejected == 100
    assert "max_steps = 100 step attempts" in r.message, r.message
    assert r.t[-1] < 0.2
    # The Monte Carlo lanes stop the same sample at the same attempt, with the same message.
    b = g.run_batch(v.params, [v.q0], t_end=5.0, **kw)
    assert b["status"][0] == -1 and b["message"][0] == r.message
    assert (b["nfev"][0], b["n_accepted"][0], b["n_rejected"][0]) == (
        r.nfev, r.n_accepted, r.n_rejected)
    # A limit reached inside a later segment (a torque step splits the run at t = 0.1) names
    # the run's max_steps too, not what was left of it for that segment.
    p = g.GimbalParams()
    kw = dict(torques=[g.profiles.step(0.1, 0.02), 0.0, 0.0], rtol=1e-9, atol=1e-12)
    full = g.simulate(p, [0.0, 0.3, 0.0], [0.0, 0.0, 0.0], (0.0, 5.0), **kw)
    first = g.simulate(p, [0.0, 0.3, 0.0], [0.0, 0.0, 0.0], (0.0, 0.1), **kw)
    limit = full.n_accepted + full.n_rejected - 5
    assert first.n_accepted + first.n_rejected + 5 < limit
    r = g.simulate(p, [0.0, 0.3, 0.0], [0.0, 0.0, 0.0], (0.0, 5.0), max_steps=limit, **kw)
    assert r.status == -1 and r.n_accepted + r.n_rejected == limit
    assert f"max_steps = {limit} step attempts" in r.message, r.message


@pytest.mark.parametrize("method", ["RK45", "DOP853"])
def test_a_zero_length_runs_dense_solution_holds_its_start_state_like_scipys(method):
    y0 = [0.0, 0.3, 0.0, 0.0, 0.0, 0.0]
    r = g.simulate(P, y0[:3], y0[3:], (0.0, 0.0), dense_output=True, method=method)
    want = solve_ivp(lambda t, y: -y, (0.0, 0.0), y0, method=method, dense_output=True).sol
    assert r.sol.n_segments == want.n_segments == 1
    np.testing.assert_array_equal(r.sol.ts, want.ts)
    for t in (0.0, 1.0, -2.5):
        np.testing.assert_array_equal(r.sol(t), want(t))
