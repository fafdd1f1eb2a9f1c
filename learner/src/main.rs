//! `learner`: trains DQN / Double DQN on CartPole-v1.
//!
//! ```text
//! learner train --inline [flags]   # one process: actor loop + learner
//! learner train [flags]            # the learner process; actors connect over iceoryx2
//! learner eval --checkpoint FILE   # greedy mean return of a checkpoint
//! learner plot --run DIR           # redraw a run's learning curve
//! learner scaling --dir DIR        # report of scripts/scale_actors.sh
//! learner study --dir DIR          # report of scripts/experiments.sh
//! learner record --checkpoint FILE --out episode.gif   # a greedy episode as a GIF
//! ```

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use learner::checkpoint::Checkpoint;
use learner::distributed::{run_id, run_learner};
use learner::inline::{default_out_dir, run_inline};
use learner::plot::learning_curve;
use shared::config::{DistributedConfig, TrainConfig};

/// DQN and Double DQN on CartPole-v1: the learner process.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train an agent and write a run directory (config.json, metrics.csv, evals.csv, summary.json).
    Train(Box<TrainArgs>),
    /// Greedy evaluation of a checkpoint: prints the mean return.
    Eval(EvalArgs),
    /// Draw learning_curve.png (return per episode, running mean, mean ± std) from a run's metrics.csv.
    Plot(PlotArgs),
    /// Report of an actor-count sweep: DIR/scaling.{csv,md,png} and broadcast.csv from DIR/<mode>-<n>/.
    Scaling(ScalingArgs),
    /// Report of the study reproduction: DIR/study.{csv,md} and DIR/<experiment>.png from DIR/<experiment>/<condition>/seed-<n>/.
    Study(ScalingArgs),
    /// Render one greedy episode of a checkpoint's policy as an animated GIF.
    Record(RecordArgs),
}

#[derive(Debug, clap::Args)]
struct RecordArgs {
    /// A checkpoint.bin written by `learner train`.
    #[arg(long, value_name = "FILE")]
    checkpoint: PathBuf,
    /// The GIF to write.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Seed of the episode's initial state.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Draw every N-th step (the GIF still plays in real time).
    #[arg(long, default_value_t = 2, value_name = "N")]
    every: usize,
}

#[derive(Debug, clap::Args)]
struct ScalingArgs {
    /// The sweep directory written by scripts/scale_actors.sh.
    #[arg(long, value_name = "DIR")]
    dir: PathBuf,
}

#[derive(Debug, clap::Args)]
struct EvalArgs {
    /// A checkpoint.bin written by `learner train`.
    #[arg(long, value_name = "FILE")]
    checkpoint: PathBuf,
    /// Greedy episodes.
    #[arg(long, default_value_t = 20)]
    episodes: u32,
    /// Seed of the episodes' initial states.
    #[arg(long, default_value_t = 12345)]
    seed: u64,
}

#[derive(Debug, clap::Args)]
struct PlotArgs {
    /// The run directory (reads DIR/metrics.csv, writes DIR/learning_curve.png).
    #[arg(long, value_name = "DIR")]
    run: PathBuf,
    /// Episodes in the running mean and std window.
    #[arg(long, default_value_t = 20)]
    window: usize,
}

#[derive(Debug, clap::Args)]
struct TrainArgs {
    /// Run the actor loop inside this process (no actor processes, no shared memory).
    #[arg(long)]
    inline: bool,
    /// Hide the progress display.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    config: TrainConfig,
    #[command(flatten)]
    distributed: DistributedConfig,
}

