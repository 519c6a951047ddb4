//! Monte Carlo samples stepped side by side: `W` samples in the SIMD lanes of one Dormand-Prince
//! integrator, each with its own time, step size and step-size history, and a lane refilled
//! with the next sample the moment its sample ends. Each lane follows scipy's RK45 step-size
//! control exactly as [`crate::dopri5::Dopri5`] does for one sample (initial step, error norm,
//! safety factor, the no-growth rule after a rejection, minimum step, step cap), so a lane's
//! accepted and rejected step counts are those of the scalar integrator on the same equations.
//!
//! A lane's arithmetic never mixes with another lane's, so sample `i`'s result depends only on
//! its own inputs: not on which samples share the vector, the chunking, the thread count, or
//! (no fused multiply-adds, see [`crate::simd`]) the instruction set.
//!
//! Statistics at every step are accumulated across the lanes from the FSAL evaluation. Output
//! times (`t_eval`: trajectories, statistics at output times) are served per lane from the
//! step's dense output and the scalar model.

use super::lane_model::{self, LaneModel, Obs};
use super::{
    code, observe, record_error, record_row, Acc, Job, SampleInput, SampleResult, StatsAt, NSTAT,
    NTRAJ,
};
use crate::dopri5::{
    tableau, DenseStep, Stats, Status, ERROR_EXPONENT, MAX_FACTOR, MIN_FACTOR, MIN_RTOL, SAFETY,
};
use crate::error::{CoreError, Result};
use crate::simd::{F, V, W};
use crate::simulate::validate_initial_state;
use nalgebra::SVector;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

type Y = SVector<f64, 6>;
/// How sample `i` is made.
type Build<'b> = dyn Fn(usize) -> Result<SampleInput> + Sync + 'b;

crate::lane_dispatch! {
    /// `Engine::run`, compiled for the vector unit at hand.
    fn run_lanes(engine: &mut Engine<'_>, indices: &mut std::ops::Range<usize>, build: &Build<'_>) {
        engine.run(indices, build)
    }
}

/// Running statistics of the lanes (the lane form of `montecarlo::Acc`). The largest angles
/// are tracked by their (sin, cos) pair with the smallest cos/hypot, and turned into angles
/// once at the end.
#[derive(Clone, Copy, Default)]
struct Stat {
    t_first: F,
    t_prev: F,
    wc2_prev: F,
    wh2_prev: F,
    int_wc2: F,
    int_wh2: F,
    d0: V,
    r_c0: [V; 3],
    r_h0: [V; 3],
    q0: [F; 3],
    e0: F,
    /// (key, sin, cos) of the largest camera deviation, camera rotation, handle rotation.
    best: [(F, F, F); 3],
    f_cam: F,
    excursion: [F; 3],
    lock: F,
    energy: F,
}

/// (sin, cos) of the rotation `r r0^T` from the columns of both.
#[inline(always)]
fn rotation_sc(r: &[V; 3], r0: &[V; 3]) -> (F, F) {
    let skew = r0[0].cross(&r[0]) + r0[1].cross(&r[1]) + r0[2].cross(&r[2]);
    let tr = r[0].dot(&r0[0]) + r[1].dot(&r0[1]) + r[2].dot(&r0[2]);
    (skew.norm_squared().sqrt() * 0.5, (tr - 1.0) * 0.5)
}

impl Stat {
    /// Start the lanes in `mask` at the observation `o` of state `y` at time `t`.
    #[inline(always)]
    fn start(&mut self, mask: &[bool; W], t: F, y: &[F; 6], o: &Obs) {
        let mut s = *self;
        s.t_first = t;
        s.t_prev = t;
        s.wc2_prev = F::zero();
        s.wh2_prev = F::zero();
        s.int_wc2 = F::zero();
        s.int_wh2 = F::zero();
        s.d0 = o.r_c[0];
        s.r_c0 = o.r_c;
        s.r_h0 = o.r_h;
        s.q0 = [y[0], y[1], y[2]];
        s.e0 = o.energy;
        s.best = [(F::splat(f64::INFINITY), F::zero(), F::splat(1.0)); 3];
        s.f_cam = F::zero();
        s.excursion = [F::zero(); 3];
        s.lock = F::splat(f64::INFINITY);
        s.energy = F::zero();
        self.take(mask, &s);
    }

