//! Motors and controllers evaluated inside the integrator: a model's [`Control`] (one optional
//! [`Motor`] per joint and an optional [`Controller`]), and the [`Runtime`] that a run carries:
//! the controller's state (integrators, the follow filter, the delayed command, the noise
//! stream) and the command it holds between samples.
//!
//! A sampled controller runs as firmware does: at each sample instant `t0 + k / rate` it reads
//! its sensors (encoders, the camera's IMU: attitude and gyro, with optional seeded noise),
//! computes a command and holds it (zero-order hold, optionally one sample late) until the next
//! instant; the integrator restarts at every instant, as at a pulse's edges. A continuous
//! controller is evaluated at every evaluation of the right-hand side, on the true state; its
//! integrators and follow filter, if it has them, are states of the ODE that the solver
//! integrates with q and q' (and controls the error of).

pub mod chain;
pub mod law;
pub mod motor;

pub use crate::kernel::outputs::{non_finite_motor_output, CONTROL_OUTPUTS};
pub use chain::{Chain, FollowShape, LowPass, Notch};
pub use law::{CustomLaw, FeedForward, Law, Target};
pub use motor::{
    load_motors, motor_output, Encoder, Motor, MotorOutput, COULOMB_WIDTH, MAX_STIFFNESS,
};

use crate::error::{CoreError, Result};
use crate::kernel::equations::{self as eq, Frames};
use crate::kernel::Vec3;
use crate::model::base::BaseMode;
use crate::model::{rotor_at_links, EomCache, Keep, Model, Rotor, ROTOR_STATES};
use crate::random::{key_of, Stream};
use nalgebra::SVector;
use std::cell::{Cell, RefCell};
use std::ops::Deref;

/// Most sample instants one run may have (a control rate times the span: 1 kHz for 33 min);
/// each keeps 64 bytes in the run's log.
pub const MAX_SAMPLES: f64 = 2e6;

/// Standard deviations of the sensors' noise (Gaussian, independent per sample and axis).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Noise {
    /// Encoder angle, rad.
    pub encoder: f64,
    /// Encoder rate, rad/s.
    pub encoder_rate: f64,
    /// IMU attitude, rad (a small random rotation of the measured R_C).
    pub attitude: f64,
    /// Gyro, rad/s.
    pub gyro: f64,
    /// Seed of the noise's random stream.
    pub seed: u64,
    /// Vibration tones on the gyro: (frequency Hz, amplitude rad/s), each
    /// `amplitude sin(2 pi f t)` added to the gyro's component about each camera axis.
    pub tones: Vec<(f64, f64)>,
}

impl Noise {
    /// Some noise or tone is on.
    pub fn any(&self) -> bool {
        self.gaussian() || !self.tones.is_empty()
    }

    /// Some Gaussian noise is on.
    pub fn gaussian(&self) -> bool {
        self.encoder > 0.0 || self.encoder_rate > 0.0 || self.attitude > 0.0 || self.gyro > 0.0
    }
}

/// A controller: its law, feed-forward, timing and sensors.
#[derive(Debug, Clone)]
pub struct Controller {
    pub law: Law,
    pub feedforward: FeedForward,
    /// Samples per second (zero-order hold); None: continuous (evaluated at every
    /// right-hand-side evaluation, no noise, no delay; its integrators and follow filter are
    /// states of the ODE, [`law::CONTINUOUS_STATES`]).
    pub rate: Option<f64>,
    /// Apply each command one sample late (as firmware that computes during the interval).
    pub delay: bool,
    pub noise: Noise,
    /// Anti-windup by conditional integration: the integrators hold at a sample when the
    /// command of the sample before saturated a motor (beyond its torque limit).
    pub anti_windup: bool,
    /// The command's slew limit, N m/s (inf: none): each sample's command (law plus
    /// feed-forward) moves at most `slew / rate` from the one before (the first from zero).
    pub slew: f64,
}

/// A model's motors (None: that joint has none) and controller.
#[derive(Debug, Clone, Default)]
pub struct Control {
    pub motors: [Option<Motor>; 3],
    pub controller: Option<Controller>,
}

