//! Reference problems with known answers, each run through the full model and integrator:
//! conservation laws, a reduction to a compound pendulum, and the equivalence of a uniformly
//! accelerated base with a tilted gravity field.

#![allow(clippy::field_reassign_with_default, clippy::needless_range_loop)]

use gimbal_rs::integrate::{solve, SolverOptions, Status};
use gimbal_rs::{simulate, simulate_with, BaseMode, Model, Params, Profile};
use nalgebra::{Matrix3, SVector, Vector3};

fn tight() -> SolverOptions {
    SolverOptions {
        rtol: 1e-10,
        atol: vec![1e-12],
        ..Default::default()
    }
}

fn grid(t1: f64, n: usize) -> Vec<f64> {
    (0..=n).map(|i| t1 * i as f64 / n as f64).collect()
}

/// Small deterministic generator for parameter variations (no dependency needed).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

fn random_params(rng: &mut Lcg) -> Params {
    let mut p = Params::default();
    p.m1 = rng.range(0.1, 1.0);
    p.m2 = rng.range(0.1, 0.5);
    p.m3 = rng.range(0.1, 0.5);
    p.mc = rng.range(0.3, 1.5);
    p.l1a = rng.range(0.05, 0.2);
    p.l1b = rng.range(0.05, 0.2);
    p.l2a = rng.range(0.05, 0.2);
    p.l2b = rng.range(0.05, 0.2);
    p.camera_offset = Vector3::new(
        rng.range(-0.05, 0.05),
        rng.range(-0.05, 0.05),
        rng.range(0.0, 0.08),
    );
    p.ic = gimbal_rs::model::params::box_inertia(
        p.mc,
        rng.range(0.05, 0.15),
        rng.range(0.05, 0.1),
        rng.range(0.05, 0.1),
    );
    p.i2 = gimbal_rs::model::params::cylinder_inertia(p.m2, 0.025, 0.03, 0);
    p.i3 = gimbal_rs::model::params::cylinder_inertia(p.m3, 0.025, 0.03, 2);
    p
}

#[test]
fn energy_is_conserved_on_a_fixed_base() {
    let mut rng = Lcg(7);
    for _ in 0..5 {
        let p = random_params(&mut rng);
        let theta = rng.range(-0.5, 0.5);
        let m = Model::new(p, BaseMode::Fixed { theta }, None).unwrap();
        let tr = simulate(
            &m,
            &[0.3, 1.0, -0.4],
            &[0.5, -1.0, 2.0],
            (0.0, 2.0),
            Some(&grid(2.0, 200)),
            &tight(),
            None,
        )
        .unwrap();
        assert_eq!(tr.status, Some(Status::Success));
        let e: Vec<f64> = tr
            .kinetic
            .iter()
            .zip(&tr.potential)
            .map(|(a, b)| a + b)
            .collect();
        let scale = tr.kinetic.iter().cloned().fold(0.0, f64::max);
        let drift = e.iter().map(|x| (x - e[0]).abs()).fold(0.0, f64::max);
        assert!(
            drift < 1e-7 * scale.max(1e-3),
            "energy drift {drift} (kinetic scale {scale})"
        );
    }
}

#[test]
fn damping_dissipates_exactly_the_work_it_does() {
    let mut p = Params::balanced();
    p.damping = Vector3::new(0.01, 0.02, 0.005);
    let m = Model::new(p.clone(), BaseMode::Fixed { theta: 0.2 }, None).unwrap();
    let te = grid(3.0, 3000);
    let tr = simulate(
        &m,
        &[0.1, 0.7, 0.2],
        &[2.0, 1.0, -3.0],
        (0.0, 3.0),
        Some(&te),
        &tight(),
        None,
    )
    .unwrap();
    // E(t) - E(0) = -int sum c_k qd_k^2 dt (trapezoid on a fine grid).
    let power: Vec<f64> = (0..tr.len())
        .map(|i| {
            (0..3)
                .map(|k| p.damping[k] * tr.qd[3 * i + k].powi(2))
                .sum()
        })
        .collect();
    let mut work = 0.0;
    for i in 1..tr.len() {
        work += 0.5 * (power[i] + power[i - 1]) * (te[i] - te[i - 1]);
    }
    let n = tr.len() - 1;
    let de = tr.kinetic[n] + tr.potential[n] - tr.kinetic[0] - tr.potential[0];
    assert!(
        (de + work).abs() < 1e-5 * work,
        "dE = {de}, dissipated {work}"
    );
}

fn momentum_x(m: &Model, t: f64, q: &[f64], qd: &[f64]) -> f64 {
    let p = &m.params;
    let k = m.kinematics::<4>(
        t,
        &SVector::from_column_slice(q),
        &SVector::from_column_slice(qd),
    );
    let masses = [p.m1, p.m2, p.m3, p.mc];
    (0..4).map(|i| masses[i] * k.v[i].x).sum()
}

