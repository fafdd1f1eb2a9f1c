//! The grid world's learner process: the `learner` command line on grid worlds
//! (`GRIDWORLD=WxH`, default 5x5), with in-process greedy evaluations.
//! `gridworld-learner train --actors 2 --until-solved`.
#![forbid(unsafe_code)]

use std::process::ExitCode;

fn main() -> ExitCode {
    match gridworld::Grid::from_env() {
        Ok(grid) => learner::cli::main(Some(grid.maker())),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
