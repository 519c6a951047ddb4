//! Time profiles (forces, tilts, base-motion channels) with exact first and second derivatives.

use crate::error::{CoreError, Result};
use std::f64::consts::TAU;

/// Deepest nesting of sums and scalings a profile tree may have (the root is level 1): deep
/// enough for any real composition, shallow enough that building, evaluating and dropping a
/// tree can never exhaust a thread's stack.
pub const MAX_DEPTH: usize = 64;

/// A scalar function of time. `eval(t)` returns (value, d/dt, d2/dt2).
#[derive(Debug, Clone, PartialEq)]
pub enum Profile {
    Constant(f64),
    /// `offset + amplitude sin(2 pi frequency t + phase)`.
    Sine {
        amplitude: f64,
        frequency: f64,
        phase: f64,
        offset: f64,
    },
    /// `offset + sum a_k sin(w_k t + phi_k)`; stored with angular frequencies.
    SumOfSines {
        offset: f64,
        terms: Vec<(f64, f64, f64)>,
    },
    /// Quintic smoothstep from `v0` at `t0` to `v1` at `t1` (C2).
    SmoothStep {
        t0: f64,
        t1: f64,
        v0: f64,
        v1: f64,
    },
    /// Hard step from `v0` to `v1` at `t0` (discontinuous; forces and torques only).
    Step {
        t0: f64,
        v0: f64,
        v1: f64,
    },
    /// Rectangular pulse of height `amplitude` on `[t0, t0 + width)`.
    Pulse {
        t0: f64,
        width: f64,
        amplitude: f64,
    },
    /// `c0 + c1 t + c2 t^2 + ...` (ramps, constant accelerations).
    Polynomial(Vec<f64>),
    /// Natural cubic spline through a table.
    Spline(CubicSpline),
    Sum(Vec<Profile>),
    Scale(f64, Box<Profile>),
}

impl Default for Profile {
    fn default() -> Self {
        Profile::Constant(0.0)
    }
}

impl Profile {
    pub fn sine(amplitude: f64, frequency: f64, phase: f64, offset: f64) -> Self {
        Profile::Sine {
            amplitude,
            frequency,
            phase,
            offset,
        }
    }

