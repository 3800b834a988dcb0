//! Writing a run log: the frames of [`super`] into `ticks.bin`, or through a zstd encoder into
//! `ticks.bin.zst` (`[record] compression = "zstd"`).
//!
//! Either way the log is flushed every [`FLUSH_EVERY_TICKS`] records, so that a process killed
//! at any moment leaves a log readable up to its last flush (plain: up to its last complete
//! frame, since the page cache keeps every write). The compressed stream decompresses to
//! exactly the bytes of the plain log, so `zstd -d ticks.bin.zst` gives the `ticks.bin` that the
//! same run writes without compression.
//!
//! | key (`[record]`) | default | meaning |
//! |---|---|---|
//! | `compression` | `"none"` | `"none"`: `ticks.bin`; `"zstd"`: `ticks.bin.zst` |
//! | `zstd_level` | 3 | zstd level, 1 (fastest) to 19 (smallest) |

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::TickRecord;

/// Records between two flushes of the log.
pub const FLUSH_EVERY_TICKS: u64 = 1000;

/// How the run log is encoded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Compression {
    /// `ticks.bin`: the frames as they are (312.7 bytes per joint-tick at six joints).
    #[default]
    None,
    /// `ticks.bin.zst`: one zstd frame holding the bytes of `ticks.bin`, with a content checksum.
    Zstd,
}

fn default_zstd_level() -> i32 {
    3
}

/// `[record]`: how the run log is stored (see the module docs for the keys).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RecordConfig {
    /// `none` (`ticks.bin`) or `zstd` (`ticks.bin.zst`).
    #[serde(default)]
    pub compression: Compression,
    /// zstd level, 1 (fastest) to 19 (smallest); used with `compression = "zstd"`.
    #[serde(default = "default_zstd_level")]
    pub zstd_level: i32,
    /// When `ticks.csv` is written: `after` the run (the default), `beside` it while it goes,
    /// or `off` (`mrm export RUN --format csv` writes it later).
    #[serde(default)]
    pub csv: CsvMode,
}

/// `[record] csv`: when `ticks.csv` is written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CsvMode {
    /// From `ticks.bin` once the run has ended: nothing competes with the control loop.
    #[default]
    After,
    /// By a thread at `SCHED_IDLE` that follows the log while the run goes (less to do at the
    /// end; on two cores it slowed six_dof's lockstep loop by 30 %).
    Beside,
    /// Not at all.
    Off,
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig { compression: Compression::None, zstd_level: default_zstd_level(), csv: CsvMode::After }
    }
}

impl RecordConfig {
    /// The levels `zstd_level` accepts.
    pub const ZSTD_LEVELS: std::ops::RangeInclusive<i32> = 1..=19;

    /// Whether this is the default (nothing to write into a spec).
    pub fn is_default(&self) -> bool {
        *self == RecordConfig::default()
    }

    /// The log file of the run directory `run` under this setting.
    pub fn log_path(&self, run: &Path) -> PathBuf {
        match self.compression {
            Compression::None => crate::layout::ticks_bin(run),
            Compression::Zstd => crate::layout::ticks_bin_zst(run),
        }
    }
}

enum Sink {
    Plain(BufWriter<File>),
    Zstd(zstd::stream::write::Encoder<'static, File>),
}

impl Sink {
    fn writer(&mut self) -> &mut dyn Write {
        match self {
            Sink::Plain(w) => w,
            Sink::Zstd(w) => w,
        }
    }
}

/// Writes one run log, record by record (the frame buffer is reused: no allocation per tick).
pub struct LogWriter {
    sink: Sink,
    frame: Vec<u8>,
    records: u64,
}

impl LogWriter {
    /// Creates the log of the run directory `run` ([`RecordConfig::log_path`]) and writes its
    /// header line `MRMLOG v1 <header_json>`, flushed.
    pub fn create(run: &Path, header_json: &str, config: &RecordConfig) -> std::io::Result<LogWriter> {
        let file = File::create(config.log_path(run))?;
        let sink = match config.compression {
            Compression::None => Sink::Plain(BufWriter::with_capacity(1 << 20, file)),
            Compression::Zstd => {
                let mut encoder = zstd::stream::write::Encoder::new(file, config.zstd_level)?;
                encoder.include_checksum(true)?;
                Sink::Zstd(encoder)
            }
        };
        let mut writer = LogWriter { sink, frame: Vec::with_capacity(4096), records: 0 };
        let w = writer.sink.writer();
        writeln!(w, "MRMLOG v1 {header_json}")?;
        w.flush()?;
        Ok(writer)
    }

    /// Appends one record (flushing every [`FLUSH_EVERY_TICKS`] records). After an error the
    /// log holds at least the records before the last flush.
    pub fn write(&mut self, rec: &TickRecord) -> std::io::Result<()> {
        self.frame.clear();
        self.frame.extend_from_slice(&[0u8; 4]);
        rec.encode_into(&mut self.frame);
        let len = (self.frame.len() - 4) as u32;
        self.frame[..4].copy_from_slice(&len.to_le_bytes());
        let w = self.sink.writer();
        w.write_all(&self.frame)?;
        if (self.records + 1).is_multiple_of(FLUSH_EVERY_TICKS) {
            w.flush()?;
        }
        self.records += 1;
        Ok(())
    }

