//! The transition an actor emits for each environment step, and its record on the wire.
//!
//! It carries single observations of the env, not stacked ones: the learner rebuilds
//! the frame stack per stream (actor, env) from `step` (0 at an episode's first step) and the
//! states, so stacking `k` frames never multiplies what crosses the process boundary
//! by `k`.
//!
//! A transition is its fixed fields ([`TransitionMeta`], 40 bytes) and two
//! observations of the run's own size `d` ([`crate::env::EnvSpec::obs_dim`]), with no
//! padding to a maximum: [`Transition`] borrows them wherever they lie (in place in
//! shared memory, or in an owned [`Transitions`] list). On the wire a transition is
//! one *record* of `40 + 8·d` bytes, `5 + d` 64-bit words: the meta, then `state`,
//! then `next_state` ([`write_record`], [`read_record`]). For CartPole (`d` = 4) that
//! is 72 bytes.

/// The fixed fields of one environment step as the actor saw it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TransitionMeta {
    /// Policy version (learner update count of the weights) that chose `action`.
    pub policy_version: u64,
    /// Actor-local episode number, from 0.
    pub episode: u64,
    /// Index of the actor that produced it.
    pub actor: u32,
    /// Step within the episode, 0 for the first step after reset.
    pub step: u32,
    /// Reward received.
    pub reward: f32,
    /// ε the actor used for this step.
    pub epsilon: f32,
    /// Action taken (`0..num_actions`).
    pub action: u8,
    /// 1 if the episode terminated (no bootstrap), else 0.
    pub terminated: u8,
    /// 1 if the episode hit the time limit (bootstrap from `next_state`), else 0.
    pub truncated: u8,
    /// Which of the actor's environments took the step (`actor --envs M`: 0 to M − 1;
    /// 0 with one). Each (actor, env) pair is a stream of its own: its episodes, steps
    /// and states chain, the learner stacks frames and builds n-step returns per stream.
    pub env: u8,
    /// Replay priority the actor computed for this step (`--per-init actor`): its own
    /// network's one-step |TD error| `|r + γ·max_a Q(s′, a) − Q(s, a)|`; 0 when the
    /// learner assigns priorities itself.
    pub priority: f32,
}

/// Bytes of [`TransitionMeta`]: five 64-bit words.
pub const META_BYTES: usize = 40;
const META_WORDS: usize = META_BYTES / 8;
const _: () = assert!(std::mem::size_of::<TransitionMeta>() == META_BYTES);

impl TransitionMeta {
    /// Whether this step ended the episode.
    pub fn is_last(&self) -> bool {
        self.terminated != 0 || self.truncated != 0
    }

    /// The index of its stream in a run whose actors have `envs` environments each:
    /// `actor · envs + env`.
    pub fn stream(&self, envs: usize) -> usize {
        self.actor as usize * envs + usize::from(self.env)
    }
}

/// One transition: its fixed fields and its two observations, borrowed. Its fields
/// read through to the meta (`t.step`, `t.reward`…).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition<'a> {
    /// The fixed fields.
    pub meta: TransitionMeta,
    /// Observation before the action.
    pub state: &'a [f32],
    /// Observation after the action (the true final one on truncation).
    pub next_state: &'a [f32],
}

impl std::ops::Deref for Transition<'_> {
    type Target = TransitionMeta;
    fn deref(&self) -> &TransitionMeta {
        &self.meta
    }
}

impl std::ops::DerefMut for Transition<'_> {
    fn deref_mut(&mut self) -> &mut TransitionMeta {
        &mut self.meta
    }
}

/// A transition that owns its observations (for a caller that keeps one beyond the
/// buffer it came from; tests mostly). Its fields read through to the meta.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OwnedTransition {
    /// The fixed fields.
    pub meta: TransitionMeta,
    /// Observation before the action.
    pub state: Vec<f32>,
    /// Observation after the action.
    pub next_state: Vec<f32>,
}

impl OwnedTransition {
    /// The transition, borrowed.
    pub fn view(&self) -> Transition<'_> {
        Transition { meta: self.meta, state: &self.state, next_state: &self.next_state }
    }
}

impl From<Transition<'_>> for OwnedTransition {
    fn from(t: Transition<'_>) -> Self {
        Self { meta: t.meta, state: t.state.to_vec(), next_state: t.next_state.to_vec() }
    }
}

impl std::ops::Deref for OwnedTransition {
    type Target = TransitionMeta;
    fn deref(&self) -> &TransitionMeta {
        &self.meta
    }
}

impl std::ops::DerefMut for OwnedTransition {
    fn deref_mut(&mut self) -> &mut TransitionMeta {
        &mut self.meta
    }
}

/// 64-bit words of one record on the wire for observations of `obs_dim` floats.
pub const fn record_words(obs_dim: usize) -> usize {
    META_WORDS + obs_dim
}

