//! `mrm campaign CONFIG --runs N --seed S`: N runs of one configuration, each with 1-3 random
//! faults (kind, joint, time and parameters drawn from S and the run index), run as separate
//! `mrm run` processes in parallel up to the core count, then one table: runs completed, NaN
//! count, ticks logged vs expected, and detection / restart / recovery statistics.
//!
//! `--mode realtime` runs them on the wall clock, one at a time by default (parallel realtime
//! runs on a small machine would disturb each other), and adds each fault's collateral damage:
//! the deadline misses of the joints not under the fault beyond the run's own fault-free rate,
//! and the plant's tick jitter p99 during the fault against the rest of the run.
//!
//! `--standby hot` gives every joint a hot standby twin (`runtime.standby = "hot"`): the table
//! adds the takeover delay, and the fallback ticks per kill compare with the same campaign
//! without it (docs/faults.md, "Hot standby").

use std::path::{Path, PathBuf};
use std::process::Command;

use mrm_protocol::faults::unit_random;
use serde::Serialize;

/// One run of a campaign.
#[derive(Debug, Clone, Serialize)]
pub struct CampaignRun {
    /// Index.
    pub index: usize,
    /// Run directory.
    pub dir: PathBuf,
    /// The `--fault` specs.
    pub faults: Vec<String>,
    /// `mrm run` exit code.
    pub exit_code: Option<i32>,
    /// `summary.json` status.
    pub status: String,
    /// Ticks logged.
    pub ticks: u64,
    /// Ticks planned.
    pub ticks_planned: u64,
    /// Non-finite values in q, qd or the applied torque.
    pub nan_count: u64,
    /// Per fault: detection delay, ms.
    pub detection_ms: Vec<f64>,
    /// Per kill: restart time, ms.
    pub restart_ms: Vec<f64>,
    /// Per kill: the ticks its joint spent in fallback until it was served again.
    pub kill_fallback_ticks: Vec<u64>,
    /// Hot standby, per fault the twin covered: from the signal to the twin's first served
    /// tick, ms.
    pub takeover_ms: Vec<f64>,
    /// Per fault: recovery time, s (None: not within its window).
    pub recovery_s: Vec<Option<f64>>,
    /// Ticks in fallback over all joints.
    pub fallback_ticks: u64,
    /// Realtime, per fault: the other joints' deadline misses beyond the baseline rate.
    pub collateral_extra_misses: Vec<f64>,
    /// Realtime, per fault: tick jitter p99 in its window over p99 outside every window.
    pub collateral_jitter_ratio: Vec<f64>,
}

/// The campaign's result.
#[derive(Debug, Clone, Serialize)]
pub struct CampaignReport {
    /// SIGINT/SIGTERM stopped the campaign: `runs` holds the finished ones.
    pub interrupted: bool,
    /// Every run.
    pub runs: Vec<CampaignRun>,
    /// Runs that completed.
    pub completed: usize,
    /// Total NaN count.
    pub nan_count: u64,
    /// Ticks logged over all runs.
    pub ticks_logged: u64,
    /// Ticks expected over all runs.
    pub ticks_expected: u64,
}

/// Draws the fault specs of run `index` (joints named by `names`, chain order).
pub fn draw_faults(seed: u64, index: usize, names: &[String], duration_s: f64) -> Vec<String> {
    let joints = names.len();
    let mut k = 0u64;
    let mut u = || {
        k += 1;
        unit_random(seed, index, k)
    };
    let count = 1 + (u() * 3.0) as usize;
    let mut taken: Vec<(usize, f64, f64)> = Vec::new();
    let mut specs = Vec::new();
    for _ in 0..count {
        for _attempt in 0..20 {
            let kind = (u() * 5.0) as usize;
            let joint = ((u() * joints as f64) as usize).min(joints - 1);
            let start = duration_s * (0.15 + 0.6 * u());
            let len = 0.05 + 0.35 * u();
            let end = (start + len).min(duration_s * 0.95);
            let (a, b) = if kind == 0 { (start, start + 0.3) } else { (start, end) };
            if taken.iter().any(|(j, x, y)| *j == joint && a < *y + 0.05 && *x < b + 0.05) {
                continue;
            }
            taken.push((joint, a, b));
            let r = |v: f64| (v * 1000.0).round() / 1000.0;
            specs.push(match kind {
                0 => format!("kill:joint={}@{}s", names[joint], r(start)),
                1 => format!("stall:joint={}@{}s..{}s", names[joint], r(start), r(end)),
                2 => format!(
                    "delay:joint={}@{}s..{}s,d={}ms,jitter={}ms",
                    names[joint],
                    r(start),
                    r(end),
                    r(1.0 + 4.0 * u()),
                    r(u())
                ),
                3 => format!("drop:joint={}@{}s..{}s,p={}", names[joint], r(start), r(end), r(0.1 + 0.4 * u())),
                _ => {
                    let value = ["nan", "inf", "absurd", "stale_tick", "wrong_joint"][((u() * 5.0) as usize).min(4)];
                    format!("corrupt:joint={}@{}s..{}s,value={value}", names[joint], r(start), r(end))
                }
            });
            break;
        }
    }
    specs
}

