//! Rebuilds stacked observations from the single-state transitions actors send.
//!
//! Each actor's transitions arrive in order; the first step of an episode
//! (`step == 0`) resets that actor's stack with the initial state repeated, and each
//! step pushes the next state. If a step is missing (a gap in `step` or `episode`,
//! e.g. data dropped on the way) that actor's stack cannot be rebuilt until its next
//! episode starts, and the transitions in between are skipped and counted. With one
//! frame there is no history, so nothing is ever skipped.

use link::wire::MAX_ACTORS;
use shared::frames::FrameStack;
use shared::transition::Transition;

#[derive(Debug)]
struct ActorStack {
    stack: FrameStack,
    next_step: u32,
    episode: u64,
    valid: bool,
}

/// Per-actor frame stacks.
#[derive(Debug)]
pub struct Stacker {
    frames: usize,
    /// Floats of one observation.
    obs_dim: usize,
    /// Environments per actor.
    envs: usize,
    /// Indexed by stream (`Transition::stream`).
    actors: Vec<ActorStack>,
    skipped: u64,
}

impl Stacker {
    /// Stacks of `frames` observations of `obs_dim` floats.
    pub fn new(frames: usize, obs_dim: usize) -> Self {
        Self { frames, obs_dim, envs: 1, actors: Vec::new(), skipped: 0 }
    }

    /// Stacks per stream of a run whose actors step `envs` environments each (a
    /// stream is (actor, env), see `Transition::stream`).
    pub fn with_envs(self, envs: usize) -> Self {
        Self { envs: envs.max(1), ..self }
    }

    /// Environments per actor the streams are counted with.
    pub fn envs(&self) -> usize {
        self.envs
    }

