//! One function per subcommand; [`dispatch`] picks it. Each returns `Ok(())` or a
//! [`CliError`] that carries its exit code.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use plant_sim::model::{Rotor, RotorModel};
use plant_sim::runtime::process::write_atomic;

use super::exit::{CliError, print, println};
use super::{Cli, Command};
use crate::commands;
use crate::config;

fn chrono_stamp() -> String {
    chrono::Utc::now().format("%Y%m%d-%H%M%S").to_string()
}

fn child_setup() {
    if let Some(pid) = std::env::var("MRM_PARENT_PID").ok().and_then(|p| p.parse().ok()) {
        mrm_protocol::wait::die_with_parent(Some(pid));
    }
}

/// `runs/<timestamp>-<label>` unless the user named a directory.
pub(super) fn default_out(out: Option<PathBuf>, label: &str) -> PathBuf {
    out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{label}", chrono_stamp())))
}

fn stem(path: &Path) -> String {
    path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default()
}

fn jobs_or_cores(jobs: Option<usize>) -> usize {
    jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1)
}

pub(super) fn write_file(path: &Path, text: &str) -> Result<(), CliError> {
    write_atomic(path, text.as_bytes()).map_err(|e| CliError::failed(format!("{}: {e}", path.display())))
}

fn current_exe() -> Result<PathBuf, CliError> {
    std::env::current_exe().map_err(|e| CliError::failed(format!("cannot locate the mrm executable: {e}")))
}

/// The zenoh credentials of `mrm host` and `mrm agent`.
#[cfg(feature = "zenoh")]
fn credentials(zenoh_config: Option<PathBuf>, certs: Option<PathBuf>, insecure: bool) -> crate::remote::session::Credentials {
    let absolute = |p: PathBuf| std::fs::canonicalize(&p).unwrap_or(p);
    crate::remote::session::Credentials { zenoh_config: zenoh_config.map(absolute), certs: certs.map(absolute), insecure }
}

#[cfg(feature = "zenoh")]
fn remote_agent(
    spec: &Path,
    bare: bool,
    connect: &str,
    key: crate::remote::seal::Key,
    credentials: &crate::remote::session::Credentials,
    program: Option<&str>,
) -> ExitCode {
    let link = crate::remote::agent::RemoteLink { connect, credentials, key };
    let argv: Option<Vec<String>> = match program.map(serde_json::from_str) {
        None => None,
        Some(Ok(v)) => Some(v),
        Some(Err(e)) => {
            eprintln!("error: --module-program: not a JSON array of strings: {e}");
            return ExitCode::from(2);
        }
    };
    crate::remote::agent::main_with_spec(spec, &link, bare, argv.as_deref())
}

#[cfg(feature = "zenoh")]
fn certs(out: PathBuf, hosts: Vec<String>, addresses: Vec<String>, days: u32) -> Result<(), CliError> {
    use crate::remote::certs;
    let written = certs::write(&certs::CertsRequest { out: out.clone(), hosts, addresses, days }).map_err(CliError::input)?;
    if written.new_authority {
        eprintln!(
            "authority: {} (its key, ca-key.pem, signs new hosts: keep it here, never on a host)",
            out.join("ca.pem").display()
        );
    }
    for dir in &written.identities {
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if name == certs::SUPERVISOR_DIR {
            eprintln!("supervisor: {}  ->  mrm run ... --listen tls/ADDR:PORT --certs {}", dir.display(), out.display());
        } else {
            eprintln!(
                "host {name}: {}  ->  copy to host {name}: mrm host --connect tls/ADDR:PORT --certs DIR/{name}",
                dir.display()
            );
        }
    }
    println(out.display());
    Ok(())
}

#[cfg(not(feature = "zenoh"))]
fn certs(_: PathBuf, _: Vec<String>, _: Vec<String>, _: u32) -> Result<(), CliError> {
    Err(CliError::input("this mrm was built without the `zenoh` feature: no remote hosts, no certificates"))
}

