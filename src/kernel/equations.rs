//! docs/MODEL.md's equations of motion, written once over [`Real`]: the handle's 6-DOF pose and
//! its rates, the frames A, B, C, the closed-form mass matrix and forcing vector (point masses,
//! body inertia tensors, damping, torques, and the force-driven slide's row and column), the
//! solve with its singularity test, the energy and the derived outputs.
//!
//! The form is Kane's (equivalently Lagrange's with analytic Jacobians):
//! `M = sum m_i J_i^T J_i + Jw_i^T I_i Jw_i` and
//! `f = Q - sum [m_i J_i^T (a_i^0 + g k) + Jw_i^T (I_i alpha_i^0 + w_i x I_i w_i)]`, where
//! `a_i^0`, `alpha_i^0` are the accelerations at q'' = 0 (Coriolis, centripetal and base-motion
//! terms). Inertia terms are taken in each body's own axes (`R^T v`, the tensor applied there),
//! where the tensors are given. Generic over the number of coordinates N: 3, or 4 with the base
//! slide x of the force-driven mode.

use super::{Real, Vec3};

/// A Cholesky pivot of M smaller than this times M's largest diagonal entry marks the matrix
/// numerically singular (q'' along that coordinate would be rounding noise).
pub const SINGULAR_RTOL: f64 = 1e-12;

/// The parameters the equations read, one set per lane.
#[derive(Clone, Copy, Debug)]
pub struct Par<T> {
    /// m1, m2, m3, mc.
    pub m: [T; 4],
    pub l1a: T,
    pub l1b: T,
    pub l2a: T,
    pub l2b: T,
    pub cam: Vec3<T>,
    pub g: T,
    pub h0: T,
    /// Body inertias (xx, yy, zz, xy, xz, yz) of motor 2, motor 3 and the camera.
    pub inertia: [[T; 6]; 3],
    pub damping: [T; 3],
    /// The joints' motors (all zero and unlimited when there are none).
    pub motor: MotorPar<T>,
}

impl<T: Real> Default for Par<T> {
    fn default() -> Self {
        let z = T::splat(0.0);
        Par {
            m: [z; 4],
            l1a: z,
            l1b: z,
            l2a: z,
            l2b: z,
            cam: Vec3(z, z, z),
            g: z,
            h0: z,
            inertia: [[z; 6]; 3],
            damping: [z; 3],
            motor: MotorPar::default(),
        }
    }
}

/// The handle's pose, rates and accelerations (inertial; `r` holds the columns of R_H).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose<T> {
    pub p: Vec3<T>,
    pub v: Vec3<T>,
    pub a: Vec3<T>,
    pub r: [Vec3<T>; 3],
    pub w: Vec3<T>,
    pub alpha: Vec3<T>,
}

/// docs/MODEL.md's 6-DOF pose from the channel values (value, rate, acceleration) of
/// (px, py, pz, roll, pitch, yaw): `p_H = [px, py, h0 + pz]`, `R_H = Rz(yaw) Ry(pitch) Rx(roll)`.
#[cfg_attr(not(debug_assertions), inline(always))]
// Not forced inline in debug builds, whose inlined temporaries would overflow the stack.
#[cfg_attr(debug_assertions, inline(never))]
pub fn six_dof<T: Real>(h0: T, ch: &[(T, T, T); 6]) -> Pose<T> {
    let [px, py, pz, roll, pitch, yaw] = *ch;
    let (sr, cr) = roll.0.sin_cos();
    let (sp, cp) = pitch.0.sin_cos();
    let (sy, cy) = yaw.0.sin_cos();
    let zero = T::splat(0.0);
    // Columns of Rz Ry, then R = (Rz Ry) Rx mixes the last two.
    let rzy0 = Vec3(cy * cp, sy * cp, -sp);
    let rzy1 = Vec3(-sy, cy, zero);
    let rzy2 = Vec3(cy * sp, sy * sp, cp);
    let r = [rzy0, rzy1 * cr + rzy2 * sr, rzy2 * cr - rzy1 * sr];
    // w = yaw' k + pitch' (Rz j) + roll' (Rz Ry i).
    let a1 = Vec3(zero, zero, T::splat(1.0));
    let (a2, a3) = (rzy1, rzy0);
    let w12 = a1 * yaw.1 + a2 * pitch.1;
    let w = w12 + a3 * roll.1;
    let alpha = a1 * yaw.2
        + a2 * pitch.2
        + a3 * roll.2
        + (a1 * yaw.1).cross(&a2) * pitch.1
        + w12.cross(&a3) * roll.1;
    Pose {
        p: Vec3(px.0, py.0, h0 + pz.0),
        v: Vec3(px.1, py.1, pz.1),
        a: Vec3(px.2, py.2, pz.2),
        r,
        w,
        alpha,
    }
}

