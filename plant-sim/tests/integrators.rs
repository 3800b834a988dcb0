//! The plant's integrators against each other and against physics: `ros34pw2` (with error
//! control), `rk4_adaptive` and `rk4`, checked against RK4 at 1000 substeps per tick (the reference), energy
//! conservation, dissipation, determinism and no allocation per step.

use std::cell::Cell;
use std::path::Path;

use plant_sim::model::urdf::load_urdf;
use plant_sim::model::{Rotor, RotorModel};
use plant_sim::physics::friction::FrictionParams;
use plant_sim::physics::integrator::Integrator;
use plant_sim::physics::sensors::{EncoderParams, TorqueSensorParams};
use plant_sim::{JointPhysics, Plant, PlantSpec};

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

fn spec(urdf: &str, integrator: Integrator, substeps: u32, friction: FrictionParams, sensor: TorqueSensorParams) -> PlantSpec {
    let model = load_urdf(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/urdf").join(urdf))
        .unwrap()
        .with_uniform_rotor(Rotor { inertia_kgm2: 1.2e-5, gear_ratio: 100.0 })
        .with_rotor_model(RotorModel::Exact);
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
        integrator,
        substeps,
        contact_substeps: substeps,
        tolerance: 1.0,
        initial_q_rad: (0..n).map(|i| 0.3 - 0.2 * i as f64).collect(),
        initial_qd_rad_s: vec![0.0; n],
        seed: 7,
        model,
    }
}

/// Motor commands that drive every joint back and forth through zero velocity, across the
/// friction layer and its breakaway (0.08 N m) many times: the hard case for the integrator.
fn command(k: usize, n: usize, gravity_motor: &[f64]) -> Vec<f64> {
    let t = k as f64 * 1e-3;
    (0..n).map(|i| gravity_motor[i] + 0.12 * (std::f64::consts::TAU * (0.7 + 0.3 * i as f64) * t).sin()).collect()
}

struct Trace {
    q: Vec<f64>,
    qd: Vec<f64>,
    tau_s: Vec<f64>,
    evaluations_per_tick: f64,
}

fn trace(s: &PlantSpec, ticks: usize) -> Trace {
    let mut p = Plant::new(s).unwrap();
    let n = p.dof();
    let (_, link) = p.dynamics_mut().rnea(&s.initial_q_rad, &vec![0.0; n], &vec![0.0; n], true, None);
    let gravity_motor: Vec<f64> = link.iter().map(|t| t / 100.0).collect();
    let mut tr = Trace { q: vec![], qd: vec![], tau_s: vec![], evaluations_per_tick: 0.0 };
    for k in 0..ticks {
        p.step(&command(k, n, &gravity_motor));
        tr.q.extend_from_slice(p.q());
        tr.qd.extend_from_slice(p.qd());
        tr.tau_s.extend(p.readings().iter().map(|r| r.torque_sensor_nm));
    }
    tr.evaluations_per_tick = p.evaluations() as f64 / ticks as f64;
    tr
}

