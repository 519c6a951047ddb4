//! Inverse kinematics of the z-x-z chain (docs/MODEL.md, "Gimbal lock"): the joint angles that
//! give a camera orientation (both branches, unwrapped along a trajectory, flagged at lock), the
//! joint angles that point the lens along a direction under a strategy for the free third axis,
//! and the lock and pointing indices.

use crate::error::{CoreError, Result};
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::{PI, TAU};

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// Largest deviation of `R^T R` from the identity accepted for a rotation (entries are often
/// typed or read from files with a few digits less than double precision).
pub const ORTHONORMAL_TOL: f64 = 1e-6;

/// `|sin phi|` below this is gimbal lock by default: rho and psi cannot be told apart there.
pub const LOCK_TOL: f64 = 1e-8;

/// `R_z(a)`.
pub fn rz(a: f64) -> M3 {
    let (s, c) = a.sin_cos();
    M3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// `R_x(a)`.
pub fn rx(a: f64) -> M3 {
    let (s, c) = a.sin_cos();
    M3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// `R_y(a)`.
pub fn ry(a: f64) -> M3 {
    let (s, c) = a.sin_cos();
    M3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// The camera's orientation relative to the handle from the joint angles, `Rz Rx Rz`.
pub fn zxz(q: &[f64; 3]) -> M3 {
    rz(q[0]) * rx(q[1]) * rz(q[2])
}

/// Refuse a matrix that is not a proper rotation (finite, orthonormal, det = +1).
pub fn check_rotation(name: &str, r: &M3) -> Result<()> {
    if r.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::invalid(
            name,
            "a matrix with NaN or inf",
            "a rotation matrix has finite entries",
        ));
    }
    let err = (r.transpose() * r - M3::identity()).amax();
    if !(err <= ORTHONORMAL_TOL) {
        return Err(CoreError::invalid(
            name,
            format!("a matrix with |R^T R - I| = {}", crate::error::g(err)),
            format!(
                "is not orthonormal (tolerance {ORTHONORMAL_TOL:e}); give a rotation matrix \
                 (columns of unit length, mutually perpendicular), e.g. re-orthonormalise it \
                 by an SVD or build it from angles"
            ),
        ));
    }
    if r.determinant() < 0.0 {
        return Err(CoreError::invalid(
            name,
            "a matrix with det = -1",
            "is a reflection, not a rotation; flip the sign of one column",
        ));
    }
    Ok(())
}

/// Refuse a direction of zero (or non-finite) length; returns it normalised (scaled by its
/// largest component first, so that neither 1e-300 nor 1e300 is lost to the norm's squares).
pub fn unit_direction(name: &str, d: &V3) -> Result<V3> {
    let big = d.amax();
    let scaled = if big > 0.0 && big.is_finite() {
        d / big
    } else {
        *d
    };
    let n = scaled.norm();
    if !(n.is_finite() && n > 0.0 && big.is_finite()) {
        return Err(CoreError::invalid(
            name,
            format!("[{:?}, {:?}, {:?}]", d.x, d.y, d.z),
            "a direction must have a finite, non-zero length (it is normalised)",
        ));
    }
    Ok(scaled / n)
}

/// `a + 2 pi k` nearest to `reference`.
#[inline]
fn near(a: f64, reference: f64) -> f64 {
    a + TAU * ((reference - a) / TAU).round()
}

/// The angle in (-pi, pi].
#[inline]
fn wrap(a: f64) -> f64 {
    let w = near(a, 0.0);
    if w <= -PI {
        w + TAU
    } else {
        w
    }
}

/// The candidate (each angle moved by whole turns) closest to `prev`, and its distance.
fn closest(c: [f64; 3], prev: &[f64; 3]) -> ([f64; 3], f64) {
    let u = [
        near(c[0], prev[0]),
        near(c[1], prev[1]),
        near(c[2], prev[2]),
    ];
    let d = (0..3).map(|i| (u[i] - prev[i]).abs()).sum();
    (u, d)
}

/// Of the two solutions `a` (sin phi >= 0) and `b`, the one (moved by whole turns) nearest
/// the previous sample's, or at the first sample the one `start` asks for.
fn choose(a: [f64; 3], b: [f64; 3], prev: Option<[f64; 3]>, start: Start) -> [f64; 3] {
    match (prev, start) {
        (Some(p), _) | (None, Start::Near(p)) => {
            let (ua, da) = closest(a, &p);
            let (ub, db) = closest(b, &p);
            if db < da {
                ub
            } else {
                ua
            }
        }
        (None, Start::Branch(sign)) if sign < 0.0 => b,
        (None, Start::Branch(_)) => a,
    }
}

/// The same number of targets as handle orientations, and a lock tolerance in [0, 1).
fn check_samples(targets: usize, handles: usize, what: &str, lock_tol: f64) -> Result<()> {
    if targets != handles {
        return Err(CoreError::invalid(
            "R_H",
            format!("{handles} handle orientations"),
            format!("give one per {what} ({targets})"),
        ));
    }
    check_tolerance(lock_tol)
}

/// How a sequence of solutions starts: on the branch with `sin phi >= 0` (`+1`) or `<= 0`
/// (`-1`), or nearest to given joint angles (then unwrapped to them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    Branch(f64),
    Near([f64; 3]),
}

