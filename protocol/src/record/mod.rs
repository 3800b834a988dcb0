//! The per-tick run log: simulated quantities only (no wall-clock values), so that two runs can
//! be compared byte for byte.
//!
//! `ticks.bin` is a header line `MRMLOG v1 <json>\n` followed by length-framed records: a
//! little-endian `u32` byte count, then the [`TickRecord`]: tick (`u64`), time (`f64`), joint
//! count (`u64`), and per joint its 12 common `f64`, its declared terms (`f64` each, as many as
//! the header names for it) and its status (`u32`), all little-endian
//! ([`TickRecord::encode_into`]). A record is complete or absent: a reader stops at
//! a truncated last frame, so a crash never corrupts what was written before it. Every record of
//! a run has the same size, so `numpy.fromfile` with the dtype of `docs/protocol.md` reads it too.
//!
//! With `[record] compression = "zstd"` the same bytes are one zstd stream, `ticks.bin.zst`
//! ([`LogWriter`]); [`LogReader`] reads both, and [`crate::layout::ticks_log`] finds a run's.

use serde::{Deserialize, Serialize};

mod reader;
pub mod schema;
mod writer;

pub use reader::{LogReader, PairedLog, ZSTD_MAGIC};
pub use schema::{
    RecordSchema, TermDeclaration, TermDeclarationError, TermValues, V1_TERMS, check_declarations, joint_record_bytes,
};
pub use writer::{Compression, CsvMode, FLUSH_EVERY_TICKS, LogWriter, RecordConfig};

/// `JointRecord::status` bits.
pub mod status {
    /// The command for this tick arrived in time and was applied.
    pub const COMMAND_APPLIED: u32 = 1;
    /// The plant held the last good command (missing or rejected command).
    pub const FALLBACK_HOLD: u32 = 2;
    /// The plant applied the safe action (brake or zero torque).
    pub const FALLBACK_SAFE: u32 = 4;
    /// The applied torque was saturated at the motor limit.
    pub const SATURATED: u32 = 8;
    /// A command for this tick was rejected.
    pub const REJECTED: u32 = 16;
    /// The joint's agent is down.
    pub const AGENT_DOWN: u32 = 32;
}

/// One joint at one tick k: the state at `t_k`, what the agent was sent and answered, the true
/// dynamics at `t_k` under the torque applied over `[t_k, t_k+1)`, and the values of the terms
/// its controller declares ([`schema`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointRecord {
    /// True position, rad.
    pub q: f64,
    /// True velocity, rad/s.
    pub qd: f64,
    /// True acceleration under the applied torque, rad/s^2.
    pub qdd: f64,
    /// Reference position, rad.
    pub q_des: f64,
    /// Reference velocity, rad/s.
    pub qd_des: f64,
    /// Torque the agent commanded for this tick (NaN when none arrived), N m motor side.
    pub tau_cmd: f64,
    /// Torque applied over the tick (after fallback and saturation), N m motor side.
    pub tau_applied: f64,
    /// Torque-sensor reading sent to the agent at this tick, N m link side.
    pub tau_s: f64,
    /// True transmitted torque at `t_k` under the applied torque, N m link side.
    pub tau_s_true: f64,
    /// True friction torque, N m motor side.
    pub friction: f64,
    /// Joint torque of contact forces `J^T F`, N m link side.
    pub contact_torque: f64,
    /// Encoder reading sent to the agent, rad.
    pub encoder: f64,
    /// The controller's declared terms (instantaneous ones NaN in fallback, held ones the last
    /// applied command's).
    pub terms: TermValues,
    /// Bit set of [`status`].
    pub status: u32,
}

impl JointRecord {
    /// The common fields in record order ([`schema::COMMON_COLUMNS`]).
    pub fn common(&self) -> [f64; 12] {
        [
            self.q,
            self.qd,
            self.qdd,
            self.q_des,
            self.qd_des,
            self.tau_cmd,
            self.tau_applied,
            self.tau_s,
            self.tau_s_true,
            self.friction,
            self.contact_torque,
            self.encoder,
        ]
    }

    /// Sets the common fields from their record order.
    pub fn set_common(&mut self, c: [f64; 12]) {
        [
            self.q,
            self.qd,
            self.qdd,
            self.q_des,
            self.qd_des,
            self.tau_cmd,
            self.tau_applied,
            self.tau_s,
            self.tau_s_true,
            self.friction,
            self.contact_torque,
            self.encoder,
        ] = c;
    }
}

