//! [`RunConfig`]: how long a run lasts, how it is evaluated and checkpointed.

use std::path::PathBuf;

use clap::Args;
use serde::{Deserialize, Serialize};

use super::{invalid, positive_seconds, seconds, ConfigError};

/// How long a run lasts and how it is evaluated.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct RunConfig {
    /// Seed for every RNG of the run (network init, replay sampling, environments, ε draws).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after N episodes in total (the original: 200).
    #[arg(long, value_name = "N")]
    pub episodes: Option<u64>,
    /// Stop after N env steps in total [default: 100000 if no other limit is given].
    #[arg(long, value_name = "N")]
    pub env_steps: Option<u64>,
    /// Write DIR/checkpoint.bin every S seconds during training (0: only at the end).
    #[arg(long, default_value_t = 60.0, value_name = "S")]
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every: f64,
    /// Checkpoints also hold the replay buffer, so `--resume` goes on with it (bigger files).
    #[arg(long)]
    #[serde(default)]
    pub checkpoint_replay: bool,
    /// Do not stop on --episodes before this many env steps (so a run gives both an
    /// episode budget and an env-step budget).
    #[arg(long, default_value_t = 0, value_name = "N")]
    #[serde(default)]
    pub min_env_steps: u64,
    /// Stop at the first periodic greedy evaluation whose mean return reaches --solve-return.
    #[arg(long)]
    pub until_solved: bool,
    /// Stop after S seconds of wall-clock time.
    #[arg(long, value_name = "S")]
    pub max_seconds: Option<f64>,
    /// Run a greedy evaluation every N env steps (0: only at the end). Evaluations run
    /// on their own thread beside training (inline runs: in the loop).
    #[arg(long, default_value_t = 1000, value_name = "N")]
    pub eval_every: u64,
    /// Episodes per greedy evaluation.
    #[arg(long, default_value_t = 20, value_name = "N")]
    pub eval_episodes: u32,
    /// Mean greedy return that counts as solved [default: the env's threshold in
    /// Gymnasium's registry: CartPole 475, Acrobot −100, MountainCar −110].
    #[arg(long, value_name = "R", allow_negative_numbers = true)]
    pub solve_return: Option<f64>,
    /// Output directory [default: runs/<env>__<algo>__<seed>__<unix time>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// The run's env-step budget when no limit (`--env-steps`, `--episodes`,
/// `--max-seconds`) is given, and the env steps over which prioritized replay's β is
/// annealed when the run has no env-step limit; also the actor's local-mode default.
pub const DEFAULT_ENV_STEPS: u64 = 100_000;

fn default_checkpoint_every() -> f64 {
    60.0
}

impl RunConfig {
    /// Whether the `--episodes` limit is reached (respecting `--min-env-steps`).
    pub fn episodes_done(&self, episodes: u64, env_steps: u64) -> bool {
        self.episodes.is_some_and(|n| episodes >= n) && env_steps >= self.min_env_steps
    }

    /// The env-step limit in force: the given one, or [`DEFAULT_ENV_STEPS`] when no
    /// limit was given.
    pub fn env_step_limit(&self) -> Option<u64> {
        match (self.env_steps, self.episodes, self.max_seconds) {
            (Some(n), _, _) => Some(n),
            (None, None, None) => Some(DEFAULT_ENV_STEPS),
            _ => None,
        }
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.episodes == Some(0) {
            return Err(invalid("--episodes", 0, "N >= 1"));
        }
        if self.env_steps == Some(0) {
            return Err(invalid("--env-steps", 0, "N >= 1"));
        }
        if let Some(s) = self.max_seconds {
            positive_seconds("--max-seconds", s)?;
        }
        if self.eval_episodes == 0 {
            return Err(invalid("--eval-episodes", 0, "N >= 1"));
        }
        if let Some(r) = self.solve_return.filter(|r| !r.is_finite()) {
            return Err(invalid("--solve-return", r, "a finite mean return"));
        }
        seconds("--checkpoint-every", self.checkpoint_every, Some("only at the end"))?;
        Ok(())
    }
}
