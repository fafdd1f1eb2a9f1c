//! # actor
//!
//! The acting half of DQN: [`Actor`] owns its environments (any [`Env`]), their frame
//! stack, the policy's weights and an ε schedule, and turns each call to
//! [`Actor::step`] into one [`Transition`]. It knows nothing of transport: whoever
//! drives it (the learner's inline loop, or the actor process) decides where
//! transitions go and when new weights arrive: copied with [`Actor::load_policy`], or
//! held where they are with [`Actor::hold_policy`] (the actor process holds the
//! learner's weights sample in shared memory and runs its forward pass on it).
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

pub mod cli;
pub mod evaluator;
pub mod outside;
pub mod remote;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use shared::env::{Env, EnvMaker, EnvSpec, Step, StepError};
use shared::frames::FrameStack;
use shared::mlp::{Layout, Mlp, MlpError, MlpView, Workspace};
use shared::obs::{Obs, ObsBuf, Scale};
use shared::schedule::EpsilonSchedule;
use shared::seeds::{seed_for, Stream};
use shared::transition::{OwnedTransition, Transition, TransitionMeta, Transitions};

/// Where an actor's transitions go.
pub trait TransitionSink {
    /// The transport's error.
    type Error;
    /// Takes one transition; `episode_end` marks the last one of an episode.
    fn push(&mut self, t: &Transition<'_>, episode_end: bool) -> Result<(), Self::Error>;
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
    use shared::mlp::MlpError;
    use shared::transition::{Transition, Transitions};

    use super::{Actor, TransitionSink, WeightSource};

    /// A queue the learner drains.
    impl TransitionSink for Transitions {
        type Error = std::convert::Infallible;
        fn push(&mut self, t: &Transition<'_>, _episode_end: bool) -> Result<(), Self::Error> {
            self.push_transition(t);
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

/// Weights held where they are (a shared-memory sample): any owner of a parameter slice.
pub trait HeldParams {
    /// The flat parameter buffer.
    fn params(&self) -> &[f32];
}

impl HeldParams for Vec<f32> {
    fn params(&self) -> &[f32] {
        self
    }
}

/// The policy's weights: the actor's own copy, or held in place.
enum Weights {
    Own(Vec<f32>),
    Held(Box<dyn HeldParams>),
}

impl Weights {
    fn params(&self) -> &[f32] {
        match self {
            Self::Own(p) => p,
            Self::Held(h) => h.params(),
        }
    }
}

impl std::fmt::Debug for Weights {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Own(p) => write!(f, "Own({} floats)", p.len()),
            Self::Held(h) => write!(f, "Held({} floats)", h.params().len()),
        }
    }
}

/// The most environments one actor steps in lockstep (`--envs`; the env index is a `u8` on the wire).
pub const MAX_ENVS: usize = 256;

/// One environment of an actor and everything that is its own: frame stack, RNG
/// stream, ε schedule and counters.
#[derive(Debug)]
struct EnvStream {
    /// The env, or `None` for one stepped outside the actor ([`Actor::outside`]).
    env: Option<Box<dyn Env>>,
    /// Stepped outside: the next observation given starts a fresh episode.
    fresh: bool,
    frames: FrameStack,
    rng: StdRng,
    /// Seed of this stream's RNG.
    stream_seed: u64,
    schedule: EpsilonSchedule,
    steps: u64,
    episode: u64,
    step_in_episode: u32,
    ret: f32,
    /// The observation the next step starts from, as the env gave it.
    current: ObsBuf,
    /// Whether the learner has `current`: it came with the last transition (a
    /// termination's carries the next episode's first observation). If not (a fresh
    /// process, a rejoin, a truncation), the next transition carries it as its start.
    announced: bool,
}

impl EnvStream {
    fn new(env: &EnvMaker, stream_seed: u64, frames: usize, schedule: EpsilonSchedule) -> Self {
        let mut s = Self::outside(env.spec(), stream_seed, frames, schedule);
        s.env = Some(env.make());
        s.fresh = false;
        // The first episode's start, drawn from the stream's RNG before any ε.
        s.restart(None);
        s
    }

    /// A stream whose env is stepped outside: it waits for its first observation.
    fn outside(spec: &EnvSpec, stream_seed: u64, frames: usize, schedule: EpsilonSchedule) -> Self {
        Self {
            env: None,
            fresh: true,
            frames: FrameStack::scaled(frames, spec.obs_dim, spec.scale()),
            rng: StdRng::seed_from_u64(stream_seed),
            stream_seed,
            schedule,
            steps: 0,
            episode: 0,
            step_in_episode: 0,
            ret: 0.0,
            current: ObsBuf::zeros(spec.obs_dtype, spec.obs_dim),
            announced: false,
        }
    }

    fn rejoin(&mut self, steps: u64) {
        self.steps = steps;
        self.rng = StdRng::seed_from_u64(derive_seed(self.stream_seed, steps));
        // An episode cut short keeps its number; the fresh one gets the next.
        self.episode += u64::from(self.step_in_episode > 0);
        self.step_in_episode = 0;
        self.ret = 0.0;
        self.restart(None);
    }

    /// A fresh episode's observation into `current` and the frame stack: the env's
    /// reset, or for an env stepped outside, `start` if given (else the next
    /// observation the actor is given). The learner does not have it yet.
    fn restart(&mut self, start: Option<Obs<'_>>) {
        self.announced = false;
        let obs = match (&mut self.env, start) {
            (Some(env), _) => env.reset(&mut self.rng),
            (None, Some(start)) => start,
            (None, None) => {
                self.fresh = true;
                return;
            }
        };
        self.current.set(obs);
        self.frames.reset(obs);
    }
}

/// Why an actor whose envs are stepped outside it refused a step's data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OutsideError {
    /// The step's outcome came before its actions were asked for.
    #[error("observe() without act(): ask for the step's actions first")]
    NoActions,
    /// Actions were asked for twice without the step's outcome between.
    #[error("act() twice without observe(): give the outcome of the actions it returned first")]
    Unobserved,
    /// An env's observation is not the one its last step reached.
    #[error("env {env}: the observation is not the one its last step reached (observe()'s next_obs, the reset observation after an episode's end)")]
    NotTheLastObservation {
        /// The env.
        env: usize,
    },
    /// The actions stepped are not those the actor chose.
    #[error("env {env}: action {got} was stepped, the actor chose {chose}")]
    OtherAction {
        /// The env.
        env: usize,
        /// The action given.
        got: u32,
        /// The action chosen.
        chose: u32,
    },
    /// A step went past the env's time limit without a truncation.
    #[error("env {env}: step {step} of an episode passes the run's time limit of {limit} steps without truncating")]
    PastTimeLimit {
        /// The env.
        env: usize,
        /// The episode's step (1-based).
        step: u32,
        /// The run's time limit.
        limit: u32,
    },
}

/// One lockstep step's output: a transition per environment (env order) and, for
/// each, its episode summary if it ended one.
#[derive(Debug, Clone, Default)]
pub struct Lockstep {
    /// The transitions, env by env.
    pub transitions: Transitions,
    /// Env `e`'s episode summary if its step ended an episode.
    pub ends: Vec<Option<EpisodeEnd>>,
}

impl Lockstep {
    /// Env `e`'s transition and episode end.
    pub fn get(&self, e: usize) -> (Transition<'_>, Option<EpisodeEnd>) {
        (self.transitions.get(e), self.ends[e])
    }

