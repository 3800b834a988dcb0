//! `[[fault]]` (and `--fault`) resolved to ticks, and `[supervision]` / `[joint.restart]`: the
//! restart policy of every joint.

use mrm_protocol::faults::{FaultKind, FaultPlan, FaultSpec, FaultTarget, RestartSpec};
use plant_sim::model::RobotModel;

use super::Ctx;
use crate::config::error::{self, ConfigError};
use crate::config::{FaultConfig, JointRef, RestartConfig, locate};

/// The fault plan: every fault checked (joint, times, parameters, no overlap on a joint) and
/// each joint's restart policy.
pub(super) fn resolve(cx: &Ctx<'_>, model: &RobotModel, standby: &[bool]) -> Result<FaultPlan, ConfigError> {
    let c = cx.config;
    let default = check_restart(cx, &c.supervision, "supervision")?;
    let mut restart = Vec::with_capacity(c.joints.len());
    for (i, j) in c.joints.iter().enumerate() {
        restart.push(match &j.restart {
            Some(r) => check_restart(cx, r, &format!("joint[{i}].restart"))?,
            None => default,
        });
    }
    let mut faults: Vec<FaultSpec> = Vec::new();
    for (i, f) in c.faults.iter().enumerate() {
        let at = FaultAt { cx, index: i, fault: f };
        let spec = at.resolve(model)?;
        at.check_target(&spec, model, standby)?;
        let period = 1.0 / c.run.control_rate_hz;
        if let Some(other) = faults.iter().find(|o| {
            o.joint == spec.joint && o.target == spec.target && o.start_tick < spec.end_tick && spec.start_tick < o.end_tick
        }) {
            return Err(at.err(
                "start_s",
                format!(
                    "overlaps fault[{}] ({} on the same joint, {:.3}..{:.3} s)",
                    other.id,
                    other.kind,
                    other.start_tick as f64 * period,
                    other.end_tick as f64 * period
                ),
            ));
        }
        faults.push(spec);
    }
    Ok(FaultPlan { faults, restart })
}

fn check_restart(cx: &Ctx<'_>, r: &RestartConfig, key: &str) -> Result<RestartSpec, ConfigError> {
    if !(r.window_s.is_finite() && r.window_s > 0.0) {
        return Err(cx.at(&format!("{key}.window_s"), format!("must be > 0, got {}", r.window_s)));
    }
    if !(r.delay_s.is_finite() && r.delay_s >= 0.0) {
        return Err(cx.at(&format!("{key}.delay_s"), format!("must be >= 0, got {}", r.delay_s)));
    }
    if !(r.backoff.is_finite() && r.backoff >= 1.0) {
        return Err(cx.at(&format!("{key}.backoff"), format!("must be >= 1, got {}", r.backoff)));
    }
    Ok(RestartSpec {
        policy: r.policy,
        max_restarts: r.max_restarts,
        window_s: r.window_s,
        delay_s: r.delay_s,
        backoff: r.backoff,
    })
}

/// Fault `index` of the configuration, with where its errors point: its table in the file, or
/// the `--fault` spec it came from (which is not in the file).
struct FaultAt<'a> {
    cx: &'a Ctx<'a>,
    index: usize,
    fault: &'a FaultConfig,
}

