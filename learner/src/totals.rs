//! The run's totals that a checkpoint keeps beyond the learner itself: where the run
//! stood ([`RunProgress`]) and what crashes and restarts cost it ([`Faults`]). A leaf
//! module: the checkpoint, the intake and the training loop all use it, and it uses
//! none of them.

use serde::{Deserialize, Serialize};

/// Crashes, restarts and resumes of a multi-process run, over all its parts (kept in
/// each checkpoint, so a resumed run goes on counting).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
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

/// Where a run stood at a checkpoint, beyond the learner itself: totals over every
/// part of a resumed run, so its summary covers the whole run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunProgress {
    /// Wall-clock seconds of training so far, over all parts.
    pub wall_s: f64,
    /// Per actor index: env steps taken in from it (its ε-schedule position).
    pub actor_steps: Vec<u64>,
    /// Transitions actors sent, as far as the learner knows (see `Summary`).
    pub transitions_sent: u64,
    /// Transitions taken in.
    pub transitions_received: u64,
    /// Restarts, deaths, resumes and what they cost, over all parts (what
    /// `summary.json` reports).
    pub faults: Faults,
    /// Greedy evaluations done (the next one's seed stream follows).
    pub evals_done: u64,
    /// Best periodic evaluation so far.
    pub best_eval: Option<f64>,
    /// (wall s, env steps, episodes) of the first solving evaluation.
    pub solved: Option<(f64, u64, u64)>,
    /// Weight versions published.
    pub weights_published: u64,
}
