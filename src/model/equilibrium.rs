//! The static resting pose under gravity: a local minimum of the potential V(q) for a base held
//! still in a given orientation, by a modified Newton method with a line search.
//!
//! Which minimum: the one that descent from `guess` reaches. The gradient is the generalized
//! gravity force (`-f(q, 0)` on a base at rest), the Hessian its central finite difference. Each
//! Newton step uses the absolute values of the Hessian's eigenvalues (so it always goes
//! downhill), is capped at `MAX_STEP` rad and is backtracked until V decreases. At a saddle (the
//! unbalanced gimbal's `q = 0`: the camera's offset may swing down either way) the method leaves
//! along the eigenvector of the most negative curvature, signed so that its largest component
//! is positive: the choice is deterministic. Directions gravity does not act on (rho on a level
//! base, psi when the camera is balanced) keep the guess's value.

use crate::error::{CoreError, Result};
use crate::model::base::{BaseMode, BasePose};
use crate::model::profile::Profile;
use crate::model::Model;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// Largest Newton step, rad per coordinate.
const MAX_STEP: f64 = 0.5;
/// Step along a direction of negative curvature when the gradient vanishes at a saddle.
const SADDLE_STEP: f64 = 0.3;
/// Finite-difference step of the Hessian, rad.
const FD_STEP: f64 = 1e-5;
const MAX_ITER: usize = 200;

/// A converged resting pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    pub q: [f64; 3],
    /// Largest |dV/dq| left, N m.
    pub gradient: f64,
    /// Eigenvalues of the Hessian of V (ascending), N m / rad: all >= 0 at a stable rest (a zero
    /// one is a neutral direction).
    pub curvatures: [f64; 3],
    pub iterations: usize,
}

/// The model of a base held still at `pose` (the handle's pose at one instant).
pub fn static_model(model: &Model, t: f64) -> Result<Model> {
    if model.ncoords() != 3 {
        return Err(CoreError::invalid(
            "equilibrium base",
            model.base.kind(),
            "the equilibrium is defined for the fixed and prescribed bases (3 coordinates)",
        ));
    }
    let pose: BasePose = model.base_pose(t);
    // Rz(yaw) Ry(pitch) Rx(roll) from the pose's rotation (any branch reproduces R exactly).
    let r = pose.r;
    let pitch = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let roll = r[(2, 1)].atan2(r[(2, 2)]);
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    let p = pose.p;
    let h0 = model.params.h0;
    let vals = [p.x, p.y, p.z - h0, roll, pitch, yaw];
    let channels = Box::new(std::array::from_fn(|k| Profile::Constant(vals[k])));
    let mut params = model.params.clone();
    params.damping = Vector3::zeros();
    Model::new(params, BaseMode::Prescribed { channels }, None)
}

fn potential(m: &Model, q: &Vector3<f64>) -> f64 {
    let k = m.kinematics::<3>(0.0, q, &Vector3::zeros());
    let p = &m.params;
    let masses = [p.m1, p.m2, p.m3, p.mc];
    (0..4).map(|i| masses[i] * p.g * k.p[i].z).sum()
}

fn gradient(m: &Model, q: &Vector3<f64>) -> Vector3<f64> {
    let (_, f) = m.mass_and_forcing::<3>(0.0, q, &Vector3::zeros());
    -f
}

fn hessian(m: &Model, q: &Vector3<f64>) -> Matrix3<f64> {
    let mut h = Matrix3::zeros();
    for j in 0..3 {
        let mut e = Vector3::zeros();
        e[j] = FD_STEP;
        let col = (gradient(m, &(q + e)) - gradient(m, &(q - e))) / (2.0 * FD_STEP);
        h.set_column(j, &col);
    }
    (h + h.transpose()) * 0.5
}

