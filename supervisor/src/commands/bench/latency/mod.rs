//! `mrm bench latency`: per-hop latency percentiles of the distributed system over a sweep of
//! joint counts x control rates x wait strategies, each cell beside the bare transport (the
//! same process layout, services, messages and wait strategy, echo agents, no physics, no
//! controller, no log) measured in the same invocation, so that every cell's overhead is a
//! ratio taken side by side.
//!
//! A realtime cell runs the synthetic n-joint chain of [`super::synthetic_config`] paced at the
//! rate for `duration_s`; a back-to-back cell runs it in lockstep (the plant publishes the next
//! tick as soon as every answer is in) for `back_to_back_ticks`. The numbers come from each
//! run's `latency.json` (the plant's HDR histograms, `mrm_protocol::latency`). With several
//! repeats, every percentile is the median over the repeats and the deadline misses are summed.
//!
//! The cost of timestamping is measured on its own: lockstep back-to-back throughput of the full
//! system with `runtime.timestamps` on and off, interleaved, median of the repeats.
//!
//! Defaults: joints 1, 2, 6, 12; rates 500, 1000, 2000, 4000 Hz and back-to-back; waits
//! `block`, `yield`, `spin_then_block`; 2 s per realtime cell; 20000 back-to-back ticks;
//! 1 repeat; 5 timestamping-cost repeats.

use std::path::{Path, PathBuf};

use mrm_protocol::RunMode;
use mrm_protocol::config_text;
use mrm_protocol::latency::{LatencyReport, Percentiles};
use mrm_protocol::wait::WaitStrategy;
use serde::{Deserialize, Serialize};

mod report;

pub use report::{latency_table, plots};

use super::{BenchError, median, synthetic_config_substeps};
use crate::config;
use crate::run::{self, RunOptions};

/// A control rate of the sweep.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rate {
    /// Realtime, paced at this rate, Hz.
    Hz(f64),
    /// Lockstep, ticks back to back.
    BackToBack,
}

/// A `--rates` value that is not a rate.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}`: a rate is a number of Hz in (0, 100000] (e.g. 1000, 2k) or `max` (back-to-back)")]
pub struct BadRate(pub String);

impl Rate {
    /// Parses `500`, `1000`, `2k`, `4khz`, `max` or `back-to-back`.
    pub fn parse(s: &str) -> Result<Rate, BadRate> {
        let t = s.trim().to_ascii_lowercase();
        if matches!(t.as_str(), "max" | "b2b" | "back-to-back" | "back_to_back") {
            return Ok(Rate::BackToBack);
        }
        let t = t.trim_end_matches("hz");
        let (num, scale) = match t.strip_suffix('k') {
            Some(n) => (n, 1e3),
            None => (t, 1.0),
        };
        match num.parse::<f64>() {
            Ok(v) if v.is_finite() && v > 0.0 && v * scale <= 100_000.0 => Ok(Rate::Hz(v * scale)),
            _ => Err(BadRate(s.to_string())),
        }
    }

    /// Short label (`1000 Hz`, `back-to-back`).
    pub fn label(&self) -> String {
        match self {
            Rate::Hz(h) => format!("{h:.0} Hz"),
            Rate::BackToBack => "back-to-back".into(),
        }
    }

    fn slug(&self) -> String {
        match self {
            Rate::Hz(h) => format!("{h:.0}hz"),
            Rate::BackToBack => "b2b".into(),
        }
    }
}

/// What to sweep.
#[derive(Clone, Debug)]
pub struct LatencyBenchOptions {
    /// Joint counts.
    pub joints: Vec<usize>,
    /// Rates.
    pub rates: Vec<Rate>,
    /// Wait strategies.
    pub waits: Vec<WaitStrategy>,
    /// Length of a realtime cell, s.
    pub duration_s: f64,
    /// Ticks of a back-to-back cell.
    pub back_to_back_ticks: u64,
    /// Runs per cell and side.
    pub repeats: usize,
    /// Interleaved runs per side of the timestamping-cost measurement (0: skip it).
    pub timestamp_cost_repeats: usize,
    /// Ask for SCHED_FIFO, locked memory and CPU affinity (`RtRequest::recommended`).
    pub rt: bool,
    /// Where the plots go (none: no plots).
    pub plots_dir: Option<PathBuf>,
    /// `--transport zenoh`: every joint on this host daemon, beside the bare zenoh round trip.
    pub remote: Option<RemoteTransport>,
    /// `--module`: a module program measured on every joint beside the built-in module.
    pub module: Option<ModuleUnderTest>,
}

