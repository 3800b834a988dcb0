//! `cargo bench -p joint-agent --bench controller`: one controller step (5-neuron critic, both
//! action NNs, all robust terms). Target on this machine kind: <= 0.5 us.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use joint_agent::params::{BasisKind, ControllerParams, Profile};
use joint_agent::{JointController, LocalInput, ReferenceSample, Variant};

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("controller");
    for (name, basis, velocity) in [
        ("step_full_polynomial", BasisKind::EvenPolynomial, 0.3),
        ("step_full_rbf", BasisKind::GaussianRbf, 0.3),
        ("step_full_estimated_velocity", BasisKind::EvenPolynomial, f64::NAN),
    ] {
        let mut p = ControllerParams::profile(Profile::Paper1khzSafe, 1.2e-5, 100.0);
        p.basis = basis;
        p.probing_amplitude_nm = 0.001;
        let mut ctrl = JointController::new(p, Variant::Full);
        let mut k = 0u64;
        group.bench_function(name, |b| {
            b.iter(|| {
                k += 1;
                let t = k as f64 * 1e-3;
                let input = LocalInput {
                    time_s: t,
                    encoder_position_rad: 0.2 + 1e-4 * (k % 7) as f64,
                    velocity_rad_s: velocity,
                    torque_sensor_nm: 2.5,
                    reference: ReferenceSample { position_rad: 0.2, velocity_rad_s: 0.29, acceleration_rad_s2: 0.1 },
                    ..Default::default()
                };
                black_box(ctrl.step(black_box(&input), 1e-3).torque_nm)
            })
        });
    }
    group.finish();
}

criterion_group!(controller, bench);
criterion_main!(controller);
