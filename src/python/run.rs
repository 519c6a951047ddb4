//! Binding of what single runs give out: the dense solution as a callable (`DenseSolution`), the
//! derived outputs' arrays, Python event functions; the runs themselves are the compiled
//! model's (`handle.rs`).

use super::{floats, to_pyerr};
use crate::error::CoreError;
use crate::integrate::Method;
use crate::run::simulate::{DenseSolution as CoreDense, Trajectory};
use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyFloat};
use std::sync::{Arc, Mutex};

pub(crate) fn arr<'py>(
    py: Python<'py>,
    v: Vec<f64>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let a = v.into_pyarray(py);
    Ok(match shape {
        [_] => a.into_any(),
        [a0, a1] => a.reshape([*a0, *a1])?.into_any(),
        [a0, a1, a2] => a.reshape([*a0, *a1, *a2])?.into_any(),
        _ => unreachable!(),
    })
}

/// A copy of an input array, or a MemoryError (never the abort of an infallible allocation).
pub(crate) fn copy_of(what: &str, v: &[f64]) -> PyResult<Vec<f64>> {
    let mut out = Vec::new();
    crate::error::try_reserve(
        &mut out,
        v.len(),
        what,
        "pass fewer times or states at once",
    )
    .map_err(to_pyerr)?;
    out.extend_from_slice(v);
    Ok(out)
}

/// Bytes of one output time's derived outputs (78 numbers) and of the states copied for them.
pub(crate) const DERIVED_ROW_BYTES: usize = (78 + 13) * std::mem::size_of::<f64>();

/// The derived outputs of a trajectory (filled by `derive`) into `d`.
pub(crate) fn derived_into<'py>(
    py: Python<'py>,
    tr: &mut Trajectory,
    d: &Bound<'py, PyDict>,
) -> PyResult<()> {
    use std::mem::take;
    let n = tr.len();
    d.set_item("p", arr(py, take(&mut tr.p), &[n, 4, 3])?)?;
    d.set_item("v", arr(py, take(&mut tr.v), &[n, 4, 3])?)?;
    d.set_item("a", arr(py, take(&mut tr.a), &[n, 4, 3])?)?;
    d.set_item("w", arr(py, take(&mut tr.w), &[n, 3, 3])?)?;
    d.set_item("R_H", arr(py, take(&mut tr.r_h), &[n, 3, 3])?)?;
    d.set_item("R_C", arr(py, take(&mut tr.r_c), &[n, 3, 3])?)?;
    d.set_item("d", arr(py, take(&mut tr.d), &[n, 3])?)?;
    d.set_item("T", arr(py, take(&mut tr.kinetic), &[n])?)?;
    d.set_item("V", arr(py, take(&mut tr.potential), &[n])?)?;
    d.set_item("F_cam", arr(py, take(&mut tr.f_cam), &[n, 3])?)?;
    d.set_item("F_A2", arr(py, take(&mut tr.f_a2), &[n, 3])?)?;
    d.set_item("F_A1", arr(py, take(&mut tr.f_a1), &[n, 3])?)?;
    d.set_item("lock_index", arr(py, take(&mut tr.lock_index), &[n])?)?;
    Ok(())
}

/// The steps' interpolants of one run, callable like scipy's `OdeSolution`: `sol(t)` is the
/// state (2k,) at a time, or (2k, m) at m times. Pickles (and deep-copies) to the same numbers.
/// `failed`: the run failed (status -1) where its last step ends, and nothing beyond is
/// given out.
#[pyclass(frozen, module = "gimbal_rs._core")]
pub(crate) struct DenseSolution {
    sol: CoreDense,
    failed: bool,
}

impl DenseSolution {
    /// A run's interpolants; `failed`: the run ended with status -1 where they end.
    pub(crate) fn new(sol: CoreDense, failed: bool) -> Self {
        DenseSolution { sol, failed }
    }
}

