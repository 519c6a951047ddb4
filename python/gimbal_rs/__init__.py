"""gimbal_rs: fast dynamics of a 2.5-axis hand-held camera gimbal (Rust core, Python studies).

>>> import gimbal_rs as g
>>> r = g.simulate(g.GimbalParams(), [0.3, 0.5, 0.2], [0, 0, 0], (0.0, 1.0))
>>> r.success
True
"""

from __future__ import annotations

from . import control, designer, events, montecarlo, profiles
from ._core import __version__
from .base import Base, FixedBase, ForceDrivenBase, PrescribedBase
from .designer import (
    camera_angles,
    camera_orientation,
    holding,
    holding_torque_map,
    inverse_dynamics,
    linearize,
    natural_frequencies,
    pointing_angles,
    pointing_index,
)
from .equilibrium import EquilibriumInfo, equilibrium
from .errors import (
    ClusterError,
    GimbalError,
    GimbalWarning,
    IntegrationError,
    InvalidParameterError,
    MissingDependencyError,
    OutputFileError,
    SingularMassMatrixError,
    UnknownNameError,
)
from .events import JointStop
from .montecarlo import (
    UNPOWERED_DAMPING,
    DisturbanceModel,
    Initial,
    MonteCarloInterrupted,
    MonteCarloResult,
    monte_carlo,
    run_batch,
)
from .params import GimbalParams, box_inertia, cylinder_inertia
from .simulate import (
    Impact,
    Model,
    SimulationResult,
    forcing,
    mass_and_forcing,
    mass_matrix,
    simulate,
)

__all__ = [
    "__version__",
    "GimbalParams",
    "box_inertia",
    "cylinder_inertia",
    "Base",
    "FixedBase",
    "ForceDrivenBase",
    "PrescribedBase",
    "profiles",
    "events",
    "JointStop",
    "Impact",
    "control",
    "Model",
    "simulate",
    "mass_matrix",
    "forcing",
    "mass_and_forcing",
    "SimulationResult",
    "equilibrium",
    "EquilibriumInfo",
    "designer",
    "inverse_dynamics",
    "camera_orientation",
    "camera_angles",
    "pointing_angles",
    "pointing_index",
    "holding",
    "linearize",
    "natural_frequencies",
    "holding_torque_map",
    "montecarlo",
    "monte_carlo",
    "run_batch",
    "MonteCarloResult",
    "MonteCarloInterrupted",
    "DisturbanceModel",
    "Initial",
    "UNPOWERED_DAMPING",
    "GimbalError",
    "InvalidParameterError",
    "SingularMassMatrixError",
    "IntegrationError",
    "UnknownNameError",
    "OutputFileError",
    "ClusterError",
    "MissingDependencyError",
    "GimbalWarning",
]
