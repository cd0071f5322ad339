//! The exact integrator against a fine-step RK4 reference on the force law.

mod common;

use common::reference::{max_abs_diff, rk4};
use tandem::integrate::Integrator;
use tandem::model::{Drive, Gain, P2, State};
use tandem::sim::Simulation;
use tandem::{Config, Plant, PlantParams};

const PERIOD: f64 = 1e-3;

#[test]
fn a_step_across_the_surface_matches_the_reference() {
    let params = PlantParams::PAPER;
    let integrator = Integrator::new(Plant::new(params), PERIOD);
    // Upward crossing about half way through the step, and a downward one.
    for start in [
        [0.2, 0.05, params.d2 - 5e-6, 0.01],
        [-0.3, 0.0, params.d2 + 3e-6, -0.008],
    ] {
        let mut state = State::from(start);
        let report = integrator.step(&mut state, 0.7);
        assert_eq!(report.crossings, 1, "start {start:?}");
        let reference = rk4(&params, &start, 0.7, PERIOD, 100_000);
        let diff = max_abs_diff(state.as_slice(), &reference);
        assert!(diff < 1e-10, "diff {diff:e} from {start:?}");
    }
}

#[test]
fn a_step_that_grazes_the_surface_matches_the_reference() {
    let params = PlantParams::PAPER;
    let integrator = Integrator::new(Plant::new(params), PERIOD);
    let start = [-50.0, 0.0, params.d2 - 1e-9, 2e-3];
    let mut state = State::from(start);
    let report = integrator.step(&mut state, 0.0);
    assert_eq!(report.crossings, 2);
    let reference = rk4(&params, &start, 0.0, PERIOD, 200_000);
    let diff = max_abs_diff(state.as_slice(), &reference);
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
    for tick in Simulation::new(&config, gain) {
        worst = worst.max(max_abs_diff(tick.x.as_slice(), &x));
        worst = worst.max(max_abs_diff(tick.y.as_slice(), &y));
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
