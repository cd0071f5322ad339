//! `tandem-synth pwa --model FILE`: the incremental certificate of a gain,
//! or the gain certified fastest under a bound, for any piecewise-affine
//! model file (docs/model.md, "Any PWA pair").

use crate::{positive, print_json, solver_failure};
use nalgebra::DMatrix;
use std::path::PathBuf;
use tandem::pwa::PwaModel;
use tandem_cli::{Exit, Failure};
use tandem_synth::outcome::{PwaCertified, matrix_rows};
use tandem_synth::pwa::{self, Refusal};

#[derive(clap::Args)]
pub struct PwaArgs {
    /// The model file (TOML; models/chua.toml, models/paper.toml).
    #[arg(long)]
    model: PathBuf,
    /// Certify this K, row by row (inputs x states entries).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        conflicts_with = "max_gain"
    )]
    gain: Option<Vec<f64>>,
    /// Synthesize the K certified fastest with |K| <= G (spectral norm).
    #[arg(long)]
    max_gain: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

fn refused(e: Refusal) -> Failure {
    match e {
        Refusal::Solver(e) => solver_failure(e),
        Refusal::GainShape { .. } => Failure::usage(format!("--gain: {e}")),
        Refusal::Discontinuous { .. } => Failure::new(Exit::NoCertificate, e.to_string()),
    }
}

pub fn run(args: PwaArgs) -> Result<(), Failure> {
    let model = PwaModel::load(&args.model).map_err(Failure::usage)?;
    let (m, n) = (model.n_inputs(), model.n_states());
    let (method, k) = match (&args.gain, args.max_gain) {
        (Some(values), None) => {
            if values.len() != m * n || values.iter().any(|v| !v.is_finite()) {
                return Err(Failure::usage(format!(
                    "--gain needs {} finite numbers ({m}x{n}, row by row), got {values:?}",
                    m * n
                )));
            }
            ("given", DMatrix::from_row_slice(m, n, values))
        }
        (None, Some(bound)) => {
            let bound = positive("max-gain", bound)?;
            let found = pwa::maximize_decay(&model, bound).map_err(refused)?;
            let found = found.ok_or_else(|| {
                Failure::new(
                    Exit::NoCertificate,
                    format!("infeasible: no certified gain with |K| <= {bound}"),
                )
            })?;
            ("incremental", found.k)
        }
        _ => return Err(Failure::usage("give exactly one of --gain, --max-gain")),
    };
    let rate = pwa::certified_decay_rate(&model, &k).map_err(refused)?;
    let certified = PwaCertified {
        model: model.name.clone(),
        method: method.into(),
        k: matrix_rows(&k),
        gain_norm: k.norm(),
        certified_decay_rate: rate.as_ref().map(|(r, _)| *r),
        certificate_p: rate.as_ref().map(|(_, p)| matrix_rows(p)),
    };
    if args.json {
        print_json(&certified);
    } else {
        println!(
            "model {} ({n} states, {m} inputs, {} modes)",
            model.name,
            model.modes.len()
        );
        println!(
            "K = {:?} ({method}), |K| = {:.4}",
            certified.k, certified.gain_norm
        );
        match certified.certified_decay_rate {
            Some(r) => {
                println!("certified decay rate: {r:.6} 1/s (common quadratic P over every mode)")
            }
            None => println!("certified decay rate: none (no common quadratic P even at rate 0)"),
        }
    }
    Ok(())
}
