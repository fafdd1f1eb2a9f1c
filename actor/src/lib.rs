//! # actor
//!
//! The acting half of DQN: [`Actor`] owns one CartPole environment, its frame
//! stack, a copy of the policy network and an ε schedule, and turns each call to
//! [`Actor::step`] into one [`Transition`]. It knows nothing of transport: whoever
//! drives it (the learner's inline loop, or the actor process) decides where
//! transitions go and when new weights are loaded with [`Actor::load_policy`].
//!
//! The outside world reaches an actor through two small interfaces, in the spirit
//! of Acme's Adder and VariableSource: a [`TransitionSink`] takes its transitions
//! and a [`WeightSource`] hands it newer weights. [`Actor::act`] is one step of the
//! acting loop over them. The inline mode uses the in-memory implementations in
//! [`memory`]; the actor process uses shared-memory ones (`remote`).
//!
//! [`evaluate`] runs greedy episodes with a network, for periodic and final
//! evaluation.
#![forbid(unsafe_code)]

pub mod remote;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use shared::cartpole::{CartPole, StepError};
use shared::frames::FrameStack;
use shared::mlp::{Mlp, MlpError, Workspace};
use shared::schedule::EpsilonSchedule;
use shared::seeds::{seed_for, Stream};
use shared::transition::Transition;

/// Where an actor's transitions go.
pub trait TransitionSink {
    /// The transport's error.
    type Error;
    /// Takes one transition; `episode_end` marks the last one of an episode.
    fn push(&mut self, t: &Transition, episode_end: bool) -> Result<(), Self::Error>;
}

/// Where an actor's weights come from.
pub trait WeightSource {
    /// The transport's error.
    type Error;
    /// Loads weights newer than the actor's current version, if any; returns whether it did.
    fn refresh(&mut self, actor: &mut Actor) -> Result<bool, Self::Error>;
}

/// In-memory sink and source, for the inline mode and tests.
pub mod memory {
    use std::collections::VecDeque;

    use shared::mlp::MlpError;
    use shared::transition::Transition;

    use super::{Actor, TransitionSink, WeightSource};

    /// A queue the learner drains.
    impl TransitionSink for VecDeque<Transition> {
        type Error = std::convert::Infallible;
        fn push(&mut self, t: &Transition, _episode_end: bool) -> Result<(), Self::Error> {
            self.push_back(*t);
            Ok(())
        }
    }

    /// The learner's current weights, borrowed.
    #[derive(Debug, Clone, Copy)]
    pub struct Latest<'a> {
        /// Their version (learner update count).
        pub version: u64,
        /// The flat parameter buffer.
        pub params: &'a [f32],
    }

    impl WeightSource for Latest<'_> {
        type Error = MlpError;
        fn refresh(&mut self, actor: &mut Actor) -> Result<bool, MlpError> {
            if self.version <= actor.policy_version() {
                return Ok(false);
            }
            actor.load_policy(self.version, self.params)?;
            Ok(true)
        }
    }
}

/// Summary of an episode that just ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeEnd {
    /// Actor-local episode number.
    pub episode: u64,
    /// Sum of rewards.
    pub ret: f32,
    /// Steps taken.
    pub length: u32,
    /// ε used for the episode's last step.
    pub epsilon: f64,
    /// Policy version that chose the last action.
    pub policy_version: u64,
}

pub use shared::seeds::derive_seed;

/// One ε-greedy CartPole actor.
#[derive(Debug)]
pub struct Actor {
    index: u32,
    env: CartPole,
    frames: FrameStack,
    policy: Mlp,
    policy_version: u64,
    ws: Workspace,
    rng: StdRng,
    /// Seed of this actor's RNG stream.
    stream_seed: u64,
    schedule: EpsilonSchedule,
    steps: u64,
    episode: u64,
    step_in_episode: u32,
    ret: f32,
    state: [f32; 4],
    /// γ, when this actor computes the priorities of its transitions (`--per-init actor`).
    priority_gamma: Option<f32>,
}

