//! The plant process: owns the physics, the simulated clock, every service of the run, and the
//! run log.
//!
//! - **lockstep**: tick k = publish every joint's measurement, wait until every live agent has
//!   answered, step. A joint silent for `watchdog_ms` is declared down (fallback applies, the run
//!   is marked non-deterministic) and served again when its agent reports ready.
//! - **realtime**: tick k starts at the absolute instant `t0 + k T`; the plant applies the
//!   newest command for tick k that arrived before `t0 + (k+1) T`, else the fallback (a
//!   deadline miss, counted per joint).

use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use mrm_protocol::ipc::{self as mipc, IpcError, PubSubQos};
use mrm_protocol::names::RunIdentity;
use mrm_protocol::wait::{self, WaitOutcome};
use mrm_protocol::{
    COMMAND_READY, JointCommand, JointMeasurement, JointRestore, PlantEvent, PlantStatus, RESTORE_WARM, RunControl, RunMode,
    clock, control, event_kind, plant_state,
};
use serde::Serialize;

use super::PlantRunSpec;
use super::engine::{JointCounters, Slot, TickEngine};
use super::recorder::Recorder;

/// What the plant reports at the end of a run (`plant_summary.json`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct PlantSummary {
    /// Final state (`finished`, `stopped`, `failed`).
    pub state: String,
    /// Why it failed, if it did.
    pub error: Option<String>,
    /// Ticks completed.
    pub ticks: u64,
    /// Ticks planned.
    pub ticks_planned: u64,
    /// Wall time of the tick loop, s.
    pub wall_s: f64,
    /// Whether nothing unplanned happened (no watchdog trip, no unexpected restart).
    pub deterministic: bool,
    /// Per joint counters.
    pub joints: Vec<JointCounters>,
    /// Per joint deadline misses (realtime) .
    pub deadline_misses: Vec<u64>,
    /// Realtime: largest lateness of a tick start, us.
    pub max_tick_late_us: f64,
    /// Realtime: ticks that started more than a period late.
    pub ticks_late: u64,
    /// Records written to the log.
    pub records: u64,
}

struct Ports {
    measurements: Vec<Publisher<ipc::Service, JointMeasurement, ()>>,
    commands: Vec<Subscriber<ipc::Service, JointCommand, ()>>,
    restores: Vec<Publisher<ipc::Service, JointRestore, ()>>,
    agent_wake: Vec<Notifier<ipc::Service>>,
    plant_wake: Listener<ipc::Service>,
    status: Publisher<ipc::Service, PlantStatus, ()>,
    events: Publisher<ipc::Service, PlantEvent, ()>,
    control: Subscriber<ipc::Service, RunControl, ()>,
    // Keep the services alive for the whole run.
    _services: Vec<Box<dyn std::any::Any>>,
}

fn create_ports(node: &iceoryx2::node::Node<ipc::Service>, run: &RunIdentity, n: usize) -> Result<Ports, IpcError> {
    let mut services: Vec<Box<dyn std::any::Any>> = Vec::new();
    let mut measurements = Vec::new();
    let mut commands = Vec::new();
    let mut restores = Vec::new();
    let mut agent_wake = Vec::new();
    for j in 0..n {
        let m = RunIdentity::measurement_service(j);
        let s = mipc::create_pubsub::<JointMeasurement>(
            node,
            run,
            &m,
            PubSubQos { max_publishers: 1, max_subscribers: 4, buffer: 4, history: 0 },
        )?;
        measurements.push(mipc::publisher(&s, &m)?);
        services.push(Box::new(s));
        let c = RunIdentity::command_service(j);
        let s = mipc::create_pubsub::<JointCommand>(
            node,
            run,
            &c,
            PubSubQos { max_publishers: 1, max_subscribers: 2, buffer: 16, history: 0 },
        )?;
        commands.push(mipc::subscriber(&s, &c)?);
        services.push(Box::new(s));
        let r = RunIdentity::restore_service(j);
        let s = mipc::create_pubsub::<JointRestore>(
            node,
            run,
            &r,
            PubSubQos { max_publishers: 1, max_subscribers: 2, buffer: 2, history: 0 },
        )?;
        restores.push(mipc::publisher(&s, &r)?);
        services.push(Box::new(s));
        let w = RunIdentity::agent_wake_service(j);
        let s = mipc::create_event(node, run, &w, 2, 2)?;
        agent_wake.push(mipc::notifier(&s, &w)?);
        services.push(Box::new(s));
    }
    let s = mipc::create_event(node, run, RunIdentity::PLANT_WAKE_SERVICE, n + 2, 2)?;
    let plant_wake = mipc::listener(&s, RunIdentity::PLANT_WAKE_SERVICE)?;
    services.push(Box::new(s));
    let s = mipc::create_pubsub::<PlantStatus>(
        node,
        run,
        RunIdentity::STATUS_SERVICE,
        PubSubQos { max_publishers: 1, max_subscribers: 4, buffer: 16, history: 1 },
    )?;
    let status = mipc::publisher(&s, RunIdentity::STATUS_SERVICE)?;
    services.push(Box::new(s));
    let s = mipc::create_pubsub::<PlantEvent>(
        node,
        run,
        RunIdentity::EVENTS_SERVICE,
        PubSubQos { max_publishers: 1, max_subscribers: 2, buffer: 4096, history: 0 },
    )?;
    let events = mipc::publisher(&s, RunIdentity::EVENTS_SERVICE)?;
    services.push(Box::new(s));
    let s = mipc::create_pubsub::<RunControl>(
        node,
        run,
        RunIdentity::CONTROL_SERVICE,
        PubSubQos { max_publishers: 1, max_subscribers: n + 4, buffer: 8, history: 0 },
    )?;
    let control = mipc::subscriber(&s, RunIdentity::CONTROL_SERVICE)?;
    services.push(Box::new(s));
    Ok(Ports { measurements, commands, restores, agent_wake, plant_wake, status, events, control, _services: services })
}

