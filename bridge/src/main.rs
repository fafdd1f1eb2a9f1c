//! `bridge`: run once per host to carry a run between hosts over zenoh (see the
//! crate docs). On the learner's host: `bridge --listen tcp/0.0.0.0:7447 --run-id ID`;
//! on an actor host: `bridge --connect tcp/LEARNER_HOST:7447 --actors N`.
#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use bridge::{actor_host, learner_host, BridgeError};
use clap::Parser;

/// Carries one run's iceoryx2 traffic between hosts over zenoh.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    /// On the learner's host: listen for actor hosts on this zenoh endpoint (tcp/HOST:PORT).
    #[arg(long, value_name = "ENDPOINT", conflicts_with_all = ["connect", "actors", "link_timeout", "ready"], required_unless_present = "connect")]
    listen: Option<String>,
    /// On an actor host: the learner host's endpoint (tcp/HOST:PORT).
    #[arg(long, value_name = "ENDPOINT", requires = "actors")]
    connect: Option<String>,
    /// Run id. Required with --listen; with --connect, default: the run the learner host serves.
    #[arg(long)]
    run_id: Option<String>,
    /// With --connect: actors this host runs.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64))]
    actors: Option<u32>,
    /// With --connect: first actor index wanted (default: the learner host picks a
    /// free block). With --listen: lowest index handed out (default 0; actors on the
    /// learner's host use the ones below).
    #[arg(long)]
    first_index: Option<u32>,
    /// Seconds to wait for the learner (with --listen) or the learner host (with --connect).
    #[arg(long, default_value_t = 60.0, value_name = "S")]
    timeout: f64,
    /// With --connect: seconds without control from the learner before giving up;
    /// until then a silent link keeps the local actors waiting instead of exiting.
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    link_timeout: f64,
    /// With --connect: this host's name in reports (default: the hostname).
    #[arg(long)]
    host: Option<String>,
    /// With --connect: once joined, write the run id and first index here (JSON).
    #[arg(long, value_name = "FILE")]
    ready: Option<PathBuf>,
    /// Write this bridge's report (JSON, every second and at the end) here.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// Claim this wire protocol version (for testing refusal of other versions).
    #[arg(long, hide = true, default_value_t = link::wire::PROTOCOL_VERSION)]
    protocol: u32,
}

fn seconds(flag: &'static str, s: f64) -> Result<Duration, BridgeError> {
    Ok(shared::config::positive_seconds(flag, s).map_err(bridge::UsageError::from)?)
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname").map(|s| s.trim().to_string()).unwrap_or_else(|_| "host".into())
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let timeout = seconds("--timeout", cli.timeout)?;
    if let Some(endpoint) = cli.listen {
        let run_id = cli.run_id.ok_or(BridgeError::Usage(bridge::UsageError::ListenWithoutRunId))?;
        let r = learner_host::serve(learner_host::ListenOptions {
            endpoint,
            run_id,
            first_index: cli.first_index.unwrap_or(0),
            timeout,
            report: cli.report,
        })?;
        let lost: u64 = r.hosts.iter().map(|h| h.transitions_lost).sum();
        eprintln!(
            "bridge: done ({}): {} host(s), {} transitions forwarded, {lost} lost on the link",
            r.stop_reason,
            r.hosts.len(),
            r.hosts.iter().map(|h| h.transitions_forwarded).sum::<u64>()
        );
        return Ok(());
    }
    let (Some(endpoint), Some(actors)) = (cli.connect, cli.actors) else {
        return Err(BridgeError::Usage(bridge::UsageError::NoRole).into());
    };
    let r = actor_host::serve(actor_host::ConnectOptions {
        endpoint,
        run_id: cli.run_id,
        actors,
        first_index: cli.first_index,
        timeout,
        link_timeout: seconds("--link-timeout", cli.link_timeout)?,
        host: cli.host.unwrap_or_else(hostname),
        ready: cli.ready,
        report: cli.report,
        protocol: cli.protocol,
    })?;
    eprintln!(
        "bridge: done ({}): {} transitions sent, {} batches resent",
        r.stop_reason, r.transitions_sent, r.batches_resent
    );
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bridge: error: {e:#}");
            // 2: bad flags, 3: refused / another version (as the actors use), 1: the rest.
            let code = e.downcast_ref::<BridgeError>().map_or(1, BridgeError::exit_code);
            ExitCode::from(code as u8)
        }
    }
}
