//! `tandem-recorder`: records a run to MCAP, and reports on recorded runs.

use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::time::Duration;
use tandem::run_config::RunConfig;
use tandem_analysis::figures::{Metrics, ReportOutput, markdown};
use tandem_analysis::plots::{self, Curves};
use tandem_analysis::verify::{VerifyOutput, Word};
use tandem_cli::{Exit, Failure, run_main};
use tandem_format::read;
use tandem_format::tick_channels::TickChannels;
use tandem_format::tick_format::TickFormat;
use tandem_format::tick_proto;
use tandem_format::ticks::ChannelFields;
use tandem_recorder::assess::{judge, report_on, unreadable};
use tandem_recorder::live::Live;
use tandem_recorder::record::{RecordOptions, record};
use tandem_recorder::run_records::{Records, run_records};
use tandem_recorder::sink::McapSink;
use tandem_runtime::cli::GainArgs;
use tandem_runtime::wire::RunId;

#[derive(Parser)]
#[command(
    name = "tandem-recorder",
    version,
    about = "Record Tandem runs to MCAP and report on them"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Record a run's master, slave and stats services to an MCAP file.
    #[command(after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage, Exit::PeerLost]))]
    Record(RecordArgs),
    /// Figures, a side-by-side table and the paper's plots for recorded runs
    /// (exit 7 when a file is cut short: its intact part is reported).
    #[command(after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage, Exit::Incomplete]))]
    Report(ReportArgs),
    /// Replay recorded runs from the file alone, bit for bit, check their
    /// timing against their gain's certificate and that each file is whole.
    /// Each file gets one verdict: ok, uncertified, outside-certificate,
    /// incomplete, diverged or unreadable; the exit status is the worst's.
    #[command(after_help = verify_help())]
    Verify(VerifyArgs),
    /// A recorded run replayed under another gain, from the file alone:
    /// the recorded master ticks and timing, the slave's answers of the new
    /// gain, written as a recording beside the original, with the two
    /// side by side (exit 7 when the source is cut short: so is the replay).
    #[command(after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage, Exit::Incomplete]))]
    Replay(ReplayArgs),
    /// Write a Foxglove layout for a recording: the paper's for the
    /// family's runs, its panels drawing the model's states, inputs and
    /// error components for a model's run (from its attached model file).
    #[command(after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage]))]
    Layout(LayoutArgs),
}

#[derive(Args)]
struct LayoutArgs {
    /// A recorded run.
    file: PathBuf,
    /// The layout JSON to write (Foxglove: Layout, Import from file).
    #[arg(short = 'o', long)]
    output: PathBuf,
}

#[derive(Args)]
struct ReplayArgs {
    /// A recorded run (the first part of a split one).
    file: PathBuf,
    /// A gain to replay it under: a gains file (from tandem-synth), or
    /// preset:NAME for the paper's published gains (paper, comparison).
    /// Repeat for several, each with its --output.
    #[arg(long = "gains", value_name = "FILE|preset:NAME", required = true)]
    gains: Vec<String>,
    /// The recording each --gains writes, in the same order.
    #[arg(short = 'o', long = "output", required = true)]
    outputs: Vec<PathBuf>,
    /// What the slave's plant got in safe mode (as the run's `tandem-slave
    /// --safe-input`; the recording does not say).
    #[arg(long, value_enum, default_value_t = SafeInputArg::Zero)]
    safe_input: SafeInputArg,
    /// Where the side-by-side table and the plots go.
    #[arg(long, default_value = "report")]
    out: PathBuf,
    /// Print the figures as JSON instead of the table.
    #[arg(long)]
    json: bool,
}

/// `--safe-input`'s values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum SafeInputArg {
    Zero,
    Hold,
}

