//! Greedy evaluations of the online network during training.
//!
//! Evaluation `k` of a run draws its initial states from seed stream
//! `Evaluation(k)`, whichever way it runs:
//!
//! - [`Evaluator::inline`]: at once, on the caller's thread. The in-process mode uses
//!   it, so a run is the same episode by episode for a given `--seed`.
//! - [`Evaluator::threaded`]: on a thread of its own, on a snapshot of the weights,
//!   so the multi-process learner never stalls training for it; one at a time.
//! - [`Evaluator::external`]: in an evaluator process that holds the env (`actor
//!   --evaluate`, `--evaluator process`): the learner sends the weights and the seed,
//!   the evaluator plays the same `actor::evaluate` and sends the returns back. While
//!   none is connected the learner trains on and says so once; the request waits for
//!   one (it is the requests service's history).

use std::time::{Duration, Instant};

use actor::evaluate;
use crossbeam::channel::{self, Receiver, Sender};
use link::wire::{EvalRequest, FINAL_EVAL, PROTOCOL_VERSION};
use link::EvalClient;
use shared::env::EnvMaker;
use shared::mlp::{Layout, Mlp};
use shared::seeds::{seed_for, Stream};

/// How long the final evaluation waits for an evaluator process's answer: a restarted
/// evaluator (the launcher's backoff is at most a few seconds) plays 20 episodes well
/// within it.
pub const FINAL_WAIT: Duration = Duration::from_secs(30);

/// How long the final evaluation waits for an evaluator process to connect when none
/// is (one being restarted connects within it).
pub const FINAL_CONNECT_WAIT: Duration = Duration::from_secs(5);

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

/// The evaluator process's end of the learner: what was asked, and the answers.
#[derive(Debug)]
struct External {
    client: EvalClient,
    fingerprint: u64,
    /// This learner process's random id: answers to another's are not ours.
    learner: u64,
    /// The evaluation asked for and not answered yet: (its number, env steps, weights).
    pending: Option<(u64, u64, Vec<f32>)>,
    /// Whether "no evaluator is connected" was said.
    said: bool,
}

impl External {
    fn ask(&mut self, id: u64, at: (u64, u64), seed: u64, episodes: u32, params: &[f32]) -> bool {
        let (env_steps, version) = at;
        let req = EvalRequest {
            protocol: PROTOCOL_VERSION,
            episodes,
            id,
            version,
            env_steps,
            seed,
            fingerprint: self.fingerprint,
            learner: self.learner,
        };
        if let Err(e) = self.client.request(&req, params) {
            eprintln!("learner: cannot ask the evaluator process: {e}");
            return false;
        }
        if self.client.evaluators() == 0 && !self.said {
            self.said = true;
            eprintln!(
                "learner: no evaluator process is connected; training goes on, and the evaluation at {env_steps} env \
                 steps is played when one connects (launch train starts one with --evaluator process)"
            );
        }
        true
    }

    /// The answer to evaluation `id`, if it came (answers to others are dropped).
    fn answer(&mut self, id: u64) -> Option<Vec<f32>> {
        while let Ok(Some(r)) = self.client.result() {
            if r.id != id || r.learner != self.learner {
                continue;
            }
            match r.returns() {
                Some(returns) => return Some(returns.to_vec()),
                None => eprintln!("learner: refused a malformed answer of the evaluator process (count {})", r.count),
            }
        }
        None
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
    External(Box<External>),
}

/// Greedy evaluations, one at a time.
#[derive(Debug)]
pub struct Evaluator {
    mode: Mode,
    /// The env evaluations play here (`None`: not in this process).
    env: Option<EnvMaker>,
    frames: usize,
    episodes: u32,
    seed: u64,
    busy: bool,
    /// Evaluations finished over the whole run (the next one's seed stream follows).
    done: u64,
}

impl Evaluator {
    fn with_mode(mode: Mode, env: Option<EnvMaker>, frames: usize, episodes: u32, seed: u64, done: u64) -> Self {
        Self { mode, env, frames, episodes, seed, busy: false, done }
    }

