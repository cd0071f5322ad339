//! `tandem-synth`: gains by LMIs (Clarabel), and certificates for any gain.

mod curves;
mod loop_cli;
mod map;
mod model_box_cli;
mod model_cli;
mod robustness;

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use tandem::model_config::ModelConfig;
use tandem_cli::{Exit, Failure, run_main};
use tandem_synth::certificate_check::MARGIN;
use tandem_synth::outcome::{SolverRun, Tradeoff, TradeoffRow};
use tandem_synth::sdp::{SdpError, Verdict};

#[derive(Parser)]
#[command(
    name = "tandem-synth",
    version,
    about = "Synthesize and certify Tandem's slave gain K",
    after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage, Exit::NoCertificate]),
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve LMIs for K and write a gains file.
    Solve(SolveArgs),
    /// Certify a fixed K: decay rate, spectra, Theorem 4.1 feasibility.
    Certify(CertifyArgs),
    /// Gain bound -> largest certified decay rate, as a table.
    Tradeoff(TradeoffArgs),
    /// Certified rate vs consecutive late (held) answers for the paper's,
    /// the comparison, the theorem and the incremental K: table and PNG.
    Robustness(robustness::RobustnessArgs),
    /// Certified rate of each gain over one object parameter, point by
    /// point: where a gain works and how fast (table, CSV, PNG).
    Map(map::MapArgs),
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// The paper's Theorem 4.1, LMIs (11) and (12).
    Theorem,
    /// The incremental (polytopic) certificate of docs/model.md.
    Incremental,
    /// The incremental certificate at every vertex of --uncertain's box:
    /// the K certified fastest for every object in it.
    Robust,
}

/// `--gain-bound-form`.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BoundForm {
    /// [[t I, R], [R^T, S]] >= 0: bounds K S K^T, so K itself (less conservative).
    ThroughS,
    /// [[t I, R], [R^T, I]] >= 0: bounds K S.
    ThroughIdentity,
}

impl From<BoundForm> for tandem_synth::incremental::GainBoundForm {
    fn from(form: BoundForm) -> Self {
        match form {
            BoundForm::ThroughS => Self::ThroughS,
            BoundForm::ThroughIdentity => Self::ThroughIdentity,
        }
    }
}

#[derive(Args)]
pub struct Common {
    /// Scenario TOML (default: the paper's §4.2): the family's named
    /// parameters, or `model = "PATH"` naming a model file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// A piecewise-affine model file (models/chua.toml, docs/model.md),
    /// at the default loop timing.
    #[arg(long, conflicts_with = "config")]
    pub model: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct SolveArgs {
    #[arg(long, value_enum)]
    pub method: Method,
    /// Decay parameter (theorem: alpha1, default 1e-4; incremental: alpha).
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Incremental: bisect for the largest certified decay rate (needs
    /// --max-gain; --max-gain without --alpha bisects too). Robust always
    /// does, unless --alpha is given.
    #[arg(long, conflicts_with = "alpha")]
    pub maximize_decay: bool,
    /// Incremental and robust: bound on |K| (2-norm); robust's default is
    /// the paper gain's norm, 1929.
    #[arg(long)]
    pub max_gain: Option<f64>,
    /// Robust: the box of parameters (NAME among the model's parameters,
    /// the family's m1, m2, c, c1, k, k2; e.g. k=5:10,c=1:4); the gains
    /// file carries it.
    #[arg(long, value_name = "NAME=LO:HI,...")]
    pub uncertain: Option<String>,
    /// How the synthesis imposes |K| <= G (docs/synthesis.md compares them).
    #[arg(long, value_enum, default_value_t = BoundForm::ThroughS)]
    pub gain_bound_form: BoundForm,
    /// Where to write the gains file.
    #[arg(short = 'o', long)]
    pub output: Option<PathBuf>,
    #[command(flatten)]
    pub common: Common,
}

#[derive(Args)]
struct CertifyArgs {
    /// A published gain: paper or comparison.
    #[arg(long, group = "gain_source")]
    preset: Option<String>,
    /// A gain as k1,k2,k3,k4.
    #[arg(
        long,
        group = "gain_source",
        value_delimiter = ',',
        allow_hyphen_values = true
    )]
    gain: Option<Vec<f64>>,
    /// A gains file.
    #[arg(long, group = "gain_source")]
    gains: Option<PathBuf>,
    /// Accept a gains file or preset made for other plant parameters.
    #[arg(long)]
    pub allow_plant_mismatch: bool,
    /// alpha1 for the Theorem 4.1 feasibility test.
    #[arg(long, default_value_t = 1e-4)]
    alpha: f64,
    /// Also write K with its certified decay rate as a gains file, so a run
    /// of a published gain records its certificate as a synthesized one does.
    #[arg(short = 'o', long)]
    pub output: Option<PathBuf>,
    #[command(flatten)]
    loop_args: loop_cli::LoopArgs,
    #[command(flatten)]
    uncertain: model_box_cli::UncertainArgs,
    #[command(flatten)]
    common: Common,
}

