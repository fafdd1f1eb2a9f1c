//! Checks on what another process sends: every transition batch is untrusted input.
//!
//! Batches reach the learner from actor processes, and through the zenoh bridge from
//! other machines. Nothing in them may crash the learner, make it allocate without
//! bound, index outside its buffers, or poison training with non-finite numbers. Three
//! layers of checks, each a pure function of what came and what came before:
//!
//! - [`check_batch`]: the header alone: protocol, incarnation, `count`, flags, the
//!   actor index against the slot it came on and the run's slots, `sent_total`.
//! - [`check_transition`]: one transition alone: actor index as the batch's, action
//!   within the action count, finite state / next state / reward, a finite priority
//!   ≥ 0, ε a probability,
//!   0/1 flags, the step within the time limit and truncation exactly at it.
//! - [`Stream`]: one actor process's transitions in order: each follows the one before
//!   (same episode and the next step from the state the last one ended in, or after an
//!   episode's last step the next episode's step 0); after a gap (a lost batch or a
//!   refused transition) only that episode and step move forward.
//!
//! A refusal is a [`Malformed`] that says what was wrong and what was expected.

use crate::wire::{Batch, BATCH_FINAL, MAX_SEND_BATCH, PROTOCOL_VERSION};
use shared::transition::{record_words, Transition};

/// What the environment allows, which the checks hold transitions to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rules {
    /// Floats of an observation: every batch's records must have exactly this many.
    pub obs_dim: usize,
    /// Discrete actions: valid actions are `0..actions`.
    pub actions: usize,
    /// Steps after which an episode is truncated.
    pub time_limit: u32,
    /// Environments per actor: valid `Transition::env` values are `0..envs`.
    pub envs: usize,
}

impl Rules {
    /// CartPole-v1's: 4 observations, 2 actions, 500 steps.
    pub const CARTPOLE: Rules = Rules::of(&shared::cartpole::SPEC);

    /// `env`'s, for actors of one environment each.
    pub const fn of(env: &shared::env::EnvSpec) -> Self {
        Rules { obs_dim: env.obs_dim, actions: env.num_actions, time_limit: env.time_limit, envs: 1 }
    }

    /// The rules of the run whose learner published `cfg` (its env's spec and envs per actor).
    pub fn of_config(cfg: &crate::wire::WireConfig) -> Self {
        Rules {
            obs_dim: cfg.obs_dim as usize,
            actions: cfg.num_actions as usize,
            time_limit: cfg.time_limit,
            envs: cfg.envs.max(1) as usize,
        }
    }

    /// These rules for actors of `envs` environments each.
    pub const fn with_envs(self, envs: usize) -> Self {
        Rules { envs, ..self }
    }
}

