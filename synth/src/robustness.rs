//! `tandem-synth robustness`: how many consecutive late answers each gain
//! tolerates, as the certified rate against N (at most N consecutive held
//! ticks), at the configured rate: for the gains the model publishes (its
//! presets: the paper's K and the comparison K on the paper's), its
//! Theorem 4.1 K and its incremental K.

use crate::curves::{self, Axis, Curve};
use crate::loop_cli::{check_held, loop_rate};
use crate::{Common, positive, solver_failure};
use nalgebra::DMatrix;
use std::path::PathBuf;
use tandem::model_config::ModelConfig;
use tandem_cli::Failure;
use tandem_synth::outcome::{HeldCurve, HeldPoint, Robustness};
use tandem_synth::sampled::LoopMaps;
use tandem_synth::{incremental, sampled};

#[derive(clap::Args)]
pub struct RobustnessArgs {
    /// Loop rate (Hz; default: the config's).
    #[arg(long)]
    rate: Option<f64>,
    /// The N of the curve: at most N consecutive held ticks.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0,1,2,5,10,20,50,100,200"
    )]
    held: Vec<usize>,
    /// |K| bound of the incremental K (default: |K| of the paper's K, so the
    /// two are compared at the same gain size; on a model, of its first
    /// preset, and one without presets needs it given).
    #[arg(long)]
    max_gain: Option<f64>,
    /// Theorem 4.1's alpha1 for the theorem K.
    #[arg(long, default_value_t = 1e-4)]
    alpha: f64,
    /// Draw the curves as a PNG here, and as an SVG beside it.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Write the table as CSV here.
    #[arg(long)]
    csv: Option<PathBuf>,
    #[command(flatten)]
    common: Common,
}

/// Each gain's curve, the gains shared among the CPUs (the solves are
/// independent and single-threaded); `gains` are the error maps of each
/// gain at the loop's period.
pub fn curves(gains: Vec<(String, LoopMaps)>, held: &[usize]) -> Result<Vec<Curve>, Failure> {
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    let chunk = gains.len().div_ceil(workers).max(1);
    let results: Vec<Result<Vec<Curve>, Failure>> = std::thread::scope(|scope| {
        let handles: Vec<_> = gains
            .chunks(chunk)
            .map(|mine| {
                scope.spawn(move || {
                    mine.iter()
                        .map(|(name, maps)| {
                            let rates = sampled::held_rates(maps, held).map_err(solver_failure)?;
                            Ok(Curve {
                                name: name.clone(),
                                k: maps.k.transpose().iter().copied().collect(),
                                rates,
                            })
                        })
                        .collect::<Result<Vec<Curve>, Failure>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a certification thread panicked"))
            .collect()
    });
    let mut all = Vec::new();
    for part in results {
        all.extend(part?);
    }
    Ok(all)
}

/// The gains of the comparison as error maps at `period`: the model's
/// presets (the paper's and the comparison K on the paper's), Theorem
/// 4.1's and the incremental one.
fn compared(
    found: &ModelConfig,
    args: &RobustnessArgs,
    period: f64,
) -> Result<Vec<(String, LoopMaps)>, Failure> {
    let model = &found.model;
    let first_preset = model
        .presets
        .first()
        .map(|p| incremental::spectral_norm(&p.k).ceil());
    let Some(bound) = args.max_gain.or(first_preset) else {
        return Err(Failure::usage(
            "robustness on a model without presets needs --max-gain G for its \
             incremental gain",
        ));
    };
    let alpha = positive("alpha", args.alpha)?;
    let bound = positive("max-gain", bound)?;
    let mut gains: Vec<(String, DMatrix<f64>)> = model
        .presets
        .iter()
        .map(|p| (p.name.clone(), p.k.clone()))
        .collect();
    gains.push((
        "theorem".into(),
        crate::model_cli::theorem_gain(model, alpha)?,
    ));
    let incremental = crate::model_cli::incremental_gain(model, bound, None)?;
    gains.push(("incremental".into(), incremental));
    Ok(gains
        .into_iter()
        .map(|(name, k)| {
            let maps = LoopMaps::of_model(model, &k, period);
            (name, maps)
        })
        .collect())
}

pub fn run(args: RobustnessArgs) -> Result<(), Failure> {
    let object = crate::model_cli::model_object(&args.common)?;
    let rate_hz = loop_rate(args.rate, object.timing.rate_hz)?;
    check_held(&args.held)?;
    if args.held.is_empty() {
        return Err(Failure::usage("--held needs at least one N"));
    }
    if let Some(path) = &args.png {
        tandem_cli::check_output("--png", path)?;
    }
    if let Some(path) = &args.csv {
        tandem_cli::check_output("--csv", path)?;
    }
    let gains = compared(&object, &args, 1.0 / rate_hz)?;
    let curves = curves(gains, &args.held)?;
    let axis = Axis {
        name: "max_held".into(),
        values: args.held.iter().map(|&n| n as f64).collect(),
        label: "N: at most N consecutive held ticks".into(),
    };
    if let Some(path) = &args.csv {
        curves::write(path, &curves::csv(&axis, &curves))?;
    }
    if let Some(path) = &args.png {
        let title = format!("Certified decay rate vs consecutive late answers, {rate_hz} Hz");
        curves::draw(path, &title, &axis, &curves).map_err(|e| Failure::runtime(e.to_string()))?;
    }
    if args.common.json {
        let gains = curves
            .iter()
            .map(|c| HeldCurve {
                name: c.name.clone(),
                k: c.k.clone(),
                rates: args
                    .held
                    .iter()
                    .zip(&c.rates)
                    .map(|(&max_held, &certified_rate)| HeldPoint {
                        max_held,
                        certified_rate,
                    })
                    .collect(),
            })
            .collect();
        crate::print_json(&Robustness { rate_hz, gains });
    } else {
        let title = format!(
            "certified decay rate (1/s) at {rate_hz} Hz with at most N consecutive held ticks"
        );
        curves::print_table(&title, &axis, &curves);
    }
    Ok(())
}
