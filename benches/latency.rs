//! Cross-process latency of one fixed-layout sample (`MasterSample`, 160
//! bytes): Tandem's transport busy-poll and event-woken beside its floor,
//! iceoryx2's own API with its default settings and nothing of Tandem's
//! (same two processes, payload, clock and histogram), next to Unix domain
//! sockets and TCP loopback, in the same run. The bench re-runs itself as the echo
//! process. One-way is echo → bench (both read CLOCK_MONOTONIC); round trip
//! is bench → echo → bench. Prints a table and writes `target/latency.csv`.
//!
//! Tandem and its floor are measured in alternating rounds (the floor first
//! in even rounds, Tandem first in odd ones), because a single pass each is
//! dominated by which ran first: the ratio is the median of the rounds',
//! printed with its range and with the floor's own p50 spread across
//! rounds, the platform's noise for the same code.
//!
//! `cargo bench --bench latency` (LATENCY_SAMPLES=N per round, default
//! 20000; LATENCY_ROUNDS=R, default 6); `cargo test --release -p
//! tandem-benches --bench latency` runs every transport, the floor's
//! included, on 2 rounds of 300 samples and checks each exchange came back.

use hdrhistogram::Histogram;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::ipc;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Child, Command};
use std::time::Duration;
use tandem_runtime::clock::monotonic_ns;
use tandem_runtime::transport::{self, Transport};
use tandem_runtime::wire::{MasterSample, RunId, SlaveSample};

const ROLE: &str = "TANDEM_LATENCY_ECHO";
const WARMUP: u64 = 1000;
const DONE: u64 = u64::MAX;

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    IoxPoll,
    IoxEvent,
    BarePoll,
    BareEvent,
    Uds,
    Tcp,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::IoxPoll => "iceoryx2 busy-poll",
            Kind::IoxEvent => "iceoryx2 event-woken",
            Kind::BarePoll => "floor: iox2 API busy-poll",
            Kind::BareEvent => "floor: iox2 API event",
            Kind::Uds => "unix domain socket",
            Kind::Tcp => "tcp loopback",
        }
    }
    fn tag(self) -> &'static str {
        match self {
            Kind::IoxPoll => "iox-poll",
            Kind::IoxEvent => "iox-event",
            Kind::BarePoll => "bare-poll",
            Kind::BareEvent => "bare-event",
            Kind::Uds => "uds",
            Kind::Tcp => "tcp",
        }
    }

    fn woken(self) -> bool {
        matches!(self, Kind::IoxEvent | Kind::BareEvent)
    }
}

fn bytes_of(sample: &MasterSample) -> &[u8] {
    // SAFETY: MasterSample is repr(C) plain data without padding.
    unsafe {
        std::slice::from_raw_parts(
            (sample as *const MasterSample).cast::<u8>(),
            size_of::<MasterSample>(),
        )
    }
}

fn sample_of(bytes: &[u8]) -> MasterSample {
    assert_eq!(bytes.len(), size_of::<MasterSample>());
    // SAFETY: every bit pattern is a valid MasterSample (integers and floats).
    unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<MasterSample>()) }
}

fn run_id(tag: &str, round: usize) -> RunId {
    RunId::new(&format!("lat-{tag}-{round}-{}", std::process::id())).unwrap()
}

/// Answers pings with pongs until the closing one: `take` the next ping,
/// `wait` between polls, `answer` with its pong.
fn echo_loop(
    mut take: impl FnMut() -> Option<MasterSample>,
    mut wait: impl FnMut(),
    mut answer: impl FnMut(SlaveSample),
) {
    let mut sample = SlaveSample::default();
    loop {
        let ping = loop {
            if let Some(p) = take() {
                break p;
            }
            wait();
        };
        sample.master_seq = ping.seq;
        sample.publish_ns = monotonic_ns();
        answer(sample);
        if ping.seq == DONE {
            return;
        }
    }
}