/// `--module COMMAND --module-params TABLE`: a user's module program.
#[derive(Clone, Debug)]
pub struct ModuleUnderTest {
    /// The program and its arguments (absolute paths: the benchmark's configs live in a
    /// temporary directory).
    pub command: Vec<String>,
    /// Its `params` table.
    pub params: serde_json::Map<String, serde_json::Value>,
}

/// `--transport zenoh`: where the remote joints run.
#[derive(Clone, Debug)]
pub struct RemoteTransport {
    /// The endpoint the runs listen on (`--listen`).
    pub listen: String,
    /// The host daemon of every joint (`--host`).
    pub host: String,
    /// A zenoh configuration file.
    pub zenoh_config: Option<PathBuf>,
    /// The supervisor's certificates of `mrm certs` (`--certs`).
    pub certs: Option<PathBuf>,
    /// Accept plain TCP on an address other machines reach (`--insecure`).
    pub insecure: bool,
}

impl Default for LatencyBenchOptions {
    fn default() -> Self {
        LatencyBenchOptions {
            joints: vec![1, 2, 6, 12],
            rates: vec![Rate::Hz(500.0), Rate::Hz(1000.0), Rate::Hz(2000.0), Rate::Hz(4000.0), Rate::BackToBack],
            waits: vec![WaitStrategy::Block, WaitStrategy::Yield, WaitStrategy::SpinThenBlock],
            duration_s: 2.0,
            back_to_back_ticks: 20_000,
            repeats: 1,
            timestamp_cost_repeats: 5,
            rt: false,
            plots_dir: None,
            remote: None,
            module: None,
        }
    }
}

/// The latency of one side (full system or bare transport) of a cell.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SideStats {
    /// Round trip (plant publish to plant receive), every joint.
    pub round_trip: Percentiles,
    /// Plant publish to agent receive.
    pub plant_to_agent: Percentiles,
    /// Agent receive to agent send.
    pub agent_compute: Percentiles,
    /// Agent send to plant receive.
    pub agent_to_plant: Percentiles,
    /// Realtime tick start lateness; `None` back-to-back.
    pub tick_jitter: Option<Percentiles>,
    /// Realtime deadline misses (sum over repeats); `None` back-to-back.
    pub deadline_misses: Option<u64>,
    /// Realtime: misses / (ticks x joints).
    pub deadline_miss_fraction: Option<f64>,
    /// Ticks (sum over repeats).
    pub ticks: u64,
    /// CPU time stolen by the hypervisor during the runs, % (median over the repeats).
    pub cpu_steal_percent: Option<f64>,
    /// Round-trip CDF of the first repeat, `[us, fraction]`.
    pub round_trip_cdf: Vec<[f64; 2]>,
}

/// One cell of the sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatencyCell {
    /// Joints (agent processes).
    pub joints: usize,
    /// Rate.
    pub rate: Rate,
    /// Wait strategy.
    pub wait: WaitStrategy,
    /// Full system (physics and controllers).
    pub full: Option<SideStats>,
    /// Bare transport.
    pub bare: Option<SideStats>,
    /// Round-trip p50 of the full system over the bare transport's.
    pub p50_full_over_bare: Option<f64>,
    /// Round-trip p99 of the full system over the bare transport's.
    pub p99_full_over_bare: Option<f64>,
    /// `--transport zenoh`: the bare zenoh round trip to the host daemon at the same rate,
    /// measured between the runs of the cell (median over the repeats).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zenoh_bare: Option<Percentiles>,
    /// Round-trip p50 of the full system over the bare zenoh round trip's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p50_full_over_zenoh: Option<f64>,
    /// `--module`: the full system with the module program on every joint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub module: Option<SideStats>,
    /// Round-trip p50 of the module program's side over the built-in module's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p50_module_over_full: Option<f64>,
    /// Why a side could not be measured.
    pub error: Option<String>,
}

