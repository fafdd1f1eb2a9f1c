//! The `cartpole-replay` conformance command against Gymnasium's own trajectories
//! (`tests/fixtures/cartpole_gymnasium.jsonl`, made by `scripts/make_cartpole_fixture.py`
//! with Gymnasium 1.4.0), compared bit for bit.

mod common;

use std::process::Output;

use serde_json::Value;
use shared::cartpole::{THETA_THRESHOLD_RADIANS, X_THRESHOLD};

fn replay(input: &str) -> Output {
    common::run_with_input(env!("CARGO_BIN_EXE_cartpole-replay"), &[], input)
}

fn fixture() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/fixtures/cartpole_gymnasium.jsonl");
    std::fs::read_to_string(path).expect("fixture")
}

/// Bit for bit: every float64 state of every step, every reward and flag. The
/// closed-loop balancing cases are chaotic when replayed open loop, so a one-bit
/// difference anywhere (a start state parsed one ulp off, another operation order)
/// grows until a flag differs; nothing here has a tolerance.
#[test]
fn matches_gymnasium_trajectories_exactly() {
    let input = fixture();
    let out = replay(&input);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let got: Vec<Value> =
        String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let cases: Vec<Value> = input.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(got.len(), cases.len());
    let (mut steps, mut truncations, mut terminations, mut full, mut on_threshold) = (0, 0, 0, 0, 0);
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
                assert_eq!(a.to_bits(), b.to_bits(), "case {i} step {k} var {j}: {a:e} vs {b:e}");
            }
        }
        steps += gs.len();
        full += usize::from(gs.len() == 500);
        truncations += usize::from(e["truncated"].as_array().unwrap().last() == Some(&Value::Bool(true)));
        terminations += usize::from(e["terminated"].as_array().unwrap().last() == Some(&Value::Bool(true)));
        let s: Vec<f64> = case["state"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let near = |v: f64, t: f64| (v.abs() - t).abs() <= 1e-4;
        on_threshold += usize::from(near(s[0], X_THRESHOLD) || near(s[2], THETA_THRESHOLD_RADIANS));
    }
    // The fixture covers both ways an episode ends, long chaotic replays and the thresholds.
    assert!(full >= 50 && truncations >= 50, "{full} cases of 500 steps, {truncations} truncations");
    assert!(terminations >= 10, "{terminations} terminations");
    assert!(on_threshold >= 20, "{on_threshold} starts on or within 1e-4 of a threshold");
    assert!(steps > 25_000, "{steps} steps");
}

/// Start states as Python's `json.dumps` writes them are read to the exact double:
/// these decimals are ones a fast, inexact decimal parser rounds one ulp off (the
/// cause of the fixture mismatches before serde_json's `float_roundtrip`).
#[test]
fn start_states_are_parsed_to_the_exact_double() {
    for text in ["-0.014452660561518019", "0.030383216743364902", "-0.010640782228171775", "-0.048711088934819596"] {
        let line = format!("{{\"state\":[{text},0,0,0],\"actions\":[]}}");
        let (state, _) = shared::conformance::parse_line(&line).unwrap();
        assert_eq!(state[0].to_bits(), text.parse::<f64>().unwrap().to_bits(), "{text}");
    }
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
