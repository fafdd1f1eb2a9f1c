//! Greedy evaluations of the online network during training.
//!
//! Evaluation `k` of a run draws its initial states from seed stream
//! `Evaluation(k)`, whichever way it runs:
//!
//! - [`Evaluator::inline`]: at once, on the caller's thread. The in-process mode uses
//!   it, so a run is the same episode by episode for a given `--seed`.
//! - [`Evaluator::threaded`]: on a thread of its own, on a snapshot of the weights,
//!   so the multi-process learner never stalls training for it; one at a time.

use actor::evaluate;
use crossbeam::channel::{self, Receiver, Sender};
use shared::env::EnvMaker;
use shared::mlp::{Layout, Mlp};
use shared::seeds::{seed_for, Stream};

/// A finished evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalResult {
    /// Env steps when it was submitted.
    pub env_steps: u64,
    /// The weights evaluated.
    pub params: Vec<f32>,
    /// One return per episode.
    pub returns: Vec<f32>,
}

/// What evaluates, and how.
#[derive(Debug)]
struct Job {
    layout: Layout,
    env: EnvMaker,
    frames: usize,
    episodes: u32,
    seed: u64,
}

impl Job {
    fn run(&self, k: u64, env_steps: u64, params: Vec<f32>) -> Option<EvalResult> {
        let net = Mlp::from_params(self.layout.clone(), params).ok()?;
        let ev = evaluate(&net, &self.env, self.frames, self.episodes, seed_for(self.seed, Stream::Evaluation(k)));
        Some(EvalResult { env_steps, params: net.params().to_vec(), returns: ev.returns })
    }
}

#[derive(Debug)]
enum Mode {
    Inline {
        job: Job,
        ready: Option<EvalResult>,
    },
    Threaded {
        tx: Option<Sender<(u64, Vec<f32>)>>,
        rx: Receiver<EvalResult>,
        handle: Option<std::thread::JoinHandle<()>>,
    },
    /// This process cannot step the run's env (`--env-spec` without the env's maker).
    Off,
}

/// Greedy evaluations, one at a time.
#[derive(Debug)]
pub struct Evaluator {
    mode: Mode,
    /// The env evaluations play (`None`: no evaluations here).
    env: Option<EnvMaker>,
    busy: bool,
    /// Evaluations finished over the whole run (the next one's seed stream follows).
    done: u64,
}

impl Evaluator {
    /// Evaluations of `episodes` episodes of `env` by networks of `layout` over
    /// `frames` frames, run at once on `submit`; `done` were made before (a resumed run).
    pub fn inline(layout: Layout, env: EnvMaker, frames: usize, episodes: u32, seed: u64, done: u64) -> Self {
        let job = Job { layout, env: env.clone(), frames, episodes, seed };
        Self { mode: Mode::Inline { job, ready: None }, env: Some(env), busy: false, done }
    }

    /// No evaluations: this process cannot step the run's env. `submit` does nothing
    /// and nothing is ever ready.
    pub fn off(done: u64) -> Self {
        Self { mode: Mode::Off, env: None, busy: false, done }
    }

    /// The env evaluations play, if this process can step it.
    pub fn env(&self) -> Option<&EnvMaker> {
        self.env.as_ref()
    }

    /// The same, run on a thread of their own.
    pub fn threaded(layout: Layout, env: EnvMaker, frames: usize, episodes: u32, seed: u64, done: u64) -> Self {
        let job = Job { layout, env: env.clone(), frames, episodes, seed };
        let (tx, job_rx) = channel::bounded::<(u64, Vec<f32>)>(1);
        let (res_tx, rx) = channel::bounded::<EvalResult>(1);
        let handle = std::thread::spawn(move || {
            let mut k = done;
            while let Ok((steps, params)) = job_rx.recv() {
                let Some(r) = job.run(k, steps, params) else { break };
                k += 1;
                if res_tx.send(r).is_err() {
                    break;
                }
            }
        });
        Self { mode: Mode::Threaded { tx: Some(tx), rx, handle: Some(handle) }, env: Some(env), busy: false, done }
    }

    /// Whether an evaluation is running (a new one is not taken then).
    pub fn busy(&self) -> bool {
        self.busy
    }

    /// Evaluations finished over the run.
    pub fn done(&self) -> u64 {
        self.done
    }

    /// Starts an evaluation of `params` at `env_steps`, unless one is running.
    pub fn submit(&mut self, env_steps: u64, params: &[f32]) {
        if self.busy {
            return;
        }
        let k = self.done;
        self.busy = match &mut self.mode {
            Mode::Inline { job, ready } => {
                *ready = job.run(k, env_steps, params.to_vec());
                ready.is_some()
            }
            Mode::Threaded { tx, .. } => tx.as_ref().is_some_and(|tx| tx.send((env_steps, params.to_vec())).is_ok()),
            Mode::Off => false,
        };
    }

    /// The finished evaluation, if there is one.
    pub fn poll(&mut self) -> Option<EvalResult> {
        let r = match &mut self.mode {
            Mode::Inline { ready, .. } => ready.take(),
            Mode::Threaded { rx, .. } => rx.try_recv().ok(),
            Mode::Off => None,
        }?;
        self.busy = false;
        self.done += 1;
        Some(r)
    }
}

impl Evaluator {
    /// Ends the evaluation thread (after the one it runs, whose result is dropped).
    pub fn shut_down(&mut self) {
        if let Mode::Threaded { tx, handle, .. } = &mut self.mode {
            *tx = None;
            if let Some(h) = handle.take() {
                let _ = h.join();
            }
        }
    }
}

impl Drop for Evaluator {
    fn drop(&mut self) {
        self.shut_down();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::SeedableRng;
    use shared::envs::EnvId;

    #[test]
    fn inline_and_threaded_evaluations_agree() {
        let layout = Layout::new(8, &[16], 2).unwrap();
        let net = Mlp::new(layout.clone(), &mut StdRng::seed_from_u64(3));
        let mut a = Evaluator::inline(layout.clone(), EnvId::CartPole.maker(), 2, 3, 11, 0);
        let mut b = Evaluator::threaded(layout, EnvId::CartPole.maker(), 2, 3, 11, 0);
        for step in [100, 200] {
            a.submit(step, net.params());
            b.submit(step, net.params());
            assert!(a.busy() && b.busy());
            b.submit(step + 1, net.params());
            let ra = a.poll().unwrap();
            let rb = loop {
                if let Some(r) = b.poll() {
                    break r;
                }
                std::thread::yield_now();
            };
            assert_eq!(ra, rb);
            assert_eq!(ra.env_steps, step);
        }
        assert_eq!((a.done(), b.done()), (2, 2));
        assert!(a.poll().is_none());
    }
}
