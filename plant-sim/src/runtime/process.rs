//! The plant process: a thin shell that drives the [coordination core](super::coordination)
//! and the tick core (`runtime::tick_core`, private) over the run's iceoryx2 services.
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

use mrm_protocol::ipc as mipc;
use mrm_protocol::names::RunIdentity;
use mrm_protocol::wait::{self, WaitOutcome};
use mrm_protocol::{
    COMMAND_READY, JointRestore, PlantEvent, PlantStatus, RESTORE_WARM, RunMode, clock, control, event_kind, plant_state,
};

use super::PlantRunSpec;
use super::coordination::{Arrival, Coordinator, Presence, RestoreDue};
use super::engine::{Slot, TickEngine};
use super::latency::{LatencyHistograms, ReportContext, TickPhase};
pub use super::plant_summary::{PlantCollateral, PlantState, PlantSummary};
use super::ports::{Ports, create_ports};
pub use super::process_error::PlantProcessError;
use super::recorder::Recorder;
use super::tick_core::{BareCore, PhysicsCore, TickCore};

/// How often the shell looks at the control service and publishes its status (lockstep: in
/// ticks; both: at most one status per `STATUS_PERIOD`).
const CONTROL_EVERY_TICKS: u64 = 64;
const STATUS_PERIOD: Duration = Duration::from_millis(50);

struct Runner<'a, C: TickCore> {
    spec: &'a PlantRunSpec,
    ports: Ports,
    core: C,
    coord: Coordinator,
    shutdown: bool,
    last_status: Instant,
    max_late_us: f64,
    ticks_late: u64,
    latency: LatencyHistograms,
}

