//! Exact integration of any piecewise-affine model over a step with a held
//! input: within a mode the solution is the zero-order-hold exponential of
//! `[[A, c], [0, 0]]` with `c = b + B u`; a step whose trajectory leaves its
//! cell through any of its hyperplanes is split at the first such crossing
//! (bracketed on a grid of the step, then bisected to 1e-13 s) and goes on
//! in the cell the field enters. Several crossings in one step are taken in
//! order.

use crate::pwa::PwaModel;
use nalgebra::{DMatrix, DVector};

/// Crossings located to this many seconds.
pub const CROSSING_TOLERANCE_S: f64 = 1e-13;
/// Points per step at which the cell's hyperplanes are looked at: a
/// trajectory that leaves and re-enters a cell between two of them is not
/// seen (a graze shorter than a sixteenth of a step).
const GRID: usize = 16;
/// Pieces per step past which the rest of the step stays in one mode.
const MAX_CROSSINGS_PER_STEP: u32 = 16;

/// `x(tau) = Phi x(0) + Gamma c` in one mode, `c = b + B u` held.
struct Flow {
    phi: DMatrix<f64>,
    gamma: DVector<f64>,
}

impl Flow {
    fn new(model: &PwaModel, mode: usize, input: &DVector<f64>, tau: f64) -> Self {
        let n = model.n_states();
        let drift = &model.modes[mode].b + &model.input_matrix * input;
        let mut augmented = DMatrix::zeros(n + 1, n + 1);
        augmented
            .view_mut((0, 0), (n, n))
            .copy_from(&(&model.modes[mode].a * tau));
        augmented.view_mut((0, n), (n, 1)).copy_from(&(drift * tau));
        let exp = augmented.exp();
        Self {
            phi: exp.view((0, 0), (n, n)).into_owned(),
            gamma: exp.view((0, n), (n, 1)).column(0).into_owned(),
        }
    }

    fn apply(&self, x: &DVector<f64>) -> DVector<f64> {
        &self.phi * x + &self.gamma
    }
}

/// The error's zero-order-hold maps in mode `mode` over `period`:
/// Phi = exp(A T) and Gam = int_0^T exp(A s) ds B, both from one
/// exponential of `[[A, B], [0, 0]] T` (docs/model.md, "The loop as it runs").
pub fn input_zoh(model: &PwaModel, mode: usize, period: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (model.n_states(), model.n_inputs());
    let mut augmented = DMatrix::zeros(n + m, n + m);
    augmented
        .view_mut((0, 0), (n, n))
        .copy_from(&(&model.modes[mode].a * period));
    augmented
        .view_mut((0, n), (n, m))
        .copy_from(&(&model.input_matrix * period));
    let exp = augmented.exp();
    (
        exp.view((0, 0), (n, n)).into_owned(),
        exp.view((0, n), (n, m)).into_owned(),
    )
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PwaStep {
    pub crossings: u32,
}

/// Integrates one model with a held input, step by step.
pub struct PwaIntegrator<'a> {
    model: &'a PwaModel,
}

impl<'a> PwaIntegrator<'a> {
    pub fn new(model: &'a PwaModel) -> Self {
        Self { model }
    }

    /// The mode a trajectory from `x` runs in: the cell that holds it, or,
    /// on a boundary, the one its field enters.
    pub fn entering_mode(&self, x: &DVector<f64>, input: &DVector<f64>) -> usize {
        if let Some(q) = self.model.mode_of(x) {
            return q;
        }
        let nudge = |q: usize| {
            let m = &self.model.modes[q];
            let field = &m.a * x + &m.b + &self.model.input_matrix * input;
            x + field * 1e-9
        };
        (0..self.model.modes.len())
            .find(|&q| self.model.modes[q].holds(&nudge(q)))
            .unwrap_or(0)
    }