    /// How many envs stepped.
    pub fn len(&self) -> usize {
        self.ends.len()
    }

    /// Whether none did.
    pub fn is_empty(&self) -> bool {
        self.ends.is_empty()
    }
}

/// An ε-greedy actor: one policy over `M` environments stepped in lockstep
/// (`--envs M`), their observations forwarded as one batch. Each environment is a
/// stream of its own on the wire (`Transition::env`), with its own RNG stream
/// ([`Stream::ActorEnv`](shared::seeds::Stream::ActorEnv)) and ε schedule; with one
/// environment the actor draws and acts exactly as it did before there were several.
#[derive(Debug)]
pub struct Actor {
    index: u32,
    spec: shared::env::EnvSpec,
    streams: Vec<EnvStream>,
    layout: Layout,
    weights: Weights,
    policy_version: u64,
    ws: Workspace,
    /// γ, when this actor computes the priorities of its transitions (`--per-init actor`).
    priority_gamma: Option<f32>,
    // Scratch for one lockstep step, reused.
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    /// Each env's observation after this step (`M · obs_dim`).
    reached: ObsBuf,
    /// How bytes become the network's values (the spec's).
    scale: Scale,
    /// Stepped outside: actions were chosen and their outcome is awaited.
    pending: bool,
    picks: Vec<Pick>,
    actions: Vec<u32>,
    q_sa: Vec<f32>,
    bootstrap: Vec<f32>,
    outs: Vec<Step>,
    /// Boxed: moved out and back each step (a pointer, not the struct).
    lockstep: Option<Box<Lockstep>>,
}

/// What a stream drew before acting: its ε, and the action if it explores.
#[derive(Debug, Clone, Copy)]
struct Pick {
    epsilon: f64,
    random: Option<u32>,
}

impl Actor {
    /// An actor with one environment made by `env` and its own RNG stream (`seed`,
    /// `index`), acting with `policy` (version 0) until new weights arrive. Starts its
    /// first episode at once.
    pub fn new(index: u32, seed: u64, env: &EnvMaker, frames: usize, policy: Mlp, schedule: EpsilonSchedule) -> Self {
        Self::with_envs(index, seed, env, frames, policy, vec![schedule])
    }

    /// An actor with one environment per schedule in `schedules` (1 to [`MAX_ENVS`];
    /// env `e` follows `schedules[e]`), stepped in lockstep.
    ///
    /// # Panics
    /// If `schedules` is empty or longer than [`MAX_ENVS`], or if `policy` does not
    /// fit `env` (input `obs_dim · frames`, one output per action).
    pub fn with_envs(
        index: u32,
        seed: u64,
        env: &EnvMaker,
        frames: usize,
        policy: Mlp,
        schedules: Vec<EpsilonSchedule>,
    ) -> Self {
        let spec = env.spec();
        check_fits(spec, frames, &policy, schedules.len());
        let streams = schedules
            .into_iter()
            .enumerate()
            .map(|(e, schedule)| {
                EnvStream::new(env, seed_for(seed, Stream::ActorEnv(index, e as u8)), frames, schedule)
            })
            .collect();
        Self::of_streams(index, spec.clone(), streams, policy)
    }

    /// An actor of `schedules.len()` envs that someone else steps (a Python process's
    /// Gymnasium envs, `zcdqn`): each step is [`Actor::choose_for`] on the envs'
    /// observations, then [`Actor::record`] of what the envs did. Streams, ε
    /// schedules, the policy and its forward pass are those of [`Actor::with_envs`].
    ///
    /// # Panics
    /// As [`Actor::with_envs`].
    pub fn outside(
        index: u32,
        seed: u64,
        spec: shared::env::EnvSpec,
        frames: usize,
        policy: Mlp,
        schedules: Vec<EpsilonSchedule>,
    ) -> Self {
        check_fits(&spec, frames, &policy, schedules.len());
        let streams = schedules
            .into_iter()
            .enumerate()
            .map(|(e, schedule)| {
                EnvStream::outside(&spec, seed_for(seed, Stream::ActorEnv(index, e as u8)), frames, schedule)
            })
            .collect();
        Self::of_streams(index, spec, streams, policy)
    }

    fn of_streams(index: u32, spec: shared::env::EnvSpec, streams: Vec<EnvStream>, policy: Mlp) -> Self {
        let (layout, params) = policy.into_parts();
        let (obs_dim, dtype, scale) = (spec.obs_dim, spec.obs_dtype, spec.scale());
        Self {
            index,
            spec,
            streams,
            layout,
            weights: Weights::Own(params),
            policy_version: 0,
            ws: Workspace::default(),
            priority_gamma: None,
            obs: Vec::new(),
            next_obs: Vec::new(),
            reached: ObsBuf::new(dtype),
            scale,
            pending: false,
            picks: Vec::new(),
            actions: Vec::new(),
            q_sa: Vec::new(),
            bootstrap: Vec::new(),
            outs: Vec::new(),
            lockstep: Some(Box::new(Lockstep { transitions: Transitions::of(obs_dim, dtype), ends: Vec::new() })),
        }
    }

