//! Bindings of the designer's functions (src/designer/): flat float64 arrays in (shapes checked
//! by `gimbal_rs.designer`), the GIL released, dicts of numpy arrays out.

use super::{build_model, detached, floats, interruptible, to_pyerr};
use crate::designer::{
    self, Angles, AtLock, InverseDynamics, Start, Strategy, LOCK_TOL as CORE_LOCK_TOL,
};
use crate::error::CoreError;
use nalgebra::{Matrix3, Vector3};
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A flat array as consecutive blocks of `size` numbers, each made into a `T`.
fn blocks<T>(
    name: &str,
    v: &[f64],
    size: usize,
    what: &str,
    make: fn(&[f64]) -> T,
) -> PyResult<Vec<T>> {
    if v.len() % size != 0 {
        return Err(to_pyerr(CoreError::invalid(
            name,
            format!("{} numbers", v.len()),
            format!("expected {what}"),
        )));
    }
    Ok(v.chunks_exact(size).map(make).collect())
}

/// Rotation matrices from a flat row-major array of n 3 x 3 blocks.
fn rotations(name: &str, v: &[f64]) -> PyResult<Vec<Matrix3<f64>>> {
    blocks(
        name,
        v,
        9,
        "3 x 3 rotation matrices",
        Matrix3::from_row_slice,
    )
}

fn vectors(name: &str, v: &[f64]) -> PyResult<Vec<Vector3<f64>>> {
    blocks(name, v, 3, "3-vectors", Vector3::from_column_slice)
}

fn start(branch: f64, near: Option<[f64; 3]>) -> PyResult<Start> {
    if let Some(q) = near {
        if let Some(i) = q.iter().position(|x| !x.is_finite()) {
            return Err(to_pyerr(CoreError::invalid(
                format!("near[{i}]"),
                q[i],
                "must be finite",
            )));
        }
        return Ok(Start::Near(q));
    }
    if branch != 1.0 && branch != -1.0 {
        return Err(to_pyerr(CoreError::invalid(
            "branch",
            branch,
            "expected +1 (sin phi >= 0) or -1 (sin phi <= 0)",
        )));
    }
    Ok(Start::Branch(branch))
}

fn parse_strategy(strategy: &str, rho: f64, azimuth: f64) -> PyResult<Strategy> {
    Ok(match strategy {
        "hold-rho" => Strategy::HoldRho { rho },
        "level" => Strategy::Level,
        "track-aligned" => Strategy::TrackAligned { azimuth },
        other => {
            return Err(to_pyerr(CoreError::invalid(
                "strategy",
                other,
                "expected \"hold-rho\", \"level\" or \"track-aligned\"",
            )))
        }
    })
}

fn flat(rows: &[[f64; 3]]) -> Vec<f64> {
    rows.iter().flatten().copied().collect()
}

fn angles_dict<'py>(py: Python<'py>, a: Angles) -> PyResult<Bound<'py, PyDict>> {
    let n = a.q.len();
    let d = PyDict::new(py);
    d.set_item("q", flat(&a.q).into_pyarray(py).reshape([n, 3])?)?;
    d.set_item("alt", flat(&a.alt).into_pyarray(py).reshape([n, 3])?)?;
    d.set_item("flagged", a.flagged.into_pyarray(py))?;
    d.set_item("lock_index", a.lock_index.into_pyarray(py))?;
    Ok(d)
}

/// Joint angles of camera orientations (see `gimbal_rs.designer.camera_angles`).
#[pyfunction]
#[pyo3(signature = (r_c, r_h, *, branch=1.0, near=None, at_lock="flag", lock_tol=CORE_LOCK_TOL))]
fn camera_angles<'py>(
    py: Python<'py>,
    r_c: &Bound<'py, PyAny>,
    r_h: &Bound<'py, PyAny>,
    branch: f64,
    near: Option<[f64; 3]>,
    at_lock: &str,
    lock_tol: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let rc = rotations("R_C", &floats("R_C", r_c)?)?;
    let rh = rotations("R_H", &floats("R_H", r_h)?)?;
    let at = match at_lock {
        "flag" => AtLock::Flag,
        "raise" => AtLock::Raise,
        other => {
            return Err(to_pyerr(CoreError::invalid(
                "at_lock",
                other,
                "expected \"flag\" or \"raise\"",
            )))
        }
    };
    let s = start(branch, near)?;
    let a = interruptible(py, rc.len(), move || {
        designer::camera_angles(&rc, &rh, s, at, lock_tol)
    })?;
    angles_dict(py, a)
}

/// Joint angles pointing the lens along directions (see `gimbal_rs.designer.pointing_angles`).
#[pyfunction]
#[pyo3(signature = (d, r_h, strategy, *, rho=0.0, azimuth=0.0, branch=1.0, near=None,
                    lock_tol=CORE_LOCK_TOL))]
