//! What happens in a run, as one typed vocabulary: [`RunEvent`].
//!
//! The coordination core, the tick engine and the supervisor produce `RunEvent`s; the
//! supervisor's policy consumes them; `events.jsonl` holds them as they are (serde, one
//! [`EventRecord`] per line), and everything that reads a run back (summary, fault metrics,
//! report, export, benchmarks) reads the same type. Facts are fields, never text to parse.
//!
//! Only the plant's events cross a process boundary. On iceoryx2 they travel as the fixed-size
//! [`EventSample`](crate::EventSample); [`RunEvent::to_sample`] and [`RunEvent::from_sample`]
//! are the only place where an event kind is a number.

use serde::{Deserialize, Serialize};

use crate::faults::FaultKind;
pub use crate::link::LinkProtection;

/// A signal for a joint's agent process.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AgentSignal {
    /// SIGKILL (a planned kill).
    Kill,
    /// SIGSTOP (a stall starts).
    Stop,
    /// SIGCONT (a stall ends).
    Continue,
}

impl AgentSignal {
    /// The POSIX signal number.
    pub fn number(self) -> i32 {
        match self {
            AgentSignal::Kill => libc::SIGKILL,
            AgentSignal::Stop => libc::SIGSTOP,
            AgentSignal::Continue => libc::SIGCONT,
        }
    }
}

/// Why the plant refused a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RejectReason {
    /// It names another joint.
    WrongJoint,
    /// It answers another tick.
    WrongTick,
    /// Its torque is NaN or infinite.
    NotFinite,
    /// Its torque is beyond `reject_above_limit_factor` times the motor limit.
    Absurd,
    /// The agent flagged its own measurement as bad.
    AgentRefusedMeasurement,
    /// It carries another number of terms than the joint's controller declared.
    WrongTermCount,
}

/// What ended a module's turn (hot standby).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TakeoverCause {
    /// A planned kill.
    Kill,
    /// A planned stall.
    Stall,
    /// The process died (the supervisor saw it exit).
    Died,
    /// It fell silent (the watchdog).
    Silent,
}

/// How a joint came back.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Comeback {
    /// A restarted agent, started cold.
    Cold,
    /// A restarted agent, resumed from its last checkpoint.
    Warm,
    /// A hung agent that answers again (no restart).
    Recovered,
}

