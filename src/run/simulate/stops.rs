//! Joint stops: the limits and Newton's impact law with restitution.

use crate::error::{exact, CoreError, Result};
use crate::model::Model;
use nalgebra::SVector;

/// Angle limits of one joint (rho, phi or psi: 0, 1, 2): when the joint reaches a limit an
/// impulse along its coordinate reverses its rate, scaled by the coefficient of restitution
/// `restitution` in (0, 1] (the coupled rates change with it, see `impact_jump`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointStop {
    pub joint: usize,
    pub lower: f64,
    pub upper: f64,
    pub restitution: f64,
}

/// A stop as the Python layer gives it: `(joint, lower, upper, restitution)`.
impl From<(usize, f64, f64, f64)> for JointStop {
    fn from((joint, lower, upper, restitution): (usize, f64, f64, f64)) -> Self {
        JointStop {
            joint,
            lower,
            upper,
            restitution,
        }
    }
}

impl JointStop {
    pub(super) fn validate(&self, q0: &[f64]) -> Result<()> {
        let name = |i: usize| ["rho", "phi", "psi"].get(i).copied().unwrap_or("?");
        // Named as the Python API's JointStop(joint, lower, upper, restitution) fields.
        if self.joint > 2 {
            return Err(CoreError::invalid(
                "JointStop.joint",
                self.joint,
                "must be 0 (rho), 1 (phi) or 2 (psi)",
            ));
        }
        let j = name(self.joint);
        if !(self.lower < self.upper) || !self.lower.is_finite() || !self.upper.is_finite() {
            return Err(CoreError::invalid(
                format!("JointStop.lower, JointStop.upper (joint {j})"),
                format!("[{}, {}]", exact(self.lower), exact(self.upper)),
                "give finite limits lower < upper (rad)",
            ));
        }
        if !(self.restitution > 0.0 && self.restitution <= 1.0) {
            return Err(CoreError::invalid(
                format!("JointStop.restitution (joint {j})"),
                self.restitution,
                "must be in (0, 1] (1: elastic, energy conserved; smaller: energy lost at impact)",
            ));
        }
        let q = q0[self.joint];
        if !(q >= self.lower && q <= self.upper) {
            return Err(CoreError::invalid(
                format!("q0[{}] ({j})", self.joint),
                q,
                format!(
                    "starts outside its joint stop [{}, {}]",
                    exact(self.lower),
                    exact(self.upper)
                ),
            ));
        }
        Ok(())
    }
}

/// The rate change of an impact at a joint stop (Newton's impact law for one contact): an
/// impulse `lambda` along the joint's coordinate changes the generalized momentum by `lambda
/// e_j`, so the rates by `lambda M^-1 e_j`, with `lambda` chosen so that the joint's rate
/// becomes `-e` times its value. Every coordinate coupled to the joint through M feels the
/// impulse; with e = 1 the kinetic energy is unchanged. Also the energy the impact dissipates,
/// `(1 - e^2) rate^2 / (2 (M^-1)_jj)` (the fall of `q'^T M q' / 2`: the kinetic energy's, on a
/// still handle; on a moving one the handle's own motion, which the impulse does not change,
/// also exchanges work with the gimbal at the contact, and only the dissipation is the
/// impact's).
pub(super) fn impact_jump<const N: usize>(
    model: &Model,
    t: f64,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    joint: usize,
    restitution: f64,
) -> Result<(SVector<f64, N>, f64)> {
    let (m, _) = model.mass_and_forcing(t, q, qd);
    let mut unit = SVector::<f64, N>::zeros();
    unit[joint] = 1.0;
    let x = model.solve(t, &m, &unit)?;
    let rate = qd[joint];
    let lambda = -(1.0 + restitution) * rate / x[joint];
    let lost = 0.5 * (1.0 - restitution * restitution) * rate * rate / x[joint];
    Ok((x * lambda, lost))
}

/// The state `[q, qd, z]` as one array (`z` a continuous controller's states, or empty).
pub(super) fn arr_of<const D: usize>(q: &[f64], qd: &[f64], z: &[f64]) -> [f64; D] {
    let n = q.len();
    std::array::from_fn(|i| match i {
        i if i < n => q[i],
        i if i < 2 * n => qd[i - n],
        i => z[i - 2 * n],
    })
}
