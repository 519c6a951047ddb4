//! Bindings of the Monte Carlo batch runner and the equilibrium search: spec conversion, the GIL
//! released while samples run on a rayon pool, Ctrl-C and progress polled from the calling
//! thread every few tens of milliseconds, results as numpy arrays.

use super::{
    build_model, extract_profile, float_array, floats, gimbal_error, guarded, panic_error, to_pyerr,
};
use crate::error::CoreError;
use crate::integrate::{Method, SolverOptions};
use crate::model::base::CHANNEL_NAMES;
use crate::model::equilibrium::equilibrium as find_equilibrium;
use crate::model::params::Params;
use crate::model::profile::Profile;
use crate::random::{key_of, Dist};
use crate::run::montecarlo::control_study::ControlStudy;
use crate::run::montecarlo::disturbance::{Component, Disturbance, Freq, Quantity};
use crate::run::montecarlo::{
    code, default_components, run_started, run_study_started, Control, Initial, Job, SampleInput,
    SampleResult, StatsAt, Study, Table, Varied, NSTAT, NTRAJ, STAT_NAMES, TRAJ_NAMES,
};
use crate::run::simulate::{EventDef, EventKind, JointStop};
use crate::Model;
use numpy::ndarray::Ix2;
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Most threads a batch may ask for, per CPU: more only adds switching, and thousands of
/// threads take seconds to start and cannot be interrupted meanwhile.
const THREADS_PER_CPU: usize = 4;

/// The `threads` argument: None (all cores) or an integer 1 ..= THREADS_PER_CPU x the CPUs.
fn check_threads(threads: Option<&Bound<'_, PyAny>>) -> PyResult<Option<usize>> {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let max = THREADS_PER_CPU * cpus;
    let t = match threads {
        None => return Ok(None),
        Some(t) if t.is_none() => return Ok(None),
        Some(t) => t,
    };
    let n = if t.is_instance_of::<pyo3::types::PyBool>() {
        None
    } else {
        t.extract::<i64>().ok()
    };
    match n {
        Some(n) if n >= 1 && n as u64 <= max as u64 => Ok(Some(n as usize)),
        _ => Err(bad(
            "threads",
            t.repr().map(|r| r.to_string()).unwrap_or_default(),
            &format!(
                "expected an integer from 1 to {max} ({THREADS_PER_CPU} per CPU, {cpus} CPUs \
                 here), or None for all cores"
            ),
        )),
    }
}

/// Bytes a finished sample holds until it reaches numpy, and its numpy copy: the result itself,
/// its statistics, initial state, drawn values and message (Rust and Python), and a recorded
/// trajectory of `nt` points.
fn sample_bytes(ndrawn: usize, nt: usize, record: bool) -> usize {
    let floats = NSTAT + 6 + ndrawn + 6 + if record { nt * NTRAJ } else { 0 };
    std::mem::size_of::<SampleResult>() + 2 * 8 * floats + 160
}

fn ensure_batch_memory(n: usize, ndrawn: usize, nt: usize, record: bool) -> PyResult<()> {
    crate::error::ensure_memory(
        &format!("a batch of {n} samples"),
        n,
        sample_bytes(ndrawn, nt, record),
        "run fewer samples per call (chunk_size), or record no trajectories",
    )
    .map_err(to_pyerr)
}

fn bad(name: &str, value: impl ToString, reason: &str) -> PyErr {
    to_pyerr(CoreError::invalid(name, value, reason))
}

fn item<'py>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(key)?.ok_or_else(|| {
        bad(
            "Monte Carlo spec",
            key,
            "missing key (build specs in Python)",
        )
    })
}

