//! Files of a run directory: `config.json`, `metrics.csv`, `evals.csv`, `summary.json`.
//!
//! Whole files are written atomically (temp file in the same directory, fsync,
//! rename), so a crash never leaves a half-written `summary.json`. The CSV logs are
//! appended and flushed at least every [`FLUSH_INTERVAL`] (and when dropped), so a
//! crash loses at most that much of the log, and early training, with thousands of
//! short episodes a second, does not pay a system call per row.

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::Serialize;

/// Writes `bytes` to `path` atomically: temp file, fsync, rename.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "path has no file name"))?;
    let tmp = dir.join(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Serialises `value` as pretty JSON into `path`, atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> io::Result<()> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(io::Error::other)?;
    bytes.push(b'\n');
    atomic_write(path, &bytes)
}

/// Longest a CSV row waits in memory before it is written out.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(200);

/// An append-only CSV log with a fixed header, flushed every [`FLUSH_INTERVAL`].
#[derive(Debug)]
pub struct CsvLog {
    path: PathBuf,
    out: BufWriter<File>,
    last_flush: Instant,
}

impl CsvLog {
    /// Creates (truncates) `path` and writes `header`.
    pub fn create(path: &Path, header: &str) -> io::Result<Self> {
        let mut out = BufWriter::new(File::create(path)?);
        writeln!(out, "{header}")?;
        out.flush()?;
        Ok(Self { path: path.to_owned(), out, last_flush: Instant::now() })
    }

    /// Appends one row (fields already formatted); flushes if the last flush is
    /// [`FLUSH_INTERVAL`] ago.
    pub fn row(&mut self, fields: &[&dyn std::fmt::Display]) -> io::Result<()> {
        for (i, f) in fields.iter().enumerate() {
            if i > 0 {
                self.out.write_all(b",")?;
            }
            write!(self.out, "{f}")?;
        }
        self.out.write_all(b"\n")?;
        if self.last_flush.elapsed() >= FLUSH_INTERVAL {
            self.flush()?;
        }
        Ok(())
    }

    /// Appends one row given as format arguments (`format_args!("{},{}", a, b)`), with
    /// no intermediate strings; flushes like [`CsvLog::row`].
    pub fn row_fmt(&mut self, args: std::fmt::Arguments<'_>) -> io::Result<()> {
        self.out.write_fmt(args)?;
        self.out.write_all(b"\n")?;
        if self.last_flush.elapsed() >= FLUSH_INTERVAL {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes out every row so far.
    pub fn flush(&mut self) -> io::Result<()> {
        self.last_flush = Instant::now();
        self.out.flush()
    }

    /// Where the log is.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Header of `metrics.csv`: one row per finished episode.
pub const METRICS_HEADER: &str = "wall_s,actor,episode,return,length,epsilon,policy_version,updates";
/// Header of `evals.csv`: one row per greedy evaluation.
pub const EVALS_HEADER: &str = "wall_s,env_steps,updates,mean_return,min_return,max_return";

/// The `evals.csv` log and what the evaluations so far add up to.
#[derive(Debug)]
pub struct EvalLog {
    log: CsvLog,
    solve_return: f64,
    /// Best mean so far.
    pub best: Option<f64>,
    /// Most recent mean.
    pub last: Option<f64>,
    /// (wall seconds, env steps, episodes) at the first mean reaching `solve_return`.
    pub solved: Option<(f64, u64, u64)>,
}

impl EvalLog {
    /// Creates `path` with its header.
    pub fn create(path: &Path, solve_return: f64) -> io::Result<Self> {
        Ok(Self { log: CsvLog::create(path, EVALS_HEADER)?, solve_return, best: None, last: None, solved: None })
    }

    /// Where the log is.
    pub fn path(&self) -> &Path {
        self.log.path()
    }

    /// Logs one greedy evaluation; returns true if it is the first that solves.
    pub fn record(
        &mut self,
        wall: f64,
        env_steps: u64,
        updates: u64,
        episodes: u64,
        returns: &[f32],
    ) -> io::Result<bool> {
        let mean = returns.iter().map(|&r| f64::from(r)).sum::<f64>() / returns.len().max(1) as f64;
        let (lo, hi) = returns.iter().fold((f32::MAX, f32::MIN), |(a, b), &r| (a.min(r), b.max(r)));
        self.log.row(&[&format!("{wall:.3}"), &env_steps, &updates, &format!("{mean:.2}"), &lo, &hi])?;
        self.log.flush()?;
        self.best = Some(self.best.map_or(mean, |b| b.max(mean)));
        self.last = Some(mean);
        let first_solve = mean >= self.solve_return && self.solved.is_none();
        if first_solve {
            self.solved = Some((wall, env_steps, episodes));
        }
        Ok(first_solve)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = std::env::temp_dir().join(format!("zc-dqn-out-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let p = dir.join("summary.json");
        atomic_write(&p, b"one").unwrap();
        atomic_write(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 1);
        // A write into a missing directory fails and leaves the old file alone.
        assert!(atomic_write(&dir.join("missing/x.json"), b"z").is_err());
        fs::remove_dir_all(&dir).unwrap();
    }
}