impl<C: TickCore> Runner<'_, C> {
    fn event(&self, kind: u32, joint: i32, value: f64) {
        mipc::send(
            &self.ports.events,
            PlantEvent { tick: self.core.tick(), monotonic_ns: clock::monotonic_ns(), kind, joint, value },
        );
    }

    /// Sends the coordinator's notices as plant events, in order.
    fn flush(&mut self) {
        let tick = self.core.tick();
        for n in self.coord.drain_notices() {
            if n.kind == event_kind::JOINT_DOWN {
                tracing::warn!(joint = n.joint, silent_ms = n.value, "agent declared down");
            }
            mipc::send(
                &self.ports.events,
                PlantEvent { tick, monotonic_ns: clock::monotonic_ns(), kind: n.kind, joint: n.joint, value: n.value },
            );
        }
    }

    fn publish_status(&mut self, state: u32) {
        let counters = self.core.counters();
        let tick = self.core.tick();
        mipc::send(
            &self.ports.status,
            PlantStatus {
                tick,
                sim_time_s: tick as f64 * self.spec.plant.control_period_s,
                state,
                joints_up: self.coord.joints_up_mask(),
                monotonic_ns: clock::monotonic_ns(),
                deadline_misses: self.coord.deadline_misses().sum(),
                fallback_ticks: counters.iter().map(|c| c.fallback_ticks).sum(),
            },
        );
        self.last_status = Instant::now();
    }

    fn check_control(&mut self) {
        while let Ok(Some(c)) = self.ports.control.receive() {
            let c = *c.payload();
            match c.command {
                control::SHUTDOWN if c.joint < 0 => self.shutdown = true,
                control::JOINT_DIED if c.joint >= 0 && (c.joint as usize) < self.coord.joints() => {
                    self.coord.agent_died(c.joint as usize);
                }
                _ => {}
            }
        }
        self.flush();
        if wait::termination_requested() {
            self.shutdown = true;
        }
    }

    /// Reads the control service and publishes a status if one is due. Returns whether the
    /// run must stop.
    fn poll_control(&mut self) -> bool {
        self.check_control();
        if self.shutdown {
            return true;
        }
        if self.last_status.elapsed() > STATUS_PERIOD {
            self.publish_status(plant_state::RUNNING);
        }
        false
    }

    /// Sleeps on the plant's wake listener (returns early when an agent notifies).
    fn nap(&self, d: Duration) {
        match &self.ports.plant_wake {
            Some(l) => {
                let _ = l.timed_wait(|_| {}, d);
            }
            None => std::thread::sleep(d),
        }
    }

    /// The planned faults of tick `k`, then the restores due.
    fn begin_tick(&mut self, k: u64) {
        self.coord.begin_tick(k, clock::monotonic_ns());
        self.flush();
        self.serve_restores(k);
    }

    fn send_restore(&mut self, j: usize) {
        let mut r = JointRestore { tick: self.core.tick(), joint: j as u32, ..Default::default() };
        if self.spec.warm_restart
            && let Some(c) = self.core.last_good(j)
        {
            r.flags = RESTORE_WARM;
            r.checkpoint = c.checkpoint;
            r.checkpoint_tick = c.tick;
        }
        mipc::send(&self.ports.restores[j], r);
        self.coord.restored(j, r.flags & RESTORE_WARM != 0, clock::monotonic_ns());
        self.flush();
    }

    /// Restarted agents: unplanned ones as soon as they report ready; planned kills (lockstep)
    /// exactly at their resume tick, waiting for the agent if it is not up yet.
    fn serve_restores(&mut self, k: u64) {
        for j in 0..self.coord.joints() {
            match self.coord.restore_due(j, k) {
                RestoreDue::No => {}
                RestoreDue::Now => self.send_restore(j),
                RestoreDue::AwaitAgent => {
                    let ready = self.await_restarted_agent(j, k);
                    if self.shutdown {
                        return;
                    }
                    if ready {
                        self.send_restore(j);
                    } else {
                        // The supervisor did not restart it (policy or failure): stay down.
                        self.coord.restart_missed(j);
                    }
                }
            }
        }
    }

    /// Waits (bounded) for the READY of joint `j`'s restarted agent. Returns whether it came.
    fn await_restarted_agent(&mut self, j: usize, k: u64) -> bool {
        self.event(event_kind::AWAITING_RESTART, j as i32, 0.0);
        self.publish_status(plant_state::RUNNING);
        let deadline = Instant::now() + Duration::from_secs_f64(self.spec.startup_timeout_s.max(5.0));
        while !self.coord.is_ready(j) && Instant::now() < deadline {
            self.drain(j, k, true);
            self.check_control();
            if self.shutdown {
                return false;
            }
            self.nap(Duration::from_millis(10));
        }
        self.coord.is_ready(j)
    }

    fn timestamp(&self) -> u64 {
        if self.spec.timestamps { clock::monotonic_ns() } else { 0 }
    }

    fn publish_measurements(&mut self, scheduled_ns: u64) {
        for j in 0..self.coord.joints() {
            if !self.coord.receives_measurements(j) {
                continue;
            }
            let m = self.core.measurement(j, self.timestamp(), scheduled_ns);
            mipc::send(&self.ports.measurements[j], m);
            let _ = self.ports.agent_wake[j].notify();
        }
    }

    fn startup(&mut self) -> Result<(), PlantProcessError> {
        let n = self.coord.joints();
        let deadline = Instant::now() + Duration::from_secs_f64(self.spec.startup_timeout_s);
        loop {
            for j in 0..n {
                while let Ok(Some(s)) = self.ports.commands[j].receive() {
                    if s.flags & COMMAND_READY != 0 {
                        self.coord.ready_at_startup(j);
                    }
                }
            }
            if self.coord.all_ready() {
                break;
            }
            self.check_control();
            if self.shutdown {
                return Err(PlantProcessError::ShutdownDuringStartup);
            }
            if Instant::now() > deadline {
                let missing =
                    (0..n).filter(|j| !self.coord.is_ready(*j)).map(|j| (j, self.spec.joint_names[j].clone())).collect();
                return Err(PlantProcessError::AgentsNotReady { missing, after_s: self.spec.startup_timeout_s });
            }
            if self.last_status.elapsed() > STATUS_PERIOD {
                self.publish_status(plant_state::STARTING);
            }
            self.nap(Duration::from_millis(10));
        }
        self.coord.start(clock::monotonic_ns());
        self.publish_status(plant_state::READY);
        Ok(())
    }

    /// Drains joint j's command queue. Lockstep: the first answer after the measurement is the
    /// answer for tick `tick`. Realtime: every command goes through the drop/delay shims into
    /// the delay line; [`Coordinator::pick_realtime`] chooses.
    fn drain(&mut self, j: usize, tick: u64, lockstep: bool) {
        while let Ok(Some(sample)) = self.ports.commands[j].receive() {
            let cmd = *sample.payload();
            let seen_ns = clock::monotonic_ns();
            if self.coord.arrival(j, &cmd, tick, seen_ns) != Arrival::Accepted {
                continue;
            }
            let stamp_ns = if lockstep && !self.spec.timestamps { 0 } else { seen_ns };
            self.latency.record_command(j, &cmd, stamp_ns);
            if !lockstep {
                self.coord.offer_realtime(j, cmd, seen_ns);
            } else if self.coord.awaits_answer(j) {
                let slot = self.core.classify(j, &cmd);
                self.coord.answer_lockstep(j, tick, slot);
            }
        }
        self.flush();
    }

    /// Steps the tick core with the coordinator's slots; engine events go to the log.
    fn step(&mut self) {
        let events = &self.ports.events;
        self.core.step(self.coord.slots(), |e| {
            mipc::send(
                events,
                PlantEvent { tick: e.tick, monotonic_ns: clock::monotonic_ns(), kind: e.kind, joint: e.joint, value: e.value },
            );
        });
    }

    fn lockstep(&mut self) {
        while self.core.tick() < self.spec.ticks {
            let k = self.core.tick();
            if k.is_multiple_of(CONTROL_EVERY_TICKS) && self.poll_control() {
                return;
            }
            self.begin_tick(k);
            if self.shutdown {
                return;
            }
            self.coord.begin_lockstep_tick();
            let tick_start = self.timestamp();
            self.publish_measurements(tick_start);
            if !self.await_answers(k) {
                return;
            }
            self.step();
        }
    }

    /// Lockstep: waits until every up joint has answered tick `k`, or the watchdog declares the
    /// silent ones down. Returns false when the run must stop.
    fn await_answers(&mut self, k: u64) -> bool {
        let watchdog = Duration::from_millis(self.spec.watchdog_ms);
        let spin = Duration::from_micros(self.spec.spin_us);
        let started = Instant::now();
        loop {
            // The listener is taken out of `self` for the wait, so that the poll closure can
            // borrow the rest of `self` mutably.
            let listener = self.ports.plant_wake.take().expect("plant wake listener");
            let outcome = wait::wait_until(self.spec.wait, spin, &listener, STATUS_PERIOD, || {
                for j in 0..self.coord.joints() {
                    if self.coord.needs_reading(j) {
                        self.drain(j, k, true);
                    }
                }
                self.coord.all_answered()
            });
            self.ports.plant_wake = Some(listener);
            match outcome {
                WaitOutcome::Ready => return true,
                WaitOutcome::Terminated => {
                    self.shutdown = true;
                    return false;
                }
                WaitOutcome::Timeout => {
                    if self.poll_control() {
                        return false;
                    }
                    if started.elapsed() >= watchdog {
                        self.coord.watchdog_lockstep(started.elapsed().as_secs_f64() * 1e3);
                        self.flush();
                        return true;
                    }
                }
            }
        }
    }

    fn realtime(&mut self) {
        let ticks = self.spec.ticks;
        let period_ns = (self.spec.plant.control_period_s * 1e9).round() as u64;
        // The default timer slack (50 us) would make every tick start that much late.
        clock::minimize_timer_slack();
        let t0 = clock::monotonic_ns() + 20_000_000;
        for k in 0..=ticks {
            let scheduled = t0 + k * period_ns;
            clock::sleep_until_ns(scheduled);
            let started = clock::monotonic_ns();
            self.latency.record_tick_start(scheduled, started);
            let late_us = started.saturating_sub(scheduled) as f64 / 1e3;
            self.max_late_us = self.max_late_us.max(late_us);
            if late_us > period_ns as f64 / 1e3 {
                self.ticks_late += 1;
                self.event(event_kind::TICK_LATE, -1, late_us);
            }
            if k > 0 {
                self.realtime_step(k - 1);
            }
            if self.latency.interval_ends_at(k) {
                let misses = self.coord.deadline_misses().sum();
                self.latency.close_interval(k, misses);
            }
            let stepped = clock::monotonic_ns();
            self.latency.record_phase(TickPhase::Step, stepped - started);
            if k == ticks {
                break;
            }
            if k.is_multiple_of(CONTROL_EVERY_TICKS) && self.poll_control() {
                return;
            }
            self.begin_tick(k);
            self.latency.set_window(self.coord.disturbing().map(|i| (i, self.coord.fault_joint(i))));
            self.publish_measurements(scheduled);
            let published = clock::monotonic_ns();
            self.latency.record_phase(TickPhase::Publish, published - stepped);
            if self.collect_realtime(k, scheduled + period_ns) {
                self.shutdown = true;
                return;
            }
            self.latency.record_phase(TickPhase::Collect, clock::monotonic_ns() - published);
        }
    }

    /// Realtime: applies over tick `prev` the newest available command of each up joint (a
    /// deadline miss unless it answers `prev`), after the realtime watchdog; then steps.
    fn realtime_step(&mut self, prev: u64) {
        let watchdog_ns = self.spec.watchdog_ms * 1_000_000;
        for j in 0..self.coord.joints() {
            self.drain(j, prev, false);
            let slot = if self.coord.presence(j) == Presence::Up {
                let picked = self.coord.pick_realtime(j, prev, clock::monotonic_ns());
                // A late command is validated against its own tick.
                let slot = picked.map_or(Slot::Missing, |c| self.core.classify_at(j, &c, c.tick));
                if self.coord.watchdog_realtime(j, clock::monotonic_ns(), watchdog_ns) { Slot::Down } else { slot }
            } else {
                Slot::Down
            };
            self.coord.set_realtime_slot(j, slot);
        }
        self.flush();
        self.step();
    }

    /// Realtime: receives the answers to tick `k` as they arrive (with the run's wait strategy)
    /// until every live joint has answered or the next tick is due at `deadline_ns`, so that
    /// each command is stamped when it arrives rather than at the next tick. Returns true on
    /// termination.
    fn collect_realtime(&mut self, k: u64, deadline_ns: u64) -> bool {
        let spin = Duration::from_micros(self.spec.spin_us);
        // Leave the last 50 us of the period for the wake-up of the next tick.
        let deadline_ns = deadline_ns.saturating_sub(50_000);
        let now = clock::monotonic_ns();
        if now >= deadline_ns {
            return false;
        }
        let listener = self.ports.plant_wake.take().expect("plant wake listener");
        let outcome = wait::wait_until(self.spec.wait, spin, &listener, Duration::from_nanos(deadline_ns - now), || {
            for j in 0..self.coord.joints() {
                if self.coord.realtime_awaits(j, k) {
                    self.drain(j, k, false);
                }
            }
            self.coord.realtime_all_received(k) || clock::monotonic_ns() >= deadline_ns
        });
        self.ports.plant_wake = Some(listener);
        outcome == WaitOutcome::Terminated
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
    let n = spec.plant.model.dof();
    if spec.bare_transport {
        return drive(spec, BareCore { tick: 0, n }, summary);
    }
    let engine = match TickEngine::new(&spec.plant, &spec.references, spec.fallback, spec.reject_above_limit_factor) {
        Ok(e) => e,
        Err(e) => return fail(summary, e),
    };
    let header = mrm_protocol::record::log_header(&spec.joint_names, spec.plant.control_period_s);
    let recorder = match Recorder::spawn(&spec.out_dir, &header, n, &spec.record) {
        Ok(r) => r,
        Err(source) => return fail(summary, PlantProcessError::RunLog { dir: spec.out_dir.display().to_string(), source }),
    };
    drive(spec, PhysicsCore { engine: Box::new(engine), recorder }, summary)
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
    let ports = match create_ports(&node, &run, n) {
        Ok(p) => p,
        Err(e) => return fail(summary, e),
    };
    let mut runner = Runner {
        spec,
        ports,
        core,
        coord: Coordinator::new(n, spec.mode, spec.plant.control_period_s, spec.plant.seed, &spec.faults),
        shutdown: false,
        last_status: Instant::now() - Duration::from_secs(1),
        max_late_us: 0.0,
        ticks_late: 0,
        latency: LatencyHistograms::new(n, spec.plant.control_period_s, spec.timestamps)
            .with_fault_windows(if spec.mode == RunMode::Realtime { spec.faults.faults.len() } else { 0 })
            .with_intervals(if spec.mode == RunMode::Realtime {
                (spec.latency_interval_s / spec.plant.control_period_s).round().max(0.0) as u64
            } else {
                0
            }),
    };
    runner.publish_status(plant_state::STARTING);
    if let Err(e) = runner.startup() {
        runner.publish_status(plant_state::FAILED);
        let s = fail(summary, e);
        return finish(runner, s);
    }
    let start = Instant::now();
    let cpu_before = mrm_protocol::rt::cpu_times();
    match spec.mode {
        RunMode::Lockstep => runner.lockstep(),
        RunMode::Realtime => runner.realtime(),
    }
    summary.wall_s = start.elapsed().as_secs_f64();
    summary.cpu_steal_percent = mrm_protocol::rt::steal_percent(cpu_before, mrm_protocol::rt::cpu_times());
    summary.state = if runner.shutdown { PlantState::Stopped } else { PlantState::Finished };
    finish(runner, summary)
}

