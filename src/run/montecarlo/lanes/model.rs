//! `W` gimbals at once, one per SIMD lane: the kernel's equations
//! ([`crate::kernel::equations`]) evaluated over [`crate::kernel::simd::F`], each lane with its own
//! parameters, hand motion, torques, time and state. Single runs ([`crate::model::Model`])
//! evaluate the same equations over `f64`, so a lane's numbers are those of the scalar model.
//!
//! Every model is covered: the fixed, the prescribed (6-DOF) and the force-driven base (four
//! coordinates, with the slide x), any joint torques, any inertia tensors.

use crate::error::{CoreError, Result};
use crate::kernel::equations::{self as eq, Frames, Loads, Par, Pose};
use crate::kernel::simd::{F, W};
use crate::kernel::{Real, Vec3};
use crate::model::base::BaseMode;
use crate::model::control::law::{self, feedforward, read, Attitude, LawState, Meas};
use crate::model::control::{FeedForward, Runtime};
use crate::model::motion::Motion;
use crate::model::profile::Profile;
use crate::model::{base_channels, Model};
use std::cell::Cell;

pub(crate) type Obs = eq::Obs<F>;

/// Each lane's sample model and controller runtime (None: the lane has no controller or does
/// not start now).
pub(crate) type Runs<'a> = [Option<(&'a Model, &'a Runtime<Box<Model>>)>; W];

/// M and f at a state before the motors' command ([`eq::mass_forcing_pre`]): without the
/// motors when a lane in use has motors (the torque profiles' values `p` then go through
/// them), else with the profiles in f.
type Eom<const N: usize> = eq::Eom<F, N>;

/// What an evaluation computes before the motors' command: the handle's pose, the frames, M
/// and f.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Pre<const N: usize> {
    pose: Pose<F>,
    fr: Frames<F>,
    eom: Eom<N>,
}

/// The lanes' last FSAL evaluation before the motors ([`Pre`]) and the state `(t, y)` it was
/// made at, as the lanes' step attempts leave it: a lane restarting where its last accepted
/// step ended (the same bits of t and y) takes it instead of computing it again, as `simulate`
/// takes its one-state cache (`model::EomCache`). An entry is the lane's only while `valid`
/// (cleared when lanes take new samples, whose models and batch flags change).
#[derive(Clone, Debug)]
pub(crate) struct Kept<const N: usize, const D: usize> {
    valid: [bool; W],
    t: F,
    y: [F; D],
    pre: Option<Pre<N>>,
}

impl<const N: usize, const D: usize> Kept<N, D> {
    pub(crate) fn new() -> Self {
        Kept {
            valid: [false; W],
            t: F::zero(),
            y: [F::zero(); D],
            pre: None,
        }
    }

    /// Forget every lane's entry (the lanes' models or batch flags change).
    pub(crate) fn clear(&mut self) {
        self.valid = [false; W];
    }

    /// The kept evaluation, when every lane in `mask` holds it at its `(t, y)`, bit for bit.
    pub(crate) fn at(&self, mask: &[bool; W], t: &F, y: &[F; D]) -> Option<&Pre<N>> {
        let holds = |j: usize| {
            self.valid[j]
                && self.t.0[j].to_bits() == t.0[j].to_bits()
                && (0..D).all(|k| self.y[k].0[j].to_bits() == y[k].0[j].to_bits())
        };
        let pre = self.pre.as_ref()?;
        (0..W).all(|j| !mask[j] || holds(j)).then_some(pre)
    }

    /// Keep the evaluation before the motors made at `(t, y)` in every lane.
    #[inline(always)]
    fn keep(&mut self, t: F, y: &[F; D], pose: &Pose<F>, fr: &Frames<F>, eom: &Eom<N>) {
        self.valid = [true; W];
        self.t = t;
        self.y = *y;
        // Copied field by field into the entry (the frames are large).
        match &mut self.pre {
            Some(p) => {
                p.pose = *pose;
                p.fr = *fr;
                p.eom = *eom;
            }
            None => {
                self.pre = Some(Pre {
                    pose: *pose,
                    fr: *fr,
                    eom: *eom,
                })
            }
        }
    }
}

/// `x` as the type it is (`N` and `D` are known only after monomorphisation, as in
/// [`same_len`]).
#[inline(always)]
fn same_type<A: 'static, B: 'static>(x: &mut A) -> &mut B {
    (x as &mut dyn std::any::Any)
        .downcast_mut()
        .expect("the kept evaluation of the lanes' coordinate count")
}

/// [`same_type`] for a shared reference.
#[inline(always)]
fn same_type_ref<A: 'static, B: 'static>(x: &A) -> &B {
    (x as &dyn std::any::Any)
        .downcast_ref()
        .expect("the kept evaluation of the lanes' coordinate count")
}

