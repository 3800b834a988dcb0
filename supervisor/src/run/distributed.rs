//! The distributed run: a plant process and one agent process per joint over iceoryx2. This
//! shell spawns, watches and signals the processes; what to do on each plant event and each
//! agent exit is the [policy](super::policy)'s.

use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::{Duration, Instant};

use iceoryx2::prelude::ipc;
use mrm_protocol::events::RunEvent;
use mrm_protocol::ipc as mipc;
use mrm_protocol::names::RunIdentity;
use mrm_protocol::ports::SupervisorPorts;
use mrm_protocol::wait;
use mrm_protocol::{ModuleSlot, PlantStatus, control, plant_state};
use plant_sim::runtime::process::PlantSummary;

use super::RunFailure;
use super::events::{self, EventLog};
use super::failure::exit_failure;
use super::policy::{ExitAction, SupervisorPolicy};
use super::proc::Proc;
use super::spawn::{self, RunChild};
use super::{RunExit, Specs, progress_bar};
use mrm_protocol::layout;

/// What the distributed run hands back: how it ended, the plant's summary and each joint's
/// restarts.
pub(super) struct Distributed {
    pub exit: RunExit,
    pub plant: Option<PlantSummary>,
    pub restarts: Vec<u32>,
    /// What the kernel granted each process (`runtime.rt`) once all were ready.
    pub rt_states: Vec<super::summary::RtProcess>,
    /// The hosts of remote joints (empty when all are local).
    pub hosts: Vec<super::summary::RemoteHost>,
}

/// The spec files of a run's processes.
pub(super) struct SpecFiles<'a> {
    /// `spec/plant.json`.
    pub plant: &'a Path,
    /// Per joint, its module slot a's (`spec/joint_<i>.json`).
    pub agents: &'a [PathBuf],
    /// Per joint with a hot standby, its slot b's (`spec/joint_<i>b.json`).
    pub twins: &'a [Option<PathBuf>],
}

/// Runs the plant and the agents as processes and supervises them to the end.
pub(super) fn run(
    run: &RunIdentity,
    specs: &Specs,
    exe: &Path,
    files: &SpecFiles<'_>,
    dir: &Path,
    log: &mut EventLog,
    progress: bool,
) -> Distributed {
    let agent_specs = files.agents;
    let n = agent_specs.len();
    let standby: Vec<bool> = (0..n).map(|j| files.twins.get(j).is_some_and(Option::is_some)).collect();
    let mut sup = Supervisor {
        run,
        specs,
        dir,
        agent_specs,
        twin_specs: files.twins,
        twin_child: vec![None; n],
        plant_exe: sibling(exe, "plant-sim"),
        agent_exe: sibling(exe, "joint-agent"),
        exe,
        children: Vec::new(),
        policy: SupervisorPolicy::new(&specs.plant.faults, n, specs.plant.mode, &standby),
        respawn_at_s: vec![None; 2 * n],
        log,
        started: Instant::now(),
        rt_states: Vec::new(),
        #[cfg(feature = "zenoh")]
        remote: None,
    };
    let plant_spec = files.plant.to_string_lossy().to_string();
    let exit = match sup.connect_hosts() {
        Err(e) => RunExit::Failed(e),
        Ok(()) => match sup.spawn("plant", None, &["--spec", plant_spec.as_str()]) {
            Ok(c) => {
                sup.children.push(c);
                sup.supervise(progress)
            }
            Err(e) => RunExit::Failed(e),
        },
    };
    sup.stop_all();
    let hosts = sup.end_remote();
    let plant = PlantSummary::read(&layout::plant_summary(dir)).ok();
    Distributed { exit, plant, restarts: sup.policy.restarts(), rt_states: sup.rt_states, hosts }
}

/// Agents run the small `joint-agent` binary when it sits next to `mrm` (less memory per
/// process), else `mrm agent`; the plant runs `plant-sim` likewise.
fn sibling(exe: &Path, bin: &str) -> Option<PathBuf> {
    exe.parent().map(|d| d.join(bin)).filter(|p| p.is_file() && same_protocol(p))
}

