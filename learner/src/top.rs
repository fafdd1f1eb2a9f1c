//! `learner top`: a terminal view of a running multi-process run, drawn from the
//! status its learner publishes ([`link::RunStatus`], read from shared memory, never
//! from files). [`frame_text`] is one frame as plain text (`--once`); [`watch`] keeps
//! a full-screen view (ratatui) up to date until the run ends or `q` is pressed.

use std::time::{Duration, Instant};

use link::status::state;
use link::{ActorStatus, RunStatus};

/// A status older than this means the learner is gone or stuck.
const STALE: Duration = Duration::from_secs(3);

/// Why the view stopped.
#[derive(Debug, thiserror::Error)]
pub enum TopError {
    /// Reading the status failed.
    #[error(transparent)]
    Transport(#[from] link::TransportError),
    /// The terminal could not be driven.
    #[error("terminal: {0}")]
    Terminal(std::io::Error),
}

impl From<std::io::Error> for TopError {
    fn from(e: std::io::Error) -> Self {
        Self::Terminal(e)
    }
}

fn state_name(a: &ActorStatus) -> &'static str {
    match a.state {
        state::ALIVE => "alive",
        state::FINISHED => "finished",
        state::DEAD => "dead",
        _ => "-",
    }
}

/// `n` with thin groups of three digits (`12 345`).
fn grouped(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

/// Returns as a line of block characters (0 to 500 mapped to ▁ … █), the newest last.
pub fn sparkline(returns: &[f32], width: usize) -> String {
    const BLOCKS: [char; 8] = ['▁', '▂', '▃', '▄', '▅', '▆', '▇', '█'];
    let start = returns.len().saturating_sub(width);
    returns[start..].iter().map(|&r| BLOCKS[((r.clamp(0.0, 500.0) / 500.0) * 7.0).round() as usize]).collect()
}

/// The header lines: run, progress, rates, replay, returns.
fn header(run_id: &str, s: &RunStatus) -> Vec<String> {
    let fill = s.replay_len as f64 / s.replay_capacity.max(1) as f64 * 100.0;
    vec![
        format!(
            "run {run_id}   {:.1} s{}",
            s.wall_s,
            if s.finished == 1 { "   (finished)" } else { "" }
        ),
        format!(
            "learner: {} env steps ({:.0}/s)   {} updates ({:.0}/s)   {} episodes",
            grouped(s.env_steps),
            s.env_steps_per_s,
            grouped(s.updates),
            s.updates_per_s,
            grouped(s.episodes)
        ),
        format!(
            "replay {} / {} ({fill:.0}%)   replay ratio kept {:.3} (asked {:.3})   policy lag {:.1}   mean return (20) {:.1}",
            grouped(s.replay_len),
            grouped(s.replay_capacity),
            s.ratio_kept,
            s.updates_per_step,
            s.policy_lag,
            s.mean_return_20
        ),
    ]
}

fn evals_line(s: &RunStatus) -> String {
    let evals: Vec<String> = s.eval_points().map(|(at, m)| format!("{}: {m:.1}", grouped(at))).collect();
    if evals.is_empty() {
        "evaluations (env steps: mean return): none yet".into()
    } else {
        format!("evaluations (env steps: mean return): {}", evals.join("   "))
    }
}

const ACTOR_HEADER: [&str; 7] = ["actor", "state", "env steps", "steps/s", "ε", "version", "restarts"];

/// One actor's cells (numbers without grouping: one whitespace-separated field each).
fn actor_row(i: usize, a: &ActorStatus) -> [String; 7] {
    [
        i.to_string(),
        state_name(a).into(),
        a.env_steps.to_string(),
        format!("{:.0}", a.steps_per_s),
        format!("{:.3}", a.epsilon),
        a.policy_version.to_string(),
        a.restarts.to_string(),
    ]
}

/// One frame as plain text: what `learner top --once` prints.
pub fn frame_text(run_id: &str, s: &RunStatus) -> String {
    let mut out = header(run_id, s).join("\n");
    out.push_str("\n\n");
    let rows: Vec<[String; 7]> = s.actors().iter().enumerate().map(|(i, a)| actor_row(i, a)).collect();
    let widths: Vec<usize> = (0..7)
        .map(|c| rows.iter().map(|r| r[c].chars().count()).chain([ACTOR_HEADER[c].chars().count()]).max().unwrap_or(0))
        .collect();
    let line = |cells: Vec<&str>| -> String {
        let parts: Vec<String> = cells.iter().zip(&widths).map(|(c, w)| format!("{c:>w$}")).collect();
        parts.join("  ")
    };
    out.push_str(&line(ACTOR_HEADER.to_vec()));
    out.push('\n');
    for r in &rows {
        out.push_str(&line(r.iter().map(String::as_str).collect()));
        out.push('\n');
    }
    let lag: Vec<String> = s.actors().iter().map(|a| s.updates.saturating_sub(a.policy_version).to_string()).collect();
    out.push_str(&format!("policy lag per actor (updates): {}\n\n", lag.join(", ")));
    out.push_str(&evals_line(s));
    out.push('\n');
    let returns = s.returns();
    out.push_str(&format!("returns, last {} episodes (0 to 500): {}\n", returns.len(), sparkline(returns, 120)));
    out
}

/// Keeps a full-screen view of the run up to date: `next` gives the newest status
/// (or `None` if nothing new came). Ends when the run finishes (the last frame stays
/// 2 s) or on `q`, Esc or Ctrl-C.
pub fn watch(
    run_id: &str,
    mut next: impl FnMut() -> Result<Option<RunStatus>, link::TransportError>,
) -> Result<(), TopError> {
    use ratatui::crossterm::event::{self, Event, KeyCode, KeyModifiers};
    let mut terminal = ratatui::init();
    let result = (|| -> Result<(), TopError> {
        let mut last: Option<(RunStatus, Instant)> = None;
        let mut finished_at: Option<Instant> = None;
        loop {
            if let Some(s) = next()? {
                if s.finished == 1 && finished_at.is_none() {
                    finished_at = Some(Instant::now());
                }
                last = Some((s, Instant::now()));
            }
            terminal.draw(|f| draw(f, run_id, last.as_ref()))?;
            if finished_at.is_some_and(|t| t.elapsed() >= Duration::from_secs(2)) {
                return Ok(());
            }
            if event::poll(Duration::from_millis(200))? {
                if let Event::Key(k) = event::read()? {
                    let ctrl_c = k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL);
                    if ctrl_c || matches!(k.code, KeyCode::Char('q') | KeyCode::Esc) {
                        return Ok(());
                    }
                }
            }
        }
    })();
    ratatui::restore();
    result
}