/// `W` models side by side.
#[derive(Clone, Debug, Default)]
pub(crate) struct LaneModel {
    par: Par<F>,
    channels: [Motion<F>; 6],
    torques: [Motion<F>; 3],
    /// The force on the slide (force-driven bases).
    force: Motion<F>,
    moving: [bool; W],
    has_inertia: [[bool; 3]; W],
    has_torque: [bool; W],
    /// Pose of each lane's base when it does not move (all channels constant).
    still: Pose<F>,
    /// Over the lanes in use: does any base move, does any body `b` have inertia, does any
    /// lane have torques.
    any_moving: bool,
    any_inertia: [bool; 3],
    any_torque: bool,
    /// Lanes with motors (their terms from `par.motor`), lanes with a sampled controller, and
    /// the command each controller holds (crate::model::control; set at each of its samples).
    has_motors: [bool; W],
    controlled: [bool; W],
    held: [F; 3],
    any_motors: bool,
    /// Continuous controllers (evaluated at every evaluation, on the true state): their lanes,
    /// the attitude laws with a hold target evaluated over the lanes (`cont_vector`, their
    /// numbers `cont_law` and state `cont_st`), the lanes with gravity compensation, and each
    /// lane's model for the laws and feed-forwards evaluated lane by lane.
    continuous: [bool; W],
    any_continuous: bool,
    cont_vector: [bool; W],
    cont_gravity: [bool; W],
    cont_law: Attitude<F>,
    cont_st: LawState<F>,
    cont_model: [Option<Box<Model>>; W],
    /// Sampled attitude laws evaluated over the lanes ([`LaneModel::sample`]): how each lane's
    /// law runs (`samp`), its numbers (`samp_law`: constant over a run, so set at the lane's
    /// first sample), and the law states, written for the lanes due at each sample (other
    /// lanes hold what an earlier sample left: their numbers are never read).
    samp: [Sampled; W],
    samp_law: Attitude<F>,
    samp_st: LawState<F>,
    /// The moving base's last pose and the times it is of (None: none since the lanes were
    /// last loaded): a step's last stage and its FSAL stage are at the same times (RK45's
    /// `t + 1 h` and `t + h`), and its hand is evaluated once for both (the same bits).
    pose_at: Cell<Option<F>>,
    pose_memo: Cell<Pose<F>>,
}

/// How a lane's sampled law runs ([`LaneModel::sample`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
enum Sampled {
    /// Not known yet: the lane has had no sample since it was loaded.
    #[default]
    Unset,
    /// Lane by lane (not an attitude law with a hold or follow target).
    Alone,
    /// Across the lanes, in follow mode or not; `filtered`: its chain has a filter (only then
    /// are the filter states taken in and out).
    Vector { follow: bool, filtered: bool },
}

/// Lane `j` of `dst` takes lane `j` of `src`.
fn copy_lane(dst: &mut Vec3<F>, src: &Vec3<F>, j: usize) {
    dst.0 .0[j] = src.0 .0[j];
    dst.1 .0[j] = src.1 .0[j];
    dst.2 .0[j] = src.2 .0[j];
}

impl LaneModel {
    /// Put `model` in lane `j` (which must be `supports`ed).
    pub(crate) fn load(&mut self, j: usize, model: &Model) {
        self.pose_at.set(None);
        self.par.load(j, &model.params);
        self.has_inertia[j] = model.params.has_inertia();
        let chans = base_channels(&model.base);
        for (c, prof) in chans.iter().enumerate() {
            self.channels[c].load(j, prof);
        }
        for (k, prof) in model.torques.iter().enumerate() {
            self.torques[k].load(j, prof);
        }
        let force = match &model.base {
            BaseMode::ForceDriven { force, .. } => force.clone(),
            _ => Profile::Constant(0.0),
        };
        self.force.load(j, &force);
        self.has_torque[j] = model.torques.iter().any(|p| *p != Profile::Constant(0.0));
        let motors = model
            .control
            .as_ref()
            .map(|c| c.motors.clone())
            .unwrap_or_default();
        crate::model::control::load_motors(&mut self.par.motor, j, &motors);
        let active = model.control.as_ref().and_then(|c| c.active());
        self.controlled[j] = active.is_some();
        self.continuous[j] = active.is_some_and(|c| c.rate.is_none());
        self.cont_model[j] = self.continuous[j].then(|| Box::new(model.clone()));
        self.cont_vector[j] = false;
        self.cont_gravity[j] = false;
        self.samp[j] = Sampled::Unset;
        self.has_motors[j] = model.has_motors() || self.controlled[j];
        self.set_command(j, [0.0; 3]);
        self.moving[j] = !model.base.is_stationary();
        // The pose of a still base, by the same arithmetic as a moving one (it is constant).
        let pose = eq::six_dof(
            self.par.h0,
            &std::array::from_fn(|c| self.channels[c].eval(F::zero())),
        );
        let s = &mut self.still;
        for (d, p) in [
            (&mut s.p, &pose.p),
            (&mut s.v, &pose.v),
            (&mut s.a, &pose.a),
            (&mut s.w, &pose.w),
            (&mut s.alpha, &pose.alpha),
        ] {
            copy_lane(d, p, j);
        }
        for k in 0..3 {
            copy_lane(&mut s.r[k], &pose.r[k], j);
        }
    }

