//! The iceoryx2 side of a run: one node per process under the run's own
//! prefix, and the services of the run opened with one set of QoS settings,
//! so that every process agrees on them. Named `transport`, not `ipc`, to
//! stay clear of `iceoryx2::prelude::ipc`.

use crate::wire::{MasterSample, RecorderProgress, RunId, SlaveSample, StatsSample};
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::{event, publish_subscribe};

pub type MasterPublisher = Publisher<ipc::Service, MasterSample, ()>;
pub type MasterSubscriber = Subscriber<ipc::Service, MasterSample, ()>;
pub type SlavePublisher = Publisher<ipc::Service, SlaveSample, ()>;
pub type SlaveSubscriber = Subscriber<ipc::Service, SlaveSample, ()>;
pub type StatsPublisher = Publisher<ipc::Service, StatsSample, ()>;
pub type StatsSubscriber = Subscriber<ipc::Service, StatsSample, ()>;
pub type ProgressSubscriber = Subscriber<ipc::Service, RecorderProgress, ()>;
pub type EventNotifier = Notifier<ipc::Service>;
pub type MasterService = publish_subscribe::PortFactory<ipc::Service, MasterSample, ()>;
pub type SlaveService = publish_subscribe::PortFactory<ipc::Service, SlaveSample, ()>;
pub type StatsService = publish_subscribe::PortFactory<ipc::Service, StatsSample, ()>;
pub type ProgressService = publish_subscribe::PortFactory<ipc::Service, RecorderProgress, ()>;
pub type EventListener = Listener<ipc::Service>;
/// Ports of any sample type, for code generic over them (the bridge).
pub type Sub<T> = Subscriber<ipc::Service, T, ()>;
pub type Pub<T> = Publisher<ipc::Service, T, ()>;

/// What a sample type needs to cross iceoryx2 by copy.
pub trait Payload: ZeroCopySend + std::fmt::Debug + Copy + 'static {}
impl<T: ZeroCopySend + std::fmt::Debug + Copy + 'static> Payload for T {}

/// Largest subscriber buffer any process may ask for: 100 ms at 100 kHz,
/// the highest rate a config accepts.
pub const MAX_BUFFER: usize = 10_240;
/// Largest subscriber buffer on the services published about once a
/// second or less often (statistics, the recorder's progress): every
/// publisher's segment holds max subscribers × this many samples, and at
/// [`MAX_BUFFER`] the two statistics publishers alone took 31 of a run's
/// 62 MB of /dev/shm.
pub const MAX_SLOW_BUFFER: usize = 64;
const MAX_PORTS: usize = 8;
const MAX_NODES: usize = 16;