impl Control {
    /// Every field in its domain for this base, or an error naming it and the fix.
    pub fn validate(&self, base: &BaseMode) -> Result<()> {
        for (i, m) in self.motors.iter().enumerate() {
            if let Some(m) = m {
                m.validate(i)?;
            }
        }
        let Some(c) = &self.controller else {
            return Ok(());
        };
        c.law.validate()?;
        if let Law::Attitude { chain, .. } = &c.law {
            chain.validate(c.rate)?;
        }
        if !(c.slew > 0.0) {
            return Err(CoreError::invalid(
                "controller.slew_limit",
                c.slew,
                "must be a rate > 0 N m/s (inf: no limit)",
            ));
        }
        for (k, (f, a)) in c.noise.tones.iter().enumerate() {
            if !(*f > 0.0) || !f.is_finite() || !a.is_finite() {
                return Err(CoreError::invalid(
                    format!("controller.noise.tones[{k}]"),
                    format!("({}, {})", crate::error::g(*f), crate::error::g(*a)),
                    "give (frequency > 0 Hz, finite amplitude rad/s)",
                ));
            }
        }
        if let Some(r) = c.rate {
            if !(r > 0.0) || !r.is_finite() {
                return Err(CoreError::invalid(
                    "controller.rate",
                    r,
                    "must be a finite number of samples per second > 0 (e.g. 1000), or None for \
                     a continuous controller",
                ));
            }
        } else {
            let why = |what: &str| {
                CoreError::invalid(
                    "controller.rate",
                    "None (continuous)",
                    format!(
                        "{what} needs a sampled controller: give a control rate (e.g. 1000 Hz)"
                    ),
                )
            };
            if c.delay {
                return Err(why("a one-sample delay"));
            }
            if c.noise.any() {
                return Err(why("sensor noise (or vibration tones)"));
            }
            if c.anti_windup {
                return Err(why("the anti-windup"));
            }
            if c.slew != f64::INFINITY {
                return Err(why("a slew limit"));
            }
            if matches!(c.law, Law::Custom(_)) {
                return Err(why("a custom (Python) controller"));
            }
        }
        for (f, v) in [
            ("encoder", c.noise.encoder),
            ("encoder_rate", c.noise.encoder_rate),
            ("attitude", c.noise.attitude),
            ("gyro", c.noise.gyro),
        ] {
            if !(v >= 0.0) || !v.is_finite() {
                return Err(CoreError::invalid(
                    format!("controller.noise.{f}"),
                    v,
                    "must be a finite standard deviation >= 0",
                ));
            }
        }
        if c.feedforward != FeedForward::None && base.ncoords() != 3 {
            return Err(CoreError::invalid(
                "controller.feedforward",
                c.feedforward.name(),
                "is available for the fixed and prescribed bases (3 coordinates), not the \
                 force-driven slide; use feedforward = none there",
            ));
        }
        Ok(())
    }

    /// The controller commands something (a law with some non-zero gain, a feed-forward or a
    /// custom law); a null controller leaves the motors to the torque profiles.
    pub fn active(&self) -> Option<&Controller> {
        self.controller
            .as_ref()
            .filter(|c| !c.law.is_null() || c.feedforward != FeedForward::None)
    }

    /// The states an active continuous controller adds to the ODE (its integrators and
    /// follow filter, [`law::CONTINUOUS_STATES`]; none for other controllers).
    pub fn continuous_states(&self) -> usize {
        self.active()
            .filter(|c| c.rate.is_none())
            .map_or(0, |c| c.law.continuous_states())
    }

    /// The sample period of an active sampled controller.
    pub fn period(&self) -> Option<f64> {
        self.active().and_then(|c| c.rate).map(|r| 1.0 / r)
    }

    /// The sample instants strictly after `a` and before `b` (a run from `a` forward).
    pub fn sample_instants(&self, a: f64, b: f64, out: &mut Vec<f64>) {
        let Some(dt) = self.period() else { return };
        if !(b > a) || (b - a) / dt > MAX_SAMPLES {
            return; // refused by Runtime::new
        }
        let mut k = 1u64;
        loop {
            let t = sample_time(a, dt, k);
            if !(t < b) {
                break;
            }
            out.push(t);
            k += 1;
        }
    }
}

/// The `k`-th sample instant of a run from `t0` (the one formula for breakpoints and samples).
#[inline]
pub fn sample_time(t0: f64, dt: f64, k: u64) -> f64 {
    t0 + k as f64 * dt
}