/// The frames and vectors M and f are built from.
#[derive(Clone, Copy, Debug)]
pub struct Frames<T> {
    pub base: Pose<T>,
    /// Columns of R_A, R_B, R_C.
    pub cols: [[Vec3<T>; 3]; 3],
    /// Joint axes z_H, x_A, z_B.
    pub u: [Vec3<T>; 3],
    /// Lever arms p2 - p1, p3 - p2, pc - p3.
    pub s: [Vec3<T>; 3],
    /// Angular velocities of A, B, C and their accelerations at q'' = 0.
    pub w: [Vec3<T>; 3],
    pub alpha0: [Vec3<T>; 3],
    /// Accelerations of the four centres of mass at q'' = 0.
    pub a0: [Vec3<T>; 4],
    /// Non-zero joint columns of the linear Jacobians of motor 2, motor 3 and the camera.
    pub j2: Vec3<T>,
    pub j3: [Vec3<T>; 2],
    pub jc: [Vec3<T>; 3],
    /// sin and cos of rho, phi, psi (the gimbal-lock index is |sin phi|).
    pub sin_q: [T; 3],
    pub cos_q: [T; 3],
}

/// Frames, lever arms, rates and bias accelerations at joint angles `q` and rates `qd`, on the
/// handle `base` (the slide x already added to it). `moving`: the handle turns or accelerates
/// in some lane (otherwise its rates are known to be zero and skipped).
#[cfg_attr(not(debug_assertions), inline(always))]
// Not forced inline in debug builds, whose inlined temporaries would overflow the stack.
#[cfg_attr(debug_assertions, inline(never))]
pub fn frames<T: Real>(
    par: &Par<T>,
    base: Pose<T>,
    moving: bool,
    q: &[T; 3],
    qd: &[T; 3],
) -> Frames<T> {
    let [xh, yh, zh] = base.r;
    let (qd0, qd1, qd2) = (qd[0], qd[1], qd[2]);
    // Each elementary rotation mixes two columns of its parent frame.
    let (s0, c0) = q[0].sin_cos();
    let (s1_, c1) = q[1].sin_cos();
    let (s2, c2) = q[2].sin_cos();
    let (sin_q, cos_q) = ([s0, s1_, s2], [c0, c1, c2]);
    let xa = xh * c0 + yh * s0;
    let ya = yh * c0 - xh * s0;
    let za = zh;
    let yb = ya * c1 + za * s1_;
    let zb = za * c1 - ya * s1_;
    let xb = xa;
    let xc = xb * c2 + yb * s2;
    let yc = yb * c2 - xb * s2;
    let zc = zb;
    // Joint axes: motor 1 z_H, motor 2 x_A, motor 3 z_B.
    let u = [zh, xa, zb];
    let (w_a, al_a) = if moving {
        (base.w + u[0] * qd0, base.alpha + base.w.cross(&u[0]) * qd0)
    } else {
        (u[0] * qd0, Vec3::zero())
    };
    let w_b = w_a + u[1] * qd1;
    let w_c = w_b + u[2] * qd2;
    let al_b = al_a + w_a.cross(&u[1]) * qd1;
    let al_c = al_b + w_b.cross(&u[2]) * qd2;
    let s1 = xa * par.l1a + za * par.l1b;
    let s2 = -(xb * par.l2a + zb * par.l2b);
    let s3 = xc * par.cam.0 + yc * par.cam.1 + zc * par.cam.2;
    let a2 = if moving {
        base.a + al_a.cross(&s1) + w_a.cross(&w_a.cross(&s1))
    } else {
        w_a.cross(&w_a.cross(&s1))
    };
    let a3 = a2 + al_b.cross(&s2) + w_b.cross(&w_b.cross(&s2));
    let ac = a3 + al_c.cross(&s3) + w_c.cross(&w_c.cross(&s3));
    let s23 = s2 + s3;
    Frames {
        base,
        cols: [[xa, ya, za], [xb, yb, zb], [xc, yc, zc]],
        u,
        s: [s1, s2, s3],
        w: [w_a, w_b, w_c],
        alpha0: [al_a, al_b, al_c],
        a0: [base.a, a2, a3, ac],
        j2: u[0].cross(&s1),
        j3: [u[0].cross(&(s1 + s2)), u[1].cross(&s2)],
        jc: [u[0].cross(&(s1 + s23)), u[1].cross(&s23), u[2].cross(&s3)],
        sin_q,
        cos_q,
    }
}

