//! One update's arithmetic, split over the learner's threads: each thread's slice of
//! the batch (its [`Shard`]: TD targets, loss and gradient), then the gradients summed
//! in shard order, clamped and applied by the optimizer in slices of the parameters.
//! [`Workers`] owns the shards and the thread pool; what an update does with the
//! replay buffer, the target network and the counters is [`super::DqnLearner::update`].
//!
//! The slices are contiguous and summed in a fixed order, so an update is bit for bit
//! the same for a given thread count whether the pool runs it or one thread does.

use shared::config::{Algo, LossKind};
use shared::mlp::{Mlp, Workspace};
use shared::optim::{clamp_gradients, OptSlice, Optimizer};

use super::targets::{double_q_next_value, dqn_next_value, loss_and_grad, td_target};
use crate::replay::Batch;

/// The fewest parameters one thread's slice of the gradient sum and optimizer step gets
/// (smaller slices cost more to hand out than to compute).
const MIN_PARAMS_PER_SLICE: usize = 16 * 1024;

/// Sums over updates: their losses and |TD errors|.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Tally {
    updates: u64,
    loss: f64,
    abs_td: f64,
    samples: u64,
}

impl Tally {
    pub(super) fn add(&mut self, loss: f32, abs_td: f64, samples: usize) {
        self.updates += 1;
        self.loss += f64::from(loss);
        self.abs_td += abs_td;
        self.samples += samples as u64;
    }

    pub(super) fn means(self) -> Option<super::TallyMeans> {
        (self.updates > 0).then(|| super::TallyMeans {
            loss: self.loss / self.updates as f64,
            abs_td: self.abs_td / self.samples.max(1) as f64,
        })
    }
}

/// Per-thread scratch for one slice of the batch: workspaces and its gradient.
#[derive(Debug, Default)]
pub(super) struct Shard {
    ws_q: Workspace,
    ws_next_target: Workspace,
    ws_next_online: Workspace,
    pub(super) grad: Vec<f32>,
    d_out: Vec<f32>,
    delta: Vec<f32>,
    d_delta: Vec<f32>,
    loss: f32,
    q_sum: f32,
}

/// What every shard needs to know about the update, shared read-only.
#[derive(Clone, Copy)]
pub(super) struct UpdateCtx<'a> {
    pub(super) online: &'a Mlp,
    /// The network that chooses the next action for Double DQN.
    pub(super) chooser: &'a Mlp,
    /// The network the bootstrap value is read from.
    pub(super) boot: &'a Mlp,
    pub(super) algo: Algo,
    pub(super) loss: LossKind,
    pub(super) batch: &'a Batch,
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
            Algo::Ddqn | Algo::DdqnOriginal => Some(cx.chooser.forward(next_obs, n, &mut self.ws_next_online)),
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
            let y = td_target(b.rewards[i], b.discounts[i], next_value);
            let qa = q[k * na + usize::from(b.actions[i])];
            self.q_sum += qa;
            self.delta.push(qa - y);
        }
        self.d_delta.resize(n, 0.0);
        let weights = b.weights.get(range.clone());
        self.loss = loss_and_grad(cx.loss, &self.delta, weights, n_total, &mut self.d_delta);
        self.d_out.clear();
        self.d_out.resize(n * na, 0.0);
        for (k, i) in range.enumerate() {
            self.d_out[k * na + usize::from(b.actions[i])] = self.d_delta[k];
        }
        self.grad.resize(cx.online.params().len(), 0.0);
        cx.online.backward(&mut self.ws_q, &self.d_out, &mut self.grad);
    }
}

/// The learner's threads and their shards (`--learner-threads N`: N shards, N − 1
/// pool threads started once).
#[derive(Debug)]
pub(super) struct Workers {
    /// One per learner thread; shard `k` computes the gradient of the `k`-th slice of the batch.
    pub(super) shards: Vec<Shard>,
    /// The learner's other threads; `None` with one thread.
    pub(super) pool: Option<rayon::ThreadPool>,
    /// Shards the last batch was split over.
    parts: usize,
}

