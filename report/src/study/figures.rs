//! One figure per experiment: the mean curve across seeds with its 95% band, and for
//! `buffer` the final return against the buffer's size.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use super::compare::by_condition;
use super::read::Run;
use super::WINDOW;
use crate::plot::{draw_legend, ReportError};
use crate::stats::{curve_band, mean, std, Estimate};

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
    curves_chart(&left, &groups, experiment).map_err(|e| draw_err(e.to_string()))?;
    if wide {
        buffer_chart(&right, &groups).map_err(|e| draw_err(e.to_string()))?;
    }
    root.present().map_err(|e| draw_err(e.to_string()))
}

/// What drawing on a bitmap returns.
type Drawn = Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

/// A part of the figure.
type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Per condition, the mean across seeds of the full {WINDOW}-episode running mean with
/// its 95% bootstrap band, on `area`.
fn curves_chart(area: &Area<'_>, groups: &[(String, Vec<&Run>)], experiment: &str) -> Drawn {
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
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{experiment}: return per episode (mean of seeds, 95% CI)"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(WINDOW as f64..budget.max(WINDOW + 1) as f64, 0f64..ymax)?;
    chart
        .configure_mesh()
        .x_desc("episode")
        .y_desc(format!("return, running mean of {WINDOW}"))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style(("sans-serif", 14))
        .draw()?;
    for (i, (c, n_seeds, band)) in curves.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let poly: Vec<(f64, f64)> = band
            .iter()
            .enumerate()
            .map(|(j, e)| ((j + WINDOW) as f64, e.hi))
            .chain(band.iter().enumerate().rev().map(|(j, e)| ((j + WINDOW) as f64, e.lo)))
            .collect();
        chart.draw_series(std::iter::once(Polygon::new(poly, colour.mix(0.18).filled())))?;
        chart
            .draw_series(LineSeries::new(
                band.iter().enumerate().map(|(j, e)| ((j + WINDOW) as f64, e.value)),
                colour.stroke_width(2),
            ))?
            .label(format!("{c} ({n_seeds} seeds)"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2)));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}

/// `buffer`: the final mean and std of return against the buffer's size (the
/// original's Figure 5), on `area`.
fn buffer_chart(area: &Area<'_>, groups: &[(String, Vec<&Run>)]) -> Drawn {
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
    let mut c2 = ChartBuilder::on(area)
        .caption("return of the last 20 of 200 episodes vs buffer size (all seeds pooled)", ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..xmax, 0f64..ymax2)?;
    c2.configure_mesh()
        .x_desc("replay capacity")
        .y_desc("mean ± std, last 20 episodes")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style(("sans-serif", 14))
        .draw()?;
    c2.draw_series(pts.iter().map(|&(x, m, s)| {
        ErrorBar::new_vertical(x, (m - s).max(0.0), m, (m + s).min(ymax2), BLUE.stroke_width(2), 10)
    }))?;
    c2.draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), BLUE))?;
    Ok(())
}