    /// Lanes in `mask` take `s`'s values.
    #[inline(always)]
    fn take(&mut self, mask: &[bool; W], s: &Stat) {
        let d = self;
        for (a, b) in [
            (&mut d.t_first, s.t_first),
            (&mut d.t_prev, s.t_prev),
            (&mut d.wc2_prev, s.wc2_prev),
            (&mut d.wh2_prev, s.wh2_prev),
            (&mut d.int_wc2, s.int_wc2),
            (&mut d.int_wh2, s.int_wh2),
            (&mut d.e0, s.e0),
            (&mut d.f_cam, s.f_cam),
            (&mut d.lock, s.lock),
            (&mut d.energy, s.energy),
        ] {
            a.blend(mask, b);
        }
        d.d0.blend(mask, &s.d0);
        for k in 0..3 {
            d.r_c0[k].blend(mask, &s.r_c0[k]);
            d.r_h0[k].blend(mask, &s.r_h0[k]);
            d.q0[k].blend(mask, s.q0[k]);
            d.excursion[k].blend(mask, s.excursion[k]);
            d.best[k].0.blend(mask, s.best[k].0);
            d.best[k].1.blend(mask, s.best[k].1);
            d.best[k].2.blend(mask, s.best[k].2);
        }
    }

    /// Add the observation `o` of state `y` at `t` to the lanes in `mask`.
    #[inline(always)]
    fn push(
        &mut self,
        mask: &[bool; W],
        t: F,
        y: &[F; 6],
        o: &Obs,
        energy: &[bool; W],
        moving: bool,
    ) {
        let mut s = *self;
        let wc2 = o.w_c.norm_squared();
        let wh2 = o.w_h.norm_squared();
        let dt = t - s.t_prev;
        s.int_wc2 += 0.5 * (wc2 + s.wc2_prev) * dt;
        s.int_wh2 += 0.5 * (wh2 + s.wh2_prev) * dt;
        let d = o.r_c[0];
        let dev = (d.cross(&s.d0).norm_squared().sqrt(), d.dot(&s.d0));
        let rc = rotation_sc(&o.r_c, &s.r_c0);
        // A base that stands still in every lane has not turned (exactly: r_h = r_h0).
        let rh = if moving {
            rotation_sc(&o.r_h, &s.r_h0)
        } else {
            (F::zero(), F::splat(1.0))
        };
        for (k, (sn, cs)) in [dev, rc, rh].into_iter().enumerate() {
            let key = cs / (sn * sn + cs * cs).sqrt();
            for j in 0..W {
                if key.0[j] < s.best[k].0 .0[j] {
                    s.best[k].0 .0[j] = key.0[j];
                    s.best[k].1 .0[j] = sn.0[j];
                    s.best[k].2 .0[j] = cs.0[j];
                }
            }
        }
        s.f_cam = s.f_cam.gt_max(o.f_cam.norm_squared().sqrt());
        for k in 0..3 {
            s.excursion[k] = s.excursion[k].gt_max((y[k] - s.q0[k]).abs());
        }
        s.lock = s.lock.lt_min(o.lock);
        let mut de = (o.energy - s.e0).abs();
        for j in 0..W {
            if !energy[j] {
                de.0[j] = 0.0;
            }
        }
        s.energy = s.energy.gt_max(de);
        s.t_prev = t;
        s.wc2_prev = wc2;
        s.wh2_prev = wh2;
        self.take(mask, &s);
    }

