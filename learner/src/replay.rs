//! A fixed-capacity ring of stacked transitions with uniform sampling.

use rand::Rng;

/// One stacked transition as the learner trains on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StackedRef<'a> {
    /// Stacked observation before the action.
    pub obs: &'a [f32],
    /// Stacked observation after the action.
    pub next_obs: &'a [f32],
    /// Action taken.
    pub action: u8,
    /// Reward.
    pub reward: f32,
    /// No bootstrap from `next_obs`.
    pub done: bool,
}

/// A sampled minibatch, laid out for the network (sample after sample).
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// `len · obs_dim` floats.
    pub obs: Vec<f32>,
    /// `len · obs_dim` floats.
    pub next_obs: Vec<f32>,
    /// Actions.
    pub actions: Vec<u8>,
    /// Rewards.
    pub rewards: Vec<f32>,
    /// Terminal flags (no bootstrap).
    pub dones: Vec<bool>,
}

impl Batch {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    fn clear(&mut self) {
        self.obs.clear();
        self.next_obs.clear();
        self.actions.clear();
        self.rewards.clear();
        self.dones.clear();
    }
}

/// Ring buffer of stacked transitions; the oldest is overwritten when full.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    len: usize,
    /// Next slot to write.
    head: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<u8>,
    rewards: Vec<f32>,
    dones: Vec<bool>,
}

impl ReplayBuffer {
    /// An empty buffer for `capacity ≥ 1` transitions of `obs_dim` floats each.
    pub fn new(capacity: usize, obs_dim: usize) -> Self {
        assert!(capacity >= 1, "replay capacity must be >= 1");
        Self {
            capacity,
            obs_dim,
            len: 0,
            head: 0,
            obs: vec![0.0; capacity * obs_dim],
            next_obs: vec![0.0; capacity * obs_dim],
            actions: vec![0; capacity],
            rewards: vec![0.0; capacity],
            dones: vec![false; capacity],
        }
    }

