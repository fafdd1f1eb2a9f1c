//! The report of a soak (`scripts/soak.sh`): what the kills cost, from the run's
//! `summary.json`, `config.json` and `rss.csv` and what the script counted.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use crate::plot::{read_json, write_report_file, ReportError};

/// What the soak script did and counted (the run directory says the rest).
#[derive(Debug, Clone, clap::Args)]
pub struct SoakArgs {
    /// The soak's run directory.
    #[arg(long, value_name = "DIR")]
    pub run: PathBuf,
    /// Minutes the soak ran.
    #[arg(long)]
    pub minutes: f64,
    /// Actors of the run.
    #[arg(long)]
    pub actors: u32,
    /// Seconds between actor kills.
    #[arg(long, value_name = "S")]
    pub actor_kill_every: f64,
    /// Seconds between learner kills.
    #[arg(long, value_name = "S")]
    pub learner_kill_every: f64,
    /// Actors killed.
    #[arg(long)]
    pub actor_kills: u64,
    /// Learners killed.
    #[arg(long)]
    pub learner_kills: u64,
    /// Actor restarts the supervisor reported.
    #[arg(long)]
    pub actor_restarts: u64,
    /// Of those, restarts after an exit that was not a SIGKILL (an actor that ended on its own).
    #[arg(long, default_value_t = 0)]
    pub actor_other_exits: u64,
    /// The supervisor's exit status.
    #[arg(long)]
    pub train_exit: i32,
}

/// The learner's resident memory (KiB) at the first and last sample and its maximum.
fn rss(csv: &Path) -> (Option<u64>, Option<u64>, Option<u64>) {
    let text = std::fs::read_to_string(csv).unwrap_or_default();
    let kb: Vec<u64> = text.lines().skip(1).filter_map(|l| l.split(',').nth(2)?.trim().parse().ok()).collect();
    (kb.first().copied(), kb.last().copied(), kb.iter().max().copied())
}

/// The soak's numbers as `soak.json` holds them.
pub fn soak_json(a: &SoakArgs) -> Result<Value, ReportError> {
    let s = read_json(&a.run.join("summary.json"))?;
    let config = read_json(&a.run.join("config.json"))?;
    let n = |k: &str| s[k].as_u64().unwrap_or(0);
    // What the replay buffer can take: capacity × (two stacked observations + action, reward, done).
    let buffer = config["train"]["dqn"]["buffer"].as_u64().unwrap_or(0);
    let obs = config["layout"][0].as_u64().unwrap_or(0);
    let (rss_start, rss_end, rss_max) = rss(&a.run.join("rss.csv"));
    Ok(json!({
        "minutes": a.minutes,
        "actors": a.actors,
        "actor_kills": a.actor_kills,
        "learner_kills": a.learner_kills,
        "actor_restarts": a.actor_restarts,
        "actor_restarts_after_kill": a.actor_restarts.saturating_sub(a.actor_other_exits),
        "actor_other_exits": a.actor_other_exits,
        "actor_restarts_seen_by_learner": n("actor_restarts"),
        "actor_deaths_seen_by_learner": n("actor_deaths"),
        "learner_resumes": n("learner_resumes"),
        "transitions_sent": n("transitions_sent"),
        "transitions_received": n("transitions_received"),
        "transitions_dropped": n("transitions_dropped"),
        "transitions_dropped_by_death": n("transitions_dropped_by_death"),
        "transitions_dropped_otherwise": n("transitions_dropped").saturating_sub(n("transitions_dropped_by_death")),
        "episodes_rolled_back": n("episodes_rolled_back"),
        "env_steps": n("env_steps"),
        "updates": n("updates"),
        "episodes": n("episodes"),
        "learner_rss_kb_start": rss_start,
        "learner_rss_kb_end": rss_end,
        "learner_rss_kb_max": rss_max,
        "replay_capacity_kb": buffer * (2 * obs * 4 + 6) / 1024,
        "solved": !s["solved_at_env_steps"].is_null(),
        "solved_at_env_steps": s["solved_at_env_steps"],
        "final_eval_mean_return": s["eval_mean_return"],
        "train_exit": a.train_exit,
    }))
}

/// `soak.md` from [`soak_json`]'s numbers.
pub fn soak_md(a: &SoakArgs, j: &Value) -> String {
    let v = |k: &str| match &j[k] {
        Value::Null => "?".to_string(),
        x => x.to_string(),
    };
    let mut md = format!("# Soak: {} min, {} actors\n\n| what | value |\n|---|---|\n", a.minutes, a.actors);
    let rows = [
        (
            format!("actor kills (SIGKILL every {} s) / restarts by train.sh", a.actor_kill_every),
            [v("actor_kills"), v("actor_restarts")].join(" / "),
        ),
        ("actor exits other than the kills (other_exits.txt)".into(), v("actor_other_exits")),
        (
            format!("learner kills (SIGKILL every {} s) / resumes", a.learner_kill_every),
            [v("learner_kills"), v("learner_resumes")].join(" / "),
        ),
        ("transitions sent / received".into(), [v("transitions_sent"), v("transitions_received")].join(" / ")),
        (
            "dropped: by process death / otherwise".into(),
            [v("transitions_dropped_by_death"), v("transitions_dropped_otherwise")].join(" / "),
        ),
        ("episodes rolled back by learner kills".into(), v("episodes_rolled_back")),
        (
            "learner RSS start / end / max (KiB)".into(),
            [v("learner_rss_kb_start"), v("learner_rss_kb_end"), v("learner_rss_kb_max")].join(" / "),
        ),
        ("replay buffer capacity (KiB)".into(), v("replay_capacity_kb")),
        (
            "solved (first greedy eval >= 475)".into(),
            format!(
                "{} (at {} env steps)",
                v("solved"),
                j["solved_at_env_steps"].as_u64().map_or("never".into(), |s| s.to_string())
            ),
        ),
        ("final greedy eval".into(), v("final_eval_mean_return")),
    ];
    for (what, value) in rows {
        let _ = writeln!(md, "| {what} | {value} |");
    }
    md
}

impl SoakArgs {
    /// Writes `soak.json` and `soak.md` into the run directory, prints the Markdown,
    /// and fails if a transition was dropped other than by a process's death.
    pub fn execute(&self) -> Result<(), ReportError> {
        let j = soak_json(self)?;
        let text = serde_json::to_string_pretty(&j).unwrap_or_default() + "\n";
        write_report_file(&self.run, "soak.json", &text)?;
        let md = soak_md(self, &j);
        write_report_file(&self.run, "soak.md", &md)?;
        print!("{md}");
        let other = j["transitions_dropped_otherwise"].as_u64().unwrap_or(0);
        if other > 0 {
            let path = self.run.join("summary.json");
            let problem = format!("{other} transition(s) dropped other than by a process's death");
            return Err(ReportError::Format { path, problem });
        }
        Ok(())
    }
}
