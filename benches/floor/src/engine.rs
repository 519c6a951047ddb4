//! Dormand-Prince 5(4) with scipy RK45's step control (initial step, RMS error norm with
//! scale atol + max(|y|, |y_new|) rtol, safety 0.9, factors in [0.2, 10], no growth after a
//! rejection, the step clipped to the span's end), on eight samples at once, each lane with its
//! own time and step size. A lane that ends takes the next sample. Statistics are updated once
//! per accepted step, from the observation the last stage's evaluation makes.

use crate::hand;
use crate::lanes::{atan2, cross, dot, F, L, M, V};
use crate::model::{
    hand_base, orientations, phases_base, rhs, turned_base, turned_base_by, Base, Cols, Hands, Obs, Params,
    Phases,
};

const Z: F = F::splat(0.0);

const C: [f64; 6] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0];
const A: [[f64; 5]; 6] = [
    [0.0; 5],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0],
    [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0],
    [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0],
];
const B: [f64; 6] = [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0];
const E: [f64; 7] = [
    -71.0 / 57600.0,
    0.0,
    71.0 / 16695.0,
    -71.0 / 1920.0,
    17253.0 / 339200.0,
    -22.0 / 525.0,
    1.0 / 40.0,
];
const SAFETY: f64 = 0.9;
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;
const EXPONENT: f64 = -1.0 / 5.0;

pub const STAT_NAMES: [&str; 13] = [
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
];
pub const NS: usize = STAT_NAMES.len();
const JITTER_TAU: f64 = 0.5;

pub struct Sample {
    pub index: u64,
    pub y0: [f64; 6],
}

#[derive(Clone, Debug)]
pub struct Outcome {
    pub index: u64,
    pub status: i32,
    pub y: [f64; 6],
    pub nfev: u64,
    pub nacc: u64,
    pub nrej: u64,
    pub stats: [f64; NS],
}

pub struct Job {
    pub rtol: f64,
    pub atol: f64,
    pub t_end: f64,
    pub seed: u64,
    /// The hand's inner stage times by rotation from the step's ends (else each directly).
    pub phasor: bool,
}

/// Calls of the out-of-line parts (each on eight lanes), for the floor's own split.
#[derive(Default, Debug, Clone, Copy)]
pub struct Counters {
    /// hand_base (direct), phases_base (direct, phases kept), turned_base(_by) (phasor).
    pub hand: u64,
    pub phases: u64,
    pub turned: u64,
    pub rhs: u64,
    pub attempts: u64,
    pub accepted_pushes: u64,
}

/// (sin, cos) of the rotation r r0^T from their columns.
#[inline(always)]
fn rotation_sc(r: &Cols, r0: &Cols) -> (F, F) {
    let mut skew = [Z; 3];
    let mut tr = Z;
    for k in 0..3 {
        let (a, b) = (r0[k], r[k]);
        let c = cross(a, b);
        skew = [skew[0] + c[0], skew[1] + c[1], skew[2] + c[2]];
        tr += dot(b, a);
    }
    (dot(skew, skew).sqrt() * 0.5, (tr - 1.0) * 0.5)
}

/// The running statistics, a lane per sample.
#[derive(Clone, Copy)]
struct Stat {
    t_first: F,
    t_prev: F,
    wc2_prev: F,
    wh2_prev: F,
    int_wc2: F,
    int_wh2: F,
    slow: V,
    j2_prev: F,
    int_j2: F,
    jitter: F,
    d0: V,
    rc0: Cols,
    rh0: Cols,
    q0: [F; 3],
    e0: F,
    best: [(F, F, F); 3],
    f_cam: F,
    excursion: [F; 3],
    lock: F,
    energy: F,
}

impl Stat {
    fn zero() -> Stat {
        Stat {
            t_first: Z,
            t_prev: Z,
            wc2_prev: Z,
            wh2_prev: Z,
            int_wc2: Z,
            int_wh2: Z,
            slow: [Z; 3],
            j2_prev: Z,
            int_j2: Z,
            jitter: Z,
            d0: [Z; 3],
            rc0: [[Z; 3]; 3],
            rh0: [[Z; 3]; 3],
            q0: [Z; 3],
            e0: Z,
            best: [(Z, Z, Z); 3],
            f_cam: Z,
            excursion: [Z; 3],
            lock: Z,
            energy: Z,
        }
    }

