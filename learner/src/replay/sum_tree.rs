//! Sum and min trees over the replay ring's slots: the data structure of proportional
//! prioritized replay (Schaul et al. 2016), kept by [`crate::replay::ReplayBuffer`].
//!
//! Slot `i` holds a priority `p_i ≥ 0` (in PER, `(|δ| + ε)^α`). [`SumTree::find`]
//! maps a mass in `[0, total)` to the slot whose prefix-sum interval holds it, so a
//! uniform mass draws slot `i` with probability `p_i / total`;
//! [`SumTree::sample_stratified`] draws a batch with one mass from each of `n` equal
//! segments of `[0, total)`, as the paper does. [`SumTree::min`] is the smallest
//! positive priority (for the largest importance-sampling weight; PER's priorities
//! `(|δ| + ε)^α` are all positive). Setting and finding are `O(log capacity)`, the
//! total and the minimum `O(1)`. The min tree has no leaf level of its own: its first
//! level takes the minimum straight from the sum tree's leaves, which saves a cache
//! miss per update at a million slots.

use rand::Rng;

/// Children per node: 8 `f64` are one 64-byte cache line, so a lookup or an update
/// touches about one line per level (7 levels for a million slots, against 20 of a
/// binary tree).
const FANOUT: usize = 8;

/// Priorities of `capacity` slots, with their sum and minimum kept up to date.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SumTree {
    capacity: usize,
    /// Per level, leaves first: node `j` of level `l + 1` sums nodes
    /// `FANOUT·j .. FANOUT·(j + 1)` of level `l`; the last level is the root alone.
    sum: Vec<Vec<f64>>,
    /// `min[l − 1]` is the shape of `sum[l]` (no leaf level): the smallest positive
    /// priority below each node, +∞ if none.
    min: Vec<Vec<f64>>,
}

/// The smallest positive value of `leaves` (+∞ if none).
fn min_positive(leaves: &[f64]) -> f64 {
    leaves.iter().copied().filter(|&p| p > 0.0).fold(f64::INFINITY, f64::min)
}

fn min_of(nodes: &[f64]) -> f64 {
    nodes.iter().copied().fold(f64::INFINITY, f64::min)
}

impl SumTree {
    /// A tree of `capacity ≥ 1` slots, all of priority 0 and none set.
    pub fn new(capacity: usize) -> Self {
        assert!(capacity >= 1, "a sum tree needs at least one slot");
        let mut widths = vec![capacity.next_multiple_of(FANOUT)];
        while widths[widths.len() - 1] > 1 {
            let above = widths[widths.len() - 1].div_ceil(FANOUT);
            widths.push(if above > 1 { above.next_multiple_of(FANOUT) } else { 1 });
        }
        let sum = widths.iter().map(|&w| vec![0.0; w]).collect();
        let min = widths[1..].iter().map(|&w| vec![f64::INFINITY; w]).collect();
        Self { capacity, sum, min }
    }

    /// Slots.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Sets slot `i`'s priority (finite, ≥ 0).
    pub fn set(&mut self, i: usize, priority: f64) {
        assert!(i < self.capacity, "slot {i} of a {}-slot tree", self.capacity);
        assert!(priority.is_finite() && priority >= 0.0, "priority {priority}");
        self.sum[0][i] = priority;
        let mut j = i;
        for l in 1..self.sum.len() {
            j /= FANOUT;
            self.refresh(l, j);
        }
    }

    /// Recomputes node `j` of level `l ≥ 1` (its sum and min) from its children.
    fn refresh(&mut self, l: usize, j: usize) {
        let children = FANOUT * j..FANOUT * (j + 1);
        let (below, above) = self.sum.split_at_mut(l);
        above[0][j] = below[l - 1][children.clone()].iter().sum();
        let m = if l == 1 { min_positive(&below[0][children]) } else { min_of(&self.min[l - 2][children]) };
        self.min[l - 1][j] = m;
    }

    /// Sets many slots' priorities (as [`Self::set`] each, in order), one tree level
    /// at a time for all of them, so their cache misses overlap: what the learner does
    /// with a batch's new priorities after an update.
    pub fn set_many(&mut self, updates: &[(usize, f64)]) {
        let mut nodes: Vec<usize> = Vec::with_capacity(updates.len());
        for &(i, priority) in updates {
            assert!(i < self.capacity, "slot {i} of a {}-slot tree", self.capacity);
            assert!(priority.is_finite() && priority >= 0.0, "priority {priority}");
            self.sum[0][i] = priority;
            nodes.push(i);
        }
        for l in 1..self.sum.len() {
            nodes.iter_mut().for_each(|j| *j /= FANOUT);
            // A parent shared by neighbours is recomputed once (a stratified batch comes
            // sorted, so near the root most of them are shared).
            nodes.dedup();
            for &j in &nodes {
                self.refresh(l, j);
            }
        }
    }

