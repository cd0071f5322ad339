//! `tandem-zenoh-floor`: the floor under tandem-bridge, a bare Zenoh
//! ping-pong with the bridge's own session and QoS (the same code,
//! `tandem_bridge::session`: peer mode, TCP, no multicast scouting;
//! blocking congestion control, real-time priority, express), frames of the
//! bridge's sizes each way. The two-hosts bench sets the
//! bridged loop's round trip beside it, over the same veth pair.

use clap::{Parser, ValueEnum};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use tandem_bridge::session::{self, Inbox, zenoh_error};
use tandem_cli::{Exit, Failure, run_main};
use tandem_runtime::clock::{monotonic_ns, period_ns};
use tandem_runtime::stats::{LatencyHistogram, Percentiles};
use tandem_runtime::wire::{MASTER_SAMPLE_TYPE, MasterSample, SLAVE_SAMPLE_TYPE, SlaveSample};
use zenoh::Wait;
use zenoh::pubsub::Publisher;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Role {
    /// Sends at --rate and times each echo.
    Ping,
    /// Echoes every ping until the last.
    Pong,
}

#[derive(Parser)]
#[command(
    name = "tandem-zenoh-floor",
    version,
    about = "Zenoh's own round trip with tandem-bridge's session and QoS (the two-hosts bench's floor)",
    after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage]),
)]
struct Args {
    #[arg(long, value_enum)]
    role: Role,
    /// Zenoh endpoint to listen on, tcp/HOST:PORT.
    #[arg(long)]
    listen: Vec<String>,
    /// Zenoh endpoint to connect to, tcp/HOST:PORT.
    #[arg(long)]
    connect: Vec<String>,
    /// The ping-pong's name on the network; both sides must use the same.
    #[arg(long, default_value = "floor")]
    key: String,
    /// Pings a second.
    #[arg(long, default_value_t = 1000.0, value_parser = tandem_runtime::cli::rate_hz)]
    rate: f64,
    /// How long the ping sends (s).
    #[arg(long, default_value_t = 10.0, value_parser = tandem_runtime::cli::timeout_seconds)]
    seconds: f64,
    /// How long the ping waits for the pong's first answer (s).
    #[arg(long, default_value_t = 10.0, value_parser = tandem_runtime::cli::timeout_seconds)]
    connect_timeout: f64,
    /// Where the ping writes its figures (JSON).
    #[arg(long)]
    json: Option<PathBuf>,
}

/// A ping's bytes: a bridge frame of a master sample; a pong's: of a
/// slave sample. Each begins with the ping's number and send time.
fn frame_bytes(name: &str, size: usize) -> usize {
    1 + name.len() + 4 + size
}

/// The last ping's number: the pong ends on it.
const LAST: u64 = u64::MAX;
/// Numbers from here on are the pings sent until the pong first answers.
const PROBE: u64 = 1 << 62;
/// Pings at --rate after the first answer, before the figures start.
const WARM_UP_S: f64 = 0.2;

/// What the ping measured.
#[derive(serde::Serialize)]
struct FloorReport {
    rate_hz: f64,
    seconds: f64,
    ping_bytes: usize,
    pong_bytes: usize,
    sent: u64,
    answered: u64,
    round_trip_us: Percentiles,
    round_trips_over_period: u64,
}

/// The bridge's own session and QoS ([`tandem_bridge::session`]), under
/// the ping-pong's key.
fn open(
    args: &Args,
    out: &str,
    inbox: &str,
) -> Result<(zenoh::Session, Publisher<'static>, Inbox), Failure> {
    let session = session::open(&session::Endpoints {
        listen: args.listen.clone(),
        connect: args.connect.clone(),
        config: None,
    })?;
    let publisher = session::loop_publisher(&session, format!("tandem-floor/{}/{out}", args.key))?;
    let subscriber = session::inbox(&session, format!("tandem-floor/{}/{inbox}", args.key))?;
    Ok((session, publisher, subscriber))
}

fn stamp(bytes: &mut [u8], seq: u64, sent_ns: u64) {
    bytes[..8].copy_from_slice(&seq.to_le_bytes());
    bytes[8..16].copy_from_slice(&sent_ns.to_le_bytes());
}

fn read_stamp(bytes: &[u8]) -> Option<(u64, u64)> {
    let seq = u64::from_le_bytes(bytes.get(..8)?.try_into().ok()?);
    let sent = u64::from_le_bytes(bytes.get(8..16)?.try_into().ok()?);
    Some((seq, sent))
}

