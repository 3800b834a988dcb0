//! The configuration file's schema: one type per section, each key with its default and unit
//! (`docs/config.md` lists them; `mrm schema` prints the JSON Schema derived from these types).

use std::collections::BTreeMap;

use joint_agent::{ControllerConfig, Reference};
use mrm_protocol::record::RecordConfig;
use mrm_protocol::wait::WaitStrategy;
use plant_sim::model::RotorModel;
use plant_sim::model::assembly::{LinkType, ModuleType, Placement};
use plant_sim::physics::contact::{CollisionPulse, Obstacle};
pub use plant_sim::physics::integrator::Integrator;
use plant_sim::runtime::FallbackConfig;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::Mode;
use super::faults::{FaultConfig, RestartConfig};

fn default_duration() -> f64 {
    20.0
}
fn default_rate() -> f64 {
    1000.0
}

/// `[run]`: what to run and for how long.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Simulated duration, s.
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    /// Control rate of every joint agent, Hz.
    #[serde(default = "default_rate")]
    pub control_rate_hz: f64,
    /// Seed of every random stream (sensor noise, faults).
    #[serde(default)]
    pub seed: u64,
    /// Time domain.
    #[serde(default)]
    pub mode: Mode,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig { duration_s: default_duration(), control_rate_hz: default_rate(), seed: 0, mode: Mode::Lockstep }
    }
}

fn default_tolerance() -> f64 {
    1.0
}
fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}
fn default_rotor_model() -> RotorModel {
    RotorModel::Exact
}

/// `[plant]`: the simulator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// Integration method: `rk4_adaptive` (the default: RK4 with substeps only in ticks that
    /// can reach the friction layer or an obstacle, filters by exponential quadrature), `rk4`
    /// (explicit, fixed substeps, the reference) or `ros34pw2` (linearly implicit
    /// Rosenbrock-W with error control); docs/physics.md, "Integrator".
    #[serde(default)]
    pub integrator: Integrator,
    /// Integrator steps per control period (for `rk4_adaptive` the substeps of a tick inside
    /// the friction layer, default 5; default 10 for `rk4`; for `ros34pw2` the longest step is
    /// the period over this, default 1).
    #[serde(default)]
    pub substeps: Option<u32>,
    /// `rk4_adaptive` only: the RK4 steps of a tick in which an obstacle is touched or within
    /// reach (default: 80, or `substeps` if that is more; 80 meets the accuracy criterion in
    /// contact, docs/benchmarks.md).
    #[serde(default)]
    pub contact_substeps: Option<u32>,
    /// `ros34pw2` only: the factor on its local error tolerances per step (1e-9 rad, 1e-6
    /// rad/s, 1e-5 N m at 1).
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// How rotors enter the dynamics: `none`, `armature` or `exact` (docs/physics.md, "Rotor models").
    #[serde(default = "default_rotor_model")]
    pub rotor_model: RotorModel,
    /// Gravity in the base frame, m/s^2.
    #[serde(default = "default_gravity")]
    pub gravity_m_s2: [f64; 3],
    /// Initial joint positions, rad (default: each joint's reference at t = 0).
    #[serde(default)]
    pub initial_q_rad: Option<Vec<f64>>,
    /// Initial joint velocities, rad/s (default: each joint's reference velocity at t = 0).
    #[serde(default)]
    pub initial_qd_rad_s: Option<Vec<f64>>,
}

impl PlantConfig {
    /// Integrator steps per control period: `substeps`, or the integrator's default.
    pub fn steps_per_period(&self) -> u32 {
        self.substeps.unwrap_or(self.integrator.default_substeps())
    }

    /// `rk4_adaptive`'s steps in a tick in contact: `contact_substeps`, or its default for
    /// [`Self::steps_per_period`].
    pub fn contact_steps_per_period(&self) -> u32 {
        self.contact_substeps.unwrap_or(self.integrator.default_contact_substeps(self.steps_per_period()))
    }
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            integrator: Integrator::default(),
            substeps: None,
            contact_substeps: None,
            tolerance: default_tolerance(),
            rotor_model: default_rotor_model(),
            gravity_m_s2: default_gravity(),
            initial_q_rad: None,
            initial_qd_rad_s: None,
        }
    }
}

fn default_spin_us() -> u64 {
    100
}
fn default_watchdog_ms() -> u64 {
    2000
}
fn default_startup_timeout() -> f64 {
    10.0
}
fn default_true() -> bool {
    true
}
fn default_latency_interval_s() -> f64 {
    60.0
}

fn default_reject_factor() -> f64 {
    10.0
}

