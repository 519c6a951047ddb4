//! The one error type of the core: every failure carries what went wrong, where, and the fix.

use thiserror::Error;

/// Errors raised by the gimbal core. Each variant is converted into one typed Python exception
/// by the binding layer (`src/python/`).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CoreError {
    /// A model parameter, initial state or option is out of its domain.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        name: String,
        value: String,
        reason: String,
    },

    /// The mass matrix is singular or numerically singular: `coordinate` has no inertia.
    #[error(
        "mass matrix is singular at t = {t}: the coordinate '{coordinate}' has (almost) no \
         inertia (Cholesky pivot {pivot:.3e}, relative {relative:.3e}). {fix}"
    )]
    SingularMassMatrix {
        coordinate: &'static str,
        t: f64,
        pivot: f64,
        relative: f64,
        fix: &'static str,
    },

    /// The integrator could not proceed (step too small, step limit, non-finite state).
    #[error("{message}")]
    Integration { message: String, t: f64 },

    /// The run was cancelled from outside (Ctrl-C, a cancel flag).
    #[error("cancelled")]
    Cancelled,
}

impl CoreError {
    pub fn invalid(
        name: impl Into<String>,
        value: impl ToString,
        reason: impl Into<String>,
    ) -> Self {
        CoreError::InvalidParameter {
            name: name.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

pub type Result<T> = std::result::Result<T, CoreError>;
