//! [`RunFailure`]: why a run stopped before its last tick, as a type. `summary.json` carries its
//! message (`error`), and `mrm run` exits 1 with it.

use std::time::Duration;

use mrm_protocol::ipc::IpcError;

use super::policy::{ExitAction, ExitVerdict};

/// Why a run failed. Messages that involve a child process end with the last lines of its log.
#[derive(Debug, thiserror::Error)]
pub enum RunFailure {
    /// A process could not be started (no such executable, no resources).
    #[error("cannot start {process}: {source}")]
    Spawn {
        /// `plant` or `agent-J`.
        process: String,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// The supervisor's own iceoryx2 node or ports could not be set up.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The plant's services did not appear within the start-up timeout.
    #[error("the plant did not come up within {after:?}: {source}")]
    PlantNotUp {
        /// `runtime.startup_timeout_s`.
        after: Duration,
        /// The last attempt to open its status service.
        source: IpcError,
    },
    /// Some agents did not report ready within the start-up timeout.
    #[error("the agents did not all report ready within {after:?} (joints up: {joints_up:#b})")]
    AgentsNotReady {
        /// `runtime.startup_timeout_s`.
        after: Duration,
        /// Bit j set: joint j's agent was up.
        joints_up: u64,
    },
    /// A process ended the run: it died, reported a failure, or was killed with no restart
    /// allowed.
    #[error("{process} {what}{}", log_suffix(.process, .log_tail))]
    Process {
        /// `plant` or `agent-J`.
        process: String,
        /// What happened (`exited unexpectedly (signal 9)`).
        what: String,
        /// The last lines of its log (empty when it wrote nothing).
        log_tail: String,
    },
    /// An agent was restarted more often than its restart budget allows.
    #[error(
        "{process} {what}: restart limit exceeded ({max_restarts} restarts within {window_s} s); stopping the run{}",
        log_suffix(.process, .log_tail)
    )]
    RestartLimit {
        /// `agent-J`.
        process: String,
        /// How it ended this time.
        what: String,
        /// The last lines of its log (empty when it wrote nothing).
        log_tail: String,
        /// `restart.max_restarts`.
        max_restarts: u32,
        /// `restart.window_s`.
        window_s: f64,
    },
    /// The plant stopped before the end without being asked to.
    #[error("the plant stopped early")]
    PlantStoppedEarly,
    /// The in-process runner could not build the plant or its run log.
    #[error("{0}")]
    Core(#[from] plant_sim::runtime::tick_core::CoreSetupError),
    /// The run log could not be written.
    #[error("cannot write the run log: {0}")]
    RunLog(#[source] std::io::Error),
    /// Remote joints: the zenoh session, a host daemon or a gateway could not be set up.
    #[error("remote joints: {0}")]
    Hosts(String),
}

/// The run's failure an agent's exit means under the policy's `verdict`, if any: `process`
/// names the agent, `status` how it ended when that was not a planned kill, `log_tail` the
/// last lines of its log. The distributed and the in-process runner both end runs by it.
pub fn exit_failure(verdict: ExitVerdict, process: String, status: String, log_tail: String) -> Option<RunFailure> {
    let what =
        if verdict.planned { "was killed by a planned fault".to_string() } else { format!("exited unexpectedly ({status})") };
    match verdict.action {
        ExitAction::Respawn { .. } => None,
        ExitAction::FailUnsupervised => Some(RunFailure::Process { process, what, log_tail }),
        ExitAction::FailPolicy(p) => {
            Some(RunFailure::Process { process, what: format!("{what} and its restart policy is {p:?}"), log_tail })
        }
        ExitAction::FailLimit { max_restarts, window_s } => {
            Some(RunFailure::RestartLimit { process, what, log_tail, max_restarts, window_s })
        }
    }
}

fn log_suffix(process: &str, tail: &str) -> String {
    if tail.is_empty() { String::new() } else { format!("; the last lines of logs/{process}.log:\n{tail}") }
}
