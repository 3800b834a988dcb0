//! The `mrm` subcommands.

pub mod dynamics;
pub mod validate;
