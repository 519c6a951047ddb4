//! MODEL.md's gimbal on eight lanes: the prescribed hand (six channels of sines), the base's
//! angular velocity, angular acceleration and acceleration in the handle's frame H, and the
//! equations of motion `M q'' = f` in the middle body's frame B (where motor 2's axis is x and
//! motor 3's is z), as Newton-Euler projected on the joint Jacobians:
//! `M = sum m Jv^T Jv + Jw^T I Jw`, `f = Q - sum m Jv^T (a0 + g k) + Jw^T (I alpha0 + w x I w)`,
//! with a0, alpha0 the accelerations at q'' = 0 (the base's motion included).

use crate::hand::Drawn;
use crate::lanes::{cross, dot, matv, sincos, vadd, vscale, vsub, F, V};

const Z: F = F::splat(0.0);

/// The parameters (gimbal_rs's names): masses, arm lengths, camera offset `c` (in C), gravity,
/// inertia tensors about each body's centre of mass in its own frame (row-major), damping.
#[derive(Clone, Debug)]
pub struct Params {
    pub m2: f64,
    pub m3: f64,
    pub mc: f64,
    pub l1a: f64,
    pub l1b: f64,
    pub l2a: f64,
    pub l2b: f64,
    pub g: f64,
    pub c: [f64; 3],
    pub i2: [f64; 9],
    pub i3: [f64; 9],
    pub ic: [f64; 9],
    pub damping: [f64; 3],
}

impl Params {
    pub fn has_inertia(&self) -> bool {
        self.i2.iter().chain(&self.i3).chain(&self.ic).any(|x| *x != 0.0)
    }
}

/// The hands of the eight lanes: term k of every lane belongs to channel `chan[k]` (the
/// default hand has the same layout in every sample).
pub struct Hands {
    pub counts: [usize; 6],
    pub amp: Vec<F>,
    pub om: Vec<F>,
    pub ph: Vec<F>,
}

impl Hands {
    pub fn new(counts: [usize; 6]) -> Hands {
        let n: usize = counts.iter().sum();
        Hands {
            counts,
            amp: vec![Z; n],
            om: vec![Z; n],
            ph: vec![Z; n],
        }
    }
    /// Lane `l` takes the hand `d`.
    pub fn load(&mut self, l: usize, d: &Drawn) {
        let mut k = 0;
        for c in 0..6 {
            assert_eq!(d[c].len(), self.counts[c], "a hand of another layout");
            for &(a, w, p) in &d[c] {
                self.amp[k].0[l] = a;
                self.om[k].0[l] = w;
                self.ph[k].0[l] = p;
                k += 1;
            }
        }
    }
}

/// The base at one time, in frame H: angular velocity, angular acceleration, and the
/// acceleration of the handle's origin plus g k; and (sin, cos) of roll, pitch, yaw.
#[derive(Clone, Copy)]
pub struct Base {
    pub w: V,
    pub al: V,
    pub acc: V,
    pub sc: [(F, F); 3],
}

impl Base {
    /// A fixed, level base.
    pub fn still(g: f64) -> Base {
        let one = F::splat(1.0);
        Base {
            w: [Z; 3],
            al: [Z; 3],
            acc: [Z, Z, F::splat(g)],
            sc: [(Z, one); 3],
        }
    }
}

/// The hand's six channels at `t` (value, rate, acceleration each), then the handle's
/// `R_H = R_z(yaw) R_y(pitch) R_x(roll)` motion in H. Out of line: one copy, called once per
/// distinct stage time.
#[inline(never)]
pub fn hand_base(h: &Hands, t: F, g: f64) -> Base {
    let mut ch = [[Z; 3]; 6];
    let mut k = 0;
    for c in 0..6 {
        let (mut v, mut d1, mut d2) = (Z, Z, Z);
        for _ in 0..h.counts[c] {
            let (a, w) = (h.amp[k], h.om[k]);
            let (s, co) = sincos(w * t + h.ph[k]);
            let aw = a * w;
            v += a * s;
            d1 += aw * co;
            d2 -= aw * w * s;
            k += 1;
        }
        ch[c] = [v, d1, d2];
    }
    pose(&ch, g)
}

