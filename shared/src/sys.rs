//! Process-level measurements every role reports: a clock all processes of a host
//! share, the CPU time this process used, and a bounded latency record.

/// `CLOCK_MONOTONIC` in nanoseconds: one clock for every process of the machine, so a
/// time stamp written by one process can be subtracted from another's reading.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(rc, 0);
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sends signal `sig` (as `libc::SIGTERM`) to process `pid`: how a supervisor asks a
/// child to stop cleanly (std's `Child::kill` only sends SIGKILL).
pub fn send_signal(pid: u32, sig: i32) -> std::io::Result<()> {
    let pid = i32::try_from(pid).map_err(|_| std::io::Error::from(std::io::ErrorKind::InvalidInput))?;
    // SAFETY: kill(2) takes plain integers and touches no memory of this process.
    let rc = unsafe { libc::kill(pid, sig) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// CPU seconds (user + system) this process used so far, over all its threads.
pub fn process_cpu_seconds() -> f64 {
    // SAFETY: an all-zero rusage is a valid value for the kernel to overwrite.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `ru` is valid and writable; RUSAGE_SELF is always a valid target.
    let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    debug_assert_eq!(rc, 0);
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(ru.ru_utime) + secs(ru.ru_stime)
}

/// This process's memory, from `/proc/self/status`, in bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Memory {
    /// Peak resident set (`VmHWM`).
    pub peak_rss: u64,
    /// Resident private memory now (`RssAnon`: heap, stacks; the replay buffer).
    pub rss_anon: u64,
    /// Resident shared memory now (`RssShmem`: the iceoryx2 segments this process touched).
    pub rss_shmem: u64,
}

/// This process's [`Memory`], or `None` where the kernel does not say (not Linux).
pub fn memory() -> Option<Memory> {
    parse_status(&std::fs::read_to_string("/proc/self/status").ok()?)
}

fn parse_status(text: &str) -> Option<Memory> {
    let kb = |key: &str| -> Option<u64> {
        let line = text.lines().find(|l| l.starts_with(key))?;
        line[key.len()..].trim().trim_end_matches("kB").trim().parse::<u64>().ok().map(|k| k * 1024)
    };
    Some(Memory { peak_rss: kb("VmHWM:")?, rss_anon: kb("RssAnon:")?, rss_shmem: kb("RssShmem:")? })
}

/// Seconds this thread spent runnable but waiting for a CPU (the scheduler's run-queue
/// delay, from `/proc/thread-self/schedstat`), or `None` where the kernel does not say.
pub fn run_queue_wait_seconds() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = text.split_whitespace().nth(1)?.parse().ok()?;
    Some(ns as f64 * 1e-9)
}

/// Latency samples in nanoseconds, kept exactly up to a cap and then as a uniform
/// reservoir (Algorithm R), so percentiles stay unbiased in runs of any length while
/// memory stays bounded.
#[derive(Debug, Clone)]
pub struct Latencies {
    samples: Vec<u64>,
    seen: u64,
    cap: usize,
    rng: u64,
}

impl Default for Latencies {
    fn default() -> Self {
        Self::with_capacity(100_000)
    }
}

/// Percentiles of a [`Latencies`] record, in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatencySummary {
    /// Samples recorded (including those the reservoir no longer holds).
    pub count: u64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Largest sample held.
    pub max_us: f64,
}

impl Latencies {
    /// Keeps at most `cap` samples (at least 1).
    pub fn with_capacity(cap: usize) -> Self {
        Self { samples: Vec::new(), seen: 0, cap: cap.max(1), rng: 0x853c_49e6_748f_ea9b }
    }

    /// Records one sample.
    pub fn record(&mut self, ns: u64) {
        self.seen += 1;
        if self.samples.len() < self.cap {
            self.samples.push(ns);
            return;
        }
        // SplitMix64 step: enough randomness for a reservoir, no dependency on a seed.
        self.rng = self.rng.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        let j = (z ^ (z >> 31)) % self.seen;
        if let Some(slot) = self.samples.get_mut(j as usize) {
            *slot = ns;
        }
    }

    /// Nearest-rank percentiles of the samples held (all zero when empty).
    pub fn summary(&self) -> LatencySummary {
        let mut s = self.samples.clone();
        s.sort_unstable();
        let rank = |p: f64| {
            let i = ((p * s.len() as f64).ceil() as usize).clamp(1, s.len().max(1)) - 1;
            s.get(i).map_or(0.0, |&v| v as f64 / 1e3)
        };
        LatencySummary { count: self.seen, p50_us: rank(0.50), p99_us: rank(0.99), max_us: rank(1.0) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_advances_and_cpu_time_grows_with_work() {
        let (t0, c0) = (monotonic_ns(), process_cpu_seconds());
        let mut x = 0u64;
        while process_cpu_seconds() - c0 < 0.02 {
            x = x.wrapping_add(std::hint::black_box(x) ^ 7);
        }
        assert!(monotonic_ns() > t0);
        assert!(process_cpu_seconds() >= c0 + 0.02);
        let status = "Name:\tx\nVmHWM:\t  2048 kB\nRssAnon:\t    1024 kB\nRssFile:\t 5 kB\nRssShmem:\t       4 kB\n";
        assert_eq!(parse_status(status), Some(Memory { peak_rss: 2 << 20, rss_anon: 1 << 20, rss_shmem: 4096 }));
        assert_eq!(parse_status("VmHWM: 1 kB\n"), None);
        if std::path::Path::new("/proc/self/status").exists() {
            let m = memory().expect("Linux reports its memory");
            let big = vec![1u8; 64 << 20];
            let after = memory().unwrap();
            assert!(after.rss_anon >= m.rss_anon + (60 << 20) && after.peak_rss >= after.rss_anon, "{m:?} {after:?}");
            drop(std::hint::black_box(big));
        }
        if std::path::Path::new("/proc/thread-self/schedstat").exists() {
            assert!(run_queue_wait_seconds().is_some_and(|w| w >= 0.0));
        }
    }

    #[test]
    fn percentiles_are_nearest_rank() {
        let mut l = Latencies::default();
        assert_eq!(l.summary(), LatencySummary::default());
        for us in 1..=100u64 {
            l.record(us * 1000);
        }
        let s = l.summary();
        assert_eq!((s.count, s.p50_us, s.p99_us, s.max_us), (100, 50.0, 99.0, 100.0));
    }

    #[test]
    fn reservoir_stays_bounded_and_representative() {
        let mut l = Latencies::with_capacity(1000);
        for i in 0..100_000u64 {
            l.record(i);
        }
        let s = l.summary();
        assert_eq!(s.count, 100_000);
        assert_eq!(l.samples.len(), 1000);
        // A uniform reservoir of 0..100k has its median near 50k (±5k is > 6 sigma).
        assert!((s.p50_us * 1e3 - 50_000.0).abs() < 5_000.0, "median {}", s.p50_us);
    }
}
