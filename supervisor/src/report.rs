//! `mrm report RUN_DIR [--against REF_DIR]`: figures and metrics of a run.
//!
//! Writes into RUN_DIR:
//! - `fig1a_position_error.png`, `fig1b_velocity_error.png` (the paper's Fig. 1, all joints),
//!   `fig2a_control_torque.png`, `fig2b_critic_weights.png` (Fig. 2), and `hji_residual.png`;
//!   collision instants marked, fault windows shaded;
//! - `deviation.png` when a reference run is available (`--against`, else `RUN_DIR/reference/`
//!   for runs with faults, else `RUN_DIR/collision_free/` for runs with collisions);
//! - `metrics.md`, and the same numbers in `summary.json` under `metrics`.
//!
//! Metrics per joint: peak |e| and |e_dot| after the (first) collision, the peak deviation from the
//! collision-free run and the time until it stays below 10 % of that peak, RMS e before and after
//! the collision, peak and RMS torque, the chattering index (total variation of the torque per
//! second), the critic weights at the end and their drift over the last 2 s, and the RMS of the
//! HJI residual over the first and the last second; the peak velocity deviation from the
//! collision-free run, when it first falls and when it stays below 10 % of its peak; the RMS of
//! each control term (u1, u2f, u2h, u3); the critic weight w_c1 at every tenth of the run.

use std::path::{Path, PathBuf};

use mrm_protocol::record::TickRecord;
use serde::Serialize;

use crate::plot::{self, Marks, Panel, Series};

/// Metrics of one joint.
#[derive(Debug, Clone, Serialize)]
pub struct JointMetrics {
    /// Joint name.
    pub name: String,
    /// Largest |e| after the collision, rad.
    pub peak_abs_e_after_collision_rad: Option<f64>,
    /// Largest |e_dot| after the collision, rad/s.
    pub peak_abs_e_dot_after_collision_rad_s: Option<f64>,
    /// Largest |q - q_collision_free| after the collision, rad.
    pub peak_collision_deviation_rad: Option<f64>,
    /// From the collision until the deviation stays below 10 % of its peak, s.
    pub deviation_settling_time_s: Option<f64>,
    /// Largest |qd - qd_collision_free| after the collision, rad/s.
    pub peak_velocity_deviation_rad_s: Option<f64>,
    /// From the collision until the velocity deviation stays below 10 % of its peak, s.
    pub velocity_deviation_settling_time_s: Option<f64>,
    /// From the collision until the velocity deviation first falls below 10 % of its peak, s.
    pub velocity_deviation_first_below_s: Option<f64>,
    /// RMS of u1 (eq. 18), u2f (eq. 23), u2h (eq. 29) and u3 (eq. 43) over the run, N m
    /// (motor side; ticks in fallback left out).
    pub rms_terms_nm: [f64; 4],
    /// The critic weight w_c1 at 10 %, 20 %, ..., 100 % of the run, with the times, s.
    pub critic_w1_history: Vec<(f64, f64)>,
    /// RMS e before the collision (whole run without one), rad.
    pub rms_e_before_rad: f64,
    /// RMS e after the collision, rad.
    pub rms_e_after_rad: Option<f64>,
    /// Largest |tau_applied|, N m (motor side).
    pub peak_torque_nm: f64,
    /// RMS tau_applied, N m.
    pub rms_torque_nm: f64,
    /// Total variation of the applied torque per second, N m/s.
    pub chattering_index_nm_per_s: f64,
    /// Critic weights at the last tick.
    pub critic_weights_end: [f64; 5],
    /// Largest change of a critic weight over the last 2 s.
    pub critic_weight_drift_last_2s: f64,
    /// RMS of the HJI residual over the first second.
    pub hji_rms_first_s: f64,
    /// RMS of the HJI residual over the last second.
    pub hji_rms_last_s: f64,
}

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
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v.filter(|x| x.is_finite()) {
        s += x * x;
        n += 1;
    }
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}

