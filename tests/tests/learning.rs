//! Inline Double DQN solves CartPole-v1: a greedy evaluation (20 episodes) reaches a
//! mean return of at least 475 for at least 4 of 5 seeds within 100 000 env steps,
//! with the default settings (4 → 64 → 64 → 2 network, Adam, Huber loss).

use std::process::Command;

use integration_tests::{bin, read_json, TempDir};

#[test]
fn inline_ddqn_solves_cartpole_for_4_of_5_seeds() {
    let dir = TempDir::new("learning");
    let learner = bin("learner");
    let seeds = [1u64, 2, 3, 4, 5];
    // Two at a time: the machine this runs on in CI has 2 cores.
    let mut solved = Vec::new();
    for pair in seeds.chunks(2) {
        let children: Vec<_> = pair
            .iter()
            .map(|s| {
                let out = dir.join(&format!("seed-{s}"));
                let child = Command::new(&learner)
                    .args(["train", "--inline", "--quiet", "--algo", "ddqn", "--until-solved", "--env-steps", "100000"])
                    .args(["--eval-every", "2500", "--seed", &s.to_string(), "--out", &out])
                    .spawn()
                    .expect("spawn learner");
                (s, out, child)
            })
            .collect();
        for (s, out, mut child) in children {
            assert!(child.wait().unwrap().success(), "seed {s} failed");
            let summary = read_json(&std::path::Path::new(&out).join("summary.json"));
            let at = summary["solved_at_env_steps"].as_u64();
            eprintln!("seed {s}: solved at {at:?} env steps, best eval {}", summary["best_eval_mean_return"]);
            if let Some(at) = at {
                assert!(at <= 100_000);
                assert!(summary["best_eval_mean_return"].as_f64().unwrap() >= 475.0);
                solved.push(*s);
            }
        }
    }
    assert!(solved.len() >= 4, "solved seeds {solved:?}, need 4 of 5");
}
