//! The payloads of every service. All are `#[repr(C)]`, fixed-size, little-endian on the
//! supported targets, with a versioned iceoryx2 type name. `docs/protocol.md` gives the byte
//! offsets.
//!
//! Their layouts are checked by the compiler, not asserted by hand: `zerocopy`'s derives refuse
//! a type with padding (`IntoBytes`) or with a field that not every bit pattern is a value of
//! (`FromBytes`: a `bool` or an enum), and the constant assertions below pin each size and the
//! documented offsets. [`crate::PROTOCOL_FINGERPRINT`] hashes every field's name, offset and
//! type, and the byte order.

#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// `JointMeasurement::flags`: the velocity field is valid (the module reports its velocity).
pub const MEASUREMENT_HAS_VELOCITY: u32 = 1;

/// What the plant publishes to joint i's agent at each tick: that module's sensors only.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("mrm.JointMeasurement.v2"))]
pub struct JointMeasurement {
    /// Tick index k (simulated time k T).
    pub tick: u64,
    /// Simulated time of the tick, s.
    pub sim_time_s: f64,
    /// Joint index (0-based, chain order).
    pub joint: u32,
    /// Bit set of `MEASUREMENT_*`.
    pub flags: u32,
    /// Encoder position, rad (quantised by the module's encoder).
    pub encoder_position_rad: f64,
    /// Joint velocity, rad/s; NaN when the module does not report it.
    pub velocity_rad_s: f64,
    /// Joint torque-sensor reading, N m (link side).
    pub torque_sensor_nm: f64,
    /// CLOCK_MONOTONIC when the plant published this sample, ns.
    pub plant_publish_ns: u64,
    /// CLOCK_MONOTONIC when the plant's tick was scheduled (realtime) or started (lockstep), ns.
    pub tick_scheduled_ns: u64,
    /// This joint's reference position x_d at `sim_time_s`, rad.
    pub reference_position_rad: f64,
    /// This joint's reference velocity xd_dot, rad/s.
    pub reference_velocity_rad_s: f64,
    /// This joint's reference acceleration xd_ddot, rad/s^2.
    pub reference_acceleration_rad_s2: f64,
}

/// `JointCommand::flags`: the agent is up and waiting for its first measurement (`tick` is
/// `u64::MAX`).
pub const COMMAND_READY: u32 = 1;
/// `JointCommand::flags`: the agent resumed from a checkpoint (warm restart).
pub const COMMAND_WARM_START: u32 = 2;
/// `JointCommand::flags`: the agent's input measurement failed validation; `torque_nm` is NaN.
pub const COMMAND_BAD_MEASUREMENT: u32 = 4;

/// The most terms a controller may declare (the values it logs every tick by name).
pub const MAX_TERMS: usize = 48;
/// The most values a controller's checkpoint may hold.
pub const MAX_CHECKPOINT: usize = 64;

/// What joint i's agent sends back for tick k: the torque, the values of the terms its
/// controller declares (in the declared order, `term_count` of them) and its checkpoint after
/// the step (`checkpoint_len` values).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("mrm.JointCommand.v2"))]
pub struct JointCommand {
    /// The tick this command answers (`u64::MAX` with `COMMAND_READY`).
    pub tick: u64,
    /// Joint index.
    pub joint: u32,
    /// Bit set of `COMMAND_*`.
    pub flags: u32,
    /// Motor torque command, N m (motor side).
    pub torque_nm: f64,
    /// Echo of the measurement's `plant_publish_ns`.
    pub plant_publish_ns: u64,
    /// CLOCK_MONOTONIC when the agent received the measurement, ns.
    pub agent_receive_ns: u64,
    /// CLOCK_MONOTONIC when the agent sent this command, ns.
    pub agent_send_ns: u64,
    /// How many of `terms` are set (the controller's declared term count).
    pub term_count: u32,
    /// How many of `checkpoint` are set.
    pub checkpoint_len: u32,
    /// The declared terms' values, in the declared order.
    pub terms: [f64; MAX_TERMS],
    /// The controller's state after this step (the plant keeps the latest for warm restarts).
    pub checkpoint: [f64; MAX_CHECKPOINT],
}

