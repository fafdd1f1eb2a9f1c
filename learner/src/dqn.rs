//! The DQN / Double DQN learner: replay buffer, online and target networks,
//! optimizer, and the replay-ratio bookkeeping that decides when to update.
//!
//! Reading order: [`DqnLearner::observe`] takes one actor transition (rebuilding its
//! frame stack and storing it), [`DqnLearner::train_pending`] runs the updates the
//! replay ratio has earned, and [`DqnLearner::update`] is one gradient step.

use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};
use shared::config::{Algo, DqnConfig, TargetUpdate};
use shared::mlp::{Layout, Mlp, Workspace};
use shared::optim::{clamp_gradients, Optimizer};
use shared::transition::Transition;

use crate::ingest::Ingest;
use crate::replay::{Batch, ReplayBuffer, StackedRef};
use crate::targets::{double_q_next_value, dqn_next_value, loss_and_grad, td_target};

/// What one update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// The TD loss of the batch.
    pub loss: f32,
    /// Mean Q(s, a) over the batch.
    pub mean_q: f32,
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
    pub replay: Option<ReplayBuffer>,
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
    opt: Optimizer,
    replay: ReplayBuffer,
    ingest: Ingest,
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
    /// One per learner thread; shard `k` computes the gradient of the `k`-th slice of the batch.
    shards: Vec<Shard>,
}

/// Per-thread scratch for one slice of the batch: workspaces and its gradient.
#[derive(Debug, Default)]
struct Shard {
    ws_q: Workspace,
    ws_next_target: Workspace,
    ws_next_online: Workspace,
    grad: Vec<f32>,
    d_out: Vec<f32>,
    delta: Vec<f32>,
    d_delta: Vec<f32>,
    loss: f32,
    q_sum: f32,
}

/// What every shard needs to know about the update, shared read-only.
#[derive(Clone, Copy)]
struct UpdateCtx<'a> {
    online: &'a Mlp,
    boot: &'a Mlp,
    algo: Algo,
    gamma: f32,
    loss: shared::config::LossKind,
    batch: &'a Batch,
}

impl Shard {
    /// Loss and gradient (into `self.grad`) of samples `range` of the batch.
    fn compute(&mut self, cx: UpdateCtx<'_>, range: std::ops::Range<usize>) {
        let b = cx.batch;
        let n_total = b.len();
        let d = cx.online.layout().input();
        let na = cx.online.layout().output();
        let n = range.len();
        let (lo, hi) = (range.start, range.end);
        let next_obs = &b.next_obs[lo * d..hi * d];
        let q_next = cx.boot.forward(next_obs, n, &mut self.ws_next_target);
        let q_next_online = match cx.algo {
            Algo::Ddqn => Some(cx.online.forward(next_obs, n, &mut self.ws_next_online)),
            Algo::Dqn => None,
        };
        let q = cx.online.forward(&b.obs[lo * d..hi * d], n, &mut self.ws_q);
        self.delta.clear();
        self.q_sum = 0.0;
        for (k, i) in range.clone().enumerate() {
            let next_t = &q_next[k * na..(k + 1) * na];
            let next_value = match q_next_online {
                Some(qo) => double_q_next_value(&qo[k * na..(k + 1) * na], next_t),
                None => dqn_next_value(next_t),
            };
            let y = td_target(b.rewards[i], cx.gamma, next_value, b.dones[i]);
            let qa = q[k * na + usize::from(b.actions[i])];
            self.q_sum += qa;
            self.delta.push(qa - y);
        }
        self.d_delta.resize(n, 0.0);
        self.loss = loss_and_grad(cx.loss, &self.delta, n_total, &mut self.d_delta);
        self.d_out.clear();
        self.d_out.resize(n * na, 0.0);
        for (k, i) in range.enumerate() {
            self.d_out[k * na + usize::from(b.actions[i])] = self.d_delta[k];
        }
        self.grad.resize(cx.online.params().len(), 0.0);
        cx.online.backward(&mut self.ws_q, &self.d_out, &mut self.grad);
    }
}

