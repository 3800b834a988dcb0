//! Joint modules on other hosts, over zenoh (docs/multi-host.md).
//!
//! A joint with `[[joint]] host = "NAME"` runs its agent on the machine where `mrm host
//! --name NAME --connect tcp/ADDR:PORT` runs; the supervisor listens on `runtime.listen`
//! (`mrm run --listen`). Three parts:
//!
//! - [`gateway`] (in the supervisor): for each remote joint it opens the plant's iceoryx2
//!   services exactly as a local agent would, and carries the joint's messages to and from
//!   zenoh. The plant cannot tell a remote joint from a local one, so lockstep runs are
//!   byte-identical and the plant's watchdog, fallback and restore work unchanged.
//! - [`daemon`] (`mrm host`): receives each agent's spec over zenoh, spawns `mrm agent`
//!   there, watches it, restarts it on the supervisor's order and carries out process faults.
//! - [`agent`]: the agent loop over zenoh (the controller is the local agent's own
//!   [`AgentCore`](joint_agent::agent::AgentCore)).
//!
//! The supervisor side of the hosts (hello, fingerprint check, orders, host loss) is
//! [`hosts`]; the zenoh sessions are built by [`session`].
//!
//! # Key expressions
//!
//! | key | payload | from -> to |
//! |---|---|---|
//! | `mrm/host/<name>/report` | JSON [`Report`] | daemon -> supervisor |
//! | `mrm/host/<name>/order/<instance>` | JSON [`Order`] | supervisor -> that daemon process ([`Hello::instance`]) |
//! | `mrm/host/<name>/alive/<instance>` | liveliness token | daemon (its loss: that daemon is gone) |
//! | `mrm/host/<name>/ping`, `.../pong` | any bytes, echoed | bench -> daemon -> bench (the bare zenoh round trip) |
//! | `mrm/run/<run id>/supervisor` | liveliness token | supervisor (its loss: stop the agents) |
//! | `mrm/run/<run id>/joint/<i>/down` | [`mrm_protocol::wire`] frames: restore, measurement, control; attachment = [`seal`] | gateway -> agent i |
//! | `mrm/run/<run id>/joint/<i>/up` | command frames; attachment = [`seal`] | agent i -> gateway |
//! | `mrm/run/<run id>/joint/<i>b/down`, `.../<i>b/up` | the same for joint i's hot standby twin (module slot b, `[[joint]] standby_host`) | gateway <-> twin |

pub mod agent;
pub mod bridge;
pub mod certs;
pub mod daemon;
pub mod gateway;
pub mod hosts;
pub mod ping;
pub mod seal;
pub mod session;

use mrm_protocol::ModuleSlot;
use serde::{Deserialize, Serialize};

pub use session::RemoteError;

/// One module process a host runs: joint `joint`'s module in `slot` (slot b: the joint's hot
/// standby twin, docs/faults.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct ModuleId {
    /// The joint.
    pub joint: usize,
    /// Its module slot.
    pub slot: ModuleSlot,
}

impl ModuleId {
    /// Joint `joint`'s module in slot a (its only one without a standby).
    pub fn a(joint: usize) -> ModuleId {
        ModuleId { joint, slot: ModuleSlot::A }
    }

    /// The key chunk and file-name part: `1` for joint 1's slot a, `1b` for its slot b.
    pub fn chunk(&self) -> String {
        format!("{}{}", self.joint, self.slot.suffix())
    }

    /// Its process name: `agent-1` or `agent-1b`.
    pub fn process_name(&self) -> String {
        self.slot.process_name(self.joint)
    }
}

impl std::fmt::Display for ModuleId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.slot {
            ModuleSlot::A => write!(f, "joint {}", self.joint),
            ModuleSlot::B => write!(f, "joint {}'s twin", self.joint),
        }
    }
}

/// The protocol fingerprint as hosts print and compare it.
pub fn fingerprint() -> String {
    format!("{:016x}", mrm_protocol::PROTOCOL_FINGERPRINT)
}

/// This build's version, as hosts print it next to the fingerprint.
pub fn version() -> String {
    format!("mrm {}", env!("CARGO_PKG_VERSION"))
}

/// The kernel's boot id: two processes with the same one share CLOCK_MONOTONIC, so the
/// agent's timestamps can be used as they are (else the gateway maps them, see
/// [`gateway`]).
pub fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id").map(|s| s.trim().to_string()).unwrap_or_default()
}

