//! `certify --uncertain NAME=LO:HI,...` on the command line: the box
//! certificate of one gain, printed and as JSON beside the nominal one.

use crate::solver_failure;
use tandem::{Gain, PlantParams};
use tandem_cli::Failure;
use tandem_synth::outcome::{BoxCertified, matrix_rows};
use tandem_synth::uncertain::{BoxVerdict, ParamBox, certify_box};

#[derive(clap::Args)]
pub struct UncertainArgs {
    /// Also certify the gain over a box of parameters, one common P at every
    /// vertex (NAME among the model's parameters, the family's m1, m2, c,
    /// c1, k, k2; e.g. k=5:20,c=1:4): it holds for every object in the box,
    /// even one that drifts.
    #[arg(long, value_name = "NAME=LO:HI,...")]
    pub uncertain: Option<String>,
}

/// The box certificate: its fields and its line of text.
pub fn certify(
    nominal: &PlantParams,
    k: &Gain,
    args: &UncertainArgs,
) -> Result<Option<(BoxCertified, String)>, Failure> {
    let Some(text) = &args.uncertain else {
        return Ok(None);
    };
    let region = ParamBox::parse(text).map_err(|e| Failure::usage(format!("--uncertain {e}")))?;
    let started = std::time::Instant::now();
    let verdict = certify_box(nominal, &region, k).map_err(solver_failure)?;
    let seconds = started.elapsed().as_secs_f64();
    let corners = region.vertices(nominal);
    let bounds = region
        .ranges
        .iter()
        .map(|r| (r.param.name().to_string(), [r.lo, r.hi]))
        .collect();
    let (rate, p, because, hurwitz) = match &verdict {
        BoxVerdict::Certified { rate, p } => (Some(*rate), Some(matrix_rows(p)), None, true),
        BoxVerdict::NotHurwitz { vertex } => {
            let at = describe(&region, &corners[*vertex]);
            let why = format!("at vertex {vertex} ({at}) A_q + BK is not Hurwitz");
            (None, None, Some(why), false)
        }
        BoxVerdict::NoCommonP => {
            let why = "no common P at every vertex, even at rate 0 (every vertex is Hurwitz)";
            (None, None, Some(why.to_string()), true)
        }
    };
    let line = match (rate, &because) {
        (Some(r), _) => format!(
            "box {text}: certified decay rate {r:.6} 1/s for every object in it ({} {}, {:.0} ms)",
            corners.len(),
            if corners.len() == 1 {
                "vertex"
            } else {
                "vertices"
            },
            seconds * 1e3
        ),
        (_, Some(why)) => format!("box {text}: not certified: {why}"),
        (None, None) => format!("box {text}: not certified"),
    };
    let fields = BoxCertified {
        bounds,
        vertices: corners.len(),
        robust_decay_rate: rate,
        robust_certificate_p: p,
        not_certified_because: because,
        every_vertex_hurwitz: hurwitz,
        box_time_s: seconds,
    };
    Ok(Some((fields, line)))
}

/// A vertex by its uncertain parameters' values.
fn describe(region: &ParamBox, params: &PlantParams) -> String {
    let values: Vec<String> = region
        .ranges
        .iter()
        .map(|r| format!("{} = {}", r.param.name(), r.param.get(params)))
        .collect();
    values.join(", ")
}
