//! The joint agent: one OS process per joint module.
//!
//! [`AgentCore`] is the pure part (a measurement in, a command out) shared by the agent process
//! ([`process`]) and the supervisor's in-process runner, so that both produce the same commands
//! bit for bit. [`AgentSpec`] is everything an agent is given: its own module's section of the
//! configuration and nothing about the other joints.

#[cfg(feature = "process")]
pub mod process;
#[cfg(feature = "process")]
mod serve;

#[cfg(feature = "process")]
pub use serve::serve;

use mrm_protocol::faults::{CorruptValue, FaultKind, FaultSpec};
use mrm_protocol::wait::WaitStrategy;
use mrm_protocol::{
    COMMAND_BAD_MEASUREMENT, JointCommand, JointMeasurement, MAX_CHECKPOINT, MAX_TERMS, MEASUREMENT_HAS_VELOCITY,
};
use serde::{Deserialize, Serialize};

use crate::controller::JointController;
use crate::interface::{Controller, LocalInput, RestoreError};
use crate::params::{ControllerParams, Variant};
use crate::reference::ReferenceSample;

/// What one agent process is given (written by the supervisor as `spec/joint_<i>.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentSpec {
    /// Run identity (selects the run's iceoryx2 resources).
    pub run_id: String,
    /// This agent's joint index.
    pub joint: usize,
    /// This joint's name.
    pub name: String,
    /// Controller parameters (resolved profile + overrides).
    pub params: ControllerParams,
    /// Controller variant.
    pub variant: Variant,
    /// Control period T, s.
    pub control_period_s: f64,
    /// Wait strategy.
    pub wait: WaitStrategy,
    /// Spin budget of `spin_then_block`, us.
    pub spin_us: u64,
    /// How long to wait for the plant's services at start-up, s.
    pub startup_timeout_s: f64,
    /// The faults this agent injects itself (corruption of its own commands).
    #[serde(default)]
    pub faults: Vec<FaultSpec>,
    /// Timestamp the receive and send hops (`runtime.timestamps`).
    #[serde(default = "default_true")]
    pub timestamps: bool,
    /// Real-time scheduling requests (`runtime.rt`; this agent uses `agent_cpus`).
    #[serde(default)]
    pub rt: mrm_protocol::rt::RtRequest,
    /// A module program's `[joint.controller] params` table, as given (null for the built-in
    /// controller, whose parameters are [`AgentSpec::params`]).
    #[serde(default)]
    pub controller_params: serde_json::Value,
    /// The protocol fingerprint of the supervisor that wrote this spec, 16 hex digits (a module
    /// program refuses a spec of another build).
    #[serde(default)]
    pub protocol_fingerprint: String,
    /// On a remote host: the entry of the host's allow list to run as this joint's module
    /// (`[joint.controller] program`); none for the built-in module.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub module_program: Option<String>,
    /// With `module_program`: the terms the configuration expects it to declare.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub module_terms: Vec<mrm_protocol::record::TermDeclaration>,
    /// The joint's module slot this process serves: `a` (the only one without a hot
    /// standby) or `b` (a hot standby's second process; docs/faults.md, "Hot standby").
    #[serde(default)]
    pub module_slot: mrm_protocol::ModuleSlot,
    /// A hot standby joint's module takes no measurement before the plant's restore (cold at
    /// the start of the run, warm for a new twin): the plant says when it is in step.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub await_restore: bool,
}

fn default_true() -> bool {
    true
}

/// The first tick no run reaches: 2^48 ticks are 8900 years at 1 kHz, 89 years at 100 kHz.
pub const MAX_RUN_TICK: u64 = 1 << 48;

/// Why a measurement was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MeasurementProblem {
    /// Addressed to another joint.
    WrongJoint(u32),
    /// Not newer than the last one handled.
    Stale(u64),
    /// A tick at or beyond [`MAX_RUN_TICK`]: no run reaches it, and taking it would make every
    /// later measurement stale.
    TickOutOfRange(u64),
    /// A non-finite field.
    NotFinite,
}

