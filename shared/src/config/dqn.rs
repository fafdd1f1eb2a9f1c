//! [`DqnConfig`]: the learner's hyperparameters.

use clap::{Args, ValueEnum};
use serde::{Deserialize, Serialize};

use super::{invalid, ConfigError, PriorityConfig};
use crate::optim::OptimizerSpec;

/// `--learner-threads`: a count, or `auto`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Threads {
    /// Exactly this many.
    Count(usize),
    /// Chosen when the run starts ([`Threads::resolve`]); written to config.json as the count chosen.
    Auto(AutoTag),
}

/// The word `auto` (how [`Threads::Auto`] reads and writes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AutoTag {
    /// `auto`.
    Auto,
}

/// CPU one actor process uses in train mode, in cores: measured 0.03–0.04 per actor
/// with 2 actors at the default replay ratio (`docs/benchmarks.md`), rounded up.
pub const ACTOR_CORES_TRAIN: f64 = 0.05;

/// The least work one learner thread gets under `auto`, in multiply-adds of the
/// forward pass (batch × parameters): below it, handing a slice to another thread
/// costs more than it saves. Measured in train mode with 2 actors on 2 cores
/// (`docs/benchmarks.md`, "Issue 16"): the original 16-5×200-2 network at batch 64
/// (10.5 M) ran 1.15× faster on 2 threads; the 4-64-64-2 network at batch 64 (0.3 M)
/// ran 0.57× as fast.
pub const MIN_WORK_PER_THREAD: usize = 4_000_000;

impl Threads {
    /// The count to use. `auto` takes the cores left after `actors` actor processes
    /// on this host (each [`ACTOR_CORES_TRAIN`]; rounded), at least 1, at most one thread per
    /// [`MIN_WORK_PER_THREAD`] of an update's `work` (batch × parameters), and at most 16.
    pub fn resolve(self, cores: usize, actors: usize, work: usize) -> usize {
        match self {
            Self::Count(n) => n,
            Self::Auto(_) => {
                // Rounded: 2 cores with 2 actors (0.1 core) give the learner 2 threads.
                let free = (cores as f64 - actors as f64 * ACTOR_CORES_TRAIN).round().max(1.0) as usize;
                free.min((work / MIN_WORK_PER_THREAD).max(1)).min(16)
            }
        }
    }

    /// The count if one is set (`auto` not yet resolved: `None`).
    pub fn count(self) -> Option<usize> {
        match self {
            Self::Count(n) => Some(n),
            Self::Auto(_) => None,
        }
    }
}

#[cfg(test)]
mod threads_tests {
    use super::*;

    #[test]
    fn auto_takes_the_cores_the_actors_leave_within_the_batch() {
        let auto = Threads::Auto(AutoTag::Auto);
        let original = 256 * 161_002;
        assert_eq!(auto.resolve(2, 2, original), 2, "2 actors need 0.1 core of 2");
        assert_eq!(auto.resolve(16, 16, original), 10, "15 cores, but 41 M of work makes 10 slices");
        assert_eq!(auto.resolve(2, 2, original / 4), 2, "the original network at batch 64");
        assert_eq!(auto.resolve(16, 16, 4 * original), 15);
        assert_eq!(auto.resolve(64, 0, 100 * original), 16, "at most 16");
        assert_eq!(auto.resolve(1, 8, original), 1, "at least 1");
        assert_eq!(auto.resolve(8, 0, 256 * 4_675), 1, "the default network is not split");
        assert_eq!(Threads::Count(3).resolve(64, 0, 16), 3, "a count is kept");
        assert_eq!("auto".parse::<Threads>(), Ok(auto));
        assert_eq!("4".parse::<Threads>(), Ok(Threads::Count(4)));
        assert!("four".parse::<Threads>().unwrap_err().to_string().contains("'four'"));
        assert_eq!(serde_json::to_string(&auto).unwrap(), "\"auto\"");
        assert_eq!(serde_json::from_str::<Threads>("2").unwrap(), Threads::Count(2));
    }
}

impl std::fmt::Display for Threads {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Count(n) => write!(f, "{n}"),
            Self::Auto(_) => f.write_str("auto"),
        }
    }
}

/// `--learner-threads` given neither a count nor `auto` (the value given).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("'{0}' is not a thread count or auto")]
pub struct ThreadsError(pub String);

