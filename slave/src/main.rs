//! `tandem-slave`: the slave controller and plant. For each master sample it
//! computes v = u + K (y - x), publishes its own sample, and integrates its
//! plant over the period with v held.

use clap::Parser;
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;
use tandem::alloc_count::LoopResources;
use tandem::cli::{GainArgs, RunArgs, write_json};
use tandem::clock::{monotonic_ns, sleep_until, tighten_timer_slack};
use tandem::exit::{Exit, Failure, run_main};
use tandem::shutdown::StopFlag;
use tandem::sim::{SlaveSide, Tick};
use tandem::stats::{LoopStats, Miss, MissLog};
use tandem::transport::{self, Transport};
use tandem::wire::{
    FLAG_CROSSED, FLAG_DEADLINE_MISS, FLAG_FINAL, FLAG_GAP, FLAG_LOCKSTEP, FLAG_SAFE_MODE,
    MasterSample, ROLE_SLAVE, SlaveSample,
};
use tandem::{Config, Mode, State};

#[derive(Parser)]
#[command(
    name = "tandem-slave",
    version,
    about = "Slave controller and plant of the Tandem loop"
)]
struct Args {
    #[command(flatten)]
    run: RunArgs,
    #[command(flatten)]
    gain: GainArgs,
    /// Loop rate (Hz), overriding the config; must match the master's.
    #[arg(long)]
    rate: Option<f64>,
    /// Run length (s), overriding the config (sizes the trace).
    #[arg(long)]
    duration: Option<f64>,
    /// A sample later than this after the master's publish is a deadline miss (µs; default half the period).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=60_000_000))]
    deadline_us: Option<u64>,
    /// Write every tick (master and slave) as CSV at exit, in the reference simulator's format.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// How long to wait for the first master sample (s).
    #[arg(long, default_value_t = 30.0, value_parser = tandem::cli::timeout_seconds)]
    start_timeout: f64,
    /// Real time: no master sample for this many periods puts the slave in safe mode.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    watchdog_periods: u64,
    /// The input held in safe mode: zero force, or the last v.
    #[arg(long, value_enum, default_value_t = SafeInput::Zero)]
    safe_input: SafeInput,
    /// Lockstep: no master sample for this long means the master is lost (ms).
    /// Real time: leave safe mode with exit 5 after this long (0 = stay until a master returns).
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(0..=86_400_000))]
    peer_timeout_ms: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum SafeInput {
    Zero,
    Hold,
}

/// The slave while its master is missing: it keeps its own clock, applies
/// the safe input, and flags every sample.
#[derive(Debug, Clone, Copy)]
struct SafeMode {
    since_ns: u64,
    next_tick_ns: u64,
    /// Safe ticks so far: the plant has advanced this far past the last answered tick.
    ticks: u64,
}

/// Counts allocations, so the stats can show the loop makes none.
#[global_allocator]
static ALLOCATOR: tandem::alloc_count::CountingAllocator = tandem::alloc_count::CountingAllocator;

fn main() -> std::process::ExitCode {
    run_main("tandem-slave", || run(Args::parse()))
}

/// How a wait for the next master sample ended.
enum Next {
    Sample(MasterSample),
    Stopped,
    Lost,
}

/// The longest single sleep on the master's event.
const MAX_EVENT_WAIT_NS: u64 = 50_000_000;

/// Receives master samples: sleeps until just before the next expected
/// sample, spins briefly, and otherwise sleeps on the master's event, so it
/// is fast without burning a core.
struct MasterInbox {
    samples: transport::MasterSubscriber,
    events: transport::EventListener,
    period_ns: u64,
    spin_ns: u64,
}

