//! `mrm host`: the daemon of one machine that runs remote joint agents.
//!
//! It connects to a supervisor's endpoint (retrying until one listens), says hello with its
//! build's protocol fingerprint, and waits to be welcomed into a run (a welcome counts only
//! into a run whose supervisor's liveliness token it sees). Then it carries out the
//! supervisor's orders: it writes each agent's spec (sent whole over zenoh) under its work
//! directory, starts `mrm agent` from its own executable, reports each start and exit, and
//! sends the signals of process faults (kill, stall). It also answers the pings of `mrm bench
//! latency --transport zenoh` (the bare zenoh round trip). Agents die with the daemon
//! (`PR_SET_PDEATHSIG`), and when the run ends, or its supervisor's liveliness token
//! disappears, the daemon stops them and waits for the next run (`--once`: exits).
//!
//! | option | default | meaning |
//! |---|---|---|
//! | `--connect` | (required) | the supervisor's endpoint, e.g. `tls/10.0.0.1:7447` |
//! | `--certs` | none | this host's identity of `mrm certs` (`DIR/NAME`): mutual TLS, and the host's name is the certificate's; the agents get it too |
//! | `--name` | the certificate's name, else the machine's host name | the name `[[joint]] host` uses |
//! | `--zenoh-config` | none | a zenoh configuration file (TLS, access control); the agents get it too |
//! | `--insecure` | off | accept plain TCP to an address that is not loopback (no authentication either way) |
//! | `--work-dir` | `$TMPDIR/mrm-host-<name>` | specs and agent logs, per run |
//! | `--once` | off | exit after one run |
//! | `--allow NAME=COMMAND` | none | a module program this host may run for a joint whose config names `program = "NAME"` (repeatable); the daemon checks its declaration against the joint's `terms` before it runs it, and refuses (reports) any other name |

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

use super::session::{self, Role, declare_error};
use super::{
    Hello, ModuleId, Order, RemoteError, Report, alive_key, boot_id, fingerprint, order_key, report_key, valid_host_name, version,
};
use crate::run::spawn::RunChild;
use joint_agent::agent::AgentSpec;

/// Why a host could not start an agent it was ordered to (reported to the supervisor as
/// [`Report::SpawnFailed`]).
#[derive(Debug, thiserror::Error)]
enum StartError {
    /// The run's directory, the spec or the log file cannot be written.
    #[error("{}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    /// The daemon cannot find its own executable (`mrm agent` is started from it).
    #[error("own executable: {0}")]
    OwnExecutable(std::io::Error),
    /// The agent process cannot be started.
    #[error("cannot start {}: {source}", exe.display())]
    Spawn { exe: PathBuf, source: std::io::Error },
    /// The joint names a module program this host does not allow.
    #[error("host {host} has no module program `{entry}` in its allow list ({}); it never runs a command sent over the network", if allowed.is_empty() { "which is empty: mrm host --allow NAME=COMMAND".to_string() } else { format!("allowed: {}", allowed.join(", ")) })]
    NotAllowed { host: String, entry: String, allowed: Vec<String> },
    /// The allowed program does not declare what the joint's configuration lists.
    #[error("module program `{entry}` of host {host}: {why}")]
    Declaration { host: String, entry: String, why: String },
}

/// The options of `mrm host`.
#[derive(Clone, Debug)]
pub struct HostOptions {
    /// The supervisor's endpoint.
    pub connect: String,
    /// This host's name.
    pub name: Option<String>,
    /// What its sessions (and its agents') prove and trust: `--certs DIR/NAME`,
    /// `--zenoh-config`, `--insecure`.
    pub credentials: session::Credentials,
    /// Where specs and logs go.
    pub work_dir: Option<PathBuf>,
    /// Exit after one run.
    pub once: bool,
    /// `--allow NAME=COMMAND`: the module programs this host may run.
    pub allow: Vec<String>,
}

