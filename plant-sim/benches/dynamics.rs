//! `cargo bench -p plant-sim --bench dynamics`: RNEA, CRBA, ABA (forward dynamics) and a full
//! plant step (1 ms control period) for 2-, 6- and 7-DOF arms. Pinocchio 4.1.0 on this machine
//! kind (median ns): 6-DOF rnea 1001, crba 528, aba 2086; 7-DOF rnea 1231, crba 691, aba 2790.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use plant_sim::dynamics::Dynamics;
use plant_sim::model::assembly::{InertiaTensor, LinkType, ModuleInstance, ModuleType, Placement, assemble};
use plant_sim::model::urdf::load_urdf;
use plant_sim::model::{RobotModel, Rotor, RotorModel, Vec3};
use plant_sim::physics::friction::FrictionParams;
use plant_sim::physics::sensors::{EncoderParams, TorqueSensorParams};
use plant_sim::{JointPhysics, Plant, PlantSpec};

fn urdf(name: &str) -> RobotModel {
    load_urdf(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/urdf").join(name))
        .unwrap()
        .with_uniform_rotor(Rotor { inertia_kgm2: 1.2e-5, gear_ratio: 100.0 })
        .with_rotor_model(RotorModel::Armature)
}

/// A 7-DOF yaw-pitch-roll-pitch-roll-pitch-roll arm (the geometry of configs/seven_dof_assembly.toml).
fn seven_dof() -> RobotModel {
    let half_pi = std::f64::consts::FRAC_PI_2;
    let module = ModuleType {
        rotor_inertia_kgm2: 1.2e-5,
        gear_ratio: 100.0,
        motor_torque_limit_nm: 0.5,
        continuous_torque_nm: None,
        max_velocity_rad_s: None,
        axis: [0.0, 0.0, 1.0],
        joint_origin: Placement::default(),
        friction: FrictionParams::default(),
        torque_sensor: TorqueSensorParams::default(),
        encoder: EncoderParams::default(),
    };
    let link = |m: f64, com: [f64; 3], out: [f64; 3], roll: f64| LinkType {
        mass_kg: m,
        com_m: com,
        inertia_kgm2: InertiaTensor { ixx: 0.005 * m, iyy: 0.005 * m, izz: 0.002 * m, ixy: 0.0, ixz: 0.0, iyz: 0.0 },
        output: Placement { xyz_m: out, rpy_rad: [roll, 0.0, 0.0] },
    };
    let links = [
        link(2.8, [0.0, 0.0, 0.08], [0.0, 0.0, 0.16], -half_pi),
        link(2.2, [0.0, -0.1, 0.0], [0.0, -0.2, 0.0], half_pi),
        link(1.4, [0.0, 0.0, 0.09], [0.0, 0.0, 0.18], -half_pi),
        link(1.6, [0.0, -0.1, 0.0], [0.0, -0.2, 0.0], half_pi),
        link(1.2, [0.0, 0.0, 0.09], [0.0, 0.0, 0.18], -half_pi),
        link(0.6, [0.0, -0.04, 0.0], [0.0, -0.08, 0.0], half_pi),
        link(0.35, [0.0, 0.0, 0.03], [0.0, 0.0, 0.06], 0.0),
    ];
    let instances: Vec<ModuleInstance<'_>> = links
        .iter()
        .enumerate()
        .map(|(i, l)| ModuleInstance { name: format!("j{}", i + 1), module: &module, link: l, mount_rpy_rad: [0.0; 3] })
        .collect();
    assemble("seven_dof", &Placement::default(), &instances, Vec3::new(0.0, 0.0, -9.81), RotorModel::Armature).unwrap()
}

fn state(n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    (
        (0..n).map(|i| 0.3 + 0.1 * i as f64).collect(),
        (0..n).map(|i| 0.5 - 0.2 * i as f64).collect(),
        (0..n).map(|i| 1.0 - 0.3 * i as f64).collect(),
    )
}

fn bench_model(c: &mut Criterion, label: &str, model: RobotModel) {
    let n = model.dof();
    let (q, qd, qdd) = state(n);
    let mut d = Dynamics::new(model.clone());
    let mut group = c.benchmark_group(label);
    group.bench_function("rnea", |b| {
        b.iter(|| black_box(d.rnea(black_box(&q), black_box(&qd), black_box(&qdd), true, None).0[0]))
    });
    group.bench_function("crba", |b| b.iter(|| black_box(d.mass_matrix(black_box(&q))[(0, 0)])));
    group.bench_function("aba", |b| b.iter(|| black_box(d.aba(black_box(&q), black_box(&qd), black_box(&qdd), None)[0])));
    let mut exact = Dynamics::new(model.clone().with_rotor_model(RotorModel::Exact));
    group.bench_function("forward_dynamics_exact_rotor", |b| {
        b.iter(|| black_box(exact.forward_dynamics(black_box(&q), black_box(&qd), black_box(&qdd), None)[0]))
    });
    for (name, substeps) in [("plant_step_1ms_1_substep", 1), ("plant_step_1ms_10_substeps", 10)] {
        let spec = PlantSpec {
            joints: vec![
                JointPhysics {
                    friction: FrictionParams { regularization_velocity_rad_s: 0.1, ..Default::default() },
                    torque_sensor: TorqueSensorParams::default(),
                    encoder: EncoderParams::default(),
                    motor_torque_limit_nm: 100.0
                };
                n
            ],
            collisions: vec![],
            obstacles: vec![],
            control_period_s: 1e-3,
            integrator: plant_sim::physics::integrator::Integrator::Rk4,
            substeps,
            contact_substeps: substeps,
            tolerance: 1.0,
            initial_q_rad: q.clone(),
            initial_qd_rad_s: vec![0.0; n],
            seed: 1,
            model: model.clone(),
        };
        let mut plant = Plant::new(&spec).unwrap();
        let cmd = vec![0.0; n];
        group.bench_function(name, |b| b.iter(|| plant.step(black_box(&cmd))));
    }
    group.finish();
}

fn benches(c: &mut Criterion) {
    bench_model(c, "2dof", urdf("two_dof_planar.urdf"));
    bench_model(c, "6dof", urdf("six_dof_modular.urdf"));
    bench_model(c, "7dof", seven_dof());
}

criterion_group!(dynamics, benches);
criterion_main!(dynamics);
