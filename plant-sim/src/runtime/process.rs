//! The plant process: a thin shell that drives the [coordination core](super::coordination)
//! and the [tick core](super::tick_core) over the run's iceoryx2 services, through the one
//! lockstep driver ([`super::conductor`]) and its own realtime loop.
//!
//! - **lockstep**: tick k = publish every joint's measurement, wait until every live agent has
//!   answered, step. A joint silent for `watchdog_ms` is declared down (fallback applies, the run
//!   is marked non-deterministic) and served again when its agent reports ready.
//! - **realtime**: tick k starts at the absolute instant `t0 + k T`; the plant applies the
//!   newest command for tick k that arrived before `t0 + (k+1) T`, else the fallback (a
//!   deadline miss, counted per joint).
//!
//! The shell owns the clocks, the waits and the ports; every decision (presence, faults, shims,
//! watchdog, restarts) is the coordinator's.

use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use mrm_protocol::events::RunEvent;
use mrm_protocol::ipc as mipc;
use mrm_protocol::names::RunIdentity;
use mrm_protocol::ports::PlantPorts;
use mrm_protocol::wait::{self, WaitOutcome};
use mrm_protocol::{
    COMMAND_READY, JointCommand, JointMeasurement, JointRestore, ModuleSlot, PlantStatus, RunMode, clock, control, plant_state,
};

use super::PlantRunSpec;
use super::conductor::{self, Hub, LockstepParams, Peers, Progress};
use super::coordination::{Coordinator, Presence};
use super::engine::Slot;
use super::latency::{LatencyHistograms, ReportContext, TickPhase};
pub use super::plant_summary::{PlantCollateral, PlantState, PlantSummary};
pub use super::process_error::PlantProcessError;
use super::tick_core::{BareCore, PhysicsCore, TickCore};

/// At most one status per `STATUS_PERIOD`.
const STATUS_PERIOD: Duration = Duration::from_millis(50);

/// The plant's side of every service, as the driver's [`Peers`].
struct PlantPeers<'a> {
    spec: &'a PlantRunSpec,
    ports: PlantPorts,
    shutdown: bool,
    last_status: Instant,
    max_late_us: f64,
    ticks_late: u64,
    latency: LatencyHistograms,
}

/// The plant process stops early only on a shutdown (control message or signal).
struct Shutdown;

impl Peers for PlantPeers<'_> {
    type Stop = Shutdown;

    fn event(&mut self, tick: u64, event: &RunEvent, _: &mut Coordinator) -> Result<(), Shutdown> {
        if let RunEvent::JointDown { joint, silent_ms } = *event {
            tracing::warn!(joint, silent_ms, "agent declared down");
        }
        send_event(&self.ports, tick, event);
        Ok(())
    }

    fn poll(&mut self, progress: Progress, coord: &mut Coordinator) -> Result<(), Shutdown> {
        self.check_control(coord);
        if self.shutdown {
            return Err(Shutdown);
        }
        if self.last_status.elapsed() > STATUS_PERIOD {
            self.publish_status(plant_state::RUNNING, progress, coord);
        }
        Ok(())
    }

    fn restore(&mut self, slot: ModuleSlot, restore: &JointRestore) {
        let j = restore.joint as usize;
        match (slot, self.ports.slot_b.get(j)) {
            (ModuleSlot::B, Some(Some(b))) => {
                mipc::send(&b.restores, *restore);
            }
            (ModuleSlot::B, _) => {}
            (ModuleSlot::A, _) => {
                mipc::send(&self.ports.restores[j], *restore);
            }
        }
    }

    fn publish(&mut self, j: usize, m: &JointMeasurement) {
        mipc::send(&self.ports.measurements[j], *m);
        let _ = self.ports.agent_wake[j].notify();
    }

    fn receive(&mut self, j: usize, slot: ModuleSlot) -> Option<JointCommand> {
        let commands = match slot {
            ModuleSlot::A => &self.ports.commands[j],
            ModuleSlot::B => &self.ports.slot_b[j].as_ref()?.commands,
        };
        match commands.receive() {
            Ok(Some(sample)) => Some(*sample.payload()),
            _ => None,
        }
    }

    fn now_ns(&self) -> u64 {
        clock::monotonic_ns()
    }

    fn accepted(&mut self, j: usize, cmd: &JointCommand, seen_ns: u64) {
        let lockstep = self.spec.mode == RunMode::Lockstep;
        let stamp_ns = if lockstep && !self.spec.timestamps { 0 } else { seen_ns };
        self.latency.record_command(j, cmd, stamp_ns);
    }

    fn wait(&mut self, timeout: Duration, ready: &mut dyn FnMut(&mut Self) -> bool) -> WaitOutcome {
        // The listener is taken out of `self` for the wait, so that the poll closure can
        // borrow the rest of `self` mutably.
        let listener = self.ports.plant_wake.take().expect("plant wake listener");
        let spin = Duration::from_micros(self.spec.spin_us);
        let outcome = wait::wait_until(self.spec.wait, spin, &listener, timeout, || ready(self));
        self.ports.plant_wake = Some(listener);
        outcome
    }

    fn nap(&mut self, deadline: Instant) -> bool {
        if Instant::now() >= deadline {
            return false;
        }
        self.sleep(Duration::from_millis(10));
        true
    }
}

