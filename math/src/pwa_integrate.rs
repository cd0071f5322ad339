//! Exact integration of any piecewise-affine model over a step with a held
//! input, at the loop's fixed capacity ([`StateVector`], what the samples
//! carry) in front of a stepper sized to the model ([`Stepper`]): a small
//! model does not pay for the largest one's products.

use crate::pwa::{MAX_STATES, PwaModel};
use crate::pwa_stepper::Stepper;
pub use crate::pwa_stepper::{CROSSING_TOLERANCE_S, InputVector, PwaStep};
use nalgebra::{DMatrix, DVector, SVector};

/// A state at the loop's capacity: a model's n states, zeros after them.
pub type StateVector = SVector<f64, MAX_STATES>;

/// `exp(A T)` and `int_0^T exp(A s) ds B`, from one exponential of
/// `[[A, B], [0, 0]] T`.
fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, period: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut augmented = DMatrix::zeros(n + m, n + m);
    augmented.view_mut((0, 0), (n, n)).copy_from(&(a * period));
    augmented.view_mut((0, n), (n, m)).copy_from(&(b * period));
    let exp = augmented.exp();
    (
        exp.view((0, 0), (n, n)).into_owned(),
        exp.view((0, n), (n, m)).into_owned(),
    )
}

/// The error's zero-order-hold maps in mode `mode` over `period`:
/// Phi = exp(A T) and Gam = int_0^T exp(A s) ds B, both from one
/// exponential of `[[A, B], [0, 0]] T` (docs/model.md, "The loop as it runs").
pub fn input_zoh(model: &PwaModel, mode: usize, period: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    zoh(&model.modes[mode].a, &model.input_matrix, period)
}

/// Pads a model's vector to the loop's capacity.
pub fn state_vector(x: &DVector<f64>) -> StateVector {
    StateVector::from_fn(|i, _| x.get(i).copied().unwrap_or(0.0))
}

/// Pads a model's input to the loop's capacity.
pub fn input_vector(u: &DVector<f64>) -> InputVector {
    InputVector::from_fn(|i, _| u.get(i).copied().unwrap_or(0.0))
}

/// Any model stepping at one period behind the loop's capacity, on a
/// [`Stepper`] of four states (models of one to four) or eight: made once,
/// a step allocates nothing, as the loop's per-cycle code must. Four is
/// the width of the CPU's vector of doubles: a 3-state model stepped at
/// three took longer than at four (docs/performance.md).
#[derive(Debug, Clone)]
pub enum FixedPwa {
    Four(Stepper<4>),
    Eight(Stepper<8>),
}

/// Runs `$body` on the stepper of whatever size, named `$s`, with `N` its size.
macro_rules! on_stepper {
    ($self:expr, $s:ident => $body:expr) => {
        match $self {
            FixedPwa::Four($s) => $body,
            FixedPwa::Eight($s) => $body,
        }
    };
}

/// A capacity state's first `N` entries.
fn narrow<const N: usize>(x: &StateVector) -> SVector<f64, N> {
    SVector::from_fn(|i, _| x[i])
}

/// Writes a model's state back into the capacity state (zeros after it stay).
fn widen<const N: usize>(x: &mut StateVector, from: &SVector<f64, N>) {
    x.fixed_rows_mut::<N>(0).copy_from(from);
}

impl FixedPwa {
    pub fn new(model: &PwaModel, period: f64) -> Self {
        // A model is checked to have 1 to MAX_STATES states when parsed.
        if model.n_states() <= 4 {
            Self::Four(Stepper::new(model, period))
        } else {
            Self::Eight(Stepper::new(model, period))
        }
    }

    pub fn period(&self) -> f64 {
        on_stepper!(self, s => s.period())
    }

    /// The mode whose cell holds `x`, if one does.
    pub fn mode_of(&self, x: &StateVector) -> Option<usize> {
        on_stepper!(self, s => s.mode_of(&narrow(x)))
    }

    /// The mode a sample at `x` reports (see [`Stepper::sample_mode`]).
    pub fn sample_mode(&self, x: &StateVector, guess: usize) -> usize {
        on_stepper!(self, s => s.sample_mode(&narrow(x), guess))
    }

    /// The mode a trajectory from `x` runs in: the cell that holds it, or,
    /// on a boundary, the one its field enters (`guess`'s cell first).
    pub fn entering_mode(&self, x: &StateVector, input: &InputVector, guess: usize) -> usize {
        on_stepper!(self, s => s.entering_mode(&narrow(x), input, guess))
    }

    /// Advances `x` by one period with `input` held, from `guess`'s mode
    /// if its cell holds `x` (the last step's [`PwaStep::mode`]).
    pub fn step(&self, x: &mut StateVector, input: &InputVector, guess: usize) -> PwaStep {
        self.advance(x, input, self.period(), guess)
    }

    /// Advances `x` by `duration` with `input` held.
    pub fn advance(
        &self,
        x: &mut StateVector,
        input: &InputVector,
        duration: f64,
        guess: usize,
    ) -> PwaStep {
        on_stepper!(self, s => {
            let mut own = narrow(x);
            let step = s.advance(&mut own, input, duration, guess);
            widen(x, &own);
            step
        })
    }
}

/// Integrates one model with a held input, step by step, on the model's
/// own vectors: [`FixedPwa`] behind them.
pub struct PwaIntegrator {
    n_states: usize,
    fixed: FixedPwa,
}

impl PwaIntegrator {
    pub fn new(model: &PwaModel, period: f64) -> Self {
        Self {
            n_states: model.n_states(),
            fixed: FixedPwa::new(model, period),
        }
    }

