//! `tsftc`: robust fault-tolerant control of T–S fuzzy systems from the command line.
//!
//! Exit codes: 0 ok; 1 a stage failed (infeasible design, certificate not verified, solver
//! failure); 2 bad input (file, key, value).

mod analyze;
mod error;
mod model_file;

use clap::{Parser, Subcommand};
use error::CliError;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "tsftc",
    version,
    about = "Robust fault-tolerant control of Takagi–Sugeno fuzzy systems"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Vertex eigenvalues, common quadratic stability, decay rate and L2 gain of MODEL.json.
    Analyze {
        /// Model file: {"A": [...], "B"?, "C"?, "Bd"?, "Cz"?, "Df"?} as nested row-major arrays.
        model: PathBuf,
        /// Print one JSON object instead of the readable summary.
        #[arg(long)]
        json: bool,
    },
}

fn print_json<T: serde::Serialize>(v: &T) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(v)
        .map_err(|e| CliError::Failed(format!("cannot serialise the result: {e}")))?;
    println!("{text}");
    Ok(())
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Analyze { model, json } => {
            let model = model_file::ModelFile::read(&model)?;
            let report = analyze::analyze(&model)?;
            if json {
                print_json(&report)
            } else {
                print!("{}", analyze::summary(&report));
                Ok(())
            }
        }
    }
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("tsftc: error: {e}");
        std::process::exit(e.exit_code());
    }
}
