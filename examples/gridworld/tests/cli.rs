//! The grid world's own binaries. Besides what they check, these tests make
//! `cargo test --workspace` build `gridworld-actor` and `gridworld-learner`
//! (cargo builds a package's binaries for its integration tests), which
//! `tests/tests/own_env.rs` runs as real processes.

use std::process::Command;

fn local_run(grid: Option<&str>) -> serde_json::Value {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_gridworld-actor"));
    cmd.args(["--local", "--env-steps", "2000"]);
    match grid {
        Some(g) => cmd.env("GRIDWORLD", g),
        None => cmd.env_remove("GRIDWORLD"),
    };
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn the_actor_binary_steps_grid_worlds_of_the_size_asked() {
    let default = local_run(None);
    assert_eq!(default["env"], "GridWorld-5x5-v0");
    assert_eq!(default["layout"], "25-64-64-4 (dueling)");
    assert_eq!(default["env_steps"], 2000);
    // A 5x5 grid's time limit is 40 steps: 2 000 steps hold at least 50 episodes.
    assert!(default["episodes"].as_u64().unwrap() >= 50, "{default}");

    let wide = local_run(Some("8x16"));
    assert_eq!(wide["env"], "GridWorld-8x16-v0");
    assert_eq!(wide["layout"], "128-64-64-4 (dueling)");
}

#[test]
fn a_bad_grid_is_refused_by_both_binaries_with_exit_2() {
    for (bin, args) in [
        (env!("CARGO_BIN_EXE_gridworld-actor"), ["--local", "--env-steps", "10"]),
        (env!("CARGO_BIN_EXE_gridworld-learner"), ["train", "--episodes", "1"]),
    ] {
        for grid in ["1x9", "5by5", "20x20"] {
            let out = Command::new(bin).args(args).env("GRIDWORLD", grid).output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{bin} GRIDWORLD={grid}: {err}");
            assert!(err.contains("GRIDWORLD") && err.contains("expected WxH"), "{err}");
            assert!(!err.contains("panicked"), "{err}");
        }
    }
}
