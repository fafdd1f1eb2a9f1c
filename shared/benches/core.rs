//! Micro-benchmarks of the shared pieces: one CartPole step and MLP forward passes.
//!
//! `cargo bench -p shared --bench core`

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use shared::cartpole::CartPole;
use shared::env::Env;
use shared::mlp::{Layout, Mlp, Workspace};

fn networks() -> [(&'static str, Layout); 2] {
    [
        ("original 16-5x200-2", Layout::new(16, &[200; 5], 2).unwrap()),
        ("small 4-2x64-2", Layout::new(4, &[64, 64], 2).unwrap()),
    ]
}

fn env_step(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(0);
    let mut env = CartPole::new();
    env.reset(&mut rng);
    let mut k = 0u32;
    c.bench_function("cartpole step", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            match env.step(k & 1) {
                Ok(s) if !(s.terminated || s.truncated) => black_box(s),
                _ => {
                    env.reset(&mut rng);
                    black_box(env.step(0).unwrap())
                }
            }
        })
    });
}

fn forward(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(1);
    for (name, layout) in networks() {
        let net = Mlp::new(layout.clone(), &mut rng);
        for batch in [1usize, 256] {
            let x: Vec<f32> = (0..batch * layout.input()).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut ws = Workspace::default();
            c.bench_function(&format!("forward {name} batch {batch}"), |b| {
                b.iter(|| black_box(net.forward(black_box(&x), batch, &mut ws)[0]))
            });
        }
    }
}

criterion_group!(benches, env_step, forward);
criterion_main!(benches);
