//! `learning_curve.png` from a run's `metrics.csv`: return per episode, its running
//! mean, and a running mean ± std band, as the original study's figures showed.
//! Plotting reads only the files a run wrote; it never runs inside training.

use shared::envs::EnvId;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

/// DejaVu Sans (free licence, see `assets/DejaVuSans-LICENSE.txt`), embedded so
/// plots render on machines without system fonts.
pub(crate) static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Errors of the report commands (plots, sweep and study reports): reading what runs
/// wrote, and writing figures and tables.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be read or written.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        error: std::io::Error,
    },
    /// A file is not what a run writes.
    #[error("{path}: {problem}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// The directory holds nothing to report on.
    #[error("{path}: no {expected} found")]
    Empty {
        /// The directory.
        path: PathBuf,
        /// What was looked for.
        expected: &'static str,
    },
    /// Drawing or encoding failed.
    #[error("cannot draw {path}: {problem}")]
    Draw {
        /// The image.
        path: PathBuf,
        /// What went wrong.
        problem: String,
    },
}

impl ReportError {
    /// An I/O error on `path`, for `map_err`.
    pub fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |error| Self::Io { path: path.to_owned(), error }
    }
}

/// Reads a JSON file a run wrote (`summary.json`, `config.json`).
pub(crate) fn read_json(path: &Path) -> Result<serde_json::Value, ReportError> {
    let text = std::fs::read_to_string(path).map_err(ReportError::io(path))?;
    serde_json::from_str(&text).map_err(|e| ReportError::Format { path: path.to_owned(), problem: e.to_string() })
}

/// Writes the report file `dir/name` atomically.
pub fn write_report_file(dir: &Path, name: &str, text: &str) -> Result<(), ReportError> {
    let path = dir.join(name);
    shared::files::atomic_write(&path, text.as_bytes()).map_err(|error| ReportError::Io { path, error })
}

/// Returns of every episode in `metrics.csv`, in file order (finish order).
pub fn read_returns(path: &Path) -> Result<Vec<f64>, ReportError> {
    let text = std::fs::read_to_string(path).map_err(|error| ReportError::Io { path: path.to_owned(), error })?;
    let fmt = |problem: String| ReportError::Format { path: path.to_owned(), problem };
    let mut lines = text.lines();
    let header = lines.next().ok_or_else(|| fmt("empty file, expected a CSV header".into()))?;
    let col = header
        .split(',')
        .position(|c| c == "return")
        .ok_or_else(|| fmt(format!("no \"return\" column in header {header:?}")))?;
    lines
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            l.split(',')
                .nth(col)
                .and_then(|v| v.parse::<f64>().ok())
                .ok_or_else(|| fmt(format!("line {}: no numeric return in {l:?}", i + 2)))
        })
        .collect()
}

/// Mean and standard deviation of the last `window` values at every index
/// (fewer at the start).
pub fn running_stats(values: &[f64], window: usize) -> Vec<(f64, f64)> {
    let window = window.max(1);
    (0..values.len())
        .map(|i| {
            let w = &values[(i + 1).saturating_sub(window)..=i];
            let mean = w.iter().sum::<f64>() / w.len() as f64;
            let var = w.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / w.len() as f64;
            (mean, var.sqrt())
        })
        .collect()
}

/// Columns of a CSV file by header name (`None` for a column it does not have), one
/// `Vec` per row; a row with a non-number in a named column is an error.
pub(crate) fn read_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<Option<f64>>>, ReportError> {
    let text = std::fs::read_to_string(path).map_err(ReportError::io(path))?;
    let fmt = |problem: String| ReportError::Format { path: path.to_owned(), problem };
    let mut lines = text.lines();
    let header: Vec<&str> =
        lines.next().ok_or_else(|| fmt("empty file, expected a CSV header".into()))?.split(',').collect();
    let cols: Vec<Option<usize>> = names.iter().map(|n| header.iter().position(|c| c == n)).collect();
    lines
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let f: Vec<&str> = l.split(',').collect();
            cols.iter()
                .zip(names)
                .map(|(c, name)| match c {
                    None => Ok(None),
                    Some(c) => f
                        .get(*c)
                        .and_then(|v| v.parse::<f64>().ok())
                        .map(Some)
                        .ok_or_else(|| fmt(format!("line {}: no numeric {name} in {l:?}", i + 2))),
                })
                .collect()
        })
        .collect()
}

