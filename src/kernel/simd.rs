//! Lanes of `W` doubles for stepping several Monte Carlo samples side by side.
//!
//! [`F`] is a plain `[f64; W]` with element-wise arithmetic written as fixed-length loops. The
//! loops carry no intrinsics: compiled inside a function with `#[target_feature(enable =
//! "avx512f")]` or `"avx2"` (see [`dispatch`]) they become 8- or 4-wide vector instructions,
//! and in the portable build SSE2 pairs. Only IEEE add, subtract, multiply, divide and square
//! root are used (never a fused multiply-add), so every lane's result is bit for bit the same
//! whichever instruction set runs it: a Monte Carlo sample does not depend on the machine.
//!
//! [`sin_cos`] is the vector sine and cosine the lanes need (glibc's is scalar): the kernel's
//! fdlibm sine ([`crate::kernel::sine`]) lane by lane.

use crate::kernel::atan;
use crate::kernel::sine::{reduced_sin_cos, SIN_COS_LIMIT};
use crate::kernel::Real;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};
use std::sync::atomic::{AtomicU8, Ordering};

/// Number of lanes.
pub const W: usize = 8;

/// `W` doubles, one per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct F(pub [f64; W]);

impl Default for F {
    fn default() -> Self {
        F([0.0; W])
    }
}

macro_rules! binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for F {
            type Output = F;
            #[inline(always)]
            fn $f(self, o: F) -> F {
                let mut r = [0.0; W];
                for i in 0..W {
                    r[i] = self.0[i] $op o.0[i];
                }
                F(r)
            }
        }
        impl $tr<f64> for F {
            type Output = F;
            #[inline(always)]
            fn $f(self, o: f64) -> F {
                let mut r = [0.0; W];
                for i in 0..W {
                    r[i] = self.0[i] $op o;
                }
                F(r)
            }
        }
        impl $tr<F> for f64 {
            type Output = F;
            #[inline(always)]
            fn $f(self, o: F) -> F {
                let mut r = [0.0; W];
                for i in 0..W {
                    r[i] = self $op o.0[i];
                }
                F(r)
            }
        }
    };
}

macro_rules! assignop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for F {
            #[inline(always)]
            fn $f(&mut self, o: F) {
                *self = *self $op o;
            }
        }
    };
}

binop!(Add, add, +);
binop!(Sub, sub, -);
binop!(Mul, mul, *);
binop!(Div, div, /);
assignop!(AddAssign, add_assign, +);
assignop!(SubAssign, sub_assign, -);
assignop!(MulAssign, mul_assign, *);

impl Neg for F {
    type Output = F;
    #[inline(always)]
    fn neg(self) -> F {
        self.map(|x| -x)
    }
}

impl F {
    #[inline(always)]
    pub fn splat(x: f64) -> F {
        F([x; W])
    }

    #[inline(always)]
    pub fn zero() -> F {
        F([0.0; W])
    }

    #[inline(always)]
    pub fn map(self, f: impl Fn(f64) -> f64) -> F {
        let mut r = [0.0; W];
        for i in 0..W {
            r[i] = f(self.0[i]);
        }
        F(r)
    }

    #[inline(always)]
    pub fn zip(self, o: F, f: impl Fn(f64, f64) -> f64) -> F {
        let mut r = [0.0; W];
        for i in 0..W {
            r[i] = f(self.0[i], o.0[i]);
        }
        F(r)
    }

    #[inline(always)]
    pub fn sqrt(self) -> F {
        self.map(f64::sqrt)
    }

    #[inline(always)]
    pub fn abs(self) -> F {
        self.map(f64::abs)
    }

    /// Lane-wise `a if a > b else b` (the NaN rules of a compare-and-select, not `f64::max`).
    #[inline(always)]
    pub fn gt_max(self, o: F) -> F {
        self.zip(o, |a, b| if a > b { a } else { b })
    }

    /// Lane-wise `a if a < b else b`.
    #[inline(always)]
    pub fn lt_min(self, o: F) -> F {
        self.zip(o, |a, b| if a < b { a } else { b })
    }

    /// Lanes where `mask` is set take `a`, the others keep `self`.
    #[inline(always)]
    pub fn blend(&mut self, mask: &[bool; W], a: F) {
        // A select and an unconditional store (a conditional store would not vectorise).
        for i in 0..W {
            let keep = self.0[i];
            self.0[i] = if mask[i] { a.0[i] } else { keep };
        }
    }
}

/// A 3-vector of lanes (the kernel's vector over lanes).
pub type V = crate::kernel::Vec3<F>;

impl V {
    /// Lanes where `mask` is set take `a`, the others keep `self`.
    #[inline(always)]
    pub fn blend(&mut self, mask: &[bool; W], a: &V) {
        self.0.blend(mask, a.0);
        self.1.blend(mask, a.1);
        self.2.blend(mask, a.2);
    }

