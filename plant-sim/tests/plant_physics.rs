//! The plant: friction, sensors, contact, saturation, determinism, and no allocation per step.

use std::cell::Cell;
use std::path::Path;

use plant_sim::dynamics::Dynamics;
use plant_sim::model::urdf::load_urdf;
use plant_sim::model::{RobotModel, Rotor, RotorModel, Vec3};
use plant_sim::physics::contact::{CollisionPulse, DirectionFrame, Obstacle};
use plant_sim::physics::friction::FrictionParams;
use plant_sim::physics::sensors::{EncoderParams, TorqueSensorParams, VelocityOutput};
use plant_sim::{JointPhysics, Plant, PlantSpec};

/// Counts heap allocations per thread (tests run in parallel threads).
struct CountingAllocator;
thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}
fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}
unsafe impl std::alloc::GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
}
#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn model(urdf: &str, rotor_model: RotorModel) -> RobotModel {
    load_urdf(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/urdf").join(urdf))
        .unwrap()
        .with_uniform_rotor(Rotor { inertia_kgm2: 1.2e-5, gear_ratio: 100.0 })
        .with_rotor_model(rotor_model)
}

fn spec(urdf: &str, rotor_model: RotorModel, friction: FrictionParams, sensor: TorqueSensorParams) -> PlantSpec {
    let model = model(urdf, rotor_model);
    let n = model.dof();
    PlantSpec {
        joints: vec![
            JointPhysics {
                friction,
                torque_sensor: sensor,
                encoder: EncoderParams::default(),
                motor_torque_limit_nm: 0.5
            };
            n
        ],
        collisions: vec![],
        obstacles: vec![],
        control_period_s: 1e-3,
        integrator: plant_sim::physics::integrator::Integrator::Rk4,
        substeps: 10,
        contact_substeps: 10,
        tolerance: 1.0,
        initial_q_rad: (0..n).map(|i| 0.3 - 0.2 * i as f64).collect(),
        initial_qd_rad_s: vec![0.0; n],
        seed: 7,
        model,
    }
}

fn gravity_link(model: &RobotModel, q: &[f64]) -> Vec<f64> {
    let mut d = Dynamics::new(model.clone());
    d.gravity(q).to_vec()
}

#[test]
fn frictionless_passive_plant_conserves_energy_and_friction_dissipates_it() {
    let mut free =
        Plant::new(&spec("two_dof_planar.urdf", RotorModel::Exact, FrictionParams::NONE, TorqueSensorParams::IDEAL)).unwrap();
    let e0 = free.mechanical_energy();
    for _ in 0..2000 {
        free.step(&[0.0, 0.0]);
    }
    let e1 = free.mechanical_energy();
    assert!(((e1 - e0) / e0.abs()).abs() < 1e-10, "drift {}", (e1 - e0) / e0.abs());
    assert!(free.qd().iter().any(|v| v.abs() > 0.1), "the arm fell");

    let mut damped =
        Plant::new(&spec("two_dof_planar.urdf", RotorModel::Exact, FrictionParams::default(), TorqueSensorParams::IDEAL))
            .unwrap();
    let mut prev = damped.mechanical_energy();
    for _ in 0..2000 {
        damped.step(&[0.0, 0.0]);
        let e = damped.mechanical_energy();
        assert!(e <= prev + 1e-12, "friction created energy: {prev} -> {e}");
        prev = e;
    }
    assert!(prev < e0 - 1e-3);
}

