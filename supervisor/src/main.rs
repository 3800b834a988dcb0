//! `mrm`: the command line of the modular robot manipulator system.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use plant_sim::model::{Rotor, RotorModel};
use supervisor::commands;
use supervisor::config;

/// Decentralized robust zero-sum ADP control of modular robot manipulators.
#[derive(Parser)]
#[command(name = "mrm", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check a configuration and print the assembled robot and controllers.
    Validate {
        /// Configuration file (TOML).
        config: PathBuf,
    },
    /// Evaluate the robot's dynamics for JSON lines read from stdin.
    Dynamics {
        /// A URDF file.
        #[arg(long, conflicts_with = "config", required_unless_present = "config")]
        urdf: Option<PathBuf>,
        /// Rotor inertia I_m of every joint, kg m^2 (simple armature model; needs --gear-ratio).
        #[arg(long, requires = "gear_ratio", requires = "urdf")]
        rotor_inertia: Option<f64>,
        /// Gear ratio of every joint (needs --rotor-inertia).
        #[arg(long, requires = "rotor_inertia", requires = "urdf")]
        gear_ratio: Option<f64>,
        /// A configuration file (its robot, modules and rotor model).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Print the JSON Schema of the configuration file.
    Schema,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Validate { config } => match config::load(&config) {
            Ok(loaded) => {
                print!("{}", commands::validate::describe(&loaded));
                println!("\nOK");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Command::Dynamics { urdf, rotor_inertia, gear_ratio, config } => {
            let model = match (urdf, config) {
                (Some(urdf), _) => match plant_sim::model::urdf::load_urdf(&urdf) {
                    Ok(m) => match (rotor_inertia, gear_ratio) {
                        (Some(i), Some(g)) => {
                            if !(i.is_finite() && i >= 0.0 && g.is_finite() && g > 0.0) {
                                eprintln!("error: --rotor-inertia must be >= 0 and --gear-ratio > 0");
                                return ExitCode::from(2);
                            }
                            m.with_uniform_rotor(Rotor { inertia_kgm2: i, gear_ratio: g }).with_rotor_model(RotorModel::Armature)
                        }
                        _ => m.with_rotor_model(RotorModel::None),
                    },
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::from(2);
                    }
                },
                (None, Some(config)) => match config::load(&config) {
                    Ok(loaded) => loaded.plant.model,
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::from(2);
                    }
                },
                (None, None) => unreachable!("clap requires one of --urdf and --config"),
            };
            let stdin = std::io::stdin().lock();
            let stdout = std::io::BufWriter::new(std::io::stdout().lock());
            match commands::dynamics::run(model, stdin, stdout) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Command::Schema => {
            println!("{}", serde_json::to_string_pretty(&config::json_schema()).expect("schema"));
            ExitCode::SUCCESS
        }
    }
}
