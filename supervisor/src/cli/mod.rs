//! The `mrm` command line: every subcommand and flag (clap). `main` parses with [`Cli`] and
//! hands it to [`dispatch`], which runs one function per subcommand ([`subcommands`]); each
//! ends in `Ok` or a [`CliError`] carrying its exit code ([`exit`]). Tests parse the
//! invocations the docs show with [`Cli`].

mod bench;
pub mod exit;
pub mod subcommands;

pub use exit::CliError;
pub use subcommands::dispatch;

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// Decentralized robust zero-sum ADP control of modular robot manipulators.
#[derive(Parser)]
#[command(name = "mrm", version, about)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Check a configuration and print the assembled robot and controllers.
    Validate {
        /// Configuration file (TOML).
        config: PathBuf,
    },
    /// Write a commented, valid configuration for a robot description: every moving joint
    /// gets the smallest catalogue module that holds its static gravity load, a reference
    /// inside its limits and the `module_scaled` controller; joints that cannot be modules are
    /// locked (docs/config.md, "mrm init").
    Init {
        /// The robot description (URDF, expanded).
        #[arg(long)]
        urdf: PathBuf,
        /// The configuration to write (default `<URDF stem>.toml` in the current directory);
        /// never overwritten.
        #[arg(long)]
        out: Option<PathBuf>,
        /// A module catalogue (TOML with `[modules.NAME]` sections) instead of the built-in
        /// Harmonic Drive SHA one.
        #[arg(long)]
        catalogue: Option<PathBuf>,
        /// Lock a joint at a position, `NAME=VALUE` (rad, or m for prismatic joints; repeatable).
        #[arg(long = "lock", value_name = "NAME=VALUE")]
        locks: Vec<String>,
        /// Peak torque a module must have per N m of static gravity load.
        #[arg(long, default_value_t = 2.0)]
        margin: f64,
        /// `run.duration_s` of the written file, s.
        #[arg(long, default_value_t = 10.0)]
        duration: f64,
        /// Balance link inertias that violate the triangle inequality instead of refusing the
        /// URDF (`[robot] balance_inertia = true` in the written file; each change is listed).
        #[arg(long)]
        balance_inertia: bool,
    },
    /// Evaluate the robot's dynamics for JSON lines read from stdin.
    Dynamics {
        /// A URDF file.
        #[arg(long, conflicts_with = "config", required_unless_present = "config")]
        urdf: Option<PathBuf>,
        /// Lock a URDF joint at a position, `NAME=VALUE` (repeatable; as `[robot] locked_joints`).
        #[arg(long = "lock", value_name = "NAME=VALUE", requires = "urdf")]
        locks: Vec<String>,
        /// Rotor inertia I_m of every joint, kg m^2 (simple armature model; needs --gear-ratio).
        #[arg(long, requires = "gear_ratio", requires = "urdf")]
        rotor_inertia: Option<f64>,
        /// Gear ratio of every joint (needs --rotor-inertia).
        #[arg(long, requires = "rotor_inertia", requires = "urdf")]
        gear_ratio: Option<f64>,
        /// A configuration file (its robot, modules and rotor model).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Print the JSON Schema of the configuration file (or of a run's summary.json, or of one
    /// line of its events.jsonl).
    Schema {
        /// The schema of `summary.json` instead.
        #[arg(long, conflicts_with = "events")]
        summary: bool,
        /// The schema of one line of `events.jsonl` instead (every event kind and its fields).
        #[arg(long)]
        events: bool,
    },
    /// Run a configuration: a plant process and one agent process per joint (or in-process).
    Run {
        /// Configuration file (TOML).
        config: PathBuf,
        /// Run directory (default `runs/<timestamp>-<name>/`); must not exist or be empty.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override `run.duration_s`, s.
        #[arg(long)]
        duration: Option<f64>,
        /// Override `run.mode`.
        #[arg(long, value_enum)]
        mode: Option<mrm_protocol::RunMode>,
        /// Override `run.seed`.
        #[arg(long)]
        seed: Option<u64>,
        /// Override `runtime.wait`.
        #[arg(long, value_enum)]
        wait: Option<mrm_protocol::wait::WaitStrategy>,
        /// Run the plant and the controllers in this process, without IPC.
        #[arg(long)]
        in_process: bool,
        /// A fault to inject, e.g. `kill:joint=1@6s`, `stall:joint=0@3s..3.5s`,
        /// `delay:joint=0@4s..6s,d=3ms,jitter=1ms`, `drop:joint=1@5s..7s,p=0.2`,
        /// `corrupt:joint=0@5s,value=nan` (repeatable; docs/faults.md).
        #[arg(long = "fault", value_name = "SPEC")]
        faults: Vec<String>,
        /// Override the restart policy of every joint.
        #[arg(long, value_enum)]
        restart: Option<mrm_protocol::faults::RestartPolicy>,
        /// Change one configuration value for this run, `KEY=VALUE` (repeatable; the keys of
        /// `mrm sweep`: `joint[elbow].controller.r_weight=100`, `run.seed=7`; docs/config.md).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Skip the in-process reference runs (fault-free for a run with faults, collision-free
        /// for a run with collisions) and their deviation metrics.
        #[arg(long)]
        no_reference: bool,
        /// Write no ticks.csv beside the run (`mrm export RUN --format csv` writes it later):
        /// for long runs and for measuring the control loop alone.
        #[arg(long)]
        no_csv: bool,
        /// Ask for SCHED_FIFO (priority 80), locked memory and CPU affinity (plant on CPU 0,
        /// agents on the others), unless the config has its own `[runtime.rt]`.
        #[arg(long)]
        rt: bool,
        /// Do not timestamp the hops (`runtime.timestamps = false`): no latency histograms.
        #[arg(long)]
        no_timestamps: bool,
        /// Listen for host daemons and remote agents on this zenoh endpoint, e.g.
        /// `tls/10.0.0.1:7447` (overrides `runtime.listen`; docs/multi-host.md).
        #[arg(long, value_name = "ENDPOINT")]
        listen: Option<String>,
        /// The supervisor's certificates, written by `mrm certs` (overrides
        /// `runtime.zenoh.certs`): mutual TLS on a `tls/` endpoint, each host admitted under its
        /// certificate's name and to its own keys only.
        #[arg(long, value_name = "DIR")]
        certs: Option<PathBuf>,
        /// Accept plain TCP on an address other machines reach (`runtime.zenoh.insecure`):
        /// anyone who reaches the port can pose as a host and steer the joints.
        #[arg(long)]
        insecure: bool,
        /// Serve the run live to Foxglove (WebSocket) on this address while it goes: the arm in
        /// 3D, the joints, the events (docs/outputs.md, "Viewers"); default 127.0.0.1:8765.
        #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = crate::viewer::live::DEFAULT_VIEW_ADDR)]
        view: Option<std::net::SocketAddr>,
        /// Rate of the live view's samples, Hz of simulated time (and at most twice that per
        /// second of wall time, for a lockstep run faster than real time).
        #[arg(long = "view-rate", value_name = "HZ", default_value_t = crate::viewer::DEFAULT_VIEW_RATE_HZ, value_parser = rate_hz, requires = "view")]
        view_rate_hz: f64,
        /// Serve `--view` on an address that is not loopback (the protocol has no
        /// authentication: anyone who reaches the port sees the run).
        #[arg(long = "view-public", requires = "view")]
        view_public: bool,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run the joint agents a supervisor on another machine places on this one
    /// (`[[joint]] host = "NAME"`): connect to it, start, watch and restart them on its orders
    /// (docs/multi-host.md).
    Host {
        /// The supervisor's endpoint (`mrm run --listen`), e.g. `tls/10.0.0.1:7447`.
        #[arg(long, value_name = "ENDPOINT")]
        connect: String,
        /// This host's identity, written by `mrm certs` (`DIR/NAME`): mutual TLS, and the
        /// host's name is the certificate's. Passed to the agents too.
        #[arg(long, value_name = "DIR")]
        certs: Option<PathBuf>,
        /// This host's name, as `[[joint]] host` gives it (default: the certificate's name,
        /// else the machine's host name).
        #[arg(long)]
        name: Option<String>,
        /// A zenoh configuration file (TLS, access control), passed to the agents too.
        #[arg(long, value_name = "FILE")]
        zenoh_config: Option<PathBuf>,
        /// Accept plain TCP to an address that is not loopback: no authentication either way.
        #[arg(long)]
        insecure: bool,
        /// Where agent specs and logs go (default `$TMPDIR/mrm-host-NAME`).
        #[arg(long, value_name = "DIR")]
        work_dir: Option<PathBuf>,
        /// Exit when the first run ends.
        #[arg(long)]
        once: bool,
        /// A module program this host may run, `NAME=COMMAND` (repeatable): a joint with
        /// `host = THIS` and `[joint.controller] program = "NAME"` runs COMMAND (split on
        /// whitespace, paths relative to the working directory). Nothing else is ever run: a
        /// command never comes over the network.
        #[arg(long, value_name = "NAME=COMMAND")]
        allow: Vec<String>,
    },
    /// Certificates for runs across hosts: an authority, the supervisor's identity and one per
    /// host, for mutual TLS (`mrm run --certs DIR`, `mrm host --certs DIR/NAME`;
    /// docs/multi-host.md, "Secure by default"). An existing DIR keeps its authority and gets
    /// the new hosts; nothing is overwritten.
    Certs {
        /// The directory to write (created, mode 0700).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// A host to certify, as `[[joint]] host` names it (repeatable).
        #[arg(long = "host", value_name = "NAME")]
        hosts: Vec<String>,
        /// A name or address the supervisor is reached at, as in `tls/ADDR:PORT` (repeatable;
        /// default localhost, 127.0.0.1 and ::1). Used when the supervisor's identity is made.
        #[arg(long = "address", value_name = "ADDR")]
        addresses: Vec<String>,
        /// Days the certificates are valid.
        #[arg(long, default_value_t = 365, value_parser = clap::value_parser!(u32).range(1..=36500))]
        days: u32,
    },
    /// Figures and metrics of a run (PNG files and metrics.md in the run directory).
    Report {
        /// The run directory.
        run_dir: PathBuf,
        /// Compare with this reference run directory (default: RUN_DIR/reference or
        /// RUN_DIR/collision_free when present).
        #[arg(long)]
        against: Option<PathBuf>,
    },
    /// Runs of one experiment side by side (controllers, parameters, faults): one table and
    /// overlaid figures of the position errors, torques and collision deviations (docs/controllers.md).
    Compare {
        /// Two or more run directories.
        #[arg(required = true, num_args = 2..)]
        runs: Vec<PathBuf>,
        /// Output directory: compare.md, compare.json and the figures (default
        /// `runs/<timestamp>-compare/`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The tick log of a run as CSV or MCAP (Foxglove, PlotJuggler), cut to a window and joints.
    Export {
        /// The run directory.
        run_dir: PathBuf,
        /// Output format.
        #[arg(long, value_enum)]
        format: crate::commands::export::ExportFormat,
        /// First simulated time kept, s.
        #[arg(long = "from", value_name = "S")]
        from_s: Option<f64>,
        /// Last simulated time kept, s.
        #[arg(long = "to", value_name = "S")]
        to_s: Option<f64>,
        /// Joints kept, by name (comma-separated; default all).
        #[arg(long, value_delimiter = ',')]
        joints: Vec<String>,
        /// Output file (default RUN_DIR/ticks.csv, RUN_DIR/export.csv for a cut, RUN_DIR/ticks.mcap,
        /// RUN_DIR/robot.urdf).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Rate of the 3D channels of an MCAP export (`/tf`, `/scene`), Hz; every tick at or above
        /// the control rate.
        #[arg(long = "tf-rate", value_name = "HZ", default_value_t = crate::viewer::DEFAULT_VIEW_RATE_HZ, value_parser = rate_hz)]
        tf_rate_hz: f64,
    },
    /// N runs with random faults drawn from a seed, in parallel, and one table.
    Campaign {
        /// Configuration file (TOML).
        config: PathBuf,
        /// Number of runs.
        #[arg(long, default_value_t = 20)]
        runs: usize,
        /// Seed of the fault draws.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Override `run.duration_s` of every run, s.
        #[arg(long)]
        duration: Option<f64>,
        /// Override `run.mode` of every run; `realtime` adds each fault's collateral damage to
        /// the table and runs one at a time unless `--jobs` says otherwise.
        #[arg(long, value_enum)]
        mode: Option<mrm_protocol::RunMode>,
        /// Override `runtime.standby` of every run: `hot` gives every joint a hot standby twin
        /// (compare with the same campaign without it).
        #[arg(long, value_enum)]
        standby: Option<crate::config::Standby>,
        /// Campaign directory (default `runs/<timestamp>-campaign-<name>/`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs in parallel (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// The cartesian product of `--set` values, each cell a full run, in parallel, and one table
    /// of the collision and tracking metrics (sweep.md, sweep.csv, sweep.json).
    Sweep {
        /// Base configuration file (TOML).
        config: PathBuf,
        /// `KEY=V1,V2,...`: a dotted key of the configuration and its values (repeatable; the
        /// cells are the product). `joint.controller.profile=paper,paper_1khz_safe`,
        /// `collision.measured_fraction=1,0.7,0`, `joint[1].controller.r_weight=10,1000`.
        #[arg(long = "set", value_name = "KEY=V1,V2,...", required = true)]
        sets: Vec<String>,
        /// Override `run.duration_s` of every cell, s.
        #[arg(long)]
        duration: Option<f64>,
        /// Sweep directory (default `runs/<timestamp>-sweep-<name>/`); must not exist or be empty.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Cells in parallel (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Run each cell in-process (no IPC; same numbers in lockstep, faster).
        #[arg(long)]
        in_process: bool,
        /// Also write every cell's figures (`mrm report`).
        #[arg(long)]
        figures: bool,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        bench: BenchCommand,
    },
    /// Remove iceoryx2 resources and locks of dead runs (never those of a live run).
    Clean {
        /// Only list what would be removed.
        #[arg(long)]
        dry_run: bool,
    },
    /// (internal) The plant process of a run.
    #[command(hide = true)]
    Plant {
        /// The plant spec written by the supervisor.
        #[arg(long)]
        spec: PathBuf,
    },
    /// (internal) A joint agent process of a run.
    #[command(hide = true)]
    Agent {
        /// The agent spec written by the supervisor.
        #[arg(long)]
        spec: PathBuf,
        /// Bare transport (echo, no controller).
        #[arg(long)]
        bare: bool,
        /// Remote agent: the supervisor's zenoh endpoint (set by `mrm host`).
        #[arg(long, value_name = "ENDPOINT")]
        zenoh_connect: Option<String>,
        /// Remote agent: a zenoh configuration file.
        #[arg(long, value_name = "FILE")]
        zenoh_config: Option<PathBuf>,
        /// Remote agent: its host's identity of `mrm certs` (set by `mrm host`).
        #[arg(long, value_name = "DIR", requires = "zenoh_connect")]
        certs: Option<PathBuf>,
        /// Remote agent: plain TCP accepted to an address that is not loopback (set by `mrm host`).
        #[arg(long, requires = "zenoh_connect")]
        insecure: bool,
        /// Remote agent: the argv (JSON) of the allow-list entry to relay to (set by `mrm host`).
        #[arg(long, value_name = "JSON", requires = "zenoh_connect")]
        module_program: Option<String>,
    },
}

/// `mrm bench` subcommands.
#[derive(Subcommand)]
pub enum BenchCommand {
    /// One long run with the memory of each process sampled over time, the latency and deadline
    /// misses per interval, and a check that every tick was logged (docs/benchmarks.md).
    Soak {
        /// Configuration file.
        #[arg(long, default_value = "configs/six_dof.toml")]
        config: PathBuf,
        /// Run mode.
        #[arg(long, value_enum, default_value = "realtime")]
        mode: mrm_protocol::RunMode,
        /// Simulated duration, s.
        #[arg(long, default_value_t = 1800.0)]
        duration: f64,
        /// Latency interval, s.
        #[arg(long, default_value_t = 300.0)]
        interval: f64,
        /// Memory sample period, s.
        #[arg(long, default_value_t = 1.0)]
        sample: f64,
        /// Write no ticks.csv.
        #[arg(long)]
        no_csv: bool,
        /// Serve the run live (`mrm run --view`) on this address and keep a client attached
        /// that subscribes to every channel for the whole soak.
        #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = crate::viewer::live::DEFAULT_VIEW_ADDR)]
        view: Option<std::net::SocketAddr>,
        /// Output directory (default runs/bench-soak-TIMESTAMP).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Lockstep ticks/s of the full system beside the bare transport and the in-process runner.
    Throughput {
        /// Joint counts of the synthetic chains (`--joints ''` or `--joints none` for none).
        #[arg(long, value_delimiter = ',', default_value = "1,2,6,12", value_parser = joint_count_or_none)]
        joints: Vec<Option<usize>>,
        /// A real configuration to measure as well (repeatable), e.g. `configs/six_dof.toml`.
        #[arg(long = "config")]
        configs: Vec<PathBuf>,
        /// A change applied to every `--config`, `KEY=VALUE` as in `mrm run --set` (repeatable).
        #[arg(long = "set")]
        sets: Vec<String>,
        /// A variant of every `--config` measured beside it in the same invocation, `KEY=VALUE`
        /// on top of the `--set` changes (repeatable: one variant each), e.g.
        /// `--variant plant.integrator=rk4_adaptive`.
        #[arg(long = "variant")]
        variants: Vec<String>,
        /// Draw cost against robot size of the synthetic chains (log-log, fitted exponents) to
        /// this PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Wait strategies.
        #[arg(long, value_delimiter = ',', value_enum, default_values = ["block", "yield", "spin_then_block"])]
        wait: Vec<mrm_protocol::wait::WaitStrategy>,
        /// Ticks per run.
        #[arg(long, default_value_t = 20000)]
        ticks: u64,
        /// Runs per cell (the median is reported).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Also write the report as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Whether the controllers of an in-process run gain from a second core: their time per
    /// tick in one thread and split over two, per chain size (docs/benchmarks.md).
    Controllers {
        /// Joint counts.
        #[arg(long, value_delimiter = ',', default_value = "6,12,24,48")]
        joints: Vec<usize>,
        /// Ticks per run.
        #[arg(long, default_value_t = 5000)]
        ticks: u64,
        /// Runs per cell and variant (the median is reported).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
    /// Per-hop latency percentiles over joints x rates x wait strategies, each cell beside the
    /// bare transport, plus the cost of timestamping (docs/benchmarks.md).
    Latency {
        /// Joint counts.
        #[arg(long, value_delimiter = ',', default_value = "1,2,6,12")]
        joints: Vec<usize>,
        /// Control rates: Hz (`500`, `2k`) or `max` for back-to-back lockstep.
        #[arg(long, value_delimiter = ',', default_value = "500,1000,2000,4000,max")]
        rates: Vec<String>,
        /// Wait strategies.
        #[arg(long, value_delimiter = ',', value_enum, default_values = ["block", "yield", "spin_then_block"])]
        wait: Vec<mrm_protocol::wait::WaitStrategy>,
        /// Length of each realtime cell, s.
        #[arg(long, default_value_t = 2.0)]
        duration: f64,
        /// Ticks of each back-to-back cell.
        #[arg(long, default_value_t = 20000)]
        ticks: u64,
        /// Runs per cell and side (percentiles: median over the repeats).
        #[arg(long, default_value_t = 1)]
        repeats: usize,
        /// Runs each way of the timestamping-cost measurement (0 skips it).
        #[arg(long, default_value_t = 5)]
        timestamp_cost_repeats: usize,
        /// Ask for SCHED_FIFO (priority 80), locked memory and CPU affinity (plant on CPU 0,
        /// agents on the others); the report says what was granted.
        #[arg(long)]
        rt: bool,
        /// Output directory: latency_bench.json, latency_bench.md and the figures (default
        /// `runs/<timestamp>-bench-latency/`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also write the JSON report here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// No figures.
        #[arg(long)]
        no_plots: bool,
        /// `shm` (every agent on this machine) or `zenoh` (every agent on the host daemon
        /// `--host`, beside the bare zenoh round trip to it; needs `--listen` and `--host`).
        #[arg(long, value_parser = ["shm", "zenoh"], default_value = "shm")]
        transport: String,
        /// `--transport zenoh`: the endpoint to listen on, e.g. `tcp/10.0.0.1:7447`.
        #[arg(long, value_name = "ENDPOINT")]
        listen: Option<String>,
        /// `--transport zenoh`: the host daemon that runs the agents (`mrm host --name`).
        #[arg(long)]
        host: Option<String>,
        /// `--transport zenoh`: a zenoh configuration file.
        #[arg(long, value_name = "FILE")]
        zenoh_config: Option<PathBuf>,
        /// `--transport zenoh`: the supervisor's certificates of `mrm certs` (a `tls/` endpoint;
        /// docs/multi-host.md, "Secure by default").
        #[arg(long, value_name = "DIR")]
        certs: Option<PathBuf>,
        /// `--transport zenoh`: accept plain TCP on an address other machines reach.
        #[arg(long)]
        insecure: bool,
        /// A module program to measure on every joint beside the built-in module, as a TOML
        /// array: `--module '["python3", "examples/controllers/pd.py"]'` (paths relative to
        /// the working directory).
        #[arg(long, value_name = "COMMAND")]
        module: Option<String>,
        /// The `params` table of `--module`, as a TOML inline table: `--module-params '{ kp = 2.0, kd = 0.08 }'`.
        #[arg(long, value_name = "TABLE", requires = "module")]
        module_params: Option<String>,
    },
}

/// One entry of `mrm bench throughput --joints`: a joint count, or nothing (`''`, `none`).
fn joint_count_or_none(s: &str) -> Result<Option<usize>, String> {
    match s.trim() {
        "" | "none" => Ok(None),
        n => n.parse().map(Some).map_err(|e| format!("`{n}`: {e} (a joint count, or `none`)")),
    }
}

/// A rate in Hz on the command line: finite and above 0.
fn rate_hz(s: &str) -> Result<f64, String> {
    let rate: f64 = s.parse().map_err(|e| format!("{s:?} is not a number: {e}"))?;
    if rate.is_finite() && rate > 0.0 { Ok(rate) } else { Err(format!("{s}: a rate must be above 0 Hz")) }
}
