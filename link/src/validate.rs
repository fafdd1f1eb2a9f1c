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

use crate::wire::{TransitionBatch, BATCH_FINAL, MAX_SEND_BATCH, PROTOCOL_VERSION};
use shared::env::{Obs, MAX_OBS_DIM};
use shared::transition::Transition;

/// What the environment allows, which the checks hold transitions to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rules {
    /// Floats of an observation: the rest of [`shared::env::Obs`] must be 0.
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
    /// An observation with values past the env's observation size (another env's, or garbage).
    #[error("{field}[{index}] is not 0, expected an observation of {obs_dim} floats padded with zeros")]
    Padding {
        /// `state` or `next_state`.
        field: &'static str,
        /// The first nonzero entry past the observation.
        index: usize,
        /// The env's observation size.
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

/// Checks batch `b`'s header as it came on slot `slot` of a run with `slots` slots;
/// returns its transitions.
pub fn check_batch(b: &TransitionBatch, slot: usize, slots: usize) -> Result<&[Transition], Malformed> {
    if b.protocol != PROTOCOL_VERSION {
        return Err(Malformed::Protocol { got: b.protocol });
    }
    if b.incarnation == 0 {
        return Err(Malformed::NoIncarnation);
    }
    let items = b.transitions().ok_or(Malformed::Count { count: b.count })?;
    if b.flags & !BATCH_FINAL != 0 {
        return Err(Malformed::Flags { flags: b.flags });
    }
    if b.actor as usize != slot || slot >= slots {
        return Err(Malformed::Slot { actor: b.actor, slot, slots });
    }
    if b.sent_total < u64::from(b.count) {
        return Err(Malformed::SentTotal { sent_total: b.sent_total, count: b.count });
    }
    Ok(items)
}

/// Per observation size `d`, the bits that must be 0 in each float of an observation:
/// none in the first `d`, every bit but the sign in the padding (±0 pass).
const PADDING: [[u32; MAX_OBS_DIM]; MAX_OBS_DIM + 1] = {
    let mut m = [[0u32; MAX_OBS_DIM]; MAX_OBS_DIM + 1];
    let mut d = 0;
    while d <= MAX_OBS_DIM {
        let mut i = d;
        while i < MAX_OBS_DIM {
            m[d][i] = 0x7fff_ffff;
            i += 1;
        }
        d += 1;
    }
    m
};

/// An observation's floats all finite, and those past `obs_dim` (the padding) 0. A
/// fixed-size pass of bit tests without branches: it runs twice for every transition
/// taken in (loops that stop at the first bad value cost the collect rate 6%).
fn check_obs(field: &'static str, obs: &Obs, obs_dim: usize) -> Result<(), Malformed> {
    let pad = &PADDING[obs_dim.min(MAX_OBS_DIM)];
    let (mut non_finite, mut padding) = (false, 0u32);
    for (v, m) in obs.iter().zip(pad) {
        let bits = v.to_bits();
        non_finite |= bits & 0x7f80_0000 == 0x7f80_0000;
        padding |= bits & m;
    }
    if padding != 0 {
        let index = obs.iter().zip(pad).position(|(v, m)| v.to_bits() & m != 0).unwrap_or(0);
        return Err(Malformed::Padding { field, index, obs_dim });
    }
    if non_finite {
        return Err(Malformed::NonFinite { field });
    }
    Ok(())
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
    for (field, obs) in [("state", &t.state), ("next_state", &t.next_state)] {
        check_obs(field, obs, rules.obs_dim)?;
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
    next_state: shared::env::Obs,
}

/// One actor process's transition stream: whether each transition follows the last
/// one taken in. Fixed size, no allocation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stream {
    last: Option<Last>,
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
                self.last =
                    Some(Last { episode: t.episode, step: t.step, ended: t.is_last(), next_state: t.next_state });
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
        if t.state != last.next_state {
            return Err(Malformed::StateJump { episode: t.episode, step: t.step });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::env::padded;

    fn t(episode: u64, step: u32, last: bool) -> Transition {
        let x = step as f32 * 0.01;
        Transition {
            episode,
            step,
            actor: 3,
            state: padded(&[x; 4]),
            next_state: padded(&[x + 0.01; 4]),
            reward: 1.0,
            epsilon: 0.1,
            action: 1,
            terminated: u8::from(last),
            ..Default::default()
        }
    }

    fn batch(count: u32) -> TransitionBatch {
        TransitionBatch { actor: 3, incarnation: 9, count, sent_total: u64::from(count), ..Default::default() }
    }

    /// An env beyond the run's envs per actor is refused by name; one within passes.
    #[test]
    fn an_env_the_actor_does_not_have_is_refused() {
        let mut x = t(0, 0, false);
        x.env = 3;
        let four = Rules::CARTPOLE.with_envs(4);
        assert_eq!(check_transition(&x, 3, four), Ok(()));
        let e = check_transition(&x, 3, Rules::CARTPOLE).unwrap_err();
        assert_eq!(e, Malformed::Env { env: 3, envs: 1 });
        assert!(e.to_string().contains("env 3") && e.to_string().contains("--envs-per-actor"), "{e}");
    }

    #[test]
    fn headers_are_checked_field_by_field() {
        assert_eq!(check_batch(&batch(2), 3, 6).map(<[_]>::len), Ok(2));
        let bad = [
            (TransitionBatch { protocol: 1, ..batch(2) }, Malformed::Protocol { got: 1 }),
            (TransitionBatch { incarnation: 0, ..batch(2) }, Malformed::NoIncarnation),
            (TransitionBatch { count: 65, ..batch(2) }, Malformed::Count { count: 65 }),
            (TransitionBatch { flags: 6, ..batch(2) }, Malformed::Flags { flags: 6 }),
            (
                TransitionBatch { actor: 4_000_000_000, ..batch(2) },
                Malformed::Slot { actor: 4_000_000_000, slot: 3, slots: 6 },
            ),
            (TransitionBatch { sent_total: 1, ..batch(2) }, Malformed::SentTotal { sent_total: 1, count: 2 }),
        ];
        for (b, why) in bad {
            assert_eq!(check_batch(&b, 3, 6), Err(why));
        }
        // The slot itself beyond the run's slots.
        assert!(matches!(check_batch(&batch(1), 3, 3), Err(Malformed::Slot { .. })));
    }

    /// Acrobot's rules: six observation floats and three actions pass, a seventh float
    /// and a fourth action do not; CartPole's refuse a six-float observation.
    #[test]
    fn rules_follow_the_env() {
        let acro = Rules::of(&shared::acrobot::SPEC);
        assert_eq!((acro.obs_dim, acro.actions, acro.time_limit), (6, 3, 500));
        let six = Transition { state: padded(&[0.5; 6]), next_state: padded(&[0.5; 6]), action: 2, ..t(0, 5, false) };
        assert_eq!(check_transition(&six, 3, acro), Ok(()));
        let cartpole = check_transition(&Transition { action: 1, ..six }, 3, Rules::CARTPOLE);
        assert!(matches!(cartpole, Err(Malformed::Padding { index: 4, .. })), "{cartpole:?}");
        let seven = Transition { state: padded(&[0.5; 7]), ..six };
        assert!(matches!(check_transition(&seven, 3, acro), Err(Malformed::Padding { index: 6, .. })));
        assert!(matches!(check_transition(&Transition { action: 3, ..six }, 3, acro), Err(Malformed::Action { .. })));
        let car = Rules::of(&shared::mountain_car::SPEC);
        assert_eq!((car.obs_dim, car.actions, car.time_limit), (2, 3, 200));
    }

    #[test]
    fn transitions_are_checked_field_by_field() {
        let r = Rules::CARTPOLE;
        assert_eq!(check_transition(&t(0, 5, false), 3, r), Ok(()));
        let cases: Vec<(Transition, &str)> = vec![
            (Transition { actor: 2, ..t(0, 5, false) }, "actor 2"),
            (Transition { action: 7, ..t(0, 5, false) }, "action 7, expected 0..2"),
            (Transition { state: padded(&[0.0, f32::NAN, 0.0, 0.0]), ..t(0, 5, false) }, "non-finite state"),
            (Transition { next_state: padded(&[f32::INFINITY; 4]), ..t(0, 5, false) }, "non-finite next_state"),
            (Transition { reward: f32::NEG_INFINITY, ..t(0, 5, false) }, "non-finite reward"),
            (
                Transition { state: padded(&[0.0, 0.0, 0.0, 0.0, 0.5]), ..t(0, 5, false) },
                "state[4] is not 0, expected an observation of 4 floats padded with zeros",
            ),
            (Transition { next_state: padded(&[1.0; 8]), ..t(0, 5, false) }, "next_state[4] is not 0"),
            (Transition { priority: -1.0, ..t(0, 5, false) }, "priority -1, expected a finite number >= 0"),
            (Transition { priority: f32::NAN, ..t(0, 5, false) }, "non-finite priority"),
            (Transition { epsilon: 1.5, ..t(0, 5, false) }, "epsilon 1.5"),
            (Transition { epsilon: f32::NAN, ..t(0, 5, false) }, "non-finite epsilon"),
            (Transition { terminated: 2, ..t(0, 5, false) }, "terminated = 2"),
            (t(0, 500, false), "step 500"),
            (Transition { truncated: 1, ..t(0, 5, false) }, "step 5 with truncated = 1"),
            (t(0, 499, false), "step 499 with truncated = 0"),
        ];
        for (x, needle) in cases {
            let e = check_transition(&x, 3, r).unwrap_err().to_string();
            assert!(e.contains(needle), "{e} should say {needle}");
        }
        assert_eq!(check_transition(&Transition { truncated: 1, ..t(0, 499, false) }, 3, r), Ok(()));
    }

    #[test]
    fn a_stream_follows_steps_episodes_and_states() {
        let mut s = Stream::default();
        assert!(matches!(s.admit(&t(0, 3, false)), Err(Malformed::FirstStep { step: 3 })));
        let mut s = Stream::default();
        s.admit(&t(0, 0, false)).unwrap();
        s.admit(&t(0, 1, false)).unwrap();
        // A skipped step, a repeated one, another episode mid-way: refused.
        let mut skip = s;
        assert!(matches!(skip.admit(&t(0, 3, false)), Err(Malformed::Continuity { .. })));
        let mut again = s;
        assert!(again.admit(&t(0, 1, false)).is_err());
        let mut other = s;
        assert!(other.admit(&t(1, 2, false)).is_err());
        // A state that is not where the last step ended.
        let mut jump = s;
        let moved = Transition { state: padded(&[9.0; 4]), ..t(0, 2, false) };
        assert_eq!(jump.admit(&moved), Err(Malformed::StateJump { episode: 0, step: 2 }));
        s.admit(&t(0, 2, true)).unwrap();
        // After an episode's last step: the next episode's step 0 only.
        let mut wrong = s;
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
        s.admit(&Transition { state: padded(&[5.0; 4]), ..t(4, 7, false) }).unwrap();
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
