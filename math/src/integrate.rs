//! Exact integration of one plant over one loop period with a held input.
//!
//! In each linear mode the solution with a constant input is given exactly by
//! the zero-order-hold discretization `exp([[A, B, b], [0, 0, 0]] τ)`; the full
//! period is precomputed per mode. A step whose trajectory crosses p2 = d2 is
//! split at the crossing, located by safeguarded Newton on the exact solution,
//! and each piece is integrated in its own mode. Nothing allocates.

use crate::model::{Mode, Plant, State, V2};
use nalgebra::{Matrix4, SMatrix, Vector4};

/// Crossings located to this many seconds.
pub const CROSSING_TOLERANCE_S: f64 = 1e-13;
/// Pieces per step beyond which the rest of the step stays in one mode
/// (the field is continuous, so this is a guard, never reached in practice).
const MAX_CROSSINGS_PER_STEP: u32 = 8;
const MAX_ROOT_ITERATIONS: u32 = 100;

/// `s(τ) = Φ s(0) + Γ_u u + Γ_b` for one mode and one duration τ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discretization {
    pub phi: Matrix4<f64>,
    pub gamma_input: Vector4<f64>,
    pub gamma_affine: Vector4<f64>,
}

impl Discretization {
    pub fn new(plant: &Plant, mode: Mode, tau: f64) -> Self {
        let mut augmented = SMatrix::<f64, 6, 6>::zeros();
        augmented
            .fixed_view_mut::<4, 4>(0, 0)
            .copy_from(&(plant.a(mode) * tau));
        augmented
            .fixed_view_mut::<4, 1>(0, 4)
            .copy_from(&(plant.input_matrix() * tau));
        augmented
            .fixed_view_mut::<4, 1>(0, 5)
            .copy_from(&(plant.affine(mode) * tau));
        let exp = augmented.exp();
        Self {
            phi: exp.fixed_view::<4, 4>(0, 0).into_owned(),
            gamma_input: exp.fixed_view::<4, 1>(0, 4).into_owned(),
            gamma_affine: exp.fixed_view::<4, 1>(0, 5).into_owned(),
        }
    }

    pub fn apply(&self, state: &State, input: f64) -> State {
        self.phi * state + self.gamma_input * input + self.gamma_affine
    }
}

/// What one step did, for accounting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepReport {
    /// Crossings of p2 = d2 located inside the step.
    pub crossings: u32,
}

/// Integrates one plant over fixed periods with a held input.
#[derive(Debug, Clone)]
pub struct Integrator {
    plant: Plant,
    period: f64,
    full_step: [Discretization; 2],
}