    /// Lane `j` as plain numbers.
    #[inline(always)]
    pub fn lane(&self, j: usize) -> [f64; 3] {
        [self.0 .0[j], self.1 .0[j], self.2 .0[j]]
    }
}

impl Real for F {
    const LANES: usize = W;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        F::splat(x)
    }
    #[inline(always)]
    fn lane(self, j: usize) -> f64 {
        self.0[j]
    }
    #[inline(always)]
    fn set_lane(&mut self, j: usize, x: f64) {
        self.0[j] = x;
    }
    #[inline(always)]
    fn select(self, mask: &[bool], a: Self) -> Self {
        let mut r = self;
        let m: &[bool; W] = mask.try_into().expect("one mask entry per lane");
        r.blend(m, a);
        r
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        F::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        F::abs(self)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        sin_cos(self)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        atan2_lanes(self, x)
    }
    #[inline(always)]
    fn gt_max(self, o: Self) -> Self {
        F::gt_max(self, o)
    }
    #[inline(always)]
    fn lt_min(self, o: Self) -> Self {
        F::lt_min(self, o)
    }
}

/// Lane-wise atan2 (the arithmetic of [`crate::kernel::atan::atan2_1`]): the branch-free
/// path over every lane, then `f64::atan2` for the lanes at a zero, an infinity or NaN.
#[inline(always)]
fn atan2_lanes(y: F, x: F) -> F {
    let mut r = [0.0; W];
    let mut special = false;
    for i in 0..W {
        special |= !atan::regular(y.0[i], x.0[i]);
    }
    for i in 0..W {
        r[i] = atan::reduced_atan2(y.0[i], x.0[i]);
    }
    if special {
        for i in 0..W {
            if !atan::regular(y.0[i], x.0[i]) {
                r[i] = y.0[i].atan2(x.0[i]);
            }
        }
    }
    F(r)
}

/// Lane-wise sin and cos (the accuracy of [`crate::kernel::sine`]).
#[inline(always)]
pub fn sin_cos(x: F) -> (F, F) {
    let mut s = [0.0; W];
    let mut c = [0.0; W];
    let mut far = false;
    for i in 0..W {
        far |= x.0[i].abs() > SIN_COS_LIMIT;
    }
    for i in 0..W {
        (s[i], c[i]) = reduced_sin_cos(x.0[i]);
    }
    if far {
        for i in 0..W {
            if x.0[i].abs() > SIN_COS_LIMIT {
                (s[i], c[i]) = x.0[i].sin_cos();
            }
        }
    }
    (F(s), F(c))
}

/// The instruction sets the lanes are compiled for, narrowest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    Portable = 0,
    Avx2 = 1,
    Avx512 = 2,
}

impl Isa {
    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512f",
        }
    }

    pub fn from_name(s: &str) -> Option<Isa> {
        match s {
            "portable" => Some(Isa::Portable),
            "avx2" => Some(Isa::Avx2),
            "avx512f" | "avx512" => Some(Isa::Avx512),
            _ => None,
        }
    }

    /// The widest this CPU has.
    pub fn detected() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::is_x86_feature_detected!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Portable
    }
}

/// A cap on the instruction set (for benchmarks and the test that all three agree): unset
/// (255) until first read, then the environment's `GIMBAL_RS_LANES_ISA` or no cap (254).
static CAP: AtomicU8 = AtomicU8::new(255);
const NO_CAP: u8 = 254;
/// The instruction set [`isa`] resolved (255: not yet; every cap change resets it), so that a
/// single run's many hand evaluations read one byte instead of detecting the CPU each time.
static RESOLVED: AtomicU8 = AtomicU8::new(255);

/// Cap the lanes' instruction set at `cap` (None: the widest the CPU has). Process-wide.
pub fn set_isa_cap(cap: Option<Isa>) {
    CAP.store(cap.map_or(NO_CAP, |c| c as u8), Ordering::Relaxed);
    RESOLVED.store(255, Ordering::Relaxed);
}

/// The instruction set the lanes run on: the widest this CPU has, capped by
/// [`set_isa_cap`] or the environment variable `GIMBAL_RS_LANES_ISA` (portable, avx2, avx512f).
#[inline]
pub fn isa() -> Isa {
    match RESOLVED.load(Ordering::Relaxed) {
        0 => Isa::Portable,
        1 => Isa::Avx2,
        2 => Isa::Avx512,
        _ => resolve_isa(),
    }
}

#[cold]
fn resolve_isa() -> Isa {
    let mut cap = CAP.load(Ordering::Relaxed);
    if cap == 255 {
        cap = std::env::var("GIMBAL_RS_LANES_ISA")
            .ok()
            .and_then(|v| Isa::from_name(v.trim()))
            .map_or(NO_CAP, |c| c as u8);
        CAP.store(cap, Ordering::Relaxed);
    }
    let found = Isa::detected();
    let isa = match cap {
        0 => Isa::Portable,
        1 => found.min(Isa::Avx2),
        2 => found.min(Isa::Avx512),
        _ => found,
    };
    RESOLVED.store(isa as u8, Ordering::Relaxed);
    isa
}

