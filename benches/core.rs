//! Criterion benchmarks of the Rust core: M and f, one right-hand side, one 5-second release,
//! and a batch of releases on one and two rayon threads.
//!
//! Run with `cargo bench --bench core` (add `-- --quick` for a short pass). The problem is the
//! one `benches/test_bench_simulate.py` times from Python: MODEL.md's default (unbalanced,
//! point-mass) gimbal on a fixed base, released from rest at q0 = (0.3, 0.5, 0.2), integrated
//! over 5 s at rtol = 1e-6, atol = 1e-9 with output every 0.1 s.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use gimbal_rs::{simulate, simulate_with, BaseMode, Model, Params, SolverOptions};
use nalgebra::SVector;
use rayon::prelude::*;
use std::hint::black_box;

const Q0: [f64; 3] = [0.3, 0.5, 0.2];
const QD0: [f64; 3] = [0.0, 0.0, 0.0];
const T_END: f64 = 5.0;
/// Samples in one batch of the Monte Carlo-style benchmark.
const BATCH: usize = 256;

fn model(params: Params) -> Model {
    Model::new(params, BaseMode::Fixed { theta: 0.0 }, None).expect("valid model")
}

fn t_eval() -> Vec<f64> {
    (0..=50).map(|i| i as f64 * 0.1).collect()
}

/// A state away from any symmetry (nonzero rates), so every term is exercised.
fn state() -> (SVector<f64, 3>, SVector<f64, 3>) {
    (
        SVector::from([0.3, 0.5, 0.2]),
        SVector::from([1.1, -0.7, 2.3]),
    )
}

fn bench_terms(c: &mut Criterion) {
    let mut g = c.benchmark_group("terms");
    for (name, params) in [
        ("point_mass", Params::default()),
        ("balanced_inertia", Params::balanced()),
    ] {
        let m = model(params);
        let (q, qd) = state();
        g.bench_function(BenchmarkId::new("mass_and_forcing", name), |b| {
            b.iter(|| {
                let (mm, f, _) = m.mass_and_forcing::<3>(0.0, black_box(&q), black_box(&qd));
                black_box((mm, f))
            })
        });
        g.bench_function(BenchmarkId::new("accel", name), |b| {
            b.iter(|| black_box(m.accel::<3>(0.0, black_box(&q), black_box(&qd)).unwrap()))
        });
    }
    g.finish();
}

fn bench_release(c: &mut Criterion) {
    let mut g = c.benchmark_group("release_5s");
    let m = model(Params::default());
    let opts = SolverOptions::default(); // rtol 1e-6, atol 1e-9
    let te = t_eval();
    // Every derived output (positions, forces, energy ...) at 51 output times, as Python gets it.
    g.bench_function("simulate_51_outputs", |b| {
        b.iter(|| {
            let tr = simulate(&m, &Q0, &QD0, (0.0, T_END), Some(&te), &opts, None).unwrap();
            black_box(tr.q[tr.q.len() - 1])
        })
    });
    // The integrator alone: only the final state is kept.
    g.bench_function("integrate_final_state", |b| {
        b.iter(|| {
            let mut last = 0.0;
            simulate_with(
                &m,
                &Q0,
                &QD0,
                (0.0, T_END),
                Some(&[T_END]),
                &opts,
                None,
                |_, q, _, _| {
                    last = q[0];
                    Ok(())
                },
            )
            .unwrap();
            black_box(last)
        })
    });
    g.finish();
}

/// `BATCH` releases from random-ish starts (a deterministic grid), final states only, on a rayon
/// pool of 1 and 2 threads: the shape of the Monte Carlo's inner loop.
fn bench_batch(c: &mut Criterion) {
    let mut g = c.benchmark_group("batch_release_5s");
    g.sample_size(10);
    g.throughput(Throughput::Elements(BATCH as u64));
    let m = model(Params::default());
    let opts = SolverOptions::default();
    let starts: Vec<[f64; 3]> = (0..BATCH)
        .map(|i| {
            let u = i as f64 / BATCH as f64;
            [
                0.6 * u - 0.3,
                0.2 + 0.6 * ((7.0 * u) % 1.0),
                0.4 * ((13.0 * u) % 1.0),
            ]
        })
        .collect();
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        g.bench_function(BenchmarkId::new("threads", threads), |b| {
            b.iter(|| {
                pool.install(|| {
                    let s: f64 = starts
                        .par_iter()
                        .map(|q0| {
                            let mut last = 0.0;
                            simulate_with(
                                &m,
                                q0,
                                &QD0,
                                (0.0, T_END),
                                Some(&[T_END]),
                                &opts,
                                None,
                                |_, q, _, _| {
                                    last = q[1];
                                    Ok(())
                                },
                            )
                            .unwrap();
                            last
                        })
                        .sum();
                    black_box(s)
                })
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_terms, bench_release, bench_batch);
criterion_main!(benches);
