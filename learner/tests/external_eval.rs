//! The learner's two evaluation paths cannot drift apart: the same weights evaluated
//! in process (`Evaluator::inline`) and by the evaluator process's loop
//! (`actor::evaluator::serve`, here on a thread of this test, over real iceoryx2
//! services) give the same returns, evaluation by evaluation and for the final one.

use std::time::{Duration, Instant};

use clap::Parser;
use learner::run::{wire_config, Evaluator};
use link::wire::Control;
use link::{Capacity, DistributedConfig, EvalClient, LearnerPorts, Names};
use rand::{rngs::StdRng, SeedableRng};
use shared::config::TrainConfig;
use shared::mlp::Mlp;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    train: TrainConfig,
    #[command(flatten)]
    dist: DistributedConfig,
}

#[test]
fn in_process_and_external_evaluations_give_the_same_returns() {
    let cli = Cli::parse_from(["x", "--frames", "2", "--hidden", "16", "--eval-episodes", "5", "--seed", "9"]);
    let (cfg, dist) = (cli.train, cli.dist);
    let layout = cfg.layout().unwrap();
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
    let run_id = format!("eval-same-{}-{nanos}", std::process::id());
    let names = Names::new(&run_id).unwrap();
    let cap = Capacity { actors: 1, num_params: layout.num_params(), batches_in_flight: 4 };
    let ports = LearnerPorts::create(&names, cap).unwrap();
    ports.publish_config(&wire_config(&cfg, &dist, &layout).unwrap()).unwrap();
    let mut control = Control { learner: 77, heartbeat: 1, ..Control::default() };
    ports.publish_control(&control).unwrap();
    let evaluator = std::thread::spawn(move || {
        let opts = actor::remote::RemoteOptions {
            connect_timeout: Duration::from_secs(10),
            learner_timeout: Duration::from_secs(2),
            wait_for_learner: None,
            stack_record: None,
        };
        actor::evaluator::serve(&run_id, &actor::remote::Expect::default(), &opts).unwrap()
    });
    let (seed, episodes) = (cfg.run.seed, cfg.run.eval_episodes);
    let mut here = Evaluator::inline(layout.clone(), cfg.env.maker(), 2, episodes, seed, 0);
    let client = EvalClient::create(&names, layout.num_params()).unwrap();
    let mut there = Evaluator::external(client, layout.fingerprint(), 77, episodes, seed, 0);
    let mut beat = |ports: &LearnerPorts, stop: bool| {
        control.heartbeat += 1;
        control.stop = u32::from(stop);
        ports.publish_control(&control).unwrap();
        ports.serve_late_joiners().unwrap();
    };
    for k in 0..3u64 {
        let net = Mlp::new(layout.clone(), &mut StdRng::seed_from_u64(k));
        here.submit(1000 * k, k, net.params());
        there.submit(1000 * k, k, net.params());
        let a = here.poll().unwrap();
        let start = Instant::now();
        let b = loop {
            if let Some(b) = there.poll() {
                break b;
            }
            assert!(start.elapsed() < Duration::from_secs(30), "no answer from the evaluator");
            beat(&ports, false);
            std::thread::sleep(Duration::from_millis(2));
        };
        assert_eq!(a, b, "evaluation {k}");
        assert_eq!(a.returns.len(), 5);
    }
    let net = Mlp::new(layout.clone(), &mut StdRng::seed_from_u64(42));
    beat(&ports, false);
    assert_eq!(here.final_returns(&net, 9), there.final_returns(&net, 9), "the final evaluation");
    assert_eq!((here.done(), there.done()), (3, 3));
    // The run ends: stop, then silence; the evaluator exits by itself.
    beat(&ports, true);
    let report = evaluator.join().unwrap();
    assert_eq!((report.evaluations, report.episodes, report.refused), (4, 20, 0));
}