/// The physics engine with its recorder, or the bare transport (no physics, no log).
enum Core {
    Physics { engine: Box<TickEngine>, recorder: Recorder },
    Bare { tick: u64, n: usize },
}

impl Core {
    fn tick(&self) -> u64 {
        match self {
            Core::Physics { engine, .. } => engine.tick(),
            Core::Bare { tick, .. } => *tick,
        }
    }
    fn measurement(&self, j: usize, publish_ns: u64, scheduled_ns: u64) -> JointMeasurement {
        match self {
            Core::Physics { engine, .. } => engine.measurement(j, publish_ns, scheduled_ns),
            Core::Bare { tick, .. } => JointMeasurement {
                tick: *tick,
                joint: j as u32,
                plant_publish_ns: publish_ns,
                tick_scheduled_ns: scheduled_ns,
                ..Default::default()
            },
        }
    }
    fn classify(&self, j: usize, cmd: &JointCommand) -> Slot {
        match self {
            Core::Physics { engine, .. } => match engine.validate(j, cmd) {
                Ok(()) => Slot::Command(*cmd),
                Err(r) => Slot::Rejected(r),
            },
            Core::Bare { tick, .. } => {
                if cmd.tick == *tick && cmd.joint as usize == j {
                    Slot::Command(*cmd)
                } else {
                    Slot::Rejected(super::engine::RejectReason::WrongTick(cmd.tick))
                }
            }
        }
    }
    fn last_good(&self, j: usize) -> Option<JointCommand> {
        match self {
            Core::Physics { engine, .. } => engine.last_good_command(j).copied(),
            Core::Bare { .. } => None,
        }
    }
    fn step(&mut self, slots: &[Slot], events: &Publisher<ipc::Service, PlantEvent, ()>) {
        match self {
            Core::Physics { engine, recorder } => {
                let rec = engine.step(slots);
                recorder.record(rec);
                let now = clock::monotonic_ns();
                for e in engine.drain_events() {
                    mipc::send(
                        events,
                        PlantEvent { tick: e.tick, monotonic_ns: now, kind: e.kind, joint: e.joint, value: e.value },
                    );
                }
            }
            Core::Bare { tick, .. } => *tick += 1,
        }
    }
    fn counters(&self) -> Vec<JointCounters> {
        match self {
            Core::Physics { engine, .. } => engine.counters().to_vec(),
            Core::Bare { n, .. } => vec![JointCounters::default(); *n],
        }
    }
}

/// Per-joint bookkeeping of the tick loop.
struct Joints {
    up: Vec<bool>,
    need_restore: Vec<bool>,
    last_seen: Vec<Instant>,
    slots: Vec<Slot>,
    got: Vec<bool>,
    /// Nothing unplanned happened so far.
    deterministic: bool,
}

