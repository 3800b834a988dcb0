//! The in-process run: the plant engine and every joint's controller core in this process,
//! without IPC, driven by the same lockstep driver ([`plant_sim::runtime::conductor`]),
//! coordination core and [supervisor policy](super::policy) as the distributed run. A lockstep
//! run with the same configuration, faults and seed writes the same `ticks.bin` either way.
//!
//! Process faults act on the controller cores: a kill drops the joint's core and, if the
//! restart policy grants it, starts a cold one (restored at the resume tick, warm from the
//! plant's checkpoint when `warm_restart`); a stall withholds the joint's measurements.
//! Restart windows count simulated seconds. There is no wall clock here, so the in-process
//! runner is lockstep only (`mrm run --in-process --mode realtime` is refused).

use std::path::Path;
use std::time::{Duration, Instant};

use joint_agent::agent::AgentCore;
use mrm_protocol::events::{AgentSignal, RunEvent};
use mrm_protocol::wait::{self, WaitOutcome};
use mrm_protocol::{
    COMMAND_READY, COMMAND_WARM_START, JointCommand, JointMeasurement, JointRestore, ModuleSlot, RESTORE_WARM, RunMode, layout,
};
use plant_sim::runtime::conductor::{self, Hub, LockstepParams, Peers, Progress};
use plant_sim::runtime::coordination::Coordinator;
use plant_sim::runtime::process::{PlantState, PlantSummary, write_atomic};
use plant_sim::runtime::tick_core::PhysicsCore;

use super::events::{self, EventLog};
use super::failure::exit_failure;
use super::policy::SupervisorPolicy;
use super::{RunExit, RunFailure, Specs, progress_bar};

/// One joint's controller as the in-process runner holds it: its core, or none while killed.
struct Agent {
    core: Option<AgentCore>,
    /// Restored from a checkpoint: its commands carry `COMMAND_WARM_START`, as a warm agent
    /// process's do.
    warm: bool,
    /// Its answer to the measurement just published.
    answer: Option<JointCommand>,
}

/// The controller cores as the driver's peers.
struct Cores<'a> {
    specs: &'a Specs,
    agents: Vec<Agent>,
    policy: SupervisorPolicy,
    log: &'a mut EventLog,
    bar: indicatif::ProgressBar,
    started: Instant,
}

/// Why an in-process run stops early.
enum Stop {
    Interrupted,
    Failed(RunFailure),
}

impl Peers for Cores<'_> {
    type Stop = Stop;

    fn event(&mut self, tick: u64, event: &RunEvent, coord: &mut Coordinator) -> Result<(), Stop> {
        self.log.write(&events::plant(tick, mrm_protocol::clock::monotonic_ns(), event.clone()));
        let now_s = tick as f64 * self.specs.plant.plant.control_period_s;
        self.act_on(event, coord, now_s).map_err(Stop::Failed)
    }

    fn poll(&mut self, progress: Progress, _: &mut Coordinator) -> Result<(), Stop> {
        let k = progress.tick;
        if k.is_multiple_of(256) {
            let period = self.specs.plant.plant.control_period_s;
            self.bar.set_position(k);
            let wall = self.started.elapsed().as_secs_f64();
            self.bar.set_message(format!("t = {:.2} s, RTF {:.1}x", k as f64 * period, k as f64 * period / wall.max(1e-9)));
        }
        if wait::termination_requested() { Err(Stop::Interrupted) } else { Ok(()) }
    }

    fn restore(&mut self, slot: ModuleSlot, r: &JointRestore) {
        if slot != ModuleSlot::A {
            return;
        }
        let agent = &mut self.agents[r.joint as usize];
        // As an agent process does: a checkpoint its controller refuses leaves it cold.
        let warm = r.flags & RESTORE_WARM != 0
            && agent.core.as_mut().is_some_and(|core| core.restore(r.checkpoint(), r.checkpoint_tick).is_ok());
        agent.warm = warm;
    }

    fn publish(&mut self, j: usize, m: &JointMeasurement) {
        let agent = &mut self.agents[j];
        if let Some(core) = agent.core.as_mut() {
            let mut cmd = core.command(m, 0);
            if agent.warm {
                cmd.flags |= COMMAND_WARM_START;
            }
            agent.answer = Some(cmd);
        }
    }

    fn receive(&mut self, j: usize, slot: ModuleSlot) -> Option<JointCommand> {
        // One controller core per joint: no hot standby in process.
        if slot != ModuleSlot::A {
            return None;
        }
        self.agents[j].answer.take()
    }

    fn now_ns(&self) -> u64 {
        0
    }

    fn wait(&mut self, _: Duration, ready: &mut dyn FnMut(&mut Self) -> bool) -> WaitOutcome {
        // Every core answers as it is given its measurement: nothing arrives later.
        if ready(self) { WaitOutcome::Ready } else { WaitOutcome::Timeout }
    }

    fn nap(&mut self, _: Instant) -> bool {
        false
    }
}

