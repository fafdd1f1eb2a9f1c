//! The actor binary's local mode.

use std::process::Command;

#[test]
fn local_mode_reports_throughput() {
    let out = Command::new(env!("CARGO_BIN_EXE_actor"))
        .args(["--local", "--env-steps", "3000", "--frames", "2"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["env_steps"], 3000);
    // The default network: a dueling head, as `learner train` uses.
    assert_eq!(v["layout"], "8-64-64-2 (dueling)");
    assert!(v["episodes"].as_u64().unwrap() > 10);
    assert!(v["env_steps_per_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn bad_flags_exit_2_with_the_flag_named() {
    let out = Command::new(env!("CARGO_BIN_EXE_actor")).args(["--local", "--hidden", "64,0"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--hidden"));
}
