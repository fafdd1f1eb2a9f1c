//! What `launch train` runs, from its command line: the launcher's own flags
//! ([`Own`]) and `learner train`'s, parsed together by one clap command made of both
//! (the learner's from [`shared::config::train_command`], the one definition the
//! learner parses its own command line with: the launcher keeps no list of the
//! learner's flags), and the learner's passed to it as given.

use std::path::{Path, PathBuf};

use clap::parser::ValueSource;
use clap::{ArgMatches, Args, FromArgMatches};

/// A command line the launcher refuses (exit 2).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

pub(crate) fn usage(msg: impl Into<String>) -> UsageError {
    UsageError(msg.into())
}

/// The launcher's own flags of `launch train`; every other flag is `learner train`'s
/// and goes to the learner.
#[derive(Debug, Clone, Args)]
pub struct Own {
    /// Local actor processes, indices 0..N [default: 2, 0 with --remote-actors].
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub actors: Option<String>,
    /// Restarts in a row of one process before the run is stopped (a process that ran
    /// for 60 s resets its count).
    #[arg(long, value_name = "N", default_value = "5", allow_hyphen_values = true)]
    pub max_restarts: String,
    /// Passed to the actors: they wait up to S seconds for a returning learner, and a
    /// learner that dies is resumed from its last checkpoint.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub wait_for_learner: Option<String>,
    /// Actors on other hosts (their bridge listens on --listen).
    #[arg(long = "remote-actors", value_name = "R", allow_hyphen_values = true)]
    pub remote: Option<String>,
    /// Where the bridge for remote actors listens: tcp/ADDRESS:PORT.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Option<String>,
    /// Continue the run in DIR from its checkpoint (learner train --resume).
    #[arg(long, value_name = "DIR")]
    pub resume: Option<String>,
    /// The run id (prefix of every shared-memory service) [default: a fresh one].
    #[arg(long, value_name = "ID")]
    pub run_id: Option<String>,
    /// The run directory [default: runs/<run id>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<String>,
    /// The actors' (and evaluator's) binary: an env's own actor (actor::cli::main).
    #[arg(long, value_name = "PATH")]
    pub actor_bin: Option<String>,
    /// Python actors of a Gymnasium env (scripts/gym_actor.py): any registered id,
    /// `MinAtar/<Game>-v0|v1`, `ALE/<Game>-v5` (DQN preprocessing), or `module:Env-v0`.
    #[arg(long, value_name = "ENV_ID")]
    pub gym: Option<String>,
    /// Keyword arguments for `gymnasium.make(ENV_ID, **kwargs)`, a JSON object (with --gym).
    #[arg(long, value_name = "JSON")]
    pub gym_kwargs: Option<String>,
    /// Steps after which an episode is cut (with --gym) [default: the env's
    /// max_episode_steps; MinAtar 10000, ALE 27000].
    #[arg(long, value_name = "T", allow_hyphen_values = true)]
    pub time_limit: Option<String>,
    /// The Python that has Gymnasium and the zcdqn package [default: $ZCDQN_PYTHON].
    #[arg(long, value_name = "PATH")]
    pub python: Option<String>,
    /// The learner on the first CPU this process may use, actor i on the (i + 1)-th.
    #[arg(long)]
    pub pin: bool,
}

/// The launcher's command line: its own flags and `learner train`'s, one clap command.
pub fn command() -> clap::Command {
    let own = Own::augment_args(clap::Command::new("launch train").no_binary_name(true)).about(
        "Starts and supervises a run: a learner (`learner train` with every flag below that is not the \
         launcher's) and its actors.",
    );
    let taken: Vec<String> = own.get_arguments().map(|a| a.get_id().to_string()).collect();
    let learner = shared::config::train_command();
    own.args(learner.get_arguments().filter(|a| !taken.contains(&a.get_id().to_string())).cloned())
}

/// The first line of a clap error, without its `error: ` (the launcher prints its own prefix).
fn clap_message(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let line = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("invalid command line");
    line.trim_start_matches("error: ").to_string()
}