/// The resting pose of `model`'s gimbal with the base held still in its pose at time `t`.
pub fn equilibrium(model: &Model, t: f64, guess: [f64; 3]) -> Result<Equilibrium> {
    let m = static_model(model, t)?;
    let p = &m.params;
    // Scales: a moment (N m) and a curvature of the gimbal's weight on its arms.
    let reach = p.l1a.abs() + p.l1b.abs() + p.l2a.abs() + p.l2b.abs() + p.camera_offset.norm();
    let scale = (p.g * (p.m2 + p.m3 + p.mc) * reach).max(f64::MIN_POSITIVE);
    let g_tol = 1e-11 * scale;
    let c_tol = 1e-7 * scale;
    if let Some(v) = guess.iter().find(|v| !v.is_finite()) {
        return Err(CoreError::invalid("equilibrium guess", v, "must be finite"));
    }
    let mut q = Vector3::from(guess);
    let mut v = potential(&m, &q);
    for it in 0..MAX_ITER {
        let g = gradient(&m, &q);
        let eig = SymmetricEigen::new(hessian(&m, &q));
        let mut order = [0usize, 1, 2];
        order.sort_by(|a, b| eig.eigenvalues[*a].total_cmp(&eig.eigenvalues[*b]));
        let lam = order.map(|k| eig.eigenvalues[k]);
        let gmax = g.amax();
        if gmax <= g_tol && lam[0] >= -c_tol {
            return Ok(Equilibrium {
                q: q.into(),
                gradient: gmax,
                curvatures: lam,
                iterations: it,
            });
        }
        let mut step = Vector3::zeros();
        for k in 0..3 {
            let vk: Vector3<f64> = eig.eigenvectors.column(k).into();
            let floor = c_tol.max(1e-6 * scale);
            let gk = vk.dot(&g);
            // A (nearly) neutral direction moves only if gravity really pulls along it; the
            // rounding in the other directions' gradient must not drift it.
            if eig.eigenvalues[k].abs() >= floor || gk.abs() > g_tol {
                step -= vk * (gk / eig.eigenvalues[k].abs().max(floor));
            }
        }
        if lam[0] < -c_tol && gmax <= 1e-6 * scale {
            // At (or next to) a saddle: leave along the most negative curvature.
            let mut dir: Vector3<f64> = eig.eigenvectors.column(order[0]).into();
            if dir[dir.iamax()] < 0.0 {
                dir = -dir;
            }
            if dir.dot(&g) > 0.0 && gmax > g_tol {
                dir = -dir;
            }
            step = dir * SADDLE_STEP;
        }
        let big = step.amax();
        if big > MAX_STEP {
            step *= MAX_STEP / big;
        }
        // Backtrack until V decreases (Armijo, with a little slack for rounding).
        let slope = g.dot(&step).min(0.0);
        let mut alpha = 1.0;
        let mut moved = false;
        for _ in 0..50 {
            let trial = q + step * alpha;
            let vt = potential(&m, &trial);
            if vt <= v + 1e-4 * alpha * slope + 1e-15 * scale {
                q = trial;
                v = vt;
                moved = true;
                break;
            }
            alpha *= 0.5;
        }
        if !moved {
            // No decrease left within rounding: converged if the gradient is small.
            if gmax <= 1e-8 * scale && lam[0] >= -c_tol {
                return Ok(Equilibrium {
                    q: q.into(),
                    gradient: gmax,
                    curvatures: lam,
                    iterations: it,
                });
            }
            break;
        }
    }
    // A nearly neutral valley (a camera balanced to within a millimetre on a tilted base) can
    // stall the line search within rounding; a residual moment this small is a rest all the same.
    let g = gradient(&m, &q);
    let eig = SymmetricEigen::new(hessian(&m, &q));
    let lam_min = eig.eigenvalues.min();
    if g.amax() <= 1e-7 * scale && lam_min >= -c_tol {
        let mut lam: [f64; 3] = eig.eigenvalues.into();
        lam.sort_by(f64::total_cmp);
        return Ok(Equilibrium {
            q: q.into(),
            gradient: g.amax(),
            curvatures: lam,
            iterations: MAX_ITER,
        });
    }
    Err(CoreError::Integration {
        message: format!(
            "the equilibrium search from {guess:?} did not converge (stopped at q = [{}, {}, \
             {}]); try another guess",
            crate::error::g(q[0]),
            crate::error::g(q[1]),
            crate::error::g(q[2])
        ),
        t,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::Params;

    fn fixed(params: Params, theta: f64) -> Model {
        Model::new(params, BaseMode::Fixed { theta }, None).unwrap()
    }

    #[test]
    fn unbalanced_gimbal_hangs_its_camera_offset_down() {
        // Level base: V = -g [((m3 + mc) L2b - mc cz) cos phi + mc cx |sin phi|] at psi = -+pi/2.
        let p = Params::default();
        let (cx, cz) = (p.camera_offset.x, p.camera_offset.z);
        let phi = (p.mc * cx).atan2((p.m3 + p.mc) * p.l2b - p.mc * cz);
        let e = equilibrium(&fixed(p, 0.0), 0.0, [0.0; 3]).unwrap();
        assert!(e.q[0].abs() < 1e-9, "rho is neutral: {e:?}");
        assert!((e.q[1].abs() - phi).abs() < 1e-8, "{e:?} vs phi {phi}");
        let psi = -std::f64::consts::FRAC_PI_2 * e.q[1].signum();
        assert!((e.q[2] - psi).abs() < 1e-8, "{e:?}");
        assert!(e.curvatures[0].abs() < 1e-6 && e.curvatures[1] > 0.0);
        // From near the other minimum, the other one.
        let e2 = equilibrium(&fixed(Params::default(), 0.0), 0.0, [0.0, -0.3, 1.2]).unwrap();
        assert!(
            (e2.q[1] + phi).abs() < 1e-8 && (e2.q[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-6
        );
    }

    #[test]
    fn balanced_gimbal_rests_level_and_a_tilt_moves_rho() {
        let e = equilibrium(&fixed(Params::balanced(), 0.0), 0.0, [0.1, 0.2, 0.3]).unwrap();
        assert!(e.q[1].abs() < 1e-8, "{e:?}");
        assert!((e.q[0] - 0.1).abs() < 1e-9, "{e:?}");
        // Tilted base: the gradient vanishes and the pose is stable.
        let m = fixed(Params::default(), 0.2);
        let e = equilibrium(&m, 0.0, [0.0; 3]).unwrap();
        let g = gradient(&static_model(&m, 0.0).unwrap(), &Vector3::from(e.q));
        assert!(g.amax() < 1e-9 && e.curvatures[0] > 1e-4, "{e:?}");
    }
}
