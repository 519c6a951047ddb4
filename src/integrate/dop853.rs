//! Dormand-Prince 8(5,3) (scipy's `DOP853`): the tableau as data, one attempt with the combined
//! 5th/3rd-order error norm, and the 7th-order dense output from three extra stages.
//!
//! Coefficients from Hairer's `dop853.f` as scipy's `dop853_coefficients.py` lists them
//! (E. Hairer, S. P. Norsett, G. Wanner, "Solving ODEs I", II.10); the step control is the
//! shared [`crate::integrate::StepControl`] with the error exponent -1/8.

use super::stages::combine;
use crate::kernel::Real;

/// The DOP853 tableau: 12 stages plus the FSAL stage, then 3 stages for the dense output.
pub mod tableau {
    pub const STAGES: usize = 12;
    pub const STAGES_EXTENDED: usize = 16;
    /// Order of the error estimator; the step-size exponent is -1 / (ORDER + 1).
    pub const ERROR_ESTIMATOR_ORDER: i32 = 7;
    pub const C: [f64; 16] = [
        0.0,
        0.05260015195876773,
        0.0789002279381516,
        0.1183503419072274,
        0.2816496580927726,
        0.3333333333333333,
        0.25,
        0.3076923076923077,
        0.6512820512820513,
        0.6,
        0.8571428571428571,
        1.0,
        1.0,
        0.1,
        0.2,
        0.7777777777777778,
    ];
    pub const A: [[f64; 15]; 16] = [
        [
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        ],
        [
            0.05260015195876773,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            0.0197250569845379,
            0.0591751709536137,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            0.02958758547680685,
            0.0,
            0.08876275643042054,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            0.2413651341592667,
            0.0,
            -0.8845494793282861,
            0.924834003261792,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            0.037037037037037035,
            0.0,
            0.0,
            0.17082860872947386,
            0.12546768756682242,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            0.037109375,
            0.0,
            0.0,
            0.17025221101954405,
            0.06021653898045596,
            -0.017578125,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            0.03709200011850479,
            0.0,
            0.0,
            0.17038392571223998,
            0.10726203044637328,
            -0.015319437748624402,
            0.008273789163814023,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            0.6241109587160757,
            0.0,
            0.0,
            -3.3608926294469414,
            -0.868219346841726,
            27.59209969944671,
            20.154067550477894,
            -43.48988418106996,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            0.47766253643826434,
            0.0,
            0.0,
            -2.4881146199716677,
            -0.590290826836843,
            21.230051448181193,
            15.279233632882423,
            -33.28821096898486,
            -0.020331201708508627,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            -0.9371424300859873,
            0.0,
            0.0,
            5.186372428844064,
            1.0914373489967295,
            -8.149787010746927,
            -18.52006565999696,
            22.739487099350505,
            2.4936055526796523,
            -3.0467644718982196,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            2.273310147516538,
            0.0,
            0.0,
            -10.53449546673725,
            -2.0008720582248625,
            -17.9589318631188,
            27.94888452941996,
            -2.8589982771350235,
            -8.87285693353063,
            12.360567175794303,
            0.6433927460157636,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            0.054293734116568765,
            0.0,
            0.0,
            0.0,
            0.0,
            4.450312892752409,
            1.8915178993145003,
            -5.801203960010585,
            0.3111643669578199,
            -0.1521609496625161,
            0.20136540080403034,
            0.04471061572777259,
            0.0,
            0.0,
            0.0,
        ],
        [
            0.056167502283047954,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.25350021021662483,
            -0.2462390374708025,
            -0.12419142326381637,
            0.15329179827876568,
            0.00820105229563469,
            0.007567897660545699,
            -0.008298,
            0.0,
            0.0,
        ],
        [
            0.03183464816350214,
            0.0,
            0.0,
            0.0,
            0.0,
            0.028300909672366776,
            0.053541988307438566,
            -0.05492374857139099,
            0.0,
            0.0,
            -0.00010834732869724932,
            0.0003825710908356584,
            -0.00034046500868740456,
            0.1413124436746325,
            0.0,
        ],
        [
            -0.42889630158379194,
            0.0,
            0.0,
            0.0,
            0.0,
            -4.697621415361164,
            7.683421196062599,
            4.06898981839711,
            0.3567271874552811,
            0.0,
            0.0,
            0.0,
            -0.0013990241651590145,
            2.9475147891527724,
            -9.15095847217987,
        ],
    ];
    pub const B: [f64; 12] = [
        0.054293734116568765,
        0.0,
        0.0,
        0.0,
        0.0,
        4.450312892752409,
        1.8915178993145003,
        -5.801203960010585,
        0.3111643669578199,
        -0.1521609496625161,
        0.20136540080403034,
        0.04471061572777259,
    ];
    pub const E3: [f64; 13] = [
        -0.18980075407240762,
        0.0,
        0.0,
        0.0,
        0.0,
        4.450312892752409,
        1.8915178993145003,
        -5.801203960010585,
        -0.4226823213237919,
        -0.1521609496625161,
        0.20136540080403034,
        0.02265179219836082,
        0.0,
    ];
    pub const E5: [f64; 13] = [
        0.01312004499419488,
        0.0,
        0.0,
        0.0,
        0.0,
        -1.2251564463762044,
        -0.4957589496572502,
        1.6643771824549864,
        -0.35032884874997366,
        0.3341791187130175,
        0.08192320648511571,
        -0.022355307863886294,
        0.0,
    ];
    pub const D: [[f64; 16]; 4] = [
        [
            -8.428938276109013,
            0.0,
            0.0,
            0.0,
            0.0,
            0.5667149535193777,
            -3.0689499459498917,
            2.38466765651207,
            2.117034582445028,
            -0.871391583777973,
            2.2404374302607883,
            0.6315787787694688,
            -0.08899033645133331,
            18.148505520854727,
            -9.194632392478356,
            -4.436036387594894,
        ],
        [
            10.427508642579134,
            0.0,
            0.0,
            0.0,
            0.0,
            242.28349177525817,
            165.20045171727028,
            -374.5467547226902,
            -22.113666853125306,
            7.733432668472264,
            -30.674084731089398,
            -9.332130526430229,
            15.697238121770845,
            -31.139403219565178,
            -9.35292435884448,
            35.81684148639408,
        ],
        [
            19.985053242002433,
            0.0,
            0.0,
            0.0,
            0.0,
            -387.0373087493518,
            -189.17813819516758,
            527.8081592054236,
            -11.57390253995963,
            6.8812326946963,
            -1.0006050966910838,
            0.7777137798053443,
            -2.778205752353508,
            -60.19669523126412,
            84.32040550667716,
            11.99229113618279,
        ],
        [
            -25.69393346270375,
            0.0,
            0.0,
            0.0,
            0.0,
            -154.18974869023643,
            -231.5293791760455,
            357.6391179106141,
            93.40532418362432,
            -37.45832313645163,
            104.0996495089623,
            29.8402934266605,
            -43.53345659001114,
            96.32455395918828,
            -39.17726167561544,
            -149.72683625798564,
        ],
    ];
}

