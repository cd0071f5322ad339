//! Theorem 4.1 for any piecewise-affine model (docs/model.md, "Any PWA
//! pair"): LMIs (11) and (12) for every pair (i, j) of modes, block for
//! block with the cells' sizes — E_ij r_i x r_i and F_ij r_j x r_j
//! diagonal, M_i = I — one common S and R (m x n), and K = R S^{-1}. On the
//! paper's object written as a model file the problem is the one
//! `theorem` builds, variable for variable and constraint for constraint.

use crate::certificate_check::{CheckReport, MARGIN, symmetric, triangle};
use crate::progress::Progress;
use crate::sdp::{Constraint, Problem, SdpError, Solution, Verdict};
use nalgebra::{DMatrix, DVector};
use tandem::pwa::{PwaMode, PwaModel};

/// Box bound on every decision variable: keeps the feasibility problem bounded.
pub const VARIABLE_BOUND: f64 = 1e6;

/// The multipliers of one pair: slave in mode `i`, master in mode `j`
/// (indices into the model's modes).
#[derive(Debug, Clone, PartialEq)]
pub struct PairMultipliers {
    pub i: usize,
    pub j: usize,
    /// The diagonal of E_ij (r_i entries) and of F_ij (r_j).
    pub e: Vec<f64>,
    pub f: Vec<f64>,
    pub beta: f64,
    pub xi: f64,
}

/// All variables of the theorem at one point.
#[derive(Debug, Clone, PartialEq)]
pub struct TheoremPoint {
    pub s: DMatrix<f64>,
    pub r: DMatrix<f64>,
    pub pairs: Vec<PairMultipliers>,
}

impl TheoremPoint {
    /// K = R S^{-1}.
    pub fn gain(&self) -> Option<DMatrix<f64>> {
        self.s
            .clone()
            .try_inverse()
            .map(|inverse| &self.r * inverse)
    }
}

/// A solve of the theorem's LMIs and what came of it.
#[derive(Debug, Clone)]
pub struct TheoremOutcome {
    pub solution: Solution,
    pub point: TheoremPoint,
}

/// One cell as the LMIs use it: H (n x r), whose columns are the normals,
/// and |h| (r), the absolute offsets.
struct Cell {
    h: DMatrix<f64>,
    abs_offsets: DMatrix<f64>,
}

impl Cell {
    fn of(mode: &PwaMode) -> Self {
        let n = mode.a.nrows();
        Self {
            h: DMatrix::from_fn(n, mode.cell.len(), |row, col| mode.cell[col].normal[row]),
            abs_offsets: DMatrix::from_iterator(
                mode.cell.len(),
                1,
                mode.cell.iter().map(|plane| plane.offset.abs()),
            ),
        }
    }

    fn r(&self) -> usize {
        self.h.ncols()
    }
}

/// Every pair (i, j), the slave's mode outer, as the paper's code orders them.
pub fn pairs(model: &PwaModel) -> Vec<(usize, usize)> {
    let q = model.modes.len();
    (0..q).flat_map(|i| (0..q).map(move |j| (i, j))).collect()
}

/// Writes `block` at (row, col) and its transpose at (col, row).
fn put(out: &mut DMatrix<f64>, row: usize, col: usize, block: &DMatrix<f64>) {
    out.view_mut((row, col), block.shape()).copy_from(block);
    if row != col {
        out.view_mut((col, row), (block.ncols(), block.nrows()))
            .copy_from(&block.transpose());
    }
}

fn diagonal(values: &[f64]) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_column_slice(values))
}

/// LMI (11) of one pair: [[xi, xi |h_i|^T, xi |h_j|^T], [*, E/2, 0], [*, *, F/2]].
fn lmi_11(ci: &Cell, cj: &Cell, m: &PairMultipliers) -> DMatrix<f64> {
    let (ri, rj) = (ci.r(), cj.r());
    let mut out = DMatrix::zeros(1 + ri + rj, 1 + ri + rj);
    out[(0, 0)] = m.xi;
    put(&mut out, 0, 1, &(ci.abs_offsets.transpose() * m.xi));
    put(&mut out, 0, 1 + ri, &(cj.abs_offsets.transpose() * m.xi));
    put(&mut out, 1, 1, &(diagonal(&m.e) / 2.0));
    put(&mut out, 1 + ri, 1 + ri, &(diagonal(&m.f) / 2.0));
    out
}