#[test]
fn free_base_conserves_momentum_and_a_force_adds_its_impulse() {
    let mut rng = Lcg(11);
    let p = random_params(&mut rng);
    let free = Model::new(
        p.clone(),
        BaseMode::ForceDriven {
            force: Profile::Constant(0.0),
            theta: Profile::Constant(0.3),
        },
        None,
    )
    .unwrap();
    let q0 = [0.2, 0.9, -0.3, 0.0];
    let qd0 = [1.0, -0.5, 2.0, 0.1];
    let tr = simulate(
        &free,
        &q0,
        &qd0,
        (0.0, 2.0),
        Some(&grid(2.0, 40)),
        &tight(),
        None,
    )
    .unwrap();
    let p0 = momentum_x(&free, 0.0, &q0, &qd0);
    for i in 0..tr.len() {
        let pi = momentum_x(
            &free,
            tr.t[i],
            &tr.q[4 * i..4 * i + 4],
            &tr.qd[4 * i..4 * i + 4],
        );
        assert!(
            (pi - p0).abs() < 1e-8,
            "momentum {pi} vs {p0} at t = {}",
            tr.t[i]
        );
    }
    // A smooth force ramp under a moving tilt: the momentum gained is the force's integral.
    let force = Profile::SmoothStep {
        t0: 0.2,
        t1: 0.7,
        v0: 0.0,
        v1: 0.5,
    };
    let pushed = Model::new(
        p,
        BaseMode::ForceDriven {
            force,
            theta: Profile::sine(0.2, 0.5, 0.0, 0.0),
        },
        None,
    )
    .unwrap();
    let tr = simulate(
        &pushed,
        &q0,
        &qd0,
        (0.0, 1.5),
        Some(&[0.0, 1.5]),
        &tight(),
        None,
    )
    .unwrap();
    let p_end = momentum_x(&pushed, 1.5, &tr.q[4..8], &tr.qd[4..8]);
    // The integral of the smoothstep from 0.2 to 0.7 is half its rise; then 0.8 s at 0.5 N.
    let impulse = 0.5 * 0.5 * 0.5 + 0.5 * 0.8;
    assert!(
        (p_end - momentum_x(&pushed, 0.0, &q0, &qd0) - impulse).abs() < 1e-8,
        "{p_end}"
    );
}

#[test]
fn decoupled_geometry_reduces_to_a_compound_pendulum() {
    // L1a = L2a = 0 puts motor 1's axis through motor 2; with the camera on the psi axis and a
    // symmetric camera inertia, rho and psi stay at rest and phi is a compound pendulum.
    let mut p = Params::default();
    p.l1a = 0.0;
    p.l2a = 0.0;
    let cz = 0.03;
    p.camera_offset = Vector3::new(0.0, 0.0, cz);
    let (a, c) = (2e-3, 1e-3);
    p.ic = Matrix3::from_diagonal(&Vector3::new(a, a, c));
    // Without it, M is truly singular at phi = 0: rho and psi share one axis and no mass sits
    // off it (the gimbal lock of a point-mass model).
    p.i2 = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 2e-4));
    let inertia = p.m3 * p.l2b.powi(2) + p.mc * (p.l2b - cz).powi(2) + a;
    let k = p.g * (p.m3 * p.l2b + p.mc * (p.l2b - cz)) / inertia;
    let m = Model::new(p, BaseMode::Fixed { theta: 0.0 }, None).unwrap();
    let te = grid(3.0, 60);
    let phi0 = 1.2;
    let tr = simulate(
        &m,
        &[0.4, phi0, -0.7],
        &[0.0; 3],
        (0.0, 3.0),
        Some(&te),
        &tight(),
        None,
    )
    .unwrap();
    // The 1-DOF pendulum phi'' = -k sin(phi), integrated separately.
    let pend = |_t: f64, y: &SVector<f64, 2>| Ok(SVector::<f64, 2>::new(y[1], -k * y[0].sin()));
    let mut phi_ref = vec![];
    let opts = SolverOptions {
        rtol: 1e-12,
        atol: vec![1e-14],
        ..Default::default()
    };
    solve(
        pend,
        0.0,
        SVector::<f64, 2>::new(phi0, 0.0),
        3.0,
        &opts,
        Some(&te),
        None,
        |_, y, _| {
            phi_ref.push(y[0]);
            Ok(())
        },
    )
    .unwrap();
    for i in 0..tr.len() {
        assert!(
            (tr.q[3 * i] - 0.4).abs() < 1e-9,
            "rho moved at t = {}",
            tr.t[i]
        );
        assert!(
            (tr.q[3 * i + 2] + 0.7).abs() < 1e-9,
            "psi moved at t = {}",
            tr.t[i]
        );
        assert!(
            (tr.q[3 * i + 1] - phi_ref[i]).abs() < 1e-7,
            "phi {} vs {}",
            tr.q[3 * i + 1],
            phi_ref[i]
        );
    }
}

