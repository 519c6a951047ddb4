//! The model layer: what the kernel's equations ([`crate::kernel::equations`]) are evaluated
//! for. Its parts: the parameters ([`params`]), profiles of time ([`profile`]) and their values
//! over the lanes ([`motion`]), the base modes ([`base`]), the static equilibrium ([`equilibrium`]); and here the single-run [`Model`]: a
//! model's parameters, base motion and torques, q'' with the singularity test that names the
//! coordinate without inertia, and the derived outputs of docs/MODEL.md as nalgebra values.
//!
//! The equations themselves are written once, over [`crate::kernel::Real`], and shared with the
//! Monte Carlo lanes; this file only evaluates them for one sample (`f64`).

pub mod base;
pub mod control;
pub mod equilibrium;
pub mod motion;
pub mod params;
pub mod profile;

use crate::error::{CoreError, Result};
use crate::kernel::equations::{self as eq, Frames, Loads, Par, Pose};
use crate::kernel::Vec3;
use crate::model::base::{BaseMode, BasePose};
use crate::model::control::Control;
use crate::model::motion::{Hand, Motion};
use crate::model::params::Params;
use crate::model::profile::Profile;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use std::sync::Arc;

pub use crate::kernel::equations::SINGULAR_RTOL;

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// Names of the generalized coordinates, in order.
pub const COORDS: [&str; 4] = ["rho", "phi", "psi", "x"];

/// The states a model with some compliant joint adds to the ODE: the three rotor angles theta
/// and their rates theta' (a rigid joint's pair held equal to its link's).
pub const ROTOR_STATES: usize = 6;

/// The rotors' state `[theta (3), theta' (3)]` of a model with compliant joints.
pub type Rotor = [f64; ROTOR_STATES];

/// The rotors at the links (`theta = q`, `theta' = q'`: every spring unloaded).
#[inline(always)]
pub fn rotor_at_links(q: &[f64], qd: &[f64]) -> Rotor {
    [q[0], q[1], q[2], qd[0], qd[1], qd[2]]
}

/// Parameters, base mode and joint torques: everything the right-hand side needs.
#[derive(Debug, Clone)]
pub struct Model {
    pub params: Params,
    pub base: BaseMode,
    /// Joint torques on (rho, phi, psi), N m.
    pub torques: [Profile; 3],
    /// Motors and controller ([`Model::with_control`]); None: the motors are off.
    pub control: Option<Arc<Control>>,
    eval: Eval,
}

/// The model as the kernel reads it (built once in [`Model::new`]).
#[derive(Debug, Clone)]
struct Eval {
    par: Par<f64>,
    inertia: [bool; 3],
    /// The base's channels (px, py, pz, roll, pitch, yaw); a tilt theta is the pitch.
    channels: Box<Hand>,
    /// The pose of a base that does not move.
    still: Pose<f64>,
    moving: bool,
    torques: [Motion<f64>; 3],
    has_torque: bool,
    /// Some joint has a motor (its armature, friction and limit enter M and f).
    motors: bool,
    /// The force on the slide (force-driven mode).
    force: Motion<f64>,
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

/// Everything docs/MODEL.md's "What a run reports" lists, at one state.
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

/// The singular-mass-matrix error for coordinate `j` with pivot `pivot` (M's largest diagonal
/// entry `dmax`). A pivot that is not finite is no singularity: M's entries are too large for
/// double precision (their products in the factorisation overflow), and it says so.
#[cold]
pub(crate) fn singular_error(j: usize, t: f64, pivot: f64, dmax: f64) -> CoreError {
    if !pivot.is_finite() || !dmax.is_finite() {
        return CoreError::non_finite("the mass matrix M's factorisation", t);
    }
    CoreError::SingularMassMatrix {
        coordinate: COORDS[j],
        t,
        pivot,
        relative: if dmax > 0.0 { pivot / dmax } else { 0.0 },
        fix: fix_for(j),
    }
}

/// A base mode's six channels (px, py, pz, roll, pitch, yaw) as profiles.
pub(crate) fn base_channels(base: &BaseMode) -> [Profile; 6] {
    let tilt = |theta: Profile| {
        let mut ch: [Profile; 6] = Default::default();
        ch[4] = theta;
        ch
    };
    match base {
        BaseMode::Fixed { theta } => tilt(Profile::Constant(*theta)),
        BaseMode::ForceDriven { theta, .. } => tilt(theta.clone()),
        BaseMode::Prescribed { channels } => (**channels).clone(),
    }
}

fn v3(v: &Vec3<f64>) -> V3 {
    v.to_na()
}

fn m3(c: &[Vec3<f64>; 3]) -> M3 {
    Vec3::columns_na(c)
}

#[inline]
fn col<const N: usize>(m: &mut SMatrix<f64, 3, N>, k: usize, v: &Vec3<f64>) {
    m[(0, k)] = v.0;
    m[(1, k)] = v.1;
    m[(2, k)] = v.2;
}

#[inline(always)]
fn arr<const N: usize>(v: &SVector<f64, N>) -> [f64; N] {
    std::array::from_fn(|i| v[i])
}

/// How deep an evaluation goes through a run's one-state cache ([`EomCache`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Keep {
    /// Not at all: no later evaluation reads this state or its time.
    Nothing,
    /// The hand's pose at t (read from the cache when it holds t, else kept there): the
    /// evaluations at a step's end time share it.
    Pose,
    /// The frames and the motor-free M and f (read from the cache when it holds the state,
    /// else kept there): a restart, or a sample, reads the same state again.
    State,
}

