//! The control laws: per-joint PID on the encoders to reference profiles, camera attitude
//! stabilisation from the camera's IMU (hold a world orientation, follow the handle's heading
//! slowly, point along a direction over time) mapped to joint torques through the transpose of
//! the camera's angular-velocity Jacobian, a custom law (the Python slow path), and the
//! feed-forward terms (gravity compensation, computed torque) from the kernel's M and f.

use super::Noise;
use crate::error::{CoreError, Result};
use crate::kernel::equations::{self as eq, Frames, Loads, Pose};
use crate::kernel::Vec3;
use crate::model::Model;
use crate::montecarlo::random::Stream;
use crate::profile::Profile;
use std::sync::Arc;

type V = Vec3<f64>;

/// A controller defined outside the core (the Python slow path), called at each sample with
/// the time and the measured state `y = [q, qd]`; returns the three joint torques.
pub trait CustomLaw: Send + Sync + std::fmt::Debug {
    fn torques(&self, t: f64, y: &[f64]) -> Result<[f64; 3]>;
}

/// What an attitude controller holds the camera to.
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// A fixed world orientation R_C (None: the camera's orientation at the start).
    Hold(Option<nalgebra::Matrix3<f64>>),
    /// Keep the camera's orientation at the start, turned about the world's vertical to follow
    /// the handle's heading through a first-order lag of time constant `tau` s (hand-held
    /// gimbals' follow mode).
    Follow { tau: f64 },
    /// Point the lens x_C along a world direction over time (three profiles: its x, y, z; any
    /// length but zero); the roll about the lens is free (pointing needs two axes).
    Point { direction: Box<[Profile; 3]> },
}

/// A control law and its gains.
#[derive(Debug, Clone)]
pub enum Law {
    /// Per joint: `kp e + ki integral(e) + kd e'`, e = reference - encoder (N m/rad, N m/(rad
    /// s), N m s/rad).
    Joint {
        kp: [f64; 3],
        ki: [f64; 3],
        kd: [f64; 3],
        reference: Box<[Profile; 3]>,
    },
    /// World-frame attitude feedback: the torque `kp e + ki integral(e) + kd (w_target - w_C)`
    /// (e the rotation vector from the camera to the target, w_C the gyro), mapped to the
    /// joints as `tau_i = a_i . torque` (a_i the motor axes in the world).
    Attitude {
        kp: f64,
        ki: f64,
        kd: f64,
        target: Target,
    },
    Custom(Arc<dyn CustomLaw>),
}

/// Feed-forward added to the law's command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FeedForward {
    None,
    /// The joint torques that hold the measured angles still against gravity.
    Gravity,
    /// Inverse dynamics from the model: `M(q) q''_ref - f(q, q', t)` at the measured state
    /// (q''_ref the reference's acceleration for joint PID, zero for attitude control), which
    /// cancels gravity, the Coriolis terms, friction and the handle's (known) motion.
    ComputedTorque,
}

impl FeedForward {
    pub fn name(&self) -> &'static str {
        match self {
            FeedForward::None => "none",
            FeedForward::Gravity => "gravity",
            FeedForward::ComputedTorque => "computed_torque",
        }
    }
}

/// The state a law carries from sample to sample.
#[derive(Debug, Clone, Default)]
pub struct LawState {
    /// Integrators (per joint, or per world axis).
    pub integ: [f64; 3],
    /// The follow filter's heading and the handle's last (unwrapped) heading, rad.
    pub follow: f64,
    pub yaw_h: f64,
    /// The handle's heading and the camera's orientation (columns) at the start.
    pub yaw_h0: f64,
    pub r0: [V; 3],
}

/// What the sensors read.
#[derive(Debug, Clone)]
pub struct Meas {
    /// Encoder angles and rates (joints), and the whole measured state [q, qd].
    pub q: [f64; 3],
    pub qd: [f64; 3],
    /// [q, qd] in its first 2 k entries (k coordinates).
    pub y: [f64; 8],
    pub k: usize,
    /// The IMU: the camera's orientation (columns of R_C) and its angular velocity (gyro).
    pub rc: [V; 3],
    pub w: V,
}

fn finite(name: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(CoreError::invalid(name, v, "must be finite"))
    }
}

