//! `tandem-master`: simulates the master plant and publishes its state at
//! the loop rate, paced by absolute CLOCK_MONOTONIC deadlines.

use clap::Parser;
use tandem::exit::{Exit, Failure, run_main};
use tandem::sim::MasterSide;
use tandem_runtime::cli::RunArgs;
use tandem_runtime::clock::{monotonic_ns, tighten_timer_slack};
use tandem_runtime::report::MasterReport;
use tandem_runtime::shutdown::StopFlag;
use tandem_runtime::stats::LoopStats;
use tandem_runtime::transport::{self, Transport};
use tandem_runtime::wait::Spin;
use tandem_runtime::wire::{FLAG_CROSSED, FLAG_FINAL, FLAG_LOCKSTEP, MasterSample, ROLE_MASTER};

#[derive(Parser)]
#[command(
    name = "tandem-master",
    version,
    about = "Master plant of the Tandem loop"
)]
struct Args {
    #[command(flatten)]
    run: RunArgs,
    /// Loop rate (Hz), overriding the config.
    #[arg(long)]
    rate: Option<f64>,
    /// Run length (s), overriding the config.
    #[arg(long)]
    duration: Option<f64>,
    /// Publish tick k+1 only after the slave answered tick k (no pacing).
    #[arg(long)]
    lockstep: bool,
    /// Wait for this many subscribers before the first tick (slave, recorder).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(0..=8))]
    wait_subscribers: u64,
    /// How long to wait for them (s); in real time the master then starts anyway.
    #[arg(long, default_value_t = 10.0, value_parser = tandem_runtime::cli::timeout_seconds)]
    wait_timeout: f64,
    /// Lockstep: how long an answer may take before the slave counts as lost (ms).
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..=86_400_000))]
    peer_timeout_ms: u64,
}

/// Counts allocations, so the stats can show the loop makes none.
#[global_allocator]
static ALLOCATOR: tandem_runtime::alloc_count::CountingAllocator =
    tandem_runtime::alloc_count::CountingAllocator;

fn main() -> std::process::ExitCode {
    run_main("tandem-master", || run(Args::parse()))
}

/// The master's ports.
struct Ports {
    service: transport::MasterService,
    samples: transport::MasterPublisher,
    notifier: transport::EventNotifier,
    stats: transport::StatsPublisher,
    answers: transport::SlaveSubscriber,
    answer_events: transport::EventListener,
    slave_service: transport::SlaveService,
    recorder: RecorderGate,
}

impl Ports {
    fn open(transport: &Transport) -> Result<Self, Failure> {
        let service = transport.master_service()?;
        let recorder_service = transport.recorder_progress()?;
        let slave_service = transport.slave_service()?;
        Ok(Self {
            samples: transport::publisher(&service)?,
            service,
            notifier: transport::notifier(&transport.master_event()?)?,
            stats: transport::publisher(&transport.stats_service()?)?,
            answers: transport::subscriber(&slave_service, 64)?,
            slave_service,
            answer_events: transport::listener(&transport.slave_event()?)?,
            recorder: RecorderGate {
                progress: transport::subscriber(&recorder_service, 16)?,
                service: recorder_service,
                written: 0,
                ignored: false,
            },
        })
    }
}

/// The master's tick: pacing on the period grid, the sample, the plant.
struct Ticker {
    master: MasterSide,
    stats: LoopStats,
    resources: tandem_runtime::alloc_count::LoopResources,
    period_ns: u64,
    /// How long to spin before each deadline, learned from this process's
    /// own wake-ups when adaptive.
    spin: Spin,
    start_ns: u64,
    last_tick: u64,
    scenario: u64,
    lockstep: bool,
    crossed: bool,
    warm_ticks: u64,
    next_stats_ns: u64,
}

