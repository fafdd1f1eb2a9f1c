//! The report of an actor-count sweep (`scripts/scale_actors.sh`): reads the run
//! directories the sweep made and writes `scaling.csv`, `scaling.md`, `scaling.png`
//! and `broadcast.csv`.
//!
//! The sweep leaves one directory per mode and actor count, `DIR/<mode>-<n>/`:
//! - `local-<n>`: `actor-<i>.json` of `actor --local --seconds S` (no learner);
//! - `collect-<n>`: a `learner train --collect-only` run directory plus `actor-<i>.json`;
//! - `train-<n>`: a `learner train` run directory plus `actor-<i>.json`.
//!
//! Every rate is per wall-clock second of the process that measured it; CPU is in
//! cores (CPU seconds over wall seconds), summed over the actors.

use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use serde_json::Value;

use crate::plot::ReportError;

/// The sweep's modes, in table order.
pub const MODES: [&str; 3] = ["local", "collect", "train"];
/// Header of `scaling.csv`.
pub const SCALING_HEADER: &str =
    "mode,actors,env_steps_per_s,transitions_per_s,updates_per_s,mean_policy_lag,learner_cpu,actors_cpu";
/// Header of `memory.csv`.
pub const MEMORY_HEADER: &str =
    "mode,actors,learner_peak_rss_mb,learner_anon_mb,learner_shmem_mb,actor_peak_rss_mb,actor_anon_mb,actor_shmem_mb";
/// Header of `broadcast.csv`.
pub const BROADCAST_HEADER: &str = "actors,layout,weights_published,loads,p50_us,p99_us,max_us";

/// One mode at one actor count.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// `local`, `collect` or `train`.
    pub mode: String,
    /// Actor processes.
    pub actors: u32,
    /// Env steps the actors took per second (summed over actors).
    pub env_steps_per_s: f64,
    /// Transitions the learner took in per second (0 in local mode).
    pub transitions_per_s: f64,
    /// Learner updates per second.
    pub updates_per_s: f64,
    /// Mean learner updates between acting and training on a transition.
    pub mean_policy_lag: f64,
    /// Cores the learner process used.
    pub learner_cpu: f64,
    /// Cores the actor processes used, summed.
    pub actors_cpu: f64,
    /// Updates per transition past `learning_starts`, over the one asked for (train mode).
    pub replay_ratio_kept: Option<f64>,
    /// Weight broadcast (train mode): versions published, loads, mean of the actors'
    /// p50, worst actor's p99 and max, in µs.
    pub broadcast: Option<Broadcast>,
    /// The network, e.g. `4-64-64-2`.
    pub layout: String,
    /// Memory of the learner (absent in local mode) and the largest of each figure
    /// over the actors, in MB; absent for reports that do not say.
    pub memory: Option<MemoryRow>,
}

/// Resident memory of one point's processes, in MB (10⁶ bytes).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MemoryRow {
    /// Learner: peak RSS, private and shared resident memory at the end (0 in local mode).
    pub learner: [f64; 3],
    /// Actors: the largest peak RSS, private and shared resident memory over them.
    pub actor: [f64; 3],
}

/// Peak RSS, private and shared resident memory of a report's `memory` field, in MB.
fn memory_of(v: &Value) -> Option<[f64; 3]> {
    let m = v.get("memory")?;
    let mb = |k: &str| m.get(k).and_then(Value::as_f64).map(|b| b / 1e6);
    Some([mb("peak_rss")?, mb("rss_anon")?, mb("rss_shmem")?])
}

/// Weight-broadcast latency of one train run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Broadcast {
    /// Versions the learner published.
    pub published: u64,
    /// Versions loaded, over all actors.
    pub loads: u64,
    /// Mean over actors of each actor's median latency.
    pub p50_us: f64,
    /// Worst actor's 99th percentile.
    pub p99_us: f64,
    /// Worst single load.
    pub max_us: f64,
}

