//! The report of runs compared by env steps (`report curves --dir DIR`): `curves.csv`,
//! `curves.md` and `curves.png` from the run directories `DIR/<group>/seed-<n>/`.
//!
//! Runs of different envs' episode lengths, or of one env whose episodes grow as it
//! learns (MinAtar, Atari), are compared at equal env steps, not equal episodes: per
//! group, the training return (the running mean of the last [`WINDOW`] episodes each
//! seed had finished) on a grid of env steps, and the greedy evaluations, each as the
//! mean across seeds ± their standard deviation; the table gives each group's final
//! and best evaluation, last training returns, updates and wall time, mean ± std over
//! seeds.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use crate::plot::{draw_legend, read_json, ReportError};
use crate::stats::{mean, std};

/// Episodes in a training-return running mean.
pub const WINDOW: usize = 100;
/// Points of the env-step grid the training curves are read at.
const POINTS: usize = 200;
/// Header of `curves.csv`.
pub const CURVES_HEADER: &str =
    "group,seed,env_steps,updates,wall_s,episodes,final_eval_mean_return,best_eval_mean_return,last_window_mean_return";

const COLOURS: [RGBColor; 4] =
    [RGBColor(31, 119, 180), RGBColor(255, 127, 14), RGBColor(44, 160, 44), RGBColor(214, 39, 40)];

/// One run of a group.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveRun {
    /// Its group (the directory above `seed-<n>`).
    pub group: String,
    /// Its seed.
    pub seed: u64,
    /// Env steps, updates and seconds of the whole run (`summary.json`).
    pub env_steps: u64,
    /// Updates done.
    pub updates: u64,
    /// Wall time of the run.
    pub wall_s: f64,
    /// Every finished episode: the run's env steps when it was logged, and its return.
    pub episodes: Vec<(f64, f64)>,
    /// Every greedy evaluation during the run: env steps and mean return.
    pub evals: Vec<(f64, f64)>,
    /// The final evaluation's mean return (`None`: the run made none).
    pub final_eval: Option<f64>,
    /// The best evaluation's mean return.
    pub best_eval: Option<f64>,
}

impl CurveRun {
    /// The running mean of the last [`WINDOW`] episodes finished by env step `x`
    /// (`None` before the first).
    fn training_return_at(&self, x: f64) -> Option<f64> {
        let n = self.episodes.partition_point(|e| e.0 <= x);
        (n > 0).then(|| mean(&self.episodes[n.saturating_sub(WINDOW)..n].iter().map(|e| e.1).collect::<Vec<_>>()))
    }

    /// The mean return of the last [`WINDOW`] episodes.
    pub fn last_window(&self) -> Option<f64> {
        self.training_return_at(f64::INFINITY)
    }
}

/// The run directories `dir/<group>/seed-<n>/` that hold a `summary.json` (a run in
/// progress or killed is left out): (group, seed, path), groups in the order of the
/// file `dir/<order>` (one name a line) if there is one, else by name, seeds ascending;
/// nothing found is refused naming `expected`.
pub fn seed_dirs(dir: &Path, order: &str, expected: &'static str) -> Result<Vec<(String, u64, PathBuf)>, ReportError> {
    let mut names: Vec<String> = match std::fs::read_to_string(dir.join(order)) {
        Ok(text) => text.lines().map(str::trim).filter(|l| !l.is_empty()).map(String::from).collect(),
        Err(_) => {
            let mut found = Vec::new();
            for e in std::fs::read_dir(dir).map_err(ReportError::io(dir))? {
                let e = e.map_err(ReportError::io(dir))?;
                if e.path().is_dir() {
                    found.push(e.file_name().to_string_lossy().into_owned());
                }
            }
            found.sort();
            found
        }
    };
    names.dedup();
    let mut runs = Vec::new();
    for name in &names {
        let gdir = dir.join(name);
        let Ok(entries) = std::fs::read_dir(&gdir) else { continue };
        let mut seeds: Vec<(u64, PathBuf)> = Vec::new();
        for e in entries {
            let e = e.map_err(ReportError::io(&gdir))?;
            let file = e.file_name().to_string_lossy().into_owned();
            if let Some(seed) = file.strip_prefix("seed-").and_then(|s| s.parse().ok()) {
                if e.path().join("summary.json").is_file() {
                    seeds.push((seed, e.path()));
                }
            }
        }
        seeds.sort();
        runs.extend(seeds.into_iter().map(|(seed, path)| (name.clone(), seed, path)));
    }
    if runs.is_empty() {
        return Err(ReportError::Empty { path: dir.to_owned(), expected });
    }
    Ok(runs)
}

