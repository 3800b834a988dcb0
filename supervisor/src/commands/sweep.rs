//! `mrm sweep CONFIG --set KEY=V1,V2,... [--set ...]`: the cartesian product of the `--set`
//! values, each cell a full `mrm run` (separate processes unless `--in-process`), run in parallel
//! up to `--jobs` (default: the core count), then one table of the collision/tracking metrics of
//! every cell and joint (`sweep.md`, `sweep.csv`, `sweep.json` in the sweep directory).
//!
//! # Keys
//! A key is a dotted path into the configuration file: `run.duration_s`,
//! `collision.measured_fraction`, `joint.controller.profile`. A path through an array of tables
//! (`[[joint]]`, `[[collision]]`) without an index sets the key in every element; `joint[1]`
//! selects one. Missing tables on the way are created, so any controller parameter of
//! `docs/config.md` can be set (`joint.controller.r_weight=1,100`).
//!
//! # Values
//! Each value is read as a TOML value (`0.7`, `true`, `[0.15, 0.15, 0.15, 1.5e-4]`,
//! `{ profile = "paper", variant = "full" }`); anything that is not TOML is a string (`paper`,
//! `paper_1khz_safe`). Values are separated by commas outside brackets, braces and quotes, so one
//! `--set` can list arrays and inline tables.
//!
//! Every cell's configuration is validated before the first run starts: a key or value that makes
//! an invalid configuration is refused (exit 2) with the cell, the `--set` values and the
//! configuration error, and nothing is written.
//!
//! # Output
//! `SWEEP_DIR/cell-NNN/config.toml` (the cell's configuration), `SWEEP_DIR/cell-NNN/run/` (its run
//! directory, with `metrics.md` and `summary.json`; figures with `--figures`),
//! `SWEEP_DIR/sweep.{md,csv,json}`, and for every numeric axis spanning a decade
//! `SWEEP_DIR/sweep_<key>.png` (RMS error, collision deviation and chattering against it). SIGINT/SIGTERM stops the running cells like an interrupted
//! `mrm run` and still writes the table of the finished ones, marked interrupted (exit 130).

use std::path::{Path, PathBuf};
use std::process::Command;

use serde::Serialize;

use crate::plot::{self, Panel, Series};
use crate::report::JointMetrics;

pub use crate::config::set::{KeySegment, Selector, SetAxis, SetError, parse_value, set_key};

#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A `--set` argument is malformed or names a key that cannot be set.
    #[error("{0}")]
    Set(#[from] SetError),
    /// The base configuration itself is invalid.
    #[error("{0}")]
    InvalidBase(crate::config::ConfigError),
    /// A cell's configuration is invalid.
    #[error(
        "sweep cell {cell} ({label}) is an invalid configuration (nothing was written; lines are those of the cell's generated config.toml): {error}"
    )]
    InvalidCell {
        /// Cell index.
        cell: usize,
        /// Its settings.
        label: String,
        /// The configuration error (names the key and the line of the cell's configuration).
        error: crate::config::ConfigError,
    },
    /// Writing the sweep directory failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The file-system error.
        source: std::io::Error,
    },
    /// The base configuration's TOML could not be read back as a table.
    #[error("{}: {source}", path.display())]
    BaseToml {
        /// The base configuration.
        path: PathBuf,
        /// The TOML error.
        source: toml::de::Error,
    },
    /// A cell's table could not be written as TOML.
    #[error("{}: cell {cell}: {source}", path.display())]
    CellToml {
        /// The base configuration.
        path: PathBuf,
        /// Cell index.
        cell: usize,
        /// The TOML error.
        source: toml::ser::Error,
    },
    /// A cell's run could not be started.
    #[error(transparent)]
    Start(#[from] super::pool::StartError),
}

/// `(key, value as written)` of every axis of one cell.
pub type Settings = Vec<(String, String)>;