fn load_records(dir: &Path) -> Result<Vec<TickRecord>, ReportError> {
    Ok(crate::run::summary::read_run_log(dir).map(|(r, _)| r)?)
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

/// Per-joint metrics of `records`, with the collision at `tc` and a collision-free reference.
pub fn metrics(
    records: &[TickRecord],
    names: &[String],
    period: f64,
    tc: Option<f64>,
    collision_free: Option<&[TickRecord]>,
) -> Vec<JointMetrics> {
    let n = names.len();
    let k_c = tc.map(|t| (t / period).round() as usize).unwrap_or(records.len());
    let last = records.len().saturating_sub(1);
    let two_s = (2.0 / period).round() as usize;
    let one_s = (1.0 / period).round() as usize;
    (0..n)
        .map(|j| {
            let e = |k: usize| records[k].joints[j].q - records[k].joints[j].q_des;
            let ed = |k: usize| records[k].joints[j].qd - records[k].joints[j].qd_des;
            let after = k_c < records.len();
            let peak_after =
                |f: &dyn Fn(usize) -> f64| after.then(|| (k_c..records.len()).map(|k| f(k).abs()).fold(0.0, f64::max));
            let (dev_peak, settle) = match (collision_free, after) {
                (Some(r), true) => {
                    let end = records.len().min(r.len());
                    let dev: Vec<f64> = (k_c..end).map(|k| (records[k].joints[j].q - r[k].joints[j].q).abs()).collect();
                    let p = dev.iter().copied().fold(0.0, f64::max);
                    let thr = (0.1 * p).max(1e-12);
                    let settle = match dev.iter().rposition(|d| *d > thr) {
                        None => Some(0.0),
                        Some(i) if i + 1 < dev.len() => Some((i + 1) as f64 * period),
                        Some(_) => None,
                    };
                    (Some(p), settle)
                }
                _ => (None, None),
            };
            // Velocity deviation: peak, first time below 10 % of it, last time above.
            let (vdev_peak, vdev_first, vdev_settle) = match (collision_free, after) {
                (Some(r), true) => {
                    let end = records.len().min(r.len());
                    let dev: Vec<f64> = (k_c..end).map(|k| (records[k].joints[j].qd - r[k].joints[j].qd).abs()).collect();
                    let p = dev.iter().copied().fold(0.0, f64::max);
                    let thr = (0.1 * p).max(1e-12);
                    let peak_at = dev.iter().position(|d| *d == p).unwrap_or(0);
                    let first = dev[peak_at..].iter().position(|d| *d <= thr).map(|i| (peak_at + i) as f64 * period);
                    let settle = match dev.iter().rposition(|d| *d > thr) {
                        None => Some(0.0),
                        Some(i) if i + 1 < dev.len() => Some((i + 1) as f64 * period),
                        Some(_) => None,
                    };
                    (Some(p), first, settle)
                }
                _ => (None, None, None),
            };
            let term = |f: &dyn Fn(&mrm_protocol::record::JointRecord) -> f64| rms(records.iter().map(|r| f(&r.joints[j])));
            let rms_terms_nm = [term(&|r| r.u1), term(&|r| r.u2f), term(&|r| r.u2h), term(&|r| r.u3)];
            let critic_w1_history = (1..=10)
                .filter_map(|tenth| {
                    let k = (tenth * records.len() / 10).saturating_sub(1);
                    records.get(k).map(|r| (r.t, r.joints[j].critic_weights[0]))
                })
                .collect();
            let tau: Vec<f64> = records.iter().map(|r| r.joints[j].tau_applied).collect();
            let tv: f64 = tau.windows(2).map(|w| (w[1] - w[0]).abs()).sum();
            let duration = (records.len().max(2) - 1) as f64 * period;
            let w_end = records.last().map(|r| r.joints[j].critic_weights).unwrap_or([0.0; 5]);
            let w_back = records.get(last.saturating_sub(two_s)).map(|r| r.joints[j].critic_weights).unwrap_or(w_end);
            let drift = w_end.iter().zip(&w_back).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            JointMetrics {
                name: names[j].clone(),
                peak_abs_e_after_collision_rad: peak_after(&e),
                peak_abs_e_dot_after_collision_rad_s: peak_after(&ed),
                peak_collision_deviation_rad: dev_peak,
                deviation_settling_time_s: settle,
                peak_velocity_deviation_rad_s: vdev_peak,
                velocity_deviation_settling_time_s: vdev_settle,
                velocity_deviation_first_below_s: vdev_first,
                rms_terms_nm,
                critic_w1_history,
                rms_e_before_rad: rms((0..k_c.min(records.len())).map(e)),
                rms_e_after_rad: after.then(|| rms((k_c..records.len()).map(e))),
                peak_torque_nm: tau.iter().map(|t| t.abs()).fold(0.0, f64::max),
                rms_torque_nm: rms(tau.iter().copied()),
                chattering_index_nm_per_s: tv / duration.max(period),
                critic_weights_end: w_end,
                critic_weight_drift_last_2s: drift,
                hji_rms_first_s: rms(records.iter().take(one_s).map(|r| r.joints[j].hji_residual)),
                hji_rms_last_s: rms(records.iter().rev().take(one_s).map(|r| r.joints[j].hji_residual)),
            }
        })
        .collect()
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) => format!("{x:.digits$e}"),
        None => "-".into(),
    }
}