impl Default for JointCommand {
    fn default() -> Self {
        zerocopy::FromZeros::new_zeroed()
    }
}

impl JointCommand {
    /// The declared terms' values.
    pub fn terms(&self) -> &[f64] {
        &self.terms[..(self.term_count as usize).min(MAX_TERMS)]
    }

    /// The checkpoint values.
    pub fn checkpoint(&self) -> &[f64] {
        &self.checkpoint[..(self.checkpoint_len as usize).min(MAX_CHECKPOINT)]
    }
}

/// `JointRestore::flags`: restore the checkpoint (warm restart); without it, start cold.
pub const RESTORE_WARM: u32 = 1;

/// `JointRestore::flags`, with [`RESTORE_WARM`]: a realtime run brings a hot standby twin
/// back in step with the active module's checkpoint; the module replaces its state even
/// after it has stepped, and continues after `checkpoint_tick` (docs/faults.md, "Hot
/// standby"). A module of an older build refuses it and stays as it was.
pub const RESTORE_RESYNC: u32 = 2;

/// Sent by the plant to a (re)started agent before its first measurement.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("mrm.JointRestore.v2"))]
pub struct JointRestore {
    /// The tick of the next measurement.
    pub tick: u64,
    /// Joint index.
    pub joint: u32,
    /// Bit set of `RESTORE_*`.
    pub flags: u32,
    /// The tick whose command carried `checkpoint` (the controller resumes after it).
    pub checkpoint_tick: u64,
    /// How many of `checkpoint` are set.
    pub checkpoint_len: u32,
    /// Zero.
    pub reserved: u32,
    /// The state to resume from (the checkpoint of the command of `checkpoint_tick`).
    pub checkpoint: [f64; MAX_CHECKPOINT],
}

impl Default for JointRestore {
    fn default() -> Self {
        zerocopy::FromZeros::new_zeroed()
    }
}

impl JointRestore {
    /// The checkpoint values.
    pub fn checkpoint(&self) -> &[f64] {
        &self.checkpoint[..(self.checkpoint_len as usize).min(MAX_CHECKPOINT)]
    }
}

/// `PlantStatus::state`.
pub mod plant_state {
    /// Services created, waiting for the agents.
    pub const STARTING: u32 = 0;
    /// Every agent has reported ready.
    pub const READY: u32 = 1;
    /// Ticking.
    pub const RUNNING: u32 = 2;
    /// Reached the last tick; log flushed.
    pub const FINISHED: u32 = 3;
    /// Stopped on an error; log flushed.
    pub const FAILED: u32 = 4;
    /// Stopped on a shutdown request; log flushed.
    pub const STOPPED: u32 = 5;
}

/// The plant's periodic status for the supervisor (progress, readiness, end).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("mrm.PlantStatus.v2"))]
pub struct PlantStatus {
    /// Last completed tick.
    pub tick: u64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// One of [`plant_state`].
    pub state: u32,
    /// Zero (the four bytes before `joints_up`, explicit so that the message has no padding).
    pub reserved: u32,
    /// Bit i set: joint i's agent is connected and answering (joints 0..64).
    pub joints_up: u64,
    /// CLOCK_MONOTONIC at publication, ns.
    pub monotonic_ns: u64,
    /// Total deadline misses so far (all joints).
    pub deadline_misses: u64,
    /// Total ticks in fallback so far (all joints).
    pub fallback_ticks: u64,
}

/// `RunControl::command`.
pub mod control {
    /// Stop cleanly: flush logs, drop ports, exit.
    pub const SHUTDOWN: u32 = 1;
    /// Supervisor to plant: the agent of `joint` (its module slot a) died without a planned
    /// kill.
    pub const JOINT_DIED: u32 = 2;
    /// Supervisor to plant: the process in module slot b of `joint` (hot standby) died
    /// without a planned kill.
    pub const SLOT_B_DIED: u32 = 3;
}

