//! `events.jsonl`: one JSON object per line, written (and flushed) by the supervisor only, so
//! that a crash of any other process cannot corrupt it.
//!
//! Fields: `wall_time` (RFC 3339, UTC), `monotonic_ns` (CLOCK_MONOTONIC, comparable with the
//! latency timestamps), `source` (`supervisor` or `plant`), `kind`, and where they apply `tick`,
//! `joint`, `value`, `detail`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use mrm_protocol::{PlantEvent, clock, event_kind};
use serde::{Deserialize, Serialize};

/// Who wrote an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventSource {
    /// The supervisor itself.
    Supervisor,
    /// The plant (sent over `mrm/plant/events`, or the in-process runner's engine).
    Plant,
}

/// What happened (docs/faults.md, "The event log"); serialised as the snake_case name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    // The plant's.
    /// A joint's fallback starts (a missing or rejected command).
    FallbackStart,
    /// It ends.
    FallbackEnd,
    /// A command was rejected (`value`: the reason code).
    CommandRejected,
    /// A joint's agent was declared down (`value`: silence, ms).
    JointDown,
    /// It is served again (`value`: 0 cold, 1 warm, 2 recovered).
    JointUp,
    /// The fallback hold ended: safe action.
    FallbackSafeAction,
    /// A realtime tick started more than a period late (`value`: us).
    TickLate,
    /// A planned fault starts (`value`: its id).
    FaultStart,
    /// It ends.
    FaultEnd,
    /// The plant asks for an agent's SIGKILL.
    KillRequested,
    /// ... SIGSTOP.
    StopRequested,
    /// ... SIGCONT.
    ContinueRequested,
    /// Lockstep: the plant waits for a killed agent's restart.
    AwaitingRestart,
    // The supervisor's.
    /// The run starts.
    RunStarted,
    /// A child process started.
    ProcessStarted,
    /// Plant and agents ready.
    AllReady,
    /// What the kernel granted a process (`detail`: JSON).
    RtState,
    /// A child's memory at the end.
    ProcessMemory,
    /// A signal sent to an agent.
    SignalSent,
    /// An agent died by a planned kill.
    ProcessKilled,
    /// A child died unplanned.
    ProcessDied,
    /// An agent was started again.
    ProcessRestarted,
    /// The restart limit stopped the run.
    RestartLimitExceeded,
    /// SIGINT/SIGTERM.
    Interrupted,
    /// A child exited at the end.
    ProcessExited,
    /// The run ended (`detail`: its status).
    RunFinished,
    /// The supervisor listens for the host daemons of remote joints (`detail`: endpoint, hosts,
    /// joints).
    Listening,
    /// A host daemon of remote joints was accepted (`detail`: name, machine, pid, build).
    HostConnected,
    /// A host daemon was refused (`detail`: why: another build, a name taken).
    HostRefused,
    /// A host's session ended (`detail`: which host and its joints); their agents count as
    /// killed and the restart policy applies when it comes back.
    HostLost,
    /// A kind this version does not know (reading a newer log).
    #[serde(other)]
    Unknown,
}

impl EventKind {
    /// The kind of a plant event code (`mrm_protocol::event_kind`).
    pub fn of_plant(code: u32) -> EventKind {
        match code {
            event_kind::FALLBACK_START => EventKind::FallbackStart,
            event_kind::FALLBACK_END => EventKind::FallbackEnd,
            event_kind::COMMAND_REJECTED => EventKind::CommandRejected,
            event_kind::JOINT_DOWN => EventKind::JointDown,
            event_kind::JOINT_UP => EventKind::JointUp,
            event_kind::FALLBACK_SAFE_ACTION => EventKind::FallbackSafeAction,
            event_kind::TICK_LATE => EventKind::TickLate,
            event_kind::FAULT_START => EventKind::FaultStart,
            event_kind::FAULT_END => EventKind::FaultEnd,
            event_kind::ACTION_KILL => EventKind::KillRequested,
            event_kind::ACTION_STOP => EventKind::StopRequested,
            event_kind::ACTION_CONT => EventKind::ContinueRequested,
            event_kind::AWAITING_RESTART => EventKind::AwaitingRestart,
            _ => EventKind::Unknown,
        }
    }
}