    /// Evaluations of `episodes` episodes of `env` by networks of `layout` over
    /// `frames` frames, run at once on `submit`; `done` were made before (a resumed run).
    pub fn inline(layout: Layout, env: EnvMaker, frames: usize, episodes: u32, seed: u64, done: u64) -> Self {
        let job = Job { layout, env: env.clone(), frames, episodes, seed };
        Self::with_mode(Mode::Inline { job, ready: None }, Some(env), frames, episodes, seed, done)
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
        let mode = Mode::Threaded { tx: Some(tx), rx, handle: Some(handle) };
        Self::with_mode(mode, Some(env), frames, episodes, seed, done)
    }

    /// The same, played by an evaluator process through `client`, for networks of
    /// layout fingerprint `fingerprint`, by learner process `learner`.
    pub fn external(client: EvalClient, fingerprint: u64, learner: u64, episodes: u32, seed: u64, done: u64) -> Self {
        let x = External { client, fingerprint, learner, pending: None, said: false };
        Self::with_mode(Mode::External(Box::new(x)), None, 0, episodes, seed, done)
    }

    /// The env evaluations play in this process, if they do.
    pub fn env(&self) -> Option<&EnvMaker> {
        self.env.as_ref()
    }

    /// Whether an evaluation is running (a new one is not taken then).
    pub fn busy(&self) -> bool {
        self.busy
    }

    /// Evaluations finished over the run.
    pub fn done(&self) -> u64 {
        self.done
    }

    /// Starts an evaluation of `params` (weights version `version`, the learner's update
    /// count) at `env_steps`, unless one is running.
    pub fn submit(&mut self, env_steps: u64, version: u64, params: &[f32]) {
        if self.busy {
            return;
        }
        let k = self.done;
        let seed = seed_for(self.seed, Stream::Evaluation(k));
        self.busy = match &mut self.mode {
            Mode::Inline { job, ready } => {
                *ready = job.run(k, env_steps, params.to_vec());
                ready.is_some()
            }
            Mode::Threaded { tx, .. } => tx.as_ref().is_some_and(|tx| tx.send((env_steps, params.to_vec())).is_ok()),
            Mode::External(x) => {
                let asked = x.ask(k, (env_steps, version), seed, self.episodes, params);
                x.pending = asked.then(|| (k, env_steps, params.to_vec()));
                asked
            }
        };
    }

    /// The finished evaluation, if there is one.
    pub fn poll(&mut self) -> Option<EvalResult> {
        let r = match &mut self.mode {
            Mode::Inline { ready, .. } => ready.take(),
            Mode::Threaded { rx, .. } => rx.try_recv().ok(),
            Mode::External(x) => {
                let id = x.pending.as_ref()?.0;
                let returns = x.answer(id)?;
                let (_, env_steps, params) = x.pending.take()?;
                Some(EvalResult { env_steps, params, returns })
            }
        }?;
        self.busy = false;
        self.done += 1;
        Some(r)
    }

    /// The returns of the final evaluation of `policy` (seed stream
    /// `FinalEvaluation`): played here, or by the evaluator process (waiting up to
    /// [`FINAL_WAIT`] for its answer); `None` where nothing can play it.
    pub fn final_returns(&mut self, policy: &Mlp, version: u64) -> Option<Vec<f32>> {
        let seed = seed_for(self.seed, Stream::FinalEvaluation);
        if let Some(env) = &self.env {
            return Some(evaluate(policy, env, self.frames, self.episodes, seed).returns);
        }
        let Mode::External(x) = &mut self.mode else { return None };
        if !x.ask(FINAL_EVAL, (0, version), seed, self.episodes, policy.params()) {
            return None;
        }
        let start = Instant::now();
        while start.elapsed() < FINAL_WAIT {
            if let Some(r) = x.answer(FINAL_EVAL) {
                return Some(r);
            }
            if x.client.evaluators() == 0 && start.elapsed() > FINAL_CONNECT_WAIT {
                eprintln!("learner: no evaluator process is connected: no final evaluation");
                return None;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        eprintln!("learner: no evaluator process answered the final evaluation within {FINAL_WAIT:?}");
        None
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
            a.submit(step, 1, net.params());
            b.submit(step, 1, net.params());
            assert!(a.busy() && b.busy());
            b.submit(step + 1, 1, net.params());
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