/// Why a batch or a transition was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Malformed {
    /// The sender speaks another protocol version.
    #[error("protocol version {got}, expected {PROTOCOL_VERSION}")]
    Protocol {
        /// The batch's version.
        got: u32,
    },
    /// Incarnation 0 (a real process draws a nonzero one).
    #[error("incarnation 0, expected a nonzero process id")]
    NoIncarnation,
    /// More transitions than a batch holds.
    #[error("count {count}, expected at most {MAX_SEND_BATCH}")]
    Count {
        /// The batch's count.
        count: u32,
    },
    /// Flag bits this protocol does not define.
    #[error("flags {flags:#x}, expected only BATCH_FINAL ({BATCH_FINAL:#x})")]
    Flags {
        /// The batch's flags.
        flags: u32,
    },
    /// The batch names another actor than the slot it came on.
    #[error("actor {actor} on actor slot {slot}, expected the slot's index (of {slots} slots)")]
    Slot {
        /// The index the batch names.
        actor: u32,
        /// The slot it came on.
        slot: usize,
        /// Slots of the run.
        slots: usize,
    },
    /// `sent_total` cannot include this batch's transitions.
    #[error("sent_total {sent_total} below this batch's count {count}")]
    SentTotal {
        /// The batch's `sent_total`.
        sent_total: u64,
        /// The batch's count.
        count: u32,
    },
    /// A `seq` at or before one taken in already (a replay of old batches).
    #[error("seq {seq}, expected {expected} or later")]
    Seq {
        /// The batch's seq.
        seq: u64,
        /// The next seq of this process.
        expected: u64,
    },
    /// `sent_total` disagrees with the batches taken in before it.
    #[error("sent_total {sent_total}, expected {expected} ({what})")]
    Books {
        /// The batch's `sent_total`.
        sent_total: u64,
        /// What the books allow.
        expected: u64,
        /// `exactly` (no batch missing before it), `at least` or `at most` (after a gap).
        what: &'static str,
    },
    /// A transition names another actor than its batch.
    #[error("transition of actor {actor} in a batch of actor {batch}")]
    Actor {
        /// The transition's actor.
        actor: u32,
        /// The batch's.
        batch: u32,
    },
    /// An action outside the action space.
    #[error("action {action}, expected 0..{actions}")]
    Action {
        /// The transition's action.
        action: u8,
        /// The number of actions.
        actions: usize,
    },
    /// NaN or infinity where a finite number belongs.
    #[error("non-finite {field}")]
    NonFinite {
        /// `state`, `next_state`, `reward`, `priority` or `epsilon`.
        field: &'static str,
    },
    /// A batch of observations of another size than the run's (another env's, or garbage).
    #[error("observations of {got} floats, expected the run's {expected}")]
    ObsDim {
        /// The size the batch claims.
        got: usize,
        /// The run's.
        expected: usize,
    },
    /// A payload too short for the records the header claims.
    #[error(
        "a payload of {words} words for {count} records of {obs_dim}-float observations, expected a whole number of \
         {}-word records, at least {}",
        record_words(*obs_dim),
        *count as usize * record_words(*obs_dim)
    )]
    Payload {
        /// Words in the payload.
        words: usize,
        /// Records claimed.
        count: u32,
        /// Floats per observation claimed.
        obs_dim: usize,
    },
    /// A negative replay priority.
    #[error("priority {0}, expected a finite number >= 0")]
    Priority(f32),
    /// ε outside [0, 1].
    #[error("epsilon {0}, expected a probability in [0, 1]")]
    Epsilon(f32),
    /// A flag byte that is neither 0 nor 1.
    #[error("{field} = {value}, expected 0 or 1")]
    Flag {
        /// `terminated` or `truncated`.
        field: &'static str,
        /// Its value.
        value: u8,
    },
    /// A step at or beyond the time limit, or truncation away from it.
    #[error("step {step} with truncated = {truncated}, expected steps 0..{limit} truncated exactly at the last")]
    Step {
        /// The step in its episode.
        step: u32,
        /// Its truncated flag.
        truncated: u8,
        /// The time limit.
        limit: u32,
    },
    /// The transition does not follow the one before it of the same process.
    #[error("episode {episode} step {step} after episode {last_episode} step {last_step}{how}, expected {expected}")]
    Continuity {
        /// The transition's episode.
        episode: u64,
        /// Its step.
        step: u32,
        /// The last accepted transition's episode.
        last_episode: u64,
        /// Its step.
        last_step: u32,
        /// `" (its last)"` when that one ended its episode, else empty.
        how: &'static str,
        /// What would have followed.
        expected: String,
    },
    /// The state is not the state the previous transition ended in.
    #[error("episode {episode} step {step}: state is not the previous step's next_state")]
    StateJump {
        /// The transition's episode.
        episode: u64,
        /// Its step.
        step: u32,
    },
    /// A transition names an env its actor does not have.
    #[error("env {env}, expected one of the actor's {envs} (--envs-per-actor)")]
    Env {
        /// Its env.
        env: u8,
        /// Envs per actor.
        envs: usize,
    },
    /// The first transition of a process is not an episode's first step.
    #[error("a process's first transition at step {step}, expected step 0 (processes start on a fresh episode)")]
    FirstStep {
        /// Its step.
        step: u32,
    },
}

