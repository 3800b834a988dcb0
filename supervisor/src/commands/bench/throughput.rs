//! `mrm bench throughput`: lockstep ticks per second of the full system, beside the bare
//! transport (the same process layout and wait strategy, echo agents, no physics, no
//! controller, no log) and the in-process runner (physics and controllers, no IPC), all measured
//! in the same invocation so that ratios are taken side by side on a noisy machine.
//!
//! The robots are synthetic planar chains of n paper modules (`synthetic_config`), one RK4 step
//! per 1 ms tick (`substeps = 1`, armature rotor model): the cost of a realistic per-tick physics
//! step without the 10x substepping of the experiment configs; and, with `--config FILE`
//! (repeatable, with `--set KEY=VALUE` applied to each), real configurations as they are, their
//! physics cost per tick (from `plant_summary.json`) beside their ticks per second.

use mrm_protocol::events::RunEvent;
use std::path::{Path, PathBuf};

use mrm_protocol::wait::WaitStrategy;
use serde::Serialize;

use super::{BenchError, median, synthetic_config};
use crate::config;
use crate::plot::{self, Panel, Series};
use crate::run::{self, RunOptions};

/// One measured configuration.
#[derive(Debug, Clone, Serialize)]
pub struct Measurement {
    /// Ticks per second (median of the repeats).
    pub ticks_per_s: f64,
    /// Every repeat.
    pub repeats: Vec<f64>,
    /// Largest agent RSS seen, kB.
    pub agent_rss_kb: Option<u64>,
    /// Largest agent PSS seen, kB.
    pub agent_pss_kb: Option<u64>,
    /// The plant's physics per tick (median over the repeats of each run's figure): mean us.
    pub physics_us_mean: Option<f64>,
    /// Same: 99th percentile, us.
    pub physics_us_p99: Option<f64>,
    /// Forward-dynamics evaluations per tick (mean of the last repeat).
    pub evaluations_per_tick: Option<f64>,
}

/// One cell of the throughput table.
#[derive(Debug, Clone, Serialize)]
pub struct ThroughputCell {
    /// Joints (agent processes).
    pub joints: usize,
    /// The robot: `synthetic` or the configuration's name (with its `--set`s).
    pub robot: String,
    /// Wait strategy.
    pub wait: WaitStrategy,
    /// Bare transport.
    pub bare: Measurement,
    /// Full system (physics + controllers over IPC).
    pub full: Measurement,
    /// Full time per tick / bare time per tick (medians).
    pub full_over_bare: f64,
}

/// The result of `mrm bench throughput`.
#[derive(Debug, Clone, Serialize)]
pub struct ThroughputReport {
    /// Ticks per run.
    pub ticks: u64,
    /// Cells.
    pub cells: Vec<ThroughputCell>,
    /// In-process runner per robot, in the order of `cells`: (robot, joints, measurement).
    pub in_process: Vec<(String, usize, Measurement)>,
}

/// Where a measured run's configuration comes from.
enum Source<'a> {
    /// A configuration file, loaded as it is.
    File(&'a Path),
    /// A configuration's text with `--set`s applied; relative paths resolve beside `path`.
    Text { text: &'a str, path: &'a Path },
}

impl Source<'_> {
    fn load(&self) -> Result<config::Loaded, BenchError> {
        Ok(match self {
            Source::File(p) => config::load(p)?,
            Source::Text { text, path } => config::load_str(text, path)?,
        })
    }
}

