//! The bridges' clocks: every interval they run on, named with why it has its value,
//! and the decisions made on them (heartbeat, silence, resend cadence, stop and
//! drain) as plain state over [`Instant`]s that the caller passes in. Nothing here
//! touches zenoh or iceoryx2, so each rule is unit-tested with made-up times; the
//! serve loops of [`crate::actor_host`] and [`crate::learner_host`] only ask.

use std::time::{Duration, Instant};

use serde::Serialize;

// ---- The actor host's bridge ----

/// How often the actor host ticks the local heartbeat (and serves late-joining
/// actors): ten times a second keeps the actors' learner-liveness check (seconds)
/// far from firing while the link is up, at a cost of a few small samples.
pub const HEARTBEAT: Duration = Duration::from_millis(100);
/// A batch the learner has not acknowledged is sent again after this long: well over
/// a round trip of a loaded link (tens of ms), so a batch still on its way is not
/// sent twice, and short enough that a link cut costs the actors seconds, not minutes.
pub const RESEND_AFTER: Duration = Duration::from_secs(2);
/// How often the resend queues are looked at: eight times per [`RESEND_AFTER`], so a
/// due batch waits at most an eighth longer than its deadline.
pub const RESEND_CHECK_EVERY: Duration = Duration::from_millis(250);
/// Batches are resent only while the learner talks (its control came within this):
/// five of its heartbeats. Over a link that is down, resending only fills zenoh's queue.
pub const LEARNER_TALKING: Duration = Duration::from_millis(500);
/// Resends after which a replaced actor process's batches are given up: the learner
/// acknowledges a process only while it is current, so these can never be
/// acknowledged; three tries give the learner host every chance to have taken them.
pub const MAX_RESENDS: u32 = 3;
/// A gap in the learner's control longer than this is counted as a silence (a link
/// outage) in the report: ten missed heartbeats.
pub const SILENCE: Duration = Duration::from_secs(1);
/// After the learner's stop, once every local actor's final batch is on the link, the
/// bridge serves this much longer so the learner's last control reaches the actors.
pub const DRAIN_AFTER_FINAL: Duration = Duration::from_millis(300);
/// After the learner's stop the bridge ends after this long even if an actor never
/// sent its final batch (it died): the learner host's [`STOP_GRACE`] is longer, so
/// what does come is still taken in.
pub const DRAIN_LIMIT: Duration = Duration::from_secs(10);
/// Before closing the zenoh session: time for zenoh to send what it still holds (the
/// actors' final batches), a few round trips of a slow link.
pub const CLOSE_FLUSH: Duration = Duration::from_millis(300);
/// How long a join request waits for the learner host's answer before it is asked again.
pub const JOIN_ANSWER_WAIT: Duration = Duration::from_secs(2);
/// Pause between join requests that found no learner host.
pub const JOIN_RETRY: Duration = Duration::from_millis(500);

// ---- Both bridges ----

/// Messages taken per round (batches from the local actors, or bundles from actor
/// hosts) before the other direction gets its turn, so weights and control keep
/// flowing under a flood: 256 batches are about 16 ms of 8 fast actors.
pub const MESSAGES_PER_ROUND: usize = 256;
/// After a round that took nothing, wait at most this long for the next message: no
/// spinning, and a wake-up cost (about 50 µs) that stays well under it.
pub const IDLE_WAIT: Duration = Duration::from_micros(200);
/// How often the report file is rewritten.
pub const REPORT_EVERY: Duration = Duration::from_secs(1);

// ---- The learner host's bridge ----

/// After the learner's stop, the stop is put again this often, for an actor host whose
/// link comes back only now: one local heartbeat.
pub const STOP_RESEND_EVERY: Duration = Duration::from_millis(100);
/// Once every remote actor's final batch came, the learner host serves until the
/// learner's control has been quiet this long (it has ended its run).
pub const QUIET_AFTER_FINAL: Duration = Duration::from_secs(2);
/// The learner host ends this long after the learner's last control whatever else
/// happened (an actor host that never comes back).
pub const STOP_GRACE: Duration = Duration::from_secs(15);

/// Why a bridge stopped serving (the reports' `stop_reason`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopReason {
    /// The learner ended the run and the actors' final batches are through (or the
    /// drain ran out of time).
    LearnerStopped,
    /// SIGINT or SIGTERM.
    Signal,
    /// The learner's control stopped coming for `--link-timeout` (actor host only).
    LinkTimeout,
}

impl StopReason {
    /// As the report writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::LearnerStopped => "learner-stopped",
            Self::Signal => "signal",
            Self::LinkTimeout => "link-timeout",
        }
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `every` has passed since `last` (then `last` becomes `now`).
fn due(last: &mut Instant, every: Duration, now: Instant) -> bool {
    let due = now.saturating_duration_since(*last) >= every;
    if due {
        *last = now;
    }
    due
}

