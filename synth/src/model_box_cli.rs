//! `--uncertain NAME=LO:HI,...` and `--method robust` on a model file
//! (docs/synthesis.md, "A box on any model"): the box over the model's
//! named parameters, refused where its corners would not speak for its
//! inside, then one P (certify) or one S (solve) at every corner.

use crate::solver_failure;
use nalgebra::DMatrix;
use std::collections::BTreeMap;
use tandem::model_box::ModelBox;
use tandem::model_config::ModelConfig;
use tandem::pwa::PwaModel;
use tandem_cli::{Exit, Failure};
use tandem_synth::incremental::{self, Refusal};
use tandem_synth::outcome::{BoxCertified, matrix_rows};

/// A box a certificate can stand on: its corners as models.
pub struct SoundBox {
    pub region: ModelBox,
    pub vertices: Vec<PwaModel>,
    /// Box parameters that enter only b_q or the cells.
    pub affine_only: Vec<String>,
}

/// Reads `--uncertain` against the model and refuses, exit 2 naming the
/// entry, a box its corners would not bound.
pub fn sound_box(text: &str, found: &ModelConfig) -> Result<SoundBox, Failure> {
    let model = &found.model;
    let file = found.model_path.display();
    let region =
        ModelBox::parse(text, model).map_err(|e| Failure::usage(format!("--uncertain {e}")))?;
    let soundness = region
        .soundness(model)
        .map_err(|e| Failure::usage(format!("--uncertain {text} on {file}: {e}")))?;
    let vertices = region
        .vertices(model)
        .map_err(|e| Failure::usage(format!("--uncertain {text}: a corner of {file}: {e}")))?;
    Ok(SoundBox {
        region,
        vertices,
        affine_only: soundness.affine_only,
    })
}

/// The box's intervals as a gains file and the JSON store them.
pub fn bounds(region: &ModelBox) -> BTreeMap<String, [f64; 2]> {
    region
        .intervals
        .iter()
        .map(|i| (i.name.clone(), [i.lo, i.hi]))
        .collect()
}

/// The box certificate of `k`: one P at every corner, or why none.
pub fn certify(sound: &SoundBox, k: &DMatrix<f64>) -> Result<(BoxCertified, String), Failure> {
    let started = std::time::Instant::now();
    let corners = sound.region.corners();
    let unstable = sound.vertices.iter().position(|vertex| {
        incremental::spectral_abscissae(vertex, k)
            .iter()
            .any(|&abscissa| abscissa >= 0.0)
    });
    let found = match unstable {
        Some(_) => None,
        None => match incremental::certified_decay_rate_over(&sound.vertices, k) {
            Ok(found) => Some(found),
            Err(Refusal::Solver(e)) => return Err(solver_failure(e)),
            Err(e) => return Err(Failure::new(Exit::NoCertificate, e.to_string())),
        },
    };
    let seconds = started.elapsed().as_secs_f64();
    let (rate, p, because) = match (&found, unstable) {
        (Some(Some((rate, p))), _) => (Some(*rate), Some(matrix_rows(p)), None),
        (_, Some(v)) => {
            let at = describe(&corners[v]);
            (
                None,
                None,
                Some(format!("at vertex {v} ({at}) A_q + BK is not Hurwitz")),
            )
        }
        _ => {
            let why = "no common P at every vertex, even at rate 0 (every vertex is Hurwitz)";
            (None, None, Some(why.to_string()))
        }
    };
    let text = sound.region.describe();
    let plural = if corners.len() == 1 {
        "vertex"
    } else {
        "vertices"
    };
    let mut line = match (rate, &because) {
        (Some(r), _) => format!(
            "box {text}: certified decay rate {r:.6} 1/s for every model in it ({} {plural}, {:.0} ms)",
            corners.len(),
            seconds * 1e3
        ),
        (_, why) => format!(
            "box {text}: not certified: {}",
            why.as_deref().unwrap_or("")
        ),
    };
    if !sound.affine_only.is_empty() {
        line.push_str(&format!(
            "\n  {} enter only b_q or the cells: the field's continuity the certificate needs \
             was checked at each vertex",
            sound.affine_only.join(", ")
        ));
    }
    let fields = BoxCertified {
        bounds: bounds(&sound.region),
        vertices: corners.len(),
        robust_decay_rate: rate,
        robust_certificate_p: p,
        not_certified_because: because,
        every_vertex_hurwitz: unstable.is_none(),
        box_time_s: seconds,
    };
    Ok((fields, line))
}

fn describe(corner: &[(String, f64)]) -> String {
    let values: Vec<String> = corner.iter().map(|(n, v)| format!("{n} = {v}")).collect();
    values.join(", ")
}

#[derive(clap::Args)]
pub struct UncertainArgs {
    /// Also certify the gain over a box of parameters, one common P at every
    /// vertex (NAME among the model's parameters; e.g. k=5:20,c=1:4 on the
    /// paper's): it holds for every object in the box, even one that
    /// drifts.
    #[arg(long, value_name = "NAME=LO:HI,...")]
    pub uncertain: Option<String>,
}
