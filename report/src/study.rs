//! The report of `scripts/experiments.sh`: `study.csv`, `study.md` and one figure per
//! experiment, from the run directories `DIR/<experiment>/<condition>/seed-<n>/`.
//!
//! Two budgets are compared, because a condition whose episodes are long gets more
//! env steps (and updates) out of the same number of episodes:
//! - the **episode budget**: the first `episodes` episodes of each run (by finish
//!   order in `metrics.csv`), scored by the mean return of the last 20 of them;
//! - the **env-step budget**: the episodes finished within the first `env_steps` env
//!   steps (cumulative episode length), scored the same way.
//!
//! Statistics follow [`crate::stats`]: IQM over runs with a 95% bootstrap CI, mean
//! curves across seeds with a 95% bootstrap band, and the probability of improvement
//! of each condition over the experiment's reference condition, with an exact
//! Mann–Whitney p-value Holm-corrected over the study's comparisons (the scores one
//! family, forgetting and oscillation the other). Running
//! means (forgetting, "reached", the curves) use full 20-episode windows only, so no
//! mean of a few early episodes can be a run's peak.
//!
//! The experiment `long` (1000-episode runs) is reported like the others but its rows
//! go to `long.csv` (the columns of `study.csv`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use serde_json::Value;

use crate::plot::{draw_legend, read_json, ReportError};
use crate::stats::{bootstrap, curve_band, holm, iqm, mann_whitney_p, mean, prob_improvement_ci, std, Estimate};

/// Bootstrap resamples for every interval.
pub const BOOTSTRAP_REPS: usize = 5000;
/// Episodes in the score window and the curves' running mean.
pub const WINDOW: usize = 20;
/// Episodes over which oscillation is measured.
pub const OSCILLATION_EPISODES: usize = 50;
/// Running-mean return counted as "reaching a high return" (episodes-to-level column).
pub const LEVEL: f64 = 100.0;
/// Header of `study.csv`.
pub const STUDY_HEADER: &str = "experiment,condition,seed,episodes,env_steps,mean_return_last_20,eval_mean_return,solved_at_env_steps,budget_env_steps,mean_return_last_20_at_budget,budget_episodes";
/// Header of `curves.csv`: every episode the figures use, so they can be redrawn
/// without the run directories.
pub const CURVES_HEADER: &str = "experiment,condition,seed,return,length";
/// The experiment whose rows go to `long.csv` rather than `study.csv`.
pub const LONG: &str = "long";
/// Significance level of every test, after Holm's correction over the study.
pub const ALPHA: f64 = 0.05;
/// A condition is shown no worse than its reference when the lower end of the 95% CI
/// of P(condition > reference) is at least 0.5 − this margin.
pub const NON_INFERIORITY_MARGIN: f64 = 0.2;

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
}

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

fn read_metrics(path: &Path) -> Result<(Vec<f64>, Vec<u64>), ReportError> {
    let text = std::fs::read_to_string(path).map_err(ReportError::io(path))?;
    let fmt = |problem: String| ReportError::Format { path: path.to_owned(), problem };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or_else(|| fmt("empty".into()))?.split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).ok_or_else(|| fmt(format!("no {name:?} column")));
    let (rc, lc) = (col("return")?, col("length")?);
    let (mut returns, mut lengths) = (Vec::new(), Vec::new());
    for (i, l) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let f: Vec<&str> = l.split(',').collect();
        let bad = || fmt(format!("line {}: {l:?}", i + 2));
        returns.push(f.get(rc).and_then(|v| v.parse().ok()).ok_or_else(bad)?);
        lengths.push(f.get(lc).and_then(|v| v.parse().ok()).ok_or_else(bad)?);
    }
    Ok((returns, lengths))
}

