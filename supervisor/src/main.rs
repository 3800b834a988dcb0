//! `mrm`: the command line of the modular robot manipulator system. Everything is in the
//! library: [`supervisor::cli`] parses and dispatches.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = supervisor::cli::Cli::parse();
    mrm_protocol::logging::init();
    supervisor::cli::dispatch(cli)
}
