//! The incremental (polytopic) certificate of `docs/model.md`: since g has
//! slope in [0, 1], the error obeys a convex combination of A_1 + BK and
//! A_2 + BK at every instant, so one P > 0 with
//! (A_q + BK)^T P + P (A_q + BK) + 2 alpha P <= 0 for q = 1, 2 proves
//! |e(t)| <= sqrt(cond P) e^{-alpha t} |e(0)| for any master trajectory.

use crate::certificate::{CheckReport, MARGIN, SYM4, row4, sym4, to_dmatrix};
use crate::sdp::{Constraint, Problem, SdpError, Solution, Verdict};
use nalgebra::{DMatrix, Matrix4, RowVector4};
use tandem::{Gain, Mode, Plant};

/// S (or P) is kept within I <= S <= COND_BOUND I: the certificate's
/// overshoot factor sqrt(cond) stays at most 1e3, and the problem bounded.
pub const COND_BOUND: f64 = 1e6;
/// Relative tolerance of the decay-rate bisections.
pub const BISECTION_RELATIVE_TOLERANCE: f64 = 1e-4;

fn closed_loop(plant: &Plant, mode: Mode, k: &Gain) -> Matrix4<f64> {
    plant.a(mode) + plant.input_matrix() * k
}

fn scalar(v: f64) -> DMatrix<f64> {
    DMatrix::from_element(1, 1, v)
}