/// Reads one run directory.
pub fn read_run(dir: &Path, experiment: &str, condition: &str, seed: u64) -> Result<Run, ReportError> {
    let sp = dir.join("summary.json");
    let s = read_json(&sp)?;
    let cp = dir.join("config.json");
    let c = read_json(&cp)?;
    let (returns, lengths) = read_metrics(&dir.join("metrics.csv"))?;
    let u = |v: &Value, path: &Path, k: &[&str]| {
        let mut cur = v;
        for key in k {
            cur = cur.get(key).unwrap_or(&Value::Null);
        }
        cur.as_u64()
            .ok_or_else(|| ReportError::Format { path: path.to_owned(), problem: format!("no {}", k.join(".")) })
    };
    Ok(Run {
        experiment: experiment.into(),
        condition: condition.into(),
        seed,
        episodes: u(&s, &sp, &["episodes"])?,
        env_steps: u(&s, &sp, &["env_steps"])?,
        returns,
        lengths,
        eval_mean_return: s.get("eval_mean_return").and_then(Value::as_f64).unwrap_or(f64::NAN),
        solved_at_env_steps: s.get("solved_at_env_steps").and_then(Value::as_u64),
        episode_budget: u(&c, &cp, &["train", "run", "episodes"]).unwrap_or(u64::MAX) as usize,
        step_budget: u(&c, &cp, &["train", "run", "min_env_steps"]).unwrap_or(0),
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
        let _ = writeln!(
            s,
            "{},{},{},{},{},{:.2},{:.2},{},{},{:.2},{}",
            r.experiment,
            r.condition,
            r.seed,
            r.episodes,
            r.env_steps,
            r.score_episodes(),
            r.eval_mean_return,
            r.solved_at_env_steps.map_or(String::new(), |v| v.to_string()),
            r.step_budget,
            r.score_steps(),
            r.episode_budget
        );
    }
    s
}

/// Episodes a run's scores and curves use: the episode budget, or more if the
/// env-step budget spans more.
fn episodes_used(r: &Run) -> usize {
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
            runs.push(Run {
                experiment: f[0].into(),
                condition: f[1].into(),
                seed,
                episodes,
                env_steps,
                returns: Vec::new(),
                lengths: Vec::new(),
                eval_mean_return: f.get(6).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN),
                solved_at_env_steps: num(7),
                episode_budget: episode_budget as usize,
                step_budget,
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

/// The runs of `experiment` by condition, the reference condition first.
fn by_condition<'a>(runs: &'a [Run], experiment: &str) -> Vec<(String, Vec<&'a Run>)> {
    let mut m: Vec<(String, Vec<&Run>)> = Vec::new();
    for r in runs.iter().filter(|r| r.experiment == experiment) {
        match m.iter_mut().find(|(c, _)| *c == r.condition) {
            Some((_, v)) => v.push(r),
            None => m.push((r.condition.clone(), vec![r])),
        }
    }
    if let Some(i) = m.iter().position(|(c, _)| c == reference(experiment)) {
        let r = m.remove(i);
        m.insert(0, r);
    }
    m
}

fn fmt_est(e: Estimate) -> String {
    if e.value.is_nan() {
        return "–".into();
    }
    format!("{:.1} [{:.1}, {:.1}]", e.value, e.lo, e.hi)
}

/// The reference condition of an experiment (the original study's setting), if present.
pub fn reference(experiment: &str) -> &'static str {
    match experiment {
        "epsilon" => "eps-0.09",
        "buffer" => "buf-10000",
        "frames" => "k-4",
        "algo" | "inline" | "long" => "dqn",
        "aa" => "a",
        "target" => "target",
        "replay" => "replay",
        "faithful" => "faithful",
        _ => "",
    }
}

/// What a comparison compares: a run's score at one of the two budgets, or (a second
/// family of tests, for the claims about stability) its forgetting or oscillation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    /// The score within the first `episodes` episodes ([`Run::score_episodes`]).
    Episodes,
    /// The score within the first `env_steps` env steps ([`Run::score_steps`]).
    EnvSteps,
    /// [`Run::forgetting`].
    Forgetting,
    /// [`Run::oscillation`].
    Oscillation,
}

impl Measure {
    /// Every measure, in the order of the comparisons table.
    pub const ALL: [Measure; 4] = [Measure::Episodes, Measure::EnvSteps, Measure::Forgetting, Measure::Oscillation];

    fn of(self, r: &Run) -> f64 {
        match self {
            Measure::Episodes => r.score_episodes(),
            Measure::EnvSteps => r.score_steps(),
            Measure::Forgetting => r.forgetting(),
            Measure::Oscillation => r.oscillation(),
        }
    }

