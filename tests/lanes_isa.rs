//! The Monte Carlo lanes give the same numbers, bit for bit, whichever instruction set runs
//! them (AVX-512, AVX2 or the portable baseline): no fused multiply-adds, and a sine of their
//! own. And they give the numbers `simulate` gives: one kernel and one step controller. Its
//! own test binary, because the instruction-set cap is process-wide.

use gimbal_rs::integrate::Method;
use gimbal_rs::kernel::simd::{self, Isa};
use gimbal_rs::model::control::{
    Control as Motors, Controller, FeedForward, Law, Motor, Noise, Target,
};
use gimbal_rs::run::montecarlo::disturbance::Disturbance;
use gimbal_rs::run::montecarlo::{
    default_components, run_samples, run_study, Control, Initial, Job, SampleInput, StatsAt, Study,
};
use gimbal_rs::run::montecarlo::{SampleResult, NTRAJ};
use gimbal_rs::run::simulate::{integrate, EventDef, EventKind, JointStop, RunOptions};
use gimbal_rs::{BaseMode, Model, Params, Profile, SolverOptions};

/// Samples on a fixed, a prescribed (hand-shake channels plus a ramp) and a force-driven base,
/// all with time-varying joint torques; and forces and torques that jump (a step and a pulse on
/// the slide's force, a torque step on a prescribed base), where runs restart.
fn mixed_samples() -> Vec<SampleInput> {
    let torques = || {
        Some([
            Profile::sine(0.02, 1.3, 0.2, 0.01),
            Profile::Polynomial(vec![0.0, 0.01, -0.002]),
            Profile::SumOfSines {
                offset: -0.005,
                terms: vec![(0.004, 9.0, 0.3), (0.002, 23.0, 1.1)],
            },
        ])
    };
    let mut p = Params::balanced();
    p.damping = nalgebra::Vector3::new(0.02, 0.01, 0.01);
    let fixed = Model::new(p.clone(), BaseMode::Fixed { theta: 0.2 }, torques()).unwrap();
    let channels: [Profile; 6] = std::array::from_fn(|c| {
        let sines = Profile::SumOfSines {
            offset: 0.001 * c as f64,
            terms: vec![(0.002, 40.0 + c as f64, 0.1 * c as f64), (0.01, 13.0, 0.5)],
        };
        if c == 5 {
            Profile::Sum(vec![sines, Profile::Polynomial(vec![0.0, 0.05])])
        } else {
            sines
        }
    });
    let prescribed = Model::new(
        Params::default(),
        BaseMode::Prescribed {
            channels: Box::new(channels),
        },
        torques(),
    )
    .unwrap();
    let force = Model::new(
        Params::default(),
        BaseMode::ForceDriven {
            force: Profile::sine(0.5, 2.0, 0.0, 0.1),
            theta: Profile::Constant(0.1),
        },
        torques(),
    )
    .unwrap();
    let jumping_force = Model::new(
        Params::default(),
        BaseMode::ForceDriven {
            force: Profile::Sum(vec![
                Profile::sine(0.3, 2.0, 0.0, 0.0),
                Profile::Step {
                    t0: 0.35,
                    v0: 0.0,
                    v1: 2.0,
                },
                Profile::Pulse {
                    t0: 1.2,
                    width: 0.05,
                    amplitude: -6.0,
                },
            ]),
            theta: Profile::Constant(0.1),
        },
        torques(),
    )
    .unwrap();
    // The step lands on an output time (t_eval is a multiple of 0.05): outputs there read
    // the new torque, the step before it the old one.
    let mut jumping_torques = torques().unwrap();
    jumping_torques[1] = Profile::Sum(vec![
        jumping_torques[1].clone(),
        Profile::Step {
            t0: 0.5,
            v0: 0.0,
            v1: 0.05,
        },
    ]);
    let jumping_torque = Model::new(
        Params::default(),
        BaseMode::Prescribed {
            channels: Box::new(std::array::from_fn(|c| {
                Profile::sine(0.002, 7.0 + c as f64, 0.3 * c as f64, 0.0)
            })),
        },
        Some(jumping_torques),
    )
    .unwrap();
    assert_eq!(jumping_force.breakpoints(0.0, 2.0), vec![0.35, 1.2, 1.25]);
    let mut out = vec![];
    for i in 0..3 {
        let a = 0.1 * i as f64;
        for m in [&fixed, &prescribed] {
            out.push(SampleInput {
                model: m.clone(),
                q0: vec![0.2 + a, 0.4 - a, 0.1],
                qd0: vec![0.0, 0.1, -0.1],
                drawn: vec![],
            });
        }
        for m in [&force, &jumping_force] {
            out.push(SampleInput {
                model: m.clone(),
                q0: vec![0.2 + a, 0.4, 0.1, 0.0],
                qd0: vec![0.0, 0.1, -0.1, 0.05],
                drawn: vec![],
            });
        }
        out.push(SampleInput {
            model: jumping_torque.clone(),
            q0: vec![0.1, 0.3 + a, -0.1],
            qd0: vec![0.0; 3],
            drawn: vec![],
        });
    }
    out
}

