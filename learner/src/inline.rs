//! Inline training: one actor and the learner in one process, with the same
//! [`actor::Actor`] and [`DqnLearner`] code the multi-process system runs.
//!
//! Each env step: the actor takes the learner's newest weights if they changed (one
//! copy, microseconds inline, so the policy is never stale, as in the original
//! single-process code), acts, and pushes the transition into an in-memory queue;
//! the learner observes it and runs the updates the replay ratio has earned. The
//! actor sees only the `TransitionSink` / `WeightSource` interfaces, as in the actor
//! process. Greedy
//! evaluations run every `--eval-every` env steps and at the end. With a fixed
//! `--seed` two runs are identical episode by episode.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Instant;

use actor::memory::Latest;
use actor::{evaluate, Actor};
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;
use shared::config::{Algo, TrainConfig};
use shared::mlp::Mlp;
use shared::seeds::{seed_for, Stream};
use shared::transition::Transition;

use crate::checkpoint::RunProgress;
use crate::dqn::DqnLearner;
use crate::output::{write_json, CsvLog, EvalLog, METRICS_HEADER};
use crate::progress::{Progress, RecentReturns, Status};

/// Errors of an inline run.
#[derive(Debug, thiserror::Error)]
pub enum InlineError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] shared::config::ConfigError),
    /// A file of the run directory could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The environment refused a step (a bug if it happens).
    #[error("environment: {0}")]
    Env(#[from] shared::cartpole::StepError),
    /// Weights did not fit the actor's network (a bug if it happens).
    #[error("policy: {0}")]
    Policy(#[from] shared::mlp::MlpError),
}

impl From<std::convert::Infallible> for InlineError {
    fn from(never: std::convert::Infallible) -> Self {
        match never {}
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> InlineError + '_ {
    move |source| InlineError::Io { path: path.to_owned(), source }
}

/// What `summary.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// `inline` or `multiprocess`.
    pub mode: &'static str,
    /// `dqn` or `ddqn`.
    pub algo: Algo,
    /// Actor count (1 inline).
    pub actors: u32,
    /// Run seed.
    pub seed: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Env steps taken for training (evaluation steps not counted).
    pub env_steps: u64,
    /// Learner updates.
    pub updates: u64,
    /// Wall-clock seconds.
    pub wall_s: f64,
    /// Env steps per second.
    pub env_steps_per_s: f64,
    /// Updates per second.
    pub updates_per_s: f64,
    /// Transitions emitted by actors.
    pub transitions_sent: u64,
    /// Transitions taken in by the learner.
    pub transitions_received: u64,
    /// Transitions lost between them.
    pub transitions_dropped: u64,
    /// Mean learner updates between acting and training on a transition.
    pub mean_policy_lag: f64,
    /// Mean return of the last 20 episodes.
    pub mean_return_last_20: f64,
    /// Greedy mean return over `eval_episodes` at the end.
    pub eval_mean_return: f64,
    /// Best periodic greedy evaluation.
    pub best_eval_mean_return: Option<f64>,
    /// Seconds to the first evaluation reaching `solve_return`.
    pub solved_at_s: Option<f64>,
    /// Env steps at that evaluation.
    pub solved_at_env_steps: Option<u64>,
    /// Episodes at that evaluation.
    pub solved_at_episode: Option<u64>,
    /// Transition batches refused whole (a header that cannot be trusted: protocol,
    /// count, actor index against its slot, or seq / sent_total against the sender's
    /// earlier batches); booked nowhere. This learner process's part of the run.
    pub malformed_batches: u64,
    /// Transitions refused one by one in batches that were taken (action, non-finite
    /// numbers, flags, step or episode not following the sender's stream); counted in
    /// `transitions_dropped`. This learner process's part.
    pub malformed_transitions: u64,
    /// Transitions of batches that never arrived (a gap in a sender's `seq`: lost on a
    /// bridge link, or refused there); counted in `transitions_dropped`. This part.
    pub transitions_lost: u64,
    /// Transitions taken in whose frame stack could not be rebuilt (a step before them
    /// missing), so they were not stored. This part.
    pub skipped_transitions: u64,
    /// Why training stopped: `limit`, `solved` or `signal`.
    pub stop_reason: &'static str,
    /// Run id of a multi-process run.
    pub run_id: Option<String>,
    /// CPU seconds (user + system) the learner process used, all threads.
    pub cpu_s: f64,
    /// Weight versions published to actors (multi-process runs).
    pub weights_published: u64,
    /// Whether `checkpoint.bin` was written at the end (a failed write is reported, not fatal).
    pub checkpoint_written: bool,
    /// What crashes and restarts cost the run (all zero inline).
    #[serde(flatten)]
    pub faults: Faults,
}

/// Crashes, restarts and resumes of a multi-process run, over all its parts (kept in
/// each checkpoint, so a resumed run goes on counting).
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Faults {
    /// Actor processes that took over an index from an earlier one that had sent to
    /// the same learner process (a restart, as the learner saw it).
    pub actor_restarts: u64,
    /// Actor processes that ended without their final batch (killed, crashed): seen
    /// when a new process takes over their index, or at the end.
    pub actor_deaths: u64,
    /// Of `transitions_dropped`, those sent by actor processes that died before their
    /// final batch, beyond their refused and lost ones (dropped = malformed
    /// transitions + transitions lost + these).
    pub transitions_dropped_by_death: u64,
    /// Transitions a resumed learner refused because the actor had sent them before it
    /// saw that the learner was replaced (they belong to the killed learner's books;
    /// not counted as sent, received or dropped).
    pub stale_transitions: u64,
    /// Times the run was resumed from a checkpoint (`--resume`).
    pub learner_resumes: u64,
    /// Episodes a killed learner had logged after its last checkpoint, removed from
    /// metrics.csv on resume (the resumed run goes on from the checkpoint).
    pub episodes_rolled_back: u64,
}

/// The default run directory name: `runs/cartpole__<algo>__<seed>__<unix time>`.
pub fn default_out_dir(cfg: &TrainConfig) -> PathBuf {
    let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let algo = match cfg.dqn.algo {
        Algo::Dqn => "dqn",
        Algo::Ddqn => "ddqn",
    };
    PathBuf::from("runs").join(format!("cartpole__{algo}__{}__{t}", cfg.run.seed))
}

/// Runs inline training into `out` (created if missing) and returns the summary.
pub fn run_inline(cfg: &TrainConfig, out: &Path, show_progress: bool) -> Result<Summary, InlineError> {
    cfg.validate()?;
    let layout = cfg.network.layout()?;
    let schedule = cfg.exploration.schedule()?;
    let frames = cfg.network.frames;
    let seed = cfg.run.seed;
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let config_path = out.join("config.json");
    write_json(
        &config_path,
        &serde_json::json!({ "train": cfg, "layout": layout.sizes(), "epsilon": schedule, "mode": "inline" }),
    )
    .map_err(io_err(&config_path))?;
    let metrics_path = out.join("metrics.csv");
    let mut metrics = CsvLog::create(&metrics_path, METRICS_HEADER).map_err(io_err(&metrics_path))?;
    let evals_path = out.join("evals.csv");
    let mut evals = EvalLog::create(&evals_path, cfg.run.solve_return).map_err(io_err(&evals_path))?;

    let mut init_rng = StdRng::seed_from_u64(seed_for(seed, Stream::LearnerInit));
    let online = Mlp::new(layout, &mut init_rng);
    let mut actor = Actor::new(0, seed, frames, online.clone(), schedule);
    let mut learner = DqnLearner::new(&cfg.dqn, frames, online, seed_for(seed, Stream::ReplaySampling));

    let mut checkpoints = crate::checkpoint::Periodic::for_run(&cfg.run, out);
    let step_limit = cfg.run.env_step_limit();
    let mut progress = show_progress.then(|| Progress::new(step_limit));
    let start = Instant::now();
    let mut last20 = RecentReturns::default();
    let mut status = Status::default();
    let mut eval_index = 0u64;

    // The in-memory sink and source: a queue the learner drains after every step,
    // and the learner's current weights (so the policy is never stale).
    let mut queue: VecDeque<Transition> = VecDeque::with_capacity(1);
    loop {
        let mut latest = Latest { version: learner.updates(), params: learner.online().params() };
        let end = actor.act::<_, _, InlineError>(&mut queue, &mut latest)?;
        while let Some(t) = queue.pop_front() {
            learner.observe(&t);
        }
        learner.train_pending();
        let env_steps = actor.steps();
        let wall = start.elapsed().as_secs_f64();
        if let Some(e) = end {
            last20.push(f64::from(e.ret));
            metrics
                .row_fmt(format_args!(
                    "{wall:.3},0,{},{},{},{:.5},{},{}",
                    e.episode,
                    e.ret,
                    e.length,
                    e.epsilon,
                    e.policy_version,
                    learner.updates()
                ))
                .map_err(io_err(&metrics_path))?;
            status = Status {
                env_steps,
                episodes: learner.episodes(),
                mean_return_20: last20.mean(),
                updates: learner.updates(),
                epsilon: actor.epsilon(),
                last_eval: status.last_eval,
                policy_lag: None,
            };
            if let Some(p) = progress.as_mut() {
                p.update(&status);
            }
        }
        if cfg.run.eval_every > 0 && env_steps.is_multiple_of(cfg.run.eval_every) {
            let ev = evaluate(
                learner.online(),
                frames,
                cfg.run.eval_episodes,
                seed_for(seed, Stream::Evaluation(eval_index)),
            );
            eval_index += 1;
            let solved_now = evals
                .record(wall, env_steps, learner.updates(), learner.episodes(), &ev.returns)
                .map_err(io_err(&evals_path))?;
            status.last_eval = evals.last;
            if solved_now && cfg.run.until_solved {
                break;
            }
        }
        checkpoints.maybe_save(&learner, frames, || RunProgress { wall_s: wall, ..Default::default() });
        let done_episodes = cfg.run.episodes_done(learner.episodes(), env_steps);
        let done_steps = step_limit.is_some_and(|n| env_steps >= n);
        let done_time = cfg.run.max_seconds.is_some_and(|s| wall >= s);
        if done_episodes || done_steps || done_time {
            break;
        }
    }

    let wall_s = start.elapsed().as_secs_f64();
    metrics.flush().map_err(io_err(&metrics_path))?;
    let final_eval = evaluate(learner.online(), frames, cfg.run.eval_episodes, seed_for(seed, Stream::FinalEvaluation));
    let env_steps = actor.steps();
    let summary = Summary {
        mode: "inline",
        algo: cfg.dqn.algo,
        actors: 1,
        seed,
        episodes: learner.episodes(),
        env_steps,
        updates: learner.updates(),
        wall_s,
        env_steps_per_s: env_steps as f64 / wall_s.max(1e-9),
        updates_per_s: learner.updates() as f64 / wall_s.max(1e-9),
        transitions_sent: env_steps,
        transitions_received: learner.transitions(),
        transitions_dropped: env_steps - learner.transitions(),
        mean_policy_lag: learner.mean_policy_lag(),
        mean_return_last_20: last20.mean(),
        eval_mean_return: final_eval.mean(),
        best_eval_mean_return: evals.best,
        solved_at_s: evals.solved.map(|s| s.0),
        solved_at_env_steps: evals.solved.map(|s| s.1),
        solved_at_episode: evals.solved.map(|s| s.2),
        malformed_batches: 0,
        malformed_transitions: 0,
        transitions_lost: 0,
        skipped_transitions: learner.skipped(),
        stop_reason: if evals.solved.is_some() && cfg.run.until_solved { "solved" } else { "limit" },
        run_id: None,
        cpu_s: shared::sys::process_cpu_seconds(),
        weights_published: 0,
        checkpoint_written: false,
        faults: Faults::default(),
    };
    let summary = Summary {
        checkpoint_written: checkpoints.write_final(
            &learner,
            learner.online().params(),
            frames,
            RunProgress { wall_s, ..Default::default() },
        ),
        ..summary
    };
    let summary_path = out.join("summary.json");
    write_json(&summary_path, &summary).map_err(io_err(&summary_path))?;
    if let Some(p) = progress.as_mut() {
        status.env_steps = env_steps;
        status.last_eval = Some(final_eval.mean());
        p.finish(&status);
    }
    Ok(summary)
}