    /// Advances `x` by `duration` with `input` held.
    pub fn advance(&self, x: &mut DVector<f64>, input: &DVector<f64>, duration: f64) -> PwaStep {
        let mut step = PwaStep::default();
        let mut remaining = duration;
        let mut mode = self.entering_mode(x, input);
        while remaining > 0.0 {
            let exit = (step.crossings < MAX_CROSSINGS_PER_STEP)
                .then(|| self.first_exit(x, mode, input, remaining))
                .flatten();
            let Some(tau) = exit else {
                *x = Flow::new(self.model, mode, input, remaining).apply(x);
                return step;
            };
            *x = Flow::new(self.model, mode, input, tau).apply(x);
            remaining -= tau;
            step.crossings += 1;
            let next = self.entering_mode(x, input);
            mode = if next == mode {
                self.next_cell(x, mode, input)
            } else {
                next
            };
        }
        step
    }

    /// At a crossing the state sits on the boundary: the cell past it.
    fn next_cell(&self, x: &DVector<f64>, mode: usize, input: &DVector<f64>) -> usize {
        let past = Flow::new(self.model, mode, input, CROSSING_TOLERANCE_S * 10.0).apply(x);
        self.model.mode_of(&past).unwrap_or(mode)
    }

    /// How far outside the cell of `mode` a state is: positive outside.
    fn outside(&self, mode: usize, x: &DVector<f64>) -> f64 {
        self.model.modes[mode]
            .cell
            .iter()
            .map(|h| h.normal.dot(x) + h.offset)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The first time in (0, duration] the trajectory from `x` leaves its
    /// cell, bracketed on the grid and bisected.
    fn first_exit(
        &self,
        x: &DVector<f64>,
        mode: usize,
        input: &DVector<f64>,
        duration: f64,
    ) -> Option<f64> {
        let h = duration / GRID as f64;
        let slice = Flow::new(self.model, mode, input, h);
        let mut at = x.clone();
        for i in 0..GRID {
            let next = slice.apply(&at);
            if self.outside(mode, &next) > 0.0 {
                let (lo, hi) = (i as f64 * h, (i + 1) as f64 * h);
                return Some(self.bisect(x, mode, input, lo, hi));
            }
            at = next;
        }
        None
    }

    /// The crossing in [lo, hi], where the state is inside at lo and
    /// outside at hi, to [`CROSSING_TOLERANCE_S`].
    fn bisect(&self, x: &DVector<f64>, mode: usize, input: &DVector<f64>, lo: f64, hi: f64) -> f64 {
        let (mut lo, mut hi) = (lo, hi);
        while hi - lo > CROSSING_TOLERANCE_S {
            let mid = 0.5 * (lo + hi);
            let state = Flow::new(self.model, mode, input, mid).apply(x);
            if self.outside(mode, &state) > 0.0 {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        hi
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Plant, PlantParams};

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
        let integrator = PwaIntegrator::new(&model);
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

    #[test]
    fn the_paper_s_object_as_a_model_steps_as_the_paper_s_integrator_does() {
        let plant = Plant::new(PlantParams::PAPER);
        let model = PwaModel::of_plant(&plant);
        let integrator = PwaIntegrator::new(&model);
        let paper = crate::integrate::Integrator::new(plant.clone(), 1e-3);
        let mut x = DVector::from_vec(vec![1.0, 0.01, 0.01, 0.01]);
        let mut s = crate::model::State::new(1.0, 0.01, 0.01, 0.01);
        let (mut crossings, mut paper_crossings) = (0, 0);
        for k in 0..20_000 {
            let u = 1.5 * (1.5 * k as f64 * 1e-3).sin();
            let held = DVector::from_element(1, u);
            crossings += integrator.advance(&mut x, &held, 1e-3).crossings;
            paper_crossings += paper.step(&mut s, u).crossings;
        }
        let paper_state = DVector::from_iterator(4, s.iter().copied());
        assert_eq!(crossings, paper_crossings, "the same crossings of p2 = d2");
        // Not the same arithmetic (one exponential of [[A, c], [0, 0]]
        // against the paper's per-mode ZOH), so not bit for bit: 2e-14 here.
        assert!((&x - &paper_state).norm() < 1e-12, "{x} vs {paper_state}");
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
        let step = PwaIntegrator::new(&model).advance(&mut x, &DVector::zeros(1), 1.0);
        assert_eq!(step.crossings, 2);
        assert!(
            (x[0] - 2.0).abs() < 1e-12 && (x[1] - 1.9).abs() < 1e-12,
            "{x}"
        );
    }
}
