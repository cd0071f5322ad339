//! The incremental certificate and its synthesis for any piecewise-affine
//! model (`tandem::pwa`, docs/model.md "Any PWA pair"): with a field that is
//! continuous across every shared boundary, f(y) - f(x) = M e with M in the
//! convex hull of the A_q, so one P > 0 with
//! (A_q + BK)^T P + P (A_q + BK) + 2 alpha P <= 0 for every mode q certifies
//! |e(t)| <= sqrt(cond P) e^{-alpha t} |e(0)|. K is m x n.

use crate::bisection::{COND_BOUND, bisect_largest};
use crate::certificate_check::{CheckReport, MARGIN, symmetric, triangle};
use crate::sdp::{Constraint, Problem, SdpError, Solution};
use nalgebra::DMatrix;
use tandem::pwa::{Continuity, PwaMode, PwaModel};

/// Why a model gets no incremental certificate at all.
#[derive(Debug, thiserror::Error)]
pub enum Refusal {
    #[error(
        "the field of {model} jumps across {boundary} (modes {first:?} and {second:?}): \
         the incremental certificate needs it continuous there"
    )]
    Discontinuous {
        model: String,
        first: String,
        second: String,
        boundary: String,
    },
    #[error("K is {rows}x{cols}; {model} needs {m}x{n} (inputs x states)")]
    GainShape {
        model: String,
        rows: usize,
        cols: usize,
        m: usize,
        n: usize,
    },
    #[error(transparent)]
    Solver(#[from] SdpError),
}

/// How the synthesis keeps |K| <= G (docs/synthesis.md, "Two forms of the
/// gain bound"). Both are convex in (S, R); they differ in what they cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GainBoundForm {
    /// [[t I, R], [R^T, S]] >= 0, t <= G^2: K S K^T <= G^2 I, and with
    /// S >= I |K| <= G. It bounds K itself.
    ThroughS,
    /// [[t I, R], [R^T, I]] >= 0, t <= G^2: |R| = |K S| <= G, and with
    /// S >= I |K| <= G. It bounds K S, so it also penalizes a large S.
    ThroughIdentity,
}

impl GainBoundForm {
    pub const ALL: [GainBoundForm; 2] = [GainBoundForm::ThroughS, GainBoundForm::ThroughIdentity];

    pub fn name(self) -> &'static str {
        match self {
            GainBoundForm::ThroughS => "[[t I, R], [R^T, S]] >= 0",
            GainBoundForm::ThroughIdentity => "[[t I, R], [R^T, I]] >= 0",
        }
    }
}

/// The bound a synthesis keeps |K| under, and how it imposes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainBound {
    /// None: no bound, only the smallest K the form's t allows.
    pub max_gain: Option<f64>,
    pub form: GainBoundForm,
}

impl GainBound {
    /// The default form, measured less conservative.
    pub fn through_s(max_gain: f64) -> Self {
        Self {
            max_gain: Some(max_gain),
            form: GainBoundForm::ThroughS,
        }
    }
}

/// A certified synthesis: the gain, its rate and the solver's account.
#[derive(Debug, Clone)]
pub struct Synthesized {
    pub k: DMatrix<f64>,
    pub alpha: f64,
    pub s: DMatrix<f64>,
    pub solution: Solution,
}

fn require_continuous(model: &PwaModel) -> Result<(), Refusal> {
    match model.continuity() {
        Continuity::Continuous => Ok(()),
        Continuity::Jumps { modes, boundary } => Err(Refusal::Discontinuous {
            model: model.name.clone(),
            first: modes.0,
            second: modes.1,
            boundary,
        }),
    }
}

/// I <= X <= COND_BOUND I, as two `<= 0` constraints, for any size.
pub(crate) fn conditioning(name: &str, x: &DMatrix<f64>) -> [Constraint; 2] {
    let identity = DMatrix::identity(x.nrows(), x.ncols());
    [
        Constraint {
            name: format!("{name} >= I"),
            matrix: &identity - x,
            margin: 0.0,
        },
        Constraint {
            name: format!("{name} <= {COND_BOUND:e} I"),
            matrix: x - identity * COND_BOUND,
            margin: 0.0,
        },
    ]
}

