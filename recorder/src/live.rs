//! The live view: every recorded channel also served over the Foxglove
//! WebSocket protocol, with the same channels and messages as the file.
//!
//! The protocol is the `foxglove` crate's server (Foxglove's own SDK), not
//! ours: it keeps a queue per client and drops the oldest messages of a slow
//! client only. It runs on a one-worker runtime started after the recorder
//! lowered its priority, so its threads inherit SCHED_IDLE and never take a
//! core from the loop.

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use tandem_format::tick_channels::ChannelSpec;

/// Where `--live` serves when given no address: Foxglove's default.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Per-client queue: 1 s of the loop's five per-tick topics at 1 kHz.
const CLIENT_BACKLOG: usize = 5_000;

#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("--live {addr}: cannot start the runtime: {source}")]
    Runtime {
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error("--live {addr}: {reason}")]
    Server { addr: SocketAddr, reason: String },
}

/// A running server with one channel per recorded topic.
pub struct Live {
    channels: BTreeMap<&'static str, Arc<RawChannel>>,
    server: Option<foxglove::WebSocketServerHandle>,
    /// Clients join the context as sinks: it must live as long as the server.
    _context: Arc<Context>,
    /// Owns the server's thread; dropped after the server has stopped.
    _runtime: tokio::runtime::Runtime,
    /// The address it listens on (the port resolved when 0 was asked).
    pub addr: SocketAddr,
}

impl Live {
    /// Serves `specs`, the channels the file registers.
    pub fn start(addr: SocketAddr, specs: &[ChannelSpec]) -> Result<Self, LiveError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("tandem-live")
            .enable_all()
            .build()
            .map_err(|source| LiveError::Runtime { addr, source })?;
        // A context of our own: nothing else in the process logs into it.
        let context = Context::new();
        let mut channels = BTreeMap::new();
        for spec in specs {
            let schema = Schema::new(spec.schema_name, spec.schema_encoding, spec.schema.clone());
            let channel = ChannelBuilder::new(spec.topic)
                .schema(schema)
                .message_encoding(spec.message_encoding)
                .context(&context)
                .build_raw()
                .map_err(|e| LiveError::Server {
                    addr,
                    reason: e.to_string(),
                })?;
            channels.insert(spec.topic, channel);
        }
        let server = WebSocketServer::new()
            .name("tandem-recorder")
            .bind(addr.ip().to_string(), addr.port())
            .message_backlog_size(CLIENT_BACKLOG)
            .context(&context)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| LiveError::Server {
                addr,
                reason: e.to_string(),
            })?;
        let addr = SocketAddr::new(addr.ip(), server.port());
        Ok(Self {
            channels,
            server: Some(server),
            _context: context,
            _runtime: runtime,
            addr,
        })
    }

    /// Hands one encoded message to every connected client (none: no work).
    pub fn log(&self, topic: &str, message: &[u8], log_time: u64) {
        if let Some(channel) = self.channels.get(topic)
            && channel.has_sinks()
        {
            channel.log_with_meta(message, PartialMetadata::with_log_time(log_time));
        }
    }
}

impl Drop for Live {
    /// Closes every client connection and waits for the server's tasks.
    fn drop(&mut self) {
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
    }
}