impl Ticker {
    fn new(config: &tandem::Config, args: &Args, spin: Spin) -> Self {
        let period_ns = (1e9 / config.timing.rate_hz).round() as u64;
        let start_ns = tandem_runtime::clock::align_up(
            monotonic_ns() + 2 * period_ns.max(1_000_000),
            period_ns,
        );
        Self {
            master: MasterSide::new(config),
            stats: LoopStats::new(ROLE_MASTER),
            resources: tandem_runtime::alloc_count::LoopResources::default(),
            period_ns,
            spin,
            start_ns,
            last_tick: config.timing.last_tick(),
            scenario: config.scenario_id(),
            lockstep: args.lockstep,
            crossed: false,
            warm_ticks: tandem_runtime::alloc_count::warm_cycles(config.timing.rate_hz),
            next_stats_ns: start_ns + 1_000_000_000,
        }
    }

    /// Waits for tick k's deadline (real time) and counts its lateness.
    fn pace(&mut self, k: u64) -> u64 {
        if self.lockstep {
            return monotonic_ns();
        }
        let deadline = self.start_ns + k * self.period_ns;
        let now = self.spin.wait_until(deadline);
        let late = now - deadline;
        self.stats.latency.record(late);
        if late > self.period_ns {
            self.stats.overruns += 1;
        }
        now
    }

    fn sample(&self, k: u64, now: u64, last: bool) -> MasterSample {
        let mut flags = if self.lockstep { FLAG_LOCKSTEP } else { 0 };
        if last {
            flags |= FLAG_FINAL;
        }
        if self.crossed {
            flags |= FLAG_CROSSED;
        }
        MasterSample {
            seq: k,
            t: self.master.time(),
            publish_ns: now,
            scenario: self.scenario,
            stream: self.start_ns,
            state: (*self.master.state()).into(),
            input: self.master.input(),
            mode: self.master.mode().number(),
            flags,
        }
    }

    /// Counting after a publish, then the plant's step to the next tick.
    fn after_publish(&mut self, t: f64) {
        self.stats.cycles += 1;
        if self.stats.cycles == self.warm_ticks {
            self.resources.mark_warm();
        }
        self.resources.check_faults(monotonic_ns());
        self.stats.last_t = t;
    }

    fn advance(&mut self) {
        let report = self.master.advance();
        self.crossed = report.crossings > 0;
        self.stats.crossings += u64::from(report.crossings);
    }
}

/// Every tick to the last (or a stop request); false if a lockstep slave
/// was lost.
fn tick_loop(
    ticker: &mut Ticker,
    ports: &mut Ports,
    args: &Args,
    stop: &StopFlag,
) -> Result<bool, Failure> {
    loop {
        let k = ticker.master.tick();
        let now = ticker.pace(k);
        let last = k >= ticker.last_tick || stop.requested();
        let sample = ticker.sample(k, now, last);
        transport::publish(&ports.samples, sample)?;
        // A failed wake-up only delays a listener; the sample itself is out.
        transport::notify(&ports.notifier);
        ticker.after_publish(sample.t);
        if args.lockstep {
            let timeout = args.peer_timeout_ms;
            if !await_answer(&ports.answers, &ports.answer_events, k, timeout, stop)? {
                return Ok(false);
            }
            ports.recorder.keep_in_step(k, timeout, stop)?;
        }
        if last {
            return Ok(true);
        }
        ticker.advance();
        if now >= ticker.next_stats_ns {
            transport::publish(&ports.stats, ticker.stats.wire(0))?;
            ticker.next_stats_ns += 1_000_000_000;
        }
    }
}

