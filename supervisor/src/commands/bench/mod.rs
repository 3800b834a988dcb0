//! `mrm bench`: benchmarks of the distributed system, each measured side by side with its
//! baseline in the same invocation (this machine kind is noisy: ratios taken in one run are
//! meaningful, absolute times between runs much less).
//!
//! - [`throughput`]: lockstep ticks per second, full system vs bare transport vs in-process;
//! - [`latency`]: per-hop latency percentiles over joints x rates x wait strategies, full
//!   system vs bare transport, plus the cost of timestamping;
//! - [`soak`]: one long run with its memory sampled over time, its latency per interval and a
//!   check that every tick was logged.

pub mod latency;
pub mod parallel;
pub mod soak;
pub mod throughput;

pub use throughput::{ConfigUnderTest, ThroughputReport, throughput, throughput_table};

use std::path::PathBuf;

/// Why a benchmark could not finish.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// An argument makes the benchmark empty or impossible.
    #[error("{0}")]
    Argument(String),
    /// A benchmark configuration (a given file or a synthetic chain) did not load.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// A benchmark run could not start.
    #[error(transparent)]
    Setup(#[from] crate::run::RunSetupError),
    /// A benchmark run failed.
    #[error("{}: {failure}", run_dir.display())]
    RunFailed {
        /// The run's directory (removed afterwards).
        run_dir: PathBuf,
        /// Why it failed.
        failure: crate::run::RunFailure,
    },
    /// A benchmark run was interrupted (SIGINT/SIGTERM).
    #[error("{}: interrupted", run_dir.display())]
    Interrupted {
        /// The run's directory.
        run_dir: PathBuf,
    },
    /// A run completed but wrote no `latency.json`.
    #[error("{}: no latency.json", run_dir.display())]
    NoLatency {
        /// The run's directory.
        run_dir: PathBuf,
    },
    /// A `--set` of `mrm bench throughput` does not apply to a `--config`.
    #[error("{}: --set: {message}", config.display())]
    Set {
        /// The configuration.
        config: PathBuf,
        /// Why.
        message: String,
    },
    /// A scratch file or directory could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The file-system error.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
}

impl BenchError {
    fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> BenchError + '_ {
        move |source| BenchError::Io { path: path.to_path_buf(), source }
    }

    /// The error of a run that did not complete.
    fn run_ended(run_dir: &std::path::Path, exit: crate::run::RunExit) -> BenchError {
        match exit {
            crate::run::RunExit::Failed(failure) => BenchError::RunFailed { run_dir: run_dir.to_path_buf(), failure },
            _ => BenchError::Interrupted { run_dir: run_dir.to_path_buf() },
        }
    }
}

/// A synthetic n-joint configuration for benchmarks (TOML text), one RK4 step per 1 ms tick
/// (`integrator = "rk4"`, the fixed-cost reference, whatever the default integrator).
pub fn synthetic_config(n: usize, ticks: u64) -> String {
    synthetic_config_substeps(n, ticks, 1)
}

/// As [`synthetic_config`] with `substeps` RK4 steps per tick (control rates below 1 kHz need
/// more than one to keep the plant step at or below 1 ms, the friction regularisation's limit).
pub fn synthetic_config_substeps(n: usize, ticks: u64, substeps: u32) -> String {
    let mut s = format!(
        r#"name = "bench_{n}dof"
description = "synthetic {n}-joint planar chain for throughput and latency benchmarks"
[run]
duration_s = {duration}
control_rate_hz = 1000.0
seed = 1
[plant]
integrator = "rk4"
substeps = {substeps}
rotor_model = "armature"
[robot.assembly]
[modules.m]
rotor_inertia_kgm2 = 1.2e-5
gear_ratio = 100.0
motor_torque_limit_nm = 0.5
axis = [0.0, 1.0, 0.0]
[modules.m.friction]
regularization_velocity_rad_s = 0.05
[links.l]
mass_kg = 0.5
com_m = [0.0, 0.0, 0.05]
inertia_kgm2 = {{ ixx = 4.2e-4, iyy = 4.2e-4, izz = 2.0e-5 }}
output = {{ xyz_m = [0.0, 0.0, 0.1] }}
"#,
        duration = ticks as f64 / 1000.0
    );
    for i in 0..n {
        s.push_str(&format!(
            "[[joint]]\nname = \"j{i}\"\nmodule = \"m\"\nlink = \"l\"\nreference = {{ kind = \"sine\", amplitude_rad = 0.05, period_s = {} }}\n",
            1.0 + 0.1 * i as f64
        ));
    }
    s
}

/// The median of `v` (the upper one for an even count; 0 for none).
pub fn median(v: &[f64]) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
    s.sort_by(f64::total_cmp);
    if s.is_empty() { 0.0 } else { s[s.len() / 2] }
}
