//! The iceoryx2 transport: service names, QoS and the two process-side bundles of
//! ports, [`LearnerPorts`] and [`ActorPorts`]. Role logic sees only the small
//! methods here, never iceoryx2 types.
//!
//! Flow control is by credit: an actor may have at most `window` transitions sent
//! beyond the highest `sent_total` the learner has acknowledged in [`Control`].
//! The learner takes transitions in only as fast as its replay ratio allows, so
//! fast actors block (on the `control-ev` event, using no CPU) instead of
//! overrunning the queue: nothing is dropped by design, and the subscriber buffer is
//! sized so every actor's whole window fits.

use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample_mut::SampleMut;

use crate::wire::{Control, TransitionBatch, WeightsHeader, WireConfig, PROTOCOL_VERSION};

type Svc = ipc::Service;

/// Transport failures, each naming what was being done.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// An iceoryx2 call failed.
    #[error("iceoryx2: {what}: {detail}")]
    Ipc {
        /// The operation.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// No learner published a config for this run id in time.
    #[error("no learner for run id {run_id:?} within {waited:.1?}: start `learner train --run-id {run_id}` first, or check the run id (last attempt: {last})")]
    NoLearner {
        /// The run id.
        run_id: String,
        /// How long the actor waited.
        waited: Duration,
        /// What the last attempt to open the learner's services said.
        last: String,
    },
    /// The peer speaks another protocol version.
    #[error("protocol version mismatch: this actor speaks {ours}, the learner {theirs}")]
    Protocol {
        /// Ours.
        ours: u32,
        /// Theirs.
        theirs: u32,
    },
    /// The run id cannot be part of a service name.
    #[error("invalid run id {0:?}: use 1 to 64 letters, digits, '-' or '_'")]
    RunId(String),
    /// A live learner already serves the run id.
    #[error("another learner is serving run id {0:?}: use another --run-id, or stop that learner")]
    LearnerExists(String),
    /// SIGINT or SIGTERM arrived while waiting.
    #[error("interrupted by a termination signal")]
    Interrupted,
}

fn ipc<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> TransportError {
    let what = what.into();
    move |e| TransportError::Ipc { what, detail: format!("{e:?}") }
}

/// Service names of one run: `zcdqn/<run id>/<leaf>`.
#[derive(Debug, Clone)]
pub struct Names {
    run_id: String,
}

/// Leaf names of the services.
pub mod leaf {
    /// Transition batches, actor `i` → learner, under `transitions/<i>`.
    pub const TRANSITIONS: &str = "transitions";
    /// Actors notify the learner after sending.
    pub const TRANSITIONS_EV: &str = "transitions-ev";
    /// Weights, learner → actors.
    pub const WEIGHTS: &str = "weights";
    /// Run config, learner → actors.
    pub const CONFIG: &str = "config";
    /// Credits, stop and heartbeat, learner → actors.
    pub const CONTROL: &str = "control";
    /// The learner wakes a blocked actor: `control-ev/<actor index>`, one per actor,
    /// so handing one actor credit does not wake them all.
    pub const CONTROL_EV: &str = "control-ev";
}

impl Names {
    /// Names for `run_id` (letters, digits, `-`, `_`; 1–64 characters).
    pub fn new(run_id: &str) -> Result<Self, TransportError> {
        let ok = !run_id.is_empty()
            && run_id.len() <= 64
            && run_id.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !ok {
            return Err(TransportError::RunId(run_id.to_string()));
        }
        Ok(Self { run_id: run_id.to_string() })
    }

    /// The run id.
    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    /// Prefix of this run's node names: `zcdqn/<run id>/`.
    pub fn node_prefix(&self) -> String {
        format!("zcdqn/{}/", self.run_id)
    }

    /// Full service name of `leaf`.
    pub fn service(&self, leaf: &str) -> Result<ServiceName, TransportError> {
        let s = format!("zcdqn/{}/{leaf}", self.run_id);
        ServiceName::new(&s).map_err(ipc(format!("service name {s}")))
    }
}

/// A fresh random run id (16 hex digits from the OS RNG).
pub fn random_run_id() -> String {
    format!("{:016x}", rand::random::<u64>())
}

/// Set by SIGINT or SIGTERM. iceoryx2's own handler hands a signal to whichever
/// call asks first (and forgets it), so this process keeps its own flag instead.
#[derive(Debug, Clone)]
struct TermFlag(std::sync::Arc<std::sync::atomic::AtomicBool>);

