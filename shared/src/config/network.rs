//! [`NetworkConfig`]: the network's shape.

use clap::Args;
use serde::{Deserialize, Serialize};

use super::{invalid, ConfigError};
use crate::env::EnvSpec;
use crate::mlp::Layout;

/// Network shape.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct NetworkConfig {
    /// Hidden layer widths, comma-separated (ReLU). The original study: 200,200,200,200,200.
    #[arg(long, value_delimiter = ',', default_value = "64,64", value_name = "W,W,...")]
    pub hidden: Vec<usize>,
    /// Past observations stacked into one input (k; input width k × the env's
    /// observation size, 4·k on CartPole). The original: 4.
    #[arg(long, default_value_t = 1, value_name = "K")]
    pub frames: usize,
    /// Dueling head (Wang et al. 2016): Q = V + A − mean(A) from the last hidden layer;
    /// `--dueling=false` for a plain linear head (the original's).
    #[arg(long, action = clap::ArgAction::Set, num_args = 0..=1, require_equals = true,
          default_missing_value = "true", default_value_t = true, value_name = "BOOL")]
    #[serde(default)]
    pub dueling: bool,
}

impl NetworkConfig {
    /// The MLP layout for `env`: `obs_dim·frames → hidden… → num_actions`.
    pub fn layout(&self, env: &EnvSpec) -> Result<Layout, ConfigError> {
        let input = env.obs_dim.checked_mul(self.frames).ok_or_else(|| {
            invalid("--frames", self.frames, format!("K small enough that {}·K is a width", env.obs_dim))
        })?;
        Layout::new(input, &self.hidden, env.num_actions).and_then(|l| l.with_dueling(self.dueling)).map_err(
            |e| match e {
                crate::mlp::MlpError::TooLarge(_) if self.hidden.iter().all(|&w| w > 0) => {
                    invalid("--hidden", self.hidden_str(), "widths whose parameter count a computer can hold")
                }
                _ => invalid("--hidden", self.hidden_str(), "a comma-separated list of positive widths, e.g. 64,64"),
            },
        )
    }

    fn hidden_str(&self) -> String {
        self.hidden.iter().map(ToString::to_string).collect::<Vec<_>>().join(",")
    }
}