impl Law {
    pub fn validate(&self) -> Result<()> {
        match self {
            Law::Joint { kp, ki, kd, .. } => {
                for (n, g) in [("kp", kp), ("ki", ki), ("kd", kd)] {
                    for (i, v) in g.iter().enumerate() {
                        finite(&format!("controller.{n}[{i}]"), *v)?;
                    }
                }
            }
            Law::Attitude { kp, ki, kd, target } => {
                for (n, v) in [("kp", kp), ("ki", ki), ("kd", kd)] {
                    finite(&format!("controller.{n}"), *v)?;
                }
                match target {
                    Target::Hold(Some(r)) => {
                        let err = (r.transpose() * r - nalgebra::Matrix3::identity()).norm();
                        if !(err < 1e-9) || !(r.determinant() > 0.0) {
                            return Err(CoreError::invalid(
                                "controller.target (hold)",
                                format!("{r:?}"),
                                "must be a rotation matrix (orthonormal, determinant +1)",
                            ));
                        }
                    }
                    Target::Follow { tau } if !(*tau > 0.0) || !tau.is_finite() => {
                        return Err(CoreError::invalid(
                            "controller.follow_tau",
                            tau,
                            "must be a finite time constant > 0 s (e.g. 0.5)",
                        ));
                    }
                    _ => {}
                }
            }
            Law::Custom(_) => {}
        }
        Ok(())
    }

    /// All gains zero: the law commands nothing.
    pub fn is_null(&self) -> bool {
        match self {
            Law::Joint { kp, ki, kd, .. } => kp.iter().chain(ki).chain(kd).all(|g| *g == 0.0),
            Law::Attitude { kp, ki, kd, .. } => *kp == 0.0 && *ki == 0.0 && *kd == 0.0,
            Law::Custom(_) => false,
        }
    }

    /// The law keeps state between samples (so it cannot run continuously).
    pub fn has_state(&self) -> bool {
        match self {
            Law::Joint { ki, .. } => ki.iter().any(|k| *k != 0.0),
            Law::Attitude { ki, target, .. } => {
                *ki != 0.0 || matches!(target, Target::Follow { .. })
            }
            Law::Custom(_) => true,
        }
    }

    /// The state at the start of a run from `(t0, q0, qd0)`.
    pub fn init(&self, model: &Model, t0: f64, q0: &[f64], qd0: &[f64]) -> Result<LawState> {
        let st = start(model, t0, q0, qd0);
        if let Law::Attitude {
            target: Target::Point { direction },
            ..
        } = self
        {
            direction_at(direction, t0)?;
        }
        Ok(st)
    }

    /// The command of the law at a measured state; with `dt` (a sample) its state advances.
    pub fn torques(
        &self,
        model: &Model,
        st: &mut LawState,
        t: f64,
        m: &Meas,
        dt: Option<f64>,
    ) -> Result<[f64; 3]> {
        match self {
            Law::Joint {
                kp,
                ki,
                kd,
                reference,
            } => {
                let mut u = [0.0; 3];
                for i in 0..3 {
                    let (r, rd, _) = reference[i].eval(t);
                    let e = r - m.q[i];
                    if let Some(dt) = dt {
                        st.integ[i] += e * dt;
                    }
                    u[i] = kp[i] * e + ki[i] * st.integ[i] + kd[i] * (rd - m.qd[i]);
                }
                Ok(u)
            }
            Law::Attitude { kp, ki, kd, target } => {
                if let (Target::Follow { tau }, Some(dt)) = (target, dt) {
                    let raw = handle_heading(&m.rc, &m.q);
                    st.yaw_h += wrap(raw - st.yaw_h);
                    st.follow += (1.0 - (-dt / tau).exp()) * (st.yaw_h - st.follow);
                }
                let (e, w_t) = attitude_error(st, target, t, &m.rc)?;
                if let Some(dt) = dt {
                    for (k, ek) in e.to_array().into_iter().enumerate() {
                        st.integ[k] += ek * dt;
                    }
                }
                let integ = Vec3(st.integ[0], st.integ[1], st.integ[2]);
                let torque = e * *kp + integ * *ki + (w_t - m.w) * *kd;
                let a = joint_axes(&m.rc, &m.q);
                Ok([a[0].dot(&torque), a[1].dot(&torque), a[2].dot(&torque)])
            }
            Law::Custom(c) => {
                let _ = model;
                c.torques(t, &m.y[..2 * m.k])
            }
        }
    }

    /// At an output time: the camera's attitude error from the target (deg), the integrators
    /// and the target's heading (rad).
    pub fn report(
        &self,
        model: &Model,
        st: &LawState,
        t: f64,
        q: &[f64],
        qd: &[f64],
    ) -> Result<(f64, [f64; 3], f64)> {
        let fr = model.frames_of(t, q, qd);
        let rc = fr.cols[2];
        let err = match self {
            Law::Joint { reference, .. } => {
                let r: [f64; 3] = std::array::from_fn(|i| reference[i].eval(t).0);
                let mut qr = q.to_vec();
                qr[..3].copy_from_slice(&r);
                let fr_ref = model.frames_of(t, &qr, qd);
                rotation_angle(&rc, &fr_ref.cols[2])
            }
            Law::Attitude {
                target: Target::Point { direction },
                ..
            } => {
                let (d, _) = direction_at(direction, t)?;
                crate::kernel::angle_between(&rc[0].to_array(), &d.to_array())
            }
            Law::Attitude { target, .. } => {
                let (rt, _) = target_orientation(st, target);
                rotation_angle(&rc, &rt)
            }
            Law::Custom(_) => rotation_angle(&rc, &st.r0),
        };
        let yaw = match self {
            Law::Attitude {
                target: Target::Point { direction },
                ..
            } => {
                let (d, _) = direction_at(direction, t)?;
                d.1.atan2(d.0)
            }
            _ => st.follow,
        };
        Ok((err.to_degrees(), st.integ, yaw))
    }
}

