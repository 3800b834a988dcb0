//! `mrm export RUN_DIR --format csv|mcap [--from S] [--to S] [--joints NAMES] [--out FILE]`:
//! the lossless tick log (`ticks.bin`) in the formats other tools read, streamed (memory does not
//! grow with the run), optionally cut to a time window and a set of joints.
//!
//! - `csv`: the columns of `ticks.csv` (docs/outputs.md), one row per tick and joint. Default
//!   file: `RUN_DIR/ticks.csv` for the whole run, `RUN_DIR/export.csv` for a cut.
//! - `mcap`: an MCAP file (zstd-compressed chunks) that Foxglove and PlotJuggler open, with one
//!   channel per joint (`/joint/NAME`: every field of the joint's record, with `tick` and `t`),
//!   one for the plant (`/plant`: `q`, `qd`, `tau_applied`, `tau_s`, `contact_torque` and
//!   `status` of every joint as arrays, chain order) and one for the run's events (`/events`:
//!   the lines of `events.jsonl`). Messages are JSON with a JSON Schema per channel; their log
//!   time is the simulated time (ns from the start of the run; an event without a tick gets the
//!   time of the last tick logged before it). Non-finite values (a NaN torque when no command
//!   came) are `null`. Default file: `RUN_DIR/ticks.mcap`.
//!
//! A log cut short (a killed plant, a full disk) is exported up to its last complete frame, and
//! the command says where it ends.

use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use mrm_protocol::record::schema::COMMON_COLUMNS;
use mrm_protocol::record::{JointRecord, LogReader, RecordFileError, TickRecord};
use serde::Serialize;

/// Output formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// `ticks.csv` columns.
    Csv,
    /// MCAP with JSON messages and JSON Schemas.
    Mcap,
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
    });
    let bin = mrm_protocol::layout::ticks_log(&req.run_dir);
    let mut reader = LogReader::open(&bin).map_err(|e| RecordFileError::at(&bin, e))?;
    let tmp = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("out")));
    let window = Window { from_s: req.from_s.unwrap_or(f64::NEG_INFINITY), to_s: req.to_s.unwrap_or(f64::INFINITY) };
    let result = match req.format {
        ExportFormat::Csv => write_csv(&mut reader, &tmp, &joints, window),
        ExportFormat::Mcap => write_mcap(&mut reader, &tmp, &req.run_dir, &names, &joints, window, spec.plant.control_period_s),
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

/// A joint channel's message: tick, time, the record's common fields, its terms by name, its
/// status.
struct JointMessage<'a> {
    tick: u64,
    t: f64,
    terms: &'a [String],
    record: &'a JointRecord,
}

impl Serialize for JointMessage<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(3 + COMMON_COLUMNS.len() + self.terms.len()))?;
        m.serialize_entry("tick", &self.tick)?;
        m.serialize_entry("t", &self.t)?;
        for (name, v) in COMMON_COLUMNS.iter().zip(self.record.common()) {
            m.serialize_entry(name, &v)?;
        }
        for (name, v) in self.terms.iter().zip(self.record.terms.as_slice()) {
            m.serialize_entry(name, v)?;
        }
        m.serialize_entry("status", &self.record.status)?;
        m.end()
    }
}

/// The plant channel's message: the chain's state, arrays in chain order.
#[derive(Serialize)]
struct PlantMessage<'a> {
    tick: u64,
    t: f64,
    joints: &'a [String],
    q: Vec<f64>,
    qd: Vec<f64>,
    tau_applied: Vec<f64>,
    tau_s: Vec<f64>,
    contact_torque: Vec<f64>,
    status: Vec<u32>,
}

/// JSON Schema of a message whose JSON is `example`: numbers may be null (non-finite values).
fn schema_of(title: &str, example: &serde_json::Value) -> serde_json::Value {
    fn of(v: &serde_json::Value) -> serde_json::Value {
        match v {
            serde_json::Value::Number(n) if n.is_f64() => serde_json::json!({ "type": ["number", "null"] }),
            serde_json::Value::Number(_) => serde_json::json!({ "type": "integer" }),
            serde_json::Value::String(_) => serde_json::json!({ "type": "string" }),
            serde_json::Value::Bool(_) => serde_json::json!({ "type": "boolean" }),
            serde_json::Value::Array(a) => {
                let items = a.first().map(of).unwrap_or(serde_json::json!({}));
                serde_json::json!({ "type": "array", "items": items })
            }
            serde_json::Value::Object(m) => {
                let props: serde_json::Map<String, serde_json::Value> = m.iter().map(|(k, v)| (k.clone(), of(v))).collect();
                serde_json::json!({ "type": "object", "properties": props })
            }
            serde_json::Value::Null => serde_json::json!({}),
        }
    }
    let mut s = of(example);
    s["title"] = serde_json::Value::String(title.into());
    s["$schema"] = serde_json::Value::String("https://json-schema.org/draft/2020-12/schema".into());
    s
}

