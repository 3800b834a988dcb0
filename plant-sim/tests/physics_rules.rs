//! The physics models' rules and defaults, by key: every validation rule refuses its own bad
//! values at its boundary and names its key; every documented default holds; the sensor's noise
//! is the seeded Gaussian draw added (not subtracted) to the delayed, biased value.

use mrm_protocol::InvalidParameter;
use plant_sim::physics::contact::{CollisionPulse, DirectionFrame, Obstacle, Probe};
use plant_sim::physics::friction::FrictionParams;
use plant_sim::physics::sensors::{TorqueSensor, TorqueSensorParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// `value` refused under `key`, and the default accepted.
fn refused<T: Clone>(base: &T, key: &str, set: impl Fn(&mut T), validate: impl Fn(&T) -> Result<(), InvalidParameter>) {
    assert_eq!(validate(base), Ok(()), "the base case is valid");
    let mut bad = base.clone();
    set(&mut bad);
    match validate(&bad) {
        Err(InvalidParameter { key: k, .. }) => assert_eq!(k, key),
        Ok(()) => panic!("{key}: accepted"),
    }
}

fn accepted<T: Clone>(base: &T, set: impl Fn(&mut T), validate: impl Fn(&T) -> Result<(), InvalidParameter>) {
    let mut ok = base.clone();
    set(&mut ok);
    assert_eq!(validate(&ok), Ok(()));
}

fn plane() -> Obstacle {
    serde_json::from_str(r#"{ "kind": "plane", "point_m": [0, 0, 0], "normal": [0, 0, 2] }"#).unwrap()
}

fn sphere() -> Obstacle {
    serde_json::from_str(
        r#"{ "kind": "sphere", "center_m": [0, 0, 0], "radius_m": 0.5, "probes": [{ "link": "j1", "point_m": [0, 0, 0.1] }] }"#,
    )
    .unwrap()
}

fn pulse() -> CollisionPulse {
    serde_json::from_str(
        r#"{ "link": "j2", "point_m": [0, 0, 0.1], "direction": [1, 0, 0], "peak_n": 5, "start_s": 1, "duration_s": 0.1 }"#,
    )
    .unwrap()
}

#[test]
fn obstacles_and_pulses_take_the_documented_defaults() {
    for o in [plane(), sphere()] {
        let law = o.law();
        assert_eq!((law.stiffness, law.damping, law.measured_fraction), (20_000.0, 50.0, 1.0));
    }
    let p = pulse();
    assert_eq!((p.measured_fraction, p.direction_frame), (1.0, DirectionFrame::Link));
    assert!(plane().probes().is_empty());
    assert_eq!(sphere().probes(), &[Probe { link: "j1".into(), point_m: [0.0, 0.0, 0.1] }]);
}

#[test]
fn every_contact_rule_refuses_its_bad_values_under_its_key() {
    let v = |o: &Obstacle| o.validate();
    type Set = fn(&mut Obstacle);
    let law: [(&str, Set); 6] = [
        ("stiffness_n_per_m", |o| set_law(o, 0.0, 50.0, 1.0)),
        ("stiffness_n_per_m", |o| set_law(o, f64::INFINITY, 50.0, 1.0)),
        ("damping_n_s_per_m", |o| set_law(o, 1.0, -1e-9, 1.0)),
        ("damping_n_s_per_m", |o| set_law(o, 1.0, f64::NAN, 1.0)),
        ("measured_fraction", |o| set_law(o, 1.0, 0.0, 1.0 + 1e-9)),
        ("measured_fraction", |o| set_law(o, 1.0, 0.0, -1e-9)),
    ];
    for (key, set) in law {
        refused(&plane(), key, set, v);
        refused(&sphere(), key, set, v);
    }
    accepted(&plane(), |o| set_law(o, 1e-6, 0.0, 0.0), v);
    let plane_rules: [(&str, Set); 4] = [
        ("point_m", |o| {
            if let Obstacle::Plane { point_m, .. } = o {
                point_m[1] = f64::NAN
            }
        }),
        ("normal", |o| {
            if let Obstacle::Plane { normal, .. } = o {
                *normal = [0.0, 0.0, 1e-10]
            }
        }),
        ("normal", |o| {
            if let Obstacle::Plane { normal, .. } = o {
                *normal = [f64::INFINITY, 0.0, 1.0]
            }
        }),
        ("normal", |o| {
            if let Obstacle::Plane { normal, .. } = o {
                *normal = [0.0, f64::NAN, 1.0]
            }
        }),
    ];
    for (key, set) in plane_rules {
        refused(&plane(), key, set, v);
    }
    accepted(
        &plane(),
        |o| {
            if let Obstacle::Plane { normal, .. } = o {
                *normal = [0.0, 1e-9, 0.0]
            }
        },
        v,
    );
    let sphere_rules: [(&str, Set); 4] = [
        ("center_m", |o| {
            if let Obstacle::Sphere { center_m, .. } = o {
                center_m[2] = f64::INFINITY
            }
        }),
        ("radius_m", |o| {
            if let Obstacle::Sphere { radius_m, .. } = o {
                *radius_m = 0.0
            }
        }),
        ("radius_m", |o| {
            if let Obstacle::Sphere { radius_m, .. } = o {
                *radius_m = f64::NAN
            }
        }),
        ("radius_m", |o| {
            if let Obstacle::Sphere { radius_m, .. } = o {
                *radius_m = -1.0
            }
        }),
    ];
    for (key, set) in sphere_rules {
        refused(&sphere(), key, set, v);
    }
}

fn set_law(o: &mut Obstacle, k: f64, d: f64, kappa: f64) {
    match o {
        Obstacle::Plane { stiffness_n_per_m, damping_n_s_per_m, measured_fraction, .. }
        | Obstacle::Sphere { stiffness_n_per_m, damping_n_s_per_m, measured_fraction, .. } => {
            (*stiffness_n_per_m, *damping_n_s_per_m, *measured_fraction) = (k, d, kappa);
        }
    }
}

#[test]
fn every_pulse_rule_refuses_its_bad_values_under_its_key() {
    let v = |p: &CollisionPulse| p.validate();
    type Set = fn(&mut CollisionPulse);
    let rules: [(&str, Set); 13] = [
        ("point_m", |p| p.point_m[0] = f64::NAN),
        ("direction", |p| p.direction = [0.0, 1e-10, 0.0]),
        ("direction", |p| p.direction = [f64::NAN, 0.0, 1.0]),
        ("peak_n", |p| p.peak_n = -1e-9),
        ("peak_n", |p| p.peak_n = f64::INFINITY),
        ("start_s", |p| p.start_s = -1e-9),
        ("start_s", |p| p.start_s = f64::NAN),
        ("duration_s", |p| p.duration_s = 0.0),
        ("duration_s", |p| p.duration_s = f64::INFINITY),
        ("duration_s", |p| p.duration_s = -1.0),
        ("measured_fraction", |p| p.measured_fraction = 1.5),
        ("measured_fraction", |p| p.measured_fraction = -0.1),
        ("measured_fraction", |p| p.measured_fraction = f64::NAN),
    ];
    for (key, set) in rules {
        refused(&pulse(), key, set, v);
    }
    accepted(
        &pulse(),
        |p| {
            p.peak_n = 0.0;
            p.start_s = 0.0;
            p.measured_fraction = 0.0;
            p.direction = [0.0, 0.0, 1e-9];
        },
        v,
    );
}

#[test]
fn a_pulse_acts_on_an_interval_that_overlaps_its_open_window() {
    let p = pulse(); // [1.0, 1.1)
    assert!(!p.active_in(0.9, 1.0), "an interval ending at the start does not overlap");
    assert!(p.active_in(0.9, 1.0 + 1e-12));
    assert!(p.active_in(1.1 - 1e-12, 1.2));
    assert!(!p.active_in(1.1, 1.2), "an interval starting at the end does not overlap");
    assert_eq!(p.magnitude_n(1.0), 0.0);
    assert!((p.magnitude_n(1.05) - 5.0).abs() < 1e-12);
    assert_eq!(p.magnitude_n(1.1), 0.0);
}

#[test]
fn a_point_at_the_centre_of_a_sphere_is_pushed_along_z() {
    let s = sphere();
    let (depth, n) = s.penetration(&nalgebra::Vector3::new(1e-12, 0.0, 0.0));
    assert!((depth - 0.5).abs() < 1e-11);
    assert_eq!(n, nalgebra::Vector3::z(), "at 1e-12 m from the centre the normal is arbitrary: z");
    let (_, n) = s.penetration(&nalgebra::Vector3::new(2e-12, 0.0, 0.0));
    assert_eq!(n, nalgebra::Vector3::x());
}

#[test]
fn every_friction_rule_refuses_its_bad_values_under_its_key() {
    let v = |f: &FrictionParams| f.validate();
    type Set = fn(&mut FrictionParams);
    let rules: [(&str, Set); 12] = [
        ("viscous_nm_s_per_rad", |f| f.viscous_nm_s_per_rad = -1e-12),
        ("coulomb_nm", |f| f.coulomb_nm = f64::NAN),
        ("stribeck_nm", |f| f.stribeck_nm = -1.0),
        ("stribeck_shape_s2_per_rad2", |f| f.stribeck_shape_s2_per_rad2 = f64::INFINITY),
        ("position_amplitude_nm", |f| f.position_amplitude_nm = -1.0),
        ("position_frequency", |f| f.position_frequency = -1.0),
        ("coulomb_variation", |f| f.coulomb_variation = -0.1),
        ("coulomb_variation", |f| f.coulomb_variation = 1.0 + 1e-12),
        ("regularization_velocity_rad_s", |f| f.regularization_velocity_rad_s = 0.0),
        ("regularization_velocity_rad_s", |f| f.regularization_velocity_rad_s = f64::NAN),
        ("coulomb_variation_period_s", |f| f.coulomb_variation_period_s = 0.0),
        ("coulomb_variation_period_s", |f| f.coulomb_variation_period_s = f64::INFINITY),
    ];
    for (key, set) in rules {
        refused(&FrictionParams::default(), key, set, v);
    }
    accepted(&FrictionParams::default(), |f| f.coulomb_variation = 1.0, v);
    accepted(&FrictionParams::NONE, |_| {}, v);
}

#[test]
fn every_torque_sensor_rule_refuses_its_bad_values_under_its_key() {
    let v = |p: &TorqueSensorParams| p.validate();
    type Set = fn(&mut TorqueSensorParams);
    let rules: [(&str, Set); 7] = [
        ("cutoff_hz", |p| p.cutoff_hz = -1e-9),
        ("cutoff_hz", |p| p.cutoff_hz = f64::INFINITY),
        ("noise_std_nm", |p| p.noise_std_nm = -1e-9),
        ("noise_std_nm", |p| p.noise_std_nm = f64::NAN),
        ("bias_nm", |p| p.bias_nm = f64::INFINITY),
        ("bias_nm", |p| p.bias_nm = f64::NAN),
        ("delay_samples", |p| p.delay_samples = 1001),
    ];
    for (key, set) in rules {
        refused(&TorqueSensorParams::default(), key, set, v);
    }
    accepted(&TorqueSensorParams::default(), |p| p.delay_samples = 1000, v);
    accepted(&TorqueSensorParams::IDEAL, |p| p.bias_nm = -3.0, v);
    assert_eq!(TorqueSensorParams::IDEAL.filter_rate(), None, "cutoff 0 = no filter");
    let rate = TorqueSensorParams { cutoff_hz: 1e-6, ..TorqueSensorParams::IDEAL }.filter_rate();
    assert!(rate.is_some_and(|r| (r - std::f64::consts::TAU * 1e-6).abs() < 1e-18));
}

#[test]
fn a_torque_sensor_reads_the_delayed_value_plus_bias_plus_its_seeded_gaussian_noise() {
    let params = TorqueSensorParams { cutoff_hz: 0.0, delay_samples: 2, noise_std_nm: 0.3, bias_nm: 0.05 };
    let mut sensor = TorqueSensor::new(params, 1.0, ChaCha8Rng::seed_from_u64(9));
    assert_eq!(sensor.params(), &params);
    // An independent draw of the same Gaussian stream.
    let mut stream = ChaCha8Rng::seed_from_u64(9);
    let mut z = || -> f64 { StandardNormal.sample(&mut stream) };
    let inputs = [2.0, 3.0, 4.0, 5.0];
    let expected_delayed = [1.0, 1.0, 2.0, 3.0];
    for (x, d) in inputs.iter().zip(expected_delayed) {
        let reading = sensor.sample(*x);
        let expected = d + 0.05 + 0.3 * z();
        assert!((reading - expected).abs() < 1e-15, "{reading} vs {expected}");
    }
    // burn() consumes one uniform draw of the same stream.
    sensor.burn();
    let _: f64 = stream.random();
    let mut z = || -> f64 { StandardNormal.sample(&mut stream) };
    let reading = sensor.sample(6.0);
    assert!((reading - (4.0 + 0.05 + 0.3 * z())).abs() < 1e-15);
}

#[test]
fn a_noiseless_sensor_reads_exactly_the_delayed_biased_value() {
    let params = TorqueSensorParams { cutoff_hz: 0.0, delay_samples: 0, noise_std_nm: 0.0, bias_nm: -0.25 };
    let mut sensor = TorqueSensor::new(params, 0.0, ChaCha8Rng::seed_from_u64(1));
    assert_eq!(sensor.sample(2.0), 1.75);
}
