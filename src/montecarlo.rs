//! Monte Carlo batches: many runs on all cores (rayon), statistics computed while integrating,
//! a cancel flag and a progress counter, and failures recorded per sample.
//!
//! A sample is either given whole (a model and an initial state: [`run_samples`]) or built
//! from `(seed, i)` by a [`Study`]: parameters, hand motion and initial angles each drawn from
//! their own counter-based random stream ([`random`]), so sample `i` is the same whatever the
//! number of samples, the chunking, the thread count or the machine. Statistics are accumulated
//! in the integrator's loop, at every accepted step (no extra evaluations: the right-hand side
//! caches what the statistics need) or at the output times; memory stays O(N) unless
//! trajectories are asked for.
//!
//! Samples run 8 at a time in SIMD lanes (`lanes`, over `lane_model`'s equations), each lane
//! with its own step size; `Control::scalar` runs them one at a time on the scalar integrator
//! instead, which force-driven bases and time-varying torques always use.

pub mod disturbance;
pub mod equilibrium;
mod lane_model;
mod lanes;
pub mod random;

use crate::base::BaseMode;
use crate::dopri5::{Dopri5, SolverOptions, Stats, Status};
use crate::error::{CoreError, Result};
use crate::model::Model;
use crate::params::Params;
use crate::profile::Profile;
use crate::simd;
use crate::simulate::validate_initial_state;
use disturbance::Disturbance;
use nalgebra::{Matrix3, SVector, Vector3};
use random::{Dist, Stream};
use rayon::prelude::*;
use std::cell::Cell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// Names of the per-sample statistics, in the order of [`SampleResult::stats`].
pub const STAT_NAMES: [&str; 11] = [
    "camera_deviation_max",
    "camera_rotation_max",
    "camera_rate_rms",
    "handle_rotation_max",
    "handle_rate_rms",
    "f_cam_peak",
    "excursion_rho",
    "excursion_phi",
    "excursion_psi",
    "lock_index_min",
    "energy_change_max",
];
pub const NSTAT: usize = STAT_NAMES.len();

/// Columns of a recorded trajectory, per output time.
pub const TRAJ_NAMES: [&str; 16] = [
    "rho",
    "phi",
    "psi",
    "rho_dot",
    "phi_dot",
    "psi_dot",
    "d_x",
    "d_y",
    "d_z",
    "w_x",
    "w_y",
    "w_z",
    "F_cam_x",
    "F_cam_y",
    "F_cam_z",
    "lock_index",
];
pub const NTRAJ: usize = TRAJ_NAMES.len();

/// Sample status codes (0 and -1 as scipy's; the rest are the batch's own).
pub mod code {
    pub const SUCCESS: i32 = 0;
    /// The integrator stopped (step size too small, too many steps, non-finite state).
    pub const INTEGRATION_FAILED: i32 = -1;
    /// The sample's model is invalid or its mass matrix singular.
    pub const MODEL_ERROR: i32 = -2;
    /// Not run, or stopped part-way: the batch was cancelled.
    pub const NOT_RUN: i32 = -3;
    /// A bug: the core panicked on this sample.
    pub const INTERNAL_ERROR: i32 = -4;
}

/// Where statistics are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatsAt {
    /// At t0 and every accepted step (free: the last stage's evaluation is reused).
    Steps,
    /// At the output times `t_eval` (dense output, one extra evaluation per point).
    OutputTimes,
}

/// What every sample of a batch shares: time span, outputs, solver.
#[derive(Debug, Clone)]
pub struct Job {
    pub t_span: (f64, f64),
    pub t_eval: Option<Vec<f64>>,
    pub stats_at: StatsAt,
    /// Record trajectories (NTRAJ columns at every `t_eval` point).
    pub record: bool,
    pub opts: SolverOptions,
}

impl Job {
    pub fn validate(&self) -> Result<()> {
        let (t0, t1) = self.t_span;
        if !t0.is_finite() || !t1.is_finite() || !(t1 > t0) {
            return Err(CoreError::invalid(
                "t_span",
                format!("({t0}, {t1})"),
                "needs finite t0 < t1",
            ));
        }
        if let Some(te) = &self.t_eval {
            crate::dopri5::validate_t_eval(te, t0, t1)?;
        }
        if (self.record || self.stats_at == StatsAt::OutputTimes)
            && self.t_eval.as_ref().is_none_or(|t| t.is_empty())
        {
            return Err(CoreError::invalid(
                "t_eval",
                "none",
                "trajectories and statistics at output times need output times t_eval",
            ));
        }
        self.opts.validate(6)
    }
}

