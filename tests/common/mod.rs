//! Helpers for the end-to-end tests: run `mrm`, find a run's processes and resources.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// The `mrm` binary under test.
pub fn mrm() -> &'static str {
    env!("CARGO_BIN_EXE_mrm")
}

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// A fresh, empty, unique directory under the system temp dir, removed when the test that made
/// it passes (kept when it fails, for a look at the run). Derefs to its path.
pub fn temp_dir(label: &str) -> TempDir {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let d = std::env::temp_dir().join(format!("mrm-test-{}-{}-{label}", std::process::id(), N.fetch_add(1, Ordering::Relaxed)));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    TempDir(d)
}

/// See [`temp_dir`]: a test's scratch directory, gone after a passing test. Runs write hundreds of
/// megabytes; kept, they filled the disk of a machine that ran the suite a few dozen times.
pub struct TempDir(PathBuf);

impl std::ops::Deref for TempDir {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.0
    }
}

impl AsRef<Path> for TempDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for TempDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Runs `mrm args...` to completion.
pub fn run(args: &[&str]) -> Output {
    Command::new(mrm()).args(args).output().expect("run mrm")
}

/// `mrm run CONFIG --out DIR -q extra...`; returns the output.
pub fn run_config(config: &str, out: &Path, extra: &[&str]) -> Output {
    let cfg = repo().join("configs").join(config);
    let mut args = vec!["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"];
    args.extend_from_slice(extra);
    run(&args)
}

/// The (q, qd, applied torque) bits of every tick and joint of a run's `ticks.bin`: what a
/// hot standby takeover must leave as the fault-free run has it.
pub fn trajectory(dir: &Path) -> Vec<[u64; 3]> {
    let (_, records, truncated) = mrm_protocol::record::read_log(&dir.join("ticks.bin")).unwrap();
    assert!(!truncated);
    records.iter().flat_map(|r| r.joints.iter().map(|j| [j.q.to_bits(), j.qd.to_bits(), j.tau_applied.to_bits()])).collect()
}

/// paper_2dof for `duration` s without faults, all local: its directory and the trajectory a
/// hot standby takeover must leave as it is.
pub fn fault_free(label: &str, duration: &str) -> (TempDir, Vec<[u64; 3]>) {
    let dir = temp_dir(label);
    let o = run_config("paper_2dof.toml", &dir, &["--duration", duration, "--no-csv"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = trajectory(&dir);
    (dir, t)
}

/// A run's hot standby events and what a joint's service loses, as (tick, event): takeovers,
/// twins up, down and diverged, fallback starts, joints declared down.
pub fn standby_events(dir: &Path) -> Vec<(u64, mrm_protocol::events::RunEvent)> {
    use mrm_protocol::events::RunEvent;
    mrm_protocol::events::read_events(dir)
        .into_iter()
        .filter(|e| {
            matches!(
                e.event,
                RunEvent::StandbyTakeover { .. }
                    | RunEvent::StandbyUp { .. }
                    | RunEvent::StandbyDown { .. }
                    | RunEvent::StandbyDiverged { .. }
                    | RunEvent::FallbackStart { .. }
                    | RunEvent::JointDown { .. }
            )
        })
        .map(|e| (e.tick.unwrap_or(0), e.event))
        .collect()
}

/// The summary of a run directory.
pub fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary.json")).unwrap()
}

/// The run id of a run directory (from its event log).
pub fn run_id(dir: &Path) -> String {
    mrm_protocol::events::read_events(dir)
        .into_iter()
        .find_map(|e| match e.event {
            mrm_protocol::events::RunEvent::RunStarted { run_id, .. } => Some(run_id),
            _ => None,
        })
        .expect("a run_started event")
}

/// Processes whose command line mentions `needle` (a run directory).
pub fn processes_mentioning(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        if pid == std::process::id() {
            continue;
        }
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(needle) {
                // Zombies still have a cmdline only briefly; check the state.
                let stat = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
                if !stat.contains(") Z ") {
                    out.push(pid);
                }
            }
        }
    }
    out
}

/// iceoryx2 files of a run (shared memory and the iceoryx2 root).
pub fn resources_of(run_id: &str) -> Vec<PathBuf> {
    let prefix = format!("mrm{run_id}_");
    let mut out = Vec::new();
    let mut stack = vec![PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                out.push(e.path());
            } else if e.path().is_dir() {
                stack.push(e.path());
            }
        }
    }
    out
}

/// Asserts that nothing of the run in `dir` is left: no process, no iceoryx2 file.
pub fn assert_nothing_left(dir: &Path) {
    let id = run_id(dir);
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        let procs = processes_mentioning(dir.to_str().unwrap());
        let files = resources_of(&id);
        if procs.is_empty() && files.is_empty() {
            return;
        }
        if Instant::now() > deadline {
            panic!("run {id} left processes {procs:?} and resources {files:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits until `events.jsonl` of `dir` has an event of `kind`.
pub fn wait_for_event(dir: &Path, kind: &str, timeout: Duration) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Ok(text) = std::fs::read_to_string(dir.join("events.jsonl"))
            && text.lines().any(|l| l.contains(&format!("\"kind\":\"{kind}\"")))
        {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    false
}

/// The pid of a child process of a run, from its `process_started` event.
pub fn child_pid(dir: &Path, name: &str) -> Option<u32> {
    mrm_protocol::events::read_events(dir).into_iter().find_map(|e| match e.event {
        mrm_protocol::events::RunEvent::ProcessStarted { process, pid, .. } if process == name => pid,
        _ => None,
    })
}

/// Serialises the tests of one test binary that start runs: on a 2-core machine, parallel runs
/// would distort each other's timing (realtime deadlines) for no gain.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Whether python3 can import `modules` (comma-separated); when it cannot, the test says it is
/// skipped, unless MRM_REQUIRE_PYTHON is set (`.ci/run` installs the packages and sets it):
/// then it fails.
pub fn python_has(modules: &str) -> bool {
    let ok =
        Command::new("python3").args(["-c", &format!("import {modules}")]).output().map(|o| o.status.success()).unwrap_or(false);
    if !ok {
        assert!(std::env::var("MRM_REQUIRE_PYTHON").is_err(), "MRM_REQUIRE_PYTHON is set but `import {modules}` fails");
        eprintln!("skipped: python3 cannot import {modules} (.ci/run installs the packages the tests need)");
    }
    ok
}
