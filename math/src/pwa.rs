//! Any piecewise-affine system (docs/model.md, "Any PWA pair"): n states,
//! m inputs, one input matrix B, and modes q with A_q, b_q and a polyhedral
//! cell `{ x | H_q^T x + h_q < 0 }` bounded by any number of hyperplanes.
//! Read from a model file (TOML) and checked entry by entry, or compiled
//! from the paper's family of objects ([`PwaModel::of_plant`]).

use crate::config::Config;
pub use crate::model_error::{MAX_LABEL_CHARS, MAX_NAME_CHARS, ModelError};
use crate::model_error::{error, identifier, label};
use crate::model_parameters::{self, Entry, Parameter};
use crate::paper_plant::{Mode, Plant};
use crate::pwa_scenario::{self, DriveFile, InitialFile, InputDrive, Scenario};
pub use crate::signal::Signal;
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;
use sha2::{Digest, Sha256};
use std::path::Path;
use std::sync::Arc;

/// The most states a model may have: a chain of four masses (8 states),
/// and the fixed-capacity samples the loop sends are sized by it.
pub const MAX_STATES: usize = 8;
/// The most inputs: one force per mass of a two-robot pair and two more.
pub const MAX_INPUTS: usize = 4;
/// The most modes a model may have: Theorem 4.1 solves an LMI pair per
/// pair of modes, Q² of them, and `tandem-synth solve --method theorem`
/// (two such solves) takes about 17 s at 24 modes here, 49 s at 32
/// (docs/model.md, "How large a model may be").
pub const MAX_MODES: usize = 24;
/// The most hyperplanes a cell may have: each adds a multiplier to every
/// pair the mode is in, and a row and column to its LMIs.
pub const MAX_HYPERPLANES: usize = 8;
/// Points of the state space the cover check samples.
const COVER_SAMPLES: usize = 20_000;
/// Below this, two numbers of a model are the same number.
const TOLERANCE: f64 = 1e-9;

/// One side of a cell: `normal . x + offset < 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Hyperplane {
    pub normal: DVector<f64>,
    pub offset: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PwaMode {
    pub name: String,
    pub a: DMatrix<f64>,
    pub b: DVector<f64>,
    pub cell: Vec<Hyperplane>,
}

impl PwaMode {
    /// Whether `x` lies strictly inside the cell.
    pub fn holds(&self, x: &DVector<f64>) -> bool {
        self.cell.iter().all(|h| h.normal.dot(x) + h.offset < 0.0)
    }
}

/// A checked model: every dimension agrees, every number is finite, the
/// cells cover the sampled state space once.
#[derive(Debug, Clone, PartialEq)]
pub struct PwaModel {
    pub name: String,
    pub states: Vec<Signal>,
    pub inputs: Vec<Signal>,
    /// B, n x m.
    pub input_matrix: DMatrix<f64>,
    pub modes: Vec<PwaMode>,
    /// The master's drive and the initial states of a run of it.
    pub scenario: Scenario,
    /// The named parameters at the values the numbers above were made at.
    pub parameters: Vec<Parameter>,
    /// What a reader should know but that is not an error (a parameter
    /// declared and used nowhere).
    pub warnings: Vec<String>,
    /// Fingerprints of this model as an earlier file wrote it (the same
    /// dynamics to round-off): gains made for those still load.
    pub earlier_fingerprints: Vec<String>,
    /// Gains published for this model (`--preset NAME`), m x n each.
    pub presets: Vec<Preset>,
    /// The entries as written, to make the model again at other values.
    template: Option<Arc<Template>>,
}

