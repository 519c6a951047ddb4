//! The equations of motion of `W` gimbals at once, one per SIMD lane: the same closed-form
//! mass matrix, forcing vector and adjugate solve as [`crate::model::Model`], written over
//! [`crate::simd::F`] so that each lane carries its own parameters, hand motion, time and state.
//!
//! Covered: the fixed and the prescribed (6-DOF) base, constant joint torques, any inertia
//! tensors. Hand motion is split per channel into an offset, sine terms (evaluated across the
//! lanes with the vector sine) and, for any other profile (a recorded spline), a remainder
//! evaluated per lane. Models outside this set (the force-driven base, time-varying torques)
//! run on the scalar path. The lane equations are checked against `Model` at random states in
//! the tests below and in `tests/montecarlo.rs`.

use crate::base::BaseMode;
use crate::model::Model;
use crate::profile::Profile;
use crate::simd::{sin_cos, F, V, W};

/// One sine term across the lanes: `a sin(w t + p)`, with `a w` and `a w w` kept for the
/// derivatives (in the order the scalar profile multiplies them).
#[derive(Clone, Copy, Debug, Default)]
struct Term {
    a: F,
    w: F,
    p: F,
    aw: F,
    aww: F,
}

/// One motion channel (px, py, pz, roll, pitch, yaw) across the lanes.
#[derive(Clone, Debug, Default)]
struct Channel {
    offset: F,
    /// Padded with zero terms to the longest lane's count (a zero term adds exactly 0).
    terms: Vec<Term>,
    rest: [Option<Profile>; W],
    any_rest: bool,
}

/// A channel profile as offset + sine terms + whatever else it sums (None when nothing).
fn split_channel(
    p: &Profile,
    offset: &mut f64,
    terms: &mut Vec<(f64, f64, f64)>,
    rest: &mut Vec<Profile>,
) {
    match p {
        Profile::Constant(c) => *offset += c,
        Profile::SumOfSines {
            offset: o,
            terms: t,
        } => {
            *offset += o;
            terms.extend_from_slice(t);
        }
        Profile::Sum(ps) => {
            for q in ps {
                split_channel(q, offset, terms, rest);
            }
        }
        other => rest.push(other.clone()),
    }
}

/// The base's pose, rates and accelerations across the lanes (columns of R_H).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Pose {
    pub p: V,
    pub v: V,
    pub a: V,
    pub r: [V; 3],
    pub w: V,
    pub alpha: V,
}

/// What the Monte Carlo statistics read at one state (see `montecarlo::Obs`), across lanes.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Obs {
    /// Columns of R_C (the first is the camera's optical axis d).
    pub r_c: [V; 3],
    pub r_h: [V; 3],
    pub w_c: V,
    pub w_h: V,
    /// mc (a_c + g k), inertial.
    pub f_cam: V,
    pub energy: F,
    /// |sin phi|.
    pub lock: F,
}

/// `W` models side by side.
#[derive(Clone, Debug, Default)]
pub(crate) struct LaneModel {
    m1: F,
    m2: F,
    m3: F,
    mc: F,
    l1a: F,
    l1b: F,
    l2a: F,
    l2b: F,
    cam: V,
    g: F,
    h0: F,
    /// Body inertias (xx, yy, zz, xy, xz, yz) of motor 2, motor 3 and the camera.
    inertia: [[F; 6]; 3],
    damping: [F; 3],
    torque: [F; 3],
    channels: [Channel; 6],
    moving: [bool; W],
    has_inertia: [[bool; 3]; W],
    /// Pose of each lane's base when it does not move (all channels constant).
    still: Pose,
    /// Over the lanes in use: does any base move, does any body `b` have inertia.
    any_moving: bool,
    any_inertia: [bool; 3],
}

