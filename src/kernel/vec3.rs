//! A 3-vector over [`Real`]: the kernel's only vector type (the lanes' `simd::V` is `Vec3<F>`).

use super::Real;
use std::ops::{Add, Mul, Neg, Sub};

/// Components x, y, z.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3<T>(pub T, pub T, pub T);

impl<T: Real> Vec3<T> {
    #[inline(always)]
    pub fn zero() -> Self {
        let z = T::splat(0.0);
        Vec3(z, z, z)
    }
    #[inline(always)]
    pub fn splat(x: f64, y: f64, z: f64) -> Self {
        Vec3(T::splat(x), T::splat(y), T::splat(z))
    }
    #[inline(always)]
    pub fn dot(&self, o: &Self) -> T {
        self.0 * o.0 + self.1 * o.1 + self.2 * o.2
    }
    #[inline(always)]
    pub fn cross(&self, o: &Self) -> Self {
        Vec3(
            self.1 * o.2 - self.2 * o.1,
            self.2 * o.0 - self.0 * o.2,
            self.0 * o.1 - self.1 * o.0,
        )
    }
    #[inline(always)]
    pub fn norm_squared(&self) -> T {
        self.dot(self)
    }
    #[inline(always)]
    pub fn to_array(self) -> [T; 3] {
        [self.0, self.1, self.2]
    }
    /// Lane `j`'s vector.
    #[inline(always)]
    pub fn lane_vec(&self, j: usize) -> Vec3<f64> {
        Vec3(self.0.lane(j), self.1.lane(j), self.2.lane(j))
    }
}

impl Vec3<f64> {
    pub fn to_na(self) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::new(self.0, self.1, self.2)
    }
    /// The matrix with these three columns (a rotation's columns as the kernel keeps them).
    pub fn columns_na(c: &[Vec3<f64>; 3]) -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::from_columns(&[c[0].to_na(), c[1].to_na(), c[2].to_na()])
    }
    pub fn from_na(v: &nalgebra::Vector3<f64>) -> Self {
        Vec3(v.x, v.y, v.z)
    }
}

impl<T: Real> Add for Vec3<T> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Vec3(self.0 + o.0, self.1 + o.1, self.2 + o.2)
    }
}

impl<T: Real> Sub for Vec3<T> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Vec3(self.0 - o.0, self.1 - o.1, self.2 - o.2)
    }
}

impl<T: Real> Neg for Vec3<T> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Vec3(-self.0, -self.1, -self.2)
    }
}

impl<T: Real> Mul<T> for Vec3<T> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: T) -> Self {
        Vec3(self.0 * s, self.1 * s, self.2 * s)
    }
}
