//! Certificates over a box of object parameters (docs/model.md, "Uncertain
//! objects"). Every entry of A_q and B is multi-affine in
//! (k, c, c1, k2, 1/m1, 1/m2), so for a fixed P the incremental LMI's
//! largest eigenvalue is convex in each of them and its maximum over the
//! box is at a vertex: one P at every vertex and both modes certifies the
//! rate for every object in the box, even one that drifts during the run.
//! The box's vertices in (1/m1, 1/m2) are those in (m1, m2).

use crate::certificate::spectral_abscissae;
use crate::incremental;
use crate::sdp::SdpError;
use nalgebra::Matrix4;
use tandem::{Gain, Plant, PlantParams};

pub use tandem::param_box::{Param, ParamBox, Range};

/// What a box certificate found for a gain.
#[derive(Debug, Clone, PartialEq)]
pub enum BoxVerdict {
    /// One P certifies `rate` at every vertex and both modes.
    Certified { rate: f64, p: Matrix4<f64> },
    /// At this vertex some A_q + BK is not Hurwitz: no certificate can exist.
    NotHurwitz { vertex: usize },
    /// Every vertex is Hurwitz, but no common P exists even at rate 0.
    NoCommonP,
}

/// The box certificate of `k`: its largest rate over the box's vertices.
pub fn certify_box(
    nominal: &PlantParams,
    region: &ParamBox,
    k: &Gain,
) -> Result<BoxVerdict, SdpError> {
    let plants: Vec<Plant> = region
        .vertices(nominal)
        .into_iter()
        .map(Plant::new)
        .collect();
    let unstable = plants.iter().position(|plant| {
        spectral_abscissae(plant, k)
            .iter()
            .any(|&abscissa| abscissa >= 0.0)
    });
    if let Some(vertex) = unstable {
        return Ok(BoxVerdict::NotHurwitz { vertex });
    }
    Ok(match incremental::certified_decay_rate_over(&plants, k)? {
        Some((rate, p)) => BoxVerdict::Certified { rate, p },
        None => BoxVerdict::NoCommonP,
    })
}

/// `points` values from `lo` to `hi`, both included, evenly spaced.
pub fn grid(lo: f64, hi: f64, points: usize) -> Vec<f64> {
    match points {
        0 => Vec::new(),
        1 => vec![lo],
        n => (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect(),
    }
}

/// The certified rate of `k` at one point: the nominal parameters with
/// `param` set to `value` (None: not certified there).
pub fn rate_at(
    nominal: &PlantParams,
    param: Param,
    value: f64,
    k: &Gain,
) -> Result<Option<f64>, SdpError> {
    let mut params = *nominal;
    param.set(&mut params, value);
    Ok(incremental::certified_decay_rate(&Plant::new(params), k)?.map(|(rate, _)| rate))
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem::gains::K_PAPER;

    fn paper_rate(region: &str) -> Option<f64> {
        let region = ParamBox::parse(region).unwrap();
        match certify_box(&PlantParams::PAPER, &region, &Gain::from(K_PAPER)).unwrap() {
            BoxVerdict::Certified { rate, .. } => Some(rate),
            _ => None,
        }
    }

    #[test]
    fn a_grid_includes_both_ends_and_a_map_point_is_the_certificate_there() {
        assert_eq!(grid(5.0, 20.0, 4), [5.0, 10.0, 15.0, 20.0]);
        assert_eq!(grid(2.0, 2.0, 1), [2.0]);
        let k = Gain::from(K_PAPER);
        let at_nominal = rate_at(&PlantParams::PAPER, Param::K, 10.0, &k)
            .unwrap()
            .unwrap();
        assert_eq!(Some(at_nominal), paper_rate("k=10:10"));
        let soft = rate_at(&PlantParams::PAPER, Param::K, 5.0, &k).unwrap();
        let box_rate = paper_rate("k=5:10").unwrap();
        assert!(
            soft.is_none_or(|r| r >= box_rate),
            "a point certifies at least its box's rate"
        );
    }

    #[test]
    fn a_box_of_one_point_is_the_nominal_certificate() {
        let nominal = incremental::certified_decay_rate(
            &Plant::new(PlantParams::PAPER),
            &Gain::from(K_PAPER),
        )
        .unwrap()
        .unwrap()
        .0;
        let region = ParamBox::parse("k=10:10").unwrap();
        assert_eq!(region.vertices(&PlantParams::PAPER), [PlantParams::PAPER]);
        let point = paper_rate("k=10:10").unwrap();
        assert!(
            (point - nominal).abs() <= 1e-9 * nominal,
            "{point} vs {nominal}"
        );
    }

    #[test]
    fn the_rate_falls_as_the_box_grows() {
        let rates: Vec<f64> = ["k=9:11", "k=7:14", "k=5:20"]
            .iter()
            .map(|b| paper_rate(b).unwrap())
            .collect();
        let nominal = paper_rate("k=10:10").unwrap();
        assert!(
            nominal > rates[0] && rates[0] > rates[1] && rates[1] > rates[2],
            "{nominal} {rates:?}"
        );
    }

    #[test]
    fn a_vertex_that_is_not_hurwitz_is_named_and_no_certificate_is_sought() {
        // Positive feedback on p1 pushes m1 away: unstable at every vertex.
        let region = ParamBox::parse("k=5:20").unwrap();
        let pushing = Gain::from([1000.0, 0.0, 0.0, 0.0]);
        let verdict = certify_box(&PlantParams::PAPER, &region, &pushing).unwrap();
        assert_eq!(verdict, BoxVerdict::NotHurwitz { vertex: 0 });
    }

    #[test]
    fn the_vertex_check_rejects_a_p_that_fails_at_one_vertex() {
        let k = Gain::from(K_PAPER);
        let nominal = Plant::new(PlantParams::PAPER);
        let (rate, p) = incremental::certified_decay_rate(&nominal, &k)
            .unwrap()
            .unwrap();
        let alpha = 0.99 * rate;
        assert!(incremental::check_over(std::slice::from_ref(&nominal), &k, alpha, &p).passed());
        let region = ParamBox::parse("k=5:20").unwrap();
        let corners: Vec<Plant> = region
            .vertices(&PlantParams::PAPER)
            .into_iter()
            .map(Plant::new)
            .collect();
        let report = incremental::check_over(&corners, &k, alpha, &p);
        assert!(
            !report.passed(),
            "the nominal P does not hold at a corner of k = 5..20"
        );
        let failed: Vec<&str> = report
            .margins
            .iter()
            .filter(|m| m.max_eigenvalue >= 0.0)
            .map(|m| m.name.as_str())
            .collect();
        assert!(
            failed.iter().all(|name| name.contains("vertex")),
            "{failed:?}"
        );
    }
}
