"""gimbal_rs against MuJoCo at matched accuracy (issue 10): the balanced gimbal released with
rates (a regular, non-chaotic motion), 5 s on a fixed level handle; wall time per simulated
second for an error of 1e-6 and of 1e-9 rad at 5 s, MuJoCo's RK4 at the step that reaches it
and gimbal_rs's RK45 and DOP853 at the tolerance that reaches it (atol = rtol / 1000).

The error is max |q(5 s) - truth| over rho, phi, psi; the truth is DOP853 at rtol 1e-13 (it
agrees with RK45 at rtol 1e-13 to ~2e-12). MuJoCo's model is compiled once and each run resets
its data and calls ``mj_step`` per step from Python, as a user would (gimbal_rs's time includes
building its model from the parameters); ``python benches/test_bench_mujoco.py`` prints the
table.
"""

from __future__ import annotations

import functools
import time

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs.simulate import MIN_RTOL

mujoco = pytest.importorskip("mujoco")

import mujoco_gimbal as mg  # noqa: E402

P = g.GimbalParams.balanced()
Q0 = np.array([0.3, 0.5, 0.2])
QD0 = np.array([1.0, 0.5, -0.8])
T_END = 5.0
TARGETS = (1e-6, 1e-9)
#: MuJoCo step counts over 5 s tried (dt = 5 / n), and gimbal_rs tolerances tried.
STEPS = [int(round(250 * 2 ** (k / 4))) for k in range(0, 29)]
# Down to the integrator's floor (an rtol below it runs at the floor, with a ToleranceWarning).
RTOLS = [r for r in (10.0 ** (-k / 4) for k in range(20, 56)) if r >= MIN_RTOL]


@functools.cache
def truth() -> np.ndarray:
    r = g.simulate(P, Q0, QD0, (0, T_END), t_eval=[T_END], rtol=1e-13, atol=1e-15,
                   method="DOP853")  # fmt: skip
    return r.q[-1]


def gimbal_error(rtol: float, method: str) -> tuple[float, int]:
    r = g.simulate(P, Q0, QD0, (0, T_END), t_eval=[T_END], rtol=rtol, atol=rtol * 1e-3,
                   method=method)  # fmt: skip
    return float(np.max(np.abs(r.q[-1] - truth()))), r.nfev


@functools.cache
def matched(target: float) -> dict[str, tuple[float, float]]:
    """Per tool, (setting, error) for the loosest setting that reaches ``target``: the step dt
    of MuJoCo, the rtol of gimbal_rs. Settings are scanned from coarse to fine and the first
    one whose error and whose next finer neighbour's error are both within the target wins (so
    a lucky cancellation does not pick too coarse a setting)."""
    out: dict[str, tuple[float, float]] = {}
    errs = [float(np.max(np.abs(mg.release(P, Q0, QD0, T_END, T_END / n)[0] - truth())))
            for n in STEPS]  # fmt: skip
    i = next(i for i in range(len(STEPS) - 1) if errs[i] <= target and errs[i + 1] <= target)
    out["mujoco_rk4"] = (T_END / STEPS[i], errs[i])
    for m in ("RK45", "DOP853"):
        e = [gimbal_error(r, m)[0] for r in RTOLS]
        i = next(i for i in range(len(RTOLS) - 1) if e[i] <= target and e[i + 1] <= target)
        out[m] = (RTOLS[i], e[i])
    return out


@functools.cache
def _compiled(dt: float):  # noqa: ANN202
    return mg.model(P, dt)


def _run(tool: str, setting: float) -> None:
    if tool == "mujoco_rk4":
        m, d = _compiled(setting)  # compiled once, as a user would; each run resets and steps
        mg.steps(m, d, Q0, QD0, round(T_END / setting))
    else:
        g.simulate(P, Q0, QD0, (0, T_END), t_eval=[T_END], rtol=setting, atol=setting * 1e-3,
                   method=tool)  # fmt: skip


@pytest.mark.benchmark(group="mujoco")
@pytest.mark.parametrize("target", TARGETS)
@pytest.mark.parametrize("tool", ["mujoco_rk4", "RK45", "DOP853"])
def test_matched_accuracy(benchmark, tool, target):
    setting, err = matched(target)[tool]
    benchmark.extra_info.update(setting=setting, error=err, target=target)
    benchmark.pedantic(_run, args=(tool, setting), rounds=5, iterations=1, warmup_rounds=1)
    assert err <= target


def table() -> str:
    """The markdown table: per target, each tool's setting, error, evaluations/steps and wall
    time per simulated second (best of 5)."""
    rows = ["| target (rad) | tool | setting | error at 5 s (rad) | ms per simulated s |",
            "| --- | --- | --- | --- | --- |"]  # fmt: skip
    for target in TARGETS:
        best = {}
        for tool, (setting, err) in matched(target).items():
            ts = []
            for _ in range(5):
                t0 = time.perf_counter()
                _run(tool, setting)
                ts.append(time.perf_counter() - t0)
            best[tool] = min(ts) / T_END * 1e3
            what = f"dt = {setting:.3g} s" if tool == "mujoco_rk4" else f"rtol = {setting:.2g}"
            rows.append(f"| {target:g} | {tool} | {what} | {err:.2g} | {best[tool]:.3f} |")
        ratio = best["mujoco_rk4"] / best["DOP853"]
        rows.append(f"| {target:g} | MuJoCo / DOP853 | | | {ratio:.1f}x |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(table())
