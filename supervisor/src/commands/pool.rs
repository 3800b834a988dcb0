//! One job pool for `mrm sweep` and `mrm campaign`: child `mrm run` processes, at most `jobs`
//! at a time, with one interrupt behaviour. On SIGINT/SIGTERM the running children stop like an
//! interrupted `mrm run` (SIGTERM: their plant flushes its log, their summary says
//! `interrupted`), and are SIGKILLed only if one hangs for 10 s; the jobs not started are
//! dropped.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How a pool ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoolEnd {
    /// Every job ran.
    Finished,
    /// SIGINT/SIGTERM: the running jobs were stopped, the rest never started.
    Interrupted,
}

/// How long an interrupted child has to stop before it is killed.
const STOP_GRACE: Duration = Duration::from_secs(10);

/// A job's command could not be started.
#[derive(Debug, thiserror::Error)]
#[error("cannot start a run ({program}): {source}")]
pub struct StartError {
    /// The program.
    pub program: String,
    /// The operating system's reason.
    pub source: std::io::Error,
}

/// Runs `jobs` (a label and the command of each, started in order) at most `parallel` at a
/// time; `finished(label, exit code)` is called as each ends (`None`: killed by a signal). On
/// interruption the jobs that were running are stopped and not reported.
/// Fails only if a command cannot be started.
pub fn run<T>(jobs: Vec<(T, Command)>, parallel: usize, mut finished: impl FnMut(T, Option<i32>)) -> Result<PoolEnd, StartError> {
    let mut pending = jobs.into_iter();
    let mut active: Vec<(T, Child)> = Vec::new();
    loop {
        while active.len() < parallel.max(1)
            && let Some((label, mut cmd)) = pending.next()
        {
            let child = cmd
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .map_err(|source| StartError { program: cmd.get_program().to_string_lossy().into(), source })?;
            active.push((label, child));
        }
        if active.is_empty() {
            return Ok(PoolEnd::Finished);
        }
        let mut k = 0;
        while k < active.len() {
            if let Ok(Some(status)) = active[k].1.try_wait() {
                let (label, _) = active.swap_remove(k);
                finished(label, status.code());
            } else {
                k += 1;
            }
        }
        if mrm_protocol::wait::termination_requested() {
            stop(&mut active);
            return Ok(PoolEnd::Interrupted);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn stop<T>(active: &mut [(T, Child)]) {
    for (_, child) in active.iter() {
        // SAFETY: kill(2) on a child we spawned and have not reaped.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    }
    let deadline = Instant::now() + STOP_GRACE;
    for (_, child) in active.iter_mut() {
        while child.try_wait().ok().flatten().is_none() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        if child.try_wait().ok().flatten().is_none() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_job_runs_once_at_most_parallel_at_a_time_and_reports_its_exit_code() {
        let jobs: Vec<(usize, Command)> = (0..5)
            .map(|i| {
                let mut c = Command::new("sh");
                c.arg("-c").arg(format!("sleep 0.05; exit {i}"));
                (i, c)
            })
            .collect();
        let mut seen = Vec::new();
        let started = Instant::now();
        assert_eq!(run(jobs, 2, |i, code| seen.push((i, code))).unwrap(), PoolEnd::Finished);
        seen.sort();
        assert_eq!(seen, (0..5).map(|i| (i, Some(i as i32))).collect::<Vec<_>>());
        assert!(started.elapsed() >= Duration::from_millis(150), "2 at a time: at least 3 rounds of 50 ms");
        let missing = vec![((), Command::new("/nonexistent/mrm"))];
        assert!(run(missing, 1, |_, _| {}).is_err());
    }
}