    /// Environments stepped in lockstep.
    pub fn envs(&self) -> usize {
        self.streams.len()
    }

    /// Computes each transition's replay priority with discount `gamma` (`Some`), as
    /// Ape-X's actors do, or sends 0 (`None`): its own network's one-step |TD error|
    /// `|r + γ·max_a Q(s′, a) − Q(s, a)|` (no bootstrap after a termination).
    pub fn set_priorities(&mut self, gamma: Option<f32>) {
        self.priority_gamma = gamma;
    }

    /// Goes on as the actor that already took `steps` steps (a restarted actor, or one
    /// that rejoins a resumed learner): the ε schedules continue from there (each env
    /// from its share), fresh episodes start, and each RNG moves to a stream of its own
    /// for that position, so a restart does not replay its predecessor's episodes.
    pub fn rejoin(&mut self, steps: u64) {
        let m = self.streams.len() as u64;
        for (e, s) in self.streams.iter_mut().enumerate() {
            s.rejoin(steps / m + u64::from((e as u64) < steps % m));
        }
    }

    /// Loads new policy weights (one copy into the actor's own buffer) and records their version.
    pub fn load_policy(&mut self, version: u64, params: &[f32]) -> Result<(), MlpError> {
        MlpView::new(&self.layout, params)?;
        match &mut self.weights {
            Weights::Own(own) => own.copy_from_slice(params),
            held @ Weights::Held(_) => *held = Weights::Own(params.to_vec()),
        }
        self.policy_version = version;
        Ok(())
    }

    /// Acts with `params` where they are from now on, without copying them (a version
    /// switch is a pointer swap), and records their version; the weights held before
    /// are dropped (a shared-memory sample goes back to its publisher).
    pub fn hold_policy(&mut self, version: u64, params: Box<dyn HeldParams>) -> Result<(), MlpError> {
        MlpView::new(&self.layout, params.params())?;
        self.weights = Weights::Held(params);
        self.policy_version = version;
        Ok(())
    }

    /// The policy network, on the weights in use.
    pub fn policy(&self) -> MlpView<'_> {
        view(&self.layout, &self.weights)
    }

    /// Whether the weights in use are held in place ([`Actor::hold_policy`]) rather than copied.
    pub fn holds_policy(&self) -> bool {
        matches!(self.weights, Weights::Held(_))
    }

    /// Layout of the policy network.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Version of the weights in use.
    pub fn policy_version(&self) -> u64 {
        self.policy_version
    }

    /// Env steps taken by this actor, all its environments together.
    pub fn steps(&self) -> u64 {
        self.streams.iter().map(|s| s.steps).sum()
    }

    /// The spec of the envs it steps.
    pub fn env_spec(&self) -> &shared::env::EnvSpec {
        &self.spec
    }

    /// The stacked observation the policy acts on at env 0's next step.
    pub fn observation(&self) -> &[f32] {
        self.streams[0].frames.as_slice()
    }

    /// Episode number and step within it of env 0's next step.
    pub fn position(&self) -> (u64, u32) {
        (self.streams[0].episode, self.streams[0].step_in_episode)
    }

    /// ε for env 0's next step.
    pub fn epsilon(&self) -> f64 {
        self.streams[0].schedule.value(self.streams[0].steps)
    }

    /// One step of the acting loop: take newer weights from `weights` if there are
    /// any, step every environment, and hand the transitions to `sink` (env by env);
    /// the summaries of the episodes that ended are appended to `ended`.
    pub fn act<S, W, E>(&mut self, sink: &mut S, weights: &mut W, ended: &mut Vec<EpisodeEnd>) -> Result<(), E>
    where
        S: TransitionSink,
        W: WeightSource,
        E: From<S::Error> + From<W::Error> + From<StepError>,
    {
        weights.refresh(self)?;
        let mut out = self.lockstep.take().unwrap_or_default();
        let stepped = self.step_all(&mut out);
        let pushed = stepped.map_err(E::from).and_then(|()| {
            (0..out.len()).try_for_each(|e| {
                let (t, end) = out.get(e);
                ended.extend(end);
                sink.push(&t, end.is_some()).map_err(E::from)
            })
        });
        self.lockstep = Some(out);
        pushed
    }

    /// Picks an action ε-greedily, steps the environment, and returns the
    /// transition; at an episode's end also its summary (the next episode starts).
    ///
    /// # Panics
    /// If the actor has more than one environment (use [`Actor::step_all`]).
    pub fn step(&mut self) -> Result<(OwnedTransition, Option<EpisodeEnd>), StepError> {
        assert_eq!(self.streams.len(), 1, "Actor::step with several environments");
        let mut out = self.lockstep.take().unwrap_or_default();
        let r = self.step_all(&mut out).map(|()| {
            let (t, end) = out.get(0);
            (t.into(), end)
        });
        self.lockstep = Some(out);
        r
    }

    /// Steps every environment once, in lockstep: each draws its ε-greedy choice from
    /// its own RNG, the greedy ones act on one batched forward pass of all `M` stacked
    /// observations, and `out` is overwritten with one transition per environment (env
    /// order), each with its episode summary if it ended one (that env starts the next).
    /// `out` may start as `Lockstep::default()`: it takes the env's observation size.
    pub fn step_all(&mut self, out: &mut Lockstep) -> Result<(), StepError> {
        self.choose();
        self.outs.clear();
        self.reached.clear();
        for (s, &a) in self.streams.iter_mut().zip(&self.actions) {
            let env = s.env.as_mut().expect("Actor::step_all on an actor whose envs are stepped outside");
            self.outs.push(env.step(a)?);
            self.reached.push(env.obs());
        }
        self.finish(out, None);
        Ok(())
    }