    /// Its name in the comparisons table.
    pub fn name(self) -> &'static str {
        match self {
            Measure::Episodes => "score, episode budget",
            Measure::EnvSteps => "score, env-step budget",
            Measure::Forgetting => "forgetting",
            Measure::Oscillation => "oscillation",
        }
    }

    /// The family its tests are corrected within: the scores, or the run-shape
    /// measures (forgetting and oscillation).
    pub fn family(self) -> &'static str {
        match self {
            Measure::Episodes | Measure::EnvSteps => "score",
            Measure::Forgetting | Measure::Oscillation => "shape",
        }
    }
}

/// One condition against its experiment's reference condition on one measure.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Experiment.
    pub experiment: String,
    /// The condition compared.
    pub condition: String,
    /// What it is compared with: the experiment's reference condition, or for a
    /// comparison across experiments `<experiment>/<condition>`.
    pub reference: String,
    /// What is compared.
    pub measure: Measure,
    /// Runs of the condition and of the reference.
    pub runs: (usize, usize),
    /// P(the measure of a run of the condition is above a reference run's), 95% bootstrap CI.
    pub p_improvement: Estimate,
    /// Exact two-sided Mann–Whitney p-value of the two sets of measures.
    pub p_value: f64,
    /// `p_value` after Holm's correction over every comparison of the study in the
    /// measure's family.
    pub p_holm: f64,
}

impl Comparison {
    /// The difference rule: "higher" or "lower" when the Holm-corrected p-value is
    /// below [`ALPHA`] (the direction from P(>ref)), otherwise "not shown".
    pub fn difference(&self) -> &'static str {
        if self.p_holm < ALPHA {
            if self.p_improvement.value > 0.5 {
                "higher"
            } else {
                "lower"
            }
        } else {
            "not shown"
        }
    }

    /// The non-inferiority rule: "no worse" is shown only when the lower end of the CI
    /// of P(>ref) is at least 0.5 − [`NON_INFERIORITY_MARGIN`].
    pub fn no_worse(&self) -> bool {
        self.p_improvement.lo >= 0.5 - NON_INFERIORITY_MARGIN
    }
}

/// Every comparison of a condition with its experiment's reference, on each measure
/// the runs have, with P(>ref), the exact p-value and the Holm-corrected p-value
/// within the measure's family over the whole study (every score row of the
/// comparisons table is one family, every forgetting and oscillation row the other).
pub fn comparisons(runs: &[Run]) -> Vec<Comparison> {
    let mut out = Vec::new();
    let mut compare = |e: &str, c: &str, rs: &[&Run], reference: String, refs: &[&Run], seed: u64| {
        for measure in Measure::ALL {
            let mine: Vec<f64> = rs.iter().map(|r| measure.of(r)).collect();
            let theirs: Vec<f64> = refs.iter().map(|r| measure.of(r)).collect();
            if mine.iter().chain(&theirs).any(|v| v.is_nan()) {
                continue;
            }
            out.push(Comparison {
                experiment: e.to_string(),
                condition: c.to_string(),
                reference: reference.clone(),
                measure,
                runs: (rs.len(), refs.len()),
                p_improvement: prob_improvement_ci(&mine, &theirs, BOOTSTRAP_REPS, seed + 100 * measure as u64),
                p_value: mann_whitney_p(&mine, &theirs),
                p_holm: f64::NAN,
            });
        }
    };
    for (k, e) in experiments(runs).iter().enumerate() {
        let groups = by_condition(runs, e);
        let refc = reference(e);
        let Some((_, refs)) = groups.iter().find(|(c, _)| c == refc) else { continue };
        for (i, (c, rs)) in groups.iter().enumerate().filter(|(_, (c, _))| c != refc) {
            compare(e, c, rs, refc.to_string(), refs, 1000 * k as u64 + i as u64 + 7);
        }
    }
    // Across experiments: the multi-process system against the one-process loop.
    for (i, c) in ["dqn", "ddqn"].iter().enumerate() {
        let of = |e: &str| runs.iter().filter(|r| r.experiment == e && r.condition == *c).collect::<Vec<_>>();
        let (multi, inline) = (of("algo"), of("inline"));
        if !multi.is_empty() && !inline.is_empty() {
            compare("algo", c, &multi, format!("inline/{c}"), &inline, 90_000 + 10 * i as u64);
        }
    }
    for family in ["score", "shape"] {
        let members: Vec<usize> = (0..out.len()).filter(|&i| out[i].measure.family() == family).collect();
        let adjusted = holm(&members.iter().map(|&i| out[i].p_value).collect::<Vec<_>>());
        for (&i, p) in members.iter().zip(adjusted) {
            out[i].p_holm = p;
        }
    }
    out
}

