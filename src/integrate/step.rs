//! Step-size control, scipy's: the constants, the error norm, the initial step and the
//! controller that accepts or rejects a step and proposes the next.

use super::dense::arr;
use super::method::{Method, Stage};
use super::options::Status;
use crate::error::Result;
use nalgebra::SVector;

/// Step-size control constants (scipy's values).
pub const SAFETY: f64 = 0.9;
pub const MIN_FACTOR: f64 = 0.2;
pub const MAX_FACTOR: f64 = 10.0;
/// rtol below this is raised to it (scipy does the same: 100 machine epsilons).
pub const MIN_RTOL: f64 = 100.0 * f64::EPSILON;

/// The RMS norm of `v` (a plain sum, the same for every D).
#[inline]
pub(crate) fn rms<const D: usize>(v: &[f64; D]) -> f64 {
    let mut s = 0.0;
    for x in v {
        s += x * x;
    }
    (s / D as f64).sqrt()
}

/// scipy's `select_initial_step` (Hairer, Norsett & Wanner, II.4), first half: the trial
/// step `h0` (to evaluate `f1 = f(t0 + h0, y0 + h0 f0)` at) and the norm `d1` of `f0`.
pub(crate) fn initial_trial<const D: usize>(
    y0: &[f64; D],
    f0: &[f64; D],
    atol: &[f64; D],
    rtol: f64,
    interval: f64,
) -> (f64, f64) {
    let scale: [f64; D] = std::array::from_fn(|i| atol[i] + y0[i].abs() * rtol);
    let d0 = rms::<D>(&std::array::from_fn(|i| y0[i] / scale[i]));
    let d1 = rms::<D>(&std::array::from_fn(|i| f0[i] / scale[i]));
    let h0 = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    (h0.min(interval), d1)
}

/// `select_initial_step`, second half: the first step from `f1` (see [`initial_trial`]), for
/// `method` (its error estimator's order sets the exponent).
pub(crate) fn initial_step_of<const D: usize>(
    method: Method,
    y0: &[f64; D],
    f0: &[f64; D],
    f1: &[f64; D],
    atol: &[f64; D],
    rtol: f64,
    (h0, d1): (f64, f64),
    interval: f64,
    max_step: f64,
) -> f64 {
    let scale: [f64; D] = std::array::from_fn(|i| atol[i] + y0[i].abs() * rtol);
    let d2 = rms::<D>(&std::array::from_fn(|i| (f1[i] - f0[i]) / scale[i])) / h0;
    let h1 = if d1 <= 1e-15 && d2 <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / d1.max(d2)).powf(1.0 / (method.error_estimator_order() as f64 + 1.0))
    };
    (100.0 * h0).min(h1).min(interval).min(max_step)
}

/// scipy's step-size control for one sample, shared by [`Solver`] (every method) and the Monte
/// Carlo lanes: the step clipped to [min_step, max_step] when a step begins, the trial clipped to
/// the end of the span, the accept/reject rule with the safety factor and the method's error
/// exponent, and no growth after a rejection.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepControl {
    /// The step size to try next.
    pub h_abs: f64,
    min_step: f64,
    rejected: bool,
    last_nonfinite: bool,
    exponent: f64,
}

impl Default for StepControl {
    fn default() -> Self {
        StepControl::new(0.0)
    }
}

impl StepControl {
    /// RK45's controller.
    pub(crate) fn new(h_abs: f64) -> Self {
        StepControl::of(Method::Rk45, h_abs)
    }

    /// The controller of `method`.
    pub(crate) fn of(method: Method, h_abs: f64) -> Self {
        StepControl {
            h_abs,
            min_step: 0.0,
            rejected: false,
            last_nonfinite: false,
            exponent: method.error_exponent(),
        }
    }

    /// Begin a step at `t` (moving in `direction`).
    #[inline(always)]
    pub(crate) fn begin(&mut self, t: f64, direction: f64, max_step: f64) {
        let next = if direction > 0.0 {
            t.next_up()
        } else {
            t.next_down()
        };
        self.min_step = 10.0 * (next - t).abs();
        self.h_abs = if self.h_abs > max_step {
            max_step
        } else if self.h_abs < self.min_step {
            self.min_step
        } else {
            self.h_abs
        };
        self.rejected = false;
        self.last_nonfinite = false;
    }

    /// The failure at `t` once the step can shrink no more.
    #[inline(always)]
    pub(crate) fn stalled(&self, t: f64) -> Option<Status> {
        if self.h_abs < self.min_step {
            Some(if self.last_nonfinite {
                Status::NonFinite { t }
            } else {
                Status::StepSizeTooSmall { t }
            })
        } else {
            None
        }
    }

    /// The trial step from `t` towards `t_bound`: its end and signed length.
    #[inline(always)]
    pub(crate) fn trial(&mut self, t: f64, direction: f64, t_bound: f64) -> (f64, f64) {
        let mut t_new = t + self.h_abs * direction;
        if direction * (t_new - t_bound) > 0.0 {
            t_new = t_bound;
        }
        let h = t_new - t;
        self.h_abs = h.abs();
        (t_new, h)
    }

    /// Accept (true) or reject the trial by its error norm, and size the next trial. NaN norms
    /// (a non-finite trial state) are rejected with the smallest factor.
    #[inline(always)]
    pub(crate) fn judge(&mut self, error_norm: f64) -> bool {
        if error_norm < 1.0 {
            let mut factor = if error_norm == 0.0 {
                MAX_FACTOR
            } else {
                MAX_FACTOR.min(SAFETY * error_norm.powf(self.exponent))
            };
            if self.rejected {
                factor = factor.min(1.0);
            }
            self.h_abs *= factor;
            return true;
        }
        self.last_nonfinite = !error_norm.is_finite();
        let factor = if self.last_nonfinite {
            MIN_FACTOR
        } else {
            MIN_FACTOR.max(SAFETY * error_norm.powf(self.exponent))
        };
        self.h_abs *= factor;
        self.rejected = true;
        false
    }
}

/// scipy's `select_initial_step`; costs one evaluation.
pub(crate) fn select_initial_step<const D: usize, F>(
    fun: &mut F,
    method: Method,
    t0: f64,
    y0: &SVector<f64, D>,
    f0: &SVector<f64, D>,
    t_bound: f64,
    max_step: f64,
    direction: f64,
    rtol: f64,
    atol: &[f64; D],
    nfev: &mut usize,
) -> Result<f64>
where
    F: FnMut(Stage, f64, &SVector<f64, D>) -> Result<SVector<f64, D>>,
{
    let interval = (t_bound - t0).abs();
    if interval == 0.0 {
        return Ok(0.0);
    }
    let (y0, f0) = (arr(y0), arr(f0));
    let trial = initial_trial(&y0, &f0, atol, rtol, interval);
    let h0 = trial.0;
    let y1: [f64; D] = std::array::from_fn(|i| y0[i] + f0[i] * (h0 * direction));
    let f1 = arr(&fun(Stage::Inner, t0 + h0 * direction, &SVector::from(y1))?);
    *nfev += 1;
    Ok(initial_step_of(
        method, &y0, &f0, &f1, atol, rtol, trial, interval, max_step,
    ))
}
