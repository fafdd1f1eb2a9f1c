//! The multi-process learner's intake: every batch that arrives on an actor slot is
//! checked, booked and taken in here, before anything of it touches the replay buffer
//! or the frame stacks.
//!
//! Batches come from other processes (and through the zenoh bridge from other
//! machines), so they are untrusted input. [`Intake::ingest`] runs, in order:
//!
//! 1. [`check_batch`]: the header on its own; a bad one is refused whole
//!    (`malformed_batches`) and booked nowhere, since none of its numbers can be trusted.
//! 2. The books of the actor process it names (its incarnation): an unknown process's
//!    batch other than its `seq` 0 is stale (the rest of its time with a learner this
//!    one replaced); a `seq` taken in already, a batch after the process's final one,
//!    or a `sent_total` that disagrees with the batches before it is refused whole
//!    (`malformed_batches`).
//! 3. Each transition: [`check_transition`] and the process's [`Stream`]. A bad one is
//!    refused (`malformed_transitions`) and the rest of the batch goes on; the stream
//!    continues across the hole as across a lost batch.
//!
//! The reasons of the first few refusals go to stderr. Booking stays exact: a
//! process's `sent` is its `sent_total`, and what it sent and the learner did not take
//! in is `sent − received`, which splits exactly into refused transitions, transitions
//! of batches that never arrived (a `seq` gap: `transitions_lost`), and what a process
//! that died before its final batch still had in flight (`transitions_dropped_by_death`).
//! Memory is bounded whatever arrives: per slot at most [`BOOKS_KEPT`] processes'
//! books are kept, older ones are folded into totals.

use std::path::PathBuf;

use shared::frames::StackRecord;
use shared::transition::Transition;
use shared::validate::{check_batch, check_transition, Malformed, Rules, Stream};
use shared::wire::{TransitionBatch, BATCH_FINAL, MAX_SEND_BATCH};

use crate::checkpoint::RunProgress;
use crate::dqn::DqnLearner;
use crate::inline::Faults;
use crate::output::CsvLog;
use crate::progress::RecentReturns;

/// Processes' books kept per actor slot; older ones are folded into [`Retired`].
pub const BOOKS_KEPT: usize = 8;

/// Refusals whose reason is printed; the rest are only counted.
const REASONS_PRINTED: u64 = 5;

/// Actor restarts printed; the rest are only counted.
const RESTARTS_PRINTED: u64 = 100;

/// The learner's books of one actor process (one incarnation of an actor index).
#[derive(Debug, Clone, Default)]
struct ActorBook {
    incarnation: u64,
    /// Transitions taken in.
    received: u64,
    /// Transitions refused as malformed.
    refused: u64,
    /// Transitions of batches that never arrived (seq gaps).
    lost: u64,
    /// Highest `sent_total` seen: the credit handed back.
    acked: u64,
    /// `sent_total` of the final batch, once it came.
    final_sent: Option<u64>,
    /// Return of the episode in progress.
    ret: f64,
    next_seq: u64,
    stream: Stream,
}

impl ActorBook {
    /// Transitions this process sent, as far as the learner knows.
    fn sent(&self) -> u64 {
        self.final_sent.unwrap_or(self.acked)
    }

    /// What a process that ended without its final batch had sent beyond what is
    /// accounted for otherwise.
    fn in_flight(&self) -> u64 {
        self.sent().saturating_sub(self.received.saturating_add(self.refused).saturating_add(self.lost))
    }
}

/// Totals of books no longer kept (a slot saw more than [`BOOKS_KEPT`] processes).
#[derive(Debug, Clone, Copy, Default)]
struct Retired {
    sent: u64,
    received: u64,
    lost: u64,
    deaths: u64,
    dropped_by_death: u64,
}

