//! `tandem-slave`: the slave controller and plant. For each master sample it
//! computes v = u + K (y - x), publishes its own sample, and integrates its
//! plant over the period with v held.

mod follower;

use clap::Parser;
use follower::{Action, Follower, LateInput, Params, SafeInput, StopReason};
use std::io::Write;
use std::path::PathBuf;
use tandem::loop_sim::{Dimensions, LoopTick};
use tandem::run_config::RunConfig;
use tandem_cli::{Exit, Failure, run_main};
use tandem_runtime::alloc_count::{LoopResources, LoopUsage};
use tandem_runtime::cli::{GainArgs, RunArgs};
use tandem_runtime::clock::{Every, monotonic_ns};
use tandem_runtime::lifecycle::LoopProcess;
use tandem_runtime::shutdown::StopFlag;
use tandem_runtime::stats_json::SlaveReport;
use tandem_runtime::transport::{self, Transport, TransportError};
use tandem_runtime::wait::Spin;
use tandem_runtime::wire::{Flags, MasterSample, SlaveSample, StatsSample};

#[derive(Parser)]
#[command(
    name = "tandem-slave",
    version,
    about = "Slave controller and plant of the Tandem loop",
    after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage, Exit::PeerLost]),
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
    #[arg(long, default_value_t = 30.0, value_parser = tandem_runtime::cli::timeout_seconds)]
    start_timeout: f64,
    /// Real time: no master sample for this many periods puts the slave in safe mode.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    watchdog_periods: u64,
    /// The input held in safe mode: zero force, or the last v.
    #[arg(long, value_enum, default_value_t = SafeInput::Zero)]
    safe_input: SafeInput,
    /// An answer later than one period: `ideal` applies it to its tick
    /// anyway (sim time, equal to the reference bit for bit); `hold` keeps
    /// the previous v over that tick, as a real actuator does, and flags it.
    #[arg(long, value_enum, default_value_t = LateInput::Ideal)]
    late_input: LateInput,
    /// Lockstep: no master sample for this long means the master is lost (ms).
    /// Real time: leave safe mode with exit 5 after this long (0 = stay until a master returns).
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(0..=86_400_000))]
    peer_timeout_ms: u64,
}

/// Counts allocations, so the stats can show the loop makes none.
#[global_allocator]
static ALLOCATOR: tandem_runtime::alloc_count::CountingAllocator =
    tandem_runtime::alloc_count::CountingAllocator;

fn main() -> std::process::ExitCode {
    run_main("tandem-slave", || run(Args::parse()))
}

/// The longest single sleep on the master's event.
const MAX_EVENT_WAIT_NS: u64 = 50_000_000;

/// How a wait for the next master sample ended.
enum Next {
    Sample(MasterSample),
    Stopped,
    Timeout,
}

/// Receives master samples: sleeps until just before the next expected
/// sample, spins briefly, and otherwise sleeps on the master's event, so it
/// is fast without burning a core.
struct MasterInbox {
    samples: transport::MasterSubscriber,
    events: transport::EventListener,
    /// How long to spin around the expected sample, learned from this
    /// process's own wake-ups when adaptive.
    spin: Spin,
}

impl MasterInbox {
    /// The next sample, or `Timeout` at `deadline_ns`, or `Stopped`.
    fn next(
        &mut self,
        expected_ns: Option<u64>,
        deadline_ns: u64,
        stop: &StopFlag,
    ) -> Result<Next, TransportError> {
        if let Some(sample) = transport::take(&self.samples)? {
            return Ok(Next::Sample(sample));
        }
        if let Some(expected) = expected_ns {
            let spin_ns = self.spin.ns();
            self.spin
                .sleep_until(expected.saturating_sub(spin_ns).min(deadline_ns));
            let spin_end = (expected + spin_ns).min(deadline_ns);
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
            if now >= deadline_ns {
                return Ok(Next::Timeout);
            }
            // Bounded, so a stop request is seen within MAX_EVENT_WAIT_NS even
            // if its signal lands on another thread.
            transport::wait_for_event(&self.events, (deadline_ns - now).min(MAX_EVENT_WAIT_NS));
        }
    }

    /// Drops wake-ups already consumed by a successful receive.
    fn clear_events(&self) {
        transport::drain_events(&self.events);
    }
}