pub(crate) fn dist(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<Dist> {
    let (kind, nums): (String, Vec<f64>) = obj
        .extract()
        .map_err(|_| bad(what, obj.to_string(), "expected (kind, [numbers])"))?;
    Dist::from_spec(what, &kind, &nums).map_err(to_pyerr)
}

fn job(d: &Bound<'_, PyDict>) -> PyResult<Job> {
    let t_eval: Option<Vec<f64>> = item(d, "t_eval")?.extract()?;
    let atol: Vec<f64> = item(d, "atol")?.extract()?;
    let stats_at = match item(d, "stats_at")?.extract::<String>()?.as_str() {
        "steps" => StatsAt::Steps,
        "t_eval" => StatsAt::OutputTimes,
        other => return Err(bad("stats_at", other, "expected 'steps' or 't_eval'")),
    };
    // Built-in events (as `simulate` takes them; no Python function) and joint stops (joint,
    // lower, upper, restitution), optional.
    let events: Vec<super::run::EventSpec> = match d.get_item("events")? {
        Some(v) if !v.is_none() => v.extract()?,
        _ => vec![],
    };
    let events = events
        .into_iter()
        .enumerate()
        .map(|(i, (kind, _, index, value, count, direction))| {
            let kind = EventKind::named(&kind, index, value).ok_or_else(|| {
                bad(
                    &format!("events[{i}] kind"),
                    &kind,
                    "Monte Carlo runs in Rust on all cores: use the built-in events of \
                     gimbal_rs.events (coordinate, rate, lock_index, camera_deviation, \
                     joint_stop), or run a Python event function with simulate",
                )
            })?;
            Ok(EventDef {
                kind,
                terminal: (count > 0).then_some(count),
                direction,
            })
        })
        .collect::<PyResult<Vec<_>>>()?;
    let stops: Vec<(usize, f64, f64, f64)> = match d.get_item("joint_stops")? {
        Some(v) if !v.is_none() => v.extract()?,
        _ => vec![],
    };
    let stops = stops.into_iter().map(JointStop::from).collect();
    Ok(Job {
        events,
        stops,
        t_span: (item(d, "t0")?.extract()?, item(d, "t1")?.extract()?),
        t_eval,
        stats_at,
        record: item(d, "record")?.extract()?,
        opts: SolverOptions {
            rtol: item(d, "rtol")?.extract()?,
            atol,
            first_step: item(d, "first_step")?.extract()?,
            max_step: item(d, "max_step")?.extract()?,
            max_steps: item(d, "max_steps")?.extract()?,
            method: Method::from_name(&item(d, "method")?.extract::<String>()?)
                .map_err(to_pyerr)?,
        },
    })
    .and_then(|j: Job| j.opts.check().map(|_| j).map_err(to_pyerr))
}

fn component(obj: &Bound<'_, PyAny>) -> PyResult<Component> {
    let d = obj.cast::<PyDict>()?;
    let name: String = item(d, "name")?.extract()?;
    let what = |f: &str| format!("disturbance.{name}.{f}");
    let (fkind, fnums): (String, Vec<f64>) = item(d, "freq")?.extract()?;
    let freq = match fkind.as_str() {
        "band" => {
            if fnums.len() != 3 || fnums[2] < 1.0 || fnums[2] > 64.0 {
                return Err(bad(
                    &what("band"),
                    format!("{fnums:?}"),
                    "expected [low, high, terms 1..64]",
                ));
            }
            Freq::Band {
                low: fnums[0],
                high: fnums[1],
                terms: fnums[2] as usize,
            }
        }
        "harmonics" => Freq::Harmonics {
            fundamental: dist(&what("fundamental"), &item(d, "fundamental")?)?,
            multiples: fnums
                .chunks(2)
                .map(|c| (c[0], *c.get(1).unwrap_or(&f64::NAN)))
                .collect(),
        },
        "constant" => Freq::Constant,
        other => {
            return Err(bad(
                &what("kind"),
                other,
                "expected band, harmonics or constant",
            ))
        }
    };
    let quantity = match item(d, "quantity")?.extract::<String>()?.as_str() {
        "displacement" => Quantity::Displacement,
        "acceleration" => Quantity::Acceleration,
        other => {
            return Err(bad(
                &what("quantity"),
                other,
                "expected 'displacement' or 'acceleration'",
            ))
        }
    };
    Ok(Component {
        // Each component's stream follows from its name, so a component keeps its draws when
        // others are added or removed.
        key: key_of(&format!("disturbance.{name}")),
        channels: item(d, "channels")?.extract()?,
        freq,
        amplitude: dist(&what("amplitude"), &item(d, "amplitude")?)?,
        quantity,
        name,
    })
}

fn study(d: &Bound<'_, PyDict>) -> PyResult<Study> {
    let params: Vec<f64> = item(d, "params")?.extract()?;
    let mut vary = vec![];
    for v in item(d, "vary")?.try_iter()? {
        // (index in the layout, the name the user gave, law): the stream follows the name.
        let (index, name, spec): (usize, String, Bound<'_, PyAny>) = v?.extract()?;
        vary.push(Varied {
            index,
            key: key_of(&format!("params.{name}")),
            dist: dist(&format!("vary.{name}"), &spec)?,
        });
    }
    let components = item(d, "components")?
        .try_iter()?
        .map(|c| component(&c?))
        .collect::<PyResult<Vec<_>>>()?;
    let rec = item(d, "recorded")?;
    let recorded = if rec.is_none() {
        None
    } else {
        let v = rec
            .try_iter()?
            .map(|p| extract_profile(&p?))
            .collect::<PyResult<Vec<Profile>>>()?;
        let arr: [Profile; 6] = v
            .try_into()
            .map_err(|_| bad("recorded motion", "profiles", "expected 6 channels"))?;
        Some(Box::new(arr))
    };
    let ini = item(d, "initial")?;
    let ini = ini.cast::<PyDict>()?;
    let dists = |key: &str| -> PyResult<[Dist; 3]> {
        let v: Vec<Bound<'_, PyAny>> = item(ini, key)?.extract()?;
        if v.len() != 3 {
            return Err(bad(
                &format!("initial.{key}"),
                v.len(),
                "expected 3 entries",
            ));
        }
        Ok([
            dist(&format!("initial.{key}[0]"), &v[0])?,
            dist(&format!("initial.{key}[1]"), &v[1])?,
            dist(&format!("initial.{key}[2]"), &v[2])?,
        ])
    };
    Ok(Study {
        params,
        vary,
        disturbance: Disturbance {
            components,
            recorded,
        },
        initial: Initial {
            equilibrium: item(ini, "equilibrium")?.extract()?,
            guess: item(ini, "guess")?.extract()?,
            q: dists("q")?,
            qd: dists("qd")?,
        },
    })
}

/// Run `work` on a helper thread with the GIL released; every POLL, take the GIL to check
/// signals and report progress. The samples go into `table` as they finish (allocated before
/// the run, so that an interrupt hands it over as it is). A KeyboardInterrupt (Ctrl-C, or
/// raised by the progress callback) sets the cancel flag: the table comes back with the
/// finished samples and `interrupted` is true.
fn polled<F>(
    py: Python<'_>,
    table: Table,
    progress: Option<Py<PyAny>>,
    work: F,
) -> PyResult<(Table, bool)>
where
    F: FnOnce(Control<'_>) -> Result<Vec<SampleResult>, CoreError> + Send,
{
    let total = table.n;
    let done = AtomicUsize::new(0);
    let report = |py: Python<'_>, n: usize| -> PyResult<()> {
        match &progress {
            Some(cb) => cb.bind(py).call1((n, total)).map(|_| ()),
            None => Ok(()),
        }
    };
    let table = Mutex::new(table);
    let sink = |rows: Vec<SampleResult>| {
        let mut t = table.lock().unwrap_or_else(|p| p.into_inner());
        for r in rows {
            t.put(r);
        }
        drop(t);
    };
    let mut last = usize::MAX;
    let (joined, error) = super::watched(
        py,
        |py| {
            let n = done.load(Ordering::Relaxed);
            if n != last {
                last = n;
                report(py, n)
            } else {
                Ok(())
            }
        },
        |cancel| {
            work(Control {
                threads: None,
                cancel: Some(&**cancel),
                progress: Some(&done),
                scalar: false,
                sink: Some(&sink),
            })
        },
    );
    match joined {
        Ok(Ok(rest)) => sink(rest),
        Ok(Err(e)) => return Err(to_pyerr(e)),
        Err(panic) => return Err(panic_error(py, &*panic)),
    }
    let table = table.into_inner().unwrap_or_else(|p| p.into_inner());
    // A sample the core panicked on is a bug, raised as one (the lanes caught it so that the
    // other threads' samples could finish and the process survive).
    if let Some((i, m)) = &table.internal {
        return Err(gimbal_error(py, format!("sample {i}: {m}")));
    }
    let error = match error {
        None => report(py, done.load(Ordering::Relaxed)).err(),
        e => e,
    };
    match error {
        None => Ok((table, false)),
        Some(e) if e.is_instance_of::<PyKeyboardInterrupt>(py) => Ok((table, true)),
        Some(e) => Err(e),
    }
}

/// The spec's integrator: SIMD lanes (the default) or one sample at a time.
fn scalar_engine(d: &Bound<'_, PyDict>) -> PyResult<bool> {
    match d.get_item("engine")? {
        None => Ok(false),
        Some(v) => match v.extract::<String>()?.as_str() {
            "lanes" => Ok(false),
            "scalar" => Ok(true),
            other => Err(bad("engine", other, "expected 'lanes' or 'scalar'")),
        },
    }
}

fn with_threads<'a>(ctl: Control<'a>, threads: Option<usize>, scalar: bool) -> Control<'a> {
    Control {
        threads,
        scalar,
        ..ctl
    }
}