/// Motors on a hand-held gimbal: sampled attitude controllers (one with a delay, sensor noise
/// and gravity feed-forward), and motors unpowered; then the same gimbal without motors.
fn controlled_samples() -> Vec<SampleInput> {
    controlled(|c| c)
}

/// The controlled samples with a continuous follow law with integral action (its integrators
/// and follow heading are states of simulate's ODE).
fn continuous_samples() -> Vec<SampleInput> {
    controlled(|c| Controller {
        rate: None,
        delay: false,
        noise: Noise::default(),
        law: match c.law {
            Law::Attitude {
                kp,
                kd,
                target,
                chain,
                ..
            } => Law::Attitude {
                kp,
                ki: [2.0; 3],
                kd,
                target,
                chain,
            },
            law => law,
        },
        ..c
    })
}

/// The controlled samples with the signal chain on (per-axis gains, every filter, the follow
/// shaping, the anti-windup, a slew limit and gyro tones; a mix per sample).
fn chained_samples() -> Vec<SampleInput> {
    use gimbal_rs::model::control::{Chain, FollowShape, LowPass, Notch};
    controlled(|c| {
        let Law::Attitude {
            kp, ki, kd, target, ..
        } = c.law
        else {
            return c;
        };
        let s = kp[0] / 20.0; // 1 for sample 0, 0.75 for sample 1
        Controller {
            law: Law::Attitude {
                kp: [kp[0], 0.7 * kp[1], 1.2 * kp[2]],
                ki: [ki[0] + 1.0, ki[1], ki[2] + 2.0],
                kd,
                target,
                chain: Box::new(Chain {
                    gyro: Some(LowPass {
                        order: if s == 1.0 { 2 } else { 1 },
                        cutoff: 120.0,
                        q: 0.7,
                    }),
                    notches: vec![
                        Notch {
                            centre: 45.0,
                            width: 10.0,
                            depth: -25.0,
                        },
                        Notch {
                            centre: 90.0,
                            width: 20.0,
                            depth: -40.0,
                        },
                    ],
                    dterm: Some(LowPass {
                        order: 1,
                        cutoff: 80.0,
                        q: 0.7,
                    }),
                    follow: FollowShape {
                        deadband: 0.001,
                        expo: 0.3,
                        speed: 0.4,
                    },
                }),
            },
            anti_windup: true,
            slew: 30.0,
            noise: Noise {
                tones: vec![(45.0, 0.01)],
                ..c.noise
            },
            ..c
        }
    })
}

/// Samples on a hand with motors and their controllers (`change` applied to each).
fn controlled(change: impl Fn(Controller) -> Controller) -> Vec<SampleInput> {
    let d = std::f64::consts::PI / 180.0;
    let hand = BaseMode::Prescribed {
        channels: Box::new(std::array::from_fn(|c| Profile::SumOfSines {
            offset: 0.0,
            terms: vec![
                (
                    if c < 3 { 0.004 } else { 3.0 * d },
                    7.0 + c as f64,
                    0.3 * c as f64,
                ),
                (if c < 3 { 0.001 } else { 1.0 * d }, 19.0 + c as f64, 0.1),
            ],
        })),
    };
    let motor = Motor {
        limit: 0.3,
        armature: 2e-6,
        viscous: 1e-3,
        coulomb: 5e-3,
        ..Default::default()
    };
    let attitude = |kp: f64, rate: f64| Controller {
        law: Law::Attitude {
            kp: [kp; 3],
            ki: [0.0; 3],
            kd: [0.5; 3],
            target: Target::Follow { tau: 0.5 },
            chain: Default::default(),
        },
        feedforward: FeedForward::None,
        rate: Some(rate),
        delay: false,
        noise: Noise::default(),
        anti_windup: false,
        slew: f64::INFINITY,
    };
    (0..4)
        .map(|i| {
            let mut p = Params::balanced();
            p.camera_offset.x = 0.003 * i as f64;
            let controller = match i {
                0 => Some(attitude(20.0, 1000.0)),
                1 => Some(Controller {
                    delay: true,
                    noise: Noise {
                        gyro: 0.01,
                        encoder: 1e-4,
                        seed: 7,
                        ..Default::default()
                    },
                    feedforward: FeedForward::Gravity,
                    ..attitude(15.0, 500.0)
                }),
                _ => None,
            };
            let model = Model::new(p, hand.clone(), None).unwrap();
            let model = if i == 3 {
                model
            } else {
                model
                    .with_control(Motors {
                        motors: std::array::from_fn(|_| Some(motor.clone())),
                        controller: controller.map(&change),
                    })
                    .unwrap()
            };
            SampleInput {
                model,
                q0: vec![0.0, std::f64::consts::FRAC_PI_2 + 0.01 * i as f64, 0.0],
                qd0: vec![0.0; 3],
                drawn: vec![],
            }
        })
        .collect()
}

