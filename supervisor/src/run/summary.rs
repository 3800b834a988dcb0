//! `summary.json`: what a run did, computed from the run log and the plant's counters.

use mrm_protocol::record::{RecordFileError, TickRecord, status};
use plant_sim::model::JointLimits;
use plant_sim::runtime::engine::JointCounters;
use serde::{Deserialize, Serialize};

/// Per-joint metrics.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct JointSummary {
    /// Joint name.
    pub name: String,
    /// RMS of `q - q_des` over the logged ticks, rad.
    pub rms_error_rad: f64,
    /// Largest `|q - q_des|`, rad.
    pub max_abs_error_rad: f64,
    /// Largest `|tau_applied|` (motor side), N m.
    pub peak_torque_nm: f64,
    /// RMS of `tau_applied`, N m.
    pub rms_torque_nm: f64,
    /// Realtime ticks whose command missed its deadline.
    pub deadline_misses: u64,
    /// Ticks in fallback (hold or safe action).
    pub fallback_ticks: u64,
    /// Commands rejected by the plant.
    pub rejected_commands: u64,
    /// Ticks with the applied torque saturated.
    pub saturated_ticks: u64,
    /// Ticks whose command arrived and was applied.
    pub applied_ticks: u64,
    /// Times the joint's agent was restarted.
    pub restarts: u32,
    /// Realtime, hot standby: times the twin was resynchronised with the active module's
    /// checkpoint (`standby_resynced` events; docs/faults.md, "Hot standby").
    #[serde(default)]
    pub standby_resyncs: u64,
    /// Ticks with `q` outside the joint's position limits (URDF `<limit lower upper>`).
    #[serde(default)]
    pub ticks_beyond_position_limit: u64,
    /// Ticks with `|qd|` above the joint's velocity limit (URDF `<limit velocity>`).
    #[serde(default)]
    pub ticks_beyond_velocity_limit: u64,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Every planned tick ran.
    #[default]
    Completed,
    /// A process failed, a restart budget ran out, or the log could not be read.
    Failed,
    /// A signal (SIGINT, SIGTERM) stopped it.
    Interrupted,
    /// The disk filled up: the log holds the ticks before (`ticks`), the run itself went on.
    DiskFull,
    /// The run has not finished: the stand-in `summary.json` written at its start. Still there
    /// after the run, it means the supervisor died (SIGKILL, a crash) before writing the real one.
    Running,
}

impl std::fmt::Display for RunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&mrm_protocol::config_text(self))
    }
}

/// `rt` of the summary: what `[runtime.rt]` asked for and what each process got.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RtSection {
    /// `[runtime.rt]` as resolved.
    pub requested: mrm_protocol::rt::RtRequest,
    /// What the kernel reports for each process after start-up.
    pub processes: Vec<RtProcess>,
    /// Requests the plant's kernel refused.
    pub plant_refused: Vec<String>,
}

/// One process's scheduling state.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RtProcess {
    /// `plant` or `agent-<joint index>`.
    pub process: String,
    /// Policy, priority, CPUs, locked memory.
    #[serde(flatten)]
    pub state: mrm_protocol::rt::RtState,
}

/// One host of remote joints (`[[joint]] host`): what happened to it during the run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RemoteHost {
    /// The host's name.
    pub name: String,
    /// The joints whose agents ran there.
    pub joints: Vec<usize>,
    /// The joints whose hot standby twins ran there (`[[joint]] standby_host`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub standby_joints: Vec<usize>,
    /// Whether its daemon was connected when the run ended.
    pub connected_at_end: bool,
    /// Times its session was lost (daemon killed, link down beyond zenoh's lease).
    pub losses: u32,
    /// Commands its joints' gateways refused (a stale incarnation, a second publisher).
    pub refused_commands: u64,
    /// How its link to the supervisor was protected: `mutual_tls` (`--certs`), `user_tls` (a
    /// zenoh configuration of the user's), `loopback`, or `insecure` (plain TCP others reach,
    /// accepted with `--insecure`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protection: Option<mrm_protocol::events::LinkProtection>,
}