    /// Slot `i`'s priority (0 if never set).
    pub fn get(&self, i: usize) -> f64 {
        self.sum[0][i]
    }

    /// The sum of every priority.
    pub fn total(&self) -> f64 {
        self.sum[self.sum.len() - 1][0]
    }

    /// The smallest positive priority (+∞ if none is).
    pub fn min(&self) -> f64 {
        self.min[self.min.len() - 1][0]
    }

    /// The slot whose prefix-sum interval `[Σ_{j<i} p_j, Σ_{j≤i} p_j)` holds `mass`
    /// (clamped to the last slot with a positive priority when rounding puts `mass`
    /// at or past the total). Never a slot of priority 0 while the total is above 0.
    pub fn find(&self, mass: f64) -> usize {
        let mut walk = [(0, mass.max(0.0))];
        self.descend(&mut walk);
        walk[0].0
    }

    /// Walks every `(node, mass)` of `walks` from the root down to its slot, one level
    /// at a time for all of them: their loads are independent, so the cache misses of
    /// a batch overlap instead of queueing.
    fn descend(&self, walks: &mut [(usize, f64)]) {
        for l in (0..self.sum.len() - 1).rev() {
            let level = &self.sum[l];
            for (j, mass) in walks.iter_mut() {
                let children = &level[FANOUT * *j..FANOUT * (*j + 1)];
                // The child holding `mass`, else (rounding) the last one with any mass.
                let mut pick = 0;
                for (k, &c) in children.iter().enumerate() {
                    if c > 0.0 {
                        pick = k;
                        if *mass < c {
                            break;
                        }
                        *mass -= c;
                    }
                }
                *j = FANOUT * *j + pick;
            }
        }
        for (j, _) in walks.iter_mut() {
            *j = (*j).min(self.capacity - 1);
        }
    }

    /// Appends `n` slots to `out`, one drawn uniformly from each of `n` equal segments
    /// of the total mass (stratified sampling). Nothing if the total is 0.
    pub fn sample_stratified<R: Rng + ?Sized>(&self, n: usize, rng: &mut R, out: &mut Vec<usize>) {
        let total = self.total();
        if total <= 0.0 || n == 0 {
            return;
        }
        let segment = total / n as f64;
        let mut walks: Vec<(usize, f64)> = (0..n).map(|k| (0, segment * (k as f64 + rng.random::<f64>()))).collect();
        self.descend(&mut walks);
        out.extend(walks.iter().map(|w| w.0));
    }
}