fn nan_count(dir: &Path) -> u64 {
    crate::run::summary::non_finite_in_log(dir)
}

fn collect(index: usize, dir: PathBuf, faults: Vec<String>, exit_code: Option<i32>) -> CampaignRun {
    let summary = crate::run::summary::Summary::read(&dir).ok();
    let metrics = summary.as_ref().and_then(|s| s.faults.clone()).unwrap_or_default();
    CampaignRun {
        index,
        faults,
        exit_code,
        status: summary.as_ref().map_or("no summary".into(), |s| s.status.to_string()),
        ticks: summary.as_ref().map_or(0, |s| s.ticks),
        ticks_planned: summary.as_ref().map_or(0, |s| s.ticks_planned),
        nan_count: nan_count(&dir),
        detection_ms: metrics.iter().filter_map(|f| f.detection_delay_ms).collect(),
        restart_ms: metrics.iter().filter_map(|f| f.restart_ms).collect(),
        kill_fallback_ticks: metrics
            .iter()
            .filter(|f| f.kind == mrm_protocol::faults::FaultKind::Kill)
            .filter_map(|f| f.outage_fallback_ticks)
            .collect(),
        takeover_ms: metrics.iter().filter_map(|f| f.takeover_ms).collect(),
        recovery_s: metrics.iter().map(|f| f.recovery_time_s).collect(),
        fallback_ticks: summary.as_ref().map_or(0, |s| s.joints.iter().map(|j| j.fallback_ticks).sum()),
        collateral_extra_misses: metrics.iter().filter_map(|f| f.collateral.as_ref().map(|c| c.extra_misses)).collect(),
        collateral_jitter_ratio: metrics
            .iter()
            .filter_map(|f| {
                let c = f.collateral.as_ref()?;
                Some(c.tick_jitter_p99_us? / c.baseline_tick_jitter_p99_us.filter(|b| *b > 0.0)?)
            })
            .collect(),
        dir,
    }
}

/// Why a campaign could not run.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The campaign directory could not be created.
    #[error("{}: {source}", path.display())]
    Io {
        /// The directory.
        path: std::path::PathBuf,
        /// The file-system error.
        source: std::io::Error,
    },
    /// A run could not be started.
    #[error(transparent)]
    Start(#[from] super::pool::StartError),
}

/// What every run of a campaign is: how many, the seed of the draws, and the overrides.
#[derive(Debug, Clone, Copy)]
pub struct CampaignPlan {
    /// Number of runs.
    pub runs: usize,
    /// Seed of the fault draws.
    pub seed: u64,
    /// `run.duration_s` of every run, s.
    pub duration: Option<f64>,
    /// `run.mode` of every run.
    pub mode: Option<mrm_protocol::RunMode>,
    /// `runtime.standby` of every run.
    pub standby: Option<crate::config::Standby>,
}