/// A run's controller state, owned by the run and updated at each sample.
#[derive(Debug)]
struct State {
    /// Index of the next sample.
    next: u64,
    law: law::LawState,
    /// The command computed at the last sample, waiting one sample (delay).
    pending: [f64; 3],
    noise: Option<StreamBox>,
    log: Log,
}

/// The noise stream (not Debug itself).
struct StreamBox(Stream);

impl std::fmt::Debug for StreamBox {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Stream")
    }
}

/// What a sampled controller did: at each sample instant the command it then held and its
/// state after the sample; and the state at the start. A run's outputs at any time are read
/// from it (the command in effect at `t` is the last sample's before `t`, or the first one's).
#[derive(Debug, Clone, Default)]
pub struct Log {
    pub start: law::LawState,
    pub t: Vec<f64>,
    pub held: Vec<[f64; 3]>,
    /// What changes from sample to sample: the integrators, the follow filter's heading and
    /// the handle's last heading.
    pub state: Vec<([f64; 3], f64, f64)>,
    /// A continuous law's ODE states at each output time, in output order (empty for laws
    /// without them).
    pub continuous: Vec<[f64; law::CONTINUOUS_STATES]>,
    /// The rotors' states `[theta, theta']` at each output time, in output order (empty
    /// without a compliant joint).
    pub rotor: Vec<Rotor>,
}

impl Log {
    /// The law's state in effect at output `i` (time `t`) of the run (a continuous law's: its
    /// ODE states logged there), and the sample behind it (None: a continuous law, or before
    /// any sample).
    pub fn state_at(
        &self,
        ctl: Option<&Controller>,
        i: usize,
        t: f64,
    ) -> (law::LawState, Option<usize>) {
        let mut st = self.start.clone();
        match ctl {
            Some(c) if c.rate.is_none() => {
                if let Some(z) = self.continuous.get(i) {
                    st.set_continuous(z);
                }
                (st, None)
            }
            Some(_) => {
                let s = self.at(t);
                if let Some(s) = s {
                    (st.integ, st.follow, st.yaw_h) = self.state[s];
                }
                (st, s)
            }
            None => (st, None),
        }
    }

    /// The sample in effect at `t` (None before any).
    fn at(&self, t: f64) -> Option<usize> {
        let k = self.t.partition_point(|&s| s < t);
        if k > 0 {
            Some(k - 1)
        } else if !self.t.is_empty() && self.t[0] == t {
            Some(0)
        } else {
            None
        }
    }
}

/// What a run carries for its controller: the held command and the state behind it. `M` is
/// how it holds the model: `&Model` in `simulate`, an owned copy in a Monte Carlo lane.
#[derive(Debug)]
pub struct Runtime<M: Deref<Target = Model>> {
    model: M,
    t0: f64,
    dt: f64,
    held: Cell<[f64; 3]>,
    st: RefCell<State>,
    /// The rotors' state of the evaluation at hand (a model with compliant joints; set by the
    /// run before each evaluation) and their rates at the last one.
    rotor: Cell<Option<Rotor>>,
    rotor_rates: Cell<Rotor>,
}

impl<M: Deref<Target = Model>> Runtime<M> {
    /// The active controller.
    #[inline(always)]
    pub fn controller(&self) -> Option<&Controller> {
        self.model.control.as_ref().and_then(|c| c.active())
    }

    /// The runtime of a run of `model` from `(t0, q0, qd0)` to `t1`.
    pub fn new(model: M, t0: f64, t1: f64, q0: &[f64], qd0: &[f64]) -> Result<Self> {
        let ctl = model.control.as_ref().and_then(|c| c.active());
        let dt = ctl.and_then(|c| c.rate).map_or(0.0, |r| 1.0 / r);
        if let Some(c) = ctl {
            if c.rate.is_some() && t1 < t0 {
                return Err(CoreError::invalid(
                    "t_span",
                    format!("({}, {})", crate::error::exact(t0), crate::error::exact(t1)),
                    "a sampled controller runs forward in time: give t1 >= t0",
                ));
            }
            if c.rate.is_some() && (t1 - t0) / dt > MAX_SAMPLES {
                return Err(CoreError::invalid(
                    "controller.rate",
                    c.rate.unwrap_or(1.0 / dt),
                    format!(
                        "gives more than {MAX_SAMPLES:e} samples over t_span: lower the rate or \
                         shorten the run"
                    ),
                ));
            }
        }
        let law = match ctl {
            Some(c) => c.law.init(&model, t0, q0, qd0)?,
            None => law::start(&model, t0, q0, qd0),
        };
        let noise = ctl
            .filter(|c| c.noise.any())
            .map(|c| StreamBox(Stream::new(c.noise.seed, key_of("control.noise"), 0)));
        let log = Log {
            start: law.clone(),
            ..Default::default()
        };
        Ok(Runtime {
            model,
            t0,
            dt,
            held: Cell::new([0.0; 3]),
            rotor: Cell::new(None),
            rotor_rates: Cell::new([0.0; ROTOR_STATES]),
            st: RefCell::new(State {
                next: 0,
                law,
                pending: [0.0; 3],
                noise,
                log,
            }),
        })
    }

