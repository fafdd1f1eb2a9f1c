//! The training loop: rounds of phases over an [`Experience`] until a stop, then the
//! final evaluation, `summary.json` and the final checkpoint (see [`super`]).

use std::path::Path;
use std::time::{Duration, Instant};

use shared::config::TrainConfig;
use shared::mlp::Mlp;
use shared::sys::process_cpu_seconds;

use crate::checkpoint::Periodic;
use crate::dqn::DqnLearner;
use crate::output::{write_json, EvalLog, EvalStats};
use crate::progress::{Progress, Status};

use super::evaluator::Evaluator;
use super::experience::Experience;
use super::summary::{io_err, RunError, StopReason, Summary};
use crate::totals::RunProgress;

/// Longest the loop sleeps when a round did nothing. Actors wake it early when half
/// their credit window is used, so this bounds only how long a partly filled window waits.
const POLL_INTERVAL: Duration = Duration::from_millis(1);

/// How often the progress display is refreshed at most, besides at episode ends.
const SHOW_EVERY: Duration = Duration::from_millis(200);

/// How often the loop publishes the run's status (`learner top`).
const STATUS_EVERY: Duration = Duration::from_millis(250);

/// How often the loop writes its rates and training scalars to the event file.
const SCALARS_EVERY: Duration = Duration::from_secs(1);

/// What a run starts from: the learner (fresh, or restored from a checkpoint), the
/// evaluation log and evaluator, and where earlier parts of the run left it.
#[derive(Debug)]
pub struct Start {
    /// The learner.
    pub learner: DqnLearner,
    /// evals.csv.
    pub evals: EvalLog,
    /// Runs the periodic evaluations.
    pub evaluator: Evaluator,
    /// Earlier parts of the run (default for a fresh one).
    pub prior: RunProgress,
}

/// How the loop runs.
#[derive(Debug, Clone, Copy, Default)]
pub struct Options {
    /// Show a progress display on stderr.
    pub show_progress: bool,
    /// Benchmark mode: take transitions in, never train.
    pub collect_only: bool,
}

/// The loop's state between phases.
struct Loop<'a, E: Experience> {
    cfg: &'a TrainConfig,
    exp: &'a mut E,
    learner: DqnLearner,
    evals: EvalLog,
    evaluator: Evaluator,
    checkpoints: Periodic,
    prior: RunProgress,
    opts: Options,
    progress: Option<Progress>,
    status: Status,
    shown: (u64, Instant),
    start: Instant,
    next_eval: u64,
    last_published: u64,
    solving_policy: Option<Vec<f32>>,
    /// When the last periodic scalars were written, and the counts then: env steps
    /// (their TensorBoard step), updates, and each actor slot's env steps.
    scalars_at: (Instant, u64, u64, Vec<u64>),
    /// When the last status went out, the env steps and updates then, and the time
    /// spent on statuses so far.
    status_at: (Instant, u64, u64, Duration),
}

/// Trains from `start` on `exp`'s transitions, writing the run directory `out`
/// (its config.json is already there), and returns the summary.
pub fn train<E: Experience>(
    cfg: &TrainConfig,
    out: &Path,
    exp: &mut E,
    start: Start,
    opts: Options,
) -> Result<Summary, RunError> {
    let Start { learner, evals, evaluator, prior } = start;
    let scalars_at = (Instant::now(), learner.transitions(), learner.updates(), prior.actor_steps.clone());
    let next_eval = learner.transitions() + cfg.run.eval_every;
    let last_published = learner.updates();
    let mut run = Loop {
        cfg,
        exp,
        learner,
        evals,
        evaluator,
        checkpoints: Periodic::for_run(&cfg.run, out),
        prior,
        opts,
        progress: opts.show_progress.then(|| Progress::new(cfg.run.env_step_limit())),
        status: Status::default(),
        shown: (u64::MAX, Instant::now()),
        start: Instant::now(),
        next_eval,
        last_published,
        solving_policy: None,
        status_at: (Instant::now(), scalars_at.1, scalars_at.2, Duration::ZERO),
        scalars_at,
    };
    let stop = run.rounds()?;
    run.finish(out, stop)
}