#[inline(always)]
fn pose(ch: &[[F; 3]; 6], g: f64) -> Base {
    let [r, rd, rdd] = ch[3];
    let [p, pd, pdd] = ch[4];
    let [y, yd, ydd] = ch[5];
    let (sr, cr) = sincos(r);
    let (sp, cp) = sincos(p);
    let (sy, cy) = sincos(y);
    // In the yaw frame Rz(yaw): w = yd z + pd y + rd x_P, x_P = (cp, 0, -sp).
    let w_y = [rd * cp, pd, yd - rd * sp];
    let al_y = [
        rdd * cp - pd * yd - rd * pd * sp,
        pdd + rd * yd * cp,
        ydd - rdd * sp - rd * pd * cp,
    ];
    let (ax, ay) = (ch[0][2], ch[1][2]);
    let acc_y = [cy * ax + sy * ay, cy * ay - sy * ax, ch[2][2] + g];
    // Yaw frame -> H: Rx(roll)^T Ry(pitch)^T.
    let to_h = |v: V| {
        let u = [cp * v[0] - sp * v[2], v[1], sp * v[0] + cp * v[2]];
        [u[0], cr * u[1] + sr * u[2], cr * u[2] - sr * u[1]]
    };
    Base {
        w: to_h(w_y),
        al: to_h(al_y),
        acc: to_h(acc_y),
        sc: [(sr, cr), (sp, cp), (sy, cy)],
    }
}

/// What the statistics read at an accepted state, besides the angles.
#[derive(Clone, Copy)]
pub struct Obs {
    pub f_cam: F,
    pub wc2: F,
    pub wh2: F,
    pub lock: F,
    pub energy: F,
    /// (sin, cos) of rho, phi, psi.
    pub sq: [(F, F); 3],
}

impl Default for Obs {
    fn default() -> Obs {
        Obs {
            f_cam: Z,
            wc2: Z,
            wh2: Z,
            lock: Z,
            energy: Z,
            sq: [(Z, Z); 3],
        }
    }
}

/// M (upper triangle: 00 01 02 11 12 22), f, and what an observation needs.
pub struct Mf {
    pub m: [F; 6],
    pub f: [F; 3],
    pub acam: V,
    pub jc: [V; 3],
    pub wc: V,
    pub wh: V,
    pub potential: F,
    pub sq: [(F, F); 3],
}

