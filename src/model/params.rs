//! Physical parameters of the gimbal (docs/MODEL.md, "Bodies and parameters") and their checks.

use crate::error::{g, CoreError, Result};
use crate::kernel::equations::Par;
use crate::kernel::Real;
use nalgebra::{Matrix3, Vector3};

/// Largest accepted mass (kg): with the other limits below, M, f and the energies stay far from
/// overflow for any state a run can reach before it is reported as blown up.
pub const MAX_MASS: f64 = 1e6;
/// Largest accepted length, and largest |component| of the camera offset (m).
pub const MAX_LENGTH: f64 = 1e3;
/// Largest accepted gravity (m/s^2; about 1,000 g).
pub const MAX_G: f64 = 1e4;
/// Largest accepted |h0| (m).
pub const MAX_H0: f64 = 1e6;
/// Largest accepted |entry| of an inertia tensor (kg m^2): MAX_MASS x MAX_LENGTH^2.
pub const MAX_INERTIA: f64 = 1e12;
/// Largest accepted joint damping (N m s/rad), and a motor's viscous friction.
pub const MAX_DAMPING: f64 = 1e12;
/// Largest accepted friction torque of a motor (N m): the largest gravity torque the model
/// holds, MAX_MASS x MAX_G x MAX_LENGTH.
pub const MAX_TORQUE: f64 = MAX_MASS * MAX_G * MAX_LENGTH;

/// The flat parameter layout shared with Python, field by field: docs/MODEL.md's name, the
/// offset of its first float, and its shape (scalars `[]`, vectors `[3]`, tensors `[3, 3]` row
/// by row). Python's `PARAM_LAYOUT` and Monte Carlo parameter names derive from it.
pub const PARAM_LAYOUT: [(&str, usize, &[usize]); 17] = [
    ("m1", 0, &[]),
    ("m2", 1, &[]),
    ("m3", 2, &[]),
    ("mc", 3, &[]),
    ("L1a", 4, &[]),
    ("L1b", 5, &[]),
    ("L2a", 6, &[]),
    ("L2b", 7, &[]),
    ("Lcam", 8, &[]),
    ("Hcam", 9, &[]),
    ("g", 10, &[]),
    ("h0", 11, &[]),
    ("camera_offset", 12, &[3]),
    ("I2", 15, &[3, 3]),
    ("I3", 24, &[3, 3]),
    ("Ic", 33, &[3, 3]),
    ("damping", 42, &[3]),
];

/// Number of floats in the flat parameter layout ([`PARAM_LAYOUT`]).
pub const PARAM_LEN: usize = 12 + 3 + 27 + 3;

/// The gimbal's parameters, SI units. Inertia tensors are about each body's own centre of mass,
/// in its own frame: `i2` in A, `i3` in B, `ic` in C.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub m1: f64,
    pub m2: f64,
    pub m3: f64,
    pub mc: f64,
    pub l1a: f64,
    pub l1b: f64,
    pub l2a: f64,
    pub l2b: f64,
    pub lcam: f64,
    pub hcam: f64,
    pub g: f64,
    pub h0: f64,
    /// Camera centre of mass in frame C, relative to motor 3.
    pub camera_offset: Vector3<f64>,
    pub i2: Matrix3<f64>,
    pub i3: Matrix3<f64>,
    pub ic: Matrix3<f64>,
    /// Viscous damping of the rho, phi, psi joints (N m s / rad).
    pub damping: Vector3<f64>,
}

impl Default for Params {
    fn default() -> Self {
        let lcam = 0.12;
        let hcam = 0.08;
        Params {
            m1: 0.35,
            m2: 0.25,
            m3: 0.25,
            mc: 0.80,
            l1a: 0.12,
            l1b: 0.15,
            l2a: 0.12,
            l2b: 0.10,
            lcam,
            hcam,
            g: 9.81,
            h0: 0.0,
            camera_offset: Vector3::new(lcam / 3.0, 0.0, hcam / 2.0),
            i2: Matrix3::zeros(),
            i3: Matrix3::zeros(),
            ic: Matrix3::zeros(),
            damping: Vector3::zeros(),
        }
    }
}

/// Inertia (3x3) of a solid box with edges `lx, ly, lz` along the body axes.
pub fn box_inertia(m: f64, lx: f64, ly: f64, lz: f64) -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(
        ly * ly + lz * lz,
        lx * lx + lz * lz,
        lx * lx + ly * ly,
    )) * (m / 12.0)
}

/// Inertia (3x3) of a solid cylinder (radius `r`, height `h`) whose symmetry axis is body axis
/// `axis` (0 = x, 1 = y, 2 = z).
pub fn cylinder_inertia(m: f64, r: f64, h: f64, axis: usize) -> Matrix3<f64> {
    let t = m * (3.0 * r * r + h * h) / 12.0;
    let mut d = Vector3::new(t, t, t);
    d[axis.min(2)] = 0.5 * m * r * r;
    Matrix3::from_diagonal(&d)
}

