//! `mrm-protocol`: everything the processes of a run agree on.
//!
//! - [`messages`]: fixed-size `#[repr(C)]` [`ZeroCopySend`](iceoryx2::prelude::ZeroCopySend)
//!   payloads with versioned type names (iceoryx2 compares type name, size and alignment, not the
//!   layout: a layout change must bump the version in the name);
//! - [`names`]: the service naming scheme and the per-run iceoryx2 prefix;
//! - [`clock`]: CLOCK_MONOTONIC timestamps;
//! - [`record`]: the per-tick run log record (simulated quantities only).
//!
//! Byte layouts are documented in `docs/protocol.md`.

pub mod clock;
pub mod ipc;
pub mod messages;
pub mod names;
pub mod record;
pub mod reference;
pub mod wait;

pub use messages::*;
pub use names::RunIdentity;

/// The time domain of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RunMode {
    /// Deterministic, as fast as possible: the plant is the clock.
    #[default]
    Lockstep,
    /// Paced by the wall clock at the control rate.
    Realtime,
}
