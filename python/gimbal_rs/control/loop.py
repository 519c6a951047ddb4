"""Loop analysis of the powered gimbal (issue 25): the firmware's loop linearised about a pose,
its stability margins, frequency responses, vibration isolation and step response.

:func:`analyze` builds the loop the core runs (docs/MODEL.md, "Motors and controllers"):

* the plant: the gimbal linearised about the pose ``q`` with the handle held still (the core's
  exact dual-number :func:`gimbal_rs.linearize`), with the motors: the armature added to M's
  diagonal, viscous friction and the smoothed Coulomb friction's slope at rest
  (``coulomb / coulomb_width``) in the damping. The torque constant and winding resistance do not
  enter the dynamics (commands are torques); the torque limit is assumed not reached. The
  handle's small rotation enters through gravity's direction and the handle's angular
  acceleration (central differences of the core's forcing; its rate enters only in products of
  rates, zero at rest). A compliant motor (``Motor(stiffness=...)``) puts its rotor in the
  plant's state, ``(dq, dqd, dtheta, dtheta_dot)`` with a rotor pair per compliant joint: its
  armature and friction on the rotor, the spring between rotor and link (docs/MODEL.md,
  "Compliant joints"), the command entering at the rotor; the encoders read the links or the
  rotors as each motor says, the IMU the camera;
* the controller exactly as the core evaluates it: the joint PID on the encoders, or the attitude
  law on the camera's IMU (the rotation-vector error, ``kp e + ki I + kd (w_T - w_C)`` mapped to
  the joints by the transpose of the camera's angular-velocity Jacobian, the follow filter), the
  feed-forward (gravity or computed torque, from the measured state), sampled at ``rate`` with
  zero-order hold, the integrator advanced before the command, and the one-sample ``delay``;
  ``rate=None`` gives the continuous-time loop the core integrates then;
* the attitude law's signal chain as the core designs it (``_core.chain_coefficients``): the
  gyro low-pass and notches on the gyro's reading, the D-term low-pass on the rate error, each
  a discrete transfer function in series where it sits (the same on the three axes, so their
  world components filter as the camera-axis ones the core filters); gains per camera axis as
  the world matrices ``sum_k g_k c_k c_k^T`` (c_k the camera axes of pitch, roll, yaw); the
  follow shaping by its slope at rest (a deadband holds the target still, the expo scales its
  step by ``1 - expo``; the speed limit is not reached by a small signal). The anti-windup and
  the slew limit do not act on a small signal either (no motor saturates; the command's step
  stays within the limit);
* the command path's filters as discrete transfer functions per axis, in series with the law's
  output.

The loop is broken at the law's output: for :class:`AttitudeController` the world-frame torque
vector (axes world x, y, z), for :class:`JointPID` the joint commands (rho, phi, psi). The
feed-forward is part of the plant side (it is not scaled with the gains). ``L`` is the loop
gain there, ``S = (I + L)^-1`` and ``T = I - S``.

python-control (the ``control`` extra: ``pip install "gimbal_rs[control]"``) supplies the
step-response metrics and the figures' cross-checks; the margins are computed here from the
closed loop's eigenvalues, vectorised so that one :func:`analyze` takes a few milliseconds.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._validate import array
from ..base import Base, FixedBase, ForceDrivenBase, PrescribedBase, _rx, _ry, _rz
from ..errors import InvalidParameterError, optional
from ..params import GimbalParams
from ..profiles import constant, polynomial
from ..simulate import _check_base, _check_params, mass_and_forcing
from . import AttitudeController, Controller, CustomController, JointPID, Motor, control_spec

__all__ = [
    "analyze",
    "LoopAnalysis",
    "AxisMargins",
    "FrequencyResponse",
    "StepMetrics",
    "bode_figure",
    "nyquist_figure",
]

# (numpy's linear algebra returns floating[Any] and complexfloating[Any, Any] arrays)
FloatArray = NDArray[Any]
ComplexArray = NDArray[Any]

#: A closed-loop pole counts as unstable beyond this growth per sample (|z| > 1 + tol) or per
#: second times the sample period (Re s > tol / dt; continuous loops: per second): a neutral mode
#: nothing feeds back (rho's and psi's difference at gimbal lock) sits at |z| = 1 to rounding.
STABILITY_TOL = 1e-7
#: Largest gain scale searched for the gain margin (160 dB); beyond it the margin is infinite.
MAX_SCALE = 1e8
#: Frequency points per decade of the grid on which margins are located before refinement.
GRID_PER_DECADE = 50
_REL = 1e-10  # the refinement's relative tolerance (scale, phase, frequency)

_WORLD_AXES = ("x", "y", "z")
_JOINTS = ("rho", "phi", "psi")


def _ct() -> Any:
    """python-control, or a MissingDependencyError that says how to install it."""
    return optional("control", "gimbal_rs.control.analyze")


# --------------------------------------------------------------------------------------------
# The plant: the gimbal with its motors about a pose, the handle held still
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Plant:
    """d/dt x = A x + B u + L M^-1 (G theta_H + D alpha_H) (continuous), the plant's state x
    = (dq, dqd, dtheta, dtheta_dot): the links', then the rotors' of the compliant joints (none
    without; docs/MODEL.md, "Compliant joints"), L the links' acceleration rows."""

    q: FloatArray
    M: FloatArray  # the links' inertia, with the armature of the rigid joints
    K: FloatArray  # d f / d q at rest (gravity's stiffness; no spring)
    C: FloatArray  # d f / d qd (joint damping, the rigid motors' viscous and Coulomb slope)
    G: FloatArray  # d f / d theta_H (world), the handle's rotation turning gravity
    D: FloatArray  # d f / d alpha_H (world), the handle's angular acceleration
    tau0: FloatArray  # the torques that hold the pose against gravity
    J: FloatArray  # columns: the motor axes in the world (z_H, x_A, z_B)
    R_C: FloatArray  # the camera's orientation at the pose
    heading: FloatArray  # d psi_H / d theta_H (the handle heading's change per rotation)
    limit: FloatArray  # the motors' torque limits
    compliant: tuple[int, ...] = ()  # the compliant joints, in order
    stiffness: FloatArray = field(default_factory=lambda: np.zeros(3))  # K (0: rigid)
    spring_damping: FloatArray = field(default_factory=lambda: np.zeros(3))  # c (0: rigid)
    rotor_inertia: FloatArray = field(default_factory=lambda: np.zeros(3))  # J of the rotors
    rotor_damping: FloatArray = field(default_factory=lambda: np.zeros(3))  # their friction
    rotor_encoder: tuple[bool, ...] = (False, False, False)  # encoders reading a rotor

    @property
    def nx(self) -> int:
        """The plant's states: 6, and two per compliant joint."""
        return 6 + 2 * len(self.compliant)

    @property
    def P(self) -> FloatArray:
        """(nc, 3) picks the compliant joints from the three."""
        return np.eye(3)[list(self.compliant)]

    @property
    def L(self) -> FloatArray:
        """(nx, 3) the links' acceleration rows."""
        out = np.zeros((self.nx, 3))
        out[3:6] = np.eye(3)
        return out

    def encoders(self) -> tuple[FloatArray, FloatArray]:
        """(3, nx) each: what the encoders read of the state (a joint's link angle and rate,
        or its compliant rotor's where its encoder reads the rotor)."""
        nc = len(self.compliant)
        eq, eqd = np.zeros((3, self.nx)), np.zeros((3, self.nx))
        eq[:, :3], eqd[:, 3:6] = np.eye(3), np.eye(3)
        for r, j in enumerate(self.compliant):
            if self.rotor_encoder[j]:
                eq[j, j], eqd[j, 3 + j] = 0.0, 0.0
                eq[j, 6 + r], eqd[j, 6 + nc + r] = 1.0, 1.0
        return eq, eqd

    @property
    def A(self) -> FloatArray:
        minv = np.linalg.inv(self.M)
        ks, cs = np.diag(self.stiffness), np.diag(self.spring_damping)
        links = np.block([[np.zeros((3, 3)), np.eye(3)],
                          [minv @ (self.K - ks), minv @ (self.C - cs)]])  # fmt: skip
        if not self.compliant:
            return links  # type: ignore[no-any-return]
        p, nc = self.P, len(self.compliant)
        jinv = np.diag(1.0 / (p @ self.rotor_inertia))
        out = np.zeros((self.nx, self.nx))
        out[:6, :6] = links
        # The springs pull the links towards their rotors, and the rotors towards their links.
        out[3:6, 6:6 + nc] = minv @ ks @ p.T
        out[3:6, 6 + nc:] = minv @ cs @ p.T
        out[6:6 + nc, 6 + nc:] = np.eye(nc)
        out[6 + nc:, :3] = jinv @ p @ ks
        out[6 + nc:, 3:6] = jinv @ p @ cs
        out[6 + nc:, 6:6 + nc] = -jinv @ p @ ks @ p.T
        out[6 + nc:, 6 + nc:] = -jinv @ (np.diag(p @ self.rotor_damping) + p @ cs @ p.T)
        return out

    @property
    def B(self) -> FloatArray:
        """The motors' commands enter at the links of the rigid joints and at the compliant
        joints' rotors."""
        rigid = np.eye(3)
        rigid[list(self.compliant), list(self.compliant)] = 0.0
        links = np.vstack([np.zeros((3, 3)), np.linalg.inv(self.M) @ rigid])
        if not self.compliant:
            return links  # type: ignore[no-any-return]
        p, nc = self.P, len(self.compliant)
        rotors = np.vstack([np.zeros((nc, 3)), np.diag(1.0 / (p @ self.rotor_inertia)) @ p])
        return np.vstack([links, rotors])


def _euler_rates(roll: float, pitch: float, yaw: float) -> FloatArray:
    """The world angular velocity per rate of roll, pitch and yaw (R_H = Rz Ry Rx)."""
    rz = _rz(np.array(yaw))
    return np.column_stack([rz @ _ry(np.array(pitch)) @ [1.0, 0.0, 0.0], rz @ [0.0, 1.0, 0.0],
                            [0.0, 0.0, 1.0]])  # fmt: skip


