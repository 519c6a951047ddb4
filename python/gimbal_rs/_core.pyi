# Type stubs of the compiled core (src/python/), checked by mypy.stubtest.
from collections.abc import Callable
from typing import Any, NotRequired, TypedDict, final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "__version__",
    "SOLVER_DEFAULTS",
    "SOLVER_MAX_STEPS",
    "MIN_RTOL",
    "check_solver_options",
    "PARAM_LEN",
    "PROFILE_MAX_DEPTH",
    "validate_params",
    "validate_motor",
    "chain_coefficients",
    "mass_and_forcing",
    "profile_eval",
    "simulate",
    "lane_isa",
    "mc_study",
    "mc_batch",
    "equilibrium",
    "MC_STAT_NAMES",
    "MC_TRAJECTORY_NAMES",
    # H9b: the single-sourced Monte Carlo boundary (src/python/montecarlo.rs, src/python/mod.rs)
    "PARAM_LAYOUT",
    "BASE_CHANNELS",
    "COMPLIANCE_OUTPUTS",
    "MOTOR_ENCODERS",
    "CONTROL_LAYOUT",
    "MC_STATUS",
    "mc_validate",
    "mc_check_dist",
    "mc_check_control",
    "mc_default_components",
    # H10: runs (src/python/run.rs)
    "DenseSolution",
    "outputs",
    "CompiledModel",
    # H14: the designer (src/python/designer.rs)
    "DESIGNER_LOCK_TOL",
    "camera_angles",
    "pointing_angles",
    "pointing_index",
    "inverse_dynamics",
    "linearize",
    "hold_orientation",
    "hold_direction",
]

__version__: str
PARAM_LEN: int
PROFILE_MAX_DEPTH: int
class _SolverDefaults(TypedDict):
    rtol: float
    atol: float
    max_step: float
    max_steps: int
    method: str

SOLVER_DEFAULTS: _SolverDefaults
SOLVER_MAX_STEPS: int
MIN_RTOL: float
MC_STAT_NAMES: list[str]
MC_TRAJECTORY_NAMES: list[str]

_Spec = tuple[str, list[float], list[_Spec]]
_BaseSpec = tuple[str, list[_Spec]]
# An event: (kind, g(t, y) for kind "callable" else None, index, value, terminal count,
# direction); a joint stop: (joint, lower, upper, restitution).
_EventSpec = tuple[str, Callable[..., object] | None, int, float, int, float]
_StopSpec = tuple[int, float, float, float]