#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error(
        "service {service}: incompatible builds: this process speaks {ours}, \
         the running peer speaks {theirs}; rebuild both from the same version"
    )]
    IncompatibleType {
        service: String,
        ours: &'static str,
        theirs: String,
    },
    #[error(
        "service {service} already has its one publisher ({holders}): another process \
         of this run id is running; stop it or choose another --run-id"
    )]
    Occupied { service: String, holders: String },
    #[error(
        "run id {run} belongs to another user (uid {uid}): its shared memory is not ours \
         (docs/faults.md, permission model); choose another --run-id"
    )]
    OtherUser { run: String, uid: u32 },
    #[error(
        "service {service}: another process of this run began creating it and has not \
         finished within iceoryx2's creation timeout (stopped or starved while starting?); \
         start again once that process runs, or stop it"
    )]
    HangsInCreation { service: String },
    #[error(transparent)]
    Directory(#[from] crate::user_root::RootError),
    #[error(transparent)]
    SharedMemory(#[from] crate::shm_space::ShortOfSpace),
    #[error("{what}: {detail}")]
    Failed { what: String, detail: String },
}

impl TransportError {
    fn failed(what: impl Into<String>, detail: impl std::fmt::Debug) -> Self {
        Self::Failed {
            what: what.into(),
            detail: format!("{detail:?}"),
        }
    }
}

impl From<TransportError> for tandem_cli::Failure {
    fn from(e: TransportError) -> Self {
        match e {
            TransportError::IncompatibleType { .. }
            | TransportError::Occupied { .. }
            | TransportError::OtherUser { .. }
            | TransportError::Directory(_)
            | TransportError::SharedMemory(_) => Self::usage(e),
            TransportError::HangsInCreation { .. } => Self::new(tandem_cli::Exit::PeerLost, e),
            TransportError::Failed { .. } => Self::runtime(e),
        }
    }
}

/// The iceoryx2 config of a run: its own prefix, so concurrent runs and
/// parallel tests share no files or shared memory, under this user's own
/// root directory, so users do not lock each other out.
pub fn run_config(run: &RunId) -> Result<Config, TransportError> {
    let mut config = Config::default();
    let root = crate::user_root::prepare()?;
    let root_text = root.to_string_lossy();
    config.global.set_root_path(
        &Path::new(root_text.as_bytes())
            .map_err(|e| TransportError::failed(format!("{root_text} as iceoryx2 root"), e))?,
    );
    debug_assert!(
        crate::user_root::SUBDIRECTORIES.iter().all(|sub| {
            let dirs = [config.global.node_dir(), config.global.service_dir()];
            dirs.iter().any(|d| {
                String::from_utf8_lossy(d.as_bytes())
                    .trim_end_matches('/')
                    .ends_with(sub)
            })
        }),
        "iceoryx2 keeps its nodes and services where user_root makes them"
    );
    config.global.prefix = FileName::new(run.prefix().as_bytes())
        .map_err(|e| TransportError::failed(format!("run id {run} as iceoryx2 prefix"), e))?;
    Ok(config)
}

pub use crate::sweep::SHM_DIR;

/// Takes write permission from others on this run's shared-memory files:
/// iceoryx2 creates a small management segment world-writable, and the
/// permission model is "the run's user only" (docs/faults.md).
pub fn restrict_shared_memory(prefix: &str) {
    use std::os::unix::fs::PermissionsExt;
    let Ok(entries) = std::fs::read_dir(SHM_DIR) else {
        return;
    };
    for entry in entries.flatten() {
        if !entry.file_name().to_string_lossy().starts_with(prefix) {
            continue;
        }
        if let Ok(meta) = entry.metadata() {
            let mode = meta.permissions().mode();
            if mode & 0o022 != 0 {
                let _ = std::fs::set_permissions(
                    entry.path(),
                    std::fs::Permissions::from_mode(mode & !0o022),
                );
            }
        }
    }
}

/// How many processes may publish on a service at once. The master and
/// slave streams take exactly one: a second master (or slave) of the same
/// run is refused instead of interleaving two streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Publishers {
    One,
    Many,
}

/// The owner of a run's shared memory when it is not us: iceoryx2 only says
/// "UnableToGenerateUniqueNodeId" when another user's run holds the prefix.
fn foreign_owner(prefix: &str) -> Option<u32> {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    std::fs::read_dir(SHM_DIR)
        .ok()?
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
        .filter_map(|e| e.metadata().ok())
        .map(|m| m.uid())
        .find(|&uid| uid != me)
}

/// One process's node and the services of its run.
pub struct Transport {
    /// Dropped first in [`Drop`], so the run's leftovers can be checked.
    node: Option<Node<ipc::Service>>,
    run: RunId,
}

impl Drop for Transport {
    /// iceoryx2 keeps one management segment per prefix after its last
    /// node is gone: the last process of a run removes it, with the files
    /// of peers killed while they created their node or a service, so runs
    /// leave nothing in /dev/shm or iceoryx2's directories.
    fn drop(&mut self) {
        let Some(node) = self.node.take() else {
            return;
        };
        let config = node.config().clone();
        drop(node);
        let (prefix, node_dir) = (self.run.prefix(), crate::sweep::node_dir_of(&config));
        let mut others = 0;
        let listed = Node::<ipc::Service>::list(&config, |state| {
            match state {
                // A peer killed before its details were written: iceoryx2
                // cannot clean it (see sweep::remove_monitor_of).
                NodeState::Dead(view) if view.details().is_none() => {
                    crate::sweep::remove_monitor_of(&node_dir, &prefix, view.id().value());
                }
                _ => others += 1,
            }
            CallbackProgression::Continue
        });
        if listed.is_ok() && others == 0 {
            crate::sweep::remove_run_leftovers(&config, &prefix, crate::sweep::STRANDED_AGE);
        }
    }
}

