//! The paper's scenario in the reference simulator: Fig. 6's story.

use tandem::gains::{K_COMPARISON, K_PAPER};
use tandem::sim::{Simulation, Tick};
use tandem::{Config, Gain, Mode};

fn error_at(ticks: &[Tick], t: f64) -> f64 {
    ticks[(t * 1000.0).round() as usize].error().norm()
}

#[test]
fn paper_gain_synchronizes_fast() {
    let ticks = Simulation::run(&Config::default(), Gain::from(K_PAPER));
    assert_eq!(ticks.len(), 20_001);
    assert!(error_at(&ticks, 5.0) < 1e-3, "{}", error_at(&ticks, 5.0));
    assert!(error_at(&ticks, 10.0) < 1e-5, "{}", error_at(&ticks, 10.0));
}

#[test]
fn comparison_gain_is_still_far_at_twenty_seconds() {
    let ticks = Simulation::run(&Config::default(), Gain::from(K_COMPARISON));
    assert!(error_at(&ticks, 20.0) > 0.1, "{}", error_at(&ticks, 20.0));
    assert!(error_at(&ticks, 20.0) < error_at(&ticks, 0.0));
}

#[test]
fn ticks_follow_the_digital_loop() {
    let config = Config::default();
    let ticks = Simulation::run(&config, Gain::from(K_PAPER));
    let first = ticks[0];
    assert_eq!(first.t, 0.0);
    assert_eq!(first.x, config.master_initial());
    assert_eq!(first.y, config.slave_initial());
    assert_eq!(first.u, 0.0);
    let k = Gain::from(K_PAPER);
    assert_eq!(first.v, first.u + (k * first.error())[0]);
    assert_eq!(ticks[1234].t, 1.234);
    assert!(ticks.iter().any(|t| t.mode_x == Mode::Engaged));
    assert!(ticks.iter().any(|t| t.mode_x == Mode::Free));
}

#[test]
fn the_simulation_is_deterministic() {
    let config = Config::default();
    let a = Simulation::run(&config, Gain::from(K_COMPARISON));
    let b = Simulation::run(&config, Gain::from(K_COMPARISON));
    assert_eq!(a, b);
}