/// One event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// RFC 3339 UTC.
    pub wall_time: String,
    /// CLOCK_MONOTONIC, ns.
    pub monotonic_ns: u64,
    /// Who wrote it.
    pub source: EventSource,
    /// What happened.
    pub kind: EventKind,
    /// Tick, when known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick: Option<u64>,
    /// Joint index, when it concerns one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint: Option<usize>,
    /// Kind-specific number.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// Free text.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
}

fn rfc3339(wall_ns: u64) -> String {
    let secs = (wall_ns / 1_000_000_000) as i64;
    let nanos = (wall_ns % 1_000_000_000) as u32;
    chrono::DateTime::from_timestamp(secs, nanos)
        .map(|d| d.to_rfc3339_opts(chrono::SecondsFormat::Micros, true))
        .unwrap_or_default()
}

impl Event {
    /// A supervisor event now.
    pub fn supervisor(kind: EventKind) -> Event {
        Event {
            wall_time: rfc3339(clock::wall_ns()),
            monotonic_ns: clock::monotonic_ns(),
            source: EventSource::Supervisor,
            kind,
            tick: None,
            joint: None,
            value: None,
            detail: None,
        }
    }

    /// With a joint.
    pub fn joint(mut self, j: usize) -> Event {
        self.joint = Some(j);
        self
    }

    /// With a tick.
    pub fn tick(mut self, t: u64) -> Event {
        self.tick = Some(t);
        self
    }

    /// With a detail.
    pub fn detail(mut self, d: impl Into<String>) -> Event {
        self.detail = Some(d.into());
        self
    }

    /// With a value.
    pub fn value(mut self, v: f64) -> Event {
        self.value = Some(v);
        self
    }

    /// A plant event (its monotonic time mapped to wall time).
    pub fn from_plant(e: &PlantEvent) -> Event {
        let now_mono = clock::monotonic_ns();
        let wall = clock::wall_ns().saturating_sub(now_mono.saturating_sub(e.monotonic_ns));
        Event {
            wall_time: rfc3339(wall),
            monotonic_ns: e.monotonic_ns,
            source: EventSource::Plant,
            kind: EventKind::of_plant(e.kind),
            tick: Some(e.tick),
            joint: (e.joint >= 0).then_some(e.joint as usize),
            value: e.value.is_finite().then_some(e.value),
            detail: None,
        }
    }
}

/// The event log writer.
#[derive(Debug)]
pub struct EventLog {
    out: BufWriter<File>,
    /// Events written.
    pub count: u64,
}

impl EventLog {
    /// Creates `events.jsonl` in `dir`.
    pub fn create(dir: &Path) -> std::io::Result<EventLog> {
        Ok(EventLog { out: BufWriter::new(File::create(mrm_protocol::layout::events(dir))?), count: 0 })
    }

    /// Appends one event and flushes.
    pub fn write(&mut self, e: &Event) {
        if let Ok(line) = serde_json::to_string(e) {
            let _ = writeln!(self.out, "{line}");
            let _ = self.out.flush();
            self.count += 1;
        }
    }
}

/// Reads `events.jsonl` of a run directory (lines that do not parse, such as a last line cut by
/// a crash, are skipped).
pub fn read(dir: &Path) -> Vec<Event> {
    std::fs::read_to_string(mrm_protocol::layout::events(dir))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_are_written_with_their_snake_case_kind_and_read_back_as_written() {
        let e = Event::supervisor(EventKind::RestartLimitExceeded).joint(2).tick(7).value(1.5).detail("x");
        let line = serde_json::to_string(&e).unwrap();
        assert!(
            line.contains(r#""source":"supervisor","kind":"restart_limit_exceeded","tick":7,"joint":2,"value":1.5,"detail":"x""#),
            "{line}"
        );
        assert_eq!(serde_json::from_str::<Event>(&line).unwrap(), e);
        let p = Event::from_plant(&PlantEvent { tick: 3, monotonic_ns: 0, kind: event_kind::ACTION_KILL, joint: 1, value: 0.0 });
        assert_eq!((p.source, p.kind), (EventSource::Plant, EventKind::KillRequested));
        assert!(serde_json::to_string(&p).unwrap().contains(r#""kind":"kill_requested""#));
        let newer = line.replace("restart_limit_exceeded", "something_new");
        assert_eq!(serde_json::from_str::<Event>(&newer).unwrap().kind, EventKind::Unknown);
    }
}
