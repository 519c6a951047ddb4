//! Dormand-Prince 5(4), scipy's RK45: the tableau and one step attempt.

use super::stages::combine;
use crate::kernel::Real;

/// The Dormand-Prince 5(4) tableau (Dormand & Prince 1980; Shampine 1986 for the dense output).
pub mod tableau {
    pub const STAGES: usize = 6;
    pub const C: [f64; 6] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0];
    pub const A: [[f64; 5]; 6] = [
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
        ],
    ];
    /// Fifth-order weights (the propagated solution).
    pub const B: [f64; 6] = [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ];
    /// Error weights: B minus the embedded fourth-order weights, over the 7 FSAL stages.
    pub const E: [f64; 7] = [
        -71.0 / 57600.0,
        0.0,
        71.0 / 16695.0,
        -71.0 / 1920.0,
        17253.0 / 339200.0,
        -22.0 / 525.0,
        1.0 / 40.0,
    ];
    /// Dense-output coefficients: y(t_old + x h) = y_old + h sum_j (K^T P)_j x^(j+1).
    pub const P: [[f64; 4]; 7] = [
        [
            1.0,
            -8048581381.0 / 2820520608.0,
            8663915743.0 / 2820520608.0,
            -12715105075.0 / 11282082432.0,
        ],
        [0.0, 0.0, 0.0, 0.0],
        [
            0.0,
            131558114200.0 / 32700410799.0,
            -68118460800.0 / 10900136933.0,
            87487479700.0 / 32700410799.0,
        ],
        [
            0.0,
            -1754552775.0 / 470086768.0,
            14199869525.0 / 1410260304.0,
            -10690763975.0 / 1880347072.0,
        ],
        [
            0.0,
            127303824393.0 / 49829197408.0,
            -318862633887.0 / 49829197408.0,
            701980252875.0 / 199316789632.0,
        ],
        [
            0.0,
            -282668133.0 / 205662961.0,
            2019193451.0 / 616988883.0,
            -1453857185.0 / 822651844.0,
        ],
        [
            0.0,
            40617522.0 / 29380423.0,
            -110615467.0 / 29380423.0,
            69997945.0 / 29380423.0,
        ],
    ];
    /// Order of the error estimator; the step-size exponent is -1 / (ORDER + 1).
    pub const ERROR_ESTIMATOR_ORDER: i32 = 4;
}

/// One Dormand-Prince attempt from `(t, y)` with step `h`, written once for a single sample
/// (`f64`) and for the lanes (each lane with its own t and h): `k[0]` holds the FSAL
/// derivative at `(t, y)`; fills the other stages (the last one, `k[STAGES]`, is the derivative
/// at the new state) and returns the new state and the RMS error norm. Zero coefficients of the
/// tableau are skipped (they would add exact zeros).
#[inline(always)]
pub(crate) fn attempt<T: Real, const D: usize, E>(
    t: T,
    y: &[T; D],
    h: T,
    k: &mut [[T; D]; tableau::STAGES + 1],
    atol: &[f64; D],
    rtol: f64,
    mut rhs: impl FnMut(usize, T, &[T; D], &mut [T; D]) -> std::result::Result<(), E>,
) -> std::result::Result<([T; D], T), E> {
    use tableau::{A, B, C, E as ERR, STAGES};
    for s in 1..STAGES {
        let ys = combine(y, h, &k[..s], &A[s]);
        rhs(s, t + h * C[s], &ys, &mut k[s])?;
    }
    let y_new = combine(y, h, &k[..STAGES], &B);
    rhs(STAGES, t + h, &y_new, &mut k[STAGES])?;
    let mut sum = T::splat(0.0);
    for c in 0..D {
        let scale = y[c].abs().gt_max(y_new[c].abs()) * rtol + atol[c];
        let mut err = k[0][c] * ERR[0];
        for j in 1..=STAGES {
            if ERR[j] != 0.0 {
                err += k[j][c] * ERR[j];
            }
        }
        let e = err * h / scale;
        sum += e * e;
    }
    Ok((y_new, (sum / D as f64).sqrt()))
}
