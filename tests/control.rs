//! Motors and controllers against what control theory predicts: a PD-controlled joint's step
//! response against its closed form (continuous) and against the exact zero-order-hold
//! recurrence (sampled, with and without a one-sample delay), viscous spin-down, a saturated
//! motor that never exceeds its limit, zero motors and gains reproducing the unpowered run bit
//! for bit, attitude stabilisation beating the motors-off camera, and seeded noise.

use gimbal_rs::model::control::{Control, Controller, FeedForward, Law, Motor, Noise, Target};
use gimbal_rs::{simulate, BaseMode, Model, Params, Profile, SolverOptions, Trajectory};
use nalgebra::{Matrix3, Vector3};

/// Every mass at the point where the axes meet and an isotropic camera inertia `k`: at
/// phi = 90 deg the mass matrix is `k I` and nothing couples rho to the other joints, so a
/// controlled rho obeys `(k + armature) rho'' = tau` exactly.
fn point_gimbal(k: f64) -> Params {
    Params {
        l1a: 0.0,
        l1b: 0.0,
        l2a: 0.0,
        l2b: 0.0,
        camera_offset: Vector3::zeros(),
        i2: Matrix3::zeros(),
        i3: Matrix3::zeros(),
        ic: Matrix3::identity() * k,
        damping: Default::default(),
        ..Default::default()
    }
}

fn fixed() -> BaseMode {
    BaseMode::Fixed { theta: 0.0 }
}

fn tight() -> SolverOptions {
    SolverOptions {
        rtol: 1e-11,
        atol: vec![1e-13],
        ..Default::default()
    }
}

fn pd_rho(kp: f64, kd: f64, r: f64, rate: Option<f64>, delay: bool) -> Controller {
    Controller {
        law: Law::Joint {
            kp: [kp, 0.0, 0.0],
            ki: [0.0; 3],
            kd: [kd, 0.0, 0.0],
            reference: Box::new([
                Profile::Constant(r),
                Profile::Constant(0.0),
                Profile::Constant(0.0),
            ]),
        },
        feedforward: FeedForward::None,
        rate,
        delay,
        noise: Noise::default(),
        anti_windup: false,
        slew: f64::INFINITY,
    }
}

fn run(model: &Model, q0: [f64; 3], t_end: f64, te: &[f64]) -> Trajectory {
    simulate(
        model,
        &q0,
        &[0.0; 3],
        (0.0, t_end),
        Some(te),
        &tight(),
        None,
    )
    .unwrap()
}

fn grid(t_end: f64, n: usize) -> Vec<f64> {
    (0..=n).map(|i| t_end * i as f64 / n as f64).collect()
}

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;

#[test]
fn continuous_pd_step_response_matches_the_second_order_closed_form() {
    let (k, arm, kp, kd, r) = (0.004, 0.001, 0.2, 0.01, 0.3);
    let motor = Motor {
        armature: arm,
        ..Default::default()
    };
    let model = Model::new(point_gimbal(k), fixed(), None)
        .unwrap()
        .with_control(Control {
            motors: [Some(motor), None, None],
            controller: Some(pd_rho(kp, kd, r, None, false)),
        })
        .unwrap();
    let te = grid(1.0, 200);
    let tr = run(&model, [0.0, HALF_PI, 0.0], 1.0, &te);
    let j = k + arm;
    let wn = (kp / j).sqrt();
    let zeta = kd / (2.0 * (kp * j).sqrt());
    assert!(zeta < 1.0, "an underdamped case: {zeta}");
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let mut worst = 0.0f64;
    for (i, t) in tr.t.iter().enumerate() {
        let exact = r
            * (1.0
                - (-zeta * wn * t).exp()
                    * ((wd * t).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * t).sin()));
        worst = worst.max((tr.q[3 * i] - exact).abs());
        // phi and psi never move.
        assert!((tr.q[3 * i + 1] - HALF_PI).abs() < 1e-12 && tr.q[3 * i + 2].abs() < 1e-12);
    }
    assert!(
        worst < 1e-8,
        "largest deviation from the closed form: {worst:e}"
    );
    // The record: the delivered torque is the PD law of the state.
    let rec = tr.control.as_ref().unwrap();
    for i in 0..tr.len() {
        let u = kp * (r - tr.q[3 * i]) - kd * tr.qd[3 * i];
        assert!((rec.cmd[3 * i] - u).abs() < 1e-12 && rec.tau[3 * i] == rec.cmd[3 * i]);
    }
}

/// The sampled closed loop in closed form: between samples the torque is constant, so
/// `rho` is a parabola and the recurrence over one period is exact.
fn zoh_recurrence(j: f64, kp: f64, kd: f64, r: f64, dt: f64, n: usize, delay: bool) -> Vec<f64> {
    let (mut x, mut v, mut pending) = (0.0f64, 0.0f64, 0.0f64);
    let mut out = vec![x];
    for _ in 0..n {
        let u_now = kp * (r - x) - kd * v;
        let u = if delay {
            std::mem::replace(&mut pending, u_now)
        } else {
            u_now
        };
        let a = u / j;
        x += v * dt + 0.5 * a * dt * dt;
        v += a * dt;
        out.push(x);
    }
    out
}

