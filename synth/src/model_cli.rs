//! Every `tandem-synth` command on a model file (docs/model.md, "Any PWA
//! pair"): `--model FILE`, or `--config` naming one (`model = "PATH"`).
//! `solve` gives Theorem 4.1's K or the incremental synthesis's, `certify`
//! every certificate of a gain (`--uncertain` over a box of its named
//! parameters), `tradeoff` the rate per gain bound, `robustness` the held
//! curves of its two gains.

use crate::loop_cli::{self, LoopArgs};
use crate::model_box_cli::{self, SoundBox};
use crate::{
    CertifyArgs, Common, Method, SolveArgs, TradeoffArgs, infeasible, positive, print_json,
    solver_failure, solver_run, unsolved,
};
use nalgebra::{DMatrix, DVector};
use std::path::Path;
use tandem::gain_method::GainMethod;
use tandem::gains::SolverFigures;
use tandem::model_config::ModelConfig;
use tandem::param_box::ParamBox;
use tandem::pwa::{Preset, PwaModel};
use tandem::pwa_gains::{ModelGains, ModelGainsFile};
use tandem::run_config::RunConfig;
use tandem::{FingerprintCheck, Gain, Gains, PlantParams};
use tandem_cli::{Exit, Failure};
use tandem_synth::certificate_check::CheckReport;
use tandem_synth::incremental::{self, GainBound, Refusal};
use tandem_synth::outcome::{
    ModelCertified, PairVariables, Solved, SolvedCheck, SolvedVariables, SolverRun, TradeoffRow,
    matrix_rows,
};
use tandem_synth::progress::Progress;
use tandem_synth::pwa_theorem;
use tandem_synth::sampled::LoopMaps;

/// `--model FILE`, or `--config` (a family's or one naming a model), or
/// the paper's scenario.
pub fn object(common: &Common) -> Result<RunConfig, Failure> {
    let object = match &common.model {
        Some(path) => RunConfig::of_model(ModelConfig::of_model_file(path)?),
        None => RunConfig::load_or_paper(common.config.as_deref())?,
    };
    if object.plant_file().is_none() {
        let found = object.model_config();
        for warning in &found.model.warnings {
            eprintln!(
                "tandem-synth: warning: {}: {warning}",
                found.model_path.display()
            );
        }
    }
    Ok(object)
}

/// The object as a model: a `[plant]` config (or none, the paper's) is
/// the built-in `models/paper.toml` at its parameters.
pub fn model_object(common: &Common) -> Result<ModelConfig, Failure> {
    Ok(object(common)?.model_config().clone())
}

fn refused(e: Refusal) -> Failure {
    match e {
        Refusal::Solver(e) => solver_failure(e),
        Refusal::GainShape { .. } => Failure::usage(format!("--gain: {e}")),
        Refusal::Discontinuous { .. } => Failure::new(Exit::NoCertificate, e.to_string()),
    }
}

/// A gain with what it came from, before it is assessed.
struct Candidate {
    k: DMatrix<f64>,
    method: GainMethod,
    origin: String,
    solver: Option<SolverRun>,
    synthesis: Option<Solved>,
}

/// Every certificate of `k` on the model at the config's rate.
fn assess(
    found: &ModelConfig,
    candidate: Candidate,
    theorem_alpha: f64,
    loop_args: Option<&LoopArgs>,
) -> Result<ModelCertified, Failure> {
    let (model, k) = (&found.model, &candidate.k);
    let (rate, refused_why) = match incremental::certified_decay_rate(model, k) {
        Ok(rate) => (rate, None),
        Err(e @ Refusal::Discontinuous { .. }) => (None, Some(e.to_string())),
        Err(e) => return Err(refused(e)),
    };
    let progress = theorem_progress(model, "the gain against Theorem 4.1");
    let (theorem_feasible, _) = pwa_theorem::feasible_for_gain(model, theorem_alpha, k, &progress)
        .map_err(solver_failure)?;
    let rate_hz = found.timing.rate_hz;
    let running = match loop_args.filter(|a| a.asked()) {
        Some(args) => Some(loop_cli::certify_loop(
            |period| LoopMaps::of_model(model, k, period),
            args,
            rate_hz,
        )?),
        None => None,
    };
    Ok(ModelCertified {
        model: model.name.clone(),
        model_fingerprint: model.fingerprint(),
        method: candidate.method,
        origin: candidate.origin,
        k: matrix_rows(k),
        gain_norm: incremental::spectral_norm(k),
        certified_decay_rate: rate.as_ref().map(|(r, _)| *r),
        incremental_refused: refused_why,
        certificate_p: rate.as_ref().map(|(_, p)| matrix_rows(p)),
        spectral_abscissa: incremental::spectral_abscissae(model, k),
        sampled_spectral_radius: LoopMaps::of_model(model, k, found.timing.period())
            .spectral_radii(),
        rate_hz,
        theorem_alpha,
        theorem_feasible,
        solver: candidate.solver,
        running,
        robust: None,
        synthesis: candidate.synthesis,
    })
}