/// Why the loop ended, as `main` reports it.
enum Ended {
    Follower(StopReason),
    Signal,
    Transport(TransportError),
}

/// The knobs in nanoseconds, validated by clap and the config.
fn params(args: &Args, rate_hz: f64) -> Params {
    let period_ns = tandem_runtime::clock::period_ns(rate_hz);
    Params {
        period_ns,
        deadline_ns: args.deadline_us.map_or(period_ns / 2, |us| us * 1000),
        watchdog_ns: args.watchdog_periods * period_ns,
        start_timeout_ns: tandem_runtime::cli::seconds_to_ns(args.start_timeout),
        peer_timeout_ns: args.peer_timeout_ms * 1_000_000,
        safe_input: args.safe_input,
        late_input: args.late_input,
    }
}

/// The loop's ports.
struct Ports {
    inbox: MasterInbox,
    answers: transport::SlavePublisher,
    notifier: transport::EventNotifier,
    stats: transport::StatsPublisher,
}

impl Ports {
    fn open(transport: &Transport, spin: Spin) -> Result<Self, Failure> {
        // The largest buffer the services allow (10 s at 1 kHz, 1 s at
        // 10 kHz): this VM's host has stalled both vCPUs for 110 ms, and a
        // stall must delay answers, not lose them. It costs queue entries
        // only; the data segment is sized by the service's maximum anyway.
        let buffer = transport::MAX_BUFFER;
        Ok(Self {
            inbox: MasterInbox {
                samples: transport::subscriber(&transport.master_service()?, buffer)?,
                events: transport::listener(&transport.master_event()?)?,
                spin,
            },
            answers: transport::publisher(&transport.slave_service()?)?,
            notifier: transport::notifier(&transport.slave_event()?)?,
            stats: transport::publisher(&transport.stats_service()?)?,
        })
    }
}

/// What the loop keeps besides the follower: the trace and its
/// post-cycle work (ros2_control's `update` vs the rest).
struct Postprocess {
    /// Set on every stats sample: OUTSIDE_CERTIFICATE when the gain's
    /// certificate does not cover the configured object.
    stats_flags: Flags,
    trace: Option<Vec<LoopTick>>,
    trace_overflow: u64,
    resources: LoopResources,
    warm_cycles: u64,
    stats_cadence: Every,
}

impl Postprocess {
    fn new(args: &Args, run: &RunConfig, certified: bool) -> Self {
        let timing = run.timing();
        Self {
            stats_flags: if certified {
                Flags::empty()
            } else {
                Flags::OUTSIDE_CERTIFICATE
            },
            trace: args
                .trace
                .as_ref()
                .map(|_| Vec::with_capacity(timing.last_tick() as usize + 1)),
            trace_overflow: 0,
            resources: LoopResources::default(),
            warm_cycles: tandem_runtime::alloc_count::warm_cycles(timing.rate_hz),
            stats_cadence: Every::second_after(monotonic_ns()),
        }
    }

    /// After an answer went out: warm-up marks, page faults, the trace and
    /// the once-a-second statistics.
    fn after_answer(
        &mut self,
        follower: &Follower,
        master: &MasterSample,
        answer: &SlaveSample,
        stats_port: &transport::StatsPublisher,
    ) -> Result<(), TransportError> {
        if follower.stats.counters.cycles == self.warm_cycles {
            self.resources.mark_warm();
        }
        self.resources.check_faults(monotonic_ns());
        if let Some(trace) = self.trace.as_mut() {
            if trace.len() < trace.capacity() {
                trace.push(LoopTick {
                    k: master.seq,
                    t: master.t,
                    x: master.state.into(),
                    y: answer.state.into(),
                    u: master.input.into(),
                    v: answer.input.into(),
                    mode_x: master.mode,
                    mode_y: answer.mode,
                });
            } else {
                self.trace_overflow += 1;
            }
        }
        if self.stats_cadence.due(answer.publish_ns) {
            transport::publish(
                stats_port,
                StatsSample::of(&follower.stats, self.stats_flags),
            )?;
        }
        Ok(())
    }
}