/// One sample, fully specified.
#[derive(Debug, Clone)]
pub struct SampleInput {
    pub model: Model,
    pub q0: Vec<f64>,
    pub qd0: Vec<f64>,
    /// Drawn values to report with the result (e.g. the varied parameters).
    pub drawn: Vec<f64>,
}

/// What a sample produced.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleResult {
    pub index: usize,
    pub status: i32,
    pub message: String,
    pub t_final: f64,
    pub stats: [f64; NSTAT],
    pub solver: Stats,
    pub q0: [f64; 3],
    pub qd0: [f64; 3],
    pub drawn: Vec<f64>,
    /// `len(t_eval) * NTRAJ` values when recorded (NaN past a failure).
    pub trajectory: Vec<f64>,
}

impl SampleResult {
    fn empty(index: usize, status: i32, message: String) -> Self {
        SampleResult {
            index,
            status,
            message,
            t_final: f64::NAN,
            stats: [f64::NAN; NSTAT],
            solver: Stats::default(),
            q0: [f64::NAN; 3],
            qd0: [f64::NAN; 3],
            drawn: vec![],
            trajectory: vec![],
        }
    }
}

/// What the statistics need at one state, taken from the right-hand side's own evaluation.
#[derive(Debug, Clone, Copy)]
struct Obs {
    t: f64,
    d: V3,
    r_c: M3,
    r_h: M3,
    w_c: V3,
    w_h: V3,
    /// mc (a_c + g k), inertial.
    f_cam: V3,
    energy: f64,
}

/// The observation at one state whose accelerations `qdd` are known.
#[inline]
fn observe<const N: usize>(
    model: &Model,
    t: f64,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    qdd: &SVector<f64, N>,
    with_energy: bool,
) -> Obs {
    let k = model.kinematics(t, q, qd);
    let p = &model.params;
    let ac = k.a0[3] + k.jv[3] * qdd;
    let energy = if with_energy {
        // E = T + V; only asked for on stationary bases, where it is what a release converts.
        let masses = [p.m1, p.m2, p.m3, p.mc];
        let inertias = [&p.i2, &p.i3, &p.ic];
        let mut e = 0.0;
        for i in 0..4 {
            e += masses[i] * (0.5 * k.v[i].norm_squared() + p.g * k.p[i].z);
        }
        for b in 0..3 {
            let wb = k.r[b + 1].transpose() * k.w[b];
            e += 0.5 * wb.dot(&(inertias[b] * wb));
        }
        e
    } else {
        0.0
    };
    Obs {
        t,
        d: k.r[3].column(0).into(),
        r_c: k.r[3],
        r_h: k.r[0],
        w_c: k.w[2],
        w_h: k.base.w,
        f_cam: (ac + V3::new(0.0, 0.0, p.g)) * p.mc,
        energy,
    }
}

/// Rotation angle of `r * r0^T`, accurate near zero.
#[inline]
fn rotation_angle(r: &M3, r0: &M3) -> f64 {
    let m = r * r0.transpose();
    let s = V3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
    .norm()
        * 0.5;
    let c = 0.5 * (m.trace() - 1.0);
    s.atan2(c)
}

/// Running statistics of one sample.
struct Acc {
    n: usize,
    t_first: f64,
    t_prev: f64,
    wc2_prev: f64,
    wh2_prev: f64,
    int_wc2: f64,
    int_wh2: f64,
    d0: V3,
    r_c0: M3,
    r_h0: M3,
    q0: [f64; 3],
    e0: f64,
    out: [f64; NSTAT],
}

impl Acc {
    fn new() -> Self {
        Acc {
            n: 0,
            t_first: 0.0,
            t_prev: 0.0,
            wc2_prev: 0.0,
            wh2_prev: 0.0,
            int_wc2: 0.0,
            int_wh2: 0.0,
            d0: V3::zeros(),
            r_c0: M3::identity(),
            r_h0: M3::identity(),
            q0: [0.0; 3],
            e0: 0.0,
            out: [0.0; NSTAT],
        }
    }

