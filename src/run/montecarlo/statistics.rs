//! The per-sample statistics of a Monte Carlo run, accumulated in the integrator's loop: one
//! accumulator written over [`Real`], for one sample (`f64`) or a lane per sample, fed with the
//! kernel's observation ([`Obs`]) of each state, so both engines compute the same numbers.
//!
//! The largest angles are tracked by their (sin, cos) pair with the smallest cos/hypot, and
//! turned into angles once at the end; the RMS values are trapezoid integrals over time, except
//! the motors', which hold each step's starting value (their commands are held between control
//! samples).

use crate::kernel::equations::Obs;
use crate::kernel::{angle_between, rotation_sc, Real, Vec3};

/// Names of the per-sample statistics, in the order of `SampleResult::stats`.
pub const STAT_NAMES: [&str; 27] = [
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
    "camera_jitter_rms",
    "camera_jitter_max",
    "torque_rms_rho",
    "torque_rms_phi",
    "torque_rms_psi",
    "torque_peak_rho",
    "torque_peak_phi",
    "torque_peak_psi",
    "saturated_time_rho",
    "saturated_time_phi",
    "saturated_time_psi",
    "power_mean",
    "power_peak",
    "attitude_error_rms",
    "attitude_error_p95",
    "attitude_error_max",
];
pub const NSTAT: usize = STAT_NAMES.len();

/// Time constant (s) of the first-order low-pass that gives the camera's slow drift `d_slow`
/// (corner frequency 1 / (2 pi tau) = 0.32 Hz). The jitter statistics measure the lens
/// direction `d` against `d_slow`, so that the slow heading drift about motor 1, which
/// saturates `camera_deviation_max` in a hand-held run, does not count as shake.
pub const JITTER_TAU: f64 = 0.5;

/// One update of the slow drift over a step of length `h`: `d_slow += a (d - d_slow)` with
/// `a = h / (tau + h)` (exact for a first-order low-pass of a signal held over the step, and
/// stable for any h), renormalised to a unit vector. Returns the jitter angle between `d` and
/// the updated `d_slow`.
#[inline(always)]
pub(crate) fn jitter_step<T: Real>(slow: &mut [T; 3], d: &[T; 3], h: T) -> T {
    let a = h / (h + JITTER_TAU);
    for k in 0..3 {
        slow[k] += a * (d[k] - slow[k]);
    }
    let n = (slow[0] * slow[0] + slow[1] * slow[1] + slow[2] * slow[2]).sqrt();
    for k in 0..3 {
        slow[k] = slow[k] / n;
    }
    angle_between(d, slow)
}

/// Running statistics of one sample per lane; `default()` is all zeros.
#[derive(Clone, Default)]
pub(crate) struct Stat<T> {
    t_first: T,
    t_prev: T,
    wc2_prev: T,
    wh2_prev: T,
    int_wc2: T,
    int_wh2: T,
    /// The camera's slow drift (`jitter_step`), the last jitter angle squared, its integral, its
    /// largest value.
    slow: [T; 3],
    j2_prev: T,
    int_j2: T,
    jitter: T,
    d0: Vec3<T>,
    r_c0: [Vec3<T>; 3],
    r_h0: [Vec3<T>; 3],
    q0: [T; 3],
    e0: T,
    /// (key, sin, cos) of the largest camera deviation, camera rotation, handle rotation.
    best: [(T, T, T); 3],
    f_cam: T,
    excursion: [T; 3],
    lock: T,
    energy: T,
    /// The motors (crate::kernel::equations::observe_motors): per motor the last delivered
    /// torque squared, its integral, its largest magnitude; the last saturation flag and its
    /// integral (the time saturated); the last electrical power, its integral and its largest
    /// value (from 0).
    tau2_prev: [T; 3],
    int_tau2: [T; 3],
    tau_peak: [T; 3],
    sat_prev: [T; 3],
    int_sat: [T; 3],
    p_prev: T,
    int_p: T,
    p_peak: T,
    /// The first observation whose motors' outputs were not finite: its `Obs::bad` code (0:
    /// none yet) and its time.
    bad: T,
    bad_t: T,
    /// The attitude error from the controller's target (`crate::model::control::law::attitude_error`):
    /// its last value squared, the integral, its largest value; and per lane every point's
    /// value with its share of the run's time (half of each interval it bounds), for the p95.
    e2_prev: T,
    int_e2: T,
    e_max: T,
    spread: Vec<Vec<(f64, f64)>>,
}