/// One tick of the run.
#[derive(Debug, Clone, PartialEq)]
pub struct TickRecord {
    /// Tick index.
    pub tick: u64,
    /// Simulated time, s.
    pub t: f64,
    /// Per joint, chain order.
    pub joints: Vec<JointRecord>,
}

/// Writes one `ticks.csv` row through `w` (`field` is a scratch buffer): the common fields, the
/// schema's term columns (empty where the joint has no such term), the status. Floats use
/// Rust's shortest round-trip formatting: the CSV is lossless. The csv writer quotes a joint
/// name that needs it (a comma or a quote in a URDF joint name).
pub fn csv_row<W: std::io::Write>(
    w: &mut csv::Writer<W>,
    field: &mut String,
    schema: &RecordSchema,
    tick: u64,
    t: f64,
    joint: usize,
    r: &JointRecord,
) -> csv::Result<()> {
    use std::fmt::Write;
    let mut put = |w: &mut csv::Writer<W>, v: &dyn std::fmt::Display| {
        field.clear();
        let _ = write!(field, "{v}");
        w.write_field(field.as_bytes())
    };
    put(w, &tick)?;
    put(w, &t)?;
    put(w, &joint)?;
    w.write_field(schema.joints.get(joint).map(String::as_str).unwrap_or(""))?;
    for v in r.common() {
        put(w, &v)?;
    }
    for k in schema.column_terms(joint) {
        match k {
            Some(k) => put(w, &r.terms.get(*k))?,
            None => w.write_field(b"")?,
        }
    }
    put(w, &r.status)?;
    w.write_record(None::<&[u8]>)
}

/// The JSON header of `ticks.bin`: joint names and each joint's term names. It holds nothing
/// run-specific (no run id, no time), so the logs of two runs of the same configuration are
/// comparable byte for byte.
pub fn log_header(joint_names: &[String], terms: &[Vec<String>], control_period_s: f64) -> String {
    let header = LogHeader { record: LOG_RECORD.into(), control_period_s, joints: joint_names.to_vec(), terms: terms.to_vec() };
    serde_json::to_string(&header).expect("a log header serialises")
}

/// The record type a log holds: v2 names each joint's terms in the header; a v1 log (no
/// `terms`) holds the paper's law's terms ([`schema::V1_TERMS`]) for every joint.
pub const LOG_RECORD: &str = "TickRecord v2";

/// The JSON header of `ticks.bin` (see [`log_header`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogHeader {
    /// The record type and version ([`LOG_RECORD`]).
    pub record: String,
    /// The control period, s.
    pub control_period_s: f64,
    /// The joint names, chain order (the order of [`TickRecord::joints`]).
    pub joints: Vec<String>,
    /// Per joint, the names of its controller's terms in record order (absent in a v1 log).
    #[serde(default)]
    pub terms: Vec<Vec<String>>,
}

impl LogHeader {
    /// Parses the JSON header [`read_log`] returns. A v1 header gets the paper's terms for
    /// every joint.
    pub fn parse(json: &str) -> Result<LogHeader, LogReadError> {
        let mut h: LogHeader = serde_json::from_str(json).map_err(|_| LogReadError::BadHeader)?;
        if h.terms.is_empty() && h.record == "TickRecord v1" {
            h.terms = vec![V1_TERMS.iter().map(|s| s.to_string()).collect(); h.joints.len()];
        }
        if h.terms.len() != h.joints.len() {
            return Err(LogReadError::BadHeader);
        }
        Ok(h)
    }

    /// The length of every frame of the log: tick, time and joint count (8 bytes each), then
    /// each joint's record ([`schema::joint_record_bytes`]).
    pub fn frame_bytes(&self) -> usize {
        24 + self.terms.iter().map(|t| joint_record_bytes(t.len())).sum::<usize>()
    }

    /// The schema of the log's records.
    pub fn schema(&self) -> RecordSchema {
        RecordSchema::new(self.joints.clone(), self.terms.clone())
    }
}

/// Writes `ticks.csv` (header and one row per tick and joint) from the records of a log,
/// atomically (a temporary file renamed into place).
pub fn write_csv(path: &std::path::Path, records: &[TickRecord], schema: &RecordSchema) -> std::io::Result<()> {
    let tmp = path.with_extension("csv.tmp");
    {
        let mut w = csv::WriterBuilder::new().buffer_capacity(1 << 20).from_path(&tmp)?;
        w.write_record(schema.csv_header())?;
        let mut field = String::with_capacity(32);
        for rec in records {
            for (j, r) in rec.joints.iter().enumerate() {
                csv_row(&mut w, &mut field, schema, rec.tick, rec.t, j, r)?;
            }
        }
        w.flush()?;
    }
    std::fs::rename(&tmp, path)
}