/// The cost of timestamping: throughput with and without.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimestampCost {
    /// Joints.
    pub joints: usize,
    /// Wait strategy.
    pub wait: WaitStrategy,
    /// Lockstep ticks/s with timestamps (median).
    pub with_timestamps_ticks_per_s: f64,
    /// Lockstep ticks/s without timestamps (median).
    pub without_timestamps_ticks_per_s: f64,
    /// Every repeat, with.
    pub with_repeats: Vec<f64>,
    /// Every repeat, without.
    pub without_repeats: Vec<f64>,
    /// `(without - with) / without`, %: the throughput lost to timestamping.
    pub cost_percent: f64,
}

/// The machine a report was measured on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    /// Online CPUs.
    pub cpus: usize,
    /// `model name` of /proc/cpuinfo.
    pub cpu_model: String,
    /// Kernel release.
    pub kernel: String,
    /// Clock source of CLOCK_MONOTONIC.
    pub clocksource: String,
}

impl Machine {
    /// This machine.
    pub fn this() -> Machine {
        let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default().trim().to_string();
        let cpu_model = read("/proc/cpuinfo")
            .lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split(':').nth(1))
            .unwrap_or("unknown")
            .trim()
            .to_string();
        Machine {
            cpus: mrm_protocol::rt::online_cpus(),
            cpu_model,
            kernel: read("/proc/sys/kernel/osrelease"),
            clocksource: read("/sys/devices/system/clocksource/clocksource0/current_clocksource"),
        }
    }
}

/// The result of `mrm bench latency`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatencyBenchReport {
    /// Where it ran.
    pub machine: Machine,
    /// Length of a realtime cell, s.
    pub duration_s: f64,
    /// Ticks of a back-to-back cell.
    pub back_to_back_ticks: u64,
    /// Runs per cell and side.
    pub repeats: usize,
    /// Whether real-time scheduling was asked for (`--rt`).
    pub rt_requested: bool,
    /// What the kernel granted each process of the first run (`summary.json` `rt` section).
    pub rt_granted: Option<crate::run::summary::RtSection>,
    /// Every cell, in sweep order (joints, then rate, then wait).
    pub cells: Vec<LatencyCell>,
    /// The cost of timestamping, per joint count.
    pub timestamp_cost: Vec<TimestampCost>,
    /// `--module`: the program measured beside the built-in module (empty without it).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub module_command: Vec<String>,
}

fn median_percentiles(v: &[Percentiles]) -> Percentiles {
    let m = |f: fn(&Percentiles) -> f64| median(&v.iter().map(f).collect::<Vec<_>>());
    Percentiles {
        count: v.iter().map(|p| p.count).sum(),
        min_us: m(|p| p.min_us),
        p50_us: m(|p| p.p50_us),
        p90_us: m(|p| p.p90_us),
        p99_us: m(|p| p.p99_us),
        p99_9_us: m(|p| p.p99_9_us),
        p99_99_us: m(|p| p.p99_99_us),
        max_us: m(|p| p.max_us),
        mean_us: m(|p| p.mean_us),
    }
}

/// Combines the reports of the repeats of one side.
pub fn combine(reports: &[LatencyReport]) -> SideStats {
    let hop = |f: fn(&LatencyReport) -> Percentiles| median_percentiles(&reports.iter().map(f).collect::<Vec<_>>());
    let jitters: Vec<Percentiles> = reports.iter().filter_map(|r| r.tick_jitter).collect();
    let misses: Option<u64> = reports.iter().map(|r| r.deadline_misses).sum();
    let ticks: u64 = reports.iter().map(|r| r.ticks).sum();
    let slots: u64 = reports.iter().map(|r| r.ticks * r.joints as u64).sum();
    SideStats {
        round_trip: hop(|r| r.all_joints.round_trip),
        plant_to_agent: hop(|r| r.all_joints.plant_to_agent),
        agent_compute: hop(|r| r.all_joints.agent_compute),
        agent_to_plant: hop(|r| r.all_joints.agent_to_plant),
        tick_jitter: (!jitters.is_empty()).then(|| median_percentiles(&jitters)),
        deadline_misses: misses,
        deadline_miss_fraction: misses.map(|m| if slots == 0 { 0.0 } else { m as f64 / slots as f64 }),
        ticks,
        cpu_steal_percent: {
            let st: Vec<f64> = reports.iter().filter_map(|r| r.cpu_steal_percent).collect();
            (!st.is_empty()).then(|| median(&st))
        },
        round_trip_cdf: reports.first().map(|r| r.round_trip_cdf.clone()).unwrap_or_default(),
    }
}

