//! Speed of the plant step and of the whole reference simulation.
//! Targets: a full 20 s run at 1 kHz in ≤ 5 ms.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tandem::integrate::Integrator;
use tandem::{Config, Gain, Plant, PlantParams, Simulation, State};

fn plant_step(c: &mut Criterion) {
    let params = PlantParams::PAPER;
    let integrator = Integrator::new(Plant::new(params), 1e-3);
    c.bench_function("plant_step/no_crossing", |b| {
        let start = State::new(0.5, 0.1, 0.4, 0.2);
        b.iter(|| {
            let mut s = black_box(start);
            integrator.step(&mut s, black_box(0.7));
            s
        })
    });
    c.bench_function("plant_step/one_crossing", |b| {
        let start = State::new(0.2, 0.05, params.d2 - 5e-6, 0.01);
        b.iter(|| {
            let mut s = black_box(start);
            integrator.step(&mut s, black_box(0.7));
            s
        })
    });
}

/// A model file's step at the samples' capacity (`FixedPwa`, what master
/// and slave run on a model, with the last step's mode as its first guess
/// as they pass it), beside the family's own integrator above: the paper's
/// object as a model, Chua's circuit and the 8-state chain, with and
/// without a crossing located in the step.
fn model_step(c: &mut Criterion) {
    use tandem::pwa::PwaModel;
    use tandem::pwa_integrate::{FixedPwa, InputVector, StateVector};
    let model = |name: &str| {
        let path = format!("{}/../models/{name}", env!("CARGO_MANIFEST_DIR"));
        PwaModel::load(std::path::Path::new(&path)).unwrap()
    };
    let state = |values: &[f64]| StateVector::from_fn(|i, _| values.get(i).copied().unwrap_or(0.0));
    let d2 = PlantParams::PAPER.d2;
    let cases = [
        ("paper", "no_crossing", state(&[0.5, 0.1, 0.4, 0.2])),
        (
            "paper",
            "one_crossing",
            state(&[0.2, 0.05, d2 - 5e-6, 0.01]),
        ),
        ("chua", "no_crossing", state(&[0.1, 0.0, 0.0])),
        ("chua", "one_crossing", state(&[0.99999, 0.5, 0.0])),
        ("chain", "no_crossing", state(&[0.0; 8])),
        (
            "chain",
            "one_crossing",
            state(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.05 - 5e-6, 0.01]),
        ),
    ];
    for (name, case, start) in cases {
        let stepper = FixedPwa::new(&model(&format!("{name}.toml")), 1e-3);
        let input = InputVector::from_fn(|i, _| if i == 0 { 0.7 } else { 0.0 });
        let guess = stepper.entering_mode(&start, &input, 0);
        let mut probe = start;
        let crossings = stepper.step(&mut probe, &input, guess).crossings;
        assert_eq!(
            crossings > 0,
            case == "one_crossing",
            "{name} {case}: {crossings}"
        );
        c.bench_function(&format!("model_step/{name}/{case}"), |b| {
            b.iter(|| {
                let mut x = black_box(start);
                stepper.step(&mut x, black_box(&input), guess);
                x
            })
        });
    }
}

fn full_simulation(c: &mut Criterion) {
    let config = Config::default();
    let gain = Gain::from(tandem::gains::K_PAPER);
    c.bench_function("simulation/paper_20s_1khz", |b| {
        b.iter(|| {
            Simulation::new(black_box(&config), gain)
                .map(|tick| tick.error().norm())
                .last()
        })
    });
}

criterion_group!(benches, plant_step, model_step, full_simulation);
criterion_main!(benches);
