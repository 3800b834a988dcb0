//! The run configuration: one TOML file describes the robot, its modules, each joint's
//! controller and reference, the environment, and the run. `docs/config.md` lists every key.
//!
//! Loading is strict: unknown keys, wrong types, missing keys and non-physical values are
//! refused with the file, line, column and key path (and a "did you mean" hint for close
//! misspellings); nothing is started before the whole file is valid.

pub mod error;
pub mod faults;
pub mod locate;
pub mod schema;
pub mod set;

use mrm_protocol::InvalidParameter;
use std::path::{Path, PathBuf};

use joint_agent::{ControllerParams, Reference, Variant};
use plant_sim::model::assembly::{ModuleInstance, ModuleType, assemble};
use plant_sim::model::{RobotModel, Vec3};
use plant_sim::{JointPhysics, Plant, PlantSpec};

pub use error::{ConfigError, Invalid};
pub use faults::{FaultConfig, JointRef, RestartConfig, parse_fault_spec};
use mrm_protocol::faults::{FaultKind, FaultPlan, FaultSpec, RestartSpec};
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

fn finite_positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// The semantic checks and the derivation of the plant and controller setups.
pub fn resolve(config: Config, text: &str, path: &Path) -> Result<Loaded, ConfigError> {
    let at = |key: &str, message: String| ConfigError::at_key(path, text, key, message);
    let hinted = |key: &str, message: String, hint: Option<String>| {
        ConfigError::invalid(path, text, locate::span_of_key(text, key), key, message, hint)
    };

    // [run], [plant]
    if !finite_positive(config.run.duration_s) {
        return Err(at("run.duration_s", format!("must be a finite number > 0, got {}", config.run.duration_s)));
    }
    if !finite_positive(config.run.control_rate_hz) || config.run.control_rate_hz > 100_000.0 {
        return Err(at("run.control_rate_hz", format!("must be in (0, 100000] Hz, got {}", config.run.control_rate_hz)));
    }
    if let Some(substeps) = config.plant.substeps
        && (substeps == 0 || substeps > 10_000)
    {
        return Err(at("plant.substeps", format!("must be in [1, 10000], got {substeps}")));
    }
    if config.plant.gravity_m_s2.iter().any(|g| !g.is_finite()) {
        return Err(at("plant.gravity_m_s2", "must be finite".into()));
    }
    if config.joints.is_empty() {
        return Err(at("joint", "at least one [[joint]] is needed".into()));
    }
    if config.joints.len() > MAX_JOINTS {
        return Err(at("joint", format!("{} joints: at most {MAX_JOINTS} are supported", config.joints.len())));
    }
    let rt = &config.runtime;
    if !(rt.startup_timeout_s.is_finite() && rt.startup_timeout_s > 0.0) {
        return Err(at("runtime.startup_timeout_s", format!("must be > 0, got {}", rt.startup_timeout_s)));
    }
    if rt.watchdog_ms == 0 {
        return Err(at("runtime.watchdog_ms", "must be > 0".into()));
    }
    check_hosts(&config, path, &at)?;
    if !(rt.reject_above_limit_factor.is_finite() && rt.reject_above_limit_factor >= 1.0) {
        return Err(at("runtime.reject_above_limit_factor", format!("must be >= 1, got {}", rt.reject_above_limit_factor)));
    }
    if !(rt.latency_interval_s.is_finite() && rt.latency_interval_s >= 0.0) {
        return Err(at("runtime.latency_interval_s", format!("must be >= 0 (0: no intervals), got {}", rt.latency_interval_s)));
    }
    let levels = mrm_protocol::record::RecordConfig::ZSTD_LEVELS;
    if !levels.contains(&config.record.zstd_level) {
        return Err(at(
            "record.zstd_level",
            format!("must be in [{}, {}], got {}", levels.start(), levels.end(), config.record.zstd_level),
        ));
    }
    if let Some(p) = rt.rt.fifo_priority
        && !(1..=99).contains(&p)
    {
        return Err(at("runtime.rt.fifo_priority", format!("must be in [1, 99], got {p}")));
    }
    let cpus = mrm_protocol::rt::online_cpus();
    for (key, list) in [("runtime.rt.plant_cpus", &rt.rt.plant_cpus), ("runtime.rt.agent_cpus", &rt.rt.agent_cpus)] {
        if let Some(c) = list.iter().find(|c| **c >= cpus) {
            return Err(at(key, format!("CPU {c} does not exist: this machine has CPUs 0..{}", cpus - 1)));
        }
    }
    if !(rt.fallback.brake_gain_nm_s_per_rad.is_finite() && rt.fallback.brake_gain_nm_s_per_rad >= 0.0) {
        return Err(at(
            "runtime.fallback.brake_gain_nm_s_per_rad",
            format!("must be >= 0, got {}", rt.fallback.brake_gain_nm_s_per_rad),
        ));
    }

    // Catalogue checks (before the geometry so that errors point at the catalogue entry).
    for (name, m) in &config.modules {
        let key = |k: &str| format!("modules.{name}.{k}");
        for (k, v) in [
            ("rotor_inertia_kgm2", m.rotor_inertia_kgm2),
            ("gear_ratio", m.gear_ratio),
            ("motor_torque_limit_nm", m.motor_torque_limit_nm),
        ] {
            if !finite_positive(v) {
                return Err(at(&key(k), format!("must be a finite number > 0, got {v}")));
            }
        }
        for (k, v) in [("continuous_torque_nm", m.continuous_torque_nm), ("max_velocity_rad_s", m.max_velocity_rad_s)] {
            if let Some(v) = v
                && !finite_positive(v)
            {
                return Err(at(&key(k), format!("must be a finite number > 0, got {v}")));
            }
        }
        m.friction.validate().map_err(|InvalidParameter { key: k, message: msg }| at(&key(&format!("friction.{k}")), msg))?;
        m.torque_sensor
            .validate()
            .map_err(|InvalidParameter { key: k, message: msg }| at(&key(&format!("torque_sensor.{k}")), msg))?;
    }
    let module_of = |i: usize, j: &JointConfig| -> Result<&ModuleType, ConfigError> {
        config.modules.get(&j.module).ok_or_else(|| {
            let names: Vec<&str> = config.modules.keys().map(String::as_str).collect();
            hinted(
                &format!("joint[{i}].module"),
                format!(
                    "no module type `{}` in [modules] (defined: {})",
                    j.module,
                    if names.is_empty() { "none".into() } else { names.join(", ") }
                ),
                error::did_you_mean(&j.module, names.iter().copied()),
            )
        })
    };

    // Geometry.
    let gravity = Vec3::from(config.plant.gravity_m_s2);
    let robot_name = config.robot.name.clone().unwrap_or_else(|| config.name.clone());
    let model = match (&config.robot.urdf, &config.robot.assembly) {
        (Some(_), Some(_)) => return Err(at("robot", "give either `urdf` or `[robot.assembly]`, not both".into())),
        (None, None) => return Err(at("robot", "needs `urdf = \"FILE\"` or a `[robot.assembly]` table".into())),
        (Some(urdf), None) => {
            let file = path.parent().unwrap_or(Path::new(".")).join(urdf);
            let options = plant_sim::model::urdf::UrdfOptions { locked_joints: config.robot.locked_joints.clone() };
            let mut model = plant_sim::model::urdf::load_urdf_with(&file, &options).map_err(|source| match source {
                plant_sim::model::urdf::UrdfError::UnknownLockedJoint { joint, joints, .. } => {
                    let key = format!("robot.locked_joints.{joint}");
                    hinted(
                        &key,
                        format!("{urdf} has no joint `{joint}` (joints: {})", joints.join(", ")),
                        error::did_you_mean(&joint, joints.iter().map(String::as_str)),
                    )
                }
                source => ConfigError::Urdf { config: path.to_path_buf(), key: "robot.urdf".into(), source },
            })?;
            if model.dof() != config.joints.len() {
                let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
                return Err(at(
                    "joint",
                    format!(
                        "{} [[joint]] entries, but {} has {} moving joints ({})",
                        config.joints.len(),
                        urdf,
                        model.dof(),
                        names.join(", ")
                    ),
                ));
            }
            for (i, j) in config.joints.iter().enumerate() {
                if let Some(name) = &j.name
                    && *name != model.joints[i].name
                {
                    return Err(at(
                        &format!("joint[{i}].name"),
                        format!("`{name}` does not match moving joint {i} of the URDF, `{}`", model.joints[i].name),
                    ));
                }
                if j.link.is_some() || j.mount_rpy_rad.is_some() {
                    return Err(at(
                        &format!("joint[{i}]"),
                        "`link` and `mount_rpy_rad` are for assemblies; the URDF gives the geometry".into(),
                    ));
                }
                let m = module_of(i, j)?;
                model.joints[i].rotor = plant_sim::model::Rotor { inertia_kgm2: m.rotor_inertia_kgm2, gear_ratio: m.gear_ratio };
            }
            model.name = robot_name;
            model.gravity = gravity;
            model.rotor_model = config.plant.rotor_model;
            model
        }
        (None, Some(asm)) => {
            if !config.robot.locked_joints.is_empty() {
                return Err(at("robot.locked_joints", "locks joints of a URDF; an assembly has only the joints it lists".into()));
            }
            let mut instances = Vec::with_capacity(config.joints.len());
            let mut seen = std::collections::HashSet::new();
            for (i, j) in config.joints.iter().enumerate() {
                let name = j.name.clone().ok_or_else(|| at(&format!("joint[{i}]"), "assembly joints need a `name`".into()))?;
                if !seen.insert(name.clone()) {
                    return Err(at(&format!("joint[{i}].name"), format!("a joint named `{name}` already exists")));
                }
                let module = module_of(i, j)?;
                let link_name = j
                    .link
                    .as_ref()
                    .ok_or_else(|| at(&format!("joint[{i}]"), "assembly joints need a `link` (a key of [links])".into()))?;
                let link = config.links.get(link_name).ok_or_else(|| {
                    let names: Vec<&str> = config.links.keys().map(String::as_str).collect();
                    hinted(
                        &format!("joint[{i}].link"),
                        format!("no link type `{link_name}` in [links]"),
                        error::did_you_mean(link_name, names.iter().copied()),
                    )
                })?;
                instances.push(ModuleInstance { name, module, link, mount_rpy_rad: j.mount_rpy_rad.unwrap_or([0.0; 3]) });
            }
            assemble(&robot_name, &asm.base, &instances, gravity, config.plant.rotor_model).map_err(|e| {
                let j = &config.joints[e.index];
                let key = if let Some(k) = e.key.strip_prefix("module.") {
                    format!("modules.{}.{k}", j.module)
                } else if let Some(k) = e.key.strip_prefix("link.") {
                    format!("links.{}.{k}", j.link.as_deref().unwrap_or("?"))
                } else {
                    format!("joint[{}].{}", e.index, e.key)
                };
                at(&key, e.message)
            })?
        }
    };
    let n = model.dof();

    // Per joint: reference and controller.
    let mut joints = Vec::with_capacity(n);
    for (i, j) in config.joints.iter().enumerate() {
        j.reference
            .validate()
            .map_err(|InvalidParameter { key: k, message: msg }| at(&format!("joint[{i}].reference.{k}"), msg))?;
        let limits = model.joints[i].limits;
        let (lo, hi) = j.reference.position_range();
        if lo < limits.lower_rad - 1e-9 || hi > limits.upper_rad + 1e-9 {
            return Err(at(
                &format!("joint[{i}].reference"),
                format!(
                    "joint '{}': the reference spans [{lo:.4}, {hi:.4}] rad, outside the joint's position limits [{:.4}, {:.4}] rad",
                    model.joints[i].name, limits.lower_rad, limits.upper_rad
                ),
            ));
        }
        let rotor = model.joints[i].rotor;
        let module = joint_agent::ModuleRating {
            rotor_inertia_kgm2: rotor.inertia_kgm2,
            gear_ratio: rotor.gear_ratio,
            motor_torque_limit_nm: config.modules[&j.module].motor_torque_limit_nm,
        };
        let mut params = ControllerParams::for_module(j.controller.profile, module);
        j.controller.apply_overrides(&mut params);
        params.validate().map_err(|InvalidParameter { key: k, message: msg }| at(&format!("joint[{i}].controller.{k}"), msg))?;
        joints.push(JointSetup {
            name: model.joints[i].name.clone(),
            params,
            variant: j.controller.variant,
            reference: j.reference,
        });
    }

    // Environment.
    for (c, p) in config.collisions.iter().enumerate() {
        p.validate().map_err(|InvalidParameter { key: k, message: msg }| at(&format!("collision[{c}].{k}"), msg))?;
        if p.start_s >= config.run.duration_s {
            return Err(at(
                &format!("collision[{c}].start_s"),
                format!(
                    "starts at {} s, at or after the end of the run (run.duration_s = {} s)",
                    p.start_s, config.run.duration_s
                ),
            ));
        }
        if model.joint_index(&p.link).is_none() {
            let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
            return Err(hinted(
                &format!("collision[{c}].link"),
                format!("no joint named `{}` (joints: {})", p.link, names.join(", ")),
                error::did_you_mean(&p.link, names.iter().copied()),
            ));
        }
    }

    // Initial state: the references at t = 0 unless given.
    let initial_q = match &config.plant.initial_q_rad {
        Some(q) if q.len() != n => return Err(at("plant.initial_q_rad", format!("has {} entries for {n} joints", q.len()))),
        Some(q) => {
            if let Some((k, v)) = q.iter().enumerate().find(|(k, v)| {
                let l = model.joints[*k].limits;
                **v < l.lower_rad - 1e-9 || **v > l.upper_rad + 1e-9
            }) {
                let l = model.joints[k].limits;
                return Err(at(
                    "plant.initial_q_rad",
                    format!(
                        "entry {k} ({v} rad) is outside joint '{}''s position limits [{}, {}] rad",
                        model.joints[k].name, l.lower_rad, l.upper_rad
                    ),
                ));
            }
            q.clone()
        }
        None => joints.iter().map(|j| j.reference.sample(0.0).position_rad).collect(),
    };
    let initial_qd = match &config.plant.initial_qd_rad_s {
        Some(v) if v.len() != n => return Err(at("plant.initial_qd_rad_s", format!("has {} entries for {n} joints", v.len()))),
        Some(v) => v.clone(),
        None => joints.iter().map(|j| j.reference.sample(0.0).velocity_rad_s).collect(),
    };

    let physics: Vec<JointPhysics> = config
        .joints
        .iter()
        .map(|j| {
            let m = &config.modules[&j.module];
            JointPhysics {
                friction: m.friction,
                torque_sensor: m.torque_sensor,
                encoder: m.encoder,
                motor_torque_limit_nm: m.motor_torque_limit_nm,
            }
        })
        .collect();
    let plant = PlantSpec {
        model,
        joints: physics,
        collisions: config.collisions.clone(),
        obstacles: config.obstacles.clone(),
        control_period_s: 1.0 / config.run.control_rate_hz,
        integrator: config.plant.integrator,
        substeps: config.plant.steps_per_period(),
        tolerance: config.plant.tolerance,
        initial_q_rad: initial_q,
        initial_qd_rad_s: initial_qd,
        seed: config.run.seed,
    };
    // The plant's own checks (integrator stiffness, gravity load vs limits, obstacle probes).
    Plant::new(&plant).map_err(|e| {
        let key = remap_plant_key(&e.key, &config);
        at(&key, e.message)
    })?;
    let faults = resolve_faults(&config, &plant.model, text, path)?;
    Ok(Loaded { path: path.to_path_buf(), text: text.to_string(), config, plant, joints, faults })
}

