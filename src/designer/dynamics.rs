//! Inverse dynamics (the generalized forces `M q'' - f` that make a motion happen, with the
//! joint reaction forces), the exact linearisation `(A, B)` of `q'' = M^-1 f` by dual numbers
//! through the kernel, and the joint trajectory that holds the camera at a fixed world
//! orientation on a moving handle (rates and accelerations from the angular-velocity Jacobian).

use super::kinematics::{
    camera_angles, check_rotation, pointing_angles, unit_direction, AtLock, Start, Strategy,
};
use crate::error::{CoreError, Result};
use crate::kernel::dual::Dual;
use crate::kernel::equations::{self as eq, Loads, MotorPar, Par, Pose};
use crate::kernel::{Real, Vec3};
use crate::model::base::BaseMode;
use crate::model::profile::Profile;
use crate::model::{singular_error, Model};
use nalgebra::{DMatrix, Matrix3, SVector, Vector3};

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// The same model with no joint torques and no force on the slide: its `f` holds gravity,
/// inertia and damping only, so `M q'' - f` is everything the motors (and the push on the slide)
/// must supply.
pub fn unloaded(model: &Model) -> Result<Model> {
    let base = match &model.base {
        BaseMode::ForceDriven { theta, .. } => BaseMode::ForceDriven {
            force: Profile::Constant(0.0),
            theta: theta.clone(),
        },
        other => other.clone(),
    };
    Model::new(model.params.clone(), base, None)
}

/// M and f at `(q, q', t)` with joint torques `tau`, evaluated over any [`Real`] (dual numbers
/// for derivatives): the kernel's frames and mass-forcing, and the motors' armature, friction
/// and saturation when the model has motors (`tau` is then their command), as the model's own
/// right-hand side (a compliant joint's motor drives its rotor, not the link: with the rotors
/// at the links their springs are unloaded; [`eom_rotor_real`] puts them elsewhere).
pub fn eom_real<T: Real, const N: usize>(
    model: &Model,
    t: f64,
    q: &[T; N],
    qd: &[T; N],
    tau: [T; 3],
) -> ([[T; N]; N], [T; N]) {
    eom_rotor_real(model, t, q, qd, None, tau).0
}

/// M and f over a [`Real`].
type MassForcing<T, const N: usize> = ([[T; N]; N], [T; N]);

/// [`eom_real`] with the compliant joints' rotors at `rotor` (`[theta, theta']`; None: at the
/// links), their springs' torques in f, and the rotors' accelerations (zero for the rigid
/// joints), as the model's own right-hand side has them.
pub fn eom_rotor_real<T: Real, const N: usize>(
    model: &Model,
    t: f64,
    q: &[T; N],
    qd: &[T; N],
    rotor: Option<&[T; 6]>,
    tau: [T; 3],
) -> (MassForcing<T, N>, [T; 3]) {
    let (par64, inertia) = model.kernel_par();
    let mut par = Par::<T>::default();
    par.load(0, &model.params);
    let c = |x: [f64; 3]| x.map(T::splat);
    let mp = &par64.motor;
    par.motor = MotorPar {
        armature: c(mp.armature),
        viscous: c(mp.viscous),
        coulomb: c(mp.coulomb),
        width: c(mp.width),
        limit: c(mp.limit),
        stiffness: c(mp.stiffness),
        spring_damping: c(mp.spring_damping),
        compliant: mp.compliant,
        rotor_encoder: mp.rotor_encoder,
        ..MotorPar::default()
    };
    let p = model.pose(t);
    let lift = |v: &Vec3<f64>| Vec3(T::splat(v.0), T::splat(v.1), T::splat(v.2));
    let mut base = Pose {
        p: lift(&p.p),
        v: lift(&p.v),
        a: lift(&p.a),
        r: [lift(&p.r[0]), lift(&p.r[1]), lift(&p.r[2])],
        w: lift(&p.w),
        alpha: lift(&p.alpha),
    };
    if N == 4 {
        base.p.0 += q[3];
        base.v.0 += qd[3];
    }
    let force = match &model.base {
        BaseMode::ForceDriven { force, .. } => force.eval(t).0,
        _ => 0.0,
    };
    let moving = !model.base.is_stationary();
    let fr = eq::frames(
        &par,
        base,
        moving,
        &[q[0], q[1], q[2]],
        &[qd[0], qd[1], qd[2]],
    );
    let loads = Loads {
        torque: tau,
        force: T::splat(force),
    };
    let motored = model.has_motors();
    let eq::Eom { mut m, mut f, p } = eq::mass_forcing_pre(&par, &fr, inertia, qd, loads, motored);
    if !motored {
        return ((m, f), [T::splat(0.0); 3]);
    }
    eq::apply_motors(&par.motor, qd, &p, &mut m, &mut f);
    let acc = match rotor {
        Some(r) => eq::apply_springs(&par.motor, q, qd, r, &p, &mut f),
        None => [T::splat(0.0); 3],
    };
    ((m, f), acc)
}

