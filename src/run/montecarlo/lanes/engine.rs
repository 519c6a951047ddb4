//! Monte Carlo samples stepped side by side: `W` samples in the SIMD lanes of one Dormand-Prince
//! integrator (RK45 or DOP853, the job's method), each with its own time, step size and
//! step-size history, and a lane refilled with the next sample the moment its sample ends. Each
//! lane follows scipy's step-size control exactly as [`crate::integrate::Solver`] does for one
//! sample (initial step, error norm, safety factor and the method's exponent, the no-growth
//! rule after a rejection, minimum step, step cap) with the same method table
//! ([`crate::integrate::Pair`]: the attempts, dense output and interpolants), so a lane's steps
//! and numbers are those of `simulate` on the same equations, bit for bit.
//!
//! A lane's arithmetic never mixes with another lane's, so sample `i`'s result depends only on
//! its own inputs: not on which samples share the vector, the chunking, the thread count, or
//! (no fused multiply-adds, see [`super::simd`]) the instruction set.
//!
//! Statistics at every step are accumulated across the lanes from the FSAL evaluation. Output
//! times (`t_eval`: trajectories, statistics at output times) are served per lane from the
//! step's dense output (DOP853's three extra stages evaluated across the lanes, only when a
//! lane has an output time inside its step, and counted in that lane's evaluations as scipy
//! counts them) and the scalar model.

use super::model::{Kept, LaneModel, Obs, Runs};
use crate::error::{CoreError, Result};
use crate::integrate::{
    atol_of, initial_step_of, initial_trial, Dop853, Interp, Method, Pair, Rk45, Rows, Stats,
    Status, StepControl, MIN_RTOL, STAGE_ROWS,
};
use crate::kernel::equations as eq;
use crate::kernel::simd::{F, W};
use crate::kernel::Vec3;
use crate::model::control::Runtime;
use crate::model::Model;
use crate::run::montecarlo::batch::{
    code, new_result, observe, panic_text, record_error, record_row, Job, SampleInput,
    SampleResult, StatsAt, NTRAJ,
};
use crate::run::montecarlo::simulated::{self, needs_driver};
use crate::run::montecarlo::statistics::Stat;
use crate::run::simulate::validate_initial_state;
use nalgebra::SVector;
use std::convert::Infallible;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

type Y<const D: usize> = SVector<f64, D>;
/// The stages of one attempt across the lanes: DOP853's 13 and its dense output's 3 (RK45 uses
/// the first 7).
type Stages<const D: usize> = Rows<F, D>;

/// How sample `i` is made.
type Build<'b> = dyn Fn(usize) -> Result<SampleInput> + Sync + 'b;

crate::lane_dispatch! {
    /// `Engine::run` for three coordinates, compiled for the vector unit at hand.
    fn run_lanes3(engine: &mut Engine<'_, 3, 6>, feed: &mut Feed<'_>) {
        engine.run(feed)
    }
}

crate::lane_dispatch! {
    /// `Engine::run` for four coordinates (the force-driven base's slide x).
    fn run_lanes4(engine: &mut Engine<'_, 4, 8>, feed: &mut Feed<'_>) {
        engine.run(feed)
    }
}

/// Where an engine's samples come from.
enum Feed<'f> {
    /// Samples `indices`, each built when a lane takes it.
    Build {
        indices: std::ops::Range<usize>,
        build: &'f Build<'f>,
    },
    /// Samples built already (set aside by an engine of the other dimension).
    Built(std::vec::IntoIter<(usize, SampleInput)>),
}

impl Feed<'_> {
    fn next(&mut self) -> Option<(usize, Result<SampleInput>)> {
        match self {
            Feed::Build { indices, build } => indices.next().map(|i| (i, build(i))),
            Feed::Built(it) => it.next().map(|(i, s)| (i, Ok(s))),
        }
    }

    /// Drop the samples not yet taken (without building them); how many there were.
    fn skip(&mut self) -> usize {
        match self {
            Feed::Build { indices, .. } => {
                let n = indices.len();
                *indices = indices.end..indices.end;
                n
            }
            Feed::Built(it) => {
                let n = it.len();
                *it = Vec::new().into_iter();
                n
            }
        }
    }
}

/// A sample in a lane.
struct Slot {
    input: SampleInput,
    res: SampleResult,
    /// Statistics at output times, from the first one on (statistics at steps are the lanes'
    /// `Stat`).
    out_stat: Option<Stat<f64>>,
    stats: Stats,
    /// Where the sample's segments end: its force and torque jumps, then t1. As `simulate`
    /// does, the integration restarts at each jump, so that no step straddles it.
    ends: Vec<f64>,
    /// The segment being integrated (an index into `ends`).
    seg: usize,
    /// Step attempts made before this segment, and the segment's own budget (`simulate`'s
    /// per-segment max_steps: what is left of max_steps, at least 1).
    used: usize,
    budget: usize,
    /// Next output time.
    next: usize,
    traj: Vec<f64>,
    /// Starting a new step (the step size is clipped to [min_step, max_step] then).
    fresh: bool,
    control: StepControl,
    /// The sample's sampled controller (crate::model::control), as `simulate` carries it.
    sampler: Option<Runtime<Box<Model>>>,
    /// The camera's orientation (columns) at the start: without a controller, the attitude
    /// error's reference.
    r0: [Vec3<f64>; 3],
}