/// Whether a sibling binary was built from the same protocol sources as this one.
fn same_protocol(binary: &Path) -> bool {
    let mine = format!("{:016x}", mrm_protocol::PROTOCOL_FINGERPRINT);
    let same = std::process::Command::new(binary)
        .arg("--protocol-fingerprint")
        .output()
        .map(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).trim() == mine)
        .unwrap_or(false);
    if !same {
        tracing::warn!("{} was built from other sources; using this executable's built-in role instead", binary.display());
    }
    same
}

struct Supervisor<'a> {
    run: &'a RunIdentity,
    specs: &'a Specs,
    dir: &'a Path,
    agent_specs: &'a [PathBuf],
    /// Per joint with a hot standby: its slot b's spec.
    twin_specs: &'a [Option<PathBuf>],
    /// Per joint with a hot standby: the index in `children` of its slot b process.
    twin_child: Vec<Option<usize>>,
    exe: &'a Path,
    plant_exe: Option<PathBuf>,
    agent_exe: Option<PathBuf>,
    /// The plant first, then agent j (slot a) at `1 + j`, then the slot b processes of the
    /// joints with a hot standby (`twin_child`).
    children: Vec<Proc>,
    policy: SupervisorPolicy,
    /// Per module (slot a of joint j at `j`, slot b at `n + j`), when its granted respawn is
    /// due (the policy's clock, s).
    respawn_at_s: Vec<Option<f64>>,
    log: &'a mut EventLog,
    started: Instant,
    rt_states: Vec<super::summary::RtProcess>,
    /// Remote joints: the zenoh side (none when every joint is local).
    #[cfg(feature = "zenoh")]
    remote: Option<super::remote_side::RemoteSide>,
}

fn failure_with_log(child: &Proc, what: impl Into<String>) -> RunFailure {
    RunFailure::Process { process: child.name().to_string(), what: what.into(), log_tail: child.log_tail(8) }
}