/// The `learner train` flags of `m` that came from the command line, as arguments for
/// the learner (`--flag`, or `--flag=value` per occurrence), in the learner's order.
fn learner_args_of(m: &ArgMatches) -> Vec<String> {
    let learner = shared::config::train_command();
    let own: Vec<String> =
        Own::augment_args(clap::Command::new("own")).get_arguments().map(|a| a.get_id().to_string()).collect();
    let mut out = Vec::new();
    for arg in learner.get_arguments().filter(|a| !own.contains(&a.get_id().to_string())) {
        let id = arg.get_id().as_str();
        if m.value_source(id) != Some(ValueSource::CommandLine) {
            continue;
        }
        let Some(long) = arg.get_long() else { continue };
        if !arg.get_action().takes_values() {
            let times = if matches!(arg.get_action(), clap::ArgAction::Count) { m.get_count(id).into() } else { 1 };
            out.extend(std::iter::repeat_n(format!("--{long}"), times));
            continue;
        }
        let Some(occurrences) = m.get_raw_occurrences(id) else { continue };
        for values in occurrences {
            let values: Vec<String> = values.map(|v| v.to_string_lossy().into_owned()).collect();
            match (values.is_empty(), arg.get_value_delimiter()) {
                (true, _) => out.push(format!("--{long}")),
                (false, Some(d)) => out.push(format!("--{long}={}", values.join(&d.to_string()))),
                (false, None) if values.len() == 1 => out.push(format!("--{long}={}", values[0])),
                (false, None) => {
                    out.push(format!("--{long}"));
                    out.extend(values);
                }
            }
        }
    }
    out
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
    /// `--collect-only`: the learner takes transitions in and neither trains nor
    /// evaluates (so no evaluator process, even for `--gym` or `--env-spec`).
    pub collect_only: bool,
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

/// Whether `m` makes the evaluations an evaluator process's: `--evaluator process`,
/// or `--env-spec` without `--evaluator learner`.
fn evaluator_process(m: &ArgMatches) -> bool {
    let given = |id: &str| m.value_source(id) == Some(ValueSource::CommandLine);
    let evaluator = given("evaluator").then(|| m.get_raw("evaluator")).flatten().and_then(|mut v| v.next());
    let is = |what: &str| evaluator.is_some_and(|v| v == what);
    is("process") || (given("env_spec") && !is("learner"))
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
    /// `--gym-kwargs JSON`: keyword arguments for `gymnasium.make` (checked to be a JSON object).
    pub kwargs: Option<String>,
    /// `--time-limit T`: steps after which an episode is cut (default: the env's
    /// `max_episode_steps`).
    pub time_limit: Option<String>,
    /// `--python PATH`, else `$ZCDQN_PYTHON`: the venv of `scripts/python_env.sh`.
    pub python: Option<PathBuf>,
}

/// The frames an ALE env's policy stacks unless `--frames` says otherwise: the DQN
/// preprocessing's 4 (Mnih et al. 2015; Machado et al. 2018).
pub const ATARI_FRAMES: u32 = 4;

impl Gym {
    /// The script's arguments that name the env (its kwargs and time limit).
    pub fn env_args(&self) -> Vec<String> {
        let mut a = vec!["--env".to_string(), self.env_id.clone()];
        if let Some(k) = &self.kwargs {
            a.extend(["--gym-kwargs".to_string(), k.clone()]);
        }
        if let Some(t) = &self.time_limit {
            a.extend(["--time-limit".to_string(), t.clone()]);
        }
        a
    }

    /// Whether it is an Atari game of the ALE (`ALE/<Game>-v5`), run with the DQN preprocessing.
    pub fn is_atari(&self) -> bool {
        self.env_id.rsplit(':').next().is_some_and(|id| id.starts_with("ALE/"))
    }
}

/// `--gym` and the flags that go with it (`--gym-kwargs`, `--time-limit`, `--python`), checked.
fn gym(own: &Own, m: &ArgMatches) -> Result<Option<Gym>, UsageError> {
    let Some(env_id) = own.gym.clone() else {
        if own.time_limit.is_some() || own.python.is_some() || own.gym_kwargs.is_some() {
            return Err(usage(
                "--gym-kwargs, --time-limit and --python go with --gym ENV_ID (Python actors of a Gymnasium env)",
            ));
        }
        return Ok(None);
    };
    if own.actor_bin.is_some() {
        return Err(usage("--gym and --actor-bin both say what the actors run: give one"));
    }
    if ["env", "env_spec"].iter().any(|id| m.value_source(id) == Some(ValueSource::CommandLine)) {
        return Err(usage("--gym names the env: --env and --env-spec cannot be given with it"));
    }
    if let Some(t) = &own.time_limit {
        whole("--time-limit", t, 1)?;
    }
    if let Some(k) = &own.gym_kwargs {
        match serde_json::from_str::<serde_json::Value>(k) {
            Ok(serde_json::Value::Object(_)) => {}
            Ok(other) => {
                return Err(usage(format!(
                    "invalid value '{k}' for --gym-kwargs: a JSON object of keyword arguments, got {}",
                    match other {
                        serde_json::Value::Array(_) => "an array",
                        serde_json::Value::String(_) => "a string",
                        serde_json::Value::Number(_) => "a number",
                        serde_json::Value::Bool(_) => "a boolean",
                        _ => "null",
                    }
                )))
            }
            Err(e) => return Err(usage(format!("invalid value '{k}' for --gym-kwargs: not JSON ({e})"))),
        }
    }
    let python = own.python.as_ref().map(PathBuf::from);
    Ok(Some(Gym { env_id, kwargs: own.gym_kwargs.clone(), time_limit: own.time_limit.clone(), python }))
}

/// The run's id, directory and local actor count, whether it had an evaluator process
/// (a resumed one's), and the learner's first arguments: `--run-id`, `--out` and
/// `--actors` (local and remote) of a fresh run, or `--actors` (if given) and `--resume`.
fn run_of(
    g: &Own,
    actors: Option<u32>,
    remote: Option<&(u32, String)>,
    default_run_id: impl FnOnce() -> String,
) -> Result<(String, PathBuf, u32, bool, Vec<String>), UsageError> {
    let mut learner_args = Vec::new();
    if let Some(dir) = &g.resume {
        if g.run_id.is_some() || g.out.is_some() {
            return Err(usage("--run-id and --out cannot be given with --resume (the run directory fixes them)"));
        }
        let (run_id, saved, process) = resumed(Path::new(dir))?;
        if let Some(n) = actors {
            learner_args.extend(["--actors".to_string(), n.to_string()]);
        }
        learner_args.extend(["--resume".to_string(), dir.clone()]);
        return Ok((run_id, PathBuf::from(dir), actors.unwrap_or(saved), process, learner_args));
    }
    let run_id = g.run_id.clone().unwrap_or_else(default_run_id);
    let out = g.out.clone().map_or_else(|| Path::new("runs").join(&run_id), PathBuf::from);
    let actors = actors.unwrap_or(if remote.is_some() { 0 } else { 2 });
    let all = actors + remote.map_or(0, |r| r.0);
    learner_args.extend([
        "--run-id".into(),
        run_id.clone(),
        "--out".into(),
        out.display().to_string(),
        "--actors".into(),
        all.to_string(),
    ]);
    Ok((run_id, out, actors, false, learner_args))
}

impl Plan {
    /// The plan of `launch train ARGS`; `default_run_id` names a fresh run.
    pub fn from_args(args: &[String], default_run_id: impl FnOnce() -> String) -> Result<Self, UsageError> {
        let m = command().try_get_matches_from(args).map_err(|e| usage(clap_message(&e)))?;
        let g = Own::from_arg_matches(&m).map_err(|e| usage(clap_message(&e)))?;
        let gym = gym(&g, &m)?;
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
        let max_restarts = whole("--max-restarts", &g.max_restarts, 0)?;
        let (run_id, out, actors, resumed_evaluator, mut learner_args) =
            run_of(&g, actors, remote.as_ref(), default_run_id)?;
        // A collect-only run never evaluates: it needs no evaluator process.
        let collect_only = m.get_flag("collect_only");
        let evaluator = (evaluator_process(&m) || resumed_evaluator) && !collect_only;
        let given = |id: &str| m.value_source(id) == Some(ValueSource::CommandLine);
        let mut rest = learner_args_of(&m);
        if g.resume.is_none() && !shared::config::STOP_FLAGS.iter().any(|id| given(id)) {
            // With no stopping flag: until solved, within 150 000 env steps.
            rest.extend(["--until-solved", "--env-steps", "150000"].map(String::from));
        }
        if g.resume.is_none() && gym.as_ref().is_some_and(Gym::is_atari) && !given("frames") {
            rest.extend(["--frames".to_string(), ATARI_FRAMES.to_string()]);
        }
        let quiet = m.get_flag("quiet");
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
            collect_only,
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
            ["--run-id", "fresh", "--out", "runs/fresh", "--actors", "3", "--quiet", "--lr=0.001", "--episodes=50"];
        assert_eq!(p.learner_args, expected);
        assert_eq!(p.actor_args(1), ["--run-id", "fresh", "--index", "1"]);
    }

    /// The evaluator process is the launcher's to start with `--evaluator process`, and
    /// by default with `--env-spec`, but never for a collect-only run (nothing to
    /// evaluate); `--actor-bin` names the actors' binary (and must exist).
    #[test]
    fn an_evaluator_process_and_another_actor_binary_are_planned() {
        assert!(!plan(&[]).unwrap().evaluator);
        assert!(plan(&["--evaluator", "process"]).unwrap().evaluator);
        assert!(plan(&["--evaluator=process"]).unwrap().evaluator);
        let collect = plan(&["--evaluator", "process", "--collect-only"]).unwrap();
        assert!(collect.collect_only && !collect.evaluator);
        let dir = std::env::temp_dir().join(format!("zc-dqn-plan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let spec = dir.join("s.json");
        std::fs::write(&spec, serde_json::to_string(&shared::cartpole::SPEC).unwrap()).unwrap();
        let spec = spec.display().to_string();
        assert!(plan(&["--env-spec", &spec]).unwrap().evaluator);
        assert!(!plan(&[&format!("--env-spec={spec}"), "--evaluator", "learner"]).unwrap().evaluator);
        // The learner's own checks run here, before anything starts: a spec file that is not there.
        let e = plan(&["--env-spec", "/no/such/spec.json"]).unwrap_err();
        assert!(e.0.contains("invalid value '/no/such/spec.json' for '--env-spec <FILE>'"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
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

    /// Every learner flag passes through as given (values with `=`, flags bare, lists
    /// joined), and the launcher knows the learner's stopping flags from its command.
    #[test]
    fn learner_flags_pass_through_as_given() {
        let p = plan(&["--hidden", "32,16", "--dueling=false", "--per", "--env", "acrobot", "--until-solved"]).unwrap();
        let rest = &p.learner_args[6..];
        assert_eq!(rest, ["--env=acrobot", "--hidden=32,16", "--dueling=false", "--per", "--until-solved"]);
        for stop in [&["--episodes", "3"][..], &["--env-steps", "9"], &["--max-seconds", "1.5"], &["--until-solved"]] {
            assert!(!plan(stop).unwrap().learner_args.ends_with(&["--env-steps".to_string(), "150000".to_string()]));
        }
        // ALE games stack 4 frames unless told otherwise; other envs keep the learner's default.
        let atari = plan(&["--gym", "ALE/Pong-v5", "--episodes", "1"]).unwrap();
        assert!(atari.learner_args.ends_with(&["--frames".to_string(), "4".to_string()]), "{:?}", atari.learner_args);
        let two = plan(&["--gym", "ALE/Pong-v5", "--frames", "2"]).unwrap();
        assert_eq!(two.learner_args.iter().filter(|a| a.starts_with("--frames")).count(), 1);
        let kwargs = plan(&["--gym", "CarRacing-v3", "--gym-kwargs", r#"{"continuous": false}"#]).unwrap();
        let g = kwargs.gym.unwrap();
        assert_eq!(g.env_args(), ["--env", "CarRacing-v3", "--gym-kwargs", r#"{"continuous": false}"#]);
        assert!(!g.is_atari());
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
            (&["--out"][..], "a value is required for '--out <DIR>'"),
            (&["--episodes"][..], "a value is required for '--episodes <N>'"),
            (&["--no-such-flag"][..], "unexpected argument '--no-such-flag'"),
            (&["--lr", "fast"][..], "invalid value 'fast' for '--lr <LR>'"),
            (
                &["--gym", "CartPole-v1", "--gym-kwargs", "{nope"][..],
                "invalid value '{nope' for --gym-kwargs: not JSON",
            ),
            (&["--gym", "CartPole-v1", "--gym-kwargs", "[1]"][..], "a JSON object of keyword arguments, got an array"),
            (&["--gym-kwargs", "{}"][..], "go with --gym ENV_ID"),
            (&["--gym", "CartPole-v1", "--env", "acrobot"][..], "--gym names the env"),
            (&["--resume", "/nonexistent-zc-dqn"][..], "no checkpoint.bin"),
        ] {
            let e = plan(args).unwrap_err();
            assert!(e.0.contains(says), "{args:?}: {e}");
        }
    }
}