fn max_error(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn ros34pw2_at_tolerance_1_against_rk4_at_1000_substeps_and_rk4_at_10() {
    let sensor = TorqueSensorParams { noise_std_nm: 0.0, ..Default::default() };
    let ticks = 1500;
    let reference = trace(&spec("three_dof_mixed.urdf", Integrator::Rk4, 1000, FrictionParams::default(), sensor), ticks);
    let rk4 = trace(&spec("three_dof_mixed.urdf", Integrator::Rk4, 10, FrictionParams::default(), sensor), ticks);
    let ros = trace(&spec("three_dof_mixed.urdf", Integrator::Ros34pw2, 1, FrictionParams::default(), sensor), ticks);
    let errors =
        |t: &Trace| [max_error(&t.q, &reference.q), max_error(&t.qd, &reference.qd), max_error(&t.tau_s, &reference.tau_s)];
    let (e_rk4, e_ros) = (errors(&rk4), errors(&ros));
    eprintln!(
        "max error q, qd, tau_s: rk4 x10 {e_rk4:?} ({} evaluations/tick), ros34pw2 {e_ros:?} ({:.1})",
        rk4.evaluations_per_tick, ros.evaluations_per_tick
    );
    // Measured (docs/benchmarks.md, "Integrators"): velocities and sensor readings closer to the
    // reference than RK4 x10, positions 27x further (3.4e-8 rad against 1.3e-9), at 31 instead
    // of 40 evaluations per tick.
    assert!(e_ros[1] <= e_rk4[1] && e_ros[2] <= e_rk4[2], "qd, tau_s: ros34pw2 {e_ros:?} vs rk4 x10 {e_rk4:?}");
    assert!(e_ros[0] < 1e-7, "q: {:.2e}", e_ros[0]);
    assert!(ros.evaluations_per_tick < rk4.evaluations_per_tick, "{} evaluations per tick", ros.evaluations_per_tick);
}

#[test]
fn rk4_adaptive_against_rk4_at_1000_substeps_and_rk4_at_10() {
    let sensor = TorqueSensorParams { noise_std_nm: 0.0, ..Default::default() };
    let ticks = 1500;
    let reference = trace(&spec("three_dof_mixed.urdf", Integrator::Rk4, 1000, FrictionParams::default(), sensor), ticks);
    let rk4 = trace(&spec("three_dof_mixed.urdf", Integrator::Rk4, 10, FrictionParams::default(), sensor), ticks);
    let adaptive = trace(&spec("three_dof_mixed.urdf", Integrator::Rk4Adaptive, 10, FrictionParams::default(), sensor), ticks);
    let errors =
        |t: &Trace| [max_error(&t.q, &reference.q), max_error(&t.qd, &reference.qd), max_error(&t.tau_s, &reference.tau_s)];
    let (e_rk4, e_adaptive) = (errors(&rk4), errors(&adaptive));
    eprintln!(
        "max error q, qd, tau_s: rk4 x10 {e_rk4:?} ({} evaluations/tick), rk4_adaptive {e_adaptive:?} ({:.1})",
        rk4.evaluations_per_tick, adaptive.evaluations_per_tick
    );
    // Open loop, fast swings (up to 5 rad/s and 40 rad/s^2 through the layer): velocities and
    // sensor readings as close to the reference as RK4 x10's (measured: 8.74e-6 rad/s, 1.8e-4
    // N m, both within 5 %), and the ticks inside the layer are RK4 x10's own. Positions drift
    // further (measured 1.4e-7 rad against 1.3e-9 after 1.5 s): a tick far from the layer is
    // one 1 ms RK4 step, which at these accelerations is the accuracy limit, and nothing pulls
    // the positions back in open loop (docs/physics.md, "Integrator").
    for k in [1, 2] {
        assert!(e_adaptive[k] <= 1.05 * e_rk4[k], "[{k}]: rk4_adaptive {e_adaptive:?} vs rk4 x10 {e_rk4:?}");
    }
    assert!(e_adaptive[0] < 3e-7, "q drift {:.2e}", e_adaptive[0]);
    assert!(adaptive.evaluations_per_tick < rk4.evaluations_per_tick, "{} evaluations per tick", adaptive.evaluations_per_tick);
}

#[test]
fn rk4_adaptive_takes_one_step_per_tick_away_from_the_layer_and_all_substeps_inside_it() {
    // Held at rest by its own gravity command (inside the layer): every tick takes the full 10
    // substeps. Spinning fast with no friction slope left to reach: one substep per tick.
    let s = spec("two_dof_planar.urdf", Integrator::Rk4Adaptive, 10, FrictionParams::default(), TorqueSensorParams::IDEAL);
    let mut at_rest = Plant::new(&s).unwrap();
    let (_, link) = at_rest.dynamics_mut().rnea(&s.initial_q_rad, &[0.0; 2], &[0.0; 2], true, None);
    let hold: Vec<f64> = link.iter().map(|t| t / 100.0).collect();
    for _ in 0..50 {
        at_rest.step(&hold);
    }
    assert_eq!(at_rest.integrator_steps().0, 500, "inside the layer: 10 substeps per tick");
    let mut level = s.clone();
    level.model.gravity = nalgebra::Vector3::zeros();
    level.initial_qd_rad_s = vec![2.0, -3.0];
    let mut spinning = Plant::new(&level).unwrap();
    for _ in 0..50 {
        spinning.step(&[0.0, 0.0]);
    }
    assert_eq!(spinning.integrator_steps().0, 50, "far from the layer: one substep per tick");
    // Four per step, and one at the end of each tick for the unfiltered (ideal) sensors.
    assert_eq!(spinning.evaluations(), 250);
}

#[test]
fn a_looser_tolerance_takes_fewer_evaluations_and_errs_more() {
    let sensor = TorqueSensorParams { noise_std_nm: 0.0, ..Default::default() };
    let ticks = 1000;
    let reference = trace(&spec("three_dof_mixed.urdf", Integrator::Rk4, 1000, FrictionParams::default(), sensor), ticks);
    let run = |tolerance: f64| {
        let mut s = spec("three_dof_mixed.urdf", Integrator::Ros34pw2, 1, FrictionParams::default(), sensor);
        s.tolerance = tolerance;
        let t = trace(&s, ticks);
        (t.evaluations_per_tick, max_error(&t.qd, &reference.qd))
    };
    let (tight, loose) = (run(0.1), run(100.0));
    eprintln!("tolerance 0.1: {tight:?}, 100: {loose:?}");
    assert!(loose.0 < tight.0, "{loose:?} vs {tight:?}");
    assert!(loose.1 > tight.1, "{loose:?} vs {tight:?}");
    // At least one step of four evaluations per tick, never fewer.
    assert!(loose.0 >= 4.0, "{loose:?}");
}

#[test]
fn ros34pw2_runs_a_friction_layer_that_rk4_refuses_and_converges_there() {
    // eps = 1e-4 rad/s: a layer rate near 7e5 1/s, which RK4 would need ~350 substeps for.
    let stiff = FrictionParams { regularization_velocity_rad_s: 1e-4, ..Default::default() };
    let e = Plant::new(&spec("two_dof_planar.urdf", Integrator::Rk4, 10, stiff, TorqueSensorParams::IDEAL)).unwrap_err();
    assert!(e.message.contains("ros34pw2"), "the refusal names the alternative: {e}");
    let reference = trace(&spec("two_dof_planar.urdf", Integrator::Rk4, 2000, stiff, TorqueSensorParams::IDEAL), 500);
    let error = |tolerance: f64| {
        let mut s = spec("two_dof_planar.urdf", Integrator::Ros34pw2, 1, stiff, TorqueSensorParams::IDEAL);
        s.tolerance = tolerance;
        let t = trace(&s, 500);
        assert!(t.q.iter().all(|x| x.is_finite()));
        (max_error(&t.q, &reference.q), t.evaluations_per_tick)
    };
    let (coarse, fine) = (error(1.0), error(0.01));
    eprintln!("eps = 1e-4: q error and evaluations per tick at tolerance 1 {coarse:?}, 0.01 {fine:?}");
    assert!(fine.0 < coarse.0 / 10.0, "no convergence: {coarse:?} -> {fine:?}");
}

/// A frictionless passive 2 s run conserves the mechanical energy to `bound` (relative drift,
/// returned), and with friction the energy never grows.
fn passive_energy(integrator: Integrator, substeps: u32, bound: f64) -> f64 {
    let spec_with = |friction| spec("two_dof_planar.urdf", integrator, substeps, friction, TorqueSensorParams::IDEAL);
    let mut free = Plant::new(&spec_with(FrictionParams::NONE)).unwrap();
    let e0 = free.mechanical_energy();
    for _ in 0..2000 {
        free.step(&[0.0, 0.0]);
    }
    let drift = (free.mechanical_energy() - e0) / e0.abs();
    eprintln!("{integrator:?} passive 2 s relative energy drift {drift:.2e} ({} steps)", free.integrator_steps().0);
    assert!(drift.abs() < bound, "drift {drift}");
    assert!(free.qd().iter().any(|v| v.abs() > 0.1), "the arm fell");

    let mut damped = Plant::new(&spec_with(FrictionParams::default())).unwrap();
    let mut prev = damped.mechanical_energy();
    for _ in 0..2000 {
        damped.step(&[0.0, 0.0]);
        let e = damped.mechanical_energy();
        assert!(e <= prev + 1e-9, "friction created energy: {prev} -> {e}");
        prev = e;
    }
    assert!(prev < e0 - 1e-3);
    drift
}

#[test]
fn frictionless_passive_energy_is_conserved_and_friction_only_dissipates() {
    passive_energy(Integrator::Ros34pw2, 1, 1e-6);
}

#[test]
fn rk4_adaptive_frictionless_passive_energy_is_conserved_and_friction_only_dissipates() {
    // No friction: no layer, one RK4 step of 1 ms per tick (measured drift 1e-12).
    passive_energy(Integrator::Rk4Adaptive, 10, 1e-6);
    let mut free =
        Plant::new(&spec("two_dof_planar.urdf", Integrator::Rk4Adaptive, 10, FrictionParams::NONE, TorqueSensorParams::IDEAL))
            .unwrap();
    for _ in 0..100 {
        free.step(&[0.0, 0.0]);
    }
    assert_eq!(free.integrator_steps().0, 100);
}

/// Two runs of the same spec are bit-identical, and a step allocates nothing.
fn deterministic_and_allocation_free(integrator: Integrator, substeps: u32) {
    let s = spec("six_dof_modular.urdf", integrator, substeps, FrictionParams::default(), TorqueSensorParams::default());
    let a = trace(&s, 300);
    let b = trace(&s, 300);
    assert!(a.q.iter().zip(&b.q).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert!(a.tau_s.iter().zip(&b.tau_s).all(|(x, y)| x.to_bits() == y.to_bits()));
    let mut plant = Plant::new(&s).unwrap();
    let cmd = [0.01; 6];
    plant.step(&cmd);
    let before = ALLOCATIONS.with(|c| c.get());
    for _ in 0..200 {
        plant.step(&cmd);
    }
    assert_eq!(ALLOCATIONS.with(|c| c.get()) - before, 0);
}

#[test]
fn rk4_adaptive_is_deterministic_and_does_not_allocate() {
    deterministic_and_allocation_free(Integrator::Rk4Adaptive, 10);
}

#[test]
fn ros34pw2_is_deterministic_and_does_not_allocate() {
    deterministic_and_allocation_free(Integrator::Ros34pw2, 1);
}

/// rk4_adaptive's a-posteriori guard: a tick that ends with fewer than all substeps taken never
/// has a joint whose velocity changed sign or ended within 2 regularisation velocities of zero
/// (such a tick is redone with all substeps, and its first attempt counts as rejected).
#[test]
fn rk4_adaptive_never_keeps_a_short_tick_that_came_near_the_friction_layer() {
    let friction = FrictionParams::default();
    let s = spec("six_dof_modular.urdf", Integrator::Rk4Adaptive, 10, friction, TorqueSensorParams::default());
    let mut p = Plant::new(&s).unwrap();
    let n = p.dof();
    let (_, link) = p.dynamics_mut().rnea(&s.initial_q_rad, &vec![0.0; n], &vec![0.0; n], true, None);
    let gravity_motor: Vec<f64> = link.iter().map(|t| t / 100.0).collect();
    let guard = 2.0 * friction.regularization_velocity_rad_s;
    let (mut short, mut redone) = (0, 0);
    for k in 0..3000 {
        let before: Vec<f64> = p.qd().to_vec();
        let (steps0, rejected0) = p.integrator_steps();
        p.step(&command(k, n, &gravity_motor));
        let (steps1, rejected1) = p.integrator_steps();
        redone += u64::from(rejected1 > rejected0);
        if steps1 - steps0 < 10 {
            short += 1;
            for (i, (&v0, &v1)) in before.iter().zip(p.qd()).enumerate() {
                assert!(
                    v1.abs() >= guard && v1.signum() == v0.signum(),
                    "tick {k}, joint {i}: {v0} -> {v1} in {} substeps",
                    steps1 - steps0
                );
            }
        }
    }
    assert!(short > 300, "only {short} short ticks: the test checks nothing");
    assert!(redone > 0, "no tick was redone: the guard never acted on this trajectory");
}