/// The machine's host name.
pub fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname NUL-terminates within it.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if rc != 0 {
        return "localhost".into();
    }
    let end = buf.iter().position(|b| *b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

struct Agent {
    token: u64,
    child: RunChild,
}

struct Daemon {
    opts: HostOptions,
    name: String,
    work_dir: PathBuf,
    session: Session,
    run_id: Option<String>,
    agents: BTreeMap<ModuleId, Agent>,
    /// Refused because a connected daemon holds this name: keep saying hello.
    standby: bool,
    /// This process's random id (orders come on its own key).
    instance: String,
    /// `--allow`: entry name -> argv.
    allow: BTreeMap<String, Vec<String>>,
    /// The runs whose supervisor's liveliness token is there (at most
    /// [`MAX_SUPERVISORS_SEEN`]): a welcome needs its run's.
    supervisors: std::collections::BTreeSet<String>,
}

/// How many live supervisor tokens the daemon keeps track of (peers on an unauthenticated
/// endpoint could declare any number).
const MAX_SUPERVISORS_SEEN: usize = 256;

/// How long a welcome waits for its supervisor's liveliness token to be seen (the supervisor
/// declares it before it welcomes anyone; the daemon's subscriber hears of it shortly after
/// connecting).
const SUPERVISOR_TOKEN_WAIT: Duration = Duration::from_secs(3);

/// Runs the daemon until it is refused, interrupted, or (`--once`) its run ends.
pub fn main(opts: HostOptions) -> ExitCode {
    mrm_protocol::wait::install_termination_handler();
    // With certificates the host is who its certificate names: the supervisor's access
    // control lets that name's keys only through.
    let certified = match &opts.credentials.certs {
        Some(dir) => match super::certs::Identity::open_as_supervisor(dir, false) {
            Ok(identity) => Some(identity.name),
            Err(e) => {
                eprintln!("error: --certs: {e}");
                return ExitCode::from(2);
            }
        },
        None => None,
    };
    if let (Some(given), Some(certified)) = (&opts.name, &certified)
        && given != certified
    {
        eprintln!(
            "error: --name {given}: the certificate of --certs names host `{certified}` (the supervisor admits a host \
             under its certificate's name only)"
        );
        return ExitCode::from(2);
    }
    let name = certified.or_else(|| opts.name.clone()).unwrap_or_else(hostname);
    if !valid_host_name(&name) {
        eprintln!("error: host name `{name}`: use 1 to 64 of A-Z a-z 0-9 - _ . (give one with --name)");
        return ExitCode::from(2);
    }
    let work_dir = opts.work_dir.clone().unwrap_or_else(|| default_work_dir(&name));
    if let Err(e) = std::fs::create_dir_all(&work_dir).and_then(|()| private(&work_dir)) {
        eprintln!("error: {}: {e}", work_dir.display());
        return ExitCode::from(2);
    }
    let allow = match allow_list(&opts.allow) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    for (entry, argv) in &allow {
        eprintln!("host {name}: may run module program `{entry}`: {}", argv.join(" "));
    }
    let session = match connect(&opts) {
        Ok(Some(s)) => s,
        Ok(None) => return ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let instance = format!("{:016x}", super::new_token(std::process::id() as usize));
    let mut d = Daemon {
        opts,
        name,
        work_dir,
        session,
        run_id: None,
        agents: BTreeMap::new(),
        standby: false,
        instance,
        allow,
        supervisors: Default::default(),
    };
    match d.serve() {
        Ok(code) => code,
        Err(e) => {
            d.stop_agents(false);
            eprintln!("error: host {}: {e}", d.name);
            ExitCode::from(1)
        }
    }
}

/// Agents one daemon runs at most (one per joint of a run and one per twin).
const MAX_AGENTS: usize = 2 * crate::config::MAX_JOINTS;

/// Makes `dir` readable by this user only (specs and logs of the daemon's agents).
fn private(dir: &std::path::Path) -> std::io::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
}

/// The `--allow NAME=COMMAND` entries, resolved against the working directory.
fn allow_list(entries: &[String]) -> Result<BTreeMap<String, Vec<String>>, String> {
    let cwd = std::env::current_dir().map_err(|e| format!("working directory: {e}"))?;
    let mut allow = BTreeMap::new();
    for e in entries {
        let Some((name, command)) = e.split_once('=') else {
            return Err(format!("--allow {e}: expected NAME=COMMAND"));
        };
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
            return Err(format!("--allow {e}: `{name}` is not an entry name (letters, digits, `_`, `-`)"));
        }
        let argv = crate::config::allow_list_command(command, &cwd).map_err(|why| format!("--allow {e}: {why}"))?;
        if allow.insert(name.to_string(), argv).is_some() {
            return Err(format!("--allow {e}: `{name}` is given twice"));
        }
    }
    Ok(allow)
}