    /// The controller's command from the state at `t`, if `t` is its next sample instant
    /// (called at every restart of the integrator; other restarts leave the command held),
    /// reading the state's frames from a run's one-state cache (which the restart's first
    /// evaluation then finds filled).
    pub(crate) fn sample_cached<const N: usize>(
        &self,
        c: &mut EomCache<N>,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> Result<()> {
        let Some((law, dt)) = self.due(t) else {
            return Ok(());
        };
        self.model.fill(c, t, q, qd, true);
        self.sample_on(c.frames(), t, q.as_slice(), qd.as_slice(), law, dt)
    }

    /// The rotors' state `[theta, theta']` for the evaluations that follow (a model with
    /// compliant joints).
    #[inline(always)]
    pub fn set_rotor(&self, r: &[f64]) {
        self.rotor.set(Some(std::array::from_fn(|i| r[i])));
    }

    /// Their rates `[theta', theta'']` at the last evaluation.
    #[inline(always)]
    pub fn rotor_rates(&self) -> Rotor {
        self.rotor_rates.get()
    }

    /// Keep the rotors' state at an output time (for [`records`]).
    pub fn log_rotor(&self, r: &[f64]) {
        let r = std::array::from_fn(|i| r[i]);
        self.st.borrow_mut().log.rotor.push(r);
    }

    /// A due sample from the state's frames: the sensors, the law, [`Runtime::finish`].
    fn sample_on(
        &self,
        fr: &Frames<f64>,
        t: f64,
        q: &[f64],
        qd: &[f64],
        mut law: law::LawState,
        dt: f64,
    ) -> Result<()> {
        let c = self.controller().expect("a due sample has a controller");
        let mut meas = self.read(fr, q, qd, &c.noise);
        self.perturb(&mut meas);
        let u = c.command_from(&self.model, &mut law, t, &meas, Some(dt))?;
        self.finish(t, u, law)
    }

    /// When `t` is the next sample instant of a sampled controller: the law's state before
    /// the sample and the sample period (the sample is then taken: finish it with
    /// [`Runtime::finish`]). [`Runtime::sample`] is `due`, the sensors, the law and `finish`;
    /// the Monte Carlo lanes take `W` samples at once between `due` and `finish`.
    pub fn due(&self, t: f64) -> Option<(law::LawState, f64)> {
        self.controller()?.rate?;
        let mut st = self.st.borrow_mut();
        if t != sample_time(self.t0, self.dt, st.next) {
            return None;
        }
        st.next += 1;
        Some((st.law.clone(), self.dt))
    }

    /// The law's state now (a continuous law's is its start's, or the one last set).
    pub fn law_state(&self) -> law::LawState {
        self.st.borrow().law.clone()
    }

    /// The camera's attitude error (rad) at `t` from the target in the state the runtime holds
    /// ([`law::attitude_error`]), the camera's and the handle's orientations `rc` and `rh`.
    pub fn attitude_error(&self, t: f64, rc: &[Vec3<f64>; 3], rh: &[Vec3<f64>; 3]) -> Result<f64> {
        let st = self.st.borrow();
        law::attitude_error(self.controller().map(|c| &c.law), &st.law, t, rc, rh)
    }

    /// A continuous law's ODE states ([`law::LawState::continuous`]) for the evaluations that
    /// follow.
    #[inline(always)]
    pub fn set_continuous(&self, z: &[f64]) {
        self.st.borrow_mut().law.set_continuous(z);
    }

    /// Their rates at the last evaluation.
    #[inline(always)]
    pub fn continuous_rates(&self) -> [f64; law::CONTINUOUS_STATES] {
        self.st.borrow().law.continuous_rates()
    }

    /// Keep a continuous law's ODE states at an output time (for [`records`]).
    pub fn log_continuous(&self, z: &[f64]) {
        let z = std::array::from_fn(|i| z[i]);
        self.st.borrow_mut().log.continuous.push(z);
    }

    /// The sensors' noise of the sample being taken, added to the reading `m` (nothing
    /// without noise).
    pub fn perturb(&self, m: &mut law::Meas) {
        let mut st = self.st.borrow_mut();
        // The sample being taken (Runtime::due counted it).
        let t = sample_time(self.t0, self.dt, st.next.saturating_sub(1));
        if let (Some(c), Some(rng)) = (self.controller(), st.noise.as_mut()) {
            law::perturb(m, &c.noise, &mut rng.0, t);
        }
    }

    /// Finish the sample at `t` that [`Runtime::due`] began: the command `u` (law plus
    /// feed-forward) and the law's state `law` after the sample.
    pub fn finish(&self, t: f64, u: [f64; 3], law: law::LawState) -> Result<()> {
        let c = self.controller().expect("a due sample has a controller");
        if let Some((i, v)) = u.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(CoreError::Integration {
                message: format!(
                    "the controller's command for joint {i} is not finite ({v}) at t = {}: \
                     check its gains, references and (for a custom controller) its return value",
                    crate::error::g(t)
                ),
                t,
            });
        }
        let (mut u, mut law) = (u, law);
        if c.slew != f64::INFINITY {
            let step = c.slew * self.dt;
            for (x, p) in u.iter_mut().zip(law.prev) {
                *x = x.max(p - step).min(p + step);
            }
        }
        law.prev = u;
        if c.anti_windup {
            let p = self.model.profile_torques(t);
            let motors = &self.model.control.as_ref().expect("a controller").motors;
            let sat = (0..3).any(|i| {
                motors[i]
                    .as_ref()
                    .is_some_and(|m| (u[i] + p[i]).abs() > m.limit)
            });
            law.sat = if sat { 1.0 } else { 0.0 };
        }
        let mut st = self.st.borrow_mut();
        st.law = law;
        let State {
            law, pending, log, ..
        } = &mut *st;
        let held = if c.delay {
            std::mem::replace(pending, u)
        } else {
            u
        };
        self.held.set(held);
        log.t.push(t);
        log.held.push(held);
        log.state.push((law.integ, law.follow, law.yaw_h));
        Ok(())
    }

