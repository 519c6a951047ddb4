//! One simulation run: the model's right-hand side through the Runge-Kutta solver (RK45 or
//! DOP853), restarted at profile edges and at joint-stop impacts, with events (scipy's
//! semantics), the steps' interpolants kept on request, and docs/MODEL.md's derived outputs
//! computed from the recorded states (all at once, or on demand by the bindings).

use crate::control::law::CONTINUOUS_STATES;
use crate::dopri5::{
    solve_from, Budget, Cancel, Interp, Method, Observer, SolveReport, Solver, SolverOptions,
    Stage, Stats, Status,
};
use crate::error::{exact, g, CoreError, Result};
use crate::model::{Keep, Model, Outputs};
use nalgebra::SVector;
/// A run's time series, stored flat and row-major so that they cross into numpy without copies
/// of structure: `q` is (n, k), `p` is (n, 4, 3) for p1, p2, p3, pc, `r_h` and `r_c` are
/// (n, 3, 3), the forces and `d` are (n, 3). [`integrate`] fills the states (`t`, `q`, `qd`,
/// `qdd`) only; [`Trajectory::derive`] (or [`simulate`]) fills the derived outputs.
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    pub ncoords: usize,
    pub t: Vec<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub qdd: Vec<f64>,
    pub p: Vec<f64>,
    /// Velocities and accelerations of the four centres of mass, (n, 4, 3).
    pub v: Vec<f64>,
    pub a: Vec<f64>,
    /// Angular velocities of A, B, C, (n, 3, 3).
    pub w: Vec<f64>,
    pub r_h: Vec<f64>,
    pub r_c: Vec<f64>,
    pub d: Vec<f64>,
    pub kinetic: Vec<f64>,
    pub potential: Vec<f64>,
    pub f_cam: Vec<f64>,
    pub f_a2: Vec<f64>,
    pub f_a1: Vec<f64>,
    pub lock_index: Vec<f64>,
    pub status: Option<Status>,
    pub stats: Stats,
    pub t_final: f64,
    /// Per event: the times it occurred (scipy's `t_events`) and the states there, flat
    /// (n_e, 2k) (`y_events`).
    pub t_events: Vec<Vec<f64>>,
    pub y_events: Vec<Vec<f64>>,
    /// Every joint-stop impact, in order.
    pub impacts: Vec<Impact>,
    /// The steps' interpolants, when asked for.
    pub dense: Option<DenseSolution>,
    /// A sampled controller's samples (with motors or a controller; see crate::control).
    pub control_log: Option<crate::control::Log>,
    /// The motors' and controller's outputs at every output time (filled by `derive`).
    pub control: Option<crate::control::Record>,
}

/// The outputs of [`Trajectory::derive`], for an OutOfMemory message.
const WHAT: &str = "the trajectory's output times";
const FIX: &str = "pass fewer output times (t_eval), or a shorter t_span";

impl Trajectory {
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Room for `n` more states.
    fn reserve_states(&mut self, n: usize) -> Result<()> {
        let k = self.ncoords;
        use crate::error::try_reserve;
        try_reserve(&mut self.t, n, WHAT, FIX)?;
        for v in [&mut self.q, &mut self.qd, &mut self.qdd] {
            try_reserve(v, n.saturating_mul(k), WHAT, FIX)?;
        }
        Ok(())
    }

    /// Room for `n` more rows of derived outputs.
    fn reserve_outputs(&mut self, n: usize) -> Result<()> {
        use crate::error::try_reserve;
        for v in [&mut self.p, &mut self.v, &mut self.a] {
            try_reserve(v, n.saturating_mul(12), WHAT, FIX)?;
        }
        for v in [&mut self.w, &mut self.r_h, &mut self.r_c] {
            try_reserve(v, n.saturating_mul(9), WHAT, FIX)?;
        }
        for v in [&mut self.d, &mut self.f_cam, &mut self.f_a2, &mut self.f_a1] {
            try_reserve(v, n.saturating_mul(3), WHAT, FIX)?;
        }
        for v in [&mut self.kinetic, &mut self.potential, &mut self.lock_index] {
            try_reserve(v, n, WHAT, FIX)?;
        }
        Ok(())
    }

    fn push_state(&mut self, t: f64, q: &[f64], qd: &[f64], qdd: &[f64]) -> Result<()> {
        if self.t.len() == self.t.capacity() {
            self.reserve_states(self.t.len().max(64))?;
        }
        self.t.push(t);
        self.q.extend_from_slice(q);
        self.qd.extend_from_slice(qd);
        self.qdd.extend_from_slice(qdd);
        Ok(())
    }

    fn push_outputs(&mut self, t: f64, o: &Outputs) -> Result<()> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let forces_ok = [&o.f_cam, &o.f_a2, &o.f_a1]
            .iter()
            .all(|f| finite(f.as_slice()));
        let motion_ok =
            o.p.iter()
                .chain(&o.v)
                .chain(&o.a)
                .all(|x| finite(x.as_slice()));
        if !(forces_ok && motion_ok && o.kinetic.is_finite() && o.potential.is_finite()) {
            return Err(CoreError::non_finite(
                "an output (positions, forces or energies)",
                t,
            ));
        }
        for i in 0..4 {
            self.p.extend_from_slice(o.p[i].as_slice());
            self.v.extend_from_slice(o.v[i].as_slice());
            self.a.extend_from_slice(o.a[i].as_slice());
        }
        for w in &o.w {
            self.w.extend_from_slice(w.as_slice());
        }
        for (m, dst) in [(&o.r_h, &mut self.r_h), (&o.r_c, &mut self.r_c)] {
            for r in 0..3 {
                for c in 0..3 {
                    dst.push(m[(r, c)]);
                }
            }
        }
        self.d.extend_from_slice(o.d.as_slice());
        self.kinetic.push(o.kinetic);
        self.potential.push(o.potential);
        self.f_cam.extend_from_slice(o.f_cam.as_slice());
        self.f_a2.extend_from_slice(o.f_a2.as_slice());
        self.f_a1.extend_from_slice(o.f_a1.as_slice());
        self.lock_index.push(o.lock_index);
        Ok(())
    }

    /// A cheap sufficient test that every derived output at the recorded states will be
    /// finite: the states and the handle's pose within bounds under which, for parameters in
    /// the ranges the core enforces (masses <= 1e6 kg, lengths <= 1e3 m, inertia entries <=
    /// 1e12, g <= 1e4, |h0| <= 1e6), no sum or product in docs/MODEL.md's outputs can overflow
    /// (rates and angular velocities <= 1e100, accelerations and positions <= 1e200: kinetic
    /// energies stay below ~1e215, forces below ~1e210). When it fails, [`Trajectory::derive`]
    /// must run to find out.
    pub fn outputs_surely_finite(&self, model: &Model) -> bool {
        const RATE: f64 = 1e100;
        const BIG: f64 = 1e200;
        let small = |v: &[f64], bound: f64| v.iter().all(|x| x.abs() <= bound);
        if !(small(&self.q, BIG) && small(&self.qd, RATE) && small(&self.qdd, BIG)) {
            return false;
        }
        let mag = |v: &crate::kernel::Vec3<f64>| v.0.abs().max(v.1.abs()).max(v.2.abs());
        let pose_ok = |t: f64| {
            let p = model.pose(t);
            mag(&p.p) <= BIG
                && mag(&p.v) <= RATE
                && mag(&p.a) <= BIG
                && mag(&p.w) <= RATE
                && mag(&p.alpha) <= BIG
        };
        matches!(model.base, crate::base::BaseMode::Fixed { .. })
            || self.t.iter().all(|&t| pose_ok(t))
    }

    /// Fill the derived outputs of docs/MODEL.md at every recorded state (in one pass; an
    /// output that is not finite is an IntegrationError).
    pub fn derive(&mut self, model: &Model) -> Result<()> {
        let (n, k) = (self.len(), self.ncoords);
        self.reserve_outputs(n)?;
        for i in 0..n {
            let s = i * k..(i + 1) * k;
            let o = outputs_at(
                model,
                self.t[i],
                &self.q[s.clone()],
                &self.qd[s.clone()],
                &self.qdd[s],
            )?;
            self.push_outputs(self.t[i], &o)?;
        }
        if let Some(log) = &self.control_log {
            let rec = crate::control::records(model, log, &self.t, &self.q, &self.qd, k)?;
            self.control = Some(rec);
        }
        Ok(())
    }
}

