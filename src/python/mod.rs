//! The pyo3 binding layer: converts arrays and specs, releases the GIL, maps CoreError to the
//! Python exceptions of `gimbal_rs.errors`. No physics lives here.

mod control;
mod designer;
mod montecarlo;
mod run;

use crate::base::BaseMode;
use crate::dopri5::Cancel;
use crate::error::CoreError;
use crate::model::Model;
use crate::params::Params;
use crate::profile::Profile;
use nalgebra::SVector;
use numpy::{IntoPyArray, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::{PyKeyboardInterrupt, PyMemoryError};
use pyo3::prelude::*;
use std::cell::{Cell, RefCell};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// The single conversion point from core errors to the typed Python exceptions.
pub(crate) fn to_pyerr(err: CoreError) -> PyErr {
    Python::attach(|py| {
        let build = || -> PyResult<PyErr> {
            let errors = py.import("gimbal_rs.errors")?;
            let msg = err.to_string();
            let value = match &err {
                CoreError::InvalidParameter { .. } => {
                    errors.getattr("InvalidParameterError")?.call1((msg,))?
                }
                CoreError::SingularMassMatrix { coordinate, t, .. } => errors
                    .getattr("SingularMassMatrixError")?
                    .call1((msg, *coordinate, *t))?,
                CoreError::Integration { t, .. } => {
                    errors.getattr("IntegrationError")?.call1((msg, *t))?
                }
                CoreError::OutOfMemory { .. } => return Ok(PyMemoryError::new_err(msg)),
                CoreError::Cancelled => {
                    return Ok(PyKeyboardInterrupt::new_err("gimbal_rs: run cancelled"));
                }
            };
            Ok(PyErr::from_value(value))
        };
        build().unwrap_or_else(|e| e)
    })
}

/// Run pure-Rust work with the GIL released; a panic becomes a GimbalError, never a
/// PanicException.
pub(crate) fn detached<T: Send, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: FnOnce() -> Result<T, CoreError> + Send,
{
    let out = py.detach(|| catch_unwind(AssertUnwindSafe(f)));
    match out {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_pyerr(e)),
        Err(panic) => Err(panic_error(py, &*panic)),
    }
}

/// A caught panic as the Python `GimbalError` (never a PanicException, never a parameter
/// error: it is a bug of the core).
pub(crate) fn panic_error(py: Python<'_>, panic: &(dyn std::any::Any + Send)) -> PyErr {
    let what = panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown".into());
    gimbal_error(
        py,
        format!("internal error in the Rust core ({what}); please report it with the inputs"),
    )
}

/// The Python `GimbalError` with `message` (a bug of the core, see [`panic_error`]).
pub(crate) fn gimbal_error(py: Python<'_>, message: String) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let cls = py.import("gimbal_rs.errors")?.getattr("GimbalError")?;
        Ok(PyErr::from_value(cls.call1((message,))?))
    };
    build().unwrap_or_else(|e| e)
}

/// Run a binding's body with the GIL held (converting arguments, building results): a panic
/// there becomes the GimbalError of [`panic_error`] too, never a PanicException.
pub(crate) fn guarded<T>(py: Python<'_>, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|panic| Err(panic_error(py, &*panic)))
}

/// Checks for Ctrl-C from inside a run whose GIL is released, on the calling thread: every
/// `EVERY`-th poll by the integrator (about every millisecond of work) it takes the GIL for
/// `check_signals`. A raised signal cancels the run and its exception is kept to re-raise.
struct Signals {
    polls: Cell<u32>,
    raised: RefCell<Option<PyErr>>,
}

impl Signals {
    const EVERY: u32 = 16;
}

impl Cancel for Signals {
    fn cancelled(&self) -> bool {
        if self.raised.borrow().is_some() {
            return true;
        }
        let n = self.polls.get().wrapping_add(1);
        self.polls.set(n);
        if n % Self::EVERY != 0 {
            return false;
        }
        match Python::attach(|py| py.check_signals()) {
            Ok(()) => false,
            Err(e) => {
                *self.raised.borrow_mut() = Some(e);
                true
            }
        }
    }
}

/// Like [`detached`], for work that can be interrupted with Ctrl-C: the signal's own exception
/// (KeyboardInterrupt, or whatever a Python signal handler raised) comes back.
pub(crate) fn detached_interruptible<T: Send, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: FnOnce(&dyn Cancel) -> Result<T, CoreError> + Send,
{
    let mut raised: Option<PyErr> = None;
    let out = detached(py, || {
        let sig = Signals {
            polls: Cell::new(0),
            raised: RefCell::new(None),
        };
        let r = f(&sig);
        raised = sig.raised.into_inner();
        r
    });
    match (out, raised) {
        (Err(_), Some(e)) => Err(e),
        (out, _) => out,
    }
}

