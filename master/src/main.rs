//! `tandem-master`: simulates the master plant and publishes its state at
//! the loop rate, paced by absolute CLOCK_MONOTONIC deadlines.

use clap::Parser;
use tandem_cli::{Exit, Failure, run_main};
use tandem_runtime::cli::RunArgs;
use tandem_runtime::clock::monotonic_ns;
use tandem_runtime::lifecycle::LoopProcess;
use tandem_runtime::shutdown::StopFlag;
use tandem_runtime::stats_json::MasterReport;
use tandem_runtime::transport::{self, Transport};
use tandem_runtime::wait::Spin;
use tandem_runtime::wire::{Flags, ModelTag, StatsSample};

mod decisions;
use crate::decisions::{MasterCore, RecorderLag, StartGate, StartPolicy};

#[derive(Parser)]
#[command(
    name = "tandem-master",
    version,
    about = "Master plant of the Tandem loop",
    after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage, Exit::PeerLost]),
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
                lag: RecorderLag::default(),
            },
        })
    }
}

/// The master's core, with the clock, the wait and the loop's resource
/// counters around it.
struct Ticker {
    core: MasterCore,
    resources: tandem_runtime::alloc_count::LoopResources,
    /// How long to spin before each deadline, learned from this process's
    /// own wake-ups when adaptive.
    spin: Spin,
    warm_ticks: u64,
}

impl Ticker {
    fn new(run: &tandem::run_config::RunConfig, args: &Args, spin: Spin) -> Self {
        Self {
            core: MasterCore::new(run, args.lockstep, monotonic_ns()),
            resources: tandem_runtime::alloc_count::LoopResources::default(),
            spin,
            warm_ticks: tandem_runtime::alloc_count::warm_cycles(run.timing().rate_hz),
        }
    }

    /// Waits for tick k's deadline (real time: lockstep runs unpaced).
    fn pace(&mut self, k: u64) -> u64 {
        let now = match self.core.deadline(k) {
            Some(deadline) => self.spin.wait_until(deadline),
            None => monotonic_ns(),
        };
        self.core.woke(k, now);
        now
    }

    /// Counting after a publish.
    fn after_publish(&mut self, t: f64) {
        self.core.published(t);
        if self.core.stats.counters.cycles == self.warm_ticks {
            self.resources.mark_warm();
        }
        self.resources.check_faults(monotonic_ns());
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
        let k = ticker.core.tick();
        let now = ticker.pace(k);
        let last = ticker.core.is_last(k, stop.requested());
        let sample = ticker.core.sample(k, now, last);
        transport::publish(&ports.samples, sample)?;
        // A failed wake-up only delays a listener; the sample itself is out.
        transport::notify(&ports.notifier);
        ticker.after_publish(sample.t);
        if args.lockstep {
            let timeout = args.peer_timeout_ms;
            let tick = (k, sample.model);
            if !await_answer(&ports.answers, &ports.answer_events, tick, timeout, stop)? {
                return Ok(false);
            }
            ports.recorder.keep_in_step(k, timeout, stop)?;
        }
        if last {
            return Ok(true);
        }
        ticker.core.advance();
        if ticker.core.stats_due(now) {
            transport::publish(
                &ports.stats,
                StatsSample::of(&ticker.core.stats, Flags::empty()),
            )?;
        }
    }
}