impl Trajectory {
    /// The motors' and controller's records at the output times (when the run has motors),
    /// and the run failed where one of them is not finite ([`Self::fail_non_finite_control`]).
    pub fn finish_control(&mut self, model: &Model) -> Result<()> {
        if let Some(log) = &self.control_log {
            let rec =
                crate::control::records(model, log, &self.t, &self.q, &self.qd, self.ncoords)?;
            self.control = Some(rec);
            self.fail_non_finite_control();
        }
        Ok(())
    }

    /// The rule of [`crate::control::CONTROL_OUTPUTS`]: a run whose motors' or controller's
    /// output is not finite at an output time has failed there (status -1, the output and its
    /// likely cause named; the first failure, so before one the integrator met later), its
    /// states and record kept up to the time before; the Monte Carlo lanes fail the same sample
    /// the same way.
    pub fn fail_non_finite_control(&mut self) {
        let Some((i, output)) = self
            .control
            .as_ref()
            .and_then(crate::control::first_non_finite)
        else {
            return;
        };
        let (t, k) = (self.t[i], self.ncoords);
        self.status = Some(Status::OutputNonFinite { t, output });
        self.t_final = t;
        self.t.truncate(i);
        for v in [&mut self.q, &mut self.qd, &mut self.qdd] {
            v.truncate(i * k);
        }
        if let Some(rec) = self.control.as_mut() {
            for v in [
                &mut rec.cmd,
                &mut rec.tau,
                &mut rec.friction,
                &mut rec.current,
                &mut rec.power,
                &mut rec.integral,
            ] {
                v.truncate(3 * i);
            }
            rec.saturated.truncate(3 * i);
            rec.att_error.truncate(i);
            rec.target_yaw.truncate(i);
        }
    }
}

/// The derived outputs at one state, `qdd` its accelerations.
pub fn outputs_at(model: &Model, t: f64, q: &[f64], qd: &[f64], qdd: &[f64]) -> Result<Outputs> {
    Ok(match model.ncoords() {
        3 => model.outputs::<3>(
            t,
            &SVector::from_column_slice(q),
            &SVector::from_column_slice(qd),
            &SVector::from_column_slice(qdd),
        ),
        _ => model.outputs::<4>(
            t,
            &SVector::from_column_slice(q),
            &SVector::from_column_slice(qd),
            &SVector::from_column_slice(qdd),
        ),
    })
}

/// A derived-output table at states `(t, q, qd)` that no run recorded (e.g. from a dense
/// solution): q'' from the model, then every output. `q`, `qd` are flat (n, k).
pub fn outputs_table(model: &Model, t: &[f64], q: &[f64], qd: &[f64]) -> Result<Trajectory> {
    let k = model.ncoords();
    if q.len() != t.len() * k || qd.len() != t.len() * k {
        return Err(CoreError::invalid(
            "states",
            format!(
                "{} times, {} q and {} qd values",
                t.len(),
                q.len(),
                qd.len()
            ),
            format!("give {k} coordinates and {k} rates per time"),
        ));
    }
    let mut tr = Trajectory {
        ncoords: k,
        ..Default::default()
    };
    tr.reserve_states(t.len())?;
    for (i, &ti) in t.iter().enumerate() {
        let s = i * k..(i + 1) * k;
        let qdd = accel_slices(model, ti, &q[s.clone()], &qd[s.clone()])?;
        tr.push_state(ti, &q[s.clone()], &qd[s], &qdd)?;
    }
    tr.derive(model)?;
    Ok(tr)
}

/// q'' at one state given as slices.
fn accel_slices(model: &Model, t: f64, q: &[f64], qd: &[f64]) -> Result<Vec<f64>> {
    Ok(match model.ncoords() {
        3 => model
            .accel::<3>(
                t,
                &SVector::from_column_slice(q),
                &SVector::from_column_slice(qd),
            )?
            .as_slice()
            .to_vec(),
        _ => model
            .accel::<4>(
                t,
                &SVector::from_column_slice(q),
                &SVector::from_column_slice(qd),
            )?
            .as_slice()
            .to_vec(),
    })
}

/// One joint-stop impact: the joint hit `limit` at `t` with rate `rate_before`, and left with
/// `rate_after = -e rate_before`; the kinetic energy fell by `energy_lost` (J).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impact {
    pub t: f64,
    pub joint: usize,
    pub limit: f64,
    pub rate_before: f64,
    pub rate_after: f64,
    pub energy_lost: f64,
}

/// Every accepted step's interpolant, in time order: `ts` are the n + 1 step boundaries (the
/// last one where the run ended, which a terminal event may put inside its step), `hs` the
/// steps' own lengths, and `data` holds per step the state at its start, then its coefficient
/// rows (4 for RK45, 7 for DOP853), each `dim` long. Evaluated like scipy's `OdeSolution`.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseSolution {
    pub method: Method,
    pub dim: usize,
    pub ts: Vec<f64>,
    pub hs: Vec<f64>,
    pub data: Vec<f64>,
}

impl DenseSolution {
    fn new(method: Method, dim: usize) -> Self {
        DenseSolution {
            method,
            dim,
            ts: vec![],
            hs: vec![],
            data: vec![],
        }
    }

    fn push<const D: usize>(&mut self, i: &Interp<D>, t_end: f64) -> Result<()> {
        let (y_old, rows) = i.rows();
        let (what, fix) = (
            "the dense output",
            "integrate a shorter t_span, or without dense_output",
        );
        let w = self.dim;
        crate::error::try_reserve(&mut self.data, w * (1 + rows.len()), what, fix)?;
        if self.ts.is_empty() {
            self.ts.push(i.t_old());
        }
        self.ts.push(t_end);
        self.hs.push(i.t() - i.t_old());
        // The first `dim` components: [q, q'] (a continuous controller's states are not
        // given out).
        self.data.extend_from_slice(&y_old[..w]);
        for r in rows {
            self.data.extend_from_slice(&r[..w]);
        }
        Ok(())
    }

