//! The program as the supervisor sees it before a run: its declaration, and its refusals.

use std::process::Command;

fn rust_pd() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rust_pd"));
    c.env_remove(mrm_protocol::module::SPEC_ENV);
    c
}

#[test]
fn declares_its_two_terms_and_this_protocol_build() {
    let out = rust_pd()
        .env(mrm_protocol::module::DECLARE_ENV, "1")
        .env(mrm_protocol::module::PARAMS_ENV, r#"{"kp": 2.0, "kd": 0.08}"#)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let d: mrm_protocol::module::ModuleDeclaration = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(d.protocol_fingerprint, format!("{:016x}", mrm_protocol::PROTOCOL_FINGERPRINT));
    let names: Vec<&str> = d.terms.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["e", "e_dot"]);
}

#[test]
fn refuses_a_missing_gain_by_name() {
    let out = rust_pd()
        .env(mrm_protocol::module::DECLARE_ENV, "1")
        .env(mrm_protocol::module::PARAMS_ENV, r#"{"kp": 2.0}"#)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("kd: a number is required"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn started_by_hand_it_says_how_to_run_it() {
    let out = rust_pd().env_remove(mrm_protocol::module::DECLARE_ENV).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("mrm run"), "{}", String::from_utf8_lossy(&out.stderr));
}
