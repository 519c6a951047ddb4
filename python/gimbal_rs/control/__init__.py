"""Motors and controllers, evaluated in the Rust core inside the integrator.

A joint's :class:`Motor` has a torque limit, a rotor inertia (armature, added to the mass
matrix), viscous and Coulomb friction (the Coulomb term smoothed as
``coulomb * qd / sqrt(qd**2 + coulomb_width**2)``, ``coulomb_width`` = 0.01 rad/s by default) and,
optionally, a torque constant and winding resistance for current and electrical power.

Controllers run as firmware does: sampled at ``rate`` Hz with zero-order hold (the integrator
restarts at every sample instant), optionally one sample late (``delay``) and with seeded sensor
noise; ``rate=None`` evaluates the law at every right-hand-side evaluation (continuous, for
comparison: no noise or delay there; its integrators and follow filter are then states of the
ODE, integrated with q and q' under the same tolerances. ``simulate`` runs such a law; Monte
Carlo runs a continuous law without them, and integral action or follow mode sampled).

- :class:`JointPID`: per-joint PID on the encoder angles to reference profiles.
- :class:`AttitudeController`: the camera's IMU (attitude and gyro) fed back in the world frame,
  ``torque = kp e + ki int(e) + kd (w_target - w_C)``, mapped to the joints through the transpose
  of the camera's angular-velocity Jacobian (``tau_i = a_i . torque``, a_i the motor axes);
  targets ``"hold"`` (a world orientation, by default the camera's at the start), ``"follow"``
  (the start orientation turned to follow the handle's heading through a first-order lag of
  ``follow_tau`` s, as hand-held gimbals do) and ``"point"`` (the lens along a direction over
  time; the roll about the lens is left free). Its gains may differ per camera axis (three
  numbers: pitch about y_C, roll about x_C, the lens, and yaw about z_C), and it has the
  firmware's signal chain at the control rate: a gyro :class:`LowPass` and up to three
  :class:`Notch` filters on the gyro, a D-term :class:`LowPass` on the derivative term, and the
  follow target's deadband, expo and speed limit (docs/MODEL.md, "The signal chain").

Every sampled controller also has ``anti_windup`` (conditional integration: the integrators
hold at a sample when the command before saturated a motor) and ``slew_limit`` (N m/s on the
command), and :class:`SensorNoise` has vibration ``tones`` on the gyro.
- :class:`CustomController`: a Python callable ``func(t, y) -> 3 torques`` (``y = [q, qd]`` as
  measured) called at the control rate: the documented slow path for custom designs (each call
  takes the GIL; a 1 kHz controller adds about a microsecond per sample of Python overhead plus
  whatever the function costs).

``feedforward`` adds ``"gravity"`` compensation (the torques that hold the measured angles still)
or ``"computed_torque"`` (the model's inverse dynamics ``M q''_ref - f`` at the measured state) to
any law.

>>> import gimbal_rs as g
>>> from gimbal_rs import control
>>> pid = control.JointPID(kp=2.0, kd=0.2, reference=[0.0, 0.5, 0.0], feedforward="gravity")
>>> r = g.simulate(g.GimbalParams.balanced(), [0, 0.2, 0], [0, 0, 0], (0.0, 2.0),
...                motors=control.Motor(torque_limit=1.0), controller=pid)
>>> round(float(r.q[-1, 1]), 6), round(float(r.control.tau[-1, 1]), 3)  # held against gravity
(0.5, 0.118)
"""

from __future__ import annotations

import abc
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._validate import array, callable_as, count, real, short
from ..errors import (
    ControlRateWarning,
    DestabilisingGainWarning,
    GimbalWarning,
    InvalidParameterError,
    SaturationWarning,
)
from ..profiles import Profile, as_profile

__all__ = [
    "COULOMB_WIDTH",
    "Motor",
    "SensorNoise",
    "LowPass",
    "Notch",
    "Controller",
    "JointPID",
    "AttitudeController",
    "CustomController",
    "ControlResult",
    "control_spec",
    "study_control_spec",
    "CONTROL_VARY_NAMES",
    "CONTROL_VARY_PREFIXES",
    "is_control_name",
    "control_index",
]

FloatArray = NDArray[np.float64]

#: Default smoothing of the Coulomb friction, rad/s (the core's COULOMB_WIDTH).
COULOMB_WIDTH = 0.01
FEEDFORWARDS = ("none", "gravity", "computed_torque")
TARGETS = ("hold", "follow", "point")


def _real(owner: str, name: str, v: object, *, lo: float | None = None,
          inf_ok: bool = False, strict: bool = False) -> float:  # fmt: skip
    return real(f"{owner}: {name}", v, finite=not inf_ok, lo=lo, strict=strict)


def _three(owner: str, name: str, v: object) -> tuple[float, float, float]:
    """One number for all three joints, or three (any array-like, under the one rule)."""
    a = array(f"{owner}: {name}", v, expected="one number or three (rho, phi, psi)")
    if a.ndim == 0:
        f = _real(owner, name, a)
        return (f, f, f)
    if a.shape != (3,):
        raise InvalidParameterError(
            f"{owner}: {name} has shape {a.shape}; give one number or three (rho, phi, psi)"
        )
    x, y, z = (_real(owner, f"{name}[{i}]", a[i]) for i in range(3))
    return (x, y, z)


#: The camera axes of an attitude law's three gains, in order (docs/MODEL.md's frame C).
GAIN_AXES = ("pitch", "roll", "yaw")


def _axes_gain(owner: str, name: str, v: object) -> float | tuple[float, float, float]:
    """An attitude gain: one number (kept as one), or three about the pitch, roll and yaw
    axes."""
    a = array(f"{owner}: {name}", v, expected="one number or three (pitch, roll, yaw)")
    if a.ndim == 0:
        return _real(owner, name, a)
    if a.shape != (3,):
        raise InvalidParameterError(
            f"{owner}: {name} has shape {a.shape}; give one number or three (pitch, roll, yaw)"
        )
    x, y, z = (_real(owner, f"{name}[{i}] ({GAIN_AXES[i]})", a[i]) for i in range(3))
    return (x, y, z)