/// Runs the parsed command line; the process exit code.
pub fn dispatch(cli: Cli) -> ExitCode {
    let result = match cli.command {
        Command::Plant { spec } => {
            child_setup();
            return plant_sim::runtime::process::main_with_spec(&spec);
        }
        Command::Agent { spec, bare, zenoh_connect: None, .. } => {
            child_setup();
            return joint_agent::agent::process::main_with_spec(&spec, bare);
        }
        #[cfg(feature = "zenoh")]
        Command::Agent { spec, bare, zenoh_connect: Some(connect), zenoh_config, certs, insecure, module_program } => {
            child_setup();
            use crate::remote::seal;
            // Only through the environment: an argv is readable by every user of the machine.
            let Some(key) = std::env::var(seal::KEY_ENV).ok().and_then(|k| seal::from_hex(&k)) else {
                eprintln!(
                    "error: a remote agent needs its incarnation's key: {} (64 hex digits), set by `mrm host`",
                    seal::KEY_ENV
                );
                return ExitCode::from(2);
            };
            let credentials = credentials(zenoh_config, certs, insecure);
            return remote_agent(&spec, bare, &connect, key, &credentials, module_program.as_deref());
        }
        #[cfg(feature = "zenoh")]
        Command::Host { connect, name, zenoh_config, certs, insecure, work_dir, once, allow } => {
            let credentials = credentials(zenoh_config, certs, insecure);
            return crate::remote::daemon::main(crate::remote::daemon::HostOptions {
                connect,
                name,
                credentials,
                work_dir,
                once,
                allow,
            });
        }
        #[cfg(not(feature = "zenoh"))]
        Command::Agent { .. } | Command::Host { .. } => {
            eprintln!("error: this mrm was built without the `zenoh` feature: no remote agents, no `mrm host`");
            return ExitCode::from(2);
        }
        Command::Certs { out, hosts, addresses, days } => certs(out, hosts, addresses, days),
        Command::Validate { config } => validate(&config),
        Command::Init { urdf, out, catalogue, locks, margin, duration, balance_inertia } => {
            init(urdf, out, catalogue, &locks, margin, duration, balance_inertia)
        }
        Command::Dynamics { urdf, locks, rotor_inertia, gear_ratio, config } => {
            dynamics(urdf, &locks, rotor_inertia, gear_ratio, config)
        }
        Command::Schema { summary, events } => {
            let schema = if summary {
                crate::run::summary::json_schema()
            } else if events {
                serde_json::to_value(schemars::schema_for!(mrm_protocol::events::EventRecord)).expect("schema serialises")
            } else {
                config::json_schema()
            };
            println(serde_json::to_string_pretty(&schema).expect("schema"));
            Ok(())
        }
        Command::Run { .. } => run(cli.command),
        Command::Report { run_dir, against } => report(&run_dir, against.as_deref()),
        Command::Compare { runs, out } => compare(&runs, out),
        Command::Export { run_dir, format, from_s, to_s, joints, out, tf_rate_hz } => {
            export(crate::commands::export::ExportRequest { run_dir, format, from_s, to_s, joints, out, tf_rate_hz })
        }
        Command::Campaign { config, runs, seed, duration, mode, standby, out, jobs, quiet } => {
            let plan = commands::campaign::CampaignPlan { runs, seed, duration, mode, standby };
            campaign(&config, plan, out, jobs, quiet)
        }
        Command::Sweep { .. } => sweep(cli.command),
        Command::Bench { bench } => super::bench::bench_command(bench),
        Command::Clean { dry_run } => {
            clean(dry_run);
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => e.report(),
    }
}

fn validate(config: &Path) -> Result<(), CliError> {
    let loaded = config::load(config).map_err(CliError::input)?;
    print(commands::validate::describe(&loaded));
    println("\nOK");
    Ok(())
}

fn parse_locks(locks: &[String]) -> Result<std::collections::BTreeMap<String, f64>, CliError> {
    locks.iter().map(|l| commands::init::parse_lock(l).map_err(CliError::input)).collect()
}

fn init(
    urdf: PathBuf,
    out: Option<PathBuf>,
    catalogue: Option<PathBuf>,
    locks: &[String],
    margin: f64,
    duration: f64,
    balance_inertia: bool,
) -> Result<(), CliError> {
    use commands::init;
    let locks = parse_locks(locks)?;
    let out = out.unwrap_or_else(|| {
        PathBuf::from(format!("{}.toml", urdf.file_stem().map(|s| s.to_string_lossy()).unwrap_or("robot".into())))
    });
    let opts = init::InitOptions { urdf, out, catalogue, locks, margin, duration_s: duration, balance_inertia };
    let report = init::init(&opts).map_err(|e| match e {
        init::InitError::Io { .. } => CliError::failed(e),
        _ => CliError::input(e),
    })?;
    println(report.out.display());
    for (k, v, why) in &report.locked {
        eprintln!("  locked {k} = {v} ({why})");
    }
    for c in &report.joints {
        eprintln!(
            "  {:<24} load {:>8.2} N m -> {:<12} (holds {:.1} N m); q0 {:.3} rad, swing {:.3} rad",
            c.name,
            c.load_nm,
            c.module,
            c.capacity_nm,
            c.q0_rad,
            2.0 * c.amplitude_rad
        );
    }
    eprintln!("  plant: {} RK4 substeps per tick; run it: mrm run {}", report.substeps, report.out.display());
    Ok(())
}

fn dynamics(
    urdf: Option<PathBuf>,
    locks: &[String],
    rotor_inertia: Option<f64>,
    gear_ratio: Option<f64>,
    config: Option<PathBuf>,
) -> Result<(), CliError> {
    let mut options = plant_sim::model::urdf::UrdfOptions::default();
    options.locked_joints.extend(parse_locks(locks)?);
    let model = match (urdf, config) {
        (Some(urdf), _) => {
            let m = plant_sim::model::urdf::load_urdf_with(&urdf, &options).map_err(CliError::input)?;
            match (rotor_inertia, gear_ratio) {
                (Some(i), Some(g)) => {
                    if !(i.is_finite() && i >= 0.0 && g.is_finite() && g > 0.0) {
                        return Err(CliError::input("--rotor-inertia must be >= 0 and --gear-ratio > 0"));
                    }
                    m.with_uniform_rotor(Rotor { inertia_kgm2: i, gear_ratio: g }).with_rotor_model(RotorModel::Armature)
                }
                _ => m.with_rotor_model(RotorModel::None),
            }
        }
        (None, Some(config)) => config::load(&config).map_err(CliError::input)?.plant.model,
        (None, None) => unreachable!("clap requires one of --urdf and --config"),
    };
    let stdin = std::io::stdin().lock();
    let stdout = std::io::BufWriter::new(std::io::stdout().lock());
    commands::dynamics::run(model, stdin, stdout).map_err(CliError::input)
}

/// `mrm compare`.
fn compare(runs: &[PathBuf], out: Option<PathBuf>) -> Result<(), CliError> {
    let out = default_out(out, "compare");
    let c = crate::commands::compare::compare(runs, &out).map_err(CliError::input)?;
    print(&c.table);
    for f in &c.figures {
        println(f.display());
    }
    println(out.join("compare.md").display());
    Ok(())
}

fn report(run_dir: &Path, against: Option<&Path>) -> Result<(), CliError> {
    let out = crate::report::report(run_dir, against).map_err(CliError::input)?;
    for f in &out.figures {
        println(f.display());
    }
    println(run_dir.join("metrics.md").display());
    println(format_args!("log: {}", out.log));
    if let Ok(summary) = crate::run::summary::Summary::read(run_dir) {
        use crate::run::summary::RunStatus;
        match summary.status {
            RunStatus::Running => println(
                "summary.json: running: the run did not finish (its supervisor is still running, or was killed before the end)",
            ),
            RunStatus::DiskFull => println(format_args!(
                "summary.json: disk_full: the log ends where the disk filled up ({})",
                summary.error.unwrap_or_default()
            )),
            RunStatus::Interrupted | RunStatus::Failed => {
                println(format_args!("summary.json: {}: {}", summary.status, summary.error.unwrap_or_default()))
            }
            RunStatus::Completed => {}
        }
    }
    print(crate::report::metrics_table(&out.joints, out.collision_s));
    Ok(())
}

fn export(req: crate::commands::export::ExportRequest) -> Result<(), CliError> {
    let out = crate::commands::export::export(&req).map_err(CliError::input)?;
    println(out.path.display());
    if req.format == crate::commands::export::ExportFormat::Urdf {
        return Ok(());
    }
    let mut end = format!("log: {} ticks, to t = {:.3} s", out.log_ticks, out.log_last_t_s);
    if let Some(note) = out.log_end_note {
        end.push_str(&format!("; {note}, exported to the last complete frame"));
    }
    println(format_args!("{end}; {} ticks exported", out.ticks));
    Ok(())
}

fn clean(dry_run: bool) {
    let report = crate::clean::clean(dry_run);
    for r in &report.live_runs {
        println(format_args!("live run {r}: left alone"));
    }
    for r in &report.dead_runs {
        println(format_args!("{} run {r}", if dry_run { "would clean dead" } else { "cleaned dead" }));
    }
    for f in &report.files {
        println(format_args!("  {} {f}", if dry_run { "would remove" } else { "removed" }));
    }
    if report.dead_runs.is_empty() && report.live_runs.is_empty() {
        println("nothing to clean");
    }
}

fn campaign(
    config: &Path,
    plan: commands::campaign::CampaignPlan,
    out: Option<PathBuf>,
    jobs: Option<usize>,
    quiet: bool,
) -> Result<(), CliError> {
    let (runs, seed, mode) = (plan.runs, plan.seed, plan.mode);
    mrm_protocol::wait::install_termination_handler();
    let out = default_out(out, &format!("campaign-{}", stem(config)));
    let exe = current_exe()?;
    // Realtime runs side by side on a small machine would measure each other.
    let parallel = if mode == Some(mrm_protocol::RunMode::Realtime) { jobs.unwrap_or(1) } else { jobs_or_cores(jobs) };
    let report = commands::campaign::campaign(&exe, config, plan, &out, parallel, !quiet).map_err(CliError::input)?;
    let table = commands::campaign::table(&report);
    write_file(&out.join("campaign.md"), &format!("# Campaign of {} ({runs} runs, seed {seed})\n\n{table}", config.display()))?;
    write_file(&out.join("campaign.json"), &serde_json::to_string_pretty(&report).unwrap_or_default())?;
    println(out.display());
    print(&table);
    if report.interrupted {
        return Err(CliError::Interrupted(format!(
            "campaign interrupted: the table holds the {} finished runs of {runs}",
            report.runs.len()
        )));
    }
    if report.completed == report.runs.len() && report.nan_count == 0 { Ok(()) } else { Err(CliError::Reported(1)) }
}

fn sweep(command: Command) -> Result<(), CliError> {
    use commands::sweep::{self, SetAxis, SweepError, SweepOptions};
    let Command::Sweep { config, sets, duration, out, jobs, in_process, figures, quiet } = command else { unreachable!() };
    mrm_protocol::wait::install_termination_handler();
    let axes = sets.iter().map(|s| SetAxis::parse(s)).collect::<Result<Vec<SetAxis>, _>>().map_err(CliError::input)?;
    if let Some((i, a)) = axes.iter().enumerate().find(|(i, a)| axes[..*i].iter().any(|b| b.key == a.key)) {
        return Err(CliError::input(format!(
            "--set {}: the key is set twice (axis {}); list all its values in one --set",
            a.key,
            i + 1
        )));
    }
    if let Some(d) = duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(CliError::input(format!("--duration {d}: must be > 0 s")));
    }
    let out = default_out(out, &format!("sweep-{}", stem(&config)));
    if std::fs::read_dir(&out).is_ok_and(|mut d| d.next().is_some()) {
        return Err(CliError::input(format!("{}: the sweep directory exists and is not empty", out.display())));
    }
    let opts = SweepOptions {
        config: config.clone(),
        axes,
        duration_s: duration,
        out: out.clone(),
        jobs: jobs_or_cores(jobs),
        in_process,
        figures,
        progress: !quiet,
    };
    let report = sweep::sweep(&current_exe()?, &opts).map_err(|e| match e {
        SweepError::Set(_) | SweepError::InvalidBase(_) | SweepError::InvalidCell { .. } => CliError::input(e),
        _ => CliError::failed(e),
    })?;
    let table = sweep::table(&report);
    let md = format!(
        "# Sweep of {}{}\n\n{}\n\n{table}",
        config.display(),
        if report.interrupted {
            format!(" (interrupted: {} of {} cells)", report.cells.len(), report.total_cells)
        } else {
            String::new()
        },
        sets.iter().map(|s| format!("- `--set {s}`")).collect::<Vec<_>>().join("\n")
    );
    let csv = sweep::csv(&report).map_err(|e| CliError::failed(format!("sweep.csv: {e}")))?;
    write_file(&out.join("sweep.md"), &md)?;
    write_file(&out.join("sweep.csv"), &csv)?;
    write_file(&out.join("sweep.json"), &serde_json::to_string_pretty(&report).unwrap_or_default())?;
    match sweep::plots(&report, &out) {
        Ok(figures) => {
            for f in figures {
                eprintln!("figure: {}", f.display());
            }
        }
        Err(e) => eprintln!("warning: sweep figures: {e}"),
    }
    println(out.display());
    print(&table);
    if report.interrupted {
        return Err(CliError::Interrupted(format!(
            "sweep interrupted: the table holds the {} finished cells of {}",
            report.cells.len(),
            report.total_cells
        )));
    }
    let missing = report.cells.iter().filter(|c| c.joints.is_empty()).count();
    if missing > 0 {
        return Err(CliError::failed(format!("{missing} cell(s) left no run log (see their run directories)")));
    }
    Ok(())
}