    /// Records written.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Ends the log (the zstd frame's end mark and checksum), flushes it and waits until the
    /// file's data is on the disk. Returns the number of records.
    pub fn finish(self) -> std::io::Result<u64> {
        let file = match self.sink {
            Sink::Plain(w) => w.into_inner().map_err(std::io::IntoInnerError::into_error)?,
            Sink::Zstd(w) => w.finish()?,
        };
        file.sync_data()?;
        Ok(self.records)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{JointRecord, LogReader, TermValues, log_header};

    fn records(n: u64) -> Vec<TickRecord> {
        (0..n)
            .map(|k| {
                let terms = TermValues::from_slice(&[k as f64, -0.5]);
                let j = JointRecord { q: (k as f64 * 1e-3).sin(), tau_s: -(k as f64), status: 1, terms, ..Default::default() };
                TickRecord { tick: k, t: k as f64 * 1e-3, joints: vec![j, JointRecord::default()] }
            })
            .collect()
    }

    fn write(dir: &Path, config: &RecordConfig, recs: &[TickRecord]) -> PathBuf {
        let mut w =
            LogWriter::create(dir, &log_header(&["a".into(), "b".into()], &[vec!["e".into(), "u".into()], vec![]], 1e-3), config)
                .unwrap();
        for r in recs {
            w.write(r).unwrap();
        }
        assert_eq!(w.finish().unwrap(), recs.len() as u64);
        config.log_path(dir)
    }

    #[test]
    fn a_compressed_log_decompresses_to_the_plain_log_and_reads_the_same() {
        let dir = tempdir("roundtrip");
        let recs = records(2500);
        let plain = write(&dir, &RecordConfig::default(), &recs);
        let zst = write(&dir, &RecordConfig { compression: Compression::Zstd, zstd_level: 3, ..Default::default() }, &recs);
        assert_eq!(zst.file_name().unwrap(), "ticks.bin.zst");
        let (plain_bytes, zst_bytes) = (std::fs::read(&plain).unwrap(), std::fs::read(&zst).unwrap());
        assert_eq!(zstd::stream::decode_all(&zst_bytes[..]).unwrap(), plain_bytes);
        assert!(zst_bytes.len() * 3 < plain_bytes.len(), "{} vs {} bytes", zst_bytes.len(), plain_bytes.len());
        for path in [&plain, &zst] {
            let mut r = LogReader::open(path).unwrap();
            let back: Vec<TickRecord> = r.by_ref().map(Result::unwrap).collect();
            assert_eq!(back, recs);
            assert!(!r.truncated());
            assert_eq!(r.compressed(), path == &zst);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A writer killed mid-run leaves an unfinished zstd frame: the reader gives the records up
    /// to the last flush, none wrong, and calls the log truncated.
    #[test]
    fn a_compressed_log_cut_anywhere_reads_to_its_last_flush() {
        let dir = tempdir("cut");
        let recs = records(3500);
        let config = RecordConfig { compression: Compression::Zstd, zstd_level: 3, ..Default::default() };
        let mut w = LogWriter::create(
            &dir,
            &log_header(&["a".into(), "b".into()], &[vec!["e".into(), "u".into()], vec![]], 1e-3),
            &config,
        )
        .unwrap();
        let mut flushed_len = Vec::new();
        for r in &recs {
            w.write(r).unwrap();
            if w.records().is_multiple_of(FLUSH_EVERY_TICKS) {
                flushed_len.push(std::fs::metadata(config.log_path(&dir)).unwrap().len() as usize);
            }
        }
        drop(w); // never finished: no end mark, as after a SIGKILL
        let bytes = std::fs::read(config.log_path(&dir)).unwrap();
        let cut_path = dir.join("cut.zst");
        for cut in [flushed_len[0], flushed_len[1] + 17, bytes.len()] {
            std::fs::write(&cut_path, &bytes[..cut]).unwrap();
            let mut r = LogReader::open(&cut_path).unwrap();
            let back: Vec<TickRecord> = r.by_ref().map(Result::unwrap).collect();
            assert!(r.truncated(), "cut at {cut}");
            let whole_flushes = flushed_len.iter().filter(|&&l| l <= cut).count();
            assert!(back.len() >= whole_flushes * FLUSH_EVERY_TICKS as usize, "cut at {cut}: {} records", back.len());
            assert_eq!(back[..], recs[..back.len()], "cut at {cut}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_followed_compressed_log_gives_every_record() {
        use std::sync::Arc;
        use std::sync::atomic::{AtomicBool, Ordering};
        let dir = tempdir("follow");
        let config = RecordConfig { compression: Compression::Zstd, zstd_level: 1, ..Default::default() };
        let path = config.log_path(&dir);
        let done = Arc::new(AtomicBool::new(false));
        let follower = {
            let (path, done) = (path.clone(), done.clone());
            std::thread::spawn(move || {
                let mut r = LogReader::follow(&path, done).unwrap().unwrap();
                let ticks: Vec<u64> = r.by_ref().map(|x| x.unwrap().tick).collect();
                (ticks, r.truncated())
            })
        };
        let mut w = LogWriter::create(
            &dir,
            &log_header(&["a".into(), "b".into()], &[vec!["e".into(), "u".into()], vec![]], 1e-3),
            &config,
        )
        .unwrap();
        for (k, r) in records(2300).iter().enumerate() {
            w.write(r).unwrap();
            if k % 500 == 0 {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
        }
        w.finish().unwrap();
        done.store(true, Ordering::Release);
        let (ticks, truncated) = follower.join().unwrap();
        assert_eq!(ticks, (0..2300).collect::<Vec<u64>>());
        assert!(!truncated);
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn tempdir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("mrm-writer-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }
}
