//! The specs each process of a run is given (`spec/plant.json`, `spec/joint_<i>.json`) and where
//! each joint's agent runs, derived from a validated configuration.

use std::path::Path;

use joint_agent::agent::AgentSpec;
use mrm_protocol::names::RunIdentity;
use plant_sim::runtime::PlantRunSpec;

use crate::config::Loaded;

/// The specs every process is given.
#[derive(Clone)]
pub struct Specs {
    /// The plant's.
    pub plant: PlantRunSpec,
    /// One per joint (its module slot a).
    pub agents: Vec<AgentSpec>,
    /// Per joint with a hot standby: its module slot b's (the twin at the start).
    pub twins: Vec<Option<AgentSpec>>,
    /// Where the agents run (`[[joint]] host`, `runtime.listen`, `[runtime.zenoh]`).
    pub placement: Placement,
}

impl Specs {
    /// The spec of `module`: a joint's (slot a) or its twin's (slot b).
    ///
    /// # Panics
    /// For slot b of a joint without a hot standby.
    #[cfg(feature = "zenoh")]
    pub fn module_spec(&self, module: crate::remote::ModuleId) -> &AgentSpec {
        match module.slot {
            mrm_protocol::ModuleSlot::A => &self.agents[module.joint],
            mrm_protocol::ModuleSlot::B => self.twins[module.joint].as_ref().expect("a twin spec for a standby joint"),
        }
    }
}

/// Where each joint's agent runs.
#[derive(Clone, Debug, Default)]
pub struct Placement {
    /// Per joint: the host daemon's name, or `None` for this machine.
    pub hosts: Vec<Option<String>>,
    /// Per joint: the host daemon that runs its hot standby twin, or `None` (this machine, or
    /// no twin).
    pub twin_hosts: Vec<Option<String>>,
    /// Per joint: the module program that runs instead of the built-in agent.
    pub programs: Vec<Option<Vec<String>>>,
    /// The endpoint the supervisor listens on.
    pub listen: Option<String>,
    /// What the supervisor's zenoh session proves and trusts (paths absolute).
    #[cfg(feature = "zenoh")]
    pub credentials: crate::remote::session::Credentials,
}

impl Placement {
    /// Whether any joint module (a joint's or a twin's) is remote.
    pub fn any_remote(&self) -> bool {
        self.hosts.iter().chain(&self.twin_hosts).any(Option::is_some)
    }

    /// The host of each remote module, in joint order (a joint's module before its twin).
    #[cfg(feature = "zenoh")]
    pub fn remote_modules(&self) -> Vec<(crate::remote::ModuleId, String)> {
        use mrm_protocol::ModuleSlot;
        let slot = |hosts: &[Option<String>], slot: ModuleSlot| -> Vec<(crate::remote::ModuleId, String)> {
            let on = |(joint, h): (usize, &Option<String>)| h.clone().map(|h| (crate::remote::ModuleId { joint, slot }, h));
            hosts.iter().enumerate().filter_map(on).collect()
        };
        let mut modules = slot(&self.hosts, ModuleSlot::A);
        modules.extend(slot(&self.twin_hosts, ModuleSlot::B));
        modules.sort();
        modules
    }
}

/// Derives the process specs of a validated configuration.
pub fn specs(loaded: &Loaded, run: &RunIdentity, dir: &Path, bare: bool) -> Specs {
    let c = &loaded.config;
    let ticks = (c.run.duration_s * c.run.control_rate_hz).round() as u64;
    let wait = c.runtime.wait_strategy();
    let plant = PlantRunSpec {
        run_id: run.id().to_string(),
        plant: loaded.plant.clone(),
        joint_names: loaded.joints.iter().map(|j| j.name.clone()).collect(),
        references: loaded.joints.iter().map(|j| j.reference).collect(),
        terms: loaded.joints.iter().map(|j| j.terms()).collect(),
        mode: c.run.mode,
        ticks,
        wait,
        spin_us: c.runtime.spin_us,
        watchdog_ms: c.runtime.watchdog_ms,
        startup_timeout_s: c.runtime.startup_timeout_s,
        fallback: c.runtime.fallback,
        reject_above_limit_factor: c.runtime.reject_above_limit_factor,
        out_dir: dir.to_path_buf(),
        warm_restart: c.runtime.warm_restart,
        faults: loaded.faults.clone(),
        bare_transport: bare,
        timestamps: c.runtime.timestamps,
        latency_interval_s: c.runtime.latency_interval_s,
        rt: c.runtime.rt.clone(),
        record: c.record,
        standby: if loaded.joints.iter().any(|j| j.standby) && !bare {
            loaded.joints.iter().map(|j| j.standby).collect()
        } else {
            Vec::new()
        },
    };
    let agents = loaded
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| AgentSpec {
            run_id: run.id().to_string(),
            joint: i,
            name: j.name.clone(),
            params: j.params,
            variant: j.variant,
            control_period_s: 1.0 / c.run.control_rate_hz,
            wait,
            spin_us: c.runtime.spin_us,
            startup_timeout_s: c.runtime.startup_timeout_s,
            faults: loaded
                .faults
                .faults
                .iter()
                .filter(|f| {
                    f.joint == i
                        && f.kind == mrm_protocol::faults::FaultKind::Corrupt
                        && f.target == mrm_protocol::faults::FaultTarget::Active
                })
                .copied()
                .collect(),
            timestamps: c.runtime.timestamps,
            rt: c.runtime.rt.clone(),
            controller_params: j.program.as_ref().map(|p| p.params.clone()).unwrap_or_default(),
            protocol_fingerprint: mrm_protocol::module::ModuleDeclaration::this_fingerprint(),
            module_program: j.program.as_ref().and_then(|p| p.host_entry.clone()),
            module_terms: j
                .program
                .as_ref()
                .filter(|p| p.host_entry.is_some())
                .map(|p| p.declaration.terms.clone())
                .unwrap_or_default(),
            module_slot: mrm_protocol::ModuleSlot::A,
            await_restore: j.standby && !bare,
        })
        .collect::<Vec<AgentSpec>>();
    // A twin is the same module in slot b, injecting the corruptions that target the standby.
    let twins = agents
        .iter()
        .zip(&plant.standby)
        .map(|(a, hot)| {
            hot.then(|| AgentSpec {
                module_slot: mrm_protocol::ModuleSlot::B,
                faults: loaded
                    .faults
                    .faults
                    .iter()
                    .filter(|f| {
                        f.joint == a.joint
                            && f.kind == mrm_protocol::faults::FaultKind::Corrupt
                            && f.target == mrm_protocol::faults::FaultTarget::Standby
                    })
                    .copied()
                    .collect(),
                ..a.clone()
            })
        })
        .collect();
    #[cfg(feature = "zenoh")]
    let base = loaded.path.parent().unwrap_or(Path::new("."));
    let placement = Placement {
        hosts: c.joints.iter().map(|j| j.host.clone()).collect(),
        twin_hosts: (c.joints.iter().enumerate())
            .map(|(i, j)| j.standby_host.clone().filter(|_| plant.standby.get(i) == Some(&true)))
            .collect(),
        programs: loaded
            .joints
            .iter()
            .map(|j| j.program.as_ref().filter(|p| p.host_entry.is_none()).map(|p| p.argv.clone()))
            .collect(),
        listen: c.runtime.listen.clone(),
        #[cfg(feature = "zenoh")]
        credentials: c.runtime.zenoh.credentials(base),
    };
    Specs { plant, agents, twins, placement }
}
