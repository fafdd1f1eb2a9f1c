//! An actor's ports: transitions out, control and weights in.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample_mut::SampleMut;

use crate::error::{ipc, TransportError};
use crate::names::{leaf, Names};
use crate::node::*;
use crate::wire::{Control, TransitionBatch, WeightsHeader, WireConfig, PROTOCOL_VERSION};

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
    pub(crate) weights: Subscriber<Svc, [f32], WeightsHeader>,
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
    pub fn push(&mut self, t: &shared::transition::Transition) -> Result<usize, TransportError> {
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

/// A reader's weights and control subscribers (an actor's, or a bridge's).
pub(crate) fn open_readers(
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