/// What a host daemon says about itself when it connects.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// The host's name (`mrm host --name`).
    pub name: String,
    /// Its [`fingerprint`].
    pub fingerprint: String,
    /// Its [`version`].
    pub version: String,
    /// The daemon's process id on its machine.
    pub pid: u32,
    /// The machine's host name.
    pub hostname: String,
    /// Its [`boot_id`].
    pub boot_id: String,
    /// This daemon process's random id: orders go to `mrm/host/<name>/order/<instance>`, so
    /// that a standby daemon of the same name never acts on them.
    pub instance: String,
}

/// What the supervisor asks a host daemon.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "order", rename_all = "snake_case")]
pub enum Order {
    /// The daemon is accepted for run `run_id`.
    Welcome {
        /// The run.
        run_id: String,
    },
    /// The daemon is refused: another build (it exits), or a name that a connected daemon
    /// holds (`retry`: it waits and says hello again, and takes over when that one is gone).
    Refused {
        /// Why, for the daemon's user.
        reason: String,
        /// Whether saying hello again later can succeed.
        #[serde(default)]
        retry: bool,
    },
    /// Start joint `joint`'s agent with this spec (the agent's JSON spec, whole: the host
    /// needs no file from the supervisor's machine).
    Spawn {
        /// The joint.
        joint: usize,
        /// The joint's module slot (b: its hot standby twin; absent: a).
        #[serde(default)]
        slot: ModuleSlot,
        /// The incarnation's id (in reports and signal orders).
        token: u64,
        /// The incarnation's key, 64 hex digits ([`seal`]): the agent opens its down frames
        /// and seals its commands with it.
        key: String,
        /// The agent spec.
        spec: Box<joint_agent::agent::AgentSpec>,
        /// Bare transport (echo, no controller).
        bare: bool,
    },
    /// Send a signal to the agent of `joint` (its incarnation `token`) of run `run_id`.
    Signal {
        /// The run.
        run_id: String,
        /// The joint.
        joint: usize,
        /// The joint's module slot (b: its hot standby twin; absent: a).
        #[serde(default)]
        slot: ModuleSlot,
        /// The incarnation.
        token: u64,
        /// The signal number.
        signal: i32,
    },
    /// The run is over: stop every agent of it.
    EndRun {
        /// The run.
        run_id: String,
    },
}

/// What a host daemon tells the supervisor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "report", rename_all = "snake_case")]
pub enum Report {
    /// The daemon is up and waits for a run (sent until it is welcomed).
    Hello(Hello),
    /// An agent started.
    Spawned {
        /// The joint.
        joint: usize,
        /// The joint's module slot (b: its hot standby twin; absent: a).
        #[serde(default)]
        slot: ModuleSlot,
        /// Its incarnation.
        token: u64,
        /// Its process id on the host.
        pid: u32,
    },
    /// An agent could not be started.
    SpawnFailed {
        /// The joint.
        joint: usize,
        /// The joint's module slot (b: its hot standby twin; absent: a).
        #[serde(default)]
        slot: ModuleSlot,
        /// Its incarnation.
        token: u64,
        /// Why.
        error: String,
    },
    /// An agent exited.
    Exited {
        /// The joint.
        joint: usize,
        /// The joint's module slot (b: its hot standby twin; absent: a).
        #[serde(default)]
        slot: ModuleSlot,
        /// Its incarnation.
        token: u64,
        /// The raw wait status (`ExitStatusExt::from_raw`).
        status: i32,
        /// The last lines of its log on the host.
        log_tail: String,
    },
}

/// `mrm/host/<name>/report`.
pub fn report_key(host: &str) -> String {
    format!("mrm/host/{host}/report")
}

/// `mrm/host/<name>/order/<instance>`.
pub fn order_key(host: &str, instance: &str) -> String {
    format!("mrm/host/{host}/order/{instance}")
}

/// `mrm/host/<name>/alive/<instance>`.
pub fn alive_key(host: &str, instance: &str) -> String {
    format!("mrm/host/{host}/alive/{instance}")
}

/// `mrm/host/<name>/ping`: the bare round trip's outbound leg (the daemon answers on
/// [`pong_key`]).
pub fn ping_key(host: &str) -> String {
    format!("mrm/host/{host}/ping")
}

/// `mrm/host/<name>/pong`.
pub fn pong_key(host: &str) -> String {
    format!("mrm/host/{host}/pong")
}

/// `mrm/run/<run id>/supervisor`.
pub fn supervisor_key(run_id: &str) -> String {
    format!("mrm/run/{run_id}/supervisor")
}

/// `mrm/run/<run id>/joint/<i>/down`.
pub fn down_key(run_id: &str, joint: usize) -> String {
    module_down_key(run_id, ModuleId::a(joint))
}