/// M and f at `y` (rho, phi, psi, rates) over `base`. MOVING: the base turns (a fixed base's
/// zero rates are left out, not multiplied by zero); INERTIA: some body has a tensor.
#[inline(always)]
pub fn mass_forcing<const MOVING: bool, const INERTIA: bool>(
    p: &Params,
    b: &Base,
    y: &[F; 6],
) -> Mf {
    let (sr, cr) = sincos(y[0]);
    let (sf, cf) = sincos(y[1]);
    let (sp, cp) = sincos(y[2]);
    let (rd, fd, pd) = (y[3], y[4], y[5]);
    let to_a = |v: V| [cr * v[0] + sr * v[1], cr * v[1] - sr * v[0], v[2]];
    let to_b = |v: V| [v[0], cf * v[1] + sf * v[2], cf * v[2] - sf * v[1]];
    let gb = to_b(to_a(b.acc));
    let a1 = [Z, sf, cf];
    // Arm 1 (frame A): angular velocity and acceleration at q'' = 0, in A, then in B.
    let (wa_a, ala_a) = if MOVING {
        let wh = to_a(b.w);
        let alh = to_a(b.al);
        ([wh[0], wh[1], wh[2] + rd], [alh[0] + rd * wh[1], alh[1] - rd * wh[0], alh[2]])
    } else {
        ([Z, Z, rd], [Z; 3])
    };
    let wa = if MOVING { to_b(wa_a) } else { vscale(a1, rd) };
    let wb = [wa[0] + fd, wa[1], wa[2]];
    let wc = [wb[0], wb[1], wb[2] + pd];
    let alb = if MOVING {
        let ala = to_b(ala_a);
        [ala[0], ala[1] + fd * wa[2], ala[2] - fd * wa[1]]
    } else {
        [Z, fd * wa[2], -(fd * wa[1])]
    };
    let alc = [alb[0] + pd * wb[1], alb[1] - pd * wb[0], alb[2]];
    // Lever arms in B: p2 - p1, p3 - p2, pc - p3.
    let r2 = [F::splat(p.l1a), sf * p.l1b, cf * p.l1b];
    let r3 = [F::splat(-p.l2a), Z, F::splat(-p.l2b)];
    let rc = [cp * p.c[0] - sp * p.c[1], sp * p.c[0] + cp * p.c[1], F::splat(p.c[2])];
    let spin = |w: V, r: V| cross(w, cross(w, r));
    let a2 = if MOVING {
        vadd(vadd(gb, cross(to_b(ala_a), r2)), spin(wa, r2))
    } else {
        vadd(gb, spin(wa, r2))
    };
    let a3 = vadd(vadd(a2, cross(alb, r3)), spin(wb, r3));
    let ac = vadd(vadd(a3, cross(alc, rc)), spin(wc, rc));
    // Jacobian columns of the centres of mass: a_k x (p_i - point on axis k).
    let d3 = vadd(r2, r3);
    let dc = vadd(d3, rc);
    let e3c = vadd(r3, rc);
    let j21 = cross(a1, r2);
    let j31 = cross(a1, d3);
    let j32 = [Z, F::splat(p.l2b), Z]; // x_B x r3
    let jc1 = cross(a1, dc);
    let jc2 = [Z, -e3c[2], e3c[1]];
    let jc3 = [-rc[1], rc[0], Z];
    let (m2, m3, mc) = (p.m2, p.m3, p.mc);
    let mut m = [
        dot(j21, j21) * m2 + dot(j31, j31) * m3 + dot(jc1, jc1) * mc,
        dot(j31, j32) * m3 + dot(jc1, jc2) * mc,
        dot(jc1, jc3) * mc,
        dot(j32, j32) * m3 + dot(jc2, jc2) * mc,
        dot(jc2, jc3) * mc,
        dot(jc3, jc3) * mc,
    ];
    let mut f = [
        -(rd * p.damping[0]) - (dot(j21, a2) * m2 + dot(j31, a3) * m3 + dot(jc1, ac) * mc),
        -(fd * p.damping[1]) - (dot(j32, a3) * m3 + dot(jc2, ac) * mc),
        -(pd * p.damping[2]) - dot(jc3, ac) * mc,
    ];
    if INERTIA {
        // Motor 2, in A (its Jacobian is z_A on rho).
        let t2 = vadd(matv(&p.i2, ala_a), cross(wa_a, matv(&p.i2, wa_a)));
        m[0] += F::splat(p.i2[8]);
        f[0] -= t2[2];
        // Motor 3, in B (z_A on rho, x_B on phi).
        let u = matv(&p.i3, a1);
        m[0] += dot(a1, u);
        m[1] += u[0];
        m[3] += F::splat(p.i3[0]);
        let t3 = vadd(matv(&p.i3, alb), cross(wb, matv(&p.i3, wb)));
        f[0] -= dot(a1, t3);
        f[1] -= t3[0];
        // The camera, in C (z_A, x_B, z_C).
        let to_c = |v: V| [cp * v[0] + sp * v[1], cp * v[1] - sp * v[0], v[2]];
        let a1c = [sp * sf, cp * sf, cf];
        let exc = [cp, -sp, Z];
        let ia = matv(&p.ic, a1c);
        let ix = matv(&p.ic, exc);
        m[0] += dot(a1c, ia);
        m[1] += dot(exc, ia);
        m[2] += ia[2];
        m[3] += dot(exc, ix);
        m[4] += ix[2];
        m[5] += F::splat(p.ic[8]);
        let wcc = to_c(wc);
        let tc = vadd(matv(&p.ic, to_c(alc)), cross(wcc, matv(&p.ic, wcc)));
        f[0] -= dot(a1c, tc);
        f[1] -= dot(exc, tc);
        f[2] -= tc[2];
    }
    let potential = dot(gb, vadd(vadd(vscale(r2, F::splat(m2)), vscale(d3, F::splat(m3))), vscale(dc, F::splat(mc))));
    Mf {
        m,
        f,
        acam: ac,
        jc: [jc1, jc2, jc3],
        wc,
        wh: if MOVING { b.w } else { [Z; 3] },
        potential,
        sq: [(sr, cr), (sf, cf), (sp, cp)],
    }
}

