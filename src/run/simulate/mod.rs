//! One simulation run: the model's right-hand side through the Runge-Kutta solver (RK45 or
//! DOP853), restarted at profile edges and at joint-stop impacts, with events (scipy's
//! semantics), the steps' interpolants kept on request, and docs/MODEL.md's derived outputs
//! computed from the recorded states (all at once, or on demand by the bindings).

mod dense;
mod events;
mod stops;
mod trajectory;

pub use dense::*;
pub use events::*;
pub use stops::*;
pub use trajectory::*;

use crate::error::{CoreError, Result};
use crate::integrate::{
    solve_from, Budget, Cancel, Observer, SolveReport, Solver, SolverOptions, Stage, Stats, Status,
};
use crate::model::control::law::CONTINUOUS_STATES;
use crate::model::{Keep, Model, ROTOR_STATES};
use nalgebra::SVector;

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
    pub control: Option<crate::model::control::Log>,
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
    // A continuous controller's integrators and follow filter are states of the ODE, and so
    // are the rotors of a model with compliant joints (after [q, q'], before the controller's).
    let extra = model.control.as_ref().map_or(0, |c| c.continuous_states());
    let (a, b, c, d, e) = (t_span, t_eval, opts, cancel, run_opts);
    match (model.ncoords(), model.rotor_states() + extra) {
        (3, 0) => run::<3, 6, S>(model, q0, qd0, a, b, c, d, e, sink),
        (4, 0) => run::<4, 8, S>(model, q0, qd0, a, b, c, d, e, sink),
        (3, CONTINUOUS_STATES) => run::<3, 10, S>(model, q0, qd0, a, b, c, d, e, sink),
        (4, CONTINUOUS_STATES) => run::<4, 12, S>(model, q0, qd0, a, b, c, d, e, sink),
        (3, ROTOR_STATES) => run::<3, 12, S>(model, q0, qd0, a, b, c, d, e, sink),
        (4, ROTOR_STATES) => run::<4, 14, S>(model, q0, qd0, a, b, c, d, e, sink),
        (3, ROTORS_AND_CONTROLLER) => run::<3, 16, S>(model, q0, qd0, a, b, c, d, e, sink),
        (4, ROTORS_AND_CONTROLLER) => run::<4, 18, S>(model, q0, qd0, a, b, c, d, e, sink),
        (n, e) => unreachable!("{n} coordinates and {e} rotor and controller states"),
    }
}

/// The states a compliant model with a continuous controller adds to [q, q'].
const ROTORS_AND_CONTROLLER: usize = ROTOR_STATES + CONTINUOUS_STATES;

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
    // [q, q'], the rotors [theta, theta'] of a compliant model (at `ro`, `rot` of them), and a
    // continuous controller's states z (integrators, follow heading; at `zo`), if any.
    let rot = model.rotor_states();
    let (ro, zo) = (2 * N, 2 * N + rot);
    let extra = D - zo;
    assert!(extra == 0 || extra == CONTINUOUS_STATES);
    let (t_start, t_end) = t_span;
    let dir = if t_end >= t_start { 1.0 } else { -1.0 };
    if let Some(te) = t_eval {
        crate::integrate::validate_t_eval(te, t_start, t_end)?;
    }
    // One solver for every segment (its options checked here, once). A continuous
    // controller's states take the tightest atol of the angles (its integrators are of angle
    // errors, the follow filter's is a heading); the user's options are checked for [q, q'].
    // A rotor's angle and rate take its link's atol.
    let mut solver = if D > 2 * N && opts.atol.len() != 1 {
        opts.validate(2 * N)?;
        let a = opts.atol[..N].iter().copied().fold(f64::INFINITY, f64::min);
        let mut o = opts.clone();
        if rot > 0 {
            let (qa, qda) = (opts.atol[..3].to_vec(), opts.atol[N..N + 3].to_vec());
            o.atol.extend(qa.into_iter().chain(qda));
        }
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
    let rt = crate::model::control::Runtime::new(model, t_start, t_end, q0, qd0)?;
    let z0 = rt.law_state().continuous();
    // The rotors start at their links (every spring unloaded).
    let y0_extra = {
        let mut v = crate::model::rotor_at_links(q0, qd0)[..rot].to_vec();
        v.extend_from_slice(&z0[..extra]);
        v
    };
    let mut y = SVector::<f64, D>::from(arr_of::<D>(q0, qd0, &y0_extra));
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
        if rot > 0 {
            rt.set_rotor(&y.as_slice()[ro..zo]);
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
            if rot > 0 {
                rt.set_rotor(&y.as_slice()[ro..zo]);
            }
            if extra > 0 {
                rt.set_continuous(&y.as_slice()[zo..]);
            }
            let keep = match stage {
                Stage::Inner => Keep::Nothing,
                Stage::AtEnd | Stage::New => Keep::Pose,
                Stage::Final | Stage::Initial => Keep::State,
            };
            // A trial state that overflows gives NaN, which the solver rejects like any
            // non-finite trial (a smaller step, or status -1 "the motion blew up").
            let (qdd, failed) = match accel(keep, clamp(t), &q, &qd) {
                Err(CoreError::Integration { .. }) => (SVector::<f64, N>::repeat(f64::NAN), true),
                r => (r?, false),
            };
            let mut out = SVector::<f64, D>::zeros();
            out.as_mut_slice()[..N].copy_from_slice(qd.as_slice());
            out.as_mut_slice()[N..2 * N].copy_from_slice(qdd.as_slice());
            if rot > 0 {
                let rates = if failed {
                    [f64::NAN; ROTOR_STATES]
                } else {
                    rt.rotor_rates()
                };
                out.as_mut_slice()[ro..zo].copy_from_slice(&rates);
            }
            if extra > 0 {
                out.as_mut_slice()[zo..].copy_from_slice(&rt.continuous_rates()[..extra]);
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
            if rot > 0 {
                rt.set_rotor(&y.as_slice()[ro..zo]);
                rt.log_rotor(&y.as_slice()[ro..zo]);
            }
            if extra > 0 {
                rt.set_continuous(&y.as_slice()[zo..]);
                rt.log_continuous(&y.as_slice()[zo..]);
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
                    let rate = y[N + s.joint];
                    y[s.joint] = limit;
                    let q = SVector::<f64, N>::from_column_slice(&y.as_slice()[..N]);
                    let qd = SVector::<f64, N>::from_column_slice(&y.as_slice()[N..2 * N]);
                    let (jump, energy_lost) =
                        impact_jump(model, t, &q, &qd, s.joint, s.restitution)?;
                    for c in 0..N {
                        y[N + c] += jump[c];
                    }
                    // A rigid joint's rotor is its link; a compliant joint's rotor is behind
                    // a spring, which passes no impulse.
                    if rot > 0 {
                        let (q, qd) = (y.as_slice()[..N].to_vec(), y.as_slice()[N..2 * N].to_vec());
                        let r = crate::model::rotor_at_links(&q, &qd);
                        for i in 0..3 {
                            if !model.joint_compliant(i) {
                                y[ro + i] = r[i];
                                y[ro + 3 + i] = r[3 + i];
                            }
                        }
                    }
                    impacts.push(Impact {
                        t,
                        joint: s.joint,
                        limit,
                        rate_before: rate,
                        rate_after: y[N + s.joint],
                        energy_lost,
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
            d.push_constant(t_start, &arr_of::<D>(q0, qd0, &y0_extra))?;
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
    use crate::integrate::{Interp, Method};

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