/// Runs the campaign.
pub fn campaign(
    exe: &Path,
    config: &Path,
    plan: CampaignPlan,
    out: &Path,
    parallel: usize,
    progress: bool,
) -> Result<CampaignReport, CampaignError> {
    let CampaignPlan { runs, seed, duration, mode, standby } = plan;
    let loaded = crate::config::load(config)?;
    let names: Vec<String> = loaded.model().joints.iter().map(|j| j.name.clone()).collect();
    let duration_s = duration.unwrap_or(loaded.config.run.duration_s);
    std::fs::create_dir_all(out).map_err(|source| CampaignError::Io { path: out.to_path_buf(), source })?;
    let bar = if progress && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        indicatif::ProgressBar::new(runs as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut jobs = Vec::with_capacity(runs);
    for i in 0..runs {
        let dir = out.join(format!("run-{i:03}"));
        let faults = draw_faults(seed, i, &names, duration_s);
        let mut cmd = Command::new(exe);
        cmd.arg("run").arg(config).arg("--out").arg(&dir).arg("-q").arg("--duration").arg(duration_s.to_string());
        if let Some(m) = mode {
            cmd.arg("--mode").arg(mrm_protocol::config_text(&m));
        }
        if let Some(s) = standby {
            cmd.arg("--set").arg(format!("runtime.standby={}", mrm_protocol::config_text(&s)));
        }
        for f in &faults {
            cmd.arg("--fault").arg(f);
        }
        jobs.push(((i, dir, faults), cmd));
    }
    let mut done: Vec<CampaignRun> = Vec::new();
    let end = super::pool::run(jobs, parallel, |(i, dir, faults), code| {
        done.push(collect(i, dir, faults, code));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    done.sort_by_key(|r| r.index);
    Ok(CampaignReport {
        interrupted: end == super::pool::PoolEnd::Interrupted,
        completed: done.iter().filter(|r| r.status == "completed").count(),
        nan_count: done.iter().map(|r| r.nan_count).sum(),
        ticks_logged: done.iter().map(|r| r.ticks).sum(),
        ticks_expected: done.iter().map(|r| r.ticks_planned).sum(),
        runs: done,
    })
}

fn stats(mut v: Vec<f64>) -> String {
    if v.is_empty() {
        return "-".into();
    }
    v.sort_by(f64::total_cmp);
    format!("median {:.3}, max {:.3} (n = {})", v[v.len() / 2], v[v.len() - 1], v.len())
}

/// The final table (markdown).
pub fn table(r: &CampaignReport) -> String {
    let recovered: Vec<f64> = r.runs.iter().flat_map(|x| x.recovery_s.iter().flatten().copied()).collect();
    let unrecovered = r.runs.iter().flat_map(|x| x.recovery_s.iter()).filter(|x| x.is_none()).count();
    let mut s = String::new();
    s.push_str("| measure | value |\n|---|---|\n");
    s.push_str(&format!("| runs completed | {} / {} |\n", r.completed, r.runs.len()));
    s.push_str(&format!("| non-finite values in q, qd, applied torque | {} |\n", r.nan_count));
    s.push_str(&format!("| ticks logged / expected | {} / {} |\n", r.ticks_logged, r.ticks_expected));
    s.push_str(&format!("| faults injected | {} |\n", r.runs.iter().map(|x| x.faults.len()).sum::<usize>()));
    s.push_str(&format!("| detection delay (ms) | {} |\n", stats(r.runs.iter().flat_map(|x| x.detection_ms.clone()).collect())));
    s.push_str(&format!(
        "| restart time after a kill (ms) | {} |\n",
        stats(r.runs.iter().flat_map(|x| x.restart_ms.clone()).collect())
    ));
    let kills: Vec<f64> = r.runs.iter().flat_map(|x| x.kill_fallback_ticks.iter().map(|&t| t as f64)).collect();
    s.push_str(&format!("| fallback ticks per kill (its joint, until served again) | {} |\n", stats(kills)));
    let takeovers: Vec<f64> = r.runs.iter().flat_map(|x| x.takeover_ms.clone()).collect();
    if !takeovers.is_empty() {
        s.push_str(&format!("| hot standby: signal to the twin's first served tick (ms) | {} |\n", stats(takeovers)));
    }
    s.push_str(&format!(
        "| recovery time (s, deviation < 10 % of its peak) | {} ; not within the fault's window: {} |\n",
        stats(recovered),
        unrecovered
    ));
    s.push_str(&format!(
        "| ticks in fallback (all runs, all joints) | {} |\n",
        r.runs.iter().map(|x| x.fallback_ticks).sum::<u64>()
    ));
    let extra: Vec<f64> = r.runs.iter().flat_map(|x| x.collateral_extra_misses.clone()).collect();
    if !extra.is_empty() {
        s.push_str(&format!(
            "| collateral deadline misses per fault (other joints, beyond the run's fault-free rate) | {} |\n",
            stats(extra)
        ));
        s.push_str(&format!(
            "| tick jitter p99 during a fault / outside faults | {} |\n",
            stats(r.runs.iter().flat_map(|x| x.collateral_jitter_ratio.clone()).collect())
        ));
    }
    let failed: Vec<String> =
        r.runs.iter().filter(|x| x.status != "completed").map(|x| format!("run-{:03} ({})", x.index, x.status)).collect();
    if !failed.is_empty() {
        s.push_str(&format!("| runs not completed | {} |\n", failed.join(", ")));
    }
    s
}