#[test]
fn sampled_pd_matches_the_exact_zero_order_hold_recurrence_with_and_without_delay() {
    let (k, kp, kd, r, rate) = (0.005, 0.3, 0.012, 0.2, 200.0);
    for delay in [false, true] {
        let model = Model::new(point_gimbal(k), fixed(), None)
            .unwrap()
            .with_control(Control {
                motors: [Some(Motor::default()), None, None],
                controller: Some(pd_rho(kp, kd, r, Some(rate), delay)),
            })
            .unwrap();
        let n = 100;
        let dt = 1.0 / rate;
        let te: Vec<f64> = (0..=n).map(|i| i as f64 * dt).collect();
        let tr = run(&model, [0.0, HALF_PI, 0.0], te[n], &te);
        let exact = zoh_recurrence(k, kp, kd, r, dt, n, delay);
        let worst = (0..=n)
            .map(|i| (tr.q[3 * i] - exact[i]).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "delay {delay}: deviation {worst:e}");
        // The sampled loop differs from the continuous one by far more than that.
        let cont = zoh_recurrence(k, kp, kd, r, dt / 64.0, 64 * n, delay);
        assert!((cont[64 * n] - exact[n]).abs() > 1e-6 || delay);
    }
}

#[test]
fn viscous_friction_spins_down_exponentially() {
    let (k, b) = (0.004, 0.01);
    let motor = Motor {
        viscous: b,
        ..Default::default()
    };
    let model = Model::new(point_gimbal(k), fixed(), None)
        .unwrap()
        .with_control(Control {
            motors: [Some(motor), None, None],
            controller: None,
        })
        .unwrap();
    let te = grid(1.0, 50);
    let tr = simulate(
        &model,
        &[0.0, HALF_PI, 0.0],
        &[2.0, 0.0, 0.0],
        (0.0, 1.0),
        Some(&te),
        &tight(),
        None,
    )
    .unwrap();
    for (i, t) in tr.t.iter().enumerate() {
        let exact = 2.0 * (-b * t / k).exp();
        assert!(
            (tr.qd[3 * i] - exact).abs() < 1e-8,
            "t {t}: {}",
            tr.qd[3 * i]
        );
    }
    let rec = tr.control.unwrap();
    assert!((rec.friction[0] - 2.0 * b).abs() < 1e-9);
}

#[test]
fn a_saturated_motor_never_exceeds_its_limit_and_accelerates_at_limit_over_inertia() {
    let (k, limit) = (0.004, 0.05);
    let motor = Motor {
        limit,
        ..Default::default()
    };
    for rate in [None, Some(1000.0)] {
        let model = Model::new(point_gimbal(k), fixed(), None)
            .unwrap()
            .with_control(Control {
                motors: [Some(motor.clone()), None, None],
                controller: Some(pd_rho(50.0, 0.5, 1.0, rate, false)),
            })
            .unwrap();
        let te = grid(0.5, 500);
        let tr = run(&model, [0.0, HALF_PI, 0.0], 0.5, &te);
        let rec = tr.control.as_ref().unwrap();
        for i in 0..tr.len() {
            assert!(rec.tau[3 * i].abs() <= limit, "{}", rec.tau[3 * i]);
            assert_eq!(rec.saturated[3 * i], rec.cmd[3 * i].abs() > limit);
        }
        let first_free = (0..tr.len()).find(|&i| !rec.saturated[3 * i]).unwrap();
        let saturated_until = tr.t[first_free - 1];
        assert!(saturated_until > 0.05, "the step saturates for a while");
        // While saturated from the start, rho is the constant-torque parabola.
        for i in 0..tr.len() {
            if tr.t[i] <= saturated_until {
                let exact = 0.5 * limit / k * tr.t[i] * tr.t[i];
                assert!((tr.q[3 * i] - exact).abs() < 1e-8, "t {}", tr.t[i]);
            }
        }
    }
}

fn hand() -> BaseMode {
    let s = |a: [f64; 3], f: [f64; 3]| Profile::SumOfSines {
        offset: 0.0,
        terms: (0..3)
            .map(|i| (a[i], std::f64::consts::TAU * f[i], 0.3 * i as f64))
            .collect(),
    };
    let d = std::f64::consts::PI / 180.0;
    BaseMode::Prescribed {
        channels: Box::new([
            s([0.004, 0.0015, 0.0006], [1.1, 3.7, 8.3]),
            s([0.003, 0.0012, 0.0005], [0.9, 4.1, 7.9]),
            s([0.005, 0.001, 0.0004], [0.7, 3.3, 9.1]),
            s([3.0 * d, 1.0 * d, 0.4 * d], [1.3, 3.1, 6.7]),
            s([4.0 * d, 1.2 * d, 0.5 * d], [0.8, 2.9, 7.3]),
            s([5.0 * d, 1.5 * d, 0.5 * d], [0.6, 2.3, 5.9]),
        ]),
    }
}