fn pong(args: &Args) -> Result<(), Failure> {
    let (_session, out, pings) = open(args, "pong", "ping")?;
    let mut answer = vec![0u8; frame_bytes(SLAVE_SAMPLE_TYPE, size_of::<SlaveSample>())];
    loop {
        let ping = pings.recv().map_err(zenoh_error("receiving"))?;
        let bytes = ping.payload().to_bytes();
        let Some((seq, sent)) = read_stamp(&bytes) else {
            continue;
        };
        stamp(&mut answer, seq, sent);
        out.put(answer.clone())
            .wait()
            .map_err(zenoh_error("sending"))?;
        if seq == LAST {
            // The ping may still be waiting for this one: let it leave.
            std::thread::sleep(Duration::from_millis(200));
            return Ok(());
        }
    }
}

/// Times every echo that comes back until `done`: (histogram, answered,
/// over one period), counting only pings sent after the warm-up.
fn receive(
    echoes: Inbox,
    first_counted: u64,
    period: u64,
    done: Arc<AtomicBool>,
) -> (LatencyHistogram, u64, u64) {
    let mut histogram = LatencyHistogram::new();
    let (mut answered, mut over) = (0, 0);
    while !done.load(Ordering::Relaxed) {
        let Ok(Some(echo)) = echoes.recv_timeout(Duration::from_millis(50)) else {
            continue;
        };
        let now = monotonic_ns();
        match read_stamp(&echo.payload().to_bytes()) {
            Some((seq, sent)) if (first_counted..PROBE).contains(&seq) => {
                let round_trip = now.saturating_sub(sent);
                histogram.record(round_trip);
                answered += 1;
                over += u64::from(round_trip > period);
            }
            _ => {}
        }
    }
    (histogram, answered, over)
}

/// Pings every 10 ms until the pong answers one: the peers have found
/// each other, however long the connection took.
fn await_pong(
    args: &Args,
    out: &Publisher<'_>,
    echoes: &Inbox,
    frame: &mut [u8],
) -> Result<(), Failure> {
    let give_up = monotonic_ns() + tandem_runtime::cli::seconds_to_ns(args.connect_timeout);
    for k in 0.. {
        if monotonic_ns() > give_up {
            return Err(Failure::runtime(format!(
                "no ping was answered within {} s: is the pong running on key {:?} and reachable \
                 (--connect {:?}, --listen {:?})?",
                args.connect_timeout, args.key, args.connect, args.listen
            )));
        }
        stamp(frame, PROBE + k, monotonic_ns());
        out.put(frame.to_vec())
            .wait()
            .map_err(zenoh_error("sending"))?;
        if let Ok(Some(_)) = echoes.recv_timeout(Duration::from_millis(10)) {
            break;
        }
    }
    Ok(())
}

fn ping(args: &Args) -> Result<(), Failure> {
    let (_session, out, echoes) = open(args, "ping", "pong")?;
    let mut frame = vec![0u8; frame_bytes(MASTER_SAMPLE_TYPE, size_of::<MasterSample>())];
    await_pong(args, &out, &echoes, &mut frame)?;
    let period = period_ns(args.rate);
    let warm_up = (WARM_UP_S * args.rate).ceil() as u64;
    let total = warm_up + (args.seconds * args.rate).round() as u64;
    let done = Arc::new(AtomicBool::new(false));
    let receiver = {
        let done = done.clone();
        std::thread::spawn(move || receive(echoes, warm_up, period, done))
    };
    let start = monotonic_ns();
    for seq in 0..total {
        tandem_runtime::clock::sleep_until(start + seq * period);
        stamp(&mut frame, seq, monotonic_ns());
        out.put(frame.clone())
            .wait()
            .map_err(zenoh_error("sending"))?;
    }
    stamp(&mut frame, LAST, monotonic_ns());
    out.put(frame.clone())
        .wait()
        .map_err(zenoh_error("sending"))?;
    std::thread::sleep(Duration::from_millis(500));
    done.store(true, Ordering::Relaxed);
    let (histogram, answered, over) = receiver.join().expect("the receiver does not panic");
    let report = FloorReport {
        rate_hz: args.rate,
        seconds: args.seconds,
        ping_bytes: frame.len(),
        pong_bytes: frame_bytes(SLAVE_SAMPLE_TYPE, size_of::<SlaveSample>()),
        sent: total - warm_up,
        answered,
        round_trip_us: histogram.summary(),
        round_trips_over_period: over,
    };
    println!(
        "tandem-zenoh-floor: {answered} of {} answered, round trip {}",
        report.sent, report.round_trip_us
    );
    if let Some(path) = &args.json {
        tandem_runtime::cli::write_json(path, &report)?;
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    run_main("tandem-zenoh-floor", || {
        let args = Args::parse();
        match args.role {
            Role::Ping => ping(&args),
            Role::Pong => pong(&args),
        }
    })
}
