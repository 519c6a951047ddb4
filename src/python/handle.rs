//! The compiled model handle: a (parameters, base, torques, motors and controller) validated
//! and assembled into the core's `Model` once, so that repeated calls on it (`simulate` in a
//! user's loop, `mass_and_forcing` over a grid, the derived outputs of its runs) do not rebuild
//! it. The module's plain functions (`simulate`, `mass_and_forcing`, `outputs`) build one and
//! call it: one code path.

use super::control::PyLaw;
use super::run::copy_of;
use super::run::{arr, derived_into, py_event, DenseSolution, EventSpec, DERIVED_ROW_BYTES};
use super::{build_model, detached_interruptible, floats, floats_opt, to_pyerr};
use crate::error::CoreError;
use crate::integrate::{Method, SolverOptions};
use crate::model::Model;
use crate::run::simulate::{
    integrate, outputs_table, Event, EventKind, JointStop, RunOptions, Trajectory,
};
use nalgebra::SVector;
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::{Arc, Mutex};

/// A validated model, built once: `CompiledModel(params, base, torques=None, control=None)`
/// with the flat parameters, the base spec `(kind, [profile specs])`, the joint torques'
/// profile specs and the control spec of `gimbal_rs.control`.
#[pyclass(frozen, module = "gimbal_rs._core")]
pub(crate) struct CompiledModel {
    model: Model,
    /// A Python controller's callable (its exception is kept to re-raise).
    custom: Option<Arc<PyLaw>>,
    /// Runs of a model with a Python controller take turns: the callable's raised-exception
    /// slot is the model's, so two runs at once (from two threads) could take each other's.
    serial: Mutex<()>,
}