/// Tries to open a service this often while another process of the run
/// left it half-created: iceoryx2 waits its creation timeout each time,
/// then says "hangs in creation", or "does not exist" for the same case
/// when it saw that first.
const CREATION_ATTEMPTS: u32 = 3;

/// `attempt` up to `attempts` times while its error is `transient`,
/// `between` run before each retry; the last result.
fn retry_while<T, E>(
    attempts: u32,
    mut attempt: impl FnMut() -> Result<T, E>,
    transient: impl Fn(&E) -> bool,
    mut between: impl FnMut(),
) -> Result<T, E> {
    let mut result = attempt();
    for _ in 1..attempts {
        match &result {
            Err(e) if transient(e) => {
                between();
                result = attempt();
            }
            _ => break,
        }
    }
    result
}

impl Transport {
    pub fn open(run: &RunId, role: &str) -> Result<Self, TransportError> {
        set_log_level(LogLevel::Error);
        crate::shm_space::report_bus_errors(role, SHM_DIR);
        let config = run_config(run)?;
        let other_user = |run: &RunId| {
            foreign_owner(&run.prefix()).map(|uid| TransportError::OtherUser {
                run: run.to_string(),
                uid,
            })
        };
        // Each user's services are listed in their own directory: another
        // user's run of this id shows only in /dev/shm.
        if let Some(e) = other_user(run) {
            return Err(e);
        }
        let name = NodeName::new(role).map_err(|e| TransportError::failed("node name", e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            // Our own handlers (shutdown.rs) decide what a signal means.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| {
                other_user(run)
                    .unwrap_or_else(|| TransportError::failed("creating iceoryx2 node", e))
            })?;
        restrict_shared_memory(&run.prefix());
        crate::sweep::sweep_dead_runs(&config, &run.prefix());
        Ok(Self {
            node: Some(node),
            run: run.clone(),
        })
    }

    /// A failed open: another user's run that took this id meanwhile, or
    /// what iceoryx2 said.
    fn failure(&self, what: String, detail: impl std::fmt::Debug) -> TransportError {
        match foreign_owner(&self.run.prefix()) {
            Some(uid) => TransportError::OtherUser {
                run: self.run.to_string(),
                uid,
            },
            None => TransportError::failed(what, detail),
        }
    }

    fn node(&self) -> &Node<ipc::Service> {
        self.node.as_ref().expect("the node lives until drop")
    }

    pub fn run(&self) -> &RunId {
        &self.run
    }

    fn service_name(name: &str) -> Result<ServiceName, TransportError> {
        ServiceName::new(name)
            .map_err(|e| TransportError::failed(format!("service name {name}"), e))
    }