    /// The mode a trajectory from `x` runs in (see [`FixedPwa::entering_mode`]).
    pub fn entering_mode(&self, x: &DVector<f64>, input: &DVector<f64>) -> usize {
        self.fixed
            .entering_mode(&state_vector(x), &input_vector(input), 0)
    }

    /// Advances `x` by `duration` with `input` held.
    pub fn advance(&self, x: &mut DVector<f64>, input: &DVector<f64>, duration: f64) -> PwaStep {
        let mut fixed = state_vector(x);
        let step = self
            .fixed
            .advance(&mut fixed, &input_vector(input), duration, 0);
        *x = DVector::from_iterator(self.n_states, fixed.iter().take(self.n_states).copied());
        step
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper_plant::{Plant, PlantParams};

    fn chua() -> PwaModel {
        PwaModel::parse(include_str!("../../models/chua.toml")).unwrap()
    }

    /// RK4 on the model's own field, in tiny steps: the reference.
    fn rk4(
        model: &PwaModel,
        x: &DVector<f64>,
        input: &DVector<f64>,
        t: f64,
        steps: usize,
    ) -> DVector<f64> {
        let field = |x: &DVector<f64>| {
            let q = model.mode_of(x).unwrap_or(0);
            let m = &model.modes[q];
            &m.a * x + &m.b + &model.input_matrix * input
        };
        let h = t / steps as f64;
        let mut x = x.clone();
        for _ in 0..steps {
            let k1 = field(&x);
            let k2 = field(&(&x + &k1 * (h / 2.0)));
            let k3 = field(&(&x + &k2 * (h / 2.0)));
            let k4 = field(&(&x + &k3 * h));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        x
    }

    #[test]
    fn chua_s_master_visits_every_cell_and_agrees_with_a_fine_rk4() {
        let model = chua();
        let integrator = PwaIntegrator::new(&model, 1e-3);
        let zero = DVector::zeros(1);
        let mut x = DVector::from_vec(vec![0.1, 0.0, 0.0]);
        let (mut seen, mut crossings) = ([false; 3], 0);
        let start = x.clone();
        for _ in 0..2000 {
            crossings += integrator.advance(&mut x, &zero, 1e-3).crossings;
            seen[model.mode_of(&x).unwrap_or(0)] = true;
        }
        let reference = rk4(&model, &start, &zero, 2.0, 400_000);
        assert!((&x - &reference).norm() < 1e-6, "{x} vs {reference}");
        let mut y = x.clone();
        for _ in 0..28_000 {
            crossings += integrator.advance(&mut y, &zero, 1e-3).crossings;
            seen[model.mode_of(&y).unwrap_or(0)] = true;
        }
        assert_eq!(seen, [true; 3], "the double scroll visits both outer cells");
        assert!(crossings > 10, "{crossings} crossings in 30 s");
    }

    /// Just below p2 = d2, moving up slowly, pulled down hard: the
    /// trajectory pokes into the engaged cell and back within one step,
    /// with both ends in the free cell (the cubic through the ends finds it;
    /// the state against RK4: `tests/integration_accuracy.rs`).
    #[test]
    fn a_graze_inside_one_step_is_two_crossings() {
        let params = PlantParams::PAPER;
        let model = PwaModel::of_plant(&Plant::new(params));
        let stepper = FixedPwa::new(&model, 1e-3);
        let mut x = state_vector(&DVector::from_vec(vec![-50.0, 0.0, params.d2 - 1e-9, 2e-3]));
        let step = stepper.step(&mut x, &InputVector::zeros(), 0);
        assert_eq!(step.crossings, 2);
        assert!(x[2] < params.d2, "back in the free cell: {x}");
    }

    /// Four quadrants around (0.5, 0.5), a constant field in each: from
    /// (0, 0.2) at (1, 1) the trajectory meets x2 = 0.5 at t = 0.3, then at
    /// (1, 2) meets x1 = 0.5 at t = 0.5 (x2 = 0.9), then runs at (3, 2): at
    /// t = 1 it is at (2.0, 1.9), two crossings of two hyperplanes in one step.
    #[test]
    fn two_hyperplanes_crossed_in_one_step_are_located_exactly() {
        let quadrant = |name: &str, field: [f64; 2], sides: [f64; 2]| {
            format!(
                "[[mode]]\nname = \"{name}\"\nA = [[0, 0], [0, 0]]\nb = {field:?}\n\
                 cell = [{{ normal = [{}, 0], offset = {} }}, {{ normal = [0, {}], offset = {} }}]\n",
                sides[0],
                -0.5 * sides[0],
                sides[1],
                -0.5 * sides[1],
            )
        };
        let mut text = String::from(
            "name = \"quadrants\"\nB = [[1], [0]]\n[initial]\nmaster = [0, 0.2]\nslave = [0, 0]\n\
             [[state]]\nname = \"x1\"\nunit = \"m\"\n[[state]]\nname = \"x2\"\nunit = \"m\"\n\
             [[input]]\nname = \"u\"\nunit = \"N\"\n",
        );
        text += &quadrant("low-low", [1.0, 1.0], [1.0, 1.0]);
        text += &quadrant("low-high", [1.0, 2.0], [1.0, -1.0]);
        text += &quadrant("high-high", [3.0, 2.0], [-1.0, -1.0]);
        text += &quadrant("high-low", [1.0, 1.0], [-1.0, 1.0]);
        let model = PwaModel::parse(&text).unwrap();
        let mut x = model.scenario.master_initial.clone();
        let step = PwaIntegrator::new(&model, 1.0).advance(&mut x, &DVector::zeros(1), 1.0);
        assert_eq!(step.crossings, 2);
        assert!(
            (x[0] - 2.0).abs() < 1e-12 && (x[1] - 1.9).abs() < 1e-12,
            "{x}"
        );
    }
}
