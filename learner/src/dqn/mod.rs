//! The DQN / Double DQN learner: replay buffer, online and target networks,
//! optimizer, and the replay-ratio bookkeeping that decides when to update.
//!
//! Reading order: [`DqnLearner::observe`] takes one actor transition (rebuilding its
//! frame stack, folding it into its actor's n-step window and storing what that
//! completes), [`DqnLearner::train_pending`] runs the updates the replay ratio has
//! earned, and [`DqnLearner::update`] is one gradient step (with prioritized replay:
//! importance-weighted, and the batch's priorities set from its new TD errors).

use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};
use shared::config::{Algo, DqnConfig, TargetUpdate};
use shared::mlp::{Layout, Mlp};
use shared::optim::Optimizer;
use shared::transition::Transition;

use crate::replay::{Batch, Replay, ReplayBuffer, StackedRef};
use memory::{Memory, TakeRules};
use update::{Tally, UpdateCtx, Workers};

mod memory;
pub mod stacking;
pub mod targets;
mod update;

/// What one update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// The TD loss of the batch.
    pub loss: f32,
    /// Mean Q(s, a) over the batch.
    pub mean_q: f32,
}

/// Means over a stretch of updates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TallyMeans {
    /// TD loss of an update (as `--loss` defines it over its batch).
    pub loss: f64,
    /// |δ| of a sample.
    pub abs_td: f64,
}

/// Everything of a learner that a resumed run needs to go on exactly where it
/// stopped (a checkpoint holds it); the replay buffer only if asked for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    /// Online network parameters.
    pub online: Vec<f32>,
    /// Target network parameters.
    pub target: Vec<f32>,
    /// Optimizer state.
    pub optimizer: Optimizer,
    /// Replay sampling RNG.
    pub rng: ChaCha12Rng,
    /// Updates done.
    pub updates: u64,
    /// Transitions taken in.
    pub transitions: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Replay-ratio credit not yet spent.
    pub credit: f64,
    /// Sum and count behind the mean policy lag.
    pub lag: (f64, u64),
    /// The replay buffer (`--checkpoint-replay`), else empty on resume.
    pub replay: Option<Replay>,
}

/// Why a saved [`LearnerState`] cannot be restored.
#[derive(Debug, thiserror::Error)]
#[error("learner state does not fit the network {layout}: {detail}")]
pub struct RestoreError {
    layout: String,
    detail: String,
}

/// Learner state: everything a DQN update needs.
#[derive(Debug)]
pub struct DqnLearner {
    cfg: DqnConfig,
    target_rule: TargetUpdate,
    online: Mlp,
    target: Mlp,
    /// `--algo ddqn-original`: the copy of the online network that chooses the next
    /// action, refreshed every `--selector-refresh-episodes` episodes.
    selector: Option<Mlp>,
    opt: Optimizer,
    /// Per-stream observations, n-step windows and the replay.
    memory: Memory,
    /// Env steps over which β is annealed to its end value.
    beta_budget: u64,
    /// Replay sampling (ChaCha12, the algorithm behind `StdRng`, which can be saved).
    rng: ChaCha12Rng,
    updates: u64,
    transitions: u64,
    episodes: u64,
    credit: f64,
    lag_sum: f64,
    lag_count: u64,
    // Scratch, reused every update.
    batch: Batch,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    abs_td: Vec<f32>,
    /// The updates since [`Self::take_tally`] last read them.
    tally: Tally,
    /// The learner's threads and their slices of each update.
    workers: Workers,
}

impl DqnLearner {
    /// A learner whose online network is `online`; the target starts as a copy.
    /// `seed` seeds replay sampling.
    ///
    /// # Panics
    /// If `cfg.learner_threads` is `auto` (resolve it first) or its pool cannot start.
    pub fn new(cfg: &DqnConfig, frames: usize, online: Mlp, seed: u64) -> Self {
        let threads =
            cfg.learner_threads.count().expect("--learner-threads auto is resolved before the learner starts");
        let layout: &Layout = online.layout();
        let obs_dim = layout.input();
        let capacity = if cfg.no_replay { cfg.batch } else { cfg.buffer };
        let n = online.params().len();
        let per = &cfg.priority;
        let replay = if per.per {
            ReplayBuffer::prioritized(capacity, obs_dim, per.per_alpha, per.per_eps)
        } else {
            ReplayBuffer::new(capacity, obs_dim)
        };
        Self {
            target_rule: cfg.target_update(),
            cfg: cfg.clone(),
            target: online.clone(),
            selector: (cfg.algo == Algo::DdqnOriginal).then(|| online.clone()),
            opt: Optimizer::new(cfg.optimizer_spec(), n),
            memory: Memory::stacked(replay, frames, obs_dim, cfg.n_step, cfg.gamma),
            beta_budget: shared::config::DEFAULT_ENV_STEPS,
            rng: ChaCha12Rng::seed_from_u64(seed),
            updates: 0,
            transitions: 0,
            episodes: 0,
            credit: 0.0,
            lag_sum: 0.0,
            lag_count: 0,
            batch: Batch::default(),
            obs: vec![0.0; obs_dim],
            next_obs: vec![0.0; obs_dim],
            abs_td: Vec::new(),
            tally: Tally::default(),
            workers: Workers::new(threads, n),
            online,
        }
    }

    /// Anneals prioritized replay's β from its start to its end value over `env_steps`
    /// transitions taken in (the run's budget; [`shared::config::DEFAULT_ENV_STEPS`] unless set).
    pub fn with_beta_budget(mut self, env_steps: u64) -> Self {
        self.beta_budget = env_steps;
        self
    }

    /// Takes transitions of actors that step `envs` environments each: frame stacks
    /// and n-step windows are kept per (actor, env) stream.
    pub fn with_envs_per_actor(mut self, envs: usize) -> Self {
        let memory = std::mem::replace(&mut self.memory, Memory::stacked(ReplayBuffer::new(1, 1), 1, 1, 1, 1.0));
        self.memory = memory.with_envs(envs);
        self
    }

    /// Takes observations of `spec`: for `u8` ones (images) the replay stores each
    /// frame once and builds the stacks when it samples (`replay::frames`); `f32` ones
    /// stay stored stacked. Call before [`Self::with_envs_per_actor`].
    ///
    /// # Panics
    /// If `spec` is `u8` and the config has no replay (`--no-replay`: refused by
    /// `TrainConfig::validate` for image runs), or the network's input is not `frames`
    /// of `spec`'s observations.
    pub fn with_spec(mut self, spec: &shared::env::EnvSpec, frames: usize) -> Self {
        if spec.obs_dtype != shared::obs::Dtype::U8 {
            return self;
        }
        assert!(!self.cfg.no_replay, "image runs keep a replay (frames are stored once in it)");
        assert_eq!(self.online.layout().input(), spec.obs_dim * frames, "the network reads {frames} frames");
        let per = self.cfg.priority.per.then_some((self.cfg.priority.per_alpha, self.cfg.priority.per_eps));
        self.memory = Memory::frames(spec, frames, self.cfg.buffer, per, self.cfg.n_step, self.cfg.gamma);
        self
    }

    /// β of the next update.
    pub fn beta(&self) -> f64 {
        self.cfg.priority.beta(self.transitions, self.beta_budget)
    }

    /// A copy of the state a resumed run needs (with the replay buffer if `replay`).
    pub fn state(&self, replay: bool) -> LearnerState {
        LearnerState {
            online: self.online.params().to_vec(),
            target: self.target.params().to_vec(),
            optimizer: self.opt.clone(),
            rng: self.rng.clone(),
            updates: self.updates,
            transitions: self.transitions,
            episodes: self.episodes,
            credit: self.credit,
            lag: (self.lag_sum, self.lag_count),
            replay: replay.then(|| self.memory.saved()),
        }
    }

