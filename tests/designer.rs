//! The designer's Rust core against independent computations: the dual-number linearisation
//! against central differences of the forward dynamics, inverse dynamics against the forward
//! dynamics driven by its torques, and the held-camera trajectory against its own orientation
//! and finite differences in time.

use gimbal_rs::designer::{self, Start, LOCK_TOL};
use gimbal_rs::{BaseMode, Model, Params, Profile};
use nalgebra::{SVector, Vector3};

fn hand() -> BaseMode {
    BaseMode::Prescribed {
        channels: Box::new([
            Profile::sine(0.004, 1.1, 0.0, 0.0),
            Profile::sine(0.003, 0.9, 0.7, 0.0),
            Profile::sine(0.005, 0.7, 1.9, 0.0),
            Profile::sine(0.05, 1.3, 0.3, 0.0),
            Profile::sine(0.07, 0.8, 2.4, 0.0),
            Profile::sine(0.09, 0.6, 1.0, 0.0),
        ]),
    }
}

fn bases() -> Vec<BaseMode> {
    vec![
        BaseMode::Fixed { theta: 0.2 },
        BaseMode::ForceDriven {
            force: Profile::sine(1.5, 2.0, 0.0, 0.3),
            theta: Profile::sine(0.1, 0.5, 0.2, 0.0),
        },
        hand(),
    ]
}

fn params() -> Params {
    Params {
        damping: Vector3::new(0.02, 0.03, 0.01),
        ic: nalgebra::Matrix3::from_diagonal(&Vector3::new(1e-3, 2e-3, 1.5e-3)),
        ..Default::default()
    }
}

/// q'' with torques tau (any N).
fn accel<const N: usize>(model: &Model, t: f64, q: &[f64], qd: &[f64], tau: [f64; 3]) -> Vec<f64> {
    let torques = tau.map(Profile::Constant);
    let m = Model::new(model.params.clone(), model.base.clone(), Some(torques)).unwrap();
    m.accel::<N>(
        t,
        &SVector::<f64, N>::from_column_slice(q),
        &SVector::<f64, N>::from_column_slice(qd),
    )
    .unwrap()
    .as_slice()
    .to_vec()
}

fn check_linearization<const N: usize>(model: &Model) {
    let t = 0.37;
    let q: Vec<f64> = [0.3, 0.8, -0.5, 0.02][..N].to_vec();
    let qd: Vec<f64> = [0.4, -0.3, 0.7, 0.1][..N].to_vec();
    let tau = [0.05, -0.1, 0.02];
    let lin = designer::linearize(model, t, &q, &qd, tau).unwrap();
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for j in 0..(2 * N + 3) {
        let (mut qp, mut qdp, mut tp) = (q.clone(), qd.clone(), tau);
        let (mut qm, mut qdm, mut tm) = (q.clone(), qd.clone(), tau);
        if j < N {
            qp[j] += h;
            qm[j] -= h;
        } else if j < 2 * N {
            qdp[j - N] += h;
            qdm[j - N] -= h;
        } else {
            tp[j - 2 * N] += h;
            tm[j - 2 * N] -= h;
        }
        let fp = accel::<N>(model, t, &qp, &qdp, tp);
        let fm = accel::<N>(model, t, &qm, &qdm, tm);
        for i in 0..N {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            let exact = if j < 2 * N {
                lin.a[(N + i, j)]
            } else {
                lin.b[(N + i, j - 2 * N)]
            };
            worst = worst.max((fd - exact).abs() / (1.0 + exact.abs()));
        }
    }
    // Central differences are good to about h^2 + eps / h ~ 1e-9 here.
    assert!(
        worst < 1e-7,
        "{} base: worst relative gap {worst:e}",
        model.base.kind()
    );
    let qdd = accel::<N>(model, t, &q, &qd, tau);
    for (i, (got, want)) in lin.qdd.iter().zip(&qdd).enumerate() {
        assert!((got - want).abs() < 1e-12);
        assert_eq!(lin.a[(i, N + i)], 1.0);
    }
}

#[test]
fn dual_linearization_matches_central_differences_in_every_base_mode() {
    for base in bases() {
        let model = Model::new(params(), base, None).unwrap();
        if model.ncoords() == 3 {
            check_linearization::<3>(&model);
        } else {
            check_linearization::<4>(&model);
        }
    }
}

