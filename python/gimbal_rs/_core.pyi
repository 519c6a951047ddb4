# Type stubs of the compiled core (src/python/), checked by mypy.stubtest.
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "__version__",
    "PARAM_LEN",
    "validate_params",
    "mass_and_forcing",
    "profile_eval",
    "simulate",
]

__version__: str
PARAM_LEN: int

_Spec = tuple[str, list[float], list[Any]]
_BaseSpec = tuple[str, list[Any]]

def validate_params(params: NDArray[np.float64]) -> None: ...
def mass_and_forcing(
    params: NDArray[np.float64],
    base: _BaseSpec,
    q: NDArray[np.float64],
    qd: NDArray[np.float64],
    t: float,
    torques: list[Any] | None = None,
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
    torques: list[Any] | None = None,
) -> dict[str, Any]: ...