/// What [`inverse_dynamics`] returns, row-major per sample.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InverseDynamics {
    /// Number of coordinates k (3, or 4 with the slide).
    pub k: usize,
    /// `M q'' - f` per sample (k values): the torques on rho, phi, psi (N m) and the force on
    /// the slide x (N).
    pub tau: Vec<f64>,
    /// Joint reaction forces (3 values per sample): on the camera in C, on arm 2 and motor 3 in
    /// B, on arm 1 and motor 2 in A (N).
    pub f_cam: Vec<f64>,
    pub f_a2: Vec<f64>,
    pub f_a1: Vec<f64>,
    /// `|sin phi|`.
    pub lock_index: Vec<f64>,
}

fn check_finite(name: &str, v: &[f64], k: usize) -> Result<()> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(CoreError::invalid(
            format!("{name}[{}, {}]", i / k, i % k),
            v[i],
            "must be finite",
        ));
    }
    Ok(())
}

/// The generalized forces that make the motion `(q, q', q'')(t)` happen on `model`'s base (its
/// own torques and slide force are ignored: this is what they would have to be), with the joint
/// reaction forces along it. `q`, `qd`, `qdd`: n rows of k values.
pub fn inverse_dynamics(
    model: &Model,
    t: &[f64],
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
) -> Result<InverseDynamics> {
    let k = model.ncoords();
    let n = t.len();
    for (name, v) in [("q", q), ("qd", qd), ("qdd", qdd)] {
        if v.len() != n * k {
            return Err(CoreError::invalid(
                name,
                format!("{} values", v.len()),
                format!(
                    "expected one row of {k} ({}) per time: {n} x {k}",
                    model.coordinate_names().join(", ")
                ),
            ));
        }
        check_finite(name, v, k)?;
    }
    if let Some(i) = t.iter().position(|x| !x.is_finite()) {
        return Err(CoreError::invalid(
            format!("t[{i}]"),
            t[i],
            "must be finite",
        ));
    }
    let m = unloaded(model)?;
    let mut out = InverseDynamics {
        k,
        ..Default::default()
    };
    for i in 0..n {
        super::poll(i)?;
        let rows = i * k..(i + 1) * k;
        if k == 3 {
            sample::<3>(
                &m,
                t[i],
                &q[rows.clone()],
                &qd[rows.clone()],
                &qdd[rows],
                &mut out,
            )?;
        } else {
            sample::<4>(
                &m,
                t[i],
                &q[rows.clone()],
                &qd[rows.clone()],
                &qdd[rows],
                &mut out,
            )?;
        }
    }
    Ok(out)
}

fn sample<const N: usize>(
    m: &Model,
    t: f64,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    out: &mut InverseDynamics,
) -> Result<()> {
    let q = SVector::<f64, N>::from_column_slice(q);
    let qd = SVector::<f64, N>::from_column_slice(qd);
    let qdd = SVector::<f64, N>::from_column_slice(qdd);
    let (mm, f) = m.mass_and_forcing(t, &q, &qd);
    let tau = mm * qdd - f;
    if tau.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::non_finite(
            "the inverse-dynamics forces M q'' - f",
            t,
        ));
    }
    let o = m.outputs(t, &q, &qd, &qdd);
    out.tau.extend(tau.iter());
    out.f_cam.extend(o.f_cam.iter());
    out.f_a2.extend(o.f_a2.iter());
    out.f_a1.extend(o.f_a1.iter());
    out.lock_index.push(o.lock_index);
    Ok(())
}