    /// Goes on from a saved state (checked against this learner's network first).
    /// Without a saved replay buffer the buffer starts empty, and updates are earned
    /// again once it holds `--learning-starts` transitions.
    pub fn restore(&mut self, state: LearnerState) -> Result<(), RestoreError> {
        let layout = self.online.layout().clone();
        let fail = |detail: &str| RestoreError { layout: layout.to_string(), detail: detail.to_string() };
        let n = layout.num_params();
        if state.online.len() != n || state.target.len() != n {
            return Err(fail("parameter count differs"));
        }
        if !state.optimizer.fits(n) {
            return Err(fail("optimizer state is for another parameter count"));
        }
        if !(state.credit.is_finite() && state.credit >= 0.0) {
            return Err(fail("negative or non-finite replay credit"));
        }
        // The replay first: checked whole before anything of this learner changes.
        let had_replay = state.replay.is_some();
        match state.replay {
            Some(r) => self.memory.restore(r, layout.input(), layout.output()).map_err(|e| fail(&e.to_string()))?,
            None => self.memory.clear(),
        }
        self.online.load(&state.online).map_err(|e| fail(&e.to_string()))?;
        // The selector is not saved (the checkpoint format stays as it is): a resumed
        // `ddqn-original` run starts with a fresh copy, as at a refresh.
        self.refresh_selector();
        self.target.load(&state.target).map_err(|e| fail(&e.to_string()))?;
        self.opt = state.optimizer;
        self.rng = state.rng;
        self.updates = state.updates;
        self.transitions = state.transitions;
        self.episodes = state.episodes;
        (self.lag_sum, self.lag_count) = state.lag;
        self.credit = if had_replay { state.credit } else { 0.0 };
        Ok(())
    }

    /// The online network (what actors act with).
    pub fn online(&self) -> &Mlp {
        &self.online
    }

    /// The target network (equal to the online one under `--no-target`'s bootstrapping rule: unused).
    pub fn target(&self) -> &Mlp {
        &self.target
    }

    /// The optimizer state.
    pub fn optimizer(&self) -> &Optimizer {
        &self.opt
    }

    /// Updates done.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Transitions received.
    pub fn transitions(&self) -> u64 {
        self.transitions
    }

    /// Episodes finished, as seen in the transition stream.
    pub fn episodes(&self) -> u64 {
        self.episodes
    }

    /// The stacked state of the last transition stacked (valid right after an
    /// [`observe`](Self::observe) that did not skip), as the network reads it.
    pub fn last_stacked_obs(&mut self) -> &[f32] {
        self.memory.last_stack_into(&mut self.obs);
        &self.obs
    }

    /// Transitions skipped because their frame stack could not be rebuilt.
    pub fn skipped(&self) -> u64 {
        self.memory.skipped()
    }

    /// Steps dropped from n-step windows by gaps in their actor's stream.
    pub fn nstep_dropped(&self) -> u64 {
        self.memory.nstep_dropped()
    }

    /// Mean policy lag: learner updates done when a transition was taken in, minus the
    /// version of the weights that chose its action, averaged over transitions.
    pub fn mean_policy_lag(&self) -> f64 {
        if self.lag_count == 0 {
            0.0
        } else {
            self.lag_sum / self.lag_count as f64
        }
    }

    /// Whether enough data is held to train.
    pub fn ready(&self) -> bool {
        if self.uses_each_once() {
            self.memory.len() == self.cfg.batch
        } else {
            self.memory.len() >= self.cfg.learning_starts.max(self.cfg.batch)
        }
    }

    /// Takes one transition: stacks it, folds it into its actor's n-step window, stores
    /// what the window completes (with `--n-step 1`, the transition itself), counts
    /// finished episodes (and refreshes the target on the episode rule), and earns
    /// replay-ratio credit for each transition stored.
    ///
    /// Without replay the store holds exactly one batch: when it is full, that batch
    /// is trained on here, before the next transition takes a slot, so however many
    /// transitions a caller hands in between updates, each is trained on exactly once.
    ///
    /// Callers hand in checked transitions (`link::validate`); an action beyond the
    /// network's outputs is still refused here (returns false, nothing changes),
    /// since it would index another sample's Q-value in the update.
    pub fn observe(&mut self, t: &Transition<'_>) -> bool {
        self.observe_all(std::iter::once(*t)) == 1
    }

