//! Monte Carlo with motors on: a study's motors and controller, and laws over their numbers
//! (torque limits, motor constants, gains, sensor noise, the control rate), drawn per sample by
//! the study's own mechanism ([`Varied`]: a law and a stream keyed by the number's name), so
//! sample `i` depends only on `(seed, i)` here too.
//!
//! The numbers a study may vary are named in [`CONTROL_LAYOUT`], as the parameters are in
//! `PARAM_LAYOUT`; a [`Varied`] entry's `index` points into it.

use crate::error::{CoreError, Result};
use crate::model::control::{Control, Law};
use crate::random::{key_of, Stream};
use crate::run::montecarlo::{
    run_started, with_not_run, Control as Run, Job, SampleInput, SampleResult, Study, Varied,
};

const JOINTS: [&str; 3] = ["rho", "phi", "psi"];
const MOTOR_FIELDS: [&str; 9] = [
    "torque_limit",
    "armature",
    "viscous",
    "coulomb",
    "coulomb_width",
    "kt",
    "resistance",
    "stiffness",
    "stiffness_damping",
];
const GAINS: [&str; 3] = ["kp", "ki", "kd"];
const NOISE: [&str; 4] = ["encoder", "encoder_rate", "attitude", "gyro"];
/// The attitude law's gain axes (`GAIN_AXES`' order).
const AXES: [&str; 3] = ["pitch", "roll", "yaw"];
const LOWPASSES: [&str; 2] = ["gyro_lowpass", "dterm_lowpass"];
const LOWPASS_FIELDS: [&str; 2] = ["cutoff", "q"];
const NOTCH_FIELDS: [&str; 3] = ["centre", "width", "depth"];
const FOLLOW: [&str; 3] = ["follow_deadband", "follow_expo", "follow_speed"];

/// Entries of [`CONTROL_LAYOUT`] up to the attitude law's per-axis gains (the numbers before
/// the signal chain's).
const NBASE: usize = MOTOR_FIELDS.len() * 4 + 3 * 4 + 4 + 2;
/// Entries of [`CONTROL_LAYOUT`].
pub const NCONTROL: usize = NBASE + 9 + 1 + 4 + 3 * crate::model::control::chain::MAX_NOTCHES + 3;

/// The names of the control numbers a study may vary, in index order: `motors.<field>` (every
/// joint that has a motor, one draw), `motors.<joint>.<field>`, `controller.<gain>` (the
/// attitude law's gain, or a joint law's gain on all three joints), `controller.<gain>.<joint>`
/// (a joint law), `controller.noise.<sensor>` (standard deviations), `controller.rate` (Hz)
/// and `controller.follow_tau` (s); then the attitude law's per-axis gains
/// `controller.<gain>.<pitch|roll|yaw>`, `controller.slew_limit` (N m/s), the low-passes'
/// `controller.<gyro_lowpass|dterm_lowpass>.<cutoff|q>`, the notches'
/// `controller.notches.<k>.<centre|width|depth>` and the follow shaping's
/// `controller.follow_<deadband|expo|speed>`.
pub static CONTROL_LAYOUT: std::sync::LazyLock<Vec<String>> = std::sync::LazyLock::new(|| {
    let mut v = Vec::with_capacity(NCONTROL);
    for f in MOTOR_FIELDS {
        v.push(format!("motors.{f}"));
    }
    for j in JOINTS {
        for f in MOTOR_FIELDS {
            v.push(format!("motors.{j}.{f}"));
        }
    }
    for g in GAINS {
        v.push(format!("controller.{g}"));
    }
    for g in GAINS {
        for j in JOINTS {
            v.push(format!("controller.{g}.{j}"));
        }
    }
    for s in NOISE {
        v.push(format!("controller.noise.{s}"));
    }
    v.push("controller.rate".into());
    v.push("controller.follow_tau".into());
    for g in GAINS {
        for a in AXES {
            v.push(format!("controller.{g}.{a}"));
        }
    }
    v.push("controller.slew_limit".into());
    for l in LOWPASSES {
        for f in LOWPASS_FIELDS {
            v.push(format!("controller.{l}.{f}"));
        }
    }
    for k in 0..crate::model::control::chain::MAX_NOTCHES {
        for f in NOTCH_FIELDS {
            v.push(format!("controller.notches.{k}.{f}"));
        }
    }
    for f in FOLLOW {
        v.push(format!("controller.{f}"));
    }
    debug_assert_eq!(v.len(), NCONTROL);
    v
});

/// The index of a control number's name in [`CONTROL_LAYOUT`].
pub fn control_index(name: &str) -> Option<usize> {
    CONTROL_LAYOUT.iter().position(|n| n == name)
}