/// The batch's table as the Python dict `_McResult`: every column moved into numpy, none
/// copied, so that an interrupted batch returns as fast whatever its size. Messages come as
/// one code per row (`message_code`) into the distinct `messages`.
fn results_dict(py: Python<'_>, t: Table, interrupted: bool) -> PyResult<Bound<'_, PyDict>> {
    let (n, ndrawn, nt) = (t.n, t.ndrawn, t.nt);
    let d = PyDict::new(py);
    let index: Vec<i64> = (t.start..t.start + n).map(|i| i as i64).collect();
    d.set_item("index", index.into_pyarray(py))?;
    d.set_item("status", t.status.into_pyarray(py))?;
    d.set_item("message_code", t.message.into_pyarray(py))?;
    d.set_item("messages", PyList::new(py, &t.messages)?)?;
    d.set_item("t_final", t.t_final.into_pyarray(py))?;
    d.set_item("t_event", t.t_event.into_pyarray(py))?;
    d.set_item("n_impacts", t.n_impacts.into_pyarray(py))?;
    d.set_item("energy_lost", t.energy_lost.into_pyarray(py))?;
    d.set_item("nfev", t.nfev.into_pyarray(py))?;
    d.set_item("n_accepted", t.n_accepted.into_pyarray(py))?;
    d.set_item("n_rejected", t.n_rejected.into_pyarray(py))?;
    // Column-major columns handed over as their (n, k) transposes: the table's columns are
    // then views, not one strided copy each.
    let rows = |v: Vec<f64>, k: usize| -> PyResult<Bound<'_, PyAny>> {
        v.into_pyarray(py).reshape([k, n])?.getattr("T")
    };
    d.set_item("stats", rows(t.stats, NSTAT)?)?;
    d.set_item("stat_names", STAT_NAMES.to_vec())?;
    d.set_item("q0", rows(t.q0, 3)?)?;
    d.set_item("qd0", rows(t.qd0, 3)?)?;
    d.set_item("drawn", rows(t.drawn, ndrawn)?)?;
    if t.record {
        d.set_item(
            "trajectory",
            t.trajectory.into_pyarray(py).reshape([n, nt, NTRAJ])?,
        )?;
    } else {
        d.set_item("trajectory", py.None())?;
    }
    d.set_item("trajectory_names", TRAJ_NAMES.to_vec())?;
    d.set_item("interrupted", interrupted)?;
    Ok(d)
}

