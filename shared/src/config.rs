//! The run's configuration: one typed struct per concern, each a `clap::Args`
//! (every `///` line becomes `--help`) and `serde` (the whole config is written to
//! `config.json` at the start of a run).
//!
//! [`TrainConfig`] gathers them. `--preset original` sets the original study's
//! values for every option the user did not give on the command line (see
//! [`TrainConfig::apply_preset`]); [`TrainConfig::validate`] refuses inconsistent
//! values before anything starts.

use std::path::PathBuf;

use clap::parser::ValueSource;
use clap::{ArgMatches, Args, ValueEnum};
use serde::{Deserialize, Serialize};

use crate::cartpole::{NUM_ACTIONS, STATE_DIM};
use crate::mlp::Layout;
use crate::optim::OptimizerSpec;
use crate::schedule::EpsilonSchedule;

/// A configuration that cannot run, naming the flag, the value and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid value {value} for {flag}: {expected}")]
pub struct ConfigError {
    /// The flag, as `--batch`.
    pub flag: &'static str,
    /// The offending value, as given.
    pub value: String,
    /// What is allowed.
    pub expected: String,
}

/// A [`ConfigError`] for `flag` given `value`, with what was expected.
pub fn invalid(flag: &'static str, value: impl ToString, expected: impl Into<String>) -> ConfigError {
    ConfigError { flag, value: value.to_string(), expected: expected.into() }
}

/// The one check every duration flag of every binary goes through: `seconds` given
/// for `flag` as a finite number of seconds, above 0 (or 0 too, where `zero` says
/// what 0 means), that a [`Duration`](std::time::Duration) can hold; else an error
/// naming the flag (`1e30`, `-1`, `nan` and `inf` are all refused, none panics).
pub fn seconds(flag: &'static str, seconds: f64, zero: Option<&str>) -> Result<std::time::Duration, ConfigError> {
    let allowed = seconds > 0.0 || (zero.is_some() && seconds == 0.0);
    let expected = || match zero {
        None => "seconds > 0 (at most 1.8e19)".to_string(),
        Some(off) => format!("seconds >= 0 (0: {off}; at most 1.8e19)"),
    };
    std::time::Duration::try_from_secs_f64(seconds)
        .ok()
        .filter(|_| allowed)
        .ok_or_else(|| invalid(flag, seconds, expected()))
}

/// [`seconds`] for a flag whose duration must be above 0.
pub fn positive_seconds(flag: &'static str, s: f64) -> Result<std::time::Duration, ConfigError> {
    seconds(flag, s, None)
}

/// Network shape.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct NetworkConfig {
    /// Hidden layer widths, comma-separated (ReLU). The original study: 200,200,200,200,200.
    #[arg(long, value_delimiter = ',', default_value = "64,64", value_name = "W,W,...")]
    pub hidden: Vec<usize>,
    /// Past states stacked into one observation (k; input width 4·k). The original: 4.
    #[arg(long, default_value_t = 1, value_name = "K")]
    pub frames: usize,
}

impl NetworkConfig {
    /// The MLP layout: `4·frames → hidden… → 2`.
    pub fn layout(&self) -> Result<Layout, ConfigError> {
        let input = STATE_DIM
            .checked_mul(self.frames)
            .ok_or_else(|| invalid("--frames", self.frames, "K small enough that 4·K is a width"))?;
        Layout::new(input, &self.hidden, NUM_ACTIONS).map_err(|e| match e {
            crate::mlp::MlpError::TooLarge(_) if self.hidden.iter().all(|&w| w > 0) => {
                invalid("--hidden", self.hidden_str(), "widths whose parameter count a computer can hold")
            }
            _ => invalid("--hidden", self.hidden_str(), "a comma-separated list of positive widths, e.g. 64,64"),
        })
    }

    fn hidden_str(&self) -> String {
        self.hidden.iter().map(ToString::to_string).collect::<Vec<_>>().join(",")
    }
}