fn print_certified(found: &ModelCertified, model: &PwaModel) {
    println!(
        "model {} ({} states, {} inputs, {} modes), {}",
        found.model,
        model.n_states(),
        model.n_inputs(),
        model.modes.len(),
        found.model_fingerprint
    );
    println!(
        "K = {:?} ({}, {}), |K| = {:.4}",
        found.k, found.method, found.origin, found.gain_norm
    );
    if let Some(solver) = &found.solver {
        println!(
            "solver: clarabel, status {}, {} iterations, {:.3} ms",
            solver.status,
            solver.iterations,
            solver.solve_time_s * 1e3
        );
    }
    match (found.certified_decay_rate, &found.incremental_refused) {
        (Some(r), _) => println!(
            "certified decay rate: {r:.6} 1/s (incremental: common quadratic P over every mode)"
        ),
        (None, Some(why)) => println!("certified decay rate: not applicable: {why}"),
        (None, None) => {
            println!("certified decay rate: none (no common quadratic P even at rate 0)")
        }
    }
    println!(
        "spectral abscissa of A_q + BK: {}",
        crate::per_mode(&found.spectral_abscissa)
    );
    println!(
        "sampled loop at {} Hz: spectral radii of Phi_q + Gamma_q K {}",
        found.rate_hz,
        crate::fixed(&found.sampled_spectral_radius, 6)
    );
    let verdict = if found.theorem_feasible {
        "feasible"
    } else {
        "infeasible"
    };
    println!(
        "Theorem 4.1 LMIs (11)(12) with R = K S, alpha1 = {}: {verdict}",
        found.theorem_alpha
    );
    if let Some(running) = &found.running {
        loop_cli::print_loop(running);
    }
}

/// The box certificate of `k` into `found`, its line of text beside it.
fn with_box(
    mut found: ModelCertified,
    sound: Option<&SoundBox>,
    k: &DMatrix<f64>,
) -> Result<(ModelCertified, Option<String>), Failure> {
    let Some(sound) = sound else {
        return Ok((found, None));
    };
    let (fields, line) = model_box_cli::certify(sound, k)?;
    found.robust = Some(fields);
    Ok((found, Some(line)))
}

fn report(found: &ModelCertified, model: &PwaModel, box_line: Option<&str>, json: bool) {
    if json {
        print_json(found);
    } else {
        print_certified(found, model);
        if let Some(line) = box_line {
            println!("{line}");
        }
    }
}

