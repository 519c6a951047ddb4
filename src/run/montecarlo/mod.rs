//! Monte Carlo batches: many runs on all cores (rayon), statistics computed while integrating,
//! a cancel flag and a progress counter, and failures recorded per sample.
//!
//! A sample is either given whole (a model and an initial state: [`run_samples`]) or built
//! from `(seed, i)` by a [`Study`]: parameters, hand motion and initial angles each drawn from
//! their own counter-based random stream ([`crate::random`]), so sample `i` is the same whatever the
//! number of samples, the chunking, the thread count or the machine. Statistics are accumulated
//! in the integrator's loop, at every accepted step (no extra evaluations: the right-hand side
//! caches what the statistics need) or at the output times; memory stays O(N) unless
//! trajectories are asked for.
//!
//! Samples run 8 at a time in SIMD lanes (`lanes`, over the kernel's equations and step
//! controller, the ones `simulate` runs: a sample's numbers are those of `simulate`, bit for
//! bit), each lane with its own step size; `Control::scalar` runs them one at a time in the
//! same engine, for comparisons.

mod batch;
pub mod control_study;
pub mod disturbance;
mod hand;
pub mod lanes;
mod scheduler;
mod simulated;
mod statistics;
mod study;
mod table;

pub use batch::{
    code, Job, SampleInput, SampleResult, StatsAt, NOT_RUN_MESSAGE, NTRAJ, TRAJ_NAMES,
};
pub use hand::default_components;
pub use scheduler::{run_indexed, run_samples, Control};
pub(crate) use scheduler::{run_started, with_not_run};
pub use statistics::{JITTER_TAU, NSTAT, STAT_NAMES};
// Only the Python binding starts a study with its own cancel and progress control.
#[cfg(feature = "python")]
pub(crate) use study::run_study_started;
pub use study::{run_study, Initial, Study, Varied};
pub use table::Table;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::SolverOptions;
    use crate::model::base::BaseMode;
    use crate::model::params::Params;
    use crate::model::profile::Profile;
    use crate::model::Model;
    use crate::random::Dist;
    use crate::run::simulate::{simulate, simulate_with};
    use disturbance::Disturbance;
    use nalgebra::{SVector, Vector3};
    use statistics::Stat;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    type V3 = Vector3<f64>;

    fn job(record: bool, stats_at: StatsAt) -> Job {
        Job {
            t_span: (0.0, 1.0),
            t_eval: Some((0..=100).map(|k| k as f64 * 0.01).collect()),
            stats_at,
            record,
            opts: SolverOptions::default(),
            events: vec![],
            stops: vec![],
        }
    }

    fn study(params: Params) -> Study {
        let mut p = params;
        p.damping = Vector3::new(0.01, 0.01, 0.01);
        Study {
            params: p.to_vec(),
            vary: vec![Varied {
                index: 3,
                key: crate::random::key_of("params.mc"),
                dist: Dist::Normal {
                    mean: 0.8,
                    sd: 0.05,
                },
            }],
            disturbance: Disturbance {
                components: default_components(),
                recorded: None,
            },
            initial: Initial::default(),
        }
    }

    #[test]
    fn samples_depend_only_on_seed_and_index() {
        let st = study(Params::balanced());
        let j = job(false, StatsAt::Steps);
        let all = run_study(
            &st,
            5,
            0..6,
            &j,
            Control {
                threads: Some(2),
                ..Default::default()
            },
        )
        .unwrap();
        let one = run_study(
            &st,
            5,
            4..5,
            &j,
            Control {
                threads: Some(1),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(all[4], one[0]);
        assert!(all.iter().all(|r| r.status == 0), "{:?}", all[0].message);
        let other = run_study(&st, 6, 4..5, &j, Control::default()).unwrap();
        assert_ne!(other[0].stats, one[0].stats);
    }

    #[test]
    fn statistics_match_a_recomputation_from_the_trajectory() {
        let st = study(Params::default());
        let j = job(true, StatsAt::OutputTimes);
        let r = &run_study(&st, 1, 0..1, &j, Control::default()).unwrap()[0];
        assert_eq!(r.status, 0, "{}", r.message);
        let te = j.t_eval.as_ref().unwrap();
        let s = st.sample(1, 0).unwrap();
        let tr = simulate(&s.model, &s.q0, &s.qd0, j.t_span, Some(te), &j.opts, None).unwrap();
        let n = te.len();
        let traj = &r.trajectory;
        for k in 0..n {
            for c in 0..3 {
                assert!((traj[k * NTRAJ + c] - tr.q[k * 3 + c]).abs() < 1e-12);
                assert!((traj[k * NTRAJ + 6 + c] - tr.d[k * 3 + c]).abs() < 1e-12);
                assert!((traj[k * NTRAJ + 12 + c] - tr.f_cam[k * 3 + c]).abs() < 1e-9);
            }
        }
        let dev = (0..n)
            .map(|k| {
                let d = V3::from_column_slice(&tr.d[k * 3..k * 3 + 3]);
                let d0 = V3::from_column_slice(&tr.d[0..3]);
                d.dot(&d0).clamp(-1.0, 1.0).acos()
            })
            .fold(0.0, f64::max);
        assert!((dev - r.stats[0]).abs() < 1e-7, "{dev} vs {}", r.stats[0]);
        let fpk = (0..n)
            .map(|k| V3::from_column_slice(&tr.f_cam[k * 3..k * 3 + 3]).norm())
            .fold(0.0, f64::max);
        assert!((fpk - r.stats[5]).abs() < 1e-9);
        let lock = (0..n)
            .map(|k| tr.lock_index[k])
            .fold(f64::INFINITY, f64::min);
        // One kernel: the lanes read the lock index `simulate` reports, to the bit.
        assert_eq!(lock, r.stats[9]);
        assert_eq!(r.solver, tr.stats);
    }

    #[test]
    fn a_singular_sample_is_recorded_and_the_others_go_on() {
        let mut st = study(Params::default());
        // Point-mass camera on the psi axis in half of the samples.
        st.params[12] = 0.0;
        st.params[14] = st.params[7];
        st.params[6] = st.params[4];
        st.vary = vec![Varied {
            index: 12,
            key: 1,
            dist: Dist::Choice(vec![0.0, 0.04]),
        }];
        let r = run_study(
            &st,
            3,
            0..8,
            &job(false, StatsAt::Steps),
            Control::default(),
        )
        .unwrap();
        let bad: Vec<_> = r.iter().filter(|r| r.status == code::MODEL_ERROR).collect();
        let good: Vec<_> = r.iter().filter(|r| r.status == 0).collect();
        assert!(!bad.is_empty() && !good.is_empty(), "{r:?}");
        assert!(bad
            .iter()
            .all(|r| r.drawn[0] == 0.0 && r.message.contains("psi")));
        assert!(good
            .iter()
            .all(|r| r.drawn[0] == 0.04 && r.stats[0].is_finite()));
    }

    #[test]
    fn cancel_stops_the_batch_and_keeps_what_finished() {
        let st = study(Params::balanced());
        let j = job(false, StatsAt::Steps);
        let full = run_study(&st, 2, 0..24, &j, Control::default()).unwrap();
        for scalar in [false, true] {
            let cancel = AtomicBool::new(false);
            let progress = AtomicUsize::new(0);
            // Cancel when sample 12 is built: samples still running or not started stop.
            let build = |i: usize| {
                if i == 12 {
                    cancel.store(true, Ordering::Relaxed);
                }
                st.sample(2, i)
            };
            let ctl = Control {
                threads: Some(1),
                cancel: Some(&cancel),
                progress: Some(&progress),
                scalar,
                sink: None,
            };
            let r = run_indexed(0..24, build, &j, ctl).unwrap();
            let codes: Vec<i32> = r.iter().map(|r| r.status).collect();
            assert!(
                codes.iter().all(|c| *c == 0 || *c == code::NOT_RUN),
                "{codes:?}"
            );
            let kept = codes.iter().filter(|c| **c == 0).count();
            assert!((8..24).contains(&kept), "scalar {scalar}: {codes:?}");
            assert!(codes[12..].iter().all(|c| *c == code::NOT_RUN), "{codes:?}");
            assert_eq!(progress.load(Ordering::Relaxed), 24);
            for (a, b) in r.iter().zip(&full) {
                if a.status == 0 && !scalar {
                    assert_eq!(a, b);
                }
            }
        }
    }

    #[test]
    fn released_unbalanced_gimbal_converts_potential_energy() {
        // A given sample: held off its rest pose, undamped, fixed base: E is conserved.
        let model = Model::new(Params::default(), BaseMode::Fixed { theta: 0.0 }, None).unwrap();
        let s = SampleInput {
            model,
            q0: vec![0.3, 0.5, 0.2],
            qd0: vec![0.0; 3],
            drawn: vec![],
        };
        let mut j = job(false, StatsAt::Steps);
        j.opts.rtol = 1e-9;
        j.opts.atol = vec![1e-12];
        let r = &run_samples(&[s], &j, Control::default()).unwrap()[0];
        assert_eq!(r.status, 0);
        assert!(r.stats[10] < 1e-6, "energy change {}", r.stats[10]);
        assert!(r.stats[7] > 0.1, "it moves: {:?}", r.stats);
    }

    #[test]
    fn statistics_at_steps_are_those_of_simulates_steps_across_jumps() {
        // A force step and a torque pulse: the lanes restart at each jump as `simulate` does,
        // and their statistics at steps are the accumulator's over simulate's own steps.
        let torques = [
            Profile::Constant(0.0),
            Profile::Pulse {
                t0: 0.4,
                width: 0.1,
                amplitude: 0.05,
            },
            Profile::sine(0.01, 3.0, 0.0, 0.0),
        ];
        let base = BaseMode::ForceDriven {
            force: Profile::Step {
                t0: 0.25,
                v0: 0.5,
                v1: -1.5,
            },
            theta: Profile::Constant(0.1),
        };
        let model = Model::new(Params::default(), base, Some(torques)).unwrap();
        assert_eq!(model.breakpoints(0.0, 1.0).len(), 3);
        let s = SampleInput {
            model,
            q0: vec![0.3, 0.4, 0.1, 0.0],
            qd0: vec![0.0, 0.1, 0.0, 0.05],
            drawn: vec![],
        };
        let j = Job {
            t_eval: None,
            ..job(false, StatsAt::Steps)
        };
        for scalar in [false, true] {
            let ctl = Control {
                scalar,
                ..Default::default()
            };
            let r = &run_samples(std::slice::from_ref(&s), &j, ctl).unwrap()[0];
            assert_eq!(r.status, 0, "{}", r.message);
            let still = s.model.base.is_stationary();
            let mut acc: Option<Stat<f64>> = None;
            let mut r0 = None;
            let rep = simulate_with(
                &s.model,
                &s.q0,
                &s.qd0,
                j.t_span,
                None,
                &j.opts,
                None,
                |t, q, qd, qdd| {
                    let v = |x: &[f64]| SVector::<f64, 4>::from_column_slice(x);
                    let o = batch::observe::<4>(&s.model, t, &v(q), &v(qd), &v(qdd), true);
                    let q3 = [q[0], q[1], q[2]];
                    // No controller: the attitude error is the rotation from the start.
                    let r0 = *r0.get_or_insert(o.r_c);
                    let err = crate::kernel::rotation_angle(&o.r_c, &r0);
                    let st = acc.get_or_insert_with(|| {
                        let mut st = Stat::default();
                        st.start(&[true], t, &q3, &o, err, &[false]);
                        st
                    });
                    st.push(&[true], t, &q3, &o, err, &[false], &[still], !still);
                    Ok(())
                },
            )
            .unwrap();
            assert_eq!(r.solver, rep.stats);
            assert_eq!(r.t_final, rep.t_final);
            let want = acc.unwrap().finish(0);
            assert_eq!(
                r.stats.map(f64::to_bits),
                want.map(f64::to_bits),
                "{:?}",
                r.stats
            );
        }
    }

    #[test]
    fn a_dop853_batch_takes_simulates_steps_in_the_lanes_and_one_by_one() {
        let mut j = job(true, StatsAt::OutputTimes);
        j.opts.method = crate::integrate::Method::Dop853;
        j.opts.rtol = 1e-9;
        j.opts.atol = vec![1e-12];
        let st = study(Params::balanced());
        let lanes = run_study(&st, 4, 0..9, &j, Control::default()).unwrap();
        let one = Control {
            scalar: true,
            ..Default::default()
        };
        assert_eq!(lanes, run_study(&st, 4, 0..9, &j, one).unwrap());
        let mut rk45 = j.clone();
        rk45.opts.method = crate::integrate::Method::Rk45;
        let slower = run_study(&st, 4, 0..9, &rk45, Control::default()).unwrap();
        for (i, (a, b)) in lanes.iter().zip(&slower).enumerate() {
            assert_eq!(a.status, 0, "{}", a.message);
            let s = st.sample(4, i).unwrap();
            let tr = simulate(
                &s.model,
                &s.q0,
                &s.qd0,
                j.t_span,
                j.t_eval.as_deref(),
                &j.opts,
                None,
            )
            .unwrap();
            assert_eq!(a.solver, tr.stats);
            // At a tight tolerance the eighth-order pair takes far longer steps, and fewer
            // evaluations even with 3 more for each step holding an output time.
            assert!(
                3 * a.solver.n_accepted < b.solver.n_accepted && a.solver.nfev < b.solver.nfev,
                "{:?} {:?}",
                a.solver,
                b.solver
            );
        }
    }

    #[test]
    fn a_cancelled_batch_makes_no_rows_for_samples_it_never_started() {
        let st = study(Params::balanced());
        let j = job(false, StatsAt::Steps);
        let (cancel, progress) = (AtomicBool::new(true), AtomicUsize::new(0));
        let ctl = Control {
            threads: Some(1),
            cancel: Some(&cancel),
            progress: Some(&progress),
            scalar: false,
            sink: None,
        };
        let n = 100_000;
        let started = run_started(0..n, |i| st.sample(1, i), &j, ctl).unwrap();
        assert!(started.is_empty(), "{} rows", started.len());
        assert_eq!(progress.load(Ordering::Relaxed), n);
        // The public runner fills them in as not run.
        let all = run_indexed(0..3, |i| st.sample(1, i), &j, ctl).unwrap();
        assert!(all.iter().enumerate().all(|(i, r)| r.index == i
            && r.status == code::NOT_RUN
            && r.message == NOT_RUN_MESSAGE));
    }

    #[test]
    fn a_panic_on_one_sample_is_an_internal_error_of_that_sample() {
        let st = study(Params::balanced());
        let j = job(false, StatsAt::Steps);
        let build = |i: usize| {
            assert!(i != 5, "a bug on sample 5");
            st.sample(1, i)
        };
        let r = run_indexed(0..3, build, &j, Control::default()).unwrap();
        assert!(r.iter().all(|r| r.status == 0));
        let r = run_indexed(0..16, build, &j, Control::default()).unwrap();
        assert_eq!(r.len(), 16);
        assert!(r
            .iter()
            .any(|r| r.status == code::INTERNAL_ERROR && r.message.contains("a bug on sample 5")));
        assert!(r[5].status == code::INTERNAL_ERROR);
    }
}