/// Exploration: at most one of the three schedule flags; without any, the linear default.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct ExplorationConfig {
    /// Constant ε (the original study: 0.09).
    #[arg(long, value_name = "EPS", conflicts_with_all = ["epsilon_decay", "epsilon_linear", "epsilon_apex"])]
    pub epsilon: Option<f64>,
    /// Ape-X per-actor constant ε_i = 0.4^(1 + 7·i/(N−1)) over the N actors (multi-process runs).
    #[arg(long, conflicts_with_all = ["epsilon_decay", "epsilon_linear"])]
    pub epsilon_apex: bool,
    /// Exponential decay END + (START−END)·exp(−steps/DECAY), the original's "dynamic ε" (steps counted per actor).
    #[arg(long, value_name = "START,END,DECAY", value_delimiter = ',', conflicts_with = "epsilon_linear")]
    pub epsilon_decay: Option<Vec<f64>>,
    /// Linear decay from START to END over STEPS env steps, then flat [default: 1.0,0.05,10000].
    #[arg(long, value_name = "START,END,STEPS", value_delimiter = ',')]
    pub epsilon_linear: Option<Vec<f64>>,
}

impl ExplorationConfig {
    /// The schedule these flags describe.
    pub fn schedule(&self) -> Result<EpsilonSchedule, ConfigError> {
        let prob = |flag, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(v)
            } else {
                Err(invalid(flag, v, "a probability in [0, 1]"))
            }
        };
        if let Some(e) = self.epsilon {
            return Ok(EpsilonSchedule::Constant { epsilon: prob("--epsilon", e)? });
        }
        if self.epsilon_apex {
            // Actor 0's value; each actor derives its own from its index (see `wire`).
            return Ok(EpsilonSchedule::Constant { epsilon: APEX_BASE });
        }
        if let Some(v) = &self.epsilon_decay {
            let (start, end, decay) = triple(v, "--epsilon-decay")?;
            if decay <= 0.0 {
                return Err(invalid("--epsilon-decay", decay, "DECAY > 0 steps"));
            }
            return Ok(EpsilonSchedule::Exponential {
                start: prob("--epsilon-decay", start)?,
                end: prob("--epsilon-decay", end)?,
                decay,
            });
        }
        let (start, end, steps) = match &self.epsilon_linear {
            Some(v) => triple(v, "--epsilon-linear")?,
            None => (1.0, 0.05, 10_000.0),
        };
        if steps < 0.0 || steps.fract() != 0.0 {
            return Err(invalid("--epsilon-linear", steps, "STEPS a whole number >= 0"));
        }
        Ok(EpsilonSchedule::Linear {
            start: prob("--epsilon-linear", start)?,
            end: prob("--epsilon-linear", end)?,
            duration: steps as u64,
        })
    }
}

/// Ape-X's base ε.
pub const APEX_BASE: f64 = 0.4;
/// Ape-X's α.
pub const APEX_ALPHA: f64 = 7.0;

fn triple(v: &[f64], flag: &'static str) -> Result<(f64, f64, f64), ConfigError> {
    match v {
        [a, b, c] => Ok((*a, *b, *c)),
        _ => Err(invalid(flag, format!("{v:?}"), "three comma-separated numbers")),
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

/// The DQN learner's hyperparameters.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct DqnConfig {
    /// Algorithm.
    #[arg(long, value_enum, default_value_t = Algo::Ddqn)]
    pub algo: Algo,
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
    /// Copy the online network into the target every N updates [default: 500].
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
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f32,
    /// Threads for one update: the batch is split between them and the gradients summed.
    /// Results are reproducible for a given thread count.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub learner_threads: usize,
}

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
            (false, None, n) => TargetUpdate::Updates(n.unwrap_or(500)),
        }
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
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
        if self.learner_threads == 0 || self.learner_threads > 64 {
            return Err(invalid("--learner-threads", self.learner_threads, "1 to 64 threads"));
        }
        if self.grad_clamp.is_nan() || self.grad_clamp < 0.0 {
            return Err(invalid("--grad-clamp", self.grad_clamp, "C >= 0 (0 disables)"));
        }
        Ok(())
    }
}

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
    /// Run a greedy evaluation every N env steps (0: only at the end).
    #[arg(long, default_value_t = 2500, value_name = "N")]
    pub eval_every: u64,
    /// Episodes per greedy evaluation.
    #[arg(long, default_value_t = 20, value_name = "N")]
    pub eval_episodes: u32,
    /// Mean greedy return that counts as solved.
    #[arg(long, default_value_t = 475.0, value_name = "R")]
    pub solve_return: f64,
    /// Output directory [default: runs/cartpole__<algo>__<seed>__<unix time>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

fn default_checkpoint_every() -> f64 {
    60.0
}

