//! Opening zenoh sessions that talk only over the endpoint given: no multicast
//! scouting, no gossip, so a bridge sends nothing to any other address.

use std::time::Duration;

use zenoh::Wait;

use crate::{BridgeError, NoPeer, UsageError};

pub(crate) fn zenoh_err<E: Into<Box<dyn std::error::Error + Send + Sync>>>(
    what: &str,
) -> impl FnOnce(E) -> BridgeError + '_ {
    move |e| BridgeError::Zenoh { what: what.to_string(), source: e.into(), hint: "" }
}

/// Checks an endpoint of the form `tcp/HOST:PORT`.
pub fn check_endpoint(flag: &'static str, endpoint: &str) -> Result<(), BridgeError> {
    let ok = endpoint
        .strip_prefix("tcp/")
        .and_then(|a| a.rsplit_once(':'))
        .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok());
    if ok {
        Ok(())
    } else {
        Err(UsageError::Endpoint { flag, endpoint: endpoint.to_string() }.into())
    }
}

fn base_config(mode: &str) -> Result<zenoh::Config, BridgeError> {
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| c.insert_json5(k, v).map_err(zenoh_err("config"));
    set(&mut c, "mode", &format!("{mode:?}"))?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "scouting/gossip/enabled", "false")?;
    // zenoh's own monitoring plane is not needed.
    set(&mut c, "adminspace/enabled", "false")?;
    Ok(c)
}

/// The learner host's session: a zenoh router listening on `endpoint` for actor hosts.
pub fn listen(endpoint: &str) -> Result<zenoh::Session, BridgeError> {
    check_endpoint("--listen", endpoint)?;
    let mut c = base_config("router")?;
    c.insert_json5("listen/endpoints", &format!("[{endpoint:?}]")).map_err(zenoh_err("config"))?;
    c.insert_json5("connect/endpoints", "[]").map_err(zenoh_err("config"))?;
    zenoh::open(c).wait().map_err(|e| BridgeError::Zenoh {
        what: format!("listen on {endpoint}"),
        source: e,
        hint: " (is the port in use, or the address not one of this host's?)",
    })
}

/// An actor host's session: a zenoh client of the learner host at `endpoint`, waiting
/// up to `timeout` for it. zenoh reconnects by itself when the link breaks later.
pub fn connect(endpoint: &str, timeout: Duration) -> Result<zenoh::Session, BridgeError> {
    check_endpoint("--connect", endpoint)?;
    let mut c = base_config("client")?;
    c.insert_json5("connect/endpoints", &format!("[{endpoint:?}]")).map_err(zenoh_err("config"))?;
    c.insert_json5("connect/timeout_ms", &timeout.as_millis().to_string()).map_err(zenoh_err("config"))?;
    c.insert_json5("listen/endpoints", "[]").map_err(zenoh_err("config"))?;
    zenoh::open(c)
        .wait()
        .map_err(|source| NoPeer::Unreachable { endpoint: endpoint.to_string(), timeout, source }.into())
}

/// Key of one of the run's bridge channels: `zcdqn/<run id>/bridge/<leaf>`.
pub fn key(run_id: &str, leaf: &str) -> String {
    format!("zcdqn/{run_id}/bridge/{leaf}")
}

/// Key leaves.
pub mod leaf {
    /// Join requests (a queryable on the learner host).
    pub const JOIN: &str = "join";
    /// Batches, actor hosts → learner host.
    pub const BATCHES: &str = "batches";
    /// Weights, learner host → actor hosts.
    pub const WEIGHTS: &str = "weights";
    /// Control, learner host → actor hosts.
    pub const CONTROL: &str = "control";
}
