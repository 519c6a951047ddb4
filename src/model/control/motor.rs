//! One motor per joint: its torque limit, rotor inertia (armature), friction and, optionally, the
//! electrical constants that give its current and power. The arithmetic it adds to the equations
//! of motion is [`crate::kernel::equations::apply_motors`] (written once over `Real`).

use crate::error::{exact, CoreError, Result};
use crate::kernel::equations::{friction, saturate, MotorPar};
use crate::kernel::Real;
use crate::model::params::{MAX_DAMPING, MAX_INERTIA, MAX_TORQUE};

/// The largest joint stiffness, N m/rad: the largest torque per radian of twist (as the
/// largest gravity torque, [`MAX_TORQUE`]).
pub const MAX_STIFFNESS: f64 = MAX_TORQUE;

/// The default width of the Coulomb friction's smoothing, rad/s: the friction reaches 71% of
/// its full value at 0.01 rad/s (0.57 deg/s), well below the rates a stabiliser works at.
pub const COULOMB_WIDTH: f64 = 0.01;

/// What a joint's encoder reads: the link's angle (after the joint's spring) or the rotor's.
/// For a rigid joint they are the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Encoder {
    #[default]
    Link,
    Rotor,
}

impl Encoder {
    /// The names `Motor(encoder=...)` takes, in the enum's order.
    pub const NAMES: [&'static str; 2] = ["link", "rotor"];

    /// The encoder named `s`, or an error naming `owner` and the choices.
    pub fn parse(s: &str, owner: &str) -> Result<Self> {
        match s {
            "link" => Ok(Encoder::Link),
            "rotor" => Ok(Encoder::Rotor),
            _ => Err(CoreError::invalid(
                owner,
                format!("{s:?}"),
                "must be \"link\" (the encoder reads the joint's link, after its spring) or \
                 \"rotor\" (it reads the motor's rotor)",
            )),
        }
    }

    pub fn name(self) -> &'static str {
        Encoder::NAMES[self as usize]
    }
}

/// A motor on one joint. All torques in N m, rates in rad/s.
#[derive(Debug, Clone, PartialEq)]
pub struct Motor {
    /// Largest torque delivered (inf: no limit); a command beyond it is clipped.
    pub limit: f64,
    /// The rotor's inertia about the joint axis, kg m^2 (added to M's diagonal for a rigid
    /// joint; a compliant joint's rotor is a body of its own with this inertia).
    pub armature: f64,
    /// Viscous friction, N m s/rad.
    pub viscous: f64,
    /// Coulomb friction, N m, smoothed as `coulomb qd / sqrt(qd^2 + width^2)`.
    pub coulomb: f64,
    pub width: f64,
    /// Torque constant, N m/A (None: no current reported).
    pub kt: Option<f64>,
    /// Winding resistance, ohm (with `kt`: the electrical power).
    pub resistance: Option<f64>,
    /// The joint's torsional stiffness between rotor and link, N m/rad (None: rigid).
    pub stiffness: Option<f64>,
    /// The spring's damping, N m s/rad (only with `stiffness`).
    pub stiffness_damping: f64,
    /// What the joint's encoder reads.
    pub encoder: Encoder,
}

impl Default for Motor {
    fn default() -> Self {
        Motor {
            limit: f64::INFINITY,
            armature: 0.0,
            viscous: 0.0,
            coulomb: 0.0,
            width: COULOMB_WIDTH,
            kt: None,
            resistance: None,
            stiffness: None,
            stiffness_damping: 0.0,
            encoder: Encoder::Link,
        }
    }
}

impl Motor {
    /// Each field in its domain, or an error naming `motors[joint].field`.
    pub fn validate(&self, joint: usize) -> Result<()> {
        self.check(&format!("motors[{joint}]"))
    }