/// Checks batch `b`'s header as it came on slot `slot` of a run with `slots` slots
/// and observations of `obs_dim` floats, and that its payload holds the records it
/// claims; returns its transitions.
pub fn check_batch<'a>(
    b: &Batch<'a>,
    slot: usize,
    slots: usize,
    obs_dim: usize,
) -> Result<impl ExactSizeIterator<Item = Transition<'a>> + 'a, Malformed> {
    let h = b.header;
    if h.protocol != PROTOCOL_VERSION {
        return Err(Malformed::Protocol { got: h.protocol });
    }
    if h.incarnation == 0 {
        return Err(Malformed::NoIncarnation);
    }
    if h.count as usize > MAX_SEND_BATCH {
        return Err(Malformed::Count { count: h.count });
    }
    if h.obs_dim as usize != obs_dim {
        return Err(Malformed::ObsDim { got: h.obs_dim as usize, expected: obs_dim });
    }
    // Records of another size than claimed leave a payload that is no whole number of them.
    let whole = b.records.len().is_multiple_of(record_words(obs_dim));
    let Some(items) = b.transitions().filter(|_| whole) else {
        return Err(Malformed::Payload { words: b.records.len(), count: h.count, obs_dim });
    };
    if h.flags & !BATCH_FINAL != 0 {
        return Err(Malformed::Flags { flags: h.flags });
    }
    if h.actor as usize != slot || slot >= slots {
        return Err(Malformed::Slot { actor: h.actor, slot, slots });
    }
    if h.sent_total < u64::from(h.count) {
        return Err(Malformed::SentTotal { sent_total: h.sent_total, count: h.count });
    }
    Ok(items)
}

/// Whether every float of `obs` is finite: one pass of bit tests without branches (it
/// runs twice for every transition taken in; loops that stop at the first bad value
/// cost the collect rate 6%).
fn all_finite(obs: &[f32]) -> bool {
    fn pass(obs: &[f32]) -> bool {
        !obs.iter().fold(false, |bad, v| bad | (v.to_bits() & 0x7f80_0000 == 0x7f80_0000))
    }
    fn fixed<const N: usize>(obs: &[f32]) -> bool {
        <&[f32; N]>::try_from(obs)
            .is_ok_and(|o| !o.iter().fold(false, |b, v| b | (v.to_bits() & 0x7f80_0000 == 0x7f80_0000)))
    }
    // The built-in envs' sizes as fixed-size passes (unrolled, as protocol 5's 8-float
    // pass was); any other size in one loop.
    match obs.len() {
        2 => fixed::<2>(obs),
        4 => fixed::<4>(obs),
        6 => fixed::<6>(obs),
        _ => pass(obs),
    }
}

/// Checks one transition of a batch of actor `actor` on its own.
pub fn check_transition(t: &Transition, actor: u32, rules: Rules) -> Result<(), Malformed> {
    if t.actor != actor {
        return Err(Malformed::Actor { actor: t.actor, batch: actor });
    }
    if usize::from(t.env) >= rules.envs {
        return Err(Malformed::Env { env: t.env, envs: rules.envs });
    }
    if usize::from(t.action) >= rules.actions {
        return Err(Malformed::Action { action: t.action, actions: rules.actions });
    }
    for (field, obs) in [("state", t.state), ("next_state", t.next_state)] {
        if obs.len() != rules.obs_dim {
            return Err(Malformed::ObsDim { got: obs.len(), expected: rules.obs_dim });
        }
        if !all_finite(obs) {
            return Err(Malformed::NonFinite { field });
        }
    }
    if !t.reward.is_finite() {
        return Err(Malformed::NonFinite { field: "reward" });
    }
    if !(t.priority.is_finite() && t.priority >= 0.0) {
        return Err(if t.priority.is_finite() {
            Malformed::Priority(t.priority)
        } else {
            Malformed::NonFinite { field: "priority" }
        });
    }
    if !(0.0..=1.0).contains(&t.epsilon) {
        return Err(if t.epsilon.is_nan() {
            Malformed::NonFinite { field: "epsilon" }
        } else {
            Malformed::Epsilon(t.epsilon)
        });
    }
    for (field, value) in [("terminated", t.terminated), ("truncated", t.truncated)] {
        if value > 1 {
            return Err(Malformed::Flag { field, value });
        }
    }
    let at_limit = t.step.checked_add(1) == Some(rules.time_limit);
    if t.step >= rules.time_limit || at_limit != (t.truncated == 1) {
        return Err(Malformed::Step { step: t.step, truncated: t.truncated, limit: rules.time_limit });
    }
    Ok(())
}

/// The last transition taken in of a process, as far as continuity needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Last {
    episode: u64,
    step: u32,
    ended: bool,
}

/// An observation kept between transitions: up to [`LastObs::INLINE`] floats (every
/// built-in env's) in place, larger ones in a buffer allocated once and reused.
#[derive(Debug, Clone, Default, PartialEq)]
struct LastObs {
    inline: [f32; LastObs::INLINE],
    len: usize,
    heap: Vec<f32>,
}

impl LastObs {
    const INLINE: usize = 8;