/// The state-space form `x' = A x + B u` of the gimbal about `(q, q', t)`, with the state
/// `x = (q, q')` (2k) and the input u the three joint torques: exact derivatives of
/// `q'' = M^-1 (f + tau)` by forward-mode dual numbers through the kernel. Also returns q''.
/// With some compliant joint the state is `(q, q', theta, theta')` (2k + 6: the rotors, at
/// rest relative to their links, springs unloaded), and u the motors' commands, which enter
/// at the compliant joints' rotors; a rigid joint's rotor pair follows its link (its rows are
/// the link's rate and acceleration, two zero eigenvalues).
#[derive(Debug, Clone, PartialEq)]
pub struct Linearization {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub qdd: Vec<f64>,
}

/// See [`Linearization`]. `tau`: the torques about which to linearise (N m).
pub fn linearize(
    model: &Model,
    t: f64,
    q: &[f64],
    qd: &[f64],
    tau: [f64; 3],
) -> Result<Linearization> {
    crate::run::simulate::validate_state(model, "q", q)?;
    crate::run::simulate::validate_state(model, "qd", qd)?;
    if !t.is_finite() {
        return Err(CoreError::invalid("t", t, "must be finite"));
    }
    if let Some(i) = tau.iter().position(|x| !x.is_finite()) {
        return Err(CoreError::invalid(
            format!("tau[{i}]"),
            tau[i],
            "must be finite",
        ));
    }
    match (model.ncoords(), model.compliant()) {
        (3, false) => lin::<3, 9>(model, t, q, qd, tau),
        (_, false) => lin::<4, 11>(model, t, q, qd, tau),
        (3, true) => lin::<3, 15>(model, t, q, qd, tau),
        (_, true) => lin::<4, 17>(model, t, q, qd, tau),
    }
}

fn lin<const N: usize, const K: usize>(
    model: &Model,
    t: f64,
    q: &[f64],
    qd: &[f64],
    tau: [f64; 3],
) -> Result<Linearization> {
    // Seeds: q (0..N), q' (N..2N), the rotors' theta and theta' (2N..2N+6, a compliant
    // model), tau (the rest).
    let nx = K - 3;
    let compliant = nx > 2 * N;
    let qs: [Dual<K>; N] = std::array::from_fn(|i| Dual::seed(q[i], i));
    let qds: [Dual<K>; N] = std::array::from_fn(|i| Dual::seed(qd[i], N + i));
    let taus: [Dual<K>; 3] = std::array::from_fn(|i| Dual::seed(tau[i], nx + i));
    // The rotors at their links (theta = q, theta' = q': the springs unloaded), seeded only
    // where they are states.
    let rotor = compliant.then(|| -> [Dual<K>; 6] {
        std::array::from_fn(|i| {
            let v = if i < 3 { q[i] } else { qd[i - 3] };
            Dual::seed(v, 2 * N + i)
        })
    });
    let ((m, f), acc) = eom_rotor_real(model, t, &qs, &qds, rotor.as_ref(), taus);
    let s = eq::solve(&m, &f);
    let piv = eq::Solved::<f64, N> {
        qdd: s.qdd.map(|x| x.v),
        pivot: s.pivot.map(|x| x.v),
        dmax: s.dmax.v,
    };
    if let Some((j, p)) = piv.singular(0) {
        return Err(singular_error(j, t, p, piv.dmax));
    }
    let mut a = DMatrix::<f64>::zeros(nx, nx);
    let mut b = DMatrix::<f64>::zeros(nx, 3);
    let mut row = |r: usize, d: &Dual<K>| {
        for j in 0..nx {
            a[(r, j)] = d.g[j];
        }
        for j in 0..3 {
            b[(r, j)] = d.g[nx + j];
        }
    };
    for i in 0..N {
        row(N + i, &s.qdd[i]);
    }
    if compliant {
        // theta'' of a compliant rotor; a rigid joint's rotor accelerates with its link.
        for i in 0..3 {
            let d = if model.joint_compliant(i) {
                &acc[i]
            } else {
                &s.qdd[i]
            };
            row(2 * N + 3 + i, d);
        }
    }
    for i in 0..N {
        a[(i, N + i)] = 1.0;
    }
    if compliant {
        for i in 0..3 {
            let rate = if model.joint_compliant(i) {
                2 * N + 3 + i
            } else {
                N + i
            };
            a[(2 * N + i, rate)] = 1.0;
        }
    }
    if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return Err(CoreError::non_finite("the linearisation (A, B)", t));
    }
    Ok(Linearization {
        a,
        b,
        qdd: piv.qdd.to_vec(),
    })
}

