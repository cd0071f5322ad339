//! The two directions of one bridge. Outbound: the local services this
//! host's processes publish, drained on their wake-up event, sent to Zenoh.
//! Inbound: what the other host sends, published into the local services
//! (and their wake-up event), so the processes on each side run unchanged.
//!
//! iceoryx2 ports stay on the thread that made them: each direction opens
//! its own node.

use crate::frame::{self, FrameError, Wire};
use crate::net::{Net, Side};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;
use tandem_cli::Failure;
use tandem_runtime::clock::monotonic_ns;
use tandem_runtime::shutdown::StopFlag;
use tandem_runtime::stats::{Counters, LatencyHistogram, Percentiles};
use tandem_runtime::transport::{self, Transport};
use tandem_runtime::wire::{
    Flags, MasterSample, ROLE_BRIDGE, RecorderProgress, RunId, SlaveSample, StatsSample,
};

impl Wire for MasterSample {
    const NAME: &'static str = tandem_runtime::wire::MASTER_SAMPLE_TYPE;
}
impl Wire for SlaveSample {
    const NAME: &'static str = tandem_runtime::wire::SLAVE_SAMPLE_TYPE;
}
impl Wire for StatsSample {
    const NAME: &'static str = tandem_runtime::wire::STATS_SAMPLE_TYPE;
}
impl Wire for RecorderProgress {
    const NAME: &'static str = tandem_runtime::wire::RECORDER_PROGRESS_TYPE;
}

/// The slave's host is ready for the master's samples: its local
/// subscribers (slave, recorder) are there and its Zenoh subscriber is
/// declared. Until then the master's host does not subscribe locally, so
/// the master (waiting for its subscribers) does not start into the void.
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct PeerReady {
    pub subscribers: u64,
}
impl Wire for PeerReady {
    const NAME: &'static str = "tandem.BridgeReady.v1";
}

/// Every type a bridge relays, for the message that refuses another build.
const KNOWN: [&str; 5] = [
    MasterSample::NAME,
    SlaveSample::NAME,
    StatsSample::NAME,
    RecorderProgress::NAME,
    PeerReady::NAME,
];

/// How often the slave's host says it is ready: all run long, so a master's
/// bridge restarted mid-run hears it too.
const READY_PERIOD_NS: u64 = 100_000_000;
/// How often the master's bridge sends its round-trip figures to the
/// recorder's host, as the processes send their statistics.
const STATS_PERIOD_NS: u64 = 1_000_000_000;

/// What both directions share: whether the run is over.
pub struct RunState {
    pub stop: StopFlag,
    master_final: AtomicBool,
    slave_final: AtomicBool,
    /// CLOCK_MONOTONIC of the last sample either way (0: none yet).
    last_sample_ns: AtomicU64,
    /// Set when a direction fails: the other ends too.
    failed: AtomicBool,
    /// Master's host: the slave's host said it is ready.
    peer_ready: AtomicBool,
    /// Master's host: the loop's period, from the master's samples (0:
    /// not known yet), the deadline a round trip is measured against.
    period_ns: AtomicU64,
}

/// How long a bridge stays up after both final samples passed, so the
/// final statistics and progress reach the other side too.
const LINGER_NS: u64 = 500_000_000;

impl RunState {
    pub fn new(stop: StopFlag) -> Self {
        Self {
            stop,
            master_final: AtomicBool::new(false),
            slave_final: AtomicBool::new(false),
            last_sample_ns: AtomicU64::new(0),
            failed: AtomicBool::new(false),
            peer_ready: AtomicBool::new(false),
            period_ns: AtomicU64::new(0),
        }
    }

    fn saw(&self, flags: Flags, final_flag: &AtomicBool) {
        self.last_sample_ns.store(monotonic_ns(), Ordering::Relaxed);
        if flags.contains(Flags::FINAL) {
            final_flag.store(true, Ordering::Relaxed);
        }
    }