    /// Transitions skipped because their actor's stack had a gap.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Writes the stacked `obs` and `next_obs` of `t` (each `obs_dim·frames` floats);
    /// returns false if `t` cannot be stacked (gap) and was skipped.
    /// An actor index of [`MAX_ACTORS`] or more, or an env beyond the run's, is never given a stack (callers check
    /// indices against the run's slots first; this keeps a bad one from allocating).
    pub fn stack(&mut self, t: &Transition<'_>, obs: &mut [f32], next_obs: &mut [f32]) -> bool {
        let (frames, obs_dim) = (self.frames, self.obs_dim);
        let i = t.stream(self.envs);
        if t.actor as usize >= MAX_ACTORS || usize::from(t.env) >= self.envs {
            self.skipped += 1;
            return false;
        }
        if i >= self.actors.len() {
            self.actors.resize_with(i + 1, || ActorStack {
                stack: FrameStack::new(frames, obs_dim),
                next_step: 0,
                episode: 0,
                valid: false,
            });
        }
        let s = &mut self.actors[i];
        if t.step == 0 {
            s.stack.reset(t.state);
            s.valid = true;
        } else if frames == 1 {
            s.stack.reset(t.state);
        } else if !s.valid || t.step != s.next_step || t.episode != s.episode {
            s.valid = false;
            self.skipped += 1;
            return false;
        }
        obs.copy_from_slice(s.stack.as_slice());
        s.stack.push(t.next_state);
        next_obs.copy_from_slice(s.stack.as_slice());
        s.next_step = t.step + 1;
        s.episode = t.episode;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::transition::{OwnedTransition, TransitionMeta};

    fn t(actor: u32, episode: u64, step: u32, x: f32) -> OwnedTransition {
        OwnedTransition {
            meta: TransitionMeta { actor, episode, step, ..Default::default() },
            state: vec![x; 4],
            next_state: vec![x + 1.0; 4],
        }
    }

    #[test]
    fn rebuilds_stacks_per_actor() {
        let mut ing = Stacker::new(2, 4);
        let (mut o, mut n) = ([0.0; 8], [0.0; 8]);
        assert!(ing.stack(&t(0, 0, 0, 1.0).view(), &mut o, &mut n));
        assert_eq!((o, n), ([1.0; 8], [1., 1., 1., 1., 2., 2., 2., 2.]));
        // Another actor interleaved does not disturb actor 0.
        assert!(ing.stack(&t(1, 0, 0, 10.0).view(), &mut o, &mut n));
        assert!(ing.stack(&t(0, 0, 1, 2.0).view(), &mut o, &mut n));
        assert_eq!((o, n), ([1., 1., 1., 1., 2., 2., 2., 2.], [2., 2., 2., 2., 3., 3., 3., 3.]));
    }

    /// With envs per actor, each (actor, env) stream has its own stack: env 1 of actor
    /// 0 interleaved with env 0 does not disturb it, and an env beyond the run's is
    /// skipped, never stacked.
    #[test]
    fn rebuilds_stacks_per_env_stream() {
        let mut ing = Stacker::new(2, 4).with_envs(2);
        let (mut o, mut n) = ([0.0; 8], [0.0; 8]);
        let env = |e: u8, mut x: OwnedTransition| {
            x.meta.env = e;
            x
        };
        assert!(ing.stack(&env(0, t(0, 0, 0, 1.0)).view(), &mut o, &mut n));
        assert!(ing.stack(&env(1, t(0, 0, 0, 10.0)).view(), &mut o, &mut n));
        assert_eq!(n, [10., 10., 10., 10., 11., 11., 11., 11.]);
        assert!(ing.stack(&env(0, t(0, 0, 1, 2.0)).view(), &mut o, &mut n));
        assert_eq!((o, n), ([1., 1., 1., 1., 2., 2., 2., 2.], [2., 2., 2., 2., 3., 3., 3., 3.]));
        assert!(ing.stack(&env(1, t(1, 0, 0, 5.0)).view(), &mut o, &mut n), "actor 1's env 1 is stream 3");
        assert!(!ing.stack(&env(2, t(0, 0, 0, 1.0)).view(), &mut o, &mut n));
        assert_eq!(ing.skipped(), 1);
    }

    #[test]
    fn gap_skips_until_next_episode() {
        let mut ing = Stacker::new(3, 4);
        let (mut o, mut n) = ([0.0; 12], [0.0; 12]);
        assert!(ing.stack(&t(0, 0, 0, 1.0).view(), &mut o, &mut n));
        assert!(!ing.stack(&t(0, 0, 2, 3.0).view(), &mut o, &mut n));
        assert!(!ing.stack(&t(0, 0, 3, 4.0).view(), &mut o, &mut n));
        assert_eq!(ing.skipped(), 2);
        assert!(ing.stack(&t(0, 1, 0, 7.0).view(), &mut o, &mut n));
        assert_eq!(o, [7.0; 12]);
    }

    #[test]
    fn single_frame_never_skips() {
        let mut ing = Stacker::new(1, 4);
        let (mut o, mut n) = ([0.0; 4], [0.0; 4]);
        assert!(ing.stack(&t(0, 0, 5, 3.0).view(), &mut o, &mut n));
        assert_eq!((o, n), ([3.0; 4], [4.0; 4]));
    }
    /// Observations of `d` floats are stacked unchanged: three frames after three steps
    /// are the three observations, oldest first, each exactly as sent.
    fn stacks_observations_of(d: usize) {
        let obs = |k: usize| -> Vec<f32> { (0..d).map(|i| (k * 1000 + i) as f32).collect() };
        let mut ing = Stacker::new(3, d);
        let (mut o, mut n) = (vec![0.0; 3 * d], vec![0.0; 3 * d]);
        for step in 0..3u32 {
            let k = step as usize;
            let t = OwnedTransition {
                meta: TransitionMeta { step, ..Default::default() },
                state: obs(k),
                next_state: obs(k + 1),
            };
            assert!(ing.stack(&t.view(), &mut o, &mut n));
        }
        assert_eq!(o, [obs(0), obs(1), obs(2)].concat(), "obs_dim {d}");
        assert_eq!(n, [obs(1), obs(2), obs(3)].concat(), "obs_dim {d}");
    }

    #[test]
    fn stacks_one_float_observations() {
        stacks_observations_of(1);
    }

    #[test]
    fn stacks_cartpole_sized_observations() {
        stacks_observations_of(4);
    }

    #[test]
    fn stacks_acrobot_sized_observations() {
        stacks_observations_of(6);
    }

    #[test]
    fn stacks_observations_of_128_floats() {
        stacks_observations_of(128);
    }

    #[test]
    fn stacks_observations_of_the_largest_size() {
        stacks_observations_of(shared::env::MAX_OBS_DIM);
    }
}
