//! The zenoh side of a distributed run with remote joints: the listening session, the host
//! directory and the gateway (`crate::remote`), owned by the supervisor for the run.

use std::time::Duration;

use joint_agent::agent::AgentSpec;
use mrm_protocol::names::RunIdentity;
use plant_sim::runtime::PlantRunSpec;

use super::RunFailure;
use super::Specs;
use super::events::EventLog;
use super::proc::Proc;
use super::summary::RemoteHost;
use crate::remote::ModuleId;
use crate::remote::gateway::{Gateway, GatewayWait, JointGate};
use crate::remote::hosts::{Directory, HostDirectory, HostNote};
use crate::remote::session::{self, Role};
use mrm_protocol::ModuleSlot;
use mrm_protocol::events::RunEvent;

/// The zenoh side of one run.
pub(super) struct RemoteSide {
    _session: zenoh::Session,
    hosts: Directory,
    gates: Vec<JointGate>,
    gateway: Option<Gateway>,
    placement: Vec<(ModuleId, String)>,
    protection: session::Protection,
}

impl RemoteSide {
    /// Listens on `runtime.listen` and waits (`runtime.startup_timeout_s`) for every host the
    /// configuration names.
    pub fn open(run: &RunIdentity, specs: &Specs, log: &mut EventLog) -> Result<RemoteSide, RunFailure> {
        let p = &specs.placement;
        let endpoint = p.listen.clone().ok_or_else(|| RunFailure::Hosts("no `runtime.listen` endpoint".into()))?;
        let placement = p.remote_modules();
        for (m, _) in &placement {
            session::check_spawn_order(m.joint, specs.module_spec(*m), specs.plant.bare_transport)
                .map_err(|e| RunFailure::Hosts(e.to_string()))?;
        }
        let protection = session::protection(&endpoint, &p.credentials).map_err(|e| RunFailure::Hosts(e.to_string()))?;
        if protection == session::Protection::Insecure {
            eprintln!(
                "warning: {endpoint} is plain TCP on an address other machines reach (--insecure): anyone who reaches \
                 the port can pose as a host and steer the joints; `mrm certs` and a tls/ endpoint close it"
            );
        }
        let mut plan = session::AccessPlan { run_id: Some(run.id().to_string()), hosts: Vec::new() };
        for (m, h) in &placement {
            match plan.hosts.iter_mut().find(|(name, _)| name == h) {
                Some((_, Some(modules))) => modules.push(*m),
                _ => plan.hosts.push((h.clone(), Some(vec![*m]))),
            }
        }
        let session =
            session::open(Role::Listen, &endpoint, &p.credentials, Some(&plan)).map_err(|e| RunFailure::Hosts(e.to_string()))?;
        let gates: Vec<JointGate> = placement.iter().map(|(m, _)| JointGate::new(*m)).collect();
        let with_gates: Vec<(String, JointGate)> =
            placement.iter().zip(&gates).map(|((_, h), g)| (h.clone(), g.clone())).collect();
        let hosts = HostDirectory::new(session.clone(), run.id(), &endpoint, &with_gates)
            .map_err(|e| RunFailure::Hosts(e.to_string()))?;
        let mut names: Vec<String> = placement.iter().map(|(_, h)| h.clone()).collect();
        names.sort();
        names.dedup();
        log.supervisor(RunEvent::Listening {
            endpoint: endpoint.clone(),
            protection: Some(protection),
            hosts: names,
            joints: (placement.iter().filter(|(m, _)| m.slot == ModuleSlot::A)).map(|(m, _)| m.joint).collect(),
        });
        let side = RemoteSide { _session: session, hosts, gates, gateway: None, placement, protection };
        let waited = side.hosts.borrow_mut().wait_for_hosts(Duration::from_secs_f64(specs.plant.startup_timeout_s));
        side.log_notes(log);
        waited.map_err(|e| RunFailure::Hosts(e.to_string()))?;
        Ok(side)
    }

    /// Starts the gateway of every remote joint (the plant's services exist).
    pub fn start_gateway(&mut self, run: &RunIdentity, plant: &PlantRunSpec) -> Result<(), RunFailure> {
        let wait = GatewayWait {
            strategy: plant.wait,
            spin_us: plant.spin_us,
            startup: Duration::from_secs_f64(plant.startup_timeout_s),
        };
        let session = self.hosts.borrow().session().clone();
        self.gateway = Some(Gateway::start(run, &session, &self.gates, wait).map_err(|e| RunFailure::Hosts(e.to_string()))?);
        Ok(())
    }

    /// Orders `module`'s agent from its host, if it is remote.
    pub fn spawn(&self, module: ModuleId, spec: &AgentSpec, bare: bool) -> Option<Proc> {
        self.placement.iter().find(|(m, _)| *m == module)?;
        self.hosts.borrow_mut().spawn(module, spec, bare);
        Some(Proc::Remote { name: module.process_name(), module, hosts: self.hosts.clone() })
    }

    /// Writes what happened to the hosts since the last call.
    pub fn log_notes(&self, log: &mut EventLog) {
        let notes = {
            let mut h = self.hosts.borrow_mut();
            h.poll();
            h.take_notes()
        };
        for n in notes {
            let e = match n {
                HostNote::Connected { host, hello } => RunEvent::HostConnected {
                    host,
                    pid: hello.pid,
                    machine: hello.hostname,
                    version: hello.version,
                    fingerprint: hello.fingerprint,
                },
                HostNote::Refused { host, reason } => {
                    tracing::warn!(host = %host, "host refused: {reason}");
                    RunEvent::HostRefused { host, reason }
                }
                HostNote::Lost { host, joints } => {
                    tracing::warn!(host = %host, ?joints, "host lost: session ended (daemon gone or link down)");
                    RunEvent::HostLost { host, joints }
                }
                HostNote::SpawnFailed { host, module, error } => RunEvent::ProcessDied {
                    process: module.process_name(),
                    joint: Some(module.joint),
                    status: error,
                    place: Some(format!("host {host}")),
                },
            };
            log.supervisor(e);
        }
    }

    /// Ends the run on every host (after the agents were stopped) and stops the gateway.
    pub fn end(mut self, log: &mut EventLog) -> Vec<RemoteHost> {
        self.gateway = None;
        self.hosts.borrow().end_run();
        self.log_notes(log);
        let h = self.hosts.borrow();
        h.host_counters()
            .into_iter()
            .map(|(name, losses, refused)| RemoteHost {
                joints: self.joints_on(&name, ModuleSlot::A),
                standby_joints: self.joints_on(&name, ModuleSlot::B),
                connected_at_end: h.connected(&name),
                name,
                losses,
                refused_commands: refused,
                protection: Some(self.protection),
            })
            .collect()
    }

    /// The joints whose module in `slot` runs on `host`.
    fn joints_on(&self, host: &str, slot: ModuleSlot) -> Vec<usize> {
        self.placement.iter().filter(|(m, h)| h == host && m.slot == slot).map(|(m, _)| m.joint).collect()
    }
}
