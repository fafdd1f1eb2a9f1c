//! Conformance driver: replays action sequences from given states in any env.
//!
//! ```text
//! cargo run --release -p shared --bin env-replay -- --env acrobot < in.jsonl > out.jsonl
//! ```
//!
//! `--env` takes `cartpole`, `acrobot`, `mountaincar` or a Gymnasium id
//! (`CartPole-v1`, `Acrobot-v1`, `MountainCar-v0`). Each input line is
//! `{"state":[...],"actions":[...]}` (other fields are ignored) with the env's internal
//! `f64` state: CartPole x, ẋ, θ, θ̇; Acrobot θ1, θ2, θ̇1, θ̇2; MountainCar position,
//! velocity. The environment is placed in that state with its time limit's counter at
//! 0 and the actions are applied in order, stopping at termination or truncation. Each
//! output line is `{"states":[[...],...],"rewards":[...],"terminated":[...],
//! "truncated":[...]}`, one entry per step taken, states in full `f64` precision. A bad
//! line stops the run with a message naming the line, exit 2.

use std::process::ExitCode;

use clap::Parser;
use shared::envs::EnvId;

/// Replays action sequences from given states (JSON lines on stdin, trajectories on stdout).
#[derive(Parser)]
#[command(name = "env-replay")]
struct Cli {
    /// The environment.
    #[arg(long, value_enum)]
    env: EnvId,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    match shared::conformance::run(cli.env, std::io::stdin().lock(), std::io::stdout().lock()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("env-replay: {e}");
            ExitCode::from(2)
        }
    }
}