    /// Over: stopped, failed, both finals passed a while ago, or idle.
    pub fn over(&self, idle_timeout_ns: u64) -> bool {
        let last = self.last_sample_ns.load(Ordering::Relaxed);
        let since = monotonic_ns().saturating_sub(last);
        let finals =
            self.master_final.load(Ordering::Relaxed) && self.slave_final.load(Ordering::Relaxed);
        self.stop.requested()
            || self.failed.load(Ordering::Relaxed)
            || (finals && since > LINGER_NS)
            || (last != 0 && since > idle_timeout_ns)
    }

    pub fn fail(&self) {
        self.failed.store(true, Ordering::Relaxed);
    }

    /// Learns the period from a master sample: t_k = k T.
    fn learn_period(&self, sample: &MasterSample) {
        if sample.seq > 0 && self.period_ns.load(Ordering::Relaxed) == 0 {
            let period_ns = (sample.t * 1e9 / sample.seq as f64).round() as u64;
            self.period_ns.store(period_ns, Ordering::Relaxed);
        }
    }
}

/// Sends every sample waiting on `subscriber`; how many it sent.
fn drain<T: Wire + tandem_runtime::transport::Payload>(
    subscriber: &transport::Sub<T>,
    net: &Net,
    buffer: &mut Vec<u8>,
    mut seen: impl FnMut(&T),
) -> Result<usize, Failure> {
    let mut sent = 0;
    while let Some(sample) = transport::take(subscriber)? {
        seen(&sample);
        frame::encode(&sample, buffer);
        net.send(buffer)?;
        sent += 1;
    }
    Ok(sent)
}

/// What the outbound direction needs to know of the run.
pub struct Options {
    pub side: Side,
    pub run: RunId,
    pub idle_timeout_ns: u64,
    /// Slave's host: local subscribers of master samples to wait for.
    pub wait_subscribers: usize,
}

/// What a bridge did, for its report.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Figures {
    pub frames_out: u64,
    pub frames_in: u64,
    /// Master's host: master publish -> the slave's answer back here, on
    /// this host's clock alone (the two hosts' clocks need not agree).
    pub round_trip_us: Option<Percentiles>,
    /// Master's host: round trips longer than one period, the deadline an
    /// answer has when the network is in the loop.
    pub round_trips_over_period: Option<u64>,
    /// CPU share of one core the bridge used.
    pub cpu_percent: f64,
}

