//! Evaluation outside the learner: the learner's [`EvalClient`] asks for greedy
//! evaluations on `eval-requests` (the policy's parameters with an
//! [`EvalRequest`]), and an evaluator process, which holds the env, plays them and
//! answers on `eval-results` ([`EvalReturns`]); [`EvalServer`] is its side.
//!
//! Requests are a latest-value service (history 1): an evaluator that connects after
//! a request went out gets it at once, and one that restarts after a kill gets the
//! request in flight again. Only plain numbers and the parameters cross, so the
//! evaluator can be any process that speaks these two services (the next issue's
//! Python evaluator too).

use std::time::Duration;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use crate::error::{ipc, TransportError};
use crate::names::{leaf, Names};
use crate::node::*;
use crate::wire::{Control, EvalRequest, EvalReturns, WireConfig, MAX_EVAL_EPISODES, PROTOCOL_VERSION};

/// Evaluator processes one run may have at once.
const MAX_EVALUATORS: usize = 4;

/// Answers queued for the learner before it reads them.
const RESULTS_BUFFER: usize = 8;

/// The `eval-requests` service: parameters with an [`EvalRequest`], newest kept.
fn requests_service(
    node: &Node<Svc>,
    names: &Names,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [f32], EvalRequest>, TransportError> {
    latest_qos(
        node.service_builder(&names.service(leaf::EVAL_REQUESTS)?)
            .publish_subscribe::<[f32]>()
            .user_header::<EvalRequest>(),
        MAX_EVALUATORS,
    )
    .open_or_create()
    .map_err(ipc("open eval-requests service"))
}

/// The `eval-results` service: every answer queued for the learner.
fn results_service(
    node: &Node<Svc>,
    names: &Names,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, EvalReturns, ()>, TransportError> {
    node.service_builder(&names.service(leaf::EVAL_RESULTS)?)
        .publish_subscribe::<EvalReturns>()
        .subscriber_max_buffer_size(RESULTS_BUFFER)
        .max_publishers(MAX_EVALUATORS)
        .max_subscribers(1)
        .max_nodes(MAX_EVALUATORS + 2)
        .open_or_create()
        .map_err(ipc("open eval-results service"))
}

/// The learner's side: asks for evaluations and takes the answers.
pub struct EvalClient {
    _node: Node<Svc>,
    requests: Publisher<Svc, [f32], EvalRequest>,
    results: Subscriber<Svc, EvalReturns, ()>,
    requests_factory: iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [f32], EvalRequest>,
    /// Calls of [`Self::result`] since connections were last updated.
    polls: std::cell::Cell<u32>,
}

/// Every this many looks for an answer, the requests publisher connects evaluators
/// that joined since (they get the newest request then, from its history).
const CONNECT_EVERY: u32 = 64;

impl std::fmt::Debug for EvalClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("EvalClient")
    }
}

impl EvalClient {
    /// The learner's evaluation ports of `names`' run, for policies of `num_params` floats.
    pub fn create(names: &Names, num_params: usize) -> Result<Self, TransportError> {
        let (node, _) = node(&format!("{}eval-client", names.node_prefix()))?;
        let requests_factory = requests_service(&node, names)?;
        let requests = requests_factory
            .publisher_builder()
            .initial_max_slice_len(num_params.max(1))
            .create()
            .map_err(ipc("create eval-requests publisher"))?;
        let results = results_service(&node, names)?
            .subscriber_builder()
            .create()
            .map_err(ipc("create eval-results subscriber"))?;
        Ok(Self { _node: node, requests, results, requests_factory, polls: std::cell::Cell::new(0) })
    }

    /// Asks for an evaluation of `params` (kept as the newest request, so an evaluator
    /// that connects later gets it).
    pub fn request(&self, header: &EvalRequest, params: &[f32]) -> Result<(), TransportError> {
        let mut sample = self.requests.loan_slice_uninit(params.len()).map_err(ipc("loan eval request"))?;
        *sample.user_header_mut() = *header;
        sample.write_from_slice(params).send().map_err(ipc("send eval request"))?;
        Ok(())
    }

    /// Evaluator processes connected now.
    pub fn evaluators(&self) -> usize {
        self.requests_factory.dynamic_config().number_of_subscribers()
    }

    /// The next answer that came, if any (untrusted: check it with [`EvalReturns::returns`]).
    pub fn result(&self) -> Result<Option<EvalReturns>, TransportError> {
        let n = self.polls.get() + 1;
        self.polls.set(n % CONNECT_EVERY);
        if n == CONNECT_EVERY {
            self.requests.update_connections().map_err(ipc("connect evaluators"))?;
        }
        Ok(self.results.receive().map_err(ipc("receive eval result"))?.map(|s| *s.payload()))
    }
}

/// An evaluator process's side: the run's config and control, the requests in, the
/// answers out.
pub struct EvalServer {
    _node: Node<Svc>,
    term: TermFlag,
    requests: Subscriber<Svc, [f32], EvalRequest>,
    results: Publisher<Svc, EvalReturns, ()>,
    control: Subscriber<Svc, Control, ()>,
    last_control: Option<Control>,
}