/// The report of a run without an active controller: the attitude change since the start.
pub fn report_free(
    model: &Model,
    st: &LawState,
    t: f64,
    q: &[f64],
    qd: &[f64],
) -> (f64, [f64; 3], f64) {
    let fr = model.frames_of(t, q, qd);
    let err = rotation_angle(&fr.cols[2], &st.r0);
    (err.to_degrees(), st.integ, st.follow)
}

/// The law's state at the start: the camera's orientation and the handle's heading.
pub fn start(model: &Model, t0: f64, q0: &[f64], qd0: &[f64]) -> LawState {
    let fr = model.frames_of(t0, q0, qd0);
    let xh = fr.base.r[0];
    let yaw = xh.1.atan2(xh.0);
    LawState {
        integ: [0.0; 3],
        follow: yaw,
        yaw_h: yaw,
        yaw_h0: yaw,
        r0: fr.cols[2],
    }
}

/// `x` wrapped into [-pi, pi).
fn wrap(x: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    (x + PI).rem_euclid(TAU) - PI
}

/// The rotation vector (small-angle: `(1/2) sum c_i x t_i`, magnitude sin of the angle) that
/// turns the frame with columns `c` towards the one with columns `tgt`, world axes.
fn rotation_vector(c: &[V; 3], tgt: &[V; 3]) -> V {
    (c[0].cross(&tgt[0]) + c[1].cross(&tgt[1]) + c[2].cross(&tgt[2])) * 0.5
}

/// The angle between two orientations, rad.
fn rotation_angle(c: &[V; 3], tgt: &[V; 3]) -> f64 {
    let s = rotation_vector(c, tgt).norm_squared().sqrt();
    let cos = (c[0].dot(&tgt[0]) + c[1].dot(&tgt[1]) + c[2].dot(&tgt[2]) - 1.0) * 0.5;
    s.atan2(cos)
}

/// `v` turned by `a` about the world's vertical.
fn rot_z(v: &V, a: f64) -> V {
    let (s, c) = a.sin_cos();
    Vec3(c * v.0 - s * v.1, s * v.0 + c * v.1, v.2)
}

/// A hold or follow target's orientation (columns) and angular velocity.
fn target_orientation(st: &LawState, target: &Target) -> ([V; 3], V) {
    match target {
        Target::Hold(Some(r)) => (
            std::array::from_fn(|k| Vec3(r[(0, k)], r[(1, k)], r[(2, k)])),
            Vec3::zero(),
        ),
        Target::Follow { tau } => {
            let a = st.follow - st.yaw_h0;
            let rate = (st.yaw_h - st.follow) / tau;
            (
                std::array::from_fn(|k| rot_z(&st.r0[k], a)),
                Vec3(0.0, 0.0, rate),
            )
        }
        _ => (st.r0, Vec3::zero()),
    }
}

/// The unit direction of three profiles at t and its rate.
fn direction_at(dir: &[Profile; 3], t: f64) -> Result<(V, V)> {
    let e: [(f64, f64, f64); 3] = std::array::from_fn(|i| dir[i].eval(t));
    let d = Vec3(e[0].0, e[1].0, e[2].0);
    let dd = Vec3(e[0].1, e[1].1, e[2].1);
    let n = d.norm_squared().sqrt();
    if !(n > 1e-12) || !n.is_finite() {
        return Err(CoreError::invalid(
            "controller.direction",
            format!("({}, {}, {}) at t = {t}", d.0, d.1, d.2),
            "the pointing direction must have a finite, non-zero length at every time",
        ));
    }
    let u = d * (1.0 / n);
    let ud = (dd - u * u.dot(&dd)) * (1.0 / n);
    Ok((u, ud))
}

/// The attitude error (rotation vector, world axes) and the target's angular velocity.
fn attitude_error(st: &LawState, target: &Target, t: f64, rc: &[V; 3]) -> Result<(V, V)> {
    Ok(match target {
        Target::Point { direction } => {
            let (d, dd) = direction_at(direction, t)?;
            // Turn x_C onto d; the roll about the lens is left free (damped by kd alone).
            (rc[0].cross(&d), d.cross(&dd))
        }
        _ => {
            let (rt, w) = target_orientation(st, target);
            (rotation_vector(rc, &rt), w)
        }
    })
}

