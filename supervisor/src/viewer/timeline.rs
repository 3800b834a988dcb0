//! Where a run's events sit on the viewers' time axis (simulated time) in an export.
//!
//! An event with a tick (the plant's, and the supervisor's answers to a fault) is at that tick.
//! One without (the supervisor's starts, exits, restarts, the run's end) has only a wall-clock
//! time, `monotonic_ns`: it is placed between the events with a tick around it, linearly in
//! wall-clock time, so that a restart shows between the kill and the takeover that bracket it,
//! and the processes' exits and `run_finished` at the end of the log (not at the last fault,
//! where they would otherwise land).

use mrm_protocol::events::{EventRecord, RunEvent};

/// The simulated time of each of `events` (in the order given, the order of `events.jsonl`),
/// ns from the start of the run, within `[0, end_ns]`.
///
/// Anchors: every event with a tick (`tick * period_s`), the start (`all_ready`, or
/// `run_started` without it) at 0 and `run_finished` at `end_ns` (the log's last record). An
/// event without a tick is interpolated in `monotonic_ns` between the anchors before and after
/// it; before the first anchor it is at 0, after the last at the last anchor's time.
pub fn event_times(events: &[EventRecord], period_s: f64, end_ns: u64) -> Vec<u64> {
    let start = events
        .iter()
        .find(|e| matches!(e.event, RunEvent::AllReady { .. }))
        .or_else(|| events.iter().find(|e| matches!(e.event, RunEvent::RunStarted { .. })));
    let mut anchors: Vec<(u64, u64)> = Vec::with_capacity(events.len() + 2);
    if let Some(e) = start {
        anchors.push((e.monotonic_ns, 0));
    }
    for e in events {
        if let Some(tick) = e.tick {
            anchors.push((e.monotonic_ns, ((tick as f64 * period_s * 1e9).round() as u64).min(end_ns)));
        } else if matches!(e.event, RunEvent::RunFinished { .. }) {
            anchors.push((e.monotonic_ns, end_ns));
        }
    }
    anchors.sort_by_key(|&(m, s)| (m, s));
    // Simulated time never runs backwards along the wall clock (a plant event written a moment
    // after a supervisor one of a later tick).
    let mut latest = 0;
    for a in &mut anchors {
        latest = latest.max(a.1);
        a.1 = latest;
    }
    events
        .iter()
        .map(|e| {
            if let Some(tick) = e.tick {
                return ((tick as f64 * period_s * 1e9).round() as u64).min(end_ns);
            }
            if matches!(e.event, RunEvent::RunFinished { .. }) {
                return end_ns;
            }
            let m = e.monotonic_ns;
            let after = anchors.partition_point(|&(am, _)| am <= m);
            match (after.checked_sub(1).map(|i| anchors[i]), anchors.get(after)) {
                (None, _) => 0,
                (Some((_, s)), None) => s,
                (Some((m0, s0)), Some(&(m1, s1))) => {
                    let f = (m - m0) as f64 / (m1 - m0) as f64;
                    s0 + ((s1 - s0) as f64 * f).round() as u64
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrm_protocol::events::EventSource;
    use mrm_protocol::faults::FaultKind;

    fn event(monotonic_ns: u64, tick: Option<u64>, event: RunEvent) -> EventRecord {
        EventRecord { wall_time: String::new(), monotonic_ns, source: EventSource::Supervisor, tick, event }
    }

    fn exited(monotonic_ns: u64) -> EventRecord {
        event(monotonic_ns, None, RunEvent::ProcessExited { process: "plant".into(), status: "exit code 0".into() })
    }

    /// The regression this module exists for: the processes' exits and `run_finished` came
    /// after the run's last fault event and were shown at its tick, half a run early.
    #[test]
    fn the_end_of_a_run_is_at_the_end_of_its_log_not_at_its_last_fault() {
        let period = 1e-3;
        let events = vec![
            event(1_000, None, RunEvent::AllReady { agents: 2, after_ms: 1.0 }),
            event(2_000, Some(5000), RunEvent::FaultStarted { fault: 0, joint: 1, fault_kind: FaultKind::Kill }),
            exited(3_500),
            event(4_000, None, RunEvent::RunFinished { status: "completed".into() }),
        ];
        let times = event_times(&events, period, 9_999_000_000);
        assert_eq!(times[0], 0);
        assert_eq!(times[1], 5_000_000_000, "an event with a tick is at its tick");
        // 3500 lies 3/4 of the way from the fault (2000, 5 s) to the end (4000, 9.999 s).
        assert_eq!(times[2], 5_000_000_000 + ((9_999_000_000u64 - 5_000_000_000) as f64 * 0.75).round() as u64);
        assert_eq!(times[3], 9_999_000_000);
    }

    /// Events before the start are at 0, after the last anchor of a run cut short (no
    /// `run_finished`) at that anchor, and never beyond the log's end.
    #[test]
    fn events_outside_the_anchors_are_clamped_to_the_run() {
        let events = vec![
            exited(10),
            event(1_000, None, RunEvent::AllReady { agents: 1, after_ms: 1.0 }),
            event(2_000, Some(30_000), RunEvent::FaultStarted { fault: 0, joint: 0, fault_kind: FaultKind::Kill }),
            exited(5_000),
        ];
        let times = event_times(&events, 1e-3, 20_000_000_000);
        assert_eq!(times, vec![0, 0, 20_000_000_000, 20_000_000_000]);
    }
}
