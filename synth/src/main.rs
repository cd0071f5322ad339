//! `tandem-synth`: gains by LMIs (Clarabel), and certificates for any gain.

mod curves;
mod loop_cli;
mod map;
mod model_box_cli;
mod model_cli;
mod robust_cli;
mod robustness;

use clap::{Args, Parser, Subcommand, ValueEnum};
use nalgebra::{DMatrix, DVector};
use std::path::PathBuf;
use tandem::gains::SolverFigures;
use tandem::run_config::RunConfig;
use tandem::{Gain, Gains, Plant};
use tandem_cli::{Exit, Failure, run_main};
use tandem_synth::certificate::{CheckReport, MARGIN, sampled_spectral_radii, spectral_abscissae};
use tandem_synth::incremental;
use tandem_synth::outcome::{
    PairVariables, SolverRun, TheoremCheck, TheoremSolved, TheoremVariables, Tradeoff, TradeoffRow,
    entries, matrix_rows,
};
use tandem_synth::sdp::{SdpError, Verdict};
use tandem_synth::theorem::{self, TheoremOutcome};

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
    #[arg(long, value_enum, default_value_t = robust_cli::BoundForm::ThroughS)]
    pub gain_bound_form: robust_cli::BoundForm,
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
    #[arg(long, value_enum, default_value_t = robust_cli::BoundForm::ThroughS)]
    gain_bound_form: robust_cli::BoundForm,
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

/// `solve` on the model: a family config's object is the paper's model at
/// its parameters, its `-o` file the family's format.
fn solve(args: SolveArgs) -> Result<(), Failure> {
    match model_cli::object(&args.common)? {
        RunConfig::Family(config) => model_cli::solve(
            &args,
            &tandem::model_config::ModelConfig::paper(&config)?,
            model_cli::GainsOutput::Family(&config.plant),
        ),
        RunConfig::Model(found) => model_cli::solve(&args, &found, model_cli::GainsOutput::Model),
    }
}

/// Certified decay rate of a gain by the incremental analysis, for the record.
pub fn analysis_rate(plant: &Plant, k: &Gain) -> Result<Option<f64>, Failure> {
    Ok(incremental::certified_decay_rate(plant, k)
        .map_err(solver_failure)?
        .map(|(rate, _)| rate))
}

pub fn figures(
    solution: &tandem_synth::sdp::Solution,
    alpha: f64,
    max_gain: Option<f64>,
) -> SolverFigures {
    SolverFigures {
        solver: "clarabel".into(),
        status: solution.status_name(),
        iterations: solution.iterations,
        solve_time_s: solution.solve_time_s,
        alpha: Some(alpha),
        max_gain,
    }
}