fn measure(
    source: &Source,
    duration_s: Option<f64>,
    root: &Path,
    wait: Option<WaitStrategy>,
    bare: bool,
    in_process: bool,
    repeats: usize,
) -> Result<Measurement, BenchError> {
    let mut rates = Vec::new();
    let mut rss: Option<u64> = None;
    let mut pss: Option<u64> = None;
    let (mut us_mean, mut us_p99, mut evaluations) = (Vec::new(), Vec::new(), None);
    for r in 0..repeats {
        let loaded = source.load()?;
        let out = root.join(format!("run-{}-{r}-{}", if bare { "bare" } else { "full" }, mrm_protocol::clock::monotonic_ns()));
        let opts = RunOptions {
            out: Some(out.clone()),
            wait,
            in_process,
            bare_transport: bare,
            progress: false,
            no_csv: true,
            duration_s,
            ..Default::default()
        };
        let outcome = run::run(loaded, &opts)?;
        if !matches!(outcome.exit, run::RunExit::Completed) {
            return Err(BenchError::run_ended(&out, outcome.exit));
        }
        let ticks = outcome.summary.ticks_planned as f64;
        rates.push(ticks / outcome.summary.wall_s.max(1e-9));
        if let Some(p) = &outcome.summary.physics {
            us_mean.push(p.us_per_tick_mean);
            us_p99.push(p.us_per_tick_p99);
            evaluations = Some(p.evaluations_per_tick);
        }
        for e in mrm_protocol::events::read_events(&out) {
            if let RunEvent::ProcessMemory { process, rss_kb, pss_kb } = e.event
                && process.starts_with("agent-")
            {
                rss = Some(rss.unwrap_or(0).max(rss_kb));
                pss = Some(pss.unwrap_or(0).max(pss_kb));
            }
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    let opt_median = |v: &[f64]| (!v.is_empty()).then(|| median(v));
    Ok(Measurement {
        ticks_per_s: median(&rates),
        repeats: rates,
        agent_rss_kb: rss,
        agent_pss_kb: pss,
        physics_us_mean: opt_median(&us_mean),
        physics_us_p99: opt_median(&us_p99),
        evaluations_per_tick: evaluations,
    })
}

/// One robot of the benchmark.
struct Robot {
    /// `synthetic` or the configuration's name with its `--set`s.
    label: String,
    joints: usize,
    /// The configuration's text with the `--set`s applied, if any.
    text: Option<String>,
    path: PathBuf,
    /// Run duration; `None` for the synthetic chains, whose text already holds the ticks.
    duration_s: Option<f64>,
    /// Whether a joint runs a module program (which has no in-process run).
    programs: bool,
}

/// A real configuration to measure beside the synthetic chains.
#[derive(Debug, Clone)]
pub struct ConfigUnderTest {
    /// The file.
    pub path: PathBuf,
    /// `KEY=VALUE` changes applied to it (as `mrm run --set`).
    pub sets: Vec<String>,
}

/// Runs the throughput benchmark: the synthetic chains of `joints`, then every config of
/// `configs`, each in process and, per wait strategy, distributed beside the bare transport.
pub fn throughput(
    joints: &[usize],
    configs: &[ConfigUnderTest],
    waits: &[WaitStrategy],
    ticks: u64,
    repeats: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<ThroughputReport, BenchError> {
    let root: PathBuf = std::env::temp_dir().join(format!("mrm-bench-{}", std::process::id()));
    std::fs::create_dir_all(&root).map_err(BenchError::io(&root))?;
    let mut cells = Vec::new();
    let mut in_process = Vec::new();
    let mut robots: Vec<Robot> = Vec::new();
    for &n in joints {
        let cfg = root.join(format!("bench_{n}dof.toml"));
        std::fs::write(&cfg, synthetic_config(n, ticks)).map_err(BenchError::io(&cfg))?;
        robots.push(Robot { label: "synthetic".into(), joints: n, text: None, path: cfg, duration_s: None, programs: false });
    }
    for c in configs {
        let loaded = config::load(&c.path)?;
        let text = if c.sets.is_empty() {
            None
        } else {
            let axes = c
                .sets
                .iter()
                .map(|s| config::set::SetAxis::parse_single(s))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| BenchError::Set { config: c.path.clone(), message: e.to_string() })?;
            let names: Vec<String> = loaded.model().joints.iter().map(|j| j.name.clone()).collect();
            let picks: Vec<_> = axes.iter().map(|a| (a, 0)).collect();
            Some(
                config::set::apply(&loaded.text, &c.path, &picks, &names)
                    .map_err(|e| BenchError::Set { config: c.path.clone(), message: e.to_string() })?,
            )
        };
        let label =
            if c.sets.is_empty() { loaded.config.name.clone() } else { format!("{} {}", loaded.config.name, c.sets.join(" ")) };
        // The rate and the controllers as the --sets leave them.
        let (rate, programs) = match &text {
            Some(t) => {
                let l = config::load_str(t, &c.path)?;
                (l.config.run.control_rate_hz, l.joints.iter().any(|j| j.program.is_some()))
            }
            None => (loaded.config.run.control_rate_hz, loaded.joints.iter().any(|j| j.program.is_some())),
        };
        let duration = ticks as f64 / rate;
        robots.push(Robot {
            label,
            joints: loaded.plant.model.dof(),
            text,
            path: c.path.clone(),
            duration_s: Some(duration),
            programs,
        });
    }
    for Robot { label: robot, joints: n, text, path, duration_s, programs } in &robots {
        let duration = *duration_s;
        let source = match text {
            Some(text) => Source::Text { text, path },
            None => Source::File(path),
        };
        // A module program is a process of its own: no in-process run.
        if !programs {
            progress(&format!("{robot} ({n} joints): in-process"));
            in_process.push((robot.clone(), *n, measure(&source, duration, &root, None, false, true, repeats)?));
        }
        for &w in waits {
            progress(&format!("{robot} ({n} joints), {}: bare transport and full system", mrm_protocol::config_text(&w)));
            // Interleave bare and full repeats so drifts of the machine hit both alike.
            let mut bare_runs = Vec::new();
            let mut full_runs = Vec::new();
            for _ in 0..repeats {
                bare_runs.push(measure(&source, duration, &root, Some(w), true, false, 1)?);
                full_runs.push(measure(&source, duration, &root, Some(w), false, false, 1)?);
            }
            let merge = |runs: Vec<Measurement>| {
                let rates: Vec<f64> = runs.iter().flat_map(|m| m.repeats.clone()).collect();
                let of = |f: fn(&Measurement) -> Option<f64>| {
                    let v: Vec<f64> = runs.iter().filter_map(f).collect();
                    (!v.is_empty()).then(|| median(&v))
                };
                Measurement {
                    ticks_per_s: median(&rates),
                    repeats: rates,
                    agent_rss_kb: runs.iter().filter_map(|m| m.agent_rss_kb).max(),
                    agent_pss_kb: runs.iter().filter_map(|m| m.agent_pss_kb).max(),
                    physics_us_mean: of(|m| m.physics_us_mean),
                    physics_us_p99: of(|m| m.physics_us_p99),
                    evaluations_per_tick: runs.last().and_then(|m| m.evaluations_per_tick),
                }
            };
            let bare = merge(bare_runs);
            let full = merge(full_runs);
            let ratio = bare.ticks_per_s / full.ticks_per_s.max(1e-9);
            cells.push(ThroughputCell { joints: *n, robot: robot.clone(), wait: w, bare, full, full_over_bare: ratio });
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    Ok(ThroughputReport { ticks, cells, in_process })
}

/// The report as a markdown table.
pub fn throughput_table(r: &ThroughputReport) -> String {
    let mut s = String::from(
        "| robot | joints | wait | bare transport ticks/s | full system ticks/s | full/bare time per tick | in-process ticks/s | physics us/tick mean / p99 (in process) | evaluations/tick | agent RSS / PSS (kB) |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let num = |v: Option<f64>, digits: usize| v.map(|x| format!("{x:.digits$}")).unwrap_or("-".into());
    for c in &r.cells {
        let inproc = r.in_process.iter().find(|(robot, n, _)| *n == c.joints && *robot == c.robot).map(|(_, _, m)| m);
        s.push_str(&format!(
            "| {} | {} | {} | {:.0} | {:.0} | {:.2} | {} | {} / {} | {} | {} / {} |\n",
            c.robot,
            c.joints,
            mrm_protocol::config_text(&c.wait),
            c.bare.ticks_per_s,
            c.full.ticks_per_s,
            c.full_over_bare,
            num(inproc.map(|m| m.ticks_per_s), 0),
            num(inproc.and_then(|m| m.physics_us_mean), 1),
            num(inproc.and_then(|m| m.physics_us_p99), 1),
            num(c.full.evaluations_per_tick, 1),
            c.full.agent_rss_kb.map(|v| v.to_string()).unwrap_or("-".into()),
            c.full.agent_pss_kb.map(|v| v.to_string()).unwrap_or("-".into()),
        ));
    }
    s
}

/// The least-squares slope of `log y` against `log x`: the exponent `p` of `y ~ x^p`. `None`
/// with fewer than two positive points.
pub fn fitted_exponent(points: &[(f64, f64)]) -> Option<f64> {
    let logs: Vec<(f64, f64)> =
        points.iter().filter(|(x, y)| *x > 0.0 && *y > 0.0 && y.is_finite()).map(|(x, y)| (x.ln(), y.ln())).collect();
    if logs.len() < 2 {
        return None;
    }
    let n = logs.len() as f64;
    let (mx, my) = (logs.iter().map(|p| p.0).sum::<f64>() / n, logs.iter().map(|p| p.1).sum::<f64>() / n);
    let sxx: f64 = logs.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = logs.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// Cost against robot size for the synthetic chains of the report: ticks per second (in process
/// and distributed, per wait strategy) and the plant's physics us per tick, both log-log, each
/// series labelled with its fitted exponent. Returns the exponents as `(series, exponent)`.
pub fn size_plot(r: &ThroughputReport, path: &Path) -> Result<Vec<(String, f64)>, BenchError> {
    let mut exponents = Vec::new();
    let mut labelled = |label: String, points: Vec<(f64, f64)>| {
        let p = fitted_exponent(&points);
        if let Some(p) = p {
            exponents.push((label.clone(), p));
        }
        Series { label: p.map(|p| format!("{label} (exponent {p:.2})")).unwrap_or(label), points }
    };
    let synthetic = |robot: &String| robot == "synthetic";
    let in_process: Vec<(f64, f64)> =
        r.in_process.iter().filter(|(robot, _, _)| synthetic(robot)).map(|(_, n, m)| (*n as f64, m.ticks_per_s)).collect();
    let mut rate_series = vec![labelled("in process".into(), in_process)];
    let mut waits: Vec<WaitStrategy> = r.cells.iter().map(|c| c.wait).collect();
    waits.dedup();
    for w in waits {
        let cells = r.cells.iter().filter(|c| c.wait == w && synthetic(&c.robot));
        let full: Vec<(f64, f64)> = cells.clone().map(|c| (c.joints as f64, c.full.ticks_per_s)).collect();
        let bare: Vec<(f64, f64)> = cells.map(|c| (c.joints as f64, c.bare.ticks_per_s)).collect();
        rate_series.push(labelled(format!("distributed, {}", mrm_protocol::config_text(&w)), full));
        rate_series.push(labelled(format!("bare transport, {}", mrm_protocol::config_text(&w)), bare));
    }
    let physics: Vec<(f64, f64)> = r
        .in_process
        .iter()
        .filter(|(robot, _, _)| synthetic(robot))
        .filter_map(|(_, n, m)| m.physics_us_mean.map(|us| (*n as f64, us)))
        .collect();
    let physics_series = vec![labelled("physics, mean".into(), physics)];
    let panels = [
        Panel { title: "Lockstep ticks per second".into(), y_label: "ticks/s".into(), series: rate_series },
        Panel { title: "Plant physics per tick (in process)".into(), y_label: "us".into(), series: physics_series },
    ];
    plot::log_log_figure(path, "Cost against robot size (synthetic chains of paper modules)", "joints", &panels)?;
    Ok(exponents)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fitted_exponent_of_a_power_law_is_its_power() {
        let points: Vec<(f64, f64)> = [2.0, 6.0, 12.0, 24.0, 48.0].iter().map(|&n: &f64| (n, 3.0 * n.powf(1.7))).collect();
        assert!((fitted_exponent(&points).unwrap() - 1.7).abs() < 1e-12);
        assert_eq!(fitted_exponent(&points[..1]), None);
        assert!((fitted_exponent(&[(1.0, 5.0), (10.0, 0.5), (100.0, 0.05)]).unwrap() + 1.0).abs() < 1e-12);
    }
}