/// `r` (a recorded sample) holds exactly the numbers of `simulate`'s run of the same inputs
/// with the job's events and joint stops: its status, counts, end, first event, impacts and
/// every recorded row up to where the run ended (NaN after).
fn assert_same_as_run(s: &SampleInput, r: &SampleResult, job: &Job) {
    let te = job.t_eval.as_deref().unwrap();
    let events = job
        .events
        .iter()
        .map(|e| e.event(&s.model, &job.stops).unwrap())
        .collect();
    let run = RunOptions {
        events,
        stops: job.stops.clone(),
        dense_output: false,
    };
    let mut tr = integrate(
        &s.model,
        &s.q0,
        &s.qd0,
        job.t_span,
        Some(te),
        &job.opts,
        None,
        run,
    )
    .unwrap();
    tr.finish_control(&s.model).unwrap();
    tr.derive(&s.model).unwrap();
    let status = tr.status.clone().unwrap();
    assert_eq!((r.status, &r.message), (status.code(), &status.message()));
    assert_eq!(r.solver, tr.stats, "sample {}: step counts", r.index);
    assert_eq!(r.t_final.to_bits(), tr.t_final.to_bits());
    let first = tr.t_events.iter().filter_map(|t| t.first().copied());
    assert_eq!(r.t_event, first.reduce(f64::min));
    assert_eq!(r.n_impacts, tr.impacts.len());
    let lost = tr.impacts.iter().fold(0.0, |e, i| e + i.energy_lost);
    assert_eq!(r.energy_lost.to_bits(), lost.to_bits());
    if r.status >= 0 {
        assert!(r.stats.iter().all(|v| v.is_finite()), "{:?}", r.stats);
    }
    let n = s.model.ncoords();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for (k, row) in r.trajectory.chunks(NTRAJ).enumerate() {
        if k >= tr.len() {
            assert!(row.iter().all(|v| v.is_nan()), "after the end: {row:?}");
            continue;
        }
        let want: Vec<f64> = [
            &tr.q[k * n..k * n + 3],
            &tr.qd[k * n..k * n + 3],
            &tr.d[k * 3..k * 3 + 3],
            &tr.w[k * 9 + 6..k * 9 + 9],
            &tr.f_cam[k * 3..k * 3 + 3],
            &tr.lock_index[k..k + 1],
        ]
        .concat();
        assert_eq!(bits(row), bits(&want), "sample {}, t = {}", r.index, te[k]);
    }
}

/// `r` (a recorded sample) holds exactly the numbers `simulate` gives for the same inputs,
/// and succeeded.
fn assert_same_as_simulate(s: &SampleInput, r: &SampleResult, job: &Job) {
    assert_eq!(r.status, 0, "{}", r.message);
    assert_same_as_run(s, r, job);
}