/// Remember where each lane's evaluation first failed (a singular mass matrix, a continuous
/// law's error): `simulate` raises there.
#[inline(always)]
fn note<const D: usize>(
    sing: &[bool; W],
    t: &F,
    y: &[F; D],
    singular: &mut [Option<(f64, Y<D>)>; W],
) {
    for j in 0..W {
        if sing[j] && singular[j].is_none() {
            singular[j] = Some((t.0[j], lane(y, j)));
        }
    }
}

/// A sample's attitude error (rad) at `t` from its controller's target in the state its
/// runtime holds, or without one from its orientation at the start.
fn attitude_error(s: &Slot, t: f64, rc: &[Vec3<f64>; 3], rh: &[Vec3<f64>; 3]) -> Result<f64> {
    match &s.sampler {
        Some(rt) => rt.attitude_error(t, rc, rh),
        None => Ok(crate::kernel::rotation_angle(rc, &s.r0)),
    }
}

fn lane_arr<const D: usize>(y: &[F; D], j: usize) -> [f64; D] {
    std::array::from_fn(|k| y[k].0[j])
}

fn lane<const D: usize>(y: &[F; D], j: usize) -> Y<D> {
    Y::from(lane_arr(y, j))
}

fn put<const D: usize>(y: &mut [F; D], j: usize, v: &impl std::ops::Index<usize, Output = f64>) {
    for k in 0..D {
        y[k].0[j] = v[k];
    }
}

/// The integrator of `W` lanes (of which `width` are used), for samples with `N` coordinates
/// (state dimension `D = 2 N`), fed from a queue of samples.
struct Engine<'a, const N: usize, const D: usize> {
    job: &'a Job,
    cancel: Option<&'a AtomicBool>,
    progress: Option<&'a AtomicUsize>,
    model: LaneModel,
    /// The lanes' last FSAL evaluation before the motors, for a restart where it was made.
    kept: Kept<N, D>,
    slots: [Option<Slot>; W],
    /// How many lanes take samples (1 runs them one at a time, for comparisons).
    width: usize,
    active: [bool; W],
    energy: [bool; W],
    t: F,
    y: [F; D],
    f: [F; D],
    /// Each lane's segment end, and the latest time its profiles are read at: just before the
    /// end when a jump follows (the profile's value from the left), else +inf.
    t_bound: F,
    t_cap: F,
    /// Lanes whose step reached a jump: they restart there.
    restart: [bool; W],
    stat: Stat<F>,
    rtol: f64,
    atol: [f64; D],
    done: Vec<SampleResult>,
    /// Samples of the other dimension, set aside for an engine of their own.
    other: Vec<(usize, SampleInput)>,
}

impl<'a, const N: usize, const D: usize> Engine<'a, N, D> {
    fn finish_result(&mut self, res: SampleResult) {
        if let Some(p) = self.progress {
            p.fetch_add(1, Ordering::Relaxed);
        }
        self.done.push(res);
    }

    /// End lane `j`'s sample with `status` (success or an integrator failure).
    fn end(&mut self, j: usize, status: Status) {
        let s = self.slots[j].take().expect("an active lane");
        self.active[j] = false;
        let mut res = s.res;
        let mut traj = s.traj;
        if self.job.record {
            traj.resize(
                self.job.t_eval.as_ref().map_or(0, |t| t.len()) * NTRAJ,
                f64::NAN,
            );
        }
        res.t_final = self.t.0[j];
        res.solver = s.stats;
        let failure;
        (res.stats, failure) = match self.job.stats_at {
            StatsAt::Steps => (self.stat.finish(j), self.stat.failure(j)),
            StatsAt::OutputTimes => {
                let st = s.out_stat.unwrap_or_default();
                (st.finish(0), st.failure(0))
            }
        };
        // A motors' output that was not finite fails the sample where it first was (before any
        // later failure of the integrator), as it fails simulate's run
        // (crate::model::control::CONTROL_OUTPUTS); its statistics are not kept.
        let status = match failure {
            Some(f) => {
                res.stats = [f64::NAN; crate::run::montecarlo::NSTAT];
                traj.iter_mut().for_each(|v| *v = f64::NAN);
                f
            }
            _ => status,
        };
        res.trajectory = traj;
        res.status = status.code();
        res.message = status.message();
        self.finish_result(res);
    }

