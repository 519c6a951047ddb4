"""The ``[motors]`` and ``[controller]`` sections of scenario and study files.

``[motors]`` gives every joint the same motor; ``[motors.rho]`` (``phi``, ``psi``) overrides
keys for one joint; ``enabled = false`` (top level or per joint) leaves joints without a motor::

    [motors]
    torque_limit = 1.5      # N m (inf: none)
    armature = 2e-5         # kg m^2
    viscous = 1e-3          # N m s/rad
    coulomb = 5e-3          # N m, smoothed over coulomb_width (rad/s, default 0.01)
    kt = 0.08               # N m/A (current)
    resistance = 6.0        # ohm (electrical power)
    stiffness = 40.0        # N m/rad: a compliant joint (absent: rigid; needs armature > 0)
    stiffness_damping = 0.01  # N m s/rad (with stiffness)
    encoder = "rotor"       # what the encoder reads: "link" (default) or "rotor"

``[controller]``: ``kind = "attitude" | "joint" | "none"``, ``rate`` (Hz, or ``"continuous"``),
``delay``, ``feedforward`` (``"none"``, ``"gravity"``, ``"computed_torque"``), ``noise = {encoder,
encoder_rate, attitude, gyro, seed}`` and the law's keys: ``kp, ki, kd`` (numbers; three for
``joint``), ``target`` (``hold``, ``follow``, ``point``), ``follow_tau``, ``orientation`` (3x3),
``direction = {x, y, z}`` (profiles) for attitude; ``reference = {rho, phi, psi}`` (profiles, in
the file's angle unit) for joint.

The attitude law's gains may be three numbers each (``kp = [pitch, roll, yaw]``, about the
camera's y_C, x_C and z_C), and its signal chain takes flat keys and sub-tables::

    [controller]
    kp = [20.0, 20.0, 12.0]   # pitch, roll, yaw
    anti_windup = true        # conditional integration (any sampled controller)
    slew_limit = 50.0         # N m/s on the command (any sampled controller)
    follow_deadband = 2.0     # the file's angle unit
    follow_expo = 0.3         # 0..1
    follow_speed = 90.0       # the file's angle unit per second
    noise = {gyro = 1e-3, tones = [[120.0, 0.02]]}  # (Hz, rad/s) on the gyro
    gyro_lowpass = {cutoff = 150.0, order = 2, q = 0.7071}
    dterm_lowpass = {cutoff = 80.0}
    notches = [{centre = 120.0, width = 30.0, depth = -30.0}]  # at most three
"""

from __future__ import annotations

import math
from typing import Any

from ..errors import InvalidParameterError
from . import (
    FEEDFORWARDS,
    TARGETS,
    AttitudeController,
    Controller,
    JointPID,
    LowPass,
    Motor,
    Notch,
    SensorNoise,
)

__all__ = ["MOTOR_KEYS", "CONTROLLER_KEYS", "CONTROLLER_TABLES", "motors", "controller"]

_JOINTS = ("rho", "phi", "psi")
MOTOR_KEYS = ("torque_limit", "armature", "viscous", "coulomb", "coulomb_width", "kt",
              "resistance", "stiffness", "stiffness_damping", "encoder", "enabled")  # fmt: skip
#: The attitude law's signal chain's keys (flat numbers, and the filters' tables).
_CHAIN_KEYS = ("follow_deadband", "follow_expo", "follow_speed", "gyro_lowpass", "dterm_lowpass",
               "notches")  # fmt: skip
CONTROLLER_KEYS = ("kind", "rate", "delay", "feedforward", "noise", "kp", "ki", "kd", "target",
                   "follow_tau", "orientation", "direction", "reference", "anti_windup",
                   "slew_limit", *_CHAIN_KEYS)  # fmt: skip
_KINDS = ("none", "joint", "attitude")
_NOISE_KEYS = ("encoder", "encoder_rate", "attitude", "gyro", "seed", "tones")
_AXES = ("x", "y", "z")
_LOWPASS_KEYS = ("cutoff", "order", "q")
_NOTCH_KEYS = ("centre", "width", "depth")
#: The tables inside ``[controller]`` and the keys each takes.
CONTROLLER_TABLES = {"noise": _NOISE_KEYS, "reference": _JOINTS, "direction": _AXES,
                     "gyro_lowpass": _LOWPASS_KEYS, "dterm_lowpass": _LOWPASS_KEYS}  # fmt: skip


def _motor_value(v: Any, key: str, x: object, name: str) -> Any:
    """A ``[motors]`` key's value: the encoder's name, or a number (:func:`_motor_number`)."""
    if name == "encoder":
        if not isinstance(x, str):
            raise v.error(key, f"encoder = {x!r} must be \"link\" or \"rotor\"")
        return x
    return _motor_number(v, key, x, name)


def _motor_number(v: Any, key: str, x: object, name: str) -> float:
    if name == "torque_limit" and isinstance(x, float) and math.isinf(x) and x > 0:
        return math.inf
    return float(v.number(key, x, lo=0.0, lo_open=name in ("torque_limit", "coulomb_width", "kt",
                                                                  "stiffness")))


