//! [`PlantProcessError`]: why the plant process could not run its ticks.

/// Why the plant process could not run its ticks. Its message goes to `plant_summary.json`
/// (`error`) and the plant's log.
#[derive(Debug, thiserror::Error)]
pub enum PlantProcessError {
    /// The physics or its run log could not be set up.
    #[error(transparent)]
    Core(#[from] super::tick_core::CoreSetupError),
    /// The spec's run id is not a run id.
    #[error(transparent)]
    RunId(#[from] mrm_protocol::names::RunIdError),
    /// The node or a service could not be set up.
    #[error(transparent)]
    Ipc(#[from] mrm_protocol::ipc::IpcError),
    /// The supervisor asked to stop before every agent was ready.
    #[error("shutdown requested during start-up")]
    ShutdownDuringStartup,
    /// Some agents did not report ready in time.
    #[error(
        "agents of joints {} did not report ready within {after_s} s (runtime.startup_timeout_s); see {}",
        joint_list(.missing),
        log_list(.missing)
    )]
    AgentsNotReady {
        /// (index, name) of each joint whose agent was missing.
        missing: Vec<(usize, String)>,
        /// `runtime.startup_timeout_s`.
        after_s: f64,
    },
}

fn log_list(missing: &[(usize, String)]) -> String {
    missing.iter().map(|(j, _)| format!("logs/agent-{j}.log")).collect::<Vec<_>>().join(", ")
}

fn joint_list(missing: &[(usize, String)]) -> String {
    missing.iter().map(|(j, name)| format!("{j} ({name})")).collect::<Vec<_>>().join(", ")
}