/// A joint controller bound to its joint and period: measurement -> command. Generic over the
/// controller: the paper's law ([`JointController`], the default) or any [`Controller`].
#[derive(Clone, Debug)]
pub struct AgentCore<C = JointController> {
    joint: u32,
    controller: C,
    term_count: usize,
    period: f64,
    last_tick: Option<u64>,
    rejected: u64,
    faults: Vec<FaultSpec>,
    /// A module of a joint with a hot standby (`await_restore`): it accepts a resync.
    standby: bool,
}

impl AgentCore<JointController> {
    /// The built-in controller of `spec`'s joint (its parameters and variant), cold.
    pub fn new(spec: &AgentSpec) -> AgentCore<JointController> {
        AgentCore::with_controller(spec, JointController::new(spec.params, spec.variant))
    }
}

impl<C: Controller> AgentCore<C> {
    /// `controller` as `spec`'s joint's module, cold. Its declared terms beyond
    /// [`MAX_TERMS`] are not sent (the supervisor refuses such a module before the run).
    pub fn with_controller(spec: &AgentSpec, controller: C) -> AgentCore<C> {
        AgentCore {
            joint: spec.joint as u32,
            term_count: controller.terms().len().min(MAX_TERMS),
            controller,
            period: spec.control_period_s,
            last_tick: None,
            rejected: 0,
            standby: spec.await_restore,
            faults: spec.faults.iter().filter(|f| f.kind == FaultKind::Corrupt && f.joint == spec.joint).copied().collect(),
        }
    }

    /// The joint index.
    pub fn joint(&self) -> u32 {
        self.joint
    }

    /// The controller.
    pub fn controller(&self) -> &C {
        &self.controller
    }

    /// Whether this core has handled a measurement or taken a checkpoint.
    pub fn started(&self) -> bool {
        self.last_tick.is_some()
    }

    /// Measurements refused so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Resumes the controller from a checkpoint (warm restart) taken at `checkpoint_tick`. A
    /// checkpoint the controller refuses leaves it cold (and its tick unset).
    pub fn restore(&mut self, checkpoint: &[f64], checkpoint_tick: u64) -> Result<(), RestoreError> {
        if self.started() {
            return Err(RestoreError::AfterStart);
        }
        self.controller.restore_from(checkpoint)?;
        self.last_tick = Some(checkpoint_tick);
        Ok(())
    }

    /// Brings a hot standby twin back in step (a realtime run, after its answers parted from
    /// the active module's): the controller's state is replaced by the active module's
    /// checkpoint taken at `checkpoint_tick`, whether or not this core has stepped, and the
    /// next measurement after `checkpoint_tick` continues from it. Refused by a module whose
    /// joint has no hot standby (as every restore after the first step is); a checkpoint the
    /// controller refuses leaves the core as it was.
    pub fn resync(&mut self, checkpoint: &[f64], checkpoint_tick: u64) -> Result<(), RestoreError> {
        if !self.standby {
            return Err(RestoreError::NoStandby);
        }
        self.controller.restore_from(checkpoint)?;
        self.last_tick = Some(checkpoint_tick);
        Ok(())
    }

    /// The controller's state as checkpoint values.
    pub fn checkpoint(&self) -> Vec<f64> {
        let mut out = [0.0; MAX_CHECKPOINT];
        let n = self.controller.checkpoint_into(&mut out).min(MAX_CHECKPOINT);
        out[..n].to_vec()
    }

    fn write_checkpoint(&self, cmd: &mut JointCommand) {
        cmd.checkpoint_len = self.controller.checkpoint_into(&mut cmd.checkpoint).min(MAX_CHECKPOINT) as u32;
    }