#[test]
fn holding_the_gravity_load_keeps_the_arm_at_rest_and_the_sensor_reads_that_load() {
    for rotor_model in [RotorModel::Armature, RotorModel::Exact] {
        let s = spec(
            "three_dof_mixed.urdf",
            rotor_model,
            FrictionParams::default(),
            TorqueSensorParams { noise_std_nm: 0.0, ..Default::default() },
        );
        let g = gravity_link(&s.model, &s.initial_q_rad);
        let cmd: Vec<f64> = g.iter().map(|t| t / 100.0).collect();
        let mut plant = Plant::new(&s).unwrap();
        for _ in 0..500 {
            plant.step(&cmd);
        }
        for i in 0..3 {
            assert!((plant.q()[i] - s.initial_q_rad[i]).abs() < 1e-12, "{rotor_model:?} joint {i} drifted");
            let reading = plant.readings()[i].torque_sensor_nm;
            assert!(
                (reading - (g[i] + 0.05)).abs() < 1e-9,
                "{rotor_model:?} joint {i}: sensor {reading} vs load {} + bias",
                g[i]
            );
        }
    }
}

/// The torque sensor sees the link-side torque: `tau_s = M_links qdd + h - kappa J^T F`.
#[test]
fn collision_pulse_is_split_into_measured_and_unmeasured_parts() {
    for kappa in [1.0, 0.7, 0.0] {
        let mut s = spec("two_dof_planar.urdf", RotorModel::Armature, FrictionParams::default(), TorqueSensorParams::IDEAL);
        s.collisions.push(CollisionPulse {
            link: "joint2".into(),
            point_m: [0.15, 0.0, 0.0],
            direction: [0.0, 0.0, 1.0],
            direction_frame: DirectionFrame::Link,
            peak_n: 40.0,
            start_s: 0.01,
            duration_s: 0.05,
            measured_fraction: kappa,
        });
        let links = s.model.clone().with_rotor_model(RotorModel::None);
        let mut bare = Dynamics::new(links);
        let mut plant = Plant::new(&s).unwrap();
        let mut peak_contact_joint2: f64 = 0.0;
        for _ in 0..40 {
            plant.step(&[0.0, 0.0]);
            let tr = plant.truth().to_vec();
            let q: Vec<f64> = tr.iter().map(|t| t.q_rad).collect();
            let qd: Vec<f64> = tr.iter().map(|t| t.qd_rad_s).collect();
            let qdd: Vec<f64> = tr.iter().map(|t| t.qdd_rad_s2).collect();
            let link_side = bare.rnea(&q, &qd, &qdd, true, None).0.to_vec();
            for i in 0..2 {
                let expected = link_side[i] - kappa * tr[i].contact_torque_nm;
                assert!((tr[i].torque_transmitted_nm - expected).abs() < 1e-9, "kappa {kappa} joint {i}");
            }
            peak_contact_joint2 = peak_contact_joint2.max(tr[1].contact_torque_nm.abs());
        }
        // 40 N normal to link 2 at 0.15 m from joint 2: |J^T F|_2 = 6 N m at the peak, which
        // falls exactly on tick 35 (start 10 ms + half of 50 ms).
        assert!((peak_contact_joint2 - 6.0).abs() < 1e-9, "peak contact torque at joint 2: {peak_contact_joint2}");
    }
}

#[test]
fn arm_falling_onto_a_plane_comes_to_rest_on_it() {
    // Viscous friction only: the default Coulomb level (8 N m at the link) would hold the arm.
    let viscous = FrictionParams { viscous_nm_s_per_rad: 0.014, ..FrictionParams::NONE };
    let mut s = spec("two_dof_planar.urdf", RotorModel::Armature, viscous, TorqueSensorParams::IDEAL);
    s.initial_q_rad = vec![0.0, 0.0];
    // Floor 0.1 m below the base; links point along +x and fall toward -z.
    s.obstacles.push(Obstacle::Plane {
        point_m: [0.0, 0.0, -0.1],
        normal: [0.0, 0.0, 1.0],
        stiffness_n_per_m: 2e4,
        damping_n_s_per_m: 100.0,
        measured_fraction: 1.0,
        probes: vec![],
    });
    let mut plant2 = Plant::new(&s).unwrap();
    for _ in 0..3000 {
        plant2.step(&[0.0, 0.0]);
    }
    let q = plant2.q().to_vec();
    let dynamics = plant2.dynamics_mut();
    let poses = dynamics.joint_poses(&q).to_vec();
    let tip = poses[1].transform_point(&Vec3::new(0.18, 0.0, 0.0));
    let elbow = poses[1].translation;
    let lowest = elbow.z.min(tip.z);
    // Resting on the floor: lowest probe within a few mm of it, not through it; at rest.
    assert!(lowest > -0.1 - 0.005 && lowest < -0.1 + 0.01, "lowest probe at z = {lowest}");
    assert!(plant2.qd().iter().all(|v| v.abs() < 1e-2), "still moving: {:?}", plant2.qd());
    assert!(plant2.truth().iter().any(|t| t.contact_torque_nm.abs() > 0.1));
}