def check_solver_options(
    rtol: float,
    atol: list[float],
    first_step: float | None,
    max_step: float,
    max_steps: int,
    method: str = "RK45",
) -> None: ...
def validate_params(params: NDArray[np.float64]) -> None: ...
def validate_motor(
    spec: tuple[
        float, float, float, float, float, float | None, float | None, float | None, float, str
    ],
) -> None: ...
def chain_coefficients(
    spec: tuple[
        tuple[int, float, float] | None,
        list[tuple[float, float, float]],
        tuple[int, float, float] | None,
        float,
        float,
        float,
    ],
    rate: float | None,
) -> list[list[float]]: ...
def mass_and_forcing(
    params: NDArray[np.float64],
    base: _BaseSpec,
    q: NDArray[np.float64],
    qd: NDArray[np.float64],
    t: float,
    torques: list[_Spec] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def profile_eval(spec: _Spec, t: NDArray[np.float64]) -> NDArray[np.float64]: ...
def simulate(
    params: NDArray[np.float64],
    base: _BaseSpec,
    q0: NDArray[np.float64],
    qd0: NDArray[np.float64],
    t0: float,
    t1: float,
    *,
    t_eval: NDArray[np.float64] | None = None,
    rtol: float = 1e-06,
    atol: NDArray[np.float64] | None = None,
    first_step: float | None = None,
    max_step: float = ...,
    max_steps: int = 1000000,
    torques: list[_Spec] | None = None,
    method: str = "RK45",
    dense_output: bool = False,
    events: list[_EventSpec] | None = None,
    stops: list[_StopSpec] | None = None,
    control: dict[str, Any] | None = None,  # H13: motors and controller (gimbal_rs.control)
) -> _SimResult: ...
def lane_isa() -> str: ...
def mc_study(
    spec: dict[str, Any],
    seed: int,
    start: int,
    stop: int,
    *,
    threads: int | None = None,
    progress: Callable[[int, int], object] | None = None,
) -> _McResult: ...
def mc_batch(
    params: NDArray[np.float64],
    base: _BaseSpec | list[_BaseSpec],
    q0: NDArray[np.float64],
    qd0: NDArray[np.float64],
    spec: dict[str, Any],
    *,
    threads: int | None = None,
    progress: Callable[[int, int], object] | None = None,
) -> _McResult: ...
def equilibrium(
    params: NDArray[np.float64], base: _BaseSpec, guess: list[float], t: float = 0.0
) -> _Equilibrium: ...

# --- H14: the designer (src/python/designer.rs) ---------------------------------------------
DESIGNER_LOCK_TOL: float

class _Angles(TypedDict):
    q: NDArray[np.float64]
    alt: NDArray[np.float64]
    flagged: NDArray[np.bool_]
    lock_index: NDArray[np.float64]

class _PointingIndex(TypedDict):
    pointing_index: NDArray[np.float64]
    lock_index: NDArray[np.float64]
    d: NDArray[np.float64]

class _InverseDynamics(TypedDict):
    tau: NDArray[np.float64]
    F_cam: NDArray[np.float64]
    F_A2: NDArray[np.float64]
    F_A1: NDArray[np.float64]
    lock_index: NDArray[np.float64]

class _Hold(_InverseDynamics):
    xdd: NotRequired[NDArray[np.float64]]  # a force-driven base: the slide's x''
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    qdd: NDArray[np.float64]

def camera_angles(
    r_c: NDArray[np.float64],
    r_h: NDArray[np.float64],
    *,
    branch: float = 1.0,
    near: list[float] | None = None,
    at_lock: str = "flag",
    lock_tol: float = ...,
) -> _Angles: ...
def pointing_angles(
    d: NDArray[np.float64],
    r_h: NDArray[np.float64],
    strategy: str,
    *,
    rho: float = 0.0,
    azimuth: float = 0.0,
    branch: float = 1.0,
    near: list[float] | None = None,
    lock_tol: float = ...,
) -> _Angles: ...
def pointing_index(
    q: NDArray[np.float64], r_h: NDArray[np.float64], joints: list[bool] = ...
) -> _PointingIndex: ...
def inverse_dynamics(
    params: NDArray[np.float64],
    base: _BaseSpec,
    t: NDArray[np.float64],
    q: NDArray[np.float64],
    qd: NDArray[np.float64],
    qdd: NDArray[np.float64],
) -> _InverseDynamics: ...
def linearize(
    params: NDArray[np.float64],
    base: _BaseSpec,
    q: NDArray[np.float64],
    qd: NDArray[np.float64],
    t: float,
    tau: list[float],
    control: dict[str, Any] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...
def hold_direction(
    params: NDArray[np.float64],
    base: _BaseSpec,
    t: NDArray[np.float64],
    d: NDArray[np.float64],
    d_rate: NDArray[np.float64],
    d_acc: NDArray[np.float64],
    strategy: str,
    *,
    rho: float = 0.0,
    azimuth: float = 0.0,
    branch: float = 1.0,
    near: list[float] | None = None,
    lock_tol: float = ...,
) -> _Hold: ...
def hold_orientation(
    params: NDArray[np.float64],
    base: _BaseSpec,
    t: NDArray[np.float64],
    target: NDArray[np.float64],
    *,
    branch: float = 1.0,
    near: list[float] | None = None,
    lock_tol: float = ...,
) -> _Hold: ...

# --- H10: runs (src/python/run.rs) ---------------------------------------------------------
_F = NDArray[np.float64]

class _SimResult(TypedDict):
    status: int
    message: str
    t_failed: float | None
    nfev: int
    n_accepted: int
    n_rejected: int
    t_final: float
    t_events: list[_F]
    y_events: list[_F]
    impacts: list[tuple[float, int, float, float, float, float]]
    sol: DenseSolution | None
    control: NotRequired[dict[str, Any]]
    # The derived outputs, present when the run computed them (states too large to be sure).
    p: NotRequired[_F]
    v: NotRequired[_F]
    a: NotRequired[_F]
    w: NotRequired[_F]
    R_H: NotRequired[_F]
    R_C: NotRequired[_F]
    d: NotRequired[_F]
    T: NotRequired[_F]
    V: NotRequired[_F]
    F_cam: NotRequired[_F]
    F_A2: NotRequired[_F]
    F_A1: NotRequired[_F]
    lock_index: NotRequired[_F]
    t: _F
    q: _F
    qd: _F
    qdd: _F

class _Outputs(TypedDict):
    qdd: _F
    p: _F
    v: _F
    a: _F
    w: _F
    R_H: _F
    R_C: _F
    d: _F
    T: _F
    V: _F
    F_cam: _F
    F_A2: _F
    F_A1: _F
    lock_index: _F

@final
class DenseSolution:
    # H10L: built from its parts (what pickling stores), and pickled by __reduce__.
    def __new__(
        cls,
        method: str,
        dim: int,
        ts: NDArray[np.float64],
        hs: NDArray[np.float64],
        data: NDArray[np.float64],
        failed: bool = False,
    ) -> DenseSolution: ...
    def __reduce__(
        self,
    ) -> tuple[
        type[DenseSolution],
        tuple[str, int, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], bool],
    ]: ...
    def __call__(self, t: object) -> NDArray[np.float64]: ...
    @property
    def ts(self) -> NDArray[np.float64]: ...
    @property
    def n_segments(self) -> int: ...
    @property
    def method(self) -> str: ...
    @property
    def t_min(self) -> float: ...
    @property
    def t_max(self) -> float: ...

@final
class CompiledModel:
    """A validated model built once (src/python/handle.rs)."""

    def __new__(
        cls,
        params: NDArray[np.float64],
        base: _BaseSpec,
        torques: list[_Spec] | None = None,
        control: dict[str, Any] | None = None,
    ) -> CompiledModel: ...
    @property
    def n_coords(self) -> int: ...
    def mass_and_forcing(
        self, q: NDArray[np.float64], qd: NDArray[np.float64], t: float = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def simulate(
        self,
        q0: NDArray[np.float64],
        qd0: NDArray[np.float64],
        t0: float,
        t1: float,
        *,
        t_eval: NDArray[np.float64] | None = None,
        rtol: float = 1e-06,
        atol: NDArray[np.float64] | None = None,
        first_step: float | None = None,
        max_step: float = ...,
        max_steps: int = 1000000,
        method: str = "RK45",
        dense_output: bool = False,
        events: list[_EventSpec] | None = None,
        stops: list[_StopSpec] | None = None,
    ) -> _SimResult: ...
    def outputs(
        self,
        t: NDArray[np.float64],
        q: NDArray[np.float64],
        qd: NDArray[np.float64],
        qdd: NDArray[np.float64] | None = None,
    ) -> _Outputs: ...

def outputs(
    params: NDArray[np.float64],
    base: _BaseSpec,
    t: NDArray[np.float64],
    q: NDArray[np.float64],
    qd: NDArray[np.float64],
    qdd: NDArray[np.float64] | None = None,
    torques: list[_Spec] | None = None,
) -> _Outputs: ...

# --- H9b: the Monte Carlo boundary (src/python/montecarlo.rs) ------------------------------
PARAM_LAYOUT: list[tuple[str, int, list[int]]]
BASE_CHANNELS: list[str]
COMPLIANCE_OUTPUTS: list[str]
MOTOR_ENCODERS: list[str]
MC_STATUS: dict[str, int]

class _McResult(TypedDict):
    index: NDArray[np.int64]
    status: NDArray[np.int32]
    message_code: NDArray[np.uint32]
    messages: list[str]
    t_final: NDArray[np.float64]
    t_event: NDArray[np.float64]
    n_impacts: NDArray[np.int64]
    energy_lost: NDArray[np.float64]
    nfev: NDArray[np.int64]
    n_accepted: NDArray[np.int64]
    n_rejected: NDArray[np.int64]
    stats: NDArray[np.float64]
    stat_names: list[str]
    q0: NDArray[np.float64]
    qd0: NDArray[np.float64]
    drawn: NDArray[np.float64]
    trajectory: NDArray[np.float64] | None
    trajectory_names: list[str]
    interrupted: bool

class _Equilibrium(TypedDict):
    q: NDArray[np.float64]
    gradient: float
    curvatures: NDArray[np.float64]
    iterations: int

class _DefaultComponent(TypedDict, total=False):
    name: str
    channels: list[str]
    amplitude: tuple[str, list[float]]
    kind: str
    band: tuple[float, float]
    terms: int
    fundamental: tuple[str, list[float]]
    harmonics: list[tuple[float, float]]
    quantity: str

def mc_validate(spec: dict[str, Any]) -> None: ...
def mc_check_dist(what: str, kind: str, nums: list[float]) -> None: ...
def mc_check_control(control: dict[str, Any] | None) -> None: ...
def mc_default_components() -> list[_DefaultComponent]: ...

# --- H13b: Monte Carlo with motors on (src/run/montecarlo/control_study.rs) -----------------------
CONTROL_LAYOUT: list[str]