fn draw(f: &mut ratatui::Frame<'_>, run_id: &str, last: Option<&(RunStatus, Instant)>) {
    use ratatui::layout::{Constraint, Layout};
    use ratatui::style::{Color, Modifier, Style};
    use ratatui::text::Line;
    use ratatui::widgets::{Block, Paragraph, Row, Sparkline, Table};
    let Some((s, at)) = last else {
        f.render_widget(Paragraph::new(format!("run {run_id}: waiting for the learner's status… (q quits)")), f.area());
        return;
    };
    let actors = s.actors();
    let [head, table, evals, curve, foot] = Layout::vertical([
        Constraint::Length(5),
        Constraint::Length(actors.len() as u16 + 3),
        Constraint::Length(3),
        Constraint::Min(6),
        Constraint::Length(1),
    ])
    .areas(f.area());
    let lines: Vec<Line<'_>> = header(run_id, s).into_iter().map(Line::from).collect();
    f.render_widget(Paragraph::new(lines).block(Block::bordered().title(" learner ")), head);
    let widths = [3, 9, 12, 9, 6, 12, 8].map(Constraint::Length);
    let rows = actors.iter().enumerate().map(|(i, a)| {
        let style = match a.state {
            state::DEAD => Style::default().fg(Color::Red),
            state::FINISHED => Style::default().fg(Color::DarkGray),
            _ => Style::default(),
        };
        Row::new(actor_row(i, a)).style(style)
    });
    let t = Table::new(rows, widths)
        .header(Row::new(ACTOR_HEADER).style(Style::default().add_modifier(Modifier::BOLD)))
        .block(Block::bordered().title(" actors "));
    f.render_widget(t, table);
    f.render_widget(Paragraph::new(evals_line(s)).block(Block::bordered().title(" evaluations ")), evals);
    let data: Vec<u64> = s.returns().iter().map(|&r| r.max(0.0) as u64).collect();
    let spark = Sparkline::default()
        .block(Block::bordered().title(format!(" return per episode, last {} (0 to 500) ", data.len())))
        .data(&data)
        .max(500)
        .style(Style::default().fg(Color::Cyan));
    f.render_widget(spark, curve);
    let age = at.elapsed();
    let foot_text = if s.finished == 1 {
        "the run finished".to_string()
    } else if age >= STALE {
        format!("no status from the learner for {:.0} s   q quits", age.as_secs_f64())
    } else {
        "q quits".to_string()
    };
    f.render_widget(Paragraph::new(foot_text), foot);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_text_frame_shows_every_actor_and_the_run() {
        let mut s =
            RunStatus { env_steps: 12_345, updates: 12_000, actors: 2, returns: 3, evals: 1, ..Default::default() };
        s.recent_returns[..3].copy_from_slice(&[0.0, 250.0, 500.0]);
        (s.eval_steps[0], s.eval_means[0]) = (10_000, 480.5);
        s.actor[0] = ActorStatus {
            env_steps: 6000,
            restarts: 0,
            state: state::ALIVE,
            policy_version: 11_900,
            ..Default::default()
        };
        s.actor[1] = ActorStatus { env_steps: 6345, restarts: 1, state: state::DEAD, ..Default::default() };
        let text = frame_text("r1", &s);
        assert!(text.contains("12 345 env steps"), "{text}");
        assert!(text.contains("10 000: 480.5"), "{text}");
        assert!(text.contains("▁▅█"), "{text}");
        let rows: Vec<&str> = text.lines().filter(|l| l.trim_start().starts_with(['0', '1'])).collect();
        assert_eq!(rows.len(), 2, "{text}");
        assert!(rows[1].contains("dead") && rows[1].trim_end().ends_with('1'), "{text}");
        assert!(text.contains("policy lag per actor (updates): 100, 12000"), "{text}");
    }
}
