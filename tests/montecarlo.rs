//! Monte Carlo batches end to end through the public API: reproducibility across thread counts
//! and index ranges, and a throughput probe (ignored by default; `cargo test --release --test
//! montecarlo -- --ignored --nocapture`).

use gimbal_rs::run::montecarlo::disturbance::Disturbance;
use gimbal_rs::run::montecarlo::{
    default_components, run_samples, run_study, Control, Initial, Job, SampleInput, StatsAt, Study,
};
use gimbal_rs::{BaseMode, Model, Params, SolverOptions};
use std::time::Instant;

fn hand_shake_study(params: Params) -> Study {
    let mut p = params;
    p.damping = nalgebra::Vector3::new(0.01, 0.01, 0.01);
    Study {
        params: p.to_vec(),
        vary: vec![],
        disturbance: Disturbance {
            components: default_components(),
            recorded: None,
        },
        initial: Initial::default(),
    }
}

fn job(t_end: f64) -> Job {
    Job {
        t_span: (0.0, t_end),
        t_eval: None,
        stats_at: StatsAt::Steps,
        record: false,
        opts: SolverOptions::default(),
        events: vec![],
        stops: vec![],
    }
}

#[test]
fn thread_count_and_ranges_do_not_change_results() {
    let st = hand_shake_study(Params::balanced());
    let j = job(0.5);
    let a = run_study(
        &st,
        11,
        0..8,
        &j,
        Control {
            threads: Some(1),
            ..Default::default()
        },
    )
    .unwrap();
    let b = run_study(
        &st,
        11,
        0..8,
        &j,
        Control {
            threads: Some(2),
            ..Default::default()
        },
    )
    .unwrap();
    let c = run_study(&st, 11, 5..8, &j, Control::default()).unwrap();
    assert_eq!(a, b);
    assert_eq!(&a[5..], &c[..]);
}

#[test]
#[ignore]
fn throughput() {
    // The benches' release problem: default gimbal, fixed base, from rest at random angles.
    let n = 2000;
    let mut lcg = 12345u64;
    let mut u = || {
        lcg = lcg
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (lcg >> 11) as f64 / (1u64 << 53) as f64
    };
    let model = Model::new(Params::default(), BaseMode::Fixed { theta: 0.0 }, None).unwrap();
    let samples: Vec<SampleInput> = (0..n)
        .map(|_| SampleInput {
            model: model.clone(),
            q0: vec![
                (u() - 0.5) * std::f64::consts::TAU,
                0.2 + u(),
                (u() - 0.5) * std::f64::consts::TAU,
            ],
            qd0: vec![0.0; 3],
            drawn: vec![],
        })
        .collect();
    let mut j = job(5.0);
    j.t_eval = Some(vec![5.0]);
    for threads in [1, 2] {
        let t = Instant::now();
        let r = run_samples(
            &samples,
            &j,
            Control {
                threads: Some(threads),
                ..Default::default()
            },
        )
        .unwrap();
        let dt = t.elapsed().as_secs_f64();
        let nfev: usize = r.iter().map(|r| r.solver.nfev).sum();
        println!(
            "release: {threads} thread(s): {:.0} samples/s ({:.0}/s/core), mean nfev {:.0}",
            n as f64 / dt,
            n as f64 / dt / threads as f64,
            nfev as f64 / n as f64
        );
    }
    for (name, p) in [
        ("balanced", Params::balanced()),
        ("unbalanced", Params::default()),
    ] {
        let st = hand_shake_study(p);
        let n = 400;
        for threads in [1, 2] {
            let t = Instant::now();
            let r = run_study(
                &st,
                1,
                0..n,
                &job(5.0),
                Control {
                    threads: Some(threads),
                    ..Default::default()
                },
            )
            .unwrap();
            let dt = t.elapsed().as_secs_f64();
            let nfev: usize = r.iter().map(|r| r.solver.nfev).sum();
            let ok = r.iter().filter(|r| r.status == 0).count();
            println!(
                "hand shake {name}: {threads} thread(s): {:.0} samples/s ({:.0}/s/core), mean nfev {:.0}, ok {ok}/{n}",
                n as f64 / dt,
                n as f64 / dt / threads as f64,
                nfev as f64 / n as f64
            );
        }
    }
}

