//! What `launch train` runs, from its command line: the launcher's own flags, the
//! rest passed to `learner train` unchanged (as `scripts/train.sh` always did).

use std::path::{Path, PathBuf};

/// A command line the launcher refuses (exit 2).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

pub(crate) fn usage(msg: impl Into<String>) -> UsageError {
    UsageError(msg.into())
}

/// A supervised run: one learner, local actors, optionally a bridge for remote ones.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Local actor processes (indices `0..actors`).
    pub actors: u32,
    /// Restarts in a row of one process before the run is stopped.
    pub max_restarts: u32,
    /// `--wait-for-learner S`, passed to the actors; then a killed learner is resumed.
    pub wait_for_learner: Option<String>,
    /// Actors on other hosts, and where their bridge listens.
    pub remote: Option<(u32, String)>,
    /// The run id.
    pub run_id: String,
    /// The run directory.
    pub out: PathBuf,
    /// `learner train`'s arguments.
    pub learner_args: Vec<String>,
    /// Whether `--quiet` was given (a resumed learner gets it too).
    pub quiet: bool,
    /// `--pin`: the learner on the first CPU this process may use, actor `i` on the
    /// `(i + 1)`-th (modulo their count), through `taskset`.
    pub pin: bool,
    /// The learner plays its evaluations in an evaluator process (`--evaluator
    /// process`, or by default with `--env-spec`): the launcher starts `actor
    /// --evaluate` and restarts it when it dies.
    pub evaluator: bool,
    /// `--actor-bin PATH`: the actor binary to run for the actors and the evaluator
    /// (an env's own, `actor::cli::main` with its maker) instead of the stock `actor`.
    pub actor_bin: Option<PathBuf>,
    /// `--gym ENV_ID`: Python actors and evaluator of a Gymnasium env
    /// ([`crate::gym`]).
    pub gym: Option<Gym>,
    /// The command (program and its first arguments) of the actors and the
    /// evaluator, set from `--gym` by [`crate::gym::prepare`]; `None`: the actor
    /// binary.
    pub actor_command: Option<Vec<String>>,
}

/// Whether `args` (learner flags) give `--flag value` or `--flag=value`.
fn has_value(args: &[String], flag: &str, value: &str) -> bool {
    args.iter().any(|a| *a == format!("{flag}={value}")) || args.windows(2).any(|w| w[0] == flag && w[1] == value)
}

/// Whether `args` (learner flags) make the evaluations an evaluator process's:
/// `--evaluator process`, or `--env-spec` without `--evaluator learner`.
fn evaluator_process(args: &[String]) -> bool {
    let spec = args.iter().any(|a| a == "--env-spec" || a.starts_with("--env-spec="));
    has_value(args, "--evaluator", "process") || (spec && !has_value(args, "--evaluator", "learner"))
}

/// The launcher's flags as given, before they are checked.
#[derive(Debug, Default)]
struct Given {
    actors: Option<String>,
    max_restarts: Option<String>,
    wait_for_learner: Option<String>,
    remote: Option<String>,
    listen: Option<String>,
    resume: Option<String>,
    run_id: Option<String>,
    out: Option<String>,
    actor_bin: Option<String>,
    gym: Option<String>,
    time_limit: Option<String>,
    python: Option<String>,
    stop_given: bool,
    pin: bool,
    rest: Vec<String>,
}

