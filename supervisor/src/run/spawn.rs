//! Child processes of a run: each in its own process group (a terminal's Ctrl-C reaches only
//! the supervisor, which stops the run in order), with `PR_SET_PDEATHSIG = SIGKILL` so that
//! they die with the supervisor even if it is SIGKILLed, and stdout/stderr captured in
//! `logs/<name>.log`.

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// A child process of the run.
#[derive(Debug)]
pub struct RunChild {
    /// `plant` or `agent-<i>`.
    pub name: String,
    /// The process.
    pub child: Child,
    /// Its log file.
    pub log: PathBuf,
    /// Its exit status once reaped.
    pub exited: Option<ExitStatus>,
}

impl RunChild {
    /// Spawns `exe args...` with `envs` added to its environment and its output to `log`,
    /// pinned to `cpus` when given.
    pub fn spawn(
        name: &str,
        exe: &Path,
        args: &[&str],
        envs: &[(&str, &str)],
        log: &Path,
        cpus: Option<&[usize]>,
    ) -> std::io::Result<RunChild> {
        let out = File::create(log)?;
        let err = out.try_clone()?;
        let mut cmd = Command::new(exe);
        cmd.args(args)
            .envs(envs.iter().copied())
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .env("MRM_PARENT_PID", std::process::id().to_string());
        // Its own process group: a terminal's Ctrl-C reaches only the supervisor.
        cmd.process_group(0);
        // SAFETY: only async-signal-safe calls (prctl, sched_setaffinity) between fork and exec;
        // the CPU set is built before the fork.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        let pin = match cpus {
            Some(list) if !list.is_empty() => {
                for &c in list.iter().filter(|&&c| c < libc::CPU_SETSIZE as usize) {
                    unsafe { libc::CPU_SET(c, &mut set) };
                }
                true
            }
            _ => false,
        };
        unsafe {
            cmd.pre_exec(move || {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong, 0, 0, 0);
                if pin {
                    libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
                }
                Ok(())
            });
        }
        let child = cmd.spawn()?;
        Ok(RunChild { name: name.to_string(), child, log: log.to_path_buf(), exited: None })
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Reaps the child if it exited; returns its status then.
    pub fn poll(&mut self) -> Option<ExitStatus> {
        if self.exited.is_none()
            && let Ok(Some(s)) = self.child.try_wait()
        {
            self.exited = Some(s);
        }
        self.exited
    }

    /// Sends a signal to the child's process group.
    pub fn signal(&self, signal: libc::c_int) {
        if self.exited.is_none() {
            // SAFETY: kill on our own child's process group.
            unsafe { libc::kill(-(self.child.id() as libc::pid_t), signal) };
        }
    }

    /// Waits up to `timeout` for the child to exit, then kills it.
    pub fn stop(&mut self, timeout: Duration) -> ExitStatus {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Some(s) = self.poll() {
                return s;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        self.signal(libc::SIGKILL);
        let s = self.child.wait().expect("wait on a killed child");
        self.exited = Some(s);
        s
    }

    /// The last lines of the child's log, for error messages.
    pub fn log_tail(&self, lines: usize) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let all: Vec<&str> = text.lines().collect();
        all[all.len().saturating_sub(lines)..].join("\n")
    }
}

/// Describes an exit status ("exit code 3", "killed by signal 9").
pub fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "unknown exit".into(),
    }
}
