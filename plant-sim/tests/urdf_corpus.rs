//! Published robot descriptions, as their makers publish them (`tests/fixtures/urdf_corpus/`):
//! every accepted file agrees with Pinocchio 4.1.0 to 1e-9 relative (mass matrix with and
//! without armature, gravity, RNEA, ABA, tip pose at 8 random states inside the joint
//! limits); every refused file is refused for the recorded reason, with a file:line:col.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use plant_sim::dynamics::Dynamics;
use plant_sim::model::urdf::{UrdfOptions, load_urdf_with};
use plant_sim::model::{Mat3, RobotModel, Rotor, RotorModel, Vec3};
use serde_json::Value;

const RELATIVE_TOLERANCE: f64 = 1e-9;

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/urdf_corpus")
}

fn manifest() -> Vec<Value> {
    let text = std::fs::read_to_string(corpus().join("manifest.json")).unwrap();
    serde_json::from_str::<Value>(&text).unwrap()["robots"].as_array().unwrap().clone()
}

fn options(robot: &Value) -> UrdfOptions {
    let locked = robot
        .get("locked_joints")
        .and_then(Value::as_object)
        .map(|o| o.iter().map(|(k, v)| (k.clone(), v.as_f64().unwrap())).collect::<BTreeMap<_, _>>())
        .unwrap_or_default();
    UrdfOptions { locked_joints: locked, ..Default::default() }
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(floats).collect()
}