fn state<const N: usize>(model: &Model, name: &str, v: &[f64]) -> PyResult<SVector<f64, N>> {
    crate::run::simulate::validate_state(model, name, v).map_err(to_pyerr)?;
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

impl CompiledModel {
    pub(crate) fn build(
        params: &Bound<'_, PyAny>,
        base: &Bound<'_, PyAny>,
        torques: Option<&Bound<'_, PyAny>>,
        control: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let model = build_model(&floats("params", params)?, base, torques)?;
        let (model, custom) = super::control::apply(model, control)?;
        Ok(CompiledModel {
            model,
            custom,
            serial: Mutex::new(()),
        })
    }
}

#[pymethods]
impl CompiledModel {
    #[new]
    #[pyo3(signature = (params, base, torques=None, control=None))]
    fn py_new(
        params: &Bound<'_, PyAny>,
        base: &Bound<'_, PyAny>,
        torques: Option<&Bound<'_, PyAny>>,
        control: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        Self::build(params, base, torques, control)
    }

    /// The number of coordinates k (3, or 4 with the force-driven base's slide).
    #[getter]
    fn n_coords(&self) -> usize {
        self.model.ncoords()
    }

    /// Mass matrix (k, k) and forcing vector (k,) at one state.
    #[pyo3(signature = (q, qd, t=0.0))]
    pub(crate) fn mass_and_forcing<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        t: f64,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        if !t.is_finite() {
            return Err(to_pyerr(CoreError::invalid("t", t, "must be finite")));
        }
        let n = self.model.ncoords();
        let (q, qd) = (floats("q", q)?, floats("qd", qd)?);
        let (m, f) = if n == 3 {
            mf::<3>(&self.model, &q, &qd, t)?
        } else {
            mf::<4>(&self.model, &q, &qd, t)?
        };
        let m = m.into_pyarray(py).reshape([n, n])?.into_any();
        Ok((m, f.into_pyarray(py).into_any()))
    }

    /// One run from `(q0, qd0)` over `[t0, t1]`: the states at the output times, the events,
    /// impacts, the dense solution and the control record, as a dict.
    #[pyo3(signature = (q0, qd0, t0, t1, *, t_eval=None, rtol=1e-6, atol=None,
                        first_step=None, max_step=f64::INFINITY, max_steps=1_000_000,
                        method="RK45", dense_output=false, events=None, stops=None))]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn simulate<'py>(
        &self,
        py: Python<'py>,
        q0: &Bound<'py, PyAny>,
        qd0: &Bound<'py, PyAny>,
        t0: f64,
        t1: f64,
        t_eval: Option<&Bound<'py, PyAny>>,
        rtol: f64,
        atol: Option<&Bound<'py, PyAny>>,
        first_step: Option<f64>,
        max_step: f64,
        max_steps: usize,
        method: &str,
        dense_output: bool,
        events: Option<Vec<EventSpec>>,
        stops: Option<Vec<(usize, f64, f64, f64)>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let q0 = floats("q0", q0)?;
        let qd0 = floats("qd0", qd0)?;
        let t_eval = floats_opt("t_eval", t_eval)?;
        let atol = floats_opt("atol", atol)?.unwrap_or_else(|| SolverOptions::default().atol);
        let opts = SolverOptions {
            rtol,
            atol,
            first_step,
            max_step,
            max_steps,
            method: Method::from_name(method).map_err(to_pyerr)?,
        };
        opts.check().map_err(to_pyerr)?;
        let stops: Vec<JointStop> = stops
            .unwrap_or_default()
            .into_iter()
            .map(JointStop::from)
            .collect();
        let specs = events.unwrap_or_default();
        let n_events = specs.len();
        let model: &Model = &self.model;
        let serial = self.custom.as_ref().map(|_| &self.serial);
        let raised: Arc<Mutex<Option<PyErr>>> = Arc::new(Mutex::new(None));
        let slot = raised.clone();
        let out = detached_interruptible(py, move |cancel| {
            let mut evs = Vec::with_capacity(specs.len());
            for (i, (kind, func, index, value, count, direction)) in specs.into_iter().enumerate() {
                let g = match (kind.as_str(), func) {
                    ("callable", Some(f)) => py_event(f, slot.clone(), i),
                    (k, _) => {
                        let kind = EventKind::named(k, index, value).ok_or_else(|| {
                            CoreError::invalid(
                                format!("events[{i}] kind"),
                                k,
                                "build events with gimbal_rs.events",
                            )
                        })?;
                        kind.function(model, &stops)?
                    }
                };
                evs.push(Event {
                    g,
                    terminal: (count > 0).then_some(count),
                    direction,
                });
            }
            let run = RunOptions {
                events: evs,
                stops: stops.clone(),
                dense_output,
            };
            let _one_run = serial.map(|m| m.lock().unwrap_or_else(|p| p.into_inner()));
            let mut tr = integrate(
                model,
                &q0,
                &qd0,
                (t0, t1),
                t_eval.as_deref(),
                &opts,
                Some(cancel),
                run,
            )?;
            tr.finish_control(model)?;
            // Outputs are computed on first read, unless the states are so large that one might
            // not be finite: then now, so that the run raises IntegrationError here.
            let eager = !tr.outputs_surely_finite(model);
            if eager {
                tr.derive(model)?;
            }
            Ok((tr, eager))
        });
        if let Some(e) = raised.lock().expect("event error slot").take() {
            return Err(e);
        }
        if let Some(e) = super::control::raised(&self.custom) {
            return Err(e);
        }
        let (mut tr, eager) = out?;
        // The derived outputs are computed when first read: make sure now that they will fit, so
        // that a run too large for them fails here, with the fix, and not at an attribute read.
        crate::error::ensure_memory(
            "the derived outputs at the output times",
            tr.len(),
            DERIVED_ROW_BYTES,
            "pass fewer output times (t_eval), or a shorter t_span",
        )
        .map_err(to_pyerr)?;
        let (n, k) = (tr.len(), tr.ncoords);
        let d = PyDict::new(py);
        let status = tr.status.clone().unwrap_or(crate::Status::Success);
        d.set_item(intern!(py, "status"), status.code())?;
        d.set_item(intern!(py, "message"), status.message())?;
        d.set_item(intern!(py, "t_failed"), status.time())?;
        d.set_item(intern!(py, "nfev"), tr.stats.nfev)?;
        d.set_item(intern!(py, "n_accepted"), tr.stats.n_accepted)?;
        d.set_item(intern!(py, "n_rejected"), tr.stats.n_rejected)?;
        d.set_item(intern!(py, "t_final"), tr.t_final)?;
        let mut t_events = Vec::with_capacity(n_events);
        let mut y_events = Vec::with_capacity(n_events);
        if eager {
            derived_into(py, &mut tr, &d)?;
        }
        for (te, ye) in std::mem::take(&mut tr.t_events)
            .into_iter()
            .zip(std::mem::take(&mut tr.y_events))
        {
            let m = te.len();
            t_events.push(arr(py, te, &[m])?);
            y_events.push(arr(py, ye, &[m, 2 * k])?);
        }
        d.set_item(intern!(py, "t_events"), t_events)?;
        d.set_item(intern!(py, "y_events"), y_events)?;
        let impacts: Vec<(f64, usize, f64, f64, f64, f64)> = tr
            .impacts
            .iter()
            .map(|i| {
                (
                    i.t,
                    i.joint,
                    i.limit,
                    i.rate_before,
                    i.rate_after,
                    i.energy_lost,
                )
            })
            .collect();
        d.set_item(intern!(py, "impacts"), impacts)?;
        match tr.dense {
            Some(sol) => {
                let failed = status.code() < 0;
                d.set_item(
                    intern!(py, "sol"),
                    Py::new(py, DenseSolution::new(sol, failed))?,
                )?
            }
            None => d.set_item(intern!(py, "sol"), py.None())?,
        }
        if let Some(rec) = tr.control.take() {
            d.set_item(
                intern!(py, "control"),
                super::control::control_dict(py, rec)?,
            )?;
        }
        d.set_item(intern!(py, "t"), arr(py, tr.t, &[n])?)?;
        d.set_item(intern!(py, "q"), arr(py, tr.q, &[n, k])?)?;
        d.set_item(intern!(py, "qd"), arr(py, tr.qd, &[n, k])?)?;
        d.set_item(intern!(py, "qdd"), arr(py, tr.qdd, &[n, k])?)?;
        Ok(d)
    }

    /// The derived outputs of docs/MODEL.md at states `(t, q, qd)`, (n,), (n, k), (n, k), with
    /// the accelerations `qdd` when known (else computed): a dict of numpy arrays.
    #[pyo3(signature = (t, q, qd, qdd=None))]
    pub(crate) fn outputs<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (t, q, qd) = (floats("t", t)?, floats("q", q)?, floats("qd", qd)?);
        let qdd = floats_opt("qdd", qdd)?;
        let model: &Model = &self.model;
        let mut tr = super::detached(py, move || match qdd {
            Some(qdd) => {
                let k = model.ncoords();
                if q.len() != t.len() * k || qd.len() != q.len() || qdd.len() != q.len() {
                    return Err(CoreError::invalid(
                        "states",
                        format!(
                            "{} times, {} q, {} qd, {} qdd values",
                            t.len(),
                            q.len(),
                            qd.len(),
                            qdd.len()
                        ),
                        format!("give {k} values of each per time"),
                    ));
                }
                let mut tr = Trajectory {
                    ncoords: k,
                    t,
                    q,
                    qd,
                    qdd,
                    ..Default::default()
                };
                tr.derive(model)?;
                Ok(tr)
            }
            None => outputs_table(model, &t, &q, &qd),
        })?;
        let d = PyDict::new(py);
        let (n, k) = (tr.len(), tr.ncoords);
        d.set_item(
            "qdd",
            arr(py, copy_of("the accelerations", &tr.qdd)?, &[n, k])?,
        )?;
        derived_into(py, &mut tr, &d)?;
        Ok(d)
    }
}