    /// Checks a measurement before use.
    pub fn validate(&self, m: &JointMeasurement) -> Result<(), MeasurementProblem> {
        if m.joint != self.joint {
            return Err(MeasurementProblem::WrongJoint(m.joint));
        }
        if let Some(last) = self.last_tick
            && m.tick <= last
        {
            return Err(MeasurementProblem::Stale(m.tick));
        }
        if m.tick >= MAX_RUN_TICK {
            return Err(MeasurementProblem::TickOutOfRange(m.tick));
        }
        let velocity_ok = m.flags & MEASUREMENT_HAS_VELOCITY == 0 || m.velocity_rad_s.is_finite();
        let finite = [
            m.sim_time_s,
            m.encoder_position_rad,
            m.torque_sensor_nm,
            m.reference_position_rad,
            m.reference_velocity_rad_s,
            m.reference_acceleration_rad_s2,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !(finite && velocity_ok) {
            return Err(MeasurementProblem::NotFinite);
        }
        Ok(())
    }

    /// One control step for a measurement; `receive_ns` is when it arrived. A refused
    /// measurement is never used: the command then carries `COMMAND_BAD_MEASUREMENT` and a NaN
    /// torque, which the plant rejects (its fallback applies).
    pub fn command(&mut self, m: &JointMeasurement, receive_ns: u64) -> JointCommand {
        let mut cmd = JointCommand {
            tick: m.tick,
            joint: self.joint,
            plant_publish_ns: m.plant_publish_ns,
            agent_receive_ns: receive_ns,
            term_count: self.term_count as u32,
            ..Default::default()
        };
        if self.validate(m).is_err() {
            self.rejected += 1;
            cmd.flags |= COMMAND_BAD_MEASUREMENT;
            cmd.torque_nm = f64::NAN;
            self.write_checkpoint(&mut cmd);
            return cmd;
        }
        // The controller integrates over the time since its last step: after a stall or a
        // restart that is several periods.
        let dt = match self.last_tick {
            Some(last) => (m.tick - last) as f64 * self.period,
            None => self.period,
        };
        self.last_tick = Some(m.tick);
        let input = LocalInput {
            time_s: m.sim_time_s,
            dt_s: dt,
            control_period_s: self.period,
            encoder_position_rad: m.encoder_position_rad,
            velocity_rad_s: if m.flags & MEASUREMENT_HAS_VELOCITY != 0 { m.velocity_rad_s } else { f64::NAN },
            torque_sensor_nm: m.torque_sensor_nm,
            reference: ReferenceSample {
                position_rad: m.reference_position_rad,
                velocity_rad_s: m.reference_velocity_rad_s,
                acceleration_rad_s2: m.reference_acceleration_rad_s2,
            },
        };
        cmd.torque_nm = self.controller.step(&input, &mut cmd.terms[..self.term_count]);
        self.write_checkpoint(&mut cmd);
        self.corrupt(&mut cmd);
        cmd
    }

    /// A planned corrupt fault rewrites the command in transit (the controller stepped
    /// normally; only the message is bad).
    fn corrupt(&self, cmd: &mut JointCommand) {
        let tick = cmd.tick;
        for f in self.faults.iter().filter(|f| f.active_at(tick)) {
            match f.value {
                CorruptValue::Nan => cmd.torque_nm = f64::NAN,
                CorruptValue::Inf => cmd.torque_nm = f64::INFINITY,
                CorruptValue::Absurd => cmd.torque_nm = 1.0e6,
                CorruptValue::StaleTick => cmd.tick = cmd.tick.saturating_sub(5),
                CorruptValue::WrongJoint => cmd.joint += 1,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Profile;

    fn spec() -> AgentSpec {
        AgentSpec {
            run_id: "test".into(),
            joint: 1,
            name: "j".into(),
            params: ControllerParams::profile(Profile::Paper1khzSafe, 1.2e-5, 100.0),
            variant: Variant::Full,
            control_period_s: 1e-3,
            wait: WaitStrategy::Block,
            spin_us: 0,
            startup_timeout_s: 1.0,
            faults: vec![],
            timestamps: true,
            rt: Default::default(),
            controller_params: serde_json::Value::Null,
            protocol_fingerprint: String::new(),
            module_program: None,
            module_terms: Vec::new(),
            module_slot: Default::default(),
            await_restore: false,
        }
    }

    fn measurement(tick: u64) -> JointMeasurement {
        JointMeasurement {
            tick,
            sim_time_s: tick as f64 * 1e-3,
            joint: 1,
            flags: MEASUREMENT_HAS_VELOCITY,
            encoder_position_rad: 0.01,
            velocity_rad_s: 0.1,
            torque_sensor_nm: 1.0,
            reference_position_rad: (tick as f64 * 1e-3).cos() * 0.5,
            ..Default::default()
        }
    }

    #[test]
    fn checkpoint_round_trips_through_the_wire_values() {
        let mut core = AgentCore::new(&spec());
        for k in 0..50 {
            core.command(&measurement(k), 0);
        }
        let cp = core.checkpoint();
        assert_eq!(cp.len(), crate::controller::CHECKPOINT_LEN);
        let mut other = AgentCore::new(&spec());
        other.restore(&cp, 49).unwrap();
        assert_eq!(other.checkpoint(), cp);
        // Resumed after the checkpoint's tick, both continue identically.
        assert_eq!(other.command(&measurement(50), 0), core.command(&measurement(50), 0));
    }

    /// A checkpoint is taken only by a module that has not stepped: a restore arriving later
    /// (a replayed or forged frame) changes nothing, nor does a second one.
    #[test]
    fn a_restore_after_the_first_step_is_refused_and_changes_nothing() {
        let mut core = AgentCore::new(&spec());
        for k in 0..10 {
            core.command(&measurement(k), 0);
        }
        let state = core.checkpoint();
        let fresh = AgentCore::new(&spec()).checkpoint();
        assert_eq!(core.restore(&fresh, 3), Err(RestoreError::AfterStart));
        assert_eq!(core.checkpoint(), state);
        let mut restarted = AgentCore::new(&spec());
        restarted.restore(&state, 9).unwrap();
        assert_eq!(restarted.restore(&fresh, 3), Err(RestoreError::AfterStart), "only one restore");
        assert_eq!(restarted.checkpoint(), state);
    }

    /// Realtime: a twin that stepped over a measurement its active partner took (tick 10)
    /// parts from it; resynced with the partner's checkpoint it answers the next tick bit for
    /// bit as the partner does. A module without a hot standby refuses a resync.
    #[test]
    fn a_twin_resynced_from_its_partners_checkpoint_answers_as_the_partner_does() {
        let standby = AgentSpec { await_restore: true, ..spec() };
        let (mut active, mut twin) = (AgentCore::new(&standby), AgentCore::new(&standby));
        for k in 0..20 {
            active.command(&measurement(k), 0);
            if k != 10 {
                twin.command(&measurement(k), 0);
            }
        }
        assert_ne!(twin.checkpoint(), active.checkpoint(), "the skipped tick parts them");
        twin.resync(&active.checkpoint(), 19).unwrap();
        assert_eq!(twin.checkpoint(), active.checkpoint());
        assert_eq!(twin.command(&measurement(20), 0), active.command(&measurement(20), 0));
        let mut alone = AgentCore::new(&spec());
        alone.command(&measurement(0), 0);
        let state = alone.checkpoint();
        assert_eq!(alone.resync(&active.checkpoint(), 19), Err(RestoreError::NoStandby));
        assert_eq!(alone.checkpoint(), state);
    }

    #[test]
    fn bad_measurements_are_refused_and_never_used() {
        let mut core = AgentCore::new(&spec());
        let good = core.command(&measurement(0), 0);
        assert!(good.torque_nm.is_finite());
        let state = core.checkpoint();
        let mut wrong_joint = measurement(1);
        wrong_joint.joint = 0;
        let mut nan = measurement(1);
        nan.torque_sensor_nm = f64::NAN;
        // A tick no run reaches: taken, it would make every later measurement stale.
        let far = measurement(MAX_RUN_TICK);
        assert_eq!(core.validate(&far), Err(MeasurementProblem::TickOutOfRange(MAX_RUN_TICK)));
        for bad in [wrong_joint, measurement(0), nan, far, measurement(u64::MAX - 1)] {
            let c = core.command(&bad, 0);
            assert!(c.torque_nm.is_nan() && c.flags & COMMAND_BAD_MEASUREMENT != 0);
            assert_eq!(core.checkpoint(), state, "state untouched");
        }
        assert_eq!(core.rejected(), 5);
        assert!(core.command(&measurement(1), 0).torque_nm.is_finite());
    }

    #[test]
    fn corrupt_faults_rewrite_only_commands_inside_their_window() {
        let mut s = spec();
        s.faults = vec![FaultSpec {
            id: 0,
            kind: FaultKind::Corrupt,
            joint: 1,
            start_tick: 3,
            end_tick: 5,
            delay_s: 0.0,
            jitter_s: 0.0,
            probability: 0.0,
            value: CorruptValue::WrongJoint,
            target: Default::default(),
        }];
        let mut core = AgentCore::new(&s);
        let joints: Vec<u32> = (0..7).map(|k| core.command(&measurement(k), 0).joint).collect();
        assert_eq!(joints, vec![1, 1, 1, 2, 2, 1, 1]);
    }
}
