//! `tandem-synth`: gains by LMIs (Clarabel), and certificates for any gain.

mod curves;
mod loop_cli;
mod map;
mod robust_cli;
mod robustness;
mod uncertain_cli;

use clap::{Args, Parser, Subcommand, ValueEnum};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use tandem::gains::{self, SolverFigures};
use tandem::{Config, FingerprintCheck, Gain, Gains, Plant};
use tandem_cli::{Exit, Failure, run_main};
use tandem_synth::certificate::{
    CheckReport, MARGIN, rows, sampled_spectral_radii, spectral_abscissae,
};
use tandem_synth::incremental;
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
    /// Scenario TOML (default: the paper's §4.2).
    #[arg(long)]
    pub config: Option<PathBuf>,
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
    /// --max-gain). Robust always does, unless --alpha is given.
    #[arg(long, conflicts_with = "alpha")]
    pub maximize_decay: bool,
    /// Incremental and robust: bound on |K| (2-norm); robust's default is
    /// the paper gain's norm, 1929.
    #[arg(long)]
    pub max_gain: Option<f64>,
    /// Robust: the box of object parameters (NAME among m1, m2, c, c1, k,
    /// k2; e.g. k=5:10,c=1:4); the gains file carries it.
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
    allow_plant_mismatch: bool,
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
    uncertain: uncertain_cli::UncertainArgs,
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

pub fn print_json(value: &Value) {
    println!(
        "{}",
        serde_json::to_string_pretty(value).expect("JSON values serialize")
    );
}

pub fn vector(k: &Gain) -> Vec<f64> {
    k.iter().copied().collect()
}

fn solve(args: SolveArgs) -> Result<(), Failure> {
    let config = Config::load_or_paper(args.common.config.as_deref())?;
    let plant = Plant::new(config.plant);
    if args.uncertain.is_some() && args.method != Method::Robust {
        return Err(Failure::usage("--uncertain belongs to --method robust"));
    }
    let (gains, _report) = match args.method {
        Method::Theorem => {
            if args.maximize_decay || args.max_gain.is_some() {
                return Err(Failure::usage(
                    "--maximize-decay and --max-gain belong to --method incremental or robust",
                ));
            }
            let alpha = positive("alpha", args.alpha.unwrap_or(1e-4))?;
            solve_theorem(&plant, alpha, config.timing.rate_hz, args.common.json)?
        }
        Method::Incremental | Method::Robust => {
            robust_cli::solve(&plant, config.timing.rate_hz, &args)?
        }
    };
    if let Some(path) = &args.output {
        gains.save(path)?;
        if !args.common.json {
            println!("wrote {}", path.display());
        }
    }
    Ok(())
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
            vector(k)
        )));
    }
    Ok(radii)
}

fn solve_theorem(
    plant: &Plant,
    alpha: f64,
    rate_hz: f64,
    json: bool,
) -> Result<(Gains, CheckReport), Failure> {
    let outcome: TheoremOutcome = theorem::synthesize(plant, alpha).map_err(solver_failure)?;
    let solution = &outcome.solution;
    let what = format!("LMIs (11)(12) with alpha1 = {alpha}");
    let candidate = outcome
        .point
        .gain()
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
    if json {
        let margin = |name: &str| {
            report
                .margins
                .iter()
                .find(|m| m.name == name)
                .map(|m| m.max_eigenvalue)
        };
        let pairs: Vec<Value> = outcome
            .point
            .pairs
            .iter()
            .map(|p| {
                let tag = format!("({},{})", p.i, p.j);
                json!({"i": p.i, "j": p.j, "E": [[p.e]], "F": [[p.f]], "beta": p.beta, "xi": p.xi,
                       "margin_11": margin(&format!("LMI (11){tag}")),
                       "margin_12": margin(&format!("LMI (12){tag}"))})
            })
            .collect();
        print_json(&json!({
            "method": "theorem", "K": vector(&k), "alpha": alpha,
            "status": solution.status_name(), "iterations": solution.iterations,
            "solve_time_s": solution.solve_time_s,
            "certified_decay_rate": gains.certified_decay_rate,
            "spectral_abscissa": spectral_abscissae(plant, &k),
            "sampled_spectral_radius": radii,
            "certificate": {"S": rows(&outcome.point.s), "R": vector(&outcome.point.r), "pairs": pairs},
            "check": {"passed": report.passed(), "margins": report.margins},
        }));
    } else {
        println!("Theorem 4.1, alpha1 = {alpha}");
        print_solve_summary(&k, solution, plant, gains.certified_decay_rate);
        print_checks(rate_hz, &radii, &report);
    }
    Ok((gains, report))
}