#[test]
fn zero_motors_and_zero_gains_reproduce_the_unpowered_run_bit_for_bit() {
    let p = Params::balanced();
    let torques = Some([
        Profile::sine(0.01, 2.0, 0.0, 0.0),
        Profile::Constant(0.0),
        Profile::sine(0.002, 5.0, 0.3, 0.001),
    ]);
    let off = Model::new(p.clone(), hand(), torques.clone()).unwrap();
    let q0 = [0.1, 1.2, -0.2];
    let opts = SolverOptions::default();
    let a = simulate(&off, &q0, &[0.0; 3], (0.0, 2.0), None, &opts, None).unwrap();
    let zero_law = |rate| Controller {
        anti_windup: false,
        slew: f64::INFINITY,
        law: Law::Attitude {
            kp: [0.0; 3],
            ki: [0.0; 3],
            kd: [0.0; 3],
            target: Target::Hold(None),
            chain: Default::default(),
        },
        feedforward: FeedForward::None,
        rate,
        delay: false,
        noise: Noise::default(),
    };
    for rate in [Some(1000.0), None] {
        let on = Model::new(p.clone(), hand(), torques.clone())
            .unwrap()
            .with_control(Control {
                motors: [
                    Some(Motor::default()),
                    Some(Motor::default()),
                    Some(Motor::default()),
                ],
                controller: Some(Controller {
                    rate,
                    ..zero_law(rate)
                }),
            })
            .unwrap();
        assert!(on.has_motors());
        let b = simulate(&on, &q0, &[0.0; 3], (0.0, 2.0), None, &opts, None).unwrap();
        assert_eq!(a.t, b.t);
        assert_eq!(a.q, b.q);
        assert_eq!(a.qd, b.qd);
        assert_eq!(a.stats, b.stats);
        // The record says the motors delivered the torque profiles.
        let rec = b.control.as_ref().unwrap();
        for i in 0..b.len() {
            let t = b.t[i];
            let want = 0.01 * (std::f64::consts::TAU * 2.0 * t).sin();
            assert!((rec.tau[3 * i] - want).abs() < 1e-15);
        }
    }
}

