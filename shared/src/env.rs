//! The environment interface every role steps through: [`Env`], what a run needs to
//! know of an environment ([`EnvSpec`]), and what a step returns.
//!
//! This module knows no particular environment: the ports this crate ships and their
//! registry (`--env`) are in [`crate::envs`], and any other crate can implement [`Env`]
//! for its own environment and run the whole system with it (`docs/envs.md`).
//!
//! An environment hands out its observation as a slice of exactly
//! [`EnvSpec::obs_dim`] `f32`s ([`Env::obs`]), 1 to [`MAX_OBS_DIM`] of them; nothing
//! is padded. Each environment includes its time limit (Gymnasium's `TimeLimit`):
//! `truncated` is set on the step that reaches [`EnvSpec::time_limit`], reported apart
//! from `terminated` ([`TimeLimit`] keeps that count for an env that wants it).

use std::borrow::Cow;

use rand::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

/// The largest observation a run may have, in floats (`EnvSpec::obs_dim`): room for
/// Atari's 128-byte RAM and a robot's state.
pub const MAX_OBS_DIM: usize = 256;

/// The most discrete actions an env may have (an action is one byte on the wire).
pub const MAX_ACTIONS: usize = 256;

/// What [`Env::step`] refuses.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StepError {
    /// The episode already ended (terminated or truncated); call `reset` first.
    #[error("step called on a finished episode (terminated or truncated); call reset first")]
    EpisodeOver,
    /// The action is not one of the env's.
    #[error("invalid action {action}: {env} accepts 0 to {}", actions - 1)]
    InvalidAction {
        /// The action given.
        action: u32,
        /// The env's name.
        env: Cow<'static, str>,
        /// How many actions it has.
        actions: usize,
    },
}

/// The outcome of one step; the observation after it is [`Env::obs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The step's reward.
    pub reward: f32,
    /// The episode reached a terminal state (no bootstrap).
    pub terminated: bool,
    /// The time limit was reached (can coincide with `terminated`).
    pub truncated: bool,
}

/// What a run needs to know about an environment. As JSON (`learner train --env-spec
/// FILE`), one object with exactly these keys:
/// `{"name": "MyEnv-v0", "obs_dim": 6, "num_actions": 3, "time_limit": 500,
/// "solved_return": 100.0, "return_range": [0.0, 500.0]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvSpec {
    /// Its name, e.g. Gymnasium's id `CartPole-v1` (at most [`MAX_ENV_NAME`] bytes).
    pub name: Cow<'static, str>,
    /// Floats in an observation, 1 to [`MAX_OBS_DIM`].
    pub obs_dim: usize,
    /// Discrete actions, `0..num_actions` (1 to [`MAX_ACTIONS`]).
    pub num_actions: usize,
    /// Steps after which an episode is truncated (Gymnasium's `max_episode_steps`).
    pub time_limit: u32,
    /// The mean greedy return that counts as solved (Gymnasium's `reward_threshold`).
    pub solved_return: f64,
    /// The lowest and highest return an episode can have (for plots).
    pub return_range: (f64, f64),
}

/// Longest env name a spec may have (it travels in the wire config).
pub const MAX_ENV_NAME: usize = 64;

/// Why a spec was refused: the field, what it held and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("env spec field `{field}` is {got}, expected {expected}")]
pub struct SpecError {
    /// The field's JSON name.
    pub field: &'static str,
    /// What it held.
    pub got: String,
    /// What it may hold.
    pub expected: String,
}

