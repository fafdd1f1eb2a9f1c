//! What a run reports: [`Summary`] (`summary.json`), [`StopReason`], and
//! [`RunError`], the one error of a training run. Where a run stands and what faults
//! cost it are [`crate::totals`].

use std::path::{Path, PathBuf};

use serde::Serialize;
use shared::config::Algo;

use crate::totals::Faults;

/// Why training stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StopReason {
    /// An episode, env-step or time limit.
    Limit,
    /// A greedy evaluation reached `--solve-return` under `--until-solved`.
    Solved,
    /// SIGINT or SIGTERM.
    Signal,
}

/// Errors of a training run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] shared::config::ConfigError),
    /// Shared-memory transport failed.
    #[error(transparent)]
    Transport(#[from] link::TransportError),
    /// A file of the run directory could not be written.
    #[error("cannot write {path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        error: std::io::Error,
    },
    /// The checkpoint to resume from does not fit the run.
    #[error("cannot resume: {0}")]
    Resume(String),
    /// The layout does not fit the wire config.
    #[error("--hidden gives {0} layer sizes; at most {max} fit the wire config", max = link::wire::MAX_LAYER_SIZES)]
    TooManyLayers(usize),
    /// The environment refused a step (a bug if it happens).
    #[error("environment: {0}")]
    Env(shared::cartpole::StepError),
    /// Weights did not fit the actor's network (a bug if it happens).
    #[error("policy: {0}")]
    Policy(shared::mlp::MlpError),
}

impl From<shared::cartpole::StepError> for RunError {
    fn from(e: shared::cartpole::StepError) -> Self {
        Self::Env(e)
    }
}

impl From<shared::mlp::MlpError> for RunError {
    fn from(e: shared::mlp::MlpError) -> Self {
        Self::Policy(e)
    }
}

impl From<std::convert::Infallible> for RunError {
    fn from(never: std::convert::Infallible) -> Self {
        match never {}
    }
}

/// Maps an I/O error on `path` to [`RunError::Io`].
pub fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |error| RunError::Io { path: path.to_owned(), error }
}

/// What `summary.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// `inline` or `multiprocess`.
    pub mode: &'static str,
    /// The env's Gymnasium id (`CartPole-v1`, `Acrobot-v1`, `MountainCar-v0`).
    pub env: String,
    /// The mean greedy return that counts as solved (`--solve-return`, or the env's
    /// threshold).
    pub solve_return: f64,
    /// `dqn` or `ddqn`.
    pub algo: Algo,
    /// Prioritized replay ran (`--per`).
    pub per: bool,
    /// The n-step return length (`--n-step`; 1: one-step targets).
    pub n_step: usize,
    /// The network had a dueling head (`--dueling`).
    pub dueling: bool,
    /// Actor count (1 inline).
    pub actors: u32,
    /// Run seed.
    pub seed: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Env steps taken for training (evaluation steps not counted).
    pub env_steps: u64,
    /// Learner updates.
    pub updates: u64,
    /// Wall-clock seconds.
    pub wall_s: f64,
    /// Env steps per second.
    pub env_steps_per_s: f64,
    /// Updates per second.
    pub updates_per_s: f64,
    /// Transitions emitted by actors.
    pub transitions_sent: u64,
    /// Transitions taken in by the learner.
    pub transitions_received: u64,
    /// Transitions lost between them.
    pub transitions_dropped: u64,
    /// Mean learner updates between acting and training on a transition.
    pub mean_policy_lag: f64,
    /// Mean return of the last 20 episodes.
    pub mean_return_last_20: f64,
    /// Greedy mean return over `eval_episodes` at the end.
    pub eval_mean_return: f64,
    /// Best periodic greedy evaluation.
    pub best_eval_mean_return: Option<f64>,
    /// Seconds to the first evaluation reaching `solve_return`.
    pub solved_at_s: Option<f64>,
    /// Env steps at that evaluation.
    pub solved_at_env_steps: Option<u64>,
    /// Episodes at that evaluation.
    pub solved_at_episode: Option<u64>,
    /// Transition batches refused whole (a header that cannot be trusted: protocol,
    /// count, actor index against its slot, or seq / sent_total against the sender's
    /// earlier batches); booked nowhere. This learner process's part of the run.
    pub malformed_batches: u64,
    /// Transitions refused one by one in batches that were taken (action, non-finite
    /// numbers, flags, step or episode not following the sender's stream); counted in
    /// `transitions_dropped`. This learner process's part.
    pub malformed_transitions: u64,
    /// Transitions of batches that never arrived (a gap in a sender's `seq`: lost on a
    /// bridge link, or refused there); counted in `transitions_dropped`. This part.
    pub transitions_lost: u64,
    /// Transitions taken in whose frame stack could not be rebuilt (a step before them
    /// missing), so they were not stored. This part.
    pub skipped_transitions: u64,
    /// Steps dropped from n-step windows because their actor's stream had a gap (a
    /// lost, refused or skipped step); each would have started one n-step transition.
    /// This part.
    pub nstep_dropped: u64,
    /// Why training stopped: `limit`, `solved` or `signal`.
    pub stop_reason: StopReason,
    /// Run id of a multi-process run.
    pub run_id: Option<String>,
    /// CPU seconds (user + system) the learner process used, all threads.
    pub cpu_s: f64,
    /// The learner process's memory at the end, in bytes (peak RSS, private and
    /// shared resident memory); absent where the kernel does not say.
    pub memory: Option<shared::sys::Memory>,
    /// Threads each update ran on (`--learner-threads`, `auto` resolved).
    pub learner_threads: usize,
    /// Environments per actor (`--envs-per-actor`; 1 inline).
    pub envs_per_actor: u32,
    /// Weight versions published to actors (multi-process runs).
    pub weights_published: u64,
    /// Seconds the learner spent building and publishing the run's status for
    /// `learner top` (4 times a second), over this part of the run.
    pub status_s: f64,
    /// Whether `checkpoint.bin` was written at the end (a failed write is reported, not fatal).
    pub checkpoint_written: bool,
    /// What crashes and restarts cost the run (all zero inline).
    #[serde(flatten)]
    pub faults: Faults,
}
