//! `mrm bench throughput`: lockstep ticks per second of the full system, beside the bare
//! transport (the same process layout and wait strategy, echo agents, no physics, no
//! controller, no log) and the in-process runner (physics and controllers, no IPC), all measured
//! in the same invocation so that ratios are taken side by side on a noisy machine.
//!
//! The robot is a synthetic planar chain of n paper modules (`synthetic_config`), one RK4 step
//! per 1 ms tick (`substeps = 1`, armature rotor model): the cost of a realistic per-tick physics
//! step without the 10x substepping of the experiment configs.

use std::path::{Path, PathBuf};

use mrm_protocol::wait::WaitStrategy;
use serde::Serialize;

use super::{BenchError, median, synthetic_config};
use crate::config;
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
}

/// One cell of the throughput table.
#[derive(Debug, Clone, Serialize)]
pub struct ThroughputCell {
    /// Joints (agent processes).
    pub joints: usize,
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
    /// In-process runner per joint count.
    pub in_process: Vec<(usize, Measurement)>,
}

fn measure(
    config_path: &Path,
    root: &Path,
    wait: Option<WaitStrategy>,
    bare: bool,
    in_process: bool,
    repeats: usize,
) -> Result<Measurement, BenchError> {
    let mut rates = Vec::new();
    let mut rss: Option<u64> = None;
    let mut pss: Option<u64> = None;
    for r in 0..repeats {
        let loaded = config::load(config_path)?;
        let out = root.join(format!("run-{}-{r}-{}", if bare { "bare" } else { "full" }, mrm_protocol::clock::monotonic_ns()));
        let opts = RunOptions {
            out: Some(out.clone()),
            wait,
            in_process,
            bare_transport: bare,
            progress: false,
            no_csv: true,
            ..Default::default()
        };
        let outcome = run::run(loaded, &opts)?;
        if !matches!(outcome.exit, run::RunExit::Completed) {
            return Err(BenchError::run_ended(&out, outcome.exit));
        }
        let ticks = outcome.summary.ticks_planned as f64;
        rates.push(ticks / outcome.summary.wall_s.max(1e-9));
        if let Ok(text) = std::fs::read_to_string(mrm_protocol::layout::events(&out)) {
            for line in text.lines().filter(|l| l.contains("process_memory") && l.contains("agent-")) {
                if let Ok(v) = serde_json::from_str::<serde_json::Value>(line) {
                    let d = v["detail"].as_str().unwrap_or("");
                    let num =
                        |key: &str| d.split_whitespace().skip_while(|w| *w != key).nth(1).and_then(|x| x.parse::<u64>().ok());
                    if let Some(x) = num("rss_kb") {
                        rss = Some(rss.unwrap_or(0).max(x));
                    }
                    if let Some(x) = num("pss_kb") {
                        pss = Some(pss.unwrap_or(0).max(x));
                    }
                }
            }
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    Ok(Measurement { ticks_per_s: median(&rates), repeats: rates, agent_rss_kb: rss, agent_pss_kb: pss })
}

/// Runs the throughput benchmark.
pub fn throughput(
    joints: &[usize],
    waits: &[WaitStrategy],
    ticks: u64,
    repeats: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<ThroughputReport, BenchError> {
    let root: PathBuf = std::env::temp_dir().join(format!("mrm-bench-{}", std::process::id()));
    std::fs::create_dir_all(&root).map_err(BenchError::io(&root))?;
    let mut cells = Vec::new();
    let mut in_process = Vec::new();
    for &n in joints {
        let cfg = root.join(format!("bench_{n}dof.toml"));
        std::fs::write(&cfg, synthetic_config(n, ticks)).map_err(BenchError::io(&cfg))?;
        progress(&format!("{n} joints: in-process"));
        in_process.push((n, measure(&cfg, &root, None, false, true, repeats)?));
        for &w in waits {
            progress(&format!("{n} joints, {}: bare transport and full system", mrm_protocol::config_text(&w)));
            // Interleave bare and full repeats so drifts of the machine hit both alike.
            let mut bare_runs = Vec::new();
            let mut full_runs = Vec::new();
            for _ in 0..repeats {
                bare_runs.push(measure(&cfg, &root, Some(w), true, false, 1)?);
                full_runs.push(measure(&cfg, &root, Some(w), false, false, 1)?);
            }
            let merge = |runs: Vec<Measurement>| {
                let rates: Vec<f64> = runs.iter().flat_map(|m| m.repeats.clone()).collect();
                Measurement {
                    ticks_per_s: median(&rates),
                    repeats: rates,
                    agent_rss_kb: runs.iter().filter_map(|m| m.agent_rss_kb).max(),
                    agent_pss_kb: runs.iter().filter_map(|m| m.agent_pss_kb).max(),
                }
            };
            let bare = merge(bare_runs);
            let full = merge(full_runs);
            let ratio = bare.ticks_per_s / full.ticks_per_s.max(1e-9);
            cells.push(ThroughputCell { joints: n, wait: w, bare, full, full_over_bare: ratio });
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    Ok(ThroughputReport { ticks, cells, in_process })
}

/// The report as a markdown table.
pub fn throughput_table(r: &ThroughputReport) -> String {
    let mut s = String::from(
        "| joints | wait | bare transport ticks/s | full system ticks/s | full/bare time per tick | in-process ticks/s | agent RSS / PSS (kB) |\n|---|---|---|---|---|---|---|\n",
    );
    for c in &r.cells {
        let inproc = r.in_process.iter().find(|(n, _)| *n == c.joints).map(|(_, m)| m.ticks_per_s).unwrap_or(0.0);
        s.push_str(&format!(
            "| {} | {} | {:.0} | {:.0} | {:.2} | {:.0} | {} / {} |\n",
            c.joints,
            mrm_protocol::config_text(&c.wait),
            c.bare.ticks_per_s,
            c.full.ticks_per_s,
            c.full_over_bare,
            inproc,
            c.full.agent_rss_kb.map(|v| v.to_string()).unwrap_or("-".into()),
            c.full.agent_pss_kb.map(|v| v.to_string()).unwrap_or("-".into()),
        ));
    }
    s
}