/// Between two polls: the event's wake-up, or a spin.
fn waiter(listener: Option<&Listener<ipc::Service>>) -> impl FnMut() + '_ {
    move || match listener {
        Some(l) => {
            let _ = l.timed_wait(|_| {}, Duration::from_millis(100));
        }
        None => std::hint::spin_loop(),
    }
}

/// The echo side.
fn echo(kind: &str, target: &str) {
    let woken = kind.ends_with("event");
    match kind {
        "iox-poll" | "iox-event" => {
            let run = RunId::new(target).unwrap();
            let t = Transport::open(&run, "latency-echo").unwrap();
            let pings = transport::subscriber(&t.master_service().unwrap(), 16).unwrap();
            let pongs = transport::publisher(&t.slave_service().unwrap()).unwrap();
            let ping_events = transport::listener(&t.master_event().unwrap()).unwrap();
            let pong_events = transport::notifier(&t.slave_event().unwrap()).unwrap();
            echo_loop(
                || transport::take(&pings).unwrap(),
                waiter(woken.then_some(&ping_events)),
                |pong| {
                    transport::publish(&pongs, pong).unwrap();
                    if woken {
                        let _ = pong_events.notify();
                    }
                },
            );
        }
        "bare-poll" | "bare-event" => {
            let ends = bare::Ends::<SlaveSample, MasterSample>::open(target, "pong", "ping");
            echo_loop(
                || ends.take(),
                waiter(woken.then_some(&ends.listener)),
                |pong| ends.send(pong, woken),
            );
        }
        _ => echo_stream(kind, target),
    }
}

fn echo_stream(kind: &str, target: &str) {
    let mut stream: Box<dyn ReadWrite> = if kind == "uds" {
        Box::new(UnixStream::connect(target).unwrap())
    } else {
        let s = TcpStream::connect(target).unwrap();
        s.set_nodelay(true).unwrap();
        Box::new(s)
    };
    let mut buf = [0u8; size_of::<MasterSample>()];
    loop {
        stream.read_exact(&mut buf).unwrap();
        let mut ping = sample_of(&buf);
        let done = ping.seq == DONE;
        ping.publish_ns = monotonic_ns();
        stream.write_all(bytes_of(&ping)).unwrap();
        if done {
            return;
        }
    }
}

/// The floor: iceoryx2's API as its examples use it, a node and services
/// with the default settings, plain loan-write-send and receive.
mod bare {
    use iceoryx2::port::listener::Listener;
    use iceoryx2::port::notifier::Notifier;
    use iceoryx2::port::publisher::Publisher;
    use iceoryx2::port::subscriber::Subscriber;
    use iceoryx2::prelude::*;
    use iceoryx2::service::port_factory::publish_subscribe;
    use std::fmt::Debug;

    /// One side's ends: it publishes `Out` and notifies, takes `In` and listens.
    pub struct Ends<
        Out: ZeroCopySend + Debug + Copy + 'static,
        In: ZeroCopySend + Debug + Copy + 'static,
    > {
        pub publisher: Publisher<ipc::Service, Out, ()>,
        pub subscriber: Subscriber<ipc::Service, In, ()>,
        pub notifier: Notifier<ipc::Service>,
        pub listener: Listener<ipc::Service>,
        out_service: publish_subscribe::PortFactory<ipc::Service, Out, ()>,
        _node: Node<ipc::Service>,
    }