/// One master sample: answer it (or skip it), then the post-cycle work.
fn handle_sample(
    follower: &mut Follower,
    post: &mut Postprocess,
    ports: &Ports,
    master: &MasterSample,
) -> Result<Option<StopReason>, TransportError> {
    let mut answer = match follower.on_sample(master, monotonic_ns()) {
        Action::Answer(answer) => answer,
        Action::Stop(reason) => return Ok(Some(reason)),
        Action::Skip | Action::SafeTick(_) => return Ok(None),
    };
    follower.stamp(&mut answer, monotonic_ns());
    transport::publish(&ports.answers, answer)?;
    // A lockstep master sleeps on our answers, and so does the bridge of a
    // two-host run (without the wake-up its answers waited for its poll).
    transport::notify(&ports.notifier);
    ports.inbox.clear_events();
    post.after_answer(follower, master, &answer, &ports.stats)?;
    Ok(follower.advance(&answer))
}

/// The real-time loop, until a stop reason. Errors end it too, with the
/// figures so far kept for the report.
fn follow(
    follower: &mut Follower,
    post: &mut Postprocess,
    ports: &mut Ports,
    stop: &StopFlag,
) -> Ended {
    loop {
        let next = ports
            .inbox
            .next(follower.expected_ns(), follower.deadline(), stop);
        let step = match next {
            Ok(Next::Sample(master)) => handle_sample(follower, post, ports, &master),
            Ok(Next::Stopped) => return Ended::Signal,
            Ok(Next::Timeout) => match follower.on_timeout(monotonic_ns()) {
                Action::SafeTick(sample) => {
                    transport::publish(&ports.answers, sample).map(|()| None)
                }
                Action::Stop(reason) => Ok(Some(reason)),
                Action::Answer(_) | Action::Skip => Ok(None),
            },
            Err(e) => Err(e),
        };
        match step {
            Ok(Some(reason)) => return Ended::Follower(reason),
            Ok(None) => {}
            Err(e) => return Ended::Transport(e),
        }
    }
}

fn run(args: Args) -> Result<(), Failure> {
    let run = args.run.run_config(args.rate, args.duration)?;
    let run_id = args.run.run_id()?;
    let gain = args.gain.require_for(&run)?;
    check_outputs(&args, &run)?;
    let params = params(&args, run.timing().rate_hz);
    let spin = args.run.spin(params.period_ns)?;
    let LoopProcess { stop, transport } =
        LoopProcess::start("tandem-slave", &run_id, &args.run.realtime)?;
    let mut ports = Ports::open(&transport, spin)?;
    let mut post = Postprocess::new(&args, &run, gain.certified);
    let mut follower = Follower::new(params, &run, &gain.k, monotonic_ns());
    tandem_runtime::alloc_count::prefault_stack();
    eprintln!("tandem-slave: ready (run {run_id}, gain {})", gain.origin);
    if !gain.certified {
        eprintln!(
            "tandem-slave: warning: the gain runs {} (--allow-plant-mismatch)",
            gain.certificate
        );
    }

    let ended = follow(&mut follower, &mut post, &mut ports, &stop);
    let usage = post.resources.usage();
    // Reported on every path, a failed one included: its figures explain it.
    let final_stats = transport::publish(
        &ports.stats,
        StatsSample::of(&follower.stats, Flags::FINAL | post.stats_flags),
    );
    if let (Some(path), Some(trace)) = (&args.trace, &post.trace) {
        write_trace(path, Dimensions::of(&run), trace)?;
        if post.trace_overflow > 0 {
            eprintln!(
                "tandem-slave: warning: trace full, {} ticks not traced (raise --duration)",
                post.trace_overflow
            );
        }
    }
    let mut figures = slave_report(
        &args,
        run.timing().rate_hz,
        &run_id.to_string(),
        &follower,
        &usage,
        &ended,
        &ports.inbox.spin,
    );
    figures.certificate = gain.certificate;
    figures.object_certified = gain.certified;
    report(&args, &figures)?;
    final_stats?;
    outcome(ended, &follower, &args)
}