    /// [`Self::observe_from`] of the one actor process of a run in one process.
    pub fn observe_all<'a>(&mut self, ts: impl IntoIterator<Item = Transition<'a>>) -> u64 {
        self.observe_from(0, ts)
    }

    /// Takes transitions of actor process `incarnation` in order, as [`Self::observe`]
    /// each (a stream is never stacked across two processes), and stores the n-step
    /// transitions they complete into the replay at once (one batch insert: the rows
    /// are written one after another and a prioritized buffer's sum tree is refreshed
    /// once for all of them). The learner state after it is exactly that after
    /// observing them one by one. Returns how many were taken (the others had an
    /// action beyond the network's outputs).
    pub fn observe_from<'a>(&mut self, incarnation: u64, ts: impl IntoIterator<Item = Transition<'a>>) -> u64 {
        let rules = TakeRules { truncation_as_terminal: self.cfg.truncation_as_terminal };
        let mut taken = 0;
        for t in ts {
            if usize::from(t.action) >= self.online.layout().output() {
                continue;
            }
            taken += 1;
            self.transitions += 1;
            self.lag_sum += self.updates.saturating_sub(t.policy_version) as f64;
            self.lag_count += 1;
            self.memory.take(incarnation, &t, rules, &mut self.obs, &mut self.next_obs);
            if self.uses_each_once() {
                // Each stored transition may train (and on the target the episode
                // rule refreshes below): store in order.
                self.store_all();
            }
            if t.is_last() {
                self.episodes += 1;
                if let TargetUpdate::Episodes(n) = self.target_rule {
                    if self.episodes.is_multiple_of(n) {
                        self.sync_target();
                    }
                }
                if self.episodes.is_multiple_of(self.cfg.selector_refresh_episodes) {
                    self.refresh_selector();
                }
            }
        }
        self.store_all();
        taken
    }

    /// Stores the n-step transitions the windows completed and earns their credit:
    /// one batch insert into the replay, or without replay one at a time (each may
    /// train first).
    fn store_all(&mut self) {
        if self.uses_each_once() {
            let mut memory =
                std::mem::replace(&mut self.memory, Memory::stacked(ReplayBuffer::new(1, 1), 1, 1, 1, 1.0));
            memory.drain_each(|replay, e| self.store_without_replay(replay, e));
            self.memory = memory;
            return;
        }
        let ready_at = self.cfg.learning_starts.max(self.cfg.batch);
        let ready = self.memory.store(self.cfg.priority.actor_priorities(), ready_at);
        self.credit += self.cfg.updates_per_step * ready as f64;
    }

    /// Without replay: trains on the full store first if it is (each transition is
    /// trained on once), then stores one (n-step) transition; no credit is earned.
    fn store_without_replay(&mut self, replay: &mut ReplayBuffer, e: &crate::replay::nstep::NStepTransition<Vec<f32>>) {
        if replay.len() == self.cfg.batch {
            self.update_on(replay);
        }
        let t =
            StackedRef { obs: &e.obs, next_obs: &e.next_obs, action: e.action, reward: e.reward, discount: e.discount };
        let priority = self.cfg.priority.actor_priorities().then_some(e.priority);
        replay.push(t, priority);
    }

    /// Transitions the replay buffer holds, and its capacity.
    pub fn replay_fill(&self) -> (usize, usize) {
        (self.memory.len(), self.memory.capacity())
    }

    /// What the updates since the last call had on average (none: `None`), for the
    /// run's TensorBoard scalars; starts a new tally.
    pub fn take_tally(&mut self) -> Option<TallyMeans> {
        std::mem::take(&mut self.tally).means()
    }

    /// Updates earned but not yet run.
    pub fn pending_updates(&self) -> u64 {
        if self.uses_each_once() {
            u64::from(self.ready())
        } else {
            self.credit.floor() as u64
        }
    }

    /// Runs every earned update; returns how many ran and the last one's stats.
    pub fn train_pending(&mut self) -> (u64, Option<UpdateStats>) {
        let mut n = 0;
        let mut last = None;
        while self.pending_updates() > 0 {
            last = Some(self.update());
            if !self.uses_each_once() {
                self.credit -= 1.0;
            }
            n += 1;
        }
        (n, last)
    }

    /// `--no-replay` without `--no-replay-matched`: each transition is trained on once,
    /// in consecutive batches, and the updates follow the batches filled (no credit).
    /// The matched control keeps the newest batch and earns credit as a replay run.
    fn uses_each_once(&self) -> bool {
        self.cfg.no_replay && !self.cfg.no_replay_matched
    }

    fn sync_target(&mut self) {
        // Both have the same layout by construction.
        self.target.params_mut().copy_from_slice(self.online.params());
    }

    /// `--algo ddqn-original`: the selector becomes a copy of the online network.
    fn refresh_selector(&mut self) {
        if let Some(s) = &mut self.selector {
            s.params_mut().copy_from_slice(self.online.params());
        }
    }

    /// One gradient step on a sampled batch (or, without replay, on the newest
    /// `batch` transitions: each used once, or with `--no-replay-matched` all of the
    /// newest batch at every update).
    ///
    /// # Panics
    /// If called before [`DqnLearner::ready`].
    pub fn update(&mut self) -> UpdateStats {
        assert!(self.ready(), "update before the replay buffer holds enough transitions");
        match &mut self.memory {
            Memory::Stacked { replay, .. } if self.cfg.no_replay && !self.cfg.no_replay_matched => {
                replay.drain_into(&mut self.batch)
            }
            Memory::Stacked { replay, .. } if self.cfg.no_replay_matched => replay.all_into(&mut self.batch),
            memory => {
                let beta = self.cfg.priority.beta(self.transitions, self.beta_budget);
                memory.sample_into(self.cfg.batch, &mut self.rng, beta, &mut self.batch);
            }
        }
        self.train_batch()
    }

    /// Without replay: one gradient step on the full store `replay` (emptied).
    fn update_on(&mut self, replay: &mut ReplayBuffer) -> UpdateStats {
        replay.drain_into(&mut self.batch);
        self.train_batch()
    }

    /// One gradient step on the minibatch in `self.batch`.
    fn train_batch(&mut self) -> UpdateStats {
        let n = self.batch.len();
        let (loss, q_sum) = self.gradient();
        if self.memory.is_prioritized() {
            self.abs_td.clear();
            self.abs_td.extend(self.workers.deltas().map(f32::abs));
            self.memory.update_priorities(&self.batch.slots, &self.abs_td);
        }
        let abs_td: f64 = self.workers.deltas().map(|d| f64::from(d.abs())).sum();
        self.tally.add(loss, abs_td, n);
        self.workers.step_optimizer(&mut self.opt, self.online.params_mut(), self.cfg.grad_clamp);
        self.updates += 1;
        if let TargetUpdate::Updates(every) = self.target_rule {
            if self.updates.is_multiple_of(every) {
                self.sync_target();
            }
        }
        UpdateStats { loss, mean_q: q_sum / n as f32 }
    }

    /// The loss of the minibatch in `self.batch` and its gradient with respect to the
    /// online parameters, left in the workers' shards; returns (loss, Σ Q(s, a)).
    fn gradient(&mut self) -> (f32, f32) {
        let boot = if self.target_rule == TargetUpdate::None { &self.online } else { &self.target };
        let chooser = self.selector.as_ref().unwrap_or(&self.online);
        let cx = UpdateCtx {
            online: &self.online,
            chooser,
            boot,
            algo: self.cfg.algo,
            loss: self.cfg.loss,
            batch: &self.batch,
        };
        self.workers.gradient(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use rand::rngs::StdRng;
    use shared::config::LossKind;
    use shared::obs::{Obs, ObsBuf};
    use shared::transition::{OwnedTransition, TransitionMeta};

    impl DqnLearner {
        /// The stacked replay of a vector run.
        fn replay(&self) -> &ReplayBuffer {
            match &self.memory {
                Memory::Stacked { replay, .. } => replay,
                Memory::Frames { .. } => panic!("an image run's replay holds frames"),
            }
        }
    }

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        dqn: DqnConfig,
    }

    /// The config of `args`, one-step unless they give `--n-step` (the tests count
    /// stored transitions one per step).
    fn cfg(args: &[&str]) -> DqnConfig {
        let mut v = vec!["x"];
        if !args.contains(&"--n-step") {
            v.extend(["--n-step", "1"]);
        }
        v.extend_from_slice(args);
        Cli::parse_from(v).dqn
    }

    fn net() -> Mlp {
        Mlp::new(Layout::new(4, &[16], 2).unwrap(), &mut StdRng::seed_from_u64(0))
    }

    fn transition(step: u32, last: bool) -> OwnedTransition {
        let x = step as f32 * 0.01;
        OwnedTransition {
            meta: TransitionMeta {
                step,
                reward: 1.0,
                action: (step % 2) as u8,
                terminated: u8::from(last),
                ..Default::default()
            },
            start: (step == 0).then(|| ObsBuf::F32(vec![x, 0.0, 0.0, 0.0])),
            obs: ObsBuf::F32(vec![x + 0.01, 0.0, 0.0, 0.0]),
        }
    }

    /// Step `s` of a stream of episodes of `len` steps that terminate.
    fn chained(s: u32, len: u32) -> OwnedTransition {
        let mut t = transition(s % len, s % len == len - 1);
        t.meta.episode = u64::from(s / len);
        t
    }

    /// A CartPole-sized transition of zero observations with `meta`.
    fn owned(meta: TransitionMeta) -> OwnedTransition {
        let start = (meta.step == 0).then(|| ObsBuf::F32(vec![0.0; 4]));
        OwnedTransition { meta, start, obs: ObsBuf::F32(vec![0.0; 4]) }
    }

    /// Taking a batch's transitions together (one batch insert into the replay) leaves
    /// the learner exactly as taking them one by one: replay (with priorities, past a
    /// wrap of the ring), credit, counters; for n-step, PER and no replay alike.
    #[test]
    fn transitions_taken_together_leave_the_state_of_one_by_one() {
        let runs: [&[&str]; 4] = [
            &["--batch", "8", "--learning-starts", "20", "--buffer", "50", "--updates-per-step", "0.5"],
            &["--batch", "8", "--learning-starts", "20", "--buffer", "50", "--per", "--n-step", "3"],
            &["--batch", "8", "--buffer", "50", "--per", "--per-init", "actor"],
            &["--batch", "8", "--no-replay"],
        ];
        for args in runs {
            let ts: Vec<OwnedTransition> = (0..130u32)
                .map(|s| {
                    let mut t = transition(s % 40, s % 40 == 39);
                    (t.meta.priority, t.meta.episode) = ((s % 7) as f32 * 0.5, u64::from(s / 40));
                    t
                })
                .collect();
            let mut one = DqnLearner::new(&cfg(args), 1, net(), 0);
            let mut all = DqnLearner::new(&cfg(args), 1, net(), 0);
            for chunk in ts.chunks(32) {
                chunk.iter().for_each(|t| assert!(one.observe(&t.view())));
                assert_eq!(all.observe_all(chunk.iter().map(OwnedTransition::view)), chunk.len() as u64);
                assert_eq!(one.state(true), all.state(true), "{args:?}");
                assert_eq!(one.pending_updates(), all.pending_updates(), "{args:?}");
            }
            assert!(matches!(one.state(true).replay, Some(Replay::Stacked(r)) if !r.is_empty()), "{args:?}");
        }
    }

    #[test]
    fn replay_ratio_is_exact() {
        let c = cfg(&["--batch", "8", "--learning-starts", "20", "--updates-per-step", "0.25"]);
        let mut l = DqnLearner::new(&c, 1, net(), 0);
        let mut total = 0;
        for s in 0..220 {
            l.observe(&transition(s, false).view());
            total += l.train_pending().0;
        }
        // Training starts at the 20th stored transition: 201 transitions earn 0.25 each.
        assert_eq!(total, (201.0f64 * 0.25).floor() as u64);
        assert_eq!(l.updates(), total);
    }

    #[test]
    fn target_follows_its_rule() {
        let c = cfg(&["--batch", "4", "--learning-starts", "4", "--target-update-steps", "3"]);
        let mut l = DqnLearner::new(&c, 1, net(), 0);
        for s in 0..5 {
            l.observe(&transition(s, false).view());
            l.train_pending();
        }
        // 2 updates so far: target still the initial network.
        assert_eq!(l.updates(), 2);
        assert_ne!(l.target().params(), l.online().params());
        l.observe(&transition(5, false).view());
        l.train_pending();
        assert_eq!(l.target().params(), l.online().params());

        let c = cfg(&["--batch", "4", "--learning-starts", "4", "--target-update-episodes", "2"]);
        let mut l = DqnLearner::new(&c, 1, net(), 0);
        let initial = l.target().params().to_vec();
        for s in 0..6 {
            l.observe(&transition(s, s == 5).view());
            l.train_pending();
        }
        assert_eq!(l.episodes(), 1);
        assert_eq!(l.target().params(), &initial[..]);
        for s in 0..3 {
            l.observe(&transition(s, s == 2).view());
            if s == 2 {
                // The second episode end copies the online network, before the next update.
                assert_eq!(l.episodes(), 2);
                assert_eq!(l.target().params(), l.online().params());
            }
            l.train_pending();
        }
        assert_ne!(l.target().params(), l.online().params());
    }

    /// A learner restored from a saved state goes on exactly as the original does:
    /// same sampled batches, same updates, same target refreshes.
    #[test]
    fn restored_state_continues_identically() {
        let c = cfg(&["--batch", "8", "--learning-starts", "8", "--target-update-steps", "7", "--optimizer", "adam"]);
        let mut a = DqnLearner::new(&c, 1, net(), 5);
        for s in 0..40 {
            a.observe(&chained(s, 13).view());
            a.train_pending();
        }
        for replay in [true, false] {
            let mut a = DqnLearner::new(&c, 1, net(), 5);
            for s in 0..40 {
                a.observe(&chained(s, 13).view());
                a.train_pending();
            }
            // Another seed and fresh weights: everything must come from the state.
            let mut b = DqnLearner::new(&c, 1, Mlp::new(net().layout().clone(), &mut StdRng::seed_from_u64(9)), 77);
            b.restore(a.state(replay)).unwrap();
            assert_eq!((b.updates(), b.transitions(), b.episodes()), (a.updates(), a.transitions(), a.episodes()));
            if !replay {
                // Without the buffer, the restored learner refills before it trains again.
                assert!(!b.ready());
                continue;
            }
            // The learner's stream positions are not saved: a resumed run's actors start
            // fresh episodes (their processes rejoin), as here.
            for s in 52..92 {
                a.observe(&chained(s, 13).view());
                b.observe(&chained(s, 13).view());
                assert_eq!(a.train_pending().0, b.train_pending().0);
            }
            assert_eq!(a.online().params(), b.online().params());
            assert_eq!(a.target().params(), b.target().params());
            assert_eq!(a.optimizer(), b.optimizer());
        }
        // A state of another network is refused.
        let other = Mlp::new(Layout::new(4, &[8], 2).unwrap(), &mut StdRng::seed_from_u64(0));
        let mut wrong = DqnLearner::new(&c, 1, other, 0);
        let e = wrong.restore(a.state(true)).unwrap_err().to_string();
        assert!(e.contains("does not fit"), "{e}");
    }

    #[test]
    fn no_replay_uses_each_transition_once() {
        let c = cfg(&["--batch", "5", "--no-replay"]);
        let mut l = DqnLearner::new(&c, 1, net(), 0);
        for s in 0..23 {
            l.observe(&transition(s, false).view());
            l.train_pending();
        }
        assert_eq!(l.updates(), 4);
    }

    /// The multi-process learner takes a whole received batch (up to 64 transitions)
    /// in before it trains: without replay none of them may be overwritten untrained.
    /// Each update's minibatch is exactly the next 20 transitions, in order.
    #[test]
    fn no_replay_trains_on_every_transition_of_a_large_intake() {
        let c = cfg(&["--batch", "20", "--no-replay"]);
        let mut l = DqnLearner::new(&c, 1, net(), 0);
        let mut trained_rewards = Vec::new();
        for s in 0..64u32 {
            let mut t = transition(s, false);
            t.reward = s as f32;
            if l.ready() {
                // This observe trains on the full batch before storing `t`.
                let before = l.updates();
                l.observe(&t.view());
                assert_eq!(l.updates(), before + 1);
                trained_rewards.extend(l.batch.rewards.iter().copied());
            } else {
                l.observe(&t.view());
            }
        }
        let (n, _) = l.train_pending();
        trained_rewards.extend(l.batch.rewards.iter().copied().take(20 * n as usize));
        // 64 transitions: 3 full batches trained on (0..60), 4 waiting for the next.
        assert_eq!(l.updates(), 3);
        assert_eq!(trained_rewards, (0..60).map(|s| s as f32).collect::<Vec<_>>());
        assert_eq!(l.replay().len(), 4);
    }

    /// The matched control makes as many updates as a replay run fed the same
    /// transitions, each on the newest `batch` transitions in order, kept between
    /// updates.
    #[test]
    fn no_replay_matched_updates_as_often_as_replay_on_the_newest_batch() {
        let run = |args: &[&str]| {
            let mut l = DqnLearner::new(&cfg(args), 1, net(), 0);
            let mut last = Vec::new();
            for s in 0..40u32 {
                let mut t = chained(s, 9);
                t.reward = s as f32;
                l.observe(&t.view());
                if l.train_pending().0 > 0 {
                    last = l.batch.rewards.clone();
                }
            }
            (l.updates(), last, l.replay().len())
        };
        let (replay, _, _) = run(&["--batch", "5", "--buffer", "50", "--learning-starts", "5"]);
        let (matched, last, held) =
            run(&["--batch", "5", "--learning-starts", "5", "--no-replay", "--no-replay-matched"]);
        let (once, _, _) = run(&["--batch", "5", "--no-replay"]);
        assert_eq!(replay, 36, "one update per transition from the 5th on");
        assert_eq!(matched, replay);
        assert_eq!(once, 8, "40 transitions make 8 batches, each trained on once");
        assert_eq!(last, vec![35.0, 36.0, 37.0, 38.0, 39.0], "the newest batch, oldest first");
        assert_eq!(held, 5);
    }

    #[test]
    fn no_replay_matched_needs_no_replay_and_holds_what_learning_starts_waits_for() {
        #[derive(Parser, Debug)]
        struct Cli {
            #[command(flatten)]
            dqn: DqnConfig,
        }
        assert!(Cli::try_parse_from(["x", "--no-replay-matched"]).is_err(), "requires --no-replay");
        let e = cfg(&["--batch", "8", "--no-replay", "--no-replay-matched"]).validate().unwrap_err().to_string();
        assert!(e.contains("--learning-starts") && e.contains("at most --batch (8)"), "{e}");
        cfg(&["--batch", "8", "--learning-starts", "8", "--no-replay", "--no-replay-matched"]).validate().unwrap();
    }

    /// A one-state, terminal-only problem: Q(s, a) must converge to the reward.
    #[test]
    fn learns_terminal_rewards() {
        let c = cfg(&["--batch", "16", "--learning-starts", "16", "--loss", "mse", "--lr", "0.01"]);
        let mut l = DqnLearner::new(&c, 1, net(), 0);
        assert_eq!(c.loss, LossKind::Mse);
        for k in 0..600 {
            let mut t = transition(0, true);
            t.action = (k % 2) as u8;
            t.reward = if t.action == 1 { 2.0 } else { -1.0 };
            l.observe(&t.view());
            l.train_pending();
        }
        let q = l.online().forward(&[0.0; 4], 1, &mut shared::mlp::Workspace::default()).to_vec();
        assert!((q[0] + 1.0).abs() < 0.05 && (q[1] - 2.0).abs() < 0.05, "{q:?}");
    }

    /// A minibatch of `n` random samples of width `d`, a third of them terminal.
    fn random_batch(n: usize, d: usize, seed: u64) -> Batch {
        use rand::Rng;
        let mut rng = StdRng::seed_from_u64(seed);
        let mut b = Batch::default();
        for k in 0..n {
            b.obs.extend((0..d).map(|_| rng.random_range(-1.0f32..1.0)));
            b.next_obs.extend((0..d).map(|_| rng.random_range(-1.0f32..1.0)));
            b.actions.push(rng.random_range(0..2u8));
            b.rewards.push(rng.random_range(-1.0f32..2.0));
            b.discounts.push(if k % 3 == 0 { 0.0 } else { 0.9 });
        }
        b
    }

    /// A learner of `layout` whose target differs from its online network.
    fn learner_with(args: &[&str], layout: Layout, seed: u64) -> DqnLearner {
        let frames = layout.input() / 4;
        let mut l = DqnLearner::new(&cfg(args), frames, Mlp::new(layout.clone(), &mut StdRng::seed_from_u64(seed)), 0);
        l.target = Mlp::new(layout, &mut StdRng::seed_from_u64(seed + 100));
        l
    }

    /// `--learner-threads 2` computes the gradient 1 thread computes (summed in another
    /// order: equal within 1e-5 of its size), for DQN and DDQN, on the default network
    /// and the original study's.
    #[test]
    fn two_learner_threads_give_the_gradient_of_one() {
        let layouts = [Layout::new(4, &[64, 64], 2).unwrap(), Layout::new(16, &[200; 5], 2).unwrap()];
        for layout in layouts {
            for algo in ["dqn", "ddqn"] {
                let n = if layout.input() == 16 { 256 } else { 64 };
                let batch = random_batch(n, layout.input(), 3);
                let mut grads = Vec::new();
                for threads in ["1", "2"] {
                    let mut l = learner_with(&["--algo", algo, "--learner-threads", threads], layout.clone(), 1);
                    l.batch = batch.clone();
                    let (loss, _) = l.gradient();
                    // The shards' gradients, summed in shard order (as the optimizer step does).
                    let mut g = l.workers.shards[0].grad.clone();
                    for shard in &l.workers.shards[1..] {
                        g.iter_mut().zip(&shard.grad).for_each(|(a, b)| *a += b);
                    }
                    grads.push((loss, g));
                }
                let (l1, g1) = &grads[0];
                let (l2, g2) = &grads[1];
                assert!((l1 - l2).abs() <= 1e-5 * l1.abs(), "{layout} {algo}: loss {l1} vs {l2}");
                let norm = |g: &[f32]| g.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>().sqrt();
                let diff: Vec<f32> = g1.iter().zip(g2).map(|(a, b)| a - b).collect();
                assert!(norm(g1) > 0.0);
                assert!(norm(&diff) <= 1e-5 * norm(g1), "{layout} {algo}: |Δg| {} of |g| {}", norm(&diff), norm(g1));
                let scale = g1.iter().fold(0f32, |m, v| m.max(v.abs()));
                assert!(diff.iter().all(|d| d.abs() <= 1e-5 * scale), "{layout} {algo}: an element differs");
            }
        }
    }

    /// The pool changes where an update runs, not what it computes: with 3 threads,
    /// updates (forward, backward, gradient sum, clamp and optimizer step in slices)
    /// leave the parameters bit for bit where the same slices computed one after
    /// another leave them, for the original network (several optimizer slices) and a
    /// small one, with and without prioritized replay.
    #[test]
    fn the_pool_computes_what_one_thread_computes_slice_by_slice() {
        for (layout, per) in
            [(Layout::new(16, &[200; 5], 2).unwrap(), false), (Layout::new(4, &[64, 64], 2).unwrap(), true)]
        {
            let mut args =
                vec!["--learner-threads", "3", "--batch", "64", "--learning-starts", "64", "--optimizer", "adam"];
            if per {
                args.push("--per");
            }
            let fill = |l: &mut DqnLearner| {
                let d = layout.input();
                for k in 0..300u32 {
                    let mut t = transition(k % 50, k % 50 == 49);
                    if let ObsBuf::F32(o) = &mut t.obs {
                        o[1] = (k as f32 * 0.37).sin();
                    }
                    l.observe(&t.view());
                }
                assert!(l.ready() && d > 0);
            };
            let mut pooled = learner_with(&args, layout.clone(), 1);
            let mut serial = learner_with(&args, layout.clone(), 1);
            serial.workers.pool = None;
            assert!(pooled.workers.pool.is_some());
            fill(&mut pooled);
            fill(&mut serial);
            let before = pooled.online.params().to_vec();
            for _ in 0..5 {
                assert_eq!(pooled.update(), serial.update());
            }
            assert_eq!(pooled.online.params(), serial.online.params(), "{layout}");
            assert_ne!(pooled.online.params(), before.as_slice(), "{layout}: the updates moved the network");
        }
    }

    /// The spec of a `u8` image env of `[h, w, c]` bytes (CartPole's actions and range).
    fn image_spec([h, w, c]: [usize; 3], obs_high: f32, time_limit: u32) -> shared::env::EnvSpec {
        shared::env::EnvSpec {
            obs_dim: h * w * c,
            obs_shape: shared::obs::Shape::Image { h, w, c },
            obs_dtype: shared::obs::Dtype::U8,
            obs_high,
            time_limit,
            ..shared::cartpole::SPEC.clone()
        }
    }

    /// Frames stored once, stacks built when sampled, against a naive reference that
    /// keeps every episode whole: random episodes of three interleaved streams (ending
    /// in terminations and truncations, some one step long), through a ring that wraps
    /// many times, for k = 1 and 4 frames, 1- and 3-step returns, uniform and
    /// prioritized. Every sampled transition is the reference's: its state stack (the
    /// episode's first frame repeated before it, never a frame of another episode),
    /// its next state's stack where it bootstraps, its action, return and discount.
    #[test]
    fn image_replay_stacks_match_a_naive_reference_stacker() {
        use rand::Rng;
        const D: usize = 6;
        const LIMIT: u32 = 9;
        let spec = image_spec([1, 2, 3], 255.0, LIMIT);
        // A frame names its stream, episode and step; the rest is noise.
        let frame = |stream: usize, episode: u64, step: u32, rng: &mut StdRng| -> Vec<u8> {
            let mut f = vec![stream as u8, (episode % 256) as u8, step as u8, 0, 0, 0];
            rng.fill(&mut f[3..]);
            f
        };
        for (k, n, per) in [(1, 1, false), (4, 1, false), (4, 3, false), (4, 3, true), (1, 3, true)] {
            let mut args = vec!["--batch", "16", "--learning-starts", "16", "--buffer", "64", "--gamma", "0.5"];
            let n_text = n.to_string();
            args.extend(["--n-step", &n_text]);
            if per {
                args.push("--per");
            }
            let layout = Layout::new(D * k, &[8], 2).unwrap();
            let mut l = DqnLearner::new(&cfg(&args), k, Mlp::new(layout, &mut StdRng::seed_from_u64(1)), 3)
                .with_spec(&spec, k)
                .with_envs_per_actor(3);
            let mut rng = StdRng::seed_from_u64(k as u64 * 10 + n as u64);
            // The reference, by (stream, episode): every frame, every reward, and whether it ended.
            type Episode = (Vec<Vec<u8>>, Vec<f32>, bool);
            let mut episodes: std::collections::HashMap<(usize, u64), Episode> = Default::default();
            // Per stream: its episode, step, length, and whether the learner has its observation.
            let mut at: Vec<(u64, u32, u32, bool)> = Vec::new();
            for e in 0..3 {
                at.push((0, 0, rng.random_range(1..=LIMIT), false));
                let f0 = frame(e, 0, 0, &mut rng);
                episodes.insert((e, 0), (vec![f0], Vec::new(), false));
            }
            let mut checked = 0;
            for round in 0..400 {
                let e = rng.random_range(0..3usize);
                let (episode, step, len, announced) = at[e];
                let last = step + 1 == len;
                let truncated = last && len == LIMIT;
                let terminated = last && !truncated;
                let reward: f32 = rng.random_range(-1.0..1.0);
                let next = frame(e, episode, step + 1, &mut rng);
                let (frames, rewards, ended) = episodes.get_mut(&(e, episode)).unwrap();
                rewards.push(reward);
                frames.push(next.clone());
                *ended = last;
                let start = frames[0].clone();
                let meta = TransitionMeta {
                    actor: (e / 3) as u16,
                    env: (e % 3) as u8,
                    episode,
                    step,
                    reward,
                    action: (step % 2) as u8,
                    terminated: u8::from(terminated),
                    truncated: u8::from(truncated),
                    ..Default::default()
                };
                // What crosses: the start where the learner lacks it; after a
                // termination the next episode's first frame instead of the final one.
                let carried = if terminated { frame(e, episode + 1, 0, &mut rng) } else { next };
                let t = Transition { meta, start: (!announced).then_some(Obs::U8(&start)), obs: Obs::U8(&carried) };
                l.observe_from(7, [t]);
                if last {
                    let len = rng.random_range(1..=LIMIT);
                    let first = if terminated { carried.clone() } else { frame(e, episode + 1, 0, &mut rng) };
                    episodes.insert((e, episode + 1), (vec![first], Vec::new(), false));
                    at[e] = (episode + 1, 0, len, terminated);
                } else {
                    at[e] = (episode, step + 1, len, true);
                }
                if round % 20 != 19 || l.replay_fill().0 == 0 {
                    continue;
                }
                let mut batch = Batch::default();
                l.memory.sample_into(32, &mut rng, 0.5, &mut batch);
                let w = D * k;
                for i in 0..batch.len() {
                    let obs = &batch.obs[i * w..(i + 1) * w];
                    let newest = &obs[w - D..];
                    let id = |v: &[f32]| (v[0] * 255.0).round() as usize;
                    let (s, ep, st) = (id(newest), id(&newest[1..]) as u64, id(&newest[2..]) as u32);
                    let (frames, rewards, ended) =
                        episodes.iter().find(|((se, ee), _)| *se == s && ee % 256 == ep).map(|(_, v)| v).unwrap();
                    let stack = |top: usize| -> Vec<f32> {
                        (0..k)
                            .flat_map(|j| {
                                let f = (top + j + 1).saturating_sub(k);
                                frames[f].iter().map(|&b| f32::from(b) / 255.0).collect::<Vec<_>>()
                            })
                            .collect()
                    };
                    let st = st as usize;
                    assert_eq!(obs, &stack(st)[..], "k {k} n {n}: state of stream {s} episode {ep} step {st}");
                    // The n-step return of the reference, and where it bootstraps from.
                    let m = if *ended { n.min(rewards.len() - st) } else { n };
                    let ret = rewards[st..st + m].iter().rev().fold(0.0, |acc, r| r + 0.5 * acc);
                    let terminal = *ended && st + m == rewards.len() && rewards.len() < LIMIT as usize;
                    assert!((batch.rewards[i] - ret).abs() < 1e-5, "k {k} n {n}: return {} vs {ret}", batch.rewards[i]);
                    assert_eq!(batch.actions[i], (st % 2) as u8);
                    let discount = if terminal { 0.0 } else { 0.5f32.powi(m as i32) };
                    assert_eq!(batch.discounts[i], discount, "k {k} n {n}: discount");
                    if !terminal {
                        assert_eq!(&batch.next_obs[i * w..(i + 1) * w], &stack(st + m)[..], "k {k} n {n}: next state");
                    }
                    checked += 1;
                }
            }
            assert!(checked > 300, "k {k} n {n}: {checked} transitions checked");
            // 400 steps through a ring of 64 frames: it wrapped, and holds about its capacity.
            let (held, capacity) = l.replay_fill();
            assert!(capacity == 64 && held > 32 && held <= 64, "held {held}");
        }
    }

    /// An image run's state with its replay (`--checkpoint-replay`) holds the frames as
    /// the bytes they crossed as, each once: MinAtar-sized frames (10 × 10 × 4) in a ring
    /// of 256 serialize to about 256 frames' bytes, where the stacked `f32` states and
    /// next states would be eight times that at k = 2. A learner restored from it (after
    /// a bincode round trip, as a checkpoint takes it) samples, updates and refreshes its
    /// target exactly as the original does on the same new episodes.
    #[test]
    fn an_image_replay_is_saved_as_bytes_and_restored_to_continue_identically() {
        use rand::Rng;
        const D: usize = 400;
        const K: usize = 2;
        const CAPACITY: usize = 256;
        let spec = image_spec([10, 10, 4], 1.0, 50);
        let c = cfg(&["--batch", "8", "--learning-starts", "8", "--buffer", "256", "--target-update-steps", "7"]);
        let make = |seed: u64| {
            let layout = Layout::new(D * K, &[16], 2).unwrap();
            DqnLearner::new(&c, K, Mlp::new(layout, &mut StdRng::seed_from_u64(seed)), seed).with_spec(&spec, K)
        };
        // Episodes of 1 to 20 steps, each ending in a termination, whose first frame crosses
        // with the first step of the process (a start record) or with the termination
        // before it; the frames are MinAtar's 0/1 channels.
        let episodes = |l: &mut DqnLearner, incarnation: u64, first_episode: u64, steps: usize, seed: u64| {
            let mut rng = StdRng::seed_from_u64(seed);
            let mut frame = || -> Vec<u8> { (0..D).map(|_| u8::from(rng.random_bool(0.2))).collect() };
            let lengths = &mut StdRng::seed_from_u64(seed + 1);
            let (mut episode, mut step, mut len) = (first_episode, 0u32, lengths.random_range(1..=20u32));
            let mut start = Some(frame());
            for t in 0..steps {
                let terminated = step + 1 == len;
                let meta = TransitionMeta {
                    episode,
                    step,
                    reward: (t % 3) as f32,
                    action: (t % 2) as u8,
                    terminated: u8::from(terminated),
                    ..Default::default()
                };
                let obs = frame();
                let start_frame = start.take();
                l.observe_from(
                    incarnation,
                    [Transition { meta, start: start_frame.as_deref().map(Obs::U8), obs: Obs::U8(&obs) }],
                );
                l.train_pending();
                if terminated {
                    (episode, step, len) = (episode + 1, 0, lengths.random_range(1..=20));
                } else {
                    step += 1;
                }
            }
        };
        let mut a = make(1);
        episodes(&mut a, 1, 0, 600, 11);
        let (held, capacity) = a.replay_fill();
        assert!(capacity == CAPACITY && held > CAPACITY / 2, "held {held} of {capacity}");
        let replay = bincode::serialize(&a.memory.saved()).unwrap().len();
        assert!((CAPACITY * D..=CAPACITY * (D + 100)).contains(&replay), "{replay} bytes for {CAPACITY} frames of {D}");
        assert!(replay * 6 < CAPACITY * 2 * D * K * 4, "{replay} bytes: not stored once as bytes");
        let saved: LearnerState = bincode::deserialize(&bincode::serialize(&a.state(true)).unwrap()).unwrap();
        assert!(matches!(saved.replay, Some(Replay::Frames(_))));
        let mut b = make(9);
        b.restore(saved).unwrap();
        assert_eq!((b.updates(), b.transitions(), b.replay_fill()), (a.updates(), a.transitions(), a.replay_fill()));
        // The stream positions are not saved: the resumed run's actors rejoin as new
        // processes and start fresh episodes.
        episodes(&mut a, 2, 1_000, 200, 12);
        episodes(&mut b, 2, 1_000, 200, 12);
        assert!(a.updates() > 700, "{}", a.updates());
        assert_eq!(a.online().params(), b.online().params());
        assert_eq!(a.target().params(), b.target().params());
        assert_eq!(a.optimizer(), b.optimizer());
    }

    /// A linear network 4 → 2 whose Q-values are its biases, whatever the state.
    fn constant_q(online: [f32; 2], target: [f32; 2], args: &[&str]) -> DqnLearner {
        let layout = Layout::new(4, &[], 2).unwrap();
        let mut l = DqnLearner::new(&cfg(args), 1, Mlp::new(layout.clone(), &mut StdRng::seed_from_u64(0)), 0);
        let with_bias = |b: [f32; 2]| {
            let mut p = vec![0.0; layout.num_params()];
            p[8..].copy_from_slice(&b);
            p
        };
        l.online.load(&with_bias(online)).unwrap();
        l.target.load(&with_bias(target)).unwrap();
        l
    }

    /// Stores `t` alone and returns the sum-of-squares loss of the minibatch drawn
    /// from it: (Q(s, a) − y)², so the target y the update used is read back exactly.
    fn loss_of(l: &mut DqnLearner, t: &OwnedTransition) -> f32 {
        l.observe(&t.view());
        l.memory.sample_into(1, &mut StdRng::seed_from_u64(0), 1.0, &mut l.batch);
        l.gradient().0
    }

    /// `--algo ddqn-original` chooses the next action with its selector, not the online
    /// network: with a selector whose argmax is action 0 the bootstrap is the target's
    /// Q(s′, 0) = 5 where standard DDQN's is Q(s′, 1) = 2; the selector becomes a copy of
    /// the online network at every `--selector-refresh-episodes`-th episode end, and
    /// then bootstraps as DDQN does.
    #[test]
    fn the_original_ddqn_chooses_with_a_selector_refreshed_every_n_episodes() {
        let args =
            ["--loss", "sum-squares", "--gamma", "0.9", "--algo", "ddqn-original", "--selector-refresh-episodes", "2"];
        let end = |episode: u64| owned(TransitionMeta { episode, terminated: 1, reward: 1.0, ..Default::default() });
        let sq = |y: f32| (1.0 - y) * (1.0 - y);
        let mut l = constant_q([1.0, 3.0], [5.0, 2.0], &args);
        let picks_0 = constant_q([4.0, 1.0], [0.0, 0.0], &args).online;
        l.selector = Some(picks_0.clone());
        let step = owned(TransitionMeta { reward: 1.0, action: 0, ..Default::default() });
        assert_eq!(loss_of(&mut l, &step), sq(1.0 + 0.9 * 5.0));
        // One episode end: not yet refreshed; the second: a copy of the online network.
        l.observe(&end(0).view());
        assert_eq!(l.selector.as_ref().unwrap().params(), picks_0.params());
        l.observe(&end(1).view());
        assert_eq!(l.selector.as_ref().unwrap().params(), l.online.params());
        let mut fresh = constant_q([1.0, 3.0], [5.0, 2.0], &args);
        fresh.selector = Some(fresh.online.clone());
        assert_eq!(loss_of(&mut fresh, &step), sq(1.0 + 0.9 * 2.0));
        // Standard DDQN and DQN keep no selector.
        for algo in ["ddqn", "dqn"] {
            assert!(constant_q([1.0, 3.0], [5.0, 2.0], &["--algo", algo]).selector.is_none());
        }
    }

    /// The update's wiring on cases worked by hand. Online Q = [1, 3], target Q = [5, 2]
    /// in every state, so DQN's bootstrap is max target = 5 while Double DQN's is the
    /// target's value of the online argmax (action 1) = 2; Q(s, 0) = 1, r = 1, γ = 0.9.
    #[test]
    fn the_update_bootstraps_as_each_rule_says() {
        let sse = ["--loss", "sum-squares", "--gamma", "0.9"];
        let args = |extra: &[&'static str]| [&sse[..], extra].concat();
        let step = |truncated: bool, terminated: bool| {
            owned(TransitionMeta {
                step: 0,
                reward: 1.0,
                action: 0,
                truncated: u8::from(truncated),
                terminated: u8::from(terminated),
                ..Default::default()
            })
        };
        let sq = |y: f32| (1.0 - y) * (1.0 - y);
        let case = |extra: &[&'static str], t: OwnedTransition| {
            loss_of(&mut constant_q([1.0, 3.0], [5.0, 2.0], &args(extra)), &t)
        };
        // DQN: y = 1 + 0.9·5; DDQN: y = 1 + 0.9·Q_target(s', argmax Q_online(s')) = 1 + 0.9·2.
        assert_eq!(case(&["--algo", "dqn"], step(false, false)), sq(1.0 + 0.9 * 5.0));
        assert_eq!(case(&["--algo", "ddqn"], step(false, false)), sq(1.0 + 0.9 * 2.0));
        // Terminated: no bootstrap; truncated: bootstrap (the state goes on), unless
        // --truncation-as-terminal.
        assert_eq!(case(&["--algo", "dqn"], step(false, true)), sq(1.0));
        assert_eq!(case(&["--algo", "dqn"], step(true, false)), sq(1.0 + 0.9 * 5.0));
        assert_eq!(case(&["--algo", "ddqn"], step(true, false)), sq(1.0 + 0.9 * 2.0));
        assert_eq!(case(&["--algo", "dqn", "--truncation-as-terminal"], step(true, false)), sq(1.0));
        assert_eq!(case(&["--algo", "dqn"], step(true, true)), sq(1.0));
        // --no-target: bootstrap from the online network (max online = 3; DDQN's
        // online value of its own argmax is the same 3).
        assert_eq!(case(&["--algo", "dqn", "--no-target"], step(false, false)), sq(1.0 + 0.9 * 3.0));
        assert_eq!(case(&["--algo", "ddqn", "--no-target"], step(false, false)), sq(1.0 + 0.9 * 3.0));
        // The gradient flows only into Q(s, a) of the action taken: d loss / d b_0 =
        // 2(Q − y), d loss / d b_1 = 0 (DQN, y = 5.5).
        let mut l = constant_q([1.0, 3.0], [5.0, 2.0], &args(&["--algo", "dqn"]));
        loss_of(&mut l, &step(false, false));
        assert_eq!(&l.workers.shards[0].grad[8..], &[2.0 * (1.0 - 5.5), 0.0]);
    }

    /// The hand-written backward pass against finite differences of the whole loss
    /// (TD targets from a separate target network, so they are constants of the online
    /// parameters), for each loss, DQN and DDQN.
    #[test]
    fn the_gradient_of_the_whole_loss_matches_finite_differences() {
        let plain = Layout::new(8, &[12, 10], 2).unwrap();
        let dueling = plain.clone().with_dueling(true).unwrap();
        let cases = [
            ("sum-squares", &plain, false),
            ("mse", &plain, true),
            ("huber", &plain, false),
            ("huber", &dueling, true),
        ];
        for (loss, layout, weighted) in cases {
            for algo in ["dqn", "ddqn"] {
                let mut l = learner_with(&["--loss", loss, "--algo", algo, "--gamma", "0.9"], layout.clone(), 5);
                l.batch = random_batch(8, 8, 9);
                if weighted {
                    // Prioritized replay's importance weights.
                    l.batch.weights = (0..8).map(|k| 1.0 / (1.0 + k as f32)).collect();
                }
                l.gradient();
                let grad = l.workers.shards[0].grad.clone();
                let at = l.online.params().to_vec();
                let eps = 1e-3f32;
                let mut worst = 0f32;
                for i in 0..at.len() {
                    let mut eval = |v: f32| {
                        let mut p = at.clone();
                        p[i] = v;
                        l.online.load(&p).unwrap();
                        f64::from(l.gradient().0)
                    };
                    let fd = ((eval(at[i] + eps) - eval(at[i] - eps)) / (2.0 * f64::from(eps))) as f32;
                    worst = worst.max((fd - grad[i]).abs() / (1.0 + grad[i].abs()));
                }
                assert!(
                    worst < 2e-3,
                    "{loss} {layout} {algo} weighted {weighted}: finite differences differ by {worst}"
                );
            }
        }
    }

    /// `--n-step 3` through the learner: each stored transition sums three rewards
    /// and bootstraps with γ³, the episode's tail is cut at its termination, and the
    /// update's target is r + γ³·max Q_target(s_{t+3}) (DQN; online Q = [1, 3],
    /// target Q = [5, 2] everywhere).
    #[test]
    fn n_step_transitions_reach_the_replay_and_the_target() {
        let args = ["--loss", "sum-squares", "--gamma", "0.5", "--n-step", "3", "--algo", "dqn"];
        let mut l = constant_q([1.0, 3.0], [5.0, 2.0], &args);
        for s in 0..5 {
            let mut t = transition(s, s == 4);
            t.reward = (s + 1) as f32;
            t.action = 0;
            l.observe(&t.view());
            assert_eq!(l.replay().len(), [0, 0, 1, 2, 5][s as usize], "after step {s}");
        }
        let held: Vec<(f32, f32)> =
            (0..5).rev().map(|a| l.replay().get(a).map(|t| (t.reward, t.discount)).unwrap()).collect();
        let g = 0.5f32;
        assert_eq!(
            held,
            [
                (1.0 + g * 2.0 + g * g * 3.0, g * g * g),
                (2.0 + g * 3.0 + g * g * 4.0, g * g * g),
                (3.0 + g * 4.0 + g * g * 5.0, 0.0),
                (4.0 + g * 5.0, 0.0),
                (5.0, 0.0)
            ]
        );
        // The oldest transition alone in a batch: (Q(s, 0) − y)², y = its sum + γ³·5.
        let mut batch = Batch::default();
        let t = l.replay().get(4).unwrap();
        batch.obs.extend_from_slice(t.obs);
        batch.next_obs.extend_from_slice(t.next_obs);
        batch.actions.push(t.action);
        batch.rewards.push(t.reward);
        batch.discounts.push(t.discount);
        l.batch = batch;
        let y = held[0].0 + g * g * g * 5.0;
        assert_eq!(l.gradient().0, (1.0 - y) * (1.0 - y));
    }

    /// With `--per` an update draws by priority, weights the loss, and sets each drawn
    /// slot's priority to (|δ| + ε)^α from that update's TD errors; β anneals over the
    /// budget.
    #[test]
    fn prioritized_updates_set_priorities_from_td_errors() {
        let args = ["--batch", "8", "--learning-starts", "8", "--per", "--per-alpha", "0.5", "--per-eps", "0.01"];
        let mut l = DqnLearner::new(&cfg(&args), 1, net(), 0).with_beta_budget(100);
        assert!(l.replay().is_prioritized());
        assert!((l.beta() - 0.4).abs() < 1e-12);
        for s in 0..8 {
            l.observe(&transition(s, false).view());
        }
        // Every new transition took the initial largest priority, 1.
        assert!((0..8).all(|i| l.replay().priority(i) == Some(1.0)));
        assert!((l.beta() - (0.4 + 0.6 * 0.08)).abs() < 1e-12);
        l.update();
        assert_eq!(l.batch.weights.len(), 8);
        let deltas: Vec<f32> = l.workers.deltas().map(f32::abs).collect();
        for (&slot, d) in l.batch.slots.iter().zip(&deltas) {
            let p = (f64::from(*d) + 0.01).sqrt();
            assert!((l.replay().priority(slot).unwrap() - p).abs() < 1e-9, "slot {slot}");
        }
        // A resumed learner keeps the priorities.
        let mut b = DqnLearner::new(&cfg(&args), 1, net(), 1);
        b.restore(l.state(true)).unwrap();
        assert_eq!(b.state(true).replay, l.state(true).replay);
        // And one saved without --per is refused by one with it (and back).
        let uniform = DqnLearner::new(&cfg(&["--batch", "8", "--learning-starts", "8"]), 1, net(), 0);
        assert!(b.restore(uniform.state(true)).unwrap_err().to_string().contains("--per"));
    }

    /// `--per-init actor`: a new transition's priority is the one the actor sent.
    #[test]
    fn actor_priorities_seed_the_replay() {
        let args = ["--batch", "4", "--per", "--per-init", "actor", "--per-alpha", "1", "--per-eps", "0.5"];
        let mut l = DqnLearner::new(&cfg(&args), 1, net(), 0);
        for s in 0..3 {
            let mut t = transition(s, false);
            t.priority = s as f32 * 2.0;
            l.observe(&t.view());
        }
        assert_eq!((0..3).map(|i| l.replay().priority(i).unwrap()).collect::<Vec<_>>(), [0.5, 2.5, 4.5]);
    }
}
