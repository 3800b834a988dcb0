//! What the plant process steps: the physics with its run log, or nothing at all (the bare
//! transport benchmark). The process loops are generic over [`TickCore`], so neither pays for
//! the other.

use mrm_protocol::{JointCommand, JointMeasurement};

use mrm_protocol::events::RunEvent;

use super::engine::{JointCounters, RejectReason, Slot, TickEngine};
use super::physics_cost::PhysicsCost;
use super::recorder::Recorder;

/// One tick at a time, given what arrived for each joint.
pub trait TickCore {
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
    /// Consumes one tick; `event` receives the tick's engine events with that tick.
    fn step(&mut self, slots: &[Slot], event: impl FnMut(u64, &RunEvent));
    /// Per-joint counters.
    fn counters(&self) -> Vec<JointCounters>;
    /// Ticks in fallback so far, all joints.
    fn fallback_ticks(&self) -> u64;
    /// What the physics cost (nothing for the bare transport).
    fn physics_cost(&self) -> PhysicsCost;
    /// Closes the run log; the records written.
    fn finish(self) -> std::io::Result<u64>;
}

/// The physics and its run log.
pub struct PhysicsCore {
    /// The tick engine.
    pub engine: Box<TickEngine>,
    /// The run log's writer.
    pub recorder: Recorder,
}

/// Why a tick core could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum CoreSetupError {
    /// The plant specification cannot be simulated.
    #[error(transparent)]
    Plant(#[from] crate::plant::PlantError),
    /// The run log cannot be created.
    #[error("{}: cannot write the run log: {source}", dir.display())]
    RunLog {
        /// The run directory.
        dir: std::path::PathBuf,
        /// The file-system error.
        source: std::io::Error,
    },
}

impl PhysicsCore {
    /// The tick engine of `spec` and its run log in `dir` (the plant process and the
    /// in-process runner set up the same core).
    pub fn create(spec: &super::PlantRunSpec, dir: &std::path::Path) -> Result<PhysicsCore, CoreSetupError> {
        let engine = TickEngine::new(&spec.plant, &spec.references, &spec.terms, spec.fallback, spec.reject_above_limit_factor)?;
        let term_names: Vec<Vec<String>> = spec.terms.iter().map(|t| t.iter().map(|d| d.name.clone()).collect()).collect();
        let header = mrm_protocol::record::log_header(&spec.joint_names, &term_names, spec.plant.control_period_s);
        let recorder = Recorder::spawn(dir, &header, engine.dof(), &spec.record)
            .map_err(|source| CoreSetupError::RunLog { dir: dir.to_path_buf(), source })?;
        Ok(PhysicsCore { engine: Box::new(engine), recorder })
    }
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
    fn step(&mut self, slots: &[Slot], mut event: impl FnMut(u64, &RunEvent)) {
        let tick = self.engine.tick();
        let record = self.engine.step(slots);
        self.recorder.record(record);
        for e in self.engine.drain_events() {
            event(tick, &e);
        }
    }
    fn counters(&self) -> Vec<JointCounters> {
        self.engine.counters().to_vec()
    }
    fn fallback_ticks(&self) -> u64 {
        self.engine.counters().iter().map(|c| c.fallback_ticks).sum()
    }
    fn physics_cost(&self) -> PhysicsCost {
        self.engine.physics_cost()
    }
    fn finish(self) -> std::io::Result<u64> {
        self.recorder.finish().map(|s| s.records)
    }
}

/// No physics, no log: measurements carry only their tick and timestamps.
pub struct BareCore {
    /// The current tick.
    pub tick: u64,
    /// Joints.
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
            Slot::Rejected { reason: RejectReason::WrongTick, torque_nm: cmd.torque_nm }
        }
    }
    fn classify_at(&self, _: usize, cmd: &JointCommand, _: u64) -> Slot {
        Slot::Command(*cmd)
    }
    fn last_good(&self, _: usize) -> Option<JointCommand> {
        None
    }
    fn step(&mut self, _: &[Slot], _: impl FnMut(u64, &RunEvent)) {
        self.tick += 1;
    }
    fn counters(&self) -> Vec<JointCounters> {
        vec![JointCounters::default(); self.n]
    }
    fn fallback_ticks(&self) -> u64 {
        0
    }
    fn physics_cost(&self) -> PhysicsCost {
        PhysicsCost::default()
    }
    fn finish(self) -> std::io::Result<u64> {
        Ok(0)
    }
}