/// `R^T v` for R with columns `c`.
#[inline(always)]
fn to_body<T: Real>(c: &[Vec3<T>; 3], v: &Vec3<T>) -> Vec3<T> {
    Vec3(c[0].dot(v), c[1].dot(v), c[2].dot(v))
}

/// A symmetric inertia (xx, yy, zz, xy, xz, yz) times `v`.
#[inline(always)]
fn apply<T: Real>(i: &[T; 6], v: &Vec3<T>) -> Vec3<T> {
    let [ixx, iyy, izz, ixy, ixz, iyz] = *i;
    Vec3(
        ixx * v.0 + ixy * v.1 + ixz * v.2,
        ixy * v.0 + iyy * v.1 + iyz * v.2,
        ixz * v.0 + iyz * v.1 + izz * v.2,
    )
}

/// Body `b`'s inertial load in its own axes, `I (R^T alpha0) + w x I w` with `w = R^T w_b`.
#[inline(always)]
fn body_load<T: Real>(par: &Par<T>, fr: &Frames<T>, b: usize) -> Vec3<T> {
    let (c, ii) = (&fr.cols[b], &par.inertia[b]);
    let wb = to_body(c, &fr.w[b]);
    apply(ii, &to_body(c, &fr.alpha0[b])) + wb.cross(&apply(ii, &wb))
}

/// The generalized forces besides gravity and inertia: joint torques on (rho, phi, psi) and the
/// force on the slide x (read only when N = 4).
#[derive(Clone, Copy, Debug)]
pub struct Loads<T> {
    pub torque: [T; 3],
    pub force: T,
}

