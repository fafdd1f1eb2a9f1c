//! A policy and a run's logs, checked against the real outside tools: a multi-process
//! run trained here is exported as safetensors and as ONNX, each played in Gymnasium's
//! own CartPole-v1 (numpy does the forward pass of the safetensors file, ONNX Runtime
//! runs the ONNX graph), and its TensorBoard event file is read back by the
//! `tensorboard` package's `EventAccumulator`.
//!
//! They need the interop Python environment: `ZCDQN_PYTHON` names its python
//! (`export ZCDQN_PYTHON=$(scripts/python_env.sh)`). Without it they say so and pass,
//! unless `ZCDQN_REQUIRE_PYTHON=1` (which `.ci/run` sets, after creating it).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::Duration;

use integration_tests::{bin, python, read_json, repo, unique_run_id, Proc, TempDir};
use learner::checkpoint::Checkpoint;
use shared::mlp::Workspace;

/// Runs `python args…`; returns its stdout (fails the test with its stderr otherwise).
fn py(python: &Path, args: &[&str]) -> String {
    let out = Command::new(python).args(args).output().expect("run python");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "python {args:?} failed: {err}");
    String::from_utf8(out.stdout).expect("utf-8")
}

/// One multi-process run (2 actors) trained until its greedy evaluation solves,
/// shared by the tests here.
struct Trained {
    _dir: TempDir,
    out: String,
    work: PathBuf,
}

fn trained() -> &'static Trained {
    static RUN: OnceLock<Trained> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = TempDir::new("interop");
        let out = dir.join("run");
        let run_id = unique_run_id("interop");
        let learner = Proc::spawn(
            "learner",
            &[
                "train",
                "--run-id",
                &run_id,
                "--actors",
                "2",
                "--out",
                &out,
                "--quiet",
                // Solved only at a perfect mean over 50 episodes: a policy that passes 20
                // episodes at 475 can still drop episodes on Gymnasium's 20 (one did: 413).
                "--until-solved",
                "--solve-return",
                "500",
                "--eval-episodes",
                "50",
                "--env-steps",
                "150000",
                "--eval-every",
                "2500",
                "--seed",
                "7",
                // Stacked frames and a dueling head: the export's and the player's stacking
                // and head are what is checked.
                "--frames",
                "3",
                "--dueling",
            ],
        );
        let actors: Vec<Proc> =
            (0..2).map(|i| Proc::spawn("actor", &["--run-id", &run_id, "--index", &i.to_string()])).collect();
        let (status, _) = learner.wait(Duration::from_secs(300));
        assert!(status.success(), "learner failed");
        for a in actors {
            assert!(a.wait(Duration::from_secs(10)).0.success(), "actor failed");
        }
        let summary = read_json(&Path::new(&out).join("summary.json"));
        assert!(summary["solved_at_env_steps"].as_u64().is_some(), "the run did not solve: {summary}");
        let work = dir.path().join("work");
        std::fs::create_dir_all(&work).unwrap();
        Trained { _dir: dir, out, work }
    })
}

/// Exports the run's policy to `name` with `learner export`.
fn export(t: &Trained, name: &str) -> PathBuf {
    export_from(&t.out, &t.work, name)
}

/// Exports the policy of the run in `out` to `work/name` with `learner export`.
fn export_from(out: &str, work: &Path, name: &str) -> PathBuf {
    let path = work.join(name);
    let ck = Path::new(out).join("checkpoint.bin");
    let out = Command::new(bin("learner"))
        .args(["export", "--checkpoint", ck.to_str().unwrap(), "--out", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let said: serde_json::Value = serde_json::from_slice(&out.stdout).expect("export prints JSON");
    assert_eq!(said["bytes"].as_u64(), Some(std::fs::metadata(&path).unwrap().len()));
    path
}

/// Plays 20 greedy episodes of `policy` in Gymnasium, recording 1 000 observations;
/// checks the mean return and that the tool's Q-values of those observations are ours.
fn plays_in_gymnasium(python: &Path, out: &str, policy: &Path, env_id: &str) -> f64 {
    let record = policy.with_extension("record.json");
    let script = repo().join("scripts/play_gymnasium.py");
    let said = py(
        python,
        &[
            script.to_str().unwrap(),
            policy.to_str().unwrap(),
            "--episodes",
            "20",
            "--seed",
            "1000",
            "--record",
            record.to_str().unwrap(),
        ],
    );
    let said: serde_json::Value = serde_json::from_str(said.trim()).expect("play_gymnasium.py prints JSON");
    eprintln!("{}: {said}", policy.display());
    assert_eq!(said["episodes"], 20);
    assert_eq!(said["env_id"], env_id);
    let mean = said["mean_return"].as_f64().unwrap();
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&record).unwrap()).unwrap();
    let rows = |k: &str| -> Vec<Vec<f32>> {
        rec[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect())
            .collect()
    };
    let (obs, theirs) = (rows("obs"), rows("q"));
    assert_eq!(obs.len(), 1000);
    let ck = Checkpoint::load(&Path::new(out).join("checkpoint.bin")).unwrap();
    let net = ck.policy_net().unwrap();
    assert_eq!(obs[0].len(), net.layout().input());
    let flat: Vec<f32> = obs.concat();
    let mut ws = Workspace::default();
    let ours = net.forward(&flat, obs.len(), &mut ws).to_vec();
    let (mut worst, mut worst_abs, mut largest) = (0.0f32, 0.0f32, 0.0f32);
    for (i, q) in theirs.iter().enumerate() {
        for (j, &v) in q.iter().enumerate() {
            let o = ours[i * q.len() + j];
            // 1e-5, relative above 1 (Q-values reach ~100, where an f32 ulp is 8e-6).
            let err = (v - o).abs() / o.abs().max(1.0);
            (worst, worst_abs, largest) = (worst.max(err), worst_abs.max((v - o).abs()), largest.max(o.abs()));
            assert!(err <= 1e-5, "observation {i}, action {j}: {} gives {v}, ours {o}", policy.display());
        }
    }
    eprintln!(
        "{}: largest Q-value difference {worst:e} relative above 1, {worst_abs:e} absolute (|Q| up to {largest})",
        policy.display()
    );
    mean
}