    fn pubsub<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
        &self,
        name: &str,
        type_name: &'static str,
        publishers: Publishers,
        max_buffer: usize,
    ) -> Result<publish_subscribe::PortFactory<ipc::Service, T, ()>, TransportError> {
        let max_publishers = match publishers {
            Publishers::One => 1,
            Publishers::Many => MAX_PORTS,
        };
        let service_name = Self::service_name(name)?;
        let open = || {
            self.node()
                .service_builder(&service_name)
                .publish_subscribe::<T>()
                .subscriber_max_buffer_size(max_buffer)
                .history_size(0)
                .max_subscribers(MAX_PORTS)
                .max_publishers(max_publishers)
                .max_nodes(MAX_NODES)
                .enable_safe_overflow(true)
                .open_or_create()
        };
        use PublishSubscribeOpenError as Open;
        use PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError as OpenError;
        let in_creation = |e: &PublishSubscribeOpenOrCreateError| {
            matches!(e, OpenError(Open::HangsInCreation | Open::DoesNotExist))
        };
        self.open_retrying(open, in_creation).map_err(|e| {
            if e == OpenError(Open::IncompatibleTypes) {
                TransportError::IncompatibleType {
                    service: name.to_string(),
                    ours: type_name,
                    theirs: self.payload_type_of(name),
                }
            } else if in_creation(&e) {
                TransportError::HangsInCreation {
                    service: name.to_string(),
                }
            } else {
                self.failure(format!("opening service {name}"), e)
            }
        })
    }

    /// `open` again, up to [`CREATION_ATTEMPTS`] times, while the service
    /// hangs in creation, the run's dead peers removed before each retry.
    fn open_retrying<T, E>(
        &self,
        open: impl FnMut() -> Result<T, E>,
        in_creation: impl Fn(&E) -> bool,
    ) -> Result<T, E> {
        retry_while(CREATION_ATTEMPTS, open, in_creation, || {
            crate::sweep::remove_dead_peers(self.node().config());
        })
    }

    /// The payload type name the existing service `name` was created with.
    fn payload_type_of(&self, name: &str) -> String {
        use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Pattern;
        let mut found = String::from("an unknown type");
        let _ = ipc::Service::list(self.node().config(), |service| {
            let details = &service.static_details;
            if details.name().as_str() == name
                && let Pattern::PublishSubscribe(config) = details.messaging_pattern()
            {
                found = config
                    .message_type_details()
                    .payload
                    .type_name()
                    .to_string();
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        found
    }

    fn event(&self, name: &str) -> Result<event::PortFactory<ipc::Service>, TransportError> {
        use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
        let service_name = Self::service_name(name)?;
        let open = || {
            self.node()
                .service_builder(&service_name)
                .event()
                .max_notifiers(MAX_PORTS)
                .max_listeners(MAX_PORTS)
                .max_nodes(MAX_NODES)
                .open_or_create()
        };
        let in_creation = |e: &EventOpenOrCreateError| {
            matches!(
                e,
                EventOpenOrCreateError::EventOpenError(
                    EventOpenError::HangsInCreation | EventOpenError::DoesNotExist
                )
            )
        };
        self.open_retrying(open, in_creation).map_err(|e| {
            if in_creation(&e) {
                TransportError::HangsInCreation {
                    service: name.to_string(),
                }
            } else {
                self.failure(format!("opening event service {name}"), e)
            }
        })
    }

    pub fn master_service(&self) -> Result<MasterService, TransportError> {
        self.pubsub(
            &self.run.master_service(),
            crate::wire::MASTER_SAMPLE_TYPE,
            Publishers::One,
            MAX_BUFFER,
        )
    }

    pub fn slave_service(&self) -> Result<SlaveService, TransportError> {
        self.pubsub(
            &self.run.slave_service(),
            crate::wire::SLAVE_SAMPLE_TYPE,
            Publishers::One,
            MAX_BUFFER,
        )
    }

    pub fn stats_service(&self) -> Result<StatsService, TransportError> {
        self.pubsub(
            &self.run.stats_service(),
            crate::wire::STATS_SAMPLE_TYPE,
            Publishers::Many,
            MAX_SLOW_BUFFER,
        )
    }

    pub fn recorder_progress(&self) -> Result<ProgressService, TransportError> {
        self.pubsub(
            &self.run.recorder_progress_service(),
            crate::wire::RECORDER_PROGRESS_TYPE,
            Publishers::One,
            MAX_SLOW_BUFFER,
        )
    }

    pub fn master_event(&self) -> Result<event::PortFactory<ipc::Service>, TransportError> {
        self.event(&self.run.master_event())
    }

    pub fn slave_event(&self) -> Result<event::PortFactory<ipc::Service>, TransportError> {
        self.event(&self.run.slave_event())
    }
}

/// Connections to peer ports that iceoryx2 gave up on, in this process.
static FAILED_CONNECTIONS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// iceoryx2 0.10 gives up on a connection whose peer does not finish
/// creating it within its creation timeout (1 s: a recorder stopped or
/// starved mid-way), warns at a level we do not print, and never retries:
/// every sample on it is lost. Counted, so each process reports it.
fn count_failed_connection(
    _cause: iceoryx2::port::DegradationCause,
    _info: &iceoryx2::port::DegradationInfo,
) -> iceoryx2::port::DegradationAction {
    FAILED_CONNECTIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    iceoryx2::port::DegradationAction::Ignore
}

/// How many connections iceoryx2 gave up on in this process so far.
pub fn failed_connections() -> u64 {
    FAILED_CONNECTIONS.load(std::sync::atomic::Ordering::Relaxed)
}

/// Publisher for a service, with a clear error; on a single-publisher
/// service that already has one, [`TransportError::Occupied`] names the
/// process that holds it.
pub fn publisher<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    service: &publish_subscribe::PortFactory<ipc::Service, T, ()>,
) -> Result<Publisher<ipc::Service, T, ()>, TransportError> {
    crate::shm_space::require(
        &format!("publisher of {}", service.name().as_str()),
        SHM_DIR,
        data_segment_bytes(service),
    )?;
    let builder = service
        .publisher_builder()
        .set_degradation_handler(count_failed_connection);
    builder.create().map_err(|e| {
        if e == iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers {
            TransportError::Occupied {
                service: service.name().as_str().to_string(),
                holders: publisher_pids(service),
            }
        } else {
            TransportError::failed("creating publisher", e)
        }
    })
}

/// The bytes of the data segment a new publisher of `service` creates and
/// fills at once: iceoryx2 0.10's own count of samples (every subscriber's
/// buffer and borrows, the history, the publisher's loans) times a sample
/// with its header, aligned, and its allocator entry. Checked against the
/// files iceoryx2 creates in `tests/hostile.rs`.
pub fn data_segment_bytes<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    service: &publish_subscribe::PortFactory<ipc::Service, T, ()>,
) -> u64 {
    let config = service.static_config();
    let samples = config.max_subscribers()
        * (config.subscriber_max_buffer_size() + config.subscriber_max_borrowed_samples())
        + config.history_size()
        + Config::default()
            .defaults
            .publish_subscribe
            .publisher_max_loaned_samples;
    let details = config.message_type_details();
    let align = details
        .header
        .alignment()
        .max(details.payload.alignment())
        .max(1);
    let chunk = (details.header.size() + details.payload.size()).div_ceil(align) * align;
    // The pool allocator keeps a u32 free-list entry per chunk.
    (samples * (chunk + std::mem::size_of::<u32>())) as u64
}