fn read_json(path: &Path) -> Result<Value, ReportError> {
    let text = std::fs::read_to_string(path).map_err(ReportError::io(path))?;
    // An actor's stdout may carry other lines; its report is the last JSON line.
    let line = text.lines().rev().find(|l| l.trim_start().starts_with('{')).unwrap_or(&text);
    let first = serde_json::from_str(line);
    first
        .or_else(|_| serde_json::from_str(&text))
        .map_err(|e| ReportError::Format { path: path.to_owned(), problem: format!("not a JSON report: {e}") })
}

fn num(v: &Value, path: &Path, keys: &[&str]) -> Result<f64, ReportError> {
    let mut cur = v;
    for k in keys {
        cur = cur.get(k).unwrap_or(&Value::Null);
    }
    cur.as_f64().ok_or_else(|| ReportError::Format {
        path: path.to_owned(),
        problem: format!("no numeric field {:?}", keys.join(".")),
    })
}

/// What the actors of one run directory did.
struct ActorTotals {
    env_steps_per_s: f64,
    cpu: f64,
    latency: Vec<(f64, f64, f64, f64)>,
    /// Largest of each memory figure over the actors (`None` if one did not say).
    memory: Option<[f64; 3]>,
}

fn actor_totals(run: &Path, actors: u32) -> Result<ActorTotals, ReportError> {
    let mut t = ActorTotals { env_steps_per_s: 0.0, cpu: 0.0, latency: Vec::new(), memory: Some([0.0; 3]) };
    for i in 0..actors {
        let path = run.join(format!("actor-{i}.json"));
        let v = read_json(&path)?;
        let wall = num(&v, &path, &["wall_s"])?.max(1e-9);
        t.env_steps_per_s += num(&v, &path, &["env_steps"])? / wall;
        t.cpu += num(&v, &path, &["cpu_s"])? / wall;
        t.memory = t.memory.zip(memory_of(&v)).map(|(a, b)| std::array::from_fn(|k| a[k].max(b[k])));
        if v.get("weight_latency").is_some() {
            let l = |k| num(&v, &path, &["weight_latency", k]);
            t.latency.push((l("count")?, l("p50_us")?, l("p99_us")?, l("max_us")?));
        }
    }
    Ok(t)
}

/// Reads one `<mode>-<n>` directory.
pub fn read_row(run: &Path, mode: &str, actors: u32) -> Result<Row, ReportError> {
    let totals = actor_totals(run, actors)?;
    if mode == "local" {
        let path = run.join("actor-0.json");
        let layout = read_json(&path)?.get("layout").and_then(Value::as_str).unwrap_or("?").to_string();
        return Ok(Row {
            mode: mode.into(),
            actors,
            env_steps_per_s: totals.env_steps_per_s,
            transitions_per_s: 0.0,
            updates_per_s: 0.0,
            mean_policy_lag: 0.0,
            learner_cpu: 0.0,
            actors_cpu: totals.cpu,
            replay_ratio_kept: None,
            broadcast: None,
            layout,
            memory: totals.memory.map(|actor| MemoryRow { learner: [0.0; 3], actor }),
        });
    }
    let sp = run.join("summary.json");
    let s = read_json(&sp)?;
    let cp = run.join("config.json");
    let c = read_json(&cp)?;
    let wall = num(&s, &sp, &["wall_s"])?.max(1e-9);
    let updates = num(&s, &sp, &["updates"])?;
    let received = num(&s, &sp, &["transitions_received"])?;
    let layout = c
        .get("layout")
        .and_then(Value::as_array)
        .map(|a| a.iter().map(|x| x.to_string()).collect::<Vec<_>>().join("-"))
        .unwrap_or_else(|| "?".into());
    // As `Layout`'s display: the head is not among the sizes.
    let dueling = c.pointer("/train/network/dueling").and_then(Value::as_bool) == Some(true);
    let layout = if dueling { format!("{layout} (dueling)") } else { layout };
    let replay_ratio_kept = if mode == "train" {
        let asked = num(&c, &cp, &["train", "dqn", "updates_per_step"])?;
        let starts = num(&c, &cp, &["train", "dqn", "learning_starts"])?;
        let eligible = received - starts + 1.0;
        (eligible > 0.0 && asked > 0.0).then(|| updates / eligible / asked)
    } else {
        None
    };
    let broadcast = (mode == "train" && !totals.latency.is_empty()).then(|| {
        let l = &totals.latency;
        Broadcast {
            published: num(&s, &sp, &["weights_published"]).unwrap_or(0.0) as u64,
            loads: l.iter().map(|x| x.0).sum::<f64>() as u64,
            p50_us: l.iter().map(|x| x.1).sum::<f64>() / l.len() as f64,
            p99_us: l.iter().map(|x| x.2).fold(0.0, f64::max),
            max_us: l.iter().map(|x| x.3).fold(0.0, f64::max),
        }
    });
    Ok(Row {
        mode: mode.into(),
        actors,
        env_steps_per_s: totals.env_steps_per_s,
        transitions_per_s: received / wall,
        updates_per_s: updates / wall,
        mean_policy_lag: num(&s, &sp, &["mean_policy_lag"])?,
        learner_cpu: num(&s, &sp, &["cpu_s"])? / wall,
        actors_cpu: totals.cpu,
        replay_ratio_kept,
        broadcast,
        layout,
        memory: memory_of(&s).zip(totals.memory).map(|(learner, actor)| MemoryRow { learner, actor }),
    })
}