/// `summary.json`: what a run did. `mrm schema --summary` prints its JSON Schema.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Summary {
    /// Run identity (also in the iceoryx2 service names of the run).
    pub run_id: String,
    /// Config name.
    pub name: String,
    /// How the run ended.
    pub status: RunStatus,
    /// Why it failed or stopped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Time domain.
    pub mode: mrm_protocol::RunMode,
    /// Whether the plant and agents ran as separate processes.
    pub distributed: bool,
    /// Seed.
    pub seed: u64,
    /// Ticks logged.
    pub ticks: u64,
    /// Ticks planned.
    pub ticks_planned: u64,
    /// Simulated duration logged, s.
    pub sim_duration_s: f64,
    /// Wall time of the tick loop, s.
    pub wall_s: f64,
    /// `sim_duration_s / wall_s`.
    pub realtime_factor: f64,
    /// Whether the log is reproducible: lockstep (or realtime without a single deadline miss)
    /// and nothing unplanned happened.
    pub deterministic: bool,
    /// Per joint, chain order.
    pub joints: Vec<JointSummary>,
    /// Whether the log ended in a truncated frame (a crash while writing).
    pub log_truncated: bool,
    /// Realtime: the largest lateness of a tick start, us.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_tick_late_us: Option<f64>,
    /// Runs with faults: what each planned fault did (`fault_metrics`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub faults: Option<Vec<super::fault_metrics::FaultMetrics>>,
    /// Runs with faults: the fault-free reference sub-run (`reference/`, or `none` with
    /// `--no-reference`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_run: Option<String>,
    /// Runs with collisions: the collision-free sub-run (`collision_free/`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collision_free_run: Option<String>,
    /// Hop latencies and deadline misses (`latency.json` without its CDF).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency: Option<mrm_protocol::latency::LatencyReport>,
    /// Distributed runs: scheduling requested and granted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rt: Option<RtSection>,
    /// Runs with remote joints: their hosts.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub hosts: Vec<RemoteHost>,
    /// Memory and post-processing cost of the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resources: Option<Resources>,
    /// What the plant's physics cost per tick (`plant_summary.json`'s `physics`): the
    /// integrator, forward-dynamics evaluations and steps per tick, us mean/p50/p99/max.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics: Option<plant_sim::runtime::physics_cost::PhysicsCost>,
}

/// What a run cost beyond its ticks: peak memory of its processes and the time spent after the
/// plant had ended (summary, CSV, fault metrics, reference runs).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Resources {
    /// Peak resident set of the supervisor (`VmHWM`), kB. It includes the in-process
    /// reference runs and, in-process, the whole run.
    pub supervisor_peak_rss_kb: u64,
    /// Peak resident set of the largest child process (plant or agent, restarts included), kB;
    /// 0 in-process.
    pub largest_child_peak_rss_kb: u64,
    /// Wall time from the end of the plant's loop to the summary, without the reference runs, s.
    pub post_processing_s: f64,
    /// `post_processing_s` over the whole wall time of the run.
    pub post_processing_fraction: f64,
    /// Wall time of the in-process reference runs (fault-free, collision-free), s: whole
    /// simulations of their own, made after the run.
    #[serde(default)]
    pub reference_runs_s: f64,
}

impl Resources {
    /// Measures the calling process (the supervisor) and its reaped children.
    pub fn measure(loop_wall_s: f64, post_processing_s: f64, reference_runs_s: f64) -> Resources {
        let own = std::fs::read_to_string("/proc/self/status")
            .ok()
            .and_then(|s| {
                s.lines().find_map(|l| l.strip_prefix("VmHWM:")).and_then(|v| v.split_whitespace().next()?.parse().ok())
            })
            .unwrap_or(0);
        // SAFETY: getrusage writes into the zeroed struct it is given and has no other effect.
        let children = unsafe {
            let mut usage: libc::rusage = std::mem::zeroed();
            if libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) == 0 { usage.ru_maxrss.max(0) as u64 } else { 0 }
        };
        let total = loop_wall_s + post_processing_s + reference_runs_s;
        Resources {
            supervisor_peak_rss_kb: own,
            largest_child_peak_rss_kb: children,
            post_processing_s,
            post_processing_fraction: if total > 0.0 { post_processing_s / total } else { 0.0 },
            reference_runs_s,
        }
    }
}

