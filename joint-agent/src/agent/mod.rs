//! The joint agent: one OS process per joint module.
//!
//! [`AgentCore`] is the pure part (a measurement in, a command out) shared by the agent process
//! ([`process`]) and the supervisor's in-process runner, so that both produce the same commands
//! bit for bit. [`AgentSpec`] is everything an agent is given: its own module's section of the
//! configuration and nothing about the other joints.

#[cfg(feature = "process")]
pub mod process;

use mrm_protocol::faults::{CorruptValue, FaultKind, FaultSpec};
use mrm_protocol::wait::WaitStrategy;
use mrm_protocol::{
    CHECKPOINT_ESTIMATOR_STARTED, CHECKPOINT_HAS_PREVIOUS_S, COMMAND_BAD_MEASUREMENT, ControllerCheckpoint, ControllerTerms,
    JointCommand, JointMeasurement, MEASUREMENT_HAS_VELOCITY,
};
use serde::{Deserialize, Serialize};

use crate::controller::{ControlOutput, ControllerState, JointController, LocalInput};
use crate::estimator::VelocityEstimator;
use crate::params::{ControllerParams, Variant};
use crate::reference::Reference;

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
    /// This joint's reference.
    pub reference: Reference,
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
}

fn default_true() -> bool {
    true
}

/// Why a measurement was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MeasurementProblem {
    /// Addressed to another joint.
    WrongJoint(u32),
    /// Not newer than the last one handled.
    Stale(u64),
    /// A non-finite field.
    NotFinite,
}

/// A joint controller bound to its reference and period: measurement -> command.
#[derive(Clone, Debug)]
pub struct AgentCore {
    joint: u32,
    controller: JointController,
    reference: Reference,
    period: f64,
    last_tick: Option<u64>,
    rejected: u64,
    faults: Vec<FaultSpec>,
}

impl From<&ControllerState> for ControllerCheckpoint {
    fn from(s: &ControllerState) -> Self {
        ControllerCheckpoint {
            friction_integral: s.friction_integral,
            coupling_u_integral: s.coupling_u_integral,
            coupling_v_integral: s.coupling_v_integral,
            critic_weights: s.critic_weights,
            actor_weights: s.actor_weights,
            disturbance_weights: s.disturbance_weights,
            estimator_previous_position_rad: s.velocity_estimator.previous_position_rad,
            estimator_velocity_rad_s: s.velocity_estimator.velocity_rad_s,
            previous_s: s.previous_s,
            steps: s.steps,
            flags: if s.velocity_estimator.started { CHECKPOINT_ESTIMATOR_STARTED } else { 0 }
                | if s.has_previous_s { CHECKPOINT_HAS_PREVIOUS_S } else { 0 },
            reserved: 0,
        }
    }
}

impl From<&ControllerCheckpoint> for ControllerState {
    fn from(c: &ControllerCheckpoint) -> Self {
        ControllerState {
            friction_integral: c.friction_integral,
            coupling_u_integral: c.coupling_u_integral,
            coupling_v_integral: c.coupling_v_integral,
            critic_weights: c.critic_weights,
            actor_weights: c.actor_weights,
            disturbance_weights: c.disturbance_weights,
            velocity_estimator: VelocityEstimator {
                previous_position_rad: c.estimator_previous_position_rad,
                velocity_rad_s: c.estimator_velocity_rad_s,
                started: c.flags & CHECKPOINT_ESTIMATOR_STARTED != 0,
            },
            previous_s: c.previous_s,
            has_previous_s: c.flags & CHECKPOINT_HAS_PREVIOUS_S != 0,
            steps: c.steps,
        }
    }
}

fn terms(out: &ControlOutput, reference: &crate::reference::ReferenceSample) -> ControllerTerms {
    ControllerTerms {
        e: out.e,
        e_dot: out.e_dot,
        s: out.s,
        u1: out.u1,
        u2f: out.u2f,
        u2h: out.u2h,
        u3: out.u3,
        probe: out.probe,
        p_hat: out.p_hat,
        s_dot: out.s_dot,
        hji_residual: out.hji_residual,
        velocity_rad_s: out.velocity_rad_s,
        reference_position_rad: reference.position_rad,
        reference_velocity_rad_s: reference.velocity_rad_s,
    }
}

