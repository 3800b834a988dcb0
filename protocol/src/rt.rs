//! Real-time scheduling of a process: SCHED_FIFO, locked memory and CPU affinity.
//!
//! Each process applies its own [`RtRequest`] first thing ([`apply`]); memory locks are not
//! inherited across `exec`, so the supervisor cannot do it for them. What was granted is then
//! observed from outside by the supervisor ([`observe`], from `sched_getscheduler`,
//! `sched_getaffinity` and `/proc/<pid>/status`), so the run's report says what was really in
//! effect, not what was asked for.

use serde::{Deserialize, Serialize};

/// What a process asks for (`[runtime.rt]`; everything off by default).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RtRequest {
    /// SCHED_FIFO priority 1..=99 (default: none, the normal SCHED_OTHER scheduler). Needs
    /// CAP_SYS_NICE or an `rtprio` limit.
    #[serde(default)]
    pub fifo_priority: Option<u8>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`: no page faults in the loop (needs CAP_IPC_LOCK or a
    /// large enough `memlock` limit).
    #[serde(default)]
    pub lock_memory: bool,
    /// CPUs of the plant process (default: any).
    #[serde(default)]
    pub plant_cpus: Vec<usize>,
    /// CPUs of every agent process (default: any).
    #[serde(default)]
    pub agent_cpus: Vec<usize>,
}

impl RtRequest {
    /// Whether anything is asked for.
    pub fn is_empty(&self) -> bool {
        self.fifo_priority.is_none() && !self.lock_memory && self.plant_cpus.is_empty() && self.agent_cpus.is_empty()
    }
    /// What `--rt` asks for: SCHED_FIFO priority 80, locked memory, the plant alone on CPU 0
    /// and the agents on the other CPUs (all CPUs on a one-CPU machine).
    pub fn recommended() -> RtRequest {
        let n = online_cpus();
        RtRequest {
            fifo_priority: Some(80),
            lock_memory: true,
            plant_cpus: vec![0],
            agent_cpus: if n > 1 { (1..n).collect() } else { vec![0] },
        }
    }
}

/// What [`apply`] could not get, one message per refused request (empty: all granted).
pub fn apply(request: &RtRequest, cpus: &[usize]) -> Vec<String> {
    let mut refused = Vec::new();
    if request.lock_memory {
        // SAFETY: mlockall has no memory-safety preconditions.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            refused.push(format!("mlockall: {}", std::io::Error::last_os_error()));
        }
    }
    if let Some(&c) = cpus.iter().find(|&&c| c >= libc::CPU_SETSIZE as usize) {
        refused.push(format!("CPU {c}: beyond the {} CPUs a CPU set holds", libc::CPU_SETSIZE));
    } else if !cpus.is_empty() {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes inside it (every
        // index is below CPU_SETSIZE, checked above).
        let r = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &c in cpus {
                libc::CPU_SET(c, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if r != 0 {
            refused.push(format!("sched_setaffinity {cpus:?}: {}", std::io::Error::last_os_error()));
        }
    }
    if let Some(p) = request.fifo_priority {
        let param = libc::sched_param { sched_priority: p as libc::c_int };
        // SAFETY: plain syscall on this process with a valid sched_param.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            refused.push(format!("SCHED_FIFO priority {p}: {}", std::io::Error::last_os_error()));
        }
    }
    refused
}

/// The scheduling state of a process, as the kernel reports it.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RtState {
    /// `SCHED_OTHER`, `SCHED_FIFO`, `SCHED_RR`, ... or `unknown`.
    pub policy: String,
    /// Real-time priority (0 under SCHED_OTHER).
    pub priority: i32,
    /// CPUs the process may run on.
    pub cpus: Vec<usize>,
    /// Locked memory (`VmLck`), kB.
    pub locked_kb: u64,
}

/// Observes the scheduling state of `pid` (`None` if it is gone).
pub fn observe(pid: u32) -> Option<RtState> {
    let pid = pid as libc::pid_t;
    // SAFETY: plain syscalls with valid out-pointers.
    let (policy, priority, cpus) = unsafe {
        let policy = libc::sched_getscheduler(pid);
        if policy < 0 {
            return None;
        }
        let mut param = libc::sched_param { sched_priority: 0 };
        libc::sched_getparam(pid, &mut param);
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        let mut cpus = Vec::new();
        if libc::sched_getaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &mut set) == 0 {
            for c in 0..libc::CPU_SETSIZE as usize {
                if libc::CPU_ISSET(c, &set) {
                    cpus.push(c);
                }
            }
        }
        (policy, param.sched_priority, cpus)
    };
    let policy = match policy {
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        _ => "unknown",
    }
    .to_string();
    let locked_kb = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmLck:")).and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        })
        .unwrap_or(0);
    Some(RtState { policy, priority, cpus, locked_kb })
}

/// The aggregate CPU time counters of `/proc/stat` (clock ticks): `(total, steal)`.
pub fn cpu_times() -> Option<(u64, u64)> {
    let text = std::fs::read_to_string("/proc/stat").ok()?;
    let line = text.lines().find(|l| l.starts_with("cpu "))?;
    let v: Vec<u64> = line.split_whitespace().skip(1).filter_map(|x| x.parse().ok()).collect();
    // user nice system idle iowait irq softirq steal [guest guest_nice] (guest is inside user).
    let total: u64 = v.iter().take(8).sum();
    Some((total, *v.get(7)?))
}

/// The share of CPU time the hypervisor stole between two [`cpu_times`] readings, %.
pub fn steal_percent(before: Option<(u64, u64)>, after: Option<(u64, u64)>) -> Option<f64> {
    let ((t0, s0), (t1, s1)) = (before?, after?);
    let dt = t1.checked_sub(t0)?;
    (dt > 0).then(|| 100.0 * s1.saturating_sub(s0) as f64 / dt as f64)
}

/// CPUs this machine has online.
pub fn online_cpus() -> usize {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if n < 1 { 1 } else { n as usize }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observing_this_process_reports_its_policy_and_cpus() {
        let s = observe(std::process::id()).expect("this process exists");
        assert_eq!(s.policy, "SCHED_OTHER");
        assert!(!s.cpus.is_empty());
    }

    #[test]
    fn an_empty_request_changes_nothing() {
        assert!(RtRequest::default().is_empty());
        assert!(apply(&RtRequest::default(), &[]).is_empty());
    }
}
