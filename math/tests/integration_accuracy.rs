//! The exact stepper on the paper's model (`models/paper.toml`, as a
//! family config builds it) against a fine-step RK4 reference on the
//! force law.

mod common;

use common::reference::{max_abs_diff, rk4};
use tandem::loop_sim::LoopSimulation;
use tandem::paper_plant::{Drive, Gain, P2};
use tandem::pwa::PwaModel;
use tandem::pwa_integrate::{FixedPwa, InputVector, StateVector};
use tandem::run_config::RunConfig;
use tandem::{Config, Plant, PlantParams};

/// One step of the paper's object from `start` with `force` held: the
/// state reached and the crossings on the way.
fn step(params: PlantParams, start: [f64; 4], force: f64) -> ([f64; 4], u32) {
    let stepper = FixedPwa::new(&PwaModel::of_plant(&Plant::new(params)), PERIOD);
    let mut x = StateVector::from_fn(|i, _| start.get(i).copied().unwrap_or(0.0));
    let input = InputVector::from_fn(|i, _| if i == 0 { force } else { 0.0 });
    let guess = stepper.entering_mode(&x, &input, 0);
    let crossings = stepper.step(&mut x, &input, guess).crossings;
    ([x[0], x[1], x[2], x[3]], crossings)
}

const PERIOD: f64 = 1e-3;

#[test]
fn a_step_across_the_surface_matches_the_reference() {
    let params = PlantParams::PAPER;
    // Upward crossing about half way through the step, and a downward one.
    for start in [
        [0.2, 0.05, params.d2 - 5e-6, 0.01],
        [-0.3, 0.0, params.d2 + 3e-6, -0.008],
    ] {
        let (state, crossings) = step(params, start, 0.7);
        assert_eq!(crossings, 1, "start {start:?}");
        let reference = rk4(&params, &start, 0.7, PERIOD, 100_000);
        let diff = max_abs_diff(&state, &reference);
        assert!(diff < 1e-10, "diff {diff:e} from {start:?}");
    }
}

#[test]
fn a_step_that_grazes_the_surface_matches_the_reference() {
    let params = PlantParams::PAPER;
    let start = [-50.0, 0.0, params.d2 - 1e-9, 2e-3];
    let (state, crossings) = step(params, start, 0.0);
    assert_eq!(crossings, 2);
    let reference = rk4(&params, &start, 0.0, PERIOD, 200_000);
    let diff = max_abs_diff(&state, &reference);
    assert!(diff < 1e-10, "diff {diff:e}");
}

#[test]
fn twenty_seconds_at_1khz_stay_on_the_reference() {
    // The closed loop with the paper's gain: both plants, inputs held per tick.
    let config = Config::default();
    let params = config.plant;
    let gain = Gain::from(tandem::gains::K_PAPER);
    let drive = Drive::PAPER;
    let mut x = config.initial.master;
    let mut y = config.initial.slave;
    let mut worst = 0.0_f64;
    let mut crossings = 0;
    let k = nalgebra::DMatrix::from_row_slice(1, 4, gain.as_slice());
    for tick in LoopSimulation::new(&RunConfig::of_plant_file(config).unwrap(), &k) {
        worst = worst.max(max_abs_diff(&tick.x.as_slice()[..4], &x));
        worst = worst.max(max_abs_diff(&tick.y.as_slice()[..4], &y));
        let u = drive.at(tick.t);
        let e: Vec<f64> = (0..4).map(|i| y[i] - x[i]).collect();
        let v = u + (0..4).map(|i| gain[i] * e[i]).sum::<f64>();
        let (x_next, y_next) = (
            rk4(&params, &x, u, PERIOD, 50),
            rk4(&params, &y, v, PERIOD, 50),
        );
        for (before, after) in [(x, x_next), (y, y_next)] {
            if (before[P2] - params.d2).signum() != (after[P2] - params.d2).signum() {
                crossings += 1;
            }
        }
        x = x_next;
        y = y_next;
    }
    assert!(
        crossings >= 2,
        "the run should cross the surface, saw {crossings}"
    );
    assert!(worst < 1e-8, "worst state deviation {worst:e}");
}