impl Actor {
    /// An actor with its own RNG stream (`seed`, `index`), acting with `policy`
    /// (version 0) until new weights arrive. Starts its first episode at once.
    pub fn new(index: u32, seed: u64, frames: usize, policy: Mlp, schedule: EpsilonSchedule) -> Self {
        let stream_seed = seed_for(seed, Stream::Actor(index));
        let mut rng = StdRng::seed_from_u64(stream_seed);
        let mut env = CartPole::new();
        let state = env.reset(&mut rng);
        let mut stack = FrameStack::new(frames);
        stack.reset(&state);
        Self {
            index,
            env,
            frames: stack,
            policy,
            policy_version: 0,
            ws: Workspace::default(),
            rng,
            stream_seed,
            schedule,
            steps: 0,
            episode: 0,
            step_in_episode: 0,
            ret: 0.0,
            state,
            priority_gamma: None,
        }
    }

    /// Computes each transition's replay priority with discount `gamma` (`Some`), as
    /// Ape-X's actors do, or sends 0 (`None`): its own network's one-step |TD error|
    /// `|r + γ·max_a Q(s′, a) − Q(s, a)|` (no bootstrap after a termination).
    pub fn set_priorities(&mut self, gamma: Option<f32>) {
        self.priority_gamma = gamma;
    }

    /// Goes on as the actor that already took `steps` steps (a restarted actor, or one
    /// that rejoins a resumed learner): the ε schedule continues from there, a fresh
    /// episode starts, and the RNG moves to a stream of its own for that position, so
    /// a restart does not replay its predecessor's episodes.
    pub fn rejoin(&mut self, steps: u64) {
        self.steps = steps;
        self.rng = StdRng::seed_from_u64(derive_seed(self.stream_seed, steps));
        // An episode cut short keeps its number; the fresh one gets the next.
        self.episode += u64::from(self.step_in_episode > 0);
        self.step_in_episode = 0;
        self.ret = 0.0;
        self.state = self.env.reset(&mut self.rng);
        self.frames.reset(&self.state);
    }

    /// Loads new policy weights (one copy) and records their version.
    pub fn load_policy(&mut self, version: u64, params: &[f32]) -> Result<(), MlpError> {
        self.policy.load(params)?;
        self.policy_version = version;
        Ok(())
    }

    /// Layout of the policy network.
    pub fn layout(&self) -> &shared::mlp::Layout {
        self.policy.layout()
    }

    /// Version of the weights in use.
    pub fn policy_version(&self) -> u64 {
        self.policy_version
    }

    /// Env steps taken by this actor.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The stacked observation the policy acts on at the next step.
    pub fn observation(&self) -> &[f32] {
        self.frames.as_slice()
    }

    /// Episode number and step within it of the next step.
    pub fn position(&self) -> (u64, u32) {
        (self.episode, self.step_in_episode)
    }

    /// ε for the next step.
    pub fn epsilon(&self) -> f64 {
        self.schedule.value(self.steps)
    }

    /// One step of the acting loop: take newer weights from `weights` if there are
    /// any, act, and hand the transition to `sink`. Returns the episode summary at an
    /// episode's end.
    pub fn act<S, W, E>(&mut self, sink: &mut S, weights: &mut W) -> Result<Option<EpisodeEnd>, E>
    where
        S: TransitionSink,
        W: WeightSource,
        E: From<S::Error> + From<W::Error> + From<StepError>,
    {
        weights.refresh(self)?;
        let (t, end) = self.step()?;
        sink.push(&t, end.is_some())?;
        Ok(end)
    }

