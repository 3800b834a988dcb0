//! The in-process run: the plant engine and every joint's controller core in this process,
//! without IPC, driven by the same [coordination core](plant_sim::runtime::coordination) and
//! [supervisor policy](super::policy) as the distributed run. A lockstep run with the same
//! configuration, faults and seed writes the same `ticks.bin` either way.
//!
//! Process faults act on the controller cores: a kill drops the joint's core and, if the
//! restart policy grants it, starts a cold one (restored at the resume tick, warm from the
//! plant's checkpoint when `warm_restart`); a stall withholds the joint's measurements.
//! Restart windows count simulated seconds.

use std::path::Path;
use std::time::Instant;

use joint_agent::agent::AgentCore;
use mrm_protocol::layout;
use mrm_protocol::{COMMAND_READY, COMMAND_WARM_START, JointCommand, PlantEvent, RunMode, wait};
use plant_sim::runtime::coordination::{Arrival, Coordinator, Notice, RestoreDue};
use plant_sim::runtime::engine::TickEngine;
use plant_sim::runtime::process::{PlantState, PlantSummary, write_atomic};
use plant_sim::runtime::recorder::Recorder;

use super::events::{Event, EventLog};
use super::policy::{AgentSignal, ExitAction, SupervisorPolicy};
use super::{RunExit, RunFailure, Specs, progress_bar};

/// One joint's controller as the in-process runner holds it: its core, or none while killed.
struct Agent {
    core: Option<AgentCore>,
    /// Restored from a checkpoint: its commands carry `COMMAND_WARM_START`, as a warm agent
    /// process's do.
    warm: bool,
}

/// Runs `specs` in this process, writing the run log and `plant_summary.json` to `dir`.
pub(super) fn run(specs: &Specs, dir: &Path, log: &mut EventLog, progress: bool) -> (RunExit, Option<PlantSummary>, Vec<u32>) {
    let p = &specs.plant;
    let mut summary = PlantSummary { ticks_planned: p.ticks, ..Default::default() };
    let mut engine = match TickEngine::new(&p.plant, &p.references, p.fallback, p.reject_above_limit_factor) {
        Ok(e) => e,
        Err(e) => return (RunExit::Failed(e.into()), None, vec![0; specs.agents.len()]),
    };
    let header = mrm_protocol::record::log_header(&p.joint_names, p.plant.control_period_s);
    let recorder = match Recorder::spawn(dir, &header, engine.dof(), &p.record) {
        Ok(r) => r,
        Err(e) => return (RunExit::Failed(RunFailure::RunLog(e)), None, vec![0; specs.agents.len()]),
    };
    let n = engine.dof();
    let period = p.plant.control_period_s;
    let mut agents: Vec<Agent> = specs.agents.iter().map(|s| Agent { core: Some(AgentCore::new(s)), warm: false }).collect();
    // In process every run is a lockstep run: the tick loop is the clock.
    let mut coord = Coordinator::new(n, RunMode::Lockstep, period, p.plant.seed, &p.faults);
    let mut policy = SupervisorPolicy::new(&p.faults, n, RunMode::Lockstep);
    for j in 0..n {
        coord.ready_at_startup(j);
    }
    coord.start(0);
    let bar = progress_bar(progress, p.ticks);
    let start = Instant::now();
    let mut exit = RunExit::Completed;
    let mut notices: Vec<Notice> = Vec::with_capacity(64);
    'run: for k in 0..p.ticks {
        coord.begin_tick(k, 0);
        notices.clear();
        notices.extend(coord.drain_notices());
        for notice in &notices {
            log_notice(log, k, notice);
            if let Err(m) = act_on(&mut policy, &mut coord, &mut agents, specs, notice, k as f64 * period) {
                exit = RunExit::Failed(m);
                break 'run;
            }
        }
        for j in 0..n {
            match coord.restore_due(j, k) {
                RestoreDue::No => {}
                RestoreDue::AwaitAgent => coord.restart_missed(j),
                RestoreDue::Now => {
                    let checkpoint = p.warm_restart.then(|| engine.last_good_command(j).copied()).flatten();
                    let agent = &mut agents[j];
                    if let (Some(c), Some(core)) = (checkpoint, agent.core.as_mut()) {
                        core.restore(&c.checkpoint, c.tick);
                    }
                    agent.warm = checkpoint.is_some();
                    coord.restored(j, checkpoint.is_some(), 0);
                }
            }
        }
        coord.begin_lockstep_tick();
        for (j, agent) in agents.iter_mut().enumerate() {
            let Some(core) = agent.core.as_mut().filter(|_| coord.receives_measurements(j)) else { continue };
            let mut cmd = core.command(&engine.measurement(j, 0, 0), 0);
            if agent.warm {
                cmd.flags |= COMMAND_WARM_START;
            }
            if coord.arrival(j, &cmd, k, 0) == Arrival::Accepted && coord.awaits_answer(j) {
                coord.answer_lockstep(j, k, engine.classify(j, &cmd));
            }
        }
        for notice in coord.drain_notices() {
            log_notice(log, k, &notice);
        }
        recorder.record(engine.step(coord.slots()));
        for e in engine.drain_events() {
            log_notice(log, e.tick, &Notice { kind: e.kind, joint: e.joint, value: e.value });
        }
        if k.is_multiple_of(256) {
            bar.set_position(k);
            let wall = start.elapsed().as_secs_f64();
            bar.set_message(format!("t = {:.2} s, RTF {:.1}x", k as f64 * period, k as f64 * period / wall.max(1e-9)));
            if wait::termination_requested() {
                exit = RunExit::Interrupted;
                break;
            }
        }
    }
    bar.finish_and_clear();
    summary.wall_s = start.elapsed().as_secs_f64();
    summary.ticks = engine.tick();
    summary.joints = engine.counters().to_vec();
    summary.physics = engine.physics_cost();
    summary.deadline_misses = vec![0; n];
    summary.deterministic = coord.deterministic();
    summary.state = match exit {
        RunExit::Completed => PlantState::Finished,
        RunExit::Interrupted => PlantState::Stopped,
        RunExit::Failed(_) => PlantState::Failed,
    };
    match recorder.finish() {
        Ok(s) => summary.records = s.records,
        Err(e) => {
            summary.log_storage_full = e.kind() == std::io::ErrorKind::StorageFull;
            summary.state = PlantState::Failed;
            summary.error = Some(format!("run log: {e}"));
            exit = RunExit::Failed(RunFailure::RunLog(e));
        }
    }
    if let Ok(text) = serde_json::to_string_pretty(&summary) {
        let _ = write_atomic(&layout::plant_summary(dir), text.as_bytes());
    }
    (exit, Some(summary), policy.restarts())
}

