//! Binding of the motors and controllers: the control spec built by `gimbal_rs.control` into a
//! core [`Control`], a Python callable as a [`CustomLaw`], and a run's control record as numpy
//! arrays.

use super::{extract_profile, to_pyerr};
use crate::error::{CoreError, Result};
use crate::model::control::{
    Chain, Control, Controller, CustomLaw, Encoder, FeedForward, FollowShape, Law, LowPass, Motor,
    Noise, Notch, Record, Target,
};
use crate::model::profile::Profile;
use numpy::{IntoPyArray, PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::{Arc, Mutex};

/// A Python callable `controller(t, y) -> 3 torques` (y = [q, qd] as measured), called at the
/// control rate with the GIL taken. An exception it raises stops the run and is re-raised.
#[derive(Debug)]
pub(crate) struct PyLaw {
    func: Py<PyAny>,
    pub(crate) raised: Mutex<Option<PyErr>>,
}

impl CustomLaw for PyLaw {
    fn torques(&self, t: f64, y: &[f64]) -> Result<[f64; 3]> {
        Python::attach(|py| {
            let call = || -> PyResult<[f64; 3]> {
                let arr = PyArray1::from_slice(py, y);
                let out = self.func.bind(py).call1((t, arr))?;
                let v: Vec<f64> = out.extract().map_err(|_| {
                    to_pyerr(CoreError::invalid(
                        "controller return value",
                        out.repr().map(|r| r.to_string()).unwrap_or_default(),
                        "a custom controller must return three torques (rho, phi, psi), N m",
                    ))
                })?;
                v.try_into().map_err(|v: Vec<f64>| {
                    to_pyerr(CoreError::invalid(
                        "controller return value",
                        format!("{} numbers", v.len()),
                        "a custom controller must return three torques (rho, phi, psi), N m",
                    ))
                })
            };
            call().map_err(|e| {
                let msg = e.to_string();
                *self.raised.lock().expect("one run at a time") = Some(e);
                CoreError::Integration {
                    message: format!(
                        "the custom controller failed at t = {}: {msg}",
                        crate::error::g(t)
                    ),
                    t,
                }
            })
        })
    }
}

fn motor(obj: &Bound<'_, PyAny>) -> PyResult<Option<Motor>> {
    if obj.is_none() {
        return Ok(None);
    }
    #[allow(clippy::type_complexity)]
    let (limit, armature, viscous, coulomb, width, kt, resistance, stiffness, damping, encoder): (
        f64,
        f64,
        f64,
        f64,
        f64,
        Option<f64>,
        Option<f64>,
        Option<f64>,
        f64,
        String,
    ) = obj.extract()?;
    Ok(Some(Motor {
        limit,
        armature,
        viscous,
        coulomb,
        width,
        kt,
        resistance,
        stiffness,
        stiffness_damping: damping,
        encoder: Encoder::parse(&encoder, "Motor.encoder").map_err(to_pyerr)?,
    }))
}

/// Check a `Motor`'s numbers (its `spec()` tuple) by the core's one rule, naming them
/// `Motor.field`: what `gimbal_rs.control.Motor` checks at construction.
#[pyfunction]
pub(crate) fn validate_motor(spec: &Bound<'_, PyAny>) -> PyResult<()> {
    match motor(spec)? {
        Some(m) => m.check("Motor").map_err(to_pyerr),
        None => Err(to_pyerr(CoreError::invalid(
            "Motor",
            "None",
            "give the motor's spec tuple",
        ))),
    }
}

fn profiles3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Box<[Profile; 3]>> {
    let items: Vec<Bound<'_, PyAny>> = obj.extract()?;
    let ps = items
        .iter()
        .map(extract_profile)
        .collect::<PyResult<Vec<_>>>()?;
    let n = ps.len();
    let arr: [Profile; 3] = ps.try_into().map_err(|_| {
        to_pyerr(CoreError::invalid(
            what,
            format!("{n} profiles"),
            "give three (rho, phi, psi or x, y, z)",
        ))
    })?;
    Ok(Box::new(arr))
}

/// `("attitude", kp (3), ki (3), kd (3), target, orientation (9) or None, follow_tau,
/// direction or None, chain)`, the gains about the camera's pitch, roll and yaw axes.
type AttitudeSpec<'py> = (
    String,
    [f64; 3],
    [f64; 3],
    [f64; 3],
    String,
    Option<Vec<f64>>,
    f64,
    Option<Bound<'py, PyAny>>,
    Bound<'py, PyAny>,
);