struct Cell<'a> {
    config: &'a Path,
    rate: Rate,
    wait: WaitStrategy,
}

/// What runs in the joint modules of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Side {
    /// The echo of the bare transport.
    Bare,
    /// The built-in module.
    Full,
    /// `--module`'s program.
    Module,
}

/// One run of a cell; returns its latency report (and the summary's `rt` section).
fn run_once(
    cell: &Cell<'_>,
    root: &Path,
    opts: &LatencyBenchOptions,
    side: Side,
    timestamps: bool,
) -> Result<(LatencyReport, Option<crate::run::summary::RtSection>, f64), BenchError> {
    let bare = side == Side::Bare;
    let mut loaded = config::load(cell.config)?;
    if let (Side::Module, Some(m)) = (side, &opts.module) {
        let mut c = loaded.config.clone();
        for j in &mut c.joints {
            j.controller = joint_agent::ControllerConfig {
                command: Some(m.command.clone()),
                params: Some(m.params.clone()),
                ..Default::default()
            };
        }
        loaded = config::resolve(c, &loaded.text, &loaded.path)?;
    }
    if let Some(r) = &opts.remote {
        let mut c = loaded.config.clone();
        for j in &mut c.joints {
            j.host = Some(r.host.clone());
        }
        let absolute = |p: &PathBuf| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()).display().to_string();
        if let Some(f) = &r.zenoh_config {
            c.runtime.zenoh.config = Some(absolute(f));
        }
        if let Some(d) = &r.certs {
            c.runtime.zenoh.certs = Some(absolute(d));
        }
        c.runtime.zenoh.insecure |= r.insecure;
        loaded = config::resolve(c, &loaded.text, &loaded.path)?;
    }
    let out = root.join(format!("run-{}-{}", if bare { "bare" } else { "full" }, mrm_protocol::clock::monotonic_ns()));
    let (mode, rate_hz, duration_s) = match cell.rate {
        Rate::Hz(h) => (RunMode::Realtime, h, opts.duration_s),
        Rate::BackToBack => (RunMode::Lockstep, 1000.0, opts.back_to_back_ticks as f64 / 1000.0),
    };
    let run_opts = RunOptions {
        out: Some(out.clone()),
        wait: Some(cell.wait),
        mode: Some(mode),
        control_rate_hz: Some(rate_hz),
        duration_s: Some(duration_s),
        bare_transport: bare,
        no_csv: true,
        timestamps: Some(timestamps),
        rt: opts.rt,
        no_reference: true,
        progress: false,
        listen: opts.remote.as_ref().map(|r| r.listen.clone()),
        ..Default::default()
    };
    let outcome = run::run(loaded, &run_opts)?;
    let result = match outcome.exit {
        run::RunExit::Completed => run::read_latency(&out)
            .map(|l| {
                let tps = outcome.summary.ticks_planned as f64 / outcome.summary.wall_s.max(1e-9);
                (l, outcome.summary.rt.clone(), tps)
            })
            .ok_or_else(|| BenchError::NoLatency { run_dir: out.clone() }),
        other => Err(BenchError::run_ended(&out, other)),
    };
    let _ = std::fs::remove_dir_all(&out);
    result
}

/// Runs the sweep. `progress` gets a line per run.
pub fn latency(opts: &LatencyBenchOptions, progress: &mut dyn FnMut(&str)) -> Result<LatencyBenchReport, BenchError> {
    if opts.joints.is_empty() || opts.rates.is_empty() || opts.waits.is_empty() {
        return Err(BenchError::Argument("nothing to measure: --joints, --rates and --wait need at least one value each".into()));
    }
    if let Some(&n) = opts.joints.iter().find(|n| **n == 0 || **n > config::MAX_JOINTS) {
        return Err(BenchError::Argument(format!("--joints {n}: between 1 and {} joints", config::MAX_JOINTS)));
    }
    let root: PathBuf = std::env::temp_dir().join(format!("mrm-bench-latency-{}", std::process::id()));
    std::fs::create_dir_all(&root).map_err(BenchError::io(&root))?;
    let result = sweep(opts, &root, progress);
    let _ = std::fs::remove_dir_all(&root);
    let report = result?;
    if let Some(dir) = &opts.plots_dir {
        plots(&report, dir)?;
    }
    Ok(report)
}