/// Free a batch's inputs or results off the calling thread: their allocations (several per
/// sample) would cost an interrupted batch of any size time before its Ctrl-C is raised.
fn drop_later<T: Send + 'static>(v: T) {
    if std::thread::Builder::new().spawn(move || drop(v)).is_err() {
        // No thread to spare: freed here, when the spawn's closure (and `v`) is dropped.
    }
}

/// Samples `start..stop` of a study drawn with `seed` (see `gimbal_rs.montecarlo`).
#[pyfunction]
#[pyo3(signature = (spec, seed, start, stop, *, threads=None, progress=None))]
fn mc_study<'py>(
    py: Python<'py>,
    spec: &Bound<'py, PyDict>,
    seed: u64,
    start: usize,
    stop: usize,
    threads: Option<&Bound<'py, PyAny>>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    guarded(py, || {
        let threads = check_threads(threads)?;
        let st = study(spec)?;
        let cs = control_study(spec)?;
        let jb = job(spec)?;
        let scalar = scalar_engine(spec)?;
        if stop < start {
            return Err(bad(
                "sample range",
                format!("{start}..{stop}"),
                "needs start <= stop",
            ));
        }
        // The hand is a prescribed base: the events of its samples' three coordinates.
        if let Ok(p) = Params::from_slice(&st.params) {
            let fixed = crate::model::base::BaseMode::Fixed { theta: 0.0 };
            if let Ok(m) = Model::new(p, fixed, None) {
                jb.check_events(&m).map_err(to_pyerr)?;
            }
        }
        let nt = jb.t_eval.as_ref().map_or(0, |t| t.len());
        let ndrawn = st.vary.len() + cs.as_ref().map_or(0, |c| c.vary.len());
        let record = jb.record;
        ensure_batch_memory(stop - start, ndrawn, nt, record)?;
        let table = Table::new(start..stop, ndrawn, nt, record).map_err(to_pyerr)?;
        let (table, interrupted) = polled(py, table, progress, |ctl| {
            let ctl = with_threads(ctl, threads, scalar);
            match &cs {
                Some(c) => crate::run::montecarlo::control_study::run_study_started(
                    &st,
                    c,
                    seed,
                    start..stop,
                    &jb,
                    ctl,
                ),
                None => run_study_started(&st, seed, start..stop, &jb, ctl),
            }
        })?;
        results_dict(py, table, interrupted)
    })
}

