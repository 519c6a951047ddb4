//! docs/MODEL.md's arithmetic written once, over [`Real`]: `f64` for single runs and
//! [`crate::kernel::simd::F`] for `W` Monte Carlo samples side by side. Only the
//! IEEE operations both implement exactly rounded are used (never a fused multiply-add), and the
//! one sine and the one arctangent are fdlibm's ([`sine`], [`atan`]), so a lane's numbers are
//! those of the scalar path bit for bit.

pub mod atan;
pub mod dual;
pub mod equations;
pub mod outputs;
pub mod simd;
pub mod sine;
mod vec3;

pub use vec3::Vec3;

use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// The arithmetic the kernel needs: a double, or a vector of doubles operated on lane by lane.
pub trait Real:
    Copy
    + Default
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
{
    /// How many independent numbers one value holds (1 for `f64`).
    const LANES: usize;
    fn splat(x: f64) -> Self;
    /// Lane `j`'s number.
    fn lane(self, j: usize) -> f64;
    fn set_lane(&mut self, j: usize, x: f64);
    /// The lanes where `mask` is set take `a`'s numbers (`mask` has `LANES` entries).
    fn select(self, mask: &[bool], a: Self) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    /// sin and cos by fdlibm's kernels ([`sine::sin_cos1`]).
    fn sin_cos(self) -> (Self, Self);
    /// `atan2(self, x)` by fdlibm's atan ([`atan::atan2_1`]).
    fn atan2(self, x: Self) -> Self;
    /// `self if self > o else o` (a compare and select: NaN in `self` gives `o`).
    fn gt_max(self, o: Self) -> Self;
    /// `self if self < o else o`.
    fn lt_min(self, o: Self) -> Self;
}

impl Real for f64 {
    const LANES: usize = 1;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn lane(self, _j: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn set_lane(&mut self, _j: usize, x: f64) {
        *self = x;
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
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        sine::sin_cos1(self)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        atan::atan2_1(self, x)
    }
    #[inline(always)]
    fn gt_max(self, o: Self) -> Self {
        if self > o {
            self
        } else {
            o
        }
    }
    #[inline(always)]
    fn lt_min(self, o: Self) -> Self {
        if self < o {
            self
        } else {
            o
        }
    }
}

/// The tests' uniform draws in [0, 1): a 64-bit linear congruential generator (Knuth's
/// constants), the top 53 bits.
#[cfg(test)]
pub(crate) fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6_364_136_223_846_793_005)
        .wrapping_add(1_442_695_040_888_963_407);
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

/// (sin, cos) of the angle of the rotation `r r0^T` from the columns of both: half the norm of
/// `sum_k r0_k x r_k`, and `(trace - 1) / 2`.
#[inline(always)]
pub fn rotation_sc<T: Real>(r: &[Vec3<T>; 3], r0: &[Vec3<T>; 3]) -> (T, T) {
    let skew = r0[0].cross(&r[0]) + r0[1].cross(&r[1]) + r0[2].cross(&r[2]);
    let tr = r[0].dot(&r0[0]) + r[1].dot(&r0[1]) + r[2].dot(&r0[2]);
    (skew.norm_squared().sqrt() * 0.5, (tr - 1.0) * 0.5)
}

/// The angle (rad, in [0, pi]) of the rotation from orientation `r0` to `r` (columns):
/// `atan2` of [`rotation_sc`], accurate near zero and near pi.
#[inline(always)]
pub fn rotation_angle<T: Real>(r: &[Vec3<T>; 3], r0: &[Vec3<T>; 3]) -> T {
    let (s, c) = rotation_sc(r, r0);
    s.atan2(c)
}

/// The angle between two vectors, `atan2(|a x b|, a . b)` (accurate near zero and near pi).
#[inline(always)]
pub fn angle_between<T: Real>(a: &[T; 3], b: &[T; 3]) -> T {
    let c = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let s = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    s.atan2(a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
}