fn run(args: Args) -> Result<(), Failure> {
    let config = args.run.config(args.rate, args.duration)?;
    let run_id = args.run.run_id()?;
    args.run.check_outputs()?;
    let spin = args
        .run
        .spin((1e9 / config.timing.rate_hz).round() as u64)?;
    let stop =
        StopFlag::install().map_err(|e| Failure::runtime(format!("signal handlers: {e}")))?;
    tighten_timer_slack();
    tandem_runtime::realtime::apply("tandem-master", &args.run.realtime);
    let transport = Transport::open(&run_id, "tandem-master")?;
    let mut ports = Ports::open(&transport)?;
    wait_for_subscribers(&ports.service, &args, &stop)?;
    ports.recorder.read_progress()?;
    ports
        .recorder
        .await_connected(&ports.slave_service, &args, &stop)?;
    let mut ticker = Ticker::new(&config, &args, spin);
    tandem_runtime::alloc_count::prefault_stack();

    let ended = tick_loop(&mut ticker, &mut ports, &args, &stop);
    let usage = ticker.resources.usage();
    let stats = &ticker.stats;
    // Reported on every path, a failed one included: its figures explain it.
    let final_stats = transport::publish(&ports.stats, stats.wire(FLAG_FINAL));
    let peer_lost = matches!(ended, Ok(false));
    let recorder_dropped = ports.recorder.ignored;
    report(
        &args,
        &config,
        &ticker,
        usage,
        stop.requested(),
        peer_lost,
        recorder_dropped,
    )?;
    final_stats?;
    if ended? {
        return Ok(());
    }
    Err(Failure::new(
        Exit::PeerLost,
        format!(
            "the slave did not answer tick {} within {} ms",
            ticker.master.tick(),
            args.peer_timeout_ms
        ),
    ))
}

