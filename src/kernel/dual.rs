//! Forward-mode dual numbers: a value and its gradient with respect to `K` seeded inputs, as a
//! [`Real`], so that the kernel's equations evaluated on them give exact derivatives (to
//! rounding, no step size): the designer's linearisation reads `A` and `B` off `q''` this way.

use super::Real;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// `v + sum_k g[k] e_k`, with `e_k e_j = 0`: first derivatives carried exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dual<const K: usize> {
    pub v: f64,
    pub g: [f64; K],
}

impl<const K: usize> Default for Dual<K> {
    fn default() -> Self {
        Dual::constant(0.0)
    }
}

impl<const K: usize> Dual<K> {
    /// A number that depends on none of the inputs.
    #[inline(always)]
    pub fn constant(v: f64) -> Self {
        Dual { v, g: [0.0; K] }
    }

    /// Input `k` with value `v` (its gradient is the unit vector e_k).
    #[inline(always)]
    pub fn seed(v: f64, k: usize) -> Self {
        let mut g = [0.0; K];
        g[k] = 1.0;
        Dual { v, g }
    }

    /// `f(v)` with derivative `df` (the chain rule).
    #[inline(always)]
    fn chain(self, f: f64, df: f64) -> Self {
        Dual {
            v: f,
            g: self.g.map(|x| x * df),
        }
    }
}

impl<const K: usize> Add for Dual<K> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Dual {
            v: self.v + o.v,
            g: std::array::from_fn(|k| self.g[k] + o.g[k]),
        }
    }
}

impl<const K: usize> Sub for Dual<K> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Dual {
            v: self.v - o.v,
            g: std::array::from_fn(|k| self.g[k] - o.g[k]),
        }
    }
}

impl<const K: usize> Mul for Dual<K> {
    type Output = Self;
    /// The product rule (its `+` is not a slip).
    #[allow(clippy::suspicious_arithmetic_impl)]
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Dual {
            v: self.v * o.v,
            g: std::array::from_fn(|k| self.g[k] * o.v + self.v * o.g[k]),
        }
    }
}

impl<const K: usize> Div for Dual<K> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.v;
        let v = self.v * inv;
        Dual {
            v,
            g: std::array::from_fn(|k| (self.g[k] - v * o.g[k]) * inv),
        }
    }
}

impl<const K: usize> Neg for Dual<K> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Dual {
            v: -self.v,
            g: self.g.map(|x| -x),
        }
    }
}

impl<const K: usize> Add<f64> for Dual<K> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: f64) -> Self {
        Dual {
            v: self.v + o,
            g: self.g,
        }
    }
}

impl<const K: usize> Sub<f64> for Dual<K> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: f64) -> Self {
        Dual {
            v: self.v - o,
            g: self.g,
        }
    }
}

impl<const K: usize> Mul<f64> for Dual<K> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        Dual {
            v: self.v * o,
            g: self.g.map(|x| x * o),
        }
    }
}

impl<const K: usize> Div<f64> for Dual<K> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: f64) -> Self {
        Dual {
            v: self.v / o,
            g: self.g.map(|x| x / o),
        }
    }
}

impl<const K: usize> AddAssign for Dual<K> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl<const K: usize> SubAssign for Dual<K> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}

impl<const K: usize> MulAssign for Dual<K> {
    #[inline(always)]
    fn mul_assign(&mut self, o: Self) {
        *self = *self * o;
    }
}

impl<const K: usize> Real for Dual<K> {
    /// One number (with its gradient).
    const LANES: usize = 1;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Dual::constant(x)
    }
    #[inline(always)]
    fn lane(self, _j: usize) -> f64 {
        self.v
    }
    /// Sets the value; the number becomes a constant (a parameter, not an input).
    #[inline(always)]
    fn set_lane(&mut self, _j: usize, x: f64) {
        *self = Dual::constant(x);
    }
    #[inline(always)]
    fn select(self, mask: &[bool], a: Self) -> Self {
        if mask[0] {
            a
        } else {
            self
        }
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        // d sqrt(x) = dx / (2 sqrt x); at x = 0 the derivative is infinite unless dx = 0,
        // which is the only case the kernel meets (|a x b| of parallel constants).
        let d = if s > 0.0 { 0.5 / s } else { 0.0 };
        self.chain(s, d)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        if self.v < 0.0 {
            -self
        } else {
            self
        }
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = <f64 as Real>::sin_cos(self.v);
        (self.chain(s, c), self.chain(c, -s))
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        // d atan2(y, x) = (x dy - y dx) / (x^2 + y^2).
        let (y, xv) = (self.v, x.v);
        let r2 = y * y + xv * xv;
        let inv = if r2 > 0.0 { 1.0 / r2 } else { 0.0 };
        Dual {
            v: <f64 as Real>::atan2(y, xv),
            g: std::array::from_fn(|k| (xv * self.g[k] - y * x.g[k]) * inv),
        }
    }
    #[inline(always)]
    fn gt_max(self, o: Self) -> Self {
        if self.v > o.v {
            self
        } else {
            o
        }
    }
    #[inline(always)]
    fn lt_min(self, o: Self) -> Self {
        if self.v < o.v {
            self
        } else {
            o
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_of_elementary_functions_match_their_closed_forms() {
        let x = Dual::<2>::seed(0.7, 0);
        let y = Dual::<2>::seed(-1.3, 1);
        let f = (x * y + x.sin_cos().0) / (y * y + 2.0);
        // d/dx, d/dy of (x y + sin x) / (y^2 + 2).
        let den = 1.3f64 * 1.3 + 2.0;
        let num = 0.7 * -1.3 + 0.7f64.sin();
        assert!((f.v - num / den).abs() < 1e-15);
        assert!((f.g[0] - (-1.3 + 0.7f64.cos()) / den).abs() < 1e-15);
        assert!((f.g[1] - (0.7 * den - num * 2.0 * -1.3) / (den * den)).abs() < 1e-15);
        let a = y.atan2(x);
        let r2 = 0.49 + 1.69;
        assert!((a.g[0] - (1.3 / r2)).abs() < 1e-15);
        assert!((a.g[1] - (0.7 / r2)).abs() < 1e-15);
        let s = (x * x).sqrt();
        assert!((s.g[0] - 1.0).abs() < 1e-15);
        assert_eq!((-x).abs().g[0], 1.0);
    }
}