/// One greedy evaluation on the learning curve: at the episode count when it ran,
/// its mean return and the spread of its episodes (± std, or min–max for runs written
/// before evals.csv had a std column).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalMark {
    /// Episodes finished when it ran (its x).
    pub episode: f64,
    /// Mean return of its episodes.
    pub mean: f64,
    /// Lower end of the bar.
    pub low: f64,
    /// Upper end of the bar.
    pub high: f64,
}

/// The evaluations of a run directory (`evals.csv`), placed at the episode count when
/// each ran: the episodes of `metrics.csv` whose `env_steps` (or, for runs written
/// before that column, the sum of lengths so far) is at most the evaluation's.
pub fn eval_marks(dir: &Path) -> Result<Vec<EvalMark>, ReportError> {
    let evals = dir.join("evals.csv");
    if !evals.exists() {
        return Ok(Vec::new());
    }
    let metrics = read_columns(&dir.join("metrics.csv"), &["env_steps", "length"])?;
    let mut ended = 0.0;
    let at: Vec<f64> = metrics
        .iter()
        .map(|r| {
            ended += r[1].unwrap_or(0.0);
            r[0].unwrap_or(ended)
        })
        .collect();
    let rows = read_columns(&evals, &["env_steps", "mean_return", "std_return", "min_return", "max_return"])?;
    Ok(rows
        .iter()
        .filter_map(|r| {
            let (steps, mean) = (r[0]?, r[1]?);
            let (low, high) = match r[2] {
                Some(std) => (mean - std, mean + std),
                None => (r[3].unwrap_or(mean), r[4].unwrap_or(mean)),
            };
            let episode = at.partition_point(|&s| s <= steps) as f64;
            Some(EvalMark { episode: episode.max(1.0), mean, low, high })
        })
        .collect())
}

/// What the learning curve shows besides the episodes.
#[derive(Debug, Clone, Default)]
pub struct CurveExtras {
    /// The greedy evaluations.
    pub evals: Vec<EvalMark>,
    /// The run's solve threshold and, if it solved, the episode count at the solving
    /// evaluation.
    pub solve: Option<(f64, Option<f64>)>,
    /// The env's lowest and highest return (the y axis); `None`: CartPole's 0 to 500.
    pub returns: Option<(f64, f64)>,
}

/// Draws `out` (PNG) from `metrics` with a running window of `window` episodes.
pub fn learning_curve(metrics: &Path, out: &Path, title: &str, window: usize) -> Result<(), ReportError> {
    learning_curve_with(metrics, out, title, window, &CurveExtras::default())
}

/// What drawing on a bitmap returns.
type Drawn = Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

