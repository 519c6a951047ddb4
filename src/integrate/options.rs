//! What a run is asked and what it reports: the solver options and their one rule of
//! validity, cancellation, the counters and the end status, the output times' rule.

use super::method::Method;
use crate::error::{exact, g, CoreError, Result};
use std::sync::atomic::{AtomicBool, Ordering};

/// Asks a running integration to stop: a flag set from another thread, or a check for Ctrl-C.
/// Polled every `CANCEL_CHECK_EVERY` step attempts.
pub trait Cancel {
    fn cancelled(&self) -> bool;
}

impl Cancel for AtomicBool {
    fn cancelled(&self) -> bool {
        self.load(Ordering::Relaxed)
    }
}

/// How many steps pass between checks of the cancel flag.
pub(crate) const CANCEL_CHECK_EVERY: usize = 64;

/// Solver options, as scipy's `solve_ivp` names them.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverOptions {
    pub rtol: f64,
    /// One value for every component, or one per component.
    pub atol: Vec<f64>,
    pub first_step: Option<f64>,
    pub max_step: f64,
    /// Cap on the number of step attempts (accepted plus rejected).
    pub max_steps: usize,
    pub method: Method,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            rtol: 1e-6,
            atol: vec![1e-9],
            first_step: None,
            max_step: f64::INFINITY,
            max_steps: 1_000_000,
            method: Method::Rk45,
        }
    }
}

impl SolverOptions {
    /// The most step attempts a run may allow: 2^53, the largest count a double (Python's
    /// float, TOML's number) holds exactly; a run never needs as many.
    pub const MAX_STEPS: usize = 1 << 53;

    /// The one rule for each option's value, whoever gives it (simulate, the Monte Carlo
    /// batches, the study files' [solver] table: Python calls this through
    /// `_core.check_solver_options`): rtol finite and > 0 (below [`MIN_RTOL`] it is raised to
    /// it, as scipy does); atol finite and > 0 (0 fails wherever a state component is exactly
    /// 0, as at rest: the error test divides 0 by 0); first_step finite and > 0; max_step > 0
    /// (inf: none); max_steps from 1 to [`Self::MAX_STEPS`].
    pub fn check(&self) -> Result<()> {
        if !(self.rtol > 0.0) || !self.rtol.is_finite() {
            return Err(CoreError::invalid(
                "rtol",
                self.rtol,
                "must be a finite number > 0 (e.g. 1e-6)",
            ));
        }
        if let Some(a) = self.atol.iter().find(|a| !(**a > 0.0) || !a.is_finite()) {
            return Err(CoreError::invalid(
                "atol",
                a,
                "must be finite and > 0 (a zero absolute tolerance fails wherever a state \
                 component is exactly 0, as at rest); use a small value such as 1e-12",
            ));
        }
        if !(self.max_step > 0.0) {
            return Err(CoreError::invalid(
                "max_step",
                self.max_step,
                "must be > 0 (inf: no limit)",
            ));
        }
        if let Some(h) = self.first_step {
            if !(h > 0.0) || !h.is_finite() {
                return Err(CoreError::invalid(
                    "first_step",
                    h,
                    "must be finite and > 0",
                ));
            }
        }
        Self::check_max_steps(self.max_steps as i128)
    }

    /// max_steps from 1 to [`Self::MAX_STEPS`] (any integer given: a negative one too).
    pub fn check_max_steps(n: i128) -> Result<()> {
        if n < 1 || n > Self::MAX_STEPS as i128 {
            return Err(CoreError::invalid(
                "max_steps",
                n,
                format!("must be an integer from 1 to 2**53 = {}", Self::MAX_STEPS),
            ));
        }
        Ok(())
    }

    /// [`Self::check`], and one atol or one per state component (`dim` of them).
    pub fn validate(&self, dim: usize) -> Result<()> {
        self.check()?;
        if self.atol.len() != 1 && self.atol.len() != dim {
            return Err(CoreError::invalid(
                "atol",
                format!("{} values", self.atol.len()),
                format!("give one value or one per state component ({dim})"),
            ));
        }
        Ok(())
    }
}