impl PlantPeers<'_> {
    fn publish_status(&mut self, state: u32, progress: Progress, coord: &Coordinator) {
        mipc::send(
            &self.ports.status,
            PlantStatus {
                tick: progress.tick,
                sim_time_s: progress.tick as f64 * self.spec.plant.control_period_s,
                state,
                reserved: 0,
                joints_up: coord.joints_up_mask(),
                monotonic_ns: clock::monotonic_ns(),
                deadline_misses: coord.deadline_misses().sum(),
                fallback_ticks: progress.fallback_ticks,
            },
        );
        self.last_status = Instant::now();
    }

    /// Reads the control service: a shutdown, or the death of a joint's agent.
    fn check_control(&mut self, coord: &mut Coordinator) {
        while let Ok(Some(c)) = self.ports.control.receive() {
            let c = *c.payload();
            match c.command {
                control::SHUTDOWN if c.joint < 0 => self.shutdown = true,
                control::JOINT_DIED if c.joint >= 0 && (c.joint as usize) < coord.joints() => {
                    coord.slot_died(c.joint as usize, ModuleSlot::A);
                }
                control::SLOT_B_DIED if c.joint >= 0 && (c.joint as usize) < coord.joints() => {
                    coord.slot_died(c.joint as usize, ModuleSlot::B);
                }
                _ => {}
            }
        }
        if wait::termination_requested() {
            self.shutdown = true;
        }
    }

    /// Sleeps on the plant's wake listener (returns early when an agent notifies).
    fn sleep(&self, d: Duration) {
        match &self.ports.plant_wake {
            Some(l) => {
                let _ = l.timed_wait(|_| {}, d);
            }
            None => std::thread::sleep(d),
        }
    }

    /// Waits until every agent has announced READY.
    fn startup<C: TickCore>(&mut self, hub: &mut Hub<C>) -> Result<(), PlantProcessError> {
        let n = hub.coord.joints();
        let deadline = Instant::now() + Duration::from_secs_f64(self.spec.startup_timeout_s);
        loop {
            for j in 0..n {
                while let Some(c) = self.receive(j, ModuleSlot::A) {
                    if c.flags & COMMAND_READY != 0 {
                        hub.coord.ready_at_startup(j);
                    }
                }
                while let Some(c) = self.receive(j, ModuleSlot::B) {
                    if c.flags & COMMAND_READY != 0 {
                        hub.coord.twin_ready_at_startup(j);
                    }
                }
            }
            if hub.coord.all_ready() {
                break;
            }
            self.check_control(&mut hub.coord);
            let _ = hub.flush(self);
            if self.shutdown {
                return Err(PlantProcessError::ShutdownDuringStartup);
            }
            if Instant::now() > deadline {
                let missing = (0..n)
                    .filter(|j| !hub.coord.is_ready(*j) || (hub.coord.twin_slot(*j).is_some() && !hub.coord.twin_is_ready(*j)))
                    .map(|j| (j, self.spec.joint_names[j].clone()))
                    .collect();
                return Err(PlantProcessError::AgentsNotReady { missing, after_s: self.spec.startup_timeout_s });
            }
            if self.last_status.elapsed() > STATUS_PERIOD {
                self.publish_status(plant_state::STARTING, hub.progress(), &hub.coord);
            }
            self.sleep(Duration::from_millis(10));
        }
        hub.coord.start(clock::monotonic_ns());
        // A hot standby joint's modules wait for a restore before their first step: both
        // start cold, in step.
        for j in 0..n {
            if hub.coord.twin_slot(j).is_some() {
                let cold = JointRestore { tick: 0, joint: j as u32, ..Default::default() };
                conductor::Peers::restore(self, ModuleSlot::A, &cold);
                conductor::Peers::restore(self, ModuleSlot::B, &cold);
            }
        }
        self.publish_status(plant_state::READY, hub.progress(), &hub.coord);
        Ok(())
    }
}