    /// Lane `j`'s statistics, in `STAT_NAMES` order.
    fn finish(&self, j: usize) -> [f64; NSTAT] {
        let l = |f: &F| f.0[j];
        let angle = |k: usize| l(&self.best[k].1).atan2(l(&self.best[k].2));
        let span = l(&self.t_prev) - l(&self.t_first);
        let rms = |int: &F, prev: &F| {
            if span > 0.0 {
                (l(int) / span).sqrt()
            } else {
                l(prev).sqrt()
            }
        };
        [
            angle(0),
            angle(1),
            rms(&self.int_wc2, &self.wc2_prev),
            angle(2),
            rms(&self.int_wh2, &self.wh2_prev),
            l(&self.f_cam),
            l(&self.excursion[0]),
            l(&self.excursion[1]),
            l(&self.excursion[2]),
            l(&self.lock),
            l(&self.energy),
        ]
    }
}

/// A sample in a lane.
struct Slot {
    input: SampleInput,
    res: SampleResult,
    /// Statistics at output times (statistics at steps are the lanes' `Stat`).
    acc: Acc,
    stats: Stats,
    /// Next output time.
    next: usize,
    traj: Vec<f64>,
    /// Starting a new step (the step size is clipped to [min_step, max_step] then).
    fresh: bool,
    rejected: bool,
    last_nonfinite: bool,
    min_step: f64,
    h_abs: f64,
}

/// Remember where each lane first met a singular mass matrix.
#[inline(always)]
fn note(sing: &[bool; W], t: &F, y: &[F; 6], singular: &mut [Option<(f64, Y)>; W]) {
    for j in 0..W {
        if sing[j] && singular[j].is_none() {
            singular[j] = Some((t.0[j], lane(y, j)));
        }
    }
}

fn lane(y: &[F; 6], j: usize) -> Y {
    Y::from_fn(|k, _| y[k].0[j])
}

fn put(y: &mut [F; 6], j: usize, v: &Y) {
    for k in 0..6 {
        y[k].0[j] = v[k];
    }
}

/// The integrator of `W` lanes, fed from a queue of samples.
struct Engine<'a> {
    job: &'a Job,
    cancel: Option<&'a AtomicBool>,
    progress: Option<&'a AtomicUsize>,
    model: LaneModel,
    slots: [Option<Slot>; W],
    active: [bool; W],
    energy: [bool; W],
    t: F,
    y: [F; 6],
    f: [F; 6],
    stat: Stat,
    rtol: f64,
    atol: [f64; 6],
    done: Vec<SampleResult>,
}

impl<'a> Engine<'a> {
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
        res.stats = match self.job.stats_at {
            StatsAt::Steps => self.stat.finish(j),
            StatsAt::OutputTimes => s.acc.finish(),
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

    /// Why lane `j`'s mass matrix is singular at (t, y): the scalar model's own error.
    fn singular_error(&self, j: usize, t: f64, y: &Y) -> CoreError {
        let model = &self.slots[j].as_ref().expect("an active lane").input.model;
        let q = SVector::<f64, 3>::from_column_slice(&y.as_slice()[..3]);
        let qd = SVector::<f64, 3>::from_column_slice(&y.as_slice()[3..]);
        match model.accel(t, &q, &qd) {
            Err(e) => e,
            Ok(_) => CoreError::Integration {
                message: format!(
                    "the mass matrix became numerically singular near t = {t} (its smallest \
                     pivot fell below {} of its largest diagonal entry)",
                    crate::model::SINGULAR_RTOL
                ),
                t,
            },
        }
    }

    /// Observe lane `j` at an output time with the scalar model (dense output between steps).
    fn output(&mut self, j: usize, ti: f64, yi: &Y) -> Result<()> {
        let job = self.job;
        let s = self.slots[j].as_mut().expect("an active lane");
        let model = &s.input.model;
        let q = SVector::<f64, 3>::from_column_slice(&yi.as_slice()[..3]);
        let qd = SVector::<f64, 3>::from_column_slice(&yi.as_slice()[3..]);
        let qdd = model.accel(ti, &q, &qd)?;
        let o = observe::<3>(model, ti, &q, &qd, &qdd, model.base.is_stationary());
        if job.stats_at == StatsAt::OutputTimes {
            s.acc.push(yi.as_slice(), &o);
        }
        if job.record {
            record_row::<3>(&mut s.traj, q.as_slice(), qd.as_slice(), &o);
        }
        Ok(())
    }
}

impl<'a> Engine<'a> {
    fn new(
        job: &'a Job,
        cancel: Option<&'a AtomicBool>,
        progress: Option<&'a AtomicUsize>,
    ) -> Self {
        let opts = &job.opts;
        let atol = if opts.atol.len() == 1 {
            [opts.atol[0]; 6]
        } else {
            std::array::from_fn(|k| opts.atol[k])
        };
        Engine {
            job,
            cancel,
            progress,
            model: LaneModel::default(),
            slots: Default::default(),
            active: [false; W],
            energy: [false; W],
            t: F::zero(),
            y: [F::zero(); 6],
            f: [F::zero(); 6],
            stat: Stat::default(),
            rtol: opts.rtol.max(MIN_RTOL),
            atol,
            done: Vec::new(),
        }
    }

    fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }

    /// Build sample `i` and put it in lane `j`; false when it was settled without a lane
    /// (a build or state error, or a model the lanes do not cover, run on the scalar path).
    fn admit(&mut self, i: usize, build: &Build<'_>, j: usize) -> bool {
        let input = match build(i) {
            Ok(s) => s,
            Err(e) => {
                self.finish_result(SampleResult::empty(i, code::MODEL_ERROR, e.to_string()));
                return false;
            }
        };
        if !lane_model::supports(&input.model) {
            let r = super::run_one(i, &input, self.job, self.cancel);
            self.finish_result(r);
            return false;
        }
        let mut res = super::new_result(i, &input);
        if let Err(e) = validate_initial_state(&input.model, &input.q0, &input.qd0) {
            record_error(&mut res, e, self.job);
            self.finish_result(res);
            return false;
        }
        self.model.load(j, &input.model);
        self.energy[j] = self.model.still(j);
        let n_out = self.job.t_eval.as_ref().map_or(0, |t| t.len());
        self.slots[j] = Some(Slot {
            input,
            res,
            acc: Acc::new(),
            stats: Stats::default(),
            next: 0,
            traj: if self.job.record {
                Vec::with_capacity(n_out * NTRAJ)
            } else {
                Vec::new()
            },
            fresh: true,
            rejected: false,
            last_nonfinite: false,
            min_step: 0.0,
            h_abs: 0.0,
        });
        self.active[j] = true;
        true
    }