/// The sampled-loop spectra and the independent check, for people.
pub fn print_checks(rate_hz: f64, radii: &[f64; 2], report: &CheckReport) {
    println!(
        "sampled loop at {rate_hz} Hz: spectral radii {:.6}, {:.6}",
        radii[0], radii[1]
    );
    print!(
        "independent check (nalgebra eigenvalues):\n{}",
        report.describe()
    );
}

pub fn print_solve_summary(
    k: &Gain,
    solution: &tandem_synth::sdp::Solution,
    plant: &Plant,
    rate: Option<f64>,
) {
    println!("K = {:?}", vector(k));
    println!(
        "solver: clarabel, status {}, {} iterations, {:.3} ms",
        solution.status_name(),
        solution.iterations,
        solution.solve_time_s * 1e3
    );
    let [m1, m2] = spectral_abscissae(plant, k);
    println!("spectral abscissa of A_q + BK: mode 1 {m1:.4}, mode 2 {m2:.4}");
    match rate {
        Some(rate) => println!("certified decay rate (incremental analysis): {rate:.6} 1/s"),
        None => println!("certified decay rate: none found"),
    }
}

/// The gain `certify` is asked about: exactly one of --preset, --gain, --gains.
fn given_gain(args: &CertifyArgs, plant: &Plant) -> Result<Gains, Failure> {
    let check = if args.allow_plant_mismatch {
        FingerprintCheck::Override
    } else {
        FingerprintCheck::Enforce
    };
    match (&args.preset, &args.gain, &args.gains) {
        (Some(name), None, None) => {
            if !gains::PRESET_NAMES.contains(&name.as_str()) {
                return Err(Failure::usage(format!(
                    "--preset must be one of {:?}, got {name:?}",
                    gains::PRESET_NAMES
                )));
            }
            let source = gains::GainSource::Preset(name.clone());
            Ok(gains::resolve(&source, &plant.params, check)?)
        }
        (None, Some(values), None) => {
            if values.len() != 4 || values.iter().any(|v| !v.is_finite()) {
                return Err(Failure::usage(format!(
                    "--gain needs 4 finite numbers k1,k2,k3,k4, got {values:?}"
                )));
            }
            let k = Gain::from_iterator(values.iter().copied());
            Ok(Gains {
                origin: "--gain".to_string(),
                ..Gains::new(k, "given", &plant.params)
            })
        }
        (None, None, Some(path)) => Ok(Gains::load(Path::new(path), &plant.params, check)?),
        _ => Err(Failure::usage(
            "give exactly one of --preset, --gain, --gains",
        )),
    }
}

/// What `certify` found about one gain.
struct Certificate {
    k: Gain,
    origin: String,
    rate: Option<(f64, nalgebra::Matrix4<f64>)>,
    rate_time: f64,
    abscissa: [f64; 2],
    radii: [f64; 2],
    rate_hz: f64,
    theorem_feasible: bool,
    alpha: f64,
    running: Option<tandem_cli::certificate::LoopCertificate>,
}

fn certify(args: CertifyArgs) -> Result<(), Failure> {
    let config = Config::load_or_paper(args.common.config.as_deref())?;
    let plant = Plant::new(config.plant);
    let mut given = given_gain(&args, &plant)?;
    let k = given.k;
    let alpha = positive("alpha", args.alpha)?;
    // Checked even when no loop certificate is asked for: a bad --rate is
    // never silently ignored.
    loop_cli::loop_rate(args.loop_args.rate, config.timing.rate_hz)?;
    let started = std::time::Instant::now();
    let rate = incremental::certified_decay_rate(&plant, &k).map_err(solver_failure)?;
    if let Some(path) = &args.output {
        // The rate is this plant's: the file says so, whatever the gain
        // was first made for.
        given.certified_decay_rate = rate.map(|(r, _)| r);
        given.plant_fingerprint = plant.params.fingerprint();
        given.save(path)?;
    }
    let rate_time = started.elapsed().as_secs_f64();
    let (theorem_feasible, _) =
        theorem::feasible_for_gain(&plant, alpha, &k).map_err(solver_failure)?;
    let running = if args.loop_args.asked() {
        let config_rate = config.timing.rate_hz;
        Some(loop_cli::certify_loop(
            &plant,
            &k,
            &args.loop_args,
            config_rate,
        )?)
    } else {
        None
    };
    let robust = uncertain_cli::certify(&config.plant, &k, &args.uncertain)?;
    let found = Certificate {
        k,
        origin: given.origin,
        rate,
        rate_time,
        abscissa: spectral_abscissae(&plant, &k),
        radii: sampled_spectral_radii(&plant, &k, config.timing.period()),
        rate_hz: config.timing.rate_hz,
        theorem_feasible,
        alpha,
        running,
    };
    let (robust_json, robust_line) = robust.unzip();
    if args.common.json {
        print_certificate_json(found, robust_json);
    } else {
        print_certificate(&found);
        robust_line.iter().for_each(|line| println!("{line}"));
    }
    Ok(())
}