    /// Stepped outside, the first half of a step: the ε-greedy actions for the envs'
    /// observations `obs` (`M · obs_dim` values, env by env). An env's observation is
    /// the one its last step reached ([`Actor::record`]), or after an episode's end
    /// the next episode's first one; an env fresh to the actor (its first step, or
    /// after [`Actor::rejoin`]) starts an episode from it.
    ///
    /// # Panics
    /// If `obs` is not `M · obs_dim` values of the spec's type.
    pub fn choose_for(&mut self, obs: Obs<'_>) -> Result<&[u32], OutsideError> {
        let d = self.spec.obs_dim;
        assert_eq!(obs.len(), self.streams.len() * d, "M · obs_dim observation values");
        assert_eq!(obs.dtype(), self.spec.obs_dtype, "observations of the spec's type");
        if self.pending {
            return Err(OutsideError::Unobserved);
        }
        for (e, s) in self.streams.iter_mut().enumerate() {
            let o = obs.chunk(e, d);
            if std::mem::take(&mut s.fresh) {
                s.current.set(o);
                s.frames.reset(o);
            } else if !s.current.view().same_bits(&o) {
                return Err(OutsideError::NotTheLastObservation { env: e });
            }
        }
        self.choose();
        self.pending = true;
        Ok(&self.actions)
    }

    /// Stepped outside, the second half of a step: what each env did with the
    /// actions [`Actor::choose_for`] returned (`actions`, checked against them):
    /// its step's reward and flags, the observation it reached (`reached`, `M ·
    /// obs_dim`: Gymnasium's final observation where the episode ended), and where an
    /// episode ended, the next one's first observation in `starts` (`M · obs_dim`,
    /// read only for those envs). `out` gets the transitions and episode ends as from
    /// [`Actor::step_all`].
    ///
    /// # Panics
    /// If a slice is not of the envs' count (times `obs_dim`).
    pub fn record(
        &mut self,
        actions: &[u32],
        steps: &[Step],
        reached: Obs<'_>,
        starts: Obs<'_>,
        out: &mut Lockstep,
    ) -> Result<(), OutsideError> {
        let (m, d) = (self.streams.len(), self.spec.obs_dim);
        assert!(actions.len() == m && steps.len() == m && reached.len() == m * d && starts.len() == m * d);
        assert!(reached.dtype() == self.spec.obs_dtype && starts.dtype() == self.spec.obs_dtype);
        if !self.pending {
            return Err(OutsideError::NoActions);
        }
        if let Some(e) = (0..m).find(|&e| actions[e] != self.actions[e]) {
            return Err(OutsideError::OtherAction { env: e, got: actions[e], chose: self.actions[e] });
        }
        let limit = self.spec.time_limit;
        for (e, (s, st)) in self.streams.iter().zip(steps).enumerate() {
            let step = s.step_in_episode + 1;
            if step > limit || (step == limit && !st.terminated && !st.truncated) {
                return Err(OutsideError::PastTimeLimit { env: e, step, limit });
            }
        }
        self.pending = false;
        self.outs.clear();
        self.outs.extend_from_slice(steps);
        self.reached.set(reached);
        self.finish(out, Some(starts));
        Ok(())
    }

    /// The rest of a step once every env stepped (`outs`, `reached`): priorities,
    /// then each env's transition into `out` and, where an episode ended, its summary
    /// (that env starts the next: its reset, or from `starts` when stepped outside).
    fn finish(&mut self, out: &mut Lockstep, starts: Option<Obs<'_>>) {
        let (d, dtype) = (self.spec.obs_dim, self.spec.obs_dtype);
        if out.transitions.obs_dim() != d || out.transitions.dtype() != dtype {
            out.transitions = Transitions::of(d, dtype);
        }
        out.transitions.clear();
        out.ends.clear();
        self.bootstraps();
        for e in 0..self.streams.len() {
            let end = self.emit(e, &mut out.transitions, starts.map(|s| s.chunk(e, d)));
            out.ends.push(end);
        }
    }

    /// Each stream's ε-greedy draw, then one forward pass of all stacked observations
    /// for the greedy actions and, with priorities, Q(s, a): fills `actions` and `q_sa`.
    fn choose(&mut self) {
        let m = self.streams.len();
        let na = self.layout.output();
        self.picks.clear();
        for s in &mut self.streams {
            let epsilon = s.schedule.value(s.steps);
            let explore = s.rng.random::<f64>() < epsilon;
            let random = explore.then(|| s.rng.random_range(0..na as u32));
            self.picks.push(Pick { epsilon, random });
        }
        self.actions.clear();
        self.q_sa.clear();
        if self.priority_gamma.is_none() && self.picks.iter().all(|p| p.random.is_some()) {
            self.actions.extend(self.picks.iter().map(|p| p.random.unwrap_or_default()));
            return;
        }
        // One env forwards its own stack; several, their stacks side by side.
        let obs = if m == 1 {
            self.streams[0].frames.as_slice()
        } else {
            self.obs.clear();
            for s in &self.streams {
                self.obs.extend_from_slice(s.frames.as_slice());
            }
            &self.obs
        };
        let q = view(&self.layout, &self.weights).forward(obs, m, &mut self.ws);
        for (i, p) in self.picks.iter().enumerate() {
            let qi = &q[i * na..(i + 1) * na];
            let a = p.random.unwrap_or_else(|| shared::mlp::argmax(qi) as u32);
            self.actions.push(a);
            self.q_sa.push(qi[a as usize]);
        }
    }

    /// With priorities, γ·max_a Q(s′, a) of each stream that did not terminate (one
    /// forward pass for them all) into `bootstrap`; 0 for the others.
    fn bootstraps(&mut self) {
        self.bootstrap.clear();
        self.bootstrap.resize(self.streams.len(), 0.0);
        let Some(gamma) = self.priority_gamma else { return };
        let (d, na) = (self.layout.input(), self.layout.output());
        self.next_obs.clear();
        let obs_dim = self.spec.obs_dim;
        for (e, (s, _)) in self.streams.iter().zip(&self.outs).enumerate().filter(|(_, (_, o))| !o.terminated) {
            // The next stack: this one shifted by a frame, the new observation last.
            self.next_obs.extend_from_slice(&s.frames.as_slice()[obs_dim..]);
            let at = self.next_obs.len();
            self.next_obs.resize(at + obs_dim, 0.0);
            self.scale.write(self.reached.chunk(e, obs_dim), &mut self.next_obs[at..]);
        }
        let k = self.next_obs.len() / d.max(1);
        if k == 0 {
            return;
        }
        let q_next = view(&self.layout, &self.weights).forward(&self.next_obs, k, &mut self.ws);
        let live = self.outs.iter().enumerate().filter(|(_, o)| !o.terminated).map(|(i, _)| i);
        for (j, i) in live.enumerate() {
            let best = q_next[j * na..(j + 1) * na].iter().copied().fold(f32::NEG_INFINITY, f32::max);
            self.bootstrap[i] = gamma * best;
        }
    }

