//! The incremental (polytopic) certificate of `docs/model.md`: since g has
//! slope in [0, 1], the error obeys a convex combination of A_1 + BK and
//! A_2 + BK at every instant, so one P > 0 with
//! (A_q + BK)^T P + P (A_q + BK) + 2 alpha P <= 0 for q = 1, 2 proves
//! |e(t)| <= sqrt(cond P) e^{-alpha t} |e(0)| for any master trajectory.

use crate::bisection::bisect_largest;
use crate::certificate::{CheckReport, MARGIN, SYM4, row4, sym4, to_dmatrix};
use crate::pwa::Refusal;
use crate::sdp::{Constraint, Problem, SdpError, Solution, Verdict};
use nalgebra::{DMatrix, Matrix4, RowVector4};
use tandem::pwa::PwaModel;
use tandem::{Gain, Mode, Plant};

fn closed_loop(plant: &Plant, mode: Mode, k: &Gain) -> Matrix4<f64> {
    plant.a(mode) + plant.input_matrix() * k
}

fn scalar(v: f64) -> DMatrix<f64> {
    DMatrix::from_element(1, 1, v)
}

/// I <= X <= COND_BOUND I, as two `<= 0` constraints.
fn conditioning(name: &str, x: &Matrix4<f64>) -> [Constraint; 2] {
    crate::pwa::conditioning(name, &to_dmatrix(x))
}

/// `A_q S + S A_q^T + B R + R^T B^T + 2 alpha S`, the synthesis form.
fn synthesis_lmi(
    plant: &Plant,
    mode: Mode,
    alpha: f64,
    s: &Matrix4<f64>,
    r: &RowVector4<f64>,
) -> DMatrix<f64> {
    let a = plant.a(mode);
    let b = plant.input_matrix();
    to_dmatrix(
        &(a * s + s * a.transpose() + b * r + r.transpose() * b.transpose() + s * (2.0 * alpha)),
    )
}

pub use crate::pwa::GainBoundForm;

/// The bound's block as the family's output names it (its K is 1 x 4, so
/// t I is t).
pub fn form_name(form: GainBoundForm) -> &'static str {
    match form {
        GainBoundForm::ThroughS => "[[t, R], [R^T, S]] >= 0",
        GainBoundForm::ThroughIdentity => "[[mu, R], [R^T, I]] >= 0",
    }
}

/// A solved incremental certificate.
#[derive(Debug, Clone)]
pub struct IncrementalOutcome {
    pub solution: Solution,
    pub alpha: f64,
    pub s: Matrix4<f64>,
    pub r: RowVector4<f64>,
    pub k: Gain,
    pub max_gain: Option<f64>,
}

/// What the synthesis is asked for: one K for every plant given (the
/// nominal one, or a box's vertices) at decay rate `alpha`.
#[derive(Debug, Clone, Copy)]
pub struct Synthesis<'a> {
    pub plants: &'a [Plant],
    pub max_gain: Option<f64>,
    pub form: GainBoundForm,
}

impl<'a> Synthesis<'a> {
    /// One plant, the default gain-bound form.
    pub fn nominal(plant: &'a Plant, max_gain: Option<f64>) -> Self {
        Self {
            plants: std::slice::from_ref(plant),
            max_gain,
            form: GainBoundForm::ThroughS,
        }
    }

    /// S, R with the Lyapunov LMIs at every plant and mode, conditioned S,
    /// and the gain bound; minimizes the bound's t (or mu) so that no gain
    /// is larger than needed. None unless the independent check passes.
    pub fn at(&self, alpha: f64) -> Result<Option<IncrementalOutcome>, SdpError> {
        let problem = self.problem(alpha);
        let solution = problem.solve()?;
        if let Some(outcome) = self.checked(alpha, solution) {
            return Ok(Some(outcome));
        }
        // The optimum sits on the boundary, where the solver may stall or
        // its point miss the strict margin: any strictly feasible point
        // certifies alpha as well.
        let (_, interior) = problem.phase_one_point()?;
        Ok(interior.and_then(|solution| self.checked(alpha, solution)))
    }