impl Params {
    /// docs/MODEL.md's balanced preset: `L2a = L1a`, camera at the axes' common point, box camera,
    /// cylinder motors along their axes.
    pub fn balanced() -> Self {
        let mut p = Params::default();
        p.l2a = p.l1a;
        p.camera_offset = Vector3::new(0.0, 0.0, p.l2b);
        p.ic = box_inertia(p.mc, p.lcam, 0.07, p.hcam);
        p.i2 = cylinder_inertia(p.m2, 0.025, 0.03, 0);
        p.i3 = cylinder_inertia(p.m3, 0.025, 0.03, 2);
        p
    }

    /// Build from the flat layout shared with Python, then validate.
    pub fn from_slice(v: &[f64]) -> Result<Self> {
        if v.len() != PARAM_LEN {
            return Err(CoreError::invalid(
                "parameter array",
                format!("length {}", v.len()),
                format!("expected {PARAM_LEN} floats in PARAM_LAYOUT order"),
            ));
        }
        let m3 = |o: usize| Matrix3::from_row_slice(&v[o..o + 9]);
        let p = Params {
            m1: v[0],
            m2: v[1],
            m3: v[2],
            mc: v[3],
            l1a: v[4],
            l1b: v[5],
            l2a: v[6],
            l2b: v[7],
            lcam: v[8],
            hcam: v[9],
            g: v[10],
            h0: v[11],
            camera_offset: Vector3::new(v[12], v[13], v[14]),
            i2: m3(15),
            i3: m3(24),
            ic: m3(33),
            damping: Vector3::new(v[42], v[43], v[44]),
        };
        p.validate()?;
        Ok(p)
    }

    /// The flat layout (inverse of [`Params::from_slice`]).
    pub fn to_vec(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self.named_scalars().iter().map(|(_, x)| *x).collect();
        v.extend(self.camera_offset.iter());
        for m in [&self.i2, &self.i3, &self.ic] {
            for r in 0..3 {
                for c in 0..3 {
                    v.push(m[(r, c)]);
                }
            }
        }
        v.extend(self.damping.iter());
        v
    }