/// Can the lanes run this model? (Force-driven bases and time-varying torques cannot.)
pub(crate) fn supports(model: &Model) -> bool {
    !matches!(model.base, BaseMode::ForceDriven { .. })
        && model.ncoords() == 3
        && model
            .torques
            .iter()
            .all(|p| matches!(p, Profile::Constant(_)))
}

/// `R^T v` for R with columns `c`.
#[inline(always)]
fn to_body(c: &[V; 3], v: &V) -> V {
    V(c[0].dot(v), c[1].dot(v), c[2].dot(v))
}

/// A symmetric inertia (xx, yy, zz, xy, xz, yz) times `v`.
#[inline(always)]
fn apply(i: &[F; 6], v: &V) -> V {
    let [ixx, iyy, izz, ixy, ixz, iyz] = *i;
    V(
        ixx * v.0 + ixy * v.1 + ixz * v.2,
        ixy * v.0 + iyy * v.1 + iyz * v.2,
        ixz * v.0 + iyz * v.1 + izz * v.2,
    )
}

/// m (v^2 / 2 + g z) of a point mass.
#[inline(always)]
fn point_energy(m: F, v: &V, p: &V, g: F) -> F {
    m * (0.5 * v.norm_squared() + g * p.2)
}

#[inline(always)]
fn set(f: &mut F, j: usize, x: f64) {
    f.0[j] = x;
}

