//! MODEL.md's gimbal on eight lanes: the prescribed hand (six channels of sines), the base's
//! angular velocity, angular acceleration and acceleration in the handle's frame H, and the
//! equations of motion `M q'' = f` in the middle body's frame B (where motor 2's axis is x and
//! motor 3's is z), as Newton-Euler projected on the joint Jacobians:
//! `M = sum m Jv^T Jv + Jw^T I Jw`, `f = Q - sum m Jv^T (a0 + g k) + Jw^T (I alpha0 + w x I w)`,
//! with a0, alpha0 the accelerations at q'' = 0 (the base's motion included).

use crate::hand::Drawn;
use crate::lanes::{cross, dot, matv, sincos, vadd, vscale, vsub, F, L, V};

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
    /// Each lane's largest angular frequency.
    pub om_max: [f64; L],
    pub amp: Vec<F>,
    pub om: Vec<F>,
    pub ph: Vec<F>,
}

impl Hands {
    pub fn new(counts: [usize; 6]) -> Hands {
        let n: usize = counts.iter().sum();
        Hands {
            counts,
            om_max: [0.0; L],
            amp: vec![Z; n],
            om: vec![Z; n],
            ph: vec![Z; n],
        }
    }
    /// Lane `l` takes the hand `d`.
    pub fn load(&mut self, l: usize, d: &Drawn) {
        let mut k = 0;
        self.om_max[l] = 0.0;
        for c in 0..6 {
            assert_eq!(d[c].len(), self.counts[c], "a hand of another layout");
            for &(a, w, p) in &d[c] {
                self.amp[k].0[l] = a;
                self.om[k].0[l] = w;
                self.ph[k].0[l] = p;
                self.om_max[l] = self.om_max[l].max(w.abs());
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

/// The hand's terms' (sin, cos) at one time, term by term.
#[derive(Clone)]
pub struct Phases {
    pub s: Vec<F>,
    pub c: Vec<F>,
}

impl Phases {
    pub fn new(n: usize) -> Phases {
        Phases {
            s: vec![Z; n],
            c: vec![Z; n],
        }
    }
}

// Each function below sums the terms into the channels as it goes: a loop with a floating-point
// sum across the terms is not vectorised across them (that would take strided gathers and
// scatters, several times slower than the lane-wise arithmetic of each term).

/// The channels (value, rate, acceleration) accumulated from each term's (sin, cos).
#[inline(always)]
fn accumulate(h: &Hands, mut ph: impl FnMut(usize) -> (F, F), g: f64) -> Base {
    let n = h.amp.len();
    let (amp, om) = (&h.amp[..n], &h.om[..n]);
    let mut ch = [[Z; 3]; 6];
    let mut k = 0;
    for c in 0..6 {
        let (mut v, mut d1, mut d2) = (Z, Z, Z);
        for _ in 0..h.counts[c] {
            let (a, w) = (amp[k], om[k]);
            let (s, co) = ph(k);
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

/// The base at `t`, its terms' phases evaluated directly (kept in `out`).
#[inline(never)]
pub fn phases_base(h: &Hands, t: F, out: &mut Phases, g: f64) -> Base {
    let n = h.amp.len();
    let (om, ph) = (&h.om[..n], &h.ph[..n]);
    let (os, oc) = (&mut out.s[..n], &mut out.c[..n]);
    accumulate(
        h,
        |k| {
            let (s, c) = sincos(om[k] * t + ph[k]);
            os[k] = s;
            oc[k] = c;
            (s, c)
        },
        g,
    )
}

/// (sin, cos) of `x` for |x| <= pi/2: the kernel polynomials at x / 2, doubled.
#[inline(always)]
fn offset(x: F) -> (F, F) {
    let (s, c) = crate::lanes::sincos_small(x * 0.5);
    ((s * c) * 2.0, c * c - s * s)
}

#[inline(always)]
fn turn((s0, c0): (F, F), (so, co): (F, F), forward: bool) -> (F, F) {
    if forward {
        (s0 * co + c0 * so, c0 * co - s0 * so)
    } else {
        (s0 * co - c0 * so, c0 * co + s0 * so)
    }
}

/// The base at a stage time `frac * step` after (`FORWARD`) or before the phases `from`: each
/// term turned by its offset `w frac step` (kept in `keep` with KEEP).
#[inline(never)]
pub fn turned_base<const FORWARD: bool, const KEEP: bool>(
    h: &Hands,
    from: &Phases,
    step: F,
    frac: f64,
    keep: &mut Phases,
    g: f64,
) -> Base {
    let n = h.amp.len();
    let om = &h.om[..n];
    let (fs, fc) = (&from.s[..n], &from.c[..n]);
    let (ks, kc) = (&mut keep.s[..n], &mut keep.c[..n]);
    let sf = step * frac;
    accumulate(
        h,
        |k| {
            let o = offset(om[k] * sf);
            if KEEP {
                ks[k] = o.0;
                kc[k] = o.1;
            }
            turn((fs[k], fc[k]), o, FORWARD)
        },
        g,
    )
}

/// The same with offsets computed before (by [`turned_base`]'s `keep`).
#[inline(never)]
pub fn turned_base_by<const FORWARD: bool>(h: &Hands, from: &Phases, off: &Phases, g: f64) -> Base {
    let n = h.amp.len();
    let (fs, fc, os, oc) = (&from.s[..n], &from.c[..n], &off.s[..n], &off.c[..n]);
    accumulate(h, |k| turn((fs[k], fc[k]), (os[k], oc[k]), FORWARD), g)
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
    // Arm 1 (frame A): angular velocity and acceleration at q'' = 0, in A, then in B.
    let (wa_a, ala_a) = if MOVING {
        let wh = to_a(b.w);
        let alh = to_a(b.al);
        ([wh[0], wh[1], wh[2] + rd], [alh[0] + rd * wh[1], alh[1] - rd * wh[0], alh[2]])
    } else {
        ([Z, Z, rd], [Z; 3])
    };
    let wa = if MOVING { to_b(wa_a) } else { [Z, sf * rd, cf * rd] };
    let wb = [wa[0] + fd, wa[1], wa[2]];
    let wc = [wb[0], wb[1], wb[2] + pd];
    let alb = if MOVING {
        let ala = to_b(ala_a);
        [ala[0], ala[1] + fd * wa[2], ala[2] - fd * wa[1]]
    } else {
        [Z, fd * wa[2], -(fd * wa[1])]
    };
    let alc = [alb[0] + pd * wb[1], alb[1] - pd * wb[0], alb[2]];
    // Lever arms in B: p2 - p1 = l1a x_B + l1b z_A, p3 - p2 = (-l2a, 0, -l2b), pc - p3 = rc.
    // Zero components are written out of every product (IEEE 0 * x is not folded away).
    let (l1a, l1b, l2a, l2b) = (p.l1a, p.l1b, p.l2a, p.l2b);
    let r2 = [F::splat(l1a), sf * l1b, cf * l1b];
    let rc = [cp * p.c[0] - sp * p.c[1], sp * p.c[0] + cp * p.c[1], F::splat(p.c[2])];
    // a2 = (a_H + g) + alpha_A x r2 + w_A x (w_A x r2), at q'' = 0.
    let a2 = if MOVING {
        let ala = to_b(ala_a);
        let u = cross(wa, r2);
        vadd(vadd(gb, cross(ala, r2)), cross(wa, u))
    } else {
        // w_A = rd z_A has no x component.
        let u = [wa[1] * r2[2] - wa[2] * r2[1], wa[2] * l1a, -(wa[1] * l1a)];
        [
            gb[0] + (wa[1] * u[2] - wa[2] * u[1]),
            gb[1] + wa[2] * u[0],
            gb[2] - wa[1] * u[0],
        ]
    };
    // v x r3 for r3 = (-l2a, 0, -l2b).
    let x_r3 = |v: V| [-(v[1] * l2b), v[0] * l2b - v[2] * l2a, v[1] * l2a];
    let a3 = vadd(vadd(a2, x_r3(alb)), cross(wb, x_r3(wb)));
    let ac = vadd(vadd(a3, cross(alc, rc)), cross(wc, cross(wc, rc)));
    // Jacobian columns of the centres of mass, a_k x (p_i - a point on axis k), z_A = (0, sf, cf):
    // z_A x r2 = l1a (0, cf, -sf); z_A x r3 = (-sf l2b, -cf l2a, sf l2a); x_B x r3 = (0, l2b, 0).
    let j21 = [cf * l1a, -(sf * l1a)]; // y, z (x = 0)
    let dl = l1a - l2a;
    let j31 = [-(sf * l2b), cf * dl, -(sf * dl)];
    let jc1 = [j31[0] + (sf * rc[2] - cf * rc[1]), j31[1] + cf * rc[0], j31[2] - sf * rc[0]];
    let jc2 = [l2b - rc[2], rc[1]]; // y, z (x = 0)
    let jc3 = [-rc[1], rc[0]]; // x, y (z = 0)
    let (m2, m3, mc) = (p.m2, p.m3, p.mc);
    let mut m = [
        (j21[0] * j21[0] + j21[1] * j21[1]) * m2 + dot(j31, j31) * m3 + dot(jc1, jc1) * mc,
        j31[1] * (l2b * m3) + (jc1[1] * jc2[0] + jc1[2] * jc2[1]) * mc,
        (jc1[0] * jc3[0] + jc1[1] * jc3[1]) * mc,
        F::splat(l2b * l2b * m3) + (jc2[0] * jc2[0] + jc2[1] * jc2[1]) * mc,
        jc2[0] * jc3[1] * mc,
        (jc3[0] * jc3[0] + jc3[1] * jc3[1]) * mc,
    ];
    let mut f = [
        -(rd * p.damping[0])
            - ((j21[0] * a2[1] + j21[1] * a2[2]) * m2 + dot(j31, a3) * m3 + dot(jc1, ac) * mc),
        -(fd * p.damping[1]) - (a3[1] * (l2b * m3) + (jc2[0] * ac[1] + jc2[1] * ac[2]) * mc),
        -(pd * p.damping[2]) - (jc3[0] * ac[0] + jc3[1] * ac[1]) * mc,
    ];
    if INERTIA {
        // Motor 2, in A (its Jacobian is z_A on rho).
        // (On a fixed base w_A = (0, 0, rd) in A, and w_A x I2 w_A has no z component.)
        m[0] += F::splat(p.i2[8]);
        if MOVING {
            let t2 = vadd(matv(&p.i2, ala_a), cross(wa_a, matv(&p.i2, wa_a)));
            f[0] -= t2[2];
        }
        // Motor 3, in B (z_A on rho, x_B on phi).
        let i3 = &p.i3;
        let u = [sf * i3[1] + cf * i3[2], sf * i3[4] + cf * i3[5], sf * i3[7] + cf * i3[8]];
        m[0] += sf * u[1] + cf * u[2];
        m[1] += u[0];
        m[3] += F::splat(p.i3[0]);
        let t3 = vadd(matv(&p.i3, alb), cross(wb, matv(&p.i3, wb)));
        f[0] -= sf * t3[1] + cf * t3[2];
        f[1] -= t3[0];
        // The camera, in C (z_A, x_B, z_C).
        let to_c = |v: V| [cp * v[0] + sp * v[1], cp * v[1] - sp * v[0], v[2]];
        let a1c = [sp * sf, cp * sf, cf];
        // x_B in C is (cp, -sp, 0).
        let ic = &p.ic;
        let ia = matv(ic, a1c);
        let ix = [cp * ic[0] - sp * ic[1], cp * ic[3] - sp * ic[4], cp * ic[6] - sp * ic[7]];
        m[0] += dot(a1c, ia);
        m[1] += cp * ia[0] - sp * ia[1];
        m[2] += ia[2];
        m[3] += cp * ix[0] - sp * ix[1];
        m[4] += ix[2];
        m[5] += F::splat(p.ic[8]);
        let wcc = to_c(wc);
        let tc = vadd(matv(&p.ic, to_c(alc)), cross(wcc, matv(&p.ic, wcc)));
        f[0] -= dot(a1c, tc);
        f[1] -= cp * tc[0] - sp * tc[1];
        f[2] -= tc[2];
    }
    let r3 = [F::splat(-l2a), Z, F::splat(-l2b)];
    let d3 = vadd(r2, r3);
    let dc = vadd(d3, rc);
    let potential = dot(gb, vadd(vadd(vscale(r2, F::splat(m2)), vscale(d3, F::splat(m3))), vscale(dc, F::splat(mc))));
    Mf {
        m,
        f,
        acam: ac,
        jc: [jc1, [Z, jc2[0], jc2[1]], [jc3[0], jc3[1], Z]],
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The phasor's stage times agree with direct evaluation to rounding.
    #[test]
    fn turned_phases_match_direct_evaluation() {
        let mut h = Hands::new(crate::hand::layout());
        for l in 0..L {
            h.load(l, &crate::hand::draw(1, l as u64));
        }
        let t = F([0.0, 0.3, 1.234, 2.5, 3.9, 4.2, 4.75, 4.999]);
        let step = F([1e-4, 0.003, 0.01, 0.02, 0.015, 0.006, 0.0201, 0.001]);
        let (mut start, mut end, mut off) = (Phases::new(27), Phases::new(27), Phases::new(27));
        phases_base(&h, t, &mut start, 9.81);
        phases_base(&h, t + step, &mut end, 9.81);
        let cases: [(f64, Base); 4] = [
            (0.2, turned_base::<true, true>(&h, &start, step, 0.2, &mut off, 9.81)),
            (0.3, turned_base::<true, false>(&h, &start, step, 0.3, &mut Phases::new(27), 9.81)),
            (0.8, turned_base_by::<false>(&h, &end, &off, 9.81)),
            (8.0 / 9.0, turned_base::<false, false>(&h, &end, step, 1.0 / 9.0, &mut Phases::new(27), 9.81)),
        ];
        for (c, b) in cases {
            let d = hand_base(&h, t + step * c, 9.81);
            for k in 0..3 {
                for (x, y) in [(b.w[k], d.w[k]), (b.al[k], d.al[k]), (b.acc[k], d.acc[k])] {
                    for l in 0..L {
                        let scale = y.0[l].abs().max(1e-3);
                        assert!((x.0[l] - y.0[l]).abs() <= 1e-12 * scale, "c {c} lane {l}: {} {}", x.0[l], y.0[l]);
                    }
                }
            }
        }
    }
}