impl DqnLearner {
    /// A learner whose online network is `online`; the target starts as a copy.
    /// `seed` seeds replay sampling.
    pub fn new(cfg: &DqnConfig, frames: usize, online: Mlp, seed: u64) -> Self {
        let layout: &Layout = online.layout();
        let obs_dim = layout.input();
        let capacity = if cfg.no_replay { cfg.batch } else { cfg.buffer };
        let n = online.params().len();
        Self {
            target_rule: cfg.target_update(),
            cfg: cfg.clone(),
            target: online.clone(),
            opt: Optimizer::new(cfg.optimizer_spec(), n),
            replay: ReplayBuffer::new(capacity, obs_dim),
            ingest: Ingest::new(frames),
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
            shards: (0..cfg.learner_threads.max(1)).map(|_| Shard { grad: vec![0.0; n], ..Shard::default() }).collect(),
            online,
        }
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
            replay: replay.then(|| self.replay.clone()),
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
        if let Some(r) = &state.replay {
            r.check(layout.input()).map_err(|d| fail(&d))?;
            if r.capacity() != self.replay.capacity() {
                return Err(fail("the saved replay buffer has another capacity than --buffer"));
            }
        }
        self.online.load(&state.online).map_err(|e| fail(&e.to_string()))?;
        self.target.load(&state.target).map_err(|e| fail(&e.to_string()))?;
        self.opt = state.optimizer;
        self.rng = state.rng;
        self.updates = state.updates;
        self.transitions = state.transitions;
        self.episodes = state.episodes;
        (self.lag_sum, self.lag_count) = state.lag;
        match state.replay {
            Some(r) => {
                self.replay = r;
                self.credit = state.credit;
            }
            None => {
                self.replay.clear();
                self.credit = 0.0;
            }
        }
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

    /// Transitions skipped because their frame stack could not be rebuilt.
    pub fn skipped(&self) -> u64 {
        self.ingest.skipped()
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
        if self.cfg.no_replay {
            self.replay.len() == self.cfg.batch
        } else {
            self.replay.len() >= self.cfg.learning_starts.max(self.cfg.batch)
        }
    }

    /// Takes one transition: stacks and stores it, counts finished episodes (and
    /// refreshes the target on the episode rule), and earns replay-ratio credit.
    pub fn observe(&mut self, t: &Transition) {
        self.transitions += 1;
        self.lag_sum += self.updates.saturating_sub(t.policy_version) as f64;
        self.lag_count += 1;
        if self.ingest.stack(t, &mut self.obs, &mut self.next_obs) {
            let done = t.terminated != 0 || (self.cfg.truncation_as_terminal && t.truncated != 0);
            self.replay.push(StackedRef {
                obs: &self.obs,
                next_obs: &self.next_obs,
                action: t.action,
                reward: t.reward,
                done,
            });
            if self.ready() && !self.cfg.no_replay {
                self.credit += self.cfg.updates_per_step;
            }
        }
        if t.is_last() {
            self.episodes += 1;
            if let TargetUpdate::Episodes(n) = self.target_rule {
                if self.episodes.is_multiple_of(n) {
                    self.sync_target();
                }
            }
        }
    }

    /// Updates earned but not yet run.
    pub fn pending_updates(&self) -> u64 {
        if self.cfg.no_replay {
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
            if !self.cfg.no_replay {
                self.credit -= 1.0;
            }
            n += 1;
        }
        (n, last)
    }

    fn sync_target(&mut self) {
        // Both have the same layout by construction.
        self.target.params_mut().copy_from_slice(self.online.params());
    }

    /// One gradient step on a sampled batch (or, without replay, on the newest
    /// `batch` transitions, each used once).
    ///
    /// # Panics
    /// If called before [`DqnLearner::ready`].
    pub fn update(&mut self) -> UpdateStats {
        assert!(self.ready(), "update before the replay buffer holds enough transitions");
        if self.cfg.no_replay {
            self.replay.drain_into(&mut self.batch);
        } else {
            self.replay.sample_into(self.cfg.batch, &mut self.rng, &mut self.batch);
        }
        let n = self.batch.len();
        let boot = if self.target_rule == TargetUpdate::None { &self.online } else { &self.target };
        let cx = UpdateCtx {
            online: &self.online,
            boot,
            algo: self.cfg.algo,
            gamma: self.cfg.gamma,
            loss: self.cfg.loss,
            batch: &self.batch,
        };
        // Split the batch into one contiguous slice per thread; shard 0 runs here.
        // The gradients are summed in shard order, so a run is reproducible for a
        // given thread count.
        let parts = self.shards.len().min(n).max(1);
        let (first, rest) = self.shards.split_at_mut(1);
        let range = |k: usize| k * n / parts..(k + 1) * n / parts;
        if parts == 1 {
            first[0].compute(cx, 0..n);
        } else {
            std::thread::scope(|scope| {
                for (k, shard) in rest.iter_mut().enumerate().take(parts - 1) {
                    scope.spawn(move || shard.compute(cx, range(k + 1)));
                }
                first[0].compute(cx, range(0));
            });
        }
        let (first, rest) = self.shards.split_at_mut(1);
        let (mut loss, mut q_sum) = (first[0].loss, first[0].q_sum);
        for shard in rest.iter().take(parts - 1) {
            loss += shard.loss;
            q_sum += shard.q_sum;
            for (g, h) in first[0].grad.iter_mut().zip(&shard.grad) {
                *g += h;
            }
        }
        let grad = &mut self.shards[0].grad;
        if self.cfg.grad_clamp > 0.0 {
            clamp_gradients(grad, self.cfg.grad_clamp);
        }
        self.opt.step(self.online.params_mut(), grad);
        self.updates += 1;
        if let TargetUpdate::Updates(every) = self.target_rule {
            if self.updates.is_multiple_of(every) {
                self.sync_target();
            }
        }
        UpdateStats { loss, mean_q: q_sum / n as f32 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use rand::rngs::StdRng;
    use shared::config::LossKind;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        dqn: DqnConfig,
    }

    fn cfg(args: &[&str]) -> DqnConfig {
        let mut v = vec!["x"];
        v.extend_from_slice(args);
        Cli::parse_from(v).dqn
    }

    fn net() -> Mlp {
        Mlp::new(Layout::new(4, &[16], 2).unwrap(), &mut StdRng::seed_from_u64(0))
    }

    fn transition(step: u32, last: bool) -> Transition {
        let x = step as f32 * 0.01;
        Transition {
            step,
            state: [x, 0.0, 0.0, 0.0],
            next_state: [x + 0.01, 0.0, 0.0, 0.0],
            reward: 1.0,
            action: (step % 2) as u8,
            terminated: u8::from(last),
            ..Default::default()
        }
    }

    #[test]
    fn replay_ratio_is_exact() {
        let c = cfg(&["--batch", "8", "--learning-starts", "20", "--updates-per-step", "0.25"]);
        let mut l = DqnLearner::new(&c, 1, net(), 0);
        let mut total = 0;
        for s in 0..220 {
            l.observe(&transition(s, false));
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
            l.observe(&transition(s, false));
            l.train_pending();
        }
        // 2 updates so far: target still the initial network.
        assert_eq!(l.updates(), 2);
        assert_ne!(l.target().params(), l.online().params());
        l.observe(&transition(5, false));
        l.train_pending();
        assert_eq!(l.target().params(), l.online().params());

        let c = cfg(&["--batch", "4", "--learning-starts", "4", "--target-update-episodes", "2"]);
        let mut l = DqnLearner::new(&c, 1, net(), 0);
        let initial = l.target().params().to_vec();
        for s in 0..6 {
            l.observe(&transition(s, s == 5));
            l.train_pending();
        }
        assert_eq!(l.episodes(), 1);
        assert_eq!(l.target().params(), &initial[..]);
        for s in 0..3 {
            l.observe(&transition(s, s == 2));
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
            a.observe(&transition(s, s % 13 == 12));
            a.train_pending();
        }
        for replay in [true, false] {
            let mut a = DqnLearner::new(&c, 1, net(), 5);
            for s in 0..40 {
                a.observe(&transition(s, s % 13 == 12));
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
            for s in 40..80 {
                a.observe(&transition(s, s % 13 == 12));
                b.observe(&transition(s, s % 13 == 12));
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
            l.observe(&transition(s, false));
            l.train_pending();
        }
        assert_eq!(l.updates(), 4);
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
            l.observe(&t);
            l.train_pending();
        }
        let q = l.online().forward(&[0.0; 4], 1, &mut Workspace::default()).to_vec();
        assert!((q[0] + 1.0).abs() < 0.05 && (q[1] - 2.0).abs() < 0.05, "{q:?}");
    }
}