/// The columns `x` and `y` of every row of the CSV file at `path` (through
/// [`crate::plot::read_columns`]); a row without both is an error.
fn read_pairs(path: &Path, [x, y]: [&str; 2]) -> Result<Vec<(f64, f64)>, ReportError> {
    let rows = crate::plot::read_columns(path, &[x, y])?;
    let missing = || ReportError::Format { path: path.to_owned(), problem: format!("no {x:?} and {y:?} columns") };
    rows.into_iter().map(|r| r[0].zip(r[1]).ok_or_else(missing)).collect()
}

/// Reads the run in `dir`: its `summary.json`, `metrics.csv` and `evals.csv` (absent:
/// no evaluations).
pub fn read_curve_run(dir: &Path, group: &str, seed: u64) -> Result<CurveRun, ReportError> {
    let path = dir.join("summary.json");
    let v = read_json(&path)?;
    let num = |field: &str| {
        v[field]
            .as_f64()
            .ok_or_else(|| ReportError::Format { path: path.clone(), problem: format!("no number {field}") })
    };
    let mut episodes = read_pairs(&dir.join("metrics.csv"), ["env_steps", "return"])?;
    // Rows are in the order episodes finished; a step count never goes back, but sort
    // anyway so a lookup by env steps holds.
    episodes.sort_by(|a, b| a.0.total_cmp(&b.0));
    let evals_csv = dir.join("evals.csv");
    let evals = if evals_csv.is_file() { read_pairs(&evals_csv, ["env_steps", "mean_return"])? } else { Vec::new() };
    Ok(CurveRun {
        group: group.to_string(),
        seed,
        env_steps: num("env_steps")? as u64,
        updates: num("updates")? as u64,
        wall_s: num("wall_s")?,
        episodes,
        evals,
        final_eval: v["eval_mean_return"].as_f64(),
        best_eval: v["best_eval_mean_return"].as_f64(),
    })
}

/// Every finished run under `dir`, groups in the order of `dir/groups.txt` (else by
/// name), seeds ascending.
pub fn read_curves(dir: &Path) -> Result<Vec<CurveRun>, ReportError> {
    let seeds = seed_dirs(dir, "groups.txt", "<group>/seed-<n>/summary.json run directories")?;
    seeds.iter().map(|(group, seed, path)| read_curve_run(path, group, *seed)).collect()
}

/// The groups of `runs`, in order of first appearance, each with its runs.
fn groups(runs: &[CurveRun]) -> Vec<(&str, Vec<&CurveRun>)> {
    let mut out: Vec<(&str, Vec<&CurveRun>)> = Vec::new();
    for r in runs {
        match out.iter_mut().find(|g| g.0 == r.group) {
            Some(g) => g.1.push(r),
            None => out.push((&r.group, vec![r])),
        }
    }
    out
}

/// `curves.csv`: one row per run, the columns of [`CURVES_HEADER`].
pub fn curves_csv(runs: &[CurveRun]) -> String {
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.3}")).unwrap_or_default();
    let mut s = format!("{CURVES_HEADER}\n");
    for r in runs {
        s += &format!(
            "{},{},{},{},{:.2},{},{},{},{}\n",
            r.group,
            r.seed,
            r.env_steps,
            r.updates,
            r.wall_s,
            r.episodes.len(),
            opt(r.final_eval),
            opt(r.best_eval),
            opt(r.last_window())
        );
    }
    s
}

/// "mean ± std (n)" of the values present, or "–".
fn mean_std(values: impl Iterator<Item = Option<f64>>, digits: usize) -> String {
    let v: Vec<f64> = values.flatten().collect();
    if v.is_empty() {
        return "–".into();
    }
    format!("{:.digits$} ± {:.digits$}", mean(&v), std(&v))
}

/// `curves.md`: per group, mean ± std over its seeds.
pub fn curves_md(runs: &[CurveRun]) -> String {
    let mut s = format!(
        "| group | seeds | env steps | updates | wall s | final greedy eval | best greedy eval | training return, last {WINDOW} episodes |\n|---|---|---|---|---|---|---|---|\n"
    );
    for (g, rs) in groups(runs) {
        s += &format!(
            "| {g} | {} | {} | {} | {} | {} | {} | {} |\n",
            rs.len(),
            mean_std(rs.iter().map(|r| Some(r.env_steps as f64)), 0),
            mean_std(rs.iter().map(|r| Some(r.updates as f64)), 0),
            mean_std(rs.iter().map(|r| Some(r.wall_s)), 1),
            mean_std(rs.iter().map(|r| r.final_eval), 2),
            mean_std(rs.iter().map(|r| r.best_eval), 2),
            mean_std(rs.iter().map(|r| r.last_window()), 2),
        );
    }
    s + &format!(
        "\nMean ± standard deviation over seeds. A greedy evaluation is the mean return of its episodes; the training return is the mean of the last {WINDOW} episodes a run finished (ε-greedy).\n"
    )
}

