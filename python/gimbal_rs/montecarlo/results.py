"""A batch's results: the per-sample table, its statistics, and Parquet files."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._files import output_path, writing
from .._validate import array
from ..errors import GimbalError, InvalidParameterError, NoSuccessError, UnknownNameError
from ._spec import EVENT_COLUMNS, STATUS, STOP_COLUMNS, FloatArray, succeeded
from .metrics import METRICS

if TYPE_CHECKING:
    from .._core import _McResult


class MonteCarloInterrupted(KeyboardInterrupt):
    """Ctrl-C (or a progress callback's KeyboardInterrupt) stopped a batch; ``.result`` holds
    every sample that finished (the others have status ``not_run``)."""

    def __init__(self, result: MonteCarloResult):
        done = int(np.sum(result.table["status"] != STATUS["not_run"]))
        super().__init__(f"Monte Carlo interrupted: {done} of {len(result)} samples finished")
        self.result = result


@dataclass(eq=False)
class MonteCarloResult:
    """A batch's results: one row per sample.

    ``table`` is a dict of equal-length numpy arrays: ``sample``, ``status``, ``message``, the
    statistics, the integrator counters (``nfev``, ``n_accepted``, ``n_rejected``), ``t_final``
    (s), the initial state ``q0_rho`` ... ``qd0_psi`` (rad, rad/s) and the drawn parameters
    (``param.<name>``, SI). ``trajectories`` (n, len(t_eval), k) with columns
    ``trajectory_names`` when asked for.

    The statistics, in SI units in the table (:data:`~gimbal_rs.montecarlo.METRICS` says what
    each measures and how it is shown; ``summary(shown=True)``, ``summary.md`` and the figures
    give angles in degrees):

    - ``camera_jitter_rms``, ``camera_jitter_max`` (rad): the angle between the lens direction
      and its 0.5 s low-passed drift, RMS and largest: the shake that reaches the picture, the
      headline;
    - ``camera_rate_rms`` (rad/s): RMS of the camera's inertial angular rate;
    - ``camera_deviation_max``, ``camera_rotation_max`` (rad): the largest change of the lens
      direction and of the camera's orientation from the start, the slow heading drift
      included (they saturate: do not compare designs by them);
    - ``handle_rotation_max`` (rad), ``handle_rate_rms`` (rad/s): the same for the handle;
    - ``rotation_transmission`` (1): camera_rotation_max / handle_rotation_max, bigger is
      worse. The ratio is undefined where the handle does not rotate (a still or purely
      translating base): a batch in which a successful sample's ratio is not finite has no
      such column, and :attr:`notes` says why (a status-0 row never holds inf or NaN);
    - ``f_cam_peak`` (N): the largest force on the camera;
    - ``excursion_rho``, ``excursion_phi``, ``excursion_psi`` (rad): largest joint excursions;
    - ``lock_index_min`` (1): the smallest |sin phi|;
    - ``energy_change_max`` (J): the largest |E - E(0)| on a base at rest;
    - ``torque_rms_*``, ``torque_peak_*`` (N m), ``saturated_time_*`` (s), ``power_mean``,
      ``power_peak`` (W): the motors';
    - ``attitude_error_rms``, ``attitude_error_p95``, ``attitude_error_max`` (rad): the
      camera's rotation from its controller's own target (simulate's ``attitude_error``; the
      follow heading included), RMS, 95th percentile over time and largest; without a
      controller, from the start orientation.
    """

    table: dict[str, NDArray[Any]]
    meta: dict[str, Any] = field(default_factory=dict)
    trajectories: FloatArray | None = None
    trajectory_names: tuple[str, ...] = ()
    t_eval: FloatArray | None = None
    interrupted: bool = False

    def __len__(self) -> int:
        return len(self.table["sample"])

    def __repr__(self) -> str:
        ok = int(np.sum(self.ok))
        traj = "" if self.trajectories is None else f", trajectories {self.trajectories.shape}"
        return (
            f"MonteCarloResult({self.meta.get('label', 'monte carlo')!r}: {len(self)} samples, "
            f"{ok} succeeded, seed {self.meta.get('seed')}{traj}"
            f"{', interrupted' if self.interrupted else ''})"
        )

    def __getitem__(self, column: str) -> NDArray[Any]:
        return self.column(column)

    @property
    def columns(self) -> tuple[str, ...]:
        return tuple(self.table)

    @property
    def ok(self) -> NDArray[np.bool_]:
        """Mask of the samples that succeeded (status 0, or 1: ended by a terminal event)."""
        return succeeded(self.table["status"])

    @property
    def failed(self) -> dict[int, str]:
        """{sample: message} of the samples that failed (not those left unrun)."""
        st = self.table["status"]
        bad = ~succeeded(st) & (st != STATUS["not_run"])
        return {
            int(i): str(m)
            for i, m in zip(self.table["sample"][bad], self.table["message"][bad], strict=True)
        }

    @property
    def notes(self) -> tuple[str, ...]:
        """What the table leaves out and why (empty when it has every column)."""
        if "handle_rotation_max" in self.table and TRANSMISSION not in self.table:
            return (TRANSMISSION_NOTE,)
        return ()

    def column(self, name: str) -> NDArray[Any]:
        """One column of the table; an unknown name raises UnknownNameError (a KeyError)."""
        if not isinstance(name, str) or name not in self.table:
            why = f" ({TRANSMISSION_NOTE})" if name == TRANSMISSION and self.notes else ""
            raise UnknownNameError(
                f"no column {name!r}{why}; this result has {', '.join(self.table)}"
            )
        return self.table[name]

    def _successes(self, column: str, what: str) -> FloatArray:
        """A numeric column's finite values over the successful samples (the values the
        statistics are of); a column that is not numeric is refused, naming ``what``."""
        col = self.column(column)
        if col.dtype.kind not in "biuf":
            raise InvalidParameterError(
                f"column {column!r} is not numeric: no {what}; ask for a statistic "
                f"({', '.join(c for c in METRICS if c in self.table)})"
            )
        v = np.asarray(col, dtype=np.float64)[self.ok]
        return v[np.isfinite(v)]

    def percentiles(self, column: str, q: Sequence[float] | FloatArray = (5, 50, 95)) -> FloatArray:
        """Percentiles ``q`` (in [0, 100]) of a numeric statistic over the successful samples.

        Raises :class:`~gimbal_rs.errors.NoSuccessError` where no sample succeeded (there is
        no value to give; :attr:`failed` says why they failed), never NaN."""
        qs = _percents(q)
        v = self._successes(column, "percentiles")
        if not v.size:
            raise NoSuccessError(f"no percentiles of {column!r}: {_no_success(self)}")
        return _finite_percentiles(v, qs)

    def summary(
        self,
        columns: Sequence[str] | None = None,
        q: Sequence[float] = (5, 50, 95),
        *,
        shown: bool = False,
    ) -> dict[str, dict[str, float]]:
        """{column: {"mean": .., "p5": .., "p50": .., "p95": ..}} over the successful samples,
        in the table's SI units, or with ``shown`` in the units a person reads (degrees for
        angles; :data:`~gimbal_rs.montecarlo.METRICS`). Every number is finite: a column that
        no sample succeeded in is left out (:attr:`failed` says why they failed), and so is a
        statistic the table does not have (:attr:`notes`)."""
        if columns is not None and (
            isinstance(columns, (str, bytes)) or not isinstance(columns, Sequence)
        ):
            raise InvalidParameterError(
                f"columns = {columns!r}: expected a list of column names (or None: the statistics)"
            )
        qs = _percents(q)
        cols = columns or [c for c in METRICS if c in self.table]
        out = {}
        for c in cols:
            k = METRICS[c].factor if shown and c in METRICS else 1.0
            v = self._successes(c, "summary")
            if not v.size:
                continue
            row = {"mean": _finite_mean(v) * k}
            row.update({f"p{g:g}": float(x) * k for g, x in zip(qs, _finite_percentiles(v, qs),
                                                               strict=True)})  # fmt: skip
            out[c] = row
        return out

    def to_structured(self) -> NDArray[Any]:
        """The table as a numpy structured array (messages as fixed-width strings)."""
        dtypes: list[tuple[str, Any]] = []
        for k, v in self.table.items():
            if v.dtype.kind in "OU":
                width = max(1, max((len(str(s)) for s in v), default=1))
                dtypes.append((k, f"U{width}"))
            else:
                dtypes.append((k, v.dtype))
        out = np.empty(len(self), dtype=dtypes)
        for k, v in self.table.items():
            out[k] = v
        return out

    def to_pandas(self) -> Any:
        """The table as a pandas DataFrame (needs pandas: ``pip install gimbal_rs[mc]``)."""
        try:
            import pandas as pd
        except ImportError:  # pragma: no cover - pandas is in the mc extra
            raise GimbalError("to_pandas needs pandas: pip install 'gimbal_rs[mc]'") from None
        df = pd.DataFrame({k: v for k, v in self.table.items()})
        df.attrs["gimbal_rs"] = self.meta
        return df

    def save_parquet(self, path: str | Path) -> Path:
        """Write the table (and the study's metadata) to a Parquet file (needs pyarrow); each
        statistic's column carries its unit (field metadata ``unit``). Trajectories are not
        written: save them with ``np.save``."""
        pa, pq = _pyarrow()
        arrays = [pa.array(v.tolist() if v.dtype.kind == "O" else v) for v in self.table.values()]
        fields = [
            pa.field(k, a.type, metadata={"unit": METRICS[k].unit} if k in METRICS else None)
            for k, a in zip(self.table, arrays, strict=True)
        ]
        meta = {**self.meta, "interrupted": self.interrupted}
        table = pa.Table.from_arrays(arrays, schema=pa.schema(fields)).replace_schema_metadata(
            {b"gimbal_rs": json.dumps(meta, default=_jsonable).encode()}
        )
        p = output_path(path, "save_parquet")
        with writing(p, "save_parquet"):
            pq.write_table(table, p)
        return p


TRANSMISSION = "rotation_transmission"
TRANSMISSION_NOTE = (
    "rotation_transmission is left out: the handle of a successful sample does not rotate "
    "(handle_rotation_max is 0 or too small), so camera rotation / handle rotation is undefined; "
    "read camera_rotation_max instead"
)


def _no_success(r: MonteCarloResult) -> str:
    """Why a result has no value to give: how many samples failed or did not run, and why
    the first failed."""
    if r.ok.any():
        return "no successful sample has a finite value"
    if not len(r):
        return "the result has no samples"
    failed = r.failed
    first = next(iter(failed.items()), None)
    why = f"; sample {first[0]}: {first[1][:200]}" if first else ""
    return (
        f"none of the {len(r)} samples succeeded ({len(failed)} failed, "
        f"{len(r) - len(failed)} not run{why}); see .failed, or check ok.any() first"
    )


def _finite_mean(v: FloatArray) -> float:
    """The mean of finite values without overflow (their sum may exceed double range)."""
    scale = float(np.max(np.abs(v)))
    return float(np.mean(v / scale)) * scale if scale > 0 else 0.0


def _finite_percentiles(v: FloatArray, qs: FloatArray) -> FloatArray:
    """Percentiles of finite values; where interpolating between two overflows (values near
    +-1.8e308 of both signs), the nearest value."""
    p = np.percentile(v, qs)
    bad = ~np.isfinite(p)
    if bad.any():
        p[bad] = np.percentile(v, qs[bad], method="nearest")
    return np.asarray(p, dtype=np.float64)


def _percents(q: object) -> FloatArray:
    """Percentile levels: one or more finite numbers in [0, 100] (the one rule for arrays)."""
    a = array("q", q, expected="percentiles in [0, 100], e.g. (5, 50, 95)").reshape(-1)
    if a.size == 0 or not np.all((a >= 0) & (a <= 100)):
        raise InvalidParameterError(
            f"q = {q!r:.80}: expected percentiles in [0, 100], e.g. (5, 50, 95)"
        )
    return a


def _jsonable(o: object) -> object:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer, np.floating)):
        return o.item()
    return str(o)


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - pyarrow is in the mc extra
        raise GimbalError("Parquet files need pyarrow: pip install 'gimbal_rs[mc]'") from None
    return pa, pq


def load_parquet(path: str | Path) -> MonteCarloResult:
    """Read a table written by :meth:`MonteCarloResult.save_parquet`."""
    _, pq = _pyarrow()
    t = pq.read_table(Path(path))
    md = t.schema.metadata or {}
    meta = json.loads(md.get(b"gimbal_rs", b"{}"))
    interrupted = bool(meta.pop("interrupted", False))
    table: dict[str, NDArray[Any]] = {}
    for name in t.column_names:
        col = t.column(name)
        if name == "message":
            table[name] = np.array(col.to_pylist(), dtype=object)
        else:
            table[name] = col.to_numpy()
    return MonteCarloResult(table=table, meta=meta, interrupted=interrupted)


def _messages(raw: _McResult) -> NDArray[Any]:
    """The message column: one code per row into the distinct messages (no per-row object
    is built in the core, so that an interrupted batch of any size returns at once)."""
    distinct = np.empty(len(raw["messages"]), dtype=object)
    distinct[:] = raw["messages"]
    return distinct[np.asarray(raw["message_code"], dtype=np.intp)]


def _table(
    raw: _McResult, drawn_names: Sequence[str], job: Mapping[str, Any] | None = None
) -> dict[str, NDArray[Any]]:
    t: dict[str, NDArray[Any]] = {
        "sample": np.asarray(raw["index"], dtype=np.int64),
        "status": np.asarray(raw["status"], dtype=np.int32),
        "message": _messages(raw),
    }
    # Columns as contiguous rows of one transposed copy (one pass, not one strided copy each).
    stats = np.ascontiguousarray(raw["stats"].T)
    for j, name in enumerate(raw["stat_names"]):
        t[name] = stats[j]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ratio = t["camera_rotation_max"] / t["handle_rotation_max"]
    # Undefined without handle rotation: the column only where every success has a ratio.
    if np.all(np.isfinite(ratio[succeeded(t["status"])])):
        t[TRANSMISSION] = ratio
    t["t_final"] = np.asarray(raw["t_final"], dtype=np.float64)
    # The columns of the batch's events and joint stops (job: the spec the core ran).
    for names, key in ((EVENT_COLUMNS, "events"), (STOP_COLUMNS, "joint_stops")):
        if job is not None and job.get(key):
            for name in names:
                t[name] = np.asarray(raw[name])  # type: ignore[literal-required]
    t["nfev"] = np.asarray(raw["nfev"], dtype=np.int64)
    t["n_accepted"] = np.asarray(raw["n_accepted"], dtype=np.int64)
    t["n_rejected"] = np.asarray(raw["n_rejected"], dtype=np.int64)
    q0, qd0 = np.ascontiguousarray(raw["q0"].T), np.ascontiguousarray(raw["qd0"].T)
    for j, a in enumerate(("rho", "phi", "psi")):
        t[f"q0_{a}"] = q0[j]
    for j, a in enumerate(("rho", "phi", "psi")):
        t[f"qd0_{a}"] = qd0[j]
    drawn = np.ascontiguousarray(raw["drawn"].T)
    for j, name in enumerate(drawn_names):
        t[f"param.{name}"] = drawn[j]
    return t