    impl<Out: ZeroCopySend + Debug + Copy + 'static, In: ZeroCopySend + Debug + Copy + 'static>
        Ends<Out, In>
    {
        /// Services `{prefix}/{out}`, `{prefix}/{inbound}` and their events.
        pub fn open(prefix: &str, out: &str, inbound: &str) -> Self {
            let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
            let name = |n: &str| ServiceName::new(&format!("{prefix}/{n}")).unwrap();
            let out_service = node
                .service_builder(&name(out))
                .publish_subscribe::<Out>()
                .open_or_create()
                .unwrap();
            let publisher = out_service.publisher_builder().create().unwrap();
            let subscriber = node
                .service_builder(&name(inbound))
                .publish_subscribe::<In>()
                .open_or_create()
                .unwrap()
                .subscriber_builder()
                .create()
                .unwrap();
            let event = |n: &str| {
                node.service_builder(&name(&format!("{n}-event")))
                    .event()
                    .open_or_create()
                    .unwrap()
            };
            let notifier = event(out).notifier_builder().create().unwrap();
            let listener = event(inbound).listener_builder().create().unwrap();
            Self {
                publisher,
                subscriber,
                notifier,
                listener,
                out_service,
                _node: node,
            }
        }

        pub fn send(&self, value: Out, notify: bool) {
            self.publisher
                .loan_uninit()
                .unwrap()
                .write_payload(value)
                .send()
                .unwrap();
            if notify {
                let _ = self.notifier.notify();
            }
        }

        pub fn take(&self) -> Option<In> {
            self.subscriber.receive().unwrap().map(|s| *s.payload())
        }

        /// Whether the other side's subscriber is there.
        pub fn peer_subscribed(&self) -> bool {
            self.out_service.dynamic_config().number_of_subscribers() > 0
        }
    }
}

trait ReadWrite: Read + Write {}
impl<T: Read + Write> ReadWrite for T {}

fn spawn_echo(kind: Kind, target: &str) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .env(ROLE, format!("{}|{target}", kind.tag()))
        .spawn()
        .unwrap()
}

struct Result {
    kind: Kind,
    samples: u64,
    one_way: Histogram<u64>,
    round_trip: Histogram<u64>,
}

impl Result {
    fn new(kind: Kind, samples: u64) -> Self {
        Self {
            kind,
            samples,
            one_way: histogram(),
            round_trip: histogram(),
        }
    }

    /// Another round of the same transport counted in.
    fn absorb(&mut self, round: &Result) {
        self.samples += round.samples;
        self.one_way.add(&round.one_way).unwrap();
        self.round_trip.add(&round.round_trip).unwrap();
    }

    fn one_way_p50_us(&self) -> f64 {
        self.one_way.value_at_quantile(0.5).max(1) as f64 / 1e3
    }

    /// One exchange: sent by us at `sent`, echoed at `echoed`, back at `now`
    /// (warm-up and the closing sample are not counted).
    fn record(&mut self, i: u64, sent: u64, echoed: u64, now: u64) {
        if (WARMUP..WARMUP + self.samples).contains(&i) {
            self.round_trip.saturating_record(now - sent);
            self.one_way
                .saturating_record(now.saturating_sub(echoed).max(1));
        }
    }
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).unwrap()
}

/// The bench's side of a ping-pong: `send` a ping, `take` the pong,
/// `wait` between polls; the closing ping ends the echo.
fn ping_pong(
    kind: Kind,
    samples: u64,
    mut send: impl FnMut(MasterSample),
    mut take: impl FnMut() -> Option<SlaveSample>,
    mut wait: impl FnMut(),
) -> Result {
    let mut result = Result::new(kind, samples);
    for i in 0..WARMUP + samples + 1 {
        let seq = if i == WARMUP + samples { DONE } else { i };
        let sent = monotonic_ns();
        send(MasterSample {
            seq,
            publish_ns: sent,
            ..Default::default()
        });
        let pong = loop {
            if let Some(p) = take() {
                break p;
            }
            wait();
        };
        result.record(i, sent, pong.publish_ns, monotonic_ns());
    }
    result
}

fn measure_iceoryx2(kind: Kind, samples: u64, round: usize) -> Result {
    let run = run_id(kind.tag(), round);
    let t = Transport::open(&run, "latency-bench").unwrap();
    let ping_service = t.master_service().unwrap();
    let pings = transport::publisher(&ping_service).unwrap();
    let pongs = transport::subscriber(&t.slave_service().unwrap(), 16).unwrap();
    let ping_events = transport::notifier(&t.master_event().unwrap()).unwrap();
    let pong_events = transport::listener(&t.slave_event().unwrap()).unwrap();
    let mut child = spawn_echo(kind, run.as_str());
    while transport::subscriber_count(&ping_service) == 0 {
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(50));
    let woken = kind.woken();
    let result = ping_pong(
        kind,
        samples,
        |ping| {
            transport::publish(&pings, ping).unwrap();
            if woken {
                let _ = ping_events.notify();
            }
        },
        || transport::take(&pongs).unwrap(),
        waiter(woken.then_some(&pong_events)),
    );
    child.wait().unwrap();
    result
}