    /// Appends env `e`'s transition of this step to `out`, moves its counters on, and
    /// returns its episode summary if the step ended one, after starting the next
    /// episode (its reset, or `start` when stepped outside). The transition carries
    /// the observation the step reached, or after a termination the next episode's
    /// first, and the episode's start where the learner does not have it
    /// (`shared::transition`).
    fn emit(&mut self, e: usize, out: &mut Transitions, start: Option<Obs<'_>>) -> Option<EpisodeEnd> {
        let o = self.outs[e];
        let priority = match self.priority_gamma {
            Some(_) => {
                let p = (o.reward + self.bootstrap[e] - self.q_sa[e]).abs();
                // A diverged network must not make the learner refuse the step.
                if p.is_finite() {
                    p
                } else {
                    0.0
                }
            }
            None => 0.0,
        };
        let epsilon = self.picks[e].epsilon;
        let d = self.spec.obs_dim;
        let reached = self.reached.chunk(e, d);
        let s = &mut self.streams[e];
        let t = TransitionMeta {
            policy_version: self.policy_version,
            episode: s.episode,
            actor: self.index as u16,
            step: s.step_in_episode,
            reward: o.reward,
            epsilon: epsilon as f32,
            action: self.actions[e] as u8,
            terminated: u8::from(o.terminated),
            truncated: u8::from(o.truncated),
            env: e as u8,
            priority,
            ..Default::default()
        };
        if !s.announced {
            out.stage_start(s.current.view());
        }
        s.steps += 1;
        s.ret += o.reward;
        s.step_in_episode += 1;
        if !t.is_last() {
            out.push(t, reached);
            s.current.set(reached);
            s.frames.push(reached);
            s.announced = true;
            return None;
        }
        if o.terminated {
            // The final observation is never bootstrapped from: the transition carries
            // the next episode's first instead, which the learner then has.
            s.restart(start);
            out.push(t, s.current.view());
            s.announced = !s.fresh;
        } else {
            out.push(t, reached);
            s.restart(start);
        }
        let end = EpisodeEnd {
            episode: s.episode,
            ret: s.ret,
            length: s.step_in_episode,
            epsilon,
            policy_version: self.policy_version,
        };
        s.episode += 1;
        s.step_in_episode = 0;
        s.ret = 0.0;
        Some(end)
    }
}

/// Panics unless an actor of `envs` envs of `spec` can act with `policy` on `frames` frames.
fn check_fits(spec: &shared::env::EnvSpec, frames: usize, policy: &Mlp, envs: usize) {
    assert!((1..=MAX_ENVS).contains(&envs), "an actor steps 1 to {MAX_ENVS} environments");
    assert!(
        policy.layout().input() == spec.obs_dim * frames && policy.layout().output() == spec.num_actions,
        "policy {} does not fit {} with {frames} frames",
        policy.layout(),
        spec.name
    );
}

