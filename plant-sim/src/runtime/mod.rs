//! The plant as a process of a run:
//!
//! - [`engine`]: the deterministic tick engine (fallback, validation, one physics step, the
//!   tick's log record);
//! - [`coordination`]: the pure coordination core (presence, fault schedule, drop/delay shims,
//!   watchdog, restarts), shared with the supervisor's in-process runner;
//! - [`recorder`]: the run log writer thread;
//! - [`tick_core`]: what a tick consumes: the physics with its log, or the bare transport;
//! - [`conductor`]: the one lockstep driver every runner uses (over [`conductor::Peers`]);
//! - [`latency`]: per-hop latency histograms;
//! - [`process`]: the thin iceoryx2 shell driving both for either time domain, over the
//!   plant's port bundle (`mrm_protocol::ports::PlantPorts`) and a tick core (physics or bare
//!   transport), failing with a [`process_error::PlantProcessError`];
//! - [`plant_summary`]: what the plant reports at the end.

pub mod conductor;
pub mod coordination;
pub mod engine;
pub mod latency;
pub mod physics_cost;
pub mod plant_summary;
#[cfg(feature = "process")]
pub mod process;
#[cfg(feature = "process")]
mod process_error;
pub mod recorder;
pub mod tick_core;

pub use plant_summary::{PlantCollateral, PlantState, PlantSummary};

use std::path::PathBuf;

use mrm_protocol::RunMode;
use mrm_protocol::reference::Reference;
use mrm_protocol::wait::WaitStrategy;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::PlantSpec;

/// What the plant applies when a joint's command is missing or rejected.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SafeAction {
    /// Damping torque `-brake_gain qd` (motor side).
    #[default]
    Brake,
    /// Zero torque.
    Zero,
}

fn default_hold_ticks() -> u32 {
    20
}
fn default_brake_gain() -> f64 {
    0.02
}

/// `[runtime.fallback]`: hold the last good command for `hold_ticks`, then the safe action.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FallbackConfig {
    /// Ticks to hold the last good command, then apply `safe_action`.
    #[serde(default = "default_hold_ticks")]
    pub hold_ticks: u32,
    /// `brake` or `zero`.
    #[serde(default)]
    pub safe_action: SafeAction,
    /// Brake damping, N m s/rad (motor torque per joint rad/s).
    #[serde(default = "default_brake_gain")]
    pub brake_gain_nm_s_per_rad: f64,
}

impl Default for FallbackConfig {
    fn default() -> Self {
        FallbackConfig {
            hold_ticks: default_hold_ticks(),
            safe_action: SafeAction::Brake,
            brake_gain_nm_s_per_rad: default_brake_gain(),
        }
    }
}

/// Everything the plant process is given (written by the supervisor as `spec/plant.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlantRunSpec {
    /// Run identity.
    pub run_id: String,
    /// The physics.
    pub plant: PlantSpec,
    /// Joint names, chain order.
    pub joint_names: Vec<String>,
    /// Each joint's reference (logged as `q_des`; each agent gets its own joint's sample in its
    /// measurement).
    pub references: Vec<Reference>,
    /// The terms each joint's controller declares (the record's columns after the common ones).
    pub terms: Vec<Vec<mrm_protocol::record::TermDeclaration>>,
    /// Time domain.
    pub mode: RunMode,
    /// Ticks to run.
    pub ticks: u64,
    /// Wait strategy.
    pub wait: WaitStrategy,
    /// Spin budget of `spin_then_block`, us.
    pub spin_us: u64,
    /// Lockstep watchdog: a joint silent this long is declared down, ms.
    pub watchdog_ms: u64,
    /// Time allowed for every agent to report ready, s.
    pub startup_timeout_s: f64,
    /// Fallback for missing or rejected commands.
    pub fallback: FallbackConfig,
    /// Commands above this multiple of the motor limit are rejected (not saturated).
    pub reject_above_limit_factor: f64,
    /// Run directory (the log goes here).
    pub out_dir: PathBuf,
    /// Restarted agents resume from their last checkpoint (else cold, from zero weights).
    pub warm_restart: bool,
    /// Planned faults and restart policies.
    pub faults: mrm_protocol::faults::FaultPlan,
    /// Bare transport: no physics, no log (the transport benchmark).
    pub bare_transport: bool,
    /// Timestamp every hop and record the latency histograms (`runtime.timestamps`).
    #[serde(default = "default_true")]
    pub timestamps: bool,
    /// Realtime: latency interval length, s (`runtime.latency_interval_s`; 0: none).
    #[serde(default)]
    pub latency_interval_s: f64,
    /// Real-time scheduling requests (`runtime.rt`).
    #[serde(default)]
    pub rt: mrm_protocol::rt::RtRequest,
    /// How the run log is stored (`[record]`).
    #[serde(default)]
    pub record: mrm_protocol::record::RecordConfig,
    /// Per joint: a hot standby twin runs beside its module (`standby = "hot"`; empty: none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub standby: Vec<bool>,
}

fn default_true() -> bool {
    true
}

impl PlantRunSpec {
    /// The columns of the run's records: joint names and each joint's declared term names.
    pub fn record_schema(&self) -> mrm_protocol::record::RecordSchema {
        let terms = self.terms.iter().map(|t| t.iter().map(|d| d.name.clone()).collect()).collect();
        mrm_protocol::record::RecordSchema::new(self.joint_names.clone(), terms)
    }
}
