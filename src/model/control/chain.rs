//! The firmware's signal chain on an attitude law's rate path, evaluated at the control rate:
//! a gyro low-pass and up to three notches on the gyro (camera axes), a low-pass on the
//! derivative term, and the follow target's shaping (deadband, expo, speed limit). Each filter
//! is one biquad in direct form I,
//! `y[n] = b0 x[n] + b1 x[n-1] + b2 x[n-2] - a1 y[n-1] - a2 y[n-2]`, designed by the bilinear
//! transform prewarped at its cutoff or centre (docs/MODEL.md, "The signal chain"); an absent
//! filter is the identity and is not evaluated.

use crate::error::{CoreError, Result};
use crate::kernel::Real;

/// A low-pass filter: first order (`q` unused) or second order with quality factor `q`
/// (`1/sqrt(2)`: Butterworth), cutoff in Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass {
    pub order: u8,
    pub cutoff: f64,
    pub q: f64,
}

/// A notch: centre and width (Hz; Q = centre / width) and depth at the centre (dB, <= 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Notch {
    pub centre: f64,
    pub width: f64,
    pub depth: f64,
}

/// Most notches on the gyro.
pub const MAX_NOTCHES: usize = 3;

/// The chain's filters: the gyro low-pass, the notches, the D-term low-pass ([`STAGES`]).
pub const STAGES: usize = 2 + MAX_NOTCHES;
/// The stage of the D-term low-pass (the others act on the gyro, in order).
pub const DTERM: usize = STAGES - 1;

/// A biquad's coefficients `[b0, b1, b2, a1, a2]` (a0 normalised to 1).
pub type Coef = [f64; 5];
/// The identity filter.
pub const IDENTITY: Coef = [1.0, 0.0, 0.0, 0.0, 0.0];

/// The follow target's shaping of the heading error `e = psi_H - psi_f` (radians): a
/// deadband, then the expo curve `pi ((1 - x) n + x n^3)` of `n = e / pi`, then the target's
/// speed limit (rad/s) on its step. Zero deadband and expo and an infinite speed: none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowShape {
    pub deadband: f64,
    pub expo: f64,
    pub speed: f64,
}

impl Default for FollowShape {
    fn default() -> Self {
        FollowShape {
            deadband: 0.0,
            expo: 0.0,
            speed: f64::INFINITY,
        }
    }
}

impl FollowShape {
    /// Some shaping is on.
    pub fn active(&self) -> bool {
        self.deadband != 0.0 || self.expo != 0.0 || self.speed != f64::INFINITY
    }

    /// The shaped heading error (deadband, then expo).
    pub fn error(&self, e: f64) -> f64 {
        use std::f64::consts::PI;
        let d = (e.abs() - self.deadband).max(0.0).copysign(e);
        let n = d / PI;
        PI * ((1.0 - self.expo) * n + self.expo * n * n * n)
    }
}

/// An attitude law's signal chain (all off by default: today's law).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Chain {
    pub gyro: Option<LowPass>,
    pub notches: Vec<Notch>,
    pub dterm: Option<LowPass>,
    pub follow: FollowShape,
}

impl Chain {
    /// Some filter is on.
    pub fn filtered(&self) -> bool {
        self.gyro.is_some() || !self.notches.is_empty() || self.dterm.is_some()
    }

    /// The stages' coefficients at sample period `dt` (identity where a filter is absent).
    pub fn coefficients(&self, dt: f64) -> [Coef; STAGES] {
        let mut c = [IDENTITY; STAGES];
        if let Some(lp) = &self.gyro {
            c[0] = lp.coefficients(dt);
        }
        for (k, n) in self.notches.iter().enumerate() {
            c[1 + k] = n.coefficients(dt);
        }
        if let Some(lp) = &self.dterm {
            c[DTERM] = lp.coefficients(dt);
        }
        c
    }

    /// Every filter in its domain at control rate `rate` (None: continuous, which refuses
    /// filters: they are discrete), and the follow shaping's numbers.
    pub fn validate(&self, rate: Option<f64>) -> Result<()> {
        let f = &self.follow;
        if !(f.deadband >= 0.0) || !f.deadband.is_finite() {
            return Err(CoreError::invalid(
                "controller.follow_deadband",
                f.deadband,
                "must be a finite angle >= 0 rad",
            ));
        }
        if !(0.0..=1.0).contains(&f.expo) {
            return Err(CoreError::invalid(
                "controller.follow_expo",
                f.expo,
                "must be in [0, 1] (0: linear, 1: cubic)",
            ));
        }
        if !(f.speed > 0.0) {
            return Err(CoreError::invalid(
                "controller.follow_speed",
                f.speed,
                "must be a speed > 0 rad/s (inf: no limit)",
            ));
        }
        if self.notches.len() > MAX_NOTCHES {
            return Err(CoreError::invalid(
                "controller.notches",
                format!("{} notches", self.notches.len()),
                format!("give at most {MAX_NOTCHES}"),
            ));
        }
        if !self.filtered() {
            return Ok(());
        }
        let Some(rate) = rate else {
            return Err(CoreError::invalid(
                "controller.rate",
                "None (continuous)",
                "the gyro, D-term and notch filters are discrete (evaluated at the control \
                 rate): give a control rate (e.g. 1000 Hz)",
            ));
        };
        let nyq = rate / 2.0;
        for (name, lp) in [("gyro_lowpass", &self.gyro), ("dterm_lowpass", &self.dterm)] {
            if let Some(lp) = lp {
                lp.validate(&format!("controller.{name}"), nyq)?;
            }
        }
        for (k, n) in self.notches.iter().enumerate() {
            n.validate(&format!("controller.notches[{k}]"), nyq)?;
        }
        Ok(())
    }
}

