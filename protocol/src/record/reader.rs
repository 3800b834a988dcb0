//! Reading a run log in bounded memory, plain (`ticks.bin`) or zstd-compressed
//! (`ticks.bin.zst`), whole or while its writer is still at it.
//!
//! The layers, bottom up: a [`Source`] reads the file and, when following a log being written,
//! waits at its end for more bytes until the writer is done; a zstd decoder sits on it when the
//! file starts with the zstd magic number; a buffer; then the frame reader ([`LogReader`]). A
//! compressed log decompresses to exactly the bytes of the plain one, so everything above the
//! decoder is the same for both.

use std::io::{BufRead, Read};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use super::{LogReadError, RecordFileError, RecordSchema, TickRecord};

/// The first four bytes of every zstd frame (RFC 8878, 0xFD2FB528 little-endian).
pub const ZSTD_MAGIC: [u8; 4] = [0x28, 0xB5, 0x2F, 0xFD];

/// The file under the decoder: plain reads, or `tail -f` reads while `follow` is unset.
struct Source {
    file: std::fs::File,
    /// Following a log being written: `Some(done)` waits for more bytes until `done` is set.
    follow: Option<Arc<AtomicBool>>,
}

impl Read for Source {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        // At the end of what is written, wait for more until the writer is done; then take one
        // last look.
        let mut last_look = false;
        loop {
            let got = self.file.read(buf)?;
            if got > 0 || buf.is_empty() {
                return Ok(got);
            }
            match &self.follow {
                Some(done) if !last_look => {
                    if done.load(Ordering::Acquire) {
                        last_look = true;
                    } else {
                        std::thread::sleep(std::time::Duration::from_millis(5));
                    }
                }
                _ => return Ok(0),
            }
        }
    }
}

/// Reads a run log one record at a time, in bounded memory (runs of any length): an iterator
/// of complete records that stops at a truncated last frame ([`LogReader::truncated`] says
/// whether there was one) or at the first frame that does not decode.
///
/// Both encodings are read: the plain `ticks.bin`, and the zstd stream of `ticks.bin.zst`
/// (recognised by its magic number, whatever the file is called). A compressed log whose writer
/// was killed ends in an unfinished zstd frame: the reader gives every record decoded before
/// that point and reports the log as truncated.
pub struct LogReader {
    input: Box<dyn BufRead + Send>,
    header: String,
    /// The columns of its records (from its header).
    schema: RecordSchema,
    /// Per joint, its term count.
    term_counts: Vec<usize>,
    /// The length every frame of this log has (from its header).
    frame_bytes: usize,
    frame: Vec<u8>,
    index: usize,
    truncated: bool,
    compressed: bool,
}

impl LogReader {
    /// Opens `path` and reads its header.
    pub fn open(path: &Path) -> Result<LogReader, LogReadError> {
        LogReader::with_source(Source { file: std::fs::File::open(path)?, follow: None })
    }

    /// Follows the log at `path` while its writer runs (`tail -f`): waits for the file, reads
    /// its header as it is written, and at the end of what is written waits for more, until
    /// `done` is set; then reads what is left and ends as [`LogReader::open`]'s reader does.
    /// Returns `None` when `done` is set before anything was written.
    pub fn follow(path: &Path, done: Arc<AtomicBool>) -> Option<Result<LogReader, LogReadError>> {
        loop {
            let finished = done.load(Ordering::Acquire);
            match std::fs::File::open(path) {
                // Created but never written: no log either.
                Ok(file) if finished && file.metadata().is_ok_and(|m| m.len() == 0) => return None,
                Ok(file) => return Some(LogReader::with_source(Source { file, follow: Some(done) })),
                Err(_) if finished => return None,
                Err(_) => std::thread::sleep(std::time::Duration::from_millis(10)),
            }
        }
    }

    fn with_source(mut source: Source) -> Result<LogReader, LogReadError> {
        // The first four bytes say which encoding this is.
        let mut magic = [0u8; 4];
        let mut got = 0;
        while got < 4 {
            match source.read(&mut magic[got..])? {
                0 => return Err(LogReadError::BadHeader),
                k => got += k,
            }
        }
        let compressed = magic == ZSTD_MAGIC;
        let chained = std::io::Cursor::new(magic).chain(source);
        let mut input: Box<dyn BufRead + Send> = if compressed {
            Box::new(std::io::BufReader::with_capacity(1 << 16, zstd::stream::read::Decoder::new(chained)?))
        } else {
            Box::new(std::io::BufReader::with_capacity(1 << 16, chained))
        };
        let mut line = Vec::new();
        input.read_until(b'\n', &mut line)?;
        if line.last() != Some(&b'\n') {
            return Err(LogReadError::BadHeader);
        }
        line.pop();
        let text = std::str::from_utf8(&line).map_err(|_| LogReadError::BadHeader)?;
        let header = text.strip_prefix("MRMLOG v1 ").ok_or(LogReadError::BadHeader)?.to_string();
        let parsed = super::LogHeader::parse(&header)?;
        let frame_bytes = parsed.frame_bytes();
        let schema = parsed.schema();
        Ok(LogReader {
            input,
            header,
            term_counts: schema.term_counts(),
            schema,
            frame_bytes,
            frame: Vec::with_capacity(frame_bytes),
            index: 0,
            truncated: false,
            compressed,
        })
    }

