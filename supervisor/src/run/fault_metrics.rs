//! What each planned fault did: `summary.json` → `faults`.
//!
//! Per fault: when it was detected (the first fallback, rejection or joint-down of its joint
//! after its start: ticks and ms), how long a killed agent took to be back (restart ms), the
//! ticks its joint spent in fallback, the peak deviation of any joint from the fault-free
//! reference run (same config and seed), and the recovery time: from the end of the fault until
//! that deviation stays below 10 % of its peak. Each fault is analysed up to the next fault's
//! start (or the end of the run).

use mrm_protocol::faults::{FaultKind, FaultPlan};
use mrm_protocol::record::{TickRecord, status};
use serde::{Deserialize, Serialize};

use super::events::{Event, EventKind, EventSource};

/// The metrics of one fault.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct FaultMetrics {
    /// Index in the plan.
    pub id: usize,
    /// Kind.
    pub kind: FaultKind,
    /// Joint index.
    pub joint: usize,
    /// Joint name.
    pub joint_name: String,
    /// Start, s.
    pub start_s: f64,
    /// End of the window, s.
    pub end_s: f64,
    /// Ticks from the start to the first detection.
    pub detection_delay_ticks: Option<u64>,
    /// Wall time from the start to the first detection, ms.
    pub detection_delay_ms: Option<f64>,
    /// Kill: wall time from the kill to the restarted agent's first tick, ms.
    pub restart_ms: Option<f64>,
    /// Ticks the joint spent in fallback.
    pub fallback_ticks: u64,
    /// Largest `|q - q_ref|` of any joint, rad.
    pub peak_deviation_rad: Option<f64>,
    /// The joint where it occurred.
    pub peak_deviation_joint: Option<usize>,
    /// From the end of the fault until the deviation stays below 10 % of its peak, s.
    pub recovery_time_s: Option<f64>,
    /// Realtime: what the fault did to the joints not under it, against the run's own ticks
    /// outside every fault window.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collateral: Option<Collateral>,
}

/// Collateral damage of a realtime fault: the other joints' deadline misses and the plant's
/// tick jitter during the fault's window (from its start until it has ended and its joint is up
/// again), beside the same quantities outside every fault window of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Collateral {
    /// Ticks of the window.
    pub window_ticks: u64,
    /// Deadline misses of the joints not under the fault, over the window.
    pub other_joint_misses: u64,
    /// What the run's miss rate outside the fault windows predicts for as many joint-ticks.
    pub expected_misses: f64,
    /// `other_joint_misses - expected_misses`: the damage (about 0 when the fault stays local).
    pub extra_misses: f64,
    /// Tick jitter p99 over the window, us.
    pub tick_jitter_p99_us: Option<f64>,
    /// Tick jitter p99 outside every fault window, us.
    pub baseline_tick_jitter_p99_us: Option<f64>,
    /// Round trip p99 of the other joints over the window, us.
    pub round_trip_p99_us: Option<f64>,
    /// Round trip p99 outside every fault window, us.
    pub baseline_round_trip_p99_us: Option<f64>,
}

/// The collateral damage of fault `i` (plan order) from the plant's miss ledgers and the
/// latency windows.
pub fn collateral(
    i: usize,
    faulted_joint: usize,
    plant: &plant_sim::runtime::process::PlantCollateral,
    latency: Option<&mrm_protocol::latency::CollateralLatency>,
) -> Option<Collateral> {
    let window = plant.fault_windows.get(i)?;
    let n = window.misses.len();
    let outside = &plant.outside_faults;
    let rate = if outside.ticks == 0 || n == 0 {
        0.0
    } else {
        outside.misses.iter().sum::<u64>() as f64 / (outside.ticks as f64 * n as f64)
    };
    let other_joint_misses: u64 = window.misses.iter().enumerate().filter(|(j, _)| *j != faulted_joint).map(|(_, m)| m).sum();
    let expected_misses = rate * window.ticks as f64 * n.saturating_sub(1) as f64;
    let p99 = |p: &mrm_protocol::latency::Percentiles| (p.count > 0).then_some(p.p99_us);
    let w = latency.and_then(|l| l.fault_windows.get(i));
    let base = latency.map(|l| &l.outside_faults);
    Some(Collateral {
        window_ticks: window.ticks,
        other_joint_misses,
        expected_misses,
        extra_misses: other_joint_misses as f64 - expected_misses,
        tick_jitter_p99_us: w.and_then(|w| p99(&w.tick_jitter)),
        baseline_tick_jitter_p99_us: base.and_then(|b| p99(&b.tick_jitter)),
        round_trip_p99_us: w.and_then(|w| p99(&w.round_trip)),
        baseline_round_trip_p99_us: base.and_then(|b| p99(&b.round_trip)),
    })
}