/// Every `<mode>-<n>` directory of `dir`, ordered by actor count, then mode.
pub fn read_sweep(dir: &Path) -> Result<Vec<Row>, ReportError> {
    let entries = std::fs::read_dir(dir).map_err(ReportError::io(dir))?;
    let mut found = Vec::new();
    for e in entries {
        let e = e.map_err(ReportError::io(dir))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let Some((mode, n)) = name.rsplit_once('-') else { continue };
        let (Some(m), Ok(n)) = (MODES.iter().position(|&x| x == mode), n.parse::<u32>()) else { continue };
        if e.path().is_dir() {
            found.push((n, m, e.path()));
        }
    }
    if found.is_empty() {
        return Err(ReportError::Empty {
            path: dir.to_owned(),
            expected: "<mode>-<actors> run directories (local-1, collect-1, train-1, ...)",
        });
    }
    found.sort();
    found.iter().map(|(n, m, p)| read_row(p, MODES[*m], *n)).collect()
}

fn peak_collect(rows: &[Row]) -> f64 {
    rows.iter().filter(|r| r.mode == "collect").map(|r| r.env_steps_per_s).fold(0.0, f64::max)
}

/// `scaling.csv`: the exact columns of [`SCALING_HEADER`].
pub fn scaling_csv(rows: &[Row]) -> String {
    let mut s = format!("{SCALING_HEADER}\n");
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{:.1},{:.1},{:.1},{:.2},{:.3},{:.3}",
            r.mode,
            r.actors,
            r.env_steps_per_s,
            r.transitions_per_s,
            r.updates_per_s,
            r.mean_policy_lag,
            r.learner_cpu,
            r.actors_cpu
        );
    }
    s
}

/// `broadcast.csv`: weight-broadcast latency of the train runs.
pub fn broadcast_csv(rows: &[Row]) -> String {
    let mut s = format!("{BROADCAST_HEADER}\n");
    for r in rows {
        if let Some(b) = r.broadcast {
            let _ = writeln!(
                s,
                "{},{},{},{},{:.1},{:.1},{:.1}",
                r.actors, r.layout, b.published, b.loads, b.p50_us, b.p99_us, b.max_us
            );
        }
    }
    s
}

/// `memory.csv`: each point's resident memory (points whose reports say).
pub fn memory_csv(rows: &[Row]) -> String {
    let mut s = format!("{MEMORY_HEADER}\n");
    for r in rows {
        if let Some(m) = r.memory {
            let [a, b, c] = m.learner;
            let [d, e, f] = m.actor;
            let _ = writeln!(s, "{},{},{a:.1},{b:.1},{c:.1},{d:.1},{e:.1},{f:.1}", r.mode, r.actors);
        }
    }
    s
}