/// `mrm/run/<run id>/joint/<i>/up`.
pub fn up_key(run_id: &str, joint: usize) -> String {
    module_up_key(run_id, ModuleId::a(joint))
}

/// `mrm/run/<run id>/joint/<i>/down`, or `.../joint/<i>b/down` for slot b.
pub fn module_down_key(run_id: &str, module: ModuleId) -> String {
    format!("mrm/run/{run_id}/joint/{}/down", module.chunk())
}

/// `mrm/run/<run id>/joint/<i>/up`, or `.../joint/<i>b/up` for slot b.
pub fn module_up_key(run_id: &str, module: ModuleId) -> String {
    format!("mrm/run/{run_id}/joint/{}/up", module.chunk())
}

pub use crate::config::valid_host_name;

/// A zenoh subscriber with the default FIFO channel.
pub type FifoSubscriber = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// The next sample of `subscriber`, waiting as the run's strategy says (as the local processes
/// wait on iceoryx2): `block` sleeps in the channel; `spin_then_block` polls for `spin`, then
/// sleeps; `yield` polls with `sched_yield`. `None` after 100 ms without a sample, or on
/// termination.
pub fn receive(
    subscriber: &FifoSubscriber,
    strategy: mrm_protocol::wait::WaitStrategy,
    spin: std::time::Duration,
) -> Option<zenoh::sample::Sample> {
    use mrm_protocol::wait::WaitStrategy;
    use std::time::{Duration, Instant};
    let budget = match strategy {
        WaitStrategy::Block => Duration::ZERO,
        WaitStrategy::SpinThenBlock => spin,
        WaitStrategy::Yield => Duration::from_millis(100),
    };
    if !budget.is_zero() {
        let start = Instant::now();
        while start.elapsed() < budget {
            if let Ok(Some(s)) = subscriber.try_recv() {
                return Some(s);
            }
            if mrm_protocol::wait::termination_requested() {
                return None;
            }
            std::thread::yield_now();
        }
        if strategy == WaitStrategy::Yield {
            return None;
        }
    }
    subscriber.recv_timeout(Duration::from_millis(100)).ok().flatten()
}

/// A fresh incarnation token (never 0, which means "nobody").
pub fn new_token(joint: usize) -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(mrm_protocol::clock::monotonic_ns());
    h.write_usize(joint);
    h.write_u32(std::process::id());
    h.finish().max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orders_and_reports_are_tagged_json_that_reads_back() {
        let o = Order::Signal { run_id: "r1".into(), joint: 2, slot: ModuleSlot::B, token: 7, signal: 9 };
        let text = serde_json::to_string(&o).unwrap();
        assert_eq!(text, r#"{"order":"signal","run_id":"r1","joint":2,"slot":"b","token":7,"signal":9}"#);
        assert_eq!(serde_json::from_str::<Order>(&text).unwrap(), o);
        // Without a slot: slot a.
        let old = r#"{"order":"signal","run_id":"r1","joint":2,"token":7,"signal":9}"#;
        assert!(matches!(serde_json::from_str::<Order>(old).unwrap(), Order::Signal { slot: ModuleSlot::A, .. }));
        let r = Report::Exited { joint: 1, slot: ModuleSlot::A, token: 3, status: 9, log_tail: "x".into() };
        assert_eq!(serde_json::from_str::<Report>(&serde_json::to_string(&r).unwrap()).unwrap(), r);
    }

    #[test]
    fn host_names_that_would_change_a_key_expression_are_refused() {
        assert!(valid_host_name("arm-b_2.lab"));
        for bad in ["", "a/b", "a*", "**", "a$b", "a b", "..", ".a", &"x".repeat(65)] {
            assert!(!valid_host_name(bad), "{bad:?}");
        }
    }

    #[test]
    fn tokens_are_never_zero_and_differ_between_incarnations() {
        let a = new_token(0);
        let b = new_token(0);
        assert!(a != 0 && b != 0 && a != b);
    }

    #[test]
    fn a_twins_keys_differ_from_its_joints_and_match_the_any_joint_wildcard() {
        let twin = ModuleId { joint: 1, slot: ModuleSlot::B };
        assert_eq!(module_down_key("r1", twin), "mrm/run/r1/joint/1b/down");
        assert_eq!(module_up_key("r1", twin), "mrm/run/r1/joint/1b/up");
        assert_eq!(down_key("r1", 1), "mrm/run/r1/joint/1/down");
        assert_eq!((twin.process_name(), twin.to_string()), ("agent-1b".to_string(), "joint 1's twin".to_string()));
    }
}
