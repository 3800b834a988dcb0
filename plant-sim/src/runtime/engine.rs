//! The deterministic core of a run: one tick at a time, given each joint's command (or its
//! absence), apply the fallback, step the plant and produce the tick's log record.
//!
//! Shared by the plant process and the supervisor's in-process runner: both feed it the same
//! commands in the same order, so both write the same log bit for bit.

pub use mrm_protocol::events::RejectReason;
use mrm_protocol::events::RunEvent;
use mrm_protocol::record::{JointRecord, TermDeclaration, TermValues, TickRecord, status};
use mrm_protocol::reference::Reference;
use mrm_protocol::{JointCommand, JointMeasurement, MEASUREMENT_HAS_VELOCITY};

use super::physics_cost::{PhysicsCost, PhysicsMeter};
use super::{FallbackConfig, SafeAction};
use crate::physics::sensors::VelocityOutput;
use crate::{Plant, PlantError, PlantSpec};

/// What arrived for a joint at a tick (a command is 952 bytes; slots live in one reused
/// array, so the size difference between variants costs nothing).
#[derive(Clone, Copy, Debug, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum Slot {
    /// A valid command.
    Command(JointCommand),
    /// Nothing in time (realtime deadline miss, or a planned drop/stall).
    Missing,
    /// A command that failed validation: why, and the torque it carried, N m.
    Rejected {
        /// Why.
        reason: RejectReason,
        /// The command's torque (motor side).
        torque_nm: f64,
    },
    /// The joint's agent is down.
    Down,
}

/// Per-joint counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointCounters {
    /// Ticks with a valid command applied.
    pub applied: u64,
    /// Ticks without a valid command.
    pub fallback_ticks: u64,
    /// Of which with the safe action.
    pub safe_action_ticks: u64,
    /// Ticks whose command was missing.
    pub missing: u64,
    /// Commands rejected.
    pub rejected: u64,
    /// Ticks with the agent down.
    pub down: u64,
    /// Saturated ticks.
    pub saturated: u64,
}

/// See the module documentation.
#[derive(Debug)]
pub struct TickEngine {
    plant: Plant,
    references: Vec<Reference>,
    fallback: FallbackConfig,
    reject_above: Vec<f64>,
    has_velocity: Vec<bool>,
    /// Per joint, per declared term: held through fallback.
    held: Vec<Vec<bool>>,
    last_good: Vec<JointCommand>,
    has_good: Vec<bool>,
    streak: Vec<u32>,
    counters: Vec<JointCounters>,
    commands: Vec<f64>,
    record: TickRecord,
    events: Vec<RunEvent>,
    meter: PhysicsMeter,
}

impl TickEngine {
    /// An engine at tick 0; `terms` are the terms each joint's controller declares.
    pub fn new(
        spec: &PlantSpec,
        references: &[Reference],
        terms: &[Vec<TermDeclaration>],
        fallback: FallbackConfig,
        reject_above_limit_factor: f64,
    ) -> Result<TickEngine, PlantError> {
        let plant = Plant::new(spec)?;
        let n = plant.dof();
        if references.len() != n {
            return Err(PlantError { key: "joint".into(), message: format!("{} references for {n} joints", references.len()) });
        }
        if terms.len() != n {
            return Err(PlantError {
                key: "joint".into(),
                message: format!("term declarations for {} joints of {n}", terms.len()),
            });
        }
        Ok(TickEngine {
            reject_above: spec.joints.iter().map(|j| j.motor_torque_limit_nm * reject_above_limit_factor).collect(),
            has_velocity: spec.joints.iter().map(|j| j.encoder.velocity == VelocityOutput::Ideal).collect(),
            references: references.to_vec(),
            held: terms.iter().map(|t| t.iter().map(|d| d.held).collect()).collect(),
            fallback,
            last_good: vec![JointCommand::default(); n],
            has_good: vec![false; n],
            streak: vec![0; n],
            counters: vec![JointCounters::default(); n],
            commands: vec![0.0; n],
            record: TickRecord {
                tick: 0,
                t: 0.0,
                joints: terms.iter().map(|t| JointRecord { terms: TermValues::zeros(t.len()), ..Default::default() }).collect(),
            },
            events: Vec::with_capacity(4 * n + 8),
            meter: PhysicsMeter::new(),
            plant,
        })
    }

    /// Joints.
    pub fn dof(&self) -> usize {
        self.plant.dof()
    }

