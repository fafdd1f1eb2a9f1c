//! Statistics for comparing training runs across seeds, after Agarwal et al. (2021),
//! "Deep RL at the Edge of the Statistical Precipice": the interquartile mean (IQM),
//! percentile bootstrap confidence intervals (stratified over tasks; here one task,
//! CartPole, so runs are resampled within each condition), and the probability that
//! one condition's run beats another's.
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

/// `stat` of `xs` with a 95% CI from `reps` resamples of the runs with replacement.
pub fn bootstrap(xs: &[f64], stat: impl Fn(&[f64]) -> f64, reps: usize, seed: u64) -> Estimate {
    let value = stat(xs);
    if xs.len() < 2 {
        return Estimate { value, lo: value, hi: value };
    }
    let mut rng = StdRng::seed_from_u64(seed);
    let mut buf = vec![0.0; xs.len()];
    let mut stats: Vec<f64> = (0..reps)
        .map(|_| {
            for b in buf.iter_mut() {
                *b = xs[rng.random_range(0..xs.len())];
            }
            stat(&buf)
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    Estimate { value, lo: quantile(&stats, 0.025), hi: quantile(&stats, 0.975) }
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
    let mut stats: Vec<f64> = (0..reps)
        .map(|_| {
            ra.iter_mut().for_each(|v| *v = a[rng.random_range(0..a.len())]);
            rb.iter_mut().for_each(|v| *v = b[rng.random_range(0..b.len())]);
            prob_improvement(&ra, &rb)
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    Estimate { value, lo: quantile(&stats, 0.025), hi: quantile(&stats, 0.975) }
}

/// Per-index mean across runs with a 95% bootstrap band (runs resampled), over the
/// indices every run has: the learning-curve band.
pub fn curve_band(runs: &[Vec<f64>], reps: usize, seed: u64) -> Vec<Estimate> {
    let len = runs.iter().map(Vec::len).min().unwrap_or(0);
    let mut rng = StdRng::seed_from_u64(seed);
    // One set of resampled run indices per replicate, shared by every episode, so the
    // band is that of whole curves.
    let picks: Vec<Vec<usize>> =
        (0..reps).map(|_| (0..runs.len()).map(|_| rng.random_range(0..runs.len())).collect()).collect();
    (0..len)
        .map(|i| {
            let col: Vec<f64> = runs.iter().map(|r| r[i]).collect();
            let mut stats: Vec<f64> =
                picks.iter().map(|p| p.iter().map(|&k| col[k]).sum::<f64>() / p.len() as f64).collect();
            stats.sort_by(f64::total_cmp);
            let value = mean(&col);
            if runs.len() < 2 {
                Estimate { value, lo: value, hi: value }
            } else {
                Estimate { value, lo: quantile(&stats, 0.025), hi: quantile(&stats, 0.975) }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn curve_band_is_over_the_common_length() {
        let runs = vec![vec![1.0, 2.0, 3.0], vec![3.0, 4.0]];
        let band = curve_band(&runs, 500, 2);
        assert_eq!(band.len(), 2);
        assert_eq!(band[0].value, 2.0);
        assert!(band[1].lo >= 2.0 && band[1].hi <= 4.0);
    }
}