/// The value below which `points` (value, weight) spend the fraction `p` of their total
/// weight: the smallest value whose cumulative weight, in ascending order of value, reaches
/// `p` of the total (the largest value when no point has weight).
fn weighted_quantile(points: &[(f64, f64)], p: f64) -> f64 {
    let mut v = points.to_vec();
    v.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = v.iter().map(|x| x.1).sum();
    if !(total > 0.0) {
        return v.last().map_or(0.0, |x| x.0);
    }
    let mut cum = 0.0;
    for (x, w) in &v {
        cum += w;
        if cum >= p * total {
            return *x;
        }
    }
    v.last().map_or(0.0, |x| x.0)
}

impl<T: Real> Stat<T> {
    /// Start the lanes in `mask` at the observation `o` of angles `q` at time `t`.
    #[inline(always)]
    /// `err`: the attitude error there ([`crate::model::control::law::attitude_error`]); in the lanes
    /// of `free` (no controller: the error is the camera's rotation from its start) zero.
    pub(crate) fn start(
        &mut self,
        mask: &[bool],
        t: T,
        q: &[T; 3],
        o: &Obs<T>,
        err: T,
        free: &[bool],
    ) {
        let mut err = err;
        for j in (0..T::LANES).filter(|j| free[*j]) {
            err.set_lane(j, 0.0);
        }
        let z = T::splat(0.0);
        let d = o.r_c[0];
        let s = Stat {
            t_first: t,
            t_prev: t,
            slow: d.to_array(),
            d0: d,
            r_c0: o.r_c,
            r_h0: o.r_h,
            q0: *q,
            e0: o.energy,
            best: [(T::splat(f64::INFINITY), z, T::splat(1.0)); 3],
            lock: T::splat(f64::INFINITY),
            bad: o.bad,
            bad_t: t,
            e2_prev: err * err,
            e_max: err,
            ..Stat::default()
        };
        self.take(mask, &s);
        self.spread.resize_with(T::LANES, Vec::new);
        for j in (0..T::LANES).filter(|j| mask[*j]) {
            self.spread[j].clear();
            self.spread[j].push((err.lane(j), 0.0));
        }
    }

    /// Lanes in `mask` take `s`'s values.
    #[inline(always)]
    fn take(&mut self, mask: &[bool], s: &Stat<T>) {
        let d = self;
        for (a, b) in [
            (&mut d.t_first, s.t_first),
            (&mut d.t_prev, s.t_prev),
            (&mut d.wc2_prev, s.wc2_prev),
            (&mut d.wh2_prev, s.wh2_prev),
            (&mut d.int_wc2, s.int_wc2),
            (&mut d.int_wh2, s.int_wh2),
            (&mut d.j2_prev, s.j2_prev),
            (&mut d.int_j2, s.int_j2),
            (&mut d.jitter, s.jitter),
            (&mut d.e0, s.e0),
            (&mut d.f_cam, s.f_cam),
            (&mut d.lock, s.lock),
            (&mut d.energy, s.energy),
            (&mut d.p_prev, s.p_prev),
            (&mut d.int_p, s.int_p),
            (&mut d.p_peak, s.p_peak),
            (&mut d.bad, s.bad),
            (&mut d.bad_t, s.bad_t),
            (&mut d.e2_prev, s.e2_prev),
            (&mut d.int_e2, s.int_e2),
            (&mut d.e_max, s.e_max),
        ] {
            *a = a.select(mask, b);
        }
        for k in 0..3 {
            for (a, b) in [
                (&mut d.tau2_prev[k], s.tau2_prev[k]),
                (&mut d.int_tau2[k], s.int_tau2[k]),
                (&mut d.tau_peak[k], s.tau_peak[k]),
                (&mut d.sat_prev[k], s.sat_prev[k]),
                (&mut d.int_sat[k], s.int_sat[k]),
            ] {
                *a = a.select(mask, b);
            }
        }
        let sel = |a: &mut Vec3<T>, b: &Vec3<T>| {
            a.0 = a.0.select(mask, b.0);
            a.1 = a.1.select(mask, b.1);
            a.2 = a.2.select(mask, b.2);
        };
        sel(&mut d.d0, &s.d0);
        for k in 0..3 {
            sel(&mut d.r_c0[k], &s.r_c0[k]);
            sel(&mut d.r_h0[k], &s.r_h0[k]);
            d.q0[k] = d.q0[k].select(mask, s.q0[k]);
            d.slow[k] = d.slow[k].select(mask, s.slow[k]);
            d.excursion[k] = d.excursion[k].select(mask, s.excursion[k]);
            d.best[k].0 = d.best[k].0.select(mask, s.best[k].0);
            d.best[k].1 = d.best[k].1.select(mask, s.best[k].1);
            d.best[k].2 = d.best[k].2.select(mask, s.best[k].2);
        }
    }

