//! The supervisor's view of the host daemons of a run: who connected (and with which build),
//! which incarnation of each remote agent runs where, and what happened to it.
//!
//! Everything goes through [`HostDirectory::poll`], called from the supervisor's loop: it
//! drains the daemons' reports and the hosts' liveliness, answers hellos (a build with another
//! protocol fingerprint is refused with a message naming both; a second daemon taking a
//! connected host's name is refused too, and waits as a standby that takes over when the
//! first one is gone), sends the spawn orders that waited for their host, and marks the
//! agents of a lost host as dead (their commands are refused from then on). What the log
//! should say comes out of [`HostDirectory::take_notes`].

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt;
use std::process::ExitStatus;
use std::rc::Rc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use zenoh::handlers::FifoChannelHandler;
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

use super::gateway::JointGate;
use super::session::declare_error;
use super::{Hello, ModuleId, Order, RemoteError, Report, boot_id, fingerprint, new_token, order_key, version};

/// Refused duplicate daemons remembered (and noted in the event log) per host name.
const MAX_REFUSED_RECORDED: usize = 64;

/// Something the event log should say about the hosts.
#[derive(Clone, Debug, PartialEq)]
pub enum HostNote {
    /// A daemon was accepted.
    Connected {
        /// The host.
        host: String,
        /// What it said.
        hello: Hello,
    },
    /// A daemon was refused.
    Refused {
        /// The host.
        host: String,
        /// Why.
        reason: String,
    },
    /// A host's session ended (daemon killed, link lost beyond zenoh's lease).
    Lost {
        /// The host.
        host: String,
        /// The joints whose modules (either slot) were on it.
        joints: Vec<usize>,
    },
    /// An agent could not be started on its host.
    SpawnFailed {
        /// The host.
        host: String,
        /// The module.
        module: ModuleId,
        /// Why.
        error: String,
    },
}

#[derive(Clone, Debug)]
enum Phase {
    /// The spawn order waits for the host to connect.
    Pending,
    /// Sent; no answer yet.
    Ordered,
    /// Running with this pid on the host.
    Running(u32),
    /// Gone: raw wait status, log tail, and why (for host losses).
    Exited { status: i32, log_tail: String, why: Option<String> },
}

struct Slot {
    host: String,
    gate: JointGate,
    token: u64,
    phase: Phase,
    /// The spec of the current incarnation (none before the first spawn).
    spec: Option<Box<joint_agent::agent::AgentSpec>>,
    bare: bool,
}

#[derive(Default)]
struct HostState {
    hello: Option<Hello>,
    refused: Option<String>,
    /// Daemons (pid, machine) refused for taking this connected host's name (logged once).
    duplicates_refused: std::collections::BTreeSet<(u32, String)>,
}

/// The hosts of one run (see the module docs).
pub struct HostDirectory {
    session: Session,
    run_id: String,
    endpoint: String,
    hosts: BTreeMap<String, HostState>,
    slots: BTreeMap<ModuleId, Slot>,
    notes: Vec<HostNote>,
    reports: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    alive: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    _token: zenoh::liveliness::LivelinessToken,
    losses: BTreeMap<String, u32>,
}

/// A shared handle (the supervisor and its remote agent handles).
pub type Directory = Rc<RefCell<HostDirectory>>;

/// Why the hosts are not there.
#[derive(Debug, thiserror::Error)]
pub enum HostsError {
    /// zenoh failed.
    #[error(transparent)]
    Zenoh(#[from] RemoteError),
    /// A host the configuration names was refused.
    #[error("host `{host}` was refused: {reason}")]
    Refused {
        /// The host.
        host: String,
        /// Why.
        reason: String,
    },
    /// Hosts did not connect in time.
    #[error(
        "host(s) {} did not connect to {endpoint} within {after_s} s (start `mrm host --connect {endpoint} --name NAME` on each)",
        missing.join(", ")
    )]
    NotConnected {
        /// The hosts missing.
        missing: Vec<String>,
        /// The supervisor's endpoint.
        endpoint: String,
        /// The time waited, s.
        after_s: f64,
    },
}