    /// The first step to try after a restart at `seg_start`: a sample interval whole (when
    /// `seg_start` is a sample instant after the first), else None (the solver's own choice).
    pub fn first_step(&self, seg_start: f64, seg_end: f64, max_step: f64) -> Option<f64> {
        let c = self.controller()?;
        c.rate?;
        let st = self.st.borrow();
        let last = st.log.t.last()?;
        (st.next > 1 && *last == seg_start && seg_end > seg_start)
            .then(|| (seg_end - seg_start).min(max_step))
    }

    /// The control command a sampled controller holds now (zero before its first sample and
    /// without a controller; the torque profiles are not in it).
    pub fn command_held(&self) -> [f64; 3] {
        self.held.get()
    }

    /// The motors' command at a state: the held (or continuous) control plus the torque
    /// profiles; None when nothing commands the motors but the profiles.
    #[inline(always)]
    pub fn command(&self, t: f64, q: &[f64], qd: &[f64]) -> Result<Option<[f64; 3]>> {
        self.command_with(t, |noise| {
            self.read(&self.model.frames_of(t, q, qd), q, qd, noise)
        })
    }

    /// What noiseless sensors read at a state from its frames: the IMU the camera, the
    /// encoders the links, or a compliant joint's rotor where its motor says so (the rotors
    /// the run set last). Called only where a law reads them, not at every evaluation.
    #[inline(always)]
    fn read(&self, fr: &Frames<f64>, q: &[f64], qd: &[f64], noise: &Noise) -> law::Meas {
        let (qe, qde) = self.model.encoders(q, qd, self.rotor.get().as_ref());
        let k = q.len();
        law::measure_at(fr, &qe[..k], &qde[..k], noise, None)
    }