def motors(v: Any, key: str, t: dict[str, Any]) -> tuple[list[Motor | None] | None, dict[str, Any]]:
    """The three joints' motors from ``[motors]`` (None: no section, the motors are off) and
    the resolved form."""
    if not t:
        return None, {}
    v.check_keys(key, t, (*MOTOR_KEYS, *_JOINTS))
    common = {k: t[k] for k in MOTOR_KEYS if k in t}
    out: list[Motor | None] = []
    cfg: dict[str, Any] = {}
    for j in _JOINTS:
        own = v.table(f"{key}.{j}", t[j]) if j in t else {}
        v.check_keys(f"{key}.{j}", own, MOTOR_KEYS)
        merged = {**common, **own}
        where = {k: f"{key}.{j}.{k}" if k in own else f"{key}.{k}" for k in merged}
        if not v.boolean(where.get("enabled", key), merged.pop("enabled", True)):
            out.append(None)
            cfg[j] = {"enabled": False}
            continue
        kw = {k: _motor_value(v, where[k], x, k) for k, x in merged.items()}
        try:
            m = Motor(**kw)
        except InvalidParameterError as e:
            raise v.error(f"{key}.{j}", str(e)) from None
        out.append(m)
        cfg[j] = {k: x for k, x in kw.items() if not (isinstance(x, float) and math.isinf(x))}
    if all(m is None for m in out):
        return None, cfg
    return out, cfg


def _gains(v: Any, key: str, t: dict[str, Any], name: str, joint: bool) -> Any:
    x = t.get(name, 0.0)
    if isinstance(x, list):
        return tuple(v.vector(f"{key}.{name}", x, 3))
    return v.number(f"{key}.{name}", x)


def _lowpass(v: Any, key: str, x: object) -> tuple[LowPass, dict[str, Any]]:
    lt = v.table(key, x)
    v.check_keys(key, lt, _LOWPASS_KEYS)
    if "cutoff" not in lt:
        raise v.missing(f"{key}.cutoff", "the cutoff frequency, Hz")
    kw: dict[str, Any] = {"cutoff": v.number(f"{key}.cutoff", lt["cutoff"], lo=0.0, lo_open=True)}
    if "order" in lt:
        kw["order"] = v.integer(f"{key}.order", lt["order"], lo=1, hi=2)
    if "q" in lt:
        kw["q"] = v.number(f"{key}.q", lt["q"], lo=0.0, lo_open=True)
    return LowPass(**kw), kw


def _chain(v: Any, key: str, t: dict[str, Any], unit: float) -> tuple[dict[str, Any],
                                                                      dict[str, Any]]:
    """The attitude law's signal chain keys: the controller's keywords and the resolved form."""
    kw: dict[str, Any] = {}
    cfg: dict[str, Any] = {}
    if "follow_deadband" in t:
        cfg["follow_deadband"] = v.number(f"{key}.follow_deadband", t["follow_deadband"], lo=0.0)
        kw["follow_deadband"] = cfg["follow_deadband"] * unit
    if "follow_expo" in t:
        cfg["follow_expo"] = kw["follow_expo"] = v.number(f"{key}.follow_expo", t["follow_expo"],
                                                          lo=0.0)  # fmt: skip
    if "follow_speed" in t:
        cfg["follow_speed"] = v.number(f"{key}.follow_speed", t["follow_speed"], lo=0.0,
                                       lo_open=True)  # fmt: skip
        kw["follow_speed"] = cfg["follow_speed"] * unit
    for n in ("gyro_lowpass", "dterm_lowpass"):
        if n in t:
            kw[n], cfg[n] = _lowpass(v, f"{key}.{n}", t[n])
    if "notches" in t:
        items = t["notches"]
        if not isinstance(items, list):
            raise v.fail(f"{key}.notches", "a list of {centre, width, depth} tables", items)
        notches, ncfg = [], []
        for k, item in enumerate(items):
            nk = f"{key}.notches[{k}]"
            nt = v.table(nk, item)
            v.check_keys(nk, nt, _NOTCH_KEYS)
            for need in ("centre", "width"):
                if need not in nt:
                    raise v.missing(f"{nk}.{need}", "a frequency, Hz")
            c = {n: v.number(f"{nk}.{n}", nt[n]) for n in _NOTCH_KEYS if n in nt}
            notches.append(Notch(**c))
            ncfg.append(c)
        kw["notches"], cfg["notches"] = notches, ncfg
    return kw, cfg


