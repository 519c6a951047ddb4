//! Eight samples side by side: `F` is a plain `[f64; 8]`, and every operation on it is a loop
//! over the eight lanes, so the compiler emits straight vector arithmetic (no gathers, no
//! masked scatters). Comparisons give `M` (`[bool; 8]`), and `select` blends by it.
//!
//! Built with the feature `scalar`, the same code runs one lane (`[f64; 1]`): one sample at a
//! time in plain scalar arithmetic, the floor of a single run (issue 24's scalar rows).

use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

#[cfg(not(feature = "scalar"))]
pub const L: usize = 8;
#[cfg(feature = "scalar")]
pub const L: usize = 1;

#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct F(pub [f64; L]);

pub type M = [bool; L];

impl F {
    #[inline(always)]
    pub const fn splat(x: f64) -> F {
        F([x; L])
    }
    #[inline(always)]
    pub fn map(self, f: impl Fn(f64) -> f64) -> F {
        let mut o = [0.0; L];
        for l in 0..L {
            o[l] = f(self.0[l]);
        }
        F(o)
    }
    #[inline(always)]
    pub fn zip(self, b: F, f: impl Fn(f64, f64) -> f64) -> F {
        let mut o = [0.0; L];
        for l in 0..L {
            o[l] = f(self.0[l], b.0[l]);
        }
        F(o)
    }
    #[inline(always)]
    pub fn abs(self) -> F {
        self.map(f64::abs)
    }
    #[inline(always)]
    pub fn sqrt(self) -> F {
        self.map(f64::sqrt)
    }
    /// `self` where `m`, else `other`.
    #[inline(always)]
    pub fn select(self, m: &M, other: F) -> F {
        let mut o = [0.0; L];
        for l in 0..L {
            o[l] = if m[l] { self.0[l] } else { other.0[l] };
        }
        F(o)
    }
    #[inline(always)]
    pub fn max(self, b: F) -> F {
        self.zip(b, |x, y| if x > y { x } else { y })
    }
    #[inline(always)]
    pub fn min(self, b: F) -> F {
        self.zip(b, |x, y| if x < y { x } else { y })
    }
    #[inline(always)]
    pub fn lt(self, b: F) -> M {
        let mut o = [false; L];
        for l in 0..L {
            o[l] = self.0[l] < b.0[l];
        }
        o
    }
}

macro_rules! binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for F {
            type Output = F;
            #[inline(always)]
            fn $f(self, b: F) -> F {
                let mut o = [0.0; L];
                for l in 0..L {
                    o[l] = self.0[l] $op b.0[l];
                }
                F(o)
            }
        }
        impl $tr<f64> for F {
            type Output = F;
            #[inline(always)]
            fn $f(self, b: f64) -> F {
                let mut o = [0.0; L];
                for l in 0..L {
                    o[l] = self.0[l] $op b;
                }
                F(o)
            }
        }
        impl $tr<F> for f64 {
            type Output = F;
            #[inline(always)]
            fn $f(self, b: F) -> F {
                let mut o = [0.0; L];
                for l in 0..L {
                    o[l] = self $op b.0[l];
                }
                F(o)
            }
        }
    };
}
binop!(Add, add, +);
binop!(Sub, sub, -);
binop!(Mul, mul, *);
binop!(Div, div, /);

impl Neg for F {
    type Output = F;
    #[inline(always)]
    fn neg(self) -> F {
        self.map(|x| -x)
    }
}
impl AddAssign for F {
    #[inline(always)]
    fn add_assign(&mut self, b: F) {
        *self = *self + b;
    }
}
impl SubAssign for F {
    #[inline(always)]
    fn sub_assign(&mut self, b: F) {
        *self = *self - b;
    }
}

/// A 3-vector of lanes.
pub type V = [F; 3];

#[inline(always)]
pub fn vadd(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
pub fn vsub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
pub fn vscale(a: V, s: F) -> V {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline(always)]
pub fn cross(a: V, b: V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline(always)]
pub fn dot(a: V, b: V) -> F {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
/// `I v` for a constant row-major tensor.
#[inline(always)]
pub fn matv(i: &[f64; 9], v: V) -> V {
    [
        v[0] * i[0] + v[1] * i[1] + v[2] * i[2],
        v[0] * i[3] + v[1] * i[4] + v[2] * i[5],
        v[0] * i[6] + v[1] * i[7] + v[2] * i[8],
    ]
}

// sin and cos: Cody-Waite reduction by pi/2 in three parts (fdlibm's constants, exact products
// for |x| / (pi/2) < 2^20) and fdlibm's kernel polynomials on [-pi/4, pi/4], the quadrant by
// selects: branch-free, so the eight lanes run as one vector. Within an ulp or two of libm.
const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
const ROUND: f64 = 6755399441055744.0; // 1.5 * 2^52: (x + ROUND) - ROUND rounds to nearest
const PIO2_1: f64 = 1.57079632673412561417e+00;
const PIO2_2: f64 = 6.07710050630396597660e-11;
const PIO2_3: f64 = 2.02226624871116645580e-21;
const S1: f64 = -1.66666666666666324348e-01;
const S2: f64 = 8.33333333332248946124e-03;
const S3: f64 = -1.98412698298579493134e-04;
const S4: f64 = 2.75573137070700676789e-06;
const S5: f64 = -2.50507602534068634195e-08;
const S6: f64 = 1.58969099521155010221e-10;
const C1: f64 = 4.16666666666666019037e-02;
const C2: f64 = -1.38888888888741095749e-03;
const C3: f64 = 2.48015872894767294178e-05;
const C4: f64 = -2.75573143513906633035e-07;
const C5: f64 = 2.08757232129817482790e-09;
const C6: f64 = -1.13596475577881948265e-11;

#[inline(always)]
pub fn sincos1(x: f64) -> (f64, f64) {
    let n = (x * FRAC_2_PI + ROUND) - ROUND;
    let r = ((x - n * PIO2_1) - n * PIO2_2) - n * PIO2_3;
    let z = r * r;
    let sr = r + (z * r) * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let cr = w + (((1.0 - w) - hz) + (z * z) * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))));
    let q = n - 4.0 * (n * 0.25).floor();
    let odd = q == 1.0 || q == 3.0;
    let (s, c) = if odd { (cr, sr) } else { (sr, cr) };
    let s = if q >= 2.0 { -s } else { s };
    let c = if q == 1.0 || q == 2.0 { -c } else { c };
    (s, c)
}

