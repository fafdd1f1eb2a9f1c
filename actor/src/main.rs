//! `actor`: one ε-greedy CartPole actor.
//!
//! This build has the actor's local mode only: it steps the environment and its
//! policy network with no transport, which is the ceiling on what one actor can
//! produce. Connecting to a learner over shared memory comes with the
//! multi-process system.

use std::process::ExitCode;
use std::time::Instant;

use actor::Actor;
use anyhow::{Context, Result};
use clap::Parser;
use rand::rngs::StdRng;
use rand::SeedableRng;
use shared::config::{ExplorationConfig, NetworkConfig};
use shared::mlp::Mlp;

/// One ε-greedy CartPole actor (local mode: no learner, no transport).
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    /// Env steps to take.
    #[arg(long, default_value_t = 100_000)]
    env_steps: u64,
    /// Actor index (selects the RNG stream).
    #[arg(long, default_value_t = 0)]
    index: u32,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    network: NetworkConfig,
    #[command(flatten)]
    exploration: ExplorationConfig,
}

fn run() -> Result<ExitCode> {
    let cli = Cli::parse();
    let checked = cli.network.layout().and_then(|l| cli.exploration.schedule().map(|s| (l, s)));
    let (layout, schedule) = match checked {
        Ok(v) if cli.network.frames > 0 && cli.env_steps > 0 => v,
        Ok(_) => {
            eprintln!("error: --frames and --env-steps must be >= 1");
            return Ok(ExitCode::from(2));
        }
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let policy = Mlp::new(layout.clone(), &mut StdRng::seed_from_u64(cli.seed));
    let mut actor = Actor::new(cli.index, cli.seed, cli.network.frames, policy, schedule);
    let start = Instant::now();
    let mut episodes = 0u64;
    for _ in 0..cli.env_steps {
        let (_, end) = actor.step().context("environment step")?;
        episodes += u64::from(end.is_some());
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{{\"mode\":\"local\",\"layout\":\"{layout}\",\"env_steps\":{},\"episodes\":{episodes},\"wall_s\":{secs:.4},\"env_steps_per_s\":{:.1}}}",
        cli.env_steps,
        cli.env_steps as f64 / secs.max(1e-9)
    );
    Ok(ExitCode::SUCCESS)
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