/// Errors reading a log.
#[derive(Debug, thiserror::Error)]
pub enum LogReadError {
    /// I/O.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The header is not `MRMLOG v1 ...`.
    #[error("not an mrm tick log (bad header)")]
    BadHeader,
    /// A frame announces another length than the header's record size: the log is corrupt
    /// there (the reader stops; nothing of that length is allocated).
    #[error("record {index}: frame of {length} bytes where every record has {expected}: the log is corrupt from here")]
    BadLength {
        /// Record index.
        index: usize,
        /// The length the frame announces.
        length: usize,
        /// The record size of this log.
        expected: usize,
    },
    /// A complete frame failed to decode.
    #[error("record {index}: {message}")]
    BadRecord {
        /// Record index.
        index: usize,
        /// Decoder message.
        message: String,
    },
}

/// A run-directory file that could not be read: which file, and why.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct RecordFileError {
    /// The file.
    pub path: std::path::PathBuf,
    /// Why it could not be read.
    #[source]
    pub problem: RecordFileProblem,
}

/// See [`RecordFileError`].
#[derive(Debug, thiserror::Error)]
pub enum RecordFileProblem {
    /// The file could not be read (absent, no permission).
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// A JSON record (`summary.json`, `plant_summary.json`) does not parse as its type.
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    /// `ticks.bin` is not a tick log.
    #[error("{0}")]
    Log(#[from] LogReadError),
}

impl RecordFileError {
    /// The error `problem` about the file `path`.
    pub fn at(path: &std::path::Path, problem: impl Into<RecordFileProblem>) -> RecordFileError {
        RecordFileError { path: path.to_path_buf(), problem: problem.into() }
    }
}

/// Reads a JSON record of a run directory as `T`.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T, RecordFileError> {
    let text = std::fs::read_to_string(path).map_err(|e| RecordFileError::at(path, e))?;
    serde_json::from_str(&text).map_err(|e| RecordFileError::at(path, e))
}

/// Writes `ticks.csv` from a `ticks.bin`, one record at a time (bounded memory), atomically.
/// Returns the number of records.
pub fn write_csv_from_log(bin: &std::path::Path, csv_path: &std::path::Path) -> Result<u64, RecordFileError> {
    let reader = LogReader::open(bin).map_err(|e| RecordFileError::at(bin, e))?;
    write_csv_from_reader(reader, bin, csv_path)
}