/// Fully specified samples: one parameter row per sample (or one for all), one base spec for
/// all or a list of them (one per sample), given initial states (n, k).
#[pyfunction]
#[pyo3(signature = (params, base, q0, qd0, spec, *, threads=None, progress=None))]
#[allow(clippy::too_many_arguments)]
fn mc_batch<'py>(
    py: Python<'py>,
    params: &Bound<'py, PyAny>,
    base: &Bound<'py, PyAny>,
    q0: &Bound<'py, PyAny>,
    qd0: &Bound<'py, PyAny>,
    spec: &Bound<'py, PyDict>,
    threads: Option<&Bound<'py, PyAny>>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    guarded(py, || {
        let threads = check_threads(threads)?;
        let jb = job(spec)?;
        let cs = control_study(spec)?;
        let scalar = scalar_engine(spec)?;
        let (q0, qd0) = (
            float_array::<Ix2>("q0", q0)?,
            float_array::<Ix2>("qd0", qd0)?,
        );
        let (q0, qd0) = (q0.as_array(), qd0.as_array());
        let n = q0.nrows();
        let nt = jb.t_eval.as_ref().map_or(0, |t| t.len());
        // The samples' inputs (two state rows each, with their allocations) and their results.
        crate::error::ensure_memory(
            &format!("the initial states of a batch of {n} samples"),
            n,
            2 * (std::mem::size_of::<Vec<f64>>() + 16 + 8 * q0.ncols()),
            "run fewer samples per call",
        )
        .map_err(to_pyerr)?;
        ensure_batch_memory(n, 0, nt, jb.record)?;
        if qd0.nrows() != n {
            return Err(bad(
                "qd0",
                qd0.nrows(),
                &format!("expected {n} rows, as q0"),
            ));
        }
        let prm = float_array::<Ix2>("params", params)?;
        let prm = prm.as_array();
        if prm.nrows() != 1 && prm.nrows() != n {
            return Err(bad(
                "params",
                prm.nrows(),
                &format!("expected 1 or {n} rows"),
            ));
        }
        let bases: Vec<Bound<'py, PyAny>> = match base.cast::<PyList>() {
            Ok(l) => l.iter().collect(),
            Err(_) => vec![base.clone()],
        };
        if bases.len() != 1 && bases.len() != n {
            return Err(bad(
                "base",
                format!("a list of {}", bases.len()),
                &format!("expected one base for all samples or one per sample ({n})"),
            ));
        }
        let n_models = prm.nrows().max(bases.len());
        // Models are built up front (with the GIL: base specs are Python objects); a row that fails
        // validation is kept as an error for its sample only.
        crate::error::ensure_memory(
            "the batch's models (one per parameter row or base)",
            n_models,
            std::mem::size_of::<Result<Model, String>>() + 256,
            "pass one parameter row for all samples, or fewer samples per call",
        )
        .map_err(to_pyerr)?;
        let mut models: Vec<Result<Model, String>> = Vec::with_capacity(n_models);
        let one = |k: usize, len: usize| if len == 1 { 0 } else { k };
        for k in 0..n_models {
            let row: Vec<f64> = prm.row(one(k, prm.nrows())).iter().copied().collect();
            let m = match Params::from_slice(&row) {
                Err(e) => Err(e.to_string()),
                Ok(_) => {
                    build_model(&row, &bases[one(k, bases.len())], None).map_err(|e| e.to_string())
                }
            };
            models.push(m);
        }
        if let Some(Ok(m)) = models.iter().find(|m| m.is_ok()) {
            jb.check_events(m).map_err(to_pyerr)?;
            let (na, dim) = (jb.opts.atol.len(), 2 * m.ncoords());
            if na != 1 && na != dim {
                return Err(bad(
                    "atol",
                    format!("{na} values"),
                    &format!(
                        "give one value or one per state component: {dim} for the {} base",
                        m.base.kind()
                    ),
                ));
            }
        }
        let rows: Vec<(Vec<f64>, Vec<f64>)> = (0..n)
            .map(|i| (q0.row(i).to_vec(), qd0.row(i).to_vec()))
            .collect();
        let record = jb.record;
        let table = Table::new(0..n, 0, nt, record).map_err(to_pyerr)?;
        let (table, interrupted) = polled(py, table, progress, |ctl| {
            let build = |i: usize| -> Result<SampleInput, CoreError> {
                let m = &models[if models.len() == 1 { 0 } else { i }];
                let model = m
                    .clone()
                    .map_err(|msg| CoreError::invalid("params", format!("row {i}"), msg))?;
                let s = SampleInput {
                    model,
                    q0: rows[i].0.clone(),
                    qd0: rows[i].1.clone(),
                    drawn: vec![],
                };
                // Motors and controller (the sensor noise of sample i from its own stream).
                match &cs {
                    Some(c) => c.apply(0, i, s),
                    None => Ok(s),
                }
            };
            run_started(0..n, build, &jb, with_threads(ctl, threads, scalar))
        })?;
        let d = results_dict(py, table, interrupted);
        drop_later((rows, models));
        d
    })
}