#[test]
fn inverse_dynamics_torques_reproduce_the_accelerations() {
    for base in bases() {
        let model = Model::new(params(), base, None).unwrap();
        let k = model.ncoords();
        let t = [0.0, 0.4, 1.3];
        let q: Vec<f64> = (0..3 * k).map(|i| 0.1 * i as f64 - 0.4).collect();
        let qd: Vec<f64> = (0..3 * k).map(|i| 0.3 - 0.07 * i as f64).collect();
        let qdd: Vec<f64> = (0..3 * k).map(|i| (i as f64).sin()).collect();
        let id = designer::inverse_dynamics(&model, &t, &q, &qd, &qdd).unwrap();
        for s in 0..3 {
            let r = s * k..(s + 1) * k;
            let tau = [id.tau[s * k], id.tau[s * k + 1], id.tau[s * k + 2]];
            // The slide's force: run the forward dynamics with exactly that push.
            let m = match &model.base {
                BaseMode::ForceDriven { theta, .. } => Model::new(
                    model.params.clone(),
                    BaseMode::ForceDriven {
                        force: Profile::Constant(id.tau[s * k + 3]),
                        theta: theta.clone(),
                    },
                    None,
                )
                .unwrap(),
                _ => model.clone(),
            };
            let got = if k == 3 {
                accel::<3>(&m, t[s], &q[r.clone()], &qd[r.clone()], tau)
            } else {
                accel::<4>(&m, t[s], &q[r.clone()], &qd[r.clone()], tau)
            };
            for i in 0..k {
                assert!(
                    (got[i] - qdd[s * k + i]).abs() < 1e-9,
                    "{}: {got:?} vs {:?}",
                    model.base.kind(),
                    &qdd[r.clone()]
                );
            }
        }
    }
    // Reaction forces: at rest on a level fixed base the camera carries its weight, arm 2 that
    // and motor 3's, arm 1 everything beyond motor 1.
    let p = params();
    let model = Model::new(p.clone(), BaseMode::Fixed { theta: 0.0 }, None).unwrap();
    let z = vec![0.0; 3];
    let q = vec![0.2, 0.0, 0.0];
    let id = designer::inverse_dynamics(&model, &[0.0], &q, &z, &z).unwrap();
    let g = p.g;
    assert!((id.f_cam[2] - p.mc * g).abs() < 1e-12);
    assert!((id.f_a2[2] - (p.mc + p.m3) * g).abs() < 1e-12);
    assert!((id.f_a1[2] - (p.mc + p.m3 + p.m2) * g).abs() < 1e-12);
}

#[test]
fn a_held_camera_keeps_its_world_orientation() {
    let model = Model::new(params(), hand(), None).unwrap();
    let target = designer::kinematics::ry(-0.3) * designer::kinematics::rx(0.4);
    let t: Vec<f64> = (0..=400).map(|i| i as f64 * 0.005).collect();
    let h = designer::hold_orientation(&model, &t, &target, Start::Branch(1.0), LOCK_TOL).unwrap();
    let dt = 0.005;
    for i in 0..t.len() {
        let q = [h.q[3 * i], h.q[3 * i + 1], h.q[3 * i + 2]];
        let r = model.base_pose(t[i]).r * designer::zxz(&q);
        assert!((r - target).amax() < 1e-12);
        if i > 0 && i + 1 < t.len() {
            for k in 0..3 {
                let fd = (h.q[3 * (i + 1) + k] - h.q[3 * (i - 1) + k]) / (2.0 * dt);
                assert!((fd - h.qd[3 * i + k]).abs() < 2e-3 * (1.0 + h.qd[3 * i + k].abs()));
                let fdd = (h.qd[3 * (i + 1) + k] - h.qd[3 * (i - 1) + k]) / (2.0 * dt);
                assert!((fdd - h.qdd[3 * i + k]).abs() < 5e-3 * (1.0 + h.qdd[3 * i + k].abs()));
            }
        }
    }
    // At lock it cannot be held: a typed error naming the time.
    let e = designer::hold_orientation(
        &model,
        &t,
        &nalgebra::Matrix3::identity(),
        Start::Branch(1.0),
        0.2,
    )
    .unwrap_err();
    assert!(e.to_string().contains("gimbal lock"), "{e}");
}
