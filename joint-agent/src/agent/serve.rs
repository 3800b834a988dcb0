//! [`serve`]: a program whose `main` is one call becomes a joint module of an mrm run.
//!
//! ```no_run
//! use joint_agent::interface::{Controller, LocalInput};
//! use mrm_protocol::record::TermDeclaration;
//!
//! struct Pd { kp: f64, kd: f64 }
//!
//! impl Controller for Pd {
//!     fn terms(&self) -> Vec<TermDeclaration> {
//!         vec![TermDeclaration::instantaneous("e")]
//!     }
//!     fn step(&mut self, x: &LocalInput, terms: &mut [f64]) -> f64 {
//!         let e = x.encoder_position_rad - x.reference.position_rad;
//!         terms[0] = e;
//!         -self.kp * e - self.kd * (x.velocity_rad_s - x.reference.velocity_rad_s)
//!     }
//! }
//!
//! fn main() -> std::process::ExitCode {
//!     joint_agent::agent::serve(|params| -> Result<Pd, String> {
//!         let get = |k: &str| params.get(k).and_then(|v| v.as_f64()).ok_or(format!("params.{k}: a number is required"));
//!         Ok(Pd { kp: get("kp")?, kd: get("kd")? })
//!     })
//! }
//! ```
//!
//! The configuration names the program (`[joint.controller] command = ["path/to/program"]`)
//! and its `params` table; `make` receives that table as JSON. The program never needs
//! arguments: everything comes through the environment (`mrm_protocol::module`).

use std::fmt::Display;
use std::process::ExitCode;

use mrm_protocol::module::{DECLARE_ENV, ModuleDeclaration, PARAMS_ENV, SPEC_ENV};

use super::AgentCore;
use super::process::{read_spec, run_process};
use crate::interface::Controller;

/// Runs this program as a joint module: declares its terms when the supervisor asks
/// ([`DECLARE_ENV`]), otherwise reads the joint's spec ([`SPEC_ENV`]), builds the controller
/// with `make(params)` and answers the joint's measurements until shutdown. Returns the
/// process's exit code: 0 after a shutdown, 1 when the run's services cannot be joined, 2 for a
/// bad spec, bad parameters (`make`'s error is printed) or a spec of another protocol build.
pub fn serve<C, E, F>(make: F) -> ExitCode
where
    C: Controller,
    E: Display,
    F: FnOnce(&serde_json::Value) -> Result<C, E>,
{
    let build = format!("{} (mrm-protocol {})", std::env::args().next().unwrap_or_default(), env!("CARGO_PKG_VERSION"));
    if std::env::var(DECLARE_ENV).is_ok_and(|v| v == "1") {
        let params = match std::env::var(PARAMS_ENV) {
            Ok(text) => match serde_json::from_str(&text) {
                Ok(v) => v,
                Err(e) => {
                    eprintln!("error: {PARAMS_ENV} is not JSON: {e}");
                    return ExitCode::from(2);
                }
            },
            Err(_) => serde_json::Value::Object(Default::default()),
        };
        let controller = match make(&params) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("error: params: {e}");
                return ExitCode::from(2);
            }
        };
        let declaration = ModuleDeclaration {
            protocol_fingerprint: ModuleDeclaration::this_fingerprint(),
            terms: controller.terms(),
            build,
            checkpoint: controller.checkpoint_is_complete(),
        };
        println!("{}", serde_json::to_string(&declaration).expect("a declaration serializes"));
        return ExitCode::SUCCESS;
    }
    let Some(spec_path) = std::env::var_os(SPEC_ENV) else {
        eprintln!(
            "error: this program is a joint module of an mrm run: name it in a configuration \
             (`[joint.controller] command = [...]`) and start the run with `mrm run` ({SPEC_ENV} is not set)"
        );
        return ExitCode::from(2);
    };
    let spec = match read_spec(std::path::Path::new(&spec_path)) {
        Ok(s) => s,
        Err(code) => return code,
    };
    if !spec.protocol_fingerprint.is_empty() && spec.protocol_fingerprint != ModuleDeclaration::this_fingerprint() {
        eprintln!(
            "error: this module was built against protocol {} and the run's supervisor speaks {}: rebuild it against the same mrm sources",
            ModuleDeclaration::this_fingerprint(),
            spec.protocol_fingerprint
        );
        return ExitCode::from(2);
    }
    if let Some(pid) = std::env::var("MRM_PARENT_PID").ok().and_then(|p| p.parse().ok()) {
        mrm_protocol::wait::die_with_parent(Some(pid));
    }
    mrm_protocol::logging::init();
    let controller = match make(&spec.controller_params) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: joint {}: params: {e}", spec.joint);
            return ExitCode::from(2);
        }
    };
    run_process(&spec, &mut AgentCore::with_controller(&spec, controller))
}