impl RunConfig {
    /// Whether the `--episodes` limit is reached (respecting `--min-env-steps`).
    pub fn episodes_done(&self, episodes: u64, env_steps: u64) -> bool {
        self.episodes.is_some_and(|n| episodes >= n) && env_steps >= self.min_env_steps
    }

    /// The env-step limit in force: the given one, or 100000 when no limit was given.
    pub fn env_step_limit(&self) -> Option<u64> {
        match (self.env_steps, self.episodes, self.max_seconds) {
            (Some(n), _, _) => Some(n),
            (None, None, None) => Some(100_000),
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
        seconds("--checkpoint-every", self.checkpoint_every, Some("only at the end"))?;
        Ok(())
    }
}

/// A named set of hyperparameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The original study: 4 frames, 5×200 hidden, RMSprop lr 0.01, sum-of-squares loss,
    /// clamp 1, batch 256, γ 0.99, buffer 5000, ε 0.09, target every 10 episodes,
    /// 200 episodes, DQN, truncation treated as terminal.
    Original,
}

/// Everything a training run needs.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Start from a named set of hyperparameters; flags given explicitly still win.
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// Network.
    #[command(flatten)]
    pub network: NetworkConfig,
    /// Exploration.
    #[command(flatten)]
    pub exploration: ExplorationConfig,
    /// Learner.
    #[command(flatten)]
    pub dqn: DqnConfig,
    /// Run length and evaluation.
    #[command(flatten)]
    pub run: RunConfig,
}

impl TrainConfig {
    /// Every flag at its default (what `learner train` with no flags runs).
    pub fn default_values() -> Self {
        #[derive(clap::Parser)]
        struct Defaults {
            #[command(flatten)]
            train: TrainConfig,
        }
        <Defaults as clap::Parser>::parse_from(["defaults"]).train
    }

    /// Applies `--preset` to every option whose value did not come from the command
    /// line. `matches` are the matches of the (sub)command that holds these args.
    pub fn apply_preset(&mut self, matches: &ArgMatches) {
        let Some(Preset::Original) = self.preset else { return };
        let unset = |id: &str| matches.value_source(id) != Some(ValueSource::CommandLine);
        let explored = ["epsilon", "epsilon_decay", "epsilon_linear", "epsilon_apex"].iter().any(|id| !unset(id));
        if unset("hidden") {
            self.network.hidden = vec![200; 5];
        }
        if unset("frames") {
            self.network.frames = 4;
        }
        if !explored {
            self.exploration.epsilon = Some(0.09);
        }
        let d = &mut self.dqn;
        if unset("algo") {
            d.algo = Algo::Dqn;
        }
        if unset("buffer") {
            d.buffer = 5000;
        }
        if unset("batch") {
            d.batch = 256;
        }
        if unset("learning_starts") {
            d.learning_starts = d.batch;
        }
        if unset("target_update_steps") && unset("target_update_episodes") {
            d.target_update_episodes = Some(10);
        }
        if unset("truncation_as_terminal") {
            d.truncation_as_terminal = true;
        }
        if unset("loss") {
            d.loss = LossKind::SumSquares;
        }
        if unset("grad_clamp") {
            d.grad_clamp = 1.0;
        }
        if unset("optimizer") {
            d.optimizer = OptimizerKind::Rmsprop;
        }
        if unset("lr") {
            d.lr = 0.01;
        }
        if unset("episodes") && unset("env_steps") && unset("max_seconds") {
            self.run.episodes = Some(200);
        }
    }

