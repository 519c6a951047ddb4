//! Samples run by `simulate`'s own driver, one at a time: those with what the lanes do not
//! carry (events, joint stops with their impacts, a continuous controller's integrator and
//! follow states, the rotors of compliant joints). A sample's numbers are then `simulate`'s by construction, and its
//! statistics are the lanes' accumulator over `simulate`'s outputs: its accepted steps, or
//! the output times.

use super::batch::{new_result, NTRAJ};
use super::batch::{observe, record_error, record_row, Job, SampleInput, SampleResult, StatsAt};
use super::statistics::{Stat, NSTAT};
use crate::error::Result;
use crate::integrate::Cancel;
use crate::kernel::equations::{self as eq, Obs};
use crate::model::control::law;
use crate::model::Model;
use crate::run::simulate::{integrate, RunOptions, Trajectory};
use nalgebra::SVector;
use std::sync::atomic::AtomicBool;

/// Whether sample `s` of `job` needs `simulate`'s driver.
pub(crate) fn needs_driver(s: &SampleInput, job: &Job) -> bool {
    !job.events.is_empty()
        || !job.stops.is_empty()
        || s.model
            .control
            .as_ref()
            .is_some_and(|c| c.continuous_states() > 0)
        || s.model.compliant()
}

/// Run sample `index` through `simulate`'s driver.
pub(crate) fn run(
    index: usize,
    s: &SampleInput,
    job: &Job,
    cancel: Option<&AtomicBool>,
) -> SampleResult {
    let mut res = new_result(index, s);
    if let Err(e) = fill(s, job, cancel, &mut res) {
        record_error(&mut res, e, job);
    }
    res
}

fn fill(
    s: &SampleInput,
    job: &Job,
    cancel: Option<&AtomicBool>,
    res: &mut SampleResult,
) -> Result<()> {
    let model = &s.model;
    let te = job.t_eval.as_deref();
    let at_steps = job.stats_at == StatsAt::Steps;
    // The statistics' run: simulate's every step, or its output times.
    let run = trajectory(s, job, if at_steps { None } else { te }, cancel)?;
    let status = run.status.clone().unwrap_or(crate::Status::Success);
    res.status = status.code();
    res.message = status.message();
    res.t_final = run.t_final;
    res.solver = run.stats;
    res.t_event = run
        .t_events
        .iter()
        .filter_map(|t| t.first().copied())
        .reduce(f64::min);
    res.n_impacts = run.impacts.len();
    res.energy_lost = run.impacts.iter().fold(0.0, |e, i| e + i.energy_lost);
    let still = model.base.is_stationary();
    let ctl = model.control.as_ref().and_then(|c| c.active());
    let mut stat: Option<Stat<f64>> = None;
    let mut r0 = None;
    for k in 0..run.len() {
        let o = observation(model, &run, k);
        let q = [
            run.q[k * run.ncoords],
            run.q[k * run.ncoords + 1],
            run.q[k * run.ncoords + 2],
        ];
        // The attitude error from the target in effect there (the lanes' and simulate's
        // outputs' one definition), or without a controller from the start's orientation.
        let r0 = *r0.get_or_insert(o.r_c);
        let err = match (&run.control_log, ctl) {
            (Some(log), Some(c)) => {
                let (st, _) = log.state_at(Some(c), k, run.t[k]);
                law::attitude_error(Some(&c.law), &st, run.t[k], &o.r_c, &o.r_h)?
            }
            _ => crate::kernel::rotation_angle(&o.r_c, &r0),
        };
        let st = stat.get_or_insert_with(|| {
            let mut st = Stat::default();
            st.start(&[true], run.t[k], &q, &o, err, &[false]);
            st
        });
        st.push(&[true], run.t[k], &q, &o, err, &[false], &[still], !still);
    }
    // A motors' output that was not finite failed the run there (simulate's rule): its
    // statistics are not kept, as in the lanes.
    res.stats = match (&status, stat) {
        (crate::Status::OutputNonFinite { .. }, _) | (_, None) => [f64::NAN; NSTAT],
        (_, Some(st)) => st.finish(0),
    };
    if job.record {
        let rows = if at_steps {
            trajectory(s, job, te, cancel)?
        } else {
            run
        };
        let non_finite = matches!(rows.status, Some(crate::Status::OutputNonFinite { .. }));
        if !non_finite {
            for k in 0..rows.len() {
                let o = observation(model, &rows, k);
                let n = rows.ncoords;
                record_row(
                    &mut res.trajectory,
                    &rows.q[k * n..(k + 1) * n],
                    &rows.qd[k * n..(k + 1) * n],
                    &o,
                );
            }
        }
        let len = te.map_or(0, |t| t.len()) * NTRAJ;
        res.trajectory.resize(len, f64::NAN);
    }
    Ok(())
}

/// `simulate`'s run of the sample with the batch's events and joint stops, its outputs at
/// `t_eval` (or every step), the motors' records and simulate's verdict on them.
fn trajectory(
    s: &SampleInput,
    job: &Job,
    t_eval: Option<&[f64]>,
    cancel: Option<&AtomicBool>,
) -> Result<Trajectory> {
    let model = &s.model;
    let events = job
        .events
        .iter()
        .map(|e| e.event(model, &job.stops))
        .collect::<Result<Vec<_>>>()?;
    let run = RunOptions {
        events,
        stops: job.stops.clone(),
        dense_output: false,
    };
    let cancel = cancel.map(|c| c as &dyn Cancel);
    let mut tr = integrate(
        model, &s.q0, &s.qd0, job.t_span, t_eval, &job.opts, cancel, run,
    )?;
    tr.finish_control(model)?;
    Ok(tr)
}

/// The observation at output `k` of `tr`, as the lanes make it at an output time: the
/// kernel's, and the motors' from the command in effect there.
fn observation(model: &Model, tr: &Trajectory, k: usize) -> Obs<f64> {
    match tr.ncoords {
        3 => observation_n::<3>(model, tr, k),
        _ => observation_n::<4>(model, tr, k),
    }
}

fn observation_n<const N: usize>(model: &Model, tr: &Trajectory, k: usize) -> Obs<f64> {
    let v = |x: &[f64]| SVector::<f64, N>::from_column_slice(&x[k * N..(k + 1) * N]);
    let (t, qd) = (tr.t[k], v(&tr.qd));
    let still = model.base.is_stationary();
    let mut o = observe::<N>(model, t, &v(&tr.q), &qd, &v(&tr.qdd), still);
    if model.has_motors() {
        let c = match &tr.control {
            Some(rec) => [rec.cmd[3 * k], rec.cmd[3 * k + 1], rec.cmd[3 * k + 2]],
            None => model.profile_torques(t),
        };
        let mut rates: [f64; N] = std::array::from_fn(|i| qd[i]);
        // A compliant joint's motor turns its rotor (a rigid joint's rotor rate is its link's),
        // and the energy has the rotors' and the springs'.
        if let Some(rec) = tr.control.as_ref().filter(|r| r.compliant) {
            for (i, r) in rates.iter_mut().take(3).enumerate() {
                *r = rec.rotor_rate[3 * k + i];
            }
            if still {
                o.energy += rec.rotor_kinetic[k] + rec.spring_potential[k];
            }
        }
        eq::observe_motors(&model.kernel_par().0.motor, &rates, &c, &mut o);
    }
    o
}
