//! The learner's ports: it creates every service of the run.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use crate::error::{ipc, TransportError};
use crate::names::{leaf, Names};
use crate::node::*;
use crate::wire::{Batch, BatchHeader, Control, WeightsHeader, WireConfig, PROTOCOL_VERSION};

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

/// Rounds over the ready slots between reads of the notifications (a system call,
/// about 5 µs here: reading them every round cost the learner 0.07 core at 2 actors).
pub const EVENTS_ROUNDS: u32 = 16;

/// Rounds over the ready slots between looks at every slot.
pub const SWEEP_ROUNDS: u32 = 64;

// Every slot has its bit in `LearnerPorts::ready` (actor counts are checked against MAX_ACTORS).
const _: () = assert!(crate::wire::MAX_ACTORS + 4 <= 128);

/// Marks slot `id` in `ready` (an event id beyond the slots, which only a foreign
/// notifier could send, is ignored).
fn mark(ready: &mut u128, id: usize, slots: usize) {
    if id < slots.min(128) {
        *ready |= 1u128 << id;
    }
}

/// The learner's ports.
pub struct LearnerPorts {
    /// Owns the ports' lifetime in iceoryx2 (dropping it deregisters this process).
    _node: Node<Svc>,
    term: TermFlag,
    transitions: Vec<Subscriber<Svc, [u64], BatchHeader>>,
    next: std::cell::Cell<usize>,
    /// Slots to read first (bit `i`: `transitions/<i>`): those that woke the learner
    /// (their event id) or last gave a batch. Slots ≤ `MAX_ACTORS + 4` fit in 128 bits.
    ready: std::cell::Cell<u128>,
    /// Batches taken since the round over the ready slots began.
    taken: std::cell::Cell<u32>,
    /// Rounds so far.
    rounds: std::cell::Cell<u32>,
    transitions_ev: Listener<Svc>,
    weights: Publisher<Svc, [f32], WeightsHeader>,
    config: Publisher<Svc, WireConfig, ()>,
    control: Publisher<Svc, Control, ()>,
    control_ev: Vec<Notifier<Svc>>,
    status: Publisher<Svc, crate::status::RunStatus, ()>,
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
                    .publish_subscribe::<[u64]>()
                    .user_header::<BatchHeader>()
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
        // Every subscriber may hold its samples in place: the publisher's pool is sized for it.
        .subscriber_max_borrowed_samples(crate::actor_ports::WEIGHTS_MAX_BORROWED)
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
        let status = crate::status::status_service(&node, names)?
            .publisher_builder()
            .create()
            .map_err(ipc("create status publisher"))?;
        Ok(Self {
            status,
            _node: node,
            term,
            transitions,
            next: std::cell::Cell::new(0),
            ready: std::cell::Cell::new(0),
            taken: std::cell::Cell::new(0),
            rounds: std::cell::Cell::new(0),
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
            publish_ns: shared::sys::monotonic_ns(),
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

    /// Publishes the run's status for viewers (`learner top`); a copy of a few KB.
    pub fn publish_status(&self, status: &crate::status::RunStatus) -> Result<(), TransportError> {
        self.status.send_copy(*status).map_err(ipc("publish status"))?;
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
    /// (`transitions/<i>`) it came on (read in place from shared memory). Returns
    /// whether there was one.
    ///
    /// The slots known to have data are read in turn: those whose actor woke the
    /// learner (the notifier's event id is its slot) or that gave the last batches.
    /// A ready slot found empty is dropped from the set. After each round over the
    /// ready slots: every [`EVENTS_ROUNDS`] rounds the notifications are read (without
    /// blocking), so a slot that woke the learner joins within that many rounds, and
    /// every [`SWEEP_ROUNDS`] rounds every slot is looked at; when no ready slot has a
    /// batch, the notifications are read and then every slot is polled in turn. So
    /// a batch sent without a wake is never left behind, no sender starves the
    /// others, and idle or unused slots cost next to nothing while data flows.
    pub fn receive(&self, f: impl FnOnce(usize, Batch<'_>)) -> Result<bool, TransportError> {
        let mut f = Some(f);
        if self.taken.get() >= self.ready.get().count_ones().max(1) {
            self.end_round()?;
        }
        if self.ready.get() != 0 && self.poll(false, &mut f)? {
            return Ok(true);
        }
        self.take_events()?;
        if self.ready.get() != 0 && self.poll(false, &mut f)? {
            return Ok(true);
        }
        self.poll(true, &mut f)
    }

    /// A round over the ready slots is over: every [`EVENTS_ROUNDS`] rounds the slots
    /// that woke the learner since join them, and every [`SWEEP_ROUNDS`] rounds every
    /// slot that holds a batch.
    fn end_round(&self) -> Result<(), TransportError> {
        self.taken.set(0);
        let rounds = self.rounds.get().wrapping_add(1);
        self.rounds.set(rounds);
        if rounds.is_multiple_of(EVENTS_ROUNDS) {
            self.take_events()?;
        }
        if rounds.is_multiple_of(SWEEP_ROUNDS) {
            let mut ready = self.ready.get();
            for (i, sub) in self.transitions.iter().enumerate() {
                if sub.has_samples().map_err(ipc("look at transitions"))? {
                    ready |= 1u128 << i;
                }
            }
            self.ready.set(ready);
        }
        Ok(())
    }

    /// One turn over the ready slots (`all`: over every slot), from the one after
    /// the last read: hands the first batch found to `f`.
    fn poll(&self, all: bool, f: &mut Option<impl FnOnce(usize, Batch<'_>)>) -> Result<bool, TransportError> {
        let n = self.transitions.len();
        for k in 0..n {
            let i = (self.next.get() + k) % n;
            let bit = 1u128 << i;
            if !all && self.ready.get() & bit == 0 {
                continue;
            }
            if let Some(sample) = self.transitions[i].receive().map_err(ipc("receive transitions"))? {
                self.next.set((i + 1) % n);
                self.taken.set(self.taken.get() + 1);
                self.ready.set(self.ready.get() | bit);
                if let Some(f) = f.take() {
                    f(i, Batch { header: sample.user_header(), records: sample.payload() });
                }
                return Ok(true);
            }
            self.ready.set(self.ready.get() & !bit);
        }
        Ok(false)
    }

    /// Reads the queued notifications without blocking and marks their slots ready.
    fn take_events(&self) -> Result<(), TransportError> {
        let mut ready = self.ready.get();
        let slots = self.transitions.len();
        self.transitions_ev
            .try_wait(|a| mark(&mut ready, a.id.as_value(), slots))
            .map_err(ipc("read transitions events"))?;
        self.ready.set(ready);
        Ok(())
    }

    /// Blocks until an actor signals new data or `timeout` passes (no CPU while
    /// waiting); the slots that signalled are read first by [`Self::receive`].
    pub fn wait_for_data(&self, timeout: Duration) -> Result<(), TransportError> {
        let slots = self.transitions.len();
        let mut ready = self.ready.get();
        let woke = self.transitions_ev.timed_wait(|a| mark(&mut ready, a.id.as_value(), slots), timeout);
        self.ready.set(ready);
        if let Err(e) = woke {
            // A signal interrupts the wait; the caller sees it in `termination_requested`.
            return if self.term.raised() { Ok(()) } else { Err(ipc("wait for transitions")(e)) };
        }
        // Several notifications may be queued; take them all so the next wait blocks.
        self.take_events()
    }

    /// Delivers the latest config, weights and control (history) to actors that
    /// connected since the last call. Call it periodically.
    pub fn serve_late_joiners(&self) -> Result<(), TransportError> {
        self.config.update_connections().map_err(ipc("connect config subscribers"))?;
        self.weights.update_connections().map_err(ipc("connect weights subscribers"))?;
        self.control.update_connections().map_err(ipc("connect control subscribers"))?;
        self.status.update_connections().map_err(ipc("connect status subscribers"))?;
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