/// The joint trajectory that holds the camera at the world orientation `r_target` on `model`'s
/// moving handle, at times `t`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Hold {
    /// (rho, phi, psi), their rates and accelerations per sample (3 values each).
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub qdd: Vec<f64>,
}

/// The handle's orientations at times `t` of a model with three coordinates (fixed or
/// prescribed; see [`joint_model`] for the force-driven base).
fn handle(model: &Model, t: &[f64]) -> Result<Vec<M3>> {
    if model.ncoords() != 3 {
        return Err(CoreError::invalid(
            "base",
            model.base.kind(),
            "give the joints' model (designer::joint_model) of a force-driven base",
        ));
    }
    if let Some(i) = t.iter().position(|x| !x.is_finite()) {
        return Err(CoreError::invalid(
            format!("t[{i}]"),
            t[i],
            "must be finite",
        ));
    }
    t.iter()
        .enumerate()
        .map(|(i, &ti)| super::poll(i).map(|_| model.base_pose(ti).r))
        .collect()
}

/// The model whose handle turns as `model`'s does, with three coordinates: `model` itself, or
/// for a force-driven base the handle tilted by the same theta(t) and not sliding. The camera's
/// orientation does not depend on the slide, so the joints that hold it are found on this model;
/// the slide's acceleration follows from its own row ([`slide_acceleration`]).
pub fn joint_model(model: &Model) -> Result<Model> {
    match &model.base {
        BaseMode::ForceDriven { theta, .. } => {
            let mut ch: [Profile; 6] = Default::default();
            ch[4] = theta.clone();
            Model::new(
                model.params.clone(),
                BaseMode::Prescribed {
                    channels: Box::new(ch),
                },
                None,
            )
        }
        _ => Ok(model.clone()),
    }
}

/// The slide's acceleration x'' along held joints (force-driven base): from the slide's row of
/// `M q'' = f` with the base's own force F(t), `x'' = (f_x - M_x,joints q''_joints) / M_xx`. M
/// and f do not depend on x or x' (the dynamics are the same on a slide moving at constant
/// speed), so x'' needs no integration.
pub fn slide_acceleration(model: &Model, t: &[f64], hold: &Hold) -> Result<Vec<f64>> {
    if model.ncoords() != 4 {
        return Err(CoreError::invalid(
            "base",
            model.base.kind(),
            "only a force-driven base has a slide",
        ));
    }
    let mut out = Vec::with_capacity(t.len());
    for (i, &ti) in t.iter().enumerate() {
        super::poll(i)?;
        let j = 3 * i..3 * i + 3;
        let (q, qd) = (&hold.q[j.clone()], &hold.qd[j.clone()]);
        let q4 = nalgebra::Vector4::new(q[0], q[1], q[2], 0.0);
        let qd4 = nalgebra::Vector4::new(qd[0], qd[1], qd[2], 0.0);
        let (m, f) = model.mass_and_forcing(ti, &q4, &qd4);
        let qdd = &hold.qdd[j];
        let rest: f64 = (0..3).map(|k| m[(3, k)] * qdd[k]).sum();
        let xdd = (f[3] - rest) / m[(3, 3)];
        if !xdd.is_finite() {
            return Err(CoreError::non_finite("the slide's acceleration", ti));
        }
        out.push(xdd);
    }
    Ok(out)
}