impl Joints {
    /// Drains joint j's command queue; in lockstep the first answer after the measurement is the
    /// answer for this tick; in realtime the newest for `tick` wins.
    fn drain(&mut self, j: usize, commands: &Subscriber<ipc::Service, JointCommand, ()>, core: &Core, tick: u64, lockstep: bool) {
        while let Ok(Some(sample)) = commands.receive() {
            let cmd = *sample.payload();
            self.last_seen[j] = Instant::now();
            if cmd.flags & COMMAND_READY != 0 {
                // A (re)started agent: it has not seen this tick's measurement.
                if self.up[j] {
                    self.deterministic = false;
                }
                self.need_restore[j] = true;
                self.up[j] = false;
                continue;
            }
            if !self.up[j] {
                continue;
            }
            if lockstep {
                if !self.got[j] {
                    self.slots[j] = core.classify(j, &cmd);
                    self.got[j] = true;
                }
            } else if cmd.tick == tick {
                self.slots[j] = core.classify(j, &cmd);
                self.got[j] = true;
            }
        }
    }
}

struct Runner<'a> {
    spec: &'a PlantRunSpec,
    ports: Ports,
    core: Core,
    n: usize,
    joints: Joints,
    deadline_misses: Vec<u64>,
    shutdown: bool,
    last_status: Instant,
    max_late_us: f64,
    ticks_late: u64,
}

