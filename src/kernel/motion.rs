//! Time profiles as the kernel evaluates them, for one sample (`f64`) or a lane per sample:
//! a profile is split into an offset, sine terms (evaluated with the kernel's sine, all lanes at
//! once) and a remainder of any other profiles (recorded splines, polynomials, steps), which
//! each lane evaluates with [`Profile::eval`]. Single runs and lanes evaluate the same split
//! with the same arithmetic, so they read the same hand motion and torques to the bit.

use super::Real;
use crate::montecarlo::lanes::simd::{self, F, W};
use crate::profile::Profile;

/// One sine term `a sin(w t + p)`, with `a w` and `a w w` kept for the derivatives.
#[derive(Clone, Copy, Debug)]
struct Term<T> {
    a: T,
    w: T,
    p: T,
    aw: T,
    aww: T,
}

/// One profile per lane.
#[derive(Clone, Debug)]
pub struct Motion<T> {
    offset: T,
    /// Padded with zero terms to the longest lane's count (a zero term adds exactly 0).
    terms: Vec<Term<T>>,
    /// The remainder per lane (`T::LANES` entries).
    rest: Vec<Option<Profile>>,
    any_rest: bool,
    /// Whether lane j's profile varies in time.
    varies: Vec<bool>,
}

impl<T: Real> Default for Motion<T> {
    fn default() -> Self {
        Motion {
            offset: T::splat(0.0),
            terms: Vec::new(),
            rest: vec![None; T::LANES],
            any_rest: false,
            varies: vec![false; T::LANES],
        }
    }
}

/// `k p` as offset + sine terms + whatever else it sums: a scaled profile's sines are sine
/// terms too (their amplitudes scaled), so that a hand given in degrees (`Scale(pi / 180, ..)`)
/// takes the kernel's sine like any other.
fn split(
    p: &Profile,
    k: f64,
    offset: &mut f64,
    terms: &mut Vec<(f64, f64, f64)>,
    rest: &mut Vec<Profile>,
) {
    match p {
        Profile::Constant(c) => *offset += k * c,
        Profile::Sine {
            amplitude,
            frequency,
            phase,
            offset: o,
        } => {
            *offset += k * o;
            terms.push((k * amplitude, std::f64::consts::TAU * frequency, *phase));
        }
        Profile::SumOfSines {
            offset: o,
            terms: t,
        } => {
            *offset += k * o;
            terms.extend(t.iter().map(|&(a, w, ph)| (k * a, w, ph)));
        }
        Profile::Sum(ps) => {
            for q in ps {
                split(q, k, offset, terms, rest);
            }
        }
        Profile::Scale(s, q) => split(q, k * s, offset, terms, rest),
        other if k == 1.0 => rest.push(other.clone()),
        other => rest.push(Profile::Scale(k, Box::new(other.clone()))),
    }
}

impl<T: Real> Motion<T> {
    /// The same profile in every lane.
    pub fn new(p: &Profile) -> Self {
        let mut m = Motion::default();
        for j in 0..T::LANES {
            m.load(j, p);
        }
        m.refresh(&vec![true; T::LANES]);
        m
    }

    /// Put profile `p` in lane `j` (call [`Motion::refresh`] before evaluating).
    pub fn load(&mut self, j: usize, p: &Profile) {
        let (mut offset, mut terms, mut rest) = (0.0, Vec::new(), Vec::new());
        split(p, 1.0, &mut offset, &mut terms, &mut rest);
        self.varies[j] = !terms.is_empty() || !rest.is_empty();
        self.offset.set_lane(j, offset);
        let zero = T::splat(0.0);
        if self.terms.len() < terms.len() {
            self.terms.resize(
                terms.len(),
                Term {
                    a: zero,
                    w: zero,
                    p: zero,
                    aw: zero,
                    aww: zero,
                },
            );
        }
        for (k, slot) in self.terms.iter_mut().enumerate() {
            let (a, w, ph) = terms.get(k).copied().unwrap_or((0.0, 0.0, 0.0));
            slot.a.set_lane(j, a);
            slot.w.set_lane(j, w);
            slot.p.set_lane(j, ph);
            slot.aw.set_lane(j, a * w);
            slot.aww.set_lane(j, a * w * w);
        }
        self.rest[j] = match rest.len() {
            0 => None,
            1 => rest.pop(),
            _ => Some(Profile::Sum(rest)),
        };
    }

    /// Recompute the flags over the lanes in use.
    pub fn refresh(&mut self, active: &[bool]) {
        self.any_rest = (0..T::LANES).any(|j| active[j] && self.rest[j].is_some());
    }

    /// Does lane `j`'s profile vary in time?
    pub fn varies(&self, j: usize) -> bool {
        self.varies[j]
    }