/// Splits `--flag value` and `--flag=value` for the launcher's own flags.
fn given(args: &[String]) -> Result<Given, UsageError> {
    let mut g = Given::default();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--pin" {
            g.pin = true;
            continue;
        }
        let (flag, inline) = match a.split_once('=') {
            Some((f, v)) if f.starts_with("--") => (f, Some(v.to_string())),
            _ => (a.as_str(), None),
        };
        let slot = match flag {
            "--actors" => &mut g.actors,
            "--max-restarts" => &mut g.max_restarts,
            "--wait-for-learner" => &mut g.wait_for_learner,
            "--remote-actors" => &mut g.remote,
            "--listen" => &mut g.listen,
            "--resume" => &mut g.resume,
            "--run-id" => &mut g.run_id,
            "--out" => &mut g.out,
            "--actor-bin" => &mut g.actor_bin,
            "--gym" => &mut g.gym,
            "--time-limit" => &mut g.time_limit,
            "--python" => &mut g.python,
            _ => {
                g.stop_given |= ["--episodes", "--env-steps", "--max-seconds", "--until-solved"].contains(&flag);
                g.rest.push(a.clone());
                if ["--episodes", "--env-steps", "--max-seconds"].contains(&a.as_str()) {
                    g.rest.push(it.next().ok_or_else(|| usage(format!("{a} needs a value")))?.clone());
                }
                continue;
            }
        };
        let value = match inline {
            Some(v) => v,
            None => it.next().ok_or_else(|| usage(format!("{flag} needs a value")))?.clone(),
        };
        *slot = Some(value);
    }
    Ok(g)
}

fn whole(flag: &str, v: &str, least: u32) -> Result<u32, UsageError> {
    v.parse::<u32>()
        .ok()
        .filter(|n| *n >= least)
        .ok_or_else(|| usage(format!("invalid value '{v}' for {flag}: a whole number >= {least}")))
}

/// The run id, actor count and whether it has an evaluator process, of the run in
/// `dir`, from its `config.json`.
fn resumed(dir: &Path) -> Result<(String, u32, bool), UsageError> {
    let bad = |what: &str| usage(format!("invalid value '{}' for --resume: {what}", dir.display()));
    if !dir.join("checkpoint.bin").is_file() {
        return Err(bad("no checkpoint.bin in it (expected the directory of a run that wrote one)"));
    }
    let text = std::fs::read_to_string(dir.join("config.json")).map_err(|_| bad("it has no config.json"))?;
    let config: serde_json::Value = serde_json::from_str(&text).map_err(|_| bad("its config.json is not JSON"))?;
    let run_id = config["run_id"].as_str().ok_or_else(|| bad("its config.json names no run id"))?;
    let actors = config["distributed"]["actors"].as_u64().unwrap_or(2) as u32;
    Ok((run_id.to_string(), actors, config["distributed"]["evaluator"] == "process"))
}

/// What `--gym` runs (prepared by [`crate::gym::prepare`]): the env, the Python that has the package, the script.
#[derive(Debug, Clone, PartialEq)]
pub struct Gym {
    /// The Gymnasium env id.
    pub env_id: String,
    /// `--time-limit T`: steps after which an episode is cut (default: the env's
    /// `max_episode_steps`).
    pub time_limit: Option<String>,
    /// `--python PATH`, else `$ZCDQN_PYTHON`: the venv of `scripts/python_env.sh`.
    pub python: Option<PathBuf>,
}

impl Gym {
    /// The script's arguments that name the env (and its time limit).
    pub fn env_args(&self) -> Vec<String> {
        let mut a = vec!["--env".to_string(), self.env_id.clone()];
        if let Some(t) = &self.time_limit {
            a.extend(["--time-limit".to_string(), t.clone()]);
        }
        a
    }
}

/// `--gym` and the flags that go with it (`--time-limit`, `--python`), checked.
fn gym(g: &Given) -> Result<Option<Gym>, UsageError> {
    let Some(env_id) = g.gym.clone() else {
        if g.time_limit.is_some() || g.python.is_some() {
            return Err(usage("--time-limit and --python go with --gym ENV_ID (Python actors of a Gymnasium env)"));
        }
        return Ok(None);
    };
    if g.actor_bin.is_some() {
        return Err(usage("--gym and --actor-bin both say what the actors run: give one"));
    }
    if g.rest.iter().any(|a| a == "--env" || a.starts_with("--env=") || a.starts_with("--env-spec")) {
        return Err(usage("--gym names the env: --env and --env-spec cannot be given with it"));
    }
    if let Some(t) = &g.time_limit {
        whole("--time-limit", t, 1)?;
    }
    Ok(Some(Gym { env_id, time_limit: g.time_limit.clone(), python: g.python.as_ref().map(PathBuf::from) }))
}

