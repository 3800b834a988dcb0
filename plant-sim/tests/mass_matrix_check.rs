//! `Dynamics::check_mass_matrix`: the guard that refuses a robot whose mass matrix cannot be
//! inverted, checked against the closed-form eigenvalues of a 2 x 2 mass matrix.

use std::path::Path;

use plant_sim::dynamics::{Dynamics, SINGULAR_RELATIVE_EIGENVALUE};
use plant_sim::model::urdf::load_urdf;
use plant_sim::model::{RobotModel, RotorModel};

fn planar(distal_scale: f64) -> RobotModel {
    let mut m = load_urdf(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/urdf/two_dof_planar.urdf"))
        .unwrap()
        .with_rotor_model(RotorModel::None);
    let body = &mut m.joints[1].body;
    body.mass *= distal_scale;
    body.inertia_com *= distal_scale;
    m
}

/// The eigenvalues of a symmetric 2 x 2 matrix, (smaller, larger), in closed form.
fn eigenvalues_2x2(a: f64, b: f64, d: f64) -> (f64, f64) {
    let mean = 0.5 * (a + d);
    let r = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    (mean - r, mean + r)
}

#[test]
fn a_nearly_massless_distal_link_is_refused_with_the_true_extreme_eigenvalues() {
    // distal inertia 1e-16 of the real one: lambda_min / lambda_max ~ 1e-16, below 1e-12.
    for (k, q) in [[0.0, 0.0], [0.4, -1.1], [-2.0, 2.5], [1.0, 0.3]].iter().enumerate() {
        let mut d = Dynamics::new(planar(1e-16));
        let m = d.mass_matrix(q).clone();
        let (lo, hi) = eigenvalues_2x2(m[(0, 0)], m[(0, 1)], m[(1, 1)]);
        assert!(lo < SINGULAR_RELATIVE_EIGENVALUE * hi, "case {k}: the case must be near-singular");
        let e = d.check_mass_matrix(q).expect_err("a near-singular mass matrix is refused");
        assert!((e.largest - hi).abs() <= 1e-12 * hi, "case {k}: largest {} vs {hi}", e.largest);
        assert!(e.smallest <= SINGULAR_RELATIVE_EIGENVALUE * hi, "case {k}: smallest {}", e.smallest);
        assert_eq!((e.joint, e.name.as_str()), (1, "joint2"), "case {k}: the distal joint carries (almost) nothing");
        assert_eq!(e.q, q.to_vec());
    }
}

#[test]
fn a_light_but_real_distal_link_passes() {
    // 1e-9 of the real inertia: lambda_min / lambda_max ~ 1e-9, above the 1e-12 threshold.
    for q in [[0.0, 0.0], [0.4, -1.1], [-2.0, 2.5]] {
        let mut d = Dynamics::new(planar(1e-9));
        let m = d.mass_matrix(&q).clone();
        let (lo, hi) = eigenvalues_2x2(m[(0, 0)], m[(0, 1)], m[(1, 1)]);
        assert!(lo > 100.0 * SINGULAR_RELATIVE_EIGENVALUE * hi);
        assert!(d.check_mass_matrix(&q).is_ok());
    }
    // And the guard's threshold is relative: the same robot scaled by 1e-6 in every mass passes.
    let mut small = planar(1.0);
    for j in &mut small.joints {
        j.body.mass *= 1e-6;
        j.body.inertia_com *= 1e-6;
    }
    assert!(Dynamics::new(small).check_mass_matrix(&[0.3, 0.2]).is_ok());
}

/// Two coaxial joints whose first link carries nothing: `M = [[d, d], [d, d]]`, singular with
/// both diagonal entries non-zero. The guard refuses it and says the joints' motions are
/// dependent, not that one joint moves no inertia; at any mass scale (its thresholds are
/// relative to the largest diagonal entry and the largest eigenvalue).
#[test]
fn coaxial_joints_are_refused_as_dependent_not_as_massless() {
    for scale in [1.0, 1e-7] {
        let mut m = planar(1.0);
        m.joints[1].placement.translation = nalgebra::Vector3::zeros();
        m.joints[0].body.mass = 0.0;
        m.joints[0].body.inertia_com = nalgebra::Matrix3::zeros();
        for j in &mut m.joints {
            j.body.mass *= scale;
            j.body.inertia_com *= scale;
        }
        let mut d = Dynamics::new(m);
        let q = [0.3, -0.4];
        let mm = d.mass_matrix(&q).clone();
        assert!(mm[(0, 0)] > 0.0 && (mm[(0, 0)] - mm[(1, 1)]).abs() <= 1e-15 * mm[(0, 0)], "scale {scale}: {mm}");
        let e = d.check_mass_matrix(&q).expect_err("coaxial joints on a massless link are refused");
        assert!(!e.no_inertia, "scale {scale}: both joints move inertia");
        let (_, hi) = eigenvalues_2x2(mm[(0, 0)], mm[(0, 1)], mm[(1, 1)]);
        assert!((e.largest - hi).abs() <= 1e-12 * hi, "scale {scale}: largest {} vs {hi}", e.largest);
    }
}

/// The largest eigenvalue by power iteration (independent of the symmetric eigensolver).
fn largest_eigenvalue(m: &nalgebra::DMatrix<f64>) -> f64 {
    let mut v = nalgebra::DVector::from_element(m.nrows(), 1.0);
    let mut lambda = 0.0;
    for _ in 0..10_000 {
        let w = m * &v;
        lambda = v.dot(&w) / v.dot(&v);
        v = &w / w.norm();
    }
    lambda
}

/// Six joints, the tip link nearly massless: the refusal reports the largest eigenvalue of the
/// whole matrix, wherever the eigensolver puts it.
#[test]
fn the_refusal_of_a_six_joint_arm_reports_its_largest_eigenvalue() {
    let mut m = load_urdf(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/urdf/six_dof_modular.urdf"))
        .unwrap()
        .with_rotor_model(RotorModel::None);
    let tip = m.joints.len() - 1;
    m.joints[tip].body.mass *= 1e-16;
    m.joints[tip].body.inertia_com *= 1e-16;
    let mut d = Dynamics::new(m);
    for q in [[0.0; 6], [0.3, -0.7, 1.1, 0.2, -0.5, 0.9], [1.5, 0.4, -1.2, 2.0, 0.1, -0.3]] {
        let mm = d.mass_matrix(&q).clone();
        let hi = largest_eigenvalue(&mm);
        let e = d.check_mass_matrix(&q).expect_err("near-singular");
        assert!((e.largest - hi).abs() <= 1e-9 * hi, "largest {} vs {hi} (power iteration)", e.largest);
        assert_eq!(e.joint, tip);
    }
}
