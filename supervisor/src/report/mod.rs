//! `mrm report RUN_DIR [--against REF_DIR]`: figures and metrics of a run.
//!
//! Writes into RUN_DIR:
//! - `fig1a_position_error.png`, `fig1b_velocity_error.png` (the paper's Fig. 1, all joints),
//!   `fig2a_control_torque.png`, `fig2b_critic_weights.png` (Fig. 2), and `hji_residual.png`;
//!   collision instants marked, fault windows shaded;
//!   for a joint whose controller is not the paper's, `controller_terms.png` draws the terms it
//!   declares, and the paper-only figures and metrics leave it out;
//! - `deviation.png` when a reference run is available (`--against`, else `RUN_DIR/reference/`
//!   for runs with faults, else `RUN_DIR/collision_free/` for runs with collisions);
//! - `metrics.md`, and the same numbers in `metrics.json`.
//!
//! Metrics per joint: peak |e| and |e_dot| after the (first) collision, the peak deviation from the
//! collision-free run and the time until it stays below 10 % of that peak, RMS e before and after
//! the collision, peak and RMS torque, the chattering index (total variation of the torque per
//! second), the critic weights at the end and their drift over the last 2 s, and the RMS of the
//! HJI residual over the first and the last second; the peak velocity deviation from the
//! collision-free run, when it first falls and when it stays below 10 % of its peak; the RMS of
//! each control term (u1, u2f, u2h, u3); the critic weight w_c1 at every tenth of the run.

mod decimate;
mod metrics;

use std::path::{Path, PathBuf};

use mrm_protocol::record::{JointRecord, PairedLog, TickRecord};
use serde::Serialize;

pub use self::decimate::Decimated;
pub use self::metrics::{JointMetrics, metrics_table};
use crate::plot::{self, Marks, Panel, Series};

/// What the report found.
#[derive(Debug, Clone, Serialize)]
pub struct ReportOutput {
    /// Figures written.
    pub figures: Vec<PathBuf>,
    /// Metrics per joint.
    pub joints: Vec<JointMetrics>,
    /// The collision instant used, s.
    pub collision_s: Option<f64>,
    /// The reference used for deviations.
    pub reference: Option<PathBuf>,
    /// How far the run log goes and how it ends.
    pub log: LogExtent,
}

/// Why a run could not be reported.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The run's spec or log (or its reference's log) could not be read.
    #[error(transparent)]
    Record(#[from] mrm_protocol::record::RecordFileError),
    /// The run log holds no complete tick.
    #[error("{}: the run log has no ticks", run_dir.display())]
    EmptyLog {
        /// The run directory.
        run_dir: std::path::PathBuf,
    },
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// `metrics.md` could not be written.
    #[error("{}: {source}", path.display())]
    Write {
        /// The file.
        path: std::path::PathBuf,
        /// The file-system error.
        source: std::io::Error,
    },
}

/// How far a run log goes, and how it ends: `mrm report` and `mrm export` say so, since a run
/// that was killed or ran out of disk leaves a log readable up to its last complete frame.
#[derive(Debug, Clone, Serialize)]
pub struct LogExtent {
    /// Complete records (ticks) in the log.
    pub ticks: u64,
    /// Simulated time of the last complete record, s.
    pub last_t_s: f64,
    /// Why the log ends early, when it does ([`mrm_protocol::record::LogReader::end_note`]): a
    /// partly written frame or an unfinished compressed stream (the writer was killed or the
    /// disk was full).
    pub end_note: Option<&'static str>,
}

impl std::fmt::Display for LogExtent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ticks, to t = {:.3} s", self.ticks, self.last_t_s)?;
        if let Some(note) = self.end_note {
            write!(f, "; {note}, the log is read to the last complete frame")?;
        }
        Ok(())
    }
}

/// One value per joint and tick that the figures draw (the paper's terms where the joint's
/// controller declares them, else NaN: not drawn).
type Extract = fn(&JointRecord, &metrics::PaperTerms) -> f64;

/// The curves of the figures, in this order: e, e_dot, tau, u1, u2f, u2h, u3, friction, w_c1..5.
const CURVES: [Extract; 13] = [
    |r, _| r.q - r.q_des,
    |r, _| r.qd - r.qd_des,
    |r, _| r.tau_applied,
    |r, p| p.torques(r)[0],
    |r, p| p.torques(r)[1],
    |r, p| p.torques(r)[2],
    |r, p| p.torques(r)[3],
    |r, _| r.friction,
    |r, p| p.critic_weights(r)[0],
    |r, p| p.critic_weights(r)[1],
    |r, p| p.critic_weights(r)[2],
    |r, p| p.critic_weights(r)[3],
    |r, p| p.critic_weights(r)[4],
];
const TERM_LABELS: [&str; 5] = [
    "u1 model compensation (eq. 18)",
    "u2f friction robust (eq. 23)",
    "u2h coupling robust (eq. 29)",
    "u3 ADP (eq. 43)",
    "true friction",
];