/// The point's S and R with what the LMIs of one pair read off the model.
struct PairInputs<'a> {
    model: &'a PwaModel,
    alpha: f64,
    s: &'a DMatrix<f64>,
    r: &'a DMatrix<f64>,
}

impl PairInputs<'_> {
    /// LMI (12) of one pair; block rows sized n, n, r_i, r_j, r_i, r_j.
    fn lmi_12(&self, ci: &Cell, cj: &Cell, m: &PairMultipliers) -> DMatrix<f64> {
        let (mode_i, mode_j) = (&self.model.modes[m.i], &self.model.modes[m.j]);
        let (s, b) = (self.s, &self.model.input_matrix);
        let n = s.nrows();
        let (ri, rj) = (ci.r(), cj.r());
        let b_ij = DMatrix::from_column_slice(n, 1, (&mode_i.b - &mode_j.b).as_slice());
        let br = b * self.r;
        let d = &mode_i.a * s + s * mode_i.a.transpose() + &br + br.transpose() + s * self.alpha
            - &b_ij * b_ij.transpose() * m.xi;
        let s_hi = s * &ci.h;
        let (at_i, at_j) = (2 * n, 2 * n + ri);
        let (at_mi, at_mj) = (2 * n + ri + rj, 2 * n + 2 * ri + rj);
        let mut out = DMatrix::zeros(2 * n + 2 * (ri + rj), 2 * n + 2 * (ri + rj));
        put(&mut out, 0, 0, &d);
        put(&mut out, 0, n, &(&mode_i.a - &mode_j.a));
        put(&mut out, 0, at_i, &s_hi);
        let xi_b = &b_ij * m.xi;
        put(
            &mut out,
            0,
            at_mi,
            &(&xi_b * ci.abs_offsets.transpose() - &s_hi * 0.5),
        );
        put(&mut out, 0, at_mj, &(&xi_b * cj.abs_offsets.transpose()));
        put(&mut out, n, n, &(DMatrix::identity(n, n) * m.beta));
        put(&mut out, n, at_i, &ci.h);
        put(&mut out, n, at_j, &cj.h);
        put(&mut out, n, at_mi, &(&ci.h * -0.5));
        put(&mut out, n, at_mj, &(&cj.h * -0.5));
        put(&mut out, at_i, at_i, &(diagonal(&m.e) * 2.0));
        put(&mut out, at_j, at_j, &(diagonal(&m.f) * 2.0));
        let (hi, hj) = (&ci.abs_offsets, &cj.abs_offsets);
        put(
            &mut out,
            at_mi,
            at_mi,
            &(diagonal(&m.e) / 2.0 - hi * hi.transpose() * m.xi),
        );
        put(&mut out, at_mi, at_mj, &(hi * hj.transpose() * -m.xi));
        put(
            &mut out,
            at_mj,
            at_mj,
            &(diagonal(&m.f) / 2.0 - hj * hj.transpose() * m.xi),
        );
        out
    }
}

/// Every inequality of the theorem, each as `matrix < 0`, named by its pair
/// (modes numbered from 1).
pub fn inequalities(
    model: &PwaModel,
    alpha: f64,
    point: &TheoremPoint,
) -> Vec<(String, DMatrix<f64>)> {
    let cells: Vec<Cell> = model.modes.iter().map(Cell::of).collect();
    let inputs = PairInputs {
        model,
        alpha,
        s: &point.s,
        r: &point.r,
    };
    let mut out = vec![("S > 0".to_string(), -point.s.clone())];
    for m in &point.pairs {
        let tag = format!("({},{})", m.i + 1, m.j + 1);
        let (ci, cj) = (&cells[m.i], &cells[m.j]);
        out.push((format!("E{tag} < 0"), diagonal(&m.e)));
        out.push((format!("F{tag} < 0"), diagonal(&m.f)));
        out.push((
            format!("beta{tag} < 0"),
            DMatrix::from_element(1, 1, m.beta),
        ));
        out.push((format!("xi{tag} < 0"), DMatrix::from_element(1, 1, m.xi)));
        out.push((format!("LMI (11){tag}"), lmi_11(ci, cj, m)));
        out.push((format!("LMI (12){tag}"), inputs.lmi_12(ci, cj, m)));
    }
    out
}

