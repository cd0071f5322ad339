//! `solve --method incremental | robust`: the incremental certificate's
//! synthesis at the nominal plant, or at every vertex of a box of objects.

use crate::{
    Method, SolveArgs, figures, positive, print_checks, print_solve_summary, refuse_failed_check,
    require_sampled_stability, solver_failure, solver_run, unsolved,
};
use tandem::param_box::ParamBox;
use tandem::{Gain, Gains, Plant};
use tandem_cli::Failure;
use tandem_synth::certificate::{CheckReport, spectral_abscissae};
use tandem_synth::incremental::{self, GainBoundForm, IncrementalOutcome, Synthesis};
use tandem_synth::outcome::{
    IncrementalCheck, IncrementalSolved, IncrementalVariables, entries, matrix_rows,
};

/// `--gain-bound-form`.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BoundForm {
    /// [[t, R], [R^T, S]] >= 0: bounds K S K^T, so K itself (less conservative).
    ThroughS,
    /// [[mu, R], [R^T, I]] >= 0: bounds K S.
    ThroughIdentity,
}

impl From<BoundForm> for GainBoundForm {
    fn from(form: BoundForm) -> Self {
        match form {
            BoundForm::ThroughS => GainBoundForm::ThroughS,
            BoundForm::ThroughIdentity => GainBoundForm::ThroughIdentity,
        }
    }
}

/// What is solved for: the plants (one, or a box's vertices) and the bound.
struct Request {
    region: Option<ParamBox>,
    vertices: Vec<Plant>,
    max_gain: Option<f64>,
    maximize: bool,
}

fn request(plant: &Plant, args: &SolveArgs) -> Result<Request, Failure> {
    let mut max_gain = args.max_gain.map(|g| positive("max-gain", g)).transpose()?;
    if args.method == Method::Incremental {
        return Ok(Request {
            region: None,
            vertices: vec![plant.clone()],
            max_gain,
            maximize: args.maximize_decay,
        });
    }
    let text = args.uncertain.as_deref().ok_or_else(|| {
        Failure::usage("--method robust needs --uncertain NAME=LO:HI,... (the box of objects)")
    })?;
    let region = ParamBox::parse(text).map_err(|e| Failure::usage(format!("--uncertain {e}")))?;
    max_gain.get_or_insert(Gain::from(tandem::gains::K_PAPER).norm().round());
    Ok(Request {
        vertices: region
            .vertices(&plant.params)
            .into_iter()
            .map(Plant::new)
            .collect(),
        region: Some(region),
        max_gain,
        maximize: args.alpha.is_none(),
    })
}

/// The certified outcome, or the failure that says why there is none.
fn find(
    synthesis: &Synthesis,
    request: &Request,
    args: &SolveArgs,
) -> Result<IncrementalOutcome, Failure> {
    let over = match &request.region {
        Some(region) => format!(
            " at the {} vertices of {}",
            request.vertices.len(),
            region.describe()
        ),
        None => String::new(),
    };
    let bound = request
        .max_gain
        .map(|g| format!(" with |K| <= {g}"))
        .unwrap_or_default();
    let (found, alpha) = if request.maximize {
        if request.max_gain.is_none() {
            return Err(Failure::usage(
                "--maximize-decay needs --max-gain (without a bound the decay rate is unbounded)",
            ));
        }
        (synthesis.maximize_decay().map_err(solver_failure)?, 0.0)
    } else {
        let alpha = positive("alpha", args.alpha.unwrap_or(1e-4))?;
        (synthesis.at(alpha).map_err(solver_failure)?, alpha)
    };
    if let Some(outcome) = found {
        return Ok(outcome);
    }
    let verdict = synthesis.diagnose(alpha).map_err(solver_failure)?;
    let what = if request.maximize {
        format!("incremental LMIs{over}{bound} at any decay rate >= 0")
    } else {
        format!("incremental LMIs{over} at alpha = {alpha}{bound}")
    };
    Err(unsolved(&what, "no certified point", verdict))
}