/// One row of the table: the cell's values, then `(header, text)` columns.
type Row = (Vec<String>, Vec<(&'static str, String)>);

/// One cell of the product.
#[derive(Debug, Clone, Serialize)]
pub struct SweepCell {
    /// Index (row-major over the `--set` axes, the last varying fastest).
    pub index: usize,
    /// `(key, value)` of every axis.
    pub settings: Vec<(String, String)>,
    /// The cell directory.
    pub dir: PathBuf,
    /// `mrm run` exit code.
    pub exit_code: Option<i32>,
    /// `summary.json` status (`completed`, `failed`, ...).
    pub status: String,
    /// The run's error, if it failed.
    pub error: Option<String>,
    /// Collision instant, s.
    pub collision_s: Option<f64>,
    /// Metrics of every joint (empty when the run left no log).
    pub joints: Vec<JointMetrics>,
    /// Non-finite values in q, qd or the applied torque.
    pub nan_count: u64,
    /// Per joint: ticks the plant applied its fallback (no valid command: missing, late, or
    /// refused, e.g. a non-finite torque from a diverged controller).
    pub fallback_ticks: Vec<u64>,
    /// Per joint: commands the plant refused.
    pub rejected_commands: Vec<u64>,
}

impl SweepCell {
    /// `key=value, key=value`.
    pub fn label(&self) -> String {
        self.settings.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(", ")
    }
}

/// The sweep's options.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The base configuration.
    pub config: PathBuf,
    /// The axes.
    pub axes: Vec<SetAxis>,
    /// Override `run.duration_s`, s.
    pub duration_s: Option<f64>,
    /// Sweep directory.
    pub out: PathBuf,
    /// Runs in parallel.
    pub jobs: usize,
    /// Run each cell in-process (no IPC).
    pub in_process: bool,
    /// Write each cell's figures (`mrm report`).
    pub figures: bool,
    /// Progress bar.
    pub progress: bool,
}

/// The sweep's result.
#[derive(Debug, Clone, Serialize)]
pub struct SweepReport {
    /// The base configuration.
    pub config: PathBuf,
    /// The axis keys.
    pub keys: Vec<String>,
    /// Cells of the product.
    pub total_cells: usize,
    /// SIGINT/SIGTERM stopped the sweep: `cells` holds the finished ones, the running ones
    /// were killed.
    pub interrupted: bool,
    /// Every finished cell.
    pub cells: Vec<SweepCell>,
}

/// Builds and validates every cell's configuration text (nothing is written).
pub fn cell_configs(opts: &SweepOptions) -> Result<Vec<(Settings, String)>, SweepError> {
    // The base must be valid on its own (its errors name its own lines).
    let loaded = crate::config::load(&opts.config).map_err(SweepError::InvalidBase)?;
    let joint_names: Vec<String> = loaded.model().joints.iter().map(|j| j.name.clone()).collect();
    let text = loaded.text;
    let base: toml::Table = toml::from_str(&text).map_err(|source| SweepError::BaseToml { path: opts.config.clone(), source })?;
    let total: usize = opts.axes.iter().map(|a| a.values.len()).product();
    let mut cells = Vec::with_capacity(total);
    for index in 0..total {
        let mut table = base.clone();
        crate::config::set::absolutize_urdf(&mut table, &opts.config);
        let mut rem = index;
        let mut picks = vec![0; opts.axes.len()];
        for (k, axis) in opts.axes.iter().enumerate().rev() {
            picks[k] = rem % axis.values.len();
            rem /= axis.values.len();
        }
        let mut settings = Vec::new();
        for (axis, &p) in opts.axes.iter().zip(&picks) {
            let (raw, value) = &axis.values[p];
            set_key(&mut table, &axis.path, value, &axis.key, &joint_names)?;
            settings.push((axis.key.clone(), raw.clone()));
        }
        let label = settings.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(", ");
        let body =
            toml::to_string(&table).map_err(|source| SweepError::CellToml { path: opts.config.clone(), cell: index, source })?;
        let duration_note = match opts.duration_s {
            Some(d) => format!("\n# run with --duration {d} (run.duration_s below is the base's)"),
            None => String::new(),
        };
        let cell_text = format!(
            "# mrm sweep cell {index} of {total}: {label}\n# generated from {}{duration_note}\n\n{body}",
            opts.config.display()
        );
        let cell_path = opts.out.join(format!("cell-{index:03}")).join("config.toml");
        crate::config::load_str(&cell_text, &cell_path).map_err(|error| SweepError::InvalidCell {
            cell: index,
            label: label.clone(),
            error,
        })?;
        cells.push((settings, cell_text));
    }
    Ok(cells)
}

fn collect(index: usize, settings: Settings, dir: PathBuf, exit_code: Option<i32>, figures: bool) -> SweepCell {
    let run_dir = dir.join("run");
    let summary = crate::run::summary::Summary::read(&run_dir).ok();
    let metrics = if figures {
        crate::report::report(&run_dir, None).map(|o| (o.joints, o.collision_s))
    } else {
        crate::report::write_metrics(&run_dir)
    };
    let (joints, collision_s) = metrics.unwrap_or_default();
    let nan_count = crate::run::summary::non_finite_in_log(&run_dir);
    let per_joint = |of: fn(&crate::run::summary::JointSummary) -> u64| -> Vec<u64> {
        summary.as_ref().map(|s| s.joints.iter().map(of).collect()).unwrap_or_default()
    };
    SweepCell {
        fallback_ticks: per_joint(|j| j.fallback_ticks),
        rejected_commands: per_joint(|j| j.rejected_commands),
        index,
        settings,
        exit_code,
        status: summary.as_ref().map_or("no summary".into(), |s| s.status.to_string()),
        error: summary.as_ref().and_then(|s| s.error.clone()),
        collision_s,
        joints,
        nan_count,
        dir,
    }
}

/// Runs the sweep: validates every cell, writes the cell configurations, runs them `jobs` at a
/// time as `mrm run` processes of `exe`, and collects their metrics.
pub fn sweep(exe: &Path, opts: &SweepOptions) -> Result<SweepReport, SweepError> {
    let cells = cell_configs(opts)?;
    let total_cells = cells.len();
    let io = |path: &Path, source: std::io::Error| SweepError::Io { path: path.to_path_buf(), source };
    for (index, (_, text)) in cells.iter().enumerate() {
        let dir = opts.out.join(format!("cell-{index:03}"));
        std::fs::create_dir_all(&dir).map_err(|e| io(&dir, e))?;
        std::fs::write(mrm_protocol::layout::config(&dir), text).map_err(|e| io(&dir, e))?;
    }
    let bar = if opts.progress && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        let b = indicatif::ProgressBar::new(cells.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("sweep {bar:30} {pos}/{len} cells, {elapsed} elapsed, eta {eta} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut jobs = Vec::with_capacity(cells.len());
    for (i, (settings, _)) in cells.into_iter().enumerate() {
        let dir = opts.out.join(format!("cell-{i:03}"));
        let mut cmd = Command::new(exe);
        cmd.arg("run").arg(mrm_protocol::layout::config(&dir)).arg("--out").arg(dir.join("run")).arg("-q");
        if opts.in_process {
            cmd.arg("--in-process");
        }
        if let Some(d) = opts.duration_s {
            cmd.arg("--duration").arg(d.to_string());
        }
        jobs.push(((i, settings, dir), cmd));
    }
    let mut done = Vec::new();
    let end = super::pool::run(jobs, opts.jobs, |(i, settings, dir), code| {
        let cell = collect(i, settings, dir, code, opts.figures);
        bar.set_message(format!("last: cell {i} {}", cell.status));
        done.push(cell);
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    done.sort_by_key(|c| c.index);
    Ok(SweepReport {
        config: opts.config.clone(),
        keys: opts.axes.iter().map(|a| a.key.clone()).collect(),
        total_cells,
        interrupted: end == super::pool::PoolEnd::Interrupted,
        cells: done,
    })
}

fn opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    v.map(|x| format!("{:.digits$}", x * scale)).unwrap_or_else(|| "-".into())
}

/// The columns of one (cell, joint) row, as text: (header, value).
fn row(cell: &SweepCell, index: usize, j: Option<&JointMetrics>) -> Vec<(&'static str, String)> {
    let mut v = vec![("cell", cell.index.to_string())];
    let m = |f: &dyn Fn(&JointMetrics) -> String| j.map(f).unwrap_or_else(|| "-".into());
    v.extend([
        ("status", cell.status.clone()),
        ("joint", m(&|j| j.name.clone())),
        ("peak deviation (mrad)", m(&|j| opt(j.peak_collision_deviation_rad, 1e3, 3))),
        (
            "deviation settles (s)",
            m(&|j| match (j.peak_collision_deviation_rad, j.deviation_settling_time_s) {
                (None, _) => "-".into(),
                (Some(_), Some(t)) => format!("{t:.3}"),
                (Some(_), None) => "never".into(),
            }),
        ),
        ("peak abs e after (mrad)", m(&|j| opt(j.peak_abs_e_after_collision_rad, 1e3, 3))),
        ("RMS e before (mrad)", m(&|j| format!("{:.3}", j.rms_e_before_rad * 1e3))),
        ("RMS e after (mrad)", m(&|j| opt(j.rms_e_after_rad, 1e3, 3))),
        ("peak torque (N m)", m(&|j| format!("{:.4}", j.peak_torque_nm))),
        ("RMS torque (N m)", m(&|j| format!("{:.4}", j.rms_torque_nm))),
        ("chattering (N m/s)", m(&|j| format!("{:.3}", j.chattering_index_nm_per_s))),
        ("critic w_c1 at end", m(&|j| opt_e(j.critic_weights_end.map(|w| w[0]), 3))),
        ("weight drift last 2 s", m(&|j| opt_e(j.critic_weight_drift_last_2s, 2))),
        ("RMS u3 (N m)", m(&|j| opt_e(j.rms_terms_nm.map(|r| r[3]), 2))),
        ("RMS u2f (N m)", m(&|j| opt_e(j.rms_terms_nm.map(|r| r[1]), 2))),
        ("HJI RMS last 1 s", m(&|j| opt_e(j.hji_rms_last_s, 2))),
        ("fallback ticks", cell.fallback_ticks.get(index).map(|v| v.to_string()).unwrap_or_else(|| "-".into())),
        ("rejected commands", cell.rejected_commands.get(index).map(|v| v.to_string()).unwrap_or_else(|| "-".into())),
        ("non-finite", cell.nan_count.to_string()),
    ]);
    v
}

fn rows(r: &SweepReport) -> Vec<Row> {
    let mut out = Vec::new();
    for c in &r.cells {
        let values: Vec<String> = c.settings.iter().map(|(_, v)| v.clone()).collect();
        if c.joints.is_empty() {
            out.push((values, row(c, 0, None)));
        } else {
            for (i, j) in c.joints.iter().enumerate() {
                out.push((values.clone(), row(c, i, Some(j))));
            }
        }
    }
    out
}

/// Curves of a sweep: for every axis with at least three distinct positive numeric values
/// spanning a decade or more, `sweep_<key>.png` with the RMS error before the collision, the
/// peak collision deviation and the chattering index against that axis (log-log), one line per
/// joint and combination of the other axes. Returns the figures written.
pub fn plots(r: &SweepReport, dir: &Path) -> Result<Vec<PathBuf>, crate::plot::PlotError> {
    let mut written = Vec::new();
    for (a, key) in r.keys.iter().enumerate() {
        let x_of = |c: &SweepCell| {
            parse_value(&c.settings[a].1).as_float().or_else(|| parse_value(&c.settings[a].1).as_integer().map(|i| i as f64))
        };
        let mut xs: Vec<f64> = r.cells.iter().filter_map(x_of).filter(|x| *x > 0.0).collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup();
        if xs.len() < 3 || xs[xs.len() - 1] < 10.0 * xs[0] {
            continue;
        }
        // One line per (other settings, joint).
        let mut lines: Vec<(String, usize, Vec<&SweepCell>)> = Vec::new();
        for c in r.cells.iter().filter(|c| x_of(c).is_some_and(|x| x > 0.0)) {
            // Axes with one value are the same on every line: not in the labels.
            let varies = |i: usize| r.cells.iter().any(|d| d.settings[i].1 != r.cells[0].settings[i].1);
            let others: Vec<String> = c
                .settings
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != a && varies(*i))
                .map(|(_, (k, v))| format!("{k}={v}"))
                .collect();
            let label = others.join(", ");
            for j in 0..c.joints.len() {
                match lines.iter_mut().find(|(l, jj, _)| *l == label && *jj == j) {
                    Some(line) => line.2.push(c),
                    None => lines.push((label.clone(), j, vec![c])),
                }
            }
        }
        let metric = |f: &dyn Fn(&JointMetrics) -> Option<f64>, title: &str, y_label: &str| Panel {
            title: title.into(),
            y_label: y_label.into(),
            series: lines
                .iter()
                .map(|(label, j, cells)| Series {
                    label: match (label.is_empty(), cells.first().and_then(|c| c.joints.get(*j))) {
                        (true, Some(m)) => m.name.clone(),
                        (false, Some(m)) => format!("{}, {label}", m.name),
                        _ => label.clone(),
                    },
                    points: cells.iter().filter_map(|c| Some((x_of(c)?, f(c.joints.get(*j)?)?))).collect(),
                })
                .collect(),
        };
        let panels = vec![
            metric(&|m| Some(m.rms_e_before_rad * 1e3), "RMS position error before the collision", "RMS e (mrad)"),
            metric(
                &|m| m.peak_collision_deviation_rad.map(|d| d * 1e3),
                "peak deviation from the collision-free run",
                "deviation (mrad)",
            ),
            metric(
                &|m| Some(m.chattering_index_nm_per_s),
                "chattering index (torque total variation per second)",
                "chattering (N m/s)",
            ),
        ];
        let name: String = key.chars().map(|ch| if ch.is_ascii_alphanumeric() || ch == '_' { ch } else { '_' }).collect();
        let path = dir.join(format!("sweep_{name}.png"));
        plot::log_log_figure(&path, &format!("{} against {key}", r.config.display()), key, &panels)?;
        written.push(path);
    }
    Ok(written)
}

/// The combined table (markdown): one row per cell and joint.
pub fn table(r: &SweepReport) -> String {
    let rows = rows(r);
    let Some((_, first)) = rows.first() else { return "no cells\n".into() };
    let mut s = String::new();
    let headers: Vec<&str> = r.keys.iter().map(String::as_str).chain(first.iter().map(|(h, _)| *h)).collect();
    s.push_str(&format!("| {} |\n", headers.join(" | ")));
    s.push_str(&format!("|{}\n", "---|".repeat(headers.len())));
    for (values, cols) in &rows {
        let cells: Vec<&str> = values.iter().map(String::as_str).chain(cols.iter().map(|(_, v)| v.as_str())).collect();
        s.push_str(&format!("| {} |\n", cells.join(" | ").replace('\n', " ")));
    }
    s
}

/// The combined table as CSV, full precision.
pub fn csv(r: &SweepReport) -> Result<String, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<String> = r.keys.clone();
    header.extend(
        [
            "cell",
            "status",
            "joint",
            "peak_collision_deviation_rad",
            "deviation_settling_time_s",
            "peak_abs_e_after_collision_rad",
            "rms_e_before_rad",
            "rms_e_after_rad",
            "peak_torque_nm",
            "rms_torque_nm",
            "chattering_index_nm_per_s",
            "critic_w_c1_end",
            "critic_weight_drift_last_2s",
            "rms_u1_nm",
            "rms_u2f_nm",
            "rms_u2h_nm",
            "rms_u3_nm",
            "peak_velocity_deviation_rad_s",
            "velocity_deviation_settling_time_s",
            "hji_rms_first_s",
            "hji_rms_last_s",
            "fallback_ticks",
            "rejected_commands",
            "non_finite",
            "error",
        ]
        .map(String::from),
    );
    w.write_record(&header)?;
    let f = |v: Option<f64>| v.map(|x| format!("{x:e}")).unwrap_or_default();
    for c in &r.cells {
        let values: Vec<String> = c.settings.iter().map(|(_, v)| v.clone()).collect();
        let joints: Vec<Option<&JointMetrics>> =
            if c.joints.is_empty() { vec![None] } else { c.joints.iter().map(Some).collect() };
        for (i, j) in joints.into_iter().enumerate() {
            let count = |v: &Vec<u64>| v.get(i).map(|x| x.to_string()).unwrap_or_default();
            let mut rec = values.clone();
            rec.push(c.index.to_string());
            rec.push(c.status.clone());
            rec.push(j.map(|j| j.name.clone()).unwrap_or_default());
            rec.push(f(j.and_then(|j| j.peak_collision_deviation_rad)));
            rec.push(f(j.and_then(|j| j.deviation_settling_time_s)));
            rec.push(f(j.and_then(|j| j.peak_abs_e_after_collision_rad)));
            rec.push(f(j.map(|j| j.rms_e_before_rad)));
            rec.push(f(j.and_then(|j| j.rms_e_after_rad)));
            rec.push(f(j.map(|j| j.peak_torque_nm)));
            rec.push(f(j.map(|j| j.rms_torque_nm)));
            rec.push(f(j.map(|j| j.chattering_index_nm_per_s)));
            rec.push(f(j.and_then(|j| j.critic_weights_end.map(|w| w[0]))));
            rec.push(f(j.and_then(|j| j.critic_weight_drift_last_2s)));
            for term in 0..4 {
                rec.push(f(j.and_then(|j| j.rms_terms_nm.map(|r| r[term]))));
            }
            rec.push(f(j.and_then(|j| j.peak_velocity_deviation_rad_s)));
            rec.push(f(j.and_then(|j| j.velocity_deviation_settling_time_s)));
            rec.push(f(j.and_then(|j| j.hji_rms_first_s)));
            rec.push(f(j.and_then(|j| j.hji_rms_last_s)));
            rec.push(count(&c.fallback_ticks));
            rec.push(count(&c.rejected_commands));
            rec.push(c.nan_count.to_string());
            rec.push(c.error.clone().unwrap_or_default());
            w.write_record(&rec)?;
        }
    }
    let bytes = w.into_inner().map_err(|e| csv::Error::from(e.into_error()))?;
    Ok(String::from_utf8(bytes).expect("the table's fields are UTF-8 strings"))
}

/// `v` in scientific notation with `digits` digits, `-` when absent.
fn opt_e(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$e}")).unwrap_or_else(|| "-".into())
}
