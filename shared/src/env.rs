//! The environment interface every role steps through: [`Env`], the registry of the
//! environments this crate ports ([`EnvId`], with each one's [`EnvSpec`]), and what a
//! step returns.
//!
//! An environment keeps its internal state in `f64`, as Gymnasium's classic-control
//! environments do, and hands out `f32` observations padded to [`MAX_OBS_DIM`]
//! ([`Obs`]): the first [`EnvSpec::obs_dim`] entries are the observation, the rest are
//! 0. A fixed-size observation keeps [`crate::transition::Transition`] a plain
//! fixed-size record that can be written in place into shared memory for any env.
//! Each environment includes its Gymnasium `TimeLimit`: `truncated` is set on the step
//! that reaches [`EnvSpec::time_limit`], reported apart from `terminated`.
//!
//! To add an environment: write a type that implements [`Env`] (a port that keeps
//! Gymnasium's operation order, see `docs/envs.md`), give it a variant of [`EnvId`]
//! and an [`EnvSpec`], and a fixture from Gymnasium for the conformance test.

use rand::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::acrobot::Acrobot;
use crate::cartpole::CartPole;
use crate::mountain_car::MountainCar;

/// The largest observation any environment here may have (Acrobot-v1 has 6; 8 leaves
/// room for LunarLander's).
pub const MAX_OBS_DIM: usize = 8;

/// An observation padded with zeros to [`MAX_OBS_DIM`] floats.
pub type Obs = [f32; MAX_OBS_DIM];

/// The first `obs.len()` entries of an observation, the rest zero.
pub fn padded(obs: &[f32]) -> Obs {
    let mut out = [0.0; MAX_OBS_DIM];
    out[..obs.len()].copy_from_slice(obs);
    out
}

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
        /// The env's id.
        env: &'static str,
        /// How many actions it has.
        actions: usize,
    },
}

/// The outcome of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Observation after the step (padded, see [`Obs`]).
    pub obs: Obs,
    /// The step's reward.
    pub reward: f32,
    /// The episode reached a terminal state (no bootstrap).
    pub terminated: bool,
    /// The time limit was reached (can coincide with `terminated`).
    pub truncated: bool,
}

/// What a run needs to know about an environment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvSpec {
    /// Which one.
    pub id: EnvId,
    /// Gymnasium's id, e.g. `CartPole-v1`.
    pub name: &'static str,
    /// Floats in an observation.
    pub obs_dim: usize,
    /// Floats in the internal state (`f64`; what the conformance command reads and writes).
    pub state_dim: usize,
    /// Names of the internal state's entries, in order.
    pub state_names: &'static [&'static str],
    /// Discrete actions, `0..num_actions`.
    pub num_actions: usize,
    /// Gymnasium's `max_episode_steps`.
    pub time_limit: u32,
    /// Gymnasium's `reward_threshold`: the mean return that counts as solved.
    pub solved_return: f64,
    /// The lowest and highest return an episode can have (for plots).
    pub return_range: (f64, f64),
}

/// One environment with its time limit.
pub trait Env: Send + std::fmt::Debug {
    /// What it is.
    fn spec(&self) -> &'static EnvSpec;
    /// Starts an episode from a start state drawn from `rng` (Gymnasium's reset
    /// distribution, drawn from this crate's RNG rather than NumPy's, so seeds do not
    /// map to Gymnasium's seeds) and returns its observation.
    fn reset(&mut self, rng: &mut dyn RngCore) -> Obs;
    /// Places the environment in `state` ([`EnvSpec::state_dim`] floats, the
    /// internal `f64` state) with its step counter at 0.
    ///
    /// # Panics
    /// If `state` has another length (callers check it first).
    fn set_state(&mut self, state: &[f64]);
    /// The full-precision internal state.
    fn state(&self) -> &[f64];
    /// The current observation.
    fn obs(&self) -> Obs;
    /// Steps taken in this episode.
    fn elapsed_steps(&self) -> u32;
    /// Applies `action` for one step.
    fn step(&mut self, action: u32) -> Result<Step, StepError>;