/// Writes K with its certified rate as a gains file for the model.
fn save(
    found: &ModelCertified,
    model: &PwaModel,
    k: &DMatrix<f64>,
    path: &Path,
    json: bool,
) -> Result<(), Failure> {
    let mut file = ModelGainsFile::new(model, found.method.clone(), k);
    file.certified_decay_rate = found.certified_decay_rate;
    if found.method == GainMethod::Robust {
        file.certified_box = found.robust.as_ref().map(|b| b.bounds.clone());
    }
    file.save(path)?;
    if !json {
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// Where `certify -o` writes: a model's gains file, or, for a `[plant]`
/// config, the paper's gains format, checked against that plant.
pub enum GainsOutput {
    Model,
    PlantFile(PlantParams),
}

/// `certify -o` of a family config: the gain as the family's file, with
/// the rate on this plant (a `--gains` file keeps its box and solver).
fn save_family(
    args: &CertifyArgs,
    found: &ModelCertified,
    k: &DMatrix<f64>,
    plant: &PlantParams,
    path: &Path,
) -> Result<(), Failure> {
    let made = family_gains(found, k, plant);
    let gains = match (&args.gains, &args.preset) {
        (Some(file), _) => Gains {
            k: made.k,
            certified_decay_rate: made.certified_decay_rate,
            plant_fingerprint: made.plant_fingerprint,
            ..Gains::load(file, plant, FingerprintCheck::Override)?
        },
        (None, Some(name)) => Gains {
            method: GainMethod::Preset(name.clone()),
            ..made
        },
        (None, None) => made,
    };
    gains.save(path)?;
    Ok(())
}

/// The family's gains file of a gain assessed on the paper's model: its
/// rate the box's for a robust gain (it holds wherever the file loads),
/// else the nominal one.
fn family_gains(found: &ModelCertified, k: &DMatrix<f64>, plant: &PlantParams) -> Gains {
    let mut gains = Gains::new(
        Gain::from_iterator(k.iter().copied()),
        found.method.clone(),
        plant,
    );
    gains.certified_decay_rate = match (&found.robust, &found.method) {
        (Some(region), GainMethod::Robust) => region.robust_decay_rate,
        _ => found.certified_decay_rate,
    };
    gains
}

/// `certify --model`: the gain from --gain (m x n, row by row) or --gains.
pub fn certify(
    args: &CertifyArgs,
    found: &ModelConfig,
    output: GainsOutput,
) -> Result<(), Failure> {
    let model = &found.model;
    let sound = args
        .uncertain
        .uncertain
        .as_deref()
        .map(|text| model_box_cli::sound_box(text, found))
        .transpose()?;
    let alpha = positive("alpha", args.alpha)?;
    loop_cli::loop_rate(args.loop_args.rate, found.timing.rate_hz)?;
    let candidate = match (&args.gain, &args.gains) {
        _ if args.preset.is_some() && (args.gain.is_some() || args.gains.is_some()) => {
            return Err(Failure::usage(
                "give exactly one of --preset, --gain, --gains",
            ));
        }
        _ if args.preset.is_some() => {
            let name = args.preset.as_deref().unwrap_or_default();
            let preset = preset(found, name, args.allow_plant_mismatch)?;
            Candidate {
                k: preset.k.clone(),
                // `preset` as certify has always printed it; the origin names it.
                method: GainMethod::Preset(String::new()),
                origin: format!("preset:{name}"),
                solver: None,
                synthesis: None,
            }
        }
        (Some(values), None) => Candidate {
            k: gain_of(values, model)?,
            method: GainMethod::Given,
            origin: "--gain".into(),
            solver: None,
            synthesis: None,
        },
        (None, Some(path)) => {
            let loaded = ModelGains::load_checked(path, model, mismatch_check(args))?;
            Candidate {
                k: loaded.k,
                method: loaded.file.method,
                origin: path.display().to_string(),
                solver: None,
                synthesis: None,
            }
        }
        _ => {
            return Err(Failure::usage(
                "give exactly one of --preset, --gain, --gains",
            ));
        }
    };
    let k = candidate.k.clone();
    let certified = assess(found, candidate, alpha, Some(&args.loop_args))?;
    let (certified, box_line) = with_box(certified, sound.as_ref(), &k)?;
    report(&certified, model, box_line.as_deref(), args.common.json);
    if let Some(path) = &args.output {
        match output {
            GainsOutput::Model => save(&certified, model, &k, path, args.common.json)?,
            GainsOutput::PlantFile(plant) => save_family(args, &certified, &k, &plant, path)?,
        }
    }
    Ok(())
}

fn mismatch_check(args: &CertifyArgs) -> FingerprintCheck {
    match args.allow_plant_mismatch {
        true => FingerprintCheck::Override,
        false => FingerprintCheck::Enforce,
    }
}

/// A gain the model file publishes, or a usage error naming those it has.
/// It was published for the model at the file's values: where the config
/// sets others, only `allow_mismatch` takes it there.
pub fn preset<'a>(
    found: &'a ModelConfig,
    name: &str,
    allow_mismatch: bool,
) -> Result<&'a Preset, Failure> {
    let model = &found.model;
    let preset = model
        .presets
        .iter()
        .find(|p| p.name == name)
        .ok_or_else(|| {
            let names: Vec<&str> = model.presets.iter().map(|p| p.name.as_str()).collect();
            Failure::usage(format!(
                "--preset {name}: {} ({}) publishes no gain of that name (it publishes {})",
                model.name,
                found.model_path.display(),
                tandem::model_parameters::list(&names)
            ))
        })?;
    if !found.parameters.is_empty() && !allow_mismatch {
        let set: Vec<String> = found
            .parameters
            .iter()
            .map(|(n, v)| format!("{n} = {v}"))
            .collect();
        return Err(Failure::usage(format!(
            "--preset {name} was published for {} at its file's parameter values, and the config \
             sets {}; pass --allow-plant-mismatch to certify it there anyway",
            model.name,
            set.join(", ")
        )));
    }
    Ok(preset)
}

