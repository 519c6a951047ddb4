//! The kernel's one arctangent: fdlibm's atan (s_atan.c) with its five argument ranges chosen
//! branch-free, inside fdlibm's atan2 (e_atan2.c) quadrant rule, within about 1 ulp of the
//! true value. Branch-free for finite non-zero arguments, so that the lanes' loop over it
//! ([`crate::kernel::simd`]'s `atan2`) vectorises and single runs and lanes agree bit for
//! bit; zeros, infinities and NaN go to `f64::atan2` (IEEE's signed-zero and infinity rules),
//! in both.

// fdlibm's constants are quoted as fdlibm prints them (s_atan.c, e_atan2.c).
#![allow(clippy::excessive_precision)]

/// atan(0.5), atan(1), atan(1.5), atan(inf) split into a high part and the rest (fdlibm's high
/// parts of atan(1) and atan(inf) are the doubles nearest pi/4 and pi/2).
const ATAN_HI: [f64; 4] = [
    4.636_476_090_008_060_935_15e-01,
    std::f64::consts::FRAC_PI_4,
    9.827_937_232_473_290_540_82e-01,
    std::f64::consts::FRAC_PI_2,
];
const ATAN_LO: [f64; 4] = [
    2.269_877_745_296_168_709_24e-17,
    3.061_616_997_868_383_017_93e-17,
    1.390_331_103_123_099_845_16e-17,
    6.123_233_995_736_766_035_87e-17,
];
const AT: [f64; 11] = [
    3.333_333_333_333_293_180_27e-01,
    -1.999_999_999_987_648_324_76e-01,
    1.428_571_427_250_346_637_11e-01,
    -1.111_111_040_546_235_578_80e-01,
    9.090_887_133_436_506_561_96e-02,
    -7.691_876_205_044_829_994_95e-02,
    6.661_073_137_387_531_206_69e-02,
    -5.833_570_133_790_573_486_45e-02,
    4.976_877_994_615_932_360_17e-02,
    -3.653_157_274_421_691_552_70e-02,
    1.628_582_011_536_578_236_23e-02,
];
const PI: f64 = std::f64::consts::PI;
const PI_LO: f64 = 1.224_646_799_147_353_177_2e-16;
/// 2^60: e_atan2.c's bound on |y / x| past which the angle is +-pi/2 in either half-plane.
const FAR: f64 = 1_152_921_504_606_846_976.0;

/// Whether `atan2(y, x)` takes the branch-free path (both finite and non-zero).
#[inline(always)]
pub(crate) fn regular(y: f64, x: f64) -> bool {
    y.is_finite() && x.is_finite() && y != 0.0 && x != 0.0
}

/// atan2 of one pair by the same arithmetic as the lanes (for scalar callers that must agree
/// with them bit for bit).
#[inline(always)]
pub fn atan2_1(y: f64, x: f64) -> f64 {
    if !regular(y, x) {
        return y.atan2(x);
    }
    reduced_atan2(y, x)
}