/// A low-pass `(order, cutoff Hz, q)` or None.
type LowPassSpec = Option<(u8, f64, f64)>;
/// The chain's spec tuple (see [`chain`]).
type ChainSpec = (
    LowPassSpec,
    Vec<(f64, f64, f64)>,
    LowPassSpec,
    f64,
    f64,
    f64,
);

/// The signal chain `(gyro low-pass, [(centre, width, depth)], D-term low-pass, follow
/// deadband rad, expo, speed rad/s)`, as `gimbal_rs.control.AttitudeController` builds it.
fn chain(obj: &Bound<'_, PyAny>) -> PyResult<Chain> {
    let (gyro, notches, dterm, deadband, expo, speed): ChainSpec = obj.extract()?;
    let lp = |s: LowPassSpec| s.map(|(order, cutoff, q)| LowPass { order, cutoff, q });
    Ok(Chain {
        gyro: lp(gyro),
        notches: notches
            .into_iter()
            .map(|(centre, width, depth)| Notch {
                centre,
                width,
                depth,
            })
            .collect(),
        dterm: lp(dterm),
        follow: FollowShape {
            deadband,
            expo,
            speed,
        },
    })
}

/// The signal chain's biquads `[b0, b1, b2, a1, a2]` per stage (gyro low-pass, three
/// notches, D-term low-pass; the identity where a filter is absent) at control rate `rate`
/// (None: continuous, which refuses filters), checked as a controller at that rate is: the
/// one design of the filters, which the loop analysis puts in its loop.
#[pyfunction]
#[pyo3(signature = (spec, rate))]
pub(crate) fn chain_coefficients(
    spec: &Bound<'_, PyAny>,
    rate: Option<f64>,
) -> PyResult<Vec<[f64; 5]>> {
    let c = chain(spec)?;
    c.validate(rate).map_err(to_pyerr)?;
    Ok(match rate {
        Some(r) => c.coefficients(1.0 / r).to_vec(),
        None => vec![crate::model::control::chain::IDENTITY; crate::model::control::chain::STAGES],
    })
}

/// The law from `(kind, ...)` as `gimbal_rs.control` builds it.
fn law(obj: &Bound<'_, PyAny>) -> PyResult<(Law, Option<Arc<PyLaw>>)> {
    let kind: String = obj.get_item(0)?.extract()?;
    Ok(match kind.as_str() {
        "joint" => {
            let (_, kp, ki, kd, reference): (
                String,
                [f64; 3],
                [f64; 3],
                [f64; 3],
                Bound<'_, PyAny>,
            ) = obj.extract()?;
            let reference = profiles3(&reference, "controller.reference")?;
            (
                Law::Joint {
                    kp,
                    ki,
                    kd,
                    reference,
                },
                None,
            )
        }
        "attitude" => {
            let (_, kp, ki, kd, target, orientation, tau, direction, ch): AttitudeSpec<'_> =
                obj.extract()?;
            let chain = Box::new(chain(&ch)?);
            let target = match (target.as_str(), orientation, direction) {
                ("hold", r, _) => Target::Hold(match r {
                    Some(r) if r.len() == 9 => Some(nalgebra::Matrix3::from_row_slice(&r)),
                    Some(r) => {
                        return Err(to_pyerr(CoreError::invalid(
                            "controller.orientation",
                            format!("{} numbers", r.len()),
                            "give a 3x3 rotation matrix",
                        )))
                    }
                    None => None,
                }),
                ("follow", _, _) => Target::Follow { tau },
                ("point", _, Some(d)) => Target::Point {
                    direction: profiles3(&d, "controller.direction")?,
                },
                (other, _, _) => {
                    return Err(to_pyerr(CoreError::invalid(
                        "controller.target",
                        other,
                        "expected 'hold', 'follow' or 'point' (with a direction)",
                    )))
                }
            };
            (
                Law::Attitude {
                    kp,
                    ki,
                    kd,
                    target,
                    chain,
                },
                None,
            )
        }
        "custom" => {
            let (_, func): (String, Py<PyAny>) = obj.extract()?;
            let l = Arc::new(PyLaw {
                func,
                raised: Mutex::new(None),
            });
            (Law::Custom(l.clone()), Some(l))
        }
        other => {
            return Err(to_pyerr(CoreError::invalid(
                "controller kind",
                other,
                "expected joint, attitude or custom",
            )))
        }
    })
}