    /// [`Runtime::command`], a continuous law reading the sensors from `meas` (called only
    /// then, with the controller's noise): the one place where the held or continuous control
    /// and the torque profiles make the motors' command.
    #[inline(always)]
    fn command_with(
        &self,
        t: f64,
        meas: impl FnOnce(&Noise) -> law::Meas,
    ) -> Result<Option<[f64; 3]>> {
        let Some(c) = self.controller() else {
            return Ok(None);
        };
        let u = match c.rate {
            Some(_) => self.held.get(),
            None => {
                let m = meas(&c.noise);
                let mut st = self.st.borrow_mut();
                c.command_from(&self.model, &mut st.law, t, &m, None)?
            }
        };
        let p = self.model.profile_torques(t);
        Ok(Some([u[0] + p[0], u[1] + p[1], u[2] + p[2]]))
    }

    /// q'' at a state, the motors commanded by the controller, through a run's one-state
    /// cache as deep as `keep` says ([`Keep`]; the same numbers at every depth: only what a
    /// later evaluation reads again is kept, and what the cache holds is not recomputed).
    #[inline(always)]
    pub(crate) fn accel<const N: usize>(
        &self,
        c: &mut EomCache<N>,
        keep: Keep,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>> {
        let model = &*self.model;
        let rotor = self.rotor.get();
        let (qs, qds) = (q.as_slice(), qd.as_slice());
        let (qdd, rates) = if keep == Keep::State {
            // The motors enter M and f when some joint has one or the controller commands them.
            let motored = model.has_motors() || self.controller().is_some();
            model.fill(c, t, q, qd, motored);
            let fr = c.frames();
            let cmd = self.command_with(t, |n| self.read(fr, qs, qds, n))?;
            model.accel_filled(c, t, q, qd, rotor.as_ref(), cmd.as_ref())?
        } else {
            let fr = model.frames_kept(c, keep, t, q, qd);
            let cmd = self.command_with(t, |n| self.read(&fr, qs, qds, n))?;
            model.accel_rotor_at(&fr, t, q, qd, rotor.as_ref(), cmd.as_ref())?
        };
        if rotor.is_some() {
            self.rotor_rates.set(rates);
        }
        Ok(qdd)
    }

    /// [`Runtime::accel`] compiled for the widest instruction set the lanes may use here
    /// ([`crate::kernel::simd::isa`]): single runs evaluate the same IEEE operations
    /// (never fused), so the numbers are the same to the bit, but with AVX2's three-operand
    /// encoding a stabilised 1 kHz run takes about 10 % fewer instructions than with the SSE2
    /// baseline a portable build targets. (Written out, not by `lane_dispatch!`, which takes no
    /// generics.)
    #[inline(always)]
    pub(crate) fn accel_isa<const N: usize>(
        &self,
        c: &mut EomCache<N>,
        keep: Keep,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>> {
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2")]
            #[inline(never)]
            fn avx2<M: Deref<Target = Model>, const N: usize>(
                rt: &Runtime<M>,
                c: &mut EomCache<N>,
                keep: Keep,
                t: f64,
                q: &SVector<f64, N>,
                qd: &SVector<f64, N>,
            ) -> Result<SVector<f64, N>> {
                rt.accel(c, keep, t, q, qd)
            }
            use crate::kernel::simd::{isa, Isa};
            if isa() >= Isa::Avx2 {
                // SAFETY: `isa()` never exceeds what the CPU was found to support.
                return unsafe { avx2(self, c, keep, t, q, qd) };
            }
        }
        self.accel(c, keep, t, q, qd)
    }

    /// The log of the samples (None when the model has no motors and no controller).
    pub fn into_log(self) -> Option<Log> {
        self.model.control.as_ref()?;
        Some(self.st.into_inner().log)
    }
}

/// The first output time (its index) at which an output of `rec` is not finite, and which
/// output ([`CONTROL_OUTPUTS`] index).
pub fn first_non_finite(rec: &Record) -> Option<(usize, usize)> {
    let n = rec.att_error.len();
    let three = |v: &[f64], i: usize| v[3 * i..3 * i + 3].iter().any(|x| !x.is_finite());
    (0..n).find_map(|i| {
        let bad = [
            three(&rec.cmd, i),
            three(&rec.tau, i),
            three(&rec.friction, i),
            three(&rec.current, i),
            three(&rec.power, i),
            !rec.att_error[i].is_finite(),
            three(&rec.integral, i),
            !rec.target_yaw[i].is_finite(),
        ];
        bad.iter().position(|b| *b).map(|k| (i, k))
    })
}

/// The motors' and the controller's outputs at states `(t, q, qd)` with accelerations `qdd`
/// (flat, `k` per time) of a run whose samples (and rotors) `log` holds.
pub fn records(
    model: &Model,
    log: &Log,
    t: &[f64],
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    k: usize,
) -> Result<Record> {
    let mut rec = Record::default();
    let motors = model
        .control
        .as_ref()
        .map(|c| c.motors.clone())
        .unwrap_or_default();
    let ctl = model.control.as_ref().and_then(|c| c.active());
    let (par, _) = model.kernel_par();
    let compliant = model.compliant();
    rec.compliant = compliant;
    for (i, &ti) in t.iter().enumerate() {
        let (qi, qdi) = (&q[i * k..(i + 1) * k], &qd[i * k..(i + 1) * k]);
        // The rotors (a compliant model logs them at every output time; a rigid joint's are
        // its link's).
        let rotor = compliant.then(|| {
            log.rotor
                .get(i)
                .copied()
                .unwrap_or_else(|| rotor_at_links(qi, qdi))
        });
        let (mut st, sample) = log.state_at(ctl, i, ti);
        let u = match ctl {
            None => [0.0; 3],
            Some(c) if c.rate.is_none() => {
                c.command(model, &mut st, ti, qi, qdi, rotor.as_ref())?
            }
            Some(_) => sample.map_or([0.0; 3], |s| log.held[s]),
        };
        let p = model.profile_torques(ti);
        let mp = &par.motor;
        let (mut kinetic, mut potential) = (0.0, 0.0);
        for j in 0..3 {
            let cmd = u[j] + p[j];
            // A compliant joint's motor turns its rotor: its friction and power at the
            // rotor's rate.
            let rate = match &rotor {
                Some(r) if mp.compliant[j] => r[3 + j],
                _ => qdi[j],
            };
            let o = motor_output(mp, motors[j].as_ref(), j, cmd, rate);
            rec.cmd.push(cmd);
            rec.tau.push(o.delivered);
            rec.saturated.push(o.saturated);
            rec.friction.push(o.friction);
            rec.current.push(o.current);
            rec.power.push(o.power);
            if let Some(r) = &rotor {
                let (th, thd) = (r[j], r[3 + j]);
                let tau_s = if mp.compliant[j] {
                    let s = eq::spring(mp, j, qi[j], qdi[j], th, thd);
                    kinetic += 0.5 * mp.armature[j] * thd * thd;
                    potential += 0.5 * mp.stiffness[j] * (th - qi[j]) * (th - qi[j]);
                    s
                } else {
                    // A rigid joint transmits what drives its rotor (and link) less what
                    // accelerates the rotor.
                    o.delivered - o.friction - mp.armature[j] * qdd[i * k + j]
                };
                rec.rotor_angle.push(th);
                rec.rotor_rate.push(thd);
                rec.spring_torque.push(tau_s);
            }
        }
        if rotor.is_some() {
            rec.rotor_kinetic.push(kinetic);
            rec.spring_potential.push(potential);
        }
        let (err, integral, yaw) = match ctl {
            Some(c) => c.law.report(model, &st, ti, qi, qdi)?,
            None => law::report_free(model, &st, ti, qi, qdi),
        };
        rec.att_error.push(err);
        rec.integral.extend_from_slice(&integral);
        rec.target_yaw.push(yaw);
    }
    Ok(rec)
}

/// The motors' and controller's time series of a run, (n, 3) row-major unless noted.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    /// Commanded torque (controller plus torque profiles), N m.
    pub cmd: Vec<f64>,
    /// Delivered torque (the command clipped at the motor's limit), N m.
    pub tau: Vec<f64>,
    pub saturated: Vec<bool>,
    /// Friction torque opposing each joint's rate, N m.
    pub friction: Vec<f64>,
    /// Winding current, A (0 for a motor without kt).
    pub current: Vec<f64>,
    /// Electrical power, W (0 for a motor without kt and resistance).
    pub power: Vec<f64>,
    /// The camera's attitude error from the controller's target, deg, (n,).
    pub att_error: Vec<f64>,
    /// The integrators of the law (per joint, or per world axis for attitude control).
    pub integral: Vec<f64>,
    /// The follow filter's heading, rad, (n,) (the target's heading for other targets).
    pub target_yaw: Vec<f64>,
    /// With some compliant joint (else empty): the rotors' angles (rad) and rates (rad/s),
    /// the torque each joint transmits to its link (N m: a compliant joint's spring torque
    /// `K (theta - q) + c (theta' - q')`; a rigid joint's `tau - friction - J q''`), and per
    /// time (n,) the compliant rotors' kinetic energy `sum J theta'^2 / 2` and the springs'
    /// `sum K (theta - q)^2 / 2` (J).
    pub rotor_angle: Vec<f64>,
    pub rotor_rate: Vec<f64>,
    pub spring_torque: Vec<f64>,
    pub rotor_kinetic: Vec<f64>,
    pub spring_potential: Vec<f64>,
    /// The model has some compliant joint (the five above are filled).
    pub compliant: bool,
}

