"""The designer's questions, answered from the one kernel (issue 14).

* :func:`inverse_dynamics`: the joint torques (and the push on the slide) ``M q'' - f`` that make a
  motion happen, with the joint reaction forces along it.
* :func:`camera_angles`, :func:`pointing_angles`: inverse kinematics of the z-x-z chain, both
  branches, continuous along a trajectory, flagged at gimbal lock / in the pointing keyhole.
* :func:`pointing_index` (and the lock index ``|sin phi|``): how far a pose is from losing a
  pointing direction or the full orientation.
* :func:`holding`: the joint trajectory, torques, rates and power that keep the camera on target
  while the hand moves.
* :func:`linearize`, :func:`natural_frequencies`: the exact state-space matrices (dual numbers
  through the kernel) and the unpowered gimbal's modes about its equilibrium.
* :func:`holding_torque_map`: the static torque each motor needs over the camera's workspace.

Angles are in radians, torques in N m, rates in rad/s. The camera's world orientation in terms
of heading, elevation and roll is :func:`camera_orientation` ``= R_z(heading) R_y(-elevation)
R_x(roll)`` (the lens, x_C, raised by ``elevation`` above the horizon).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import profiles as _profiles
from ._validate import array, real, short
from .base import Base, FixedBase, ForceDrivenBase, PrescribedBase, _rx, _ry, _rz
from .control import Motor, control_spec
from .errors import InvalidParameterError
from .params import GimbalParams
from .simulate import _check_base, _check_params

__all__ = [
    "STRATEGIES",
    "LOCK_TOL",
    "MAX_MAP_POINTS",
    "camera_orientation",
    "inverse_dynamics",
    "InverseDynamicsResult",
    "camera_angles",
    "pointing_angles",
    "JointAngles",
    "pointing_index",
    "holding",
    "Holding",
    "linearize",
    "natural_frequencies",
    "Modes",
    "holding_torque_map",
    "HoldingMap",
]

FloatArray = NDArray[np.float64]

#: The pointing strategies of :func:`pointing_angles` (what fixes the third joint angle).
STRATEGIES = ("hold-rho", "level", "track-aligned")

#: ``|sin phi|`` at or below this counts as gimbal lock unless ``lock_tol`` says otherwise.
LOCK_TOL: float = float(_core.DESIGNER_LOCK_TOL)

_MOTORS = ("rho", "phi", "psi")

#: Most grid points :func:`holding_torque_map` evaluates (each is one inverse-kinematics call).
MAX_MAP_POINTS = 250_000


# --------------------------------------------------------------------------------------------
# Input checking (shapes and types here; values - orthonormality, finiteness - in the core)
# --------------------------------------------------------------------------------------------
def _rows(name: str, v: object, k: int) -> tuple[FloatArray, bool]:
    """(n, k) rows from a (k,) or (n, k) array; the flag says a single row was given."""
    a = array(name, v, expected=f"an array of shape ({k},) or (n, {k})")
    if a.ndim == 1 and a.shape == (k,):
        return a.reshape(1, k), True
    if a.ndim == 2 and a.shape[1] == k:
        return a, False
    raise InvalidParameterError(f"{name}: expected shape ({k},) or (n, {k}), got {a.shape}")


def _mats(name: str, v: object) -> tuple[FloatArray, bool]:
    a = array(name, v, expected="a (3, 3) rotation or (n, 3, 3) rotations")
    if a.shape == (3, 3):
        return a.reshape(1, 3, 3), True
    if a.ndim == 3 and a.shape[1:] == (3, 3):
        return a, False
    raise InvalidParameterError(f"{name}: expected a (3, 3) rotation or (n, 3, 3), got {a.shape}")


def _flat(a: FloatArray) -> FloatArray:
    return np.ascontiguousarray(a, dtype=np.float64).reshape(-1)


def _times(t: ArrayLike, n: int) -> FloatArray:
    """``n`` times from one time or an array of ``n``."""
    a = array("t", t, expected="a time or an array of times (s)")
    if a.ndim == 0:
        return np.full(n, real("t", a))
    a = a.reshape(-1)
    if a.size != n:
        raise InvalidParameterError(
            f"t: expected a number or {n} times (one per row), got {a.size}"
        )
    if not np.all(np.isfinite(a)):
        raise InvalidParameterError("t: times must be finite")
    return a


def _handle(base_pose: object, t: FloatArray, params: GimbalParams | None = None) -> FloatArray:
    """Handle orientations R_H (n, 3, 3): from a Base at times t, or given as matrices."""
    n = t.size
    if base_pose is None:
        return np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    if isinstance(base_pose, ForceDrivenBase):
        return base_pose.pose(t, np.zeros(n))[1]
    if isinstance(base_pose, Base):
        h0 = 0.0 if params is None else params.h0
        return base_pose.pose(t, None, h0)[1]
    r, _ = _mats("base_pose", base_pose)
    if r.shape[0] == 1:
        return np.broadcast_to(r[0], (n, 3, 3)).copy()
    if r.shape[0] != n:
        raise InvalidParameterError(
            f"base_pose: {r.shape[0]} handle orientations for {n} targets; give one, or one per "
            "target"
        )
    return r


def _samples(targets: FloatArray, t: ArrayLike, base_pose: object) -> tuple[FloatArray, FloatArray]:
    """Targets and handle orientations broadcast to one common number of samples: one target
    held over many times or handle orientations, or one handle for many targets."""
    n = targets.shape[0]
    ta = array("t", t, expected="a time or an array of times (s)")
    nt = ta.size if ta.ndim else 1
    nh = 1
    if not (base_pose is None or isinstance(base_pose, Base)):
        nh = _mats("base_pose", base_pose)[0].shape[0]
    m = max(n, nt, nh)
    for what, k in (("targets", n), ("times t", nt), ("handle orientations", nh)):
        if k not in (1, m):
            raise InvalidParameterError(f"{k} {what} for {m} samples: give one, or one per sample")
    if n == 1 and m > 1:
        targets = np.broadcast_to(targets, (m, *targets.shape[1:]))
    return targets, _handle(base_pose, _times(ta, m) if nt == m else _times(ta, 1).repeat(m))


def _branch(branch: object) -> float:
    try:
        b = real("branch", branch)  # a number (or a 0-d array of one) under the one rule
    except InvalidParameterError:
        b = math.nan
    if b in (1.0, -1.0):
        return b
    raise InvalidParameterError(
        f"branch = {short(branch)}: expected +1 (sin phi >= 0) or -1 (sin phi <= 0)"
    )


def _near(near: ArrayLike | None) -> list[float] | None:
    if near is None:
        return None
    a = array("near", near, expected="3 finite joint angles (rad)", finite=True).reshape(-1)
    if a.shape != (3,):
        raise InvalidParameterError(f"near = {short(near)}: expected 3 finite joint angles (rad)")
    return a.tolist()


def _tol(lock_tol: object) -> float:
    try:
        f = real("lock_tol", lock_tol)
    except InvalidParameterError:
        f = math.nan
    if not 0.0 <= f < 1.0:
        raise InvalidParameterError(f"lock_tol = {short(lock_tol)}: expected a number in [0, 1)")
    return f


def camera_orientation(heading: ArrayLike = 0.0, elevation: ArrayLike = 0.0,
                       roll: ArrayLike = 0.0) -> FloatArray:  # fmt: skip
    """The camera's world orientation ``R_z(heading) R_y(-elevation) R_x(roll)`` (broadcast
    over arrays: shape ``(..., 3, 3)``): the lens x_C heads along ``heading`` (rad from i towards
    j), raised ``elevation`` above the horizon, and turned by ``roll`` about itself."""
    angles = [array(n, x) for n, x in (("heading", heading), ("elevation", elevation),
                                         ("roll", roll))]  # fmt: skip
    for n, a in zip(("heading", "elevation", "roll"), angles, strict=True):
        if not np.all(np.isfinite(a)):
            raise InvalidParameterError(f"camera_orientation: {n} must be finite angles (rad)")
    try:
        h, e, r = np.broadcast_arrays(*angles)
    except ValueError:
        raise InvalidParameterError(
            "camera_orientation: heading, elevation and roll must broadcast to one shape, got "
            f"{', '.join(str(a.shape) for a in angles)}"
        ) from None
    return _rz(h) @ _ry(-e) @ _rx(r)


# --------------------------------------------------------------------------------------------
# Inverse dynamics
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class InverseDynamicsResult:
    """Generalized forces along a motion and the joint reactions (n samples; the leading
    dimension is dropped when one state was given).

    Attributes
    ----------
    tau : (n, k) the torques on rho, phi, psi (N m) and, in the force-driven mode, the force on the
        slide x (N) that make the motion happen: ``M q'' - f_0``, f_0 being f with its gravity,
        inertia and joint-damping terms but without the base's force profile F(t) (and without
        joint torques). So the slide's entry is the whole push along i the motion needs, the
        quantity a designer sizes the slide's actuator by; the part F(t) does not supply is
        ``tau[:, 3] - F(t)``.
    F_cam, F_A2, F_A1 : (n, 3) the joint reaction forces (docs/MODEL.md): on the camera in frame
        C, on arm 2 and motor 3 in B, on arm 1 and motor 2 in A (N).
    lock_index : (n,) ``|sin phi|``.
    """

    tau: FloatArray
    F_cam: FloatArray
    F_A2: FloatArray
    F_A1: FloatArray
    lock_index: FloatArray


def inverse_dynamics(
    params: GimbalParams,
    q: ArrayLike,
    qd: ArrayLike,
    qdd: ArrayLike,
    *,
    t: ArrayLike = 0.0,
    base: Base | None = None,
) -> InverseDynamicsResult:
    """The generalized forces ``M(q, t) q'' - f_0(q, q', t)`` that make the motion happen: f_0
    is the forcing vector of :func:`gimbal_rs.forcing` without the joint torques and, for a
    ForceDrivenBase, without its force profile F(t). The slide's entry (k = 4) is therefore the
    whole force the slide needs along i for this motion, F(t) included (not ``M q'' - f``, which
    would be only what F(t) leaves to find: ``tau[:, 3] - F(t)``).

    Parameters
    ----------
    params : GimbalParams
    q, qd, qdd : (k,) or (n, k) coordinates, rates and accelerations (rho, phi, psi[, x]);
        k = 4 for a ForceDrivenBase (the slide x), 3 otherwise.
    t : a time or (n,) times (s); the base's pose, rates and accelerations are taken there.
    base : FixedBase (default), ForceDrivenBase or PrescribedBase.

    Returns
    -------
    InverseDynamicsResult
        Torques (and the slide's force) and the joint reaction forces; driving
        :func:`gimbal_rs.simulate` with these torques (and force) reproduces the motion.

    Raises
    ------
    InvalidParameterError
        Wrong shapes, non-finite values.
    """
    params = _check_params(params)
    base = _check_base(FixedBase() if base is None else base)
    k = base.n_coords
    qa, one = _rows("q", q, k)
    qda, _ = _rows("qd", qd, k)
    qdda, _ = _rows("qdd", qdd, k)
    n = qa.shape[0]
    if qda.shape[0] != n or qdda.shape[0] != n:
        raise InvalidParameterError(
            f"q, qd, qdd: the same number of rows expected, got {n}, {qda.shape[0]}, "
            f"{qdda.shape[0]}"
        )
    ta = _times(t, n)
    out = _core.inverse_dynamics(
        params.to_array(), base.spec(), ta, _flat(qa), _flat(qda), _flat(qdda)
    )
    pick = (lambda a: a[0]) if one else (lambda a: a)
    return InverseDynamicsResult(
        tau=pick(out["tau"]), F_cam=pick(out["F_cam"]), F_A2=pick(out["F_A2"]),
        F_A1=pick(out["F_A1"]), lock_index=pick(out["lock_index"]),
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# Inverse kinematics
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointAngles:
    """Joint angles along a sequence of targets (n samples; the leading dimension is dropped
    when one target was given).

    Attributes
    ----------
    q : (n, 3) (rho, phi, psi), rad, continuous along the samples (each takes the branch and the
        whole turns nearest the previous sample's).
    alternate : (n, 3) the other branch, ``(rho + pi, -phi, psi + pi)`` (the same orientation).
    flagged : (n,) bool: at gimbal lock (camera angles; only rho + psi is defined there, rho was
        kept at its previous value) or in the pointing keyhole (the lens along arm 1, where phi
        does not move the lens; phi was kept).
    lock_index : (n,) ``|sin phi|``.
    pointing_index : (n,) the pointing index of the solution (see :func:`pointing_index`).
    """

    q: FloatArray
    alternate: FloatArray
    flagged: NDArray[np.bool_]
    lock_index: FloatArray
    pointing_index: FloatArray


def _angles(out: _core._Angles, r_h: FloatArray, one: bool,
            joints: tuple[bool, bool, bool] = (True, True, True)) -> JointAngles:  # fmt: skip
    idx = _core.pointing_index(_flat(out["q"]), _flat(r_h), list(joints))
    pick = (lambda a: a[0]) if one else (lambda a: a)
    return JointAngles(
        q=pick(out["q"]), alternate=pick(out["alt"]), flagged=pick(out["flagged"]),
        lock_index=pick(out["lock_index"]), pointing_index=pick(idx["pointing_index"]),
    )  # fmt: skip


def camera_angles(
    R_C: ArrayLike,
    base_pose: Base | ArrayLike | None = None,
    *,
    t: ArrayLike = 0.0,
    branch: int = 1,
    near: ArrayLike | None = None,
    at_lock: str = "flag",
    lock_tol: float = LOCK_TOL,
) -> JointAngles:
    """Joint angles that give the camera the world orientation ``R_C``: the z-x-z decomposition
    of ``R_H^T R_C = R_z(rho) R_x(phi) R_z(psi)``.

    Parameters
    ----------
    R_C : (3, 3) or (n, 3, 3) camera orientations (inertial; columns x_C, y_C, z_C).
    base_pose : the handle: None (level, at rest), a Base (its orientation at ``t``), or
        orientations R_H (3, 3) / (n, 3, 3). One target, one time or one handle orientation is
        used for every sample (one orientation held over a moving handle's times, say).
    t : time(s) at which a Base's pose is taken.
    branch : +1 starts on the branch with sin phi >= 0, -1 on the other; ``near`` (3 angles)
        instead starts nearest those angles.
    at_lock : "flag" (keep rho, put the rest in psi, flag the sample) or "raise".
    lock_tol : ``|sin phi|`` at or below this is lock.

    Raises
    ------
    InvalidParameterError
        A matrix that is not a rotation (not orthonormal, a reflection, not finite), a target at
        lock with ``at_lock="raise"``, wrong shapes.
    """
    rc, one = _mats("R_C", R_C)
    if not isinstance(at_lock, str) or at_lock not in ("flag", "raise"):
        raise InvalidParameterError(f"at_lock = {at_lock!r}: expected 'flag' or 'raise'")
    rc, rh = _samples(rc, t, base_pose)
    one = one and rc.shape[0] == 1
    out = _core.camera_angles(
        _flat(rc), _flat(rh), branch=_branch(branch), near=_near(near), at_lock=at_lock,
        lock_tol=_tol(lock_tol),
    )  # fmt: skip
    return _angles(out, rh, one)


def pointing_angles(
    d: ArrayLike,
    base_pose: Base | ArrayLike | None = None,
    *,
    strategy: str = "hold-rho",
    rho: float = 0.0,
    azimuth: float = 0.0,
    t: ArrayLike = 0.0,
    branch: int = 1,
    near: ArrayLike | None = None,
    lock_tol: float = LOCK_TOL,
) -> JointAngles:
    """Joint angles that point the lens (x_C) along the world direction(s) ``d``.

    Pointing fixes two of the three angles; ``strategy`` fixes the third:

    * ``"hold-rho"``: motor 1 stays at ``rho`` (relative to the handle); phi and psi point.
    * ``"level"``: the camera's horizon stays level (y_C horizontal, z_C upward). Pointing
      straight up or down has no level horizon: InvalidParameterError.
    * ``"track-aligned"``: rho is turned once, at the first sample, so that arm 1 (x_A) heads
      along the world ``azimuth`` (rad from i towards j, e.g. a flight track), then held; phi
      and psi point. An overhead pass along the track then needs no fast rho.

    Parameters are as in :func:`camera_angles`; ``d`` is (3,) or (n, 3), any non-zero length.

    Raises
    ------
    InvalidParameterError
        A direction of zero length, a target the strategy cannot reach (level and vertical; a
        track azimuth across which the handle's axis lies), bad rotations or shapes.
    """
    da, one = _rows("d", d, 3)
    if not isinstance(strategy, str) or strategy not in STRATEGIES:
        raise InvalidParameterError(
            f"strategy = {strategy!r}: expected one of {', '.join(map(repr, STRATEGIES))}"
        )
    da, rh = _samples(da, t, base_pose)
    one = one and da.shape[0] == 1
    out = _core.pointing_angles(
        _flat(da), _flat(rh), strategy, rho=real("rho", rho), azimuth=real("azimuth", azimuth),
        branch=_branch(branch), near=_near(near), lock_tol=_tol(lock_tol),
    )  # fmt: skip
    return _angles(out, rh, one)


def pointing_index(
    q: ArrayLike,
    base_pose: Base | ArrayLike | None = None,
    *,
    t: ArrayLike = 0.0,
    joints: Sequence[bool] = (True, True, True),
) -> FloatArray:
    """The pointing index at joint angles ``q`` ((3,) or (n, 3)): the smallest non-zero singular
    value of the pointing Jacobian ``[a_i x d]`` (a_i the motor axes z_H, x_A, z_B in the world,
    d the lens direction), that is its second singular value (the third is always zero: every
    column is perpendicular to d). Zero where a pointing direction is lost.

    ``joints`` says which motors move (``(True, False, True)``: an azimuth-elevation mount that
    holds phi fixed, for which pointing straight up is a keyhole although it is far from
    orientation lock). Compare the lock index ``|sin phi|``, which measures the full orientation.
    """
    qa, one = _rows("q", q, 3)
    try:
        js = [bool(j) for j in joints] if not isinstance(joints, (str, bytes)) else []
    except (TypeError, ValueError):  # not iterable, or items without a truth value
        js = []
    if len(js) != 3:
        raise InvalidParameterError(f"joints = {joints!r}: expected 3 booleans (rho, phi, psi)")
    qa, rh = _samples(qa, t, base_pose)
    one = one and qa.shape[0] == 1
    out = _core.pointing_index(_flat(qa), _flat(rh), js)
    idx = out["pointing_index"]
    return idx[0] if one else idx


# --------------------------------------------------------------------------------------------
# The stabilised camera: holding a target on a moving handle
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Holding:
    """What keeping the camera on target takes, per motor (rho, phi, psi), at times ``t``.

    Attributes
    ----------
    t : (n,) times (s).
    q, qd, qdd : (n, 3) joint angles (rad), rates (rad/s) and accelerations (rad/s^2).
    tau : (n, 3) joint torques (N m) from :func:`inverse_dynamics` (gravity, inertia and joint
        damping; a motor's own rotor inertia and friction are not included).
    power : (n, 3) mechanical power ``tau * qd`` each motor delivers (W; negative: absorbs).
    lock_index, pointing_index : (n,) along the trajectory.
    F_cam : (n, 3) the force on the camera, in frame C (N).
    slide_acceleration : (n,) on a force-driven base, the slide's acceleration x'' (m/s^2) that
        the base's force F(t) gives while the joints hold the camera (None otherwise).
    exact : True when rates and accelerations are exact (a fixed world orientation, a fixed
        world direction under any strategy, a moving direction given with its rates and rho
        held); False when they are the derivatives of a C2 spline through the sampled joint
        angles, whose end samples are less accurate (the natural spline's ends have zero
        curvature).
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    tau: FloatArray
    power: FloatArray
    lock_index: FloatArray
    pointing_index: FloatArray
    F_cam: FloatArray
    exact: bool
    slide_acceleration: FloatArray | None = None

    @property
    def peak_torque(self) -> FloatArray:
        """Largest |torque| per motor (N m)."""
        out: FloatArray = np.max(np.abs(self.tau), axis=0)  # numpy: an axis reduction is Any
        return out

    @property
    def rms_torque(self) -> FloatArray:
        """Root-mean-square torque per motor over the samples (N m)."""
        out: FloatArray = np.sqrt(np.mean(self.tau**2, axis=0))  # numpy: an axis reduction is Any
        return out

    @property
    def peak_rate(self) -> FloatArray:
        """Largest |joint rate| per motor (rad/s)."""
        out: FloatArray = np.max(np.abs(self.qd), axis=0)  # numpy: an axis reduction is Any
        return out

    @property
    def peak_power(self) -> FloatArray:
        """Largest |mechanical power| per motor (W)."""
        out: FloatArray = np.max(np.abs(self.power), axis=0)  # numpy: an axis reduction is Any
        return out

    @property
    def min_lock_index(self) -> float:
        return float(np.min(self.lock_index))

    @property
    def min_pointing_index(self) -> float:
        return float(np.min(self.pointing_index))

    def summary(self) -> dict[str, object]:
        """The key numbers as plain Python (torques N m, rates deg/s, power W)."""
        per = {
            m: {
                "peak_torque": float(self.peak_torque[i]),
                "rms_torque": float(self.rms_torque[i]),
                "peak_rate_deg_s": math.degrees(float(self.peak_rate[i])),
                "peak_power": float(self.peak_power[i]),
            }
            for i, m in enumerate(_MOTORS)
        }
        return {
            "motors": per,
            "min_lock_index": self.min_lock_index,
            "min_pointing_index": self.min_pointing_index,
            "exact": self.exact,
        }


def _holding_base(base: Base | None) -> Base:
    return _check_base(FixedBase() if base is None else base)


def holding(
    params: GimbalParams,
    base: Base | None,
    target: ArrayLike,
    t: ArrayLike,
    *,
    strategy: str = "level",
    rho: float = 0.0,
    azimuth: float = 0.0,
    branch: int = 1,
    near: ArrayLike | None = None,
    lock_tol: float = LOCK_TOL,
    target_rate: ArrayLike | None = None,
    target_acceleration: ArrayLike | None = None,
) -> Holding:
    """The joint trajectory that keeps the camera on ``target`` while the handle moves as
    ``base`` prescribes, and the torques, rates and power each motor must deliver for it.

    Parameters
    ----------
    params : GimbalParams
    base : the hand's motion: a PrescribedBase (or a FixedBase; None is a level fixed base), or
        a ForceDrivenBase, whose tilt theta(t) the joints follow while its force F(t) moves
        the slide (the camera's orientation does not depend on the slide).
    target : a (3, 3) world orientation to hold still (e.g. :func:`camera_orientation`); or a
        (3,) world direction to keep the lens on; or (n, 3) directions, one per time.
    t : (n,) times (s), increasing.
    strategy, rho, azimuth : how a direction target fixes the third angle (see
        :func:`pointing_angles`). Ignored for an orientation target.
    target_rate, target_acceleration : (n, 3) the time derivatives of (n, 3) directions (of the
        vector itself, any length: e.g. the line of sight to a moving object and its rates):
        with a held-rho strategy the joint rates are then exact; without them they are the
        derivatives of a spline through the sampled joint angles.
    branch, near, lock_tol : as in :func:`camera_angles`.

    Returns
    -------
    Holding
        Per-motor peak and RMS torque, peak rate and power, and the smallest lock and pointing
        indices met along the way.

    Raises
    ------
    InvalidParameterError
        A target that cannot be reached: an orientation at gimbal lock at some time (finite
        joint rates cannot hold it on a moving handle), a level horizon pointing straight up; a
        rotation that is not orthonormal, a zero direction, bad times; a moving direction on a
        force-driven base.
    """
    params = _check_params(params)
    base = _holding_base(base)
    ta = array("t", t).reshape(-1)
    if ta.size < 2 or not np.all(np.isfinite(ta)) or np.any(np.diff(ta) <= 0):
        raise InvalidParameterError("holding: t must be at least 2 finite, increasing times (s)")
    tgt = array("target", target)
    if not isinstance(strategy, str) or strategy not in STRATEGIES:
        raise InvalidParameterError(
            f"strategy = {strategy!r}: expected one of {', '.join(map(repr, STRATEGIES))}"
        )
    if tgt.shape == (3,) and strategy == "level":
        # A fixed direction with a level horizon is a fixed orientation: exact rates.
        q_level = pointing_angles(tgt, None, strategy="level", lock_tol=lock_tol).q
        tgt = _rz(q_level[0]) @ _rx(q_level[1]) @ _rz(q_level[2])
    n = ta.size
    if tgt.shape == (3,):
        tgt = np.broadcast_to(tgt, (n, 3))
        target_rate = target_acceleration = np.zeros((n, 3))
    if tgt.shape not in ((3, 3), (n, 3)):
        raise InvalidParameterError(
            f"target: expected a (3, 3) orientation, a (3,) direction or ({n}, 3) directions "
            f"(one per time), got shape {tgt.shape}"
        )
    rates = (target_rate, target_acceleration)
    if tgt.shape == (n, 3) and (rates[0] is None) != (rates[1] is None):
        raise InvalidParameterError(
            "holding: give both target_rate and target_acceleration, or neither"
        )
    given = tgt.shape == (n, 3) and rates[0] is not None
    if given and strategy == "level":
        raise InvalidParameterError(
            "holding: a moving direction with a level horizon takes its rates from the sampled "
            "joint angles; leave target_rate and target_acceleration out"
        )
    if tgt.shape == (3, 3) or given:
        if tgt.shape == (3, 3):
            out = _core.hold_orientation(
                params.to_array(), base.spec(), ta, _flat(tgt), branch=_branch(branch),
                near=_near(near), lock_tol=_tol(lock_tol),
            )  # fmt: skip
        else:
            dr = [_rows(k, v, 3)[0] for k, v in zip(("target_rate", "target_acceleration"),
                                                   rates, strict=True)]  # fmt: skip
            if any(x.shape != (n, 3) for x in dr):
                raise InvalidParameterError(
                    f"target_rate, target_acceleration: expected ({n}, 3) each (one per time)"
                )
            out = _core.hold_direction(
                params.to_array(), base.spec(), ta, _flat(tgt), _flat(dr[0]), _flat(dr[1]),
                strategy, rho=real("rho", rho), azimuth=real("azimuth", azimuth),
                branch=_branch(branch), near=_near(near), lock_tol=_tol(lock_tol),
            )  # fmt: skip
        q, qd, qdd = out["q"], out["qd"], out["qdd"]
        tau, f_cam, lock = out["tau"][:, :3], out["F_cam"], out["lock_index"]
        xdd = out.get("xdd")
        exact = True
    else:
        if isinstance(base, ForceDrivenBase):
            raise InvalidParameterError(
                "holding: on a force-driven base, give a fixed orientation or direction, or the "
                "moving direction's target_rate and target_acceleration (with rho held)"
            )
        xdd = None
        ang = pointing_angles(
            tgt, base, strategy=strategy, rho=rho, azimuth=azimuth, t=ta, branch=branch,
            near=near, lock_tol=lock_tol,
        )  # fmt: skip
        if np.any(ang.flagged):
            i = int(np.argmax(ang.flagged))
            what = (
                "gimbal lock" if strategy == "level" else "the pointing keyhole (lens along arm 1)"
            )
            raise InvalidParameterError(
                f"holding: the target passes through {what} at t = {ta[i]:g} s, where the "
                "joint rates are unbounded; choose another strategy or keep the target off it"
            )
        q = ang.q
        qd = np.empty_like(q)
        qdd = np.empty_like(q)
        for i in range(3):
            _, qd[:, i], qdd[:, i] = _profiles.spline(ta, q[:, i]).derivatives(ta)
        res = inverse_dynamics(params, q, qd, qdd, t=ta, base=base)
        tau, f_cam, lock = res.tau, res.F_cam, res.lock_index
        exact = False
    rh = _handle(base, ta, params)
    idx = _core.pointing_index(_flat(q), _flat(rh), [True, True, True])["pointing_index"]
    return Holding(
        t=ta, q=q, qd=qd, qdd=qdd, tau=tau, power=tau * qd, lock_index=lock,
        pointing_index=idx, F_cam=f_cam, exact=exact, slide_acceleration=xdd,
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# Linearisation and natural frequencies
# --------------------------------------------------------------------------------------------
def linearize(
    params: GimbalParams,
    q: ArrayLike,
    qd: ArrayLike | None = None,
    *,
    base: Base | None = None,
    t: float = 0.0,
    tau: ArrayLike = (0.0, 0.0, 0.0),
    motors: Motor | Sequence[Motor | None] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """The state-space matrices of the gimbal about ``(q, qd)`` at time ``t``:
    ``d/dt (dq, dqd) = A (dq, dqd) + B dtau``, state ``(q, qd)`` (2k), input the three joint
    torques about ``tau``.

    Exact: forward-mode dual numbers evaluate the kernel's ``q'' = M^-1 (f + tau)`` with its
    derivatives (no finite-difference step). Joint damping is in A.

    ``motors`` (a ``gimbal_rs.control.Motor`` on every joint, or three, Motor or None each, as
    :func:`gimbal_rs.simulate` takes them): the plant the motors make, open loop. Each rotor's
    inertia (``armature``) adds to M, viscous friction to the damping, and the smoothed Coulomb
    friction ``coulomb qd / sqrt(qd**2 + coulomb_width**2)`` enters with its slope at ``qd``
    (at rest ``coulomb / coulomb_width``: the damping a small motion through zero speed sees in
    the simulation); ``tau`` is the motor command, whose slope through the torque limit is 1 inside
    it and 0 beyond. A controller is not part of A: :func:`gimbal_rs.control.analyze` closes the
    loop.

    With some compliant motor (``Motor(stiffness=K, stiffness_damping=c)``) the state is
    ``(q, qd, theta, theta_dot)``, 2k + 6: the three rotor angles and rates after the links',
    linearised with every rotor at its link (``theta = q``, ``theta_dot = qd``: the springs
    unloaded). A compliant joint's rotor (inertia ``armature``, not added to M) carries the
    motor's torque and friction and is joined to its link by ``K (theta - q) + c (theta_dot -
    qd)``: B enters at the compliant rotors' rows (and at the links' of the rigid joints). A
    rigid joint's rotor pair follows its link (its rows are the link's rate and acceleration;
    two zero eigenvalues each).

    Returns
    -------
    A : (2k, 2k), or (2k + 6, 2k + 6) with a compliant motor
    B : (2k, 3), or (2k + 6, 3)

    Raises
    ------
    InvalidParameterError
        Bad shapes or values. SingularMassMatrixError: M is singular at ``q``.
    """
    params = _check_params(params)
    base = _check_base(FixedBase() if base is None else base)
    k = base.n_coords
    qa, _ = _rows("q", q, k)
    qda = np.zeros(k) if qd is None else _rows("qd", qd, k)[0][0]
    ta = array("tau", tau, expected="3 torques (rho, phi, psi), N m").reshape(-1)
    if ta.shape != (3,):
        raise InvalidParameterError(
            f"tau = {short(tau)}: expected 3 torques (rho, phi, psi), N m"
        )
    a, b, _ = _core.linearize(
        params.to_array(), base.spec(), _flat(qa[0]), _flat(qda), real("t", t),
        ta.tolist(), control_spec(motors, None),
    )  # fmt: skip
    return a, b


@dataclass(frozen=True)
class Modes:
    """The small-motion modes of the unpowered gimbal about a rest pose ``q``.

    Attributes
    ----------
    q : (3,) the pose linearised about (rad).
    frequency : (m,) undamped natural frequencies ``|lambda| / 2 pi`` of the oscillatory modes
        (Hz), ascending.
    damped_frequency : (m,) ``Im(lambda) / 2 pi`` (Hz).
    damping_ratio : (m,) ``-Re(lambda) / |lambda|``.
    shape : (m, 3) the joint-angle part of each mode's eigenvector (normalised, largest entry
        positive and real).
    eigenvalues : (2k,) all eigenvalues of A (1/s); (2k + 6,) with a compliant motor.
    neutral : number of zero eigenvalues (directions nothing restores: rho on a level base, psi
        of a balanced camera; each gives one, or two without joint damping; and two per rigid
        joint's rotor with a compliant motor).
    A : (2k, 2k) the state matrix ((2k + 6, 2k + 6) with a compliant motor).
    """

    q: FloatArray
    frequency: FloatArray
    damped_frequency: FloatArray
    damping_ratio: FloatArray
    shape: FloatArray
    eigenvalues: NDArray[np.complex128]
    neutral: int
    A: FloatArray

    @property
    def period(self) -> FloatArray:
        """Damped periods of the oscillatory modes (s)."""
        return 1.0 / self.damped_frequency

    @property
    def dominant(self) -> tuple[str, ...]:
        """The joint that moves most in each mode ('rho', 'phi' or 'psi')."""
        return tuple(_MOTORS[int(np.argmax(np.abs(v)))] for v in self.shape)


def _still(base: Base, t: float, h0: float) -> Base:
    """The handle held still in its pose at ``t`` (for modes about a rest pose)."""
    if isinstance(base, FixedBase):
        return base
    if isinstance(base, PrescribedBase):
        return PrescribedBase(**{c: float(p(t)) for c, p in base.channels.items()})
    raise InvalidParameterError(
        "natural_frequencies: a force-driven base slides freely and has no rest pose; use a "
        "FixedBase or a PrescribedBase"
    )


def natural_frequencies(
    params: GimbalParams,
    base: Base | None = None,
    *,
    q: ArrayLike | None = None,
    guess: ArrayLike = (0.0, 0.0, 0.0),
    t: float = 0.0,
    motors: Motor | Sequence[Motor | None] | None = None,
) -> Modes:
    """Natural frequencies and damping ratios of the gimbal about a rest pose: ``q``, or the
    static equilibrium :func:`gimbal_rs.equilibrium` finds from ``guess`` with the handle held
    still in ``base``'s pose at ``t``. Unpowered (joint damping only) by default; with
    ``motors``, of the plant the unpowered motors make (their rotor inertia and friction, see
    :func:`linearize`; they do not move the equilibrium, at rest their torque is zero).
    A compliant motor adds its joint's structural modes (the rotor against the link through
    the spring; A is then (2k + 6, 2k + 6), and a rigid joint's rotor adds two zero eigenvalues
    to ``neutral``); ``shape`` is still the links' part.

    The eigenvalues of :func:`linearize`'s exact A; a complex pair is one oscillatory mode.
    """
    from .equilibrium import equilibrium

    params = _check_params(params)
    base = _still(_check_base(FixedBase() if base is None else base), real("t", t), params.h0)
    if q is None:
        qe = np.asarray(equilibrium(params, base, guess=guess, t=0.0), dtype=np.float64)
    else:
        qe = _rows("q", q, 3)[0][0]
        # guess is not used with q, but is checked as equilibrium would: a bad one is refused.
        if array("guess", guess, expected="3 finite angles (rad)", finite=True).size != 3:
            raise InvalidParameterError(f"guess = {short(guess)}: expected 3 finite angles (rad)")
    a, _ = linearize(params, qe, None, base=base, motors=motors)
    lam, vec = np.linalg.eig(a)
    scale = max(1.0, float(np.max(np.abs(lam))))
    tol = 1e-7 * scale
    neutral = int(np.sum(np.abs(lam) < tol))
    osc = [i for i in range(lam.size) if lam[i].imag > tol]
    osc.sort(key=lambda i: abs(lam[i]))
    shapes = []
    for i in osc:
        v = vec[:3, i]
        j = int(np.argmax(np.abs(v)))
        v = v / v[j]
        shapes.append((v.real / np.max(np.abs(v.real))) if np.any(v.real) else v.real)
    w = np.array([abs(lam[i]) for i in osc])
    return Modes(
        q=qe,
        frequency=w / (2 * np.pi),
        damped_frequency=np.array([lam[i].imag for i in osc]) / (2 * np.pi),
        damping_ratio=np.array([-lam[i].real / abs(lam[i]) for i in osc]),
        shape=np.array(shapes).reshape(-1, 3),
        eigenvalues=lam,
        neutral=neutral,
        A=a,
    )


# --------------------------------------------------------------------------------------------
# Holding-torque maps
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HoldingMap:
    """The static torque each motor needs to hold the camera still over a grid of camera
    elevation x roll (heading fixed), on a handle held still.

    Attributes
    ----------
    elevation : (ne,) lens elevations above the horizon (rad).
    roll : (nr,) camera rolls about the lens (rad).
    heading : the lens heading (rad).
    q : (ne, nr, 3) the joint angles, all on the branch ``branch`` (rho = 0 at lock).
    tau : (ne, nr, 3) static torques on rho, phi, psi (N m): gravity only.
    flagged : (ne, nr) bool: at gimbal lock (rho kept; the torques are those of that split).
    lock_index : (ne, nr) ``|sin phi|``.
    """

    elevation: FloatArray
    roll: FloatArray
    heading: float
    q: FloatArray
    tau: FloatArray
    flagged: NDArray[np.bool_]
    lock_index: FloatArray

    @property
    def peak(self) -> FloatArray:
        """Largest |static torque| per motor over the map (N m)."""
        out: FloatArray = np.max(np.abs(self.tau), axis=(0, 1))  # numpy: an axis reduction is Any
        return out


def holding_torque_map(
    params: GimbalParams,
    elevation: ArrayLike,
    roll: ArrayLike,
    *,
    heading: float = 0.0,
    base: Base | None = None,
    branch: int = 1,
    t: float = 0.0,
) -> HoldingMap:
    """The static holding torque of each motor over a grid of camera elevation x roll.

    Parameters
    ----------
    params : GimbalParams (the design).
    elevation, roll : 1-D arrays of angles (rad).
    heading : the lens heading (rad).
    base : the handle's pose (FixedBase by default: level; a PrescribedBase at time ``t``).
    branch : the z-x-z branch of every point (+1: sin phi >= 0, -1: <= 0); the torques of the
        two branches differ (arm 1 on the other side of the handle).
    """
    params = _check_params(params)
    b = _still(_check_base(FixedBase() if base is None else base), real("t", t), params.h0)
    el = array("elevation", elevation).reshape(-1)
    ro = array("roll", roll).reshape(-1)
    if el.size < 1 or ro.size < 1 or not (np.all(np.isfinite(el)) and np.all(np.isfinite(ro))):
        raise InvalidParameterError("holding_torque_map: elevation and roll: finite angles (rad)")
    if el.size * ro.size > MAX_MAP_POINTS:
        raise InvalidParameterError(
            f"holding_torque_map: {el.size} x {ro.size} grid points; at most {MAX_MAP_POINTS} "
            "(a map of a few hundred per axis is finer than any motor needs)"
        )
    rh = _handle(b, np.zeros(1), params)[0]
    hd = real("heading", heading)
    q = np.empty((el.size, ro.size, 3))
    flagged = np.empty((el.size, ro.size), dtype=bool)
    tol = _tol(LOCK_TOL)
    flat_rh = _flat(rh)
    # Each point on the same branch (continuous over the map except at lock itself), not
    # continuous along a row: a row through lock would come out of it on the other branch.
    for i, e in enumerate(el):
        for j, r in enumerate(ro):
            out = _core.camera_angles(
                _flat(camera_orientation(hd, e, r)), flat_rh, branch=_branch(branch),
                lock_tol=tol,
            )  # fmt: skip
            q[i, j] = out["q"][0]
            flagged[i, j] = out["flagged"][0]
    flat = q.reshape(-1, 3)
    zero = np.zeros_like(flat)
    tau = inverse_dynamics(params, flat, zero, zero, base=b).tau.reshape(el.size, ro.size, 3)
    return HoldingMap(
        elevation=el, roll=ro, heading=hd, q=q, tau=tau, flagged=flagged,
        lock_index=np.abs(np.sin(q[..., 1])),
    )  # fmt: skip