/// The metrics of a run against `RUN_DIR/collision_free/` when present (two passes), with how
/// far its log goes.
fn run_metrics(run_dir: &Path, spec: &plant_sim::runtime::PlantRunSpec) -> Result<(Vec<JointMetrics>, LogExtent), ReportError> {
    let collision_free_dir = mrm_protocol::layout::collision_free_dir(run_dir);
    let free = mrm_protocol::layout::has_log(&collision_free_dir).then_some(collision_free_dir.as_path());
    let mut first = StreamPass::open(run_dir, free);
    let mut second = StreamPass::open(run_dir, free);
    let (joints, ticks) =
        metrics::compute(&spec.record_schema(), spec.plant.control_period_s, first_collision_s(spec), &mut first, &mut second);
    if let Some(e) = first.error.take().or(second.error.take()) {
        return Err(e);
    }
    Ok((joints, LogExtent { ticks, last_t_s: first.last_t, end_note: first.end_note }))
}

/// One pass over the run log beside a reference log: an iterator of (run record, reference
/// record) pairs that keeps, once it has ended, the first error (opening or decoding), whether
/// why the log ended early (if it did), and the last record's time.
struct StreamPass {
    log: Option<PairedLog>,
    bin: PathBuf,
    error: Option<ReportError>,
    end_note: Option<&'static str>,
    last_t: f64,
}

impl StreamPass {
    fn open(run_dir: &Path, reference_dir: Option<&Path>) -> StreamPass {
        let bin = mrm_protocol::layout::ticks_log(run_dir);
        let reference = reference_dir.map(mrm_protocol::layout::ticks_log);
        let (log, error) = match PairedLog::open(&bin, reference.as_deref()) {
            Ok(l) => (Some(l), None),
            Err(e) => (None, Some(e.into())),
        };
        StreamPass { log, bin, error, end_note: None, last_t: 0.0 }
    }

    /// The error that ended the pass, if one did.
    fn finish(mut self) -> Result<(), ReportError> {
        self.error.take().map_or(Ok(()), Err)
    }
}

impl Iterator for StreamPass {
    type Item = (TickRecord, Option<TickRecord>);

    fn next(&mut self) -> Option<Self::Item> {
        let log = self.log.as_mut()?;
        match log.next() {
            Some(Ok(pair)) => {
                self.last_t = pair.0.t;
                Some(pair)
            }
            Some(Err(e)) => {
                self.error = Some(mrm_protocol::record::RecordFileError::at(&self.bin, e).into());
                self.log = None;
                None
            }
            None => {
                self.end_note = log.run().end_note();
                self.log = None;
                None
            }
        }
    }
}

/// Writes the figures, `metrics.md` and `metrics.json` of a run. The
/// log is streamed (three passes: two for the metrics, one for the decimated curves), so a run
/// of any length is reported in bounded memory.
pub fn report(run_dir: &Path, against: Option<&Path>) -> Result<ReportOutput, ReportError> {
    let spec = load_spec(run_dir)?;
    let (joints, log) = run_metrics(run_dir, &spec)?;
    if log.ticks == 0 {
        return Err(ReportError::EmptyLog { run_dir: run_dir.to_path_buf() });
    }
    let collision_s = first_collision_s(&spec);
    let marks = marks(run_dir, &spec);
    // References: deviations (faults) and collision-free (collision metrics).
    let reference_dir = against.map(Path::to_path_buf).or_else(|| {
        [mrm_protocol::layout::reference_dir(run_dir), mrm_protocol::layout::collision_free_dir(run_dir)]
            .into_iter()
            .find(|d| mrm_protocol::layout::has_log(d))
    });
    let curves = Curves::gather(run_dir, reference_dir.as_deref(), &spec, log.ticks as usize)?;
    let (figures, reference) = figures(run_dir, &spec, curves, &marks, reference_dir)?;
    write_metrics_files(run_dir, &joints, collision_s)?;
    Ok(ReportOutput { figures, joints, collision_s, reference, log })
}