def _still_channels(base: Base) -> dict[str, float]:
    """The handle's pose at t = 0 as the channels of a PrescribedBase held there."""
    if isinstance(base, ForceDrivenBase):
        raise InvalidParameterError(
            "analyze: a force-driven base slides freely and has no rest pose to linearise "
            "about; give a FixedBase or a PrescribedBase (held still in its pose at t = 0)"
        )
    if isinstance(base, FixedBase):
        return {"pitch": float(base.theta)}
    assert isinstance(base, PrescribedBase)
    return {c: float(p(0.0)) for c, p in base.channels.items()}


def _motors(motors: object) -> list[Motor]:
    """The three joints' motors (a joint without one gets the command as it is: the core's
    default motor), after the one check of ``motors=`` (:func:`control_spec`)."""
    if motors is None:
        return [Motor()] * 3
    control_spec(motors, None)
    ms = [motors] * 3 if isinstance(motors, Motor) else list(motors)  # type: ignore[call-overload]
    return [Motor() if m is None else m for m in ms]


def _plant(params: GimbalParams, motors: list[Motor], q: FloatArray, base: Base) -> _Plant:
    ch = _still_channels(base)
    still = PrescribedBase(**ch)  # type: ignore[arg-type]
    p = params.to_array()
    zero = np.zeros(3)
    # The public function once (its checks of q), then the core directly.
    m, f = mass_and_forcing(params, q, zero, base=still)
    tau0 = -f
    a, _, _ = _core.linearize(p, still.spec(), q, zero, 0.0, [float(x) for x in tau0])
    k_q, c_q = m @ a[3:, :3], m @ a[3:, 3:]

    e0 = np.array([ch.get("roll", 0.0), ch.get("pitch", 0.0), ch.get("yaw", 0.0)])
    rates = _euler_rates(*e0)
    if abs(np.linalg.det(rates)) < 1e-6:
        raise InvalidParameterError(
            f"analyze: the handle's pitch is {math.degrees(e0[1]):.6g} deg, where its roll and "
            "yaw axes coincide and its rotation about world axes has no roll-pitch-yaw form; "
            "linearise about a handle pitched less than 90 deg"
        )
    spec = still.spec()
    first = [c for c, _ in still.channels.items()].index("roll")

    def forcing(euler: FloatArray, acc: FloatArray) -> FloatArray:
        chans = list(spec[1])
        for i in range(3):
            e = float(euler[i])
            chans[first + i] = (polynomial(e, 0.0, 0.5 * float(acc[i])) if acc[i] else
                                constant(e)).spec()  # fmt: skip
        return _core.mass_and_forcing(p, (spec[0], chans), q, zero, 0.0)[1]

    # At rest f is gravity's generalized force, linear in gravity's direction in the handle's
    # frame: f = F g_H. Three handle orientations that put world-down along the handle's x, y
    # and z give F; a small world rotation theta of the handle turns g_H by R_H0^T (g x theta).
    f_h = np.column_stack([forcing(np.array(e), zero) for e in
                           ((0.0, math.pi / 2, 0.0), (-math.pi / 2, 0.0, 0.0),
                            (math.pi, 0.0, 0.0))]) / params.g  # fmt: skip
    r_h = _rz(np.array(e0[2])) @ _ry(np.array(e0[1])) @ _rx(np.array(e0[0]))
    gw = np.array([0.0, 0.0, -params.g])
    cross = np.array([[0.0, -gw[2], gw[1]], [gw[2], 0.0, -gw[0]], [-gw[1], gw[0], 0.0]])
    g_theta = f_h @ r_h.T @ cross
    # f is affine in the handle's angular acceleration: one difference each is exact.
    d_e = np.column_stack([forcing(e0, np.eye(3)[i]) - f for i in range(3)])

    arm = np.array([mo.armature for mo in motors])
    damp = np.array([mo.viscous + mo.coulomb / mo.coulomb_width for mo in motors])
    # A compliant joint's motor (its rotor inertia and friction) is on its rotor, not its link.
    soft = np.array([mo.compliant for mo in motors])
    comp = tuple(int(j) for j in np.flatnonzero(soft))
    stiff = np.array([mo.stiffness if mo.stiffness is not None else 0.0 for mo in motors])
    sdamp = np.array([mo.stiffness_damping for mo in motors])
    r_a = r_h @ _rz(np.array(q[0]))
    r_b = r_a @ _rx(np.array(q[1]))
    r_c = r_b @ _rz(np.array(q[2]))
    jw = np.column_stack([r_h[:, 2], r_a[:, 0], r_b[:, 2]])
    x_h = r_h[:, 0]
    rho2 = x_h[0] ** 2 + x_h[1] ** 2
    heading = np.array([-x_h[0] * x_h[2], -x_h[1] * x_h[2], rho2]) / rho2
    return _Plant(q=q, M=m + np.diag(np.where(soft, 0.0, arm)), K=k_q,
                  C=c_q - np.diag(np.where(soft, 0.0, damp)), G=g_theta,
                  D=d_e @ np.linalg.inv(rates), tau0=tau0, J=jw, R_C=r_c, heading=heading,
                  limit=np.array([mo.torque_limit for mo in motors]), compliant=comp,
                  stiffness=np.where(soft, stiff, 0.0), spring_damping=np.where(soft, sdamp, 0.0),
                  rotor_inertia=np.where(soft, arm, 0.0), rotor_damping=np.where(soft, damp, 0.0),
                  rotor_encoder=tuple(mo.encoder == "rotor" for mo in motors))  # fmt: skip


# --------------------------------------------------------------------------------------------
# The loop: plant, law, feed-forward, hold, delay and the command filters as one state space
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Loop:
    """The loop broken at the law's output w (3 channels), with the exogenous inputs.

    Sampled (dt > 0): ``X[n+1] = A X[n] + B w[n] + ...``; continuous (dt = 0): ``X' = ...``.
    The law's output ``z = C X + Dr r + Dd d``; closed, ``w = z``. Exogenous: ``r`` the
    setpoint (3), ``d`` the handle's rotation (3, world), with its rate ``Bw`` and acceleration
    ``Ba`` columns, and ``tq`` a joint-torque disturbance (3, at the plant input).
    """

    dt: float
    A: FloatArray
    B: FloatArray
    C: FloatArray
    Br: FloatArray
    Bd: FloatArray
    Bw: FloatArray
    Ba: FloatArray
    Bt: FloatArray
    Dr: FloatArray
    Dd: FloatArray
    Dw: FloatArray
    # Rows of X (and inputs) that give the applied command u and its handle terms.
    Cu: FloatArray
    Du: FloatArray  # d u / d w (no delay: J^T or I; delay: 0)
    Dud: FloatArray
    Duw: FloatArray
    Dua: FloatArray
    plant: _Plant
    channels: int = 3
    modal: tuple[ComplexArray, ...] | None = None

    @property
    def n(self) -> int:
        return self.A.shape[0]


def _law_gains(controller: Controller,
               plant: _Plant) -> tuple[FloatArray, FloatArray, FloatArray]:  # fmt: skip
    """kp, ki, kd per axis (joints, or world axes: (3,)), or, for an attitude law with gains
    per camera axis, as world matrices ``sum_k g_k c_k c_k^T`` (3, 3), c_k the camera axes of
    pitch, roll and yaw (y_C, x_C, z_C)."""
    if isinstance(controller, JointPID):
        return (np.array(controller.kp, dtype=float), np.array(controller.ki, dtype=float),
                np.array(controller.kd, dtype=float))  # fmt: skip
    assert isinstance(controller, AttitudeController)
    g = [controller.gains(n) for n in ("kp", "ki", "kd")]
    if all(x[0] == x[1] == x[2] for x in g):
        return (np.full(3, g[0][0]), np.full(3, g[1][0]), np.full(3, g[2][0]))
    cols = plant.R_C[:, [1, 0, 2]]
    mats = [cols @ np.diag(np.array(x, dtype=float)) @ cols.T for x in g]
    return (mats[0], mats[1], mats[2])