    /// Add the observation `o` of angles `q` at `t`, with the attitude error `err`, to the lanes
    /// in `mask`; `energy[j]`: lane j's energy is a conserved quantity (a still base);
    /// `moving`: some lane's base moves.
    #[cfg_attr(not(debug_assertions), inline(always))]
    // Not forced inline in debug builds, whose inlined temporaries would overflow the stack.
    #[cfg_attr(debug_assertions, inline(never))]
    pub(crate) fn push(
        &mut self,
        mask: &[bool],
        t: T,
        q: &[T; 3],
        o: &Obs<T>,
        err: T,
        free: &[bool],
        energy: &[bool],
        moving: bool,
    ) {
        // The new values of the fields a point changes, then taken by the lanes in `mask` (the
        // reference fields are only read: no copy of the whole accumulator).
        let wc2 = o.w_c.norm_squared();
        let wh2 = o.w_h.norm_squared();
        let dt = t - self.t_prev;
        let int_wc2 = self.int_wc2 + (wc2 + self.wc2_prev) * dt * 0.5;
        let int_wh2 = self.int_wh2 + (wh2 + self.wh2_prev) * dt * 0.5;
        let d = o.r_c[0];
        let mut slow = self.slow;
        let jitter = jitter_step(&mut slow, &d.to_array(), dt);
        let j2 = jitter * jitter;
        let int_j2 = self.int_j2 + (j2 + self.j2_prev) * dt * 0.5;
        let jitter_max = self.jitter.gt_max(jitter);
        let dev = (d.cross(&self.d0).norm_squared().sqrt(), d.dot(&self.d0));
        let rc = rotation_sc(&o.r_c, &self.r_c0);
        // Without a controller the attitude error is this rotation's angle: taken from it here
        // (`kernel::rotation_angle` of the two orientations, bit for bit) rather than from
        // the caller, which would build both orientations per lane again.
        let mut take = [false; crate::kernel::simd::W];
        for j in 0..T::LANES {
            take[j] = free[j] && mask[j];
        }
        let take = &take[..T::LANES];
        let err = if take.iter().any(|f| *f) {
            err.select(take, rc.0.atan2(rc.1))
        } else {
            err
        };
        // A base that stands still in every lane has not turned (exactly: r_h = r_h0).
        let rh = if moving {
            rotation_sc(&o.r_h, &self.r_h0)
        } else {
            (T::splat(0.0), T::splat(1.0))
        };
        for (k, (sn, cs)) in [dev, rc, rh].into_iter().enumerate() {
            let key = cs / (sn * sn + cs * cs).sqrt();
            let best = &mut self.best[k];
            for j in 0..T::LANES {
                if mask[j] && key.lane(j) < best.0.lane(j) {
                    best.0.set_lane(j, key.lane(j));
                    best.1.set_lane(j, sn.lane(j));
                    best.2.set_lane(j, cs.lane(j));
                }
            }
        }
        let f_cam = self.f_cam.gt_max(o.f_cam.norm_squared().sqrt());
        let excursion: [T; 3] =
            std::array::from_fn(|k| self.excursion[k].gt_max((q[k] - self.q0[k]).abs()));
        let lock = self.lock.lt_min(o.lock);
        let mut de = (o.energy - self.e0).abs();
        for j in 0..T::LANES {
            if !energy[j] {
                de.set_lane(j, 0.0);
            }
        }
        let energy_max = self.energy.gt_max(de);
        // The motors' integrals take the value at a step's start over the step (zero-order
        // hold): exact for a command held between control samples, whose new value a lane
        // observes where it restarts at the sample instant.
        let tau2: [T; 3] = std::array::from_fn(|k| o.tau[k] * o.tau[k]);
        let int_tau2: [T; 3] = std::array::from_fn(|k| self.int_tau2[k] + self.tau2_prev[k] * dt);
        let tau_peak: [T; 3] = std::array::from_fn(|k| self.tau_peak[k].gt_max(o.tau[k].abs()));
        let int_sat: [T; 3] = std::array::from_fn(|k| self.int_sat[k] + self.sat_prev[k] * dt);
        let int_p = self.int_p + self.p_prev * dt;
        let p_peak = self.p_peak.gt_max(o.power);
        let e2 = err * err;
        let int_e2 = self.int_e2 + (e2 + self.e2_prev) * dt * 0.5;
        let e_max = self.e_max.gt_max(err);
        for j in (0..T::LANES).filter(|j| mask[*j]) {
            let (h, spread) = (dt.lane(j) * 0.5, &mut self.spread[j]);
            if let Some(last) = spread.last_mut() {
                last.1 += h;
            }
            spread.push((err.lane(j), h));
        }
        for j in 0..T::LANES {
            if mask[j] && self.bad.lane(j) == 0.0 && o.bad.lane(j) != 0.0 {
                self.bad.set_lane(j, o.bad.lane(j));
                self.bad_t.set_lane(j, t.lane(j));
            }
        }
        let d = self;
        for (a, b) in [
            (&mut d.t_prev, t),
            (&mut d.wc2_prev, wc2),
            (&mut d.wh2_prev, wh2),
            (&mut d.int_wc2, int_wc2),
            (&mut d.int_wh2, int_wh2),
            (&mut d.j2_prev, j2),
            (&mut d.int_j2, int_j2),
            (&mut d.jitter, jitter_max),
            (&mut d.f_cam, f_cam),
            (&mut d.lock, lock),
            (&mut d.energy, energy_max),
            (&mut d.p_prev, o.power),
            (&mut d.int_p, int_p),
            (&mut d.p_peak, p_peak),
            (&mut d.e2_prev, e2),
            (&mut d.int_e2, int_e2),
            (&mut d.e_max, e_max),
        ] {
            *a = a.select(mask, b);
        }
        for k in 0..3 {
            d.slow[k] = d.slow[k].select(mask, slow[k]);
            d.excursion[k] = d.excursion[k].select(mask, excursion[k]);
            d.tau2_prev[k] = d.tau2_prev[k].select(mask, tau2[k]);
            d.int_tau2[k] = d.int_tau2[k].select(mask, int_tau2[k]);
            d.tau_peak[k] = d.tau_peak[k].select(mask, tau_peak[k]);
            d.sat_prev[k] = d.sat_prev[k].select(mask, o.saturated[k]);
            d.int_sat[k] = d.int_sat[k].select(mask, int_sat[k]);
        }
    }