    /// Recompute the batch flags over the lanes in use.
    pub(crate) fn refresh(&mut self, active: &[bool; W]) {
        self.pose_at.set(None);
        let any = |f: &dyn Fn(usize) -> bool| (0..W).any(|j| active[j] && f(j));
        self.any_moving = any(&|j| self.moving[j]);
        self.any_inertia = std::array::from_fn(|b| any(&|j| self.has_inertia[j][b]));
        self.any_torque = any(&|j| self.has_torque[j]);
        self.any_motors = any(&|j| self.has_motors[j]);
        self.any_continuous = any(&|j| self.continuous[j]);
        let motions = self.channels.iter_mut().chain(self.torques.iter_mut());
        for m in motions.chain(std::iter::once(&mut self.force)) {
            m.refresh(active);
        }
    }

    /// Lane `j`'s controller now holds `cmd` (crate::model::control::Runtime::command_held).
    pub(crate) fn set_command(&mut self, j: usize, cmd: [f64; 3]) {
        for (h, c) in self.held.iter_mut().zip(cmd) {
            h.set_lane(j, c);
        }
    }

    /// True when the base moves in any lane in use.
    pub(crate) fn moving(&self) -> bool {
        self.any_moving
    }

    /// True when lane `j`'s base stands still (its energy is then a conserved quantity).
    pub(crate) fn still(&self, j: usize) -> bool {
        !self.moving[j]
    }

    /// The base at the lanes' times.
    #[inline(always)]
    fn pose(&self, t: F) -> Pose<F> {
        if self.any_moving {
            let same = |a: F| (0..W).all(|j| a.0[j].to_bits() == t.0[j].to_bits());
            if self.pose_at.get().is_some_and(same) {
                return self.pose_memo.get();
            }
            let p = self.pose_moving(t);
            self.pose_at.set(Some(t));
            self.pose_memo.set(p);
            p
        } else {
            self.still
        }
    }

    /// The moving base's pose at the lanes' times.
    #[inline(always)]
    fn pose_moving(&self, t: F) -> Pose<F> {
        // Written out, not `array::from_fn`: its closure is a function of its own that LLVM
        // may leave out of line, and out of line it loses the caller's vector instruction set
        // (the hand's sines then ran on the portable baseline, a third of the time).
        let ch = &self.channels;
        eq::six_dof(
            self.par.h0,
            &[
                ch[0].eval(t),
                ch[1].eval(t),
                ch[2].eval(t),
                ch[3].eval(t),
                ch[4].eval(t),
                ch[5].eval(t),
            ],
        )
    }

    /// `y' = (q', q'')` at (t, y) in every lane (N coordinates, y of length D = 2 N), and the
    /// lanes whose evaluation fails: a singular mass matrix, or a continuous controller's law
    /// that fails there (`simulate` raises either). With `OBS`, also what the statistics read
    /// there.
    ///
    /// The evaluation itself is compiled once per instruction set and coordinate count
    /// ([`rhs3`], [`rhs4`]) and called, not inlined, from the integrator's call sites.
    #[inline(always)]
    pub(crate) fn rhs<const OBS: bool, const N: usize, const D: usize>(
        &self,
        t: F,
        y: &[F; D],
        obs: &mut Obs,
        dy: &mut [F; D],
    ) -> [bool; W] {
        let obs = if OBS { Some(obs) } else { None };
        // Written in place through a reference of the known length (no copy of the result).
        if N == 3 {
            rhs3(self, t, same_len(y), obs, same_len_mut(dy), None)
        } else {
            rhs4(self, t, same_len(y), obs, same_len_mut(dy), None)
        }
    }

    /// [`LaneModel::rhs`] with `OBS` at a step's FSAL stage, keeping the evaluation before
    /// the motors in `kept` for a restart there ([`LaneModel::start_rhs`]).
    #[inline(always)]
    pub(crate) fn rhs_fsal<const N: usize, const D: usize>(
        &self,
        t: F,
        y: &[F; D],
        obs: &mut Obs,
        kept: &mut Kept<N, D>,
        dy: &mut [F; D],
    ) -> [bool; W] {
        if N == 3 {
            let out = same_len_mut(dy);
            rhs3(self, t, same_len(y), Some(obs), out, Some(same_type(kept)))
        } else {
            let out = same_len_mut(dy);
            rhs4(self, t, same_len(y), Some(obs), out, Some(same_type(kept)))
        }
    }