/// How the variables of one solve are laid out: S, then R unless K is
/// fixed (R = K S), then per pair E, F, beta, xi.
#[derive(Debug, Clone, Copy)]
enum Unknowns<'a> {
    Synthesis,
    FixedGain(&'a DMatrix<f64>),
}

impl Unknowns<'_> {
    fn multipliers_at(self, model: &PwaModel) -> usize {
        let n = model.n_states();
        match self {
            Unknowns::Synthesis => triangle(n) + model.n_inputs() * n,
            Unknowns::FixedGain(_) => triangle(n),
        }
    }

    fn count(self, model: &PwaModel) -> usize {
        let per_pair: usize = pairs(model)
            .iter()
            .map(|&(i, j)| model.modes[i].cell.len() + model.modes[j].cell.len() + 2)
            .sum();
        self.multipliers_at(model) + per_pair
    }

    fn decode(self, model: &PwaModel, x: &[f64]) -> TheoremPoint {
        let (n, m) = (model.n_states(), model.n_inputs());
        let s = symmetric(n, &x[..triangle(n)]);
        let r = match self {
            Unknowns::Synthesis => {
                DMatrix::from_row_slice(m, n, &x[triangle(n)..triangle(n) + m * n])
            }
            Unknowns::FixedGain(k) => k * &s,
        };
        let mut next = self.multipliers_at(model);
        let mut take = |count: usize| {
            let values = x[next..next + count].to_vec();
            next += count;
            values
        };
        let pairs = pairs(model)
            .into_iter()
            .map(|(i, j)| {
                let e = take(model.modes[i].cell.len());
                let f = take(model.modes[j].cell.len());
                let rest = take(2);
                PairMultipliers {
                    i,
                    j,
                    e,
                    f,
                    beta: rest[0],
                    xi: rest[1],
                }
            })
            .collect();
        TheoremPoint { s, r, pairs }
    }
}

fn problem<'a>(model: &'a PwaModel, alpha: f64, unknowns: Unknowns<'a>) -> Problem<'a> {
    // A pure feasibility problem in a box: the interior-point method ends
    // near the box's analytic centre, well inside every inequality.
    let n_vars = unknowns.count(model);
    let system = move |x: &[f64]| {
        inequalities(model, alpha, &unknowns.decode(model, x))
            .into_iter()
            .map(|(name, matrix)| Constraint {
                name,
                matrix,
                margin: MARGIN,
            })
            .collect()
    };
    Problem {
        n_vars,
        objective: vec![0.0; n_vars],
        system: Box::new(system),
        bound: Some(VARIABLE_BOUND),
    }
}

fn solve(
    model: &PwaModel,
    alpha: f64,
    unknowns: Unknowns,
    progress: &Progress,
) -> Result<TheoremOutcome, SdpError> {
    let solution = problem(model, alpha, unknowns).solve_reporting(progress)?;
    let point = unknowns.decode(model, &solution.x);
    Ok(TheoremOutcome { solution, point })
}

/// How large Theorem 4.1's problem is on a model: it grows with the
/// square of the modes, an LMI pair (11), (12) per pair of modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Size {
    pub modes: usize,
    pub pairs: usize,
    /// Every inequality: S > 0, and per pair (11), (12) and the signs of
    /// E, F, beta and xi.
    pub inequalities: usize,
    pub variables: usize,
}

impl Size {
    pub fn of(model: &PwaModel) -> Self {
        let pairs = model.modes.len() * model.modes.len();
        Self {
            modes: model.modes.len(),
            pairs,
            inequalities: 1 + 6 * pairs,
            variables: Unknowns::Synthesis.count(model),
        }
    }

