//! Hand motion as prescribed 6-DOF base motion: band-limited components, each a sum of sines
//! with random frequencies, phases and amplitudes, so that position, velocity and acceleration
//! are exact and smooth. The figures and their sources are in `gimbal_rs.montecarlo`'s docs.

use crate::error::{CoreError, Result};
use crate::model::base::CHANNEL_NAMES;
use crate::model::profile::Profile;
use crate::random::{Dist, Stream};
use std::f64::consts::TAU;

/// What a component's amplitude measures on each of its channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// The sum of the terms' displacement amplitudes (m or rad): a bound on the peak
    /// displacement that long runs approach.
    Displacement,
    /// The sum of the terms' acceleration amplitudes (m/s^2 or rad/s^2), likewise a peak bound.
    Acceleration,
}

/// Where a component's frequencies come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Freq {
    /// `terms` sines, each with a frequency uniform in `[low, high]` Hz and a weight uniform in
    /// `[0.25, 1]` (normalised so the weights add up to one).
    Band { low: f64, high: f64, terms: usize },
    /// A fundamental drawn once per sample (shared by the component's channels) and its
    /// multiples `(multiple, relative amplitude)`, e.g. the harmonics of the gait.
    Harmonics {
        fundamental: Dist,
        multiples: Vec<(f64, f64)>,
    },
    /// A constant offset (a mean tilt of the hand): the amplitude itself, no sine.
    Constant,
}

/// One band-limited component of the hand's motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Component {
    /// Stream key (from the component's name): its draws are independent of the others'.
    pub key: u64,
    pub name: String,
    /// Channel indices 0..6: px, py, pz, roll, pitch, yaw.
    pub channels: Vec<usize>,
    pub freq: Freq,
    /// Amplitude on each channel, drawn independently per channel.
    pub amplitude: Dist,
    pub quantity: Quantity,
}

impl Component {
    pub fn validate(&self) -> Result<()> {
        let what = |f: &str| format!("disturbance.{}.{f}", self.name);
        if self.channels.is_empty() {
            return Err(CoreError::invalid(
                what("channels"),
                "[]",
                "name at least one of px, py, pz, roll, pitch, yaw",
            ));
        }
        if let Some(c) = self.channels.iter().find(|c| **c >= 6) {
            return Err(CoreError::invalid(
                what("channels"),
                c,
                "channel indices are 0..6 (px, py, pz, roll, pitch, yaw)",
            ));
        }
        match &self.freq {
            Freq::Band { low, high, terms } => {
                if !(*low > 0.0 && high >= low && high.is_finite()) {
                    return Err(CoreError::invalid(
                        what("band"),
                        format!(
                            "[{}, {}]",
                            crate::error::exact(*low),
                            crate::error::exact(*high)
                        ),
                        "needs 0 < low <= high (Hz)",
                    ));
                }
                if *terms == 0 {
                    return Err(CoreError::invalid(what("terms"), 0, "must be >= 1"));
                }
            }
            Freq::Harmonics { multiples, .. } => {
                if multiples.is_empty()
                    || multiples
                        .iter()
                        .any(|(m, r)| !(*m > 0.0) || !m.is_finite() || !(*r >= 0.0))
                {
                    return Err(CoreError::invalid(
                        what("harmonics"),
                        format!("{multiples:?}"),
                        "give (multiple > 0, relative amplitude >= 0) pairs",
                    ));
                }
                if multiples.iter().map(|(_, r)| r).sum::<f64>() <= 0.0 {
                    return Err(CoreError::invalid(
                        what("harmonics"),
                        format!("{multiples:?}"),
                        "the relative amplitudes add up to zero",
                    ));
                }
            }
            Freq::Constant => {}
        }
        Ok(())
    }

    /// Append this component's sine terms `(amplitude, angular frequency, phase)` (and constant
    /// offsets) for sample `i` to the six channels.
    pub fn draw(&self, seed: u64, i: u64, out: &mut [Channel; 6]) {
        let mut s = Stream::new(seed, self.key, i);
        let f0 = match &self.freq {
            Freq::Harmonics { fundamental, .. } => fundamental.sample(&mut s),
            _ => 0.0,
        };
        for &c in &self.channels {
            let amp = self.amplitude.sample(&mut s);
            let ch = &mut out[c];
            match &self.freq {
                Freq::Constant => ch.offset += amp,
                Freq::Band { low, high, terms } => {
                    let mut w = [0.0f64; 64];
                    let n = (*terms).min(w.len());
                    let mut f = [0.0f64; 64];
                    let mut ph = [0.0f64; 64];
                    for k in 0..n {
                        f[k] = low + (high - low) * s.uniform();
                        w[k] = 0.25 + 0.75 * s.uniform();
                        ph[k] = TAU * s.uniform();
                    }
                    let total: f64 = w[..n].iter().sum();
                    for k in 0..n {
                        let omega = TAU * f[k];
                        ch.terms
                            .push((self.scale(amp * w[k] / total, omega), omega, ph[k]));
                    }
                }
                Freq::Harmonics { multiples, .. } => {
                    let total: f64 = multiples.iter().map(|(_, r)| r).sum();
                    for (m, r) in multiples {
                        let omega = TAU * f0 * m;
                        let phase = TAU * s.uniform();
                        if *r > 0.0 {
                            ch.terms
                                .push((self.scale(amp * r / total, omega), omega, phase));
                        }
                    }
                }
            }
        }
    }