/// Opens the client session, retrying every 500 ms until the supervisor listens (`None`:
/// interrupted while waiting).
fn connect(opts: &HostOptions) -> Result<Option<Session>, RemoteError> {
    let mut said: Option<Instant> = None;
    loop {
        match session::open(Role::Connect, &opts.connect, &opts.credentials, None) {
            Ok(s) => return Ok(Some(s)),
            Err(RemoteError::Open { message, .. }) => {
                // Once, then every 30 s: the last reason zenoh gave (refused, TLS...).
                if said.is_none_or(|t| t.elapsed() > Duration::from_secs(30)) {
                    eprintln!("waiting for a supervisor at {} ... ({message})", opts.connect);
                    said = Some(Instant::now());
                }
            }
            Err(e) => return Err(e),
        }
        for _ in 0..10 {
            if mrm_protocol::wait::termination_requested() {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Daemon {
    fn report(&self, r: &Report) {
        if let Ok(text) = serde_json::to_string(r) {
            let _ = self.session.put(report_key(&self.name), text).wait();
        }
    }

    fn hello(&self) -> Hello {
        Hello {
            name: self.name.clone(),
            fingerprint: fingerprint(),
            version: version(),
            pid: std::process::id(),
            hostname: hostname(),
            boot_id: boot_id(),
            instance: self.instance.clone(),
        }
    }

    fn serve(&mut self) -> Result<ExitCode, RemoteError> {
        let _alive = self
            .session
            .liveliness()
            .declare_token(alive_key(&self.name, &self.instance))
            .wait()
            .map_err(declare_error("host token"))?;
        // The bare zenoh round trip of `mrm bench latency --transport zenoh`: every ping comes
        // straight back from zenoh's receive thread, nothing else on the path.
        let pong = self
            .session
            .declare_publisher(super::pong_key(&self.name))
            .express(true)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(declare_error("pong publisher"))?;
        let _ping = self
            .session
            .declare_subscriber(super::ping_key(&self.name))
            .callback(move |sample| {
                let _ = pong.put(sample.payload().clone()).wait();
            })
            .wait()
            .map_err(declare_error("ping subscriber"))?;
        let orders = self
            .session
            .declare_subscriber(order_key(&self.name, &self.instance))
            .wait()
            .map_err(declare_error("order subscriber"))?;
        // With history: the supervisor's token is declared before any daemon connects, and a
        // subscriber that never saw it would not hear of its loss either.
        let supervisors = self
            .session
            .liveliness()
            .declare_subscriber("mrm/run/*/supervisor")
            .history(true)
            .wait()
            .map_err(declare_error("supervisor liveliness subscriber"))?;
        eprintln!("host {} connected to {} ({}, protocol {})", self.name, self.opts.connect, version(), fingerprint());
        let mut last_hello = Instant::now() - Duration::from_secs(10);
        loop {
            if mrm_protocol::wait::termination_requested() {
                self.stop_agents(true);
                return Ok(ExitCode::SUCCESS);
            }
            if self.run_id.is_none() && last_hello.elapsed() > Duration::from_millis(500) {
                self.report(&Report::Hello(self.hello()));
                last_hello = Instant::now();
            }
            if let Ok(Some(sample)) = orders.recv_timeout(Duration::from_millis(5)) {
                match serde_json::from_slice::<Order>(&sample.payload().to_bytes()) {
                    Ok(order) => {
                        if let Order::Welcome { run_id } = &order {
                            // Its supervisor's token may not have reached this daemon yet.
                            let deadline = Instant::now() + SUPERVISOR_TOKEN_WAIT;
                            while !self.supervisors.contains(run_id) && Instant::now() < deadline {
                                if let Ok(Some(s)) = supervisors.recv_timeout(Duration::from_millis(20))
                                    && let Some(code) = self.on_supervisor(&s)
                                {
                                    return Ok(code);
                                }
                            }
                        }
                        if let Some(code) = self.on_order(order) {
                            return Ok(code);
                        }
                    }
                    Err(e) => eprintln!("warning: host {}: an order that does not parse: {e}", self.name),
                }
            }
            while let Ok(Some(s)) = supervisors.try_recv() {
                if let Some(code) = self.on_supervisor(&s) {
                    return Ok(code);
                }
            }
            self.reap();
        }
    }

    /// Keeps track of the supervisors' liveliness tokens; the loss of this run's stops its
    /// agents. `Some(code)` ends the daemon (`--once`).
    fn on_supervisor(&mut self, s: &zenoh::sample::Sample) -> Option<ExitCode> {
        let run = s.key_expr().as_str().strip_prefix("mrm/run/").and_then(|k| k.strip_suffix("/supervisor"))?;
        if s.kind() == SampleKind::Put {
            if self.supervisors.len() < MAX_SUPERVISORS_SEEN {
                self.supervisors.insert(run.to_string());
            }
            return None;
        }
        self.supervisors.remove(run);
        if Some(run) == self.run_id.as_deref() {
            eprintln!("host {}: the supervisor of run {run} is gone; stopping its agents", self.name);
            self.stop_agents(false);
            self.run_id = None;
            if self.opts.once {
                return Some(ExitCode::from(1));
            }
        }
        None
    }

    /// Carries out one order; `Some(code)` ends the daemon.
    fn on_order(&mut self, order: Order) -> Option<ExitCode> {
        match order {
            Order::Welcome { run_id } => {
                // The run id names a directory under the work directory: a run id and nothing
                // else (no `/`, `..`, absolute paths, over-long names).
                if let Err(e) = mrm_protocol::names::RunIdentity::parse(&run_id) {
                    eprintln!("host {}: welcome refused: {e}", self.name);
                    return None;
                }
                // A welcome into a run whose supervisor is not there (its liveliness token,
                // declared before any welcome) came from someone else.
                if !self.supervisors.contains(&run_id) {
                    eprintln!(
                        "host {}: welcome into run {run_id} refused: no supervisor of that run is there (its liveliness token {} was not seen)",
                        self.name,
                        super::supervisor_key(&run_id)
                    );
                    return None;
                }
                if self.run_id.as_deref() != Some(run_id.as_str()) && self.agents.is_empty() {
                    eprintln!("host {}: joined run {run_id}", self.name);
                    self.run_id = Some(run_id);
                    self.standby = false;
                }
            }
            Order::Refused { reason, retry } => {
                if self.run_id.is_none() && !retry {
                    eprintln!("error: host {} refused by the supervisor: {reason}", self.name);
                    return Some(ExitCode::from(3));
                }
                if self.run_id.is_none() && !self.standby {
                    eprintln!("host {}: {reason}; waiting as a standby", self.name);
                    self.standby = true;
                }
            }
            Order::Spawn { joint, slot, token, key, spec, bare } => {
                self.spawn(ModuleId { joint, slot }, token, &key, &spec, bare)
            }
            Order::Signal { run_id, joint, slot, token, signal } => {
                if self.run_id.as_deref() != Some(run_id.as_str()) {
                    eprintln!("host {}: signal for run {run_id} refused: this host is not in it", self.name);
                    return None;
                }
                // Only the signals of process faults and shutdown.
                let allowed = [libc::SIGKILL, libc::SIGSTOP, libc::SIGCONT, libc::SIGTERM, libc::SIGINT];
                if !allowed.contains(&signal) {
                    eprintln!("host {}: signal {signal} for joint {joint} refused", self.name);
                    return None;
                }
                if let Some(a) = self.agents.get(&ModuleId { joint, slot }).filter(|a| a.token == token) {
                    a.child.signal(signal);
                }
            }
            Order::EndRun { run_id } => {
                if self.run_id.as_deref() == Some(run_id.as_str()) {
                    self.stop_agents(true);
                    self.run_id = None;
                    eprintln!("host {}: run {run_id} ended", self.name);
                    if self.opts.once {
                        return Some(ExitCode::SUCCESS);
                    }
                }
            }
        }
        None
    }

    fn spawn(&mut self, module: ModuleId, token: u64, key: &str, spec: &AgentSpec, bare: bool) {
        let (joint, slot) = (module.joint, module.slot);
        let failed = |error: String| Report::SpawnFailed { joint, slot, token, error };
        // An order that cannot be carried out is reported, never dropped silently.
        let run_id = match &self.run_id {
            None => return self.report(&failed("this host is not in a run (no welcome yet)".to_string())),
            Some(r) if *r != spec.run_id || spec.joint != joint || spec.module_slot != slot => {
                let error = format!(
                    "the spawn order is for run {} {}, this host is in run {r}",
                    spec.run_id,
                    ModuleId { joint: spec.joint, slot: spec.module_slot }
                );
                return self.report(&failed(error));
            }
            Some(r) => r.clone(),
        };
        if super::seal::from_hex(key).is_none() {
            return self.report(&failed("the spawn order's key is not 64 hex digits".to_string()));
        }
        if self.agents.len() >= MAX_AGENTS && !self.agents.contains_key(&module) {
            return self.report(&failed(format!("this host runs {MAX_AGENTS} agents already")));
        }
        if let Some(mut old) = self.agents.remove(&module) {
            old.child.signal(libc::SIGKILL);
            let s = old.child.stop(Duration::from_secs(1));
            self.report(&Report::Exited { joint, slot, token: old.token, status: raw(s), log_tail: old.child.log_tail(8) });
        }
        match self.start(&run_id, module, key, spec, bare) {
            Ok(child) => {
                self.report(&Report::Spawned { joint, slot, token, pid: child.pid() });
                self.agents.insert(module, Agent { token, child });
            }
            Err(error) => self.report(&failed(error.to_string())),
        }
    }

    /// Writes the spec and starts `mrm agent` on it, its output to `logs/agent-<joint>.log`
    /// (a twin's: `logs/agent-<joint>b.log`).
    fn start(&self, run_id: &str, module: ModuleId, key: &str, spec: &AgentSpec, bare: bool) -> Result<RunChild, StartError> {
        let dir = self.work_dir.join(run_id);
        let logs = dir.join("logs");
        std::fs::create_dir_all(&logs).map_err(|source| StartError::Write { path: logs.clone(), source })?;
        private(&dir).map_err(|source| StartError::Write { path: dir.clone(), source })?;
        let spec_path = dir.join(format!("joint_{}.json", module.chunk()));
        let text = serde_json::to_string_pretty(spec).expect("an agent spec serialises");
        std::fs::write(&spec_path, text).map_err(|source| StartError::Write { path: spec_path.clone(), source })?;
        let program = match &spec.module_program {
            None => None,
            Some(entry) => {
                let Some(argv) = self.allow.get(entry) else {
                    return Err(StartError::NotAllowed {
                        host: self.name.clone(),
                        entry: entry.clone(),
                        allowed: self.allow.keys().cloned().collect(),
                    });
                };
                crate::config::declared_as(argv, &spec.controller_params, &spec.module_terms)
                    .map_err(|why| StartError::Declaration { host: self.name.clone(), entry: entry.clone(), why })?;
                Some(serde_json::to_string(argv).expect("an argv serialises"))
            }
        };
        let exe = std::env::current_exe().map_err(StartError::OwnExecutable)?;
        let spec_arg = spec_path.display().to_string();
        let credentials = &self.opts.credentials;
        let config_arg = credentials.zenoh_config.as_ref().map(|p| p.display().to_string());
        let certs_arg = credentials.certs.as_ref().map(|p| p.display().to_string());
        // The key goes through the environment, not the argv (which any user can read).
        let mut args = vec!["agent", "--spec", spec_arg.as_str(), "--zenoh-connect", self.opts.connect.as_str()];
        if let Some(c) = &config_arg {
            args.extend(["--zenoh-config", c.as_str()]);
        }
        if let Some(c) = &certs_arg {
            args.extend(["--certs", c.as_str()]);
        }
        if credentials.insecure {
            args.push("--insecure");
        }
        if bare {
            args.push("--bare");
        }
        if let Some(p) = &program {
            args.extend(["--module-program", p.as_str()]);
        }
        let envs = [(super::seal::KEY_ENV, key)];
        let name = module.process_name();
        RunChild::spawn(&name, &exe, &args, &envs, &logs.join(format!("{name}.log")), None)
            .map_err(|source| StartError::Spawn { exe, source })
    }

    /// Reports the agents that exited.
    fn reap(&mut self) {
        let exited: Vec<ModuleId> = self.agents.iter_mut().filter_map(|(m, a)| a.child.poll().map(|_| *m)).collect();
        for m in exited {
            let a = self.agents.remove(&m).expect("agent");
            let status = a.child.exited.map(raw).unwrap_or(0);
            let log_tail = a.child.log_tail(8);
            self.report(&Report::Exited { joint: m.joint, slot: m.slot, token: a.token, status, log_tail });
        }
    }

    /// Stops every agent (continued first, in case a stall fault stopped it), reporting the
    /// exits if `report`.
    fn stop_agents(&mut self, report: bool) {
        for a in self.agents.values() {
            a.child.signal(libc::SIGCONT);
            a.child.signal(libc::SIGTERM);
        }
        let agents = std::mem::take(&mut self.agents);
        for (m, mut a) in agents {
            let s = a.child.stop(Duration::from_secs(5));
            if report {
                let (joint, slot, log_tail) = (m.joint, m.slot, a.child.log_tail(8));
                self.report(&Report::Exited { joint, slot, token: a.token, status: raw(s), log_tail });
            }
        }
    }
}

fn raw(s: std::process::ExitStatus) -> i32 {
    use std::os::unix::process::ExitStatusExt;
    s.into_raw()
}

/// The work directory a daemon named `name` uses by default.
pub fn default_work_dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("mrm-host-{name}"))
}
