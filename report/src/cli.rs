//! The report commands: `report plot|scaling|study|soak|tune|curves`, and the same
//! commands under `learner` (its `Command` flattens [`Command`] in).

use std::path::PathBuf;

use crate::plot::ReportError;

/// The report commands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Draw learning_curve.png (return per episode, running mean, mean ± std) from a run's metrics.csv
    /// (and rss.png from a soak's rss.csv).
    Plot(PlotArgs),
    /// Report of an actor-count sweep: DIR/scaling.{csv,md,png} and broadcast.csv from DIR/<mode>-<n>/.
    Scaling(ScalingArgs),
    /// Report of the study reproduction: DIR/study.{csv,md} and DIR/<experiment>.png from DIR/<experiment>/<condition>/seed-<n>/.
    Study(StudyArgs),
    /// Report of a soak (scripts/soak.sh): DIR/soak.{json,md} from the run's files and the script's counts.
    Soak(crate::soak::SoakArgs),
    /// Report of a settings sweep (scripts/tune.sh): DIR/tune.{csv,md,png} from DIR/<candidate>/seed-<n>/.
    Tune(TuneArgs),
    /// Runs compared at equal env steps: DIR/curves.{csv,md,png} from DIR/<group>/seed-<n>/ (training return and greedy evaluations, mean ± std over seeds).
    Curves(CurvesArgs),
}

impl Command {
    /// Runs the command.
    pub fn execute(&self) -> Result<(), ReportError> {
        match self {
            Command::Plot(a) => a.execute(),
            Command::Scaling(a) => a.execute(),
            Command::Study(a) => a.execute(),
            Command::Soak(a) => a.execute(),
            Command::Tune(a) => a.execute(),
            Command::Curves(a) => a.execute(),
        }
    }
}

/// `plot`: a run's figures.
#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// The run directory (reads DIR/metrics.csv, writes DIR/learning_curve.png).
    #[arg(long, value_name = "DIR")]
    pub run: PathBuf,
    /// Episodes in the running mean and std window.
    #[arg(long, default_value_t = 20)]
    pub window: usize,
}

impl PlotArgs {
    /// Draws the figures and prints their paths.
    pub fn execute(&self) -> Result<(), ReportError> {
        for png in crate::plot::run_figures(&self.run, self.window)? {
            println!("{}", png.display());
        }
        Ok(())
    }
}

/// `scaling`: the report of an actor-count sweep.
#[derive(Debug, clap::Args)]
pub struct ScalingArgs {
    /// The sweep directory written by scripts/scale_actors.sh.
    #[arg(long, value_name = "DIR")]
    pub dir: PathBuf,
}

impl ScalingArgs {
    /// Writes the report files and prints the Markdown table.
    pub fn execute(&self) -> Result<(), ReportError> {
        print!("{}", crate::scaling::write_report(&self.dir)?);
        Ok(())
    }
}

/// `study`: the report of the study reproduction.
#[derive(Debug, clap::Args)]
pub struct StudyArgs {
    /// The study directory written by scripts/experiments.sh.
    #[arg(long, value_name = "DIR")]
    pub dir: PathBuf,
}

impl StudyArgs {
    /// Writes the report files and prints the Markdown report.
    pub fn execute(&self) -> Result<(), ReportError> {
        print!("{}", crate::study::write_report(&self.dir)?);
        Ok(())
    }
}

/// `tune`: the report of a settings sweep.
#[derive(Debug, clap::Args)]
pub struct TuneArgs {
    /// The sweep directory written by scripts/tune.sh.
    #[arg(long, value_name = "DIR")]
    pub dir: PathBuf,
}

impl TuneArgs {
    /// Writes the report files and prints the Markdown table.
    pub fn execute(&self) -> Result<(), ReportError> {
        print!("{}", crate::tune::write_report(&self.dir)?);
        Ok(())
    }
}

/// `curves`: runs compared at equal env steps.
#[derive(Debug, clap::Args)]
pub struct CurvesArgs {
    /// The directory of runs, DIR/<group>/seed-<n>/ (groups in the order of DIR/groups.txt if present).
    #[arg(long, value_name = "DIR")]
    pub dir: PathBuf,
}

impl CurvesArgs {
    /// Writes the report files and prints the Markdown table.
    pub fn execute(&self) -> Result<(), ReportError> {
        print!("{}", crate::curves::write_report(&self.dir)?);
        Ok(())
    }
}