    /// The twelve scalar parameters with docs/MODEL.md's names, in layout order: masses (0..4),
    /// lengths (4..10), g, h0.
    fn named_scalars(&self) -> [(&'static str, f64); 12] {
        [
            ("m1", self.m1),
            ("m2", self.m2),
            ("m3", self.m3),
            ("mc", self.mc),
            ("L1a", self.l1a),
            ("L1b", self.l1b),
            ("L2a", self.l2a),
            ("L2b", self.l2b),
            ("Lcam", self.lcam),
            ("Hcam", self.hcam),
            ("g", self.g),
            ("h0", self.h0),
        ]
    }

    /// Check every parameter's domain; the error names the parameter and the fix.
    pub fn validate(&self) -> Result<()> {
        let scalars = self.named_scalars();
        for (name, v) in scalars {
            if !v.is_finite() {
                return Err(CoreError::invalid(name, v, "must be a finite number"));
            }
        }
        let (masses, lengths) = (&scalars[0..4], &scalars[4..10]);
        for &(name, v) in masses {
            if v < 0.0 {
                return Err(CoreError::invalid(name, v, "a mass must be >= 0 (kg)"));
            }
            if v > MAX_MASS {
                return Err(CoreError::invalid(
                    name,
                    v,
                    format!("a mass must be <= {MAX_MASS:e} kg (larger ones overflow the model)"),
                ));
            }
        }
        // Motor 1 may be massless (it only moves with the base); the moving bodies may not.
        for &(name, v) in &masses[1..] {
            if v == 0.0 {
                return Err(CoreError::invalid(
                    name,
                    v,
                    "the moving masses (motor 2, motor 3, camera) must be > 0: a massless body \
                     leaves its joint without inertia; give it a small positive mass",
                ));
            }
        }
        for &(name, v) in lengths {
            if v < 0.0 {
                return Err(CoreError::invalid(
                    name,
                    v,
                    "a length must be >= 0 (m); the arm directions are fixed by MODEL.md's \
                     geometry, so flip the sign of the camera offset instead",
                ));
            }
            if v > MAX_LENGTH {
                return Err(CoreError::invalid(
                    name,
                    v,
                    format!("a length must be <= {MAX_LENGTH:e} m (give lengths in metres)"),
                ));
            }
        }
        if !(0.0..=MAX_G).contains(&self.g) {
            return Err(CoreError::invalid(
                "g",
                self.g,
                format!("gravity must be between 0 and {MAX_G:e} m/s^2"),
            ));
        }
        if self.h0.abs() > MAX_H0 {
            return Err(CoreError::invalid(
                "h0",
                self.h0,
                format!("the handle height must be within +-{MAX_H0:e} m"),
            ));
        }
        for (i, v) in self.camera_offset.iter().enumerate() {
            if !v.is_finite() || v.abs() > MAX_LENGTH {
                return Err(CoreError::invalid(
                    format!("camera_offset[{i}]"),
                    v,
                    format!("must be a finite number within +-{MAX_LENGTH:e} m"),
                ));
            }
        }
        for (i, v) in self.damping.iter().enumerate() {
            let joint = ["rho", "phi", "psi"][i];
            if !v.is_finite() || *v < 0.0 || *v > MAX_DAMPING {
                return Err(CoreError::invalid(
                    format!("damping[{i}] ({joint})"),
                    v,
                    format!("joint damping must be between 0 and {MAX_DAMPING:e} N m s/rad"),
                ));
            }
        }
        for (name, m) in [("I2", &self.i2), ("I3", &self.i3), ("Ic", &self.ic)] {
            validate_inertia(name, m)?;
        }
        Ok(())
    }
}

/// An inertia tensor must be finite, within +-[`MAX_INERTIA`], symmetric, positive
/// semi-definite and obey the triangle inequality of its principal moments (`I1 + I2 >= I3` and
/// permutations). The checks run on the tensor divided by its largest entry, so that they
/// cannot overflow.
pub fn validate_inertia(name: &str, m: &Matrix3<f64>) -> Result<()> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::invalid(
            name,
            fmt_mat(m),
            "has a non-finite entry",
        ));
    }
    let largest = m.abs().max();
    if largest > MAX_INERTIA {
        return Err(CoreError::invalid(
            name,
            fmt_mat(m),
            format!("an inertia entry must be within +-{MAX_INERTIA:e} kg m^2"),
        ));
    }
    if largest == 0.0 {
        return Ok(());
    }
    // The checks run on u = m / largest (entries within +-1), the moments scaled back.
    let u = m / largest;
    let asym = (u - u.transpose()).abs().max();
    if asym > 1e-12 {
        return Err(CoreError::invalid(
            name,
            fmt_mat(m),
            format!(
                "an inertia tensor must be symmetric (largest asymmetry {})",
                g(asym * largest)
            ),
        ));
    }
    let sym = (u + u.transpose()) * 0.5;
    let eig = sym.symmetric_eigenvalues() * largest;
    let tol = 1e-12 * largest;
    let (mut a, mut b, mut c) = (eig[0], eig[1], eig[2]);
    if a.min(b).min(c) < -tol {
        return Err(CoreError::invalid(
            name,
            fmt_mat(m),
            format!(
                "an inertia tensor must be positive semi-definite (principal moments {}, {}, \
                 {})",
                g(a),
                g(b),
                g(c)
            ),
        ));
    }
    // Sort ascending so that the binding inequality is a + b >= c.
    if a > b {
        std::mem::swap(&mut a, &mut b);
    }
    if b > c {
        std::mem::swap(&mut b, &mut c);
    }
    if a > b {
        std::mem::swap(&mut a, &mut b);
    }
    if a + b < c - tol {
        return Err(CoreError::invalid(
            name,
            fmt_mat(m),
            format!(
                "principal moments {}, {}, {} break the triangle inequality (the two smaller \
                 must add up to at least the largest); no real body has them",
                g(a),
                g(b),
                g(c)
            ),
        ));
    }
    Ok(())
}

fn fmt_mat(m: &Matrix3<f64>) -> String {
    format!(
        "[[{:?}, {:?}, {:?}], [{:?}, {:?}, {:?}], [{:?}, {:?}, {:?}]]",
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 0)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 0)],
        m[(2, 1)],
        m[(2, 2)]
    )
}

/// The kernel's parameters from these: `Par::load` puts one model's numbers in lane `j`.
impl<T: Real> Par<T> {
    /// Put `p` in lane `j`.
    pub fn load(&mut self, j: usize, p: &Params) {
        let masses = [p.m1, p.m2, p.m3, p.mc];
        for (f, x) in self.m.iter_mut().zip(masses) {
            f.set_lane(j, x);
        }
        for (f, x) in [
            (&mut self.l1a, p.l1a),
            (&mut self.l1b, p.l1b),
            (&mut self.l2a, p.l2a),
            (&mut self.l2b, p.l2b),
            (&mut self.g, p.g),
            (&mut self.h0, p.h0),
            (&mut self.cam.0, p.camera_offset.x),
            (&mut self.cam.1, p.camera_offset.y),
            (&mut self.cam.2, p.camera_offset.z),
        ] {
            f.set_lane(j, x);
        }
        for (b, m) in [&p.i2, &p.i3, &p.ic].into_iter().enumerate() {
            let v = [
                m[(0, 0)],
                m[(1, 1)],
                m[(2, 2)],
                m[(0, 1)],
                m[(0, 2)],
                m[(1, 2)],
            ];
            for (k, x) in v.into_iter().enumerate() {
                self.inertia[b][k].set_lane(j, x);
            }
        }
        for k in 0..3 {
            self.damping[k].set_lane(j, p.damping[k]);
        }
    }
}

