//! The explicit Runge-Kutta stage sum every tableau (RK45's, DOP853's) steps with.

use crate::kernel::Real;

/// `y + h sum_j a[j] k[j]` over the stages in `k` (an explicit Runge-Kutta stage state or the
/// new state, for every tableau): summed in stage order from `a[0] k[0]`, zero coefficients
/// skipped (they would add exact zeros), the same rounding for a single sample and the lanes.
#[inline(always)]
pub(crate) fn combine<T: Real, const D: usize>(
    y: &[T; D],
    h: T,
    k: &[[T; D]],
    a: &[f64],
) -> [T; D] {
    let mut out = *y;
    for c in 0..D {
        let mut dy = k[0][c] * a[0];
        for j in 1..k.len() {
            if a[j] != 0.0 {
                dy += k[j][c] * a[j];
            }
        }
        out[c] = y[c] + dy * h;
    }
    out
}
