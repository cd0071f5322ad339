//! Exact integration of any piecewise-affine model over a step with a held
//! input: within a mode the solution is the zero-order-hold exponential of
//! `[[A, c], [0, 0]]` with `c = b + B u`; a step whose trajectory leaves its
//! cell through any of its hyperplanes is split at the first such crossing
//! (bracketed on a grid of the step, then located to 1e-13 s by Newton
//! kept inside the bracket) and goes on
//! in the cell the field enters. Several crossings in one step are taken in
//! order.

use crate::pwa::{MAX_INPUTS, MAX_STATES, PwaModel};
use nalgebra::{DMatrix, DVector, SMatrix, SVector};

/// Crossings located to this many seconds.
pub const CROSSING_TOLERANCE_S: f64 = 1e-13;
/// Points per step at which the cell's hyperplanes are looked at: a
/// trajectory that leaves and re-enters a cell between two of them is not
/// seen (a graze shorter than a sixteenth of a step).
const GRID: usize = 16;
/// Pieces per step past which the rest of the step stays in one mode.
const MAX_CROSSINGS_PER_STEP: u32 = 16;
/// Newton iterates per crossing at most (bisection's 30 to 1e-13 s of a
/// sixteenth of a millisecond step, and some to spare).
const MAX_ROOT_ITERATIONS: usize = 60;

/// A state at the loop's capacity: a model's n states, zeros after them.
pub type StateVector = SVector<f64, MAX_STATES>;
/// An input at the loop's capacity: a model's m inputs, zeros after them.
pub type InputVector = SVector<f64, MAX_INPUTS>;
type StateMatrix = SMatrix<f64, MAX_STATES, MAX_STATES>;
/// `[[A tau, c tau], [0, 0]]`, whose exponential is one mode's flow.
type Augmented = SMatrix<f64, { MAX_STATES + 1 }, { MAX_STATES + 1 }>;

/// `x(tau) = Phi x(0) + gamma` in one mode, `c = b + B u` held.
#[derive(Debug, Clone, Copy)]
struct Flow {
    phi: StateMatrix,
    gamma: StateVector,
}

impl Flow {
    /// From one exponential on the stack: no allocation, so the loop's
    /// step after a crossing stays allocation-free.
    fn new(a: &StateMatrix, drift: &StateVector, tau: f64) -> Self {
        let mut augmented = Augmented::zeros();
        augmented
            .fixed_view_mut::<MAX_STATES, MAX_STATES>(0, 0)
            .copy_from(&(a * tau));
        augmented
            .fixed_view_mut::<MAX_STATES, 1>(0, MAX_STATES)
            .copy_from(&(drift * tau));
        let exp = augmented.exp();
        Self {
            phi: exp.fixed_view::<MAX_STATES, MAX_STATES>(0, 0).into_owned(),
            gamma: exp.fixed_view::<MAX_STATES, 1>(0, MAX_STATES).into_owned(),
        }
    }

    fn apply(&self, x: &StateVector) -> StateVector {
        self.phi * x + self.gamma
    }
}

/// A full step's maps in one mode, for any held drift:
/// `x(T) = phi x + gamma c`, made once, so a step without a crossing
/// takes no exponential.
#[derive(Debug, Clone, Copy)]
struct Zoh {
    phi: StateMatrix,
    gamma: StateMatrix,
}

impl Zoh {
    fn new(a: &StateMatrix, tau: f64) -> Self {
        let (phi, gamma) = zoh(a, &StateMatrix::identity(), tau);
        Self {
            phi: StateMatrix::from_fn(|i, j| phi[(i, j)]),
            gamma: StateMatrix::from_fn(|i, j| gamma[(i, j)]),
        }
    }

    fn flow(&self, drift: &StateVector) -> Flow {
        Flow {
            phi: self.phi,
            gamma: self.gamma * drift,
        }
    }
}