impl HostDirectory {
    /// Starts listening for the daemons of `hosts` and the agents of `gates` (module -> host).
    pub fn new(
        session: Session,
        run_id: &str,
        endpoint: &str,
        placement: &[(String, JointGate)],
    ) -> Result<Directory, RemoteError> {
        let reports = session.declare_subscriber("mrm/host/*/report").wait().map_err(declare_error("host report subscriber"))?;
        let alive = session
            .liveliness()
            .declare_subscriber("mrm/host/*/alive/*")
            .history(true)
            .wait()
            .map_err(declare_error("host liveliness subscriber"))?;
        let token = session
            .liveliness()
            .declare_token(super::supervisor_key(run_id))
            .wait()
            .map_err(declare_error("supervisor token"))?;
        let mut hosts = BTreeMap::new();
        let mut slots = BTreeMap::new();
        for (host, gate) in placement {
            hosts.entry(host.clone()).or_insert_with(HostState::default);
            slots.insert(
                gate.module,
                Slot {
                    host: host.clone(),
                    gate: gate.clone(),
                    token: 0,
                    phase: Phase::Exited { status: 0, log_tail: String::new(), why: Some("not started".into()) },
                    spec: None,
                    bare: false,
                },
            );
        }
        Ok(Rc::new(RefCell::new(HostDirectory {
            session,
            run_id: run_id.to_string(),
            endpoint: endpoint.to_string(),
            hosts,
            slots,
            notes: Vec::new(),
            reports,
            alive,
            _token: token,
            losses: BTreeMap::new(),
        })))
    }

