//! The Monte Carlo lanes give the same numbers, bit for bit, whichever instruction set runs
//! them (AVX-512, AVX2 or the portable baseline): no fused multiply-adds, and a sine of their
//! own. Its own test binary, because the instruction-set cap is process-wide.

use gimbal_rs::montecarlo::disturbance::Disturbance;
use gimbal_rs::montecarlo::{
    default_components, run_samples, run_study, Control, Initial, Job, SampleInput, StatsAt, Study,
};
use gimbal_rs::simd::{self, Isa};
use gimbal_rs::{BaseMode, Model, Params, SolverOptions};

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
    };
    let release: Vec<SampleInput> = (0..13)
        .map(|i| SampleInput {
            model: Model::new(Params::default(), BaseMode::Fixed { theta: 0.0 }, None).unwrap(),
            q0: vec![0.1 * i as f64, 0.5, 0.2],
            qd0: vec![0.0; 3],
            drawn: vec![],
        })
        .collect();
    let run = |isa: Isa| {
        simd::set_isa_cap(Some(isa));
        assert!(simd::isa() <= isa);
        let a = run_study(&study, 3, 0..21, &job, Control::default()).unwrap();
        let b = run_samples(&release, &job, Control::default()).unwrap();
        (simd::isa(), a, b)
    };
    let (_, base_a, base_b) = run(Isa::Portable);
    assert!(base_a.iter().chain(&base_b).all(|r| r.status == 0));
    let found = Isa::detected();
    for isa in [Isa::Avx2, Isa::Avx512] {
        let (used, a, b) = run(isa);
        assert_eq!(used, isa.min(found));
        assert_eq!(a, base_a, "hand shake on {used:?} differs from portable");
        assert_eq!(b, base_b, "releases on {used:?} differ from portable");
    }
    simd::set_isa_cap(None);
}