    /// The gain of a solver's point, if that point passes the check.
    fn checked(&self, alpha: f64, solution: Solution) -> Option<IncrementalOutcome> {
        if !solution.solved() {
            return None;
        }
        let s = sym4(&solution.x[..SYM4]);
        let r = row4(&solution.x[SYM4..SYM4 + 4]);
        let k = r * s.try_inverse()?;
        let outcome = IncrementalOutcome {
            solution,
            alpha,
            s,
            r,
            k,
            max_gain: self.max_gain,
        };
        check_over_plants(self.plants, &outcome)
            .passed()
            .then_some(outcome)
    }

    /// Decides, by a phase-one solve, whether the LMIs are infeasible.
    pub fn diagnose(&self, alpha: f64) -> Result<Verdict, SdpError> {
        self.problem(alpha).phase_one()
    }

    /// The largest certified decay rate under the gain bound, and its gain.
    pub fn maximize_decay(&self) -> Result<Option<IncrementalOutcome>, SdpError> {
        let found = bisect_largest(|alpha| self.at(alpha), 0.0, 1e4)?;
        Ok(found.map(|(_, outcome)| outcome))
    }

    fn problem(&self, alpha: f64) -> Problem<'a> {
        let n = SYM4 + 4 + 1;
        let Synthesis {
            plants,
            max_gain,
            form,
        } = *self;
        let system = move |x: &[f64]| {
            let s = sym4(&x[..SYM4]);
            let r = row4(&x[SYM4..SYM4 + 4]);
            let t = x[SYM4 + 4];
            let mut out = synthesis_blocks(plants, alpha, &s, &r);
            out.extend(conditioning("S", &s));
            out.push(gain_block(form, t, &r, &s));
            if let Some(g) = max_gain {
                out.push(Constraint {
                    name: "t <= max_gain^2".into(),
                    matrix: scalar(t - g * g),
                    margin: 0.0,
                });
            }
            out
        };
        let mut objective = vec![0.0; n];
        objective[n - 1] = 1.0;
        Problem {
            n_vars: n,
            objective,
            system: Box::new(system),
            bound: None,
        }
    }
}

/// The synthesis LMI of every plant and mode, named by both.
fn synthesis_blocks(
    plants: &[Plant],
    alpha: f64,
    s: &Matrix4<f64>,
    r: &RowVector4<f64>,
) -> Vec<Constraint> {
    let one = plants.len() == 1;
    plants
        .iter()
        .enumerate()
        .flat_map(|(vertex, plant)| {
            Mode::ALL.iter().map(move |&mode| Constraint {
                name: block_name(one, vertex, mode),
                matrix: synthesis_lmi(plant, mode, alpha, s, r),
                margin: MARGIN,
            })
        })
        .collect()
}

fn block_name(one: bool, vertex: usize, mode: Mode) -> String {
    if one {
        format!("Lyapunov mode {}", mode.number())
    } else {
        format!("Lyapunov vertex {vertex} mode {}", mode.number())
    }
}

/// The gain bound's block, `<= 0` form: [[t, R], [R^T, S or I]] >= 0.
fn gain_block(form: GainBoundForm, t: f64, r: &RowVector4<f64>, s: &Matrix4<f64>) -> Constraint {
    let mut block = DMatrix::identity(5, 5);
    if form == GainBoundForm::ThroughS {
        block.view_mut((1, 1), (4, 4)).copy_from(s);
    }
    block[(0, 0)] = t;
    for i in 0..4 {
        block[(0, i + 1)] = r[i];
        block[(i + 1, 0)] = r[i];
    }
    Constraint {
        name: form_name(form).into(),
        matrix: -block,
        margin: 0.0,
    }
}

