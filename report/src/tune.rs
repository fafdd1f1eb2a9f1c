//! The report of `scripts/tune.sh`: `tune.csv`, `tune.md` and `tune.png` from the run
//! directories `DIR/<candidate>/seed-<n>/` of runs trained until solved.
//!
//! Each candidate is scored by env steps and seconds to solve. A run that never
//! solved counts at what it used (its env-step budget and its wall time), so its
//! score is a lower bound and the candidate's statistics are optimistic; the table
//! says how many solved. Statistics follow [`crate::stats`]: median, IQM with a 95%
//! bootstrap CI, the worst run, and the probability that a run of the candidate
//! solves in fewer seconds than one of the reference (the first candidate).

use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use crate::plot::{read_json, ReportError};
use crate::stats::{bootstrap, iqm, median, prob_improvement_ci};

/// Bootstrap resamples for every interval.
const REPS: usize = 5000;

/// Header of `tune.csv`.
pub const TUNE_HEADER: &str =
    "candidate,seed,solved,solved_at_s,solved_at_env_steps,wall_s,env_steps,updates,actors,algo,per,n_step,dueling";

/// One run of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneRun {
    /// The candidate's name (its directory).
    pub candidate: String,
    /// Seed.
    pub seed: u64,
    /// Seconds to the solving evaluation (training time: evaluations run beside it).
    pub solved_at_s: Option<f64>,
    /// Env steps at the solving evaluation.
    pub solved_at_env_steps: Option<u64>,
    /// Wall time of the run.
    pub wall_s: f64,
    /// Env steps of the run.
    pub env_steps: u64,
    /// Learner updates.
    pub updates: u64,
    /// Actor processes (1 inline).
    pub actors: u64,
    /// `dqn` or `ddqn`.
    pub algo: String,
    /// Prioritized replay.
    pub per: bool,
    /// n-step length.
    pub n_step: u64,
    /// Dueling head.
    pub dueling: bool,
}

impl TuneRun {
    /// Seconds to solve, or the run's wall time if it never solved.
    pub fn seconds(&self) -> f64 {
        self.solved_at_s.unwrap_or(self.wall_s)
    }

    /// Env steps to solve, or the run's env steps if it never solved.
    pub fn steps(&self) -> f64 {
        self.solved_at_env_steps.unwrap_or(self.env_steps) as f64
    }
}

/// Reads one run's `summary.json`.
pub fn read_tune_run(dir: &Path, candidate: &str, seed: u64) -> Result<TuneRun, ReportError> {
    let path = dir.join("summary.json");
    let v = read_json(&path)?;
    let bad = |field: &str| ReportError::Format { path: path.clone(), problem: format!("no number {field}") };
    let num = |field: &str| v[field].as_f64().ok_or_else(|| bad(field));
    Ok(TuneRun {
        candidate: candidate.to_string(),
        seed,
        solved_at_s: v["solved_at_s"].as_f64(),
        solved_at_env_steps: v["solved_at_env_steps"].as_u64(),
        wall_s: num("wall_s")?,
        env_steps: num("env_steps")? as u64,
        updates: num("updates")? as u64,
        actors: v["actors"].as_u64().unwrap_or(1),
        algo: v["algo"].as_str().unwrap_or("").to_string(),
        per: v["per"].as_bool().unwrap_or(false),
        n_step: v["n_step"].as_u64().unwrap_or(1),
        dueling: v["dueling"].as_bool().unwrap_or(false),
    })
}

/// Every finished run under `dir`, candidates in the order of `dir/candidates.txt`
/// (written by the script; else by name), seeds ascending. A seed directory without
/// a summary (a run in progress or killed) is left out.
pub fn read_tune(dir: &Path) -> Result<Vec<TuneRun>, ReportError> {
    let seeds = crate::curves::seed_dirs(dir, "candidates.txt", "<candidate>/seed-<n>/summary.json run directories")?;
    seeds.iter().map(|(name, seed, path)| read_tune_run(path, name, *seed)).collect()
}

/// `tune.csv`: the columns of [`TUNE_HEADER`].
pub fn tune_csv(runs: &[TuneRun]) -> String {
    let mut s = format!("{TUNE_HEADER}\n");
    let opt = |v: Option<String>| v.unwrap_or_default();
    for r in runs {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{:.3},{},{},{},{},{},{},{}",
            r.candidate,
            r.seed,
            r.solved_at_s.is_some(),
            opt(r.solved_at_s.map(|v| format!("{v:.3}"))),
            opt(r.solved_at_env_steps.map(|v| v.to_string())),
            r.wall_s,
            r.env_steps,
            r.updates,
            r.actors,
            r.algo,
            r.per,
            r.n_step,
            r.dueling
        );
    }
    s
}

