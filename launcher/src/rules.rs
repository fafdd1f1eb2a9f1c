//! The supervision rules, as pure functions of exit statuses and times: when a dead
//! process is started again, after how long, and when the run is given up.
//!
//! - A process that exits with status 0 is done (an actor the learner stopped).
//! - An actor that exits with 2 or 3 refused to run (a usage or config error): the
//!   run stops, since starting it again would only refuse again.
//! - Otherwise a process is started again after a backoff of 0.5, 1, 2, 4, 8 s (then
//!   8 s) for its 1st, 2nd, … restart in a row; after `max_restarts` in a row the run
//!   stops. A process that ran for [`STABLE`] resets its count.
//! - The learner is resumed only if it was killed or crashed (status > 128), the
//!   actors wait for a returning learner (`--wait-for-learner`) and a checkpoint exists;
//!   else its status ends the run.

use std::time::Duration;

/// A process that ran this long before dying starts a fresh count of restarts in a row.
pub const STABLE: Duration = Duration::from_secs(60);

/// The wait before restart `n` in a row (0-based): 0.5 s doubling, at most 8 s.
pub fn backoff(n: u32) -> Duration {
    Duration::from_millis(500u64 << n.min(4))
}

/// An exit status as a shell reports it: the code, or 128 + the signal that killed it.
pub fn shell_status(status: std::process::ExitStatus) -> i32 {
    use std::os::unix::process::ExitStatusExt;
    status.code().unwrap_or_else(|| 128 + status.signal().unwrap_or(0))
}

/// What to do about a process that exited.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// It is done; nothing to do.
    Done,
    /// Start it again after this long (restart `n` in a row, 1-based).
    Restart {
        /// The backoff.
        after: Duration,
        /// Which restart in a row this will be.
        n: u32,
    },
    /// Stop the run, for this reason and with this exit status.
    Fatal {
        /// What happened.
        reason: String,
        /// The launcher's exit status.
        status: i32,
    },
}

/// The restart count of one supervised process (an actor index, or the learner).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Restarts {
    /// Restarts in a row so far.
    pub in_row: u32,
}

impl Restarts {
    /// The verdict on actor `index`, which exited with `status` after running for
    /// `ran`, under at most `max` restarts in a row.
    pub fn actor(&mut self, index: u32, status: i32, ran: Duration, max: u32) -> Verdict {
        self.process(&format!("actor {index}"), status, ran, max)
    }

    /// The same for any supervised process but the learner (an actor, the evaluator),
    /// named `who` in the messages.
    pub fn process(&mut self, who: &str, status: i32, ran: Duration, max: u32) -> Verdict {
        if ran >= STABLE {
            self.in_row = 0;
        }
        match status {
            0 => Verdict::Done,
            2 | 3 => Verdict::Fatal {
                reason: format!("{who} refused to run (exit {status}); see its message above"),
                status,
            },
            _ if self.in_row >= max => Verdict::Fatal {
                reason: format!(
                    "{who} died again (exit {status}) after {} restart(s) in a row, the --max-restarts limit",
                    self.in_row
                ),
                status: 1,
            },
            _ => self.next(),
        }
    }

    /// The verdict on the learner, which exited with `status` after `ran`:
    /// `resumable` when actors wait for it and its checkpoint exists.
    pub fn learner(&mut self, status: i32, ran: Duration, max: u32, resumable: bool) -> Verdict {
        if ran >= STABLE {
            self.in_row = 0;
        }
        if status > 128 && resumable && self.in_row < max {
            self.next()
        } else if status == 0 {
            Verdict::Done
        } else {
            Verdict::Fatal { reason: format!("learner failed (exit {status})"), status }
        }
    }

    fn next(&mut self) -> Verdict {
        let after = backoff(self.in_row);
        self.in_row += 1;
        Verdict::Restart { after, n: self.in_row }
    }
}

/// Seconds as the messages print them: `0.5s`, `8.0s`.
pub fn in_s(d: Duration) -> String {
    format!("{}.{}s", d.as_millis() / 1000, d.as_millis() % 1000 / 100)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHORT: Duration = Duration::from_secs(1);

    #[test]
    fn backoff_doubles_from_half_a_second_to_eight() {
        let ms: Vec<u128> = (0..7).map(|n| backoff(n).as_millis()).collect();
        assert_eq!(ms, [500, 1000, 2000, 4000, 8000, 8000, 8000]);
        assert_eq!(in_s(backoff(0)), "0.5s");
        assert_eq!(in_s(backoff(9)), "8.0s");
    }

    #[test]
    fn an_actor_is_restarted_with_backoff_until_the_limit() {
        let mut r = Restarts::default();
        for n in 1..=3 {
            assert_eq!(r.actor(1, 137, SHORT, 3), Verdict::Restart { after: backoff(n - 1), n });
        }
        let v = r.actor(1, 137, SHORT, 3);
        assert!(
            matches!(&v, Verdict::Fatal { status: 1, reason } if reason.contains("after 3 restart(s) in a row")),
            "{v:?}"
        );
    }

    #[test]
    fn a_process_that_ran_a_minute_starts_a_fresh_count() {
        let mut r = Restarts::default();
        r.actor(0, 1, SHORT, 2);
        r.actor(0, 1, SHORT, 2);
        assert_eq!(r.actor(0, 1, STABLE, 2), Verdict::Restart { after: backoff(0), n: 1 });
        let mut l = Restarts::default();
        l.learner(137, SHORT, 1, true);
        assert_eq!(l.learner(137, STABLE, 1, true), Verdict::Restart { after: backoff(0), n: 1 });
    }

    #[test]
    fn a_clean_exit_is_done_and_a_refusal_is_fatal() {
        let mut r = Restarts::default();
        assert_eq!(r.actor(0, 0, SHORT, 5), Verdict::Done);
        for status in [2, 3] {
            assert!(matches!(r.actor(0, status, SHORT, 5), Verdict::Fatal { status: s, .. } if s == status));
        }
        assert_eq!(r.in_row, 0, "neither counts as a restart");
    }

    #[test]
    fn the_learner_is_resumed_only_when_killed_and_resumable() {
        let mut r = Restarts::default();
        assert_eq!(r.learner(137, SHORT, 5, true), Verdict::Restart { after: backoff(0), n: 1 });
        assert_eq!(r.learner(0, SHORT, 5, true), Verdict::Done);
        assert!(matches!(r.learner(137, SHORT, 5, false), Verdict::Fatal { status: 137, .. }));
        assert!(matches!(r.learner(1, SHORT, 5, true), Verdict::Fatal { status: 1, .. }), "a failure, not a kill");
        let mut r = Restarts::default();
        assert!(matches!(r.learner(137, SHORT, 0, true), Verdict::Fatal { .. }), "--max-restarts 0");
    }

    #[test]
    fn statuses_read_as_a_shell_reads_them() {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(shell_status(std::process::ExitStatus::from_raw(9)), 137);
        assert_eq!(shell_status(std::process::ExitStatus::from_raw(3 << 8)), 3);
    }
}
