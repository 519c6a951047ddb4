//! Criterion benchmarks of the Rust core: M and f, one right-hand side, one 5-second release,
//! a batch of releases on one and two rayon threads, and the Monte Carlo module on its SIMD
//! lanes (at each instruction set this CPU has) against its scalar engine.
//!
//! Run with `cargo bench --bench core` (add `-- --quick` for a short pass). The problem is the
//! one `benches/test_bench_simulate.py` times from Python: MODEL.md's default (unbalanced,
//! point-mass) gimbal on a fixed base, released from rest at q0 = (0.3, 0.5, 0.2), integrated
//! over 5 s at rtol = 1e-6, atol = 1e-9 with output every 0.1 s.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use gimbal_rs::kernel::simd::{self, Isa};
use gimbal_rs::{integrate, simulate, simulate_with, BaseMode, Model, Params, SolverOptions};
use nalgebra::SVector;
use rayon::prelude::*;
use std::hint::black_box;

const Q0: [f64; 3] = [0.3, 0.5, 0.2];
const QD0: [f64; 3] = [0.0, 0.0, 0.0];
const T_END: f64 = 5.0;
/// Samples in one batch of the Monte Carlo-style benchmark.
const BATCH: usize = 256;

/// A hand-flattened port of `benches/_kernel.py` (the numba kernel) on `[f64; 3]`: the floor
/// the core's `Model::accel` can be compared with. Fixed, level-or-tilted base only; not used
/// by gimbal_rs itself. The inertia terms are skipped when all tensors are zero, as the core does.
mod lean {
    type V = [f64; 3];