/// The `/events` channel: one line of events.jsonl per message.
fn add_event_channel<W: std::io::Write + std::io::Seek>(out: &mut mcap::Writer<W>) -> Result<u16, Failure> {
    let event_schema = serde_json::json!({
        "title": "mrm.Event",
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "type": "object",
        "description": "One line of events.jsonl (docs/outputs.md)",
    });
    let event_schema_id = out.add_schema("mrm.Event", "jsonschema", event_schema.to_string().as_bytes()).map_err(write_err)?;
    out.add_channel(event_schema_id, "/events", "json", &BTreeMap::new()).map_err(write_err)
}

fn write_mcap(
    reader: &mut LogReader,
    tmp: &Path,
    run_dir: &Path,
    names: &[String],
    joints: &[usize],
    window: Window,
    period: f64,
) -> Result<(u64, u64, f64), Failure> {
    let file = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(tmp).map_err(write_err)?);
    let mut out =
        mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)).profile("").create(file).map_err(write_err)?;
    let mut meta = BTreeMap::new();
    meta.insert("run_dir".to_string(), run_dir.display().to_string());
    out.write_metadata(&mcap::records::Metadata { name: "mrm".into(), metadata: meta }).map_err(write_err)?;
    let schema = reader.schema().clone();
    let no_meta = BTreeMap::new();
    let mut joint_channels = Vec::new();
    for &j in joints {
        // Each joint's own schema: its controller's terms.
        let terms = &schema.terms[j];
        let example =
            JointRecord { status: 1, terms: mrm_protocol::record::TermValues::zeros(terms.len()), ..Default::default() };
        let joint_schema = schema_of(
            "mrm.JointRecord",
            &serde_json::to_value(JointMessage { tick: 0, t: 0.5, terms, record: &example }).map_err(write_err)?,
        );
        let schema_id =
            out.add_schema("mrm.JointRecord", "jsonschema", joint_schema.to_string().as_bytes()).map_err(write_err)?;
        let topic = format!("/joint/{}", names[j]);
        joint_channels.push((j, out.add_channel(schema_id, &topic, "json", &no_meta).map_err(write_err)?));
    }
    let plant_example = PlantMessage {
        tick: 0,
        t: 0.5,
        joints: names,
        q: vec![0.5],
        qd: vec![0.5],
        tau_applied: vec![0.5],
        tau_s: vec![0.5],
        contact_torque: vec![0.5],
        status: vec![1],
    };
    let plant_schema = schema_of("mrm.PlantState", &serde_json::to_value(&plant_example).map_err(write_err)?);
    let plant_schema_id =
        out.add_schema("mrm.PlantState", "jsonschema", plant_schema.to_string().as_bytes()).map_err(write_err)?;
    let plant_channel = out.add_channel(plant_schema_id, "/plant", "json", &no_meta).map_err(write_err)?;
    let event_channel = add_event_channel(&mut out)?;

    let mut buf = Vec::with_capacity(4096);
    let mut sequence = 0u32;
    let counts = drive(reader, window, |rec| {
        let time = (rec.t * 1e9).round().max(0.0) as u64;
        let mut write = |channel_id: u16, buf: &[u8], out: &mut mcap::Writer<_>| {
            sequence = sequence.wrapping_add(1);
            out.write_to_known_channel(
                &mcap::records::MessageHeader { channel_id, sequence, log_time: time, publish_time: time },
                buf,
            )
            .map_err(write_err)
        };
        for &(j, channel) in &joint_channels {
            let Some(record) = rec.joints.get(j) else { continue };
            buf.clear();
            let terms = &schema.terms[j];
            serde_json::to_writer(&mut buf, &JointMessage { tick: rec.tick, t: rec.t, terms, record }).map_err(write_err)?;
            write(channel, &buf, &mut out)?;
        }
        let pick = |f: fn(&JointRecord) -> f64| rec.joints.iter().map(f).collect::<Vec<f64>>();
        let plant = PlantMessage {
            tick: rec.tick,
            t: rec.t,
            joints: names,
            q: pick(|r| r.q),
            qd: pick(|r| r.qd),
            tau_applied: pick(|r| r.tau_applied),
            tau_s: pick(|r| r.tau_s),
            contact_torque: pick(|r| r.contact_torque),
            status: rec.joints.iter().map(|r| r.status).collect(),
        };
        buf.clear();
        serde_json::to_writer(&mut buf, &plant).map_err(write_err)?;
        write(plant_channel, &buf, &mut out)
    })?;
    // The events, at the simulated time of their tick.
    if let Ok(file) = std::fs::File::open(mrm_protocol::layout::events(run_dir)) {
        let mut last_time = 0u64;
        for line in std::io::BufReader::new(file).lines() {
            let line = line.map_err(write_err)?;
            let Ok(event) = serde_json::from_str::<mrm_protocol::events::EventRecord>(&line) else { continue };
            if let Some(tick) = event.tick {
                last_time = (tick as f64 * period * 1e9).round() as u64;
            }
            let t = last_time as f64 / 1e9;
            if !window.holds(t) {
                continue;
            }
            sequence = sequence.wrapping_add(1);
            out.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: event_channel,
                    sequence,
                    log_time: last_time,
                    publish_time: last_time,
                },
                line.as_bytes(),
            )
            .map_err(write_err)?;
        }
    }
    out.finish().map_err(write_err)?;
    let mut file = out.into_inner();
    file.flush().map_err(write_err)?;
    Ok(counts)
}