fn below_nyquist(name: &str, f: f64, nyq: f64) -> Result<()> {
    if !(f > 0.0) || !(f < nyq) {
        return Err(CoreError::invalid(
            name,
            f,
            format!(
                "must be a frequency > 0 Hz below the Nyquist frequency {} Hz (half the control \
                 rate)",
                crate::error::g(nyq)
            ),
        ));
    }
    Ok(())
}

impl LowPass {
    pub fn validate(&self, name: &str, nyq: f64) -> Result<()> {
        if !matches!(self.order, 1 | 2) {
            return Err(CoreError::invalid(
                format!("{name}.order"),
                self.order,
                "must be 1 or 2",
            ));
        }
        below_nyquist(&format!("{name}.cutoff"), self.cutoff, nyq)?;
        if self.order == 2 && (!(self.q > 0.0) || !self.q.is_finite()) {
            return Err(CoreError::invalid(
                format!("{name}.q"),
                self.q,
                "must be a finite quality factor > 0 (0.7071: Butterworth)",
            ));
        }
        Ok(())
    }

    /// Bilinear transform prewarped at the cutoff, `K = tan(pi fc dt)`: first order
    /// `H(z) = K (1 + z^-1) / ((1 + K) + (K - 1) z^-1)`; second order
    /// `H(z) = K^2 (1 + 2 z^-1 + z^-2) / ((1 + K/Q + K^2) + 2 (K^2 - 1) z^-1 + (1 - K/Q + K^2) z^-2)`.
    pub fn coefficients(&self, dt: f64) -> Coef {
        let k = (std::f64::consts::PI * self.cutoff * dt).tan();
        if self.order == 1 {
            let b = k / (1.0 + k);
            [b, b, 0.0, (k - 1.0) / (k + 1.0), 0.0]
        } else {
            let k2 = k * k;
            let a0 = 1.0 + k / self.q + k2;
            let b = k2 / a0;
            [
                b,
                2.0 * b,
                b,
                2.0 * (k2 - 1.0) / a0,
                (1.0 - k / self.q + k2) / a0,
            ]
        }
    }
}

impl Notch {
    pub fn validate(&self, name: &str, nyq: f64) -> Result<()> {
        below_nyquist(&format!("{name}.centre"), self.centre, nyq)?;
        if !(self.width > 0.0) || !self.width.is_finite() {
            return Err(CoreError::invalid(
                format!("{name}.width"),
                self.width,
                "must be a finite width > 0 Hz",
            ));
        }
        if !(self.depth <= 0.0) || !(self.depth >= -200.0) {
            return Err(CoreError::invalid(
                format!("{name}.depth"),
                self.depth,
                "must be an attenuation in [-200, 0] dB at the centre (e.g. -30)",
            ));
        }
        Ok(())
    }

    /// The peaking biquad (bilinear, prewarped at the centre) with gain `A^2 = 10^(depth/20)`
    /// at the centre: `w0 = 2 pi f0 dt`, `alpha = sin(w0) width / (2 f0)`,
    /// `H(z) = ((1 + alpha A) - 2 cos(w0) z^-1 + (1 - alpha A) z^-2) /
    /// ((1 + alpha / A) - 2 cos(w0) z^-1 + (1 - alpha / A) z^-2)`, `A = 10^(depth/40)`.
    pub fn coefficients(&self, dt: f64) -> Coef {
        let w0 = 2.0 * std::f64::consts::PI * self.centre * dt;
        let (s, c) = w0.sin_cos();
        let alpha = s * self.width / (2.0 * self.centre);
        let a = 10f64.powf(self.depth / 40.0);
        let a0 = 1.0 + alpha / a;
        [
            (1.0 + alpha * a) / a0,
            -2.0 * c / a0,
            (1.0 - alpha * a) / a0,
            -2.0 * c / a0,
            (1.0 - alpha / a) / a0,
        ]
    }
}

/// One sample of a biquad through its state `[x1, x2, y1, y2]` (advanced when `advance`).
#[inline(always)]
pub fn biquad<T: Real>(c: &[T; 5], s: &mut [T; 4], x: T, advance: bool) -> T {
    let y = c[0] * x + c[1] * s[0] + c[2] * s[1] - c[3] * s[2] - c[4] * s[3];
    if advance {
        *s = [x, s[0], y, s[2]];
    }
    y
}
