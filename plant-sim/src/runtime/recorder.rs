//! The run log writer: a thread fed through a bounded crossbeam channel, so that disk I/O never
//! runs on the control loop. Record buffers are recycled through a second channel: after the
//! first ticks the control loop neither allocates nor blocks.
//!
//! Writes `ticks.bin` (bincode frames, see `mrm_protocol::record`), flushed every 1000 ticks
//! and at the end. `ticks.csv` is not formatted here: formatting ~40 floats per joint and tick
//! costs more than a tick of physics, and on a 2-core machine a writer thread doing it would
//! compete with the control loop for a core (the supervisor formats it at idle priority while it
//! follows the log).
//!
//! At the first failed write (a full disk) the writer stops writing, deletes the run's space
//! reserve (`mrm_protocol::layout::space_reserve`) so that the final records still fit, and only
//! recycles the records from then on; [`Recorder::finish`] returns the error, of its kind.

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
        let mut bin = BufWriter::with_capacity(1 << 20, File::create(mrm_protocol::layout::ticks_bin(dir))?);
        writeln!(bin, "MRMLOG v1 {header_json}")?;
        bin.flush()?;
        let (full_tx, full_rx) = bounded::<TickRecord>(CAPACITY);
        let (empty_tx, empty_rx) = bounded::<TickRecord>(CAPACITY);
        for _ in 0..256 {
            let _ = empty_tx.try_send(TickRecord { tick: 0, t: 0.0, joints: vec![Default::default(); joints] });
        }
        let reserve = mrm_protocol::layout::space_reserve(dir);
        let handle = std::thread::Builder::new().name("recorder".into()).spawn(move || -> std::io::Result<RecorderStats> {
            let mut stats = RecorderStats::default();
            let mut frame = Vec::with_capacity(4096);
            let config = record::bincode_config();
            let mut bin_bytes = 0u64;
            let mut failed: Option<std::io::Error> = None;
            // Batches: wake every 2 ms and drain what is queued. A blocking recv would park the
            // thread whenever the queue empties, and every tick's send would then pay a futex
            // wake-up on the control loop.
            loop {
                let rec = match full_rx.try_recv() {
                    Ok(r) => r,
                    Err(crossbeam_channel::TryRecvError::Empty) => {
                        std::thread::sleep(std::time::Duration::from_millis(2));
                        continue;
                    }
                    Err(crossbeam_channel::TryRecvError::Disconnected) => break,
                };
                // After a failed write the records are only recycled: the control loop goes on
                // as before, and the log keeps what it had.
                if failed.is_none() {
                    frame.clear();
                    frame.extend_from_slice(&[0u8; 4]);
                    bincode::serde::encode_into_std_write(&rec, &mut frame, config)
                        .map_err(|e| std::io::Error::other(e.to_string()))?;
                    let len = (frame.len() - 4) as u32;
                    frame[..4].copy_from_slice(&len.to_le_bytes());
                    let written = bin
                        .write_all(&frame)
                        .and_then(|()| if (stats.records + 1).is_multiple_of(1000) { bin.flush() } else { Ok(()) });
                    match written {
                        Ok(()) => {
                            bin_bytes += frame.len() as u64;
                            stats.records += 1;
                        }
                        Err(e) => {
                            // Free the reserve so that the run's final records still fit.
                            let _ = std::fs::remove_file(&reserve);
                            failed = Some(e);
                        }
                    }
                }
                let _ = empty_tx.try_send(rec);
            }
            if let Some(e) = failed {
                return Err(log_failure(e, stats.records));
            }
            bin.flush().and_then(|()| bin.get_ref().sync_data()).map_err(|e| {
                let _ = std::fs::remove_file(&reserve);
                log_failure(e, stats.records)
            })?;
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

/// The error of a failed log write, with how many ticks the log holds (of its kind, so that a
/// full disk stays recognisable: [`std::io::ErrorKind::StorageFull`]).
fn log_failure(e: std::io::Error, records: u64) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("ticks.bin: {e}; the log holds the first {records} ticks (at most)"))
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.full.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