/// `--set KEY=VALUE ...` applied to the loaded configuration.
fn apply_sets(loaded: config::Loaded, config: &Path, sets: &[String]) -> Result<config::Loaded, CliError> {
    if sets.is_empty() {
        return Ok(loaded);
    }
    let joined = sets.iter().map(|s| format!("--set {s}")).collect::<Vec<_>>().join(" ");
    let axes: Vec<_> =
        sets.iter().map(|s| config::set::SetAxis::parse_single(s)).collect::<Result<_, _>>().map_err(CliError::input)?;
    let names: Vec<String> = loaded.model().joints.iter().map(|j| j.name.clone()).collect();
    let picks: Vec<_> = axes.iter().map(|a| (a, 0)).collect();
    let text = config::set::apply(&loaded.text, config, &picks, &names).map_err(CliError::input)?;
    config::load_str(&format!("# {} with {joined}\n\n{text}", config.display()), config)
        .map_err(|e| CliError::input(format!("with {joined}: {e}")))
}

fn run(command: Command) -> Result<(), CliError> {
    let Command::Run {
        config,
        out,
        duration,
        mode,
        seed,
        wait,
        in_process,
        faults,
        restart,
        sets,
        no_reference,
        no_csv,
        rt,
        no_timestamps,
        listen,
        certs,
        insecure,
        view,
        view_rate_hz,
        view_public,
        quiet,
    } = command
    else {
        unreachable!()
    };
    mrm_protocol::wait::install_termination_handler();
    let loaded = apply_sets(config::load(&config).map_err(CliError::input)?, &config, &sets)?;
    // Never silent: a balanced inertia is said at every run.
    for note in &loaded.model().balanced_inertias {
        eprintln!("note: {}: [robot] balance_inertia: {note}", config.display());
    }
    if let Some(d) = duration {
        for (c, col) in loaded.config.collisions.iter().enumerate() {
            if col.start_s >= d {
                eprintln!("note: collision[{c}] at {} s is after the end of this {d} s run: it will not happen", col.start_s);
            }
        }
    }
    let opts = crate::run::RunOptions {
        out,
        duration_s: duration,
        mode,
        seed,
        wait,
        in_process,
        progress: !quiet,
        faults,
        restart,
        no_reference,
        no_csv,
        rt,
        timestamps: no_timestamps.then_some(false),
        listen,
        certs: certs.map(|d| std::fs::canonicalize(&d).unwrap_or(d)),
        insecure,
        view: view.map(|addr| crate::viewer::live::ViewOptions { addr, rate_hz: view_rate_hz, public: view_public }),
        ..Default::default()
    };
    let outcome = crate::run::run(loaded, &opts).map_err(|e| match e {
        crate::run::RunSetupError::Config(_) | crate::run::RunSetupError::View(_) => CliError::input(e),
        _ => CliError::failed(e),
    })?;
    let s = &outcome.summary;
    println(outcome.dir.display());
    eprintln!(
        "{}: {} ticks ({:.2} s simulated) in {:.2} s wall (RTF {:.1}x), {} mode, {}",
        s.status,
        s.ticks,
        s.sim_duration_s,
        s.wall_s,
        s.realtime_factor,
        mrm_protocol::config_text(&s.mode),
        if s.deterministic { "deterministic" } else { "not deterministic" }
    );
    for j in &s.joints {
        let beyond = if j.ticks_beyond_position_limit + j.ticks_beyond_velocity_limit > 0 {
            format!(
                ", beyond limits {} ticks (position) {} (velocity)",
                j.ticks_beyond_position_limit, j.ticks_beyond_velocity_limit
            )
        } else {
            String::new()
        };
        eprintln!(
            "  {:<16} rms error {:.3e} rad, max {:.3e} rad, peak torque {:.4} N m, deadline misses {}, fallback ticks {}{beyond}",
            j.name, j.rms_error_rad, j.max_abs_error_rad, j.peak_torque_nm, j.deadline_misses, j.fallback_ticks
        );
    }
    if let Some(layer) = s.physics.as_ref().and_then(|p| p.friction_layer).filter(|l| !l.stable) {
        eprintln!(
            "  warning: the friction layer's rate x step reached {:.2} at tick {} (> 2: RK4 is unstable there); \
             increase plant.substeps or the regularisation velocity, or use plant.integrator = \"ros34pw2\"",
            layer.max_rate_step, layer.max_at_tick
        );
    }
    if let Some(l) = crate::run::read_latency(&outcome.dir) {
        eprintln!("  latency: {}", l.one_line());
    }
    for h in &s.hosts {
        let twins = if h.standby_joints.is_empty() { String::new() } else { format!(", twins of {:?}", h.standby_joints) };
        eprintln!(
            "  host {:<12} joints {:?}{twins}, lost {} time(s), {} command(s) refused, {}",
            h.name,
            h.joints,
            h.losses,
            h.refused_commands,
            if h.connected_at_end { "connected at the end" } else { "not connected at the end" }
        );
    }
    match outcome.exit {
        crate::run::RunExit::Completed => Ok(()),
        crate::run::RunExit::Failed(e) => Err(CliError::failed(e)),
        crate::run::RunExit::Interrupted => Err(CliError::Interrupted(String::new())),
    }
}