    fn start(&mut self, m: &M, t: F, q: [F; 3], o: &Obs, rh: &Cols, rc: &Cols) {
        let inf = F::splat(f64::INFINITY);
        let s = Stat {
            t_first: t,
            t_prev: t,
            slow: rc[0],
            d0: rc[0],
            rc0: *rc,
            rh0: *rh,
            q0: q,
            e0: o.energy,
            best: [(inf, Z, F::splat(1.0)); 3],
            lock: inf,
            ..Stat::zero()
        };
        // Lanes in m take s (a lane that starts is rare: no need to vectorise this).
        for l in 0..L {
            if m[l] {
                lane_copy(self, &s, l);
            }
        }
    }

    #[inline(never)]
    fn push<const MOVING: bool>(&mut self, m: &M, t: F, q: [F; 3], o: &Obs, b: &Base) {
        let (rh, rc) = orientations::<MOVING>(b, &o.sq);
        let dt = t - self.t_prev;
        let int_wc2 = self.int_wc2 + (o.wc2 + self.wc2_prev) * dt * 0.5;
        let int_wh2 = self.int_wh2 + (o.wh2 + self.wh2_prev) * dt * 0.5;
        let d = rc[0];
        let a = dt / (dt + JITTER_TAU);
        let mut slow = [Z; 3];
        for k in 0..3 {
            slow[k] = self.slow[k] + a * (d[k] - self.slow[k]);
        }
        let n = dot(slow, slow).sqrt();
        for k in 0..3 {
            slow[k] = slow[k] / n;
        }
        let jitter = atan2(dot(cross(d, slow), cross(d, slow)).sqrt(), dot(d, slow));
        let j2 = jitter * jitter;
        let int_j2 = self.int_j2 + (j2 + self.j2_prev) * dt * 0.5;
        let dc = cross(d, self.d0);
        let dev = (dot(dc, dc).sqrt(), dot(d, self.d0));
        let rot_c = rotation_sc(&rc, &self.rc0);
        let rot_h = if MOVING {
            rotation_sc(&rh, &self.rh0)
        } else {
            (Z, F::splat(1.0))
        };
        for (k, (sn, cs)) in [dev, rot_c, rot_h].into_iter().enumerate() {
            let key = cs / (sn * sn + cs * cs).sqrt();
            let (bk, bs, bc) = self.best[k];
            let mut better = key.lt(bk);
            for l in 0..L {
                better[l] &= m[l];
            }
            self.best[k] = (key.select(&better, bk), sn.select(&better, bs), cs.select(&better, bc));
        }
        let sel = |new: F, old: F| new.select(m, old);
        for k in 0..3 {
            self.excursion[k] = sel(self.excursion[k].max((q[k] - self.q0[k]).abs()), self.excursion[k]);
            self.slow[k] = sel(slow[k], self.slow[k]);
        }
        self.f_cam = sel(self.f_cam.max(o.f_cam), self.f_cam);
        self.lock = sel(self.lock.min(o.lock), self.lock);
        if !MOVING {
            self.energy = sel(self.energy.max((o.energy - self.e0).abs()), self.energy);
        }
        self.int_wc2 = sel(int_wc2, self.int_wc2);
        self.int_wh2 = sel(int_wh2, self.int_wh2);
        self.wc2_prev = sel(o.wc2, self.wc2_prev);
        self.wh2_prev = sel(o.wh2, self.wh2_prev);
        self.int_j2 = sel(int_j2, self.int_j2);
        self.j2_prev = sel(j2, self.j2_prev);
        self.jitter = sel(self.jitter.max(jitter), self.jitter);
        self.t_prev = sel(t, self.t_prev);
    }

    fn finish(&self, l: usize) -> [f64; NS] {
        let v = |f: F| f.0[l];
        let angle = |k: usize| v(self.best[k].1).atan2(v(self.best[k].2));
        let span = v(self.t_prev) - v(self.t_first);
        let rms = |int: F, prev: F| if span > 0.0 { (v(int) / span).sqrt() } else { v(prev).sqrt() };
        [
            angle(0),
            angle(1),
            rms(self.int_wc2, self.wc2_prev),
            angle(2),
            rms(self.int_wh2, self.wh2_prev),
            v(self.f_cam),
            v(self.excursion[0]),
            v(self.excursion[1]),
            v(self.excursion[2]),
            v(self.lock),
            v(self.energy),
            rms(self.int_j2, self.j2_prev),
            v(self.jitter),
        ]
    }
}

