//! Statistics for comparing training runs across seeds, after Agarwal et al. (2021),
//! "Deep RL at the Edge of the Statistical Precipice": the interquartile mean (IQM),
//! percentile bootstrap confidence intervals (stratified over tasks; here one task,
//! CartPole, so runs are resampled within each condition), the probability that
//! one condition's run beats another's, and beside the bootstrap an exact
//! Mann–Whitney permutation p-value with Holm's correction over a family of tests.
//!
//! Every function is deterministic for a given seed.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// Interquartile mean: the mean of the middle 50% of `xs`, with the boundary values
/// weighted fractionally when 25% of `n` is not a whole number, so it is defined for
/// any `n ≥ 1` (for `n ≤ 2` it is the plain mean).
pub fn iqm(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let mut s = xs.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len() as f64;
    let (lo, hi) = (0.25 * n, 0.75 * n);
    // Weight of sample i = overlap of [i, i+1) with [lo, hi).
    let (mut sum, mut w) = (0.0, 0.0);
    for (i, v) in s.iter().enumerate() {
        let a = (i as f64).max(lo);
        let b = ((i + 1) as f64).min(hi);
        if b > a {
            sum += v * (b - a);
            w += b - a;
        }
    }
    sum / w
}

/// Arithmetic mean (NaN when empty).
pub fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Sample standard deviation (0 for fewer than 2 values).
pub fn std(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return 0.0;
    }
    let m = mean(xs);
    (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
}

/// Median of `xs` (the mean of the middle two for an even count; NaN when empty).
pub fn median(xs: &[f64]) -> f64 {
    let mut s = xs.to_vec();
    s.sort_by(f64::total_cmp);
    quantile(&s, 0.5)
}

/// `q`-quantile (0..=1) of sorted `s`, linear interpolation.
fn quantile(s: &[f64], q: f64) -> f64 {
    if s.is_empty() {
        return f64::NAN;
    }
    let pos = q * (s.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos.fract());
    if i + 1 < s.len() {
        s[i] * (1.0 - f) + s[i + 1] * f
    } else {
        s[i]
    }
}

/// A point estimate with a 95% percentile-bootstrap confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The statistic on the data.
    pub value: f64,
    /// 2.5% bootstrap quantile.
    pub lo: f64,
    /// 97.5% bootstrap quantile.
    pub hi: f64,
}

/// The bootstrap resamples of one set of runs, drawn once and then shared by every
/// statistic and comparison of that set, so the set has one interval for a measure
/// however many tables show it. Row `r` lists the runs (by index, with replacement)
/// of resample `r`.
#[derive(Debug, Clone, PartialEq)]
pub struct Draws {
    n: usize,
    idx: Vec<usize>,
}

impl Draws {
    /// `reps` resamples of `n` runs from `seed`.
    pub fn new(n: usize, reps: usize, seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let idx = if n < 2 { Vec::new() } else { (0..reps * n).map(|_| rng.random_range(0..n)).collect() };
        Self { n, idx }
    }

    /// Runs per resample.
    pub fn runs(&self) -> usize {
        self.n
    }

    /// Resample `r` of `xs` (one value a run) into `buf`.
    fn fill(&self, r: usize, xs: &[f64], buf: &mut Vec<f64>) {
        buf.clear();
        buf.extend(self.idx[r * self.n..(r + 1) * self.n].iter().map(|&i| xs[i]));
    }

    fn reps(&self) -> usize {
        self.idx.len().checked_div(self.n).unwrap_or(0)
    }

    /// `stat` of `xs` (one value a run, in the runs' order) with a 95% CI over these resamples.
    ///
    /// # Panics
    /// If `xs` does not hold one value for each of the runs.
    pub fn estimate(&self, xs: &[f64], stat: impl Fn(&[f64]) -> f64) -> Estimate {
        assert_eq!(xs.len(), self.n, "one value a run");
        let value = stat(xs);
        if self.reps() == 0 {
            return Estimate { value, lo: value, hi: value };
        }
        let mut buf = Vec::with_capacity(self.n);
        let stats: Vec<f64> = (0..self.reps())
            .map(|r| {
                self.fill(r, xs, &mut buf);
                stat(&buf)
            })
            .collect();
        percentile_interval(value, stats)
    }