pub fn gain_of(values: &[f64], model: &PwaModel) -> Result<DMatrix<f64>, Failure> {
    let (m, n) = (model.n_inputs(), model.n_states());
    if values.len() != m * n || values.iter().any(|v| !v.is_finite()) {
        return Err(Failure::usage(format!(
            "--gain needs {} finite numbers for {} ({m}x{n}, inputs x states, row by row), got \
             {values:?}",
            m * n,
            model.name
        )));
    }
    Ok(DMatrix::from_row_slice(m, n, values))
}

/// `solve --model`: Theorem 4.1 or the incremental synthesis under
/// --max-gain, assessed, and its gains file.
pub fn solve(args: &SolveArgs, found: &ModelConfig, output: GainsOutput) -> Result<(), Failure> {
    let model = &found.model;
    let sound = match (&args.uncertain, args.method) {
        (Some(text), Method::Robust) => Some(model_box_cli::sound_box(text, found)?),
        (None, Method::Robust) => {
            return Err(Failure::usage(
                "--method robust needs --uncertain NAME=LO:HI,... (the box of the model's parameters)",
            ));
        }
        (Some(_), _) => {
            return Err(Failure::usage(
                "--uncertain belongs to --method robust (or to certify)",
            ));
        }
        (None, _) => None,
    };
    let (candidate, theorem_alpha) = match args.method {
        Method::Theorem => {
            if args.maximize_decay || args.max_gain.is_some() {
                return Err(Failure::usage(
                    "--maximize-decay and --max-gain belong to --method incremental",
                ));
            }
            let alpha = positive("alpha", args.alpha.unwrap_or(1e-4))?;
            (solve_theorem(model, alpha)?, alpha)
        }
        _ => (solve_incremental(model, sound.as_ref(), args)?, 1e-4),
    };
    let k = candidate.k.clone();
    let certified = assess(found, candidate, theorem_alpha, None)?;
    require_sampled_stability(&certified)?;
    let (certified, box_line) = with_box(certified, sound.as_ref(), &k)?;
    report(&certified, model, box_line.as_deref(), args.common.json);
    if let Some(path) = &args.output {
        match output {
            GainsOutput::Model => save(&certified, model, &k, path, args.common.json)?,
            GainsOutput::PlantFile(plant) => {
                let mut gains = family_gains(&certified, &k, &plant);
                gains.solver = certified.solver.as_ref().map(|run| SolverFigures {
                    solver: "clarabel".into(),
                    status: run.status.clone(),
                    iterations: run.iterations,
                    solve_time_s: run.solve_time_s,
                    alpha: certified.synthesis.as_ref().map(|s| s.alpha),
                    max_gain: certified.synthesis.as_ref().and_then(|s| s.max_gain),
                });
                if let Some(text) = &args.uncertain {
                    let region = ParamBox::parse(text).map_err(|e| {
                        Failure::usage(format!("--uncertain {e} (in the family's gains file)"))
                    })?;
                    gains.certified_box = Some(region.completed(&plant));
                }
                gains.save(path)?;
                if !args.common.json {
                    println!("wrote {}", path.display());
                }
            }
        }
    }
    Ok(())
}

fn require_sampled_stability(found: &ModelCertified) -> Result<(), Failure> {
    let radii = &found.sampled_spectral_radius;
    if radii.iter().any(|r| r.is_nan() || *r >= 1.0) {
        return Err(infeasible(format!(
            "K = {:?} is unstable in the sampled loop at {} Hz (spectral radii of Phi_q + \
             Gamma_q K: {radii:?}); lower alpha or bound the gain",
            found.k, found.rate_hz
        )));
    }
    Ok(())
}