    /// Checks every value before anything starts.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.network.frames == 0 {
            return Err(invalid("--frames", 0, "K >= 1 stacked states"));
        }
        self.network.layout()?;
        self.exploration.schedule()?;
        self.dqn.validate()?;
        self.run.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positive_seconds_refuses_what_no_duration_holds() {
        assert_eq!(positive_seconds("--timeout", 1.5), Ok(std::time::Duration::from_millis(1500)));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e30] {
            let e = positive_seconds("--timeout", bad).unwrap_err();
            assert_eq!((e.flag, e.expected.as_str()), ("--timeout", "seconds > 0 (at most 1.8e19)"), "{bad}");
        }
        assert_eq!(
            positive_seconds("--timeout", 0.0).unwrap_err().to_string(),
            "invalid value 0 for --timeout: seconds > 0 (at most 1.8e19)"
        );
        assert_eq!(seconds("--every", 0.0, Some("off")), Ok(std::time::Duration::ZERO));
        for bad in [-1.0, f64::NAN, f64::NEG_INFINITY, 1e30] {
            assert_eq!(seconds("--every", bad, Some("off")).unwrap_err().flag, "--every", "{bad}");
        }
    }
    use clap::{CommandFactory, FromArgMatches, Parser};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        train: TrainConfig,
    }

    fn parse(args: &[&str]) -> Result<TrainConfig, ConfigError> {
        let mut argv = vec!["x"];
        argv.extend_from_slice(args);
        let m = Cli::command().try_get_matches_from(argv).expect("clap accepts");
        let mut cfg = Cli::from_arg_matches(&m).unwrap().train;
        cfg.apply_preset(&m);
        cfg.validate().map(|_| cfg)
    }

    #[test]
    fn original_preset_sets_the_study_values() {
        let c = parse(&["--preset", "original"]).unwrap();
        assert_eq!(c.network.layout().unwrap().to_string(), "16-200-200-200-200-200-2");
        assert_eq!(c.exploration.schedule().unwrap(), EpsilonSchedule::Constant { epsilon: 0.09 });
        assert_eq!((c.dqn.buffer, c.dqn.batch, c.dqn.learning_starts), (5000, 256, 256));
        assert_eq!(c.dqn.target_update(), TargetUpdate::Episodes(10));
        assert_eq!(c.dqn.optimizer_spec(), OptimizerSpec::rmsprop(0.01));
        assert_eq!((c.dqn.loss, c.dqn.grad_clamp, c.dqn.algo), (LossKind::SumSquares, 1.0, Algo::Dqn));
        assert!(c.dqn.truncation_as_terminal);
        assert_eq!(c.run.episodes, Some(200));
        assert_eq!(c.run.env_step_limit(), None);
    }

    #[test]
    fn explicit_flags_beat_the_preset() {
        let c = parse(&["--preset", "original", "--frames", "1", "--algo", "ddqn", "--epsilon-decay", "0.9,0.05,1000"])
            .unwrap();
        assert_eq!(c.network.frames, 1);
        assert_eq!(c.dqn.algo, Algo::Ddqn);
        assert!(matches!(c.exploration.schedule().unwrap(), EpsilonSchedule::Exponential { .. }));
        assert_eq!(c.dqn.buffer, 5000);
    }

    #[test]
    fn truncation_can_be_switched_off_under_the_preset() {
        assert!(parse(&["--preset", "original", "--truncation-as-terminal"]).unwrap().dqn.truncation_as_terminal);
        assert!(
            !parse(&["--preset", "original", "--truncation-as-terminal=false"]).unwrap().dqn.truncation_as_terminal
        );
        assert!(parse(&["--truncation-as-terminal=true"]).unwrap().dqn.truncation_as_terminal);
        assert!(!parse(&[]).unwrap().dqn.truncation_as_terminal);
    }

    #[test]
    fn min_env_steps_holds_the_episode_limit_back() {
        let c = parse(&["--episodes", "200", "--min-env-steps", "5000"]).unwrap();
        assert!(!c.run.episodes_done(200, 4999));
        assert!(!c.run.episodes_done(199, 9000));
        assert!(c.run.episodes_done(200, 5000));
        let plain = parse(&["--episodes", "200"]).unwrap();
        assert!(plain.run.episodes_done(200, 10));
    }

    #[test]
    fn defaults_are_valid() {
        let c = parse(&[]).unwrap();
        assert_eq!(c.run.env_step_limit(), Some(100_000));
        assert_eq!(c.dqn.target_update(), TargetUpdate::Updates(500));
    }

    #[test]
    fn bad_values_name_the_flag() {
        let e = parse(&["--batch", "512", "--buffer", "300"]).unwrap_err();
        assert_eq!(e.flag, "--batch");
        assert!(e.to_string().contains("512") && e.to_string().contains("300"), "{e}");
        assert_eq!(parse(&["--frames", "0"]).unwrap_err().flag, "--frames");
        assert_eq!(parse(&["--epsilon", "1.5"]).unwrap_err().flag, "--epsilon");
        assert_eq!(parse(&["--hidden", "64,0"]).unwrap_err().flag, "--hidden");
        assert_eq!(parse(&["--target-update-steps", "0"]).unwrap_err().flag, "--target-update-steps");
    }
}