    /// [`prob_improvement`] of `a` (these runs) over `b` (the runs of `theirs`), with a
    /// 95% CI over resample pairs: resample `r` of each side's own draws.
    pub fn prob_improvement(&self, a: &[f64], theirs: &Draws, b: &[f64]) -> Estimate {
        assert!(a.len() == self.n && b.len() == theirs.n, "one value a run");
        let value = prob_improvement(a, b);
        let reps = self.reps().min(theirs.reps());
        if reps == 0 {
            return Estimate { value, lo: value, hi: value };
        }
        let (mut ra, mut rb) = (Vec::with_capacity(a.len()), Vec::with_capacity(b.len()));
        let stats: Vec<f64> = (0..reps)
            .map(|r| {
                self.fill(r, a, &mut ra);
                theirs.fill(r, b, &mut rb);
                prob_improvement(&ra, &rb)
            })
            .collect();
        percentile_interval(value, stats)
    }
}

/// `value` with the 2.5% and 97.5% quantiles of its bootstrap replicates `stats`.
fn percentile_interval(value: f64, mut stats: Vec<f64>) -> Estimate {
    stats.sort_by(f64::total_cmp);
    Estimate { value, lo: quantile(&stats, 0.025), hi: quantile(&stats, 0.975) }
}

/// `stat` of `xs` with a 95% CI from `reps` resamples of the runs with replacement
/// ([`Draws`] of its own, drawn from `seed`).
pub fn bootstrap(xs: &[f64], stat: impl Fn(&[f64]) -> f64, reps: usize, seed: u64) -> Estimate {
    Draws::new(xs.len(), reps, seed).estimate(xs, stat)
}

/// P(X > Y) for a random run X of `a` and Y of `b` (ties count half): the
/// "probability of improvement" of a over b.
pub fn prob_improvement(a: &[f64], b: &[f64]) -> f64 {
    if a.is_empty() || b.is_empty() || a.iter().chain(b).any(|v| v.is_nan()) {
        return f64::NAN;
    }
    let mut s = 0.0;
    for x in a {
        for y in b {
            s += if x > y {
                1.0
            } else if x == y {
                0.5
            } else {
                0.0
            };
        }
    }
    s / (a.len() * b.len()) as f64
}

/// [`prob_improvement`] with a 95% CI, resampling the runs of each condition
/// independently (stratified by condition).
pub fn prob_improvement_ci(a: &[f64], b: &[f64], reps: usize, seed: u64) -> Estimate {
    let value = prob_improvement(a, b);
    if a.len() < 2 || b.len() < 2 {
        return Estimate { value, lo: value, hi: value };
    }
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut ra, mut rb) = (vec![0.0; a.len()], vec![0.0; b.len()]);
    let stats: Vec<f64> = (0..reps)
        .map(|_| {
            ra.iter_mut().for_each(|v| *v = a[rng.random_range(0..a.len())]);
            rb.iter_mut().for_each(|v| *v = b[rng.random_range(0..b.len())]);
            prob_improvement(&ra, &rb)
        })
        .collect();
    percentile_interval(value, stats)
}

/// Two-sided exact permutation p-value of the Mann–Whitney (Wilcoxon rank-sum) test
/// of `a` against `b`: the share of all C(n, |a|) ways to split the pooled runs into
/// groups of these sizes whose rank sum for the first group lies at least as far
/// from its mean as the observed one. Ties get mid-ranks and the distribution is that
/// of these tied ranks (exact, conditional on the ties), counted by dynamic
/// programming rather than by listing the splits. NaN when a group is empty or holds
/// NaN.
pub fn mann_whitney_p(a: &[f64], b: &[f64]) -> f64 {
    if a.is_empty() || b.is_empty() || a.iter().chain(b).any(|v| v.is_nan()) {
        return f64::NAN;
    }
    let mut pooled: Vec<(f64, bool)> = a.iter().map(|&v| (v, true)).chain(b.iter().map(|&v| (v, false))).collect();
    pooled.sort_by(|x, y| x.0.total_cmp(&y.0));
    // Doubled mid-ranks are whole numbers: a tie group over ranks i+1..=j has 2·mid = i + j + 1.
    let n = pooled.len();
    let mut ranks = vec![0usize; n];
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && pooled[j].0 == pooled[i].0 {
            j += 1;
        }
        ranks[i..j].iter_mut().for_each(|r| *r = i + j + 1);
        i = j;
    }
    let k = a.len();
    let observed: usize = ranks.iter().zip(&pooled).filter(|(_, p)| p.1).map(|(r, _)| r).sum();
    let max_sum: usize = ranks.iter().sum();
    // ways[c][s]: subsets of c of the ranks seen so far with doubled rank sum s.
    let mut ways = vec![vec![0f64; max_sum + 1]; k + 1];
    ways[0][0] = 1.0;
    for &r in &ranks {
        for c in (1..=k).rev() {
            let (lower, upper) = ways.split_at_mut(c);
            for s in (r..=max_sum).rev() {
                upper[0][s] += lower[c - 1][s - r];
            }
        }
    }
    // The mean doubled rank sum is k·(n+1): distances in doubled units are whole numbers.
    let centre = (k * (n + 1)) as i64;
    let dist = |s: usize| (s as i64 - centre).abs();
    let d_obs = dist(observed);
    let total: f64 = ways[k].iter().sum();
    let extreme: f64 = ways[k].iter().enumerate().filter(|(s, _)| dist(*s) >= d_obs).map(|(_, w)| w).sum();
    (extreme / total).min(1.0)
}