impl AgentCore {
    /// The core of `spec`'s joint, cold.
    pub fn new(spec: &AgentSpec) -> AgentCore {
        AgentCore {
            joint: spec.joint as u32,
            controller: JointController::new(spec.params, spec.variant),
            reference: spec.reference,
            period: spec.control_period_s,
            last_tick: None,
            rejected: 0,
            faults: spec.faults.iter().filter(|f| f.kind == FaultKind::Corrupt && f.joint == spec.joint).copied().collect(),
        }
    }

    /// The joint index.
    pub fn joint(&self) -> u32 {
        self.joint
    }

    /// Measurements refused so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Resumes the controller from a checkpoint (warm restart) taken at `checkpoint_tick`.
    pub fn restore(&mut self, checkpoint: &ControllerCheckpoint, checkpoint_tick: u64) {
        self.controller.restore(&ControllerState::from(checkpoint));
        self.last_tick = Some(checkpoint_tick);
    }

    /// The controller's state as a checkpoint.
    pub fn checkpoint(&self) -> ControllerCheckpoint {
        ControllerCheckpoint::from(&self.controller.checkpoint())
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
        let velocity_ok = m.flags & MEASUREMENT_HAS_VELOCITY == 0 || m.velocity_rad_s.is_finite();
        if !(m.sim_time_s.is_finite() && m.encoder_position_rad.is_finite() && m.torque_sensor_nm.is_finite() && velocity_ok) {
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
            ..Default::default()
        };
        if self.validate(m).is_err() {
            self.rejected += 1;
            cmd.flags |= COMMAND_BAD_MEASUREMENT;
            cmd.torque_nm = f64::NAN;
            cmd.checkpoint = self.checkpoint();
            return cmd;
        }
        // The controller integrates over the time since its last step: after a stall or a
        // restart that is several periods.
        let dt = match self.last_tick {
            Some(last) => (m.tick - last) as f64 * self.period,
            None => self.period,
        };
        self.last_tick = Some(m.tick);
        let reference = self.reference.sample(m.sim_time_s);
        let velocity = if m.flags & MEASUREMENT_HAS_VELOCITY != 0 { m.velocity_rad_s } else { f64::NAN };
        let input = LocalInput {
            time_s: m.sim_time_s,
            encoder_position_rad: m.encoder_position_rad,
            velocity_rad_s: velocity,
            torque_sensor_nm: m.torque_sensor_nm,
            reference,
        };
        let out = self.controller.step(&input, dt);
        cmd.torque_nm = out.torque_nm;
        cmd.terms = terms(&out, &reference);
        cmd.checkpoint = ControllerCheckpoint::from(&self.controller.checkpoint());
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
            reference: Reference::Cosine { offset_rad: 0.0, amplitude_rad: 0.5, period_s: 8.0 },
            control_period_s: 1e-3,
            wait: WaitStrategy::Block,
            spin_us: 0,
            startup_timeout_s: 1.0,
            faults: vec![],
            timestamps: true,
            rt: Default::default(),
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
            ..Default::default()
        }
    }

    #[test]
    fn checkpoint_round_trips_through_the_protocol_type() {
        let mut core = AgentCore::new(&spec());
        for k in 0..50 {
            core.command(&measurement(k), 0);
        }
        let cp = core.checkpoint();
        let back = ControllerCheckpoint::from(&ControllerState::from(&cp));
        assert_eq!(cp, back);
        let mut other = AgentCore::new(&spec());
        other.restore(&cp, 49);
        assert_eq!(other.checkpoint(), cp);
        // Resumed after the checkpoint's tick, both continue identically.
        assert_eq!(other.command(&measurement(50), 0), core.command(&measurement(50), 0));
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
        for bad in [wrong_joint, measurement(0), nan] {
            let c = core.command(&bad, 0);
            assert!(c.torque_nm.is_nan() && c.flags & COMMAND_BAD_MEASUREMENT != 0);
            assert_eq!(core.checkpoint(), state, "state untouched");
        }
        assert_eq!(core.rejected(), 3);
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
        }];
        let mut core = AgentCore::new(&s);
        let joints: Vec<u32> = (0..7).map(|k| core.command(&measurement(k), 0).joint).collect();
        assert_eq!(joints, vec![1, 1, 1, 2, 2, 1, 1]);
    }
}