/// One DOP853 attempt from `(t, y)` with step `h`, written once for a single sample (`f64`)
/// and for the Monte Carlo lanes (each lane with its own t and h): `k[0]` holds the derivative
/// at `(t, y)`; fills stages 1..=12 (`k[12]` is the derivative at the new state; `rhs` gets the
/// stage's index) and returns the new state and scipy's error norm
/// `|h| |err5|^2 / sqrt((|err5|^2 + 0.01 |err3|^2) D)` (0 when both estimates vanish).
#[inline(always)]
pub(crate) fn attempt<T: Real, const D: usize, E>(
    t: T,
    y: &[T; D],
    h: T,
    k: &mut [[T; D]; tableau::STAGES_EXTENDED],
    atol: &[f64; D],
    rtol: f64,
    mut rhs: impl FnMut(usize, T, &[T; D], &mut [T; D]) -> std::result::Result<(), E>,
) -> std::result::Result<([T; D], T), E> {
    use tableau::{A, B, C, E3, E5, STAGES};
    for s in 1..STAGES {
        let ys = combine(y, h, &k[..s], &A[s]);
        rhs(s, t + h * C[s], &ys, &mut k[s])?;
    }
    let y_new = combine(y, h, &k[..STAGES], &B);
    rhs(STAGES, t + h, &y_new, &mut k[STAGES])?;
    let zero = T::splat(0.0);
    let (mut n5, mut n3) = (zero, zero);
    for c in 0..D {
        let scale = y[c].abs().gt_max(y_new[c].abs()) * rtol + atol[c];
        let (mut e5, mut e3) = (zero, zero);
        for j in 0..=STAGES {
            if E5[j] != 0.0 {
                e5 += k[j][c] * E5[j];
            }
            if E3[j] != 0.0 {
                e3 += k[j][c] * E3[j];
            }
        }
        let (e5, e3) = (e5 / scale, e3 / scale);
        n5 += e5 * e5;
        n3 += e3 * e3;
    }
    let denom = n5 + n3 * 0.01;
    let mut norm = h.abs() * n5 / (denom * D as f64).sqrt();
    // scipy's norm is 0 when both estimates vanish (not 0 / 0).
    for j in 0..T::LANES {
        if n5.lane(j) == 0.0 && n3.lane(j) == 0.0 {
            norm.set_lane(j, 0.0);
        }
    }
    Ok((y_new, norm))
}

