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

//!
//! - [`read`]: the runs ([`Run`]) from their directories or from the committed CSVs,
//!   and the CSVs written from them.
//! - [`compare`]: every [`Comparison`] of a condition with its experiment's reference.
//! - [`markdown`]: `study.md`, section by section.
//! - [`figures`]: one figure per experiment.

use std::path::Path;

use crate::plot::ReportError;

pub mod compare;
pub mod figures;
pub mod markdown;
pub mod read;

pub use compare::{comparisons, reference, Comparison, Measure};
pub use figures::experiment_png;
pub use markdown::study_md;
pub use read::{curves_csv, full_window_means, read_report_csvs, read_run, read_study, study_csv, Run};

/// Bootstrap resamples for every interval.
pub const BOOTSTRAP_REPS: usize = 5000;
/// Episodes in the score window and the curves' running mean.
pub const WINDOW: usize = 20;
/// Episodes over which oscillation is measured.
pub const OSCILLATION_EPISODES: usize = 50;
/// Running-mean return counted as "reaching a high return" (episodes-to-level column).
pub const LEVEL: f64 = 100.0;
/// Header of `study.csv`.
pub const STUDY_HEADER: &str = "experiment,condition,seed,episodes,env_steps,mean_return_last_20,eval_mean_return,solved_at_env_steps,budget_env_steps,mean_return_last_20_at_budget,budget_episodes,updates,seed_used,epsilon_at_2000_env_steps,epsilon_at_peak";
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
    for e in read::experiments(&runs) {
        experiment_png(&runs, e, &dir.join(format!("{e}.png")))?;
    }
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::Estimate;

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
            updates: Some(1000),
            seed_used: Some(seed),
            epsilon_at_steps: Some(0.09),
            epsilon_at_peak: Some(0.09),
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
