//! The study's runs: read from their directories (`metrics.csv`, `evals.csv`,
//! `summary.json`) or from the committed `study.csv`, `long.csv` and `curves.csv`,
//! and those CSVs written from them.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::Value;

use super::{CURVES_HEADER, LONG, OSCILLATION_EPISODES, STUDY_HEADER, WINDOW};
use crate::plot::{read_json, ReportError};
use crate::stats::{mean, std};

/// Means of the full [`WINDOW`]-episode windows of `returns`: entry i is the mean of
/// episodes i+1 ..= i+WINDOW (none for fewer than WINDOW episodes).
pub fn full_window_means(returns: &[f64]) -> Vec<f64> {
    returns.windows(WINDOW).map(mean).collect()
}

/// One finished run.
#[derive(Debug, Clone)]
pub struct Run {
    /// Experiment name.
    pub experiment: String,
    /// Condition name.
    pub condition: String,
    /// Seed.
    pub seed: u64,
    /// Episodes the run finished in all.
    pub episodes: u64,
    /// Env steps of the whole run.
    pub env_steps: u64,
    /// Return of each episode in finish order.
    pub returns: Vec<f64>,
    /// Length of each episode.
    pub lengths: Vec<u64>,
    /// Greedy evaluation at the end of the run.
    pub eval_mean_return: f64,
    /// First solving evaluation, if any.
    pub solved_at_env_steps: Option<u64>,
    /// The run's episode budget (`--episodes`).
    pub episode_budget: usize,
    /// The run's env-step budget (`--min-env-steps`).
    pub step_budget: u64,
    /// Updates the learner made over the whole run (`summary.json`).
    pub updates: Option<u64>,
    /// The seed the run was started with (`config.json`'s `train.run.seed`: the A/A
    /// pair's `b` runs use seeds 1001 on while their directories say seed-1 on).
    pub seed_used: Option<u64>,
    /// ε logged with the first episode that ended at or past
    /// [`EPSILON_AT_ENV_STEPS`] env steps of the run.
    pub epsilon_at_steps: Option<f64>,
    /// ε logged with the episode that ends the run's best full running mean (the
    /// peak that forgetting is measured from).
    pub epsilon_at_peak: Option<f64>,
}

/// The env step at which the study reports each run's ε (`epsilon_at_2000_env_steps`).
pub const EPSILON_AT_ENV_STEPS: u64 = 2000;

impl Run {
    /// Mean return of the last [`WINDOW`] of the first `episode_budget` episodes.
    pub fn score_episodes(&self) -> f64 {
        let n = self.returns.len().min(self.episode_budget);
        mean(&self.returns[n.saturating_sub(WINDOW)..n])
    }

    /// Oscillation: standard deviation of the per-episode return over the last
    /// [`OSCILLATION_EPISODES`] episodes of the episode budget.
    pub fn oscillation(&self) -> f64 {
        let n = self.returns.len().min(self.episode_budget);
        std(&self.returns[n.saturating_sub(OSCILLATION_EPISODES)..n])
    }

    /// Forgetting: the best full [`WINDOW`]-episode running mean within the episode
    /// budget minus the final one (0 for a run that ends at its best; NaN for a run of
    /// fewer than WINDOW episodes).
    pub fn forgetting(&self) -> f64 {
        let means = self.window_means();
        let peak = means.iter().copied().fold(f64::NAN, f64::max);
        means.last().map_or(f64::NAN, |last| peak - last)
    }

    /// First episode (1-based) at which a full [`WINDOW`]-episode running mean
    /// reaches `level` (so never before episode WINDOW).
    pub fn episodes_to(&self, level: f64) -> Option<usize> {
        self.window_means().iter().position(|m| *m >= level).map(|i| i + WINDOW)
    }

    /// [`full_window_means`] of the episode budget's returns.
    pub fn window_means(&self) -> Vec<f64> {
        full_window_means(&self.returns[..self.returns.len().min(self.episode_budget)])
    }

