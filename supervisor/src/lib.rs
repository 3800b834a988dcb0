//! The `mrm` supervisor: configuration, the subcommands, process supervision and run records.
//!
//! - [`cli`]: the command line (clap), one function per subcommand, exit codes;
//! - [`config`]: the configuration file: schema, loading with file/key/line errors, `--set`,
//!   faults;
//! - [`run`]: one run: distributed (process shell over iceoryx2) or in process, the supervisor
//!   policy, the event log, the summary and fault metrics;
//! - [`commands`]: `validate`, `init`, `dynamics`, `sweep`, `campaign`, `bench`;
//! - [`report`], [`plot`]: figures and metrics of a run;
//! - [`clean`]: run locks and leftovers of dead runs;
//! - [`viewer`]: what Foxglove shows of a run (the arm in 3D, the records, the events), to an
//!   MCAP file or live.

pub mod clean;
pub mod cli;
pub mod commands;
pub mod config;
pub mod plot;
#[cfg(feature = "zenoh")]
pub mod remote;
pub mod report;
pub mod run;
pub mod viewer;