impl Integrator {
    pub fn new(plant: Plant, period: f64) -> Self {
        let full_step = Mode::ALL.map(|mode| Discretization::new(&plant, mode, period));
        Self {
            plant,
            period,
            full_step,
        }
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    pub fn period(&self) -> f64 {
        self.period
    }

    /// Advances `state` by one period with `input` held.
    pub fn step(&self, state: &mut State, input: f64) -> StepReport {
        self.advance(state, input, self.period)
    }

    /// Advances `state` by `duration` (≤ one period for best accuracy).
    pub fn advance(&self, state: &mut State, input: f64, duration: f64) -> StepReport {
        let mut report = StepReport::default();
        let mut mode = self.plant.entering_mode(state);
        let mut remaining = duration;
        loop {
            let piece = self.discretization(mode, remaining);
            let end = piece.apply(state, input);
            if report.crossings >= MAX_CROSSINGS_PER_STEP {
                *state = end;
                return report;
            }
            match self.first_exit(state, &end, mode, input, remaining) {
                None => {
                    *state = end;
                    return report;
                }
                Some(tau) => {
                    *state = Discretization::new(&self.plant, mode, tau).apply(state, input);
                    remaining -= tau;
                    mode = mode.other();
                    report.crossings += 1;
                }
            }
        }
    }

    fn discretization(&self, mode: Mode, duration: f64) -> Discretization {
        if duration == self.period {
            self.full_step[mode.index()]
        } else {
            Discretization::new(&self.plant, mode, duration)
        }
    }

    /// How far inside its cell a state is, positive inside: the mode-1 cell
    /// is p2 <= d2, the mode-2 cell p2 > d2.
    fn depth(&self, mode: Mode, state: &State) -> (f64, f64) {
        let sign = match mode {
            Mode::Free => -1.0,
            Mode::Engaged => 1.0,
        };
        (sign * self.plant.gap(state), sign * state[V2])
    }

    /// The first time in (0, duration] at which the trajectory from `start`
    /// in `mode` leaves its cell, if it does.
    fn first_exit(
        &self,
        start: &State,
        end: &State,
        mode: Mode,
        input: f64,
        duration: f64,
    ) -> Option<f64> {
        let (depth_end, rate_end) = self.depth(mode, end);
        if depth_end < 0.0 {
            return Some(self.locate_exit(start, mode, input, 0.0, duration));
        }
        // Both ends inside: the trajectory may still dip out and back within
        // the step. The Hermite cubic through both ends (exact values and
        // slopes) finds such a dip; the exact solution confirms it.
        let (depth_start, rate_start) = self.depth(mode, start);
        if rate_start >= 0.0 || rate_end <= 0.0 {
            return None;
        }
        let t_min = hermite_minimum(depth_start, rate_start, depth_end, rate_end, duration)?;
        let at_min = Discretization::new(&self.plant, mode, t_min).apply(start, input);
        if self.depth(mode, &at_min).0 < 0.0 {
            Some(self.locate_exit(start, mode, input, 0.0, t_min))
        } else {
            None
        }
    }

    /// Safeguarded Newton for the exit time, with `inside` known to be in
    /// the cell and `outside` known to be out of it.
    fn locate_exit(
        &self,
        start: &State,
        mode: Mode,
        input: f64,
        mut inside: f64,
        mut outside: f64,
    ) -> f64 {
        let mut tau = 0.5 * (inside + outside);
        for _ in 0..MAX_ROOT_ITERATIONS {
            let state = Discretization::new(&self.plant, mode, tau).apply(start, input);
            let (depth, rate) = self.depth(mode, &state);
            if depth < 0.0 {
                outside = tau;
            } else {
                inside = tau;
            }
            if outside - inside <= CROSSING_TOLERANCE_S {
                break;
            }
            let newton = tau - depth / rate;
            let next = if newton.is_finite() && newton > inside && newton < outside {
                newton
            } else {
                0.5 * (inside + outside)
            };
            if (next - tau).abs() <= CROSSING_TOLERANCE_S * 1e-3 {
                return next;
            }
            tau = next;
        }
        tau
    }
}

/// Time of the interior minimum of the cubic Hermite interpolant with values
/// `f0`, `f1` and slopes `d0 < 0`, `d1 > 0` on [0, h], if its value there is
/// negative.
fn hermite_minimum(f0: f64, d0: f64, f1: f64, d1: f64, h: f64) -> Option<f64> {
    // f(s) on s in [0, 1] with slopes scaled by h: f = a s^3 + b s^2 + c s + d.
    let (m0, m1) = (d0 * h, d1 * h);
    let a = 2.0 * f0 + m0 - 2.0 * f1 + m1;
    let b = -3.0 * f0 - 2.0 * m0 + 3.0 * f1 - m1;
    let c = m0;
    let value = |s: f64| ((a * s + b) * s + c) * s + f0;
    // f'(s) = 3a s^2 + 2b s + c; f'(0) < 0 < f'(1), so exactly one root in (0, 1)
    // where the slope changes sign from negative to positive.
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if (3.0 * a * mid + 2.0 * b) * mid + c < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let s = 0.5 * (lo + hi);
    (value(s) < 0.0).then_some(s * h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PlantParams;

    #[test]
    fn hermite_minimum_finds_a_dip() {
        // f(s) = (s - 0.5)^2 - 0.01 on [0, 1]: values 0.24, slopes -1 and 1.
        let t = hermite_minimum(0.24, -1.0, 0.24, 1.0, 1.0).expect("a dip");
        assert!((t - 0.5).abs() < 1e-9);
        assert!(hermite_minimum(0.3, -1.0, 0.3, 1.0, 1.0).is_none());
    }

    #[test]
    fn grazing_step_is_split_into_three_pieces() {
        // Start just below the surface, moving up slowly, with a strong
        // downward acceleration: the trajectory pokes into mode 2 and back
        // within one step.
        let plant = Plant::new(PlantParams::PAPER);
        let integrator = Integrator::new(plant, 1e-3);
        let d2 = PlantParams::PAPER.d2;
        let mut state = State::new(-50.0, 0.0, d2 - 1e-9, 2e-3);
        let report = integrator.step(&mut state, 0.0);
        assert_eq!(report.crossings, 2);
    }
}
