//! Real robots: every published arm of the corpus
//! (`plant-sim/tests/fixtures/urdf_corpus/`) gets a configuration from `mrm init` and runs
//! 2 s in lockstep, distributed, unchanged: finite state, no fallback tick, torque saturated on
//! at most 1 % of the ticks, tracking error and limit excursions reported.

mod common;

use std::path::PathBuf;

use common::*;
use serde_json::Value;

fn corpus() -> PathBuf {
    repo().join("plant-sim/tests/fixtures/urdf_corpus")
}

fn accepted_robots() -> Vec<String> {
    let m: Value = serde_json::from_str(&std::fs::read_to_string(corpus().join("manifest.json")).unwrap()).unwrap();
    m["robots"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r.get("refused_with").is_none())
        .map(|r| r["name"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn every_published_arm_runs_from_the_configuration_mrm_init_writes() {
    let _serial = serial();
    let dir = temp_dir("robots");
    let robots = accepted_robots();
    assert!(robots.len() >= 15);
    let mut failures = Vec::new();
    let mut rms_range = (f64::INFINITY, 0.0_f64, 0_usize);
    for name in &robots {
        let urdf = corpus().join(format!("robots/{name}.urdf"));
        let cfg = dir.join(format!("{name}.toml"));
        let o = run(&["init", "--urdf", urdf.to_str().unwrap(), "--out", cfg.to_str().unwrap()]);
        if !o.status.success() {
            failures.push(format!("{name}: mrm init failed: {}", String::from_utf8_lossy(&o.stderr)));
            continue;
        }
        let out = dir.join(format!("run-{name}"));
        let o = run(&["run", cfg.to_str().unwrap(), "--duration", "2", "--out", out.to_str().unwrap(), "-q"]);
        if !o.status.success() {
            failures.push(format!("{name}: mrm run exit {:?}: {}", o.status.code(), String::from_utf8_lossy(&o.stderr)));
            continue;
        }
        let s = summary(&out);
        let ticks = s["ticks"].as_u64().unwrap();
        if s["status"] != "completed" || ticks != 2000 {
            failures.push(format!("{name}: status {} after {ticks} ticks", s["status"]));
        }
        let (_, records, truncated) = mrm_protocol::record::read_log(&out.join("ticks.bin")).unwrap();
        assert!(!truncated);
        let non_finite = records
            .iter()
            .flat_map(|r| r.joints.iter())
            .filter(|j| ![j.q, j.qd, j.tau_applied, j.tau_s].iter().all(|v| v.is_finite()))
            .count();
        if non_finite > 0 {
            failures.push(format!("{name}: {non_finite} non-finite joint states"));
        }
        for j in s["joints"].as_array().unwrap() {
            let jn = j["name"].as_str().unwrap();
            let fallback = j["fallback_ticks"].as_u64().unwrap();
            let saturated = j["saturated_ticks"].as_u64().unwrap();
            let rms = j["rms_error_rad"].as_f64().unwrap();
            rms_range = (rms_range.0.min(rms), rms_range.1.max(rms), rms_range.2 + 1);
            if fallback > 0 {
                failures.push(format!("{name}/{jn}: {fallback} fallback ticks"));
            }
            if saturated * 100 > ticks {
                failures.push(format!("{name}/{jn}: torque saturated on {saturated} of {ticks} ticks"));
            }
            if !(rms.is_finite() && j["max_abs_error_rad"].as_f64().is_some_and(f64::is_finite)) {
                failures.push(format!("{name}/{jn}: tracking error not reported ({j})"));
            }
            for key in ["ticks_beyond_position_limit", "ticks_beyond_velocity_limit"] {
                if j[key].as_u64().is_none() {
                    failures.push(format!("{name}/{jn}: {key} missing"));
                }
            }
        }
    }
    // The range docs/controller.md quotes (`cargo test --release --test robots -- --nocapture`).
    println!(
        "{} arms, {} joints: RMS tracking error {:.2} to {:.1} mrad over the first 2 s",
        robots.len(),
        rms_range.2,
        rms_range.0 * 1e3,
        rms_range.1 * 1e3
    );
    assert!(failures.is_empty(), "{} problems:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn mrm_init_refuses_to_overwrite_and_names_what_it_cannot_use() {
    let dir = temp_dir("init-refusals");
    let urdf = corpus().join("robots/ur5.urdf");
    let cfg = dir.join("ur5.toml");
    std::fs::write(&cfg, "keep me").unwrap();
    let o = run(&["init", "--urdf", urdf.to_str().unwrap(), "--out", cfg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("exists"));
    assert_eq!(std::fs::read_to_string(&cfg).unwrap(), "keep me", "nothing overwritten");
    // A description without dynamics is refused with the loader's reason, and nothing is written.
    let fr3 = corpus().join("robots/franka_fr3.urdf");
    let out = dir.join("fr3.toml");
    let o = run(&["init", "--urdf", fr3.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("franka_fr3.urdf:") && err.contains("kinematics only"), "{err}");
    assert!(!out.exists());
    // A load beyond every module of the catalogue.
    let tiny = dir.join("tiny.toml");
    std::fs::write(&tiny, "[modules.tiny]\nrotor_inertia_kgm2 = 1e-6\ngear_ratio = 10.0\nmotor_torque_limit_nm = 0.1\n").unwrap();
    let out = dir.join("ur5-tiny.toml");
    let o =
        run(&["init", "--urdf", urdf.to_str().unwrap(), "--out", out.to_str().unwrap(), "--catalogue", tiny.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("shoulder_lift_joint") && err.contains("holds"), "{err}");
    assert!(!out.exists());
}

#[test]
fn references_outside_the_urdf_limits_are_refused_naming_the_joint() {
    let dir = temp_dir("limits");
    let urdf = corpus().join("robots/panda.urdf");
    let cfg = dir.join("panda.toml");
    assert!(run(&["init", "--urdf", urdf.to_str().unwrap(), "--out", cfg.to_str().unwrap()]).status.success());
    let text = std::fs::read_to_string(&cfg).unwrap();
    // panda_joint4 must stay in [-3.0718, -0.0698]: a reference that crosses 0.
    let start = text.find("name = \"panda_joint4\"").unwrap();
    let line_start = start + text[start..].find("reference = ").unwrap();
    let line_end = line_start + text[line_start..].find('\n').unwrap();
    let broken = format!(
        "{}reference = {{ kind = \"sine\", amplitude_rad = 0.5, period_s = 8.0 }}{}",
        &text[..line_start],
        &text[line_end..]
    );
    std::fs::write(&cfg, broken).unwrap();
    let o = run(&["validate", cfg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("joint[3].reference") && err.contains("panda_joint4") && err.contains("position limits"), "{err}");
}