impl Summary {
    /// Reads `summary.json` of a run directory.
    pub fn read(run_dir: &std::path::Path) -> Result<Summary, RecordFileError> {
        mrm_protocol::record::read_json(&mrm_protocol::layout::summary(run_dir))
    }
}

/// The JSON Schema of `summary.json`.
pub fn json_schema() -> serde_json::Value {
    serde_json::to_value(schemars::schema_for!(Summary)).expect("schema serialises")
}

/// The per-joint metrics of `summary.json`, added one record at a time (bounded memory);
/// `limits` per joint (absent limits are infinite).
pub struct JointMetrics<'a> {
    limits: &'a [JointLimits],
    out: Vec<JointSummary>,
    sq_err: Vec<f64>,
    sq_tau: Vec<f64>,
    count: u64,
}

impl<'a> JointMetrics<'a> {
    /// No record yet.
    pub fn new(names: &[String], limits: &'a [JointLimits]) -> JointMetrics<'a> {
        let n = names.len();
        JointMetrics {
            limits,
            out: names.iter().map(|name| JointSummary { name: name.clone(), ..Default::default() }).collect(),
            sq_err: vec![0.0; n],
            sq_tau: vec![0.0; n],
            count: 0,
        }
    }

    /// Adds one tick.
    pub fn add(&mut self, rec: &TickRecord) {
        self.count += 1;
        let n = self.out.len();
        for (j, r) in rec.joints.iter().enumerate().take(n) {
            let out = &mut self.out[j];
            let e = r.q - r.q_des;
            self.sq_err[j] += e * e;
            self.sq_tau[j] += r.tau_applied * r.tau_applied;
            out.max_abs_error_rad = out.max_abs_error_rad.max(e.abs());
            out.peak_torque_nm = out.peak_torque_nm.max(r.tau_applied.abs());
            if r.status & status::SATURATED != 0 {
                out.saturated_ticks += 1;
            }
            if let Some(l) = self.limits.get(j) {
                if r.q < l.lower_rad || r.q > l.upper_rad {
                    out.ticks_beyond_position_limit += 1;
                }
                if r.qd.abs() > l.velocity_rad_s {
                    out.ticks_beyond_velocity_limit += 1;
                }
            }
        }
    }

    /// Ticks added.
    pub fn ticks(&self) -> u64 {
        self.count
    }

    /// The metrics.
    pub fn finish(mut self) -> Vec<JointSummary> {
        let count = self.count.max(1) as f64;
        for (j, out) in self.out.iter_mut().enumerate() {
            out.rms_error_rad = (self.sq_err[j] / count).sqrt();
            out.rms_torque_nm = (self.sq_tau[j] / count).sqrt();
        }
        self.out
    }
}

/// Fills the counters the plant kept.
pub fn apply_counters(joints: &mut [JointSummary], counters: &[JointCounters], deadline_misses: &[u64]) {
    for (j, s) in joints.iter_mut().enumerate() {
        if let Some(c) = counters.get(j) {
            s.fallback_ticks = c.fallback_ticks;
            s.rejected_commands = c.rejected;
            s.applied_ticks = c.applied;
        }
        if let Some(d) = deadline_misses.get(j) {
            s.deadline_misses = *d;
        }
    }
}

fn non_finite_in(r: &TickRecord) -> u64 {
    r.joints.iter().map(|j| [j.q, j.qd, j.tau_applied].iter().filter(|v| !v.is_finite()).count() as u64).sum()
}

/// Non-finite values of q, qd and the applied torque over every tick and joint of the log of run
/// directory `dir`, read one record at a time (0 when there is no readable log; the records
/// before an undecodable frame count).
pub fn non_finite_in_log(dir: &std::path::Path) -> u64 {
    let Ok(reader) = mrm_protocol::record::LogReader::open(&mrm_protocol::layout::ticks_log(dir)) else { return 0 };
    reader.map_while(Result::ok).map(|r| non_finite_in(&r)).sum()
}
