//! The `launch` binary's command line: usage, and refusals before anything starts.

use std::process::Command;

fn launch(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_launch")).args(args).output().expect("spawn launch")
}

#[test]
fn launch_explains_itself_and_refuses_bad_command_lines_with_exit_2() {
    let help = launch(&["--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(help.status.success() && text.contains("launch train") && text.contains("launch actors"), "{text}");
    for (args, says) in [
        (&["train", "--actors", "0"][..], "launch: invalid value '0' for --actors"),
        (&["train", "--resume", "/nonexistent-zc-dqn-run"][..], "no checkpoint.bin"),
        (&["actors", "--actors", "2"][..], "--connect tcp/HOST:PORT is required"),
        (&["fly"][..], "expected a command"),
    ] {
        let out = launch(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}
