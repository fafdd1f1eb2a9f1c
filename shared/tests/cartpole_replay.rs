//! The `cartpole-replay` conformance command against Gymnasium's own trajectories
//! (`tests/fixtures/cartpole_gymnasium.jsonl`, made by `scripts/make_cartpole_fixture.py`).

use std::io::Write;
use std::process::{Command, Output, Stdio};

use serde_json::Value;

fn replay(input: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_cartpole-replay"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn cartpole-replay");
    // Feed stdin from a thread: the fixture is larger than a pipe buffer, and the
    // child writes its output while we are still writing its input.
    let mut stdin = child.stdin.take().unwrap();
    let input = input.to_owned();
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let out = child.wait_with_output().unwrap();
    // The child may stop reading early (a bad line): a broken pipe is fine then.
    let _ = writer.join().unwrap();
    out
}

fn fixture() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/fixtures/cartpole_gymnasium.jsonl");
    std::fs::read_to_string(path).expect("fixture")
}

#[test]
fn matches_gymnasium_trajectories() {
    let input = fixture();
    let out = replay(&input);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let got: Vec<Value> =
        String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let cases: Vec<Value> = input.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(got.len(), cases.len());
    let (mut steps, mut truncations, mut terminations) = (0, 0, 0);
    for (i, (g, case)) in got.iter().zip(&cases).enumerate() {
        let e = &case["expected"];
        for key in ["rewards", "terminated", "truncated"] {
            assert_eq!(g[key], e[key], "case {i}: {key}");
        }
        let (gs, es) = (g["states"].as_array().unwrap(), e["states"].as_array().unwrap());
        assert_eq!(gs.len(), es.len(), "case {i}: number of steps");
        for (k, (a, b)) in gs.iter().zip(es).enumerate() {
            for j in 0..4 {
                let (a, b) = (a[j].as_f64().unwrap(), b[j].as_f64().unwrap());
                // NumPy's and Rust's sin/cos may differ in the last bit; nothing else may.
                assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "case {i} step {k} var {j}: {a} vs {b}");
            }
        }
        steps += gs.len();
        truncations += usize::from(e["truncated"].as_array().unwrap().last() == Some(&Value::Bool(true)));
        terminations += usize::from(e["terminated"].as_array().unwrap().last() == Some(&Value::Bool(true)));
    }
    // The fixture covers both ways an episode ends.
    assert!(truncations >= 1 && terminations >= 10, "{truncations} truncations, {terminations} terminations");
    assert!(steps > 2000, "{steps} steps");
}

#[test]
fn bad_lines_are_named_and_rejected() {
    let good = r#"{"state":[0,0,0,0],"actions":[1]}"#;
    for (bad, needle) in [
        ("{not json", "invalid JSON"),
        (r#"{"state":[0,0,0],"actions":[1]}"#, "expected 4"),
        (r#"{"state":[0,0,0,0],"actions":[0,2]}"#, "expected 0 or 1"),
        (r#"{"state":[0,0,0,0]}"#, "actions"),
        (r#"{"state":[0,"a",0,0],"actions":[]}"#, "expected a number"),
    ] {
        let out = replay(&format!("{good}\n{bad}\n"));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{bad}: should fail");
        assert!(err.contains("line 2") && err.contains(needle), "{bad}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        // The good first line was still answered.
        assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 1);
    }
}