/// What to do at gimbal lock, where only rho + psi (or rho - psi at phi = pi) is defined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AtLock {
    /// An error naming the sample.
    Raise,
    /// Keep rho at its previous value (the start's, or 0 at the first sample), put the rest in
    /// psi, and flag the sample.
    Flag,
}

/// Joint angles along a trajectory of targets.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Angles {
    /// (rho, phi, psi) per sample, continuous (unwrapped) along the samples.
    pub q: Vec<[f64; 3]>,
    /// The other branch, `(rho + pi, -phi, psi + pi)` (the same camera orientation).
    pub alt: Vec<[f64; 3]>,
    /// True where the sample sits at lock (camera angles) or in the keyhole (pointing), where
    /// one angle was chosen, not solved for.
    pub flagged: Vec<bool>,
    /// `|sin phi|` per sample.
    pub lock_index: Vec<f64>,
}

impl Angles {
    fn push(&mut self, q: [f64; 3], flagged: bool) {
        self.alt.push([q[0] + PI, -q[1], q[2] + PI]);
        self.lock_index.push(q[1].sin().abs());
        self.q.push(q);
        self.flagged.push(flagged);
    }
}

/// The two z-x-z solutions of `R = Rz(rho) Rx(phi) Rz(psi)`, or at lock the sum (phi = 0)
/// or difference (phi = pi) of rho and psi.
enum Decomposition {
    Two([f64; 3], [f64; 3]),
    /// phi (0 or pi) and `rho + sign psi` = `angle`, `sign` = cos phi.
    Lock {
        phi: f64,
        angle: f64,
        sign: f64,
    },
}

fn decompose(r: &M3, lock_tol: f64) -> Decomposition {
    let s = r[(0, 2)].hypot(r[(1, 2)]);
    let phi = s.atan2(r[(2, 2)]);
    if s <= lock_tol {
        let (phi, sign) = if r[(2, 2)] >= 0.0 {
            (0.0, 1.0)
        } else {
            (PI, -1.0)
        };
        // Rz(rho) Rx(phi) Rz(psi) = Rz(rho + sign psi) diag(1, sign, sign).
        let angle = r[(1, 0)].atan2(r[(0, 0)]);
        return Decomposition::Lock { phi, angle, sign };
    }
    let rho = r[(0, 2)].atan2(-r[(1, 2)]);
    let psi = r[(2, 0)].atan2(r[(2, 1)]);
    Decomposition::Two([rho, phi, psi], [wrap(rho + PI), -phi, wrap(psi + PI)])
}

