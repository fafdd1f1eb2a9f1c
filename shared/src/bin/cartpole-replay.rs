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

use shared::conformance::{parse_line, replay};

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