impl std::str::FromStr for Threads {
    type Err = ThreadsError;
    fn from_str(s: &str) -> Result<Self, ThreadsError> {
        if s == "auto" {
            return Ok(Self::Auto(AutoTag::Auto));
        }
        s.parse().map(Self::Count).map_err(|_| ThreadsError(s.to_string()))
    }
}

/// DQN or Double DQN.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// Bootstrap from max_a Q_target(s', a).
    Dqn,
    /// Choose a' with the online network, value it with the target network (van Hasselt et al. 2016).
    Ddqn,
    /// The original study's Double DQN: choose a' with a separate copy of the online
    /// network, refreshed every --selector-refresh-episodes episodes (20), and value it
    /// with the target network.
    #[value(name = "ddqn-original")]
    #[serde(rename = "ddqn-original")]
    DdqnOriginal,
}

impl Algo {
    /// Its `--algo` name.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Dqn => "dqn",
            Algo::Ddqn => "ddqn",
            Algo::DdqnOriginal => "ddqn-original",
        }
    }
}

/// The TD loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LossKind {
    /// Σ δ² over the batch (the original study).
    SumSquares,
    /// Mean of δ² over the batch (CleanRL).
    Mse,
    /// Mean Huber loss with threshold 1 (smooth L1; Stable-Baselines3).
    Huber,
}

/// The optimizer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimizerKind {
    /// Adam with PyTorch's defaults (betas 0.9/0.999, eps 1e-8).
    Adam,
    /// RMSprop with PyTorch's defaults (alpha 0.99, eps 1e-8, no momentum; the original study).
    Rmsprop,
}

fn default_selector_refresh() -> u64 {
    20
}

/// The DQN learner's hyperparameters.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct DqnConfig {
    /// Algorithm.
    #[arg(long, value_enum, default_value_t = Algo::Ddqn)]
    pub algo: Algo,
    /// `--algo ddqn-original`: copy the online network into the action selector every
    /// N episodes (all actors' episodes together; the original: 20).
    #[arg(long, default_value_t = 20, value_name = "N")]
    #[serde(default = "default_selector_refresh")]
    pub selector_refresh_episodes: u64,
    /// Discount factor γ.
    #[arg(long, default_value_t = 0.99)]
    pub gamma: f32,
    /// Replay buffer capacity in transitions (the original: 5000).
    #[arg(long, default_value_t = 50_000)]
    pub buffer: usize,
    /// Minibatch size (the original: 256).
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    /// Transitions in the buffer before training starts (at least --batch).
    #[arg(long, default_value_t = 1000)]
    pub learning_starts: usize,
    /// Learner updates per received env step (the original: 1).
    #[arg(long, default_value_t = 1.0)]
    pub updates_per_step: f64,
    /// Copy the online network into the target every N updates [default: 250].
    #[arg(long, value_name = "N", conflicts_with = "target_update_episodes")]
    pub target_update_steps: Option<u64>,
    /// Copy the online network into the target every N finished episodes (the original: 10).
    #[arg(long, value_name = "N")]
    pub target_update_episodes: Option<u64>,
    /// Ablation: no target network, bootstrap from the online network.
    #[arg(long)]
    pub no_target: bool,
    /// Ablation: no replay; each transition is trained on once, in consecutive batches of --batch.
    #[arg(long)]
    pub no_replay: bool,
    /// Control for `--no-replay` with as many updates as a replay run: keep only the
    /// newest --batch transitions and train on all of them, --updates-per-step times per
    /// env step stored (never sampled; each transition is trained on up to --batch times).
    #[arg(long, requires = "no_replay")]
    #[serde(default)]
    pub no_replay_matched: bool,
    /// Treat the 500-step truncation as terminal (no bootstrap), as the original did;
    /// `--truncation-as-terminal=false` turns it off under `--preset original`.
    #[arg(long, action = clap::ArgAction::Set, num_args = 0..=1, require_equals = true,
          default_missing_value = "true", default_value_t = false, value_name = "BOOL")]
    pub truncation_as_terminal: bool,
    /// TD loss.
    #[arg(long, value_enum, default_value_t = LossKind::Huber)]
    pub loss: LossKind,
    /// Clamp each gradient element to [-C, C] before the step; 0 disables (the original: 1).
    #[arg(long, default_value_t = 10.0, value_name = "C")]
    pub grad_clamp: f32,
    /// Optimizer.
    #[arg(long, value_enum, default_value_t = OptimizerKind::Adam)]
    pub optimizer: OptimizerKind,
    /// Learning rate (the original: 0.01 with RMSprop).
    #[arg(long, default_value_t = 2e-3)]
    pub lr: f32,
    /// Threads for one update, from a pool started once: the batch's forward and backward
    /// passes are split between them, then the gradient sum and the optimizer step over
    /// slices of the parameters. `auto` picks from the cores and the actors' measured need
    /// (see [`Threads::resolve`]). Results are reproducible for a given thread count.
    #[arg(long, default_value_t = Threads::Count(1), value_name = "N|auto")]
    pub learner_threads: Threads,
    /// n-step returns: bootstrap from the state N steps on with γ^N, the rewards between
    /// summed (cut at an episode's end), built per actor stream in the learner (the
    /// original: 1).
    #[arg(long, default_value_t = 5, value_name = "N")]
    #[serde(default = "one")]
    pub n_step: usize,
    /// Prioritized replay.
    #[command(flatten)]
    #[serde(default)]
    pub priority: PriorityConfig,
}

