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
use serde::Serialize;

/// One event.
#[derive(Debug, Clone, Serialize)]
pub struct Event {
    /// RFC 3339 UTC.
    pub wall_time: String,
    /// CLOCK_MONOTONIC, ns.
    pub monotonic_ns: u64,
    /// `supervisor` or `plant`.
    pub source: &'static str,
    /// What happened.
    pub kind: String,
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
    pub fn supervisor(kind: &str) -> Event {
        Event {
            wall_time: rfc3339(clock::wall_ns()),
            monotonic_ns: clock::monotonic_ns(),
            source: "supervisor",
            kind: kind.into(),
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
        let kind = match e.kind {
            event_kind::FALLBACK_START => "fallback_start",
            event_kind::FALLBACK_END => "fallback_end",
            event_kind::COMMAND_REJECTED => "command_rejected",
            event_kind::JOINT_DOWN => "joint_down",
            event_kind::JOINT_UP => "joint_up",
            event_kind::FALLBACK_SAFE_ACTION => "fallback_safe_action",
            event_kind::TICK_LATE => "tick_late",
            event_kind::FAULT_START => "fault_start",
            event_kind::FAULT_END => "fault_end",
            event_kind::ACTION_KILL => "kill_requested",
            event_kind::ACTION_STOP => "stop_requested",
            event_kind::ACTION_CONT => "continue_requested",
            event_kind::AWAITING_RESTART => "awaiting_restart",
            _ => "unknown",
        };
        Event {
            wall_time: rfc3339(wall),
            monotonic_ns: e.monotonic_ns,
            source: "plant",
            kind: kind.into(),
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
        Ok(EventLog { out: BufWriter::new(File::create(dir.join("events.jsonl"))?), count: 0 })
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