/// Something that happened in a run. See the module documentation; `docs/faults.md` ("The
/// event log") lists every kind with its fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RunEvent {
    // ---- the plant's ----
    /// A joint's command is missing or was rejected: its fallback starts.
    FallbackStart {
        /// The joint.
        joint: usize,
    },
    /// The joint's commands are back.
    FallbackEnd {
        /// The joint.
        joint: usize,
        /// Ticks spent in fallback.
        ticks: u64,
    },
    /// The fallback moved from holding the last command to the safe action.
    FallbackSafeAction {
        /// The joint.
        joint: usize,
        /// Ticks in fallback when it did.
        ticks: u64,
    },
    /// A command was refused before it reached the plant.
    CommandRejected {
        /// The joint.
        joint: usize,
        /// Why.
        reason: RejectReason,
        /// The refused torque, N m (motor side), when it is a number.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        torque_nm: Option<f64>,
    },
    /// The joint's agent stopped answering (watchdog) or died.
    JointDown {
        /// The joint.
        joint: usize,
        /// How long it had been silent, ms (0 for a death the supervisor reported).
        silent_ms: f64,
    },
    /// The joint's agent is served again.
    JointUp {
        /// The joint.
        joint: usize,
        /// A cold or warm restart, or a recovered agent.
        how: Comeback,
    },
    /// A realtime tick started more than a period late.
    TickLate {
        /// Lateness, us.
        late_us: f64,
    },
    /// A planned fault begins.
    FaultStarted {
        /// Its id (plan order).
        fault: usize,
        /// Its joint.
        joint: usize,
        /// Its kind.
        fault_kind: FaultKind,
    },
    /// A planned fault's window ends.
    FaultEnded {
        /// Its id.
        fault: usize,
        /// Its joint.
        joint: usize,
        /// Its kind.
        fault_kind: FaultKind,
    },
    /// The plant asks the supervisor to signal a joint's agent now (a planned kill or stall).
    RequestSignal {
        /// The joint.
        joint: usize,
        /// The signal.
        signal: AgentSignal,
        /// The fault that asks for it.
        fault: usize,
        /// The module slot whose process to signal (a, unless the joint has a hot standby).
        #[serde(default)]
        slot: crate::ModuleSlot,
    },
    /// Hot standby: the twin's commands are applied from this tick on (the active module was
    /// killed, stalled, died or fell silent); `slot` is the new active module's.
    StandbyTakeover {
        /// The joint.
        joint: usize,
        /// The slot now active.
        slot: crate::ModuleSlot,
        /// What ended the previous active module's turn.
        cause: TakeoverCause,
    },
    /// Hot standby, realtime: the twin's command was applied for a tick its active module did
    /// not answer in time (the first tick of such a run of ticks; the roles do not swap).
    StandbyCovered {
        /// The joint.
        joint: usize,
        /// The twin's slot.
        slot: crate::ModuleSlot,
    },
    /// Hot standby: a twin is in step, restored from the active module's checkpoint (or from
    /// the start of the run).
    StandbyUp {
        /// The joint.
        joint: usize,
        /// The twin's slot.
        slot: crate::ModuleSlot,
    },
    /// Hot standby: the twin stopped (killed, stalled, died or silent); the joint runs on its
    /// active module alone until a new twin is up.
    StandbyDown {
        /// The joint.
        joint: usize,
        /// The twin's slot.
        slot: crate::ModuleSlot,
        /// What stopped it.
        cause: TakeoverCause,
    },
    /// Hot standby: the twin's answer to a tick differs from the active module's (torque or
    /// checkpoint, bit for bit, outside a corrupt fault's window): their states are no longer
    /// equal. Reported once until the twin is replaced.
    StandbyDiverged {
        /// The joint.
        joint: usize,
        /// The twin's slot.
        slot: crate::ModuleSlot,
    },
    /// Hot standby, realtime: the twin's answer differed from the active module's, and the
    /// plant sent the twin the active module's newest checkpoint to continue from (one
    /// module stepped over a measurement the other took, so their states parted).
    StandbyResynced {
        /// The joint.
        joint: usize,
        /// The twin's slot.
        slot: crate::ModuleSlot,
    },
    /// Lockstep: the plant waits for the restarted agent of a planned kill.
    AwaitingRestart {
        /// The joint.
        joint: usize,
    },

    // ---- the supervisor's ----
    /// The run starts.
    RunStarted {
        /// The run's identity.
        run_id: String,
        /// The configuration's name.
        config: String,
        /// `lockstep` or `realtime`.
        mode: crate::RunMode,
        /// `distributed` or `in_process`.
        runner: String,
        /// Joints.
        joints: usize,
    },
    /// A child process started.
    ProcessStarted {
        /// Its name (`plant`, `agent-1`).
        process: String,
        /// Its joint, for an agent.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        joint: Option<usize>,
        /// Its pid (on its host, for a remote agent).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pid: Option<u32>,
        /// The command line, or where it runs for a remote agent.
        command: String,
    },
    /// The plant and every agent are ready.
    AllReady {
        /// Agents.
        agents: usize,
        /// Time from the plant's start, ms.
        after_ms: f64,
    },
    /// What the kernel granted a process (`runtime.rt`), observed from outside.
    RtState {
        /// The process.
        process: String,
        /// Its scheduling state.
        state: crate::rt::RtState,
    },
    /// A child's memory at the end of the run.
    ProcessMemory {
        /// The process.
        process: String,
        /// Resident set size, kB.
        rss_kb: u64,
        /// Proportional set size, kB.
        pss_kb: u64,
    },
    /// A signal sent to an agent.
    SignalSent {
        /// The joint.
        joint: usize,
        /// The process.
        process: String,
        /// The signal.
        signal: AgentSignal,
        /// The fault that asked for it.
        fault: usize,
    },
    /// An agent died by a planned kill.
    ProcessKilled {
        /// The joint.
        joint: usize,
        /// The process.
        process: String,
        /// How it ended (`signal 9`, `exit status 1`).
        status: String,
        /// Where it ran, for a remote agent, and its host's report.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        place: Option<String>,
    },
    /// A child died unplanned, or a remote agent could not be started.
    ProcessDied {
        /// The process.
        process: String,
        /// Its joint, for an agent.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        joint: Option<usize>,
        /// How it ended, or why it could not start.
        status: String,
        /// Where it ran, for a remote agent, and its host's report.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        place: Option<String>,
    },
    /// An agent was started again.
    ProcessRestarted {
        /// The joint.
        joint: usize,
        /// The restart's number over the run (1 = first).
        restart: u32,
        /// Where it runs.
        place: String,
    },
    /// The restart limit stopped the run.
    RestartLimitExceeded {
        /// The joint.
        joint: usize,
        /// The run's failure message.
        message: String,
    },
    /// SIGINT or SIGTERM reached the supervisor.
    Interrupted,
    /// A child exited at the end of the run.
    ProcessExited {
        /// The process.
        process: String,
        /// How it ended.
        status: String,
    },
    /// The run ended.
    RunFinished {
        /// `completed`, `failed`, `interrupted`, ... (`summary.json` `status`).
        status: String,
    },
    /// The supervisor listens for the host daemons of remote joints.
    Listening {
        /// The zenoh endpoint.
        endpoint: String,
        /// How the endpoint is protected (`insecure`: plain TCP others reach, accepted with
        /// `--insecure`); absent in logs written before it was recorded.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        protection: Option<LinkProtection>,
        /// The hosts it waits for.
        hosts: Vec<String>,
        /// The remote joints.
        joints: Vec<usize>,
    },
    /// A host daemon was accepted.
    HostConnected {
        /// The host's name.
        host: String,
        /// The daemon's pid on its machine.
        pid: u32,
        /// The machine's host name.
        machine: String,
        /// The daemon's version.
        version: String,
        /// Its protocol fingerprint.
        fingerprint: String,
    },
    /// A host daemon was refused.
    HostRefused {
        /// The host name it gave.
        host: String,
        /// Why (another build, a name taken).
        reason: String,
    },
    /// A host's session ended; its agents count as killed and the restart policy applies
    /// when it comes back.
    HostLost {
        /// The host.
        host: String,
        /// Its joints.
        joints: Vec<usize>,
    },
    /// A kind this version does not know (reading a newer log).
    #[serde(other)]
    Unknown,
}

