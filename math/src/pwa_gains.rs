//! Gains files for a model file: K (inputs x states, row by row), how it
//! was made, its certified rate, and the model it was made for by name and
//! fingerprint ([`PwaModel::fingerprint`]), so a gain never loads on
//! another model. The paper's family keeps its own files (`gains`), which
//! carry the plant's fingerprint instead.

use crate::gain_method::GainMethod;
use crate::gains::{Coverage, FingerprintCheck, GainsError, SolverFigures};
use crate::paper_plant::PlantParams;
use crate::param_box::ParamBox;
use crate::pwa::PwaModel;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A model's gains file, as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelGainsFile {
    /// The name of the model K was made for.
    pub model: String,
    /// [`PwaModel::fingerprint`] of that model.
    pub model_fingerprint: String,
    /// How K was made: `theorem`, `incremental`, `robust`, `given`, `preset:NAME`.
    pub method: GainMethod,
    /// K, one row per input, one column per state.
    #[serde(rename = "K")]
    pub k: Vec<Vec<f64>>,
    /// The incremental certificate's decay rate of the error (1/s), where
    /// one exists.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub certified_decay_rate: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverFigures>,
    /// The model's parameters at the values K was made at (none for a
    /// model without parameters).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub parameters: BTreeMap<String, f64>,
    /// The box K is certified on (`solve --method robust`): K loads on
    /// the model at any parameter values inside it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certified_box: Option<BTreeMap<String, [f64; 2]>>,
}

/// A checked gain for one model, with where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelGains {
    pub k: DMatrix<f64>,
    pub file: ModelGainsFile,
    pub origin: PathBuf,
}

impl ModelGainsFile {
    /// A file for `k` made for `model`.
    pub fn new(model: &PwaModel, method: GainMethod, k: &DMatrix<f64>) -> Self {
        Self {
            model: model.name.clone(),
            model_fingerprint: model.fingerprint(),
            method,
            k: k.row_iter()
                .map(|row| row.iter().copied().collect())
                .collect(),
            certified_decay_rate: None,
            solver: None,
            parameters: model
                .parameters
                .iter()
                .map(|p| (p.name.clone(), p.value))
                .collect(),
            certified_box: None,
        }
    }

    /// What its certificate covers, for people (the slave's log, a
    /// recording's `certificate` entry).
    pub fn certificate(&self) -> String {
        match self.certified_decay_rate {
            Some(rate) => format!(
                "certified: model {} ({}), decay rate {rate:.4} 1/s",
                self.model, self.method
            ),
            None => format!("model {} ({}), no certified rate", self.model, self.method),
        }
    }

    pub fn save(&self, path: &Path) -> Result<(), GainsError> {
        let text = toml::to_string(self).expect("a gains file always serializes");
        std::fs::write(path, text).map_err(|source| GainsError::Write {
            path: path.to_path_buf(),
            source,
        })
    }
}

impl ModelGains {
    /// Reads a gains file and checks it was made for `model`.
    pub fn load(path: &Path, model: &PwaModel) -> Result<Self, GainsError> {
        Self::load_checked(path, model, FingerprintCheck::Enforce)
    }

    /// [`Self::load`], or with `Override` on a model other than the one it
    /// was made for (its shape still checked).
    pub fn load_checked(
        path: &Path,
        model: &PwaModel,
        check: FingerprintCheck,
    ) -> Result<Self, GainsError> {
        let text = crate::input::read_text(path).map_err(|source| GainsError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_checked(&text, path, model, check)
    }

    /// Parses a model's gains TOML; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path, model: &PwaModel) -> Result<Self, GainsError> {
        Self::parse_checked(text, origin, model, FingerprintCheck::Enforce)
    }