/// Counters of one integration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Right-hand-side evaluations by the solver (output evaluations are not counted).
    pub nfev: usize,
    pub n_accepted: usize,
    pub n_rejected: usize,
}

/// How an integration ended (scipy's `status`: 0 success, 1 a terminal event, -1 failure).
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    Success,
    /// A terminal event stopped the run at `t`.
    Terminated {
        t: f64,
    },
    StepSizeTooSmall {
        t: f64,
    },
    TooManySteps {
        t: f64,
        max_steps: usize,
    },
    NonFinite {
        t: f64,
    },
    /// A joint came to rest against its stop (impacts without progress in time).
    RestingOnStop {
        t: f64,
        joint: usize,
    },
    /// An output of the motors or the controller (`crate::kernel::outputs::CONTROL_OUTPUTS[output]`)
    /// is not finite at `t` although the state is: the run failed there.
    OutputNonFinite {
        t: f64,
        output: usize,
    },
}

impl Status {
    pub fn code(&self) -> i32 {
        match self {
            Status::Success => 0,
            Status::Terminated { .. } => 1,
            _ => -1,
        }
    }

    pub fn message(&self) -> String {
        match self {
            Status::Success => {
                "The solver successfully reached the end of the integration interval.".to_string()
            }
            Status::Terminated { .. } => "A termination event occurred.".to_string(),
            Status::StepSizeTooSmall { t } => format!(
                "Required step size is less than spacing between numbers (at t = {}). The \
                 motion may be singular there (e.g. a mass matrix close to singular); loosen \
                 the tolerances or check the model.",
                g(*t)
            ),
            Status::TooManySteps { t, max_steps } => format!(
                "The solver stopped at t = {} after max_steps = {max_steps} step attempts; \
                 raise max_steps or shorten t_span.",
                g(*t)
            ),
            Status::NonFinite { t } => format!(
                "The state became non-finite (NaN or inf) near t = {}; the motion blew up.",
                g(*t)
            ),
            Status::RestingOnStop { t, joint } => format!(
                "Joint {} came to rest against its stop at t = {}: a stop with restitution \
                 bounces the joint and cannot hold it there; raise the restitution, keep the \
                 motion away from the stop, or end the run before.",
                ["rho", "phi", "psi"].get(*joint).copied().unwrap_or("?"),
                g(*t)
            ),
            Status::OutputNonFinite { t, output } => {
                let (name, cause) = crate::kernel::outputs::CONTROL_OUTPUTS
                    .get(*output)
                    .copied()
                    .unwrap_or(("output", "an input overflowed double precision"));
                format!(
                    "The motors' and controller's output {name} is not finite (NaN or inf) at t = \
                     {}: {cause}.",
                    g(*t)
                )
            }
        }
    }

    pub fn time(&self) -> Option<f64> {
        match self {
            Status::Success | Status::Terminated { .. } => None,
            Status::StepSizeTooSmall { t }
            | Status::TooManySteps { t, .. }
            | Status::NonFinite { t }
            | Status::RestingOnStop { t, .. }
            | Status::OutputNonFinite { t, .. } => Some(*t),
        }
    }
}

/// `t_eval` must be finite, within `t_span` and sorted in the direction of integration.
pub fn validate_t_eval(te: &[f64], t0: f64, t_bound: f64) -> Result<()> {
    let (lo, hi) = if t0 <= t_bound {
        (t0, t_bound)
    } else {
        (t_bound, t0)
    };
    let dir = if t_bound >= t0 { 1.0 } else { -1.0 };
    for (i, &v) in te.iter().enumerate() {
        if !v.is_finite() || v < lo || v > hi {
            return Err(CoreError::invalid(
                format!("t_eval[{i}]"),
                v,
                format!("must lie within t_span [{}, {}]", exact(lo), exact(hi)),
            ));
        }
        if i > 0 && dir * (v - te[i - 1]) < 0.0 {
            return Err(CoreError::invalid(
                format!("t_eval[{i}]"),
                v,
                if dir > 0.0 {
                    "t_eval must be sorted in increasing order"
                } else {
                    "t_eval must be sorted in decreasing order for a backward t_span"
                },
            ));
        }
    }
    Ok(())
}
