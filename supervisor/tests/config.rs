//! Configuration loading: every shipped config validates, assemblies equal their URDFs, and
//! bad input is refused with file, line, column, key and hint.

use std::path::{Path, PathBuf};

use plant_sim::dynamics::Dynamics;
use plant_sim::model::RotorModel;
use supervisor::config::{self, ConfigError};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

#[test]
fn every_config_in_configs_validates() {
    let mut n = 0;
    for entry in std::fs::read_dir(repo().join("configs")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let loaded = config::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(loaded.model().dof() >= 2);
            assert_eq!(loaded.joints.len(), loaded.model().dof());
            n += 1;
        }
    }
    assert!(n >= 4, "expected the 2-, 3-, 6- and 7-DOF configs, found {n}");
}

/// The module assembly of `six_dof_as_assembly.toml` reproduces the Pinocchio reference of
/// `six_dof_modular.urdf` (M without armature, RNEA, ABA, tip pose of the ee frame).
#[test]
fn six_dof_assembly_matches_the_pinocchio_reference_of_its_urdf() {
    let loaded = config::load(&repo().join("supervisor/tests/fixtures/six_dof_as_assembly.toml")).unwrap();
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(repo().join("plant-sim/tests/fixtures/six_dof_modular.json")).unwrap())
            .unwrap();
    let mut arm = Dynamics::new(loaded.model().clone());
    let mut bare = Dynamics::new(loaded.model().clone().with_rotor_model(RotorModel::None));
    let v = |x: &serde_json::Value| -> Vec<f64> { x.as_array().unwrap().iter().map(|y| y.as_f64().unwrap()).collect() };
    let tool = loaded.model().frame("tool").unwrap().clone();
    let mut worst: f64 = 0.0;
    for st in reference["states"].as_array().unwrap() {
        let (q, qd, qdd, tau) = (v(&st["q"]), v(&st["qd"]), v(&st["qdd"]), v(&st["tau"]));
        let m = bare.mass_matrix(&q).clone();
        for (r, row) in st["M_no_armature"].as_array().unwrap().iter().enumerate() {
            for (c, x) in v(row).iter().enumerate() {
                worst = worst.max((m[(r, c)] - x).abs());
            }
        }
        let rnea = arm.rnea(&q, &qd, &qdd, true, None).0.to_vec();
        worst = rnea.iter().zip(v(&st["rnea_tau"])).map(|(a, b)| (a - b).abs()).fold(worst, f64::max);
        let aba = arm.forward_dynamics(&q, &qd, &tau, None).to_vec();
        worst = aba.iter().zip(v(&st["aba_qdd"])).map(|(a, b)| (a - b).abs()).fold(worst, f64::max);
        arm.joint_poses(&q);
        let ee = arm.attached_pose(tool.joint, &tool.placement);
        worst = ee.translation.iter().zip(v(&st["ee_pose_world"]["p"])).map(|(a, b)| (a - b).abs()).fold(worst, f64::max);
    }
    assert!(worst <= 1e-9, "assembly vs Pinocchio reference: max abs error {worst:e}");
}

/// `configs/paper_2dof.toml` (a module assembly) and `configs/robots/paper_2dof.urdf` give the
/// same dynamics.
#[test]
fn paper_assembly_and_its_urdf_give_the_same_dynamics() {
    let loaded = config::load(&repo().join("configs/paper_2dof.toml")).unwrap();
    let from_assembly = loaded.model().clone();
    let from_urdf = plant_sim::model::urdf::load_urdf(&repo().join("configs/robots/paper_2dof.urdf"))
        .unwrap()
        .with_uniform_rotor(from_assembly.joints[0].rotor)
        .with_rotor_model(from_assembly.rotor_model);
    let mut a = Dynamics::new(from_assembly);
    let mut b = Dynamics::new(from_urdf);
    for k in 0..10 {
        let q = [0.7 * (k as f64).sin(), -1.1 * (0.5 * k as f64).cos()];
        let qd = [0.3 * k as f64 - 1.0, 0.9 - 0.2 * k as f64];
        let tau = [0.5, -0.3];
        let da = a.forward_dynamics(&q, &qd, &tau, None).to_vec();
        let db = b.forward_dynamics(&q, &qd, &tau, None).to_vec();
        assert!((da[0] - db[0]).abs() < 1e-12 && (da[1] - db[1]).abs() < 1e-12, "{da:?} vs {db:?}");
        assert!((a.mass_matrix(&q) - b.mass_matrix(&q)).abs().max() < 1e-15);
        assert!((a.potential_energy(&q) - b.potential_energy(&q)).abs() < 1e-14);
    }
}

const MINIMAL: &str = r#"
name = "t"
[robot.assembly]
[modules.m]
rotor_inertia_kgm2 = 1.2e-5
gear_ratio = 100.0
motor_torque_limit_nm = 0.5
axis = [0.0, 1.0, 0.0]
[modules.m.friction]
coulomb_nm = 0.03
[links.l]
mass_kg = 1.0
com_m = [0.1, 0.0, 0.0]
inertia_kgm2 = { ixx = 1e-4, iyy = 0.003, izz = 0.003 }
output = { xyz_m = [0.2, 0.0, 0.0] }
[[joint]]
name = "a"
module = "m"
link = "l"
[[joint]]
name = "b"
module = "m"
link = "l"
[joint.controller]
profile = "paper"
r_weight = 100.0
"#;