#[test]
fn every_instruction_set_gives_the_same_bits() {
    let mut p = Params::balanced();
    p.damping = nalgebra::Vector3::new(0.01, 0.01, 0.01);
    let study = Study {
        params: p.to_vec(),
        vary: vec![],
        disturbance: Disturbance {
            components: default_components(),
            recorded: None,
        },
        initial: Initial::default(),
    };
    let job = Job {
        t_span: (0.0, 2.0),
        t_eval: Some((0..=40).map(|k| k as f64 * 0.05).collect()),
        stats_at: StatsAt::Steps,
        record: true,
        opts: SolverOptions::default(),
        events: vec![],
        stops: vec![],
    };
    let release: Vec<SampleInput> = (0..13)
        .map(|i| SampleInput {
            model: Model::new(Params::default(), BaseMode::Fixed { theta: 0.0 }, None).unwrap(),
            q0: vec![0.1 * i as f64, 0.5, 0.2],
            qd0: vec![0.0; 3],
            drawn: vec![],
        })
        .collect();
    let mixed = mixed_samples();
    // DOP853 in the lanes: the same steps and numbers as simulate(method = DOP853), with its
    // dense output between steps (t_eval every 0.05 s at a tolerance that takes longer steps).
    let dop = Job {
        opts: SolverOptions {
            method: Method::Dop853,
            rtol: 1e-7,
            atol: vec![1e-10],
            ..Default::default()
        },
        ..job.clone()
    };
    let controlled = controlled_samples();
    let chained = chained_samples();
    let dop_controlled = Job {
        t_span: (0.0, 0.3),
        t_eval: Some((0..=60).map(|k| k as f64 * 0.005).collect()),
        ..dop.clone()
    };
    let run = |isa: Isa| {
        simd::set_isa_cap(Some(isa));
        assert!(simd::isa() <= isa);
        let a = run_study(&study, 3, 0..21, &job, Control::default()).unwrap();
        let b = run_samples(&release, &job, Control::default()).unwrap();
        // A sample run in the lanes is the same run by `simulate`, on every instruction set.
        let m = run_samples(&mixed, &job, Control::default()).unwrap();
        for (s, r) in mixed.iter().zip(&m) {
            assert_same_as_simulate(s, r, &job);
        }
        for i in [0, 7, 20] {
            let r = &a[i];
            assert_same_as_simulate(&study.sample(3, i).unwrap(), r, &job);
        }
        let d = run_samples(&mixed, &dop, Control::default()).unwrap();
        for (s, r) in mixed.iter().zip(&d) {
            assert_same_as_simulate(s, r, &dop);
        }
        let c = run_samples(&controlled, &dop_controlled, Control::default()).unwrap();
        for (s, r) in controlled.iter().zip(&c) {
            assert_same_as_simulate(s, r, &dop_controlled);
        }
        let g = run_samples(&chained, &dop_controlled, Control::default()).unwrap();
        for (s, r) in chained.iter().zip(&g) {
            assert_same_as_simulate(s, r, &dop_controlled);
        }
        let h = run_study(&study, 3, 0..9, &dop, Control::default()).unwrap();
        for i in [0, 8] {
            assert_same_as_simulate(&study.sample(3, i).unwrap(), &h[i], &dop);
        }
        // What only simulate's driver had, on a prescribed hand with motors: (a) a terminal
        // built-in event, (b) joint stops with restitution, (c) a continuous follow law with
        // integral action. Each sample is simulate's run, bit for bit.
        let short = Job {
            t_span: (0.0, 0.3),
            t_eval: Some((0..=60).map(|k| k as f64 * 0.005).collect()),
            ..job.clone()
        };
        let event = Job {
            events: vec![EventDef {
                kind: EventKind::Coordinate {
                    index: 0,
                    value: 0.004,
                },
                terminal: Some(1),
                direction: 0.0,
            }],
            ..short.clone()
        };
        let stops = Job {
            stops: vec![JointStop {
                joint: 0,
                lower: -0.01,
                upper: 0.01,
                restitution: 0.7,
            }],
            ..short.clone()
        };
        let continuous = continuous_samples();
        let e = run_samples(&controlled, &event, Control::default()).unwrap();
        let j = run_samples(&controlled, &stops, Control::default()).unwrap();
        let f = run_samples(&continuous, &short, Control::default()).unwrap();
        for (rs, job) in [(&e, &event), (&j, &stops)] {
            for (s, r) in controlled.iter().zip(rs) {
                assert_same_as_run(s, r, job);
            }
        }
        for (s, r) in continuous.iter().zip(&f) {
            assert_same_as_run(s, r, &short);
        }
        assert!(
            e.iter().any(|r| r.status == 1),
            "no sample ended at its event"
        );
        assert!(
            j.iter().any(|r| r.n_impacts > 0 && r.status == 0),
            "no sample bounced off its stops to the end"
        );
        (simd::isa(), a, b, [d, c, h, e, j, f, g].concat())
    };
    let (_, base_a, base_b, base_d) = run(Isa::Portable);
    assert!(base_a.iter().chain(&base_b).all(|r| r.status == 0));
    let found = Isa::detected();
    for isa in [Isa::Avx2, Isa::Avx512] {
        let (used, a, b, d) = run(isa);
        assert_eq!(used, isa.min(found));
        assert_eq!(a, base_a, "hand shake on {used:?} differs from portable");
        assert_eq!(b, base_b, "releases on {used:?} differ from portable");
        // Compared as printed, so that the NaN rows after an event's end compare equal.
        for (k, (x, y)) in d.iter().zip(&base_d).enumerate() {
            assert_eq!(
                format!("{x:?}"),
                format!("{y:?}"),
                "sample {k} of the DOP853, controlled and simulate-driver runs on {used:?} \
                 differs from portable"
            );
        }
        assert_eq!(d.len(), base_d.len());
    }
    simd::set_isa_cap(None);
}
