//! From a parsed [`Config`] to a [`Loaded`] run, one section at a time: each step validates its
//! own part and returns a [`ConfigError`] naming the file, the key and its line.
//!
//! | step | section | what |
//! |---|---|---|
//! | [`Ctx::check_run`] | `[run]`, `[plant]`, `[[joint]]` count | durations, rates, substeps, gravity |
//! | [`Ctx::check_runtime`] | `[runtime]`, `[record]`, hosts | timeouts, watchdog, fallback, real-time, compression |
//! | [`Ctx::check_catalogue`] | `[modules]` | ratings, friction, torque sensor (before the geometry, so that errors point at the catalogue) |
//! | [`geometry::model`] | `[robot]`, `[links]` | the URDF or the module assembly, rotors from the modules |
//! | [`Ctx::controllers`] | `[[joint]]` controller, reference | each joint's parameters and reference within its limits; a module program found and declared ([`module`]) |
//! | [`Ctx::check_environment`] | `[[collision]]` | pulses in the run, on existing links |
//! | [`Ctx::initial_state`] | `[plant]` initial state | within the limits; the references at t = 0 by default |
//! | [`Ctx::check_plant`] | the plant spec | what only the plant can check (stiffness, gravity load, obstacles) |
//! | [`faults::resolve`] | `[[fault]]`, `[supervision]` | faults resolved to ticks, restart policies |

mod faults;
mod geometry;
mod module;

pub use module::{allow_list_command, declared_as};

use std::path::Path;

use joint_agent::ControllerParams;
use mrm_protocol::InvalidParameter;
use plant_sim::model::RobotModel;
use plant_sim::{JointPhysics, Plant, PlantSpec};

use super::error::{self, ConfigError};
use super::locate;
use super::{Config, JointSetup, Loaded, MAX_JOINTS};

/// The configuration being resolved, with the text and file its errors point into.
pub(super) struct Ctx<'a> {
    pub config: &'a Config,
    pub text: &'a str,
    pub path: &'a Path,
}

fn finite_positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// The semantic checks and the derivation of the plant and controller setups.
pub fn resolve(config: Config, text: &str, path: &Path) -> Result<Loaded, ConfigError> {
    let cx = Ctx { config: &config, text, path };
    cx.check_run()?;
    cx.check_runtime()?;
    cx.check_catalogue()?;
    let model = geometry::model(&cx)?;
    let joints = cx.controllers(&model)?;
    cx.check_environment(&model)?;
    let (initial_q, initial_qd) = cx.initial_state(&model, &joints)?;
    let plant = cx.plant_spec(model, initial_q, initial_qd);
    cx.check_plant(&plant)?;
    let standby: Vec<bool> = joints.iter().map(|j| j.standby).collect();
    let faults = faults::resolve(&cx, &plant.model, &standby)?;
    Ok(Loaded { path: path.to_path_buf(), text: text.to_string(), config, plant, joints, faults })
}