impl MasterInbox {
    fn next(
        &self,
        last: Option<&MasterSample>,
        give_up_ns: u64,
        stop: &StopFlag,
    ) -> Result<Next, Failure> {
        if let Some(sample) = transport::take(&self.samples)? {
            return Ok(Next::Sample(sample));
        }
        if let Some(last) = last.filter(|s| s.flags & FLAG_LOCKSTEP == 0) {
            let expected = last.publish_ns + self.period_ns;
            let wake = expected.saturating_sub(self.spin_ns);
            if monotonic_ns() < wake {
                sleep_until(wake);
            }
            let spin_end = expected + self.spin_ns;
            while monotonic_ns() < spin_end {
                if let Some(sample) = transport::take(&self.samples)? {
                    return Ok(Next::Sample(sample));
                }
                std::hint::spin_loop();
            }
        }
        loop {
            if let Some(sample) = transport::take(&self.samples)? {
                return Ok(Next::Sample(sample));
            }
            if stop.requested() {
                return Ok(Next::Stopped);
            }
            let now = monotonic_ns();
            if now >= give_up_ns {
                return Ok(Next::Lost);
            }
            // Bounded, so a stop request is seen within MAX_EVENT_WAIT_NS even
            // if its signal lands on another thread.
            let wait_ns = (give_up_ns - now).min(MAX_EVENT_WAIT_NS);
            transport::wait_for_event(&self.events, wait_ns);
        }
    }

    /// Drops wake-ups already consumed by a successful receive.
    fn clear_events(&self) {
        let _ = self.events.try_wait(|_| {});
    }
}

