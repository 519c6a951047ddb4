//! Counter-based random streams and the distributions of Monte Carlo studies.
//!
//! Every random quantity of sample `i` is drawn from its own ChaCha8 stream, keyed by
//! `(seed, key)` and numbered `i` (`set_stream`): the draws of sample `i` depend only on
//! `(seed, key, i)`, never on how many samples run, in which order, on how many threads or
//! machines. `key` names what the draws are for (a disturbance component, a parameter, an initial
//! angle), so that adding or removing one component leaves every other one's draws unchanged.
//! ChaCha is a fixed, published algorithm (rand_chacha promises value stability).
//!
//! The distributions are sampled by hand from uniform doubles (rather than through `rand_distr`)
//! so that the values cannot change with a dependency upgrade.

use crate::error::{CoreError, Result};
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::TAU;

/// FNV-1a, 64 bit: a stable key from a name (the same in Python: `montecarlo._key`).
pub fn key_of(name: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.as_bytes() {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The random stream of sample `i` for the purpose `key`.
pub struct Stream(ChaCha8Rng);

impl Stream {
    pub fn new(seed: u64, key: u64, i: u64) -> Self {
        let mut bytes = [0u8; 32];
        bytes[..8].copy_from_slice(&seed.to_le_bytes());
        bytes[8..16].copy_from_slice(&key.to_le_bytes());
        let mut rng = ChaCha8Rng::from_seed(bytes);
        rng.set_stream(i);
        Stream(rng)
    }

    /// Uniform on [0, 1) with 53 random bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform on (0, 1]: safe under a logarithm.
    #[inline]
    fn uniform_open0(&mut self) -> f64 {
        1.0 - self.uniform()
    }

    /// Standard normal by Box-Muller (one value per pair of uniforms; the other is dropped so
    /// that each call consumes a fixed number of draws).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform_open0();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
    }
}

/// A distribution of one scalar (a parameter, an amplitude, an initial angle).
#[derive(Debug, Clone, PartialEq)]
pub enum Dist {
    Fixed(f64),
    Uniform {
        low: f64,
        high: f64,
    },
    Normal {
        mean: f64,
        sd: f64,
    },
    /// Normal restricted to `[low, high]` (either bound may be infinite).
    TruncNormal {
        mean: f64,
        sd: f64,
        low: f64,
        high: f64,
    },
    /// `exp(N(mu, sigma))`: the median is `exp(mu)`.
    LogNormal {
        mu: f64,
        sigma: f64,
    },
    /// Triangular on `[low, high]` with its mode at `mode`.
    Triangular {
        low: f64,
        mode: f64,
        high: f64,
    },
    /// One of the values, each equally likely (e.g. two designs, or a failure case).
    Choice(Vec<f64>),
}

/// How many normal proposals truncated sampling tries before switching method.
const TRUNC_NORMAL_TRIES: usize = 64;

impl Dist {
    /// The `(kind, numbers)` spec shared with Python (the inverse of [`Dist::from_spec`]).
    pub fn spec(&self) -> (&'static str, Vec<f64>) {
        match self {
            Dist::Fixed(v) => ("fixed", vec![*v]),
            Dist::Uniform { low, high } => ("uniform", vec![*low, *high]),
            Dist::Normal { mean, sd } => ("normal", vec![*mean, *sd]),
            Dist::TruncNormal {
                mean,
                sd,
                low,
                high,
            } => ("truncnormal", vec![*mean, *sd, *low, *high]),
            Dist::LogNormal { mu, sigma } => ("lognormal", vec![*mu, *sigma]),
            Dist::Triangular { low, mode, high } => ("triangular", vec![*low, *mode, *high]),
            Dist::Choice(v) => ("choice", v.clone()),
        }
    }

    /// From the `(kind, numbers)` spec shared with Python; `what` names it in errors.
    pub fn from_spec(what: &str, kind: &str, v: &[f64]) -> Result<Self> {
        let need = |n: usize, names: &str| -> Result<()> {
            if v.len() != n {
                Err(CoreError::invalid(
                    format!("{what} ({kind})"),
                    format!("{} numbers", v.len()),
                    format!("a {kind} distribution takes {n}: {names}"),
                ))
            } else {
                Ok(())
            }
        };
        let bad = |reason: &str| CoreError::invalid(format!("{what} ({kind})"), fmt(v), reason);
        if kind != "truncnormal" && v.iter().any(|x| !x.is_finite()) {
            return Err(bad("every number must be finite"));
        }
        if kind == "truncnormal" && v.iter().any(|x| x.is_nan()) {
            return Err(bad("no number may be NaN"));
        }
        let d = match kind {
            "fixed" => {
                need(1, "value")?;
                Dist::Fixed(v[0])
            }
            "uniform" => {
                need(2, "low, high")?;
                if !(v[1] >= v[0]) {
                    return Err(bad("needs low <= high"));
                }
                Dist::Uniform {
                    low: v[0],
                    high: v[1],
                }
            }
            "normal" => {
                need(2, "mean, sd")?;
                if !(v[1] >= 0.0) {
                    return Err(bad("needs sd >= 0"));
                }
                Dist::Normal {
                    mean: v[0],
                    sd: v[1],
                }
            }
            "truncnormal" => {
                need(4, "mean, sd, low, high")?;
                if !v[0].is_finite() || !v[1].is_finite() || !(v[1] >= f64::MIN_POSITIVE) {
                    return Err(bad(
                        "needs a finite mean and a finite sd > 0 (at least 2.2e-308); for a \
                         fixed value use fixed(value)",
                    ));
                }
                if !(v[3] > v[2]) {
                    return Err(bad(
                        "needs low < high (an empty or one-point window has no distribution); \
                         for a fixed value use fixed(value)",
                    ));
                }
                let (za, zb) = ((v[2] - v[0]) / v[1], (v[3] - v[0]) / v[1]);
                if (v[2].is_finite() && !za.is_finite())
                    || (v[3].is_finite() && !zb.is_finite())
                    || !(zb > za)
                {
                    return Err(bad(
                        "the window lies too far from the mean in units of sd (more than about \
                         1e308 sd, or narrower than the rounding of sd) for a truncated normal: \
                         widen sd, or use uniform(low, high) for a window this far out",
                    ));
                }
                Dist::TruncNormal {
                    mean: v[0],
                    sd: v[1],
                    low: v[2],
                    high: v[3],
                }
            }
            "lognormal" => {
                need(2, "mu, sigma")?;
                if !(v[1] >= 0.0) {
                    return Err(bad("needs sigma >= 0"));
                }
                Dist::LogNormal {
                    mu: v[0],
                    sigma: v[1],
                }
            }
            "triangular" => {
                need(3, "low, mode, high")?;
                if !(v[0] <= v[1] && v[1] <= v[2] && v[0] < v[2]) {
                    return Err(bad("needs low <= mode <= high and low < high"));
                }
                Dist::Triangular {
                    low: v[0],
                    mode: v[1],
                    high: v[2],
                }
            }
            "choice" => {
                if v.is_empty() {
                    return Err(bad("needs at least one value"));
                }
                Dist::Choice(v.to_vec())
            }
            other => {
                return Err(CoreError::invalid(
                    format!("{what} distribution"),
                    other,
                    "expected fixed, uniform, normal, truncnormal, lognormal, triangular or \
                     choice",
                ))
            }
        };
        Ok(d)
    }

    pub fn sample(&self, s: &mut Stream) -> f64 {
        match self {
            Dist::Fixed(v) => *v,
            Dist::Uniform { low, high } => low + (high - low) * s.uniform(),
            Dist::Normal { mean, sd } => mean + sd * s.normal(),
            Dist::LogNormal { mu, sigma } => (mu + sigma * s.normal()).exp(),
            Dist::Triangular { low, mode, high } => {
                let u = s.uniform();
                let fc = (mode - low) / (high - low);
                if u < fc {
                    low + ((high - low) * (mode - low) * u).sqrt()
                } else {
                    high - ((high - low) * (high - mode) * (1.0 - u)).sqrt()
                }
            }
            Dist::Choice(vals) => {
                let k = ((s.uniform() * vals.len() as f64) as usize).min(vals.len() - 1);
                vals[k]
            }
            Dist::TruncNormal {
                mean,
                sd,
                low,
                high,
            } => trunc_normal(s, *mean, *sd, *low, *high),
        }
    }
}

fn fmt(v: &[f64]) -> String {
    format!("{v:?}")
}

/// Normal(mean, sd) restricted to [low, high]: plain rejection while it accepts often enough
/// (the common case, a window holding a good part of the mass); then a sampler that works
/// anywhere, however far in a tail the window lies ([`trunc_std_normal`]).
fn trunc_normal(s: &mut Stream, mean: f64, sd: f64, low: f64, high: f64) -> f64 {
    for _ in 0..TRUNC_NORMAL_TRIES {
        let x = mean + sd * s.normal();
        if x >= low && x <= high && x.is_finite() {
            return x;
        }
    }
    // Standardised bounds; `from_spec` made sure that finite bounds stay finite here.
    let (a, b) = ((low - mean) / sd, (high - mean) / sd);
    (mean + sd * trunc_std_normal(s, a, b)).clamp(low, high)
}

/// Proposals a truncated sampler may draw before it gives up and keeps its last proposal (which
/// lies in the window). Every proposal below is accepted with probability at least about 0.3,
/// so this bound is never reached in practice; it only guarantees that no draw can loop.
const TRUNC_MAX_PROPOSALS: usize = 10_000;

/// The standard normal restricted to `[a, b]` (`a < b`, either may be infinite), accepting with
/// probability bounded away from 0 wherever the window lies:
/// - a window holding 0 and wider than sqrt(2 pi): plain normal rejection (accepts > 0.48);
/// - a narrower window holding 0: a uniform proposal under the envelope exp(0) (accepts > 0.5);
/// - a window in one tail (mirrored to `[a, b]` with `a >= 0`): Robert's (1995) exponential
///   proposal of rate `alpha = (a + sqrt(a^2 + 4)) / 2`, itself truncated to `[a, b]` by its
///   inverse distribution function, accepted with `exp(((z* - alpha)^2 - (z - alpha)^2) / 2)`
///   where `z*` is the point of the window nearest `alpha`. Every quantity stays finite for
///   `a` up to 1e308 (no `a^2`, no difference of large squares).
fn trunc_std_normal(s: &mut Stream, a: f64, b: f64) -> f64 {
    if a < 0.0 && b > 0.0 {
        if b - a > (TAU).sqrt() {
            let mut z = 0.0;
            for _ in 0..TRUNC_MAX_PROPOSALS {
                z = s.normal();
                if z >= a && z <= b {
                    break;
                }
            }
            return z.clamp(a, b);
        }
        let mut z = 0.0;
        for _ in 0..TRUNC_MAX_PROPOSALS {
            z = a + (b - a) * s.uniform();
            if s.uniform() <= (-0.5 * z * z).exp() {
                break;
            }
        }
        return z;
    }
    // One tail: mirror the left one onto the right.
    let (lo, hi, sign) = if a >= 0.0 {
        (a, b, 1.0)
    } else {
        (-b, -a, -1.0)
    };
    // alpha = (lo + sqrt(lo^2 + 4)) / 2 without overflow for large lo.
    let alpha = if lo > 1.0 {
        0.5 * lo * (1.0 + (1.0 + 4.0 / lo / lo).sqrt())
    } else {
        0.5 * (lo + (lo * lo + 4.0).sqrt())
    };
    // Probability mass of the exponential proposal inside [lo, hi] (1 for an infinite window).
    let mass = -(-alpha * (hi - lo)).exp_m1();
    let zs = alpha.clamp(lo, hi);
    let mut z = lo;
    for _ in 0..TRUNC_MAX_PROPOSALS {
        z = (lo - (-s.uniform() * mass).ln_1p() / alpha).min(hi);
        let (dz, ds) = (z - alpha, zs - alpha);
        if s.uniform() <= (0.5 * (ds - dz) * (ds + dz)).exp() {
            break;
        }
    }
    sign * z
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spec_reads_back_as_the_same_distribution() {
        for d in [
            Dist::Fixed(0.5),
            Dist::Uniform {
                low: -1.0,
                high: 2.0,
            },
            Dist::Normal { mean: 1.0, sd: 0.1 },
            Dist::TruncNormal {
                mean: 0.0,
                sd: 1.0,
                low: f64::NEG_INFINITY,
                high: 0.5,
            },
            Dist::LogNormal {
                mu: -2.0,
                sigma: 0.3,
            },
            Dist::Triangular {
                low: 0.0,
                mode: 0.1,
                high: 0.4,
            },
            Dist::Choice(vec![0.0, 0.03]),
        ] {
            let (kind, nums) = d.spec();
            assert_eq!(Dist::from_spec("d", kind, &nums).unwrap(), d);
        }
    }

    fn moments(d: &Dist, n: usize) -> (f64, f64, f64, f64) {
        let mut s = Stream::new(1, 2, 3);
        let xs: Vec<f64> = (0..n).map(|_| d.sample(&mut s)).collect();
        let m = xs.iter().sum::<f64>() / n as f64;
        let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n as f64;
        let lo = xs.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        (m, v.sqrt(), lo, hi)
    }

    #[test]
    fn streams_depend_only_on_seed_key_and_index() {
        let a: Vec<f64> = {
            let mut s = Stream::new(7, key_of("tremor"), 41);
            (0..5).map(|_| s.uniform()).collect()
        };
        // Creating other streams first changes nothing.
        let _ = Stream::new(7, key_of("tremor"), 40).uniform();
        let mut s = Stream::new(7, key_of("tremor"), 41);
        let b: Vec<f64> = (0..5).map(|_| s.uniform()).collect();
        assert_eq!(a, b);
        let mut o = Stream::new(7, key_of("walking"), 41);
        assert_ne!(a[0], o.uniform());
        let mut o = Stream::new(8, key_of("tremor"), 41);
        assert_ne!(a[0], o.uniform());
        assert_eq!(key_of(""), 0xcbf29ce484222325);
        assert_eq!(key_of("a"), 0xaf63dc4c8601ec8c);
    }

    #[test]
    fn distributions_have_their_moments() {
        let n = 200_000;
        let (m, sd, _, _) = moments(&Dist::Normal { mean: 2.0, sd: 0.5 }, n);
        assert!(
            (m - 2.0).abs() < 0.01 && (sd - 0.5).abs() < 0.01,
            "{m} {sd}"
        );
        let (m, _, lo, hi) = moments(
            &Dist::Uniform {
                low: -1.0,
                high: 3.0,
            },
            n,
        );
        assert!((m - 1.0).abs() < 0.02 && lo >= -1.0 && hi < 3.0);
        let tri = Dist::Triangular {
            low: 0.0,
            mode: 1.0,
            high: 4.0,
        };
        let (m, _, lo, hi) = moments(&tri, n);
        assert!(
            (m - 5.0 / 3.0).abs() < 0.02 && lo >= 0.0 && hi <= 4.0,
            "{m}"
        );
        let tn = Dist::TruncNormal {
            mean: 0.0,
            sd: 1.0,
            low: 0.0,
            high: f64::INFINITY,
        };
        let (m, _, lo, _) = moments(&tn, n);
        // Half-normal mean sqrt(2/pi).
        assert!((m - 0.797_884_56).abs() < 0.01 && lo >= 0.0, "{m}");
        // A far tail and a narrow far interval (the fallback samplers).
        let tail = Dist::TruncNormal {
            mean: 0.0,
            sd: 1.0,
            low: 6.0,
            high: f64::INFINITY,
        };
        let (m, _, lo, _) = moments(&tail, 20_000);
        assert!(lo >= 6.0 && (m - 6.158).abs() < 0.02, "{m}");
        let far = Dist::TruncNormal {
            mean: 0.0,
            sd: 1.0,
            low: -9.0,
            high: -8.0,
        };
        let (_, _, lo, hi) = moments(&far, 2_000);
        assert!(lo >= -9.0 && hi <= -8.0);
        let (m, _, lo, hi) = moments(&Dist::Choice(vec![1.0, 2.0]), n);
        assert!((m - 1.5).abs() < 0.01 && lo == 1.0 && hi == 2.0);
    }

    #[test]
    fn bad_specs_are_refused() {
        assert!(Dist::from_spec("mc", "uniform", &[2.0, 1.0]).is_err());
        assert!(Dist::from_spec("mc", "normal", &[0.0]).is_err());
        assert!(Dist::from_spec("mc", "normal", &[0.0, -1.0]).is_err());
        assert!(Dist::from_spec("mc", "gamma", &[1.0]).is_err());
        assert!(Dist::from_spec("mc", "truncnormal", &[0.0, 1.0, 1.0, 0.0]).is_err());
        assert!(Dist::from_spec("mc", "truncnormal", &[0.0, 1.0, 0.0, f64::INFINITY]).is_ok());
        let e = Dist::from_spec("params.mc", "uniform", &[1.0, f64::NAN]).unwrap_err();
        assert!(e.to_string().contains("params.mc"), "{e}");
        // Degenerate truncated normals: no sd, a subnormal sd, an empty window, a window more
        // than 1e308 sd away.
        for v in [
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 1e-310, 0.0, 1.0],
            [0.0, 1.0, 1.0, 1.0],
            [0.0, 1e-300, 1e10, 2e10],
            [0.0, 1.0, f64::INFINITY, f64::INFINITY],
        ] {
            assert!(Dist::from_spec("h0", "truncnormal", &v).is_err(), "{v:?}");
        }
    }

    /// The windows of issue 12 that made the old sampler loop forever: far tails, one-sided
    /// and two-sided, and a window 1e300 sd away. Each draw ends, inside its window, near
    /// the window's near edge (the conditional law concentrates there).
    #[test]
    fn truncated_normal_samples_far_tails() {
        for (v, near) in [
            ([0.0, 1.0, 40.0, 1e12], 40.0),
            ([0.0, 1.0, 1e300, f64::INFINITY], 1e300),
            ([0.0, 1e-300, 1.0, 2.0], 1.0),
            ([0.0, 1.0, -1e12, -40.0], -40.0),
            ([0.0, 1.0, 40.0, 40.001], 40.0),
            ([5.0, 2.0, -f64::INFINITY, -1e200], -1e200),
        ] {
            let d = Dist::from_spec("x", "truncnormal", &v).unwrap();
            let mut s = Stream::new(3, 4, 5);
            for _ in 0..2_000 {
                let x = d.sample(&mut s);
                assert!(x >= v[2] && x <= v[3], "{v:?}: {x}");
                // Beyond a far edge a the excess is about exponential with mean sd / a.
                assert!((x - near).abs() <= 1e-6 * near.abs() + 0.5, "{v:?}: {x}");
            }
        }
        // Far-tail moments: mean of Z | Z > a is about a + 1/a for large a.
        let d = Dist::from_spec("x", "truncnormal", &[0.0, 1.0, 40.0, f64::INFINITY]).unwrap();
        let mut s = Stream::new(1, 1, 1);
        let m = (0..20_000).map(|_| d.sample(&mut s)).sum::<f64>() / 20_000.0;
        let exact = 40.0 + 1.0 / 40.0 - 2.0 / 40f64.powi(3);
        assert!((m - exact).abs() < 1e-3, "{m} vs {exact}");
        // A narrow window straddling 0 and a wide one: the two central samplers.
        for (lo, hi) in [(-0.01, 0.02), (-3.0, 50.0)] {
            let x = trunc_std_normal(&mut s, lo, hi);
            assert!(x >= lo && x <= hi);
        }
    }
}
