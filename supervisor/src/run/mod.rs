//! `mrm run`: one run of a configuration, distributed (a plant process and one agent process
//! per joint over iceoryx2) or in-process (the same plant engine and controllers, no IPC).
//!
//! The run directory (`--out DIR`, else `runs/<timestamp>-<name>/`) receives:
//! `config.toml` (resolved), `spec/` (what each process was given), `ticks.bin` and `ticks.csv`
//! (the per-tick log, simulated quantities only), `events.jsonl`, `plant_summary.json`,
//! `summary.json`, and `logs/` (each child's output).

mod checks;
mod csv_beside;
pub(crate) use csv_beside::idle_priority;
mod distributed;
pub mod failure;
mod proc;
#[cfg(feature = "zenoh")]
mod remote_side;
pub use failure::RunFailure;
pub mod events;
pub mod fault_metrics;
mod in_process;
pub mod policy;
pub mod spawn;
mod specs;
pub use specs::{Placement, Specs, specs};
pub mod summary;

use std::path::{Path, PathBuf};
use std::time::Instant;

use mrm_protocol::RunMode;
use mrm_protocol::faults::RestartPolicy;
use mrm_protocol::names::RunIdentity;
use mrm_protocol::record::CsvMode;
use mrm_protocol::wait::WaitStrategy;
use plant_sim::runtime::process::{PlantSummary, write_atomic};

use crate::clean::{self, RunLock};
use crate::config::{self, ConfigError, Loaded};
use events::EventLog;
use mrm_protocol::events::RunEvent;
use summary::Summary;

/// Command-line overrides and options of a run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Run directory (must not exist or be empty).
    pub out: Option<PathBuf>,
    /// Where `runs/<timestamp>-<name>/` directories go.
    pub runs_root: Option<PathBuf>,
    /// Override of `run.duration_s`.
    pub duration_s: Option<f64>,
    /// Override of `run.mode`.
    pub mode: Option<RunMode>,
    /// Override of `run.seed`.
    pub seed: Option<u64>,
    /// Override of `runtime.wait`.
    pub wait: Option<WaitStrategy>,
    /// Run plant and controllers in this process, without IPC.
    pub in_process: bool,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
    /// The executable that serves `mrm plant` / `mrm agent` (default: this one).
    pub exe: Option<PathBuf>,
    /// Bare transport (no physics, no controller): the transport benchmark.
    pub bare_transport: bool,
    /// Extra faults, `--fault SPEC` (docs/faults.md).
    pub faults: Vec<String>,
    /// Override of `supervision.policy` (and every joint's).
    pub restart: Option<RestartPolicy>,
    /// Skip the reference runs (fault-free for faults, collision-free for collisions).
    pub no_reference: bool,
    /// Write no `ticks.csv` (the benchmarks measure the control loop alone).
    pub no_csv: bool,
    /// Ask for real-time scheduling ([`mrm_protocol::rt::RtRequest::recommended`]) unless the
    /// config has a `[runtime.rt]` of its own.
    pub rt: bool,
    /// Override of `runtime.timestamps`.
    pub timestamps: Option<bool>,
    /// Override of `run.control_rate_hz`.
    pub control_rate_hz: Option<f64>,
    /// Override of `runtime.listen`.
    pub listen: Option<String>,
    /// Override of `runtime.zenoh.certs` (absolute).
    pub certs: Option<PathBuf>,
    /// Sets `runtime.zenoh.insecure`.
    pub insecure: bool,
    /// Serve the run live to viewers (`--view`).
    pub view: Option<crate::viewer::live::ViewOptions>,
}

/// How a run ended.
#[derive(Debug)]
pub enum RunExit {
    /// All ticks done.
    Completed,
    /// Stopped by an error.
    Failed(RunFailure),
    /// Stopped by SIGINT/SIGTERM.
    Interrupted,
}

