//! `[[fault]]` tables, the `--fault SPEC` grammar, and `[supervision]` restart policies.
//!
//! SPEC grammar (see `docs/faults.md`):
//!
//! ```text
//! SPEC   := KIND ":" "joint=" JOINT "@" WHEN ("," KEY "=" VALUE)*
//! KIND   := kill | stall | delay | drop | corrupt
//! JOINT  := 0-based joint index | joint name
//! WHEN   := TIME | TIME ".." TIME
//! TIME   := number ("s" | "ms" | "us")     (the unit is required)
//! KEY    := d | jitter | p | value | target
//! ```
//!
//! e.g. `kill:joint=1@6s`, `stall:joint=0@3s..3.5s`, `delay:joint=0@4s..6s,d=3ms,jitter=1ms`,
//! `drop:joint=1@5s..7s,p=0.2`, `corrupt:joint=0@5s,value=nan`, `kill:joint=1@6s,target=standby`.

use mrm_protocol::faults::{CorruptValue, FaultKind, FaultTarget, RestartPolicy};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A joint named by index (0-based) or name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(untagged)]
pub enum JointRef {
    /// 0-based chain index.
    Index(usize),
    /// Joint name.
    Name(String),
}

impl std::fmt::Display for JointRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            JointRef::Index(i) => write!(f, "{i}"),
            JointRef::Name(n) => write!(f, "{n}"),
        }
    }
}

/// One `[[fault]]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    /// `kill`, `stall`, `delay`, `drop` or `corrupt`.
    pub kind: FaultKind,
    /// The joint: 0-based index or name.
    pub joint: JointRef,
    /// Instant faults (`kill`, a one-tick `corrupt`): when, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_s: Option<f64>,
    /// Window start, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_s: Option<f64>,
    /// Window end, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_s: Option<f64>,
    /// `delay`: how late each command arrives, ms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_ms: Option<f64>,
    /// `delay`: jitter amplitude (uniform in +-jitter), ms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter_ms: Option<f64>,
    /// `drop`: probability that a command is lost.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probability: Option<f64>,
    /// `corrupt`: `nan`, `inf`, `absurd`, `stale_tick` or `wrong_joint`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<CorruptValue>,
    /// Which of the joint's modules: `active` (default) or `standby` (its hot standby twin:
    /// kill and stall its process, corrupt its answers, delay and drop them on its link).
    #[serde(default, skip_serializing_if = "FaultTarget::is_active")]
    pub target: FaultTarget,
    /// Where it came from when not from the file (`--fault SPEC`), for error messages.
    #[serde(skip)]
    #[schemars(skip)]
    pub origin: Option<String>,
}

fn default_policy() -> RestartPolicy {
    RestartPolicy::OnFailure
}
fn default_max_restarts() -> u32 {
    3
}
fn default_window() -> f64 {
    60.0
}
fn default_restart_delay() -> f64 {
    0.1
}
fn default_backoff() -> f64 {
    2.0
}

/// `[supervision]` (and a joint's `restart` override): how dead agents are restarted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RestartConfig {
    /// `never`, `on_failure` (signal or non-zero exit) or `always`.
    #[serde(default = "default_policy")]
    pub policy: RestartPolicy,
    /// At most this many restarts ...
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// ... within this window, s; past the limit the run stops.
    #[serde(default = "default_window")]
    pub window_s: f64,
    /// Delay before a restart, s (simulated time in lockstep, wall time in realtime).
    #[serde(default = "default_restart_delay")]
    pub delay_s: f64,
    /// Each further restart within the window waits `backoff` times longer.
    #[serde(default = "default_backoff")]
    pub backoff: f64,
}

impl Default for RestartConfig {
    fn default() -> Self {
        RestartConfig {
            policy: default_policy(),
            max_restarts: default_max_restarts(),
            window_s: default_window(),
            delay_s: default_restart_delay(),
            backoff: default_backoff(),
        }
    }
}

/// A `--fault` SPEC that does not parse: the spec and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--fault `{spec}`: {reason}")]
pub struct FaultSpecError {
    /// The SPEC as given.
    pub spec: String,
    /// What is wrong with it.
    pub reason: String,
}

/// A time in a fault SPEC that is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
enum BadTime {
    #[error("`{0}` has no unit: write `{t}s` or `{t}ms`", t = .0.trim())]
    NoUnit(String),
    #[error("`{0}` is not a time (e.g. 6s, 3.5s, 250ms)")]
    NotATime(String),
    #[error("`{0}` must be a finite time >= 0")]
    Negative(String),
}

/// A time or duration with its unit (`6s`, `3.5s`, `250ms`, `800us`). A bare number is
/// refused: `d=3` reads as 3 s here and as 3 ms in `delay_ms = 3`, so the unit is required.
fn parse_time(text: &str) -> Result<f64, BadTime> {
    let t = text.trim();
    let (num, scale) = if let Some(v) = t.strip_suffix("ms") {
        (v, 1e-3)
    } else if let Some(v) = t.strip_suffix("us") {
        (v, 1e-6)
    } else if let Some(v) = t.strip_suffix('s') {
        (v, 1.0)
    } else if t.parse::<f64>().is_ok() {
        return Err(BadTime::NoUnit(text.to_string()));
    } else {
        return Err(BadTime::NotATime(text.to_string()));
    };
    let v: f64 = num.trim().parse().map_err(|_| BadTime::NotATime(text.to_string()))?;
    if !v.is_finite() || v < 0.0 {
        return Err(BadTime::Negative(text.to_string()));
    }
    Ok(v * scale)
}

