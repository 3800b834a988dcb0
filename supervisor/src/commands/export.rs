//! `mrm export RUN_DIR --format csv|mcap|urdf [--from S] [--to S] [--joints NAMES] [--tf-rate HZ]
//! [--out FILE]`: the lossless tick log (`ticks.bin`) in the formats other tools read, streamed
//! (memory does not grow with the run), optionally cut to a time window and a set of joints.
//!
//! - `csv`: the columns of `ticks.csv` (docs/outputs.md), one row per tick and joint. Default
//!   file: `RUN_DIR/ticks.csv` for the whole run, `RUN_DIR/export.csv` for a cut.
//! - `mcap`: an MCAP file (zstd-compressed chunks, written by the Foxglove SDK) that Foxglove,
//!   Lichtblick and PlotJuggler open, with the channels of [`crate::viewer`]: one per joint
//!   (`/joint/NAME`: every field of the joint's record, with `tick` and `t`), `/plant`, `/events`
//!   (JSON with a JSON Schema each; non-finite values are `null`), and the arm in 3D:
//!   `/robot_description`, `/tf` and `/scene` every `--tf-rate` (default 100 Hz), `/log`. The
//!   URDF is attached as `robot.urdf` too. Log times are simulated time (ns from the start of the
//!   run; an event without a tick gets the time of the last tick logged before it). `--joints`
//!   selects the joint channels; `/tf` always has the whole arm. Default file: `RUN_DIR/ticks.mcap`.
//! - `urdf`: the robot description alone (`RUN_DIR/robot.urdf`), for a viewer's URDF layer.
//!
//! A log cut short (a killed plant, a full disk) is exported up to its last complete frame, and
//! the command says where it ends.

use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use mrm_protocol::record::{LogReader, RecordFileError, TickRecord};

/// Output formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// `ticks.csv` columns.
    Csv,
    /// MCAP for Foxglove: the run's records as JSON with JSON Schemas, the arm in 3D.
    Mcap,
    /// The robot description the MCAP carries (a URDF written from the run's model).
    Urdf,
}

/// What to export.
#[derive(Debug, Clone)]
pub struct ExportRequest {
    /// The run directory.
    pub run_dir: PathBuf,
    /// The format.
    pub format: ExportFormat,
    /// First simulated time kept, s.
    pub from_s: Option<f64>,
    /// Last simulated time kept, s (inclusive).
    pub to_s: Option<f64>,
    /// Joints kept, by name (all when empty).
    pub joints: Vec<String>,
    /// Output file (default: in the run directory, see the module docs).
    pub out: Option<PathBuf>,
    /// Rate of the 3D channels (`/tf`, `/scene`) of an MCAP export, Hz (`--tf-rate`).
    pub tf_rate_hz: f64,
}