/// A gain published for a model: the paper's K and its comparison K for
/// the paper's object.
#[derive(Debug, Clone, PartialEq)]
pub struct Preset {
    pub name: String,
    /// Where it was published, said for people.
    pub source: String,
    pub k: DMatrix<f64>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct PresetFile {
    name: String,
    source: String,
    #[serde(rename = "K")]
    k: Vec<Vec<f64>>,
}

/// Entries as written, each with its name (`mode[0].A[1][2]`).
pub type NamedEntries = Vec<(String, Entry)>;

/// B and the modes as a file writes them, numbers or expressions.
#[derive(Debug, Clone, PartialEq)]
struct Template {
    input_matrix: Vec<Vec<Entry>>,
    modes: Vec<ModeFile>,
}

/// Whether the vector field is continuous across every boundary two cells
/// share: the incremental certificate needs it.
#[derive(Debug, Clone, PartialEq)]
pub enum Continuity {
    Continuous,
    /// The field jumps across the boundary `normal . x + offset = 0` of
    /// modes `modes`.
    Jumps {
        modes: (String, String),
        boundary: String,
    },
}

/// The file as written: `[[state]]`, `[[input]]`, `B`, `[[mode]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    name: String,
    #[serde(default)]
    earlier_fingerprints: Vec<String>,
    #[serde(default)]
    parameter: Vec<Parameter>,
    #[serde(default)]
    preset: Vec<PresetFile>,
    state: Vec<Signal>,
    input: Vec<Signal>,
    #[serde(rename = "B")]
    input_matrix: Vec<Vec<Entry>>,
    mode: Vec<ModeFile>,
    #[serde(default)]
    drive: DriveFile,
    initial: Option<InitialFile>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModeFile {
    name: String,
    #[serde(rename = "A")]
    a: Vec<Vec<Entry>>,
    b: Vec<Entry>,
    cell: Vec<HyperplaneFile>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct HyperplaneFile {
    normal: Vec<Entry>,
    offset: Entry,
}

impl PwaModel {
    /// Reads and checks a model file; the error names the file and entry.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = crate::input::read_text(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Self::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    pub fn parse(text: &str) -> Result<Self, ModelError> {
        let file: ModelFile = toml::from_str(text).map_err(|e| error("model", e.to_string()))?;
        let model = file.checked()?;
        model.check_cover()?;
        Ok(model)
    }

    pub fn n_states(&self) -> usize {
        self.states.len()
    }

    pub fn n_inputs(&self) -> usize {
        self.inputs.len()
    }

    /// The mode whose cell holds `x`, if one does (a point on a boundary
    /// lies in none).
    pub fn mode_of(&self, x: &DVector<f64>) -> Option<usize> {
        self.modes.iter().position(|m| m.holds(x))
    }

    /// What a gain made for this model depends on, and nothing else: the
    /// dimensions and every number of B, A_q, b_q and the cells, in order
    /// (names, units, drive and initial states left out). A gains file
    /// carries it, so a gain never loads on another model.
    pub fn fingerprint(&self) -> String {
        let mut hasher = Sha256::new();
        hasher.update(b"tandem.model.v1");
        let mut put = |v: f64| hasher.update(v.to_bits().to_le_bytes());
        put(self.n_states() as f64);
        put(self.n_inputs() as f64);
        self.input_matrix.iter().for_each(|&v| put(v));
        for mode in &self.modes {
            put(mode.cell.len() as f64);
            mode.a.iter().chain(mode.b.iter()).for_each(|&v| put(v));
            for plane in &mode.cell {
                plane.normal.iter().for_each(|&v| put(v));
                put(plane.offset);
            }
        }
        let digest = hasher.finalize();
        let hex: String = digest[..16].iter().map(|b| format!("{b:02x}")).collect();
        format!("sha256:{hex}")
    }

    /// The entries of B and every A_q as written, with their names, and
    /// those of every b_q and cell: what a box's soundness is read from.
    pub fn written_entries(&self) -> (NamedEntries, NamedEntries) {
        let Some(template) = &self.template else {
            return (Vec::new(), Vec::new());
        };
        let owned = |(name, e): (String, &Entry)| (name, e.clone());
        let dynamics = template.dynamics().into_iter().map(owned).collect();
        (dynamics, template.affine().into_iter().map(owned).collect())
    }

    /// Whether a gain made for the model with `fingerprint` is made for
    /// this one: its fingerprint now or as an earlier file wrote it.
    pub fn answers_to(&self, fingerprint: &str) -> bool {
        fingerprint == self.fingerprint()
            || self.earlier_fingerprints.iter().any(|f| f == fingerprint)
    }

    /// The paper's scenario as a model: [`PwaModel::of_plant`] with the
    /// config's sinusoidal drive and initial states.
    pub fn of_config(config: &Config) -> Self {
        let mut model = Self::of_plant(&Plant::new(config.plant));
        model.scenario = Scenario::of_config(config);
        model
    }

    /// The paper's object as a model: states p1, v1, p2, v2, one force,
    /// the free and engaged modes split by p2 = d2 (docs/model.md); not
    /// driven, both at rest at the origin (its config holds the scenario:
    /// [`PwaModel::of_config`]).
    pub fn of_plant(plant: &Plant) -> Self {
        let signal = |name: &str, unit: &str| Signal {
            name: name.into(),
            unit: unit.into(),
        };
        let mode = |mode: Mode, name: &str| {
            let cell = plant.cell(mode);
            PwaMode {
                name: name.into(),
                a: DMatrix::from_fn(4, 4, |i, j| plant.a(mode)[(i, j)]),
                b: DVector::from_iterator(4, plant.affine(mode).iter().copied()),
                cell: vec![Hyperplane {
                    normal: DVector::from_iterator(4, cell.normal.iter().copied()),
                    offset: cell.offset,
                }],
            }
        };
        Self {
            name: "paper".into(),
            states: vec![
                signal("p1", "m"),
                signal("v1", "m/s"),
                signal("p2", "m"),
                signal("v2", "m/s"),
            ],
            inputs: vec![signal("u", "N")],
            input_matrix: DMatrix::from_iterator(4, 1, plant.input_matrix().iter().copied()),
            modes: vec![mode(Mode::Free, "free"), mode(Mode::Engaged, "engaged")],
            scenario: Scenario {
                drive: vec![InputDrive::Zero],
                master_initial: DVector::zeros(4),
                slave_initial: DVector::zeros(4),
            },
            parameters: Vec::new(),
            warnings: Vec::new(),
            earlier_fingerprints: Vec::new(),
            presets: Vec::new(),
            template: None,
        }
    }

    /// The model again with some parameters at other values (the rest as
    /// they are), checked as a file is; an unknown name or a value outside
    /// its domain is an error naming it.
    pub fn at(&self, values: &[(String, f64)]) -> Result<Self, ModelError> {
        let parameters = model_parameters::with_values(&self.parameters, values)?;
        let Some(template) = &self.template else {
            return Err(error(
                "parameter",
                format!("{} declares no parameters", self.name),
            ));
        };
        let (input_matrix, modes) =
            template.instantiate(&parameters, self.n_states(), self.n_inputs())?;
        let model = Self {
            input_matrix,
            modes,
            parameters,
            ..self.clone()
        };
        model.check_cover()?;
        Ok(model)
    }

    /// Continuity across every boundary two cells share (a hyperplane of one
    /// that is the other's, facing the other way): on it, A_p x + b_p =
    /// A_q x + b_q for every x.
    pub fn continuity(&self) -> Continuity {
        for (p, first) in self.modes.iter().enumerate() {
            for second in &self.modes[p + 1..] {
                for side in &first.cell {
                    let shared = second.cell.iter().any(|other| opposite(side, other));
                    if shared && !agrees_on(first, second, side) {
                        return Continuity::Jumps {
                            modes: (first.name.clone(), second.name.clone()),
                            boundary: describe(side, &self.states),
                        };
                    }
                }
            }
        }
        Continuity::Continuous
    }

    /// Every sampled point of the state space lies in exactly one cell
    /// (points on a boundary aside): no gap, no overlap, no empty cell.
    fn check_cover(&self) -> Result<(), ModelError> {
        let scale = self.scale();
        let mut seen = vec![false; self.modes.len()];
        for k in 0..COVER_SAMPLES {
            let x = halton_point(k + 1, self.n_states(), scale);
            let holding: Vec<usize> = (0..self.modes.len())
                .filter(|&q| self.modes[q].holds(&x))
                .collect();
            match holding.as_slice() {
                [] if !self.on_a_boundary(&x) => {
                    return Err(error(
                        "mode",
                        format!(
                            "no cell holds x = {:?} (the cells leave a gap; checked on \
                             {COVER_SAMPLES} samples of |x_i| <= {scale})",
                            x.as_slice()
                        ),
                    ));
                }
                [] => {}
                [q] => seen[*q] = true,
                [p, q, ..] => {
                    return Err(error(
                        "mode",
                        format!(
                            "the cells of {} and {} overlap at x = {:?} (checked on \
                             {COVER_SAMPLES} samples of |x_i| <= {scale})",
                            self.modes[*p].name,
                            self.modes[*q].name,
                            x.as_slice()
                        ),
                    ));
                }
            }
        }
        if let Some(q) = seen.iter().position(|s| !s) {
            return Err(error(
                format!("mode[{q}].cell"),
                format!(
                    "the cell of {} holds none of {COVER_SAMPLES} samples of |x_i| <= {scale}: \
                     it is empty or too small to find",
                    self.modes[q].name
                ),
            ));
        }
        Ok(())
    }

    fn on_a_boundary(&self, x: &DVector<f64>) -> bool {
        let plane = |h: &Hyperplane| (h.normal.dot(x) + h.offset).abs() <= TOLERANCE;
        self.modes.iter().any(|m| m.cell.iter().any(plane))
    }

    /// The half-width of the sampled box: ten times the farthest boundary
    /// from the origin, at least 1.
    fn scale(&self) -> f64 {
        let distance = |h: &Hyperplane| h.offset.abs() / h.normal.norm().max(f64::MIN_POSITIVE);
        let farthest = self
            .modes
            .iter()
            .flat_map(|m| m.cell.iter().map(distance))
            .fold(0.0, f64::max);
        (10.0 * farthest).max(1.0)
    }
}

impl ModelFile {
    /// Dimensions, sizes and finiteness, each named by its entry.
    fn checked(self) -> Result<PwaModel, ModelError> {
        let (n, m) = (self.state.len(), self.input.len());
        if n == 0 || n > MAX_STATES {
            return Err(error(
                "state",
                format!("{n} states; a model has 1 to {MAX_STATES}"),
            ));
        }
        if m == 0 || m > MAX_INPUTS {
            return Err(error(
                "input",
                format!("{m} inputs; a model has 1 to {MAX_INPUTS}"),
            ));
        }
        identifier("name", &self.name)?;
        names("state", &self.state)?;
        names("input", &self.input)?;
        model_parameters::check(&self.parameter)?;
        if self.mode.is_empty() {
            return Err(error("mode", "a model has at least one mode"));
        }
        if self.mode.len() > MAX_MODES {
            return Err(error(
                "mode",
                format!(
                    "{} modes; a model has at most {MAX_MODES} (Theorem 4.1 solves an LMI pair \
                     for each of the Q² pairs of modes: docs/model.md, \"How large a model may be\")",
                    self.mode.len()
                ),
            ));
        }
        let template = Template {
            input_matrix: self.input_matrix,
            modes: self.mode,
        };
        let (input_matrix, modes) = template.instantiate(&self.parameter, n, m)?;
        let scenario = pwa_scenario::checked(&self.input, n, self.drive, self.initial)?;
        Ok(PwaModel {
            name: self.name,
            states: self.state,
            inputs: self.input,
            input_matrix,
            modes,
            scenario,
            warnings: template.unused(&self.parameter),
            parameters: self.parameter,
            earlier_fingerprints: self.earlier_fingerprints,
            presets: presets(&self.preset, n, m)?,
            template: Some(Arc::new(template)),
        })
    }
}

impl Template {
    /// B and the modes at the parameters' values, each entry checked.
    fn instantiate(
        &self,
        parameters: &[Parameter],
        n: usize,
        m: usize,
    ) -> Result<(DMatrix<f64>, Vec<PwaMode>), ModelError> {
        let input_matrix = matrix("B", &rows("B", &self.input_matrix, parameters)?, n, m)?;
        let modes = self
            .modes
            .iter()
            .enumerate()
            .map(|(q, mode)| mode.checked(q, n, parameters))
            .collect::<Result<Vec<_>, _>>()?;
        Ok((input_matrix, modes))
    }