fn print_certificate_json(found: Certificate, robust: Option<Value>) {
    let mut out = json!({
        "K": vector(&found.k), "origin": found.origin,
        "certified_decay_rate": found.rate.map(|(r, _)| r),
        "certificate_P": found.rate.map(|(_, p)| rows(&p)),
        "spectral_abscissa": found.abscissa,
        "sampled_spectral_radius": found.radii, "rate_hz": found.rate_hz,
        "theorem_feasible": found.theorem_feasible, "theorem_alpha": found.alpha,
        "bisection_time_s": found.rate_time,
    });
    let running = found
        .running
        .map(|r| serde_json::to_value(r).expect("a loop certificate serializes"));
    for extra in [running, robust] {
        if let (Some(Value::Object(extra)), Value::Object(out)) = (extra, &mut out) {
            out.extend(extra);
        }
    }
    print_json(&out);
}

fn print_certificate(found: &Certificate) {
    println!("K = {:?} ({})", vector(&found.k), found.origin);
    match found.rate {
        Some((r, _)) => println!(
            "certified decay rate: {r:.6} 1/s (common quadratic P, bisection to 1e-4 relative, {:.1} ms)",
            found.rate_time * 1e3
        ),
        None => println!("certified decay rate: none (no common quadratic P even at rate 0)"),
    }
    println!(
        "spectral abscissa of A_q + BK: mode 1 {:.4}, mode 2 {:.4}",
        found.abscissa[0], found.abscissa[1]
    );
    println!(
        "sampled loop at {} Hz: spectral radii of Phi_q + Gamma_q K {:.6}, {:.6}",
        found.rate_hz, found.radii[0], found.radii[1]
    );
    println!(
        "Theorem 4.1 LMIs (11)(12) with R = K S, alpha1 = {}: {}",
        found.alpha,
        if found.theorem_feasible {
            "feasible"
        } else {
            "infeasible"
        }
    );
    if let Some(running) = &found.running {
        loop_cli::print_loop(running);
    }
}

fn tradeoff(args: TradeoffArgs) -> Result<(), Failure> {
    let config = Config::load_or_paper(args.common.config.as_deref())?;
    let plant = Plant::new(config.plant);
    let bounds: Vec<f64> = args
        .max_gain
        .iter()
        .map(|g| positive("max-gain", *g))
        .collect::<Result<_, _>>()?;
    let mut rows_out = Vec::new();
    for bound in &bounds {
        let outcome = incremental::Synthesis {
            form: args.gain_bound_form.into(),
            ..incremental::Synthesis::nominal(&plant, Some(*bound))
        }
        .maximize_decay()
        .map_err(solver_failure)?;
        rows_out.push((*bound, outcome.map(|o| (o.alpha, o.k))));
    }
    let mut csv = String::from("max_gain,certified_decay_rate,k1,k2,k3,k4,gain_norm\n");
    for (bound, found) in &rows_out {
        match found {
            Some((alpha, k)) => csv.push_str(&format!(
                "{bound},{alpha},{},{},{},{},{}\n",
                k[0],
                k[1],
                k[2],
                k[3],
                k.norm()
            )),
            None => csv.push_str(&format!("{bound},,,,,,\n")),
        }
    }
    if let Some(path) = &args.csv {
        std::fs::write(path, &csv)
            .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))?;
    }
    if args.common.json {
        let rows_json: Vec<Value> = rows_out
            .iter()
            .map(|(bound, found)| match found {
                Some((alpha, k)) => json!({"max_gain": bound, "certified_decay_rate": alpha, "K": vector(k), "gain_norm": k.norm()}),
                None => json!({"max_gain": bound, "certified_decay_rate": null, "K": null}),
            })
            .collect();
        print_json(&json!({ "rows": rows_json }));
    } else {
        println!("{:>10}  {:>12}  {:>10}  K", "max |K|", "decay 1/s", "|K|");
        for (bound, found) in &rows_out {
            match found {
                Some((alpha, k)) => println!(
                    "{bound:>10}  {alpha:>12.6}  {:>10.2}  [{:.4}, {:.4}, {:.4}, {:.4}]",
                    k.norm(),
                    k[0],
                    k[1],
                    k[2],
                    k[3]
                ),
                None => println!("{bound:>10}  {:>12}", "infeasible"),
            }
        }
    }
    if let Some((bound, _)) = rows_out.iter().find(|(_, found)| found.is_none()) {
        return Err(Failure::new(
            Exit::NoCertificate,
            format!("infeasible: no certified gain with |K| <= {bound}"),
        ));
    }
    Ok(())
}