    #[inline]
    fn push(&mut self, q: &[f64], o: &Obs) {
        let wc2 = o.w_c.norm_squared();
        let wh2 = o.w_h.norm_squared();
        if self.n == 0 {
            self.t_first = o.t;
            self.d0 = o.d;
            self.r_c0 = o.r_c;
            self.r_h0 = o.r_h;
            self.q0 = [q[0], q[1], q[2]];
            self.e0 = o.energy;
            self.out = [0.0; NSTAT];
            self.out[9] = f64::INFINITY;
        } else {
            let dt = o.t - self.t_prev;
            self.int_wc2 += 0.5 * (wc2 + self.wc2_prev) * dt;
            self.int_wh2 += 0.5 * (wh2 + self.wh2_prev) * dt;
        }
        let s = &mut self.out;
        let dev = o.d.cross(&self.d0).norm().atan2(o.d.dot(&self.d0));
        s[0] = s[0].max(dev);
        s[1] = s[1].max(rotation_angle(&o.r_c, &self.r_c0));
        s[3] = s[3].max(rotation_angle(&o.r_h, &self.r_h0));
        s[5] = s[5].max(o.f_cam.norm());
        for k in 0..3 {
            s[6 + k] = s[6 + k].max((q[k] - self.q0[k]).abs());
        }
        s[9] = s[9].min(q[1].sin().abs());
        s[10] = s[10].max((o.energy - self.e0).abs());
        self.t_prev = o.t;
        self.wc2_prev = wc2;
        self.wh2_prev = wh2;
        self.n += 1;
    }

    fn finish(mut self) -> [f64; NSTAT] {
        let span = self.t_prev - self.t_first;
        if span > 0.0 {
            self.out[2] = (self.int_wc2 / span).sqrt();
            self.out[4] = (self.int_wh2 / span).sqrt();
        } else {
            self.out[2] = self.wc2_prev.sqrt();
            self.out[4] = self.wh2_prev.sqrt();
        }
        self.out
    }
}

fn record_row<const N: usize>(traj: &mut Vec<f64>, q: &[f64], qd: &[f64], o: &Obs) {
    traj.extend_from_slice(&q[..3]);
    traj.extend_from_slice(&qd[..3]);
    traj.extend_from_slice(o.d.as_slice());
    traj.extend_from_slice(o.w_c.as_slice());
    traj.extend_from_slice((o.r_c.transpose() * o.f_cam).as_slice());
    traj.push(q[1].sin().abs());
}

