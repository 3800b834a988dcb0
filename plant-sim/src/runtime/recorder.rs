//! The run log writer: a thread fed through a bounded crossbeam channel, so that disk I/O never
//! runs on the control loop. Record buffers are recycled through a second channel: after the
//! first ticks the control loop neither allocates nor blocks.
//!
//! Writes the run log through [`mrm_protocol::record::LogWriter`] (`ticks.bin`, or
//! `ticks.bin.zst` under `[record] compression = "zstd"`), flushed every 1000 ticks and at the
//! end. `ticks.csv` is not formatted here: formatting ~40 floats per joint and tick
//! costs more than a tick of physics, and on a 2-core machine a writer thread doing it would
//! compete with the control loop for a core (the supervisor formats it at idle priority while it
//! follows the log).
//!
//! At the first failed write (a full disk) the writer stops writing, deletes the run's space
//! reserve (`mrm_protocol::layout::space_reserve`) so that the final records still fit, and only
//! recycles the records from then on; [`Recorder::finish`] returns the error, of its kind.

use std::path::Path;
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender, bounded};
use mrm_protocol::record::{LogWriter, RecordConfig, TickRecord};

/// What the writer thread did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RecorderStats {
    /// Records written.
    pub records: u64,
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
    /// Creates the log (the header now) and starts the writer thread.
    pub fn spawn(dir: &Path, header_json: &str, joints: usize, config: &RecordConfig) -> std::io::Result<Recorder> {
        let mut log = LogWriter::create(dir, header_json, config)?;
        let file_name = config.log_path(dir).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let (full_tx, full_rx) = bounded::<TickRecord>(CAPACITY);
        let (empty_tx, empty_rx) = bounded::<TickRecord>(CAPACITY);
        for _ in 0..256 {
            let _ = empty_tx.try_send(TickRecord { tick: 0, t: 0.0, joints: vec![Default::default(); joints] });
        }
        let reserve = mrm_protocol::layout::space_reserve(dir);
        let handle = std::thread::Builder::new().name("recorder".into()).spawn(move || -> std::io::Result<RecorderStats> {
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
                if failed.is_none()
                    && let Err(e) = log.write(&rec)
                {
                    // Free the reserve so that the run's final records still fit.
                    let _ = std::fs::remove_file(&reserve);
                    failed = Some(e);
                }
                let _ = empty_tx.try_send(rec);
            }
            let records = log.records();
            if let Some(e) = failed {
                return Err(log_failure(&file_name, e, records));
            }
            log.finish().map_err(|e| {
                let _ = std::fs::remove_file(&reserve);
                log_failure(&file_name, e, records)
            })?;
            Ok(RecorderStats { records })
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
fn log_failure(file_name: &str, e: std::io::Error, records: u64) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{file_name}: {e}; the log holds the first {records} ticks (at most)"))
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.full.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