#[derive(Args)]
struct TradeoffArgs {
    /// Gain bounds, comma separated.
    #[arg(long, value_delimiter = ',', required = true)]
    max_gain: Vec<f64>,
    /// Also write the table as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// How the synthesis imposes |K| <= G (docs/synthesis.md compares them).
    #[arg(long, value_enum, default_value_t = BoundForm::ThroughS)]
    gain_bound_form: BoundForm,
    #[command(flatten)]
    common: Common,
}

fn main() -> std::process::ExitCode {
    run_main("tandem-synth", || {
        let cli = Cli::parse();
        match cli.command {
            Command::Solve(args) => solve(args),
            Command::Certify(args) => certify(args),
            Command::Tradeoff(args) => tradeoff(args),
            Command::Robustness(args) => robustness::run(args),
            Command::Map(args) => map::run(args),
        }
    })
}

pub fn solver_failure(e: SdpError) -> Failure {
    Failure::runtime(format!("solver: {e}"))
}

pub fn infeasible(message: impl std::fmt::Display) -> Failure {
    Failure::new(
        Exit::NoCertificate,
        format!("infeasible: {message}; no gains file written"),
    )
}

/// Largest decay rate a flag takes (1/s): no loop can run faster than the
/// highest rate a config accepts, and past it the LMIs only meet the
/// solver's numerical limits (a NumericalError, not an answer).
const MAX_ALPHA: f64 = tandem::config::MAX_RATE_HZ;
/// Largest gain bound: G² = 1e10 stays well inside the solver's range.
const MAX_GAIN_BOUND: f64 = 1e5;

pub fn positive(name: &str, value: f64) -> Result<f64, Failure> {
    let max = if name == "alpha" {
        MAX_ALPHA
    } else {
        MAX_GAIN_BOUND
    };
    if value.is_finite() && value > 0.0 && value <= max {
        Ok(value)
    } else {
        Err(Failure::usage(format!(
            "--{name} must be a number > 0 and at most {max:e}, got {value}"
        )))
    }
}

pub fn print_json(value: &impl serde::Serialize) {
    println!(
        "{}",
        serde_json::to_string_pretty(value).expect("outcomes serialize")
    );
}

/// Runs `command` on the object as a model: a family config's is the
/// paper's model at its parameters, and its `-o` file the family's format
/// (what the loop processes read).
fn on_the_model(
    common: &Common,
    command: impl FnOnce(&ModelConfig, model_cli::GainsOutput) -> Result<(), Failure>,
) -> Result<(), Failure> {
    let run = model_cli::object(common)?;
    let output = match run.plant_file() {
        Some(config) => model_cli::GainsOutput::PlantFile(config.plant),
        None => model_cli::GainsOutput::Model,
    };
    command(run.model_config(), output)
}

fn solve(args: SolveArgs) -> Result<(), Failure> {
    on_the_model(&args.common, |found, output| {
        model_cli::solve(&args, found, output)
    })
}

