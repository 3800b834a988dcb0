//! Fault plans: what goes wrong, where and when, resolved to ticks.
//!
//! The supervisor parses `[[fault]]` tables and `--fault` specs into a [`FaultPlan`]; the plant
//! gets the whole plan (it drives the schedule), each agent only the faults it injects itself
//! (corruption of its own commands). See `docs/faults.md`.

use serde::{Deserialize, Serialize};

/// The kinds of fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The agent process gets SIGKILL.
    Kill,
    /// The agent process is stopped (SIGSTOP) and continued (SIGCONT).
    Stall,
    /// The agent's commands arrive late by `delay` (+ jitter).
    Delay,
    /// Each command is lost with probability `probability` (seeded).
    Drop,
    /// The agent's commands carry a bad value.
    Corrupt,
}

impl std::fmt::Display for FaultKind {
    /// The name used in specs and logs (the serde name).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&crate::config_text(self))
    }
}

/// What a corrupted command carries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CorruptValue {
    /// A NaN torque.
    #[default]
    Nan,
    /// An infinite torque.
    Inf,
    /// A torque of 1e6 N m (far beyond any limit).
    Absurd,
    /// The tick of an older measurement.
    StaleTick,
    /// Another joint's id.
    WrongJoint,
}

/// One fault, resolved to ticks of the run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultSpec {
    /// Index in the plan (reported in events and the summary).
    pub id: usize,
    /// What.
    pub kind: FaultKind,
    /// Which joint (0-based chain index).
    pub joint: usize,
    /// First affected tick.
    pub start_tick: u64,
    /// First tick no longer affected (`start_tick + 1` for an instant fault).
    pub end_tick: u64,
    /// Delay, s (delay faults).
    pub delay_s: f64,
    /// Jitter amplitude, s: each command's delay is `delay + u jitter`, `u ~ U[-1, 1]` (seeded).
    pub jitter_s: f64,
    /// Loss probability (drop faults).
    pub probability: f64,
    /// Corruption (corrupt faults).
    pub value: CorruptValue,
    /// Which of the joint's modules it acts on: the active one (the default) or its hot
    /// standby twin (`target = "standby"`).
    #[serde(default)]
    pub target: FaultTarget,
}

/// Which module of a joint a fault acts on. Without a hot standby a joint has one module,
/// the active one; with `standby = "hot"` a second process runs beside it (docs/faults.md,
/// "Hot standby").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FaultTarget {
    /// The module whose commands the plant applies.
    #[default]
    Active,
    /// The hot standby twin.
    Standby,
}

impl FaultTarget {
    /// Whether it is [`FaultTarget::Active`], the default (serde leaves it out then).
    pub fn is_active(&self) -> bool {
        *self == FaultTarget::Active
    }
}

impl std::fmt::Display for FaultTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FaultTarget::Active => "active",
            FaultTarget::Standby => "standby",
        })
    }
}

impl FaultSpec {
    /// Whether tick `k` is inside the fault window.
    #[inline]
    pub fn active_at(&self, k: u64) -> bool {
        k >= self.start_tick && k < self.end_tick
    }
}

/// Restart policy of a joint's agent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum), value(rename_all = "snake_case"))]
pub enum RestartPolicy {
    /// A dead agent ends the run.
    Never,
    /// Restart an agent that died abnormally (signal or non-zero exit).
    #[default]
    #[serde(alias = "on-failure")]
    #[cfg_attr(feature = "clap", value(alias = "on-failure"))]
    OnFailure,
    /// Restart an agent whatever the way it exited.
    Always,
}

/// How a joint's agent is restarted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RestartSpec {
    /// Policy.
    pub policy: RestartPolicy,
    /// At most this many restarts ...
    pub max_restarts: u32,
    /// ... within this window, s.
    pub window_s: f64,
    /// Delay before the first restart, s (simulated time in lockstep, wall time in realtime).
    pub delay_s: f64,
    /// Each further restart within the window waits `backoff` times longer.
    pub backoff: f64,
}

impl RestartSpec {
    /// The delay before restart number `n` (0-based) within the window, s.
    pub fn delay_for(&self, n: u32) -> f64 {
        self.delay_s * self.backoff.powi(n as i32)
    }
}

/// What a [`RestartBudget`] decides about one more restart.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RestartDecision {
    /// Restart after `delay_s` (the policy's delay with its backoff); `number` counts the
    /// restarts inside the window, this one included.
    Restart {
        /// Delay before the restart, s.
        delay_s: f64,
        /// Restarts inside the window, this one included.
        number: u32,
    },
    /// The policy does not restart this exit (`never`, or `on_failure` after a clean exit).
    PolicyForbids,
    /// `max_restarts` restarts already happened inside `window_s`.
    LimitExceeded,
}

/// A joint's restart policy with the restarts it has granted: the one rule for both time
/// domains. The plant keeps one in simulated seconds (planned kills in lockstep, where the
/// restart delay is simulated time); the supervisor keeps one in wall seconds (process exits).
#[derive(Clone, Debug, PartialEq)]
pub struct RestartBudget {
    spec: RestartSpec,
    /// Times of the granted restarts still inside the window, s.
    granted_at_s: Vec<f64>,
    total: u32,
}

