"""Scenario files: from TOML text to a validated :class:`~gimbal_rs.studies.objects.Scenario`.

A scenario file holds the parameters (a preset plus overrides), the base mode and its profiles,
joint torques, the initial state (given, or the static equilibrium), the time grid, solver
tolerances and what to plot. It may hold several ``[[variant]]`` tables that override any of
those sections key by key (a variant that names another base ``mode``, params ``preset`` or
initial ``mode`` starts that table afresh). Everything is checked when the file is loaded, before
anything runs, down to the mass matrix at each variant's start state.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .. import profiles as _profiles
from .._core import SOLVER_DEFAULTS
from ..base import Base, FixedBase, ForceDrivenBase, PrescribedBase
from ..control import config as control_config
from ..errors import GimbalError, InvalidParameterError, SingularMassMatrixError
from ..simulate import METHODS
from . import catalog, sections
from .objects import (
    DEFAULT_FRAMES,
    EXPECT,
    MAX_FRAMES,
    MAX_STILLS,
    PLOT_KINDS,
    DesignerSpec,
    HoldSpec,
    MapSpec,
    OutputSpec,
    Scenario,
    Variant,
)
from .schema import ScenarioError, Validator, parse

if TYPE_CHECKING:
    from ..params import GimbalParams

__all__ = ["load", "loads", "key_listing", "FULL_TURN", "MAX_FRAMES"]

#: Without an ``angle_unit`` line, angles beyond this (rad) are refused: likely degrees.
FULL_TURN = 2.0 * math.pi

_ANGLE_COORDS = ("rho", "phi", "psi")
_BASE_MODES = ("fixed", "force", "prescribed")
_BASE_KEYS = {
    "fixed": ("theta",),
    "force": ("force", "theta"),
    "prescribed": ("px", "py", "pz", "roll", "pitch", "yaw"),
}
_ANGLE_CHANNELS = {"theta", "roll", "pitch", "yaw"}
_SECTIONS = ("params", "base", "initial", "torques", "time", "solver", "motors", "controller")
_TOP_KEYS = (
    "name", "title", "description", "angle_unit", *_SECTIONS, "output", "designer", "tune",
    "variant",
)  # fmt: skip
_VARIANT_KEYS = ("label", "description", "expect", *_SECTIONS)
_STATE_KEYS = ("rho", "phi", "psi", "x", "rho_dot", "phi_dot", "psi_dot", "x_dot")
_INITIAL_MODES = ("given", "equilibrium")
_TORQUE_KEYS = ("rho", "phi", "psi")
_TIME_KEYS = ("t_start", "t_end", "n_out", "dt")
_SOLVER_KEYS = ("rtol", "atol", "first_step", "max_step", "max_steps", "method")
_OUTPUT_KEYS = ("plots", "animate", "stills", "frames", "oscillation", "csv", "view", "follow")
_DEFAULT_N_OUT = 1001
_DESIGNER_KEYS = ("holding_map", "hold", "modes", "n_out")
_HOLDING_MAP_KEYS = ("elevation", "roll", "n", "heading")
_ORIENT = ("heading", "elevation", "roll")
_HOLD_KEYS = ("label", *_ORIENT, "direction", "strategy", "rho", "azimuth")
_EQUILIBRIUM_KEYS = ("mode", "guess")
_MAX_N_OUT = 2_000_001


def load(name_or_path: str | os.PathLike[str]) -> Scenario:
    """Load and validate a scenario: a shipped name (``"balance"``) or a path to a TOML file.

    Raises
    ------
    ScenarioError
        The file is missing, unreadable or invalid; the message names the file and the key.
    """
    c = catalog.find(name_or_path, catalog.SCENARIO)
    return loads(c.text, source=c.source, default_name=c.name, base_dir=c.base_dir)


def loads(
    text: str,
    *,
    source: str = "<string>",
    default_name: str = "scenario",
    base_dir: str | os.PathLike[str] | None = None,
) -> Scenario:
    """Parse and validate scenario TOML ``text``; ``source`` names it in error messages and
    ``base_dir`` is where relative CSV paths start (default: the current folder)."""
    doc = parse(text, source)
    return _Loader(source, Path(base_dir) if base_dir is not None else None).scenario(
        doc, default_name
    )


class _Loader(Validator):
    """Validates one scenario document."""

    def __init__(self, source: str, base_dir: Path | None) -> None:
        super().__init__(source)
        self.base_dir = base_dir
        self.unit = 1.0  # the file's angle unit in rad
        self.unit_given = False

    # -- angles --------------------------------------------------------------------------------
    def angle(self, key: str, value: float) -> float:
        """An angle from the file in rad; without an ``angle_unit`` line, more than a full turn
        is refused (it was probably meant in degrees)."""
        a = value * self.unit
        self.within_a_turn(key, a)
        return a

    def within_a_turn(self, key: str, a: float, what: str = "") -> None:
        if self.unit_given or abs(a) <= FULL_TURN:
            return
        raise self.error(
            key,
            f"{what or f'{a:g}'} rad ({math.degrees(a):.4g} deg) is more than a full turn; "
            'angles are in radians unless the file says otherwise: add angle_unit = "deg" at '
            'the top of the file if these are degrees (or angle_unit = "rad" to keep radians)',
        )

    # -- the document --------------------------------------------------------------------------
    def scenario(self, doc: dict[str, Any], default_name: str) -> Scenario:
        if "design" in doc and "variant" not in doc:
            raise self.error(
                "design",
                "this is a Monte Carlo study file ([[design]]): run it with gimbal-rs montecarlo",
            )
        self.check_keys("", doc, _TOP_KEYS)
        name = self.string("name", doc.get("name", default_name))
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
            raise self.fail("name", "letters, digits, '_', '-' or '.' (it names a folder)", name)
        title = self.string("title", doc.get("title", name))
        description = self.string("description", doc.get("description", "")).strip()
        unit = self.string("angle_unit", doc.get("angle_unit", "rad"), ("rad", "deg"))
        self.unit = math.pi / 180.0 if unit == "deg" else 1.0
        self.unit_given = "angle_unit" in doc
        common = {k: self.table(k, doc[k]) for k in _SECTIONS if k in doc}
        raw_variants = doc.get("variant", [{"label": name}])
        if not isinstance(raw_variants, list) or not raw_variants:
            raise self.fail(
                "variant", "an array of tables ([[variant]]), at least one", raw_variants
            )
        variants: list[Variant] = []
        labels: set[str] = set()
        for i, rv in enumerate(raw_variants):
            key = f"variant[{i}]"
            rv = self.table(key, rv)
            self.check_keys(key, rv, _VARIANT_KEYS)
            if "label" not in rv:
                raise self.missing(
                    f"{key}.label",
                    "a unique label for every variant (it names the legend entry and the data "
                    "file)",
                )
            label = self.string(f"{key}.label", rv["label"])
            if not label.strip() or label in labels:
                raise self.fail(f"{key}.label", "a unique, non-empty label", label)
            labels.add(label)
            variants.append(self.variant(f"variant[{i}] ({label!r})", label, common, rv))
        output = self.output(doc.get("output", {}), variants)
        designer = self.designer(doc["designer"], variants) if "designer" in doc else None
        tune = None
        if "tune" in doc:
            from .tuning import spec

            tune = spec(self, "tune", doc["tune"], variants)
        return Scenario(name, title, description, self.source, tuple(variants), output, designer,
                        tune)  # fmt: skip

    def variant(
        self, key: str, label: str, common: dict[str, dict[str, Any]], rv: dict[str, Any]
    ) -> Variant:
        merged: dict[str, dict[str, Any]] = {}
        for sec in _SECTIONS:
            top = dict(common.get(sec, {}))
            own = self.table(f"{key}.{sec}", rv[sec]) if sec in rv else {}
            # Another base mode, parameter preset or initial mode replaces the scenario's table:
            # its keys belong to the other mode, its overrides to the other preset.
            for s, k, default in (
                ("base", "mode", "fixed"),
                ("params", "preset", "default"),
                ("initial", "mode", "given"),
                ("controller", "kind", "attitude"),
            ):
                if sec == s and k in own and own[k] != top.get(k, default):
                    top = {}
            top.update(own)
            merged[sec] = top
        where = {sec: (f"{key}.{sec}" if sec in rv else sec) for sec in merged}
        expect = self.string(f"{key}.expect", rv.get("expect", "ok"), EXPECT)
        description = self.string(f"{key}.description", rv.get("description", "")).strip()
        params, pcfg = sections.params(self, where["params"], merged["params"])
        t_eval, tcfg = self.time(where["time"], merged["time"])
        base, bcfg = self.base(where["base"], merged["base"], t_eval)
        q0, qd0, icfg = self.initial(where["initial"], merged["initial"], params, base, t_eval)
        torques, qcfg = self.torques(where["torques"], merged["torques"])
        solver = self.solver(where["solver"], merged["solver"])
        motors, mcfg = control_config.motors(self, where["motors"], merged["motors"])
        controller, ccfg = control_config.controller(
            self, where["controller"], merged["controller"], self.unit
        )
        config: dict[str, Any] = {"label": label}
        if description:
            config["description"] = description
        config.update(expect=expect, params=pcfg, base=bcfg, initial=icfg)
        if qcfg:
            config["torques"] = qcfg
        config.update(time=tcfg, solver=dict(solver))
        if mcfg:
            config["motors"] = mcfg
        if ccfg:
            config["controller"] = ccfg
        v = Variant(
            label, params, base, q0, qd0, t_eval, solver, expect, description, config, torques,
            motors=motors, controller=controller,
        )  # fmt: skip
        self.start_state(key, v)
        return v

    def start_state(self, key: str, v: Variant) -> None:
        """Evaluate the equations at the start state (M, f and q'' in the core), so that a
        variant that cannot start fails here, naming the variant, not when it runs."""
        from ..simulate import simulate

        t0 = v.t_span[0]
        kw: dict[str, Any] = {"base": v.base, "torques": v.torques}
        if v.motors is not None or v.controller is not None:
            kw.update(motors=v.motors, controller=v.controller)
        try:
            simulate(v.params, v.q0, v.qd0, (t0, t0), **kw)
        except SingularMassMatrixError as e:
            if v.expect == "singular":
                return
            raise self.error(
                key,
                f"the mass matrix is singular at the start state ({e}); if that is the "
                'finding, say expect = "singular" in this variant',
            ) from None
        except GimbalError as e:
            raise self.error(key, f"cannot start: {e}") from None
        # The run's length matters too: a controller rate that gives more samples over the
        # span than the core runs is refused here, by the rule the run would apply.
        from ..montecarlo.study import check_control_span

        try:
            check_control_span(v.params, v.motors, v.controller, v.t_span[1] - t0)
        except GimbalError as e:
            raise self.error(key, f"cannot run: {e}") from None

    # -- base ----------------------------------------------------------------------------------
    def base(
        self, key: str, t: dict[str, Any], t_eval: NDArray[np.float64]
    ) -> tuple[Base, dict[str, Any]]:
        mode = self.string(f"{key}.mode", t.get("mode", "fixed"), _BASE_MODES)
        allowed = ("mode", *_BASE_KEYS[mode])
        others = sorted({k for m, ks in _BASE_KEYS.items() if m != mode for k in ks} - set(allowed))
        hint = ""
        bad = [k for k in t if k in others]
        if bad:
            modes = [m for m, ks in _BASE_KEYS.items() if bad[0] in ks]
            hint = f"{bad[0]!r} belongs to base mode {' or '.join(map(repr, modes))}"
            if bad[0] == "theta" and mode == "prescribed":
                hint += " (in the prescribed mode the report's tilt theta is 'pitch')"
        self.check_keys(key, t, allowed, hint)
        cfg: dict[str, Any] = {"mode": mode}
        try:
            if mode == "fixed":
                theta = self.angle(f"{key}.theta", self.number(f"{key}.theta", t.get("theta", 0.0)))
                cfg["theta"] = theta
                return FixedBase(theta), cfg
            chans: dict[str, _profiles.Profile] = {}
            for ch in _BASE_KEYS[mode]:
                if ch in t:
                    angle = ch in _ANGLE_CHANNELS
                    prof, pcfg = sections.profile(
                        self, f"{key}.{ch}", t[ch], unit=self.unit if angle else 1.0,
                        base_dir=self.base_dir,
                    )  # fmt: skip
                    if angle:
                        peak = float(np.max(np.abs(prof(t_eval))))
                        self.within_a_turn(f"{key}.{ch}", peak, f"the profile reaches {peak:g}")
                    chans[ch] = prof
                    cfg[ch] = pcfg
            if mode == "force":
                return ForceDrivenBase(**chans), cfg
            return PrescribedBase(**chans), cfg
        except InvalidParameterError as e:
            if isinstance(e, ScenarioError):
                raise
            raise self.error(key, str(e)) from None

    # -- torques -------------------------------------------------------------------------------
    def torques(
        self, key: str, t: dict[str, Any]
    ) -> tuple[tuple[_profiles.Profile, _profiles.Profile, _profiles.Profile] | None, dict]:
        """Joint torques (N m) on rho, phi, psi: numbers or profiles (steps and pulses too)."""
        self.check_keys(key, t, _TORQUE_KEYS)
        if not t:
            return None, {}
        profs: list[_profiles.Profile] = []
        cfg: dict[str, Any] = {}
        for c in _TORQUE_KEYS:
            if c in t:
                p, pcfg = sections.profile(self, f"{key}.{c}", t[c], base_dir=self.base_dir)
                cfg[c] = pcfg
            else:
                p = _profiles.constant(0.0)
            profs.append(p)
        return (profs[0], profs[1], profs[2]), cfg

    # -- initial state -------------------------------------------------------------------------
    def initial(
        self,
        key: str,
        t: dict[str, Any],
        params: GimbalParams,
        base: Base,
        t_eval: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, Any]]:
        mode = self.string(f"{key}.mode", t.get("mode", "given"), _INITIAL_MODES)
        if mode == "equilibrium":
            return self.equilibrium(key, t, params, base, float(t_eval[0]))
        self.check_keys(key, t, ("mode", *_STATE_KEYS))
        n = base.n_coords
        if n == 3:
            for k in ("x", "x_dot"):
                if k in t:
                    raise self.error(
                        f"{key}.{k}",
                        "the base coordinate x exists only in base mode 'force', but this "
                        f"variant's base mode is {base.kind!r}",
                    )
        names = ("rho", "phi", "psi", "x")[:n]
        q0 = np.zeros(n)
        qd0 = np.zeros(n)
        cfg: dict[str, Any] = {}
        for i, c in enumerate(names):
            angle = c in _ANGLE_COORDS
            q = self.number(f"{key}.{c}", t.get(c, 0.0))
            q0[i] = self.angle(f"{key}.{c}", q) if angle else q
            qd0[i] = self.number(f"{key}.{c}_dot", t.get(f"{c}_dot", 0.0)) * (
                self.unit if angle else 1.0
            )
            cfg[c] = float(q0[i])
            cfg[f"{c}_dot"] = float(qd0[i])
        return q0, qd0, cfg

    def equilibrium(
        self, key: str, t: dict[str, Any], params: GimbalParams, base: Base, t0: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, Any]]:
        """At rest in the static equilibrium for the handle's pose at t_start, the search
        starting from ``guess``; resolves to the pose found."""
        from ..equilibrium import equilibrium

        self.check_keys(
            key, t, _EQUILIBRIUM_KEYS, "an equilibrium start is at rest: it takes only a guess"
        )
        if isinstance(base, ForceDrivenBase):
            raise self.error(
                f"{key}.mode",
                "an equilibrium start needs a base that can be held still (fixed or "
                "prescribed); a force-driven base slides freely and has no rest position",
            )
        guess = [
            self.angle(f"{key}.guess[{i}]", g)
            for i, g in enumerate(self.vector(f"{key}.guess", t.get("guess", [0.0] * 3), 3))
        ]
        try:
            q0 = np.asarray(equilibrium(params, base, guess=guess, t=t0), dtype=np.float64)
        except GimbalError as e:
            raise self.error(key, f"no static equilibrium from guess = {guess}: {e}") from None
        qd0 = np.zeros(3)
        cfg = {c: float(q) for c, q in zip(_ANGLE_COORDS, q0, strict=True)}
        cfg.update({f"{c}_dot": 0.0 for c in _ANGLE_COORDS})
        return q0, qd0, cfg

    # -- time and solver -----------------------------------------------------------------------
    def time(self, key: str, t: dict[str, Any]) -> tuple[NDArray[np.float64], dict[str, Any]]:
        self.check_keys(key, t, _TIME_KEYS)
        if "t_end" not in t:
            raise self.missing(
                f"{key}.t_end", "the end time of the run in s (e.g. [time] t_end = 5.0)"
            )
        t0 = self.number(f"{key}.t_start", t.get("t_start", 0.0))
        t1 = self.number(f"{key}.t_end", t["t_end"])
        if not t1 > t0:
            raise self.fail(f"{key}.t_end", f"a time greater than t_start = {t0:g} s", t["t_end"])
        if not math.isfinite(t1 - t0):
            raise self.fail(f"{key}.t_end", "a span t_end - t_start that is a finite number", t1)
        if "n_out" in t and "dt" in t:
            raise self.error(key, "give n_out or dt, not both")
        if "dt" in t:
            dt = self.number(f"{key}.dt", t["dt"], lo=0.0, lo_open=True)
            n = (t1 - t0) / dt + 1
            if n < 2:
                raise self.fail(f"{key}.dt", f"a step smaller than the span {t1 - t0:g} s", dt)
            if n > _MAX_N_OUT:
                raise self.fail(f"{key}.dt", f"at most {_MAX_N_OUT} output points", dt)
            n = int(round(n))
        else:
            n = self.integer(f"{key}.n_out", t.get("n_out", _DEFAULT_N_OUT), lo=2)
        if n > _MAX_N_OUT:
            raise self.fail(f"{key}.n_out", f"at most {_MAX_N_OUT} output points", n)
        return np.linspace(t0, t1, n), {"t_start": t0, "t_end": t1, "n_out": n}

    def solver(self, key: str, t: dict[str, Any]) -> dict[str, float | int | str]:
        self.check_keys(key, t, _SOLVER_KEYS)
        out: dict[str, float | int | str] = {}
        if "method" in t:
            out["method"] = self.string(f"{key}.method", t["method"], METHODS)
        # Numbers here; their ranges by the one rule simulate's options follow (the core's).
        for k in ("rtol", "atol", "first_step", "max_step"):
            if k in t:
                inf = k == "max_step" and t[k] == math.inf  # no limit, as in the API
                out[k] = math.inf if inf else self.number(f"{key}.{k}", t[k])
        if "max_steps" in t:
            out["max_steps"] = self.integer(f"{key}.max_steps", t["max_steps"], lo=-(2**63))
        self.solver_rule(key, {**SOLVER_DEFAULTS, **out})
        return out

    # -- output --------------------------------------------------------------------------------
    def output(self, v: object, variants: list[Variant]) -> OutputSpec:
        t = self.table("output", v)
        self.check_keys("output", t, _OUTPUT_KEYS)
        plots = t.get("plots", list(OutputSpec.plots))
        if not isinstance(plots, list):
            raise self.fail("output.plots", "an array of figure names", plots)
        for i, p in enumerate(plots):
            self.string(f"output.plots[{i}]", p, PLOT_KINDS)
        labels = [v.label for v in variants]
        anim = t.get("animate", False)
        animate: str | None
        if isinstance(anim, bool):
            animate = labels[0] if anim else None
        elif isinstance(anim, str) and anim in labels:
            animate = anim
        else:
            raise self.fail(
                "output.animate",
                f"true, false or a variant label (one of {', '.join(map(repr, labels))})",
                anim,
            )
        if animate is not None and next(v for v in variants if v.label == animate).expect != "ok":
            raise self.fail("output.animate", "a variant that is expected to run", anim)
        stills: list[float] = []
        if t.get("stills"):
            if animate is None:
                raise self.error(
                    "output.stills",
                    "still frames are drawn from the animated variant; set output.animate too",
                )
            if not isinstance(t["stills"], list):
                raise self.fail("output.stills", "an array of times (s)", t["stills"])
            if len(t["stills"]) > MAX_STILLS:
                raise self.fail("output.stills", f"at most {MAX_STILLS} times", len(t["stills"]))
            var = next(v for v in variants if v.label == animate)
            lo, hi = var.t_span
            for i, s in enumerate(t["stills"]):
                x = self.number(f"output.stills[{i}]", s)
                if not lo <= x <= hi:
                    raise self.fail(f"output.stills[{i}]", f"a time within [{lo:g}, {hi:g}] s", s)
                stills.append(x)
        frames = self.integer("output.frames", t.get("frames", DEFAULT_FRAMES), lo=2, hi=MAX_FRAMES)
        osc = self.boolean("output.oscillation", t.get("oscillation", False))
        csv = self.boolean("output.csv", t.get("csv", True))
        for k in ("view", "follow"):
            if k in t and animate is None:
                raise self.error(
                    f"output.{k}",
                    f"the {k} is the animation's and the stills'; set output.animate too",
                )
        view = None
        if "view" in t:
            v = t["view"]
            if not (isinstance(v, list) and len(v) == 2):
                raise self.fail("output.view", "[elevation, azimuth] in degrees", v)
            elev = self.number("output.view[0]", v[0])
            if abs(elev) > 90.0:
                raise self.fail("output.view[0]", "an elevation within [-90, 90] degrees", v[0])
            view = (elev, self.number("output.view[1]", v[1]))
        follow = self.boolean("output.follow", t["follow"]) if "follow" in t else None
        return OutputSpec(tuple(plots), animate, tuple(stills), frames, osc, csv, view, follow)

    # -- designer ------------------------------------------------------------------------------
    def designer(self, v: object, variants: list[Variant]) -> DesignerSpec:
        """``[designer]``: a holding-torque map, camera targets to hold under each variant's
        base motion, and the natural frequencies (see :class:`DesignerSpec`)."""
        t = self.table("designer", v)
        self.check_keys("designer", t, _DESIGNER_KEYS)
        modes = self.boolean("designer.modes", t.get("modes", False))
        n_out = None
        if "n_out" in t:
            n_out = self.integer("designer.n_out", t["n_out"], lo=2, hi=_MAX_N_OUT)
        hmap = None
        if "holding_map" in t:
            hmap = self.holding_map("designer.holding_map", t["holding_map"])
        holds: list[HoldSpec] = []
        raw = t.get("hold", [])
        if not isinstance(raw, list):
            raise self.fail("designer.hold", "an array of tables ([[designer.hold]])", raw)
        labels: set[str] = set()
        for i, h in enumerate(raw):
            spec = self.hold(f"designer.hold[{i}]", h)
            if spec.label in labels:
                raise self.fail(f"designer.hold[{i}].label", "a unique label", spec.label)
            labels.add(spec.label)
            holds.append(spec)
        if not (modes or hmap or holds):
            raise self.error(
                "designer",
                "asks for nothing; give holding_map, [[designer.hold]] or modes = true",
            )
        self.reachable(holds, variants)
        return DesignerSpec(hmap, tuple(holds), modes, n_out)

    def reachable(self, holds: list[HoldSpec], variants: list[Variant]) -> None:
        """Refuse, at load time, a held orientation that meets gimbal lock on some variant's
        handle at some output time (no finite joint rates hold it there)."""
        from .. import designer as D

        for i, h in enumerate(holds):
            if h.orientation is None:
                continue
            target = D.camera_orientation(*h.orientation)
            for v in variants:
                try:
                    D.camera_angles(target, v.base, t=v.t_eval, at_lock="raise")
                except InvalidParameterError as e:
                    raise self.error(
                        f"designer.hold[{i}] ({h.label!r})",
                        f"cannot be held on variant {v.label!r}'s handle: {e}",
                    ) from None

    def holding_map(self, key: str, v: object) -> MapSpec:
        t = self.table(key, v)
        self.check_keys(key, t, _HOLDING_MAP_KEYS)
        grids = []
        for k, default in (("elevation", [-60.0, 60.0]), ("roll", [-90.0, 90.0])):
            lo, hi = self.vector(f"{key}.{k}", t.get(k, default), 2)
            lo, hi = self.angle(f"{key}.{k}[0]", lo), self.angle(f"{key}.{k}[1]", hi)
            if not hi > lo:
                raise self.fail(f"{key}.{k}", "[low, high] with high > low", t.get(k))
            grids.append((lo, hi))
        n = t.get("n", [25, 37])
        if not isinstance(n, list) or len(n) != 2:
            raise self.fail(f"{key}.n", "two grid sizes [elevations, rolls]", n)
        ne = self.integer(f"{key}.n[0]", n[0], lo=2, hi=1000)
        nr = self.integer(f"{key}.n[1]", n[1], lo=2, hi=1000)
        heading = self.angle(f"{key}.heading", self.number(f"{key}.heading", t.get("heading", 0.0)))
        el = tuple(float(x) for x in np.linspace(*grids[0], ne))
        ro = tuple(float(x) for x in np.linspace(*grids[1], nr))
        return MapSpec(el, ro, heading)

    def hold(self, key: str, v: object) -> HoldSpec:
        from ..designer import STRATEGIES

        t = self.table(key, v)
        orient = _ORIENT
        self.check_keys(key, t, _HOLD_KEYS)
        if "label" not in t:
            raise self.missing(f"{key}.label", "a label naming the target")
        label = self.string(f"{key}.label", t["label"])
        if "direction" in t:
            both = [k for k in orient if k in t]
            if both:
                raise self.error(
                    key, f"give a direction or an orientation ({', '.join(orient)}), not both"
                )
            d = self.vector(f"{key}.direction", t["direction"], 3)
            if not np.linalg.norm(d) > 0:
                raise self.fail(f"{key}.direction", "a direction of non-zero length", d)
            strategy = self.string(f"{key}.strategy", t.get("strategy", "level"), STRATEGIES)
            rho = self.angle(f"{key}.rho", self.number(f"{key}.rho", t.get("rho", 0.0)))
            az = self.angle(f"{key}.azimuth", self.number(f"{key}.azimuth", t.get("azimuth", 0.0)))
            return HoldSpec(label, None, (d[0], d[1], d[2]), strategy, rho, az)
        for k in ("strategy", "rho", "azimuth"):
            if k in t:
                raise self.error(f"{key}.{k}", "applies to a direction target only")
        hd, el, ro = (
            self.angle(f"{key}.{k}", self.number(f"{key}.{k}", t.get(k, 0.0))) for k in orient
        )
        return HoldSpec(label, (hd, el, ro))


def key_listing(width: int = 96) -> str:
    """Every key a scenario file may hold, table by table, from the very tuples the loader
    checks keys against (so the help text that shows it cannot leave one out)."""
    import textwrap

    from ..control.config import CONTROLLER_KEYS, CONTROLLER_TABLES, MOTOR_KEYS
    from ..control.tune import TUNE_KEYS
    from . import tuning

    def names(keys: Iterable[str]) -> str:
        return ", ".join(keys)

    base = "; ".join(f'mode = "{m}": {names(k)}' for m, k in _BASE_KEYS.items())
    rows = [
        ("top level", names(k for k in _TOP_KEYS if k not in (*_SECTIONS, "output", "designer",
                                                               "tune", "variant"))),  # fmt: skip
        ("[params]", names(sections.PARAM_KEYS)),
        ("[base]", f"mode ({', '.join(_BASE_MODES)}); {base}"),
        ("[torques]", names(_TORQUE_KEYS)),
        ("[initial]", f"mode ({', '.join(_INITIAL_MODES)}); mode = \"given\": "
                      f"{names(_STATE_KEYS)}; mode = \"equilibrium\": {names(_EQUILIBRIUM_KEYS)}"),
        ("[time]", names(_TIME_KEYS)),
        ("[solver]", names(_SOLVER_KEYS)),
        ("[motors]", f"{names(MOTOR_KEYS)}; or per joint, [motors.rho] [motors.phi] "
                     "[motors.psi] with the same keys"),
        ("[controller]", names(k for k in CONTROLLER_KEYS if k not in CONTROLLER_TABLES)),
        *((f"[controller.{t}]", names(k)) for t, k in CONTROLLER_TABLES.items()),
        ("[output]", names(_OUTPUT_KEYS)),
        ("[[variant]]", f"{names(k for k in _VARIANT_KEYS if k not in _SECTIONS)}, and the "
                        f"tables {names(f'[{s}]' for s in _SECTIONS)}"),
        ("[designer]", names(k for k in _DESIGNER_KEYS if k not in ("holding_map", "hold"))),
        ("[designer.holding_map]", names(_HOLDING_MAP_KEYS)),
        ("[[designer.hold]]", names(_HOLD_KEYS)),
        ("[tune]", names(("free", *TUNE_KEYS, *(k for k in tuning.TABLE_KEYS
                                                 if k != "sizing")))),  # fmt: skip
        ("[tune] spread items", "params (the keys of [params] but preset), motors (the keys "
                                "of [motors] but enabled)"),
        ("[tune.sizing]", names(tuning.SIZING_KEYS) + "; candidates: an array of tables with "
                          "the keys of [motors] but enabled"),
    ]  # fmt: skip
    col = max(len(r[0]) for r in rows) + 2
    lines = []
    for head, keys in rows:
        wrapped = textwrap.wrap(keys, width - col) or [""]
        lines.append(f"{head:<{col}}{wrapped[0]}")
        lines += [" " * col + w for w in wrapped[1:]]
    return "\n".join(lines)