/// Joint angles giving the camera orientations `r_c` (inertial) on handles `r_h` (inertial):
/// the z-x-z decomposition of `R_H^T R_C`, continuous along the samples (each sample takes the
/// branch and the whole turns nearest to the previous one).
pub fn camera_angles(
    r_c: &[M3],
    r_h: &[M3],
    start: Start,
    at_lock: AtLock,
    lock_tol: f64,
) -> Result<Angles> {
    check_samples(r_c.len(), r_h.len(), "camera orientation", lock_tol)?;
    let mut out = Angles::default();
    for (i, (c, h)) in r_c.iter().zip(r_h).enumerate() {
        super::poll(i)?;
        check_rotation(&format!("R_C[{i}]"), c)?;
        check_rotation(&format!("R_H[{i}]"), h)?;
        let prev = out.q.last().copied();
        let q = match decompose(&(h.transpose() * c), lock_tol) {
            Decomposition::Two(a, b) => choose(a, b, prev, start),
            Decomposition::Lock { phi, angle, sign } => {
                if at_lock == AtLock::Raise {
                    return Err(CoreError::invalid(
                        format!("R_C[{i}]"),
                        format!(
                            "an orientation at gimbal lock (phi = {})",
                            crate::error::g(phi)
                        ),
                        "here motor 1's and motor 3's axes coincide and only rho + psi is \
                         defined; ask for flagged results (at_lock = \"flag\") to keep rho and \
                         solve psi, or move the target off lock",
                    ));
                }
                let (rho0, p) = match (prev, start) {
                    (Some(p), _) | (None, Start::Near(p)) => (p[0], Some(p)),
                    (None, Start::Branch(_)) => (0.0, None),
                };
                let psi = sign * (angle - rho0);
                let q = [rho0, phi, psi];
                let q = match p {
                    Some(p) => [rho0, near(phi, p[1]), near(psi, p[2])],
                    None => q,
                };
                out.push(q, true);
                continue;
            }
        };
        out.push(q, false);
    }
    Ok(out)
}

fn check_tolerance(tol: f64) -> Result<()> {
    if !(tol.is_finite() && (0.0..1.0).contains(&tol)) {
        return Err(CoreError::invalid(
            "lock_tol",
            tol,
            "must be a number in [0, 1) (|sin phi| below it counts as lock)",
        ));
    }
    Ok(())
}

/// Which choice fixes the third angle when only the lens direction is asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Strategy {
    /// Keep motor 1 at `rho` (relative to the handle) and point with phi and psi.
    HoldRho { rho: f64 },
    /// Keep the camera's horizon level (y_C horizontal, z_C upward).
    Level,
    /// Turn rho once, at the first sample, so that arm 1 (x_A) heads along the world azimuth
    /// `azimuth` (rad from i towards j), then hold it and point with phi and psi.
    TrackAligned { azimuth: f64 },
}

/// The camera orientation with lens `d` (unit) and a level horizon: y_C = k x d / |k x d|.
fn level_frame(i: usize, d: &V3, lock_tol: f64) -> Result<M3> {
    let k = V3::z();
    let y = k.cross(d);
    let n = y.norm();
    if n <= lock_tol.max(1e-12) {
        return Err(CoreError::invalid(
            format!("d[{i}]"),
            format!("[{:?}, {:?}, {:?}]", d.x, d.y, d.z),
            "cannot be reached with a level horizon: pointing straight up or down, the horizon \
             is undefined; use strategy \"hold-rho\" or \"track-aligned\" for such directions",
        ));
    }
    let y = y / n;
    Ok(M3::from_columns(&[*d, y, d.cross(&y)]))
}

