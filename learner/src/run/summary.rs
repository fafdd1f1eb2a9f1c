//! What a run reports and where it stands: [`Summary`] (`summary.json`), [`Faults`],
//! [`RunProgress`] (kept in every checkpoint), [`StopReason`], and [`RunError`], the
//! one error of a training run.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use shared::config::Algo;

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
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The checkpoint to resume from does not fit the run.
    #[error("cannot resume: {0}")]
    Resume(String),
    /// The layout does not fit the wire config.
    #[error("--hidden gives {0} layer sizes; at most {max} fit the wire config", max = link::wire::MAX_LAYER_SIZES)]
    TooManyLayers(usize),
    /// The environment refused a step (a bug if it happens).
    #[error("environment: {0}")]
    Env(#[from] shared::cartpole::StepError),
    /// Weights did not fit the actor's network (a bug if it happens).
    #[error("policy: {0}")]
    Policy(#[from] shared::mlp::MlpError),
}

impl From<std::convert::Infallible> for RunError {
    fn from(never: std::convert::Infallible) -> Self {
        match never {}
    }
}

/// Maps an I/O error on `path` to [`RunError::Io`].
pub fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io { path: path.to_owned(), source }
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

/// Crashes, restarts and resumes of a multi-process run, over all its parts (kept in
/// each checkpoint, so a resumed run goes on counting).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Faults {
    /// Actor processes that took over an index from an earlier one that had sent to
    /// the same learner process (a restart, as the learner saw it).
    pub actor_restarts: u64,
    /// Actor processes that ended without their final batch (killed, crashed): seen
    /// when a new process takes over their index, or at the end.
    pub actor_deaths: u64,
    /// Of `transitions_dropped`, those sent by actor processes that died before their
    /// final batch, beyond their refused and lost ones (dropped = malformed
    /// transitions + transitions lost + these).
    pub transitions_dropped_by_death: u64,
    /// Transitions a resumed learner refused because the actor had sent them before it
    /// saw that the learner was replaced (they belong to the killed learner's books;
    /// not counted as sent, received or dropped).
    pub stale_transitions: u64,
    /// Times the run was resumed from a checkpoint (`--resume`).
    pub learner_resumes: u64,
    /// Episodes a killed learner had logged after its last checkpoint, removed from
    /// metrics.csv on resume (the resumed run goes on from the checkpoint).
    pub episodes_rolled_back: u64,
}

/// Where a run stood at a checkpoint, beyond the learner itself: totals over every
/// part of a resumed run, so its summary covers the whole run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunProgress {
    /// Wall-clock seconds of training so far, over all parts.
    pub wall_s: f64,
    /// Per actor index: env steps taken in from it (its ε-schedule position).
    pub actor_steps: Vec<u64>,
    /// Transitions actors sent, as far as the learner knows (see `Summary`).
    pub transitions_sent: u64,
    /// Transitions taken in.
    pub transitions_received: u64,
    /// Restarts, deaths, resumes and what they cost, over all parts (what
    /// `summary.json` reports).
    pub faults: Faults,
    /// Greedy evaluations done (the next one's seed stream follows).
    pub evals_done: u64,
    /// Best periodic evaluation so far.
    pub best_eval: Option<f64>,
    /// (wall s, env steps, episodes) of the first solving evaluation.
    pub solved: Option<(f64, u64, u64)>,
    /// Weight versions published.
    pub weights_published: u64,
}