#[derive(Args)]
struct VerifyArgs {
    /// Recorded runs.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Print the verdicts as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct RecordArgs {
    /// The MCAP file to write.
    #[arg(short = 'o', long)]
    output: PathBuf,
    #[arg(long, default_value = "default")]
    run_id: String,
    /// The run's scenario, recorded as metadata and attachment.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Loop rate (Hz) if it differs from the config (recorded in the metadata).
    #[arg(long)]
    rate: Option<f64>,
    /// The run's gain, recorded as metadata and attachment.
    #[command(flatten)]
    gain: GainArgs,
    /// Once samples have arrived, stop after this long without any (s).
    #[arg(long, default_value_t = 5.0, value_parser = tandem_runtime::cli::timeout_seconds)]
    idle_timeout: f64,
    /// Stop, with exit 5, when no sample has arrived this long after the
    /// start (s): the run it waits for is not coming.
    #[arg(long, default_value_t = 30.0, value_parser = tandem_runtime::cli::timeout_seconds)]
    start_timeout: f64,
    /// Also serve the run live over the Foxglove WebSocket protocol (open it
    /// in Foxglove with "Open connection"); ADDR defaults to 127.0.0.1:8765.
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = tandem_recorder::live::DEFAULT_ADDR)]
    live: Option<std::net::SocketAddr>,
    /// Show a status line while recording (sim time, |e|, misses): in place
    /// on a terminal, every 5 s otherwise.
    #[arg(long)]
    progress: bool,
    /// The run's duration (s) for the status line, if not the config's.
    #[arg(long, value_parser = tandem_runtime::cli::timeout_seconds)]
    duration: Option<f64>,
    /// Go on in a new file this often (s): OUTPUT, then OUTPUT's stem with
    /// .002, .003, ... Each part is a complete MCAP; `report` and `verify`
    /// given the first judge them as one run. The recorder's memory grows
    /// with a part (about 4 KB a second) and no further.
    #[arg(long, default_value_t = 120.0, value_parser = tandem_runtime::cli::timeout_seconds)]
    split_seconds: f64,
    /// The per-tick messages: v1's five JSON messages a tick, or v2's one
    /// protobuf message a tick a side (docs/recording.md).
    #[arg(long, value_enum, default_value_t = RecordingFormat::Protobuf)]
    format: RecordingFormat,
}

/// `--format`'s values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum RecordingFormat {
    // v1: JSON on /master/state, /slave/state, /sync/error, /slave/control
    // and /loop/timing.
    Json,
    // v2: protobuf on /master/tick and /slave/tick.
    Protobuf,
}

impl RecordingFormat {
    fn tick_format(self) -> TickFormat {
        match self {
            Self::Json => TickFormat::V1Json,
            Self::Protobuf => TickFormat::V2Protobuf,
        }
    }
}

#[derive(Args)]
struct ReportArgs {
    /// Recorded runs.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Where the Markdown table and the PNG plots go.
    #[arg(long, default_value = "report")]
    out: PathBuf,
    /// Print the figures as JSON instead of the table.
    #[arg(long)]
    json: bool,
}

/// The exit codes of `verify`, with the verdict each one carries.
fn verify_help() -> String {
    let mut codes: Vec<Exit> = Word::ALL.iter().map(|w| w.exit()).collect();
    codes.push(Exit::Runtime);
    codes.sort();
    let mut out = String::from("Exit codes (the worst file's verdict):");
    for exit in codes {
        out.push_str(&format!("\n  {}  {}", exit.code(), exit.meaning()));
        if let Some(word) = Word::ALL.iter().find(|w| w.exit() == exit) {
            out.push_str(&format!(" (verdict {word})"));
        }
    }
    out
}

fn main() -> std::process::ExitCode {
    run_main("tandem-recorder", || match Cli::parse().command {
        Command::Record(args) => record_command(args),
        Command::Report(args) => report_command(args),
        Command::Verify(args) => verify_command(args),
        Command::Replay(args) => replay_command(args),
        Command::Layout(args) => layout_command(args),
    })
}

/// Every file judged, even after an unreadable one; the exit status is the
/// worst verdict's.
fn verify_command(args: VerifyArgs) -> Result<(), Failure> {
    let mut judgements = Vec::new();
    for path in &args.files {
        let judgement = judge(path)?;
        if !args.json {
            println!("{}", tandem::printable::lines(&judgement.describe()));
        }
        judgements.push(judgement);
    }
    let output = VerifyOutput::of(judgements);
    let worst = output.verdict;
    if args.json {
        print_json(&output);
    }
    if worst == Word::Ok {
        return Ok(());
    }
    let named: Vec<String> = output
        .verdicts
        .iter()
        .filter(|j| j.word() != Word::Ok)
        .map(|j| format!("{} {}", j.path(), j.word()))
        .collect();
    Err(Failure::new(
        worst.exit(),
        format!("verify: {} (the worst: {worst})", named.join(", ")),
    ))
}

fn print_json(value: &impl serde::Serialize) {
    println!(
        "{}",
        serde_json::to_string_pretty(value).expect("JSON serializes")
    );
}

fn read_file(path: &Path) -> Result<Vec<u8>, Failure> {
    tandem::input::read_regular(path, Some(tandem::input::MAX_TEXT_BYTES))
        .map_err(|e| Failure::usage(format!("cannot read {}: {e}", path.display())))
}

