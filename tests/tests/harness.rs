//! The harness finds the workspace binaries and cleans its scratch space.

use integration_tests::{bin, run, TempDir};

#[test]
fn binaries_are_built_and_answer_help() {
    for name in ["learner", "actor", "cartpole-replay"] {
        assert!(bin(name).exists());
    }
    let out = run("learner", &["--help"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("train"));
}

#[test]
fn temp_dirs_are_unique_and_removed() {
    let a = TempDir::new("h");
    let b = TempDir::new("h");
    assert_ne!(a.path(), b.path());
    let p = a.path().to_owned();
    drop(a);
    assert!(!p.exists());
}