def _cross_matrix(v: FloatArray) -> FloatArray:
    """``[v x]``: the matrix of the cross product with v."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _present(k: FloatArray) -> FloatArray:
    """Per axis, whether a gain of :func:`_law_gains` acts there (its row of a matrix)."""
    return k != 0.0 if k.ndim == 1 else np.any(k != 0.0, axis=1)  # type: ignore[no-any-return]


def _times(k: FloatArray, x: FloatArray) -> FloatArray:
    """A gain of :func:`_law_gains` applied to the rows of x."""
    return k[:, None] * x if k.ndim == 1 else k @ x  # type: ignore[no-any-return]


def _rotation_angle(a: FloatArray, b: FloatArray) -> float:
    rel = a.T @ b
    s = 0.5 * np.linalg.norm([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    return float(math.atan2(s, (np.trace(rel) - 1.0) / 2.0))


def _target_check(controller: Controller, plant: _Plant) -> FloatArray:
    """The error's projection (I, or the plane across the lens for "point"), after checking
    that the controller's target is the pose's own (the loop rests there)."""
    tol = 1e-6
    if isinstance(controller, JointPID):
        ref = np.array([float(r(0.0)) for r in controller.reference])  # type: ignore[operator, union-attr]
        bad = np.abs(ref - plant.q)
        if np.any(bad > tol):
            raise InvalidParameterError(
                f"analyze: the JointPID's reference at t = 0 is {ref.tolist()} rad but the pose "
                f"is q = {plant.q.tolist()}: the loop does not rest at q; analyse about the "
                "reference (q = its value) or give a reference equal to q"
            )
        return np.eye(3)
    assert isinstance(controller, AttitudeController)
    if controller.target == "hold" and controller.orientation is not None:
        ang = _rotation_angle(np.asarray(controller.orientation), plant.R_C)
        if ang > tol:
            raise InvalidParameterError(
                f"analyze: the hold target is {math.degrees(ang):.6g} deg from the camera's "
                "orientation at q: the loop does not rest at q; give the pose that holds the "
                "target (gimbal_rs.camera_angles) or drop orientation (hold the pose's own)"
            )
    if controller.target == "point":
        d = np.array([float(p(0.0)) for p in controller.direction])  # type: ignore[operator, union-attr]
        lens = plant.R_C[:, 0]
        ang = float(np.arccos(np.clip(d @ lens / np.linalg.norm(d), -1.0, 1.0)))
        if ang > tol:
            raise InvalidParameterError(
                f"analyze: the pointing direction at t = 0 is {math.degrees(ang):.6g} deg from "
                "the lens at q: the loop does not rest at q; give the pose that points the lens "
                "there (gimbal_rs.pointing_angles)"
            )
        return np.eye(3) - np.outer(lens, lens)
    return np.eye(3)


def _holding(controller: Controller, plant: _Plant, ki: FloatArray) -> FloatArray:
    """The world torque T0 the attitude law's integrators hold at rest (zero when the
    feed-forward holds the pose, or for a joint PID, whose torque does not turn with q);
    raises when nothing in the loop holds the pose or its motor cannot."""
    scale = max(1.0, float(np.max(np.abs(plant.tau0))))
    lim = plant.limit
    if np.any(np.abs(plant.tau0) >= lim):
        j = int(np.argmax(np.abs(plant.tau0) / lim))
        raise InvalidParameterError(
            f"analyze: holding the pose takes {abs(plant.tau0[j]):.6g} N m on {_JOINTS[j]}, "
            f"beyond its motor's limit {lim[j]:.6g} N m: the motor saturates; give a stronger "
            "motor, a better balance, or another pose"
        )
    # Both feed-forwards give the holding torque at rest (gravity's, or -f with f gravity's).
    need = plant.tau0 if controller.feedforward == "none" else np.zeros(3)
    loaded = np.abs(need) > 1e-9 * scale
    if not np.any(loaded):
        return np.zeros(3)
    held = _present(ki)[loaded] if isinstance(controller, JointPID) else _present(ki)
    if not np.all(held) or (ki.ndim == 2 and np.linalg.matrix_rank(ki) < 3):
        raise InvalidParameterError(
            f"analyze: the pose needs {np.round(plant.tau0, 9).tolist()} N m against gravity, "
            "which this controller does not supply (no feed-forward, no integral action there), "
            "so its loop rests off q; give feedforward='gravity' or 'computed_torque', or "
            "ki > 0, or analyse a balanced design"
        )
    if isinstance(controller, JointPID):
        return np.zeros(3)
    t0, *_ = np.linalg.lstsq(plant.J.T, need, rcond=None)
    if np.max(np.abs(plant.J.T @ t0 - need)) > 1e-9 * scale:
        raise InvalidParameterError(
            "analyze: at this pose (gimbal lock) no world torque of the attitude law gives the "
            f"holding torques {np.round(need, 9).tolist()} N m; give feedforward='gravity' or "
            "another pose"
        )
    return t0  # type: ignore[no-any-return]


def _finite(what: str, *arrays: FloatArray) -> None:
    """Refuse a loop that overflows double precision (a gain or a motor number far beyond
    physical values): its margins, poles and responses would be NaN."""
    if not all(np.all(np.isfinite(x)) for x in arrays):
        raise InvalidParameterError(
            f"analyze: {what} overflow double precision (not finite): a gain (kp, ki, kd) or a "
            "motor number (armature, viscous, the slope coulomb / coulomb_width at rest) is far "
            "beyond physical values; bring it to the range of a real gimbal"
        )


def _nilpotent_exp(x: FloatArray) -> FloatArray | None:
    """exp(x) as its finite series where x is nilpotent (x^k = 0 for some k <= its size: the
    rigid body's hold, a plant without stiffness or damping), exact; None where it is not."""
    e = term = np.eye(len(x))
    for k in range(1, len(x) + 1):
        term = term @ x / k
        if not np.all(np.isfinite(term)):
            return term  # an overflow: refused by the caller
        if not term.any():
            return e
        e = e + term
    return None


def _zoh(a: FloatArray, b: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """Zero-order hold: (Phi, Gamma) from one exponential of [[A, B], [0, 0]] dt (what
    python-control's ``sample_system(..., 'zoh')`` computes, without its object overhead): the
    one model of the hold in the package (:func:`gimbal_rs.control.rate_warning` samples the
    rigid body by it, whose nilpotent block's exponential is its finite series, without
    scipy)."""
    n, m = b.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n], blk[:n, n:] = a, b
    with np.errstate(all="ignore"):  # an overflow is refused below, with its cause
        e = _nilpotent_exp(blk * dt)
        if e is None:
            from scipy.linalg import expm

            e = expm(blk * dt)
    if not np.all(np.isfinite(e)):
        raise InvalidParameterError(
            f"analyze: the loop sampled at the control period 1/rate = {dt:g} s overflows double "
            "precision (the motors-on plant grows beyond 1e308 within one period): raise the "
            "control rate, or bring the motor's viscous and Coulomb numbers (the slope "
            "coulomb / coulomb_width at rest) to physical values"
        )
    return e[:n, :n], e[:n, n:]


def _build(
    params: GimbalParams,
    motors: object,
    controller: object,
    q: ArrayLike,
    base: Base | None,
    filters: Sequence[tuple[ArrayLike, ArrayLike]] = (),
) -> tuple[_Loop, Controller]:
    params = _check_params(params)
    if controller is None or not isinstance(controller, Controller) \
            or isinstance(controller, CustomController):  # fmt: skip
        raise InvalidParameterError(
            f"analyze: controller = {controller!r}: give a control.JointPID or "
            "AttitudeController (a custom Python controller is a black box to the analysis)"
        )
    ms = _motors(motors)
    base = _check_base(FixedBase() if base is None else base)
    qa = array("q", q, shape=(3,), expected="3 joint angles (rho, phi, psi), rad", finite=True)
    dt = 0.0 if controller.rate is None else 1.0 / float(controller.rate)
    if dt == 0.0 and controller.delay:
        raise InvalidParameterError(
            "analyze: a one-sample delay needs a sampled controller: give a control rate "
            "(e.g. 1000 Hz)"
        )
    pl = _plant(params, ms, qa, base)
    kp, ki, kd = _law_gains(controller, pl)
    proj = _target_check(controller, pl)
    t0 = _holding(controller, pl, ki)
    attitude = isinstance(controller, AttitudeController)
    follow = isinstance(controller, AttitudeController) and controller.target == "follow"
    tau = float(controller.follow_tau) if isinstance(controller, AttitudeController) else 1.0
    has_i = bool(np.any(ki != 0.0))
    # The follow shaping's slope at rest (a deadband: none; the expo: 1 - expo).
    slope = 1.0
    if isinstance(controller, AttitudeController):
        slope = 0.0 if controller.follow_deadband > 0.0 else 1.0 - controller.follow_expo

    # Filter states on the command path (per axis, discrete transfer functions num/den in z).
    fa, fb, fc, fd = _filter_chain(filters, dt)
    # The signal chain's: the gyro's (low-pass, notches) and the D-term low-pass.
    gyro_f: list[tuple[ArrayLike, ArrayLike]] = []
    dterm_f: list[tuple[ArrayLike, ArrayLike]] = []
    if isinstance(controller, AttitudeController):
        coef = _core.chain_coefficients(controller.chain_spec(),
                                        None if controller.rate is None
                                        else float(controller.rate))  # fmt: skip
        for k, c in enumerate(coef):
            if list(c) != [1.0, 0.0, 0.0, 0.0, 0.0]:
                (dterm_f if k == len(coef) - 1 else gyro_f).append(
                    ([c[0], c[1], c[2]], [1.0, c[3], c[4]]))
    ga, gb, gc, gd = _filter_chain(gyro_f, dt)
    da_, db_, dc_, dd_ = _filter_chain(dterm_f, dt)
    nx, ni, nf, nfl = pl.nx, 3 if has_i else 0, 1 if follow else 0, fa.shape[0]
    ng, nd = ga.shape[0], da_.shape[0]
    nr = 3 if controller.delay else 0
    n = nx + ni + nf + nfl + nr + ng + nd
    # The extended vector v = [X (n), w (3), r (3), d (3), dw (3), da (3), tq (3)].
    nv = n + 18
    iw, ir, idd, idw, ida, itq = (n + 3 * k for k in range(6))

    def sel(start: int, size: int) -> FloatArray:
        s = np.zeros((size, nv))
        s[:, start:start + size] = np.eye(size)
        return s

    # The plant's state, the links' angles and rates in it, and what the encoders read.
    xp, xq, xqd = sel(0, nx), sel(0, 3), sel(3, 3)
    enc_q, enc_qd = pl.encoders()
    qe, qde = enc_q @ xp, enc_qd @ xp
    xi, xf = sel(nx, ni), sel(nx + ni, nf)
    xfl, xr = sel(nx + ni + nf, nfl), sel(nx + ni + nf + nfl, nr)
    xg, xd = sel(nx + ni + nf + nfl + nr, ng), sel(nx + ni + nf + nfl + nr + ng, nd)
    w, r, d, dw, da, tq = (sel(i, 3) for i in (iw, ir, idd, idw, ida, itq))
    ez = np.array([[0.0], [0.0], [1.0]])
    psi_h = pl.heading[None, :] @ d
    # The law.
    if attitude:
        theta_c = pl.J @ xq + d
        omega_c = pl.J @ xqd + dw
        if follow:
            if dt > 0:
                beta = 1.0 - math.exp(-dt / tau)
                if slope == 1.0:
                    psi_f = (1.0 - beta) * xf + beta * psi_h  # the filter's sample, the target
                else:
                    psi_f = xf + slope * beta * (psi_h - xf)
                psi_next = psi_f
            else:
                psi_f = xf
                psi_next = slope * (psi_h - xf) / tau  # its rate
            target = ez @ psi_f + r
            w_t = slope * ez @ (psi_h - psi_f) / tau
        else:
            target, w_t = r, np.zeros((3, nv))
        e = proj @ (target - theta_c)
        # The gyro through its low-pass and notches, the rate error through the D-term's.
        omega_f = gc @ xg + gd @ omega_c if ng else omega_c
        g_next = ga @ xg + gb @ omega_c if ng else np.zeros((0, nv))
        rate_raw = w_t - omega_f
        rate_err = dc_ @ xd + dd_ @ rate_raw if nd else rate_raw
        d_next = da_ @ xd + db_ @ rate_raw if nd else np.zeros((0, nv))
    else:
        e = r - qe
        rate_err = -qde
        g_next = d_next = np.zeros((0, nv))
    if has_i:
        integ = xi + dt * e if dt > 0 else xi
        i_next = integ if dt > 0 else e
    else:
        integ = np.zeros((3, nv))
    z = _times(kp, e) + _times(ki, integ) + _times(kd, rate_err)
    if ki.ndim == 2 and np.any(t0 != 0.0):
        # Gains per camera axis turn with the camera: the held torque R Ki_C R^T I0 (T0 = Ki I0)
        # changes by (Ki [I0 x] - [T0 x]) theta_C for a small camera rotation theta_C.
        i0 = np.linalg.solve(ki, t0)
        z = z + (ki @ _cross_matrix(i0) - _cross_matrix(t0)) @ theta_c
    # Feed-forward (from the measured state and the handle's known pose and motion).
    ff = np.zeros((3, nv))
    if controller.feedforward == "gravity":
        ff = -pl.K @ qe - pl.G @ d
    elif controller.feedforward == "computed_torque":
        ff = -(pl.K @ qe + pl.C @ qde + pl.G @ d + pl.D @ da)
    # The integrators' held torque T0 turning with the joint axes a_k, which the law takes
    # from the IMU's R_C and the encoders (a_k = R_C g_k(q_e)): a camera rotation theta_C
    # turns every axis (d a_k = theta_C x a_k), and joint j > k's encoder turns a_k back
    # against it (d a_k = -(a_j x a_k) dq_j). With links for encoders the two give the
    # axes' own turn with the joints before them, and the handle's rotation turns them all.
    fix = np.zeros((3, nv))
    if np.any(t0 != 0.0):
        turn = np.array([np.cross(pl.J[:, k], t0) for k in range(3)])
        back = np.zeros((3, 3))
        for k in range(3):
            for j in range(k + 1, 3):
                back[k, j] = -np.cross(pl.J[:, j], pl.J[:, k]) @ t0
        fix = turn @ theta_c + back @ qe
    mapped = pl.J.T if attitude else np.eye(3)
    # The command filters act on the law's output (w: what the loop break injects).
    filt_out = fc @ xfl + fd @ (mapped @ w) if nfl else mapped @ w
    filt_next = fa @ xfl + fb @ (mapped @ w) if nfl else np.zeros((0, nv))
    cmd = filt_out + ff + fix
    u = xr if controller.delay else cmd
    u_plant = u + tq
    a_c, b_c = pl.A, pl.B
    _finite("the linearised motors-on plant (A, B)", a_c, b_c)
    if dt > 0:
        phi, gam = _zoh(a_c, b_c, dt)
        x_next = phi @ xp + gam @ u_plant
    else:
        minv = np.linalg.inv(pl.M)
        x_next = a_c @ xp + b_c @ u_plant + pl.L @ minv @ (pl.G @ d + pl.D @ da)
    rows = [x_next]
    if ni:
        rows.append(i_next)
    if nf:
        rows.append(psi_next)
    if nfl:
        rows.append(filt_next)
    if nr:
        rows.append(cmd)
    if ng:
        rows.append(g_next)
    if nd:
        rows.append(d_next)
    nxt = np.vstack(rows)
    _finite("the closed loop's matrices", nxt, z, u)
    if np.any(z[:, iw:iw + 3]):
        raise AssertionError("the law reads its own output")  # pragma: no cover
    loop = _Loop(
        dt=dt, A=nxt[:, :n], B=nxt[:, iw:iw + 3], C=z[:, :n], Br=nxt[:, ir:ir + 3],
        Bd=nxt[:, idd:idd + 3], Bw=nxt[:, idw:idw + 3], Ba=nxt[:, ida:ida + 3],
        Bt=nxt[:, itq:itq + 3], Dr=z[:, ir:ir + 3], Dd=z[:, idd:idd + 3], Dw=z[:, idw:idw + 3],
        Cu=u[:, :n], Du=u[:, iw:iw + 3], Dud=u[:, idd:idd + 3], Duw=u[:, idw:idw + 3],
        Dua=u[:, ida:ida + 3], plant=pl, modal=_modal(nxt[:, :n], nxt[:, iw:iw + 3], z[:, :n]),
    )  # fmt: skip
    return loop, controller


def _filter_chain(filters: Sequence[tuple[ArrayLike, ArrayLike]],
                  dt: float) -> tuple[FloatArray, ...]:  # fmt: skip
    """The command path's filters in series, the same on each of the 3 axes, as one state
    space (A, B, C, D) of 3 inputs and outputs; each filter a discrete transfer function
    ``(num, den)`` in descending powers of z (proper, den[0] != 0). None: (0-state, identity)."""
    if not filters:
        return np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((3, 0)), np.eye(3)
    if dt == 0.0:
        raise InvalidParameterError("analyze: command filters are discrete: give a rate")
    from scipy.signal import tf2ss

    a, b, c, d = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    for num, den in filters:
        fa, fb, fc, fd = tf2ss(np.atleast_1d(num), np.atleast_1d(den))
        # series: first (a, b, c, d), then (fa, fb, fc, fd)
        na, nf = a.shape[0], fa.shape[0]
        a = np.block([[a, np.zeros((na, nf))], [fb @ c, fa]])
        b = np.vstack([b, fb @ d])
        c = np.hstack([fd @ c, fc])
        d = fd @ d
    i3 = np.eye(3)
    return np.kron(i3, a), np.kron(i3, b), np.kron(i3, c), np.kron(i3, d)


# --------------------------------------------------------------------------------------------
# Frequency responses and margins
# --------------------------------------------------------------------------------------------
def _zpoint(loop: _Loop, w: FloatArray) -> ComplexArray:
    """z (sampled) or s (continuous) at angular frequencies w."""
    return np.exp(1j * w * loop.dt) if loop.dt > 0 else 1j * w


def _unstable(loop: _Loop, lam: ComplexArray) -> NDArray[np.float64]:
    """How unstable each set of eigenvalues is (> 0: unstable), along the last axis."""
    if loop.dt > 0:
        return np.max(np.abs(lam), axis=-1) - 1.0 - STABILITY_TOL  # type: ignore[no-any-return]
    return np.max(lam.real, axis=-1) - STABILITY_TOL  # type: ignore[no-any-return]


def _open_response(loop: _Loop, w: FloatArray) -> ComplexArray:
    """G(jw) = C (zI - A)^-1 B (w -> z, loop open), (len(w), 3, 3): through A's eigenvectors
    when they are well conditioned, else by solving at each frequency."""
    zs = _zpoint(loop, w)
    modal = loop.modal
    if modal is not None:
        lam, cv, bv = modal
        return (cv[None, :, :] * (1.0 / (zs[:, None] - lam))[:, None, :]) @ bv  # type: ignore[no-any-return]
    m = zs[:, None, None] * np.eye(loop.n) - loop.A
    return loop.C @ np.linalg.solve(m, np.broadcast_to(loop.B, (len(w), loop.n, 3)))


def _modal(a: FloatArray, b: FloatArray, c: FloatArray) -> tuple[ComplexArray, ...] | None:
    """(eigenvalues, C V, V^-1 B) of A = V diag(lam) V^-1, or None when V is ill-conditioned
    (a defective A: double integrators without friction, neutral modes)."""
    lam, v = np.linalg.eig(a)
    if not np.all(np.isfinite(v)) or np.linalg.cond(v) > 1e8:
        return None
    return lam, c @ v, np.linalg.solve(v, b)


def _freq_grid(loop: _Loop, poles: ComplexArray) -> FloatArray:
    """Angular frequencies on which margins are located: from well below the slowest closed-
    loop pole to the Nyquist frequency (sampled) or well above the fastest (continuous)."""
    if loop.dt > 0:
        mags = np.abs(np.log(poles[np.abs(poles) > 1e-300])) / loop.dt
        hi = math.pi / loop.dt
    else:
        mags = np.abs(poles)
        hi = 0.0
    mags = mags[mags > 1e-9]
    lo = float(np.min(mags)) / 100.0 if mags.size else 1e-2
    if loop.dt > 0:
        lo = min(lo, hi * 1e-5) if mags.size else hi * 1e-5
        lo = max(lo, hi * 1e-7)
    else:
        hi = float(np.max(mags)) * 100.0 if mags.size else 1e4
        lo = max(lo, hi * 1e-9)
    n = max(2, int(math.ceil(GRID_PER_DECADE * math.log10(hi / lo))) + 1)
    return np.geomspace(lo, hi, n)


def _scaled_unstable(loop: _Loop, mask: FloatArray, s: complex) -> float:
    """The closed loop with the law's outputs in ``mask`` multiplied by s (a gain or a phase
    e^{-j phi}), the others closed as they are: how unstable (> 0: unstable)."""
    k = np.ones(loop.channels, dtype=complex)
    k[mask.astype(bool)] = s
    a = loop.A + loop.B @ (k[:, None] * loop.C)
    return float(_unstable(loop, np.linalg.eigvals(a)))


def _brent(fn: Any, a: float, b: float) -> float:
    from scipy.optimize import brentq

    return float(brentq(fn, a, b, xtol=1e-14, rtol=_REL, maxiter=200))


def _loop_eigs(lmat: ComplexArray) -> ComplexArray:
    """The eigenvalues of L along the grid (nw, c), each column one eigenvalue followed from
    frequency to frequency (the nearest match between neighbours)."""
    if lmat.shape[-1] == 1:
        return lmat[..., 0]
    lam = np.linalg.eigvals(lmat)
    perms = np.array(list(itertools.permutations(range(lam.shape[1]))))
    cost = np.sum(np.abs(lam[1:][:, perms] - lam[:-1, None, :]), axis=-1)
    rel = perms[np.argmin(cost, axis=1)]
    order = np.empty(lam.shape, dtype=int)
    o = np.arange(lam.shape[1])
    order[0] = o
    for j in range(len(rel)):
        o = rel[j][o]
        order[j + 1] = o
    return np.take_along_axis(lam, order, axis=1)  # type: ignore[no-any-return]


def _loop_at(loop: _Loop, axis: int | None, w: float) -> ComplexArray:
    """The loop gain at one angular frequency: L (3 x 3) for all axes, or axis's L_i (the
    others closed) as 1 x 1."""
    g = _open_response(loop, np.array([w]))[0]
    if axis is None:
        return -g  # type: ignore[no-any-return]
    # L_i = -(g_ii + g_io (I - g_oo)^-1 g_oi), the 2 x 2 inverse written out
    i, (j, k) = axis, [x for x in range(3) if x != axis]
    a, b, c, d = 1.0 - g[j, j], -g[j, k], -g[k, j], 1.0 - g[k, k]
    det = a * d - b * c
    xj = (d * g[j, i] - b * g[k, i]) / det
    xk = (a * g[k, i] - c * g[j, i]) / det
    return np.array([[-(g[i, i] + g[i, j] * xj + g[i, k] * xk)]])


def _root(fn: Any, a: float, b: float, fa: float, fb: float) -> float:
    """A root of fn between a and b (fa, fb of opposite signs): the Illinois method, to a
    relative 1e-12 of the bracket's ends."""
    side = 0
    for _ in range(60):
        c = (a * fb - b * fa) / (fb - fa)
        fc = fn(c)
        if fc == 0.0 or abs(b - a) <= 1e-10 * max(abs(a), abs(b), 1.0):
            return c
        if fc * fb < 0:
            a, fa = b, fb
            side = 0
        else:
            fa = fa / 2 if side == 1 else fa
            side = 1
        b, fb = c, fc
    return b


def _crossings(loop: _Loop, axis: int | None, w: FloatArray, lam: ComplexArray,
               what: str) -> list[tuple[complex, float]]:  # fmt: skip
    """Where an eigenvalue of L crosses the negative real axis (``what="gain"``) or the unit
    circle (``"phase"``): (the eigenvalue there, its angular frequency), each located on the
    grid and refined in log w on the eigenvalue followed there."""
    out = []
    lw = np.log(w)

    def value(x: complex) -> float:
        return float(x.imag) if what == "gain" else float(abs(x) - 1.0)

    for i in range(lam.shape[1]):
        li = lam[:, i]
        v = li.imag if what == "gain" else np.abs(li) - 1.0
        sgn = np.sign(v)
        hit = np.nonzero(sgn[:-1] * sgn[1:] < 0)[0]
        for j in hit:
            if what == "gain" and not (li.real[j] < 0 and li.real[j + 1] < 0):
                continue
            guess = [li[j]]

            def fn(x: float, guess: list[complex] = guess) -> float:
                lx = _loop_at(loop, axis, math.exp(x))
                ev = lx[0] if axis is not None else np.linalg.eigvals(lx)
                near = ev[int(np.argmin(np.abs(ev - guess[0])))]
                guess[0] = near
                return value(near)

            x = _root(fn, float(lw[j]), float(lw[j + 1]), float(v[j]), float(v[j + 1]))
            fn(x)
            out.append((guess[0], math.exp(x)))
    if what == "gain" and loop.dt > 0:
        # At the Nyquist frequency a sampled loop's L is real.
        for x in lam[-1]:
            if abs(x.imag) < 1e-9 * max(1.0, abs(x)) and x.real < 0:
                out.append((complex(x.real, 0.0), float(w[-1])))
    return out


def _gain_margin(loop: _Loop, axis: int | None, w: FloatArray, lam: ComplexArray,
                 stable: bool, certify: bool) -> tuple[float, float]:  # fmt: skip
    """(dB, Hz): the factor on the law's outputs (one axis's, or all) at which the loop changes
    stability: where an eigenvalue of L reaches -1/s. With ``certify`` the closed loop's
    eigenvalues confirm it (stable just below the factor, unstable just above), or a bisection
    on them finds it."""
    # A factor is positive: a crossing of the positive real axis (-1/s < 0 only for s < 0,
    # the law's sign reversed) is no gain margin.
    cands = [(-1.0 / x.real, wc) for x, wc in _crossings(loop, axis, w, lam, "gain")
             if x.real < 0]  # fmt: skip
    if stable:
        pick = min(((s, wc) for s, wc in cands if s > 1.0), default=None)
    else:
        pick = max(((s, wc) for s, wc in cands if s < 1.0), default=None)
    mask = np.ones(3) if axis is None else np.eye(3)[axis]

    def f(log_s: float) -> float:
        return _scaled_unstable(loop, mask, math.exp(log_s))

    if not certify:
        if pick is None:
            return (math.inf, 0.0) if stable else (-math.inf, 0.0)
        return 20 * math.log10(pick[0]), pick[1] / (2 * math.pi)
    # Just below the boundary the loop is stable, just above it is not (from a stable nominal
    # loop the first instability up; from an unstable one the first stability down).
    far = math.log(MAX_SCALE) if stable else -math.log(MAX_SCALE)
    if pick is not None:
        ls = math.log(pick[0])
        below, above = f(ls - 1e-4), f(ls + 1e-4)
        if below <= 0 < above:
            return 20 * math.log10(pick[0]), pick[1] / (2 * math.pi)
        if stable and above > 0:
            far = ls + 1e-4
        elif not stable and below <= 0:
            far = ls - 1e-4
    # The frequency grid missed the crossing: bisect on the closed loop's eigenvalues.
    if (f(far) > 0) == stable:
        x = _brent(f, *sorted((0.0, far)))
        return 20 * x / math.log(10), _boundary_frequency(loop, mask, math.exp(x))
    return (math.inf, 0.0) if stable else (-math.inf, 0.0)


def _boundary_frequency(loop: _Loop, mask: FloatArray, s: complex) -> float:
    """The frequency (Hz) of the closed-loop pole nearest the stability boundary."""
    k = np.ones(loop.channels, dtype=complex)
    k[mask.astype(bool)] = s
    lam = np.linalg.eigvals(loop.A + loop.B @ (k[:, None] * loop.C))
    if loop.dt > 0:
        i = int(np.argmax(np.abs(lam)))
        return abs(float(np.angle(lam[i]))) / (2 * math.pi * loop.dt)
    i = int(np.argmax(lam.real))
    return abs(float(lam[i].imag)) / (2 * math.pi)


def _phase_margin(loop: _Loop, axis: int | None, w: FloatArray, lam: ComplexArray,
                  stable: bool, certify: bool) -> tuple[float, float]:  # fmt: skip
    """(deg, Hz): the smallest phase lag (negative: lead) on the law's outputs at which an
    eigenvalue of L reaches -1 (where it crosses the unit circle). With ``certify`` the closed
    loop with its outputs turned by that phase is confirmed to be on the boundary there."""
    best: tuple[float, float] | None = None
    for x, wc in _crossings(loop, axis, w, lam, "phase"):
        pm = (math.degrees(float(np.angle(x))) + 360.0) % 360.0 - 180.0  # [-180, 180)
        if best is None or abs(pm) < abs(best[0]):
            best = (pm, wc)
    if best is None:
        return math.inf, 0.0
    pm, wc = best
    if certify and stable:
        mask = np.ones(3) if axis is None else np.eye(3)[axis]

        def f(ph: float) -> float:
            return _scaled_unstable(loop, mask, complex(np.exp(-1j * math.radians(ph))))

        sg = 1.0 if pm >= 0 else -1.0
        inner, outer = pm - sg * 1e-3, pm + sg * 1e-3
        if not (f(inner) <= 0 < f(outer)):
            # Not confirmed: the phase at which the turned closed loop reaches the boundary.
            b = pm + sg * 2.0
            if f(b) > 0:
                pm = _brent(f, 0.0, b)
                wc = 2 * math.pi * _boundary_frequency(
                    loop, mask, complex(np.exp(-1j * math.radians(pm))))
    return pm, wc / (2 * math.pi)


def _axis_loops(g: ComplexArray) -> ComplexArray:
    """Loop-at-a-time: L_i with the other two loops closed, (nw, 3) from G (nw, 3, 3)."""
    out = np.empty(g.shape[:2], dtype=complex)
    for i in range(3):
        o = [j for j in range(3) if j != i]
        goo = g[:, o][:, :, o]
        m = np.eye(2) - goo
        x = np.linalg.solve(m, g[:, o, i][:, :, None])[:, :, 0]
        out[:, i] = -(g[:, i, i] + np.einsum("nk,nk->n", g[:, i, o], x))
    return out


def _sigma_max(m: ComplexArray) -> FloatArray:
    """The largest singular values of 3 x 3 matrices (n, 3, 3): the square root of the largest
    eigenvalue of the Hermitian M^H M in closed form (the trigonometric solution of its
    characteristic cubic), vectorised over n."""
    h = np.conj(np.swapaxes(m, -1, -2)) @ m
    d0, d1, d2 = h[..., 0, 0].real, h[..., 1, 1].real, h[..., 2, 2].real
    p1 = np.abs(h[..., 0, 1]) ** 2 + np.abs(h[..., 0, 2]) ** 2 + np.abs(h[..., 1, 2]) ** 2
    qm = (d0 + d1 + d2) / 3.0
    p2 = (d0 - qm) ** 2 + (d1 - qm) ** 2 + (d2 - qm) ** 2 + 2.0 * p1
    pp = np.sqrt(p2 / 6.0)
    safe = np.where(pp > 0, pp, 1.0)
    bm = (h - qm[..., None, None] * np.eye(3)) / safe[..., None, None]
    b = [[bm[..., i, j] for j in range(3)] for i in range(3)]
    det = (b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1])
           - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
           + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]))  # fmt: skip
    r = np.clip(det.real / 2.0, -1.0, 1.0)
    lam = qm + 2.0 * pp * np.cos(np.arccos(r) / 3.0)
    return np.sqrt(np.maximum(lam, 0.0))  # type: ignore[no-any-return]