impl Ctx<'_> {
    /// An error at `key`.
    pub fn at(&self, key: &str, message: impl Into<String>) -> ConfigError {
        ConfigError::at_key(self.path, self.text, key, message.into())
    }

    /// An error at `key` with a "did you mean" hint.
    pub fn hinted(&self, key: &str, message: String, hint: Option<String>) -> ConfigError {
        ConfigError::invalid(self.path, self.text, locate::span_of_key(self.text, key), key, message, hint)
    }

    /// An error from a component's own `validate()`, its key under `prefix`.
    fn invalid<'s>(&'s self, prefix: &'s str) -> impl Fn(InvalidParameter) -> ConfigError + 's {
        move |InvalidParameter { key, message }| self.at(&format!("{prefix}.{key}"), message)
    }

    /// `[run]`, `[plant]` scalars and the number of joints.
    fn check_run(&self) -> Result<(), ConfigError> {
        let c = self.config;
        if !finite_positive(c.run.duration_s) {
            return Err(self.at("run.duration_s", format!("must be a finite number > 0, got {}", c.run.duration_s)));
        }
        if !finite_positive(c.run.control_rate_hz) || c.run.control_rate_hz > 100_000.0 {
            return Err(self.at("run.control_rate_hz", format!("must be in (0, 100000] Hz, got {}", c.run.control_rate_hz)));
        }
        if let Some(substeps) = c.plant.substeps
            && (substeps == 0 || substeps > 10_000)
        {
            return Err(self.at("plant.substeps", format!("must be in [1, 10000], got {substeps}")));
        }
        if let Some(n) = c.plant.contact_substeps {
            // At least the substeps of any other tick where it applies (rk4_adaptive); the
            // other integrators ignore it.
            let (least, range) = match c.plant.integrator {
                plant_sim::physics::integrator::Integrator::Rk4Adaptive => {
                    let substeps = c.plant.steps_per_period();
                    (substeps, format!("[plant.substeps = {substeps}, 10000]"))
                }
                _ => (1, "[1, 10000]".to_string()),
            };
            if n < least || n > 10_000 {
                return Err(self.at("plant.contact_substeps", format!("must be in {range}, got {n}")));
            }
        }
        if !finite_positive(c.plant.tolerance) {
            return Err(self.at("plant.tolerance", format!("must be a finite number > 0, got {}", c.plant.tolerance)));
        }
        if c.plant.gravity_m_s2.iter().any(|g| !g.is_finite()) {
            return Err(self.at("plant.gravity_m_s2", "must be finite"));
        }
        if c.joints.is_empty() {
            return Err(self.at("joint", "at least one [[joint]] is needed"));
        }
        if c.joints.len() > MAX_JOINTS {
            return Err(self.at("joint", format!("{} joints: at most {MAX_JOINTS} are supported", c.joints.len())));
        }
        Ok(())
    }

    /// `[runtime]` (timeouts, watchdog, hosts, fallback, real-time) and `[record]`.
    fn check_runtime(&self) -> Result<(), ConfigError> {
        let c = self.config;
        let rt = &c.runtime;
        if !finite_positive(rt.startup_timeout_s) {
            return Err(self.at("runtime.startup_timeout_s", format!("must be > 0, got {}", rt.startup_timeout_s)));
        }
        if rt.watchdog_ms == 0 {
            return Err(self.at("runtime.watchdog_ms", "must be > 0"));
        }
        self.check_hosts()?;
        if !(rt.reject_above_limit_factor.is_finite() && rt.reject_above_limit_factor >= 1.0) {
            return Err(
                self.at("runtime.reject_above_limit_factor", format!("must be >= 1, got {}", rt.reject_above_limit_factor))
            );
        }
        if !(rt.latency_interval_s.is_finite() && rt.latency_interval_s >= 0.0) {
            let message = format!("must be >= 0 (0: no intervals), got {}", rt.latency_interval_s);
            return Err(self.at("runtime.latency_interval_s", message));
        }
        let levels = mrm_protocol::record::RecordConfig::ZSTD_LEVELS;
        if !levels.contains(&c.record.zstd_level) {
            let message = format!("must be in [{}, {}], got {}", levels.start(), levels.end(), c.record.zstd_level);
            return Err(self.at("record.zstd_level", message));
        }
        if let Some(p) = rt.rt.fifo_priority
            && !(1..=99).contains(&p)
        {
            return Err(self.at("runtime.rt.fifo_priority", format!("must be in [1, 99], got {p}")));
        }
        let cpus = mrm_protocol::rt::online_cpus();
        for (key, list) in [("runtime.rt.plant_cpus", &rt.rt.plant_cpus), ("runtime.rt.agent_cpus", &rt.rt.agent_cpus)] {
            if let Some(c) = list.iter().find(|c| **c >= cpus) {
                return Err(self.at(key, format!("CPU {c} does not exist: this machine has CPUs 0..{}", cpus - 1)));
            }
        }
        let brake = rt.fallback.brake_gain_nm_s_per_rad;
        if !(brake.is_finite() && brake >= 0.0) {
            return Err(self.at("runtime.fallback.brake_gain_nm_s_per_rad", format!("must be >= 0, got {brake}")));
        }
        Ok(())
    }

    /// `[[joint]] host`, `runtime.listen` and `[runtime.zenoh]`: names that can be key
    /// expressions, an endpoint that looks like one, a zenoh file that exists, and a build that
    /// has zenoh. Whether a listen endpoint is given is checked when the run starts (`mrm run
    /// --listen` may give it).
    fn check_hosts(&self) -> Result<(), ConfigError> {
        let c = self.config;
        for (i, j) in c.joints.iter().enumerate() {
            for (key, host) in [("host", &j.host), ("standby_host", &j.standby_host)] {
                let Some(host) = host else { continue };
                if !cfg!(feature = "zenoh") {
                    return Err(self.at(
                        &format!("joint[{i}].{key}"),
                        "this mrm was built without the `zenoh` feature: remote joints are not available",
                    ));
                }
                if !valid_host_name(host) {
                    return Err(self.at(
                        &format!("joint[{i}].{key}"),
                        format!("`{host}`: a host name is 1 to 64 of A-Z a-z 0-9 - _ . (not starting with `.`)"),
                    ));
                }
            }
        }
        if let Some(listen) = &c.runtime.listen
            && (!listen.contains('/') || listen.contains('"'))
        {
            return Err(self.at("runtime.listen", format!("`{listen}`: expected a zenoh endpoint such as tcp/10.0.0.1:7447")));
        }
        if let Some(file) = &c.runtime.zenoh.config {
            let full = self.path.parent().unwrap_or(Path::new(".")).join(file);
            if !full.is_file() {
                return Err(self.at("runtime.zenoh.config", format!("{} does not exist", full.display())));
            }
        }
        #[cfg(feature = "zenoh")]
        if let Some(listen) = &c.runtime.listen {
            let base = self.path.parent().unwrap_or(Path::new("."));
            let credentials = c.runtime.zenoh.credentials(base);
            if let Some(dir) = &credentials.certs {
                crate::remote::certs::Identity::open_as_supervisor(dir, true)
                    .map_err(|e| self.at("runtime.zenoh.certs", e.to_string()))?;
            }
            crate::remote::session::protection(listen, &credentials).map_err(|e| self.at("runtime.listen", e.to_string()))?;
        }
        Ok(())
    }

    /// `[modules]`: every module type's ratings, friction and torque sensor.
    fn check_catalogue(&self) -> Result<(), ConfigError> {
        for (name, m) in &self.config.modules {
            let key = |k: &str| format!("modules.{name}.{k}");
            for (k, v) in [
                ("rotor_inertia_kgm2", m.rotor_inertia_kgm2),
                ("gear_ratio", m.gear_ratio),
                ("motor_torque_limit_nm", m.motor_torque_limit_nm),
            ] {
                if !finite_positive(v) {
                    return Err(self.at(&key(k), format!("must be a finite number > 0, got {v}")));
                }
            }
            for (k, v) in [("continuous_torque_nm", m.continuous_torque_nm), ("max_velocity_rad_s", m.max_velocity_rad_s)] {
                if let Some(v) = v
                    && !finite_positive(v)
                {
                    return Err(self.at(&key(k), format!("must be a finite number > 0, got {v}")));
                }
            }
            m.friction.validate().map_err(self.invalid(&key("friction")))?;
            m.torque_sensor.validate().map_err(self.invalid(&key("torque_sensor")))?;
        }
        Ok(())
    }

    /// Per joint: its reference (within the joint's position limits) and its controller's
    /// parameters (profile, module scaling, overrides).
    fn controllers(&self, model: &RobotModel) -> Result<Vec<JointSetup>, ConfigError> {
        let mut joints = Vec::with_capacity(model.dof());
        for (i, j) in self.config.joints.iter().enumerate() {
            j.reference.validate().map_err(self.invalid(&format!("joint[{i}].reference")))?;
            let limits = model.joints[i].limits;
            let (lo, hi) = j.reference.position_range();
            if lo < limits.lower_rad - 1e-9 || hi > limits.upper_rad + 1e-9 {
                return Err(self.at(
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
                motor_torque_limit_nm: self.config.modules[&j.module].motor_torque_limit_nm,
            };
            let mut params = ControllerParams::for_module(j.controller.profile, module);
            j.controller.apply_overrides(&mut params);
            params.validate().map_err(self.invalid(&format!("joint[{i}].controller")))?;
            let program = self.module_program(i, &model.joints[i].name)?;
            let standby = self.standby(i, &model.joints[i].name, program.as_ref())?;
            joints.push(JointSetup {
                name: model.joints[i].name.clone(),
                params,
                variant: j.controller.variant,
                reference: j.reference,
                program,
                standby,
            });
        }
        Ok(joints)
    }

    /// Joint `i`'s hot standby (`[[joint]] standby`, else `[runtime] standby`): a twin needs
    /// a module whose checkpoint holds its whole state; it runs on `standby_host`, else on this
    /// machine.
    fn standby(&self, i: usize, joint_name: &str, program: Option<&crate::config::ModuleProgram>) -> Result<bool, ConfigError> {
        let j = &self.config.joints[i];
        let (value, key) = match (j.standby, self.config.runtime.standby) {
            (Some(v), _) => (v, format!("joint[{i}].standby")),
            (None, Some(v)) => (v, "runtime.standby".to_string()),
            (None, None) => (crate::config::Standby::None, String::new()),
        };
        if value == crate::config::Standby::None {
            if let Some(host) = &j.standby_host {
                return Err(self.at(
                    &format!("joint[{i}].standby_host"),
                    format!(
                        "joint '{joint_name}' has no hot standby, so no twin runs on host '{host}': set `standby = \"hot\"` \
                         beside it (or `[runtime] standby = \"hot\"`), or remove `standby_host`"
                    ),
                ));
            }
            return Ok(false);
        }
        if let Some(p) = program
            && !p.declaration.checkpoint
        {
            return Err(self.at(
                &key,
                format!(
                    "joint '{joint_name}': its module `{}` does not declare a complete checkpoint, so a twin could not be \
                     brought in step with it; declare one (Rust: `Controller::checkpoint_is_complete`, Python: \
                     `checkpoint_complete = True`) or set `standby = \"none\"`",
                    p.declaration.build
                ),
            ));
        }
        Ok(true)
    }

    /// `[[collision]]`: valid pulses that start within the run, on links that exist.
    fn check_environment(&self, model: &RobotModel) -> Result<(), ConfigError> {
        let duration = self.config.run.duration_s;
        for (c, p) in self.config.collisions.iter().enumerate() {
            p.validate().map_err(self.invalid(&format!("collision[{c}]")))?;
            if p.start_s >= duration {
                return Err(self.at(
                    &format!("collision[{c}].start_s"),
                    format!("starts at {} s, at or after the end of the run (run.duration_s = {duration} s)", p.start_s),
                ));
            }
            if model.joint_index(&p.link).is_none() {
                let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
                return Err(self.hinted(
                    &format!("collision[{c}].link"),
                    format!("no joint named `{}` (joints: {})", p.link, names.join(", ")),
                    error::did_you_mean(&p.link, names.iter().copied()),
                ));
            }
        }
        Ok(())
    }

    /// The initial state: `[plant] initial_q_rad` / `initial_qd_rad_s` (one finite entry per
    /// joint, positions within the limits), else the references at t = 0.
    fn initial_state(&self, model: &RobotModel, joints: &[JointSetup]) -> Result<(Vec<f64>, Vec<f64>), ConfigError> {
        let n = model.dof();
        let plant = &self.config.plant;
        let initial_q = match &plant.initial_q_rad {
            Some(q) if q.len() != n => {
                return Err(self.at("plant.initial_q_rad", format!("has {} entries for {n} joints", q.len())));
            }
            Some(q) if q.iter().any(|x| !x.is_finite()) => return Err(self.at("plant.initial_q_rad", "entries must be finite")),
            Some(q) => {
                let outside = q.iter().enumerate().find(|(k, v)| {
                    let l = model.joints[*k].limits;
                    **v < l.lower_rad - 1e-9 || **v > l.upper_rad + 1e-9
                });
                if let Some((k, v)) = outside {
                    let l = model.joints[k].limits;
                    return Err(self.at(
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
        let initial_qd = match &plant.initial_qd_rad_s {
            Some(v) if v.len() != n => {
                return Err(self.at("plant.initial_qd_rad_s", format!("has {} entries for {n} joints", v.len())));
            }
            Some(v) if v.iter().any(|x| !x.is_finite()) => {
                return Err(self.at("plant.initial_qd_rad_s", "entries must be finite"));
            }
            Some(v) => v.clone(),
            None => joints.iter().map(|j| j.reference.sample(0.0).velocity_rad_s).collect(),
        };
        Ok((initial_q, initial_qd))
    }

    /// The plant's complete specification.
    fn plant_spec(&self, model: RobotModel, initial_q_rad: Vec<f64>, initial_qd_rad_s: Vec<f64>) -> PlantSpec {
        let c = self.config;
        let physics: Vec<JointPhysics> = c
            .joints
            .iter()
            .map(|j| {
                let m = &c.modules[&j.module];
                JointPhysics {
                    friction: m.friction,
                    torque_sensor: m.torque_sensor,
                    encoder: m.encoder,
                    motor_torque_limit_nm: m.motor_torque_limit_nm,
                }
            })
            .collect();
        PlantSpec {
            model,
            joints: physics,
            collisions: c.collisions.clone(),
            obstacles: c.obstacles.clone(),
            control_period_s: 1.0 / c.run.control_rate_hz,
            integrator: c.plant.integrator,
            substeps: c.plant.steps_per_period(),
            contact_substeps: c.plant.contact_steps_per_period(),
            tolerance: c.plant.tolerance,
            initial_q_rad,
            initial_qd_rad_s,
            seed: c.run.seed,
        }
    }

    /// The plant's own checks (obstacles and their probes, a physical model, integrator
    /// stiffness, gravity load against the motor limits), their keys mapped into the file.
    fn check_plant(&self, plant: &PlantSpec) -> Result<(), ConfigError> {
        Plant::new(plant).map(|_| ()).map_err(|e| self.at(&remap_plant_key(&e.key, self.config), e.message))
    }
}

/// Whether `name` can name a host: 1 to 64 of `A-Z a-z 0-9 - _ .`, not starting with `.` (it
/// becomes a zenoh key expression chunk, where `*`, `$`, `#`, `?` and `/` mean something, and
/// a directory of `mrm certs`, where `.` and `..` do).
pub fn valid_host_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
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
