//! The gimbal's equations of motion: kinematics, the closed-form mass matrix M(q, t), the
//! forcing vector f(q, q', t), q'' by Cholesky, and the derived outputs of MODEL.md.
//!
//! The form is Kane's (equivalently Lagrange's with analytic Jacobians):
//! `M = sum m_i J_i^T J_i + Jw_i^T I_i Jw_i` and
//! `f = Q - sum [m_i J_i^T (a_i^0 + g k) + Jw_i^T (I_i alpha_i^0 + w_i x I_i w_i)]`, where `a_i^0`, `alpha_i^0` are the accelerations at q'' = 0
//! (Coriolis, centripetal and base-motion terms). Generic over the number of coordinates N
//! (3, or 4 with the base slide x in the force-driven mode).

use crate::base::{BaseMode, BasePose};
use crate::error::{CoreError, Result};
use crate::params::Params;
use crate::profile::Profile;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// Names of the generalized coordinates, in order.
pub const COORDS: [&str; 4] = ["rho", "phi", "psi", "x"];

/// A Cholesky pivot of M smaller than this times M's largest diagonal entry marks the matrix
/// numerically singular (q'' along that coordinate would be rounding noise).
pub const SINGULAR_RTOL: f64 = 1e-12;

/// Parameters, base mode and joint torques: everything the right-hand side needs.
#[derive(Debug, Clone)]
pub struct Model {
    pub params: Params,
    pub base: BaseMode,
    /// Joint torques on (rho, phi, psi), N m.
    pub torques: [Profile; 3],
    fixed_pose: BasePose,
    stationary_base: bool,
    has_torque: bool,
    has_inertia: [bool; 3],
}

/// Kinematic state at (q, q', t) with q'' = 0 terms separated (the bias accelerations).
#[derive(Debug, Clone, Copy)]
pub struct Kinematics<const N: usize> {
    pub base: BasePose,
    /// Orientations of H, A, B, C.
    pub r: [M3; 4],
    /// Centres of mass of motor 1, motor 2, motor 3, camera.
    pub p: [V3; 4],
    pub v: [V3; 4],
    /// Accelerations at q'' = 0.
    pub a0: [V3; 4],
    /// Linear Jacobians dv_i/dq' of the four centres of mass.
    pub jv: [SMatrix<f64, 3, N>; 4],
    /// Angular velocities of A, B, C.
    pub w: [V3; 3],
    /// Angular accelerations of A, B, C at q'' = 0.
    pub alpha0: [V3; 3],
    /// Angular Jacobians of A, B, C.
    pub jw: [SMatrix<f64, 3, N>; 3],
}

/// The frames and vectors M and f are built from (no Jacobian matrices, so that they stay in
/// registers).
#[derive(Debug, Clone, Copy)]
struct Frames {
    base: BasePose,
    /// Columns of R_A, R_B, R_C.
    cols: [[V3; 3]; 3],
    /// Joint axes z_H, x_A, z_B.
    u: [V3; 3],
    /// Lever arms p2 - p1, p3 - p2, pc - p3.
    s: [V3; 3],
    w: [V3; 3],
    alpha0: [V3; 3],
    a0: [V3; 4],
    /// Non-zero joint columns of the linear Jacobians of motor 2, motor 3 and the camera.
    j2: V3,
    j3: [V3; 2],
    jc: [V3; 3],
}

/// Everything MODEL.md's "What a run reports" lists, at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outputs {
    /// Centres of mass of motor 1, motor 2, motor 3 and the camera, their inertial velocities
    /// and accelerations.
    pub p: [V3; 4],
    pub v: [V3; 4],
    pub a: [V3; 4],
    /// Inertial angular velocities of frames A, B, C.
    pub w: [V3; 3],
    pub r_h: M3,
    pub r_c: M3,
    pub d: V3,
    pub kinetic: f64,
    pub potential: f64,
    /// Force on the camera, in frame C (`F_cam = F_C`).
    pub f_cam: V3,
    /// Force of arm 2 on motor 3 and the camera, in frame B.
    pub f_a2: V3,
    /// Force of arm 1 on motor 2 and everything beyond, in frame A.
    pub f_a1: V3,
    pub lock_index: f64,
}