/// M (full, symmetric) and f at one state; `inertia[b]`: body b carries a tensor in some lane.
#[cfg_attr(not(debug_assertions), inline(always))]
// Not forced inline in debug builds, whose inlined temporaries would overflow the stack.
#[cfg_attr(debug_assertions, inline(never))]
pub fn mass_forcing<T: Real, const N: usize>(
    par: &Par<T>,
    fr: &Frames<T>,
    inertia: [bool; 3],
    qd: &[T; N],
    loads: &Loads<T>,
) -> ([[T; N]; N], [T; N]) {
    let zero = T::splat(0.0);
    let gk = Vec3(zero, zero, par.g);
    let [m1, m2, m3, mc] = par.m;
    let (j2, [j30, j31], [jc0, jc1, jc2]) = (fr.j2, fr.j3, fr.jc);
    // Motor 2 moves with joint rho only, motor 3 with rho and phi, the camera with all three:
    // the sums run over the non-zero Jacobian columns alone.
    let l2 = (fr.a0[1] + gk) * m2;
    let l3 = (fr.a0[2] + gk) * m3;
    let lc = (fr.a0[3] + gk) * mc;
    let mut m = [[zero; N]; N];
    let mut f = [zero; N];
    m[0][0] = m2 * j2.dot(&j2) + m3 * j30.dot(&j30) + mc * jc0.dot(&jc0);
    m[1][0] = m3 * j31.dot(&j30) + mc * jc1.dot(&jc0);
    m[2][0] = mc * jc2.dot(&jc0);
    m[1][1] = m3 * j31.dot(&j31) + mc * jc1.dot(&jc1);
    m[2][1] = mc * jc2.dot(&jc1);
    m[2][2] = mc * jc2.dot(&jc2);
    f[0] = -(j2.dot(&l2) + j30.dot(&l3) + jc0.dot(&lc));
    f[1] = -(j31.dot(&l3) + jc1.dot(&lc));
    f[2] = -jc2.dot(&lc);
    if N == 4 {
        // The slide x moves every body along i (motor 1 included).
        m[3][0] = m2 * j2.0 + m3 * j30.0 + mc * jc0.0;
        m[3][1] = m3 * j31.0 + mc * jc1.0;
        m[3][2] = mc * jc2.0;
        m[3][3] = m1 + m2 + m3 + mc;
        f[3] = -(m1 * fr.a0[0].0 + l2.0 + l3.0 + lc.0) + loads.force;
    }
    // The bodies' rotational inertia, in their own axes: the rates R^T w, the load
    // I (R^T alpha0) + w x I w, and the joint axes, whose body-axis components are known in
    // closed form (A = H Rz(rho), B = A Rx(phi), C = B Rz(psi)): z_H is (0, 0, 1) in A,
    // (0, s_phi, c_phi) in B and (s_phi s_psi, s_phi c_psi, c_phi) in C; x_A is (1, 0, 0) in B
    // and (c_psi, -s_psi, 0) in C; z_B is (0, 0, 1) in C. Frame A turns with joint 0, B with
    // joints 0-1, C with joints 0-2: f_i -= u_i . load, M_ik += u_i . I u_k.
    let [_, s1, s2] = fr.sin_q;
    let [_, c1, c2] = fr.cos_q;
    if inertia[0] {
        // Motor 2 on A: u_0 = e_z.
        let (l, ii) = (body_load(par, fr, 0), &par.inertia[0]);
        f[0] -= l.2;
        m[0][0] += ii[2];
    }
    if inertia[1] {
        // Motor 3 on B: u_0 = (0, s_phi, c_phi), u_1 = e_x.
        let (l, ii) = (body_load(par, fr, 1), &par.inertia[1]);
        let [ixx, iyy, izz, ixy, ixz, iyz] = *ii;
        f[0] -= l.1 * s1 + l.2 * c1;
        f[1] -= l.0;
        let iu0 = Vec3(
            ixy * s1 + ixz * c1,
            iyy * s1 + iyz * c1,
            iyz * s1 + izz * c1,
        );
        m[0][0] += iu0.1 * s1 + iu0.2 * c1;
        m[1][0] += iu0.0;
        m[1][1] += ixx;
    }
    if inertia[2] {
        // The camera on C: u_0 = (s_phi s_psi, s_phi c_psi, c_phi), u_1 = (c_psi, -s_psi, 0),
        // u_2 = e_z.
        let (l, ii) = (body_load(par, fr, 2), &par.inertia[2]);
        let [ixx, iyy, izz, ixy, ixz, iyz] = *ii;
        let u0 = Vec3(s1 * s2, s1 * c2, c1);
        f[0] -= u0.dot(&l);
        f[1] -= l.0 * c2 - l.1 * s2;
        f[2] -= l.2;
        let iu0 = apply(ii, &u0);
        let iu1 = Vec3(
            ixx * c2 - ixy * s2,
            ixy * c2 - iyy * s2,
            ixz * c2 - iyz * s2,
        );
        m[0][0] += iu0.dot(&u0);
        m[1][0] += iu1.dot(&u0);
        m[1][1] += iu1.0 * c2 - iu1.1 * s2;
        m[2][0] += iu0.2;
        m[2][1] += iu1.2;
        m[2][2] += izz;
    }
    for i in 0..N {
        for k in 0..i {
            m[k][i] = m[i][k];
        }
    }
    // Generalized forces: damping and motor torques on the joints.
    for i in 0..3 {
        f[i] = f[i] - par.damping[i] * qd[i] + loads.torque[i];
    }
    (m, f)
}

/// M and f at a state before the motors' command, and the joint torques `p` the motors are to
/// apply ([`mass_forcing_pre`]).
#[derive(Clone, Copy, Debug)]
pub struct Eom<T, const N: usize> {
    pub m: [[T; N]; N],
    pub f: [T; N],
    pub p: [T; 3],
}

impl<T: Real, const N: usize> Eom<T, N> {
    /// All zero.
    pub fn zero() -> Self {
        let z = T::splat(0.0);
        Eom {
            m: [[z; N]; N],
            f: [z; N],
            p: [z; 3],
        }
    }
}

/// [`mass_forcing`] with the generalized `loads`, the one assembly before the motors of every
/// right-hand side (single runs, the lanes, the designer's dual numbers): `motored` (some joint
/// has a motor, or a controller commands them) keeps the joint torques out of f and returns
/// them as `p`, which the motors then apply with any command added ([`apply_motors`]);
/// otherwise the torques enter f as given and `p` is zero.
#[inline(always)]
pub fn mass_forcing_pre<T: Real, const N: usize>(
    par: &Par<T>,
    fr: &Frames<T>,
    inertia: [bool; 3],
    qd: &[T; N],
    mut loads: Loads<T>,
    motored: bool,
) -> Eom<T, N> {
    let p = if motored {
        std::mem::replace(&mut loads.torque, [T::splat(0.0); 3])
    } else {
        [T::splat(0.0); 3]
    };
    let (m, f) = mass_forcing(par, fr, inertia, qd, &loads);
    Eom { m, f, p }
}