/// Theorem 4.1's K for the model, checked, or why there is none.
pub fn theorem_gain(model: &PwaModel, alpha: f64) -> Result<DMatrix<f64>, Failure> {
    Ok(solve_theorem(model, alpha)?.k)
}

/// Says before a Theorem 4.1 solve how large it is (it grows with the
/// square of the modes), and gives the progress that says where it is.
fn theorem_progress(model: &PwaModel, what: &str) -> Progress {
    let size = pwa_theorem::Size::of(model);
    eprintln!("tandem-synth: {what}: {}", size.describe());
    Progress::to_stderr(format!("tandem-synth: {what}"))
}

fn solve_theorem(model: &PwaModel, alpha: f64) -> Result<Candidate, Failure> {
    let progress = theorem_progress(model, "solving for K");
    let outcome = pwa_theorem::synthesize(model, alpha, &progress).map_err(solver_failure)?;
    let solution = &outcome.solution;
    let passed = outcome
        .point
        .gain()
        .filter(|_| solution.solved())
        .map(|k| {
            let report = pwa_theorem::check(model, alpha, &k, &outcome.point);
            (k, report)
        })
        .filter(|(_, report)| report.passed());
    let Some((k, report)) = passed else {
        let verdict = pwa_theorem::diagnose(model, alpha, &progress).map_err(solver_failure)?;
        let what = format!("LMIs (11)(12) of {} with alpha1 = {alpha}", model.name);
        return Err(unsolved(&what, &solution.status_name(), verdict));
    };
    Ok(Candidate {
        k,
        method: GainMethod::Theorem,
        origin: "solve".into(),
        solver: Some(solver_run(solution)),
        synthesis: Some(Solved {
            alpha,
            max_gain: None,
            gain_bound_form: None,
            certificate: theorem_variables(&outcome.point, &report),
            check: solved_check(&report),
        }),
    })
}

/// S, R and each mode pair's multipliers (1-based, as in the paper),
/// with the margins of its two LMIs.
fn theorem_variables(point: &pwa_theorem::TheoremPoint, report: &CheckReport) -> SolvedVariables {
    let margin = |name: String| {
        report
            .margins
            .iter()
            .find(|m| m.name == name)
            .map(|m| m.max_eigenvalue)
    };
    let diagonal = |d: &[f64]| matrix_rows(&DMatrix::from_diagonal(&DVector::from_column_slice(d)));
    let pairs = point
        .pairs
        .iter()
        .map(|p| {
            let (i, j) = (p.i as u32 + 1, p.j as u32 + 1);
            PairVariables {
                i,
                j,
                e: diagonal(&p.e),
                f: diagonal(&p.f),
                beta: p.beta,
                xi: p.xi,
                margin_11: margin(format!("LMI (11)({i},{j})")),
                margin_12: margin(format!("LMI (12)({i},{j})")),
            }
        })
        .collect();
    SolvedVariables {
        s: matrix_rows(&point.s),
        r: matrix_rows(&point.r),
        pairs,
        margins: Vec::new(),
    }
}

fn solved_check(report: &CheckReport) -> SolvedCheck {
    SolvedCheck {
        passed: report.passed(),
        margins: report.margins.clone(),
        violations: report.violations.clone(),
    }
}

/// The incremental synthesis under |K| <= `bound` at every model of
/// `models` (one, or a box's vertices): at `alpha`, or the fastest
/// certified; `what` names them in the refusal.
fn synthesized(
    models: &[PwaModel],
    what: &str,
    gain_bound: GainBound,
    alpha: Option<f64>,
) -> Result<incremental::Synthesized, Failure> {
    let bound = gain_bound
        .max_gain
        .map_or(String::new(), |g| format!(" with |K| <= {g}"));
    let found = match alpha {
        Some(alpha) => {
            let alpha = positive("alpha", alpha)?;
            incremental::synthesize_over_at(models, gain_bound, alpha).map_err(solver_failure)?
        }
        None => incremental::maximize_decay_over(models, gain_bound).map_err(refused)?,
    };
    found.ok_or_else(|| infeasible(format!("no gain{bound} is certified on {what}")))
}

