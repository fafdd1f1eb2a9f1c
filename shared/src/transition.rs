//! The transition an actor emits for each environment step.
//!
//! It carries single observations of the env, not stacked ones: the learner rebuilds
//! the frame stack per stream (actor, env) from `step` (0 at an episode's first step) and the
//! states, so stacking `k` frames never multiplies what crosses the process boundary
//! by `k`. The layout is `#[repr(C)]` with fixed-size fields only, ready to be
//! written in place into shared memory: an observation is [`Obs`], padded with zeros
//! to [`crate::env::MAX_OBS_DIM`] floats whatever the env (the run's config says how
//! many are meaningful).

use crate::env::Obs;

/// One environment step as the actor saw it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Transition {
    /// Policy version (learner update count of the weights) that chose `action`.
    pub policy_version: u64,
    /// Actor-local episode number, from 0.
    pub episode: u64,
    /// Index of the actor that produced it.
    pub actor: u32,
    /// Step within the episode, 0 for the first step after reset.
    pub step: u32,
    /// Observation before the action (padded).
    pub state: Obs,
    /// Observation after the action (the true final one on truncation; padded).
    pub next_state: Obs,
    /// Reward received.
    pub reward: f32,
    /// ε the actor used for this step.
    pub epsilon: f32,
    /// Action taken (`0..num_actions`).
    pub action: u8,
    /// 1 if the episode terminated (no bootstrap), else 0.
    pub terminated: u8,
    /// 1 if the episode hit the time limit (bootstrap from `next_state`), else 0.
    pub truncated: u8,
    /// Which of the actor's environments took the step (`actor --envs M`: 0 to M − 1;
    /// 0 with one). Each (actor, env) pair is a stream of its own: its episodes, steps
    /// and states chain, the learner stacks frames and builds n-step returns per stream.
    pub env: u8,
    /// Replay priority the actor computed for this step (`--per-init actor`): its own
    /// network's one-step |TD error| `|r + γ·max_a Q(s′, a) − Q(s, a)|`; 0 when the
    /// learner assigns priorities itself.
    pub priority: f32,
}

const _: () = assert!(std::mem::size_of::<Transition>() == 104);

impl Transition {
    /// Whether this step ended the episode.
    pub fn is_last(&self) -> bool {
        self.terminated != 0 || self.truncated != 0
    }

    /// The index of its stream in a run whose actors have `envs` environments each:
    /// `actor · envs + env`.
    pub fn stream(&self, envs: usize) -> usize {
        self.actor as usize * envs + usize::from(self.env)
    }
}