#[test]
fn commands_are_saturated_and_non_finite_commands_rejected() {
    let s = spec("two_dof_planar.urdf", RotorModel::Armature, FrictionParams::default(), TorqueSensorParams::IDEAL);
    let mut plant = Plant::new(&s).unwrap();
    plant.step(&[3.0, f64::NAN]);
    assert_eq!(plant.truth()[0].motor_torque_applied_nm, 0.5);
    assert!(plant.truth()[0].saturated);
    assert_eq!(plant.truth()[1].motor_torque_applied_nm, 0.0);
    assert_eq!(plant.saturation_counts(), &[1, 0]);
    assert_eq!(plant.rejected_counts(), &[0, 1]);
    assert!(plant.q().iter().chain(plant.qd()).all(|v| v.is_finite()));
}

#[test]
fn the_same_seed_gives_the_same_noise_and_another_seed_other_noise() {
    let s = spec("two_dof_planar.urdf", RotorModel::Exact, FrictionParams::default(), TorqueSensorParams::default());
    let run = |seed: u64| {
        let mut s = s.clone();
        s.seed = seed;
        let mut p = Plant::new(&s).unwrap();
        (0..200)
            .map(|k| {
                p.step(&[0.01 * (k as f64 * 0.01).sin(), 0.0]);
                p.readings()[0].torque_sensor_nm.to_bits()
            })
            .collect::<Vec<u64>>()
    };
    assert_eq!(run(1), run(1));
    assert_ne!(run(1), run(2));
}

#[test]
fn torque_sensor_filter_lags_a_step_like_a_200_hz_low_pass() {
    // Joint held by a large step of command: the true transmitted torque jumps; the filtered
    // reading approaches it with time constant 1/(2 pi 200) = 0.8 ms, one sample late.
    let mut s = spec(
        "two_dof_planar.urdf",
        RotorModel::Armature,
        FrictionParams::NONE,
        TorqueSensorParams { noise_std_nm: 0.0, bias_nm: 0.0, delay_samples: 0, cutoff_hz: 200.0 },
    );
    s.control_period_s = 1e-4;
    s.substeps = 2;
    let mut p = Plant::new(&s).unwrap();
    let before = p.readings()[1].torque_sensor_nm;
    let mut readings = vec![];
    let mut truths = vec![];
    for _ in 0..40 {
        p.step(&[0.0, 0.2]);
        readings.push(p.readings()[1].torque_sensor_nm);
        truths.push(p.truth()[1].torque_transmitted_nm);
    }
    let target = truths[39];
    let frac_at = |k: usize| (readings[k] - before) / (target - before);
    // After one time constant (0.8 ms = 8 ticks) about 63 %, after 4 ms (40 ticks) > 99 %.
    assert!((frac_at(7) - 0.63).abs() < 0.08, "after 0.8 ms: {}", frac_at(7));
    assert!(frac_at(39) > 0.98, "after 4 ms: {}", frac_at(39));
}

