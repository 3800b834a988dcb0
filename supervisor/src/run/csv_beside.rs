//! `ticks.csv` written beside the run (`[record] csv = "beside"`): a thread follows the run log
//! while the plant writes it and formats the CSV as the ticks come, so that little is left to do
//! when the run ends.
//!
//! The thread runs under `SCHED_IDLE`, and still costs on two cores: six_dof's lockstep loop ran
//! at 14.9k ticks/s beside it against 20.4k with the CSV written after the run, and a realtime
//! run missed about three times the deadlines (docs/benchmarks.md, "The CSV beside a run"). So the
//! default is `after`: the same file from `ticks.bin` once the run has ended, in about the same
//! total time. The lossless record stays `ticks.bin` (or `ticks.bin.zst`); `mrm export` rewrites
//! the CSV (or a cut of it) on demand.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use mrm_protocol::record::{LogReader, RecordFileError};

/// See the module docs.
pub struct CsvBeside {
    done: Arc<AtomicBool>,
    handle: Option<JoinHandle<Option<Result<u64, RecordFileError>>>>,
}

impl CsvBeside {
    /// Starts following the run log `log` (`ticks.bin` or `ticks.bin.zst`, which may not exist
    /// yet) into `RUN_DIR/ticks.csv`.
    pub fn start(log: &Path, dir: &Path) -> CsvBeside {
        let done = Arc::new(AtomicBool::new(false));
        let bin: PathBuf = log.to_path_buf();
        let csv = mrm_protocol::layout::ticks_csv(dir);
        let follow = done.clone();
        let handle = std::thread::Builder::new()
            .name("ticks-csv".into())
            .spawn(move || {
                idle_priority();
                let reader = match LogReader::follow(&bin, follow)? {
                    Ok(r) => r,
                    Err(e) => return Some(Err(RecordFileError::at(&bin, e))),
                };
                Some(mrm_protocol::record::write_csv_from_reader(reader, &bin, &csv))
            })
            .ok();
        CsvBeside { done, handle }
    }

    /// Tells the thread that the log is complete and waits for the CSV: the records written, or
    /// why the CSV could not be written (`None`: there was no log).
    pub fn finish(mut self) -> Option<Result<u64, RecordFileError>> {
        self.done.store(true, Ordering::Release);
        self.handle.take()?.join().ok()?
    }
}

impl Drop for CsvBeside {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Release);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Puts the calling thread under `SCHED_IDLE` (best effort: where it is refused, the thread
/// keeps the normal policy).
pub(crate) fn idle_priority() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: changes the calling thread's policy (pid 0) with a valid parameter.
    unsafe {
        libc::sched_setscheduler(0, libc::SCHED_IDLE, &param);
    }
}
