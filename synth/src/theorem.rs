//! Theorem 4.1 of the paper: LMIs (11) and (12) for the four mode pairs, with
//! one common S and R, exactly as `docs/model.md` writes them (M_i = I,
//! |h_i||h_i|^T), and K = R S^{-1}.

use crate::certificate::{CheckReport, MARGIN, SYM4, row4, sym4, to_dmatrix};
use crate::sdp::{Constraint, Problem, SdpError, Solution, Verdict};
use nalgebra::{DMatrix, Matrix4, RowVector4, Vector4};
use serde::Serialize;
use tandem::{Gain, Mode, Plant};

/// The four (i, j) pairs: slave in mode i, master in mode j.
pub const PAIRS: [(Mode, Mode); 4] = [
    (Mode::Free, Mode::Free),
    (Mode::Free, Mode::Engaged),
    (Mode::Engaged, Mode::Free),
    (Mode::Engaged, Mode::Engaged),
];
/// Box bound on every decision variable: keeps the feasibility problem bounded.
pub const VARIABLE_BOUND: f64 = 1e6;
const PER_PAIR: usize = 4;

/// The multipliers of one pair (r_i = r_j = 1, so E and F are scalars).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PairMultipliers {
    pub i: u32,
    pub j: u32,
    #[serde(rename = "E")]
    pub e: f64,
    #[serde(rename = "F")]
    pub f: f64,
    pub beta: f64,
    pub xi: f64,
}

/// All variables of Theorem 4.1.
#[derive(Debug, Clone, PartialEq)]
pub struct TheoremPoint {
    pub s: Matrix4<f64>,
    pub r: RowVector4<f64>,
    pub pairs: [PairMultipliers; 4],
}

impl TheoremPoint {
    /// K = R S^{-1}.
    pub fn gain(&self) -> Option<Gain> {
        self.s.try_inverse().map(|inv| self.r * inv)
    }
}

fn multipliers(x: &[f64]) -> [PairMultipliers; 4] {
    std::array::from_fn(|p| {
        let (i, j) = PAIRS[p];
        let v = &x[p * PER_PAIR..(p + 1) * PER_PAIR];
        PairMultipliers {
            i: i.number(),
            j: j.number(),
            e: v[0],
            f: v[1],
            beta: v[2],
            xi: v[3],
        }
    })
}

/// LMI (11) for one pair.
pub fn lmi_11(plant: &Plant, m: &PairMultipliers, i: Mode, j: Mode) -> DMatrix<f64> {
    let hi = plant.cell(i).offset.abs();
    let hj = plant.cell(j).offset.abs();
    let mut out = DMatrix::zeros(3, 3);
    out[(0, 0)] = m.xi;
    out[(0, 1)] = m.xi * hi;
    out[(1, 0)] = m.xi * hi;
    out[(0, 2)] = m.xi * hj;
    out[(2, 0)] = m.xi * hj;
    out[(1, 1)] = m.e / 2.0;
    out[(2, 2)] = m.f / 2.0;
    out
}

/// Writes `block` at (row, col) and its transpose at (col, row).
fn put(out: &mut DMatrix<f64>, row: usize, col: usize, block: &DMatrix<f64>) {
    out.view_mut((row, col), block.shape()).copy_from(block);
    if row != col {
        out.view_mut((col, row), (block.ncols(), block.nrows()))
            .copy_from(&block.transpose());
    }
}

fn column(v: &Vector4<f64>) -> DMatrix<f64> {
    DMatrix::from_column_slice(4, 1, v.as_slice())
}

fn scalar(v: f64) -> DMatrix<f64> {
    DMatrix::from_element(1, 1, v)
}

/// LMI (12) for one pair; block rows sized n, n, r_i, r_j, r_i, r_j.
pub fn lmi_12(
    plant: &Plant,
    alpha: f64,
    s: &Matrix4<f64>,
    r: &RowVector4<f64>,
    m: &PairMultipliers,
    i: Mode,
    j: Mode,
) -> DMatrix<f64> {
    let a_i = plant.a(i);
    let b = plant.input_matrix();
    let a_ij = a_i - plant.a(j);
    let b_ij = plant.affine(i) - plant.affine(j);
    let (h_i, h_j) = (plant.cell(i).normal, plant.cell(j).normal);
    let (abs_hi, abs_hj) = (plant.cell(i).offset.abs(), plant.cell(j).offset.abs());
    let d = a_i * s + s * a_i.transpose() + b * r + r.transpose() * b.transpose() + s * alpha
        - b_ij * b_ij.transpose() * m.xi;
    let s_hi = s * h_i;
    let mut out = DMatrix::zeros(12, 12);
    put(&mut out, 0, 0, &to_dmatrix(&d));
    put(&mut out, 0, 4, &to_dmatrix(&a_ij));
    put(&mut out, 0, 8, &column(&s_hi));
    put(
        &mut out,
        0,
        10,
        &column(&(b_ij * (m.xi * abs_hi) - s_hi * 0.5)),
    );
    put(&mut out, 0, 11, &column(&(b_ij * (m.xi * abs_hj))));
    put(&mut out, 4, 4, &(DMatrix::identity(4, 4) * m.beta));
    put(&mut out, 4, 8, &column(&h_i));
    put(&mut out, 4, 9, &column(&h_j));
    put(&mut out, 4, 10, &column(&(h_i * -0.5)));
    put(&mut out, 4, 11, &column(&(h_j * -0.5)));
    put(&mut out, 8, 8, &scalar(2.0 * m.e));
    put(&mut out, 9, 9, &scalar(2.0 * m.f));
    put(
        &mut out,
        10,
        10,
        &scalar(m.e / 2.0 - m.xi * abs_hi * abs_hi),
    );
    put(&mut out, 10, 11, &scalar(-m.xi * abs_hi * abs_hj));
    put(
        &mut out,
        11,
        11,
        &scalar(m.f / 2.0 - m.xi * abs_hj * abs_hj),
    );
    out
}

