//! The run directory's layout: every file a run writes, named in one place.
//!
//! ```text
//! RUN/
//!   config.toml          resolved configuration
//!   spec/plant.json      what the plant process was given
//!   spec/joint_J.json    what agent J was given
//!   ticks.bin            per-tick log (length-framed records, `record`)
//!   ticks.csv            the same as text
//!   events.jsonl         one event per line
//!   plant_summary.json   the plant's end-of-run report
//!   summary.json         the run's summary
//!   latency.json         latency percentiles and CDF
//!   latency.hlog         HdrHistogram interval log
//!   logs/NAME.log        each child process's output
//!   reference/           the fault-free reference run (runs with faults)
//!   collision_free/      the collision-free run (runs with collisions)
//! ```
//! docs/outputs.md documents each file's content.

use std::path::{Path, PathBuf};

/// `config.toml`.
pub const CONFIG: &str = "config.toml";
/// `spec/`.
pub const SPEC_DIR: &str = "spec";
/// `ticks.bin`.
pub const TICKS_BIN: &str = "ticks.bin";
/// `ticks.bin.zst` (`[record] compression = "zstd"`).
pub const TICKS_BIN_ZST: &str = "ticks.bin.zst";
/// `ticks.csv`.
pub const TICKS_CSV: &str = "ticks.csv";
/// `events.jsonl`.
pub const EVENTS: &str = "events.jsonl";
/// `plant_summary.json`.
pub const PLANT_SUMMARY: &str = "plant_summary.json";
/// `summary.json`.
pub const SUMMARY: &str = "summary.json";
/// `latency.json`.
pub const LATENCY: &str = "latency.json";
/// `latency.hlog`.
pub const LATENCY_HLOG: &str = "latency.hlog";
/// Space held back for the run's final records (see [`space_reserve`]).
pub const SPACE_RESERVE: &str = ".space_reserve";
/// Bytes of [`SPACE_RESERVE`].
pub const SPACE_RESERVE_BYTES: usize = 2 << 20;
/// `logs/`.
pub const LOGS_DIR: &str = "logs";
/// `reference/`.
pub const REFERENCE_DIR: &str = "reference";
/// `collision_free/`.
pub const COLLISION_FREE_DIR: &str = "collision_free";

/// `RUN/config.toml`.
pub fn config(run: &Path) -> PathBuf {
    run.join(CONFIG)
}
/// `RUN/spec/`.
pub fn spec_dir(run: &Path) -> PathBuf {
    run.join(SPEC_DIR)
}
/// `RUN/spec/plant.json`.
pub fn plant_spec(run: &Path) -> PathBuf {
    spec_dir(run).join("plant.json")
}
/// `RUN/spec/joint_J.json`.
pub fn agent_spec(run: &Path, joint: usize) -> PathBuf {
    spec_dir(run).join(format!("joint_{joint}.json"))
}
/// `RUN/ticks.bin`.
pub fn ticks_bin(run: &Path) -> PathBuf {
    run.join(TICKS_BIN)
}
/// `RUN/ticks.bin.zst`.
pub fn ticks_bin_zst(run: &Path) -> PathBuf {
    run.join(TICKS_BIN_ZST)
}
/// The run log of `run`, plain or compressed: `RUN/ticks.bin` if it exists, else
/// `RUN/ticks.bin.zst` if that exists, else `RUN/ticks.bin` (for the error message).
pub fn ticks_log(run: &Path) -> PathBuf {
    let plain = ticks_bin(run);
    if plain.exists() {
        return plain;
    }
    let compressed = ticks_bin_zst(run);
    if compressed.exists() { compressed } else { plain }
}
/// Whether `run` holds a run log, plain or compressed.
pub fn has_log(run: &Path) -> bool {
    ticks_bin(run).exists() || ticks_bin_zst(run).exists()
}
/// `RUN/ticks.csv`.
pub fn ticks_csv(run: &Path) -> PathBuf {
    run.join(TICKS_CSV)
}
/// `RUN/events.jsonl`.
pub fn events(run: &Path) -> PathBuf {
    run.join(EVENTS)
}
/// `RUN/plant_summary.json`.
pub fn plant_summary(run: &Path) -> PathBuf {
    run.join(PLANT_SUMMARY)
}
/// `RUN/summary.json`.
pub fn summary(run: &Path) -> PathBuf {
    run.join(SUMMARY)
}
/// `RUN/latency.json`.
pub fn latency(run: &Path) -> PathBuf {
    run.join(LATENCY)
}
/// `RUN/.space_reserve`: 2 MiB the supervisor writes at the start of a run and deletes when the
/// disk fills up (the plant's log writer deletes it at its first failed write) or at the end, so
/// that the final records (plant_summary.json, latency.json, summary.json, the last events)
/// still fit on a full disk.
pub fn space_reserve(run: &Path) -> PathBuf {
    run.join(SPACE_RESERVE)
}
/// `RUN/latency.hlog`.
pub fn latency_hlog(run: &Path) -> PathBuf {
    run.join(LATENCY_HLOG)
}
/// `RUN/logs/`.
pub fn logs_dir(run: &Path) -> PathBuf {
    run.join(LOGS_DIR)
}
/// `RUN/logs/NAME.log`.
pub fn child_log(run: &Path, name: &str) -> PathBuf {
    logs_dir(run).join(format!("{name}.log"))
}
/// `RUN/reference/`.
pub fn reference_dir(run: &Path) -> PathBuf {
    run.join(REFERENCE_DIR)
}
/// `RUN/collision_free/`.
pub fn collision_free_dir(run: &Path) -> PathBuf {
    run.join(COLLISION_FREE_DIR)
}
