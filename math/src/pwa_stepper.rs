//! One model's exact step at its own size `N` (no padding to the loop's
//! capacity): within a mode the solution with a held input is the
//! zero-order-hold exponential of `[[A, c], [0, 0]]`, `c = b + B u`, made
//! once per mode for a full period. A step leaves its cell where a
//! hyperplane's depth is positive at the step's end, or where the cubic
//! through both ends' depths and rates dips out and the exact solution
//! confirms it (a graze); the crossing is located to 1e-13 s by Newton kept
//! inside its bracket, and the step goes on in the cell the field enters.

use crate::pwa::{MAX_INPUTS, PwaModel};
use nalgebra::{SMatrix, SVector};

/// This stepper's arithmetic, recorded with a run of a model: a replay is
/// bit for bit against a recording of the same version only (1: every
/// model padded to 8 states, crossings bracketed on a grid of 16 points).
pub const STEPPER_VERSION: u32 = 2;

/// Crossings located to this many seconds.
pub const CROSSING_TOLERANCE_S: f64 = 1e-13;
/// Pieces per step past which the rest of the step stays in one mode.
const MAX_CROSSINGS_PER_STEP: u32 = 16;
/// Newton iterates per crossing at most (bisection's 30 to 1e-13 s of a
/// millisecond step, and some to spare).
const MAX_ROOT_ITERATIONS: usize = 100;

/// An input at the loop's capacity: a model's m inputs, zeros after them.
pub type InputVector = SVector<f64, MAX_INPUTS>;

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PwaStep {
    pub crossings: u32,
    /// The mode the step ended in (the next step's first guess).
    pub mode: usize,
}

/// `x(tau) = Phi x(0) + gamma` in one mode with its drift held.
#[derive(Debug, Clone, Copy)]
pub struct Flow<const N: usize> {
    phi: SMatrix<f64, N, N>,
    gamma: SVector<f64, N>,
}

impl<const N: usize> Flow<N> {
    fn apply(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        self.phi * x + self.gamma
    }
}

/// The exponential of `[[A tau, c tau], [0, 0]]` on the stack, for a size
/// whose augmented matrix nalgebra can exponentiate without allocating
/// (stable Rust cannot write `N + 1` as a generic size, so each size names
/// its own).
pub trait AugmentedExp<const N: usize> {
    fn flow(a: &SMatrix<f64, N, N>, drift: &SVector<f64, N>, tau: f64) -> Flow<N>;
}

/// The model sizes a stepper exists for.
pub struct Size<const N: usize>;

macro_rules! augmented_exp {
    ($($n:literal => $n1:literal),*) => {$(
        impl AugmentedExp<$n> for Size<$n> {
            fn flow(a: &SMatrix<f64, $n, $n>, drift: &SVector<f64, $n>, tau: f64) -> Flow<$n> {
                let mut augmented = SMatrix::<f64, $n1, $n1>::zeros();
                augmented.fixed_view_mut::<$n, $n>(0, 0).copy_from(&(a * tau));
                augmented.fixed_view_mut::<$n, 1>(0, $n).copy_from(&(drift * tau));
                let exp = augmented.exp();
                Flow {
                    phi: exp.fixed_view::<$n, $n>(0, 0).into_owned(),
                    gamma: exp.fixed_view::<$n, 1>(0, $n).into_owned(),
                }
            }
        }
    )*};
}
augmented_exp!(1 => 2, 2 => 3, 3 => 4, 4 => 5, 5 => 6, 6 => 7, 7 => 8, 8 => 9);

/// One side of a cell, `normal . x + offset < 0`, with the rate of its
/// depth along the mode's field, `normal . (A x + b + B u)`, made once.
#[derive(Debug, Clone, Copy)]
struct Plane<const N: usize> {
    normal: SVector<f64, N>,
    offset: f64,
    rate_state: SVector<f64, N>,
    rate_input: InputVector,
    rate_offset: f64,
}

impl<const N: usize> Plane<N> {
    fn depth(&self, x: &SVector<f64, N>) -> f64 {
        self.normal.dot(x) + self.offset
    }

    fn rate(&self, x: &SVector<f64, N>, input: &InputVector) -> f64 {
        self.rate_state.dot(x) + self.held_rate(input)
    }

    /// The part of the depth's rate the held input and b make.
    fn held_rate(&self, input: &InputVector) -> f64 {
        self.rate_input.dot(input) + self.rate_offset
    }
}

/// One mode with its full period's maps: `x(T) = phi x + gamma_b + gamma_u u`
/// (`gamma_u` by columns, so a step multiplies the model's inputs only).
#[derive(Debug, Clone)]
struct Mode<const N: usize> {
    a: SMatrix<f64, N, N>,
    b: SVector<f64, N>,
    cell: Vec<Plane<N>>,
    phi: SMatrix<f64, N, N>,
    gamma_b: SVector<f64, N>,
    gamma_u: [SVector<f64, N>; MAX_INPUTS],
}

