//! `learner`: trains DQN / Double DQN on CartPole-v1 (or Acrobot-v1, MountainCar-v0:
//! `--env`; any env by its spec: `--env-spec`). See [`learner::cli`].
#![forbid(unsafe_code)]

fn main() -> std::process::ExitCode {
    learner::cli::main(None)
}
