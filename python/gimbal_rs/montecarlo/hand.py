"""The hand's motion: band-limited components, their default set and recorded motion tables
(see the package docs for the default components and their sources)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import _core
from .._files import csv_table
from .._validate import array, count, short
from ..errors import InvalidParameterError, UnknownNameError
from ._spec import _DEG, CHANNELS
from .distributions import Distribution, _scale, as_distribution, fixed


@dataclass(frozen=True)
class Component:
    """One band-limited component of the hand's motion.

    ``kind`` is ``"band"`` (``terms`` sines, frequencies uniform in ``band`` Hz, random weights),
    ``"harmonics"`` (a ``fundamental`` drawn once per sample, shared by the channels, and its
    ``harmonics`` as (multiple, relative amplitude) pairs) or ``"constant"`` (an offset, e.g. a
    mean tilt). ``amplitude`` is drawn independently per channel; ``quantity`` says whether it is
    a displacement (m, rad) or an acceleration (m/s^2, rad/s^2) bound.
    """

    name: str
    channels: tuple[str, ...]
    amplitude: Distribution
    kind: str = "band"
    band: tuple[float, float] = (1.0, 2.0)
    terms: int = 3
    fundamental: Distribution | None = None
    harmonics: tuple[tuple[float, float], ...] = ((1.0, 1.0),)
    quantity: str = "displacement"

    def __post_init__(self) -> None:
        where = f"disturbance.{self.name}"
        chans = (self.channels,) if isinstance(self.channels, str) else tuple(self.channels)
        bad = [c for c in chans if c not in CHANNELS]
        if bad or not chans:
            raise InvalidParameterError(
                f"{where}.channels = {list(chans)}: expected names from {', '.join(CHANNELS)}"
            )
        object.__setattr__(self, "channels", chans)
        if not isinstance(self.kind, str) or self.kind not in ("band", "harmonics", "constant"):
            raise InvalidParameterError(
                f"{where}.kind = {self.kind!r}: expected 'band', 'harmonics' or 'constant'"
            )
        if not isinstance(self.quantity, str) or self.quantity not in ("displacement",
                                                                        "acceleration"):
            raise InvalidParameterError(
                f"{where}.quantity = {self.quantity!r}: expected 'displacement' or 'acceleration'"
            )
        object.__setattr__(self, "amplitude", as_distribution(self.amplitude, f"{where}.amplitude"))
        lo, hi = array(f"{where}.band", self.band, shape=(2,),
                       expected="(low, high) frequencies in Hz").tolist()  # fmt: skip
        if self.kind == "band" and not (0 < lo <= hi < math.inf):
            raise InvalidParameterError(f"{where}.band = [{lo}, {hi}]: needs 0 < low <= high (Hz)")
        object.__setattr__(self, "band", (lo, hi))
        if self.kind == "band":
            object.__setattr__(self, "terms", count(f"{where}.terms", self.terms, lo=1, hi=64))
        if self.kind == "harmonics":
            if self.fundamental is None:
                raise InvalidParameterError(f"{where}: a harmonics component needs `fundamental`")
            object.__setattr__(
                self, "fundamental", as_distribution(self.fundamental, f"{where}.fundamental")
            )
            pairs = "[multiple > 0, relative amplitude >= 0] pairs"
            ha = array(f"{where}.harmonics", self.harmonics, shape=(None, 2), expected=pairs)
            hs = tuple((m, r) for m, r in ha.tolist())
            if not hs or any(not (m > 0 and r >= 0) for m, r in hs) or sum(r for _, r in hs) <= 0:
                raise InvalidParameterError(
                    f"{where}.harmonics = {self.harmonics!r}: give [multiple > 0, relative "
                    "amplitude >= 0] pairs, not all zero"
                )
            object.__setattr__(self, "harmonics", hs)

    def spec(self) -> dict[str, Any]:
        if self.kind == "band":
            freq = ("band", [self.band[0], self.band[1], float(self.terms)])
        elif self.kind == "harmonics":
            freq = ("harmonics", [x for mr in self.harmonics for x in mr])
        else:
            freq = ("constant", [])
        return {
            "name": self.name,
            "channels": [CHANNELS.index(c) for c in self.channels],
            "freq": freq,
            "fundamental": (self.fundamental or fixed(0.0)).spec(),
            "amplitude": self.amplitude.spec(),
            "quantity": self.quantity,
        }

    def scaled(self, k: float) -> Component:
        """The same component with its amplitude law scaled by ``k``."""
        return replace(self, amplitude=_scale(self.amplitude, k))

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "channels": list(self.channels),
            "kind": self.kind,
            "amplitude": self.amplitude.to_dict(),
            "quantity": self.quantity,
        }
        if self.kind == "band":
            d.update(band=list(self.band), terms=self.terms)
        if self.kind == "harmonics":
            assert self.fundamental is not None
            d.update(
                fundamental=self.fundamental.to_dict(), harmonics=[list(h) for h in self.harmonics]
            )
        return d


def _default_components() -> tuple[Component, ...]:
    """The default hand model, as the core defines it (``montecarlo::default_components``)."""

    def law(spec: tuple[str, list[float]]) -> Distribution:
        return Distribution(spec[0], tuple(spec[1]))

    out = []
    for c in _core.mc_default_components():
        kw: dict[str, Any] = {"kind": c["kind"], "quantity": c["quantity"]}
        if c["kind"] == "band":
            kw.update(band=c["band"], terms=c["terms"])
        elif c["kind"] == "harmonics":
            kw.update(fundamental=law(c["fundamental"]), harmonics=tuple(c["harmonics"]))
        out.append(Component(c["name"], tuple(c["channels"]), law(c["amplitude"]), **kw))
    return tuple(out)


@dataclass(frozen=True)
class DisturbanceModel:
    """The hand's motion: components (see the module docs) and an optional recorded table.

    ``DisturbanceModel.default()`` is tremor + holding/shutter + walking + slow rotations;
    ``.standing()`` drops walking; ``.none()`` holds the handle still.
    """

    components: tuple[Component, ...] = field(default_factory=_default_components)
    recorded: tuple[Any, ...] | None = None

    def __post_init__(self) -> None:
        comps = tuple(self.components)
        names = [c.name for c in comps]
        if len(set(names)) != len(names):
            raise InvalidParameterError(f"disturbance: component names must be unique: {names}")
        object.__setattr__(self, "components", comps)
        if self.recorded is not None:
            from ..profiles import Profile

            rec = tuple(self.recorded) if isinstance(self.recorded, (tuple, list)) else ()
            if len(rec) != 6 or not all(isinstance(p, Profile) for p in rec):
                raise InvalidParameterError(
                    f"disturbance.recorded = {short(self.recorded)}: expected 6 channel profiles "
                    "(px, py, pz, roll, pitch, yaw), e.g. from recorded_motion(...)"
                )
            object.__setattr__(self, "recorded", rec)

    @classmethod
    def default(cls) -> DisturbanceModel:
        return cls()

    @classmethod
    def standing(cls) -> DisturbanceModel:
        return cls().without("walking")

    @classmethod
    def none(cls) -> DisturbanceModel:
        return cls(components=())

    def without(self, *names: str) -> DisturbanceModel:
        unknown = set(names) - {c.name for c in self.components}
        if unknown:
            raise InvalidParameterError(f"disturbance: no component {sorted(unknown)}")
        return replace(self, components=tuple(c for c in self.components if c.name not in names))

    def with_component(self, comp: Component) -> DisturbanceModel:
        """Add ``comp``, or replace the component of the same name."""
        rest = tuple(c for c in self.components if c.name != comp.name)
        return replace(self, components=(*rest, comp))

    def scaled(self, k: float) -> DisturbanceModel:
        """Every component's amplitude scaled by ``k`` (the recorded motion is kept)."""
        return replace(self, components=tuple(c.scaled(k) for c in self.components))

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise UnknownNameError(
            f"no component {name!r}; this model has {', '.join(c.name for c in self.components)}"
        )

    def spec(self) -> tuple[list[dict[str, Any]], list[Any] | None]:
        rec = None if self.recorded is None else [p.spec() for p in self.recorded]
        return [c.spec() for c in self.components], rec

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {c.name: c.to_dict() for c in self.components}
        if self.recorded is not None:
            d["recorded"] = "(table)"
        return d