    /// One step of length zero at `t` holding the state `y` (a run that took no step).
    fn push_constant<const D: usize>(&mut self, t: f64, y: &[f64; D]) -> Result<()> {
        let i = match self.method {
            Method::Rk45 => Interp::Rk45 {
                t_old: t,
                h: 0.0,
                y_old: *y,
                q: [[0.0; D]; 4],
            },
            Method::Dop853 => Interp::Dop853 {
                t_old: t,
                h: 0.0,
                y_old: *y,
                f: [[0.0; D]; 7],
            },
        };
        self.push(&i, t)
    }

    /// Number of steps.
    pub fn n_segments(&self) -> usize {
        self.hs.len()
    }

    /// The step that holds `t`, as scipy's `OdeSolution` picks it: at a boundary the earlier
    /// step in the direction of integration; beyond the ends, the first or last step.
    pub fn segment(&self, t: f64) -> usize {
        let n = self.n_segments();
        if self.ts[n] >= self.ts[0] {
            let ind = self.ts.partition_point(|&b| b < t);
            ind.saturating_sub(1).min(n - 1)
        } else {
            let ind = n + 1 - self.ts.partition_point(|&b| b > t);
            n - 1 - ind.saturating_sub(1).min(n - 1)
        }
    }

    /// The state at `t` into `out` (`dim` values; NaN for a solution without steps).
    pub fn eval_into(&self, t: f64, out: &mut [f64]) {
        if self.n_segments() == 0 {
            out.fill(f64::NAN);
            return;
        }
        let seg = self.segment(t);
        match self.dim {
            6 => out.copy_from_slice(&self.interp::<6>(seg).eval(t)),
            8 => out.copy_from_slice(&self.interp::<8>(seg).eval(t)),
            d => unreachable!("states have 6 or 8 components, not {d}"),
        }
    }

    /// Step `seg`'s interpolant.
    fn interp<const D: usize>(&self, seg: usize) -> Interp<D> {
        let w = D * (1 + self.method.dense_rows());
        let block = &self.data[seg * w..(seg + 1) * w];
        let row = |r: usize| -> [f64; D] { std::array::from_fn(|c| block[D * r + c]) };
        let (t_old, h, y_old) = (self.ts[seg], self.hs[seg], row(0));
        match self.method {
            Method::Rk45 => Interp::Rk45 {
                t_old,
                h,
                y_old,
                q: std::array::from_fn(|r| row(r + 1)),
            },
            Method::Dop853 => Interp::Dop853 {
                t_old,
                h,
                y_old,
                f: std::array::from_fn(|r| row(r + 1)),
            },
        }
    }
}
/// Check the initial state's length and finiteness.
pub fn validate_initial_state(model: &Model, q0: &[f64], qd0: &[f64]) -> Result<()> {
    validate_state(model, "q0", q0)?;
    validate_state(model, "qd0", qd0)
}

/// One state vector (`name` as the user knows it): one finite value per coordinate.
pub fn validate_state(model: &Model, name: &str, v: &[f64]) -> Result<()> {
    let n = model.ncoords();
    if v.len() != n {
        return Err(CoreError::invalid(
            name,
            format!("{} values", v.len()),
            format!(
                "the {} base has {n} coordinates ({}); give {n} values",
                model.base.kind(),
                model.coordinate_names().join(", ")
            ),
        ));
    }
    if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(CoreError::invalid(
            format!("{name}[{i}] ({})", model.coordinate_names()[i]),
            x,
            "must be finite",
        ));
    }
    Ok(())
}

/// An event function `g(t, y)` of the state `y = [q, qd]`; its events are where it crosses 0.
pub type EventFn<'a> = Box<dyn FnMut(f64, &[f64]) -> Result<f64> + Send + 'a>;

/// One event, with the semantics of scipy's `solve_ivp(events=...)`.
pub struct Event<'a> {
    pub g: EventFn<'a>,
    /// Stop the run at this many occurrences (scipy's `terminal`: True is 1); None: never.
    pub terminal: Option<usize>,
    /// Only zeros crossed in this direction count: > 0 rising, < 0 falling, 0 either.
    pub direction: f64,
}

/// A built-in event with its count and direction, as a batch's samples share it: each
/// sample's run makes its own [`Event`] from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventDef {
    pub kind: EventKind,
    pub terminal: Option<usize>,
    pub direction: f64,
}

impl EventDef {
    /// The event on `model` (`stops` are the run's joint stops).
    pub fn event<'a>(&self, model: &'a Model, stops: &[JointStop]) -> Result<Event<'a>> {
        Ok(Event {
            g: self.kind.function(model, stops)?,
            terminal: self.terminal,
            direction: self.direction,
        })
    }
}

/// Event functions evaluated in Rust (no call into Python per step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EventKind {
    /// `q[index] - value`: a coordinate crossing a value.
    Coordinate { index: usize, value: f64 },
    /// `qd[index] - value`: a rate crossing a value.
    Rate { index: usize, value: f64 },
    /// `|sin phi| - value`: the lock index crossing a value (falling: approaching the lock).
    LockIndex { value: f64 },
    /// `(angle between the camera's pointing direction and its direction at the start) -
    /// angle`: rising when the camera deviates more than `angle` (rad) from where it pointed.
    CameraDeviation { angle: f64 },
    /// `(q_j - lower) (upper - q_j)` of joint stop `stop`: falls through 0 when the joint
    /// reaches either limit.
    JointStop { stop: usize },
}

impl EventKind {
    /// The built-in event of a name (`gimbal_rs.events`' kinds), with its index and value.
    pub fn named(kind: &str, index: usize, value: f64) -> Option<EventKind> {
        Some(match kind {
            "coordinate" => EventKind::Coordinate { index, value },
            "rate" => EventKind::Rate { index, value },
            "lock_index" => EventKind::LockIndex { value },
            "camera_deviation" => EventKind::CameraDeviation { angle: value },
            "joint_stop" => EventKind::JointStop { stop: index },
            _ => return None,
        })
    }

