//! `mrm-protocol`: everything the processes of a run agree on.
//!
//! - [`messages`]: fixed-size `#[repr(C)]` [`ZeroCopySend`](iceoryx2::prelude::ZeroCopySend)
//!   payloads with versioned type names (iceoryx2 compares type name, size and alignment, not the
//!   layout: a layout change must bump the version in the name);
//! - [`names`]: the service naming scheme and the per-run iceoryx2 prefix;
//! - [`ports`]: the typed port bundle of each role (plant, joint module, supervisor);
//! - [`clock`]: CLOCK_MONOTONIC timestamps;
//! - [`events`]: what happens in a run ([`events::RunEvent`]), its log line and its wire form;
//! - [`record`]: the per-tick run log record (simulated quantities only);
//! - [`latency`]: the latency report of a run;
//! - [`layout`]: the run directory's files;
//! - [`faults`]: fault plans, restart policies and the restart budget;
//! - [`module`]: how a joint-module program declares itself and is started;
//! - [`rt`]: SCHED_FIFO, locked memory and CPU affinity of a process;
//! - [`wire`]: the network frames of remote joints (the same bytes);
//! - [`link`]: how the link to remote joints' hosts is protected.
//!
//! Byte layouts are documented in `docs/protocol.md`.

pub mod clock;
pub mod events;
pub mod faults;
pub mod invalid;
#[cfg(feature = "ipc")]
pub mod ipc;
pub mod latency;
pub mod layout;
pub mod link;
pub mod logging;
pub mod messages;
pub mod module;
pub mod names;
#[cfg(feature = "ipc")]
pub mod ports;
pub mod record;
pub mod reference;
pub mod rt;
pub mod wait;
pub mod wire;

pub use invalid::InvalidParameter;
pub use messages::*;
pub use names::RunIdentity;

/// The time domain of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum), value(rename_all = "snake_case"))]
pub enum RunMode {
    /// Deterministic, as fast as possible: the plant is the clock.
    #[default]
    Lockstep,
    /// Paced by the wall clock at the control rate.
    Realtime,
}

/// A configuration value as one writes it in the TOML file: an enum as its snake_case name
/// (`spin_then_block`, `paper_1khz_safe`), a struct or tagged enum as an inline table
/// (`{ kind = "cosine", amplitude_rad = 0.5, ... }`). Printed output uses this, never Rust's
/// `Debug` names.
pub fn config_text<T: serde::Serialize + ?Sized>(value: &T) -> String {
    match toml::Value::try_from(value) {
        Ok(toml::Value::String(s)) => s,
        Ok(v) => v.to_string(),
        Err(_) => serde_json::to_string(value).unwrap_or_default(),
    }
}

/// Bumped by hand when a format that is not a message layout changes: the service naming
/// scheme, the run-log record, the spec files (faults, references) the supervisor writes.
pub const PROTOCOL_REVISION: u32 = 4;

/// A fingerprint of the protocol, fixed at compile time: every message's name, size, alignment,
/// and each field's name, offset and type (checked against the field: a type written here that
/// is not the field's does not compile), the byte order, [`PROTOCOL_REVISION`] and the crate
/// version. Binaries with different fingerprints never talk to each other: the supervisor
/// starts a sibling `plant-sim` / `joint-agent` only if it reports the same one. Comments and
/// formatting do not change it.
pub const PROTOCOL_FINGERPRINT: u64 = {
    const fn fnv(mut h: u64, bytes: &[u8]) -> u64 {
        let mut i = 0;
        while i < bytes.len() {
            h ^= bytes[i] as u64;
            h = h.wrapping_mul(0x100_0000_01b3);
            i += 1;
        }
        h
    }
    const fn number(h: u64, n: usize) -> u64 {
        fnv(h, &(n as u64).to_le_bytes())
    }
    macro_rules! layout {
        ($h:expr, $t:ty { $($field:ident: $ty:ty),+ $(,)? }) => {{
            // The declared type is the field's, or this does not compile.
            $(
                const _: () = {
                    const fn field(m: &$t) -> &$ty {
                        &m.$field
                    }
                    let _ = field;
                };
            )+
            let mut h = fnv($h, stringify!($t).as_bytes());
            h = number(h, core::mem::size_of::<$t>());
            h = number(h, core::mem::align_of::<$t>());
            $(
                h = fnv(h, stringify!($field).as_bytes());
                h = number(h, core::mem::offset_of!($t, $field));
                h = fnv(h, stringify!($ty).as_bytes());
                h = number(h, core::mem::size_of::<$ty>());
            )+
            h
        }};
    }
    let mut h = 0xcbf2_9ce4_8422_2325;
    h = fnv(h, if cfg!(target_endian = "little") { b"little-endian" } else { b"big-endian" });
    h = layout!(
        h,
        JointMeasurement {
            tick: u64,
            sim_time_s: f64,
            joint: u32,
            flags: u32,
            encoder_position_rad: f64,
            velocity_rad_s: f64,
            torque_sensor_nm: f64,
            plant_publish_ns: u64,
            tick_scheduled_ns: u64,
            reference_position_rad: f64,
            reference_velocity_rad_s: f64,
            reference_acceleration_rad_s2: f64,
        }
    );
    h = layout!(
        h,
        JointCommand {
            tick: u64,
            joint: u32,
            flags: u32,
            torque_nm: f64,
            plant_publish_ns: u64,
            agent_receive_ns: u64,
            agent_send_ns: u64,
            term_count: u32,
            checkpoint_len: u32,
            terms: [f64; MAX_TERMS],
            checkpoint: [f64; MAX_CHECKPOINT],
        }
    );
    h = layout!(
        h,
        JointRestore {
            tick: u64,
            joint: u32,
            flags: u32,
            checkpoint_tick: u64,
            checkpoint_len: u32,
            reserved: u32,
            checkpoint: [f64; MAX_CHECKPOINT],
        }
    );
    h = layout!(
        h,
        PlantStatus {
            tick: u64,
            sim_time_s: f64,
            state: u32,
            reserved: u32,
            joints_up: u64,
            monotonic_ns: u64,
            deadline_misses: u64,
            fallback_ticks: u64,
        }
    );
    h = layout!(h, RunControl { seq: u64, command: u32, joint: i32 });
    h = layout!(h, EventSample { tick: u64, monotonic_ns: u64, code: u32, joint: i32, detail: u32, fault: u32, value: f64 });
    h = number(h, PROTOCOL_REVISION as usize);
    h = fnv(h, env!("CARGO_PKG_VERSION").as_bytes());
    h
};

#[cfg(test)]
mod tests {
    #[test]
    fn config_text_prints_what_one_writes_in_the_file() {
        assert_eq!(super::config_text(&crate::wait::WaitStrategy::SpinThenBlock), "spin_then_block");
        assert_eq!(super::config_text(&crate::RunMode::Realtime), "realtime");
        assert_eq!(super::config_text(&crate::faults::RestartPolicy::OnFailure), "on_failure");
        let r = crate::reference::Reference::Cosine { offset_rad: 0.0, amplitude_rad: 0.5, period_s: 8.0 };
        assert_eq!(super::config_text(&r), r#"{ kind = "cosine", offset_rad = 0.0, amplitude_rad = 0.5, period_s = 8.0 }"#);
    }
}