impl RunEvent {
    /// The joint the event concerns, if one.
    pub fn joint(&self) -> Option<usize> {
        use RunEvent::*;
        match self {
            FallbackStart { joint }
            | FallbackEnd { joint, .. }
            | FallbackSafeAction { joint, .. }
            | CommandRejected { joint, .. }
            | JointDown { joint, .. }
            | JointUp { joint, .. }
            | FaultStarted { joint, .. }
            | FaultEnded { joint, .. }
            | RequestSignal { joint, .. }
            | StandbyTakeover { joint, .. }
            | StandbyUp { joint, .. }
            | StandbyCovered { joint, .. }
            | StandbyDown { joint, .. }
            | StandbyDiverged { joint, .. }
            | StandbyResynced { joint, .. }
            | AwaitingRestart { joint }
            | SignalSent { joint, .. }
            | ProcessKilled { joint, .. }
            | ProcessRestarted { joint, .. }
            | RestartLimitExceeded { joint, .. } => Some(*joint),
            ProcessStarted { joint, .. } | ProcessDied { joint, .. } => *joint,
            _ => None,
        }
    }
}

/// Who wrote an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum EventSource {
    /// The supervisor itself.
    Supervisor,
    /// The plant (sent over `mrm/plant/events`, or the in-process runner's engine).
    Plant,
}

/// One line of `events.jsonl`: when, who, at which tick, and the event's own fields beside its
/// `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct EventRecord {
    /// RFC 3339 UTC.
    pub wall_time: String,
    /// CLOCK_MONOTONIC, ns (comparable with the latency timestamps).
    pub monotonic_ns: u64,
    /// Who wrote it.
    pub source: EventSource,
    /// The tick, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tick: Option<u64>,
    /// What happened.
    #[serde(flatten)]
    pub event: RunEvent,
}

