//! `tandem-synth map`: the certified rate of one or more gains at each of
//! N values of one object parameter, the others nominal. Exact at each
//! point (P may differ between points), not between them: unlike a box
//! certificate it says nothing of an object whose parameters drift.

use crate::curves::{self, Axis, Curve};
use crate::{Common, solver_failure};
use std::collections::BTreeMap;
use std::path::PathBuf;
use tandem::gains::{GainSource, resolve};
use tandem::{FingerprintCheck, Gain, PlantParams};
use tandem_cli::Failure;
use tandem_synth::outcome::{Map, MapCurve, entries};
use tandem_synth::uncertain::{ParamBox, grid, rate_at};

/// Most points a map takes: each is a bisection of about 20 SDPs.
const MAX_POINTS: usize = 1000;

#[derive(clap::Args)]
pub struct MapArgs {
    /// A published gain (paper or comparison); repeat for more columns.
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
    /// The parameter and its range (NAME among m1, m2, c, c1, k, k2).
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

/// The gains to map, each with its column name.
fn gains(args: &MapArgs, plant: &PlantParams) -> Result<Vec<(String, Gain)>, Failure> {
    let check = if args.allow_plant_mismatch {
        FingerprintCheck::Override
    } else {
        FingerprintCheck::Enforce
    };
    let mut out = Vec::new();
    for name in &args.preset {
        let gains = resolve(&GainSource::Preset(name.clone()), plant, check)?;
        out.push((name.clone(), gains.k));
    }
    for path in &args.gains {
        let gains = resolve(&GainSource::File(path.clone()), plant, check)?;
        let stem = path
            .file_stem()
            .map_or("gains".into(), |s| s.to_string_lossy().into_owned());
        out.push((stem, gains.k));
    }
    for (i, text) in args.gain.iter().enumerate() {
        let values: Vec<f64> = text
            .split(',')
            .map(|v| v.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| Failure::usage(format!("--gain {text}: expected k1,k2,k3,k4")))?;
        let k: [f64; 4] = values
            .try_into()
            .ok()
            .filter(|k: &[f64; 4]| k.iter().all(|v| v.is_finite()))
            .ok_or_else(|| Failure::usage(format!("--gain {text}: expected 4 finite numbers")))?;
        out.push((format!("K{}", i + 1), Gain::from(k)));
    }
    if out.is_empty() {
        return Err(Failure::usage(
            "give at least one --preset, --gain or --gains",
        ));
    }
    Ok(out)
}

/// The parameter's axis from `--over` and `--points`.
fn axis(args: &MapArgs) -> Result<(tandem_synth::uncertain::Param, Axis), Failure> {
    let region = ParamBox::parse(&args.over).map_err(|e| Failure::usage(format!("--over {e}")))?;
    let [range] = region.ranges[..] else {
        return Err(Failure::usage(format!(
            "--over {}: one parameter, NAME=LO:HI",
            args.over
        )));
    };
    let least = if range.lo == range.hi { 1 } else { 2 };
    if !(least..=MAX_POINTS).contains(&args.points) {
        return Err(Failure::usage(format!(
            "--points must be within {least}..={MAX_POINTS} for {}, got {}",
            args.over, args.points
        )));
    }
    let name = range.param.name().to_string();
    let values = grid(range.lo, range.hi, args.points);
    let label = format!("{name} (the other parameters nominal)");
    Ok((
        range.param,
        Axis {
            name,
            values,
            label,
        },
    ))
}

pub fn run(args: MapArgs) -> Result<(), Failure> {
    let config = crate::model_cli::family_only(&args.common, "map")?;
    let (param, axis) = axis(&args)?;
    for (flag, path) in [("--csv", &args.csv), ("--png", &args.png)] {
        if let Some(path) = path {
            tandem_cli::check_output(flag, path)?;
        }
    }
    let mut curves = Vec::new();
    for (name, k) in gains(&args, &config.plant)? {
        let rates = axis
            .values
            .iter()
            .map(|&v| rate_at(&config.plant, param, v, &k).map_err(solver_failure))
            .collect::<Result<Vec<_>, _>>()?;
        let k = entries(&k);
        curves.push(Curve { name, k, rates });
    }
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
