//! The control laws: per-joint PID on the encoders to reference profiles, camera attitude
//! stabilisation from the camera's IMU (hold a world orientation, follow the handle's heading
//! slowly, point along a direction over time) mapped to joint torques through the transpose of
//! the camera's angular-velocity Jacobian, a custom law (the Python slow path), and the
//! feed-forward terms (gravity compensation, computed torque) from the kernel's M and f.

use super::chain::{biquad, Chain, FollowShape, DTERM, STAGES};
use super::Noise;
use crate::error::{CoreError, Result};
use crate::kernel::equations::{self as eq, Frames, Loads, Par, Pose};
use crate::kernel::simd::W;
use crate::kernel::{rotation_angle, Real, Vec3};
use crate::model::profile::Profile;
use crate::model::Model;
use crate::random::Stream;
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
    /// joints as `tau_i = a_i . torque` (a_i the motor axes in the world). Each gain is three
    /// numbers, about the camera's pitch, roll and yaw axes ([`GAIN_AXES`]); three equal
    /// gains and no filter in `chain` give the world-frame law above, otherwise the law acts
    /// on the camera-axis components (see [`attitude_torques`]).
    Attitude {
        kp: [f64; 3],
        ki: [f64; 3],
        kd: [f64; 3],
        target: Target,
        chain: Box<Chain>,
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

/// The state a law carries from sample to sample: of one run (`f64`), or of a Monte Carlo
/// lane per run ([`crate::kernel::simd::F`]).
#[derive(Debug, Clone, Default)]
pub struct LawState<T = f64> {
    /// Integrators (per joint, or per world axis).
    pub integ: [T; 3],
    /// The follow filter's heading and the handle's last (unwrapped) heading, rad.
    pub follow: T,
    pub yaw_h: T,
    /// The handle's heading and the camera's orientation (columns) at the start.
    pub yaw_h0: T,
    pub r0: [Vec3<T>; 3],
    /// A continuous law's rates of its state at the last evaluation (the solver integrates
    /// them: [`LawState::integ`]' and [`LawState::follow`]'); untouched by a sampled law.
    pub d_integ: [T; 3],
    pub d_follow: T,
    /// The signal chain's filter states: per stage ([`STAGES`]) and camera axis (pitch, roll,
    /// yaw), `[x1, x2, y1, y2]`.
    pub filt: [[[T; 4]; 3]; STAGES],
    /// Anti-windup: 1 while the last sample's command saturated a motor (the integrators
    /// then hold), else 0.
    pub sat: T,
    /// The last sample's command (law plus feed-forward, after the slew limit), N m.
    pub prev: [T; 3],
}

/// The camera axis (column of R_C) each of an attitude law's three gains acts about: pitch
/// about y_C, roll about x_C (the lens), yaw about z_C.
pub const GAIN_AXES: [usize; 3] = [1, 0, 2];

/// How many states a continuous law with integrators or a follow filter adds to the ODE: the
/// three integrators and the follow filter's heading.
pub const CONTINUOUS_STATES: usize = 4;

impl LawState {
    /// The solver's part of a continuous law's state: the integrators, then the follow
    /// filter's heading.
    pub fn continuous(&self) -> [f64; CONTINUOUS_STATES] {
        [self.integ[0], self.integ[1], self.integ[2], self.follow]
    }

    /// Take the solver's part `z` ([`LawState::continuous`]).
    pub fn set_continuous(&mut self, z: &[f64]) {
        self.integ = [z[0], z[1], z[2]];
        self.follow = z[3];
    }

    /// The rates of [`LawState::continuous`] at the last evaluation.
    pub fn continuous_rates(&self) -> [f64; CONTINUOUS_STATES] {
        [
            self.d_integ[0],
            self.d_integ[1],
            self.d_integ[2],
            self.d_follow,
        ]
    }
}

/// What the sensors read (of one run, or a lane per run).
#[derive(Debug, Clone, Default)]
pub struct Meas<T = f64> {
    /// Encoder angles and rates (joints), and the whole measured state [q, qd].
    pub q: [T; 3],
    pub qd: [T; 3],
    /// [q, qd] in its first 2 k entries (k coordinates).
    pub y: [T; 8],
    pub k: usize,
    /// The IMU: the camera's orientation (columns of R_C) and its angular velocity (gyro).
    pub rc: [Vec3<T>; 3],
    pub w: Vec3<T>,
}

/// Lane `j` of a vector `v` as one run's vector.
fn v_lane<T: Real>(v: &Vec3<T>, j: usize) -> V {
    Vec3(v.0.lane(j), v.1.lane(j), v.2.lane(j))
}

/// Lane `j` of `v` takes one run's `x`.
fn v_set<T: Real>(v: &mut Vec3<T>, j: usize, x: &V) {
    v.0.set_lane(j, x.0);
    v.1.set_lane(j, x.1);
    v.2.set_lane(j, x.2);
}

impl<T: Real> LawState<T> {
    /// Lane `j`'s state (one run's).
    #[inline]
    pub fn lane(&self, j: usize) -> LawState {
        self.lane_with(j, true)
    }

    /// Lane `j` takes one run's state `s`.
    #[inline]
    pub fn set_lane(&mut self, j: usize, s: &LawState) {
        self.set_lane_with(j, s, true);
    }

    /// [`LawState::lane`], the signal chain's filter states only with `filt` (a law whose
    /// chain has no filter never reads or writes them: they stay zero).
    #[inline]
    pub fn lane_with(&self, j: usize, filt: bool) -> LawState {
        // Loops rather than nested `map`s: the lanes take a state out at every sample, and the
        // nested closures were left out of line (9 % of a 1 kHz Monte Carlo run).
        let mut s = LawState {
            follow: self.follow.lane(j),
            yaw_h: self.yaw_h.lane(j),
            yaw_h0: self.yaw_h0.lane(j),
            sat: self.sat.lane(j),
            ..Default::default()
        };
        for k in 0..3 {
            s.integ[k] = self.integ[k].lane(j);
            s.prev[k] = self.prev[k].lane(j);
            s.r0[k] = v_lane(&self.r0[k], j);
        }
        if filt {
            for (d, o) in s.filt.iter_mut().zip(&self.filt) {
                for (da, oa) in d.iter_mut().zip(o) {
                    for (x, y) in da.iter_mut().zip(oa) {
                        *x = y.lane(j);
                    }
                }
            }
        }
        s
    }

    /// [`LawState::set_lane`], the filter states only with `filt` ([`LawState::lane_with`]).
    #[inline]
    pub fn set_lane_with(&mut self, j: usize, s: &LawState, filt: bool) {
        for k in 0..3 {
            self.integ[k].set_lane(j, s.integ[k]);
            v_set(&mut self.r0[k], j, &s.r0[k]);
        }
        self.follow.set_lane(j, s.follow);
        self.yaw_h.set_lane(j, s.yaw_h);
        self.yaw_h0.set_lane(j, s.yaw_h0);
        if filt {
            for (d, o) in self.filt.iter_mut().zip(&s.filt) {
                for (da, oa) in d.iter_mut().zip(o) {
                    for (x, y) in da.iter_mut().zip(oa) {
                        x.set_lane(j, *y);
                    }
                }
            }
        }
        self.sat.set_lane(j, s.sat);
        for k in 0..3 {
            self.prev[k].set_lane(j, s.prev[k]);
        }
    }
}

impl<T: Real> Meas<T> {
    /// Lane `j`'s readings (one run's).
    #[inline]
    pub fn lane(&self, j: usize) -> Meas {
        let mut m = Meas {
            k: self.k,
            w: v_lane(&self.w, j),
            ..Default::default()
        };
        for i in 0..3 {
            m.q[i] = self.q[i].lane(j);
            m.qd[i] = self.qd[i].lane(j);
            m.rc[i] = v_lane(&self.rc[i], j);
        }
        for (x, y) in m.y.iter_mut().zip(&self.y) {
            *x = y.lane(j);
        }
        m
    }

    /// Lane `j` takes one run's readings `m`.
    #[inline]
    pub fn set_lane(&mut self, j: usize, m: &Meas) {
        for k in 0..3 {
            self.q[k].set_lane(j, m.q[k]);
            self.qd[k].set_lane(j, m.qd[k]);
            v_set(&mut self.rc[k], j, &m.rc[k]);
        }
        for k in 0..8 {
            self.y[k].set_lane(j, m.y[k]);
        }
        v_set(&mut self.w, j, &m.w);
    }
}

/// An attitude law's gains and signal chain over `T` (one run, or a lane per run).
#[derive(Debug, Clone, Copy, Default)]
pub struct Gains<T> {
    /// About the camera's pitch, roll and yaw axes ([`GAIN_AXES`]).
    pub kp: [T; 3],
    pub ki: [T; 3],
    pub kd: [T; 3],
    /// The chain's biquads ([`STAGES`]: gyro low-pass, notches, D-term low-pass).
    pub coef: [[T; 5]; STAGES],
    /// The lanes whose law acts on camera-axis components (per-axis gains or filters); the
    /// others run the world-frame law.
    pub axes: [bool; W],
    /// Per stage, the lanes that have that filter (the others pass its input through).
    pub on: [[bool; W]; STAGES],
}

impl Gains<f64> {
    /// One run's gains and chain at sample period `dt` (None: continuous, no filters).
    pub fn of(kp: &[f64; 3], ki: &[f64; 3], kd: &[f64; 3], chain: &Chain, dt: Option<f64>) -> Self {
        let same = |g: &[f64; 3]| g[0] == g[1] && g[1] == g[2];
        let filtered = chain.filtered() && dt.is_some();
        let coef = match dt {
            Some(dt) if filtered => chain.coefficients(dt),
            _ => [super::chain::IDENTITY; STAGES],
        };
        let mut axes = [false; W];
        axes[0] = filtered || !(same(kp) && same(ki) && same(kd));
        let mut on = [[false; W]; STAGES];
        if filtered {
            on[0][0] = chain.gyro.is_some();
            for k in 0..chain.notches.len() {
                on[1 + k][0] = true;
            }
            on[DTERM][0] = chain.dterm.is_some();
        }
        Gains {
            kp: *kp,
            ki: *ki,
            kd: *kd,
            coef,
            axes,
            on,
        }
    }
}

/// An attitude law with a hold or follow target, as numbers over `T` (one run, or a lane per
/// run, each with its own gains and target): the one arithmetic of both.
#[derive(Debug, Clone, Copy, Default)]
pub struct Attitude<T> {
    pub gains: Gains<T>,
    /// The follow filter's time constant (lanes in follow mode; 1 elsewhere).
    pub tau: T,
    /// The follow target's shaping per lane.
    pub shape: [FollowShape; W],
    /// The orientation held (columns): a hold target's, else the start's (`LawState::r0`),
    /// which follow mode turns about the vertical.
    pub base: [Vec3<T>; 3],
}

impl Law {
    /// This law as an [`Attitude`] of one run in state `st` sampled every `dt` (None:
    /// continuous), and whether it follows the handle; None for the other laws and targets.
    pub fn attitude(&self, st: &LawState, dt: Option<f64>) -> Option<(Attitude<f64>, bool)> {
        let Law::Attitude {
            kp,
            ki,
            kd,
            target,
            chain,
        } = self
        else {
            return None;
        };
        let (tau, base, follow) = match target {
            Target::Hold(Some(r)) => (
                1.0,
                std::array::from_fn(|k| Vec3(r[(0, k)], r[(1, k)], r[(2, k)])),
                false,
            ),
            Target::Hold(None) => (1.0, st.r0, false),
            Target::Follow { tau } => (*tau, st.r0, true),
            Target::Point { .. } => return None,
        };
        let mut shape = [FollowShape::default(); W];
        shape[0] = chain.follow;
        Some((
            Attitude {
                gains: Gains::of(kp, ki, kd, chain, dt),
                tau,
                shape,
                base,
            },
            follow,
        ))
    }
}

impl<T: Real> Attitude<T> {
    /// Lane `j` takes one run's law `a`.
    pub fn set_lane(&mut self, j: usize, a: &Attitude<f64>) {
        let (g, o) = (&mut self.gains, &a.gains);
        for i in 0..3 {
            g.kp[i].set_lane(j, o.kp[i]);
            g.ki[i].set_lane(j, o.ki[i]);
            g.kd[i].set_lane(j, o.kd[i]);
        }
        for (d, s) in g.coef.iter_mut().zip(&o.coef) {
            for (x, y) in d.iter_mut().zip(s) {
                x.set_lane(j, *y);
            }
        }
        g.axes[j] = o.axes[0];
        for (d, s) in g.on.iter_mut().zip(&o.on) {
            d[j] = s[0];
        }
        self.shape[j] = a.shape[0];
        self.tau.set_lane(j, a.tau);
        for k in 0..3 {
            v_set(&mut self.base[k], j, &a.base[k]);
        }
    }

    /// The command at a measured state, the lanes in `follow` in follow mode; with `dt` (a
    /// sample) the state advances (the follow filter, the integrators).
    #[inline(always)]
    pub fn torques(
        &self,
        follow: &[bool],
        st: &mut LawState<T>,
        m: &Meas<T>,
        dt: Option<T>,
    ) -> [T; 3] {
        let any_follow = follow.iter().take(T::LANES).any(|f| *f);
        if any_follow {
            let raw = handle_heading(&m.rc, &m.q);
            for j in (0..T::LANES).filter(|j| follow[*j]) {
                let (mut yaw_h, mut fo) = (st.yaw_h.lane(j), st.follow.lane(j));
                match dt {
                    Some(dt) => follow_step(
                        &mut yaw_h,
                        &mut fo,
                        raw.lane(j),
                        dt.lane(j),
                        self.tau.lane(j),
                        &self.shape[j],
                    ),
                    // Continuous: the heading the solver carries, the handle's unwrapped
                    // onto it (its rate below is the filter's, (yaw_h - follow) / tau).
                    None => yaw_h = fo + wrap(raw.lane(j) - fo),
                }
                st.yaw_h.set_lane(j, yaw_h);
                st.follow.set_lane(j, fo);
            }
        }
        let mut rt = self.base;
        let mut rate = T::splat(0.0);
        if any_follow {
            let (s, c) = (st.follow - st.yaw_h0).sin_cos();
            for v in rt.iter_mut() {
                let turned = Vec3(c * v.0 - s * v.1, s * v.0 + c * v.1, v.2);
                *v = Vec3(
                    v.0.select(follow, turned.0),
                    v.1.select(follow, turned.1),
                    v.2,
                );
            }
            rate = rate.select(follow, (st.yaw_h - st.follow) / self.tau);
            for j in (0..T::LANES).filter(|j| follow[*j] && self.shape[*j].active()) {
                let s = &self.shape[j];
                let r = s.error(st.yaw_h.lane(j) - st.follow.lane(j)) / self.tau.lane(j);
                rate.set_lane(j, r.clamp(-s.speed, s.speed));
            }
        }
        if dt.is_none() {
            st.d_follow = rate;
        }
        let z = T::splat(0.0);
        let e = rotation_vector(&m.rc, &rt);
        attitude_torques(&self.gains, e, Vec3(z, z, rate), st, m, dt)
    }
}

/// The follow filter's step at a sample: the handle's heading `raw` unwrapped onto `yaw_h`,
/// the filtered heading `follow` moved towards it through a first-order lag of time constant
/// `tau` over `dt` (the error shaped and the step limited by `shape` when it is active).
fn follow_step(
    yaw_h: &mut f64,
    follow: &mut f64,
    raw: f64,
    dt: f64,
    tau: f64,
    shape: &FollowShape,
) {
    *yaw_h += wrap(raw - *yaw_h);
    if !shape.active() {
        *follow += (1.0 - (-dt / tau).exp()) * (*yaw_h - *follow);
        return;
    }
    let step = (1.0 - (-dt / tau).exp()) * shape.error(*yaw_h - *follow);
    let lim = shape.speed * dt;
    *follow += step.clamp(-lim, lim);
}

/// An attitude law's torque (the integrators advanced by a sample `dt`, unless the
/// anti-windup holds them), mapped to the joints as `tau_i = a_i . torque`. The world-frame
/// law `kp e + ki I + kd (w_target - w_C)` where [`Gains::axes`] is off; elsewhere, on the
/// camera axes c_k of the gains ([`GAIN_AXES`]): the gyro's component `c_k . w_C` through the
/// gyro low-pass and the notches (g_k), the rate error `c_k . w_target - g_k` through the
/// D-term low-pass (d_k), and `torque = sum_k c_k (kp_k c_k . e + ki_k c_k . I + kd_k d_k)`.
#[inline(always)]
fn attitude_torques<T: Real>(
    g: &Gains<T>,
    e: Vec3<T>,
    w_t: Vec3<T>,
    st: &mut LawState<T>,
    m: &Meas<T>,
    dt: Option<T>,
) -> [T; 3] {
    match dt {
        Some(dt) => {
            let held: [bool; W] = std::array::from_fn(|j| j < T::LANES && st.sat.lane(j) != 0.0);
            let any_held = held.iter().any(|h| *h);
            for (k, ek) in e.to_array().into_iter().enumerate() {
                let next = st.integ[k] + ek * dt;
                st.integ[k] = if any_held {
                    next.select(&held, st.integ[k])
                } else {
                    next
                };
            }
        }
        None => st.d_integ = e.to_array(),
    }
    let integ = Vec3(st.integ[0], st.integ[1], st.integ[2]);
    let mut torque = e * g.kp[0] + integ * g.ki[0] + (w_t - m.w) * g.kd[0];
    if g.axes.iter().take(T::LANES).any(|a| *a) {
        let advance = dt.is_some();
        let mut filt = st.filt;
        let mut tc = Vec3(T::splat(0.0), T::splat(0.0), T::splat(0.0));
        // The stages some lane has (a lane without one passes its input through).
        let live: [bool; STAGES] =
            std::array::from_fn(|s| g.on[s].iter().take(T::LANES).any(|o| *o));
        for (i, &c) in GAIN_AXES.iter().enumerate() {
            let ax = m.rc[c];
            let mut gy = ax.dot(&m.w);
            for s in (0..DTERM).filter(|s| live[*s]) {
                let y = biquad(&g.coef[s], &mut filt[s][i], gy, advance);
                gy = gy.select(&g.on[s], y);
            }
            let mut d = ax.dot(&w_t) - gy;
            if live[DTERM] {
                let y = biquad(&g.coef[DTERM], &mut filt[DTERM][i], d, advance);
                d = d.select(&g.on[DTERM], y);
            }
            let t = g.kp[i] * ax.dot(&e) + g.ki[i] * ax.dot(&integ) + g.kd[i] * d;
            tc = tc + ax * t;
        }
        for ((s, f), on) in st.filt.iter_mut().zip(&filt).zip(&g.on) {
            for (sa, fa) in s.iter_mut().zip(f) {
                for (x, y) in sa.iter_mut().zip(fa) {
                    *x = x.select(on, *y);
                }
            }
        }
        torque = Vec3(
            torque.0.select(&g.axes, tc.0),
            torque.1.select(&g.axes, tc.1),
            torque.2.select(&g.axes, tc.2),
        );
    }
    let a = joint_axes(&m.rc, &m.q);
    [a[0].dot(&torque), a[1].dot(&torque), a[2].dot(&torque)]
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
            Law::Attitude {
                kp, ki, kd, target, ..
            } => {
                for (n, g) in [("kp", kp), ("ki", ki), ("kd", kd)] {
                    for (i, v) in g.iter().enumerate() {
                        finite(&format!("controller.{n}[{i}]"), *v)?;
                    }
                }
                match target {
                    Target::Hold(Some(r)) => {
                        let err = (r.transpose() * r - nalgebra::Matrix3::identity()).norm();
                        if !(err < 1e-9) || !(r.determinant() > 0.0) {
                            return Err(CoreError::invalid(
                                "controller.orientation",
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
            Law::Attitude { kp, ki, kd, .. } => kp.iter().chain(ki).chain(kd).all(|g| *g == 0.0),
            Law::Custom(_) => false,
        }
    }

    /// The states a continuous run of this law adds to the ODE ([`CONTINUOUS_STATES`] for
    /// integral action or a follow filter, else none; a custom law runs only sampled).
    pub fn continuous_states(&self) -> usize {
        match self {
            Law::Custom(_) => 0,
            _ if self.has_state() => CONTINUOUS_STATES,
            _ => 0,
        }
    }

    /// The law keeps state from evaluation to evaluation: integrators, the follow filter, or a
    /// custom law's own.
    pub fn has_state(&self) -> bool {
        match self {
            Law::Joint { ki, .. } => ki.iter().any(|k| *k != 0.0),
            Law::Attitude { ki, target, .. } => {
                ki.iter().any(|k| *k != 0.0) || matches!(target, Target::Follow { .. })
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
                    match dt {
                        // The anti-windup holds the integrators while a motor saturates.
                        Some(_) if st.sat != 0.0 => {}
                        Some(dt) => st.integ[i] += e * dt,
                        None => st.d_integ[i] = e,
                    }
                    u[i] = kp[i] * e + ki[i] * st.integ[i] + kd[i] * (rd - m.qd[i]);
                }
                Ok(u)
            }
            Law::Attitude {
                kp,
                ki,
                kd,
                target: Target::Point { direction },
                chain,
            } => {
                let (d, dd) = direction_at(direction, t)?;
                // Turn x_C onto d; the roll about the lens is left free (damped by kd alone).
                let (e, w_t) = (m.rc[0].cross(&d), d.cross(&dd));
                let g = Gains::of(kp, ki, kd, chain, dt);
                Ok(attitude_torques(&g, e, w_t, st, m, dt))
            }
            Law::Attitude { .. } => {
                let (a, follow) = self.attitude(st, dt).expect("a hold or follow target");
                Ok(a.torques(&[follow], st, m, dt))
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
        let err = attitude_error(Some(self), st, t, &fr.cols[2], &fr.base.r)?;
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

/// The camera's attitude error (rad) at `t` from the target of `law` in state `st` (None, or
/// a custom law: from the orientation at the start), given the camera's orientation `rc` and
/// the handle's `rh` (columns): the rotation angle to the target orientation (a joint law's:
/// the camera's orientation at its reference angles, `R_H Rz(r_rho) Rx(r_phi) Rz(r_psi)`), or
/// for a pointing target the angle between the lens and the direction. The one definition of
/// the run's `attitude_error` output and of Monte Carlo's `attitude_error_*` statistics.
pub fn attitude_error(
    law: Option<&Law>,
    st: &LawState,
    t: f64,
    rc: &[V; 3],
    rh: &[V; 3],
) -> Result<f64> {
    Ok(match law {
        Some(Law::Joint { reference, .. }) => {
            let r: [f64; 3] = std::array::from_fn(|i| reference[i].eval(t).0);
            let (a, b, c) = (r[0].sin_cos(), r[1].sin_cos(), r[2].sin_cos());
            let turn = |x: &V, y: &V, (s, c): (f64, f64)| (*x * c + *y * s, *y * c - *x * s);
            // The columns of R_H Rz(r_rho), then Rx(r_phi), then Rz(r_psi).
            let (xa, ya) = turn(&rh[0], &rh[1], a);
            let (yb, zb) = turn(&ya, &rh[2], b);
            let (xc, yc) = turn(&xa, &yb, c);
            rotation_angle(rc, &[xc, yc, zb])
        }
        Some(Law::Attitude {
            target: Target::Point { direction },
            ..
        }) => {
            let (d, _) = direction_at(direction, t)?;
            crate::kernel::angle_between(&rc[0].to_array(), &d.to_array())
        }
        Some(Law::Attitude { target, .. }) => {
            let (rt, _) = target_orientation(st, target);
            rotation_angle(rc, &rt)
        }
        Some(Law::Custom(_)) | None => rotation_angle(rc, &st.r0),
    })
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
        ..Default::default()
    }
}

/// `x` wrapped into [-pi, pi).
fn wrap(x: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    (x + PI).rem_euclid(TAU) - PI
}

/// The rotation vector (small-angle: `(1/2) sum c_i x t_i`, magnitude sin of the angle) that
/// turns the frame with columns `c` towards the one with columns `tgt`, world axes.
fn rotation_vector<T: Real>(c: &[Vec3<T>; 3], tgt: &[Vec3<T>; 3]) -> Vec3<T> {
    (c[0].cross(&tgt[0]) + c[1].cross(&tgt[1]) + c[2].cross(&tgt[2])) * T::splat(0.5)
}

/// `v` turned about the world's vertical by the angle whose sine and cosine are `(s, c)` (as
/// [`Attitude::torques`] turns it).
fn rot_z(v: &V, (s, c): (f64, f64)) -> V {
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
            // One sine and cosine for the three columns (this runs at every step of every
            // Monte Carlo lane, for the attitude-error statistics).
            let sc = Real::sin_cos(st.follow - st.yaw_h0);
            let rate = (st.yaw_h - st.follow) / tau;
            (
                std::array::from_fn(|k| rot_z(&st.r0[k], sc)),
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
            {
                use crate::error::g;
                format!("({}, {}, {}) at t = {}", g(d.0), g(d.1), g(d.2), g(t))
            },
            "the pointing direction must have a finite, non-zero length at every time",
        ));
    }
    let u = d * (1.0 / n);
    let ud = (dd - u * u.dot(&dd)) * (1.0 / n);
    Ok((u, ud))
}

/// The motor axes in the world (z_H, x_A, z_B) from the IMU's R_C and the encoders: the
/// columns of the camera's angular-velocity Jacobian.
#[inline(always)]
pub fn joint_axes<T: Real>(rc: &[Vec3<T>; 3], q: &[T; 3]) -> [Vec3<T>; 3] {
    let (sp, cp) = q[1].sin_cos();
    let (ss, cs) = q[2].sin_cos();
    // R_B = R_C Rz(-psi), then z_H = R_B Rx(-phi) e_z.
    let xb = rc[0] * cs - rc[1] * ss;
    let yb = rc[0] * ss + rc[1] * cs;
    let zb = rc[2];
    [yb * sp + zb * cp, xb, zb]
}

/// The handle's heading (of x_H) from the IMU's R_C and the encoders.
#[inline(always)]
fn handle_heading<T: Real>(rc: &[Vec3<T>; 3], q: &[T; 3]) -> T {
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
    measure_at(
        &model.frames_of(t, q, qd),
        q,
        qd,
        noise,
        rng.map(|r| (r, t)),
    )
}

/// [`measure`] from the state's frames (the noise drawn from `rng` at its time).
#[inline]
pub fn measure_at(
    fr: &Frames<f64>,
    q: &[f64],
    qd: &[f64],
    noise: &Noise,
    rng: Option<(&mut Stream, f64)>,
) -> Meas {
    let mut m = read(fr, q, qd);
    if let Some((rng, t)) = rng {
        perturb(&mut m, noise, rng, t);
    }
    m
}

/// What noiseless sensors read at a state from its frames (one run's, or a lane per run's).
#[inline(always)]
pub fn read<T: Real>(fr: &Frames<T>, q: &[T], qd: &[T]) -> Meas<T> {
    let k = q.len();
    let mut y = [T::splat(0.0); 8];
    y[..k].copy_from_slice(q);
    y[k..2 * k].copy_from_slice(qd);
    Meas {
        q: [q[0], q[1], q[2]],
        qd: [qd[0], qd[1], qd[2]],
        y,
        k,
        rc: fr.cols[2],
        w: fr.w[2],
    }
}

/// The sensors' noise added to a reading at time `t`, drawn from the run's stream, and the
/// gyro's vibration tones.
pub fn perturb(m: &mut Meas, noise: &Noise, rng: &mut Stream, t: f64) {
    if noise.gaussian() {
        let n = m.k;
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
    if !noise.tones.is_empty() {
        let s: f64 = noise
            .tones
            .iter()
            .map(|(f, a)| a * (std::f64::consts::TAU * f * t).sin())
            .sum();
        m.w = m.w + (m.rc[0] + m.rc[1] + m.rc[2]) * s;
    }
}

/// The feed-forward torques at a measured state (3 coordinates; validated).
pub fn feedforward(model: &Model, ff: FeedForward, law: &Law, t: f64, m: &Meas) -> [f64; 3] {
    let (par, inertia) = model.kernel_par();
    match ff {
        FeedForward::None => [0.0; 3],
        FeedForward::Gravity => gravity(par, inertia, &model.pose(t), &m.q),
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

/// The gravity compensation at joint angles `q` on the handle's pose (its position and
/// orientation; the handle held still): the torques that hold the angles against gravity.
#[inline(always)]
pub fn gravity<T: Real>(par: &Par<T>, inertia: [bool; 3], pose: &Pose<T>, q: &[T; 3]) -> [T; 3] {
    let still = Pose {
        p: pose.p,
        r: pose.r,
        ..Default::default()
    };
    let z = T::splat(0.0);
    let fr = eq::frames(par, still, false, q, &[z; 3]);
    let loads = Loads {
        torque: [z; 3],
        force: z,
    };
    let (_, f) = eq::mass_forcing::<T, 3>(par, &fr, inertia, &[z; 3], &loads);
    [-f[0], -f[1], -f[2]]
}