fn pointing_angles<'py>(
    py: Python<'py>,
    d: &Bound<'py, PyAny>,
    r_h: &Bound<'py, PyAny>,
    strategy: &str,
    rho: f64,
    azimuth: f64,
    branch: f64,
    near: Option<[f64; 3]>,
    lock_tol: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let dirs = vectors("d", &floats("d", d)?)?;
    let rh = rotations("R_H", &floats("R_H", r_h)?)?;
    let strat = parse_strategy(strategy, rho, azimuth)?;
    let s = start(branch, near)?;
    let a = interruptible(py, dirs.len(), move || {
        designer::pointing_angles(&dirs, &rh, strat, s, lock_tol)
    })?;
    angles_dict(py, a)
}

/// Lock and pointing indices and the lens direction at joint angles on handles.
#[pyfunction]
#[pyo3(signature = (q, r_h, joints=[true, true, true]))]
fn pointing_index<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    r_h: &Bound<'py, PyAny>,
    joints: [bool; 3],
) -> PyResult<Bound<'py, PyDict>> {
    let qs = vectors("q", &floats("q", q)?)?;
    let rh = rotations("R_H", &floats("R_H", r_h)?)?;
    if qs.len() != rh.len() {
        return Err(to_pyerr(CoreError::invalid(
            "R_H",
            format!("{} handle orientations", rh.len()),
            format!("give one per row of q ({})", qs.len()),
        )));
    }
    let out = interruptible(py, qs.len(), move || {
        let mut pi = Vec::with_capacity(qs.len());
        let mut li = Vec::with_capacity(qs.len());
        let mut dd: Vec<f64> = Vec::with_capacity(3 * qs.len());
        for (i, (q, h)) in qs.iter().zip(&rh).enumerate() {
            designer::poll(i)?;
            if let Some(k) = q.iter().position(|x| !x.is_finite()) {
                return Err(CoreError::invalid(
                    format!("q[{i}, {k}]"),
                    q[k],
                    "must be finite",
                ));
            }
            designer::check_rotation(&format!("R_H[{i}]"), h)?;
            let qa = [q[0], q[1], q[2]];
            let dir: Vector3<f64> = (h * designer::zxz(&qa)).column(0).into();
            pi.push(designer::pointing_index(
                &designer::motor_axes(h, &qa),
                &dir,
                joints,
            ));
            li.push(q[1].sin().abs());
            dd.extend(dir.iter());
        }
        Ok((pi, li, dd))
    })?;
    let n = out.0.len();
    let d = PyDict::new(py);
    d.set_item("pointing_index", out.0.into_pyarray(py))?;
    d.set_item("lock_index", out.1.into_pyarray(py))?;
    d.set_item("d", out.2.into_pyarray(py).reshape([n, 3])?)?;
    Ok(d)
}

fn id_dict<'py>(py: Python<'py>, r: InverseDynamics, n: usize) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("tau", r.tau.into_pyarray(py).reshape([n, r.k])?)?;
    d.set_item("F_cam", r.f_cam.into_pyarray(py).reshape([n, 3])?)?;
    d.set_item("F_A2", r.f_a2.into_pyarray(py).reshape([n, 3])?)?;
    d.set_item("F_A1", r.f_a1.into_pyarray(py).reshape([n, 3])?)?;
    d.set_item("lock_index", r.lock_index.into_pyarray(py))?;
    Ok(d)
}

/// Generalized forces `M q'' - f` along a motion (see `gimbal_rs.designer.inverse_dynamics`).
#[pyfunction]
fn inverse_dynamics<'py>(
    py: Python<'py>,
    params: &Bound<'py, PyAny>,
    base: &Bound<'py, PyAny>,
    t: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    qdd: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let model = build_model(&floats("params", params)?, base, None)?;
    let (t, q, qd, qdd) = (
        floats("t", t)?,
        floats("q", q)?,
        floats("qd", qd)?,
        floats("qdd", qdd)?,
    );
    let n = t.len();
    let r = interruptible(py, n, move || {
        designer::inverse_dynamics(&model, &t, &q, &qd, &qdd)
    })?;
    id_dict(py, r, n)
}

/// The exact state-space matrices about a state (see `gimbal_rs.designer.linearize`); with a
/// control spec, of the model with its motors (their rotor inertia, friction and limits).
#[pyfunction]
#[pyo3(signature = (params, base, q, qd, t, tau, control=None))]
#[allow(clippy::too_many_arguments)]
fn linearize<'py>(
    py: Python<'py>,
    params: &Bound<'py, PyAny>,
    base: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    t: f64,
    tau: [f64; 3],
    control: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let model = build_model(&floats("params", params)?, base, None)?;
    let (model, _) = super::control::apply(model, control)?;
    let (q, qd) = (floats("q", q)?, floats("qd", qd)?);
    let l = detached(py, move || designer::linearize(&model, t, &q, &qd, tau))?;
    let (n, m) = (l.a.nrows(), l.b.ncols());
    // nalgebra is column-major: the transpose's storage is row-major.
    let a =
        l.a.transpose()
            .as_slice()
            .to_vec()
            .into_pyarray(py)
            .reshape([n, n])?;
    let b =
        l.b.transpose()
            .as_slice()
            .to_vec()
            .into_pyarray(py)
            .reshape([n, m])?;
    Ok((
        a.into_any(),
        b.into_any(),
        l.qdd.into_pyarray(py).into_any(),
    ))
}

