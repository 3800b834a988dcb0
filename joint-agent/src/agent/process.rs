//! The agent process: waits for its joint's measurement, answers with a command, repeats.
//!
//! Start-up: open this joint's services (created by the plant), announce `COMMAND_READY`,
//! then loop. A `JointRestore` from the plant (sent before the first measurement after a
//! restart) resumes the controller warm. The process exits cleanly on a `SHUTDOWN` control
//! message, SIGINT or SIGTERM, and dies with its supervisor (`PR_SET_PDEATHSIG`).

use std::time::Duration;

use mrm_protocol::ipc::{self, IpcError};
use mrm_protocol::names::RunIdentity;
use mrm_protocol::ports::JointPorts;
use mrm_protocol::wait::{self, WaitOutcome};
use mrm_protocol::{
    COMMAND_READY, COMMAND_WARM_START, JointCommand, JointMeasurement, JointRestore, RESTORE_RESYNC, RESTORE_WARM, clock,
};

use crate::interface::Controller;

use super::{AgentCore, AgentSpec};

/// What the agent loop computes per measurement: the controller, or an echo for the bare
/// transport benchmark.
pub trait Responder {
    /// The command answering `m`.
    fn respond(&mut self, m: &JointMeasurement, receive_ns: u64) -> JointCommand;
    /// Resume from a checkpoint (warm) or stay cold. Returns whether it resumed warm.
    fn restore(&mut self, restore: &JointRestore) -> bool;
}

impl<C: Controller> Responder for AgentCore<C> {
    fn respond(&mut self, m: &JointMeasurement, receive_ns: u64) -> JointCommand {
        self.command(m, receive_ns)
    }
    fn restore(&mut self, restore: &JointRestore) -> bool {
        if restore.flags & RESTORE_WARM == 0 {
            return false;
        }
        if restore.flags & RESTORE_RESYNC != 0 {
            return match AgentCore::resync(self, restore.checkpoint(), restore.checkpoint_tick) {
                Ok(()) => true,
                Err(e) => {
                    tracing::warn!(joint = self.joint(), "resynchronisation refused, the twin stays as it was: {e}");
                    false
                }
            };
        }
        match AgentCore::restore(self, restore.checkpoint(), restore.checkpoint_tick) {
            Ok(()) => true,
            Err(e) => {
                tracing::warn!(joint = self.joint(), "checkpoint refused, starting cold: {e}");
                false
            }
        }
    }
}

/// The bare-transport responder: answers every measurement at once with a zero torque.
#[derive(Clone, Copy, Debug, Default)]
pub struct Echo {
    /// Joint index.
    pub joint: u32,
}

impl Responder for Echo {
    fn respond(&mut self, m: &JointMeasurement, receive_ns: u64) -> JointCommand {
        JointCommand {
            tick: m.tick,
            joint: self.joint,
            plant_publish_ns: m.plant_publish_ns,
            agent_receive_ns: receive_ns,
            ..Default::default()
        }
    }
    fn restore(&mut self, _: &JointRestore) -> bool {
        false
    }
}

/// Why the agent stopped.
#[derive(Debug)]
pub enum AgentExit {
    /// Shutdown requested (control message or signal).
    Shutdown,
    /// Communication could not be set up.
    Setup(AgentSetupError),
}

