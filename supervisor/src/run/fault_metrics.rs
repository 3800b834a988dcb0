//! What each planned fault did: `summary.json` → `faults`.
//!
//! Per fault: when it was detected (the first fallback, rejection or joint-down of its joint
//! after its start: ticks and ms), how long a killed agent took to be back (restart ms), the
//! ticks its joint spent in fallback, the peak deviation of any joint from the fault-free
//! reference run (same config and seed), and the recovery time: from the end of the fault until
//! that deviation stays below 10 % of its peak. Each fault is analysed up to the next fault's
//! start (or the end of the run). With a hot standby: the takeover's delay (ticks and ms) and
//! the time until a new twin is in step.

use mrm_protocol::faults::{FaultKind, FaultPlan, FaultTarget};
use mrm_protocol::record::{TickRecord, status};
use serde::{Deserialize, Serialize};

use super::events::{EventRecord, EventSource, RunEvent};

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
    /// The module it acted on: `active` or `standby` (hot standby).
    #[serde(default, skip_serializing_if = "FaultTarget::is_active")]
    pub target: FaultTarget,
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
    /// Ticks the joint spent in fallback (from the start until the next fault starts).
    pub fallback_ticks: u64,
    /// Kill and stall: the ticks the joint spent in fallback from the start until it was served
    /// again (by its restarted or recovered module, or by its hot standby twin): what the fault
    /// itself cost it, without the misses of the rest of the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outage_fallback_ticks: Option<u64>,
    /// Hot standby: ticks from the start to the first tick the twin's command served (a
    /// takeover, or in realtime a tick it covered for the silent module; 0: the fault's first
    /// tick).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub takeover_ticks: Option<u64>,
    /// Hot standby: wall time from the signal that ended the module (the kill or the stall;
    /// else the fault's start) to the first tick the twin's command served, ms (0 when the
    /// twin served before the signal went out, as in lockstep).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub takeover_ms: Option<f64>,
    /// Hot standby: wall time from the start until a new twin was in step again (restored
    /// from the active module's checkpoint), ms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub standby_restored_ms: Option<f64>,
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

/// The first plant event about `joint` at or after `from_tick` that `is` picks.
pub fn plant_event(events: &[EventRecord], joint: usize, from_tick: u64, is: impl Fn(&RunEvent) -> bool) -> Option<&EventRecord> {
    events.iter().find(|e| {
        e.source == EventSource::Plant && e.event.joint() == Some(joint) && e.tick.is_some_and(|t| t >= from_tick) && is(&e.event)
    })
}

/// Whether `e` shows a fault's effect on its joint: a fallback, a rejected command, a joint
/// declared down.
fn detects(e: &RunEvent) -> bool {
    matches!(
        e,
        RunEvent::FallbackStart { .. }
            | RunEvent::CommandRejected { .. }
            | RunEvent::JointDown { .. }
            | RunEvent::StandbyTakeover { .. }
            | RunEvent::StandbyCovered { .. }
            | RunEvent::StandbyDown { .. }
    )
}

/// Whether `e` is a joint served again.
pub fn is_joint_up(e: &RunEvent) -> bool {
    matches!(e, RunEvent::JointUp { .. })
}

/// Computes the metrics of every fault of `plan` from the run log `run_log` and, when there is
/// one, the reference run's log, in two streaming passes (memory does not grow with the run).
pub fn compute(
    plan: &FaultPlan,
    names: &[String],
    period: f64,
    events: &[EventRecord],
    run_log: &std::path::Path,
    reference_log: Option<&std::path::Path>,
) -> Result<Vec<FaultMetrics>, mrm_protocol::record::RecordFileError> {
    let pass = || -> Result<_, mrm_protocol::record::RecordFileError> {
        let log = mrm_protocol::record::PairedLog::open(run_log, reference_log)?;
        // A record that does not decode ends the log, as a truncated frame does.
        Ok(log.map_while(Result::ok))
    };
    let first = pass()?;
    let second = pass()?;
    Ok(compute_from(plan, names, period, events, first, second))
}

/// Per-fault accumulator of [`compute_from`].
#[derive(Default, Clone)]
struct Window {
    fallback_ticks: u64,
    outage_fallback_ticks: u64,
    /// Peak deviation and its joint, once a tick of the window had a reference.
    peak: Option<(f64, usize)>,
    /// Last tick after the fault's end whose deviation is above 10 % of the peak.
    last_above: Option<u64>,
}

/// Largest `|q - q_ref|` over the joints of one tick, and its joint.
fn deviation(rec: &TickRecord, reference: &TickRecord) -> (f64, usize) {
    rec.joints
        .iter()
        .zip(&reference.joints)
        .map(|(x, y)| (x.q - y.q).abs())
        .enumerate()
        .fold((0.0, 0), |best, (j, d)| if d > best.0 { (d, j) } else { best })
}