impl Plan {
    /// The plan of `launch train ARGS`; `default_run_id` names a fresh run.
    pub fn from_args(args: &[String], default_run_id: impl FnOnce() -> String) -> Result<Self, UsageError> {
        let g = given(args)?;
        let gym = gym(&g)?;
        let remote = match (&g.remote, &g.listen) {
            (Some(r), Some(l)) => Some((whole("--remote-actors", r, 1)?, l.clone())),
            (Some(_), None) => {
                return Err(usage("--remote-actors needs --listen tcp/ADDRESS:PORT (where actor hosts connect)"))
            }
            (None, Some(_)) => {
                return Err(usage("--listen needs --remote-actors R (how many actors run on other hosts)"))
            }
            (None, None) => None,
        };
        if remote.is_some() && g.resume.is_some() {
            return Err(usage("--remote-actors cannot be combined with --resume yet"));
        }
        let least = if remote.is_some() { 0 } else { 1 };
        let actors = g.actors.as_deref().map(|a| whole("--actors", a, least)).transpose()?;
        let max_restarts = g.max_restarts.as_deref().map_or(Ok(5), |m| whole("--max-restarts", m, 0))?;
        let mut learner_args = Vec::new();
        let mut evaluator = evaluator_process(&g.rest);
        let (run_id, out, actors) = if let Some(dir) = &g.resume {
            if g.run_id.is_some() || g.out.is_some() {
                return Err(usage("--run-id and --out cannot be given with --resume (the run directory fixes them)"));
            }
            let (run_id, saved, process) = resumed(Path::new(dir))?;
            evaluator |= process;
            if let Some(n) = actors {
                learner_args.extend(["--actors".to_string(), n.to_string()]);
            }
            learner_args.extend(["--resume".to_string(), dir.clone()]);
            (run_id, PathBuf::from(dir), actors.unwrap_or(saved))
        } else {
            let run_id = g.run_id.clone().unwrap_or_else(default_run_id);
            let out = g.out.clone().map_or_else(|| Path::new("runs").join(&run_id), PathBuf::from);
            let actors = actors.unwrap_or(if remote.is_some() { 0 } else { 2 });
            let all = actors + remote.as_ref().map_or(0, |r| r.0);
            let out_s = out.display().to_string();
            learner_args.extend([
                "--run-id".into(),
                run_id.clone(),
                "--out".into(),
                out_s,
                "--actors".into(),
                all.to_string(),
            ]);
            (run_id, out, actors)
        };
        let mut rest = g.rest;
        if g.resume.is_none() && !g.stop_given {
            // With no stopping flag: until solved, within 150 000 env steps.
            rest.extend(["--until-solved", "--env-steps", "150000"].map(String::from));
        }
        let quiet = rest.iter().any(|a| a == "--quiet");
        learner_args.extend(rest);
        let (wait_for_learner, pin) = (g.wait_for_learner, g.pin);
        let actor_bin = g.actor_bin.map(PathBuf::from);
        if let Some(bin) = actor_bin.as_ref().filter(|b| !b.is_file()) {
            return Err(usage(format!("invalid value '{}' for --actor-bin: no such file", bin.display())));
        }
        Ok(Self {
            actors,
            max_restarts,
            wait_for_learner,
            remote,
            run_id,
            out,
            learner_args,
            quiet,
            pin,
            evaluator,
            actor_bin,
            gym,
            actor_command: None,
        })
    }

    /// Arguments of the evaluator process.
    pub fn evaluator_args(&self) -> Vec<String> {
        vec!["--run-id".to_string(), self.run_id.clone(), "--evaluate".into()]
    }