/// Realtime: tick k starts at `t0 + k T`; the commands that answered tick k - 1 in time are
/// applied over it (deadline misses otherwise), then tick k's measurements go out.
fn realtime<C: TickCore>(hub: &mut Hub<C>, peers: &mut PlantPeers<'_>) -> Result<(), Shutdown> {
    let spec = peers.spec;
    let ticks = spec.ticks;
    let period_ns = (spec.plant.control_period_s * 1e9).round() as u64;
    let restart_wait = restart_wait(spec);
    // The default timer slack (50 us) would make every tick start that much late.
    clock::minimize_timer_slack();
    let t0 = clock::monotonic_ns() + 20_000_000;
    for k in 0..=ticks {
        let scheduled = t0 + k * period_ns;
        clock::sleep_until_ns(scheduled);
        let started = clock::monotonic_ns();
        peers.latency.record_tick_start(scheduled, started);
        let late_us = started.saturating_sub(scheduled) as f64 / 1e3;
        peers.max_late_us = peers.max_late_us.max(late_us);
        if late_us > period_ns as f64 / 1e3 {
            peers.ticks_late += 1;
            hub.emit(peers, RunEvent::TickLate { late_us })?;
        }
        if k > 0 {
            realtime_step(hub, peers, k - 1)?;
        }
        if peers.latency.interval_ends_at(k) {
            let misses = hub.coord.deadline_misses().sum();
            peers.latency.close_interval(k, misses);
        }
        let stepped = clock::monotonic_ns();
        peers.latency.record_phase(TickPhase::Step, stepped - started);
        if k == ticks {
            break;
        }
        // Every tick: the supervisor's report of a module's death is what swaps a hot
        // standby's roles in realtime, and read every 64 ticks it came up to 64 ms late (a
        // takeover 33.6 ms after the kill, measured, where the twin could not cover). A poll
        // is one subscriber read and a clock read.
        hub.poll(peers)?;
        hub.begin_tick(peers, k, restart_wait)?;
        peers.latency.set_window(hub.coord.disturbing().map(|i| (i, hub.coord.fault_joint(i))));
        hub.publish_measurements(peers, scheduled, spec.timestamps);
        let published = clock::monotonic_ns();
        peers.latency.record_phase(TickPhase::Publish, published - stepped);
        collect_realtime(hub, peers, k, scheduled + period_ns)?;
        peers.latency.record_phase(TickPhase::Collect, clock::monotonic_ns() - published);
    }
    Ok(())
}

/// Realtime: applies over tick `prev` the newest available command of each up joint (a
/// deadline miss unless it answers `prev`), after the realtime watchdog; then steps.
fn realtime_step<C: TickCore>(hub: &mut Hub<C>, peers: &mut PlantPeers<'_>, prev: u64) -> Result<(), Shutdown> {
    let watchdog_ns = peers.spec.watchdog_ms * 1_000_000;
    let watchdog_ticks = ((peers.spec.watchdog_ms as f64 * 1e-3) / peers.spec.plant.control_period_s).ceil() as u64;
    for j in 0..hub.coord.joints() {
        hub.drain(peers, j, prev, false)?;
        hub.coord.twin_watchdog(j, prev, watchdog_ticks);
        let slot = if hub.coord.presence(j) == Presence::Up {
            let picked = hub.coord.pick_realtime(j, prev, clock::monotonic_ns());
            // A late command is validated against its own tick.
            let slot = picked.map_or(Slot::Missing, |c| hub.core.classify_at(j, &c, c.tick));
            if hub.coord.watchdog_realtime(j, clock::monotonic_ns(), watchdog_ns) {
                // A twin that took over serves from the next tick (its newest answer is
                // handed over below); this tick falls back.
                Slot::Down
            } else {
                slot
            }
        } else {
            Slot::Down
        };
        hub.coord.set_realtime_slot(j, slot);
    }
    hub.hand_over(peers, prev, false);
    hub.flush(peers)?;
    hub.step(peers)
}

