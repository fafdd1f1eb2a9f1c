//! One full learner update: sample 256 from replay, forward (online and target),
//! backward, gradient clamp, RMSprop step; for the original and the small network.
//! Also the replay buffer's insert and sample on their own, and the prioritized-replay
//! sum tree's sample + update at capacity 1 000 000.
//!
//! `cargo bench -p learner --bench train_step`

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use learner::dqn::DqnLearner;
use learner::replay::{Batch, ReplayBuffer, StackedRef};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use shared::config::{Algo, DqnConfig, LossKind, OptimizerKind};
use shared::mlp::{Layout, Mlp};
use shared::transition::Transition;

fn config(algo: Algo) -> DqnConfig {
    DqnConfig {
        algo,
        gamma: 0.99,
        buffer: 5000,
        batch: 256,
        learning_starts: 256,
        updates_per_step: 1.0,
        target_update_steps: None,
        target_update_episodes: Some(10),
        no_target: false,
        no_replay: false,
        truncation_as_terminal: false,
        loss: LossKind::SumSquares,
        grad_clamp: 1.0,
        optimizer: OptimizerKind::Rmsprop,
        lr: 0.01,
        learner_threads: 1,
    }
}

fn filled_learner(frames: usize, hidden: &[usize], algo: Algo, threads: usize) -> DqnLearner {
    let mut rng = StdRng::seed_from_u64(0);
    let layout = Layout::new(4 * frames, hidden, 2).unwrap();
    let net = Mlp::new(layout, &mut rng);
    // Huge learning_starts so observe() never trains: the bench calls update() itself.
    let mut cfg = config(algo);
    cfg.learning_starts = 5000;
    cfg.learner_threads = threads;
    let mut l = DqnLearner::new(&cfg, frames, net, 1);
    for k in 0..5000u32 {
        let s: [f32; 4] = std::array::from_fn(|_| rng.random_range(-0.1..0.1));
        let t = Transition {
            step: k % 200,
            state: s,
            next_state: s,
            reward: 1.0,
            action: (k % 2) as u8,
            terminated: u8::from(k % 200 == 199),
            ..Default::default()
        };
        l.observe(&t);
    }
    l
}

fn train_step(c: &mut Criterion) {
    for (name, frames, hidden) in [("original 16-5x200-2", 4, vec![200; 5]), ("small 4-2x64-2", 1, vec![64, 64])] {
        for algo in [Algo::Dqn, Algo::Ddqn] {
            for threads in [1, 2] {
                let mut l = filled_learner(frames, &hidden, algo, threads);
                let id = format!("train step {algo:?} {name} batch 256 threads {threads}");
                c.bench_function(&id, |b| b.iter(|| black_box(l.update())));
            }
        }
    }
}

fn replay(c: &mut Criterion) {
    let mut buf = ReplayBuffer::new(5000, 16);
    let obs = [0.5f32; 16];
    c.bench_function("replay insert (16 floats)", |b| {
        b.iter(|| {
            buf.push(StackedRef { obs: &obs, next_obs: &obs, action: 1, reward: 1.0, done: false });
        })
    });
    let mut rng = StdRng::seed_from_u64(2);
    let mut batch = Batch::default();
    c.bench_function("replay sample 256 (16 floats)", |b| b.iter(|| buf.sample_into(256, &mut rng, &mut batch)));
}

/// Prioritized replay's sum tree at capacity 1 000 000: a stratified batch of 256 and
/// the 256 priority updates after an update (issue 15's aim: ≤ 50 µs together).
fn sum_tree(c: &mut Criterion) {
    const N: usize = 1_000_000;
    let mut rng = StdRng::seed_from_u64(3);
    let mut tree = learner::sum_tree::SumTree::new(N);
    for i in 0..N {
        tree.set(i, rng.random_range(0.01..2.0));
    }
    let mut slots = Vec::with_capacity(256);
    let mut updates = Vec::with_capacity(256);
    c.bench_function("sum tree sample 256 + update 256 (capacity 1e6)", |b| {
        b.iter(|| {
            slots.clear();
            tree.sample_stratified(256, &mut rng, &mut slots);
            updates.clear();
            updates.extend(slots.iter().map(|&i| (i, rng.random_range(0.01..2.0))));
            tree.set_many(&updates);
            black_box(tree.total())
        })
    });
}

criterion_group!(benches, train_step, replay, sum_tree);
criterion_main!(benches);