fn sweep(opts: &LatencyBenchOptions, root: &Path, progress: &mut dyn FnMut(&str)) -> Result<LatencyBenchReport, BenchError> {
    let mut cells = Vec::new();
    let mut rt_granted = None;
    let mut timestamp_cost = Vec::new();
    let total = opts.joints.len() * opts.rates.len() * opts.waits.len();
    let mut done = 0;
    for &n in &opts.joints {
        for &rate in &opts.rates {
            // The plant step stays <= 1 ms at every rate (500 Hz: 2 substeps).
            let substeps = match rate {
                Rate::Hz(hz) if hz < 1000.0 => (1000.0 / hz).ceil() as u32,
                _ => 1,
            };
            let cfg = root.join(format!("bench_{n}dof_{substeps}sub.toml"));
            std::fs::write(&cfg, synthetic_config_substeps(n, 1000, substeps)).map_err(BenchError::io(&cfg))?;
            for &wait in &opts.waits {
                done += 1;
                progress(&format!("[{done}/{total}] {n} joints, {}, {}", rate.label(), config_text(&wait)));
                let cell = Cell { config: &cfg, rate, wait };
                let mut full = Vec::new();
                let mut bare = Vec::new();
                let mut module = Vec::new();
                let mut zenoh_bare = Vec::new();
                let mut error = None;
                // Interleave the sides so that drifts of the machine hit both alike.
                for _ in 0..opts.repeats.max(1) {
                    match run_once(&cell, root, opts, Side::Bare, true) {
                        Ok((l, _, _)) => bare.push(l),
                        Err(e) => error = Some(format!("bare transport: {e}")),
                    }
                    if opts.module.is_some() {
                        match run_once(&cell, root, opts, Side::Module, true) {
                            Ok((l, _, _)) => module.push(l),
                            Err(e) => error = Some(format!("module program: {e}")),
                        }
                    }
                    match run_once(&cell, root, opts, Side::Full, true) {
                        Ok((l, rt, _)) => {
                            full.push(l);
                            if rt_granted.is_none() {
                                rt_granted = rt;
                            }
                        }
                        Err(e) => error = Some(format!("full system: {e}")),
                    }
                    if let Some(r) = &opts.remote {
                        match bare_zenoh(r, rate, opts) {
                            Ok(p) => zenoh_bare.push(p),
                            Err(e) => error = Some(format!("bare zenoh: {e}")),
                        }
                    }
                }
                let zenoh_bare = (!zenoh_bare.is_empty()).then(|| median_percentiles(&zenoh_bare));
                let full = (!full.is_empty()).then(|| combine(&full));
                let bare = (!bare.is_empty()).then(|| combine(&bare));
                let module = (!module.is_empty()).then(|| combine(&module));
                let p50_module_over_full = match (&module, &full) {
                    (Some(m), Some(f)) if f.round_trip.p50_us > 0.0 => Some(m.round_trip.p50_us / f.round_trip.p50_us),
                    _ => None,
                };
                let ratio = |f: fn(&Percentiles) -> f64| match (&full, &bare) {
                    (Some(a), Some(b)) if f(&b.round_trip) > 0.0 => Some(f(&a.round_trip) / f(&b.round_trip)),
                    _ => None,
                };
                let p50_full_over_zenoh = match (&full, &zenoh_bare) {
                    (Some(a), Some(z)) if z.p50_us > 0.0 => Some(a.round_trip.p50_us / z.p50_us),
                    _ => None,
                };
                cells.push(LatencyCell {
                    joints: n,
                    rate,
                    wait,
                    zenoh_bare,
                    p50_full_over_zenoh,
                    p50_full_over_bare: ratio(|p| p.p50_us),
                    p99_full_over_bare: ratio(|p| p.p99_us),
                    full,
                    bare,
                    module,
                    p50_module_over_full,
                    error,
                });
            }
        }
        if opts.timestamp_cost_repeats > 0 && opts.remote.is_none() {
            let wait = WaitStrategy::SpinThenBlock;
            progress(&format!("{n} joints: cost of timestamping ({} runs each way)", opts.timestamp_cost_repeats));
            let cfg = root.join(format!("bench_{n}dof_1sub.toml"));
            std::fs::write(&cfg, synthetic_config_substeps(n, 1000, 1)).map_err(BenchError::io(&cfg))?;
            let cell = Cell { config: &cfg, rate: Rate::BackToBack, wait };
            let mut with = Vec::new();
            let mut without = Vec::new();
            for _ in 0..opts.timestamp_cost_repeats {
                with.push(run_once(&cell, root, opts, Side::Full, true)?.2);
                without.push(run_once(&cell, root, opts, Side::Full, false)?.2);
            }
            let (w, wo) = (median(&with), median(&without));
            timestamp_cost.push(TimestampCost {
                joints: n,
                wait,
                with_timestamps_ticks_per_s: w,
                without_timestamps_ticks_per_s: wo,
                with_repeats: with,
                without_repeats: without,
                cost_percent: 100.0 * (wo - w) / wo.max(1e-9),
            });
        }
    }
    Ok(LatencyBenchReport {
        machine: Machine::this(),
        duration_s: opts.duration_s,
        back_to_back_ticks: opts.back_to_back_ticks,
        repeats: opts.repeats.max(1),
        rt_requested: opts.rt,
        rt_granted,
        cells,
        timestamp_cost,
        module_command: opts.module.as_ref().map(|m| m.command.clone()).unwrap_or_default(),
    })
}