fn one() -> usize {
    1
}

/// Target refresh period in updates when no target flag is given.
pub const DEFAULT_TARGET_UPDATE_STEPS: u64 = 250;

/// Longest n-step window (`--n-step`): CartPole's episodes are at most 500 steps.
pub const MAX_N_STEP: usize = 500;

/// When a target network is refreshed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetUpdate {
    /// No target network.
    None,
    /// Every N learner updates.
    Updates(u64),
    /// Every N finished episodes.
    Episodes(u64),
}

impl DqnConfig {
    /// The optimizer with its hyperparameters.
    pub fn optimizer_spec(&self) -> OptimizerSpec {
        match self.optimizer {
            OptimizerKind::Adam => OptimizerSpec::adam(self.lr),
            OptimizerKind::Rmsprop => OptimizerSpec::rmsprop(self.lr),
        }
    }

    /// The target refresh rule these flags describe.
    pub fn target_update(&self) -> TargetUpdate {
        match (self.no_target, self.target_update_episodes, self.target_update_steps) {
            (true, _, _) => TargetUpdate::None,
            (false, Some(n), _) => TargetUpdate::Episodes(n),
            (false, None, n) => TargetUpdate::Updates(n.unwrap_or(DEFAULT_TARGET_UPDATE_STEPS)),
        }
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.selector_refresh_episodes == 0 {
            return Err(invalid("--selector-refresh-episodes", 0, "N >= 1 episodes"));
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return Err(invalid("--gamma", self.gamma, "a discount in [0, 1]"));
        }
        if self.batch == 0 {
            return Err(invalid("--batch", self.batch, "a batch size >= 1"));
        }
        if self.buffer == 0 {
            return Err(invalid("--buffer", self.buffer, "a capacity >= 1"));
        }
        if self.batch > self.buffer {
            return Err(invalid("--batch", self.batch, format!("at most --buffer ({})", self.buffer)));
        }
        if !(self.updates_per_step > 0.0 && self.updates_per_step.is_finite()) {
            return Err(invalid("--updates-per-step", self.updates_per_step, "a number > 0"));
        }
        if self.target_update_steps == Some(0) {
            return Err(invalid("--target-update-steps", 0, "N >= 1"));
        }
        if self.target_update_episodes == Some(0) {
            return Err(invalid("--target-update-episodes", 0, "N >= 1"));
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(invalid("--lr", self.lr, "a learning rate > 0"));
        }
        if let Threads::Count(n @ (0 | 65..)) = self.learner_threads {
            return Err(invalid("--learner-threads", n, "1 to 64 threads, or auto"));
        }
        if self.grad_clamp.is_nan() || self.grad_clamp < 0.0 {
            return Err(invalid("--grad-clamp", self.grad_clamp, "C >= 0 (0 disables)"));
        }
        if !(1..=MAX_N_STEP).contains(&self.n_step) {
            return Err(invalid("--n-step", self.n_step, format!("N in 1..={MAX_N_STEP}")));
        }
        if self.no_replay_matched && !self.no_replay {
            return Err(invalid("--no-replay-matched", "without --no-replay", "--no-replay as well"));
        }
        if self.no_replay_matched && self.learning_starts > self.batch {
            return Err(invalid(
                "--learning-starts",
                self.learning_starts,
                format!("at most --batch ({}) with --no-replay-matched, which holds one batch", self.batch),
            ));
        }
        if self.priority.per && self.no_replay {
            return Err(invalid("--per", "with --no-replay", "a replay buffer to prioritize (drop one of them)"));
        }
        self.priority.validate()
    }
}