    /// Waits until every host is connected (welcomed), or fails.
    pub fn wait_for_hosts(&mut self, timeout: Duration) -> Result<(), HostsError> {
        let start = Instant::now();
        loop {
            self.poll();
            if let Some((host, reason)) = self.hosts.iter().find_map(|(h, s)| s.refused.clone().map(|r| (h.clone(), r))) {
                return Err(HostsError::Refused { host, reason });
            }
            let missing: Vec<String> = self.hosts.iter().filter(|(_, s)| s.hello.is_none()).map(|(h, _)| h.clone()).collect();
            if missing.is_empty() {
                return Ok(());
            }
            if start.elapsed() > timeout {
                return Err(HostsError::NotConnected {
                    missing,
                    endpoint: self.endpoint.clone(),
                    after_s: timeout.as_secs_f64(),
                });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Sends `order` to the welcomed daemon of `host`.
    fn send(&self, host: &str, order: &Order) {
        if let Some(hello) = self.hosts.get(host).and_then(|h| h.hello.as_ref()) {
            self.send_to(host, &hello.instance, order);
        }
    }

    /// Sends `order` to one daemon process.
    fn send_to(&self, host: &str, instance: &str, order: &Order) {
        if let Ok(text) = serde_json::to_string(order) {
            let _ = self.session.put(order_key(host, instance), text).wait();
        }
    }

    /// Drains reports and liveliness; answers hellos; sends waiting spawn orders.
    pub fn poll(&mut self) {
        while let Ok(Some(sample)) = self.reports.try_recv() {
            let Ok(report) = serde_json::from_slice::<Report>(&sample.payload().to_bytes()) else { continue };
            self.on_report(sample.key_expr().as_str(), report);
        }
        while let Ok(Some(sample)) = self.alive.try_recv() {
            let key = sample.key_expr().as_str();
            let Some((host, instance)) = key.strip_prefix("mrm/host/").and_then(|k| k.split_once("/alive/")) else { continue };
            if sample.kind() == SampleKind::Delete {
                self.host_lost(host.to_string(), instance);
            }
        }
    }

    fn on_report(&mut self, key: &str, report: Report) {
        let Some(host) = key.strip_prefix("mrm/host/").and_then(|k| k.strip_suffix("/report")).map(str::to_string) else {
            return;
        };
        match report {
            Report::Hello(hello) => self.on_hello(host, hello),
            // Below: a report counts only from the host its joint was placed on.
            Report::Spawned { joint, slot, token, pid } => {
                if let Some(s) = self.slots.get_mut(&ModuleId { joint, slot }).filter(|s| s.token == token && s.host == host) {
                    s.phase = Phase::Running(pid);
                }
            }
            Report::SpawnFailed { joint, slot, token, error } => {
                let module = ModuleId { joint, slot };
                if let Some(s) = self.slots.get_mut(&module).filter(|s| s.token == token && s.host == host) {
                    s.gate.token.store(0, Ordering::Release);
                    s.phase = Phase::Exited {
                        status: 1 << 8,
                        log_tail: error.clone(),
                        why: Some(format!("cannot start on {host}: {error}")),
                    };
                    self.notes.push(HostNote::SpawnFailed { host, module, error });
                }
            }
            Report::Exited { joint, slot, token, status, log_tail } => {
                if let Some(s) = self.slots.get_mut(&ModuleId { joint, slot }).filter(|s| s.token == token && s.host == host) {
                    s.gate.token.store(0, Ordering::Release);
                    s.phase = Phase::Exited { status, log_tail, why: None };
                }
            }
        }
    }

    fn on_hello(&mut self, host: String, hello: Hello) {
        // The instance becomes part of a key expression: 16 hex digits, nothing else (a `*`
        // would reach every daemon of the name).
        if hello.instance.len() != 16 || !hello.instance.bytes().all(|b| b.is_ascii_hexdigit()) {
            return;
        }
        // The key names the host (with certificates, the router lets only that host's
        // certificate publish on it); a hello that names another is not that host's.
        if hello.name != host {
            return;
        }
        let Some(state) = self.hosts.get_mut(&host) else { return };
        if let Some(current) = &state.hello {
            if current.instance == hello.instance {
                // A repeated hello of the welcomed daemon: it did not hear the welcome yet.
                let welcome = Order::Welcome { run_id: self.run_id.clone() };
                self.send_to(&host, &hello.instance, &welcome);
                return;
            }
            let reason = format!(
                "a daemon named `{host}` is already connected (pid {} on {}); this one is pid {} on {}",
                current.pid, current.hostname, hello.pid, hello.hostname
            );
            // Bounded: a flood of hellos from new pids is refused without growing the record.
            let full = state.duplicates_refused.len() >= MAX_REFUSED_RECORDED;
            if full || !state.duplicates_refused.insert((hello.pid, hello.hostname.clone())) {
                // Said once already: it waits as a standby.
                self.send_to(&host, &hello.instance, &Order::Refused { reason, retry: true });
                return;
            }
            self.send_to(&host, &hello.instance, &Order::Refused { reason: reason.clone(), retry: true });
            self.notes.push(HostNote::Refused { host, reason });
            return;
        }
        if hello.fingerprint != fingerprint() {
            let reason = format!(
                "protocol fingerprint {} ({}) differs from the supervisor's {} ({}): run the same mrm build on every host",
                hello.fingerprint,
                hello.version,
                fingerprint(),
                version()
            );
            state.refused = Some(reason.clone());
            self.send_to(&host, &hello.instance, &Order::Refused { reason: reason.clone(), retry: false });
            self.notes.push(HostNote::Refused { host, reason });
            return;
        }
        let same_clock = hello.boot_id == boot_id();
        state.hello = Some(hello.clone());
        state.refused = None;
        self.send(&host, &Order::Welcome { run_id: self.run_id.clone() });
        self.notes.push(HostNote::Connected { host: host.clone(), hello });
        let pending: Vec<ModuleId> =
            self.slots.iter().filter(|(_, s)| s.host == host && matches!(s.phase, Phase::Pending)).map(|(m, _)| *m).collect();
        for m in pending {
            let s = &self.slots[&m];
            s.gate.same_clock.store(same_clock, Ordering::Relaxed);
            let Some(spec) = s.spec.clone() else { continue };
            let key = super::seal::to_hex(&s.gate.incarnation_key(s.token));
            self.send(&host, &Order::Spawn { joint: m.joint, slot: m.slot, token: s.token, key, spec, bare: s.bare });
            self.slots.get_mut(&m).expect("slot").phase = Phase::Ordered;
        }
    }

    fn host_lost(&mut self, host: String, instance: &str) {
        let Some(state) = self.hosts.get_mut(&host) else { return };
        // Only the welcomed daemon's loss counts (a standby of the same name may come and go).
        if state.hello.as_ref().is_none_or(|h| h.instance != instance) {
            return;
        }
        state.hello = None;
        state.duplicates_refused.clear();
        *self.losses.entry(host.clone()).or_default() += 1;
        let mut joints = Vec::new();
        for (m, s) in self.slots.iter_mut().filter(|(_, s)| s.host == host) {
            if matches!(s.phase, Phase::Ordered | Phase::Running(_)) {
                s.gate.token.store(0, Ordering::Release);
                s.phase = Phase::Exited {
                    status: libc::SIGKILL,
                    log_tail: String::new(),
                    why: Some(format!("host `{host}` lost (daemon gone or link down beyond zenoh's lease)")),
                };
                joints.push(m.joint);
            }
        }
        joints.dedup();
        self.notes.push(HostNote::Lost { host, joints });
    }

    /// The notes since the last call.
    pub fn take_notes(&mut self) -> Vec<HostNote> {
        std::mem::take(&mut self.notes)
    }

    /// Starts a new incarnation of `module`'s agent (now, or when its host connects).
    pub fn spawn(&mut self, module: ModuleId, spec: &joint_agent::agent::AgentSpec, bare: bool) {
        let token = new_token(module.joint);
        let Some(s) = self.slots.get_mut(&module) else { return };
        s.token = token;
        s.spec = Some(Box::new(spec.clone()));
        s.bare = bare;
        s.gate.token.store(token, Ordering::Release);
        let host = s.host.clone();
        match self.hosts.get(&host).and_then(|h| h.hello.as_ref()) {
            Some(hello) => {
                s.gate.same_clock.store(hello.boot_id == boot_id(), Ordering::Relaxed);
                s.phase = Phase::Ordered;
                let key = super::seal::to_hex(&s.gate.incarnation_key(token));
                let order =
                    Order::Spawn { joint: module.joint, slot: module.slot, token, key, spec: Box::new(spec.clone()), bare };
                self.send(&host, &order);
            }
            None => s.phase = Phase::Pending,
        }
    }

    /// Sends `signal` to the current incarnation of `module`'s agent.
    pub fn signal(&self, module: ModuleId, signal: i32) {
        if let Some(s) = self.slots.get(&module).filter(|s| matches!(s.phase, Phase::Ordered | Phase::Running(_))) {
            let (joint, slot, run_id) = (module.joint, module.slot, self.run_id.clone());
            self.send(&s.host, &Order::Signal { run_id, joint, slot, token: s.token, signal });
        }
    }

    /// The exit status of `module`'s current incarnation, once it is gone.
    pub fn exit_status(&self, module: ModuleId) -> Option<ExitStatus> {
        match &self.slots.get(&module)?.phase {
            Phase::Exited { status, .. } => Some(ExitStatus::from_raw(*status)),
            _ => None,
        }
    }

    /// Whether `module`'s spawn order still waits for its host to connect.
    pub fn is_pending(&self, module: ModuleId) -> bool {
        self.slots.get(&module).is_some_and(|s| matches!(s.phase, Phase::Pending))
    }

    /// What to say about `module`'s exit: the host's log tail, or why it is gone.
    pub fn exit_detail(&self, module: ModuleId) -> String {
        match self.slots.get(&module).map(|s| &s.phase) {
            Some(Phase::Exited { why: Some(w), .. }) => w.clone(),
            Some(Phase::Exited { log_tail, .. }) => log_tail.clone(),
            _ => String::new(),
        }
    }

    /// The host of `module`.
    pub fn host_of(&self, module: ModuleId) -> &str {
        self.slots.get(&module).map(|s| s.host.as_str()).unwrap_or("")
    }

    /// The pid of `module`'s agent on its host, while it runs.
    pub fn pid(&self, module: ModuleId) -> Option<u32> {
        match self.slots.get(&module)?.phase {
            Phase::Running(p) => Some(p),
            _ => None,
        }
    }

    /// Each host: its name, how often it was lost, and the commands its joints' gateways refused.
    pub fn host_counters(&self) -> Vec<(String, u32, u64)> {
        self.hosts
            .keys()
            .map(|h| {
                let refused = self.slots.values().filter(|s| &s.host == h).map(|s| s.gate.refused.load(Ordering::Relaxed)).sum();
                (h.clone(), self.losses.get(h).copied().unwrap_or(0), refused)
            })
            .collect()
    }

    /// The session the directory talks on.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// Whether `host`'s daemon is connected and welcomed.
    pub fn connected(&self, host: &str) -> bool {
        self.hosts.get(host).is_some_and(|h| h.hello.is_some())
    }

    /// Tells every connected host that the run is over.
    pub fn end_run(&self) {
        for (host, s) in &self.hosts {
            if s.hello.is_some() {
                self.send(host, &Order::EndRun { run_id: self.run_id.clone() });
            }
        }
    }
}
