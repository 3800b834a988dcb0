//! The `mrm` subcommands.

pub mod bench;
pub mod campaign;
pub mod compare;
pub mod dynamics;
pub mod export;
pub mod init;
pub mod pool;
pub mod sweep;
pub mod validate;
