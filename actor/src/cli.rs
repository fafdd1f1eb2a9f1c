//! The actor process's command line, as a library entry point: the `actor` binary is
//! [`main`] with the built-in envs, and a user's own actor binary is [`main`] with its
//! env's maker (`examples/gridworld`):
//!
//! ```text
//! actor --run-id ID --index I        # act for the learner of run ID (config comes from it)
//! actor --local [--env-steps N | --seconds S]  # no learner: env + policy steps/s, transport off
//! actor --cleanup                    # remove iceoryx2 files left by killed processes
//! actor --run-id ID --evaluate       # the run's evaluator process (`--evaluator process`)
//! ```

use std::process::ExitCode;
use std::time::Instant;

use crate::remote::{run_remote, ActorError, Expect, RemoteOptions};
use crate::Actor;
use anyhow::{Context, Result};
use clap::Parser;
use link::TransportError;
use rand::rngs::StdRng;
use rand::SeedableRng;
use shared::config::{positive_seconds, ConfigError, ExplorationConfig, NetworkConfig};
use shared::env::EnvMaker;
use shared::envs::EnvId;
use shared::mlp::{Layout, Mlp};
use shared::sys::process_cpu_seconds;

/// One ε-greedy actor: steps its environments for a learner (or alone, to measure).
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    /// Run id of the learner to act for (required unless --local).
    #[arg(long, value_name = "ID", required_unless_present_any = ["local", "cleanup"])]
    run_id: Option<String>,
    /// This actor's index, 0 ≤ I < the learner's --actors (selects its RNG stream and Ape-X ε).
    #[arg(long, default_value_t = 0)]
    index: u32,
    /// Seconds to wait for the learner to appear.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    connect_timeout: f64,
    /// Seconds without a learner heartbeat after which the actor exits.
    #[arg(long, default_value_t = 1.5, value_name = "S")]
    learner_timeout: f64,
    /// When the learner stops answering, wait up to S seconds for a learner of the same
    /// run to return (e.g. `learner train --resume DIR`) and go on with it, instead of exiting.
    #[arg(long, value_name = "S")]
    wait_for_learner: Option<f64>,
    /// Expected built-in environment; the actor refuses a learner that runs another.
    /// Local mode: the environment to step [default: cartpole; an actor built with
    /// its own env steps that one].
    #[arg(long, value_enum, value_name = "ENV")]
    env: Option<EnvId>,
    /// Expected stacked frames; the actor refuses a learner that runs another value.
    #[arg(long, value_name = "K")]
    frames: Option<usize>,
    /// Environments to step in lockstep, their observations forwarded as one batch
    /// (1 to 256). With a learner: expected value of its `--envs-per-actor` (the actor
    /// refuses another; default: the learner's). Local mode: default 1.
    #[arg(long, value_name = "M")]
    envs: Option<usize>,
    /// Expected hidden widths; the actor refuses a learner with another layout.
    #[arg(long, value_delimiter = ',', value_name = "W,W,...")]
    hidden: Option<Vec<usize>>,
    /// Remove iceoryx2 files that killed processes left behind, then exit (live runs are untouched).
    #[arg(long, conflicts_with_all = ["run_id", "local"])]
    cleanup: bool,
    /// Debugging: append every frame stack the policy acts on to FILE (the learner's
    /// `--stack-record` writes what it rebuilt; the lines compare equal bit for bit).
    #[arg(long, hide = true, value_name = "FILE")]
    stack_record: Option<std::path::PathBuf>,
    /// Local mode: no learner, no transport; measures env + policy steps/s.
    #[arg(long)]
    local: bool,
    /// Be the run's evaluator process instead of an actor: play the learner's greedy
    /// evaluations in this process's env (`learner train --evaluator process`).
    #[arg(long, conflicts_with_all = ["local", "cleanup"])]
    evaluate: bool,
    /// Local mode: env steps to take.
    #[arg(long, default_value_t = shared::config::DEFAULT_ENV_STEPS, conflicts_with = "seconds")]
    env_steps: u64,
    /// Local mode: step for this many seconds instead of a fixed number of steps.
    #[arg(long, value_name = "S")]
    seconds: Option<f64>,
    /// Local mode: seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    exploration: ExplorationConfig,
}

fn usage_error(msg: impl std::fmt::Display) -> Result<ExitCode> {
    eprintln!("error: {msg}");
    Ok(ExitCode::from(2))
}

/// The timeouts of a run for a learner, each checked.
fn remote_options(cli: &Cli) -> Result<RemoteOptions, ConfigError> {
    Ok(RemoteOptions {
        connect_timeout: positive_seconds("--connect-timeout", cli.connect_timeout)?,
        learner_timeout: positive_seconds("--learner-timeout", cli.learner_timeout)?,
        wait_for_learner: cli.wait_for_learner.map(|s| positive_seconds("--wait-for-learner", s)).transpose()?,
        stack_record: cli.stack_record.clone(),
    })
}

