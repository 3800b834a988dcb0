//! How a subcommand ends: [`CliError`] carries its exit code, and stdout writes never panic
//! (`mrm validate CONFIG | head` ends quietly when `head` closes the pipe).
//!
//! Exit codes: 0 success; 1 the work failed (a run, a benchmark, a write); 2 bad input (a
//! configuration, an argument, a file given); 130 interrupted (SIGINT/SIGTERM).

use std::fmt::Display;
use std::io::Write;
use std::process::ExitCode;

/// Why a subcommand did not succeed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad input: a configuration, an argument or a file the user gave (exit 2).
    #[error("{0}")]
    Input(String),
    /// The work failed (exit 1).
    #[error("{0}")]
    Failed(String),
    /// Interrupted by SIGINT/SIGTERM; the message says what was kept (exit 130).
    #[error("{0}")]
    Interrupted(String),
    /// Already reported on stdout/stderr (a campaign with failed runs): just the exit code.
    #[error("exit status {0}")]
    Reported(u8),
}

impl CliError {
    /// Bad input.
    pub fn input(message: impl Display) -> CliError {
        CliError::Input(message.to_string())
    }

    /// A failure.
    pub fn failed(message: impl Display) -> CliError {
        CliError::Failed(message.to_string())
    }

    /// The process exit code.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Input(_) => 2,
            CliError::Failed(_) => 1,
            CliError::Interrupted(_) => 130,
            CliError::Reported(code) => *code,
        }
    }

    /// Prints the error (to stderr) and returns the exit code.
    pub fn report(&self) -> ExitCode {
        match self {
            CliError::Input(m) | CliError::Failed(m) => eprintln!("error: {m}"),
            CliError::Interrupted(m) if !m.is_empty() => eprintln!("{m}"),
            CliError::Interrupted(_) | CliError::Reported(_) => {}
        }
        ExitCode::from(self.exit_code())
    }
}

/// Writes `text` to stdout. A closed stdout (a reader that went away) is not an error: the
/// output is dropped and the command carries on.
pub fn print(text: impl Display) {
    let mut out = std::io::stdout().lock();
    if let Err(e) = write!(out, "{text}").and_then(|()| out.flush())
        && e.kind() != std::io::ErrorKind::BrokenPipe
    {
        eprintln!("warning: stdout: {e}");
    }
}

/// [`print`] with a newline.
pub fn println(text: impl Display) {
    print(format_args!("{text}\n"));
}

/// Whether an I/O error is a closed stdout, which ends a streaming command quietly.
pub fn is_closed_pipe(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::BrokenPipe
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_of_error_carries_its_exit_code() {
        assert_eq!(CliError::input("bad key").exit_code(), 2);
        assert_eq!(CliError::failed("run failed").exit_code(), 1);
        assert_eq!(CliError::Interrupted(String::new()).exit_code(), 130);
        assert_eq!(CliError::Reported(1).exit_code(), 1);
        assert_eq!(CliError::input("x").to_string(), "x");
    }
}