def controller(
    v: Any, key: str, t: dict[str, Any], unit: float = 1.0
) -> tuple[Controller | None, dict[str, Any]]:
    """The controller of ``[controller]`` (None: no section or ``kind = "none"``) and the
    resolved form; ``unit`` converts the file's angles (a joint reference) to radians."""
    from ..studies import sections

    if not t:
        return None, {}
    v.check_keys(key, t, CONTROLLER_KEYS)
    kind = v.string(f"{key}.kind", t.get("kind", "attitude"), _KINDS)
    if kind == "none":
        return None, {"kind": "none"}
    cfg: dict[str, Any] = {"kind": kind}
    rate_raw = t.get("rate", 1000.0)
    if rate_raw == "continuous":
        rate: float | None = None
    else:
        if isinstance(rate_raw, str):
            raise v.fail(f"{key}.rate", "a rate in Hz > 0, or 'continuous'", rate_raw)
        rate = v.number(f"{key}.rate", rate_raw, lo=0.0, lo_open=True)
    cfg["rate"] = "continuous" if rate is None else rate
    delay = v.boolean(f"{key}.delay", t.get("delay", False))
    ff = v.string(f"{key}.feedforward", t.get("feedforward", "none"), FEEDFORWARDS)
    nt = v.table(f"{key}.noise", t.get("noise", {}))
    v.check_keys(f"{key}.noise", nt, _NOISE_KEYS)
    nkw: dict[str, Any] = {k: v.number(f"{key}.noise.{k}", nt[k], lo=0.0)
                           for k in _NOISE_KEYS[:4] if k in nt}  # fmt: skip
    if "seed" in nt:
        nkw["seed"] = v.integer(f"{key}.noise.seed", nt["seed"], lo=0, hi=2**63 - 1)
    if "tones" in nt:
        tones = nt["tones"]
        if not isinstance(tones, list):
            raise v.fail(f"{key}.noise.tones", "a list of [hz, amplitude] pairs", tones)
        nkw["tones"] = [tuple(v.vector(f"{key}.noise.tones[{k}]", x, 2))
                        for k, x in enumerate(tones)]  # fmt: skip
    cfg.update(delay=delay, feedforward=ff, noise=dict(nkw))
    aw = v.boolean(f"{key}.anti_windup", t.get("anti_windup", False))
    common: dict[str, Any] = {"rate": rate, "delay": delay, "feedforward": ff,
                              "noise": SensorNoise(**nkw), "anti_windup": aw}  # fmt: skip
    cfg["anti_windup"] = aw
    if "slew_limit" in t:
        common["slew_limit"] = cfg["slew_limit"] = v.number(f"{key}.slew_limit", t["slew_limit"],
                                                            lo=0.0, lo_open=True)  # fmt: skip
    joint = kind == "joint"
    gains = {g: _gains(v, key, t, g, joint) for g in ("kp", "ki", "kd")}
    cfg.update(gains)
    try:
        if joint:
            for bad in ("target", "follow_tau", "orientation", "direction", *_CHAIN_KEYS):
                if bad in t:
                    raise v.error(f"{key}.{bad}", "belongs to kind = 'attitude'")
            rt = v.table(f"{key}.reference", t.get("reference", {}))
            v.check_keys(f"{key}.reference", rt, _JOINTS)
            refs = []
            rcfg: dict[str, Any] = {}
            for j in _JOINTS:
                p, pc = sections.profile(v, f"{key}.reference.{j}", rt.get(j, 0.0), unit=unit)
                refs.append(p)
                rcfg[j] = pc
            cfg["reference"] = rcfg
            c: Controller = JointPID(kp=gains["kp"], ki=gains["ki"], kd=gains["kd"],
                                     reference=refs, **common)  # fmt: skip
        else:
            if "reference" in t:
                raise v.error(f"{key}.reference", "belongs to kind = 'joint'")
            target = v.string(f"{key}.target", t.get("target", "hold"), TARGETS)
            tau = v.number(f"{key}.follow_tau", t.get("follow_tau", 0.5), lo=0.0, lo_open=True)
            orientation = None
            if "orientation" in t:
                rows = t["orientation"]
                if not isinstance(rows, list) or len(rows) != 3:
                    raise v.fail(f"{key}.orientation", "a 3x3 rotation matrix", rows)
                orientation = [
                    v.vector(f"{key}.orientation[{i}]", r, 3) for i, r in enumerate(rows)
                ]
                cfg["orientation"] = orientation
            direction = None
            if target == "point":
                dt = v.table(f"{key}.direction", t.get("direction", {}))
                v.check_keys(f"{key}.direction", dt, _AXES)
                if not dt:
                    raise v.missing(f"{key}.direction", "{x = ..., y = ..., z = ...} (profiles)")
                direction = []
                dcfg: dict[str, Any] = {}
                for ax in _AXES:
                    p, pc = sections.profile(v, f"{key}.direction.{ax}", dt.get(ax, 0.0))
                    direction.append(p)
                    dcfg[ax] = pc
                cfg["direction"] = dcfg
            elif "direction" in t:
                raise v.error(f"{key}.direction", "only target = 'point' takes a direction")
            cfg.update(target=target, follow_tau=tau)
            chain, ccfg = _chain(v, key, t, unit)
            cfg.update(ccfg)
            c = AttitudeController(kp=gains["kp"], ki=gains["ki"], kd=gains["kd"], target=target,
                                   orientation=orientation, follow_tau=tau, direction=direction,
                                   **chain, **common)  # fmt: skip
    except InvalidParameterError as e:
        if type(e).__name__ == "ScenarioError":
            raise
        raise v.error(key, str(e)) from None
    return c, cfg