#[test]
fn encoder_without_velocity_reports_nan_and_quantised_position() {
    let mut s = spec("two_dof_planar.urdf", RotorModel::Armature, FrictionParams::default(), TorqueSensorParams::IDEAL);
    s.joints[0].encoder = EncoderParams { counts_per_rev: 4096, velocity: VelocityOutput::None };
    let mut p = Plant::new(&s).unwrap();
    p.step(&[0.0, 0.0]);
    let r = p.readings()[0];
    assert!(r.velocity_rad_s.is_nan());
    let delta = std::f64::consts::TAU / 4096.0;
    assert!(((r.encoder_position_rad / delta) - (r.encoder_position_rad / delta).round()).abs() < 1e-9);
    assert!((r.encoder_position_rad - p.q()[0]).abs() <= delta / 2.0);
    assert_eq!(p.readings()[1].velocity_rad_s, p.qd()[1]);
}

#[test]
fn too_stiff_friction_regularisation_is_refused_with_the_fix() {
    let mut s = spec(
        "two_dof_planar.urdf",
        RotorModel::Armature,
        FrictionParams { regularization_velocity_rad_s: 1e-4, ..Default::default() },
        TorqueSensorParams::IDEAL,
    );
    s.substeps = 1;
    let e = Plant::new(&s).unwrap_err();
    // The distal joint (less inertia behind the same friction) has the fastest in-layer rate.
    assert_eq!(e.key, "joint[1].friction.regularization_velocity_rad_s");
    assert!(e.message.contains("increase plant.substeps"), "{e}");
}

#[test]
fn torque_limit_below_the_gravity_load_is_refused() {
    let mut s = spec("six_dof_modular.urdf", RotorModel::Armature, FrictionParams::default(), TorqueSensorParams::IDEAL);
    s.initial_q_rad = vec![0.0, 0.4, 0.3, 0.0, 0.2, 0.0];
    s.joints[1].motor_torque_limit_nm = 0.001;
    let e = Plant::new(&s).unwrap_err();
    assert_eq!(e.key, "joint[1].motor_torque_limit_nm");
    assert!(e.message.contains("gravity load"), "{e}");
}

#[test]
fn more_substeps_converge_to_the_same_trajectory() {
    let run = |substeps: u32| {
        let mut s = spec("three_dof_mixed.urdf", RotorModel::Exact, FrictionParams::default(), TorqueSensorParams::IDEAL);
        s.substeps = substeps;
        let mut p = Plant::new(&s).unwrap();
        for k in 0..500 {
            p.step(&[0.02 * (k as f64 * 0.01).cos(), 0.0, -0.01]);
        }
        p.q().to_vec()
    };
    let (a, b) = (run(10), run(20));
    let diff = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(diff < 1e-6, "substeps 10 vs 20 differ by {diff}");
}

#[test]
fn plant_step_does_not_allocate() {
    for rotor_model in [RotorModel::Armature, RotorModel::Exact] {
        let mut s = spec("six_dof_modular.urdf", rotor_model, FrictionParams::default(), TorqueSensorParams::default());
        s.collisions.push(CollisionPulse {
            link: "joint5".into(),
            point_m: [0.0, 0.05, 0.0],
            direction: [1.0, 0.0, 0.0],
            direction_frame: DirectionFrame::World,
            peak_n: 5.0,
            start_s: 0.0,
            duration_s: 1.0,
            measured_fraction: 0.5,
        });
        s.obstacles.push(Obstacle::Sphere {
            center_m: [0.3, 0.0, 0.3],
            radius_m: 0.1,
            stiffness_n_per_m: 1e3,
            damping_n_s_per_m: 1.0,
            measured_fraction: 1.0,
            probes: vec![],
        });
        s.initial_q_rad = vec![0.0; 6];
        s.joints.iter_mut().for_each(|j| j.motor_torque_limit_nm = 100.0);
        let mut plant = Plant::new(&s).unwrap();
        let cmd = [0.0; 6];
        plant.step(&cmd);
        let before = allocations();
        for _ in 0..100 {
            plant.step(&cmd);
        }
        let after = allocations();
        assert_eq!(after - before, 0, "{rotor_model:?}: {} allocations in 100 steps", after - before);
    }
}

