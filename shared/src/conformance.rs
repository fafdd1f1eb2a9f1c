//! The CartPole conformance reader behind the `cartpole-replay` binary: parses one
//! input line (`{"state":[4 numbers],"actions":[0/1,...]}`) and replays the actions
//! from that state. Input comes from outside (other implementations' fixtures), so
//! [`parse_line`] refuses anything malformed with a message, and [`replay`] takes any
//! state, non-finite ones included, without panicking (both are fuzzed with proptest).

use serde::Serialize;
use serde_json::Value;

use crate::cartpole::CartPole;

/// One replayed trajectory: an entry per step taken.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trajectory {
    /// State after each step, in full `f64` precision.
    pub states: Vec<[f64; 4]>,
    /// Reward of each step.
    pub rewards: Vec<f64>,
    /// Whether each step terminated the episode.
    pub terminated: Vec<bool>,
    /// Whether each step truncated it (500 steps).
    pub truncated: Vec<bool>,
}

/// Parses one input line into the start state and the actions.
pub fn parse_line(line: &str) -> Result<([f64; 4], Vec<u32>), String> {
    let v: Value = serde_json::from_str(line).map_err(|e| format!("invalid JSON: {e}"))?;
    let obj = v.as_object().ok_or("expected a JSON object with \"state\" and \"actions\"")?;
    let state = obj.get("state").ok_or("missing field \"state\" (4 numbers)")?;
    let state = state.as_array().ok_or("\"state\" must be an array of 4 numbers")?;
    if state.len() != 4 {
        return Err(format!("\"state\" has {} values, expected 4 (x, x_dot, theta, theta_dot)", state.len()));
    }
    let mut s = [0.0; 4];
    for (i, (dst, src)) in s.iter_mut().zip(state).enumerate() {
        *dst = src.as_f64().ok_or(format!("\"state\"[{i}] is {src}, expected a number"))?;
    }
    let actions = obj.get("actions").ok_or("missing field \"actions\" (array of 0/1)")?;
    let actions = actions.as_array().ok_or("\"actions\" must be an array of 0/1")?;
    let actions = actions
        .iter()
        .enumerate()
        .map(|(i, a)| match a.as_u64() {
            Some(x @ (0 | 1)) => Ok(x as u32),
            _ => Err(format!("\"actions\"[{i}] is {a}, expected 0 or 1")),
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((s, actions))
}

/// Replays `actions` from `state` (step counter at 0), stopping at termination or truncation.
pub fn replay(state: [f64; 4], actions: &[u32]) -> Trajectory {
    let mut env = CartPole::new();
    env.set_state(state);
    let mut t = Trajectory { states: vec![], rewards: vec![], terminated: vec![], truncated: vec![] };
    for &a in actions {
        // Actions were validated, and the loop stops at the episode's end, so step cannot fail.
        let Ok(step) = env.step(a) else { break };
        t.states.push(env.state());
        t.rewards.push(f64::from(step.reward));
        t.terminated.push(step.terminated);
        t.truncated.push(step.truncated);
        if step.terminated || step.truncated {
            break;
        }
    }
    t
}