/// Parses one `--fault` SPEC.
pub fn parse_fault_spec(spec: &str) -> Result<FaultConfig, FaultSpecError> {
    let fail = |reason: String| FaultSpecError { spec: spec.to_string(), reason };
    let bad_time = |e: BadTime| fail(e.to_string());
    let (kind_text, rest) =
        spec.split_once(':').ok_or_else(|| fail("expected KIND:joint=J@WHEN (e.g. kill:joint=1@6s)".into()))?;
    let kind = match kind_text.trim() {
        "kill" => FaultKind::Kill,
        "stall" => FaultKind::Stall,
        "delay" => FaultKind::Delay,
        "drop" => FaultKind::Drop,
        "corrupt" => FaultKind::Corrupt,
        other => return Err(fail(format!("unknown fault kind `{other}` (kill, stall, delay, drop, corrupt)"))),
    };
    let mut parts = rest.split(',');
    let target = parts.next().unwrap_or("");
    let (joint_part, when) = target.split_once('@').ok_or_else(|| fail("missing `@TIME` or `@START..END`".into()))?;
    let joint_text = joint_part
        .trim()
        .strip_prefix("joint=")
        .ok_or_else(|| fail(format!("expected `joint=J` before `@`, got `{joint_part}`")))?;
    let joint = match joint_text.parse::<usize>() {
        Ok(i) => JointRef::Index(i),
        Err(_) if !joint_text.is_empty() => JointRef::Name(joint_text.to_string()),
        Err(_) => return Err(fail("empty joint".into())),
    };
    let mut f = FaultConfig {
        kind,
        joint,
        at_s: None,
        start_s: None,
        end_s: None,
        delay_ms: None,
        jitter_ms: None,
        probability: None,
        value: None,
        target: FaultTarget::Active,
        origin: Some(format!("--fault `{spec}`")),
    };
    match when.split_once("..") {
        Some((a, b)) => {
            f.start_s = Some(parse_time(a).map_err(bad_time)?);
            f.end_s = Some(parse_time(b).map_err(bad_time)?);
        }
        None => f.at_s = Some(parse_time(when).map_err(bad_time)?),
    }
    for kv in parts {
        let (k, v) = kv.split_once('=').ok_or_else(|| fail(format!("expected KEY=VALUE, got `{kv}`")))?;
        match k.trim() {
            "d" => f.delay_ms = Some(parse_time(v).map_err(bad_time)? * 1e3),
            "jitter" => f.jitter_ms = Some(parse_time(v).map_err(bad_time)? * 1e3),
            "p" => f.probability = Some(v.trim().parse().map_err(|_| fail(format!("p=`{v}` is not a number")))?),
            "value" => {
                f.value = Some(match v.trim() {
                    "nan" => CorruptValue::Nan,
                    "inf" => CorruptValue::Inf,
                    "absurd" => CorruptValue::Absurd,
                    "stale_tick" | "stale" => CorruptValue::StaleTick,
                    "wrong_joint" => CorruptValue::WrongJoint,
                    other => return Err(fail(format!("value=`{other}`: expected nan, inf, absurd, stale_tick or wrong_joint"))),
                })
            }
            "target" => {
                f.target = match v.trim() {
                    "active" => FaultTarget::Active,
                    "standby" => FaultTarget::Standby,
                    other => return Err(fail(format!("target=`{other}`: expected active or standby"))),
                }
            }
            other => return Err(fail(format!("unknown key `{other}` (d, jitter, p, value, target)"))),
        }
    }
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_examples_parse() {
        let k = parse_fault_spec("kill:joint=2@6s").unwrap();
        assert_eq!((k.kind, k.joint, k.at_s), (FaultKind::Kill, JointRef::Index(2), Some(6.0)));
        let s = parse_fault_spec("stall:joint=1@3s..3.5s").unwrap();
        assert_eq!((s.start_s, s.end_s), (Some(3.0), Some(3.5)));
        let d = parse_fault_spec("delay:joint=1@4s..6s,d=3ms,jitter=1ms").unwrap();
        assert_eq!((d.delay_ms, d.jitter_ms), (Some(3.0), Some(1.0)));
        let p = parse_fault_spec("drop:joint=2@5s..7s,p=0.2").unwrap();
        assert_eq!(p.probability, Some(0.2));
        let c = parse_fault_spec("corrupt:joint=joint1@5s,value=nan").unwrap();
        assert_eq!((c.joint, c.value), (JointRef::Name("joint1".into()), Some(CorruptValue::Nan)));
        assert_eq!(parse_fault_spec("kill:joint=0@250ms").unwrap().at_s, Some(0.25));
        assert_eq!(parse_fault_spec("kill:joint=1@6s,target=standby").unwrap().target, FaultTarget::Standby);
        assert_eq!(parse_fault_spec("kill:joint=1@6s").unwrap().target, FaultTarget::Active);
    }

    #[test]
    fn malformed_specs_say_what_is_wrong() {
        for (spec, needle) in [
            ("explode:joint=1@2s", "unknown fault kind"),
            ("kill:joint=1", "missing `@"),
            ("kill:j=1@2s", "expected `joint=J`"),
            ("kill:joint=1@soon", "not a time"),
            ("drop:joint=1@1s..2s,p=lots", "not a number"),
            ("delay:joint=1@1s..2s,q=3", "unknown key `q`"),
            ("corrupt:joint=1@1s,value=zero", "expected nan"),
            ("delay:joint=1@1s..2s,d=3", "`3` has no unit: write `3s` or `3ms`"),
            ("kill:joint=1@6", "no unit"),
        ] {
            let e = parse_fault_spec(spec).unwrap_err();
            let e = e.to_string();
            assert!(e.contains(needle) && e.contains(spec), "{spec}: {e}");
        }
    }
}