/// What an export wrote.
#[derive(Debug, Clone)]
pub struct ExportOutput {
    /// The file written.
    pub path: PathBuf,
    /// Ticks written.
    pub ticks: u64,
    /// Ticks in the log.
    pub log_ticks: u64,
    /// Simulated time of the last complete record in the log, s.
    pub log_last_t_s: f64,
    /// Why the log ends early, when it does (an incomplete frame, an unfinished compressed
    /// stream).
    pub log_end_note: Option<&'static str>,
}

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The run's spec or log could not be read.
    #[error(transparent)]
    Record(#[from] RecordFileError),
    /// `--joints` names a joint the run does not have.
    #[error("--joints: the run has no joint named {name:?} (its joints: {known})")]
    UnknownJoint {
        /// The name given.
        name: String,
        /// The run's joints.
        known: String,
    },
    /// `--from` is after `--to`.
    #[error("--from {from_s} s is after --to {to_s} s")]
    EmptyWindow {
        /// --from.
        from_s: f64,
        /// --to.
        to_s: f64,
    },
    /// The output could not be written (nothing is left behind: the file appears only once
    /// complete).
    #[error("{}: {message}", path.display())]
    Write {
        /// The output file.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

/// Exports a run (see the module docs).
pub fn export(req: &ExportRequest) -> Result<ExportOutput, ExportError> {
    let spec: plant_sim::runtime::PlantRunSpec =
        mrm_protocol::record::read_json(&mrm_protocol::layout::plant_spec(&req.run_dir))?;
    let names = spec.joint_names.clone();
    let joints: Vec<usize> = if req.joints.is_empty() {
        (0..names.len()).collect()
    } else {
        req.joints
            .iter()
            .map(|n| {
                names
                    .iter()
                    .position(|x| x == n)
                    .ok_or_else(|| ExportError::UnknownJoint { name: n.clone(), known: names.join(", ") })
            })
            .collect::<Result<_, _>>()?
    };
    if let (Some(from_s), Some(to_s)) = (req.from_s, req.to_s)
        && from_s > to_s
    {
        return Err(ExportError::EmptyWindow { from_s, to_s });
    }
    let cut = req.from_s.is_some() || req.to_s.is_some() || !req.joints.is_empty();
    let path = req.out.clone().unwrap_or_else(|| match req.format {
        ExportFormat::Csv if cut => req.run_dir.join("export.csv"),
        ExportFormat::Csv => mrm_protocol::layout::ticks_csv(&req.run_dir),
        ExportFormat::Mcap => req.run_dir.join("ticks.mcap"),
        ExportFormat::Urdf => req.run_dir.join("robot.urdf"),
    });
    if req.format == ExportFormat::Urdf {
        let urdf = crate::viewer::robot_description::urdf_of(&spec.plant.model);
        plant_sim::runtime::process::write_atomic(&path, urdf.as_bytes())
            .map_err(|e| ExportError::Write { path: path.clone(), message: e.to_string() })?;
        return Ok(ExportOutput { path, ticks: 0, log_ticks: 0, log_last_t_s: 0.0, log_end_note: None });
    }
    let bin = mrm_protocol::layout::ticks_log(&req.run_dir);
    let mut reader = LogReader::open(&bin).map_err(|e| RecordFileError::at(&bin, e))?;
    let tmp = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("out")));
    let window = Window { from_s: req.from_s.unwrap_or(f64::NEG_INFINITY), to_s: req.to_s.unwrap_or(f64::INFINITY) };
    let result = match req.format {
        ExportFormat::Csv => write_csv(&mut reader, &tmp, &joints, window),
        ExportFormat::Urdf => unreachable!("written above"),
        ExportFormat::Mcap => write_mcap(
            &mut reader,
            &tmp,
            &spec,
            &req.run_dir,
            &joints,
            window,
            crate::viewer::channels::decimation(req.tf_rate_hz, spec.plant.control_period_s),
        ),
    };
    let (ticks, log_ticks, last_t) = match result {
        Ok(counts) => counts,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(match e {
                Failure::Log(e) => ExportError::Record(RecordFileError::at(&bin, e)),
                Failure::Write(message) => ExportError::Write { path, message },
            });
        }
    };
    std::fs::rename(&tmp, &path).map_err(|e| ExportError::Write { path: path.clone(), message: e.to_string() })?;
    Ok(ExportOutput { path, ticks, log_ticks, log_last_t_s: last_t, log_end_note: reader.end_note() })
}

#[derive(Clone, Copy)]
struct Window {
    from_s: f64,
    to_s: f64,
}

impl Window {
    fn holds(&self, t: f64) -> bool {
        t >= self.from_s && t <= self.to_s
    }
}

enum Failure {
    Log(mrm_protocol::record::LogReadError),
    Write(String),
}

fn write_err(e: impl std::fmt::Display) -> Failure {
    Failure::Write(e.to_string())
}

/// Reads the log through `each` (which sees the records in the window); returns the ticks
/// written, the ticks of the log and the last record's time.
fn drive(
    reader: &mut LogReader,
    window: Window,
    mut each: impl FnMut(&TickRecord) -> Result<(), Failure>,
) -> Result<(u64, u64, f64), Failure> {
    let (mut written, mut total, mut last_t) = (0, 0, 0.0);
    for rec in reader.by_ref() {
        let rec = rec.map_err(Failure::Log)?;
        total += 1;
        last_t = rec.t;
        if window.holds(rec.t) {
            each(&rec)?;
            written += 1;
        }
    }
    Ok((written, total, last_t))
}

