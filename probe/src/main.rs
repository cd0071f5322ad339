//! `tandem-probe`: wake-up lateness per CPU with the loop's own wait, and a
//! verdict on whether this machine can hold the loop's deadline.

use clap::Parser;
use std::path::PathBuf;
use tandem_cli::{Exit, Failure, run_main};
use tandem_probe::{ProbeOptions, ProbeReport, platform};

#[derive(Parser)]
#[command(
    name = "tandem-probe",
    version,
    about = "Qualify this machine for the Tandem loop (cyclictest-like, with the loop's own wait)",
    after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage]),
)]
struct Args {
    /// Rate of the deadlines (Hz): the loop's rate.
    #[arg(long, default_value_t = 1000.0, value_parser = tandem_runtime::cli::rate_hz)]
    rate: f64,
    /// How long to probe (s).
    #[arg(long, default_value_t = 30.0, value_parser = tandem_runtime::cli::timeout_seconds)]
    seconds: f64,
    /// The loop's wait policy, with the loops' own flags.
    #[command(flatten)]
    wait: tandem_runtime::cli::WaitArgs,
    /// Offset of the deadlines within the period (0..1); 0.5 keeps the spin
    /// clear of a loop running beside the probe.
    #[arg(long, default_value_t = 0.5, value_parser = phase)]
    phase: f64,
    /// One deadline every N periods (each thread then wakes at rate / N):
    /// beside a loop faster than the probe's spin can share the CPU with,
    /// e.g. 10 kHz on 2 vCPUs. The spin and the verdict stay the rate's.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    every: u64,
    /// List wake-ups later than this as stalls (µs).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    stall_us: u64,
    /// CPUs to probe, comma-separated (default: every CPU this process may use).
    #[arg(long, value_delimiter = ',')]
    cpus: Vec<usize>,
    /// Do not lock memory (by default mlockall, with a warning if refused);
    /// spelled as master's and slave's (`--no-mlock` still works).
    #[arg(long, alias = "no-mlock")]
    no_mlockall: bool,
    /// No status line while probing (the soak's recorder has its own).
    #[arg(long)]
    quiet: bool,
    /// Run each probe thread under SCHED_FIFO with this priority (1-99).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=99))]
    rt_priority: Option<u8>,
    /// Hold /dev/cpu_dma_latency at 0 while probing (as the loops' flag of that name).
    #[arg(long)]
    hold_cpu_dma_latency: bool,
    /// Write the full report, every stall included, as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn phase(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if (0.0..1.0).contains(&value) {
        Ok(value)
    } else {
        Err(format!(
            "must be within 0..1 (a fraction of the period), got {text}"
        ))
    }
}

fn main() -> std::process::ExitCode {
    run_main("tandem-probe", || probe(Args::parse()))
}

fn probe(args: Args) -> Result<(), Failure> {
    if let Some(path) = &args.json {
        tandem_runtime::cli::check_output("--json", path)?;
    }
    let allowed = platform::allowed_cpus();
    let cpus = if args.cpus.is_empty() {
        allowed
    } else {
        if let Some(cpu) = args.cpus.iter().find(|c| !allowed.contains(c)) {
            return Err(Failure::usage(format!(
                "--cpus: CPU {cpu} is not available to this process (have {allowed:?})"
            )));
        }
        args.cpus.clone()
    };
    let period_ns = tandem_runtime::clock::period_ns(args.rate);
    args.wait.spin(period_ns).map_err(Failure::usage)?;
    let mlocked = !args.no_mlockall && lock_memory();
    let dma_held = args.hold_cpu_dma_latency
        && tandem_runtime::realtime::hold_cpu_dma_latency()
            .map_err(|warning| eprintln!("tandem-probe: warning: {warning}"))
            .is_ok();
    // SIGINT/SIGTERM end the probe early, with its figures so far.
    let stop = tandem_runtime::shutdown::StopFlag::install()
        .map_err(|e| Failure::runtime(format!("signal handlers: {e}")))?;
    let options = ProbeOptions {
        rate_hz: args.rate,
        seconds: args.seconds,
        wait: args.wait,
        phase: args.phase,
        every: args.every,
        stall_us: args.stall_us,
        cpus,
        rt_priority: args.rt_priority,
        status_line: !args.quiet,
    };
    let mut report = tandem_probe::run(&options, mlocked, &stop);
    report.cpu_dma_latency_held = dma_held;
    print(&report);
    if let Some(path) = &args.json {
        tandem_runtime::cli::write_json(path, &report)?;
    }
    Ok(())
}

/// mlockall, so the probe's own pages never fault; a refusal is a warning.
fn lock_memory() -> bool {
    // SAFETY: mlockall takes flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        return true;
    }
    eprintln!(
        "tandem-probe: warning: mlockall refused ({}); figures may include page faults",
        std::io::Error::last_os_error()
    );
    false
}

fn print(report: &ProbeReport) {
    let p = &report.platform;
    println!(
        "platform: kernel {}, cpuidle {}, {} CPUs online; steal {}",
        p.kernel,
        p.cpuidle_driver,
        p.cpus_online,
        report
            .steal_ms
            .map_or("not reported".to_string(), |ms| format!("{ms} ms"))
    );
    println!(
        "probe: {} Hz{} for {} s, {}, phase {}, memory {}",
        report.rate_hz,
        if report.every > 1 {
            format!(" (one deadline in {})", report.every)
        } else {
            String::new()
        },
        report.seconds,
        report.wait,
        report.phase,
        if report.mlocked {
            "locked"
        } else {
            "not locked"
        }
    );
    println!(
        "  cpu  cycles    p50 µs  p99 µs  p99.9 µs  max µs   >0.1ms  >0.5ms  >1ms  >5ms  >1 period"
    );
    for c in &report.cpus {
        println!(
            "  {:>3}  {:>8}  {:>6.0}  {:>6.0}  {:>8.0}  {:>7.0}  {:>7}  {:>6}  {:>4}  {:>4}  {:>5} ({:.1e}){}",
            c.cpu,
            c.cycles,
            c.p50_us,
            c.p99_us,
            c.p999_us,
            c.max_us,
            c.over_100us,
            c.over_500us,
            c.over_1ms,
            c.over_5ms,
            c.over_period,
            c.share_over_period(),
            if c.pinned { "" } else { " (not pinned)" }
        );
    }
    println!(
        "  stalls listed (> {} µs): {}",
        report.stall_us,
        report.stalls.len()
    );
    println!("{}", report.verdict);
}