def _gain_text(g: float | Sequence[float]) -> str:
    """A gain as text: one number (``20``) or three (``(20, 18, 12)``: pitch, roll, yaw or
    rho, phi, psi)."""
    if isinstance(g, (int, float)):
        return f"{g:g}"
    return "(" + ", ".join(f"{x:g}" for x in g) + ")"


def _profiles3(owner: str, name: str, v: object) -> tuple[Profile, Profile, Profile]:
    """Three profiles or numbers: a sequence of them, or an array-like of three numbers."""
    if isinstance(v, Sequence) and not isinstance(v, (str, bytes)):
        items = list(v)
    elif hasattr(v, "__array__") and not isinstance(v, np.generic):
        arr = array(f"{owner}: {name}", v, expected="three profiles or numbers")
        items = list(arr) if arr.ndim == 1 else []
    else:
        raise InvalidParameterError(
            f"{owner}: {name} = {short(v)}: give three profiles or numbers"
        )
    if len(items) != 3:
        raise InvalidParameterError(
            f"{owner}: {name} = {short(v)}: give three profiles or numbers, got {len(items)}"
        )
    a, b, c = (as_profile(x, f"{owner}.{name}[{i}]") for i, x in enumerate(items))
    return (a, b, c)


@dataclass(frozen=True)
class Motor:
    """A joint's motor. Torques N m, rates rad/s.

    Parameters
    ----------
    torque_limit : largest torque delivered (> 0, inf: none); commands beyond are clipped.
    armature : the rotor's inertia about the joint axis, kg m^2 (added to M's diagonal).
    viscous : viscous friction, N m s/rad.
    coulomb : Coulomb friction, N m, smoothed over ``coulomb_width`` rad/s (> 0).
    kt : torque constant, N m/A, for the winding current (None: not reported).
    resistance : winding resistance, ohm (needs kt), for the electrical power
        ``R i**2 + tau * qd`` (the rotor's rate for a compliant joint).
    stiffness : the joint's torsional stiffness K between the rotor and the link, N m/rad
        (finite > 0; None: a rigid joint, the rotor one body with the link). A compliant joint
        needs ``armature > 0``: its rotor is then a body of its own (inertia J = armature, not
        added to M) driven by the motor and by the spring ``K (theta - q) + c (theta' - q')``
        (docs/MODEL.md, "Compliant joints"); the motor's friction acts on the rotor's rate.
    stiffness_damping : the spring's damping c, N m s/rad (>= 0; only with ``stiffness``).
    encoder : what the joint's encoder reads: ``"link"`` (the joint angle q, after the spring)
        or ``"rotor"`` (the rotor angle theta); the same for a rigid joint. The camera's IMU
        reads the links.
    """

    torque_limit: float = math.inf
    armature: float = 0.0
    viscous: float = 0.0
    coulomb: float = 0.0
    coulomb_width: float = COULOMB_WIDTH
    kt: float | None = None
    resistance: float | None = None
    stiffness: float | None = None
    stiffness_damping: float = 0.0
    encoder: str = "link"

    def __post_init__(self) -> None:
        # The numbers' type here (kept as the floats checked: an int beyond double range is
        # inf); their ranges in the core's one rule (Motor::check), which runs check too.
        for n in ("torque_limit", "armature", "viscous", "coulomb", "coulomb_width", "kt",
                  "resistance", "stiffness", "stiffness_damping"):  # fmt: skip
            v = getattr(self, n)
            if v is not None or n not in _OPTIONAL_MOTOR_FIELDS:
                object.__setattr__(self, n, real(f"Motor: {n}", v, finite=False))
        if not isinstance(self.encoder, str):
            raise InvalidParameterError(
                f"Motor: encoder = {short(self.encoder)} must be \"link\" or \"rotor\""
            )
        _core.validate_motor(self.spec())

    @property
    def compliant(self) -> bool:
        """The joint has a spring between the rotor and the link (``stiffness`` given)."""
        return self.stiffness is not None

    def spec(self) -> tuple[float, float, float, float, float, float | None, float | None,
                            float | None, float, str]:  # fmt: skip
        return (float(self.torque_limit), float(self.armature), float(self.viscous),
                float(self.coulomb), float(self.coulomb_width),
                None if self.kt is None else float(self.kt),
                None if self.resistance is None else float(self.resistance),
                None if self.stiffness is None else float(self.stiffness),
                float(self.stiffness_damping), self.encoder)  # fmt: skip


