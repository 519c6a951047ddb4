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
        "mass matrix is singular at t = {}: the coordinate '{coordinate}' has (almost) no \
         inertia (Cholesky pivot {}, relative {}). {fix}",
        g(*.t), g(*.pivot), g(*.relative)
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

    /// A result would not fit in the memory that can be allocated (Python's
    /// `gimbal_rs.errors.ResourceError`, a MemoryError).
    #[error(
        "{what} would need {} GB, more than this process can allocate: {fix}",
        g(gigabytes(.bytes))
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
                "{what} is not finite (NaN or inf) at t = {}: the motion blew up or the input \
                 overflowed double precision; keep angles, rates (|qd| well below 1e100 rad/s), \
                 profiles and parameters within physical ranges",
                g(t)
            ),
            t,
        }
    }
}

fn gigabytes(bytes: &usize) -> f64 {
    *bytes as f64 / 1e9
}

/// A number computed by the core (a time, a step, a ratio) as a message shows it: like C's and
/// Python's `%g`, 6 significant digits (fewer where the shortest exact form has fewer), in
/// exponent form below 1e-4 and from 1e6 on, the exponent as Rust writes it (`6.44798e-171`,
/// `1e9`, `0.02`, `inf`). Every number a core message computes goes through here (or, as
/// given by the caller, [`exact`]).
pub fn g(x: f64) -> String {
    layout(x, Some(6))
}

/// A number as given (echoed in a message): its shortest exact digits, laid out as [`g`]
/// does (exponent form below 1e-4 and from 10^max(6, digits) on), never hundreds of zeros.
pub fn exact(x: f64) -> String {
    layout(x, None)
}

fn layout(x: f64, digits: Option<usize>) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return "0".to_string();
    }
    // The shortest exact digits, or `digits` significant ones where the exact form has more.
    let mut sci = format!("{x:e}");
    if let Some(d) = digits {
        let (m, _) = sci.split_once('e').expect("exponent form");
        if m.chars().filter(|c| c.is_ascii_digit()).count() > d {
            sci = format!("{x:.*e}", d - 1);
        }
    }
    let (m, e) = sci.split_once('e').expect("exponent form");
    let exp: i32 = e.parse().expect("an integer exponent");
    let neg = m.starts_with('-');
    let mut ds: String = m.chars().filter(|c| c.is_ascii_digit()).collect();
    while ds.len() > 1 && ds.ends_with('0') {
        ds.pop();
    }
    let sign = if neg { "-" } else { "" };
    let prec = digits.unwrap_or(0).max(ds.len()).max(6) as i32;
    if exp < -4 || exp >= prec {
        let frac = if ds.len() > 1 {
            format!(".{}", &ds[1..])
        } else {
            String::new()
        };
        return format!("{sign}{}{frac}e{exp}", &ds[..1]);
    }
    let body = if exp >= 0 {
        let int_len = exp as usize + 1;
        if ds.len() <= int_len {
            format!("{ds}{}", "0".repeat(int_len - ds.len()))
        } else {
            format!("{}.{}", &ds[..int_len], &ds[int_len..])
        }
    } else {
        format!("0.{}{ds}", "0".repeat((-exp - 1) as usize))
    };
    format!("{sign}{body}")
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

/// A decimal number longer than 16 characters in its shortest exact form ([`exact`]).
fn short_number(s: String) -> String {
    if s.len() > 16 {
        if let Ok(v) = s.parse::<f64>() {
            return exact(v);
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

    #[test]
    fn computed_numbers_are_shown_as_percent_g() {
        for (x, want) in [
            (6.447_967_670_859_434e-171, "6.44797e-171"),
            (1e9, "1e9"),
            (0.02, "0.02"),
            (0.019999876543, "0.0199999"),
            (123456.0, "123456"),
            (1234567.0, "1.23457e6"),
            (-2.5e-5, "-2.5e-5"),
            (1e-4, "0.0001"),
            (0.0, "0"),
            (f64::INFINITY, "inf"),
            (f64::NAN, "NaN"),
            (1e-320, "1e-320"),
            (999999.5, "1e6"),
            (7.0, "7"),
        ] {
            assert_eq!(g(x), want, "{x:?}");
        }
        assert_eq!(exact(999999999.9999999), "999999999.9999999");
        assert_eq!(exact(1e300), "1e300");
        assert_eq!(exact(0.30000000000000004), "0.30000000000000004");
        assert_eq!(exact(-1.5e-171), "-1.5e-171");
        let e = CoreError::invalid("first_step", 1e-300, "x");
        assert_eq!(e.to_string(), "invalid first_step = 1e-300: x");
    }
}
