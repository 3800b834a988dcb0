//! `events.jsonl`: one [`EventRecord`] per line, written (and flushed) by the supervisor only,
//! so that a crash of any other process cannot corrupt it.
//!
//! Fields: `wall_time` (RFC 3339, UTC), `monotonic_ns` (CLOCK_MONOTONIC, comparable with the
//! latency timestamps), `source` (`supervisor` or `plant`), `tick` where known, `kind` and the
//! kind's own fields ([`RunEvent`]; docs/faults.md, "The event log").

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use mrm_protocol::EventSample;
use mrm_protocol::clock;
pub use mrm_protocol::events::{EventRecord, EventSource, RunEvent, read_events};

fn rfc3339(wall_ns: u64) -> String {
    let secs = (wall_ns / 1_000_000_000) as i64;
    let nanos = (wall_ns % 1_000_000_000) as u32;
    chrono::DateTime::from_timestamp(secs, nanos)
        .map(|d| d.to_rfc3339_opts(chrono::SecondsFormat::Micros, true))
        .unwrap_or_default()
}

/// A supervisor event now.
pub fn supervisor(event: RunEvent) -> EventRecord {
    EventRecord {
        wall_time: rfc3339(clock::wall_ns()),
        monotonic_ns: clock::monotonic_ns(),
        source: EventSource::Supervisor,
        tick: None,
        event,
    }
}

/// A plant event at `tick`, stamped `monotonic_ns` by the plant (mapped to wall time now).
pub fn plant(tick: u64, monotonic_ns: u64, event: RunEvent) -> EventRecord {
    let now_mono = clock::monotonic_ns();
    let wall = clock::wall_ns().saturating_sub(now_mono.saturating_sub(monotonic_ns));
    EventRecord { wall_time: rfc3339(wall), monotonic_ns, source: EventSource::Plant, tick: Some(tick), event }
}

/// The plant event a sample of `mrm/plant/events` carries (`None`: not one this build knows).
pub fn from_sample(s: &EventSample) -> Option<EventRecord> {
    RunEvent::from_sample(s).map(|e| plant(s.tick, s.monotonic_ns, e))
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
    pub fn write(&mut self, e: &EventRecord) {
        if let Ok(line) = serde_json::to_string(e) {
            let _ = writeln!(self.out, "{line}");
            let _ = self.out.flush();
            self.count += 1;
        }
    }

    /// A supervisor event now.
    pub fn supervisor(&mut self, event: RunEvent) {
        self.write(&supervisor(event));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrm_protocol::events::AgentSignal;

    #[test]
    fn a_plant_sample_becomes_a_plant_record_at_its_tick() {
        let e = RunEvent::RequestSignal { joint: 1, signal: AgentSignal::Kill, fault: 0, slot: mrm_protocol::ModuleSlot::A };
        let r = from_sample(&e.to_sample(3, 0).unwrap()).unwrap();
        assert_eq!((r.source, r.tick, r.event), (EventSource::Plant, Some(3), e));
        let line = serde_json::to_string(&supervisor(RunEvent::Interrupted)).unwrap();
        assert!(line.ends_with(r#""source":"supervisor","kind":"interrupted"}"#), "{line}");
    }
}