    /// The handle's pose at t (without the slide x) and the frames at (t, y), as `Model`'s
    /// `pose` and `frames_of` compute them.
    #[inline(always)]
    fn frames_at<const N: usize, const D: usize>(&self, t: F, y: &[F; D]) -> (Pose<F>, Frames<F>) {
        let pose = self.pose(t);
        let mut base = pose;
        if N == 4 {
            // The slide x moves the handle along i.
            base.p.0 += y[3];
            base.v.0 += y[N + 3];
        }
        let fr = eq::frames(
            &self.par,
            base,
            self.any_moving,
            &[y[0], y[1], y[2]],
            &[y[N], y[N + 1], y[N + 2]],
        );
        (pose, fr)
    }

    /// The lanes' sampled controllers at (t, y): each lane `j` with `runs[j]` (its model and
    /// controller runtime) takes its sample if `t` is its next sample instant, as
    /// `Runtime::sample` does in `simulate`, and holds its command from then on. The sensors
    /// read the lanes' own frames; attitude laws with a hold or follow target and gravity
    /// compensation are evaluated over the lanes at once (the same code as one run's, over
    /// [`F`]), other laws and feed-forwards lane by lane. A lane whose sample fails gets its
    /// error.
    ///
    /// `read`: what the sensors read at (t, y) and the handle's pose there, when the caller
    /// has them (else they are computed).
    fn sample<const N: usize, const D: usize>(
        &mut self,
        t: F,
        y: &[F; D],
        runs: Runs<'_>,
        read: Option<(Meas<F>, &Pose<F>)>,
    ) -> [Option<CoreError>; W] {
        let mut errors: [Option<CoreError>; W] = Default::default();
        let mut due: [Option<(LawState, f64)>; W] = Default::default();
        for j in 0..W {
            if let Some((_, rt)) = runs[j] {
                due[j] = rt.due(t.0[j]);
                if self.continuous[j] {
                    self.load_continuous(j, rt);
                }
            }
        }
        if due.iter().all(|d| d.is_none()) {
            return errors;
        }
        // The pose by reference: it is large (the caller's kept one, or computed here).
        let computed;
        let (mut meas, pose) = match read {
            Some(r) => r,
            None => {
                let (m, p) = if N == 3 {
                    sense3(self, t, same_len(y))
                } else {
                    sense4(self, t, same_len(y))
                };
                computed = p;
                (m, &computed)
            }
        };
        // The vector path's lanes at this sample: an attitude law with a hold or follow
        // target (`vector`), in follow mode (`follow`), with gravity compensation (`gravity`).
        let mut dt = F::splat(1.0);
        let (mut vector, mut follow, mut gravity) = ([false; W], [false; W], [false; W]);
        for j in 0..W {
            let (Some((_, rt)), Some((sj, dtj))) = (runs[j], &due[j]) else {
                continue;
            };
            let c = rt.controller().expect("a due sample has a controller");
            if c.noise.any() {
                let mut m = meas.lane(j);
                rt.perturb(&mut m);
                meas.set_lane(j, &m);
            }
            if self.samp[j] == Sampled::Unset {
                // The law's numbers depend on its run's start (the held orientation) and
                // sample period alone.
                self.samp[j] = match c.law.attitude(sj, Some(*dtj)) {
                    Some((a, follow)) => {
                        self.samp_law.set_lane(j, &a);
                        let filtered = a.gains.on.iter().any(|s| s[0]);
                        Sampled::Vector { follow, filtered }
                    }
                    None => Sampled::Alone,
                };
            }
            if let Sampled::Vector {
                follow: f,
                filtered,
            } = self.samp[j]
            {
                self.samp_st.set_lane_with(j, sj, filtered);
                (vector[j], follow[j]) = (true, f);
            }
            gravity[j] = c.feedforward == FeedForward::Gravity;
            dt.set_lane(j, *dtj);
        }
        let (u, ff) = law_lanes(
            &self.par,
            self.any_inertia,
            &self.samp_law,
            &vector,
            &follow,
            &gravity,
            &mut self.samp_st,
            &meas,
            dt,
            pose,
        );
        let (st, samp) = (&self.samp_st, &self.samp);
        let mut held: [Option<[f64; 3]>; W] = [None; W];
        for j in 0..W {
            let (Some((model, rt)), Some((sj, dtj))) = (runs[j], due[j].take()) else {
                continue;
            };
            let c = rt.controller().expect("a due sample has a controller");
            let tj = t.0[j];
            // The lane's readings, taken out of the vectors only for what runs lane by lane.
            let cell = std::cell::OnceCell::new();
            let m = || cell.get_or_init(|| meas.lane(j));
            // As Controller::command_from: the law, plus the feed-forward.
            let command = || -> Result<([f64; 3], LawState)> {
                let (mut u, st) = if let Sampled::Vector { filtered, .. } = samp[j] {
                    (u.map(|x| x.lane(j)), st.lane_with(j, filtered))
                } else {
                    let mut sj = sj;
                    (c.law.torques(model, &mut sj, tj, m(), Some(dtj))?, sj)
                };
                let ff = match (gravity[j], c.feedforward) {
                    (true, _) => ff.map(|x| x.lane(j)),
                    (false, FeedForward::None) => [0.0; 3],
                    (false, f) => feedforward(model, f, &c.law, tj, m()),
                };
                for i in 0..3 {
                    u[i] += ff[i];
                }
                Ok((u, st))
            };
            match command().and_then(|(u, st)| rt.finish(tj, u, st)) {
                Ok(()) => held[j] = Some(rt.command_held()),
                Err(e) => errors[j] = Some(e),
            }
        }
        for (j, h) in held.into_iter().enumerate() {
            if let Some(h) = h {
                self.set_command(j, h);
            }
        }
        errors
    }

