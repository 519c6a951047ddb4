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
//! Samples run 8 at a time in SIMD lanes (`lanes`, over the kernel's equations and step
//! controller, the ones `simulate` runs: a sample's numbers are those of `simulate`, bit for
//! bit), each lane with its own step size; `Control::scalar` runs them one at a time in the
//! same engine, for comparisons.

pub mod disturbance;
pub mod equilibrium;
mod lane_model;
mod lanes;
pub mod random;
mod statistics;

use crate::base::BaseMode;
use crate::dopri5::{SolverOptions, Stats};
use crate::error::{CoreError, Result};
use crate::kernel::equations::{self as eq, Obs};
use crate::model::Model;
use crate::params::Params;
use crate::profile::Profile;
use crate::simd;
use disturbance::Disturbance;
use nalgebra::SVector;
use random::{Dist, Stream};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicUsize};

pub use statistics::{JITTER_TAU, NSTAT, STAT_NAMES};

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
        // One atol per state component: 6, or 8 on a force-driven base (checked per model).
        self.opts
            .validate(if self.opts.atol.len() == 8 { 8 } else { 6 })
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

/// The kernel's observation at one state whose accelerations `qdd` are known.
#[inline]
fn observe<const N: usize>(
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
    eq::observe(par, &fr, inertia, &qdd, with_energy)
}

fn record_row(traj: &mut Vec<f64>, q: &[f64], qd: &[f64], o: &Obs<f64>) {
    traj.extend_from_slice(&q[..3]);
    traj.extend_from_slice(&qd[..3]);
    traj.extend_from_slice(&o.r_c[0].to_array());
    traj.extend_from_slice(&o.w_c.to_array());
    traj.extend_from_slice(&eq::in_frame(&o.r_c, &o.f_cam).to_array());
    traj.push(o.lock);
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
    /// Run the samples one at a time (one lane of the same engine) instead of `simd::W`
    /// side by side: the same numbers, for speed comparisons.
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
    let work = || {
        // Chunks of samples for the lanes: small enough to spread over the threads, large
        // enough that lanes rarely idle while a chunk drains. Results do not depend on it.
        let n = indices.len();
        let threads = rayon::current_num_threads().max(1);
        let (chunk, width) = if ctl.scalar {
            (1, 1)
        } else {
            ((n / (threads * 2)).clamp(simd::W, 1024), simd::W)
        };
        let starts: Vec<usize> = indices.clone().step_by(chunk).collect();
        starts
            .into_par_iter()
            .with_min_len(1)
            .flat_map_iter(|a| {
                let b = (a + chunk).min(indices.end);
                lanes::run_chunk(a..b, build, job, ctl.cancel, ctl.progress, width)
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
    use nalgebra::Vector3;
    use std::sync::atomic::Ordering;
    type V3 = Vector3<f64>;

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
        // One kernel: the lanes read the lock index `simulate` reports, to the bit.
        assert_eq!(lock, r.stats[9]);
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