    /// The lane's constant value (its offset), for profiles that do not vary.
    pub fn offset(&self) -> T {
        self.offset
    }

    /// Value, rate and acceleration at the lanes' times.
    #[inline(always)]
    pub fn eval(&self, t: T) -> (T, T, T) {
        self.eval_with(t, |_, term| (term.w * t + term.p).sin_cos())
    }

    /// [`Motion::eval`] with term `k`'s sine and cosine from `sin_cos(k, term)` (which must
    /// be `(term.w * t + term.p).sin_cos()`, however it is computed).
    #[inline(always)]
    fn eval_with(&self, t: T, sin_cos: impl Fn(usize, &Term<T>) -> (T, T)) -> (T, T, T) {
        let (mut v, mut d1, mut d2) = (self.offset, T::splat(0.0), T::splat(0.0));
        for (k, term) in self.terms.iter().enumerate() {
            let (s, co) = sin_cos(k, term);
            v += term.a * s;
            d1 += term.aw * co;
            d2 -= term.aww * s;
        }
        if self.any_rest {
            for j in 0..T::LANES {
                if let Some(p) = &self.rest[j] {
                    let (a, b, c) = p.eval(t.lane(j));
                    v.set_lane(j, v.lane(j) + a);
                    d1.set_lane(j, d1.lane(j) + b);
                    d2.set_lane(j, d2.lane(j) + c);
                }
            }
        }
        (v, d1, d2)
    }

    /// The value alone (torques and forces).
    #[inline(always)]
    pub fn value(&self, t: T) -> T {
        let mut v = self.offset;
        for term in &self.terms {
            let (s, _) = (term.w * t + term.p).sin_cos();
            v += term.a * s;
        }
        if self.any_rest {
            for j in 0..T::LANES {
                if let Some(p) = &self.rest[j] {
                    v.set_lane(j, v.lane(j) + p.eval(t.lane(j)).0);
                }
            }
        }
        v
    }
}

/// Most vectors of [`W`] sine terms a [`Hand`] evaluates at once (beyond: channel by channel).
const HAND_CHUNKS: usize = 8;

/// A single run's six base channels (px, py, pz, roll, pitch, yaw) with the sines of all
/// their terms computed at once, [`W`] per vector instruction, instead of one term after the
/// other: the same arithmetic per term as [`Motion::eval`] and each channel's sums in the
/// same order, so the pose is that of the channels' [`Motion`]s (and the lanes') to the bit.
#[derive(Clone, Debug)]
pub struct Hand {
    channels: [Motion<f64>; 6],
    /// Every channel's terms' `w` and `p` in one padded array (zero terms at the end).
    w: Vec<F>,
    p: Vec<F>,
    /// Where each channel's terms start in `w` and `p`.
    start: [usize; 6],
}

crate::lane_dispatch! {
    /// sin and cos of `w t + p` for each term, the kernel's sine in vectors of `W`.
    fn hand_sines(w: &[F], p: &[F], t: f64, s: &mut [F], c: &mut [F]) {
        let t = F::splat(t);
        for i in 0..w.len() {
            (s[i], c[i]) = simd::sin_cos(w[i] * t + p[i]);
        }
    }
}

impl Hand {
    pub fn new(channels: &[Profile; 6]) -> Self {
        let channels: [Motion<f64>; 6] = std::array::from_fn(|c| Motion::new(&channels[c]));
        let mut start = [0; 6];
        let (mut w, mut p) = (Vec::new(), Vec::new());
        for (c, m) in channels.iter().enumerate() {
            start[c] = w.len();
            w.extend(m.terms.iter().map(|t| t.w));
            p.extend(m.terms.iter().map(|t| t.p));
        }
        let pack = |x: Vec<f64>| -> Vec<F> {
            x.chunks(W)
                .map(|c| {
                    let mut v = F::zero();
                    v.0[..c.len()].copy_from_slice(c);
                    v
                })
                .collect()
        };
        Hand {
            channels,
            w: pack(w),
            p: pack(p),
            start,
        }
    }

    /// Each channel's value, rate and acceleration at `t`.
    #[inline]
    pub fn eval(&self, t: f64) -> [(f64, f64, f64); 6] {
        let n = self.w.len();
        if n > HAND_CHUNKS {
            return std::array::from_fn(|c| self.channels[c].eval(t));
        }
        let mut s = [F::zero(); HAND_CHUNKS];
        let mut c = [F::zero(); HAND_CHUNKS];
        hand_sines(&self.w, &self.p, t, &mut s[..n], &mut c[..n]);
        std::array::from_fn(|ch| {
            let k0 = self.start[ch];
            self.channels[ch].eval_with(t, |k, _| {
                let i = k0 + k;
                (s[i / W].0[i % W], c[i / W].0[i % W])
            })
        })
    }
}