    /// Picks an action ε-greedily, steps the environment, and returns the
    /// transition; at an episode's end also its summary (the next episode starts).
    pub fn step(&mut self) -> Result<(Transition, Option<EpisodeEnd>), StepError> {
        let epsilon = self.epsilon();
        let explore = self.rng.random::<f64>() < epsilon;
        let action = if explore {
            self.rng.random_range(0..2u32)
        } else {
            self.policy.argmax(self.frames.as_slice(), &mut self.ws) as u32
        };
        // Q(s, a) for the priority: a greedy step's forward pass already holds it.
        let q_sa = self.priority_gamma.map(|_| {
            if explore {
                self.policy.forward(self.frames.as_slice(), 1, &mut self.ws);
            }
            self.ws.output()[action as usize]
        });
        let out = self.env.step(action)?;
        let priority = match (self.priority_gamma, q_sa) {
            (Some(gamma), Some(q_sa)) => {
                let bootstrap = if out.terminated {
                    0.0
                } else {
                    let mut next = self.frames.clone();
                    next.push(&out.obs);
                    let q_next = self.policy.forward(next.as_slice(), 1, &mut self.ws);
                    gamma * q_next.iter().copied().fold(f32::NEG_INFINITY, f32::max)
                };
                let p = (out.reward + bootstrap - q_sa).abs();
                // A diverged network must not make the learner refuse the step.
                if p.is_finite() {
                    p
                } else {
                    0.0
                }
            }
            _ => 0.0,
        };
        let t = Transition {
            policy_version: self.policy_version,
            episode: self.episode,
            actor: self.index,
            step: self.step_in_episode,
            state: self.state,
            next_state: out.obs,
            reward: out.reward,
            epsilon: epsilon as f32,
            action: action as u8,
            terminated: u8::from(out.terminated),
            truncated: u8::from(out.truncated),
            _pad: 0,
            priority,
        };
        self.steps += 1;
        self.ret += out.reward;
        self.step_in_episode += 1;
        let end = if t.is_last() {
            let end = EpisodeEnd {
                episode: self.episode,
                ret: self.ret,
                length: self.step_in_episode,
                epsilon,
                policy_version: self.policy_version,
            };
            self.episode += 1;
            self.step_in_episode = 0;
            self.ret = 0.0;
            self.state = self.env.reset(&mut self.rng);
            self.frames.reset(&self.state);
            Some(end)
        } else {
            self.state = out.obs;
            self.frames.push(&out.obs);
            None
        };
        Ok((t, end))
    }
}

/// Returns of greedy episodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// One return per episode.
    pub returns: Vec<f32>,
}

impl Evaluation {
    /// Mean return.
    pub fn mean(&self) -> f64 {
        self.returns.iter().map(|&r| f64::from(r)).sum::<f64>() / self.returns.len().max(1) as f64
    }
}

