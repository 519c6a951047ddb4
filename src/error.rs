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
        "mass matrix is singular at t = {t:?}: the coordinate '{coordinate}' has (almost) no \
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

    /// A result would not fit in the memory that can be allocated (Python's MemoryError).
    #[error(
        "{what} would need {:.2} GB, more than this process can allocate: {fix}",
        gigabytes(.bytes)
    )]
    OutOfMemory {
        what: String,
        bytes: usize,
        fix: String,
    },

    /// The run was cancelled from outside (Ctrl-C, a cancel flag).
    #[error("cancelled")]
    Cancelled,
}

impl CoreError {
    /// `value` is shown as given, except that a number is written in its shortest form
    /// (`1e300`, not 301 digits).
    pub fn invalid(
        name: impl Into<String>,
        value: impl ToString,
        reason: impl Into<String>,
    ) -> Self {
        CoreError::InvalidParameter {
            name: name.into(),
            value: short_number(value.to_string()),
            reason: reason.into(),
        }
    }

    /// The mass matrix, the forcing or the accelerations (`what`) came out NaN or infinite at
    /// time `t`: the state or an input is too large for double precision. Not a singular mass
    /// matrix: the integrator rejects such trial steps, and a state that is already too large
    /// is reported with this error.
    pub fn non_finite(what: &str, t: f64) -> Self {
        CoreError::Integration {
            message: format!(
                "{what} is not finite (NaN or inf) at t = {t:?}: the motion blew up or the input \
                 overflowed double precision; keep angles, rates (|qd| well below 1e100 rad/s), \
                 profiles and parameters within physical ranges"
            ),
            t,
        }
    }
}

fn gigabytes(bytes: &usize) -> f64 {
    *bytes as f64 / 1e9
}

/// Reserve room for `n` more items in `v`, or fail with [`CoreError::OutOfMemory`] (instead of
/// the abort of an infallible allocation). `what` and `fix` go into the message.
pub fn try_reserve<T>(v: &mut Vec<T>, n: usize, what: &str, fix: &str) -> Result<()> {
    v.try_reserve(n).map_err(|_| CoreError::OutOfMemory {
        what: what.to_string(),
        bytes: n.saturating_mul(std::mem::size_of::<T>()),
        fix: fix.to_string(),
    })
}

/// Check, before building it, that a result of `count` items of `item_bytes` each can be
/// allocated here: the whole size is reserved once and released (untouched pages cost
/// nothing), so a call that cannot fit fails with [`CoreError::OutOfMemory`] up front rather
/// than aborting half-way.
pub fn ensure_memory(what: &str, count: usize, item_bytes: usize, fix: &str) -> Result<()> {
    let fail = |bytes: usize| CoreError::OutOfMemory {
        what: what.to_string(),
        bytes,
        fix: fix.to_string(),
    };
    let bytes = count
        .checked_mul(item_bytes)
        .ok_or_else(|| fail(usize::MAX))?;
    if bytes > isize::MAX as usize {
        return Err(fail(bytes));
    }
    let mut probe: Vec<u8> = Vec::new();
    probe.try_reserve_exact(bytes).map_err(|_| fail(bytes))
}

/// A decimal number longer than 16 characters in its shortest round-trip form (`{:?}`).
fn short_number(s: String) -> String {
    if s.len() > 16 {
        if let Ok(v) = s.parse::<f64>() {
            return format!("{v:?}");
        }
    }
    s
}

pub type Result<T> = std::result::Result<T, CoreError>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_in_messages_are_short() {
        let e = CoreError::invalid("first_step", 1e300, "must not exceed the length of t_span");
        assert_eq!(
            e.to_string(),
            "invalid first_step = 1e300: must not exceed the length of t_span"
        );
        let e = CoreError::invalid("kind", "gamma", "expected normal");
        assert!(e.to_string().contains("= gamma:"), "{e}");
        assert!(CoreError::non_finite("the forcing f", 1e-320)
            .to_string()
            .contains("t = 1e-320"));
    }
}
