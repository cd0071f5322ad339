//! `tandem-soak`: runs master, slave and recorder for a while beside the
//! platform probe, then judges the run with gates that tell the code's
//! faults from the host's (docs/soak-and-probe.md). Exit 4 when a gate fails.

mod attribution;
mod gates;
mod held;
mod memory;
mod processes;
mod report;

use clap::Parser;
use std::path::PathBuf;
use tandem_cli::{Exit, Failure, run_main};
use tandem_runtime::late_input::LateInput;

#[derive(Parser, Debug, Clone)]
#[command(
    name = "tandem-soak",
    version,
    about = "Soak master, slave and recorder beside the platform probe; exit 4 if a gate fails",
    after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage, Exit::Budget]),
)]
pub struct Args {
    /// Length of the run (s).
    #[arg(long, env = "SOAK_SECONDS", default_value_t = 120.0, value_parser = tandem_runtime::cli::timeout_seconds)]
    pub seconds: f64,
    /// Loop rate (Hz).
    #[arg(long, env = "SOAK_RATE", default_value_t = 1000.0, value_parser = tandem_runtime::cli::rate_hz)]
    pub rate: f64,
    /// Directory for the recording, the processes' stats and the probe's report.
    #[arg(long, env = "SOAK_OUT", default_value = "target/soak")]
    pub out: PathBuf,
    /// Write every figure and gate as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Run id of the soak's processes (default soak-<pid>).
    #[arg(long)]
    pub run_id: Option<String>,
    /// G1: unexplained miss episodes allowed, as a share of the cycles.
    #[arg(long, env = "SOAK_MISS_BUDGET", default_value_t = 1e-4, value_parser = share)]
    pub miss_budget: f64,
    /// Also fail when all misses, explained or not, exceed --miss-budget
    /// (for real-time hardware, where the host is not an excuse).
    #[arg(long)]
    pub strict: bool,
    /// G2: how far the loop's p50 may sit above the probe's (µs).
    #[arg(long, default_value_t = 50.0)]
    pub p50_margin_us: f64,
    /// G2: how far the loop's p99 may sit above the probe's (µs).
    #[arg(long, default_value_t = 200.0)]
    pub p99_margin_us: f64,
    /// G3: the platform is out of its envelope above this share of probe
    /// wake-ups more than one period late.
    #[arg(long, default_value_t = 5e-3, value_parser = share)]
    pub envelope_share: f64,
    /// G3: ... or with any probe stall longer than this (ms).
    #[arg(long, default_value_t = 50.0)]
    pub envelope_stall_ms: f64,
    /// The real-time knobs for master and slave (SCHED_FIFO 50, one CPU each).
    #[arg(long, env = "SOAK_RT", value_parser = clap::builder::BoolishValueParser::new(), default_value_t = false)]
    pub rt: bool,
    /// The recorder also serves the run over the Foxglove WebSocket protocol
    /// at ADDR (connect a client to check it costs the loop nothing).
    #[arg(long, value_name = "ADDR")]
    pub live: Option<String>,
    /// The recording's format, passed to the recorder (`protobuf`, v2, its
    /// default; `json`, v1): to weigh the two side by side.
    #[arg(long, value_name = "FORMAT", value_parser = ["protobuf", "json"])]
    pub format: Option<String>,
    /// The slave's `--late-input`: with `hold`, late answers leave the
    /// previous v applied, and G4 checks the longest run of them against
    /// the certificate (tandem-synth certify --max-held-for-rate).
    #[arg(long, value_enum, default_value_t = LateInput::Ideal)]
    pub late_input: LateInput,
    /// G4: the decay rate the hold run must keep (1/s; default half the
    /// sampled rate with every answer on time).
    #[arg(long, requires = "late_input")]
    pub hold_rate: Option<f64>,
    /// What master, slave and recorder run (default: the paper's §4.2): the
    /// family's named parameters, or `model = "PATH"` naming a model file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The slave's gains file (default: the paper's published K); a
    /// model's run needs one (tandem-synth solve --config ... -o FILE).
    #[arg(long)]
    pub gains: Option<PathBuf>,
}

impl Args {
    /// The gain flags slave, recorder and `tandem-synth certify` take.
    pub fn gain_flags(&self) -> Vec<std::ffi::OsString> {
        let mut flags: Vec<std::ffi::OsString> = match &self.gains {
            Some(gains) => vec!["--gains".into(), gains.into()],
            None => vec!["--preset".into(), "paper".into()],
        };
        if let Some(config) = &self.config {
            flags.extend(["--config".into(), config.into()]);
        }
        flags
    }
}

fn share(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if value.is_finite() && (0.0..=1.0).contains(&value) {
        Ok(value)
    } else {
        Err(format!("must be a share within 0..1, got {text}"))
    }
}

fn main() -> std::process::ExitCode {
    run_main("tandem-soak", || soak(Args::parse()))
}

fn soak(args: Args) -> Result<(), Failure> {
    std::fs::create_dir_all(&args.out)
        .map_err(|e| Failure::usage(format!("--out {}: {e}", args.out.display())))?;
    if let Some(path) = &args.json {
        tandem_runtime::cli::check_output("--json", path)?;
    }
    let run_id = args
        .run_id
        .clone()
        .unwrap_or_else(|| format!("soak-{}", std::process::id()));
    tandem_runtime::wire::RunId::new(&run_id)
        .map_err(|e| Failure::usage(format!("--run-id: {e}")))?;
    if let Some(rate) = args.hold_rate
        && !(rate.is_finite() && rate > 0.0)
    {
        return Err(Failure::usage(format!(
            "--hold-rate must be > 0, got {rate}"
        )));
    }
    tandem_cli::gain::check_run_files(args.config.as_deref(), args.gains.as_deref())?;
    // Before the run: a missing tandem-synth is an error at once.
    let budget = match args.late_input {
        LateInput::Hold => Some(held::budget(&args)?),
        LateInput::Ideal => None,
    };
    let outputs = processes::run(&args, &run_id)?;
    let figures = report::Figures::gather(&args, &outputs, budget)?;
    let gates = report::gates(&args, &figures);
    report::print(&args, &run_id, &figures, &gates);
    if let Some(path) = &args.json {
        report::write_json(path, &args, &run_id, &figures, &gates)?;
    }
    if gates.iter().any(|g| g.verdict == gates::Verdict::Fail) {
        return Err(Failure::new(Exit::Budget, "a gate failed (see above)"));
    }
    Ok(())
}