/// Integrate one sample and accumulate its statistics.
fn integrate<const N: usize, const D: usize>(
    s: &SampleInput,
    job: &Job,
    cancel: Option<&AtomicBool>,
    res: &mut SampleResult,
) -> Result<()> {
    let model = &s.model;
    let (t0, t1) = job.t_span;
    if let Some(tb) = model.breakpoints(t0, t1).first() {
        // This loop keeps statistics step by step and does not restart at jumps the way
        // `simulate` does; refuse rather than risk stepping over a short pulse.
        return Err(CoreError::invalid(
            "force or torque profile",
            format!("a jump at t = {tb}"),
            "Monte Carlo runs need continuous forces and torques; use smooth_step instead of \
             step or pulse (or gimbal_rs.simulate, which restarts at jumps)",
        ));
    }
    let with_energy = model.base.is_stationary();
    let mut y0 = SVector::<f64, D>::zeros();
    y0.as_mut_slice()[..N].copy_from_slice(&s.q0);
    y0.as_mut_slice()[N..].copy_from_slice(&s.qd0);
    let split = |y: &SVector<f64, D>| -> (SVector<f64, N>, SVector<f64, N>) {
        (
            SVector::<f64, N>::from_column_slice(&y.as_slice()[..N]),
            SVector::<f64, N>::from_column_slice(&y.as_slice()[N..]),
        )
    };
    // The last evaluation's (t, q''): after an accepted step it is the FSAL stage at the new
    // state, so the statistics need one kinematics pass per step and no extra solve.
    let cache: Cell<(f64, SVector<f64, N>)> = Cell::new((f64::NAN, SVector::zeros()));
    let rhs = |t: f64, y: &SVector<f64, D>| -> Result<SVector<f64, D>> {
        let (q, qd) = split(y);
        let qdd = model.accel(t, &q, &qd)?;
        cache.set((t, qdd));
        let mut out = SVector::<f64, D>::zeros();
        out.as_mut_slice()[..N].copy_from_slice(qd.as_slice());
        out.as_mut_slice()[N..].copy_from_slice(qdd.as_slice());
        Ok(out)
    };
    let te: &[f64] = job.t_eval.as_deref().unwrap_or(&[]);
    let mut acc = Acc::new();
    let mut traj: Vec<f64> = Vec::new();
    if job.record {
        traj.reserve_exact(te.len() * NTRAJ);
    }
    let observe_at = |t: f64, y: &SVector<f64, D>| -> Result<Obs> {
        let (q, qd) = split(y);
        let qdd = model.accel(t, &q, &qd)?;
        Ok(observe::<N>(model, t, &q, &qd, &qdd, with_energy))
    };
    // Output times at t0.
    let mut next = 0usize;
    let o0 = observe_at(t0, &y0)?;
    if job.stats_at == StatsAt::Steps {
        acc.push(y0.as_slice(), &o0);
    }
    while next < te.len() && te[next] == t0 {
        if job.stats_at == StatsAt::OutputTimes {
            acc.push(y0.as_slice(), &o0);
        }
        if job.record {
            record_row::<N>(&mut traj, &y0.as_slice()[..N], &y0.as_slice()[N..], &o0);
        }
        next += 1;
    }
    let mut solver = Dopri5::new(rhs, t0, y0, t1, &job.opts)?;
    let mut attempts = 0usize;
    let mut status = Status::Success;
    let mut checks = 0usize;
    while !solver.finished() {
        if attempts >= job.opts.max_steps {
            status = Status::TooManySteps {
                t: solver.t,
                max_steps: job.opts.max_steps,
            };
            break;
        }
        if let Some(flag) = cancel {
            checks += 1;
            if checks % 32 == 0 && flag.load(Ordering::Relaxed) {
                return Err(CoreError::Cancelled);
            }
        }
        let before = solver.stats.n_accepted + solver.stats.n_rejected;
        let outcome = solver.step()?;
        attempts += solver.stats.n_accepted + solver.stats.n_rejected - before;
        let dense = match outcome {
            Ok(d) => d,
            Err(st) => {
                status = st;
                break;
            }
        };
        let y = solver.y;
        if job.stats_at == StatsAt::Steps {
            let (tc, qdd) = cache.get();
            let o = if tc == solver.t {
                let (q, qd) = split(&y);
                observe::<N>(model, tc, &q, &qd, &qdd, with_energy)
            } else {
                observe_at(solver.t, &y)?
            };
            acc.push(y.as_slice(), &o);
        }
        while next < te.len() && te[next] <= dense.t {
            let ti = te[next];
            let yi = if ti == dense.t { y } else { dense.eval(ti) };
            let o = observe_at(ti, &yi)?;
            if job.stats_at == StatsAt::OutputTimes {
                acc.push(yi.as_slice(), &o);
            }
            if job.record {
                record_row::<N>(&mut traj, &yi.as_slice()[..N], &yi.as_slice()[N..], &o);
            }
            next += 1;
        }
    }
    if job.record {
        traj.resize(te.len() * NTRAJ, f64::NAN);
    }
    res.t_final = solver.t;
    res.solver = solver.stats;
    res.stats = acc.finish();
    res.trajectory = traj;
    res.status = status.code();
    res.message = status.message();
    Ok(())
}

/// A result for sample `index` before it runs: its drawn values and initial state.
fn new_result(index: usize, s: &SampleInput) -> SampleResult {
    let mut res = SampleResult::empty(index, code::NOT_RUN, "not run".into());
    res.drawn = s.drawn.clone();
    for k in 0..3 {
        res.q0[k] = s.q0.get(k).copied().unwrap_or(f64::NAN);
        res.qd0[k] = s.qd0.get(k).copied().unwrap_or(f64::NAN);
    }
    res
}