fn attitude(kp: f64, kd: f64, rate: Option<f64>, target: Target) -> Controller {
    Controller {
        law: Law::Attitude {
            kp: [kp; 3],
            ki: [0.0; 3],
            kd: [kd; 3],
            target,
            chain: Default::default(),
        },
        feedforward: FeedForward::None,
        rate,
        delay: false,
        noise: Noise::default(),
        anti_windup: false,
        slew: f64::INFINITY,
    }
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn attitude_hold_keeps_the_camera_far_steadier_than_the_motors_off() {
    let p = Params::balanced();
    let q0 = [0.0, HALF_PI, 0.0];
    let te = grid(3.0, 600);
    let opts = SolverOptions {
        rtol: 1e-8,
        atol: vec![1e-10],
        ..Default::default()
    };
    let motors = || {
        let m = Motor {
            limit: 2.0,
            ..Default::default()
        };
        [Some(m.clone()), Some(m.clone()), Some(m)]
    };
    let off = Model::new(p.clone(), hand(), None)
        .unwrap()
        .with_control(Control {
            motors: motors(),
            controller: None,
        })
        .unwrap();
    let free = simulate(&off, &q0, &[0.0; 3], (0.0, 3.0), Some(&te), &opts, None).unwrap();
    let free_err = rms(&free.control.unwrap().att_error);
    for rate in [Some(1000.0), None] {
        let on = Model::new(p.clone(), hand(), None)
            .unwrap()
            .with_control(Control {
                motors: motors(),
                controller: Some(attitude(20.0, 0.5, rate, Target::Hold(None))),
            })
            .unwrap();
        let tr = simulate(&on, &q0, &[0.0; 3], (0.0, 3.0), Some(&te), &opts, None).unwrap();
        let err = rms(&tr.control.unwrap().att_error);
        assert!(
            err < 0.01 * free_err && err < 1.0,
            "rate {rate:?}: {err} deg vs {free_err} deg off"
        );
    }
}

#[test]
fn point_target_turns_the_lens_onto_the_direction() {
    let p = Params::balanced();
    let d = [
        Profile::Constant(1.0),
        Profile::Constant(1.0),
        Profile::Constant(1.0),
    ];
    // Motor 3 hangs off the phi axis: proportional control alone leaves gravity's steady
    // error (kp e = the holding torque); the gravity feed-forward removes it.
    let mut errs = vec![];
    for ff in [FeedForward::None, FeedForward::Gravity] {
        let mut c = attitude(
            1.0,
            0.06,
            Some(1000.0),
            Target::Point {
                direction: Box::new(d.clone()),
            },
        );
        c.feedforward = ff;
        let model = Model::new(p.clone(), fixed(), None)
            .unwrap()
            .with_control(Control {
                motors: Default::default(),
                controller: Some(c),
            })
            .unwrap();
        let te = [0.0, 3.0];
        let tr = simulate(
            &model,
            &[0.0, HALF_PI, 0.0],
            &[0.0; 3],
            (0.0, 3.0),
            Some(&te),
            &tight(),
            None,
        )
        .unwrap();
        let rec = tr.control.unwrap();
        assert!(
            rec.att_error[0] > 50.0,
            "starts far off: {}",
            rec.att_error[0]
        );
        errs.push(rec.att_error[1]);
        if ff == FeedForward::Gravity {
            let dx = &tr.d[3..6];
            let n = 3f64.sqrt();
            assert!((dx[0] - 1.0 / n).abs() < 1e-4 && (dx[2] - 1.0 / n).abs() < 1e-4);
        }
    }
    assert!(errs[0] > 1.0 && errs[1] < 0.01, "{errs:?}");
}

#[test]
fn seeded_noise_is_reproducible_and_the_seed_matters() {
    let p = Params::balanced();
    let make = |seed| {
        let mut c = attitude(2.0, 0.08, Some(500.0), Target::Follow { tau: 0.5 });
        c.noise = Noise {
            encoder: 1e-4,
            encoder_rate: 0.0,
            attitude: 1e-3,
            gyro: 0.01,
            seed,
            tones: vec![],
        };
        Model::new(p.clone(), hand(), None)
            .unwrap()
            .with_control(Control {
                motors: Default::default(),
                controller: Some(c),
            })
            .unwrap()
    };
    let te = grid(0.5, 50);
    let opts = SolverOptions::default();
    let q0 = [0.0, HALF_PI, 0.0];
    let go = |m: &Model| simulate(m, &q0, &[0.0; 3], (0.0, 0.5), Some(&te), &opts, None).unwrap();
    let (a, b, c) = (go(&make(1)), go(&make(1)), go(&make(2)));
    assert_eq!(a.q, b.q);
    assert_ne!(a.q, c.q);
}

#[test]
fn bad_motors_and_controllers_are_typed_errors_that_name_the_field() {
    let m = || Model::new(Params::balanced(), fixed(), None).unwrap();
    let bad_motor = Motor {
        limit: 0.0,
        ..Default::default()
    };
    let e = m()
        .with_control(Control {
            motors: [None, Some(bad_motor), None],
            controller: None,
        })
        .unwrap_err();
    assert!(e.to_string().contains("motors[1].torque_limit"), "{e}");
    let mut c = Controller {
        delay: true,
        ..attitude(1.0, 0.1, None, Target::Follow { tau: 0.5 })
    };
    let e = m()
        .with_control(Control {
            motors: Default::default(),
            controller: Some(c.clone()),
        })
        .unwrap_err();
    assert!(e.to_string().contains("needs a sampled controller"), "{e}");
    c.rate = Some(-1.0);
    let e = m()
        .with_control(Control {
            motors: Default::default(),
            controller: Some(c),
        })
        .unwrap_err();
    assert!(e.to_string().contains("controller.rate"), "{e}");
    let e = m()
        .with_control(Control {
            motors: Default::default(),
            controller: Some(attitude(
                1.0,
                0.1,
                Some(100.0),
                Target::Hold(Some(Matrix3::identity() * 2.0)),
            )),
        })
        .unwrap_err();
    assert!(e.to_string().contains("rotation matrix"), "{e}");
}

/// A restart at each sample costs the new derivative and one step over the whole interval when
/// the dynamics allow it: seven evaluations per sample, not a fresh step-size search.
#[test]
fn a_sampled_run_takes_one_step_per_control_interval() {
    let p = Params::balanced();
    let m = Motor {
        limit: 1.2,
        ..Default::default()
    };
    let on = Model::new(p, hand(), None)
        .unwrap()
        .with_control(Control {
            motors: [Some(m.clone()), Some(m.clone()), Some(m)],
            controller: Some(attitude(
                20.0,
                0.5,
                Some(1000.0),
                Target::Follow { tau: 0.5 },
            )),
        })
        .unwrap();
    let opts = SolverOptions::default();
    let te = grid(5.0, 500);
    let tr = simulate(
        &on,
        &[0.0, HALF_PI, 0.0],
        &[0.0; 3],
        (0.0, 5.0),
        Some(&te),
        &opts,
        None,
    )
    .unwrap();
    assert!(tr.stats.n_accepted <= 5010, "{:?}", tr.stats);
    assert!(tr.stats.nfev <= 7 * 5000 + 100, "{:?}", tr.stats);
    assert!(rms(&tr.control.unwrap().att_error) < 1.0);
}

/// Monte Carlo with motors on: a lane runs the sampled controller exactly as `simulate` does
/// (the same samples, held commands, restarts and first steps), so its statistics' inputs are
/// the run's to the bit; a batch mixes controlled, motor-only and unpowered samples.
/// Every sample run through the Monte Carlo lanes equals `simulate` of its model bit for bit:
/// step counts, states at the output times and the motors' statistics' inputs (the sample's
/// q, q' and, through them, everything derived).
fn lanes_match_simulate(samples: &[gimbal_rs::run::montecarlo::SampleInput], t1: f64) {
    use gimbal_rs::run::montecarlo::{run_samples, Control as Run, Job, StatsAt, NTRAJ};
    let job = Job {
        t_span: (0.0, t1),
        t_eval: Some((0..=60).map(|k| k as f64 * t1 / 60.0).collect()),
        stats_at: StatsAt::Steps,
        record: true,
        opts: SolverOptions::default(),
        events: vec![],
        stops: vec![],
    };
    let res = run_samples(samples, &job, Run::default()).unwrap();
    let te = job.t_eval.as_deref().unwrap();
    for (s, r) in samples.iter().zip(&res) {
        assert_eq!(r.status, 0, "{}", r.message);
        let tr = simulate(
            &s.model,
            &s.q0,
            &s.qd0,
            job.t_span,
            Some(te),
            &job.opts,
            None,
        )
        .unwrap();
        assert_eq!(r.solver, tr.stats, "sample {}: step counts", r.index);
        for (k, row) in r.trajectory.chunks(NTRAJ).enumerate() {
            assert_eq!(
                &row[..3],
                &tr.q[3 * k..3 * k + 3],
                "sample {} at {k}",
                r.index
            );
            assert_eq!(
                &row[3..6],
                &tr.qd[3 * k..3 * k + 3],
                "sample {} at {k}",
                r.index
            );
        }
    }
}

fn lane_motors() -> [Option<Motor>; 3] {
    let motor = Motor {
        limit: 0.3,
        armature: 2e-6,
        viscous: 1e-3,
        coulomb: 5e-3,
        ..Default::default()
    };
    [Some(motor.clone()), Some(motor.clone()), Some(motor)]
}

/// Samples of the balanced gimbal in the hand, camera offsets differing, one per controller.
fn controlled_samples(
    ctls: Vec<Option<Controller>>,
) -> Vec<gimbal_rs::run::montecarlo::SampleInput> {
    ctls.into_iter()
        .enumerate()
        .map(|(i, ctl)| {
            let mut p = Params::balanced();
            p.camera_offset.x = 0.003 * i as f64;
            let model = Model::new(p, hand(), None).unwrap();
            let model = match ctl {
                Some(c) => model
                    .with_control(Control {
                        motors: lane_motors(),
                        controller: Some(c),
                    })
                    .unwrap(),
                None => model, // unpowered
            };
            gimbal_rs::run::montecarlo::SampleInput {
                model,
                q0: vec![0.0, HALF_PI + 0.01 * i as f64, 0.0],
                qd0: vec![0.0; 3],
                drawn: vec![],
            }
        })
        .collect()
}

fn joint_pid(rate: Option<f64>, ki: f64, ff: FeedForward) -> Controller {
    Controller {
        law: Law::Joint {
            kp: [0.8, 0.6, 0.4],
            ki: [ki, 0.5 * ki, 0.0],
            kd: [0.02, 0.015, 0.01],
            reference: Box::new([
                Profile::sine(0.2, 0.7, 0.0, 0.0),
                Profile::Constant(HALF_PI),
                Profile::Constant(0.1),
            ]),
        },
        feedforward: ff,
        rate,
        delay: false,
        noise: Noise::default(),
        anti_windup: false,
        slew: f64::INFINITY,
    }
}

fn point(rate: Option<f64>) -> Controller {
    attitude(
        1.0,
        0.06,
        rate,
        Target::Point {
            direction: Box::new([
                Profile::Constant(1.0),
                Profile::sine(0.3, 0.5, 0.0, 0.2),
                Profile::Constant(0.5),
            ]),
        },
    )
}

#[test]
fn sampled_controllers_in_the_lanes_match_simulate_bit_for_bit() {
    // The lanes evaluate attitude laws with hold and follow targets and the gravity
    // feed-forward over the lanes at once, the others lane by lane: a mix of both in one batch.
    let r = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let ctls = (0..10)
        .map(|i| match i {
            0 | 3 => Some(attitude(
                20.0 + i as f64,
                0.5,
                Some(1000.0),
                Target::Follow { tau: 0.5 },
            )),
            1 | 4 => Some(Controller {
                delay: true,
                noise: Noise {
                    gyro: 0.01,
                    encoder: 1e-4,
                    seed: i,
                    ..Default::default()
                },
                feedforward: FeedForward::Gravity,
                ..attitude(15.0, 0.4, Some(500.0), Target::Hold(None))
            }),
            2 => Some(Controller {
                feedforward: FeedForward::ComputedTorque,
                ..attitude(12.0, 0.3, Some(800.0), Target::Hold(Some(r)))
            }),
            5 => Some(joint_pid(Some(1000.0), 2.0, FeedForward::Gravity)),
            6 => Some(point(Some(700.0))),
            7 => Some(Controller {
                law: Law::Attitude {
                    kp: [18.0; 3],
                    ki: [3.0; 3],
                    kd: [0.45; 3],
                    target: Target::Follow { tau: 0.3 },
                    chain: Default::default(),
                },
                feedforward: FeedForward::Gravity,
                ..attitude(0.0, 0.0, Some(1000.0), Target::Hold(None))
            }),
            _ => None,
        })
        .collect();
    lanes_match_simulate(&controlled_samples(ctls), 0.6);
}

#[test]
fn continuous_controllers_in_the_lanes_match_simulate_bit_for_bit() {
    // Evaluated at every evaluation of the right-hand side on the true state, in the lanes as
    // in simulate: hold targets over the lanes at once, joint PD and pointing lane by lane,
    // with each feed-forward, beside sampled and unpowered samples in the same batch.
    let r = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let ctls = vec![
        Some(attitude(20.0, 0.5, None, Target::Hold(None))),
        Some(Controller {
            feedforward: FeedForward::Gravity,
            ..attitude(15.0, 0.4, None, Target::Hold(Some(r)))
        }),
        Some(joint_pid(None, 0.0, FeedForward::None)),
        Some(joint_pid(None, 0.0, FeedForward::ComputedTorque)),
        Some(point(None)),
        Some(attitude(
            20.0,
            0.5,
            Some(1000.0),
            Target::Follow { tau: 0.5 },
        )),
        None,
        Some(Controller {
            feedforward: FeedForward::Gravity,
            ..attitude(10.0, 0.3, None, Target::Hold(None))
        }),
        Some(joint_pid(None, 0.0, FeedForward::Gravity)),
    ];
    lanes_match_simulate(&controlled_samples(ctls), 0.3);
}

/// A PID joint against a constant load, continuous: with its integrator a state of the ODE,
/// rho obeys the linear third-order loop `J e'' = -(kp e + ki I + kd e' + d)`, `I' = e`
/// (e = r - rho), solved exactly by the matrix exponential; the integral action removes the
/// offset `d / kp` a PD loop is left with.
#[test]
fn continuous_pid_matches_the_third_order_closed_form_and_removes_the_offset() {
    let (k, kp, ki, kd, r, d) = (0.004, 0.2, 0.6, 0.03, 0.3, 0.05);
    let ctl = |ki: f64| Controller {
        law: Law::Joint {
            kp: [kp, 0.0, 0.0],
            ki: [ki, 0.0, 0.0],
            kd: [kd, 0.0, 0.0],
            reference: Box::new([
                Profile::Constant(r),
                Profile::Constant(0.0),
                Profile::Constant(0.0),
            ]),
        },
        ..pd_rho(kp, kd, r, None, false)
    };
    let model = |ki: f64| {
        let loads = [
            Profile::Constant(d),
            Profile::Constant(0.0),
            Profile::Constant(0.0),
        ];
        let m = Model::new(point_gimbal(k), fixed(), Some(loads)).unwrap();
        m.with_control(Control {
            motors: [Some(Motor::default()), None, None],
            controller: Some(ctl(ki)),
        })
        .unwrap()
    };
    let te = grid(6.0, 300);
    let tr = run(&model(ki), [0.0, HALF_PI, 0.0], 6.0, &te);
    // x = (I, e, e'): I' = e, e'' = -(kp e + ki I + kd e' + d) / J.
    let a = nalgebra::Matrix4::new(
        0.0,
        1.0,
        0.0,
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
        -ki / k,
        -kp / k,
        -kd / k,
        -d / k,
        0.0,
        0.0,
        0.0,
        0.0,
    );
    let x0 = nalgebra::Vector4::new(0.0, r, 0.0, 1.0);
    let rec = tr.control.as_ref().unwrap();
    let mut worst = 0.0f64;
    for (i, t) in tr.t.iter().enumerate() {
        let x = (a * *t).exp() * x0;
        worst = worst.max((r - tr.q[3 * i] - x[1]).abs());
        // The record reads the solver's integrator, and the law of the state.
        worst = worst.max((rec.integral[3 * i] - x[0]).abs());
        let u = kp * (r - tr.q[3 * i]) + ki * rec.integral[3 * i] - kd * tr.qd[3 * i];
        assert!((rec.cmd[3 * i] - (u + d)).abs() < 1e-12, "t = {t}");
    }
    assert!(
        worst < 1e-8,
        "largest deviation from the closed form: {worst:e}"
    );
    let n = tr.len() - 1;
    assert!(
        (tr.q[3 * n] - r).abs() < 1e-3,
        "the integrator removes the offset"
    );
    let pd = run(&model(0.0), [0.0, HALF_PI, 0.0], 6.0, &te);
    let offset = pd.q[3 * n] - r;
    assert!(
        (offset - d / kp).abs() < 1e-3,
        "PD settles d / kp off: {offset}"
    );
}

/// A continuous follow-mode (and integral) attitude loop is the limit of the sampled one: the
/// sampled filter and integrators are the exact and the rectangle-rule discretisations of the
/// continuous ones, so the runs' difference shrinks with the sample period.
#[test]
fn continuous_follow_mode_is_the_limit_of_the_sampled_one() {
    let p = Params::balanced();
    let q0 = [0.0, HALF_PI, 0.0];
    let te = grid(1.0, 100);
    let opts = SolverOptions {
        rtol: 1e-9,
        atol: vec![1e-11],
        ..Default::default()
    };
    let follow = |rate: Option<f64>| {
        let m = Model::new(p.clone(), hand(), None)
            .unwrap()
            .with_control(Control {
                motors: [
                    Some(Motor::default()),
                    Some(Motor::default()),
                    Some(Motor::default()),
                ],
                controller: Some(Controller {
                    law: Law::Attitude {
                        kp: [20.0; 3],
                        ki: [40.0; 3],
                        kd: [0.5; 3],
                        target: Target::Follow { tau: 0.3 },
                        chain: Default::default(),
                    },
                    ..attitude(20.0, 0.5, rate, Target::Hold(None))
                }),
            })
            .unwrap();
        simulate(&m, &q0, &[0.0; 3], (0.0, 1.0), Some(&te), &opts, None).unwrap()
    };
    let cont = follow(None);
    let gap = |tr: &Trajectory| {
        let (a, b) = (cont.control.as_ref().unwrap(), tr.control.as_ref().unwrap());
        let dq = cont
            .q
            .iter()
            .zip(&tr.q)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        let dy = a
            .target_yaw
            .iter()
            .zip(&b.target_yaw)
            .map(|(x, y)| (x - y).abs());
        dq.max(dy.fold(0.0, f64::max))
    };
    let (g1, g4) = (gap(&follow(Some(1000.0))), gap(&follow(Some(4000.0))));
    assert!(g4 < 0.4 * g1 && g1 < 1e-3, "1 kHz {g1:e}, 4 kHz {g4:e}");
    // The follow filter turned the target with the handle's heading.
    let yaw = &cont.control.as_ref().unwrap().target_yaw;
    assert!(
        (yaw[100] - yaw[0]).abs() > 1e-3,
        "{} -> {}",
        yaw[0],
        yaw[100]
    );
}

#[test]
fn a_batch_runs_a_continuous_controller_with_states_of_its_own_as_simulate_does() {
    // Its follow heading is a state of simulate's ODE: such a sample runs in simulate's driver
    // (it was refused before), with simulate's steps.
    let ctls = vec![Some(Controller {
        law: Law::Attitude {
            kp: [20.0; 3],
            ki: [1.0; 3],
            kd: [0.5; 3],
            target: Target::Follow { tau: 0.5 },
            chain: Default::default(),
        },
        ..attitude(20.0, 0.5, None, Target::Hold(None))
    })];
    use gimbal_rs::run::montecarlo::{run_samples, Control as Run, Job, StatsAt};
    let samples = controlled_samples(ctls);
    let job = Job {
        t_span: (0.0, 0.2),
        t_eval: None,
        stats_at: StatsAt::Steps,
        record: false,
        opts: SolverOptions::default(),
        events: vec![],
        stops: vec![],
    };
    let res = run_samples(&samples, &job, Run::default()).unwrap();
    let s = &samples[0];
    let tr = simulate(&s.model, &s.q0, &s.qd0, job.t_span, None, &job.opts, None).unwrap();
    assert_eq!(res[0].status, 0, "{}", res[0].message);
    assert_eq!((res[0].solver, res[0].t_final), (tr.stats, tr.t_final));
    assert!(res[0].stats.iter().all(|v| v.is_finite()));
}

/// `c` with the signal chain: per-axis gains, a gyro low-pass (order 1 or 2), notches, a
/// D-term low-pass, the follow shaping, the anti-windup, a slew limit and gyro tones, as
/// `k` picks (each a different mix).
fn with_chain(c: Controller, k: usize) -> Controller {
    use gimbal_rs::model::control::{Chain, FollowShape, LowPass, Notch};
    let law = match c.law {
        Law::Attitude {
            kp, ki, kd, target, ..
        } => Law::Attitude {
            kp: if k % 2 == 0 {
                [kp[0], 0.8 * kp[1], 1.3 * kp[2]]
            } else {
                kp
            },
            ki: [ki[0], ki[1], 0.5 * ki[2] + 1.0],
            kd,
            target,
            chain: Box::new(Chain {
                gyro: (k % 3 != 2).then_some(LowPass {
                    order: 1 + (k % 2) as u8,
                    cutoff: 90.0 + 10.0 * k as f64,
                    q: 0.6,
                }),
                notches: (0..k % 4)
                    .map(|n| Notch {
                        centre: 60.0 + 40.0 * n as f64,
                        width: 15.0,
                        depth: -20.0 - 5.0 * n as f64,
                    })
                    .collect(),
                dterm: (k % 2 == 1).then_some(LowPass {
                    order: 1,
                    cutoff: 70.0,
                    q: 0.7,
                }),
                follow: if k % 3 == 0 {
                    FollowShape {
                        deadband: 0.002,
                        expo: 0.4,
                        speed: 0.5,
                    }
                } else {
                    FollowShape::default()
                },
            }),
        },
        law => law,
    };
    Controller {
        law,
        anti_windup: k % 2 == 0,
        slew: if k % 3 == 1 { 40.0 } else { f64::INFINITY },
        noise: Noise {
            tones: if k % 2 == 1 {
                vec![(75.0, 0.01), (130.0, 0.004)]
            } else {
                vec![]
            },
            ..c.noise
        },
        ..c
    }
}

#[test]
fn the_signal_chain_in_the_lanes_matches_simulate_bit_for_bit() {
    // Every option of the chain on the lanes' vector path (hold and follow), lane by lane
    // (point, joint PID), beside today's laws in the same batch; the motors (0.3 N m) saturate
    // at the start, where the anti-windup acts.
    let base = |i: usize| match i % 5 {
        0 => attitude(25.0, 0.5, Some(1000.0), Target::Follow { tau: 0.4 }),
        1 => Controller {
            law: Law::Attitude {
                kp: [18.0; 3],
                ki: [3.0; 3],
                kd: [0.45; 3],
                target: Target::Follow { tau: 0.3 },
                chain: Default::default(),
            },
            feedforward: FeedForward::Gravity,
            ..attitude(0.0, 0.0, Some(800.0), Target::Hold(None))
        },
        2 => Controller {
            delay: true,
            noise: Noise {
                gyro: 0.01,
                seed: i as u64,
                ..Default::default()
            },
            ..attitude(15.0, 0.4, Some(500.0), Target::Hold(None))
        },
        3 => point(Some(700.0)),
        _ => joint_pid(Some(1000.0), 2.0, FeedForward::Gravity),
    };
    let ctls = (0..12)
        .map(|i| match i {
            10 => Some(base(0)),
            11 => None,
            _ => Some(with_chain(base(i), i)),
        })
        .collect();
    let samples = controlled_samples(ctls);
    lanes_match_simulate(&samples, 0.6);
    // The chain changes the runs (they are not today's numbers in disguise).
    let opts = SolverOptions::default();
    let run = |s: &gimbal_rs::run::montecarlo::SampleInput| {
        simulate(&s.model, &s.q0, &s.qd0, (0.0, 0.3), None, &opts, None)
            .unwrap()
            .q
    };
    let plain = controlled_samples(vec![Some(base(0))]);
    assert_ne!(run(&samples[0]), run(&plain[0]));
}

#[test]
fn the_camera_axis_law_is_the_world_frame_law_when_the_gains_agree() {
    // Gains a hair apart take the camera-axis path (sum_k c_k g_k c_k . e), which for equal
    // gains is the world-frame torque g e: the two runs agree to the hair, not to the bit.
    let opts = SolverOptions::default();
    let run = |c: Controller| {
        let s = &controlled_samples(vec![Some(c)])[0];
        simulate(&s.model, &s.q0, &s.qd0, (0.0, 0.4), None, &opts, None)
            .unwrap()
            .q
    };
    let today = run(attitude(
        20.0,
        0.5,
        Some(1000.0),
        Target::Follow { tau: 0.5 },
    ));
    let mut c = attitude(20.0, 0.5, Some(1000.0), Target::Follow { tau: 0.5 });
    if let Law::Attitude { kp, .. } = &mut c.law {
        kp[2] = 20.0 * (1.0 + 1e-9);
    }
    let axes = run(c);
    assert_ne!(axes, today);
    let diff = axes
        .iter()
        .zip(&today)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        diff < 1e-6,
        "the camera-axis law is the world-frame one: {diff}"
    );
}

