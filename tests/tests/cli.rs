//! What every binary and script refuses or prints before it starts: duration flags
//! no `Duration` holds, sizes no memory holds, `--help` texts; the crates' layering.
//! The rules over every crate's source are `house_rules.rs`.

use std::path::{Path, PathBuf};
use std::process::Command;

use integration_tests::{bin, TempDir};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// The flags of `cmd`'s `--help` that take seconds (value name `S`).
fn seconds_flags(help: &str) -> Vec<String> {
    help.lines()
        .filter_map(|l| {
            let l = l.trim_start();
            let (flag, rest) = l.split_once(' ')?;
            (flag.starts_with("--") && rest.starts_with("<S>")).then(|| flag.to_string())
        })
        .collect()
}

fn help(name: &str, sub: &[&str]) -> String {
    let out = Command::new(bin(name)).args(sub).arg("--help").output().expect("spawn");
    assert!(out.status.success(), "{name} {sub:?} --help");
    String::from_utf8(out.stdout).unwrap()
}

/// Every duration flag of every binary (found from its `--help`: those taking `<S>`)
/// refuses 1e30, -1, nan and inf with exit 2 naming the flag, without a panic.
#[test]
fn every_duration_flag_refuses_what_no_duration_holds() {
    let dir = TempDir::new("durations");
    let out = dir.join("run");
    // Each binary, its subcommand, and the other flags that get a run as far as
    // checking durations (bounded so a check that lets a value through still ends).
    let mut cases: Vec<(&str, Vec<&str>, Vec<&str>)> = vec![
        ("learner", vec!["train"], vec!["--inline", "--quiet", "--env-steps", "10", "--out", &out]),
        ("actor", vec![], vec!["--run-id", "no-such-run-durations"]),
    ];
    let bridge_built = bin_exists("bridge");
    if bridge_built {
        cases.push(("bridge", vec![], vec!["--connect", "tcp/127.0.0.1:9", "--actors", "1", "--timeout=0.2"]));
    }
    let mut seen = Vec::new();
    for (name, sub, base) in &cases {
        let flags = seconds_flags(&help(name, sub));
        for flag in &flags {
            for bad in ["1e30", "-1", "nan", "inf"] {
                let mut args: Vec<String> = sub.iter().chain(base).map(|s| s.to_string()).collect();
                if *name == "actor" && flag == "--seconds" {
                    args = vec!["--local".into()];
                }
                if *name == "bridge" && flag == "--timeout" {
                    args = vec!["--listen".into(), "tcp/127.0.0.1:9".into(), "--run-id".into(), "x".into()];
                }
                args.push(format!("{flag}={bad}"));
                let o = Command::new(bin(name)).args(&args).output().expect("spawn");
                let err = String::from_utf8_lossy(&o.stderr);
                assert_eq!(o.status.code(), Some(2), "{name} {args:?}: {err}");
                assert!(err.contains(flag.as_str()), "{name} {args:?} should name {flag}: {err}");
                assert!(!err.contains("panicked"), "{err}");
            }
            seen.push(format!("{name} {flag}"));
        }
    }
    // The walk found the duration flags there are.
    for expected in [
        "learner --checkpoint-every",
        "learner --max-seconds",
        "actor --connect-timeout",
        "actor --learner-timeout",
        "actor --wait-for-learner",
        "actor --seconds",
    ] {
        assert!(seen.iter().any(|s| s == expected), "{expected} not walked: {seen:?}");
    }
    if bridge_built {
        assert!(seen.iter().any(|s| s == "bridge --timeout") && seen.iter().any(|s| s == "bridge --link-timeout"));
    }
}

fn bin_exists(name: &str) -> bool {
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(Path::parent).is_some_and(|d| d.join(name).exists())
}

/// Sizes that cannot fit are refused before anything is allocated, naming the flag,
/// the bytes needed and the memory available (they aborted in an allocation failure).
#[test]
fn sizes_that_cannot_fit_are_refused_naming_the_flag_and_the_bytes() {
    let dir = TempDir::new("sizes");
    let out = dir.join("run");
    for (flag, value, mode) in [
        ("--buffer", "1000000000000", "--inline"),
        ("--frames", "1000000", "--inline"),
        ("--hidden", "100000,100000", "--inline"),
        // The multi-process learner needs shared memory for the weights besides.
        ("--hidden", "100000,100000", "--actors=2"),
    ] {
        let o = Command::new(bin("learner"))
            .args(["train", mode, "--quiet", flag, value, "--env-steps", "10", "--out", &out])
            .output()
            .expect("spawn");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(err.contains(&format!("invalid value {value} for {flag}")), "{err}");
        assert!(err.contains("needs") && err.contains("bytes") && err.contains("available"), "{err}");
        assert!(!err.contains("panicked") && !err.contains("memory allocation"), "{err}");
    }
    let o = Command::new(bin("actor")).args(["--local", "--hidden", "100000,100000"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--hidden") && err.contains("available"), "{err}");
}

/// Every script's `--help` prints its usage and exits 0, and prints none of its own
/// code (some printed fixed line ranges of the file, which drifted into the code).
#[test]
fn every_script_help_prints_its_usage() {
    let mut scripts = Vec::new();
    for d in ["scripts", "scripts/peers"] {
        for e in std::fs::read_dir(workspace().join(d)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "sh") {
                scripts.push(p);
            }
        }
    }
    assert!(scripts.len() >= 11, "{scripts:?}");
    for script in scripts {
        let name = script.file_name().unwrap().to_string_lossy().into_owned();
        let o = Command::new("bash").arg(&script).arg("--help").output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{name} --help: exit {:?}: {}", o.status, String::from_utf8_lossy(&o.stderr));
        assert!(text.lines().count() >= 3, "{name}: {text}");
        assert!(text.contains(&name), "{name}'s usage should name it: {text}");
        let source = std::fs::read_to_string(&script).unwrap();
        let code: Vec<&str> = source.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).collect();
        for line in text.lines().map(str::trim).filter(|l| l.len() > 12) {
            assert!(!code.contains(&line), "{name} --help prints a line of its code: {line}");
        }
    }
}