/// Record the error that ended a sample (statistics and trajectory become NaN).
fn record_error(res: &mut SampleResult, e: CoreError, job: &Job) {
    res.status = match e {
        CoreError::Cancelled => code::NOT_RUN,
        CoreError::Integration { .. } => code::INTEGRATION_FAILED,
        _ => code::MODEL_ERROR,
    };
    res.message = e.to_string();
    res.stats = [f64::NAN; NSTAT];
    res.trajectory.clear();
    if job.record {
        res.trajectory
            .resize(job.t_eval.as_ref().map_or(0, |t| t.len()) * NTRAJ, f64::NAN);
    }
}

/// One sample on the scalar path (models the lanes do not cover, and the reference for them).
fn run_one(index: usize, s: &SampleInput, job: &Job, cancel: Option<&AtomicBool>) -> SampleResult {
    let mut res = new_result(index, s);
    let out =
        validate_initial_state(&s.model, &s.q0, &s.qd0).and_then(|_| match s.model.ncoords() {
            3 => integrate::<3, 6>(s, job, cancel, &mut res),
            _ => integrate::<4, 8>(s, job, cancel, &mut res),
        });
    if let Err(e) = out {
        record_error(&mut res, e, job);
    }
    res
}

/// The text of a caught panic.
fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown".into())
}

/// Shared controls of a batch: thread count, cancel flag, progress counter.
#[derive(Default, Clone, Copy)]
pub struct Control<'a> {
    /// Rayon threads; `None` uses the global pool (all cores).
    pub threads: Option<usize>,
    pub cancel: Option<&'a AtomicBool>,
    /// Incremented once per finished (or failed, or skipped) sample.
    pub progress: Option<&'a AtomicUsize>,
    /// Run every sample alone on the scalar integrator instead of in SIMD lanes (for
    /// comparisons; the lanes are the default and cover every model the scalar path does
    /// except force-driven bases and time-varying torques, which run scalar either way).
    pub scalar: bool,
}

/// Run samples `indices`, each built by `build(i)`, in parallel. A sample that fails to build
/// or to integrate is recorded with its status and message; the others go on. After a cancel,
/// the remaining samples come back as `code::NOT_RUN`.
pub fn run_indexed<B>(
    indices: std::ops::Range<usize>,
    build: B,
    job: &Job,
    ctl: Control<'_>,
) -> Result<Vec<SampleResult>>
where
    B: Fn(usize) -> Result<SampleInput> + Sync,
{
    job.validate()?;
    let build = &build;
    let scalar_one = |i: usize| {
        let res = if ctl.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            SampleResult::empty(i, code::NOT_RUN, "not run: the batch was cancelled".into())
        } else {
            catch_unwind(AssertUnwindSafe(|| match build(i) {
                Ok(s) => run_one(i, &s, job, ctl.cancel),
                Err(e) => SampleResult::empty(i, code::MODEL_ERROR, e.to_string()),
            }))
            .unwrap_or_else(|p| {
                SampleResult::empty(
                    i,
                    code::INTERNAL_ERROR,
                    format!(
                        "internal error in the Rust core ({}); please report it",
                        panic_text(&*p)
                    ),
                )
            })
        };
        if let Some(p) = ctl.progress {
            p.fetch_add(1, Ordering::Relaxed);
        }
        res
    };
    let work = || {
        if ctl.scalar {
            return indices
                .clone()
                .into_par_iter()
                .with_min_len(1)
                .map(scalar_one)
                .collect::<Vec<_>>();
        }
        // Chunks of samples for the lanes: small enough to spread over the threads, large
        // enough that lanes rarely idle while a chunk drains. Results do not depend on it.
        let n = indices.len();
        let threads = rayon::current_num_threads().max(1);
        let chunk = (n / (threads * 2)).clamp(simd::W, 1024);
        let starts: Vec<usize> = indices.clone().step_by(chunk).collect();
        starts
            .into_par_iter()
            .with_min_len(1)
            .flat_map_iter(|a| {
                let b = (a + chunk).min(indices.end);
                lanes::run_chunk(a..b, build, job, ctl.cancel, ctl.progress)
            })
            .collect::<Vec<_>>()
    };
    match ctl.threads {
        None => Ok(work()),
        Some(n) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n.max(1))
                .build()
                .map_err(|e| CoreError::invalid("threads", n, e.to_string()))?;
            Ok(pool.install(work))
        }
    }
}

/// Run fully specified samples.
pub fn run_samples(
    samples: &[SampleInput],
    job: &Job,
    ctl: Control<'_>,
) -> Result<Vec<SampleResult>> {
    run_indexed(0..samples.len(), |i| Ok(samples[i].clone()), job, ctl)
}

