//! How a joint-module program (a user's controller, `[joint.controller] command = [...]`) and
//! the supervisor meet before and at the start of a run.
//!
//! - **Declaration.** With [`DECLARE_ENV`] set to `1` and [`PARAMS_ENV`] holding the joint's
//!   `params` table as JSON, the program prints one [`ModuleDeclaration`] as a JSON line on
//!   standard output and exits 0, without opening any service. The supervisor does this when
//!   it loads the configuration (`mrm validate` too): it learns the terms the module logs, and
//!   refuses a program of another protocol build before anything runs.
//! - **Run.** The supervisor starts the program with [`SPEC_ENV`] naming the joint's spec file
//!   (`spec/joint_<i>.json`, the same spec a built-in module gets) and `MRM_PARENT_PID`; the
//!   program opens its joint's services and answers measurements until shutdown, exactly as the
//!   built-in `joint-agent` does (docs/protocol.md).

use serde::{Deserialize, Serialize};

use crate::record::TermDeclaration;

/// Set to `1`: print the [`ModuleDeclaration`] and exit.
pub const DECLARE_ENV: &str = "MRM_AGENT_DECLARE";
/// The joint's `[joint.controller] params` table, as JSON (`{}` when the config has none).
pub const PARAMS_ENV: &str = "MRM_AGENT_PARAMS";
/// The path of the joint's spec file in the run directory.
pub const SPEC_ENV: &str = "MRM_AGENT_SPEC";

/// What a joint-module program declares about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModuleDeclaration {
    /// The [`crate::PROTOCOL_FINGERPRINT`] it was built against, 16 hex digits.
    pub protocol_fingerprint: String,
    /// The terms its controller logs every tick, in order.
    pub terms: Vec<TermDeclaration>,
    /// What it is (`"mrm_agent 0.1.0 (Python 3.12.3)"`, `"rust_pd 0.1.0"`), for messages.
    #[serde(default)]
    pub build: String,
    /// Its checkpoint holds the controller's whole state: a restored controller steps exactly
    /// as the checkpointed one would have (a hot standby twin needs it). Absent: no.
    #[serde(default)]
    pub checkpoint: bool,
}

impl ModuleDeclaration {
    /// This build's fingerprint as a declaration writes it.
    pub fn this_fingerprint() -> String {
        format!("{:016x}", crate::PROTOCOL_FINGERPRINT)
    }
}