/// The inverse dynamics along held joints on `model` (any base mode): for a force-driven base
/// with the slide moving as the base's force F(t) makes it ([`slide_acceleration`]); the
/// fourth generalized force is then F(t) itself. Returns the slide's accelerations too.
pub fn held_forces(
    model: &Model,
    t: &[f64],
    hold: &Hold,
) -> Result<(InverseDynamics, Option<Vec<f64>>)> {
    if model.ncoords() == 3 {
        return Ok((
            inverse_dynamics(model, t, &hold.q, &hold.qd, &hold.qdd)?,
            None,
        ));
    }
    let xdd = slide_acceleration(model, t, hold)?;
    let four = |v: &[f64], x: &dyn Fn(usize) -> f64| -> Vec<f64> {
        (0..t.len())
            .flat_map(|i| [v[3 * i], v[3 * i + 1], v[3 * i + 2], x(i)])
            .collect()
    };
    let q = four(&hold.q, &|_| 0.0);
    let qd = four(&hold.qd, &|_| 0.0);
    let qdd = four(&hold.qdd, &|i| xdd[i]);
    Ok((inverse_dynamics(model, t, &q, &qd, &qdd)?, Some(xdd)))
}

/// Joint angles from the z-x-z decomposition of `R_H(t)^T R_target` (continuous, starting
/// `start`); rates from `w_C = w_H + J_w q' = 0` and accelerations from `alpha_C = alpha_C^0 +
/// J_w q'' = 0`, with `J_w = [z_H, x_A, z_B]` (`|det J_w| = |sin phi|`). A target at lock
/// somewhere along the way cannot be held with finite rates: that is an error naming the time.
pub fn hold_orientation(
    model: &Model,
    t: &[f64],
    r_target: &M3,
    start: Start,
    lock_tol: f64,
) -> Result<Hold> {
    check_rotation("target", r_target)?;
    let r_h = handle(model, t)?;
    let r_c = vec![*r_target; t.len()];
    let ang = camera_angles(&r_c, &r_h, start, AtLock::Flag, lock_tol)?;
    let mut out = Hold::default();
    for (i, &ti) in t.iter().enumerate() {
        super::poll(i)?;
        let q = V3::from(ang.q[i]);
        if ang.flagged[i] {
            return Err(CoreError::invalid(
                "target",
                format!(
                    "an orientation at gimbal lock at t = {} (phi = {})",
                    crate::error::g(ti),
                    crate::error::g(q[1])
                ),
                "cannot be held on a moving handle with finite joint rates (only rho + psi is \
                 defined there); hold the camera off lock (phi away from 0 and pi), or point it \
                 with pointing_angles instead",
            ));
        }
        let k0 = model.kinematics::<3>(ti, &q, &V3::zeros());
        let jw = k0.jw[2];
        let lu = jw.lu();
        let qd = lu.solve(&(-k0.base.w)).ok_or_else(|| lock_at(ti))?;
        let k1 = model.kinematics::<3>(ti, &q, &qd);
        let qdd = lu.solve(&(-k1.alpha0[2])).ok_or_else(|| lock_at(ti))?;
        if qd.iter().chain(qdd.iter()).any(|v| !v.is_finite()) {
            return Err(lock_at(ti));
        }
        out.q.extend(q.iter());
        out.qd.extend(qd.iter());
        out.qdd.extend(qdd.iter());
    }
    Ok(out)
}

/// A direction target at each sample: the world vector `p` the lens points along (any length
/// > 0, e.g. from the camera to a moving object) with its first and second time derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionTarget {
    pub p: V3,
    pub dp: V3,
    pub ddp: V3,
}

