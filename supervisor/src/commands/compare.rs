//! `mrm compare RUN_A RUN_B ... [--out DIR]`: runs of one experiment with different
//! controllers (or parameters, or faults) side by side.
//!
//! Each run's metrics are computed as `mrm report` computes them (against its own
//! `collision_free/` twin when it has one; `metrics.json` is written into each run), and put in
//! one table per joint with the supervision counts of its `summary.json`. The figures overlay
//! the runs: the position error and the applied torque of every joint, and, for runs with a
//! collision, the deviation from their collision-free twins. Writes into DIR (default
//! `runs/<timestamp>-compare/`): `compare.md`, `compare.json`, `compare_position_error.png`,
//! `compare_torque.png` and `compare_deviation.png`.
//!
//! The runs must be of one experiment: the same joints and the same control period (their
//! lengths may differ: the figures share the time axis).

use std::path::{Path, PathBuf};

use mrm_protocol::record::{LogReader, PairedLog};
use serde::Serialize;

use crate::plot::{self, Marks, Panel, Series};
use crate::report::{self, Decimated, JointMetrics, ReportError};
use crate::run::summary::Summary;

/// Points per curve in the figures.
const BUCKETS: usize = 2000;

/// Why runs cannot be compared.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// Fewer than two runs.
    #[error("mrm compare needs at least two run directories, got {0}")]
    TooFew(usize),
    /// A run's summary cannot be read.
    #[error("{}: cannot read summary.json: {message}", run.display())]
    Summary {
        /// The run directory.
        run: PathBuf,
        /// Why.
        message: String,
    },
    /// A run is not of the same experiment as the first.
    #[error("{} is not of the experiment of {}: {what}", run.display(), first.display())]
    Different {
        /// The run.
        run: PathBuf,
        /// The first run.
        first: PathBuf,
        /// What differs.
        what: String,
    },
    /// The metrics or a figure of a run.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// A run log cannot be read.
    #[error(transparent)]
    Record(#[from] mrm_protocol::record::RecordFileError),
    /// A figure cannot be drawn.
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
    /// An output cannot be written.
    #[error("{}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// One run of the comparison.
#[derive(Debug, Clone, Serialize)]
pub struct ComparedRun {
    /// Its label in the table and the legends (the directory's name).
    pub label: String,
    /// The run directory.
    pub dir: PathBuf,
    /// The controller of each joint, as its config names it.
    pub controllers: Vec<String>,
    /// Its `summary.json`.
    pub summary: Summary,
    /// Its metrics (`metrics.json`).
    pub metrics: Vec<JointMetrics>,
}

/// What `mrm compare` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// The runs, in the order given.
    pub runs: Vec<ComparedRun>,
    /// The first collision's start, s.
    pub collision_s: Option<f64>,
    /// The markdown table (also in `compare.md`).
    pub table: String,
    /// The figures.
    pub figures: Vec<PathBuf>,
}

/// Compares `runs`, writing the table and the figures into `out`.
pub fn compare(runs: &[PathBuf], out: &Path) -> Result<Comparison, CompareError> {
    if runs.len() < 2 {
        return Err(CompareError::TooFew(runs.len()));
    }
    let mut compared = Vec::new();
    let mut collision_s = None;
    for dir in runs {
        let summary = Summary::read(dir).map_err(|e| CompareError::Summary { run: dir.clone(), message: e.to_string() })?;
        let (metrics, collision) = report::write_metrics(dir)?;
        collision_s = collision_s.or(collision);
        let label = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| dir.display().to_string());
        compared.push(ComparedRun { label, dir: dir.clone(), controllers: controllers_of(dir), summary, metrics });
    }
    same_experiment(&compared)?;
    disambiguate(&mut compared);
    std::fs::create_dir_all(out).map_err(|source| CompareError::Write { path: out.to_path_buf(), source })?;
    let table = table(&compared, collision_s);
    let figures = figures(&compared, collision_s, out)?;
    let comparison = Comparison { runs: compared, collision_s, table, figures };
    let write = |name: &str, text: &str| {
        let path = out.join(name);
        std::fs::write(&path, text).map_err(|source| CompareError::Write { path, source })
    };
    write(
        "compare.md",
        &format!("# {}\n\n{}", runs.iter().map(|r| r.display().to_string()).collect::<Vec<_>>().join(" vs "), comparison.table),
    )?;
    write("compare.json", &serde_json::to_string_pretty(&comparison).expect("comparison serialises"))?;
    Ok(comparison)
}

