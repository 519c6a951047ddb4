"""Scenario files (TOML): load and validate them, run their variants, write a study folder.

A scenario is a TOML file holding the parameters (a preset plus overrides), the base mode and its
profiles, joint torques, the initial state (given, or the static equilibrium), the time grid,
solver tolerances and what to plot. It may hold several ``[[variant]]`` tables that override any
of those sections key by key and are run and plotted together. Everything is validated when the
file is loaded, before anything runs: every problem is a :class:`ScenarioError` that names the
file, the key, what was expected and what was found. The code lives in :mod:`gimbal_rs.studies`;
this module gathers its public names.

Keys, by example (every section but ``[designer]`` may also appear in a ``[[variant]]``,
overriding key by key; every key of every table is listed under "Every key" at the end)::

    name = "mine"   title = "..."   description = "..."
    angle_unit = "deg"            # or "rad"; without it an angle beyond a full turn is refused
    [params]     preset = "balanced"   mc = 0.9   camera_offset = [0, 0, 0.1]   damping = 0.002
                 Ic = {box = [0.12, 0.07, 0.08]}   I2 = {cylinder = [0.025, 0.03], axis = "x"}
    [base]       mode = "fixed" | "force" | "prescribed"   theta | force | px py pz roll pitch yaw
    [torques]    rho | phi | psi = a number or a profile (N m)
    [initial]    rho = 10   phi_dot = 5   x = 0.1      # or: mode = "equilibrium", guess = [...]
    [time]       t_start = 0   t_end = 5   n_out = 1001 (or dt = 0.005)
    [solver]     rtol   atol   first_step   max_step   max_steps   method = "RK45" | "DOP853"
    [motors]     torque_limit = 0.5   kt = 0.08   resistance = 6.0   phi = {torque_limit = 0.3}
    [controller] kind = "attitude"   target = "follow"   kp = 2.0   kd = 0.15   rate = 1000
                 noise = {gyro = 1e-4}        # or kind = "joint", reference = {phi = ...}
    [output]     plots = [...]   animate = true | "label"   stills = [...]   frames   csv
                 view = [elevation, azimuth]   follow = true | false   # the 3D view, in degrees
    [[variant]]  label = "..."   expect = "ok" | "singular"   description = "..."
    [designer]   modes = true   n_out = 5001   # per variant: natural frequencies, held targets
                 holding_map = {elevation = [-60, 60], roll = [-90, 90], n = [25, 37], heading = 0}
    [[designer.hold]]  label = "..."   heading elevation roll     # a fixed world orientation
                       # or: direction = [1, 0, -0.5]   strategy = "level" | "hold-rho" (rho)
                       #     | "track-aligned" (azimuth)   (not in [[variant]] tables)

A profile is a number or a table: ``{kind = "sine", amplitude, frequency, phase, offset}``,
``sum_of_sines`` (amplitudes, frequencies, phases; a phase is an angle, in the file's
``angle_unit`` whatever the profile drives), ``smooth_step`` (t0, t1, v0, v1), ``step`` (t0, v1, v0)
and ``pulse`` (values that jump: forces, torques, a controller's reference; never base
motion), ``polynomial`` (coefficients = [c0, c1, ...]),
``constant`` (value), ``spline`` (t and values, or ``file = "hand.csv"`` and ``column``, the
file's path relative to the TOML file, its first row the column names, ``time_column = "t"``),
``sum`` (terms = [...]); each takes ``scale``.

Limits: what a file may make the program read and build is bounded, and beyond a bound the file
is refused with a ScenarioError naming the file and the key. A config file holds at most 1 MiB,
10,000 tables, tables and arrays nested at most 32 levels deep and dotted keys of at most 32
parts; a data file (a spline's ``file``, a Monte Carlo study's ``recorded``) must be a regular
file (not a FIFO, a device such as ``/dev/zero`` or a folder) of at most 32 MiB, its fields at
most 131072 characters long (Python's csv limit).

>>> from gimbal_rs import scenario
>>> "balance" in scenario.builtin_names()
True
"""

from __future__ import annotations

from .studies.catalog import BUILTIN_STUDY, builtin_names, builtin_text
from .studies.loader import key_listing as _key_listing
from .studies.loader import load, loads
from .studies.objects import PLOT_KINDS, OutputSpec, Scenario, Variant
from .studies.running import ScenarioRun, VariantRun, run_scenario, run_variant
from .studies.schema import ScenarioError
from .studies.tomlwrite import to_toml
from .studies.writing import run_study, slug, write_study

if __doc__ is not None:  # the key listing, from the loader's own key lists (python -OO: none)
    __doc__ += (
        "\nEvery key, table by table::\n\n"
        + "\n".join("    " + ln for ln in _key_listing().splitlines())
        + "\n"
    )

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