    /// Each field in its domain, or an error naming `{owner}.field` (`Motor.armature`: the
    /// Python constructor's check, the same rule). The upper bounds are the model's: a rotor
    /// inertia up to the largest inertia a body may have, a viscous friction up to the largest
    /// joint damping, a Coulomb friction up to the largest gravity torque and with a slope at
    /// rest (coulomb / coulomb_width, a damping) up to the largest damping; beyond them the
    /// equations overflow double precision, or the friction is so stiff that no step is
    /// small enough.
    pub fn check(&self, owner: &str) -> Result<()> {
        let name = |f: &str| format!("{owner}.{f}");
        if !(self.limit > 0.0) {
            return Err(CoreError::invalid(
                name("torque_limit"),
                self.limit,
                "must be > 0 N m (inf for no limit)",
            ));
        }
        for (f, v, max, unit) in [
            ("armature", self.armature, MAX_INERTIA, "kg m^2"),
            ("viscous", self.viscous, MAX_DAMPING, "N m s/rad"),
            ("coulomb", self.coulomb, MAX_TORQUE, "N m"),
        ] {
            if !(v >= 0.0) || !(v <= max) {
                return Err(CoreError::invalid(
                    name(f),
                    v,
                    format!(
                        "must be finite, >= 0 and <= {} {unit} (the model overflows beyond)",
                        exact(max)
                    ),
                ));
            }
        }
        if !(self.width > 0.0) || !self.width.is_finite() {
            return Err(CoreError::invalid(
                name("coulomb_width"),
                self.width,
                "must be finite and > 0 rad/s (the Coulomb friction's smoothing, e.g. 0.01)",
            ));
        }
        if !(self.coulomb / self.width <= MAX_DAMPING) {
            return Err(CoreError::invalid(
                format!("{}, {}", name("coulomb"), name("coulomb_width")),
                format!("{}, {}", exact(self.coulomb), exact(self.width)),
                format!(
                    "the Coulomb friction's slope at rest, coulomb / coulomb_width, must be <= \
                     {} N m s/rad (the largest damping): lower coulomb or widen coulomb_width",
                    exact(MAX_DAMPING)
                ),
            ));
        }
        if let Some(k) = self.kt {
            if !(k > 0.0) || !k.is_finite() {
                return Err(CoreError::invalid(
                    name("kt"),
                    k,
                    "must be finite and > 0 N m/A",
                ));
            }
        }
        if let Some(r) = self.resistance {
            if !(r >= 0.0) || !r.is_finite() {
                return Err(CoreError::invalid(
                    name("resistance"),
                    r,
                    "must be finite and >= 0 ohm",
                ));
            }
            if self.kt.is_none() {
                return Err(CoreError::invalid(
                    name("resistance"),
                    r,
                    "needs the torque constant kt too (the current is torque / kt)",
                ));
            }
        }
        if let Some(k) = self.stiffness {
            if !(k > 0.0) || !(k <= MAX_STIFFNESS) {
                return Err(CoreError::invalid(
                    name("stiffness"),
                    k,
                    format!(
                        "must be finite, > 0 and <= {} N m/rad (None: a rigid joint)",
                        exact(MAX_STIFFNESS)
                    ),
                ));
            }
            if !(self.armature > 0.0) {
                return Err(CoreError::invalid(
                    name("armature"),
                    self.armature,
                    "must be > 0 kg m^2 for a compliant joint (stiffness given): the rotor \
                     between the motor and the spring is a body of its own, and a massless one \
                     has no dynamics; give the rotor's inertia, or stiffness=None for a rigid \
                     joint",
                ));
            }
        }
        let c = self.stiffness_damping;
        if !(c >= 0.0) || !(c <= MAX_DAMPING) {
            return Err(CoreError::invalid(
                name("stiffness_damping"),
                c,
                format!(
                    "must be finite, >= 0 and <= {} N m s/rad (the model overflows beyond)",
                    exact(MAX_DAMPING)
                ),
            ));
        }
        if c > 0.0 && self.stiffness.is_none() {
            return Err(CoreError::invalid(
                name("stiffness_damping"),
                c,
                "damps the joint's spring: give the stiffness too (a rigid joint has none)",
            ));
        }
        Ok(())
    }

    /// The joint is compliant (a spring between rotor and link).
    #[inline]
    pub fn compliant(&self) -> bool {
        self.stiffness.is_some()
    }
}

/// Load the three joints' motors (None: no motor) into lane `j` of the kernel's motor terms.
pub fn load_motors<T: Real>(mp: &mut MotorPar<T>, j: usize, motors: &[Option<Motor>; 3]) {
    let none = Motor::default();
    for (i, m) in motors.iter().enumerate() {
        let m = m.as_ref().unwrap_or(&none);
        mp.armature[i].set_lane(j, m.armature);
        mp.viscous[i].set_lane(j, m.viscous);
        mp.coulomb[i].set_lane(j, m.coulomb);
        mp.width[i].set_lane(j, m.width);
        mp.limit[i].set_lane(j, m.limit);
        mp.kt[i].set_lane(j, m.kt.unwrap_or(1.0));
        let r = m.kt.and(m.resistance);
        mp.resistance[i].set_lane(j, r.unwrap_or(0.0));
        mp.electrical[i].set_lane(j, if r.is_some() { 1.0 } else { 0.0 });
        mp.stiffness[i].set_lane(j, m.stiffness.unwrap_or(0.0));
        mp.spring_damping[i].set_lane(j, m.stiffness_damping);
        mp.compliant[i] = m.compliant();
        mp.rotor_encoder[i] = m.encoder == Encoder::Rotor;
    }
}

/// What one motor does at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotorOutput {
    /// The torque the motor delivers (the command clipped at the limit).
    pub delivered: f64,
    /// The command exceeds the limit.
    pub saturated: bool,
    /// Friction torque opposing the joint's rate.
    pub friction: f64,
    /// Winding current, A (NaN-free: 0 when the motor has no kt, flagged by `has_current`).
    pub current: f64,
    /// Electrical power drawn, W: `R i^2 + delivered qd` (copper loss plus mechanical power).
    pub power: f64,
}

/// Motor `i` commanded `cmd` at joint rate `qd`.
pub fn motor_output(
    mp: &MotorPar<f64>,
    motor: Option<&Motor>,
    i: usize,
    cmd: f64,
    qd: f64,
) -> MotorOutput {
    let delivered = saturate(cmd, mp.limit[i]);
    let current = motor.and_then(|m| m.kt).map_or(0.0, |kt| delivered / kt);
    let power = match motor.and_then(|m| m.resistance) {
        Some(r) => r * current * current + delivered * qd,
        None => 0.0,
    };
    MotorOutput {
        delivered,
        saturated: cmd.abs() > mp.limit[i],
        friction: friction(mp, i, qd),
        current,
        power,
    }
}