    /// Value, first and second derivative at `t`.
    #[inline]
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        match self {
            Profile::Constant(v) => (*v, 0.0, 0.0),
            Profile::Sine {
                amplitude,
                frequency,
                phase,
                offset,
            } => {
                let w = TAU * frequency;
                let (s, c) = (w * t + phase).sin_cos();
                (
                    offset + amplitude * s,
                    amplitude * w * c,
                    -amplitude * w * w * s,
                )
            }
            Profile::SumOfSines { offset, terms } => {
                let (mut v, mut d1, mut d2) = (*offset, 0.0, 0.0);
                for &(a, w, p) in terms {
                    let (s, c) = (w * t + p).sin_cos();
                    v += a * s;
                    d1 += a * w * c;
                    d2 -= a * w * w * s;
                }
                (v, d1, d2)
            }
            Profile::SmoothStep { t0, t1, v0, v1 } => {
                if t <= *t0 {
                    (*v0, 0.0, 0.0)
                } else if t >= *t1 {
                    (*v1, 0.0, 0.0)
                } else {
                    let d = t1 - t0;
                    let s = (t - t0) / d;
                    let dv = v1 - v0;
                    let h = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
                    let h1 = 30.0 * s * s * (1.0 - s) * (1.0 - s);
                    let h2 = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s);
                    (v0 + dv * h, dv * h1 / d, dv * h2 / (d * d))
                }
            }
            Profile::Step { t0, v0, v1 } => (if t >= *t0 { *v1 } else { *v0 }, 0.0, 0.0),
            Profile::Pulse {
                t0,
                width,
                amplitude,
            } => (
                if t >= *t0 && t < t0 + width {
                    *amplitude
                } else {
                    0.0
                },
                0.0,
                0.0,
            ),
            Profile::Polynomial(c) => {
                // Horner for the value and both derivatives at once.
                let (mut v, mut d1, mut d2) = (0.0, 0.0, 0.0);
                for &ck in c.iter().rev() {
                    d2 = d2 * t + 2.0 * d1;
                    d1 = d1 * t + v;
                    v = v * t + ck;
                }
                (v, d1, d2)
            }
            Profile::Spline(s) => s.eval(t),
            Profile::Sum(ps) => ps.iter().fold((0.0, 0.0, 0.0), |acc, p| {
                let (a, b, c) = p.eval(t);
                (acc.0 + a, acc.1 + b, acc.2 + c)
            }),
            Profile::Scale(k, p) => {
                let (a, b, c) = p.eval(t);
                (k * a, k * b, k * c)
            }
        }
    }

    /// True when the value jumps somewhere (a step or a pulse inside).
    pub fn is_discontinuous(&self) -> bool {
        match self {
            Profile::Step { .. } | Profile::Pulse { .. } => true,
            Profile::Sum(ps) => ps.iter().any(Profile::is_discontinuous),
            Profile::Scale(_, p) => p.is_discontinuous(),
            _ => false,
        }
    }

    /// Times where the value jumps (step and pulse edges), appended to `out`.
    pub fn breakpoints(&self, out: &mut Vec<f64>) {
        match self {
            Profile::Step { t0, .. } => out.push(*t0),
            Profile::Pulse { t0, width, .. } => out.extend([*t0, t0 + width]),
            Profile::Sum(ps) => ps.iter().for_each(|p| p.breakpoints(out)),
            Profile::Scale(_, p) => p.breakpoints(out),
            _ => {}
        }
    }

    /// True for a profile that does not depend on time.
    pub fn is_constant(&self) -> bool {
        match self {
            Profile::Constant(_) => true,
            Profile::Sum(ps) => ps.iter().all(Profile::is_constant),
            Profile::Scale(_, p) => p.is_constant(),
            Profile::SumOfSines { terms, .. } => terms.is_empty(),
            Profile::Polynomial(c) => c.iter().skip(1).all(|x| *x == 0.0),
            _ => false,
        }
    }

    /// Build from the `(kind, numbers, children)` spec used across the Python boundary.
    pub fn from_spec(kind: &str, nums: &[f64], children: Vec<Profile>) -> Result<Self> {
        let need = |n: usize| -> Result<()> {
            if nums.len() != n {
                Err(CoreError::invalid(
                    format!("{kind} profile"),
                    format!("{} numbers", nums.len()),
                    format!("expected {n} numbers"),
                ))
            } else {
                Ok(())
            }
        };
        if let Some(bad) = nums.iter().find(|v| !v.is_finite()) {
            return Err(CoreError::invalid(
                format!("{kind} profile"),
                bad,
                "every number of a profile must be finite",
            ));
        }
        let p = match kind {
            "constant" => {
                need(1)?;
                Profile::Constant(nums[0])
            }
            "sine" => {
                need(4)?;
                Profile::sine(nums[0], nums[1], nums[2], nums[3])
            }
            "sum_of_sines" => {
                if nums.is_empty() || (nums.len() - 1) % 3 != 0 {
                    return Err(CoreError::invalid(
                        "sum_of_sines profile",
                        format!("{} numbers", nums.len()),
                        "expected offset then (amplitude, frequency, phase) triples",
                    ));
                }
                Profile::SumOfSines {
                    offset: nums[0],
                    terms: nums[1..]
                        .chunks_exact(3)
                        .map(|c| (c[0], TAU * c[1], c[2]))
                        .collect(),
                }
            }
            "smooth_step" => {
                need(4)?;
                if nums[1] <= nums[0] {
                    return Err(CoreError::invalid(
                        "smooth_step t1",
                        nums[1],
                        format!("must be greater than t0 = {}", crate::error::exact(nums[0])),
                    ));
                }
                Profile::SmoothStep {
                    t0: nums[0],
                    t1: nums[1],
                    v0: nums[2],
                    v1: nums[3],
                }
            }
            "step" => {
                need(3)?;
                Profile::Step {
                    t0: nums[0],
                    v0: nums[1],
                    v1: nums[2],
                }
            }
            "pulse" => {
                need(3)?;
                if nums[1] <= 0.0 {
                    return Err(CoreError::invalid("pulse width", nums[1], "must be > 0"));
                }
                Profile::Pulse {
                    t0: nums[0],
                    width: nums[1],
                    amplitude: nums[2],
                }
            }
            "polynomial" => {
                if nums.is_empty() {
                    return Err(CoreError::invalid(
                        "polynomial profile",
                        "no coefficients",
                        "give at least one coefficient (c0, c1, ...)",
                    ));
                }
                Profile::Polynomial(nums.to_vec())
            }
            "spline" => {
                let n = nums.first().copied().unwrap_or(0.0) as usize;
                if nums.len() != 1 + 2 * n {
                    return Err(CoreError::invalid(
                        "spline profile",
                        format!("{} numbers", nums.len()),
                        "expected n, then n times, then n values",
                    ));
                }
                Profile::Spline(CubicSpline::natural(&nums[1..1 + n], &nums[1 + n..])?)
            }
            "sum" => Profile::Sum(children),
            "scale" => {
                need(1)?;
                let mut children = children;
                if children.len() != 1 {
                    return Err(CoreError::invalid(
                        "scale profile",
                        format!("{} children", children.len()),
                        "expected exactly one inner profile",
                    ));
                }
                Profile::Scale(nums[0], Box::new(children.remove(0)))
            }
            other => {
                return Err(CoreError::invalid(
                    "profile kind",
                    other,
                    "expected one of constant, sine, sum_of_sines, smooth_step, step, pulse, \
                     polynomial, spline, sum, scale",
                ))
            }
        };
        Ok(p)
    }
}