    /// Lane `j`'s continuous controller, in the state its runtime `rt` holds (its start's).
    fn load_continuous(&mut self, j: usize, rt: &Runtime<Box<Model>>) {
        let c = rt.controller().expect("a continuous controller");
        let st = rt.law_state();
        self.cont_st.set_lane(j, &st);
        self.cont_vector[j] = match c.law.attitude(&st, None) {
            Some((a, false)) => {
                self.cont_law.set_lane(j, &a);
                true
            }
            _ => false,
        };
        self.cont_gravity[j] = c.feedforward == FeedForward::Gravity;
    }

    /// The continuous controllers' commands at (t, y), from the state's frames and the
    /// handle's pose (as `Runtime::accel` computes them for one run); zero in other lanes. And
    /// the lanes whose law fails there (a pointing direction of zero length): their command
    /// is NaN, and the evaluation fails with the law's own error, as `simulate`'s does (the
    /// engine asks the lane's runtime for it, `Engine::eval_error`).
    #[inline(always)]
    fn continuous_command<const N: usize, const D: usize>(
        &self,
        t: F,
        y: &[F; D],
        fr: &Frames<F>,
        pose: &Pose<F>,
    ) -> ([F; 3], [bool; W]) {
        let meas = read(fr, &y[..N], &y[N..]);
        let z = [F::zero(); 3];
        let mut u = if self.cont_vector.iter().any(|v| *v) {
            let mut st = self.cont_st.clone();
            self.cont_law.torques(&[false; W], &mut st, &meas, None)
        } else {
            z
        };
        let ff = if self.cont_gravity.iter().any(|g| *g) {
            law::gravity(&self.par, self.any_inertia, pose, &meas.q)
        } else {
            z
        };
        let mut failed = [false; W];
        for j in 0..W {
            let Some(model) = self.cont_model[j].as_deref() else {
                continue;
            };
            let c = model
                .control
                .as_ref()
                .and_then(|c| c.active())
                .expect("a continuous controller");
            let (tj, m) = (t.lane(j), meas.lane(j));
            // As Controller::command_from: the law, plus the feed-forward.
            let uj = if self.cont_vector[j] {
                Ok(u.map(|x| x.lane(j)))
            } else {
                c.law
                    .torques(model, &mut self.cont_st.lane(j), tj, &m, None)
            };
            let mut uj = uj.unwrap_or_else(|_| {
                failed[j] = true;
                [f64::NAN; 3]
            });
            let fj = if self.cont_gravity[j] {
                ff.map(|x| x.lane(j))
            } else {
                feedforward(model, c.feedforward, &c.law, tj, &m)
            };
            for i in 0..3 {
                uj[i] += fj[i];
                u[i].set_lane(j, uj[i]);
            }
        }
        (u, failed)
    }

    /// The body of [`LaneModel::rhs`]; `obs`, when given, receives what the statistics read,
    /// and `kept`, when given, the evaluation before the motors.
    #[inline(always)]
    fn rhs_body<const N: usize, const D: usize>(
        &self,
        t: F,
        y: &[F; D],
        obs: Option<&mut Obs>,
        dy: &mut [F; D],
        kept: Option<&mut Kept<N, D>>,
    ) -> [bool; W] {
        // The pose, frames, M and f stay where they are computed (moving them into one value
        // costs a copy of the frames per evaluation); only a kept evaluation copies them.
        let (pose, fr) = self.frames_at::<N, D>(t, y);
        let eom = self.eom_pre::<N, D>(t, y, &fr);
        if let Some(k) = kept {
            k.keep(t, y, &pose, &fr, &eom);
        }
        self.rhs_from::<N, D>(t, y, &pose, &fr, &eom, obs, dy)
    }

