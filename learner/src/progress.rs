//! Live progress on stderr: a bar on a terminal, a plain line every few seconds
//! otherwise (CI logs, pipes).

use std::collections::VecDeque;
use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Returns of the last 20 episodes (the running mean shown and summarised).
#[derive(Debug, Clone, Default)]
pub struct RecentReturns {
    window: VecDeque<f64>,
}

impl RecentReturns {
    const LEN: usize = 20;

    /// Adds an episode's return, dropping the oldest beyond 20.
    pub fn push(&mut self, ret: f64) {
        if self.window.len() == Self::LEN {
            self.window.pop_front();
        }
        self.window.push_back(ret);
    }

    /// Mean of the held returns; 0 before the first episode.
    pub fn mean(&self) -> f64 {
        if self.window.is_empty() {
            0.0
        } else {
            self.window.iter().sum::<f64>() / self.window.len() as f64
        }
    }
}

/// A snapshot of the run for display.
#[derive(Debug, Clone, Copy, Default)]
pub struct Status {
    /// Env steps so far.
    pub env_steps: u64,
    /// Episodes so far.
    pub episodes: u64,
    /// Mean return of the last 20 episodes.
    pub mean_return_20: f64,
    /// Learner updates so far.
    pub updates: u64,
    /// Current ε.
    pub epsilon: f64,
    /// Last greedy evaluation's mean, if any.
    pub last_eval: Option<f64>,
    /// Mean policy lag in updates (multi-process runs).
    pub policy_lag: Option<f64>,
}

/// Progress display; `total` is in env steps when known.
#[derive(Debug)]
pub struct Progress {
    bar: Option<ProgressBar>,
    start: Instant,
    last_line: Instant,
    every: Duration,
}

impl Progress {
    /// A bar if stderr is a terminal, else periodic lines.
    pub fn new(total_env_steps: Option<u64>) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = match total_env_steps {
                Some(n) => ProgressBar::new(n),
                None => ProgressBar::new_spinner(),
            };
            let template = "{elapsed_precise} [{bar:30}] {pos}/{len} steps {msg}";
            if let Ok(style) = ProgressStyle::with_template(template) {
                bar.set_style(style.progress_chars("=> "));
            }
            bar
        });
        let now = Instant::now();
        Self { bar, start: now, last_line: now, every: Duration::from_secs(5) }
    }

    fn message(&self, s: &Status) -> String {
        let secs = self.start.elapsed().as_secs_f64().max(1e-9);
        let eval = s.last_eval.map(|e| format!(" eval {e:.1}")).unwrap_or_default();
        let lag = s.policy_lag.map(|l| format!(" lag {l:.0}")).unwrap_or_default();
        let eps = if s.epsilon.is_nan() { String::new() } else { format!(" eps {:.3}", s.epsilon) };
        format!(
            "ep {} ret20 {:.1}{eps} upd {} ({:.0} steps/s, {:.0} upd/s){lag}{eval}",
            s.episodes,
            s.mean_return_20,
            s.updates,
            s.env_steps as f64 / secs,
            s.updates as f64 / secs
        )
    }

    /// Shows `s` (cheap: call it every episode).
    pub fn update(&mut self, s: &Status) {
        match &self.bar {
            Some(bar) => {
                bar.set_position(s.env_steps);
                bar.set_message(self.message(s));
            }
            None if self.last_line.elapsed() >= self.every => {
                self.last_line = Instant::now();
                eprintln!("[{:>6.1}s] steps {} {}", self.start.elapsed().as_secs_f64(), s.env_steps, self.message(s));
            }
            None => {}
        }
    }

    /// Clears the bar and prints a last line.
    pub fn finish(&mut self, s: &Status) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
        eprintln!("[{:>6.1}s] done: steps {} {}", self.start.elapsed().as_secs_f64(), s.env_steps, self.message(s));
    }
}

#[cfg(test)]
mod tests {
    use super::RecentReturns;

    #[test]
    fn recent_returns_keep_the_last_20() {
        let mut r = RecentReturns::default();
        assert_eq!(r.mean(), 0.0);
        for k in 1..=25 {
            r.push(f64::from(k));
        }
        // 6..=25 remain: mean 15.5.
        assert_eq!(r.mean(), 15.5);
    }
}
