//! A module program on a remote host: the remote agent starts the program of the host's allow
//! list and relays to it over this machine's shared memory, as a one-joint plant would.
//!
//! The bridge creates the joint's services under a run identity of its own (so a daemon on the
//! supervisor's machine never meets the run's services), writes the program's spec with that
//! identity, starts the program (`MRM_AGENT_SPEC`, its output in `logs/module-<j>.log` beside
//! the agent's), waits for its ready command, and then hands each measurement and restore to it
//! and returns its command. The program dies with the bridge (`PR_SET_PDEATHSIG`); the bridge
//! ends when the program exits (its log's last lines go to the agent's log, which the daemon
//! reports).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use joint_agent::agent::AgentSpec;
use mrm_protocol::ipc;
use mrm_protocol::names::RunIdentity;
use mrm_protocol::ports::PlantPorts;
use mrm_protocol::wait;
use mrm_protocol::{COMMAND_READY, JointCommand, JointMeasurement, JointRestore};

use super::RemoteError;
use crate::run::spawn::{self, RunChild};

/// The relay to a local module program.
pub struct ProgramBridge {
    run: RunIdentity,
    joint: usize,
    ports: PlantPorts,
    _node: iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
    child: RunChild,
    wait: mrm_protocol::wait::WaitStrategy,
    spin: Duration,
}

/// Why a measurement got no command.
pub enum NoCommand {
    /// None within the time allowed (the plant's watchdog and fallback deal with it).
    Late,
    /// The program exited.
    Exited(String),
}

impl ProgramBridge {
    /// Starts `argv` as joint `spec.joint`'s module, its spec and log under `dir`, and waits
    /// up to the spec's start-up timeout for its ready command.
    pub fn start(spec: &AgentSpec, argv: &[String], dir: &Path) -> Result<ProgramBridge, RemoteError> {
        let fail = |what: String| RemoteError::Module(format!("module program `{}`: {what}", argv.join(" ")));
        let run = RunIdentity::unique();
        let j = spec.joint;
        let node = ipc::node(&run, &format!("bridge-{j}")).map_err(|e| fail(e.to_string()))?;
        let ports = PlantPorts::create(&node, &run, j + 1, &[]).map_err(|e| fail(e.to_string()))?;
        let mut local = spec.clone();
        local.run_id = run.id().to_string();
        local.module_program = None;
        let spec_path = dir.join(format!("joint_{j}_module.json"));
        std::fs::write(&spec_path, serde_json::to_string_pretty(&local).expect("an agent spec serialises"))
            .map_err(|e| fail(format!("{}: {e}", spec_path.display())))?;
        let log = module_log(dir, j);
        if let Some(parent) = log.parent() {
            let _ = std::fs::create_dir_all(parent);
        }
        let spec_arg = spec_path.to_string_lossy().into_owned();
        let args: Vec<&str> = argv[1..].iter().map(String::as_str).collect();
        let child = RunChild::spawn(
            &format!("module-{j}"),
            Path::new(&argv[0]),
            &args,
            &[(mrm_protocol::module::SPEC_ENV, spec_arg.as_str())],
            &log,
            None,
        )
        .map_err(|e| fail(format!("cannot start: {e}")))?;
        let mut bridge = ProgramBridge {
            run,
            joint: j,
            ports,
            _node: node,
            child,
            wait: spec.wait,
            spin: Duration::from_micros(spec.spin_us),
        };
        let deadline = Instant::now() + Duration::from_secs_f64(spec.startup_timeout_s);
        loop {
            if let Some(c) = ipc::receive_latest(&bridge.ports.commands[j])
                && c.flags & COMMAND_READY != 0
            {
                return Ok(bridge);
            }
            if let Some(s) = bridge.child.poll() {
                return Err(fail(format!("exited at start ({}):\n{}", spawn::describe(s), bridge.child.log_tail(12))));
            }
            if Instant::now() > deadline {
                return Err(fail(format!("not ready within {} s:\n{}", spec.startup_timeout_s, bridge.child.log_tail(12))));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Hands a restore to the program.
    pub fn restore(&self, r: &JointRestore) {
        ipc::send(&self.ports.restores[self.joint], *r);
    }

    /// Hands `m` to the program and waits for its command for `m.tick` (up to `timeout`).
    pub fn respond(&mut self, m: &JointMeasurement, timeout: Duration) -> Result<JointCommand, NoCommand> {
        let j = self.joint;
        ipc::send(&self.ports.measurements[j], *m);
        let _ = self.ports.agent_wake[j].notify();
        let listener = self.ports.plant_wake.take().expect("the plant-wake listener is held between calls");
        let mut answer = None;
        let outcome = wait::wait_until(self.wait, self.spin, &listener, timeout, || {
            // The newest command, if it answers this measurement (older ones are late answers).
            if let Some(c) = ipc::receive_latest(&self.ports.commands[j]).filter(|c| c.tick != u64::MAX && c.tick >= m.tick) {
                answer = Some(c);
            }
            answer.is_some()
        });
        self.ports.plant_wake = Some(listener);
        match (outcome, answer) {
            (_, Some(c)) => Ok(c),
            _ => match self.child.poll() {
                Some(s) => Err(NoCommand::Exited(format!("{}:\n{}", spawn::describe(s), self.child.log_tail(12)))),
                None => Err(NoCommand::Late),
            },
        }
    }

    /// Whether the program exited, and how.
    pub fn exited(&mut self) -> Option<String> {
        self.child.poll().map(|s| format!("{}:\n{}", spawn::describe(s), self.child.log_tail(12)))
    }
}

impl Drop for ProgramBridge {
    fn drop(&mut self) {
        self.child.signal(libc::SIGCONT);
        self.child.signal(libc::SIGTERM);
        self.child.stop(Duration::from_secs(2));
        crate::clean::remove_run_resources(&self.run);
    }
}

/// `logs/module-<j>.log` beside the agent's spec directory.
pub fn module_log(dir: &Path, joint: usize) -> PathBuf {
    dir.join("logs").join(format!("module-{joint}.log"))
}
