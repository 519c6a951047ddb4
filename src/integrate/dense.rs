//! Dense output: one accepted step's interpolant (RK45's quartic, DOP853's 7th order).

use super::dop853;
use super::rk45::tableau;
use nalgebra::SVector;

/// The method's continuous extension over one accepted step. Its polynomial coefficients are
/// formed on the first evaluation, so steps without output times cost nothing extra.
#[derive(Debug, Clone)]
pub struct DenseStep<const D: usize> {
    pub t_old: f64,
    pub t: f64,
    h: f64,
    y_old: SVector<f64, D>,
    k: [SVector<f64, D>; 7],
    q: std::cell::OnceCell<[SVector<f64, D>; 4]>,
}

impl<const D: usize> DenseStep<D> {
    pub(crate) fn new(
        t_old: f64,
        t: f64,
        y_old: SVector<f64, D>,
        k: &[SVector<f64, D>; 7],
    ) -> Self {
        DenseStep {
            t_old,
            t,
            h: t - t_old,
            y_old,
            k: *k,
            q: std::cell::OnceCell::new(),
        }
    }

    fn coefficients(&self) -> &[SVector<f64, D>; 4] {
        self.q.get_or_init(|| {
            let mut q = [SVector::<f64, D>::zeros(); 4];
            for (j, qj) in q.iter_mut().enumerate() {
                for (i, ki) in self.k.iter().enumerate() {
                    let p = tableau::P[i][j];
                    if p != 0.0 {
                        *qj += ki * p;
                    }
                }
            }
            q
        })
    }

    fn rows(&self) -> [[f64; D]; 4] {
        let q = self.coefficients();
        std::array::from_fn(|j| arr(&q[j]))
    }

    /// The interpolated state at `t` (within the step).
    #[inline]
    pub fn eval(&self, t: f64) -> SVector<f64, D> {
        let x = (t - self.t_old) / self.h;
        SVector::from(rk45_point(&arr(&self.y_old), &self.rows(), self.h, x))
    }

    /// The step's interpolant as the solvers store it.
    pub fn interp(&self) -> Interp<D> {
        Interp::Rk45 {
            t_old: self.t_old,
            h: self.h,
            y_old: arr(&self.y_old),
            q: self.rows(),
        }
    }
}

/// The state as an array.
#[inline(always)]
pub(crate) fn arr<const D: usize>(v: &SVector<f64, D>) -> [f64; D] {
    std::array::from_fn(|i| v[i])
}

/// One accepted step's interpolant in its method's own form (scipy's `RkDenseOutput` and
/// `Dop853DenseOutput`), valid on `[t_old, t_old + h]` and evaluated by extrapolation outside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Interp<const D: usize> {
    /// `y_old + h x (q0 + x (q1 + x (q2 + x q3)))`, x the fraction of the step.
    Rk45 {
        t_old: f64,
        h: f64,
        y_old: [f64; D],
        q: [[f64; D]; 4],
    },
    /// scipy's seven rows `F` (see [`dop853::dense_eval`]).
    Dop853 {
        t_old: f64,
        h: f64,
        y_old: [f64; D],
        f: [[f64; D]; 7],
    },
}

impl<const D: usize> Interp<D> {
    /// Start of the step.
    pub fn t_old(&self) -> f64 {
        match self {
            Interp::Rk45 { t_old, .. } | Interp::Dop853 { t_old, .. } => *t_old,
        }
    }

    /// End of the step.
    pub fn t(&self) -> f64 {
        match self {
            Interp::Rk45 { t_old, h, .. } | Interp::Dop853 { t_old, h, .. } => t_old + h,
        }
    }

    /// The interpolated state at `t` (a step of length zero, a run that took none, holds its
    /// state at every time, as scipy's `ConstantDenseOutput`).
    #[inline]
    pub fn eval(&self, t: f64) -> [f64; D] {
        match self {
            Interp::Rk45 { h, y_old, .. } | Interp::Dop853 { h, y_old, .. } if *h == 0.0 => *y_old,
            Interp::Rk45 { t_old, h, y_old, q } => rk45_point(y_old, q, *h, (t - t_old) / h),
            Interp::Dop853 { t_old, h, y_old, f } => dop853::dense_eval(y_old, f, (t - t_old) / h),
        }
    }

    /// The state at the step's start and the coefficient rows (4 for RK45, 7 for DOP853).
    pub fn rows(&self) -> (&[f64; D], &[[f64; D]]) {
        match self {
            Interp::Rk45 { y_old, q, .. } => (y_old, q),
            Interp::Dop853 { y_old, f, .. } => (y_old, f),
        }
    }
}

/// RK45's dense output at the fraction `x` of a step of length `h` (Horner).
#[inline(always)]
pub(crate) fn rk45_point<const D: usize>(
    y_old: &[f64; D],
    q: &[[f64; D]; 4],
    h: f64,
    x: f64,
) -> [f64; D] {
    std::array::from_fn(|c| {
        let inner = q[0][c] + (q[1][c] + (q[2][c] + q[3][c] * x) * x) * x;
        y_old[c] + inner * (h * x)
    })
}