/// The lanes and the one-at-a-time engine are the same code over the same kernel: on a damped
/// hand shake every sample's result is the same to the bit, whichever samples shared its lanes.
#[test]
fn lanes_agree_with_the_scalar_integrator() {
    let mut st = hand_shake_study(Params::balanced());
    st.vary = vec![gimbal_rs::run::montecarlo::Varied {
        index: 3,
        key: 99,
        dist: gimbal_rs::random::Dist::Uniform {
            low: 0.6,
            high: 1.0,
        },
    }];
    let j = job(2.0);
    let n = 37;
    let lanes = run_study(&st, 5, 0..n, &j, Control::default()).unwrap();
    let scalar = run_study(
        &st,
        5,
        0..n,
        &j,
        Control {
            scalar: true,
            ..Default::default()
        },
    )
    .unwrap();
    for (a, b) in lanes.iter().zip(&scalar) {
        assert_eq!(a.status, 0, "{}", a.message);
        assert_eq!(a, b, "sample {}", a.index);
    }
}

/// Fixed-base releases (the lanes' still-base path) and a force-driven base (four coordinates,
/// its own engine) side by side in one batch.
#[test]
fn releases_and_uncovered_models_in_one_batch() {
    let release = |q0: [f64; 3]| SampleInput {
        model: Model::new(Params::default(), BaseMode::Fixed { theta: 0.1 }, None).unwrap(),
        q0: q0.to_vec(),
        qd0: vec![0.0; 3],
        drawn: vec![],
    };
    let force = SampleInput {
        model: Model::new(
            Params::default(),
            BaseMode::ForceDriven {
                force: gimbal_rs::Profile::Constant(0.5),
                theta: gimbal_rs::Profile::Constant(0.0),
            },
            None,
        )
        .unwrap(),
        q0: vec![0.1, 0.4, 0.2, 0.0],
        qd0: vec![0.0; 4],
        drawn: vec![],
    };
    let mut samples: Vec<SampleInput> = (0..11)
        .map(|i| release([0.05 * i as f64, 0.3 + 0.02 * i as f64, 0.1]))
        .collect();
    samples.insert(4, force);
    let j = job(0.5);
    let a = run_samples(&samples, &j, Control::default()).unwrap();
    let b = run_samples(
        &samples,
        &j,
        Control {
            scalar: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(
        a[4], b[4],
        "the force-driven sample is the same alone or in lanes"
    );
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.status, 0, "{}", x.message);
        for k in 0..x.stats.len() {
            assert!(
                (x.stats[k] - y.stats[k]).abs() <= 1e-6 * y.stats[k].abs().max(1e-3),
                "sample {} stat {k}: {} vs {}",
                x.index,
                x.stats[k],
                y.stats[k]
            );
        }
        // Energy is conserved on the undamped fixed base (the lanes compute it themselves);
        // the force on the slide does work.
        if x.index != 4 {
            assert!(x.stats[10] < 1e-4, "energy change {}", x.stats[10]);
        }
    }
}

/// The jitter statistics measure the lens against its own slow drift (a first-order low-pass
/// with time constant `JITTER_TAU`): a handle turning steadily about motor 1's axis drags the
/// camera round, a large deviation but a jitter of only the filter's lag (rate x tau), and the
/// lanes and the scalar engine agree on both.
#[test]
fn a_slow_yaw_drift_is_deviation_not_jitter() {
    use gimbal_rs::run::montecarlo::{JITTER_TAU, STAT_NAMES};
    let mut p = Params::balanced();
    p.damping = nalgebra::Vector3::new(2.0, 0.01, 0.5);
    let rate = 0.05;
    let mut channels: [gimbal_rs::Profile; 6] = Default::default();
    channels[5] = gimbal_rs::Profile::Polynomial(vec![0.0, rate]);
    let model = Model::new(
        p,
        BaseMode::Prescribed {
            channels: Box::new(channels),
        },
        None,
    )
    .unwrap();
    let s = SampleInput {
        model,
        q0: vec![0.0; 3],
        qd0: vec![0.0; 3],
        drawn: vec![],
    };
    let j = job(8.0);
    let lanes = &run_samples(std::slice::from_ref(&s), &j, Control::default()).unwrap()[0];
    let scalar = &run_samples(
        &[s],
        &j,
        Control {
            scalar: true,
            ..Default::default()
        },
    )
    .unwrap()[0];
    let at = |name: &str| STAT_NAMES.iter().position(|n| *n == name).unwrap();
    let (dev, rms, max) = (
        at("camera_deviation_max"),
        at("camera_jitter_rms"),
        at("camera_jitter_max"),
    );
    for r in [lanes, scalar] {
        assert_eq!(r.status, 0, "{}", r.message);
        let lag = rate * JITTER_TAU;
        assert!(r.stats[dev] > 0.35, "deviation {}", r.stats[dev]);
        assert!(
            (r.stats[max] - lag).abs() < 0.2 * lag,
            "jitter max {} vs the filter's lag {lag}",
            r.stats[max]
        );
        assert!(r.stats[max] < 0.1 * r.stats[dev]);
        assert!(r.stats[rms] > 0.5 * lag && r.stats[rms] <= r.stats[max]);
    }
    assert_eq!(lanes, scalar);
}