/// Local services to Zenoh, until the run is over; the frames sent.
pub fn outbound(options: &Options, net: &Net, state: &RunState) -> Result<u64, Failure> {
    let transport = Transport::open(&options.run, "tandem-bridge-out")?;
    let mut buffer = Vec::with_capacity(256);
    let mut sent = 0;
    let idle_timeout_ns = options.idle_timeout_ns;
    match options.side {
        Side::Master => {
            while !state.peer_ready.load(Ordering::Relaxed) {
                if state.over(idle_timeout_ns) {
                    return Ok(0);
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            let samples =
                transport::subscriber(&transport.master_service()?, transport::MAX_BUFFER)?;
            let stats = transport::subscriber(&transport.stats_service()?, 64)?;
            let wake = transport::listener(&transport.master_event()?)?;
            while !state.over(idle_timeout_ns) {
                transport::wait_for_event(&wake, 1_000_000);
                sent += drain(&samples, net, &mut buffer, |s: &MasterSample| {
                    state.learn_period(s);
                    state.saw(s.flags, &state.master_final)
                })?;
                sent += drain(&stats, net, &mut buffer, |_: &StatsSample| {})?;
            }
        }
        Side::Slave => {
            let answers =
                transport::subscriber(&transport.slave_service()?, transport::MAX_BUFFER)?;
            let progress = transport::subscriber(&transport.recorder_progress()?, 64)?;
            let wake = transport::listener(&transport.slave_event()?)?;
            let master_service = transport.master_service()?;
            let mut next_ready_ns = 0;
            while !state.over(idle_timeout_ns) {
                transport::wait_for_event(&wake, 1_000_000);
                let now = monotonic_ns();
                let subscribers = transport::subscriber_count(&master_service);
                if now >= next_ready_ns && subscribers >= options.wait_subscribers {
                    let ready = PeerReady {
                        subscribers: subscribers as u64,
                    };
                    frame::encode(&ready, &mut buffer);
                    net.send(&buffer)?;
                    next_ready_ns = now + READY_PERIOD_NS;
                }
                sent += drain(&answers, net, &mut buffer, |s: &SlaveSample| {
                    state.saw(s.flags, &state.slave_final)
                })?;
                sent += drain(&progress, net, &mut buffer, |_: &RecorderProgress| {})?;
            }
        }
    }
    Ok(sent as u64)
}

/// The local ports the other host's samples go into.
enum Inbound {
    /// On the master's host: answers (waking the master) and progress.
    Master {
        answers: transport::Pub<SlaveSample>,
        answered: transport::EventNotifier,
        /// Made on the first progress frame: a lockstep master waits for a
        /// recorder whenever the progress service has a publisher, and the
        /// other host may run none.
        progress: Option<transport::Pub<RecorderProgress>>,
        progress_service: transport::ProgressService,
        round_trip: RoundTrip,
    },
    /// On the slave's host: master samples (waking the slave) and stats.
    Slave {
        samples: transport::Pub<MasterSample>,
        published: transport::EventNotifier,
        stats: transport::Pub<StatsSample>,
    },
}

impl Inbound {
    fn open(side: Side, transport: &Transport) -> Result<Self, Failure> {
        Ok(match side {
            Side::Master => Inbound::Master {
                answers: transport::publisher(&transport.slave_service()?)?,
                answered: transport::notifier(&transport.slave_event()?)?,
                progress: None,
                progress_service: transport.recorder_progress()?,
                round_trip: RoundTrip::new(),
            },
            Side::Slave => Inbound::Slave {
                samples: transport::publisher(&transport.master_service()?)?,
                published: transport::notifier(&transport.master_event()?)?,
                stats: transport::publisher(&transport.stats_service()?)?,
            },
        })
    }

    /// Publishes one frame locally; a frame of another build is refused.
    fn deliver(&mut self, bytes: &[u8], state: &RunState, net: &Net) -> Result<(), Failure> {
        let refused = |e: FrameError| Failure::usage(format!("refusing the peer: {e}"));
        let frame = frame::split(bytes).map_err(refused)?;
        match self {
            Inbound::Master {
                answers,
                answered,
                progress,
                progress_service,
                round_trip,
            } => {
                if let Some(s) = frame.decode::<SlaveSample>().map_err(refused)? {
                    state.saw(s.flags, &state.slave_final);
                    round_trip.answered(&s, state);
                    transport::publish(answers, s)?;
                    transport::notify(answered);
                    round_trip.report_when_due(&s, net)?;
                } else if let Some(p) = frame.decode::<RecorderProgress>().map_err(refused)? {
                    if progress.is_none() {
                        *progress = Some(transport::publisher(progress_service)?);
                    }
                    transport::publish(progress.as_ref().expect("made above"), p)?;
                } else if frame.decode::<PeerReady>().map_err(refused)?.is_some() {
                    state.peer_ready.store(true, Ordering::Relaxed);
                } else {
                    return Err(refused(frame.unknown(&KNOWN)));
                }
            }
            Inbound::Slave {
                samples,
                published,
                stats,
            } => {
                if let Some(s) = frame.decode::<MasterSample>().map_err(refused)? {
                    state.saw(s.flags, &state.master_final);
                    transport::publish(samples, s)?;
                    transport::notify(published);
                } else if let Some(s) = frame.decode::<StatsSample>().map_err(refused)? {
                    transport::publish(stats, s)?;
                } else {
                    return Err(refused(frame.unknown(&KNOWN)));
                }
            }
        }
        Ok(())
    }
}

/// Zenoh to the local services, until the run is over; the frames
/// delivered, and the round trip on the master's host.
pub fn inbound(options: &Options, net: &Net, state: &RunState) -> Result<Delivered, Failure> {
    let transport = Transport::open(&options.run, "tandem-bridge-in")?;
    let mut ports = Inbound::open(options.side, &transport)?;
    let mut delivered = 0;
    while !state.over(options.idle_timeout_ns) {
        if let Some(bytes) = net.receive(Duration::from_millis(20))? {
            ports.deliver(&bytes, state, net)?;
            delivered += 1;
        }
    }
    let round_trip = match &ports {
        Inbound::Master { round_trip, .. } => Some(round_trip),
        Inbound::Slave { .. } => None,
    };
    Ok(Delivered {
        frames: delivered,
        round_trip_us: round_trip.map(|r| r.histogram.summary()),
        round_trips_over_period: round_trip.map(|r| r.over_period),
    })
}

/// What the inbound direction did.
pub struct Delivered {
    frames: u64,
    round_trip_us: Option<Percentiles>,
    round_trips_over_period: Option<u64>,
}

/// The master's host's view of the loop across the network: each answer's
/// round trip on this host's clock, and those later than one period.
struct RoundTrip {
    histogram: LatencyHistogram,
    over_period: u64,
    cpu: tandem_runtime::stats::CpuMeter,
    next_report_ns: u64,
    buffer: Vec<u8>,
}

impl RoundTrip {
    fn new() -> Self {
        Self {
            histogram: LatencyHistogram::new(),
            over_period: 0,
            cpu: tandem_runtime::stats::CpuMeter::start(),
            next_report_ns: monotonic_ns() + STATS_PERIOD_NS,
            buffer: Vec::with_capacity(256),
        }
    }

    /// The master published on this host: one clock. A safe tick answers
    /// no sample, so it has no round trip.
    fn answered(&mut self, answer: &SlaveSample, state: &RunState) {
        if answer.flags.contains(Flags::SAFE_MODE) {
            return;
        }
        let round_trip_ns = monotonic_ns().saturating_sub(answer.master_publish_ns);
        self.histogram.record(round_trip_ns);
        let period_ns = state.period_ns.load(Ordering::Relaxed);
        if period_ns > 0 && round_trip_ns > period_ns {
            self.over_period += 1;
        }
    }

    /// Once a second, and with the slave's final answer, the figures go to
    /// the recorder's host as statistics of their own ([`ROLE_BRIDGE`]).
    fn report_when_due(&mut self, answer: &SlaveSample, net: &Net) -> Result<(), Failure> {
        let now = monotonic_ns();
        let last = answer.flags.contains(Flags::FINAL);
        if now < self.next_report_ns && !last {
            return Ok(());
        }
        self.next_report_ns = now + STATS_PERIOD_NS;
        let (cpu_ns, wall_ns) = self.cpu.elapsed();
        let stats = StatsSample {
            role: ROLE_BRIDGE,
            flags: if last { Flags::FINAL } else { Flags::empty() },
            t: answer.t,
            publish_ns: now,
            cpu_ns,
            wall_ns,
            counters: Counters {
                cycles: self.histogram.count(),
                deadline_misses: self.over_period,
                ..Counters::default()
            },
            latency: self.histogram.summary(),
        };
        frame::encode(&stats, &mut self.buffer);
        net.send(&self.buffer)
    }
}

/// Runs both directions; the first failure ends both and is returned.
pub fn run(options: Arc<Options>, net: Arc<Net>, state: Arc<RunState>) -> Result<Figures, Failure> {
    let cpu = tandem_runtime::stats::CpuMeter::start();
    let outbound_thread = {
        let (options, net, state) = (options.clone(), net.clone(), state.clone());
        std::thread::Builder::new()
            .name("tandem-bridge-out".into())
            .spawn(move || {
                let result = outbound(&options, &net, &state);
                if result.is_err() {
                    state.fail();
                }
                result
            })
            .map_err(|e| Failure::runtime(format!("starting the outbound thread: {e}")))?
    };
    let inbound_result = inbound(&options, &net, &state);
    if inbound_result.is_err() {
        state.fail();
    }
    let outbound_result = outbound_thread
        .join()
        .unwrap_or_else(|_| Err(Failure::runtime("the outbound thread panicked")));
    let delivered = inbound_result?;
    let frames_out = outbound_result?;
    let (cpu_ns, wall_ns) = cpu.elapsed();
    Ok(Figures {
        frames_out,
        frames_in: delivered.frames,
        round_trip_us: delivered.round_trip_us,
        round_trips_over_period: delivered.round_trips_over_period,
        cpu_percent: tandem_runtime::clock::cpu_percent(cpu_ns, wall_ns),
    })
}
