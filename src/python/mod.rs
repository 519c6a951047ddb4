//! The pyo3 binding layer: converts arrays and specs, releases the GIL, maps CoreError to the
//! Python exceptions of `gimbal_rs.errors`. No physics lives here.

mod control;
mod designer;
mod handle;
mod montecarlo;
mod run;

use crate::error::CoreError;
use crate::integrate::Cancel;
use crate::model::base::BaseMode;
use crate::model::params::Params;
use crate::model::profile::Profile;
use crate::model::Model;
use numpy::ndarray::{Dimension, Ix1};
use numpy::{IntoPyArray, PyArray, PyArrayMethods, PyReadonlyArray, PyUntypedArrayMethods};
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use std::cell::{Cell, RefCell};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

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
                CoreError::OutOfMemory { .. } => errors.getattr("ResourceError")?.call1((msg,))?,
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

/// How often the calling thread wakes to check Ctrl-C (and report progress) while [`watched`]
/// work runs; it also wakes the moment the work ends.
pub(crate) const POLL: std::time::Duration = std::time::Duration::from_millis(10);

/// The one cancel mechanism of long core calls (Monte Carlo batches, the designer's sample
/// loops): `work` runs on a helper thread with the GIL released and polls `cancel`; every
/// [`POLL`] the calling thread takes the GIL, checks signals and runs `tick` (a progress
/// report), and the first error either raises sets `cancel` and is returned with the work's
/// outcome (a panic of the work as `Err`).
pub(crate) fn watched<T: Send>(
    py: Python<'_>,
    mut tick: impl FnMut(Python<'_>) -> PyResult<()> + Send,
    work: impl FnOnce(&Arc<AtomicBool>) -> T + Send,
) -> (std::thread::Result<T>, Option<PyErr>) {
    let cancel = Arc::new(AtomicBool::new(false));
    let finished = AtomicBool::new(false);
    let mut error: Option<PyErr> = None;
    let out = py.detach(|| {
        std::thread::scope(|s| {
            let caller = std::thread::current();
            let (finished, cancel) = (&finished, &cancel);
            let handle = s.spawn(move || {
                let r = catch_unwind(AssertUnwindSafe(|| work(cancel)));
                finished.store(true, Ordering::Release);
                caller.unpark();
                r
            });
            while !finished.load(Ordering::Acquire) {
                std::thread::park_timeout(POLL);
                if finished.load(Ordering::Acquire) || error.is_some() {
                    continue;
                }
                Python::attach(|py| {
                    if let Err(e) = py.check_signals().and_then(|_| tick(py)) {
                        error = Some(e);
                        cancel.store(true, Ordering::Relaxed);
                    }
                });
            }
            handle.join().unwrap_or_else(Err)
        })
    });
    (out, error)
}

/// Pure-Rust work over many samples that Ctrl-C interrupts ([`watched`]; the designer's loops
/// poll the flag, see `crate::designer::cancellable`): KeyboardInterrupt (or what a signal
/// handler raised) within a poll or two whatever the size. `n`: the samples; below a few
/// thousand the work runs on this thread (a helper thread would cost more than it saves).
pub(crate) fn interruptible<T: Send>(
    py: Python<'_>,
    n: usize,
    work: impl FnOnce() -> Result<T, CoreError> + Send,
) -> PyResult<T> {
    if n < 4096 {
        return detached(py, work);
    }
    let (out, raised) = watched(
        py,
        |_| Ok(()),
        |cancel| crate::designer::cancellable(cancel.clone(), work),
    );
    if let Some(e) = raised {
        return Err(e);
    }
    match out {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_pyerr(e)),
        Err(panic) => Err(panic_error(py, &*panic)),
    }
}

/// A profile from its `(kind, numbers, children)` spec, at most `profile::MAX_DEPTH` levels
/// deep.
pub(crate) fn extract_profile(obj: &Bound<'_, PyAny>) -> PyResult<Profile> {
    extract_profile_at(obj, 1)
}

