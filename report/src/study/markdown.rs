//! `study.md`: the method, one table per experiment, the A/A noise floor, and every
//! comparison with the verdict its rules give.

use std::fmt::Write as _;

use super::compare::{by_condition, comparisons, draws_of, reference, Comparison, Measure};
use super::read::{experiments, Run};
use super::{ALPHA, LEVEL, NON_INFERIORITY_MARGIN, OSCILLATION_EPISODES, WINDOW};
use crate::stats::{iqm, mean, median, std, Estimate};

fn fmt_est(e: Estimate) -> String {
    if e.value.is_nan() {
        return "–".into();
    }
    format!("{:.1} [{:.1}, {:.1}]", e.value, e.lo, e.hi)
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
    let mut s = method(&all);
    for e in experiments(runs) {
        experiment_table(&mut s, runs, &all, e);
    }
    noise_floor(&mut s, runs, &all);
    run_shapes(&mut s, runs);
    verdicts(&mut s, &all);
    s
}

/// The opening paragraph: what the tables' columns are.
fn method(all: &[Comparison]) -> String {
    format!(
        "Scores are the mean return of a run's last {WINDOW} episodes within the budget; IQM over runs with a 95% \
         bootstrap CI (runs resampled within each condition). P(>ref) is the probability that a run of the \
         condition scores higher than a run of the reference condition, with a 95% bootstrap CI; beside it the \
         exact two-sided Mann–Whitney p-value, and in brackets that p-value after Holm's correction over all {} \
         score comparisons of this report. Oscillation: std of the return over the last {OSCILLATION_EPISODES} \
         episodes of the episode budget; forgetting: best full {WINDOW}-episode running mean minus the final \
         one; both IQM over runs. Reached: runs whose full {WINDOW}-episode running mean reached the level within \
         the episode budget.\n",
        all.iter().filter(|c| c.measure.family() == "score").count()
    )
}

/// P(>ref) and the p-values (Holm in brackets) of condition `c` of experiment `e`
/// against its reference, under budget `b` ("–" where there is none).
fn cell(all: &[Comparison], e: &str, c: &str, b: Measure) -> (String, String) {
    match all.iter().find(|x| x.experiment == e && x.condition == c && x.measure == b && x.reference == reference(e)) {
        Some(x) => (fmt_pi(x.p_improvement), format!("{} ({})", fmt_p(x.p_value), fmt_p(x.p_holm))),
        None => ("–".into(), "–".into()),
    }
}