/// `[runtime]`: processes and transport.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RuntimeConfig {
    /// Wait strategy of every process: `block`, `yield` or `spin_then_block` (default
    /// `spin_then_block` in both modes).
    #[serde(default)]
    pub wait: Option<WaitStrategy>,
    /// Spin budget of `spin_then_block`, us.
    #[serde(default = "default_spin_us")]
    pub spin_us: u64,
    /// A joint agent silent this long is declared down (lockstep watchdog), ms.
    #[serde(default = "default_watchdog_ms")]
    pub watchdog_ms: u64,
    /// Time allowed for the plant and every agent to come up, s.
    #[serde(default = "default_startup_timeout")]
    pub startup_timeout_s: f64,
    /// Restarted agents resume from their controller's last checkpoint (else from zero weights).
    #[serde(default = "default_true")]
    pub warm_restart: bool,
    /// Commands beyond this multiple of the motor limit are rejected, not saturated.
    #[serde(default = "default_reject_factor")]
    pub reject_above_limit_factor: f64,
    /// What the plant applies when a command is missing or rejected.
    #[serde(default)]
    pub fallback: FallbackConfig,
    /// Timestamp every hop (plant publish, agent receive, agent send, plant receive) and record
    /// the latency histograms (`latency.json`, `latency.hlog`). Off only to measure its cost.
    #[serde(default = "default_true")]
    pub timestamps: bool,
    /// Realtime: length of the intervals `latency.json` → `intervals` reports (deadline misses,
    /// tick jitter and round trip of each), s; 0 for none.
    #[serde(default = "default_latency_interval_s")]
    pub latency_interval_s: f64,
    /// `[runtime.rt]`: SCHED_FIFO, locked memory, CPU affinity of the plant and the agents.
    #[serde(default, skip_serializing_if = "mrm_protocol::rt::RtRequest::is_empty")]
    pub rt: mrm_protocol::rt::RtRequest,
    /// The zenoh endpoint the supervisor listens on for host daemons and remote agents, e.g.
    /// `tcp/10.0.0.1:7447` (needed when a `[[joint]]` has a `host`; `mrm run --listen`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub listen: Option<String>,
    /// `[runtime.zenoh]`: settings passed to zenoh.
    #[serde(default, skip_serializing_if = "ZenohConfig::is_empty")]
    pub zenoh: ZenohConfig,
    /// Every joint's hot standby (`[[joint]] standby` overrides it): `none` (the default) or
    /// `hot`, a second module process per joint that runs beside the first on the same
    /// measurements and takes over when it dies or falls silent (docs/faults.md, "Hot
    /// standby").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub standby: Option<Standby>,
}

/// Hot standby of a joint's module (docs/faults.md, "Hot standby").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
#[derive(clap::ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum Standby {
    /// One module process.
    #[default]
    None,
    /// A twin process beside it, in step, applied when the first dies or falls silent.
    Hot,
}

/// `[runtime.zenoh]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ZenohConfig {
    /// A zenoh configuration file (JSON5), relative to the configuration file: TLS, mTLS,
    /// access control. mrm sets `mode`, the endpoints and scouting over it (docs/multi-host.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<String>,
    /// The supervisor's certificates, a directory written by `mrm certs`, relative to the
    /// configuration file (`mrm run --certs`): mutual TLS on a `tls/` endpoint, and each host's
    /// certificate reaches only its own keys (docs/multi-host.md, "Secure by default").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certs: Option<String>,
    /// Accept plain TCP on an address other machines reach (`mrm run --insecure`): anyone who
    /// reaches the port can pose as a host and steer the joints. Said at every run and recorded
    /// in `summary.json`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub insecure: bool,
}

impl ZenohConfig {
    /// Nothing set.
    pub fn is_empty(&self) -> bool {
        self.config.is_none() && self.certs.is_none() && !self.insecure
    }

    /// The supervisor's zenoh credentials, the paths relative to `base` (the configuration
    /// file's directory) made absolute.
    #[cfg(feature = "zenoh")]
    pub fn credentials(&self, base: &std::path::Path) -> crate::remote::session::Credentials {
        let full = |f: &String| std::fs::canonicalize(base.join(f)).unwrap_or_else(|_| base.join(f));
        crate::remote::session::Credentials {
            zenoh_config: self.config.as_ref().map(full),
            certs: self.certs.as_ref().map(full),
            insecure: self.insecure,
        }
    }
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        RuntimeConfig {
            wait: None,
            spin_us: default_spin_us(),
            watchdog_ms: default_watchdog_ms(),
            startup_timeout_s: default_startup_timeout(),
            warm_restart: true,
            reject_above_limit_factor: default_reject_factor(),
            fallback: FallbackConfig::default(),
            timestamps: true,
            latency_interval_s: default_latency_interval_s(),
            rt: Default::default(),
            listen: None,
            zenoh: ZenohConfig::default(),
            standby: None,
        }
    }
}

