//! The method table: each Runge-Kutta pair (RK45, DOP853) as both drivers step with it (the
//! single run's [`Solver`](super::Solver) and the Monte Carlo lanes' engine), written once over
//! [`Real`]: its attempt, its dense output's extra stages and its interpolant. A driver turns a
//! run's [`Method`] into its pair once (`match method { Rk45 => f::<Rk45>(), .. }`) and is
//! generic over the pair from there.

use super::dense::{DenseStep, Interp};
use super::method::Method;
use super::{dop853, rk45};
use crate::kernel::Real;
use nalgebra::SVector;

/// The stage rows an attempt keeps: DOP853's 13 stages and its dense output's 3 (RK45 uses the
/// first 7).
pub const STAGE_ROWS: usize = dop853::tableau::STAGES_EXTENDED;
/// An attempt's stage derivatives, `k[0]` the FSAL derivative at the step's start.
pub type Rows<T, const D: usize> = [[T; D]; STAGE_ROWS];

/// One explicit Runge-Kutta pair, with scipy's tableau, error estimate and dense output.
pub trait Pair {
    const METHOD: Method;
    /// The stage holding the derivative at the new state (FSAL): the stages of an attempt.
    const FSAL: usize;
    /// The stages' nodes (fractions of the step).
    const C: &'static [f64];
    /// The evaluations a step's dense output needs of its own (DOP853's 3 extra stages).
    const EXTRA: usize;

    /// One attempt from `(t, y)` with step `h` (`k[0]` holds the derivative at `(t, y)`):
    /// fills the stages up to [`Pair::FSAL`] and returns the new state and the RMS error norm;
    /// `rhs(stage, t, y, k)` writes the derivative at `(t, y)` into the stage's row `k` (in
    /// place: a lane-wide row is hundreds of bytes, which a returned value would copy).
    fn attempt<T: Real, const D: usize, E>(
        t: T,
        y: &[T; D],
        h: T,
        k: &mut Rows<T, D>,
        atol: &[f64; D],
        rtol: f64,
        rhs: impl FnMut(usize, T, &[T; D], &mut [T; D]) -> Result<(), E>,
    ) -> Result<([T; D], T), E>;

    /// The dense output's extra stages of the step just accepted from `(t_old, y_old)`, into
    /// `k` (when [`Pair::EXTRA`] > 0).
    fn extra_stages<T: Real, const D: usize, E>(
        t_old: T,
        y_old: &[T; D],
        h: T,
        k: &mut Rows<T, D>,
        rhs: impl FnMut(usize, T, &[T; D], &mut [T; D]) -> Result<(), E>,
    ) -> Result<(), E>;

    /// The interpolant of the step from `(t_old, y_old)` to `(t, y_new)` of length `h`, from
    /// its stage rows (`row(s)`: read only for the rows the method's interpolant uses).
    fn interp<const D: usize>(
        t_old: f64,
        t: f64,
        h: f64,
        y_old: &[f64; D],
        y_new: &[f64; D],
        row: impl Fn(usize) -> [f64; D],
    ) -> Interp<D>;
}

/// Dormand-Prince 5(4), scipy's RK45.
pub struct Rk45;
/// Dormand-Prince 8(5,3), scipy's DOP853.
pub struct Dop853;

impl Pair for Rk45 {
    const METHOD: Method = Method::Rk45;
    const FSAL: usize = rk45::tableau::STAGES;
    const C: &'static [f64] = &rk45::tableau::C;
    const EXTRA: usize = 0;

    #[inline(always)]
    fn attempt<T: Real, const D: usize, E>(
        t: T,
        y: &[T; D],
        h: T,
        k: &mut Rows<T, D>,
        atol: &[f64; D],
        rtol: f64,
        rhs: impl FnMut(usize, T, &[T; D], &mut [T; D]) -> Result<(), E>,
    ) -> Result<([T; D], T), E> {
        let k7 = k
            .first_chunk_mut::<{ rk45::tableau::STAGES + 1 }>()
            .expect("16 stage rows hold RK45's 7");
        rk45::attempt(t, y, h, k7, atol, rtol, rhs)
    }

    #[inline(always)]
    fn extra_stages<T: Real, const D: usize, E>(
        _t_old: T,
        _y_old: &[T; D],
        _h: T,
        _k: &mut Rows<T, D>,
        _rhs: impl FnMut(usize, T, &[T; D], &mut [T; D]) -> Result<(), E>,
    ) -> Result<(), E> {
        Ok(())
    }

    fn interp<const D: usize>(
        t_old: f64,
        t: f64,
        _h: f64,
        y_old: &[f64; D],
        _y_new: &[f64; D],
        row: impl Fn(usize) -> [f64; D],
    ) -> Interp<D> {
        // The 7 stages of RK45's step (the other 9 rows are DOP853's).
        let k7: [SVector<f64, D>; rk45::tableau::STAGES + 1] =
            std::array::from_fn(|s| SVector::from(row(s)));
        DenseStep::new(t_old, t, SVector::from(*y_old), &k7).interp()
    }
}

impl Pair for Dop853 {
    const METHOD: Method = Method::Dop853;
    const FSAL: usize = dop853::tableau::STAGES;
    const C: &'static [f64] = &dop853::tableau::C;
    const EXTRA: usize = STAGE_ROWS - dop853::tableau::STAGES - 1;

    #[inline(always)]
    fn attempt<T: Real, const D: usize, E>(
        t: T,
        y: &[T; D],
        h: T,
        k: &mut Rows<T, D>,
        atol: &[f64; D],
        rtol: f64,
        rhs: impl FnMut(usize, T, &[T; D], &mut [T; D]) -> Result<(), E>,
    ) -> Result<([T; D], T), E> {
        dop853::attempt(t, y, h, k, atol, rtol, rhs)
    }

    #[inline(always)]
    fn extra_stages<T: Real, const D: usize, E>(
        t_old: T,
        y_old: &[T; D],
        h: T,
        k: &mut Rows<T, D>,
        rhs: impl FnMut(usize, T, &[T; D], &mut [T; D]) -> Result<(), E>,
    ) -> Result<(), E> {
        dop853::dense_stages(t_old, y_old, h, k, rhs)
    }

    fn interp<const D: usize>(
        t_old: f64,
        _t: f64,
        h: f64,
        y_old: &[f64; D],
        y_new: &[f64; D],
        row: impl Fn(usize) -> [f64; D],
    ) -> Interp<D> {
        // All 16 rows: the 13 stages and the dense output's 3.
        let k: Rows<f64, D> = std::array::from_fn(row);
        Interp::Dop853 {
            t_old,
            h,
            y_old: *y_old,
            f: dop853::rows_of(y_old, y_new, h, &k),
        }
    }
}
