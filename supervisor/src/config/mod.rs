//! The run configuration: one TOML file describes the robot, its modules, each joint's
//! controller and reference, the environment, and the run. `docs/config.md` lists every key.
//!
//! Loading is strict: unknown keys, wrong types, missing keys and non-physical values are
//! refused with the file, line, column and key path (and a "did you mean" hint for close
//! misspellings); nothing is started before the whole file is valid.

pub mod error;
pub mod faults;
pub mod locate;
mod resolve;
pub mod schema;
pub mod set;

use std::path::{Path, PathBuf};

use joint_agent::{ControllerParams, Reference, Variant};
use plant_sim::PlantSpec;
use plant_sim::model::RobotModel;

pub use error::{ConfigError, Invalid};
pub use faults::{FaultConfig, JointRef, RestartConfig, parse_fault_spec};
use mrm_protocol::faults::FaultPlan;
pub use resolve::{allow_list_command, declared_as, resolve, valid_host_name};
pub use schema::*;

pub use mrm_protocol::RunMode as Mode;

/// One joint's resolved controller setup.
#[derive(Clone, Debug, PartialEq)]
pub struct JointSetup {
    /// Joint name.
    pub name: String,
    /// Resolved parameters (profile + overrides).
    pub params: ControllerParams,
    /// Variant.
    pub variant: Variant,
    /// Reference.
    pub reference: Reference,
    /// The joint-module program that runs instead of the built-in controller
    /// (`[joint.controller] command`).
    pub program: Option<ModuleProgram>,
    /// A hot standby twin runs beside this joint's module (`standby = "hot"`).
    pub standby: bool,
}

/// A joint-module program, resolved and declared.
#[derive(Clone, Debug, PartialEq)]
pub struct ModuleProgram {
    /// The program (absolute) and its arguments (files resolved against the config's directory).
    pub argv: Vec<String>,
    /// Its `params` table.
    pub params: serde_json::Value,
    /// What it declared: its terms and protocol build (for a host's entry: what the
    /// configuration lists, which the host checks).
    pub declaration: mrm_protocol::module::ModuleDeclaration,
    /// On a remote host: the entry of its allow list (`argv` is then empty).
    pub host_entry: Option<String>,
}

impl JointSetup {
    /// The terms this joint's module logs.
    pub fn terms(&self) -> Vec<mrm_protocol::record::TermDeclaration> {
        match &self.program {
            Some(p) => p.declaration.terms.clone(),
            None => joint_agent::JointController::term_declarations(),
        }
    }
}

/// A validated configuration with everything derived from it.
#[derive(Clone, Debug)]
pub struct Loaded {
    /// The file.
    pub path: PathBuf,
    /// Its text.
    pub text: String,
    /// The parsed configuration.
    pub config: Config,
    /// The plant's complete specification.
    pub plant: PlantSpec,
    /// Per joint.
    pub joints: Vec<JointSetup>,
    /// Planned faults (resolved to ticks) and restart policies.
    pub faults: FaultPlan,
}

impl Loaded {
    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        &self.plant.model
    }
}

/// Parses a configuration without the semantic checks (types, unknown keys, missing keys).
pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
    let de = toml::Deserializer::parse(text).map_err(|e| {
        let hint = None;
        ConfigError::invalid(path, text, e.span(), "", format!("TOML syntax error: {}", e.message()), hint)
    })?;
    serde_path_to_error::deserialize::<_, Config>(de).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        let message = inner.message().to_string();
        let hint = error::hint_from_serde_message(&message);
        let key = if key == "." { String::new() } else { key };
        ConfigError::invalid(path, text, inner.span(), &key, message, hint)
    })
}

/// The most joints a configuration may have (the plant's status carries one bit per joint).
pub const MAX_JOINTS: usize = 64;

/// Reads, parses and fully validates a configuration file.
pub fn load(path: &Path) -> Result<Loaded, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { file: path.to_path_buf(), source })?;
    load_str(&text, path)
}

/// As [`load`], from text (`path` resolves relative URDF paths and names the file in errors).
pub fn load_str(text: &str, path: &Path) -> Result<Loaded, ConfigError> {
    let config = parse(text, path)?;
    resolve(config, text, path)
}

/// The JSON Schema of the configuration file (for editors).
pub fn json_schema() -> serde_json::Value {
    serde_json::to_value(schemars::schema_for!(Config)).expect("schema serialises")
}