/// Experiment `e`: its heading and one row per condition.
fn experiment_table(s: &mut String, runs: &[Run], all: &[Comparison], e: &str) {
    let groups = by_condition(runs, e);
    let ep_budget = groups.first().and_then(|g| g.1.first()).map_or(0, |r| r.episode_budget);
    let st_budget = groups.first().and_then(|g| g.1.first()).map_or(0, |r| r.step_budget);
    let st_head = if st_budget == 0 { "no env-step budget".to_string() } else { format!("IQM, {st_budget} env steps") };
    let refc = reference(e);
    let _ = write!(
        s,
        "\n### {e}\n\n| condition | runs | IQM, {ep_budget} episodes | P(>{refc}) | p (Holm) | {st_head} | \
         P(>{refc}) | p (Holm) | oscillation (IQM) | forgetting (IQM) | reached {LEVEL:.0} | mean env steps in \
         {ep_budget} episodes | final greedy eval (mean ± std) | solved |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    );
    for (c, rs) in &groups {
        condition_row(s, all, e, c, rs);
    }
}

/// The row of condition `c` of experiment `e` (its runs `rs`), its intervals from the
/// runs' own draws ([`draws_of`]).
fn condition_row(s: &mut String, all: &[Comparison], e: &str, c: &str, rs: &[&Run]) {
    let draws = draws_of(rs);
    let ep: Vec<f64> = rs.iter().map(|r| r.score_episodes()).collect();
    let st: Vec<f64> = rs.iter().map(|r| r.score_steps()).collect();
    let (ep_pi, ep_p) = cell(all, e, c, Measure::Episodes);
    let (st_pi, st_p) = cell(all, e, c, Measure::EnvSteps);
    let steps_in_budget: Vec<f64> =
        rs.iter().map(|r| r.lengths.iter().take(r.episode_budget).sum::<u64>() as f64).collect();
    let evals: Vec<f64> = rs.iter().map(|r| r.eval_mean_return).collect();
    let osc: Vec<f64> = rs.iter().map(|r| r.oscillation()).collect();
    let forget: Vec<f64> = rs.iter().map(|r| r.forgetting()).collect();
    let reached: Vec<usize> = rs.iter().filter_map(|r| r.episodes_to(LEVEL)).collect();
    let reached = if reached.is_empty() {
        format!("0/{}", rs.len())
    } else {
        let episodes: Vec<f64> = reached.iter().map(|&e| e as f64).collect();
        format!("{}/{} (median episode {})", reached.len(), rs.len(), median(&episodes))
    };
    let _ = writeln!(
        s,
        "| {c} | {} | {} | {ep_pi} | {ep_p} | {} | {st_pi} | {st_p} | {:.1} | {:.1} | {reached} | {:.0} | \
         {:.1} ± {:.1} | {}/{} |",
        rs.len(),
        fmt_est(draws.estimate(&ep, iqm)),
        fmt_est(draws.estimate(&st, iqm)),
        iqm(&osc),
        iqm(&forget),
        mean(&steps_in_budget),
        mean(&evals),
        std(&evals),
        rs.iter().filter(|r| r.solved_at_env_steps.is_some()).count(),
        rs.len()
    );
}

/// The A/A pair: how far two identical conditions differ (the study's noise floor).
fn noise_floor(s: &mut String, runs: &[Run], all: &[Comparison]) {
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
}

/// The greedy return of a policy that always pushes the same way, on the reference
/// setting's runs: the band a final evaluation of a collapsed agent falls in.
pub const ONE_ACTION_BAND: (f64, f64) = (9.25, 9.5);
/// A final running mean below this is a run that ended collapsed.
pub const ENDED_LOW: f64 = 15.0;

/// ε at or above this at a run's peak is more exploration than any constant-ε
/// condition of the study gives (the largest is 0.3).
pub const EXPLORING: f64 = 0.3;

/// Per condition, the counts the claims about peaks and collapses quote: the best
/// full running mean, the runs that passed [`LEVEL`] (and of them, those that ended
/// below [`ENDED_LOW`]), that ended below it, whose final evaluation is in
/// [`ONE_ACTION_BAND`], that solved once (a greedy evaluation ≥ 475, and of them,
/// those that ended below [`ENDED_LOW`]), and the updates and ε the runs logged.
fn run_shapes(s: &mut String, runs: &[Run]) {
    let _ = write!(
        s,
        "\n### Run shapes\n\nWithin each run's episode budget: the best full {WINDOW}-episode running mean of any \
         run; the runs whose running mean passed {LEVEL:.0}, and of those the runs that then ended below \
         {ENDED_LOW:.0}; the runs that ended below {ENDED_LOW:.0} (a final running mean below it); whose final \
         greedy evaluation is {:.2}–{:.2} (one action); that solved once (a greedy evaluation ≥ 475), and of those \
         the runs that ended below {ENDED_LOW:.0}; the median and range of a run's updates; the range of ε at 2000 \
         env steps and at the episode that ends the best running mean (the peak), and the runs whose ε at the peak \
         was at least {EXPLORING} (more exploration than any constant-ε condition). Each experiment's last row, `all`, counts all its runs.\n\n| experiment | condition | \
         runs | best running mean | passed {LEVEL:.0} | passed {LEVEL:.0}, ended below {ENDED_LOW:.0} | ended below \
         {ENDED_LOW:.0} | final eval one action | solved once | solved once, ended below {ENDED_LOW:.0} | updates \
         (median) | updates (range) | ε at 2000 env steps | ε at the peak | peak at ε ≥ {EXPLORING} \
         |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        ONE_ACTION_BAND.0, ONE_ACTION_BAND.1
    );
    for e in experiments(runs) {
        for (c, rs) in by_condition(runs, e) {
            let _ = writeln!(s, "| {e} | {c} | {} |", shape_cells(&rs).join(" | "));
        }
        let all: Vec<&Run> = runs.iter().filter(|r| r.experiment == e).collect();
        let _ = writeln!(s, "| {e} | all | {} |", shape_cells(&all).join(" | "));
    }
}

/// The cells of one condition's row of [`run_shapes`], from its run count on.
fn shape_cells(rs: &[&Run]) -> Vec<String> {
    let n = rs.len();
    let count = |f: &dyn Fn(&Run) -> bool| format!("{}/{n}", rs.iter().filter(|r| f(r)).count());
    let passed = |r: &Run| r.episodes_to(LEVEL).is_some();
    let ended_low = |r: &Run| r.window_means().last().is_some_and(|&m| m < ENDED_LOW);
    let solved = |r: &Run| r.solved_at_env_steps.is_some();
    let one_action = |r: &Run| (ONE_ACTION_BAND.0..=ONE_ACTION_BAND.1).contains(&r.eval_mean_return);
    let range =
        |v: &[f64], digits: usize| match (v.iter().copied().reduce(f64::min), v.iter().copied().reduce(f64::max)) {
            (Some(lo), Some(hi)) => format!("{lo:.digits$}–{hi:.digits$}"),
            _ => "–".into(),
        };
    let updates: Vec<f64> = rs.iter().filter_map(|r| r.updates).map(|u| u as f64).collect();
    let eps: Vec<f64> = rs.iter().filter_map(|r| r.epsilon_at_steps).collect();
    let peak: Vec<f64> = rs.iter().filter_map(|r| r.epsilon_at_peak).collect();
    vec![
        n.to_string(),
        format!("{:.1}", rs.iter().flat_map(|r| r.window_means()).fold(f64::NAN, f64::max)),
        count(&passed),
        count(&|r| passed(r) && ended_low(r)),
        count(&ended_low),
        count(&one_action),
        count(&solved),
        count(&|r| solved(r) && ended_low(r)),
        if updates.is_empty() { "–".to_string() } else { format!("{:.0}", median(&updates)) },
        range(&updates, 0),
        range(&eps, 2),
        range(&peak, 2),
        count(&|r| r.epsilon_at_peak.is_some_and(|e| e >= EXPLORING)),
    ]
}

/// Every comparison with the verdicts its rules give, scores and run shapes apart.
fn verdicts(s: &mut String, all: &[Comparison]) {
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
}

fn fmt_pi(e: Estimate) -> String {
    if e.value.is_nan() {
        return "–".into();
    }
    format!("{:.2} [{:.2}, {:.2}]", e.value, e.lo, e.hi)
}