/// fdlibm's atan2 for finite non-zero `y`, `x`: atan(|y / x|) by s_atan.c's reduction to one of
/// five ranges (selected, not branched to), then the quadrant.
#[inline(always)]
pub(crate) fn reduced_atan2(y: f64, x: f64) -> f64 {
    // |y / x| overflows to inf (atan: pi/2 by the last range) or underflows to 0 (atan 0):
    // both exact limits of the true value's rounding.
    let a = (y / x).abs();
    // s_atan.c's ranges: [0, 7/16) as it is; [7/16, 11/16), [11/16, 19/16), [19/16, 39/16)
    // about 0.5, 1 and 1.5; beyond, through -1/a.
    let (num, den, hi, lo) = if a < 0.4375 {
        (a, 1.0, 0.0, 0.0)
    } else if a < 0.6875 {
        (2.0 * a - 1.0, 2.0 + a, ATAN_HI[0], ATAN_LO[0])
    } else if a < 1.1875 {
        (a - 1.0, a + 1.0, ATAN_HI[1], ATAN_LO[1])
    } else if a < 2.4375 {
        (a - 1.5, 1.0 + 1.5 * a, ATAN_HI[2], ATAN_LO[2])
    } else {
        (-1.0, a, ATAN_HI[3], ATAN_LO[3])
    };
    // a / 1 is a exactly.
    let r = num / den;
    let z = r * r;
    let w = z * z;
    let s1 = z * (AT[0] + w * (AT[2] + w * (AT[4] + w * (AT[6] + w * (AT[8] + w * AT[10])))));
    let s2 = w * (AT[1] + w * (AT[3] + w * (AT[5] + w * (AT[7] + w * AT[9]))));
    // fdlibm's `hi - ((r (s1 + s2) - lo) - r)`; in the first range (hi = lo = 0) this is its
    // `r - r (s1 + s2)` exactly (0 - v and v - 0 are exact, -(p - q) is q - p).
    let at = hi - ((r * (s1 + s2) - lo) - r);
    // The quadrant: y's sign, and pi less the angle when x < 0, except (as e_atan2.c) beyond
    // |y / x| = 2^60, where the angle is +-pi/2 to the last bit whatever x's sign.
    let q = if x < 0.0 && a <= FAR {
        PI - (at - PI_LO)
    } else {
        at
    };
    if y < 0.0 {
        -q
    } else {
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::lcg;

    /// The distance in units in the last place between two finite doubles of the same sign.
    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        assert_eq!(a.is_sign_negative(), b.is_sign_negative(), "{a} {b}");
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn within_one_ulp_of_libm_over_every_range_and_quadrant() {
        let mut st = 7u64;
        let mut worst = 0;
        for i in 0..400_000 {
            // Ratios from 1e-20 to 1e20 (every range of the reduction and both limits), every
            // sign, and magnitudes from 1e-150 to 1e150.
            let ratio = 10f64.powf(40.0 * lcg(&mut st) - 20.0);
            let x = 10f64.powf(300.0 * lcg(&mut st) - 150.0);
            let (sx, sy) = (
                if i % 2 == 0 { 1.0 } else { -1.0 },
                if i % 4 < 2 { 1.0 } else { -1.0 },
            );
            let (y, x) = (sy * ratio * x, sx * x);
            let (got, want) = (atan2_1(y, x), y.atan2(x));
            worst = worst.max(ulps(got, want));
        }
        assert!(worst <= 1, "{worst} ulp");
    }

    #[test]
    fn near_the_range_boundaries_and_at_exact_values() {
        let mut worst = 0;
        for b in [0.4375f64, 0.6875, 1.1875, 2.4375, 1.0, 0.5, 1.5] {
            let mut a = b;
            for _ in 0..200 {
                a = f64::from_bits(a.to_bits() - 1);
            }
            for _ in 0..400 {
                for (y, x) in [
                    (a, 1.0),
                    (-a, 1.0),
                    (a, -1.0),
                    (-a, -1.0),
                    (1.0, a),
                    (3.0 * a, 3.0),
                ] {
                    worst = worst.max(ulps(atan2_1(y, x), y.atan2(x)));
                }
                a = f64::from_bits(a.to_bits() + 1);
            }
        }
        assert!(worst <= 1, "{worst} ulp");
        assert_eq!(atan2_1(1.0, 1.0), std::f64::consts::FRAC_PI_4);
        assert_eq!(atan2_1(1.0, -1.0), 3.0 * std::f64::consts::FRAC_PI_4);
        assert_eq!(atan2_1(1e-300, 1.0), 1e-300);
        assert_eq!(atan2_1(1.0, 1e-300), std::f64::consts::FRAC_PI_2);
        assert_eq!(atan2_1(-1.0, -1e-300), -std::f64::consts::FRAC_PI_2);
        assert_eq!(atan2_1(1e-300, -1.0), std::f64::consts::PI);
    }

    #[test]
    fn zeros_infinities_and_nan_follow_ieee() {
        let cases = [
            (0.0, 1.0),
            (-0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (0.0, 0.0),
            (-0.0, -0.0),
            (1.0, 0.0),
            (1.0, -0.0),
            (f64::INFINITY, 1.0),
            (1.0, f64::NEG_INFINITY),
            (f64::INFINITY, f64::INFINITY),
            (f64::NAN, 1.0),
            (1.0, f64::NAN),
        ];
        for (y, x) in cases {
            let (got, want) = (atan2_1(y, x), y.atan2(x));
            assert!(
                got.to_bits() == want.to_bits() || got.is_nan() && want.is_nan(),
                "{y} {x}"
            );
        }
    }
}