/// [`write_csv_from_log`] from a reader of the log `bin` (a following one writes the CSV while
/// the run goes on): the CSV appears, renamed into place, once the reader has ended; on an error
/// no partial file is left.
pub fn write_csv_from_reader(
    reader: LogReader,
    bin: &std::path::Path,
    csv_path: &std::path::Path,
) -> Result<u64, RecordFileError> {
    let tmp = csv_path.with_extension("csv.tmp");
    let written = write_csv_stream(reader, bin, csv_path, &tmp);
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

fn write_csv_stream(
    mut reader: LogReader,
    bin: &std::path::Path,
    csv_path: &std::path::Path,
    tmp: &std::path::Path,
) -> Result<u64, RecordFileError> {
    let io = |e: std::io::Error| RecordFileError::at(csv_path, e);
    let schema = reader.schema().clone();
    let mut count = 0;
    {
        let mut w = csv::WriterBuilder::new().buffer_capacity(1 << 20).from_path(tmp).map_err(|e| io(e.into()))?;
        w.write_record(schema.csv_header()).map_err(|e| io(e.into()))?;
        let mut field = String::with_capacity(32);
        for rec in reader.by_ref() {
            let rec = rec.map_err(|e| RecordFileError::at(bin, e))?;
            for (j, r) in rec.joints.iter().enumerate() {
                csv_row(&mut w, &mut field, &schema, rec.tick, rec.t, j, r).map_err(|e| io(e.into()))?;
            }
            count += 1;
        }
        w.flush().map_err(io)?;
    }
    std::fs::rename(tmp, csv_path).map_err(io)?;
    Ok(count)
}

/// Reads every complete record of a `ticks.bin` (a truncated last frame is ignored) and its
/// JSON header.
pub fn read_log(path: &std::path::Path) -> Result<(String, Vec<TickRecord>, bool), LogReadError> {
    let mut reader = LogReader::open(path)?;
    let records = reader.by_ref().collect::<Result<Vec<TickRecord>, LogReadError>>()?;
    Ok((reader.header().to_string(), records, reader.truncated()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A header naming the paper's 26 terms for each of `names`.
    fn header(names: &[String]) -> String {
        log_header(names, &vec![V1_TERMS.iter().map(|s| s.to_string()).collect(); names.len()], 1e-3)
    }

    /// A record of the paper's 26 terms, all zero.
    fn paper_record() -> JointRecord {
        JointRecord { terms: TermValues::zeros(26), ..Default::default() }
    }

    /// A log written in odd-sized pieces while it is followed: the follower gets every record,
    /// waits at each gap, and ends (truncated when the writer left half a frame) once told the
    /// writer is done.
    #[test]
    fn a_followed_log_gives_every_record_written_while_it_is_read() {
        use std::io::Write;
        for half_frame in [false, true] {
            let dir = std::env::temp_dir().join(format!("mrm-follow-{}-{half_frame}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("ticks.bin");
            let _ = std::fs::remove_file(&path);
            let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            let follower = {
                let (path, done) = (path.clone(), done.clone());
                std::thread::spawn(move || {
                    let mut r = LogReader::follow(&path, done).unwrap().unwrap();
                    let ticks: Vec<u64> = r.by_ref().map(|x| x.unwrap().tick).collect();
                    (ticks, r.truncated())
                })
            };
            let mut bytes = format!("MRMLOG v1 {}\n", header(&["a".into()])).into_bytes();
            for tick in 0..50u64 {
                let rec = TickRecord { tick, t: tick as f64 * 1e-3, joints: vec![paper_record()] };
                let body = rec.encode();
                bytes.extend_from_slice(&(body.len() as u32).to_le_bytes());
                bytes.extend_from_slice(&body);
            }
            if half_frame {
                // A frame cut after its length and two bytes.
                bytes.extend_from_slice(&(24 + joint_record_bytes(26) as u32).to_le_bytes());
                bytes.extend_from_slice(&[7, 7]);
            }
            let mut file = std::fs::File::create(&path).unwrap();
            for piece in bytes.chunks(997) {
                file.write_all(piece).unwrap();
                file.flush().unwrap();
                std::thread::sleep(std::time::Duration::from_millis(3));
            }
            done.store(true, std::sync::atomic::Ordering::Release);
            let (ticks, truncated) = follower.join().unwrap();
            assert_eq!(ticks, (0..50).collect::<Vec<u64>>());
            assert_eq!(truncated, half_frame);
            let _ = std::fs::remove_dir_all(&dir);
        }
        // Done before anything was written: no reader.
        let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
        assert!(LogReader::follow(std::path::Path::new("/nonexistent/ticks.bin"), done).is_none());
    }

    #[test]
    fn a_record_frame_has_the_documented_fixed_size() {
        // docs/protocol.md: 8 (tick) + 8 (t) + 8 (joint count) + 308 per joint.
        for n in [1usize, 2, 6] {
            let rec = TickRecord { tick: 3, t: 0.003, joints: vec![JointRecord { status: 1, ..paper_record() }; n] };
            let bytes = rec.encode();
            assert_eq!(bytes.len(), 24 + 308 * n);
            let header = LogHeader::parse(&header(&vec![String::new(); n])).unwrap();
            assert_eq!(header.frame_bytes(), bytes.len());
            let mut back = TickRecord { tick: 0, t: 0.0, joints: vec![] };
            back.decode_from(&bytes, &vec![26; n]).unwrap();
            assert_eq!(back, rec);
        }
    }

    /// Regression: a corrupt length field (here 4 GiB - 1) made the reader allocate whatever it
    /// announced; a frame of another length than the header's record size is corruption.
    #[test]
    fn a_frame_of_another_length_than_the_records_is_reported_as_corruption_without_allocating_it() {
        let dir = std::env::temp_dir().join(format!("mrm-corrupt-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = crate::layout::ticks_bin(&dir);
        let mut bytes = format!("MRMLOG v1 {}\n", header(&["a".into()])).into_bytes();
        let rec = TickRecord { tick: 0, t: 0.0, joints: vec![paper_record()] };
        let frame = rec.encode();
        bytes.extend_from_slice(&(frame.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&frame);
        bytes.extend_from_slice(&u32::MAX.to_le_bytes());
        bytes.extend_from_slice(&[0u8; 64]);
        std::fs::write(&path, &bytes).unwrap();
        let mut reader = LogReader::open(&path).unwrap();
        assert_eq!(reader.next().unwrap().unwrap(), rec);
        match reader.next() {
            Some(Err(LogReadError::BadLength { index: 1, length, expected })) => {
                assert_eq!((length, expected), (u32::MAX as usize, frame.len()));
            }
            other => panic!("expected a corruption report, got {other:?}"),
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_truncated_last_frame_is_ignored() {
        let dir = std::env::temp_dir().join(format!("mrm-record-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = crate::layout::ticks_bin(&dir);
        let mut bytes = format!("MRMLOG v1 {}\n", header(&["a".into()])).into_bytes();
        for k in 0..3u64 {
            let rec = TickRecord { tick: k, t: k as f64 * 1e-3, joints: vec![paper_record()] };
            let frame = rec.encode();
            bytes.extend_from_slice(&(frame.len() as u32).to_le_bytes());
            bytes.extend_from_slice(&frame);
        }
        bytes.truncate(bytes.len() - 10);
        std::fs::write(&path, &bytes).unwrap();
        let (header, records, truncated) = read_log(&path).unwrap();
        assert!(header.contains("\"joints\":[\"a\"]"));
        let parsed = LogHeader::parse(&header).unwrap();
        assert_eq!((parsed.record.as_str(), parsed.control_period_s, parsed.joints), (LOG_RECORD, 1e-3, vec!["a".to_string()]));
        assert_eq!(records.len(), 2);
        assert!(truncated);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_csv_has_one_lossless_row_per_joint_and_quotes_names_that_need_it() {
        let dir = std::env::temp_dir().join(format!("mrm-csv-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = crate::layout::ticks_csv(&dir);
        let r = JointRecord { q: 0.1 + 0.2, qd: -1e-300, tau_cmd: f64::NAN, status: 5, ..paper_record() };
        let records = vec![TickRecord { tick: 7, t: 0.007, joints: vec![r, paper_record()] }];
        let names: Vec<String> = vec!["shoulder".into(), "wrist, \"roll\"".into()];
        let schema = LogHeader::parse(&header(&names)).unwrap().schema();
        write_csv(&path, &records, &schema).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        // The paper's columns, as every log before term declarations had them.
        assert_eq!(
            lines[0],
            "tick,t,joint,joint_name,q,qd,qdd,q_des,qd_des,tau_cmd,tau_applied,tau_s,tau_s_true,friction,contact_torque,encoder,\
e,e_dot,s,u1,u2f,u2h,u3,probe,p_hat,s_dot,hji_residual,\
wc1,wc2,wc3,wc4,wc5,wa1,wa2,wa3,wa4,wa5,wp1,wp2,wp3,wp4,wp5,status"
        );
        let cols: Vec<&str> = lines[1].split(',').collect();
        assert_eq!(cols.len(), 4 + 12 + 26 + 1);
        assert_eq!(&cols[..8], ["7", "0.007", "0", "shoulder", "0.30000000000000004", &format!("{}", -1e-300), "0", "0"]);
        assert_eq!(cols[9], "NaN");
        assert_eq!(*cols.last().unwrap(), "5");
        assert!(lines[2].starts_with("7,0.007,1,\"wrist, \"\"roll\"\"\",0,"), "{}", lines[2]);
        assert!(!crate::layout::ticks_csv(&dir).with_extension("csv.tmp").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_streaming_reader_and_csv_agree_with_the_whole_log_reader() {
        let dir = std::env::temp_dir().join(format!("mrm-stream-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bin = crate::layout::ticks_bin(&dir);
        let names = vec!["a".to_string(), "b".to_string()];
        let mut bytes = format!("MRMLOG v1 {}\n", header(&names)).into_bytes();
        for k in 0..50u64 {
            let j = JointRecord { q: k as f64 * 0.1, tau_cmd: f64::INFINITY, status: k as u32, ..paper_record() };
            let rec = TickRecord { tick: k, t: k as f64 * 1e-3, joints: vec![j, paper_record()] };
            let frame = rec.encode();
            bytes.extend_from_slice(&(frame.len() as u32).to_le_bytes());
            bytes.extend_from_slice(&frame);
        }
        for cut in [0usize, 3, 10] {
            std::fs::write(&bin, &bytes[..bytes.len() - cut]).unwrap();
            let (header, whole, truncated) = read_log(&bin).unwrap();
            let mut reader = LogReader::open(&bin).unwrap();
            let streamed: Vec<TickRecord> = reader.by_ref().map(Result::unwrap).collect();
            assert!(reader.header() == header && streamed == whole && reader.truncated() == truncated, "cut {cut}");
            assert_eq!((whole.len(), truncated), (50 - usize::from(cut > 0), cut > 0), "cut {cut}");
            let (a, b) = (dir.join("whole.csv"), dir.join("streamed.csv"));
            write_csv(&a, &whole, &LogHeader::parse(&header).unwrap().schema()).unwrap();
            assert_eq!(write_csv_from_log(&bin, &b).unwrap(), whole.len() as u64);
            assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "cut {cut}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
