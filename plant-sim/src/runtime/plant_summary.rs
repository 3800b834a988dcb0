//! What the plant reports at the end of a run (`plant_summary.json`), written by the plant
//! process or the in-process runner and read back by the supervisor as this same type.

use serde::{Deserialize, Serialize};

use super::engine::JointCounters;

/// How the plant's tick loop ended.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantState {
    /// Every planned tick ran.
    Finished,
    /// Stopped early on request (shutdown or a signal).
    Stopped,
    /// Could not start or run (see `error`); also what a summary that never got a state says.
    #[default]
    Failed,
}

impl PlantState {
    /// The `mrm_protocol::plant_state` code of the final status message.
    pub fn status_code(self) -> u32 {
        match self {
            PlantState::Finished => mrm_protocol::plant_state::FINISHED,
            PlantState::Stopped => mrm_protocol::plant_state::STOPPED,
            PlantState::Failed => mrm_protocol::plant_state::FAILED,
        }
    }
}

/// See the module documentation.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlantSummary {
    /// Final state.
    pub state: PlantState,
    /// Why it failed, if it did.
    pub error: Option<String>,
    /// The run log could not be written because the disk was full.
    #[serde(default)]
    pub log_storage_full: bool,
    /// Ticks completed.
    pub ticks: u64,
    /// Ticks planned.
    pub ticks_planned: u64,
    /// Wall time of the tick loop, s.
    pub wall_s: f64,
    /// Whether nothing unplanned happened (no watchdog trip, no unexpected restart).
    pub deterministic: bool,
    /// Per joint counters.
    pub joints: Vec<JointCounters>,
    /// What the physics cost per tick (evaluations, integrator steps, us).
    pub physics: super::physics_cost::PhysicsCost,
    /// Per joint deadline misses (realtime).
    pub deadline_misses: Vec<u64>,
    /// Realtime: largest lateness of a tick start, us.
    pub max_tick_late_us: f64,
    /// Realtime: ticks that started more than a period late.
    pub ticks_late: u64,
    /// Records written to the log.
    pub records: u64,
    /// Real-time requests (`runtime.rt`) the kernel refused.
    pub rt_refused: Vec<String>,
    /// CPU time stolen by the hypervisor during the tick loop, % (`/proc/stat`).
    pub cpu_steal_percent: Option<f64>,
    /// Realtime runs with faults: deadline misses per joint in each fault's window and outside
    /// every window.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collateral: Option<PlantCollateral>,
}

/// See [`PlantSummary::collateral`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlantCollateral {
    /// Outside every fault window (the run's baseline).
    pub outside_faults: crate::runtime::coordination::MissLedger,
    /// Per fault of the plan, in plan order.
    pub fault_windows: Vec<crate::runtime::coordination::MissLedger>,
}

impl PlantSummary {
    /// Reads `plant_summary.json`.
    pub fn read(path: &std::path::Path) -> Result<PlantSummary, mrm_protocol::record::RecordFileError> {
        mrm_protocol::record::read_json(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_summary_reads_back_as_written_with_the_states_spelled_as_before() {
        let s = PlantSummary {
            state: PlantState::Stopped,
            error: Some("x".into()),
            ticks: 3,
            joints: vec![JointCounters { applied: 2, ..Default::default() }],
            cpu_steal_percent: Some(1.5),
            ..Default::default()
        };
        let text = serde_json::to_string(&s).unwrap();
        assert!(text.contains("\"state\":\"stopped\""), "{text}");
        assert_eq!(serde_json::from_str::<PlantSummary>(&text).unwrap(), s);
        for (state, name) in [(PlantState::Finished, "finished"), (PlantState::Failed, "failed")] {
            assert_eq!(serde_json::to_string(&state).unwrap(), format!("\"{name}\""));
        }
    }
}