    /// The current tick (the one the next [`TickEngine::step`] consumes).
    pub fn tick(&self) -> u64 {
        self.plant.tick()
    }

    /// What the physics has cost so far (evaluations, steps, us per tick).
    pub fn physics_cost(&self) -> PhysicsCost {
        self.meter.cost(&self.plant)
    }

    /// The plant (for energies and state).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Counters per joint.
    pub fn counters(&self) -> &[JointCounters] {
        &self.counters
    }

    /// The last valid command of a joint (its checkpoint resumes a restarted agent).
    pub fn last_good_command(&self, joint: usize) -> Option<&JointCommand> {
        self.has_good[joint].then_some(&self.last_good[joint])
    }

    /// Joint `j`'s measurement at the current tick.
    pub fn measurement(&self, j: usize, plant_publish_ns: u64, tick_scheduled_ns: u64) -> JointMeasurement {
        let r = self.plant.readings()[j];
        let reference = self.references[j].sample(self.plant.time_s());
        JointMeasurement {
            tick: self.plant.tick(),
            sim_time_s: self.plant.time_s(),
            joint: j as u32,
            flags: if self.has_velocity[j] { MEASUREMENT_HAS_VELOCITY } else { 0 },
            encoder_position_rad: r.encoder_position_rad,
            velocity_rad_s: r.velocity_rad_s,
            torque_sensor_nm: r.torque_sensor_nm,
            plant_publish_ns,
            tick_scheduled_ns,
            reference_position_rad: reference.position_rad,
            reference_velocity_rad_s: reference.velocity_rad_s,
            reference_acceleration_rad_s2: reference.acceleration_rad_s2,
        }
    }

    /// Validates a command that arrived on joint `j`'s command service for the current tick.
    pub fn validate(&self, j: usize, cmd: &JointCommand) -> Result<(), RejectReason> {
        self.validate_at(j, cmd, self.plant.tick())
    }

    /// Validates a command against the tick it must answer (a late realtime command answers an
    /// older tick than the current one).
    pub fn validate_at(&self, j: usize, cmd: &JointCommand, tick: u64) -> Result<(), RejectReason> {
        if cmd.joint as usize != j {
            return Err(RejectReason::WrongJoint);
        }
        if cmd.tick != tick || tick > self.plant.tick() {
            return Err(RejectReason::WrongTick);
        }
        if cmd.flags & mrm_protocol::COMMAND_BAD_MEASUREMENT != 0 {
            return Err(RejectReason::AgentRefusedMeasurement);
        }
        if cmd.term_count as usize != self.held[j].len() {
            return Err(RejectReason::WrongTermCount);
        }
        if !cmd.torque_nm.is_finite() {
            return Err(RejectReason::NotFinite);
        }
        if cmd.torque_nm.abs() > self.reject_above[j] {
            return Err(RejectReason::Absurd);
        }
        Ok(())
    }

    /// A command of joint `j` for the current tick as the slot the engine consumes: the
    /// command if valid, else why it was rejected.
    pub fn classify(&self, j: usize, cmd: &JointCommand) -> Slot {
        self.classify_at(j, cmd, self.plant.tick())
    }

    /// [`TickEngine::classify`] against the tick the command must answer.
    pub fn classify_at(&self, j: usize, cmd: &JointCommand, tick: u64) -> Slot {
        match self.validate_at(j, cmd, tick) {
            Ok(()) => Slot::Command(*cmd),
            Err(reason) => Slot::Rejected { reason, torque_nm: cmd.torque_nm },
        }
    }

    /// Events since the last call (of the tick the last [`TickEngine::step`] consumed).
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, RunEvent> {
        self.events.drain(..)
    }

    /// The command of joint `j`'s slot, if it is one; counts and flags the others.
    fn admit(&mut self, j: usize, slot: Slot, st: &mut u32) -> Option<JointCommand> {
        match slot {
            Slot::Command(c) => Some(c),
            Slot::Rejected { reason, torque_nm } => {
                *st |= status::REJECTED;
                self.counters[j].rejected += 1;
                let torque_nm = torque_nm.is_finite().then_some(torque_nm);
                self.events.push(RunEvent::CommandRejected { joint: j, reason, torque_nm });
                None
            }
            Slot::Missing => {
                self.counters[j].missing += 1;
                None
            }
            Slot::Down => {
                *st |= status::AGENT_DOWN;
                self.counters[j].down += 1;
                None
            }
        }
    }

