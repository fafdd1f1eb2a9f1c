//! What the conformance tests share: running a replay binary on a fixture.

use std::io::Write;
use std::process::{Command, Output, Stdio};

/// Runs `bin args` with `input` on stdin, fed from a thread: a fixture is larger than
/// a pipe buffer, and the child writes its output while it is still being fed.
pub fn run_with_input(bin: &str, args: &[&str], input: &str) -> Output {
    let mut child = Command::new(bin)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("spawn {bin}: {e}"));
    let mut stdin = child.stdin.take().unwrap();
    let input = input.to_owned();
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let out = child.wait_with_output().unwrap();
    // The child may stop reading early (a bad line): a broken pipe is fine then.
    let _ = writer.join().unwrap();
    out
}