/// How a sample's initial state is made.
#[derive(Debug, Clone, PartialEq)]
pub struct Initial {
    /// Start at the static equilibrium for the base's pose at t0 (found from `guess`), plus
    /// the drawn `q` offsets; otherwise `q` are the angles themselves.
    pub equilibrium: bool,
    pub guess: [f64; 3],
    pub q: [Dist; 3],
    pub qd: [Dist; 3],
}

impl Default for Initial {
    fn default() -> Self {
        Initial {
            equilibrium: true,
            guess: [0.0; 3],
            q: std::array::from_fn(|_| Dist::Fixed(0.0)),
            qd: std::array::from_fn(|_| Dist::Fixed(0.0)),
        }
    }
}

/// One uncertain parameter: its index in the flat layout (`PARAM_LAYOUT`), stream key, law.
#[derive(Debug, Clone, PartialEq)]
pub struct Varied {
    pub index: usize,
    pub key: u64,
    pub dist: Dist,
}

/// A study: everything that turns `(seed, i)` into a sample.
#[derive(Debug, Clone)]
pub struct Study {
    /// The nominal parameters, flat (`Params::to_vec`).
    pub params: Vec<f64>,
    pub vary: Vec<Varied>,
    pub disturbance: Disturbance,
    pub initial: Initial,
}

/// Stream keys of the initial angles and rates.
const INITIAL_KEYS: [&str; 6] = [
    "initial.rho",
    "initial.phi",
    "initial.psi",
    "initial.rho_dot",
    "initial.phi_dot",
    "initial.psi_dot",
];

impl Study {
    pub fn validate(&self) -> Result<()> {
        Params::from_slice(&self.params)?;
        for v in &self.vary {
            if v.index >= self.params.len() {
                return Err(CoreError::invalid(
                    "varied parameter index",
                    v.index,
                    format!("the layout has {} entries", self.params.len()),
                ));
            }
        }
        self.disturbance.validate()
    }

    /// Sample `i` of the study drawn with `seed`.
    pub fn sample(&self, seed: u64, i: usize) -> Result<SampleInput> {
        let ii = i as u64;
        let mut flat = self.params.clone();
        let mut drawn = Vec::with_capacity(self.vary.len());
        for v in &self.vary {
            let x = v.dist.sample(&mut Stream::new(seed, v.key, ii));
            flat[v.index] = x;
            drawn.push(x);
        }
        let params = Params::from_slice(&flat)?;
        let channels = Box::new(self.disturbance.channels(seed, ii));
        let model = Model::new(params, BaseMode::Prescribed { channels }, None)?;
        let draw = |k: usize, d: &Dist| {
            d.sample(&mut Stream::new(seed, random::key_of(INITIAL_KEYS[k]), ii))
        };
        let mut q0: Vec<f64> = (0..3).map(|k| draw(k, &self.initial.q[k])).collect();
        let qd0: Vec<f64> = (0..3).map(|k| draw(3 + k, &self.initial.qd[k])).collect();
        if self.initial.equilibrium {
            let e = equilibrium::equilibrium(&model, 0.0, self.initial.guess)?;
            for k in 0..3 {
                q0[k] += e.q[k];
            }
        }
        Ok(SampleInput {
            model,
            q0,
            qd0,
            drawn,
        })
    }
}

/// Run samples `indices` of `study` (t_span must start at 0: the motion is drawn from t = 0).
pub fn run_study(
    study: &Study,
    seed: u64,
    indices: std::ops::Range<usize>,
    job: &Job,
    ctl: Control<'_>,
) -> Result<Vec<SampleResult>> {
    study.validate()?;
    run_indexed(indices, |i| study.sample(seed, i), job, ctl)
}

