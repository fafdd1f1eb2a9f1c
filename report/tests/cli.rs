//! The `report` binary: its commands, and a refusal of what it cannot report on.

use std::process::Command;

fn report(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_report")).args(args).output().expect("spawn report")
}

#[test]
fn report_lists_its_commands_and_refuses_an_empty_directory() {
    let help = String::from_utf8(report(&["--help"]).stdout).unwrap();
    for cmd in ["plot", "scaling", "study"] {
        assert!(help.contains(cmd), "{help}");
    }
    let dir = std::env::temp_dir().join(format!("zc-dqn-report-empty-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = report(&["study", "--dir", dir.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains(dir.to_str().unwrap()) && !err.contains("panicked"), "{err}");
    let out = report(&["plot", "--run", dir.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("metrics.csv"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