def recorded_motion(source: str | Path | ArrayLike, *, angle_unit: str = "rad") -> tuple[Any, ...]:
    """Six spline profiles (px, py, pz, roll, pitch, yaw) from a recorded motion table: a CSV
    file with a header ``t, px, py, pz, roll, pitch, yaw`` (m, and rad or deg per
    ``angle_unit``), or an array (m, 7) in that column order. Pass the result as
    ``DisturbanceModel(recorded=...)`` (with ``components=()`` to play it alone)."""
    from .. import profiles

    if isinstance(source, (str, os.PathLike)):
        # The one reader of data files (a regular file of bounded size; not /dev/zero, a FIFO
        # or a folder), whose every refusal is an InvalidParameterError naming the file.
        try:
            cols = csv_table(Path(os.fsdecode(source)), ("t", *CHANNELS))
        except InvalidParameterError as e:
            raise InvalidParameterError(f"recorded motion: {e}") from None
        table = np.stack(cols, axis=1)
    else:
        table = array("recorded motion", source, shape=(None, 7),
                      expected=f"an array (m, 7) of t, {', '.join(CHANNELS)}")  # fmt: skip
    if not isinstance(angle_unit, str) or angle_unit not in ("rad", "deg"):
        raise InvalidParameterError(f"angle_unit = {angle_unit!r}: expected 'rad' or 'deg'")
    k = _DEG if angle_unit == "deg" else 1.0
    t = table[:, 0]
    return tuple(profiles.spline(t, table[:, 1 + j] * (k if j >= 3 else 1.0)) for j in range(6))
