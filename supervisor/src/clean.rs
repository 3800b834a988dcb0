//! Run locks and leftover iceoryx2 resources.
//!
//! Every run holds an exclusive `flock` on `/tmp/mrm-<uid>/locks/<run id>.lock` for as long as
//! its supervisor lives. A lock that can be taken belongs to a dead run. `mrm clean` (and every
//! `mrm run` before it starts) removes the iceoryx2 resources of dead runs — found by their
//! per-run file prefix `mrm<id>_` — and their locks; it never touches a run whose lock is held.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use iceoryx2::node::{Node, NodeState};
use iceoryx2::prelude::{CallbackProgression, ipc};
use mrm_protocol::names::{RESOURCE_PREFIX, RunIdentity};

/// Where run locks live.
pub fn lock_dir() -> PathBuf {
    // SAFETY: getuid has no preconditions.
    let uid = unsafe { libc::getuid() };
    std::env::temp_dir().join(format!("mrm-{uid}")).join("locks")
}

/// Directories where iceoryx2 puts files (shared memory and its root path).
pub fn resource_dirs() -> Vec<PathBuf> {
    let mut v = vec![PathBuf::from("/dev/shm")];
    let cfg = iceoryx2::config::Config::default();
    v.push(PathBuf::from(cfg.global.root_path().to_string()));
    v
}

/// A held run lock; released on drop.
#[derive(Debug)]
pub struct RunLock {
    file: File,
    path: PathBuf,
}

/// An exclusive lock on `file` without waiting (`flock` on Linux, via std).
fn try_lock(file: &File) -> bool {
    file.try_lock().is_ok()
}

impl RunLock {
    /// Takes the lock of `run` (fails if held).
    pub fn acquire(run: &RunIdentity, run_dir: &Path) -> std::io::Result<RunLock> {
        let dir = lock_dir();
        std::fs::create_dir_all(&dir)?;
        let path = dir.join(format!("{}.lock", run.id()));
        let mut file = std::fs::OpenOptions::new().create(true).truncate(false).read(true).write(true).open(&path)?;
        if !try_lock(&file) {
            return Err(std::io::Error::other(format!("{} is held by another process", path.display())));
        }
        file.set_len(0)?;
        writeln!(file, "{{\"pid\": {}, \"run_dir\": {:?}}}", std::process::id(), run_dir.display().to_string())?;
        Ok(RunLock { file, path })
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        let _ = &self.file;
    }
}

/// What `mrm clean` found and did.
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize)]
pub struct CleanReport {
    /// Runs whose lock is held (left alone).
    pub live_runs: Vec<String>,
    /// Dead runs whose resources were (or would be) removed.
    pub dead_runs: Vec<String>,
    /// Files removed (or that would be).
    pub files: Vec<String>,
}

/// The run id of a resource file name `mrm<id>_...`.
fn run_id_of(file_name: &str) -> Option<&str> {
    let rest = file_name.strip_prefix(RESOURCE_PREFIX)?;
    let end = rest.find('_')?;
    let id = &rest[..end];
    RunIdentity::parse(id).ok().map(|_| id)
}

fn resource_files() -> Vec<(String, PathBuf)> {
    let mut out = Vec::new();
    for dir in resource_dirs() {
        let mut stack = vec![dir];
        while let Some(d) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&d) else { continue };
            for e in entries.flatten() {
                let p = e.path();
                let name = e.file_name().to_string_lossy().to_string();
                if let Some(id) = run_id_of(&name) {
                    out.push((id.to_string(), p));
                } else if p.is_dir() {
                    stack.push(p);
                }
            }
        }
    }
    out
}

fn lock_is_held(id: &str) -> bool {
    let path = lock_dir().join(format!("{id}.lock"));
    match std::fs::OpenOptions::new().read(true).write(true).open(&path) {
        Ok(f) => !try_lock(&f),
        Err(_) => false,
    }
}

/// Removes the iceoryx2 resources of a run that is over (its nodes are dead): stale node and
/// service resources through iceoryx2, then any file left with the run's prefix.
pub fn remove_run_resources(run: &RunIdentity) -> Vec<String> {
    let config = run.iceoryx_config();
    let _ = Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Dead(dead) = state {
            let _ = dead.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
    let mut removed = Vec::new();
    for (id, path) in resource_files() {
        if id == run.id() {
            let ok = if path.is_dir() { std::fs::remove_dir_all(&path).is_ok() } else { std::fs::remove_file(&path).is_ok() };
            if ok {
                removed.push(path.display().to_string());
            }
        }
    }
    removed
}

/// Finds runs and removes the resources and locks of dead ones (`dry_run`: only report).
pub fn clean(dry_run: bool) -> CleanReport {
    let mut report = CleanReport::default();
    let mut ids: std::collections::BTreeSet<String> = resource_files().into_iter().map(|(id, _)| id).collect();
    if let Ok(entries) = std::fs::read_dir(lock_dir()) {
        for e in entries.flatten() {
            if let Some(id) = e.file_name().to_string_lossy().strip_suffix(".lock") {
                ids.insert(id.to_string());
            }
        }
    }
    for id in ids {
        let Ok(run) = RunIdentity::parse(&id) else { continue };
        if lock_is_held(&id) {
            report.live_runs.push(id);
            continue;
        }
        if dry_run {
            report.files.extend(resource_files().into_iter().filter(|(i, _)| *i == id).map(|(_, p)| p.display().to_string()));
        } else {
            report.files.extend(remove_run_resources(&run));
            let _ = std::fs::remove_file(lock_dir().join(format!("{id}.lock")));
        }
        report.dead_runs.push(id);
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_read_from_resource_names() {
        assert_eq!(run_id_of("mrmab12cd_foo"), Some("ab12cd"));
        assert_eq!(run_id_of("iox2_foo"), None);
        assert_eq!(run_id_of("mrm_x"), None);
    }
}