/// The importance-sampling weight of a slot of priority `p` (normalised by the
/// largest weight, that of the smallest priority `min_p`, so weights are ≤ 1):
/// `(N·P(i))^−β / max_j (N·P(j))^−β = (p / min_p)^−β`.
pub fn importance_weight(p: f64, min_p: f64, beta: f64) -> f64 {
    if p <= 0.0 || min_p <= 0.0 || !min_p.is_finite() {
        return 1.0;
    }
    (p / min_p).powf(-beta)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    #[test]
    fn totals_minima_and_lookups_follow_every_update() {
        let mut t = SumTree::new(5);
        assert_eq!((t.total(), t.min()), (0.0, f64::INFINITY));
        for (i, p) in [3.0, 1.0, 4.0, 1.5, 5.0].into_iter().enumerate() {
            t.set(i, p);
        }
        assert_eq!((t.total(), t.min()), (14.5, 1.0));
        // Prefix sums: [0,3) → 0, [3,4) → 1, [4,8) → 2, [8,9.5) → 3, [9.5,14.5) → 4.
        for (mass, slot) in
            [(0.0, 0), (2.99, 0), (3.0, 1), (3.5, 1), (4.0, 2), (7.99, 2), (8.0, 3), (9.5, 4), (14.4, 4)]
        {
            assert_eq!(t.find(mass), slot, "mass {mass}");
        }
        assert_eq!(t.find(14.5), 4, "at the total: the last slot");
        assert_eq!(t.find(1e9), 4);
        t.set(1, 7.0);
        assert_eq!((t.total(), t.min(), t.get(1)), (20.5, 1.5, 7.0));
        t.set(3, 0.25);
        assert_eq!(t.min(), 0.25);
    }

    /// The minimum is the smallest positive priority: a slot set to 0 (or never set)
    /// does not count, and one set back above 0 does again.
    #[test]
    fn the_minimum_skips_slots_of_priority_zero() {
        let mut t = SumTree::new(20);
        for (i, p) in [(0, 4.0), (9, 2.0), (17, 3.0)] {
            t.set(i, p);
        }
        assert_eq!(t.min(), 2.0);
        t.set_many(&[(9, 0.0)]);
        assert_eq!((t.min(), t.total()), (3.0, 7.0));
        t.set(9, 0.5);
        assert_eq!(t.min(), 0.5);
        for i in [0, 9, 17] {
            t.set(i, 0.0);
        }
        assert_eq!((t.min(), t.total()), (f64::INFINITY, 0.0));
    }

    #[test]
    fn a_slot_of_priority_zero_is_never_found() {
        let mut t = SumTree::new(8);
        t.set(0, 0.0);
        t.set(3, 2.0);
        t.set(7, 0.0);
        for k in 0..=100 {
            assert_eq!(t.find(2.0 * f64::from(k) / 100.0), 3);
        }
        let mut t = SumTree::new(6);
        t.set(5, 1.0);
        assert_eq!(t.find(0.0), 5, "slots before it have no mass");
    }

    #[test]
    fn sampling_frequencies_match_the_priorities() {
        // Chi-square test: 10 slots of priorities 1..=10, 200 000 draws (50 000
        // stratified batches of 4); the 0.999 quantile for 9 degrees of freedom is 27.9.
        let mut t = SumTree::new(10);
        for i in 0..10 {
            t.set(i, (i + 1) as f64);
        }
        let mut rng = StdRng::seed_from_u64(7);
        let mut counts = [0u64; 10];
        let mut draws = Vec::new();
        for _ in 0..50_000 {
            draws.clear();
            t.sample_stratified(4, &mut rng, &mut draws);
            for &i in &draws {
                counts[i] += 1;
            }
        }
        let n: u64 = counts.iter().sum();
        let chi2: f64 = counts
            .iter()
            .enumerate()
            .map(|(i, &c)| {
                let expected = n as f64 * (i + 1) as f64 / 55.0;
                (c as f64 - expected).powi(2) / expected
            })
            .sum();
        assert_eq!(n, 200_000);
        assert!(chi2 < 27.9, "chi-square {chi2:.1} for counts {counts:?}");
    }

    #[test]
    fn stratified_draws_take_one_slot_per_segment() {
        let mut t = SumTree::new(4);
        for i in 0..4 {
            t.set(i, 1.0);
        }
        let mut out = Vec::new();
        t.sample_stratified(4, &mut StdRng::seed_from_u64(1), &mut out);
        assert_eq!(out, [0, 1, 2, 3], "equal priorities, 4 segments: one each");
        t.set(0, 3.0);
        out.clear();
        t.sample_stratified(2, &mut StdRng::seed_from_u64(2), &mut out);
        assert_eq!(out[0], 0, "the first half of the mass is slot 0's");
    }

    #[test]
    fn priorities_land_on_their_slots_after_the_ring_wraps() {
        // A ring of 4 slots written 10 times: slot = write % 4 keeps the last write's priority.
        let mut t = SumTree::new(4);
        for write in 0..10usize {
            t.set(write % 4, (write + 1) as f64);
        }
        assert_eq!([t.get(0), t.get(1), t.get(2), t.get(3)], [9.0, 10.0, 7.0, 8.0]);
        assert_eq!((t.total(), t.min()), (34.0, 7.0));
    }

    #[test]
    fn setting_many_at_once_equals_setting_one_by_one() {
        let mut rng = StdRng::seed_from_u64(5);
        let (mut one, mut many) = (SumTree::new(1000), SumTree::new(1000));
        for _ in 0..20 {
            let updates: Vec<(usize, f64)> =
                (0..64).map(|_| (rng.random_range(0..1000), rng.random_range(0.0..3.0))).collect();
            for &(i, p) in &updates {
                one.set(i, p);
            }
            many.set_many(&updates);
            assert_eq!(one, many);
        }
    }

    #[test]
    fn importance_weights_are_at_most_one_and_one_for_the_rarest() {
        assert_eq!(importance_weight(0.5, 0.5, 0.4), 1.0);
        let w = importance_weight(2.0, 0.5, 0.5);
        assert!((w - 0.5).abs() < 1e-12, "(2/0.5)^-0.5 = 0.5, got {w}");
        assert_eq!(importance_weight(3.0, 0.5, 0.0), 1.0, "beta 0: no correction");
        assert!(importance_weight(8.0, 1.0, 1.0) < importance_weight(8.0, 1.0, 0.4));
    }
}
