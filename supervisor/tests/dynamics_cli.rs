//! `mrm dynamics` as a user runs it: JSON lines in, JSON lines out, against Pinocchio data.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn run(args: &[&str], stdin: &str) -> (i32, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mrm"))
        .arg("dynamics")
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(stdin.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8(out.stdout).unwrap(), String::from_utf8(out.stderr).unwrap())
}

fn max_err(a: &serde_json::Value, b: &serde_json::Value) -> f64 {
    match (a, b) {
        (serde_json::Value::Array(x), serde_json::Value::Array(y)) => {
            assert_eq!(x.len(), y.len());
            x.iter().zip(y).map(|(p, q)| max_err(p, q)).fold(0.0, f64::max)
        }
        _ => (a.as_f64().unwrap() - b.as_f64().unwrap()).abs(),
    }
}

fn check(robot: &str, with_rotor: bool) {
    let data: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(repo().join(format!("plant-sim/tests/fixtures/{robot}.json"))).unwrap())
            .unwrap();
    let states = data["states"].as_array().unwrap();
    let input: String = states
        .iter()
        .map(|s| serde_json::json!({"q": s["q"], "qd": s["qd"], "qdd": s["qdd"], "tau": s["tau"]}).to_string() + "\n")
        .collect();
    let urdf = repo().join(format!("plant-sim/tests/fixtures/urdf/{robot}.urdf"));
    let mut args = vec!["--urdf", urdf.to_str().unwrap()];
    if with_rotor {
        args.extend(["--rotor-inertia", "1.2e-5", "--gear-ratio", "100"]);
    }
    let (code, stdout, stderr) = run(&args, &input);
    assert_eq!(code, 0, "{stderr}");
    let lines: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), states.len());
    let suffix = if with_rotor { "" } else { "_no_armature" };
    let mut worst: Vec<(&str, f64)> = vec![];
    for (out, st) in lines.iter().zip(states) {
        let pairs = [
            ("mass_matrix", format!("M{suffix}")),
            ("gravity", "gravity_G".into()),
            ("nonlinear_effects", "nonlinear_effects_h".into()),
            ("coriolis", "coriolis_centrifugal_Cqd".into()),
            ("inverse_dynamics", format!("rnea_tau{suffix}")),
            ("jacobian", "J_last_link_local_world_aligned".into()),
            ("kinetic_energy", format!("kinetic_energy{suffix}")),
            ("potential_energy", "potential_energy".into()),
        ];
        for (ours, theirs) in pairs {
            let e = max_err(&out[ours], &st[theirs.as_str()]);
            worst.push((ours, e));
        }
        // Forward dynamics without armature reaches 1.7e4 rad/s^2 on the 6-DOF arm: relative.
        let fd = max_err(&out["forward_dynamics"], &st[format!("aba_qdd{suffix}").as_str()]);
        let scale = st[format!("aba_qdd{suffix}").as_str()]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap().abs())
            .fold(1.0, f64::max);
        worst.push(("forward_dynamics (relative)", fd / scale));
        worst.push(("tip_pose.R", max_err(&out["tip_pose"]["R"], &st["last_link_pose_world"]["R"])));
        worst.push(("tip_pose.p", max_err(&out["tip_pose"]["p"], &st["last_link_pose_world"]["p"])));
    }
    for (field, e) in worst {
        assert!(e <= 1e-9, "{robot} (rotor {with_rotor}): {field} off by {e:e}");
    }
}

#[test]
fn dynamics_command_matches_pinocchio_with_and_without_rotors() {
    for robot in ["two_dof_planar", "three_dof_mixed", "six_dof_modular"] {
        check(robot, true);
        check(robot, false);
    }
}

#[test]
fn optional_fields_default_to_zero_and_a_config_works_too() {
    let (code, stdout, stderr) =
        run(&["--config", repo().join("configs/paper_2dof.toml").to_str().unwrap()], "{\"q\": [0.0, 0.0]}\n");
    assert_eq!(code, 0, "{stderr}");
    let out: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    // Arm horizontal, at rest. Joint 1 carries 1.2 kg at 0.125 m and 0.6 kg at 0.35 m; positive
    // q turns the tip down (axis +y), lowering the potential: G_1 = dV/dq = -9.81 (0.15 + 0.21).
    assert!((out["gravity"][0].as_f64().unwrap() + 9.81 * 0.36).abs() < 1e-12, "{out}");
    assert_eq!(out["kinetic_energy"].as_f64().unwrap(), 0.0);
    assert_eq!(out["coriolis"], serde_json::json!([0.0, 0.0]));
}

#[test]
fn bad_input_names_the_line_and_field_and_exits_2() {
    let urdf = repo().join("plant-sim/tests/fixtures/urdf/two_dof_planar.urdf");
    let (code, stdout, stderr) =
        run(&["--urdf", urdf.to_str().unwrap()], "{\"q\": [0.1, 0.2]}\n{\"q\": [0.1, 0.2], \"qd\": [1.0]}\n");
    assert_eq!(code, 2);
    assert_eq!(stdout.lines().count(), 1, "the good first line is answered");
    assert!(stderr.contains("stdin:2: qd: expected 2 numbers"), "{stderr}");
    let (code, _, stderr) = run(&["--urdf", urdf.to_str().unwrap()], "{\"qdd\": [0.1, 0.2]}\n");
    assert_eq!(code, 2);
    assert!(stderr.contains("stdin:1: q: missing"), "{stderr}");
    let (code, _, stderr) = run(&["--urdf", urdf.to_str().unwrap()], "{\"q\": [0.1, \"x\"]}\n");
    assert_eq!(code, 2);
    assert!(stderr.contains("stdin:1: q: entry 1 is not a finite number"), "{stderr}");
    let (code, _, stderr) = run(&["--urdf", "/nonexistent.urdf"], "");
    assert_eq!(code, 2);
    assert!(stderr.contains("/nonexistent.urdf: cannot read URDF file"), "{stderr}");
}