/// Holm's step-down adjustment of `p` (a family of tests): the i-th smallest becomes
/// max over j ≤ i of (m − j + 1)·p_(j), capped at 1, so rejecting where the adjusted
/// p is below α keeps the chance of any false rejection in the family below α. NaNs
/// stay NaN and do not count in m.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..p.len()).filter(|&i| !p[i].is_nan()).collect();
    order.sort_by(|&i, &j| p[i].total_cmp(&p[j]));
    let m = order.len();
    let mut out = vec![f64::NAN; p.len()];
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        out[i] = running;
    }
    out
}

/// Per-index mean across runs with a 95% bootstrap band (runs resampled), over the
/// indices every run has: the learning-curve band.
pub fn curve_band(runs: &[Vec<f64>], reps: usize, seed: u64) -> Vec<Estimate> {
    let len = runs.iter().map(Vec::len).min().unwrap_or(0);
    // One set of resampled runs per replicate, shared by every episode, so the band
    // is that of whole curves.
    let draws = Draws::new(runs.len(), reps, seed);
    (0..len)
        .map(|i| {
            let col: Vec<f64> = runs.iter().map(|r| r[i]).collect();
            draws.estimate(&col, mean)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Shared draws give one interval: the same values and draws give the same
    /// estimate whichever comparison asks, and P(a > b) over paired draws stays in
    /// [0, 1] around the point value; with one run the interval is the point.
    #[test]
    fn shared_draws_give_one_interval_per_set_of_runs() {
        let a: Vec<f64> = (0..10).map(|i| f64::from(i) * 3.0).collect();
        let b: Vec<f64> = (0..10).map(|i| f64::from(i) * 2.0 + 1.0).collect();
        let (da, db) = (Draws::new(10, 2000, 5), Draws::new(10, 2000, 6));
        assert_eq!(da.estimate(&a, iqm), da.estimate(&a, iqm));
        assert_eq!(Draws::new(10, 2000, 5), da, "the same seed, the same draws");
        let e = da.estimate(&a, iqm);
        assert!(e.lo <= e.value && e.value <= e.hi && e.lo < e.hi, "{e:?}");
        let p = da.prob_improvement(&a, &db, &b);
        assert_eq!(p.value, prob_improvement(&a, &b));
        assert!(0.0 <= p.lo && p.lo <= p.value && p.value <= p.hi && p.hi <= 1.0, "{p:?}");
        let one = Draws::new(1, 2000, 5).estimate(&[4.0], iqm);
        assert_eq!((one.lo, one.value, one.hi), (4.0, 4.0, 4.0));
    }

    #[test]
    fn median_takes_the_middle_or_the_mean_of_the_middle_two() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn iqm_trims_a_quarter_each_side() {
        // n = 8: the middle four.
        assert_eq!(iqm(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 100.0]), 4.5);
        // n = 5: [1.25, 3.75) covers 0.75 of the 2nd, all of the 3rd, 0.75 of the 4th.
        let v = iqm(&[10.0, 1.0, 2.0, 3.0, 4.0]);
        assert!((v - (2.0 * 0.75 + 3.0 + 4.0 * 0.75) / 2.5).abs() < 1e-12, "{v}");
        assert_eq!(iqm(&[7.0]), 7.0);
        assert!(iqm(&[]).is_nan());
    }

    #[test]
    fn bootstrap_interval_contains_the_estimate_and_shrinks_with_more_runs() {
        let few: Vec<f64> = (0..5).map(f64::from).collect();
        let many: Vec<f64> = (0..200).map(|i| f64::from(i % 5)).collect();
        let a = bootstrap(&few, mean, 2000, 1);
        let b = bootstrap(&many, mean, 2000, 1);
        assert!(a.lo <= a.value && a.value <= a.hi && a.hi > a.lo);
        assert!((b.hi - b.lo) < (a.hi - a.lo) / 3.0, "{a:?} {b:?}");
        assert_eq!(bootstrap(&few, mean, 2000, 1), a, "deterministic per seed");
    }

    #[test]
    fn probability_of_improvement_counts_pairs_and_ties() {
        assert_eq!(prob_improvement(&[2.0, 3.0], &[1.0, 1.0]), 1.0);
        assert_eq!(prob_improvement(&[1.0], &[1.0]), 0.5);
        assert_eq!(prob_improvement(&[1.0, 3.0], &[2.0]), 0.5);
        let e = prob_improvement_ci(&[5.0, 6.0, 7.0], &[1.0, 2.0, 6.0], 1000, 3);
        assert!(e.lo <= e.value && e.value <= e.hi && e.value > 0.5);
    }

    /// Splits listed one by one: the p-value the dynamic programme counts.
    fn brute_force_p(a: &[f64], b: &[f64]) -> f64 {
        let pooled: Vec<f64> = a.iter().chain(b).copied().collect();
        let n = pooled.len();
        let u = |x: &[f64], y: &[f64]| prob_improvement(x, y) * (x.len() * y.len()) as f64;
        let centre = (a.len() * b.len()) as f64 / 2.0;
        let d_obs = (u(a, b) - centre).abs();
        let (mut hit, mut all) = (0u64, 0u64);
        for mask in 0u32..(1 << n) {
            if mask.count_ones() as usize != a.len() {
                continue;
            }
            let pick = |inside: bool| -> Vec<f64> {
                (0..n).filter(|i| (mask >> i & 1 == 1) == inside).map(|i| pooled[i]).collect()
            };
            let (x, y) = (pick(true), pick(false));
            all += 1;
            if (u(&x, &y) - centre).abs() >= d_obs - 1e-9 {
                hit += 1;
            }
        }
        hit as f64 / all as f64
    }

    #[test]
    fn mann_whitney_is_exact() {
        // Complete separation of 5 and 5: the two most extreme of C(10, 5) = 252 splits.
        let a = [6.0, 7.0, 8.0, 9.0, 10.0];
        let b = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert!((mann_whitney_p(&a, &b) - 2.0 / 252.0).abs() < 1e-12);
        assert_eq!(mann_whitney_p(&a, &b), mann_whitney_p(&b, &a), "two-sided");
        // Identical groups: every split is at least as extreme.
        assert_eq!(mann_whitney_p(&[3.0, 3.0], &[3.0, 3.0]), 1.0);
        // 10 vs 10, complete separation: 2 / C(20, 10).
        let hi: Vec<f64> = (10..20).map(f64::from).collect();
        let lo: Vec<f64> = (0..10).map(f64::from).collect();
        assert!((mann_whitney_p(&hi, &lo) - 2.0 / 184_756.0).abs() < 1e-15);
        // Against listing every split, with ties, unequal sizes and overlap.
        for (a, b) in [
            (vec![9.4, 9.6, 10.0, 31.0, 12.5], vec![9.4, 22.0, 50.0, 10.0, 9.4, 80.0]),
            (vec![1.0, 2.0, 2.0, 3.0], vec![2.0, 3.0, 3.0, 4.0, 5.0, 5.0, 6.0]),
            (vec![5.0, 1.0, 4.0], vec![2.0, 3.0]),
        ] {
            let (dp, brute) = (mann_whitney_p(&a, &b), brute_force_p(&a, &b));
            assert!((dp - brute).abs() < 1e-12, "{a:?} {b:?}: {dp} vs {brute}");
        }
        assert!(mann_whitney_p(&[], &[1.0]).is_nan());
        assert!(mann_whitney_p(&[f64::NAN], &[1.0]).is_nan());
    }

    #[test]
    fn holm_steps_down_and_keeps_order() {
        let adj = holm(&[0.01, 0.04, 0.03, f64::NAN, 0.5]);
        // m = 4: 0.01·4, then max(0.04, 0.03·3 = 0.09), then max(0.09, 0.04·2), 0.5·1.
        let want = [0.04, 0.09, 0.09, f64::NAN, 0.5];
        for (x, w) in adj.iter().zip(want) {
            assert!(x.is_nan() && w.is_nan() || (x - w).abs() < 1e-12, "{adj:?}");
        }
        assert_eq!(holm(&[0.3, 0.02]), vec![0.3, 0.04]);
        assert_eq!(holm(&[0.6, 0.7]), vec![1.0, 1.0], "capped at 1, and never below a smaller p's");
    }

    #[test]
    fn curve_band_is_over_the_common_length() {
        let runs = vec![vec![1.0, 2.0, 3.0], vec![3.0, 4.0]];
        let band = curve_band(&runs, 500, 2);
        assert_eq!(band.len(), 2);
        assert_eq!(band[0].value, 2.0);
        assert!(band[1].lo >= 2.0 && band[1].hi <= 4.0);
    }
}
