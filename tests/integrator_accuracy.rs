//! The plant's integrators in closed loop: the paper experiment, six_dof and a contact case
//! (controllers in process, lockstep) under `rk4` x10, `rk4_adaptive` (the default) and
//! `ros34pw2`, each log compared tick by tick with the same run under RK4 at 1000 substeps per
//! tick; the default held to the accuracy criterion of docs/physics.md. The measured tables are in docs/benchmarks.md
//! ("Integrators: cost against accuracy"); this test holds the shortened runs to them.

mod common;

use std::path::Path;

use common::*;

struct Errors {
    /// Max and RMS over every tick and joint of q (rad), qd (rad/s), tau_s (N m).
    max: [f64; 3],
    rms: [f64; 3],
}

fn log(dir: &Path) -> Vec<mrm_protocol::record::TickRecord> {
    let reader = mrm_protocol::record::LogReader::open(&mrm_protocol::layout::ticks_log(dir)).expect("the log opens");
    reader.map(|r| r.expect("every frame decodes")).collect()
}

fn errors(run: &Path, reference: &Path) -> Errors {
    let (a, b) = (log(run), log(reference));
    assert_eq!(a.len(), b.len());
    let mut max = [0.0f64; 3];
    let mut sum = [0.0f64; 3];
    let mut count = 0.0;
    for (ra, rb) in a.iter().zip(&b) {
        for (ja, jb) in ra.joints.iter().zip(&rb.joints) {
            for (k, d) in [ja.q - jb.q, ja.qd - jb.qd, ja.tau_s - jb.tau_s].into_iter().enumerate() {
                max[k] = max[k].max(d.abs());
                sum[k] += d * d;
            }
            count += 1.0;
        }
    }
    Errors { max, rms: sum.map(|s| (s / count).sqrt()) }
}

fn in_process(config: &str, out: &Path, duration: &str, sets: &[&str]) -> serde_json::Value {
    let mut args = vec!["--in-process", "--no-csv", "--duration", duration];
    for s in sets {
        args.extend(["--set", s]);
    }
    let o = run_config(config, out, &args);
    assert!(o.status.success(), "{config} {sets:?}: {}", String::from_utf8_lossy(&o.stderr));
    summary(out)
}