/// For a fixed alpha, the nominal plant: see [`Synthesis::at`].
pub fn synthesize(
    plant: &Plant,
    alpha: f64,
    max_gain: Option<f64>,
) -> Result<Option<IncrementalOutcome>, SdpError> {
    Synthesis::nominal(plant, max_gain).at(alpha)
}

/// Decides, by a phase-one solve, whether the synthesis LMIs are infeasible.
pub fn diagnose(plant: &Plant, alpha: f64, max_gain: Option<f64>) -> Result<Verdict, SdpError> {
    Synthesis::nominal(plant, max_gain).diagnose(alpha)
}

/// The independent check: S > 0, and for both modes
/// (A_q + BK) S + S (A_q + BK)^T + 2 alpha S < 0 (congruent to the P form
/// with P = S^{-1}), and the gain bound.
pub fn check(plant: &Plant, outcome: &IncrementalOutcome) -> CheckReport {
    check_over_plants(std::slice::from_ref(plant), outcome)
}

/// As [`check`], at every plant given.
pub fn check_over_plants(plants: &[Plant], outcome: &IncrementalOutcome) -> CheckReport {
    let mut report = CheckReport::new();
    report.negative("S > 0", &-to_dmatrix(&outcome.s));
    let one = plants.len() == 1;
    for (vertex, plant) in plants.iter().enumerate() {
        for mode in Mode::ALL {
            let a = closed_loop(plant, mode, &outcome.k);
            let m = a * outcome.s + outcome.s * a.transpose() + outcome.s * (2.0 * outcome.alpha);
            report.negative(block_name(one, vertex, mode), &to_dmatrix(&m));
        }
    }
    if let Some(g) = outcome.max_gain {
        let norm = outcome.k.norm();
        if norm > g * (1.0 + 1e-6) {
            report
                .violations
                .push(format!("|K| = {norm} exceeds the bound {g}"));
        }
    }
    report
}

/// The largest certified decay rate under a gain bound, and its gain.
pub fn maximize_decay(
    plant: &Plant,
    max_gain: f64,
) -> Result<Option<IncrementalOutcome>, SdpError> {
    Synthesis::nominal(plant, Some(max_gain)).maximize_decay()
}

/// The family's plants as models: the incremental certificate has one
/// implementation ([`crate::pwa`]), and these are its family's entries.
fn models(plants: &[Plant]) -> Vec<PwaModel> {
    plants.iter().map(PwaModel::of_plant).collect()
}

fn gain_row(k: &Gain) -> DMatrix<f64> {
    DMatrix::from_row_slice(1, 4, k.as_slice())
}

/// The largest decay rate a common quadratic P certifies for this gain
/// (bisection to 1e-4 relative), with its P; None if not even alpha = 0.
pub fn certified_decay_rate(
    plant: &Plant,
    k: &Gain,
) -> Result<Option<(f64, Matrix4<f64>)>, SdpError> {
    certified_decay_rate_over(std::slice::from_ref(plant), k)
}

/// As [`certified_decay_rate`], with one P for every plant given.
pub fn certified_decay_rate_over(
    plants: &[Plant],
    k: &Gain,
) -> Result<Option<(f64, Matrix4<f64>)>, SdpError> {
    match crate::pwa::certified_decay_rate_over(&models(plants), &gain_row(k)) {
        Ok(found) => Ok(found.map(|(rate, p)| (rate, Matrix4::from_fn(|i, j| p[(i, j)])))),
        Err(Refusal::Solver(e)) => Err(e),
        // The family's field is continuous across p2 = d2 and K is 1 x 4.
        Err(refused) => Err(SdpError::Setup(refused.to_string())),
    }
}

/// The independent check of a P at every plant and mode, by nalgebra.
pub fn check_over(plants: &[Plant], k: &Gain, alpha: f64, p: &Matrix4<f64>) -> CheckReport {
    crate::pwa::check_over(&models(plants), &gain_row(k), alpha, &to_dmatrix(p))
}