/// The incremental K under |K| <= `bound`.
pub fn incremental_gain(
    model: &PwaModel,
    bound: f64,
    alpha: Option<f64>,
) -> Result<DMatrix<f64>, Failure> {
    let bound = GainBound::through_s(bound);
    Ok(synthesized(std::slice::from_ref(model), &model.name, bound, alpha)?.k)
}

/// The incremental synthesis at the model, or with a box at its vertices
/// (the robust synthesis).
fn solve_incremental(
    model: &PwaModel,
    sound: Option<&SoundBox>,
    args: &SolveArgs,
) -> Result<Candidate, Failure> {
    // A robust gain for a model that publishes gains defaults to the size
    // of its first (the paper's K on the paper's model, rounded: 1929).
    let first_preset = model
        .presets
        .first()
        .map(|p| incremental::spectral_norm(&p.k).round());
    let max_gain = args.max_gain.or(first_preset.filter(|_| sound.is_some()));
    let bound = GainBound {
        max_gain: max_gain.map(|g| positive("max-gain", g)).transpose()?,
        form: args.gain_bound_form.into(),
    };
    // A bound without --alpha bisects the rate (robust always has one);
    // without a bound the synthesis solves at --alpha (default 1e-4).
    let maximize = args.maximize_decay || (args.alpha.is_none() && bound.max_gain.is_some());
    if maximize && bound.max_gain.is_none() {
        return Err(Failure::usage(
            "--maximize-decay needs --max-gain (without a bound the decay rate is unbounded; \
             a robust solve on a model without presets needs it too)",
        ));
    }
    let alpha = (!maximize).then(|| args.alpha.unwrap_or(1e-4));
    let (found, method) = match sound {
        Some(sound) => {
            let what = format!(
                "the {} vertices of {} on {}",
                sound.vertices.len(),
                sound.region.describe(),
                model.name
            );
            (
                synthesized(&sound.vertices, &what, bound, alpha)?,
                GainMethod::Robust,
            )
        }
        None => {
            let models = std::slice::from_ref(model);
            (
                synthesized(models, &model.name, bound, alpha)?,
                GainMethod::Incremental,
            )
        }
    };
    let vertices = sound.map_or(std::slice::from_ref(model), |sound| &sound.vertices[..]);
    let report = incremental::check_s_form(vertices, &found.k, found.alpha, &found.s);
    let certificate = SolvedVariables {
        s: matrix_rows(&found.s),
        r: matrix_rows(&(&found.k * &found.s)),
        pairs: Vec::new(),
        margins: report.margins.clone(),
    };
    Ok(Candidate {
        method,
        origin: "solve".into(),
        solver: Some(solver_run(&found.solution)),
        synthesis: Some(Solved {
            alpha: found.alpha,
            max_gain: bound.max_gain,
            gain_bound_form: Some(bound.form.name().into()),
            certificate,
            check: solved_check(&report),
        }),
        k: found.k,
    })
}

/// `tradeoff --model`: the fastest certified gain per bound.
pub fn tradeoff(args: &TradeoffArgs, found: &ModelConfig, bounds: &[f64]) -> Result<(), Failure> {
    let model = &found.model;
    let mut rows = Vec::new();
    for &bound in bounds {
        let outcome = incremental::maximize_decay_over(
            std::slice::from_ref(model),
            GainBound {
                max_gain: Some(bound),
                form: args.gain_bound_form.into(),
            },
        )
        .map_err(refused)?;
        rows.push(TradeoffRow {
            max_gain: bound,
            certified_decay_rate: outcome.as_ref().map(|o| o.alpha),
            k: outcome.as_ref().map(|o| row_major(&o.k)),
            gain_norm: outcome.as_ref().map(|o| incremental::spectral_norm(&o.k)),
        });
    }
    let names: Vec<String> = (0..model.n_inputs())
        .flat_map(|i| (0..model.n_states()).map(move |j| format!("K[{i}][{j}]")))
        .collect();
    crate::finish_tradeoff(args, &rows, &names)?;
    Ok(())
}

/// Row-major entries of a matrix.
fn row_major(k: &DMatrix<f64>) -> Vec<f64> {
    k.transpose().iter().copied().collect()
}