pub fn refuse_failed_check(report: &CheckReport) -> Result<(), Failure> {
    if report.passed() {
        return Ok(());
    }
    let worst = report
        .worst()
        .map(|m| format!("{} has max eigenvalue {:e}", m.name, m.max_eigenvalue))
        .unwrap_or_default();
    Err(infeasible(format!(
        "the solver's point fails the independent certificate check ({worst}{})",
        report.violations.join("; ")
    )))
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

/// Refuses a gain that the digital loop at the config's rate cannot hold.
pub fn require_sampled_stability(
    plant: &Plant,
    k: &Gain,
    rate_hz: f64,
) -> Result<[f64; 2], Failure> {
    let radii = sampled_spectral_radii(plant, k, 1.0 / rate_hz);
    if radii.iter().any(|r| r.is_nan() || *r >= 1.0) {
        return Err(infeasible(format!(
            "K = {:?} is unstable in the sampled loop at {rate_hz} Hz (spectral radii of \
             Phi_q + Gamma_q K: {radii:?}); lower alpha or bound the gain",
            entries(k)
        )));
    }
    Ok(radii)
}

/// Theorem 4.1's gain for the plant, checked by nalgebra and in the
/// sampled loop: the gains file, what `--json` prints, and the check.
fn solve_theorem(
    plant: &Plant,
    alpha: f64,
    rate_hz: f64,
) -> Result<(Gains, TheoremSolved, CheckReport), Failure> {
    let outcome: TheoremOutcome = theorem::synthesize(plant, alpha).map_err(solver_failure)?;
    let solution = &outcome.solution;
    let what = format!("LMIs (11)(12) with alpha1 = {alpha}");
    let candidate = theorem::gain(&outcome.point)
        .filter(|_| solution.solved())
        .map(|k| (k, theorem::check(plant, alpha, &k, &outcome.point)));
    let Some((k, report)) = candidate.filter(|(_, report)| report.passed()) else {
        let verdict = theorem::diagnose(plant, alpha).map_err(solver_failure)?;
        return Err(unsolved(&what, &solution.status_name(), verdict));
    };
    let radii = require_sampled_stability(plant, &k, rate_hz)?;
    let mut gains = Gains::new(k, "theorem", &plant.params);
    gains.solver = Some(figures(solution, alpha, None));
    gains.certified_decay_rate = analysis_rate(plant, &k)?;
    let solved = TheoremSolved {
        method: "theorem".into(),
        k: entries(&k),
        alpha,
        solver: solver_run(solution),
        certified_decay_rate: gains.certified_decay_rate,
        spectral_abscissa: spectral_abscissae(plant, &k).to_vec(),
        sampled_spectral_radius: radii.to_vec(),
        certificate: theorem_variables(&outcome.point, &report),
        check: TheoremCheck {
            passed: report.passed(),
            margins: report.margins.clone(),
        },
    };
    Ok((gains, solved, report))
}

/// S, R and each pair's multipliers, with the margins of its LMIs.
fn theorem_variables(point: &theorem::TheoremPoint, report: &CheckReport) -> TheoremVariables {
    let margin = |name: String| {
        report
            .margins
            .iter()
            .find(|m| m.name == name)
            .map(|m| m.max_eigenvalue)
    };
    let pairs = point
        .pairs
        .iter()
        .map(|p| {
            let (i, j) = (p.i as u32 + 1, p.j as u32 + 1);
            let tag = format!("({i},{j})");
            let diagonal =
                |d: &[f64]| matrix_rows(&DMatrix::from_diagonal(&DVector::from_column_slice(d)));
            PairVariables {
                i,
                j,
                e: diagonal(&p.e),
                f: diagonal(&p.f),
                beta: p.beta,
                xi: p.xi,
                margin_11: margin(format!("LMI (11){tag}")),
                margin_12: margin(format!("LMI (12){tag}")),
            }
        })
        .collect();
    TheoremVariables {
        s: matrix_rows(&point.s),
        r: entries(&point.r),
        pairs,
    }
}

fn print_theorem(solved: &TheoremSolved, report: &CheckReport, rate_hz: f64) {
    println!("Theorem 4.1, alpha1 = {}", solved.alpha);
    print_solve_summary(
        &solved.k,
        &solved.solver,
        &solved.spectral_abscissa,
        solved.certified_decay_rate,
    );
    print_checks(rate_hz, &solved.sampled_spectral_radius, report);
}

pub fn solver_run(solution: &tandem_synth::sdp::Solution) -> SolverRun {
    SolverRun {
        status: solution.status_name(),
        iterations: solution.iterations,
        solve_time_s: solution.solve_time_s,
    }
}

/// The sampled-loop spectra and the independent check, for people.
pub fn print_checks(rate_hz: f64, radii: &[f64], report: &CheckReport) {
    println!(
        "sampled loop at {rate_hz} Hz: spectral radii {}",
        fixed(radii, 6)
    );
    print!(
        "independent check (nalgebra eigenvalues):\n{}",
        report.describe()
    );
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

pub fn print_solve_summary(k: &[f64], solver: &SolverRun, abscissa: &[f64], rate: Option<f64>) {
    println!("K = {k:?}");
    println!(
        "solver: clarabel, status {}, {} iterations, {:.3} ms",
        solver.status,
        solver.iterations,
        solver.solve_time_s * 1e3
    );
    println!("spectral abscissa of A_q + BK: {}", per_mode(abscissa));
    match rate {
        Some(rate) => println!("certified decay rate (incremental analysis): {rate:.6} 1/s"),
        None => println!("certified decay rate: none found"),
    }
}

/// `certify` on the model: a family config's object is the paper's model
/// at its parameters, its `-o` file the family's format.
fn certify(args: CertifyArgs) -> Result<(), Failure> {
    match model_cli::object(&args.common)? {
        RunConfig::Family(config) => model_cli::certify(
            &args,
            &tandem::model_config::ModelConfig::paper(&config)?,
            model_cli::GainsOutput::Family(&config.plant),
        ),
        RunConfig::Model(found) => model_cli::certify(&args, &found, model_cli::GainsOutput::Model),
    }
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