/// A profile from its `(kind, numbers, children)` spec, at most `profile::MAX_DEPTH` levels
/// deep.
pub(crate) fn extract_profile(obj: &Bound<'_, PyAny>) -> PyResult<Profile> {
    extract_profile_at(obj, 1)
}

fn extract_profile_at(obj: &Bound<'_, PyAny>, depth: usize) -> PyResult<Profile> {
    if depth > crate::profile::MAX_DEPTH {
        return Err(to_pyerr(CoreError::invalid(
            "profile",
            format!("a tree more than {} levels deep", crate::profile::MAX_DEPTH),
            "nest sums and scalings less deeply (add the terms into one sum instead)",
        )));
    }
    let (kind, nums, children): (String, Vec<f64>, Vec<Bound<'_, PyAny>>) =
        obj.extract().map_err(|_| {
            let repr = obj.repr().map(|r| r.to_string()).unwrap_or_default();
            let repr: String = repr.chars().take(200).collect();
            to_pyerr(CoreError::invalid(
                "profile spec",
                repr,
                "expected (kind, [numbers], [children]); build profiles with gimbal_rs.profiles",
            ))
        })?;
    let kids = children
        .iter()
        .map(|c| extract_profile_at(c, depth + 1))
        .collect::<PyResult<Vec<_>>>()?;
    Profile::from_spec(&kind, &nums, kids).map_err(to_pyerr)
}

fn extract_profiles(list: &Bound<'_, PyAny>) -> PyResult<Vec<Profile>> {
    let items: Vec<Bound<'_, PyAny>> = list.extract()?;
    items.iter().map(extract_profile).collect()
}

/// The model from the flat parameters, the base spec `(kind, [profile specs])` and torques.
pub(crate) fn build_model(
    params: &[f64],
    base: &Bound<'_, PyAny>,
    torques: Option<&Bound<'_, PyAny>>,
) -> PyResult<Model> {
    let params = Params::from_slice(params).map_err(to_pyerr)?;
    let (kind, specs): (String, Bound<'_, PyAny>) = base.extract()?;
    let profs = extract_profiles(&specs)?;
    let wrong = |n: usize| {
        to_pyerr(CoreError::invalid(
            format!("{kind} base spec"),
            format!("{} profiles", profs.len()),
            format!("expected {n}"),
        ))
    };
    let mode = match kind.as_str() {
        "fixed" => match profs.as_slice() {
            [Profile::Constant(theta)] => BaseMode::Fixed { theta: *theta },
            _ => return Err(wrong(1)),
        },
        "force" => {
            let mut it = profs.clone().into_iter();
            match (it.next(), it.next(), it.next()) {
                (Some(force), Some(theta), None) => BaseMode::ForceDriven { force, theta },
                _ => return Err(wrong(2)),
            }
        }
        "prescribed" => {
            let arr: [Profile; 6] = profs.clone().try_into().map_err(|_| wrong(6))?;
            BaseMode::Prescribed {
                channels: Box::new(arr),
            }
        }
        other => {
            return Err(to_pyerr(CoreError::invalid(
                "base kind",
                other,
                "expected fixed, force or prescribed",
            )))
        }
    };
    let torques = match torques {
        None => None,
        Some(t) if t.is_none() => None,
        Some(t) => {
            let v = extract_profiles(t)?;
            let n = v.len();
            Some(v.try_into().map_err(|_| {
                to_pyerr(CoreError::invalid(
                    "torques",
                    format!("{n} profiles"),
                    "give three (rho, phi, psi)",
                ))
            })?)
        }
    };
    Model::new(params, mode, torques).map_err(to_pyerr)
}

#[pyfunction]
fn validate_params(params: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
    Params::from_slice(params.as_slice()?)
        .map(|_| ())
        .map_err(to_pyerr)
}

fn state<const N: usize>(model: &Model, name: &str, v: &[f64]) -> PyResult<SVector<f64, N>> {
    crate::simulate::validate_state(model, name, v).map_err(to_pyerr)?;
    Ok(SVector::from_column_slice(v))
}

fn mf<const N: usize>(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    t: f64,
) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let q = state::<N>(model, "q", q)?;
    let qd = state::<N>(model, "qd", qd)?;
    let (m, f) = model.mass_and_forcing(t, &q, &qd);
    // Never a NaN or inf result: the state (or a profile's value at t) overflowed.
    if m.iter().any(|v| !v.is_finite()) {
        return Err(to_pyerr(CoreError::non_finite("the mass matrix M", t)));
    }
    if f.iter().any(|v| !v.is_finite()) {
        return Err(to_pyerr(CoreError::non_finite("the forcing f", t)));
    }
    // Row-major for numpy.
    Ok((m.transpose().as_slice().to_vec(), f.as_slice().to_vec()))
}

/// Mass matrix (n, n) and forcing vector (n,) at one state.
#[pyfunction]
#[pyo3(signature = (params, base, q, qd, t, torques=None))]
fn mass_and_forcing<'py>(
    py: Python<'py>,
    params: PyReadonlyArray1<'py, f64>,
    base: &Bound<'py, PyAny>,
    q: PyReadonlyArray1<'py, f64>,
    qd: PyReadonlyArray1<'py, f64>,
    t: f64,
    torques: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    if !t.is_finite() {
        return Err(to_pyerr(CoreError::invalid("t", t, "must be finite")));
    }
    let model = build_model(params.as_slice()?, base, torques)?;
    let n = model.ncoords();
    let (m, f) = if n == 3 {
        mf::<3>(&model, q.as_slice()?, qd.as_slice()?, t)?
    } else {
        mf::<4>(&model, q.as_slice()?, qd.as_slice()?, t)?
    };
    let m = m.into_pyarray(py).reshape([n, n])?.into_any();
    Ok((m, f.into_pyarray(py).into_any()))
}

