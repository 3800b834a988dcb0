//! What a configuration asks of the runner, checked before anything starts: the in-process
//! runner has no wall clock, no module programs and no hot standby; remote joints need an
//! endpoint.

use mrm_protocol::RunMode;

use super::{RunOptions, RunSetupError};
use crate::config::{ConfigError, Loaded};

/// What a run needs that its options may not give: a wall clock for realtime (an in-process
/// run has none), processes for module programs, an endpoint for remote joints.
pub(super) fn check_runner(loaded: &Loaded, opts: &RunOptions) -> Result<(), RunSetupError> {
    if opts.in_process && loaded.config.run.mode == RunMode::Realtime {
        return Err(ConfigError::at_key(
            &loaded.path,
            &loaded.text,
            "run.mode",
            "an in-process run has no wall clock and runs lockstep only: drop `--in-process` for a realtime run, \
             or run it with `--mode lockstep`",
        )
        .into());
    }
    if opts.in_process
        && let Some(i) = loaded.joints.iter().position(|j| j.program.is_some())
    {
        return Err(ConfigError::at_key(
            &loaded.path,
            &loaded.text,
            &format!("joint[{i}].controller.command"),
            format!(
                "joint '{}' runs a module program, which is its own process: drop `--in-process` (an in-process run computes the built-in controllers only)",
                loaded.joints[i].name
            ),
        )
        .into());
    }
    if opts.in_process
        && let Some(i) = loaded.joints.iter().position(|j| j.standby)
    {
        let key =
            if loaded.config.joints[i].standby.is_some() { format!("joint[{i}].standby") } else { "runtime.standby".into() };
        return Err(ConfigError::at_key(
            &loaded.path,
            &loaded.text,
            &key,
            format!(
                "joint '{}' has a hot standby, a second module process: drop `--in-process` (an in-process run has one \
                 controller per joint), or set `standby = \"none\"`",
                loaded.joints[i].name
            ),
        )
        .into());
    }
    let remote = loaded.config.joints.iter().zip(&loaded.joints).enumerate().find_map(|(i, (j, setup))| {
        if j.host.is_some() {
            Some(format!("joint[{i}].host"))
        } else if setup.standby && j.standby_host.is_some() {
            Some(format!("joint[{i}].standby_host"))
        } else {
            None
        }
    });
    if !opts.in_process
        && loaded.config.runtime.listen.is_none()
        && let Some(key) = remote
    {
        return Err(ConfigError::at_key(
            &loaded.path,
            &loaded.text,
            &key,
            "a joint module on another host needs an endpoint to listen on: set `runtime.listen` or pass `mrm run --listen tcp/ADDR:PORT`",
        )
        .into());
    }
    Ok(())
}
