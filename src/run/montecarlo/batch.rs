//! A batch's types: what its samples share ([`Job`]), one sample given whole ([`SampleInput`]),
//! what it produced ([`SampleResult`], its status [`code`]s and trajectory columns), and the
//! bookkeeping the engine does on results.

use super::statistics::NSTAT;
use crate::error::{CoreError, Result};
use crate::integrate::{SolverOptions, Stats};
use crate::kernel::equations::{self as eq, Obs};
use crate::model::Model;
use crate::run::simulate::{EventDef, JointStop};
use nalgebra::SVector;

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
    /// A terminal event stopped the run (scipy's 1: a success, ended early).
    pub const EVENT: i32 = 1;
    /// The integrator stopped (step size too small, too many steps, non-finite state).
    pub const INTEGRATION_FAILED: i32 = -1;
    /// The sample's model is invalid or its mass matrix singular.
    pub const MODEL_ERROR: i32 = -2;
    /// Not run, or stopped part-way: the batch was cancelled.
    pub const NOT_RUN: i32 = -3;
    /// A bug: the core panicked on this sample.
    pub const INTERNAL_ERROR: i32 = -4;
    /// Every code by the name Python gives it (`gimbal_rs.montecarlo.STATUS`).
    pub const NAMES: [(&str, i32); 6] = [
        ("success", SUCCESS),
        ("event", EVENT),
        ("integration_failed", INTEGRATION_FAILED),
        ("model_error", MODEL_ERROR),
        ("not_run", NOT_RUN),
        ("internal_error", INTERNAL_ERROR),
    ];
}

/// The message of a sample a cancel kept from starting.
pub const NOT_RUN_MESSAGE: &str = "not run: the batch was cancelled";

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
    /// Built-in events and joint stops of every sample (as `simulate`'s `events` and
    /// `joint_stops`); a sample with either runs in `simulate`'s driver.
    pub events: Vec<EventDef>,
    pub stops: Vec<JointStop>,
}

impl Job {
    pub fn validate(&self) -> Result<()> {
        let (t0, t1) = self.t_span;
        if !t0.is_finite() || !t1.is_finite() || !(t1 > t0) {
            return Err(CoreError::invalid(
                "t_span",
                format!("({}, {})", crate::error::exact(t0), crate::error::exact(t1)),
                "needs finite t0 < t1",
            ));
        }
        if let Some(te) = &self.t_eval {
            crate::integrate::validate_t_eval(te, t0, t1)?;
        }
        if let Some(h) = self.opts.first_step.filter(|h| *h > t1 - t0) {
            return Err(CoreError::invalid(
                "first_step",
                h,
                "must not exceed the length of t_span",
            ));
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
        // One atol per state component: 6, or 8 on a force-driven base (checked per model).
        self.opts
            .validate(if self.opts.atol.len() == 8 { 8 } else { 6 })
    }
}

impl Job {
    /// The events on a model of the batch's samples, built as each sample's run builds them
    /// (`EventKind::function`: an index beyond the base's coordinates or the stops, a value
    /// out of range), so that a bad event is refused before any sample runs.
    pub fn check_events(&self, model: &Model) -> Result<()> {
        for e in &self.events {
            e.event(model, &self.stops)?;
        }
        Ok(())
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
    /// When the first event fired (None: none did, or the batch has none).
    pub t_event: Option<f64>,
    /// Impacts at joint stops, and the kinetic energy they took (J).
    pub n_impacts: usize,
    pub energy_lost: f64,
}

impl SampleResult {
    pub(crate) fn empty(index: usize, status: i32, message: String) -> Self {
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
            t_event: None,
            n_impacts: 0,
            energy_lost: 0.0,
        }
    }
}

/// The kernel's observation at one state whose accelerations `qdd` are known.
#[inline]
pub(crate) fn observe<const N: usize>(
    model: &Model,
    t: f64,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    qdd: &SVector<f64, N>,
    with_energy: bool,
) -> Obs<f64> {
    let fr = model.frames(t, q, qd);
    let (par, inertia) = model.kernel_par();
    let qdd: [f64; N] = std::array::from_fn(|i| qdd[i]);
    let qd: [f64; N] = std::array::from_fn(|i| qd[i]);
    eq::observe(par, &fr, inertia, &qd, &qdd, with_energy)
}

pub(crate) fn record_row(traj: &mut Vec<f64>, q: &[f64], qd: &[f64], o: &Obs<f64>) {
    traj.extend_from_slice(&q[..3]);
    traj.extend_from_slice(&qd[..3]);
    traj.extend_from_slice(&o.r_c[0].to_array());
    traj.extend_from_slice(&o.w_c.to_array());
    traj.extend_from_slice(&eq::in_frame(&o.r_c, &o.f_cam).to_array());
    traj.push(o.lock);
}

/// A result for sample `index` before it runs: its drawn values and initial state.
pub(crate) fn new_result(index: usize, s: &SampleInput) -> SampleResult {
    let mut res = SampleResult::empty(index, code::NOT_RUN, "not run".into());
    res.drawn = s.drawn.clone();
    for k in 0..3 {
        res.q0[k] = s.q0.get(k).copied().unwrap_or(f64::NAN);
        res.qd0[k] = s.qd0.get(k).copied().unwrap_or(f64::NAN);
    }
    res
}

/// Record the error that ended a sample (statistics and trajectory become NaN).
pub(crate) fn record_error(res: &mut SampleResult, e: CoreError, job: &Job) {
    res.status = match e {
        CoreError::Cancelled => code::NOT_RUN,
        CoreError::Integration { .. } => code::INTEGRATION_FAILED,
        _ => code::MODEL_ERROR,
    };
    // A sample a cancel stopped part-way did not run, as one it kept from starting.
    res.message = match e {
        CoreError::Cancelled => NOT_RUN_MESSAGE.to_string(),
        e => e.to_string(),
    };
    res.stats = [f64::NAN; NSTAT];
    res.trajectory.clear();
    if job.record {
        res.trajectory
            .resize(job.t_eval.as_ref().map_or(0, |t| t.len()) * NTRAJ, f64::NAN);
    }
}

/// The text of a caught panic.
pub(crate) fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown".into())
}