impl Workers {
    /// `threads` shards for a network of `n_params` parameters.
    ///
    /// # Panics
    /// If the pool cannot start.
    pub(super) fn new(threads: usize, n_params: usize) -> Self {
        Self {
            shards: (0..threads.max(1)).map(|_| Shard { grad: vec![0.0; n_params], ..Shard::default() }).collect(),
            pool: (threads > 1).then(|| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads - 1)
                    .thread_name(|i| format!("learner-{}", i + 1))
                    .build()
                    .expect("start the learner's threads")
            }),
            parts: 1,
        }
    }

    /// The loss of the minibatch `cx.batch` and its gradient with respect to the online
    /// parameters, left in the shards' gradients; returns (loss, Σ Q(s, a)).
    pub(super) fn gradient(&mut self, cx: UpdateCtx<'_>) -> (f32, f32) {
        let n = cx.batch.len();
        // Split the batch into one contiguous slice per thread, at most one per
        // sample; shard 0 runs here. The gradients are summed in shard order, so a run
        // is reproducible for a given thread count.
        self.parts = self.shards.len().min(n).max(1);
        let parts = self.parts;
        let (first, rest) = self.shards.split_at_mut(1);
        let range = |k: usize| k * n / parts..(k + 1) * n / parts;
        match &self.pool {
            Some(pool) if parts > 1 => pool.in_place_scope(|scope| {
                for (k, shard) in rest.iter_mut().enumerate().take(parts - 1) {
                    scope.spawn(move |_| shard.compute(cx, range(k + 1)));
                }
                first[0].compute(cx, range(0));
            }),
            // One thread, or the same slices one after another (what the pool computes).
            _ => self.shards[..parts].iter_mut().enumerate().for_each(|(k, shard)| shard.compute(cx, range(k))),
        }
        let used = &self.shards[..parts];
        (used.iter().map(|s| s.loss).sum(), used.iter().map(|s| s.q_sum).sum())
    }

    /// The TD errors δ = Q(s, a) − y of the last batch, in sample order.
    pub(super) fn deltas(&self) -> impl Iterator<Item = f32> + '_ {
        self.shards[..self.parts].iter().flat_map(|s| s.delta.iter().copied())
    }

    /// Sums the shards' gradients (in shard order, into shard 0's), clamps them to
    /// `[-clamp, clamp]` (0: no clamp) and takes the optimizer step on `params`, split
    /// over the pool by slices of the parameters.
    pub(super) fn step_optimizer(&mut self, opt: &mut Optimizer, params: &mut [f32], clamp: f32) {
        let parts = self.parts;
        let (first, rest) = self.shards.split_at_mut(1);
        let others = &rest[..parts - 1];
        let n = first[0].grad.len();
        let threads = self.pool.as_ref().map_or(1, |p| p.current_num_threads() + 1);
        let chunk = n.div_ceil(threads).max(MIN_PARAMS_PER_SLICE).min(n.max(1));
        let slices = opt.slices(params, chunk);
        let work = |mut slice: OptSlice<'_>, g: &mut [f32]| {
            let r = slice.range();
            for shard in others {
                for (a, b) in g.iter_mut().zip(&shard.grad[r.clone()]) {
                    *a += b;
                }
            }
            if clamp > 0.0 {
                clamp_gradients(g, clamp);
            }
            slice.apply_own(g);
        };
        let mut jobs = slices.into_iter().zip(first[0].grad.chunks_mut(chunk));
        match &self.pool {
            Some(pool) if n > chunk => pool.in_place_scope(|scope| {
                let Some((s0, g0)) = jobs.next() else { return };
                for (slice, g) in jobs {
                    scope.spawn(move |_| work(slice, g));
                }
                work(s0, g0);
            }),
            _ => jobs.for_each(|(slice, g)| work(slice, g)),
        }
    }
}