impl LaneModel {
    /// Put `model` in lane `j` (which must be `supports`ed).
    pub(crate) fn load(&mut self, j: usize, model: &Model) {
        let p = &model.params;
        for (f, x) in [
            (&mut self.m1, p.m1),
            (&mut self.m2, p.m2),
            (&mut self.m3, p.m3),
            (&mut self.mc, p.mc),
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
            set(f, j, x);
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
                set(&mut self.inertia[b][k], j, x);
            }
            self.has_inertia[j][b] = m.iter().any(|x| *x != 0.0);
        }
        for k in 0..3 {
            set(&mut self.damping[k], j, p.damping[k]);
            let tau = match model.torques[k] {
                Profile::Constant(c) => c,
                _ => unreachable!("lane models have constant torques (see `supports`)"),
            };
            set(&mut self.torque[k], j, tau);
        }
        // Every base as six channels: the fixed tilt theta is a constant pitch.
        let fixed;
        let chans: &[Profile; 6] = match &model.base {
            BaseMode::Prescribed { channels } => channels,
            BaseMode::Fixed { theta } => {
                fixed = [
                    Profile::Constant(0.0),
                    Profile::Constant(0.0),
                    Profile::Constant(0.0),
                    Profile::Constant(0.0),
                    Profile::Constant(*theta),
                    Profile::Constant(0.0),
                ];
                &fixed
            }
            BaseMode::ForceDriven { .. } => unreachable!("see `supports`"),
        };
        let mut moving = false;
        for (c, prof) in chans.iter().enumerate() {
            let (mut offset, mut terms, mut rest) = (0.0, Vec::new(), Vec::new());
            split_channel(prof, &mut offset, &mut terms, &mut rest);
            moving |= !terms.is_empty() || !rest.is_empty();
            let ch = &mut self.channels[c];
            set(&mut ch.offset, j, offset);
            if ch.terms.len() < terms.len() {
                ch.terms.resize(terms.len(), Term::default());
            }
            for (k, slot) in ch.terms.iter_mut().enumerate() {
                let (a, w, ph) = terms.get(k).copied().unwrap_or((0.0, 0.0, 0.0));
                set(&mut slot.a, j, a);
                set(&mut slot.w, j, w);
                set(&mut slot.p, j, ph);
                set(&mut slot.aw, j, a * w);
                set(&mut slot.aww, j, a * w * w);
            }
            ch.rest[j] = match rest.len() {
                0 => None,
                1 => rest.pop(),
                _ => Some(Profile::Sum(rest)),
            };
        }
        self.moving[j] = moving;
        // The pose of a still base, by the same arithmetic as a moving one (it is constant).
        let pose = self.pose_dynamic(F::zero());
        let copy = |dst: &mut V, src: &V| {
            dst.0 .0[j] = src.0 .0[j];
            dst.1 .0[j] = src.1 .0[j];
            dst.2 .0[j] = src.2 .0[j];
        };
        copy(&mut self.still.p, &pose.p);
        for k in 0..3 {
            copy(&mut self.still.r[k], &pose.r[k]);
        }
    }

    /// Recompute the batch flags over the lanes in use.
    pub(crate) fn refresh(&mut self, active: &[bool; W]) {
        self.any_moving = (0..W).any(|j| active[j] && self.moving[j]);
        self.any_inertia =
            std::array::from_fn(|b| (0..W).any(|j| active[j] && self.has_inertia[j][b]));
        for ch in self.channels.iter_mut() {
            ch.any_rest = (0..W).any(|j| active[j] && ch.rest[j].is_some());
        }
    }

    /// True when the base moves in any lane in use.
    pub(crate) fn moving(&self) -> bool {
        self.any_moving
    }

    /// True when lane `j`'s base stands still (its energy is then a conserved quantity).
    pub(crate) fn still(&self, j: usize) -> bool {
        !self.moving[j]
    }

    /// Channel values, rates and accelerations at the lanes' times.
    #[inline(always)]
    fn channels_at(&self, t: F) -> [(F, F, F); 6] {
        let mut out = [(F::zero(), F::zero(), F::zero()); 6];
        for (ch, o) in self.channels.iter().zip(out.iter_mut()) {
            let (mut v, mut d1, mut d2) = (ch.offset, F::zero(), F::zero());
            for term in &ch.terms {
                let (s, co) = sin_cos(term.w * t + term.p);
                v += term.a * s;
                d1 += term.aw * co;
                d2 -= term.aww * s;
            }
            if ch.any_rest {
                for j in 0..W {
                    if let Some(p) = &ch.rest[j] {
                        let (a, b, c) = p.eval(t.0[j]);
                        v.0[j] += a;
                        d1.0[j] += b;
                        d2.0[j] += c;
                    }
                }
            }
            *o = (v, d1, d2);
        }
        out
    }

    /// MODEL.md's 6-DOF pose, `R_H = Rz(yaw) Ry(pitch) Rx(roll)` (as `BasePose::six_dof`).
    #[inline(always)]
    fn pose_dynamic(&self, t: F) -> Pose {
        let [px, py, pz, roll, pitch, yaw] = self.channels_at(t);
        let (sr, cr) = sin_cos(roll.0);
        let (sp, cp) = sin_cos(pitch.0);
        let (sy, cy) = sin_cos(yaw.0);
        let zero = F::zero();
        // Columns of Rz Ry, then R = (Rz Ry) Rx mixes the last two.
        let rzy0 = V(cy * cp, sy * cp, -sp);
        let rzy1 = V(-sy, cy, zero);
        let rzy2 = V(cy * sp, sy * sp, cp);
        let r = [rzy0, rzy1 * cr + rzy2 * sr, rzy2 * cr - rzy1 * sr];
        // w = yaw' k + pitch' (Rz j) + roll' (Rz Ry i).
        let a1 = V(zero, zero, F::splat(1.0));
        let (a2, a3) = (rzy1, rzy0);
        let w12 = a1 * yaw.1 + a2 * pitch.1;
        let w = w12 + a3 * roll.1;
        let alpha = a1 * yaw.2
            + a2 * pitch.2
            + a3 * roll.2
            + (a1 * yaw.1).cross(&a2) * pitch.1
            + w12.cross(&a3) * roll.1;
        Pose {
            p: V(px.0, py.0, self.h0 + pz.0),
            v: V(px.1, py.1, pz.1),
            a: V(px.2, py.2, pz.2),
            r,
            w,
            alpha,
        }
    }

    /// The base at the lanes' times.
    #[inline(always)]
    fn pose(&self, t: F) -> Pose {
        if self.any_moving {
            self.pose_dynamic(t)
        } else {
            self.still
        }
    }

    /// `y' = (q', q'')` at (t, y) in every lane, and the lanes whose mass matrix is singular.
    /// With `OBS`, also what the statistics read at that state.
    #[inline(always)]
    pub(crate) fn rhs<const OBS: bool>(
        &self,
        t: F,
        y: &[F; 6],
        obs: &mut Obs,
    ) -> ([F; 6], [bool; W]) {
        let base = self.pose(t);
        let moving = self.any_moving;
        let [xh, yh, zh] = base.r;
        let (qd0, qd1, qd2) = (y[3], y[4], y[5]);
        let (s0, c0) = sin_cos(y[0]);
        let (s1_, c1) = sin_cos(y[1]);
        let (s2_, c2) = sin_cos(y[2]);
        let xa = xh * c0 + yh * s0;
        let ya = yh * c0 - xh * s0;
        let za = zh;
        let yb = ya * c1 + za * s1_;
        let zb = za * c1 - ya * s1_;
        let xb = xa;
        let xc = xb * c2 + yb * s2_;
        let yc = yb * c2 - xb * s2_;
        let zc = zb;
        let u = [zh, xa, zb];
        let (w_a, al_a) = if moving {
            (base.w + u[0] * qd0, base.alpha + base.w.cross(&u[0]) * qd0)
        } else {
            (u[0] * qd0, V::zero())
        };
        let w_b = w_a + u[1] * qd1;
        let w_c = w_b + u[2] * qd2;
        let al_b = al_a + w_a.cross(&u[1]) * qd1;
        let al_c = al_b + w_b.cross(&u[2]) * qd2;
        let s1 = xa * self.l1a + za * self.l1b;
        let s2 = -(xb * self.l2a + zb * self.l2b);
        let s3 = xc * self.cam.0 + yc * self.cam.1 + zc * self.cam.2;
        let a2 = if moving {
            base.a + al_a.cross(&s1) + w_a.cross(&w_a.cross(&s1))
        } else {
            w_a.cross(&w_a.cross(&s1))
        };
        let a3 = a2 + al_b.cross(&s2) + w_b.cross(&w_b.cross(&s2));
        let ac = a3 + al_c.cross(&s3) + w_c.cross(&w_c.cross(&s3));
        let s23 = s2 + s3;
        let j2 = u[0].cross(&s1);
        let (j30, j31) = (u[0].cross(&(s1 + s2)), u[1].cross(&s2));
        let (jc0, jc1, jc2) = (u[0].cross(&(s1 + s23)), u[1].cross(&s23), u[2].cross(&s3));

        let gk = V(F::zero(), F::zero(), self.g);
        let (m2, m3, mc) = (self.m2, self.m3, self.mc);
        let l2 = (a2 + gk) * m2;
        let l3 = (a3 + gk) * m3;
        let lc = (ac + gk) * mc;
        let mut m00 = m2 * j2.dot(&j2) + m3 * j30.dot(&j30) + mc * jc0.dot(&jc0);
        let mut m10 = m3 * j31.dot(&j30) + mc * jc1.dot(&jc0);
        let mut m20 = mc * jc2.dot(&jc0);
        let mut m11 = m3 * j31.dot(&j31) + mc * jc1.dot(&jc1);
        let mut m21 = mc * jc2.dot(&jc1);
        let mut m22 = mc * jc2.dot(&jc2);
        let mut f = [
            -(j2.dot(&l2) + j30.dot(&l3) + jc0.dot(&lc)),
            -(j31.dot(&l3) + jc1.dot(&lc)),
            -jc2.dot(&lc),
        ];
        let cols = [[xa, ya, za], [xb, yb, zb], [xc, yc, zc]];
        let ws = [w_a, w_b, w_c];
        let als = [al_a, al_b, al_c];
        let mut rot_ke = F::zero();
        for b in 0..3 {
            if !self.any_inertia[b] {
                continue;
            }
            // In body axes: R^T v, the inertia applied there, and R^T (a x b) = R^T a x R^T b.
            let c = &cols[b];
            let ii = &self.inertia[b];
            let wb = to_body(c, &ws[b]);
            let iwb = apply(ii, &wb);
            if OBS {
                rot_ke += 0.5 * wb.dot(&iwb);
            }
            let load = apply(ii, &to_body(c, &als[b])) + wb.cross(&iwb);
            let ub = [to_body(c, &u[0]), to_body(c, &u[1]), to_body(c, &u[2])];
            for i in 0..=b {
                f[i] -= ub[i].dot(&load);
                let iu = apply(ii, &ub[i]);
                match i {
                    0 => m00 += iu.dot(&ub[0]),
                    1 => {
                        m10 += iu.dot(&ub[0]);
                        m11 += iu.dot(&ub[1]);
                    }
                    _ => {
                        m20 += iu.dot(&ub[0]);
                        m21 += iu.dot(&ub[1]);
                        m22 += iu.dot(&ub[2]);
                    }
                }
            }
        }
        for i in 0..3 {
            f[i] = f[i] - self.damping[i] * y[3 + i] + self.torque[i];
        }
        // q'' by the adjugate, with `Model::solve3`'s singularity test per lane.
        let (a, b, c, d, e, g) = (m00, m10, m20, m11, m21, m22);
        let dmax = a.abs().gt_max(d.abs()).gt_max(g.abs());
        let tol = dmax * crate::model::SINGULAR_RTOL;
        let (k00, k01, k02) = (d * g - e * e, c * e - b * g, b * e - c * d);
        let (k11, k12, k22) = (a * g - c * c, b * c - a * e, a * d - b * b);
        let det = a * k00 + b * k01 + c * k02;
        let mut singular = [false; W];
        for j in 0..W {
            singular[j] = !(a.0[j] > tol.0[j])
                || !(k22.0[j] > tol.0[j] * a.0[j])
                || !(det.0[j] > tol.0[j] * k22.0[j]);
        }
        let inv = 1.0 / det;
        let qdd = [
            (k00 * f[0] + k01 * f[1] + k02 * f[2]) * inv,
            (k01 * f[0] + k11 * f[1] + k12 * f[2]) * inv,
            (k02 * f[0] + k12 * f[1] + k22 * f[2]) * inv,
        ];
        if OBS {
            let acc_c = ac + jc0 * qdd[0] + jc1 * qdd[1] + jc2 * qdd[2];
            // E = T + V (only read for still bases, where it is what a release converts).
            let p1 = base.p;
            let p2 = p1 + s1;
            let p3 = p2 + s2;
            let pc = p3 + s3;
            let v1 = base.v;
            let v2 = v1 + w_a.cross(&s1);
            let v3 = v2 + w_b.cross(&s2);
            let vc = v3 + w_c.cross(&s3);
            let g = self.g;
            *obs = Obs {
                r_c: [xc, yc, zc],
                r_h: base.r,
                w_c,
                w_h: base.w,
                f_cam: (acc_c + gk) * mc,
                energy: point_energy(self.m1, &v1, &p1, g)
                    + point_energy(m2, &v2, &p2, g)
                    + point_energy(m3, &v3, &p3, g)
                    + point_energy(mc, &vc, &pc, g)
                    + rot_ke,
                lock: s1_.abs(),
            };
        }
        ([qd0, qd1, qd2, qdd[0], qdd[1], qdd[2]], singular)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{box_inertia, Params};
    use nalgebra::{SVector, Vector3};

    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Lanes of different models (fixed, moving, with and without inertia, a recorded spline
    /// under the sines) against the scalar `Model` at random states.
    #[test]
    fn lanes_match_the_scalar_model_at_random_states() {
        let mut st = 12345u64;
        let mut lm = LaneModel::default();
        let mut models = Vec::new();
        for j in 0..W {
            let mut p = if j % 2 == 0 {
                Params::default()
            } else {
                Params::balanced()
            };
            p.l1a *= 0.8 + 0.4 * lcg(&mut st);
            p.mc *= 0.8 + 0.4 * lcg(&mut st);
            p.damping = Vector3::new(0.01, 0.02, 0.03) * lcg(&mut st);
            if j == 2 {
                p.ic = box_inertia(p.mc, 0.1, 0.07, 0.08);
            }
            let base = if j % 3 == 0 {
                BaseMode::Fixed {
                    theta: 0.3 * lcg(&mut st),
                }
            } else {
                let spline = crate::profile::CubicSpline::natural(
                    &[0.0, 0.5, 1.0, 2.0],
                    &[0.0, 0.01, -0.02, 0.005],
                )
                .unwrap();
                let ch: [Profile; 6] = std::array::from_fn(|c| {
                    let terms = (0..(1 + (c + j) % 3))
                        .map(|_| (0.05 * lcg(&mut st), 20.0 * lcg(&mut st), 6.0 * lcg(&mut st)))
                        .collect();
                    let sines = Profile::SumOfSines {
                        offset: 0.01 * c as f64,
                        terms,
                    };
                    if c == 1 && j == 4 {
                        Profile::Sum(vec![Profile::Spline(spline.clone()), sines])
                    } else {
                        sines
                    }
                });
                BaseMode::Prescribed {
                    channels: Box::new(ch),
                }
            };
            let torques = [
                Profile::Constant(0.1 * j as f64),
                Profile::Constant(0.0),
                Profile::Constant(-0.05),
            ];
            let m = Model::new(p, base, Some(torques)).unwrap();
            assert!(supports(&m));
            lm.load(j, &m);
            models.push(m);
        }
        lm.refresh(&[true; W]);
        for _ in 0..200 {
            let mut t = F::zero();
            let mut y = [F::zero(); 6];
            for j in 0..W {
                t.0[j] = 2.0 * lcg(&mut st);
                for k in 0..6 {
                    y[k].0[j] = (if k < 3 { 6.0 } else { 4.0 }) * (lcg(&mut st) - 0.5);
                }
            }
            let mut obs = Obs::default();
            let (dy, sing) = lm.rhs::<true>(t, &y, &mut obs);
            for j in 0..W {
                let q = SVector::<f64, 3>::new(y[0].0[j], y[1].0[j], y[2].0[j]);
                let qd = SVector::<f64, 3>::new(y[3].0[j], y[4].0[j], y[5].0[j]);
                let want = models[j].accel(t.0[j], &q, &qd).unwrap();
                assert!(!sing[j]);
                let out = models[j].outputs(t.0[j], &q, &qd, &want);
                let scale = want.amax().max(1.0);
                for k in 0..3 {
                    let got = dy[3 + k].0[j];
                    assert!(
                        (got - want[k]).abs() < 1e-9 * scale,
                        "lane {j}: q''[{k}] {got} vs {}",
                        want[k]
                    );
                }
                let fc = out.r_c * out.f_cam;
                let d = obs.r_c[0].lane(j);
                for k in 0..3 {
                    assert!((obs.f_cam.lane(j)[k] - fc[k]).abs() < 1e-9 * fc.norm().max(1.0));
                    assert!((d[k] - out.d[k]).abs() < 1e-13);
                    assert!((obs.w_c.lane(j)[k] - out.w[2][k]).abs() < 1e-12);
                }
                if models[j].base.is_stationary() {
                    let e = out.kinetic + out.potential;
                    assert!((obs.energy.0[j] - e).abs() < 1e-12 * e.abs().max(1.0));
                }
            }
        }
    }
}