/// A model of `N` states stepping at one period: made once, a step
/// allocates nothing, as the loop's per-cycle code must.
#[derive(Debug, Clone)]
pub struct Stepper<const N: usize> {
    period: f64,
    inputs: usize,
    input_matrix: SMatrix<f64, N, MAX_INPUTS>,
    modes: Vec<Mode<N>>,
}

impl<const N: usize> Stepper<N>
where
    Size<N>: AugmentedExp<N>,
{
    /// `model` must have at most `N` states (the caller picks `N` from
    /// it); states past its own stay zero.
    pub fn new(model: &PwaModel, period: f64) -> Self {
        let entry =
            |m: &nalgebra::DMatrix<f64>, i: usize, j: usize| m.get((i, j)).copied().unwrap_or(0.0);
        let input_matrix =
            SMatrix::<f64, N, MAX_INPUTS>::from_fn(|i, j| entry(&model.input_matrix, i, j));
        let modes = (model.modes.iter())
            .map(|mode| {
                let a = SMatrix::<f64, N, N>::from_fn(|i, j| entry(&mode.a, i, j));
                let b = SVector::<f64, N>::from_fn(|i, _| mode.b.get(i).copied().unwrap_or(0.0));
                let plane = |h: &crate::pwa::Hyperplane| {
                    let normal =
                        SVector::<f64, N>::from_fn(|i, _| h.normal.get(i).copied().unwrap_or(0.0));
                    Plane {
                        normal,
                        offset: h.offset,
                        rate_state: a.transpose() * normal,
                        rate_input: input_matrix.transpose() * normal,
                        rate_offset: normal.dot(&b),
                    }
                };
                let columns = |c: &SVector<f64, N>| Size::<N>::flow(&a, c, period).gamma;
                let unit = |j: usize| SVector::<f64, N>::from_fn(|i, _| f64::from(i == j));
                let gamma = SMatrix::<f64, N, N>::from_fn(|i, j| columns(&unit(j))[i]);
                Mode {
                    a,
                    b,
                    cell: mode.cell.iter().map(plane).collect(),
                    phi: Size::<N>::flow(&a, &SVector::zeros(), period).phi,
                    gamma_b: gamma * b,
                    gamma_u: std::array::from_fn(|j| gamma * input_matrix.column(j)),
                }
            })
            .collect();
        Self {
            period,
            inputs: model.inputs.len(),
            input_matrix,
            modes,
        }
    }

    pub fn period(&self) -> f64 {
        self.period
    }

    /// The mode whose cell holds `x`, if one does.
    pub fn mode_of(&self, x: &SVector<f64, N>) -> Option<usize> {
        self.modes.iter().position(|m| depth(m, x) < 0.0)
    }

    fn drift(&self, mode: usize, input: &InputVector) -> SVector<f64, N> {
        self.modes[mode].b + self.input_matrix * input
    }

    /// The mode a sample at `x` reports: the cell that holds it, or, on a
    /// boundary, the first cell in the model's order whose closure holds it
    /// (the paper's contact free at p2 = d2). A rule of `x` alone, so master,
    /// slave and a replay agree; `guess`'s cell is looked at first.
    pub fn sample_mode(&self, x: &SVector<f64, N>, guess: usize) -> usize {
        if self.modes.get(guess).is_some_and(|m| depth(m, x) < 0.0) {
            return guess;
        }
        (self.mode_of(x))
            .or_else(|| self.modes.iter().position(|m| depth(m, x) <= 0.0))
            .unwrap_or(0)
    }

    /// The mode a trajectory from `x` runs in: the cell that holds it, or,
    /// on a boundary, the one its field enters. `guess`'s cell is looked
    /// at first (the cells do not overlap, so the answer is the same).
    pub fn entering_mode(&self, x: &SVector<f64, N>, input: &InputVector, guess: usize) -> usize {
        if self.modes.get(guess).is_some_and(|m| depth(m, x) < 0.0) {
            return guess;
        }
        if let Some(q) = self.mode_of(x) {
            return q;
        }
        (0..self.modes.len())
            .find(|&q| {
                let m = &self.modes[q];
                let nudged = x + (m.a * x + self.drift(q, input)) * 1e-9;
                depth(m, &nudged) < 0.0
            })
            .unwrap_or(0)
    }

    /// Advances `x` by `duration` with `input` held, from the mode
    /// `guess` if its cell holds `x` (the last step's [`PwaStep::mode`]).
    pub fn advance(
        &self,
        x: &mut SVector<f64, N>,
        input: &InputVector,
        duration: f64,
        guess: usize,
    ) -> PwaStep {
        let mut step = PwaStep::default();
        let mut remaining = duration;
        let mut mode = self.entering_mode(x, input, guess);
        loop {
            let end = if remaining == self.period {
                self.full_period(mode, input, x)
            } else {
                self.flow(mode, input, remaining).apply(x)
            };
            let exit = (step.crossings < MAX_CROSSINGS_PER_STEP)
                .then(|| self.first_exit(x, &end, mode, input, remaining))
                .flatten();
            let Some(tau) = exit else {
                *x = end;
                step.mode = mode;
                return step;
            };
            *x = self.flow(mode, input, tau).apply(x);
            remaining -= tau;
            step.crossings += 1;
            let next = self.entering_mode(x, input, mode);
            mode = if next == mode {
                self.next_cell(x, mode, input)
            } else {
                next
            };
        }
    }

    /// The state a full period on from `x`, by the maps made once for it
    /// (without copying them: the step's common path).
    fn full_period(
        &self,
        mode: usize,
        input: &InputVector,
        x: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        let m = &self.modes[mode];
        m.phi * x + self.full_period_gamma(m, input)
    }

    /// `gamma_b + gamma_u u`, summed in the order every replay sums it.
    fn full_period_gamma(&self, m: &Mode<N>, input: &InputVector) -> SVector<f64, N> {
        let mut gamma = m.gamma_b;
        for (column, u) in m.gamma_u.iter().zip(input.iter()).take(self.inputs) {
            gamma += column * *u;
        }
        gamma
    }

    /// The flow over `tau`: the maps made once for a full period, an
    /// exponential otherwise.
    fn flow(&self, mode: usize, input: &InputVector, tau: f64) -> Flow<N> {
        let m = &self.modes[mode];
        if tau == self.period {
            Flow {
                phi: m.phi,
                gamma: self.full_period_gamma(m, input),
            }
        } else {
            Size::<N>::flow(&m.a, &self.drift(mode, input), tau)
        }
    }

    /// At a crossing the state sits on the boundary: the cell past it.
    fn next_cell(&self, x: &SVector<f64, N>, mode: usize, input: &InputVector) -> usize {
        let past = self.flow(mode, input, CROSSING_TOLERANCE_S * 10.0).apply(x);
        self.mode_of(&past).unwrap_or(mode)
    }

    /// The first time in (0, duration] the trajectory from `start` (at
    /// `end` after `duration`) leaves its cell, over every side of it.
    fn first_exit(
        &self,
        start: &SVector<f64, N>,
        end: &SVector<f64, N>,
        mode: usize,
        input: &InputVector,
        duration: f64,
    ) -> Option<f64> {
        let cell = &self.modes[mode].cell;
        let mut first: Option<f64> = None;
        for plane in cell {
            if let Some(outside) = self.outside_by(plane, start, end, mode, input, duration) {
                let tau = self.locate(plane, start, mode, input, outside);
                first = Some(first.map_or(tau, |t| t.min(tau)));
            }
        }
        first
    }

    /// A time (and the state's depth then) at which the trajectory is
    /// outside `plane`, if the step's end is, or if the cubic through both
    /// ends' depths and rates dips outside and the exact solution agrees.
    fn outside_by(
        &self,
        plane: &Plane<N>,
        start: &SVector<f64, N>,
        end: &SVector<f64, N>,
        mode: usize,
        input: &InputVector,
        duration: f64,
    ) -> Option<(f64, f64)> {
        let depth_end = plane.depth(end);
        if depth_end > 0.0 {
            return Some((duration, depth_end));
        }
        // A dip out needs the side approached at the start and left at the end.
        let held = plane.held_rate(input);
        let rate_start = plane.rate_state.dot(start) + held;
        if rate_start <= 0.0 {
            return None;
        }
        let rate_end = plane.rate_state.dot(end) + held;
        if rate_end >= 0.0 {
            return None;
        }
        self.dip_out(
            plane,
            start,
            mode,
            input,
            duration,
            (depth_end, rate_start, rate_end),
        )
    }

    /// Where the cubic through the ends peaks outside `plane` and the exact
    /// solution there agrees (rare: kept out of the step's common path).
    #[cold]
    #[inline(never)]
    fn dip_out(
        &self,
        plane: &Plane<N>,
        start: &SVector<f64, N>,
        mode: usize,
        input: &InputVector,
        duration: f64,
        (depth_end, rate_start, rate_end): (f64, f64, f64),
    ) -> Option<(f64, f64)> {
        let depth_start = plane.depth(start);
        let t = hermite_maximum(depth_start, rate_start, depth_end, rate_end, duration)?;
        let depth = plane.depth(&self.flow(mode, input, t).apply(start));
        (depth > 0.0).then_some((t, depth))
    }

    /// The crossing of `plane` in `[0, hi]`, where the state is outside at
    /// `hi` by `depth_hi`, to [`CROSSING_TOLERANCE_S`]: Newton on the
    /// plane's depth (its rate is the field along the normal), started at
    /// the secant's root and kept inside the bracket.
    #[cold]
    #[inline(never)]
    fn locate(
        &self,
        plane: &Plane<N>,
        start: &SVector<f64, N>,
        mode: usize,
        input: &InputVector,
        (hi, depth_hi): (f64, f64),
    ) -> f64 {
        let (mut lo, mut hi) = (0.0, hi);
        let depth_lo = plane.depth(start).min(0.0);
        let secant = hi * depth_lo / (depth_lo - depth_hi);
        let mut tau = if secant > 0.0 { secant } else { 0.5 * hi };
        for _ in 0..MAX_ROOT_ITERATIONS {
            let state = self.flow(mode, input, tau).apply(start);
            let depth = plane.depth(&state);
            if depth > 0.0 {
                hi = tau;
            } else {
                lo = tau;
            }
            if hi - lo <= CROSSING_TOLERANCE_S {
                break;
            }
            let newton = tau - depth / plane.rate(&state, input);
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
}

/// How far outside a cell a state is: positive outside.
fn depth<const N: usize>(mode: &Mode<N>, x: &SVector<f64, N>) -> f64 {
    (mode.cell.iter())
        .map(|h| h.depth(x))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Time of the interior maximum of the cubic Hermite interpolant with
/// values `f0`, `f1` and slopes `d0 > 0 > d1` on [0, h], if its value there
/// is positive: the root in (0, 1) of the cubic's slope, a quadratic,
/// in closed form (the loop's step takes it whenever a side is approached
/// and left within a step).
fn hermite_maximum(f0: f64, d0: f64, f1: f64, d1: f64, h: f64) -> Option<f64> {
    let (m0, m1) = (d0 * h, d1 * h);
    let a = 2.0 * f0 + m0 - 2.0 * f1 + m1;
    let b = -3.0 * f0 - 2.0 * m0 + 3.0 * f1 - m1;
    let c = m0;
    let value = |s: f64| ((a * s + b) * s + c) * s + f0;
    // f'(s) = 3a s^2 + 2b s + c, with f'(0) > 0 > f'(1): one root in (0, 1).
    let s = slope_root(3.0 * a, 2.0 * b, c)?;
    (value(s) > 0.0).then_some(s * h)
}

/// The root in (0, 1) of `p s^2 + q s + r` where it is positive at 0 and
/// negative at 1, by the quadratic formula in its cancellation-free form.
fn slope_root(p: f64, q: f64, r: f64) -> Option<f64> {
    let inside = |s: f64| (s > 0.0 && s < 1.0).then_some(s);
    if p.abs() <= f64::EPSILON * (q.abs() + r.abs()) {
        return inside(-r / q);
    }
    let discriminant = q * q - 4.0 * p * r;
    if discriminant < 0.0 {
        return None;
    }
    let k = -0.5 * (q + q.signum() * discriminant.sqrt());
    inside(k / p).or_else(|| inside(r / k))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cubic_finds_a_dip_out_of_the_cell_and_no_dip_where_there_is_none() {
        // f(s) = 0.01 - (s - 0.5)^2 on [0, 1]: values -0.24, slopes 1 and -1.
        let t = hermite_maximum(-0.24, 1.0, -0.24, -1.0, 1.0).expect("a dip");
        assert!((t - 0.5).abs() < 1e-9);
        assert!(hermite_maximum(-0.3, 1.0, -0.3, -1.0, 1.0).is_none());
        // A slope linear in s (a = 0): f = s - s^2 - 0.2, peak 0.05 at 0.5.
        let t = hermite_maximum(-0.2, 1.0, -0.2, -1.0, 2.0).expect("a dip");
        assert!((t - 1.0).abs() < 1e-12, "{t}");
    }

    #[test]
    fn the_slope_s_root_in_the_unit_interval_is_found_from_either_form() {
        // 3 (s - 0.25)(s - 2) and -(s - 0.75)(s + 4): one root inside each.
        let root = |p, q, r| slope_root(p, q, r).unwrap();
        assert!((root(3.0, -6.75, 1.5) - 0.25).abs() < 1e-15);
        assert!((root(-1.0, -3.25, 3.0) - 0.75).abs() < 1e-15);
        assert_eq!(slope_root(1.0, 0.0, 1.0), None);
    }
}