/// Help texts say what the code does.
#[test]
fn help_texts_say_what_the_code_does() {
    let study = help("learner", &["study"]);
    assert!(study.contains("experiments.sh") && !study.contains("scale_actors"), "{study}");
    let train = help("learner", &["train"]);
    let send_batch = train.split("--send-batch").nth(1).unwrap_or_default();
    assert!(send_batch.contains("not at episode ends"), "a batch is not sent at episode ends: {train}");
}

/// `report plot|study|scaling` and their `learner` aliases are the same commands:
/// the same figure from the same run, the same refusal of a directory with nothing
/// to report on (exit 1, naming the directory, no panic).
#[test]
fn report_commands_and_their_learner_aliases_agree() {
    let dir = TempDir::new("report-alias");
    let run = dir.join("run");
    let out = integration_tests::run("learner", &["train", "--inline", "--quiet", "--episodes", "30", "--out", &run]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let png = Path::new(&run).join("learning_curve.png");
    let by_learner = std::fs::read(&png).unwrap();
    std::fs::remove_file(&png).unwrap();
    let out = integration_tests::run("report", &["plot", "--run", &run, "--window", "20"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), png.display().to_string());
    assert_eq!(std::fs::read(&png).unwrap(), by_learner, "report plot draws what learner train drew");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    for (name, sub) in [("report", "study"), ("learner", "study"), ("report", "scaling"), ("learner", "scaling")] {
        let out = integration_tests::run(name, &[sub, "--dir", &empty]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name} {sub}: {err}");
        assert!(err.contains(&empty) && !err.contains("panicked"), "{name} {sub}: {err}");
    }
}

/// The crates' layering: `shared` has no IPC runtime, the reports read only files
/// (nothing of the training loop or the transport), the launcher only starts binaries.
#[test]
fn shared_has_no_ipc_and_reports_and_launcher_reach_into_no_loop() {
    let root = workspace();
    let deps = |krate: &str| -> Vec<String> {
        let text = std::fs::read_to_string(root.join(krate).join("Cargo.toml")).unwrap();
        let section = text.split("[dependencies]").nth(1).unwrap_or("");
        let section = section.split("\n[").next().unwrap_or("");
        section
            .lines()
            .filter_map(|l| l.split(['.', ' ', '=']).next())
            .filter(|n| !n.is_empty())
            .map(String::from)
            .collect()
    };
    let shared = deps("shared");
    assert!(shared.contains(&"nalgebra".to_string()), "{shared:?}");
    assert!(!shared.iter().any(|d| d.starts_with("iceoryx2") || d == "signal-hook"), "{shared:?}");
    for krate in ["report", "launcher"] {
        let d = deps(krate);
        assert!(d.contains(&"shared".to_string()), "{krate}: {d:?}");
        for loop_crate in ["learner", "actor", "link", "bridge", "iceoryx2"] {
            assert!(!d.contains(&loop_crate.to_string()), "{krate} depends on {loop_crate}: {d:?}");
        }
    }
}

/// `cargo test --workspace` builds a package's binaries (not just their unit-test
/// harnesses) only for that package's integration tests, and the end-to-end tests
/// here run those binaries: every member with a binary must carry a test of its own,
/// or a fresh clone's test run finds the binary missing.
#[test]
fn every_member_with_a_binary_has_an_integration_test() {
    let root = workspace();
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    let members = manifest.lines().find(|l| l.starts_with("members")).expect("members line");
    let members: Vec<&str> = members.split('"').skip(1).step_by(2).collect();
    assert!(members.contains(&"examples/gridworld"), "{members:?}");
    for member in members {
        let dir = root.join(member);
        let has_bin = dir.join("src/main.rs").exists() || dir.join("src/bin").is_dir();
        if !has_bin || member == "tests" {
            continue;
        }
        let tests = std::fs::read_dir(dir.join("tests"))
            .map(|d| d.filter_map(Result::ok).filter(|e| e.path().extension().is_some_and(|x| x == "rs")).count());
        assert!(tests.unwrap_or(0) > 0, "{member} has binaries but no tests/*.rs: cargo test would not build them");
    }
}