/// Takes batches in: validates them, stacks and stores their transitions, logs
/// finished episodes, and books each actor process's credit.
#[derive(Debug)]
pub struct Intake {
    /// Per actor slot, its processes in order of appearance; the last is current.
    books: Vec<Vec<ActorBook>>,
    retired: Retired,
    /// Per actor slot: env steps taken in over the whole run (its ε position).
    steps: Vec<u64>,
    rules: Rules,
    /// Each sender's credit window: what it may send beyond what was taken in.
    window: u64,
    restarts: u64,
    /// Transitions refused as the rest of an actor's time with a replaced learner.
    stale_transitions: u64,
    malformed_batches: u64,
    malformed_transitions: u64,
    last20: RecentReturns,
    metrics: CsvLog,
    metrics_path: PathBuf,
    io_error: Option<(PathBuf, std::io::Error)>,
    /// Print the first refusals' reasons and restarts on stderr.
    echo: bool,
    /// Debugging: the stack of every stored transition.
    stack_record: Option<(PathBuf, StackRecord)>,
}

/// What one [`Intake::ingest`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Taken {
    /// Transitions taken in.
    pub transitions: u64,
    /// Whether the batch was booked (credit moved); false for a refused or stale one.
    pub booked: bool,
}

impl Intake {
    /// An intake for `slots` actor slots, each sender with a credit `window`, whose ε
    /// positions start at `steps` (a resumed run's), logging finished episodes to `metrics`.
    pub fn new(slots: usize, window: u64, steps: &[u64], rules: Rules, metrics: CsvLog) -> Self {
        let mut all = vec![0u64; slots.max(steps.len())];
        all[..steps.len()].copy_from_slice(steps);
        Self {
            books: vec![Vec::new(); slots],
            retired: Retired::default(),
            steps: all,
            rules,
            window,
            restarts: 0,
            stale_transitions: 0,
            malformed_batches: 0,
            malformed_transitions: 0,
            last20: RecentReturns::default(),
            metrics_path: metrics.path().to_owned(),
            metrics,
            io_error: None,
            echo: true,
            stack_record: None,
        }
    }

    /// The same intake, appending the stack it rebuilt for every stored transition to
    /// `record` at `path` (the first write error is reported like one of metrics.csv).
    pub fn with_stack_record(self, path: PathBuf, record: StackRecord) -> Self {
        Self { stack_record: Some((path, record)), ..self }
    }

    /// The same intake, printing nothing on stderr (everything is still counted).
    pub fn quiet(self) -> Self {
        Self { echo: false, ..self }
    }

    /// Actor slots.
    pub fn slots(&self) -> usize {
        self.books.len()
    }

    /// Batches refused whole.
    pub fn malformed_batches(&self) -> u64 {
        self.malformed_batches
    }

    /// Transitions refused one by one (in batches that were taken).
    pub fn malformed_transitions(&self) -> u64 {
        self.malformed_transitions
    }

    /// Transitions of batches that never arrived, over every process.
    pub fn transitions_lost(&self) -> u64 {
        self.books.iter().flatten().fold(self.retired.lost, |n, b| n.saturating_add(b.lost))
    }

    /// Mean return of the last 20 finished episodes.
    pub fn mean_return_20(&self) -> f64 {
        self.last20.mean()
    }

    /// Per slot: env steps taken in over the run.
    pub fn steps(&self) -> &[u64] {
        &self.steps
    }

    /// Slot `i`'s current process: its incarnation and the credit returned to it.
    pub fn current(&self, i: usize) -> Option<(u64, u64)> {
        self.books.get(i)?.last().map(|b| (b.incarnation, b.acked))
    }

    /// Slots whose current process has not sent its final batch.
    pub fn waiting_for_final(&self) -> usize {
        self.books.iter().filter_map(|b| b.last()).filter(|b| b.final_sent.is_none()).count()
    }

    /// Slots some process sent on.
    pub fn actors_seen(&self) -> u32 {
        self.books.iter().filter(|b| !b.is_empty()).count() as u32
    }

    /// The first error writing metrics.csv (or the stack record), if one happened
    /// (taken once), with the file.
    pub fn take_io_error(&mut self) -> Option<(PathBuf, std::io::Error)> {
        self.io_error.take()
    }

    /// metrics.csv, to flush.
    pub fn metrics(&mut self) -> &mut CsvLog {
        &mut self.metrics
    }