/// The candidates in order of first appearance.
fn candidates(runs: &[TuneRun]) -> Vec<&str> {
    let mut names: Vec<&str> = Vec::new();
    for r in runs {
        if !names.contains(&r.candidate.as_str()) {
            names.push(&r.candidate);
        }
    }
    names
}

fn of<'a>(runs: &'a [TuneRun], name: &str) -> Vec<&'a TuneRun> {
    runs.iter().filter(|r| r.candidate == name).collect()
}

/// `tune.md`: one row per candidate.
pub fn tune_md(runs: &[TuneRun]) -> String {
    let names = candidates(runs);
    let reference: Vec<f64> = of(runs, names[0]).iter().map(|r| -r.seconds()).collect();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| candidate | solved | env steps to solve: median | IQM [95% CI] | worst | seconds to solve: median | IQM [95% CI] | worst | P(faster than {}) [95% CI] |",
        names[0]
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for (k, name) in names.iter().enumerate() {
        let rs = of(runs, name);
        let steps: Vec<f64> = rs.iter().map(|r| r.steps()).collect();
        let secs: Vec<f64> = rs.iter().map(|r| r.seconds()).collect();
        let solved = rs.iter().filter(|r| r.solved_at_s.is_some()).count();
        let st = bootstrap(&steps, iqm, REPS, 1 + k as u64);
        let se = bootstrap(&secs, iqm, REPS, 101 + k as u64);
        let worst = |xs: &[f64]| xs.iter().copied().fold(f64::NAN, f64::max);
        // Faster is better: compare negated seconds.
        let neg: Vec<f64> = secs.iter().map(|v| -v).collect();
        let p = prob_improvement_ci(&neg, &reference, REPS, 201 + k as u64);
        let _ = writeln!(
            s,
            "| {name} | {solved}/{} | {:.0} | {:.0} [{:.0}, {:.0}] | {:.0} | {:.2} | {:.2} [{:.2}, {:.2}] | {:.2} | {:.2} [{:.2}, {:.2}] |",
            rs.len(),
            median(&steps),
            st.value,
            st.lo,
            st.hi,
            worst(&steps),
            median(&secs),
            se.value,
            se.lo,
            se.hi,
            worst(&secs),
            p.value,
            p.lo,
            p.hi
        );
    }
    let _ = writeln!(
        s,
        "\nA run that did not solve counts at its whole budget (env steps, wall seconds): a lower bound. Seconds are training time; the greedy evaluations run beside training."
    );
    s
}

