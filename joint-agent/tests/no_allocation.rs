//! The controller step allocates nothing (hot-loop rule).

use std::cell::Cell;

use joint_agent::params::{BasisKind, ControllerParams, Profile, SDotSource};
use joint_agent::{JointController, LocalInput, ReferenceSample, Variant};

struct CountingAllocator;
thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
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

#[test]
fn controller_step_does_not_allocate() {
    for variant in [Variant::Full, Variant::RobustOnly, Variant::AdpOnly, Variant::PdTorqueFeedback, Variant::NoTorqueFeedback] {
        for basis in [BasisKind::EvenPolynomial, BasisKind::GaussianRbf] {
            let mut p = ControllerParams::profile(Profile::Paper, 1.2e-5, 100.0);
            p.basis = basis;
            p.s_dot_source = SDotSource::FiniteDifference;
            p.probing_amplitude_nm = 0.001;
            let mut c = JointController::new(p, variant);
            let before = ALLOCATIONS.with(|a| a.get());
            for k in 0..1000 {
                let input = LocalInput {
                    time_s: k as f64 * 1e-3,
                    encoder_position_rad: 0.1 * (k as f64 * 1e-3).sin(),
                    velocity_rad_s: if k % 2 == 0 { f64::NAN } else { 0.1 },
                    torque_sensor_nm: 1.0,
                    reference: ReferenceSample { position_rad: 0.0, velocity_rad_s: 0.1, acceleration_rad_s2: 0.0 },
                    ..Default::default()
                };
                std::hint::black_box(c.step(&input, 1e-3));
            }
            let after = ALLOCATIONS.with(|a| a.get());
            assert_eq!(after, before, "{variant:?} {basis:?}: {} allocations in 1000 steps", after - before);
        }
    }
}
