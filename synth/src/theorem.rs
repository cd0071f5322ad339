//! Theorem 4.1 on the paper's family: [`crate::pwa_theorem`] on the plant
//! written as a model ([`PwaModel::of_plant`]), the same LMIs (11) and (12)
//! for the four mode pairs with one common S and R, and K = R S^{-1} as the
//! family's 1 x 4 gain. One implementation serves the family and any model
//! file, so the two cannot drift apart.

use crate::certificate::CheckReport;
use crate::progress::Progress;
use crate::pwa_theorem;
use crate::sdp::{SdpError, Verdict};
use nalgebra::DMatrix;
use tandem::pwa::PwaModel;
use tandem::{Gain, Plant};

pub use crate::pwa_theorem::{PairMultipliers, TheoremOutcome, TheoremPoint, VARIABLE_BOUND};

fn model(plant: &Plant) -> PwaModel {
    PwaModel::of_plant(plant)
}

fn matrix(k: &Gain) -> DMatrix<f64> {
    DMatrix::from_row_slice(1, 4, k.as_slice())
}

/// K = R S^{-1} of a point of the family's problem.
pub fn gain(point: &TheoremPoint) -> Option<Gain> {
    point
        .gain()
        .filter(|k| k.shape() == (1, 4))
        .map(|k| Gain::from_row_slice(k.as_slice()))
}

/// Theorem 4.1: S, R and the multipliers; K = [`gain`].
pub fn synthesize(plant: &Plant, alpha: f64) -> Result<TheoremOutcome, SdpError> {
    pwa_theorem::synthesize(&model(plant), alpha, &Progress::silent())
}

/// Decides, by a phase-one solve, whether the synthesis LMIs are infeasible.
pub fn diagnose(plant: &Plant, alpha: f64) -> Result<Verdict, SdpError> {
    pwa_theorem::diagnose(&model(plant), alpha, &Progress::silent())
}

/// The independent check: every matrix rebuilt with R = K S, each largest
/// eigenvalue negative.
pub fn check(plant: &Plant, alpha: f64, k: &Gain, point: &TheoremPoint) -> CheckReport {
    pwa_theorem::check(&model(plant), alpha, &matrix(k), point)
}

/// Whether LMIs (11) and (12) hold for a given K (R = K S, linear in S).
pub fn feasible_for_gain(
    plant: &Plant,
    alpha: f64,
    k: &Gain,
) -> Result<(bool, TheoremOutcome), SdpError> {
    pwa_theorem::feasible_for_gain(&model(plant), alpha, &matrix(k), &Progress::silent())
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem::PlantParams;

    #[test]
    fn the_family_s_gain_is_the_general_problem_s_on_its_model() {
        let plant = Plant::new(PlantParams::PAPER);
        let outcome = synthesize(&plant, 1e-4).unwrap();
        let k = gain(&outcome.point).unwrap();
        assert_eq!(k.as_slice(), outcome.point.gain().unwrap().as_slice());
        assert_eq!(outcome.point.pairs.len(), 4);
        assert!(check(&plant, 1e-4, &k, &outcome.point).passed());
        let (feasible, _) = feasible_for_gain(&plant, 1e-4, &k).unwrap();
        assert!(feasible);
    }
}