/// Each joint's controller as the run's resolved `config.toml` names it.
fn controllers_of(dir: &Path) -> Vec<String> {
    let Ok(text) = std::fs::read_to_string(mrm_protocol::layout::config(dir)) else { return Vec::new() };
    let Ok(config) = toml::from_str::<crate::config::Config>(&text) else { return Vec::new() };
    config
        .joints
        .iter()
        .map(|j| match &j.controller.command {
            Some(c) => format!("program {}", c.iter().map(|a| a.rsplit('/').next().unwrap_or(a)).collect::<Vec<_>>().join(" ")),
            None => format!(
                "{} / {}",
                mrm_protocol::config_text(&j.controller.profile),
                mrm_protocol::config_text(&j.controller.variant)
            ),
        })
        .collect()
}

fn same_experiment(runs: &[ComparedRun]) -> Result<(), CompareError> {
    let first = &runs[0];
    let names = |r: &ComparedRun| r.summary.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>();
    for r in &runs[1..] {
        let differ = |what: String| CompareError::Different { run: r.dir.clone(), first: first.dir.clone(), what };
        if names(r) != names(first) {
            return Err(differ(format!("joints {:?} where the first has {:?}", names(r), names(first))));
        }
        let (a, b) = (period_of(&first.dir), period_of(&r.dir));
        if a != b {
            return Err(differ(format!("control period {b:?} s where the first has {a:?} s")));
        }
    }
    Ok(())
}

fn period_of(dir: &Path) -> Option<f64> {
    let reader = LogReader::open(&mrm_protocol::layout::ticks_log(dir)).ok()?;
    mrm_protocol::record::LogHeader::parse(reader.header()).ok().map(|h| h.control_period_s)
}

/// Runs whose directories share a name get their index.
fn disambiguate(runs: &mut [ComparedRun]) {
    let labels: Vec<String> = runs.iter().map(|r| r.label.clone()).collect();
    for (k, r) in runs.iter_mut().enumerate() {
        if labels.iter().filter(|l| **l == r.label).count() > 1 {
            r.label = format!("{} [{}]", r.label, k + 1);
        }
    }
}

fn sci(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3e}")).unwrap_or_else(|| "-".into())
}

