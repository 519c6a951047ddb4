//! One simulation run: the model's right-hand side through Dormand-Prince, with docs/MODEL.md's
//! derived outputs recorded at every output time.

use crate::dopri5::{solve, Cancel, SolveReport, SolverOptions, Stats, Status};
use crate::error::{CoreError, Result};
use crate::model::{Model, Outputs};
use nalgebra::SVector;

/// A run's time series, stored flat and row-major so that they cross into numpy without copies
/// of structure: `q` is (n, k), `p` is (n, 4, 3) for p1, p2, p3, pc, `r_h` and `r_c` are
/// (n, 3, 3), the forces and `d` are (n, 3).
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
}

impl Trajectory {
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Room for `n` more output times in every series, or an OutOfMemory error.
    fn reserve(&mut self, n: usize) -> Result<()> {
        let k = self.ncoords;
        let (what, fix) = (
            "the trajectory's output times",
            "pass fewer output times (t_eval), or a shorter t_span",
        );
        use crate::error::try_reserve;
        try_reserve(&mut self.t, n, what, fix)?;
        for v in [&mut self.q, &mut self.qd, &mut self.qdd] {
            try_reserve(v, n.saturating_mul(k), what, fix)?;
        }
        for v in [&mut self.p, &mut self.v, &mut self.a] {
            try_reserve(v, n.saturating_mul(12), what, fix)?;
        }
        for v in [&mut self.w, &mut self.r_h, &mut self.r_c] {
            try_reserve(v, n.saturating_mul(9), what, fix)?;
        }
        for v in [&mut self.d, &mut self.f_cam, &mut self.f_a2, &mut self.f_a1] {
            try_reserve(v, n.saturating_mul(3), what, fix)?;
        }
        for v in [&mut self.kinetic, &mut self.potential, &mut self.lock_index] {
            try_reserve(v, n, what, fix)?;
        }
        Ok(())
    }