    /// Every entry as written with its name (`mode[0].A[1][2]`), in order.
    fn entries(&self) -> Vec<(String, &Entry)> {
        let (mut dynamics, affine) = (self.dynamics(), self.affine());
        dynamics.extend(affine);
        dynamics
    }

    /// The entries of B and every A_q, with their names.
    fn dynamics(&self) -> Vec<(String, &Entry)> {
        let mut out = Vec::new();
        push_rows(&mut out, "B", &self.input_matrix);
        for (q, mode) in self.modes.iter().enumerate() {
            push_rows(&mut out, &format!("mode[{q}].A"), &mode.a);
        }
        out
    }

    /// The entries of every b_q and cell, with their names.
    fn affine(&self) -> Vec<(String, &Entry)> {
        let mut out = Vec::new();
        for (q, mode) in self.modes.iter().enumerate() {
            let b = mode.b.iter().enumerate();
            out.extend(b.map(|(i, e)| (format!("mode[{q}].b[{i}]"), e)));
            for (r, h) in mode.cell.iter().enumerate() {
                let at = format!("mode[{q}].cell[{r}]");
                let normal = h.normal.iter().enumerate();
                out.extend(normal.map(|(i, e)| (format!("{at}.normal[{i}]"), e)));
                out.push((format!("{at}.offset"), &h.offset));
            }
        }
        out
    }