    fn refused(&mut self, slot: usize, what: &str, why: &Malformed) {
        let n = self.malformed_batches + self.malformed_transitions;
        if self.echo && n <= REASONS_PRINTED {
            eprintln!("learner: refused a {what} on actor slot {slot}: {why}");
            if n == REASONS_PRINTED {
                eprintln!("learner: further refusals are counted in summary.json (malformed_*), not printed");
            }
        }
    }

    fn refuse_batch(&mut self, slot: usize, why: Malformed) -> Taken {
        self.malformed_batches += 1;
        self.refused(slot, "batch", &why);
        Taken::default()
    }

    /// Takes in batch `b`, which came on actor slot `slot` (see the module docs).
    pub fn ingest(&mut self, slot: usize, b: &TransitionBatch, learner: &mut DqnLearner, wall: f64) -> Taken {
        let items = match check_batch(b, slot, self.books.len()) {
            Ok(items) => items,
            Err(why) => return self.refuse_batch(slot, why),
        };
        let at = match self.book_for(slot, b) {
            Ok(Some(at)) => at,
            Ok(None) => return Taken::default(),
            Err(why) => return self.refuse_batch(slot, why),
        };
        let book = &mut self.books[slot][at];
        if b.seq > book.next_seq {
            book.stream.gap();
            // The books check bounded it: at most a full batch per missing seq number.
            book.lost = book.lost.saturating_add(b.sent_total - u64::from(b.count) - book.acked);
        }
        book.next_seq = b.seq + 1;
        book.acked = b.sent_total;
        if b.flags & BATCH_FINAL != 0 {
            book.final_sent = Some(b.sent_total);
        }
        let mut taken = 0;
        for t in items {
            match self.take(slot, at, t, learner, wall) {
                Ok(()) => taken += 1,
                Err(why) => {
                    // The stream goes on across the hole as across a lost batch.
                    let book = &mut self.books[slot][at];
                    book.refused += 1;
                    book.stream.gap();
                    self.malformed_transitions += 1;
                    self.refused(slot, "transition", &why);
                }
            }
        }
        self.books[slot][at].received += taken;
        self.steps[slot] += taken;
        Taken { transitions: taken, booked: true }
    }

    /// The index of the book `b` belongs to, a new one for a new process's `seq` 0,
    /// `None` for a stale batch, or why `b` cannot be booked.
    fn book_for(&mut self, slot: usize, b: &TransitionBatch) -> Result<Option<usize>, Malformed> {
        let books = &mut self.books[slot];
        let Some(at) = books.iter().rposition(|k| k.incarnation == b.incarnation) else {
            if b.seq > 0 {
                // Not the start of a process's time with this learner: the rest of its
                // time with the learner this one replaced (a resume). Its counts belong
                // to that learner's books, so it is refused until the actor sees the new
                // learner id and starts over.
                self.stale_transitions += u64::from(b.count);
                return Ok(None);
            }
            if b.sent_total != u64::from(b.count) {
                let expected = u64::from(b.count);
                return Err(Malformed::Books { sent_total: b.sent_total, expected, what: "exactly, a first batch" });
            }
            if let Some(last) = books.last() {
                self.restarts += 1;
                // A sender that keeps starting new processes cannot flood the log.
                if self.echo && self.restarts <= RESTARTS_PRINTED {
                    let how = if last.final_sent.is_some() { "after its final batch" } else { "which died" };
                    eprintln!("learner: actor {slot} restarted: a new process took over from the one {how}");
                }
                if self.echo && self.restarts == RESTARTS_PRINTED {
                    eprintln!("learner: further restarts are counted in summary.json (actor_restarts), not printed");
                }
            }
            books.push(ActorBook { incarnation: b.incarnation, ..Default::default() });
            if books.len() > BOOKS_KEPT {
                let old = books.remove(0);
                let r = &mut self.retired;
                r.sent = r.sent.saturating_add(old.sent());
                r.received += old.received;
                r.lost = r.lost.saturating_add(old.lost);
                if old.final_sent.is_none() {
                    r.deaths += 1;
                    r.dropped_by_death = r.dropped_by_death.saturating_add(old.in_flight());
                }
            }
            return Ok(Some(books.len() - 1));
        };
        let book = &books[at];
        if book.final_sent.is_some() {
            return Err(Malformed::Seq { seq: b.seq, expected: book.next_seq });
        }
        if b.seq < book.next_seq || b.seq == u64::MAX {
            return Err(Malformed::Seq { seq: b.seq, expected: book.next_seq });
        }
        let least = book.acked.saturating_add(u64::from(b.count));
        // Each missing batch held at most MAX_SEND_BATCH transitions, and no sender has
        // more than its credit window beyond what the learner took in.
        let gap = (b.seq - book.next_seq).saturating_mul(MAX_SEND_BATCH as u64);
        let most = least.saturating_add(gap).min(book.acked.saturating_add(self.window.max(u64::from(b.count))));
        if b.sent_total < least || b.sent_total > most {
            let (expected, what) = if b.seq == book.next_seq {
                (least, "exactly: no batch is missing before it")
            } else if b.sent_total < least {
                (least, "at least")
            } else {
                (most, "at most: a full batch per missing seq number, within the credit window")
            };
            return Err(Malformed::Books { sent_total: b.sent_total, expected, what });
        }
        Ok(Some(at))
    }

