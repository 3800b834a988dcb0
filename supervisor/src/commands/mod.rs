//! The `mrm` subcommands.

pub mod bench;
pub mod dynamics;
pub mod validate;
