//! Flow control by credit, both sides of it.
//!
//! An actor process may have at most `window` transitions sent (or being written)
//! beyond the highest `sent_total` the learner has acknowledged to its incarnation in
//! [`Control`](crate::wire::Control). The learner acknowledges only what it took in,
//! and takes in only as fast as its replay ratio allows, so a fast actor blocks
//! instead of overrunning the queues: nothing is dropped by design.
//!
//! Wake-ups cost system calls and context switches, so both sides send as few as
//! the protocol allows:
//!
//! - the actor ([`Window`]) wakes the learner once half its window is used since the
//!   learner's last acknowledgement (not per batch: the learner polls its queues at
//!   least every millisecond anyway), when it runs out of credit, and with its final
//!   batch; once per acknowledgement at most;
//! - the learner ([`credit_due`]) hands credit back to an actor once it has taken in
//!   half a window more than it last acknowledged, or at once to a new incarnation.

/// The actor's side: its credit window and when to wake the learner.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Window {
    window: u64,
    sent_total: u64,
    in_batch: u64,
    acked: u64,
    /// `acked` when the learner was last woken (`None`: not since `acked` changed).
    woken_at: Option<u64>,
}

/// The part of a credit `window` an actor uses: a whole number of `send_batch`es (when
/// the window holds one), so that it runs out of credit exactly at a batch's end and
/// never has to send a partial batch to wake the learner in the steady state.
pub fn usable_window(window: u64, send_batch: u64) -> u64 {
    if send_batch > 0 && window >= send_batch {
        window - window % send_batch
    } else {
        window
    }
}

impl Window {
    /// A fresh incarnation's window of `window` transitions, nothing sent.
    pub fn new(window: u64) -> Self {
        Self { window, sent_total: 0, in_batch: 0, acked: 0, woken_at: None }
    }

    /// Transitions sent by this incarnation.
    pub fn sent_total(&self) -> u64 {
        self.sent_total
    }

    /// Transitions in the batch being written.
    pub fn in_batch(&self) -> u64 {
        self.in_batch
    }

    /// The learner's last acknowledgement this actor has seen.
    pub fn acked(&self) -> u64 {
        self.acked
    }

    /// The batch being written now holds `n` transitions.
    pub fn written(&mut self, n: usize) {
        self.in_batch = n as u64;
    }

    /// Transitions sent or being written.
    pub fn outstanding(&self) -> u64 {
        self.sent_total + self.in_batch
    }

    /// Whether the window is used up (the actor must wait for credit).
    pub fn out_of_credit(&self) -> bool {
        !self.has_room(1)
    }

    /// Whether `n` more transitions fit in the window (an actor with `n` environments
    /// steps them all or none).
    pub fn has_room(&self, n: u64) -> bool {
        self.outstanding().saturating_add(n) <= self.acked.saturating_add(self.window)
    }

    /// The batch being written goes out (`last`: the final batch): returns the
    /// `sent_total` its header carries and whether to wake the learner.
    pub fn send(&mut self, last: bool) -> (u64, bool) {
        self.sent_total += self.in_batch;
        self.in_batch = 0;
        let half_used = self.sent_total >= self.acked + self.window / 2;
        let wake = last || (half_used && self.woken_at != Some(self.acked));
        if wake {
            self.woken_at = Some(self.acked);
        }
        (self.sent_total, wake)
    }

    /// Out of credit with nothing to send: whether to wake the learner (once per
    /// acknowledgement), so it sees this actor waiting.
    pub fn wake_when_blocked(&mut self) -> bool {
        let wake = self.woken_at != Some(self.acked);
        self.woken_at = Some(self.acked);
        wake
    }

    /// The learner acknowledged `acked` transitions of this incarnation.
    pub fn acknowledge(&mut self, acked: u64) {
        if acked != self.acked {
            self.acked = acked;
            self.woken_at = None;
        }
    }
}

/// The learner's side: whether actor slot's credit is due to be published, given
/// its current process (`incarnation`, transitions taken in) and what control last
/// said to the slot (`published`: incarnation, acknowledged).
pub fn credit_due(current: (u64, u64), published: (u64, u64), half_window: u64) -> bool {
    current.0 != published.0 || current.1 >= published.1.saturating_add(half_window)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_usable_window_is_whole_batches() {
        assert_eq!(usable_window(150, 16), 144);
        assert_eq!(usable_window(128, 16), 128);
        assert_eq!(usable_window(10, 16), 10, "a window below a batch is used whole");
        // Filled batch by batch, the window runs out exactly at a batch's end.
        let mut w = Window::new(usable_window(150, 16));
        let mut partial = 0;
        while !w.out_of_credit() {
            for k in 1..=16 {
                w.written(k);
            }
            let (_, _) = w.send(false);
            partial += u64::from(!w.sent_total().is_multiple_of(16));
        }
        assert_eq!((w.sent_total(), partial), (144, 0));
    }

    /// Writes and sends batches of `n` until `count` went out; returns the wake-ups.
    fn send_batches(w: &mut Window, n: usize, count: usize) -> Vec<bool> {
        (0..count)
            .map(|_| {
                w.written(n);
                w.send(false).1
            })
            .collect()
    }

    #[test]
    fn the_learner_is_woken_once_half_the_window_is_used() {
        let mut w = Window::new(64);
        // 16 per batch: sent 16, 32 (half), 48, 64.
        assert_eq!(send_batches(&mut w, 16, 4), [false, true, false, false]);
        assert!(w.out_of_credit());
        // Blocked: the learner was woken for this acknowledgement already.
        assert!(!w.wake_when_blocked());
        // Credit for 40: half a window beyond 40 is 72, reached by the first send.
        w.acknowledge(40);
        assert!(!w.out_of_credit());
        assert_eq!(send_batches(&mut w, 8, 2), [true, false]);
        assert_eq!((w.sent_total(), w.acked()), (80, 40));
        // The same acknowledgement again changes nothing.
        w.acknowledge(40);
        assert_eq!(send_batches(&mut w, 8, 1), [false]);
    }

    #[test]
    fn a_blocked_actor_wakes_the_learner_once_per_acknowledgement() {
        let mut w = Window::new(8);
        w.written(8);
        assert!(w.out_of_credit(), "a batch being written counts against the window");
        assert!(!w.has_room(1) && w.has_room(0));
        assert_eq!(w.send(false), (8, true));
        assert!(!w.wake_when_blocked());
        w.acknowledge(4);
        w.written(4);
        assert!(w.out_of_credit());
        // Half used since the acknowledgement: wake with the send.
        assert_eq!(w.send(false), (12, true));
        w.acknowledge(8);
        assert!(w.wake_when_blocked());
        assert!(!w.wake_when_blocked());
    }

    #[test]
    fn the_final_batch_always_wakes_the_learner() {
        let mut w = Window::new(1000);
        w.written(1);
        assert_eq!(w.send(false), (1, false));
        assert_eq!(w.send(true), (1, true), "an empty final batch carries the total");
        assert_eq!(w.send(true), (1, true));
    }

    #[test]
    fn credit_is_due_at_half_a_window_or_for_a_new_incarnation() {
        assert!(!credit_due((5, 100), (5, 90), 16));
        assert!(credit_due((5, 106), (5, 90), 16));
        assert!(credit_due((6, 0), (5, 90), 16));
    }
}