/// One run on a model built for it ([`CompiledModel::simulate`]).
#[pyfunction]
#[pyo3(signature = (params, base, q0, qd0, t0, t1, *, t_eval=None, rtol=1e-6, atol=None,
                    first_step=None, max_step=f64::INFINITY, max_steps=1_000_000, torques=None,
                    method="RK45", dense_output=false, events=None, stops=None, control=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate<'py>(
    py: Python<'py>,
    params: &Bound<'py, PyAny>,
    base: &Bound<'py, PyAny>,
    q0: &Bound<'py, PyAny>,
    qd0: &Bound<'py, PyAny>,
    t0: f64,
    t1: f64,
    t_eval: Option<&Bound<'py, PyAny>>,
    rtol: f64,
    atol: Option<&Bound<'py, PyAny>>,
    first_step: Option<f64>,
    max_step: f64,
    max_steps: usize,
    torques: Option<&Bound<'py, PyAny>>,
    method: &str,
    dense_output: bool,
    events: Option<Vec<EventSpec>>,
    stops: Option<Vec<(usize, f64, f64, f64)>>,
    control: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    CompiledModel::build(params, base, torques, control)?.simulate(
        py,
        q0,
        qd0,
        t0,
        t1,
        t_eval,
        rtol,
        atol,
        first_step,
        max_step,
        max_steps,
        method,
        dense_output,
        events,
        stops,
    )
}

/// The derived outputs of docs/MODEL.md at states `(t, q, qd)`, (n,), (n, k), (n, k), with the
/// accelerations `qdd` when known (else computed): a dict of numpy arrays, in one call.
#[pyfunction]
#[pyo3(signature = (params, base, t, q, qd, qdd=None, torques=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn outputs<'py>(
    py: Python<'py>,
    params: &Bound<'py, PyAny>,
    base: &Bound<'py, PyAny>,
    t: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    qdd: Option<&Bound<'py, PyAny>>,
    torques: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    CompiledModel::build(params, base, torques, None)?.outputs(py, t, q, qd, qdd)
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<CompiledModel>()?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(outputs, m)?)?;
    Ok(())
}