/// The failure for a problem the main solve did not solve, after phase one
/// has decided whether it is infeasible.
pub fn unsolved(what: &str, main_status: &str, verdict: Verdict) -> Failure {
    match verdict {
        Verdict::Infeasible { least_violation } => infeasible(format!(
            "{what}: no point satisfies them (the least achievable largest eigenvalue is \
             {least_violation:.3e}, strictness needs < -{MARGIN:e})"
        )),
        Verdict::Feasible { least_violation } => Failure::runtime(format!(
            "{what}: Clarabel ended with {main_status}, though phase one finds a point with margin \
             {least_violation:.3e}"
        )),
        Verdict::Undecided { status } => Failure::runtime(format!(
            "{what}: Clarabel ended with {main_status}, and phase one with {status}"
        )),
    }
}

pub fn solver_run(solution: &tandem_synth::sdp::Solution) -> SolverRun {
    SolverRun {
        status: solution.status_name(),
        iterations: solution.iterations,
        solve_time_s: solution.solve_time_s,
    }
}

/// Numbers with `digits` decimals, comma separated.
pub fn fixed(values: &[f64], digits: usize) -> String {
    let each: Vec<String> = values.iter().map(|v| format!("{v:.digits$}")).collect();
    each.join(", ")
}

/// Each mode's value, for people: "mode 1 -0.5000, mode 2 -0.2500".
pub fn per_mode(values: &[f64]) -> String {
    let each: Vec<String> = values
        .iter()
        .enumerate()
        .map(|(i, v)| format!("mode {} {v:.4}", i + 1))
        .collect();
    each.join(", ")
}

fn certify(args: CertifyArgs) -> Result<(), Failure> {
    on_the_model(&args.common, |found, output| {
        model_cli::certify(&args, found, output)
    })
}

fn tradeoff(args: TradeoffArgs) -> Result<(), Failure> {
    let found = model_cli::model_object(&args.common)?;
    let bounds: Vec<f64> = args
        .max_gain
        .iter()
        .map(|g| positive("max-gain", *g))
        .collect::<Result<_, _>>()?;
    model_cli::tradeoff(&args, &found, &bounds)
}

/// The table's CSV (columns `k_names` for K's entries), JSON or text, and
/// exit 3 if a bound has no certified gain.
fn finish_tradeoff(
    args: &TradeoffArgs,
    rows: &[TradeoffRow],
    k_names: &[String],
) -> Result<(), Failure> {
    if let Some(path) = &args.csv {
        std::fs::write(path, tradeoff_csv(rows, k_names))
            .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))?;
    }
    if args.common.json {
        print_json(&Tradeoff {
            rows: rows.to_vec(),
        });
    } else {
        print_tradeoff(rows);
    }
    if let Some(row) = rows.iter().find(|row| row.k.is_none()) {
        return Err(Failure::new(
            Exit::NoCertificate,
            format!("infeasible: no certified gain with |K| <= {}", row.max_gain),
        ));
    }
    Ok(())
}

fn tradeoff_csv(rows: &[TradeoffRow], k_names: &[String]) -> String {
    let mut csv = format!(
        "max_gain,certified_decay_rate,{},gain_norm\n",
        k_names.join(",")
    );
    for row in rows {
        let bound = row.max_gain;
        match (&row.k, row.certified_decay_rate, row.gain_norm) {
            (Some(k), Some(alpha), Some(norm)) => {
                let k: Vec<String> = k.iter().map(f64::to_string).collect();
                csv.push_str(&format!("{bound},{alpha},{},{norm}\n", k.join(",")));
            }
            _ => csv.push_str(&format!("{bound},,{},\n", ",".repeat(k_names.len() - 1))),
        }
    }
    csv
}

fn print_tradeoff(rows: &[TradeoffRow]) {
    println!("{:>10}  {:>12}  {:>10}  K", "max |K|", "decay 1/s", "|K|");
    for row in rows {
        let bound = row.max_gain;
        match (&row.k, row.certified_decay_rate, row.gain_norm) {
            (Some(k), Some(alpha), Some(norm)) => {
                let k: Vec<String> = k.iter().map(|v| format!("{v:.4}")).collect();
                println!(
                    "{bound:>10}  {alpha:>12.6}  {norm:>10.2}  [{}]",
                    k.join(", ")
                );
            }
            _ => println!("{bound:>10}  {:>12}", "infeasible"),
        }
    }
}