/// Seconds to solve of every run by candidate (dots), with each candidate's median (bar).
pub fn tune_png(runs: &[TuneRun], out: &Path, title: &str) -> Result<(), ReportError> {
    let draw_err = |e: String| ReportError::Draw { path: out.to_owned(), problem: e };
    let _ = register_font("sans-serif", FontStyle::Normal, crate::plot::FONT);
    let names = candidates(runs);
    let root = BitMapBackend::new(out, (160 + 120 * names.len() as u32, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
    let hi = runs.iter().map(TuneRun::seconds).fold(1.0f64, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5f64..names.len() as f64 - 0.5, 0.0..hi)
        .map_err(|e| draw_err(e.to_string()))?;
    let label = |x: &f64| {
        let k = x.round();
        if (x - k).abs() < 1e-6 && k >= 0.0 {
            names.get(k as usize).map(|s| s.to_string()).unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .x_labels(names.len() * 2 + 1)
        .x_label_formatter(&label)
        .y_desc("seconds to solve (red rings: never solved, at its wall time)")
        .label_style(("sans-serif", 13))
        .disable_x_mesh()
        .draw()
        .map_err(|e| draw_err(e.to_string()))?;
    let blue = RGBColor(31, 119, 180);
    for (k, name) in names.iter().enumerate() {
        let rs = of(runs, name);
        let x = k as f64;
        let m = median(&rs.iter().map(|r| r.seconds()).collect::<Vec<_>>());
        chart
            .draw_series([Rectangle::new([(x - 0.3, 0.0), (x + 0.3, m)], blue.mix(0.25).filled())])
            .map_err(|e| draw_err(e.to_string()))?;
        let n = rs.len().max(1) as f64;
        for (j, r) in rs.iter().enumerate() {
            let p = (x - 0.2 + 0.4 * j as f64 / n, r.seconds());
            let style = if r.solved_at_s.is_some() { blue.filled() } else { RED.stroke_width(2) };
            chart.draw_series([Circle::new(p, 4, style)]).map_err(|e| draw_err(e.to_string()))?;
        }
    }
    root.present().map_err(|e| draw_err(e.to_string()))
}

/// Reads the sweep in `dir` and writes its report files; returns the markdown.
pub fn write_report(dir: &Path) -> Result<String, ReportError> {
    let runs = read_tune(dir)?;
    let write = |name: &str, text: &str| crate::plot::write_report_file(dir, name, text);
    write("tune.csv", &tune_csv(&runs))?;
    let md = tune_md(&runs);
    write("tune.md", &md)?;
    let title = format!("{}: seconds to solve", dir.file_name().map(|n| n.to_string_lossy()).unwrap_or_default());
    tune_png(&runs, &dir.join("tune.png"), &title)?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(candidate: &str, seed: u64, solved: Option<(f64, u64)>) -> TuneRun {
        TuneRun {
            candidate: candidate.into(),
            seed,
            solved_at_s: solved.map(|s| s.0),
            solved_at_env_steps: solved.map(|s| s.1),
            wall_s: 30.0,
            env_steps: 150_000,
            updates: 100,
            actors: 2,
            algo: "ddqn".into(),
            per: false,
            n_step: 1,
            dueling: false,
        }
    }

    /// Candidates keep their order, an unsolved run counts at its budget, and a
    /// candidate faster on every pair of runs has probability of improvement 1.
    #[test]
    fn table_orders_candidates_and_scores_unsolved_runs_at_their_budget() {
        let runs = vec![
            run("slow", 1, Some((4.0, 20_000))),
            run("slow", 2, None),
            run("fast", 1, Some((1.0, 9_000))),
            run("fast", 2, Some((2.0, 11_000))),
        ];
        assert_eq!(candidates(&runs), ["slow", "fast"]);
        assert_eq!((runs[1].seconds(), runs[1].steps()), (30.0, 150_000.0));
        let md = tune_md(&runs);
        let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| slow") || l.starts_with("| fast")).collect();
        assert!(rows[0].starts_with("| slow | 1/2 | 85000 |"), "{}", rows[0]);
        assert!(rows[1].starts_with("| fast | 2/2 | 10000 |"), "{}", rows[1]);
        assert!(rows[1].ends_with("| 1.00 [1.00, 1.00] |"), "{}", rows[1]);
        assert!(rows[0].contains("| 0.50 ["), "{}", rows[0]);
        let csv = tune_csv(&runs);
        assert_eq!(csv.lines().next(), Some(TUNE_HEADER));
        assert_eq!(csv.lines().nth(2), Some("slow,2,false,,,30.000,150000,100,2,ddqn,false,1,false"));
    }

    /// Runs are read from their summaries in the order candidates.txt gives; a seed
    /// without a summary is left out; a directory with nothing is refused by name.
    #[test]
    fn reads_a_sweep_directory() {
        let dir = std::env::temp_dir().join(format!("tune-report-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for (c, seed, body) in [
            (
                "b",
                1,
                r#"{"solved_at_s":1.5,"solved_at_env_steps":9000,"wall_s":1.6,"env_steps":9100,"updates":8000,"actors":2,"algo":"ddqn","per":true,"n_step":3,"dueling":false}"#,
            ),
            (
                "a",
                2,
                r#"{"solved_at_s":null,"solved_at_env_steps":null,"wall_s":20,"env_steps":150000,"updates":10,"actors":1,"algo":"dqn"}"#,
            ),
        ] {
            let d = dir.join(c).join(format!("seed-{seed}"));
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join("summary.json"), body).unwrap();
        }
        std::fs::create_dir_all(dir.join("a/seed-3")).unwrap();
        std::fs::write(dir.join("candidates.txt"), "b\na\n").unwrap();
        let runs = read_tune(&dir).unwrap();
        assert_eq!(runs.iter().map(|r| (r.candidate.as_str(), r.seed)).collect::<Vec<_>>(), [("b", 1), ("a", 2)]);
        assert!(runs[0].per && runs[0].n_step == 3 && runs[1].solved_at_s.is_none());
        write_report(&dir).unwrap();
        assert!(dir.join("tune.png").is_file() && dir.join("tune.md").is_file());
        let empty = dir.join("empty");
        std::fs::create_dir_all(&empty).unwrap();
        let e = read_tune(&empty).unwrap_err().to_string();
        assert!(e.contains("no <candidate>/seed-<n>/summary.json"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
