//! Time profiles as the kernel evaluates them, for one sample (`f64`) or a lane per sample:
//! a profile is split into an offset, sine terms (evaluated with the kernel's sine, all lanes at
//! once) and a remainder of any other profiles (recorded splines, polynomials, steps), which
//! each lane evaluates with [`Profile::eval`]. Single runs and lanes evaluate the same split
//! with the same arithmetic, so they read the same hand motion and torques to the bit.

use crate::kernel::simd::{self, F, W};
use crate::kernel::Real;
use crate::model::profile::Profile;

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
        let (mut v, mut d1, mut d2) = (self.offset, T::splat(0.0), T::splat(0.0));
        for term in &self.terms {
            let (s, co) = (term.w * t + term.p).sin_cos();
            v += term.a * s;
            d1 += term.aw * co;
            d2 -= term.aww * s;
        }
        self.add_rest(t, v, d1, d2)
    }

    /// The remainder's value, rate and acceleration added to the sine terms' sums.
    #[inline(always)]
    fn add_rest(&self, t: T, mut v: T, mut d1: T, mut d2: T) -> (T, T, T) {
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
const HAND_CHUNKS: usize = 4;

/// A single run's six base channels (px, py, pz, roll, pitch, yaw) with the sines of all
/// their terms, and the terms' products `a s`, `a w c` and `a w^2 s`, computed at once, [`W`]
/// per vector instruction, instead of one term after the other: the same arithmetic per term
/// as [`Motion::eval`] and each channel's sums in the same order, so the pose is that of the
/// channels' [`Motion`]s (and the lanes') to the bit.
#[derive(Clone, Debug)]
pub struct Hand {
    channels: [Motion<f64>; 6],
    /// Every channel's terms in one padded array (zero terms at the end).
    terms: Vec<Term<F>>,
    /// Where each channel's terms start.
    start: [usize; 6],
}

crate::lane_dispatch! {
    /// Each term's `a sin(w t + p)`, `a w cos(w t + p)` and `a w w sin(w t + p)` (the
    /// kernel's sine in vectors of `W`), term by term into `v`, `d1` and `d2`.
    fn hand_terms(terms: &[Term<F>], t: f64, v: &mut [f64], d1: &mut [f64], d2: &mut [f64]) {
        let t = F::splat(t);
        for (i, term) in terms.iter().enumerate() {
            let (s, c) = simd::sin_cos(term.w * t + term.p);
            v[i * W..(i + 1) * W].copy_from_slice(&(term.a * s).0);
            d1[i * W..(i + 1) * W].copy_from_slice(&(term.aw * c).0);
            d2[i * W..(i + 1) * W].copy_from_slice(&(term.aww * s).0);
        }
    }
}

impl Hand {
    pub fn new(channels: &[Profile; 6]) -> Self {
        let channels: [Motion<f64>; 6] = std::array::from_fn(|c| Motion::new(&channels[c]));
        let mut start = [0; 6];
        let mut flat: Vec<Term<f64>> = Vec::new();
        for (c, m) in channels.iter().enumerate() {
            start[c] = flat.len();
            flat.extend_from_slice(&m.terms);
        }
        let zero = F::zero();
        let terms = flat
            .chunks(W)
            .map(|chunk| {
                let mut v = Term {
                    a: zero,
                    w: zero,
                    p: zero,
                    aw: zero,
                    aww: zero,
                };
                for (j, t) in chunk.iter().enumerate() {
                    (v.a.0[j], v.w.0[j], v.p.0[j]) = (t.a, t.w, t.p);
                    (v.aw.0[j], v.aww.0[j]) = (t.aw, t.aww);
                }
                v
            })
            .collect();
        Hand {
            channels,
            terms,
            start,
        }
    }

    /// Each channel's value, rate and acceleration at `t`.
    #[inline]
    pub fn eval(&self, t: f64) -> [(f64, f64, f64); 6] {
        let mut out = [(0.0, 0.0, 0.0); 6];
        if self.terms.len() > HAND_CHUNKS {
            for (o, m) in out.iter_mut().zip(&self.channels) {
                *o = m.eval(t);
            }
            return out;
        }
        let mut v = [0.0; HAND_CHUNKS * W];
        let mut d1 = [0.0; HAND_CHUNKS * W];
        let mut d2 = [0.0; HAND_CHUNKS * W];
        hand_terms(&self.terms, t, &mut v, &mut d1, &mut d2);
        for ((o, m), &k0) in out.iter_mut().zip(&self.channels).zip(&self.start) {
            // Motion::eval's sums, in its order.
            let (mut sv, mut s1, mut s2) = (m.offset, 0.0, 0.0);
            for k in k0..k0 + m.terms.len() {
                sv += v[k];
                s1 += d1[k];
                s2 -= d2[k];
            }
            *o = m.add_rest(t, sv, s1, s2);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sines(n: usize, seed: f64) -> Profile {
        let nums: Vec<f64> = std::iter::once(0.01 * seed)
            .chain((0..n).flat_map(|k| {
                let k = k as f64 + seed;
                [0.3 / (1.0 + k), 0.7 + 1.3 * k, 0.4 * k]
            }))
            .collect();
        Profile::from_spec("sum_of_sines", &nums, vec![]).unwrap()
    }

    #[test]
    fn a_hand_is_its_channels_motions_bit_for_bit() {
        let deg = std::f64::consts::PI / 180.0;
        let hands: Vec<[Profile; 6]> = vec![
            // The stabilised scenario's shape: three sines a channel, rotations in degrees.
            [
                sines(3, 1.0),
                sines(3, 2.0),
                sines(3, 3.0),
                Profile::Scale(deg, Box::new(sines(3, 4.0))),
                Profile::Scale(deg, Box::new(sines(3, 5.0))),
                Profile::Scale(deg, Box::new(sines(3, 6.0))),
            ],
            // Uneven channels, a remainder (polynomial, spline) and constants.
            [
                Profile::Constant(0.2),
                Profile::Sum(vec![
                    sines(5, 0.5),
                    Profile::Polynomial(vec![0.1, -0.2, 0.03]),
                ]),
                Profile::Scale(-2.0, Box::new(Profile::sine(0.1, 3.0, 0.2, 0.05))),
                Profile::Spline(
                    crate::model::profile::CubicSpline::natural(
                        &[0.0, 1.0, 2.0],
                        &[0.0, 0.3, -0.1],
                    )
                    .unwrap(),
                ),
                Profile::default(),
                sines(11, 0.25),
            ],
            // More terms than one call takes: channel by channel.
            std::array::from_fn(|c| sines(12, c as f64)),
        ];
        for chans in &hands {
            let hand = Hand::new(chans);
            let motions: [Motion<f64>; 6] = std::array::from_fn(|c| Motion::new(&chans[c]));
            for t in [0.0, 1e-3, 0.3712, 2.5, -4.25, 1e5, 3e6] {
                let got = hand.eval(t);
                for (c, m) in motions.iter().enumerate() {
                    let want = m.eval(t);
                    let bits = |x: (f64, f64, f64)| (x.0.to_bits(), x.1.to_bits(), x.2.to_bits());
                    assert_eq!(bits(got[c]), bits(want), "channel {c} at t = {t}");
                }
            }
        }
    }

    #[test]
    fn a_scaled_profile_splits_into_scaled_sine_terms() {
        let deg = std::f64::consts::PI / 180.0;
        let inner = sines(3, 1.5);
        let m = Motion::<f64>::new(&Profile::Scale(deg, Box::new(inner.clone())));
        assert!(m.rest[0].is_none(), "no remainder left for Profile::eval");
        assert_eq!(m.terms.len(), 3);
        for t in [0.0, 0.2, 1.7, 40.0] {
            let (a, b, c) = inner.eval(t);
            let (v, d1, d2) = m.eval(t);
            // Scaling each term instead of the sum: the same numbers to rounding.
            for (x, y) in [(v, deg * a), (d1, deg * b), (d2, deg * c)] {
                assert!(
                    (x - y).abs() <= 1e-15 * (1.0 + y.abs()),
                    "{x} vs {y} at t = {t}"
                );
            }
        }
    }
}