fn layout_command(args: LayoutArgs) -> Result<(), Failure> {
    tandem_cli::check_output("--output", &args.output)?;
    let header = read::header(&args.file).map_err(unreadable)?;
    let fields = ChannelFields::of_file(&header).map_err(Failure::usage)?;
    use tandem_format::model_layout::{FAMILY_LAYOUT, Layout};
    let text = match (fields.model(), fields.format()) {
        (None, TickFormat::V1Json) => FAMILY_LAYOUT.to_string(),
        (model, format) => {
            let layout = match model {
                None => Layout::family(),
                Some(_) => Layout::of_model(fields.channels()),
            };
            let states = fields.channels().state_names();
            let layout = layout.in_format(format, &states);
            let slave_tick = header.tick_schemas.get(tick_proto::SLAVE_TICK_TYPE);
            let layout = match slave_tick.is_some_and(|d| tick_proto::latencies_in_us(d)) {
                true => layout.with_latencies_in_us(),
                false => layout,
            };
            serde_json::to_string_pretty(&layout).expect("a layout serializes") + "\n"
        }
    };
    std::fs::write(&args.output, text)
        .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", args.output.display())))
}

/// The file, with the live view on it when asked for (started first: a
/// taken address leaves no half-written recording).
fn open_sink(args: &RecordArgs, ticks: TickChannels) -> Result<McapSink, Failure> {
    let live = args
        .live
        .map(|addr| Live::start(addr, &ticks.specs()))
        .transpose()
        .map_err(Failure::usage)?;
    let compression = tandem_recorder::sink::Compression::RECORDER;
    let stale = tandem_recorder::sink::part_path(&args.output, 2);
    if stale.exists() {
        eprintln!(
            "tandem-recorder: warning: {} is left from an earlier recording into {}: it is not \
             part of this one (opened beside it in Foxglove, it would be merged in), and this \
             one overwrites it if it gets that far",
            stale.display(),
            args.output.display()
        );
    }
    let mut sink = McapSink::create_of(&args.output, compression, ticks)?;
    if let Some(live) = live {
        eprintln!(
            "tandem-recorder: live view on ws://{} (Foxglove: Open connection)",
            live.addr
        );
        sink.serve_live(live);
    }
    Ok(sink)
}

/// The run the flags name, what the recording says of it before any
/// sample, and how its per-tick messages are written.
fn recorded_run(
    args: &RecordArgs,
    run: &RunId,
) -> Result<(RunConfig, Records, TickChannels), Failure> {
    let mut config = RunConfig::load_or_paper(args.config.as_deref())?;
    if let Some(rate) = args.rate {
        config.timing_mut().rate_hz = rate;
        config.validate()?;
    }
    let config_text = match &args.config {
        Some(path) => read_file(path)?,
        None => tandem::config::PAPER_TOML.as_bytes().to_vec(),
    };
    let format = args.format.tick_format();
    let records = run_records(&config, &run.to_string(), config_text, &args.gain, format)?;
    let ticks = TickChannels::of(format, config.model()).map_err(Failure::usage)?;
    Ok((config, records, ticks))
}

fn record_command(args: RecordArgs) -> Result<(), Failure> {
    let run = RunId::new(&args.run_id).map_err(|e| Failure::usage(format!("--run-id: {e}")))?;
    let (config, (metadata, attachments), ticks) = recorded_run(&args, &run)?;
    let timing = *config.timing();
    let ours = tandem_runtime::wire::ModelTag::of(config.model());
    let stop = tandem_runtime::lifecycle::stop_flag()?;
    // Before the live server's threads start, so they inherit the idle priority.
    tandem_recorder::record::yield_to_the_loop();
    let mut sink = open_sink(&args, ticks)?;
    let options = RecordOptions {
        run,
        idle_timeout: Duration::from_secs_f64(args.idle_timeout),
        start_timeout: Duration::from_secs_f64(args.start_timeout),
        metadata,
        attachments,
        rate_hz: timing.rate_hz,
        model: ours,
        split_every: Duration::from_secs_f64(args.split_seconds),
        progress: args.progress.then(|| {
            let label = args.output.file_stem().unwrap_or_default();
            let total = args.duration.unwrap_or(timing.duration_s);
            (label.to_string_lossy().into_owned(), Some(total))
        }),
    };
    let counts = record(&mut sink, &options, &stop)?;
    let messages = sink.messages;
    let files = match sink.parts() {
        1 => args.output.display().to_string(),
        parts => format!(
            "{} in {parts} parts, to {}",
            args.output.display(),
            sink.path().display()
        ),
    };
    sink.finish()?;
    eprintln!(
        "tandem-recorder: {files} -> {messages} messages ({} master, {} slave samples; recorder lost {} master, {} slave; \
         {} deadline misses, {} slave gaps; CPU {:.1} %; failed iceoryx2 connections {})",
        counts.master_samples,
        counts.slave_samples,
        counts.master_lost,
        counts.slave_lost,
        counts.deadline_misses,
        counts.slave_gaps,
        counts.cpu_percent,
        tandem_runtime::transport::failed_connections()
    );
    if let Some(theirs) = counts.foreign_model {
        return Err(Failure::usage(format!(
            "the run's samples are of another model ({}; ours: {}): none recorded, {} holds \
             none of them; give the recorder the run's --config",
            theirs.describe(),
            ours.describe(),
            args.output.display()
        )));
    }
    if counts.nothing_arrived {
        return Err(Failure::new(
            Exit::PeerLost,
            format!(
                "no sample on run id {} within {} s (--start-timeout): {} holds no run",
                args.run_id,
                args.start_timeout,
                args.output.display()
            ),
        ));
    }
    Ok(())
}