fn log_notice(log: &mut EventLog, tick: u64, n: &Notice) {
    log.write(&Event::from_plant(&PlantEvent {
        tick,
        monotonic_ns: mrm_protocol::clock::monotonic_ns(),
        kind: n.kind,
        joint: n.joint,
        value: n.value,
    }));
}

/// Carries out what a plant notice asks of an agent, at simulated time `now_s`: a kill ends the
/// joint's controller core and, if the policy restarts it, starts a cold one that announces
/// itself at once. Stop and continue need nothing here (the coordinator withholds the
/// measurements). Returns the run's failure, if the policy ends it.
fn act_on(
    policy: &mut SupervisorPolicy,
    coord: &mut Coordinator,
    agents: &mut [Agent],
    specs: &Specs,
    notice: &Notice,
    now_s: f64,
) -> Result<(), RunFailure> {
    let Some(request) = policy.on_plant_event(notice.kind, notice.joint) else { return Ok(()) };
    if request.signal != AgentSignal::Kill {
        return Ok(());
    }
    let j = request.joint;
    agents[j] = Agent { core: None, warm: false };
    let verdict = policy.on_agent_exit(j, true, now_s);
    let name = format!("agent-{j}");
    match verdict.action {
        ExitAction::Respawn { .. } => {
            let _ = policy.take_respawn_due(j, now_s);
            agents[j].core = Some(AgentCore::new(&specs.agents[j]));
            let ready = JointCommand { tick: u64::MAX, joint: j as u32, flags: COMMAND_READY, ..Default::default() };
            coord.arrival(j, &ready, 0, 0);
            Ok(())
        }
        ExitAction::FailUnsupervised => Err(killed(name, KILLED.into())),
        ExitAction::FailPolicy(p) => Err(killed(name, format!("{KILLED} and its restart policy is {p:?}"))),
        ExitAction::FailLimit { max_restarts, window_s } => {
            Err(RunFailure::RestartLimit { process: name, what: KILLED.into(), max_restarts, window_s })
        }
    }
}

const KILLED: &str = "was killed by a planned fault";

fn killed(process: String, what: String) -> RunFailure {
    RunFailure::Process { process, what, log_tail: String::new() }
}
