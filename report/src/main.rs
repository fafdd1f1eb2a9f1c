//! `report`: tables and figures from what runs wrote.
//!
//! ```text
//! report plot --run DIR       # DIR/learning_curve.png (and rss.png of a soak)
//! report scaling --dir DIR    # report of scripts/scale_actors.sh
//! report study --dir DIR      # report of scripts/experiments.sh
//! report soak --run DIR ...    # report of scripts/soak.sh
//! ```
//! `learner plot|scaling|study` are the same commands.
#![forbid(unsafe_code)]

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use report::cli::{PlotArgs, ScalingArgs, StudyArgs};

/// Reports of zc-dqn runs: learning curves, the study and actor-scaling reports.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Draw learning_curve.png (return per episode, running mean, mean ± std) from a run's metrics.csv
    /// (and rss.png from a soak's rss.csv).
    Plot(PlotArgs),
    /// Report of an actor-count sweep: DIR/scaling.{csv,md,png} and broadcast.csv from DIR/<mode>-<n>/.
    Scaling(ScalingArgs),
    /// Report of the study reproduction: DIR/study.{csv,md} and DIR/<experiment>.png from DIR/<experiment>/<condition>/seed-<n>/.
    Study(StudyArgs),
    /// Report of a soak (scripts/soak.sh): DIR/soak.{json,md} from the run's files and the script's counts.
    Soak(report::soak::SoakArgs),
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Plot(a) => a.execute(),
        Command::Scaling(a) => a.execute(),
        Command::Study(a) => a.execute(),
        Command::Soak(a) => a.execute(),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