    fn set(&mut self, obs: &[f32]) {
        self.len = obs.len();
        if obs.len() <= Self::INLINE {
            // A short loop, no call: this runs for every transition taken in.
            for (d, s) in self.inline.iter_mut().zip(obs) {
                *d = *s;
            }
        } else {
            self.heap.clear();
            self.heap.extend_from_slice(obs);
        }
    }

    fn get(&self) -> &[f32] {
        if self.len <= Self::INLINE {
            &self.inline[..self.len]
        } else {
            &self.heap
        }
    }
}

/// One actor process's transition stream: whether each transition follows the last
/// one taken in. Its one buffer (the last `next_state`) is allocated at the first
/// transition and reused after.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stream {
    last: Option<Last>,
    /// The last transition's `next_state`.
    next_state: LastObs,
    /// Something between `last` and the next transition is missing (a lost batch, a
    /// refused transition): only monotonicity can be checked across it.
    gap: bool,
}

impl Stream {
    /// Marks that transitions went missing before the next one (a lost batch).
    pub fn gap(&mut self) {
        self.gap = true;
    }

    /// Checks `t` (already passed [`check_transition`]) against the stream and, if it
    /// follows, takes it as the last one. A refused transition leaves a gap.
    pub fn admit(&mut self, t: &Transition) -> Result<(), Malformed> {
        let verdict = self.follows(t);
        match verdict {
            Ok(()) => {
                self.last = Some(Last { episode: t.episode, step: t.step, ended: t.is_last() });
                self.next_state.set(t.next_state);
                self.gap = false;
            }
            Err(_) => self.gap = true,
        }
        verdict
    }

    fn follows(&self, t: &Transition) -> Result<(), Malformed> {
        let Some(last) = self.last else {
            // A process starts on a fresh episode (`Actor::new`, `Actor::rejoin`); a
            // gap before its first transition (a lost seq 0) allows any start.
            return if t.step == 0 || self.gap { Ok(()) } else { Err(Malformed::FirstStep { step: t.step }) };
        };
        let continuity = |expected: String| Malformed::Continuity {
            episode: t.episode,
            step: t.step,
            last_episode: last.episode,
            last_step: last.step,
            how: if last.ended { " (its last)" } else { "" },
            expected,
        };
        if self.gap {
            let later = t.episode > last.episode || (t.episode == last.episode && t.step > last.step && !last.ended);
            return if later { Ok(()) } else { Err(continuity("a later episode or step".into())) };
        }
        if last.ended {
            let next = last.episode.checked_add(1);
            return if t.step == 0 && Some(t.episode) == next {
                Ok(())
            } else {
                Err(continuity(format!("episode {} step 0", last.episode.wrapping_add(1))))
            };
        }
        if t.episode != last.episode || t.step != last.step + 1 {
            return Err(continuity(format!("episode {} step {}", last.episode, last.step + 1)));
        }
        if t.state != self.next_state.get() {
            return Err(Malformed::StateJump { episode: t.episode, step: t.step });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{BatchHeader, OwnedBatch};
    use shared::transition::TransitionMeta;

    /// An observation that lives as long as the test.
    fn obs(v: &[f32]) -> &'static [f32] {
        Box::leak(v.to_vec().into_boxed_slice())
    }

    fn t(episode: u64, step: u32, last: bool) -> Transition<'static> {
        let x = step as f32 * 0.01;
        let meta = TransitionMeta {
            episode,
            step,
            actor: 3,
            reward: 1.0,
            epsilon: 0.1,
            action: 1,
            terminated: u8::from(last),
            ..Default::default()
        };
        Transition { meta, state: obs(&[x; 4]), next_state: obs(&[x + 0.01; 4]) }
    }