/// The motors on (rho, phi, psi), one set per lane: the rotor's inertia about its axis
/// (armature, on M's diagonal), viscous and Coulomb friction and the torque limit. The Coulomb
/// term is smoothed as `coulomb qd / sqrt(qd^2 + width^2)` (a sign function over a band of
/// `width` rad/s; square root only, so that lanes and single runs agree to the bit).
#[derive(Clone, Copy, Debug)]
pub struct MotorPar<T> {
    pub armature: [T; 3],
    pub viscous: [T; 3],
    pub coulomb: [T; 3],
    pub width: [T; 3],
    /// Largest torque a motor delivers, N m (inf: no limit).
    pub limit: [T; 3],
    /// The electrical constants (read by the statistics only): torque constant (1 without
    /// one), winding resistance (0 without one), and 1 where the motor has both (its power is
    /// reported), else 0.
    pub kt: [T; 3],
    pub resistance: [T; 3],
    pub electrical: [T; 3],
    /// A compliant joint's spring between rotor and link: stiffness K (N m/rad) and damping c
    /// (N m s/rad); zero on rigid joints.
    pub stiffness: [T; 3],
    pub spring_damping: [T; 3],
    /// The joints whose motor is compliant (the rotor a body of its own; the same in every
    /// lane: a structural choice, like a body's inertia tensor).
    pub compliant: [bool; 3],
    /// The joints whose encoder reads the rotor (the same in every lane).
    pub rotor_encoder: [bool; 3],
}

impl<T: Real> Default for MotorPar<T> {
    fn default() -> Self {
        let (zero, one) = (T::splat(0.0), T::splat(1.0));
        MotorPar {
            armature: [zero; 3],
            viscous: [zero; 3],
            coulomb: [zero; 3],
            width: [one; 3],
            limit: [T::splat(f64::INFINITY); 3],
            kt: [one; 3],
            resistance: [zero; 3],
            electrical: [zero; 3],
            stiffness: [zero; 3],
            spring_damping: [zero; 3],
            compliant: [false; 3],
            rotor_encoder: [false; 3],
        }
    }
}

/// The commanded torque `u` clipped to `[-limit, limit]`.
#[inline(always)]
pub fn saturate<T: Real>(u: T, limit: T) -> T {
    u.lt_min(limit).gt_max(-limit)
}

/// The friction torque motor `i` opposes its joint's rate `qd` with (positive along qd).
#[inline(always)]
pub fn friction<T: Real>(mp: &MotorPar<T>, i: usize, qd: T) -> T {
    let w = mp.width[i];
    mp.viscous[i] * qd + mp.coulomb[i] * qd / (qd * qd + w * w).sqrt()
}

/// Add the motors of the rigid joints to M and f from [`mass_forcing`] (which was given no
/// joint torques): the armature on M's diagonal, and in f the commanded torques `cmd`
/// saturated at the limits less the friction. With no motor (zero armature and friction, no
/// limit) this adds `cmd` alone. A compliant joint's motor drives its rotor, not the link
/// ([`apply_springs`]).
#[inline(always)]
pub fn apply_motors<T: Real, const N: usize>(
    mp: &MotorPar<T>,
    qd: &[T; N],
    cmd: &[T; 3],
    m: &mut [[T; N]; N],
    f: &mut [T; N],
) {
    for i in 0..3 {
        if mp.compliant[i] {
            continue;
        }
        m[i][i] += mp.armature[i];
        f[i] = f[i] + saturate(cmd[i], mp.limit[i]) - friction(mp, i, qd[i]);
    }
}

/// The torque compliant joint `i`'s spring transmits to its link at link angle and rate
/// `(q, qd)` and rotor angle and rate `(th, thd)`: `K (th - q) + c (thd - qd)`.
#[inline(always)]
pub fn spring<T: Real>(mp: &MotorPar<T>, i: usize, q: T, qd: T, th: T, thd: T) -> T {
    mp.stiffness[i] * (th - q) + mp.spring_damping[i] * (thd - qd)
}

/// The compliant joints (docs/MODEL.md, "Compliant joints"): each spring's torque added to
/// its link's f, and the rotors' accelerations `(sat(cmd) - friction(thd) - tau_s) / J`
/// returned (zero for the rigid joints, whose rotor is their link). `rotor` is
/// `[theta (3), theta' (3)]`.
#[inline(always)]
pub fn apply_springs<T: Real, const N: usize>(
    mp: &MotorPar<T>,
    q: &[T; N],
    qd: &[T; N],
    rotor: &[T; 6],
    cmd: &[T; 3],
    f: &mut [T; N],
) -> [T; 3] {
    let mut acc = [T::splat(0.0); 3];
    for i in 0..3 {
        if !mp.compliant[i] {
            continue;
        }
        let thd = rotor[3 + i];
        let tau_s = spring(mp, i, q[i], qd[i], rotor[i], thd);
        f[i] += tau_s;
        acc[i] = (saturate(cmd[i], mp.limit[i]) - friction(mp, i, thd) - tau_s) / mp.armature[i];
    }
    acc
}