/// Joint angles pointing the lens along the inertial directions `d` (any length > 0) on
/// handles `r_h`, the third angle fixed by `strategy`; continuous along the samples. Samples
/// flagged: the keyhole of the held-rho strategies (the lens along arm 1, x_A, where phi does
/// not move the lens: phi is kept), or lock for the level strategy.
pub fn pointing_angles(
    d: &[V3],
    r_h: &[M3],
    strategy: Strategy,
    start: Start,
    lock_tol: f64,
) -> Result<Angles> {
    check_samples(d.len(), r_h.len(), "direction", lock_tol)?;
    let mut units = Vec::with_capacity(d.len());
    for (i, (di, h)) in d.iter().zip(r_h).enumerate() {
        super::poll(i)?;
        units.push(unit_direction(&format!("d[{i}]"), di)?);
        check_rotation(&format!("R_H[{i}]"), h)?;
    }
    let rho = match strategy {
        Strategy::Level => {
            let r_c = units
                .iter()
                .enumerate()
                .map(|(i, u)| super::poll(i).and_then(|_| level_frame(i, u, lock_tol)))
                .collect::<Result<Vec<_>>>()?;
            return camera_angles(&r_c, r_h, start, AtLock::Flag, lock_tol);
        }
        Strategy::HoldRho { rho } => {
            if !rho.is_finite() {
                return Err(CoreError::invalid("rho", rho, "must be finite"));
            }
            rho
        }
        Strategy::TrackAligned { azimuth } => {
            if !azimuth.is_finite() {
                return Err(CoreError::invalid("azimuth", azimuth, "must be finite"));
            }
            match r_h.first() {
                None => 0.0,
                Some(h) => {
                    // x_A = cos(rho) x_H + sin(rho) y_H with no component across the heading.
                    let heading = V3::new(azimuth.cos(), azimuth.sin(), 0.0);
                    let across = V3::new(-azimuth.sin(), azimuth.cos(), 0.0);
                    let (a, b) = (h.column(0).dot(&across), h.column(1).dot(&across));
                    if a.hypot(b) < 1e-9 {
                        return Err(CoreError::invalid(
                            "azimuth",
                            azimuth,
                            "cannot be reached: the handle's axis z_H lies across that heading, \
                             so no rho turns arm 1 onto it",
                        ));
                    }
                    let mut r = (-a).atan2(b);
                    let xa = h.column(0) * r.cos() + h.column(1) * r.sin();
                    if xa.dot(&heading) < 0.0 {
                        r = wrap(r + PI);
                    }
                    match start {
                        Start::Near(p) => near(r, p[0]),
                        Start::Branch(_) => r,
                    }
                }
            }
        }
    };
    let mut out = Angles::default();
    for (i, (u, h)) in units.iter().zip(r_h).enumerate() {
        super::poll(i)?;
        // In frame A: v = (cos psi, sin psi cos phi, sin psi sin phi).
        let v = rz(-rho) * (h.transpose() * u);
        let s = v.y.hypot(v.z);
        let prev = out.q.last().copied();
        let psi = s.atan2(v.x);
        if s <= lock_tol {
            let phi0 = match (prev, start) {
                (Some(p), _) | (None, Start::Near(p)) => p[1],
                (None, Start::Branch(_)) => 0.0,
            };
            let q = [rho, phi0, psi];
            let q = match prev {
                Some(p) => [rho, phi0, near(psi, p[2])],
                None => q,
            };
            out.push(q, true);
            continue;
        }
        let phi = v.z.atan2(v.y);
        let a = [rho, phi, psi];
        let b = [rho, wrap(phi + PI), -psi];
        let mut q = choose(a, b, prev, start);
        q[0] = rho;
        out.push(q, false);
    }
    Ok(out)
}

/// The motor axes z_H, x_A, z_B in the inertial frame, on a handle `r_h`.
pub fn motor_axes(r_h: &M3, q: &[f64; 3]) -> [V3; 3] {
    let r_a = r_h * rz(q[0]);
    let r_b = r_a * rx(q[1]);
    [
        r_h.column(2).into(),
        r_a.column(0).into(),
        r_b.column(2).into(),
    ]
}