impl RestartBudget {
    /// A budget with no restart granted yet.
    pub fn new(spec: RestartSpec) -> RestartBudget {
        RestartBudget { spec, granted_at_s: Vec::with_capacity(spec.max_restarts.min(64) as usize), total: 0 }
    }

    /// The policy.
    pub fn spec(&self) -> &RestartSpec {
        &self.spec
    }

    /// Asks for a restart at time `now_s` of an agent that exited `abnormally` (a signal or a
    /// non-zero status). Restarts older than the window are forgotten first; a granted restart
    /// is counted at `now_s`.
    pub fn request(&mut self, now_s: f64, abnormal: bool) -> RestartDecision {
        let allowed = match self.spec.policy {
            RestartPolicy::Never => false,
            RestartPolicy::OnFailure => abnormal,
            RestartPolicy::Always => true,
        };
        if !allowed {
            return RestartDecision::PolicyForbids;
        }
        let window = self.spec.window_s;
        self.granted_at_s.retain(|t| now_s - t < window);
        let n = self.granted_at_s.len() as u32;
        if n >= self.spec.max_restarts {
            return RestartDecision::LimitExceeded;
        }
        self.granted_at_s.push(now_s);
        self.total += 1;
        RestartDecision::Restart { delay_s: self.spec.delay_for(n), number: n + 1 }
    }

    /// Restarts granted over the whole run.
    pub fn total(&self) -> u32 {
        self.total
    }
}

/// Every fault of a run plus the restart policies.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultPlan {
    /// The faults, in the order given.
    pub faults: Vec<FaultSpec>,
    /// Per joint.
    pub restart: Vec<RestartSpec>,
}

impl FaultPlan {
    /// The faults of one joint.
    pub fn of_joint(&self, joint: usize) -> impl Iterator<Item = &FaultSpec> {
        self.faults.iter().filter(move |f| f.joint == joint)
    }
}

/// Deterministic uniform number in [0, 1) for (seed, fault, tick): the same plan and seed give
/// the same drops and jitters in every run (SplitMix64).
#[inline]
pub fn unit_random(seed: u64, fault: usize, tick: u64) -> f64 {
    let mut x = seed ^ (fault as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ tick.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^= x >> 31;
    (x >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_random_is_uniform_and_reproducible() {
        let n = 100_000;
        let mean = (0..n).map(|k| unit_random(7, 1, k)).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.01);
        assert_eq!(unit_random(7, 1, 42), unit_random(7, 1, 42));
        assert_ne!(unit_random(7, 1, 42), unit_random(8, 1, 42));
        let dropped = (0..n).filter(|k| unit_random(3, 0, *k) < 0.2).count() as f64 / n as f64;
        assert!((dropped - 0.2).abs() < 0.01);
    }

    fn policy(policy: RestartPolicy) -> RestartSpec {
        RestartSpec { policy, max_restarts: 2, window_s: 10.0, delay_s: 0.1, backoff: 3.0 }
    }

    #[test]
    fn the_restart_budget_applies_the_policy_to_the_way_the_agent_exited() {
        let mut never = RestartBudget::new(policy(RestartPolicy::Never));
        assert_eq!(never.request(0.0, true), RestartDecision::PolicyForbids);
        let mut on_failure = RestartBudget::new(policy(RestartPolicy::OnFailure));
        assert_eq!(on_failure.request(0.0, false), RestartDecision::PolicyForbids);
        assert_eq!(on_failure.request(0.0, true), RestartDecision::Restart { delay_s: 0.1, number: 1 });
        let mut always = RestartBudget::new(policy(RestartPolicy::Always));
        assert_eq!(always.request(0.0, false), RestartDecision::Restart { delay_s: 0.1, number: 1 });
        assert_eq!(never.total() + on_failure.total() + always.total(), 2);
    }

    #[test]
    fn the_restart_budget_backs_off_inside_the_window_and_forgets_restarts_outside_it() {
        let mut b = RestartBudget::new(policy(RestartPolicy::Always));
        assert_eq!(b.request(1.0, true), RestartDecision::Restart { delay_s: 0.1, number: 1 });
        let second = b.request(2.0, true);
        assert!(matches!(second, RestartDecision::Restart { number: 2, delay_s } if (delay_s - 0.3).abs() < 1e-15));
        assert_eq!(b.request(10.9, true), RestartDecision::LimitExceeded, "both inside (10.9 - 1.0 < 10)");
        // At 11.0 the first restart is exactly one window old: forgotten; the second is not.
        assert!(matches!(b.request(11.0, true), RestartDecision::Restart { number: 2, .. }));
        assert_eq!(b.total(), 3);
        assert_eq!(b.request(11.5, true), RestartDecision::LimitExceeded);
        assert_eq!(b.total(), 3, "a refused restart is not counted");
    }

    #[test]
    fn restart_delays_back_off() {
        let r = RestartSpec { policy: RestartPolicy::OnFailure, max_restarts: 3, window_s: 60.0, delay_s: 0.1, backoff: 2.0 };
        assert_eq!(r.delay_for(0), 0.1);
        assert_eq!(r.delay_for(2), 0.4);
    }
}