impl std::fmt::Debug for EvalServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("EvalServer")
    }
}

impl EvalServer {
    /// Waits up to `timeout` for the learner of `names`' run, then opens the evaluation
    /// ports and returns the run's config.
    pub fn open(names: &Names, timeout: Duration) -> Result<(Self, WireConfig), TransportError> {
        let (node, term) = node(&format!("{}evaluator", names.node_prefix()))?;
        let (config_sub, config) = wait_for_config(&node, &term, names, timeout)?;
        if config.protocol != PROTOCOL_VERSION {
            return Err(TransportError::Protocol { ours: PROTOCOL_VERSION, theirs: config.protocol });
        }
        let requests = requests_service(&node, names)?
            .subscriber_builder()
            .create()
            .map_err(ipc("create eval-requests subscriber"))?;
        let results = results_service(&node, names)?
            .publisher_builder()
            .create()
            .map_err(ipc("create eval-results publisher"))?;
        let control = crate::actor_ports::open_control(&node, names)?;
        drop(config_sub);
        Ok((Self { _node: node, term, requests, results, control, last_control: None }, config))
    }

    /// The newest request that came since the last look, with a copy of its parameters.
    pub fn request(&self) -> Result<Option<(EvalRequest, Vec<f32>)>, TransportError> {
        let mut newest = None;
        while let Some(s) = self.requests.receive().map_err(ipc("receive eval request"))? {
            newest = Some((*s.user_header(), s.payload().to_vec()));
        }
        Ok(newest)
    }

    /// Answers request `req` with `returns` (at most [`MAX_EVAL_EPISODES`] are sent).
    pub fn answer(&self, req: &EvalRequest, returns: &[f32]) -> Result<(), TransportError> {
        let mut r = EvalReturns { id: req.id, learner: req.learner, ..EvalReturns::default() };
        let n = returns.len().min(MAX_EVAL_EPISODES);
        r.returns[..n].copy_from_slice(&returns[..n]);
        r.count = n as u32;
        self.results.send_copy(r).map_err(ipc("send eval result"))?;
        Ok(())
    }

    /// The newest control message (the last one seen if nothing new arrived).
    pub fn control(&mut self) -> Result<Option<Control>, TransportError> {
        if let Some(c) = newest_control(&self.control)? {
            self.last_control = Some(c);
        }
        Ok(self.last_control)
    }

    /// Whether SIGINT or SIGTERM arrived.
    pub fn termination_requested(&self) -> bool {
        self.term.raised()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learner_ports::{Capacity, LearnerPorts};
    use crate::wire::Plain;

    /// A request reaches an evaluator that connects after it went out (history), the
    /// answer comes back with the request's id, and a forged count or a NaN return
    /// reads as no returns.
    #[test]
    fn a_late_evaluator_gets_the_request_and_its_answer_comes_back() {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
        let names = Names::new(&format!("eval-{}-{nanos}", std::process::id())).unwrap();
        let learner =
            LearnerPorts::create(&names, Capacity { actors: 1, num_params: 8, batches_in_flight: 4 }).unwrap();
        let mut cfg = WireConfig::read_from(&[0; std::mem::size_of::<WireConfig>()]).unwrap();
        cfg.protocol = PROTOCOL_VERSION;
        learner.publish_config(&cfg).unwrap();
        learner.publish_control(&Control::default()).unwrap();
        let client = EvalClient::create(&names, 8).unwrap();
        assert_eq!(client.evaluators(), 0);
        let req =
            EvalRequest { protocol: PROTOCOL_VERSION, episodes: 3, id: 7, seed: 11, learner: 5, ..Default::default() };
        client.request(&req, &[0.5; 8]).unwrap();
        let names2 = names.clone();
        let evaluator = std::thread::spawn(move || {
            let (server, _) = EvalServer::open(&names2, Duration::from_secs(5)).unwrap();
            let got = loop {
                if let Some(r) = server.request().unwrap() {
                    break r;
                }
                std::thread::sleep(Duration::from_millis(5));
            };
            server.answer(&got.0, &[1.0, 2.0, 3.0]).unwrap();
            got
        });
        let start = std::time::Instant::now();
        let answer = loop {
            learner.serve_late_joiners().unwrap();
            if let Some(a) = client.result().unwrap() {
                break a;
            }
            assert!(start.elapsed() < Duration::from_secs(10), "no answer");
            std::thread::sleep(Duration::from_millis(5));
        };
        let (got, params) = evaluator.join().unwrap();
        assert_eq!((got, params), (req, vec![0.5; 8]));
        assert_eq!((answer.id, answer.learner, answer.returns()), (7, 5, Some(&[1.0f32, 2.0, 3.0][..])));
        assert_eq!(EvalReturns { count: 300, ..answer }.returns(), None);
        let mut nan = answer;
        nan.returns[1] = f32::NAN;
        assert_eq!(nan.returns(), None);
    }
}