impl FaultAt<'_> {
    fn err_hinted(&self, field: &str, message: String, hint: Option<String>) -> ConfigError {
        let cx = self.cx;
        match &self.fault.origin {
            Some(o) => ConfigError::invalid(cx.path, cx.text, None, &format!("{o} ({field})"), message, hint),
            None => {
                let key = format!("fault[{}].{field}", self.index);
                ConfigError::invalid(cx.path, cx.text, locate::span_of_key(cx.text, &key), &key, message, hint)
            }
        }
    }

    fn err(&self, field: &str, message: String) -> ConfigError {
        self.err_hinted(field, message, None)
    }

    fn resolve(&self, model: &RobotModel) -> Result<FaultSpec, ConfigError> {
        let f = self.fault;
        let joint = self.joint(model)?;
        let (start_tick, end_tick) = self.window()?;
        let mut spec = FaultSpec {
            id: self.index,
            kind: f.kind,
            joint,
            start_tick,
            end_tick,
            delay_s: 0.0,
            jitter_s: 0.0,
            probability: 0.0,
            value: f.value.unwrap_or_default(),
            target: f.target,
        };
        self.parameters(&mut spec)?;
        Ok(spec)
    }

    /// `target = "standby"` needs the joint's hot standby (kill and stall signal the twin's
    /// process, corrupt is the twin's own, delay and drop act on the twin's link).
    fn check_target(&self, spec: &FaultSpec, model: &RobotModel, standby: &[bool]) -> Result<(), ConfigError> {
        if spec.target != FaultTarget::Standby {
            return Ok(());
        }
        let name = &model.joints[spec.joint].name;
        if !standby.get(spec.joint).copied().unwrap_or(false) {
            return Err(self.err(
                "target",
                format!(
                    "joint '{name}' has no hot standby (set `standby = \"hot\"` on it or in [runtime]) for a fault to target"
                ),
            ));
        }
        Ok(())
    }

    /// The joint, by index or by name.
    fn joint(&self, model: &RobotModel) -> Result<usize, ConfigError> {
        let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
        match &self.fault.joint {
            JointRef::Index(k) if *k < model.dof() => Ok(*k),
            JointRef::Index(k) => Err(self.err(
                "joint",
                format!("joint index {k} does not exist: this robot has joints 0..{} ({})", model.dof() - 1, names.join(", ")),
            )),
            JointRef::Name(n) => model.joint_index(n).ok_or_else(|| {
                let hint = error::did_you_mean(n, names.iter().copied());
                self.err_hinted("joint", format!("no joint named `{n}` (joints: {})", names.join(", ")), hint)
            }),
        }
    }

    /// The window in ticks: an instant (`at_s`, kill and corrupt) or `start_s..end_s`, inside
    /// the run.
    fn window(&self) -> Result<(u64, u64), ConfigError> {
        let f = self.fault;
        let run = &self.cx.config.run;
        let period = 1.0 / run.control_rate_hz;
        let duration = run.duration_s;
        let ticks = (duration * run.control_rate_hz).round() as u64;
        let finite = |v: f64, field: &str| if v.is_finite() { Ok(v) } else { Err(self.err(field, format!("{v} is not finite"))) };
        let (start, end) = match (f.at_s, f.start_s, f.end_s) {
            (Some(t), None, None) => {
                let t = finite(t, "at_s")?;
                if matches!(f.kind, FaultKind::Stall | FaultKind::Delay | FaultKind::Drop) {
                    let message = format!("a {} fault needs a window: start_s and end_s (START..END in a spec)", f.kind);
                    return Err(self.err("at_s", message));
                }
                (t, t + period)
            }
            (None, Some(a), Some(b)) => {
                let (a, b) = (finite(a, "start_s")?, finite(b, "end_s")?);
                if f.kind == FaultKind::Kill {
                    return Err(self.err("start_s", "a kill is instant: give at_s (TIME in a spec), not a window".into()));
                }
                if b <= a {
                    return Err(self.err("end_s", format!("window {a}..{b} s is empty")));
                }
                (a, b)
            }
            (None, None, None) => return Err(self.err("at_s", "needs at_s, or start_s and end_s".into())),
            _ => return Err(self.err("at_s", "give either at_s or start_s and end_s".into())),
        };
        if start < 0.0 || start >= duration {
            let field = if f.at_s.is_some() { "at_s" } else { "start_s" };
            return Err(self.err(field, format!("{start} s is outside the run (0..{duration} s)")));
        }
        if end > duration + 1e-9 {
            return Err(self.err("end_s", format!("{end} s is after the end of the run ({duration} s)")));
        }
        let start_tick = (start / period).round() as u64;
        let end_tick = ((end / period).round() as u64).clamp(start_tick + 1, ticks.max(start_tick + 1));
        Ok((start_tick, end_tick))
    }

    /// The kind's own parameters (delay and jitter, drop probability, corrupt value), and none
    /// that belongs to another kind.
    fn parameters(&self, spec: &mut FaultSpec) -> Result<(), ConfigError> {
        let f = self.fault;
        match f.kind {
            FaultKind::Delay => {
                let d =
                    f.delay_ms.ok_or_else(|| self.err("delay_ms", "a delay fault needs delay_ms (d=3ms in a spec)".into()))?;
                let jit = f.jitter_ms.unwrap_or(0.0);
                if !(d.is_finite() && d > 0.0) {
                    return Err(self.err("delay_ms", format!("must be > 0, got {d}")));
                }
                if !(jit.is_finite() && (0.0..=d).contains(&jit)) {
                    return Err(self.err("jitter_ms", format!("must be in [0, delay_ms = {d}], got {jit}")));
                }
                spec.delay_s = d * 1e-3;
                spec.jitter_s = jit * 1e-3;
            }
            FaultKind::Drop => {
                let p = f
                    .probability
                    .ok_or_else(|| self.err("probability", "a drop fault needs probability (p=0.2 in a spec)".into()))?;
                if !(p.is_finite() && p > 0.0 && p <= 1.0) {
                    return Err(self.err("probability", format!("must be in (0, 1], got {p}")));
                }
                spec.probability = p;
            }
            _ => {}
        }
        for (field, present, allowed) in [
            ("delay_ms", f.delay_ms.is_some(), f.kind == FaultKind::Delay),
            ("jitter_ms", f.jitter_ms.is_some(), f.kind == FaultKind::Delay),
            ("probability", f.probability.is_some(), f.kind == FaultKind::Drop),
            ("value", f.value.is_some(), f.kind == FaultKind::Corrupt),
        ] {
            if present && !allowed {
                return Err(self.err(field, format!("does not apply to a {} fault", f.kind)));
            }
        }
        Ok(())
    }
}