/// The actor host's view of the learner: when it last spoke, the silences between,
/// the heartbeat and resend cadence, and the stop and its drain.
#[derive(Debug, Clone)]
pub struct Liveness {
    link_timeout: Duration,
    last_word: Instant,
    last_tick: Instant,
    last_resend: Instant,
    stop_at: Option<Instant>,
    /// Silences longer than [`SILENCE`].
    pub silences: u64,
    /// The longest of them.
    pub longest_silence: Duration,
}

impl Liveness {
    /// A learner just heard from (the join), given up after `link_timeout` of silence.
    pub fn new(link_timeout: Duration, now: Instant) -> Self {
        Self {
            link_timeout,
            last_word: now,
            last_tick: now,
            last_resend: now,
            stop_at: None,
            silences: 0,
            longest_silence: Duration::ZERO,
        }
    }

    /// The learner's control came at `now` (`stop`: it ends the run).
    pub fn heard(&mut self, now: Instant, stop: bool) {
        let silent = now.saturating_duration_since(self.last_word);
        if silent > SILENCE {
            self.silences += 1;
            self.longest_silence = self.longest_silence.max(silent);
        }
        self.last_word = now;
        if stop && self.stop_at.is_none() {
            self.stop_at = Some(now);
        }
    }

    /// The learner's control came within `--link-timeout`: the local actors are told
    /// the learner lives (heartbeat, credit). Past it they are left to conclude it is gone.
    pub fn alive(&self, now: Instant) -> bool {
        now.saturating_duration_since(self.last_word) <= self.link_timeout
    }

    /// Whether the local heartbeat ticks now (every [`HEARTBEAT`]).
    pub fn tick(&mut self, now: Instant) -> bool {
        due(&mut self.last_tick, HEARTBEAT, now)
    }

    /// Whether the resend queues are due a look now: every [`RESEND_CHECK_EVERY`],
    /// and only while the learner talks ([`LEARNER_TALKING`]).
    pub fn resend_check(&mut self, now: Instant) -> bool {
        now.saturating_duration_since(self.last_word) < LEARNER_TALKING
            && due(&mut self.last_resend, RESEND_CHECK_EVERY, now)
    }

    /// Why to stop now, if at all: the learner's stop once every local actor sent its
    /// final batch (`all_final`) and [`DRAIN_AFTER_FINAL`] passed, or [`DRAIN_LIMIT`]
    /// after the stop; the link after `--link-timeout` of silence.
    pub fn stop(&self, now: Instant, all_final: bool) -> Option<StopReason> {
        if let Some(at) = self.stop_at {
            let since = now.saturating_duration_since(at);
            if (all_final && since >= DRAIN_AFTER_FINAL) || since >= DRAIN_LIMIT {
                return Some(StopReason::LearnerStopped);
            }
        }
        (!self.alive(now)).then_some(StopReason::LinkTimeout)
    }
}

/// The learner host's stop: after the learner's control says stop, the stop is put
/// again every [`STOP_RESEND_EVERY`] until every remote actor's final batch came and
/// the learner was quiet for [`QUIET_AFTER_FINAL`], or for [`STOP_GRACE`].
#[derive(Debug, Clone)]
pub struct StopRelay {
    stop_seen: bool,
    last_put: Instant,
    last_control: Instant,
}

impl StopRelay {
    /// Nothing seen yet at `now`.
    pub fn new(now: Instant) -> Self {
        Self { stop_seen: false, last_put: now, last_control: now }
    }

    /// The learner's control came at `now` and was put on the link (`stop`: it ends the run).
    pub fn control(&mut self, now: Instant, stop: bool) {
        self.last_control = now;
        self.stop_seen |= stop;
    }

    /// Whether the stop is to be put again now.
    pub fn resend(&mut self, now: Instant) -> bool {
        self.stop_seen && due(&mut self.last_put, STOP_RESEND_EVERY, now)
    }

    /// Whether the run's stop is through: every remote actor's final batch came
    /// (`all_final`) and the learner was quiet long enough, or the grace ran out.
    pub fn done(&self, now: Instant, all_final: bool) -> bool {
        let quiet = now.saturating_duration_since(self.last_control);
        self.stop_seen && ((all_final && quiet > QUIET_AFTER_FINAL) || quiet > STOP_GRACE)
    }
}