def _mu(m: ComplexArray) -> float:
    """The structured singular value of a 3 x 3 matrix for three independent complex scalars:
    min over positive diagonal D of sigma_max(D M D^-1), exact for three blocks (Doyle 1982);
    the optimum has |u_i| = |v_i| for the top singular vectors, which the scaling iterates to."""
    d = np.ones(3)
    best = math.inf
    for _ in range(60):
        md = d[:, None] * m / d[None, :]
        u, s, vh = np.linalg.svd(md)
        best = min(best, float(s[0]))
        ua, va = np.abs(u[:, 0]), np.abs(vh[0, :])
        if np.max(np.abs(ua - va)) < 1e-9 or np.any(ua < 1e-150) or np.any(va < 1e-150):
            break
        d = d * np.sqrt(va / ua)
        d = d / d[2]
    return best


def _disk(alpha: float) -> tuple[float, float]:
    """The symmetric disk's gain margin (dB) and phase margin (deg) for disk size alpha."""
    if alpha >= 2.0:
        return math.inf, 90.0 if alpha == 2.0 else math.degrees(2 * math.atan(alpha / 2))
    return (20 * math.log10((1 + alpha / 2) / (1 - alpha / 2)),
            math.degrees(2 * math.atan(alpha / 2)))  # fmt: skip


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AxisMargins:
    """One loop's margins, the other loops closed (loop-at-a-time).

    gain_margin (dB; inf: no gain destabilises it), gain_frequency (Hz), phase_margin (deg;
    inf: its gain never reaches 1), phase_frequency (Hz, the crossover), disk_margin (alpha of
    the symmetric disk), disk_gain_margin (dB), disk_phase_margin (deg), disk_frequency (Hz).
    """

    axis: str
    gain_margin: float
    gain_frequency: float
    phase_margin: float
    phase_frequency: float
    disk_margin: float
    disk_gain_margin: float
    disk_phase_margin: float
    disk_frequency: float