    /// The event function on `model` (`stops` are the run's joint stops).
    pub fn function<'a>(self, model: &'a Model, stops: &[JointStop]) -> Result<EventFn<'a>> {
        let k = model.ncoords();
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(CoreError::invalid(name, v, "must be finite"))
            }
        };
        let index = |i: usize| {
            if i < k {
                Ok(())
            } else {
                Err(CoreError::invalid(
                    "event coordinate",
                    i,
                    format!(
                        "this base has {k} coordinates ({}): give an index below {k}",
                        model.coordinate_names().join(", ")
                    ),
                ))
            }
        };
        Ok(match self {
            EventKind::Coordinate { index: i, value } => {
                index(i)?;
                finite("event value", value)?;
                Box::new(move |_, y| Ok(y[i] - value))
            }
            EventKind::Rate { index: i, value } => {
                index(i)?;
                finite("event value", value)?;
                Box::new(move |_, y| Ok(y[k + i] - value))
            }
            EventKind::LockIndex { value } => {
                finite("lock index value", value)?;
                Box::new(move |_, y| Ok(y[1].sin().abs() - value))
            }
            EventKind::CameraDeviation { angle } => {
                if !(angle > 0.0 && angle <= std::f64::consts::PI) {
                    return Err(CoreError::invalid(
                        "camera deviation angle",
                        angle,
                        "must be in (0, pi] rad",
                    ));
                }
                let mut d0: Option<[f64; 3]> = None;
                Box::new(move |t, y| {
                    let d = pointing(model, t, y);
                    let d0 = *d0.get_or_insert(d);
                    let cross = [
                        d[1] * d0[2] - d[2] * d0[1],
                        d[2] * d0[0] - d[0] * d0[2],
                        d[0] * d0[1] - d[1] * d0[0],
                    ];
                    let sin =
                        (cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]).sqrt();
                    let cos = d[0] * d0[0] + d[1] * d0[1] + d[2] * d0[2];
                    Ok(sin.atan2(cos) - angle)
                })
            }
            EventKind::JointStop { stop } => {
                let s = *stops.get(stop).ok_or_else(|| {
                    CoreError::invalid(
                        "joint stop event",
                        stop,
                        format!("this run has {} joint stops", stops.len()),
                    )
                })?;
                Box::new(move |_, y| Ok((y[s.joint] - s.lower) * (s.upper - y[s.joint])))
            }
        })
    }
}

/// The camera's pointing direction x_C at the state `y`.
fn pointing(model: &Model, t: f64, y: &[f64]) -> [f64; 3] {
    let k = model.ncoords();
    let r = match k {
        3 => {
            model
                .kinematics::<3>(
                    t,
                    &SVector::from_column_slice(&y[..3]),
                    &SVector::from_column_slice(&y[3..6]),
                )
                .r[3]
        }
        _ => {
            model
                .kinematics::<4>(
                    t,
                    &SVector::from_column_slice(&y[..4]),
                    &SVector::from_column_slice(&y[4..8]),
                )
                .r[3]
        }
    };
    [r[(0, 0)], r[(1, 0)], r[(2, 0)]]
}

/// Angle limits of one joint (rho, phi or psi: 0, 1, 2): when the joint reaches a limit an
/// impulse along its coordinate reverses its rate, scaled by the coefficient of restitution
/// `restitution` in (0, 1] (the coupled rates change with it, see `impact_jump`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointStop {
    pub joint: usize,
    pub lower: f64,
    pub upper: f64,
    pub restitution: f64,
}

/// A stop as the Python layer gives it: `(joint, lower, upper, restitution)`.
impl From<(usize, f64, f64, f64)> for JointStop {
    fn from((joint, lower, upper, restitution): (usize, f64, f64, f64)) -> Self {
        JointStop {
            joint,
            lower,
            upper,
            restitution,
        }
    }
}

impl JointStop {
    fn validate(&self, q0: &[f64]) -> Result<()> {
        let name = |i: usize| ["rho", "phi", "psi"].get(i).copied().unwrap_or("?");
        // Named as the Python API's JointStop(joint, lower, upper, restitution) fields.
        if self.joint > 2 {
            return Err(CoreError::invalid(
                "JointStop.joint",
                self.joint,
                "must be 0 (rho), 1 (phi) or 2 (psi)",
            ));
        }
        let j = name(self.joint);
        if !(self.lower < self.upper) || !self.lower.is_finite() || !self.upper.is_finite() {
            return Err(CoreError::invalid(
                format!("JointStop.lower, JointStop.upper (joint {j})"),
                format!("[{}, {}]", exact(self.lower), exact(self.upper)),
                "give finite limits lower < upper (rad)",
            ));
        }
        if !(self.restitution > 0.0 && self.restitution <= 1.0) {
            return Err(CoreError::invalid(
                format!("JointStop.restitution (joint {j})"),
                self.restitution,
                "must be in (0, 1] (1: elastic, energy conserved; smaller: energy lost at impact)",
            ));
        }
        let q = q0[self.joint];
        if !(q >= self.lower && q <= self.upper) {
            return Err(CoreError::invalid(
                format!("q0[{}] ({j})", self.joint),
                q,
                format!(
                    "starts outside its joint stop [{}, {}]",
                    exact(self.lower),
                    exact(self.upper)
                ),
            ));
        }
        Ok(())
    }
}

/// scipy's `brentq` (Brent 1973, as in scipy's `brentq.c`): a root of `f` in `[a, b]`, where
/// `f(a)` and `f(b)` differ in sign or one is zero.
pub fn brentq(
    mut f: impl FnMut(f64) -> Result<f64>,
    a: f64,
    b: f64,
    xtol: f64,
    rtol: f64,
    maxiter: usize,
) -> Result<f64> {
    let (mut xpre, mut xcur) = (a, b);
    let (mut xblk, mut fblk, mut spre, mut scur) = (0.0, 0.0, 0.0, 0.0);
    let mut fpre = f(xpre)?;
    let mut fcur = f(xcur)?;
    if fpre == 0.0 {
        return Ok(xpre);
    }
    if fcur == 0.0 {
        return Ok(xcur);
    }
    for _ in 0..maxiter {
        if fpre != 0.0 && fcur != 0.0 && (fpre.is_sign_negative() != fcur.is_sign_negative()) {
            xblk = xpre;
            fblk = fpre;
            spre = xcur - xpre;
            scur = spre;
        }
        if fblk.abs() < fcur.abs() {
            xpre = xcur;
            xcur = xblk;
            xblk = xpre;
            fpre = fcur;
            fcur = fblk;
            fblk = fpre;
        }
        let delta = (xtol + rtol * xcur.abs()) / 2.0;
        let sbis = (xblk - xcur) / 2.0;
        if fcur == 0.0 || sbis.abs() < delta {
            return Ok(xcur);
        }
        if spre.abs() > delta && fcur.abs() < fpre.abs() {
            let stry = if xpre == xblk {
                // interpolate
                -fcur * (xcur - xpre) / (fcur - fpre)
            } else {
                // extrapolate
                let dpre = (fpre - fcur) / (xpre - xcur);
                let dblk = (fblk - fcur) / (xblk - xcur);
                -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            };
            if 2.0 * stry.abs() < spre.abs().min(3.0 * sbis.abs() - delta) {
                spre = scur;
                scur = stry;
            } else {
                spre = sbis;
                scur = sbis;
            }
        } else {
            spre = sbis;
            scur = sbis;
        }
        xpre = xcur;
        fpre = fcur;
        if scur.abs() > delta {
            xcur += scur;
        } else {
            xcur += if sbis > 0.0 { delta } else { -delta };
        }
        fcur = f(xcur)?;
    }
    Ok(xcur)
}

/// scipy's `find_active_events`: the indices whose sign change between `g` and `g_new` counts
/// for their direction.
fn active(g: &[f64], g_new: &[f64], direction: impl Fn(usize) -> f64) -> Vec<usize> {
    (0..g.len())
        .filter(|&i| {
            let up = g[i] <= 0.0 && g_new[i] >= 0.0;
            let down = g[i] >= 0.0 && g_new[i] <= 0.0;
            let d = direction(i);
            (up && d > 0.0) || (down && d < 0.0) || ((up || down) && d == 0.0)
        })
        .collect()
}