impl Cores<'_> {
    /// Carries out what an event asks of an agent, at simulated time `now_s`: a kill ends the
    /// joint's controller core and, if the policy restarts it, starts a cold one that announces
    /// itself at once. Stop and continue need nothing here (the coordinator withholds the
    /// measurements). Returns the run's failure, if the policy ends it.
    fn act_on(&mut self, event: &RunEvent, coord: &mut Coordinator, now_s: f64) -> Result<(), RunFailure> {
        let Some(request) = self.policy.on_event(event) else { return Ok(()) };
        if request.signal != AgentSignal::Kill {
            return Ok(());
        }
        let j = request.joint;
        self.agents[j] = Agent { core: None, warm: false, answer: None };
        let verdict = self.policy.on_agent_exit(j, true, now_s);
        if let Some(failure) = exit_failure(verdict, format!("agent-{j}"), String::new(), String::new()) {
            return Err(failure);
        }
        // A respawn in lockstep is due at once (the plant holds the joint down in simulated
        // time).
        self.agents[j].core = Some(AgentCore::new(&self.specs.agents[j]));
        let ready = JointCommand { tick: u64::MAX, joint: j as u32, flags: COMMAND_READY, ..Default::default() };
        coord.arrival(j, &ready, 0, 0);
        Ok(())
    }
}

/// Runs `specs` in this process, writing the run log and `plant_summary.json` to `dir`.
pub(super) fn run(specs: &Specs, dir: &Path, log: &mut EventLog, progress: bool) -> (RunExit, Option<PlantSummary>, Vec<u32>) {
    let p = &specs.plant;
    let n = specs.agents.len();
    let core = match PhysicsCore::create(p, dir) {
        Ok(c) => c,
        Err(e) => return (RunExit::Failed(e.into()), None, vec![0; n]),
    };
    let mut coord = Coordinator::new(n, RunMode::Lockstep, p.plant.control_period_s, p.plant.seed, &p.faults);
    for j in 0..n {
        coord.ready_at_startup(j);
    }
    coord.start(0);
    let mut hub = Hub::new(coord, core, p.warm_restart);
    let mut cores = Cores {
        specs,
        agents: specs.agents.iter().map(|s| Agent { core: Some(AgentCore::new(s)), warm: false, answer: None }).collect(),
        policy: SupervisorPolicy::new(&p.faults, n, RunMode::Lockstep, &[]),
        log,
        bar: progress_bar(progress, p.ticks),
        started: Instant::now(),
    };
    let params = LockstepParams {
        ticks: p.ticks,
        watchdog: Duration::from_millis(p.watchdog_ms),
        restart_wait: Duration::ZERO,
        timestamps: false,
    };
    let ran = conductor::run_lockstep(&mut hub, &mut cores, &params);
    cores.bar.finish_and_clear();
    let mut exit = match ran {
        Ok(()) => RunExit::Completed,
        Err(Stop::Interrupted) => RunExit::Interrupted,
        Err(Stop::Failed(f)) => RunExit::Failed(f),
    };
    let state = match exit {
        RunExit::Completed => PlantState::Finished,
        RunExit::Interrupted => PlantState::Stopped,
        RunExit::Failed(_) => PlantState::Failed,
    };
    let summary =
        PlantSummary { ticks_planned: p.ticks, wall_s: cores.started.elapsed().as_secs_f64(), state, ..Default::default() };
    let (summary, logged) = hub.finish(summary, RunMode::Lockstep);
    if let Err(e) = logged {
        exit = RunExit::Failed(RunFailure::RunLog(e));
    }
    if let Ok(text) = serde_json::to_string_pretty(&summary) {
        let _ = write_atomic(&layout::plant_summary(dir), text.as_bytes());
    }
    (exit, Some(summary), cores.policy.restarts())
}
