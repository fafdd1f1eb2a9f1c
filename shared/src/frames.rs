//! Frame stacking: the observation is the last `k` observations of the env concatenated,
//! oldest first, as Gym's `FrameStack` did for the original study. At reset the
//! stack is filled with the initial state repeated `k` times.

/// A ring of the last `k` observations, read out oldest first.
#[derive(Debug, Clone)]
pub struct FrameStack {
    k: usize,
    /// Floats in one observation.
    d: usize,
    /// `k` observations laid out oldest first; `push` shifts by one.
    buf: Vec<f32>,
}

impl FrameStack {
    /// A stack of `k ≥ 1` observations of `d` floats, all zero until [`FrameStack::reset`].
    ///
    /// # Panics
    /// If `k == 0` (configs are validated before this is reached).
    pub fn new(k: usize, d: usize) -> Self {
        assert!(k >= 1, "frame stack needs k >= 1");
        Self { k, d, buf: vec![0.0; k * d] }
    }

    /// Number of stacked states.
    pub fn k(&self) -> usize {
        self.k
    }

    /// Length of the stacked observation, `k · d`.
    pub fn dim(&self) -> usize {
        self.buf.len()
    }

    /// Fills every slot with the first `d` floats of `obs` (start of an episode).
    pub fn reset(&mut self, obs: &[f32]) {
        let obs = &obs[..self.d];
        for chunk in self.buf.chunks_exact_mut(self.d) {
            chunk.copy_from_slice(obs);
        }
    }

    /// Drops the oldest observation and appends the first `d` floats of `obs` as the newest.
    pub fn push(&mut self, obs: &[f32]) {
        let d = self.d;
        self.buf.copy_within(d.., 0);
        let n = self.buf.len();
        self.buf[n - d..].copy_from_slice(&obs[..d]);
    }

    /// The stacked observation, oldest state first.
    pub fn as_slice(&self) -> &[f32] {
        &self.buf
    }
}

/// A debug record of frame stacks, one line per transition: which process, episode
/// and step, and the stacked observation as the bits of its floats. The actor writes
/// the stack its policy acted on, the learner the stack it rebuilt and stored; the
/// lines compare equal exactly when the stacks are equal bit for bit.
#[derive(Debug)]
pub struct StackRecord {
    out: std::io::LineWriter<std::fs::File>,
}

impl StackRecord {
    /// Appends to `path` (created if missing). Each line is written through at once, so
    /// a killed process leaves every line it wrote.
    pub fn append(path: &std::path::Path) -> std::io::Result<Self> {
        let file = std::fs::OpenOptions::new().create(true).append(true).open(path)?;
        Ok(Self { out: std::io::LineWriter::new(file) })
    }

    /// Writes `incarnation,episode,step,bits bits …` for stack `obs`.
    pub fn write(&mut self, incarnation: u64, episode: u64, step: u32, obs: &[f32]) -> std::io::Result<()> {
        use std::io::Write;
        write!(self.out, "{incarnation:016x},{episode},{step},")?;
        for (i, v) in obs.iter().enumerate() {
            write!(self.out, "{}{:08x}", if i == 0 { "" } else { " " }, v.to_bits())?;
        }
        writeln!(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reset_repeats_and_push_shifts() {
        let mut fs = FrameStack::new(3, 4);
        fs.reset(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(fs.as_slice(), &[1., 2., 3., 4., 1., 2., 3., 4., 1., 2., 3., 4.]);
        fs.push(&[5.0, 6.0, 7.0, 8.0]);
        assert_eq!(fs.as_slice(), &[1., 2., 3., 4., 1., 2., 3., 4., 5., 6., 7., 8.]);
        fs.push(&[9.0, 9.0, 9.0, 9.0]);
        assert_eq!(fs.as_slice(), &[1., 2., 3., 4., 5., 6., 7., 8., 9., 9., 9., 9.]);
        assert_eq!(fs.dim(), 12);
    }

    #[test]
    fn only_the_first_d_floats_of_an_observation_are_stacked() {
        let mut fs = FrameStack::new(2, 2);
        fs.reset(&[1.0, 2.0, 9.0]);
        fs.push(&[3.0, 4.0, 9.0]);
        assert_eq!(fs.as_slice(), &[1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn single_frame_is_the_state() {
        let mut fs = FrameStack::new(1, 4);
        fs.reset(&[1.0, 2.0, 3.0, 4.0]);
        fs.push(&[5.0, 6.0, 7.0, 8.0]);
        assert_eq!(fs.as_slice(), &[5.0, 6.0, 7.0, 8.0]);
    }
}