    /// A lane (re)start's first evaluation, `f0` at `(t_rhs, y)`, after the lanes' sampled
    /// controllers take their samples at `(t, y)` ([`LaneModel::sample`]; their sensors read
    /// the evaluation's own frames when `t_rhs == t`, as it is but at a zero-length segment):
    /// the derivative, the singular lanes and each lane's failed sample. When every lane in
    /// `mask` (those starting) restarts where `kept` was evaluated, the evaluation takes its
    /// pose, frames, M and f and applies the motors (with the new command) and solves: the
    /// bits of a full evaluation, as `simulate`'s restart through its one-state cache.
    pub(crate) fn start_rhs<const N: usize, const D: usize>(
        &mut self,
        t: F,
        t_rhs: F,
        y: &[F; D],
        runs: Runs<'_>,
        obs: &mut Obs,
        kept: &Kept<N, D>,
        mask: &[bool; W],
    ) -> ([F; D], [bool; W], [Option<CoreError>; W]) {
        let mut dy = [F::zero(); D];
        let pre = kept.at(mask, &t_rhs, y);
        let (sing, errors) = if N == 3 {
            let pre = pre.map(same_type_ref);
            let out = same_len_mut(&mut dy);
            start3(self, t, t_rhs, same_len(y), runs, obs, out, pre)
        } else {
            let pre = pre.map(same_type_ref);
            let out = same_len_mut(&mut dy);
            start4(self, t, t_rhs, same_len(y), runs, obs, out, pre)
        };
        (dy, sing, errors)
    }

    /// The body of [`LaneModel::start_rhs`], with the kept evaluation before the motors when
    /// the lanes start where it was made.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn start_body<const N: usize, const D: usize>(
        &mut self,
        t: F,
        t_rhs: F,
        y: &[F; D],
        runs: Runs<'_>,
        obs: &mut Obs,
        dy: &mut [F; D],
        kept: Option<&Pre<N>>,
    ) -> ([bool; W], [Option<CoreError>; W]) {
        let computed;
        let pre = match kept {
            Some(p) => p,
            None => {
                let (pose, fr) = self.frames_at::<N, D>(t_rhs, y);
                let eom = self.eom_pre::<N, D>(t_rhs, y, &fr);
                computed = Pre { pose, fr, eom };
                &computed
            }
        };
        let same = (0..W).all(|j| t.0[j].to_bits() == t_rhs.0[j].to_bits());
        let read = same.then(|| (read(&pre.fr, &y[..N], &y[N..]), &pre.pose));
        let errors = self.sample::<N, D>(t, y, runs, read);
        let sing = self.rhs_from::<N, D>(t_rhs, y, &pre.pose, &pre.fr, &pre.eom, Some(obs), dy);
        (sing, errors)
    }

    /// M and f at (t, y) from the frames there, before the motors' command ([`Eom`]).
    #[inline(always)]
    fn eom_pre<const N: usize, const D: usize>(&self, t: F, y: &[F; D], fr: &Frames<F>) -> Eom<N> {
        let qd: [F; N] = std::array::from_fn(|i| y[N + i]);
        let loads = Loads {
            torque: if self.any_torque {
                // Written out for the reason given in `pose`.
                [
                    self.torques[0].value(t),
                    self.torques[1].value(t),
                    self.torques[2].value(t),
                ]
            } else {
                [F::zero(); 3]
            },
            force: if N == 4 {
                self.force.value(t)
            } else {
                F::zero()
            },
        };
        // As Model::eom_at with motors: the profiles' torques (plus a controller's held
        // command) go through the motors, which clip them and add their rotors and friction
        // ([`LaneModel::rhs_from`]).
        eq::mass_forcing_pre(&self.par, fr, self.any_inertia, &qd, loads, self.any_motors)
    }

    /// [`LaneModel::rhs_body`] from its evaluation before the motors at (t, y) (the handle's
    /// pose, the frames, M and f): the motors' command applied (the held or continuous command
    /// plus the torque profiles), the solve, what the statistics read.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn rhs_from<const N: usize, const D: usize>(
        &self,
        t: F,
        y: &[F; D],
        pose: &Pose<F>,
        fr: &Frames<F>,
        eom: &Eom<N>,
        obs: Option<&mut Obs>,
        dy: &mut [F; D],
    ) -> [bool; W] {
        let qd: [F; N] = std::array::from_fn(|i| y[N + i]);
        let (mut m, mut f) = (eom.m, eom.f);
        let mut cmd = None;
        let mut failed = [false; W];
        if self.any_motors {
            let p = eom.p;
            let held = if self.any_continuous {
                let u;
                (u, failed) = self.continuous_command::<N, D>(t, y, fr, pose);
                std::array::from_fn(|i| self.held[i].select(&self.continuous, u[i]))
            } else {
                self.held
            };
            let c: [F; 3] = std::array::from_fn(|i| p[i].select(&self.controlled, held[i] + p[i]));
            eq::apply_motors(&self.par.motor, &qd, &c, &mut m, &mut f);
            cmd = Some(c);
        }
        let s = eq::solve(&m, &f);
        // A lane whose M or f is not finite (a state too large for double precision) is not
        // singular: its NaN derivative makes the step controller reject the trial, as
        // `simulate` does (`Model::accel` reports it as non-finite, not singular).
        let finite = |j: usize| {
            m.iter().flatten().all(|x| x.lane(j).is_finite())
                && f.iter().all(|x| x.lane(j).is_finite())
        };
        let mut singular = [false; W];
        for (j, sj) in singular.iter_mut().enumerate() {
            *sj = failed[j] || (s.singular(j).is_some() && finite(j));
        }
        if let Some(obs) = obs {
            *obs = eq::observe(&self.par, fr, self.any_inertia, &qd, &s.qdd, true);
            if let Some(c) = &cmd {
                eq::observe_motors(&self.par.motor, &qd, c, obs);
                // A lane without motors reports none (as when no lane has motors).
                let z = F::zero();
                for i in 0..3 {
                    obs.tau[i] = z.select(&self.has_motors, obs.tau[i]);
                    obs.saturated[i] = z.select(&self.has_motors, obs.saturated[i]);
                }
                obs.power = z.select(&self.has_motors, obs.power);
                obs.bad = z.select(&self.has_motors, obs.bad);
            }
        }
        for i in 0..D {
            dy[i] = if i < N { qd[i] } else { s.qdd[i - N] };
        }
        singular
    }
}