/// Convenience for tests and benches: the default hand shake's components.
pub fn default_components() -> Vec<disturbance::Component> {
    use disturbance::{Component, Freq, Quantity};
    let g = 9.81;
    let deg = std::f64::consts::PI / 180.0;
    let comp =
        |name: &str, channels: Vec<usize>, freq: Freq, amplitude: Dist, quantity| Component {
            key: random::key_of(&format!("disturbance.{name}")),
            name: name.into(),
            channels,
            freq,
            amplitude,
            quantity,
        };
    vec![
        comp(
            "tremor",
            vec![0, 1, 2],
            Freq::Band {
                low: 6.0,
                high: 12.0,
                terms: 3,
            },
            Dist::Triangular {
                low: 0.0015 * g,
                mode: 0.01 * g,
                high: 0.035 * g,
            },
            Quantity::Acceleration,
        ),
        comp(
            "hold",
            vec![3, 4, 5],
            Freq::Band {
                low: 2.0,
                high: 4.0,
                terms: 3,
            },
            Dist::Uniform {
                low: 0.1 * deg,
                high: 0.5 * deg,
            },
            Quantity::Displacement,
        ),
        comp(
            "walking",
            vec![2],
            Freq::Harmonics {
                fundamental: Dist::Uniform {
                    low: 1.7,
                    high: 2.2,
                },
                multiples: vec![(1.0, 1.0), (2.0, 0.25), (3.0, 0.1)],
            },
            Dist::Uniform {
                low: 0.01,
                high: 0.025,
            },
            Quantity::Displacement,
        ),
        comp(
            "rotation",
            vec![3, 4, 5],
            Freq::Band {
                low: 0.1,
                high: 1.0,
                terms: 2,
            },
            Dist::Uniform {
                low: 1.0 * deg,
                high: 4.0 * deg,
            },
            Quantity::Displacement,
        ),
    ]
}

