//! Conformance driver for CartPole-v1: `env-replay --env cartpole` under its first name.
//!
//! ```text
//! cargo run --release -p shared --bin cartpole-replay < in.jsonl > out.jsonl
//! ```
//!
//! Each input line is `{"state":[x,x_dot,theta,theta_dot],"actions":[0,1,...]}` (other
//! fields are ignored). The environment is placed in that state with its step counter
//! at 0 and the actions are applied in order, stopping at termination or truncation.
//! Each output line is `{"states":[[..4 floats..],...],"rewards":[...],
//! "terminated":[...],"truncated":[...]}`, one entry per step taken, states in full
//! `f64` precision. A bad line stops the run with a message naming the line, exit 2.

use std::process::ExitCode;

use shared::envs::EnvId;

fn main() -> ExitCode {
    match shared::conformance::run(EnvId::CartPole, std::io::stdin().lock(), std::io::stdout().lock()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cartpole-replay: {e}");
            ExitCode::from(2)
        }
    }
}
