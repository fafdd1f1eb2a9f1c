//! `report`: tables and figures from what runs wrote.
//!
//! ```text
//! report plot --run DIR       # DIR/learning_curve.png (and rss.png of a soak)
//! report scaling --dir DIR    # report of scripts/scale_actors.sh
//! report study --dir DIR      # report of scripts/experiments.sh
//! report soak --run DIR ...    # report of scripts/soak.sh
//! report curves --dir DIR     # runs compared at equal env steps
//! ```
//! `learner plot|scaling|study` are the same commands.
#![forbid(unsafe_code)]

use std::process::ExitCode;

use clap::Parser;
use report::cli::Command;

/// Reports of zc-dqn runs: learning curves, the study, actor-scaling and soak reports.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

fn main() -> ExitCode {
    match Cli::parse().command.execute() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
