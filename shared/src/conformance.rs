//! The conformance reader behind the `env-replay` and `cartpole-replay` binaries:
//! parses one input line (`{"state":[numbers],"actions":[...]}` with the env's
//! internal `f64` state) and replays the actions from that state. Input comes from
//! outside (other implementations' fixtures), so [`parse_env_line`] refuses anything
//! malformed with a message, and [`replay_env`] takes any state, non-finite ones
//! included, without panicking or hanging (both are fuzzed with proptest).

use serde::Serialize;
use serde_json::Value;

use crate::envs::EnvId;

/// One replayed trajectory: an entry per step taken.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trajectory {
    /// Internal state after each step, in full `f64` precision.
    pub states: Vec<Vec<f64>>,
    /// Reward of each step.
    pub rewards: Vec<f64>,
    /// Whether each step terminated the episode.
    pub terminated: Vec<bool>,
    /// Whether each step truncated it (the time limit).
    pub truncated: Vec<bool>,
}

/// Why an input line of the conformance command cannot be replayed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LineError {
    /// Not JSON at all.
    #[error("invalid JSON: {0}")]
    Json(String),
    /// JSON, but not an object.
    #[error("expected a JSON object with \"state\" and \"actions\"")]
    NotAnObject,
    /// No `"state"`, or no `"actions"`.
    #[error("missing field \"{field}\" ({expected})")]
    Missing {
        /// `state` or `actions`.
        field: &'static str,
        /// What it should hold.
        expected: String,
    },
    /// `"state"` or `"actions"` is not an array.
    #[error("\"{field}\" must be an array of {expected}")]
    NotAnArray {
        /// `state` or `actions`.
        field: &'static str,
        /// What it should hold.
        expected: String,
    },
    /// `"state"` has the wrong number of values.
    #[error("\"state\" has {got} values, expected {n} ({names}) for {env}")]
    StateSize {
        /// Values given.
        got: usize,
        /// Values expected.
        n: usize,
        /// The state's variables.
        names: String,
        /// The env.
        env: String,
    },
    /// An entry of `"state"` or `"actions"` is not what it should be.
    #[error("\"{field}\"[{index}] is {value}, expected {expected}")]
    Entry {
        /// `state` or `actions`.
        field: &'static str,
        /// Its index.
        index: usize,
        /// What it is, as JSON.
        value: String,
        /// What it should be.
        expected: String,
    },
}

/// Why the conformance command stopped.
#[derive(Debug, thiserror::Error)]
pub enum ConformanceError {
    /// An input line could not be read.
    #[error("line {line}: cannot read input: {error}")]
    Read {
        /// 1-based.
        line: usize,
        /// Why.
        error: std::io::Error,
    },
    /// An input line cannot be replayed.
    #[error("line {line}: {error}")]
    Line {
        /// 1-based.
        line: usize,
        /// Why.
        error: LineError,
    },
    /// The output could not be written.
    #[error("cannot write output: {0}")]
    Write(std::io::Error),
}

/// Parses one input line of `env` into the start state and the actions.
pub fn parse_env_line(env: EnvId, line: &str) -> Result<(Vec<f64>, Vec<u32>), LineError> {
    let spec = env.spec();
    let (n, names) = (env.state_names().len(), env.state_names().join(", "));
    let v: Value = serde_json::from_str(line).map_err(|e| LineError::Json(e.to_string()))?;
    let obj = v.as_object().ok_or(LineError::NotAnObject)?;
    let numbers = format!("{n} numbers ({names})");
    let state = obj
        .get("state")
        .ok_or_else(|| LineError::Missing { field: "state", expected: format!("{n} numbers: {names}") })?;
    let state = state.as_array().ok_or(LineError::NotAnArray { field: "state", expected: numbers })?;
    if state.len() != n {
        return Err(LineError::StateSize { got: state.len(), n, names, env: spec.name.to_string() });
    }
    let entry = |field, index, value: &Value, expected: String| LineError::Entry {
        field,
        index,
        value: value.to_string(),
        expected,
    };
    let s = state
        .iter()
        .enumerate()
        .map(|(i, v)| v.as_f64().ok_or_else(|| entry("state", i, v, "a number".into())))
        .collect::<Result<Vec<_>, _>>()?;
    let last = spec.num_actions - 1;
    let choices = (0..last).map(|a| a.to_string()).collect::<Vec<_>>().join(", ") + &format!(" or {last}");
    let actions = obj
        .get("actions")
        .ok_or_else(|| LineError::Missing { field: "actions", expected: format!("array of {choices}") })?;
    let actions =
        actions.as_array().ok_or_else(|| LineError::NotAnArray { field: "actions", expected: choices.clone() })?;
    let actions = actions
        .iter()
        .enumerate()
        .map(|(i, a)| match a.as_u64() {
            Some(x) if x <= last as u64 => Ok(x as u32),
            _ => Err(entry("actions", i, a, format!("{choices} ({} has {} actions)", spec.name, last + 1))),
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((s, actions))
}

/// Replays `actions` from `state` (step counter at 0) in `env`, stopping at
/// termination or truncation.
///
/// # Panics
/// If `state` does not have the env's `state_dim` entries ([`parse_env_line`] checks it).
pub fn replay_env(env: EnvId, state: &[f64], actions: &[u32]) -> Trajectory {
    let mut e = env.make_port();
    e.set_state(state);
    let mut t = Trajectory { states: vec![], rewards: vec![], terminated: vec![], truncated: vec![] };
    for &a in actions {
        // Actions were validated, and the loop stops at the episode's end, so step cannot fail.
        let Ok(step) = e.step(a) else { break };
        t.states.push(e.state().to_vec());
        t.rewards.push(f64::from(step.reward));
        t.terminated.push(step.terminated);
        t.truncated.push(step.truncated);
        if step.terminated || step.truncated {
            break;
        }
    }
    t
}

/// [`parse_env_line`] for CartPole-v1 (the `cartpole-replay` command).
pub fn parse_line(line: &str) -> Result<([f64; 4], Vec<u32>), LineError> {
    let (s, actions) = parse_env_line(EnvId::CartPole, line)?;
    Ok((std::array::from_fn(|i| s[i]), actions))
}

/// [`replay_env`] for CartPole-v1.
pub fn replay(state: [f64; 4], actions: &[u32]) -> Trajectory {
    replay_env(EnvId::CartPole, &state, actions)
}

/// The conformance command: reads lines of `env` from `input`, writes one trajectory
/// line per input line to `out`. A bad line stops it with a message naming the line.
pub fn run(env: EnvId, input: impl std::io::BufRead, out: impl std::io::Write) -> Result<(), ConformanceError> {
    let mut out = std::io::BufWriter::new(out);
    for (n, line) in input.lines().enumerate() {
        let line = line.map_err(|error| ConformanceError::Read { line: n + 1, error })?;
        if line.trim().is_empty() {
            continue;
        }
        let (state, actions) =
            parse_env_line(env, &line).map_err(|error| ConformanceError::Line { line: n + 1, error })?;
        let traj = replay_env(env, &state, &actions);
        serde_json::to_writer(&mut out, &traj).map_err(|e| ConformanceError::Write(e.into()))?;
        std::io::Write::write_all(&mut out, b"\n").map_err(ConformanceError::Write)?;
    }
    std::io::Write::flush(&mut out).map_err(ConformanceError::Write)
}