    /// End lane `j`'s sample with an error (model error, cancel).
    fn fail(&mut self, j: usize, e: CoreError) {
        let s = self.slots[j].take().expect("an active lane");
        self.active[j] = false;
        let mut res = s.res;
        record_error(&mut res, e, self.job);
        self.finish_result(res);
    }

    /// Why lane `j`'s evaluation at (t, y) failed (its mass matrix is singular, its forcing
    /// overflowed, or its continuous controller's law fails there): the error `simulate`'s
    /// evaluation raises, from the scalar model, commanded through the lane's runtime as in
    /// `Runtime::accel` (a continuous law's error comes first; a sampled controller's held
    /// command is in f, as it was in the failed evaluation).
    fn eval_error(&self, j: usize, t: f64, y: &Y<D>) -> CoreError {
        let s = self.slots[j].as_ref().expect("an active lane");
        let model = &s.input.model;
        let q = SVector::<f64, N>::from_column_slice(&y.as_slice()[..N]);
        let qd = SVector::<f64, N>::from_column_slice(&y.as_slice()[N..]);
        let accel = match &s.sampler {
            Some(rt) => rt
                .command(t, q.as_slice(), qd.as_slice())
                .and_then(|cmd| model.accel_cmd(t, &q, &qd, cmd.as_ref())),
            None => model.accel(t, &q, &qd),
        };
        match accel {
            Err(e) => e,
            Ok(_) => CoreError::Integration {
                message: format!(
                    "the mass matrix became numerically singular near t = {} (its smallest \
                     pivot fell below {} of its largest diagonal entry)",
                    crate::error::g(t),
                    crate::error::g(crate::model::SINGULAR_RTOL)
                ),
                t,
            },
        }
    }

    /// The attitude errors ([`law::attitude_error`]) of the lanes in `mask` at their
    /// observation `obs` (at `t`). A lane whose target cannot be evaluated there (a pointing
    /// direction of zero length) fails with the law's error, as `simulate`'s outputs do, and
    /// leaves `mask`.
    fn attitude_errors(&mut self, mask: &mut [bool; W], t: &F, obs: &Obs) -> F {
        let mut e = F::zero();
        for j in 0..W {
            if !mask[j] {
                continue;
            }
            let s = self.slots[j].as_ref().expect("an active lane");
            if s.sampler.is_none() {
                continue; // the statistics take it from their own rotation ([`Engine::free`])
            }
            let (rc, rh) = (
                obs.r_c.map(|v| v.lane_vec(j)),
                obs.r_h.map(|v| v.lane_vec(j)),
            );
            match attitude_error(s, t.0[j], &rc, &rh) {
                Ok(x) => e.0[j] = x,
                Err(err) => {
                    self.fail(j, err);
                    mask[j] = false;
                }
            }
        }
        e
    }

    /// The lanes without a controller, whose attitude error is the camera's rotation from its
    /// start: the statistics take it from the rotation they compute anyway.
    fn free(&self) -> [bool; W] {
        std::array::from_fn(|j| self.slots[j].as_ref().is_some_and(|s| s.sampler.is_none()))
    }

    /// Serve lane `j`'s output times up to `t_end`: `state(ti)` gives the state at `ti` and,
    /// at a step's end, the step's own derivative there.
    fn outputs_until(
        &mut self,
        j: usize,
        t_end: f64,
        mut state: impl FnMut(f64) -> (Y<D>, Option<Y<D>>),
    ) -> Result<()> {
        let te: &[f64] = self.job.t_eval.as_deref().unwrap_or(&[]);
        loop {
            let next = self.slots[j].as_ref().expect("an active lane").next;
            if next >= te.len() || te[next] > t_end {
                return Ok(());
            }
            let ti = te[next];
            let (yi, dy) = state(ti);
            self.output(j, ti, &yi, dy.as_ref())?;
            self.slots[j].as_mut().expect("an active lane").next += 1;
        }
    }