    fn push(&mut self, t: f64, q: &[f64], qd: &[f64], qdd: &[f64], o: &Outputs) -> Result<()> {
        if self.t.len() == self.t.capacity() {
            self.reserve(self.t.len().max(64))?;
        }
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
        self.t.push(t);
        self.q.extend_from_slice(q);
        self.qd.extend_from_slice(qd);
        self.qdd.extend_from_slice(qdd);
        for i in 0..4 {
            self.p.extend_from_slice(o.p[i].as_slice());
            self.v.extend_from_slice(o.v[i].as_slice());
            self.a.extend_from_slice(o.a[i].as_slice());
        }
        for w in &o.w {
            self.w.extend_from_slice(w.as_slice());
        }
        for m in [&o.r_h, &o.r_c] {
            let dst = if std::ptr::eq(m, &o.r_h) {
                &mut self.r_h
            } else {
                &mut self.r_c
            };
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
    validate_initial_state(model, q0, qd0)?;
    match model.ncoords() {
        3 => run::<3, 6, S>(model, q0, qd0, t_span, t_eval, opts, cancel, sink),
        4 => run::<4, 8, S>(model, q0, qd0, t_span, t_eval, opts, cancel, sink),
        n => unreachable!("base modes have 3 or 4 coordinates, not {n}"),
    }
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
    mut sink: S,
) -> Result<SolveReport>
where
    S: FnMut(f64, &[f64], &[f64], &[f64]) -> Result<()>,
{
    assert_eq!(D, 2 * N);
    let mut y = SVector::<f64, D>::zeros();
    y.as_mut_slice()[..N].copy_from_slice(q0);
    y.as_mut_slice()[N..].copy_from_slice(qd0);
    let (t_start, t_end) = t_span;
    let dir = if t_end >= t_start { 1.0 } else { -1.0 };
    if let Some(te) = t_eval {
        crate::dopri5::validate_t_eval(te, t_start, t_end)?;
    }
    opts.validate(D)?;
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
    // Forces and torques that jump split the run into segments, each integrated afresh, so that
    // no step straddles a discontinuity (scipy users do the same by hand).
    let mut ends = model.breakpoints(t_start, t_end);
    ends.push(t_end);
    let mut report: Option<SolveReport> = None;
    let mut seg_start = t_start;
    let mut next_eval = 0usize;
    for (si, &seg_end) in ends.iter().enumerate() {
        let last = si + 1 == ends.len();
        // At a segment's far end a jumping profile is read just before the jump.
        let clamp = |t: f64| -> f64 {
            if !last && dir * (t - seg_end) >= 0.0 {
                if dir > 0.0 {
                    seg_end.next_down()
                } else {
                    seg_end.next_up()
                }
            } else {
                t
            }
        };
        let rhs = |t: f64, y: &SVector<f64, D>| -> Result<SVector<f64, D>> {
            let q = SVector::<f64, N>::from_column_slice(&y.as_slice()[..N]);
            let qd = SVector::<f64, N>::from_column_slice(&y.as_slice()[N..]);
            // A trial state that overflows gives NaN, which the solver rejects like any
            // non-finite trial (a smaller step, or status -1 "the motion blew up").
            let qdd = match model.accel(clamp(t), &q, &qd) {
                Err(CoreError::Integration { .. }) => SVector::<f64, N>::repeat(f64::NAN),
                r => r?,
            };
            let mut out = SVector::<f64, D>::zeros();
            out.as_mut_slice()[..N].copy_from_slice(qd.as_slice());
            out.as_mut_slice()[N..].copy_from_slice(qdd.as_slice());
            Ok(out)
        };
        let mut skip_first = si > 0 && t_eval.is_none();
        let record = |t: f64, y: &SVector<f64, D>, dy: Option<&SVector<f64, D>>| -> Result<()> {
            if std::mem::take(&mut skip_first) {
                return Ok(()); // the previous segment already reported its end point
            }
            let q = SVector::<f64, N>::from_column_slice(&y.as_slice()[..N]);
            let qd = SVector::<f64, N>::from_column_slice(&y.as_slice()[N..]);
            // At step ends the solver's FSAL derivative already holds q''; but a segment's far
            // end read its jumping profile from the left, and outputs there take the new value.
            let qdd = match dy {
                Some(d) if last || t != seg_end => {
                    SVector::<f64, N>::from_column_slice(&d.as_slice()[N..])
                }
                _ => model.accel(t, &q, &qd)?,
            };
            sink(t, q.as_slice(), qd.as_slice(), qdd.as_slice())
        };
        let seg_eval = t_eval.map(|te| {
            let from = next_eval;
            while next_eval < te.len() && dir * (te[next_eval] - seg_end) <= 0.0 {
                next_eval += 1;
            }
            &te[from..next_eval]
        });
        let used = report
            .as_ref()
            .map_or(0, |r| r.stats.n_accepted + r.stats.n_rejected);
        let mut seg_opts = opts.clone();
        seg_opts.max_steps = opts.max_steps.saturating_sub(used).max(1);
        // The user's first step starts the run; restarts after a jump choose their own, and a
        // first segment shorter than the step is simply taken whole.
        // (A zero-length span takes no step: its first_step is moot.)
        seg_opts.first_step = match opts.first_step {
            Some(h) if si == 0 && seg_end != seg_start => Some(h.min((seg_end - seg_start).abs())),
            _ => None,
        };
        let rep = solve(
            rhs, seg_start, y, seg_end, &seg_opts, seg_eval, cancel, record,
        )?;
        let ok = rep.status == Status::Success;
        y = SVector::<f64, D>::from_column_slice(&rep.y_final);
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
        if !ok {
            break;
        }
        seg_start = seg_end;
    }
    Ok(report.expect("at least one segment"))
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
    let n = model.ncoords();
    let mut traj = Trajectory {
        ncoords: n,
        ..Default::default()
    };
    if let Some(te) = t_eval {
        traj.reserve(te.len())?;
    }
    let report = simulate_with(
        model,
        q0,
        qd0,
        t_span,
        t_eval,
        opts,
        cancel,
        |t, q, qd, qdd| {
            let o = match n {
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
            };
            traj.push(t, q, qd, qdd, &o)
        },
    )?;
    traj.status = Some(report.status);
    traj.stats = report.stats;
    traj.t_final = report.t_final;
    Ok(traj)
}