#[test]
fn the_anti_windup_holds_the_integrators_while_a_motor_saturates() {
    // Integral action on motors that can hold the camera but not much more: the camera droops
    // at the start and the handle pitches 40 deg in 0.1 s; the motors saturate, the
    // integrators wind up and, unwound, throw the camera round to about 180 deg from its
    // target. The anti-windup holds them while a command saturates: the camera recovers.
    let d = std::f64::consts::PI / 180.0;
    let hand = BaseMode::Prescribed {
        channels: Box::new(std::array::from_fn(|c| {
            if c == 4 {
                Profile::SmoothStep {
                    t0: 0.5,
                    t1: 0.6,
                    v0: 0.0,
                    v1: 40.0 * d,
                }
            } else {
                Profile::Constant(0.0)
            }
        })),
    };
    let motor = Motor {
        limit: 0.2,
        ..Default::default()
    };
    let run = |anti_windup: bool| {
        let c = Controller {
            law: Law::Attitude {
                kp: [3.0; 3],
                ki: [20.0; 3],
                kd: [0.08; 3],
                target: Target::Hold(None),
                chain: Default::default(),
            },
            anti_windup,
            ..attitude(0.0, 0.0, Some(1000.0), Target::Hold(None))
        };
        let model = Model::new(Params::balanced(), hand.clone(), None)
            .unwrap()
            .with_control(Control {
                motors: [
                    Some(motor.clone()),
                    Some(motor.clone()),
                    Some(motor.clone()),
                ],
                controller: Some(c),
            })
            .unwrap();
        let te: Vec<f64> = (0..=300).map(|k| k as f64 * 0.01).collect();
        let mut tr = simulate(
            &model,
            &[0.0, HALF_PI, 0.0],
            &[0.0; 3],
            (0.0, 3.0),
            Some(&te),
            &SolverOptions::default(),
            None,
        )
        .unwrap();
        tr.finish_control(&model).unwrap();
        let rec = tr.control.clone().unwrap();
        let worst = rec.att_error.iter().fold(0.0, |m: f64, e| m.max(*e));
        (worst, *rec.att_error.last().unwrap())
    };
    let (wound, held) = (run(false), run(true));
    assert!(wound.0 > 170.0, "the case winds up: {wound:?} deg");
    assert!(
        held.0 < 70.0 && held.1 < 1.0,
        "with the anti-windup {held:?} deg"
    );
}