/// Which instruction set the lanes run on here: "avx512f", "avx2" or "portable".
pub fn lane_isa() -> &'static str {
    isa().name()
}

/// Define `fn $name(args) -> R { body }` compiled three times, for AVX-512, AVX2 and the
/// portable baseline, and pick at run time the widest this CPU has, so one portable wheel runs
/// 8-wide where it can. `body`, and everything it calls with `#[inline(always)]`, is compiled
/// inside each variant; results are identical on all three (see the module docs).
///
/// Each variant is a function of its own that is never inlined into a caller, so a dispatched
/// function called from inside another one (the lanes' right-hand side, from the integrator's
/// loop) is compiled once per instruction set, not once per call site: inlined at every call
/// site, the right-hand side made single functions of hundreds of kilobytes that took LLVM ten
/// minutes to build, for no speed (the call costs nothing next to an 8-lane evaluation).
#[macro_export]
macro_rules! lane_dispatch {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        #[inline]
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn body($($arg: $ty),*) $(-> $ret)? $body
            #[inline(never)]
            fn portable($($arg: $ty),*) $(-> $ret)? {
                body($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                #[inline(never)]
                fn avx512($($arg: $ty),*) $(-> $ret)? {
                    body($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                #[inline(never)]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    body($($arg),*)
                }
                match $crate::kernel::simd::isa() {
                    // SAFETY: `isa()` never exceeds what the CPU was found to support.
                    $crate::kernel::simd::Isa::Avx512 => return unsafe { avx512($($arg),*) },
                    // SAFETY: as above.
                    $crate::kernel::simd::Isa::Avx2 => return unsafe { avx2($($arg),*) },
                    $crate::kernel::simd::Isa::Portable => {}
                }
            }
            portable($($arg),*)
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::sine::sin_cos1;

    fn ulps(a: f64, b: f64) -> f64 {
        ((a - b).abs() / f64::EPSILON / b.abs().max(f64::MIN_POSITIVE)).max(0.0)
    }

    #[test]
    fn sin_cos_is_within_two_ulps_of_libm_and_lanes_agree_with_scalar() {
        let mut worst = 0.0f64;
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut xs = Vec::new();
        for k in 0..200_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let u = (state >> 11) as f64 / (1u64 << 53) as f64;
            let scale = [1.0, 10.0, 1e3, 1e5][k % 4];
            xs.push((2.0 * u - 1.0) * scale);
        }
        xs.extend([
            0.0,
            -0.0,
            1e-300,
            std::f64::consts::FRAC_PI_2,
            3.0e6,
            -7.5e8,
        ]);
        for chunk in xs.chunks(W) {
            let mut x = F::zero();
            x.0[..chunk.len()].copy_from_slice(chunk);
            let (s, c) = sin_cos(x);
            for (i, &xi) in chunk.iter().enumerate() {
                let (s1, c1) = sin_cos1(xi);
                assert_eq!(
                    (s.0[i].to_bits(), c.0[i].to_bits()),
                    (s1.to_bits(), c1.to_bits())
                );
                let (sr, cr) = xi.sin_cos();
                // Absolute error against the size of the result's scale (sin near a zero of
                // a reduced argument has only absolute accuracy).
                let es = (s1 - sr).abs() / f64::EPSILON;
                let ec = (c1 - cr).abs() / f64::EPSILON;
                worst = worst.max(es).max(ec);
                if sr.abs() > 1e-3 {
                    assert!(ulps(s1, sr) <= 2.0, "sin({xi}) = {s1} vs {sr}");
                }
                if cr.abs() > 1e-3 {
                    assert!(ulps(c1, cr) <= 2.0, "cos({xi}) = {c1} vs {cr}");
                }
            }
        }
        assert!(worst <= 2.0, "worst absolute error {worst} eps");
    }

    #[test]
    fn non_finite_arguments_give_nan() {
        let mut x = F::splat(0.5);
        x.0[1] = f64::NAN;
        x.0[2] = f64::INFINITY;
        let (s, c) = sin_cos(x);
        assert!(s.0[1].is_nan() && c.0[1].is_nan() && s.0[2].is_nan() && c.0[2].is_nan());
        assert_eq!(s.0[0], sin_cos1(0.5).0);
    }

    #[test]
    fn dispatch_gives_the_portable_result() {
        fn portable(x: F) -> ([u64; W], [u64; W]) {
            let (s, c) = sin_cos(x);
            (s.0.map(f64::to_bits), c.0.map(f64::to_bits))
        }
        crate::lane_dispatch! {
            fn fast(x: F) -> ([u64; W], [u64; W]) {
                let (s, c) = sin_cos(x);
                (s.0.map(f64::to_bits), c.0.map(f64::to_bits))
            }
        }
        let x = F([0.1, 1.0, 2.0, 3.0, -4.0, 50.0, 600.0, 7000.0]);
        assert_eq!(portable(x), fast(x), "on {}", lane_isa());
    }
}