/// The control spec `{"motors": [3 x None | tuple], "controller": None | dict}`, with the
/// custom law (if any) whose exception the run re-raises.
pub(crate) fn parse_control(obj: &Bound<'_, PyAny>) -> PyResult<(Control, Option<Arc<PyLaw>>)> {
    let motors_obj = obj.get_item("motors")?;
    let items: Vec<Bound<'_, PyAny>> = motors_obj.extract()?;
    if items.len() != 3 {
        return Err(to_pyerr(CoreError::invalid(
            "motors",
            format!("{} entries", items.len()),
            "give three (one per joint rho, phi, psi; None for no motor)",
        )));
    }
    let motors = [motor(&items[0])?, motor(&items[1])?, motor(&items[2])?];
    let c = obj.get_item("controller")?;
    if c.is_none() {
        return Ok((
            Control {
                motors,
                controller: None,
            },
            None,
        ));
    }
    let (law, custom) = law(&c.get_item("law")?)?;
    let ff: String = c.get_item("feedforward")?.extract()?;
    let feedforward = match ff.as_str() {
        "none" => FeedForward::None,
        "gravity" => FeedForward::Gravity,
        "computed_torque" => FeedForward::ComputedTorque,
        other => {
            return Err(to_pyerr(CoreError::invalid(
                "controller.feedforward",
                other,
                "expected 'none', 'gravity' or 'computed_torque'",
            )))
        }
    };
    let (encoder, encoder_rate, attitude, gyro, seed, tones): (
        f64,
        f64,
        f64,
        f64,
        u64,
        Vec<(f64, f64)>,
    ) = c.get_item("noise")?.extract()?;
    let controller = Controller {
        law,
        feedforward,
        rate: c.get_item("rate")?.extract()?,
        delay: c.get_item("delay")?.extract()?,
        noise: Noise {
            encoder,
            encoder_rate,
            attitude,
            gyro,
            seed,
            tones,
        },
        anti_windup: c.get_item("anti_windup")?.extract()?,
        slew: c.get_item("slew_limit")?.extract()?,
    };
    Ok((
        Control {
            motors,
            controller: Some(controller),
        },
        custom,
    ))
}

/// A run's control record as a dict of numpy arrays.
pub(crate) fn control_dict<'py>(py: Python<'py>, rec: Record) -> PyResult<Bound<'py, PyDict>> {
    let n = rec.att_error.len();
    let d = PyDict::new(py);
    let a3 = |v: Vec<f64>| -> PyResult<Bound<'py, PyAny>> {
        Ok(v.into_pyarray(py).reshape([n, 3])?.into_any())
    };
    d.set_item("tau_cmd", a3(rec.cmd)?)?;
    d.set_item("tau", a3(rec.tau)?)?;
    d.set_item("saturated", rec.saturated.into_pyarray(py).reshape([n, 3])?)?;
    d.set_item("friction", a3(rec.friction)?)?;
    d.set_item("current", a3(rec.current)?)?;
    d.set_item("power", a3(rec.power)?)?;
    d.set_item("attitude_error", rec.att_error.into_pyarray(py))?;
    d.set_item("integral", a3(rec.integral)?)?;
    d.set_item("target_yaw", rec.target_yaw.into_pyarray(py))?;
    // A compliant model's rotors (the names of crate::kernel::outputs::COMPLIANCE_OUTPUTS).
    if rec.compliant {
        let [angle, rate, spring] = crate::kernel::outputs::COMPLIANCE_OUTPUTS;
        d.set_item(angle, a3(rec.rotor_angle)?)?;
        d.set_item(rate, a3(rec.rotor_rate)?)?;
        d.set_item(spring, a3(rec.spring_torque)?)?;
        d.set_item("rotor_kinetic", rec.rotor_kinetic.into_pyarray(py))?;
        d.set_item("spring_potential", rec.spring_potential.into_pyarray(py))?;
    }
    Ok(d)
}

/// `model` with the motors and controller of a spec (None: as it is), and the custom law
/// whose exception a run re-raises.
pub(crate) fn apply(
    model: crate::model::Model,
    spec: Option<&Bound<'_, PyAny>>,
) -> PyResult<(crate::model::Model, Option<Arc<PyLaw>>)> {
    match spec {
        None => Ok((model, None)),
        Some(s) if s.is_none() => Ok((model, None)),
        Some(s) => {
            let (control, custom) = parse_control(s)?;
            Ok((model.with_control(control).map_err(to_pyerr)?, custom))
        }
    }
}

/// The exception a custom controller raised during the run, if any.
pub(crate) fn raised(custom: &Option<Arc<PyLaw>>) -> Option<PyErr> {
    custom
        .as_ref()
        .and_then(|c| c.raised.lock().expect("one run at a time").take())
}
