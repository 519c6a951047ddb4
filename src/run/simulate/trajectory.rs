//! A run's recorded time series and docs/MODEL.md's derived outputs computed from them.

use super::dense::DenseSolution;
use crate::error::{CoreError, Result};
use crate::integrate::{Stats, Status};
use crate::model::{Model, Outputs};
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
    /// A sampled controller's samples (with motors or a controller; see crate::model::control).
    pub control_log: Option<crate::model::control::Log>,
    /// The motors' and controller's outputs at every output time (filled by `derive`).
    pub control: Option<crate::model::control::Record>,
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
    pub(super) fn reserve_states(&mut self, n: usize) -> Result<()> {
        let k = self.ncoords;
        use crate::error::try_reserve;
        try_reserve(&mut self.t, n, WHAT, FIX)?;
        for v in [&mut self.q, &mut self.qd, &mut self.qdd] {
            try_reserve(v, n.saturating_mul(k), WHAT, FIX)?;
        }
        Ok(())
    }

    /// Room for `n` more rows of derived outputs.
    pub(super) fn reserve_outputs(&mut self, n: usize) -> Result<()> {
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

    pub(super) fn push_state(&mut self, t: f64, q: &[f64], qd: &[f64], qdd: &[f64]) -> Result<()> {
        if self.t.len() == self.t.capacity() {
            self.reserve_states(self.t.len().max(64))?;
        }
        self.t.push(t);
        self.q.extend_from_slice(q);
        self.qd.extend_from_slice(qd);
        self.qdd.extend_from_slice(qdd);
        Ok(())
    }

    pub(super) fn push_outputs(&mut self, t: f64, o: &Outputs) -> Result<()> {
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
        matches!(model.base, crate::model::base::BaseMode::Fixed { .. })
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
            let rec = crate::model::control::records(
                model, log, &self.t, &self.q, &self.qd, &self.qdd, k,
            )?;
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
            let (t, q, qd, qdd) = (&self.t, &self.q, &self.qd, &self.qdd);
            let rec = crate::model::control::records(model, log, t, q, qd, qdd, self.ncoords)?;
            self.control = Some(rec);
            self.fail_non_finite_control();
        }
        Ok(())
    }

    /// The rule of [`crate::model::control::CONTROL_OUTPUTS`]: a run whose motors' or controller's
    /// output is not finite at an output time has failed there (status -1, the output and its
    /// likely cause named; the first failure, so before one the integrator met later), its
    /// states and record kept up to the time before; the Monte Carlo lanes fail the same sample
    /// the same way.
    pub fn fail_non_finite_control(&mut self) {
        let Some((i, output)) = self
            .control
            .as_ref()
            .and_then(crate::model::control::first_non_finite)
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
                &mut rec.rotor_angle,
                &mut rec.rotor_rate,
                &mut rec.spring_torque,
            ] {
                v.truncate(3 * i);
            }
            rec.saturated.truncate(3 * i);
            for v in [
                &mut rec.att_error,
                &mut rec.target_yaw,
                &mut rec.rotor_kinetic,
                &mut rec.spring_potential,
            ] {
                v.truncate(i);
            }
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
/// `rate_after = -e rate_before`; the impact dissipated `energy_lost` (J): the fall of the
/// kinetic energy on a still handle ([`super::stops`]'s `impact_jump`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impact {
    pub t: f64,
    pub joint: usize,
    pub limit: f64,
    pub rate_before: f64,
    pub rate_after: f64,
    pub energy_lost: f64,
}