/// Runs `episodes` greedy (ε = 0) episodes with `policy`, from resets drawn with `seed`.
pub fn evaluate(policy: &Mlp, frames: usize, episodes: u32, seed: u64) -> Evaluation {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut ws = Workspace::default();
    let mut env = CartPole::new();
    let mut stack = FrameStack::new(frames);
    let mut returns = Vec::with_capacity(episodes as usize);
    for _ in 0..episodes {
        stack.reset(&env.reset(&mut rng));
        let mut ret = 0.0;
        loop {
            let a = policy.argmax(stack.as_slice(), &mut ws) as u32;
            // The loop leaves at the episode's end, so step cannot fail here.
            let Ok(s) = env.step(a) else { break };
            ret += s.reward;
            if s.terminated || s.truncated {
                break;
            }
            stack.push(&s.obs);
        }
        returns.push(ret);
    }
    Evaluation { returns }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::mlp::Layout;

    fn actor(frames: usize, eps: f64) -> Actor {
        let layout = Layout::new(4 * frames, &[8], 2).unwrap();
        let net = Mlp::new(layout, &mut StdRng::seed_from_u64(0));
        Actor::new(0, 7, frames, net, EpsilonSchedule::Constant { epsilon: eps })
    }

    #[test]
    fn transitions_chain_within_and_across_episodes() {
        let mut a = actor(2, 0.5);
        let mut prev: Option<Transition> = None;
        let mut episodes = 0;
        for _ in 0..2000 {
            let (t, end) = a.step().unwrap();
            if let Some(p) = prev {
                if p.is_last() {
                    assert_eq!((t.step, t.episode), (0, p.episode + 1));
                } else {
                    assert_eq!(t.state, p.next_state);
                    assert_eq!((t.step, t.episode), (p.step + 1, p.episode));
                }
            }
            if let Some(e) = end {
                assert_eq!(e.length, t.step + 1);
                assert_eq!(e.ret, e.length as f32);
                episodes += 1;
            }
            prev = Some(t);
        }
        assert!(episodes > 10);
        assert_eq!(a.steps(), 2000);
    }

    #[test]
    fn same_seed_same_actions() {
        let mut a = actor(1, 0.3);
        let mut b = actor(1, 0.3);
        for _ in 0..500 {
            assert_eq!(a.step().unwrap().0, b.step().unwrap().0);
        }
    }

    #[test]
    fn evaluation_is_greedy_and_seeded() {
        let a = actor(1, 0.0);
        let e1 = evaluate(&a.policy, 1, 5, 3);
        let e2 = evaluate(&a.policy, 1, 5, 3);
        assert_eq!(e1, e2);
        assert!(e1.returns.iter().all(|&r| (1.0..=500.0).contains(&r)));
    }

    #[test]
    fn act_uses_the_sink_and_takes_only_newer_weights() {
        use std::collections::VecDeque;
        let mut a = actor(1, 0.0);
        let mut queue: VecDeque<Transition> = VecDeque::new();
        let other = Mlp::new(Layout::new(4, &[8], 2).unwrap(), &mut StdRng::seed_from_u64(9));
        let mut latest = memory::Latest { version: 3, params: other.params() };
        let end = a.act::<_, _, Box<dyn std::error::Error>>(&mut queue, &mut latest).unwrap();
        assert_eq!(queue.len(), 1);
        assert_eq!(a.policy_version(), 3);
        assert_eq!(queue[0].policy_version, 3);
        assert_eq!(a.policy.params(), other.params());
        assert!(end.is_none());
        // An older or equal version is not loaded again.
        let mut stale = memory::Latest { version: 2, params: &[] };
        a.act::<_, _, Box<dyn std::error::Error>>(&mut queue, &mut stale).unwrap();
        assert_eq!((a.policy_version(), queue.len()), (3, 2));
        // Weights of another layout are refused.
        let mut bad = memory::Latest { version: 4, params: &[0.0; 3] };
        assert!(a.act::<_, _, Box<dyn std::error::Error>>(&mut queue, &mut bad).is_err());
    }

    /// `set_priorities`: each transition carries |r + γ·max Q(s′) − Q(s, a)| of the
    /// actor's own network (by hand from its forward passes; no bootstrap after a
    /// termination), the actions are those of an actor without priorities, and
    /// without it the priority is 0.
    #[test]
    fn actor_priorities_are_one_step_td_errors() {
        let (mut with, mut without) = (actor(2, 0.3), actor(2, 0.3));
        with.set_priorities(Some(0.9));
        let net = with.policy.clone();
        let q = |obs: &[f32]| net.forward(obs, 1, &mut Workspace::default()).to_vec();
        let mut terminal = 0;
        for _ in 0..300 {
            let obs = with.observation().to_vec();
            let (t, _) = with.step().unwrap();
            let (u, _) = without.step().unwrap();
            assert_eq!((t.action, t.state, t.next_state), (u.action, u.state, u.next_state));
            assert_eq!(u.priority, 0.0);
            let mut next = obs[4..].to_vec();
            next.extend_from_slice(&t.next_state);
            let bootstrap = if t.terminated == 1 {
                terminal += 1;
                0.0
            } else {
                0.9 * q(&next).into_iter().fold(f32::NEG_INFINITY, f32::max)
            };
            let expected = (t.reward + bootstrap - q(&obs)[usize::from(t.action)]).abs();
            assert!((t.priority - expected).abs() < 1e-5, "{} vs {expected}", t.priority);
        }
        assert!(terminal > 0, "the check covered terminations");
    }
}