fn check_restart(r: &RestartConfig, key: &str, at: &dyn Fn(&str, String) -> ConfigError) -> Result<RestartSpec, ConfigError> {
    if !(r.window_s.is_finite() && r.window_s > 0.0) {
        return Err(at(&format!("{key}.window_s"), format!("must be > 0, got {}", r.window_s)));
    }
    if !(r.delay_s.is_finite() && r.delay_s >= 0.0) {
        return Err(at(&format!("{key}.delay_s"), format!("must be >= 0, got {}", r.delay_s)));
    }
    if !(r.backoff.is_finite() && r.backoff >= 1.0) {
        return Err(at(&format!("{key}.backoff"), format!("must be >= 1, got {}", r.backoff)));
    }
    Ok(RestartSpec {
        policy: r.policy,
        max_restarts: r.max_restarts,
        window_s: r.window_s,
        delay_s: r.delay_s,
        backoff: r.backoff,
    })
}

/// `[[joint]] host`, `runtime.listen` and `[runtime.zenoh]`: names that can be key expressions,
/// an endpoint that looks like one, a zenoh file that exists, and a build that has zenoh.
/// Whether a listen endpoint is given is checked when the run starts (`mrm run --listen`
/// may give it).
fn check_hosts(config: &Config, path: &Path, at: &dyn Fn(&str, String) -> ConfigError) -> Result<(), ConfigError> {
    for (i, j) in config.joints.iter().enumerate() {
        let Some(host) = &j.host else { continue };
        if !cfg!(feature = "zenoh") {
            return Err(at(
                &format!("joint[{i}].host"),
                "this mrm was built without the `zenoh` feature: remote joints are not available".into(),
            ));
        }
        if !valid_host_name(host) {
            return Err(at(&format!("joint[{i}].host"), format!("`{host}`: a host name is 1 to 64 of A-Z a-z 0-9 - _ .")));
        }
    }
    if let Some(listen) = &config.runtime.listen
        && (!listen.contains('/') || listen.contains('"'))
    {
        return Err(at("runtime.listen", format!("`{listen}`: expected a zenoh endpoint such as tcp/10.0.0.1:7447")));
    }
    if let Some(file) = &config.runtime.zenoh.config {
        let full = path.parent().unwrap_or(Path::new(".")).join(file);
        if !full.is_file() {
            return Err(at("runtime.zenoh.config", format!("{} does not exist", full.display())));
        }
    }
    Ok(())
}