/// One bare zenoh round-trip measurement at the cell's rate: as many pings as the full
/// system's ticks (at most 20000).
#[cfg(feature = "zenoh")]
fn bare_zenoh(r: &RemoteTransport, rate: Rate, opts: &LatencyBenchOptions) -> Result<Percentiles, BenchError> {
    let (hz, samples) = match rate {
        Rate::Hz(h) => (Some(h), (h * opts.duration_s) as usize),
        Rate::BackToBack => (None, opts.back_to_back_ticks as usize),
    };
    let credentials = crate::remote::session::Credentials {
        zenoh_config: r.zenoh_config.clone(),
        certs: r.certs.clone(),
        insecure: r.insecure,
    };
    crate::remote::ping::bare_round_trip(&r.listen, &r.host, &credentials, hz, samples.clamp(100, 20_000))
        .map_err(|e| BenchError::Argument(e.to_string()))
}

#[cfg(not(feature = "zenoh"))]
fn bare_zenoh(_: &RemoteTransport, _: Rate, _: &LatencyBenchOptions) -> Result<Percentiles, BenchError> {
    Err(BenchError::Argument("this mrm was built without the `zenoh` feature".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_parse_in_the_forms_users_type() {
        assert_eq!(Rate::parse("500").unwrap(), Rate::Hz(500.0));
        assert_eq!(Rate::parse("2k").unwrap(), Rate::Hz(2000.0));
        assert_eq!(Rate::parse("4kHz").unwrap(), Rate::Hz(4000.0));
        assert_eq!(Rate::parse("max").unwrap(), Rate::BackToBack);
        assert_eq!(Rate::parse("back-to-back").unwrap(), Rate::BackToBack);
        for bad in ["0", "-5", "fast", "1e9", "nan"] {
            assert!(Rate::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn repeats_combine_as_medians_and_sums() {
        let rep = |p50: f64, misses: u64| LatencyReport {
            ticks: 100,
            joints: 2,
            deadline_misses: Some(misses),
            all_joints: mrm_protocol::latency::HopPercentiles {
                round_trip: Percentiles { count: 200, p50_us: p50, ..Default::default() },
                ..Default::default()
            },
            ..Default::default()
        };
        let c = combine(&[rep(10.0, 1), rep(30.0, 2), rep(20.0, 3)]);
        assert_eq!(c.round_trip.p50_us, 20.0);
        assert_eq!(c.round_trip.count, 600);
        assert_eq!(c.deadline_misses, Some(6));
        assert_eq!(c.deadline_miss_fraction, Some(6.0 / 600.0));
        assert_eq!(c.ticks, 300);
    }
}