    /// Start the lanes in `mask` at t0: the first evaluation, the statistics' reference, the
    /// output times at t0 and scipy's initial step (one more evaluation).
    #[inline(always)]
    fn start(&mut self, mask: [bool; W]) {
        let job = self.job;
        let (t0, t1) = job.t_span;
        let mut mask = mask;
        for j in 0..W {
            if mask[j] {
                let s = self.slots[j].as_ref().expect("an admitted lane");
                let y0 = Y::from_fn(|k, _| {
                    if k < 3 {
                        s.input.q0[k]
                    } else {
                        s.input.qd0[k - 3]
                    }
                });
                self.t.0[j] = t0;
                put(&mut self.y, j, &y0);
            }
        }
        let mut obs = Obs::default();
        let (f0, sing) = self.model.rhs::<true>(self.t, &self.y, &mut obs);
        for j in 0..W {
            if mask[j] && sing[j] {
                let e = self.singular_error(j, t0, &lane(&self.y, j));
                self.fail(j, e);
                mask[j] = false;
            }
        }
        for c in 0..6 {
            self.f[c].blend(&mask, f0[c]);
        }
        self.stat.start(&mask, self.t, &self.y, &obs);
        if job.stats_at == StatsAt::Steps {
            self.stat.push(
                &mask,
                self.t,
                &self.y,
                &obs,
                &self.energy,
                self.model.moving(),
            );
        }
        let te: &[f64] = job.t_eval.as_deref().unwrap_or(&[]);
        for j in 0..W {
            if !mask[j] {
                continue;
            }
            self.slots[j].as_mut().expect("lane").stats.nfev = 1;
            let y0 = lane(&self.y, j);
            let mut failed = None;
            while let Some(next) = self.slots[j].as_ref().map(|s| s.next) {
                if next >= te.len() || te[next] != t0 {
                    break;
                }
                if let Err(e) = self.output(j, t0, &y0) {
                    failed = Some(e);
                    break;
                }
                self.slots[j].as_mut().expect("lane").next += 1;
            }
            if let Some(e) = failed {
                self.fail(j, e);
                mask[j] = false;
            }
        }
        let interval = t1 - t0;
        if let Some(h) = job.opts.first_step {
            for j in 0..W {
                if !mask[j] {
                    continue;
                }
                if h > interval {
                    self.fail(
                        j,
                        CoreError::invalid("first_step", h, "must not exceed the length of t_span"),
                    );
                } else {
                    self.slots[j].as_mut().expect("lane").h_abs = h;
                }
            }
            return;
        }
        // scipy's select_initial_step, per lane, with the second evaluation across the lanes.
        let rms = |v: &Y| (v.norm_squared() / 6.0).sqrt();
        let mut y1 = self.y;
        let mut t_1 = self.t;
        let mut h0s = [0.0; W];
        let mut d1s = [0.0; W];
        let scale_of =
            |y0: &Y, atol: &[f64; 6], rtol: f64| Y::from_fn(|k, _| atol[k] + y0[k].abs() * rtol);
        for j in 0..W {
            if !mask[j] {
                continue;
            }
            let (y0, fj) = (lane(&self.y, j), lane(&self.f, j));
            let scale = scale_of(&y0, &self.atol, self.rtol);
            let d0 = rms(&y0.component_div(&scale));
            let d1 = rms(&fj.component_div(&scale));
            let h0 = if d0 < 1e-5 || d1 < 1e-5 {
                1e-6
            } else {
                0.01 * d0 / d1
            };
            let h0 = h0.min(interval);
            put(&mut y1, j, &(y0 + fj * h0));
            t_1.0[j] = t0 + h0;
            h0s[j] = h0;
            d1s[j] = d1;
        }
        let (f1, sing) = self.model.rhs::<false>(t_1, &y1, &mut obs);
        for j in 0..W {
            if !mask[j] {
                continue;
            }
            if sing[j] {
                let e = self.singular_error(j, t_1.0[j], &lane(&y1, j));
                self.fail(j, e);
                continue;
            }
            let (y0, fj) = (lane(&self.y, j), lane(&self.f, j));
            let scale = scale_of(&y0, &self.atol, self.rtol);
            let (h0, d1) = (h0s[j], d1s[j]);
            let d2 = rms(&(lane(&f1, j) - fj).component_div(&scale)) / h0;
            let h1 = if d1 <= 1e-15 && d2 <= 1e-15 {
                (h0 * 1e-3).max(1e-6)
            } else {
                (0.01 / d1.max(d2)).powf(1.0 / (tableau::ERROR_ESTIMATOR_ORDER as f64 + 1.0))
            };
            let s = self.slots[j].as_mut().expect("lane");
            s.stats.nfev += 1;
            s.h_abs = (100.0 * h0).min(h1).min(interval).min(job.opts.max_step);
        }
    }