impl TermFlag {
    fn register() -> Result<Self, TransportError> {
        let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, flag.clone()).map_err(ipc("install signal handler"))?;
        }
        Ok(Self(flag))
    }

    fn raised(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }
}

fn node(name: &str) -> Result<(Node<Svc>, TermFlag), TransportError> {
    // iceoryx2 warns on every start that no config file exists; errors still show.
    set_log_level(LogLevel::Error);
    let name = NodeName::new(name).map_err(ipc("node name"))?;
    let node = NodeBuilder::new()
        .name(&name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(ipc("create node"))?;
    let term = TermFlag::register()?;
    // Creating a node already removes resources of dead nodes; do it explicitly too,
    // so a crashed earlier run never blocks this one.
    node.try_cleanup_dead_nodes();
    Ok((node, term))
}

/// Removes the shared-memory files and service entries processes that died (e.g.
/// killed with SIGKILL) left behind; returns how many dead processes were cleaned.
/// Live runs are not touched.
pub fn cleanup_dead_processes() -> Result<u64, TransportError> {
    let (node, _) = node("cleanup")?;
    Ok(node.try_cleanup_dead_nodes().cleanups)
}

/// A process of this machine's iceoryx2 world found dead and cleaned up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeadProcess {
    /// Its node name (`zcdqn/<run id>/actor-<i>` for an actor of this project).
    pub name: String,
    /// Its process id.
    pub pid: i32,
}

impl DeadProcess {
    /// The actor index, if this was an actor of run `names`.
    pub fn actor_of(&self, names: &Names) -> Option<u32> {
        self.name.strip_prefix(&names.node_prefix())?.strip_prefix("actor-")?.parse().ok()
    }
}

/// Lists the dead nodes, removes their resources and returns those removed (one whose
/// removal failed, e.g. while another process cleans it, is left for the next call).
fn cleanup_listing_dead() -> Vec<DeadProcess> {
    let mut dead = Vec::new();
    let _ = Node::<Svc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            let (name, pid) = view
                .details()
                .as_ref()
                .map_or((String::new(), 0), |d| (d.name().as_str().to_string(), d.process_id().value()));
            if view.try_remove_stale_resources().is_ok() {
                dead.push(DeadProcess { name, pid });
            }
        }
        CallbackProgression::Continue
    });
    dead
}

/// What the learner adds when an existing service of its run id does not fit it.
const EXISTING: &str = " (if this run id's services still exist, held by actors of an earlier learner that wait for \
                        it with --wait-for-learner, they were made for that learner's --actors and --window: use \
                        the same values, or stop those actors)";

/// Sizes the learner creates services with.
#[derive(Debug, Clone, Copy)]
pub struct Capacity {
    /// Actors expected (ports are sized for a few more, so restarted actors fit).
    pub actors: usize,
    /// Floats in the parameter slice.
    pub num_params: usize,
    /// Batch samples one actor can have in flight.
    pub batches_in_flight: usize,
}

impl Capacity {
    /// Actor slots (`transitions/<i>` services): the expected actors and 4 more.
    pub fn slots(&self) -> usize {
        self.actors + 4
    }
}

/// The learner's ports.
pub struct LearnerPorts {
    /// Owns the ports' lifetime in iceoryx2 (dropping it deregisters this process).
    _node: Node<Svc>,
    term: TermFlag,
    transitions: Vec<Subscriber<Svc, TransitionBatch, ()>>,
    next: std::cell::Cell<usize>,
    transitions_ev: Listener<Svc>,
    weights: Publisher<Svc, [f32], WeightsHeader>,
    config: Publisher<Svc, WireConfig, ()>,
    control: Publisher<Svc, Control, ()>,
    control_ev: Vec<Notifier<Svc>>,
}

impl std::fmt::Debug for LearnerPorts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LearnerPorts")
    }
}

impl LearnerPorts {
    /// Creates (or opens) every service of the run. Fails if a live learner already
    /// serves this run id.
    ///
    /// The services may still exist: actors that wait for their learner to return
    /// (`--wait-for-learner`) hold them after a learner was killed, and the dead-node
    /// cleanup each new node runs has removed the dead learner's ports. So they are
    /// opened or created, and a publisher already on the config service means a live
    /// learner. When another process is cleaning the same dead nodes concurrently,
    /// opening can fail while their files are half gone, so it is tried a few times
    /// (about a second in all) before giving up.
    pub fn create(names: &Names, cap: Capacity) -> Result<Self, TransportError> {
        const ATTEMPTS: u32 = 5;
        let mut attempt = 1;
        loop {
            match Self::try_create(names, cap) {
                Ok(ports) => return Ok(ports),
                Err(e) if attempt >= ATTEMPTS => return Err(e),
                Err(_) => std::thread::sleep(Duration::from_millis(200)),
            }
            attempt += 1;
        }
    }