/// Value, first and second derivative (3, len(t)) of a profile spec.
#[pyfunction]
fn profile_eval<'py>(
    py: Python<'py>,
    spec: &Bound<'py, PyAny>,
    t: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = extract_profile(spec)?;
    let t = t.as_slice()?;
    crate::error::ensure_memory(
        "the profile's values at the times t",
        t.len(),
        3 * std::mem::size_of::<f64>(),
        "evaluate fewer times at once",
    )
    .map_err(to_pyerr)?;
    let mut out = vec![0.0; 3 * t.len()];
    for (i, &ti) in t.iter().enumerate() {
        if !ti.is_finite() {
            return Err(to_pyerr(CoreError::invalid(
                format!("profile time t[{i}]"),
                ti,
                "must be finite",
            )));
        }
        let (a, b, c) = p.eval(ti);
        if !(a.is_finite() && b.is_finite() && c.is_finite()) {
            return Err(to_pyerr(CoreError::invalid(
                format!("profile at t[{i}]"),
                ti,
                "its value or a derivative overflows double precision (not finite) there",
            )));
        }
        out[i] = a;
        out[t.len() + i] = b;
        out[2 * t.len() + i] = c;
    }
    Ok(out.into_pyarray(py).reshape([3, t.len()])?.into_any())
}

/// `atol` must be > 0: with 0, the error test divides 0 by 0 wherever a state component is
/// exactly zero (as at rest), and the run would be reported as blown up.
pub(crate) fn check_atol(atol: &[f64]) -> PyResult<()> {
    match atol.iter().find(|a| !(**a > 0.0)) {
        Some(a) => Err(to_pyerr(CoreError::invalid(
            "atol",
            a,
            "must be > 0 (a zero absolute tolerance fails wherever a state component is exactly \
             0, as at rest); use a small value such as 1e-12",
        ))),
        None => Ok(()),
    }
}

/// The compiled core of gimbal_rs (private: use the `gimbal_rs` package).
/// The instruction set the Monte Carlo lanes run on here: "avx512f", "avx2" or "portable".
#[pyfunction]
fn lane_isa() -> &'static str {
    crate::montecarlo::lanes::simd::lane_isa()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("PARAM_LEN", crate::params::PARAM_LEN)?;
    m.add(
        "PARAM_LAYOUT",
        crate::params::PARAM_LAYOUT.map(|(n, o, s)| (n, o, s.to_vec())),
    )?;
    m.add("BASE_CHANNELS", crate::base::CHANNEL_NAMES.to_vec())?;
    m.add(
        "CONTROL_LAYOUT",
        crate::control::study::CONTROL_LAYOUT.clone(),
    )?;
    m.add("PROFILE_MAX_DEPTH", crate::profile::MAX_DEPTH)?;
    // The integrator's defaults, said once (`SolverOptions::default`): Python's signatures and
    // the study files take theirs from here.
    let d = crate::SolverOptions::default();
    let defaults = pyo3::types::PyDict::new(m.py());
    defaults.set_item("rtol", d.rtol)?;
    defaults.set_item("atol", d.atol[0])?;
    defaults.set_item("max_step", d.max_step)?;
    defaults.set_item("max_steps", d.max_steps)?;
    defaults.set_item("method", d.method.name())?;
    m.add("SOLVER_DEFAULTS", defaults)?;
    m.add_function(wrap_pyfunction!(validate_params, m)?)?;
    m.add_function(wrap_pyfunction!(lane_isa, m)?)?;
    m.add_function(wrap_pyfunction!(mass_and_forcing, m)?)?;
    m.add_function(wrap_pyfunction!(profile_eval, m)?)?;
    run::register(m)?;
    montecarlo::register(m)?;
    designer::register(m)?;
    Ok(())
}