/// Every mode of every model (one, or a box's vertices) with its name:
/// `mode free`, or `vertex 3 mode free`.
fn named_modes(models: &[PwaModel]) -> impl Iterator<Item = (String, &PwaModel, &PwaMode)> {
    let many = models.len() > 1;
    models.iter().enumerate().flat_map(move |(v, model)| {
        model.modes.iter().map(move |mode| {
            let name = match many {
                true => format!("vertex {v} mode {}", mode.name),
                false => format!("mode {}", mode.name),
            };
            (name, model, mode)
        })
    })
}

/// `(A_q + BK)^T P + P (A_q + BK) + 2 alpha P` of every mode, named by it.
fn lyapunov_blocks(
    models: &[PwaModel],
    k: &DMatrix<f64>,
    alpha: f64,
    p: &DMatrix<f64>,
) -> Vec<(String, DMatrix<f64>)> {
    named_modes(models)
        .map(|(name, model, mode)| {
            let a = &mode.a + &model.input_matrix * k;
            let m = a.transpose() * p + p * &a + p * (2.0 * alpha);
            (format!("Lyapunov {name}"), m)
        })
        .collect()
}

/// The independent check of a P for `k` at `alpha`, by nalgebra alone.
pub fn check(model: &PwaModel, k: &DMatrix<f64>, alpha: f64, p: &DMatrix<f64>) -> CheckReport {
    check_over(std::slice::from_ref(model), k, alpha, p)
}

/// [`check`] at every model of `models` (a box's vertices) with one P.
pub fn check_over(
    models: &[PwaModel],
    k: &DMatrix<f64>,
    alpha: f64,
    p: &DMatrix<f64>,
) -> CheckReport {
    let mut report = CheckReport::new();
    report.negative("P > 0", &-p);
    for (name, matrix) in lyapunov_blocks(models, k, alpha, p) {
        report.negative(name, &matrix);
    }
    report
}

/// Whether one P, I <= P <= COND_BOUND I, certifies `k` at `alpha`.
fn certifies(
    models: &[PwaModel],
    k: &DMatrix<f64>,
    alpha: f64,
) -> Result<Option<DMatrix<f64>>, SdpError> {
    let n = models[0].n_states();
    let system = move |x: &[f64]| {
        let p = symmetric(n, x);
        let mut out: Vec<Constraint> = lyapunov_blocks(models, k, alpha, &p)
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
        n_vars: triangle(n),
        objective: vec![0.0; triangle(n)],
        system: Box::new(system),
        bound: None,
    }
    .solve()?;
    if !solution.solved() {
        return Ok(None);
    }
    let p = symmetric(n, &solution.x);
    Ok(check_over(models, k, alpha, &p).passed().then_some(p))
}