    /// Checks one transition against its process's stream and takes it in.
    fn take(
        &mut self,
        slot: usize,
        at: usize,
        t: &Transition,
        learner: &mut DqnLearner,
        wall: f64,
    ) -> Result<(), Malformed> {
        check_transition(t, slot as u32, self.rules)?;
        let book = &mut self.books[slot][at];
        book.stream.admit(t)?;
        let skipped = learner.skipped();
        learner.observe(t);
        if let Some((path, r)) = self.stack_record.as_mut().filter(|_| learner.skipped() == skipped) {
            if let Err(e) = r.write(book.incarnation, t.episode, t.step, learner.last_stacked_obs()) {
                self.io_error.get_or_insert((path.clone(), e));
            }
        }
        book.ret += f64::from(t.reward);
        if t.is_last() {
            self.last20.push(book.ret);
            // The run's episode number (0-based): unique over actors, restarts and resumes.
            let episode = learner.episodes() - 1;
            let row = self.metrics.row_fmt(format_args!(
                "{wall:.3},{slot},{episode},{},{},{:.5},{},{}",
                book.ret,
                t.step + 1,
                t.epsilon,
                t.policy_version,
                learner.updates()
            ));
            if let Err(e) = row {
                self.io_error.get_or_insert((self.metrics_path.clone(), e));
            }
            book.ret = 0.0;
        }
        Ok(())
    }

    /// Where the run stands: `prior` (the parts before a resume) plus this part. A
    /// process that never sent its final batch is dead once a newer one replaced it
    /// or, with `ended`, at the end.
    pub fn progress(&self, prior: &RunProgress, ended: bool) -> RunProgress {
        let r = self.retired;
        let (mut sent, mut received, mut dropped_by_death, mut deaths) =
            (r.sent, r.received, r.dropped_by_death, r.deaths);
        for books in &self.books {
            for (k, b) in books.iter().enumerate() {
                sent = sent.saturating_add(b.sent());
                received += b.received;
                if b.final_sent.is_none() && (ended || k + 1 < books.len()) {
                    deaths += 1;
                    dropped_by_death = dropped_by_death.saturating_add(b.in_flight());
                }
            }
        }
        let used = self.steps.iter().rposition(|&s| s > 0).map_or(0, |i| i + 1).max(prior.actor_steps.len());
        RunProgress {
            actor_steps: self.steps[..used].to_vec(),
            transitions_sent: prior.transitions_sent.saturating_add(sent),
            transitions_received: prior.transitions_received + received,
            faults: Faults {
                transitions_dropped_by_death: prior
                    .faults
                    .transitions_dropped_by_death
                    .saturating_add(dropped_by_death),
                actor_restarts: prior.faults.actor_restarts + self.restarts,
                actor_deaths: prior.faults.actor_deaths + deaths,
                stale_transitions: prior.faults.stale_transitions + self.stale_transitions,
                ..prior.faults.clone()
            },
            ..prior.clone()
        }
    }
}
