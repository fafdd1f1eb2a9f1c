//! `actor`: one ε-greedy actor process for the built-in envs (see [`actor::cli`]).
#![forbid(unsafe_code)]

fn main() -> std::process::ExitCode {
    actor::cli::main(None)
}