    fn parse_checked(
        text: &str,
        origin: &Path,
        model: &PwaModel,
        check: FingerprintCheck,
    ) -> Result<Self, GainsError> {
        if is_the_family_s(text) {
            return Self::of_family_file(text, origin, model, check);
        }
        let file: ModelGainsFile = toml::from_str(text).map_err(|e| GainsError::Parse {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        let invalid = |field, reason: String| GainsError::Invalid {
            path: origin.to_path_buf(),
            field,
            reason,
        };
        if !model.answers_to(&file.model_fingerprint) && check == FingerprintCheck::Enforce {
            in_its_box(&file, origin, model)?;
        }
        let (m, n) = (model.n_inputs(), model.n_states());
        let shape_ok = file.k.len() == m && file.k.iter().all(|row| row.len() == n);
        if !shape_ok {
            let rows: Vec<usize> = file.k.iter().map(Vec::len).collect();
            let reason = format!("must be {m}x{n} (inputs x states), got rows of {rows:?}");
            return Err(invalid("K", reason));
        }
        if let Some(v) = file.k.iter().flatten().find(|v| !v.is_finite()) {
            return Err(invalid("K", format!("every entry must be finite, got {v}")));
        }
        if let Some(rate) = file.certified_decay_rate.filter(|r| !r.is_finite()) {
            let reason = format!("must be finite, got {rate}");
            return Err(invalid("certified_decay_rate", reason));
        }
        let k = DMatrix::from_fn(m, n, |i, j| file.k[i][j]);
        Ok(Self {
            k,
            file,
            origin: origin.to_path_buf(),
        })
    }
}

/// Whether a gains file is in the family's format (`./run.sh`'s
/// `theorem.toml`, `paper.toml`, `robust.toml` before models had named
/// parameters): K as one row, bound to the plant's fingerprint.
fn is_the_family_s(text: &str) -> bool {
    text.parse::<toml::Table>()
        .is_ok_and(|table| table.contains_key("plant_fingerprint"))
}

impl ModelGains {
    /// A family gains file on a model that declares the family's seven
    /// parameters (models/paper.toml): loaded with the same meaning, on the
    /// plant it was made for or in its certified box.
    fn of_family_file(
        text: &str,
        origin: &Path,
        model: &PwaModel,
        check: FingerprintCheck,
    ) -> Result<Self, GainsError> {
        let mismatch = |why: String| GainsError::ModelMismatch {
            path: origin.to_path_buf(),
            made_for: format!("the paper's family of objects ({why})"),
            in_use: format!("{} ({})", model.name, model.fingerprint()),
        };
        let plant = family_plant(model).ok_or_else(|| {
            mismatch(format!(
                "{} does not declare m1, m2, c, c1, k, k2 and d2",
                model.name
            ))
        })?;
        let family = crate::gains::Gains::parse(text, origin, &plant, FingerprintCheck::Override)?;
        match family.coverage(&plant) {
            _ if check == FingerprintCheck::Override => {}
            Coverage::Outside(why) if family.certified_box.is_some() => {
                return Err(GainsError::OutsideBox {
                    path: origin.to_path_buf(),
                    region: family
                        .certified_box
                        .as_ref()
                        .map(ParamBox::describe)
                        .unwrap_or_default(),
                    why,
                });
            }
            Coverage::Outside(why) => return Err(mismatch(why)),
            Coverage::Nominal | Coverage::InBox => {}
        }
        if model.n_inputs() != 1 || model.n_states() != family.k.len() {
            return Err(mismatch(format!("K has {} entries", family.k.len())));
        }
        let k = DMatrix::from_row_slice(1, family.k.len(), family.k.as_slice());
        let mut file = ModelGainsFile::new(model, family.method.clone(), &k);
        file.certified_decay_rate = family.certified_decay_rate;
        file.solver = family.solver;
        file.certified_box = family.certified_box.as_ref().map(|region| {
            let bounds = region
                .ranges
                .iter()
                .map(|r| (r.param.name().to_string(), [r.lo, r.hi]));
            bounds.collect()
        });
        Ok(Self {
            k,
            file,
            origin: origin.to_path_buf(),
        })
    }
}

/// The family's plant at a model's values, if it declares all seven.
fn family_plant(model: &PwaModel) -> Option<PlantParams> {
    let value = |name: &str| crate::model_parameters::value_of(&model.parameters, name);
    Some(PlantParams {
        m1: value("m1")?,
        m2: value("m2")?,
        c: value("c")?,
        c1: value("c1")?,
        k: value("k")?,
        k2: value("k2")?,
        d2: value("d2")?,
    })
}

/// Whether a gain certified on a box was made for this model at other
/// parameter values (the model at the file's values has its fingerprint)
/// and the model's values now lie in the box.
fn in_its_box(file: &ModelGainsFile, origin: &Path, model: &PwaModel) -> Result<(), GainsError> {
    let mismatch = || GainsError::ModelMismatch {
        path: origin.to_path_buf(),
        made_for: format!("{} ({})", file.model, file.model_fingerprint),
        in_use: format!("{} ({})", model.name, model.fingerprint()),
    };
    let Some(region) = &file.certified_box else {
        return Err(mismatch());
    };
    let made_at: Vec<(String, f64)> = file.parameters.clone().into_iter().collect();
    let same_model = model
        .at(&made_at)
        .is_ok_and(|at| at.fingerprint() == file.model_fingerprint);
    if !same_model {
        return Err(mismatch());
    }
    let describe = || {
        let entries: Vec<String> = region
            .iter()
            .map(|(name, [lo, hi])| format!("{name}={lo}:{hi}"))
            .collect();
        entries.join(",")
    };
    // Outside the box a parameter keeps the value K was made at.
    let fixed = file
        .parameters
        .iter()
        .filter(|(name, _)| !region.contains_key(*name))
        .map(|(name, v)| (name, [*v, *v]));
    for (name, [lo, hi]) in region.iter().map(|(n, r)| (n, *r)).chain(fixed) {
        let value = crate::model_parameters::value_of(&model.parameters, name);
        if let Some(value) = value.filter(|v| *v < lo || *v > hi) {
            return Err(GainsError::OutsideBox {
                path: origin.to_path_buf(),
                region: describe(),
                why: format!("{name} = {value} is outside {lo}..{hi}"),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(text: &str) -> PwaModel {
        PwaModel::parse(text).unwrap()
    }

    #[test]
    fn a_gain_loads_on_its_model_and_on_no_other() {
        let chua = model(include_str!("../../models/chua.toml"));
        let paper = model(include_str!("../../models/paper.toml"));
        let k = DMatrix::from_row_slice(1, 3, &[-10.0, 0.0, 0.0]);
        let mut file = ModelGainsFile::new(&chua, GainMethod::Given, &k);
        file.certified_decay_rate = Some(0.5);
        let text = toml::to_string(&file).unwrap();
        let path = Path::new("chua-gains.toml");
        let back = ModelGains::parse(&text, path, &chua).unwrap();
        assert_eq!((back.k, back.file), (k, file));
        let refused = ModelGains::parse(&text, path, &paper)
            .unwrap_err()
            .to_string();
        assert!(
            refused.contains("made for model chua") && refused.contains("paper"),
            "{refused}"
        );
    }

    #[test]
    fn a_gain_certified_on_a_box_loads_inside_it_and_is_refused_outside() {
        let paper = model(include_str!("../../models/paper.toml"));
        let k = DMatrix::from_row_slice(1, 4, &[-1700.3, -400.2, 783.0, -238.9]);
        let mut file = ModelGainsFile::new(&paper, GainMethod::Robust, &k);
        file.certified_box = Some(BTreeMap::from([("k".to_string(), [2.5, 10.0])]));
        let text = toml::to_string(&file).unwrap();
        let path = Path::new("robust.toml");
        let soft = paper.at(&[("k".into(), 4.0)]).unwrap();
        assert!(ModelGains::parse(&text, path, &soft).is_ok());
        let stiff = paper.at(&[("k".into(), 20.0)]).unwrap();
        let refused = ModelGains::parse(&text, path, &stiff)
            .unwrap_err()
            .to_string();
        assert!(
            refused.contains("certified on the box k=2.5:10")
                && refused.contains("k = 20 is outside"),
            "{refused}"
        );
        let heavy = paper.at(&[("m2".into(), 2.0)]).unwrap();
        let refused = ModelGains::parse(&text, path, &heavy)
            .unwrap_err()
            .to_string();
        assert!(refused.contains("m2 = 2 is outside 1..1"), "{refused}");
        file.certified_box = None;
        let nominal_only = toml::to_string(&file).unwrap();
        assert!(ModelGains::parse(&nominal_only, path, &soft).is_err());
    }

    #[test]
    fn a_family_gains_file_loads_on_the_paper_s_model_in_its_box_only() {
        let text = include_str!("../../synth/tests/fixtures/gains-v1/robust.toml");
        let paper = model(include_str!("../../models/paper.toml"));
        let path = Path::new("robust.toml");
        let nominal = ModelGains::parse(text, path, &paper).unwrap();
        assert_eq!(nominal.k.shape(), (1, 4));
        assert_eq!(nominal.file.method, GainMethod::Robust);
        let soft = paper.at(&[("k".into(), 4.0)]).unwrap();
        assert_eq!(ModelGains::parse(text, path, &soft).unwrap().k, nominal.k);
        let stiff = paper.at(&[("k".into(), 20.0)]).unwrap();
        let refused = ModelGains::parse(text, path, &stiff)
            .unwrap_err()
            .to_string();
        assert!(refused.contains("k = 20 is outside 2.5..10"), "{refused}");
        let theorem = include_str!("../../synth/tests/fixtures/gains-v1/theorem.toml");
        let refused = ModelGains::parse(theorem, path, &soft)
            .unwrap_err()
            .to_string();
        assert!(refused.contains("the paper's family"), "{refused}");
    }

    #[test]
    fn a_gain_of_the_wrong_shape_or_not_finite_is_refused_naming_k() {
        let chua = model(include_str!("../../models/chua.toml"));
        let path = Path::new("g.toml");
        let good = toml::to_string(&ModelGainsFile::new(
            &chua,
            GainMethod::Given,
            &DMatrix::from_row_slice(1, 3, &[-10.0, 0.0, 0.0]),
        ))
        .unwrap();
        for (from, to) in [("0.0]]", "0.0, 1.0]]"), ("-10.0,", "nan,")] {
            let text = good.replacen(from, to, 1);
            let got = ModelGains::parse(&text, path, &chua)
                .unwrap_err()
                .to_string();
            assert!(got.contains("field `K`"), "{from} -> {to}: {got}");
        }
        let unknown = format!("extra = 1\n{good}");
        let got = ModelGains::parse(&unknown, path, &chua)
            .unwrap_err()
            .to_string();
        assert!(got.contains("extra"), "{got}");
    }
}