    /// What a command says before it starts the solve.
    pub fn describe(&self) -> String {
        format!(
            "Theorem 4.1 on {} modes: LMIs (11) and (12) for each of {} mode pairs, {} \
             inequalities in {} variables",
            self.modes, self.pairs, self.inequalities, self.variables
        )
    }
}

/// Theorem 4.1: S, R and the multipliers; K = R S^{-1}.
pub fn synthesize(
    model: &PwaModel,
    alpha: f64,
    progress: &Progress,
) -> Result<TheoremOutcome, SdpError> {
    solve(model, alpha, Unknowns::Synthesis, progress)
}

/// Decides, by a phase-one solve, whether the synthesis LMIs are infeasible.
pub fn diagnose(model: &PwaModel, alpha: f64, progress: &Progress) -> Result<Verdict, SdpError> {
    problem(model, alpha, Unknowns::Synthesis).phase_one_reporting(progress)
}

/// The independent check: every matrix rebuilt with R = K S, each largest
/// eigenvalue negative.
pub fn check(model: &PwaModel, alpha: f64, k: &DMatrix<f64>, point: &TheoremPoint) -> CheckReport {
    let mut report = CheckReport::new();
    let r = k * &point.s;
    let scale = 1.0 + point.r.norm();
    if (&r - &point.r).norm() > 1e-6 * scale {
        let gap = (&r - &point.r).norm();
        report
            .violations
            .push(format!("R != K S: |R - K S| = {gap:e}"));
    }
    let rebuilt = TheoremPoint { r, ..point.clone() };
    for (name, matrix) in inequalities(model, alpha, &rebuilt) {
        report.negative(name, &matrix);
    }
    report
}

/// Whether LMIs (11) and (12) hold for a given K (R = K S, linear in S).
pub fn feasible_for_gain(
    model: &PwaModel,
    alpha: f64,
    k: &DMatrix<f64>,
    progress: &Progress,
) -> Result<(bool, TheoremOutcome), SdpError> {
    let outcome = solve(model, alpha, Unknowns::FixedGain(k), progress)?;
    let feasible = outcome.solution.solved() && check(model, alpha, k, &outcome.point).passed();
    Ok((feasible, outcome))
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem::{Plant, PlantParams};

    #[test]
    fn the_paper_s_model_file_gives_the_family_plant_s_theorem_gain() {
        let plant = Plant::new(PlantParams::PAPER);
        let family = synthesize(&PwaModel::of_plant(&plant), 1e-4, &Progress::silent()).unwrap();
        let model = PwaModel::parse(include_str!("../../models/paper.toml")).unwrap();
        let general = synthesize(&model, 1e-4, &Progress::silent()).unwrap();
        let (k_family, k_general) = (family.point.gain().unwrap(), general.point.gain().unwrap());
        assert_eq!(k_family, k_general, "the same matrices, the same solve");
        assert!(check(&model, 1e-4, &k_general, &general.point).passed());
    }

    #[test]
    fn a_two_hyperplane_cell_gives_blocks_of_its_size() {
        let model = PwaModel::parse(include_str!("../../models/chua.toml")).unwrap();
        let point =
            Unknowns::Synthesis.decode(&model, &vec![-1.0; Unknowns::Synthesis.count(&model)]);
        assert_eq!(point.pairs.len(), 9);
        let inner = point.pairs.iter().find(|p| p.i == 1 && p.j == 1).unwrap();
        assert_eq!((inner.e.len(), inner.f.len()), (2, 2));
        let lmis = inequalities(&model, 0.1, &point);
        let size = |name: &str| lmis.iter().find(|(n, _)| n == name).unwrap().1.nrows();
        assert_eq!(size("LMI (12)(2,2)"), 3 + 3 + 8);
        assert_eq!(size("LMI (12)(1,2)"), 3 + 3 + 6);
        assert_eq!(size("LMI (11)(2,1)"), 1 + 2 + 1);
        let whole = Size::of(&model);
        assert_eq!((whole.pairs, whole.inequalities), (9, lmis.len()));
        assert_eq!(whole.variables, Unknowns::Synthesis.count(&model));
    }
}