    /// A warning for each parameter no entry reads.
    fn unused(&self, parameters: &[Parameter]) -> Vec<String> {
        let read: Vec<String> = self.entries().iter().flat_map(|(_, e)| e.names()).collect();
        parameters
            .iter()
            .filter(|p| !read.contains(&p.name))
            .map(|p| format!("parameter {} is declared but no entry uses it", p.name))
            .collect()
    }
}

/// Each preset's name once, its K m x n and finite.
fn presets(files: &[PresetFile], n: usize, m: usize) -> Result<Vec<Preset>, ModelError> {
    files
        .iter()
        .enumerate()
        .map(|(i, file)| {
            let at = |what: &str| format!("preset[{i}].{what}");
            identifier(&at("name"), &file.name)?;
            label(&at("source"), &file.source)?;
            if files[..i].iter().any(|other| other.name == file.name) {
                return Err(error(at("name"), format!("{:?} is given twice", file.name)));
            }
            let k = matrix(&at("K"), &file.k, m, n).map_err(|e| ModelError {
                message: format!("{} (K is inputs x states)", e.message),
                ..e
            })?;
            Ok(Preset {
                name: file.name.clone(),
                source: file.source.clone(),
                k,
            })
        })
        .collect()
}

fn push_rows<'a>(out: &mut Vec<(String, &'a Entry)>, name: &str, rows: &'a [Vec<Entry>]) {
    for (i, row) in rows.iter().enumerate() {
        for (j, e) in row.iter().enumerate() {
            out.push((format!("{name}[{i}][{j}]"), e));
        }
    }
}

/// Rows of entries as numbers at the parameters' values.
fn rows(
    entry: &str,
    rows: &[Vec<Entry>],
    parameters: &[Parameter],
) -> Result<Vec<Vec<f64>>, ModelError> {
    rows.iter()
        .enumerate()
        .map(|(i, row)| numbers(&format!("{entry}[{i}]"), row, parameters))
        .collect()
}

fn numbers(
    entry: &str,
    values: &[Entry],
    parameters: &[Parameter],
) -> Result<Vec<f64>, ModelError> {
    values
        .iter()
        .enumerate()
        .map(|(j, e)| e.value(&format!("{entry}[{j}]"), parameters))
        .collect()
}