impl Controller {
    /// A continuous law's command (law plus feed-forward) from the state at `t`, the rotors at
    /// `rotor` (a compliant model) for the encoders that read them.
    fn command(
        &self,
        model: &Model,
        st: &mut law::LawState,
        t: f64,
        q: &[f64],
        qd: &[f64],
        rotor: Option<&Rotor>,
    ) -> Result<[f64; 3]> {
        let (qe, qde) = model.encoders(q, qd, rotor);
        let k = q.len();
        let meas = law::measure_at(
            &model.frames_of(t, q, qd),
            &qe[..k],
            &qde[..k],
            &self.noise,
            None,
        );
        self.command_from(model, st, t, &meas, None)
    }

    /// The control command from the sensors' readings.
    #[inline]
    fn command_from(
        &self,
        model: &Model,
        st: &mut law::LawState,
        t: f64,
        meas: &law::Meas,
        dt: Option<f64>,
    ) -> Result<[f64; 3]> {
        let mut u = self.law.torques(model, st, t, meas, dt)?;
        let ff = law::feedforward(model, self.feedforward, &self.law, t, meas);
        for i in 0..3 {
            u[i] += ff[i];
        }
        Ok(u)
    }
}

#[cfg(test)]
mod output_rule_tests {
    use super::*;