/// The parts of a dense solution, checked (they come from `__reduce__`, or from a caller).
fn dense_from_parts(
    method: &str,
    dim: usize,
    ts: Vec<f64>,
    hs: Vec<f64>,
    data: Vec<f64>,
) -> crate::error::Result<CoreDense> {
    let method = Method::from_name(method)?;
    if dim != 6 && dim != 8 {
        return Err(CoreError::invalid(
            "DenseSolution dim",
            dim,
            "a state has 6 components (8 on a force-driven base)",
        ));
    }
    let n = hs.len();
    let width = dim * (1 + method.dense_rows());
    if ts.len() != if n == 0 { 0 } else { n + 1 } || data.len() != n * width {
        return Err(CoreError::invalid(
            "DenseSolution parts",
            format!(
                "{} boundaries, {n} steps, {} coefficients",
                ts.len(),
                data.len()
            ),
            format!("expected n + 1 boundaries and n * {width} coefficients for n steps"),
        ));
    }
    let monotone = ts.windows(2).all(|w| w[1] >= w[0]) || ts.windows(2).all(|w| w[1] <= w[0]);
    if !monotone || ts.iter().chain(&hs).chain(&data).any(|v| !v.is_finite()) {
        return Err(CoreError::invalid(
            "DenseSolution parts",
            "unordered or non-finite values",
            "the step boundaries must be finite and in one direction, the coefficients finite",
        ));
    }
    Ok(CoreDense {
        method,
        dim,
        ts,
        hs,
        data,
    })
}

impl DenseSolution {
    /// The state at `t` into `out`; NaN at a non-finite time (where scipy's polynomials give
    /// inf or NaN, their terms' infinities cancelling). A finite time gives finite values or
    /// an InvalidParameterError: past the end of a failed run (whose last step may have blown
    /// up), or where an end step's extrapolation overflows.
    fn eval_into(&self, t: f64, out: &mut [f64]) -> PyResult<()> {
        use crate::error::g;
        if !t.is_finite() {
            out.fill(f64::NAN);
            return Ok(());
        }
        let ts = &self.sol.ts;
        let (first, last) = match (ts.first(), ts.last()) {
            (Some(&a), Some(&b)) => (a, b),
            _ => (f64::NAN, f64::NAN),
        };
        let covers = || format!("[{}, {}]", g(first.min(last)), g(first.max(last)));
        let refuse = |reason: String| Err(to_pyerr(CoreError::invalid("sol(t)", t, reason)));
        let beyond = if last >= first { t > last } else { t < last };
        if self.failed && beyond {
            return refuse(format!(
                "past the end of a failed run (status -1), which stopped at t = {} (sol.t_max): \
                 its dense solution covers only {} (the result's message says why it stopped)",
                g(last),
                covers()
            ));
        }
        self.sol.eval_into(t, out);
        if out.iter().any(|v| !v.is_finite()) {
            if self.sol.n_segments() == 0 {
                return refuse("the run took no step: its dense solution holds no state".into());
            }
            return refuse(format!(
                "the state there is not finite (the run's end steps, extrapolated that far \
                 from {}, overflow): evaluate within the run or near it",
                covers()
            ));
        }
        Ok(())
    }
}

#[pymethods]
impl DenseSolution {
    /// A dense solution from its parts (what pickling stores: see `__reduce__`).
    ///
    /// Parameters
    /// ----------
    /// method : "RK45" or "DOP853".
    /// dim : state components (6, or 8 on a force-driven base).
    /// ts : (n + 1,) step boundaries; hs : (n,) the steps' lengths; data : (n * dim * (1 + r),)
    ///     per step its start state then its r coefficient rows (4 for RK45, 7 for DOP853).
    /// failed : the run failed (status -1) at the end of its last step: a time beyond it is
    ///     refused.
    #[new]
    #[pyo3(signature = (method, dim, ts, hs, data, failed=false))]
    fn py_new(
        method: &str,
        dim: usize,
        ts: &Bound<'_, PyAny>,
        hs: &Bound<'_, PyAny>,
        data: &Bound<'_, PyAny>,
        failed: bool,
    ) -> PyResult<Self> {
        let (ts, hs, data) = (floats("ts", ts)?, floats("hs", hs)?, floats("data", data)?);
        dense_from_parts(method, dim, ts, hs, data)
            .map(|sol| DenseSolution { sol, failed })
            .map_err(to_pyerr)
    }