/// Collision lines and fault windows for every figure. A kill lasts until the agent is back
/// (its joint_up event), the other faults their window.
fn marks(run_dir: &Path, spec: &plant_sim::runtime::PlantRunSpec) -> Marks {
    let period = spec.plant.control_period_s;
    let mut marks = Marks::default();
    for c in &spec.plant.collisions {
        marks.lines.push((c.start_s, format!("collision {} N on {} (kappa {})", c.peak_n, c.link, c.measured_fraction)));
    }
    let events = crate::run::events::read_events(run_dir);
    for f in &spec.faults.faults {
        let end_tick = if f.kind == mrm_protocol::faults::FaultKind::Kill {
            crate::run::fault_metrics::plant_event(&events, f.joint, f.start_tick, crate::run::fault_metrics::is_joint_up)
                .and_then(|e| e.tick)
                .unwrap_or(f.end_tick)
        } else {
            f.end_tick
        };
        marks.shaded.push((
            f.start_tick as f64 * period,
            end_tick.max(f.start_tick + 1) as f64 * period,
            "fault windows (kill: until the agent is back)".into(),
        ));
    }
    marks
}

/// The decimated curves of every figure, gathered in one pass over the log.
struct Curves {
    /// Per entry of [`CURVES`], per joint.
    series: Vec<Vec<Vec<(f64, f64)>>>,
    /// Per joint, `q - q_reference`.
    deviation: Vec<Vec<(f64, f64)>>,
    /// Per joint, the HJI residual's RMS over 0.1 s windows.
    hji: Vec<Vec<(f64, f64)>>,
    /// Whether a reference log was read beside the run's.
    compared: bool,
    /// Per joint whose controller does not log the paper's terms: its own declared terms
    /// (the first [`DECLARED_SHOWN`]), named.
    declared: Vec<Vec<NamedCurve>>,
}

/// A named, decimated curve.
type NamedCurve = (String, Vec<(f64, f64)>);

/// Declared terms of a user's controller drawn per joint.
const DECLARED_SHOWN: usize = 8;

impl Curves {
    fn gather(
        run_dir: &Path,
        reference_dir: Option<&Path>,
        spec: &plant_sim::runtime::PlantRunSpec,
        total: usize,
    ) -> Result<Curves, ReportError> {
        let n = spec.joint_names.len();
        let period = spec.plant.control_period_s;
        let window = (0.1 / period).round().max(1.0) as usize;
        let new_curves = |count: usize| -> Vec<Decimated> { (0..n).map(|_| Decimated::new(count, decimate::BUCKETS)).collect() };
        let mut curves: Vec<Vec<Decimated>> = CURVES.iter().map(|_| new_curves(total)).collect();
        let mut deviation = new_curves(total);
        let mut hji = new_curves(total.div_ceil(window));
        let mut hji_window: Vec<metrics::Rms> = vec![metrics::Rms::default(); n];
        let (mut window_t, mut in_window, mut compared) = (0.0, 0, false);
        let close_window = |hji: &mut [Decimated], hji_window: &mut [metrics::Rms], t: f64| {
            for (d, w) in hji.iter_mut().zip(hji_window.iter_mut()) {
                d.push(t, w.value());
                *w = metrics::Rms::default();
            }
        };
        let schema = spec.record_schema();
        let paper = metrics::PaperTerms::of(&schema);
        // A user's controller (no u1..u3): its own terms instead of the paper's.
        let own: Vec<usize> = (0..n)
            .map(|j| if paper[j].torques.iter().any(Option::is_some) { 0 } else { schema.terms[j].len().min(DECLARED_SHOWN) })
            .collect();
        let mut declared: Vec<Vec<Decimated>> =
            own.iter().map(|&k| (0..k).map(|_| Decimated::new(total, decimate::BUCKETS)).collect()).collect();
        let mut plot_pass = StreamPass::open(run_dir, reference_dir);
        for (rec, reference) in plot_pass.by_ref() {
            for (j, r) in rec.joints.iter().enumerate().take(n) {
                for (curve, f) in curves.iter_mut().zip(CURVES) {
                    curve[j].push(rec.t, f(r, &paper[j]));
                }
                if let Some(y) = reference.as_ref().and_then(|x| x.joints.get(j)) {
                    deviation[j].push(rec.t, r.q - y.q);
                    compared = true;
                }
                hji_window[j].add(paper[j].hji_residual(r));
                for (k, d) in declared[j].iter_mut().enumerate() {
                    d.push(rec.t, r.terms.at(Some(k)));
                }
            }
            if in_window == 0 {
                window_t = rec.t;
            }
            in_window += 1;
            if in_window == window {
                close_window(&mut hji, &mut hji_window, window_t);
                in_window = 0;
            }
        }
        plot_pass.finish()?;
        if in_window > 0 {
            close_window(&mut hji, &mut hji_window, window_t);
        }
        let finish = |c: Vec<Decimated>| -> Vec<Vec<(f64, f64)>> { c.into_iter().map(Decimated::finish).collect() };
        let declared = declared
            .into_iter()
            .enumerate()
            .map(|(j, d)| d.into_iter().enumerate().map(|(k, c)| (schema.terms[j][k].clone(), c.finish())).collect())
            .collect();
        Ok(Curves {
            series: curves.into_iter().map(finish).collect(),
            deviation: finish(deviation),
            hji: finish(hji),
            compared,
            declared,
        })
    }
}