/// `scaling.md`: the table a person reads, with the ratios the benchmarks ask about.
pub fn scaling_md(rows: &[Row]) -> String {
    let layout = rows.iter().find(|r| r.mode != "local").or(rows.first()).map_or("?", |r| r.layout.as_str());
    let mut s = format!(
        "Network {layout}. Rates per second; CPU in cores. \"collect/local\": collect env steps/s over local at the \
         same actor count; \"of peak\": collect over its best actor count; \"ratio kept\": updates per transition \
         over the replay ratio asked for.\n\n\
         | mode | actors | env steps/s | transitions/s | updates/s | policy lag | learner CPU | actors CPU | \
         collect/local | of peak | ratio kept |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
    );
    let peak = peak_collect(rows);
    for r in rows {
        let local = rows.iter().find(|x| x.mode == "local" && x.actors == r.actors).map(|x| x.env_steps_per_s);
        let (vs_local, of_peak) = if r.mode == "collect" {
            (
                local.map_or("–".into(), |l| format!("{:.2}", r.env_steps_per_s / l.max(1e-9))),
                format!("{:.2}", r.env_steps_per_s / peak.max(1e-9)),
            )
        } else {
            ("–".into(), "–".into())
        };
        let kept = r.replay_ratio_kept.map_or("–".into(), |k| format!("{k:.3}"));
        let _ = writeln!(
            s,
            "| {} | {} | {:.0} | {:.0} | {:.0} | {:.1} | {:.2} | {:.2} | {} | {} | {} |",
            r.mode,
            r.actors,
            r.env_steps_per_s,
            r.transitions_per_s,
            r.updates_per_s,
            r.mean_policy_lag,
            r.learner_cpu,
            r.actors_cpu,
            vs_local,
            of_peak,
            kept
        );
    }
    if rows.iter().any(|r| r.memory.is_some()) {
        s.push_str(
            "\nMemory (MB): peak resident set, and private (heap: the replay buffer) and shared (iceoryx2 \
             segments touched) resident memory at the end; actors: the largest over them.\n\n\
             | mode | actors | learner peak | learner private | learner shared | actor peak | actor private | \
             actor shared |\n|---|---|---|---|---|---|---|---|\n",
        );
        for r in rows {
            if let Some(m) = r.memory {
                let learner = m.learner.map(|x| if r.mode == "local" { "–".to_string() } else { format!("{x:.1}") });
                let [a, b, c] = &learner;
                let [d, e, f] = m.actor;
                let _ = writeln!(s, "| {} | {} | {a} | {b} | {c} | {d:.1} | {e:.1} | {f:.1} |", r.mode, r.actors);
            }
        }
    }
    let train: Vec<&Row> = rows.iter().filter(|r| r.broadcast.is_some()).collect();
    if !train.is_empty() {
        s.push_str(
            "\nWeight broadcast (train mode): time from the learner's publish to an actor having loaded the \
             version; p50 is the mean of the actors' medians, p99 and max are the worst actor's.\n\n\
             | actors | versions published | loads | p50 µs | p99 µs | max µs |\n|---|---|---|---|---|---|\n",
        );
        for r in train {
            if let Some(b) = r.broadcast {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {:.0} | {:.0} | {:.0} |",
                    r.actors, b.published, b.loads, b.p50_us, b.p99_us, b.max_us
                );
            }
        }
    }
    s
}