impl Runner<'_> {
    fn event(&self, kind: u32, joint: i32, value: f64) {
        mipc::send(
            &self.ports.events,
            PlantEvent { tick: self.core.tick(), monotonic_ns: clock::monotonic_ns(), kind, joint, value },
        );
    }

    fn publish_status(&mut self, state: u32) {
        let mut joints_up = 0u32;
        for (j, up) in self.joints.up.iter().enumerate() {
            if *up && j < 32 {
                joints_up |= 1 << j;
            }
        }
        let counters = self.core.counters();
        let tick = self.core.tick();
        mipc::send(
            &self.ports.status,
            PlantStatus {
                tick,
                sim_time_s: tick as f64 * self.spec.plant.control_period_s,
                state,
                joints_up,
                monotonic_ns: clock::monotonic_ns(),
                deadline_misses: self.deadline_misses.iter().sum(),
                fallback_ticks: counters.iter().map(|c| c.fallback_ticks).sum(),
            },
        );
        self.last_status = Instant::now();
    }

    fn check_control(&mut self) {
        while let Ok(Some(c)) = self.ports.control.receive() {
            if c.command == control::SHUTDOWN && c.joint < 0 {
                self.shutdown = true;
            }
        }
        if wait::termination_requested() {
            self.shutdown = true;
        }
    }

    /// Serves restores to agents that (re)joined, before their first measurement.
    fn serve_restores(&mut self) {
        for j in 0..self.n {
            if !self.joints.need_restore[j] {
                continue;
            }
            self.joints.need_restore[j] = false;
            let mut r = JointRestore { tick: self.core.tick(), joint: j as u32, ..Default::default() };
            if self.spec.warm_restart
                && let Some(c) = self.core.last_good(j)
            {
                r.flags = RESTORE_WARM;
                r.checkpoint = c.checkpoint;
            }
            mipc::send(&self.ports.restores[j], r);
            self.joints.up[j] = true;
            self.joints.last_seen[j] = Instant::now();
            self.event(event_kind::JOINT_UP, j as i32, if r.flags & RESTORE_WARM != 0 { 1.0 } else { 0.0 });
        }
    }

    fn publish_measurements(&mut self, scheduled_ns: u64) {
        for j in 0..self.n {
            let m = self.core.measurement(j, clock::monotonic_ns(), scheduled_ns);
            mipc::send(&self.ports.measurements[j], m);
            if self.joints.up[j] {
                let _ = self.ports.agent_wake[j].notify();
            }
        }
    }

    fn startup(&mut self) -> Result<(), String> {
        let deadline = Instant::now() + Duration::from_secs_f64(self.spec.startup_timeout_s);
        let mut ready = vec![false; self.n];
        loop {
            for j in 0..self.n {
                while let Ok(Some(s)) = self.ports.commands[j].receive() {
                    if s.flags & COMMAND_READY != 0 {
                        ready[j] = true;
                    }
                }
            }
            if ready.iter().all(|r| *r) {
                break;
            }
            self.check_control();
            if self.shutdown {
                return Err("shutdown requested during start-up".into());
            }
            if Instant::now() > deadline {
                let missing: Vec<String> =
                    (0..self.n).filter(|j| !ready[*j]).map(|j| format!("{} ({})", j, self.spec.joint_names[j])).collect();
                return Err(format!(
                    "agents of joints {} did not report ready within {} s",
                    missing.join(", "),
                    self.spec.startup_timeout_s
                ));
            }
            if self.last_status.elapsed() > Duration::from_millis(50) {
                self.publish_status(plant_state::STARTING);
            }
            let _ = self.ports.plant_wake.timed_wait(|_| {}, Duration::from_millis(10));
        }
        for j in 0..self.n {
            self.joints.up[j] = true;
            self.joints.last_seen[j] = Instant::now();
        }
        self.publish_status(plant_state::READY);
        Ok(())
    }

    fn lockstep(&mut self) {
        let ticks = self.spec.ticks;
        let watchdog = Duration::from_millis(self.spec.watchdog_ms);
        let spin = Duration::from_micros(self.spec.spin_us);
        while self.core.tick() < ticks {
            let k = self.core.tick();
            if k.is_multiple_of(64) {
                self.check_control();
                if self.shutdown {
                    return;
                }
                if self.last_status.elapsed() > Duration::from_millis(50) {
                    self.publish_status(plant_state::RUNNING);
                }
            }
            self.serve_restores();
            for j in 0..self.n {
                self.joints.slots[j] = Slot::Down;
                self.joints.got[j] = !self.joints.up[j];
            }
            self.publish_measurements(clock::monotonic_ns());
            let started = Instant::now();
            loop {
                let (joints, commands, core, n) = (&mut self.joints, &self.ports.commands, &self.core, self.n);
                let outcome = wait::wait_until(self.spec.wait, spin, &self.ports.plant_wake, Duration::from_millis(50), || {
                    for j in 0..n {
                        if !joints.got[j] || joints.need_restore[j] {
                            joints.drain(j, &commands[j], core, k, true);
                        }
                    }
                    (0..n).all(|j| joints.got[j] || !joints.up[j])
                });
                match outcome {
                    WaitOutcome::Ready => break,
                    WaitOutcome::Terminated => {
                        self.shutdown = true;
                        return;
                    }
                    WaitOutcome::Timeout => {
                        self.check_control();
                        if self.shutdown {
                            return;
                        }
                        if started.elapsed() >= watchdog {
                            for j in 0..self.n {
                                if self.joints.up[j] && !self.joints.got[j] {
                                    self.joints.up[j] = false;
                                    self.joints.deterministic = false;
                                    self.event(event_kind::JOINT_DOWN, j as i32, started.elapsed().as_secs_f64() * 1e3);
                                    tracing::warn!(joint = j, "agent silent for {:?}: declared down", started.elapsed());
                                }
                            }
                            break;
                        }
                    }
                }
            }
            for j in 0..self.n {
                if !self.joints.up[j] && !self.joints.got[j] {
                    self.joints.slots[j] = Slot::Down;
                }
            }
            self.core.step(&self.joints.slots, &self.ports.events);
        }
    }

    fn realtime(&mut self) {
        let ticks = self.spec.ticks;
        let period_ns = (self.spec.plant.control_period_s * 1e9).round() as u64;
        let watchdog = Duration::from_millis(self.spec.watchdog_ms);
        let t0 = clock::monotonic_ns() + 20_000_000;
        for k in 0..=ticks {
            let scheduled = t0 + k * period_ns;
            clock::sleep_until_ns(scheduled);
            let late_us = (clock::monotonic_ns().saturating_sub(scheduled)) as f64 / 1e3;
            self.max_late_us = self.max_late_us.max(late_us);
            if late_us > period_ns as f64 / 1e3 {
                self.ticks_late += 1;
                self.event(event_kind::TICK_LATE, -1, late_us);
            }
            if k > 0 {
                let prev = k - 1;
                for j in 0..self.n {
                    self.joints.slots[j] = if self.joints.up[j] { Slot::Missing } else { Slot::Down };
                    self.joints.got[j] = false;
                    self.joints.drain(j, &self.ports.commands[j], &self.core, prev, false);
                    if self.joints.up[j] && !self.joints.got[j] {
                        self.deadline_misses[j] += 1;
                        if self.joints.last_seen[j].elapsed() > watchdog {
                            self.joints.up[j] = false;
                            self.joints.deterministic = false;
                            self.joints.slots[j] = Slot::Down;
                            self.event(event_kind::JOINT_DOWN, j as i32, self.joints.last_seen[j].elapsed().as_secs_f64() * 1e3);
                        }
                    }
                }
                self.core.step(&self.joints.slots, &self.ports.events);
            }
            if k == ticks {
                break;
            }
            if k.is_multiple_of(64) {
                self.check_control();
                if self.shutdown {
                    return;
                }
                if self.last_status.elapsed() > Duration::from_millis(50) {
                    self.publish_status(plant_state::RUNNING);
                }
            }
            self.serve_restores();
            self.publish_measurements(scheduled);
        }
    }
}