/// The metrics as a markdown table.
pub fn metrics_table(m: &[JointMetrics], collision_s: Option<f64>) -> String {
    let mut s = String::new();
    if let Some(t) = collision_s {
        s.push_str(&format!("Collision at t = {t} s.\n\n"));
    }
    s.push_str("| joint | peak abs e after (rad) | peak abs e_dot after (rad/s) | peak deviation from collision-free (rad) | deviation settles (<10 % of peak) after (s) | RMS e before (rad) | RMS e after (rad) | peak torque (N m) | RMS torque (N m) | chattering (N m/s) | critic weights at end | weight drift last 2 s | HJI RMS first 1 s | HJI RMS last 1 s |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for j in m {
        let w: Vec<String> = j.critic_weights_end.iter().map(|w| format!("{w:.3e}")).collect();
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.3e} | {} | {:.4} | {:.4} | {:.3} | [{}] | {:.2e} | {:.2e} | {:.2e} |\n",
            j.name,
            fmt_opt(j.peak_abs_e_after_collision_rad, 3),
            fmt_opt(j.peak_abs_e_dot_after_collision_rad_s, 3),
            fmt_opt(j.peak_collision_deviation_rad, 3),
            match (j.peak_collision_deviation_rad, j.deviation_settling_time_s) {
                (None, _) => "-".into(),
                (Some(_), Some(t)) => format!("{t:.3}"),
                (Some(_), None) => "not within the run".into(),
            },
            j.rms_e_before_rad,
            fmt_opt(j.rms_e_after_rad, 3),
            j.peak_torque_nm,
            j.rms_torque_nm,
            j.chattering_index_nm_per_s,
            w.join(", "),
            j.critic_weight_drift_last_2s,
            j.hji_rms_first_s,
            j.hji_rms_last_s
        ));
    }
    s.push_str("\n| joint | peak velocity deviation from collision-free (rad/s) | first below 10 % of peak after (s) | stays below 10 % after (s) | RMS u1 (N m) | RMS u2f (N m) | RMS u2h (N m) | RMS u3 (N m) |\n");
    s.push_str("|---|---|---|---|---|---|---|---|\n");
    for j in m {
        let t = |v: Option<f64>| match (j.peak_velocity_deviation_rad_s, v) {
            (None, _) => "-".to_string(),
            (Some(_), Some(t)) => format!("{t:.3}"),
            (Some(_), None) => "not within the run".to_string(),
        };
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.3e} | {:.3e} | {:.3e} | {:.3e} |\n",
            j.name,
            fmt_opt(j.peak_velocity_deviation_rad_s, 3),
            t(j.velocity_deviation_first_below_s),
            t(j.velocity_deviation_settling_time_s),
            j.rms_terms_nm[0],
            j.rms_terms_nm[1],
            j.rms_terms_nm[2],
            j.rms_terms_nm[3]
        ));
    }
    if let Some(first) = m.first().filter(|j| !j.critic_w1_history.is_empty()) {
        let times: Vec<String> = first.critic_w1_history.iter().map(|(t, _)| format!("t = {t:.1} s")).collect();
        s.push_str(&format!("\n| joint: critic weight w_c1 at | {} |\n|---|{}\n", times.join(" | "), "---|".repeat(times.len())));
        for j in m {
            let w: Vec<String> = j.critic_w1_history.iter().map(|(_, w)| format!("{w:.3e}")).collect();
            s.push_str(&format!("| {} | {} |\n", j.name, w.join(" | ")));
        }
    }
    s
}