    /// Arguments of local actor `index`.
    pub fn actor_args(&self, index: u32) -> Vec<String> {
        let mut a = vec!["--run-id".to_string(), self.run_id.clone(), "--index".into(), index.to_string()];
        if let Some(w) = &self.wait_for_learner {
            // One argument, so a value like `-1` reaches the actor's own check.
            a.push(format!("--wait-for-learner={w}"));
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(args: &[&str]) -> Result<Plan, UsageError> {
        Plan::from_args(&args.iter().map(|s| s.to_string()).collect::<Vec<_>>(), || "fresh".into())
    }

    #[test]
    fn own_flags_are_taken_and_the_rest_passed_on() {
        let p =
            plan(&["--actors", "3", "--lr=0.001", "--max-restarts=2", "--episodes", "50", "--pin", "--quiet"]).unwrap();
        assert_eq!((p.actors, p.max_restarts, p.quiet, p.pin), (3, 2, true, true));
        assert_eq!(p.out, Path::new("runs/fresh"));
        let expected =
            ["--run-id", "fresh", "--out", "runs/fresh", "--actors", "3", "--lr=0.001", "--episodes", "50", "--quiet"];
        assert_eq!(p.learner_args, expected);
        assert_eq!(p.actor_args(1), ["--run-id", "fresh", "--index", "1"]);
    }

    /// The evaluator process is the launcher's to start with `--evaluator process`, and
    /// by default with `--env-spec`; `--actor-bin` names the actors' binary (and must exist).
    #[test]
    fn an_evaluator_process_and_another_actor_binary_are_planned() {
        assert!(!plan(&[]).unwrap().evaluator);
        assert!(plan(&["--evaluator", "process"]).unwrap().evaluator);
        assert!(plan(&["--evaluator=process"]).unwrap().evaluator);
        assert!(plan(&["--env-spec", "s.json"]).unwrap().evaluator);
        assert!(!plan(&["--env-spec=s.json", "--evaluator", "learner"]).unwrap().evaluator);
        let p = plan(&["--evaluator", "process", "--actor-bin", "/bin/sh"]).unwrap();
        assert_eq!(p.actor_bin.as_deref(), Some(Path::new("/bin/sh")));
        assert_eq!(p.evaluator_args(), ["--run-id", "fresh", "--evaluate"]);
        assert!(!p.learner_args.iter().any(|a| a == "--actor-bin" || a == "/bin/sh"), "{:?}", p.learner_args);
        let e = plan(&["--actor-bin", "/no/such/actor"]).unwrap_err();
        assert!(e.to_string().contains("invalid value '/no/such/actor' for --actor-bin"), "{e}");
    }

    #[test]
    fn without_a_stopping_flag_it_trains_until_solved() {
        let p = plan(&["--run-id", "r1", "--out", "d", "--wait-for-learner", "30"]).unwrap();
        assert_eq!(p.actors, 2);
        assert!(p.learner_args.ends_with(&["--until-solved", "--env-steps", "150000"].map(String::from)));
        assert_eq!(p.actor_args(0), ["--run-id", "r1", "--index", "0", "--wait-for-learner=30"]);
        let p = plan(&["--max-seconds=5"]).unwrap();
        assert!(!p.learner_args.iter().any(|a| a == "--until-solved"));
    }

    #[test]
    fn remote_actors_add_to_the_learner_count() {
        let p = plan(&["--remote-actors", "4", "--listen", "tcp/0.0.0.0:7447", "--actors", "1"]).unwrap();
        assert_eq!((p.actors, p.remote.clone()), (1, Some((4, "tcp/0.0.0.0:7447".into()))));
        assert!(p.learner_args.windows(2).any(|w| w == ["--actors", "5"]));
        assert_eq!(plan(&["--remote-actors", "2", "--listen", "x"]).unwrap().actors, 0);
    }

    #[test]
    fn bad_command_lines_are_refused_naming_the_flag() {
        for (args, says) in [
            (&["--actors", "0"][..], "invalid value '0' for --actors"),
            (&["--actors", "two"][..], "invalid value 'two' for --actors"),
            (&["--max-restarts", "-1"][..], "--max-restarts"),
            (&["--remote-actors", "2"][..], "needs --listen"),
            (&["--listen", "tcp/x:1"][..], "needs --remote-actors"),
            (&["--out"][..], "--out needs a value"),
            (&["--episodes"][..], "--episodes needs a value"),
            (&["--resume", "/nonexistent-zc-dqn"][..], "no checkpoint.bin"),
        ] {
            let e = plan(args).unwrap_err();
            assert!(e.0.contains(says), "{args:?}: {e}");
        }
    }
}