    fn try_create(names: &Names, cap: Capacity) -> Result<Self, TransportError> {
        let (node, term) = node(&format!("{}learner", names.node_prefix()))?;
        let ports = cap.slots();
        // A live learner publishes the config: check that first, before taking any port.
        let config = latest_value_service::<WireConfig>(&node, names, leaf::CONFIG, ports)?;
        if config.dynamic_config().number_of_publishers() > 0 {
            return Err(TransportError::LearnerExists(names.run_id().to_string()));
        }
        let config = config.publisher_builder().create().map_err(ipc("create config publisher"))?;
        // One transitions service per actor index, read round-robin, so a busy actor
        // cannot starve the others (a subscriber drains its publishers in a fixed order).
        let transitions = (0..ports)
            .map(|i| {
                node.service_builder(&names.service(&format!("{}/{i}", leaf::TRANSITIONS))?)
                    .publish_subscribe::<TransitionBatch>()
                    .enable_safe_overflow(false)
                    .subscriber_max_buffer_size(cap.batches_in_flight)
                    .max_publishers(2)
                    .max_subscribers(1)
                    .max_nodes(4)
                    .open_or_create()
                    .map_err(ipc(format!("open transitions service{EXISTING}")))?
                    .subscriber_builder()
                    .buffer_size(cap.batches_in_flight)
                    .create()
                    .map_err(ipc("create transitions subscriber"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let transitions_ev = event(&node, names, leaf::TRANSITIONS_EV, ports)?
            .listener_builder()
            .create()
            .map_err(ipc("create transitions listener"))?;
        let weights = latest_qos(
            node.service_builder(&names.service(leaf::WEIGHTS)?)
                .publish_subscribe::<[f32]>()
                .user_header::<WeightsHeader>(),
            ports,
        )
        .open_or_create()
        .map_err(ipc(format!("open weights service{EXISTING}")))?
        .publisher_builder()
        .initial_max_slice_len(cap.num_params)
        .create()
        .map_err(ipc("create weights publisher"))?;
        let control = latest_value_service::<Control>(&node, names, leaf::CONTROL, ports)?
            .publisher_builder()
            .create()
            .map_err(ipc("create control publisher"))?;
        let control_ev = (0..ports)
            .map(|i| {
                event(&node, names, &format!("{}/{i}", leaf::CONTROL_EV), 2)?
                    .notifier_builder()
                    .create()
                    .map_err(ipc("create control notifier"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            _node: node,
            term,
            transitions,
            next: std::cell::Cell::new(0),
            transitions_ev,
            weights,
            config,
            control,
            control_ev,
        })
    }

    /// Publishes the run config (kept as history for late actors).
    pub fn publish_config(&self, cfg: &WireConfig) -> Result<(), TransportError> {
        self.config.send_copy(*cfg).map_err(ipc("publish config"))?;
        Ok(())
    }

    /// Publishes the weights: one copy into shared memory.
    pub fn publish_weights(&self, version: u64, fingerprint: u64, params: &[f32]) -> Result<(), TransportError> {
        let header = WeightsHeader {
            protocol: PROTOCOL_VERSION,
            _pad: 0,
            version,
            fingerprint,
            len: params.len() as u64,
            publish_ns: crate::sys::monotonic_ns(),
        };
        self.republish_weights(&header, params)
    }

    /// Publishes weights under a header made elsewhere (a bridge passes the learner's
    /// on unchanged, publish time included).
    pub fn republish_weights(&self, header: &WeightsHeader, params: &[f32]) -> Result<(), TransportError> {
        let mut sample = self.weights.loan_slice_uninit(params.len()).map_err(ipc("loan weights"))?;
        *sample.user_header_mut() = *header;
        let sample = sample.write_from_slice(params);
        sample.send().map_err(ipc("send weights"))?;
        Ok(())
    }

    /// Publishes `control` (actors read it when they next look; see [`Self::wake_actor`]).
    pub fn publish_control(&self, control: &Control) -> Result<(), TransportError> {
        self.control.send_copy(*control).map_err(ipc("publish control"))?;
        Ok(())
    }

    /// Wakes actor `index` if it is blocked for credit, so it looks at control and weights now.
    pub fn wake_actor(&self, index: usize) -> Result<(), TransportError> {
        if let Some(n) = self.control_ev.get(index) {
            n.notify().map_err(ipc("notify control"))?;
        }
        Ok(())
    }

    /// Wakes every actor (stop, new weights).
    pub fn wake_actors(&self) -> Result<(), TransportError> {
        (0..self.control_ev.len()).try_for_each(|i| self.wake_actor(i))
    }

    /// Hands the next batch sample, if any, to `f` with the index of the actor slot
    /// (`transitions/<i>`) it came on (read in place from shared memory), taking
    /// actors in turn. Returns whether there was one.
    pub fn receive(&self, f: impl FnOnce(usize, &TransitionBatch)) -> Result<bool, TransportError> {
        let n = self.transitions.len();
        for k in 0..n {
            let i = (self.next.get() + k) % n;
            if let Some(sample) = self.transitions[i].receive().map_err(ipc("receive transitions"))? {
                self.next.set((i + 1) % n);
                f(i, sample.payload());
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// Blocks until an actor signals new data or `timeout` passes (no CPU while waiting).
    pub fn wait_for_data(&self, timeout: Duration) -> Result<(), TransportError> {
        if let Err(e) = self.transitions_ev.timed_wait(|_| {}, timeout) {
            // A signal interrupts the wait; the caller sees it in `termination_requested`.
            return if self.term.raised() { Ok(()) } else { Err(ipc("wait for transitions")(e)) };
        }
        // Several notifications may be queued; take them all so the next wait blocks.
        self.transitions_ev.try_wait(|_| {}).map_err(ipc("drain transitions events"))?;
        Ok(())
    }

    /// Delivers the latest config, weights and control (history) to actors that
    /// connected since the last call. Call it periodically.
    pub fn serve_late_joiners(&self) -> Result<(), TransportError> {
        self.config.update_connections().map_err(ipc("connect config subscribers"))?;
        self.weights.update_connections().map_err(ipc("connect weights subscribers"))?;
        self.control.update_connections().map_err(ipc("connect control subscribers"))?;
        Ok(())
    }

    /// Whether SIGINT or SIGTERM arrived.
    pub fn termination_requested(&self) -> bool {
        self.term.raised()
    }

    /// Removes resources of dead processes (of any run: they are dead); returns them.
    pub fn cleanup_dead_nodes(&self) -> Vec<DeadProcess> {
        cleanup_listing_dead()
    }
}

fn event(
    node: &Node<Svc>,
    names: &Names,
    name: &str,
    ports: usize,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, TransportError> {
    node.service_builder(&names.service(name)?)
        .event()
        .max_notifiers(ports)
        .max_listeners(ports)
        .max_nodes(ports + 4)
        .open_or_create()
        .map_err(ipc(format!("open event service {name}{EXISTING}")))
}

/// The QoS every latest-value service (config, control, weights) uses: history 1 so
/// late joiners get the newest sample, buffer 1 so slow readers see only the newest,
/// one publisher. The learner creates with `ports` readers; actors open with `ports = 1`,
/// which only states a minimum.
fn latest_qos<P: std::fmt::Debug + IceoryxSend + ?Sized, H: std::fmt::Debug + ZeroCopySend>(
    b: iceoryx2::service::builder::publish_subscribe::Builder<P, H, Svc>,
    ports: usize,
) -> iceoryx2::service::builder::publish_subscribe::Builder<P, H, Svc> {
    b.history_size(1).subscriber_max_buffer_size(1).max_publishers(1).max_subscribers(ports).max_nodes(ports + 4)
}

fn latest_value_service<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<Svc>,
    names: &Names,
    name: &str,
    ports: usize,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>, TransportError> {
    latest_qos(node.service_builder(&names.service(name)?).publish_subscribe::<T>(), ports)
        .open_or_create()
        .map_err(ipc(format!("open {name} service{EXISTING}")))
}

/// An actor's ports, in two parts so the transition sink and the weight source
/// can be borrowed apart.
#[derive(Debug)]
pub struct ActorPorts {
    /// Transitions out, control in.
    pub link: ActorLink,
    /// Weights in.
    pub weights: WeightPorts,
}

/// What [`ActorLink::send`] writes into a batch's header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BatchHeader {
    /// The actor's index.
    pub actor: u32,
    /// The actor process's incarnation id.
    pub incarnation: u64,
    /// Batch sequence number within the incarnation.
    pub seq: u64,
    /// Transitions sent by the incarnation including this batch.
    pub sent_total: u64,
    /// `BATCH_*` flags.
    pub flags: u32,
}

/// An actor's transition publisher and its view of the learner's control messages.
pub struct ActorLink {
    /// Owns the ports' lifetime in iceoryx2 (dropping it deregisters this process).
    _node: Node<Svc>,
    term: TermFlag,
    control: Subscriber<Svc, Control, ()>,
    control_ev: Listener<Svc>,
    transitions: Publisher<Svc, TransitionBatch, ()>,
    transitions_ev: Notifier<Svc>,
    pending: Option<SampleMut<Svc, TransitionBatch, ()>>,
    last_control: Option<Control>,
}

impl std::fmt::Debug for ActorLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ActorLink")
    }
}

/// An actor's weights subscriber.
pub struct WeightPorts {
    weights: Subscriber<Svc, [f32], WeightsHeader>,
}

impl std::fmt::Debug for WeightPorts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("WeightPorts")
    }
}

impl WeightPorts {
    /// If newer weights than `current` arrived, hands the newest to `f` (in place in
    /// shared memory) and returns its version.
    pub fn poll_weights<E>(
        &mut self,
        current: Option<u64>,
        f: impl FnOnce(&WeightsHeader, &[f32]) -> Result<(), E>,
    ) -> Result<Option<u64>, E>
    where
        E: From<TransportError>,
    {
        let mut newest = None;
        while let Some(s) = self.weights.receive().map_err(ipc("receive weights"))? {
            newest = Some(s);
        }
        match newest {
            Some(s) if current.is_none_or(|c| s.user_header().version > c) => {
                let h = *s.user_header();
                f(&h, s.payload())?;
                Ok(Some(h.version))
            }
            _ => Ok(None),
        }
    }
}

impl ActorPorts {
    /// Waits up to `timeout` for the learner of `names`' run, then opens every port
    /// and returns the learner's config.
    pub fn open(names: &Names, index: u32, timeout: Duration) -> Result<(Self, WireConfig), TransportError> {
        let (node, term) = node(&format!("{}actor-{index}", names.node_prefix()))?;
        let (config_sub, config) = wait_for_config(&node, &term, names, timeout)?;
        let (weights, control) = open_readers(&node, names)?;
        let control_ev = node
            .service_builder(&names.service(&format!("{}/{index}", leaf::CONTROL_EV))?)
            .event()
            .max_notifiers(1)
            .max_listeners(1)
            .max_nodes(1)
            .open()
            .map_err(ipc("open control events"))?
            .listener_builder()
            .create()
            .map_err(ipc("create control listener"))?;
        let transitions = open_transitions_publisher(&node, names, index)?;
        let transitions_ev = open_transitions_notifier(&node, names)?;
        drop(config_sub);
        let link = ActorLink {
            _node: node,
            term,
            control,
            control_ev,
            transitions,
            transitions_ev,
            pending: None,
            last_control: None,
        };
        Ok((Self { link, weights }, config))
    }
}

impl ActorLink {
    /// The newest control message (the last one seen if nothing new arrived).
    pub fn control(&mut self) -> Result<Option<Control>, TransportError> {
        if let Some(c) = newest_control(&self.control)? {
            self.last_control = Some(c);
        }
        Ok(self.last_control)
    }

    /// Blocks until the learner publishes control or `timeout` passes.
    pub fn wait_for_control(&self, timeout: Duration) -> Result<(), TransportError> {
        if let Err(e) = self.control_ev.timed_wait(|_| {}, timeout) {
            return if self.term.raised() { Ok(()) } else { Err(ipc("wait for control")(e)) };
        }
        self.control_ev.try_wait(|_| {}).map_err(ipc("drain control events"))?;
        Ok(())
    }

    /// Appends `t` to the batch being written in shared memory (loaning one if
    /// needed); returns the number of transitions now in it.
    pub fn push(&mut self, t: &crate::transition::Transition) -> Result<usize, TransportError> {
        if self.pending.is_none() {
            self.pending = Some(self.transitions.loan().map_err(ipc("loan transition batch"))?);
        }
        // Just set above.
        let Some(sample) = self.pending.as_mut() else { unreachable!() };
        let b = sample.payload_mut();
        b.items[b.count as usize] = *t;
        b.count += 1;
        Ok(b.count as usize)
    }

    /// Sends the pending batch with this header; returns whether the learner got it
    /// (`false`: dropped). An empty final batch is loaned just to carry the header.
    pub fn send(&mut self, header: BatchHeader) -> Result<bool, TransportError> {
        let BatchHeader { actor, incarnation, seq, sent_total, flags } = header;
        let mut sample = match self.pending.take() {
            Some(s) => s,
            None => self.transitions.loan().map_err(ipc("loan transition batch"))?,
        };
        let b = sample.payload_mut();
        b.protocol = PROTOCOL_VERSION;
        b.actor = actor;
        b.seq = seq;
        b.sent_total = sent_total;
        b.incarnation = incarnation;
        b.flags = flags;
        let delivered = sample.send().map_err(ipc("send transition batch"))?;
        Ok(delivered > 0)
    }

    /// Wakes the learner if it is waiting for data ([`LearnerPorts::wait_for_data`]).
    pub fn wake_learner(&self) -> Result<(), TransportError> {
        self.transitions_ev.notify().map_err(ipc("notify transitions"))?;
        Ok(())
    }

    /// Whether SIGINT or SIGTERM arrived.
    pub fn termination_requested(&self) -> bool {
        self.term.raised()
    }
}

/// What a bridge on the learner's host reads: the learner's config, weights and
/// control, as one more reader beside the actors (no actor index, no credit).
pub struct LearnerView {
    _node: Node<Svc>,
    term: TermFlag,
    config: WireConfig,
    control: Subscriber<Svc, Control, ()>,
    /// Weights in.
    pub weights: WeightPorts,
}

impl std::fmt::Debug for LearnerView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LearnerView")
    }
}

impl LearnerView {
    /// Waits up to `timeout` for the learner of `names`' run, then subscribes to its
    /// config, weights and control.
    pub fn open(names: &Names, timeout: Duration) -> Result<Self, TransportError> {
        let (node, term) = node(&format!("{}bridge", names.node_prefix()))?;
        let (config_sub, config) = wait_for_config(&node, &term, names, timeout)?;
        drop(config_sub);
        let (weights, control) = open_readers(&node, names)?;
        Ok(Self { _node: node, term, config, control, weights })
    }

    /// The learner's config.
    pub fn config(&self) -> &WireConfig {
        &self.config
    }

    /// The newest control message published since the last call, if any.
    pub fn poll_control(&self) -> Result<Option<Control>, TransportError> {
        newest_control(&self.control)
    }

    /// Whether SIGINT or SIGTERM arrived.
    pub fn termination_requested(&self) -> bool {
        self.term.raised()
    }
}

/// A bridge's stand-in for one remote actor on the learner's host: it publishes that
/// actor's batches, byte for byte as they came, on `transitions/<index>`. Its node is
/// named like the actor's, so the learner reports the actor dead if the bridge dies.
pub struct BridgeSlot {
    _node: Node<Svc>,
    transitions: Publisher<Svc, TransitionBatch, ()>,
    transitions_ev: Notifier<Svc>,
}

impl std::fmt::Debug for BridgeSlot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("BridgeSlot")
    }
}

impl BridgeSlot {
    /// Opens actor slot `index` of the learner's run (the learner must be up).
    pub fn open(names: &Names, index: u32) -> Result<Self, TransportError> {
        let (node, _) = node(&format!("{}actor-{index}", names.node_prefix()))?;
        let transitions = open_transitions_publisher(&node, names, index)?;
        let transitions_ev = open_transitions_notifier(&node, names)?;
        Ok(Self { _node: node, transitions, transitions_ev })
    }

