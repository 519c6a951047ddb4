//! Time profiles as the kernel evaluates them, for one sample (`f64`) or a lane per sample:
//! a profile is split into an offset, sine terms (evaluated with the kernel's sine, all lanes at
//! once) and a remainder of any other profiles (recorded splines, polynomials, steps), which
//! each lane evaluates with [`Profile::eval`]. Single runs and lanes evaluate the same split
//! with the same arithmetic, so they read the same hand motion and torques to the bit.

use super::Real;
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
        let (mut v, mut d1, mut d2) = (self.offset, T::splat(0.0), T::splat(0.0));
        for term in &self.terms {
            let (s, co) = (term.w * t + term.p).sin_cos();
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
