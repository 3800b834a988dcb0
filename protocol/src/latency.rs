//! The latency report of a run (`latency.json`, and the `latency` section of `summary.json`).
//!
//! Every measurement and command carries CLOCK_MONOTONIC timestamps (system-wide, so differences
//! across processes on one host are meaningful):
//!
//! ```text
//! plant: tick scheduled ── tick started ── publish(j) ─────────────────────── receive(j)
//!                          └ tick_jitter ┘     │                                 ▲
//! agent j:                                     └─► receive ── compute ── send ───┘
//!          plant_to_agent = agent_receive − plant_publish
//!          agent_compute  = agent_send − agent_receive
//!          agent_to_plant = plant_receive − agent_send
//!          round_trip     = plant_receive − plant_publish
//! ```
//!
//! The plant records them in HDR histograms (3 significant digits, 1 ns to 10 s) per joint and
//! per hop; this module holds the serialisable summary both the plant and the supervisor use.
//! All values are microseconds.

use serde::{Deserialize, Serialize};

/// Version of the `latency.json` layout.
pub const LATENCY_REPORT_VERSION: u32 = 1;

/// Percentiles of one histogram, us.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Percentiles {
    /// Samples recorded.
    pub count: u64,
    /// Smallest sample, us.
    pub min_us: f64,
    /// Median, us.
    pub p50_us: f64,
    /// 90th percentile, us.
    pub p90_us: f64,
    /// 99th percentile, us.
    pub p99_us: f64,
    /// 99.9th percentile, us.
    pub p99_9_us: f64,
    /// 99.99th percentile, us.
    pub p99_99_us: f64,
    /// Largest sample, us.
    pub max_us: f64,
    /// Mean, us.
    pub mean_us: f64,
}

/// The four hops of a command's round trip.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct HopPercentiles {
    /// Plant publish to plant receive of the answer.
    pub round_trip: Percentiles,
    /// Plant publish to agent receive.
    pub plant_to_agent: Percentiles,
    /// Agent receive to agent send (controller step and message handling).
    pub agent_compute: Percentiles,
    /// Agent send to plant receive.
    pub agent_to_plant: Percentiles,
}

/// One joint's latency.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct JointLatency {
    /// Joint index (0-based).
    pub joint: usize,
    /// Joint name.
    pub name: String,
    /// Hop percentiles of this joint's commands.
    pub hops: HopPercentiles,
    /// Realtime: ticks whose command was not available at the next tick's start (the joint got
    /// the fallback). `None` in lockstep, where the plant waits and there is no deadline.
    pub deadline_misses: Option<u64>,
    /// Commands whose round trip exceeded the control period (both modes: in lockstep, the
    /// ticks that would have missed their deadline had the run been paced).
    pub round_trip_over_period: u64,
}