fn run(args: Args) -> Result<(), Failure> {
    let config = args.run.config(args.rate, args.duration)?;
    let run_id = args.run.run_id()?;
    let gains = args.gain.require(&config.plant)?;
    check_outputs(&args, &config)?;
    let period_ns = (1e9 / config.timing.rate_hz).round() as u64;
    let deadline_ns = args
        .deadline_us
        .map(|us| us * 1000)
        .unwrap_or(period_ns / 2);
    let stop =
        StopFlag::install().map_err(|e| Failure::runtime(format!("signal handlers: {e}")))?;
    tighten_timer_slack();
    tandem::realtime::apply("tandem-slave", &args.run.realtime);

    let transport = Transport::open(&run_id, "tandem-slave")?;
    let inbox = MasterInbox {
        // 100 ms of master samples: a VM stall of tens of ms at 10 kHz must
        // delay answers, not lose them.
        samples: transport::subscriber(
            &transport.master_service()?,
            ((config.timing.rate_hz * 0.1).ceil() as usize).max(64),
        )?,
        events: transport::listener(&transport.master_event()?)?,
        period_ns,
        spin_ns: args.run.spin_us * 1000,
    };
    let publisher = transport::publisher(&transport.slave_service()?)?;
    let notifier = transport::notifier(&transport.slave_event()?)?;
    let stats_publisher = transport::publisher(&transport.stats_service()?)?;

    let mut trace: Vec<Tick> = if args.trace.is_some() {
        Vec::with_capacity(config.timing.last_tick() as usize + 1)
    } else {
        Vec::new()
    };
    let mut trace_overflow = 0u64;
    let scenario = config.scenario_id();
    let mut slave = SlaveSide::new(&config, gains.k);
    let mut stats = LoopStats::new(ROLE_SLAVE);
    let mut misses = MissLog::new();
    let mut resources = LoopResources::default();
    // After a second of cycles every page the loop uses has been touched.
    let warm_cycles = config.timing.rate_hz.ceil() as u64;
    tandem::alloc_count::prefault_stack();
    let mut last: Option<MasterSample> = None;
    let mut held_input = 0.0;
    let mut crossed = false;
    let mut stale = 0u64;
    let mut peer_lost = false;
    let mut diverged_at: Option<u64> = None;
    let mut safe: Option<SafeMode> = None;
    let mut safe_ticks_total = 0u64;
    // Sequence of our own samples: answers and safe ticks alike, never reset.
    let mut published = 0u64;
    let mut watchdog_trips = 0u64;
    let mut resyncs = 0u64;
    let mut stream: Option<u64> = None;
    let mut next_stats_ns = monotonic_ns() + 1_000_000_000;
    let mut last_receive_ns = monotonic_ns();
    eprintln!("tandem-slave: ready (run {run_id}, gain {})", gains.origin);

    loop {
        let lockstep = last.is_some_and(|m| m.flags & FLAG_LOCKSTEP != 0);
        let give_up = match (&last, &safe) {
            (None, _) => last_receive_ns + tandem::cli::seconds_to_ns(args.start_timeout),
            (Some(_), Some(mode)) => mode.next_tick_ns,
            (Some(_), None) if lockstep => last_receive_ns + args.peer_timeout_ms * 1_000_000,
            (Some(_), None) => last_receive_ns + args.watchdog_periods * period_ns,
        };
        let master = match inbox.next(last.as_ref(), give_up, &stop)? {
            Next::Sample(sample) => sample,
            Next::Stopped => break,
            Next::Lost if last.is_none() || lockstep => {
                peer_lost = true;
                break;
            }
            Next::Lost => {
                // Real time, master missing: safe mode on our own clock.
                let now = monotonic_ns();
                // No log here: the trip is in the samples' flags (the recorder
                // logs it) and in the counts printed at exit.
                let mode = safe.get_or_insert_with(|| {
                    watchdog_trips += 1;
                    SafeMode {
                        since_ns: now,
                        next_tick_ns: now,
                        ticks: 0,
                    }
                });
                if args.peer_timeout_ms > 0
                    && now > mode.since_ns + args.peer_timeout_ms * 1_000_000
                {
                    peer_lost = true;
                    break;
                }
                let input = match args.safe_input {
                    SafeInput::Zero => 0.0,
                    SafeInput::Hold => held_input,
                };
                let previous = last.expect("safe mode follows a sample");
                let x = State::from(previous.state);
                let sample = SlaveSample {
                    seq: published,
                    master_seq: previous.seq,
                    t: previous.t + (mode.ticks + 1) as f64 / config.timing.rate_hz,
                    master_publish_ns: previous.publish_ns,
                    receive_ns: now,
                    publish_ns: monotonic_ns(),
                    state: (*slave.state()).into(),
                    input,
                    error: slave.error(&x).into(),
                    mode: slave.mode().number(),
                    flags: FLAG_SAFE_MODE,
                };
                transport::publish(&publisher, sample)?;
                published += 1;
                slave.advance(input);
                mode.ticks += 1;
                mode.next_tick_ns += period_ns;
                safe_ticks_total += 1;
                continue;
            }
        };
        let receive_ns = monotonic_ns();
        last_receive_ns = receive_ns;
        if master.scenario != scenario {
            return Err(Failure::usage(format!(
                "the master runs another scenario (id {:016x}, ours {scenario:016x}): \
                 give both processes the same --config and --rate",
                master.scenario
            )));
        }
        let mut flags = 0;
        let new_stream = stream != Some(master.stream);
        let expected_seq = match (new_stream, last) {
            (true, _) | (_, None) => master.seq,
            (false, Some(previous)) => previous.seq + 1 + safe.map_or(0, |m| m.ticks),
        };
        if new_stream {
            if stream.is_some() {
                resyncs += 1;
            }
            stream = Some(master.stream);
        } else if master.seq < expected_seq {
            // Already covered: a late sample, or one the safe mode ticked past.
            stale += 1;
            if master.flags & FLAG_FINAL != 0 {
                // The master's last word still ends the run.
                last = Some(master);
                break;
            }
            continue;
        }
        safe = None;
        if master.seq > expected_seq {
            // Lost samples: keep the plant on the master's clock, input held.
            let gap = master.seq - expected_seq;
            stats.lost_samples += gap;
            flags |= FLAG_GAP;
            for _ in 0..gap {
                slave.advance(held_input);
            }
        }
        let x = State::from(master.state);
        let v = slave.control(&x, master.input);
        let e = slave.error(&x);
        if !(v.is_finite() && e.norm().is_finite()) {
            // An unstable gain overflowed: stop before NaN reaches a sample.
            diverged_at = Some(master.seq);
            break;
        }
        if crossed {
            flags |= FLAG_CROSSED;
        }
        let mut answer = SlaveSample {
            seq: published,
            master_seq: master.seq,
            t: master.t,
            master_publish_ns: master.publish_ns,
            receive_ns,
            publish_ns: 0,
            state: (*slave.state()).into(),
            input: v,
            error: e.into(),
            mode: slave.mode().number(),
            flags: flags | (master.flags & FLAG_FINAL),
        };
        let publish_ns = monotonic_ns();
        let latency = publish_ns.saturating_sub(master.publish_ns);
        if latency > deadline_ns {
            answer.flags |= FLAG_DEADLINE_MISS;
            stats.deadline_misses += 1;
            misses.push(Miss {
                master_seq: master.seq,
                master_publish_ns: master.publish_ns,
                publish_ns,
            });
        }
        answer.publish_ns = publish_ns;
        transport::publish(&publisher, answer)?;
        published += 1;
        if master.flags & FLAG_LOCKSTEP != 0 {
            // Only a lockstep master sleeps on our answers.
            let _ = notifier.notify();
        }
        inbox.clear_events();
        stats.latency.record(latency);
        stats
            .receive
            .record(receive_ns.saturating_sub(master.publish_ns));
        stats.cycles += 1;
        if stats.cycles == warm_cycles {
            resources.mark_warm();
        }
        resources.check_faults(monotonic_ns());
        stats.last_t = master.t;
        if args.trace.is_some() {
            if trace.len() < trace.capacity() {
                trace.push(Tick {
                    k: master.seq,
                    t: master.t,
                    x,
                    y: *slave.state(),
                    u: master.input,
                    v,
                    mode_x: Mode::from_number(master.mode).unwrap_or(Mode::Free),
                    mode_y: slave.mode(),
                });
            } else {
                trace_overflow += 1;
            }
        }
        last = Some(master);
        if master.flags & FLAG_FINAL != 0 {
            break;
        }
        let report = slave.advance(v);
        held_input = v;
        crossed = report.crossings > 0;
        stats.crossings += u64::from(report.crossings);
        if publish_ns >= next_stats_ns {
            transport::publish(&stats_publisher, stats.wire(0))?;
            next_stats_ns += 1_000_000_000;
        }
    }
    let usage = resources.usage();
    transport::publish(&stats_publisher, stats.wire(FLAG_FINAL))?;
    if let Some(path) = &args.trace {
        write_trace(path, &trace)?;
        if trace_overflow > 0 {
            eprintln!(
                "tandem-slave: warning: trace full, {trace_overflow} ticks not traced (raise --duration)"
            );
        }
    }
    let faults = Faults {
        stale,
        safe_ticks: safe_ticks_total,
        watchdog_trips,
        resyncs,
        usage,
    };
    report(
        &args,
        &config,
        &run_id.to_string(),
        &stats,
        deadline_ns,
        faults,
        stop.requested(),
        peer_lost,
        last.as_ref(),
        &slave,
        &misses,
    )?;
    if let Some(tick) = diverged_at {
        return Err(Failure::runtime(format!(
            "the loop diverged at tick {tick}: v or the error is no longer finite \
             (the gain does not stabilize this plant); stopped before sending it"
        )));
    }
    if peer_lost {
        return Err(Failure::new(
            Exit::PeerLost,
            match last {
                None => format!("no master sample within {} s", args.start_timeout),
                Some(s) => format!(
                    "no master sample for {} ms after tick {}",
                    args.peer_timeout_ms, s.seq
                ),
            },
        ));
    }
    Ok(())
}

