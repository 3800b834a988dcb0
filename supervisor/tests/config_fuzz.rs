//! Property-based fuzzing of the configuration loader: mutated versions of the shipped
//! configurations (number tokens replaced by hostile values, lines deleted, duplicated or
//! swapped, the text truncated). The loader never panics, and whatever it accepts is physical:
//! a physical robot model (`RobotModel::check_physical`), a positive-definite finite mass
//! matrix at the initial configuration, finite non-negative friction and sensor parameters, a
//! positive torque limit, period and duration, and controller parameters that pass their own
//! validation.
//!
//! The CI run is bounded (256 cases per property, a few seconds). Longer:
//! `PROPTEST_CASES=20000 cargo test --release -p supervisor --test config_fuzz`.

use std::path::{Path, PathBuf};

use plant_sim::dynamics::Dynamics;
use proptest::prelude::*;
use supervisor::config;

fn configs() -> Vec<(PathBuf, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().join("configs");
    ["paper_2dof.toml", "three_dof.toml", "six_dof.toml", "seven_dof_assembly.toml"]
        .iter()
        .map(|f| (root.join(f), std::fs::read_to_string(root.join(f)).unwrap()))
        .collect()
}

fn hostile_value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("0".to_string()),
        Just("0.0".to_string()),
        Just("-0.0".to_string()),
        Just("-1".to_string()),
        Just("1e308".to_string()),
        Just("1e-308".to_string()),
        Just("\"text\"".to_string()),
        Just("[]".to_string()),
        Just("{}".to_string()),
        Just("true".to_string()),
        (-1e4f64..1e4).prop_map(|v| format!("{v:?}")),
        (-1e-2f64..1e-2).prop_map(|v| format!("{v:e}")),
        (0u64..1_000_000).prop_map(|v| v.to_string()),
    ]
}

#[path = "../../tests/common/fuzz_support.rs"]
mod fuzz_support;
use fuzz_support::{LineMutation, apply_line, line_mutation};

#[derive(Debug, Clone)]
enum Mutation {
    /// Replace the k-th number token.
    Number(usize, String),
    /// A line-level mutation.
    Line(LineMutation),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        5 => (any::<usize>(), hostile_value()).prop_map(|(k, v)| Mutation::Number(k, v)),
        5 => line_mutation().prop_map(Mutation::Line),
    ]
}

/// Byte ranges of number tokens (outside comments).
fn number_tokens(text: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let code = line.split('#').next().unwrap_or("");
        let b = code.as_bytes();
        let mut i = 0;
        while i < b.len() {
            let starts = (b[i].is_ascii_digit() || b[i] == b'-')
                && (i == 0 || matches!(b[i - 1], b' ' | b'[' | b'=' | b','))
                && b[i..].iter().take(2).any(|c| c.is_ascii_digit());
            if starts {
                let mut j = i + 1;
                while j < b.len() && (b[j].is_ascii_alphanumeric() || matches!(b[j], b'.' | b'-' | b'+' | b'_')) {
                    j += 1;
                }
                out.push((offset + i, offset + j));
                i = j;
            } else {
                i += 1;
            }
        }
        offset += line.len();
    }
    out
}

fn apply(text: &str, m: &Mutation) -> String {
    match m {
        Mutation::Number(k, v) => {
            let tokens = number_tokens(text);
            if tokens.is_empty() {
                return text.to_string();
            }
            let (a, b) = tokens[k % tokens.len()];
            format!("{}{v}{}", &text[..a], &text[b..])
        }
        Mutation::Line(l) => apply_line(text, l),
    }
}

fn non_finite_paths(v: &serde_json::Value, path: &str, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Null => out.push(path.to_string()),
        serde_json::Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| non_finite_paths(x, &format!("{path}[{i}]"), out)),
        serde_json::Value::Object(o) => o.iter().for_each(|(k, x)| non_finite_paths(x, &format!("{path}.{k}"), out)),
        _ => {}
    }
}

fn assert_physical(text: &str, path: &Path) -> Result<(), TestCaseError> {
    let Ok(loaded) = config::load_str(text, path) else { return Ok(()) };
    let fail = |m: String| Err(TestCaseError::fail(format!("accepted: {m}\n{text}")));
    if let Err(e) = loaded.plant.model.check_physical() {
        return fail(e.to_string());
    }
    // serde_json writes non-finite floats as null: the plant spec has no optional fields, and
    // only joint limits may be infinite (unlimited).
    let mut bad = Vec::new();
    non_finite_paths(&serde_json::to_value(&loaded.plant).unwrap(), "plant", &mut bad);
    bad.retain(|p| !p.contains(".limits."));
    if !bad.is_empty() {
        return fail(format!("non-finite values at {bad:?}"));
    }
    if !(loaded.config.run.duration_s > 0.0 && loaded.plant.control_period_s > 0.0) {
        return fail("non-positive duration or period".into());
    }
    for (i, j) in loaded.plant.joints.iter().enumerate() {
        let f = &j.friction;
        let values =
            [f.viscous_nm_s_per_rad, f.coulomb_nm, f.stribeck_nm, f.stribeck_shape_s2_per_rad2, j.torque_sensor.cutoff_hz];
        if values.iter().any(|v| *v < 0.0) || j.motor_torque_limit_nm <= 0.0 {
            return fail(format!("joint {i}: negative friction/sensor parameter or limit"));
        }
    }
    for (i, j) in loaded.joints.iter().enumerate() {
        if let Err(mrm_protocol::InvalidParameter { key: k, message: m }) = j.params.validate() {
            return fail(format!("joint {i}: controller {k}: {m}"));
        }
    }
    let n = loaded.plant.model.dof();
    let q0 = loaded.plant.initial_q_rad.clone();
    let mut dynamics = Dynamics::new(loaded.plant.model.clone());
    let m = dynamics.mass_matrix(&q0[..n]).clone();
    prop_assert!(m.iter().all(|x| x.is_finite()) && m.clone().cholesky().is_some(), "mass matrix {m}\n{text}");
    Ok(())
}

proptest! {
    #![proptest_config(fuzz_support::config())]

    #[test]
    fn mutated_configs_never_panic_and_accepted_ones_are_physical(
        which in 0usize..4,
        mutations in prop::collection::vec(mutation(), 1..4),
    ) {
        let (path, base) = &configs()[which];
        let mut text = base.clone();
        for m in &mutations {
            text = apply(&text, m);
        }
        assert_physical(&text, path)?;
    }

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,300}") {
        let path = Path::new("fuzz.toml");
        let _ = config::load_str(&text, path);
    }
}

#[test]
fn the_shipped_configs_pass_the_same_checks() {
    for (path, text) in configs() {
        assert_physical(&text, &path).unwrap();
    }
}
