//! Property-based fuzzing of the URDF loader: mutated versions of the shipped URDFs (numbers
//! replaced by hostile tokens, lines deleted or duplicated, attributes dropped, text truncated)
//! and arbitrary bytes. The loader never panics, and whatever it accepts is physical: every
//! link's mass properties valid, rigid finite placements, and a symmetric positive-definite,
//! finite mass matrix at random configurations.
//!
//! The CI run is bounded (256 cases per property, ~1 s). Longer:
//! `PROPTEST_CASES=100000 cargo test --release -p plant-sim --test urdf_fuzz`.

use std::path::Path;

use plant_sim::dynamics::Dynamics;
use plant_sim::model::urdf::parse_urdf;
use proptest::prelude::*;

const URDFS: [&str; 3] = [
    include_str!("../../configs/robots/paper_2dof.urdf"),
    include_str!("../../configs/robots/three_dof_mixed.urdf"),
    include_str!("../../configs/robots/six_dof_modular.urdf"),
];

/// Tokens a hand-written URDF from the internet may hold where a number belongs.
fn hostile_number() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("".to_string()),
        Just("1e400".to_string()),
        Just("-0".to_string()),
        Just("0x10".to_string()),
        Just("1,5".to_string()),
        Just("1.5kg".to_string()),
        Just("1 2".to_string()),
        Just("1 2 3 4".to_string()),
        (-1e3f64..1e3).prop_map(|v| format!("{v}")),
        (-1e-3f64..1e-3).prop_map(|v| format!("{v:e}")),
        any::<f64>().prop_map(|v| format!("{v}")),
        "[ -~]{0,12}",
    ]
}

#[path = "../../tests/common/fuzz_support.rs"]
mod fuzz_support;
use fuzz_support::{LineMutation, apply_line, line_mutation};

#[derive(Debug, Clone)]
enum Mutation {
    /// Replace the k-th quoted attribute value.
    Value(usize, String),
    /// A line-level mutation.
    Line(LineMutation),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), hostile_number()).prop_map(|(k, v)| Mutation::Value(k, v)),
        5 => line_mutation().prop_map(Mutation::Line),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    match m {
        Mutation::Value(k, v) => {
            let quotes: Vec<usize> = text.match_indices('"').map(|(i, _)| i).collect();
            let pairs = quotes.len() / 2;
            if pairs == 0 {
                return text.to_string();
            }
            let p = k % pairs;
            let (a, b) = (quotes[2 * p], quotes[2 * p + 1]);
            format!("{}\"{}\"{}", &text[..a], v.replace('"', ""), &text[b + 1..])
        }
        Mutation::Line(l) => apply_line(text, l),
    }
}

/// Whatever the loader accepts must be a physical robot.
fn assert_physical(text: &str, q_seed: &[f64]) -> Result<(), TestCaseError> {
    let Ok(model) = parse_urdf(text, Path::new("fuzz.urdf")) else { return Ok(()) };
    if let Err(e) = model.check_physical() {
        return Err(TestCaseError::fail(format!("accepted a non-physical model: {e}\n{text}")));
    }
    let n = model.dof();
    if n == 0 {
        return Ok(());
    }
    let mut dynamics = Dynamics::new(model);
    let q: Vec<f64> = (0..n).map(|i| q_seed[i % q_seed.len()]).collect();
    let m = dynamics.mass_matrix(&q).clone();
    prop_assert!(m.iter().all(|x| x.is_finite()), "non-finite mass matrix {m}");
    prop_assert!((&m - m.transpose()).abs().max() <= 1e-9 * m.abs().max().max(1e-300), "asymmetric {m}");
    prop_assert!(m.clone().cholesky().is_some(), "mass matrix not positive definite: {m}\n{text}");
    let g = dynamics.gravity(&q);
    prop_assert!(g.iter().all(|x| x.is_finite()));
    Ok(())
}

proptest! {
    #![proptest_config(fuzz_support::config())]

    #[test]
    fn mutated_urdfs_never_panic_and_accepted_ones_are_physical(
        which in 0usize..URDFS.len(),
        mutations in prop::collection::vec(mutation(), 1..4),
        q in prop::collection::vec(-3.2f64..3.2, 1..7),
    ) {
        let mut text = URDFS[which].to_string();
        for m in &mutations {
            text = apply(&text, m);
        }
        assert_physical(&text, &q)?;
    }

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
        let _ = parse_urdf(&text, Path::new("fuzz.urdf"));
        let wrapped = format!("<?xml version=\"1.0\"?><robot name=\"r\">{text}</robot>");
        assert_physical(&wrapped, &[0.3])?;
    }
}

/// The unmutated URDFs load and pass the same checks (the fuzz starts from valid input).
#[test]
fn the_shipped_urdfs_are_physical() {
    for text in URDFS {
        let model = parse_urdf(text, Path::new("shipped.urdf")).unwrap();
        model.check_physical().unwrap();
    }
}