/// q'' = M^-1 f, with what the singularity test reads.
#[derive(Clone, Copy, Debug)]
pub struct Solved<T, const N: usize> {
    pub qdd: [T; N],
    /// The Cholesky pivots of M (squared: LDL^T's d_j).
    pub pivot: [T; N],
    /// M's largest diagonal entry.
    pub dmax: T,
}

impl<T: Real, const N: usize> Solved<T, N> {
    /// Lane `j`'s first coordinate whose pivot is lost to rounding (or not finite), with the
    /// pivot: there M is (numerically) singular.
    #[inline(always)]
    pub fn singular(&self, j: usize) -> Option<(usize, f64)> {
        let tol = SINGULAR_RTOL * self.dmax.lane(j);
        for i in 0..N {
            let p = self.pivot[i].lane(j);
            if !(p > tol) {
                return Some((i, p));
            }
        }
        None
    }
}

/// Solve M q'' = f: by the adjugate for N = 3 (one division; the pivots are the ratios of the
/// leading principal minors, d0 = D1, d1 = D2 / D1, d2 = D3 / D2), by LDL^T for N = 4.
#[cfg_attr(not(debug_assertions), inline(always))]
// Not forced inline in debug builds, whose inlined temporaries would overflow the stack.
#[cfg_attr(debug_assertions, inline(never))]
pub fn solve<T: Real, const N: usize>(m: &[[T; N]; N], f: &[T; N]) -> Solved<T, N> {
    let zero = T::splat(0.0);
    let mut dmax = m[0][0].abs();
    for (i, row) in m.iter().enumerate().skip(1) {
        dmax = dmax.gt_max(row[i].abs());
    }
    let mut qdd = [zero; N];
    let mut pivot = [zero; N];
    if N == 3 {
        let (a, b, c) = (m[0][0], m[1][0], m[2][0]);
        let (d, e, g) = (m[1][1], m[2][1], m[2][2]);
        let (k00, k01, k02) = (d * g - e * e, c * e - b * g, b * e - c * d);
        let (k11, k12, k22) = (a * g - c * c, b * c - a * e, a * d - b * b);
        let det = a * k00 + b * k01 + c * k02;
        let inv = T::splat(1.0) / det;
        qdd[0] = (k00 * f[0] + k01 * f[1] + k02 * f[2]) * inv;
        qdd[1] = (k01 * f[0] + k11 * f[1] + k12 * f[2]) * inv;
        qdd[2] = (k02 * f[0] + k12 * f[1] + k22 * f[2]) * inv;
        pivot[0] = a;
        pivot[1] = k22 / a;
        pivot[2] = det / k22;
        return Solved { qdd, pivot, dmax };
    }
    // LDL^T (Cholesky without square roots): d_j is the squared Cholesky pivot.
    let mut l = [[zero; N]; N];
    let mut inv_d = [zero; N];
    for j in 0..N {
        let mut dj = m[j][j];
        for k in 0..j {
            dj -= l[j][k] * l[j][k] * pivot[k];
        }
        pivot[j] = dj;
        let inv = T::splat(1.0) / dj;
        inv_d[j] = inv;
        for i in j + 1..N {
            let mut s = m[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k] * pivot[k];
            }
            l[i][j] = s * inv;
        }
    }
    let mut y = [zero; N];
    for i in 0..N {
        let mut s = f[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s;
    }
    for i in (0..N).rev() {
        let mut s = y[i] * inv_d[i];
        for k in i + 1..N {
            s -= l[k][i] * qdd[k];
        }
        qdd[i] = s;
    }
    Solved { qdd, pivot, dmax }
}

/// Everything docs/MODEL.md's "What a run reports" lists at one state, from its frames and q''.
#[derive(Clone, Copy, Debug)]
pub struct Derived<T> {
    /// Centres of mass of motor 1, motor 2, motor 3 and the camera, their inertial velocities
    /// and accelerations.
    pub p: [Vec3<T>; 4],
    pub v: [Vec3<T>; 4],
    pub a: [Vec3<T>; 4],
    pub kinetic: T,
    pub potential: T,
    /// `mc (a_c + g k)`, `m3 (a3 + g k) + F_C` and `m2 (a2 + g k) + F_A2`, inertial.
    pub f_c: Vec3<T>,
    pub f_a2: Vec3<T>,
    pub f_a1: Vec3<T>,
}