/// One of the two module processes of a joint with a hot standby (docs/faults.md, "Hot
/// standby"). Slot a is the joint's only module without a standby; the plant applies the
/// commands of one slot (the active module) while the other's process (the twin) runs the
/// same controller on the same measurements. A takeover swaps the roles, not the slots.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ModuleSlot {
    /// Slot a: `mrm/joint/<i>/command`, process `agent-<i>`.
    #[default]
    A,
    /// Slot b: `mrm/joint/<i>/b/command`, process `agent-<i>b`.
    B,
}

impl ModuleSlot {
    /// The other slot.
    pub fn other(self) -> ModuleSlot {
        match self {
            ModuleSlot::A => ModuleSlot::B,
            ModuleSlot::B => ModuleSlot::A,
        }
    }

    /// 0 for a, 1 for b.
    pub fn index(self) -> usize {
        match self {
            ModuleSlot::A => 0,
            ModuleSlot::B => 1,
        }
    }

    /// The name of joint `j`'s process in this slot: `agent-<j>` or `agent-<j>b`.
    pub fn process_name(self, j: usize) -> String {
        format!("agent-{j}{}", self.suffix())
    }

    /// What names of slot b's things add to slot a's: `""` or `"b"` (`agent-1b`,
    /// `joint_1b.json`, zenoh's `mrm/run/<id>/joint/1b/down`).
    pub fn suffix(self) -> &'static str {
        match self {
            ModuleSlot::A => "",
            ModuleSlot::B => "b",
        }
    }
}

/// Supervisor to every process of the run.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("mrm.RunControl.v1"))]
pub struct RunControl {
    /// Increasing sequence number.
    pub seq: u64,
    /// One of [`control`].
    pub command: u32,
    /// Target joint, or -1 for all.
    pub joint: i32,
}

/// A plant event as it travels over iceoryx2 (`mrm/plant/events`): the fixed-size form of a
/// [`RunEvent`](crate::events::RunEvent) of the plant's. Only
/// [`RunEvent::to_sample`](crate::events::RunEvent::to_sample) writes one and
/// [`RunEvent::from_sample`](crate::events::RunEvent::from_sample) reads one.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("mrm.EventSample.v1"))]
pub struct EventSample {
    /// Tick at which it happened.
    pub tick: u64,
    /// CLOCK_MONOTONIC, ns.
    pub monotonic_ns: u64,
    /// The event's kind (private to `events`).
    pub code: u32,
    /// Joint index or -1.
    pub joint: i32,
    /// A kind-specific code (reject reason, signal, fault kind, how a joint came back).
    pub detail: u32,
    /// The fault id, for the events of a fault.
    pub fault: u32,
    /// A kind-specific number (ticks, ms, us, N m).
    pub value: f64,
}

// The sizes and offsets of docs/protocol.md; a change must bump the type's version.
const _: () = {
    use std::mem::{align_of, offset_of, size_of};
    assert!(size_of::<JointMeasurement>() == 88 && align_of::<JointMeasurement>() == 8);
    assert!(offset_of!(JointMeasurement, encoder_position_rad) == 24);
    assert!(offset_of!(JointMeasurement, torque_sensor_nm) == 40);
    assert!(offset_of!(JointMeasurement, reference_position_rad) == 64);
    assert!(size_of::<JointCommand>() == 56 + 8 * (MAX_TERMS + MAX_CHECKPOINT));
    assert!(offset_of!(JointCommand, torque_nm) == 16 && offset_of!(JointCommand, term_count) == 48);
    assert!(offset_of!(JointCommand, terms) == 56 && offset_of!(JointCommand, checkpoint) == 56 + 8 * MAX_TERMS);
    assert!(size_of::<JointRestore>() == 32 + 8 * MAX_CHECKPOINT && offset_of!(JointRestore, checkpoint) == 32);
    assert!(size_of::<PlantStatus>() == 56 && offset_of!(PlantStatus, joints_up) == 24);
    assert!(size_of::<RunControl>() == 16);
    assert!(size_of::<EventSample>() == 40);
};
