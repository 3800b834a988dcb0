//! The run log writer: a thread fed through a bounded crossbeam channel, so that disk I/O never
//! runs on the control loop. Record buffers are recycled through a second channel: after the
//! first ticks the control loop neither allocates nor blocks.
//!
//! Writes `ticks.bin` (bincode frames, see `mrm_protocol::record`) and `ticks.csv` (one row per
//! tick and joint), flushed every 1000 ticks and at the end.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender, bounded};
use mrm_protocol::record::{self, TickRecord};

/// What the writer thread did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RecorderStats {
    /// Records written.
    pub records: u64,
    /// Bytes of `ticks.bin`.
    pub bin_bytes: u64,
}

/// See the module documentation.
#[derive(Debug)]
pub struct Recorder {
    full: Option<Sender<TickRecord>>,
    empty: Receiver<TickRecord>,
    handle: Option<JoinHandle<std::io::Result<RecorderStats>>>,
}

const CAPACITY: usize = 1 << 14;

impl Recorder {
    /// Creates the files (the header now) and starts the writer thread.
    pub fn spawn(dir: &Path, header_json: &str, joints: usize) -> std::io::Result<Recorder> {
        let mut bin = BufWriter::with_capacity(1 << 20, File::create(dir.join("ticks.bin"))?);
        let mut csv = BufWriter::with_capacity(1 << 20, File::create(dir.join("ticks.csv"))?);
        writeln!(bin, "MRMLOG v1 {header_json}")?;
        writeln!(csv, "{}", record::CSV_HEADER)?;
        bin.flush()?;
        csv.flush()?;
        let (full_tx, full_rx) = bounded::<TickRecord>(CAPACITY);
        let (empty_tx, empty_rx) = bounded::<TickRecord>(CAPACITY);
        for _ in 0..256 {
            let _ = empty_tx.try_send(TickRecord { tick: 0, t: 0.0, joints: vec![Default::default(); joints] });
        }
        let handle = std::thread::Builder::new().name("recorder".into()).spawn(move || -> std::io::Result<RecorderStats> {
            let mut stats = RecorderStats::default();
            let mut frame = Vec::with_capacity(4096);
            let mut line = String::with_capacity(4096);
            let config = record::bincode_config();
            let mut bin_bytes = 0u64;
            for rec in full_rx.iter() {
                frame.clear();
                frame.extend_from_slice(&[0u8; 4]);
                bincode::serde::encode_into_std_write(&rec, &mut frame, config)
                    .map_err(|e| std::io::Error::other(e.to_string()))?;
                let len = (frame.len() - 4) as u32;
                frame[..4].copy_from_slice(&len.to_le_bytes());
                bin.write_all(&frame)?;
                bin_bytes += frame.len() as u64;
                line.clear();
                for (j, r) in rec.joints.iter().enumerate() {
                    record::csv_row(&mut line, rec.tick, rec.t, j, r);
                }
                csv.write_all(line.as_bytes())?;
                stats.records += 1;
                if stats.records % 1000 == 0 {
                    bin.flush()?;
                    csv.flush()?;
                }
                let _ = empty_tx.try_send(rec);
            }
            bin.flush()?;
            csv.flush()?;
            bin.get_ref().sync_data()?;
            csv.get_ref().sync_data()?;
            stats.bin_bytes = bin_bytes;
            Ok(stats)
        })?;
        Ok(Recorder { full: Some(full_tx), empty: empty_rx, handle: Some(handle) })
    }

    /// Queues a copy of `rec` (reusing a recycled buffer).
    pub fn record(&self, rec: &TickRecord) {
        let mut buf = match self.empty.try_recv() {
            Ok(b) => b,
            Err(_) => TickRecord { tick: 0, t: 0.0, joints: vec![Default::default(); rec.joints.len()] },
        };
        buf.tick = rec.tick;
        buf.t = rec.t;
        buf.joints.copy_from_slice(&rec.joints);
        if let Some(tx) = &self.full {
            // Blocks only if 16384 ticks are queued, i.e. the disk has stalled for seconds.
            let _ = tx.send(buf);
        }
    }

    /// Flushes everything and stops the thread.
    pub fn finish(mut self) -> std::io::Result<RecorderStats> {
        self.full.take();
        match self.handle.take() {
            Some(h) => h.join().map_err(|_| std::io::Error::other("recorder thread panicked"))?,
            None => Ok(RecorderStats::default()),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.full.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
