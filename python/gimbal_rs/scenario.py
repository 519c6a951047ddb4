"""Scenario files (TOML): load and validate them, run their variants, write a study folder.

A scenario is a TOML file holding the parameters (a preset plus overrides), the base mode and its
profiles, joint torques, the initial state (given, or the static equilibrium), the time grid,
solver tolerances and what to plot. It may hold several ``[[variant]]`` tables that override any
of those sections key by key and are run and plotted together. Everything is validated when the
file is loaded, before anything runs: every problem is a :class:`ScenarioError` that names the
file, the key, what was expected and what was found. The code lives in :mod:`gimbal_rs.studies`;
this module gathers its public names.

>>> from gimbal_rs import scenario
>>> "balance" in scenario.builtin_names()
True
"""

from __future__ import annotations

from .studies.catalog import BUILTIN_STUDY, builtin_names, builtin_text
from .studies.loader import load, loads
from .studies.objects import PLOT_KINDS, OutputSpec, Scenario, Variant
from .studies.running import ScenarioRun, VariantRun, run_scenario, run_variant
from .studies.schema import ScenarioError
from .studies.tomlwrite import to_toml
from .studies.writing import run_study, slug, write_study

__all__ = [
    "ScenarioError",
    "Scenario",
    "Variant",
    "OutputSpec",
    "VariantRun",
    "ScenarioRun",
    "PLOT_KINDS",
    "BUILTIN_STUDY",
    "builtin_names",
    "builtin_text",
    "load",
    "loads",
    "run_scenario",
    "run_variant",
    "run_study",
    "write_study",
    "slug",
    "to_toml",
]