/// The experiments of `runs` in order, each once.
fn experiments(runs: &[Run]) -> Vec<&str> {
    let mut v: Vec<&str> = Vec::new();
    for r in runs {
        if !v.contains(&r.experiment.as_str()) {
            v.push(&r.experiment);
        }
    }
    v
}

fn fmt_p(p: f64) -> String {
    if p.is_nan() {
        "–".into()
    } else if p < 0.001 {
        format!("{p:.1e}")
    } else {
        format!("{p:.3}")
    }
}

/// `study.md`: per experiment, IQM with CIs under both budgets, P(>ref) with its exact
/// and Holm-corrected p-values, the run-shape metrics; then the A/A noise floor and
/// every comparison with the verdict its rules give.
pub fn study_md(runs: &[Run]) -> String {
    let all = comparisons(runs);
    let mut s = format!(
        "Scores are the mean return of a run's last {WINDOW} episodes within the budget; IQM over runs with a 95% \
         bootstrap CI (runs resampled within each condition). P(>ref) is the probability that a run of the \
         condition scores higher than a run of the reference condition, with a 95% bootstrap CI; beside it the \
         exact two-sided Mann–Whitney p-value, and in brackets that p-value after Holm's correction over all {} \
         score comparisons of this report. Oscillation: std of the return over the last {OSCILLATION_EPISODES} \
         episodes of the episode budget; forgetting: best full {WINDOW}-episode running mean minus the final \
         one; both IQM over runs. Reached: runs whose full {WINDOW}-episode running mean reached the level within \
         the episode budget.\n",
        all.iter().filter(|c| c.measure.family() == "score").count()
    );
    let cell = |e: &str, c: &str, b: Measure| match all
        .iter()
        .find(|x| x.experiment == e && x.condition == c && x.measure == b && x.reference == reference(e))
    {
        Some(x) => (fmt_pi(x.p_improvement), format!("{} ({})", fmt_p(x.p_value), fmt_p(x.p_holm))),
        None => ("–".into(), "–".into()),
    };
    for (k, e) in experiments(runs).iter().enumerate() {
        let groups = by_condition(runs, e);
        let ep_budget = groups.first().and_then(|g| g.1.first()).map_or(0, |r| r.episode_budget);
        let st_budget = groups.first().and_then(|g| g.1.first()).map_or(0, |r| r.step_budget);
        let st_head =
            if st_budget == 0 { "no env-step budget".to_string() } else { format!("IQM, {st_budget} env steps") };
        let refc = reference(e);
        let _ = write!(
            s,
            "\n### {e}\n\n| condition | runs | IQM, {ep_budget} episodes | P(>{refc}) | p (Holm) | {st_head} | \
             P(>{refc}) | p (Holm) | oscillation (IQM) | forgetting (IQM) | reached {LEVEL:.0} | mean env steps in \
             {ep_budget} episodes | final greedy eval (mean ± std) | solved |\n\
             |---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
        );
        for (i, (c, rs)) in groups.iter().enumerate() {
            let seed = 1000 * k as u64 + i as u64;
            let ep: Vec<f64> = rs.iter().map(|r| r.score_episodes()).collect();
            let st: Vec<f64> = rs.iter().map(|r| r.score_steps()).collect();
            let (ep_pi, ep_p) = cell(e, c, Measure::Episodes);
            let (st_pi, st_p) = cell(e, c, Measure::EnvSteps);
            let steps_in_budget: Vec<f64> =
                rs.iter().map(|r| r.lengths.iter().take(r.episode_budget).sum::<u64>() as f64).collect();
            let evals: Vec<f64> = rs.iter().map(|r| r.eval_mean_return).collect();
            let osc: Vec<f64> = rs.iter().map(|r| r.oscillation()).collect();
            let forget: Vec<f64> = rs.iter().map(|r| r.forgetting()).collect();
            let reached: Vec<usize> = rs.iter().filter_map(|r| r.episodes_to(LEVEL)).collect();
            let reached = if reached.is_empty() {
                format!("0/{}", rs.len())
            } else {
                let mut v = reached.clone();
                v.sort_unstable();
                format!("{}/{} (median episode {})", v.len(), rs.len(), v[(v.len() - 1) / 2])
            };
            let _ = writeln!(
                s,
                "| {c} | {} | {} | {ep_pi} | {ep_p} | {} | {st_pi} | {st_p} | {:.1} | {:.1} | {reached} | {:.0} | \
                 {:.1} ± {:.1} | {}/{} |",
                rs.len(),
                fmt_est(bootstrap(&ep, iqm, BOOTSTRAP_REPS, seed)),
                fmt_est(bootstrap(&st, iqm, BOOTSTRAP_REPS, seed + 1)),
                iqm(&osc),
                iqm(&forget),
                mean(&steps_in_budget),
                mean(&evals),
                std(&evals),
                rs.iter().filter(|r| r.solved_at_env_steps.is_some()).count(),
                rs.len()
            );
        }
    }
    let aa: Vec<&Comparison> = all.iter().filter(|c| c.experiment == "aa" && c.measure.family() == "score").collect();
    if !aa.is_empty() {
        let g = by_condition(runs, "aa");
        let _ = write!(
            s,
            "\n### Noise floor (A/A)\n\nThe reference setting run twice with different seeds (`b` with seeds 1001 \
             on). Two identical conditions differ here by:\n\n| measure | runs | IQM a | IQM b | P(b > a) | \
             distance from 0.5 | p (Holm) |\n|---|---|---|---|---|---|---|\n"
        );
        for c in aa {
            let score = |cond: &str| {
                g.iter()
                    .find(|x| x.0 == cond)
                    .map_or(f64::NAN, |x| iqm(&x.1.iter().map(|r| c.measure.of(r)).collect::<Vec<_>>()))
            };
            let _ = writeln!(
                s,
                "| {} | {} vs {} | {:.1} | {:.1} | {} | {:.2} | {} ({}) |",
                c.measure.name(),
                c.runs.0,
                c.runs.1,
                score("a"),
                score("b"),
                fmt_pi(c.p_improvement),
                (c.p_improvement.value - 0.5).abs(),
                fmt_p(c.p_value),
                fmt_p(c.p_holm)
            );
        }
        s.push_str("\nAn effect no larger than these is within this study's noise.\n");
    }
    let _ = write!(
        s,
        "\n### Comparisons and the verdicts of the rules\n\nDifference: \"higher\" or \"lower\" when the \
         Holm-corrected p is below {ALPHA}, else \"not shown\". No worse (scores only): shown when the lower end of \
         P(>ref)'s 95% CI is at least {:.2} (a margin of {NON_INFERIORITY_MARGIN} below an even chance), else \"not \
         shown\". Holm's correction runs over each table: the scores ({} tests), and forgetting and oscillation \
         ({} tests; P(>ref) there is the chance that a run forgets or oscillates more than a reference run).\n",
        0.5 - NON_INFERIORITY_MARGIN,
        all.iter().filter(|c| c.measure.family() == "score").count(),
        all.iter().filter(|c| c.measure.family() == "shape").count(),
    );
    for (family, title) in [("score", "Scores"), ("shape", "Forgetting and oscillation")] {
        let _ = write!(
            s,
            "\n#### {title}\n\n| experiment | condition | vs | measure | runs | P(>ref) | p | p (Holm) | difference | \
             no worse |\n|---|---|---|---|---|---|---|---|---|---|\n"
        );
        for c in all.iter().filter(|c| c.measure.family() == family) {
            let no_worse = match (family, c.no_worse()) {
                ("shape", _) => "–",
                (_, true) => "shown",
                (_, false) => "not shown",
            };
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} vs {} | {} | {} | {} | {} | {no_worse} |",
                c.experiment,
                c.condition,
                c.reference,
                c.measure.name(),
                c.runs.0,
                c.runs.1,
                fmt_pi(c.p_improvement),
                fmt_p(c.p_value),
                fmt_p(c.p_holm),
                c.difference(),
            );
        }
    }
    s
}