/// Longest trace `--trace` keeps in memory (about 1 GB of ticks).
const MAX_TRACE_TICKS: u64 = 10_000_000;

/// Output paths and the trace's size, checked before anything is created.
fn check_outputs(args: &Args, config: &Config) -> Result<(), Failure> {
    args.run.check_outputs()?;
    if let Some(path) = &args.trace {
        tandem::cli::check_output("--trace", path)?;
        let ticks = config.timing.last_tick() + 1;
        if ticks > MAX_TRACE_TICKS {
            return Err(Failure::usage(format!(
                "--trace keeps every tick in memory: {ticks} ticks (--duration x --rate) \
                 exceed its {MAX_TRACE_TICKS}; trace a shorter run"
            )));
        }
    }
    Ok(())
}

fn write_trace(path: &std::path::Path, trace: &[Tick]) -> Result<(), Failure> {
    let fail =
        |e: std::io::Error| Failure::runtime(format!("cannot write trace {}: {e}", path.display()));
    let file = std::fs::File::create(path).map_err(fail)?;
    let mut out = std::io::BufWriter::new(file);
    writeln!(out, "{}", Tick::CSV_HEADER).map_err(fail)?;
    for tick in trace {
        writeln!(out, "{}", tick.csv_row()).map_err(fail)?;
    }
    out.flush().map_err(fail)
}