/// Largest |ours - reference| relative to the largest |reference| of the field.
fn relative(ours: &[f64], reference: &[f64]) -> f64 {
    assert_eq!(ours.len(), reference.len());
    let scale = reference.iter().fold(0.0_f64, |m, x| m.max(x.abs())).max(1e-300);
    ours.iter().zip(reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / scale
}

fn flat(m: &nalgebra::DMatrix<f64>) -> Vec<f64> {
    (0..m.nrows()).flat_map(|r| (0..m.ncols()).map(move |c| m[(r, c)])).collect()
}

fn compare(name: &str, model: RobotModel, reference: &Value) -> Vec<(String, f64)> {
    let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
    let ref_names: Vec<&str> = reference["joint_names"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(names, ref_names, "{name}: moving joints and their order");
    let tip = reference["tip_frame"].as_str().unwrap();
    let rotor = Rotor { inertia_kgm2: 1.2e-5, gear_ratio: 100.0 };
    assert!((rotor.armature() - reference["armature_kgm2"].as_f64().unwrap()).abs() < 1e-15);
    let mut bare = Dynamics::new(model.clone().with_rotor_model(RotorModel::None));
    let mut arm = Dynamics::new(model.clone().with_uniform_rotor(rotor).with_rotor_model(RotorModel::Armature));
    let mut worst: BTreeMap<String, f64> = BTreeMap::new();
    let mut record = |field: &str, e: f64| {
        let w = worst.entry(field.to_string()).or_insert(0.0);
        *w = w.max(e);
    };
    for s in reference["states"].as_array().unwrap() {
        let (q, qd, qdd, tau) = (floats(&s["q"]), floats(&s["qd"]), floats(&s["qdd"]), floats(&s["tau"]));
        let m_ref: Vec<f64> = rows(&s["mass_matrix"]).concat();
        record("mass_matrix", relative(&flat(bare.mass_matrix(&q)), &m_ref));
        let ma_ref: Vec<f64> = rows(&s["mass_matrix_armature"]).concat();
        record("mass_matrix_armature", relative(&flat(arm.mass_matrix(&q)), &ma_ref));
        record("gravity", relative(bare.gravity(&q), &floats(&s["gravity"])));
        record("rnea_armature", relative(arm.rnea(&q, &qd, &qdd, true, None).0, &floats(&s["rnea_armature"])));
        record("aba_armature", relative(arm.forward_dynamics(&q, &qd, &tau, None), &floats(&s["aba_armature"])));
        bare.joint_poses(&q);
        let pose = match model.frame(tip) {
            Some(f) => bare.attached_pose(f.joint, &f.placement),
            None => {
                let k = model.joints.iter().position(|j| j.link_name == tip).unwrap_or_else(|| panic!("{name}: no frame {tip}"));
                bare.poses()[k]
            }
        };
        let r = rows(&s["tip_pose"]["R"]);
        let r_ref = Mat3::from_fn(|i, j| r[i][j]);
        let p_ref = Vec3::from_vec(floats(&s["tip_pose"]["p"]));
        record("tip_rotation", (pose.rotation - r_ref).abs().max());
        record("tip_position", relative(pose.translation.as_slice(), p_ref.as_slice()));
    }
    worst.into_iter().collect()
}

#[test]
fn published_arms_load_as_published_and_agree_with_pinocchio() {
    let robots = manifest();
    let mut accepted = 0;
    let mut sources = BTreeSet::new();
    let mut failures = Vec::new();
    for robot in &robots {
        let name = robot["name"].as_str().unwrap();
        if robot.get("refused_with").is_some() {
            continue;
        }
        let model = load_urdf_with(&corpus().join(robot["file"].as_str().unwrap()), &options(robot))
            .unwrap_or_else(|e| panic!("{name} is refused: {e}"));
        let reference: Value =
            serde_json::from_str(&std::fs::read_to_string(corpus().join(format!("reference/{name}.json"))).unwrap()).unwrap();
        for (field, e) in compare(name, model, &reference) {
            if e > RELATIVE_TOLERANCE {
                failures.push(format!("{name} {field}: {e:.2e}"));
            }
        }
        accepted += 1;
        sources.insert(robot["source"]["repository"].as_str().unwrap().to_string());
    }
    assert!(failures.is_empty(), "disagreements with Pinocchio beyond {RELATIVE_TOLERANCE}:\n{}", failures.join("\n"));
    assert!(accepted >= 15, "the corpus needs at least 15 arms that load, has {accepted}");
    assert!(sources.len() >= 4, "the corpus needs at least 4 sources, has {sources:?}");
}

#[test]
fn published_files_that_are_not_physical_are_refused_for_the_recorded_reason() {
    for robot in manifest() {
        let Some(fragments) = robot.get("refused_with") else { continue };
        let name = robot["name"].as_str().unwrap();
        let file = corpus().join(robot["file"].as_str().unwrap());
        let e = load_urdf_with(&file, &options(&robot)).expect_err(name);
        let message = e.to_string();
        for f in fragments.as_array().unwrap() {
            assert!(message.contains(f.as_str().unwrap()), "{name}: `{message}` lacks `{f}`");
        }
        let loc = e.location().unwrap_or_else(|| panic!("{name}: no location in `{message}`"));
        assert!(loc.line > 1 && loc.file == file, "{name}: {loc}");
    }
}

/// Every file is recorded with its source, commit and licence, and the licence text is there.
#[test]
fn every_corpus_file_has_its_provenance_and_licence() {
    let robots = manifest();
    let listed: BTreeSet<String> = robots.iter().map(|r| r["file"].as_str().unwrap().to_string()).collect();
    let on_disk: BTreeSet<String> = std::fs::read_dir(corpus().join("robots"))
        .unwrap()
        .map(|e| format!("robots/{}", e.unwrap().file_name().to_string_lossy()))
        .collect();
    assert_eq!(listed, on_disk, "manifest.json and robots/ list the same files");
    for r in &robots {
        let commit = r["source"]["commit"].as_str().unwrap();
        assert!(commit.len() == 40 && commit.chars().all(|c| c.is_ascii_hexdigit()), "{r}");
        assert!(r["source"]["repository"].as_str().unwrap().starts_with("https://github.com/"));
        assert!(!r["licence"].as_str().unwrap().is_empty());
        for key in ["licence_file", "collection_licence_file"] {
            if let Some(f) = r.get(key) {
                assert!(corpus().join(f.as_str().unwrap()).is_file(), "{}: {f} missing", r["name"]);
            }
        }
    }
}