/// Writes `t` as one record into `dst` ([`record_words`] of its observation size).
///
/// # Panics
/// If `dst` is not exactly one record long, or the observations differ in length.
pub fn write_record(dst: &mut [u64], t: &Transition<'_>) {
    let d = t.state.len();
    assert!(t.next_state.len() == d && dst.len() == record_words(d), "a record of {d} floats per observation");
    let (meta, obs) = dst.split_at_mut(META_WORDS);
    bytemuck::cast_slice_mut::<u64, u8>(meta).copy_from_slice(bytemuck::bytes_of(&t.meta));
    let obs: &mut [f32] = bytemuck::cast_slice_mut(obs);
    obs[..d].copy_from_slice(t.state);
    obs[d..].copy_from_slice(t.next_state);
}

/// The transition in record `src` of observations of `obs_dim` floats, in place, or
/// `None` if `src` is not exactly one record long.
pub fn read_record(src: &[u64], obs_dim: usize) -> Option<Transition<'_>> {
    if src.len() != record_words(obs_dim) {
        return None;
    }
    let (meta, obs) = src.split_at(META_WORDS);
    let obs: &[f32] = bytemuck::cast_slice(obs);
    let (state, next_state) = obs.split_at(obs_dim);
    Some(Transition { meta: bytemuck::pod_read_unaligned(bytemuck::cast_slice(meta)), state, next_state })
}

/// An owned list of transitions of one observation size, for the in-process queue, the
/// learner's staging and tests: the metas in one vector and the observations (`state`
/// then `next_state` of each) in another, so nothing is allocated per transition.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Transitions {
    obs_dim: usize,
    metas: Vec<TransitionMeta>,
    obs: Vec<f32>,
}

impl Transitions {
    /// An empty list of transitions whose observations are `obs_dim` floats.
    pub fn new(obs_dim: usize) -> Self {
        Self { obs_dim, metas: Vec::new(), obs: Vec::new() }
    }

    /// Floats of one observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// How many it holds.
    pub fn len(&self) -> usize {
        self.metas.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.metas.is_empty()
    }

    /// Appends `meta` with its observations.
    ///
    /// # Panics
    /// If an observation is not `obs_dim` floats.
    pub fn push(&mut self, meta: TransitionMeta, state: &[f32], next_state: &[f32]) {
        assert!(
            state.len() == self.obs_dim && next_state.len() == self.obs_dim,
            "observations of {} floats",
            self.obs_dim
        );
        self.metas.push(meta);
        self.obs.extend_from_slice(state);
        self.obs.extend_from_slice(next_state);
    }

    /// Appends a copy of `t`.
    pub fn push_transition(&mut self, t: &Transition<'_>) {
        self.push(t.meta, t.state, t.next_state);
    }

    /// Transition `i`.
    ///
    /// # Panics
    /// If `i >= len()`.
    pub fn get(&self, i: usize) -> Transition<'_> {
        let d = self.obs_dim;
        let o = &self.obs[2 * d * i..2 * d * (i + 1)];
        Transition { meta: self.metas[i], state: &o[..d], next_state: &o[d..] }
    }

    /// The transitions in order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = Transition<'_>> + '_ {
        (0..self.len()).map(|i| self.get(i))
    }

    /// Empties it (keeping its memory).
    pub fn clear(&mut self) {
        self.metas.clear();
        self.obs.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(step: u32) -> TransitionMeta {
        TransitionMeta {
            policy_version: 9,
            episode: 3,
            actor: 2,
            step,
            reward: 1.5,
            action: 1,
            env: 4,
            ..Default::default()
        }
    }

    #[test]
    fn a_record_is_40_bytes_and_two_observations_and_reads_back_unchanged() {
        for d in [1usize, 4, 6, 128, 256] {
            let state: Vec<f32> = (0..d).map(|i| i as f32 * 0.5).collect();
            let next: Vec<f32> = (0..d).map(|i| -(i as f32)).collect();
            let t = Transition { meta: meta(7), state: &state, next_state: &next };
            let mut words = vec![0u64; record_words(d)];
            assert_eq!(words.len() * 8, 40 + 8 * d);
            write_record(&mut words, &t);
            assert_eq!(read_record(&words, d), Some(t), "obs_dim {d}");
            assert_eq!(read_record(&words[1..], d), None);
        }
        assert_eq!(record_words(4) * 8, 72, "a CartPole record is protocol 4's 72 bytes");
    }

    #[test]
    fn an_owned_list_keeps_order_and_copies_exactly() {
        let mut ts = Transitions::new(2);
        for k in 0..5u32 {
            ts.push(meta(k), &[k as f32, 0.0], &[k as f32 + 1.0, 1.0]);
        }
        assert_eq!(ts.len(), 5);
        assert_eq!(ts.get(3).state, &[3.0, 0.0]);
        assert_eq!(ts.get(3).next_state, &[4.0, 1.0]);
        assert_eq!(ts.get(3).step, 3);
        assert_eq!(ts.iter().map(|t| t.step).collect::<Vec<_>>(), [0, 1, 2, 3, 4]);
        ts.clear();
        assert!(ts.is_empty());
        ts.push(meta(7), &[7.0, 0.0], &[8.0, 1.0]);
        assert_eq!(ts.get(0).state, &[7.0, 0.0]);
        let mut copy = Transitions::new(2);
        copy.push_transition(&ts.get(0));
        assert_eq!(copy.get(0), ts.get(0));
    }
}
