//! The Zenoh session a bridge opens (peer mode, TCP, no multicast scouting
//! unless a config file asks) and the QoS of every loop frame it sends.

use std::path::PathBuf;
use tandem_cli::Failure;
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Sample;

/// Where the session listens and connects, and an optional Zenoh config
/// file the flags apply on top of.
#[derive(Debug, Clone, Default)]
pub struct Endpoints {
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    pub config: Option<PathBuf>,
}

/// Retry a lost peer after 50 ms, doubling to at most 500 ms.
const RECONNECT: &str = "{period_init_ms: 50, period_max_ms: 500, period_increase_factor: 2}";

/// Frames queued from Zenoh before the receiving thread takes them: 1 s at
/// 10 kHz.
pub const INBOUND_QUEUE: usize = 10_000;

/// A subscriber whose frames wait in a queue of [`INBOUND_QUEUE`].
pub type Inbox = Subscriber<FifoChannelHandler<Sample>>;

/// Only TCP is built in: an endpoint is `tcp/HOST:PORT`.
fn check_endpoint(flag: &str, endpoint: &str) -> Result<(), Failure> {
    let address = endpoint.strip_prefix("tcp/").ok_or_else(|| {
        Failure::usage(format!("{flag} {endpoint:?}: an endpoint is tcp/HOST:PORT"))
    })?;
    match address.rsplit_once(':') {
        Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => Ok(()),
        _ => Err(Failure::usage(format!(
            "{flag} {endpoint:?}: an endpoint is tcp/HOST:PORT"
        ))),
    }
}

fn json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|i| format!("{i:?}")).collect();
    format!("[{}]", quoted.join(","))
}

/// The session's configuration: the file's, if any, with the flags on top.
pub fn config(endpoints: &Endpoints) -> Result<zenoh::Config, Failure> {
    for endpoint in &endpoints.listen {
        check_endpoint("--listen", endpoint)?;
    }
    for endpoint in &endpoints.connect {
        check_endpoint("--connect", endpoint)?;
    }
    let mut config = match &endpoints.config {
        Some(path) => {
            // Zenoh opens the file as it is: a named pipe would hang it.
            tandem::input::read_text(path)
                .map_err(|e| Failure::usage(format!("--zenoh-config {}: {e}", path.display())))?;
            zenoh::Config::from_file(path)
                .map_err(|e| Failure::usage(format!("--zenoh-config {}: {e}", path.display())))?
        }
        // No multicast scouting unless a config file asks for it: the peer
        // is named, and a second run on the network must not join this one.
        None => {
            let mut config = zenoh::Config::default();
            insert(&mut config, "scouting/multicast/enabled", "false")?;
            // Zenoh retries a lost peer after 1 s, then slower: a bridge
            // restarted mid-run left the slave in safe mode for a second.
            insert(&mut config, "connect/retry", RECONNECT)?;
            config
        }
    };
    insert(&mut config, "mode", "\"peer\"")?;
    if !endpoints.listen.is_empty() {
        insert(
            &mut config,
            "listen/endpoints",
            &json_list(&endpoints.listen),
        )?;
    }
    if !endpoints.connect.is_empty() {
        insert(
            &mut config,
            "connect/endpoints",
            &json_list(&endpoints.connect),
        )?;
    }
    Ok(config)
}

fn insert(config: &mut zenoh::Config, key: &str, value: &str) -> Result<(), Failure> {
    config
        .insert_json5(key, value)
        .map_err(|e| Failure::usage(format!("zenoh config {key} = {value}: {e}")))
}

pub fn zenoh_error(what: &str) -> impl Fn(zenoh::Error) -> Failure + '_ {
    move |e| Failure::runtime(format!("zenoh: {what}: {e}"))
}

/// Opens the session of [`config`].
pub fn open(endpoints: &Endpoints) -> Result<zenoh::Session, Failure> {
    zenoh::open(config(endpoints)?)
        .wait()
        .map_err(zenoh_error("opening the session"))
}

/// A publisher of loop frames on `key`. Blocking, not dropping, under
/// congestion: a loop sample is never thrown away; real-time priority;
/// express: sent at once, not batched.
pub fn loop_publisher(
    session: &zenoh::Session,
    key: String,
) -> Result<Publisher<'static>, Failure> {
    session
        .declare_publisher(key)
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
        .map_err(zenoh_error("declaring the publisher"))
}

/// A subscriber on `key` whose frames wait in a queue of [`INBOUND_QUEUE`].
pub fn inbox(session: &zenoh::Session, key: String) -> Result<Inbox, Failure> {
    session
        .declare_subscriber(key)
        .with(zenoh::handlers::FifoChannel::new(INBOUND_QUEUE))
        .wait()
        .map_err(zenoh_error("declaring the subscriber"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_must_be_tcp_host_port() {
        for good in ["tcp/10.0.0.1:7447", "tcp/[::1]:7447", "tcp/host-b:1"] {
            assert!(check_endpoint("--listen", good).is_ok(), "{good}");
        }
        for bad in [
            "udp/10.0.0.1:7447",
            "10.0.0.1:7447",
            "tcp/:7447",
            "tcp/h:port",
        ] {
            let err = check_endpoint("--connect", bad).unwrap_err();
            assert!(err.message.contains("--connect"), "{bad}: {}", err.message);
        }
    }
}