    /// Mean return of the last [`WINDOW`] episodes finished within `step_budget` env
    /// steps (NaN without a step budget, or if no episode finished within it).
    pub fn score_steps(&self) -> f64 {
        if self.step_budget == 0 {
            return f64::NAN;
        }
        let mut total = 0u64;
        let n = self
            .lengths
            .iter()
            .take_while(|&&l| {
                total += l;
                total <= self.step_budget
            })
            .count();
        mean(&self.returns[n.saturating_sub(WINDOW)..n])
    }
}

/// A run's `metrics.csv`, a row an episode in finish order.
#[derive(Debug, Default)]
struct Metrics {
    returns: Vec<f64>,
    lengths: Vec<u64>,
    /// ε at each episode's end.
    epsilons: Vec<f64>,
    /// The run's env steps at each episode's end.
    env_steps: Vec<u64>,
}

fn read_metrics(path: &Path) -> Result<Metrics, ReportError> {
    let text = std::fs::read_to_string(path).map_err(ReportError::io(path))?;
    let fmt = |problem: String| ReportError::Format { path: path.to_owned(), problem };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or_else(|| fmt("empty".into()))?.split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).ok_or_else(|| fmt(format!("no {name:?} column")));
    let (rc, lc, ec, sc) = (col("return")?, col("length")?, col("epsilon")?, col("env_steps")?);
    let mut m = Metrics::default();
    for (i, l) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let f: Vec<&str> = l.split(',').collect();
        let bad = || fmt(format!("line {}: {l:?}", i + 2));
        m.returns.push(f.get(rc).and_then(|v| v.parse().ok()).ok_or_else(bad)?);
        m.lengths.push(f.get(lc).and_then(|v| v.parse().ok()).ok_or_else(bad)?);
        m.epsilons.push(f.get(ec).and_then(|v| v.parse().ok()).ok_or_else(bad)?);
        m.env_steps.push(f.get(sc).and_then(|v| v.parse().ok()).ok_or_else(bad)?);
    }
    Ok(m)
}

/// ε of the first episode that ended at or past `env_steps`, and of the episode that
/// ends the best full running mean within the first `budget` episodes.
fn epsilons_of(m: &Metrics, budget: usize) -> (Option<f64>, Option<f64>) {
    let at_steps = m.env_steps.iter().position(|&s| s >= EPSILON_AT_ENV_STEPS).map(|i| m.epsilons[i]);
    let means = full_window_means(&m.returns[..m.returns.len().min(budget)]);
    let peak = means.iter().enumerate().fold(None, |best: Option<(usize, f64)>, (i, &v)| match best {
        Some((_, b)) if b >= v => best,
        _ => Some((i, v)),
    });
    (at_steps, peak.map(|(i, _)| m.epsilons[i + WINDOW - 1]))
}

/// Reads one run directory.
pub fn read_run(dir: &Path, experiment: &str, condition: &str, seed: u64) -> Result<Run, ReportError> {
    let sp = dir.join("summary.json");
    let s = read_json(&sp)?;
    let cp = dir.join("config.json");
    let c = read_json(&cp)?;
    let m = read_metrics(&dir.join("metrics.csv"))?;
    let u = |v: &Value, path: &Path, k: &[&str]| {
        let mut cur = v;
        for key in k {
            cur = cur.get(key).unwrap_or(&Value::Null);
        }
        cur.as_u64()
            .ok_or_else(|| ReportError::Format { path: path.to_owned(), problem: format!("no {}", k.join(".")) })
    };
    let episode_budget = u(&c, &cp, &["train", "run", "episodes"]).unwrap_or(u64::MAX) as usize;
    let (epsilon_at_steps, epsilon_at_peak) = epsilons_of(&m, episode_budget);
    Ok(Run {
        experiment: experiment.into(),
        condition: condition.into(),
        seed,
        episodes: u(&s, &sp, &["episodes"])?,
        env_steps: u(&s, &sp, &["env_steps"])?,
        returns: m.returns,
        lengths: m.lengths,
        eval_mean_return: s.get("eval_mean_return").and_then(Value::as_f64).unwrap_or(f64::NAN),
        solved_at_env_steps: s.get("solved_at_env_steps").and_then(Value::as_u64),
        episode_budget,
        step_budget: u(&c, &cp, &["train", "run", "min_env_steps"]).unwrap_or(0),
        updates: u(&s, &sp, &["updates"]).ok(),
        seed_used: u(&c, &cp, &["train", "run", "seed"]).ok(),
        epsilon_at_steps,
        epsilon_at_peak,
    })
}