/// Whether `name` can name a host: 1 to 64 of `A-Z a-z 0-9 - _ .` (it becomes a zenoh key
/// expression chunk, where `*`, `$`, `#`, `?` and `/` mean something).
pub fn valid_host_name(name: &str) -> bool {
    !name.is_empty() && name.len() <= 64 && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// Resolves `[[fault]]` (and `--fault`) to ticks, checking joints, times, parameters and
/// overlaps; and the restart policy of every joint.
fn resolve_faults(config: &Config, model: &RobotModel, text: &str, path: &Path) -> Result<FaultPlan, ConfigError> {
    let at = |key: &str, message: String| ConfigError::at_key(path, text, key, message);
    let mut restart = Vec::with_capacity(config.joints.len());
    let default = check_restart(&config.supervision, "supervision", &at)?;
    for (i, j) in config.joints.iter().enumerate() {
        restart.push(match &j.restart {
            Some(r) => check_restart(r, &format!("joint[{i}].restart"), &at)?,
            None => default,
        });
    }
    let period = 1.0 / config.run.control_rate_hz;
    let duration = config.run.duration_s;
    let ticks = (duration * config.run.control_rate_hz).round() as u64;
    let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
    let mut faults = Vec::new();
    for (i, f) in config.faults.iter().enumerate() {
        let key = format!("fault[{i}]");
        // Faults from the command line are not in the file: name the spec instead.
        let err = |field: &str, message: String| match &f.origin {
            Some(o) => ConfigError::invalid(path, text, None, &format!("{o} ({field})"), message, None),
            None => at(&format!("{key}.{field}"), message),
        };
        let joint = match &f.joint {
            JointRef::Index(k) if *k < model.dof() => *k,
            JointRef::Index(k) => {
                return Err(err(
                    "joint",
                    format!(
                        "joint index {k} does not exist: this robot has joints 0..{} ({})",
                        model.dof() - 1,
                        names.join(", ")
                    ),
                ));
            }
            JointRef::Name(n) => match model.joint_index(n) {
                Some(k) => k,
                None => {
                    let hint = error::did_you_mean(n, names.iter().copied());
                    let message = format!("no joint named `{n}` (joints: {})", names.join(", "));
                    return Err(match &f.origin {
                        Some(o) => ConfigError::invalid(path, text, None, &format!("{o} (joint)"), message, hint),
                        None => ConfigError::invalid(
                            path,
                            text,
                            locate::span_of_key(text, &format!("{key}.joint")),
                            &format!("{key}.joint"),
                            message,
                            hint,
                        ),
                    });
                }
            },
        };
        let finite = |v: f64, field: &str| if v.is_finite() { Ok(v) } else { Err(err(field, format!("{v} is not finite"))) };
        let (start, end) = match (f.at_s, f.start_s, f.end_s) {
            (Some(t), None, None) => {
                let t = finite(t, "at_s")?;
                if matches!(f.kind, FaultKind::Stall | FaultKind::Delay | FaultKind::Drop) {
                    return Err(err(
                        "at_s",
                        format!("a {} fault needs a window: start_s and end_s (START..END in a spec)", f.kind),
                    ));
                }
                (t, t + period)
            }
            (None, Some(a), Some(b)) => {
                let (a, b) = (finite(a, "start_s")?, finite(b, "end_s")?);
                if f.kind == FaultKind::Kill {
                    return Err(err("start_s", "a kill is instant: give at_s (TIME in a spec), not a window".into()));
                }
                if b <= a {
                    return Err(err("end_s", format!("window {a}..{b} s is empty")));
                }
                (a, b)
            }
            (None, None, None) => return Err(err("at_s", "needs at_s, or start_s and end_s".into())),
            _ => return Err(err("at_s", "give either at_s or start_s and end_s".into())),
        };
        if start < 0.0 || start >= duration {
            return Err(err(
                if f.at_s.is_some() { "at_s" } else { "start_s" },
                format!("{start} s is outside the run (0..{duration} s)"),
            ));
        }
        if end > duration + 1e-9 {
            return Err(err("end_s", format!("{end} s is after the end of the run ({duration} s)")));
        }
        let start_tick = (start / period).round() as u64;
        let end_tick = ((end / period).round() as u64).clamp(start_tick + 1, ticks.max(start_tick + 1));
        let mut spec = FaultSpec {
            id: i,
            kind: f.kind,
            joint,
            start_tick,
            end_tick,
            delay_s: 0.0,
            jitter_s: 0.0,
            probability: 0.0,
            value: f.value.unwrap_or_default(),
        };
        match f.kind {
            FaultKind::Delay => {
                let d = f.delay_ms.ok_or_else(|| err("delay_ms", "a delay fault needs delay_ms (d=3ms in a spec)".into()))?;
                let jit = f.jitter_ms.unwrap_or(0.0);
                if !(d.is_finite() && d > 0.0) {
                    return Err(err("delay_ms", format!("must be > 0, got {d}")));
                }
                if !(jit.is_finite() && (0.0..=d).contains(&jit)) {
                    return Err(err("jitter_ms", format!("must be in [0, delay_ms = {d}], got {jit}")));
                }
                spec.delay_s = d * 1e-3;
                spec.jitter_s = jit * 1e-3;
            }
            FaultKind::Drop => {
                let p =
                    f.probability.ok_or_else(|| err("probability", "a drop fault needs probability (p=0.2 in a spec)".into()))?;
                if !(p.is_finite() && p > 0.0 && p <= 1.0) {
                    return Err(err("probability", format!("must be in (0, 1], got {p}")));
                }
                spec.probability = p;
            }
            _ => {}
        }
        for (field, present, allowed) in [
            ("delay_ms", f.delay_ms.is_some(), f.kind == FaultKind::Delay),
            ("jitter_ms", f.jitter_ms.is_some(), f.kind == FaultKind::Delay),
            ("probability", f.probability.is_some(), f.kind == FaultKind::Drop),
            ("value", f.value.is_some(), f.kind == FaultKind::Corrupt),
        ] {
            if present && !allowed {
                return Err(err(field, format!("does not apply to a {} fault", f.kind)));
            }
        }
        if let Some(other) =
            faults.iter().find(|o: &&FaultSpec| o.joint == joint && o.start_tick < spec.end_tick && spec.start_tick < o.end_tick)
        {
            return Err(err(
                "start_s",
                format!(
                    "overlaps fault[{}] ({} on the same joint, {:.3}..{:.3} s)",
                    other.id,
                    other.kind,
                    other.start_tick as f64 * period,
                    other.end_tick as f64 * period
                ),
            ));
        }
        faults.push(spec);
    }
    Ok(FaultPlan { faults, restart })
}

/// Plant errors name `joint[i].friction.x`; in the file that lives in the joint's module type.
fn remap_plant_key(key: &str, config: &Config) -> String {
    if let Some(rest) = key.strip_prefix("joint[")
        && let Some((idx, tail)) = rest.split_once("].")
        && let Ok(i) = idx.parse::<usize>()
        && let Some(j) = config.joints.get(i)
    {
        return format!("modules.{}.{tail}", j.module);
    }
    key.to_string()
}

/// The JSON Schema of the configuration file (for editors).
pub fn json_schema() -> serde_json::Value {
    serde_json::to_value(schemars::schema_for!(Config)).expect("schema serialises")
}