    /// [`Env::reset`] from an RNG seeded with `seed`.
    fn reset_with_seed(&mut self, seed: u64) -> Obs {
        self.reset(&mut rand::rngs::StdRng::seed_from_u64(seed))
    }
}

/// The environments this crate ports (`--env`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EnvId {
    /// Gymnasium's CartPole-v1: balance a pole on a cart (2 actions, 4 observations, 500 steps).
    #[default]
    #[value(name = "cartpole", alias = "CartPole-v1")]
    CartPole,
    /// Gymnasium's Acrobot-v1: swing a two-link arm's tip above a line (3 actions, 6
    /// observations, 500 steps).
    #[value(name = "acrobot", alias = "Acrobot-v1")]
    Acrobot,
    /// Gymnasium's MountainCar-v0: drive an underpowered car up a hill (3 actions, 2
    /// observations, 200 steps).
    #[value(name = "mountaincar", alias = "MountainCar-v0")]
    #[serde(rename = "mountaincar")]
    MountainCar,
}

impl EnvId {
    /// Every environment, in wire-code order.
    pub const ALL: [EnvId; 3] = [EnvId::CartPole, EnvId::Acrobot, EnvId::MountainCar];

    /// Its spec.
    pub fn spec(self) -> &'static EnvSpec {
        match self {
            EnvId::CartPole => &crate::cartpole::SPEC,
            EnvId::Acrobot => &crate::acrobot::SPEC,
            EnvId::MountainCar => &crate::mountain_car::SPEC,
        }
    }

    /// A fresh environment (call [`Env::reset`] before stepping).
    pub fn make(self) -> Box<dyn Env> {
        match self {
            EnvId::CartPole => Box::new(CartPole::new()),
            EnvId::Acrobot => Box::new(Acrobot::new()),
            EnvId::MountainCar => Box::new(MountainCar::new()),
        }
    }

    /// The `--env` name (`cartpole`, `acrobot`, `mountaincar`).
    pub fn flag(self) -> &'static str {
        match self {
            EnvId::CartPole => "cartpole",
            EnvId::Acrobot => "acrobot",
            EnvId::MountainCar => "mountaincar",
        }
    }

    /// Its number on the wire and in checkpoints.
    pub fn code(self) -> u32 {
        self as u32
    }

    /// The env with wire code `code`, if any.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.code() == code)
    }

    /// The env of a run's `config.json` (its `train.env`; none: CartPole, the only
    /// env of the runs from before there were others).
    pub fn of_config(config: &serde_json::Value) -> Result<Self, String> {
        match &config["train"]["env"] {
            serde_json::Value::Null => Ok(EnvId::CartPole),
            v => serde_json::from_value(v.clone()).map_err(|_| {
                let names: Vec<_> = Self::ALL.iter().map(|e| e.flag()).collect();
                format!("config names env {v}, expected one of {}", names.join(", "))
            }),
        }
    }

    /// The env with `--env` name or Gymnasium id `name`, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.flag() == name || e.spec().name == name)
    }
}

impl std::fmt::Display for EnvId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.spec().name)
    }
}

/// The methods of [`Env`] that only read or place `self.state` (a `[f64; N]`) and
/// `self.limit` (a [`TimeLimit`]), the same for every env here; `$spec` is its spec.
macro_rules! state_methods {
    ($spec:expr) => {
        fn spec(&self) -> &'static EnvSpec {
            &$spec
        }

        fn set_state(&mut self, state: &[f64]) {
            self.state.copy_from_slice(state);
            self.limit.restart();
        }

        fn state(&self) -> &[f64] {
            &self.state
        }

        fn elapsed_steps(&self) -> u32 {
            self.limit.elapsed()
        }
    };
}
pub(crate) use state_methods;

/// The step counter and end-of-episode flag of Gymnasium's `TimeLimit` wrapper, shared
/// by the environments here.
#[derive(Debug, Clone, Default)]
pub(crate) struct TimeLimit {
    elapsed: u32,
    done: bool,
}