/// One table: per joint, a row per run.
fn table(runs: &[ComparedRun], collision_s: Option<f64>) -> String {
    let mut s = String::new();
    if let Some(t) = collision_s {
        s.push_str(&format!("Collision at t = {t} s; deviation: the largest |q - q_collision_free| after it.\n\n"));
    }
    s.push_str("| joint | run | controller | RMS e (rad) | max abs e (rad) | RMS e after collision (rad) | peak deviation (rad) | deviation settles after (s) | peak torque (N m) | RMS torque (N m) | chattering (N m/s) | fallback ticks | rejected | restarts | deadline misses |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let joints = runs[0].summary.joints.len();
    for j in 0..joints {
        for r in runs {
            let (sm, m) = (&r.summary.joints[j], r.metrics.get(j));
            s.push_str(&format!(
                "| {} | {} | {} | {:.3e} | {:.3e} | {} | {} | {} | {:.4} | {:.4} | {} | {} | {} | {} | {} |\n",
                sm.name,
                r.label,
                r.controllers.get(j).map(String::as_str).unwrap_or("-"),
                sm.rms_error_rad,
                sm.max_abs_error_rad,
                sci(m.and_then(|m| m.rms_e_after_rad)),
                sci(m.and_then(|m| m.peak_collision_deviation_rad)),
                m.and_then(|m| m.deviation_settling_time_s).map(|t| format!("{t:.3}")).unwrap_or_else(|| "-".into()),
                sm.peak_torque_nm,
                sm.rms_torque_nm,
                m.map(|m| format!("{:.3}", m.chattering_index_nm_per_s)).unwrap_or_else(|| "-".into()),
                sm.fallback_ticks,
                sm.rejected_commands,
                sm.restarts,
                sm.deadline_misses,
            ));
        }
    }
    s
}

/// Per run and joint: decimated (t, e), (t, tau_applied) and, with a collision-free twin,
/// (t, |q - q_free|).
struct Curves {
    error: PerJoint,
    torque: PerJoint,
    deviation: Option<PerJoint>,
}

/// Per joint, a decimated curve.
type PerJoint = Vec<Vec<(f64, f64)>>;

fn curves(r: &ComparedRun) -> Result<Curves, CompareError> {
    let run_log = mrm_protocol::layout::ticks_log(&r.dir);
    let free_dir = mrm_protocol::layout::collision_free_dir(&r.dir);
    let free = mrm_protocol::layout::has_log(&free_dir).then(|| mrm_protocol::layout::ticks_log(&free_dir));
    let n = r.summary.joints.len();
    let total = r.summary.ticks.max(1) as usize;
    let new = || (0..n).map(|_| Decimated::new(total, BUCKETS)).collect::<Vec<_>>();
    let (mut error, mut torque, mut deviation) = (new(), new(), new());
    for pair in PairedLog::open(&run_log, free.as_deref())? {
        let (rec, twin) = pair.map_err(|e| mrm_protocol::record::RecordFileError::at(&run_log, e))?;
        for (j, jr) in rec.joints.iter().enumerate().take(n) {
            error[j].push(rec.t, jr.q - jr.q_des);
            torque[j].push(rec.t, jr.tau_applied);
            if let Some(f) = twin.as_ref().and_then(|t| t.joints.get(j)) {
                deviation[j].push(rec.t, (jr.q - f.q).abs());
            }
        }
    }
    let done = |v: Vec<Decimated>| v.into_iter().map(Decimated::finish).collect::<Vec<_>>();
    Ok(Curves { error: done(error), torque: done(torque), deviation: free.is_some().then(|| done(deviation)) })
}

fn figures(runs: &[ComparedRun], collision_s: Option<f64>, out: &Path) -> Result<Vec<PathBuf>, CompareError> {
    let curves: Vec<Curves> = runs.iter().map(curves).collect::<Result<_, _>>()?;
    let names: Vec<String> = runs[0].summary.joints.iter().map(|j| j.name.clone()).collect();
    let marks =
        Marks { lines: collision_s.map(|t| vec![(t, "collision".to_string())]).unwrap_or_default(), ..Default::default() };
    let panels = |pick: &dyn Fn(&Curves) -> Option<&PerJoint>, y_label: &str| -> Vec<Panel> {
        names
            .iter()
            .enumerate()
            .map(|(j, name)| Panel {
                title: name.clone(),
                y_label: y_label.to_string(),
                series: runs
                    .iter()
                    .zip(&curves)
                    .filter_map(|(r, c)| pick(c).map(|v| Series { label: r.label.clone(), points: v[j].clone() }))
                    .collect(),
            })
            .collect()
    };
    let mut written = Vec::new();
    let mut draw = |file: &str, title: &str, panels: Vec<Panel>| -> Result<(), CompareError> {
        let path = out.join(file);
        plot::figure(&path, title, "t (s)", &panels, &marks)?;
        written.push(path);
        Ok(())
    };
    draw("compare_position_error.png", "Position error q - q_des", panels(&|c| Some(&c.error), "e (rad)"))?;
    draw("compare_torque.png", "Applied motor torque", panels(&|c| Some(&c.torque), "tau (N m)"))?;
    if curves.iter().any(|c| c.deviation.is_some()) {
        draw(
            "compare_deviation.png",
            "Deviation from the collision-free twin |q - q_free|",
            panels(&|c| c.deviation.as_ref(), "|q - q_free| (rad)"),
        )?;
    }
    Ok(written)
}