/// A C2 natural cubic spline (zero second derivative at both ends), continued linearly outside
/// the table, which keeps it C2.
#[derive(Debug, Clone, PartialEq)]
pub struct CubicSpline {
    t: Vec<f64>,
    y: Vec<f64>,
    /// Second derivatives at the knots.
    m: Vec<f64>,
}

impl CubicSpline {
    /// Fit through `(t, y)`; `t` must be strictly increasing with at least two points.
    pub fn natural(t: &[f64], y: &[f64]) -> Result<Self> {
        let n = t.len();
        if n < 2 || y.len() != n {
            return Err(CoreError::invalid(
                "spline table",
                format!("{} times, {} values", n, y.len()),
                "needs at least 2 points and as many values as times",
            ));
        }
        for i in 1..n {
            if t[i] <= t[i - 1] {
                return Err(CoreError::invalid(
                    format!("spline t[{i}]"),
                    t[i],
                    format!(
                        "times must be strictly increasing, but t[{}] = {}; sort the table and \
                         drop duplicate times",
                        i - 1,
                        crate::error::exact(t[i - 1])
                    ),
                ));
            }
        }
        // Tridiagonal system for the interior second derivatives (Thomas algorithm).
        let mut m = vec![0.0; n];
        if n > 2 {
            let k = n - 2;
            let mut diag = vec![0.0; k];
            let mut rhs = vec![0.0; k];
            let mut sup = vec![0.0; k];
            for j in 0..k {
                let i = j + 1;
                let h0 = t[i] - t[i - 1];
                let h1 = t[i + 1] - t[i];
                diag[j] = 2.0 * (h0 + h1);
                sup[j] = h1;
                rhs[j] = 6.0 * ((y[i + 1] - y[i]) / h1 - (y[i] - y[i - 1]) / h0);
            }
            for j in 1..k {
                let sub = t[j + 1] - t[j];
                let w = sub / diag[j - 1];
                diag[j] -= w * sup[j - 1];
                rhs[j] -= w * rhs[j - 1];
            }
            m[k] = rhs[k - 1] / diag[k - 1];
            for j in (0..k - 1).rev() {
                m[j + 1] = (rhs[j] - sup[j] * m[j + 2]) / diag[j];
            }
        }
        Ok(CubicSpline {
            t: t.to_vec(),
            y: y.to_vec(),
            m,
        })
    }

    pub fn range(&self) -> (f64, f64) {
        (self.t[0], self.t[self.t.len() - 1])
    }

