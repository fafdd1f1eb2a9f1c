//! The grid world's actor process: the `actor` command line, stepping grid worlds
//! (`GRIDWORLD=WxH`, default 5x5). `gridworld-actor --run-id ID --index I`.
#![forbid(unsafe_code)]

use std::process::ExitCode;

fn main() -> ExitCode {
    match gridworld::Grid::from_env() {
        Ok(grid) => actor::cli::main(Some(grid.maker())),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