/// The result of a run.
#[derive(Debug)]
pub struct RunOutcome {
    /// The run directory.
    pub dir: PathBuf,
    /// Its summary (also in `summary.json`).
    pub summary: Summary,
    /// How it ended.
    pub exit: RunExit,
}

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
pub enum RunSetupError {
    /// The configuration (after overrides) is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The run directory cannot be used.
    #[error("{path}: {message}")]
    RunDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The live view (`--view`) cannot start.
    #[error(transparent)]
    View(#[from] crate::viewer::live::ViewStartError),
}

fn dir_error(path: &Path, message: impl std::fmt::Display) -> RunSetupError {
    RunSetupError::RunDir { path: path.to_path_buf(), message: message.to_string() }
}

/// Applies the command-line overrides and validates again.
pub fn apply_overrides(loaded: Loaded, opts: &RunOptions) -> Result<Loaded, ConfigError> {
    let mut cfg = loaded.config.clone();
    if let Some(d) = opts.duration_s {
        cfg.run.duration_s = d;
        // A shortened run drops the collisions it no longer reaches (the file's own collisions
        // must start before its own duration_s).
        cfg.collisions.retain(|c| c.start_s < d);
    }
    if let Some(m) = opts.mode {
        cfg.run.mode = m;
    }
    if opts.rt && cfg.runtime.rt.is_empty() {
        cfg.runtime.rt = mrm_protocol::rt::RtRequest::recommended();
    }
    if let Some(t) = opts.timestamps {
        cfg.runtime.timestamps = t;
    }
    if let Some(r) = opts.control_rate_hz {
        cfg.run.control_rate_hz = r;
    }
    if let Some(l) = &opts.listen {
        cfg.runtime.listen = Some(l.clone());
    }
    if let Some(d) = &opts.certs {
        cfg.runtime.zenoh.certs = Some(d.display().to_string());
    }
    cfg.runtime.zenoh.insecure |= opts.insecure;
    if let Some(s) = opts.seed {
        cfg.run.seed = s;
    }
    if let Some(w) = opts.wait {
        cfg.runtime.wait = Some(w);
    }
    for spec in &opts.faults {
        let f = config::parse_fault_spec(spec)
            .map_err(|m| ConfigError::invalid(&loaded.path, &loaded.text, None, "--fault", m.to_string(), None))?;
        cfg.faults.push(f);
    }
    if let Some(p) = opts.restart {
        cfg.supervision.policy = p;
        for j in &mut cfg.joints {
            if let Some(r) = &mut j.restart {
                r.policy = p;
            }
        }
    }
    if cfg == loaded.config {
        return Ok(loaded);
    }
    config::resolve(cfg, &loaded.text, &loaded.path)
}

fn create_run_dir(opts: &RunOptions, name: &str) -> Result<PathBuf, RunSetupError> {
    let dir = match &opts.out {
        Some(d) => {
            if d.exists() {
                let non_empty = std::fs::read_dir(d).map_err(|e| dir_error(d, e))?.next().is_some();
                if non_empty {
                    return Err(dir_error(d, "exists and is not empty (refusing to overwrite a run)"));
                }
            }
            d.clone()
        }
        None => {
            let root = opts.runs_root.clone().unwrap_or_else(|| PathBuf::from("runs"));
            let stamp = chrono::Utc::now().format("%Y%m%d-%H%M%S");
            let mut d = root.join(format!("{stamp}-{name}"));
            let mut k = 2;
            while d.exists() {
                d = root.join(format!("{stamp}-{name}-{k}"));
                k += 1;
            }
            d
        }
    };
    std::fs::create_dir_all(mrm_protocol::layout::spec_dir(&dir)).map_err(|e| dir_error(&dir, e))?;
    std::fs::create_dir_all(mrm_protocol::layout::logs_dir(&dir)).map_err(|e| dir_error(&dir, e))?;
    Ok(dir)
}

/// Runs a validated configuration. Setup errors (bad overrides, unusable run directory) are
/// returned; everything after the run directory exists ends in a [`RunOutcome`] with a summary.
pub fn run(loaded: Loaded, opts: &RunOptions) -> Result<RunOutcome, RunSetupError> {
    let loaded = apply_overrides(loaded, opts)?;
    checks::check_runner(&loaded, opts)?;
    // The viewer's server listens before anything is spawned: a port in use stops the run here.
    let mut view = opts.view.as_ref().map(crate::viewer::live::LiveView::start).transpose()?;
    let mut prepared = prepare(&loaded, opts)?;
    let started = Instant::now();
    let Prepared { dir, run, specs, log, plant_spec, agent_specs, twin_specs, .. } = &mut prepared;
    let csv_mode = if specs.plant.bare_transport || opts.no_csv { CsvMode::Off } else { specs.plant.record.csv };
    let csv = (csv_mode == CsvMode::Beside).then(|| csv_beside::CsvBeside::start(&specs.plant.record.log_path(dir), dir));
    if let Some(view) = view.as_mut() {
        if opts.progress {
            eprintln!("live view: ws://{} (Foxglove: Open connection, Foxglove WebSocket)", view.addr());
        }
        view.follow(&specs.plant, &specs.plant.record.log_path(dir), dir);
    }
    let ran = if opts.in_process {
        let (exit, plant, restarts) = in_process::run(specs, dir, log, opts.progress);
        Ran { exit, plant, restarts, rt_states: vec![], hosts: vec![] }
    } else {
        let exe = opts.exe.clone().unwrap_or_else(|| std::env::current_exe().expect("current executable"));
        let files = distributed::SpecFiles { plant: plant_spec, agents: agent_specs, twins: twin_specs };
        let d = distributed::run(run, specs, &exe, &files, dir, log, opts.progress);
        Ran { exit: d.exit, plant: d.plant, restarts: d.restarts, rt_states: d.rt_states, hosts: d.hosts }
    };
    let wall = started.elapsed().as_secs_f64();
    // The view publishes what is left of the log and closes before the reference runs.
    if let Some(view) = view {
        view.finish();
    }
    // The reference runs (fault-free, collision-free): whole simulations of their own, after the
    // run. Run beside a lockstep run (measured at idle priority), they halved its loop rate and
    // left the total time unchanged on 2 cores; after it, the run's own rate stays its own.
    let variants_started = Instant::now();
    let Prepared { dir, specs, .. } = &prepared;
    let with_variants = !specs.plant.bare_transport && !opts.no_reference;
    let exe = opts.exe.clone().unwrap_or_else(|| std::env::current_exe().expect("current executable"));
    let reference = (with_variants && !specs.plant.faults.faults.is_empty()).then(|| reference_run(specs, dir, &exe)).flatten();
    let collision_free =
        (with_variants && !specs.plant.plant.collisions.is_empty()).then(|| collision_free_run(specs, dir, &exe)).flatten();
    let reference_runs_s = variants_started.elapsed().as_secs_f64();
    if let Some(Err(e)) = csv.and_then(csv_beside::CsvBeside::finish) {
        tracing::error!("cannot write ticks.csv: {e}");
    }
    if csv_mode == CsvMode::After {
        let log_path = specs.plant.record.log_path(dir);
        if log_path.is_file() {
            if opts.progress {
                eprintln!("writing ticks.csv (`[record] csv = \"off\"` or --no-csv skips it; `mrm export` writes it later)");
            }
            if let Err(e) = mrm_protocol::record::write_csv_from_log(&log_path, &mrm_protocol::layout::ticks_csv(dir)) {
                tracing::error!("cannot write ticks.csv: {e}");
            }
        }
    }
    let mut summary = summarize(&loaded, &prepared.run, specs, dir, &ran.exit, ran.plant.as_ref(), wall, !opts.in_process);
    complete_summary(&mut summary, specs, dir, &ran, reference.as_deref(), collision_free.is_some());
    if !opts.in_process {
        summary.rt = Some(rt_section(specs, ran.rt_states, ran.plant.as_ref()));
    }
    summary.hosts = ran.hosts;
    summary.resources =
        Some(summary::Resources::measure(wall, started.elapsed().as_secs_f64() - wall - reference_runs_s, reference_runs_s));
    let _ = std::fs::remove_file(mrm_protocol::layout::space_reserve(dir));
    if let Ok(text) = serde_json::to_string_pretty(&summary) {
        let _ = write_atomic(&mrm_protocol::layout::summary(dir), text.as_bytes());
    }
    prepared.log.supervisor(RunEvent::RunFinished { status: summary.status.to_string() });
    let Prepared { dir, run, lock, .. } = prepared;
    drop(lock);
    clean::remove_run_resources(&run);
    Ok(RunOutcome { dir, summary, exit: ran.exit })
}

/// A run directory ready for the processes: the resolved config, the spec files, the event log
/// (with `run_started`), the space reserve and a stand-in summary that says `running`.
struct Prepared {
    dir: PathBuf,
    run: RunIdentity,
    lock: RunLock,
    specs: Specs,
    plant_spec: PathBuf,
    agent_specs: Vec<PathBuf>,
    /// Per joint with a hot standby: its twin's spec file (`spec/joint_<i>b.json`).
    twin_specs: Vec<Option<PathBuf>>,
    log: EventLog,
}

/// What the processes (or the in-process runner) hand back.
struct Ran {
    exit: RunExit,
    plant: Option<PlantSummary>,
    restarts: Vec<u32>,
    rt_states: Vec<summary::RtProcess>,
    hosts: Vec<summary::RemoteHost>,
}

fn prepare(loaded: &Loaded, opts: &RunOptions) -> Result<Prepared, RunSetupError> {
    let dir = create_run_dir(opts, &loaded.config.name)?;
    // The resolved config is self-contained: a URDF path becomes absolute.
    let mut resolved_config = loaded.config.clone();
    if let Some(u) = &resolved_config.robot.urdf {
        let base = loaded.path.parent().unwrap_or(Path::new("."));
        if let Ok(abs) = std::fs::canonicalize(base.join(u)) {
            resolved_config.robot.urdf = Some(abs.display().to_string());
        }
    }
    let resolved = toml::to_string(&resolved_config).map_err(|e| dir_error(&dir, format!("cannot write config.toml: {e}")))?;
    std::fs::write(
        mrm_protocol::layout::config(&dir),
        format!("# Resolved configuration of this run (from {}).\n{resolved}", loaded.path.display()),
    )
    .map_err(|e| dir_error(&dir, e))?;
    let run = RunIdentity::unique();
    let lock = RunLock::acquire(&run, &dir).map_err(|e| dir_error(&dir, format!("cannot take the run lock: {e}")))?;
    // Leftovers of dead runs (crashed supervisors) are removed before this run starts.
    let _ = clean::clean(false);
    let specs = specs(loaded, &run, &dir, opts.bare_transport);
    let write_json = |name: &str, v: &dyn erased::Json| -> Result<PathBuf, RunSetupError> {
        let p = mrm_protocol::layout::spec_dir(&dir).join(name);
        std::fs::write(&p, v.json()).map_err(|e| dir_error(&p, e))?;
        Ok(p)
    };
    let plant_spec = write_json("plant.json", &specs.plant)?;
    let mut agent_specs = Vec::new();
    for a in &specs.agents {
        agent_specs.push(write_json(&format!("joint_{}.json", a.joint), a)?);
    }
    let mut twin_specs = Vec::new();
    for t in &specs.twins {
        twin_specs.push(match t {
            Some(t) => Some(write_json(&format!("joint_{}b.json", t.joint), t)?),
            None => None,
        });
    }
    let mut log = EventLog::create(&dir).map_err(|e| dir_error(&dir, e))?;
    // Crash safety: space held back for the final records, and a stand-in summary that says
    // `running` until the real one replaces it (still there, it means the supervisor died).
    std::fs::write(mrm_protocol::layout::space_reserve(&dir), vec![0u8; mrm_protocol::layout::SPACE_RESERVE_BYTES])
        .map_err(|e| dir_error(&mrm_protocol::layout::space_reserve(&dir), e))?;
    let stand_in = Summary {
        run_id: run.id().to_string(),
        name: loaded.config.name.clone(),
        status: summary::RunStatus::Running,
        mode: specs.plant.mode,
        distributed: !opts.in_process,
        seed: loaded.config.run.seed,
        ticks_planned: specs.plant.ticks,
        ..Default::default()
    };
    if let Ok(text) = serde_json::to_string_pretty(&stand_in) {
        write_atomic(&mrm_protocol::layout::summary(&dir), text.as_bytes())
            .map_err(|e| dir_error(&mrm_protocol::layout::summary(&dir), e))?;
    }
    log.supervisor(RunEvent::RunStarted {
        run_id: run.id().to_string(),
        config: loaded.config.name.clone(),
        mode: specs.plant.mode,
        runner: if opts.in_process { "in_process" } else { "distributed" }.into(),
        joints: specs.agents.len(),
    });
    Ok(Prepared { dir, run, lock, specs, plant_spec, agent_specs, twin_specs, log })
}

/// The parts of the summary that come from the run's records: restarts, the fault metrics
/// (against the fault-free `reference` log), the collision-free run, the latency percentiles
/// and each fault's collateral damage.
fn complete_summary(summary: &mut Summary, specs: &Specs, dir: &Path, ran: &Ran, reference: Option<&Path>, collision_free: bool) {
    for (j, r) in ran.restarts.iter().enumerate() {
        if let Some(js) = summary.joints.get_mut(j) {
            js.restarts = *r;
        }
    }
    if specs.twins.iter().any(Option::is_some) {
        for e in events::read_events(dir) {
            if let RunEvent::StandbyResynced { joint, .. } = e.event
                && let Some(js) = summary.joints.get_mut(joint)
            {
                js.standby_resyncs += 1;
            }
        }
    }
    if !specs.plant.faults.faults.is_empty() && !specs.plant.bare_transport {
        let events = events::read_events(dir);
        let metrics = fault_metrics::compute(
            &specs.plant.faults,
            &specs.plant.joint_names,
            specs.plant.plant.control_period_s,
            &events,
            &specs.plant.record.log_path(dir),
            reference,
        )
        .unwrap_or_else(|e| {
            tracing::error!("fault metrics: {e}");
            Vec::new()
        });
        summary.faults = Some(metrics);
        summary.reference_run = Some(if reference.is_some() { "reference/".into() } else { "none".into() });
    }
    if collision_free {
        summary.collision_free_run = Some("collision_free/".into());
    }
    if let Some(mut latency) = read_latency(dir) {
        // The CDF stays in latency.json; the summary keeps the percentiles.
        latency.round_trip_cdf.clear();
        summary.latency = Some(latency);
    }
    if let (Some(faults), Some(plant)) = (summary.faults.as_mut(), ran.plant.as_ref().and_then(|p| p.collateral.as_ref())) {
        let windows = summary.latency.as_ref().and_then(|l| l.collateral.as_ref());
        for (i, f) in faults.iter_mut().enumerate() {
            f.collateral = fault_metrics::collateral(i, f.joint, plant, windows);
        }
    }
}

/// The plant's `latency.json` of a run directory.
pub fn read_latency(dir: &Path) -> Option<mrm_protocol::latency::LatencyReport> {
    serde_json::from_str(&std::fs::read_to_string(mrm_protocol::layout::latency(dir)).ok()?).ok()
}

/// The `rt` section of the summary: what was asked (`runtime.rt`), what the kernel reported for
/// each process once all were ready (`processes`, observed by the supervisor), and what the
/// plant was refused.
fn rt_section(specs: &Specs, processes: Vec<summary::RtProcess>, plant: Option<&PlantSummary>) -> summary::RtSection {
    summary::RtSection {
        requested: specs.plant.rt.clone(),
        processes,
        plant_refused: plant.map(|p| p.rt_refused.clone()).unwrap_or_default(),
    }
}

/// The fault-free reference of a run with faults: the same config and seed, in-process (which
/// gives the same log as a distributed lockstep run), in `DIR/reference/`. Returns its log.
fn reference_run(specs: &Specs, dir: &Path, exe: &Path) -> Option<std::path::PathBuf> {
    variant_run(specs, &mrm_protocol::layout::reference_dir(dir), false, exe)
}

/// The collision-free (and fault-free) twin of a run with collisions, in `DIR/collision_free/`.
fn collision_free_run(specs: &Specs, dir: &Path, exe: &Path) -> Option<std::path::PathBuf> {
    variant_run(specs, &mrm_protocol::layout::collision_free_dir(dir), true, exe)
}

/// Runs the variant in `ref_dir` and writes its CSV (streamed); returns its run log. In
/// process, unless a joint runs a module program: then as processes, lockstep (the same log).
fn variant_run(specs: &Specs, ref_dir: &Path, without_collisions: bool, exe: &Path) -> Option<std::path::PathBuf> {
    // A module program on a remote host runs only there; the variant would need the host again.
    if let Some(a) = specs.agents.iter().find(|a| a.module_program.is_some()) {
        tracing::warn!(joint = a.joint, "no reference run: joint {} runs a module program on a remote host", a.joint);
        eprintln!(
            "note: no {} run: joint {} runs a module program on a remote host (`--no-reference` skips this note)",
            ref_dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            a.joint
        );
        return None;
    }
    let ref_dir = ref_dir.to_path_buf();
    std::fs::create_dir_all(&ref_dir).ok()?;
    let mut plant = specs.plant.clone();
    plant.faults.faults.clear();
    // The fault-free twin needs no standby: nothing fails in it.
    plant.standby.clear();
    if without_collisions {
        plant.plant.collisions.clear();
    }
    plant.out_dir = ref_dir.clone();
    let agents = specs
        .agents
        .iter()
        .cloned()
        .map(|mut a| {
            a.faults.clear();
            a
        })
        .collect();
    let programs = specs.placement.programs.iter().any(Option::is_some);
    let placement = Placement { programs: specs.placement.programs.clone(), ..Placement::default() };
    let twins = vec![None; specs.agents.len()];
    let mut ref_specs = Specs { plant, agents, twins, placement };
    let mut log = EventLog::create(&ref_dir).ok()?;
    let log_path = ref_specs.plant.record.log_path(&ref_dir);
    let csv = csv_beside::CsvBeside::start(&log_path, &ref_dir);
    let exit = if programs {
        variant_processes(&mut ref_specs, &ref_dir, exe, &mut log)?
    } else {
        in_process::run(&ref_specs, &ref_dir, &mut log, false).0
    };
    let _ = csv.finish();
    if !matches!(exit, RunExit::Completed) {
        return None;
    }
    Some(log_path)
}

/// A variant run as processes (module programs cannot run in process): its own run identity
/// and spec files under `ref_dir`, lockstep.
fn variant_processes(specs: &mut Specs, ref_dir: &Path, exe: &Path, log: &mut EventLog) -> Option<RunExit> {
    let run = RunIdentity::unique();
    let lock = RunLock::acquire(&run, ref_dir).ok()?;
    specs.plant.run_id = run.id().to_string();
    specs.plant.mode = RunMode::Lockstep;
    for a in &mut specs.agents {
        a.run_id = run.id().to_string();
    }
    std::fs::create_dir_all(mrm_protocol::layout::spec_dir(ref_dir)).ok()?;
    std::fs::create_dir_all(mrm_protocol::layout::logs_dir(ref_dir)).ok()?;
    let write = |name: &str, v: &dyn erased::Json| {
        let p = mrm_protocol::layout::spec_dir(ref_dir).join(name);
        std::fs::write(&p, v.json()).ok().map(|_| p)
    };
    let plant_spec = write("plant.json", &specs.plant)?;
    let agent_specs: Vec<PathBuf> =
        specs.agents.iter().map(|a| write(&format!("joint_{}.json", a.joint), a)).collect::<Option<_>>()?;
    let files = distributed::SpecFiles { plant: &plant_spec, agents: &agent_specs, twins: &vec![None; agent_specs.len()] };
    let d = distributed::run(&run, specs, exe, &files, ref_dir, log, false);
    drop(lock);
    clean::remove_run_resources(&run);
    Some(d.exit)
}

mod erased {
    pub trait Json {
        fn json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn json(&self) -> String {
            serde_json::to_string_pretty(self).expect("spec serialises")
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn summarize(
    loaded: &Loaded,
    run: &RunIdentity,
    specs: &Specs,
    dir: &Path,
    exit: &RunExit,
    plant: Option<&PlantSummary>,
    wall: f64,
    distributed: bool,
) -> Summary {
    let names: Vec<String> = specs.plant.joint_names.clone();
    let limits: Vec<_> = specs.plant.plant.model.joints.iter().map(|j| j.limits).collect();
    // Both passes over the log read it one record at a time: memory does not grow with the run.
    let bin = specs.plant.record.log_path(dir);
    let mut metrics = summary::JointMetrics::new(&names, &limits);
    let (truncated, log_error) = match mrm_protocol::record::LogReader::open(&bin) {
        Ok(mut reader) => {
            let mut error = None;
            for rec in reader.by_ref() {
                match rec {
                    Ok(r) => metrics.add(&r),
                    Err(e) => {
                        error = Some(format!("{}: {e}", bin.display()));
                        break;
                    }
                }
            }
            (reader.truncated(), error)
        }
        Err(e) => (false, if specs.plant.bare_transport { None } else { Some(format!("{}: {e}", bin.display())) }),
    };
    let logged = metrics.ticks();
    let mut joints = metrics.finish();
    if let Some(p) = plant {
        summary::apply_counters(&mut joints, &p.joints, &p.deadline_misses);
    }
    // The bare transport writes no log: its tick count is the plant's.
    let ticks = if specs.plant.bare_transport { plant.map(|p| p.ticks).unwrap_or(0) } else { logged };
    let period = specs.plant.plant.control_period_s;
    let sim = ticks as f64 * period;
    let loop_wall = plant.map(|p| p.wall_s).filter(|w| *w > 0.0).unwrap_or(wall);
    let misses: u64 = joints.iter().map(|j| j.deadline_misses).sum();
    let planned_ok = plant.map(|p| p.deterministic).unwrap_or(false);
    let (status, error) = match exit {
        RunExit::Completed => (summary::RunStatus::Completed, log_error),
        RunExit::Failed(e) if plant.is_some_and(|p| p.log_storage_full) => (summary::RunStatus::DiskFull, Some(e.to_string())),
        RunExit::Failed(e) => (summary::RunStatus::Failed, Some(e.to_string())),
        RunExit::Interrupted => (summary::RunStatus::Interrupted, Some("interrupted by a signal".into())),
    };
    let deterministic = matches!(exit, RunExit::Completed) && planned_ok && misses == 0;
    Summary {
        run_id: run.id().to_string(),
        name: loaded.config.name.clone(),
        status,
        error,
        mode: specs.plant.mode,
        distributed,
        seed: loaded.config.run.seed,
        ticks,
        ticks_planned: specs.plant.ticks,
        sim_duration_s: sim,
        wall_s: loop_wall,
        realtime_factor: if loop_wall > 0.0 { sim / loop_wall } else { 0.0 },
        deterministic,
        joints,
        log_truncated: truncated,
        max_tick_late_us: (specs.plant.mode == RunMode::Realtime).then(|| plant.map(|p| p.max_tick_late_us).unwrap_or(0.0)),
        physics: plant.map(|p| p.physics.clone()).filter(|c| c.ticks > 0),
        ..Default::default()
    }
}

fn progress_bar(enabled: bool, ticks: u64) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !enabled || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(ticks);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} ticks  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// Resident and proportional set sizes of a process, kB (from /proc).
pub fn memory_kb(pid: u32) -> Option<(u64, u64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss = status.lines().find_map(|l| l.strip_prefix("VmRSS:")).and_then(|v| v.split_whitespace().next()?.parse().ok())?;
    let pss = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup"))
        .ok()
        .and_then(|t| t.lines().find_map(|l| l.strip_prefix("Pss:")).and_then(|v| v.split_whitespace().next()?.parse().ok()))
        .unwrap_or(0);
    Some((rss, pss))
}

/// `Path` of the run log of a directory, plain or compressed.
pub fn log_path(dir: &Path) -> PathBuf {
    mrm_protocol::layout::ticks_log(dir)
}