/// One evaluation of the right-hand side kept for a later one: the frames and the motor-free M
/// and f at the bits of `(t, q, qd)`, and the hand's pose at the bits of `t`. A sampled
/// controller's restart evaluates q'' afresh at the state where the last step ended (only the
/// command jumped), and its sample reads the same frames; Dormand-Prince's last two stages
/// share their time. Only the evaluations that a later one repeats go through it ([`Keep`]).
#[derive(Clone, Debug)]
pub(crate) struct EomCache<const N: usize> {
    key: Option<(u64, [u64; 8], bool)>,
    fr: Option<Frames<f64>>,
    eom: eq::Eom<f64, N>,
    pose_t: Option<u64>,
    pose: Pose<f64>,
}

impl<const N: usize> EomCache<N> {
    pub(crate) fn new() -> Self {
        EomCache {
            key: None,
            fr: None,
            eom: eq::Eom::zero(),
            pose_t: None,
            pose: Pose::default(),
        }
    }

    #[inline(always)]
    fn key(
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        motored: bool,
    ) -> (u64, [u64; 8], bool) {
        let mut y = [0u64; 8];
        for i in 0..N {
            y[i] = q[i].to_bits();
            y[N + i] = qd[i].to_bits();
        }
        (t.to_bits(), y, motored)
    }

    /// The frames of the state last filled ([`Model::fill`]).
    #[inline(always)]
    pub(crate) fn frames(&self) -> &Frames<f64> {
        self.fr.as_ref().expect("a filled cache")
    }
}

impl Model {
    pub fn new(params: Params, base: BaseMode, torques: Option<[Profile; 3]>) -> Result<Self> {
        params.validate()?;
        base.validate()?;
        let torques = torques.unwrap_or_default();
        let mut par = Par::default();
        par.load(0, &params);
        let chans = base_channels(&base);
        let channels = Box::new(Hand::new(&chans));
        let moving = !base.is_stationary();
        // A base that does not move has one pose for all time: evaluate it once.
        let still = eq::six_dof(par.h0, &channels.eval(0.0));
        let force = match &base {
            BaseMode::ForceDriven { force, .. } => Motion::new(force),
            _ => Motion::default(),
        };
        let eval = Eval {
            par,
            inertia: params.has_inertia(),
            channels,
            still,
            moving,
            has_torque: torques.iter().any(|p| *p != Profile::Constant(0.0)),
            torques: std::array::from_fn(|i| Motion::new(&torques[i])),
            motors: false,
            force,
        };
        Ok(Model {
            params,
            base,
            torques,
            control: None,
            eval,
        })
    }