/// The three extra stages of DOP853's dense output for the step from `(t_old, y_old)` of
/// length `h`, into `k[13..16]` (`k[0..13]` as the accepted attempt left them); `rhs` gets the
/// stage's index. For a single sample and the lanes alike.
#[inline(always)]
pub(crate) fn dense_stages<T: Real, const D: usize, E>(
    t_old: T,
    y_old: &[T; D],
    h: T,
    k: &mut [[T; D]; tableau::STAGES_EXTENDED],
    mut rhs: impl FnMut(usize, T, &[T; D], &mut [T; D]) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    use tableau::{A, C, STAGES, STAGES_EXTENDED};
    for s in STAGES + 1..STAGES_EXTENDED {
        let ys = combine(y_old, h, &k[..s], &A[s]);
        rhs(s, t_old + h * C[s], &ys, &mut k[s])?;
    }
    Ok(())
}

/// scipy's seven interpolation rows `F` of one accepted step from its 16 stages (see
/// [`dense_stages`]), with `y(t_old + x h) = y_old + x (F0 + (1-x) (F1 + x (F2 + (1-x) (F3 +
/// x (F4 + (1-x) (F5 + x F6))))))`.
pub(crate) fn rows_of<const D: usize>(
    y_old: &[f64; D],
    y: &[f64; D],
    h: f64,
    k: &[[f64; D]; tableau::STAGES_EXTENDED],
) -> [[f64; D]; 7] {
    use tableau::{D as DD, STAGES, STAGES_EXTENDED};
    let f_old = k[0];
    let f_new = k[STAGES];
    let mut rows = [[0.0; D]; 7];
    for c in 0..D {
        let dy = y[c] - y_old[c];
        rows[0][c] = dy;
        rows[1][c] = h * f_old[c] - dy;
        rows[2][c] = 2.0 * dy - h * (f_new[c] + f_old[c]);
        for r in 0..4 {
            let mut acc = 0.0;
            for j in 0..STAGES_EXTENDED {
                if DD[r][j] != 0.0 {
                    acc += DD[r][j] * k[j][c];
                }
            }
            rows[3 + r][c] = h * acc;
        }
    }
    rows
}

/// Evaluate scipy's `Dop853DenseOutput` at the fraction `x` of the step.
#[inline]
pub(crate) fn dense_eval<const D: usize>(
    y_old: &[f64; D],
    rows: &[[f64; D]; 7],
    x: f64,
) -> [f64; D] {
    let mut y = [0.0; D];
    for c in 0..D {
        let mut v = 0.0;
        for (i, f) in rows.iter().rev().enumerate() {
            v += f[c];
            v *= if i % 2 == 0 { x } else { 1.0 - x };
        }
        y[c] = v + y_old[c];
    }
    y
}

#[cfg(test)]
mod tests {
    use super::tableau::*;

    #[test]
    fn tableau_invariants() {
        for s in 0..STAGES_EXTENDED {
            let row: f64 = A[s].iter().sum();
            assert!((row - C[s]).abs() < 1e-13, "row {s}: {row} vs {}", C[s]);
        }
        assert!((B.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        // The embedded estimates are differences of consistent weights: they sum to zero.
        assert!(E5.iter().sum::<f64>().abs() < 1e-14);
        assert!(E3.iter().sum::<f64>().abs() < 1e-14);
        // Eighth-order quadrature conditions: sum b c^(p-1) = 1/p for p = 1..8.
        for p in 1..=8 {
            let s: f64 = (0..STAGES).map(|i| B[i] * C[i].powi(p - 1)).sum();
            assert!((s - 1.0 / p as f64).abs() < 1e-13, "p {p}: {s}");
        }
    }
}