/// Each gain's replay written, then the recorded run and the replays
/// reported side by side, as `report` would with them all.
fn replay_command(args: ReplayArgs) -> Result<(), Failure> {
    use tandem_analysis::what_if::SafeInput;
    if args.gains.len() != args.outputs.len() {
        return Err(Failure::usage(format!(
            "{} --gains but {} --output: give one --output for each --gains",
            args.gains.len(),
            args.outputs.len()
        )));
    }
    for output in &args.outputs {
        tandem_cli::check_output("--output", output)?;
    }
    tandem_recorder::what_if::check_outputs(&args.file, &args.outputs)?;
    let safe_input = match args.safe_input {
        SafeInputArg::Zero => SafeInput::Zero,
        SafeInputArg::Hold => SafeInput::Hold,
    };
    let mut replays = Vec::new();
    for (spec, output) in args.gains.iter().zip(&args.outputs) {
        let gain = match spec.strip_prefix("preset:") {
            Some(name) => GainArgs {
                preset: Some(name.to_string()),
                ..GainArgs::default()
            },
            None => GainArgs {
                gains: Some(spec.into()),
                ..GainArgs::default()
            },
        };
        let written =
            tandem_recorder::what_if::replay_under(&args.file, &gain, output, safe_input)?;
        replays.push(written);
    }
    let mut files = vec![args.file.clone()];
    files.extend(args.outputs.iter().cloned());
    let report = ReportArgs {
        files,
        out: args.out,
        json: args.json,
    };
    if !args.json {
        for written in &replays {
            println!("{}", tandem_recorder::what_if::describe(written));
        }
        println!();
    }
    report_files(report, replays)
}

/// The table and plots of every file; exit 7 (incomplete), once all is
/// written, when a file is cut short: its figures cover only its intact part.
fn report_command(args: ReportArgs) -> Result<(), Failure> {
    report_files(args, Vec::new())
}

/// [`report_command`], with what `replay` wrote for its `--json`.
fn report_files(
    args: ReportArgs,
    replays: Vec<tandem_analysis::what_if::ReplaySummary>,
) -> Result<(), Failure> {
    let mut metrics: Vec<Metrics> = Vec::new();
    let mut curves: Vec<Curves> = Vec::new();
    for path in &args.files {
        let (mut m, c) = report_on(path)?;
        let clashes = metrics.iter().filter(|r| r.label == m.label).count();
        if clashes > 0 {
            m.label = format!("{}-{}", m.label, clashes + 1);
        }
        curves.push(c.with_metrics(&m));
        metrics.push(m);
    }
    write_report(&args, &metrics, &curves, replays)?;
    let cut: Vec<String> = args
        .files
        .iter()
        .zip(&metrics)
        .filter_map(|(path, m)| {
            let found = m.completeness.as_ref()?;
            (!found.complete).then(|| format!("{} is {}", path.display(), found.describe()))
        })
        .collect();
    if cut.is_empty() {
        return Ok(());
    }
    Err(Failure::new(
        Exit::Incomplete,
        format!("{}; the report covers only what it holds", cut.join("; ")),
    ))
}

fn write_report(
    args: &ReportArgs,
    metrics: &[Metrics],
    curves: &[Curves],
    replays: Vec<tandem_analysis::what_if::ReplaySummary>,
) -> Result<(), Failure> {
    std::fs::create_dir_all(&args.out)
        .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", args.out.display())))?;
    let table = markdown(metrics);
    let md_path = args.out.join("report.md");
    std::fs::write(&md_path, &table)
        .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", md_path.display())))?;
    let plot_paths = plots::draw_all(curves, &args.out).map_err(Failure::runtime)?;
    if args.json {
        print_json(&ReportOutput {
            runs: metrics.to_vec(),
            table: md_path,
            plots: plot_paths,
            replays,
        });
    } else {
        print!("{table}");
        println!("\ntable: {}", md_path.display());
        for path in &plot_paths {
            println!("plot: {}", path.display());
        }
    }
    Ok(())
}