/// The learning curve's chart: episodes on x, returns on y.
type Curve<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// [`learning_curve`] with the run's evaluations (markers with bars at the episode
/// each ran) and the solve threshold and point.
pub fn learning_curve_with(
    metrics: &Path,
    out: &Path,
    title: &str,
    window: usize,
    extras: &CurveExtras,
) -> Result<(), ReportError> {
    let returns = read_returns(metrics)?;
    let draw_err = |e: String| ReportError::Draw { path: out.to_owned(), problem: e };
    // Registering twice is harmless; a failure only means text falls back to nothing.
    let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    let root = BitMapBackend::new(out, (1000, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
    let n = returns.len().max(2);
    let (lo, hi) = extras.returns.unwrap_or((0.0, 500.0));
    // A margin of 4% above and below, so the limits themselves are not on the frame.
    let (lo, hi) = (lo - 0.04 * (hi - lo), hi + 0.04 * (hi - lo));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(1f64..n as f64, lo..hi)
        .map_err(|e| draw_err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("episode")
        .y_desc("return")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| draw_err(e.to_string()))?;
    draw_episodes(&mut chart, &returns, window, (lo, hi)).map_err(|e| draw_err(e.to_string()))?;
    draw_extras(&mut chart, extras, n, (lo, hi)).map_err(|e| draw_err(e.to_string()))?;
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft).map_err(|e| draw_err(e.to_string()))?;
    root.present().map_err(|e| draw_err(e.to_string()))
}

/// The episodes: each one's return, the running mean over `window` episodes and its
/// ± std band (clipped to the y range `lo..hi`).
fn draw_episodes(chart: &mut Curve<'_, '_>, returns: &[f64], window: usize, (lo, hi): (f64, f64)) -> Drawn {
    let stats = running_stats(returns, window);
    let band: Vec<(f64, f64)> = stats
        .iter()
        .enumerate()
        .map(|(i, (m, s))| ((i + 1) as f64, (m + s).min(hi)))
        .chain(stats.iter().enumerate().rev().map(|(i, (m, s))| ((i + 1) as f64, (m - s).max(lo))))
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.18).filled())))?
        .label(format!("running mean ± std ({window} episodes)"))
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 18, y + 5)], BLUE.mix(0.18).filled()));
    chart
        .draw_series(LineSeries::new(
            returns.iter().enumerate().map(|(i, r)| ((i + 1) as f64, *r)),
            RGBColor(150, 150, 150),
        ))?
        .label("return per episode")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], RGBColor(150, 150, 150)));
    chart
        .draw_series(LineSeries::new(
            stats.iter().enumerate().map(|(i, (m, _))| ((i + 1) as f64, *m)),
            BLUE.stroke_width(2),
        ))?
        .label(format!("running mean ({window} episodes)"))
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLUE.stroke_width(2)));
    Ok(())
}

/// The solve threshold over `n` episodes, the greedy evaluations (mean ± std bars
/// clipped to `lo..hi`) and the solving point.
fn draw_extras(chart: &mut Curve<'_, '_>, extras: &CurveExtras, n: usize, (lo, hi): (f64, f64)) -> Drawn {
    let orange = RGBColor(230, 120, 0);
    if let Some((threshold, _)) = extras.solve {
        chart
            .draw_series(DashedLineSeries::new([(1.0, threshold), (n as f64, threshold)], 8, 6, BLACK.mix(0.5).into()))?
            .label(format!("solve threshold ({threshold:.0})"))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK.mix(0.5)));
    }
    if !extras.evals.is_empty() {
        let bars = extras
            .evals
            .iter()
            .map(|e| ErrorBar::new_vertical(e.episode, e.low.max(lo), e.mean, e.high.min(hi), orange.filled(), 8));
        chart.draw_series(bars)?;
        chart
            .draw_series(extras.evals.iter().map(|e| Circle::new((e.episode, e.mean), 4, orange.filled())))?
            .label("greedy evaluation (mean ± std)")
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, orange.filled()));
    }
    if let Some((threshold, Some(episode))) = extras.solve {
        let red = RGBColor(200, 0, 0);
        chart
            .draw_series(std::iter::once(Cross::new((episode, threshold), 9, red.stroke_width(3))))?
            .label(format!("solved (episode {episode:.0})"))
            .legend(move |(x, y)| Cross::new((x + 9, y), 6, red.stroke_width(2)));
    }
    Ok(())
}