@dataclass(frozen=True)
class FrequencyResponse:
    """At frequencies ``f`` (Hz): the loop gain ``L``, sensitivity ``S = (I + L)^-1`` and
    complementary sensitivity ``T = L S``, each (len(f), 3, 3) complex, broken at the law's
    output (``axes``)."""

    f: FloatArray
    L: ComplexArray
    S: ComplexArray
    T: ComplexArray
    axes: tuple[str, ...]


@dataclass(frozen=True)
class StepMetrics:
    """The response to a small step of the setpoint about each axis (the target turned, or a
    joint reference moved), that axis's output: rise time (10-90 %, s), overshoot (%), settling
    time (2 %, s), peak (per unit step) and peak time (s); None for an axis the law does not
    control (the roll about the lens of a "point" target, a joint with zero gains)."""

    axes: tuple[str, ...]
    rise_time: tuple[float | None, ...]
    overshoot: tuple[float | None, ...]
    settling_time: tuple[float | None, ...]
    peak: tuple[float | None, ...]
    peak_time: tuple[float | None, ...]


@dataclass(frozen=True, eq=False)
class LoopAnalysis:
    """The loop of :func:`analyze` and its figures (see the module's docstring).

    Attributes
    ----------
    axes : the loop's channels ("x", "y", "z": world axes of the attitude law's torque;
        "rho", "phi", "psi": the joint PID's).
    rate : the control rate (Hz; None: continuous).
    stable : the closed loop is stable.
    poles : the closed loop's eigenvalues (z for a sampled loop, s (1/s) for a continuous one).
    gain_margin : dB, the factor by which kp, ki and kd of every axis can be scaled together
        (feed-forward unchanged) before the loop goes unstable (inf: none; negative: the loop is
        unstable and needs its gains scaled down by that much), at ``gain_margin_frequency`` Hz.
    phase_margin : deg, the phase lag on every axis together at which the loop goes unstable
        (inf: its gain never reaches 1), at ``phase_margin_frequency`` Hz; of an unstable loop
        it is the frequency-domain figure alone (the gain margin says how far from stable).
    loop_margins : the loop-at-a-time margins, one :class:`AxisMargins` per axis.
    disk_margin : alpha of the symmetric multi-loop disk margin (independent complex gain and
        phase changes on all axes at once, Seiler, Packard & Gahinet 2020), with its
        ``disk_gain_margin`` (dB), ``disk_phase_margin`` (deg) and ``disk_frequency`` (Hz).
    bandwidth : Hz, where the largest singular value of S first reaches 1/sqrt(2) from below:
        below it the loop rejects disturbances at its input (0: some direction is rejected at no
        frequency, as at gimbal lock, where no motor turns the camera about one axis; 0 too for
        an unstable loop).
    holding_torque : (3,) N m, the torques that hold the pose against gravity.
    A, B : the motors-on plant, continuous, state (dq, dqd) (and the compliant joints' rotor
        angles and rates after them), input the motors' commands.
    """

    axes: tuple[str, ...]
    rate: float | None
    stable: bool
    poles: ComplexArray
    gain_margin: float
    gain_margin_frequency: float
    phase_margin: float
    phase_margin_frequency: float
    loop_margins: tuple[AxisMargins, ...]
    disk_margin: float
    disk_gain_margin: float
    disk_phase_margin: float
    disk_frequency: float
    bandwidth: float
    holding_torque: FloatArray
    A: FloatArray
    B: FloatArray
    _loop: _Loop = field(repr=False)
    _controlled: tuple[bool, ...] = field(repr=False)

    # -- frequency domain ----------------------------------------------------------------
    def _freqs(self, f: ArrayLike, nyquist: bool) -> FloatArray:
        fa = array("f", f, expected="frequencies in Hz (one number or a 1-d array)",
                   finite=True).reshape(-1)  # fmt: skip
        if fa.size == 0 or np.any(fa <= 0):
            raise InvalidParameterError(
                f"f = {fa.tolist()[:5]}: give frequencies > 0 Hz (one number or a 1-d array)"
            )
        if nyquist and self.rate is not None and np.any(fa > self.rate / 2 * (1 + 1e-12)):
            raise InvalidParameterError(
                f"f: {float(np.max(fa)):.6g} Hz is beyond the Nyquist frequency "
                f"{self.rate / 2:.6g} Hz of the {self.rate:g} Hz loop, where its discrete "
                "response repeats; give f <= rate / 2"
            )
        return fa

    def frequency_response(self, f: ArrayLike) -> FrequencyResponse:
        """L, S and T at frequencies ``f`` (Hz; at most the Nyquist frequency when sampled)."""
        fa = self._freqs(f, True)
        g = _open_response(self._loop, 2 * math.pi * fa)
        if not np.all(np.isfinite(g)):
            raise InvalidParameterError(
                "frequency_response: some f is a pole of the open loop (an undamped mode or an "
                "integrator), where L is infinite; evaluate beside it"
            )
        eye = np.eye(3)
        s = np.linalg.inv(eye - g)
        return FrequencyResponse(f=fa, L=-g, S=s, T=eye - s, axes=self.axes)

    def isolation(self, f: ArrayLike) -> ComplexArray:
        """The camera's small rotation about world x, y, z per unit small rotation of the handle
        about world x, y, z, at frequencies ``f`` (Hz): (len(f), 3, 3) complex, [i, j] the
        camera about axis i per handle about axis j; magnitudes are the transmissibility.

        For a sampled loop this is the response at the drive frequency itself (the fundamental
        of the camera's motion; the hold adds components at f + k rate): what a sine-dwell of
        the handle measures."""
        fa = self._freqs(f, False)
        return np.stack([_isolation(self._loop, 2 * math.pi * x) for x in fa])

    # -- time domain ---------------------------------------------------------------------
    def closed_loop(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The closed loop as (A, B, C, D): ``X[n+1] = A X[n] + B v[n]``, ``y = C X + D v``
        (sampled at ``1 / rate``; continuous ``X' = ...`` when ``rate`` is None). Inputs v: the
        setpoint (3: a small rotation of the target about world x, y, z, or the joint
        references), then a torque disturbance on the joints (3, N m, added to the motors'
        commands, held between samples). Outputs y: the camera's small rotation about world
        x, y, z (3, rad), the joint angles (3, rad), the motors' commands (3, N m). The state
        is the plant's (dq, dqd, and a compliant joint's rotor), then the controller's
        (integrators, follow filter, command filters, delayed command)."""
        lp = self._loop
        acl = lp.A + lp.B @ lp.C
        b = np.hstack([lp.Br + lp.B @ lp.Dr, lp.Bt])
        pl = lp.plant
        n = lp.n
        cq = np.zeros((3, n))
        cq[:, :3] = np.eye(3)
        c = np.vstack([pl.J @ cq, cq, lp.Cu + lp.Du @ lp.C])
        d = np.zeros((9, 6))
        d[6:, :3] = lp.Du @ lp.Dr
        return acl, b, c, d

    def step(self) -> StepMetrics:
        """Step-response metrics of each axis (python-control's ``step_info``); a metric the
        response does not reach within the simulated time (7 time constants of the slowest
        pole, at most 60 s: e.g. a 2 % band it never settles in) is None.

        Raises InvalidParameterError for an unstable loop: its step response diverges and has
        no rise or settling time (:attr:`gain_margin` says how far the gains are from stable).
        """
        if not self.stable:
            how = (
                f"its gain margin is {self.gain_margin:.3g} dB (scale the gains by that much to "
                "reach the stability limit)"
                if math.isfinite(self.gain_margin)
                else "no common scaling of its gains makes it stable"
            )
            raise InvalidParameterError(
                "step: the closed loop is unstable (its step response diverges), so it has no "
                f"step metrics; {how}"
            )
        ct = _ct()
        acl, b, c, d = self.closed_loop()
        attitude = self.axes == _WORLD_AXES
        rows = slice(0, 3) if attitude else slice(3, 6)
        dt = 0.0 if self.rate is None else 1.0 / self.rate
        sys = ct.ss(acl, b[:, :3], c[rows], d[rows, :3], dt)
        out: dict[str, list[float | None]] = {k: [] for k in
                                              ("RiseTime", "Overshoot", "SettlingTime",
                                               "Peak", "PeakTime")}  # fmt: skip
        t_end = self._step_time()
        tt = np.arange(0.0, t_end, dt) if dt > 0 else np.linspace(0.0, t_end, 4001)
        # The final value: the closed loop's DC gain (its last value where a neutral mode makes
        # it singular).
        m = (np.eye(acl.shape[0]) if dt > 0 else np.zeros_like(acl)) - acl
        dc = None if np.linalg.cond(m) > 1e12 else c[rows] @ np.linalg.solve(m, b[:, :3])
        for i in range(3):
            y = np.asarray(ct.step_response(sys[i, i], T=tt).outputs).reshape(-1)
            final = float(dc[i, i]) if dc is not None else float(y[-1])
            if not self._controlled[i] or abs(final) < 1e-6:
                for k in out:
                    out[k].append(None)
                continue
            info = ct.step_info(y, tt, yfinal=final)
            for k in out:
                v = float(info[k])
                out[k].append(v if math.isfinite(v) else None)
        return StepMetrics(axes=self.axes, rise_time=tuple(out["RiseTime"]),
                           overshoot=tuple(out["Overshoot"]),
                           settling_time=tuple(out["SettlingTime"]),
                           peak=tuple(out["Peak"]), peak_time=tuple(out["PeakTime"]))  # fmt: skip

    def _step_time(self) -> float:
        """Long enough for the slowest closed-loop pole to settle (7 time constants)."""
        lam = self.poles
        if self.rate is not None:
            mags = np.abs(lam)
            keep = (mags < 1 - 1e-9) & (mags > 0)
            rates = -np.log(mags[keep]) * self.rate
        else:
            rates = -lam.real[lam.real < -1e-9]
        slow = float(np.min(rates)) if rates.size else 1.0
        return float(min(max(7.0 / slow, 0.05), 60.0))

    # -- figures -------------------------------------------------------------------------
    def _plot_freqs(self, f: ArrayLike | None) -> FloatArray:
        if f is not None:
            return self._freqs(f, True)
        w = _freq_grid(self._loop, self.poles)
        return w / (2 * math.pi)

    def bode(self, f: ArrayLike | None = None, *, title: str | None = None) -> Any:
        """Bode plot of each axis's loop-at-a-time gain L_i (the others closed), with its gain
        and phase margins marked (:func:`bode_figure` of this loop alone)."""
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(7.5, 6.0))
        return _draw_bode(fig, [("", self)], f, title)

    def nyquist(self, f: ArrayLike | None = None, *, title: str | None = None) -> Any:
        """Nyquist plot of each axis's loop-at-a-time gain, with -1, the unit circle and the
        disk of the multi-loop disk margin (alpha: the region -1 +- ... the loop must avoid)
        (:func:`nyquist_figure` of this loop alone)."""
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(6.0, 6.0))
        return _draw_nyquist(fig, [("", self)], f, title)


def _figure(width: float, height: float) -> Any:
    """A matplotlib Figure with its own Agg canvas (no pyplot state: a study draws many)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _named(named: Sequence[tuple[str, LoopAnalysis]]) -> list[tuple[str, LoopAnalysis]]:
    out = list(named) if isinstance(named, Sequence) and not isinstance(named, str) else []
    if not out or not all(isinstance(x, tuple) and len(x) == 2 and isinstance(x[0], str)
                          and isinstance(x[1], LoopAnalysis) for x in out):  # fmt: skip
        raise InvalidParameterError(
            f"named = {named!r:.80}: give a non-empty sequence of (label, LoopAnalysis) pairs"
        )
    return out


#: Line styles of the loops a figure compares, in order.
_STYLES = ("-", "--", ":", "-.")


def bode_figure(named: Sequence[tuple[str, LoopAnalysis]], f: ArrayLike | None = None, *,
                title: str | None = None) -> Any:  # fmt: skip
    """Bode plot of the loop-at-a-time gains of several loops (``(label, analysis)`` pairs,
    e.g. before and after a tune), each axis in one colour and each loop in its own line style,
    every loop's gain and phase margins marked; a matplotlib Figure with its own canvas."""
    return _draw_bode(_figure(7.5, 6.0), _named(named), f, title)


def nyquist_figure(named: Sequence[tuple[str, LoopAnalysis]], f: ArrayLike | None = None, *,
                   title: str | None = None) -> Any:  # fmt: skip
    """Nyquist plot of several loops' loop-at-a-time gains (``(label, analysis)`` pairs), with
    -1, the unit circle and each loop's disk-margin disk."""
    return _draw_nyquist(_figure(6.0, 6.0), _named(named), f, title)


def _curves(named: Sequence[tuple[str, LoopAnalysis]], f: ArrayLike | None
            ) -> list[tuple[LoopAnalysis, FloatArray, ComplexArray, str, str]]:  # fmt: skip
    """Per loop of a figure: its analysis, frequencies (Hz), loop-at-a-time gains, line style
    and label prefix."""
    out = []
    for k, (name, la) in enumerate(named):
        fa = la._plot_freqs(f)
        li = _axis_loops(_open_response(la._loop, 2 * math.pi * fa))
        out.append((la, fa, li, _STYLES[k % len(_STYLES)], f"{name}: " if name else ""))
    return out


def _margins_title(what: str, named: Sequence[tuple[str, LoopAnalysis]], lead: str = "") -> str:
    """A figure's default title: ``what`` and every loop's gain and phase margins."""
    return f"{what} ({lead}" + "; ".join(
        f"{name + ' ' if name else ''}GM {la.gain_margin:.1f} dB, PM {la.phase_margin:.1f} deg"
        for name, la in named) + ")"  # fmt: skip


def _draw_bode(fig: Any, named: Sequence[tuple[str, LoopAnalysis]], f: ArrayLike | None,
               title: str | None) -> Any:  # fmt: skip
    am, ap = fig.subplots(2, 1, sharex=True)
    for la, fa, li, ls, pre in _curves(named, f):
        for i, ax_name in enumerate(la.axes):
            if not la._controlled[i]:
                continue
            color = f"C{i}"
            m = la.loop_margins[i]
            # the margins in the legend (the gain margins often share a frequency, Nyquist's)
            am.semilogx(fa, 20 * np.log10(np.abs(li[:, i])), ls, color=color,
                        label=f"{pre}L {ax_name}: GM {m.gain_margin:.1f} dB, "
                              f"PM {m.phase_margin:.1f} deg")  # fmt: skip
            ph = np.degrees(np.unwrap(np.angle(li[:, i])))
            ap.semilogx(fa, ph, ls, color=color)
            if math.isfinite(m.phase_margin) and m.phase_frequency > 0:
                ap.plot([m.phase_frequency], [-180.0 + m.phase_margin], "o", color=color)
                ap.annotate(f"PM {m.phase_margin:.1f} deg", (m.phase_frequency,
                            -180.0 + m.phase_margin), fontsize=8)  # fmt: skip
            if math.isfinite(m.gain_margin) and m.gain_frequency > 0:
                am.plot([m.gain_frequency], [-m.gain_margin], "s", color=color)
    am.axhline(0.0, color="0.5", lw=0.8)
    ap.axhline(-180.0, color="0.5", lw=0.8)
    am.set_ylabel("|L| (dB)")
    ap.set_ylabel("phase L (deg)")
    ap.set_xlabel("frequency (Hz)")
    am.legend(fontsize=8)
    am.set_title(title or _margins_title("loop gain, loop at a time", named, "all axes: "),
                 fontsize=10)  # fmt: skip
    fig.tight_layout()
    return fig


def _draw_nyquist(fig: Any, named: Sequence[tuple[str, LoopAnalysis]], f: ArrayLike | None,
                  title: str | None) -> Any:  # fmt: skip
    ax = fig.subplots()
    th = np.linspace(0, 2 * math.pi, 361)
    ax.plot(np.cos(th), np.sin(th), color="0.7", lw=0.8)
    for la, _fa, li, ls, pre in _curves(named, f):
        for i, ax_name in enumerate(la.axes):
            if la._controlled[i]:
                ax.plot(li[:, i].real, li[:, i].imag, ls, color=f"C{i}", label=f"{pre}L {ax_name}")
                ax.plot(li[:, i].real, -li[:, i].imag, lw=0.6, ls=":", color="0.5")
        a = la.disk_margin
        if 0 < a < 2:
            # The symmetric disk's exclusion region about -1: real axis -1/gmin .. -1/gmax.
            g_lo, g_hi = (1 - a / 2) / (1 + a / 2), (1 + a / 2) / (1 - a / 2)
            c, r = -(1 / g_lo + 1 / g_hi) / 2, (1 / g_lo - 1 / g_hi) / 2
            ax.plot(c + r * np.cos(th), r * np.sin(th), ls, color="C3", lw=1.0,
                    label=f"{pre}disk margin alpha {a:.2f}")  # fmt: skip
    ax.plot([-1.0], [0.0], "k+", ms=10)
    lim = 3.0
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.legend(fontsize=8)
    ax.set_title(title or _margins_title("Nyquist, loop at a time", named), fontsize=10)
    fig.tight_layout()
    return fig


def _isolation(loop: _Loop, w: float) -> ComplexArray:
    """The camera's rotation per handle rotation (3 x 3) at angular frequency w: the
    fundamental of the sampled-data response (exact: the plant between samples through one
    exponential), or the continuous loop's response."""
    pl = loop.plant
    n = loop.n
    acl = loop.A + loop.B @ loop.C
    jw = 1j * w
    # The loop's inputs per unit handle rotation (its rate jw, its acceleration -w^2).
    bd = loop.Bd + jw * loop.Bw - w * w * loop.Ba
    bd = bd + loop.B @ (loop.Dd + jw * loop.Dw)
    if loop.dt == 0.0:
        x = np.linalg.solve(jw * np.eye(n) - acl, bd)
        return np.eye(3) + pl.J @ x[:3]
    dt = loop.dt
    from scipy.linalg import expm

    # Between samples: x(tau) from x_n, the held command u_n and the handle's rotation
    # d e^{jw tau}, through F = [[A, B, E], [0, 0, 0], [0, 0, jw I]] (E: per unit rotation).
    minv = np.linalg.inv(pl.M)
    e = pl.L @ minv @ (pl.G - w * w * pl.D)
    a_c, b_c = pl.A, pl.B
    npx = pl.nx
    nb = npx + 6
    big = np.zeros((nb, nb), dtype=complex)
    big[:npx, :npx], big[:npx, npx:npx + 3], big[:npx, npx + 3:] = a_c, b_c, e
    big[npx + 3:, npx + 3:] = jw * np.eye(3)
    # One exponential gives e^{F dt} and the mean of e^{-jw tau} e^{F tau} over the interval.
    vl = np.zeros((2 * nb, 2 * nb), dtype=complex)
    vl[:nb, :nb] = big - jw * np.eye(nb)
    vl[:nb, nb:] = np.eye(nb)
    ex = expm(vl * dt)
    step = ex[:nb, :nb] * np.exp(jw * dt)  # e^{F dt}
    mean = ex[:nb, nb:] / dt
    # The handle's intersample effect on the plant's next state (the rest is in the loop).
    w_d = step[:npx, npx + 3:]
    bd = bd.copy()
    bd[:npx] = bd[:npx] + w_d
    z = np.exp(jw * dt)
    xs = np.linalg.solve(z * np.eye(n) - acl, bd)  # the state at the samples, per unit d
    u = (loop.Cu + loop.Du @ loop.C) @ xs + loop.Du @ (loop.Dd + jw * loop.Dw) \
        + loop.Dud + jw * loop.Duw - w * w * loop.Dua  # fmt: skip
    zeta = np.vstack([xs[:npx], u, np.eye(3)])
    fund = mean @ zeta
    return np.eye(3) + pl.J @ fund[:3]


def analyze(
    params: GimbalParams,
    motors: object,
    controller: object,
    q: ArrayLike,
    *,
    base: Base | None = None,
) -> LoopAnalysis:
    """The loop of ``controller`` driving ``motors`` on the gimbal ``params``, linearised about
    the pose ``q`` (rad) with the handle held still (``base`` in its pose at t = 0; default a
    level FixedBase), and its stability margins (see :class:`LoopAnalysis`).

    Sensor noise drives the loop but does not change it, so it does not enter; nor does the
    torque limit (the holding torque must be within it). The controller's target must be the
    pose's own (a JointPID's reference at q, a hold
    orientation of the camera at q; a follow target is), and something must hold the pose
    against gravity (the feed-forward, or integral action): the loop then rests at q.

    Raises
    ------
    InvalidParameterError
        Bad inputs, a target away from the pose, a pose nothing holds, a holding torque beyond a
        motor's limit, a force-driven base.
    SingularMassMatrixError
        M is singular at q.
    GimbalError
        python-control is not installed (``pip install "gimbal_rs[control]"``).
    """
    return _analyze(params, motors, controller, q, base)


def _analyze(params: GimbalParams, motors: object, controller: object, q: ArrayLike,
             base: Base | None,
             filters: Sequence[tuple[ArrayLike, ArrayLike]] = ()) -> LoopAnalysis:  # fmt: skip
    _ct()
    loop, ctl = _build(params, motors, controller, q, base, filters)
    kp, ki, kd = (_present(k) for k in _law_gains(ctl, loop.plant))
    attitude = isinstance(ctl, AttitudeController)
    axes = _WORLD_AXES if attitude else _JOINTS
    controlled = tuple(bool(kp[i] or ki[i] or kd[i]) for i in range(3))
    acl = loop.A + loop.B @ loop.C
    poles = np.linalg.eigvals(acl).astype(complex)  # (real when all of them are)
    stable = bool(_unstable(loop, poles) <= 0)
    w = _freq_grid(loop, poles)
    g = _open_response(loop, w)
    lam = _loop_eigs(-g)
    gm, gmf = _gain_margin(loop, None, w, lam, stable, True)
    pm, pmf = _phase_margin(loop, None, w, lam, stable, True)
    eye = np.eye(3)
    sens = np.linalg.inv(eye - g)
    # Disk margins: alpha = 1 / max_w mu(S - I/2) (loops together), 1 / max |S_i - 1/2| (each).
    li = _axis_loops(g)
    axis_m = []
    for i in range(3):
        if not controlled[i]:
            axis_m.append(AxisMargins(axes[i], math.inf, 0.0, math.inf, 0.0, 2.0, math.inf,
                                      90.0, 0.0))  # fmt: skip
            continue
        agm, agf = _gain_margin(loop, i, w, li[:, i, None], stable, False)
        apm, apf = _phase_margin(loop, i, w, li[:, i, None], stable, False)
        alpha, fd = 0.0, 0.0
        if stable:
            si = np.abs(1.0 / (1.0 + li[:, i]) - 0.5)

            def one(x: float, i: int = i) -> float:
                return float(abs(1.0 / (1.0 + _loop_at(loop, i, x)[0, 0]) - 0.5))

            peak, wd = _peak(one, w, si)
            alpha, fd = 1.0 / peak, wd / (2 * math.pi)
        dg, dp = _disk(alpha)
        axis_m.append(AxisMargins(axes[i], agm, agf, apm, apf, alpha, dg, dp, fd))
    dm, ddg, ddp, fbest, bw = 0.0, 0.0, 0.0, 0.0, 0.0
    if stable:
        m = sens - 0.5 * eye
        ub = _sigma_max(m)
        mus = np.zeros(len(w))
        for k in np.argsort(ub)[::-1]:
            if ub[k] <= mus.max():
                break
            mus[k] = _mu(m[k])
        top = int(np.argmax(mus))
        for k in (top - 1, top + 1):  # the neighbours the refinement reads
            if 0 <= k < len(w) and mus[k] == 0.0:
                mus[k] = _mu(m[k])

        def mu_at(x: float) -> float:
            return _mu(np.linalg.inv(eye + _loop_at(loop, None, x)) - 0.5 * eye)

        best, wbest = _peak(mu_at, w, mus)
        dm, fbest = 1.0 / best, wbest / (2 * math.pi)
        ddg, ddp = _disk(dm)
        bw = _bandwidth(loop, w, _sigma_max(sens))
    pl = loop.plant
    return LoopAnalysis(
        axes=axes, rate=None if ctl.rate is None else float(ctl.rate), stable=stable,
        poles=poles, gain_margin=gm, gain_margin_frequency=gmf, phase_margin=pm,
        phase_margin_frequency=pmf, loop_margins=tuple(axis_m), disk_margin=dm,
        disk_gain_margin=ddg, disk_phase_margin=ddp, disk_frequency=fbest, bandwidth=bw,
        holding_torque=pl.tau0, A=pl.A, B=pl.B, _loop=loop, _controlled=controlled,
    )  # fmt: skip


def _peak(fn: Any, w: FloatArray, vals: FloatArray) -> tuple[float, float]:
    """The largest value of fn(w) and where: the grid's largest, refined by parabolic steps in
    log w through it and its neighbours (the peak between grid points)."""
    k = int(np.argmax(vals))
    best, wb = float(vals[k]), float(w[k])
    if k == 0 or k == len(w) - 1:
        return best, wb
    xs = [math.log(w[k - 1]), math.log(w[k]), math.log(w[k + 1])]
    ys = [float(vals[k - 1]), best, float(vals[k + 1])]
    for _ in range(4):
        (x0, x1, x2), (y0, y1, y2) = xs, ys
        den = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0)
        if den == 0:
            break
        x = x1 - 0.5 * ((x1 - x0) ** 2 * (y1 - y2) - (x1 - x2) ** 2 * (y1 - y0)) / den
        if not x0 < x < x2 or abs(x - x1) < 1e-12:
            break
        y = fn(math.exp(x))
        if y > best:
            best, wb = y, math.exp(x)
        # keep the three points around the largest
        pts = sorted(zip(xs + [x], ys + [y], strict=True))
        j = max(1, min(len(pts) - 2, int(np.argmax([p[1] for p in pts]))))
        xs, ys = [p[0] for p in pts[j - 1:j + 2]], [p[1] for p in pts[j - 1:j + 2]]
    return best, wb


def _bandwidth(loop: _Loop, w: FloatArray, sv: FloatArray) -> float:
    """Hz where sigma_max(S) first reaches 1/sqrt(2) from below (refined by Brent's method)."""
    lvl = 1.0 / math.sqrt(2.0)
    above = np.nonzero(sv >= lvl)[0]
    if above.size == 0:
        return float(w[-1] / (2 * math.pi))
    k = int(above[0])
    if k == 0:
        return 0.0  # some direction is rejected at no frequency (gimbal lock: no motor turns it)
    eye = np.eye(3)

    def f(lw: float) -> float:
        g = _open_response(loop, np.array([math.exp(lw)]))
        return float(_sigma_max(np.linalg.inv(eye - g))[0]) - lvl

    a, b = math.log(w[k - 1]), math.log(w[k])
    return math.exp(_root(f, a, b, float(sv[k - 1]) - lvl, float(sv[k]) - lvl)) / (2 * math.pi)