/// The latency of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct LatencyReport {
    /// [`LATENCY_REPORT_VERSION`].
    pub version: u32,
    /// `lockstep` or `realtime`.
    pub mode: crate::RunMode,
    /// Wait strategy of the run.
    pub wait: crate::wait::WaitStrategy,
    /// Control rate, Hz (in lockstep the simulated rate; ticks run back to back).
    pub control_rate_hz: f64,
    /// Whether the processes timestamped the hops (`runtime.timestamps`). When false every
    /// histogram is empty.
    pub timestamps: bool,
    /// Whether this is the bare transport (no physics, no controller).
    pub bare_transport: bool,
    /// Ticks run.
    pub ticks: u64,
    /// Joints.
    pub joints: usize,
    /// Every joint's commands together.
    pub all_joints: HopPercentiles,
    /// Per joint.
    pub per_joint: Vec<JointLatency>,
    /// Realtime: tick start minus its scheduled instant (cyclictest's latency), one sample per
    /// tick. `None` in lockstep.
    pub tick_jitter: Option<Percentiles>,
    /// Realtime: how long each phase of the plant's tick took, one sample per tick; `None` in
    /// lockstep. Where a late tick start comes from: a phase that overran, or the plant not
    /// running (the phases are short and the tick still starts late).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tick_phases: Option<TickPhases>,
    /// Realtime runs with faults: tick jitter and the round trip of the joints not under the
    /// fault, per fault window and outside every window (see `summary.json`'s `faults[].collateral`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collateral: Option<CollateralLatency>,
    /// Realtime: the run in consecutive intervals of `runtime.latency_interval_s` (the last
    /// one shorter): deadline misses, tick jitter and round trip of each, for a soak's drift.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub intervals: Vec<IntervalLatency>,
    /// Realtime: total deadline misses over all joints; `None` in lockstep.
    pub deadline_misses: Option<u64>,
    /// Realtime: `deadline_misses / (ticks x joints)`.
    pub deadline_miss_fraction: Option<f64>,
    /// CPU time the hypervisor stole from this machine during the tick loop, % of all CPU time
    /// (`/proc/stat`; `None` where unavailable). Stolen time delays every process, real-time or
    /// not: read the tails of a run on a VM next to it.
    #[serde(default)]
    pub cpu_steal_percent: Option<f64>,
    /// Round trip of every joint's commands as a CDF: `[value_us, fraction <= value]`, from the
    /// histogram's quantile iteration (for plots).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub round_trip_cdf: Vec<[f64; 2]>,
}

/// Latency per fault window and outside them (see [`LatencyReport::collateral`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct CollateralLatency {
    /// The ticks outside every fault window: the run's own baseline.
    pub outside_faults: WindowLatency,
    /// Per fault of the plan, in plan order: the ticks of its window (from its start until it
    /// has ended and its joint is up again).
    pub fault_windows: Vec<WindowLatency>,
}

/// One interval of a realtime run (see [`LatencyReport::intervals`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct IntervalLatency {
    /// First tick of the interval.
    pub start_tick: u64,
    /// First tick after it.
    pub end_tick: u64,
    /// Deadline misses of every joint over the interval.
    pub deadline_misses: u64,
    /// Lateness of the tick starts.
    pub tick_jitter: Percentiles,
    /// Round trip of every joint's commands.
    pub round_trip: Percentiles,
}

/// Tick jitter and round trip over a set of ticks.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct WindowLatency {
    /// Lateness of the tick starts.
    pub tick_jitter: Percentiles,
    /// Round trip of every joint's commands but the faulted joint's.
    pub round_trip: Percentiles,
}

/// The phases of a realtime plant tick (see [`LatencyReport::tick_phases`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TickPhases {
    /// Drain the commands of the previous tick, apply them (or fall back), one physics step,
    /// hand the record to the writer.
    pub step: Percentiles,
    /// Publish every joint's measurement and wake its agent.
    pub publish: Percentiles,
    /// Collect the answers: until every live joint has answered or the deadline.
    pub collect: Percentiles,
}

impl LatencyReport {
    /// One-line human summary (`mrm run` prints it at the end).
    pub fn one_line(&self) -> String {
        if !self.timestamps {
            return "latency: timestamps off".into();
        }
        let rt = &self.all_joints.round_trip;
        let mut s = format!(
            "round trip p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us ({} commands)",
            rt.p50_us, rt.p99_us, rt.p99_9_us, rt.max_us, rt.count
        );
        if let (Some(m), Some(f)) = (self.deadline_misses, self.deadline_miss_fraction) {
            s.push_str(&format!("; deadline misses {m} ({:.3} %)", 100.0 * f));
        }
        if let Some(j) = &self.tick_jitter {
            s.push_str(&format!("; tick jitter p99 {:.1} us, max {:.1} us", j.p99_us, j.max_us));
        }
        if let Some(st) = self.cpu_steal_percent {
            s.push_str(&format!("; CPU steal {st:.1} %"));
        }
        s
    }
}
