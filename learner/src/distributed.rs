//! The learner process of the multi-process system.
//!
//! Actors publish transition batches into shared memory; this loop takes them in
//! only as fast as the replay ratio allows (`--updates-per-step`), so the ratio is
//! exact whatever the actor count: when actors produce faster than the learner
//! trains, their credit runs out and they block (see `shared::transport`), nothing
//! is dropped. Every `--publish-every` updates the online weights go out as one
//! shared-memory sample. Greedy evaluations run on their own thread on a snapshot of
//! the weights, so they never stall training.
//!
//! Reading order: [`run_learner`] sets up ports, config and the evaluator, then loops
//! ingest → train → publish → control → evaluate → stop checks → wait.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use actor::evaluate;
use crossbeam::channel::{self, Receiver, Sender, TryRecvError};
use link::validate::Rules;
use link::wire::{schedule_kind, Control, WireConfig, MAX_ACTORS, MAX_LAYER_SIZES, PROTOCOL_VERSION};
use link::DistributedConfig;
use link::{random_run_id, Capacity, LearnerPorts, Names, TransportError};
use rand::rngs::StdRng;
use rand::SeedableRng;
use shared::config::{TrainConfig, APEX_ALPHA, APEX_BASE};
use shared::frames::StackRecord;
use shared::mlp::{Layout, Mlp};
use shared::schedule::EpsilonSchedule;
use shared::seeds::{seed_for, Stream};
use shared::sys::process_cpu_seconds;

use crate::checkpoint::{Checkpoint, RunProgress};
use crate::dqn::DqnLearner;
use crate::inline::{Faults, Summary};
use crate::intake::Intake;
use crate::output::{write_json, CsvLog, EvalLog, METRICS_HEADER};
use crate::progress::{Progress, Status};

/// Errors of a multi-process learner run.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] shared::config::ConfigError),
    /// Shared-memory transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A file of the run directory could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The checkpoint to resume from does not fit the run.
    #[error("cannot resume: {0}")]
    Resume(String),
    /// The layout does not fit the wire config.
    #[error("--hidden gives {0} layer sizes; at most {MAX_LAYER_SIZES} fit the wire config")]
    TooManyLayers(usize),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> LearnerError + '_ {
    move |source| LearnerError::Io { path: path.to_owned(), source }
}

/// The run id to use: the given one or a fresh random one.
pub fn run_id(dist: &DistributedConfig) -> String {
    dist.run_id.clone().unwrap_or_else(random_run_id)
}

/// The config actors receive.
pub fn wire_config(cfg: &TrainConfig, dist: &DistributedConfig, layout: &Layout) -> Result<WireConfig, LearnerError> {
    if layout.sizes().len() > MAX_LAYER_SIZES {
        return Err(LearnerError::TooManyLayers(layout.sizes().len()));
    }
    let mut sizes = [0u32; MAX_LAYER_SIZES];
    for (d, s) in sizes.iter_mut().zip(layout.sizes()) {
        *d = *s as u32;
    }
    let (kind, eps) = if cfg.exploration.epsilon_apex {
        (schedule_kind::APEX, [APEX_BASE, APEX_ALPHA, 0.0])
    } else {
        match cfg.exploration.schedule()? {
            EpsilonSchedule::Constant { epsilon } => (schedule_kind::CONSTANT, [epsilon, 0.0, 0.0]),
            EpsilonSchedule::Exponential { start, end, decay } => (schedule_kind::EXPONENTIAL, [start, end, decay]),
            EpsilonSchedule::Linear { start, end, duration } => (schedule_kind::LINEAR, [start, end, duration as f64]),
        }
    };
    Ok(WireConfig {
        protocol: PROTOCOL_VERSION,
        frames: cfg.network.frames as u32,
        num_sizes: layout.sizes().len() as u32,
        num_actors: dist.actors,
        sizes,
        fingerprint: layout.fingerprint(),
        seed: cfg.run.seed,
        schedule_kind: kind,
        send_batch: dist.send_batch,
        eps,
        window: dist.actor_window(),
    })
}

/// Most batch samples taken in per round of the loop before control is published again.
const MAX_BATCHES_PER_ROUND: usize = 256;

/// Longest the learner sleeps before looking at the transition queues again. Actors
/// wake it early when half their credit window is used, so this bounds only how long a
/// partly filled window waits.
const POLL_INTERVAL: Duration = Duration::from_millis(1);

