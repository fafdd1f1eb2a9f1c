//! [`Experience`]: the learner-side seam between the training loop and whatever
//! produces transitions, the counterpart of the actor's `TransitionSink` /
//! `WeightSource` (Acme's Adder / VariableSource).
//!
//! Two implementations: `run::in_process::InProcess` (one actor in this process,
//! stepped on demand) and `run::shared_memory::SharedMemory` (actor processes over
//! iceoryx2). The loop, `run::train::train`, sees only this trait.

use std::time::Duration;

use super::summary::RunError;
use crate::dqn::DqnLearner;
use crate::output::EpisodeLog;
use crate::totals::RunProgress;

/// What a run's experience adds to its summary.
#[derive(Debug, Clone, Default)]
pub struct Part {
    /// `inline` or `multiprocess`.
    pub mode: &'static str,
    /// The run id of a multi-process run.
    pub run_id: Option<String>,
    /// Actors that sent.
    pub actors: u32,
    /// Batches refused whole (this learner process's part).
    pub malformed_batches: u64,
    /// Transitions refused one by one (this part).
    pub malformed_transitions: u64,
    /// Transitions of batches that never arrived (this part).
    pub transitions_lost: u64,
    /// Environments per actor (0: not said, i.e. 1).
    pub envs_per_actor: u32,
}

/// Where the training loop's transitions come from and its weights go.
pub trait Experience {
    /// Observes what is available into `learner` until an update is owed (or, with
    /// `collect_only`, a bounded amount); `wall` is the run's clock for the episodes
    /// logged. Returns whether any transition was taken in.
    fn collect(&mut self, learner: &mut DqnLearner, wall: f64, collect_only: bool) -> Result<bool, RunError>;

    /// Env steps taken for training so far (the run's clock for evaluations and limits).
    fn env_steps(&self, learner: &DqnLearner) -> u64;

    /// Publish weights every this many updates (`None`: the actors read the learner's
    /// weights themselves).
    fn publish_every(&self) -> Option<u64>;

    /// Hands actors the weights of `version`.
    fn publish(&mut self, version: u64, params: &[f32]) -> Result<(), RunError>;

    /// After the update phase: credit, heartbeat, late joiners, dead actors (`published`:
    /// weights went out this round).
    fn tick(&mut self, learner: &DqnLearner, published: bool, wall: f64) -> Result<(), RunError>;

    /// Nothing happened this round: wait up to `timeout` for something to.
    fn idle(&mut self, timeout: Duration) -> Result<(), RunError>;

    /// Whether SIGINT or SIGTERM asked the run to stop.
    fn stop_requested(&self) -> bool;

    /// Stops the actors and takes in what they still had in flight.
    fn finish(&mut self, learner: &mut DqnLearner, wall: f64) -> Result<(), RunError>;

    /// metrics.csv and the episodes so far.
    fn episodes(&mut self) -> &mut EpisodeLog;

    /// Mean return of the last 20 episodes.
    fn mean_return_20(&self) -> f64;

    /// ε of the next step, where one actor's is meaningful (else NaN).
    fn epsilon(&self) -> f64;

    /// Where the run stands: `prior` (earlier parts) plus this part; `ended` once
    /// the actors were stopped.
    fn progress(&self, learner: &DqnLearner, prior: &RunProgress, ended: bool) -> RunProgress;

    /// What this experience adds to the summary.
    fn part(&self) -> Part;

    /// Completes the run's status (`learner top`) with what only it knows, its actors,
    /// and publishes it for viewers; an experience with no one to read it does nothing.
    fn publish_status(&mut self, _status: &mut link::RunStatus) -> Result<(), RunError> {
        Ok(())
    }
}