    /// Pickling: the class and its parts, the numbers exactly.
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        (
            &'static str,
            usize,
            Bound<'py, PyArray1<f64>>,
            Bound<'py, PyArray1<f64>>,
            Bound<'py, PyArray1<f64>>,
            bool,
        ),
    )> {
        let py = slf.py();
        let s = &slf.get().sol;
        Ok((
            slf.get_type().into_any(),
            (
                s.method.name(),
                s.dim,
                PyArray1::from_slice(py, &s.ts),
                PyArray1::from_slice(py, &s.hs),
                PyArray1::from_slice(py, &s.data),
                slf.get().failed,
            ),
        ))
    }

    /// The state [q, qd] at `t`: (2k,) for a number or a 0-d array, (2k, m) for m times (a
    /// list or a 1-D array), as scipy's `OdeSolution` gives it. Times outside the run
    /// extrapolate its first or last step's polynomial, and a non-finite time gives NaN, as in
    /// scipy; but past the end of a failed run, or where the extrapolation overflows, a time
    /// is refused (InvalidParameterError), never answered with inf. Times are read by the
    /// package's one rule for arrays of numbers (`gimbal_rs._validate.array`): strings,
    /// bools, complex numbers, None and dates are refused.
    fn __call__<'py>(&self, py: Python<'py>, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let d = self.sol.dim;
        let one = |x: f64| -> PyResult<Bound<'py, PyAny>> {
            let mut out = vec![0.0; d];
            self.eval_into(x, &mut out)?;
            Ok(out.into_pyarray(py).into_any())
        };
        // Python's own numbers (np.float64 is a float) without a round trip through numpy.
        if let Ok(f) = t.cast::<PyFloat>() {
            return one(f.value());
        }
        let expected = "a time or a 1-D array of times";
        let kw = PyDict::new(py);
        kw.set_item("expected", expected)?;
        let a = py
            .import("gimbal_rs._validate")?
            .getattr("array")?
            .call(("sol(t)", t), Some(&kw))?;
        let ndim: usize = a.getattr("ndim")?.extract()?;
        if ndim == 0 {
            return one(a.call_method0("item")?.extract::<f64>()?);
        }
        let ts: PyReadonlyArray1<'py, f64> = a.extract().map_err(|_| {
            to_pyerr(CoreError::invalid(
                "sol(t)",
                t.repr().map(|r| r.to_string()).unwrap_or_default(),
                format!("expected {expected}, not an array of {ndim} dimensions"),
            ))
        })?;
        let ts = ts.as_array();
        crate::error::ensure_memory(
            "the dense output's values",
            ts.len(),
            d * std::mem::size_of::<f64>(),
            "evaluate fewer times at once",
        )
        .map_err(to_pyerr)?;
        let m = ts.len();
        let mut out = vec![0.0; d * m];
        let mut col = vec![0.0; d];
        for (j, &x) in ts.iter().enumerate() {
            self.eval_into(x, &mut col)?;
            for (c, v) in col.iter().enumerate() {
                out[c * m + j] = *v;
            }
        }
        arr(py, out, &[d, m])
    }

    /// The step boundaries (n_segments + 1,), in the direction of integration.
    #[getter]
    fn ts<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.sol.ts)
    }

    /// Number of steps.
    #[getter]
    fn n_segments(&self) -> usize {
        self.sol.n_segments()
    }

    /// The method whose interpolant this is ("RK45" or "DOP853").
    #[getter]
    fn method(&self) -> &'static str {
        self.sol.method.name()
    }

    /// First and last time covered.
    #[getter]
    fn t_min(&self) -> f64 {
        self.sol.ts.iter().copied().fold(f64::INFINITY, f64::min)
    }

    #[getter]
    fn t_max(&self) -> f64 {
        self.sol
            .ts
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    }

    fn __repr__(&self) -> String {
        format!(
            "DenseSolution({} steps of {}, t in [{}, {}]{})",
            self.sol.n_segments(),
            self.sol.method.name(),
            crate::error::g(self.sol.ts.first().copied().unwrap_or(f64::NAN)),
            crate::error::g(self.sol.ts.last().copied().unwrap_or(f64::NAN)),
            if self.failed { ", failed" } else { "" }
        )
    }
}

/// One event as the Python layer gives it: `(kind, callable or None, index, value, max count
/// (0: not terminal), direction)`.
pub(crate) type EventSpec = (String, Option<Py<PyAny>>, usize, f64, usize, f64);

/// A Python event function, called with the GIL taken; its exception is kept to re-raise.
pub(crate) fn py_event(
    func: Py<PyAny>,
    raised: Arc<Mutex<Option<PyErr>>>,
    i: usize,
) -> crate::run::simulate::EventFn<'static> {
    Box::new(move |t, y| {
        Python::attach(|py| {
            let call = || -> PyResult<f64> {
                let out = func.bind(py).call1((t, PyArray1::from_slice(py, y)))?;
                out.extract::<f64>().map_err(|_| {
                    to_pyerr(CoreError::invalid(
                        format!("events[{i}] return value"),
                        out.repr().map(|r| r.to_string()).unwrap_or_default(),
                        "an event function g(t, y) must return a real number",
                    ))
                })
            };
            call().map_err(|e| {
                *raised.lock().expect("event error slot") = Some(e);
                CoreError::Cancelled
            })
        })
    })
}

/// One run; returns a dict of the states (t, q, qd, qdd), counters, events, impacts and the
/// dense solution (see `gimbal_rs.simulate`); the derived outputs come from [`outputs`].
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<DenseSolution>()?;
    Ok(())
}