/// scipy's tolerance for event roots (`solve_event_equation`).
const ROOT_TOL: f64 = 4.0 * f64::EPSILON;

/// Why an observed segment stopped.
#[derive(Debug, Clone, Copy)]
enum Hit {
    Terminal,
    Impact { stop: usize, limit: f64 },
}

/// The [`Observer`] of a run: events, joint stops, dense output.
struct Tracker<'m> {
    /// The state's components that events read and give out: [q, q'] (a continuous
    /// controller's states follow them in the solver's state).
    width: usize,
    events: Vec<Event<'m>>,
    g: Vec<f64>,
    count: Vec<usize>,
    t_events: Vec<Vec<f64>>,
    y_events: Vec<Vec<f64>>,
    stops: Vec<JointStop>,
    gs: Vec<f64>,
    /// The functions at the end of the step (kept to reuse their room).
    g_new: Vec<f64>,
    gs_new: Vec<f64>,
    dense: Option<DenseSolution>,
    hit: Option<Hit>,
}

impl<'m> Tracker<'m> {
    fn new(
        width: usize,
        events: Vec<Event<'m>>,
        stops: Vec<JointStop>,
        dense: Option<DenseSolution>,
    ) -> Self {
        let n = events.len();
        Tracker {
            width,
            events,
            g: vec![0.0; n],
            count: vec![0; n],
            t_events: vec![vec![]; n],
            y_events: vec![vec![]; n],
            stops,
            gs: vec![],
            g_new: vec![],
            gs_new: vec![],
            dense,
            hit: None,
        }
    }

    fn idle(&self) -> bool {
        self.events.is_empty() && self.stops.is_empty() && self.dense.is_none()
    }

    /// The event functions at `(t, y)` into `out`.
    fn eval_g(&mut self, t: f64, y: &[f64], out: &mut Vec<f64>) -> Result<()> {
        out.clear();
        let y = &y[..self.width];
        for (i, e) in self.events.iter_mut().enumerate() {
            let v = (e.g)(t, y)?;
            if !v.is_finite() {
                return Err(CoreError::invalid(
                    format!("event {i}"),
                    v,
                    format!("its function returned a non-finite value at t = {}", g(t)),
                ));
            }
            out.push(v);
        }
        Ok(())
    }

    /// The stops' functions into `out`: `q - lower` and `upper - q` per stop, both falling at
    /// a contact.
    fn eval_stops(&self, y: &[f64], out: &mut Vec<f64>) {
        out.clear();
        out.extend(
            self.stops
                .iter()
                .flat_map(|s| [y[s.joint] - s.lower, s.upper - y[s.joint]]),
        );
    }

    fn stop_fn(&self, i: usize, y: &[f64]) -> f64 {
        let s = &self.stops[i / 2];
        if i % 2 == 0 {
            y[s.joint] - s.lower
        } else {
            s.upper - y[s.joint]
        }
    }
}

impl<const D: usize> Observer<D> for Tracker<'_> {
    fn start(&mut self, t0: f64, y0: &[f64; D]) -> Result<()> {
        let mut g = std::mem::take(&mut self.g);
        self.eval_g(t0, y0, &mut g)?;
        self.g = g;
        let mut gs = std::mem::take(&mut self.gs);
        self.eval_stops(y0, &mut gs);
        self.gs = gs;
        Ok(())
    }

    fn step(
        &mut self,
        t: f64,
        y: &[f64; D],
        interp: &mut dyn FnMut() -> Result<Interp<D>>,
    ) -> Result<Option<f64>> {
        let (mut g_new, mut gs_new) = (
            std::mem::take(&mut self.g_new),
            std::mem::take(&mut self.gs_new),
        );
        self.eval_g(t, y, &mut g_new)?;
        self.eval_stops(y, &mut gs_new);
        // (No crossing allocates nothing here.)
        let user = active(&self.g, &g_new, |i| self.events[i].direction);
        let contacts = active(&self.gs, &gs_new, |_| -1.0);
        // The step's end is the next step's start.
        self.g_new = std::mem::replace(&mut self.g, g_new);
        self.gs_new = std::mem::replace(&mut self.gs, gs_new);
        if user.is_empty() && contacts.is_empty() {
            if let Some(d) = self.dense.as_mut() {
                d.push(&interp()?, t)?;
            }
            return Ok(None);
        }
        let it = interp()?;
        let t_old = it.t_old();
        let forward = t > t_old;
        let earlier = |a: f64, b: f64| if forward { a < b } else { a > b };
        // The first contact with a stop ends the step there.
        let mut impact: Option<(f64, usize)> = None;
        for &i in &contacts {
            let r = brentq(
                |tt| Ok(self.stop_fn(i, &it.eval(tt))),
                t_old,
                t,
                ROOT_TOL,
                ROOT_TOL,
                100,
            )?;
            if impact.is_none_or(|(ri, _)| earlier(r, ri)) {
                impact = Some((r, i));
            }
        }
        // Events up to it (one located within the root tolerance of the contact counts).
        let mut found: Vec<(usize, f64)> = vec![];
        for &e in &user {
            let g = &mut self.events[e].g;
            let w = self.width;
            let r = brentq(
                |tt| g(tt, &it.eval(tt)[..w]),
                t_old,
                t,
                ROOT_TOL,
                ROOT_TOL,
                100,
            )?;
            let after = impact.is_some_and(|(ri, _)| {
                earlier(
                    ri + (if forward { 1.0 } else { -1.0 }) * 8.0 * ROOT_TOL * ri.abs().max(1.0),
                    r,
                )
            });
            if !after {
                found.push((e, r));
            }
        }
        for &(e, _) in &found {
            self.count[e] += 1;
        }
        // scipy's handle_events: when some event reaches its count, the run ends at the first
        // such one in time, and only the events up to it are recorded.
        let reached =
            |e: usize, c: &[usize], ev: &[Event]| ev[e].terminal.is_some_and(|m| c[e] >= m);
        let mut terminal_at: Option<f64> = None;
        if found
            .iter()
            .any(|&(e, _)| reached(e, &self.count, &self.events))
        {
            found.sort_by(|a, b| {
                if forward {
                    a.1.total_cmp(&b.1)
                } else {
                    b.1.total_cmp(&a.1)
                }
            });
            let k = found
                .iter()
                .position(|&(e, _)| reached(e, &self.count, &self.events))
                .expect("a terminal event");
            found.truncate(k + 1);
            terminal_at = Some(found[k].1);
        }
        for &(e, r) in &found {
            self.t_events[e].push(r);
            self.y_events[e].extend_from_slice(&it.eval(r)[..self.width]);
        }
        let stop = match (terminal_at, impact) {
            (Some(tt), _) => {
                self.hit = Some(Hit::Terminal);
                Some(tt)
            }
            (None, Some((tc, i))) => {
                let s = &self.stops[i / 2];
                let limit = if i % 2 == 0 { s.lower } else { s.upper };
                self.hit = Some(Hit::Impact { stop: i / 2, limit });
                Some(tc)
            }
            (None, None) => None,
        };
        if let Some(d) = self.dense.as_mut() {
            d.push(&it, stop.unwrap_or(t))?;
        }
        Ok(stop)
    }
}

