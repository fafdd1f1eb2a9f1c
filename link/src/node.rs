//! What every role's ports share: the iceoryx2 node, the termination flag, dead-process
//! cleanup and the service builders (QoS in one place).

use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;

use crate::error::{ipc, TransportError};
use crate::names::{leaf, Names};
use crate::wire::{BatchHeader, Control, WireConfig, PROTOCOL_VERSION};

pub(crate) type Svc = ipc::Service;

/// Set by SIGINT or SIGTERM. iceoryx2's own handler hands a signal to whichever
/// call asks first (and forgets it), so this process keeps its own flag instead.
#[derive(Debug, Clone)]
pub(crate) struct TermFlag(std::sync::Arc<std::sync::atomic::AtomicBool>);

impl TermFlag {
    pub(crate) fn register() -> Result<Self, TransportError> {
        let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, flag.clone()).map_err(ipc("install signal handler"))?;
        }
        Ok(Self(flag))
    }

    pub(crate) fn raised(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }
}

pub(crate) fn node(name: &str) -> Result<(Node<Svc>, TermFlag), TransportError> {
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
pub(crate) fn cleanup_listing_dead() -> Vec<DeadProcess> {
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
pub(crate) const EXISTING: &str =
    " (if this run id's services still exist, held by actors of an earlier learner that wait for \
                        it with --wait-for-learner, they were made for that learner's --actors and --window: use \
                        the same values, or stop those actors)";

pub(crate) fn event(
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
pub(crate) fn latest_qos<P: std::fmt::Debug + IceoryxSend + ?Sized, H: std::fmt::Debug + ZeroCopySend>(
    b: iceoryx2::service::builder::publish_subscribe::Builder<P, H, Svc>,
    ports: usize,
) -> iceoryx2::service::builder::publish_subscribe::Builder<P, H, Svc> {
    b.history_size(1).subscriber_max_buffer_size(1).max_publishers(1).max_subscribers(ports).max_nodes(ports + 4)
}

pub(crate) fn latest_value_service<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<Svc>,
    names: &Names,
    name: &str,
    ports: usize,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>, TransportError> {
    latest_qos(node.service_builder(&names.service(name)?).publish_subscribe::<T>(), ports)
        .open_or_create()
        .map_err(ipc(format!("open {name} service{EXISTING}")))
}

/// The newest control message `sub` received since it was last drained, if any.
pub(crate) fn newest_control(sub: &Subscriber<Svc, Control, ()>) -> Result<Option<Control>, TransportError> {
    let mut newest = None;
    while let Some(s) = sub.receive().map_err(ipc("receive control"))? {
        newest = Some(*s.payload());
    }
    Ok(newest)
}

/// The publisher of actor slot `index`'s transition batches, for payloads of up to
/// `max_words` words.
pub(crate) fn open_transitions_publisher(
    node: &Node<Svc>,
    names: &Names,
    index: u32,
    max_words: usize,
) -> Result<Publisher<Svc, [u64], BatchHeader>, TransportError> {
    let transitions = node
        .service_builder(&names.service(&format!("{}/{index}", leaf::TRANSITIONS))?)
        .publish_subscribe::<[u64]>()
        .user_header::<BatchHeader>()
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
        .initial_max_slice_len(max_words)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(ipc("create transitions publisher"))?;
    transitions.update_connections().map_err(ipc("connect transitions"))?;
    Ok(transitions)
}

/// The notifier of actor slot `index` on the learner's transitions event: it notifies
/// with the slot as event id, so the learner knows which queue has data.
pub(crate) fn open_transitions_notifier(
    node: &Node<Svc>,
    names: &Names,
    index: u32,
) -> Result<Notifier<Svc>, TransportError> {
    node.service_builder(&names.service(leaf::TRANSITIONS_EV)?)
        .event()
        .max_notifiers(1)
        .max_listeners(1)
        .max_nodes(1)
        .open()
        .map_err(ipc("open transitions events"))?
        .notifier_builder()
        .default_event_id(EventId::new(index as usize))
        .create()
        .map_err(ipc("create transitions notifier"))
}

/// Waits up to `timeout` for the learner of `names`' run to publish its config;
/// returns the subscriber (drop it once every other port is open) and the config.
pub(crate) fn wait_for_config(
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
            // The run's config type is not this build's: a learner of another protocol
            // version (the protocol field cannot even be read).
            Err(PublishSubscribeOpenError::IncompatibleTypes) => {
                return Err(TransportError::WireTypes { run_id: names.run_id().to_string() })
            }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The config of a learner of another protocol version: the same type name, another
    /// size (protocol 2's config was 136 bytes).
    #[repr(C)]
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[type_name("zcdqn::WireConfig")]
    struct OtherConfig {
        bytes: [u64; 17],
    }

    /// An actor meeting such a learner says so at once, instead of waiting for a
    /// learner until its timeout.
    #[test]
    fn a_learner_of_another_protocol_version_is_refused_by_name() {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
        let names = Names::new(&format!("wire-types-{}-{nanos}", std::process::id())).unwrap();
        let (node, term) = node("wire-types-test").unwrap();
        let name = names.service(leaf::CONFIG).unwrap();
        let _old = latest_qos(node.service_builder(&name).publish_subscribe::<OtherConfig>(), 1).create().unwrap();
        let start = Instant::now();
        let e = wait_for_config(&node, &term, &names, Duration::from_secs(5)).unwrap_err();
        assert!(matches!(e, TransportError::WireTypes { .. }), "{e:?}");
        assert!(e.to_string().contains("another protocol version"), "{e}");
        assert!(start.elapsed() < Duration::from_secs(2), "refused at once, not at the timeout");
    }
}