/// The exit for how the loop ended.
fn outcome(ended: Ended, follower: &Follower, args: &Args) -> Result<(), Failure> {
    match ended {
        Ended::Signal | Ended::Follower(StopReason::Final) => Ok(()),
        Ended::Transport(e) => Err(e.into()),
        Ended::Follower(StopReason::Diverged { tick }) => Err(Failure::runtime(format!(
            "the loop diverged at tick {tick}: v or the error is no longer finite \
             (the gain does not stabilize this plant); stopped before sending it"
        ))),
        Ended::Follower(StopReason::ForeignModel { theirs }) => Err(Failure::usage(format!(
            "the master's samples are of another model ({}; ours: {}): \
             give both processes the same --config",
            theirs.describe(),
            follower.model().describe()
        ))),
        Ended::Follower(StopReason::ForeignScenario { theirs }) => Err(Failure::usage(format!(
            "the master runs another scenario (id {theirs:016x}, ours {:016x}): \
             give both processes the same --config and --rate",
            follower.scenario()
        ))),
        Ended::Follower(StopReason::PeerLost) => Err(Failure::new(
            Exit::PeerLost,
            match follower.last() {
                None => format!("no master sample within {} s", args.start_timeout),
                Some(s) => format!(
                    "no master sample for {} ms after tick {}",
                    args.peer_timeout_ms, s.seq
                ),
            },
        )),
    }
}

/// Longest trace `--trace` keeps in memory (about 1 GB of ticks).
const MAX_TRACE_TICKS: u64 = 10_000_000;

/// Output paths and the trace's size, checked before anything is created.
fn check_outputs(args: &Args, run: &RunConfig) -> Result<(), Failure> {
    args.run.check_outputs()?;
    if let Some(path) = &args.trace {
        tandem_runtime::cli::check_output("--trace", path)?;
        let ticks = run.timing().last_tick() + 1;
        if ticks > MAX_TRACE_TICKS {
            return Err(Failure::usage(format!(
                "--trace keeps every tick in memory: {ticks} ticks (--duration x --rate) \
                 exceed its {MAX_TRACE_TICKS}; trace a shorter run"
            )));
        }
    }
    Ok(())
}

fn write_trace(
    path: &std::path::Path,
    dimensions: Dimensions,
    trace: &[LoopTick],
) -> Result<(), Failure> {
    let fail =
        |e: std::io::Error| Failure::runtime(format!("cannot write trace {}: {e}", path.display()));
    let file = std::fs::File::create(path).map_err(fail)?;
    let mut out = std::io::BufWriter::new(file);
    writeln!(out, "{}", dimensions.csv_header()).map_err(fail)?;
    for tick in trace {
        writeln!(out, "{}", dimensions.csv_row(tick)).map_err(fail)?;
    }
    out.flush().map_err(fail)
}

/// Prints the run's figures, and writes them to `--stats-json` if asked.
fn report(args: &Args, figures: &SlaveReport) -> Result<(), Failure> {
    eprintln!("{}", figures.summary());
    match &args.run.stats_json {
        Some(path) => tandem_runtime::stats_json::write(path, figures),
        None => Ok(()),
    }
}

/// The run's figures, as `--stats-json` writes them and stderr prints them.
fn slave_report(
    args: &Args,
    rate_hz: f64,
    run_id: &str,
    follower: &Follower,
    usage: &LoopUsage,
    ended: &Ended,
    spin: &Spin,
) -> SlaveReport {
    let stats = &follower.stats;
    let last = follower.last();
    SlaveReport {
        role: "slave".into(),
        run_id: run_id.into(),
        rate_hz,
        counters: stats.counters,
        deadline_us: params(args, rate_hz).deadline_ns as f64 / 1e3,
        latency_us: stats.latency.summary(),
        receive_latency_us: stats.receive.summary(),
        compute_us: stats.compute.summary(),
        cpu_percent: stats.cpu_percent(),
        final_t: last.map(|m| m.t),
        final_error_norm: last.map(|m| {
            follower
                .slave()
                .error(&tandem::pwa_integrate::StateVector::from(m.state))
                .norm()
        }),
        stopped_by_signal: matches!(ended, Ended::Signal),
        peer_lost: matches!(ended, Ended::Follower(StopReason::PeerLost)),
        wait: spin.describe(),
        usage: usage.clone().into(),
        misses: follower.misses.entries().to_vec(),
        misses_not_listed: follower.misses.dropped,
        held_ticks: follower.held_ticks,
        longest_held_run: follower.longest_held_run(),
        late_input: args.late_input,
        certificate: String::new(),
        object_certified: true,
    }
}
