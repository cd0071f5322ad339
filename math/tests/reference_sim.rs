//! The paper's scenario in the reference loop: Fig. 6's story.

use nalgebra::DMatrix;
use tandem::Config;
use tandem::gains::{K_COMPARISON, K_PAPER};
use tandem::loop_sim::{LoopSimulation, LoopTick};
use tandem::run_config::RunConfig;

fn run(config: Config, k: [f64; 4]) -> Vec<LoopTick> {
    LoopSimulation::new(
        &RunConfig::of_plant_file(config).unwrap(),
        &DMatrix::from_row_slice(1, 4, &k),
    )
    .collect()
}

fn error_at(ticks: &[LoopTick], t: f64) -> f64 {
    ticks[(t * 1000.0).round() as usize].error().norm()
}

#[test]
fn paper_gain_synchronizes_fast() {
    let ticks = run(Config::default(), K_PAPER);
    assert_eq!(ticks.len(), 20_001);
    assert!(error_at(&ticks, 5.0) < 1e-3, "{}", error_at(&ticks, 5.0));
    assert!(error_at(&ticks, 10.0) < 1e-5, "{}", error_at(&ticks, 10.0));
}

#[test]
fn comparison_gain_is_still_far_at_twenty_seconds() {
    let ticks = run(Config::default(), K_COMPARISON);
    assert!(error_at(&ticks, 20.0) > 0.1, "{}", error_at(&ticks, 20.0));
    assert!(error_at(&ticks, 20.0) < error_at(&ticks, 0.0));
}

#[test]
fn ticks_follow_the_digital_loop() {
    let config = Config::default();
    let ticks = run(config, K_PAPER);
    let first = ticks[0];
    assert_eq!(first.t, 0.0);
    assert_eq!(first.x.as_slice()[..4], config.initial.master);
    assert_eq!(first.y.as_slice()[..4], config.initial.slave);
    assert_eq!(first.u[0], 0.0);
    let k = DMatrix::from_row_slice(1, 4, &K_PAPER);
    let e = first.error();
    assert_eq!(first.v[0], first.u[0] + (k * e.fixed_rows::<4>(0))[0]);
    assert_eq!(ticks[1234].t, 1.234);
    // Mode 1 is the free contact (p2 <= d2, where both sides start), 2 engaged.
    assert_eq!((first.mode_x, first.mode_y), (1, 1));
    assert!(ticks.iter().any(|t| t.mode_x == 2));
    assert!(ticks.iter().any(|t| t.mode_x == 1 && t.k > 0));
}

#[test]
fn the_simulation_is_deterministic() {
    let a = run(Config::default(), K_COMPARISON);
    let b = run(Config::default(), K_COMPARISON);
    assert_eq!(a, b);
}