/// Why an agent could not join its run.
#[derive(Debug, thiserror::Error)]
pub enum AgentSetupError {
    /// The spec's run id is not a run id.
    #[error("run: {0}")]
    RunId(#[from] mrm_protocol::names::RunIdError),
    /// A node, service or port could not be set up.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// Runs an agent until shutdown. `warm` is reported in the ready message.
pub fn run_agent<R: Responder>(spec: &AgentSpec, responder: &mut R) -> AgentExit {
    match run(spec, responder) {
        Ok(()) => AgentExit::Shutdown,
        Err(e) => AgentExit::Setup(e),
    }
}

fn run<R: Responder>(spec: &AgentSpec, responder: &mut R) -> Result<(), AgentSetupError> {
    let run = RunIdentity::parse(&spec.run_id)?;
    let j = spec.joint;
    let node = ipc::node(&run, &spec.module_slot.process_name(j))?;
    let timeout = Duration::from_secs_f64(spec.startup_timeout_s);
    let JointPorts { inbox, outbox } = JointPorts::open(&node, &run, j, spec.module_slot, timeout)?;
    outbox.send(JointCommand { tick: u64::MAX, joint: j as u32, flags: COMMAND_READY, ..Default::default() });
    tracing::info!(joint = j, "agent ready");

    let spin = Duration::from_micros(spec.spin_us);
    let stamp = || if spec.timestamps { clock::monotonic_ns() } else { 0 };
    let mut warm = false;
    let mut pending: Option<JointMeasurement> = None;
    let mut receive_ns = 0;
    let mut handled: u64 = 0;
    // A hot standby joint's module waits for the plant's restore before its first step.
    let mut restored = !spec.await_restore;
    loop {
        let outcome = wait::wait_until(spec.wait, spin, &inbox.wake, Duration::from_millis(100), || {
            if let Some(r) = ipc::receive_latest(&inbox.restores) {
                warm |= responder.restore(&r);
                restored = true;
            }
            if let Some(m) = ipc::receive_latest(&inbox.measurements) {
                if !restored {
                    return false;
                }
                receive_ns = stamp();
                pending = Some(m);
                return true;
            }
            false
        });
        match outcome {
            WaitOutcome::Terminated => return Ok(()),
            WaitOutcome::Timeout => {
                if inbox.shutdown_requested(j) || wait::termination_requested() {
                    return Ok(());
                }
                continue;
            }
            WaitOutcome::Ready => {}
        }
        let Some(m) = pending.take() else { continue };
        let mut cmd = responder.respond(&m, receive_ns);
        if warm {
            cmd.flags |= COMMAND_WARM_START;
        }
        cmd.agent_send_ns = stamp();
        outbox.send(cmd);
        handled += 1;
        if handled.is_multiple_of(256) && (inbox.shutdown_requested(j) || wait::termination_requested()) {
            return Ok(());
        }
    }
}

/// Entry point of `mrm agent` / `joint-agent`: reads the spec file and runs the controller.
pub fn main_with_spec(spec_path: &std::path::Path, bare: bool) -> std::process::ExitCode {
    let spec = match read_spec(spec_path) {
        Ok(s) => s,
        Err(code) => return code,
    };
    if bare { run_process(&spec, &mut Echo { joint: spec.joint as u32 }) } else { run_process(&spec, &mut AgentCore::new(&spec)) }
}

/// Reads an agent spec file; on failure prints why and returns the exit code (2).
pub(super) fn read_spec(spec_path: &std::path::Path) -> Result<AgentSpec, std::process::ExitCode> {
    let text = std::fs::read_to_string(spec_path).map_err(|e| {
        eprintln!("error: {}: cannot read agent spec: {e}", spec_path.display());
        std::process::ExitCode::from(2)
    })?;
    serde_json::from_str(&text).map_err(|e| {
        eprintln!("error: {}: invalid agent spec: {e}", spec_path.display());
        std::process::ExitCode::from(2)
    })
}

/// Runs `responder` as `spec`'s joint module until shutdown: termination handler, real-time
/// requests, the agent loop; the process's exit code.
pub(super) fn run_process<R: Responder>(spec: &AgentSpec, responder: &mut R) -> std::process::ExitCode {
    wait::install_termination_handler();
    let _span = tracing::info_span!("agent", run = %spec.run_id, joint = spec.joint, name = %spec.name).entered();
    for r in mrm_protocol::rt::apply(&spec.rt, &spec.rt.agent_cpus) {
        tracing::warn!(joint = spec.joint, "real-time request refused: {r}");
        eprintln!("warning: agent {}: real-time request refused: {r}", spec.joint);
    }
    match run_agent(spec, responder) {
        AgentExit::Shutdown => std::process::ExitCode::SUCCESS,
        AgentExit::Setup(e) => {
            eprintln!("error: agent {}: {e}", spec.joint);
            std::process::ExitCode::from(1)
        }
    }
}