/// Reads `events.jsonl` of a run directory. Lines that do not parse (a last line cut by a
/// crash) are skipped; an absent file is an empty log.
pub fn read_events(dir: &std::path::Path) -> Vec<EventRecord> {
    std::fs::read_to_string(crate::layout::events(dir))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

// ---- the wire form: the only place where a kind is a number ----

const FALLBACK_START: u32 = 1;
const FALLBACK_END: u32 = 2;
const COMMAND_REJECTED: u32 = 3;
const JOINT_DOWN: u32 = 4;
const JOINT_UP: u32 = 5;
const FALLBACK_SAFE_ACTION: u32 = 6;
const TICK_LATE: u32 = 7;
const FAULT_STARTED: u32 = 8;
const FAULT_ENDED: u32 = 9;
const REQUEST_SIGNAL: u32 = 10;
const AWAITING_RESTART: u32 = 11;
const STANDBY_TAKEOVER: u32 = 12;
const STANDBY_UP: u32 = 13;
const STANDBY_DOWN: u32 = 14;
const STANDBY_DIVERGED: u32 = 15;
const STANDBY_COVERED: u32 = 16;
const STANDBY_RESYNCED: u32 = 17;

/// Both directions of a unit enum's wire code, from one table.
macro_rules! wire_codes {
    ($to:ident, $of:ident, $t:ident { $($v:ident = $c:literal),+ $(,)? }) => {
        fn $to(x: $t) -> u32 {
            match x { $($t::$v => $c),+ }
        }
        fn $of(code: u32) -> Option<$t> {
            match code { $($c => Some($t::$v),)+ _ => None }
        }
    };
}

wire_codes!(fault_kind_code, fault_kind_of, FaultKind { Kill = 0, Stall = 1, Delay = 2, Drop = 3, Corrupt = 4 });
wire_codes!(signal_code, signal_of, AgentSignal { Kill = 0, Stop = 1, Continue = 2 });
wire_codes!(reason_code, reason_of, RejectReason {
    WrongJoint = 0,
    WrongTick = 1,
    NotFinite = 2,
    Absurd = 3,
    AgentRefusedMeasurement = 4,
    WrongTermCount = 5,
});
wire_codes!(comeback_code, comeback_of, Comeback { Cold = 0, Warm = 1, Recovered = 2 });
wire_codes!(cause_code, cause_of, TakeoverCause { Kill = 0, Stall = 1, Died = 2, Silent = 3 });

fn slot_value(slot: crate::ModuleSlot) -> f64 {
    slot.index() as f64
}

fn slot_of(value: f64) -> Option<crate::ModuleSlot> {
    match value {
        0.0 => Some(crate::ModuleSlot::A),
        1.0 => Some(crate::ModuleSlot::B),
        _ => None,
    }
}

impl RunEvent {
    /// The event as the plant sends it over iceoryx2, at `tick` and `monotonic_ns`; `None`
    /// for the supervisor's own kinds, which never travel.
    pub fn to_sample(&self, tick: u64, monotonic_ns: u64) -> Option<crate::EventSample> {
        use RunEvent::*;
        let (code, joint, detail, fault, value) = match *self {
            FallbackStart { joint } => (FALLBACK_START, joint as i32, 0, 0, 0.0),
            FallbackEnd { joint, ticks } => (FALLBACK_END, joint as i32, 0, 0, ticks as f64),
            FallbackSafeAction { joint, ticks } => (FALLBACK_SAFE_ACTION, joint as i32, 0, 0, ticks as f64),
            CommandRejected { joint, reason, torque_nm } => {
                (COMMAND_REJECTED, joint as i32, reason_code(reason), 0, torque_nm.unwrap_or(f64::NAN))
            }
            JointDown { joint, silent_ms } => (JOINT_DOWN, joint as i32, 0, 0, silent_ms),
            JointUp { joint, how } => (JOINT_UP, joint as i32, comeback_code(how), 0, 0.0),
            TickLate { late_us } => (TICK_LATE, -1, 0, 0, late_us),
            FaultStarted { fault, joint, fault_kind } => {
                (FAULT_STARTED, joint as i32, fault_kind_code(fault_kind), fault as u32, 0.0)
            }
            FaultEnded { fault, joint, fault_kind } => {
                (FAULT_ENDED, joint as i32, fault_kind_code(fault_kind), fault as u32, 0.0)
            }
            RequestSignal { joint, signal, fault, slot } => {
                (REQUEST_SIGNAL, joint as i32, signal_code(signal), fault as u32, slot_value(slot))
            }
            StandbyTakeover { joint, slot, cause } => (STANDBY_TAKEOVER, joint as i32, cause_code(cause), 0, slot_value(slot)),
            StandbyUp { joint, slot } => (STANDBY_UP, joint as i32, 0, 0, slot_value(slot)),
            StandbyDown { joint, slot, cause } => (STANDBY_DOWN, joint as i32, cause_code(cause), 0, slot_value(slot)),
            StandbyDiverged { joint, slot } => (STANDBY_DIVERGED, joint as i32, 0, 0, slot_value(slot)),
            StandbyCovered { joint, slot } => (STANDBY_COVERED, joint as i32, 0, 0, slot_value(slot)),
            StandbyResynced { joint, slot } => (STANDBY_RESYNCED, joint as i32, 0, 0, slot_value(slot)),
            AwaitingRestart { joint } => (AWAITING_RESTART, joint as i32, 0, 0, 0.0),
            _ => return None,
        };
        Some(crate::EventSample { tick, monotonic_ns, code, joint, detail, fault, value })
    }

    /// The plant event a sample carries; `None` for a sample no build of this protocol sends
    /// (an unknown code, a code out of range).
    pub fn from_sample(s: &crate::EventSample) -> Option<RunEvent> {
        let joint = usize::try_from(s.joint).ok();
        let fault = s.fault as usize;
        Some(match s.code {
            FALLBACK_START => RunEvent::FallbackStart { joint: joint? },
            FALLBACK_END => RunEvent::FallbackEnd { joint: joint?, ticks: s.value as u64 },
            FALLBACK_SAFE_ACTION => RunEvent::FallbackSafeAction { joint: joint?, ticks: s.value as u64 },
            COMMAND_REJECTED => RunEvent::CommandRejected {
                joint: joint?,
                reason: reason_of(s.detail)?,
                torque_nm: s.value.is_finite().then_some(s.value),
            },
            JOINT_DOWN => RunEvent::JointDown { joint: joint?, silent_ms: s.value },
            JOINT_UP => RunEvent::JointUp { joint: joint?, how: comeback_of(s.detail)? },
            TICK_LATE => RunEvent::TickLate { late_us: s.value },
            FAULT_STARTED => RunEvent::FaultStarted { fault, joint: joint?, fault_kind: fault_kind_of(s.detail)? },
            FAULT_ENDED => RunEvent::FaultEnded { fault, joint: joint?, fault_kind: fault_kind_of(s.detail)? },
            REQUEST_SIGNAL => {
                RunEvent::RequestSignal { joint: joint?, signal: signal_of(s.detail)?, fault, slot: slot_of(s.value)? }
            }
            STANDBY_TAKEOVER => RunEvent::StandbyTakeover { joint: joint?, slot: slot_of(s.value)?, cause: cause_of(s.detail)? },
            STANDBY_UP => RunEvent::StandbyUp { joint: joint?, slot: slot_of(s.value)? },
            STANDBY_DOWN => RunEvent::StandbyDown { joint: joint?, slot: slot_of(s.value)?, cause: cause_of(s.detail)? },
            STANDBY_DIVERGED => RunEvent::StandbyDiverged { joint: joint?, slot: slot_of(s.value)? },
            STANDBY_COVERED => RunEvent::StandbyCovered { joint: joint?, slot: slot_of(s.value)? },
            STANDBY_RESYNCED => RunEvent::StandbyResynced { joint: joint?, slot: slot_of(s.value)? },
            AWAITING_RESTART => RunEvent::AwaitingRestart { joint: joint? },
            _ => return None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant_events() -> Vec<RunEvent> {
        vec![
            RunEvent::FallbackStart { joint: 1 },
            RunEvent::FallbackEnd { joint: 0, ticks: 100 },
            RunEvent::FallbackSafeAction { joint: 2, ticks: 11 },
            RunEvent::CommandRejected { joint: 1, reason: RejectReason::Absurd, torque_nm: Some(1e6) },
            RunEvent::CommandRejected { joint: 1, reason: RejectReason::NotFinite, torque_nm: None },
            RunEvent::JointDown { joint: 3, silent_ms: 101.5 },
            RunEvent::JointUp { joint: 3, how: Comeback::Recovered },
            RunEvent::TickLate { late_us: 1234.5 },
            RunEvent::FaultStarted { fault: 2, joint: 1, fault_kind: FaultKind::Stall },
            RunEvent::FaultEnded { fault: 2, joint: 1, fault_kind: FaultKind::Stall },
            RunEvent::RequestSignal { joint: 1, signal: AgentSignal::Stop, fault: 2, slot: crate::ModuleSlot::A },
            RunEvent::RequestSignal { joint: 1, signal: AgentSignal::Kill, fault: 3, slot: crate::ModuleSlot::B },
            RunEvent::StandbyTakeover { joint: 2, slot: crate::ModuleSlot::B, cause: TakeoverCause::Kill },
            RunEvent::StandbyTakeover { joint: 2, slot: crate::ModuleSlot::A, cause: TakeoverCause::Silent },
            RunEvent::StandbyUp { joint: 2, slot: crate::ModuleSlot::A },
            RunEvent::StandbyDown { joint: 0, slot: crate::ModuleSlot::B, cause: TakeoverCause::Died },
            RunEvent::StandbyDiverged { joint: 1, slot: crate::ModuleSlot::B },
            RunEvent::StandbyCovered { joint: 3, slot: crate::ModuleSlot::A },
            RunEvent::StandbyResynced { joint: 2, slot: crate::ModuleSlot::B },
            RunEvent::AwaitingRestart { joint: 0 },
        ]
    }

    #[test]
    fn every_plant_event_survives_its_wire_form() {
        for e in plant_events() {
            let s = e.to_sample(42, 7).unwrap_or_else(|| panic!("{e:?} has no wire form"));
            assert_eq!((s.tick, s.monotonic_ns), (42, 7));
            assert_eq!(RunEvent::from_sample(&s), Some(e.clone()), "{e:?}");
        }
        assert_eq!(RunEvent::Interrupted.to_sample(0, 0), None, "the supervisor's events never travel");
        let bogus = crate::EventSample { code: 999, ..Default::default() };
        assert_eq!(RunEvent::from_sample(&bogus), None);
        let no_joint = RunEvent::FallbackStart { joint: 0 }.to_sample(0, 0).map(|s| crate::EventSample { joint: -1, ..s });
        assert_eq!(RunEvent::from_sample(&no_joint.unwrap()), None, "a joint event needs its joint");
    }

    #[test]
    fn a_record_is_one_flat_json_object_with_its_kind_and_fields_and_reads_back_as_written() {
        let r = EventRecord {
            wall_time: "2026-01-01T00:00:00.000000Z".into(),
            monotonic_ns: 5,
            source: EventSource::Plant,
            tick: Some(7),
            event: RunEvent::JointDown { joint: 2, silent_ms: 100.0 },
        };
        let line = serde_json::to_string(&r).unwrap();
        assert_eq!(
            line,
            r#"{"wall_time":"2026-01-01T00:00:00.000000Z","monotonic_ns":5,"source":"plant","tick":7,"kind":"joint_down","joint":2,"silent_ms":100.0}"#
        );
        assert_eq!(serde_json::from_str::<EventRecord>(&line).unwrap(), r);
        assert_eq!(r.event.joint(), Some(2));
        let newer = line.replace("joint_down", "something_new");
        assert_eq!(serde_json::from_str::<EventRecord>(&newer).unwrap().event, RunEvent::Unknown);
    }
}