/// `y` as an array of the length it has (`D == 2 N` is known only after monomorphisation).
#[inline(always)]
fn same_len<const A: usize, const B: usize>(y: &[F; A]) -> &[F; B] {
    y.as_slice()
        .try_into()
        .expect("the lane state holds 2 N entries")
}

/// [`same_len`] for the derivative being written.
#[inline(always)]
fn same_len_mut<const A: usize, const B: usize>(y: &mut [F; A]) -> &mut [F; B] {
    y.as_mut_slice()
        .try_into()
        .expect("the lane state holds 2 N entries")
}

crate::lane_dispatch! {
    /// [`LaneModel::start_rhs`] for three coordinates.
    #[allow(clippy::too_many_arguments)]
    fn start3(
        m: &mut LaneModel,
        t: F,
        t_rhs: F,
        y: &[F; 6],
        runs: Runs<'_>,
        obs: &mut Obs,
        dy: &mut [F; 6],
        kept: Option<&Pre<3>>,
    ) -> ([bool; W], [Option<CoreError>; W]) {
        m.start_body::<3, 6>(t, t_rhs, y, runs, obs, dy, kept)
    }
}

crate::lane_dispatch! {
    /// [`LaneModel::start_rhs`] for four coordinates.
    #[allow(clippy::too_many_arguments)]
    fn start4(
        m: &mut LaneModel,
        t: F,
        t_rhs: F,
        y: &[F; 8],
        runs: Runs<'_>,
        obs: &mut Obs,
        dy: &mut [F; 8],
        kept: Option<&Pre<4>>,
    ) -> ([bool; W], [Option<CoreError>; W]) {
        m.start_body::<4, 8>(t, t_rhs, y, runs, obs, dy, kept)
    }
}

crate::lane_dispatch! {
    /// What the lanes' sensors read at (t, y) (three coordinates), and the handle's pose.
    fn sense3(m: &LaneModel, t: F, y: &[F; 6]) -> (Meas<F>, Pose<F>) {
        let (pose, fr) = m.frames_at::<3, 6>(t, y);
        (read(&fr, &y[..3], &y[3..]), pose)
    }
}

crate::lane_dispatch! {
    /// [`sense3`] for four coordinates.
    fn sense4(m: &LaneModel, t: F, y: &[F; 8]) -> (Meas<F>, Pose<F>) {
        let (pose, fr) = m.frames_at::<4, 8>(t, y);
        (read(&fr, &y[..4], &y[4..]), pose)
    }
}

crate::lane_dispatch! {
    /// The attitude laws of the lanes in `vector` and the gravity compensation of those in
    /// `gravity`, over the lanes at once (a sample: the laws' state advances by `dt`).
    #[allow(clippy::too_many_arguments)]
    fn law_lanes(
        par: &Par<F>,
        inertia: [bool; 3],
        law: &Attitude<F>,
        vector: &[bool; W],
        follow: &[bool; W],
        gravity: &[bool; W],
        st: &mut LawState<F>,
        meas: &Meas<F>,
        dt: F,
        pose: &Pose<F>,
    ) -> ([F; 3], [F; 3]) {
        let z = [F::zero(); 3];
        let u = if vector.iter().any(|v| *v) {
            law.torques(follow, st, meas, Some(dt))
        } else {
            z
        };
        let ff = if gravity.iter().any(|g| *g) {
            law::gravity(par, inertia, pose, &meas.q)
        } else {
            z
        };
        (u, ff)
    }
}

crate::lane_dispatch! {
    /// [`LaneModel::rhs`] for three coordinates, one copy per instruction set.
    /// With `kept`, the evaluation before the motors is kept there (a step's FSAL stage).
    fn rhs3(
        m: &LaneModel,
        t: F,
        y: &[F; 6],
        obs: Option<&mut Obs>,
        dy: &mut [F; 6],
        kept: Option<&mut Kept<3, 6>>,
    ) -> [bool; W] {
        m.rhs_body::<3, 6>(t, y, obs, dy, kept)
    }
}