#[test]
fn an_exported_policy_solves_gymnasium_cartpole_in_numpy_and_onnx_runtime() {
    let Some(python) = python() else { return };
    let t = trained();
    // safetensors: the names and shapes of a PyTorch nn.Sequential MLP's state_dict.
    let st = export(t, "policy.safetensors");
    let bytes = std::fs::read(&st).unwrap();
    let file = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let ck = Checkpoint::load(&Path::new(&t.out).join("checkpoint.bin")).unwrap();
    let layout = ck.layout().unwrap();
    for l in 0..layout.num_layers() {
        let (n_in, n_out) = (
            layout.sizes()[l],
            layout.sizes()[l + 1] + usize::from(layout.is_dueling() && l + 1 == layout.num_layers()),
        );
        assert_eq!(file.tensor(&format!("{}.weight", 2 * l)).unwrap().shape(), [n_out, n_in]);
        assert_eq!(file.tensor(&format!("{}.bias", 2 * l)).unwrap().shape(), [n_out]);
    }
    assert_eq!(file.len(), 2 * layout.num_layers());
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let meta = meta.metadata().clone().unwrap();
    assert_eq!(meta["frames"], ck.frames.to_string());
    assert_eq!(meta["env_id"], "CartPole-v1");
    assert_eq!(meta["dueling"], layout.is_dueling().to_string());
    let config = read_json(&Path::new(&t.out).join("config.json"));
    assert_eq!(meta["run_id"], config["run_id"].as_str().unwrap());
    let mean_st = plays_in_gymnasium(&python, &t.out, &st, "CartPole-v1");
    // ONNX: a model the onnx checker accepts, run by ONNX Runtime.
    let onnx = export(t, "policy.onnx");
    py(
        &python,
        &[
            "-c",
            "import onnx, sys; onnx.checker.check_model(onnx.load(sys.argv[1]), full_check=True)",
            onnx.to_str().unwrap(),
        ],
    );
    let mean_onnx = plays_in_gymnasium(&python, &t.out, &onnx, "CartPole-v1");
    eprintln!("Gymnasium CartPole-v1, 20 greedy episodes: safetensors {mean_st}, onnx {mean_onnx}");
    assert!(mean_st >= 475.0 && mean_onnx >= 475.0, "safetensors {mean_st}, onnx {mean_onnx}");
}