#[test]
fn a_point_mass_gimbal_locked_with_nothing_off_axis_is_refused_as_gimbal_lock() {
    let mut p = Params::default();
    p.l1a = 0.0;
    p.l2a = 0.0;
    p.camera_offset = Vector3::new(0.0, 0.0, 0.03);
    p.ic = Matrix3::from_diagonal(&Vector3::new(2e-3, 2e-3, 1e-3));
    let m = Model::new(p, BaseMode::Fixed { theta: 0.0 }, None).unwrap();
    let err = m
        .accel::<3>(0.0, &SVector::from([0.1, 0.0, 0.2]), &SVector::zeros())
        .unwrap_err();
    assert!(err.to_string().contains("gimbal lock"), "{err}");
    // Away from the lock the same gimbal is fine.
    assert!(m
        .accel::<3>(0.0, &SVector::from([0.1, 0.5, 0.2]), &SVector::zeros())
        .is_ok());
}

#[test]
fn accelerating_base_equals_tilted_gravity() {
    // A base accelerating at a along i is, in the base frame, gravity tilted by -atan(a / g)
    // about j with magnitude sqrt(g^2 + a^2).
    let mut rng = Lcg(3);
    let p = random_params(&mut rng);
    let acc = 3.0;
    let q0 = [0.3, 0.8, -0.2];
    let qd0 = [0.2, 0.0, -0.5];
    let te = grid(1.0, 20);
    let accelerated = Model::new(
        p.clone(),
        BaseMode::Prescribed {
            channels: Box::new([
                Profile::Polynomial(vec![0.0, 0.0, 0.5 * acc]),
                Profile::Constant(0.0),
                Profile::Constant(0.0),
                Profile::Constant(0.0),
                Profile::Constant(0.0),
                Profile::Constant(0.0),
            ]),
        },
        None,
    )
    .unwrap();
    let mut tilted_p = p;
    tilted_p.g = (tilted_p.g.powi(2) + acc * acc).sqrt();
    let g0 = Params::default().g;
    let tilted = Model::new(
        tilted_p,
        BaseMode::Fixed {
            theta: -(acc / g0).atan(),
        },
        None,
    )
    .unwrap();
    let a = simulate(
        &accelerated,
        &q0,
        &qd0,
        (0.0, 1.0),
        Some(&te),
        &tight(),
        None,
    )
    .unwrap();
    let b = simulate(&tilted, &q0, &qd0, (0.0, 1.0), Some(&te), &tight(), None).unwrap();
    for i in 0..a.q.len() {
        assert!(
            (a.q[i] - b.q[i]).abs() < 1e-7,
            "q[{i}]: {} vs {}",
            a.q[i],
            b.q[i]
        );
    }
}

#[test]
fn stats_only_runs_match_full_runs() {
    let m = Model::new(Params::default(), BaseMode::Fixed { theta: 0.0 }, None).unwrap();
    let te = grid(1.0, 10);
    let full = simulate(
        &m,
        &[0.3, 0.5, 0.2],
        &[0.0; 3],
        (0.0, 1.0),
        Some(&te),
        &SolverOptions::default(),
        None,
    )
    .unwrap();
    let mut qs = vec![];
    let rep = simulate_with(
        &m,
        &[0.3, 0.5, 0.2],
        &[0.0; 3],
        (0.0, 1.0),
        Some(&te),
        &SolverOptions::default(),
        None,
        |_, q, _, _| {
            qs.extend_from_slice(q);
            Ok(())
        },
    )
    .unwrap();
    assert_eq!(qs, full.q);
    assert_eq!(rep.stats, full.stats);
}

#[test]
fn a_short_force_pulse_is_never_stepped_over() {
    // 10 N for 50 ms on a base at rest: the run must restart at both edges and gain 0.5 N s.
    let p = Params::balanced();
    let force = Profile::Pulse {
        t0: 1.0,
        width: 0.05,
        amplitude: 10.0,
    };
    let m = Model::new(
        p,
        BaseMode::ForceDriven {
            force,
            theta: Profile::Constant(0.0),
        },
        None,
    )
    .unwrap();
    assert_eq!(m.breakpoints(0.0, 3.0), vec![1.0, 1.05]);
    let q0 = [0.0, 0.0, 0.0, 0.0];
    let tr = simulate(
        &m,
        &q0,
        &q0,
        (0.0, 3.0),
        None,
        &SolverOptions::default(),
        None,
    )
    .unwrap();
    assert_eq!(tr.status, Some(Status::Success));
    let n = tr.len() - 1;
    let gained = momentum_x(&m, 3.0, &tr.q[4 * n..4 * n + 4], &tr.qd[4 * n..4 * n + 4]);
    assert!((gained - 0.5).abs() < 1e-9, "momentum gained {gained}");
    // Output times are strictly increasing across the restarts (no duplicated end points).
    assert!(tr.t.windows(2).all(|w| w[1] > w[0]));
    assert!(tr.t.contains(&1.0) && tr.t.contains(&1.05));
    // Backward through the same pulse also restarts at its edges.
    let back = simulate(
        &m,
        &tr.q[4 * n..4 * n + 4],
        &tr.qd[4 * n..4 * n + 4],
        (3.0, 0.0),
        Some(&[0.0]),
        &tight(),
        None,
    )
    .unwrap();
    assert!(back.qd[3].abs() < 1e-8, "back at rest: {}", back.qd[3]);
}