/// What a run does beyond integrating: events, joint stops, keeping the interpolants.
#[derive(Default)]
pub struct RunOptions<'a> {
    pub events: Vec<Event<'a>>,
    pub stops: Vec<JointStop>,
    pub dense_output: bool,
}

/// What a run found beyond its output states.
#[derive(Debug, Clone, Default)]
pub struct RunRecord {
    pub t_events: Vec<Vec<f64>>,
    pub y_events: Vec<Vec<f64>>,
    pub impacts: Vec<Impact>,
    pub dense: Option<DenseSolution>,
    pub control: Option<crate::control::Log>,
}

/// Integrate and call `sink(t, q, qd, qdd)` at each output time (`t_eval`, or every step).
/// This is the building block for runs that keep only statistics (Monte Carlo).
pub fn simulate_with<S>(
    model: &Model,
    q0: &[f64],
    qd0: &[f64],
    t_span: (f64, f64),
    t_eval: Option<&[f64]>,
    opts: &SolverOptions,
    cancel: Option<&dyn Cancel>,
    sink: S,
) -> Result<SolveReport>
where
    S: FnMut(f64, &[f64], &[f64], &[f64]) -> Result<()>,
{
    let (report, _) = simulate_observed(
        model,
        q0,
        qd0,
        t_span,
        t_eval,
        opts,
        cancel,
        RunOptions::default(),
        sink,
    )?;
    Ok(report)
}

/// [`simulate_with`] with events, joint stops and dense output ([`RunOptions`]).
pub fn simulate_observed<S>(
    model: &Model,
    q0: &[f64],
    qd0: &[f64],
    t_span: (f64, f64),
    t_eval: Option<&[f64]>,
    opts: &SolverOptions,
    cancel: Option<&dyn Cancel>,
    run_opts: RunOptions<'_>,
    sink: S,
) -> Result<(SolveReport, RunRecord)>
where
    S: FnMut(f64, &[f64], &[f64], &[f64]) -> Result<()>,
{
    validate_initial_state(model, q0, qd0)?;
    for s in &run_opts.stops {
        s.validate(q0)?;
    }
    // A continuous controller's integrators and follow filter are states of the ODE.
    let extra = model.control.as_ref().map_or(0, |c| c.continuous_states());
    match (model.ncoords(), extra) {
        (3, 0) => run::<3, 6, S>(model, q0, qd0, t_span, t_eval, opts, cancel, run_opts, sink),
        (4, 0) => run::<4, 8, S>(model, q0, qd0, t_span, t_eval, opts, cancel, run_opts, sink),
        (3, CONTINUOUS_STATES) => {
            run::<3, 10, S>(model, q0, qd0, t_span, t_eval, opts, cancel, run_opts, sink)
        }
        (4, CONTINUOUS_STATES) => {
            run::<4, 12, S>(model, q0, qd0, t_span, t_eval, opts, cancel, run_opts, sink)
        }
        (n, e) => unreachable!("{n} coordinates and {e} controller states"),
    }
}

/// The rate change of an impact at a joint stop (Newton's impact law for one contact): an
/// impulse `lambda` along the joint's coordinate changes the generalized momentum by `lambda
/// e_j`, so the rates by `lambda M^-1 e_j`, with `lambda` chosen so that the joint's rate
/// becomes `-e` times its value. Every coordinate coupled to the joint through M feels the
/// impulse; with e = 1 the kinetic energy is unchanged.
fn impact_jump<const N: usize>(
    model: &Model,
    t: f64,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    joint: usize,
    restitution: f64,
) -> Result<SVector<f64, N>> {
    let (m, _) = model.mass_and_forcing(t, q, qd);
    let mut unit = SVector::<f64, N>::zeros();
    unit[joint] = 1.0;
    let x = model.solve(t, &m, &unit)?;
    let lambda = -(1.0 + restitution) * qd[joint] / x[joint];
    Ok(x * lambda)
}

/// The state `[q, qd, z]` as one array (`z` a continuous controller's states, or empty).
fn arr_of<const D: usize>(q: &[f64], qd: &[f64], z: &[f64]) -> [f64; D] {
    let n = q.len();
    std::array::from_fn(|i| match i {
        i if i < n => q[i],
        i if i < 2 * n => qd[i - n],
        i => z[i - 2 * n],
    })
}

/// Kinetic energy at a state (q'' does not enter it).
fn kinetic(model: &Model, t: f64, q: &[f64], qd: &[f64]) -> Result<f64> {
    let zero = vec![0.0; q.len()];
    Ok(outputs_at(model, t, q, qd, &zero)?.kinetic)
}