    /// Lane `j`'s failure by the rule of `crate::model::control::CONTROL_OUTPUTS`: the first time
    /// one of its motors' outputs was not finite, and which.
    pub(crate) fn failure(&self, j: usize) -> Option<crate::Status> {
        let code = self.bad.lane(j);
        (code != 0.0).then(|| crate::Status::OutputNonFinite {
            t: self.bad_t.lane(j),
            output: code as usize - 1,
        })
    }

    /// Lane `j`'s statistics, in `STAT_NAMES` order.
    pub(crate) fn finish(&self, j: usize) -> [f64; NSTAT] {
        let l = |f: T| f.lane(j);
        let angle = |k: usize| crate::kernel::atan::atan2_1(l(self.best[k].1), l(self.best[k].2));
        let span = l(self.t_prev) - l(self.t_first);
        let rms = |int: T, prev: T| {
            if span > 0.0 {
                (l(int) / span).sqrt()
            } else {
                l(prev).sqrt()
            }
        };
        [
            angle(0),
            angle(1),
            rms(self.int_wc2, self.wc2_prev),
            angle(2),
            rms(self.int_wh2, self.wh2_prev),
            l(self.f_cam),
            l(self.excursion[0]),
            l(self.excursion[1]),
            l(self.excursion[2]),
            l(self.lock),
            l(self.energy),
            rms(self.int_j2, self.j2_prev),
            l(self.jitter),
            rms(self.int_tau2[0], self.tau2_prev[0]),
            rms(self.int_tau2[1], self.tau2_prev[1]),
            rms(self.int_tau2[2], self.tau2_prev[2]),
            l(self.tau_peak[0]),
            l(self.tau_peak[1]),
            l(self.tau_peak[2]),
            l(self.int_sat[0]),
            l(self.int_sat[1]),
            l(self.int_sat[2]),
            if span > 0.0 {
                l(self.int_p) / span
            } else {
                l(self.p_prev)
            },
            l(self.p_peak),
            rms(self.int_e2, self.e2_prev),
            weighted_quantile(self.spread.get(j).map_or(&[], |v| v.as_slice()), 0.95),
            l(self.e_max),
        ]
    }
}