/// Per mode, the largest real part of the eigenvalues of A_q + BK.
pub fn spectral_abscissae(model: &PwaModel, k: &DMatrix<f64>) -> Vec<f64> {
    model
        .modes
        .iter()
        .map(|mode| {
            let a = &mode.a + &model.input_matrix * k;
            a.complex_eigenvalues()
                .iter()
                .map(|e| e.re)
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect()
}

/// The largest decay rate one quadratic P certifies for `k` (bisection to
/// 1e-4 relative), with its P; None if not even at rate 0.
pub fn certified_decay_rate(
    model: &PwaModel,
    k: &DMatrix<f64>,
) -> Result<Option<(f64, DMatrix<f64>)>, Refusal> {
    certified_decay_rate_over(std::slice::from_ref(model), k)
}

/// The largest rate one P certifies at every model of `models` (a box's
/// vertices: then for every model in the box, docs/synthesis.md).
pub fn certified_decay_rate_over(
    models: &[PwaModel],
    k: &DMatrix<f64>,
) -> Result<Option<(f64, DMatrix<f64>)>, Refusal> {
    models.iter().try_for_each(require_continuous)?;
    let model = &models[0];
    let (m, n) = (model.n_inputs(), model.n_states());
    if k.shape() != (m, n) {
        return Err(Refusal::GainShape {
            model: model.name.clone(),
            rows: k.nrows(),
            cols: k.ncols(),
            m,
            n,
        });
    }
    let abscissa = models
        .iter()
        .flat_map(|model| spectral_abscissae(model, k))
        .fold(f64::NEG_INFINITY, f64::max);
    if abscissa >= 0.0 {
        return Ok(None);
    }
    // No quadratic certificate can beat the slowest eigenvalue.
    Ok(bisect_largest(
        |alpha| certifies(models, k, alpha),
        0.0,
        -abscissa,
    )?)
}

/// The gain certified fastest under |K| <= `max_gain`: S = P^{-1}, R = K S,
/// A_q S + S A_q^T + B R + R^T B^T + 2 alpha S < 0 for every mode,
/// [[t I, R], [R^T, S]] >= 0 with t <= max_gain^2, bisected on alpha.
pub fn maximize_decay(model: &PwaModel, max_gain: f64) -> Result<Option<Synthesized>, Refusal> {
    maximize_decay_over(std::slice::from_ref(model), GainBound::through_s(max_gain))
}

/// The gain certified fastest at every model of `models` with one S: for
/// a box's vertices, the robust synthesis.
pub fn maximize_decay_over(
    models: &[PwaModel],
    bound: GainBound,
) -> Result<Option<Synthesized>, Refusal> {
    models.iter().try_for_each(require_continuous)?;
    let found = bisect_largest(|alpha| synthesize_over_at(models, bound, alpha), 0.0, 1e4)?;
    Ok(found.map(|(_, synthesized)| synthesized))
}

/// The synthesis at one `alpha`, if the solver's point passes the check.
pub fn synthesize_at(
    model: &PwaModel,
    max_gain: f64,
    alpha: f64,
) -> Result<Option<Synthesized>, SdpError> {
    synthesize_over_at(
        std::slice::from_ref(model),
        GainBound::through_s(max_gain),
        alpha,
    )
}

/// [`synthesize_at`] with one S and R at every model of `models`.
pub fn synthesize_over_at(
    models: &[PwaModel],
    bound: GainBound,
    alpha: f64,
) -> Result<Option<Synthesized>, SdpError> {
    let max_gain = bound.max_gain;
    let (m, n) = (models[0].n_inputs(), models[0].n_states());
    let vars = triangle(n) + m * n + 1;
    let split = move |x: &[f64]| {
        let s = symmetric(n, &x[..triangle(n)]);
        let r = DMatrix::from_row_slice(m, n, &x[triangle(n)..triangle(n) + m * n]);
        (s, r, x[vars - 1])
    };
    let system = move |x: &[f64]| {
        let (s, r, t) = split(x);
        let mut out: Vec<Constraint> = named_modes(models)
            .map(|(name, model, mode)| {
                let b = &model.input_matrix;
                Constraint {
                    name: format!("synthesis {name}"),
                    matrix: &mode.a * &s
                        + &s * mode.a.transpose()
                        + b * &r
                        + r.transpose() * b.transpose()
                        + &s * (2.0 * alpha),
                    margin: MARGIN,
                }
            })
            .collect();
        out.extend(conditioning("S", &s));
        out.push(gain_bound(bound.form, t, &r, &s));
        if let Some(g) = max_gain {
            out.push(Constraint {
                name: "t <= max_gain^2".into(),
                matrix: DMatrix::from_element(1, 1, t - g * g),
                margin: 0.0,
            });
        }
        out
    };
    let mut objective = vec![0.0; vars];
    objective[vars - 1] = 1.0;
    let problem = Problem {
        n_vars: vars,
        objective,
        system: Box::new(system),
        bound: None,
    };
    let checked = |solution: &Solution, own_p: bool| {
        let (s, r, _) = split(&solution.x);
        accepted(models, max_gain, alpha, solution, s, r, own_p)
    };
    let optimum = problem.solve()?;
    if let Some(found) = checked(&optimum, false)? {
        return Ok(Some(found));
    }
    // The optimum sits on the boundary, where the solver may stall or its
    // point miss the strict margin: any strictly feasible point certifies
    // alpha as well; failing both, either point's gain with a P of its own.
    let (_, interior) = problem.phase_one_point()?;
    if let Some(found) = interior
        .as_ref()
        .map(|i| checked(i, false))
        .transpose()?
        .flatten()
    {
        return Ok(Some(found));
    }
    if let Some(found) = checked(&optimum, true)? {
        return Ok(Some(found));
    }
    Ok(interior.map(|i| checked(&i, true)).transpose()?.flatten())
}

/// The gain of a solver's point, if the point certifies it: K = R S^-1
/// within the bound, and the S-form LMIs hold at K (congruent to the
/// P-form with P = S^-1); with `own_p`, the P-form ones with P = S^-1 or
/// with a P of its own.
fn accepted(
    models: &[PwaModel],
    max_gain: Option<f64>,
    alpha: f64,
    solution: &Solution,
    s: DMatrix<f64>,
    r: DMatrix<f64>,
    own_p: bool,
) -> Result<Option<Synthesized>, SdpError> {
    if !solution.solved() {
        return Ok(None);
    }
    let Some(k) = s.clone().try_inverse().map(|inverse| &r * inverse) else {
        return Ok(None);
    };
    // The bound the LMI gives is on K's largest singular value (the
    // Frobenius norm, larger with more than one input, would refuse gains
    // the LMI certifies within it).
    if max_gain.is_some_and(|g| spectral_norm(&k) > g * (1.0 + 1e-6)) {
        return Ok(None);
    }
    // Where S is ill-conditioned (the chain's spans 1 to 1e6) P = S^{-1}
    // meets the P-form inequality only to round-off: the gain then gets a
    // P of its own.
    let certified = match own_p {
        false => check_s_form(models, &k, alpha, &s).passed(),
        true => {
            let p = s.clone().try_inverse().unwrap_or_else(|| s.clone());
            check_over(models, &k, alpha, &p).passed() || certifies(models, &k, alpha)?.is_some()
        }
    };
    Ok(certified.then(|| Synthesized {
        k,
        alpha,
        s,
        solution: solution.clone(),
    }))
}

/// S > 0 and (A_q + BK) S + S (A_q + BK)^T + 2 alpha S < 0 at every mode
/// of every model, by nalgebra alone.
pub fn check_s_form(
    models: &[PwaModel],
    k: &DMatrix<f64>,
    alpha: f64,
    s: &DMatrix<f64>,
) -> CheckReport {
    let mut report = CheckReport::new();
    report.negative("S > 0", &-s);
    for (name, model, mode) in named_modes(models) {
        let a = &mode.a + &model.input_matrix * k;
        let m = &a * s + s * a.transpose() + s * (2.0 * alpha);
        report.negative(format!("Lyapunov {name}"), &m);
    }
    report
}

/// K's largest singular value: what [[t I, R], [R^T, S]] >= 0 bounds.
pub fn spectral_norm(k: &DMatrix<f64>) -> f64 {
    k.singular_values().max()
}

/// [[t I_m, R], [R^T, S or I]] >= 0, in `<= 0` form: with S >= I the
/// spectral norm of K is at most sqrt(t) either way.
fn gain_bound(form: GainBoundForm, t: f64, r: &DMatrix<f64>, s: &DMatrix<f64>) -> Constraint {
    let (m, n) = r.shape();
    let mut block = DMatrix::zeros(m + n, m + n);
    block.view_mut((0, 0), (m, m)).fill_with_identity();
    block.view_mut((0, 0), (m, m)).scale_mut(t);
    block.view_mut((0, m), (m, n)).copy_from(r);
    block.view_mut((m, 0), (n, m)).copy_from(&r.transpose());
    match form {
        GainBoundForm::ThroughS => block.view_mut((m, m), (n, n)).copy_from(s),
        GainBoundForm::ThroughIdentity => block.view_mut((m, m), (n, n)).fill_with_identity(),
    }
    Constraint {
        name: form.name().into(),
        matrix: -block,
        margin: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem::gains::K_PAPER;
    use tandem::{Plant, PlantParams};

    fn chua() -> PwaModel {
        PwaModel::parse(include_str!("../../models/chua.toml")).unwrap()
    }

    #[test]
    fn the_general_certificate_gives_the_paper_s_rate_for_the_paper_s_gain() {
        // The paper's object as the family's plant and as its model file:
        // the same matrices, the same bisection, the same rate to the bit
        // (0.7860625, what `certify --preset paper` has always written).
        let plant = Plant::new(PlantParams::PAPER);
        let file = PwaModel::parse(include_str!("../../models/paper.toml")).unwrap();
        let k = DMatrix::from_row_slice(1, 4, &K_PAPER);
        for model in [PwaModel::of_plant(&plant), file] {
            let (rate, p) = certified_decay_rate(&model, &k).unwrap().unwrap();
            assert_eq!(rate, 0.7860625);
            assert!(check(&model, &k, rate, &p).passed());
        }
    }

    #[test]
    fn chua_s_circuit_gets_a_certified_gain_within_its_bound() {
        let model = chua();
        let found = maximize_decay(&model, 50.0).unwrap().expect("certified");
        assert!(found.alpha > 0.1, "rate {}", found.alpha);
        assert!(
            found.k.norm() <= 50.0 * (1.0 + 1e-6),
            "|K| = {}",
            found.k.norm()
        );
        assert_eq!(found.k.shape(), (1, 3));
        let (rate, _) = certified_decay_rate(&model, &found.k).unwrap().unwrap();
        assert!(
            rate >= found.alpha * (1.0 - 1e-3),
            "{rate} vs {}",
            found.alpha
        );
        // Without a gain, the outer cells' A is unstable (the attractor).
        let none = DMatrix::zeros(1, 3);
        assert!(certified_decay_rate(&model, &none).unwrap().is_none());
    }

    /// The certificate's claim, |e(t)| <= sqrt(cond P) e^{-alpha t} |e(0)|,
    /// on the digital loop at 1 kHz: the master on its double scroll, the
    /// slave from elsewhere, v = K (y - x) held over each tick.
    #[test]
    fn chua_s_slave_follows_its_chaotic_master_inside_the_certified_envelope() {
        let model = chua();
        let k = maximize_decay(&model, 50.0).unwrap().unwrap().k;
        let (alpha, p) = certified_decay_rate(&model, &k).unwrap().unwrap();
        let eigen = p.symmetric_eigenvalues();
        let overshoot = (eigen.max() / eigen.min()).sqrt();
        let integrator = tandem::pwa_integrate::PwaIntegrator::new(&model, 1e-3);
        let mut x = nalgebra::DVector::from_vec(vec![0.1, 0.0, 0.0]);
        let mut y = nalgebra::DVector::from_vec(vec![-0.6, 0.2, 0.4]);
        let e0 = (&y - &x).norm();
        let (period, mut worst) = (1e-3, 0.0_f64);
        for tick in 0..10_000 {
            let v = &k * (&y - &x);
            integrator.advance(&mut x, &nalgebra::DVector::zeros(1), period);
            integrator.advance(&mut y, &v, period);
            let t = (tick + 1) as f64 * period;
            let envelope = overshoot * (-alpha * t).exp() * e0;
            worst = worst.max((&y - &x).norm() / envelope);
        }
        let e_end = (&y - &x).norm();
        println!(
            "chua: alpha {alpha}, sqrt(cond P) {overshoot}, worst |e|/envelope {worst}, |e(10 s)| {e_end:e}"
        );
        assert!(worst <= 1.0, "the error left the envelope: {worst}");
        assert!(e_end < 1e-6 * e0, "|e(10 s)| = {e_end:e}");
    }

    #[test]
    fn a_field_that_jumps_is_refused_naming_the_boundary() {
        let text = include_str!("../../models/chua.toml").replacen(
            "b = [\"alpha*(m0 - m1)\", 0, 0]",
            "b = [-1, 0, 0]",
            1,
        );
        let model = PwaModel::parse(&text).unwrap();
        let k = DMatrix::from_row_slice(1, 3, &[-10.0, 0.0, 0.0]);
        let refused = certified_decay_rate(&model, &k).unwrap_err().to_string();
        assert!(
            refused.contains("jumps across") && refused.contains("x1"),
            "{refused}"
        );
        let wrong = certified_decay_rate(&chua(), &DMatrix::zeros(1, 4)).unwrap_err();
        assert!(wrong.to_string().contains("needs 1x3"), "{wrong}");
    }
}