fn lane_copy(d: &mut Stat, s: &Stat, l: usize) {
    let c = |a: &mut F, b: &F| a.0[l] = b.0[l];
    c(&mut d.t_first, &s.t_first);
    c(&mut d.t_prev, &s.t_prev);
    c(&mut d.wc2_prev, &s.wc2_prev);
    c(&mut d.wh2_prev, &s.wh2_prev);
    c(&mut d.int_wc2, &s.int_wc2);
    c(&mut d.int_wh2, &s.int_wh2);
    c(&mut d.j2_prev, &s.j2_prev);
    c(&mut d.int_j2, &s.int_j2);
    c(&mut d.jitter, &s.jitter);
    c(&mut d.e0, &s.e0);
    c(&mut d.f_cam, &s.f_cam);
    c(&mut d.lock, &s.lock);
    c(&mut d.energy, &s.energy);
    for k in 0..3 {
        c(&mut d.slow[k], &s.slow[k]);
        c(&mut d.d0[k], &s.d0[k]);
        c(&mut d.q0[k], &s.q0[k]);
        c(&mut d.excursion[k], &s.excursion[k]);
        c(&mut d.best[k].0, &s.best[k].0);
        c(&mut d.best[k].1, &s.best[k].1);
        c(&mut d.best[k].2, &s.best[k].2);
        for j in 0..3 {
            c(&mut d.rc0[k][j], &s.rc0[k][j]);
            c(&mut d.rh0[k][j], &s.rh0[k][j]);
        }
    }
}

fn rms6(v: &[f64; 6]) -> f64 {
    let mut s = 0.0;
    for x in v {
        s += x * x;
    }
    (s / 6.0).sqrt()
}