/// Realtime: receives the answers to tick `k` as they arrive (with the run's wait strategy)
/// until every live joint has answered or the next tick is due at `deadline_ns`, so that
/// each command is stamped when it arrives rather than at the next tick.
fn collect_realtime<C: TickCore>(hub: &mut Hub<C>, peers: &mut PlantPeers<'_>, k: u64, deadline_ns: u64) -> Result<(), Shutdown> {
    // Leave the last 50 us of the period for the wake-up of the next tick.
    let deadline_ns = deadline_ns.saturating_sub(50_000);
    let now = clock::monotonic_ns();
    if now >= deadline_ns {
        return Ok(());
    }
    let mut stopped = false;
    let outcome = peers.wait(Duration::from_nanos(deadline_ns - now), &mut |peers| {
        for j in 0..hub.coord.joints() {
            if hub.coord.realtime_awaits(j, k) && hub.drain(peers, j, k, false).is_err() {
                stopped = true;
                return true;
            }
        }
        hub.coord.realtime_all_received(k) || clock::monotonic_ns() >= deadline_ns
    });
    if stopped || outcome == WaitOutcome::Terminated {
        peers.shutdown = true;
        return Err(Shutdown);
    }
    Ok(())
}

/// How long the lockstep plant waits for the restarted agent of a planned kill.
fn restart_wait(spec: &PlantRunSpec) -> Duration {
    Duration::from_secs_f64(spec.startup_timeout_s.max(5.0))
}

/// Sends a plant event over `mrm/plant/events`, in its wire form.
fn send_event(ports: &PlantPorts, tick: u64, event: &RunEvent) {
    if let Some(sample) = event.to_sample(tick, clock::monotonic_ns()) {
        mipc::send(&ports.events, sample);
    }
}

/// `s` marked failed with `error` (logged).
fn fail(mut s: PlantSummary, error: impl Into<PlantProcessError>) -> PlantSummary {
    let error = error.into().to_string();
    tracing::error!("{error}");
    s.state = PlantState::Failed;
    s.error = Some(error);
    s
}

/// Runs the plant of `spec` to the end. Returns the summary (also written to
/// `plant_summary.json` in the run directory).
pub fn run_plant(spec: &PlantRunSpec) -> PlantSummary {
    let mut summary = PlantSummary { ticks_planned: spec.ticks, ..Default::default() };
    // Real-time scheduling first, so that every later allocation is locked too.
    summary.rt_refused = mrm_protocol::rt::apply(&spec.rt, &spec.rt.plant_cpus);
    for r in &summary.rt_refused {
        tracing::warn!("real-time request refused: {r}");
    }
    if spec.bare_transport {
        return drive(spec, BareCore { tick: 0, n: spec.plant.model.dof() }, summary);
    }
    match PhysicsCore::create(spec, &spec.out_dir) {
        Ok(core) => drive(spec, core, summary),
        Err(e) => fail(summary, e),
    }
}

/// Opens the services and runs the tick loop of `spec.mode` over `core`.
fn drive<C: TickCore>(spec: &PlantRunSpec, core: C, mut summary: PlantSummary) -> PlantSummary {
    let run = match RunIdentity::parse(&spec.run_id) {
        Ok(r) => r,
        Err(e) => return fail(summary, e),
    };
    let node = match mipc::node(&run, "plant") {
        Ok(n) => n,
        Err(e) => return fail(summary, e),
    };
    let n = spec.plant.model.dof();
    let ports = match PlantPorts::create(&node, &run, n, &spec.standby) {
        Ok(p) => p,
        Err(e) => return fail(summary, e),
    };
    let realtime_mode = spec.mode == RunMode::Realtime;
    let mut peers = PlantPeers {
        spec,
        ports,
        shutdown: false,
        last_status: Instant::now() - Duration::from_secs(1),
        max_late_us: 0.0,
        ticks_late: 0,
        latency: LatencyHistograms::new(n, spec.plant.control_period_s, spec.timestamps)
            .with_fault_windows(if realtime_mode { spec.faults.faults.len() } else { 0 })
            .with_intervals(if realtime_mode {
                (spec.latency_interval_s / spec.plant.control_period_s).round().max(0.0) as u64
            } else {
                0
            }),
    };
    let coord =
        Coordinator::new(n, spec.mode, spec.plant.control_period_s, spec.plant.seed, &spec.faults).with_standby(&spec.standby);
    let mut hub = Hub::new(coord, core, spec.warm_restart);
    peers.publish_status(plant_state::STARTING, hub.progress(), &hub.coord);
    if let Err(e) = peers.startup(&mut hub) {
        peers.publish_status(plant_state::FAILED, hub.progress(), &hub.coord);
        let s = fail(summary, e);
        return finish(hub, peers, s);
    }
    let start = Instant::now();
    let cpu_before = mrm_protocol::rt::cpu_times();
    let ran = match spec.mode {
        RunMode::Lockstep => {
            let params = LockstepParams {
                ticks: spec.ticks,
                watchdog: Duration::from_millis(spec.watchdog_ms),
                restart_wait: restart_wait(spec),
                timestamps: spec.timestamps,
            };
            conductor::run_lockstep(&mut hub, &mut peers, &params)
        }
        RunMode::Realtime => realtime(&mut hub, &mut peers),
    };
    summary.wall_s = start.elapsed().as_secs_f64();
    summary.cpu_steal_percent = mrm_protocol::rt::steal_percent(cpu_before, mrm_protocol::rt::cpu_times());
    summary.state = if ran.is_err() { PlantState::Stopped } else { PlantState::Finished };
    finish(hub, peers, summary)
}