    /// Observe lane `j` at an output time with the scalar model: at a step's end with the
    /// step's own derivative `dy` (as `simulate` does), between steps from the dense output.
    fn output(&mut self, j: usize, ti: f64, yi: &Y<D>, dy: Option<&Y<D>>) -> Result<()> {
        let job = self.job;
        let s = self.slots[j].as_mut().expect("an active lane");
        let model = &s.input.model;
        let q = SVector::<f64, N>::from_column_slice(&yi.as_slice()[..N]);
        let qd = SVector::<f64, N>::from_column_slice(&yi.as_slice()[N..]);
        // The motors' command in effect (a sampled controller's held one plus the profiles), as
        // simulate's outputs read it.
        let cmd = match &s.sampler {
            Some(rt) => rt.command(ti, q.as_slice(), qd.as_slice())?,
            None => None,
        };
        let qdd = match dy {
            Some(d) => SVector::<f64, N>::from_column_slice(&d.as_slice()[N..]),
            None => model.accel_cmd(ti, &q, &qd, cmd.as_ref())?,
        };
        let still = model.base.is_stationary();
        let mut o = observe::<N>(model, ti, &q, &qd, &qdd, still);
        if model.has_motors() {
            let c = cmd.unwrap_or_else(|| model.profile_torques(ti));
            let rates: [f64; N] = std::array::from_fn(|i| qd[i]);
            eq::observe_motors(&model.kernel_par().0.motor, &rates, &c, &mut o);
        }
        if job.stats_at == StatsAt::OutputTimes {
            let q = [yi[0], yi[1], yi[2]];
            let err = attitude_error(s, ti, &o.r_c, &o.r_h)?;
            let st = s.out_stat.get_or_insert_with(|| {
                let mut st = Stat::default();
                st.start(&[true], ti, &q, &o, err, &[false]);
                st
            });
            st.push(&[true], ti, &q, &o, err, &[false], &[still], !still);
        }
        if job.record {
            record_row(&mut s.traj, q.as_slice(), qd.as_slice(), &o);
        }
        Ok(())
    }
}

impl<'a, const N: usize, const D: usize> Engine<'a, N, D> {
    fn new(
        job: &'a Job,
        cancel: Option<&'a AtomicBool>,
        progress: Option<&'a AtomicUsize>,
        width: usize,
    ) -> Self {
        let opts = &job.opts;
        let atol = if opts.atol.len() == 1 || opts.atol.len() == D {
            atol_of::<D>(opts)
        } else {
            // Per-component atol of the other dimension: this engine gets no samples.
            [opts.atol[0]; D]
        };
        Engine {
            job,
            cancel,
            progress,
            model: LaneModel::default(),
            kept: Kept::new(),
            slots: Default::default(),
            width: width.clamp(1, W),
            active: [false; W],
            energy: [false; W],
            t: F::zero(),
            y: [F::zero(); D],
            f: [F::zero(); D],
            t_bound: F::zero(),
            t_cap: F::zero(),
            restart: [false; W],
            stat: Stat::default(),
            rtol: opts.rtol.max(MIN_RTOL),
            atol,
            done: Vec::new(),
            other: Vec::new(),
        }
    }

    fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }

    /// Put sample `i` (built or failed to build) in lane `j`; false when it was settled
    /// without a lane (a build, model or state error) or set aside for the other dimension.
    fn admit(&mut self, i: usize, input: Result<SampleInput>, j: usize) -> bool {
        let input = match input {
            Ok(s) => s,
            Err(e) => {
                self.finish_result(SampleResult::empty(i, code::MODEL_ERROR, e.to_string()));
                return false;
            }
        };
        if input.model.ncoords() != N {
            self.other.push((i, input));
            return false;
        }
        let mut res = new_result(i, &input);
        if let Err(e) = admissible(&input, self.job) {
            record_error(&mut res, e, self.job);
            self.finish_result(res);
            return false;
        }
        if needs_driver(&input, self.job) {
            let res = simulated::run(i, &input, self.job, self.cancel);
            self.finish_result(res);
            return false;
        }
        let (t0, t1) = self.job.t_span;
        let sampler = match input.model.control.as_ref().and_then(|c| c.active()) {
            Some(_) => {
                let m = Box::new(input.model.clone());
                match Runtime::new(m, t0, t1, &input.q0, &input.qd0) {
                    Ok(rt) => Some(rt),
                    Err(e) => {
                        record_error(&mut res, e, self.job);
                        self.finish_result(res);
                        return false;
                    }
                }
            }
            None => None,
        };
        self.model.load(j, &input.model);
        self.energy[j] = self.model.still(j);
        let n_out = self.job.t_eval.as_ref().map_or(0, |t| t.len());
        let mut ends = input.model.breakpoints(t0, t1);
        ends.push(t1);
        self.slots[j] = Some(Slot {
            input,
            res,
            out_stat: None,
            stats: Stats::default(),
            ends,
            seg: 0,
            used: 0,
            budget: self.job.opts.max_steps,
            next: 0,
            traj: if self.job.record {
                Vec::with_capacity(n_out * NTRAJ)
            } else {
                Vec::new()
            },
            fresh: true,
            control: StepControl::default(),
            sampler,
            r0: [Vec3::zero(); 3],
        });
        self.active[j] = true;
        true
    }

    /// Lane `j` enters its current segment: its end, the time its profiles are read up to,
    /// and its step budget.
    fn enter(&mut self, j: usize) {
        let max_steps = self.job.opts.max_steps;
        let s = self.slots[j].as_mut().expect("an active lane");
        let end = s.ends[s.seg];
        let last = s.seg + 1 == s.ends.len();
        self.t_bound.0[j] = end;
        // As simulate: only a jumping profile is read from the left at a segment's end (the
        // ends of a run without one are a sampled controller's instants, where nothing read
        // at t jumps).
        let jumps = !last && s.input.model.profiles_jump();
        self.t_cap.0[j] = if jumps {
            end.next_down()
        } else {
            f64::INFINITY
        };
        s.used = s.stats.n_accepted + s.stats.n_rejected;
        // As simulate: max_steps caps the run's attempts over all its segments.
        s.budget = max_steps.saturating_sub(s.used);
    }

    /// Start the lanes in `mask` where they stand (at t0 for the new samples in `first`, at a
    /// jump for the others), as `simulate` starts each segment: the first evaluation, the
    /// statistics' reference (new samples) or point (restarts), the output times there and
    /// scipy's initial step (one more evaluation); the user's first step only at t0.
    #[cfg_attr(not(debug_assertions), inline(always))]
    // Not forced inline in debug builds, whose inlined temporaries would overflow the stack.
    #[cfg_attr(debug_assertions, inline(never))]
    fn start(&mut self, mask: [bool; W], first: [bool; W]) {
        let job = self.job;
        let method = job.opts.method;
        let (t0, t1) = job.t_span;
        let mut mask = mask;
        for j in 0..W {
            if first[j] {
                let s = self.slots[j].as_ref().expect("an admitted lane");
                let y0 = Y::<D>::from_fn(|k, _| {
                    if k < N {
                        s.input.q0[k]
                    } else {
                        s.input.qd0[k - N]
                    }
                });
                self.t.0[j] = t0;
                put(&mut self.y, j, &y0);
            }
            if mask[j] {
                self.enter(j);
                let s = self.slots[j].as_ref().expect("an active lane");
                if s.budget == 0 {
                    // As simulate: a run that has spent its attempts stops where its next
                    // segment would start, before that segment's sample and evaluation (its
                    // outputs there were served by the step that ended at it).
                    let (t, max_steps) = (self.t.0[j], job.opts.max_steps);
                    self.end(j, Status::TooManySteps { t, max_steps });
                    mask[j] = false;
                }
            }
        }
        // The lanes' sampled controllers read the state where the lanes (re)start, as
        // simulate's segment start does: every lane due at once (lanes/model.rs).
        let runs: Runs<'_> = std::array::from_fn(|j| {
            let s = self.slots[j].as_ref().filter(|_| mask[j])?;
            Some((&s.input.model, s.sampler.as_ref()?))
        });
        // The first evaluation, after the samples (which read its frames).
        let mut obs = Obs::default();
        let t = self.t.lt_min(self.t_cap);
        let (f0, sing, errors) = self
            .model
            .start_rhs::<N, D>(self.t, t, &self.y, runs, &mut obs, &self.kept, &mask);
        for (j, e) in errors.into_iter().enumerate() {
            if let Some(e) = e {
                self.fail(j, e);
                mask[j] = false;
            }
        }
        for j in 0..W {
            if mask[j] && sing[j] {
                let e = self.eval_error(j, t.0[j], &lane(&self.y, j));
                self.fail(j, e);
                mask[j] = false;
            }
        }
        let first: [bool; W] = std::array::from_fn(|j| first[j] && mask[j]);
        for c in 0..D {
            self.f[c].blend(&mask, f0[c]);
        }
        for j in (0..W).filter(|j| first[*j]) {
            self.slots[j].as_mut().expect("an active lane").r0 = obs.r_c.map(|v| v.lane_vec(j));
        }
        let q = [self.y[0], self.y[1], self.y[2]];
        if job.stats_at == StatsAt::Steps {
            let t = self.t;
            let err = self.attitude_errors(&mut mask, &t, &obs);
            let first: [bool; W] = std::array::from_fn(|j| first[j] && mask[j]);
            let free = self.free();
            self.stat.start(&first, self.t, &q, &obs, err, &free);
            self.stat.push(
                &mask,
                self.t,
                &q,
                &obs,
                err,
                &free,
                &self.energy,
                self.model.moving(),
            );
        }
        for j in 0..W {
            if !mask[j] {
                continue;
            }
            let tj = self.t.0[j];
            let s = self.slots[j].as_mut().expect("lane");
            if first[j] {
                s.stats.nfev = 1;
            } else {
                s.stats.nfev += 1;
            }
            // Output times where the lane starts (the earlier ones are served already).
            let (y0, f0) = (lane(&self.y, j), lane(&self.f, j));
            if let Err(e) = self.outputs_until(j, tj, |_| (y0, Some(f0))) {
                self.fail(j, e);
                mask[j] = false;
            }
        }
        if let Some(h) = job.opts.first_step {
            for j in 0..W {
                if !(mask[j] && first[j]) {
                    continue;
                }
                mask[j] = false;
                if h > t1 - t0 {
                    self.fail(
                        j,
                        CoreError::invalid("first_step", h, "must not exceed the length of t_span"),
                    );
                } else {
                    let first_segment = self.t_bound.0[j] - t0;
                    self.slots[j].as_mut().expect("lane").control =
                        StepControl::of(method, h.min(first_segment));
                }
            }
        }
        // A control sample's restart tries its interval whole, as simulate's does.
        for j in 0..W {
            if !mask[j] || first[j] {
                continue;
            }
            let (tj, end) = (self.t.0[j], self.t_bound.0[j]);
            let s = self.slots[j].as_mut().expect("lane");
            if let Some(h) = s
                .sampler
                .as_ref()
                .and_then(|rt| rt.first_step(tj, end, job.opts.max_step))
            {
                s.control = StepControl::of(method, h);
                mask[j] = false;
            }
        }
        if !mask.iter().any(|m| *m) {
            return;
        }
        // scipy's select_initial_step, per lane, with the second evaluation across the lanes.
        let interval = self.t_bound - self.t;
        let mut y1 = self.y;
        let mut t_1 = self.t;
        let mut trials = [(0.0, 0.0); W];
        for j in 0..W {
            if !mask[j] {
                continue;
            }
            let (y0, fj) = (lane_arr(&self.y, j), lane_arr(&self.f, j));
            let trial = initial_trial(&y0, &fj, &self.atol, self.rtol, interval.0[j]);
            let h0 = trial.0;
            let y1j: [f64; D] = std::array::from_fn(|i| y0[i] + fj[i] * h0);
            put(&mut y1, j, &y1j);
            t_1.0[j] = self.t.0[j] + h0;
            trials[j] = trial;
        }
        let t_1 = t_1.lt_min(self.t_cap);
        let mut f1 = [F::zero(); D];
        let sing = self.model.rhs::<false, N, D>(t_1, &y1, &mut obs, &mut f1);
        for j in 0..W {
            if !mask[j] {
                continue;
            }
            if sing[j] {
                let e = self.eval_error(j, t_1.0[j], &lane(&y1, j));
                self.fail(j, e);
                continue;
            }
            let (y0, fj) = (lane_arr(&self.y, j), lane_arr(&self.f, j));
            let h = initial_step_of(
                method,
                &y0,
                &fj,
                &lane_arr(&f1, j),
                &self.atol,
                self.rtol,
                trials[j],
                interval.0[j],
                job.opts.max_step,
            );
            let s = self.slots[j].as_mut().expect("lane");
            s.stats.nfev += 1;
            s.control = StepControl::of(method, h);
        }
    }

    /// The dense output's own stages (DOP853's three) of the attempt just made, evaluated across
    /// the lanes when an accepted lane has an output time inside its step (not at its end), and
    /// counted in those lanes' evaluations, as `simulate` counts them; a lane whose evaluation
    /// fails there (a singular mass matrix, a continuous law's error) fails as `simulate` does.
    fn extra_stages<P: Pair>(
        &mut self,
        k: &mut Stages<D>,
        h: F,
        accepted: &mut [bool; W],
        t_new: &F,
    ) {
        let te: &[f64] = self.job.t_eval.as_deref().unwrap_or(&[]);
        let need: [bool; W] = std::array::from_fn(|j| {
            accepted[j]
                && self.slots[j]
                    .as_ref()
                    .is_some_and(|s| s.next < te.len() && te[s.next] < t_new.0[j])
        });
        if !need.iter().any(|n| *n) {
            return;
        }
        let mut obs = Obs::default();
        let mut singular: [Option<(f64, Y<D>)>; W] = [None; W];
        let (model, t_cap) = (&self.model, self.t_cap);
        let done: std::result::Result<(), Infallible> =
            P::extra_stages(self.t, &self.y, h, k, |_, ts, ys, ks| {
                let ts = ts.lt_min(t_cap);
                let sing = model.rhs::<false, N, D>(ts, ys, &mut obs, ks);
                note(&sing, &ts, ys, &mut singular);
                Ok(())
            });
        done.unwrap_or_else(|never| match never {});
        for j in 0..W {
            if !need[j] {
                continue;
            }
            if let Some((ts, ys)) = singular[j] {
                let e = self.eval_error(j, ts, &ys);
                self.fail(j, e);
                accepted[j] = false;
                continue;
            }
            self.slots[j].as_mut().expect("an active lane").stats.nfev += P::EXTRA;
        }
    }

    /// One step attempt in every active lane.
    #[cfg_attr(not(debug_assertions), inline(always))]
    // Not forced inline in debug builds, whose inlined temporaries would overflow the stack.
    #[cfg_attr(debug_assertions, inline(never))]
    fn attempt<P: Pair>(&mut self, k: &mut Stages<D>) {
        let job = self.job;
        let mut h = F::zero();
        let mut t_new = self.t;
        for j in 0..W {
            if !self.active[j] {
                continue;
            }
            let tj = self.t.0[j];
            let s = self.slots[j].as_mut().expect("an active lane");
            if s.fresh {
                let attempts = s.stats.n_accepted + s.stats.n_rejected;
                if attempts - s.used >= s.budget {
                    // As `simulate` reports it: the run's limit.
                    let max_steps = job.opts.max_steps;
                    self.end(j, Status::TooManySteps { t: tj, max_steps });
                    continue;
                }
                s.control.begin(tj, 1.0, job.opts.max_step);
                s.fresh = false;
            }
            if let Some(st) = s.control.stalled(tj) {
                self.end(j, st);
                continue;
            }
            let (tn, hj) = s.control.trial(tj, 1.0, self.t_bound.0[j]);
            h.0[j] = hj;
            t_new.0[j] = tn;
        }
        if !self.active.iter().any(|a| *a) {
            return;
        }
        let mut obs = Obs::default();
        let mut singular: [Option<(f64, Y<D>)>; W] = [None; W];
        k[0] = self.f;
        let (model, kept) = (&self.model, &mut self.kept);
        let t_cap = self.t_cap;
        let (y_new, norm) = P::attempt(
            self.t,
            &self.y,
            h,
            k,
            &self.atol,
            self.rtol,
            |stage, ts, ys, ks| {
                let ts = ts.lt_min(t_cap);
                let sing = if stage == P::FSAL {
                    model.rhs_fsal::<N, D>(ts, ys, &mut obs, kept, ks)
                } else {
                    model.rhs::<false, N, D>(ts, ys, &mut obs, ks)
                };
                note(&sing, &ts, ys, &mut singular);
                Ok::<_, Infallible>(())
            },
        )
        .unwrap_or_else(|never| match never {});
        let f_new = k[P::FSAL];
        let mut accepted = [false; W];
        for j in 0..W {
            if !self.active[j] {
                continue;
            }
            if let Some((ts, ys)) = singular[j] {
                let e = self.eval_error(j, ts, &ys);
                self.fail(j, e);
                continue;
            }
            let s = self.slots[j].as_mut().expect("an active lane");
            s.stats.nfev += P::METHOD.stages();
            if s.control.judge(norm.0[j]) {
                s.stats.n_accepted += 1;
                s.fresh = true;
                accepted[j] = true;
            } else {
                s.stats.n_rejected += 1;
            }
        }
        // Steps that reached a segment's end: the end of the run, or a jump to restart at.
        let mut reached = [false; W];
        let mut jump = [false; W];
        for j in 0..W {
            if accepted[j] && t_new.0[j] >= self.t_bound.0[j] {
                reached[j] = true;
                let s = self.slots[j].as_ref().expect("an active lane");
                jump[j] = s.seg + 1 < s.ends.len();
            }
        }
        // Output times inside the accepted steps, from each lane's dense output. At a jump the
        // step's last derivative read the force from the left; outputs there take its new
        // value, as in `simulate`.
        let te: &[f64] = job.t_eval.as_deref().unwrap_or(&[]);
        if !te.is_empty() {
            if P::EXTRA > 0 {
                self.extra_stages::<P>(k, h, &mut accepted, &t_new);
            }
            for j in 0..W {
                if !accepted[j] {
                    continue;
                }
                let (t_old, tn, y_old) = (self.t.0[j], t_new.0[j], lane_arr(&self.y, j));
                let (y_end, f_end) = (lane(&y_new, j), lane(&f_new, j));
                let f_end = if jump[j] && self.t_cap.0[j] < f64::INFINITY {
                    None
                } else {
                    Some(f_end)
                };
                let mut dense: Option<Interp<D>> = None;
                let served = self.outputs_until(j, tn, |ti| {
                    if ti == tn {
                        return (y_end, f_end);
                    }
                    let d = dense.get_or_insert_with(|| {
                        let y_new = lane_arr(&y_new, j);
                        let (hj, row) = (h.0[j], |s: usize| lane_arr(&k[s], j));
                        P::interp(t_old, t_old + hj, hj, &y_old, &y_new, row)
                    });
                    (Y::from(d.eval(ti)), None)
                });
                if let Err(e) = served {
                    self.fail(j, e);
                    accepted[j] = false;
                }
            }
        }
        for c in 0..D {
            self.y[c].blend(&accepted, y_new[c]);
            self.f[c].blend(&accepted, f_new[c]);
        }
        self.t.blend(&accepted, t_new);
        // A lane at a jump takes its statistics' point when it restarts, with the new force.
        let mut steps: [bool; W] = std::array::from_fn(|j| accepted[j] && !jump[j]);
        if job.stats_at == StatsAt::Steps && steps.iter().any(|a| *a) {
            let err = self.attitude_errors(&mut steps, &t_new, &obs);
            for j in 0..W {
                if accepted[j] && !jump[j] && !steps[j] {
                    accepted[j] = false;
                    reached[j] = false;
                }
            }
            self.stat.push(
                &steps,
                t_new,
                &[y_new[0], y_new[1], y_new[2]],
                &obs,
                err,
                &self.free(),
                &self.energy,
                self.model.moving(),
            );
        }
        for j in 0..W {
            if accepted[j] && jump[j] {
                self.slots[j].as_mut().expect("an active lane").seg += 1;
                self.restart[j] = true;
            } else if accepted[j] && reached[j] {
                self.end(j, Status::Success);
            }
        }
    }

    /// Run the samples of `feed` through the lanes.
    #[inline(always)]
    fn run(&mut self, feed: &mut Feed<'_>) {
        match self.job.opts.method {
            Method::Rk45 => self.run_with::<Rk45>(feed),
            Method::Dop853 => self.run_with::<Dop853>(feed),
        }
    }

    /// [`Engine::run`] with the pair `P`.
    #[inline(always)]
    fn run_with<P: Pair>(&mut self, feed: &mut Feed<'_>) {
        let mut k: Stages<D> = [[F::zero(); D]; STAGE_ROWS];
        let mut attempts = 0usize;
        loop {
            if attempts % 32 == 0 && self.cancelled() {
                for j in 0..W {
                    if self.active[j] {
                        self.fail(j, CoreError::Cancelled);
                    }
                }
                // Samples never started get no result (the caller knows their indices), so
                // that a cancel costs the same whatever the batch's size.
                let skipped = feed.skip();
                if let Some(p) = self.progress {
                    p.fetch_add(skipped, Ordering::Relaxed);
                }
                return;
            }
            let mut fresh = [false; W];
            let mut drained = false;
            for j in 0..self.width {
                while !self.active[j] {
                    let Some((i, input)) = feed.next() else {
                        drained = true;
                        break;
                    };
                    fresh[j] = self.admit(i, input, j);
                }
            }
            if fresh.iter().any(|f| *f) {
                self.model.refresh(&self.active);
                // New models, and batch flags that may have changed.
                self.kept.clear();
            }
            let restart = std::mem::take(&mut self.restart);
            let begin: [bool; W] = std::array::from_fn(|j| fresh[j] || restart[j]);
            if begin.iter().any(|b| *b) {
                self.start(begin, fresh);
            }
            if !self.active.iter().any(|a| *a) {
                if drained {
                    return;
                }
                continue;
            }
            self.attempt::<P>(&mut k);
            attempts += 1;
        }
    }
}