#: The Motor fields that may be None.
_OPTIONAL_MOTOR_FIELDS = ("kt", "resistance", "stiffness")


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the sensors' Gaussian noise, drawn per sample from a stream
    seeded by ``seed``: encoder angle (rad) and rate (rad/s), IMU attitude (rad, a small random
    rotation) and gyro (rad/s); and vibration ``tones`` on the gyro, ``[(hz, amplitude), ...]``:
    each adds ``amplitude sin(2 pi hz t)`` (rad/s; t the sample's time) to the gyro's component
    about each of the camera's three axes x_C, y_C, z_C."""

    encoder: float = 0.0
    encoder_rate: float = 0.0
    attitude: float = 0.0
    gyro: float = 0.0
    seed: int = 0
    tones: Sequence[tuple[float, float]] = ()

    def __post_init__(self) -> None:
        for n in ("encoder", "encoder_rate", "attitude", "gyro"):
            object.__setattr__(self, n, _real("SensorNoise", n, getattr(self, n), lo=0.0))
        object.__setattr__(self, "seed", count("SensorNoise: seed", self.seed, hi=2**64 - 1))
        tones = self.tones
        if isinstance(tones, (str, bytes)) or not isinstance(tones, (Sequence, np.ndarray)):
            raise InvalidParameterError(
                f"SensorNoise: tones = {short(tones)}: give a sequence of (hz, amplitude) pairs"
            )
        out = []
        for k, tone in enumerate(tones):
            a = array(f"SensorNoise: tones[{k}]", tone, shape=(2,), finite=True,
                      expected="(hz, amplitude rad/s)")  # fmt: skip
            hz = _real("SensorNoise", f"tones[{k}] frequency", a[0], lo=0.0, strict=True)
            out.append((hz, _real("SensorNoise", f"tones[{k}] amplitude", a[1])))
        object.__setattr__(self, "tones", tuple(out))

    def spec(self) -> tuple[float, float, float, float, int, list[tuple[float, float]]]:
        return (float(self.encoder), float(self.encoder_rate), float(self.attitude),
                float(self.gyro), int(self.seed), list(self.tones))  # fmt: skip


@dataclass(frozen=True)
class LowPass:
    """A low-pass filter evaluated at the control rate: ``cutoff`` Hz (below the Nyquist
    frequency, half the rate: checked by the controller), ``order`` 1 or 2, and for the second
    order its quality factor ``q`` (0.7071: Butterworth). Discretised by the bilinear transform
    prewarped at the cutoff (docs/MODEL.md, "The signal chain")."""

    cutoff: float
    order: int = 1
    q: float = 1.0 / math.sqrt(2.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "cutoff", _real("LowPass", "cutoff", self.cutoff, lo=0.0,
                                                 strict=True))  # fmt: skip
        if isinstance(self.order, bool) or self.order not in (1, 2):
            raise InvalidParameterError(f"LowPass: order = {short(self.order)} must be 1 or 2")
        object.__setattr__(self, "order", int(self.order))
        object.__setattr__(self, "q", _real("LowPass", "q", self.q, lo=0.0, strict=True))

    def spec(self) -> tuple[int, float, float]:
        return (self.order, float(self.cutoff), float(self.q))


@dataclass(frozen=True)
class Notch:
    """A notch on the gyro at the control rate: ``centre`` and ``width`` Hz (Q = centre /
    width; the centre below the Nyquist frequency, checked by the controller) and ``depth``, the
    attenuation at the centre in dB (in [-200, 0]; e.g. -30)."""

    centre: float
    width: float
    depth: float = -30.0

    def __post_init__(self) -> None:
        for n in ("centre", "width"):
            object.__setattr__(self, n, _real("Notch", n, getattr(self, n), lo=0.0, strict=True))
        d = _real("Notch", "depth", self.depth)
        if not -200.0 <= d <= 0.0:
            raise InvalidParameterError(
                f"Notch: depth = {d:g} dB must be an attenuation in [-200, 0] dB (e.g. -30)"
            )
        object.__setattr__(self, "depth", d)

    def spec(self) -> tuple[float, float, float]:
        return (float(self.centre), float(self.width), float(self.depth))


@dataclass(frozen=True, kw_only=True)
class Controller(abc.ABC):
    """What every controller has: ``rate`` (Hz, None: continuous), a one-sample ``delay``,
    sensor ``noise``, a ``feedforward`` ("none", "gravity" or "computed_torque"),
    ``anti_windup`` (conditional integration: at a sample the integrators hold when the command
    of the sample before exceeded a motor's torque limit; sampled controllers only) and
    ``slew_limit`` (N m/s, > 0; inf: none): each sample's command, law plus feed-forward, moves
    at most ``slew_limit / rate`` from the one before, the first from zero (sampled only).

    Gains are >= 0 for a stabilising law: a negative one is accepted with a
    :class:`~gimbal_rs.errors.DestabilisingGainWarning`. A run whose ``rate`` is below the
    sampled loop's stability limit for its gains warns with a
    :class:`~gimbal_rs.errors.ControlRateWarning` naming the rate it needs (see
    :func:`rate_warning`: the loop linearised at the start, sampled with zero-order hold)."""

    rate: float | None = 1000.0
    delay: bool = False
    noise: SensorNoise = field(default_factory=SensorNoise)
    feedforward: str = "none"
    anti_windup: bool = False
    slew_limit: float = math.inf

    def __post_init__(self) -> None:
        o = type(self).__name__
        if self.rate is not None:
            object.__setattr__(self, "rate", _real(o, "rate", self.rate, lo=0.0, strict=True))
        if not isinstance(self.delay, (bool, np.bool_)):
            raise InvalidParameterError(f"{o}: delay = {self.delay!r} must be True or False")
        object.__setattr__(self, "delay", bool(self.delay))
        if not isinstance(self.noise, SensorNoise):
            raise InvalidParameterError(f"{o}: noise must be a control.SensorNoise")
        if not isinstance(self.feedforward, str) or self.feedforward not in FEEDFORWARDS:
            raise InvalidParameterError(
                f"{o}: feedforward = {self.feedforward!r}: expected one of {FEEDFORWARDS}"
            )
        if not isinstance(self.anti_windup, (bool, np.bool_)):
            raise InvalidParameterError(
                f"{o}: anti_windup = {self.anti_windup!r} must be True or False"
            )
        object.__setattr__(self, "anti_windup", bool(self.anti_windup))
        object.__setattr__(self, "slew_limit", _real(o, "slew_limit", self.slew_limit, lo=0.0,
                                                     strict=True, inf_ok=True))  # fmt: skip
        if self.rate is None:
            needs = (("vibration tones", bool(self.noise.tones)),
                     ("anti_windup", self.anti_windup),
                     ("a slew_limit", self.slew_limit != math.inf))  # fmt: skip
            why = [w for w, on in needs if on]
            if why:
                raise InvalidParameterError(
                    f"{o}: {' and '.join(why)} need a sampled controller: give a rate "
                    "(e.g. 1000.0)"
                )

    @abc.abstractmethod
    def law(self) -> tuple[object, ...]:
        """The law's spec for the core."""

    def spec(self) -> dict[str, object]:
        return {"law": self.law(), "feedforward": self.feedforward,
                "rate": None if self.rate is None else float(self.rate),
                "delay": self.delay, "noise": self.noise.spec(),
                "anti_windup": self.anti_windup,
                "slew_limit": float(self.slew_limit)}  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class JointPID(Controller):
    """Per-joint PID on the encoders: ``kp e + ki int(e) + kd (r' - qd)``, e = r - q.

    Gains are one number for all joints or three (N m/rad, N m/(rad s), N m s/rad); a joint
    with all three gains zero is not driven. ``reference``: three profiles or numbers (rad)."""

    kp: float | Sequence[float] = 0.0
    ki: float | Sequence[float] = 0.0
    kd: float | Sequence[float] = 0.0
    reference: Sequence[Profile | float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        for n in ("kp", "ki", "kd"):
            object.__setattr__(self, n, _three("JointPID", n, getattr(self, n)))
        object.__setattr__(self, "reference", _profiles3("JointPID", "reference",
                                                         self.reference))  # fmt: skip
        _warn_gains(self)

    def law(self) -> tuple[object, ...]:
        return ("joint", list(self.kp), list(self.ki), list(self.kd),  # type: ignore[arg-type]
                [p.spec() for p in self.reference])  # type: ignore[union-attr]  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class AttitudeController(Controller):
    """Camera attitude stabilisation from the camera's IMU (see the module's docstring).

    Parameters
    ----------
    kp, ki, kd : N m/rad, N m/(rad s), N m s/rad: one number, the same about every world axis
        (the world-frame law), or three, about the camera's pitch, roll and yaw axes in that
        order: pitch about y_C, roll about x_C (the lens), yaw about z_C (docs/MODEL.md's
        camera frame C: the camera's own axes, as its IMU's; an upright, level camera, phi =
        0, has z_C vertical, while at phi = 90 deg the camera is turned a quarter turn about
        its lens and y_C is vertical). Three gains act on the camera-axis components of the
        error, the integrators and the rate error; three equal ones give the world-frame law's
        torque.
    target : "hold", "follow" or "point".
    orientation : (3, 3) world rotation to hold (default: the camera's at the start).
    follow_tau : the follow filter's time constant, s.
    direction : for "point", three profiles or numbers (world x, y, z; any non-zero length).
    gyro_lowpass : a :class:`LowPass` on the gyro (None: none).
    notches : up to three :class:`Notch` filters on the gyro, after its low-pass.
    dterm_lowpass : a :class:`LowPass` on the derivative term (the rate error), after them.
    follow_deadband : rad (>= 0): the follow target ignores this much of the handle's heading
        error (the error beyond it is followed).
    follow_expo : 0..1: the heading error (after the deadband), as a fraction n of pi, becomes
        ``pi ((1 - expo) n + expo n**3)``: small errors followed more gently.
    follow_speed : rad/s (> 0; inf: none): the follow target's speed limit.

    The filters are discrete (at the control rate): a continuous controller (``rate=None``)
    refuses them.
    """

    kp: float | tuple[float, float, float] = 0.0
    ki: float | tuple[float, float, float] = 0.0
    kd: float | tuple[float, float, float] = 0.0
    target: str = "hold"
    orientation: ArrayLike | None = None
    follow_tau: float = 0.5
    direction: Sequence[Profile | float] | None = None
    gyro_lowpass: LowPass | None = None
    notches: Sequence[Notch] = ()
    dterm_lowpass: LowPass | None = None
    follow_deadband: float = 0.0
    follow_expo: float = 0.0
    follow_speed: float = math.inf

    def __post_init__(self) -> None:
        super().__post_init__()
        o = "AttitudeController"
        for n in ("kp", "ki", "kd"):
            object.__setattr__(self, n, _axes_gain(o, n, getattr(self, n)))
        _warn_gains(self)
        for n in ("gyro_lowpass", "dterm_lowpass"):
            v = getattr(self, n)
            if v is not None and not isinstance(v, LowPass):
                raise InvalidParameterError(
                    f"{o}: {n} = {short(v)}: give a control.LowPass(cutoff=..., order=1 or 2) "
                    "or None"
                )
        ns = self.notches
        if isinstance(ns, Notch):
            ns = (ns,)
        if not isinstance(ns, Sequence) or isinstance(ns, str) \
                or not all(isinstance(x, Notch) for x in ns):  # fmt: skip
            raise InvalidParameterError(
                f"{o}: notches = {short(self.notches)}: give a sequence of control.Notch"
            )
        object.__setattr__(self, "notches", tuple(ns))
        for n in ("follow_deadband", "follow_expo"):
            object.__setattr__(self, n, _real(o, n, getattr(self, n), lo=0.0))
        if self.follow_expo > 1.0:
            raise InvalidParameterError(
                f"{o}: follow_expo = {self.follow_expo:g} must be in [0, 1] (0: linear, 1: cubic)"
            )
        speed = _real(o, "follow_speed", self.follow_speed, lo=0.0, strict=True, inf_ok=True)
        object.__setattr__(self, "follow_speed", speed)
        # The filters' numbers against the control rate, by the core's one rule.
        _core.chain_coefficients(self.chain_spec(), None if self.rate is None
                                 else float(self.rate))  # fmt: skip
        if not isinstance(self.target, str) or self.target not in TARGETS:
            raise InvalidParameterError(f"{o}: target = {self.target!r}: expected {TARGETS}")
        object.__setattr__(self, "follow_tau", _real(o, "follow_tau", self.follow_tau, lo=0.0,
                                                     strict=True))  # fmt: skip
        if self.orientation is not None:
            r = array(f"{o}: orientation", self.orientation, shape=(3, 3), finite=True,
                      copy=True, expected="a finite 3x3 rotation")  # fmt: skip
            object.__setattr__(self, "orientation", r)
        if self.target == "point":
            if self.direction is None:
                raise InvalidParameterError(f"{o}: target 'point' needs a direction (x, y, z)")
            object.__setattr__(self, "direction", _profiles3(o, "direction", self.direction))
        elif self.direction is not None:
            raise InvalidParameterError(
                f"{o}: direction is the 'point' target's; target {self.target!r} holds or "
                "follows an orientation (drop direction, or use target='point')"
            )

    def gains(self, name: str) -> tuple[float, float, float]:
        """The gain ``name`` ("kp", "ki" or "kd") about the pitch, roll and yaw axes."""
        g = getattr(self, name)
        return (float(g),) * 3 if isinstance(g, float) else g  # type: ignore[no-any-return]

    def chain_spec(self) -> tuple[Any, list[tuple[float, float, float]], Any, float, float,
                                  float]:  # fmt: skip
        """The signal chain's spec for the core."""
        return (None if self.gyro_lowpass is None else self.gyro_lowpass.spec(),
                [n.spec() for n in self.notches],
                None if self.dterm_lowpass is None else self.dterm_lowpass.spec(),
                float(self.follow_deadband), float(self.follow_expo),
                float(self.follow_speed))  # fmt: skip

    def law(self) -> tuple[object, ...]:
        r = None if self.orientation is None else [float(x) for x in
                                                   np.asarray(self.orientation).ravel()]
        d = None if self.direction is None else [p.spec() for p in self.direction]  # type: ignore[union-attr]
        return ("attitude", list(self.gains("kp")), list(self.gains("ki")),
                list(self.gains("kd")), self.target, r, float(self.follow_tau), d,
                self.chain_spec())  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class CustomController(Controller):
    """``func(t, y) -> (tau_rho, tau_phi, tau_psi)`` called at each sample (y = [q, qd] as
    measured, with the noise); sampled only (``rate`` must be given). An exception raised by
    ``func`` stops the run and propagates."""

    func: Callable[[float, FloatArray], ArrayLike]

    def __post_init__(self) -> None:
        super().__post_init__()
        callable_as("CustomController: func", self.func, 2, "func(t, y) -> 3 torques")
        if self.rate is None:
            raise InvalidParameterError(
                "CustomController: a Python controller is sampled: give a rate (e.g. 1000.0)"
            )

    def law(self) -> tuple[object, ...]:
        return ("custom", self.func)


def control_spec(motors: object, controller: object) -> dict[str, object] | None:
    """The core's spec of ``simulate``'s ``motors`` and ``controller`` (None: both off)."""
    if motors is None and controller is None:
        return None
    if motors is None:
        ms: list[Motor | None] = [None, None, None]
    elif isinstance(motors, Motor):
        ms = [motors, motors, motors]
    elif (
        isinstance(motors, Sequence)
        and not isinstance(motors, (str, bytes))
        and len(motors) == 3
        and all(m is None or isinstance(m, Motor) for m in motors)
    ):
        ms = list(motors)
    else:
        raise InvalidParameterError(
            f"motors = {motors!r}: give a control.Motor (on every joint) or three "
            "(Motor or None per joint rho, phi, psi)"
        )
    if controller is not None and not isinstance(controller, Controller):
        if callable(controller):
            controller = CustomController(func=controller)
        else:
            raise InvalidParameterError(
                f"controller = {controller!r}: give a control.JointPID, AttitudeController, "
                "CustomController, or a callable (t, y) -> 3 torques"
            )
    return {"motors": [None if m is None else m.spec() for m in ms],
            "controller": None if controller is None else controller.spec()}  # fmt: skip


#: The control numbers a Monte Carlo study may vary (``vary=`` keys), from the core's
#: ``CONTROL_LAYOUT`` (src/run/montecarlo/control_study.rs): ``motors.<field>`` (every joint
#: with a motor, one draw), ``motors.<joint>.<field>``, ``controller.kp`` (``ki``, ``kd``; a
#: JointPID's gain on all joints), ``controller.kp.<joint>`` (JointPID),
#: ``controller.noise.<sensor>``,
#: ``controller.rate``, ``controller.follow_tau``; and the signal chain's:
#: ``controller.kp.<pitch|roll|yaw>`` (an AttitudeController's gain about one camera axis),
#: ``controller.slew_limit``, ``controller.<gyro_lowpass|dterm_lowpass>.<cutoff|q>``,
#: ``controller.notches.<0|1|2>.<centre|width|depth>`` (a filter the controller has) and
#: ``controller.follow_<deadband|expo|speed>``.
CONTROL_VARY_NAMES: tuple[str, ...] = tuple(_core.CONTROL_LAYOUT)
CONTROL_VARY_PREFIXES = ("motors.", "controller.")


def is_control_name(name: str) -> bool:
    """``name`` is a motor's or the controller's number (a ``vary=`` key for them)."""
    return name.startswith(CONTROL_VARY_PREFIXES)


def control_index(name: str) -> int:
    """The index of a control number in the core's layout, or an InvalidParameterError."""
    if name not in CONTROL_VARY_NAMES:
        raise InvalidParameterError(
            f"vary: {name!r} is not a control number; expected one of "
            f"{', '.join(CONTROL_VARY_NAMES)}"
        )
    return CONTROL_VARY_NAMES.index(name)


def study_control_spec(
    motors: object, controller: object, vary: dict[str, tuple[str, list[float]]]
) -> dict[str, object] | None:
    """The core's spec of a Monte Carlo study's ``motors``, ``controller`` and the laws ``vary``
    of their numbers ({name: law spec}; see :data:`CONTROL_VARY_PREFIXES`); None: motors off.
    A Python controller is refused: the samples run in Rust on all cores."""
    if isinstance(controller, CustomController) or (
        controller is not None and not isinstance(controller, Controller) and callable(controller)
    ):
        raise InvalidParameterError(
            "controller: Monte Carlo runs its samples in Rust on all cores, without Python: use "
            "a control.JointPID or AttitudeController (a custom controller runs in simulate)"
        )
    for k in vary:
        control_index(k)
    spec = control_spec(motors, controller)
    if spec is None:
        if vary:
            raise InvalidParameterError(
                f"vary: {', '.join(vary)} vary motor or controller numbers, but the study has "
                "neither: give motors= (and controller=)"
            )
        return None
    spec["vary"] = list(vary.items())
    # The core's checks too (a drawn gain the law has, what the lanes can run), so that a study
    # file's `gimbal-rs check` refuses what its run would.
    _core.mc_check_control(spec)
    return spec


def _plain(k: str, v: object) -> bool:
    """A controller field as plain metadata: numbers, strings, tables, gains per axis or
    joint and the notches (not profiles or matrices)."""
    if k == "notches":
        return True
    if isinstance(v, (list, tuple)):
        return all(isinstance(x, (int, float)) for x in v)
    return True


def describe(motors: object, controller: object) -> dict[str, object]:
    """The motors and controller as plain data (a study's metadata)."""
    ms = list(motors) if isinstance(motors, (list, tuple)) else [motors] * 3
    return {
        "motors": None if motors is None else
        [asdict(m) if isinstance(m, Motor) else None for m in ms],
        "controller": {
            "kind": type(controller).__name__,
            **{k: v for k, v in asdict(controller).items() if _plain(k, v)},
        } if isinstance(controller, Controller) else None,
    }  # fmt: skip


@dataclass(eq=False)
class ControlResult:
    """The motors' and the controller's outputs of a run, at each output time (n of them).

    Attributes
    ----------
    tau_cmd : (n, 3) commanded torque (controller plus torque profiles), N m.
    tau : (n, 3) delivered torque (the command clipped at the limit), N m.
    saturated : (n, 3) bool, the command beyond the limit.
    friction : (n, 3) friction torque opposing each joint's rate, N m.
    current, power : (n, 3) winding current (A) and electrical power (W); zero for a motor
        without kt (current) or without resistance (power).
    attitude_error : (n,) the camera's angle from the controller's target, rad (the joint
        reference's camera orientation for JointPID; the start orientation without a target):
        ``np.degrees(attitude_error)`` for degrees.
    integral : (n, 3) the law's integrators (rad s).
    target_yaw : (n,) the follow filter's heading, rad (the pointing direction's for "point").

    Every angle is in radians, as everywhere in gimbal_rs (:data:`UNITS`).
    torque_limit : (3,) the motors' limits (N m; inf: no limit or no motor), a constant of the
        run, not a time series.

    With some compliant joint (``Motor(stiffness=...)``; else None):

    rotor_angle, rotor_rate : (n, 3) the rotors' angles theta (rad) and rates theta' (rad/s),
        relative to their stators as q; a rigid joint's are its link's.
    spring_torque : (n, 3) the torque each joint transmits to its link, N m: a compliant
        joint's spring ``K (theta - q) + c (theta' - q')``, a rigid joint's ``tau - friction -
        armature q''``.
    rotor_kinetic, spring_potential : (n,) the compliant rotors' kinetic energy
        ``sum J theta'^2 / 2`` and the springs' ``sum K (theta - q)^2 / 2`` (J), which the run's
        ``T``, ``V`` and ``E`` include.

    :data:`SERIES` names the time series (every field but ``torque_limit``, in order: the
    columns of ``SimulationResult.table``) and :data:`UNITS` their units.
    """

    tau_cmd: FloatArray = field(metadata={"unit": "N m"})
    tau: FloatArray = field(metadata={"unit": "N m"})
    saturated: NDArray[np.bool_] = field(metadata={"unit": "1"})
    friction: FloatArray = field(metadata={"unit": "N m"})
    current: FloatArray = field(metadata={"unit": "A"})
    power: FloatArray = field(metadata={"unit": "W"})
    attitude_error: FloatArray = field(metadata={"unit": "rad"})
    integral: FloatArray = field(metadata={"unit": "rad s"})
    target_yaw: FloatArray = field(metadata={"unit": "rad"})
    torque_limit: FloatArray = field(metadata={"unit": "N m", "constant": True})
    rotor_angle: FloatArray | None = field(default=None, metadata={"unit": "rad"})
    rotor_rate: FloatArray | None = field(default=None, metadata={"unit": "rad/s"})
    spring_torque: FloatArray | None = field(default=None, metadata={"unit": "N m"})
    rotor_kinetic: FloatArray | None = field(default=None, metadata={"unit": "J"})
    spring_potential: FloatArray | None = field(default=None, metadata={"unit": "J"})

    #: The time series, in the order of the table's columns (every field but the constants).
    SERIES: ClassVar[tuple[str, ...]]
    #: Every field's unit (SI; "1": dimensionless).
    UNITS: ClassVar[dict[str, str]]

    @classmethod
    def from_core(cls, d: dict[str, FloatArray], spec: dict[str, object]) -> ControlResult:
        """From the core's dict and the control spec the run was given."""
        motors = spec["motors"]
        assert isinstance(motors, list)
        lim = np.array([math.inf if m is None else m[0] for m in motors], dtype=np.float64)
        # A run without a compliant joint has no rotors (those fields None).
        out = {k: d.get(k) for k in cls.SERIES}
        # The core records the attitude error in degrees; every angle here is in radians.
        out["attitude_error"] = np.radians(d["attitude_error"])
        return cls(**out, torque_limit=lim)  # type: ignore[arg-type]


ControlResult.SERIES = tuple(f.name for f in fields(ControlResult)
                             if not f.metadata.get("constant"))  # fmt: skip
ControlResult.UNITS = {f.name: f.metadata["unit"] for f in fields(ControlResult)}


# -- warnings: a valid run that is almost certainly not what was meant -------------------------
_JOINTS = ("rho", "phi", "psi")


def _warn_gains(c: JointPID | AttitudeController) -> None:
    """A negative gain is accepted (it is a valid law) but warned about: it is positive
    feedback, pushing the camera away from its target."""
    bad = []
    labels = GAIN_AXES if isinstance(c, AttitudeController) else _JOINTS
    for n in ("kp", "ki", "kd"):
        v = getattr(c, n)
        if isinstance(v, tuple):
            bad += [f"{n}[{i}] ({labels[i]}) = {x:g}" for i, x in enumerate(v) if x < 0]
        elif v < 0:
            bad.append(f"{n} = {v:g}")
    if bad:
        warnings.warn(DestabilisingGainWarning(
            f"{type(c).__name__}: {', '.join(bad)} is negative: the law pushes the camera away "
            "from its target (positive feedback) and the loop diverges; gains are >= 0 for a "
            "stabilising controller (the sign convention is torque = kp e + kd e', e = target "
            "- measured)"), stacklevel=4)  # fmt: skip


def _loop_gains(law: tuple[Any, ...], phi: float) -> tuple[FloatArray, FloatArray] | None:
    """The law's PD gains in joint space (Kp, Kd), (3, 3): a JointPID's on the diagonal; an
    AttitudeController's ``kp A^T A`` and ``kd A^T A``, A the motor axes (z_H, x_A, z_B),
    whose Gram matrix depends on phi alone (z_H . z_B = cos phi, the others orthogonal); with
    gains per camera axis, the largest of the three (the most demanding axis)."""
    if law[0] == "joint":
        return np.diag(law[1]), np.diag(law[3])
    if law[0] == "attitude":
        c = math.cos(phi)
        gram = np.array([[1.0, 0.0, c], [0.0, 1.0, 0.0], [c, 0.0, 1.0]])
        return float(max(law[1])) * gram, float(max(law[3])) * gram
    return None


def _sampled_radius(a: FloatArray, b: FloatArray, gain: FloatArray, h: float,
                    delay: bool) -> float:  # fmt: skip
    """Spectral radius of the sampled loop ``x' = A x + B u``, ``u = -G x`` held over each
    period h, by the loop analysis's model of the sampled loop (:mod:`.loop`): the plant's
    zero-order hold (``loop._zoh``, exact), the law's command applied at once or, with
    ``delay``, held one period as a state of the loop (``u[n] = r[n]``, ``r[n+1] = cmd[n]``).
    Gains so large that the loop matrix overflows, or a period over which the hold does, give
    inf (unstable at any rate)."""
    from .loop import _zoh

    k = b.shape[1]
    try:
        phi, gam = _zoh(a, b, h)
    except InvalidParameterError:
        return math.inf
    with np.errstate(over="ignore", invalid="ignore"):
        cl = np.block([[phi, gam], [-gain, np.zeros((k, k))]]) if delay else phi - gam @ gain
    if not np.all(np.isfinite(cl)):
        return math.inf
    return float(np.max(np.abs(np.linalg.eigvals(cl))))


def _pd_plant(md: FloatArray, driven: list[int], springs: dict[int, tuple[float, float, float]],
              on_rotor: set[int], kp: FloatArray, kd: FloatArray
              ) -> tuple[FloatArray, FloatArray, FloatArray]:  # fmt: skip
    """The linear loop :func:`rate_warning` samples: ``(A, B, G)`` of ``x' = A x + B u``,
    ``u = -G x``. The state is the driven joints' angles and rates, then, for each driven
    compliant joint (``springs[i] = (J, K, c)``), its rotor's angle and rate: the links of
    condensed inertia ``md`` feel the springs ``K (theta - q) + c (theta' - q')``, the rotors
    ``J theta'' = u - spring`` (docs/MODEL.md, "Compliant joints"), a rigid joint's command
    acts on its link. The law's PD reads each joint's rotor where ``on_rotor`` (a rotor
    encoder), else its link."""
    k = len(driven)
    comp = [n for n, i in enumerate(driven) if i in springs]
    nc = len(comp)
    sel = np.zeros((k, nc))
    for j, n in enumerate(comp):
        sel[n, j] = 1.0
    jr, kk, cc = (np.diag([springs[driven[n]][f] for n in comp]) for f in range(3))
    minv = np.linalg.inv(md)
    jinv = np.linalg.inv(jr) if nc else np.zeros((0, 0))
    z = np.zeros
    spring_q = np.hstack([-sel @ kk @ sel.T, -sel @ cc @ sel.T, sel @ kk, sel @ cc])
    spring_t = np.hstack([kk @ sel.T, cc @ sel.T, -kk, -cc])
    a = np.vstack([
        np.hstack([z((k, k)), np.eye(k), z((k, 2 * nc))]),
        minv @ spring_q,
        np.hstack([z((nc, 2 * k + nc)), np.eye(nc)]),
        jinv @ spring_t,
    ])  # fmt: skip
    rigid = np.diag([0.0 if n in comp else 1.0 for n in range(k)])
    b = np.vstack([z((k, k)), minv @ rigid, z((nc, k)), jinv @ sel.T])
    n_x = 2 * k + 2 * nc
    pos, vel = z((k, n_x)), z((k, n_x))
    for n, i in enumerate(driven):
        if i in springs and i in on_rotor:
            j = comp.index(n)
            pos[n, 2 * k + j], vel[n, 2 * k + nc + j] = 1.0, 1.0
        else:
            pos[n, n], vel[n, k + n] = 1.0, 1.0
    return a, b, kp @ pos + kd @ vel


def _unstable(radius: float) -> bool:
    """A sampled loop of this spectral radius is unstable: the loop analysis's tolerance
    (``loop.STABILITY_TOL``, growth per sample beyond rounding)."""
    from .loop import STABILITY_TOL

    return radius > 1.0 + STABILITY_TOL


#: The highest control rate the rate check searches for a stable one, Hz.
_MAX_RATE = 1e9


def _beyond_one(radius: float) -> str:
    """``radius > 1`` written so that it reads as more than 1 (``1 + 2.2e-16 > 1``, not
    ``1 > 1``, for a loop on the edge)."""
    if f"{radius:.3g}" != "1":
        return f"{radius:.3g} > 1"
    return f"1 + {radius - 1.0:.2g} > 1"


def rate_warning(spec: dict[str, Any], m: FloatArray, phi: float) -> ControlRateWarning | None:
    """The warning for a sampled controller whose rate is too low for its gains, or None.

    The loop is linearised at the start: the joints' rigid-body inertia there (``m``, the mass
    matrix at the initial state, with the rigid motors' armature; a joint without gains and the
    force-driven base's slide are free, and their inertia is condensed out), a compliant
    joint's rotor behind its spring (:func:`_pd_plant`; a joint law then reads the encoder its
    motor names), the law's PD gains in joint space, gravity, friction and the integral action
    left out. Run continuously, such
    a loop is stable for any positive kp and kd. Sampled at ``rate`` with zero-order hold (and
    one sample late with ``delay``), it is stable only while the sampled loop's poles (the
    exact discretisation, :func:`_sampled_radius`) stay inside the unit circle: roughly while
    the period is short against the closed loop's time scales ``sqrt(J / kp)`` and ``J / kd``.
    The threshold is that stability limit itself, no tuning number: outside it the sampled law
    cannot hold the camera whatever the run's length (it rings up until the motors saturate;
    the README's 50 Hz hold loop, kp 20, kd 0.5, is such a case). Only laws that are stable
    continuously are judged (all driven gains > 0)."""
    ctrl = spec.get("controller")
    if not isinstance(ctrl, dict) or ctrl.get("rate") is None:
        return None
    law = ctrl["law"]
    gains = _loop_gains(law, phi)
    if gains is None:
        return None
    kp, kd = gains
    m = np.array(m, dtype=np.float64)
    # A rigid joint's rotor is on M; a compliant one's is a body behind its spring.
    springs: dict[int, tuple[float, float, float]] = {}
    on_rotor: set[int] = set()
    for i, mot in enumerate(spec["motors"]):
        if mot is None:
            continue
        if mot[7] is None:
            m[i, i] += mot[1]
        else:
            springs[i] = (float(mot[1]), float(mot[7]), float(mot[8]))
            if law[0] == "joint" and mot[9] == "rotor":
                on_rotor.add(i)  # a joint law reads its encoders; the attitude law the camera
    driven = [i for i in range(3) if kp[i, i] != 0.0 or kd[i, i] != 0.0]
    free = [i for i in range(len(m)) if i not in driven]
    if not driven:
        return None
    kp, kd = kp[np.ix_(driven, driven)], kd[np.ix_(driven, driven)]
    if np.any(np.linalg.eigvalsh(kp) <= 0.0) or np.any(np.linalg.eigvalsh(kd) <= 0.0):
        return None  # not stable continuously either (or at lock): not the rate's doing
    md = m[np.ix_(driven, driven)]
    if free:
        md = md - m[np.ix_(driven, free)] @ np.linalg.solve(m[np.ix_(free, free)],
                                                           m[np.ix_(free, driven)])  # fmt: skip
    a, b, gain = _pd_plant(md, driven, springs, on_rotor, kp, kd)
    if springs and np.max(np.linalg.eigvals(a - b @ gain).real) > 0.0:
        # A PD across a spring (the link's encoder, the camera's IMU) can be unstable run
        # continuously: not the rate's doing (control.analyze shows it).
        return None
    rate, delay = float(ctrl["rate"]), bool(ctrl["delay"])
    radius = _sampled_radius(a, b, gain, 1.0 / rate, delay)
    if not _unstable(radius):
        return None
    lo, hi = rate, 2.0 * rate  # the stable rate, by doubling then bisection
    while _unstable(_sampled_radius(a, b, gain, 1.0 / hi, delay)) and hi < _MAX_RATE:
        lo, hi = hi, 2.0 * hi
    if _unstable(_sampled_radius(a, b, gain, 1.0 / hi, delay)):
        return ControlRateWarning(
            f"controller rate {rate:g} Hz is too low for its gains: sampled with zero-order hold"
            f"{' and one sample of delay' if delay else ''}, the loop is unstable (its poles "
            f"reach |z| = {_beyond_one(radius)}) and stays so at every rate up to "
            f"{_MAX_RATE:.3g} Hz, "
            "although the same law run continuously holds: lower kp and kd"
        )
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if _unstable(_sampled_radius(a, b, gain, 1.0 / mid, delay)) \
            else (lo, mid)  # fmt: skip
    j = np.diag(md)
    with np.errstate(over="ignore", divide="ignore"):  # a vanishing gain's scale is inf
        scales = "; ".join(
            f"{_JOINTS[i]} sqrt(J/kp) {1e3 * math.sqrt(j[n] / kp[n, n]):.3g} ms, "
            f"J/kd {1e3 * j[n] / kd[n, n]:.3g} ms"
            for n, i in enumerate(driven)
        )
    return ControlRateWarning(
        f"controller rate {rate:g} Hz is too low for its gains: sampled with zero-order hold"
        f"{' and one sample of delay' if delay else ''}, the loop is unstable (its poles reach "
        f"|z| = {_beyond_one(radius)}; {scales} at the start, against a period of "
        f"{1e3 / rate:.3g} ms) although the same law run continuously holds. It is stable from "
        f"about {hi:.3g} Hz: raise rate well above that (1 kHz, as the shipped studies), or "
        "lower kd and kp"
    )


def saturation_warnings(c: ControlResult) -> list[SaturationWarning]:
    """One warning per motor whose command exceeded its limit at every output time."""
    out = []
    if len(c.saturated) >= 2:
        for i, j in enumerate(_JOINTS):
            if c.saturated[:, i].all():
                out.append(SaturationWarning(
                    f"the {j} motor was saturated for the whole run: its command exceeded its "
                    f"torque limit {c.torque_limit[i]:g} N m at every output time, so the "
                    "controller never had authority and the run shows the motor at its limit, "
                    "not the law; raise torque_limit, or lower the gains or the reference step"
                ))  # fmt: skip
    return out


def run_warnings(spec: dict[str, Any], c: ControlResult, m: FloatArray,
                 phi: float) -> list[GimbalWarning]:  # fmt: skip
    """The warnings of a finished run with motors or a controller (``spec`` as
    :func:`control_spec` gives it, ``m`` the mass matrix at the start, ``phi`` its phi)."""
    rate = rate_warning(spec, m, phi)
    return ([rate] if rate is not None else []) + list(saturation_warnings(c))


# The loop analysis (issue 25) builds on the classes above.
from .loop import LoopAnalysis, analyze  # noqa: E402

__all__ += ["analyze", "LoopAnalysis"]

# The auto-tune and motor sizing (issue 25) build on the loop analysis and the Monte Carlo.
from .sizing import SizingBudget, SizingResult, size_motors  # noqa: E402
from .tune import TuneResult, tune  # noqa: E402

__all__ += ["tune", "TuneResult", "size_motors", "SizingBudget", "SizingResult"]