/// The static resting pose (see `gimbal_rs.equilibrium`).
#[pyfunction]
#[pyo3(signature = (params, base, guess, t=0.0))]
fn equilibrium<'py>(
    py: Python<'py>,
    params: &Bound<'py, PyAny>,
    base: &Bound<'py, PyAny>,
    guess: [f64; 3],
    t: f64,
) -> PyResult<Bound<'py, PyDict>> {
    guarded(py, || {
        if !t.is_finite() {
            return Err(bad("t", t, "the time of the pose must be finite"));
        }
        let model = build_model(&floats("params", params)?, base, None)?;
        let e = find_equilibrium(&model, t, guess).map_err(to_pyerr)?;
        let d = PyDict::new(py);
        d.set_item("q", e.q.to_vec().into_pyarray(py))?;
        d.set_item("gradient", e.gradient)?;
        d.set_item("curvatures", e.curvatures.to_vec().into_pyarray(py))?;
        d.set_item("iterations", e.iterations)?;
        Ok(d)
    })
}

/// Check a study spec whole (parameters, laws, hand motion, initial state, job) without
/// running a sample: the checks `mc_study` makes, once, before a batch is split up.
#[pyfunction]
fn mc_validate(py: Python<'_>, spec: &Bound<'_, PyDict>) -> PyResult<()> {
    guarded(py, || {
        let st = study(spec)?;
        control_study(spec)?;
        let jb = job(spec)?;
        scalar_engine(spec)?;
        st.validate().and_then(|_| jb.validate()).map_err(to_pyerr)
    })
}

