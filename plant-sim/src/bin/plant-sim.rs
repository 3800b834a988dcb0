//! `plant-sim --spec FILE`: the plant process of an mrm run (FILE is spec/plant.json of the run
//! directory). `mrm plant` is the same code in the big binary.

#![forbid(unsafe_code)]

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.as_slice() {
        [flag, spec] if flag == "--spec" => {
            if let Some(pid) = std::env::var("MRM_PARENT_PID").ok().and_then(|p| p.parse().ok()) {
                mrm_protocol::wait::die_with_parent(Some(pid));
            }
            mrm_protocol::logging::init();
            plant_sim::runtime::process::main_with_spec(std::path::Path::new(spec))
        }
        [f] if f == "--protocol-fingerprint" => {
            println!("{:016x}", mrm_protocol::PROTOCOL_FINGERPRINT);
            ExitCode::SUCCESS
        }
        [h] if h == "--help" || h == "-h" => {
            println!(
                "usage: plant-sim --spec FILE\n\nRuns the plant of an mrm run (FILE is spec/plant.json of the run directory)."
            );
            ExitCode::SUCCESS
        }
        _ => {
            eprintln!("error: usage: plant-sim --spec FILE");
            ExitCode::from(2)
        }
    }
}
