"""A function that needs an optional package says which, and the pip extra that brings it, with
one typed error (MissingDependencyError: a GimbalError and an ImportError), wherever it is."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control
from gimbal_rs.errors import GimbalError, MissingDependencyError, optional


@pytest.fixture
def no_pandas(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # `import pandas` raises ImportError


def test_optional_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    # Both names: an earlier test may have imported pyarrow.parquet, which import_module would
    # then return from sys.modules without looking at its package.
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with pytest.raises(MissingDependencyError, match=r'pip install "gimbal_rs\[mc\]"') as e:
        optional("pyarrow.parquet", "Parquet tables")
    assert isinstance(e.value, ImportError) and isinstance(e.value, GimbalError)
    assert e.value.name == "pyarrow"


def test_unknown_package_gets_a_plain_pip_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "no_such_pkg_xyz", None)
    with pytest.raises(MissingDependencyError, match="pip install no_such_pkg_xyz"):
        optional("no_such_pkg_xyz", "this")


def test_simulation_to_pandas_without_pandas(no_pandas: None) -> None:
    r = g.simulate(g.GimbalParams(), [0.3, 0.5, 0.2], [0, 0, 0], (0.0, 0.01))
    with pytest.raises(MissingDependencyError, match=r'gimbal_rs\[mc\].*to_csv'):
        r.to_pandas()
    assert set(r.table()) >= {"t", "rho", "phi", "psi"}  # the numpy way still works


def test_analyze_without_python_control(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "control", None)
    motor = control.Motor(torque_limit=1.2)
    ctl = control.AttitudeController(kp=20.0, kd=0.5, target="hold", rate=1000.0,
                                     feedforward="gravity")
    with pytest.raises(MissingDependencyError, match=r'gimbal_rs\[control\]'):
        control.analyze(g.GimbalParams.balanced(), motor, ctl, [0.0, np.pi / 2, 0.0])