/// Joint trajectory holding the camera at a world orientation, with its inverse dynamics (see
/// `gimbal_rs.designer.holding`).
#[pyfunction]
#[pyo3(signature = (params, base, t, target, *, branch=1.0, near=None, lock_tol=CORE_LOCK_TOL))]
fn hold_orientation<'py>(
    py: Python<'py>,
    params: &Bound<'py, PyAny>,
    base: &Bound<'py, PyAny>,
    t: &Bound<'py, PyAny>,
    target: &Bound<'py, PyAny>,
    branch: f64,
    near: Option<[f64; 3]>,
    lock_tol: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let model = build_model(&floats("params", params)?, base, None)?;
    let r = rotations("target", &floats("target", target)?)?;
    if r.len() != 1 {
        return Err(to_pyerr(CoreError::invalid(
            "target",
            format!("{} matrices", r.len()),
            "expected one 3 x 3 rotation",
        )));
    }
    let t = floats("t", t)?;
    let n = t.len();
    let s = start(branch, near)?;
    let (h, id) = interruptible(py, n, move || {
        let h =
            designer::hold_orientation(&designer::joint_model(&model)?, &t, &r[0], s, lock_tol)?;
        let id = designer::held_forces(&model, &t, &h)?;
        Ok((h, id))
    })?;
    hold_dict(py, h, id, n)
}

fn hold_dict<'py>(
    py: Python<'py>,
    h: designer::Hold,
    (id, xdd): (InverseDynamics, Option<Vec<f64>>),
    n: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let d = id_dict(py, id, n)?;
    if let Some(x) = xdd {
        d.set_item("xdd", x.into_pyarray(py))?;
    }
    d.set_item("q", h.q.into_pyarray(py).reshape([n, 3])?)?;
    d.set_item("qd", h.qd.into_pyarray(py).reshape([n, 3])?)?;
    d.set_item("qdd", h.qdd.into_pyarray(py).reshape([n, 3])?)?;
    Ok(d)
}

/// Joint trajectory keeping the lens on a fixed world direction with rho held, with its
/// inverse dynamics (see `gimbal_rs.designer.holding`).
#[pyfunction]
#[pyo3(signature = (params, base, t, d, d_rate, d_acc, strategy, *, rho=0.0, azimuth=0.0,
                    branch=1.0, near=None, lock_tol=CORE_LOCK_TOL))]
fn hold_direction<'py>(
    py: Python<'py>,
    params: &Bound<'py, PyAny>,
    base: &Bound<'py, PyAny>,
    t: &Bound<'py, PyAny>,
    d: &Bound<'py, PyAny>,
    d_rate: &Bound<'py, PyAny>,
    d_acc: &Bound<'py, PyAny>,
    strategy: &str,
    rho: f64,
    azimuth: f64,
    branch: f64,
    near: Option<[f64; 3]>,
    lock_tol: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let model = build_model(&floats("params", params)?, base, None)?;
    let strat = parse_strategy(strategy, rho, azimuth)?;
    let (p, dp, ddp) = (
        vectors("d", &floats("d", d)?)?,
        vectors("d_rate", &floats("d_rate", d_rate)?)?,
        vectors("d_acc", &floats("d_acc", d_acc)?)?,
    );
    if dp.len() != p.len() || ddp.len() != p.len() {
        return Err(to_pyerr(CoreError::invalid(
            "d_rate, d_acc",
            format!("{} and {} vectors", dp.len(), ddp.len()),
            format!("give one per direction ({})", p.len()),
        )));
    }
    let targets: Vec<designer::DirectionTarget> = (0..p.len())
        .map(|i| designer::DirectionTarget {
            p: p[i],
            dp: dp[i],
            ddp: ddp[i],
        })
        .collect();
    let t = floats("t", t)?;
    let n = t.len();
    let s = start(branch, near)?;
    let (h, id) = interruptible(py, n, move || {
        let joints = designer::joint_model(&model)?;
        let h = designer::hold_direction(&joints, &t, &targets, strat, s, lock_tol)?;
        let id = designer::held_forces(&model, &t, &h)?;
        Ok((h, id))
    })?;
    hold_dict(py, h, id, n)
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(hold_direction, m)?)?;
    m.add_function(wrap_pyfunction!(camera_angles, m)?)?;
    m.add_function(wrap_pyfunction!(pointing_angles, m)?)?;
    m.add_function(wrap_pyfunction!(pointing_index, m)?)?;
    m.add_function(wrap_pyfunction!(inverse_dynamics, m)?)?;
    m.add_function(wrap_pyfunction!(linearize, m)?)?;
    m.add_function(wrap_pyfunction!(hold_orientation, m)?)?;
    m.add("DESIGNER_LOCK_TOL", CORE_LOCK_TOL)?;
    Ok(())
}
