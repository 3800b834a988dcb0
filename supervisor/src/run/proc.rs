//! The processes a distributed run supervises: local children, and agents that a host daemon
//! runs on another machine (`[[joint]] host`). Both are polled, signalled and stopped the
//! same way, so the restart policy and the fault plan do not care where an agent runs.

use std::process::ExitStatus;
use std::time::Duration;
#[cfg(feature = "zenoh")]
use std::time::Instant;

use super::spawn::RunChild;

/// One supervised process.
pub(super) enum Proc {
    /// A child of this supervisor.
    Local(RunChild),
    /// A joint module's agent on its host (a joint's, or its hot standby twin's).
    #[cfg(feature = "zenoh")]
    Remote {
        /// `agent-J` (a twin: `agent-Jb`).
        name: String,
        /// The module.
        module: crate::remote::ModuleId,
        /// The run's hosts.
        hosts: crate::remote::hosts::Directory,
    },
}

impl Proc {
    /// `plant` or `agent-J`.
    pub fn name(&self) -> &str {
        match self {
            Proc::Local(c) => &c.name,
            #[cfg(feature = "zenoh")]
            Proc::Remote { name, .. } => name,
        }
    }

    /// The process id on this machine (`None` for a remote agent).
    pub fn local_pid(&self) -> Option<u32> {
        match self {
            Proc::Local(c) => Some(c.pid()),
            #[cfg(feature = "zenoh")]
            Proc::Remote { .. } => None,
        }
    }

    /// Where it runs and with which pid, for the log: `pid 123` or `pid 456 on host arm-b`.
    pub fn place(&self) -> String {
        match self {
            Proc::Local(c) => format!("pid {}", c.pid()),
            #[cfg(feature = "zenoh")]
            Proc::Remote { module, hosts, .. } => {
                let h = hosts.borrow();
                match h.pid(*module) {
                    Some(p) => format!("pid {p} on host {}", h.host_of(*module)),
                    None => format!("on host {}", h.host_of(*module)),
                }
            }
        }
    }

    /// Its exit status once it is gone (a lost host counts as a SIGKILL).
    pub fn poll(&mut self) -> Option<ExitStatus> {
        match self {
            Proc::Local(c) => c.poll(),
            #[cfg(feature = "zenoh")]
            Proc::Remote { module, hosts, .. } => {
                let mut h = hosts.borrow_mut();
                h.poll();
                h.exit_status(*module)
            }
        }
    }

    /// Sends a signal (a remote agent's through its host daemon).
    pub fn signal(&self, signal: libc::c_int) {
        match self {
            Proc::Local(c) => c.signal(signal),
            #[cfg(feature = "zenoh")]
            Proc::Remote { module, hosts, .. } => hosts.borrow().signal(*module, signal),
        }
    }

    /// Waits up to `timeout` for it to exit, then kills it.
    pub fn stop(&mut self, timeout: Duration) -> ExitStatus {
        match self {
            Proc::Local(c) => c.stop(timeout),
            #[cfg(feature = "zenoh")]
            Proc::Remote { module, hosts, .. } => {
                use std::os::unix::process::ExitStatusExt;
                if hosts.borrow().is_pending(*module) {
                    // Never started: its host did not come back.
                    return ExitStatus::from_raw(libc::SIGKILL);
                }
                let deadline = Instant::now() + timeout;
                while Instant::now() < deadline {
                    if let Some(s) = self.poll() {
                        return s;
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                self.signal(libc::SIGKILL);
                let deadline = Instant::now() + Duration::from_secs(1);
                while Instant::now() < deadline {
                    if let Some(s) = self.poll() {
                        return s;
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                ExitStatus::from_raw(libc::SIGKILL)
            }
        }
    }

    /// The last lines of its log (a remote agent's as its host reported them, or why it is
    /// gone).
    pub fn log_tail(&self, lines: usize) -> String {
        match self {
            Proc::Local(c) => c.log_tail(lines),
            #[cfg(feature = "zenoh")]
            Proc::Remote { module, hosts, .. } => hosts.borrow().exit_detail(*module),
        }
    }
}