impl EnvSpec {
    /// Refuses a spec no run can use, naming the field.
    pub fn validate(&self) -> Result<(), SpecError> {
        let bad = |field, got: String, expected: String| Err(SpecError { field, got, expected });
        if self.name.is_empty() || self.name.len() > MAX_ENV_NAME || self.name.chars().any(char::is_control) {
            return bad("name", format!("{:?}", self.name), format!("1 to {MAX_ENV_NAME} bytes of printable text"));
        }
        if !(1..=MAX_OBS_DIM).contains(&self.obs_dim) {
            return bad(
                "obs_dim",
                self.obs_dim.to_string(),
                format!("an observation size of 1 to {MAX_OBS_DIM} floats"),
            );
        }
        if !(1..=MAX_ACTIONS).contains(&self.num_actions) {
            return bad("num_actions", self.num_actions.to_string(), format!("1 to {MAX_ACTIONS} discrete actions"));
        }
        if self.time_limit == 0 {
            return bad("time_limit", "0".into(), "at least 1 step".into());
        }
        if !self.solved_return.is_finite() {
            return bad("solved_return", self.solved_return.to_string(), "a finite number".into());
        }
        let (lo, hi) = self.return_range;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return bad(
                "return_range",
                format!("[{lo}, {hi}]"),
                "two finite numbers [low, high] with low < high".into(),
            );
        }
        Ok(())
    }

    /// A spec from JSON text (unknown keys refused), validated.
    pub fn from_json(text: &str) -> Result<Self, SpecJsonError> {
        let spec: Self = serde_json::from_str(text).map_err(SpecJsonError::NotASpec)?;
        spec.validate()?;
        Ok(spec)
    }

    /// [`Self::from_json`] of the file at `path`; the error names the file.
    pub fn from_json_file(path: &std::path::Path) -> Result<Self, SpecFileError> {
        let text =
            std::fs::read_to_string(path).map_err(|error| SpecFileError::Read { path: path.to_owned(), error })?;
        Self::from_json(&text).map_err(|error| SpecFileError::Spec { path: path.to_owned(), error })
    }
}

/// Why JSON text is not a usable env spec.
#[derive(Debug, thiserror::Error)]
pub enum SpecJsonError {
    /// Not JSON of a spec's shape (or an unknown key).
    #[error("not an env spec: {0}")]
    NotASpec(serde_json::Error),
    /// A spec whose values cannot run.
    #[error(transparent)]
    Invalid(#[from] SpecError),
}

/// Why a spec file (`--env-spec FILE`) is not usable; names the file.
#[derive(Debug, thiserror::Error)]
pub enum SpecFileError {
    /// It could not be read.
    #[error("{}: {error}", path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        error: std::io::Error,
    },
    /// Its text is not a usable spec.
    #[error("{}: {error}", path.display())]
    Spec {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        error: SpecJsonError,
    },
}

/// One environment with its time limit, stepped with discrete actions.
///
/// To run your own environment, implement this (see `examples/gridworld` and
/// `docs/envs.md`): [`Env::obs`] is the current observation, [`EnvSpec::obs_dim`]
/// floats, valid after every [`Env::reset`] and [`Env::step`].
pub trait Env: Send + std::fmt::Debug {
    /// What it is.
    fn spec(&self) -> &EnvSpec;
    /// Starts an episode from a start state drawn from `rng` and returns its
    /// observation (the built-in ports draw Gymnasium's reset distribution from this
    /// crate's RNG rather than NumPy's, so seeds do not map to Gymnasium's seeds).
    fn reset(&mut self, rng: &mut dyn RngCore) -> &[f32];
    /// The current observation ([`EnvSpec::obs_dim`] floats).
    fn obs(&self) -> &[f32];
    /// Steps taken in this episode.
    fn elapsed_steps(&self) -> u32;
    /// Applies `action` for one step; the new observation is [`Env::obs`].
    fn step(&mut self, action: u32) -> Result<Step, StepError>;

    /// [`Env::reset`] from an RNG seeded with `seed`.
    fn reset_with_seed(&mut self, seed: u64) -> &[f32] {
        self.reset(&mut rand::rngs::StdRng::seed_from_u64(seed))
    }

    /// A drawing of the current state (`learner record`), or `None` if this env is
    /// not drawn.
    fn picture(&self) -> Option<crate::picture::Picture> {
        None
    }
}

/// Makes fresh environments of one kind: what every part that builds envs takes
/// (actors, the in-process run, evaluators), so that any [`Env`] can run.
#[derive(Clone)]
pub struct EnvMaker {
    spec: EnvSpec,
    make: std::sync::Arc<dyn Fn() -> Box<dyn Env> + Send + Sync>,
}

impl EnvMaker {
    /// Envs made by `make`, all of `spec`.
    pub fn new(spec: EnvSpec, make: impl Fn() -> Box<dyn Env> + Send + Sync + 'static) -> Self {
        Self { spec, make: std::sync::Arc::new(make) }
    }

    /// The spec of what it makes.
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// A fresh environment (call [`Env::reset`] before stepping).
    pub fn make(&self) -> Box<dyn Env> {
        (self.make)()
    }
}