    /// `t` with its meta changed by `f`.
    fn with(mut t: Transition<'static>, f: impl FnOnce(&mut TransitionMeta)) -> Transition<'static> {
        f(&mut t.meta);
        t
    }

    fn batch(count: u32) -> OwnedBatch {
        let header = BatchHeader { actor: 3, incarnation: 9, sent_total: u64::from(count), ..Default::default() };
        let mut b = OwnedBatch::new(header, 4);
        for k in 0..count {
            b.push(&t(0, k, false));
        }
        b
    }

    /// An env beyond the run's envs per actor is refused by name; one within passes.
    #[test]
    fn an_env_the_actor_does_not_have_is_refused() {
        let x = with(t(0, 0, false), |m| m.env = 3);
        let four = Rules::CARTPOLE.with_envs(4);
        assert_eq!(check_transition(&x, 3, four), Ok(()));
        let e = check_transition(&x, 3, Rules::CARTPOLE).unwrap_err();
        assert_eq!(e, Malformed::Env { env: 3, envs: 1 });
        assert!(e.to_string().contains("env 3") && e.to_string().contains("--envs-per-actor"), "{e}");
    }

    #[test]
    fn headers_are_checked_field_by_field() {
        let good = batch(2);
        assert_eq!(check_batch(&good.view(), 3, 6, 4).map(|t| t.len()), Ok(2));
        let h = good.header;
        let bad = [
            (BatchHeader { protocol: 1, ..h }, Malformed::Protocol { got: 1 }),
            (BatchHeader { incarnation: 0, ..h }, Malformed::NoIncarnation),
            (BatchHeader { count: 65, ..h }, Malformed::Count { count: 65 }),
            (BatchHeader { obs_dim: 6, ..h }, Malformed::ObsDim { got: 6, expected: 4 }),
            (BatchHeader { count: 3, sent_total: 3, ..h }, Malformed::Payload { words: 18, count: 3, obs_dim: 4 }),
            (BatchHeader { flags: 6, ..h }, Malformed::Flags { flags: 6 }),
            (BatchHeader { actor: 4_000_000_000, ..h }, Malformed::Slot { actor: 4_000_000_000, slot: 3, slots: 6 }),
            (BatchHeader { sent_total: 1, ..h }, Malformed::SentTotal { sent_total: 1, count: 2 }),
        ];
        for (header, why) in bad {
            let b = Batch { header: &header, records: &good.records };
            assert_eq!(check_batch(&b, 3, 6, 4).err(), Some(why));
        }
        // The slot itself beyond the run's slots.
        assert!(matches!(check_batch(&batch(1).view(), 3, 3, 4).err(), Some(Malformed::Slot { .. })));
        let e = Malformed::Payload { words: 18, count: 3, obs_dim: 4 }.to_string();
        assert!(e.contains("a whole number of 9-word records, at least 27"), "{e}");
        // Records of six floats under a header that claims four: no whole number of records.
        let mut six = OwnedBatch::new(h, 6);
        six.push(&Transition { state: obs(&[0.5; 6]), next_state: obs(&[0.5; 6]), ..t(0, 0, false) });
        six.push(&Transition { state: obs(&[0.5; 6]), next_state: obs(&[0.5; 6]), ..t(0, 1, false) });
        let claims_four = BatchHeader { obs_dim: 4, ..six.header };
        let b = Batch { header: &claims_four, records: &six.records };
        assert_eq!(check_batch(&b, 3, 6, 4).err(), Some(Malformed::Payload { words: 22, count: 2, obs_dim: 4 }));
    }

    /// Acrobot's rules: six observation floats and three actions pass, a seventh float
    /// and a fourth action do not; CartPole's refuse a six-float observation.
    #[test]
    fn rules_follow_the_env() {
        let acro = Rules::of(&shared::acrobot::SPEC);
        assert_eq!((acro.obs_dim, acro.actions, acro.time_limit), (6, 3, 500));
        let six =
            Transition { state: obs(&[0.5; 6]), next_state: obs(&[0.5; 6]), ..with(t(0, 5, false), |m| m.action = 2) };
        assert_eq!(check_transition(&six, 3, acro), Ok(()));
        let cartpole = check_transition(&with(six, |m| m.action = 1), 3, Rules::CARTPOLE);
        assert_eq!(cartpole, Err(Malformed::ObsDim { got: 6, expected: 4 }));
        let seven = Transition { state: obs(&[0.5; 7]), ..six };
        assert_eq!(check_transition(&seven, 3, acro), Err(Malformed::ObsDim { got: 7, expected: 6 }));
        assert!(matches!(check_transition(&with(six, |m| m.action = 3), 3, acro), Err(Malformed::Action { .. })));
        let car = Rules::of(&shared::mountain_car::SPEC);
        assert_eq!((car.obs_dim, car.actions, car.time_limit), (2, 3, 200));
    }

    #[test]
    fn transitions_are_checked_field_by_field() {
        let r = Rules::CARTPOLE;
        assert_eq!(check_transition(&t(0, 5, false), 3, r), Ok(()));
        let cases: Vec<(Transition, &str)> = vec![
            (with(t(0, 5, false), |m| m.actor = 2), "actor 2"),
            (with(t(0, 5, false), |m| m.action = 7), "action 7, expected 0..2"),
            (Transition { state: obs(&[0.0, f32::NAN, 0.0, 0.0]), ..t(0, 5, false) }, "non-finite state"),
            (Transition { next_state: obs(&[f32::INFINITY; 4]), ..t(0, 5, false) }, "non-finite next_state"),
            (with(t(0, 5, false), |m| m.reward = f32::NEG_INFINITY), "non-finite reward"),
            (
                Transition { state: obs(&[0.0, 0.0, 0.0, 0.0, 0.5]), ..t(0, 5, false) },
                "observations of 5 floats, expected the run's 4",
            ),
            (Transition { next_state: obs(&[1.0; 8]), ..t(0, 5, false) }, "observations of 8 floats"),
            (with(t(0, 5, false), |m| m.priority = -1.0), "priority -1, expected a finite number >= 0"),
            (with(t(0, 5, false), |m| m.priority = f32::NAN), "non-finite priority"),
            (with(t(0, 5, false), |m| m.epsilon = 1.5), "epsilon 1.5"),
            (with(t(0, 5, false), |m| m.epsilon = f32::NAN), "non-finite epsilon"),
            (with(t(0, 5, false), |m| m.terminated = 2), "terminated = 2"),
            (t(0, 500, false), "step 500"),
            (with(t(0, 5, false), |m| m.truncated = 1), "step 5 with truncated = 1"),
            (t(0, 499, false), "step 499 with truncated = 0"),
        ];
        for (x, needle) in cases {
            let e = check_transition(&x, 3, r).unwrap_err().to_string();
            assert!(e.contains(needle), "{e} should say {needle}");
        }
        assert_eq!(check_transition(&with(t(0, 499, false), |m| m.truncated = 1), 3, r), Ok(()));
    }

    #[test]
    fn a_stream_follows_steps_episodes_and_states() {
        let mut s = Stream::default();
        assert!(matches!(s.admit(&t(0, 3, false)), Err(Malformed::FirstStep { step: 3 })));
        let mut s = Stream::default();
        s.admit(&t(0, 0, false)).unwrap();
        s.admit(&t(0, 1, false)).unwrap();
        // A skipped step, a repeated one, another episode mid-way: refused.
        let mut skip = s.clone();
        assert!(matches!(skip.admit(&t(0, 3, false)), Err(Malformed::Continuity { .. })));
        let mut again = s.clone();
        assert!(again.admit(&t(0, 1, false)).is_err());
        let mut other = s.clone();
        assert!(other.admit(&t(1, 2, false)).is_err());
        // A state that is not where the last step ended.
        let mut jump = s.clone();
        let moved = Transition { state: obs(&[9.0; 4]), ..t(0, 2, false) };
        assert_eq!(jump.admit(&moved), Err(Malformed::StateJump { episode: 0, step: 2 }));
        s.admit(&t(0, 2, true)).unwrap();
        // After an episode's last step: the next episode's step 0 only.
        let mut wrong = s.clone();
        assert!(wrong.admit(&t(2, 0, false)).is_err());
        assert!(s.clone().admit(&t(0, 3, false)).is_err());
        s.admit(&t(1, 0, false)).unwrap();
    }

    #[test]
    fn after_a_gap_only_monotonicity_holds_and_then_the_stream_resyncs() {
        let mut s = Stream::default();
        s.admit(&t(4, 0, false)).unwrap();
        s.admit(&t(4, 1, false)).unwrap();
        s.gap();
        // Backwards is refused even across a gap (and the gap stays).
        assert!(s.admit(&t(4, 1, false)).is_err());
        assert!(s.admit(&t(3, 9, false)).is_err());
        // A later step of the same episode, with any state, is taken...
        s.admit(&Transition { state: obs(&[5.0; 4]), ..t(4, 7, false) }).unwrap();
        // ...and from there exact continuity is required again.
        assert!(s.admit(&t(4, 9, false)).is_err());
        s.admit(&t(5, 0, false)).unwrap();
        // A refused transition leaves a gap of its own.
        let mut r = Stream::default();
        r.admit(&t(0, 0, false)).unwrap();
        assert!(r.admit(&t(0, 5, false)).is_err());
        r.admit(&t(0, 6, false)).unwrap();
    }
}
