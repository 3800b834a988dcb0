//! `joint-agent --spec FILE [--bare]`: one joint module's agent process, as the supervisor starts
//! it (`mrm run` prefers this small binary; `mrm agent` is the same code in the big one).

#![forbid(unsafe_code)]

use std::process::ExitCode;

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let mut spec = None;
    let mut bare = false;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--spec" => spec = args.next(),
            "--bare" => bare = true,
            "--protocol-fingerprint" => {
                println!("{:016x}", mrm_protocol::PROTOCOL_FINGERPRINT);
                return ExitCode::SUCCESS;
            }
            "--help" | "-h" => {
                println!(
                    "usage: joint-agent --spec FILE [--bare]\n\nRuns one joint agent of an mrm run (FILE is spec/joint_<i>.json of the run directory)."
                );
                return ExitCode::SUCCESS;
            }
            other => {
                eprintln!("error: unexpected argument `{other}` (usage: joint-agent --spec FILE [--bare])");
                return ExitCode::from(2);
            }
        }
    }
    let Some(spec) = spec else {
        eprintln!("error: --spec FILE is required");
        return ExitCode::from(2);
    };
    if let Some(pid) = std::env::var("MRM_PARENT_PID").ok().and_then(|p| p.parse().ok()) {
        mrm_protocol::wait::die_with_parent(Some(pid));
    }
    mrm_protocol::logging::init();
    joint_agent::agent::process::main_with_spec(std::path::Path::new(&spec), bare)
}
