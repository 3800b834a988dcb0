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
use mrm_protocol::faults::{FaultKind, RestartPolicy, unit_random};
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
use super::latency::{LatencyHistograms, ReportContext};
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
    /// Real-time requests (`runtime.rt`) the kernel refused.
    pub rt_refused: Vec<String>,
    /// CPU time stolen by the hypervisor during the tick loop, % (`/proc/stat`).
    pub cpu_steal_percent: Option<f64>,
}

struct Ports {
    measurements: Vec<Publisher<ipc::Service, JointMeasurement, ()>>,
    commands: Vec<Subscriber<ipc::Service, JointCommand, ()>>,
    restores: Vec<Publisher<ipc::Service, JointRestore, ()>>,
    agent_wake: Vec<Notifier<ipc::Service>>,
    plant_wake: Option<Listener<ipc::Service>>,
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
    Ok(Ports {
        measurements,
        commands,
        restores,
        agent_wake,
        plant_wake: Some(plant_wake),
        status,
        events,
        control,
        _services: services,
    })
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
    /// Validation of a command against a given tick (realtime late commands).
    fn classify_at(&self, j: usize, cmd: &JointCommand, tick: u64) -> Slot {
        match self {
            Core::Physics { engine, .. } => match engine.validate_at(j, cmd, tick) {
                Ok(()) => Slot::Command(*cmd),
                Err(r) => Slot::Rejected(r),
            },
            Core::Bare { .. } => Slot::Command(*cmd),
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

/// Where a joint's agent stands.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Presence {
    /// Answering every tick.
    Up,
    /// Planned stall (lockstep): no measurements, fallback until the window ends.
    Stalled,
    /// Planned kill (lockstep): down; at `resume_at` the plant waits for the restarted agent.
    Killed { resume_at: Option<u64> },
    /// Unplanned: watchdog or death. Resumes on a READY (restart) or a current answer (recovery).
    Down,
}

/// A command held back by a delay fault.
#[derive(Clone, Copy, Debug)]
struct Delayed {
    due_tick: u64,
    due_ns: u64,
    cmd: JointCommand,
}

/// Per-joint state of the tick loop.
struct JointRt {
    presence: Presence,
    /// A READY arrived since the agent went away.
    ready: bool,
    last_seen: Instant,
    got: bool,
    slot: Slot,
    delay: Vec<Delayed>,
    /// Simulated times of the planned restarts (for the restart policy's window).
    restarts: Vec<f64>,
    last_applied_tick: Option<u64>,
    /// Realtime: the newest tick a command was received for.
    received_tick: Option<u64>,
}

impl JointRt {
    fn new() -> JointRt {
        JointRt {
            presence: Presence::Down,
            ready: false,
            last_seen: Instant::now(),
            got: false,
            slot: Slot::Missing,
            delay: Vec::with_capacity(256),
            restarts: Vec::new(),
            last_applied_tick: None,
            received_tick: None,
        }
    }

    /// Whether the plant publishes this joint's measurements.
    fn receives_measurements(&self) -> bool {
        matches!(self.presence, Presence::Up | Presence::Down)
    }
}

struct Runner<'a> {
    spec: &'a PlantRunSpec,
    ports: Ports,
    core: Core,
    n: usize,
    joints: Vec<JointRt>,
    deterministic: bool,
    deadline_misses: Vec<u64>,
    shutdown: bool,
    last_status: Instant,
    max_late_us: f64,
    ticks_late: u64,
    slots: Vec<Slot>,
    latency: LatencyHistograms,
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
        for (j, rt) in self.joints.iter().enumerate() {
            if rt.presence == Presence::Up && j < 32 {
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
            let c = *c.payload();
            match c.command {
                control::SHUTDOWN if c.joint < 0 => self.shutdown = true,
                control::JOINT_DIED if c.joint >= 0 && (c.joint as usize) < self.n => {
                    let rt = &mut self.joints[c.joint as usize];
                    if !matches!(rt.presence, Presence::Killed { .. }) {
                        rt.presence = Presence::Down;
                        rt.ready = false;
                        self.deterministic = false;
                        self.event(event_kind::JOINT_DOWN, c.joint, 0.0);
                    }
                }
                _ => {}
            }
        }
        if wait::termination_requested() {
            self.shutdown = true;
        }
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

    fn period(&self) -> f64 {
        self.spec.plant.control_period_s
    }

    /// Starts and ends the planned faults of tick `k`: events for the log, signal requests for
    /// the supervisor, and (lockstep) the planned presence of the joint.
    fn schedule(&mut self, k: u64) {
        let lockstep = self.spec.mode == RunMode::Lockstep;
        for f in self.spec.faults.faults.clone().iter() {
            let j = f.joint;
            if f.start_tick == k {
                self.event(event_kind::FAULT_START, j as i32, f.id as f64);
                match f.kind {
                    FaultKind::Kill => {
                        self.event(event_kind::ACTION_KILL, j as i32, f.id as f64);
                        if lockstep {
                            let t = k as f64 * self.period();
                            let r = self.spec.faults.restart.get(j).copied();
                            let rt = &mut self.joints[j];
                            rt.ready = false;
                            let resume_at = r.and_then(|r| {
                                rt.restarts.retain(|s| t - s < r.window_s);
                                let allowed = r.policy != RestartPolicy::Never && (rt.restarts.len() as u32) < r.max_restarts;
                                allowed.then(|| {
                                    let delay = r.delay_for(rt.restarts.len() as u32);
                                    rt.restarts.push(t);
                                    k + ((delay / self.spec.plant.control_period_s).round() as u64).max(1)
                                })
                            });
                            rt.presence = Presence::Killed { resume_at };
                        }
                    }
                    FaultKind::Stall => {
                        self.event(event_kind::ACTION_STOP, j as i32, f.id as f64);
                        if lockstep && self.joints[j].presence == Presence::Up {
                            self.joints[j].presence = Presence::Stalled;
                        }
                    }
                    _ => {}
                }
            }
            if f.end_tick == k {
                self.event(event_kind::FAULT_END, j as i32, f.id as f64);
                if f.kind == FaultKind::Stall {
                    self.event(event_kind::ACTION_CONT, j as i32, f.id as f64);
                    if self.joints[j].presence == Presence::Stalled {
                        self.joints[j].presence = Presence::Up;
                        self.joints[j].last_seen = Instant::now();
                    }
                }
            }
        }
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
        let rt = &mut self.joints[j];
        rt.presence = Presence::Up;
        rt.ready = false;
        rt.last_seen = Instant::now();
        rt.delay.clear();
        self.event(event_kind::JOINT_UP, j as i32, if r.flags & RESTORE_WARM != 0 { 1.0 } else { 0.0 });
    }

    /// Restarted agents: unplanned ones as soon as they report ready; planned kills (lockstep)
    /// exactly at their resume tick, waiting for the agent if it is not up yet.
    fn serve_restores(&mut self, k: u64) {
        for j in 0..self.n {
            match self.joints[j].presence {
                Presence::Down if self.joints[j].ready => self.send_restore(j),
                Presence::Killed { resume_at: Some(at) } if at == k => {
                    if !self.joints[j].ready {
                        self.event(event_kind::AWAITING_RESTART, j as i32, 0.0);
                        self.publish_status(plant_state::RUNNING);
                        let deadline = Instant::now() + Duration::from_secs_f64(self.spec.startup_timeout_s.max(5.0));
                        while !self.joints[j].ready && Instant::now() < deadline {
                            self.drain(j, k, true);
                            self.check_control();
                            if self.shutdown {
                                return;
                            }
                            self.nap(Duration::from_millis(10));
                        }
                    }
                    if self.joints[j].ready {
                        self.send_restore(j);
                    } else {
                        // The supervisor did not restart it (policy or failure): stay down.
                        self.joints[j].presence = Presence::Killed { resume_at: None };
                        self.deterministic = false;
                    }
                }
                _ => {}
            }
        }
    }

    fn timestamp(&self) -> u64 {
        if self.spec.timestamps { clock::monotonic_ns() } else { 0 }
    }

    fn publish_measurements(&mut self, scheduled_ns: u64) {
        for j in 0..self.n {
            if !self.joints[j].receives_measurements() {
                continue;
            }
            let m = self.core.measurement(j, self.timestamp(), scheduled_ns);
            mipc::send(&self.ports.measurements[j], m);
            let _ = self.ports.agent_wake[j].notify();
        }
    }

    fn startup(&mut self) -> Result<(), String> {
        let deadline = Instant::now() + Duration::from_secs_f64(self.spec.startup_timeout_s);
        loop {
            for j in 0..self.n {
                while let Ok(Some(s)) = self.ports.commands[j].receive() {
                    if s.flags & COMMAND_READY != 0 {
                        self.joints[j].ready = true;
                    }
                }
            }
            if self.joints.iter().all(|r| r.ready) {
                break;
            }
            self.check_control();
            if self.shutdown {
                return Err("shutdown requested during start-up".into());
            }
            if Instant::now() > deadline {
                let missing: Vec<String> = (0..self.n)
                    .filter(|j| !self.joints[*j].ready)
                    .map(|j| format!("{} ({})", j, self.spec.joint_names[j]))
                    .collect();
                return Err(format!(
                    "agents of joints {} did not report ready within {} s",
                    missing.join(", "),
                    self.spec.startup_timeout_s
                ));
            }
            if self.last_status.elapsed() > Duration::from_millis(50) {
                self.publish_status(plant_state::STARTING);
            }
            self.nap(Duration::from_millis(10));
        }
        for rt in &mut self.joints {
            rt.presence = Presence::Up;
            rt.ready = false;
            rt.last_seen = Instant::now();
        }
        self.publish_status(plant_state::READY);
        Ok(())
    }

    /// Drains joint j's command queue. Lockstep: the first answer after the measurement is the
    /// answer for tick `tick`. Realtime: every command goes through the drop/delay shims into
    /// the delay line; [`Runner::pick_realtime`] chooses.
    fn drain(&mut self, j: usize, tick: u64, lockstep: bool) {
        while let Ok(Some(sample)) = self.ports.commands[j].receive() {
            let cmd = *sample.payload();
            let now_ns = if lockstep { self.timestamp() } else { clock::monotonic_ns() };
            let rt = &mut self.joints[j];
            rt.last_seen = Instant::now();
            if cmd.flags & COMMAND_READY != 0 {
                rt.ready = true;
                if rt.presence == Presence::Up {
                    // Restarted behind our back: it has not seen this tick's measurement.
                    rt.presence = Presence::Down;
                    self.deterministic = false;
                }
                continue;
            }
            match rt.presence {
                Presence::Up => {}
                Presence::Down if cmd.tick >= tick.saturating_sub(1) => {
                    // A hung agent answering again: recovered.
                    rt.presence = Presence::Up;
                    self.event(event_kind::JOINT_UP, j as i32, 2.0);
                }
                _ => continue,
            }
            self.latency.record_command(j, &cmd, now_ns);
            if lockstep {
                if !self.joints[j].got {
                    let slot = self.core.classify(j, &cmd);
                    let slot = self.shim_lockstep(j, tick, slot);
                    self.joints[j].slot = slot;
                    self.joints[j].got = true;
                }
            } else {
                let rt = &mut self.joints[j];
                rt.received_tick = Some(rt.received_tick.map_or(cmd.tick, |t| t.max(cmd.tick)));
                self.shim_realtime(j, cmd, now_ns);
            }
        }
    }

    /// Lockstep drop and delay: deterministic in ticks.
    fn shim_lockstep(&mut self, j: usize, k: u64, slot: Slot) -> Slot {
        let seed = self.spec.plant.seed;
        let period = self.period();
        let mut delay_ticks: Option<u64> = None;
        for f in self.spec.faults.faults.iter().filter(|f| f.joint == j && f.active_at(k)) {
            match f.kind {
                FaultKind::Drop if unit_random(seed, f.id, k) < f.probability => return Slot::Missing,
                FaultKind::Delay => {
                    let jitter = f.jitter_s * (2.0 * unit_random(seed ^ 0x5bd1_e995, f.id, k) - 1.0);
                    delay_ticks = Some(((f.delay_s + jitter).max(0.0) / period).round() as u64);
                }
                _ => {}
            }
        }
        let rt = &mut self.joints[j];
        let Slot::Command(cmd) = slot else {
            return slot;
        };
        match delay_ticks {
            None if rt.delay.is_empty() => slot,
            None => {
                // After a delay window the newest command (this one) supersedes the queue.
                rt.delay.clear();
                slot
            }
            Some(d) => {
                if rt.delay.len() < rt.delay.capacity() {
                    rt.delay.push(Delayed { due_tick: k + d, due_ns: 0, cmd });
                }
                take_newest_due(&mut rt.delay, |e| e.due_tick <= k).map(Slot::Command).unwrap_or(Slot::Missing)
            }
        }
    }

    /// Realtime drop and delay: a command becomes available `delay + jitter` after it arrived.
    fn shim_realtime(&mut self, j: usize, cmd: JointCommand, now_ns: u64) {
        let seed = self.spec.plant.seed;
        let mut due_ns = now_ns;
        for f in self.spec.faults.faults.iter().filter(|f| f.joint == j && f.active_at(cmd.tick)) {
            match f.kind {
                FaultKind::Drop if unit_random(seed, f.id, cmd.tick) < f.probability => return,
                FaultKind::Delay => {
                    let jitter = f.jitter_s * (2.0 * unit_random(seed ^ 0x5bd1_e995, f.id, cmd.tick) - 1.0);
                    due_ns = now_ns + ((f.delay_s + jitter).max(0.0) * 1e9) as u64;
                }
                _ => {}
            }
        }
        let rt = &mut self.joints[j];
        if rt.delay.len() < rt.delay.capacity() {
            rt.delay.push(Delayed { due_tick: cmd.tick, due_ns, cmd });
        }
    }

    /// Realtime: the newest available command newer than the last applied one.
    fn pick_realtime(&mut self, j: usize, prev: u64) -> (Slot, bool) {
        let now = clock::monotonic_ns();
        let rt = &mut self.joints[j];
        let last = rt.last_applied_tick;
        let newest = take_newest_due(&mut rt.delay, |e| e.due_ns <= now && last.is_none_or(|l| e.cmd.tick > l));
        match newest {
            Some(cmd) => {
                rt.last_applied_tick = Some(cmd.tick);
                let on_time = cmd.tick == prev;
                // A late command is validated against its own tick.
                let slot = self.core.classify_at(j, &cmd, cmd.tick);
                (slot, on_time)
            }
            None => (Slot::Missing, false),
        }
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
            self.schedule(k);
            self.serve_restores(k);
            if self.shutdown {
                return;
            }
            for rt in &mut self.joints {
                rt.slot = match rt.presence {
                    Presence::Up => Slot::Missing,
                    Presence::Stalled | Presence::Killed { .. } => Slot::Missing,
                    Presence::Down => Slot::Down,
                };
                rt.got = rt.presence != Presence::Up;
            }
            let tick_start = self.timestamp();
            self.publish_measurements(tick_start);
            let started = Instant::now();
            loop {
                let n = self.n;
                // The listener is taken out of `self` for the wait, so that the poll closure
                // can borrow the rest of `self` mutably.
                let listener = self.ports.plant_wake.take().expect("plant wake listener");
                let outcome = wait::wait_until(self.spec.wait, spin, &listener, Duration::from_millis(50), || {
                    for j in 0..n {
                        if !self.joints[j].got || self.joints[j].presence != Presence::Up {
                            self.drain(j, k, true);
                        }
                    }
                    self.joints.iter().all(|rt| rt.got || rt.presence != Presence::Up)
                });
                self.ports.plant_wake = Some(listener);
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
                        if self.last_status.elapsed() > Duration::from_millis(50) {
                            self.publish_status(plant_state::RUNNING);
                        }
                        if started.elapsed() >= watchdog {
                            for j in 0..self.n {
                                if self.joints[j].presence == Presence::Up && !self.joints[j].got {
                                    self.joints[j].presence = Presence::Down;
                                    self.joints[j].slot = Slot::Down;
                                    self.deterministic = false;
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
                self.slots[j] = self.joints[j].slot;
            }
            self.core.step(&self.slots, &self.ports.events);
        }
    }

    fn realtime(&mut self) {
        let ticks = self.spec.ticks;
        let period_ns = (self.spec.plant.control_period_s * 1e9).round() as u64;
        let watchdog = Duration::from_millis(self.spec.watchdog_ms);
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
                let prev = k - 1;
                for j in 0..self.n {
                    self.drain(j, prev, false);
                    let slot = match self.joints[j].presence {
                        Presence::Up => {
                            let (slot, on_time) = self.pick_realtime(j, prev);
                            if !on_time {
                                self.deadline_misses[j] += 1;
                            }
                            if self.joints[j].last_seen.elapsed() > watchdog {
                                self.joints[j].presence = Presence::Down;
                                self.deterministic = false;
                                self.event(
                                    event_kind::JOINT_DOWN,
                                    j as i32,
                                    self.joints[j].last_seen.elapsed().as_secs_f64() * 1e3,
                                );
                                Slot::Down
                            } else {
                                slot
                            }
                        }
                        _ => Slot::Down,
                    };
                    self.slots[j] = slot;
                }
                self.core.step(&self.slots, &self.ports.events);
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
            self.schedule(k);
            self.serve_restores(k);
            self.publish_measurements(scheduled);
            if self.collect_realtime(k, scheduled + period_ns) {
                return;
            }
        }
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
        let n = self.n;
        let listener = self.ports.plant_wake.take().expect("plant wake listener");
        let outcome = wait::wait_until(self.spec.wait, spin, &listener, Duration::from_nanos(deadline_ns - now), || {
            let mut all = true;
            for j in 0..n {
                if self.joints[j].presence != Presence::Up {
                    continue;
                }
                if self.joints[j].received_tick.is_none_or(|t| t < k) {
                    self.drain(j, k, false);
                }
                all &= self.joints[j].received_tick.is_some_and(|t| t >= k);
            }
            all || clock::monotonic_ns() >= deadline_ns
        });
        self.ports.plant_wake = Some(listener);
        outcome == WaitOutcome::Terminated
    }
}

/// Removes every entry of `queue` matching `ready` and returns the newest of them (by command
/// tick); entries older than the chosen one are dropped too.
fn take_newest_due(queue: &mut Vec<Delayed>, ready: impl Fn(&Delayed) -> bool) -> Option<JointCommand> {
    let newest = queue.iter().filter(|e| ready(e)).map(|e| e.cmd).max_by_key(|c| c.tick)?;
    queue.retain(|e| e.cmd.tick > newest.tick);
    Some(newest)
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
        joints: (0..n).map(|_| JointRt::new()).collect(),
        deterministic: true,
        deadline_misses: vec![0; n],
        shutdown: false,
        last_status: Instant::now() - Duration::from_secs(1),
        max_late_us: 0.0,
        ticks_late: 0,
        slots: vec![Slot::Missing; n],
        latency: LatencyHistograms::new(n, spec.plant.control_period_s, spec.timestamps),
    };
    runner.publish_status(plant_state::STARTING);
    if let Err(e) = runner.startup() {
        runner.publish_status(plant_state::FAILED);
        let s = fail(summary, e);
        finish(runner, s)
    } else {
        let start = Instant::now();
        let cpu_before = mrm_protocol::rt::cpu_times();
        match spec.mode {
            RunMode::Lockstep => runner.lockstep(),
            RunMode::Realtime => runner.realtime(),
        }
        summary.wall_s = start.elapsed().as_secs_f64();
        summary.cpu_steal_percent = mrm_protocol::rt::steal_percent(cpu_before, mrm_protocol::rt::cpu_times());
        summary.state = if runner.shutdown { "stopped".into() } else { "finished".into() };
        finish(runner, summary)
    }
}

fn finish(runner: Runner<'_>, mut summary: PlantSummary) -> PlantSummary {
    summary.ticks = runner.core.tick();
    summary.joints = runner.core.counters();
    summary.deadline_misses = runner.deadline_misses.clone();
    summary.deterministic = runner.deterministic;
    summary.max_tick_late_us = runner.max_late_us;
    summary.ticks_late = runner.ticks_late;
    let state = match summary.state.as_str() {
        "finished" => plant_state::FINISHED,
        "stopped" => plant_state::STOPPED,
        _ => plant_state::FAILED,
    };
    let lockstep = spec_mode_is_lockstep(runner.spec);
    let report = runner.latency.report(ReportContext {
        mode: if lockstep { "lockstep" } else { "realtime" },
        wait: wait_name(runner.spec.wait),
        ticks: summary.ticks,
        joint_names: &runner.spec.joint_names,
        deadline_misses: (!lockstep).then_some(runner.deadline_misses.as_slice()),
        bare_transport: runner.spec.bare_transport,
        cpu_steal_percent: summary.cpu_steal_percent,
    });
    if let Ok(text) = serde_json::to_string_pretty(&report) {
        let _ = write_atomic(&runner.spec.out_dir.join("latency.json"), text.as_bytes());
    }
    if runner.spec.timestamps {
        let _ = runner.latency.write_interval_log(
            &runner.spec.out_dir.join("latency.hlog"),
            summary.ticks as f64 * runner.spec.plant.control_period_s,
        );
    }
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

fn spec_mode_is_lockstep(spec: &PlantRunSpec) -> bool {
    spec.mode == RunMode::Lockstep
}

/// The config name of a wait strategy.
pub fn wait_name(w: wait::WaitStrategy) -> &'static str {
    match w {
        wait::WaitStrategy::Block => "block",
        wait::WaitStrategy::Yield => "yield",
        wait::WaitStrategy::SpinThenBlock => "spin_then_block",
    }
}