impl std::fmt::Debug for EnvMaker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "EnvMaker({})", self.spec.name)
    }
}

/// The step counter and end-of-episode flag of Gymnasium's `TimeLimit` wrapper, for
/// any env that wants them (the built-in ports use it).
#[derive(Debug, Clone, Default)]
pub struct TimeLimit {
    elapsed: u32,
    done: bool,
}

impl TimeLimit {
    /// A fresh episode.
    pub fn restart(&mut self) {
        *self = Self::default();
    }

    /// Steps taken.
    pub fn elapsed(&self) -> u32 {
        self.elapsed
    }

    /// Refuses a step after the end, or an action outside `0..spec.num_actions`.
    pub fn check(&self, spec: &EnvSpec, action: u32) -> Result<(), StepError> {
        if self.done {
            return Err(StepError::EpisodeOver);
        }
        if action as usize >= spec.num_actions {
            return Err(StepError::InvalidAction { action, env: spec.name.clone(), actions: spec.num_actions });
        }
        Ok(())
    }

    /// Counts a step that `terminated` (or not); returns whether it truncates.
    pub fn count(&mut self, spec: &EnvSpec, terminated: bool) -> bool {
        self.elapsed += 1;
        let truncated = self.elapsed >= spec.time_limit;
        self.done = terminated || truncated;
        truncated
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec_json(edit: &str) -> String {
        let base = r#"{"name": "MyEnv-v0", "obs_dim": 6, "num_actions": 3, "time_limit": 500, "solved_return": 100.0, "return_range": [0.0, 500.0]}"#;
        let mut v: serde_json::Value = serde_json::from_str(base).unwrap();
        let e: serde_json::Value = serde_json::from_str(edit).unwrap();
        for (k, x) in e.as_object().unwrap() {
            v[k] = x.clone();
        }
        v.to_string()
    }

    #[test]
    fn a_spec_reads_from_json_with_exactly_its_keys() {
        let s = EnvSpec::from_json(&spec_json("{}")).unwrap();
        assert_eq!((s.name.as_ref(), s.obs_dim, s.num_actions, s.time_limit), ("MyEnv-v0", 6, 3, 500));
        assert_eq!((s.solved_return, s.return_range), (100.0, (0.0, 500.0)));
        let e = EnvSpec::from_json(&spec_json(r#"{"colour": 1}"#)).unwrap_err().to_string();
        assert!(e.contains("unknown field `colour`"), "{e}");
        let e = EnvSpec::from_json(r#"{"name": "x"}"#).unwrap_err().to_string();
        assert!(e.contains("missing field"), "{e}");
    }

    #[test]
    fn bad_specs_are_refused_with_the_field_named() {
        for (edit, field) in [
            (r#"{"num_actions": 0}"#, "`num_actions` is 0"),
            (r#"{"num_actions": 257}"#, "`num_actions` is 257"),
            (r#"{"obs_dim": 0}"#, "`obs_dim` is 0"),
            (r#"{"obs_dim": 257}"#, "`obs_dim` is 257, expected an observation size of 1 to 256"),
            (r#"{"time_limit": 0}"#, "`time_limit` is 0"),
            (r#"{"return_range": [5.0, 1.0]}"#, "`return_range` is [5, 1]"),
            (r#"{"name": ""}"#, "`name`"),
        ] {
            let e = EnvSpec::from_json(&spec_json(edit)).unwrap_err().to_string();
            assert!(e.contains(field), "{edit}: {e}");
        }
        // JSON has no infinity: a non-finite threshold comes from code.
        let s = EnvSpec { solved_return: f64::INFINITY, ..EnvSpec::from_json(&spec_json("{}")).unwrap() };
        assert!(s.validate().unwrap_err().to_string().contains("`solved_return` is inf, expected a finite number"));
    }

    #[test]
    fn the_time_limit_truncates_and_refuses_steps_after_the_end() {
        let spec = EnvSpec::from_json(&spec_json(r#"{"time_limit": 2}"#)).unwrap();
        let mut t = TimeLimit::default();
        assert!(t.check(&spec, 3).is_err());
        assert!(!t.count(&spec, false));
        assert!(t.count(&spec, false));
        assert_eq!(t.check(&spec, 0), Err(StepError::EpisodeOver));
        t.restart();
        assert_eq!(t.elapsed(), 0);
        assert!(t.check(&spec, 2).is_ok());
    }
}