/// Positions and velocities of the four centres of mass.
#[inline(always)]
pub fn positions<T: Real>(fr: &Frames<T>) -> ([Vec3<T>; 4], [Vec3<T>; 4]) {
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
    ([p1, p2, p3, pc], [v1, v2, v3, vc])
}

/// The kinetic energy of the bodies' rotation, `w . I w / 2` in body axes.
#[inline(always)]
pub fn rotational_energy<T: Real>(par: &Par<T>, fr: &Frames<T>, inertia: [bool; 3]) -> T {
    let mut e = T::splat(0.0);
    for b in 0..3 {
        if inertia[b] {
            let wb = to_body(&fr.cols[b], &fr.w[b]);
            e += wb.dot(&apply(&par.inertia[b], &wb)) * 0.5;
        }
    }
    e
}

/// The kinetic energy `sum J q'^2 / 2` of the rigid joints' rotors at joint rates `qd`: the
/// armature J on M's diagonal ([`apply_motors`]) is a rotor spinning at q' (zero without
/// motors, which adds an exact 0). A compliant joint's rotor has a state of its own, and its
/// energy is counted with it (`crate::model::control`'s record).
#[inline(always)]
pub fn rotor_energy<T: Real, const N: usize>(mp: &MotorPar<T>, qd: &[T; N]) -> T {
    let mut e = T::splat(0.0);
    for i in 0..3 {
        if !mp.compliant[i] {
            e += mp.armature[i] * qd[i] * qd[i] * 0.5;
        }
    }
    e
}

/// The energy `T + V` (kinetic and potential) at one state with joint rates `qd`: the bodies'
/// and the rigid joints' rotors' ([`rotor_energy`]).
#[inline(always)]
pub fn energy<T: Real, const N: usize>(
    par: &Par<T>,
    fr: &Frames<T>,
    inertia: [bool; 3],
    qd: &[T; N],
) -> (T, T) {
    let (p, v) = positions(fr);
    let mut kinetic = rotational_energy(par, fr, inertia);
    let mut potential = T::splat(0.0);
    for i in 0..4 {
        kinetic += par.m[i] * v[i].norm_squared() * 0.5;
        potential += par.m[i] * par.g * p[i].2;
    }
    kinetic += rotor_energy(&par.motor, qd);
    (kinetic, potential)
}

/// The camera's acceleration `a_c = a_c^0 + J_c q''` (the slide's column is i).
#[inline(always)]
pub fn camera_acceleration<T: Real, const N: usize>(fr: &Frames<T>, qdd: &[T; N]) -> Vec3<T> {
    let mut a = fr.a0[3] + fr.jc[0] * qdd[0] + fr.jc[1] * qdd[1] + fr.jc[2] * qdd[2];
    if N == 4 {
        a.0 += qdd[3];
    }
    a
}

/// All derived outputs at one state.
#[inline(always)]
pub fn derived<T: Real, const N: usize>(
    par: &Par<T>,
    fr: &Frames<T>,
    inertia: [bool; 3],
    qd: &[T; N],
    qdd: &[T; N],
) -> Derived<T> {
    let (p, v) = positions(fr);
    let (kinetic, potential) = energy(par, fr, inertia, qd);
    let zero = T::splat(0.0);
    let slide = if N == 4 { qdd[3] } else { zero };
    let x = Vec3(slide, zero, zero);
    let a = [
        fr.a0[0] + x,
        fr.a0[1] + fr.j2 * qdd[0] + x,
        fr.a0[2] + fr.j3[0] * qdd[0] + fr.j3[1] * qdd[1] + x,
        camera_acceleration(fr, qdd),
    ];
    let gk = Vec3(zero, zero, par.g);
    let f_c = (a[3] + gk) * par.m[3];
    let f_a2 = (a[2] + gk) * par.m[2] + f_c;
    let f_a1 = (a[1] + gk) * par.m[1] + f_a2;
    Derived {
        p,
        v,
        a,
        kinetic,
        potential,
        f_c,
        f_a2,
        f_a1,
    }
}

/// `R^T v` for R with columns `c` (a vector in the frame's own axes).
#[inline(always)]
pub fn in_frame<T: Real>(c: &[Vec3<T>; 3], v: &Vec3<T>) -> Vec3<T> {
    to_body(c, v)
}