#[allow(clippy::too_many_arguments)]
fn run<const N: usize, const D: usize, S>(
    model: &Model,
    q0: &[f64],
    qd0: &[f64],
    t_span: (f64, f64),
    t_eval: Option<&[f64]>,
    opts: &SolverOptions,
    cancel: Option<&dyn Cancel>,
    run_opts: RunOptions<'_>,
    mut sink: S,
) -> Result<(SolveReport, RunRecord)>
where
    S: FnMut(f64, &[f64], &[f64], &[f64]) -> Result<()>,
{
    // [q, q'] and a continuous controller's states z (integrators, follow heading), if any.
    let extra = D - 2 * N;
    assert!(extra == 0 || extra == CONTINUOUS_STATES);
    let (t_start, t_end) = t_span;
    let dir = if t_end >= t_start { 1.0 } else { -1.0 };
    if let Some(te) = t_eval {
        crate::dopri5::validate_t_eval(te, t_start, t_end)?;
    }
    // One solver for every segment (its options checked here, once). A continuous
    // controller's states take the tightest atol of the angles (its integrators are of angle
    // errors, the follow filter's is a heading); the user's options are checked for [q, q'].
    let mut solver = if extra > 0 && opts.atol.len() != 1 {
        opts.validate(2 * N)?;
        let a = opts.atol[..N].iter().copied().fold(f64::INFINITY, f64::min);
        let mut o = opts.clone();
        o.atol.extend(std::iter::repeat_n(a, extra));
        Solver::<D>::new(&o)?
    } else {
        Solver::<D>::new(opts)?
    };
    if let Some(h) = opts.first_step {
        if t_end != t_start && h > (t_end - t_start).abs() {
            return Err(crate::CoreError::invalid(
                "first_step",
                h,
                "must not exceed the length of t_span",
            ));
        }
    }
    // An initial state whose M, f or q'' overflow is an error, not a step to reject.
    model.accel(
        t_start,
        &SVector::<f64, N>::from_column_slice(q0),
        &SVector::<f64, N>::from_column_slice(qd0),
    )?;
    // The controller's state and held command (restarts at its sample instants come with the
    // breakpoints).
    let rt = crate::control::Runtime::new(model, t_start, t_end, q0, qd0)?;
    let z0 = rt.law_state().continuous();
    let mut y = SVector::<f64, D>::from(arr_of::<D>(q0, qd0, &z0[..extra]));
    // The one-state cache: the frames and M of the state where a segment ends (its restart and
    // a controller's sample read it again), and the hand's pose at a step's end time (its last
    // two stages read it). Other evaluations do not touch it (its keys and copies would cost
    // ~5 % of an evaluation for nothing); every depth gives the same bits.
    let cache = std::cell::RefCell::new(crate::model::EomCache::<N>::new());
    let accel = |keep: Keep, t: f64, q: &SVector<f64, N>, qd: &SVector<f64, N>| {
        rt.accel_isa(&mut cache.borrow_mut(), keep, t, q, qd)
    };
    let dense = run_opts
        .dense_output
        .then(|| DenseSolution::new(opts.method, 2 * N));
    let mut tracker = Tracker::new(2 * N, run_opts.events, run_opts.stops, dense);
    let observe = !tracker.idle();
    let mut impacts: Vec<Impact> = vec![];
    // Forces and torques that jump split the run into segments, each integrated afresh, so that
    // no step straddles a discontinuity (scipy users do the same by hand); a joint-stop impact
    // restarts the current segment from the contact with the joint's rate reversed.
    let mut ends = model.breakpoints(t_start, t_end);
    // Without a jumping profile the ends are a sampled controller's instants, where nothing
    // read at t jumps: the steps read t itself there, and the restart finds its state cached.
    let jumps = model.profiles_jump();
    ends.push(t_end);
    let mut report: Option<SolveReport> = None;
    let mut seg_start = t_start;
    let mut next_eval = 0usize;
    let mut bi = 0usize;
    let mut segments = 0usize;
    while bi < ends.len() {
        let seg_end = ends[bi];
        let last = bi + 1 == ends.len();
        // max_steps caps the run's step attempts over all its segments: a run that has spent
        // them stops where the next segment would start (as one solve stops when it has).
        let used = report
            .as_ref()
            .map_or(0, |r| r.stats.n_accepted + r.stats.n_rejected);
        if used >= opts.max_steps {
            let r = report.as_mut().expect("a segment ran");
            r.status = Status::TooManySteps {
                t: seg_start,
                max_steps: opts.max_steps,
            };
            break;
        }
        rt.sample_cached(
            &mut cache.borrow_mut(),
            seg_start,
            &SVector::<f64, N>::from_column_slice(&y.as_slice()[..N]),
            &SVector::<f64, N>::from_column_slice(&y.as_slice()[N..2 * N]),
        )?;
        // At a segment's far end a jumping profile is read just before the jump.
        let clamp = |t: f64| -> f64 {
            if jumps && !last && dir * (t - seg_end) >= 0.0 {
                if dir > 0.0 {
                    seg_end.next_down()
                } else {
                    seg_end.next_up()
                }
            } else {
                t
            }
        };
        let rhs = |stage: Stage, t: f64, y: &SVector<f64, D>| -> Result<SVector<f64, D>> {
            let q = SVector::<f64, N>::from_column_slice(&y.as_slice()[..N]);
            let qd = SVector::<f64, N>::from_column_slice(&y.as_slice()[N..2 * N]);
            if extra > 0 {
                rt.set_continuous(&y.as_slice()[2 * N..]);
            }
            let keep = match stage {
                Stage::Inner => Keep::Nothing,
                Stage::AtEnd | Stage::New => Keep::Pose,
                Stage::Final | Stage::Initial => Keep::State,
            };
            // A trial state that overflows gives NaN, which the solver rejects like any
            // non-finite trial (a smaller step, or status -1 "the motion blew up").
            let qdd = match accel(keep, clamp(t), &q, &qd) {
                Err(CoreError::Integration { .. }) => SVector::<f64, N>::repeat(f64::NAN),
                r => r?,
            };
            let mut out = SVector::<f64, D>::zeros();
            out.as_mut_slice()[..N].copy_from_slice(qd.as_slice());
            out.as_mut_slice()[N..2 * N].copy_from_slice(qdd.as_slice());
            if extra > 0 {
                out.as_mut_slice()[2 * N..].copy_from_slice(&rt.continuous_rates()[..extra]);
            }
            Ok(out)
        };
        let mut skip_first = segments > 0 && t_eval.is_none();
        let record = |t: f64, y: &SVector<f64, D>, dy: Option<&SVector<f64, D>>| -> Result<()> {
            if std::mem::take(&mut skip_first) {
                return Ok(()); // the previous segment already reported its end point
            }
            let q = SVector::<f64, N>::from_column_slice(&y.as_slice()[..N]);
            let qd = SVector::<f64, N>::from_column_slice(&y.as_slice()[N..2 * N]);
            if extra > 0 {
                rt.set_continuous(&y.as_slice()[2 * N..]);
                rt.log_continuous(&y.as_slice()[2 * N..]);
            }
            // At step ends the solver's FSAL derivative already holds q''; but a segment's far
            // end read its jumping profile from the left, and outputs there take the new value.
            let qdd = match dy {
                Some(d) if last || !jumps || t != seg_end => {
                    SVector::<f64, N>::from_column_slice(&d.as_slice()[N..2 * N])
                }
                // The restart at the segment's end reads the same state (and a sample).
                _ if t == seg_end => accel(Keep::State, t, &q, &qd)?,
                _ => accel(Keep::Nothing, t, &q, &qd)?,
            };
            sink(t, q.as_slice(), qd.as_slice(), qdd.as_slice())
        };
        let seg_eval = t_eval.map(|te| {
            let mut upto = next_eval;
            while upto < te.len() && dir * (te[upto] - seg_end) <= 0.0 {
                upto += 1;
            }
            &te[next_eval..upto]
        });
        // Each segment is a fresh solve with the run's options, the step budget left and its
        // first step: the user's starts the run; restarts after a jump choose their own, and a
        // first segment shorter than the step is simply taken whole.
        // (A zero-length span takes no step: its first_step is moot.)
        let first_step = match opts.first_step {
            Some(h) if segments == 0 && seg_end != seg_start => {
                Some(h.min((seg_end - seg_start).abs()))
            }
            // A control sample's restart tries its interval whole (only q'' jumped there).
            _ => rt.first_step(seg_start, seg_end, opts.max_step),
        };
        let budget = Budget {
            first_step,
            max_steps: opts.max_steps - used,
            limit: opts.max_steps,
        };
        let observer: Option<&mut dyn Observer<D>> =
            if observe { Some(&mut tracker) } else { None };
        let rep = solve_from(
            &mut solver,
            rhs,
            seg_start,
            y,
            seg_end,
            budget,
            seg_eval,
            cancel,
            record,
            observer,
        )?;
        segments += 1;
        y = SVector::<f64, D>::from_column_slice(&rep.y_final);
        let status = rep.status.clone();
        let t_stop = rep.t_final;
        report = Some(match report {
            None => rep,
            Some(prev) => SolveReport {
                stats: Stats {
                    nfev: prev.stats.nfev + rep.stats.nfev,
                    n_accepted: prev.stats.n_accepted + rep.stats.n_accepted,
                    n_rejected: prev.stats.n_rejected + rep.stats.n_rejected,
                },
                ..rep
            },
        });
        if let Some(te) = t_eval {
            // Output times up to where this segment ended were given out.
            while next_eval < te.len() && dir * (te[next_eval] - t_stop) <= 0.0 {
                next_eval += 1;
            }
        }
        match status {
            Status::Success => {
                seg_start = seg_end;
                bi += 1;
            }
            Status::Terminated { t } => match tracker.hit.take() {
                Some(Hit::Impact { stop, limit }) => {
                    let s = tracker.stops[stop];
                    let r = report.as_mut().expect("a segment ran");
                    if t == seg_start && segments > 1 {
                        // No progress since the last restart: the joint rests on its stop.
                        r.status = Status::RestingOnStop { t, joint: s.joint };
                        break;
                    }
                    let (q, qd) = (y.as_slice()[..N].to_vec(), y.as_slice()[N..2 * N].to_vec());
                    let before = kinetic(model, t, &q, &qd)?;
                    let rate = y[N + s.joint];
                    y[s.joint] = limit;
                    let q = SVector::<f64, N>::from_column_slice(&y.as_slice()[..N]);
                    let qd = SVector::<f64, N>::from_column_slice(&y.as_slice()[N..2 * N]);
                    let jump = impact_jump(model, t, &q, &qd, s.joint, s.restitution)?;
                    for c in 0..N {
                        y[N + c] += jump[c];
                    }
                    let after = kinetic(model, t, &y.as_slice()[..N], &y.as_slice()[N..2 * N])?;
                    impacts.push(Impact {
                        t,
                        joint: s.joint,
                        limit,
                        rate_before: rate,
                        rate_after: y[N + s.joint],
                        energy_lost: before - after,
                    });
                    r.status = Status::Success;
                    r.y_final = y.as_slice().to_vec();
                    seg_start = t;
                }
                _ => break,
            },
            _ => break,
        }
    }
    if let Some(d) = tracker.dense.as_mut() {
        if t_start == t_end && d.n_segments() == 0 {
            // A run of zero length takes no step; its solution is its start (as scipy's).
            d.push_constant(t_start, &arr_of::<D>(q0, qd0, &z0[..extra]))?;
        }
    }
    let record = RunRecord {
        t_events: std::mem::take(&mut tracker.t_events),
        y_events: std::mem::take(&mut tracker.y_events),
        impacts,
        dense: tracker.dense.take(),
        control: rt.into_log(),
    };
    Ok((report.expect("at least one segment"), record))
}