fn write_csv(reader: &mut LogReader, tmp: &Path, joints: &[usize], window: Window) -> Result<(u64, u64, f64), Failure> {
    let schema = reader.schema().clone();
    let mut w = csv::WriterBuilder::new().buffer_capacity(1 << 20).from_path(tmp).map_err(write_err)?;
    w.write_record(schema.csv_header()).map_err(write_err)?;
    let mut field = String::with_capacity(32);
    let counts = drive(reader, window, |rec| {
        for &j in joints {
            if let Some(r) = rec.joints.get(j) {
                mrm_protocol::record::csv_row(&mut w, &mut field, &schema, rec.tick, rec.t, j, r).map_err(write_err)?;
            }
        }
        Ok(())
    })?;
    w.flush().map_err(write_err)?;
    Ok(counts)
}

/// The MCAP export: the viewer's channels (crate::viewer) on a context whose one sink is the
/// file; the joint channels and `/plant` at every tick, `/tf` and `/scene` every `tf_stride`
/// ticks, the events on the simulated time axis (crate::viewer::timeline).
fn write_mcap(
    reader: &mut LogReader,
    tmp: &Path,
    spec: &plant_sim::runtime::PlantRunSpec,
    run_dir: &Path,
    joints: &[usize],
    window: Window,
    tf_stride: u64,
) -> Result<(u64, u64, f64), Failure> {
    use crate::viewer::channels::ViewerChannels;
    let ctx = foxglove::Context::new();
    let file = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(tmp).map_err(write_err)?);
    let options = foxglove::McapWriteOptions::new().compression(Some(foxglove::McapCompression::Zstd)).profile("");
    let mcap = foxglove::McapWriter::with_options(options).context(&ctx).create(file).map_err(write_err)?;
    let mut meta = BTreeMap::new();
    meta.insert("run_dir".to_string(), run_dir.display().to_string());
    mcap.write_metadata("mrm", meta).map_err(write_err)?;
    let mut channels = ViewerChannels::new(&ctx, &spec.plant, &spec.joint_names, reader.schema(), joints).map_err(write_err)?;
    mcap.attach(&foxglove::McapAttachment {
        log_time: 0,
        create_time: 0,
        name: "robot.urdf".into(),
        media_type: "application/xml".into(),
        data: std::borrow::Cow::Borrowed(channels.urdf().as_bytes()),
    })
    .map_err(write_err)?;
    let mut described = false;
    let counts = drive(reader, window, |rec| {
        let time = (rec.t * 1e9).round().max(0.0) as u64;
        if !described {
            channels.publish_description(time);
            described = true;
        }
        channels.publish_joints(rec, time);
        if rec.tick.is_multiple_of(tf_stride) {
            channels.publish_arm(rec, time);
        }
        Ok(())
    })?;
    // The events, at the simulated time of their tick (crate::viewer::timeline).
    let period = spec.plant.control_period_s;
    if let Ok(file) = std::fs::File::open(mrm_protocol::layout::events(run_dir)) {
        let mut events = Vec::new();
        for line in std::io::BufReader::new(file).lines() {
            let line = line.map_err(write_err)?;
            if let Ok(event) = serde_json::from_str::<mrm_protocol::events::EventRecord>(&line) {
                events.push((event, line));
            }
        }
        let (records, lines): (Vec<_>, Vec<_>) = events.into_iter().unzip();
        let end_ns = (counts.2 * 1e9).round().max(0.0) as u64;
        let times = crate::viewer::timeline::event_times(&records, period, end_ns);
        for ((event, line), time) in records.iter().zip(&lines).zip(times) {
            if window.holds(time as f64 / 1e9) {
                channels.publish_event(event, line, time);
            }
        }
    }
    drop(channels);
    let mut file = mcap.close().map_err(write_err)?;
    file.flush().map_err(write_err)?;
    Ok(counts)
}