fn run() -> Result<ExitCode> {
    let matches = Cli::command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    match cli.command {
        Command::Train(mut args) => {
            if let Some(("train", sub)) = matches.subcommand() {
                args.config.apply_preset(sub);
            }
            if let Err(e) = args.config.validate() {
                eprintln!("error: {e}");
                return Ok(ExitCode::from(2));
            }
            if let Err(e) = args.distributed.validate() {
                eprintln!("error: {e}");
                return Ok(ExitCode::from(2));
            }
            if let Some(out) = &args.config.run.out {
                if let Err(e) = writable_dir(out) {
                    eprintln!(
                        "error: invalid value '{}' for --out: cannot write a run directory there ({e})",
                        out.display()
                    );
                    return Ok(ExitCode::from(2));
                }
            }
            let (summary, out) = if args.inline {
                let out = args.config.run.out.clone().unwrap_or_else(|| default_out_dir(&args.config));
                let summary = run_inline(&args.config, &out, !args.quiet)
                    .with_context(|| format!("inline training into {}", out.display()))?;
                (summary, out)
            } else {
                let id = run_id(&args.distributed);
                let out = args.config.run.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(&id));
                eprintln!(
                    "learner: run id {id}, waiting for {} actor(s); output in {}",
                    args.distributed.actors,
                    out.display()
                );
                let summary = run_learner(&args.config, &args.distributed, &id, &out, !args.quiet)
                    .with_context(|| format!("learner of run {id} into {}", out.display()))?;
                (summary, out)
            };
            plot_run(&out, 20)?;
            println!(
                "{}: {} episodes, {} env steps, {} updates in {:.1}s; greedy eval {:.1}; solved at {}",
                out.display(),
                summary.episodes,
                summary.env_steps,
                summary.updates,
                summary.wall_s,
                summary.eval_mean_return,
                summary.solved_at_env_steps.map_or("never".to_string(), |s| format!("{s} env steps"))
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval(args) => {
            if args.episodes == 0 {
                eprintln!("error: invalid value 0 for --episodes: N >= 1");
                return Ok(ExitCode::from(2));
            }
            let ck = Checkpoint::load(&args.checkpoint)?;
            let net = ck.policy_net().with_context(|| format!("checkpoint {}", args.checkpoint.display()))?;
            let ev = actor::evaluate(&net, ck.frames, args.episodes, args.seed);
            println!(
                "{{\"checkpoint\":{:?},\"episodes\":{},\"mean_return\":{:.2},\"updates\":{}}}",
                args.checkpoint.display().to_string(),
                args.episodes,
                ev.mean(),
                ck.updates
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Scaling(args) => {
            let md = learner::scaling::write_report(&args.dir)?;
            print!("{md}");
            Ok(ExitCode::SUCCESS)
        }
        Command::Study(args) => {
            let md = learner::study::write_report(&args.dir)?;
            print!("{md}");
            Ok(ExitCode::SUCCESS)
        }
        Command::Record(args) => {
            if args.every == 0 {
                eprintln!("error: invalid value 0 for --every: N >= 1");
                return Ok(ExitCode::from(2));
            }
            let ck = Checkpoint::load(&args.checkpoint)?;
            let net = ck.policy_net().with_context(|| format!("checkpoint {}", args.checkpoint.display()))?;
            let rec = learner::record::play(&net, ck.frames, args.seed);
            learner::record::write_gif(&rec, &args.out, args.every)?;
            println!(
                "{{\"out\":{:?},\"steps\":{},\"return\":{}}}",
                args.out.display().to_string(),
                rec.states.len() - 1,
                rec.ret
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Plot(args) => {
            let png = plot_run(&args.run, args.window)?;
            println!("{}", png.display());
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Creates `dir` if needed and checks a file can be written in it.
fn writable_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let probe = dir.join(format!(".write-test-{}", std::process::id()));
    std::fs::write(&probe, b"")?;
    std::fs::remove_file(&probe)
}

fn plot_run(dir: &Path, window: usize) -> Result<PathBuf> {
    let png = dir.join("learning_curve.png");
    let title = format!("CartPole-v1: {}", dir.file_name().map(|n| n.to_string_lossy()).unwrap_or_default());
    learning_curve(&dir.join("metrics.csv"), &png, &title, window)?;
    Ok(png)
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
