//! The `mrm` supervisor: configuration, the subcommands, and (as they arrive) process
//! supervision, fault injection and run records.

pub mod commands;
pub mod config;