/// The process ids of a service's current publishers, for error messages.
fn publisher_pids<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    service: &publish_subscribe::PortFactory<ipc::Service, T, ()>,
) -> String {
    let mut pids = Vec::new();
    service.dynamic_config().list_publishers(|details| {
        if let Ok(pid) = details.node_id.pid::<ipc::Service>() {
            pids.push(pid.value().to_string());
        }
        CallbackProgression::Continue
    });
    if pids.is_empty() {
        "an unknown process".into()
    } else {
        format!("pid {}", pids.join(", "))
    }
}

/// Subscriber with a buffer of `buffer` samples (at most [`MAX_BUFFER`]).
pub fn subscriber<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    service: &publish_subscribe::PortFactory<ipc::Service, T, ()>,
    buffer: usize,
) -> Result<Subscriber<ipc::Service, T, ()>, TransportError> {
    service
        .subscriber_builder()
        .buffer_size(buffer.clamp(1, MAX_BUFFER))
        .set_degradation_handler(count_failed_connection)
        .create()
        .map_err(|e| TransportError::failed("creating subscriber", e))
}

pub fn notifier(
    service: &event::PortFactory<ipc::Service>,
) -> Result<EventNotifier, TransportError> {
    service
        .notifier_builder()
        .create()
        .map_err(|e| TransportError::failed("creating notifier", e))
}

pub fn listener(
    service: &event::PortFactory<ipc::Service>,
) -> Result<EventListener, TransportError> {
    service
        .listener_builder()
        .create()
        .map_err(|e| TransportError::failed("creating listener", e))
}