/// A user's controller's own terms: a panel per joint that has them.
fn own_term_panels(declared: Vec<Vec<NamedCurve>>, names: &[String]) -> Vec<Panel> {
    declared
        .into_iter()
        .enumerate()
        .filter(|(_, d)| !d.is_empty())
        .map(|(j, d)| Panel {
            title: format!("terms logged by the controller of {}", names[j]),
            y_label: "value (declared unit)".into(),
            series: d.into_iter().map(|(label, points)| Series { label, points }).collect(),
        })
        .collect()
}

/// Plots the figures; returns their paths and the reference the deviation figure used.
fn figures(
    run_dir: &Path,
    spec: &plant_sim::runtime::PlantRunSpec,
    curves: Curves,
    marks: &Marks,
    reference_dir: Option<PathBuf>,
) -> Result<(Vec<PathBuf>, Option<PathBuf>), ReportError> {
    let names = &spec.joint_names;
    let n = names.len();
    let Curves { series: mut curves, deviation, hji, compared, declared } = curves;
    let paper = metrics::PaperTerms::of(&spec.record_schema());
    let paper_joints: Vec<usize> = (0..n).filter(|&j| paper[j].torques.iter().any(Option::is_some)).collect();
    let weight_joints: Vec<usize> = (0..n).filter(|&j| paper[j].critic_weights[0].is_some()).collect();
    let mut take = |curve: usize, j: usize| std::mem::take(&mut curves[curve][j]);
    let per_joint = |curve: usize, take: &mut dyn FnMut(usize, usize) -> Vec<(f64, f64)>| -> Vec<Series> {
        (0..n).map(|j| Series { label: names[j].clone(), points: take(curve, j) }).collect()
    };
    let labelled = |c: Vec<Vec<(f64, f64)>>| -> Vec<Series> {
        c.into_iter().zip(names).map(|(points, name)| Series { label: name.clone(), points }).collect()
    };
    let mut figures = Vec::new();
    let mut fig = |name: &str, title: &str, panels: Vec<Panel>, marks: &Marks| -> Result<(), ReportError> {
        let p = run_dir.join(name);
        plot::figure(&p, title, "time t (s)", &panels, marks)?;
        figures.push(p);
        Ok(())
    };
    fig(
        "fig1a_position_error.png",
        "Fig. 1(a): position tracking error",
        vec![Panel {
            title: "e = q - q_d, every joint".into(),
            y_label: "position error (rad)".into(),
            series: per_joint(0, &mut take),
        }],
        marks,
    )?;
    fig(
        "fig1b_velocity_error.png",
        "Fig. 1(b): velocity tracking error",
        vec![Panel {
            title: "e_dot = qd - qd_d, every joint".into(),
            y_label: "velocity error (rad/s)".into(),
            series: per_joint(1, &mut take),
        }],
        marks,
    )?;
    let limit = spec.plant.joints.iter().map(|j| j.motor_torque_limit_nm).fold(0.0, f64::max);
    let mut torque_marks = Marks { shaded: marks.shaded.clone(), lines: marks.lines.clone(), limits: vec![] };
    torque_marks.limits = vec![(limit, format!("motor limit +-{limit} N m")), (-limit, String::new())];
    fig(
        "fig2a_control_torque.png",
        "Fig. 2(a): control torque",
        vec![Panel {
            title: "applied motor torque tau (motor side), every joint".into(),
            y_label: "torque (N m)".into(),
            series: per_joint(2, &mut take),
        }],
        &torque_marks,
    )?;
    let term_panels: Vec<Panel> = paper_joints
        .iter()
        .map(|&j| Panel {
            title: format!("controller terms of {} and the true friction (motor side)", names[j]),
            y_label: "torque (N m)".into(),
            series: TERM_LABELS
                .iter()
                .enumerate()
                .map(|(i, label)| Series { label: (*label).into(), points: take(3 + i, j) })
                .collect(),
        })
        .collect();
    let term_panels: Vec<Panel> = term_panels.into_iter().chain(own_term_panels(declared, names)).collect();
    if !term_panels.is_empty() {
        fig("controller_terms.png", "Controller terms", term_panels, marks)?;
    }
    let weight_panels: Vec<Panel> = weight_joints
        .iter()
        .map(|&j| Panel {
            title: format!("critic weights w_c of {}", names[j]),
            y_label: "weight".into(),
            series: (0..5).map(|k| Series { label: format!("w_c{}", k + 1), points: take(8 + k, j) }).collect(),
        })
        .collect();
    // The paper's Fig. 2(b) and the HJI residual exist only for joints running its law.
    if !weight_panels.is_empty() {
        fig("fig2b_critic_weights.png", "Fig. 2(b): critic NN weights", weight_panels, marks)?;
    }
    let hji: Vec<Series> =
        labelled(hji).into_iter().enumerate().filter(|(j, _)| paper[*j].hji_residual.is_some()).map(|(_, s)| s).collect();
    if !hji.is_empty() {
        fig(
            "hji_residual.png",
            "HJI residual (RMS over 0.1 s windows)",
            vec![Panel { title: "e_c of eq. (38)".into(), y_label: "RMS residual".into(), series: hji }],
            marks,
        )?;
    }
    let mut used_reference = None;
    if let Some(ref_dir) = reference_dir.filter(|_| compared) {
        fig(
            "deviation.png",
            &format!("deviation from the reference run ({})", ref_dir.display()),
            vec![Panel {
                title: "q - q_reference, every joint".into(),
                y_label: "deviation (rad)".into(),
                series: labelled(deviation),
            }],
            marks,
        )?;
        used_reference = Some(ref_dir);
    }
    Ok((figures, used_reference))
}