fn extract_profile_at(obj: &Bound<'_, PyAny>, depth: usize) -> PyResult<Profile> {
    if depth > crate::model::profile::MAX_DEPTH {
        return Err(to_pyerr(CoreError::invalid(
            "profile",
            format!(
                "a tree more than {} levels deep",
                crate::model::profile::MAX_DEPTH
            ),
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

/// An array argument `name` as a float64 array of `D`'s dimensions, whatever its strides (a
/// view, a column, a negative stride, Fortran order, read-only): never numpy's untyped
/// "not contiguous" or pyo3's TypeError. Anything else is refused with an
/// InvalidParameterError naming the argument (the `gimbal_rs` functions convert lists, other
/// dtypes and 0-d arrays before they call the core).
pub(crate) fn float_array<'py, D: Dimension>(
    name: &str,
    obj: &Bound<'py, PyAny>,
) -> PyResult<PyReadonlyArray<'py, f64, D>> {
    let want = D::NDIM.map_or("a".to_string(), |n| format!("a {n}-D"));
    let refuse = |what: String| {
        to_pyerr(CoreError::invalid(
            name,
            what,
            format!(
                "expected {want} numpy array of float64 (call the gimbal_rs functions, which \
                 convert lists, other dtypes and shapes, rather than gimbal_rs._core)"
            ),
        ))
    };
    match obj.cast::<PyArray<f64, D>>() {
        Ok(a) => a
            .try_readonly()
            .map_err(|_| refuse("an array being written to elsewhere".into())),
        Err(_) => Err(refuse(match obj.cast::<numpy::PyUntypedArray>() {
            Ok(a) => format!("a {}-D array of dtype {}", a.ndim(), a.dtype().str()?),
            Err(_) => {
                let ty = obj
                    .get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_default();
                format!("a {ty}")
            }
        })),
    }
}

/// A 1-D float64 array argument's values, copied (see [`float_array`]: any strides); a
/// MemoryError, never an abort, when the copy does not fit.
pub(crate) fn floats(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let a = float_array::<Ix1>(name, obj)?;
    copied(name, a.as_array().iter().copied(), a.len())
}

/// An optional 1-D float64 array argument (None: absent), as [`floats`].
pub(crate) fn floats_opt(name: &str, obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Vec<f64>>> {
    match obj {
        Some(o) if !o.is_none() => floats(name, o).map(Some),
        _ => Ok(None),
    }
}

fn copied<T>(name: &str, it: impl Iterator<Item = T>, n: usize) -> PyResult<Vec<T>> {
    let mut out = Vec::new();
    crate::error::try_reserve(
        &mut out,
        n,
        &format!("a copy of {name}"),
        "pass fewer values at once",
    )
    .map_err(to_pyerr)?;
    out.extend(it);
    Ok(out)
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
fn validate_params(params: &Bound<'_, PyAny>) -> PyResult<()> {
    Params::from_slice(&floats("params", params)?)
        .map(|_| ())
        .map_err(to_pyerr)
}

/// Mass matrix (n, n) and forcing vector (n,) at one state.
#[pyfunction]
#[pyo3(signature = (params, base, q, qd, t, torques=None))]
fn mass_and_forcing<'py>(
    py: Python<'py>,
    params: &Bound<'py, PyAny>,
    base: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    t: f64,
    torques: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    handle::CompiledModel::build(params, base, torques, None)?.mass_and_forcing(py, q, qd, t)
}

/// Value, first and second derivative (3, len(t)) of a profile spec.
#[pyfunction]
fn profile_eval<'py>(
    py: Python<'py>,
    spec: &Bound<'py, PyAny>,
    t: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = extract_profile(spec)?;
    let t = &floats("t", t)?;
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

/// The integrator options checked by the one rule of [`crate::SolverOptions::check`]: what
/// simulate, the Monte Carlo batches and the study files' [solver] table all call. `method`
/// is checked by name too.
#[pyfunction]
#[pyo3(signature = (rtol, atol, first_step, max_step, max_steps, method="RK45"))]
fn check_solver_options(
    py: Python<'_>,
    rtol: f64,
    atol: Vec<f64>,
    first_step: Option<f64>,
    max_step: f64,
    max_steps: i64,
    method: &str,
) -> PyResult<()> {
    guarded(py, || {
        crate::SolverOptions::check_max_steps(max_steps.into()).map_err(to_pyerr)?;
        let opts = crate::SolverOptions {
            rtol,
            atol,
            first_step,
            max_step,
            max_steps: max_steps as usize,
            method: crate::integrate::Method::from_name(method).map_err(to_pyerr)?,
        };
        opts.check().map_err(to_pyerr)
    })
}

/// The compiled core of gimbal_rs (private: use the `gimbal_rs` package).
/// The instruction set the Monte Carlo lanes run on here: "avx512f", "avx2" or "portable".
#[pyfunction]
fn lane_isa() -> &'static str {
    crate::kernel::simd::lane_isa()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("PARAM_LEN", crate::model::params::PARAM_LEN)?;
    m.add(
        "PARAM_LAYOUT",
        crate::model::params::PARAM_LAYOUT.map(|(n, o, s)| (n, o, s.to_vec())),
    )?;
    m.add("BASE_CHANNELS", crate::model::base::CHANNEL_NAMES.to_vec())?;
    m.add(
        "COMPLIANCE_OUTPUTS",
        crate::kernel::outputs::COMPLIANCE_OUTPUTS.to_vec(),
    )?;
    m.add(
        "MOTOR_ENCODERS",
        crate::model::control::Encoder::NAMES.to_vec(),
    )?;
    m.add(
        "CONTROL_LAYOUT",
        crate::run::montecarlo::control_study::CONTROL_LAYOUT.clone(),
    )?;
    m.add("PROFILE_MAX_DEPTH", crate::model::profile::MAX_DEPTH)?;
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
    m.add("SOLVER_MAX_STEPS", crate::SolverOptions::MAX_STEPS)?;
    m.add("MIN_RTOL", crate::integrate::MIN_RTOL)?;
    m.add_function(wrap_pyfunction!(check_solver_options, m)?)?;
    m.add_function(wrap_pyfunction!(validate_params, m)?)?;
    m.add_function(wrap_pyfunction!(control::validate_motor, m)?)?;
    m.add_function(wrap_pyfunction!(control::chain_coefficients, m)?)?;
    m.add_function(wrap_pyfunction!(lane_isa, m)?)?;
    m.add_function(wrap_pyfunction!(mass_and_forcing, m)?)?;
    m.add_function(wrap_pyfunction!(profile_eval, m)?)?;
    run::register(m)?;
    handle::register(m)?;
    montecarlo::register(m)?;
    designer::register(m)?;
    Ok(())
}