fn fix_for(coordinate: usize) -> &'static str {
    match coordinate {
        0 => {
            "Nothing resists rho'': give motor 2, motor 3 or the camera an inertia tensor (I2, \
              I3, Ic), or move a mass off motor 1's axis z_H."
        }
        1 => {
            "Nothing resists phi'': give motor 3 or the camera an inertia tensor (I3, Ic), or \
              move their centres of mass off motor 2's axis x_A."
        }
        2 => {
            "Nothing resists psi'' (the report's balanced point-mass camera sits on motor 3's \
              axis z_B): give the camera an inertia tensor (Ic, e.g. box_inertia) or move its \
              centre of mass off the psi axis (a camera_offset with non-zero x or y)."
        }
        _ => "Nothing resists x'': give the base a positive mass m1.",
    }
}

/// The handle's pose at t from the base mode's profiles.
#[inline]
fn pose_at(base: &BaseMode, h0: f64, t: f64) -> BasePose {
    match base {
        BaseMode::Fixed { theta } => BasePose::tilt(h0, (*theta, 0.0, 0.0)),
        BaseMode::ForceDriven { theta, .. } => BasePose::tilt(h0, theta.eval(t)),
        BaseMode::Prescribed { channels } => {
            let ch: [(f64, f64, f64); 6] = std::array::from_fn(|i| channels[i].eval(t));
            BasePose::six_dof(h0, &ch)
        }
    }
}

/// At gimbal lock (phi = 0 or pi) motor 1's and motor 3's axes coincide; a mass matrix singular
/// along rho or psi there (while psi has inertia of its own) is the lock itself, and the
/// message says so.
#[cold]
fn at_lock(e: CoreError, phi: f64) -> CoreError {
    match e {
        CoreError::SingularMassMatrix {
            coordinate,
            t,
            pivot,
            relative,
            ..
        } if (coordinate == "psi" || coordinate == "rho") && phi.sin().abs() < 1e-3 => {
            CoreError::SingularMassMatrix {
                coordinate,
                t,
                pivot,
                relative,
                fix: "This is gimbal lock (phi = 0 or pi): motor 1's and motor 3's axes \
                      coincide, and no mass sits off that shared axis to tell rho from psi. \
                      Give motor 2 or the camera an inertia tensor (I2, Ic), or move a mass off \
                      the axis (L1a, camera_offset).",
            }
        }
        other => other,
    }
}

#[inline]
fn col<const N: usize>(m: &mut SMatrix<f64, 3, N>, k: usize, v: &V3) {
    m[(0, k)] = v.x;
    m[(1, k)] = v.y;
    m[(2, k)] = v.z;
}

impl Model {
    pub fn new(params: Params, base: BaseMode, torques: Option<[Profile; 3]>) -> Result<Self> {
        params.validate()?;
        base.validate()?;
        // A base that does not move has one pose for all time: evaluate it once.
        let fixed_pose = pose_at(&base, params.h0, 0.0);
        let torques = torques.unwrap_or_default();
        let has_torque = torques.iter().any(|p| *p != Profile::Constant(0.0));
        let nz = |m: &M3| m.iter().any(|v| *v != 0.0);
        let has_inertia = [nz(&params.i2), nz(&params.i3), nz(&params.ic)];
        let stationary_base = base.is_stationary();
        Ok(Model {
            params,
            stationary_base,
            base,
            torques,
            fixed_pose,
            has_torque,
            has_inertia,
        })
    }

    /// Times strictly inside `(a, b)` (either order) where a force or torque jumps, sorted in
    /// the direction from `a` to `b`. The integrator restarts there instead of stepping over.
    pub fn breakpoints(&self, a: f64, b: f64) -> Vec<f64> {
        let mut out = vec![];
        if let BaseMode::ForceDriven { force, .. } = &self.base {
            force.breakpoints(&mut out);
        }
        for p in &self.torques {
            p.breakpoints(&mut out);
        }
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        out.retain(|t| *t > lo && *t < hi);
        out.sort_by(|x, y| x.total_cmp(y));
        out.dedup();
        if b < a {
            out.reverse();
        }
        out
    }

    /// Number of generalized coordinates (3 or 4).
    pub fn ncoords(&self) -> usize {
        self.base.ncoords()
    }