    /// Joint `j` applies command `c`: ends a fallback streak; returns the torque.
    fn apply(&mut self, j: usize, c: JointCommand, st: &mut u32) -> f64 {
        if self.streak[j] > 0 {
            self.events.push(RunEvent::FallbackEnd { joint: j, ticks: u64::from(self.streak[j]) });
        }
        self.streak[j] = 0;
        self.last_good[j] = c;
        self.has_good[j] = true;
        self.counters[j].applied += 1;
        *st |= status::COMMAND_APPLIED;
        c.torque_nm
    }

    /// Joint `j` has no good command: hold the last one for `hold_ticks`, then the safe action.
    fn fall_back(&mut self, j: usize, qd_now: f64, st: &mut u32) -> f64 {
        self.streak[j] += 1;
        self.counters[j].fallback_ticks += 1;
        if self.streak[j] == 1 {
            self.events.push(RunEvent::FallbackStart { joint: j });
        }
        if self.streak[j] <= self.fallback.hold_ticks && self.has_good[j] {
            *st |= status::FALLBACK_HOLD;
            return self.last_good[j].torque_nm;
        }
        if self.streak[j] == self.fallback.hold_ticks + 1 {
            self.events.push(RunEvent::FallbackSafeAction { joint: j, ticks: u64::from(self.streak[j]) });
        }
        *st |= status::FALLBACK_SAFE;
        self.counters[j].safe_action_ticks += 1;
        match self.fallback.safe_action {
            SafeAction::Brake => -self.fallback.brake_gain_nm_s_per_rad * qd_now,
            SafeAction::Zero => 0.0,
        }
    }

    /// Consumes one tick: `slots[j]` is what arrived for joint j. Returns the tick's record
    /// (state at the tick and the torque applied over it). Allocates nothing.
    pub fn step(&mut self, slots: &[Slot]) -> &TickRecord {
        let n = self.dof();
        assert_eq!(slots.len(), n);
        let tick = self.plant.tick();
        let t = self.plant.time_s();
        self.record.tick = tick;
        self.record.t = t;
        for j in 0..n {
            let reading = self.plant.readings()[j];
            let qd_now = self.plant.qd()[j];
            let reference = self.references[j].sample(t);
            let mut st = 0u32;
            let good = self.admit(j, slots[j], &mut st);
            let (torque, cmd_torque, source) = match good {
                Some(c) => (self.apply(j, c, &mut st), c.torque_nm, Some(c)),
                None => (self.fall_back(j, qd_now, &mut st), f64::NAN, None),
            };
            let limit = self.plant.motor_torque_limits()[j];
            let applied = torque.clamp(-limit, limit);
            if applied != torque {
                st |= status::SATURATED;
                self.counters[j].saturated += 1;
            }
            self.commands[j] = applied;
            let mut terms = TermValues::zeros(self.held[j].len());
            let now = source.as_ref().map(JointCommand::terms);
            let last = self.has_good[j].then(|| self.last_good[j].terms());
            for (k, (v, held)) in terms.as_mut_slice().iter_mut().zip(&self.held[j]).enumerate() {
                *v = if *held { last.map_or(0.0, |l| l[k]) } else { now.map_or(f64::NAN, |c| c[k]) };
            }
            self.record.joints[j] = JointRecord {
                q: f64::NAN,
                qd: f64::NAN,
                qdd: f64::NAN,
                q_des: reference.position_rad,
                qd_des: reference.velocity_rad_s,
                tau_cmd: cmd_torque,
                tau_applied: applied,
                tau_s: reading.torque_sensor_nm,
                tau_s_true: f64::NAN,
                friction: f64::NAN,
                contact_torque: f64::NAN,
                encoder: reading.encoder_position_rad,
                terms,
                status: st,
            };
        }
        self.meter.step(&mut self.plant, &self.commands);
        // The truth of the tick: the dynamics at (t_k, x_k, u_k), from the step's first stage.
        for (r, tr) in self.record.joints.iter_mut().zip(self.plant.truth()) {
            r.q = tr.q_rad;
            r.qd = tr.qd_rad_s;
            r.qdd = tr.qdd_rad_s2;
            r.tau_s_true = tr.torque_transmitted_nm;
            r.friction = tr.friction_nm;
            r.contact_torque = tr.contact_torque_nm;
        }
        &self.record
    }
}