/// Set the number `index` of [`CONTROL_LAYOUT`] in `c` to `x`, or say why it is not there.
pub fn set(c: &mut Control, index: usize, x: f64) -> Result<()> {
    let name = || CONTROL_LAYOUT.get(index).cloned().unwrap_or_default();
    let absent = |why: &str| Err(CoreError::invalid("vary", name(), why.to_string()));
    let nm = MOTOR_FIELDS.len();
    if index < nm * 4 {
        let (joint, field) = (index / nm, index % nm);
        let joints: Vec<usize> = if joint == 0 {
            (0..3).filter(|&j| c.motors[j].is_some()).collect()
        } else {
            vec![joint - 1]
        };
        if joints.is_empty() || joints.iter().any(|&j| c.motors[j].is_none()) {
            return absent(
                "varies a motor's number, but that joint has no motor: give it one (motors=)",
            );
        }
        for j in joints {
            let m = c.motors[j].as_mut().expect("checked above");
            match field {
                0 => m.limit = x,
                1 => m.armature = x,
                2 => m.viscous = x,
                3 => m.coulomb = x,
                4 => m.width = x,
                5 => m.kt = Some(x),
                6 => {
                    if m.kt.is_none() {
                        return absent("varies the winding resistance of a motor without kt: give the motor a torque constant");
                    }
                    m.resistance = Some(x)
                }
                _ => {
                    // Compliance is a joint's structure (its rotor a body of its own, with
                    // states of its own): a draw varies a compliant joint's numbers only.
                    if !m.compliant() {
                        return absent("varies a joint's compliance, but its motor is rigid: give the motor a stiffness (Motor(stiffness=..., armature=...))");
                    }
                    if field == 7 {
                        m.stiffness = Some(x)
                    } else {
                        m.stiffness_damping = x
                    }
                }
            }
        }
        return Ok(());
    }
    let Some(ctl) = c.controller.as_mut() else {
        return absent("varies a controller's number, but the study has none: give controller=");
    };
    let k = index - nm * 4;
    match k {
        0..=11 => {
            let (g, joint) = if k < 3 {
                (k, None)
            } else {
                ((k - 3) / 3, Some((k - 3) % 3))
            };
            match (&mut ctl.law, joint) {
                (Law::Attitude { kp, ki, kd, .. }, None) => *[kp, ki, kd][g] = [x; 3],
                (Law::Joint { kp, ki, kd, .. }, j) => {
                    let gain = [kp, ki, kd].into_iter().nth(g).expect("3 gains");
                    match j {
                        None => *gain = [x; 3],
                        Some(j) => gain[j] = x,
                    }
                }
                (Law::Attitude { .. }, Some(_)) => {
                    return absent("is a per-joint gain: the attitude controller's are per camera axis (vary controller.kp, or controller.kp.pitch, .roll, .yaw)")
                }
                (Law::Custom(_), _) => {
                    return absent("varies a gain, but a custom (Python) controller has none")
                }
            }
        }
        12..=15 => {
            let n = &mut ctl.noise;
            *[
                &mut n.encoder,
                &mut n.encoder_rate,
                &mut n.attitude,
                &mut n.gyro,
            ][k - 12] = x;
        }
        16 => {
            if ctl.rate.is_none() {
                return absent(
                    "varies the control rate of a continuous controller: give it a rate",
                );
            }
            ctl.rate = Some(x);
        }
        17 => match &mut ctl.law {
            Law::Attitude {
                target: crate::model::control::Target::Follow { tau },
                ..
            } => *tau = x,
            _ => return absent("needs an attitude controller with target 'follow'"),
        },
        _ if k < NCONTROL - nm * 4 => return set_chain(ctl, k - (NBASE - nm * 4), x, &absent),
        _ => {
            return Err(CoreError::invalid(
                "varied control index",
                index,
                format!("the control layout has {NCONTROL} entries"),
            ))
        }
    }
    Ok(())
}

