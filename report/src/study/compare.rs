//! The study's comparisons: each condition against its experiment's reference
//! condition, by score under both budgets and by forgetting and oscillation, with the
//! probability of improvement, an exact Mann–Whitney p-value and Holm's correction.

use super::read::{experiments, Run};
use super::{ALPHA, BOOTSTRAP_REPS, NON_INFERIORITY_MARGIN};
use crate::stats::{holm, mann_whitney_p, Draws, Estimate};

/// The runs of `experiment` by condition, the reference condition first.
pub(super) fn by_condition<'a>(runs: &'a [Run], experiment: &str) -> Vec<(String, Vec<&'a Run>)> {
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

    pub(super) fn of(self, r: &Run) -> f64 {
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

/// The bootstrap draws of a set of runs, seeded by the runs themselves (the seed each
/// was started with and the returns its scores and curves use, which `curves.csv`
/// keeps): the same runs get the same draws in every table and comparison that uses
/// them, so a condition has one interval, whether read from run directories or
/// from the committed CSVs.
pub fn draws_of(rs: &[&Run]) -> Draws {
    let mut bytes = Vec::new();
    for r in rs {
        bytes.extend(r.seed_used.unwrap_or(r.seed).to_le_bytes());
        let used = &r.returns[..super::read::episodes_used(r)];
        bytes.extend(used.iter().flat_map(|x| x.to_bits().to_le_bytes()));
    }
    Draws::new(rs.len(), BOOTSTRAP_REPS, shared::hash::fnv1a(&bytes))
}

/// Every comparison of a condition with its experiment's reference, on each measure
/// the runs have, with P(>ref), the exact p-value and the Holm-corrected p-value
/// within the measure's family over the whole study (every score row of the
/// comparisons table is one family, every forgetting and oscillation row the other).
pub fn comparisons(runs: &[Run]) -> Vec<Comparison> {
    let mut out = Vec::new();
    let mut compare = |e: &str, c: &str, rs: &[&Run], reference: String, refs: &[&Run]| {
        let (mine_draws, their_draws) = (draws_of(rs), draws_of(refs));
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
                p_improvement: mine_draws.prob_improvement(&mine, &their_draws, &theirs),
                p_value: mann_whitney_p(&mine, &theirs),
                p_holm: f64::NAN,
            });
        }
    };
    for e in experiments(runs) {
        let groups = by_condition(runs, e);
        let refc = reference(e);
        let Some((_, refs)) = groups.iter().find(|(c, _)| c == refc) else { continue };
        for (c, rs) in groups.iter().filter(|(c, _)| c != refc) {
            compare(e, c, rs, refc.to_string(), refs);
        }
    }
    // Across experiments: the multi-process system against the one-process loop.
    for c in ["dqn", "ddqn"] {
        let of = |e: &str| runs.iter().filter(|r| r.experiment == e && r.condition == c).collect::<Vec<_>>();
        let (multi, inline) = (of("algo"), of("inline"));
        if !multi.is_empty() && !inline.is_empty() {
            compare("algo", c, &multi, format!("inline/{c}"), &inline);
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