impl<E: Experience> Loop<'_, E> {
    /// Wall-clock seconds of the run: earlier parts' and this one's.
    fn wall(&self) -> f64 {
        self.prior.wall_s + self.start.elapsed().as_secs_f64()
    }

    /// Rounds of phases until a stop.
    fn rounds(&mut self) -> Result<StopReason, RunError> {
        loop {
            let wall = self.wall();
            let got = self.exp.collect(&mut self.learner, wall, self.opts.collect_only)?;
            let n_updates = if self.opts.collect_only { 0 } else { self.learner.train_pending().0 };
            let published = self.publish()?;
            self.exp.tick(&self.learner, published, wall)?;
            if self.evaluate(wall)? && self.cfg.run.until_solved {
                return Ok(StopReason::Solved);
            }
            self.scalars(false);
            if self.status_at.0.elapsed() >= STATUS_EVERY {
                self.publish_status(false)?;
            }
            self.check_io()?;
            self.show();
            self.checkpoint(wall)?;
            if let Some(stop) = self.stop() {
                return Ok(stop);
            }
            if !got && n_updates == 0 {
                self.exp.idle(POLL_INTERVAL)?;
            }
        }
    }

    /// Publishes the online weights if `--publish-every` updates passed; returns whether it did.
    fn publish(&mut self) -> Result<bool, RunError> {
        let Some(every) = self.exp.publish_every() else { return Ok(false) };
        if self.learner.updates() < self.last_published + every {
            return Ok(false);
        }
        self.exp.publish(self.learner.updates(), self.learner.online().params())?;
        self.last_published = self.learner.updates();
        Ok(true)
    }

    /// Submits an evaluation when one is due and logs a finished one; returns whether
    /// it was the first to solve (its weights are kept: what `--until-solved` delivers).
    fn evaluate(&mut self, wall: f64) -> Result<bool, RunError> {
        let env_steps = self.exp.env_steps(&self.learner);
        let every = self.cfg.run.eval_every;
        if !self.opts.collect_only && every > 0 && env_steps >= self.next_eval && !self.evaluator.busy() {
            self.evaluator.submit(env_steps, self.learner.updates(), self.learner.online().params());
            self.next_eval = env_steps + every;
        }
        let Some(r) = self.evaluator.poll() else { return Ok(false) };
        let (updates, episodes) = (self.learner.updates(), self.learner.episodes());
        let stats = EvalStats::of(&r.returns);
        let solved_now = match self.evals.record(wall, r.env_steps, updates, episodes, &stats) {
            Ok(solved) => solved,
            Err(error) => return Err(RunError::Io { path: self.evals.path().to_owned(), error }),
        };
        self.status.last_eval = self.evals.last;
        self.exp.episodes().scalars(
            r.env_steps,
            &[
                ("eval/mean_return", stats.mean),
                ("eval/min_return", f64::from(stats.min)),
                ("eval/max_return", f64::from(stats.max)),
            ],
        );
        if solved_now {
            self.solving_policy = Some(r.params);
        }
        Ok(solved_now)
    }

    /// Every [`SCALARS_EVERY`] (and with `last`, at the end of the run), once the run
    /// took in env steps since the last time, at the env step now: over that stretch
    /// the episodes' mean length, ε and policy lag and the mean return of the last 20,
    /// the rates, replay fill, the updates' mean TD loss and |δ|, the mean policy lag
    /// of every transition so far, and each actor's env steps/s.
    fn scalars(&mut self, last: bool) {
        let (at, steps_then, updates_then, _) = &self.scalars_at;
        let seconds = at.elapsed().as_secs_f64();
        let steps = self.exp.env_steps(&self.learner);
        if (seconds < SCALARS_EVERY.as_secs_f64() && !last) || steps <= *steps_then {
            return;
        }
        let (steps_then, updates_then) = (*steps_then, *updates_then);
        let (len, capacity) = self.learner.replay_fill();
        let mut values: Vec<(String, f64)> = vec![
            ("rate/env_steps_per_s".into(), (steps - steps_then) as f64 / seconds),
            ("rate/updates_per_s".into(), (self.learner.updates() - updates_then) as f64 / seconds),
            ("replay/fill".into(), len as f64 / capacity.max(1) as f64),
        ];
        if let Some(e) = self.exp.episodes().take_stretch() {
            values.push(("episode/mean_return_20".into(), e.mean_return_20));
            values.push(("episode/length".into(), e.length));
            values.push(("episode/epsilon".into(), e.epsilon));
            values.push(("episode/policy_lag".into(), e.policy_lag));
        }
        if let Some(t) = self.learner.take_tally() {
            values.push(("train/td_loss".into(), t.loss));
            values.push(("train/mean_abs_td".into(), t.abs_td));
        }
        if self.exp.publish_every().is_some() {
            values.push(("policy/mean_lag".into(), self.learner.mean_policy_lag()));
        }
        let actors = self.exp.progress(&self.learner, &self.prior, false).actor_steps;
        for (i, &n) in actors.iter().enumerate() {
            let before = self.scalars_at.3.get(i).copied().unwrap_or(0);
            values.push((format!("actor/{i}/env_steps_per_s"), n.saturating_sub(before) as f64 / seconds));
        }
        let values: Vec<(&str, f64)> = values.iter().map(|(t, v)| (t.as_str(), *v)).collect();
        self.exp.episodes().scalars(steps, &values);
        self.scalars_at = (Instant::now(), steps, self.learner.updates(), actors);
    }

    /// Publishes the run's status for `learner top` (`finished`: the last one).
    fn publish_status(&mut self, finished: bool) -> Result<(), RunError> {
        let t0 = Instant::now();
        let (at, steps_then, updates_then, spent) = self.status_at;
        let seconds = at.elapsed().as_secs_f64().max(1e-9);
        let (steps, updates) = (self.exp.env_steps(&self.learner), self.learner.updates());
        let (replay_len, replay_capacity) = self.learner.replay_fill();
        let training_from = self.cfg.dqn.learning_starts.max(self.cfg.dqn.batch) as u64;
        let mut s = link::RunStatus {
            finished: u32::from(finished),
            wall_s: self.wall(),
            env_steps: steps,
            updates,
            episodes: self.learner.episodes(),
            env_steps_per_s: steps.saturating_sub(steps_then) as f64 / seconds,
            updates_per_s: updates.saturating_sub(updates_then) as f64 / seconds,
            replay_len: replay_len as u64,
            replay_capacity: replay_capacity as u64,
            updates_per_step: self.cfg.dqn.updates_per_step,
            ratio_kept: updates as f64 / steps.saturating_sub(training_from).max(1) as f64,
            mean_return_20: self.exp.mean_return_20(),
            policy_lag: self.learner.mean_policy_lag(),
            ..Default::default()
        };
        for (k, &(at, mean)) in self.evals.recent.iter().enumerate() {
            (s.eval_steps[k], s.eval_means[k]) = (at, mean);
            s.evals = k as u32 + 1;
        }
        for (k, r) in self.exp.episodes().recent_returns().enumerate() {
            s.recent_returns[k] = r;
            s.returns = k as u32 + 1;
        }
        self.exp.publish_status(&mut s)?;
        self.status_at = (Instant::now(), steps, updates, spent + t0.elapsed());
        Ok(())
    }

    /// Writes what metrics.csv has buffered to disk.
    fn flush_episodes(&mut self) -> Result<(), RunError> {
        let log = self.exp.episodes();
        log.flush().map_err(|error| RunError::Io { path: log.path().to_owned(), error })
    }

    /// Fails the run on the first write error of metrics.csv (or the stack record).
    fn check_io(&mut self) -> Result<(), RunError> {
        match self.exp.episodes().take_io_error() {
            Some((path, error)) => Err(RunError::Io { path, error }),
            None => Ok(()),
        }
    }

    /// Refreshes the progress display at episode ends, at most every [`SHOW_EVERY`] otherwise.
    fn show(&mut self) {
        let episodes = self.learner.episodes();
        if self.progress.is_none() || (episodes == self.shown.0 && self.shown.1.elapsed() < SHOW_EVERY) {
            return;
        }
        self.shown = (episodes, Instant::now());
        self.status = self.status_now();
        if let Some(p) = self.progress.as_mut() {
            p.update(&self.status);
        }
    }

    fn status_now(&self) -> Status {
        Status {
            env_steps: self.exp.env_steps(&self.learner),
            episodes: self.learner.episodes(),
            mean_return_20: self.exp.mean_return_20(),
            updates: self.learner.updates(),
            epsilon: self.exp.epsilon(),
            last_eval: self.status.last_eval,
            // Lag means something where actors act on published (so older) weights.
            policy_lag: self.exp.publish_every().map(|_| self.learner.mean_policy_lag()),
        }
    }

    /// Where the run stands now (what a checkpoint records).
    fn snapshot(&self, wall_s: f64, ended: bool) -> RunProgress {
        RunProgress {
            wall_s,
            evals_done: self.evaluator.done(),
            best_eval: self.evals.best,
            solved: self.evals.solved,
            ..self.exp.progress(&self.learner, &self.prior, ended)
        }
    }

    /// Writes a periodic checkpoint if one is due; every episode it counts is on disk
    /// before, so a resume from it finds metrics.csv complete up to there.
    fn checkpoint(&mut self, wall: f64) -> Result<(), RunError> {
        if self.checkpoints.due() {
            self.flush_episodes()?;
            let now = self.snapshot(wall, false);
            self.checkpoints.save(&self.learner, self.cfg.network.frames, now);
        }
        Ok(())
    }

    /// A stop, if one is due: a limit or a signal.
    fn stop(&self) -> Option<StopReason> {
        let r = &self.cfg.run;
        let env_steps = self.exp.env_steps(&self.learner);
        let done_episodes = r.episodes_done(self.learner.episodes(), env_steps);
        let done_steps = r.env_step_limit().is_some_and(|n| env_steps >= n);
        let done_time = r.max_seconds.is_some_and(|s| self.start.elapsed().as_secs_f64() >= s);
        if done_episodes || done_steps || done_time {
            Some(StopReason::Limit)
        } else if self.exp.stop_requested() {
            Some(StopReason::Signal)
        } else {
            None
        }
    }

    /// Stops and drains the actors, pays the updates their last transitions earned,
    /// runs the final evaluation and writes summary.json and the final checkpoint.
    fn finish(mut self, out: &Path, stop: StopReason) -> Result<Summary, RunError> {
        let part_wall = self.start.elapsed().as_secs_f64();
        // CPU over the same span as `part_wall` (not the final evaluation and writes).
        let train_cpu = process_cpu_seconds();
        let wall_s = self.prior.wall_s + part_wall;
        self.exp.finish(&mut self.learner, wall_s)?;
        if !self.opts.collect_only {
            // So the replay ratio holds exactly.
            self.learner.train_pending();
        }
        self.scalars(true);
        self.flush_episodes()?;
        self.check_io()?;
        let run = self.snapshot(wall_s, true);
        self.evaluator.shut_down();
        // The delivered policy: the online network, or under --until-solved the weights
        // that passed the solving evaluation (the learner may have trained on since).
        let online = self.learner.online();
        let policy = match self.solving_policy.take().filter(|_| stop == StopReason::Solved) {
            Some(p) => Mlp::from_params(online.layout().clone(), p).unwrap_or_else(|_| online.clone()),
            None => online.clone(),
        };
        let frames = self.cfg.network.frames;
        // Played here or by the evaluator process; none at all (nor in a collect-only
        // run, whose policy never trained): NaN (`null` in summary.json).
        let final_eval = match self.opts.collect_only {
            true => None,
            false => self.evaluator.final_returns(&policy, self.learner.updates()),
        };
        let final_eval = final_eval.map_or(f64::NAN, |r| actor::Evaluation { returns: r }.mean());
        self.publish_status(true)?;
        let mut summary = self.summary(&run, stop, wall_s, train_cpu, final_eval);
        summary.checkpoint_written = self.checkpoints.write_final(&self.learner, policy.params(), frames, run);
        let summary_path = out.join("summary.json");
        write_json(&summary_path, &summary).map_err(io_err(&summary_path))?;
        let status = Status { last_eval: Some(final_eval).filter(|e| e.is_finite()), ..self.status_now() };
        if let Some(p) = self.progress.as_mut() {
            p.finish(&status);
        }
        Ok(summary)
    }

    /// The summary of the run as `run` says it stands.
    fn summary(&self, run: &RunProgress, stop: StopReason, wall_s: f64, cpu_s: f64, eval: f64) -> Summary {
        let (l, part) = (&self.learner, self.exp.part());
        let env_steps = self.exp.env_steps(l);
        let per_s = |n: u64| n as f64 / wall_s.max(1e-9);
        Summary {
            mode: part.mode,
            env: self.cfg.spec().name.to_string(),
            solve_return: self.cfg.solve_return(),
            algo: self.cfg.dqn.algo,
            per: self.cfg.dqn.priority.per,
            n_step: self.cfg.dqn.n_step,
            dueling: self.cfg.network.dueling,
            actors: part.actors,
            seed: self.cfg.run.seed,
            episodes: l.episodes(),
            env_steps,
            updates: l.updates(),
            wall_s,
            env_steps_per_s: per_s(env_steps),
            updates_per_s: per_s(l.updates()),
            transitions_sent: run.transitions_sent,
            transitions_received: run.transitions_received,
            transitions_dropped: run.transitions_sent.saturating_sub(run.transitions_received),
            mean_policy_lag: l.mean_policy_lag(),
            mean_return_last_20: self.exp.mean_return_20(),
            eval_mean_return: eval,
            best_eval_mean_return: self.evals.best,
            solved_at_s: self.evals.solved.map(|s| s.0),
            solved_at_env_steps: self.evals.solved.map(|s| s.1),
            solved_at_episode: self.evals.solved.map(|s| s.2),
            malformed_batches: part.malformed_batches,
            malformed_transitions: part.malformed_transitions,
            transitions_lost: part.transitions_lost,
            skipped_transitions: l.skipped(),
            nstep_dropped: l.nstep_dropped(),
            stop_reason: stop,
            run_id: part.run_id,
            cpu_s,
            memory: shared::sys::memory(),
            learner_threads: self.cfg.dqn.learner_threads.count().unwrap_or(1),
            envs_per_actor: part.envs_per_actor.max(1),
            weights_published: run.weights_published,
            status_s: self.status_at.3.as_secs_f64(),
            checkpoint_written: false,
            faults: run.faults.clone(),
        }
    }
}