/// `exp(A T)` and `int_0^T exp(A s) ds B`, from one exponential of
/// `[[A, B], [0, 0]] T`.
fn zoh<R: nalgebra::Dim, C: nalgebra::Dim, S, SB>(
    a: &nalgebra::Matrix<f64, R, R, S>,
    b: &nalgebra::Matrix<f64, R, C, SB>,
    period: f64,
) -> (DMatrix<f64>, DMatrix<f64>)
where
    S: nalgebra::RawStorage<f64, R, R>,
    SB: nalgebra::RawStorage<f64, R, C>,
{
    let (n, m) = (a.nrows(), b.ncols());
    let mut augmented = DMatrix::zeros(n + m, n + m);
    for i in 0..n {
        for j in 0..n {
            augmented[(i, j)] = a[(i, j)] * period;
        }
        for j in 0..m {
            augmented[(i, n + j)] = b[(i, j)] * period;
        }
    }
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

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PwaStep {
    pub crossings: u32,
}

/// One side of a cell at capacity: `normal . x + offset < 0`.
#[derive(Debug, Clone, Copy)]
struct Plane {
    normal: StateVector,
    offset: f64,
}

/// One mode at capacity, with its full step and its grid slice made once.
#[derive(Debug, Clone)]
struct FixedMode {
    a: StateMatrix,
    b: StateVector,
    cell: Vec<Plane>,
    step: Zoh,
    slice: Zoh,
}

/// Pads a model's vector to the loop's capacity.
pub fn state_vector(x: &DVector<f64>) -> StateVector {
    StateVector::from_fn(|i, _| x.get(i).copied().unwrap_or(0.0))
}

/// Pads a model's input to the loop's capacity.
pub fn input_vector(u: &DVector<f64>) -> InputVector {
    InputVector::from_fn(|i, _| u.get(i).copied().unwrap_or(0.0))
}

/// Any model at the loop's fixed capacity (zeros past its n states and m
/// inputs, which the flows keep at zero), stepping at one period: made
/// once, a step allocates nothing, as the loop's per-cycle code must.
#[derive(Debug, Clone)]
pub struct FixedPwa {
    period: f64,
    input_matrix: SMatrix<f64, MAX_STATES, MAX_INPUTS>,
    modes: Vec<FixedMode>,
}

impl FixedPwa {
    pub fn new(model: &PwaModel, period: f64) -> Self {
        let modes = model
            .modes
            .iter()
            .map(|mode| {
                let a = StateMatrix::from_fn(|i, j| mode.a.get((i, j)).copied().unwrap_or(0.0));
                FixedMode {
                    a,
                    b: state_vector(&mode.b),
                    cell: (mode.cell.iter())
                        .map(|h| Plane {
                            normal: state_vector(&h.normal),
                            offset: h.offset,
                        })
                        .collect(),
                    step: Zoh::new(&a, period),
                    slice: Zoh::new(&a, period / GRID as f64),
                }
            })
            .collect();
        let b = &model.input_matrix;
        Self {
            period,
            input_matrix: SMatrix::from_fn(|i, j| b.get((i, j)).copied().unwrap_or(0.0)),
            modes,
        }
    }

    pub fn period(&self) -> f64 {
        self.period
    }

    /// The mode whose cell holds `x`, if one does.
    pub fn mode_of(&self, x: &StateVector) -> Option<usize> {
        self.modes.iter().position(|m| self.depth(m, x) < 0.0)
    }

    /// How far outside a cell a state is: positive outside.
    fn depth(&self, mode: &FixedMode, x: &StateVector) -> f64 {
        mode.cell
            .iter()
            .map(|h| h.normal.dot(x) + h.offset)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    fn drift(&self, mode: usize, input: &InputVector) -> StateVector {
        self.modes[mode].b + self.input_matrix * input
    }

    /// The mode a trajectory from `x` runs in: the cell that holds it, or,
    /// on a boundary, the one its field enters.
    pub fn entering_mode(&self, x: &StateVector, input: &InputVector) -> usize {
        if let Some(q) = self.mode_of(x) {
            return q;
        }
        (0..self.modes.len())
            .find(|&q| {
                let m = &self.modes[q];
                let nudged = x + (m.a * x + self.drift(q, input)) * 1e-9;
                self.depth(m, &nudged) < 0.0
            })
            .unwrap_or(0)
    }

    /// Advances `x` by one period with `input` held.
    pub fn step(&self, x: &mut StateVector, input: &InputVector) -> PwaStep {
        self.advance(x, input, self.period)
    }

    /// Advances `x` by `duration` with `input` held.
    pub fn advance(&self, x: &mut StateVector, input: &InputVector, duration: f64) -> PwaStep {
        let mut step = PwaStep::default();
        let mut remaining = duration;
        let mut mode = self.entering_mode(x, input);
        while remaining > 0.0 {
            let exit = (step.crossings < MAX_CROSSINGS_PER_STEP)
                .then(|| self.first_exit(x, mode, input, remaining))
                .flatten();
            let Some(tau) = exit else {
                *x = self.flow(mode, input, remaining).apply(x);
                return step;
            };
            *x = self.flow(mode, input, tau).apply(x);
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

    /// The flow over `tau`: the maps made once for a full period or its
    /// grid slice, an exponential otherwise.
    fn flow(&self, mode: usize, input: &InputVector, tau: f64) -> Flow {
        let drift = self.drift(mode, input);
        let m = &self.modes[mode];
        if tau == self.period {
            m.step.flow(&drift)
        } else if tau == self.period / GRID as f64 {
            m.slice.flow(&drift)
        } else {
            Flow::new(&m.a, &drift, tau)
        }
    }

    /// At a crossing the state sits on the boundary: the cell past it.
    fn next_cell(&self, x: &StateVector, mode: usize, input: &InputVector) -> usize {
        let past = self.flow(mode, input, CROSSING_TOLERANCE_S * 10.0).apply(x);
        self.mode_of(&past).unwrap_or(mode)
    }

    /// The first time in (0, duration] the trajectory from `x` leaves its
    /// cell, bracketed on the grid and located.
    fn first_exit(
        &self,
        x: &StateVector,
        mode: usize,
        input: &InputVector,
        duration: f64,
    ) -> Option<f64> {
        let h = duration / GRID as f64;
        let slice = self.flow(mode, input, h);
        let mut at = *x;
        for i in 0..GRID {
            let next = slice.apply(&at);
            if self.depth(&self.modes[mode], &next) > 0.0 {
                let (lo, hi) = (i as f64 * h, (i + 1) as f64 * h);
                return Some(self.locate(x, mode, input, lo, hi));
            }
            at = next;
        }
        None
    }

    /// The crossing in [lo, hi], where the state is inside at lo and
    /// outside at hi, to [`CROSSING_TOLERANCE_S`]: Newton on the depth of
    /// the hyperplane that is out (its rate is the field along the
    /// normal), kept inside the bracket, bisecting where Newton leaves it.
    /// Each iterate costs an exponential, and Newton takes a few where
    /// bisection takes 30.
    fn locate(&self, x: &StateVector, mode: usize, input: &InputVector, lo: f64, hi: f64) -> f64 {
        let (mut lo, mut hi) = (lo, hi);
        let cell = &self.modes[mode];
        let drift = self.drift(mode, input);
        let mut tau = hi;
        for _ in 0..MAX_ROOT_ITERATIONS {
            let state = self.flow(mode, input, tau).apply(x);
            let (depth, plane) = self.deepest(cell, &state);
            if depth > 0.0 {
                hi = tau;
            } else {
                lo = tau;
            }
            if hi - lo <= CROSSING_TOLERANCE_S {
                break;
            }
            let rate = plane.normal.dot(&(cell.a * state + drift));
            let newton = tau - depth / rate;
            // A Newton step this short has the crossing to the tolerance
            // (it may land on the side already known: depth is 0 there).
            if newton.is_finite() && (newton - tau).abs() <= CROSSING_TOLERANCE_S {
                return hi.min(newton.max(lo) + CROSSING_TOLERANCE_S);
            }
            tau = if newton.is_finite() && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
        }
        hi
    }

    /// The hyperplane of a cell a state is furthest outside of (or least
    /// inside), and by how much.
    fn deepest<'a>(&self, mode: &'a FixedMode, x: &StateVector) -> (f64, &'a Plane) {
        let depth = |h: &Plane| h.normal.dot(x) + h.offset;
        let plane = (mode.cell.iter())
            .max_by(|a, b| depth(a).total_cmp(&depth(b)))
            .expect("a cell has a hyperplane");
        (depth(plane), plane)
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
            .entering_mode(&state_vector(x), &input_vector(input))
    }

    /// Advances `x` by `duration` with `input` held.
    pub fn advance(&self, x: &mut DVector<f64>, input: &DVector<f64>, duration: f64) -> PwaStep {
        let mut fixed = state_vector(x);
        let step = self
            .fixed
            .advance(&mut fixed, &input_vector(input), duration);
        *x = DVector::from_iterator(self.n_states, fixed.iter().take(self.n_states).copied());
        step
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

    #[test]
    fn the_paper_s_object_as_a_model_steps_as_the_paper_s_integrator_does() {
        let plant = Plant::new(PlantParams::PAPER);
        let model = PwaModel::of_plant(&plant);
        let integrator = PwaIntegrator::new(&model, 1e-3);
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
        let step = PwaIntegrator::new(&model, 1.0).advance(&mut x, &DVector::zeros(1), 1.0);
        assert_eq!(step.crossings, 2);
        assert!(
            (x[0] - 2.0).abs() < 1e-12 && (x[1] - 1.9).abs() < 1e-12,
            "{x}"
        );
    }
}