    /// This model with motors on its joints and, optionally, a controller commanding them.
    pub fn with_control(mut self, control: Control) -> Result<Self> {
        control.validate(&self.base)?;
        crate::model::control::load_motors(&mut self.eval.par.motor, 0, &control.motors);
        self.eval.motors = control.motors.iter().any(|m| m.is_some());
        self.control = Some(Arc::new(control));
        Ok(self)
    }

    /// Some joint has a motor.
    pub fn has_motors(&self) -> bool {
        self.eval.motors
    }

    /// Some joint's motor is compliant: the rotors are states of the ODE ([`ROTOR_STATES`]).
    #[inline(always)]
    pub fn compliant(&self) -> bool {
        self.eval.par.motor.compliant.iter().any(|c| *c)
    }

    /// Joint `i`'s motor is compliant.
    #[inline(always)]
    pub fn joint_compliant(&self, i: usize) -> bool {
        self.eval.par.motor.compliant[i]
    }

    /// The states the rotors add to the ODE (none without a compliant joint).
    pub fn rotor_states(&self) -> usize {
        if self.compliant() {
            ROTOR_STATES
        } else {
            0
        }
    }

    /// What the encoders read at the link state `(q, qd)` (3 or 4 coordinates) with the rotors
    /// at `rotor` (None: at the links): each joint's link, or its rotor where the motor's
    /// encoder reads the rotor; the slide x as it is.
    #[inline(always)]
    pub(crate) fn encoders(
        &self,
        q: &[f64],
        qd: &[f64],
        rotor: Option<&Rotor>,
    ) -> ([f64; 4], [f64; 4]) {
        let (mut qe, mut qde) = ([0.0; 4], [0.0; 4]);
        qe[..q.len()].copy_from_slice(q);
        qde[..qd.len()].copy_from_slice(qd);
        if let Some(r) = rotor {
            for i in 0..3 {
                if self.eval.par.motor.rotor_encoder[i] {
                    qe[i] = r[i];
                    qde[i] = r[3 + i];
                }
            }
        }
        (qe, qde)
    }

    /// The joint torques of the `torques` profiles at t (a motor's open-loop command).
    #[inline(always)]
    pub(crate) fn profile_torques(&self, t: f64) -> [f64; 3] {
        self.loads(t).torque
    }