impl TimeLimit {
    /// A fresh episode.
    pub(crate) fn restart(&mut self) {
        *self = Self::default();
    }

    /// Steps taken.
    pub(crate) fn elapsed(&self) -> u32 {
        self.elapsed
    }

    /// Refuses a step after the end, or an action outside `0..spec.num_actions`.
    pub(crate) fn check(&self, spec: &EnvSpec, action: u32) -> Result<(), StepError> {
        if self.done {
            return Err(StepError::EpisodeOver);
        }
        if action as usize >= spec.num_actions {
            return Err(StepError::InvalidAction { action, env: spec.name, actions: spec.num_actions });
        }
        Ok(())
    }

    /// Counts a step that `terminated` (or not); returns whether it truncates.
    pub(crate) fn count(&mut self, spec: &EnvSpec, terminated: bool) -> bool {
        self.elapsed += 1;
        let truncated = self.elapsed >= spec.time_limit;
        self.done = terminated || truncated;
        truncated
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_env_is_found_by_its_names_and_code() {
        for id in EnvId::ALL {
            assert_eq!(EnvId::from_code(id.code()), Some(id));
            assert_eq!(EnvId::from_name(id.flag()), Some(id));
            assert_eq!(EnvId::from_name(id.spec().name), Some(id));
            assert_eq!(id.spec().id, id);
            assert_eq!(id.make().spec().id, id);
            assert!(id.spec().obs_dim <= MAX_OBS_DIM);
            assert_eq!(id.spec().state_names.len(), id.spec().state_dim);
        }
        assert_eq!(EnvId::from_code(3), None);
        assert_eq!(EnvId::from_name("Pendulum-v1"), None);
        assert_eq!(EnvId::Acrobot.to_string(), "Acrobot-v1");
    }

    #[test]
    fn a_config_names_its_env_or_is_cartpoles() {
        let of = |text: &str| EnvId::of_config(&serde_json::from_str(text).unwrap());
        assert_eq!(of(r#"{"train":{"seed":1}}"#), Ok(EnvId::CartPole));
        assert_eq!(of(r#"{"train":{"env":"mountaincar"}}"#), Ok(EnvId::MountainCar));
        let e = of(r#"{"train":{"env":"pong"}}"#).unwrap_err();
        assert!(e.contains("\"pong\"") && e.contains("cartpole, acrobot, mountaincar"), "{e}");
    }

    #[test]
    fn gymnasium_registry_values() {
        let got: Vec<_> =
            EnvId::ALL.iter().map(|e| (e.spec().name, e.spec().time_limit, e.spec().solved_return)).collect();
        assert_eq!(got, [("CartPole-v1", 500, 475.0), ("Acrobot-v1", 500, -100.0), ("MountainCar-v0", 200, -110.0)]);
    }

    #[test]
    fn observations_are_padded_with_zeros() {
        for id in EnvId::ALL {
            let mut env = id.make();
            let obs = env.reset_with_seed(5);
            assert!(obs[id.spec().obs_dim..].iter().all(|&v| v == 0.0), "{id}");
            assert_eq!(obs, env.obs());
        }
    }

    #[test]
    fn invalid_actions_and_finished_episodes_are_refused() {
        for id in EnvId::ALL {
            let mut env = id.make();
            env.reset_with_seed(1);
            let n = id.spec().num_actions as u32;
            let e = env.step(n).unwrap_err();
            assert_eq!(e, StepError::InvalidAction { action: n, env: id.spec().name, actions: n as usize });
            assert!(e.to_string().contains(&format!("accepts 0 to {}", n - 1)), "{e}");
            let mut steps = 0;
            while !env.step(0).map(|s| s.terminated || s.truncated).unwrap() {
                steps += 1;
            }
            assert!(steps < id.spec().time_limit);
            assert_eq!(env.step(0), Err(StepError::EpisodeOver));
        }
    }
}