/// Solves, checks at every plant and refuses a gain the sampled loop
/// cannot hold at any vertex: the gains file, what `--json` prints, and
/// the check.
pub fn solve(
    plant: &Plant,
    rate_hz: f64,
    args: &SolveArgs,
) -> Result<(Gains, IncrementalSolved, CheckReport), Failure> {
    let request = request(plant, args)?;
    let synthesis = Synthesis {
        plants: &request.vertices,
        max_gain: request.max_gain,
        form: args.gain_bound_form.into(),
    };
    let outcome = find(&synthesis, &request, args)?;
    let report = incremental::check_over_plants(&request.vertices, &outcome);
    refuse_failed_check(&report)?;
    let k = outcome.k;
    for vertex in &request.vertices {
        require_sampled_stability(vertex, &k, rate_hz)?;
    }
    let radii = require_sampled_stability(plant, &k, rate_hz)?;
    let method = if request.region.is_some() {
        "robust"
    } else {
        "incremental"
    };
    let mut gains = Gains::new(k, method, &plant.params);
    gains.solver = Some(figures(&outcome.solution, outcome.alpha, request.max_gain));
    gains.certified_decay_rate = Some(outcome.alpha);
    gains.certified_box = request.region.as_ref().map(|r| r.completed(&plant.params));
    let nominal_rate = match &request.region {
        Some(_) => incremental::certified_decay_rate(plant, &k)
            .map_err(solver_failure)?
            .map(|(rate, _)| rate),
        None => Some(outcome.alpha),
    };
    let solved = IncrementalSolved {
        method: method.into(),
        k: entries(&k),
        alpha: outcome.alpha,
        max_gain: request.max_gain,
        gain_norm: k.norm(),
        gain_bound_form: incremental::form_name(synthesis.form).into(),
        solver: solver_run(&outcome.solution),
        certified_decay_rate: outcome.alpha,
        robust_decay_rate: request.region.as_ref().map(|_| outcome.alpha),
        region: request.region.as_ref().map(|r| r.describe()),
        vertices: request.vertices.len(),
        nominal_decay_rate: nominal_rate,
        spectral_abscissa: spectral_abscissae(plant, &k).to_vec(),
        sampled_spectral_radius: radii.to_vec(),
        certificate: IncrementalVariables {
            s: matrix_rows(&outcome.s),
            r: entries(&outcome.r),
            margins: report.margins.clone(),
        },
        check: IncrementalCheck {
            passed: report.passed(),
            violations: report.violations.clone(),
        },
    };
    Ok((gains, solved, report))
}

/// `solve --method incremental|robust` for people.
pub fn print_solved(solved: &IncrementalSolved, report: &CheckReport, rate_hz: f64) {
    print_summary(solved);
    print_solve_summary(
        &solved.k,
        &solved.solver,
        &solved.spectral_abscissa,
        solved.nominal_decay_rate,
    );
    println!("|K| = {:.4}", solved.gain_norm);
    print_checks(rate_hz, &solved.sampled_spectral_radius, report);
}

fn print_summary(solved: &IncrementalSolved) {
    let bound = solved
        .max_gain
        .map(|g| format!(", |K| <= {g} by {}", solved.gain_bound_form))
        .unwrap_or_default();
    match &solved.region {
        Some(region) => {
            println!(
                "robust certificate over {region} ({} vertices), alpha = {}{bound}",
                solved.vertices, solved.alpha
            );
            println!(
                "certified decay rate for every object in the box: {:.6} 1/s",
                solved.alpha
            );
            if let Some(rate) = solved.nominal_decay_rate {
                println!("at the config's object alone: {rate:.6} 1/s");
            }
        }
        None => println!("incremental certificate, alpha = {}{bound}", solved.alpha),
    }
}