/// The motor axes in the world (z_H, x_A, z_B) from the IMU's R_C and the encoders: the
/// columns of the camera's angular-velocity Jacobian.
pub fn joint_axes(rc: &[V; 3], q: &[f64; 3]) -> [V; 3] {
    let (sp, cp) = q[1].sin_cos();
    let (ss, cs) = q[2].sin_cos();
    // R_B = R_C Rz(-psi), then z_H = R_B Rx(-phi) e_z.
    let xb = rc[0] * cs - rc[1] * ss;
    let yb = rc[0] * ss + rc[1] * cs;
    let zb = rc[2];
    [yb * sp + zb * cp, xb, zb]
}

/// The handle's heading (of x_H) from the IMU's R_C and the encoders.
fn handle_heading(rc: &[V; 3], q: &[f64; 3]) -> f64 {
    let (sr, cr) = q[0].sin_cos();
    let (sp, cp) = q[1].sin_cos();
    let (ss, cs) = q[2].sin_cos();
    let xa = rc[0] * cs - rc[1] * ss;
    let yb = rc[0] * ss + rc[1] * cs;
    let ya = yb * cp - rc[2] * sp;
    let xh = xa * cr - ya * sr;
    xh.1.atan2(xh.0)
}

/// A small rotation by the vector `k` (Rodrigues) applied to `v`.
fn rotate(v: &V, k: &V) -> V {
    let th = k.norm_squared().sqrt();
    if th == 0.0 {
        return *v;
    }
    let u = *k * (1.0 / th);
    let (s, c) = th.sin_cos();
    *v * c + u.cross(v) * s + u * (u.dot(v) * (1.0 - c))
}

/// The sensors' readings of the true state (with noise when `rng` is given).
pub fn measure(
    model: &Model,
    t: f64,
    q: &[f64],
    qd: &[f64],
    noise: &Noise,
    rng: Option<&mut Stream>,
) -> Meas {
    measure_at(&model.frames_of(t, q, qd), q, qd, noise, rng)
}

/// [`measure`] from the state's frames.
#[inline]
pub fn measure_at(
    fr: &Frames<f64>,
    q: &[f64],
    qd: &[f64],
    noise: &Noise,
    rng: Option<&mut Stream>,
) -> Meas {
    let k = q.len();
    let mut y = [0.0; 8];
    y[..k].copy_from_slice(q);
    y[k..2 * k].copy_from_slice(qd);
    let mut m = Meas {
        q: [q[0], q[1], q[2]],
        qd: [qd[0], qd[1], qd[2]],
        y,
        k,
        rc: fr.cols[2],
        w: fr.w[2],
    };
    if let Some(rng) = rng {
        let n = q.len();
        for i in 0..3 {
            m.q[i] += noise.encoder * rng.normal();
            m.qd[i] += noise.encoder_rate * rng.normal();
            m.y[i] = m.q[i];
            m.y[n + i] = m.qd[i];
        }
        let k = Vec3(rng.normal(), rng.normal(), rng.normal()) * noise.attitude;
        m.rc = m.rc.map(|c| rotate(&c, &k));
        m.w = m.w + Vec3(rng.normal(), rng.normal(), rng.normal()) * noise.gyro;
    }
    m
}

/// The feed-forward torques at a measured state (3 coordinates; validated).
pub fn feedforward(model: &Model, ff: FeedForward, law: &Law, t: f64, m: &Meas) -> [f64; 3] {
    let (par, inertia) = model.kernel_par();
    match ff {
        FeedForward::None => [0.0; 3],
        FeedForward::Gravity => {
            let p = model.pose(t);
            let still = Pose {
                p: p.p,
                r: p.r,
                ..Default::default()
            };
            let fr = eq::frames(par, still, false, &m.q, &[0.0; 3]);
            let loads = Loads {
                torque: [0.0; 3],
                force: 0.0,
            };
            let (_, f) = eq::mass_forcing::<f64, 3>(par, &fr, inertia, &[0.0; 3], &loads);
            [-f[0], -f[1], -f[2]]
        }
        FeedForward::ComputedTorque => {
            let qdd: [f64; 3] = match law {
                Law::Joint { reference, .. } => std::array::from_fn(|i| reference[i].eval(t).2),
                _ => [0.0; 3],
            };
            let fr = eq::frames(par, model.pose(t), model.base_moves(), &m.q, &m.qd);
            let (mm, f) = model.eom_at::<3>(&fr, t, &m.qd, Some(&[0.0; 3]));
            std::array::from_fn(|i| {
                mm[i][0] * qdd[0] + mm[i][1] * qdd[1] + mm[i][2] * qdd[2] - f[i]
            })
        }
    }
}