/// Whether `every` has passed since `last` (then `last` becomes `now`): the report's cadence.
pub fn every(last: &mut Instant, every: Duration, now: Instant) -> bool {
    due(last, every, now)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    /// Heartbeat timeout: while the learner's control keeps coming the actors are told
    /// it lives; after `--link-timeout` of silence they are not, and the bridge stops
    /// with `link-timeout`. A gap over a second is counted as a silence.
    #[test]
    fn a_silent_learner_times_the_link_out_and_its_gaps_are_counted() {
        let t0 = Instant::now();
        let mut l = Liveness::new(3000 * MS, t0);
        for k in 1..=10 {
            l.heard(t0 + 100 * MS * k, false);
        }
        assert_eq!((l.silences, l.stop(t0 + 1000 * MS, false)), (0, None));
        // A 1.5 s gap: a silence, not a timeout.
        l.heard(t0 + 2500 * MS, false);
        assert_eq!((l.silences, l.longest_silence), (1, 1500 * MS));
        assert!(l.alive(t0 + 5500 * MS));
        assert_eq!(l.stop(t0 + 5500 * MS, false), None);
        // Past --link-timeout of silence: no more heartbeats for the actors, and the end.
        assert!(!l.alive(t0 + 5501 * MS));
        assert_eq!(l.stop(t0 + 5501 * MS, false), Some(StopReason::LinkTimeout));
        assert_eq!(StopReason::LinkTimeout.to_string(), "link-timeout");
    }

    #[test]
    fn the_heartbeat_ticks_every_100_ms() {
        let t0 = Instant::now();
        let mut l = Liveness::new(3000 * MS, t0);
        let ticks = (1..=1000).filter(|&k| l.tick(t0 + MS * k)).count();
        assert_eq!(ticks, 10);
    }

    /// Resends are looked at every 250 ms while the learner talks, never while it is
    /// silent (a dead link: resending would only fill zenoh's queue).
    #[test]
    fn resends_are_checked_on_their_cadence_while_the_learner_talks() {
        let t0 = Instant::now();
        let mut l = Liveness::new(3000 * MS, t0);
        assert!(!l.resend_check(t0 + 200 * MS), "not yet 250 ms");
        assert!(l.resend_check(t0 + 250 * MS));
        assert!(!l.resend_check(t0 + 300 * MS), "checked 50 ms ago");
        // Silent for 600 ms: no resends, whatever the cadence.
        assert!(!l.resend_check(t0 + 600 * MS));
        l.heard(t0 + 700 * MS, false);
        assert!(l.resend_check(t0 + 700 * MS));
    }

    /// The actor host's drain: after the learner's stop it serves on until every local
    /// actor's final batch went out (plus 300 ms for the learner's last control), or
    /// 10 s when one never comes.
    #[test]
    fn the_stop_drains_until_every_final_batch_or_the_limit() {
        let t0 = Instant::now();
        let mut l = Liveness::new(60_000 * MS, t0);
        assert_eq!(l.stop(t0 + 20_000 * MS, true), None, "no stop from the learner, nothing ends");
        l.heard(t0, true);
        l.heard(t0 + 50 * MS, true);
        assert_eq!(l.stop(t0 + 299 * MS, true), None, "the first stop counts, not the repeats");
        assert_eq!(l.stop(t0 + 300 * MS, true), Some(StopReason::LearnerStopped));
        assert_eq!(l.stop(t0 + 9_999 * MS, false), None, "an actor still owes its final batch");
        assert_eq!(l.stop(t0 + 10_000 * MS, false), Some(StopReason::LearnerStopped));
    }

    /// The learner host's stop is re-sent every 100 ms until every final batch came,
    /// then ends 2 s after the learner's last control; without the final batches it
    /// keeps re-sending until STOP_GRACE.
    #[test]
    fn the_stop_is_resent_until_every_final_batch_came() {
        let t0 = Instant::now();
        let mut r = StopRelay::new(t0);
        r.control(t0, false);
        assert!(!r.resend(t0 + 500 * MS), "no stop yet, nothing to re-send");
        assert!(!r.done(t0 + 20_000 * MS, true));
        r.control(t0 + 1000 * MS, true);
        let resent = (1..=50).filter(|&k| r.resend(t0 + 1000 * MS + 20 * MS * k)).count();
        assert_eq!(resent, 10, "every 100 ms over 1 s");
        // Final batches missing: not done within the grace, re-sent all along.
        assert!(!r.done(t0 + 10_000 * MS, false));
        assert!(r.resend(t0 + 10_000 * MS));
        // They came: done once the learner was quiet 2 s.
        assert!(!r.done(t0 + 3000 * MS, true));
        assert!(r.done(t0 + 3001 * MS, true));
        // Never came: done after the grace.
        assert!(!r.done(t0 + 16_000 * MS, false));
        assert!(r.done(t0 + 16_001 * MS, false));
    }

    #[test]
    fn stop_reasons_are_written_as_before() {
        let json = serde_json::to_string(&[StopReason::LearnerStopped, StopReason::Signal, StopReason::LinkTimeout]);
        assert_eq!(json.unwrap(), r#"["learner-stopped","signal","link-timeout"]"#);
    }
}