/// What the watchdog and stream tracking saw.
#[derive(Debug, Clone)]
struct Faults {
    stale: u64,
    safe_ticks: u64,
    watchdog_trips: u64,
    resyncs: u64,
    /// Allocations and page faults of the loop after its first second.
    usage: tandem::alloc_count::LoopUsage,
}

#[allow(clippy::too_many_arguments)]
fn report(
    args: &Args,
    config: &Config,
    run_id: &str,
    stats: &LoopStats,
    deadline_ns: u64,
    faults: Faults,
    stopped_by_signal: bool,
    peer_lost: bool,
    last: Option<&MasterSample>,
    slave: &SlaveSide,
    misses: &MissLog,
) -> Result<(), Failure> {
    let latency = stats.latency.summary();
    let receive = stats.receive.summary();
    let cpu = stats.cpu_percent();
    let error_norm = last.map(|m| slave.error(&State::from(m.state)).norm());
    eprintln!(
        "tandem-slave: {} cycles; lost samples {}; deadline misses {} (deadline {} µs); \
         latency master publish -> slave publish {latency}; receive {receive}; CPU {cpu:.1} %; \
         watchdog trips {}, safe ticks {}, resyncs {}, stale {}; loop allocations {} (+{} in iceoryx2 publish), page faults {}{}",
        stats.cycles,
        stats.lost_samples,
        stats.deadline_misses,
        deadline_ns / 1000,
        faults.watchdog_trips,
        faults.safe_ticks,
        faults.resyncs,
        faults.stale,
        faults.usage.allocations,
        faults.usage.transport_allocations,
        faults.usage.page_faults,
        if stopped_by_signal {
            "; stopped by signal"
        } else {
            ""
        },
    );
    if let Some(path) = &args.run.stats_json {
        write_json(
            path,
            &json!({
                "role": "slave", "run_id": run_id, "rate_hz": config.timing.rate_hz,
                "cycles": stats.cycles, "lost_samples": stats.lost_samples,
                "deadline_misses": stats.deadline_misses, "deadline_us": deadline_ns as f64 / 1e3,
                "stale_samples": faults.stale, "safe_ticks": faults.safe_ticks,
                "watchdog_trips": faults.watchdog_trips, "resyncs": faults.resyncs,
                "crossings": stats.crossings,
                "latency_us": latency, "receive_latency_us": receive, "cpu_percent": cpu,
                "final_t": last.map(|m| m.t), "final_error_norm": error_norm,
                "stopped_by_signal": stopped_by_signal, "peer_lost": peer_lost,
                "loop_allocations": faults.usage.allocations,
                "loop_page_faults": faults.usage.page_faults,
                "loop_transport_allocations": faults.usage.transport_allocations,
                "loop_page_fault_times_ns": faults.usage.page_fault_times_ns,
                "misses": misses.entries(), "misses_not_listed": misses.dropped,
            }),
        )?;
    }
    Ok(())
}