    #[inline(always)]
    fn cross(a: V, b: V) -> V {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }
    #[inline(always)]
    fn dot(a: V, b: V) -> f64 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }
    #[inline(always)]
    fn add(a: V, b: V) -> V {
        [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
    }
    #[inline(always)]
    fn sc(a: V, s: f64) -> V {
        [a[0] * s, a[1] * s, a[2] * s]
    }
    #[inline(always)]
    fn lin(x0: V, x1: V, x2: V, s: V) -> V {
        add(add(sc(x0, s[0]), sc(x1, s[1])), sc(x2, s[2]))
    }
    /// R I R^T w with R = [c0 c1 c2] (columns) and I row-major.
    #[inline(always)]
    fn iw(i: &[f64; 9], c: [V; 3], w: V) -> V {
        let b = [dot(c[0], w), dot(c[1], w), dot(c[2], w)];
        let r = |k: usize| i[3 * k] * b[0] + i[3 * k + 1] * b[1] + i[3 * k + 2] * b[2];
        lin(c[0], c[1], c[2], [r(0), r(1), r(2)])
    }

    pub struct Lean {
        m: [f64; 3],
        l: [f64; 4],
        g: f64,
        h: [V; 3],
        c: V,
        inertia: [[f64; 9]; 3],
        has_inertia: bool,
        damping: V,
    }

    impl Lean {
        pub fn new(p: &gimbal_rs::Params, theta: f64) -> Self {
            let (st, ct) = theta.sin_cos();
            let flat = |m: &nalgebra::Matrix3<f64>| -> [f64; 9] {
                std::array::from_fn(|k| m[(k / 3, k % 3)])
            };
            let inertia = [flat(&p.i2), flat(&p.i3), flat(&p.ic)];
            Lean {
                m: [p.m2, p.m3, p.mc],
                l: [p.l1a, p.l1b, p.l2a, p.l2b],
                g: p.g,
                h: [[ct, 0.0, -st], [0.0, 1.0, 0.0], [st, 0.0, ct]],
                c: [p.camera_offset[0], p.camera_offset[1], p.camera_offset[2]],
                has_inertia: inertia.iter().flatten().any(|v| *v != 0.0),
                inertia,
                damping: [p.damping[0], p.damping[1], p.damping[2]],
            }
        }

        /// q'' at (q, q') by Cholesky.
        #[inline]
        pub fn accel(&self, q: V, v: V) -> V {
            let (mm, f) = self.terms(q, v);
            chol_solve(&mm, &f)
        }

        /// q'' at (q, q') by the adjugate: one division instead of a chain of square roots and
        /// divisions. The Cholesky pivots are ratios of leading principal minors (d0 = D1,
        /// d1 = D2 / D1, d2 = D3 / D2), so the singularity test needs no square root either.
        #[inline]
        pub fn accel_adjugate(&self, q: V, v: V) -> Option<V> {
            let (m, f) = self.terms(q, v);
            let [a, b, c, d, e, g] = m; // [[a b c] [b d e] [c e g]]
            let (c00, c01, c02) = (d * g - e * e, c * e - b * g, b * e - c * d);
            let (c11, c12, c22) = (a * g - c * c, b * c - a * e, a * d - b * b);
            let det = a * c00 + b * c01 + c * c02;
            let dmax = a.max(d).max(g);
            // pivots d1 = c22 / a and d2 = det / c22 must exceed 1e-12 * dmax
            let tol = 1e-12 * dmax;
            if !(a > tol && c22 > tol * a && det > tol * c22) {
                return None;
            }
            let inv = 1.0 / det;
            Some([
                (c00 * f[0] + c01 * f[1] + c02 * f[2]) * inv,
                (c01 * f[0] + c11 * f[1] + c12 * f[2]) * inv,
                (c02 * f[0] + c12 * f[1] + c22 * f[2]) * inv,
            ])
        }

        /// The six distinct entries of M (M00, M01, M02, M11, M12, M22) and f.
        #[inline(always)]
        fn terms(&self, q: V, v: V) -> ([f64; 6], V) {
            let [m2, m3, mc] = self.m;
            let [l1a, l1b, l2a, l2b] = self.l;
            let [h0, h1, h2] = self.h;
            let (sr, cr) = q[0].sin_cos();
            let (sp, cp) = q[1].sin_cos();
            let (ss, cs) = q[2].sin_cos();
            let a0 = add(sc(h0, cr), sc(h1, sr));
            let a1c = add(sc(h0, -sr), sc(h1, cr));
            let a2c = h2;
            let b0 = a0;
            let b1 = add(sc(a1c, cp), sc(a2c, sp));
            let b2 = add(sc(a1c, -sp), sc(a2c, cp));
            let c0 = add(sc(b0, cs), sc(b1, ss));
            let c1 = add(sc(b0, -ss), sc(b1, cs));
            let c2 = b2;
            let (u1, u2, u3) = (h2, a0, b2);
            let r2 = add(sc(a0, l1a), sc(a2c, l1b));
            let r3 = add(sc(b0, -l2a), sc(b2, -l2b));
            let rc = lin(c0, c1, c2, self.c);
            let r3c = add(r3, rc);
            let j20 = cross(u1, r2);
            let j30 = cross(u1, add(r2, r3));
            let j31 = cross(u2, r3);
            let jc0 = cross(u1, add(r2, r3c));
            let jc1 = cross(u2, r3c);
            let jc2 = cross(u3, rc);
            let mut mm = [
                m2 * dot(j20, j20) + m3 * dot(j30, j30) + mc * dot(jc0, jc0),
                m3 * dot(j30, j31) + mc * dot(jc0, jc1),
                mc * dot(jc0, jc2),
                m3 * dot(j31, j31) + mc * dot(jc1, jc1),
                mc * dot(jc1, jc2),
                mc * dot(jc2, jc2),
            ];
            let wa = sc(u1, v[0]);
            let a2v = sc(u2, v[1]);
            let a3v = sc(u3, v[2]);
            let wb = add(wa, a2v);
            let wc = add(wb, a3v);
            let alb = cross(wa, a2v);
            let alc = add(alb, cross(wb, a3v));
            let acc2 = cross(wa, cross(wa, r2));
            let acc3 = add(acc2, add(cross(alb, r3), cross(wb, cross(wb, r3))));
            let accc = add(acc3, add(cross(alc, rc), cross(wc, cross(wc, rc))));
            let f2 = sc([acc2[0], acc2[1], acc2[2] + self.g], m2);
            let f3 = sc([acc3[0], acc3[1], acc3[2] + self.g], m3);
            let fc = sc([accc[0], accc[1], accc[2] + self.g], mc);
            let mut f = [
                -(dot(j20, f2) + dot(j30, f3) + dot(jc0, fc)) - self.damping[0] * v[0],
                -(dot(j31, f3) + dot(jc1, fc)) - self.damping[1] * v[1],
                -dot(jc2, fc) - self.damping[2] * v[2],
            ];
            if self.has_inertia {
                let (fa, fb, fcf) = ([a0, a1c, a2c], [b0, b1, b2], [c0, c1, c2]);
                let [i2, i3, ic] = &self.inertia;
                let (i2u1, i3u1, i3u2) = (iw(i2, fa, u1), iw(i3, fb, u1), iw(i3, fb, u2));
                let (icu1, icu2, icu3) = (iw(ic, fcf, u1), iw(ic, fcf, u2), iw(ic, fcf, u3));
                mm[0] += dot(u1, i2u1) + dot(u1, i3u1) + dot(u1, icu1);
                mm[1] += dot(u1, i3u2) + dot(u1, icu2);
                mm[2] += dot(u1, icu3);
                mm[3] += dot(u2, i3u2) + dot(u2, icu2);
                mm[4] += dot(u2, icu3);
                mm[5] += dot(u3, icu3);
                let t2 = cross(wa, iw(i2, fa, wa));
                let t3 = add(iw(i3, fb, alb), cross(wb, iw(i3, fb, wb)));
                let tc = add(iw(ic, fcf, alc), cross(wc, iw(ic, fcf, wc)));
                let t3c = add(t3, tc);
                f[0] -= dot(u1, add(t2, t3c));
                f[1] -= dot(u2, t3c);
                f[2] -= dot(u3, tc);
            }
            (mm, f)
        }
    }

    /// Cholesky of the 3x3 and two triangular solves.
    #[inline(always)]
    fn chol_solve(mm: &[f64; 6], f: &V) -> V {
        {
            let l00 = mm[0].sqrt();
            let l10 = mm[1] / l00;
            let l20 = mm[2] / l00;
            let l11 = (mm[3] - l10 * l10).sqrt();
            let l21 = (mm[4] - l20 * l10) / l11;
            let l22 = (mm[5] - l20 * l20 - l21 * l21).sqrt();
            let y0 = f[0] / l00;
            let y1 = (f[1] - l10 * y0) / l11;
            let y2 = (f[2] - l20 * y0 - l21 * y1) / l22;
            let x2 = y2 / l22;
            let x1 = (y1 - l21 * x2) / l11;
            let x0 = (y0 - l10 * x1 - l20 * x2) / l00;
            [x0, x1, x2]
        }
    }
}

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
                let (mm, f) = m.mass_and_forcing::<3>(0.0, black_box(&q), black_box(&qd));
                black_box((mm, f))
            })
        });
        g.bench_function(BenchmarkId::new("accel", name), |b| {
            b.iter(|| black_box(m.accel::<3>(0.0, black_box(&q), black_box(&qd)).unwrap()))
        });
        // The same q'' from the hand-flattened port (the floor to compare with).
        let ln = lean::Lean::new(&m.params, 0.0);
        let (qa, qda) = ([q[0], q[1], q[2]], [qd[0], qd[1], qd[2]]);
        let (want, got) = (m.accel::<3>(0.0, &q, &qd).unwrap(), ln.accel(qa, qda));
        assert!((0..3).all(|i| (want[i] - got[i]).abs() <= 1e-10 * want.amax().max(1.0)));
        g.bench_function(BenchmarkId::new("lean_accel", name), |b| {
            b.iter(|| black_box(ln.accel(black_box(qa), black_box(qda))))
        });
        let adj = ln.accel_adjugate(qa, qda).unwrap();
        assert!((0..3).all(|i| (want[i] - adj[i]).abs() <= 1e-10 * want.amax().max(1.0)));
        g.bench_function(BenchmarkId::new("lean_accel_adjugate", name), |b| {
            b.iter(|| black_box(ln.accel_adjugate(black_box(qa), black_box(qda))))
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
    // The core's integrator driving the hand-flattened right-hand side: splits the release's
    // time between the model and the integrator.
    let ln = lean::Lean::new(&m.params, 0.0);
    let y0 = SVector::<f64, 6>::from([Q0[0], Q0[1], Q0[2], 0.0, 0.0, 0.0]);
    // Both solves of the port through the same integration.
    let release = |accel: &dyn Fn([f64; 3], [f64; 3]) -> [f64; 3]| {
        let rhs = |_t: f64, y: &SVector<f64, 6>| {
            let a = accel([y[0], y[1], y[2]], [y[3], y[4], y[5]]);
            Ok(SVector::<f64, 6>::from([
                y[3], y[4], y[5], a[0], a[1], a[2],
            ]))
        };
        let mut last = 0.0;
        let rep = integrate::solve(
            rhs,
            0.0,
            y0,
            T_END,
            &opts,
            Some(&[T_END]),
            None,
            |_, y, _| {
                last = y[0];
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(rep.stats.nfev, 2192);
        last
    };
    g.bench_function("core_dopri5_lean_adjugate_rhs", |b| {
        b.iter(|| black_box(release(&|q, v| ln.accel_adjugate(q, v).unwrap())))
    });
    g.bench_function("core_dopri5_lean_rhs", |b| {
        b.iter(|| black_box(release(&|q, v| ln.accel(q, v))))
    });
    g.finish();
}

/// `BATCH` deterministic starts spread over a box of angles (at rest).
fn batch_starts() -> Vec<[f64; 3]> {
    (0..BATCH)
        .map(|i| {
            let u = i as f64 / BATCH as f64;
            [
                0.6 * u - 0.3,
                0.2 + 0.6 * ((7.0 * u) % 1.0),
                0.4 * ((13.0 * u) % 1.0),
            ]
        })
        .collect()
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

/// The Monte Carlo module itself (`montecarlo::run_samples`, statistics at every step, no
/// trajectories): the same `BATCH` fixed-base releases, and `BATCH` samples of the default
/// hand-shake study (balanced preset, light damping, start at equilibrium), at 1 and 2 threads.
fn bench_montecarlo(c: &mut Criterion) {
    use gimbal_rs::run::montecarlo::{
        default_components, disturbance::Disturbance, run_samples, run_study, Control, Initial,
        Job, SampleInput, StatsAt, Study,
    };
    let mut g = c.benchmark_group("montecarlo_5s");
    g.sample_size(10);
    g.throughput(Throughput::Elements(BATCH as u64));
    let m = model(Params::default());
    let samples: Vec<SampleInput> = batch_starts()
        .into_iter()
        .map(|q0| SampleInput {
            model: m.clone(),
            q0: q0.to_vec(),
            qd0: QD0.to_vec(),
            drawn: vec![],
        })
        .collect();
    let job = Job {
        t_span: (0.0, T_END),
        t_eval: None,
        stats_at: StatsAt::Steps,
        record: false,
        opts: SolverOptions::default(),
        events: vec![],
        stops: vec![],
    };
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
    // One pass outside the timing: the work per sample, for the report (run_all.py parses it).
    for (name, res) in [
        (
            "release_run_samples",
            run_samples(&samples, &job, Control::default()).unwrap(),
        ),
        (
            "hand_shake_study",
            run_study(&study, 7, 0..BATCH, &job, Control::default()).unwrap(),
        ),
    ] {
        let n = res.len() as f64;
        let nfev: f64 = res.iter().map(|r| r.solver.nfev as f64).sum::<f64>() / n;
        let steps: f64 = res.iter().map(|r| r.solver.n_accepted as f64).sum::<f64>() / n;
        let failed = res.iter().filter(|r| r.status != 0).count();
        eprintln!("WORK montecarlo_5s/{name}: mean nfev {nfev:.0}, mean accepted steps {steps:.0}, failed {failed}");
    }
    for threads in [1usize, 2] {
        let ctl = Control {
            threads: Some(threads),
            ..Default::default()
        };
        g.bench_function(
            BenchmarkId::new("release_run_samples_threads", threads),
            |b| b.iter(|| black_box(run_samples(&samples, &job, ctl).unwrap().len())),
        );
        g.bench_function(BenchmarkId::new("hand_shake_study_threads", threads), |b| {
            b.iter(|| black_box(run_study(&study, 7, 0..BATCH, &job, ctl).unwrap().len()))
        });
    }
    // What the lanes gain: the scalar engine (one sample at a time) on one thread, and the
    // lanes capped at each instruction set this CPU has (the wheel picks the widest).
    let scalar = Control {
        threads: Some(1),
        scalar: true,
        ..Default::default()
    };
    g.bench_function(BenchmarkId::new("release_scalar_threads", 1), |b| {
        b.iter(|| black_box(run_samples(&samples, &job, scalar).unwrap().len()))
    });
    g.bench_function(BenchmarkId::new("hand_shake_scalar_threads", 1), |b| {
        b.iter(|| black_box(run_study(&study, 7, 0..BATCH, &job, scalar).unwrap().len()))
    });
    let one = Control {
        threads: Some(1),
        ..Default::default()
    };
    for isa in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
        if isa > Isa::detected() {
            continue;
        }
        simd::set_isa_cap(Some(isa));
        g.bench_function(BenchmarkId::new("release_lanes_isa", isa.name()), |b| {
            b.iter(|| black_box(run_samples(&samples, &job, one).unwrap().len()))
        });
        g.bench_function(BenchmarkId::new("hand_shake_lanes_isa", isa.name()), |b| {
            b.iter(|| black_box(run_study(&study, 7, 0..BATCH, &job, one).unwrap().len()))
        });
    }
    simd::set_isa_cap(None);
    g.finish();
}

criterion_group!(
    benches,
    bench_terms,
    bench_release,
    bench_batch,
    bench_montecarlo
);
criterion_main!(benches);