fn fmt_pi(e: Estimate) -> String {
    if e.value.is_nan() {
        return "–".into();
    }
    format!("{:.2} [{:.2}, {:.2}]", e.value, e.lo, e.hi)
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Draws `out`: per condition, the mean across seeds of the full 20-episode running
/// mean of return (from episode 20 on), with a 95% bootstrap band; for `buffer` also the final mean and std of
/// return against buffer size (the original's Figure 5).
pub fn experiment_png(runs: &[Run], experiment: &str, out: &Path) -> Result<(), ReportError> {
    let draw_err = |e: String| ReportError::Draw { path: out.to_owned(), problem: e };
    let _ = register_font("sans-serif", FontStyle::Normal, crate::plot::FONT);
    let groups = by_condition(runs, experiment);
    let wide = experiment == "buffer";
    let root = BitMapBackend::new(out, (if wide { 1500 } else { 1000 }, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
    let (left, right) = if wide { root.split_horizontally(1000) } else { (root.clone(), root.clone()) };
    let budget =
        groups.iter().flat_map(|g| g.1.iter()).map(|r| r.episode_budget.min(r.returns.len())).max().unwrap_or(2);
    // Curves first, so the y range can fit them (the study's returns often stay far below 500).
    let curves: Vec<(String, usize, Vec<Estimate>)> = groups
        .iter()
        .enumerate()
        .map(|(i, (c, rs))| {
            let per_seed: Vec<Vec<f64>> = rs.iter().map(|r| r.window_means()).collect();
            (c.clone(), rs.len(), curve_band(&per_seed, 1000, 17 + i as u64))
        })
        .collect();
    let top = curves.iter().flat_map(|c| c.2.iter().map(|e| e.hi)).fold(50.0f64, f64::max);
    let ymax = ((top * 1.15 / 50.0).ceil() * 50.0).min(520.0);
    let mut chart = ChartBuilder::on(&left)
        .caption(format!("{experiment}: return per episode (mean of seeds, 95% CI)"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(WINDOW as f64..budget.max(WINDOW + 1) as f64, 0f64..ymax)
        .map_err(|e| draw_err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("episode")
        .y_desc(format!("return, running mean of {WINDOW}"))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| draw_err(e.to_string()))?;
    for (i, (c, n_seeds, band)) in curves.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let poly: Vec<(f64, f64)> = band
            .iter()
            .enumerate()
            .map(|(j, e)| ((j + WINDOW) as f64, e.hi))
            .chain(band.iter().enumerate().rev().map(|(j, e)| ((j + WINDOW) as f64, e.lo)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(poly, colour.mix(0.18).filled())))
            .map_err(|e| draw_err(e.to_string()))?;
        chart
            .draw_series(LineSeries::new(
                band.iter().enumerate().map(|(j, e)| ((j + WINDOW) as f64, e.value)),
                colour.stroke_width(2),
            ))
            .map_err(|e| draw_err(e.to_string()))?
            .label(format!("{c} ({n_seeds} seeds)"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2)));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft).map_err(draw_err)?;
    if wide {
        // Final mean and std of return (the last 20 of the budget's episodes, pooled over seeds) per size.
        let pts: Vec<(f64, f64, f64)> = groups
            .iter()
            .filter_map(|(c, rs)| {
                let size: f64 = c.trim_start_matches("buf-").parse().ok()?;
                let pooled: Vec<f64> = rs
                    .iter()
                    .flat_map(|r| {
                        let n = r.returns.len().min(r.episode_budget);
                        r.returns[n.saturating_sub(WINDOW)..n].to_vec()
                    })
                    .collect();
                Some((size, mean(&pooled), std(&pooled)))
            })
            .collect();
        let xmax = pts.iter().map(|p| p.0).fold(1.0, f64::max) * 1.1;
        let top = pts.iter().map(|p| p.1 + p.2).fold(50.0f64, f64::max);
        let ymax2 = ((top * 1.15 / 50.0).ceil() * 50.0).min(520.0);
        let mut c2 = ChartBuilder::on(&right)
            .caption("return of the last 20 of 200 episodes vs buffer size (all seeds pooled)", ("sans-serif", 16))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..xmax, 0f64..ymax2)
            .map_err(|e| draw_err(e.to_string()))?;
        c2.configure_mesh()
            .x_desc("replay capacity")
            .y_desc("mean ± std, last 20 episodes")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| draw_err(e.to_string()))?;
        c2.draw_series(pts.iter().map(|&(x, m, s)| {
            ErrorBar::new_vertical(x, (m - s).max(0.0), m, (m + s).min(ymax2), BLUE.stroke_width(2), 10)
        }))
        .map_err(|e| draw_err(e.to_string()))?;
        c2.draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), BLUE)).map_err(|e| draw_err(e.to_string()))?;
    }
    root.present().map_err(|e| draw_err(e.to_string()))
}

