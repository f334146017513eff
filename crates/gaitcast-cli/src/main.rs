//! `gaitcast`: the one binary of the platform. It parses arguments and turns library errors into
//! messages and exit codes; all the work lives in the library crates.

mod cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// User-tailored walking-mode forecasting for exosuits: data, experiments, registry, reports
/// and the suit bridge.
#[derive(Parser)]
#[command(name = "gaitcast", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Import, generate, describe and verify canonical gait datasets.
    #[command(subcommand)]
    Data(cmd::data::DataCommand),
    /// The main job on embedded defaults: synthetic data, the real HuGaDB import when the raw
    /// files are beside the checkout, and their descriptions.
    Quickstart(cmd::quickstart::QuickstartArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Data(c) => cmd::data::run(c),
        Command::Quickstart(a) => cmd::quickstart::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