fn load_text(text: &str) -> Result<config::Loaded, ConfigError> {
    config::load_str(text, Path::new("test.toml"))
}

fn invalid(text: &str) -> supervisor::config::Invalid {
    match load_text(text) {
        Err(ConfigError::Invalid(i)) => *i,
        Err(other) => panic!("expected an invalid-value error, got {other}"),
        Ok(_) => panic!("expected an error"),
    }
}

#[test]
fn the_minimal_config_loads() {
    let l = load_text(MINIMAL).unwrap();
    assert_eq!(l.joints[1].params.r_weight, 100.0);
    assert_eq!(l.model().dof(), 2);
}

#[test]
fn an_unknown_key_is_refused_with_its_line_and_a_hint() {
    let e = invalid(&MINIMAL.replace("coulomb_nm = 0.03", "coulmb_nm = 0.03"));
    assert_eq!(e.key, "modules.m.friction.coulmb_nm");
    assert_eq!(e.line, Some(10));
    assert_eq!(e.hint.as_deref(), Some("did you mean `coulomb_nm`?"));
    let shown = ConfigError::Invalid(Box::new(e)).to_string();
    assert!(shown.starts_with("test.toml:10:1: modules.m.friction.coulmb_nm: unknown field"), "{shown}");
}

#[test]
fn wrong_types_and_missing_keys_name_the_key() {
    let e = invalid(&MINIMAL.replace("gear_ratio = 100.0", "gear_ratio = \"hundred\""));
    assert_eq!(e.key, "modules.m.gear_ratio");
    assert!(e.message.contains("invalid type"), "{}", e.message);
    let e = invalid(&MINIMAL.replace("mass_kg = 1.0\n", ""));
    assert!(e.key.starts_with("links.l"), "{}", e.key);
    assert!(e.message.contains("missing field `mass_kg`"));
}

#[test]
fn non_physical_values_are_refused_at_their_key() {
    let e = invalid(&MINIMAL.replace("mass_kg = 1.0", "mass_kg = -1.0"));
    assert_eq!(e.key, "links.l.mass_kg");
    assert_eq!(e.line, Some(12));
    let e = invalid(&MINIMAL.replace("r_weight = 100.0", "r_weight = nan"));
    assert_eq!(e.key, "joint[1].controller.r_weight");
    assert_eq!(e.line, Some(26));
}

#[test]
fn unknown_module_and_profile_names_get_hints() {
    let e = invalid(
        &MINIMAL.replace("module = \"m\"\nlink = \"l\"\n[joint.controller]", "module = \"mm\"\nlink = \"l\"\n[joint.controller]"),
    );
    assert_eq!(e.key, "joint[1].module");
    assert_eq!(e.hint.as_deref(), Some("did you mean `m`?"));
    let e = invalid(&MINIMAL.replace("profile = \"paper\"", "profile = \"paperr\""));
    assert_eq!(e.key, "joint[1].controller.profile");
    assert_eq!(e.hint.as_deref(), Some("did you mean `paper`?"));
}

#[test]
fn a_torque_limit_below_the_gravity_load_is_refused() {
    let e = invalid(&MINIMAL.replace("motor_torque_limit_nm = 0.5", "motor_torque_limit_nm = 0.001"));
    assert!(e.key.starts_with("modules.m.motor_torque_limit_nm"), "{}", e.key);
    assert!(e.message.contains("gravity load"));
}

#[test]
fn urdf_joint_count_must_match() {
    let text = std::fs::read_to_string(repo().join("configs/three_dof.toml")).unwrap();
    let cut = text.rfind("[[joint]]").unwrap();
    let e = config::load_str(&text[..cut], &repo().join("configs/three_dof.toml")).err().unwrap();
    assert!(e.to_string().contains("2 [[joint]] entries, but robots/three_dof_mixed.urdf has 3 moving joints"), "{e}");
}

/// Every key of the configuration (every property name of its JSON Schema) is documented in
/// docs/config.md.
#[test]
fn every_config_key_is_documented() {
    fn collect(v: &serde_json::Value, out: &mut std::collections::BTreeSet<String>) {
        match v {
            serde_json::Value::Object(map) => {
                if let Some(serde_json::Value::Object(props)) = map.get("properties") {
                    out.extend(props.keys().cloned());
                }
                map.values().for_each(|x| collect(x, out));
            }
            serde_json::Value::Array(a) => a.iter().for_each(|x| collect(x, out)),
            _ => {}
        }
    }
    let mut keys = std::collections::BTreeSet::new();
    collect(&config::json_schema(), &mut keys);
    assert!(keys.len() > 80, "schema has {} keys", keys.len());
    let doc = std::fs::read_to_string(repo().join("docs/config.md")).unwrap();
    // Identifiers inside `code spans` of the document.
    let documented: std::collections::BTreeSet<&str> = doc
        .split('`')
        .skip(1)
        .step_by(2)
        .flat_map(|span| span.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')))
        .filter(|w| !w.is_empty())
        .collect();
    let missing: Vec<&String> = keys.iter().filter(|k| !documented.contains(k.as_str())).collect();
    assert!(missing.is_empty(), "keys missing from docs/config.md: {missing:?}");
}