/// What the Monte Carlo statistics read at one state.
#[derive(Clone, Copy, Debug, Default)]
pub struct Obs<T> {
    /// Columns of R_C (the first is the camera's optical axis d) and of R_H.
    pub r_c: [Vec3<T>; 3],
    pub r_h: [Vec3<T>; 3],
    /// Inertial angular velocities of the camera and the handle.
    pub w_c: Vec3<T>,
    pub w_h: Vec3<T>,
    /// `mc (a_c + g k)`, inertial.
    pub f_cam: Vec3<T>,
    /// E = T + V (zero unless asked for).
    pub energy: T,
    /// The gimbal-lock index |sin phi|.
    pub lock: T,
    /// The motors ([`observe_motors`]; zero without motors): the torque each delivers, 1 where
    /// its command exceeds its limit (else 0), and the electrical power of those with kt and R.
    pub tau: [T; 3],
    pub saturated: [T; 3],
    pub power: T,
    /// 0 where the motors' outputs are finite, else 1 + the index in
    /// `crate::kernel::outputs::CONTROL_OUTPUTS` of the first that is not (`observe_motors`).
    pub bad: T,
}

/// The statistics' observation at one state whose accelerations `qdd` are known.
#[cfg_attr(not(debug_assertions), inline(always))]
// Not forced inline in debug builds, whose inlined temporaries would overflow the stack.
#[cfg_attr(debug_assertions, inline(never))]
pub fn observe<T: Real, const N: usize>(
    par: &Par<T>,
    fr: &Frames<T>,
    inertia: [bool; 3],
    qd: &[T; N],
    qdd: &[T; N],
    with_energy: bool,
) -> Obs<T> {
    let zero = T::splat(0.0);
    let gk = Vec3(zero, zero, par.g);
    let energy = if with_energy {
        let (k, v) = energy(par, fr, inertia, qd);
        k + v
    } else {
        zero
    };
    Obs {
        r_c: fr.cols[2],
        r_h: fr.base.r,
        w_c: fr.w[2],
        w_h: fr.base.w,
        f_cam: (camera_acceleration(fr, qdd) + gk) * par.m[3],
        energy,
        lock: fr.sin_q[1].abs(),
        tau: [zero; 3],
        saturated: [zero; 3],
        power: zero,
        bad: zero,
    }
}

/// The motors' part of the observation at joint rates `qd` with commands `cmd` (as
/// [`apply_motors`] takes them): per motor the delivered torque `saturate(cmd, limit)`, the
/// saturation flag, and the electrical power `R i^2 + tau qd` (i = tau / kt) summed over the
/// motors that have kt and R (`crate::model::control::motor_output`'s formula, in the same order).
#[inline(always)]
pub fn observe_motors<T: Real, const N: usize>(
    mp: &MotorPar<T>,
    qd: &[T; N],
    cmd: &[T; 3],
    o: &mut Obs<T>,
) {
    let mut power = T::splat(0.0);
    let mut current = [T::splat(0.0); 3];
    let mut each = [T::splat(0.0); 3];
    for i in 0..3 {
        let tau = saturate(cmd[i], mp.limit[i]);
        let (a, lim) = (cmd[i].abs(), mp.limit[i]);
        let mut flag = T::splat(0.0);
        for j in 0..T::LANES {
            if a.lane(j) > lim.lane(j) {
                flag.set_lane(j, 1.0);
            }
        }
        current[i] = tau / mp.kt[i];
        each[i] = mp.electrical[i] * (mp.resistance[i] * current[i] * current[i] + tau * qd[i]);
        power += each[i];
        o.tau[i] = tau;
        o.saturated[i] = flag;
    }
    o.power = power;
    // The one rule of crate::kernel::outputs::CONTROL_OUTPUTS, per lane (a motor without kt and R
    // reports no current or power: its terms are 0 there, as in simulate's record).
    for j in 0..T::LANES {
        let l = |v: &[T; 3]| -> [f64; 3] { std::array::from_fn(|i| v[i].lane(j)) };
        let has = |i: usize| mp.electrical[i].lane(j) != 0.0;
        let p: [f64; 3] = std::array::from_fn(|i| if has(i) { each[i].lane(j) } else { 0.0 });
        let bad =
            crate::kernel::outputs::non_finite_motor_output(&l(cmd), &l(&o.tau), &l(&current), &p);
        o.bad.set_lane(j, bad.map_or(0.0, |k| (k + 1) as f64));
    }
}