    /// Publishes `batch` unchanged; returns whether the learner got it.
    pub fn forward(&self, batch: &TransitionBatch) -> Result<bool, TransportError> {
        let sample = self.transitions.loan_uninit().map_err(ipc("loan transition batch"))?;
        let delivered = sample.write_payload(*batch).send().map_err(ipc("send transition batch"))?;
        Ok(delivered > 0)
    }

    /// Wakes the learner if it is waiting for data.
    pub fn wake_learner(&self) -> Result<(), TransportError> {
        self.transitions_ev.notify().map_err(ipc("notify transitions"))?;
        Ok(())
    }
}

/// The newest control message `sub` received since it was last drained, if any.
fn newest_control(sub: &Subscriber<Svc, Control, ()>) -> Result<Option<Control>, TransportError> {
    let mut newest = None;
    while let Some(s) = sub.receive().map_err(ipc("receive control"))? {
        newest = Some(*s.payload());
    }
    Ok(newest)
}

/// A reader's weights and control subscribers (an actor's, or a bridge's).
fn open_readers(
    node: &Node<Svc>,
    names: &Names,
) -> Result<(WeightPorts, Subscriber<Svc, Control, ()>), TransportError> {
    let weights = latest_qos(
        node.service_builder(&names.service(leaf::WEIGHTS)?)
            .publish_subscribe::<[f32]>()
            .user_header::<WeightsHeader>(),
        1,
    )
    .open()
    .map_err(ipc("open weights service"))?
    .subscriber_builder()
    .create()
    .map_err(ipc("create weights subscriber"))?;
    let control = latest_qos(node.service_builder(&names.service(leaf::CONTROL)?).publish_subscribe::<Control>(), 1)
        .open()
        .map_err(ipc("open control service"))?
        .subscriber_builder()
        .create()
        .map_err(ipc("create control subscriber"))?;
    Ok((WeightPorts { weights }, control))
}

fn open_transitions_publisher(
    node: &Node<Svc>,
    names: &Names,
    index: u32,
) -> Result<Publisher<Svc, TransitionBatch, ()>, TransportError> {
    let transitions = node
        .service_builder(&names.service(&format!("{}/{index}", leaf::TRANSITIONS))?)
        .publish_subscribe::<TransitionBatch>()
        .enable_safe_overflow(false)
        .subscriber_max_buffer_size(1)
        .max_publishers(1)
        .max_subscribers(1)
        .max_nodes(1)
        .open()
        .map_err(ipc(format!(
            "open transitions service of actor {index} (is --index below the learner's --actors + 4?)"
        )))?
        .publisher_builder()
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(ipc("create transitions publisher"))?;
    transitions.update_connections().map_err(ipc("connect transitions"))?;
    Ok(transitions)
}

fn open_transitions_notifier(node: &Node<Svc>, names: &Names) -> Result<Notifier<Svc>, TransportError> {
    node.service_builder(&names.service(leaf::TRANSITIONS_EV)?)
        .event()
        .max_notifiers(1)
        .max_listeners(1)
        .max_nodes(1)
        .open()
        .map_err(ipc("open transitions events"))?
        .notifier_builder()
        .create()
        .map_err(ipc("create transitions notifier"))
}

/// Waits up to `timeout` for the learner of `names`' run to publish its config;
/// returns the subscriber (drop it once every other port is open) and the config.
fn wait_for_config(
    node: &Node<Svc>,
    term: &TermFlag,
    names: &Names,
    timeout: Duration,
) -> Result<(Subscriber<Svc, WireConfig, ()>, WireConfig), TransportError> {
    let start = Instant::now();
    let mut last;
    let no_learner = |last: &str| TransportError::NoLearner {
        run_id: names.run_id().to_string(),
        waited: start.elapsed(),
        last: last.to_string(),
    };
    // The learner creates the services; until then `open` fails.
    let config_sub = loop {
        let svc =
            latest_qos(node.service_builder(&names.service(leaf::CONFIG)?).publish_subscribe::<WireConfig>(), 1).open();
        match svc {
            Ok(svc) => break svc.subscriber_builder().create().map_err(ipc("create config subscriber"))?,
            Err(e) => last = format!("{e:?}"),
        }
        if start.elapsed() >= timeout {
            return Err(no_learner(&last));
        }
        if term.raised() {
            return Err(TransportError::Interrupted);
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let config = loop {
        config_sub.update_connections().map_err(ipc("connect config"))?;
        if let Some(s) = config_sub.receive().map_err(ipc("receive config"))? {
            break *s.payload();
        }
        if start.elapsed() >= timeout {
            return Err(no_learner("the config service exists but holds no config"));
        }
        if term.raised() {
            return Err(TransportError::Interrupted);
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    if config.protocol != PROTOCOL_VERSION {
        return Err(TransportError::Protocol { ours: PROTOCOL_VERSION, theirs: config.protocol });
    }
    Ok((config_sub, config))
}