    /// Whether the handle moves (turns or accelerates) at all.
    pub(crate) fn base_moves(&self) -> bool {
        self.eval.moving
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
        // A sampled controller's command jumps at every sample instant.
        if let Some(c) = &self.control {
            c.sample_instants(a, b, &mut out);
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

    /// The handle's pose at t (without the slide x), as the kernel reads it.
    #[inline(always)]
    pub(crate) fn pose(&self, t: f64) -> Pose<f64> {
        let e = &self.eval;
        if e.moving {
            eq::six_dof(e.par.h0, &e.channels.eval(t))
        } else {
            e.still
        }
    }

    /// The handle's prescribed pose at t (without the slide x).
    pub fn base_pose(&self, t: f64) -> BasePose {
        BasePose::of(&self.pose(t))
    }

    /// The kernel's parameters and inertia flags of this model.
    pub(crate) fn kernel_par(&self) -> (&Par<f64>, [bool; 3]) {
        (&self.eval.par, self.eval.inertia)
    }

    fn check_dim<const N: usize>(&self) {
        debug_assert_eq!(
            N,
            self.ncoords(),
            "state dimension does not match the base mode"
        );
    }

    /// The kernel's frames at (q, q', t).
    #[inline(always)]
    pub(crate) fn frames<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> Frames<f64> {
        self.check_dim::<N>();
        self.frames_of(t, q.as_slice(), qd.as_slice())
    }

    /// The kernel's frames at a state given as slices (3 or 4 coordinates; the joints' part
    /// when longer): the handle's pose moved by the slide x in the force-driven mode.
    #[inline(always)]
    pub(crate) fn frames_of(&self, t: f64, q: &[f64], qd: &[f64]) -> Frames<f64> {
        self.frames_on(self.pose(t), q, qd)
    }

    /// [`Model::frames_of`] on the handle's pose at t, `pose`.
    #[inline(always)]
    fn frames_on(&self, mut base: Pose<f64>, q: &[f64], qd: &[f64]) -> Frames<f64> {
        if q.len() == 4 && self.ncoords() == 4 {
            base.p.0 += q[3];
            base.v.0 += qd[3];
        }
        eq::frames(
            &self.eval.par,
            base,
            self.eval.moving,
            &[q[0], q[1], q[2]],
            &[qd[0], qd[1], qd[2]],
        )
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
        let (p, v) = eq::positions(&fr);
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
            base: BasePose::of(&fr.base),
            r: [m3(&fr.base.r), m3(&ca), m3(&cb), m3(&cc)],
            p: p.map(|x| v3(&x)),
            v: v.map(|x| v3(&x)),
            a0: fr.a0.map(|x| v3(&x)),
            jv,
            w: fr.w.map(|x| v3(&x)),
            alpha0: fr.alpha0.map(|x| v3(&x)),
            jw,
        }
    }

    /// The generalized forces at t besides gravity and inertia.
    #[inline(always)]
    fn loads(&self, t: f64) -> Loads<f64> {
        let e = &self.eval;
        Loads {
            torque: if e.has_torque {
                std::array::from_fn(|i| e.torques[i].value(t))
            } else {
                [0.0; 3]
            },
            force: e.force.value(t),
        }
    }

    /// M and f as the kernel's arrays; `cmd`: the motors' commanded torques (None: the torque
    /// profiles, which on a joint without a motor are applied as given).
    #[inline(always)]
    fn eom<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        cmd: Option<&[f64; 3]>,
    ) -> ([[f64; N]; N], [f64; N]) {
        let fr = self.frames(t, q, qd);
        self.eom_at(&fr, t, &arr(qd), cmd)
    }

    /// M and f from the frames of a state.
    #[inline(always)]
    pub(crate) fn eom_at<const N: usize>(
        &self,
        fr: &Frames<f64>,
        t: f64,
        qd: &[f64; N],
        cmd: Option<&[f64; 3]>,
    ) -> ([[f64; N]; N], [f64; N]) {
        let (m, f, _) = self.eom_commanded(fr, t, qd, cmd);
        (m, f)
    }

    /// [`Model::eom_at`], with the motors' command it applied ([`Model::with_motors`]).
    #[inline(always)]
    fn eom_commanded<const N: usize>(
        &self,
        fr: &Frames<f64>,
        t: f64,
        qd: &[f64; N],
        cmd: Option<&[f64; 3]>,
    ) -> ([[f64; N]; N], [f64; N], [f64; 3]) {
        self.with_motors(self.eom_pre(fr, t, qd, self.motored(cmd)), qd, cmd)
    }

    /// Whether the motors enter M and f (some joint has one, or a controller commands them).
    #[inline(always)]
    pub(crate) fn motored(&self, cmd: Option<&[f64; 3]>) -> bool {
        self.eval.motors || cmd.is_some()
    }

    /// M and f before the motors ([`eq::mass_forcing_pre`]: with `motored`, the torque
    /// profiles are kept for the motors to apply; otherwise they are in f).
    #[inline(always)]
    fn eom_pre<const N: usize>(
        &self,
        fr: &Frames<f64>,
        t: f64,
        qd: &[f64; N],
        motored: bool,
    ) -> eq::Eom<f64, N> {
        let e = &self.eval;
        eq::mass_forcing_pre(&e.par, fr, e.inertia, qd, self.loads(t), motored)
    }

    /// M and f with the motors, from `eom` (made with [`Model::motored`]`(cmd)`), and the
    /// motors' command: `cmd` (a controller's, the torque profiles included), else the torque
    /// profiles `eom` kept. The motors add their armature, friction and saturated command (the
    /// rigid joints'; a compliant joint's motor drives its rotor).
    #[inline(always)]
    fn with_motors<const N: usize>(
        &self,
        eom: eq::Eom<f64, N>,
        qd: &[f64; N],
        cmd: Option<&[f64; 3]>,
    ) -> ([[f64; N]; N], [f64; N], [f64; 3]) {
        let (mut m, mut f) = (eom.m, eom.f);
        let u = cmd.copied().unwrap_or(eom.p);
        if self.motored(cmd) {
            eq::apply_motors(&self.eval.par.motor, qd, &u, &mut m, &mut f);
        }
        (m, f, u)
    }