/// The same exchange on iceoryx2's own API ([`bare`]): the floor.
fn measure_bare(kind: Kind, samples: u64, round: usize) -> Result {
    let prefix = format!("tandem-floor-{}-{round}-{}", kind.tag(), std::process::id());
    let ends = bare::Ends::<MasterSample, SlaveSample>::open(&prefix, "ping", "pong");
    let mut child = spawn_echo(kind, &prefix);
    while !ends.peer_subscribed() {
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(50));
    let woken = kind.woken();
    let result = ping_pong(
        kind,
        samples,
        |ping| ends.send(ping, woken),
        || ends.take(),
        waiter(woken.then_some(&ends.listener)),
    );
    child.wait().unwrap();
    result
}

fn measure_stream(kind: Kind, samples: u64) -> Result {
    let (mut stream, mut child): (Box<dyn ReadWrite>, Child) = if kind == Kind::Uds {
        let path = std::env::temp_dir().join(format!("tandem-lat-{}.sock", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let listener = UnixListener::bind(&path).unwrap();
        let child = spawn_echo(kind, path.to_str().unwrap());
        let (s, _) = listener.accept().unwrap();
        let _ = std::fs::remove_file(&path);
        (Box::new(s), child)
    } else {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let child = spawn_echo(kind, &addr);
        let (s, _) = listener.accept().unwrap();
        s.set_nodelay(true).unwrap();
        (Box::new(s), child)
    };
    let mut result = Result::new(kind, samples);
    let mut buf = [0u8; size_of::<MasterSample>()];
    for i in 0..WARMUP + samples + 1 {
        let seq = if i == WARMUP + samples { DONE } else { i };
        let sent = monotonic_ns();
        let ping = MasterSample {
            seq,
            publish_ns: sent,
            ..Default::default()
        };
        stream.write_all(bytes_of(&ping)).unwrap();
        stream.read_exact(&mut buf).unwrap();
        let now = monotonic_ns();
        result.record(i, sent, sample_of(&buf).publish_ns, now);
    }
    child.wait().unwrap();
    result
}

/// Tandem's transport against its floor over rounds of alternating order.
struct Comparison {
    ours: Kind,
    floor: Kind,
    /// One-way p50 (µs) of each round: (Tandem, floor).
    rounds: Vec<(f64, f64)>,
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    (values[(n - 1) / 2] + values[n / 2]) / 2.0
}

fn range(values: &[f64]) -> (f64, f64) {
    let low = values.iter().copied().fold(f64::INFINITY, f64::min);
    (low, values.iter().copied().fold(low, f64::max))
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let ratios: Vec<f64> = self.rounds.iter().map(|(o, b)| o / b).collect();
        let floors: Vec<f64> = self.rounds.iter().map(|r| r.1).collect();
        let (r0, r1) = range(&ratios);
        let (f0, f1) = range(&floors);
        write!(
            f,
            "one-way p50: {} / {} = {:.2}x, the median of {} rounds (range {r0:.2}-{r1:.2}x; \
             target <= 1.3x); the floor's own p50 across rounds {f0:.2}-{f1:.2} µs ({:.2}x)",
            self.ours.name(),
            self.floor.name(),
            median(ratios.clone()),
            ratios.len(),
            f1 / f0,
        )
    }
}

/// `rounds` rounds of Tandem's transport and its floor, the floor first in
/// even rounds: each transport's samples pooled, and each round's p50s.
fn interleaved(
    ours: Kind,
    floor: Kind,
    samples: u64,
    rounds: usize,
) -> (Result, Result, Comparison) {
    let mut pooled = (Result::new(ours, 0), Result::new(floor, 0));
    let mut comparison = Comparison {
        ours,
        floor,
        rounds: Vec::new(),
    };
    for round in 0..rounds {
        let (o, b) = if round % 2 == 0 {
            let b = measure_bare(floor, samples, round);
            (measure_iceoryx2(ours, samples, round), b)
        } else {
            let o = measure_iceoryx2(ours, samples, round);
            (o, measure_bare(floor, samples, round))
        };
        comparison
            .rounds
            .push((o.one_way_p50_us(), b.one_way_p50_us()));
        pooled.0.absorb(&o);
        pooled.1.absorb(&b);
    }
    (pooled.0, pooled.1, comparison)
}

const QUANTILES: [(&str, f64); 5] = [
    ("p50", 0.5),
    ("p90", 0.9),
    ("p99", 0.99),
    ("p99.9", 0.999),
    ("p99.99", 0.9999),
];

fn row(h: &Histogram<u64>) -> Vec<f64> {
    let mut v: Vec<f64> = QUANTILES
        .iter()
        .map(|(_, q)| h.value_at_quantile(*q) as f64 / 1e3)
        .collect();
    v.push(h.max() as f64 / 1e3);
    v
}

fn main() {
    if let Ok(role) = std::env::var(ROLE) {
        let (kind, target) = role.split_once('|').unwrap();
        echo(kind, target);
        return;
    }
    // `cargo bench` passes --bench; `cargo test` runs it as a short check.
    let benched = std::env::args().any(|a| a == "--bench");
    let samples: u64 = std::env::var("LATENCY_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(if benched { 20_000 } else { 300 });
    let rounds: usize = std::env::var("LATENCY_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(if benched { 6 } else { 2 })
        .max(1);
    let mut results = Vec::new();
    let mut comparisons = Vec::new();
    for (ours, floor) in [
        (Kind::IoxPoll, Kind::BarePoll),
        (Kind::IoxEvent, Kind::BareEvent),
    ] {
        let (ours, floor, comparison) = interleaved(ours, floor, samples, rounds);
        results.extend([floor, ours]);
        comparisons.push(comparison);
    }
    results.push(measure_stream(Kind::Uds, samples));
    results.push(measure_stream(Kind::Tcp, samples));
    let header: Vec<&str> = QUANTILES.iter().map(|(n, _)| *n).chain(["max"]).collect();
    println!(
        "\ncross-process latency of a {}-byte sample, µs: {samples} samples a round, \
         {rounds} rounds of Tandem and its floor, one of each socket",
        size_of::<MasterSample>()
    );
    println!(
        "{:<24} {:<10} {}",
        "transport",
        "measure",
        header.iter().map(|h| format!("{h:>9}")).collect::<String>()
    );
    let mut csv = format!("transport,measure,{}\n", header.join(","));
    for r in &results {
        for (measure, h) in [("one-way", &r.one_way), ("round-trip", &r.round_trip)] {
            let values = row(h);
            println!(
                "{:<24} {:<10} {}",
                r.kind.name(),
                measure,
                values
                    .iter()
                    .map(|v| format!("{v:>9.2}"))
                    .collect::<String>()
            );
            csv.push_str(&format!(
                "{},{measure},{}\n",
                r.kind.name(),
                values
                    .iter()
                    .map(|v| format!("{v:.3}"))
                    .collect::<Vec<_>>()
                    .join(",")
            ));
        }
    }
    for comparison in &comparisons {
        println!("{comparison}");
    }
    let p50 = |kind: Kind| {
        let r = results.iter().find(|r| r.kind == kind).expect("measured");
        r.one_way_p50_us()
    };
    let ratio = p50(Kind::Uds) / p50(Kind::IoxPoll);
    println!("one-way p50: unix domain socket / iceoryx2 busy-poll = {ratio:.1}x (target >= 3x)");
    for r in &results {
        let counted = r.one_way.len();
        assert_eq!(
            counted,
            r.samples,
            "{}: {counted} of {samples} exchanges",
            r.kind.name()
        );
    }
    if benched {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/latency.csv");
        std::fs::write(&path, csv).unwrap();
        println!("csv: {}", path.display());
    }
}