/// Check a study's motors and controller (`gimbal_rs.control.study_control_spec`, None: the
/// motors off) as `mc_validate` does: the laws of their numbers, and what the lanes run.
#[pyfunction]
fn mc_check_control(py: Python<'_>, control: &Bound<'_, PyAny>) -> PyResult<()> {
    guarded(py, || {
        let spec = PyDict::new(py);
        spec.set_item("control", control)?;
        control_study(&spec).map(|_| ())
    })
}

/// Check one law `(kind, numbers)`, named `what` in the error.
#[pyfunction]
fn mc_check_dist(py: Python<'_>, what: &str, kind: &str, nums: Vec<f64>) -> PyResult<()> {
    guarded(py, || {
        Dist::from_spec(what, kind, &nums)
            .map(|_| ())
            .map_err(to_pyerr)
    })
}

/// A law as the `(kind, numbers)` Python builds its `Distribution` from.
fn dist_spec(py: Python<'_>, d: &Dist) -> PyResult<Py<PyAny>> {
    let (kind, nums) = d.spec();
    Ok((kind, nums).into_pyobject(py)?.into_any().unbind())
}

/// The default hand model's components, as `gimbal_rs.montecarlo.Component` takes them
/// (`montecarlo::default_components`: defined once, in the core).
#[pyfunction]
fn mc_default_components(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    guarded(py, || {
        let mut out = Vec::new();
        for c in default_components() {
            let d = PyDict::new(py);
            d.set_item("name", &c.name)?;
            let chans: Vec<&str> = c.channels.iter().map(|&k| CHANNEL_NAMES[k]).collect();
            d.set_item("channels", chans)?;
            d.set_item("amplitude", dist_spec(py, &c.amplitude)?)?;
            match &c.freq {
                Freq::Band { low, high, terms } => {
                    d.set_item("kind", "band")?;
                    d.set_item("band", (*low, *high))?;
                    d.set_item("terms", *terms)?;
                }
                Freq::Harmonics {
                    fundamental,
                    multiples,
                } => {
                    d.set_item("kind", "harmonics")?;
                    d.set_item("fundamental", dist_spec(py, fundamental)?)?;
                    d.set_item("harmonics", multiples.clone())?;
                }
                Freq::Constant => d.set_item("kind", "constant")?,
            }
            let quantity = match c.quantity {
                Quantity::Displacement => "displacement",
                Quantity::Acceleration => "acceleration",
            };
            d.set_item("quantity", quantity)?;
            out.push(d);
        }
        Ok(out)
    })
}

/// A Monte Carlo spec's motors and controller: `spec["control"]`, the control spec of
/// `gimbal_rs.control` with `vary`, a list of (name in `CONTROL_LAYOUT`, law); None (or no
/// key): the motors are off.
fn control_study(spec: &Bound<'_, PyDict>) -> PyResult<Option<ControlStudy>> {
    let Some(obj) = spec.get_item("control")?.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    let (control, _) = super::control::parse_control(&obj)?;
    let mut cs = ControlStudy::new(control);
    for e in obj.get_item("vary")?.try_iter()? {
        let (name, law): (String, Bound<'_, PyAny>) = e?.extract()?;
        let d = dist(&format!("vary.{name}"), &law)?;
        cs = cs.vary(&name, d).map_err(to_pyerr)?;
    }
    cs.validate().map_err(to_pyerr)?;
    Ok(Some(cs))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(mc_study, m)?)?;
    m.add_function(wrap_pyfunction!(mc_batch, m)?)?;
    m.add_function(wrap_pyfunction!(equilibrium, m)?)?;
    m.add_function(wrap_pyfunction!(mc_validate, m)?)?;
    m.add_function(wrap_pyfunction!(mc_check_dist, m)?)?;
    m.add_function(wrap_pyfunction!(mc_check_control, m)?)?;
    m.add_function(wrap_pyfunction!(mc_default_components, m)?)?;
    let status = PyDict::new(m.py());
    for (name, c) in code::NAMES {
        status.set_item(name, c)?;
    }
    m.add("MC_STATUS", status)?;
    m.add("MC_STAT_NAMES", STAT_NAMES.to_vec())?;
    m.add("MC_TRAJECTORY_NAMES", TRAJ_NAMES.to_vec())?;
    Ok(())
}