    /// The compliant joints' springs at the rotors' state `rotor` added to f, and the rotors'
    /// rates `[theta', theta'']` once q'' is known ([`Model::rotor_rates`]): here the
    /// compliant rotors' accelerations (zero elsewhere).
    #[inline(always)]
    fn add_springs<const N: usize>(
        &self,
        q: &[f64; N],
        qd: &[f64; N],
        rotor: &Rotor,
        u: &[f64; 3],
        f: &mut [f64; N],
    ) -> [f64; 3] {
        eq::apply_springs(&self.eval.par.motor, q, qd, rotor, u, f)
    }

    /// The rotors' rates `[theta' (3), theta'' (3)]` at the state: a compliant rotor's from
    /// its own state and `acc` ([`Model::add_springs`]), a rigid joint's its link's (`qd`,
    /// `qdd`), so that its pair stays equal to the link's.
    #[inline(always)]
    fn rotor_rates<const N: usize>(
        &self,
        qd: &[f64; N],
        qdd: &[f64; N],
        rotor: &Rotor,
        acc: &[f64; 3],
    ) -> Rotor {
        let c = &self.eval.par.motor.compliant;
        let mut out = [0.0; ROTOR_STATES];
        for i in 0..3 {
            (out[i], out[3 + i]) = if c[i] {
                (rotor[3 + i], acc[i])
            } else {
                (qd[i], qdd[i])
            };
        }
        out
    }

    /// Mass matrix and forcing vector at (q, q', t).
    #[inline]
    pub fn mass_and_forcing<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> (SMatrix<f64, N, N>, SVector<f64, N>) {
        let (m, f) = self.eom(t, q, qd, None);
        (
            SMatrix::<f64, N, N>::from_fn(|i, j| m[i][j]),
            SVector::<f64, N>::from(f),
        )
    }