fn run(args: Args) -> Result<(), Failure> {
    let run = args.run.run_config(args.rate, args.duration)?;
    let run_id = args.run.run_id()?;
    args.run.check_outputs()?;
    let spin = args
        .run
        .spin(tandem_runtime::clock::period_ns(run.timing().rate_hz))?;
    let LoopProcess { stop, transport } =
        LoopProcess::start("tandem-master", &run_id, &args.run.realtime)?;
    let mut ports = Ports::open(&transport)?;
    wait_for_subscribers(&ports.service, &args, &stop)?;
    ports.recorder.read_progress()?;
    ports
        .recorder
        .await_connected(&ports.slave_service, &args, &stop)?;
    let mut ticker = Ticker::new(&run, &args, spin);
    tandem_runtime::alloc_count::prefault_stack();

    let ended = tick_loop(&mut ticker, &mut ports, &args, &stop);
    let usage = ticker.resources.usage();
    let stats = &ticker.core.stats;
    // Reported on every path, a failed one included: its figures explain it.
    let final_stats = transport::publish(&ports.stats, StatsSample::of(stats, Flags::FINAL));
    let peer_lost = matches!(ended, Ok(false));
    let recorder_dropped = ports.recorder.lag.ignored;
    report(
        &args,
        run.timing().rate_hz,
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
            ticker.core.tick(),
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
            let warning = start_policy(args)
                .on_missing(transport::subscriber_count(service))
                .map_err(|refusal| Failure::new(Exit::PeerLost, refusal))?;
            eprintln!("tandem-master: warning: {warning}");
            return Ok(());
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    Ok(())
}

fn start_policy(args: &Args) -> StartPolicy {
    StartPolicy {
        lockstep: args.lockstep,
        subscribers: args.wait_subscribers,
        timeout_s: args.wait_timeout,
    }
}

/// A recorder on the run, if one runs: waited for before tick 0, and in
/// lockstep kept within [`decisions::RECORDER_LAG`] ticks, so "as fast as the
/// machine allows" includes writing the log.
struct RecorderGate {
    service: transport::ProgressService,
    progress: transport::ProgressSubscriber,
    lag: RecorderLag,
}

impl RecorderGate {
    /// Takes the recorder's progress reports; how many there were. Called
    /// once before the loop too: the first receive connects to the
    /// recorder's publisher, which allocated 81 times and faulted 1287
    /// pages at tick 2048 of a recorded lockstep run inside the loop.
    fn read_progress(&mut self) -> Result<u32, Failure> {
        let mut reports = 0;
        while let Some(p) = transport::take(&self.progress)? {
            self.lag.reported(p.master_ticks);
            reports += 1;
        }
        Ok(reports)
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
        while start_policy(args).awaits_slave_publisher() && transport::publisher_count(slave) == 0
        {
            if stop.requested() || monotonic_ns() > give_up {
                return Ok(());
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        self.read_progress()?;
        let mut gate = StartGate::default();
        while !gate.open() {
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
            for _ in 0..self.read_progress()? {
                gate.report();
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        Ok(())
    }

    fn keep_in_step(&mut self, k: u64, timeout_ms: u64, stop: &StopFlag) -> Result<(), Failure> {
        if !self.lag.must_wait(k) || transport::publisher_count(&self.service) == 0 {
            return Ok(());
        }
        let give_up = monotonic_ns() + decisions::recorder_wait_ns(timeout_ms);
        loop {
            self.read_progress()?;
            if self.lag.caught_up(k) || stop.requested() {
                return Ok(());
            }
            if monotonic_ns() > give_up {
                // Reported at exit, not logged from inside the loop.
                self.lag.give_up();
                return Ok(());
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    }
}

/// Lockstep: waits until the slave's answer to tick `k` arrives. False if
/// the slave is lost (no answer within the timeout); exit 2 if its answers
/// are of another model than `ours`.
fn await_answer(
    answers: &transport::SlaveSubscriber,
    events: &transport::EventListener,
    (k, ours): (u64, ModelTag),
    timeout_ms: u64,
    stop: &StopFlag,
) -> Result<bool, Failure> {
    let give_up = monotonic_ns() + timeout_ms * 1_000_000;
    loop {
        while let Some(answer) = transport::take(answers)? {
            if answer.model != ours {
                return Err(Failure::usage(format!(
                    "the slave's answers are of another model ({}; ours: {}): \
                     give both processes the same --config",
                    answer.model.describe(),
                    ours.describe()
                )));
            }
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
    rate_hz: f64,
    ticker: &Ticker,
    usage: tandem_runtime::alloc_count::LoopUsage,
    stopped_by_signal: bool,
    peer_lost: bool,
    recorder_dropped: bool,
) -> Result<(), Failure> {
    let stats = &ticker.core.stats;
    if recorder_dropped {
        eprintln!(
            "tandem-master: warning: the recorder stopped keeping up; lockstep stopped waiting for it"
        );
    }
    let report = MasterReport {
        role: "master".into(),
        run_id: args.run.run_id.clone(),
        rate_hz,
        lockstep: args.lockstep,
        counters: stats.counters,
        jitter_us: stats.latency.summary(),
        cpu_percent: stats.cpu_percent(),
        stopped_by_signal,
        peer_lost,
        recorder_dropped,
        wait: ticker.spin.describe(),
        usage: usage.into(),
        overruns_listed: ticker.core.overruns.entries().to_vec(),
        overruns_not_listed: ticker.core.overruns.dropped,
    };
    eprintln!("{}", report.summary());
    match &args.run.stats_json {
        Some(path) => tandem_runtime::stats_json::write(path, &report),
        None => Ok(()),
    }
}
