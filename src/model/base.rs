//! Base (handle) modes of docs/MODEL.md and the base pose, velocity and acceleration at time t.

use crate::error::{CoreError, Result};
use crate::kernel::equations::Pose;
use crate::kernel::Vec3;
use crate::model::profile::Profile;
use nalgebra::{Matrix3, Vector3};

/// How the handle moves.
#[derive(Debug, Clone, PartialEq)]
pub enum BaseMode {
    /// At rest at `[0, 0, h0]`, tilted by the constant `theta` about j. q = (rho, phi, psi).
    Fixed { theta: f64 },
    /// Slides along inertial i under `force(t)` with the tilt `theta(t)` about j on top.
    /// q = (rho, phi, psi, x).
    ForceDriven { force: Profile, theta: Profile },
    /// Prescribed 6-DOF motion: channels (px, py, pz, roll, pitch, yaw),
    /// `p_H = [px, py, h0 + pz]`, `R_H = Rz(yaw) Ry(pitch) Rx(roll)`. q = (rho, phi, psi).
    Prescribed { channels: Box<[Profile; 6]> },
}

impl Default for BaseMode {
    fn default() -> Self {
        BaseMode::Fixed { theta: 0.0 }
    }
}

pub const CHANNEL_NAMES: [&str; 6] = ["px", "py", "pz", "roll", "pitch", "yaw"];

impl BaseMode {
    /// Number of generalized coordinates in this mode.
    pub fn ncoords(&self) -> usize {
        match self {
            BaseMode::ForceDriven { .. } => 4,
            _ => 3,
        }
    }

    pub fn kind(&self) -> &'static str {
        match self {
            BaseMode::Fixed { .. } => "fixed",
            BaseMode::ForceDriven { .. } => "force",
            BaseMode::Prescribed { .. } => "prescribed",
        }
    }

    /// Check that the mode can be integrated (motion channels must be twice differentiable).
    pub fn validate(&self) -> Result<()> {
        match self {
            BaseMode::Fixed { theta } if !theta.is_finite() => Err(CoreError::invalid(
                "FixedBase.theta",
                theta,
                "must be finite",
            )),
            BaseMode::ForceDriven { theta, .. } if theta.is_discontinuous() => {
                Err(CoreError::invalid(
                    "ForceDrivenBase.theta",
                    "a step or pulse",
                    "a prescribed tilt must be twice differentiable; use smooth_step",
                ))
            }
            BaseMode::Prescribed { channels } => {
                for (p, name) in channels.iter().zip(CHANNEL_NAMES) {
                    if p.is_discontinuous() {
                        return Err(CoreError::invalid(
                            format!("PrescribedBase.{name}"),
                            "a step or pulse",
                            "base motion must be twice differentiable; use smooth_step",
                        ));
                    }
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }

    /// True when the base does not move in time (so M and f do not depend on t through it).
    pub fn is_stationary(&self) -> bool {
        match self {
            BaseMode::Fixed { .. } => true,
            BaseMode::ForceDriven { theta, .. } => theta.is_constant(),
            BaseMode::Prescribed { channels } => channels.iter().all(Profile::is_constant),
        }
    }
}

/// The handle's prescribed kinematics at one time, in the inertial frame. In the force-driven
/// mode the slide x is not included (it is a coordinate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BasePose {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
    pub r: Matrix3<f64>,
    /// Angular velocity and acceleration, inertial components.
    pub w: Vector3<f64>,
    pub alpha: Vector3<f64>,
}

impl BasePose {
    /// The tilt `R_y(theta)` at rest at `[0, 0, h0]` (value, rate, acceleration of theta).
    pub fn tilt(h0: f64, theta: (f64, f64, f64)) -> Self {
        let z = (0.0, 0.0, 0.0);
        BasePose::six_dof(h0, &[z, z, z, z, theta, z])
    }

    /// docs/MODEL.md's 6-DOF convention from the channel values (value, rate, acceleration); the
    /// kernel's [`crate::kernel::equations::six_dof`].
    pub fn six_dof(h0: f64, ch: &[(f64, f64, f64); 6]) -> Self {
        BasePose::of(&crate::kernel::equations::six_dof(h0, ch))
    }

    /// A kernel pose as the public nalgebra type.
    pub(crate) fn of(p: &Pose<f64>) -> Self {
        BasePose {
            p: p.p.to_na(),
            v: p.v.to_na(),
            a: p.a.to_na(),
            r: Vec3::columns_na(&p.r),
            w: p.w.to_na(),
            alpha: p.alpha.to_na(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn skew_inv(m: &Matrix3<f64>) -> Vector3<f64> {
        Vector3::new(
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
        ) * 0.5
    }

    #[test]
    fn six_dof_rates_match_finite_differences() {
        let chans = [
            Profile::sine(0.01, 2.0, 0.1, 0.0),
            Profile::sine(0.02, 1.5, 0.3, 0.0),
            Profile::sine(0.03, 1.0, 0.2, 0.0),
            Profile::sine(0.4, 0.7, 0.5, 0.1),
            Profile::sine(0.5, 0.9, 0.9, -0.2),
            Profile::sine(0.6, 1.1, 1.3, 0.3),
        ];
        let pose = |t: f64| {
            let ch: [(f64, f64, f64); 6] = std::array::from_fn(|i| chans[i].eval(t));
            BasePose::six_dof(0.0, &ch)
        };
        let t = 0.37;
        let h = 1e-6;
        let (a, b) = (pose(t - h), pose(t + h));
        let rdot = (b.r - a.r) / (2.0 * h);
        let p = pose(t);
        let w_fd = skew_inv(&(rdot * p.r.transpose()));
        assert!((w_fd - p.w).norm() < 1e-7, "{w_fd} vs {}", p.w);
        let alpha_fd = (b.w - a.w) / (2.0 * h);
        assert!(
            (alpha_fd - p.alpha).norm() < 1e-6,
            "{alpha_fd} vs {}",
            p.alpha
        );
        assert!(((b.p - a.p) / (2.0 * h) - p.v).norm() < 1e-8);
    }
}