/// Writes the figures, `metrics.md` and the `metrics` section of `summary.json` of a run.
pub fn report(run_dir: &Path, against: Option<&Path>) -> Result<ReportOutput, ReportError> {
    let spec = load_spec(run_dir)?;
    let records = load_records(run_dir)?;
    if records.is_empty() {
        return Err(ReportError::EmptyLog { run_dir: run_dir.to_path_buf() });
    }
    let names = spec.joint_names.clone();
    let period = spec.plant.control_period_s;
    let t: Vec<f64> = records.iter().map(|r| r.t).collect();
    let collision_s = first_collision_s(&spec);
    let mut marks = Marks::default();
    for c in &spec.plant.collisions {
        marks.lines.push((c.start_s, format!("collision {} N on {} (kappa {})", c.peak_n, c.link, c.measured_fraction)));
    }
    // A kill lasts until the agent is back (its joint_up event), the others their window.
    let events = crate::run::events::read(run_dir);
    for f in &spec.faults.faults {
        let end_tick = if f.kind == mrm_protocol::faults::FaultKind::Kill {
            crate::run::fault_metrics::plant_event(&events, crate::run::events::EventKind::JointUp, f.joint, f.start_tick)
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
    let series = |f: &dyn Fn(&mrm_protocol::record::JointRecord) -> f64| -> Vec<Series> {
        (0..names.len())
            .map(|j| Series {
                label: names[j].clone(),
                points: records.iter().zip(&t).map(|(r, x)| (*x, f(&r.joints[j]))).collect(),
            })
            .collect()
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
            series: series(&|r| r.q - r.q_des),
        }],
        &marks,
    )?;
    fig(
        "fig1b_velocity_error.png",
        "Fig. 1(b): velocity tracking error",
        vec![Panel {
            title: "e_dot = qd - qd_d, every joint".into(),
            y_label: "velocity error (rad/s)".into(),
            series: series(&|r| r.qd - r.qd_des),
        }],
        &marks,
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
            series: series(&|r| r.tau_applied),
        }],
        &torque_marks,
    )?;
    let term_panels: Vec<Panel> = (0..names.len())
        .map(|j| {
            let term = |label: &str, f: fn(&mrm_protocol::record::JointRecord) -> f64| Series {
                label: label.into(),
                points: records.iter().zip(&t).map(|(r, x)| (*x, f(&r.joints[j]))).collect(),
            };
            Panel {
                title: format!("controller terms of {} and the true friction (motor side)", names[j]),
                y_label: "torque (N m)".into(),
                series: vec![
                    term("u1 model compensation (eq. 18)", |r| r.u1),
                    term("u2f friction robust (eq. 23)", |r| r.u2f),
                    term("u2h coupling robust (eq. 29)", |r| r.u2h),
                    term("u3 ADP (eq. 43)", |r| r.u3),
                    term("true friction", |r| r.friction),
                ],
            }
        })
        .collect();
    fig("controller_terms.png", "Controller terms", term_panels, &marks)?;
    let weight_panels: Vec<Panel> = (0..names.len())
        .map(|j| Panel {
            title: format!("critic weights w_c of {}", names[j]),
            y_label: "weight".into(),
            series: (0..5)
                .map(|k| Series {
                    label: format!("w_c{}", k + 1),
                    points: records.iter().zip(&t).map(|(r, x)| (*x, r.joints[j].critic_weights[k])).collect(),
                })
                .collect(),
        })
        .collect();
    fig("fig2b_critic_weights.png", "Fig. 2(b): critic NN weights", weight_panels, &marks)?;
    let window = (0.1 / period).round().max(1.0) as usize;
    let hji: Vec<Series> = (0..names.len())
        .map(|j| Series {
            label: names[j].clone(),
            points: records.chunks(window).map(|c| (c[0].t, rms(c.iter().map(|r| r.joints[j].hji_residual)))).collect(),
        })
        .collect();
    fig(
        "hji_residual.png",
        "HJI residual (RMS over 0.1 s windows)",
        vec![Panel { title: "e_c of eq. (38)".into(), y_label: "RMS residual".into(), series: hji }],
        &marks,
    )?;

    // References: deviations (faults) and collision-free (collision metrics).
    let reference_dir = against.map(Path::to_path_buf).or_else(|| {
        [mrm_protocol::layout::reference_dir(run_dir), mrm_protocol::layout::collision_free_dir(run_dir)]
            .into_iter()
            .find(|d| mrm_protocol::layout::ticks_bin(d).exists())
    });
    let mut used_reference = None;
    if let Some(ref_dir) = &reference_dir {
        let reference = load_records(ref_dir)?;
        let end = reference.len().min(records.len());
        let dev: Vec<Series> = (0..names.len())
            .map(|j| Series {
                label: names[j].clone(),
                points: (0..end).map(|k| (records[k].t, records[k].joints[j].q - reference[k].joints[j].q)).collect(),
            })
            .collect();
        fig(
            "deviation.png",
            &format!("deviation from the reference run ({})", ref_dir.display()),
            vec![Panel { title: "q - q_reference, every joint".into(), y_label: "deviation (rad)".into(), series: dev }],
            &marks,
        )?;
        used_reference = Some(ref_dir.clone());
    }
    let (joints, _) = write_metrics_of(run_dir, &spec, &records)?;
    Ok(ReportOutput { figures, joints, collision_s, reference: used_reference })
}