    /// The columns of the log's records: joint names and each joint's term names.
    pub fn schema(&self) -> &RecordSchema {
        &self.schema
    }

    /// The JSON header ([`super::LogHeader::parse`] reads it).
    pub fn header(&self) -> &str {
        &self.header
    }

    /// Whether the log ended in a truncated frame, or (compressed) in an unfinished zstd frame:
    /// its writer did not finish it. Known once the iterator has ended.
    pub fn truncated(&self) -> bool {
        self.truncated
    }

    /// What a truncated log's end means, for messages (`None` when the log ended cleanly).
    pub fn end_note(&self) -> Option<&'static str> {
        match (self.truncated, self.compressed) {
            (false, _) => None,
            (true, false) => Some("the last frame is incomplete (the writer stopped mid-frame: killed or out of disk)"),
            (true, true) => Some(
                "the compressed log ends unfinished (the writer stopped before closing it: killed or out of disk; \
                 what it wrote after its last flush, at most 999 ticks, is lost)",
            ),
        }
    }

    /// Whether the log is zstd-compressed.
    pub fn compressed(&self) -> bool {
        self.compressed
    }

    /// Reads up to `len` bytes into the frame buffer; returns how many (fewer only at the end).
    fn read_full(&mut self, len: usize) -> std::io::Result<usize> {
        self.frame.resize(len, 0);
        let mut got = 0;
        while got < len {
            match self.input.read(&mut self.frame[got..len]) {
                Ok(0) => break,
                Ok(k) => got += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                // The decoder fails at the end of an unfinished frame (a writer killed between
                // two flushes): the log ends there.
                Err(_) if self.compressed => {
                    self.truncated = true;
                    break;
                }
                Err(e) => return Err(e),
            }
        }
        Ok(got)
    }
}

impl Iterator for LogReader {
    type Item = Result<TickRecord, LogReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        let got = match self.read_full(4) {
            Ok(g) => g,
            Err(e) => return Some(Err(e.into())),
        };
        if got < 4 {
            self.truncated |= got > 0;
            return None;
        }
        let len = u32::from_le_bytes(self.frame[..4].try_into().expect("4 bytes")) as usize;
        if len != self.frame_bytes {
            // Every frame of a log has the header's size: anything else is corruption, and is
            // never allocated.
            let index = self.index;
            return Some(Err(LogReadError::BadLength { index, length: len, expected: self.frame_bytes }));
        }
        match self.read_full(len) {
            Ok(g) if g == len => {}
            Ok(_) => {
                self.truncated = true;
                return None;
            }
            Err(e) => return Some(Err(e.into())),
        }
        let index = self.index;
        self.index += 1;
        let mut rec = TickRecord { tick: 0, t: 0.0, joints: Vec::with_capacity(self.term_counts.len()) };
        Some(
            rec.decode_from(&self.frame[..len], &self.term_counts)
                .map(|()| rec)
                .map_err(|e| LogReadError::BadRecord { index, message: e.to_string() }),
        )
    }
}

/// A run log read beside a reference log (the fault-free or collision-free run of the same
/// config and seed), tick by tick, in bounded memory: each item is a record of the run and the
/// reference's record of the same index, `None` once the reference has ended (or when there is
/// none). Ends with the run log.
pub struct PairedLog {
    run: LogReader,
    reference: Option<LogReader>,
}

impl PairedLog {
    /// Opens the run log `run` and, when given, the reference log `reference`.
    pub fn open(run: &Path, reference: Option<&Path>) -> Result<PairedLog, RecordFileError> {
        let open = |p: &Path| LogReader::open(p).map_err(|e| RecordFileError::at(p, e));
        Ok(PairedLog { run: open(run)?, reference: reference.map(open).transpose()? })
    }

    /// The run log's reader (its header, and whether it ended in a truncated frame).
    pub fn run(&self) -> &LogReader {
        &self.run
    }
}

impl Iterator for PairedLog {
    type Item = Result<(TickRecord, Option<TickRecord>), LogReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        let rec = match self.run.next()? {
            Ok(r) => r,
            Err(e) => return Some(Err(e)),
        };
        let reference = match self.reference.as_mut().and_then(Iterator::next) {
            None => None,
            Some(Ok(r)) => Some(r),
            Some(Err(e)) => return Some(Err(e)),
        };
        Some(Ok((rec, reference)))
    }
}
