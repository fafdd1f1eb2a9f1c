//! `learning_curve.png` from a run's `metrics.csv`: return per episode, its running
//! mean, and a running mean ± std band, as the original study's figures showed.
//! Plotting reads only the files a run wrote; it never runs inside training.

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
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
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
        move |source| Self::Io { path: path.to_owned(), source }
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
    shared::files::atomic_write(&path, text.as_bytes()).map_err(|source| ReportError::Io { path, source })
}

/// Returns of every episode in `metrics.csv`, in file order (finish order).
pub fn read_returns(path: &Path) -> Result<Vec<f64>, ReportError> {
    let text = std::fs::read_to_string(path).map_err(|source| ReportError::Io { path: path.to_owned(), source })?;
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

/// Draws `out` (PNG) from `metrics` with a running window of `window` episodes.
pub fn learning_curve(metrics: &Path, out: &Path, title: &str, window: usize) -> Result<(), ReportError> {
    let returns = read_returns(metrics)?;
    let stats = running_stats(&returns, window);
    let draw_err = |e: String| ReportError::Draw { path: out.to_owned(), problem: e };
    // Registering twice is harmless; a failure only means text falls back to nothing.
    let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    let root = BitMapBackend::new(out, (1000, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
    let n = returns.len().max(2);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(1f64..n as f64, 0f64..520f64)
        .map_err(|e| draw_err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("episode")
        .y_desc("return")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| draw_err(e.to_string()))?;
    let band: Vec<(f64, f64)> = stats
        .iter()
        .enumerate()
        .map(|(i, (m, s))| ((i + 1) as f64, (m + s).min(520.0)))
        .chain(stats.iter().enumerate().rev().map(|(i, (m, s))| ((i + 1) as f64, (m - s).max(0.0))))
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.18).filled())))
        .map_err(|e| draw_err(e.to_string()))?
        .label(format!("running mean ± std ({window} episodes)"))
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 18, y + 5)], BLUE.mix(0.18).filled()));
    chart
        .draw_series(LineSeries::new(
            returns.iter().enumerate().map(|(i, r)| ((i + 1) as f64, *r)),
            RGBColor(150, 150, 150),
        ))
        .map_err(|e| draw_err(e.to_string()))?
        .label("return per episode")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], RGBColor(150, 150, 150)));
    chart
        .draw_series(LineSeries::new(
            stats.iter().enumerate().map(|(i, (m, _))| ((i + 1) as f64, *m)),
            BLUE.stroke_width(2),
        ))
        .map_err(|e| draw_err(e.to_string()))?
        .label(format!("running mean ({window} episodes)"))
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLUE.stroke_width(2)));
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft).map_err(draw_err)?;
    root.present().map_err(|e| draw_err(e.to_string()))
}

/// Draws `dir/learning_curve.png` from `dir/metrics.csv` (what `learner train` does
/// at the end of every run); returns the image's path.
pub fn plot_run(dir: &Path, window: usize) -> Result<PathBuf, ReportError> {
    let png = dir.join("learning_curve.png");
    let title = format!("CartPole-v1: {}", dir.file_name().map(|n| n.to_string_lossy()).unwrap_or_default());
    learning_curve(&dir.join("metrics.csv"), &png, &title, window)?;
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
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())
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
    draw_legend(&mut chart, SeriesLabelPosition::LowerRight).map_err(draw_err)?;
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