fn run(maker: Option<EnvMaker>) -> Result<ExitCode> {
    let cli = Cli::parse();
    if let (Some(m), Some(env)) = (&maker, cli.env) {
        return usage_error(format!(
            "--env {}: this actor steps its own env {}; leave --env out",
            env.flag(),
            m.spec().name
        ));
    }
    if cli.cleanup {
        let n = link::cleanup_dead_processes().context("cleanup")?;
        println!("{{\"cleaned_dead_processes\":{n}}}");
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(m) = cli.envs.filter(|m| !(1..=crate::MAX_ENVS).contains(m)) {
        return usage_error(format!("invalid value {m} for --envs: 1 to {} environments", crate::MAX_ENVS));
    }
    if cli.frames == Some(0) {
        return usage_error("invalid value 0 for --frames: K >= 1 stacked states");
    }
    if let Some(h) = &cli.hidden {
        if Layout::new(1, h, 1).is_err() {
            return usage_error("invalid value for --hidden: a comma-separated list of positive widths");
        }
    }
    if cli.local {
        let maker = maker.unwrap_or_else(|| cli.env.unwrap_or_default().maker());
        return local(&cli, &maker);
    }
    let opts = match remote_options(&cli) {
        Ok(opts) => opts,
        Err(e) => return usage_error(e),
    };
    let run_id = cli.run_id.clone().unwrap_or_default();
    // A layout is only checked when both --frames and --hidden were given (the input width needs frames).
    let expect =
        Expect { env: cli.env, maker, outside: None, frames: cli.frames, hidden: cli.hidden.clone(), envs: cli.envs };
    let who = if cli.evaluate { "evaluator".to_string() } else { format!("actor {}", cli.index) };
    let report = if cli.evaluate {
        crate::evaluator::serve(&run_id, &expect, &opts).and_then(|r| Ok(serde_json::to_string(&r)?))
    } else {
        run_remote(&run_id, cli.index, &expect, &opts).and_then(|r| Ok(serde_json::to_string(&r)?))
    };
    match report {
        Ok(report) => {
            println!("{report}");
            Ok(ExitCode::SUCCESS)
        }
        // Refusals (another configuration or protocol): exit 3, so a supervisor does
        // not start the actor again.
        Err(
            e @ (ActorError::Mismatch { .. }
            | ActorError::UnknownEnv(_)
            | ActorError::Transport(TransportError::Protocol { .. } | TransportError::WireTypes { .. })),
        ) => {
            eprintln!("{who}: error: {e}");
            Ok(ExitCode::from(3))
        }
        Err(e) => {
            eprintln!("{who}: error: {e}");
            Ok(ExitCode::FAILURE)
        }
    }
}

fn local(cli: &Cli, env: &EnvMaker) -> Result<ExitCode> {
    let network = NetworkConfig {
        hidden: cli.hidden.clone().unwrap_or(vec![64, 64]),
        frames: cli.frames.unwrap_or(1),
        dueling: true,
    };
    let (layout, schedule) = match network.layout(env.spec()).and_then(|l| cli.exploration.schedule().map(|s| (l, s))) {
        Ok(v) => v,
        Err(e) => return usage_error(e),
    };
    if cli.env_steps == 0 {
        return usage_error("invalid value 0 for --env-steps: N >= 1");
    }
    // The policy is the one large allocation here: refuse one that cannot fit.
    let need = 4 * layout.num_params() as u128;
    if let Some(available) = shared::memory::available_bytes().filter(|&a| need > u128::from(a)) {
        let (need, available) = (shared::memory::human_bytes(need), shared::memory::human_bytes(available.into()));
        return usage_error(format!(
            "invalid value for --hidden: a network that fits in memory: {layout} needs {need} and {available} are available"
        ));
    }
    let deadline = match cli.seconds.map(|s| positive_seconds("--seconds", s)).transpose() {
        Ok(d) => d,
        Err(e) => return usage_error(e),
    };
    let policy = Mlp::new(layout.clone(), &mut StdRng::seed_from_u64(cli.seed));
    let envs = cli.envs.unwrap_or(1);
    let mut actor = Actor::with_envs(cli.index, cli.seed, env, network.frames, policy, vec![schedule; envs]);
    let start = Instant::now();
    let (mut steps, mut episodes) = (0u64, 0u64);
    let mut out = crate::Lockstep::default();
    loop {
        // Check the clock every 256 lockstep steps: often enough, and cheap next to a step.
        for _ in 0..256 {
            actor.step_all(&mut out).context("environment step")?;
            episodes += out.ends.iter().filter(|end| end.is_some()).count() as u64;
            steps += envs as u64;
            if deadline.is_none() && steps >= cli.env_steps {
                break;
            }
        }
        let done = match deadline {
            Some(d) => start.elapsed() >= d,
            None => steps >= cli.env_steps,
        };
        if done {
            break;
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let report = serde_json::json!({
        "mode": "local",
        "env": env.spec().name,
        "index": cli.index,
        "layout": layout.to_string(),
        "envs": envs,
        "env_steps": steps,
        "episodes": episodes,
        "wall_s": secs,
        "cpu_s": process_cpu_seconds(),
        "memory": shared::sys::memory(),
        "env_steps_per_s": steps as f64 / secs.max(1e-9),
    });
    println!("{report}");
    Ok(ExitCode::SUCCESS)
}

/// The actor process: parses the command line and runs. `maker`: the env this actor
/// brings (a user's own actor binary), or `None` for the built-in envs (`--env`).
pub fn main(maker: Option<EnvMaker>) -> ExitCode {
    match run(maker) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