fn finish<C: TickCore>(hub: Hub<C>, mut peers: PlantPeers<'_>, mut summary: PlantSummary) -> PlantSummary {
    let spec = peers.spec;
    summary.max_tick_late_us = peers.max_late_us;
    summary.ticks_late = peers.ticks_late;
    let ticks = hub.core.tick();
    let misses: Vec<u64> = hub.coord.deadline_misses().collect();
    peers.latency.close_interval(ticks, misses.iter().sum());
    let lockstep = spec.mode == RunMode::Lockstep;
    let report = peers.latency.report(ReportContext {
        mode: spec.mode,
        wait: spec.wait,
        ticks,
        joint_names: &spec.joint_names,
        deadline_misses: (!lockstep).then_some(misses.as_slice()),
        bare_transport: spec.bare_transport,
        cpu_steal_percent: summary.cpu_steal_percent,
    });
    if let Ok(text) = serde_json::to_string_pretty(&report) {
        let _ = write_atomic(&mrm_protocol::layout::latency(&spec.out_dir), text.as_bytes());
    }
    if spec.timestamps {
        let _ = peers
            .latency
            .write_interval_log(&mrm_protocol::layout::latency_hlog(&spec.out_dir), ticks as f64 * spec.plant.control_period_s);
    }
    let (summary, _) = hub.finish(summary, spec.mode);
    if let Ok(text) = serde_json::to_string_pretty(&summary) {
        let _ = write_atomic(&mrm_protocol::layout::plant_summary(&spec.out_dir), text.as_bytes());
    }
    // Tell the supervisor, then wait (bounded) for its shutdown so that it reads the status.
    let status = PlantStatus {
        tick: summary.ticks,
        state: summary.state.status_code(),
        monotonic_ns: clock::monotonic_ns(),
        ..Default::default()
    };
    let ports = &peers.ports;
    mipc::send(&ports.status, status);
    if !peers.shutdown {
        let deadline = Instant::now() + Duration::from_secs(10);
        'wait: while Instant::now() < deadline && !wait::termination_requested() {
            while let Ok(Some(c)) = ports.control.receive() {
                if c.command == control::SHUTDOWN {
                    break 'wait;
                }
            }
            std::thread::sleep(Duration::from_millis(5));
            mipc::send(&ports.status, status);
        }
    }
    summary
}

/// Writes a file via a temporary and a rename: readers never see it half-written.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// Entry point of `mrm plant` / `plant-sim`.
pub fn main_with_spec(spec_path: &Path) -> ExitCode {
    wait::install_termination_handler();
    let text = match std::fs::read_to_string(spec_path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {}: cannot read plant spec: {e}", spec_path.display());
            return ExitCode::from(2);
        }
    };
    let spec: PlantRunSpec = match serde_json::from_str(&text) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {}: invalid plant spec: {e}", spec_path.display());
            return ExitCode::from(2);
        }
    };
    let _span = tracing::info_span!("plant", run = %spec.run_id, joints = spec.joint_names.len()).entered();
    tracing::info!(mode = ?spec.mode, ticks = spec.ticks, "plant starting");
    let summary = run_plant(&spec);
    tracing::info!(state = ?summary.state, ticks = summary.ticks, "plant finished");
    match summary.state {
        PlantState::Finished | PlantState::Stopped => ExitCode::SUCCESS,
        PlantState::Failed => {
            eprintln!("error: plant: {}", summary.error.unwrap_or_default());
            ExitCode::from(1)
        }
    }
}