/// Every finished run under `dir`, sorted by experiment, condition (numbers in
/// numeric order), seed; without run directories, the runs of the report's own
/// `study.csv` and `curves.csv` there.
pub fn read_study(dir: &Path) -> Result<Vec<Run>, ReportError> {
    let mut runs = Vec::new();
    let subdirs = |p: &Path| -> Result<Vec<(String, PathBuf)>, ReportError> {
        let mut v: Vec<(String, PathBuf)> = std::fs::read_dir(p)
            .map_err(ReportError::io(p))?
            .flatten()
            .filter(|e| e.path().is_dir())
            .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
            .collect();
        v.sort();
        Ok(v)
    };
    for (e, ep) in subdirs(dir)? {
        for (c, cp) in subdirs(&ep)? {
            for (s, sp) in subdirs(&cp)? {
                let Some(seed) = s.strip_prefix("seed-").and_then(|n| n.parse().ok()) else { continue };
                if sp.join("summary.json").exists() {
                    runs.push(read_run(&sp, &e, &c, seed)?);
                }
            }
        }
    }
    if runs.is_empty() && dir.join("curves.csv").exists() {
        runs = read_report_csvs(dir)?;
    }
    if runs.is_empty() {
        return Err(ReportError::Empty {
            path: dir.to_owned(),
            expected: "finished runs (<experiment>/<condition>/seed-<n>/summary.json)",
        });
    }
    runs.sort_by(|a, b| {
        (&a.experiment, natural(&a.condition), a.seed).cmp(&(&b.experiment, natural(&b.condition), b.seed))
    });
    Ok(runs)
}

/// Sort key that orders `buf-300` before `buf-1300` and `eps-0.05` before `eps-0.2`.
fn natural(s: &str) -> (String, u64) {
    let num: String = s.chars().skip_while(|c| !c.is_ascii_digit()).collect();
    let prefix: String = s.chars().take_while(|c| !c.is_ascii_digit()).collect();
    let v = num.parse::<f64>().map_or(u64::MAX, |x| (x * 1e6) as u64);
    (prefix, v)
}

/// `study.csv` (the runs of every experiment but [`LONG`]) or with `long`, `long.csv`
/// (the runs of [`LONG`]).
pub fn study_csv(runs: &[Run], long: bool) -> String {
    let mut s = format!("{STUDY_HEADER}\n");
    for r in runs.iter().filter(|r| (r.experiment == LONG) == long) {
        let opt = |v: Option<u64>| v.map_or(String::new(), |v| v.to_string());
        let eps = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.4}"));
        let _ = writeln!(
            s,
            "{},{},{},{},{},{:.2},{:.2},{},{},{:.2},{},{},{},{},{}",
            r.experiment,
            r.condition,
            r.seed,
            r.episodes,
            r.env_steps,
            r.score_episodes(),
            r.eval_mean_return,
            opt(r.solved_at_env_steps),
            r.step_budget,
            r.score_steps(),
            r.episode_budget,
            opt(r.updates),
            opt(r.seed_used),
            eps(r.epsilon_at_steps),
            eps(r.epsilon_at_peak),
        );
    }
    s
}

/// Episodes a run's scores and curves use: the episode budget, or more if the
/// env-step budget spans more.
pub(super) fn episodes_used(r: &Run) -> usize {
    let mut total = 0u64;
    let within = r.lengths.iter().take_while(|&&l| {
        total += l;
        total <= r.step_budget
    });
    within.count().max(r.episode_budget).min(r.returns.len())
}

/// `curves.csv`: the episodes of every run that the scores and figures use.
pub fn curves_csv(runs: &[Run]) -> String {
    let mut s = format!("{CURVES_HEADER}\n");
    for r in runs {
        for (ret, len) in r.returns.iter().zip(&r.lengths).take(episodes_used(r)) {
            let _ = writeln!(s, "{},{},{},{},{}", r.experiment, r.condition, r.seed, ret, len);
        }
    }
    s
}