/// Integrate and keep the states (`t`, `q`, `qd`, `qdd`) at every output time, with the run's
/// events, impacts and dense output; [`Trajectory::derive`] adds the derived outputs.
pub fn integrate(
    model: &Model,
    q0: &[f64],
    qd0: &[f64],
    t_span: (f64, f64),
    t_eval: Option<&[f64]>,
    opts: &SolverOptions,
    cancel: Option<&dyn Cancel>,
    run_opts: RunOptions<'_>,
) -> Result<Trajectory> {
    let mut traj = Trajectory {
        ncoords: model.ncoords(),
        ..Default::default()
    };
    if let Some(te) = t_eval {
        traj.reserve_states(te.len())?;
    }
    let (report, rec) = simulate_observed(
        model,
        q0,
        qd0,
        t_span,
        t_eval,
        opts,
        cancel,
        run_opts,
        |t, q, qd, qdd| traj.push_state(t, q, qd, qdd),
    )?;
    traj.status = Some(report.status);
    traj.stats = report.stats;
    traj.t_final = report.t_final;
    traj.t_events = rec.t_events;
    traj.y_events = rec.y_events;
    traj.impacts = rec.impacts;
    traj.dense = rec.dense;
    traj.control_log = rec.control;
    Ok(traj)
}

/// A full run with every derived output of docs/MODEL.md at every output time.
pub fn simulate(
    model: &Model,
    q0: &[f64],
    qd0: &[f64],
    t_span: (f64, f64),
    t_eval: Option<&[f64]>,
    opts: &SolverOptions,
    cancel: Option<&dyn Cancel>,
) -> Result<Trajectory> {
    let mut traj = integrate(
        model,
        q0,
        qd0,
        t_span,
        t_eval,
        opts,
        cancel,
        RunOptions::default(),
    )?;
    traj.derive(model)?;
    Ok(traj)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brentq_finds_roots_to_the_tolerance_and_takes_exact_zeros_at_the_ends() {
        let r = brentq(|x| Ok(x.cos()), 1.0, 2.0, ROOT_TOL, ROOT_TOL, 100).unwrap();
        assert!((r - std::f64::consts::FRAC_PI_2).abs() <= 4.0 * ROOT_TOL);
        let mut calls = 0;
        let r = brentq(
            |x| {
                calls += 1;
                Ok(x * x * x - 0.001)
            },
            0.0,
            1.0,
            ROOT_TOL,
            ROOT_TOL,
            100,
        )
        .unwrap();
        assert!((r - 0.1).abs() < 1e-15 && calls < 30, "{r} after {calls}");
        assert_eq!(brentq(Ok, 0.0, 1.0, 1e-12, 1e-12, 100).unwrap(), 0.0);
    }

    #[test]
    fn active_events_follow_scipys_rule() {
        // Rising, falling, touching zero, and no change; direction filters.
        let (g, g_new) = ([-1.0, 1.0, 0.0, 1.0], [1.0, -1.0, 1.0, 2.0]);
        assert_eq!(active(&g, &g_new, |_| 0.0), vec![0, 1, 2]);
        assert_eq!(active(&g, &g_new, |_| 1.0), vec![0, 2]);
        assert_eq!(active(&g, &g_new, |_| -1.0), vec![1]);
    }

    fn linear_solution(ts: &[f64]) -> DenseSolution {
        // Steps of y = t: RK45 rows with q0 = 1 (y = y_old + h x).
        let mut sol = DenseSolution::new(Method::Rk45, 6);
        for w in ts.windows(2) {
            let i = Interp::<6>::Rk45 {
                t_old: w[0],
                h: w[1] - w[0],
                y_old: [w[0]; 6],
                q: [[1.0; 6], [0.0; 6], [0.0; 6], [0.0; 6]],
            };
            sol.push(&i, w[1]).unwrap();
        }
        sol
    }

    #[test]
    fn dense_solution_picks_segments_like_scipys_ode_solution() {
        let up = linear_solution(&[0.0, 1.0, 2.0, 3.0]);
        assert_eq!(up.segment(1.0), 0); // a boundary belongs to the earlier step
        assert_eq!(up.segment(1.5), 1);
        assert_eq!(up.segment(-1.0), 0);
        assert_eq!(up.segment(9.0), 2);
        let down = linear_solution(&[3.0, 2.0, 1.0, 0.0]);
        assert_eq!(down.segment(2.0), 0); // the earlier step in the direction of integration
        assert_eq!(down.segment(2.5), 0);
        assert_eq!(down.segment(0.5), 2);
        assert_eq!(down.segment(-1.0), 2);
        let mut y = [0.0; 6];
        down.eval_into(0.25, &mut y);
        assert!((y[0] - 0.25).abs() < 1e-15);
    }
}