/// Run `samples` (each from t = 0) and return one outcome per sample, in order.
pub fn run<const MOVING: bool, const INERTIA: bool>(
    p: &Params,
    job: &Job,
    samples: &[Sample],
    ctr: &mut Counters,
) -> Vec<Outcome> {
    let counts = if MOVING { hand::layout() } else { [0; 6] };
    let mut hands = Hands::new(counts);
    let still = Base::still(p.g);
    let (rtol, atol, t_end) = (job.rtol, job.atol, job.t_end);
    let mut t = Z;
    let mut y = [Z; 6];
    let mut k = [[Z; 6]; 7];
    let mut h_abs = [0.0f64; L];
    let mut fresh = [true; L];
    let mut rejected = [false; L];
    let mut active = [false; L];
    let mut slot = [0usize; L];
    let mut nfev = [0u64; L];
    let mut nacc = [0u64; L];
    let mut nrej = [0u64; L];
    let mut stat = Stat::zero();
    let mut next = 0usize;
    let mut out: Vec<Option<Outcome>> = vec![None; samples.len()];
    let mut obs = Obs::default();
    let nterms = hands.amp.len();
    let mut start = Phases::new(nterms);
    let mut end = Phases::new(nterms);
    let mut tmp = Phases::new(nterms);
    let mut off = Phases::new(nterms);

    // Lanes in `want` take the next samples and make scipy's first step (two evaluations).
    macro_rules! refill {
        ($want:expr) => {{
            let want: M = $want;
            let mut loaded = [false; L];
            for l in 0..L {
                if want[l] {
                    if next < samples.len() {
                        let s = &samples[next];
                        slot[l] = next;
                        next += 1;
                        if MOVING {
                            hands.load(l, &hand::draw(job.seed, s.index));
                        }
                        t.0[l] = 0.0;
                        for c in 0..6 {
                            y[c].0[l] = s.y0[c];
                        }
                        nfev[l] = 2;
                        nacc[l] = 0;
                        nrej[l] = 0;
                        fresh[l] = true;
                        active[l] = true;
                        loaded[l] = true;
                    } else {
                        active[l] = false;
                    }
                }
            }
            if loaded.iter().any(|x| *x) {
                let b0 = if MOVING {
                    ctr.phases += 1;
                    let b = phases_base(&hands, t, &mut tmp, p.g);
                    for k in 0..nterms {
                        start.s[k] = tmp.s[k].select(&loaded, start.s[k]);
                        start.c[k] = tmp.c[k].select(&loaded, start.c[k]);
                    }
                    b
                } else {
                    still
                };
                ctr.rhs += 2;
                let f0 = rhs::<MOVING, INERTIA, true>(p, &b0, &y, &mut obs);
                let (rh, rc) = orientations::<MOVING>(&b0, &obs.sq);
                stat.start(&loaded, t, [y[0], y[1], y[2]], &obs, &rh, &rc);
                let mut y1 = y;
                let mut h0s = [0.0f64; L];
                let mut d1s = [0.0f64; L];
                for l in 0..L {
                    if loaded[l] {
                        let y0: [f64; 6] = std::array::from_fn(|c| y[c].0[l]);
                        let fv: [f64; 6] = std::array::from_fn(|c| f0[c].0[l]);
                        let scale: [f64; 6] = std::array::from_fn(|c| atol + y0[c].abs() * rtol);
                        let d0 = rms6(&std::array::from_fn(|c| y0[c] / scale[c]));
                        let d1 = rms6(&std::array::from_fn(|c| fv[c] / scale[c]));
                        let h0 = if d0 < 1e-5 || d1 < 1e-5 { 1e-6 } else { 0.01 * d0 / d1 };
                        let h0 = h0.min(t_end);
                        h0s[l] = h0;
                        d1s[l] = d1;
                        for c in 0..6 {
                            y1[c].0[l] = y0[c] + h0 * fv[c];
                            k[0][c].0[l] = fv[c];
                        }
                    }
                }
                let t1 = t + F(h0s);
                let b1 = if MOVING {
                    ctr.hand += 1;
                    hand_base(&hands, t1, p.g)
                } else {
                    still
                };
                let f1 = rhs::<MOVING, INERTIA, false>(p, &b1, &y1, &mut Obs::default());
                for l in 0..L {
                    if loaded[l] {
                        let scale: [f64; 6] = std::array::from_fn(|c| atol + y[c].0[l].abs() * rtol);
                        let d2 = rms6(&std::array::from_fn(|c| (f1[c].0[l] - f0[c].0[l]) / scale[c]))
                            / h0s[l];
                        let (h0, d1) = (h0s[l], d1s[l]);
                        let h1 = if d1 <= 1e-15 && d2 <= 1e-15 {
                            (h0 * 1e-3).max(1e-6)
                        } else {
                            (0.01 / d1.max(d2)).powf(1.0 / 5.0)
                        };
                        h_abs[l] = (100.0 * h0).min(h1).min(t_end);
                    }
                }
            }
        }};
    }

    refill!([true; L]);
    let mut done: Vec<(usize, usize, i32)> = Vec::new();
    while active.iter().any(|x| *x) {
        // Each lane's trial step (an idle lane takes h = 0 and changes nothing).
        let mut hh = [0.0f64; L];
        let mut failed = [false; L];
        for l in 0..L {
            if !active[l] {
                continue;
            }
            let tl = t.0[l];
            let min_step = 10.0 * (tl.next_up() - tl).abs();
            if fresh[l] {
                if h_abs[l] < min_step {
                    h_abs[l] = min_step;
                }
                rejected[l] = false;
                fresh[l] = false;
            }
            if h_abs[l] < min_step {
                failed[l] = true;
                continue;
            }
            let mut t_new = tl + h_abs[l];
            if t_new - t_end > 0.0 {
                t_new = t_end;
            }
            hh[l] = t_new - tl;
            h_abs[l] = hh[l].abs();
        }
        let h = F(hh);
        ctr.attempts += 1;
        // The hand at the step's end, directly; the inner stage times (c = 1/5, 3/10 from the
        // start, 4/5 = 1 - 1/5 and 8/9 = 1 - 1/9 from the end) by rotation, while every lane's
        // offsets stay within a quarter turn (3/10 w h <= pi/2).
        let phasor = MOVING
            && job.phasor
            && (0..L).all(|l| !active[l] || hands.om_max[l] * hh[l] * 0.3 <= std::f64::consts::FRAC_PI_2);
        let b_at_end = if MOVING {
            ctr.phases += 1;
            phases_base(&hands, t + h, &mut end, p.g)
        } else {
            still
        };
        // Stages 1..5 (stage 5 is at t + h, where the last evaluation is too: one hand).
        let mut b_end = still;
        for s in 1..6 {
            let mut ys = y;
            for c in 0..6 {
                let mut dy = k[0][c] * A[s][0];
                for j in 1..s {
                    dy += k[j][c] * A[s][j];
                }
                ys[c] = y[c] + dy * h;
            }
            let b = if !MOVING {
                still
            } else if s == 5 {
                b_at_end
            } else if phasor {
                ctr.turned += 1;
                match s {
                    1 => turned_base::<true, true>(&hands, &start, h, 1.0 / 5.0, &mut off, p.g),
                    2 => turned_base::<true, false>(&hands, &start, h, 3.0 / 10.0, &mut tmp, p.g),
                    3 => turned_base_by::<false>(&hands, &end, &off, p.g),
                    _ => turned_base::<false, false>(&hands, &end, h, 1.0 / 9.0, &mut tmp, p.g),
                }
            } else {
                ctr.hand += 1;
                hand_base(&hands, t + h * C[s], p.g)
            };
            if s == 5 {
                b_end = b;
            }
            ctr.rhs += 1;
            k[s] = rhs::<MOVING, INERTIA, false>(p, &b, &ys, &mut obs);
        }
        let mut y_new = y;
        for c in 0..6 {
            let mut dy = k[0][c] * B[0];
            for j in 2..6 {
                dy += k[j][c] * B[j];
            }
            y_new[c] = y[c] + dy * h;
        }
        ctr.rhs += 1;
        k[6] = rhs::<MOVING, INERTIA, true>(p, &b_end, &y_new, &mut obs);
        let mut sum = Z;
        for c in 0..6 {
            let scale = y[c].abs().max(y_new[c].abs()) * rtol + atol;
            let mut e = k[0][c] * E[0];
            for j in 2..7 {
                e += k[j][c] * E[j];
            }
            let r = e * h / scale;
            sum += r * r;
        }
        let err = (sum / 6.0).sqrt();
        // Accept or reject, lane by lane (scalar: the powers), then the accepted lanes move.
        let mut acc = [false; L];
        for l in 0..L {
            if !active[l] || failed[l] {
                continue;
            }
            nfev[l] += 6;
            let e = err.0[l];
            if e < 1.0 {
                let mut factor = if e == 0.0 { MAX_FACTOR } else { MAX_FACTOR.min(SAFETY * e.powf(EXPONENT)) };
                if rejected[l] {
                    factor = factor.min(1.0);
                }
                h_abs[l] *= factor;
                acc[l] = true;
                fresh[l] = true;
                nacc[l] += 1;
            } else {
                let factor = if e.is_finite() { MIN_FACTOR.max(SAFETY * e.powf(EXPONENT)) } else { MIN_FACTOR };
                h_abs[l] *= factor;
                rejected[l] = true;
                nrej[l] += 1;
            }
        }
        let t_new = t + h;
        t = t_new.select(&acc, t);
        if MOVING {
            for k in 0..nterms {
                start.s[k] = end.s[k].select(&acc, start.s[k]);
                start.c[k] = end.c[k].select(&acc, start.c[k]);
            }
        }
        for c in 0..6 {
            y[c] = y_new[c].select(&acc, y[c]);
            k[0][c] = k[6][c].select(&acc, k[0][c]);
        }
        ctr.accepted_pushes += 1;
        stat.push::<MOVING>(&acc, t, [y[0], y[1], y[2]], &obs, &b_end);
        // Lanes at the end (or failed) hand in their sample and take the next.
        let mut ended = [false; L];
        for l in 0..L {
            if active[l] && ((acc[l] && t.0[l] == t_end) || failed[l]) {
                ended[l] = true;
                done.push((l, slot[l], if failed[l] { -1 } else { 0 }));
            }
        }
        if !done.is_empty() {
            for &(l, s, status) in &done {
                out[s] = Some(Outcome {
                    index: samples[s].index,
                    status,
                    y: std::array::from_fn(|c| y[c].0[l]),
                    nfev: nfev[l],
                    nacc: nacc[l],
                    nrej: nrej[l],
                    stats: stat.finish(l),
                });
            }
            done.clear();
            refill!(ended);
        }
    }
    out.into_iter().map(|o| o.expect("every sample ran")).collect()
}