/// The pointing index: the smallest non-zero singular value of the pointing Jacobian
/// `[a_i x d]` over the motor axes `joints` that move (all three for the 2.5-axis chain), that is
/// its second largest singular value (its columns are all perpendicular to d, so the third is
/// always zero). Zero where pointing loses a direction (a keyhole).
pub fn pointing_index(axes: &[V3; 3], d: &V3, joints: [bool; 3]) -> f64 {
    let u = match d.try_normalize(0.0) {
        Some(u) => u,
        None => return 0.0,
    };
    let cols: Vec<V3> = (0..3)
        .map(|i| {
            if joints[i] {
                axes[i].cross(&u)
            } else {
                V3::zeros()
            }
        })
        .collect();
    let j = M3::from_columns(&cols);
    let mut s: Vec<f64> = j.singular_values().iter().copied().collect();
    s.sort_by(|a, b| b.total_cmp(a));
    s[1]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &M3, b: &M3) -> bool {
        (a - b).amax() < 1e-12
    }

    #[test]
    fn both_branches_reproduce_the_orientation() {
        let h = rz(0.3) * ry(-0.2) * rx(0.1);
        for q in [[0.4, 1.1, -2.0], [-2.9, -0.5, 3.0], [1.0, 3.0, 0.2]] {
            let c = h * zxz(&q);
            let a = camera_angles(
                &[c],
                &[h],
                Start::Branch(q[1].signum()),
                AtLock::Raise,
                LOCK_TOL,
            )
            .unwrap();
            assert!(close(&zxz(&a.q[0]), &zxz(&q)));
            assert!(close(&zxz(&a.alt[0]), &zxz(&q)));
            assert!((a.q[0][1] - q[1]).abs() < 1e-12, "{:?} vs {q:?}", a.q[0]);
        }
    }

    #[test]
    fn lock_is_flagged_or_refused() {
        let h = M3::identity();
        let c = zxz(&[0.5, 0.0, 0.25]);
        let e = camera_angles(&[c], &[h], Start::Branch(1.0), AtLock::Raise, LOCK_TOL).unwrap_err();
        assert!(e.to_string().contains("gimbal lock"), "{e}");
        let a = camera_angles(
            &[c],
            &[h],
            Start::Near([0.1, 0.0, 0.0]),
            AtLock::Flag,
            LOCK_TOL,
        )
        .unwrap();
        assert!(a.flagged[0]);
        assert!((a.q[0][0] - 0.1).abs() < 1e-15 && (a.q[0][2] - 0.65).abs() < 1e-12);
        // phi = pi: rho - psi is what is defined.
        let c = zxz(&[0.5, PI, 0.25]);
        let a = camera_angles(&[c], &[h], Start::Branch(1.0), AtLock::Flag, LOCK_TOL).unwrap();
        assert!(close(&zxz(&a.q[0]), &c));
    }

    #[test]
    fn a_trajectory_through_lock_stays_continuous() {
        let h = M3::identity();
        let qs: Vec<[f64; 3]> = (0..200)
            .map(|k| {
                let s = k as f64 / 199.0;
                [0.3 + 4.0 * s, 0.8 - 1.6 * s + 1e-3, -1.0 + 7.0 * s]
            })
            .collect();
        let rc: Vec<M3> = qs.iter().map(zxz).collect();
        let hs = vec![h; rc.len()];
        let a = camera_angles(&rc, &hs, Start::Near(qs[0]), AtLock::Raise, LOCK_TOL).unwrap();
        for (got, want) in a.q.iter().zip(&qs) {
            for i in 0..3 {
                assert!((got[i] - want[i]).abs() < 1e-9, "{got:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn bad_rotations_and_directions_are_refused() {
        let mut r = M3::identity();
        r[(0, 1)] = 0.1;
        assert!(check_rotation("R", &r)
            .unwrap_err()
            .to_string()
            .contains("orthonormal"));
        let f = M3::from_diagonal(&V3::new(1.0, 1.0, -1.0));
        assert!(check_rotation("R", &f)
            .unwrap_err()
            .to_string()
            .contains("reflection"));
        assert!(unit_direction("d", &V3::zeros()).is_err());
    }

    #[test]
    fn pointing_strategies_point_the_lens() {
        let h = ry(0.15) * rz(0.4);
        let d = V3::new(0.3, -0.5, 0.6);
        let u = d.normalize();
        for s in [
            Strategy::HoldRho { rho: 0.2 },
            Strategy::Level,
            Strategy::TrackAligned { azimuth: 1.0 },
        ] {
            let a = pointing_angles(&[d], &[h], s, Start::Branch(1.0), LOCK_TOL).unwrap();
            let rc = h * zxz(&a.q[0]);
            assert!((rc.column(0) - u).norm() < 1e-12, "{s:?}");
            match s {
                Strategy::HoldRho { rho } => assert_eq!(a.q[0][0], rho),
                Strategy::Level => assert!(rc.column(1).z.abs() < 1e-12),
                Strategy::TrackAligned { azimuth } => {
                    let xa = h * rz(a.q[0][0]) * V3::x();
                    assert!((xa.y.atan2(xa.x) - azimuth).abs() < 1e-12);
                }
            }
        }
        let up = V3::z();
        assert!(pointing_angles(
            &[up],
            &[M3::identity()],
            Strategy::Level,
            Start::Branch(1.0),
            LOCK_TOL
        )
        .is_err());
    }

    #[test]
    fn pointing_up_is_a_keyhole_only_with_phi_held() {
        let h = M3::identity();
        let q = [0.0, PI / 2.0, PI / 2.0];
        let d: V3 = (h * zxz(&q)).column(0).into();
        assert!((d - V3::z()).norm() < 1e-12);
        let axes = motor_axes(&h, &q);
        assert!((pointing_index(&axes, &d, [true; 3]) - 1.0).abs() < 1e-12);
        assert!(pointing_index(&axes, &d, [true, false, true]) < 1e-12);
        // The level camera looking along arm 1 at lock cannot pitch: index 0.
        let q = [0.0, 0.0, 0.0];
        let d: V3 = zxz(&q).column(0).into();
        assert!(pointing_index(&motor_axes(&h, &q), &d, [true; 3]) < 1e-12);
    }
}