    /// q'' = M^-1 f (the adjugate for 3 coordinates, LDL^T for 4); a (numerically) singular
    /// M names the coordinate without inertia.
    #[inline]
    pub fn solve<const N: usize>(
        &self,
        t: f64,
        m: &SMatrix<f64, N, N>,
        f: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>> {
        let ma: [[f64; N]; N] = std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]));
        let s = eq::solve(&ma, &arr(f));
        match s.singular(0) {
            Some((j, pivot)) => Err(singular_error(j, t, pivot, s.dmax)),
            None => Ok(SVector::<f64, N>::from(s.qdd)),
        }
    }

    /// Generalized accelerations q''.
    #[inline]
    pub fn accel<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>> {
        self.accel_cmd(t, q, qd, None)
    }

    /// q'' with the motors commanded `cmd` (None: the torque profiles).
    #[inline]
    pub fn accel_cmd<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        cmd: Option<&[f64; 3]>,
    ) -> Result<SVector<f64, N>> {
        let fr = self.frames(t, q, qd);
        self.accel_at(&fr, t, q, qd, cmd)
    }

    /// [`Model::accel_cmd`] from the state's frames (computed once by a caller that also reads
    /// them, as a continuous controller does).
    #[inline]
    pub(crate) fn accel_at<const N: usize>(
        &self,
        fr: &Frames<f64>,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        cmd: Option<&[f64; 3]>,
    ) -> Result<SVector<f64, N>> {
        let (m, f) = self.eom_at(fr, t, &arr(qd), cmd);
        self.solved(t, q, &m, &f)
    }

    /// [`Model::accel_at`] with the rotors of the compliant joints at `rotor` (their springs
    /// load the links; None: the model has none, and this is `accel_at` bit for bit), and the
    /// rotors' rates `[theta', theta'']` ([`Model::rotor_rates`]).
    #[inline]
    pub(crate) fn accel_rotor_at<const N: usize>(
        &self,
        fr: &Frames<f64>,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        rotor: Option<&Rotor>,
        cmd: Option<&[f64; 3]>,
    ) -> Result<(SVector<f64, N>, Rotor)> {
        let (m, f, u) = self.eom_commanded(fr, t, &arr(qd), cmd);
        self.solved_with_rotors(t, q, qd, m, f, rotor, &u)
    }

    /// The compliant joints' springs at `rotor` (None: the model has none) added to the
    /// motors-on M and f, M solved, and the rotors' rates ([`Model::rotor_rates`]; zero
    /// without `rotor`): the one ending of [`Model::accel_rotor_at`] and
    /// [`Model::accel_filled`].
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn solved_with_rotors<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        m: [[f64; N]; N],
        mut f: [f64; N],
        rotor: Option<&Rotor>,
        u: &[f64; 3],
    ) -> Result<(SVector<f64, N>, Rotor)> {
        let (qa, qda) = (arr(q), arr(qd));
        let acc = match rotor {
            Some(r) => self.add_springs(&qa, &qda, r, u, &mut f),
            None => [0.0; 3],
        };
        let qdd = self.solved(t, q, &m, &f)?;
        let rates = match rotor {
            Some(r) => self.rotor_rates(&qda, &arr(&qdd), r, &acc),
            None => [0.0; ROTOR_STATES],
        };
        Ok((qdd, rates))
    }

    /// q'' = M^-1 f, or the error that says why there is none (a singular or non-finite M,
    /// a non-finite f).
    #[inline(always)]
    fn solved<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        m: &[[f64; N]; N],
        f: &[f64; N],
    ) -> Result<SVector<f64, N>> {
        let s = eq::solve(m, f);
        let singular = s.singular(0);
        if singular.is_none() && s.qdd.iter().all(|v| v.is_finite()) {
            return Ok(SVector::<f64, N>::from(s.qdd));
        }
        // Only a failed solve looks further (the lanes do the same): a state or input too large
        // for double precision is not a singular mass matrix.
        if m.iter().flatten().any(|v| !v.is_finite()) {
            return Err(CoreError::non_finite("the mass matrix M", t));
        }
        if f.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::non_finite("the forcing f", t));
        }
        if let Some((j, pivot)) = singular {
            let e = singular_error(j, t, pivot, s.dmax);
            // psi with inertia of its own but none independent of rho: the lock's coupling.
            let own = m[2][2] > SINGULAR_RTOL * s.dmax;
            return Err(if own { at_lock(e, q[1]) } else { e });
        }
        Err(CoreError::non_finite("the accelerations q''", t))
    }

    /// The frames and motor-free M and f at `(t, q, qd)` in `c`, computed unless `c` already
    /// holds that state (the same bits of t, q and qd), and the hand's pose unless `c` holds
    /// it at t. Bit for bit what [`Model::frames`] and [`Model::eom_at`] compute.
    #[inline(always)]
    pub(crate) fn fill<const N: usize>(
        &self,
        c: &mut EomCache<N>,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        motored: bool,
    ) {
        let key = EomCache::<N>::key(t, q, qd, motored);
        if c.key == Some(key) {
            return;
        }
        let pose = self.pose_kept(c, t);
        let fr =
            c.fr.insert(self.frames_on(pose, q.as_slice(), qd.as_slice()));
        c.eom = self.eom_pre(fr, t, &arr(qd), motored);
        c.key = Some(key);
    }

    /// The hand's pose at t, read from `c` when it holds t, else kept there (a base that does
    /// not move has one pose, not copied into `c`).
    #[inline(always)]
    fn pose_kept<const N: usize>(&self, c: &mut EomCache<N>, t: f64) -> Pose<f64> {
        if !self.eval.moving {
            return self.eval.still;
        }
        if c.pose_t != Some(t.to_bits()) {
            c.pose = self.pose(t);
            c.pose_t = Some(t.to_bits());
        }
        c.pose
    }

    /// The frames at `(t, q, qd)`, the hand's pose through `c` when `keep` is [`Keep::Pose`]
    /// (for [`Keep::State`], [`Model::fill`] keeps the frames themselves).
    #[inline(always)]
    pub(crate) fn frames_kept<const N: usize>(
        &self,
        c: &mut EomCache<N>,
        keep: Keep,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> Frames<f64> {
        self.check_dim::<N>();
        let pose = match keep {
            Keep::Nothing => self.pose(t),
            Keep::Pose | Keep::State => self.pose_kept(c, t),
        };
        self.frames_on(pose, q.as_slice(), qd.as_slice())
    }

    /// q'' at the state `c` holds ([`Model::fill`] with `motored` as `cmd` gives it): the
    /// motors' command applied to the motor-free M and f, the compliant joints' springs at
    /// `rotor` (None: the model has none), and M solved; with the rotors' rates
    /// ([`Model::accel_rotor_at`]; zero without `rotor`).
    #[inline(always)]
    pub(crate) fn accel_filled<const N: usize>(
        &self,
        c: &EomCache<N>,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        rotor: Option<&Rotor>,
        cmd: Option<&[f64; 3]>,
    ) -> Result<(SVector<f64, N>, Rotor)> {
        debug_assert_eq!(c.key, Some(EomCache::<N>::key(t, q, qd, self.motored(cmd))));
        let (m, f, u) = self.with_motors(c.eom, &arr(qd), cmd);
        self.solved_with_rotors(t, q, qd, m, f, rotor, &u)
    }

    /// Some torque or force profile jumps (a step or a pulse): the integrator then reads the
    /// profiles just before each segment's end. Without one, a run's only segment ends are a
    /// sampled controller's instants, where nothing that depends on t jumps (the command
    /// changes between the segments), and every evaluation reads t itself.
    pub fn profiles_jump(&self) -> bool {
        let force = match &self.base {
            BaseMode::ForceDriven { force, .. } => force.is_discontinuous(),
            _ => false,
        };
        force || self.torques.iter().any(Profile::is_discontinuous)
    }

    /// Derived outputs at one state; `qdd` must be the accelerations of that state.
    pub fn outputs<const N: usize>(
        &self,
        t: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
    ) -> Outputs {
        let fr = self.frames(t, q, qd);
        let o = eq::derived(&self.eval.par, &fr, self.eval.inertia, &arr(qd), &arr(qdd));
        let [ca, cb, cc] = &fr.cols;
        Outputs {
            p: o.p.map(|x| v3(&x)),
            v: o.v.map(|x| v3(&x)),
            a: o.a.map(|x| v3(&x)),
            w: fr.w.map(|x| v3(&x)),
            r_h: m3(&fr.base.r),
            r_c: m3(cc),
            d: v3(&cc[0]),
            kinetic: o.kinetic,
            potential: o.potential,
            f_cam: v3(&eq::in_frame(cc, &o.f_c)),
            f_a2: v3(&eq::in_frame(cb, &o.f_a2)),
            f_a1: v3(&eq::in_frame(ca, &o.f_a1)),
            lock_index: fr.sin_q[1].abs(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn the_one_state_cache_gives_accel_cmd_bit_for_bit_at_every_depth() {
        use crate::model::control::{Control, Motor};
        let sines = |a: f64, f: f64| Profile::sine(a, f, 0.3 * f, 0.0);
        let base = BaseMode::Prescribed {
            channels: Box::new([
                sines(0.004, 1.1),
                sines(0.003, 0.9),
                Profile::Constant(0.0),
                Profile::Scale(0.0175, Box::new(sines(3.0, 1.3))),
                sines(0.07, 0.8),
                sines(0.09, 0.6),
            ]),
        };
        let motor = Motor {
            limit: 0.4,
            armature: 1e-4,
            viscous: 0.01,
            coulomb: 0.02,
            ..Motor::default()
        };
        let model = Model::new(Params::default(), base, None)
            .unwrap()
            .with_control(Control {
                motors: [Some(motor.clone()), None, Some(motor)],
                controller: None,
            })
            .unwrap();
        let bits = |v: &SVector<f64, 3>| v.map(f64::to_bits);
        let mut c = EomCache::<3>::new();
        let states = [
            (0.25, [0.1, 1.2, -0.3], [0.5, -0.2, 0.1]),
            (0.25, [0.1, 1.2, -0.3], [0.5, -0.2, 0.1]),
            (0.25, [0.1, 1.2, -0.31], [0.5, -0.2, 0.1]),
            (0.3, [0.1, 1.2, -0.31], [0.5, -0.2, 0.1]),
            (0.3, [0.1, 1.2, -0.31], [0.5, -0.2, 0.1]),
        ];
        for (t, q, qd) in states {
            let (q, qd) = (SVector::from(q), SVector::from(qd));
            for cmd in [None, Some([0.3, -0.9, 0.0]), Some([0.0, 0.2, 1.5])] {
                let want = model.accel_cmd(t, &q, &qd, cmd.as_ref()).unwrap();
                model.fill(&mut c, t, &q, &qd, model.motored(cmd.as_ref()));
                let got = model
                    .accel_filled(&c, t, &q, &qd, None, cmd.as_ref())
                    .unwrap()
                    .0;
                assert_eq!(bits(&got), bits(&want), "t = {t}, q = {q}, cmd = {cmd:?}");
            }
            let fr = format!("{:?}", model.frames(t, &q, &qd));
            assert_eq!(format!("{:?}", c.frames()), fr);
            // The frames on a kept pose (read from the cache, or kept there) are the same.
            for keep in [Keep::Pose, Keep::Nothing, Keep::Pose] {
                let kept = model.frames_kept(&mut c, keep, t + 0.01, &q, &qd);
                let want = model.frames(t + 0.01, &q, &qd);
                assert_eq!(format!("{kept:?}"), format!("{want:?}"), "{keep:?}");
            }
        }
    }

    #[test]
    fn adjugate_and_ldl_solves_agree_and_name_the_same_coordinate() {
        let model = Model::new(Params::default(), BaseMode::Fixed { theta: 0.0 }, None).unwrap();
        let m = Matrix3::new(2.0, 0.3, -0.1, 0.3, 1.5, 0.2, -0.1, 0.2, 0.8);
        let f = Vector3::new(0.7, -1.1, 0.4);
        let x = model.solve(0.0, &m, &f).unwrap();
        assert!((m * x - f).norm() < 1e-14);
        // Singular along psi: the third column is a combination of the first two.
        let mut s = m;
        let col: Vector3<f64> = s.column(0) * 0.5 + s.column(1) * 0.25;
        s.set_column(2, &col);
        s.set_row(2, &col.transpose());
        s[(2, 2)] = 0.5 * col[0] + 0.25 * col[1];
        let err = model.solve(0.0, &s, &f).unwrap_err();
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
        // The 4x4 LDL^T solve (the force-driven slide): the residual, not just success.
        let m4 = nalgebra::Matrix4::new(
            2.0, 0.3, -0.1, 0.1, 0.3, 1.5, 0.2, 0.0, -0.1, 0.2, 0.8, 0.05, 0.1, 0.0, 0.05, 1.7,
        );
        let f4 = nalgebra::Vector4::new(0.7, -1.1, 0.4, 0.2);
        let x4 = model.solve::<4>(0.0, &m4, &f4).unwrap();
        assert!(
            (m4 * x4 - f4).norm() < 1e-14,
            "residual {}",
            (m4 * x4 - f4).norm()
        );
        // Singular along x: the slide's row a combination of the joints' rows.
        let mut s4 = m4;
        let r: nalgebra::Vector4<f64> = s4.column(0) * 0.5 - s4.column(2) * 0.25;
        s4.set_column(3, &r);
        s4.set_row(3, &r.transpose());
        s4[(3, 3)] = 0.5 * r[0] - 0.25 * r[2];
        let err = model.solve::<4>(0.0, &s4, &f4).unwrap_err();
        assert!(
            matches!(
                err,
                CoreError::SingularMassMatrix {
                    coordinate: "x",
                    ..
                }
            ),
            "{err}"
        );
    }
}