/// The first plant event of `kind` about `joint` at or after `from_tick`.
pub fn plant_event(events: &[Event], kind: EventKind, joint: usize, from_tick: u64) -> Option<&Event> {
    events.iter().find(|e| {
        e.source == EventSource::Plant && e.kind == kind && e.joint == Some(joint) && e.tick.is_some_and(|t| t >= from_tick)
    })
}

/// Computes the metrics of every fault of `plan`.
pub fn compute(
    plan: &FaultPlan,
    names: &[String],
    period: f64,
    events: &[Event],
    records: &[TickRecord],
    reference: Option<&[TickRecord]>,
) -> Vec<FaultMetrics> {
    let mut out = Vec::new();
    for f in &plan.faults {
        let start_mono = events
            .iter()
            .find(|e| e.source == EventSource::Plant && e.kind == EventKind::FaultStart && e.value == Some(f.id as f64))
            .map(|e| e.monotonic_ns);
        let detection = [EventKind::FallbackStart, EventKind::CommandRejected, EventKind::JointDown]
            .into_iter()
            .filter_map(|k| plant_event(events, k, f.joint, f.start_tick))
            .min_by_key(|e| e.tick.unwrap_or(u64::MAX));
        let detection_delay_ticks = detection.and_then(|e| e.tick).map(|t| t - f.start_tick);
        let since_start_ms = |e: &Event| start_mono.map(|s| e.monotonic_ns.saturating_sub(s) as f64 / 1e6);
        let detection_delay_ms = detection.and_then(since_start_ms);
        let restart_ms = if f.kind == FaultKind::Kill {
            plant_event(events, EventKind::JointUp, f.joint, f.start_tick).and_then(since_start_ms)
        } else {
            None
        };
        let window_end = plan
            .faults
            .iter()
            .filter(|o| o.start_tick > f.start_tick)
            .map(|o| o.start_tick)
            .min()
            .unwrap_or(u64::MAX)
            .min(records.len() as u64);
        let (a, b) = (f.start_tick as usize, window_end as usize);
        let fallback_ticks = if a < b {
            records[a..b]
                .iter()
                .filter(|r| {
                    r.joints.get(f.joint).is_some_and(|j| j.status & (status::FALLBACK_HOLD | status::FALLBACK_SAFE) != 0)
                })
                .count() as u64
        } else {
            0
        };
        let (mut peak, mut peak_joint, mut recovery) = (None, None, None);
        if let Some(reference) = reference {
            let b = b.min(reference.len());
            if a < b {
                let dev: Vec<(f64, usize)> = (a..b)
                    .map(|k| {
                        records[k]
                            .joints
                            .iter()
                            .zip(&reference[k].joints)
                            .map(|(x, y)| (x.q - y.q).abs())
                            .enumerate()
                            .fold((0.0, 0), |best, (j, d)| if d > best.0 { (d, j) } else { best })
                    })
                    .collect();
                let (p, pj) = dev.iter().copied().fold((0.0, 0), |best, d| if d.0 > best.0 { d } else { best });
                peak = Some(p);
                peak_joint = Some(pj);
                let threshold = (0.1 * p).max(1e-9);
                let end = (f.end_tick as usize).clamp(a, b);
                // Last tick after the fault's end still above the threshold.
                let last_above = (end..b).rev().find(|k| dev[k - a].0 > threshold);
                recovery = match last_above {
                    None => Some(0.0),
                    Some(k) if k + 1 < b => Some((k + 1 - end) as f64 * period),
                    Some(_) => None,
                };
            }
        }
        out.push(FaultMetrics {
            id: f.id,
            kind: f.kind,
            joint: f.joint,
            joint_name: names.get(f.joint).cloned().unwrap_or_default(),
            start_s: f.start_tick as f64 * period,
            end_s: f.end_tick as f64 * period,
            detection_delay_ticks,
            detection_delay_ms,
            restart_ms,
            fallback_ticks,
            collateral: None,
            peak_deviation_rad: peak,
            peak_deviation_joint: peak_joint,
            recovery_time_s: recovery,
        });
    }
    out
}
