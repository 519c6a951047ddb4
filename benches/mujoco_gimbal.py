"""The gimbal of docs/MODEL.md in MuJoCo (MJCF): three hinge joints in a chain, each body's mass
and inertia tensor at its centre of mass, gravity along -z; for the benchmark at matched accuracy.

Only a fixed, level handle is modelled (the benchmark's balanced release): motor 1 turns with the
handle and, like the handle, does not move, so it is left out (it only shifts the potential
energy). MuJoCo's hinge angles and rates are docs/MODEL.md's rho, phi, psi and their rates
relative to the parent body, so ``qpos``/``qvel`` compare one to one with ``q``/``qd``.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

import gimbal_rs as g


def _inertia(i: NDArray[np.float64]) -> str:
    """MJCF's fullinertia: ixx iyy izz ixy ixz iyz."""
    return " ".join(f"{v:.17g}" for v in (i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]))


def mjcf(p: g.GimbalParams, dt: float, integrator: str = "RK4") -> str:
    """The MJCF text of ``p`` (inertia tensors required: MuJoCo refuses massless rotations)."""
    c = np.asarray(p.camera_offset)
    v = lambda *xs: " ".join(f"{x:.17g}" for x in xs)  # noqa: E731
    return f"""
<mujoco model="gimbal_rs">
  <option timestep="{dt:.17g}" integrator="{integrator}" gravity="0 0 {-p.g:.17g}">
    <flag contact="disable" constraint="disable" frictionloss="disable" limit="disable"/>
  </option>
  <worldbody>
    <body name="A" pos="0 0 {p.h0:.17g}">
      <joint name="rho" type="hinge" axis="0 0 1" pos="0 0 0"/>
      <inertial pos="{v(p.L1a, 0, p.L1b)}" mass="{p.m2:.17g}" fullinertia="{_inertia(p.I2)}"/>
      <body name="B" pos="{v(p.L1a, 0, p.L1b)}">
        <joint name="phi" type="hinge" axis="1 0 0" pos="0 0 0"/>
        <inertial pos="{v(-p.L2a, 0, -p.L2b)}" mass="{p.m3:.17g}" fullinertia="{_inertia(p.I3)}"/>
        <body name="C" pos="{v(-p.L2a, 0, -p.L2b)}">
          <joint name="psi" type="hinge" axis="0 0 1" pos="0 0 0"/>
          <inertial pos="{v(*c)}" mass="{p.mc:.17g}" fullinertia="{_inertia(p.Ic)}"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def model(p: g.GimbalParams, dt: float, integrator: str = "RK4"):  # noqa: ANN201
    """The compiled ``mujoco.MjModel`` and a fresh ``MjData``."""
    import mujoco

    m = mujoco.MjModel.from_xml_string(mjcf(p, dt, integrator))
    return m, mujoco.MjData(m)


def release(p: g.GimbalParams, q0, qd0, t_end: float, dt: float, integrator: str = "RK4"
            ) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:  # fmt: skip
    """Step from (q0, qd0) to ``t_end`` at ``dt``: (final q, final qd, wall seconds of the loop).

    ``t_end / dt`` must be a whole number of steps."""
    m, d = model(p, dt, integrator)
    n = round(t_end / dt)
    if abs(n * dt - t_end) > 1e-9 * t_end:
        raise ValueError(f"t_end = {t_end} is not a whole number of steps of {dt}")
    t0 = time.perf_counter()
    q, qd = steps(m, d, q0, qd0, n)
    return q, qd, time.perf_counter() - t0


def steps(m, d, q0, qd0, n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # noqa: ANN001
    """Reset a compiled model's data to (q0, qd0) at t = 0 and take ``n`` steps: the final q and
    qd. (What a user of a compiled model pays per run; compiling the MJCF is not included.)"""
    import mujoco

    mujoco.mj_resetData(m, d)
    d.qpos[:] = q0
    d.qvel[:] = qd0
    step = mujoco.mj_step
    for _ in range(n):
        step(m, d)
    return d.qpos.copy(), d.qvel.copy()


def trajectory(p: g.GimbalParams, q0, qd0, t_eval: NDArray[np.float64], dt: float
               ) -> NDArray[np.float64]:  # fmt: skip
    """q (len(t_eval), 3) at output times that are whole multiples of dt."""
    import mujoco

    m, d = model(p, dt)
    d.qpos[:] = q0
    d.qvel[:] = qd0
    mujoco.mj_forward(m, d)
    out = np.empty((len(t_eval), 3))
    k = 0
    for i, te in enumerate(t_eval):
        target = round(te / dt)
        while k < target:
            mujoco.mj_step(m, d)
            k += 1
        out[i] = d.qpos
    return out
