//! `tandem-slave`: the slave controller and plant. For each master sample it
//! computes v = u + K (y - x), publishes its own sample, and integrates its
//! plant over the period with v held.

use clap::Parser;
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;
use tandem::cli::{RunArgs, write_json};
use tandem::clock::{monotonic_ns, sleep_until, tighten_timer_slack};
use tandem::exit::{Exit, Failure, run_main};
use tandem::shutdown::StopFlag;
use tandem::sim::{SlaveSide, Tick};
use tandem::stats::LoopStats;
use tandem::transport::{self, Transport};
use tandem::wire::{
    FLAG_CROSSED, FLAG_DEADLINE_MISS, FLAG_FINAL, FLAG_GAP, FLAG_LOCKSTEP, MasterSample,
    ROLE_SLAVE, SlaveSample,
};
use tandem::{Config, FingerprintCheck, Mode, State};

#[derive(Parser)]
#[command(
    name = "tandem-slave",
    version,
    about = "Slave controller and plant of the Tandem loop"
)]
struct Args {
    #[command(flatten)]
    run: RunArgs,
    /// A gains file (from tandem-synth).
    #[arg(long, group = "gain_source")]
    gains: Option<PathBuf>,
    /// A published gain: paper or comparison.
    #[arg(long, group = "gain_source")]
    preset: Option<String>,
    /// Accept gains made for other plant parameters.
    #[arg(long)]
    allow_plant_mismatch: bool,
    /// Loop rate (Hz), overriding the config; must match the master's.
    #[arg(long)]
    rate: Option<f64>,
    /// Run length (s), overriding the config (sizes the trace).
    #[arg(long)]
    duration: Option<f64>,
    /// A sample later than this after the master's publish is a deadline miss (µs; default half the period).
    #[arg(long)]
    deadline_us: Option<u64>,
    /// Write every tick (master and slave) as CSV at exit, in the reference simulator's format.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// How long to wait for the first master sample (s).
    #[arg(long, default_value_t = 30.0)]
    start_timeout: f64,
    /// After the first sample: no sample for this long means the master is lost (ms).
    #[arg(long, default_value_t = 1000)]
    peer_timeout_ms: u64,
}

fn main() -> std::process::ExitCode {
    run_main("tandem-slave", || run(Args::parse()))
}

/// How a wait for the next master sample ended.
enum Next {
    Sample(MasterSample),
    Stopped,
    Lost,
}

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
            if monotonic_ns() > give_up_ns {
                return Ok(Next::Lost);
            }
            let _ = self
                .events
                .timed_wait(|_| {}, std::time::Duration::from_millis(1));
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
    let check = if args.allow_plant_mismatch {
        FingerprintCheck::Override
    } else {
        FingerprintCheck::Enforce
    };
    let gain_spec = match (&args.gains, &args.preset) {
        (Some(path), None) => path.display().to_string(),
        (None, Some(name)) if tandem::gains::PRESET_NAMES.contains(&name.as_str()) => name.clone(),
        (None, Some(name)) => {
            return Err(Failure::usage(format!(
                "--preset must be one of {:?}, got {name:?}",
                tandem::gains::PRESET_NAMES
            )));
        }
        _ => return Err(Failure::usage("give one of --gains FILE or --preset NAME")),
    };
    let gains = tandem::gains::resolve(&gain_spec, &config.plant, check)?;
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
        samples: transport::subscriber(&transport.master_service()?, 64)?,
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
    let mut last: Option<MasterSample> = None;
    let mut held_input = 0.0;
    let mut crossed = false;
    let mut stale = 0u64;
    let mut peer_lost = false;
    let mut next_stats_ns = monotonic_ns() + 1_000_000_000;
    eprintln!("tandem-slave: ready (run {run_id}, gain {})", gains.origin);

    loop {
        let give_up = match &last {
            None => monotonic_ns() + (args.start_timeout * 1e9) as u64,
            Some(s) => {
                s.publish_ns.max(monotonic_ns().saturating_sub(period_ns))
                    + args.peer_timeout_ms * 1_000_000
            }
        };
        let master = match inbox.next(last.as_ref(), give_up, &stop)? {
            Next::Sample(sample) => sample,
            Next::Stopped => break,
            Next::Lost => {
                peer_lost = true;
                break;
            }
        };
        let receive_ns = monotonic_ns();
        if master.scenario != scenario {
            return Err(Failure::usage(format!(
                "the master runs another scenario (id {:016x}, ours {scenario:016x}): \
                 give both processes the same --config and --rate",
                master.scenario
            )));
        }
        let expected_seq = last.map_or(0, |s| s.seq + 1);
        if master.seq < expected_seq {
            stale += 1;
            continue;
        }
        let mut flags = 0;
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
        if crossed {
            flags |= FLAG_CROSSED;
        }
        let mut answer = SlaveSample {
            seq: stats.cycles,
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
        }
        answer.publish_ns = publish_ns;
        transport::publish(&publisher, answer)?;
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
    transport::publish(&stats_publisher, stats.wire(FLAG_FINAL))?;
    if let Some(path) = &args.trace {
        write_trace(path, &trace)?;
        if trace_overflow > 0 {
            eprintln!(
                "tandem-slave: warning: trace full, {trace_overflow} ticks not traced (raise --duration)"
            );
        }
    }
    report(
        &args,
        &config,
        &run_id.to_string(),
        &stats,
        deadline_ns,
        stale,
        stop.requested(),
        peer_lost,
        last.as_ref(),
        &slave,
    )?;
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

#[allow(clippy::too_many_arguments)]
fn report(
    args: &Args,
    config: &Config,
    run_id: &str,
    stats: &LoopStats,
    deadline_ns: u64,
    stale: u64,
    stopped_by_signal: bool,
    peer_lost: bool,
    last: Option<&MasterSample>,
    slave: &SlaveSide,
) -> Result<(), Failure> {
    let latency = stats.latency.summary();
    let receive = stats.receive.summary();
    let cpu = stats.cpu_percent();
    let error_norm = last.map(|m| slave.error(&State::from(m.state)).norm());
    eprintln!(
        "tandem-slave: {} cycles; lost samples {}; deadline misses {} (deadline {} µs); \
         latency master publish -> slave publish {latency}; receive {receive}; CPU {cpu:.1} %{}",
        stats.cycles,
        stats.lost_samples,
        stats.deadline_misses,
        deadline_ns / 1000,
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
                "stale_samples": stale, "crossings": stats.crossings,
                "latency_us": latency, "receive_latency_us": receive, "cpu_percent": cpu,
                "final_t": last.map(|m| m.t), "final_error_norm": error_norm,
                "stopped_by_signal": stopped_by_signal, "peer_lost": peer_lost,
            }),
        )?;
    }
    Ok(())
}