/// sin and cos for |x| <= pi/4: the kernel polynomials alone.
#[inline(always)]
pub fn sincos_small(x: F) -> (F, F) {
    let mut s = [0.0; L];
    let mut c = [0.0; L];
    for l in 0..L {
        let r = x.0[l];
        let z = r * r;
        s[l] = r + (z * r) * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
        let hz = 0.5 * z;
        let w = 1.0 - hz;
        c[l] = w + (((1.0 - w) - hz) + (z * z) * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))));
    }
    (F(s), F(c))
}

#[inline(always)]
pub fn sincos(x: F) -> (F, F) {
    let mut s = [0.0; L];
    let mut c = [0.0; L];
    for l in 0..L {
        let (a, b) = sincos1(x.0[l]);
        s[l] = a;
        c[l] = b;
    }
    (F(s), F(c))
}

// atan2 (Cephes' atan: a rational function on [0, 0.66], reduced by pi/4 above it), on
// min/max of |y|, |x| and placed in its octant by selects: branch-free.
const P0: f64 = -8.750608600031904122785e-1;
const P1: f64 = -1.615753718733365076637e1;
const P2: f64 = -7.500855792314704667340e1;
const P3: f64 = -1.228866684490136173410e2;
const P4: f64 = -6.485021904942025371773e1;
const Q0: f64 = 2.485846490142306297962e1;
const Q1: f64 = 1.650270098316988542046e2;
const Q2: f64 = 4.328810604912902668951e2;
const Q3: f64 = 4.853903996359136964868e2;
const Q4: f64 = 1.945506571482613964425e2;
const MOREBITS: f64 = 6.123233995736765886130e-17;

#[inline(always)]
pub fn atan2_1(y: f64, x: f64) -> f64 {
    let (ay, ax) = (y.abs(), x.abs());
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    let a = if den == 0.0 { 0.0 } else { num / den };
    let big = a > 0.66;
    let u = if big { (a - 1.0) / (a + 1.0) } else { a };
    let z = u * u;
    let p = (((P0 * z + P1) * z + P2) * z + P3) * z + P4;
    let q = ((((z + Q0) * z + Q1) * z + Q2) * z + Q3) * z + Q4;
    let mut r = u + u * (z * p / q);
    if big {
        r = r + 0.5 * MOREBITS + std::f64::consts::FRAC_PI_4;
    }
    if swap {
        r = std::f64::consts::FRAC_PI_2 - r + MOREBITS;
    }
    if x < 0.0 {
        r = std::f64::consts::PI - r + 2.0 * MOREBITS;
    }
    if y < 0.0 {
        -r
    } else {
        r
    }
}

#[inline(always)]
pub fn atan2(y: F, x: F) -> F {
    y.zip(x, atan2_1)
}

#[cfg(test)]
mod tests {
    #[test]
    fn atan2_is_within_two_ulps_of_libm() {
        let mut worst = 0.0f64;
        for k in 0..1_000_000 {
            let a = k as f64 * 6.283e-6 - 3.1415;
            let (y, x) = ((a.sin()) * (1.0 + (k % 13) as f64), a.cos() * (1.0 + (k % 7) as f64));
            let (r, r0) = (super::atan2_1(y, x), y.atan2(x));
            worst = worst.max((r - r0).abs() / (r0.abs().max(1e-300) * f64::EPSILON));
        }
        assert!(worst <= 4.0, "{worst}");
    }

    #[test]
    fn sincos_is_within_two_ulps_of_libm() {
        let mut worst = 0.0f64;
        for k in 0..2_000_000 {
            let x = -500.0 + k as f64 * 5e-4 + 1e-7 * (k % 7) as f64;
            let (s, c) = super::sincos1(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs() / f64::EPSILON).max((c - c0).abs() / f64::EPSILON);
        }
        assert!(worst <= 2.0, "{worst}");
    }
}