crate::lane_dispatch! {
    /// [`LaneModel::rhs`] for four coordinates (the force-driven base's slide x).
    fn rhs4(
        m: &LaneModel,
        t: F,
        y: &[F; 8],
        obs: Option<&mut Obs>,
        dy: &mut [F; 8],
        kept: Option<&mut Kept<4, 8>>,
    ) -> [bool; W] {
        m.rhs_body::<4, 8>(t, y, obs, dy, kept)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::lcg;
    use crate::model::params::{box_inertia, Params};
    use nalgebra::{SVector, Vector3};

    /// Lanes of different models (fixed, moving, with and without inertia, a recorded spline
    /// under the sines) against the scalar `Model` at random states.
    #[test]
    fn lanes_match_the_scalar_model_at_random_states() {
        let mut st = 12345u64;
        let mut lm = LaneModel::default();
        let mut models = Vec::new();
        for j in 0..W {
            let mut p = if j % 2 == 0 {
                Params::default()
            } else {
                Params::balanced()
            };
            p.l1a *= 0.8 + 0.4 * lcg(&mut st);
            p.mc *= 0.8 + 0.4 * lcg(&mut st);
            p.damping = Vector3::new(0.01, 0.02, 0.03) * lcg(&mut st);
            if j == 2 {
                p.ic = box_inertia(p.mc, 0.1, 0.07, 0.08);
            }
            let base = if j % 3 == 0 {
                BaseMode::Fixed {
                    theta: 0.3 * lcg(&mut st),
                }
            } else {
                let spline = crate::model::profile::CubicSpline::natural(
                    &[0.0, 0.5, 1.0, 2.0],
                    &[0.0, 0.01, -0.02, 0.005],
                )
                .unwrap();
                let ch: [Profile; 6] = std::array::from_fn(|c| {
                    let terms = (0..(1 + (c + j) % 3))
                        .map(|_| (0.05 * lcg(&mut st), 20.0 * lcg(&mut st), 6.0 * lcg(&mut st)))
                        .collect();
                    let sines = Profile::SumOfSines {
                        offset: 0.01 * c as f64,
                        terms,
                    };
                    if c == 1 && j == 4 {
                        Profile::Sum(vec![Profile::Spline(spline.clone()), sines])
                    } else {
                        sines
                    }
                });
                BaseMode::Prescribed {
                    channels: Box::new(ch),
                }
            };
            let torques = [
                Profile::Constant(0.1 * j as f64),
                Profile::sine(0.02, 1.5, 0.1 * j as f64, 0.0),
                Profile::Polynomial(vec![-0.05, 0.01]),
            ];
            let m = Model::new(p, base, Some(torques)).unwrap();
            lm.load(j, &m);
            models.push(m);
        }
        lm.refresh(&[true; W]);
        for _ in 0..200 {
            let mut t = F::zero();
            let mut y = [F::zero(); 6];
            for j in 0..W {
                t.0[j] = 2.0 * lcg(&mut st);
                for k in 0..6 {
                    y[k].0[j] = (if k < 3 { 6.0 } else { 4.0 }) * (lcg(&mut st) - 0.5);
                }
            }
            let mut obs = Obs::default();
            let mut dy = [F::zero(); 6];
            let sing = lm.rhs::<true, 3, 6>(t, &y, &mut obs, &mut dy);
            for j in 0..W {
                let q = SVector::<f64, 3>::new(y[0].0[j], y[1].0[j], y[2].0[j]);
                let qd = SVector::<f64, 3>::new(y[3].0[j], y[4].0[j], y[5].0[j]);
                let want = models[j].accel(t.0[j], &q, &qd).unwrap();
                assert!(!sing[j]);
                let out = models[j].outputs(t.0[j], &q, &qd, &want);
                // One kernel: the lane's numbers are the scalar model's, bit for bit.
                for k in 0..3 {
                    let got = dy[3 + k].0[j];
                    assert_eq!(
                        got.to_bits(),
                        want[k].to_bits(),
                        "lane {j}: q''[{k}] {got} vs {}",
                        want[k]
                    );
                }
                let fc = out.r_c * out.f_cam;
                let d = obs.r_c[0].lane(j);
                for k in 0..3 {
                    assert!((obs.f_cam.lane(j)[k] - fc[k]).abs() < 1e-12 * fc.norm().max(1.0));
                    assert_eq!(d[k], out.d[k]);
                    assert_eq!(obs.w_c.lane(j)[k], out.w[2][k]);
                }
                assert_eq!(obs.lock.0[j], out.lock_index);
                if models[j].base.is_stationary() {
                    assert_eq!(obs.energy.0[j], out.kinetic + out.potential);
                }
            }
        }
    }
}