fn load_spec(run_dir: &Path) -> Result<plant_sim::runtime::PlantRunSpec, ReportError> {
    Ok(mrm_protocol::record::read_json(&mrm_protocol::layout::plant_spec(run_dir))?)
}

/// Computes the metrics of a run (against `RUN_DIR/collision_free/` when present) and writes
/// `metrics.md` and the `metrics` section of `summary.json`, without figures. Returns the metrics
/// and the collision instant.
pub fn write_metrics(run_dir: &Path) -> Result<(Vec<JointMetrics>, Option<f64>), ReportError> {
    let spec = load_spec(run_dir)?;
    let records = load_records(run_dir)?;
    if records.is_empty() {
        return Err(ReportError::EmptyLog { run_dir: run_dir.to_path_buf() });
    }
    write_metrics_of(run_dir, &spec, &records)
}

/// The first collision's start, s.
fn first_collision_s(spec: &plant_sim::runtime::PlantRunSpec) -> Option<f64> {
    spec.plant.collisions.iter().map(|c| c.start_s).fold(None, |a: Option<f64>, b| Some(a.map_or(b, |a| a.min(b))))
}

/// [`write_metrics`] for a run whose spec and log are already loaded.
fn write_metrics_of(
    run_dir: &Path,
    spec: &plant_sim::runtime::PlantRunSpec,
    records: &[TickRecord],
) -> Result<(Vec<JointMetrics>, Option<f64>), ReportError> {
    let collision_s = first_collision_s(spec);
    let collision_free_dir = mrm_protocol::layout::collision_free_dir(run_dir);
    let collision_free = if mrm_protocol::layout::ticks_bin(&collision_free_dir).exists() {
        Some(load_records(&collision_free_dir)?)
    } else {
        None
    };
    let joints = metrics(records, &spec.joint_names, spec.plant.control_period_s, collision_s, collision_free.as_deref());
    let table = metrics_table(&joints, collision_s);
    let metrics_path = run_dir.join("metrics.md");
    std::fs::write(&metrics_path, format!("# Metrics of {}\n\n{table}", run_dir.display()))
        .map_err(|source| ReportError::Write { path: metrics_path.clone(), source })?;
    let summary_path = mrm_protocol::layout::summary(run_dir);
    if let Ok(text) = std::fs::read_to_string(&summary_path)
        && let Ok(mut v) = serde_json::from_str::<serde_json::Value>(&text)
    {
        v["metrics"] = serde_json::json!({ "collision_s": collision_s, "joints": joints });
        let _ = plant_sim::runtime::process::write_atomic(
            &summary_path,
            serde_json::to_string_pretty(&v).unwrap_or_default().as_bytes(),
        );
    }
    Ok((joints, collision_s))
}