/// Joint angles that keep the lens on the world directions `targets` (one per time, with their
/// rates) with rho held (strategy `HoldRho` or `TrackAligned`), and their exact rates and
/// accelerations. With `u = p / |p|` and its derivatives u', u'' (exact, from p', p''), the
/// lens follows when `w_C x u = u'` and `alpha_C x u = u'' - w_C x u'`, where
/// `w_C = w_H + x_A phi' + z_B psi'` and `alpha_C = alpha_C^0 + x_A phi'' + z_B psi''` (rho' =
/// rho'' = 0): two unknowns, solved in the plane perpendicular to u. The keyhole (lens along
/// arm 1, where phi does not move it) along the way is an error naming the time.
pub fn hold_direction(
    model: &Model,
    t: &[f64],
    targets: &[DirectionTarget],
    strategy: Strategy,
    start: Start,
    lock_tol: f64,
) -> Result<Hold> {
    if matches!(strategy, Strategy::Level) {
        return Err(CoreError::invalid(
            "strategy",
            "level",
            "hold a fixed direction with a level horizon as the fixed orientation it is; a \
             moving one with its sampled joint angles",
        ));
    }
    if targets.len() != t.len() {
        return Err(CoreError::invalid(
            "target",
            format!("{} directions", targets.len()),
            format!("give one per time ({})", t.len()),
        ));
    }
    let mut units = Vec::with_capacity(t.len());
    for (i, d) in targets.iter().enumerate() {
        super::poll(i)?;
        let u = unit_direction(&format!("target[{i}]"), &d.p)?;
        if d.dp.iter().chain(d.ddp.iter()).any(|x| !x.is_finite()) {
            return Err(CoreError::invalid(
                format!("target rate or acceleration [{i}]"),
                "a NaN or inf",
                "must be finite",
            ));
        }
        // |p| = r: u' = (p' - u r') / r, u'' = (p'' - 2 u' r' - u r'') / r, r' = u.p',
        // r'' = u'.p' + u.p''.
        let r = d.p.norm();
        let r1 = u.dot(&d.dp);
        let u1 = (d.dp - u * r1) / r;
        let r2 = u1.dot(&d.dp) + u.dot(&d.ddp);
        let u2 = (d.ddp - u1 * (2.0 * r1) - u * r2) / r;
        units.push((u, u1, u2));
    }
    let r_h = handle(model, t)?;
    let dirs: Vec<V3> = units.iter().map(|x| x.0).collect();
    let ang = pointing_angles(&dirs, &r_h, strategy, start, lock_tol)?;
    let mut out = Hold::default();
    for (i, &ti) in t.iter().enumerate() {
        super::poll(i)?;
        let (u, u1, u2) = units[i];
        let q = V3::from(ang.q[i]);
        let keyhole = || {
            CoreError::invalid(
                "target",
                format!(
                    "a direction in the pointing keyhole at t = {} (lens along arm 1)",
                    crate::error::g(ti)
                ),
                "cannot be followed with rho held: phi does not move the lens there; choose \
                 another rho or azimuth, or the level strategy",
            )
        };
        if ang.flagged[i] {
            return Err(keyhole());
        }
        let k0 = model.kinematics::<3>(ti, &q, &V3::zeros());
        let (xa, zb): (V3, V3) = (k0.jw[2].column(1).into(), k0.jw[2].column(2).into());
        let j = nalgebra::Matrix3x2::from_columns(&[xa.cross(&u), zb.cross(&u)]);
        let normal = (j.transpose() * j).lu();
        let rates = normal
            .solve(&(j.transpose() * (u1 - k0.base.w.cross(&u))))
            .ok_or_else(keyhole)?;
        let qd = V3::new(0.0, rates[0], rates[1]);
        let k1 = model.kinematics::<3>(ti, &q, &qd);
        let rhs = u2 - k1.w[2].cross(&u1) - k1.alpha0[2].cross(&u);
        let acc = normal.solve(&(j.transpose() * rhs)).ok_or_else(keyhole)?;
        let qdd = V3::new(0.0, acc[0], acc[1]);
        if qd.iter().chain(qdd.iter()).any(|v| !v.is_finite()) {
            return Err(keyhole());
        }
        out.q.extend(q.iter());
        out.qd.extend(qd.iter());
        out.qdd.extend(qdd.iter());
    }
    Ok(out)
}

#[cold]
fn lock_at(t: f64) -> CoreError {
    CoreError::invalid(
        "target",
        format!(
            "an orientation next to gimbal lock at t = {}",
            crate::error::g(t)
        ),
        "needs joint rates beyond double precision there; hold the camera further from lock",
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::Params;

    #[test]
    fn dual_mass_and_forcing_equal_the_f64_ones() {
        let model = Model::new(Params::default(), BaseMode::Fixed { theta: 0.2 }, None).unwrap();
        let q = [0.3, 0.7, -0.4];
        let qd = [0.5, -0.2, 0.9];
        let (m, f) = eom_real::<Dual<9>, 3>(
            &model,
            0.0,
            &q.map(Dual::constant),
            &qd.map(Dual::constant),
            [Dual::constant(0.0); 3],
        );
        let (m0, f0) = model.mass_and_forcing::<3>(0.0, &V3::from(q), &V3::from(qd));
        for i in 0..3 {
            assert_eq!(f[i].v, f0[i]);
            for j in 0..3 {
                assert_eq!(m[i][j].v, m0[(i, j)]);
            }
        }
    }
}
