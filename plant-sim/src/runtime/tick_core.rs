//! What the plant process steps: the physics with its run log, or nothing at all (the bare
//! transport benchmark). The process loops are generic over [`TickCore`], so neither pays for
//! the other.

use mrm_protocol::{JointCommand, JointMeasurement};

use super::engine::{EngineEvent, JointCounters, RejectReason, Slot, TickEngine};
use super::physics_cost::PhysicsCost;
use super::recorder::Recorder;

/// One tick at a time, given what arrived for each joint.
pub(crate) trait TickCore {
    /// The tick the next [`TickCore::step`] consumes.
    fn tick(&self) -> u64;
    /// Joint `j`'s measurement at the current tick.
    fn measurement(&self, j: usize, publish_ns: u64, scheduled_ns: u64) -> JointMeasurement;
    /// A command of joint `j` for the current tick, validated.
    fn classify(&self, j: usize, cmd: &JointCommand) -> Slot;
    /// A (late) command of joint `j` validated against its own tick.
    fn classify_at(&self, j: usize, cmd: &JointCommand, tick: u64) -> Slot;
    /// The last valid command of joint `j` (its checkpoint resumes a restarted agent).
    fn last_good(&self, j: usize) -> Option<JointCommand>;
    /// Consumes one tick; `event` receives the tick's engine events.
    fn step(&mut self, slots: &[Slot], event: impl FnMut(&EngineEvent));
    /// Per-joint counters.
    fn counters(&self) -> Vec<JointCounters>;
    /// What the physics cost (nothing for the bare transport).
    fn physics_cost(&self) -> PhysicsCost;
    /// Closes the run log; the records written.
    fn finish(self) -> std::io::Result<u64>;
}

/// The physics and its run log.
pub(crate) struct PhysicsCore {
    pub engine: Box<TickEngine>,
    pub recorder: Recorder,
}

impl TickCore for PhysicsCore {
    fn tick(&self) -> u64 {
        self.engine.tick()
    }
    fn measurement(&self, j: usize, publish_ns: u64, scheduled_ns: u64) -> JointMeasurement {
        self.engine.measurement(j, publish_ns, scheduled_ns)
    }
    fn classify(&self, j: usize, cmd: &JointCommand) -> Slot {
        self.engine.classify(j, cmd)
    }
    fn classify_at(&self, j: usize, cmd: &JointCommand, tick: u64) -> Slot {
        self.engine.classify_at(j, cmd, tick)
    }
    fn last_good(&self, j: usize) -> Option<JointCommand> {
        self.engine.last_good_command(j).copied()
    }
    fn step(&mut self, slots: &[Slot], mut event: impl FnMut(&EngineEvent)) {
        let record = self.engine.step(slots);
        self.recorder.record(record);
        for e in self.engine.drain_events() {
            event(&e);
        }
    }
    fn counters(&self) -> Vec<JointCounters> {
        self.engine.counters().to_vec()
    }
    fn physics_cost(&self) -> PhysicsCost {
        self.engine.physics_cost()
    }
    fn finish(self) -> std::io::Result<u64> {
        self.recorder.finish().map(|s| s.records)
    }
}

/// No physics, no log: measurements carry only their tick and timestamps.
pub(crate) struct BareCore {
    pub tick: u64,
    pub n: usize,
}

impl TickCore for BareCore {
    fn tick(&self) -> u64 {
        self.tick
    }
    fn measurement(&self, j: usize, publish_ns: u64, scheduled_ns: u64) -> JointMeasurement {
        JointMeasurement {
            tick: self.tick,
            joint: j as u32,
            plant_publish_ns: publish_ns,
            tick_scheduled_ns: scheduled_ns,
            ..Default::default()
        }
    }
    fn classify(&self, j: usize, cmd: &JointCommand) -> Slot {
        if cmd.tick == self.tick && cmd.joint as usize == j {
            Slot::Command(*cmd)
        } else {
            Slot::Rejected(RejectReason::WrongTick(cmd.tick))
        }
    }
    fn classify_at(&self, _: usize, cmd: &JointCommand, _: u64) -> Slot {
        Slot::Command(*cmd)
    }
    fn last_good(&self, _: usize) -> Option<JointCommand> {
        None
    }
    fn step(&mut self, _: &[Slot], _: impl FnMut(&EngineEvent)) {
        self.tick += 1;
    }
    fn counters(&self) -> Vec<JointCounters> {
        vec![JointCounters::default(); self.n]
    }
    fn physics_cost(&self) -> PhysicsCost {
        PhysicsCost::default()
    }
    fn finish(self) -> std::io::Result<u64> {
        Ok(0)
    }
}
