//! What each `tandem-synth` command prints with `--json`, one derived type
//! per command: the commands fill them, the text printers and the JSON
//! read the same values, and a reader deserializes the type it was written
//! from, so a renamed field fails to compile, not to parse.

use crate::certificate_check::Margin;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use tandem::gain_method::GainMethod;
use tandem_cli::certificate::LoopCertificate;

/// A gain, entry by entry.
pub type GainVector = Vec<f64>;
/// A matrix, row by row.
pub type Rows = Vec<Vec<f64>>;

/// The solver's account of one solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverRun {
    pub status: String,
    pub iterations: u32,
    pub solve_time_s: f64,
}

/// One mode pair's multipliers of Theorem 4.1 with the margins of its
/// two LMIs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairVariables {
    /// The pair's modes, 1-based as in the paper.
    pub i: u32,
    pub j: u32,
    #[serde(rename = "E")]
    pub e: Rows,
    #[serde(rename = "F")]
    pub f: Rows,
    pub beta: f64,
    pub xi: f64,
    pub margin_11: Option<f64>,
    pub margin_12: Option<f64>,
}

/// `certify --uncertain`'s fields beside the nominal ones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxCertified {
    /// Each uncertain parameter's [lo, hi].
    #[serde(rename = "box")]
    pub bounds: BTreeMap<String, [f64; 2]>,
    pub vertices: usize,
    pub robust_decay_rate: Option<f64>,
    #[serde(rename = "robust_certificate_P")]
    pub robust_certificate_p: Option<Rows>,
    pub not_certified_because: Option<String>,
    pub every_vertex_hurwitz: bool,
    pub box_time_s: f64,
}

/// `tradeoff --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tradeoff {
    pub rows: Vec<TradeoffRow>,
}

/// One gain bound's best certified rate; the rate and K are None where
/// no gain within the bound is certified.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TradeoffRow {
    pub max_gain: f64,
    pub certified_decay_rate: Option<f64>,
    #[serde(rename = "K")]
    pub k: Option<GainVector>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain_norm: Option<f64>,
}

/// `robustness --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Robustness {
    pub rate_hz: f64,
    pub gains: Vec<HeldCurve>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldCurve {
    pub name: String,
    #[serde(rename = "K")]
    pub k: GainVector,
    pub rates: Vec<HeldPoint>,
}

/// The certified rate with at most `max_held` consecutive held ticks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldPoint {
    pub max_held: usize,
    pub certified_rate: Option<f64>,
}

/// `map --json`: each gain's certified rate over one object parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Map {
    /// The parameter's name; each point names its value by it.
    pub over: String,
    pub gains: Vec<MapCurve>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapCurve {
    pub name: String,
    #[serde(rename = "K")]
    pub k: GainVector,
    /// `{"<parameter>": value, "rate": rate}` each: the parameter's value
    /// under its own name, as `over` says.
    pub points: Vec<BTreeMap<String, Option<f64>>>,
}

/// `solve --json` and `certify --json`: a gain for a model (the
/// built-in paper's or a file's) with every certificate of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelCertified {
    pub model: String,
    pub model_fingerprint: String,
    /// `theorem`, `incremental`, `robust`, `given`, `preset:NAME`, or a
    /// gains file's method.
    pub method: GainMethod,
    /// `--gain`, a gains file's path, or `solve`.
    pub origin: String,
    /// K, inputs x states, row by row.
    #[serde(rename = "K")]
    pub k: Rows,
    /// The spectral norm of K.
    pub gain_norm: f64,
    /// The incremental certificate's rate; None where no P exists or the
    /// certificate does not apply (`incremental_refused` says why).
    pub certified_decay_rate: Option<f64>,
    pub incremental_refused: Option<String>,
    #[serde(rename = "certificate_P")]
    pub certificate_p: Option<Rows>,
    /// Per mode, the largest real part of the eigenvalues of A_q + BK.
    pub spectral_abscissa: Vec<f64>,
    /// Per mode, the spectral radius of Phi_q + Gam_q K at `rate_hz`.
    pub sampled_spectral_radius: Vec<f64>,
    pub rate_hz: f64,
    pub theorem_alpha: f64,
    /// Whether LMIs (11) and (12) hold with R = K S.
    pub theorem_feasible: bool,
    /// The synthesis's solver run, for `solve`.
    pub solver: Option<SolverRun>,
    #[serde(flatten)]
    pub running: Option<LoopCertificate>,
    /// `--uncertain`'s box certificate (for `solve --method robust`, the
    /// box it was made for).
    #[serde(flatten)]
    pub robust: Option<BoxCertified>,
    /// `solve`'s own account: the rate it solved at, its bound, its
    /// decision variables and their independent check.
    #[serde(flatten)]
    pub synthesis: Option<Solved>,
}

/// What `solve` found beside the gain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Solved {
    /// The decay rate the LMIs were solved at (Theorem 4.1: alpha1; the
    /// incremental synthesis: the certified rate it reached).
    pub alpha: f64,
    pub max_gain: Option<f64>,
    pub gain_bound_form: Option<String>,
    pub certificate: SolvedVariables,
    pub check: SolvedCheck,
}

/// The solver's S and R = K S, with Theorem 4.1's multipliers per mode
/// pair or the incremental LMIs' margins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolvedVariables {
    #[serde(rename = "S")]
    pub s: Rows,
    #[serde(rename = "R")]
    pub r: Rows,
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub pairs: Vec<PairVariables>,
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub margins: Vec<Margin>,
}

/// The independent check of the solver's point by nalgebra.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolvedCheck {
    pub passed: bool,
    pub margins: Vec<Margin>,
    pub violations: Vec<String>,
}

/// A matrix of any size, row by row.
pub fn matrix_rows<R, C, S>(m: &nalgebra::Matrix<f64, R, C, S>) -> Rows
where
    R: nalgebra::Dim,
    C: nalgebra::Dim,
    S: nalgebra::RawStorage<f64, R, C>,
{
    m.row_iter()
        .map(|row| row.iter().copied().collect())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_matrix_is_written_row_by_row() {
        let m = nalgebra::Matrix2x3::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
        assert_eq!(
            matrix_rows(&m),
            vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]
        );
    }

    #[test]
    fn certify_without_the_loop_a_box_or_a_solve_prints_only_the_nominal_fields() {
        let certified = ModelCertified {
            model: "paper".into(),
            model_fingerprint: "sha256:0".into(),
            method: GainMethod::Given,
            origin: "--gain".into(),
            k: vec![vec![1.0; 4]],
            gain_norm: 2.0,
            certified_decay_rate: None,
            incremental_refused: None,
            certificate_p: None,
            spectral_abscissa: vec![-1.0, -2.0],
            sampled_spectral_radius: vec![0.5, 0.6],
            rate_hz: 1000.0,
            theorem_alpha: 1e-4,
            theorem_feasible: false,
            solver: None,
            running: None,
            robust: None,
            synthesis: None,
        };
        let json = serde_json::to_value(&certified).unwrap();
        let keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        assert_eq!(keys.first(), Some(&"model"));
        for absent in ["loop_rate_hz", "box", "alpha", "certificate"] {
            assert!(!keys.contains(&absent), "{absent}: {keys:?}");
        }
        let back: ModelCertified = serde_json::from_value(json).unwrap();
        assert_eq!(back, certified);
    }
}