/// Reports the actors of this run among processes found dead (the books count a death
/// when a new process replaces the dead one, or at the end).
fn report_dead(dead: &[link::DeadProcess], names: &Names) {
    for d in dead {
        if let Some(i) = d.actor_of(names) {
            eprintln!(
                "learner: actor {i} died (pid {}); its shared-memory resources were removed, training goes on",
                d.pid
            );
        }
    }
}

/// An evaluation's result: env steps at submission, the weights evaluated, the returns.
type EvalResult = (u64, Vec<f32>, Vec<f32>);

/// Greedy evaluations on their own thread.
struct Evaluator {
    tx: Option<Sender<(u64, Vec<f32>)>>,
    rx: Receiver<EvalResult>,
    busy: bool,
    /// Evaluations finished, over the whole run (the seed stream of the next follows).
    done: u64,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Evaluator {
    fn spawn(layout: Layout, frames: usize, episodes: u32, seed: u64, done: u64) -> Self {
        let (tx, job_rx) = channel::bounded::<(u64, Vec<f32>)>(1);
        let (res_tx, rx) = channel::bounded::<EvalResult>(1);
        let handle = std::thread::spawn(move || {
            let mut k = done;
            while let Ok((steps, params)) = job_rx.recv() {
                let Ok(net) = Mlp::from_params(layout.clone(), params) else { break };
                let ev = evaluate(&net, frames, episodes, seed_for(seed, Stream::Evaluation(k)));
                k += 1;
                if res_tx.send((steps, net.params().to_vec(), ev.returns)).is_err() {
                    break;
                }
            }
        });
        Self { tx: Some(tx), rx, busy: false, done, handle: Some(handle) }
    }

    fn submit(&mut self, env_steps: u64, params: &[f32]) {
        if let Some(tx) = &self.tx {
            if !self.busy && tx.send((env_steps, params.to_vec())).is_ok() {
                self.busy = true;
            }
        }
    }

    fn poll(&mut self) -> Option<EvalResult> {
        match self.rx.try_recv() {
            Ok(r) => {
                self.busy = false;
                self.done += 1;
                Some(r)
            }
            Err(TryRecvError::Empty | TryRecvError::Disconnected) => None,
        }
    }
}

impl Drop for Evaluator {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// The run's logs and where the run stands: fresh ones, or for a resumed run the
/// learner restored from the checkpoint and metrics.csv / evals.csv cut back to it.
fn open_logs(
    cfg: &TrainConfig,
    out: &Path,
    run_id: &str,
    layout: &Layout,
    learner: &mut DqnLearner,
    resume: Option<Checkpoint>,
) -> Result<(CsvLog, EvalLog, RunProgress), LearnerError> {
    let metrics_path = out.join("metrics.csv");
    let evals_path = out.join("evals.csv");
    Ok(match resume {
        None => (
            CsvLog::create(&metrics_path, METRICS_HEADER).map_err(io_err(&metrics_path))?,
            EvalLog::create(&evals_path, cfg.run.solve_return).map_err(io_err(&evals_path))?,
            RunProgress::default(),
        ),
        Some(ck) => {
            if ck.fingerprint != layout.fingerprint() {
                return Err(LearnerError::Resume(format!(
                    "the checkpoint's network is {:?}, the run's config gives {layout}",
                    ck.sizes
                )));
            }
            let episodes = ck.learner.episodes;
            let env_steps = ck.learner.transitions;
            learner.restore(ck.learner).map_err(|e| LearnerError::Resume(e.to_string()))?;
            let mut kept = 0u64;
            let (metrics, removed) = CsvLog::resume(&metrics_path, METRICS_HEADER, |_| {
                kept += 1;
                kept <= episodes
            })
            .map_err(io_err(&metrics_path))?;
            let p = ck.progress;
            let evals = EvalLog::resume(&evals_path, cfg.run.solve_return, env_steps, p.best_eval, p.solved)
                .map_err(io_err(&evals_path))?;
            let faults = Faults {
                learner_resumes: p.faults.learner_resumes + 1,
                episodes_rolled_back: p.faults.episodes_rolled_back + removed,
                ..p.faults.clone()
            };
            let prior = RunProgress { faults, ..p };
            eprintln!(
                "learner: resuming run {run_id} at {} updates, {env_steps} env steps, {episodes} episodes \
                     ({removed} episode(s) logged after that checkpoint removed from metrics.csv)",
                learner.updates()
            );
            (metrics, evals, prior)
        }
    })
}

/// Runs the learner process into `out` and returns the summary. With `resume` (the
/// run's last checkpoint) it goes on where that checkpoint left the run: learner
/// state, counters, ε positions, and metrics.csv / evals.csv cut back to it.
pub fn run_learner(
    cfg: &TrainConfig,
    dist: &DistributedConfig,
    run_id: &str,
    out: &Path,
    show_progress: bool,
    resume: Option<Checkpoint>,
) -> Result<Summary, LearnerError> {
    cfg.validate()?;
    dist.validate()?;
    let layout = cfg.network.layout()?;
    let frames = cfg.network.frames;
    let seed = cfg.run.seed;
    let wire = wire_config(cfg, dist, &layout)?;
    std::fs::create_dir_all(out).map_err(io_err(out))?;

    let online = Mlp::new(layout.clone(), &mut StdRng::seed_from_u64(seed_for(seed, Stream::LearnerInit)));
    let mut learner = DqnLearner::new(&cfg.dqn, frames, online, seed_for(seed, Stream::ReplaySampling));
    let names = Names::new(run_id)?;
    // An actor blocked for credit sends its partial batch, so a window can span more
    // samples than window / send batch; never more than one per transition.
    let batches_in_flight = dist.actor_window() as usize + 2;
    let capacity = Capacity { actors: dist.actors as usize, num_params: layout.num_params(), batches_in_flight };
    let ports = LearnerPorts::create(&names, capacity)?;
    let config_path = out.join("config.json");
    write_json(
        &config_path,
        &serde_json::json!({
            "train": cfg, "distributed": dist, "run_id": run_id, "layout": layout.sizes(),
            "epsilon": if cfg.exploration.epsilon_apex { serde_json::json!({"kind": "apex", "base": APEX_BASE, "alpha": APEX_ALPHA}) } else { serde_json::to_value(cfg.exploration.schedule()?).unwrap_or_default() },
            "mode": "multiprocess",
        }),
    )
    .map_err(io_err(&config_path))?;
    // A resumed run: the learner as checkpointed, the logs cut back to the checkpoint
    // (only once the ports exist, so a run that cannot start leaves its logs alone).
    let (metrics, mut evals, prior) = open_logs(cfg, out, run_id, &layout, &mut learner, resume)?;
    let metrics_path = metrics.path().to_owned();
    let evals_path = evals.path().to_owned();
    ports.publish_config(&wire)?;
    ports.publish_weights(learner.updates(), layout.fingerprint(), learner.online().params())?;
    let mut control = Control { updates: learner.updates(), learner: rand::random::<u64>() | 1, ..Control::default() };
    for (d, s) in control.steps.iter_mut().zip(&prior.actor_steps) {
        *d = *s;
    }
    ports.publish_control(&control)?;
    let mut evaluator = Evaluator::spawn(layout.clone(), frames, cfg.run.eval_episodes, seed, prior.evals_done);

    let mut checkpoints = crate::checkpoint::Periodic::for_run(&cfg.run, out);
    let step_limit = cfg.run.env_step_limit();
    let mut progress = show_progress.then(|| Progress::new(step_limit));
    let start = Instant::now();
    let mut intake = Intake::new(capacity.slots(), dist.actor_window(), &prior.actor_steps, Rules::CARTPOLE, metrics);
    if let Some(path) = &dist.stack_record {
        intake = intake.with_stack_record(path.clone(), StackRecord::append(path).map_err(io_err(path))?);
    }
    let mut status = Status::default();
    let mut next_eval = learner.transitions() + cfg.run.eval_every;
    let mut last_published = learner.updates();
    let (mut last_control, mut last_cleanup) = (Instant::now(), Instant::now());
    let half_window = (dist.actor_window() / 2).max(1);
    let collect_only = dist.collect_only;
    let mut weights_published = 1u64;
    // Wall-clock seconds in the logs go on from the earlier parts; --max-seconds
    // counts from this start.
    let wall0 = prior.wall_s;
    let snapshot =
        |intake: &Intake, wall: f64, published: u64, evaluator: &Evaluator, evals: &EvalLog, ended: bool| RunProgress {
            wall_s: wall,
            evals_done: evaluator.done,
            best_eval: evals.best,
            solved: evals.solved,
            weights_published: prior.weights_published + published,
            ..intake.progress(&prior, ended)
        };

    let mut stop_reason = "limit";
    let mut solving_policy: Option<Vec<f32>> = None;
    loop {
        let wall = wall0 + start.elapsed().as_secs_f64();
        // 1. Ingest while no update is owed (this is what holds the replay ratio), a
        //    bounded number of batches so credit and heartbeats keep flowing.
        let mut got = false;
        for _ in 0..MAX_BATCHES_PER_ROUND {
            if !collect_only && learner.pending_updates() > 0 {
                break;
            }
            let mut any = false;
            let received = ports.receive(|slot, b| any = intake.ingest(slot, b, &mut learner, wall).transitions > 0)?;
            if !received {
                break;
            }
            got |= any;
        }
        // 2. Train what the ratio earned.
        let (n_updates, _) = if collect_only { (0, None) } else { learner.train_pending() };
        // 3. Publish weights.
        let published = learner.updates() >= last_published + dist.publish_every;
        if published {
            ports.publish_weights(learner.updates(), layout.fingerprint(), learner.online().params())?;
            last_published = learner.updates();
            weights_published += 1;
        }
        // 4. Hand credit back (once an actor has half a window more) and show we are alive.
        let tick = last_control.elapsed() >= Duration::from_millis(100);
        let slots = intake.slots().min(MAX_ACTORS);
        let credit_due = (0..slots).any(|i| {
            intake.current(i).is_some_and(|(incarnation, acked)| {
                incarnation != control.incarnation[i] || acked >= control.acked[i].saturating_add(half_window)
            })
        });
        if credit_due || tick {
            let before = (control.acked, control.incarnation);
            for i in 0..slots {
                if let Some((incarnation, acked)) = intake.current(i) {
                    (control.acked[i], control.incarnation[i]) = (acked, incarnation);
                }
                control.steps[i] = intake.steps()[i];
            }
            control.heartbeat += 1;
            control.updates = learner.updates();
            ports.publish_control(&control)?;
            if !published {
                // Wake only the actors that got credit.
                for i in 0..MAX_ACTORS {
                    if (control.acked[i], control.incarnation[i]) != (before.0[i], before.1[i]) {
                        ports.wake_actor(i)?;
                    }
                }
            }
        }
        if published {
            // Actors blocked for credit would otherwise see the new weights only with it.
            ports.wake_actors()?;
        }
        if tick {
            // Actors that connected since the last tick get config, weights and control.
            ports.serve_late_joiners()?;
            last_control = Instant::now();
        }
        // 5. Evaluate on the side.
        let env_steps = learner.transitions();
        if !collect_only && cfg.run.eval_every > 0 && env_steps >= next_eval && !evaluator.busy {
            evaluator.submit(env_steps, learner.online().params());
            next_eval = env_steps + cfg.run.eval_every;
        }
        if let Some((at_steps, params, returns)) = evaluator.poll() {
            let solved_now = evals
                .record(wall, at_steps, learner.updates(), learner.episodes(), &returns)
                .map_err(io_err(&evals_path))?;
            status.last_eval = evals.last;
            if solved_now {
                // The weights that passed: what --until-solved delivers.
                solving_policy = Some(params);
            }
            if solved_now && cfg.run.until_solved {
                stop_reason = "solved";
                break;
            }
        }
        if let Some((path, source)) = intake.take_io_error() {
            return Err(LearnerError::Io { path, source });
        }
        // 6. Progress, checkpoints and limits.
        status = Status {
            env_steps,
            episodes: learner.episodes(),
            mean_return_20: intake.mean_return_20(),
            updates: learner.updates(),
            epsilon: f64::NAN,
            last_eval: status.last_eval,
            policy_lag: Some(learner.mean_policy_lag()),
        };
        if let Some(p) = progress.as_mut() {
            p.update(&status);
        }
        if checkpoints.due() {
            // Every episode the checkpoint counts is on disk before it is written, so a
            // resume from it finds metrics.csv complete up to there.
            intake.metrics().flush().map_err(io_err(&metrics_path))?;
            let now = snapshot(&intake, wall, weights_published, &evaluator, &evals, false);
            checkpoints.save(&learner, frames, now);
        }
        let done_episodes = cfg.run.episodes_done(learner.episodes(), env_steps);
        let done_steps = step_limit.is_some_and(|n| env_steps >= n);
        let done_time = cfg.run.max_seconds.is_some_and(|s| start.elapsed().as_secs_f64() >= s);
        if done_episodes || done_steps || done_time {
            break;
        }
        if ports.termination_requested() {
            stop_reason = "signal";
            break;
        }
        if last_cleanup.elapsed() >= Duration::from_secs(1) {
            // A dead actor holds nothing the others need (credit is per actor), so
            // training goes on; its shared-memory resources are removed here.
            report_dead(&ports.cleanup_dead_nodes(), &names);
            last_cleanup = Instant::now();
        }
        // 7. Nothing to do: sleep until an actor wakes us (half its window used) or
        //    the next poll is due; no spinning.
        if !got && n_updates == 0 {
            ports.wait_for_data(POLL_INTERVAL)?;
        }
    }
    let part_wall = start.elapsed().as_secs_f64();
    // CPU over the same span as `part_wall` (not the final evaluation and writes).
    let train_cpu = process_cpu_seconds();

    // Stop the actors and take in what they still had in flight, until every actor
    // process that sent has sent its final batch (or 3 s passed).
    control.stop = 1;
    let drain_start = Instant::now();
    loop {
        control.heartbeat += 1;
        ports.publish_control(&control)?;
        ports.wake_actors()?;
        let wall = wall0 + start.elapsed().as_secs_f64();
        while ports.receive(|slot, b| {
            intake.ingest(slot, b, &mut learner, wall);
        })? {}
        if intake.waiting_for_final() == 0 || drain_start.elapsed() >= Duration::from_secs(3) {
            break;
        }
        ports.wait_for_data(Duration::from_millis(20))?;
    }
    report_dead(&ports.cleanup_dead_nodes(), &names);
    // Pay the updates the drained transitions earned, so the replay ratio holds exactly.
    if !collect_only {
        learner.train_pending();
    }
    intake.metrics().flush().map_err(io_err(&metrics_path))?;
    if let Some((path, source)) = intake.take_io_error() {
        return Err(LearnerError::Io { path, source });
    }
    let wall_s = wall0 + part_wall;
    let run = snapshot(&intake, wall_s, weights_published, &evaluator, &evals, true);
    drop(evaluator);

    // The delivered policy: the online network, or under --until-solved the weights
    // that passed the solving evaluation (the learner went on training while it ran).
    let policy = match solving_policy.filter(|_| stop_reason == "solved") {
        Some(p) => Mlp::from_params(layout.clone(), p).unwrap_or_else(|_| learner.online().clone()),
        None => learner.online().clone(),
    };
    let final_eval = evaluate(&policy, frames, cfg.run.eval_episodes, seed_for(seed, Stream::FinalEvaluation));
    let actors_seen = intake.actors_seen();
    let env_steps = learner.transitions();
    let summary = Summary {
        mode: "multiprocess",
        algo: cfg.dqn.algo,
        actors: actors_seen,
        seed,
        episodes: learner.episodes(),
        env_steps,
        updates: learner.updates(),
        wall_s,
        env_steps_per_s: env_steps as f64 / wall_s.max(1e-9),
        updates_per_s: learner.updates() as f64 / wall_s.max(1e-9),
        transitions_sent: run.transitions_sent,
        transitions_received: run.transitions_received,
        transitions_dropped: run.transitions_sent.saturating_sub(run.transitions_received),
        mean_policy_lag: learner.mean_policy_lag(),
        mean_return_last_20: intake.mean_return_20(),
        eval_mean_return: final_eval.mean(),
        best_eval_mean_return: evals.best,
        solved_at_s: evals.solved.map(|s| s.0),
        solved_at_env_steps: evals.solved.map(|s| s.1),
        solved_at_episode: evals.solved.map(|s| s.2),
        malformed_batches: intake.malformed_batches(),
        malformed_transitions: intake.malformed_transitions(),
        transitions_lost: intake.transitions_lost(),
        skipped_transitions: learner.skipped(),
        stop_reason,
        run_id: Some(run_id.to_string()),
        cpu_s: train_cpu,
        weights_published: run.weights_published,
        checkpoint_written: false,
        faults: run.faults.clone(),
    };
    let summary =
        Summary { checkpoint_written: checkpoints.write_final(&learner, policy.params(), frames, run), ..summary };
    let summary_path = out.join("summary.json");
    write_json(&summary_path, &summary).map_err(io_err(&summary_path))?;
    if let Some(p) = progress.as_mut() {
        status.last_eval = Some(final_eval.mean());
        p.finish(&status);
    }
    Ok(summary)
}