    /// A term's displacement amplitude from its share of the component's amplitude.
    #[inline]
    fn scale(&self, a: f64, omega: f64) -> f64 {
        match self.quantity {
            Quantity::Displacement => a,
            Quantity::Acceleration => a / (omega * omega),
        }
    }
}

/// One channel's drawn motion before it becomes a profile.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Channel {
    pub offset: f64,
    pub terms: Vec<(f64, f64, f64)>,
}

/// The hand's motion model: components plus an optional recorded table per channel.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Disturbance {
    pub components: Vec<Component>,
    /// Played under the components (splines of a recorded motion table, or any profile).
    pub recorded: Option<Box<[Profile; 6]>>,
}

impl Disturbance {
    pub fn validate(&self) -> Result<()> {
        for c in &self.components {
            c.validate()?;
        }
        if let Some(rec) = &self.recorded {
            for (p, name) in rec.iter().zip(CHANNEL_NAMES) {
                if p.is_discontinuous() {
                    return Err(CoreError::invalid(
                        format!("recorded motion channel {name}"),
                        "a step or pulse",
                        "base motion must be twice differentiable",
                    ));
                }
            }
        }
        Ok(())
    }

    /// The six channel profiles (px, py, pz, roll, pitch, yaw) of sample `i`.
    pub fn channels(&self, seed: u64, i: u64) -> [Profile; 6] {
        let mut ch: [Channel; 6] = Default::default();
        for c in &self.components {
            c.draw(seed, i, &mut ch);
        }
        std::array::from_fn(|k| {
            let Channel { offset, terms } = std::mem::take(&mut ch[k]);
            let drawn = if terms.is_empty() {
                Profile::Constant(offset)
            } else {
                Profile::SumOfSines { offset, terms }
            };
            match &self.recorded {
                None => drawn,
                Some(rec) if drawn == Profile::Constant(0.0) => rec[k].clone(),
                Some(rec) => Profile::Sum(vec![rec[k].clone(), drawn]),
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::key_of;

    fn tremor() -> Component {
        Component {
            key: key_of("tremor"),
            name: "tremor".into(),
            channels: vec![0, 1, 2],
            freq: Freq::Band {
                low: 6.0,
                high: 12.0,
                terms: 3,
            },
            amplitude: Dist::Fixed(0.1),
            quantity: Quantity::Acceleration,
        }
    }

    #[test]
    fn amplitudes_bound_the_peak_and_frequencies_stay_in_band() {
        let d = Disturbance {
            components: vec![tremor()],
            recorded: None,
        };
        let ch = d.channels(3, 17);
        for p in &ch[..3] {
            let Profile::SumOfSines { terms, .. } = p else {
                panic!("{p:?}")
            };
            let acc: f64 = terms.iter().map(|(a, w, _)| a * w * w).sum();
            assert!((acc - 0.1).abs() < 1e-12, "{acc}");
            for (_, w, _) in terms {
                let f = w / TAU;
                assert!((6.0..=12.0).contains(&f), "{f}");
            }
            let peak = (0..20_000)
                .map(|k| p.eval(k as f64 * 1e-3).2.abs())
                .fold(0.0, f64::max);
            assert!(peak <= 0.1 + 1e-12 && peak > 0.05, "{peak}");
        }
        assert_eq!(ch[3], Profile::Constant(0.0));
        // Same (seed, i), same motion; another i, another motion.
        assert_eq!(d.channels(3, 17), ch);
        assert_ne!(d.channels(3, 18), ch);
    }

    #[test]
    fn harmonics_share_one_fundamental() {
        let c = Component {
            key: key_of("walking"),
            name: "walking".into(),
            channels: vec![2, 4],
            freq: Freq::Harmonics {
                fundamental: Dist::Uniform {
                    low: 1.8,
                    high: 2.2,
                },
                multiples: vec![(1.0, 1.0), (2.0, 0.3)],
            },
            amplitude: Dist::Fixed(0.02),
            quantity: Quantity::Displacement,
        };
        let d = Disturbance {
            components: vec![c],
            recorded: None,
        };
        let ch = d.channels(1, 0);
        let (Profile::SumOfSines { terms: a, .. }, Profile::SumOfSines { terms: b, .. }) =
            (&ch[2], &ch[4])
        else {
            panic!()
        };
        assert_eq!(a[0].1, b[0].1);
        assert!((a[1].1 - 2.0 * a[0].1).abs() < 1e-12);
        assert!((a[0].0 + a[1].0 - 0.02).abs() < 1e-15);
    }
}