/// Another env through the same export: an Acrobot policy (2 stacked frames of its 6
/// observations, 3 actions) trained inline until solved plays Gymnasium's own
/// Acrobot-v1 from ONNX Runtime and from the safetensors file, with the Q-values of
/// 1 000 of Gymnasium's observations ours, and a solved policy's returns (a random
/// one scores about −500).
#[test]
fn an_exported_acrobot_policy_plays_gymnasium_acrobot() {
    let Some(python) = python() else { return };
    let dir = TempDir::new("interop-acrobot");
    let out = dir.join("run");
    let args = ["train", "--inline", "--quiet", "--env", "acrobot", "--frames", "2", "--until-solved", "--out", &out];
    let o = integration_tests::run("learner", &args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(read_json(&Path::new(&out).join("summary.json"))["stop_reason"], "solved");
    let work = dir.path().join("work");
    std::fs::create_dir_all(&work).unwrap();
    for name in ["policy.onnx", "policy.safetensors"] {
        let policy = export_from(&out, &work, name);
        let mean = plays_in_gymnasium(&python, &out, &policy, "Acrobot-v1");
        assert!(mean >= -150.0, "{name}: mean return {mean} in Gymnasium's Acrobot-v1");
    }
}

/// Reads a run directory with TensorBoard's EventAccumulator: every scalar tag's
/// (step, value) pairs.
fn tensorboard_scalars(python: &Path, dir: &str) -> BTreeMap<String, Vec<(u64, f64)>> {
    let code = r#"
import json, sys
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
acc = EventAccumulator(sys.argv[1], size_guidance={"scalars": 0})
acc.Reload()
print(json.dumps({t: [[e.step, e.value] for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}))
"#;
    let said = py(python, &["-c", code, dir]);
    let v: serde_json::Value = serde_json::from_str(said.trim()).unwrap();
    v.as_object()
        .unwrap()
        .iter()
        .map(|(k, pts)| {
            let pts =
                pts.as_array().unwrap().iter().map(|p| (p[0].as_u64().unwrap(), p[1].as_f64().unwrap())).collect();
            (k.clone(), pts)
        })
        .collect()
}

#[test]
fn tensorboard_reads_the_runs_scalars_as_metrics_csv_has_them() {
    let Some(python) = python() else { return };
    let t = trained();
    let scalars = tensorboard_scalars(&python, &t.out);
    let tags: Vec<&str> = scalars.keys().map(String::as_str).collect();
    eprintln!("TensorBoard tags: {tags:?}");
    for tag in [
        "episode/return",
        "episode/mean_return_20",
        "episode/length",
        "episode/epsilon",
        "episode/policy_lag",
        "eval/mean_return",
        "eval/min_return",
        "eval/max_return",
        "rate/env_steps_per_s",
        "rate/updates_per_s",
        "replay/fill",
        "train/td_loss",
        "train/mean_abs_td",
        "policy/mean_lag",
        "actor/0/env_steps_per_s",
        "actor/1/env_steps_per_s",
    ] {
        assert!(scalars.contains_key(tag), "no {tag} in {tags:?}");
    }
    // Per episode: step = its env_steps, value = metrics.csv's return, in order, once each.
    let metrics = std::fs::read_to_string(Path::new(&t.out).join("metrics.csv")).unwrap();
    let rows: Vec<Vec<f64>> =
        metrics.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let returns: Vec<(u64, f64)> = rows.iter().map(|r| (r[8] as u64, f64::from(r[3] as f32))).collect();
    assert_eq!(scalars["episode/return"], returns);
    // The other episode scalars: at each point, means over the episodes since the
    // previous point (env steps in (previous step, step]), and the mean return of the
    // last 20 episodes so far.
    let mut from = 0u64;
    let lengths = &scalars["episode/length"];
    assert!(!lengths.is_empty());
    for (k, &(step, length)) in lengths.iter().enumerate() {
        let stretch: Vec<&Vec<f64>> = rows.iter().filter(|r| (from + 1..=step).contains(&(r[8] as u64))).collect();
        assert!(!stretch.is_empty(), "no episodes up to step {step}");
        let mean = |f: &dyn Fn(&[f64]) -> f64| stretch.iter().map(|r| f(r)).sum::<f64>() / stretch.len() as f64;
        let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol * b.abs().max(1.0);
        assert!(close(length, mean(&|r| r[4]), 1e-5), "length at {step}: {length} vs {}", mean(&|r| r[4]));
        let eps = scalars["episode/epsilon"][k];
        assert!(eps.0 == step && close(eps.1, mean(&|r| r[5]), 1e-4), "ε at {step}: {eps:?}");
        let lag = scalars["episode/policy_lag"][k];
        assert!(lag.0 == step && close(lag.1, mean(&|r| r[7] - r[6]), 1e-5), "lag at {step}: {lag:?}");
        let done = rows.iter().filter(|r| r[8] as u64 <= step).count();
        let last20 = &rows[done.saturating_sub(20)..done];
        let m20 = last20.iter().map(|r| r[3]).sum::<f64>() / last20.len() as f64;
        let got = scalars["episode/mean_return_20"][k];
        assert!(got.0 == step && close(got.1, m20, 1e-5), "mean return (20) at {step}: {got:?} vs {m20}");
        from = step;
    }
    let steps: Vec<u64> = scalars["episode/return"].iter().map(|p| p.0).collect();
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "episode steps not increasing");
    // Evaluations: evals.csv's env steps and means (written there to 2 decimals).
    let evals = std::fs::read_to_string(Path::new(&t.out).join("evals.csv")).unwrap();
    let evals: Vec<Vec<f64>> =
        evals.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let tb = &scalars["eval/mean_return"];
    assert_eq!(tb.len(), evals.len());
    for (e, row) in tb.iter().zip(&evals) {
        assert_eq!(e.0, row[1] as u64);
        assert!((e.1 - row[3]).abs() <= 0.006, "eval at {}: {} vs {}", e.0, e.1, row[3]);
    }
    assert!(scalars["replay/fill"].iter().all(|p| (0.0..=1.0).contains(&p.1)));
    assert!(scalars["rate/env_steps_per_s"].iter().all(|p| p.1 > 0.0));
}