/// Every inequality of the theorem, each as `matrix < 0`.
pub fn inequalities(
    plant: &Plant,
    alpha: f64,
    s: &Matrix4<f64>,
    r: &RowVector4<f64>,
    pairs: &[PairMultipliers; 4],
) -> Vec<(String, DMatrix<f64>)> {
    let mut out = vec![("S > 0".to_string(), -to_dmatrix(s))];
    for (p, m) in pairs.iter().enumerate() {
        let (i, j) = PAIRS[p];
        let tag = format!("({},{})", i.number(), j.number());
        out.push((format!("E{tag} < 0"), scalar(m.e)));
        out.push((format!("F{tag} < 0"), scalar(m.f)));
        out.push((format!("beta{tag} < 0"), scalar(m.beta)));
        out.push((format!("xi{tag} < 0"), scalar(m.xi)));
        out.push((format!("LMI (11){tag}"), lmi_11(plant, m, i, j)));
        out.push((
            format!("LMI (12){tag}"),
            lmi_12(plant, alpha, s, r, m, i, j),
        ));
    }
    out
}

/// The independent check: rebuilds every matrix with R = K S and checks its
/// largest eigenvalue is negative.
pub fn check(plant: &Plant, alpha: f64, k: &Gain, point: &TheoremPoint) -> CheckReport {
    let mut report = CheckReport::new();
    let r = k * point.s;
    let scale = 1.0 + point.r.norm();
    if (r - point.r).norm() > 1e-6 * scale {
        report
            .violations
            .push(format!("R != K S: |R - K S| = {:e}", (r - point.r).norm()));
    }
    for (name, m) in inequalities(plant, alpha, &point.s, &r, &point.pairs) {
        report.negative(name, &m);
    }
    report
}

/// How the variables of one solve are laid out.
#[derive(Debug, Clone, Copy)]
enum Unknowns {
    /// S, R and the multipliers: synthesis.
    Synthesis,
    /// S and the multipliers, with R = K S: feasibility of a fixed gain.
    FixedGain(Gain),
}

impl Unknowns {
    fn multipliers_at(self) -> usize {
        match self {
            Unknowns::Synthesis => SYM4 + 4,
            Unknowns::FixedGain(_) => SYM4,
        }
    }

    fn count(self) -> usize {
        self.multipliers_at() + PER_PAIR * PAIRS.len()
    }

    fn decode(self, x: &[f64]) -> TheoremPoint {
        let s = sym4(&x[..SYM4]);
        let r = match self {
            Unknowns::Synthesis => row4(&x[SYM4..SYM4 + 4]),
            Unknowns::FixedGain(k) => k * s,
        };
        TheoremPoint {
            s,
            r,
            pairs: multipliers(&x[self.multipliers_at()..]),
        }
    }
}

/// A solve of the theorem's LMIs and what came of it.
#[derive(Debug, Clone)]
pub struct TheoremOutcome {
    pub solution: Solution,
    pub point: TheoremPoint,
}

fn problem(plant: &Plant, alpha: f64, unknowns: Unknowns) -> Problem<'_> {
    // A pure feasibility problem in a box: the interior-point method ends
    // near the box's analytic centre, well inside every inequality.
    let n = unknowns.count();
    let system = move |x: &[f64]| {
        let p = unknowns.decode(x);
        inequalities(plant, alpha, &p.s, &p.r, &p.pairs)
            .into_iter()
            .map(|(name, matrix)| Constraint {
                name,
                matrix,
                margin: MARGIN,
            })
            .collect()
    };
    Problem {
        n_vars: n,
        objective: vec![0.0; n],
        system: Box::new(system),
        bound: Some(VARIABLE_BOUND),
    }
}

fn solve(plant: &Plant, alpha: f64, unknowns: Unknowns) -> Result<TheoremOutcome, SdpError> {
    let solution = problem(plant, alpha, unknowns).solve()?;
    let point = unknowns.decode(&solution.x);
    Ok(TheoremOutcome { solution, point })
}

/// Theorem 4.1: find S, R and multipliers; K = R S^{-1}.
pub fn synthesize(plant: &Plant, alpha: f64) -> Result<TheoremOutcome, SdpError> {
    solve(plant, alpha, Unknowns::Synthesis)
}

/// Decides, by a phase-one solve, whether the synthesis LMIs are infeasible.
pub fn diagnose(plant: &Plant, alpha: f64) -> Result<Verdict, SdpError> {
    problem(plant, alpha, Unknowns::Synthesis).phase_one()
}

/// Whether LMIs (11)(12) hold for a given K (R = K S, linear in S).
pub fn feasible_for_gain(
    plant: &Plant,
    alpha: f64,
    k: &Gain,
) -> Result<(bool, TheoremOutcome), SdpError> {
    let outcome = solve(plant, alpha, Unknowns::FixedGain(*k))?;
    let feasible = outcome.solution.solved() && check(plant, alpha, k, &outcome.point).passed();
    Ok((feasible, outcome))
}
