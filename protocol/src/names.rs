//! Run identity, the iceoryx2 configuration of a run, and the service naming scheme.
//!
//! Every run has a unique id; its iceoryx2 resources carry the file prefix `mrm<id>_`
//! (`config.global.prefix`), so concurrent runs never share a resource, and stale resources of
//! a dead run can be found by prefix. Services (all owned and created by the plant, which marks
//! them with the attribute `mrm.run_id = <id>`):
//!
//! | service | pattern | publisher -> subscribers |
//! |---|---|---|
//! | `mrm/joint/<i>/measurement` | pub-sub `JointMeasurement` | plant -> agent i (and observers) |
//! | `mrm/joint/<i>/command` | pub-sub `JointCommand` | agent i (one publisher) -> plant |
//! | `mrm/joint/<i>/restore` | pub-sub `JointRestore` | plant -> agent i |
//! | `mrm/joint/<i>/wake` | event | plant -> agent i |
//! | `mrm/plant/wake` | event | agents -> plant (event id = joint) |
//! | `mrm/plant/status` | pub-sub `PlantStatus` | plant -> supervisor |
//! | `mrm/plant/events` | pub-sub `EventSample` | plant -> supervisor |
//! | `mrm/run/control` | pub-sub `RunControl` | supervisor -> everyone |

#[cfg(feature = "ipc")]
use iceoryx2::config::Config;
#[cfg(feature = "ipc")]
use iceoryx2::prelude::{FileName, SemanticString};

/// Attribute key every service of a run carries.
pub const RUN_ID_ATTRIBUTE: &str = "mrm.run_id";

/// Prefix of every iceoryx2 resource file of every run (`mrm<id>_...`).
pub const RESOURCE_PREFIX: &str = "mrm";

/// Why a run identity is not acceptable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RunIdError {
    /// Not 1-24 characters of `[0-9a-z]`.
    #[error("run id `{0}` must be 1-24 lowercase letters or digits")]
    Malformed(String),
}

/// The identity of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunIdentity {
    id: String,
}

impl RunIdentity {
    /// A fresh identity, unique on this host: time, process id and a counter, base 36.
    pub fn unique() -> RunIdentity {
        use std::sync::atomic::{AtomicU64, Ordering};
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let t = crate::clock::wall_ns() ^ crate::clock::monotonic_ns().rotate_left(17);
        let mix =
            t ^ ((std::process::id() as u64) << 40) ^ COUNTER.fetch_add(1, Ordering::Relaxed).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut x = mix;
        let mut s = String::new();
        for _ in 0..12 {
            let d = (x % 36) as u8;
            s.push(if d < 10 { (b'0' + d) as char } else { (b'a' + d - 10) as char });
            x /= 36;
        }
        RunIdentity { id: s }
    }

    /// An identity from its text form.
    pub fn parse(id: &str) -> Result<RunIdentity, RunIdError> {
        if id.is_empty() || id.len() > 24 || !id.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit()) {
            return Err(RunIdError::Malformed(id.to_string()));
        }
        Ok(RunIdentity { id: id.to_string() })
    }

    /// The id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The iceoryx2 file prefix of this run's resources.
    pub fn resource_prefix(&self) -> String {
        format!("{RESOURCE_PREFIX}{}_", self.id)
    }

    /// An iceoryx2 configuration that isolates this run's resources.
    #[cfg(feature = "ipc")]
    pub fn iceoryx_config(&self) -> Config {
        let mut config = Config::default();
        config.global.prefix = FileName::new(self.resource_prefix().as_bytes()).expect("run prefix is a valid file name");
        config
    }

    /// `mrm/joint/<i>/measurement`.
    pub fn measurement_service(joint: usize) -> String {
        format!("mrm/joint/{joint}/measurement")
    }

    /// `mrm/joint/<i>/command`.
    pub fn command_service(joint: usize) -> String {
        format!("mrm/joint/{joint}/command")
    }

    /// `mrm/joint/<i>/restore`.
    pub fn restore_service(joint: usize) -> String {
        format!("mrm/joint/{joint}/restore")
    }

    /// The command service of joint `i`'s module slot: slot a is [`RunIdentity::command_service`],
    /// slot b (a hot standby's second process) `mrm/joint/<i>/b/command`.
    pub fn slot_command_service(joint: usize, slot: crate::ModuleSlot) -> String {
        match slot {
            crate::ModuleSlot::A => Self::command_service(joint),
            crate::ModuleSlot::B => format!("mrm/joint/{joint}/b/command"),
        }
    }

    /// The restore service of joint `i`'s module slot (slot b: `mrm/joint/<i>/b/restore`).
    pub fn slot_restore_service(joint: usize, slot: crate::ModuleSlot) -> String {
        match slot {
            crate::ModuleSlot::A => Self::restore_service(joint),
            crate::ModuleSlot::B => format!("mrm/joint/{joint}/b/restore"),
        }
    }

    /// `mrm/joint/<i>/wake`.
    pub fn agent_wake_service(joint: usize) -> String {
        format!("mrm/joint/{joint}/wake")
    }

    /// `mrm/plant/wake`.
    pub const PLANT_WAKE_SERVICE: &'static str = "mrm/plant/wake";
    /// `mrm/plant/status`.
    pub const STATUS_SERVICE: &'static str = "mrm/plant/status";
    /// `mrm/plant/events`.
    pub const EVENTS_SERVICE: &'static str = "mrm/plant/events";
    /// `mrm/run/control`.
    pub const CONTROL_SERVICE: &'static str = "mrm/run/control";
}

impl std::fmt::Display for RunIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unique_ids_differ_and_parse_back() {
        let a = RunIdentity::unique();
        let b = RunIdentity::unique();
        assert_ne!(a, b);
        assert_eq!(RunIdentity::parse(a.id()).unwrap(), a);
        assert!(RunIdentity::parse("Bad-Id").is_err());
        assert!(a.resource_prefix().starts_with("mrm") && a.resource_prefix().ends_with('_'));
        let cfg = a.iceoryx_config();
        assert_eq!(cfg.global.prefix.as_bytes(), a.resource_prefix().as_bytes());
    }
}