/// Reads the study in `dir` and writes `study.csv`, `curves.csv`, `study.md` and
/// `<experiment>.png`; returns the markdown.
pub fn write_report(dir: &Path) -> Result<String, ReportError> {
    let runs = read_study(dir)?;
    let write = |name: &str, text: &str| crate::plot::write_report_file(dir, name, text);
    write("study.csv", &study_csv(&runs, false))?;
    if runs.iter().any(|r| r.experiment == LONG) {
        write("long.csv", &study_csv(&runs, true))?;
    }
    write("curves.csv", &curves_csv(&runs))?;
    let md = study_md(&runs);
    write("study.md", &md)?;
    for e in experiments(&runs) {
        experiment_png(&runs, e, &dir.join(format!("{e}.png")))?;
    }
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(experiment: &str, condition: &str, seed: u64, returns: Vec<f64>) -> Run {
        Run {
            experiment: experiment.into(),
            condition: condition.into(),
            seed,
            episodes: returns.len() as u64,
            env_steps: returns.iter().sum::<f64>() as u64,
            lengths: returns.iter().map(|&r| r as u64).collect(),
            returns,
            eval_mean_return: 9.5,
            solved_at_env_steps: None,
            episode_budget: 200,
            step_budget: 5000,
        }
    }

    #[test]
    fn forgetting_and_reached_use_full_windows_only() {
        // One long first episode, then 199 short ones: a mean over the first few
        // episodes would make 100 the run's peak and "reach 100" at episode 1.
        let mut returns = vec![100.0];
        returns.extend([10.0; 199]);
        let r = run("x", "y", 1, returns);
        assert_eq!(r.window_means().len(), 181);
        assert!((r.forgetting() - 4.5).abs() < 1e-12, "peak (100 + 19·10)/20 − 10: {}", r.forgetting());
        assert_eq!(r.episodes_to(LEVEL), None);
        // A run that climbs reaches the level at the end of its first full window at it.
        let climb = run("x", "y", 1, (0..200).map(|i| if i >= 50 { 150.0 } else { 10.0 }).collect());
        // Episodes 51..: the window ending at episode e holds e − 50 episodes of 150.
        // (150·m + 10·(20 − m))/20 ≥ 100 from m = 13: episode 63.
        assert_eq!(climb.episodes_to(LEVEL), Some(63));
        assert_eq!(climb.forgetting(), 0.0);
        assert!(run("x", "y", 1, vec![50.0; 19]).forgetting().is_nan(), "no full window");
    }

    #[test]
    fn comparisons_test_each_condition_with_exact_p_values_corrected_over_the_study() {
        let mut runs = Vec::new();
        for s in 1..=10u64 {
            let f = s as f64;
            // algo: ddqn scores above every dqn run; target: no-target the same as target.
            runs.push(run("algo", "dqn", s, vec![10.0 + f; 200]));
            runs.push(run("algo", "ddqn", s, vec![30.0 + f; 200]));
            runs.push(run("target", "target", s, vec![10.0 + f; 200]));
            runs.push(run("target", "no-target", s, vec![10.5 + f; 200]));
        }
        let all = comparisons(&runs);
        // Two conditions, four measures each (episodes of length = return: 5000 steps hold them).
        assert_eq!(all.len(), 8, "{all:#?}");
        assert_eq!(all.iter().filter(|c| c.measure.family() == "score").count(), 4);
        let get = |e: &str, b: Measure| all.iter().find(|c| c.experiment == e && c.measure == b).unwrap();
        let ddqn = get("algo", Measure::Episodes);
        assert_eq!(ddqn.p_improvement.value, 1.0);
        assert!((ddqn.p_value - 2.0 / 184_756.0).abs() < 1e-15);
        // Holm within the 4 scores: the two smallest (both algo comparisons) get ×4 and ×3, then
        // the running max.
        assert!((ddqn.p_holm - 4.0 * ddqn.p_value).abs() < 1e-15, "{ddqn:?}");
        assert_eq!(ddqn.difference(), "higher");
        assert!(ddqn.no_worse());
        let nt = get("target", Measure::Episodes);
        assert!(nt.p_value > 0.5 && nt.p_holm >= nt.p_value, "{nt:?}");
        assert_eq!(nt.difference(), "not shown");
        let md = study_md(&runs);
        // Constant returns forget nothing: the shape family has p = 1 throughout.
        let forget = get("algo", Measure::Forgetting);
        assert_eq!((forget.p_value, forget.p_holm, forget.difference()), (1.0, 1.0, "not shown"));
        assert!(md.contains("after Holm's correction over all 4 score comparisons"), "{md}");
        let row = "| algo | ddqn | dqn | score, episode budget | 10 vs 10 | 1.00 [1.00, 1.00] | 1.1e-5 | 4.3e-5 | higher | shown |";
        assert!(md.contains(row), "{md}");
        let row = "| algo | ddqn | dqn | forgetting | 10 vs 10 | 0.50 [0.50, 0.50] | 1.000 | 1.000 | not shown | – |";
        assert!(md.contains(row), "{md}");
        // The multi-process DQN is also compared with the one-process loop's.
        let mut with_inline = runs.clone();
        with_inline.extend((1..=10u64).map(|s| run("inline", "dqn", s, vec![10.2 + s as f64; 200])));
        let all = comparisons(&with_inline);
        let across = all.iter().find(|c| c.reference == "inline/dqn" && c.measure == Measure::Episodes).unwrap();
        assert_eq!((across.experiment.as_str(), across.condition.as_str()), ("algo", "dqn"));
        assert!(across.p_improvement.value < 0.5 && across.difference() == "not shown", "{across:?}");
        assert_eq!(all.len(), 12, "the Holm families grow with it");
        // The reverse direction is "lower", and not shown no worse.
        let rev = Comparison { p_improvement: Estimate { value: 0.0, lo: 0.0, hi: 0.0 }, ..ddqn.clone() };
        assert_eq!(rev.difference(), "lower");
        assert!(!rev.no_worse());
    }

    #[test]
    fn long_runs_go_to_long_csv_and_come_back() {
        let mut runs = vec![run("algo", "dqn", 1, vec![12.0; 30]), run("long", "dqn", 1, vec![40.0; 60])];
        runs[1].episode_budget = 1000;
        runs[1].step_budget = 0;
        let study = study_csv(&runs, false);
        let long = study_csv(&runs, true);
        assert_eq!(study.lines().count(), 2);
        assert!(study.contains("\nalgo,dqn,1,"));
        assert_eq!(long.lines().count(), 2);
        assert!(long.starts_with(STUDY_HEADER) && long.contains("\nlong,dqn,1,60,"), "{long}");
        let dir = std::env::temp_dir().join(format!("zcdqn-long-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("study.csv"), &study).unwrap();
        std::fs::write(dir.join("long.csv"), &long).unwrap();
        std::fs::write(dir.join("curves.csv"), curves_csv(&runs)).unwrap();
        let back = read_report_csvs(&dir);
        std::fs::remove_dir_all(&dir).unwrap();
        let back = back.unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[1].experiment, "long");
        assert_eq!(back[1].returns, vec![40.0; 60]);
        assert!(back[1].score_steps().is_nan(), "no env-step budget");
    }
}