    fn record(n: usize) -> Record {
        Record {
            cmd: vec![0.5; 3 * n],
            tau: vec![0.5; 3 * n],
            saturated: vec![false; 3 * n],
            friction: vec![0.0; 3 * n],
            current: vec![1.0; 3 * n],
            power: vec![2.0; 3 * n],
            att_error: vec![0.1; n],
            integral: vec![0.0; 3 * n],
            target_yaw: vec![0.0; n],
            ..Default::default()
        }
    }

    #[test]
    fn the_first_non_finite_output_is_named_with_its_time() {
        assert_eq!(first_non_finite(&record(4)), None);
        let mut r = record(4);
        r.power[3 * 2 + 1] = f64::INFINITY;
        r.current[3 * 3] = f64::NAN;
        assert_eq!(first_non_finite(&r), Some((2, 4)));
        r.cmd[3 + 2] = f64::NEG_INFINITY;
        assert_eq!(first_non_finite(&r), Some((1, 0)));
        assert_eq!(CONTROL_OUTPUTS[4].0, "power");
        assert!(CONTROL_OUTPUTS[3].1.contains("kt too small"));
    }

    #[test]
    fn the_lanes_motor_check_orders_outputs_as_the_record() {
        let ok = [0.1; 3];
        assert_eq!(non_finite_motor_output(&ok, &ok, &ok, &ok), None);
        let inf = [0.0, f64::INFINITY, 0.0];
        assert_eq!(non_finite_motor_output(&ok, &ok, &inf, &inf), Some(3));
        assert_eq!(non_finite_motor_output(&inf, &ok, &ok, &inf), Some(0));
        assert_eq!(CONTROL_OUTPUTS[0].0, "tau_cmd");
        assert_eq!(CONTROL_OUTPUTS[1].0, "tau");
    }
}