/// `Profile` re-export for building recorded channels in tests.
pub type ChannelProfile = Profile;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::simulate;

    fn job(record: bool, stats_at: StatsAt) -> Job {
        Job {
            t_span: (0.0, 1.0),
            t_eval: Some((0..=100).map(|k| k as f64 * 0.01).collect()),
            stats_at,
            record,
            opts: SolverOptions::default(),
        }
    }

    fn study(params: Params) -> Study {
        let mut p = params;
        p.damping = Vector3::new(0.01, 0.01, 0.01);
        Study {
            params: p.to_vec(),
            vary: vec![Varied {
                index: 3,
                key: random::key_of("params.mc"),
                dist: Dist::Normal {
                    mean: 0.8,
                    sd: 0.05,
                },
            }],
            disturbance: Disturbance {
                components: default_components(),
                recorded: None,
            },
            initial: Initial::default(),
        }
    }

    #[test]
    fn samples_depend_only_on_seed_and_index() {
        let st = study(Params::balanced());
        let j = job(false, StatsAt::Steps);
        let all = run_study(
            &st,
            5,
            0..6,
            &j,
            Control {
                threads: Some(2),
                ..Default::default()
            },
        )
        .unwrap();
        let one = run_study(
            &st,
            5,
            4..5,
            &j,
            Control {
                threads: Some(1),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(all[4], one[0]);
        assert!(all.iter().all(|r| r.status == 0), "{:?}", all[0].message);
        let other = run_study(&st, 6, 4..5, &j, Control::default()).unwrap();
        assert_ne!(other[0].stats, one[0].stats);
    }

    #[test]
    fn statistics_match_a_recomputation_from_the_trajectory() {
        let st = study(Params::default());
        let j = job(true, StatsAt::OutputTimes);
        let r = &run_study(&st, 1, 0..1, &j, Control::default()).unwrap()[0];
        assert_eq!(r.status, 0, "{}", r.message);
        let te = j.t_eval.as_ref().unwrap();
        let s = st.sample(1, 0).unwrap();
        let tr = simulate(&s.model, &s.q0, &s.qd0, j.t_span, Some(te), &j.opts, None).unwrap();
        let n = te.len();
        let traj = &r.trajectory;
        for k in 0..n {
            for c in 0..3 {
                assert!((traj[k * NTRAJ + c] - tr.q[k * 3 + c]).abs() < 1e-12);
                assert!((traj[k * NTRAJ + 6 + c] - tr.d[k * 3 + c]).abs() < 1e-12);
                assert!((traj[k * NTRAJ + 12 + c] - tr.f_cam[k * 3 + c]).abs() < 1e-9);
            }
        }
        let dev = (0..n)
            .map(|k| {
                let d = V3::from_column_slice(&tr.d[k * 3..k * 3 + 3]);
                let d0 = V3::from_column_slice(&tr.d[0..3]);
                d.dot(&d0).clamp(-1.0, 1.0).acos()
            })
            .fold(0.0, f64::max);
        assert!((dev - r.stats[0]).abs() < 1e-7, "{dev} vs {}", r.stats[0]);
        let fpk = (0..n)
            .map(|k| V3::from_column_slice(&tr.f_cam[k * 3..k * 3 + 3]).norm())
            .fold(0.0, f64::max);
        assert!((fpk - r.stats[5]).abs() < 1e-9);
        let lock = (0..n)
            .map(|k| tr.lock_index[k])
            .fold(f64::INFINITY, f64::min);
        // The lanes and `simulate` differ in the last bits (their sines differ by an ulp).
        assert!((lock - r.stats[9]).abs() < 1e-11);
        assert_eq!(r.solver, tr.stats);
    }

    #[test]
    fn a_singular_sample_is_recorded_and_the_others_go_on() {
        let mut st = study(Params::default());
        // Point-mass camera on the psi axis in half of the samples.
        st.params[12] = 0.0;
        st.params[14] = st.params[7];
        st.params[6] = st.params[4];
        st.vary = vec![Varied {
            index: 12,
            key: 1,
            dist: Dist::Choice(vec![0.0, 0.04]),
        }];
        let r = run_study(
            &st,
            3,
            0..8,
            &job(false, StatsAt::Steps),
            Control::default(),
        )
        .unwrap();
        let bad: Vec<_> = r.iter().filter(|r| r.status == code::MODEL_ERROR).collect();
        let good: Vec<_> = r.iter().filter(|r| r.status == 0).collect();
        assert!(!bad.is_empty() && !good.is_empty(), "{r:?}");
        assert!(bad
            .iter()
            .all(|r| r.drawn[0] == 0.0 && r.message.contains("psi")));
        assert!(good
            .iter()
            .all(|r| r.drawn[0] == 0.04 && r.stats[0].is_finite()));
    }

    #[test]
    fn cancel_stops_the_batch_and_keeps_what_finished() {
        let st = study(Params::balanced());
        let j = job(false, StatsAt::Steps);
        let full = run_study(&st, 2, 0..24, &j, Control::default()).unwrap();
        for scalar in [false, true] {
            let cancel = AtomicBool::new(false);
            let progress = AtomicUsize::new(0);
            // Cancel when sample 12 is built: samples still running or not started stop.
            let build = |i: usize| {
                if i == 12 {
                    cancel.store(true, Ordering::Relaxed);
                }
                st.sample(2, i)
            };
            let ctl = Control {
                threads: Some(1),
                cancel: Some(&cancel),
                progress: Some(&progress),
                scalar,
            };
            let r = run_indexed(0..24, build, &j, ctl).unwrap();
            let codes: Vec<i32> = r.iter().map(|r| r.status).collect();
            assert!(
                codes.iter().all(|c| *c == 0 || *c == code::NOT_RUN),
                "{codes:?}"
            );
            let kept = codes.iter().filter(|c| **c == 0).count();
            assert!((8..24).contains(&kept), "scalar {scalar}: {codes:?}");
            assert!(codes[12..].iter().all(|c| *c == code::NOT_RUN), "{codes:?}");
            assert_eq!(progress.load(Ordering::Relaxed), 24);
            for (a, b) in r.iter().zip(&full) {
                if a.status == 0 && !scalar {
                    assert_eq!(a, b);
                }
            }
        }
    }

    #[test]
    fn released_unbalanced_gimbal_converts_potential_energy() {
        // A given sample: held off its rest pose, undamped, fixed base: E is conserved.
        let model = Model::new(Params::default(), BaseMode::Fixed { theta: 0.0 }, None).unwrap();
        let s = SampleInput {
            model,
            q0: vec![0.3, 0.5, 0.2],
            qd0: vec![0.0; 3],
            drawn: vec![],
        };
        let mut j = job(false, StatsAt::Steps);
        j.opts.rtol = 1e-9;
        j.opts.atol = vec![1e-12];
        let r = &run_samples(&[s], &j, Control::default()).unwrap()[0];
        assert_eq!(r.status, 0);
        assert!(r.stats[10] < 1e-6, "energy change {}", r.stats[10]);
        assert!(r.stats[7] > 0.1, "it moves: {:?}", r.stats);
    }
}