/// I <= X <= COND_BOUND I, as two `<= 0` constraints.
fn conditioning(name: &str, x: &Matrix4<f64>) -> [Constraint; 2] {
    let x = to_dmatrix(x);
    let identity = DMatrix::identity(4, 4);
    [
        Constraint {
            name: format!("{name} >= I"),
            matrix: &identity - &x,
            margin: 0.0,
        },
        Constraint {
            name: format!("{name} <= {COND_BOUND:e} I"),
            matrix: x - identity * COND_BOUND,
            margin: 0.0,
        },
    ]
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

/// `(A_q + BK)^T P + P (A_q + BK) + 2 alpha P`, the analysis form.
fn analysis_lmi(plant: &Plant, mode: Mode, alpha: f64, k: &Gain, p: &Matrix4<f64>) -> DMatrix<f64> {
    let a = closed_loop(plant, mode, k);
    to_dmatrix(&(a.transpose() * p + p * a + p * (2.0 * alpha)))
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

/// For a fixed alpha: S, R with the Lyapunov LMIs, conditioned S, and
/// |K| <= max_gain via [[mu, R], [R^T, I]] >= 0, mu <= max_gain^2.
/// Minimizes mu (the gain bound) so that no gain is larger than needed.
pub fn synthesize(
    plant: &Plant,
    alpha: f64,
    max_gain: Option<f64>,
) -> Result<Option<IncrementalOutcome>, SdpError> {
    let solution = problem(plant, alpha, max_gain).solve()?;
    if !solution.solved() {
        return Ok(None);
    }
    let s = sym4(&solution.x[..SYM4]);
    let r = row4(&solution.x[SYM4..SYM4 + 4]);
    let Some(k) = s.try_inverse().map(|inv| r * inv) else {
        return Ok(None);
    };
    let outcome = IncrementalOutcome {
        solution,
        alpha,
        s,
        r,
        k,
        max_gain,
    };
    Ok(check(plant, &outcome).passed().then_some(outcome))
}

/// Decides, by a phase-one solve, whether the synthesis LMIs are infeasible.
pub fn diagnose(plant: &Plant, alpha: f64, max_gain: Option<f64>) -> Result<Verdict, SdpError> {
    problem(plant, alpha, max_gain).phase_one()
}

fn problem(plant: &Plant, alpha: f64, max_gain: Option<f64>) -> Problem<'_> {
    let n = SYM4 + 4 + 1;
    let system = move |x: &[f64]| {
        let s = sym4(&x[..SYM4]);
        let r = row4(&x[SYM4..SYM4 + 4]);
        let mu = x[SYM4 + 4];
        let mut out: Vec<Constraint> = Mode::ALL
            .iter()
            .map(|&mode| Constraint {
                name: format!("Lyapunov mode {}", mode.number()),
                matrix: synthesis_lmi(plant, mode, alpha, &s, &r),
                margin: MARGIN,
            })
            .collect();
        out.extend(conditioning("S", &s));
        let mut gain_block = DMatrix::identity(5, 5);
        gain_block[(0, 0)] = mu;
        for i in 0..4 {
            gain_block[(0, i + 1)] = r[i];
            gain_block[(i + 1, 0)] = r[i];
        }
        out.push(Constraint {
            name: "[[mu, R], [R^T, I]] >= 0".into(),
            matrix: -gain_block,
            margin: 0.0,
        });
        if let Some(g) = max_gain {
            out.push(Constraint {
                name: "mu <= max_gain^2".into(),
                matrix: scalar(mu - g * g),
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

/// The independent check: S > 0, and for both modes
/// (A_q + BK) S + S (A_q + BK)^T + 2 alpha S < 0 (congruent to the P form
/// with P = S^{-1}), and the gain bound.
pub fn check(plant: &Plant, outcome: &IncrementalOutcome) -> CheckReport {
    let mut report = CheckReport::new();
    report.negative("S > 0", &-to_dmatrix(&outcome.s));
    for mode in Mode::ALL {
        let a = closed_loop(plant, mode, &outcome.k);
        let m = a * outcome.s + outcome.s * a.transpose() + outcome.s * (2.0 * outcome.alpha);
        report.negative(format!("Lyapunov mode {}", mode.number()), &to_dmatrix(&m));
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

/// Bisection for the largest alpha for which `feasible(alpha)` holds, from
/// `lo` (known feasible) up; `hi` doubles until infeasible first.
fn bisect_largest<T>(
    mut feasible: impl FnMut(f64) -> Result<Option<T>, SdpError>,
    start: f64,
    ceiling: f64,
) -> Result<Option<(f64, T)>, SdpError> {
    let mut best = match feasible(start)? {
        Some(found) => (start, found),
        None => return Ok(None),
    };
    let mut hi = (start * 2.0).max(1e-3).min(ceiling);
    while hi < ceiling {
        match feasible(hi)? {
            Some(found) => {
                best = (hi, found);
                hi = (hi * 2.0).min(ceiling);
            }
            None => break,
        }
    }
    if hi >= ceiling
        && let Some(found) = feasible(ceiling)?
    {
        return Ok(Some((ceiling, found)));
    }
    let mut lo = best.0;
    while hi - lo > BISECTION_RELATIVE_TOLERANCE * lo.max(1e-12) {
        let mid = 0.5 * (lo + hi);
        match feasible(mid)? {
            Some(found) => {
                best = (mid, found);
                lo = mid;
            }
            None => hi = mid,
        }
    }
    Ok(Some(best))
}

/// The largest certified decay rate under a gain bound, and its gain.
pub fn maximize_decay(
    plant: &Plant,
    max_gain: f64,
) -> Result<Option<IncrementalOutcome>, SdpError> {
    let found = bisect_largest(|alpha| synthesize(plant, alpha, Some(max_gain)), 0.0, 1e4)?;
    Ok(found.map(|(_, outcome)| outcome))
}

/// Whether P with I <= P <= COND_BOUND I certifies `k` at decay rate `alpha`.
pub fn certifies(plant: &Plant, k: &Gain, alpha: f64) -> Result<Option<Matrix4<f64>>, SdpError> {
    certifies_all(std::slice::from_ref(plant), k, alpha)
}

/// Whether one P, I <= P <= COND_BOUND I, certifies `k` at rate `alpha`
/// for every plant given (a box's vertices) and both modes.
pub fn certifies_all(
    plants: &[Plant],
    k: &Gain,
    alpha: f64,
) -> Result<Option<Matrix4<f64>>, SdpError> {
    let system = move |x: &[f64]| {
        let p = sym4(x);
        let mut out: Vec<Constraint> = lyapunov_blocks(plants, k, alpha, &p)
            .into_iter()
            .map(|(name, matrix)| Constraint {
                name,
                matrix,
                margin: MARGIN,
            })
            .collect();
        out.extend(conditioning("P", &p));
        out
    };
    let solution = Problem {
        n_vars: SYM4,
        objective: vec![0.0; SYM4],
        system: Box::new(system),
        bound: None,
    }
    .solve()?;
    if !solution.solved() {
        return Ok(None);
    }
    let p = sym4(&solution.x);
    Ok(check_over(plants, k, alpha, &p).passed().then_some(p))
}

/// The analysis LMI of every plant and mode, named by both.
fn lyapunov_blocks(
    plants: &[Plant],
    k: &Gain,
    alpha: f64,
    p: &Matrix4<f64>,
) -> Vec<(String, DMatrix<f64>)> {
    plants
        .iter()
        .enumerate()
        .flat_map(|(vertex, plant)| {
            Mode::ALL.iter().map(move |&mode| {
                let name = if plants.len() == 1 {
                    format!("Lyapunov mode {}", mode.number())
                } else {
                    format!("Lyapunov vertex {vertex} mode {}", mode.number())
                };
                (name, analysis_lmi(plant, mode, alpha, k, p))
            })
        })
        .collect()
}

/// The independent check of a P: positive, and every plant's and mode's
/// LMI negative, each eigenvalue computed by nalgebra alone.
pub fn check_over(plants: &[Plant], k: &Gain, alpha: f64, p: &Matrix4<f64>) -> CheckReport {
    let mut report = CheckReport::new();
    report.negative("P > 0", &-to_dmatrix(p));
    for (name, matrix) in lyapunov_blocks(plants, k, alpha, p) {
        report.negative(&name, &matrix);
    }
    report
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
    let abscissa = plants
        .iter()
        .flat_map(|plant| crate::certificate::spectral_abscissae(plant, k))
        .fold(f64::NEG_INFINITY, f64::max);
    if abscissa >= 0.0 {
        return Ok(None);
    }
    // No quadratic certificate can beat the slowest eigenvalue.
    bisect_largest(|alpha| certifies_all(plants, k, alpha), 0.0, -abscissa)
}