/// Draws `dir/learning_curve.png` from `dir/metrics.csv` (what `learner train` does
/// at the end of every run), with the evaluations of `dir/evals.csv` and the solve
/// point of `dir/summary.json`; returns the image's path.
pub fn plot_run(dir: &Path, window: usize) -> Result<PathBuf, ReportError> {
    let png = dir.join("learning_curve.png");
    let config = read_json(&dir.join("config.json")).unwrap_or_default();
    let env = EnvId::of_config(&config).unwrap_or_default();
    let title = format!("{}: {}", env.spec().name, dir.file_name().map(|n| n.to_string_lossy()).unwrap_or_default());
    let threshold = config["train"]["run"]["solve_return"].as_f64().unwrap_or(env.spec().solved_return);
    let summary = read_json(&dir.join("summary.json")).unwrap_or_default();
    let solved = summary["solved_at_episode"].as_f64();
    let extras = CurveExtras {
        evals: eval_marks(dir)?,
        solve: Some((threshold, solved)),
        returns: Some(env.spec().return_range),
    };
    learning_curve_with(&dir.join("metrics.csv"), &png, &title, window, &extras)?;
    Ok(png)
}

/// Every figure of a run directory: the learning curve, and `rss.png` from a soak's
/// memory record (`rss.csv`, scripts/soak.sh) if there is one; returns their paths.
pub fn run_figures(dir: &Path, window: usize) -> Result<Vec<PathBuf>, ReportError> {
    let mut figures = vec![plot_run(dir, window)?];
    let rss = dir.join("rss.csv");
    if rss.exists() {
        let png = dir.join("rss.png");
        rss_curve(&rss, &png, "Learner memory during the soak")?;
        figures.push(png);
    }
    Ok(figures)
}

/// The legend every figure of the project uses, at `pos`.
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
}

