//! One simulation run: the model's right-hand side through Dormand-Prince, with MODEL.md's
//! derived outputs recorded at every output time.

use crate::dopri5::{solve, SolveReport, SolverOptions, Stats, Status};
use crate::error::{CoreError, Result};
use crate::model::{Model, Outputs};
use nalgebra::SVector;
use std::sync::atomic::AtomicBool;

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

    fn push(&mut self, t: f64, q: &[f64], qd: &[f64], qdd: &[f64], o: &Outputs) {
        self.t.push(t);
        self.q.extend_from_slice(q);
        self.qd.extend_from_slice(qd);
        self.qdd.extend_from_slice(qdd);
        for p in &o.p {
            self.p.extend_from_slice(p.as_slice());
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
    }
}

/// Check the initial state's length and finiteness.
pub fn validate_initial_state(model: &Model, q0: &[f64], qd0: &[f64]) -> Result<()> {
    let n = model.ncoords();
    let names = model.coordinate_names().join(", ");
    for (name, v) in [("q0", q0), ("qd0", qd0)] {
        if v.len() != n {
            return Err(CoreError::invalid(
                name,
                format!("{} values", v.len()),
                format!(
                    "the {} base has {n} coordinates ({names}); give {n} values",
                    model.base.kind()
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
    cancel: Option<&AtomicBool>,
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
    cancel: Option<&AtomicBool>,
    mut sink: S,
) -> Result<SolveReport>
where
    S: FnMut(f64, &[f64], &[f64], &[f64]) -> Result<()>,
{
    assert_eq!(D, 2 * N);
    let mut y0 = SVector::<f64, D>::zeros();
    y0.as_mut_slice()[..N].copy_from_slice(q0);
    y0.as_mut_slice()[N..].copy_from_slice(qd0);
    let rhs = |t: f64, y: &SVector<f64, D>| -> Result<SVector<f64, D>> {
        let q = SVector::<f64, N>::from_column_slice(&y.as_slice()[..N]);
        let qd = SVector::<f64, N>::from_column_slice(&y.as_slice()[N..]);
        let qdd = model.accel(t, &q, &qd)?;
        let mut out = SVector::<f64, D>::zeros();
        out.as_mut_slice()[..N].copy_from_slice(qd.as_slice());
        out.as_mut_slice()[N..].copy_from_slice(qdd.as_slice());
        Ok(out)
    };
    let record = |t: f64, y: &SVector<f64, D>| -> Result<()> {
        let q = SVector::<f64, N>::from_column_slice(&y.as_slice()[..N]);
        let qd = SVector::<f64, N>::from_column_slice(&y.as_slice()[N..]);
        let qdd = model.accel(t, &q, &qd)?;
        sink(t, q.as_slice(), qd.as_slice(), qdd.as_slice())
    };
    solve(rhs, t_span.0, y0, t_span.1, opts, t_eval, cancel, record)
}

/// A full run with every derived output of MODEL.md at every output time.
pub fn simulate(
    model: &Model,
    q0: &[f64],
    qd0: &[f64],
    t_span: (f64, f64),
    t_eval: Option<&[f64]>,
    opts: &SolverOptions,
    cancel: Option<&AtomicBool>,
) -> Result<Trajectory> {
    let n = model.ncoords();
    let mut traj = Trajectory {
        ncoords: n,
        ..Default::default()
    };
    if let Some(te) = t_eval {
        traj.t.reserve(te.len());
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
            traj.push(t, q, qd, qdd, &o);
            Ok(())
        },
    )?;
    traj.status = Some(report.status);
    traj.stats = report.stats;
    traj.t_final = report.t_final;
    Ok(traj)
}