/// A group's training curve on the env-step grid: (x, mean, std) across its seeds,
/// where every seed has finished an episode.
fn training_band(rs: &[&CurveRun], top: f64) -> Vec<(f64, f64, f64)> {
    (1..=POINTS)
        .filter_map(|i| {
            let x = top * i as f64 / POINTS as f64;
            let v: Option<Vec<f64>> = rs.iter().map(|r| r.training_return_at(x)).collect();
            v.map(|v| (x, mean(&v), std(&v)))
        })
        .collect()
}

/// A group's evaluations: the k-th of every seed, as (mean env steps, mean, std),
/// over the evaluations every seed made.
fn eval_points(rs: &[&CurveRun]) -> Vec<(f64, f64, f64)> {
    let n = rs.iter().map(|r| r.evals.len()).min().unwrap_or(0);
    (0..n)
        .map(|k| {
            let xs: Vec<f64> = rs.iter().map(|r| r.evals[k].0).collect();
            let ys: Vec<f64> = rs.iter().map(|r| r.evals[k].1).collect();
            (mean(&xs), mean(&ys), std(&ys))
        })
        .collect()
}

/// A group's curve: its name, its seed count and its points (x, mean, std).
type GroupCurve<'a> = (&'a str, usize, Vec<(f64, f64, f64)>);

/// What drawing on a bitmap returns.
type Drawn = Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

/// Draws `out`: training return (left) and greedy evaluations (right) against env
/// steps, per group the mean across seeds ± std.
pub fn curves_png(runs: &[CurveRun], out: &Path, title: &str) -> Result<(), ReportError> {
    let draw_err = |e: String| ReportError::Draw { path: out.to_owned(), problem: e };
    let _ = register_font("sans-serif", FontStyle::Normal, crate::plot::FONT);
    let gs = groups(runs);
    let top = runs.iter().map(|r| r.env_steps as f64).fold(1.0, f64::max);
    let training: Vec<GroupCurve> = gs.iter().map(|(g, rs)| (*g, rs.len(), training_band(rs, top))).collect();
    let evals: Vec<GroupCurve> = gs.iter().map(|(g, rs)| (*g, rs.len(), eval_points(rs))).collect();
    let highest = training.iter().chain(&evals).flat_map(|c| c.2.iter().map(|p| p.1 + p.2)).fold(1.0f64, f64::max);
    let lowest = training.iter().chain(&evals).flat_map(|c| c.2.iter().map(|p| p.1 - p.2)).fold(0.0f64, f64::min);
    let range = (lowest * 1.1, highest * 1.1);
    let root = BitMapBackend::new(out, (1500, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
    let (left, right) = root.split_horizontally(750);
    let left_title = format!("{title}: training return (running mean of {WINDOW})");
    panel(&left, &left_title, &training, top, range, false).map_err(|e| draw_err(e.to_string()))?;
    panel(&right, &format!("{title}: greedy evaluations"), &evals, top, range, true)
        .map_err(|e| draw_err(e.to_string()))?;
    root.present().map_err(|e| draw_err(e.to_string()))
}

/// One panel: per group a mean line with a ± std band (`points`: markers with bars).
fn panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    title: &str,
    curves: &[GroupCurve<'_>],
    top: f64,
    (lo, hi): (f64, f64),
    points: bool,
) -> Drawn {
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 17))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..top, lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("env steps")
        .y_desc("return (mean of seeds ± std)")
        .x_label_formatter(&|x| if top >= 1e6 { format!("{:.1}M", x / 1e6) } else { format!("{:.0}k", x / 1e3) })
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style(("sans-serif", 13))
        .draw()?;
    for (i, (g, seeds, c)) in curves.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        if points {
            chart.draw_series(
                c.iter().map(|p| ErrorBar::new_vertical(p.0, p.1 - p.2, p.1, p.1 + p.2, colour.filled(), 6)),
            )?;
        } else {
            let band: Vec<(f64, f64)> =
                c.iter().map(|p| (p.0, p.1 + p.2)).chain(c.iter().rev().map(|p| (p.0, p.1 - p.2))).collect();
            chart.draw_series(std::iter::once(Polygon::new(band, colour.mix(0.18).filled())))?;
        }
        chart
            .draw_series(LineSeries::new(c.iter().map(|p| (p.0, p.1)), colour.stroke_width(2)))?
            .label(format!("{g} ({seeds} seeds)"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2)));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)
}

