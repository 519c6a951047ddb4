//! The methods by name (scipy's) and the stages a solver asks the right-hand side for.

use super::dop853;
use super::rk45::tableau;
use crate::error::{CoreError, Result};

/// The integration method, as scipy's `solve_ivp(method=...)` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Dormand-Prince 5(4), 6 evaluations per step, 4th-order dense output.
    #[default]
    Rk45,
    /// Dormand-Prince 8(5,3), 12 evaluations per step, 7th-order dense output (3 more
    /// evaluations for each step the output is asked of).
    Dop853,
}

impl Method {
    /// The method named as in scipy (`"RK45"`, `"DOP853"`).
    pub fn from_name(name: &str) -> Result<Method> {
        match name {
            "RK45" => Ok(Method::Rk45),
            "DOP853" => Ok(Method::Dop853),
            other => Err(CoreError::invalid(
                "method",
                other,
                "expected \"RK45\" (the default) or \"DOP853\" (fewer evaluations at tight \
                 tolerances)",
            )),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Method::Rk45 => "RK45",
            Method::Dop853 => "DOP853",
        }
    }

    /// Order of the error estimator: the error controlled is ~ h^(order + 1).
    pub fn error_estimator_order(self) -> i32 {
        match self {
            Method::Rk45 => tableau::ERROR_ESTIMATOR_ORDER,
            Method::Dop853 => dop853::tableau::ERROR_ESTIMATOR_ORDER,
        }
    }

    /// The step-size exponent -1 / (order + 1).
    pub fn error_exponent(self) -> f64 {
        -1.0 / (self.error_estimator_order() as f64 + 1.0)
    }

    /// Coefficient rows of one step's interpolant besides its start state (see [`Interp`]).
    pub fn dense_rows(self) -> usize {
        match self {
            Method::Rk45 => 4,
            Method::Dop853 => 7,
        }
    }

    /// Right-hand-side evaluations of one step attempt.
    pub fn stages(self) -> usize {
        match self {
            Method::Rk45 => tableau::STAGES,
            Method::Dop853 => dop853::tableau::STAGES,
        }
    }
}

/// Which evaluation of the right-hand side the solver asks for, so that a caller can keep
/// what a later evaluation reads again (a run's one-state cache in `simulate`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// At a state no later evaluation reads: a stage inside the step, the initial step's
    /// trial, DOP853's dense-output stages.
    Inner,
    /// A stage at the step's end time t + h (c = 1) before the new state's: the next
    /// evaluation reads the same time.
    AtEnd,
    /// The derivative at the step's new state (FSAL), at the time the stage before read.
    New,
    /// [`Stage::New`] of a step that reaches the end of the span: a restart from there (a
    /// sampled controller's next interval) reads the same state.
    Final,
    /// The derivative at the initial state.
    Initial,
}

impl Stage {
    /// Stage `s` of an attempt by a tableau with nodes `c` and `stages` stages (the FSAL
    /// stage is `stages`), on a step that ends the span (`last`).
    #[inline(always)]
    pub(crate) fn of(s: usize, stages: usize, c: &[f64], last: bool) -> Stage {
        if s == stages {
            if last {
                Stage::Final
            } else {
                Stage::New
            }
        } else if c[s] == 1.0 {
            Stage::AtEnd
        } else {
            Stage::Inner
        }
    }
}
