//! The Zenoh side of a bridge: one session in peer mode, one key per
//! direction under the run's key (`tandem/<key>/to-master-host`,
//! `tandem/<key>/to-slave-host`), so runs never mix.

use std::time::Duration;
use tandem_bridge::session::{self, Endpoints, Inbox, zenoh_error};
use tandem_cli::Failure;
use zenoh::Wait;
use zenoh::pubsub::Publisher;

pub struct Net {
    _session: zenoh::Session,
    publisher: Publisher<'static>,
    subscriber: Inbox,
}

impl Net {
    pub fn open(side: Side, key: &str, endpoints: &Endpoints) -> Result<Self, Failure> {
        let session = session::open(endpoints)?;
        let (out_key, in_key) = match side {
            Side::Master => ("to-slave-host", "to-master-host"),
            Side::Slave => ("to-master-host", "to-slave-host"),
        };
        let publisher = session::loop_publisher(&session, format!("tandem/{key}/{out_key}"))?;
        let subscriber = session::inbox(&session, format!("tandem/{key}/{in_key}"))?;
        Ok(Self {
            _session: session,
            publisher,
            subscriber,
        })
    }

    pub fn send(&self, bytes: &[u8]) -> Result<(), Failure> {
        self.publisher
            .put(bytes.to_vec())
            .wait()
            .map_err(zenoh_error("sending"))
    }

    /// The next frame from the other host, if one comes within `timeout`.
    pub fn receive(&self, timeout: Duration) -> Result<Option<Vec<u8>>, Failure> {
        let sample = self
            .subscriber
            .recv_timeout(timeout)
            .map_err(zenoh_error("receiving"))?;
        Ok(sample.map(|s| s.payload().to_bytes().into_owned()))
    }
}

/// Which host a bridge serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Side {
    /// The master's host: master samples and its stats go out, answers and
    /// the recorder's progress come in.
    Master,
    /// The slave's host (and the recorder's): the reverse.
    Slave,
}