/// Set the signal chain's number `k` (from the per-axis gains on, [`CONTROL_LAYOUT`]).
fn set_chain(
    ctl: &mut crate::model::control::Controller,
    k: usize,
    x: f64,
    absent: &dyn Fn(&str) -> Result<()>,
) -> Result<()> {
    if k == 9 {
        ctl.slew = x;
        return Ok(());
    }
    let Law::Attitude {
        kp, ki, kd, chain, ..
    } = &mut ctl.law
    else {
        return absent("is an attitude controller's number: give an AttitudeController");
    };
    match k {
        0..=8 => [kp, ki, kd][k / 3][k % 3] = x,
        10..=13 => {
            let lp = if k < 12 {
                &mut chain.gyro
            } else {
                &mut chain.dterm
            };
            let Some(lp) = lp.as_mut() else {
                return absent("varies a low-pass the controller does not have: give it one");
            };
            if k % 2 == 0 {
                lp.cutoff = x
            } else {
                lp.q = x
            }
        }
        _ if k < 14 + 3 * crate::model::control::chain::MAX_NOTCHES => {
            let (n, f) = ((k - 14) / 3, (k - 14) % 3);
            let Some(notch) = chain.notches.get_mut(n) else {
                return absent(
                    "varies a notch the controller does not have: give it that many notches",
                );
            };
            *[&mut notch.centre, &mut notch.width, &mut notch.depth][f] = x;
        }
        _ => {
            let f = &mut chain.follow;
            *[&mut f.deadband, &mut f.expo, &mut f.speed]
                [k - 14 - 3 * crate::model::control::chain::MAX_NOTCHES] = x;
        }
    }
    Ok(())
}

/// A study's motors and controller, and the laws of the numbers that vary among samples.
#[derive(Debug, Clone)]
pub struct ControlStudy {
    pub control: Control,
    /// `index` into [`CONTROL_LAYOUT`]; the stream key follows the name.
    pub vary: Vec<Varied>,
}

impl ControlStudy {
    /// Motors and controller without varied numbers.
    pub fn new(control: Control) -> Self {
        ControlStudy {
            control,
            vary: vec![],
        }
    }

    /// Vary the number `name` (see [`CONTROL_LAYOUT`]) with law `dist`.
    pub fn vary(mut self, name: &str, dist: crate::random::Dist) -> Result<Self> {
        let index = control_index(name).ok_or_else(|| {
            CoreError::invalid(
                "vary",
                name,
                format!(
                    "is not a control number; expected one of {}",
                    CONTROL_LAYOUT.join(", ")
                ),
            )
        })?;
        self.vary.push(Varied {
            index,
            key: key_of(name),
            dist,
        });
        Ok(self)
    }

    /// Every varied number exists in this control (a custom controller is refused: Monte
    /// Carlo runs its samples on many threads, without Python).
    pub fn validate(&self) -> Result<()> {
        if let Some(c) = &self.control.controller {
            if matches!(c.law, Law::Custom(_)) {
                return Err(CoreError::invalid(
                    "controller",
                    "custom (Python)",
                    "Monte Carlo runs in Rust on all cores: use a JointPID or AttitudeController, or run a custom controller with simulate",
                ));
            }
        }
        let mut c = self.control.clone();
        for v in &self.vary {
            set(&mut c, v.index, 0.0)?;
        }
        Ok(())
    }

    /// Sample `i`'s control (drawn with `seed`) put on `s`'s model; the drawn numbers are
    /// appended to `s.drawn`. The sensor noise of sample `i` has its own stream too.
    pub fn apply(&self, seed: u64, i: usize, mut s: SampleInput) -> Result<SampleInput> {
        let ii = i as u64;
        let mut c = self.control.clone();
        for v in &self.vary {
            let x = v.dist.sample(&mut Stream::new(seed, v.key, ii));
            set(&mut c, v.index, x)?;
            s.drawn.push(x);
        }
        if let Some(ctl) = c.controller.as_mut() {
            ctl.noise.seed = noise_seed(seed, ii, ctl.noise.seed);
        }
        s.model = s.model.with_control(c)?;
        Ok(s)
    }
}

/// The seed of sample `i`'s sensor noise: from the study's seed, the sample and the noise's
/// own seed (so two studies with different noise seeds see different noise).
fn noise_seed(seed: u64, i: u64, own: u64) -> u64 {
    key_of(&format!("controller.noise/{seed}/{i}/{own}"))
}

/// Samples `indices` of `study` with `control`'s motors and controller (see
/// [`crate::run::montecarlo::run_study`]), without rows for samples a cancel kept from starting.
pub(crate) fn run_study_started(
    study: &Study,
    control: &ControlStudy,
    seed: u64,
    indices: std::ops::Range<usize>,
    job: &Job,
    ctl: Run<'_>,
) -> Result<Vec<SampleResult>> {
    study.validate()?;
    control.validate()?;
    run_started(
        indices,
        |i| control.apply(seed, i, study.sample(seed, i)?),
        job,
        ctl,
    )
}

/// Samples `indices` of `study` with `control`'s motors and controller.
pub fn run_study(
    study: &Study,
    control: &ControlStudy,
    seed: u64,
    indices: std::ops::Range<usize>,
    job: &Job,
    ctl: Run<'_>,
) -> Result<Vec<SampleResult>> {
    let started = run_study_started(study, control, seed, indices.clone(), job, ctl)?;
    Ok(with_not_run(indices, started))
}