fn outcome(s: &serde_json::Value) -> Outcome {
    s["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| (j["rms_error_rad"].as_f64().unwrap(), j["peak_torque_nm"].as_f64().unwrap()))
        .collect()
}

/// Per joint: (RMS tracking error, peak torque).
type Outcome = Vec<(f64, f64)>;

/// Runs `config` for `duration` under the reference, RK4 x10 and ROS34PW2 at `tolerance`:
/// the errors of RK4 x10 and of ROS34PW2, ROS34PW2's evaluations per tick, both outcomes; and
/// the same for `rk4_adaptive` with `adaptive` set (none: the default) against the same reference.
fn compare(config: &str, duration: &str, tolerance: &str, adaptive_sets: &[&str]) -> Compared {
    let root = temp_dir("integrators");
    let (reference, rk4, ros, adaptive) = (root.join("reference"), root.join("rk4"), root.join("ros"), root.join("adaptive"));
    let s_reference = in_process(config, &reference, duration, &["plant.integrator=rk4", "plant.substeps=1000"]);
    let s_rk4 = in_process(config, &rk4, duration, &["plant.integrator=rk4", "plant.substeps=10"]);
    let tol = format!("plant.tolerance={tolerance}");
    let s_ros = in_process(config, &ros, duration, &["plant.integrator=ros34pw2", "plant.substeps=1", &tol]);
    let s_adaptive = in_process(config, &adaptive, duration, adaptive_sets);
    let evaluations = |s: &serde_json::Value| s["physics"]["evaluations_per_tick"].as_f64().unwrap();
    assert_eq!(evaluations(&s_rk4), 40.0);
    assert_eq!(s_ros["physics"]["integrator"], "ros34pw2");
    assert_eq!(s_adaptive["physics"]["integrator"], "rk4_adaptive");
    Compared {
        rk4: errors(&rk4, &reference),
        ros: errors(&ros, &reference),
        ros_evaluations: evaluations(&s_ros),
        o_rk4: outcome(&s_rk4),
        o_ros: outcome(&s_ros),
        adaptive: errors(&adaptive, &reference),
        adaptive_evaluations: evaluations(&s_adaptive),
        o_adaptive: outcome(&s_adaptive),
        o_reference: outcome(&s_reference),
        s_adaptive,
    }
}

struct Compared {
    rk4: Errors,
    ros: Errors,
    ros_evaluations: f64,
    o_rk4: Outcome,
    o_ros: Outcome,
    adaptive: Errors,
    adaptive_evaluations: f64,
    o_adaptive: Outcome,
    o_reference: Outcome,
    s_adaptive: serde_json::Value,
}

/// `rk4_adaptive` against RK4 x10, both against the same reference: every maximum and RMS
/// within `margin` of RK4 x10's, fewer than `most` evaluations per tick, the same outcome.
fn assert_adaptive_matches_rk4(c: &Compared, most: f64, margin: f64) {
    let (rk4, o_rk4, e, evaluations, o) = (&c.rk4, &c.o_rk4, &c.adaptive, c.adaptive_evaluations, &c.o_adaptive);
    eprintln!("rk4_adaptive max {:?} rms {:?}, {evaluations} evaluations/tick", e.max, e.rms);
    for k in 0..3 {
        assert!(e.max[k] <= margin * rk4.max[k], "max[{k}]: rk4_adaptive {:.3e} vs rk4 x10 {:.3e}", e.max[k], rk4.max[k]);
        assert!(e.rms[k] <= margin * rk4.rms[k], "rms[{k}]: rk4_adaptive {:.3e} vs rk4 x10 {:.3e}", e.rms[k], rk4.rms[k]);
    }
    assert!(evaluations < most, "{evaluations} evaluations per tick");
    for ((e1, p1), (e2, p2)) in o_rk4.iter().zip(o) {
        assert!((e1 - e2).abs() <= 1e-4 * e1 && (p1 - p2).abs() <= 1e-4 * p1, "{o_rk4:?} vs {o:?}");
    }
}

#[test]
fn paper_experiment_ros34pw2_at_tolerance_1_matches_rk4_x10_against_the_reference() {
    let _serial = serial();
    // 11 s: the collision at 10 s is inside.
    let c = compare("paper_2dof.toml", "11", "1", &[]);
    let (rk4, ros, evaluations, o_rk4, o_ros) = (&c.rk4, &c.ros, c.ros_evaluations, &c.o_rk4, &c.o_ros);
    eprintln!(
        "rk4 x10 max {:?} rms {:?}; ros34pw2 max {:?} rms {:?}, {evaluations} evaluations/tick",
        rk4.max, rk4.rms, ros.max, ros.rms
    );
    // Measured over 20 s: every maximum of ros34pw2 at or below RK4 x10's, q within 1.1x; the
    // RMS of tau_s 4.4x RK4 x10's (docs/benchmarks.md). Margins: 1.5x on the maxima, 6x on the RMS.
    for k in 0..3 {
        assert!(ros.max[k] <= 1.5 * rk4.max[k], "max[{k}]: ros34pw2 {:.2e} vs rk4 x10 {:.2e}", ros.max[k], rk4.max[k]);
        assert!(ros.rms[k] <= 6.0 * rk4.rms[k], "rms[{k}]: ros34pw2 {:.2e} vs rk4 x10 {:.2e}", ros.rms[k], rk4.rms[k]);
    }
    assert!(rk4.max[0] < 1e-7 && rk4.max[2] < 1e-4, "RK4 x10 itself: {:?}", rk4.max);
    assert!(evaluations < 30.0, "{evaluations} evaluations per tick");
    // The outcome does not move: RMS tracking errors and peak torques to 1e-4 relative.
    for ((e1, p1), (e2, p2)) in o_rk4.iter().zip(o_ros) {
        assert!((e1 - e2).abs() <= 1e-4 * e1 && (p1 - p2).abs() <= 1e-4 * p1, "{o_rk4:?} vs {o_ros:?}");
    }
    // The default (rk4_adaptive, 5 substeps) meets the criterion: measured over 20 s, q
    // 2.8e-7 / 8.8e-8 rad, tau_s 6.3e-4 / 1.4e-5 N m at 6.3 evaluations per tick
    // (docs/benchmarks.md).
    let most_steps = c.s_adaptive["physics"]["steps_distribution"].as_array().unwrap().last().unwrap()["steps"].clone();
    assert_eq!((&c.s_adaptive["physics"]["integrator"], most_steps), (&"rk4_adaptive".into(), 5.into()), "the default");
    assert_meets_the_criterion(&c.adaptive, &c.o_adaptive, &c.o_reference);
    assert!(c.adaptive_evaluations < 8.0, "{} evaluations per tick", c.adaptive_evaluations);
}

#[test]
fn six_dof_ros34pw2_at_tolerance_100_keeps_the_outcome_at_a_few_evaluations_per_tick() {
    let _serial = serial();
    let c = compare("six_dof.toml", "3.5", "100", &[]);
    let (rk4, ros, evaluations, o_rk4, o_ros) = (&c.rk4, &c.ros, c.ros_evaluations, &c.o_rk4, &c.o_ros);
    eprintln!("rk4 x10 max {:?}; ros34pw2 tolerance 100 max {:?}, {evaluations} evaluations/tick", rk4.max, ros.max);
    // About one step per tick (measured 5.2 evaluations over 10 s).
    assert!(evaluations < 7.0, "{evaluations} evaluations per tick");
    // Far from RK4 x10 pointwise (measured up to 1.3e-4 rad at breakaway instants) ...
    assert!(ros.max[0] < 1e-3, "q {:?}", ros.max);
    // ... but the outcome holds within 1 % (measured 0.6 % at most).
    for ((e1, p1), (e2, p2)) in o_rk4.iter().zip(o_ros) {
        assert!((e1 - e2).abs() <= 0.01 * e1 && (p1 - p2).abs() <= 0.01 * p1, "{o_rk4:?} vs {o_ros:?}");
    }
    // The default meets the criterion: measured over 20 s, q 3.3e-7 / 1.1e-7 rad, tau_s
    // 1.9e-3 / 1.7e-5 N m at 11.2 evaluations per tick (docs/benchmarks.md).
    assert_meets_the_criterion(&c.adaptive, &c.o_adaptive, &c.o_reference);
    assert!(c.adaptive_evaluations < 16.0, "{} evaluations per tick", c.adaptive_evaluations);
}

/// In contact (examples/integrators/contact.toml: the paper experiment pressing into a table
/// from 1.5 s) rk4_adaptive at 10 substeps, 10 in contact, takes all of them while a probe
/// touches or can reach the obstacle, so its errors are RK4 x10's; a tick of fewer substeps
/// in contact would move the torque sensor by the penalty's stiffness.
#[test]
fn in_contact_rk4_adaptive_takes_rk4_x10_s_substeps() {
    let _serial = serial();
    let sets = ["plant.integrator=rk4_adaptive", "plant.substeps=10", "plant.contact_substeps=10"];
    let c = compare("../examples/integrators/contact.toml", "3", "10", &sets);
    assert_adaptive_matches_rk4(&c, 40.0, 1.05);
}

/// The first tick with a contact torque on any joint.
fn first_contact_tick(dir: &Path) -> Option<u64> {
    log(dir).iter().find(|r| r.joints.iter().any(|j| j.contact_torque != 0.0)).map(|r| r.tick)
}

/// The accuracy criterion of docs/physics.md ("Integrator"): q within a tenth of an encoder
/// count of 2^19 per turn (1.2e-6 rad max, 1.2e-7 RMS), the torque sensor within a tenth of
/// its noise (2e-3 N m max, 2e-4 RMS), qd within a tenth of the friction layer's
/// regularisation velocity (1e-3 rad/s max), the outcome within 1e-4 relative.
fn assert_meets_the_criterion(e: &Errors, o: &Outcome, o_reference: &Outcome) {
    let (max, rms) = ([1.2e-6, 1e-3, 2e-3], [Some(1.2e-7), None, Some(2e-4)]);
    for k in 0..3 {
        assert!(e.max[k] <= max[k], "max[{k}] {:.3e} beyond {:.1e}", e.max[k], max[k]);
        if let Some(bound) = rms[k] {
            assert!(e.rms[k] <= bound, "rms[{k}] {:.3e} beyond {bound:.1e}", e.rms[k]);
        }
    }
    for ((e1, p1), (e2, p2)) in o_reference.iter().zip(o) {
        assert!((e1 - e2).abs() <= 1e-4 * e1 && (p1 - p2).abs() <= 1e-4 * p1, "{o_reference:?} vs {o:?}");
    }
}

/// In contact, the default (rk4_adaptive at 5 substeps with `contact_substeps = 80`) meets the
/// accuracy criterion against RK4 x1000 (the first contact at the same tick), where RK4 x10
/// and rk4_adaptive with 10 substeps in contact move the torque sensor by 6e-3 N m
/// (docs/benchmarks.md); without the contact substeps (5 in contact) it misses the criterion
/// by 30x on the torque sensor.
#[test]
fn in_contact_the_default_rk4_adaptive_with_80_contact_substeps_meets_the_accuracy_criterion() {
    let _serial = serial();
    let config = "../examples/integrators/contact.toml";
    let root = temp_dir("integrators-contact");
    let (reference, candidate, plain) = (root.join("reference"), root.join("candidate"), root.join("plain"));
    let s_ref = in_process(config, &reference, "3", &["plant.integrator=rk4", "plant.substeps=1000"]);
    let s = in_process(config, &candidate, "3", &[]);
    assert_eq!(s["physics"]["integrator"], "rk4_adaptive", "the default");
    in_process(config, &plain, "3", &["plant.contact_substeps=5"]);
    let e = errors(&candidate, &reference);
    let evaluations = s["physics"]["evaluations_per_tick"].as_f64().unwrap();
    eprintln!("rk4_adaptive 5 / contact 80: max {:?} rms {:?}, {evaluations} evaluations/tick", e.max, e.rms);
    assert_meets_the_criterion(&e, &outcome(&s), &outcome(&s_ref));
    let contact = first_contact_tick(&reference);
    assert!(contact.is_some(), "the arm touches the table within 3 s");
    assert_eq!(first_contact_tick(&candidate), contact);
    // The contact substeps are what meets it: with 5 in contact the sensor is far off.
    let without = errors(&plain, &reference);
    assert!(without.max[2] > 10.0 * 2e-3, "tau_s max {:.3e} with 5 substeps in contact", without.max[2]);
}