    /// One step attempt in every active lane.
    #[inline(always)]
    fn attempt(&mut self, k: &mut [[F; 6]; 7]) {
        use tableau::{A, B, C, E, STAGES};
        let job = self.job;
        let t_bound = job.t_span.1;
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
                if attempts >= job.opts.max_steps {
                    self.end(
                        j,
                        Status::TooManySteps {
                            t: tj,
                            max_steps: job.opts.max_steps,
                        },
                    );
                    continue;
                }
                s.min_step = 10.0 * (tj.next_up() - tj);
                let max_step = job.opts.max_step;
                s.h_abs = if s.h_abs > max_step {
                    max_step
                } else if s.h_abs < s.min_step {
                    s.min_step
                } else {
                    s.h_abs
                };
                s.rejected = false;
                s.last_nonfinite = false;
                s.fresh = false;
            }
            if s.h_abs < s.min_step {
                let st = if s.last_nonfinite {
                    Status::NonFinite { t: tj }
                } else {
                    Status::StepSizeTooSmall { t: tj }
                };
                self.end(j, st);
                continue;
            }
            let mut tn = tj + s.h_abs;
            if tn > t_bound {
                tn = t_bound;
            }
            h.0[j] = tn - tj;
            s.h_abs = h.0[j].abs();
            t_new.0[j] = tn;
        }
        if !self.active.iter().any(|a| *a) {
            return;
        }
        let mut obs = Obs::default();
        let mut singular: [Option<(f64, Y)>; W] = [None; W];
        k[0] = self.f;
        for s in 1..STAGES {
            let mut ys = self.y;
            for c in 0..6 {
                let mut dy = k[0][c] * A[s][0];
                for (jj, kj) in k.iter().enumerate().take(s).skip(1) {
                    dy += kj[c] * A[s][jj];
                }
                ys[c] = self.y[c] + dy * h;
            }
            let ts = self.t + h * C[s];
            let (ks, sing) = self.model.rhs::<false>(ts, &ys, &mut obs);
            note(&sing, &ts, &ys, &mut singular);
            k[s] = ks;
        }
        let mut y_new = self.y;
        for c in 0..6 {
            let mut incr = k[0][c] * B[0];
            for (jj, kj) in k.iter().enumerate().take(STAGES).skip(1) {
                incr += kj[c] * B[jj];
            }
            y_new[c] = self.y[c] + incr * h;
        }
        let t_end = self.t + h;
        let (f_new, sing) = self.model.rhs::<true>(t_end, &y_new, &mut obs);
        note(&sing, &t_end, &y_new, &mut singular);
        k[STAGES] = f_new;
        let mut sum = F::zero();
        for c in 0..6 {
            let scale = self.atol[c] + self.y[c].abs().gt_max(y_new[c].abs()) * self.rtol;
            let mut err = k[0][c] * E[0];
            for (jj, kj) in k.iter().enumerate().skip(2) {
                err += kj[c] * E[jj];
            }
            let e = err * h / scale;
            sum += e * e;
        }
        let norm = (sum * (1.0 / 6.0)).sqrt();
        let mut accepted = [false; W];
        for j in 0..W {
            if !self.active[j] {
                continue;
            }
            if let Some((ts, ys)) = singular[j] {
                let e = self.singular_error(j, ts, &ys);
                self.fail(j, e);
                continue;
            }
            let en = norm.0[j];
            let s = self.slots[j].as_mut().expect("an active lane");
            s.stats.nfev += STAGES;
            if en < 1.0 {
                let mut factor = if en == 0.0 {
                    MAX_FACTOR
                } else {
                    MAX_FACTOR.min(SAFETY * en.powf(ERROR_EXPONENT))
                };
                if s.rejected {
                    factor = factor.min(1.0);
                }
                s.h_abs *= factor;
                s.stats.n_accepted += 1;
                s.fresh = true;
                accepted[j] = true;
            } else {
                s.last_nonfinite = !en.is_finite();
                let factor = if s.last_nonfinite {
                    MIN_FACTOR
                } else {
                    MIN_FACTOR.max(SAFETY * en.powf(ERROR_EXPONENT))
                };
                s.h_abs *= factor;
                s.rejected = true;
                s.stats.n_rejected += 1;
            }
        }
        // Output times inside the accepted steps, from each lane's dense output.
        let te: &[f64] = job.t_eval.as_deref().unwrap_or(&[]);
        if !te.is_empty() {
            for j in 0..W {
                if !accepted[j] {
                    continue;
                }
                let (t_old, tn) = (self.t.0[j], t_new.0[j]);
                let mut dense: Option<DenseStep<6>> = None;
                let mut failed = None;
                loop {
                    let next = self.slots[j].as_ref().expect("lane").next;
                    if next >= te.len() || te[next] > tn {
                        break;
                    }
                    let ti = te[next];
                    let yi = if ti == tn {
                        lane(&y_new, j)
                    } else {
                        let d = dense.get_or_insert_with(|| {
                            let kj: [Y; 7] = std::array::from_fn(|s| lane(&k[s], j));
                            DenseStep::new(t_old, tn, lane(&self.y, j), &kj)
                        });
                        d.eval(ti)
                    };
                    if let Err(e) = self.output(j, ti, &yi) {
                        failed = Some(e);
                        break;
                    }
                    self.slots[j].as_mut().expect("lane").next += 1;
                }
                if let Some(e) = failed {
                    self.fail(j, e);
                    accepted[j] = false;
                }
            }
        }
        for c in 0..6 {
            self.y[c].blend(&accepted, y_new[c]);
            self.f[c].blend(&accepted, f_new[c]);
        }
        self.t.blend(&accepted, t_new);
        if job.stats_at == StatsAt::Steps && accepted.iter().any(|a| *a) {
            self.stat.push(
                &accepted,
                t_new,
                &y_new,
                &obs,
                &self.energy,
                self.model.moving(),
            );
        }
        for j in 0..W {
            if accepted[j] && t_new.0[j] >= t_bound {
                self.end(j, Status::Success);
            }
        }
    }

    /// Run samples `indices` (built by `build`) through the lanes.
    #[inline(always)]
    fn run(&mut self, indices: &mut std::ops::Range<usize>, build: &Build<'_>) {
        let mut k = [[F::zero(); 6]; 7];
        let mut attempts = 0usize;
        loop {
            if attempts % 32 == 0 && self.cancelled() {
                for j in 0..W {
                    if self.active[j] {
                        self.fail(j, CoreError::Cancelled);
                    }
                }
                for i in indices.by_ref() {
                    let r = SampleResult::empty(
                        i,
                        code::NOT_RUN,
                        "not run: the batch was cancelled".into(),
                    );
                    self.finish_result(r);
                }
                return;
            }
            let mut fresh = [false; W];
            for j in 0..W {
                while !self.active[j] {
                    let Some(i) = indices.next() else { break };
                    fresh[j] = self.admit(i, build, j);
                }
            }
            if fresh.iter().any(|f| *f) {
                self.model.refresh(&self.active);
                self.start(fresh);
            }
            if !self.active.iter().any(|a| *a) {
                if indices.start >= indices.end {
                    return;
                }
                continue;
            }
            self.attempt(&mut k);
            attempts += 1;
        }
    }
}

/// Run samples `indices` on the lanes (samples the lanes do not cover run on the scalar path
/// in place). Returns the results in index order; a panic marks the unfinished samples as
/// internal errors and keeps the finished ones.
pub(super) fn run_chunk<B>(
    mut indices: std::ops::Range<usize>,
    build: &B,
    job: &Job,
    cancel: Option<&AtomicBool>,
    progress: Option<&AtomicUsize>,
) -> Vec<SampleResult>
where
    B: Fn(usize) -> Result<SampleInput> + Sync,
{
    let all = indices.clone();
    let mut engine = Engine::new(job, cancel, progress);
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run_lanes(&mut engine, &mut indices, build)
    }));
    let mut done = std::mem::take(&mut engine.done);
    if let Err(p) = outcome {
        let what = super::panic_text(&p);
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