impl Supervisor<'_> {
    fn spawn(&mut self, name: &str, joint: Option<usize>, args: &[&str]) -> Result<Proc, RunFailure> {
        let (program, mut full): (PathBuf, Vec<&str>) = match (name == "plant", &self.plant_exe, &self.agent_exe) {
            (true, Some(p), _) | (false, _, Some(p)) => (p.clone(), vec![]),
            (true, None, _) => (self.exe.to_path_buf(), vec!["plant"]),
            (false, _, None) => (self.exe.to_path_buf(), vec!["agent"]),
        };
        full.extend_from_slice(args);
        self.spawn_program(name, joint, &program, &full, &[])
    }

    fn spawn_program(
        &mut self,
        name: &str,
        joint: Option<usize>,
        program: &Path,
        full: &[&str],
        envs: &[(&str, &str)],
    ) -> Result<Proc, RunFailure> {
        let c = RunChild::spawn(name, program, full, envs, &layout::child_log(self.dir, name), None)
            .map_err(|source| RunFailure::Spawn { process: name.to_string(), source })?;
        self.log.supervisor(RunEvent::ProcessStarted {
            process: name.to_string(),
            joint,
            pid: Some(c.pid()),
            command: format!("{} {}", program.display(), full.join(" ")),
        });
        Ok(Proc::Local(c))
    }

    fn spawn_agent(&mut self, j: usize) -> Result<Proc, RunFailure> {
        self.spawn_module(j, ModuleSlot::A)
    }

    /// Starts joint `j`'s module process in `slot` (slot b: its hot standby's, from its own
    /// spec file).
    fn spawn_module(&mut self, j: usize, slot: ModuleSlot) -> Result<Proc, RunFailure> {
        let spec_path = match slot {
            ModuleSlot::A => self.agent_specs[j].clone(),
            ModuleSlot::B => self.twin_specs[j].clone().expect("a twin spec for a standby joint"),
        };
        let name = slot.process_name(j);
        #[cfg(feature = "zenoh")]
        if let Some(remote) = &self.remote {
            let module = crate::remote::ModuleId { joint: j, slot };
            if let Some(p) = remote.spawn(module, self.specs.module_spec(module), self.specs.plant.bare_transport) {
                self.log.supervisor(RunEvent::ProcessStarted { process: name, joint: Some(j), pid: None, command: p.place() });
                return Ok(p);
            }
        }
        let spec = spec_path.to_string_lossy().to_string();
        // The bare transport measures the transport alone: the built-in echo, whatever the module.
        if let Some(argv) = self.specs.placement.programs[j].as_ref().filter(|_| !self.specs.plant.bare_transport) {
            let args: Vec<&str> = argv[1..].iter().map(String::as_str).collect();
            let envs = [(mrm_protocol::module::SPEC_ENV, spec.as_str())];
            let program = PathBuf::from(&argv[0]);
            return self.spawn_program(&name, Some(j), &program, &args, &envs);
        }
        let mut args = vec!["--spec", spec.as_str()];
        if self.specs.plant.bare_transport {
            args.push("--bare");
        }
        self.spawn(&name, Some(j), &args)
    }

    /// The index in `children` of joint `j`'s process in `slot`.
    fn child_of(&self, j: usize, slot: ModuleSlot) -> Option<usize> {
        match slot {
            ModuleSlot::A => Some(1 + j),
            ModuleSlot::B => self.twin_child[j],
        }
    }

    fn agents(&self) -> usize {
        self.agent_specs.len()
    }

    /// Waits for the plant's services, opens the supervisor's ports and starts the agents.
    fn connect(&mut self, node: &iceoryx2::node::Node<ipc::Service>) -> Result<SupervisorPorts, RunFailure> {
        let startup = Duration::from_secs_f64(self.specs.plant.startup_timeout_s);
        let run = self.run;
        // The plant creates every service; wait for it (or for its death).
        let deadline = Instant::now() + startup;
        let mut ports = loop {
            if let Some(s) = self.children[0].poll() {
                return Err(failure_with_log(&self.children[0], format!("exited during start-up ({})", spawn::describe(s))));
            }
            match SupervisorPorts::open(node, run, Duration::from_millis(50)) {
                Ok(p) => break p,
                Err(e) if e.is_absent() && Instant::now() <= deadline => {}
                Err(e) if e.is_absent() => return Err(RunFailure::PlantNotUp { after: startup, source: e }),
                Err(e) => return Err(e.into()),
            }
        };
        if let Err(e) = self.start_gateway() {
            ports.shutdown();
            return Err(e);
        }
        for j in 0..self.agents() {
            match self.spawn_agent(j) {
                Ok(c) => self.children.push(c),
                Err(e) => {
                    ports.shutdown();
                    return Err(e);
                }
            }
        }
        for j in 0..self.agents() {
            if self.twin_specs.get(j).is_none_or(Option::is_none) {
                continue;
            }
            match self.spawn_module(j, ModuleSlot::B) {
                Ok(c) => {
                    self.twin_child[j] = Some(self.children.len());
                    self.children.push(c);
                }
                Err(e) => {
                    ports.shutdown();
                    return Err(e);
                }
            }
        }
        Ok(ports)
    }

    fn supervise(&mut self, progress: bool) -> RunExit {
        let node = match mipc::node(self.run, "supervisor") {
            Ok(n) => n,
            Err(e) => return RunExit::Failed(e.into()),
        };
        let mut ports = match self.connect(&node) {
            Ok(p) => p,
            Err(e) => return RunExit::Failed(e),
        };
        let startup = Duration::from_secs_f64(self.specs.plant.startup_timeout_s);
        let bar = progress_bar(progress, self.specs.plant.ticks);
        self.started = Instant::now();
        let mut ready = false;
        let mut last = PlantStatus::default();
        let exit = loop {
            while let Ok(Some(s)) = ports.status.receive() {
                last = *s.payload();
            }
            self.handle_plant_events(&mut ports);
            if !ready && last.state >= plant_state::READY {
                ready = true;
                self.all_ready();
            }
            if let Some(exit) = self.plant_outcome(&mut ports, last.state) {
                break exit;
            }
            self.log_host_notes();
            if let Err(m) = self.watch_agents(&mut ports) {
                break RunExit::Failed(m);
            }
            if wait::termination_requested() {
                bar.finish_and_clear();
                self.interrupt(&mut ports);
                return RunExit::Interrupted;
            }
            if !ready && self.started.elapsed() > startup + Duration::from_secs(1) {
                break RunExit::Failed(RunFailure::AgentsNotReady { after: startup, joints_up: last.joints_up });
            }
            if ready {
                bar.set_position(last.tick);
                let wall = self.started.elapsed().as_secs_f64();
                bar.set_message(format!("t = {:.2} s, RTF {:.1}x", last.sim_time_s, last.sim_time_s / wall.max(1e-9)));
            }
            std::thread::sleep(Duration::from_millis(if ready { 5 } else { 2 }));
        };
        bar.finish_and_clear();
        if !matches!(exit, RunExit::Completed) {
            ports.shutdown();
        }
        exit
    }

    /// Plant events go into the log; the signals they ask for are sent.
    fn handle_plant_events(&mut self, ports: &mut SupervisorPorts) {
        while let Ok(Some(sample)) = ports.events.receive() {
            let Some(record) = events::from_sample(sample.payload()) else { continue };
            self.log.write(&record);
            let Some(request) = self.policy.on_event(&record.event) else { continue };
            let Some(index) = self.child_of(request.joint, request.slot) else { continue };
            let child = &self.children[index];
            if request.continue_first {
                child.signal(libc::SIGCONT);
            }
            child.signal(request.signal.number());
            let mut sent = events::supervisor(RunEvent::SignalSent {
                joint: request.joint,
                process: child.name().to_string(),
                signal: request.signal,
                fault: request.fault,
            });
            sent.tick = record.tick;
            self.log.write(&sent);
        }
    }

    fn all_ready(&mut self) {
        let after_ms = self.started.elapsed().as_secs_f64() * 1e3;
        self.log.supervisor(RunEvent::AllReady { agents: self.agents(), after_ms });
        // What the kernel granted each process (runtime.rt), observed from outside.
        for c in &self.children {
            if let Some(state) = c.local_pid().and_then(mrm_protocol::rt::observe) {
                self.log.supervisor(RunEvent::RtState { process: c.name().to_string(), state: state.clone() });
                self.rt_states.push(super::summary::RtProcess { process: c.name().to_string(), state });
            }
        }
    }

    /// The run's end as the plant reports it, or its death.
    fn plant_outcome(&mut self, ports: &mut SupervisorPorts, state: u32) -> Option<RunExit> {
        match state {
            plant_state::FINISHED => {
                for c in &self.children {
                    if let Some((rss_kb, pss_kb)) = c.local_pid().and_then(super::memory_kb) {
                        self.log.supervisor(RunEvent::ProcessMemory { process: c.name().to_string(), rss_kb, pss_kb });
                    }
                }
                ports.shutdown();
                while let Ok(Some(e)) = ports.events.receive() {
                    if let Some(record) = events::from_sample(e.payload()) {
                        self.log.write(&record);
                    }
                }
                return Some(RunExit::Completed);
            }
            plant_state::FAILED => {
                // The plant wrote why in its summary before it reported the state.
                let why = mrm_protocol::record::read_json::<PlantSummary>(&layout::plant_summary(self.dir))
                    .ok()
                    .and_then(|p| p.error)
                    .map(|e| format!("reported a failure: {e}"))
                    .unwrap_or_else(|| "reported a failure".into());
                return Some(RunExit::Failed(failure_with_log(&self.children[0], why)));
            }
            plant_state::STOPPED => {
                return Some(if wait::termination_requested() {
                    RunExit::Interrupted
                } else {
                    RunExit::Failed(RunFailure::PlantStoppedEarly)
                });
            }
            _ => {}
        }
        let s = self.children[0].poll()?;
        let m = failure_with_log(
            &self.children[0],
            format!("exited unexpectedly ({}); the run log holds what it flushed", spawn::describe(s)),
        );
        self.log.supervisor(RunEvent::ProcessDied {
            process: "plant".into(),
            joint: None,
            status: spawn::describe(s),
            place: None,
        });
        Some(RunExit::Failed(m))
    }

    /// Agents: deaths (planned or not), restart policies, respawns when they are due.
    fn watch_agents(&mut self, ports: &mut SupervisorPorts) -> Result<(), RunFailure> {
        let n = self.agents();
        for m in 0..2 * n {
            let (j, slot) = if m < n { (m, ModuleSlot::A) } else { (m - n, ModuleSlot::B) };
            let Some(index) = self.child_of(j, slot) else { continue };
            if self.respawn_at_s[m].is_none()
                && let Some(status) = self.children[index].poll()
            {
                self.agent_exited(ports, j, slot, status)?;
            }
            if self.respawn_at_s[m].is_some_and(|at| self.started.elapsed().as_secs_f64() >= at) {
                self.respawn_at_s[m] = None;
                let c = self.spawn_module(j, slot)?;
                let restart = self.policy.restarts()[j];
                self.log.supervisor(RunEvent::ProcessRestarted { joint: j, restart, place: c.place() });
                self.children[index] = c;
            }
        }
        Ok(())
    }

    fn agent_exited(
        &mut self,
        ports: &mut SupervisorPorts,
        j: usize,
        slot: ModuleSlot,
        status: ExitStatus,
    ) -> Result<(), RunFailure> {
        let verdict = self.policy.on_module_exit(j, slot, !status.success(), self.started.elapsed().as_secs_f64());
        let index = self.child_of(j, slot).expect("an exited module has a process");
        let child = &self.children[index];
        let process = child.name().to_string();
        let described = spawn::describe(status);
        // A remote agent: say where and why (its host's report, or the host's loss).
        let place = child.local_pid().is_none().then(|| match child.log_tail(1) {
            why if why.is_empty() => child.place(),
            why => format!("{} ({why})", child.place()),
        });
        self.log.supervisor(if verdict.planned {
            RunEvent::ProcessKilled { joint: j, process: process.clone(), status: described.clone(), place }
        } else {
            RunEvent::ProcessDied { process: process.clone(), joint: Some(j), status: described.clone(), place }
        });
        if verdict.notify_plant {
            let command = if slot == ModuleSlot::B { control::SLOT_B_DIED } else { control::JOINT_DIED };
            ports.send(command, j as i32);
        }
        if let ExitAction::Respawn { at_s, .. } = verdict.action {
            let n = self.agents();
            self.respawn_at_s[j + slot.index() * n] = Some(at_s);
        }
        match exit_failure(verdict, process, described, child.log_tail(8)) {
            None => Ok(()),
            Some(failure) => {
                if matches!(failure, RunFailure::RestartLimit { .. }) {
                    self.log.supervisor(RunEvent::RestartLimitExceeded { joint: j, message: failure.to_string() });
                }
                Err(failure)
            }
        }
    }

    /// Remote joints: opens the zenoh session and waits for their hosts (before the plant).
    fn connect_hosts(&mut self) -> Result<(), RunFailure> {
        if !self.specs.placement.any_remote() {
            return Ok(());
        }
        #[cfg(feature = "zenoh")]
        {
            let side = super::remote_side::RemoteSide::open(self.run, self.specs, self.log)?;
            self.remote = Some(side);
            Ok(())
        }
        #[cfg(not(feature = "zenoh"))]
        Err(RunFailure::Hosts("this mrm was built without the `zenoh` feature".into()))
    }

    /// Remote joints: the gateway between the plant's services and zenoh (after the plant's
    /// services exist, before the agents start).
    fn start_gateway(&mut self) -> Result<(), RunFailure> {
        #[cfg(feature = "zenoh")]
        if let Some(side) = &mut self.remote {
            side.start_gateway(self.run, &self.specs.plant)?;
        }
        Ok(())
    }

    fn log_host_notes(&mut self) {
        #[cfg(feature = "zenoh")]
        if let Some(side) = &self.remote {
            side.log_notes(self.log);
        }
    }

    /// Ends the run on every host and returns what happened to each.
    fn end_remote(&mut self) -> Vec<super::summary::RemoteHost> {
        #[cfg(feature = "zenoh")]
        if let Some(side) = self.remote.take() {
            return side.end(self.log);
        }
        Vec::new()
    }

    /// SIGINT/SIGTERM: continue stopped agents, ask the plant to stop and let it flush its log.
    fn interrupt(&mut self, ports: &mut SupervisorPorts) {
        self.log.supervisor(RunEvent::Interrupted);
        for (j, slot) in self.policy.stopped().collect::<Vec<_>>() {
            if let Some(index) = self.child_of(j, slot) {
                self.children[index].signal(libc::SIGCONT);
            }
        }
        ports.shutdown();
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(5) && self.children[0].poll().is_none() {
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Stops everything that still runs (a stopped process must be continued to act on
    /// SIGTERM) and logs each exit.
    fn stop_all(&mut self) {
        for c in &mut self.children {
            if c.poll().is_none() {
                c.signal(libc::SIGCONT);
                c.signal(libc::SIGTERM);
            }
        }
        for c in &mut self.children {
            let s = c.stop(Duration::from_secs(5));
            self.log.supervisor(RunEvent::ProcessExited { process: c.name().to_string(), status: spawn::describe(s) });
        }
    }
}