/// Reads the runs in `dir` and writes its report files; returns the markdown.
pub fn write_report(dir: &Path) -> Result<String, ReportError> {
    let runs = read_curves(dir)?;
    let write = |name: &str, text: &str| crate::plot::write_report_file(dir, name, text);
    write("curves.csv", &curves_csv(&runs))?;
    let md = curves_md(&runs);
    write("curves.md", &md)?;
    let title = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    curves_png(&runs, &dir.join("curves.png"), &title)?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Writes a run directory of `episodes` (env steps, return) and `evals`.
    fn run_dir(dir: &Path, summary: &str, episodes: &[(u64, f64)], evals: &[(u64, f64)]) {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join("summary.json"), summary).unwrap();
        let mut m = String::from("wall_s,actor,episode,return,length,epsilon,policy_version,updates,env_steps\n");
        for (i, (s, r)) in episodes.iter().enumerate() {
            m += &format!("0.1,0,{i},{r},5,0.5,0,0,{s}\n");
        }
        std::fs::write(dir.join("metrics.csv"), m).unwrap();
        let mut e = String::from("wall_s,env_steps,updates,mean_return,min_return,max_return,std_return\n");
        for (s, r) in evals {
            e += &format!("1.0,{s},10,{r},0,0,0\n");
        }
        std::fs::write(dir.join("evals.csv"), e).unwrap();
    }

    /// Two seeds of one group and one of another: the table gives each group's mean ±
    /// std over its seeds, the training curve is read at env steps (the running mean of
    /// the episodes finished by then), the k-th evaluations are averaged across seeds,
    /// and the figure is drawn; a directory of no runs is refused by name.
    #[test]
    fn groups_are_compared_at_equal_env_steps() {
        let dir = std::env::temp_dir().join(format!("curves-report-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let summary = |wall: f64, eval: f64| {
            format!(
                r#"{{"env_steps":1000,"updates":900,"wall_s":{wall},"eval_mean_return":{eval},"best_eval_mean_return":{eval}}}"#
            )
        };
        run_dir(&dir.join("mlp/seed-1"), &summary(10.0, 4.0), &[(100, 1.0), (600, 3.0)], &[(500, 2.0), (1000, 4.0)]);
        run_dir(&dir.join("mlp/seed-2"), &summary(12.0, 6.0), &[(300, 5.0), (900, 7.0)], &[(510, 4.0), (1000, 6.0)]);
        run_dir(&dir.join("conv/seed-1"), &summary(20.0, 9.0), &[(200, 9.0)], &[]);
        std::fs::create_dir_all(dir.join("mlp/seed-3")).unwrap(); // no summary: in progress
        std::fs::write(dir.join("groups.txt"), "mlp\nconv\n").unwrap();
        let runs = read_curves(&dir).unwrap();
        assert_eq!(
            runs.iter().map(|r| (r.group.as_str(), r.seed)).collect::<Vec<_>>(),
            [("mlp", 1), ("mlp", 2), ("conv", 1)]
        );
        assert_eq!(runs[0].training_return_at(50.0), None);
        assert_eq!(runs[0].training_return_at(600.0), Some(2.0));
        assert_eq!(runs[1].last_window(), Some(6.0));
        let gs = groups(&runs);
        // Seed 2 has finished nothing before 300 steps: the band starts where both have.
        let band = training_band(&gs[0].1, 1000.0);
        assert!((band[0].0 - 300.0).abs() < 1e-9 && band[0].1 == 3.0, "{:?}", band[0]);
        assert_eq!(band.last().unwrap().1, 4.0);
        assert_eq!(eval_points(&gs[0].1), [(505.0, 3.0, 2f64.sqrt()), (1000.0, 5.0, 2f64.sqrt())]);
        let md = write_report(&dir).unwrap();
        assert!(
            md.contains("| mlp | 2 | 1000 ± 0 | 900 ± 0 | 11.0 ± 1.4 | 5.00 ± 1.41 | 5.00 ± 1.41 | 4.00 ± 2.83 |"),
            "{md}"
        );
        assert!(md.contains("| conv | 1 |"), "{md}");
        assert!(dir.join("curves.png").is_file() && dir.join("curves.csv").is_file());
        let csv = std::fs::read_to_string(dir.join("curves.csv")).unwrap();
        assert!(
            csv.starts_with(CURVES_HEADER) && csv.contains("\nmlp,2,1000,900,12.00,2,6.000,6.000,6.000\n"),
            "{csv}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(matches!(read_curves(&dir), Err(ReportError::Io { .. } | ReportError::Empty { .. })));
    }
}