/// Draws `out` (PNG) from a soak's `rss.csv` (`t_s,learner_pid,rss_kb`): the learner's
/// resident memory over time, one colour per learner process (a resume starts a new one).
pub fn rss_curve(csv: &Path, out: &Path, title: &str) -> Result<(), ReportError> {
    let text = std::fs::read_to_string(csv).map_err(ReportError::io(csv))?;
    let fmt = |problem: String| ReportError::Format { path: csv.to_owned(), problem };
    let mut lines = text.lines();
    if lines.next() != Some("t_s,learner_pid,rss_kb") {
        return Err(fmt("expected the header t_s,learner_pid,rss_kb".into()));
    }
    // (pid, points) per learner process, in order.
    let mut parts: Vec<(u64, Vec<(f64, f64)>)> = Vec::new();
    for (i, l) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let f: Vec<&str> = l.split(',').collect();
        let num = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok());
        let (Some(t), Some(pid)) = (num(0), num(1)) else {
            return Err(fmt(format!("line {}: expected numbers in {l:?}", i + 2)));
        };
        // A sample taken as the process went away has no RSS; skip it.
        let Some(kb) = num(2) else { continue };
        match parts.last_mut() {
            Some((p, pts)) if *p == pid as u64 => pts.push((t / 60.0, kb / 1024.0)),
            _ => parts.push((pid as u64, vec![(t / 60.0, kb / 1024.0)])),
        }
    }
    let all = parts.iter().flat_map(|(_, p)| p.iter());
    let (t_max, mib_max) = all.fold((1.0f64, 1.0f64), |(t, m), &(x, y)| (t.max(x), m.max(y)));
    let draw_err = |e: String| ReportError::Draw { path: out.to_owned(), problem: e };
    let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    let root = BitMapBackend::new(out, (1000, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..t_max, 0f64..mib_max * 1.2)
        .map_err(|e| draw_err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("minutes")
        .y_desc("learner RSS (MiB)")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| draw_err(e.to_string()))?;
    for (k, (_, pts)) in parts.iter().enumerate() {
        let color = Palette99::pick(k).stroke_width(2);
        let series =
            chart.draw_series(LineSeries::new(pts.iter().copied(), color)).map_err(|e| draw_err(e.to_string()))?;
        let name = if k == 0 { "learner".to_string() } else { format!("learner after resume {k}") };
        series.label(name).legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], Palette99::pick(k)));
    }
    draw_legend(&mut chart, SeriesLabelPosition::LowerRight).map_err(|e| draw_err(e.to_string()))?;
    root.present().map_err(|e| draw_err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_stats_hand_values() {
        let s = running_stats(&[1.0, 3.0, 5.0, 7.0], 2);
        assert_eq!(s, vec![(1.0, 0.0), (2.0, 1.0), (4.0, 1.0), (6.0, 1.0)]);
    }

    #[test]
    fn reads_returns_by_column_name_and_reports_bad_rows() {
        let dir = std::env::temp_dir().join(format!("zc-dqn-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("metrics.csv");
        std::fs::write(&p, "wall_s,actor,episode,return\n0.1,0,0,12\n0.2,0,1,30\n").unwrap();
        assert_eq!(read_returns(&p).unwrap(), vec![12.0, 30.0]);
        let png = dir.join("curve.png");
        learning_curve(&p, &png, "test", 20).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
        std::fs::write(&p, "wall_s,actor,episode,return\n0.1,0,0,x\n").unwrap();
        let e = read_returns(&p).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        std::fs::write(&p, "a,b\n").unwrap();
        assert!(read_returns(&p).unwrap_err().to_string().contains("\"return\""));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Each evaluation sits at the episodes finished by its env step (metrics.csv's
    /// env_steps, or the lengths summed for older runs), with ± std, or min–max where
    /// evals.csv has no std; the run's figure draws with them and the solve point.
    #[test]
    fn evaluations_sit_at_the_episode_they_ran() {
        let dir = std::env::temp_dir().join(format!("zc-dqn-evals-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rows =
            "0.1,0,0,10,10,0.1,0,0,10\n0.2,1,1,20,20,0.1,0,0,30\n0.3,0,2,30,30,0.1,0,0,60\n0.4,1,3,40,40,0.1,0,0,100\n";
        let header = "wall_s,actor,episode,return,length,epsilon,policy_version,updates,env_steps\n";
        std::fs::write(dir.join("metrics.csv"), format!("{header}{rows}")).unwrap();
        std::fs::write(
            dir.join("evals.csv"),
            "wall_s,env_steps,updates,mean_return,min_return,max_return,std_return\n1,30,5,50,40,60,5\n2,75,9,480,470,500,10\n",
        )
        .unwrap();
        let marks = eval_marks(&dir).unwrap();
        assert_eq!(
            marks,
            vec![
                EvalMark { episode: 2.0, mean: 50.0, low: 45.0, high: 55.0 },
                EvalMark { episode: 3.0, mean: 480.0, low: 470.0, high: 490.0 }
            ]
        );
        // An older run: no env_steps in metrics.csv (lengths summed: 10, 30, 60, 100), no std.
        let old = rows.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string() + "\n").collect::<String>();
        std::fs::write(dir.join("metrics.csv"), format!("{}\n{old}", header.trim_end().rsplit_once(',').unwrap().0))
            .unwrap();
        std::fs::write(
            dir.join("evals.csv"),
            "wall_s,env_steps,updates,mean_return,min_return,max_return\n2,75,9,480,470,500\n",
        )
        .unwrap();
        assert_eq!(eval_marks(&dir).unwrap(), vec![EvalMark { episode: 3.0, mean: 480.0, low: 470.0, high: 500.0 }]);
        std::fs::write(dir.join("summary.json"), r#"{"solved_at_episode": 3}"#).unwrap();
        let png = plot_run(&dir, 2).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn draws_a_soak_memory_record_and_refuses_other_files() {
        let dir = std::env::temp_dir().join(format!("zc-dqn-rss-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("rss.csv");
        // Two learner processes; a sample without RSS (process gone) is skipped.
        std::fs::write(&p, "t_s,learner_pid,rss_kb\n5,10,12000\n10,10,12100\n15,11,\n20,11,11900\n").unwrap();
        let png = dir.join("rss.png");
        rss_curve(&p, &png, "test").unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
        std::fs::write(&p, "t,pid\n1,2\n").unwrap();
        assert!(matches!(rss_curve(&p, &png, "test"), Err(ReportError::Format { .. })));
        std::fs::write(&p, "t_s,learner_pid,rss_kb\nx,1,2\n").unwrap();
        assert!(rss_curve(&p, &png, "test").unwrap_err().to_string().contains("line 2"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
