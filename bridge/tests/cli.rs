//! The `bridge` binary's command line (built with the `remote` feature; this test
//! also makes `cargo test --features bridge/remote` build the binary that
//! `tests/tests/remote.rs` runs).

use std::process::Command;

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_bridge")).args(args).output().expect("run bridge")
}

#[test]
fn bad_flags_exit_2_naming_the_flag_without_a_panic() {
    let o = run(&["--listen", "10.0.0.1:7447", "--run-id", "r"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("invalid value '10.0.0.1:7447' for --listen: expected tcp/HOST:PORT"), "{err}");
    let o = run(&["--listen", "tcp/127.0.0.1:7447"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--listen needs --run-id"));
    let o = run(&["--listen", "tcp/127.0.0.1:7447", "--run-id", "no spaces"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("invalid value for --run-id"));
    let o = run(&["--connect", "tcp/127.0.0.1:7447", "--actors", "0"]);
    assert_eq!(o.status.code(), Some(2));
    let o = run(&["--connect", "tcp/127.0.0.1:7447", "--actors", "1", "--timeout", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("invalid value 0 for --timeout: seconds > 0"));
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(2));
    for o in [run(&["--listen", "x"]), run(&[])] {
        assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
    }
}

#[test]
fn no_learner_host_is_a_clear_error_after_the_timeout() {
    // Nothing listens on this port of the loopback.
    let o = run(&["--connect", "tcp/127.0.0.1:9", "--actors", "1", "--timeout", "1"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no learner host answered at tcp/127.0.0.1:9"), "{err}");
}
