//! `tau`: the offline tools of the TAU haptic stack. Every subcommand prints JSON on stdout (units in the keys)
//! and errors on stderr with a non-zero exit code (2 for bad input or configuration, 1 for failures).
//!
//! Not here: anything real-time (that is `taud`); the tools only read configuration and write files.

mod cosim;
mod kin;
mod model;
mod replay;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Offline tools for the TAU haptic device.
#[derive(Parser)]
#[command(name = "tau", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Kinematics: forward, inverse, workspace scan.
    #[command(subcommand)]
    Kin(kin::KinCommand),
    #[command(flatten)]
    Model(model::ModelCommand),
    /// Co-simulate a scenario (or, with --sweep, the stiffness sweep).
    Cosim(cosim::CosimArgs),
    /// Replay a `taud --record` recording through the daemon's cycle code; checks the torques bit for bit.
    Replay(replay::ReplayArgs),
}

/// Options shared by every subcommand that reads the device configuration.
#[derive(clap::Args, Clone)]
pub struct ConfigArg {
    /// Configuration file.
    #[arg(long = "config", value_name = "FILE", default_value = tau_config::DEFAULT_PATH)]
    pub path: PathBuf,
}

impl ConfigArg {
    /// Loads and validates the configuration.
    pub fn load(&self) -> Result<tau_config::Config, Failure> {
        tau_config::Config::load(&self.path).map_err(|e| Failure::Input(e.to_string()))
    }
}

/// How a subcommand failed: bad input (exit code 2) or a failed computation (exit code 1).
#[derive(Debug)]
pub enum Failure {
    /// Bad arguments, configuration or unreachable request.
    Input(String),
    /// The computation failed.
    Other(anyhow::Error),
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Other(e)
    }
}

impl From<std::io::Error> for Failure {
    fn from(e: std::io::Error) -> Self {
        Failure::Other(e.into())
    }
}

/// Prints a JSON value on stdout.
pub fn print_json(value: &serde_json::Value) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Failure::Other(e.into()))?;
    #[allow(clippy::print_stdout)]
    {
        println!("{text}");
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Kin(cmd) => kin::run(cmd),
        Command::Model(cmd) => model::run(cmd),
        Command::Cosim(args) => cosim::run(args),
        Command::Replay(args) => replay::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(msg)) => {
            eprintln!("tau: error: {msg}");
            ExitCode::from(2)
        }
        Err(Failure::Other(e)) => {
            eprintln!("tau: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
