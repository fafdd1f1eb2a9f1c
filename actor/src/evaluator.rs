//! The evaluator process (`actor --run-id ID --evaluate`): plays the learner's greedy
//! evaluations in the env it holds, so a learner that cannot step the env (an
//! `--env-spec` env, `--evaluator process`) still evaluates, stops at `--until-solved`
//! and writes evals.csv.
//!
//! It takes each request from `eval-requests` (the policy's parameters, the episode
//! count and the seed), plays [`crate::evaluate_view`] on a copy of those weights
//! (the same function the learner's own evaluator runs, so both give the same
//! returns for the same weights and seed), and answers on `eval-results`. It exits on
//! SIGINT/SIGTERM (in the middle of an evaluation too), once the learner has stopped
//! the run and gone quiet, or when the learner has been silent for [`LEARNER_SILENT`].

use std::time::{Duration, Instant};

use link::wire::MAX_EVAL_EPISODES;
use link::{EvalServer, Names};
use shared::mlp::MlpView;

use crate::remote::{check, ActorError, Expect, RemoteOptions};

/// After the learner said stop, how long without a heartbeat before the evaluator
/// exits: the learner's final evaluation comes after it drained its actors, within this.
pub const STOPPED_SILENT: Duration = Duration::from_secs(10);

/// Without a stop, how long without a heartbeat means the learner is gone.
pub const LEARNER_SILENT: Duration = Duration::from_secs(30);

/// How long the loop sleeps when nothing came (a request costs a shared-memory read).
const IDLE: Duration = Duration::from_millis(1);

/// What one evaluator process did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct EvalReport {
    /// Evaluations answered.
    pub evaluations: u64,
    /// Episodes played over them.
    pub episodes: u64,
    /// Requests refused (another layout, a bad episode count).
    pub refused: u64,
    /// Seconds from connecting to exiting.
    pub wall_s: f64,
    /// Seconds spent playing.
    pub busy_s: f64,
}

/// Serves the evaluations of run `run_id` until the run ends (see the module docs).
pub fn serve(run_id: &str, expect: &Expect, opts: &RemoteOptions) -> Result<EvalReport, ActorError> {
    let names = Names::new(run_id)?;
    let (mut server, cfg) = EvalServer::open(&names, opts.connect_timeout)?;
    let (layout, env) = check(&cfg, expect)?;
    let env = env.maker()?;
    let (frames, start) = (cfg.frames as usize, Instant::now());
    let mut report = EvalReport::default();
    let mut answered = None;
    let (mut beat, mut beat_at, mut stopped) = (u64::MAX, Instant::now(), false);
    while !server.termination_requested() {
        if let Some((req, params)) = server.request()? {
            if answered != Some((req.learner, req.id)) {
                answered = Some((req.learner, req.id));
                let fits =
                    req.fingerprint == layout.fingerprint() && (1..=MAX_EVAL_EPISODES as u32).contains(&req.episodes);
                match MlpView::new(&layout, &params).ok().filter(|_| fits) {
                    Some(policy) => {
                        let played = Instant::now();
                        // SIGTERM in the middle of an evaluation (the launcher winding down
                        // after the learner ended) ends it: no answer, and the loop exits.
                        let stop = || !server.termination_requested();
                        let Some(ev) = crate::evaluate_until(policy, &env, frames, req.episodes, req.seed, stop) else {
                            break;
                        };
                        server.answer(&req, &ev.returns)?;
                        report.evaluations += 1;
                        report.episodes += u64::from(req.episodes);
                        report.busy_s += played.elapsed().as_secs_f64();
                    }
                    None => {
                        report.refused += 1;
                        eprintln!(
                            "evaluator: refused request {} ({} floats, fingerprint {:016x}, {} episodes): expected {} floats of {layout}, 1 to {MAX_EVAL_EPISODES} episodes",
                            req.id,
                            params.len(),
                            req.fingerprint,
                            req.episodes,
                            layout.num_params()
                        );
                    }
                }
                continue;
            }
        }
        if let Some(c) = server.control()? {
            if c.heartbeat != beat {
                (beat, beat_at) = (c.heartbeat, Instant::now());
            }
            stopped |= c.stop == 1;
        }
        let silent = beat_at.elapsed();
        if stopped && silent > STOPPED_SILENT {
            break;
        }
        if silent > LEARNER_SILENT {
            return Err(ActorError::LearnerGone(silent));
        }
        std::thread::sleep(IDLE);
    }
    report.wall_s = start.elapsed().as_secs_f64();
    Ok(report)
}
