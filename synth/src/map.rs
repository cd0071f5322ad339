//! `tandem-synth map`: the certified rate of one or more gains at each of
//! N values of one object parameter, the others nominal. Exact at each
//! point (P may differ between points), not between them: unlike a box
//! certificate it says nothing of an object whose parameters drift.

use crate::curves::{self, Axis, Curve};
use crate::{Common, solver_failure};
use nalgebra::DMatrix;
use std::collections::BTreeMap;
use std::path::PathBuf;
use tandem::model_box::ModelBox;
use tandem::model_config::ModelConfig;
use tandem::pwa_gains::ModelGains;
use tandem_cli::{Exit, Failure};
use tandem_synth::incremental::{self, Refusal};
use tandem_synth::outcome::{Map, MapCurve};

/// Most points a map takes: each is a bisection of about 20 SDPs.
const MAX_POINTS: usize = 1000;

#[derive(clap::Args)]
pub struct MapArgs {
    /// A published gain (paper or comparison, or a model's preset); repeat
    /// for more columns.
    #[arg(long)]
    preset: Vec<String>,
    /// A gain as k1,k2,k3,k4; repeat for more columns.
    #[arg(long, allow_hyphen_values = true)]
    gain: Vec<String>,
    /// A gains file; repeat for more columns.
    #[arg(long)]
    gains: Vec<PathBuf>,
    /// Accept gains files made for other plant parameters.
    #[arg(long)]
    allow_plant_mismatch: bool,
    /// The parameter and its range (NAME among the model's parameters, the
    /// family's m1, m2, c, c1, k, k2).
    #[arg(long, value_name = "NAME=LO:HI")]
    over: String,
    /// How many values, both ends included.
    #[arg(long, default_value_t = 21)]
    points: usize,
    /// Write the table as CSV here.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Draw the curves as a PNG here, and as an SVG beside it.
    #[arg(long)]
    png: Option<PathBuf>,
    #[command(flatten)]
    common: Common,
}

/// `points` values from `lo` to `hi`, both included, evenly spaced.
fn grid(lo: f64, hi: f64, points: usize) -> Vec<f64> {
    match points {
        0 => Vec::new(),
        1 => vec![lo],
        n => (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect(),
    }
}

fn one_parameter(args: &MapArgs) -> Failure {
    Failure::usage(format!("--over {}: one parameter, NAME=LO:HI", args.over))
}

/// `--points` values of `name` from `lo` to `hi`, the count checked.
fn axis_of(args: &MapArgs, name: &str, lo: f64, hi: f64) -> Result<Axis, Failure> {
    let least = if lo == hi { 1 } else { 2 };
    if !(least..=MAX_POINTS).contains(&args.points) {
        return Err(Failure::usage(format!(
            "--points must be within {least}..={MAX_POINTS} for {}, got {}",
            args.over, args.points
        )));
    }
    Ok(Axis {
        name: name.to_string(),
        values: grid(lo, hi, args.points),
        label: format!("{name} (the other parameters nominal)"),
    })
}

/// A model's gains to map: its presets, gains files and --gain (m x n,
/// row by row), each with its column name.
fn model_gains(
    args: &MapArgs,
    found: &ModelConfig,
) -> Result<Vec<(String, DMatrix<f64>)>, Failure> {
    let mut out = Vec::new();
    for name in &args.preset {
        out.push((
            name.clone(),
            crate::model_cli::preset(found, name, args.allow_plant_mismatch)?
                .k
                .clone(),
        ));
    }
    for path in &args.gains {
        let loaded = ModelGains::load(path, &found.model)?;
        out.push((stem(path), loaded.k));
    }
    for (i, text) in args.gain.iter().enumerate() {
        let values = numbers(text)
            .map_err(|_| Failure::usage(format!("--gain {text}: expected numbers, row by row")))?;
        out.push((
            format!("K{}", i + 1),
            crate::model_cli::gain_of(&values, &found.model)?,
        ));
    }
    if out.is_empty() {
        return Err(Failure::usage(
            "give at least one --preset, --gain or --gains",
        ));
    }
    Ok(out)
}

/// `--gain`'s comma-separated numbers.
fn numbers(text: &str) -> Result<Vec<f64>, std::num::ParseFloatError> {
    text.split(',').map(|v| v.trim().parse::<f64>()).collect()
}

fn stem(path: &std::path::Path) -> String {
    path.file_stem()
        .map_or("gains".into(), |s| s.to_string_lossy().into_owned())
}

/// Each gain's certified rate at each point of the axis on a model.
fn model_curves(args: &MapArgs, found: &ModelConfig) -> Result<(Axis, Vec<Curve>), Failure> {
    let model = &found.model;
    let region =
        ModelBox::parse(&args.over, model).map_err(|e| Failure::usage(format!("--over {e}")))?;
    let [interval] = &region.intervals[..] else {
        return Err(one_parameter(args));
    };
    let axis = axis_of(args, &interval.name, interval.lo, interval.hi)?;
    let points = axis
        .values
        .iter()
        .map(|&v| model.at(&[(interval.name.clone(), v)]))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| Failure::usage(format!("--over {}: {e}", args.over)))?;
    let mut curves = Vec::new();
    for (name, k) in model_gains(args, found)? {
        let rates = points
            .iter()
            .map(|point| match incremental::certified_decay_rate(point, &k) {
                Ok(found) => Ok(found.map(|(rate, _)| rate)),
                Err(Refusal::Solver(e)) => Err(solver_failure(e)),
                Err(e) => Err(Failure::new(Exit::NoCertificate, e.to_string())),
            })
            .collect::<Result<Vec<_>, _>>()?;
        let k = k.transpose().iter().copied().collect();
        curves.push(Curve { name, k, rates });
    }
    Ok((axis, curves))
}

pub fn run(args: MapArgs) -> Result<(), Failure> {
    for (flag, path) in [("--csv", &args.csv), ("--png", &args.png)] {
        if let Some(path) = path {
            tandem_cli::check_output(flag, path)?;
        }
    }
    let (axis, curves) = model_curves(&args, &crate::model_cli::model_object(&args.common)?)?;
    if let Some(path) = &args.csv {
        curves::write(path, &curves::csv(&axis, &curves))?;
    }
    let title = format!("Certified decay rate over {}, point by point", axis.name);
    if let Some(path) = &args.png {
        curves::draw(path, &title, &axis, &curves).map_err(|e| Failure::runtime(e.to_string()))?;
    }
    if args.common.json {
        crate::print_json(&map_outcome(&axis, &curves));
    } else {
        curves::print_table(
            &format!("{title} (1/s; none: not certified there)"),
            &axis,
            &curves,
        );
    }
    Ok(())
}

fn map_outcome(axis: &Axis, curves: &[Curve]) -> Map {
    let gains = curves
        .iter()
        .map(|c| MapCurve {
            name: c.name.clone(),
            k: c.k.clone(),
            points: axis
                .values
                .iter()
                .zip(&c.rates)
                .map(|(&x, &rate)| {
                    BTreeMap::from([(axis.name.clone(), Some(x)), ("rate".into(), rate)])
                })
                .collect(),
        })
        .collect();
    Map {
        over: axis.name.clone(),
        gains,
    }
}