/// q'' from M q'' = f (M symmetric positive definite): the adjugate over the determinant.
#[inline(always)]
pub fn solve(m: &[F; 6], f: &[F; 3]) -> [F; 3] {
    let [m00, m01, m02, m11, m12, m22] = *m;
    let c00 = m11 * m22 - m12 * m12;
    let c01 = m02 * m12 - m01 * m22;
    let c02 = m01 * m12 - m02 * m11;
    let c11 = m00 * m22 - m02 * m02;
    let c12 = m01 * m02 - m00 * m12;
    let c22 = m00 * m11 - m01 * m01;
    let inv = 1.0 / (m00 * c00 + m01 * c01 + m02 * c02);
    [
        (c00 * f[0] + c01 * f[1] + c02 * f[2]) * inv,
        (c01 * f[0] + c11 * f[1] + c12 * f[2]) * inv,
        (c02 * f[0] + c12 * f[1] + c22 * f[2]) * inv,
    ]
}

/// The state derivative (q', q''), and with OBS what the statistics need. Out of line: one
/// copy per (base, inertia, observation) case, called by every stage.
#[inline(never)]
pub fn rhs<const MOVING: bool, const INERTIA: bool, const OBS: bool>(
    p: &Params,
    b: &Base,
    y: &[F; 6],
    obs: &mut Obs,
) -> [F; 6] {
    let k = mass_forcing::<MOVING, INERTIA>(p, b, y);
    let qdd = solve(&k.m, &k.f);
    if OBS {
        let mut a = k.acam;
        for j in 0..3 {
            a = vadd(a, vscale(k.jc[j], qdd[j]));
        }
        obs.f_cam = dot(a, a).sqrt() * p.mc;
        obs.wc2 = dot(k.wc, k.wc);
        obs.wh2 = dot(k.wh, k.wh);
        obs.lock = k.sq[1].0.abs();
        obs.sq = k.sq;
        if !MOVING {
            let qd = [y[3], y[4], y[5]];
            let mq = [
                k.m[0] * qd[0] + k.m[1] * qd[1] + k.m[2] * qd[2],
                k.m[1] * qd[0] + k.m[3] * qd[1] + k.m[4] * qd[2],
                k.m[2] * qd[0] + k.m[4] * qd[1] + k.m[5] * qd[2],
            ];
            obs.energy = dot(qd, mq) * 0.5 + k.potential;
        }
    }
    [y[3], y[4], y[5], qdd[0], qdd[1], qdd[2]]
}

/// An orientation by its columns (unit vectors in the world).
pub type Cols = [V; 3];

/// `R R_z(a)`, `R R_y(a)`, `R R_x(a)` on columns, from (sin a, cos a).
#[inline(always)]
fn then_z(r: Cols, (s, c): (F, F)) -> Cols {
    [vadd(vscale(r[0], c), vscale(r[1], s)), vsub(vscale(r[1], c), vscale(r[0], s)), r[2]]
}
#[inline(always)]
fn then_y(r: Cols, (s, c): (F, F)) -> Cols {
    [vsub(vscale(r[0], c), vscale(r[2], s)), r[1], vadd(vscale(r[0], s), vscale(r[2], c))]
}
#[inline(always)]
fn then_x(r: Cols, (s, c): (F, F)) -> Cols {
    [r[0], vadd(vscale(r[1], c), vscale(r[2], s)), vsub(vscale(r[2], c), vscale(r[1], s))]
}

/// R_H = R_z(yaw) R_y(pitch) R_x(roll) and R_C = R_H R_z(rho) R_x(phi) R_z(psi), from the
/// base's and the angles' (sin, cos).
#[inline(always)]
pub fn orientations<const MOVING: bool>(b: &Base, q: &[(F, F); 3]) -> (Cols, Cols) {
    let (o, i) = (F::splat(0.0), F::splat(1.0));
    let eye = [[i, o, o], [o, i, o], [o, o, i]];
    let rh = if MOVING { then_x(then_y(then_z(eye, b.sc[2]), b.sc[1]), b.sc[0]) } else { eye };
    (rh, then_z(then_x(then_z(rh, q[0]), q[1]), q[2]))
}