/// Draws env steps/s against actor count, one line per mode (log scale: the modes
/// differ by orders of magnitude).
pub fn scaling_png(rows: &[Row], out: &Path, title: &str) -> Result<(), ReportError> {
    let draw_err = |e: String| ReportError::Draw { path: out.to_owned(), problem: e };
    let _ = register_font("sans-serif", FontStyle::Normal, crate::plot::FONT);
    let root = BitMapBackend::new(out, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
    let max_n = rows.iter().map(|r| r.actors).max().unwrap_or(1).max(2) as f64;
    let ys = rows.iter().map(|r| r.env_steps_per_s).filter(|v| *v > 0.0);
    let (lo, hi) = ys.fold((f64::MAX, 1.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let lo = if lo == f64::MAX { 1.0 } else { lo / 2.0 };
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d((0.8f64..max_n * 1.25).log_scale(), (lo..hi * 2.0).log_scale())
        .map_err(|e| draw_err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("actor processes")
        .y_desc("env steps / s")
        .label_style(("sans-serif", 14))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .draw()
        .map_err(|e| draw_err(e.to_string()))?;
    let colours = [RGBColor(90, 90, 90), RGBColor(31, 119, 180), RGBColor(214, 39, 40)];
    for (mode, colour) in MODES.iter().zip(colours) {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.mode == *mode && r.env_steps_per_s > 0.0)
            .map(|r| (f64::from(r.actors), r.env_steps_per_s))
            .collect();
        if pts.is_empty() {
            continue;
        }
        chart
            .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
            .map_err(|e| draw_err(e.to_string()))?
            .label(*mode)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2)));
        chart
            .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, colour.filled())))
            .map_err(|e| draw_err(e.to_string()))?;
    }
    crate::plot::draw_legend(&mut chart, SeriesLabelPosition::MiddleRight).map_err(|e| draw_err(e.to_string()))?;
    root.present().map_err(|e| draw_err(e.to_string()))
}

/// Reads the sweep in `dir` and writes its four report files; returns the markdown.
pub fn write_report(dir: &Path) -> Result<String, ReportError> {
    let rows = read_sweep(dir)?;
    let write = |name: &str, text: &str| crate::plot::write_report_file(dir, name, text);
    write("scaling.csv", &scaling_csv(&rows))?;
    write("broadcast.csv", &broadcast_csv(&rows))?;
    write("memory.csv", &memory_csv(&rows))?;
    let md = scaling_md(&rows);
    write("scaling.md", &md)?;
    let title =
        format!("{}: env steps/s by actor count", dir.file_name().map(|n| n.to_string_lossy()).unwrap_or_default());
    scaling_png(&rows, &dir.join("scaling.png"), &title)?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(mode: &str, actors: u32, steps: f64) -> Row {
        Row {
            mode: mode.into(),
            actors,
            env_steps_per_s: steps,
            transitions_per_s: steps,
            updates_per_s: 0.0,
            mean_policy_lag: 0.0,
            learner_cpu: 0.5,
            actors_cpu: 1.5,
            replay_ratio_kept: None,
            broadcast: None,
            layout: "4-64-64-2".into(),
            memory: None,
        }
    }

    #[test]
    fn table_ratios_are_against_local_and_the_collect_peak() {
        let rows =
            vec![row("local", 1, 100.0), row("collect", 1, 90.0), row("local", 2, 200.0), row("collect", 2, 120.0)];
        let md = scaling_md(&rows);
        assert!(md.contains("| collect | 1 | 90 | 90 | 0 | 0.0 | 0.50 | 1.50 | 0.90 | 0.75 | – |"), "{md}");
        assert!(md.contains("| collect | 2 | 120 | 120 | 0 | 0.0 | 0.50 | 1.50 | 0.60 | 1.00 | – |"), "{md}");
        let csv = scaling_csv(&rows);
        assert_eq!(csv.lines().next(), Some(SCALING_HEADER));
        assert_eq!(csv.lines().nth(2), Some("collect,1,90.0,90.0,0.0,0.00,0.500,1.500"));
    }

    #[test]
    fn an_empty_directory_is_an_error_naming_it() {
        let dir = std::env::temp_dir().join(format!("zc-dqn-scaling-empty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = read_sweep(&dir).unwrap_err().to_string();
        assert!(e.contains("no <mode>-<actors> run directories"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