fn finish<C: TickCore>(mut runner: Runner<'_, C>, mut summary: PlantSummary) -> PlantSummary {
    summary.ticks = runner.core.tick();
    summary.joints = runner.core.counters();
    summary.physics = runner.core.physics_cost();
    summary.deadline_misses = runner.coord.deadline_misses().collect();
    if runner.spec.mode == RunMode::Realtime && !runner.spec.faults.faults.is_empty() {
        let (windows, outside) = runner.coord.miss_ledgers();
        summary.collateral = Some(PlantCollateral { outside_faults: outside.clone(), fault_windows: windows.to_vec() });
    }
    summary.deterministic = runner.coord.deterministic();
    summary.max_tick_late_us = runner.max_late_us;
    summary.ticks_late = runner.ticks_late;
    let misses = summary.deadline_misses.iter().sum();
    runner.latency.close_interval(summary.ticks, misses);
    let spec = runner.spec;
    let lockstep = spec.mode == RunMode::Lockstep;
    let report = runner.latency.report(ReportContext {
        mode: if lockstep { "lockstep" } else { "realtime" },
        wait: wait_name(spec.wait),
        ticks: summary.ticks,
        joint_names: &spec.joint_names,
        deadline_misses: (!lockstep).then_some(summary.deadline_misses.as_slice()),
        bare_transport: spec.bare_transport,
        cpu_steal_percent: summary.cpu_steal_percent,
    });
    if let Ok(text) = serde_json::to_string_pretty(&report) {
        let _ = write_atomic(&mrm_protocol::layout::latency(&spec.out_dir), text.as_bytes());
    }
    if spec.timestamps {
        let _ = runner.latency.write_interval_log(
            &mrm_protocol::layout::latency_hlog(&spec.out_dir),
            summary.ticks as f64 * spec.plant.control_period_s,
        );
    }
    let Runner { core, ports, shutdown, .. } = runner;
    match core.finish() {
        Ok(records) => summary.records = records,
        Err(e) => {
            summary.state = PlantState::Failed;
            summary.log_storage_full = e.kind() == std::io::ErrorKind::StorageFull;
            summary.error = Some(format!("run log: {e}"));
        }
    }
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
    mipc::send(&ports.status, status);
    if !shutdown {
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

/// The config name of a wait strategy.
pub fn wait_name(w: wait::WaitStrategy) -> &'static str {
    match w {
        wait::WaitStrategy::Block => "block",
        wait::WaitStrategy::Yield => "yield",
        wait::WaitStrategy::SpinThenBlock => "spin_then_block",
    }
}