/// [`compute`] over two passes of (run record, reference record) pairs, tick 0 first: the first
/// finds each window's peak deviation, the second the last tick above 10 % of it.
pub fn compute_from(
    plan: &FaultPlan,
    names: &[String],
    period: f64,
    events: &[EventRecord],
    first_pass: impl Iterator<Item = (TickRecord, Option<TickRecord>)>,
    second_pass: impl Iterator<Item = (TickRecord, Option<TickRecord>)>,
) -> Vec<FaultMetrics> {
    // Each fault is analysed up to the next fault's start (then clipped to the logs).
    let next_start: Vec<u64> = plan
        .faults
        .iter()
        .map(|f| plan.faults.iter().filter(|o| o.start_tick > f.start_tick).map(|o| o.start_tick).min().unwrap_or(u64::MAX))
        .collect();
    // Kill and stall: the tick at which the joint is served again (its module back, or its
    // twin serving), before the next fault.
    let served_again: Vec<Option<u64>> = plan
        .faults
        .iter()
        .zip(&next_start)
        .map(|(f, &next)| {
            if !matches!(f.kind, FaultKind::Kill | FaultKind::Stall) {
                return None;
            }
            plant_event(events, f.joint, f.start_tick, |e| {
                matches!(e, RunEvent::JointUp { .. } | RunEvent::StandbyTakeover { .. } | RunEvent::StandbyCovered { .. })
            })
            .and_then(|e| e.tick)
            .filter(|t| *t < next)
            .or(Some(next))
        })
        .collect();
    let mut windows = vec![Window::default(); plan.faults.len()];
    let (mut ticks, mut reference_ticks) = (0u64, 0u64);
    for (k, (rec, reference)) in first_pass.enumerate() {
        let k = k as u64;
        ticks = k + 1;
        reference_ticks += u64::from(reference.is_some());
        for (((f, w), &b), served) in plan.faults.iter().zip(&mut windows).zip(&next_start).zip(&served_again) {
            if k < f.start_tick || k >= b {
                continue;
            }
            if rec.joints.get(f.joint).is_some_and(|j| j.status & (status::FALLBACK_HOLD | status::FALLBACK_SAFE) != 0) {
                w.fallback_ticks += 1;
                if served.is_some_and(|s| k < s) {
                    w.outage_fallback_ticks += 1;
                }
            }
            if let Some(reference) = &reference {
                let d = deviation(&rec, reference);
                if w.peak.is_none_or(|p| d.0 > p.0) {
                    w.peak = Some(d);
                }
            }
        }
    }
    for (k, (rec, reference)) in second_pass.enumerate() {
        let k = k as u64;
        let Some(reference) = &reference else { continue };
        for ((f, w), &b) in plan.faults.iter().zip(&mut windows).zip(&next_start) {
            let Some((p, _)) = w.peak else { continue };
            if k < f.end_tick.max(f.start_tick) || k >= b {
                continue;
            }
            if deviation(&rec, reference).0 > (0.1 * p).max(1e-9) {
                w.last_above = Some(k);
            }
        }
    }
    let mut out = Vec::new();
    for (((f, w), &next), served) in plan.faults.iter().zip(&windows).zip(&next_start).zip(&served_again) {
        let start_mono = events
            .iter()
            .find(|e| e.source == EventSource::Plant && matches!(e.event, RunEvent::FaultStarted { fault, .. } if fault == f.id))
            .map(|e| e.monotonic_ns);
        // Events of one tick are in order, so the first one is the earliest.
        let detection = plant_event(events, f.joint, f.start_tick, detects);
        let detection_delay_ticks = detection.and_then(|e| e.tick).map(|t| t - f.start_tick);
        let since_start_ms = |e: &EventRecord| start_mono.map(|s| e.monotonic_ns.saturating_sub(s) as f64 / 1e6);
        let detection_delay_ms = detection.and_then(since_start_ms);
        let restart_ms = if f.kind == FaultKind::Kill {
            plant_event(events, f.joint, f.start_tick, is_joint_up).and_then(since_start_ms)
        } else {
            None
        };
        let before_next = |e: &&EventRecord| e.tick.is_some_and(|t| t < next);
        // The twin's first command applied in place of the active module's: a takeover, or
        // (realtime) a tick it covered before the roles swapped.
        let takeover = plant_event(events, f.joint, f.start_tick, |e| {
            matches!(e, RunEvent::StandbyTakeover { .. } | RunEvent::StandbyCovered { .. })
        })
        .filter(before_next)
        .filter(|_| matches!(f.kind, FaultKind::Kill | FaultKind::Stall) && f.target == FaultTarget::Active);
        let standby_up =
            plant_event(events, f.joint, f.start_tick, |e| matches!(e, RunEvent::StandbyUp { .. })).filter(before_next);
        // The window, clipped to the run log and then to the reference.
        let b_ref = next.min(ticks).min(reference_ticks);
        let recovery = w.peak.map(|_| {
            let end = f.end_tick.clamp(f.start_tick, b_ref);
            match w.last_above {
                None => Some(0.0),
                Some(k) if k + 1 < b_ref => Some((k + 1 - end) as f64 * period),
                Some(_) => None,
            }
        });
        out.push(FaultMetrics {
            id: f.id,
            kind: f.kind,
            joint: f.joint,
            joint_name: names.get(f.joint).cloned().unwrap_or_default(),
            target: f.target,
            start_s: f.start_tick as f64 * period,
            end_s: f.end_tick as f64 * period,
            detection_delay_ticks,
            detection_delay_ms,
            restart_ms,
            fallback_ticks: w.fallback_ticks,
            outage_fallback_ticks: served.map(|_| w.outage_fallback_ticks),
            takeover_ticks: takeover.and_then(|e| e.tick).map(|t| t - f.start_tick),
            takeover_ms: takeover.map(|e| {
                // From the signal that ended the module (its death), else the fault's start.
                let signal = events.iter().find(|s| matches!(s.event, RunEvent::SignalSent { fault, .. } if fault == f.id));
                let from = signal.map(|s| s.monotonic_ns).or(start_mono).unwrap_or(e.monotonic_ns);
                e.monotonic_ns.saturating_sub(from) as f64 / 1e6
            }),
            standby_restored_ms: standby_up.and_then(since_start_ms),
            collateral: None,
            peak_deviation_rad: w.peak.map(|p| p.0),
            peak_deviation_joint: w.peak.map(|p| p.1),
            recovery_time_s: recovery.flatten(),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrm_protocol::faults::{CorruptValue, FaultSpec};
    use mrm_protocol::record::JointRecord;

    fn fault(id: usize, joint: usize, start_tick: u64, end_tick: u64) -> FaultSpec {
        FaultSpec {
            id,
            kind: FaultKind::Stall,
            joint,
            start_tick,
            end_tick,
            delay_s: 0.0,
            jitter_s: 0.0,
            probability: 0.0,
            value: CorruptValue::Nan,
            target: Default::default(),
        }
    }

    /// Two joints, 100 ticks at 1 ms. Joint 0 is in fallback over ticks 12..30; joint 1 leaves
    /// the reference by up to 2 rad at tick 30 and comes back linearly by tick 50.
    fn logs() -> Vec<(TickRecord, Option<TickRecord>)> {
        (0..100u64)
            .map(|k| {
                let dev = if (30..50).contains(&k) { 2.0 * (1.0 - (k - 30) as f64 / 20.0) } else { 0.0 };
                let fallback = if (12..30).contains(&k) { status::FALLBACK_HOLD } else { 0 };
                let reference = TickRecord { tick: k, t: k as f64 * 1e-3, joints: vec![JointRecord::default(); 2] };
                let mut run = reference.clone();
                run.joints[0].status = fallback;
                run.joints[1].q = dev;
                (run, Some(reference))
            })
            .collect()
    }

    #[test]
    fn a_fault_window_counts_its_fallback_ticks_and_the_deviation_recovery() {
        let plan = FaultPlan { faults: vec![fault(0, 0, 10, 20)], restart: vec![] };
        let m = &compute_from(&plan, &["a".into(), "b".into()], 1e-3, &[], logs().into_iter(), logs().into_iter())[0];
        assert_eq!(m.fallback_ticks, 18);
        assert_eq!(m.peak_deviation_rad, Some(2.0));
        assert_eq!(m.peak_deviation_joint, Some(1));
        // Above 0.2 rad through tick 47 (0.3 rad), below from tick 48: 28 ticks after the end.
        let recovery = m.recovery_time_s.unwrap();
        assert!((recovery - 0.028).abs() < 1e-12, "{recovery}");
    }

    #[test]
    fn each_fault_is_analysed_up_to_the_next_faults_start() {
        // A second fault at tick 25 cuts the first window: 13 fallback ticks, no deviation yet.
        let plan = FaultPlan { faults: vec![fault(0, 0, 10, 20), fault(1, 1, 25, 26)], restart: vec![] };
        let m = compute_from(&plan, &["a".into(), "b".into()], 1e-3, &[], logs().into_iter(), logs().into_iter());
        assert_eq!(m[0].fallback_ticks, 13);
        assert_eq!(m[0].peak_deviation_rad, Some(0.0));
        assert_eq!(m[0].recovery_time_s, Some(0.0));
        assert_eq!(m[1].peak_deviation_rad, Some(2.0));
    }

    #[test]
    fn a_deviation_still_large_at_the_end_of_the_log_has_no_recovery_time() {
        let plan = FaultPlan { faults: vec![fault(0, 0, 10, 20)], restart: vec![] };
        let cut = || logs().into_iter().take(40);
        let m = &compute_from(&plan, &["a".into(), "b".into()], 1e-3, &[], cut(), cut())[0];
        assert_eq!(m.peak_deviation_rad, Some(2.0));
        assert_eq!(m.recovery_time_s, None);
        // Without a reference: no deviation at all.
        let bare = || logs().into_iter().map(|(r, _)| (r, None));
        let m = &compute_from(&plan, &["a".into(), "b".into()], 1e-3, &[], bare(), bare())[0];
        assert_eq!((m.peak_deviation_rad, m.recovery_time_s), (None, None));
    }
}
