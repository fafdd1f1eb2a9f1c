//! Conformance driver: replays action sequences from given states.
//!
//! ```text
//! cargo run --release -p shared --bin cartpole-replay < in.jsonl > out.jsonl
//! ```
//!
//! Each input line is `{"state":[x,x_dot,theta,theta_dot],"actions":[0,1,...]}` (other
//! fields are ignored). The environment is placed in that state with its step counter
//! at 0 and the actions are applied in order, stopping at termination or truncation.
//! Each output line is `{"states":[[..4 floats..],...],"rewards":[...],
//! "terminated":[...],"truncated":[...]}`, one entry per step taken, states in full
//! `f64` precision. A bad line stops the run with a message naming the line, exit 2.

use std::io::{BufRead, BufWriter, Write};
use std::process::ExitCode;

use serde::Serialize;
use serde_json::Value;
use shared::cartpole::CartPole;

#[derive(Serialize)]
struct Trajectory {
    states: Vec<[f64; 4]>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

fn parse_line(line: &str) -> Result<([f64; 4], Vec<u32>), String> {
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

fn replay(state: [f64; 4], actions: &[u32]) -> Trajectory {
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

fn run() -> Result<(), String> {
    let stdin = std::io::stdin();
    let mut out = BufWriter::new(std::io::stdout().lock());
    for (n, line) in stdin.lock().lines().enumerate() {
        let line = line.map_err(|e| format!("line {}: cannot read input: {e}", n + 1))?;
        if line.trim().is_empty() {
            continue;
        }
        let (state, actions) = parse_line(&line).map_err(|e| format!("line {}: {e}", n + 1))?;
        let traj = replay(state, &actions);
        serde_json::to_writer(&mut out, &traj).map_err(|e| format!("cannot write output: {e}"))?;
        out.write_all(b"\n").map_err(|e| format!("cannot write output: {e}"))?;
    }
    out.flush().map_err(|e| format!("cannot write output: {e}"))
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cartpole-replay: {e}");
            ExitCode::from(2)
        }
    }
}
