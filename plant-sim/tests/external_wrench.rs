//! External wrenches (contact, collision pulses) in the dynamics, checked by the principle of
//! virtual work: a wrench `w` acting on link k does the work of the joint torques `J_k^T w`,
//! with `J_k` the link frame's geometric Jacobian (itself checked against Pinocchio in
//! `pinocchio_reference.rs`). So the actuators need `J_k^T w` less (inverse dynamics), and the
//! arm accelerates as if the actuators gave `J_k^T w` more (forward dynamics, every algorithm).

use std::path::Path;

use nalgebra::{DVector, Vector3};
use plant_sim::dynamics::{Dynamics, Force};
use plant_sim::model::urdf::load_urdf;
use plant_sim::model::{Pose, RobotModel, Rotor, RotorModel};

const ROBOTS: [&str; 3] = ["two_dof_planar.urdf", "three_dof_mixed.urdf", "six_dof_modular.urdf"];

fn model(urdf: &str, rotor_model: RotorModel) -> RobotModel {
    load_urdf(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/urdf").join(urdf))
        .unwrap()
        .with_uniform_rotor(Rotor { inertia_kgm2: 1.2e-5, gear_ratio: 100.0 })
        .with_rotor_model(rotor_model)
}

fn state(n: usize, k: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let q = (0..n).map(|i| 0.6 * ((i + 1) as f64 * 1.1 + k as f64).sin()).collect();
    let qd = (0..n).map(|i| 1.2 * ((i + 2) as f64 * 0.9 - k as f64).cos()).collect();
    let qdd = (0..n).map(|i| 1.7 * ((i + 3) as f64 * 0.5 + k as f64).sin()).collect();
    (q, qd, qdd)
}

/// A wrench on link `k` only, in link k's frame about its origin (as `f_ext` takes it).
fn wrench_on(n: usize, k: usize, seed: usize) -> Vec<Force> {
    let s = seed as f64;
    let mut f = vec![Force { ang: Vector3::zeros(), lin: Vector3::zeros() }; n];
    f[k] = Force {
        ang: Vector3::new(0.3 * (s + 1.0).sin(), -0.2 + 0.1 * s, 0.4 * (2.0 * s).cos()),
        lin: Vector3::new(2.0 * (s + 0.5).cos(), 1.5, -3.0 * (s + 0.3).sin()),
    };
    f
}

/// `J_k^T w`: the joint torques of the wrench `f[k]` (rotated to world axes, where the
/// Jacobian's rows are; rows 0-2 linear, 3-5 angular).
fn generalized_force(d: &mut Dynamics, q: &[f64], k: usize, f: &[Force]) -> DVector<f64> {
    let j = d.frame_jacobian(q, k, &Pose::IDENTITY).clone();
    let r = d.poses()[k].rotation;
    let (lin, ang) = (r * f[k].lin, r * f[k].ang);
    let w = DVector::from_vec(vec![lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]);
    j.transpose() * w
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn inverse_dynamics_takes_the_virtual_work_of_an_external_wrench_off_the_actuators() {
    for urdf in ROBOTS {
        for rotor in [RotorModel::None, RotorModel::Armature, RotorModel::Exact] {
            let mut d = Dynamics::new(model(urdf, rotor));
            let n = d.dof();
            for k in 0..n {
                let (q, qd, qdd) = state(n, k);
                let f = wrench_on(n, k, k);
                let free = d.rnea(&q, &qd, &qdd, true, None).0.to_vec();
                let loaded = d.rnea(&q, &qd, &qdd, true, Some(&f)).0.to_vec();
                let jtw = generalized_force(&mut d, &q, k, &f);
                let expected: Vec<f64> = (0..n).map(|i| free[i] - jtw[i]).collect();
                let err = max_abs_diff(&loaded, &expected);
                assert!(err < 1e-12, "{urdf} {rotor:?}, wrench on link {k}: {err:e}");
                assert!(jtw.amax() > 0.1, "{urdf}: the wrench does work");
                // Joints after k carry none of it.
                assert!(max_abs_diff(&loaded[k + 1..], &free[k + 1..]) < 1e-12);
            }
        }
    }
}

#[test]
fn every_forward_dynamics_accelerates_under_an_external_wrench_as_under_its_joint_torques() {
    for urdf in ROBOTS {
        for rotor in [RotorModel::None, RotorModel::Armature, RotorModel::Exact] {
            let mut d = Dynamics::new(model(urdf, rotor));
            let n = d.dof();
            for k in 0..n {
                let (q, qd, _) = state(n, k + 7);
                let tau: Vec<f64> = (0..n).map(|i| 0.5 * (i as f64 - 1.0)).collect();
                let f = wrench_on(n, k, k + 3);
                let jtw = generalized_force(&mut d, &q, k, &f);
                let tau_plus: Vec<f64> = (0..n).map(|i| tau[i] + jtw[i]).collect();
                let expected = d.forward_dynamics_cholesky(&q, &qd, &tau_plus, None).to_vec();
                let sensed_expected = d.transmitted_torques().to_vec();
                let cholesky = d.forward_dynamics_cholesky(&q, &qd, &tau, Some(&f)).to_vec();
                let err = max_abs_diff(&cholesky, &expected);
                assert!(err < 1e-9, "{urdf} {rotor:?} CRBA, wrench on link {k}: {err:e}");
                // The sensors read the actuator torque that reaches each link: the wrench's
                // share is not the actuators', so the readings differ by it.
                let sensed = d.transmitted_torques().to_vec();
                let diff: Vec<f64> = (0..n).map(|i| sensed_expected[i] - sensed[i] - jtw[i]).collect();
                assert!(diff.iter().all(|x| x.abs() < 1e-9), "{urdf} {rotor:?}: sensor torques {diff:?}");
                if rotor != RotorModel::Exact {
                    let aba = d.aba(&q, &qd, &tau, Some(&f)).to_vec();
                    let err = max_abs_diff(&aba, &expected);
                    assert!(err < 1e-9, "{urdf} {rotor:?} ABA, wrench on link {k}: {err:e}");
                }
            }
        }
    }
}

/// The CRBA forward dynamics takes the transmitted (sensor) torques from its own solve and the
/// rotor rows of `M` instead of a second RNEA: they must equal what RNEA gives for the solved
/// acceleration, for every rotor model, with and without an external wrench.
#[test]
fn forward_dynamics_transmitted_torques_equal_rnea_at_the_solved_acceleration() {
    for urdf in ROBOTS {
        for rotor in [RotorModel::None, RotorModel::Armature, RotorModel::Exact] {
            let mut d = Dynamics::new(model(urdf, rotor));
            let n = d.dof();
            for k in 0..n {
                let (q, qd, _) = state(n, k + 11);
                let tau: Vec<f64> = (0..n).map(|i| 0.7 * (1.0 - i as f64)).collect();
                let f = wrench_on(n, k, k + 5);
                for ext in [None, Some(f.as_slice())] {
                    let qdd = d.forward_dynamics_cholesky(&q, &qd, &tau, ext).to_vec();
                    let sensed = d.transmitted_torques().to_vec();
                    let (_, link) = d.rnea(&q, &qd, &qdd, true, ext);
                    let err = max_abs_diff(&sensed, link);
                    let scale = link.iter().fold(1.0f64, |m, x| m.max(x.abs()));
                    assert!(err < 1e-10 * scale, "{urdf} {rotor:?}, wrench {}: {err:e}", ext.is_some());
                }
            }
        }
    }
}