impl RuntimeConfig {
    /// The wait strategy in effect.
    pub fn wait_strategy(&self) -> WaitStrategy {
        self.wait.unwrap_or(WaitStrategy::SpinThenBlock)
    }
}

/// `[robot.assembly]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AssemblyConfig {
    /// Pose of the first module's input flange in the world.
    #[serde(default)]
    pub base: Placement,
}

/// `[robot]`: where the geometry comes from (exactly one of `urdf` and `assembly`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Robot name (default: the config's `name`).
    #[serde(default)]
    pub name: Option<String>,
    /// URDF file, relative to the configuration file.
    #[serde(default)]
    pub urdf: Option<String>,
    /// Build the robot from the `[modules]`/`[links]` catalogue and the `[[joint]]` list.
    #[serde(default)]
    pub assembly: Option<AssemblyConfig>,
    /// URDF joints fixed at a position, `{ name = value }` (rad; m for prismatic joints; 0 for
    /// planar and floating joints: at their origin), as in Pinocchio's reduced model: a
    /// gripper's fingers, a floating base bolted down. Mimic joints follow their locked leader.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub locked_joints: BTreeMap<String, f64>,
    /// A URDF link inertia that violates the triangle inequality (`I1 + I2 < I3`, which no rigid
    /// body has) is balanced, its two smaller principal moments raised to `I1 + I2 = I3`,
    /// instead of refused; every change is printed and listed by `mrm validate`. Default `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub balance_inertia: bool,
}

/// One `[[joint]]`: a joint module instance, in chain order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JointConfig {
    /// Joint name (required for assemblies; must match the URDF's moving joint if given).
    #[serde(default)]
    pub name: Option<String>,
    /// Actuator module type, a key of `[modules]`.
    pub module: String,
    /// Link module type, a key of `[links]` (assemblies only).
    #[serde(default)]
    pub link: Option<String>,
    /// Mounting orientation on the previous output flange, rad (assemblies only).
    #[serde(default)]
    pub mount_rpy_rad: Option<[f64; 3]>,
    /// This joint's reference trajectory.
    #[serde(default)]
    pub reference: Reference,
    /// This joint's controller.
    #[serde(default)]
    pub controller: ControllerConfig,
    /// This joint's restart policy (default: `[supervision]`).
    #[serde(default)]
    pub restart: Option<RestartConfig>,
    /// The host whose daemon (`mrm host --name NAME`) runs this joint's agent; none: this
    /// machine, over shared memory (docs/multi-host.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
    /// This joint's hot standby: `none` or `hot` (default: `[runtime] standby`, else `none`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub standby: Option<Standby>,
    /// The host whose daemon (`mrm host --name NAME`) runs this joint's hot standby twin; none:
    /// this machine. Needs `standby = "hot"`; a twin on another machine than the joint's module
    /// is the point of the redundancy (docs/faults.md, "Hot standby").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub standby_host: Option<String>,
}

/// A whole configuration file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Experiment name (used in run directory names).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Run settings.
    #[serde(default)]
    pub run: RunConfig,
    /// Simulator settings.
    #[serde(default)]
    pub plant: PlantConfig,
    /// Processes and transport.
    #[serde(default)]
    pub runtime: RuntimeConfig,
    /// Default restart policy of every joint's agent.
    #[serde(default)]
    pub supervision: RestartConfig,
    /// Robot geometry source.
    pub robot: RobotConfig,
    /// Catalogue of actuator module types.
    #[serde(default)]
    pub modules: BTreeMap<String, ModuleType>,
    /// Catalogue of link module types (assemblies).
    #[serde(default)]
    pub links: BTreeMap<String, LinkType>,
    /// Joint module instances, base to tip.
    #[serde(rename = "joint")]
    pub joints: Vec<JointConfig>,
    /// Prescribed collision pulses.
    #[serde(default, rename = "collision")]
    pub collisions: Vec<CollisionPulse>,
    /// Obstacles.
    #[serde(default, rename = "obstacle")]
    pub obstacles: Vec<Obstacle>,
    /// Planned faults.
    #[serde(default, rename = "fault", skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<FaultConfig>,
    /// How the run log is stored.
    #[serde(default, skip_serializing_if = "RecordConfig::is_default")]
    pub record: RecordConfig,
}