/// The policy on `weights` (their length was checked when they came in).
fn view<'a>(layout: &'a Layout, weights: &'a Weights) -> MlpView<'a> {
    MlpView::new(layout, weights.params()).unwrap_or_else(|_| unreachable!("weights of the layout's length"))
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

/// Runs `episodes` greedy (ε = 0) episodes of an env made by `env` with `policy`,
/// from resets drawn with `seed`.
pub fn evaluate(policy: &Mlp, env: &EnvMaker, frames: usize, episodes: u32, seed: u64) -> Evaluation {
    evaluate_view(policy.view(), env, frames, episodes, seed)
}

/// [`evaluate`] on weights held elsewhere.
pub fn evaluate_view(policy: MlpView<'_>, env: &EnvMaker, frames: usize, episodes: u32, seed: u64) -> Evaluation {
    // Never stopped: it plays every episode.
    evaluate_until(policy, env, frames, episodes, seed, || true).unwrap_or(Evaluation { returns: Vec::new() })
}

/// Steps between two looks at [`evaluate_until`]'s `keep_going`.
const EVAL_CHECK_STEPS: u64 = 256;

/// [`evaluate_view`] that asks `keep_going` every [`EVAL_CHECK_STEPS`] steps and gives
/// up (`None`) once it says no: an evaluator process told to stop in the middle of
/// long episodes (an untrained policy can play an Atari game to its 27 000-step cap).
pub fn evaluate_until(
    policy: MlpView<'_>,
    env: &EnvMaker,
    frames: usize,
    episodes: u32,
    seed: u64,
    mut keep_going: impl FnMut() -> bool,
) -> Option<Evaluation> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut ws = Workspace::default();
    let mut env = env.make();
    let mut stack = FrameStack::scaled(frames, env.spec().obs_dim, env.spec().scale());
    let mut returns = Vec::with_capacity(episodes as usize);
    let mut steps = 0u64;
    for _ in 0..episodes {
        stack.reset(env.reset(&mut rng));
        let mut ret = 0.0;
        loop {
            steps += 1;
            if steps.is_multiple_of(EVAL_CHECK_STEPS) && !keep_going() {
                return None;
            }
            let a = policy.argmax(stack.as_slice(), &mut ws) as u32;
            // The loop leaves at the episode's end, so step cannot fail here.
            let Ok(s) = env.step(a) else { break };
            ret += s.reward;
            if s.terminated || s.truncated {
                break;
            }
            stack.push(env.obs());
        }
        returns.push(ret);
    }
    Some(Evaluation { returns })
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::envs::EnvId;
    use shared::mlp::Layout;

    fn actor(frames: usize, eps: f64) -> Actor {
        let layout = Layout::new(4 * frames, &[8], 2).unwrap();
        let net = Mlp::new(layout, &mut StdRng::seed_from_u64(0));
        Actor::new(0, 7, &EnvId::CartPole.maker(), frames, net, EpsilonSchedule::Constant { epsilon: eps })
    }

    /// What the learner keeps of one stream to take each transition's state: the
    /// observation the stream is at (`None`: it awaits a start).
    #[derive(Debug, Default)]
    pub(crate) struct Follow {
        at: Option<ObsBuf>,
    }

    impl Follow {
        /// The state `t` started from, as the learner takes it (its start, or where the
        /// last one left the stream), and where the stream goes on from.
        pub(crate) fn take(&mut self, t: &Transition<'_>) -> ObsBuf {
            if let Some(s) = t.start {
                assert_eq!(t.step, 0, "a start comes with an episode's first step");
                self.at = Some(ObsBuf::of(s));
            }
            let state = self.at.take().expect("the learner has the state: a start came wherever it had none");
            // After a termination the observation is the next episode's first; after a
            // truncation the next episode brings its own start.
            self.at = (t.terminated == 1 || t.truncated == 0).then(|| ObsBuf::of(t.obs));
            state
        }
    }

    /// Each transition's state, rebuilt as the learner does from what crossed (the
    /// observations the transitions carry and the starts), is the observation the
    /// actor stood at; every observation crosses once (a start only where the learner
    /// lacks it), and the steps and episodes chain.
    #[test]
    fn transitions_chain_within_and_across_episodes() {
        let mut a = actor(2, 0.5);
        let mut prev: Option<OwnedTransition> = None;
        let (mut episodes, mut follow, mut starts) = (0, Follow::default(), 0);
        for _ in 0..2000 {
            let before = a.streams[0].current.clone();
            let (t, end) = a.step().unwrap();
            assert_eq!(follow.take(&t.view()), before, "the state as the learner takes it");
            starts += u32::from(t.start.is_some());
            if let Some(p) = &prev {
                if p.is_last() {
                    assert_eq!((t.step, t.episode), (0, p.episode + 1));
                } else {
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
        assert_eq!(starts, 1, "CartPole terminates: only the process's first episode sends its start");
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
        let e1 = evaluate_view(a.policy(), &EnvId::CartPole.maker(), 1, 5, 3);
        let e2 = evaluate_view(a.policy(), &EnvId::CartPole.maker(), 1, 5, 3);
        assert_eq!(e1, e2);
        assert!(e1.returns.iter().all(|&r| (1.0..=500.0).contains(&r)));
    }

    /// An evaluation asked to stop gives up within a check's steps; one never asked
    /// plays what `evaluate_view` plays.
    #[test]
    fn an_evaluation_told_to_stop_gives_up() {
        // An untrained policy plays MountainCar's 200 steps an episode.
        let net = Mlp::new(Layout::new(2, &[8], 3).unwrap(), &mut StdRng::seed_from_u64(0));
        let env = EnvId::MountainCar.maker();
        let mut looks = 0;
        let stopped = evaluate_until(net.view(), &env, 1, 20, 3, || {
            looks += 1;
            looks < 3
        });
        // 20 episodes of 200 steps would take 15 looks.
        assert_eq!((stopped, looks), (None, 3));
        let played = evaluate_until(net.view(), &env, 1, 3, 3, || true);
        assert_eq!(played, Some(evaluate_view(net.view(), &env, 1, 3, 3)));
    }

    #[test]
    fn act_uses_the_sink_and_takes_only_newer_weights() {
        let mut a = actor(1, 0.0);
        let mut queue = Transitions::new(4);
        let other = Mlp::new(Layout::new(4, &[8], 2).unwrap(), &mut StdRng::seed_from_u64(9));
        let mut latest = memory::Latest { version: 3, params: other.params() };
        let mut ended = Vec::new();
        a.act::<_, _, Box<dyn std::error::Error>>(&mut queue, &mut latest, &mut ended).unwrap();
        assert_eq!(queue.len(), 1);
        assert_eq!(a.policy_version(), 3);
        assert_eq!(queue.get(0).policy_version, 3);
        assert_eq!(a.policy().params(), other.params());
        assert!(ended.is_empty());
        // An older or equal version is not loaded again.
        let mut stale = memory::Latest { version: 2, params: &[] };
        a.act::<_, _, Box<dyn std::error::Error>>(&mut queue, &mut stale, &mut ended).unwrap();
        assert_eq!((a.policy_version(), queue.len()), (3, 2));
        // Weights of another layout are refused.
        let mut bad = memory::Latest { version: 4, params: &[0.0; 3] };
        assert!(a.act::<_, _, Box<dyn std::error::Error>>(&mut queue, &mut bad, &mut ended).is_err());
    }

    /// Weights held in place act exactly as the same weights copied in; a held buffer
    /// of another length is refused, and loading a copy afterwards owns it again.
    #[test]
    fn held_weights_act_as_copied_ones() {
        let (mut copied, mut held) = (actor(2, 0.2), actor(2, 0.2));
        let other = Mlp::new(copied.layout().clone(), &mut StdRng::seed_from_u64(5));
        copied.load_policy(4, other.params()).unwrap();
        held.hold_policy(4, Box::new(other.params().to_vec())).unwrap();
        assert!(held.holds_policy() && !copied.holds_policy());
        for _ in 0..500 {
            assert_eq!(copied.step().unwrap(), held.step().unwrap());
        }
        assert!(held.hold_policy(5, Box::new(vec![0.0; 3])).is_err());
        assert_eq!(held.policy_version(), 4);
        held.load_policy(6, other.params()).unwrap();
        assert!(!held.holds_policy());
        assert_eq!((held.policy_version(), held.policy().params()), (6, other.params()));
    }

    /// An actor of 4 envs in lockstep: env 0 draws and acts exactly as a one-env actor
    /// of the same index and seed; every env is a stream of its own (its `env` on each
    /// transition, its episodes and states chaining), and the envs' streams differ.
    #[test]
    fn envs_in_lockstep_are_streams_of_their_own() {
        let net = || Mlp::new(Layout::new(8, &[8], 2).unwrap(), &mut StdRng::seed_from_u64(0));
        let schedule = EpsilonSchedule::Constant { epsilon: 0.3 };
        let mut one = Actor::new(2, 7, &EnvId::CartPole.maker(), 2, net(), schedule);
        let mut four = Actor::with_envs(2, 7, &EnvId::CartPole.maker(), 2, net(), vec![schedule; 4]);
        assert_eq!(four.envs(), 4);
        let mut out = Lockstep::default();
        let mut prev: [Option<OwnedTransition>; 4] = Default::default();
        let mut follow: [Follow; 4] = Default::default();
        let mut episodes = [0u32; 4];
        for _ in 0..1500 {
            let before: Vec<ObsBuf> = four.streams.iter().map(|s| s.current.clone()).collect();
            four.step_all(&mut out).unwrap();
            assert_eq!(out.len(), 4);
            let (t0, end0) = out.get(0);
            assert_eq!((OwnedTransition::from(t0), end0), one.step().unwrap(), "env 0 is the one-env actor");
            for e in 0..out.len() {
                let (t, end) = out.get(e);
                assert_eq!((t.actor, usize::from(t.env)), (2, e));
                assert_eq!(follow[e].take(&t), before[e], "env {e}'s state as the learner takes it");
                if let Some(p) = &prev[e] {
                    if p.is_last() {
                        assert_eq!((t.step, t.episode), (0, p.episode + 1));
                    } else {
                        assert_eq!((t.step, t.episode), (p.step + 1, p.episode));
                    }
                }
                episodes[e] += u32::from(end.is_some());
                prev[e] = Some(t.into());
            }
        }
        assert_eq!(four.steps(), 6000);
        assert!(episodes.iter().all(|&n| n > 20), "{episodes:?}");
        let firsts: std::collections::HashSet<Vec<u32>> = prev
            .iter()
            .map(|t| t.as_ref().unwrap().obs.view().as_f32().unwrap().iter().map(|v| v.to_bits()).collect())
            .collect();
        assert_eq!(firsts.len(), 4, "the envs run apart");
        // A rejoin splits the position over the envs.
        four.rejoin(10);
        assert_eq!(four.steps(), 10);
    }

    /// |r + γ·max Q(s′) − Q(s, a)| of `t` by hand from `net`'s forward passes on the
    /// stack `obs` it acted on and the next one (no bootstrap after a termination).
    fn td_error_by_hand(net: &Mlp, obs: &[f32], t: &Transition<'_>, gamma: f32) -> f32 {
        let q = |x: &[f32]| net.forward(x, 1, &mut Workspace::default()).to_vec();
        let mut next = obs[4..].to_vec();
        next.extend_from_slice(t.obs.as_f32().unwrap());
        let bootstrap =
            if t.terminated == 1 { 0.0 } else { gamma * q(&next).into_iter().fold(f32::NEG_INFINITY, f32::max) };
        (t.reward + bootstrap - q(obs)[usize::from(t.action)]).abs()
    }

    /// With several envs, the priorities are each env's one-step |TD error| (from
    /// forward passes of its own stacks, by hand) and the actions those of the same
    /// actor without priorities.
    #[test]
    fn priorities_of_lockstep_envs_are_their_own_td_errors() {
        let net = Mlp::new(Layout::new(8, &[8], 2).unwrap().with_dueling(true).unwrap(), &mut StdRng::seed_from_u64(3));
        let schedule = EpsilonSchedule::Constant { epsilon: 0.5 };
        let mut with = Actor::with_envs(0, 1, &EnvId::CartPole.maker(), 2, net.clone(), vec![schedule; 3]);
        let mut without = Actor::with_envs(0, 1, &EnvId::CartPole.maker(), 2, net.clone(), vec![schedule; 3]);
        with.set_priorities(Some(0.9));
        let (mut a, mut b) = (Lockstep::default(), Lockstep::default());
        let mut terminal = 0;
        for _ in 0..300 {
            let stacks: Vec<Vec<f32>> = with.streams.iter().map(|s| s.frames.as_slice().to_vec()).collect();
            with.step_all(&mut a).unwrap();
            without.step_all(&mut b).unwrap();
            for (e, obs) in stacks.iter().enumerate() {
                let ((t, _), (u, _)) = (a.get(e), b.get(e));
                assert_eq!((t.action, t.obs, u.priority), (u.action, u.obs, 0.0));
                let expected = td_error_by_hand(&net, obs, &t, 0.9);
                terminal += u32::from(t.terminated);
                assert!((t.priority - expected).abs() < 1e-5, "{} vs {expected}", t.priority);
            }
        }
        assert!(terminal > 0, "the check covered terminations");
    }

    /// `set_priorities`: each transition carries |r + γ·max Q(s′) − Q(s, a)| of the
    /// actor's own network (by hand from its forward passes; no bootstrap after a
    /// termination), the actions are those of an actor without priorities, and
    /// without it the priority is 0.
    #[test]
    fn actor_priorities_are_one_step_td_errors() {
        let (mut with, mut without) = (actor(2, 0.3), actor(2, 0.3));
        with.set_priorities(Some(0.9));
        let net = Mlp::from_params(with.layout().clone(), with.policy().params().to_vec()).unwrap();
        let mut terminal = 0;
        for _ in 0..300 {
            let obs = with.observation().to_vec();
            let (t, _) = with.step().unwrap();
            let (u, _) = without.step().unwrap();
            assert_eq!((t.action, &t.start, &t.obs), (u.action, &u.start, &u.obs));
            assert_eq!(u.priority, 0.0);
            let expected = td_error_by_hand(&net, &obs, &t.view(), 0.9);
            terminal += u32::from(t.terminated);
            assert!((t.priority - expected).abs() < 1e-5, "{} vs {expected}", t.priority);
        }
        assert!(terminal > 0, "the check covered terminations");
    }

    /// Acrobot and MountainCar through the same actor: transitions chain, observations
    /// are the env's size padded with zeros, explored actions cover all three, rewards
    /// and episode lengths are the env's.
    #[test]
    fn other_envs_act_through_the_same_actor() {
        for env in [EnvId::Acrobot, EnvId::MountainCar] {
            let spec = env.spec();
            let net = Mlp::new(Layout::new(2 * spec.obs_dim, &[8], 3).unwrap(), &mut StdRng::seed_from_u64(1));
            let mut a = Actor::new(0, 7, &env.maker(), 2, net, EpsilonSchedule::Constant { epsilon: 1.0 });
            assert_eq!(a.observation().len(), 2 * spec.obs_dim);
            let (mut seen, mut ends, mut follow, mut starts) = ([false; 3], 0, Follow::default(), 0);
            for _ in 0..3 * spec.time_limit {
                let before = a.streams[0].current.clone();
                let (t, end) = a.step().unwrap();
                seen[usize::from(t.action)] = true;
                assert_eq!(t.obs.len(), spec.obs_dim);
                assert!(t.reward == -1.0 || (env == EnvId::Acrobot && t.terminated == 1 && t.reward == 0.0));
                assert_eq!(follow.take(&t.view()), before);
                starts += u32::from(t.start.is_some());
                if let Some(e) = end {
                    assert!(e.length <= spec.time_limit);
                    assert_eq!(e.length == spec.time_limit, t.truncated == 1);
                    ends += 1;
                }
            }
            // Random play truncates: each episode after a truncation sends its start.
            assert!(starts > 1, "{env}: {starts} starts");
            assert_eq!(seen, [true; 3], "{env}");
            assert!(ends >= 1, "{env}");
            let ev = evaluate_view(a.policy(), &env.maker(), 2, 2, 3);
            assert!(ev.returns.iter().all(|&r| r <= 0.0 && r >= -(spec.time_limit as f32)), "{env}: {:?}", ev.returns);
        }
    }

    /// An actor whose envs are stepped outside it (here by the test, on CartPole):
    /// the transitions chain within episodes and restart at step 0 from the next
    /// episode's first observation, the actions recorded are the ones it chose, and
    /// misuse is refused before anything changes.
    #[test]
    fn an_actor_stepped_outside_records_what_its_envs_did() {
        let maker = EnvId::CartPole.maker();
        let spec = maker.spec().clone();
        let net = Mlp::new(Layout::new(8, &[8], 2).unwrap(), &mut StdRng::seed_from_u64(0));
        let schedule = EpsilonSchedule::Constant { epsilon: 0.5 };
        let mut a = Actor::outside(1, 3, spec, 2, net, vec![schedule; 2]);
        let mut envs: Vec<_> = (0..2).map(|_| maker.make()).collect();
        let mut rng = StdRng::seed_from_u64(5);
        let floats = |o: Obs<'_>| o.as_f32().unwrap().to_vec();
        let mut obs: Vec<f32> = envs.iter_mut().flat_map(|e| floats(e.reset(&mut rng))).collect();
        let mut out = Lockstep::default();
        let o = Obs::F32(&obs);
        let idle = [Step { reward: 0.0, terminated: false, truncated: false }; 2];
        assert_eq!(a.record(&[0, 0], &idle, o, o, &mut out), Err(OutsideError::NoActions));
        let (mut prev, mut ends): (Vec<Option<OwnedTransition>>, u32) = (vec![None, None], 0);
        let mut follow: [Follow; 2] = Default::default();
        for i in 0..600 {
            let actions = a.choose_for(Obs::F32(&obs)).unwrap().to_vec();
            if i == 0 {
                assert_eq!(a.choose_for(Obs::F32(&obs)), Err(OutsideError::Unobserved));
            }
            let steps: Vec<Step> = envs.iter_mut().zip(&actions).map(|(e, &x)| e.step(x).unwrap()).collect();
            let reached: Vec<f32> = envs.iter().flat_map(|e| floats(e.obs())).collect();
            let other: Vec<u32> = actions.iter().map(|x| 1 - x).collect();
            let refused = a.record(&other, &steps, Obs::F32(&reached), Obs::F32(&reached), &mut out);
            assert!(matches!(refused, Err(OutsideError::OtherAction { env: 0, .. })), "{refused:?}");
            let starts: Vec<f32> = envs
                .iter_mut()
                .zip(&steps)
                .flat_map(
                    |(e, s)| if s.terminated || s.truncated { floats(e.reset(&mut rng)) } else { floats(e.obs()) },
                )
                .collect();
            a.record(&actions, &steps, Obs::F32(&reached), Obs::F32(&starts), &mut out).unwrap();
            for e in 0..2 {
                let (t, end) = out.get(e);
                // The observation carried: the one reached, or after a termination the next episode's first.
                let carried =
                    if t.terminated == 1 { &starts[e * 4..(e + 1) * 4] } else { &reached[e * 4..(e + 1) * 4] };
                assert_eq!((u32::from(t.action), t.obs), (actions[e], Obs::F32(carried)));
                assert_eq!(follow[e].take(&t).view(), Obs::F32(&obs[e * 4..(e + 1) * 4]));
                if let Some(p) = &prev[e] {
                    if p.is_last() {
                        assert_eq!((t.step, t.episode), (0, p.episode + 1));
                    } else {
                        assert_eq!((t.step, t.episode), (p.step + 1, p.episode));
                    }
                }
                ends += u32::from(end.is_some());
                prev[e] = Some(t.into());
            }
            obs = starts;
        }
        assert!(ends > 10, "{ends} episodes ended");
        assert_eq!(a.steps(), 1200);
        let moved: Vec<f32> = obs.iter().map(|x| x + 1.0).collect();
        assert_eq!(a.choose_for(Obs::F32(&moved)), Err(OutsideError::NotTheLastObservation { env: 0 }));
    }

    #[test]
    #[should_panic(expected = "does not fit Acrobot-v1")]
    fn a_policy_of_another_env_is_refused() {
        let net = Mlp::new(Layout::new(4, &[8], 2).unwrap(), &mut StdRng::seed_from_u64(1));
        Actor::new(0, 7, &EnvId::Acrobot.maker(), 1, net, EpsilonSchedule::Constant { epsilon: 0.1 });
    }
}