/// Rebuilds the runs from a report's own `study.csv` and `curves.csv` (when the run
/// directories are not there, e.g. in `docs/study/`).
pub fn read_report_csvs(dir: &Path) -> Result<Vec<Run>, ReportError> {
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read_to_string(&path).map_err(ReportError::io(&path)).map(|t| (path, t))
    };
    let mut tables = vec![read("study.csv")?];
    if dir.join("long.csv").exists() {
        tables.push(read("long.csv")?);
    }
    let (cp, curves) = read("curves.csv")?;
    let bad = |path: &Path, line: usize, text: &str| ReportError::Format {
        path: path.to_owned(),
        problem: format!("line {line}: {text:?}"),
    };
    let mut runs = Vec::new();
    for (sp, study) in &tables {
        for (i, l) in study.lines().enumerate().skip(1).filter(|(_, l)| !l.is_empty()) {
            let f: Vec<&str> = l.split(',').collect();
            let num = |k: usize| f.get(k).and_then(|v| v.parse::<u64>().ok());
            let (Some(seed), Some(episodes), Some(env_steps), Some(step_budget), Some(episode_budget)) =
                (num(2), num(3), num(4), num(8), num(10))
            else {
                return Err(bad(sp, i + 1, l));
            };
            let float = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok());
            runs.push(Run {
                experiment: f[0].into(),
                condition: f[1].into(),
                seed,
                episodes,
                env_steps,
                returns: Vec::new(),
                lengths: Vec::new(),
                eval_mean_return: float(6).unwrap_or(f64::NAN),
                solved_at_env_steps: num(7),
                episode_budget: episode_budget as usize,
                step_budget,
                updates: num(11),
                seed_used: num(12),
                epsilon_at_steps: float(13),
                epsilon_at_peak: float(14),
            });
        }
    }
    for (i, l) in curves.lines().enumerate().skip(1).filter(|(_, l)| !l.is_empty()) {
        let f: Vec<&str> = l.split(',').collect();
        let (Some(seed), Some(ret), Some(len)) = (
            f.get(2).and_then(|v| v.parse::<u64>().ok()),
            f.get(3).and_then(|v| v.parse::<f64>().ok()),
            f.get(4).and_then(|v| v.parse::<u64>().ok()),
        ) else {
            return Err(bad(&cp, i + 1, l));
        };
        let run = runs
            .iter_mut()
            .find(|r| r.experiment == f[0] && r.condition == f[1] && r.seed == seed)
            .ok_or_else(|| bad(&cp, i + 1, l))?;
        run.returns.push(ret);
        run.lengths.push(len);
    }
    Ok(runs)
}

/// The experiments of `runs` in order, each once.
pub(super) fn experiments(runs: &[Run]) -> Vec<&str> {
    let mut v: Vec<&str> = Vec::new();
    for r in runs {
        if !v.contains(&r.experiment.as_str()) {
            v.push(&r.experiment);
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ε is read at the first episode that ends at or past 2 000 env steps, and at the
    /// episode that ends the best full running mean of the episode budget.
    #[test]
    fn epsilon_is_read_at_the_fixed_points() {
        let n = 60;
        let mut m = Metrics::default();
        for i in 0..n {
            // A hump: returns rise to episode 30 and fall; ε falls by 0.01 an episode.
            m.returns.push(if i < 30 { i as f64 } else { (60 - i) as f64 });
            m.lengths.push(50);
            m.epsilons.push(1.0 - 0.01 * i as f64);
            m.env_steps.push(50 * (i as u64 + 1));
        }
        let (at_steps, at_peak) = epsilons_of(&m, n);
        // 2 000 env steps are reached at the end of episode 40 (index 39).
        assert_eq!(at_steps, Some(1.0 - 0.01 * 39.0));
        // The best 20-episode window ends at the hump's top.
        let means = full_window_means(&m.returns);
        // The first of equal best windows (the hump is symmetric).
        let top = means.iter().copied().fold(f64::MIN, f64::max);
        let best = means.iter().position(|&v| v == top).unwrap();
        assert_eq!(at_peak, Some(m.epsilons[best + WINDOW - 1]));
        // A run that never reaches 2 000 env steps has no ε there.
        let short = Metrics { env_steps: vec![10; n], ..m };
        assert_eq!(epsilons_of(&short, n).0, None);
    }
}