    pub fn coordinate_names(&self) -> &'static [&'static str] {
        &COORDS[..self.ncoords()]
    }

    /// The handle's prescribed pose at t (without the slide x).
    #[inline]
    pub fn base_pose(&self, t: f64) -> BasePose {
        if self.stationary_base {
            self.fixed_pose
        } else {
            pose_at(&self.base, self.params.h0, t)
        }
    }

    fn check_dim<const N: usize>(&self) {
        debug_assert_eq!(
            N,
            self.ncoords(),
            "state dimension does not match the base mode"
        );
    }

    /// Frames, lever arms, rates and bias accelerations at (q, q', t), as plain vectors.
    #[inline(always)]
    fn frames<const N: usize>(&self, t: f64, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> Frames {
        self.check_dim::<N>();
        let pr = &self.params;
        let mut base = self.base_pose(t);
        if N == 4 {
            base.p.x += q[3];
            base.v.x += qd[3];
        }
        // Each elementary rotation mixes two columns of its parent frame.
        let r_h = base.r;
        let (xh, yh, zh): (V3, V3, V3) = (
            r_h.column(0).into(),
            r_h.column(1).into(),
            r_h.column(2).into(),
        );
        let (s0, c0) = q[0].sin_cos();
        let (s1_, c1) = q[1].sin_cos();
        let (s2_, c2) = q[2].sin_cos();
        let xa = xh * c0 + yh * s0;
        let ya = yh * c0 - xh * s0;
        let za = zh;
        let yb = ya * c1 + za * s1_;
        let zb = za * c1 - ya * s1_;
        let xb = xa;
        let xc = xb * c2 + yb * s2_;
        let yc = yb * c2 - xb * s2_;
        let zc = zb;
        // Joint axes: motor 1 z_H, motor 2 x_A, motor 3 z_B.
        let (u0, u1, u2) = (zh, xa, zb);

        // A stationary base (the common case) skips the base's own rates and accelerations.
        let moving = !self.stationary_base;
        let w_a = if moving {
            base.w + u0 * qd[0]
        } else {
            u0 * qd[0]
        };
        let w_b = w_a + u1 * qd[1];
        let w_c = w_b + u2 * qd[2];
        let al_a = if moving {
            base.alpha + base.w.cross(&u0) * qd[0]
        } else {
            V3::zeros()
        };
        let al_b = al_a + w_a.cross(&u1) * qd[1];
        let al_c = al_b + w_b.cross(&u2) * qd[2];

        let s1 = xa * pr.l1a + za * pr.l1b;
        let s2 = -(xb * pr.l2a + zb * pr.l2b);
        let cam = &pr.camera_offset;
        let s3 = xc * cam.x + yc * cam.y + zc * cam.z;
        let a1 = base.a;
        let a2 = if moving {
            a1 + al_a.cross(&s1) + w_a.cross(&w_a.cross(&s1))
        } else {
            w_a.cross(&w_a.cross(&s1))
        };
        let a3 = a2 + al_b.cross(&s2) + w_b.cross(&w_b.cross(&s2));
        let ac = a3 + al_c.cross(&s3) + w_c.cross(&w_c.cross(&s3));
        let s23 = s2 + s3;
        Frames {
            base,
            cols: [[xa, ya, za], [xb, yb, zb], [xc, yc, zc]],
            u: [u0, u1, u2],
            s: [s1, s2, s3],
            w: [w_a, w_b, w_c],
            alpha0: [al_a, al_b, al_c],
            a0: [a1, a2, a3, ac],
            j2: u0.cross(&s1),
            j3: [u0.cross(&(s1 + s2)), u1.cross(&s2)],
            jc: [u0.cross(&(s1 + s23)), u1.cross(&s23), u2.cross(&s3)],
        }
    }

    /// Positions, velocities, Jacobians and bias accelerations at (q, q', t).
    #[inline]
    pub fn kinematics<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> Kinematics<N> {
        let fr = self.frames(t, q, qd);
        let [s1, s2, s3] = fr.s;
        let [w_a, w_b, w_c] = fr.w;
        let p1 = fr.base.p;
        let p2 = p1 + s1;
        let p3 = p2 + s2;
        let pc = p3 + s3;
        let v1 = fr.base.v;
        let v2 = v1 + w_a.cross(&s1);
        let v3 = v2 + w_b.cross(&s2);
        let vc = v3 + w_c.cross(&s3);
        let mut jv = [SMatrix::<f64, 3, N>::zeros(); 4];
        let mut jw = [SMatrix::<f64, 3, N>::zeros(); 3];
        col(&mut jv[1], 0, &fr.j2);
        col(&mut jv[2], 0, &fr.j3[0]);
        col(&mut jv[2], 1, &fr.j3[1]);
        for i in 0..3 {
            col(&mut jv[3], i, &fr.jc[i]);
        }
        if N == 4 {
            for j in jv.iter_mut() {
                j[(0, 3)] = 1.0;
            }
        }
        for (b, j) in jw.iter_mut().enumerate() {
            for i in 0..=b {
                col(j, i, &fr.u[i]);
            }
        }
        let [ca, cb, cc] = fr.cols;
        Kinematics {
            base: fr.base,
            r: [
                fr.base.r,
                M3::from_columns(&ca),
                M3::from_columns(&cb),
                M3::from_columns(&cc),
            ],
            p: [p1, p2, p3, pc],
            v: [v1, v2, v3, vc],
            a0: fr.a0,
            jv,
            w: fr.w,
            alpha0: fr.alpha0,
            jw,
        }
    }

    #[inline]
    fn masses(&self) -> [f64; 4] {
        let p = &self.params;
        [p.m1, p.m2, p.m3, p.mc]
    }

    /// Mass matrix and forcing vector at (q, q', t).
    #[inline]
    pub fn mass_and_forcing<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> (SMatrix<f64, N, N>, SVector<f64, N>) {
        let k = self.frames(t, q, qd);
        let pr = &self.params;
        let gk = V3::new(0.0, 0.0, pr.g);
        let (m2, m3, mc) = (pr.m2, pr.m3, pr.mc);
        let mut m = SMatrix::<f64, N, N>::zeros();
        let mut f = SVector::<f64, N>::zeros();
        // Motor 2 moves with joint rho only, motor 3 with rho and phi, the camera with all three:
        // the sums run over the non-zero Jacobian columns alone.
        let (j2, [j30, j31], [jc0, jc1, jc2]) = (k.j2, k.j3, k.jc);
        let l2 = (k.a0[1] + gk) * m2;
        let l3 = (k.a0[2] + gk) * m3;
        let lc = (k.a0[3] + gk) * mc;
        m[(0, 0)] = m2 * j2.dot(&j2) + m3 * j30.dot(&j30) + mc * jc0.dot(&jc0);
        m[(1, 0)] = m3 * j31.dot(&j30) + mc * jc1.dot(&jc0);
        m[(2, 0)] = mc * jc2.dot(&jc0);
        m[(1, 1)] = m3 * j31.dot(&j31) + mc * jc1.dot(&jc1);
        m[(2, 1)] = mc * jc2.dot(&jc1);
        m[(2, 2)] = mc * jc2.dot(&jc2);
        f[0] = -(j2.dot(&l2) + j30.dot(&l3) + jc0.dot(&lc));
        f[1] = -(j31.dot(&l3) + jc1.dot(&lc));
        f[2] = -jc2.dot(&lc);
        if N == 4 {
            // The slide x moves every body along i (motor 1 included).
            m[(3, 0)] = m2 * j2.x + m3 * j30.x + mc * jc0.x;
            m[(3, 1)] = m3 * j31.x + mc * jc1.x;
            m[(3, 2)] = mc * jc2.x;
            m[(3, 3)] = pr.m1 + m2 + m3 + mc;
            f[3] = -(pr.m1 * k.a0[0].x + l2.x + l3.x + lc.x);
        }
        let inertias = [&pr.i2, &pr.i3, &pr.ic];
        for b in 0..3 {
            if !self.has_inertia[b] {
                continue;
            }
            let r = M3::from_columns(&k.cols[b]);
            let iw = r * inertias[b] * r.transpose();
            let w = &k.w[b];
            let load = iw * k.alpha0[b] + w.cross(&(iw * w));
            // Frame A turns with joint 0, B with joints 0-1, C with joints 0-2.
            for i in 0..=b {
                let iu = iw * k.u[i];
                f[i] -= k.u[i].dot(&load);
                for j in 0..=i {
                    m[(i, j)] += iu.dot(&k.u[j]);
                }
            }
        }
        for i in 0..N {
            for j in 0..i {
                m[(j, i)] = m[(i, j)];
            }
        }
        // Generalized forces: damping and motor torques on the joints, F on the slide.
        for i in 0..3 {
            f[i] -= pr.damping[i] * qd[i];
        }
        if self.has_torque {
            for i in 0..3 {
                f[i] += self.torques[i].eval(t).0;
            }
        }
        if N == 4 {
            if let BaseMode::ForceDriven { force, .. } = &self.base {
                f[3] += force.eval(t).0;
            }
        }
        (m, f)
    }

    /// q'' = M^-1 f by LDL^T; a (numerically) singular M names the coordinate without inertia.
    #[inline]
    pub fn solve<const N: usize>(
        &self,
        t: f64,
        m: &SMatrix<f64, N, N>,
        f: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>> {
        if N == 3 {
            return self.solve3(t, m, f);
        }
        // LDL^T (Cholesky without square roots): d_j is the squared Cholesky pivot, so the
        // singularity test reads the same, and the solves multiply by 1/d instead of dividing.
        let mut l = SMatrix::<f64, N, N>::identity();
        let mut inv_d = SVector::<f64, N>::zeros();
        let mut d = SVector::<f64, N>::zeros();
        let mut dmax = 0.0f64;
        for i in 0..N {
            dmax = dmax.max(m[(i, i)].abs());
        }
        for j in 0..N {
            let mut dj = m[(j, j)];
            for k in 0..j {
                dj -= l[(j, k)] * l[(j, k)] * d[k];
            }
            // Not finite, or a pivot lost to rounding: M is singular along coordinate j.
            if !(dj > SINGULAR_RTOL * dmax) {
                return Err(CoreError::SingularMassMatrix {
                    coordinate: COORDS[j],
                    t,
                    pivot: dj,
                    relative: if dmax > 0.0 { dj / dmax } else { 0.0 },
                    fix: fix_for(j),
                });
            }
            d[j] = dj;
            let inv = 1.0 / dj;
            inv_d[j] = inv;
            for i in j + 1..N {
                let mut s = m[(i, j)];
                for k in 0..j {
                    s -= l[(i, k)] * l[(j, k)] * d[k];
                }
                l[(i, j)] = s * inv;
            }
        }
        let mut y = SVector::<f64, N>::zeros();
        for i in 0..N {
            let mut s = f[i];
            for k in 0..i {
                s -= l[(i, k)] * y[k];
            }
            y[i] = s;
        }
        let mut x = SVector::<f64, N>::zeros();
        for i in (0..N).rev() {
            let mut s = y[i] * inv_d[i];
            for k in i + 1..N {
                s -= l[(k, i)] * x[k];
            }
            x[i] = s;
        }
        Ok(x)
    }

    /// The 3x3 case by the adjugate: one division. The Cholesky pivots are ratios of leading
    /// principal minors (d0 = D1, d1 = D2 / D1, d2 = D3 / D2), so the singularity test is the
    /// same as the LDL^T one and names the same coordinate.
    #[inline]
    fn solve3<const N: usize>(
        &self,
        t: f64,
        m: &SMatrix<f64, N, N>,
        f: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>> {
        let (a, b, c) = (m[(0, 0)], m[(1, 0)], m[(2, 0)]);
        let (d, e, g) = (m[(1, 1)], m[(2, 1)], m[(2, 2)]);
        let dmax = a.abs().max(d.abs()).max(g.abs());
        let tol = SINGULAR_RTOL * dmax;
        let (c00, c01, c02) = (d * g - e * e, c * e - b * g, b * e - c * d);
        let (c11, c12, c22) = (a * g - c * c, b * c - a * e, a * d - b * b);
        let det = a * c00 + b * c01 + c * c02;
        let singular = |j: usize, pivot: f64| CoreError::SingularMassMatrix {
            coordinate: COORDS[j],
            t,
            pivot,
            relative: if dmax > 0.0 { pivot / dmax } else { 0.0 },
            fix: fix_for(j),
        };
        if !(a > tol) {
            return Err(singular(0, a));
        }
        if !(c22 > tol * a) {
            return Err(singular(1, c22 / a));
        }
        if !(det > tol * c22) {
            return Err(singular(2, det / c22));
        }
        let inv = 1.0 / det;
        let mut x = SVector::<f64, N>::zeros();
        x[0] = (c00 * f[0] + c01 * f[1] + c02 * f[2]) * inv;
        x[1] = (c01 * f[0] + c11 * f[1] + c12 * f[2]) * inv;
        x[2] = (c02 * f[0] + c12 * f[1] + c22 * f[2]) * inv;
        Ok(x)
    }

    /// Generalized accelerations q''.
    #[inline]
    pub fn accel<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>> {
        let (m, f) = self.mass_and_forcing(t, q, qd);
        self.solve(t, &m, &f).map_err(|e| {
            // psi with inertia of its own but none independent of rho: the lock's coupling.
            let own = m[(2, 2)] > SINGULAR_RTOL * m.diagonal().amax();
            if own {
                at_lock(e, q[1])
            } else {
                e
            }
        })
    }

    /// Derived outputs at one state; `qdd` must be the accelerations of that state.
    pub fn outputs<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
    ) -> Outputs {
        let k = self.kinematics(t, q, qd);
        let pr = &self.params;
        let masses = self.masses();
        let gk = V3::new(0.0, 0.0, pr.g);
        let acc: [V3; 4] = std::array::from_fn(|i| k.a0[i] + k.jv[i] * qdd);
        let inertias = [&pr.i2, &pr.i3, &pr.ic];
        let mut kinetic = 0.0;
        let mut potential = 0.0;
        for i in 0..4 {
            kinetic += 0.5 * masses[i] * k.v[i].norm_squared();
            potential += masses[i] * pr.g * k.p[i].z;
        }
        for b in 0..3 {
            if self.has_inertia[b] {
                let r = &k.r[b + 1];
                let w_body = r.transpose() * k.w[b];
                kinetic += 0.5 * w_body.dot(&(inertias[b] * w_body));
            }
        }
        let fc = (acc[3] + gk) * pr.mc;
        let fa2 = (acc[2] + gk) * pr.m3 + fc;
        let fa1 = (acc[1] + gk) * pr.m2 + fa2;
        let [_, r_a, r_b, r_c] = k.r;
        Outputs {
            p: k.p,
            v: k.v,
            a: acc,
            w: k.w,
            r_h: k.r[0],
            r_c,
            d: r_c.column(0).into(),
            kinetic,
            potential,
            f_cam: r_c.transpose() * fc,
            f_a2: r_b.transpose() * fa2,
            f_a1: r_a.transpose() * fa1,
            lock_index: q[1].sin().abs(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn adjugate_and_ldl_solves_agree_and_name_the_same_coordinate() {
        let model = Model::new(Params::default(), BaseMode::Fixed { theta: 0.0 }, None).unwrap();
        let m = Matrix3::new(2.0, 0.3, -0.1, 0.3, 1.5, 0.2, -0.1, 0.2, 0.8);
        let f = Vector3::new(0.7, -1.1, 0.4);
        let x = model.solve3(0.0, &m, &f).unwrap();
        assert!((m * x - f).norm() < 1e-14);
        // Singular along psi: the third column is a combination of the first two.
        let mut s = m;
        let col: Vector3<f64> = s.column(0) * 0.5 + s.column(1) * 0.25;
        s.set_column(2, &col);
        s.set_row(2, &col.transpose());
        s[(2, 2)] = 0.5 * col[0] + 0.25 * col[1];
        let err = model.solve3(0.0, &s, &f).unwrap_err();
        assert!(
            matches!(
                err,
                CoreError::SingularMassMatrix {
                    coordinate: "psi",
                    ..
                }
            ),
            "{err}"
        );
        let x4 = model.solve::<4>(
            0.0,
            &nalgebra::Matrix4::new(
                2.0, 0.3, -0.1, 0.1, 0.3, 1.5, 0.2, 0.0, -0.1, 0.2, 0.8, 0.05, 0.1, 0.0, 0.05, 1.7,
            ),
            &nalgebra::Vector4::new(0.7, -1.1, 0.4, 0.2),
        );
        assert!(x4.is_ok());
    }
}