impl ModeFile {
    fn checked(&self, q: usize, n: usize, parameters: &[Parameter]) -> Result<PwaMode, ModelError> {
        let at = |what: &str| format!("mode[{q}].{what}");
        if self.name.trim().is_empty() {
            return Err(error(at("name"), "is empty"));
        }
        label(&at("name"), &self.name)?;
        let a = matrix(&at("A"), &rows(&at("A"), &self.a, parameters)?, n, n)?;
        let b = vector(&at("b"), &numbers(&at("b"), &self.b, parameters)?, n)?;
        if self.cell.is_empty() {
            return Err(error(
                at("cell"),
                "a cell needs at least one hyperplane (one mode alone covers all: give it \
                 none of the others' boundaries and a single mode is an affine system)",
            ));
        }
        if self.cell.len() > MAX_HYPERPLANES {
            return Err(error(
                at("cell"),
                format!(
                    "{} hyperplanes; a cell has at most {MAX_HYPERPLANES} (docs/model.md, \
                     \"How large a model may be\")",
                    self.cell.len()
                ),
            ));
        }
        let cell = self
            .cell
            .iter()
            .enumerate()
            .map(|(r, h)| {
                let normal_at = at(&format!("cell[{r}].normal"));
                let normal = numbers(&normal_at, &h.normal, parameters)?;
                let normal = vector(&normal_at, &normal, n)?;
                if normal.norm() == 0.0 {
                    return Err(error(normal_at, "is zero"));
                }
                let offset_at = at(&format!("cell[{r}].offset"));
                let offset = h.offset.value(&offset_at, parameters)?;
                finite(&offset_at, offset)?;
                Ok(Hyperplane { normal, offset })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(PwaMode {
            name: self.name.clone(),
            a,
            b,
            cell,
        })
    }
}

fn names(entry: &str, signals: &[Signal]) -> Result<(), ModelError> {
    for (i, s) in signals.iter().enumerate() {
        identifier(&format!("{entry}[{i}].name"), &s.name)?;
        label(&format!("{entry}[{i}].unit"), &s.unit)?;
        if signals[..i].iter().any(|other| other.name == s.name) {
            return Err(error(
                format!("{entry}[{i}].name"),
                format!("{:?} is named twice", s.name),
            ));
        }
    }
    Ok(())
}

/// A finite number within ±[`MAX_MODEL_ENTRY`](crate::config::MAX_MODEL_ENTRY):
/// past it the exponentials and the LMIs lose every digit.
fn finite(entry: &str, value: f64) -> Result<(), ModelError> {
    let bound = crate::config::MAX_MODEL_ENTRY;
    if !value.is_finite() {
        Err(error(entry, format!("{value} is not a finite number")))
    } else if value.abs() > bound {
        Err(error(entry, format!("{value:e} is outside ±{bound:e}")))
    } else {
        Ok(())
    }
}

fn vector(entry: &str, values: &[f64], n: usize) -> Result<DVector<f64>, ModelError> {
    if values.len() != n {
        return Err(error(
            entry,
            format!("{} entries; the model has {n} states", values.len()),
        ));
    }
    for (i, v) in values.iter().enumerate() {
        finite(&format!("{entry}[{i}]"), *v)?;
    }
    Ok(DVector::from_column_slice(values))
}

fn matrix(entry: &str, rows: &[Vec<f64>], n: usize, m: usize) -> Result<DMatrix<f64>, ModelError> {
    if rows.len() != n {
        return Err(error(
            entry,
            format!("{} rows; it needs {n} (one per state)", rows.len()),
        ));
    }
    for (i, row) in rows.iter().enumerate() {
        if row.len() != m {
            return Err(error(
                format!("{entry}[{i}]"),
                format!("{} columns; it needs {m}", row.len()),
            ));
        }
        for (j, v) in row.iter().enumerate() {
            finite(&format!("{entry}[{i}][{j}]"), *v)?;
        }
    }
    Ok(DMatrix::from_fn(n, m, |i, j| rows[i][j]))
}

/// The same hyperplane, facing the other way (up to a positive scale).
fn opposite(a: &Hyperplane, b: &Hyperplane) -> bool {
    let (na, nb) = (a.normal.norm(), b.normal.norm());
    let normals = (&a.normal / na + &b.normal / nb).norm() <= TOLERANCE;
    normals && (a.offset / na + b.offset / nb).abs() <= TOLERANCE
}

/// A_p x + b_p = A_q x + b_q for every x on `side`: the difference vanishes
/// at one point of the plane and along every direction in it.
fn agrees_on(p: &PwaMode, q: &PwaMode, side: &Hyperplane) -> bool {
    let da = &p.a - &q.a;
    let db = &p.b - &q.b;
    let unit = &side.normal / side.normal.norm();
    let point = &unit * (-side.offset / side.normal.norm());
    let scale = 1.0 + da.abs().max() + db.abs().max();
    let at_point = (&da * &point + &db).abs().max() <= TOLERANCE * scale;
    // Along the plane: da restricted to the complement of the normal.
    let n = unit.len();
    let projector = DMatrix::identity(n, n) - &unit * unit.transpose();
    at_point && (&da * projector).abs().max() <= TOLERANCE * scale
}

fn describe(side: &Hyperplane, states: &[Signal]) -> String {
    let terms: Vec<String> = side
        .normal
        .iter()
        .zip(states)
        .filter(|(c, _)| **c != 0.0)
        .map(|(c, s)| format!("{c} {}", s.name))
        .collect();
    format!("{} + {} = 0", terms.join(" + "), side.offset)
}

/// The k-th point of a Halton sequence in `[-scale, scale]^n`: spread
/// evenly and the same on every run.
fn halton_point(k: usize, n: usize, scale: f64) -> DVector<f64> {
    const PRIMES: [usize; MAX_STATES] = [2, 3, 5, 7, 11, 13, 17, 19];
    DVector::from_fn(n, |i, _| {
        let (base, mut index, mut f, mut r) = (PRIMES[i], k, 1.0, 0.0);
        while index > 0 {
            f /= base as f64;
            r += f * (index % base) as f64;
            index /= base;
        }
        scale * (2.0 * r - 1.0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper_plant::PlantParams;

    fn chua() -> PwaModel {
        PwaModel::parse(include_str!("../../models/chua.toml")).expect("chua.toml is a model")
    }

    #[test]
    fn the_paper_as_a_model_has_its_matrices_and_cells() {
        let plant = Plant::new(PlantParams::PAPER);
        let model = PwaModel::of_plant(&plant);
        assert_eq!(
            (model.n_states(), model.n_inputs(), model.modes.len()),
            (4, 1, 2)
        );
        for (q, mode) in Mode::ALL.into_iter().enumerate() {
            let a = &model.modes[q].a;
            assert!((0..4).all(|i| (0..4).all(|j| a[(i, j)] == plant.a(mode)[(i, j)])));
            assert!((0..4).all(|i| model.modes[q].b[i] == plant.affine(mode)[i]));
        }
        assert_eq!(model.continuity(), Continuity::Continuous);
        let inside = DVector::from_vec(vec![0.0, 0.0, 0.5, 0.0]);
        assert_eq!(model.mode_of(&inside), Some(1), "p2 > d2 is engaged");
        model.check_cover().unwrap();
    }

    #[test]
    fn the_paper_written_out_as_matrices_is_the_family() {
        let file = PwaModel::parse(include_str!("../../models/paper.toml")).unwrap();
        let family = PwaModel::of_plant(&Plant::new(PlantParams::PAPER));
        assert_eq!(file.states, family.states);
        assert_eq!(file.input_matrix, family.input_matrix);
        for (a, b) in file.modes.iter().zip(&family.modes) {
            assert!((&a.a - &b.a).abs().max() < 1e-15, "{}", a.name);
            assert!((&a.b - &b.b).abs().max() < 1e-15, "{}", a.name);
            assert_eq!(a.cell, b.cell, "{}", a.name);
        }
    }

    #[test]
    fn chua_s_circuit_has_three_cells_the_middle_one_bounded_twice_and_is_continuous() {
        let model = chua();
        assert_eq!(
            (model.n_states(), model.n_inputs(), model.modes.len()),
            (3, 1, 3)
        );
        let cells: Vec<usize> = model.modes.iter().map(|m| m.cell.len()).collect();
        assert_eq!(cells, [1, 2, 1]);
        assert_eq!(model.continuity(), Continuity::Continuous);
        let (alpha, m0, m1) = (9.0, -1.0 / 7.0, 2.0 / 7.0);
        assert!((model.modes[1].a[(0, 0)] + alpha * m0).abs() < 1e-12);
        assert!((model.modes[0].a[(0, 0)] + alpha * m1).abs() < 1e-12);
        // f(x1) continuous at x1 = 1: the outer field meets the inner one.
        let edge = DVector::from_vec(vec![1.0, 0.3, -0.2]);
        let outer = &model.modes[2].a * &edge + &model.modes[2].b;
        let inner = &model.modes[1].a * &edge + &model.modes[1].b;
        assert!((outer - inner).abs().max() < 1e-12);
    }

    #[test]
    fn entries_are_expressions_of_the_named_parameters() {
        let paper = PwaModel::parse(include_str!("../../models/paper.toml")).unwrap();
        assert_eq!(paper.parameters.len(), 7);
        assert!(paper.warnings.is_empty(), "{:?}", paper.warnings);
        let soft = paper.at(&[("k".into(), 2.5)]).unwrap();
        let family = PwaModel::of_plant(&Plant::new(PlantParams {
            k: 2.5,
            ..PlantParams::PAPER
        }));
        assert_eq!(soft.modes, family.modes);
        assert_eq!(soft.fingerprint(), family.fingerprint());
        let deep = paper.at(&[("d2".into(), 0.05)]).unwrap();
        assert_eq!(deep.modes[0].cell[0].offset, -0.05);
        let unknown = paper.at(&[("q".into(), 1.0)]).unwrap_err();
        assert_eq!(unknown.entry, "parameter q", "{unknown}");
        assert!(
            unknown.message.contains("m1, m2, c, c1, k, k2, d2"),
            "{unknown}"
        );
        let massless = paper.at(&[("m2".into(), 0.0)]).unwrap_err();
        assert!(massless.message.contains("must be > 0"), "{massless}");
    }

    #[test]
    fn a_parameter_s_mistakes_are_named_and_one_unused_is_a_warning() {
        let text = include_str!("../../models/paper.toml");
        let cases = [
            ("\"1/m1\"", "\"1/mass\"", "B[1][0]", "no parameter \"mass\""),
            (
                "\"k/m2\"",
                "\"k/\"",
                "mode[0].A[3][0]",
                "missing an operand",
            ),
            (
                "\"k/m2\"",
                "\"k == m2\"",
                "mode[0].A[3][0]",
                "not arithmetic",
            ),
            (
                "offset = \"-d2\"",
                "offset = \"d2/0\"",
                "mode[0].cell[0].offset",
                "inf",
            ),
            (
                "value = 100.0",
                "value = nan",
                "parameter[0].value",
                "not a finite",
            ),
            (
                "value = 100.0",
                "value = -1.0",
                "parameter[0].value",
                "must be > 0",
            ),
            (
                "name = \"m2\"",
                "name = \"m1\"",
                "parameter[1].name",
                "declared twice",
            ),
            (
                "name = \"m2\"",
                "name = \"2m\"",
                "parameter[1].name",
                "not a name",
            ),
            ("domain = \"positive\"", "domain = \"big\"", "model", "big"),
            (
                "K = [[-1700.3",
                "K = [[1, -1700.3",
                "preset[0].K[0]",
                "5 columns",
            ),
            (
                "name = \"comparison\"",
                "name = \"paper\"",
                "preset[1].name",
                "twice",
            ),
        ];
        for (from, to, entry, needle) in cases {
            let got = with(text, from, to).unwrap_err();
            assert_eq!(got.entry, entry, "{from} -> {to}: {got}");
            assert!(got.message.contains(needle), "{from} -> {to}: {got}");
        }
        let spare = "[[parameter]]\nname = \"spare\"\nunit = \"1\"\nvalue = 1.0\n\n[[state]]";
        let unused = with(text, "[[state]]", spare).unwrap();
        assert_eq!(
            unused.warnings,
            ["parameter spare is declared but no entry uses it"]
        );
    }

    fn with(text: &str, from: &str, to: &str) -> Result<PwaModel, ModelError> {
        assert!(text.contains(from), "{from}");
        PwaModel::parse(&text.replacen(from, to, 1))
    }

    #[test]
    fn every_mistake_names_its_entry() {
        let text = include_str!("../../models/chua.toml");
        let cases = [
            ("A = [[", "A = [[1, ", "mode[0].A[0]"),
            ("b = [", "b = [1, ", "mode[0].b"),
            ("normal = [", "normal = [nan, ", "mode[0].cell[0].normal"),
            ("offset = 1", "offset = inf", "mode[0].cell[0].offset"),
            ("b = [0, 0, 0]", "b = [1e11, 0, 0]", "mode[1].b[0]"),
            ("B = [[1], ", "B = [[1, 2], ", "B[0]"),
            ("name = \"x2\"", "name = \"x1\"", "state[1].name"),
            ("offset = 1", "offset = 2", "mode"),
        ];
        for (from, to, entry) in cases {
            let got = with(text, from, to).unwrap_err();
            assert_eq!(got.entry, entry, "{from} -> {to}: {got}");
        }
        let gap = with(text, "offset = 1", "offset = 2").unwrap_err();
        assert!(gap.message.contains("no cell holds"), "{gap}");
    }

    #[test]
    fn names_foxglove_and_a_terminal_cannot_take_are_refused_naming_the_entry() {
        let text = include_str!("../../models/chua.toml");
        let long = format!("name = \"x{}\"", "a".repeat(MAX_NAME_CHARS));
        let cases = [
            ("name = \"x1\"", "name = \"x.1 [m]\"", "state[0].name"),
            ("name = \"x2\"", "name = \"x2\\n\\u0007\"", "state[1].name"),
            ("name = \"v\"", "name = \"1v\"", "input[0].name"),
            ("name = \"chua\"", "name = \"chua circuit\"", "name"),
            ("name = \"chua\"", long.as_str(), "name"),
            (
                "unit = \"1\"",
                "unit = \"\\u001b[31m\"",
                "parameter[0].unit",
            ),
            (
                "name = \"x1 < -1\"",
                "name = \"low\\u0007\"",
                "mode[0].name",
            ),
        ];
        for (from, to, entry) in cases {
            let got = with(text, from, to).unwrap_err();
            assert_eq!(got.entry, entry, "{from} -> {to}: {got}");
            assert!(!got.to_string().chars().any(|c| c.is_control()), "{got:?}");
        }
        let dotted = with(text, "name = \"x1\"", "name = \"x.1 [m]\"").unwrap_err();
        assert!(
            dotted.message.contains("letters, digits and underscores"),
            "{dotted}"
        );
        let long = with(text, "name = \"chua\"", &long).unwrap_err();
        assert!(long.message.contains("at most 32"), "{long}");
        assert!(with(text, "name = \"x1\"", "name = \"X_1b\"").is_ok());
    }

    #[test]
    fn overlapping_cells_and_a_jump_are_found() {
        let text = include_str!("../../models/chua.toml");
        let overlap = with(text, "offset = 1", "offset = 0.5").unwrap_err();
        assert!(overlap.message.contains("overlap"), "{overlap}");
        let never = "\n[[mode]]\nname = \"never\"\nA = [[0, 0, 0], [0, 0, 0], [0, 0, 0]]\n\
                     b = [0, 0, 0]\ncell = [{ normal = [1, 0, 0], offset = 5 }, \
                     { normal = [-1, 0, 0], offset = 5 }]\n";
        let at = text.find("\n[drive]").unwrap();
        let empty = PwaModel::parse(&format!("{}{never}{}", &text[..at], &text[at..])).unwrap_err();
        assert_eq!(empty.entry, "mode[3].cell", "{empty}");
        assert!(empty.message.contains("empty"), "{empty}");
        let jump = with(text, "b = [\"alpha*(m0 - m1)\", 0, 0]", "b = [-1, 0, 0]").unwrap();
        match jump.continuity() {
            Continuity::Jumps { modes, boundary } => {
                assert_eq!(modes.0, "x1 < -1", "{boundary}");
                assert!(boundary.contains("x1"), "{boundary}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn more_states_than_the_maximum_are_refused() {
        let n = MAX_STATES + 1;
        let row = |n: usize| format!("[{}]", vec!["0"; n].join(", "));
        let mut text = String::from("name = \"chain\"\n");
        text.push_str(&format!("B = [{}]\n", vec!["[1]"; n].join(", ")));
        for i in 0..n {
            text.push_str(&format!("[[state]]\nname = \"x{i}\"\nunit = \"m\"\n"));
        }
        text.push_str("[[input]]\nname = \"u\"\nunit = \"N\"\n");
        text.push_str(&format!(
            "[[mode]]\nname = \"one\"\nA = [{}]\nb = {}\ncell = [{{ normal = {}, offset = 1 }}]\n",
            vec![row(n); n].join(", "),
            row(n),
            row(n)
        ));
        let got = PwaModel::parse(&text).unwrap_err();
        assert_eq!(got.entry, "state", "{got}");
        assert!(got.message.contains("1 to 8"), "{got}");
    }

    #[test]
    fn more_modes_or_hyperplanes_than_the_limits_are_refused_naming_them() {
        let text = include_str!("../../models/chua.toml");
        let start = text.find("[[mode]]").unwrap();
        let end = text.find("# The master runs").unwrap();
        let modes = text[start..end].repeat(MAX_MODES / 3 + 1);
        let many = format!("{}{modes}{}", &text[..start], &text[end..]);
        let got = PwaModel::parse(&many).unwrap_err();
        assert_eq!(got.entry, "mode", "{got}");
        assert!(got.message.contains("at most 24"), "{got}");
        let plane = "{ normal = [1, 0, 0], offset = 1 }";
        let planes = [plane; MAX_HYPERPLANES + 1].join(", ");
        let thick = with(
            text,
            &format!("cell = [{plane}]"),
            &format!("cell = [{planes}]"),
        );
        let got = thick.unwrap_err();
        assert_eq!(got.entry, "mode[0].cell", "{got}");
        assert!(got.message.contains("at most 8"), "{got}");
    }

    #[test]
    fn drive_and_initial_states_are_read_and_their_mistakes_named() {
        let paper = PwaModel::parse(include_str!("../../models/paper.toml")).unwrap();
        let config = PwaModel::of_config(&Config::default());
        assert_eq!(paper.scenario, config.scenario);
        assert!((paper.scenario.drive_at(1.0)[0] - 1.5 * 1.5f64.sin()).abs() < 1e-15);
        assert_eq!(chua().scenario.drive_at(3.0)[0], 0.0);
        let text = include_str!("../../models/chua.toml");
        let cases = [
            ("v = { kind", "w = { kind", "drive.w"),
            (
                "v = { kind = \"zero\" }",
                "v = { kind = \"sine\", amplitude = nan, omega = 1 }",
                "drive.v.amplitude",
            ),
            (
                "master = [0.1, 0.0, 0.0]",
                "master = [0.1, 0.0]",
                "initial.master",
            ),
            ("slave = [-0.6,", "slave = [inf,", "initial.slave[0]"),
            ("[initial]", "[initial_states]", "model"),
        ];
        for (from, to, entry) in cases {
            let got = with(text, from, to).unwrap_err();
            assert_eq!(got.entry, entry, "{from} -> {to}: {got}");
        }
        let unknown_kind = with(text, "kind = \"zero\"", "kind = \"ramp\"").unwrap_err();
        assert!(unknown_kind.message.contains("ramp"), "{unknown_kind}");
        let start = text.find("[initial]").unwrap();
        let missing = PwaModel::parse(&text[..start]).unwrap_err();
        assert_eq!(missing.entry, "initial", "{missing}");
    }

    #[test]
    fn the_fingerprint_follows_the_dynamics_and_nothing_else() {
        let chua_text = include_str!("../../models/chua.toml");
        let paper = PwaModel::parse(include_str!("../../models/paper.toml")).unwrap();
        assert_ne!(chua().fingerprint(), paper.fingerprint());
        let renamed = with(chua_text, "name = \"chua\"", "name = \"other\"").unwrap();
        let restarted = with(chua_text, "master = [0.1,", "master = [0.2,").unwrap();
        assert_eq!(renamed.fingerprint(), chua().fingerprint());
        assert_eq!(restarted.fingerprint(), chua().fingerprint());
        let changed = with(chua_text, "value = 14.285714285714286", "value = 14").unwrap();
        assert_ne!(changed.fingerprint(), chua().fingerprint());
        assert!(chua().answers_to("sha256:3c898c54b4e732e217624c7db1fbf95f"));
        assert!(!changed.answers_to(&chua().fingerprint()));
        let family = PwaModel::of_plant(&Plant::new(PlantParams::PAPER));
        println!(
            "paper.toml {} family {}",
            paper.fingerprint(),
            family.fingerprint()
        );
    }
}
