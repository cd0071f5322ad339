//! A recorded run against the in-process simulation, bit for bit.

use tandem::sim::Simulation;
use tandem::{Config, FingerprintCheck};
use tandem_recorder::read::Recording;

/// Every master, slave, error and control sample of a complete recording
/// of the paper's scenario over `duration_s` with gain `preset` equals the
/// reference simulation's.
pub fn assert_equals_reference(recording: &Recording, preset: &str, duration_s: f64) {
    let (config, k) = paper_scenario(preset, duration_s);
    assert_equals_simulation(recording, Simulation::new(&config, k));
}

/// The paper's scenario over `duration_s`, and the gain of `preset`.
pub fn paper_scenario(preset: &str, duration_s: f64) -> (Config, tandem::Gain) {
    let mut config = Config::default();
    config.timing.duration_s = duration_s;
    let gains = tandem::gains::resolve(
        &tandem::gains::GainSource::Preset(preset.into()),
        &config.plant,
        FingerprintCheck::Enforce,
    )
    .unwrap();
    (config, gains.k)
}

/// Every sample of a complete recording equals `simulation`'s, bit for bit.
pub fn assert_equals_simulation(recording: &Recording, simulation: Simulation) {
    assert!(recording.complete(), "{:?}", recording.damage);
    let reference: Vec<_> = simulation.collect();
    assert_eq!(recording.master.len(), reference.len());
    assert_eq!(recording.slave.len(), reference.len());
    assert_eq!(recording.error.len(), reference.len());
    assert_eq!(recording.control.len(), reference.len());
    assert_eq!(recording.timing.len(), reference.len());
    for (k, tick) in reference.iter().enumerate() {
        let m = &recording.master[k];
        assert_eq!((m.seq, m.t), (tick.k, tick.t));
        assert_eq!(
            [m.p1, m.v1, m.p2, m.v2],
            <[f64; 4]>::from(tick.x),
            "master at {k}"
        );
        assert_eq!(m.u, tick.u);
        assert_eq!(m.mode, tick.mode_x.number());
        let s = &recording.slave[k];
        assert_eq!(s.master_seq, tick.k);
        assert_eq!(
            [s.p1, s.v1, s.p2, s.v2],
            <[f64; 4]>::from(tick.y),
            "slave at {k}"
        );
        assert_eq!(recording.control[k].v, tick.v);
        let e = &recording.error[k];
        assert_eq!([e.e1, e.e2, e.e3, e.e4], <[f64; 4]>::from(tick.error()));
    }
}

/// `tandem-recorder verify --json FILE`: its output and its JSON (null if none).
pub fn verify(file: &std::path::Path) -> (std::process::Output, serde_json::Value) {
    let out = std::process::Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .args(["verify", "--json"])
        .arg(file)
        .output()
        .expect("tandem-recorder runs");
    let json = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    (out, json)
}
