//! Monte Carlo batches end to end through the public API: reproducibility across thread counts
//! and index ranges, and a throughput probe (ignored by default; `cargo test --release --test
//! montecarlo -- --ignored --nocapture`).

use gimbal_rs::montecarlo::disturbance::Disturbance;
use gimbal_rs::montecarlo::{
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