/// The run's plant spec (joint names, collisions, faults, period).
fn load_spec(run_dir: &Path) -> Result<plant_sim::runtime::PlantRunSpec, ReportError> {
    Ok(mrm_protocol::record::read_json(&mrm_protocol::layout::plant_spec(run_dir))?)
}

/// Computes the metrics of a run (against `RUN_DIR/collision_free/` when present) and writes
/// `metrics.md` and `metrics.json`, without figures. Returns the metrics
/// and the collision instant.
pub fn write_metrics(run_dir: &Path) -> Result<(Vec<JointMetrics>, Option<f64>), ReportError> {
    let spec = load_spec(run_dir)?;
    let (joints, log) = run_metrics(run_dir, &spec)?;
    if log.ticks == 0 {
        return Err(ReportError::EmptyLog { run_dir: run_dir.to_path_buf() });
    }
    let collision_s = first_collision_s(&spec);
    write_metrics_files(run_dir, &joints, collision_s)?;
    Ok((joints, collision_s))
}

/// The first collision's start, s.
fn first_collision_s(spec: &plant_sim::runtime::PlantRunSpec) -> Option<f64> {
    spec.plant.collisions.iter().map(|c| c.start_s).fold(None, |a: Option<f64>, b| Some(a.map_or(b, |a| a.min(b))))
}

/// `metrics.json`: what `mrm report` computed, the numbers of `metrics.md`.
#[derive(Debug, Serialize)]
struct MetricsFile<'a> {
    /// The first collision's start, s (none without collisions).
    collision_s: Option<f64>,
    /// Per joint, chain order.
    joints: &'a [JointMetrics],
}

/// Writes `metrics.md` and `metrics.json` (the run's own `summary.json` is left as the run wrote it).
fn write_metrics_files(run_dir: &Path, joints: &[JointMetrics], collision_s: Option<f64>) -> Result<(), ReportError> {
    let table = metrics_table(joints, collision_s);
    let metrics_path = run_dir.join("metrics.md");
    std::fs::write(&metrics_path, format!("# Metrics of {}\n\n{table}", run_dir.display()))
        .map_err(|source| ReportError::Write { path: metrics_path.clone(), source })?;
    let json_path = run_dir.join("metrics.json");
    let text = serde_json::to_string_pretty(&MetricsFile { collision_s, joints }).expect("metrics serialise");
    plant_sim::runtime::process::write_atomic(&json_path, text.as_bytes())
        .map_err(|source| ReportError::Write { path: json_path.clone(), source })?;
    Ok(())
}
