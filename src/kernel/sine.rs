//! The kernel's one sine: fdlibm's kernels (k_sin.c, k_cos.c) after a three-part Cody-Waite
//! reduction by pi/2 (e_rem_pio2.c), within about 1 ulp of the true value for |x| up to 1e6;
//! larger arguments go to `f64::sin_cos`. Branch-free, so that the lanes' loop over it
//! ([`crate::kernel::simd::sin_cos`]) vectorises and single runs and lanes agree bit
//! for bit.

// fdlibm's constants are quoted as fdlibm prints them (k_sin.c, k_cos.c, e_rem_pio2.c).
#![allow(clippy::excessive_precision)]

// fdlibm's split of pi/2: P1 and P2 carry 33 bits each, so n * P1 and n * P2 are exact for
// |n| < 2^20; P3 is the rest.
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e+00;
const PIO2_2: f64 = 6.077_100_506_303_965_976_60e-11;
const PIO2_3: f64 = 2.022_266_248_795_950_631_54e-21;
/// Arguments beyond this go to the scalar `f64::sin_cos` (the reduction above needs |n| < 2^20).
pub const SIN_COS_LIMIT: f64 = 1.0e6;
/// 1.5 * 2^52: adding and subtracting it rounds to the nearest integer (ties to even), and the
/// sum's low mantissa bits hold that integer.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;

const S1: f64 = -1.666_666_666_666_663_243_48e-01;
const S2: f64 = 8.333_333_333_322_489_461_24e-03;
const S3: f64 = -1.984_126_982_985_794_931_34e-04;
const S4: f64 = 2.755_731_370_707_006_767_89e-06;
const S5: f64 = -2.505_076_025_340_686_341_95e-08;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;
const C1: f64 = 4.166_666_666_666_660_190_37e-02;
const C2: f64 = -1.388_888_888_887_410_957_49e-03;
const C3: f64 = 2.480_158_728_947_672_941_78e-05;
const C4: f64 = -2.755_731_435_139_066_330_35e-07;
const C5: f64 = 2.087_572_321_298_174_827_90e-09;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// sin and cos of one double by the same arithmetic as the lanes (for scalar callers that must
/// agree with them bit for bit).
#[inline(always)]
pub fn sin_cos1(x: f64) -> (f64, f64) {
    if !(x.abs() <= SIN_COS_LIMIT) {
        return x.sin_cos();
    }
    reduced_sin_cos(x)
}

/// fdlibm's kernels after the Cody-Waite reduction, for |x| <= SIN_COS_LIMIT (branch-free, so
/// that a loop over lanes vectorises).
#[inline(always)]
pub(crate) fn reduced_sin_cos(x: f64) -> (f64, f64) {
    let v = x * std::f64::consts::FRAC_2_PI + ROUND_MAGIC;
    let quadrant = v.to_bits();
    let n = v - ROUND_MAGIC;
    let r = ((x - n * PIO2_1) - n * PIO2_2) - n * PIO2_3;
    let z = r * r;
    let s = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let c =
        w + (((1.0 - w) - hz) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))));
    // Quadrant n mod 4: 1 swaps sin and cos; sin is negated in 2 and 3, cos in 1 and 2.
    let (a, b) = if quadrant & 1 == 1 { (c, s) } else { (s, c) };
    (
        f64::from_bits(a.to_bits() ^ ((quadrant & 2) << 62)),
        f64::from_bits(b.to_bits() ^ (((quadrant + 1) & 2) << 62)),
    )
}