/// Runs the plant of `spec` to the end. Returns the summary (also written to
/// `plant_summary.json` in the run directory).
pub fn run_plant(spec: &PlantRunSpec) -> PlantSummary {
    let mut summary = PlantSummary { ticks_planned: spec.ticks, ..Default::default() };
    let fail = |mut s: PlantSummary, e: String| {
        tracing::error!("{e}");
        s.state = "failed".into();
        s.error = Some(e);
        s
    };
    let run = match RunIdentity::parse(&spec.run_id) {
        Ok(r) => r,
        Err(e) => return fail(summary, e.to_string()),
    };
    let n = spec.plant.model.dof();
    let core = if spec.bare_transport {
        Core::Bare { tick: 0, n }
    } else {
        let engine = match TickEngine::new(&spec.plant, &spec.references, spec.fallback, spec.reject_above_limit_factor) {
            Ok(e) => e,
            Err(e) => return fail(summary, e.to_string()),
        };
        let header = mrm_protocol::record::log_header(&spec.joint_names, spec.plant.control_period_s);
        let recorder = match Recorder::spawn(&spec.out_dir, &header, n) {
            Ok(r) => r,
            Err(e) => return fail(summary, format!("{}: cannot write the run log: {e}", spec.out_dir.display())),
        };
        Core::Physics { engine: Box::new(engine), recorder }
    };
    let node = match mipc::node(&run, "plant") {
        Ok(n) => n,
        Err(e) => return fail(summary, e.to_string()),
    };
    let ports = match create_ports(&node, &run, n) {
        Ok(p) => p,
        Err(e) => return fail(summary, e.to_string()),
    };
    let mut runner = Runner {
        spec,
        ports,
        core,
        n,
        joints: Joints {
            up: vec![false; n],
            need_restore: vec![false; n],
            last_seen: vec![Instant::now(); n],
            slots: vec![Slot::Missing; n],
            got: vec![false; n],
            deterministic: true,
        },
        deadline_misses: vec![0; n],
        shutdown: false,
        last_status: Instant::now() - Duration::from_secs(1),
        max_late_us: 0.0,
        ticks_late: 0,
    };
    runner.publish_status(plant_state::STARTING);
    if let Err(e) = runner.startup() {
        runner.publish_status(plant_state::FAILED);
        let s = fail(summary, e);
        finish(runner, s)
    } else {
        let start = Instant::now();
        match spec.mode {
            RunMode::Lockstep => runner.lockstep(),
            RunMode::Realtime => runner.realtime(),
        }
        summary.wall_s = start.elapsed().as_secs_f64();
        summary.state = if runner.shutdown { "stopped".into() } else { "finished".into() };
        finish(runner, summary)
    }
}

fn finish(runner: Runner<'_>, mut summary: PlantSummary) -> PlantSummary {
    summary.ticks = runner.core.tick();
    summary.joints = runner.core.counters();
    summary.deadline_misses = runner.deadline_misses.clone();
    summary.deterministic = runner.joints.deterministic;
    summary.max_tick_late_us = runner.max_late_us;
    summary.ticks_late = runner.ticks_late;
    let state = match summary.state.as_str() {
        "finished" => plant_state::FINISHED,
        "stopped" => plant_state::STOPPED,
        _ => plant_state::FAILED,
    };
    let Runner { core, ports, spec, shutdown, .. } = runner;
    if let Core::Physics { recorder, .. } = core {
        match recorder.finish() {
            Ok(stats) => summary.records = stats.records,
            Err(e) => {
                summary.state = "failed".into();
                summary.error = Some(format!("run log: {e}"));
            }
        }
    }
    if let Ok(text) = serde_json::to_string_pretty(&summary) {
        let _ = write_atomic(&spec.out_dir.join("plant_summary.json"), text.as_bytes());
    }
    // Tell the supervisor, then wait (bounded) for its shutdown so that it reads the status.
    let status = PlantStatus { tick: summary.ticks, state, monotonic_ns: clock::monotonic_ns(), ..Default::default() };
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
    let summary = run_plant(&spec);
    match summary.state.as_str() {
        "finished" | "stopped" => ExitCode::SUCCESS,
        _ => {
            eprintln!("error: plant: {}", summary.error.unwrap_or_default());
            ExitCode::from(1)
        }
    }
}