impl Params {
    /// Which bodies carry an inertia tensor (the kernel skips the others' terms).
    pub fn has_inertia(&self) -> [bool; 3] {
        let nz = |m: &Matrix3<f64>| m.iter().any(|v| *v != 0.0);
        [nz(&self.i2), nz(&self.i3), nz(&self.ic)]
    }
}

#[cfg(test)]
#[allow(clippy::field_reassign_with_default)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_tiles_the_flat_array_and_names_the_scalars() {
        let mut next = 0;
        for (name, offset, shape) in PARAM_LAYOUT {
            assert_eq!(offset, next, "{name}");
            next += shape.iter().product::<usize>();
        }
        assert_eq!(next, PARAM_LEN);
        let names: Vec<&str> = Params::default()
            .named_scalars()
            .iter()
            .map(|(n, _)| *n)
            .collect();
        let scalars: Vec<&str> = PARAM_LAYOUT[..12].iter().map(|f| f.0).collect();
        assert_eq!(names, scalars);
        // Each field's floats are where to_vec (and from_slice, its inverse) puts them.
        let mut p = Params::balanced();
        p.damping = Vector3::new(0.1, 0.2, 0.3);
        p.ic[(0, 1)] = 1e-5;
        p.ic[(1, 0)] = 1e-5;
        let v = p.to_vec();
        let field = |name: &str| {
            let (_, o, shape) = PARAM_LAYOUT.iter().find(|f| f.0 == name).unwrap();
            v[*o..o + shape.iter().product::<usize>()].to_vec()
        };
        for (name, x) in p.named_scalars() {
            assert_eq!(field(name), [x]);
        }
        assert_eq!(field("camera_offset"), p.camera_offset.as_slice());
        for (name, m) in [("I2", &p.i2), ("I3", &p.i3), ("Ic", &p.ic)] {
            assert_eq!(field(name), m.transpose().as_slice(), "{name}, row by row");
        }
        assert_eq!(field("damping"), p.damping.as_slice());
        assert_eq!(Params::from_slice(&v).unwrap(), p);
    }

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let p = Params::default();
        p.validate().unwrap();
        assert_eq!(Params::from_slice(&p.to_vec()).unwrap(), p);
        Params::balanced().validate().unwrap();
    }

    #[test]
    fn rejects_bad_values() {
        let mut p = Params::default();
        p.m2 = -1.0;
        assert!(
            matches!(p.validate(), Err(CoreError::InvalidParameter { name, .. }) if name == "m2")
        );
        let mut p = Params::default();
        p.mc = 0.0;
        assert!(p.validate().is_err());
        let mut p = Params::default();
        p.l1b = f64::NAN;
        assert!(p.validate().is_err());
        let mut p = Params::default();
        p.ic = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 3.0));
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("triangle"), "{e}");
        let mut p = Params::default();
        p.i2[(0, 1)] = 0.1;
        assert!(p.validate().unwrap_err().to_string().contains("symmetric"));
        let mut p = Params::default();
        p.i3 = Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0));
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("semi-definite"));
    }

    #[test]
    fn huge_values_are_refused_without_overflow() {
        let mut p = Params::default();
        p.ic = Matrix3::repeat(1e308);
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("within"), "{e}");
        // Within the limit, the checks still see a non-physical tensor (rank one: moments
        // 0, 0, 3e12 break the triangle inequality).
        p.ic = Matrix3::repeat(1e12);
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("triangle"), "{e}");
        for (i, v) in [(0, 1e7), (4, 1e4), (10, 1e5), (11, 1e308)] {
            let mut flat = Params::default().to_vec();
            flat[i] = v;
            assert!(Params::from_slice(&flat).is_err(), "{i} {v}");
        }
        let mut p = Params::default();
        p.camera_offset.z = 1e300;
        assert!(p.validate().is_err());
    }

    #[test]
    fn helpers_obey_triangle_inequality() {
        validate_inertia("box", &box_inertia(1.0, 0.1, 0.2, 0.3)).unwrap();
        validate_inertia("cyl", &cylinder_inertia(1.0, 0.1, 0.0, 2)).unwrap();
    }
}