    /// Checks a restored buffer (a checkpoint's) holds together: sizes match its
    /// capacity and `obs_dim`, and its cursors are in range.
    pub fn check(&self, obs_dim: usize) -> Result<(), String> {
        let c = self.capacity;
        let ok = c >= 1
            && self.obs_dim == obs_dim
            && self.len <= c
            && self.head < c
            && c.checked_mul(obs_dim).is_some_and(|n| self.obs.len() == n && self.next_obs.len() == n)
            && self.actions.len() == c
            && self.rewards.len() == c
            && self.dones.len() == c
            && self.actions.iter().all(|&a| a < 2);
        if ok {
            Ok(())
        } else {
            Err(format!("replay buffer does not fit its capacity {c} and observation width {obs_dim}"))
        }
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether it holds nothing.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Removes everything.
    pub fn clear(&mut self) {
        self.len = 0;
        self.head = 0;
    }

    /// Appends one transition, overwriting the oldest when full.
    pub fn push(&mut self, t: StackedRef<'_>) {
        let d = self.obs_dim;
        let i = self.head;
        self.obs[i * d..(i + 1) * d].copy_from_slice(t.obs);
        self.next_obs[i * d..(i + 1) * d].copy_from_slice(t.next_obs);
        self.actions[i] = t.action;
        self.rewards[i] = t.reward;
        self.dones[i] = t.done;
        self.head = (self.head + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// The transition `age` pushes ago (0 = the newest).
    pub fn get(&self, age: usize) -> Option<StackedRef<'_>> {
        if age >= self.len {
            return None;
        }
        Some(self.slot((self.head + self.capacity - 1 - age) % self.capacity))
    }

    fn slot(&self, i: usize) -> StackedRef<'_> {
        let d = self.obs_dim;
        StackedRef {
            obs: &self.obs[i * d..(i + 1) * d],
            next_obs: &self.next_obs[i * d..(i + 1) * d],
            action: self.actions[i],
            reward: self.rewards[i],
            done: self.dones[i],
        }
    }

    /// Fills `out` with `n` transitions drawn uniformly with replacement.
    ///
    /// # Panics
    /// If the buffer is empty.
    pub fn sample_into<R: Rng + ?Sized>(&self, n: usize, rng: &mut R, out: &mut Batch) {
        assert!(self.len > 0, "sample from an empty replay buffer");
        out.clear();
        for _ in 0..n {
            let i = rng.random_range(0..self.len);
            // Slots 0..len are all filled: before wrap-around len == head.
            self.append(i, out);
        }
    }

    /// Fills `out` with every transition held, oldest first (the no-replay ablation).
    pub fn drain_into(&mut self, out: &mut Batch) {
        out.clear();
        for age in (0..self.len).rev() {
            let i = (self.head + self.capacity - 1 - age) % self.capacity;
            self.append(i, out);
        }
        self.clear();
    }

    fn append(&self, i: usize, out: &mut Batch) {
        let t = self.slot(i);
        out.obs.extend_from_slice(t.obs);
        out.next_obs.extend_from_slice(t.next_obs);
        out.actions.push(t.action);
        out.rewards.push(t.reward);
        out.dones.push(t.done);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::StdRng, SeedableRng};

    fn push_n(buf: &mut ReplayBuffer, from: usize, to: usize) {
        for k in from..to {
            let o = [k as f32, 0.0];
            let n = [k as f32 + 0.5, 0.0];
            buf.push(StackedRef { obs: &o, next_obs: &n, action: (k % 2) as u8, reward: k as f32, done: k % 3 == 0 });
        }
    }

    #[test]
    fn wraps_around_and_keeps_the_newest() {
        let mut buf = ReplayBuffer::new(4, 2);
        push_n(&mut buf, 0, 3);
        assert_eq!(buf.len(), 3);
        assert_eq!(buf.get(0).unwrap().reward, 2.0);
        push_n(&mut buf, 3, 10);
        assert_eq!(buf.len(), 4);
        let held: Vec<f32> = (0..4).map(|a| buf.get(a).unwrap().reward).collect();
        assert_eq!(held, [9.0, 8.0, 7.0, 6.0]);
        assert!(buf.get(4).is_none());
        let t = buf.get(1).unwrap();
        assert_eq!((t.obs, t.next_obs, t.action, t.done), (&[8.0, 0.0][..], &[8.5, 0.0][..], 0, false));
    }

    #[test]
    fn samples_only_held_transitions_uniformly() {
        let mut buf = ReplayBuffer::new(5, 2);
        push_n(&mut buf, 0, 13); // holds 8..=12
        let mut rng = StdRng::seed_from_u64(0);
        let mut batch = Batch::default();
        let mut counts = [0usize; 5];
        for _ in 0..200 {
            buf.sample_into(50, &mut rng, &mut batch);
            assert_eq!(batch.len(), 50);
            assert_eq!(batch.obs.len(), 100);
            for (k, &r) in batch.rewards.iter().enumerate() {
                assert!((8.0..=12.0).contains(&r));
                // Fields of one sample stay together.
                assert_eq!(batch.obs[2 * k], r);
                assert_eq!(batch.next_obs[2 * k], r + 0.5);
                counts[r as usize - 8] += 1;
            }
        }
        // 10000 draws over 5 slots: each near 2000.
        assert!(counts.iter().all(|&c| (1800..2200).contains(&c)), "{counts:?}");
    }

    #[test]
    fn drain_returns_oldest_first_and_empties() {
        let mut buf = ReplayBuffer::new(3, 2);
        push_n(&mut buf, 0, 5);
        let mut batch = Batch::default();
        buf.drain_into(&mut batch);
        assert_eq!(batch.rewards, [2.0, 3.0, 4.0]);
        assert!(buf.is_empty());
    }
}