    #[inline]
    fn segment(&self, i: usize, t: f64) -> (f64, f64, f64) {
        let (t0, t1) = (self.t[i], self.t[i + 1]);
        let h = t1 - t0;
        let (a, b) = ((t1 - t) / h, (t - t0) / h);
        let (m0, m1) = (self.m[i], self.m[i + 1]);
        let (y0, y1) = (self.y[i], self.y[i + 1]);
        let v = a * y0 + b * y1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0;
        let d1 = (y1 - y0) / h + ((1.0 - 3.0 * a * a) * m0 + (3.0 * b * b - 1.0) * m1) * h / 6.0;
        let d2 = a * m0 + b * m1;
        (v, d1, d2)
    }

    #[inline]
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let n = self.t.len();
        let (lo, hi) = self.range();
        if t <= lo {
            let (v, d1, _) = self.segment(0, lo);
            return (v + d1 * (t - lo), d1, 0.0);
        }
        if t >= hi {
            let (v, d1, _) = self.segment(n - 2, hi);
            return (v + d1 * (t - hi), d1, 0.0);
        }
        // partition_point: first knot > t; the segment starts one before it.
        let i = self.t.partition_point(|&x| x <= t).clamp(1, n - 1) - 1;
        self.segment(i, t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn num_deriv(p: &Profile, t: f64) -> (f64, f64) {
        let h = 1e-5;
        let (a, _, _) = p.eval(t - h);
        let (b, _, _) = p.eval(t + h);
        let (_, da, _) = p.eval(t - h);
        let (_, db, _) = p.eval(t + h);
        ((b - a) / (2.0 * h), (db - da) / (2.0 * h))
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let spline =
            CubicSpline::natural(&[0.0, 0.3, 0.7, 1.2, 2.0], &[0.0, 1.0, -0.5, 0.2, 0.1]).unwrap();
        let ps = vec![
            Profile::sine(0.3, 1.7, 0.4, 0.1),
            Profile::from_spec(
                "sum_of_sines",
                &[0.2, 0.1, 2.0, 0.3, 0.05, 7.0, 1.0],
                vec![],
            )
            .unwrap(),
            Profile::SmoothStep {
                t0: 0.2,
                t1: 1.1,
                v0: -1.0,
                v1: 2.0,
            },
            Profile::Spline(spline),
            Profile::Polynomial(vec![0.3, -1.0, 0.5, 0.25]),
            Profile::Scale(
                2.0,
                Box::new(Profile::Sum(vec![
                    Profile::Constant(1.0),
                    Profile::sine(1.0, 0.5, 0.0, 0.0),
                ])),
            ),
        ];
        for p in &ps {
            for &t in &[-0.3, 0.05, 0.25, 0.5, 0.9, 1.5, 2.5] {
                let (_, d1, d2) = p.eval(t);
                let (n1, n2) = num_deriv(p, t);
                assert!(
                    (d1 - n1).abs() < 1e-6 * (1.0 + d1.abs()),
                    "{p:?} t={t}: {d1} vs {n1}"
                );
                assert!(
                    (d2 - n2).abs() < 1e-4 * (1.0 + d2.abs()),
                    "{p:?} t={t}: {d2} vs {n2}"
                );
            }
        }
    }

    #[test]
    fn spline_interpolates_and_is_natural() {
        let t = [0.0, 1.0, 2.5, 3.0];
        let y = [1.0, -1.0, 0.5, 2.0];
        let s = CubicSpline::natural(&t, &y).unwrap();
        for i in 0..4 {
            assert!((s.eval(t[i]).0 - y[i]).abs() < 1e-14);
        }
        assert!(s.eval(0.0).2.abs() < 1e-12);
        assert!(s.eval(3.0).2.abs() < 1e-12);
        // Second derivative is continuous across an interior knot.
        let (l, r) = (s.eval(1.0 - 1e-9).2, s.eval(1.0 + 1e-9).2);
        assert!((l - r).abs() < 1e-6);
    }

    #[test]
    fn spline_rejects_unsorted_table() {
        let e = CubicSpline::natural(&[0.0, 2.0, 1.0], &[0.0, 1.0, 2.0]).unwrap_err();
        assert!(e.to_string().contains("strictly increasing"), "{e}");
    }
}
