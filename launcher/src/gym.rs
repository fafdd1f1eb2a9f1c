//! `launch train --gym ENV_ID`: Python actors of a Gymnasium env
//! (`scripts/gym_actor.py`, the `zcdqn` package) on the Rust learner.
//!
//! Before anything starts, the launcher asks the script for the env's spec
//! (`gym_actor.py --env ENV_ID --spec`: observation size, actions,
//! `max_episode_steps` or `--time-limit`, `reward_threshold`), which refuses what
//! cannot run with one line (exit 2). The spec goes to `DIR/env-spec.json` and the
//! learner gets `--env-spec` with it; the actors and the evaluator are the script.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::plan::{usage, Gym, Plan, UsageError};

/// `scripts/gym_actor.py`: under the current directory (where `scripts/train.sh`
/// runs), else beside the checkout the launcher was built in (`bin` is
/// `target/release`).
pub fn script(bin: &Path) -> Option<PathBuf> {
    let here = PathBuf::from("scripts/gym_actor.py");
    let built = bin.join("../../scripts/gym_actor.py");
    [here, built].into_iter().find(|p| p.is_file())
}

/// The Python of `gym`: `--python`, else `$ZCDQN_PYTHON`; it must exist.
fn python(gym: &Gym) -> Result<PathBuf, UsageError> {
    let make = "make it with scripts/python_env.sh, then pass --python \"$(scripts/python_env.sh --path)\" \
                or set ZCDQN_PYTHON to it";
    let py = gym.python.clone().or_else(|| std::env::var_os("ZCDQN_PYTHON").map(PathBuf::from));
    match py {
        None => Err(usage(format!("--gym needs the Python that has Gymnasium and the zcdqn package: {make}"))),
        Some(p) if !p.is_file() => Err(usage(format!("--gym: no Python at {}: {make}", p.display()))),
        Some(p) => Ok(p),
    }
}

/// Checks `plan`'s `--gym` env with the script, writes its spec to `DIR/env-spec.json`
/// (a fresh run: the learner gets `--env-spec` with it) and fixes the actors' command.
pub fn prepare(plan: &mut Plan, bin: &Path) -> Result<(), UsageError> {
    let Some(gym) = plan.gym.clone() else { return Ok(()) };
    let python = python(&gym)?;
    let script = script(bin).ok_or_else(|| usage("--gym: scripts/gym_actor.py not found (run from the checkout)"))?;
    let out = Command::new(&python)
        .arg(&script)
        .args(gym.env_args())
        .arg("--spec")
        .output()
        .map_err(|e| usage(format!("--gym: cannot run {}: {e}", python.display())))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let line = err.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("it failed without a message");
        return Err(usage(format!("--gym {}: {}", gym.env_id, line.trim_start_matches("gym_actor.py: "))));
    }
    let mut command = vec![python.display().to_string(), script.display().to_string()];
    command.extend(gym.env_args());
    plan.actor_command = Some(command);
    plan.evaluator = !plan.collect_only;
    if plan.learner_args.iter().any(|a| a == "--resume") {
        return Ok(());
    }
    std::fs::create_dir_all(&plan.out).map_err(|e| usage(format!("--out {}: {e}", plan.out.display())))?;
    let path = plan.out.join("env-spec.json");
    let tmp = plan.out.join("env-spec.json.tmp");
    std::fs::write(&tmp, &out.stdout)
        .and_then(|()| std::fs::rename(&tmp, &path))
        .map_err(|e| usage(format!("cannot write {}: {e}", path.display())))?;
    plan.learner_args.extend(["--env-spec".to_string(), path.display().to_string()]);
    Ok(())
}