/// Publishes one value through a loaned sample (zero-copy: written in place
/// in shared memory, no serialization).
pub fn publish<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    publisher: &Publisher<ipc::Service, T, ()>,
    value: T,
) -> Result<(), TransportError> {
    crate::alloc_count::in_transport(|| {
        let sample = publisher
            .loan_uninit()
            .map_err(|e| TransportError::failed("loaning a sample", e))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| TransportError::failed("sending a sample", e))?;
        Ok(())
    })
}

/// The next sample, copied out of shared memory (it is small and fixed-size).
/// Booked to the transport: a receive that meets a new publisher connects
/// to it first, and that allocates (218 times for one new publisher here,
/// `tests/transport_reconnect.rs`).
pub fn take<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    subscriber: &Subscriber<ipc::Service, T, ()>,
) -> Result<Option<T>, TransportError> {
    crate::alloc_count::in_transport(|| {
        subscriber
            .receive()
            .map(|sample| sample.map(|s| *s.payload()))
            .map_err(|e| TransportError::failed("receiving a sample", e))
    })
}

/// Wakes the event's listeners; a failed wake-up only delays a listener
/// (the sample itself is out). Booked to the transport, as [`take`]: a
/// notify that meets a new listener connects to it first.
pub fn notify(notifier: &EventNotifier) {
    crate::alloc_count::in_transport(|| {
        let _ = notifier.notify();
    });
}

/// Number of publishers currently attached to a service.
pub fn publisher_count<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    service: &publish_subscribe::PortFactory<ipc::Service, T, ()>,
) -> usize {
    service.dynamic_config().number_of_publishers()
}

/// Number of subscribers currently attached to a service.
pub fn subscriber_count<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    service: &publish_subscribe::PortFactory<ipc::Service, T, ()>,
) -> usize {
    service.dynamic_config().number_of_subscribers()
}

/// Drops wake-ups already pending (booked to the transport, as [`take`]).
pub fn drain_events(listener: &EventListener) {
    crate::alloc_count::in_transport(|| {
        let _ = listener.try_wait(|_| {});
    });
}

/// Waits until `listener` has a wake-up or `timeout_ns` has passed, and
/// consumes the wake-ups. Uses ppoll on the listener's socket: the kernel's
/// high-resolution timer keeps the timeout to the nanosecond asked, where
/// iceoryx2's `timed_wait` rounds it to socket timeouts (kernel ticks) and
/// takes anything under 1 µs as "wait forever". A signal ends the wait early.
pub fn wait_for_event(listener: &EventListener, timeout_ns: u64) -> bool {
    // SAFETY: the descriptor stays open while `listener` lives.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let mut poll = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let timeout = crate::clock::timespec(timeout_ns);
    // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
    let ready = unsafe { libc::ppoll(&mut poll, 1, &timeout, std::ptr::null()) } > 0;
    if ready {
        drain_events(listener);
    }
    ready
}

#[cfg(test)]
mod tests {
    use super::retry_while;

    /// An attempt that fails `failures` times with `error`, then succeeds;
    /// counts its calls and the clean-ups between them.
    fn attempts(
        failures: u32,
        error: &'static str,
        tries: u32,
    ) -> (Result<u32, &'static str>, u32, u32) {
        let mut calls = 0;
        let mut cleanups = 0;
        let result = retry_while(
            tries,
            || {
                calls += 1;
                if calls <= failures {
                    Err(error)
                } else {
                    Ok(calls)
                }
            },
            |e| *e == "in creation",
            || cleanups += 1,
        );
        (result, calls, cleanups)
    }

    #[test]
    fn a_service_hanging_in_creation_is_tried_again_after_a_clean_up() {
        assert_eq!(attempts(2, "in creation", 3), (Ok(3), 3, 2));
        assert_eq!(attempts(0, "in creation", 3), (Ok(1), 1, 0));
    }

    #[test]
    fn retries_end_at_their_count_and_other_errors_end_them_at_once() {
        assert_eq!(attempts(5, "in creation", 3), (Err("in creation"), 3, 2));
        assert_eq!(attempts(5, "permissions", 3), (Err("permissions"), 1, 0));
    }
}