#[test]
fn dynamics_calls_do_not_allocate() {
    let mut d = Dynamics::new(model("six_dof_modular.urdf", RotorModel::Armature));
    let mut e = Dynamics::new(model("six_dof_modular.urdf", RotorModel::Exact));
    let (q, qd, qdd) = ([0.1; 6], [0.2; 6], [0.3; 6]);
    let placement = plant_sim::model::Pose::IDENTITY;
    let before = allocations();
    for _ in 0..100 {
        std::hint::black_box(d.rnea(&q, &qd, &qdd, true, None));
        std::hint::black_box(d.mass_matrix(&q));
        std::hint::black_box(d.aba(&q, &qd, &qdd, None));
        std::hint::black_box(d.gravity(&q));
        std::hint::black_box(d.frame_jacobian(&q, 5, &placement));
        std::hint::black_box(d.kinetic_energy(&q, &qd));
        std::hint::black_box(e.forward_dynamics(&q, &qd, &qdd, None));
        std::hint::black_box(e.rnea(&q, &qd, &qdd, true, None));
    }
    assert_eq!(allocations() - before, 0);
}

/// The friction layer's rate `lambda_max(D^1/2 M(q)^-1 D^1/2)` times the step, evaluated by the
/// plant along the run: at the initial pose and every 100 ticks, its largest value and tick equal
/// an independent evaluation (nalgebra's symmetric eigensolver on the inverse of `mrm`'s mass
/// matrix) at the poses the arm passed through as its elbow swung.
#[test]
fn the_friction_layer_is_checked_at_the_poses_the_run_reaches() {
    // The rotors' armature (I_m gamma^2 = 0.12 kg m^2 per joint here) dominates M(q), so the rate
    // moves little with the pose (2e-4 relative over this motion); that is still far above the
    // 1e-9 to which the evaluations must agree.
    let s = spec("two_dof_planar.urdf", RotorModel::Exact, FrictionParams::default(), TorqueSensorParams::IDEAL);
    let mut plant = Plant::new(&s).unwrap();
    let h = s.control_period_s / s.substeps as f64;
    let mut dynamics = Dynamics::new(s.model.clone());
    let mut independent = |q: &[f64]| {
        let m_inv = dynamics.mass_matrix(q).clone().try_inverse().unwrap();
        let d: Vec<f64> =
            (0..q.len()).map(|i| s.joints[i].friction.stiffness_rate(s.model.joints[i].rotor.gear_ratio, 1.0).sqrt()).collect();
        let scaled = nalgebra::DMatrix::from_fn(q.len(), q.len(), |r, c| d[r] * m_inv[(r, c)] * d[c]);
        nalgebra::SymmetricEigen::new(scaled).eigenvalues.max() * h
    };
    let initial = independent(&s.initial_q_rad);
    let mut expected = (initial, 0u64);
    for tick in 1..=2000u64 {
        // The elbow driven one way, then back: M(q) changes with its angle.
        plant.step(&[0.0, if tick < 1000 { 0.4 } else { -0.4 }]);
        if tick % 100 == 0 {
            let v = independent(plant.q());
            if v > expected.0 {
                expected = (v, tick);
            }
        }
    }
    let report = plant.friction_layer();
    assert_eq!(report.checks, 21);
    assert!((report.initial_rate_step - initial).abs() <= 1e-9 * initial, "{report:?} against {initial}");
    assert!((report.max_rate_step - expected.0).abs() <= 1e-9 * expected.0, "{report:?} against {expected:?}");
    assert_eq!(report.max_at_tick, expected.1);
    assert!(report.max_at_tick > 0 && report.max_rate_step > report.initial_rate_step, "a stiffer pose later: {report:?}");
    assert!(report.stable);
}