/// Whether sample `s` can run under `job`: its state fits its model, and its atol its state
/// (the lanes run every method, motors and controller `simulate` runs).
fn admissible(s: &SampleInput, job: &Job) -> Result<()> {
    validate_initial_state(&s.model, &s.q0, &s.qd0)?;
    if s.model.ncoords() == 4 && job.opts.atol.len() != 1 && job.opts.atol.len() != 8 {
        return Err(CoreError::invalid(
            "atol",
            format!("{} values", job.opts.atol.len()),
            "a force-driven base has 8 state components: give one atol or 8",
        ));
    }
    job.opts.validate(2 * s.model.ncoords())
}

/// Run samples `indices` on the lanes, `width` at a time (W, or 1 to run them one by one):
/// the three-coordinate samples first, then those of force-driven bases (four coordinates) in
/// an engine of their own. Returns the results in index order, none for the samples a cancel
/// kept from starting; a panic marks the unfinished samples as internal errors and keeps the
/// finished ones.
pub(crate) fn run_chunk<B>(
    indices: std::ops::Range<usize>,
    build: &B,
    job: &Job,
    cancel: Option<&AtomicBool>,
    progress: Option<&AtomicUsize>,
    width: usize,
) -> Vec<SampleResult>
where
    B: Fn(usize) -> Result<SampleInput> + Sync,
{
    let all = indices.clone();
    let mut done = Vec::new();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut three = Engine::<3, 6>::new(job, cancel, progress, width);
        let mut feed = Feed::Build { indices, build };
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            run_lanes3(&mut three, &mut feed)
        }));
        done.append(&mut three.done);
        if let Err(p) = r {
            std::panic::resume_unwind(p);
        }
        let other = std::mem::take(&mut three.other);
        if !other.is_empty() {
            let mut four = Engine::<4, 8>::new(job, cancel, progress, width);
            let mut feed = Feed::Built(other.into_iter());
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                run_lanes4(&mut four, &mut feed)
            }));
            done.append(&mut four.done);
            if let Err(p) = r {
                std::panic::resume_unwind(p);
            }
        }
    }));
    if let Err(p) = outcome {
        let what = panic_text(&*p);
        let seen: std::collections::HashSet<usize> = done.iter().map(|r| r.index).collect();
        for i in all {
            if !seen.contains(&i) {
                done.push(SampleResult::empty(
                    i,
                    code::INTERNAL_ERROR,
                    format!("internal error in the Rust core ({what}); please report it"),
                ));
                if let Some(p) = progress {
                    p.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }
    done.sort_by_key(|r| r.index);
    done
}