fn wait_for_subscribers(
    service: &transport::MasterService,
    args: &Args,
    stop: &StopFlag,
) -> Result<(), Failure> {
    let give_up = monotonic_ns() + tandem_runtime::cli::seconds_to_ns(args.wait_timeout);
    let wanted = args.wait_subscribers as usize;
    while transport::subscriber_count(service) < wanted {
        if stop.requested() {
            return Ok(());
        }
        if monotonic_ns() > give_up {
            if args.lockstep {
                return Err(Failure::new(
                    Exit::PeerLost,
                    format!(
                        "no slave subscribed within {} s (lockstep needs one)",
                        args.wait_timeout
                    ),
                ));
            }
            eprintln!(
                "tandem-master: warning: {} of {} subscribers after {} s; starting anyway",
                transport::subscriber_count(service),
                args.wait_subscribers,
                args.wait_timeout
            );
            return Ok(());
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    Ok(())
}

/// Lockstep only: keeps a recorder, if one runs, within [`RECORDER_LAG`]
/// ticks, so "as fast as the machine allows" includes writing the log. A
/// recorder that stops reporting is ignored from then on.
struct RecorderGate {
    service: transport::ProgressService,
    progress: transport::ProgressSubscriber,
    written: u64,
    ignored: bool,
}

/// Well inside the recorder's buffer.
const RECORDER_LAG: u64 = 2048;

impl RecorderGate {
    /// Takes the recorder's progress reports. Called once before the loop
    /// too: the first receive connects to the recorder's publisher, which
    /// allocated 81 times and faulted 1287 pages at tick 2048 of a
    /// recorded lockstep run when it happened inside the loop.
    fn read_progress(&mut self) -> Result<(), Failure> {
        while let Some(p) = transport::take(&self.progress)? {
            self.written = self.written.max(p.master_ticks);
        }
        Ok(())
    }

    /// With a recorder on the run, waits (at most --wait-timeout) until it
    /// has drained its ports after our publisher and the slave's were up:
    /// a publisher that ends before a subscriber ever received from it
    /// takes every sample it sent with it. A recorder stopped at its start
    /// lost the whole slave stream of a short lockstep run that way, and
    /// counted none of it lost.
    fn await_connected(
        &mut self,
        slave: &transport::SlaveService,
        args: &Args,
        stop: &StopFlag,
    ) -> Result<(), Failure> {
        if transport::publisher_count(&self.service) == 0 {
            return Ok(());
        }
        let give_up = monotonic_ns() + tandem_runtime::cli::seconds_to_ns(args.wait_timeout);
        // The slave's publisher comes just after its subscriber.
        while args.wait_subscribers >= 2 && transport::publisher_count(slave) == 0 {
            if stop.requested() || monotonic_ns() > give_up {
                return Ok(());
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        // Two reports from now on: the second comes from a drain that
        // started after the first was sent, so after both publishers were up.
        self.read_progress()?;
        let mut fresh = 0;
        while fresh < 2 {
            if stop.requested() {
                return Ok(());
            }
            if monotonic_ns() > give_up {
                eprintln!(
                    "tandem-master: warning: the recorder did not report within {} s; \
                     starting anyway (it may miss samples)",
                    args.wait_timeout
                );
                return Ok(());
            }
            while let Some(p) = transport::take(&self.progress)? {
                self.written = self.written.max(p.master_ticks);
                fresh += 1;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        Ok(())
    }

    fn keep_in_step(&mut self, k: u64, timeout_ms: u64, stop: &StopFlag) -> Result<(), Failure> {
        if self.ignored || k < self.written + RECORDER_LAG || !k.is_multiple_of(64) {
            return Ok(());
        }
        if transport::publisher_count(&self.service) == 0 {
            return Ok(());
        }
        // Half the peer timeout: a lockstep slave waits that whole timeout
        // for our next sample, so a stalled recorder must not use it all
        // (both at 2000 ms, a starved recorder cost the run its slave).
        let give_up = monotonic_ns() + timeout_ms * 1_000_000 / 2;
        loop {
            self.read_progress()?;
            if k < self.written + RECORDER_LAG || stop.requested() {
                return Ok(());
            }
            if monotonic_ns() > give_up {
                // Reported at exit, not logged from inside the loop.
                self.ignored = true;
                return Ok(());
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    }
}

/// Lockstep: waits until the slave's answer to tick `k` arrives. False if
/// the slave is lost (no answer within the timeout).
fn await_answer(
    answers: &transport::SlaveSubscriber,
    events: &transport::EventListener,
    k: u64,
    timeout_ms: u64,
    stop: &StopFlag,
) -> Result<bool, Failure> {
    let give_up = monotonic_ns() + timeout_ms * 1_000_000;
    loop {
        while let Some(answer) = transport::take(answers)? {
            if answer.master_seq >= k {
                return Ok(true);
            }
        }
        let now = monotonic_ns();
        if now >= give_up || stop.requested() {
            return Ok(false);
        }
        transport::wait_for_event(events, (give_up - now).min(5_000_000));
    }
}

fn report(
    args: &Args,
    config: &tandem::Config,
    ticker: &Ticker,
    usage: tandem_runtime::alloc_count::LoopUsage,
    stopped_by_signal: bool,
    peer_lost: bool,
    recorder_dropped: bool,
) -> Result<(), Failure> {
    let stats = &ticker.stats;
    let wait = ticker.spin.describe();
    if recorder_dropped {
        eprintln!(
            "tandem-master: warning: the recorder stopped keeping up; lockstep stopped waiting for it"
        );
    }
    let jitter = stats.latency.summary();
    let cpu = stats.cpu_percent();
    eprintln!(
        "tandem-master: {} ticks at {} Hz{}{}; tick jitter {jitter}; overruns {}; crossings {}; CPU {cpu:.1} %; loop allocations {} (+{} in iceoryx2), page faults {}, failed iceoryx2 connections {}; {wait}",
        stats.cycles,
        config.timing.rate_hz,
        if args.lockstep { " (lockstep)" } else { "" },
        if stopped_by_signal {
            ", stopped by signal"
        } else {
            ""
        },
        stats.overruns,
        stats.crossings,
        usage.allocations,
        usage.transport_allocations,
        usage.page_faults,
        transport::failed_connections(),
    );
    if let Some(path) = &args.run.stats_json {
        let report = MasterReport {
            role: "master".into(),
            run_id: args.run.run_id.clone(),
            rate_hz: config.timing.rate_hz,
            lockstep: args.lockstep,
            cycles: stats.cycles,
            overruns: stats.overruns,
            crossings: stats.crossings,
            jitter_us: jitter,
            cpu_percent: cpu,
            stopped_by_signal,
            peer_lost,
            recorder_dropped,
            wait,
            usage: usage.into(),
        };
        tandem_runtime::report::write(path, &report)?;
    }
    Ok(())
}
